//! Link statistics of the serial joystick: counters shared between the reader thread and the
//! loop (relaxed atomics, wait-free), and the serialisable summary the master reports.

use std::sync::atomic::{AtomicU64, Ordering};

use serde::Serialize;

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

/// Percentiles of the age of the sample the loop used, ms.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct AgeMs {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Maximum.
    pub max: f64,
    /// Loop cycles with a fresh sample (the population of the percentiles).
    pub count: u64,
}

/// The serial link's part of the master's summary JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct LinkStats {
    /// Device path.
    pub path: String,
    /// Frames accepted.
    pub frames_ok: u64,
    /// CRC errors.
    pub crc_errors: u64,
    /// Discarded chunks (each one resynchronisation).
    pub resyncs: u64,
    /// Bytes discarded.
    pub bytes_discarded: u64,
    /// Age of the sample the loop used, at the loop's read, over fresh cycles.
    pub sample_age_ms: AgeMs,
    /// Port failures.
    pub disconnects: u64,
    /// Successful reopenings.
    pub reconnects: u64,
    /// COBS / length / oversize errors.
    pub framing_errors: u64,
    /// Payload errors.
    pub payload_errors: u64,
    /// Version mismatches.
    pub version_mismatches: u64,
    /// ForceSamples accepted.
    pub samples: u64,
    /// Frames lost by sequence gaps.
    pub frames_lost: u64,
    /// Completed handshakes.
    pub handshakes: u64,
    /// PositionCommands written.
    pub commands_sent: u64,
    /// PositionCommands dropped.
    pub commands_dropped: u64,
    /// Loop reads that found no fresh sample (stale, absent or faulted joystick).
    pub stale_cycles: u64,
    /// Latched device fault bits (firmware_proto::message::fault).
    pub device_faults_latched: u64,
}
