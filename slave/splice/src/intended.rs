//! The intended trajectory (eq. 19 with the human's goal): a min-time, collision-free plan from
//! a state of the current trajectory through the temporary goal (or case 3's middle goals) and
//! on to the final goal, so the vehicle always holds a complete route.
//!
//! Where it starts is an [`IntendedStart`]: at the event (the current trajectory's first node at
//! or after `t0`, a planner node, so its full state is dynamically consistent; the paper's
//! reading, [`plan_intended`]), or stitched at `t0 + t_think` (the current trajectory's exact
//! state there, integrated from the preceding node with its held control;
//! [`plan_intended_stitched`]). The result is returned in the current trajectory's time base,
//! starting at the start state's time.
//!
//! The operator's direction is honoured even for a small force: a temporary goal closer to that
//! start node than its braking distance plus [`PUSH_MARGIN_M`] is pushed along the operator's
//! direction to that reach instead of being dropped ([`reachable_via`] states the rule; the
//! outcome is [`ViaAdjustment`], written to `splice.json`). This push is a safety rule of ours, not
//! the paper's: with the paper's gains eq. 18's reach (`0.2 s x 0.15 (m/s)/N x 20 N = 0.6 m`, the axis-1 admittance gain at the full scale) is
//! below the 2.25 m braking distance at `v_max`, so it overrides eq. 18 whenever the vehicle
//! moves fast (the session counts it, `IntentionChangeRec::eq18_pushed`). Eq. 18's `X_prev` is
//! the same node ([`plan_start_pose`]), so the temporary goal is measured from where the plan
//! starts.
//!
//! At the event, the intended trajectory's own start never becomes part of the integrated
//! trajectory (the connectors join the original to a *later* node of the intended trajectory).
//! Stitched, an intended trajectory from the exact state *is* a splice: the vehicle drives the
//! original up to `t0 + t_think` and the intended trajectory from there, with no jump and no
//! connector ([`super::think`]). Either way, when the planner cannot start from the exact moving
//! state, relaxed starts at the same pose are tried in order ([`StartRelaxation`]): the exact full
//! state, then `a = omega = 0`, then also `phi = 0`, then at rest. The one used is reported (a
//! relaxed stitched start needs connectors like an event start).

use std::time::Instant;

use planner::geometry::ObstacleField;
use planner::plan::nearest_free;
use shared::scenario::{Bounds, Obstacle, Pose};
use shared::state::FullState;
use shared::vehicle::VehicleParams;
use vehicle_model::trajectory::Trajectory;

use super::error::SpliceError;
use super::geometry::pose_is_clear;
use super::planner_api::{IntendedRequest, SplicePlanner};

/// Index of the first sample at or after `t_s` (the last one when `t_s` is past the end).
/// `None` for an empty trajectory or a non-finite time.
pub fn node_at_or_after(traj: &Trajectory, t_s: f64) -> Option<usize> {
    if traj.samples.is_empty() || !t_s.is_finite() {
        return None;
    }
    let k = traj.samples.partition_point(|s| s.t_s < t_s - 1e-9);
    Some(k.min(traj.samples.len() - 1))
}

/// The pose of the plan's start node for an event at `t0_s`: eq. 18's `X_prev` (the node the
/// intended plan starts from, see the module doc). `None` as [`node_at_or_after`].
pub fn plan_start_pose(current: &Trajectory, t0_s: f64) -> Option<Pose> {
    let s = &current.samples[node_at_or_after(current, t0_s)?];
    Some(Pose {
        x: s.state.x_m,
        y: s.state.y_m,
        theta: s.state.theta_rad,
    })
}

/// Where the think's intended plan starts on the current trajectory (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum IntendedStart {
    /// At the event: the current trajectory's first node at or after `t0` (the paper's
    /// Algorithm 2 as we read it). The splice is one of the N_orig x N_int connectors from the
    /// original to the intended trajectory.
    #[default]
    AtEvent,
    /// Stitched at `t0 + t_think`, the earliest junction: the current trajectory's exact state
    /// there (trajectory stitching, as receding-horizon planners for road vehicles start each
    /// plan from the state the previous one reaches when the computation ends). Planned from the
    /// exact state, the intended trajectory is the splice itself and no connector is solved;
    /// from a relaxed start, the connectors join as at the event.
    Stitched,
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
    /// What happened to the temporary goal (see [`reachable_via`]).
    pub via_adjustment: ViaAdjustment,
}

