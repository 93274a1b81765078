//! The force-source seam of the master: where the 50 Hz loop gets the operator's hand force and
//! where it hands the haptic cue back. Scripted profiles, the serial joystick (and so the
//! emulator on a pseudo-terminal) and the scripted operator all sit behind [`ForceSource`].
//!
//! Axis convention (used everywhere in the project): axis 1 is longitudinal (force `f1_n` ->
//! speed reference, cue `p1` <- vehicle speed), axis 2 is steering (force `f2_n` -> steering
//! reference, cue `p2` <- steering angle); positive f2 steers left (counter-clockwise).

use serde::Serialize;

/// Status bits of a [`ForceReading`].
pub mod status {
    /// The reading is valid.
    pub const OK: u32 = 0;
    /// No valid sample within the source's timeout.
    pub const STALE: u32 = 1 << 0;
    /// The device reported a fault (latched codes in the link stats).
    pub const DEVICE_FAULT: u32 = 1 << 1;
    /// The link is disconnected.
    pub const DISCONNECTED: u32 = 1 << 2;
    /// The value was rejected (non-finite or out of range) and replaced by zero.
    pub const REJECTED: u32 = 1 << 3;
}

/// The newest force sample a source holds.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ForceReading {
    /// Axis 1 (longitudinal) hand force, N.
    pub f1_n: f64,
    /// Axis 2 (steering) hand force, N.
    pub f2_n: f64,
    /// Monotonic time the sample was taken or received, ns.
    pub stamp_ns: u64,
    /// Bits of [`status`].
    pub status: u32,
}

/// The haptic cue P_r = k_P v handed to the joystick: target positions per axis.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HapticCue {
    /// Axis 1 target position (from vehicle speed), normalised to [-1, 1].
    pub p1: f64,
    /// Axis 2 target position (from steering angle), normalised to [-1, 1].
    pub p2: f64,
}

/// A source of hand forces for the master's hard-rate loop.
///
/// Implementations must not block, allocate or take locks shared with non-real-time threads in
/// [`ForceSource::read`] or [`ForceSource::send_cue`]: both run inside the 50 Hz loop.
pub trait ForceSource {
    /// The newest force sample at monotonic time `now_ns`.
    fn read(&mut self, now_ns: u64) -> ForceReading;
    /// Hands the haptic cue to the joystick.
    fn send_cue(&mut self, cue: HapticCue, now_ns: u64);
    /// Link statistics of a device-backed source (the serial joystick); `None` otherwise.
    /// Not called inside the hard-rate loop.
    fn link_stats(&self) -> Option<LinkStats> {
        None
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

/// Link statistics of a device-backed force source (the serial joystick): its part of the
/// master's summary JSON.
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
