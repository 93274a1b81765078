//! Types shared by the master (operator side) and slave (vehicle side) processes.
//!
//! - [`vehicle`]: the vehicle of Table 1 of the paper and its double-circle footprint (eq. 16).
//! - [`scenario`]: loader for scenario files in the `scenarios/paper.toml` format.
//! - [`angle`]: heading wrapping helpers.
//! - [`state`]: the one vehicle-state type `FullState` and the time-stamped trajectory sample.
//! - [`messages`]: the zero-copy link messages `OperatorCommand` and `VehicleState`.
//! - [`link`]: service names, the QoS both sides request, sequence tracking.
//! - [`config`]: the run configuration (TOML): vehicle, gains, rates, delay profiles, timeouts.
//! - [`clock`]: the `Clock` trait, the real monotonic clock and the simulated clock.
//! - [`delay_line`]: the seeded delay / jitter / loss line that holds received samples.
//! - [`ipc`]: iceoryx2 node, zero-copy sender, delayed receiver, dead-node cleanup.
//! - [`rt`]: absolute-deadline loop schedule (skip-and-count), SCHED_FIFO / mlockall.
//! - [`stats`]: allocation-free histograms and per-cycle logs for the summaries.
//! - [`cli`]: command-line options both binaries share.
//! - [`record`]: MCAP session recording (writer thread, typed channels, reader).

pub mod angle;
pub mod cli;
pub mod clock;
pub mod config;
pub mod delay_line;
pub mod ipc;
pub mod link;
pub mod messages;
pub mod record;
pub mod rt;
pub mod scenario;
pub mod state;
pub mod stats;
pub mod vehicle;
