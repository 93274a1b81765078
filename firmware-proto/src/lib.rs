//! `no_std` codec for the haptic joystick serial link (the byte-exact specification is
//! `PROTOCOL.md` next to this crate's `Cargo.toml`).
//!
//! The link carries [`Frame`]s: a fixed 13-byte [`Header`] (protocol version, sequence number,
//! microsecond timestamp), a postcard-encoded [`Message`] and a CRC-32C, COBS-stuffed and
//! delimited by `0x00` on both sides so that a receiver resynchronises at the next delimiter
//! after garbage or a cut frame.
//!
//! - [`message`]: the messages both ends speak, their fields, units, ranges and bit flags.
//! - [`frame`]: the header, frame encoding into a caller's buffer and raw-frame decoding.
//! - [`decoder`]: the streaming, allocation-free byte-at-a-time decoder with link statistics.
//! - [`checksum`]: the CRC parameters.
//! - [`error`]: the encode and decode error enums.
//!
//! Pure: no I/O, no allocation, no clock; nothing here panics on input. The serial port, the
//! timing and the link policy are the host's (`master::serial_source`) or the firmware's. The
//! `std` feature (default) only adds `std::error::Error`-compatible helpers for host code.
//!
//! # Example
//!
//! Encode a force sample into a stack buffer and decode it back, byte by byte as it would
//! arrive from the serial port:
//!
//! ```
//! use firmware_proto::{
//!     encode_frame, ForceSample, FrameDecoder, Header, Message, MAX_WIRE_FRAME_LEN,
//! };
//!
//! let header = Header::new(42, 840_000); // seq 42, sampled at t = 0.84 s (us)
//! let message = Message::ForceSample(ForceSample { f1_n: 12.5, f2_n: -3.0, status: 0 });
//!
//! let mut wire = [0u8; MAX_WIRE_FRAME_LEN];
//! let n = encode_frame(&header, &message, &mut wire).expect("a valid message encodes");
//! assert_eq!((wire[0], wire[n - 1]), (0x00, 0x00)); // delimited on both sides
//!
//! let mut decoder = FrameDecoder::new();
//! let frames: Vec<_> = wire[..n].iter().filter_map(|&b| decoder.push(b)).collect();
//! assert_eq!(frames.len(), 1);
//! let frame = frames[0].expect("the frame decodes");
//! assert_eq!((frame.header, frame.message), (header, message));
//!
//! // A flipped bit (here in the CRC trailer) is rejected, never handed out as a frame.
//! wire[n - 2] ^= 0x01;
//! assert!(decoder.feed(&wire[..n]).all(|r| r.is_err()));
//! assert_eq!((decoder.stats().frames_ok, decoder.stats().crc_errors), (1, 1));
//! ```
#![no_std]
#![forbid(unsafe_code)]

#[cfg(feature = "std")]
extern crate std;

pub mod checksum;
pub mod decoder;
pub mod error;
pub mod frame;
pub mod message;

pub use decoder::{DecoderStats, FrameDecoder};
pub use error::{EncodeError, FrameError};
pub use frame::{decode_raw, encode_frame, encode_frame_with_crc_xor, Frame, Header};
pub use message::{
    ClearFaults, Config, FaultReport, ForceSample, Hello, Message, PositionCommand, Role,
};

/// The protocol version this crate speaks (byte 0 of every raw frame).
pub const PROTOCOL_VERSION: u8 = 1;

/// Length of the fixed frame header: version (1) + sequence number (4) + timestamp (8).
pub const HEADER_LEN: usize = 13;

/// Length of the CRC trailer.
pub const CRC_LEN: usize = 4;

/// Largest postcard-encoded message accepted (the largest version-1 message, PositionCommand, is
/// at most 30 bytes).
pub const MAX_PAYLOAD_LEN: usize = 32;

/// Largest raw (un-stuffed) frame: header + payload + CRC.
pub const MAX_RAW_FRAME_LEN: usize = HEADER_LEN + MAX_PAYLOAD_LEN + CRC_LEN;

/// Smallest raw frame: header + one payload byte (the message tag) + CRC.
pub const MIN_RAW_FRAME_LEN: usize = HEADER_LEN + 1 + CRC_LEN;

/// Largest COBS-stuffed frame body, without its delimiters.
pub const MAX_STUFFED_LEN: usize = cobs::max_encoding_length(MAX_RAW_FRAME_LEN);

/// Largest frame on the wire: leading `0x00`, stuffed body, trailing `0x00`.
/// A stack buffer of this size always holds one encoded frame.
pub const MAX_WIRE_FRAME_LEN: usize = MAX_STUFFED_LEN + 2;

/// The frame delimiter.
pub const DELIMITER: u8 = 0x00;
