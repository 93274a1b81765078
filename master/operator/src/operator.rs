//! The scripted operator: a [`ForceSource`] that pushes the joystick the way an operator of the
//! paper's three cases would, from what an operator sees (the delayed vehicle state, the scene,
//! obstacles revealed at t0), with seeded noise.
//!
//! Force model: the human-like hand of [`crate::hand`] (the one the HMM training data come from)
//! pushes `F = |F| (cos alpha, sin alpha)` in the joystick plane, `alpha` measured from axis 1
//! (push forward) toward axis 2 (left), inside the +-`fan_half_angle_rad` fan split into
//! `n_sectors` equal sectors. An intention is a sector: the operator aims at the sector's centre
//! angle, and the hand adds its smooth transitions, dips, drift, coloured noise and tremor; before
//! the first push the stick is released (the hand's released-stick noise).
//!
//! Behaviour per case:
//! - cruise ("straight ahead"): with an even sector count straight ahead is a sector boundary, so
//!   the operator holds the nearest sector centre on the left (+5 degrees with 8 sectors), as a
//!   hand with a few degrees of bias does; it is well below the session's replanning angle;
//! - case 1 (supervise): cruise for the whole run;
//! - case 2 (obstacle discovered at t0): after `reaction_s`, if the revealed obstacle lies ahead,
//!   steer toward the side of it that is shorter to the goal (the sector nearest the bearing of a
//!   bypass point beside the obstacle) for `hold_s`, then push straight again;
//! - case 3 (middle goals added at t0): after `reaction_s`, steer toward the first middle goal
//!   (the sector nearest its bearing) for `hold_s`, then push straight again.
//!
//! The operator is a pure step function over plain data: [`ScriptedOperator::observe`] hands it
//! the newest (delayed) vehicle state, [`ScriptedOperator::force_at`] gives the force at a time.
//! Nothing allocates after construction.

use hir::sectors::sector_of_angle;
use master_core::force_source::{status, ForceReading, ForceSource, HapticCue};
use shared::force_scale::FULL_SCALE_FORCE_N;
use shared::state::FullState;

use crate::hand::{Hand, HandParams, HandTarget};

/// What the operator knows about the scene.
#[derive(Debug, Clone, PartialEq)]
pub struct OperatorScene {
    /// Case id (1 supervise, 2 avoid the revealed obstacle, 3 head for the middle goals).
    pub case_id: u32,
    /// Event time of the case, s.
    pub t0_s: Option<f64>,
    /// Final goal (x, y), m.
    pub goal_xy_m: [f64; 2],
    /// Middle goals (x, y), m, in order.
    pub middle_goals_xy_m: Vec<[f64; 2]>,
    /// Obstacles revealed at t0 (vertices, m).
    pub revealed_obstacles: Vec<Vec<[f64; 2]>>,
}

/// Parameters of the scripted operator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperatorParams {
    /// Wanted magnitude of the push, N (default: the full scale, 20 N = full speed with the
    /// default gains: the operator of the paper's cases asks for the vehicle's top speed).
    pub force_n: f64,
    /// The hand (transitions, noise, released stick).
    pub hand: HandParams,
    /// Time from the event (t0) to the operator's reaction, s.
    pub reaction_s: f64,
    /// How long the operator holds the steering intention, s.
    pub hold_s: f64,
    /// Half angle of the intention fan, rad (paper: 40 degrees).
    pub fan_half_angle_rad: f64,
    /// Sectors in the fan (paper: 8).
    pub n_sectors: usize,
    /// Lateral distance of the bypass point from the obstacle's edge, m.
    pub bypass_margin_m: f64,
    /// The operator only reacts to an obstacle closer than this ahead, m.
    pub react_range_m: f64,
    /// Time before the first push (the operator waits for the plan), s.
    pub start_delay_s: f64,
}

impl Default for OperatorParams {
    fn default() -> Self {
        Self {
            force_n: FULL_SCALE_FORCE_N,
            hand: HandParams::default(),
            reaction_s: 0.3,
            hold_s: 1.2,
            fan_half_angle_rad: 40f64.to_radians(),
            n_sectors: 8,
            bypass_margin_m: 3.5,
            react_range_m: 25.0,
            start_delay_s: 0.2,
        }
    }
}

