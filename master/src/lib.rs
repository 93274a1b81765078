//! The operator side's shells (not pure: serial I/O, a pseudo-terminal, threads, iceoryx2):
//! what the `master` and `joystick-emu` binaries are built from (their command lines live in the
//! binary targets, `src/bin/`). The pure parts are the `master-core` (force-source seam, control
//! laws, per-cycle step, scripted profiles) and `operator-model` (scripted operator, HMM data
//! generator) crates.
//!
//! - [`emulator`]: the joystick emulator on a pseudo-terminal (library of `joystick-emu`).
//! - [`serial_source`]: the serial joystick (`--joystick serial:PATH[@BAUD]`) behind the
//!   `master_core::force_source` seam.
//! - [`joystick`]: the `--joystick SPEC` syntax and opening of force sources.

pub mod emulator;
pub mod joystick;
pub mod serial_source;
