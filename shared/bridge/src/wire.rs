//! The wire encoding of the frames the two bridges exchange: a version byte and a fixed
//! little-endian layout (no self-describing format, no allocation). Decoding checks every field
//! whose value is constrained and names what is wrong.
//!
//! Layout of version 1 (offsets in bytes, all integers little-endian, floats as IEEE-754 bits):
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 1 | version (= 1) |
//! | 1 | 1 | kind ([`FrameKind`]) |
//! | 2 | 2 | reserved, 0 |
//! | 4 | 4 | sender epoch (random, non-zero, new at every bridge start) |
//! | 8 | 8 | sender frame sequence number (+1 per frame of any kind within an epoch) |
//! | 16 | 8 | sender clock at send, ns |
//! | 24 | 4 | echoed epoch (the receiver's epoch; 0: nothing echoed) |
//! | 28 | 4 | reserved, 0 |
//! | 32 | 8 | echoed stamp: the send clock of the latest frame received from the peer, ns |
//! | 40 | 8 | hold: how long ago (sender clock) that frame arrived, ns |
//! | 48 | .. | payload: none (heartbeat), 56 bytes (operator command), 96 bytes (vehicle state) |
//!
//! The payloads are the fields of `OperatorCommand` and `VehicleState` in declaration order; the
//! message stamps are in the sender's clock (the receiver restamps them).

use shared::state::FullState;

use crate::hsc::{OperatorCommand, VehicleState};

/// The encoding version this crate writes and reads.
pub const WIRE_VERSION: u8 = 1;
/// Header length, bytes.
pub const HEADER_LEN: usize = 48;
/// Operator command payload length, bytes.
pub const COMMAND_PAYLOAD_LEN: usize = 56;
/// Vehicle state payload length, bytes.
pub const STATE_PAYLOAD_LEN: usize = 96;
/// Largest frame, bytes.
pub const MAX_FRAME_LEN: usize = HEADER_LEN + STATE_PAYLOAD_LEN;

/// What a frame carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum FrameKind {
    /// Clock exchange only.
    Heartbeat = 1,
    /// An operator command (station -> vehicle).
    OperatorCommand = 2,
    /// A vehicle state (vehicle -> station).
    VehicleState = 3,
}

impl FrameKind {
    /// The kind with wire code `code`.
    pub fn from_code(code: u8) -> Option<Self> {
        match code {
            1 => Some(Self::Heartbeat),
            2 => Some(Self::OperatorCommand),
            3 => Some(Self::VehicleState),
            _ => None,
        }
    }

    /// Exact frame length of this kind, bytes.
    pub fn frame_len(self) -> usize {
        HEADER_LEN
            + match self {
                Self::Heartbeat => 0,
                Self::OperatorCommand => COMMAND_PAYLOAD_LEN,
                Self::VehicleState => STATE_PAYLOAD_LEN,
            }
    }
}

/// The sender's echo of the latest frame it received from the receiver.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Echo {
    /// The receiver's epoch the echoed frame carried.
    pub epoch: u32,
    /// The echoed frame's send stamp (receiver's clock), ns.
    pub stamp_ns: u64,
    /// Time between that frame's arrival and this frame's send (sender's clock), ns.
    pub hold_ns: u64,
}

/// Fields every frame carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    /// Sender epoch (non-zero).
    pub epoch: u32,
    /// Sender frame sequence number.
    pub tx_seq: u64,
    /// Sender clock at send, ns.
    pub tx_stamp_ns: u64,
    /// Echo of the receiver's latest frame, if the sender has received one.
    pub echo: Option<Echo>,
}

/// A frame's payload.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Payload {
    /// No payload.
    Heartbeat,
    /// An operator command, stamp in the sender's clock.
    OperatorCommand(OperatorCommand),
    /// A vehicle state, stamp in the sender's clock.
    VehicleState(VehicleState),
}

impl Payload {
    /// The frame kind of this payload.
    pub fn kind(&self) -> FrameKind {
        match self {
            Payload::Heartbeat => FrameKind::Heartbeat,
            Payload::OperatorCommand(_) => FrameKind::OperatorCommand,
            Payload::VehicleState(_) => FrameKind::VehicleState,
        }
    }
}

