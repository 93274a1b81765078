//! The intended trajectory (eq. 19 with the human's goal): a min-time, collision-free plan from
//! the current trajectory's state at `t0` through the temporary goal (or case 3's middle goals)
//! and on to the final goal, so the vehicle always holds a complete route.
//!
//! The start is the current trajectory's first node at or after `t0` (a planner node, so its
//! full state is dynamically consistent); the result is returned in the current trajectory's
//! time base, starting at that node's time.

use std::time::Instant;

use shared::scenario::{Bounds, Obstacle, Pose};

use super::error::SpliceError;
use super::planner_api::{IntendedRequest, SplicePlanner};
use crate::planner::types::FullState;
use crate::trajectory::Trajectory;

/// Index of the first sample at or after `t_s` (the last one when `t_s` is past the end).
/// `None` for an empty trajectory or a non-finite time.
pub fn node_at_or_after(traj: &Trajectory, t_s: f64) -> Option<usize> {
    if traj.samples.is_empty() || !t_s.is_finite() {
        return None;
    }
    let k = traj.samples.partition_point(|s| s.t_s < t_s - 1e-9);
    Some(k.min(traj.samples.len() - 1))
}

/// An intended trajectory and where it leaves the current one.
#[derive(Debug, Clone, PartialEq)]
pub struct Intended {
    /// The intended trajectory in the current trajectory's time base.
    pub trajectory: Trajectory,
    /// Index of the node of the current trajectory it starts from.
    pub start_index: usize,
}

/// Plans the intended trajectory (see the module doc).
#[allow(clippy::too_many_arguments)]
pub fn plan_intended<P: SplicePlanner + ?Sized>(
    planner: &P,
    current: &Trajectory,
    t0_s: f64,
    via: &[Pose],
    goal: Pose,
    obstacles: &[Obstacle],
    bounds: &Bounds,
    deadline: Option<Instant>,
) -> Result<Intended, SpliceError> {
    let start_index = node_at_or_after(current, t0_s).ok_or_else(|| SpliceError::InvalidInput {
        what: format!(
            "intended: no node of the current trajectory ({} samples) at t0 = {t0_s}",
            current.samples.len()
        ),
    })?;
    let node = &current.samples[start_index];
    let req = IntendedRequest {
        start: FullState::from_sample(node),
        via,
        goal: FullState::at_rest(goal.x, goal.y, goal.theta),
        obstacles,
        bounds,
        deadline,
    };
    let planned = planner
        .intended(&req)
        .map_err(|source| SpliceError::Intended { t0_s, source })?;
    if planned.samples.len() < 2 {
        return Err(SpliceError::InvalidInput {
            what: format!(
                "intended: the planner returned {} samples",
                planned.samples.len()
            ),
        });
    }
    let shift = node.t_s - planned.start_time_s();
    Ok(Intended {
        trajectory: planned.shifted(shift),
        start_index,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::splice::planner_api::test_support::{lerp_trajectory, LerpPlanner};

    #[test]
    fn starts_at_the_node_after_t0_in_the_current_time_base() {
        let p = LerpPlanner::default();
        let cur = lerp_trajectory(
            FullState::at_rest(0.0, 0.0, 0.0),
            FullState::at_rest(10.0, 0.0, 0.0),
            20,
        );
        let b = Bounds {
            x_min: -20.0,
            x_max: 20.0,
            y_min: -20.0,
            y_max: 20.0,
        };
        let via = [Pose {
            x: 5.0,
            y: 3.0,
            theta: 0.5,
        }];
        let goal = Pose {
            x: 10.0,
            y: 0.0,
            theta: 0.0,
        };
        let out = plan_intended(&p, &cur, 1.1, &via, goal, &[], &b, None).unwrap();
        let node = &cur.samples[out.start_index];
        assert!(node.t_s >= 1.1 && cur.samples[out.start_index - 1].t_s < 1.1);
        assert_eq!(out.trajectory.samples[0], *node);
        let e = plan_intended(&p, &Trajectory::default(), 1.0, &via, goal, &[], &b, None);
        assert!(matches!(e, Err(SpliceError::InvalidInput { .. })));
    }
}
