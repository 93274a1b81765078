//! Link counters of the serial joystick, shared between the reader thread and the loop (relaxed
//! atomics, wait-free). The serialisable summary built from them is
//! [`master_core::force_source::LinkStats`].

use std::sync::atomic::{AtomicU64, Ordering};

/// Counters updated by the reader thread and read by anyone, lock-free.
#[derive(Debug, Default)]
pub struct LinkCounters {
    /// Frames accepted.
    pub frames_ok: AtomicU64,
    /// Frames with a CRC mismatch.
    pub crc_errors: AtomicU64,
    /// Chunks discarded (garbage, cut frames, CRC, payload, version errors).
    pub resyncs: AtomicU64,
    /// Bytes of discarded chunks.
    pub bytes_discarded: AtomicU64,
    /// COBS, length and oversize errors.
    pub framing_errors: AtomicU64,
    /// CRC-valid frames whose payload was invalid.
    pub payload_errors: AtomicU64,
    /// Frames of another protocol version, plus incompatible device Hellos.
    pub version_mismatches: AtomicU64,
    /// ForceSamples accepted.
    pub samples: AtomicU64,
    /// Device frames missing, from sequence-number gaps.
    pub frames_lost: AtomicU64,
    /// Times an open port failed (read error or hang-up).
    pub disconnects: AtomicU64,
    /// Times the port was opened again after a disconnect or a failed first open.
    pub reconnects: AtomicU64,
    /// Completed handshakes (device Hello with a compatible version).
    pub handshakes: AtomicU64,
    /// PositionCommands written in full by the loop.
    pub commands_sent: AtomicU64,
    /// PositionCommands not written (no port, or the port was full).
    pub commands_dropped: AtomicU64,
    /// Latched device fault bits from the last FaultReport.
    pub device_faults_latched: AtomicU64,
}

impl LinkCounters {
    /// Adds `n` to `counter`.
    pub fn add(counter: &AtomicU64, n: u64) {
        counter.fetch_add(n, Ordering::Relaxed);
    }

    /// Reads `counter`.
    pub fn get(counter: &AtomicU64) -> u64 {
        counter.load(Ordering::Relaxed)
    }
}