/// The (delayed) vehicle state the operator sees.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OperatorView {
    /// Rear-axle x, m.
    pub x_m: f64,
    /// Rear-axle y, m.
    pub y_m: f64,
    /// Heading, rad.
    pub theta_rad: f64,
    /// Speed, m/s.
    pub v_mps: f64,
}

impl From<&FullState> for OperatorView {
    /// What the operator's screen shows of a (delayed) vehicle state.
    fn from(s: &FullState) -> Self {
        Self {
            x_m: s.x_m,
            y_m: s.y_m,
            theta_rad: s.theta_rad,
            v_mps: s.v_mps,
        }
    }
}

/// What the operator is doing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OperatorPhase {
    /// Hands off before the first push.
    Waiting,
    /// Pushing straight ahead.
    Cruise,
    /// Holding a steering intention at `alpha_rad` until `until_s`.
    Steer {
        /// Intention angle, rad (+ left).
        alpha_rad: f64,
        /// End of the hold, s.
        until_s: f64,
    },
}

/// The scripted operator (see the module doc).
#[derive(Debug, Clone)]
pub struct ScriptedOperator {
    scene: OperatorScene,
    params: OperatorParams,
    hand: Hand,
    last_t_s: Option<f64>,
    view: Option<OperatorView>,
    phase: OperatorPhase,
    reacted: bool,
    start_ns: Option<u64>,
    last_cue: HapticCue,
}

/// Centre angle of the sector of `n` equal sectors in `[-half, half]` nearest to `alpha`.
pub fn nearest_sector_centre(alpha_rad: f64, n: usize, half_rad: f64) -> f64 {
    let n = n.max(1);
    let width = 2.0 * half_rad / n as f64;
    let k = ((alpha_rad + half_rad) / width)
        .floor()
        .clamp(0.0, (n - 1) as f64);
    -half_rad + (k + 0.5) * width
}

fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let mut r = a.rem_euclid(t);
    if r > std::f64::consts::PI {
        r -= t;
    }
    r
}

impl ScriptedOperator {
    /// A new operator; `seed` drives the hand's noise.
    pub fn new(scene: OperatorScene, params: OperatorParams, seed: u64) -> Self {
        Self {
            scene,
            hand: Hand::new(params.hand, seed),
            params,
            last_t_s: None,
            view: None,
            phase: OperatorPhase::Waiting,
            reacted: false,
            start_ns: None,
            last_cue: HapticCue::default(),
        }
    }

    /// The current phase.
    pub fn phase(&self) -> OperatorPhase {
        self.phase
    }

    /// The direction the operator cruises in (see the module doc), rad.
    pub fn cruise_angle_rad(&self) -> f64 {
        nearest_sector_centre(0.0, self.params.n_sectors, self.params.fan_half_angle_rad)
    }

    /// The operator's true intention now: the sector it aims at, `None` while the stick is
    /// released (the ground truth the decoded intention is scored against).
    pub fn true_intention(&self) -> Option<usize> {
        let p = &self.params;
        let sector = |a: f64| sector_of_angle(a, p.n_sectors.max(1), p.fan_half_angle_rad);
        match self.phase {
            OperatorPhase::Waiting => None,
            OperatorPhase::Cruise => Some(sector(self.cruise_angle_rad())),
            OperatorPhase::Steer { alpha_rad, .. } => Some(sector(alpha_rad)),
        }
    }

    /// The last haptic cue received.
    pub fn last_cue(&self) -> HapticCue {
        self.last_cue
    }

    /// Hands the operator the newest vehicle state it can see (already delayed by the link).
    pub fn observe(&mut self, view: OperatorView) {
        if [view.x_m, view.y_m, view.theta_rad, view.v_mps]
            .iter()
            .all(|v| v.is_finite())
        {
            self.view = Some(view);
        }
    }

    /// Bearing of a point relative to the vehicle heading, rad (+ left).
    fn bearing(&self, v: &OperatorView, p: [f64; 2]) -> f64 {
        wrap((p[1] - v.y_m).atan2(p[0] - v.x_m) - v.theta_rad)
    }

