//! The joystick emulator: lets everyone run the master without the hardware.
//!
//! It opens a pseudo-terminal (or an existing serial device), speaks the device side of
//! `firmware-proto/PROTOCOL.md`, streams ForceSamples at the configured rate (50 Hz) from a
//! scripted profile or a CSV `t,f1,f2`, applies PositionCommands to a first-order 2-axis servo
//! model, logs them with the cue round trip, and injects faults (garbage, drops, CRC
//! corruption, stalls, unplug/replug). The binary is `joystick-emu`.
//!
//! - [`profile`]: force profiles (constant, sine, CSV table).
//! - [`servo`]: the first-order servo axis.
//! - [`device`]: the device firmware as a pure state machine.
//! - [`faults`]: the seeded fault injector.
//! - [`endpoint`]: the pty / serial line and the stable symlink.
//! - [`runner`]: the timed loop and the run summary.
//! - [`operator_link`]: the closed-loop scripted operator (sees the delayed vehicle state over
//!   iceoryx2, pushes the emulated stick).

pub mod device;
pub mod endpoint;
pub mod faults;
pub mod operator_link;
pub mod profile;
pub mod runner;
pub mod servo;

pub use device::{CommandRecord, DeviceModel, DeviceSpec};
pub use endpoint::{Endpoint, EndpointSpec};
pub use faults::{FaultInjector, FaultPlan};
pub use profile::ForceProfile;
pub use runner::{
    run, run_with_forces, EmulatorConfig, EmulatorError, EmulatorSummary, RoundTripUs,
};
