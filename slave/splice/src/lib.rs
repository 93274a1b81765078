//! Online splicing (paper section 4 from eq. 18 on, Algorithm 2, eq. 20, Fig. 6) and the
//! asynchronous think worker that runs it beside the control loop.
//!
//! Data flow of one think (all pure functions except [`think`]'s worker thread):
//!
//! 1. [`temp_goal`]: the temporary goal of eq. 18 from the operator's force (or the recognised
//!    sector), pulled back along the segment from `X_prev` when it is not feasible.
//! 2. [`intended`]: the intended trajectory, a min-time plan from the state at `t0` (or, stitched,
//!    at `t0 + t_think`) through the temporary goal (or case 3's middle goals) on to the final
//!    goal.
//! 3. [`candidates`]: `N_orig` junction samples on the original and `N_int` on the intended,
//!    both after `t0 + t_think`; the `N_orig x N_int` connectors of eq. 20 solved in parallel
//!    without obstacle constraints, collision-checked, the shortest total time kept. A stitched
//!    intended trajectory planned from the exact state is the splice itself
//!    ([`candidates::stitched_selection`]): no connector.
//! 4. [`integrate`]: original up to the first junction + connector + intended after the second
//!    junction, continuous in the full state `x, y, theta, v, phi, a, omega`.
//! 5. [`think`]: jobs, versions, supersede, deadline, the adoption rule.
//!
//! [`corpus`] records the jobs a session submits and replays them (bench, regression tests).
//!
//! [`cases`] says what the paper's cases 2 and 3 change at t0 (including which obstacle case 2
//! reveals); [`planner_api`] is the seam to the real planner (the [`SplicePlanner`] trait and its
//! implementation on `planner::plan` / `planner::ocp::solve_connector` / `planner::verify`);
//! [`geometry`] holds the small point-versus-polygon helpers. Pure apart from [`think`]'s worker
//! thread: no IPC, recording, CLI or plotting (Fig. 8b is drawn by the `report` crate).

pub mod bound;
pub mod candidates;
pub mod cases;
pub mod corpus;
pub mod error;
pub mod geometry;
pub mod integrate;
pub mod intended;
pub mod planner_api;
pub mod temp_goal;
pub mod think;

pub use candidates::{CandidateReport, SamplingSettings, Selection};
pub use error::SpliceError;
pub use planner_api::SplicePlanner;
pub use temp_goal::{TempGoal, TempGoalInput};
