//! Encode and decode errors of the link codec. Each names what was wrong and the value seen.

/// A message field outside its documented range.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("field `{field}` out of range: {value}")]
pub struct FieldError {
    /// Dotted field name, e.g. `force_sample.f1_n`.
    pub field: &'static str,
    /// The offending value (integers converted exactly up to 2^53).
    pub value: f64,
}

/// Why a frame could not be encoded.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum EncodeError {
    /// The output buffer is shorter than the encoded frame.
    #[error("output buffer too small: need {needed} bytes, have {have}")]
    BufferTooSmall {
        /// Bytes the frame needs (at most [`crate::MAX_WIRE_FRAME_LEN`]).
        needed: usize,
        /// Bytes the caller provided.
        have: usize,
    },
    /// The message violates its documented ranges.
    #[error("invalid message: {0}")]
    InvalidField(#[from] FieldError),
    /// The message did not fit [`crate::MAX_PAYLOAD_LEN`] (cannot happen for version 1 messages).
    #[error("message payload exceeds {max} bytes")]
    PayloadTooLarge {
        /// The limit.
        max: usize,
    },
}

/// Why a delimited chunk of bytes was not accepted as a frame. Every variant means the chunk
/// was discarded and the decoder resynchronised at the next `0x00`.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum FrameError {
    /// More than [`crate::MAX_STUFFED_LEN`] bytes arrived without a delimiter.
    #[error("frame longer than {max} bytes without a delimiter ({len} bytes discarded)")]
    Oversize {
        /// Bytes discarded, including the delimiter.
        len: usize,
        /// The limit.
        max: usize,
    },
    /// The chunk is not valid COBS.
    #[error("invalid COBS stuffing in a {len}-byte chunk")]
    Cobs {
        /// Stuffed length.
        len: usize,
    },
    /// The un-stuffed frame is shorter than header + tag + CRC.
    #[error("frame of {len} bytes is shorter than the minimum {min}")]
    TooShort {
        /// Raw length.
        len: usize,
        /// The minimum.
        min: usize,
    },
    /// The CRC trailer does not match the frame.
    #[error("CRC mismatch: frame says {received:#010x}, computed {computed:#010x}")]
    Crc {
        /// The trailer value.
        received: u32,
        /// CRC-32C over header + payload.
        computed: u32,
    },
    /// A CRC-valid frame of another protocol version.
    #[error(
        "protocol version mismatch: frame has version {received}, this end speaks {supported}"
    )]
    VersionMismatch {
        /// Version byte of the frame.
        received: u8,
        /// [`crate::PROTOCOL_VERSION`].
        supported: u8,
    },
    /// The payload is not a known message (unknown tag or truncated field).
    #[error("payload is not a valid message (tag {tag})")]
    Payload {
        /// First payload byte.
        tag: u8,
    },
    /// The payload has bytes after the message.
    #[error("{count} trailing bytes after a message with tag {tag}")]
    TrailingBytes {
        /// Tag of the message.
        tag: u8,
        /// Extra bytes.
        count: usize,
    },
    /// The message decoded but a field is out of range.
    #[error("invalid message: {0}")]
    InvalidField(#[from] FieldError),
}
