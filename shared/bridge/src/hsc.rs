//! The project API this crate uses, in one place: the link messages, the run configuration, the
//! service names and QoS, the monotonic clock and the iceoryx2 ports. Every other module imports
//! these names from here, so a change of where the project keeps them touches only this file.

pub use hsc_cli::DEFAULT_IOX_PREFIX;
pub use hsc_ipc::node::{
    stop_flag, validate_prefix, IpcError, IpcNode, LinkReceiver, LinkRxStats, LinkSender,
};
pub use hsc_ipc::qos::{link_qos, LinkQos};
pub use hsc_ipc::rt::enable_realtime;
pub use hsc_ipc::wake::{WaitOutcome, WakeListener};
pub use shared::clock::{MonotonicClock, NS_PER_MS, NS_PER_S};
pub use shared::config::{Config as RunConfig, ConfigError as RunConfigError};
pub use shared::delay_line::DelayProfile;
pub use shared::link::{OPERATOR_COMMAND_SERVICE, VEHICLE_STATE_SERVICE};
pub use shared::messages::{OperatorCommand, Stamped, VehicleState};

/// Reads `CLOCK_MONOTONIC`, ns.
pub fn mono_now_ns() -> u64 {
    shared::clock::monotonic_ns()
}

/// Sleeps until `CLOCK_MONOTONIC` reaches `deadline_ns` (absolute; returns early on a signal).
pub fn sleep_until_mono_ns(deadline_ns: u64) {
    use shared::clock::Clock as _;
    MonotonicClock.sleep_until_ns(deadline_ns);
}

/// Loads the run configuration (the master's and slave's `--config` file), or the defaults.
pub fn load_run_config(path: Option<&std::path::Path>) -> Result<RunConfig, RunConfigError> {
    match path {
        Some(p) => RunConfig::load(p),
        None => Ok(RunConfig::default()),
    }
}
