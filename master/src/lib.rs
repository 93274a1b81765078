//! The operator side of the teleoperation stack.
//!
//! - [`force_source`]: the seam between the 50 Hz loop and the joystick (scripted, serial, operator).
//! - [`operator`]: the scripted operator of the paper's three cases (a force source).

pub mod force_source;
pub mod operator;