    /// The steering intention for the event of the case, if it applies now.
    fn reaction(&self, v: &OperatorView) -> Option<f64> {
        let p = &self.params;
        match self.scene.case_id {
            2 => {
                let obs = self.scene.revealed_obstacles.first()?;
                if obs.is_empty() {
                    return None;
                }
                let n = obs.len() as f64;
                let c = [
                    obs.iter().map(|q| q[0]).sum::<f64>() / n,
                    obs.iter().map(|q| q[1]).sum::<f64>() / n,
                ];
                let radius = obs
                    .iter()
                    .map(|q| (q[0] - c[0]).hypot(q[1] - c[1]))
                    .fold(0.0, f64::max);
                let dist = (c[0] - v.x_m).hypot(c[1] - v.y_m);
                let ahead = self.bearing(v, c).abs() < std::f64::consts::FRAC_PI_2;
                if !ahead || dist > p.react_range_m + radius {
                    return None;
                }
                // Bypass points beside the obstacle, perpendicular to the line of sight.
                let los = (c[1] - v.y_m).atan2(c[0] - v.x_m);
                let off = radius + p.bypass_margin_m;
                let goal = self.scene.goal_xy_m;
                let side = |s: f64| {
                    let q = [c[0] - s * off * los.sin(), c[1] + s * off * los.cos()];
                    let cost =
                        (q[0] - v.x_m).hypot(q[1] - v.y_m) + (goal[0] - q[0]).hypot(goal[1] - q[1]);
                    (cost, q)
                };
                let (cl, ql) = side(1.0);
                let (cr, qr) = side(-1.0);
                let q = if cl <= cr { ql } else { qr };
                Some(self.bearing(v, q))
            }
            3 => {
                let g = self.scene.middle_goals_xy_m.first()?;
                Some(self.bearing(v, *g))
            }
            _ => None,
        }
    }

    /// Advances the operator to time `t_s` (seconds since the session start) and returns the
    /// hand force `(f1, f2)`, N.
    pub fn force_at(&mut self, t_s: f64) -> (f64, f64) {
        let p = self.params;
        let t_s = if t_s.is_finite() {
            t_s
        } else {
            self.last_t_s.unwrap_or(0.0)
        };
        let dt = self.last_t_s.map_or(0.0, |l| (t_s - l).clamp(0.0, 1.0));
        self.last_t_s = Some(t_s);
        // Phase machine.
        if let OperatorPhase::Waiting = self.phase {
            if t_s >= p.start_delay_s {
                self.phase = OperatorPhase::Cruise;
            }
        }
        if let OperatorPhase::Steer { until_s, .. } = self.phase {
            if t_s >= until_s {
                self.phase = OperatorPhase::Cruise;
            }
        }
        if !self.reacted {
            if let (Some(t0), Some(v)) = (self.scene.t0_s, self.view) {
                if t_s >= t0 + p.reaction_s {
                    self.reacted = true;
                    if let Some(bearing) = self.reaction(&v) {
                        // The sector nearest the bearing, but at least one sector off straight.
                        let width = 2.0 * p.fan_half_angle_rad / p.n_sectors.max(1) as f64;
                        let wanted = if bearing.abs() < 1.5 * width {
                            1.5 * width * bearing.signum()
                        } else {
                            bearing
                        };
                        let alpha =
                            nearest_sector_centre(wanted, p.n_sectors, p.fan_half_angle_rad);
                        self.phase = OperatorPhase::Steer {
                            alpha_rad: alpha,
                            until_s: t_s + p.hold_s,
                        };
                    }
                }
            }
        }
        let target = match self.phase {
            OperatorPhase::Waiting => None,
            OperatorPhase::Cruise => Some(HandTarget {
                magnitude_n: p.force_n,
                angle_rad: self.cruise_angle_rad(),
            }),
            OperatorPhase::Steer { alpha_rad, .. } => Some(HandTarget {
                magnitude_n: p.force_n,
                angle_rad: alpha_rad,
            }),
        };
        let f = self.hand.step(dt, target);
        (f[0], f[1])
    }
}

impl ForceSource for ScriptedOperator {
    fn read(&mut self, now_ns: u64) -> ForceReading {
        let start = *self.start_ns.get_or_insert(now_ns);
        let t_s = now_ns.saturating_sub(start) as f64 * 1e-9;
        let (f1_n, f2_n) = self.force_at(t_s);
        ForceReading {
            f1_n,
            f2_n,
            stamp_ns: now_ns,
            status: status::OK,
        }
    }

