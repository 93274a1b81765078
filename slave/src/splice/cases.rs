//! What the paper's splice cases change at t0, as plain data the slave, the CLI and the benches
//! share.
//!
//! - **Case 2** ("a new obstacle is discovered at t0 = 2.8205 s"): the paper does not say which of
//!   the five obstacles appears. We planned the original once without each obstacle K
//!   (`slave splice --scenario scenarios/paper.toml --case 2 --find-reveal`) and checked which
//!   original crosses obstacle K; see [`CASE2_REVEAL_OBSTACLE`] for the result. The original is
//!   planned without it, it is revealed at t0, and the operator steers around it through a
//!   temporary goal ([`CASE2_TEMP_GOAL`] unless the operator gives one).
//! - **Case 3** ("two middle goals are added at t0 = 2.3797 s"): nothing is revealed; the
//!   intended trajectory passes through the middle goals.

use shared::scenario::{Case, Obstacle, Pose};

use super::error::SpliceError;

/// Index (0-based, in `scenarios/paper.toml` order) of case 2's obstacle revealed at t0.
pub const CASE2_REVEAL_OBSTACLE: usize = 4;

/// The default temporary goal of case 2 (x, y, m): where a scripted operator pushes the vehicle
/// to pass the revealed obstacle; heading from the approach direction (eq. 18 fallback applies).
pub const CASE2_TEMP_GOAL: [f64; 2] = [0.0, 0.0];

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

#[cfg(test)]
mod tests {
    use super::*;
    use shared::scenario::{paper_scenario_path, Scenario};

    #[test]
    fn case2_reveals_one_obstacle_and_case3_adds_middle_goals() {
        let s = Scenario::load(paper_scenario_path()).unwrap();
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
