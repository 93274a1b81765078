//! The trajectory planner (paper section 4 up to eq. 19): hybrid A* warm start, box corridor,
//! minimum-time OCP solved by SQP on clarabel, and an independent verifier.
//!
//! - [`types`]: full state, boxes.

pub mod ocp;
pub mod types;
