//! The trajectory planner (paper section 4 up to eq. 19): hybrid A* warm start, box corridor,
//! minimum-time OCP solved by SQP on clarabel, and an independent verifier. Pure: no IPC,
//! recording, CLI or plotting (plans are drawn by the `report` crate); the planner's own
//! parallelism is rayon, its diagnostics `tracing` events.
//!
//! - [`types`]: axis-aligned boxes of the corridor (the full state is `shared::state::FullState`).
//! - [`ocp`]: the minimum-time OCP (eq. 19) and the connector (eq. 20), SQP on clarabel.
//! - [`geometry`]: exact obstacle / footprint distances on parry2d.
//! - [`verify`]: independent verification of trajectories.
//! - [`reeds_shepp`]: Reeds-Shepp paths for the analytic expansion.
//! - [`hybrid_astar`]: hybrid A* warm start.
//! - [`warm_start`]: trapezoidal time parametrisation and resampling of the warm start.
//! - [`corridor`]: the box corridor of eq. 17.
//! - [`plan`]: the pipeline warm start -> corridor -> OCP -> verify, with retries.
//! - [`scenes`]: seeded random scenes for robustness tests and benches.
//!
//! # Example
//!
//! The entry point is [`plan::plan`]: a verified minimum-time trajectory from rest to rest past
//! one square obstacle, with the Table 1 vehicle.
//!
//! ```
//! use planner::plan::{plan, PlanOptions, PlanRequest};
//! use shared::scenario::{Bounds, Obstacle};
//! use shared::state::FullState;
//! use shared::vehicle::VehicleParams;
//!
//! let vehicle = VehicleParams::default();
//! let obstacles = [Obstacle {
//!     vertices: vec![[6.0, -1.0], [8.0, -1.0], [8.0, 1.0], [6.0, 1.0]], // counter-clockwise, m
//! }];
//! let out = plan(&PlanRequest {
//!     vehicle: &vehicle,
//!     bounds: Bounds::square(20.0),
//!     obstacles: &obstacles,
//!     start: FullState::at_rest(0.0, 0.0, 0.0), // x, y (m), heading (rad)
//!     goal: FullState::at_rest(14.0, 0.0, 0.0),
//!     via: &[],
//!     options: PlanOptions::default(),
//! })
//! .expect("the scene plans");
//!
//! // Nothing unverified is handed out: the independent verifier passed, with clearance.
//! assert!(out.report.verified && out.report.min_clearance_m > 0.0);
//! let end = out.trajectory.samples.last().unwrap().state;
//! assert!((end.x_m - 14.0).abs() < 1e-3 && end.v_mps.abs() < 1e-3);
//! // Minimum time beats the hybrid A* warm start it started from.
//! assert!(out.report.t_f_s <= out.report.warm_start_t_f_s);
//! ```

pub mod corridor;
pub mod geometry;
pub mod hybrid_astar;
pub mod ocp;
pub mod plan;
pub mod reeds_shepp;
pub mod scenes;
pub mod types;
pub mod verify;
pub mod warm_start;
