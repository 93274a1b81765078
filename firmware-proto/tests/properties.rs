//! Property tests of the codec: exact round trips, no panics on arbitrary input, no frame with
//! a wrong CRC, and resynchronisation after garbage. Plus the long fixed-seed fuzz run over the
//! decoder (`FUZZ_CASES` environment variable, default 20 000 streams).

use firmware_proto::checksum::crc32c;
use firmware_proto::message::{command_flags, fault, sample_status};
use firmware_proto::{
    encode_frame, ClearFaults, Config, FaultReport, ForceSample, Frame, FrameDecoder, Header,
    Hello, Message, PositionCommand, Role, MAX_WIRE_FRAME_LEN,
};
use proptest::prelude::*;
use proptest::test_runner::{Config as PtConfig, RngAlgorithm, TestRng, TestRunner};

fn force() -> impl Strategy<Value = f32> {
    -1000.0f32..=1000.0
}

fn position() -> impl Strategy<Value = f32> {
    -1.0f32..=1.0
}

fn message() -> impl Strategy<Value = Message> {
    prop_oneof![
        (
            prop_oneof![Just(Role::Host), Just(Role::Device)],
            any::<u8>(),
            any::<u8>(),
            any::<[u8; 3]>(),
            any::<u32>()
        )
            .prop_map(|(role, a, b, sw, id)| Message::Hello(Hello {
                role,
                protocol_version: a.max(b),
                min_protocol_version: a.min(b),
                software_version: sw,
                device_id: id,
            })),
        (force(), force(), 0u8..=sample_status::ALL).prop_map(|(f1_n, f2_n, status)| {
            Message::ForceSample(ForceSample { f1_n, f2_n, status })
        }),
        (
            position(),
            position(),
            0u8..=command_flags::ALL,
            any::<u32>(),
            any::<u64>(),
            any::<u32>()
        )
            .prop_map(|(p1, p2, flags, echo_seq, echo_t_us, echo_hold_us)| {
                Message::PositionCommand(PositionCommand {
                    p1,
                    p2,
                    flags,
                    echo_seq,
                    echo_t_us,
                    echo_hold_us,
                })
            }),
        Just(Message::Heartbeat),
        (0u16..=fault::ALL, any::<u16>()).prop_map(|(latched, a)| {
            Message::FaultReport(FaultReport {
                latched,
                active: latched & a,
            })
        }),
        (
            1u16..=1000,
            0.001f32..=1000.0,
            0.001f32..=1.0,
            20u16..=10_000
        )
            .prop_map(
                |(sample_rate_hz, force_range_n, position_limit, host_timeout_ms)| {
                    Message::Config(Config {
                        sample_rate_hz,
                        force_range_n,
                        position_limit,
                        host_timeout_ms,
                    })
                }
            ),
        (0u16..=fault::ALL).prop_map(|mask| Message::ClearFaults(ClearFaults { mask })),
    ]
}

fn frame() -> impl Strategy<Value = Frame> {
    (any::<u32>(), any::<u64>(), message()).prop_map(|(seq, t_us, message)| Frame {
        header: Header::new(seq, t_us),
        message,
    })
}

fn wire(f: &Frame) -> Vec<u8> {
    let mut out = [0u8; MAX_WIRE_FRAME_LEN];
    let n = f.encode(&mut out).expect("valid frames encode");
    out[..n].to_vec()
}

/// Feeds `bytes`, asserting every accepted frame carries a correct CRC; returns the frames.
fn decode_checked(d: &mut FrameDecoder, bytes: &[u8]) -> Vec<Frame> {
    let mut frames = Vec::new();
    for &b in bytes {
        if let Some(Ok(f)) = d.push(b) {
            let raw = d.last_raw();
            let n = raw.len();
            let trailer = u32::from_le_bytes([raw[n - 4], raw[n - 3], raw[n - 2], raw[n - 1]]);
            assert_eq!(
                trailer,
                crc32c(&raw[..n - 4]),
                "accepted a frame with a wrong CRC"
            );
            assert!(f.message.validate().is_ok());
            frames.push(f);
        }
    }
    frames
}

