//! The intended trajectory (eq. 19 with the human's goal): a min-time, collision-free plan from
//! the current trajectory's state at `t0` through the temporary goal (or case 3's middle goals)
//! and on to the final goal, so the vehicle always holds a complete route.
//!
//! The start is the current trajectory's first node at or after `t0` (a planner node, so its
//! full state is dynamically consistent); the result is returned in the current trajectory's
//! time base, starting at that node's time.
//!
//! The intended trajectory's own start never becomes part of the integrated trajectory (the
//! connectors join the original to a *later* node of the intended trajectory), so when the
//! planner cannot start from the exact moving state, relaxed starts at the same pose are tried in
//! order ([`StartRelaxation`]): the exact full state, then `a = omega = 0`, then also `phi = 0`,
//! then at rest. The one used is reported.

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

/// Which start state the intended plan used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum StartRelaxation {
    /// The node's exact full state.
    Exact,
    /// The node's state with `a = omega = 0`.
    NoControl,
    /// Also `phi = 0`.
    StraightWheels,
    /// At rest at the node's pose.
    AtRest,
}

impl StartRelaxation {
    /// All relaxations, strictest first.
    pub const ALL: [StartRelaxation; 4] = [
        StartRelaxation::Exact,
        StartRelaxation::NoControl,
        StartRelaxation::StraightWheels,
        StartRelaxation::AtRest,
    ];

    /// `exact` relaxed by this step.
    pub fn apply(self, exact: FullState) -> FullState {
        match self {
            StartRelaxation::Exact => exact,
            StartRelaxation::NoControl => FullState {
                a_mps2: 0.0,
                omega_radps: 0.0,
                ..exact
            },
            StartRelaxation::StraightWheels => FullState {
                a_mps2: 0.0,
                omega_radps: 0.0,
                phi_rad: 0.0,
                ..exact
            },
            StartRelaxation::AtRest => FullState::at_rest(exact.x_m, exact.y_m, exact.theta_rad),
        }
    }
}

/// An intended trajectory and where it leaves the current one.
#[derive(Debug, Clone, PartialEq)]
pub struct Intended {
    /// The intended trajectory in the current trajectory's time base.
    pub trajectory: Trajectory,
    /// Index of the node of the current trajectory it starts from.
    pub start_index: usize,
    /// The start state used.
    pub start: StartRelaxation,
    /// Leading via poses dropped as unreachable from the moving start (see [`reachable_via`]).
    pub dropped_via: usize,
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
    let exact = FullState::from_sample(node);
    let (via, dropped_via) = reachable_via(planner.vehicle().a_max_mps2, &exact, via);
    let via = via.as_slice();
    let mut last_err = None;
    let mut found = None;
    for relax in StartRelaxation::ALL {
        if deadline.is_some_and(|d| Instant::now() > d) {
            break;
        }
        let req = IntendedRequest {
            start: relax.apply(exact),
            via,
            goal: FullState::at_rest(goal.x, goal.y, goal.theta),
            obstacles,
            bounds,
            deadline,
        };
        match planner.intended(&req) {
            Ok(t) => {
                found = Some((t, relax));
                break;
            }
            Err(e) => {
                tracing::debug!(?relax, error = %e, "intended plan failed");
                last_err = Some(e);
            }
        }
    }
    let (planned, relax) = match (found, last_err) {
        (Some(x), _) => x,
        (None, Some(source)) => return Err(SpliceError::Intended { t0_s, source }),
        (None, None) => return Err(SpliceError::Cancelled { stage: "intended" }),
    };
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
        start: relax,
        dropped_via,
    })
}

/// `via` without the leading poses that lie within the braking distance `v^2 / (2 a_max)` of the
/// moving start (at most the first `via.len()`), and how many were dropped. Such a pose (an
/// eq. 18 temporary goal from a small force, measured from the vehicle, which may lie behind the
/// node at t0) cannot be reached without stopping and reversing, which the min-time OCP from the
/// moving start does not solve; the operator's direction is then honoured by the next change.
pub fn reachable_via(a_max_mps2: f64, start: &FullState, via: &[Pose]) -> (Vec<Pose>, usize) {
    let brake_m = if a_max_mps2 > 0.0 {
        start.v_mps * start.v_mps / (2.0 * a_max_mps2)
    } else {
        0.0
    };
    let dropped = via
        .iter()
        .take_while(|p| (p.x - start.x_m).hypot(p.y - start.y_m) <= brake_m)
        .count();
    (via[dropped..].to_vec(), dropped)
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
        assert_eq!(out.dropped_via, 0);
        let e = plan_intended(&p, &Trajectory::default(), 1.0, &via, goal, &[], &b, None);
        assert!(matches!(e, Err(SpliceError::InvalidInput { .. })));
    }

    #[test]
    fn splice_drops_only_leading_via_within_the_braking_distance() {
        let start = FullState {
            v_mps: 2.0,
            ..FullState::at_rest(0.0, 0.0, 0.0)
        };
        let pose = |x: f64| Pose {
            x,
            y: 0.0,
            theta: 0.0,
        };
        // Braking distance 2^2 / (2 * 2) = 1 m.
        let via = [pose(0.1), pose(-0.5), pose(3.0), pose(0.2)];
        let (kept, dropped) = reachable_via(2.0, &start, &via);
        assert_eq!(dropped, 2);
        assert_eq!(kept, vec![pose(3.0), pose(0.2)]);
        // At rest nothing is dropped; a far first via keeps everything.
        let rest = FullState::at_rest(0.0, 0.0, 0.0);
        assert_eq!(reachable_via(2.0, &rest, &via).1, 0);
        assert_eq!(reachable_via(2.0, &start, &via[2..]).1, 0);
        assert_eq!(reachable_via(0.0, &start, &via).1, 0);
    }
}
