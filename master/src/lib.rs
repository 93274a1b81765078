//! The operator side of the teleoperation stack.
//!
//! - [`emulator`]: the joystick emulator on a pseudo-terminal (library of `joystick-emu`).
//! - [`force_source`]: the seam between the 50 Hz loop and the joystick (scripted, serial, operator).
//! - [`operator`]: the scripted operator of the paper's three cases (a force source).
//! - [`serial_source`]: the serial joystick (`--joystick serial:PATH[@BAUD]`) behind that seam.
//! - [`haptics`]: admittance v_r = k_F F and haptic cue P_r = k_P v (eq. 1), per axis.
//! - [`core`]: the master's per-cycle step function (pure; used by the binary and the simulation).
//! - [`scripted`]: scripted force profiles (constant, steps, sine, CSV).
//! - [`joystick`]: the `--joystick SPEC` syntax and opening of force sources.
//! - [`cli`]: the `master` binary's options and runner.

pub mod cli;
pub mod core;
pub mod emulator;
pub mod force_source;
pub mod haptics;
pub mod joystick;
pub mod operator;
pub mod scripted;
pub mod serial_source;