/// One frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Header.
    pub header: Header,
    /// Payload.
    pub payload: Payload,
}

/// Why bytes are not a valid frame. Each variant names the field or rule that failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// Fewer bytes than a header.
    #[error("truncated frame: {got} bytes, a header needs {HEADER_LEN}")]
    Truncated {
        /// Bytes received.
        got: usize,
    },
    /// A version this build does not read.
    #[error("unsupported wire version {got} (this build reads version {WIRE_VERSION})")]
    UnsupportedVersion {
        /// The version byte.
        got: u8,
    },
    /// An unknown kind code.
    #[error("unknown frame kind {got}")]
    UnknownKind {
        /// The kind byte.
        got: u8,
    },
    /// The length does not match the kind.
    #[error("{kind:?} frame of {got} bytes, expected {expected}")]
    Length {
        /// The frame's kind.
        kind: FrameKind,
        /// Expected length.
        expected: usize,
        /// Received length.
        got: usize,
    },
    /// A reserved field is not zero.
    #[error("reserved field {field} is {value}, must be 0")]
    ReservedNotZero {
        /// The field.
        field: &'static str,
        /// Its value.
        value: u64,
    },
    /// The sender epoch is zero.
    #[error("sender epoch is 0")]
    ZeroEpoch,
    /// No echo (echoed epoch 0) but a non-zero echoed stamp or hold.
    #[error("echoed epoch is 0 but echo stamp/hold are set")]
    EchoWithoutEpoch,
}

impl DecodeError {
    /// The reason, as a code for counters and recordings.
    pub fn reason(&self) -> MalformedReason {
        match self {
            DecodeError::Truncated { .. } => MalformedReason::Truncated,
            DecodeError::UnsupportedVersion { .. } => MalformedReason::UnsupportedVersion,
            DecodeError::UnknownKind { .. } => MalformedReason::UnknownKind,
            DecodeError::Length { .. } => MalformedReason::Length,
            DecodeError::ReservedNotZero { .. } => MalformedReason::ReservedNotZero,
            DecodeError::ZeroEpoch | DecodeError::EchoWithoutEpoch => MalformedReason::BadHeader,
        }
    }
}

/// Why a frame from the peer was counted as malformed (decode errors and frames on the wrong key).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MalformedReason {
    /// Shorter than a header.
    Truncated,
    /// Longer than any frame.
    Oversize,
    /// Unknown version.
    UnsupportedVersion,
    /// Unknown kind.
    UnknownKind,
    /// Length does not match the kind.
    Length,
    /// A reserved field is set.
    ReservedNotZero,
    /// Epoch or echo fields inconsistent.
    BadHeader,
    /// A kind that does not belong on the key it arrived on (e.g. a command from the vehicle).
    WrongKey,
}

impl MalformedReason {
    /// Every reason, in counter order.
    pub const ALL: [MalformedReason; 8] = [
        MalformedReason::Truncated,
        MalformedReason::Oversize,
        MalformedReason::UnsupportedVersion,
        MalformedReason::UnknownKind,
        MalformedReason::Length,
        MalformedReason::ReservedNotZero,
        MalformedReason::BadHeader,
        MalformedReason::WrongKey,
    ];

    /// Index into per-reason counters.
    pub fn index(self) -> usize {
        self as usize
    }
}

struct Writer<'a> {
    buf: &'a mut [u8],
    at: usize,
}

impl Writer<'_> {
    fn bytes(&mut self, b: &[u8]) {
        self.buf[self.at..self.at + b.len()].copy_from_slice(b);
        self.at += b.len();
    }
    fn u8(&mut self, v: u8) {
        self.bytes(&[v]);
    }
    fn u16(&mut self, v: u16) {
        self.bytes(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.u64(v.to_bits());
    }
}

struct Reader<'a> {
    buf: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        out.copy_from_slice(&self.buf[self.at..self.at + N]);
        self.at += N;
        out
    }
    fn u8(&mut self) -> u8 {
        self.take::<1>()[0]
    }
    fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.take())
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    fn f64(&mut self) -> f64 {
        f64::from_bits(self.u64())
    }
}

