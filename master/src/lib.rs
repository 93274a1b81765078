//! The operator side of the teleoperation stack.
//!
//! - [`emulator`]: the joystick emulator on a pseudo-terminal (library of `joystick-emu`).
//! - [`force_source`]: the seam between the 50 Hz loop and the joystick (scripted, serial, operator).
//! - [`serial_source`]: the serial joystick (`--joystick serial:PATH[@BAUD]`) behind that seam.

pub mod emulator;
pub mod force_source;
pub mod serial_source;
