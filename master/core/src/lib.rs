//! The master's core (pure: no IPC, threads, serial I/O, recording or CLI): the seam to the
//! joystick, the control laws and the per-cycle step that the `master` binary and the lockstep
//! simulation both drive.
//!
//! - [`force_source`]: the seam between the 50 Hz loop and the joystick: `ForceReading`,
//!   `HapticCue`, the `ForceSource` trait and its status bits (scripted, serial, operator).
//! - [`haptics`]: admittance v_r = k_F F and haptic cue P_r = k_P v (eq. 1), per axis.
//! - [`step`]: the master's per-cycle step function `MasterCore`.
//! - [`scripted`]: scripted force profiles (constant, steps, sine, CSV).

pub mod force_source;
pub mod haptics;
pub mod scripted;
pub mod step;
