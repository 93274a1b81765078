//! The pure types the master (operator side) and slave (vehicle side) share. Pure: no IPC (only
//! the zero-copy derive the `#[repr(C)]` link messages need), no recording file format, no CLI.
//!
//! - [`vehicle`]: the vehicle of Table 1 of the paper and its double-circle footprint (eq. 16).
//! - [`scenario`]: loader for scenario files in the `scenarios/paper.toml` format.
//! - [`angle`]: heading wrapping helpers.
//! - [`state`]: the one vehicle-state type `FullState` and the time-stamped trajectory sample.
//! - [`messages`]: the zero-copy link messages `OperatorCommand` and `VehicleState`.
//! - [`link`]: service names, link capacity settings, sequence tracking.
//! - [`link_stats`]: the link statistics a two-host bridge publishes, and the two-host staleness
//!   policy built on them.
//! - [`config`]: the run configuration (TOML): vehicle, gains, rates, delay profiles, timeouts.
//! - [`clock`]: the `Clock` trait, the real monotonic clock and the simulated clock.
//! - [`delay_line`]: the seeded delay / jitter / loss line that holds received samples.
//! - [`force_scale`]: the joystick's one force scale (full scale, deadband, press threshold).
//! - [`stats`]: allocation-free histograms and per-cycle logs for the summaries.
//! - [`record`]: what a session records (payload types, `Record`, the channel table, sinks).
//!
//! The shells built on these types: `hsc-ipc` (iceoryx2, signals, loop timing), `hsc-record`
//! (MCAP files), `hsc-cli` (the binaries' shared options).

pub mod angle;
pub mod clock;
pub mod config;
pub mod delay_line;
pub mod force_scale;
pub mod link;
pub mod link_stats;
pub mod messages;
pub mod record;
pub mod scenario;
pub mod state;
pub mod stats;
pub mod vehicle;
