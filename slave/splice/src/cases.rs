//! What the paper's splice cases change at t0, as plain data the slave, the CLI and the benches
//! share.
//!
//! - **Case 2** ("a new obstacle is discovered at t0 = 2.8205 s"): the paper does not say which of
//!   the five obstacles appears. The revealed obstacle must be one that the original, planned
//!   without it, crosses after t0 and that is clear of the vehicle until t0; `slave splice
//!   --scenario scenarios/paper.toml --case 2 --find-reveal` plans the original once without each
//!   obstacle K and checks (results in `docs/splice/README.md`). Obstacle 4 is touched from
//!   t = 0: the published start pose overlaps it (0.167 m^2, see `scenarios/paper.toml`), so it
//!   cannot be "discovered" at t0 with the rear-axle pose convention (the intended plan from
//!   inside it fails). Obstacle 5, the slab across the direct route, is the one the original
//!   planned without it crosses after t0, so case 2 reveals **obstacle 5** (index 4). The
//!   original is planned without it, it is revealed at t0, and the operator steers around it
//!   through a temporary goal ([`CASE2_TEMP_GOAL`] unless the operator gives one).
//! - **Case 3** ("two middle goals are added at t0 = 2.3797 s"): nothing is revealed; the
//!   intended trajectory passes through the middle goals.

use std::sync::Arc;

use shared::scenario::{Bounds, Case, Obstacle, Pose, Scenario};
use shared::state::FullState;
use vehicle_model::trajectory::Trajectory;

use super::error::SpliceError;
use super::planner_api::{IntendedRequest, SplicePlanner};
use super::temp_goal::{farthest_feasible_on_segment, TempGoal};
use super::think::Job;
use super::SamplingSettings;

/// Index (0-based, in `scenarios/paper.toml` order; obstacle 5 in 1-based numbering) of case 2's
/// obstacle revealed at t0 (see the module doc for why).
pub const CASE2_REVEAL_OBSTACLE: usize = 4;

/// The default temporary goal of case 2 (x, y, m): where a scripted operator pushes the vehicle
/// at t0, north along the east side of obstacle 4 towards the gap above obstacle 5; heading from
/// the approach direction (eq. 18 fallback applies).
pub const CASE2_TEMP_GOAL: [f64; 2] = [15.0, -4.0];

/// What a case changes at t0.
#[derive(Debug, Clone, PartialEq)]
pub struct SpliceCase {
    /// Event time, s.
    pub t0_s: f64,
    /// Obstacles the original is planned with.
    pub known_before: Vec<Obstacle>,
    /// Obstacles known after t0.
    pub all: Vec<Obstacle>,
    /// Index into `all` of the revealed obstacle.
    pub revealed: Option<usize>,
    /// Middle goals the intended trajectory must pass (case 3), before any temporary goal.
    pub middle_goals: Vec<Pose>,
}

/// The obstacle a case reveals at t0 by default: [`CASE2_REVEAL_OBSTACLE`] for case 2, none
/// otherwise.
pub fn default_reveal(case: &Case) -> Option<usize> {
    (case.id == 2).then_some(CASE2_REVEAL_OBSTACLE)
}

impl SpliceCase {
    /// The obstacles the vehicle knows at time `t_s`: the revealed one appears at `t0_s`.
    pub fn obstacles_at(&self, t_s: f64) -> &[Obstacle] {
        if t_s >= self.t0_s {
            &self.all
        } else {
            &self.known_before
        }
    }
}

/// The splice setup of `case`: case 2 reveals `reveal` (normally [`CASE2_REVEAL_OBSTACLE`]),
/// a case with middle goals adds them; every splice case needs `t0_s`.
pub fn splice_case(case: &Case, reveal: Option<usize>) -> Result<SpliceCase, SpliceError> {
    let t0_s = case.t0_s.ok_or_else(|| SpliceError::InvalidInput {
        what: format!("case {} has no t0_s: nothing to splice", case.id),
    })?;
    splice_case_at(case, reveal, t0_s)
}

/// [`splice_case`] with the event at `t0_s` instead of the case's own `t0_s`.
pub fn splice_case_at(
    case: &Case,
    reveal: Option<usize>,
    t0_s: f64,
) -> Result<SpliceCase, SpliceError> {
    if !t0_s.is_finite() || t0_s < 0.0 {
        return Err(SpliceError::InvalidInput {
            what: format!("case {}: t0_s = {t0_s} must be finite and >= 0", case.id),
        });
    }
    if let Some(k) = reveal {
        if k >= case.obstacles.len() {
            return Err(SpliceError::InvalidInput {
                what: format!(
                    "case {}: reveal obstacle {k} does not exist ({} obstacles)",
                    case.id,
                    case.obstacles.len()
                ),
            });
        }
    }
    let known_before = case
        .obstacles
        .iter()
        .enumerate()
        .filter(|(k, _)| Some(*k) != reveal)
        .map(|(_, o)| o.clone())
        .collect();
    Ok(SpliceCase {
        t0_s,
        known_before,
        all: case.obstacles.clone(),
        revealed: reveal,
        middle_goals: case.middle_goals.clone(),
    })
}

