//! Streaming frame decoder: bytes in, frames or errors out, no allocation, bounded memory.
//!
//! Bytes accumulate until a `0x00` delimiter; the chunk is then un-stuffed and checked by
//! [`decode_raw`]. Any bad chunk (garbage, a cut frame, a CRC error, an oversize run without a
//! delimiter) is discarded and counted, and decoding resumes with the next byte after the
//! delimiter: this is the resynchronisation. Empty chunks (two delimiters in a row, the normal
//! gap between frames) are ignored.

use crate::error::FrameError;
use crate::frame::{decode_raw, Frame};
use crate::{DELIMITER, MAX_STUFFED_LEN};

/// Counters of a [`FrameDecoder`]. All counters wrap at `u64::MAX` (never in practice).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DecoderStats {
    /// Frames decoded and accepted.
    pub frames_ok: u64,
    /// Chunks with a CRC mismatch.
    pub crc_errors: u64,
    /// Chunks that were not valid COBS, too short, or oversize.
    pub framing_errors: u64,
    /// CRC-valid frames of another protocol version.
    pub version_mismatches: u64,
    /// CRC-valid frames whose payload was not a valid, in-range message.
    pub payload_errors: u64,
    /// Bad chunks discarded (one resynchronisation each).
    pub resyncs: u64,
    /// Bytes of bad chunks, delimiters included.
    pub bytes_discarded: u64,
    /// Bytes fed in total.
    pub bytes_in: u64,
}

/// Streaming decoder with a fixed buffer of [`MAX_STUFFED_LEN`] bytes.
#[derive(Debug, Clone)]
pub struct FrameDecoder {
    buf: [u8; MAX_STUFFED_LEN],
    len: usize,
    /// Bytes seen in the current chunk beyond the buffer (oversize run).
    overflow: usize,
    raw_len: usize,
    stats: DecoderStats,
}

impl Default for FrameDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl FrameDecoder {
    /// A decoder waiting for the first delimiter-terminated chunk.
    pub const fn new() -> Self {
        Self {
            buf: [0; MAX_STUFFED_LEN],
            len: 0,
            overflow: 0,
            raw_len: 0,
            stats: DecoderStats {
                frames_ok: 0,
                crc_errors: 0,
                framing_errors: 0,
                version_mismatches: 0,
                payload_errors: 0,
                resyncs: 0,
                bytes_discarded: 0,
                bytes_in: 0,
            },
        }
    }

    /// The counters so far.
    pub fn stats(&self) -> DecoderStats {
        self.stats
    }

    /// Drops a partially received chunk (e.g. after the port was reopened) without counting it.
    pub fn reset(&mut self) {
        self.len = 0;
        self.overflow = 0;
    }

    /// The un-stuffed bytes of the last accepted frame (header, payload, CRC).
    pub fn last_raw(&self) -> &[u8] {
        &self.buf[..self.raw_len]
    }

    /// Feeds one byte. Returns `Some` when the byte was a delimiter ending a non-empty chunk.
    pub fn push(&mut self, byte: u8) -> Option<Result<Frame, FrameError>> {
        self.stats.bytes_in = self.stats.bytes_in.wrapping_add(1);
        if byte != DELIMITER {
            if self.len < self.buf.len() {
                self.buf[self.len] = byte;
                self.len += 1;
            } else {
                self.overflow += 1;
            }
            return None;
        }
        let chunk_len = self.len + self.overflow;
        if chunk_len == 0 {
            return None;
        }
        let result = self.finish_chunk();
        self.len = 0;
        self.overflow = 0;
        match &result {
            Ok(_) => self.stats.frames_ok = self.stats.frames_ok.wrapping_add(1),
            Err(e) => {
                match e {
                    FrameError::Crc { .. } => self.stats.crc_errors += 1,
                    FrameError::VersionMismatch { .. } => self.stats.version_mismatches += 1,
                    FrameError::Payload { .. }
                    | FrameError::TrailingBytes { .. }
                    | FrameError::InvalidField(_) => self.stats.payload_errors += 1,
                    FrameError::Oversize { .. }
                    | FrameError::Cobs { .. }
                    | FrameError::TooShort { .. } => self.stats.framing_errors += 1,
                }
                self.stats.resyncs = self.stats.resyncs.wrapping_add(1);
                self.stats.bytes_discarded = self
                    .stats
                    .bytes_discarded
                    .wrapping_add(chunk_len as u64 + 1);
            }
        }
        Some(result)
    }

