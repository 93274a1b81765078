//! The vehicle model (pure: no IPC, recording, CLI or plotting).
//!
//! - [`bicycle`]: the kinematic bicycle model of the paper (eq. 15) and its RK4 integration.
//! - [`trajectory`]: time-stamped trajectories (of `shared::state::TrajectorySample`): the
//!   common currency of the planner, splicer, think worker, tracking controller and recordings.
//! - [`vehicle_sim`]: the simulated vehicle with the Table 1 limits; direct drive and braking.

pub mod bicycle;
pub mod trajectory;
pub mod vehicle_sim;