/// Plans the intended trajectory from the event, [`IntendedStart::AtEvent`] (see the module doc).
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
    let node = current.samples[start_index];
    let req = IntendedFrom {
        node,
        start_index,
        t0_s,
    };
    plan_intended_from(planner, req, via, goal, obstacles, bounds, deadline)
}

/// The stitch time of a job at `t0_s` with think budget `t_think_s`: `t0 + t_think`, at most the
/// current trajectory's end (an event near the goal stitches at the end).
pub fn stitch_time_s(current: &Trajectory, t0_s: f64, t_think_s: f64) -> f64 {
    (t0_s + t_think_s).min(current.end_time_s())
}

/// Plans the intended trajectory stitched at `t_stitch_s` (`t0 + t_think`, [`stitch_time_s`]),
/// [`IntendedStart::Stitched`]: from the current trajectory's exact state there
/// ([`super::candidates::junction_at`]). `start_index` of the result is the node at or before
/// the stitch.
#[allow(clippy::too_many_arguments)]
pub fn plan_intended_stitched<P: SplicePlanner + ?Sized>(
    planner: &P,
    current: &Trajectory,
    t_stitch_s: f64,
    via: &[Pose],
    goal: Pose,
    obstacles: &[Obstacle],
    bounds: &Bounds,
    deadline: Option<Instant>,
) -> Result<Intended, SpliceError> {
    let junction =
        super::candidates::junction_at(current, t_stitch_s, planner.vehicle().wheelbase_m)
            .ok_or_else(|| SpliceError::InvalidInput {
                what: format!(
                    "intended: the current trajectory ({:.3}-{:.3} s) has no state at the stitch \
                     t0 + t_think = {t_stitch_s} s",
                    current.start_time_s(),
                    current.end_time_s()
                ),
            })?;
    let req = IntendedFrom {
        node: junction.sample,
        start_index: junction.node,
        t0_s: t_stitch_s,
    };
    plan_intended_from(planner, req, via, goal, obstacles, bounds, deadline)
}

/// The start of [`plan_intended_from`]: the state (with its time) and its node index.
struct IntendedFrom {
    node: shared::state::TrajectorySample,
    start_index: usize,
    t0_s: f64,
}

fn plan_intended_from<P: SplicePlanner + ?Sized>(
    planner: &P,
    from: IntendedFrom,
    via: &[Pose],
    goal: Pose,
    obstacles: &[Obstacle],
    bounds: &Bounds,
    deadline: Option<Instant>,
) -> Result<Intended, SpliceError> {
    let IntendedFrom {
        node,
        start_index,
        t0_s,
    } = from;
    let exact = node.state;
    let (via, via_adjustment) = reachable_via(planner.vehicle(), obstacles, bounds, &exact, via);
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
        match planner.splice_intended(&req) {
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
        via_adjustment,
    })
}

/// Margin added to the braking distance when a temporary goal is pushed (see [`reachable_via`]), m.
pub const PUSH_MARGIN_M: f64 = 1.0;

/// How far beyond the required reach the push searches for a collision-free pose, m.
pub const PUSH_SEARCH_M: f64 = 3.0;

/// Step of that search, m.
pub const PUSH_STEP_M: f64 = 0.05;

/// Ray steps between the poses from which the push's fallback searches a free pose sideways
/// (every 0.25 m with [`PUSH_STEP_M`] = 0.05 m).
pub const PUSH_FALLBACK_STRIDE: usize = 5;

/// Largest sideways move of a pushed pose that is not clear on the ray itself, m.
pub const PUSH_MOVE_M: f64 = 1.0;

/// What [`reachable_via`] did to the first via pose (the temporary goal). Reported in
/// `splice.json`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub enum ViaAdjustment {
    /// It was reachable as given (or there was no via pose).
    Kept,
    /// It lay closer to the plan's start node than the braking distance plus
    /// [`PUSH_MARGIN_M`] and was moved along its heading (the operator's direction).
    Pushed {
        /// The pose as given.
        from: Pose,
        /// The pose planned through.
        to: Pose,
        /// Its distance from the plan's start node before the push, m.
        distance_before_m: f64,
        /// ... and after, m.
        distance_after_m: f64,
        /// Braking distance `v^2 / (2 a_max)` at the start node, m.
        braking_m: f64,
    },
    /// Too close, and no collision-free pose within [`PUSH_SEARCH_M`] beyond the required reach
    /// along the operator's direction: dropped (the intended plan goes straight to the next via
    /// pose or the goal).
    Dropped {
        /// The pose as given.
        from: Pose,
        /// Braking distance at the start node, m.
        braking_m: f64,
    },
}