/// Encodes `frame` into `out`; returns the frame length. Every frame fits in [`MAX_FRAME_LEN`].
pub fn encode(frame: &Frame, out: &mut [u8; MAX_FRAME_LEN]) -> usize {
    let kind = frame.payload.kind();
    let h = &frame.header;
    let mut w = Writer { buf: out, at: 0 };
    w.u8(WIRE_VERSION);
    w.u8(kind as u8);
    w.u16(0);
    w.u32(h.epoch);
    w.u64(h.tx_seq);
    w.u64(h.tx_stamp_ns);
    let echo = h.echo.unwrap_or(Echo {
        epoch: 0,
        stamp_ns: 0,
        hold_ns: 0,
    });
    w.u32(echo.epoch);
    w.u32(0);
    w.u64(echo.stamp_ns);
    w.u64(echo.hold_ns);
    match &frame.payload {
        Payload::Heartbeat => {}
        Payload::OperatorCommand(c) => {
            w.u64(c.seq);
            w.u64(c.stamp_ns);
            w.f64(c.f1_n);
            w.f64(c.f2_n);
            w.f64(c.speed_ref_mps);
            w.f64(c.steer_ref_rad);
            w.u32(c.joystick_status);
            w.u32(c.master_faults);
        }
        Payload::VehicleState(s) => {
            w.u64(s.seq);
            w.u64(s.stamp_ns);
            w.u64(s.applied_command_seq);
            w.f64(s.state.x_m);
            w.f64(s.state.y_m);
            w.f64(s.state.theta_rad);
            w.f64(s.state.v_mps);
            w.f64(s.state.phi_rad);
            w.f64(s.state.a_mps2);
            w.f64(s.state.omega_radps);
            w.u32(s.intention_state);
            w.u32(s.planner_status);
            w.u32(s.fault_flags);
            w.u32(s.reserved);
        }
    }
    debug_assert_eq!(w.at, kind.frame_len());
    w.at
}

