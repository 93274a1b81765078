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