/// Braking distance `v^2 / (2 a_max)` at speed `v_mps`, m (0 without a positive `a_max`).
pub fn braking_distance_m(vehicle: &VehicleParams, v_mps: f64) -> f64 {
    if vehicle.a_max_mps2 > 0.0 {
        v_mps * v_mps / (2.0 * vehicle.a_max_mps2)
    } else {
        0.0
    }
}

/// The smallest distance from the plan's start node (speed `v_mps`) at which a temporary goal
/// is kept as given: the braking distance plus [`PUSH_MARGIN_M`]; a closer one is pushed
/// ([`reachable_via`]), m.
pub fn push_reach_m(vehicle: &VehicleParams, v_mps: f64) -> f64 {
    braking_distance_m(vehicle, v_mps) + PUSH_MARGIN_M
}

/// The via poses the intended plan passes, with the first one (the temporary goal of eq. 18)
/// made reachable from the moving start node.
///
/// Rule: with `b = v^2 / (2 a_max)` the braking distance at the plan's start node, a first via
/// pose closer than `r = b + PUSH_MARGIN_M` to that node cannot be passed without stopping and
/// reversing (which the min-time OCP from the moving start does not plan; dropping it would make
/// a small operator force do nothing). It is pushed along its own heading
/// (the operator's direction `psi` of eq. 18: the temporary goal's heading is its approach
/// direction) to distance `r` from the start node: `X = start + r (cos psi, sin psi)`. If that
/// footprint is not collision-free (double-circle model, obstacles inflated by R, map bounds),
/// the first clear point farther along the ray (steps of [`PUSH_STEP_M`], up to
/// [`PUSH_SEARCH_M`] beyond `r`) is used; if no ray point is clear (close to an obstacle the
/// double-circle model is conservative), the first ray point whose nearest free pose (same
/// heading, at most [`PUSH_MOVE_M`] away, [`planner::plan::nearest_free`]) still lies at
/// least `r` from the start node; if there is none, the pose is dropped (reported). Later via
/// poses (case 3's middle goals) are never moved.
pub fn reachable_via(
    vehicle: &VehicleParams,
    obstacles: &[Obstacle],
    bounds: &Bounds,
    start: &FullState,
    via: &[Pose],
) -> (Vec<Pose>, ViaAdjustment) {
    let Some(first) = via.first() else {
        return (Vec::new(), ViaAdjustment::Kept);
    };
    let braking_m = braking_distance_m(vehicle, start.v_mps);
    let reach_m = push_reach_m(vehicle, start.v_mps);
    let distance_before_m = (first.x - start.x_m).hypot(first.y - start.y_m);
    if distance_before_m >= reach_m || !first.theta.is_finite() {
        return (via.to_vec(), ViaAdjustment::Kept);
    }
    let (sin, cos) = first.theta.sin_cos();
    let steps = (PUSH_SEARCH_M / PUSH_STEP_M).ceil() as usize;
    let on_ray = |k: usize| {
        let d = reach_m + k as f64 * PUSH_STEP_M;
        Pose {
            x: start.x_m + d * cos,
            y: start.y_m + d * sin,
            theta: first.theta,
        }
    };
    let dist = |p: &Pose| (p.x - start.x_m).hypot(p.y - start.y_m);
    let pushed = (0..=steps)
        .map(on_ray)
        .find(|p| pose_is_clear(vehicle, obstacles, bounds, [p.x, p.y, p.theta], 0.0))
        .or_else(|| {
            // Near obstacles (the double-circle model is conservative) no ray pose may be clear:
            // then the nearest free pose (same heading) within PUSH_MOVE_M of a ray pose, as the
            // planner itself moves a colliding middle goal, provided it keeps the reach.
            // The ray poses of this fallback are PUSH_FALLBACK_STRIDE steps apart: each
            // `nearest_free` that finds nothing checks ~13,000 poses, and at every 5 cm the
            // failing search costs a session's think ~140 ms.
            let field = ObstacleField::new(obstacles).ok()?;
            (0..=steps)
                .step_by(PUSH_FALLBACK_STRIDE)
                .map(on_ray)
                .find_map(|p| {
                    let (q, _) =
                        nearest_free(vehicle, &field, bounds, [p.x, p.y, p.theta], PUSH_MOVE_M)?;
                    let q = Pose {
                        x: q[0],
                        y: q[1],
                        theta: q[2],
                    };
                    (dist(&q) >= reach_m).then_some(q)
                })
        })
        .map(|p| (p, dist(&p)));
    match pushed {
        Some((to, d)) => {
            let mut out = via.to_vec();
            out[0] = to;
            (
                out,
                ViaAdjustment::Pushed {
                    from: *first,
                    to,
                    distance_before_m,
                    distance_after_m: d,
                    braking_m,
                },
            )
        }
        None => (
            via[1..].to_vec(),
            ViaAdjustment::Dropped {
                from: *first,
                braking_m,
            },
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner_api::test_support::{lerp_trajectory, LerpPlanner};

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
        assert_eq!(out.via_adjustment, ViaAdjustment::Kept);
        let e = plan_intended(&p, &Trajectory::default(), 1.0, &via, goal, &[], &b, None);
        assert!(matches!(e, Err(SpliceError::InvalidInput { .. })));
    }

    fn pose(x: f64, y: f64, theta: f64) -> Pose {
        Pose { x, y, theta }
    }

    fn open_bounds() -> Bounds {
        Bounds {
            x_min: -30.0,
            x_max: 30.0,
            y_min: -30.0,
            y_max: 30.0,
        }
    }

    #[test]
    fn a_temp_goal_within_the_braking_distance_is_pushed_along_the_operator_direction() {
        let v = VehicleParams::default();
        // 3 m/s, a_max 2 m/s^2: braking 2.25 m, reach 3.25 m.
        let start = FullState {
            v_mps: 3.0,
            ..FullState::at_rest(1.0, 2.0, 0.0)
        };
        let theta = 0.6f64;
        let near = pose(1.0 + 0.5 * theta.cos(), 2.0 + 0.5 * theta.sin(), theta);
        let later = pose(20.0, 5.0, 0.0);
        let (kept, adj) = reachable_via(&v, &[], &open_bounds(), &start, &[near, later]);
        let ViaAdjustment::Pushed {
            to,
            distance_before_m,
            distance_after_m,
            braking_m,
            ..
        } = adj
        else {
            panic!("not pushed: {adj:?}");
        };
        assert!((braking_m - 2.25).abs() < 1e-12);
        assert!((distance_before_m - 0.5).abs() < 1e-12);
        assert!((distance_after_m - (2.25 + PUSH_MARGIN_M)).abs() < 1e-12);
        // Along the operator's direction, from the start node, heading kept.
        let d = (to.x - 1.0).hypot(to.y - 2.0);
        assert!((d - distance_after_m).abs() < 1e-12);
        assert!(((to.y - 2.0).atan2(to.x - 1.0) - theta).abs() < 1e-12);
        assert_eq!(to.theta, theta);
        assert_eq!(kept, vec![to, later], "later via poses are never moved");
    }

    #[test]
    fn a_far_temp_goal_is_kept_and_a_blocked_push_moves_on_or_drops() {
        let v = VehicleParams::default();
        let start = FullState {
            v_mps: 2.0,
            ..FullState::at_rest(0.0, 0.0, 0.0)
        };
        // Braking 1 m, reach 2 m: a goal 2.5 m ahead is kept as given.
        let far = [pose(2.5, 0.0, 0.0)];
        assert_eq!(
            reachable_via(&v, &[], &open_bounds(), &start, &far),
            (far.to_vec(), ViaAdjustment::Kept)
        );
        // At rest the reach is the margin only.
        let rest = FullState::at_rest(0.0, 0.0, 0.0);
        let (k, adj) = reachable_via(&v, &[], &open_bounds(), &rest, &[pose(0.2, 0.0, 0.0)]);
        assert!(matches!(adj, ViaAdjustment::Pushed { .. }));
        assert!((k[0].x - PUSH_MARGIN_M).abs() < 1e-12);
        // An obstacle beside the ray at the required reach (the rear disk, R = 1.52 m, touches
        // it until the rear axle passes x = 4.4 m): the push goes on to the first clear pose.
        let block = Obstacle {
            vertices: vec![[2.5, 1.0], [3.5, 1.0], [3.5, 2.0], [2.5, 2.0]],
        };
        let near = [pose(0.3, 0.0, 0.0)];
        let (k, adj) = reachable_via(
            &v,
            std::slice::from_ref(&block),
            &open_bounds(),
            &start,
            &near,
        );
        match adj {
            ViaAdjustment::Pushed {
                distance_after_m, ..
            } => {
                assert!(distance_after_m > 4.0, "{distance_after_m}");
                assert!(pose_is_clear(
                    &v,
                    std::slice::from_ref(&block),
                    &open_bounds(),
                    [k[0].x, k[0].y, 0.0],
                    0.0
                ));
            }
            other => panic!("{other:?}"),
        }
        // A wall along the whole search: dropped, and reported.
        let wall = Obstacle {
            vertices: vec![[1.5, -6.0], [9.0, -6.0], [9.0, 6.0], [1.5, 6.0]],
        };
        let (k, adj) = reachable_via(&v, &[wall], &open_bounds(), &start, &near);
        assert!(k.is_empty());
        assert!(matches!(adj, ViaAdjustment::Dropped { .. }), "{adj:?}");
        assert_eq!(
            reachable_via(&v, &[], &open_bounds(), &start, &[]),
            (Vec::new(), ViaAdjustment::Kept)
        );
    }

    #[test]
    fn a_push_next_to_an_obstacle_takes_the_nearest_free_pose_beyond_the_reach() {
        let v = VehicleParams::default();
        let start = FullState {
            v_mps: 2.0,
            ..FullState::at_rest(0.0, 0.0, 0.0)
        };
        // A rail 1.2 m left of the whole ray: no ray pose keeps its disks R = 1.52 m away, a pose
        // 0.4 m to the right does.
        let rail = Obstacle {
            vertices: vec![[-5.0, 1.2], [15.0, 1.2], [15.0, 1.6], [-5.0, 1.6]],
        };
        let rail = std::slice::from_ref(&rail);
        let (k, adj) = reachable_via(&v, rail, &open_bounds(), &start, &[pose(0.3, 0.0, 0.0)]);
        match adj {
            ViaAdjustment::Pushed {
                to,
                distance_after_m,
                ..
            } => {
                assert!(
                    distance_after_m >= 1.0 + PUSH_MARGIN_M,
                    "{distance_after_m}"
                );
                assert!(to.y < -0.3 && to.y > -PUSH_MOVE_M, "{to:?}");
                assert!(pose_is_clear(
                    &v,
                    rail,
                    &open_bounds(),
                    [to.x, to.y, 0.0],
                    0.0
                ));
                assert_eq!(k, vec![to]);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_small_force_bends_the_intended_trajectory_instead_of_doing_nothing() {
        // Moving at 2 m/s along x; the operator pushes left with a tiny reach (0.3 m).
        let p = LerpPlanner::default();
        let moving = |x: f64| FullState {
            v_mps: 2.0,
            ..FullState::at_rest(x, 0.0, 0.0)
        };
        let cur = lerp_trajectory(moving(0.0), moving(20.0), 40);
        let start = plan_start_pose(&cur, 1.0).unwrap();
        let psi = start.theta + 0.7;
        let small = pose(start.x + 0.3 * psi.cos(), start.y + 0.3 * psi.sin(), psi);
        let goal = pose(20.0, 0.0, 0.0);
        let out = plan_intended(&p, &cur, 1.0, &[small], goal, &[], &open_bounds(), None).unwrap();
        assert!(matches!(out.via_adjustment, ViaAdjustment::Pushed { .. }));
        // The intended trajectory leaves the straight line towards the operator's side.
        let max_y = out
            .trajectory
            .samples
            .iter()
            .map(|s| s.state.y_m)
            .fold(f64::MIN, f64::max);
        assert!(
            max_y > (1.0 + PUSH_MARGIN_M) * psi.sin() - 1e-9,
            "max y {max_y}"
        );
    }
}