/// Plans the original of a splice case: from the case's start to its goal, at rest at both
/// ends, around the obstacles known before t0, with `planner`'s initial-plan options (what the
/// vehicle drives until t0).
pub fn plan_original<P: SplicePlanner + ?Sized>(
    planner: &P,
    case: &Case,
    known_before: &[Obstacle],
    bounds: &Bounds,
) -> Result<Trajectory, SpliceError> {
    let (s, g) = (case.start, case.goal);
    planner
        .intended(&IntendedRequest {
            start: FullState::at_rest(s.x, s.y, s.theta),
            via: &[],
            goal: FullState::at_rest(g.x, g.y, g.theta),
            obstacles: known_before,
            bounds,
            deadline: None,
        })
        .map_err(|source| SpliceError::Original {
            case: case.id,
            source,
        })
}

/// The scripted operator's force at case 2's t0, N, in the joystick frame (axis 1 forward,
/// axis 2 left): `full_scale_n` at the centre of the intention sector (of `n_sectors` across
/// the `+-half_angle_rad` fan) nearest the bearing from `x_prev` to [`CASE2_TEMP_GOAL`], as the
/// scripted operator steers toward a bypass point (`operator::ScriptedOperator`). `slave splice
/// --case 2` turns it into the temporary goal with eq. 18. `None` without sectors.
pub fn case2_scripted_force_n(
    x_prev: Pose,
    full_scale_n: f64,
    half_angle_rad: f64,
    n_sectors: usize,
) -> Option<[f64; 2]> {
    let bearing = (CASE2_TEMP_GOAL[1] - x_prev.y).atan2(CASE2_TEMP_GOAL[0] - x_prev.x);
    let rel = shared::angle::wrap_to_pi(bearing - x_prev.theta);
    let alpha = (0..n_sectors)
        .filter_map(|k| super::temp_goal::sector_angle_rad(k, n_sectors, half_angle_rad))
        .min_by(|a, b| (a - rel).abs().total_cmp(&(b - rel).abs()))?;
    Some([full_scale_n * alpha.cos(), full_scale_n * alpha.sin()])
}

/// Case 2's think as the think benches time it (`slave splice --case 2 --temp-goal 15,-4`):
/// the original planned without [`CASE2_REVEAL_OBSTACLE`], the obstacle revealed at the paper's
/// t0, and the temporary goal [`CASE2_TEMP_GOAL`] measured from eq. 18's `X_prev` (the intended
/// plan's start node, [`super::intended::plan_start_pose`]) through the segment fallback.
#[derive(Debug, Clone)]
pub struct Case2Think {
    /// The job (version 1, no deadline).
    pub job: Job,
    /// The temporary goal used.
    pub temp_goal: TempGoal,
}

/// Builds [`Case2Think`] for `scenario` (the paper's scenario file) with `planner`'s
/// initial-plan options for the original.
pub fn case2_think<P: SplicePlanner + ?Sized>(
    scenario: &Scenario,
    planner: &P,
    sampling: SamplingSettings,
) -> Result<Case2Think, SpliceError> {
    let case = scenario.case(2).map_err(|e| SpliceError::InvalidInput {
        what: format!("scenario: {e}"),
    })?;
    let sc = splice_case(case, Some(CASE2_REVEAL_OBSTACLE))?;
    let original = plan_original(planner, case, &sc.known_before, &scenario.bounds)?;
    let at_t0 = super::intended::plan_start_pose(&original, sc.t0_s).ok_or_else(|| {
        SpliceError::InvalidInput {
            what: "case 2: the original trajectory is empty".into(),
        }
    })?;
    let temp_goal = farthest_feasible_on_segment(
        [at_t0.x, at_t0.y],
        at_t0.theta,
        CASE2_TEMP_GOAL,
        &scenario.vehicle,
        &sc.all,
        &scenario.bounds,
    )?;
    Ok(Case2Think {
        job: Job {
            version: 1,
            t0_s: sc.t0_s,
            current: Arc::new(original),
            via: vec![temp_goal.pose],
            goal: case.goal,
            obstacles: Arc::new(sc.all),
            bounds: scenario.bounds,
            sampling,
            deadline_ns: None,
        },
        temp_goal,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::scenario::Scenario;

    #[test]
    fn case2_reveals_one_obstacle_and_case3_adds_middle_goals() {
        let s = Scenario::paper().unwrap();
        let c2 = splice_case(s.case(2).unwrap(), Some(CASE2_REVEAL_OBSTACLE)).unwrap();
        assert_eq!((c2.known_before.len(), c2.all.len()), (4, 5));
        assert!(!c2.known_before.contains(&c2.all[CASE2_REVEAL_OBSTACLE]));
        assert!((c2.t0_s - 2.8205).abs() < 1e-12);
        assert_eq!(c2.obstacles_at(2.8).len(), 4);
        assert_eq!(c2.obstacles_at(2.8205).len(), 5);
        let c3 = splice_case(s.case(3).unwrap(), None).unwrap();
        assert_eq!((c3.known_before.len(), c3.middle_goals.len()), (5, 2));
        assert!(splice_case(s.case(1).unwrap(), None).is_err());
        assert!(splice_case(s.case(2).unwrap(), Some(9)).is_err());
    }
}
