//! Types shared by the master (operator side) and slave (vehicle side) processes.
//!
//! - [`vehicle`]: the vehicle of Table 1 of the paper and its double-circle footprint (eq. 16).
//! - [`scenario`]: loader for scenario files in the `scenarios/paper.toml` format.
//! - [`angle`]: heading wrapping helpers.
//! - [`record`]: MCAP session recording (writer thread, typed channels, reader).

pub mod angle;
pub mod record;
pub mod scenario;
pub mod vehicle;