    fn send_cue(&mut self, cue: HapticCue, _now_ns: u64) {
        self.last_cue = cue;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene(case_id: u32) -> OperatorScene {
        OperatorScene {
            case_id,
            t0_s: Some(2.0),
            goal_xy_m: [40.0, 0.0],
            middle_goals_xy_m: vec![[10.0, 10.0]],
            // A square 15 m ahead, slightly left of the x axis.
            revealed_obstacles: vec![vec![[14.0, -1.0], [18.0, -1.0], [18.0, 3.0], [14.0, 3.0]]],
        }
    }

    fn run(op: &mut ScriptedOperator, secs: f64) -> Vec<(f64, f64, f64)> {
        let mut out = vec![];
        let mut t = 0.0;
        while t < secs {
            op.observe(OperatorView::default());
            let (f1, f2) = op.force_at(t);
            out.push((t, f1, f2));
            t += 0.02;
        }
        out
    }

    #[test]
    fn supervises_straight_in_case_1() {
        let mut op = ScriptedOperator::new(scene(1), OperatorParams::default(), 1);
        let f = run(&mut op, 6.0);
        for &(t, f1, f2) in &f {
            if t > 0.7 {
                assert!(f1 > 15.0 && f2.abs() < 4.0, "t {t}: {f1} {f2}");
            }
        }
    }

    #[test]
    fn steers_around_the_revealed_obstacle_in_case_2() {
        let mut op = ScriptedOperator::new(scene(2), OperatorParams::default(), 1);
        let f = run(&mut op, 6.0);
        // Before t0: straight. During the hold: a full sector to the right (the obstacle's
        // centre is left of the heading, so the right bypass is shorter to the goal on the x axis),
        // the sector centred at -15 degrees, reached within reaction (0.3 s) + the longest rise
        // (0.3 s) + half a rise of overshoot correction after t0 = 2 s.
        let during: Vec<f64> = f
            .iter()
            .filter(|(t, ..)| *t > 2.75 && *t < 3.4)
            .map(|(_, f1, f2)| f2.atan2(*f1))
            .collect();
        assert!(!during.is_empty());
        // The hand's direction noise: wobble 1.5 degrees and force noise across the push
        // (0.15 N + 3 % of 20 N = 0.75 N, i.e. 0.75 / 20 rad = 2.1 degrees), about 2.6 degrees
        // (0.045 rad) together: the mean sits inside the sector (-20..-10 degrees), and every
        // sample stays right of the cruise sector's centre (-5 degrees is more than 3 sigma away).
        let mean = during.iter().sum::<f64>() / during.len() as f64;
        assert!(
            (-20f64.to_radians()..-10f64.to_radians()).contains(&mean),
            "mean angle {mean}"
        );
        for a in &during {
            assert!(*a < -5f64.to_radians(), "angle {a}");
        }
        let after = f
            .iter()
            .filter(|(t, ..)| *t > 4.0)
            .all(|(_, _, f2)| f2.abs() < 4.0);
        assert!(after);
    }

    #[test]
    fn heads_for_the_middle_goal_in_case_3() {
        let mut op = ScriptedOperator::new(scene(3), OperatorParams::default(), 1);
        let f = run(&mut op, 4.0);
        let a = f
            .iter()
            .find(|(t, ..)| *t > 3.0)
            .map(|(_, f1, f2)| f2.atan2(*f1))
            .unwrap_or(0.0);
        // The goal at 45 degrees left is outside the fan: the leftmost sector (35 degrees).
        assert!((a - 35f64.to_radians()).abs() < 0.1, "angle {a}");
    }

    #[test]
    fn same_seed_same_forces_different_seed_differs() {
        let a = run(
            &mut ScriptedOperator::new(scene(2), OperatorParams::default(), 5),
            3.0,
        );
        let b = run(
            &mut ScriptedOperator::new(scene(2), OperatorParams::default(), 5),
            3.0,
        );
        let c = run(
            &mut ScriptedOperator::new(scene(2), OperatorParams::default(), 6),
            3.0,
        );
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn sector_centres_and_bad_inputs() {
        let h = 40f64.to_radians();
        assert!((nearest_sector_centre(0.01, 8, h) - 5f64.to_radians()).abs() < 1e-12);
        assert!((nearest_sector_centre(-3.0, 8, h) + 35f64.to_radians()).abs() < 1e-12);
        assert!((nearest_sector_centre(3.0, 8, h) - 35f64.to_radians()).abs() < 1e-12);
        let mut op = ScriptedOperator::new(scene(2), OperatorParams::default(), 1);
        op.observe(OperatorView {
            x_m: f64::NAN,
            ..Default::default()
        });
        let (f1, f2) = op.force_at(f64::NAN);
        assert!(f1.is_finite() && f2.is_finite());
    }
}
