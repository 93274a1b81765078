//! Frame layout: header, message, CRC; COBS stuffing with a `0x00` delimiter on both sides.
//!
//! Raw frame (before stuffing), all integers little-endian:
//!
//! | offset | size | field                                   |
//! |--------|------|-----------------------------------------|
//! | 0      | 1    | protocol version ([`crate::PROTOCOL_VERSION`]) |
//! | 1      | 4    | `seq`, u32, per-sender, +1 per frame, wraps |
//! | 5      | 8    | `t_us`, u64, sender's monotonic clock, us |
//! | 13     | n    | postcard [`Message`], 1..=32 bytes      |
//! | 13+n   | 4    | CRC-32C over bytes `0..13+n`            |
//!
//! Wire frame: `0x00`, COBS(raw frame), `0x00`.

use crate::checksum::crc32c;
use crate::error::{EncodeError, FrameError};
use crate::message::Message;
use crate::{
    CRC_LEN, DELIMITER, HEADER_LEN, MAX_PAYLOAD_LEN, MAX_RAW_FRAME_LEN, MIN_RAW_FRAME_LEN,
    PROTOCOL_VERSION,
};

/// The fixed header of every frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Header {
    /// Protocol version of the sender's frame layout.
    pub version: u8,
    /// Sender's frame counter (+1 per frame sent, wrapping).
    pub seq: u32,
    /// Sender's monotonic time when the frame was built (for a ForceSample: sampling time), us.
    pub t_us: u64,
}

impl Header {
    /// A header of this crate's [`PROTOCOL_VERSION`].
    pub const fn new(seq: u32, t_us: u64) -> Self {
        Self {
            version: PROTOCOL_VERSION,
            seq,
            t_us,
        }
    }
}

/// A decoded frame: header and message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// The header.
    pub header: Header,
    /// The message.
    pub message: Message,
}

