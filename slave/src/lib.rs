//! The vehicle side of the teleoperation stack.
//!
//! - [`bicycle`]: kinematic bicycle model (eq. 15) and RK4.
//! - [`trajectory`]: time-stamped trajectories shared by planner, splicer and control.
//! - [`hir`]: human intention recognition (Gaussian HMM, Baum-Welch, BIC, online decoding).
//! - [`planner`]: hybrid A* warm start, corridor, minimum-time OCP solved by SQP on clarabel, verifier.
//! - [`splice`]: temporary goal, connectors and the integrated trajectory; the think worker.
//! - [`cli`]: the subcommands of the `slave` binary.
//! - [`vehicle_sim`]: RK4 vehicle with the Table 1 limits; direct drive and braking laws.
//! - [`control_loop`]: the slave's per-cycle step function (pure; binary and simulation).

pub mod bicycle;
pub mod cli;
pub mod control_loop;
pub mod hir;
pub mod planner;
pub mod splice;
pub mod trajectory;
pub mod vehicle_sim;
