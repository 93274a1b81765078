//! The force-source seam of the master: where the 50 Hz loop gets the operator's hand force and
//! where it hands the haptic cue back. Scripted profiles, the serial joystick (and so the
//! emulator on a pseudo-terminal) and the scripted operator all sit behind [`ForceSource`].
//!
//! Axis convention (used everywhere in the project): axis 1 is longitudinal (force `f1_n` ->
//! speed reference, cue `p1` <- vehicle speed), axis 2 is steering (force `f2_n` -> steering
//! reference, cue `p2` <- steering angle); positive f2 steers left (counter-clockwise).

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
    fn link_stats(&self) -> Option<crate::serial_source::LinkStats> {
        None
    }
}