/// Builds the raw frame (header, payload, CRC) into `raw`; returns its length.
fn encode_raw(
    header: &Header,
    message: &Message,
    raw: &mut [u8; MAX_RAW_FRAME_LEN],
    crc_xor: u32,
) -> Result<usize, EncodeError> {
    message.validate()?;
    raw[0] = header.version;
    raw[1..5].copy_from_slice(&header.seq.to_le_bytes());
    raw[5..13].copy_from_slice(&header.t_us.to_le_bytes());
    let payload_len =
        postcard::to_slice(message, &mut raw[HEADER_LEN..HEADER_LEN + MAX_PAYLOAD_LEN])
            .map_err(|_| EncodeError::PayloadTooLarge {
                max: MAX_PAYLOAD_LEN,
            })?
            .len();
    let body_len = HEADER_LEN + payload_len;
    let crc = crc32c(&raw[..body_len]) ^ crc_xor;
    raw[body_len..body_len + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
    Ok(body_len + CRC_LEN)
}

/// Encodes one wire frame (`0x00`, COBS(raw), `0x00`) into `out`; returns the bytes written.
///
/// `out` of [`crate::MAX_WIRE_FRAME_LEN`] bytes always suffices. The message is validated first.
pub fn encode_frame(
    header: &Header,
    message: &Message,
    out: &mut [u8],
) -> Result<usize, EncodeError> {
    encode_frame_with_crc_xor(header, message, out, 0)
}

/// Like [`encode_frame`], but XORs `crc_xor` into the CRC trailer: a non-zero value produces a
/// frame every receiver must reject. For fault injection (the joystick emulator) and tests.
pub fn encode_frame_with_crc_xor(
    header: &Header,
    message: &Message,
    out: &mut [u8],
    crc_xor: u32,
) -> Result<usize, EncodeError> {
    let mut raw = [0u8; MAX_RAW_FRAME_LEN];
    let raw_len = encode_raw(header, message, &mut raw, crc_xor)?;
    let needed = cobs::max_encoding_length(raw_len) + 2;
    if out.len() < needed {
        return Err(EncodeError::BufferTooSmall {
            needed,
            have: out.len(),
        });
    }
    out[0] = DELIMITER;
    let stuffed = cobs::encode(&raw[..raw_len], &mut out[1..needed - 1]);
    out[1 + stuffed] = DELIMITER;
    Ok(stuffed + 2)
}

impl Frame {
    /// Encodes this frame; see [`encode_frame`].
    pub fn encode(&self, out: &mut [u8]) -> Result<usize, EncodeError> {
        encode_frame(&self.header, &self.message, out)
    }
}

/// Decodes an un-stuffed raw frame: length, CRC, version, message, trailing bytes, ranges,
/// checked in that order.
pub fn decode_raw(raw: &[u8]) -> Result<Frame, FrameError> {
    if raw.len() < MIN_RAW_FRAME_LEN {
        return Err(FrameError::TooShort {
            len: raw.len(),
            min: MIN_RAW_FRAME_LEN,
        });
    }
    let body_len = raw.len() - CRC_LEN;
    let (body, trailer) = raw.split_at(body_len);
    let received = u32::from_le_bytes([trailer[0], trailer[1], trailer[2], trailer[3]]);
    let computed = crc32c(body);
    if received != computed {
        return Err(FrameError::Crc { received, computed });
    }
    if body[0] != PROTOCOL_VERSION {
        return Err(FrameError::VersionMismatch {
            received: body[0],
            supported: PROTOCOL_VERSION,
        });
    }
    let mut seq = [0u8; 4];
    seq.copy_from_slice(&body[1..5]);
    let mut t_us = [0u8; 8];
    t_us.copy_from_slice(&body[5..13]);
    let payload = &body[HEADER_LEN..];
    let tag = payload[0];
    let (message, rest) =
        postcard::take_from_bytes::<Message>(payload).map_err(|_| FrameError::Payload { tag })?;
    if !rest.is_empty() {
        return Err(FrameError::TrailingBytes {
            tag,
            count: rest.len(),
        });
    }
    message.validate()?;
    Ok(Frame {
        header: Header {
            version: body[0],
            seq: u32::from_le_bytes(seq),
            t_us: u64::from_le_bytes(t_us),
        },
        message,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::message::{ForceSample, Hello, Role};
    use crate::MAX_WIRE_FRAME_LEN;

    fn raw_of(frame: &Frame) -> ([u8; MAX_RAW_FRAME_LEN], usize) {
        let mut raw = [0u8; MAX_RAW_FRAME_LEN];
        let n = encode_raw(&frame.header, &frame.message, &mut raw, 0).unwrap();
        (raw, n)
    }

    fn sample() -> Frame {
        Frame {
            header: Header::new(7, 1_000_000),
            message: Message::ForceSample(ForceSample {
                f1_n: 10.0,
                f2_n: -2.5,
                status: 0,
            }),
        }
    }

    #[test]
    fn raw_round_trip() {
        let f = sample();
        let (raw, n) = raw_of(&f);
        assert_eq!(decode_raw(&raw[..n]).unwrap(), f);
    }

    #[test]
    fn bad_crc_is_reported_with_both_values() {
        let (mut raw, n) = raw_of(&sample());
        raw[n - 1] ^= 0xFF;
        assert!(matches!(decode_raw(&raw[..n]), Err(FrameError::Crc { .. })));
    }

    #[test]
    fn other_version_is_a_version_mismatch() {
        let f = Frame {
            header: Header {
                version: 2,
                seq: 0,
                t_us: 0,
            },
            message: Message::Hello(Hello {
                role: Role::Device,
                protocol_version: 2,
                min_protocol_version: 2,
                software_version: [2, 0, 0],
                device_id: 1,
            }),
        };
        let (raw, n) = raw_of(&f);
        assert_eq!(
            decode_raw(&raw[..n]),
            Err(FrameError::VersionMismatch {
                received: 2,
                supported: 1
            })
        );
    }

    #[test]
    fn crc_xor_produces_a_rejected_frame() {
        let mut out = [0u8; MAX_WIRE_FRAME_LEN];
        let f = sample();
        let n = encode_frame_with_crc_xor(&f.header, &f.message, &mut out, 0x0000_0100).unwrap();
        let mut d = crate::FrameDecoder::new();
        let r: Option<Result<Frame, FrameError>> = d.feed(&out[..n]).next();
        assert!(matches!(r, Some(Err(FrameError::Crc { .. }))));
    }

    #[test]
    fn short_frame_is_too_short() {
        assert!(matches!(
            decode_raw(&[1, 2, 3]),
            Err(FrameError::TooShort { len: 3, .. })
        ));
    }

    #[test]
    fn unknown_tag_is_a_payload_error() {
        let mut raw = [0u8; 18];
        raw[0] = PROTOCOL_VERSION;
        raw[13] = 0x42;
        let crc = crc32c(&raw[..14]).to_le_bytes();
        raw[14..18].copy_from_slice(&crc);
        assert_eq!(decode_raw(&raw), Err(FrameError::Payload { tag: 0x42 }));
    }

    #[test]
    fn trailing_bytes_are_rejected() {
        let mut raw = [0u8; 19];
        raw[0] = PROTOCOL_VERSION;
        raw[13] = 3; // Heartbeat
        raw[14] = 0xAA;
        let crc = crc32c(&raw[..15]).to_le_bytes();
        raw[15..19].copy_from_slice(&crc);
        assert_eq!(
            decode_raw(&raw),
            Err(FrameError::TrailingBytes { tag: 3, count: 1 })
        );
    }

    #[test]
    fn small_buffer_is_refused_without_writing_past_it() {
        let mut out = [0u8; 8];
        assert!(matches!(
            sample().encode(&mut out),
            Err(EncodeError::BufferTooSmall { have: 8, .. })
        ));
    }

    #[test]
    fn wire_frame_is_delimited_and_has_no_inner_zero() {
        let mut out = [0u8; MAX_WIRE_FRAME_LEN];
        let n = sample().encode(&mut out).unwrap();
        assert_eq!(out[0], 0);
        assert_eq!(out[n - 1], 0);
        assert!(out[1..n - 1].iter().all(|&b| b != 0));
    }
}
