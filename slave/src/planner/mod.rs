//! The trajectory planner (paper section 4 up to eq. 19): hybrid A* warm start, box corridor,
//! minimum-time OCP solved by SQP on clarabel, and an independent verifier.
//!
//! - [`types`]: full state, boxes.
//! - [`geometry`]: exact obstacle / footprint distances on parry2d.
//! - [`verify`]: independent verification of trajectories.

pub mod geometry;
pub mod types;
pub mod verify;