proptest! {
    #![proptest_config(PtConfig { cases: 2000, ..PtConfig::default() })]

    #[test]
    fn every_message_round_trips_exactly(f in frame()) {
        let w = wire(&f);
        prop_assert!(w.len() <= MAX_WIRE_FRAME_LEN);
        let mut d = FrameDecoder::new();
        let got = decode_checked(&mut d, &w);
        prop_assert_eq!(got, vec![f]);
        prop_assert_eq!(d.stats().resyncs, 0);
    }

    #[test]
    fn a_stream_of_frames_round_trips_in_order(fs in prop::collection::vec(frame(), 1..20)) {
        let bytes: Vec<u8> = fs.iter().flat_map(wire).collect();
        let mut d = FrameDecoder::new();
        prop_assert_eq!(decode_checked(&mut d, &bytes), fs);
    }

    #[test]
    fn arbitrary_bytes_never_panic_nor_yield_a_bad_crc(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
        let mut d = FrameDecoder::new();
        let _ = decode_checked(&mut d, &bytes);
        let s = d.stats();
        prop_assert_eq!(s.bytes_in, bytes.len() as u64);
        prop_assert!(s.bytes_discarded <= s.bytes_in);
    }

    #[test]
    fn after_garbage_the_next_intact_frame_is_decoded(
        garbage in prop::collection::vec(any::<u8>(), 0..300),
        f in frame(),
    ) {
        let mut bytes = garbage.clone();
        bytes.extend(wire(&f));
        let mut d = FrameDecoder::new();
        let got = decode_checked(&mut d, &bytes);
        prop_assert_eq!(got.last(), Some(&f));
    }

    #[test]
    fn a_single_corrupted_byte_never_yields_a_different_frame(
        f in frame(),
        at in any::<prop::sample::Index>(),
        x in 1u8..=255,
    ) {
        let mut w = wire(&f);
        let i = at.index(w.len());
        w[i] ^= x;
        let mut d = FrameDecoder::new();
        for got in decode_checked(&mut d, &w) {
            // a corrupted delimiter may split the frame, but whatever is accepted is the original
            prop_assert_eq!(got, f);
        }
    }
}

/// Mutation of a valid stream: flips, insertions, deletions, truncations.
fn mutated_stream() -> impl Strategy<Value = Vec<u8>> {
    (
        prop::collection::vec(frame(), 0..8),
        prop::collection::vec((any::<prop::sample::Index>(), any::<u8>(), 0u8..4), 0..12),
        prop::collection::vec(any::<u8>(), 0..64),
    )
        .prop_map(|(fs, edits, tail)| {
            let mut bytes: Vec<u8> = fs.iter().flat_map(wire).collect();
            for (at, v, op) in edits {
                if bytes.is_empty() {
                    bytes.push(v);
                    continue;
                }
                let i = at.index(bytes.len());
                match op {
                    0 => bytes[i] ^= v | 1,
                    1 => bytes.insert(i, v),
                    2 => {
                        bytes.remove(i);
                    }
                    _ => bytes.truncate(i),
                }
            }
            bytes.extend(tail);
            bytes
        })
}

#[test]
fn fuzz_decoder_with_a_fixed_seed() {
    let cases: u32 = std::env::var("FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20_000);
    let config = PtConfig {
        cases,
        failure_persistence: None,
        ..PtConfig::default()
    };
    let seed = *b"firmware-proto fuzz seed 000001!";
    let mut runner =
        TestRunner::new_with_rng(config, TestRng::from_seed(RngAlgorithm::ChaCha, &seed));
    let strategy = prop_oneof![
        mutated_stream(),
        prop::collection::vec(any::<u8>(), 0..1024)
    ];
    let ran = std::cell::Cell::new(0u64);
    let accepted = std::cell::Cell::new(0u64);
    runner
        .run(&strategy, |bytes| {
            ran.set(ran.get() + 1);
            let mut d = FrameDecoder::new();
            accepted.set(accepted.get() + decode_checked(&mut d, &bytes).len() as u64);
            Ok(())
        })
        .expect("decoder fuzz run");
    let (ran, accepted) = (ran.get(), accepted.get());
    eprintln!("fuzz_decoder_with_a_fixed_seed: {ran} inputs, {accepted} frames accepted");
    assert!(ran >= u64::from(cases));
    assert!(
        accepted > 0,
        "the mutated streams should still contain intact frames"
    );
}

#[test]
fn encoding_an_invalid_message_is_refused() {
    let f = Frame {
        header: Header::new(0, 0),
        message: Message::ForceSample(ForceSample {
            f1_n: f32::INFINITY,
            f2_n: 0.0,
            status: 0,
        }),
    };
    let mut out = [0u8; MAX_WIRE_FRAME_LEN];
    assert!(encode_frame(&f.header, &f.message, &mut out).is_err());
}
