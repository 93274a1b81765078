//! The operator side of the teleoperation stack.
//!
//! - [`force_source`]: the seam between the 50 Hz loop and the joystick (scripted, serial, operator).

pub mod force_source;