/// Decodes one frame.
pub fn decode(bytes: &[u8]) -> Result<Frame, DecodeError> {
    if bytes.len() < HEADER_LEN {
        return Err(DecodeError::Truncated { got: bytes.len() });
    }
    let mut r = Reader { buf: bytes, at: 0 };
    let version = r.u8();
    if version != WIRE_VERSION {
        return Err(DecodeError::UnsupportedVersion { got: version });
    }
    let code = r.u8();
    let kind = FrameKind::from_code(code).ok_or(DecodeError::UnknownKind { got: code })?;
    if bytes.len() != kind.frame_len() {
        return Err(DecodeError::Length {
            kind,
            expected: kind.frame_len(),
            got: bytes.len(),
        });
    }
    let reserved0 = r.u16();
    if reserved0 != 0 {
        return Err(DecodeError::ReservedNotZero {
            field: "header.reserved0",
            value: reserved0.into(),
        });
    }
    let epoch = r.u32();
    if epoch == 0 {
        return Err(DecodeError::ZeroEpoch);
    }
    let tx_seq = r.u64();
    let tx_stamp_ns = r.u64();
    let echo_epoch = r.u32();
    let reserved1 = r.u32();
    if reserved1 != 0 {
        return Err(DecodeError::ReservedNotZero {
            field: "header.reserved1",
            value: reserved1.into(),
        });
    }
    let echo_stamp_ns = r.u64();
    let echo_hold_ns = r.u64();
    let echo = if echo_epoch == 0 {
        if echo_stamp_ns != 0 || echo_hold_ns != 0 {
            return Err(DecodeError::EchoWithoutEpoch);
        }
        None
    } else {
        Some(Echo {
            epoch: echo_epoch,
            stamp_ns: echo_stamp_ns,
            hold_ns: echo_hold_ns,
        })
    };
    let payload = match kind {
        FrameKind::Heartbeat => Payload::Heartbeat,
        FrameKind::OperatorCommand => Payload::OperatorCommand(OperatorCommand {
            seq: r.u64(),
            stamp_ns: r.u64(),
            f1_n: r.f64(),
            f2_n: r.f64(),
            speed_ref_mps: r.f64(),
            steer_ref_rad: r.f64(),
            joystick_status: r.u32(),
            master_faults: r.u32(),
        }),
        FrameKind::VehicleState => Payload::VehicleState(VehicleState {
            seq: r.u64(),
            stamp_ns: r.u64(),
            applied_command_seq: r.u64(),
            state: FullState {
                x_m: r.f64(),
                y_m: r.f64(),
                theta_rad: r.f64(),
                v_mps: r.f64(),
                phi_rad: r.f64(),
                a_mps2: r.f64(),
                omega_radps: r.f64(),
            },
            intention_state: r.u32(),
            planner_status: r.u32(),
            fault_flags: r.u32(),
            reserved: r.u32(),
        }),
    };
    Ok(Frame {
        header: Header {
            epoch,
            tx_seq,
            tx_stamp_ns,
            echo,
        },
        payload,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn header() -> Header {
        Header {
            epoch: 7,
            tx_seq: 42,
            tx_stamp_ns: 1_000_000_123,
            echo: Some(Echo {
                epoch: 9,
                stamp_ns: 999_000_000,
                hold_ns: 3_000_000,
            }),
        }
    }

    fn command() -> OperatorCommand {
        OperatorCommand {
            seq: 5,
            stamp_ns: 123,
            f1_n: 10.5,
            f2_n: -3.25,
            speed_ref_mps: 1.05,
            steer_ref_rad: -0.09,
            joystick_status: 2,
            master_faults: 4,
        }
    }

    fn encoded(frame: &Frame) -> Vec<u8> {
        let mut buf = [0u8; MAX_FRAME_LEN];
        let n = encode(frame, &mut buf);
        buf[..n].to_vec()
    }

    #[test]
    fn layout_is_fixed_little_endian() {
        let f = Frame {
            header: header(),
            payload: Payload::OperatorCommand(command()),
        };
        let b = encoded(&f);
        assert_eq!(b.len(), HEADER_LEN + COMMAND_PAYLOAD_LEN);
        assert_eq!(b[0], WIRE_VERSION);
        assert_eq!(b[1], FrameKind::OperatorCommand as u8);
        assert_eq!(&b[4..8], &7u32.to_le_bytes());
        assert_eq!(&b[8..16], &42u64.to_le_bytes());
        assert_eq!(&b[24..28], &9u32.to_le_bytes());
        assert_eq!(&b[40..48], &3_000_000u64.to_le_bytes());
        assert_eq!(&b[48..56], &5u64.to_le_bytes(), "payload starts with seq");
        assert_eq!(&b[64..72], &10.5f64.to_bits().to_le_bytes());
        assert_eq!(decode(&b).unwrap(), f);
    }

    #[test]
    fn every_kind_round_trips_and_sizes_are_documented() {
        for payload in [
            Payload::Heartbeat,
            Payload::OperatorCommand(command()),
            Payload::VehicleState(VehicleState {
                seq: 1,
                stamp_ns: 2,
                applied_command_seq: u64::MAX,
                state: FullState {
                    x_m: 1.0,
                    theta_rad: -3.0,
                    ..Default::default()
                },
                intention_state: u32::MAX,
                fault_flags: 1,
                ..Default::default()
            }),
        ] {
            let f = Frame {
                header: Header {
                    echo: None,
                    ..header()
                },
                payload,
            };
            let b = encoded(&f);
            assert_eq!(b.len(), payload.kind().frame_len());
            assert_eq!(decode(&b).unwrap(), f);
        }
        assert_eq!(
            STATE_PAYLOAD_LEN,
            core::mem::size_of::<VehicleState>(),
            "the state payload is the message's fields"
        );
        assert_eq!(COMMAND_PAYLOAD_LEN, core::mem::size_of::<OperatorCommand>());
    }

    #[test]
    fn decode_errors_name_what_is_wrong() {
        let good = encoded(&Frame {
            header: header(),
            payload: Payload::Heartbeat,
        });
        assert_eq!(decode(&good[..10]), Err(DecodeError::Truncated { got: 10 }));
        let mut b = good.clone();
        b[0] = 2;
        assert_eq!(decode(&b), Err(DecodeError::UnsupportedVersion { got: 2 }));
        assert!(decode(&b).unwrap_err().to_string().contains("version 2"));
        let mut b = good.clone();
        b[1] = 77;
        assert_eq!(decode(&b), Err(DecodeError::UnknownKind { got: 77 }));
        let mut b = good.clone();
        b[1] = FrameKind::VehicleState as u8;
        let e = decode(&b).unwrap_err();
        assert_eq!(
            e,
            DecodeError::Length {
                kind: FrameKind::VehicleState,
                expected: HEADER_LEN + STATE_PAYLOAD_LEN,
                got: HEADER_LEN
            }
        );
        assert!(e.to_string().contains("VehicleState"), "{e}");
        let mut b = good.clone();
        b[2] = 1;
        assert!(matches!(
            decode(&b),
            Err(DecodeError::ReservedNotZero {
                field: "header.reserved0",
                ..
            })
        ));
        let mut b = good.clone();
        b[4..8].copy_from_slice(&0u32.to_le_bytes());
        assert_eq!(decode(&b), Err(DecodeError::ZeroEpoch));
        let mut b = good.clone();
        b[24..28].copy_from_slice(&0u32.to_le_bytes());
        assert_eq!(decode(&b), Err(DecodeError::EchoWithoutEpoch));
        let mut b = good;
        b.push(0);
        assert!(matches!(decode(&b), Err(DecodeError::Length { .. })));
    }

    fn any_command() -> impl Strategy<Value = OperatorCommand> {
        (
            any::<u64>(),
            any::<u64>(),
            any::<u64>(),
            any::<u64>(),
            any::<u32>(),
            any::<u32>(),
        )
            .prop_map(|(seq, stamp_ns, a, b, js, mf)| OperatorCommand {
                seq,
                stamp_ns,
                f1_n: f64::from_bits(a),
                f2_n: f64::from_bits(b),
                speed_ref_mps: f64::from_bits(a.rotate_left(7)),
                steer_ref_rad: f64::from_bits(b.rotate_left(13)),
                joystick_status: js,
                master_faults: mf,
            })
    }

    fn any_header() -> impl Strategy<Value = Header> {
        (
            1u32..,
            any::<u64>(),
            any::<u64>(),
            proptest::option::of((1u32.., any::<u64>(), any::<u64>())),
        )
            .prop_map(|(epoch, tx_seq, tx_stamp_ns, echo)| Header {
                epoch,
                tx_seq,
                tx_stamp_ns,
                echo: echo.map(|(epoch, stamp_ns, hold_ns)| Echo {
                    epoch,
                    stamp_ns,
                    hold_ns,
                }),
            })
    }

    proptest! {
        #[test]
        fn commands_round_trip_bit_exactly(h in any_header(), c in any_command()) {
            let f = Frame { header: h, payload: Payload::OperatorCommand(c) };
            let b = encoded(&f);
            let back = decode(&b).unwrap();
            prop_assert_eq!(back.header, h);
            let Payload::OperatorCommand(d) = back.payload else { panic!("kind changed") };
            prop_assert_eq!(d.f1_n.to_bits(), c.f1_n.to_bits());
            prop_assert_eq!(d.steer_ref_rad.to_bits(), c.steer_ref_rad.to_bits());
            prop_assert_eq!((d.seq, d.stamp_ns, d.master_faults), (c.seq, c.stamp_ns, c.master_faults));
        }

        #[test]
        fn states_round_trip(h in any_header(), seq in any::<u64>(), x in -1e6f64..1e6, flags in any::<u32>()) {
            let s = VehicleState { seq, state: FullState { x_m: x, ..Default::default() }, fault_flags: flags, ..Default::default() };
            let f = Frame { header: h, payload: Payload::VehicleState(s) };
            prop_assert_eq!(decode(&encoded(&f)).unwrap(), f);
        }

        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..200)) {
            let _ = decode(&bytes);
        }

        #[test]
        fn a_wrong_length_is_always_refused(h in any_header(), cut in 1usize..COMMAND_PAYLOAD_LEN) {
            let f = Frame { header: h, payload: Payload::OperatorCommand(command()) };
            let b = encoded(&f);
            let e = decode(&b[..b.len() - cut]).unwrap_err();
            let is_length = matches!(e, DecodeError::Length { kind: FrameKind::OperatorCommand, .. });
            prop_assert!(is_length, "{:?}", e);
        }
    }
}