    fn finish_chunk(&mut self) -> Result<Frame, FrameError> {
        self.raw_len = 0;
        if self.overflow > 0 {
            return Err(FrameError::Oversize {
                len: self.len + self.overflow + 1,
                max: MAX_STUFFED_LEN,
            });
        }
        let stuffed_len = self.len;
        let raw_len = cobs::decode_in_place(&mut self.buf[..stuffed_len])
            .map_err(|_| FrameError::Cobs { len: stuffed_len })?;
        let frame = decode_raw(&self.buf[..raw_len])?;
        self.raw_len = raw_len;
        Ok(frame)
    }

    /// Feeds a slice; yields every completed chunk's result in order.
    pub fn feed<'a>(&'a mut self, bytes: &'a [u8]) -> Feed<'a> {
        Feed {
            decoder: self,
            bytes,
        }
    }
}

/// Iterator returned by [`FrameDecoder::feed`].
#[derive(Debug)]
pub struct Feed<'a> {
    decoder: &'a mut FrameDecoder,
    bytes: &'a [u8],
}

impl Iterator for Feed<'_> {
    type Item = Result<Frame, FrameError>;

    fn next(&mut self) -> Option<Self::Item> {
        while let Some((&b, rest)) = self.bytes.split_first() {
            self.bytes = rest;
            if let Some(r) = self.decoder.push(b) {
                return Some(r);
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::Header;
    use crate::message::{Message, PositionCommand};
    use crate::MAX_WIRE_FRAME_LEN;

    fn wire(seq: u32) -> ([u8; MAX_WIRE_FRAME_LEN], usize) {
        let mut out = [0u8; MAX_WIRE_FRAME_LEN];
        let n = crate::encode_frame(
            &Header::new(seq, 20_000 * u64::from(seq)),
            &Message::PositionCommand(PositionCommand {
                p1: 0.25,
                p2: -0.5,
                flags: 0,
                echo_seq: seq,
                echo_t_us: 1,
                echo_hold_us: 2,
            }),
            &mut out,
        )
        .unwrap();
        (out, n)
    }

    #[test]
    fn garbage_then_frame_decodes_the_frame_and_counts_the_garbage() {
        let mut d = FrameDecoder::new();
        let garbage = [0x13u8, 0x37, 0xFF, 0x01];
        assert_eq!(d.feed(&garbage).count(), 0);
        let (w, n) = wire(5);
        let results: [Option<Result<Frame, FrameError>>; 2] = {
            let mut it = d.feed(&w[..n]);
            [it.next(), it.next()]
        };
        assert!(results[0].as_ref().unwrap().is_err());
        assert_eq!(
            results[0].unwrap().unwrap_err(),
            FrameError::Cobs { len: 4 }
        );
        let frame = results[1].unwrap().unwrap();
        assert_eq!(frame.header.seq, 5);
        let s = d.stats();
        assert_eq!(s.frames_ok, 1);
        assert_eq!(s.resyncs, 1);
        assert_eq!(s.bytes_discarded, 5);
    }

    #[test]
    fn cut_frame_is_discarded_and_next_frame_decodes() {
        let mut d = FrameDecoder::new();
        let (w1, n1) = wire(1);
        let (w2, n2) = wire(2);
        // first frame cut in the middle (its trailing part never arrives)
        let cut = n1 / 2;
        let mut it = d.feed(&w1[..cut]);
        assert!(it.next().is_none());
        let got: [Option<Result<Frame, FrameError>>; 3] = {
            let mut it = d.feed(&w2[..n2]);
            [it.next(), it.next(), it.next()]
        };
        assert!(got[0].unwrap().is_err());
        assert_eq!(got[1].unwrap().unwrap().header.seq, 2);
        assert!(got[2].is_none());
    }

    #[test]
    fn oversize_run_is_bounded_and_counted() {
        let mut d = FrameDecoder::new();
        let run = [0x55u8; 500];
        assert_eq!(d.feed(&run).count(), 0);
        let r = d.push(0).unwrap();
        assert_eq!(
            r,
            Err(FrameError::Oversize {
                len: 501,
                max: MAX_STUFFED_LEN
            })
        );
        assert_eq!(d.stats().bytes_discarded, 501);
        let (w, n) = wire(3);
        assert_eq!(d.feed(&w[..n]).filter(|r| r.is_ok()).count(), 1);
    }

    #[test]
    fn flipped_byte_is_a_crc_error() {
        let mut d = FrameDecoder::new();
        let (mut w, n) = wire(9);
        w[10] ^= 0x01;
        if w[10] == 0 {
            w[10] = 0x02;
        }
        let r: Option<Result<Frame, FrameError>> = d.feed(&w[..n]).next();
        assert!(r.unwrap().is_err());
        assert_eq!(d.stats().frames_ok, 0);
        assert_eq!(d.stats().resyncs, 1);
    }
}
