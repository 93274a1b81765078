//! Independent verification of a trajectory: it does not look at any solver
//! value. It re-integrates the zero-order-hold controls with fine RK4 from every sample and
//! compares with the next sample (the defect), checks every bound of Table 1 at the samples and
//! along the re-integrated motion, and checks the true rectangular footprint (length N + L + M,
//! width W) against every obstacle polygon with parry2d at every sample and at the intermediate
//! re-integrated states, reporting the minimum clearance; with a planning clearance margin
//! ([`VerifyTolerances::clearance_margin_m`]) a footprint closer than the margin is a violation
//! too. The planner hands out nothing that fails here.

use shared::angle::wrap_to_pi;
use shared::scenario::{Bounds, Obstacle};
use shared::vehicle::VehicleParams;
use vehicle_model::bicycle::{rk4_step, BicycleState};
use vehicle_model::trajectory::Trajectory;

use super::geometry::{footprint_in_bounds, ObstacleField};

/// Tolerances of [`verify`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VerifyTolerances {
    /// Largest accepted defect between a sample and the fine re-integration from the previous
    /// sample (max over x, y in m, theta in rad, v in m/s, phi in rad).
    pub max_defect: f64,
    /// Relative slack on the bounds of v, a, phi, omega (1e-6 = one part per million).
    pub bound_rel_slack: f64,
    /// A footprint closer than this to an obstacle counts as a collision, m.
    pub min_clearance_m: f64,
    /// Planning clearance margin, m: a footprint closer than this to an obstacle (but not in
    /// collision) is a [`Violation::BelowMargin`]. 0 = no margin check (only collisions).
    pub clearance_margin_m: f64,
    /// A lower margin near the trajectory's start ([`StartMargin`]; `None`: the margin holds
    /// everywhere).
    pub start_margin: Option<StartMargin>,
    /// Largest travel between two collision checks along the re-integrated motion, m.
    pub check_spacing_m: f64,
    /// Fewest RK4 sub-steps per sample interval.
    pub min_substeps: usize,
}

impl Default for VerifyTolerances {
    fn default() -> Self {
        Self {
            max_defect: 1e-3,
            bound_rel_slack: 1e-6,
            min_clearance_m: 1e-3,
            clearance_margin_m: 0.0,
            start_margin: None,
            check_spacing_m: 0.05,
            min_substeps: 8,
        }
    }
}

/// A clearance margin lowered near the start of a trajectory (a moving start's braking room,
/// see [`crate::plan::PlanOptions::clearance_margin_m`]): `margin_m` for the first `hold_s`
/// seconds, then rising linearly to the full margin over `ramp_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StartMargin {
    /// Margin at the start, m.
    pub margin_m: f64,
    /// How long the start margin holds, s from the trajectory's first sample.
    pub hold_s: f64,
    /// How long the margin then takes to reach the full margin, s.
    pub ramp_s: f64,
}

impl StartMargin {
    /// The margin at `t_s` seconds after the start, for a full margin of `full_m`.
    pub fn at_m(&self, t_s: f64, full_m: f64) -> f64 {
        if self.margin_m >= full_m || t_s >= self.hold_s + self.ramp_s {
            return full_m;
        }
        if t_s <= self.hold_s || self.ramp_s <= 0.0 {
            return self.margin_m.min(full_m);
        }
        self.margin_m + (full_m - self.margin_m) * (t_s - self.hold_s) / self.ramp_s
    }
}

impl VerifyTolerances {
    /// The clearance margin `t_s` seconds after the trajectory's start, m.
    pub fn margin_at_m(&self, t_s: f64) -> f64 {
        self.start_margin.map_or(self.clearance_margin_m, |m| {
            m.at_m(t_s, self.clearance_margin_m)
        })
    }
}

/// One thing the verifier found wrong.
#[derive(Debug, Clone, PartialEq)]
pub enum Violation {
    /// The trajectory is empty, has non-finite values, or its time does not increase strictly.
    Malformed {
        /// Sample index.
        index: usize,
        /// What is wrong.
        what: &'static str,
    },
    /// A bounded quantity (`v_mps`, `phi_rad`, `a_mps2`, `omega_radps`) exceeds its limit.
    BoundExceeded {
        /// Field name.
        field: &'static str,
        /// Time, s.
        t_s: f64,
        /// Value found.
        value: f64,
        /// The limit (absolute value).
        limit: f64,
    },
    /// The footprint overlaps (or comes closer than the tolerance to) an obstacle.
    Collision {
        /// Index of the obstacle.
        obstacle: usize,
        /// Time, s.
        t_s: f64,
        /// Clearance found, m.
        clearance_m: f64,
    },
    /// The footprint keeps less than the planning clearance margin from an obstacle (and is not
    /// in collision).
    BelowMargin {
        /// Index of the obstacle.
        obstacle: usize,
        /// Time, s.
        t_s: f64,
        /// Clearance found, m.
        clearance_m: f64,
        /// The margin, m.
        margin_m: f64,
    },
    /// A footprint corner leaves the map bounds.
    OutOfMap {
        /// Time, s.
        t_s: f64,
        /// Rear-axle x, m.
        x_m: f64,
        /// Rear-axle y, m.
        y_m: f64,
    },
    /// The fine re-integration from sample `interval` misses sample `interval + 1`.
    Defect {
        /// Interval index.
        interval: usize,
        /// Time of the interval's end, s.
        t_s: f64,
        /// Largest state difference.
        value: f64,
    },
    /// The obstacles could not be turned into shapes.
    BadObstacle {
        /// Index of the obstacle.
        index: usize,
    },
}

/// The verifier's findings.
#[derive(Debug, Clone, PartialEq)]
pub struct VerifyReport {
    /// True when there is no violation.
    pub passed: bool,
    /// Largest defect over all intervals.
    pub max_defect: f64,
    /// Smallest footprint-to-obstacle distance over all checked states, m (infinite without
    /// obstacles).
    pub min_clearance_m: f64,
    /// The violations found (at most [`MAX_VIOLATIONS`], first ones in time).
    pub violations: Vec<Violation>,
    /// Per interval (one fewer than the samples; empty when the trajectory is malformed): how
    /// far the footprint comes inside the clearance margin over the interval's checked states,
    /// its end samples included, m (`margin - clearance`; 0 when it keeps the margin).
    pub margin_deficit_m: Vec<f64>,
}

/// Most violations kept in a report.
pub const MAX_VIOLATIONS: usize = 64;

struct Collector {
    violations: Vec<Violation>,
    count: usize,
}

impl Collector {
    fn push(&mut self, v: Violation) {
        self.count += 1;
        if self.violations.len() < MAX_VIOLATIONS {
            self.violations.push(v);
        }
    }
}

/// Verifies `traj` independently (see the module doc).
pub fn verify(
    traj: &Trajectory,
    vehicle: &VehicleParams,
    obstacles: &[Obstacle],
    bounds: &Bounds,
    tol: &VerifyTolerances,
) -> VerifyReport {
    match ObstacleField::new(obstacles) {
        Ok(field) => verify_with_field(traj, vehicle, &field, bounds, tol),
        Err(super::geometry::GeometryError::DegenerateObstacle { index, .. }) => VerifyReport {
            passed: false,
            max_defect: f64::NAN,
            min_clearance_m: f64::NAN,
            violations: vec![Violation::BadObstacle { index }],
            margin_deficit_m: Vec::new(),
        },
    }
}

/// [`verify`] with obstacle shapes built already.
pub fn verify_with_field(
    traj: &Trajectory,
    vehicle: &VehicleParams,
    field: &ObstacleField,
    bounds: &Bounds,
    tol: &VerifyTolerances,
) -> VerifyReport {
    let mut c = Collector {
        violations: Vec::new(),
        count: 0,
    };
    let mut max_defect: f64 = 0.0;
    let mut min_clear = f64::INFINITY;
    let s = &traj.samples;
    if s.is_empty() {
        c.push(Violation::Malformed {
            index: 0,
            what: "empty trajectory",
        });
    }
    for (i, p) in s.iter().enumerate() {
        let vals = [
            p.t_s,
            p.state.x_m,
            p.state.y_m,
            p.state.theta_rad,
            p.state.v_mps,
            p.state.phi_rad,
            p.state.a_mps2,
            p.state.omega_radps,
        ];
        if vals.iter().any(|v| !v.is_finite()) {
            c.push(Violation::Malformed {
                index: i,
                what: "non-finite value",
            });
        }
        if i > 0 && p.t_s.partial_cmp(&s[i - 1].t_s) != Some(std::cmp::Ordering::Greater) {
            c.push(Violation::Malformed {
                index: i,
                what: "time does not increase strictly",
            });
        }
    }
    if c.count > 0 {
        return VerifyReport {
            passed: false,
            max_defect: f64::NAN,
            min_clearance_m: f64::NAN,
            violations: c.violations,
            margin_deficit_m: Vec::new(),
        };
    }
    let slack = 1.0 + tol.bound_rel_slack;
    let t_start_s = s[0].t_s;
    let bound = |c: &mut Collector, field: &'static str, t_s: f64, value: f64, limit: f64| {
        if value.abs() > limit * slack {
            c.push(Violation::BoundExceeded {
                field,
                t_s,
                value,
                limit,
            });
        }
    };
    let mut check_state = |c: &mut Collector, t_s: f64, x: &[f64; 5]| {
        bound(c, "v_mps", t_s, x[3], vehicle.v_max_mps);
        bound(c, "phi_rad", t_s, x[4], vehicle.phi_max_rad);
        if !footprint_in_bounds(vehicle, bounds, x[0], x[1], x[2]) {
            c.push(Violation::OutOfMap {
                t_s,
                x_m: x[0],
                y_m: x[1],
            });
        }
        let (d, idx) = field.footprint_clearance_m(vehicle, x[0], x[1], x[2]);
        min_clear = min_clear.min(d);
        let margin_m = tol.margin_at_m(t_s - t_start_s);
        if d <= tol.min_clearance_m {
            c.push(Violation::Collision {
                obstacle: idx.unwrap_or(0),
                t_s,
                clearance_m: d,
            });
        } else if d < margin_m {
            c.push(Violation::BelowMargin {
                obstacle: idx.unwrap_or(0),
                t_s,
                clearance_m: d,
                margin_m,
            });
        }
        // How far inside the margin (or the contact tolerance, whichever is larger).
        (margin_m.max(tol.min_clearance_m) - d).max(0.0)
    };
    let mut deficit = vec![0.0_f64; s.len().saturating_sub(1)];
    for (k, p) in s.iter().enumerate() {
        let x0 = BicycleState::from(p.state).to_array();
        let at_sample = check_state(&mut c, p.t_s, &x0);
        if let Some(d) = k.checked_sub(1).and_then(|j| deficit.get_mut(j)) {
            *d = d.max(at_sample);
        }
        if let Some(d) = deficit.get_mut(k) {
            *d = d.max(at_sample);
        }
        // The last sample's control is informative only (see `trajectory`), so it is checked
        // only when it drives an interval.
        let Some(q) = s.get(k + 1) else { break };
        bound(&mut c, "a_mps2", p.t_s, p.state.a_mps2, vehicle.a_max_mps2);
        bound(
            &mut c,
            "omega_radps",
            p.t_s,
            p.state.omega_radps,
            vehicle.omega_max_radps,
        );
        let h = q.t_s - p.t_s;
        let travel = p.state.v_mps.abs().max(q.state.v_mps.abs()) * h;
        let m = ((travel / tol.check_spacing_m.max(1e-3)).ceil() as usize)
            .clamp(tol.min_substeps.max(1), 4096);
        let dt = h / m as f64;
        let u = [p.state.a_mps2, p.state.omega_radps];
        let mut x = x0;
        for j in 1..=m {
            x = rk4_step(&x, &u, vehicle.wheelbase_m, dt);
            if j < m {
                let inside = check_state(&mut c, p.t_s + j as f64 * dt, &x);
                deficit[k] = deficit[k].max(inside);
            }
        }
        let xq = BicycleState::from(q.state).to_array();
        let d = (0..5)
            .map(|i| {
                let e = x[i] - xq[i];
                if i == 2 {
                    wrap_to_pi(e).abs()
                } else {
                    e.abs()
                }
            })
            .fold(0.0, f64::max);
        max_defect = max_defect.max(d);
        if d > tol.max_defect {
            c.push(Violation::Defect {
                interval: k,
                t_s: q.t_s,
                value: d,
            });
        }
    }
    VerifyReport {
        passed: c.count == 0,
        max_defect,
        min_clearance_m: min_clear,
        violations: c.violations,
        margin_deficit_m: deficit,
    }
}

/// Collision-only check (used by the splicer for candidates): the footprint rectangle against
/// every obstacle polygon and the map bounds at every sample and at linearly interpolated points
/// between samples (no more than 5 cm of travel apart). False on any contact, on leaving the map,
/// on an empty or malformed trajectory, or on a degenerate obstacle.
pub fn collision_free(
    traj: &Trajectory,
    vehicle: &VehicleParams,
    obstacles: &[Obstacle],
    bounds: &Bounds,
) -> bool {
    clear_by(traj, vehicle, obstacles, bounds, 0.0)
}

/// [`collision_free`] with room to spare: true when the footprint stays more than `margin_m`
/// from every obstacle along `traj` (same sampling), inside the map, on a well-formed
/// trajectory. `margin_m = 0` is [`collision_free`].
pub fn clear_by(
    traj: &Trajectory,
    vehicle: &VehicleParams,
    obstacles: &[Obstacle],
    bounds: &Bounds,
    margin_m: f64,
) -> bool {
    let Ok(field) = ObstacleField::new(obstacles) else {
        return false;
    };
    min_clearance_with_field(traj, vehicle, &field, bounds).is_some_and(|d| d > margin_m)
}

/// Smallest footprint-to-obstacle distance along `traj` (samples and linearly interpolated
/// points at most 5 cm of travel apart), m; `None` when the trajectory is empty or malformed or
/// the footprint leaves the map. Infinite without obstacles.
pub fn min_clearance_with_field(
    traj: &Trajectory,
    vehicle: &VehicleParams,
    field: &ObstacleField,
    bounds: &Bounds,
) -> Option<f64> {
    const SPACING_M: f64 = 0.05;
    let s = &traj.samples;
    if s.is_empty() {
        return None;
    }
    let mut min_d = f64::INFINITY;
    let mut check = |x: f64, y: f64, th: f64| -> bool {
        let finite = x.is_finite() && y.is_finite() && th.is_finite();
        if !(finite && footprint_in_bounds(vehicle, bounds, x, y, th)) {
            return false;
        }
        min_d = min_d.min(field.footprint_clearance_m(vehicle, x, y, th).0);
        true
    };
    let p0 = &s[0];
    if !check(p0.state.x_m, p0.state.y_m, p0.state.theta_rad) {
        return None;
    }
    for w in s.windows(2) {
        let (p, q) = (&w[0], &w[1]);
        if q.t_s.partial_cmp(&p.t_s) != Some(std::cmp::Ordering::Greater) {
            return None;
        }
        let dist = (q.state.x_m - p.state.x_m).hypot(q.state.y_m - p.state.y_m);
        let dth = wrap_to_pi(q.state.theta_rad - p.state.theta_rad);
        // Heading change sweeps the bumper corners by up to ~3 m per radian.
        let m = (((dist + 3.0 * dth.abs()) / SPACING_M).ceil() as usize).clamp(1, 100_000);
        for j in 1..=m {
            let f = j as f64 / m as f64;
            if !check(
                p.state.x_m + f * (q.state.x_m - p.state.x_m),
                p.state.y_m + f * (q.state.y_m - p.state.y_m),
                p.state.theta_rad + f * dth,
            ) {
                return None;
            }
        }
    }
    Some(min_d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::state::{FullState, TrajectorySample};

    fn bounds() -> Bounds {
        Bounds::square(25.0)
    }

    /// A consistent trajectory: accelerate from rest along +x, integrated with the model.
    fn straight(n: usize, dt: f64, a: f64) -> Trajectory {
        let v = VehicleParams::default();
        let mut x = [-10.0, 0.0, 0.0, 0.0, 0.0];
        let mut samples = Vec::new();
        for k in 0..=n {
            samples.push(TrajectorySample {
                t_s: k as f64 * dt,
                state: FullState::from_model(x, [a, 0.0]),
            });
            for _ in 0..50 {
                x = rk4_step(&x, &[a, 0.0], v.wheelbase_m, dt / 50.0);
            }
        }
        Trajectory { samples }
    }

    fn square(cx: f64, cy: f64, h: f64) -> Obstacle {
        Obstacle {
            vertices: vec![
                [cx - h, cy - h],
                [cx + h, cy - h],
                [cx + h, cy + h],
                [cx - h, cy + h],
            ],
        }
    }

    #[test]
    fn consistent_trajectory_passes() {
        let v = VehicleParams::default();
        let t = straight(20, 0.1, 1.0);
        let r = verify(
            &t,
            &v,
            &[square(-8.0, 10.0, 2.0)],
            &bounds(),
            &VerifyTolerances::default(),
        );
        assert!(r.passed, "{r:?}");
        assert!(r.max_defect < 1e-6);
        // Closest approach: footprint top edge y = 0.971 vs square bottom y = 8.
        assert!(
            (r.min_clearance_m - (8.0 - 0.971)).abs() < 1e-9,
            "{}",
            r.min_clearance_m
        );
        assert!(collision_free(
            &t,
            &v,
            &[square(-8.0, 10.0, 2.0)],
            &bounds()
        ));
    }

    #[test]
    fn margin_deficit_is_reported_per_interval() {
        let v = VehicleParams::default();
        // Accelerating along +x, 2 s; the footprint's top edge is at y = 0.971. A post 0.3 m
        // above it far ahead: the late samples pass it at 0.3 m, the early ones far from it.
        let t = straight(20, 0.1, 1.0);
        let post = Obstacle {
            vertices: vec![[-4.0, 1.271], [-3.6, 1.271], [-3.6, 1.671], [-4.0, 1.671]],
        };
        let field = ObstacleField::new(std::slice::from_ref(&post)).unwrap();
        let tol = VerifyTolerances {
            clearance_margin_m: 0.5,
            ..Default::default()
        };
        let r = verify_with_field(&t, &v, &field, &bounds(), &tol);
        assert_eq!(r.margin_deficit_m.len(), t.samples.len() - 1);
        assert!(!r.passed);
        assert!(r
            .violations
            .iter()
            .all(|x| matches!(x, Violation::BelowMargin { .. })));
        let clearance = |k: usize| {
            let s = &t.samples[k].state;
            field.footprint_clearance_m(&v, s.x_m, s.y_m, s.theta_rad).0
        };
        let (mut dips, mut clear) = (0, 0);
        for (k, d) in r.margin_deficit_m.iter().enumerate() {
            // At least what the end samples show.
            let ends = (0.5 - clearance(k)).max(0.5 - clearance(k + 1)).max(0.0);
            assert!(*d >= ends - 1e-12, "interval {k}: {d} < {ends}");
            assert!(*d <= 0.5 - r.min_clearance_m + 1e-12, "interval {k}: {d}");
            if clearance(k).min(clearance(k + 1)) >= 0.6 {
                // Parallel motion far from the post: no dip in between either.
                assert_eq!(*d, 0.0, "interval {k}");
                clear += 1;
            }
            if *d > 0.0 {
                dips += 1;
            }
        }
        assert!(dips > 0 && clear > 0, "dips {dips}, clear {clear}");
        assert!(
            (r.margin_deficit_m.iter().copied().fold(0.0, f64::max) - (0.5 - r.min_clearance_m))
                .abs()
                < 1e-12
        );
        // Without a margin nothing is inside it.
        let r0 = verify_with_field(&t, &v, &field, &bounds(), &VerifyTolerances::default());
        assert!(r0.passed, "{r0:?}");
        assert!(r0.margin_deficit_m.iter().all(|d| *d == 0.0));
    }

    #[test]
    fn planted_collision_between_samples_is_caught() {
        let v = VehicleParams::default();
        // Two samples 2 s apart; at 1 s the car passes x = -9 + ..., the obstacle sits between
        // the two sample poses, touching neither of them.
        let t = straight(1, 4.0, 0.7); // x: -10 -> -4.4, v: 0 -> 2.8
        let obstacle = square(-5.9, 0.0, 0.2);
        let field = ObstacleField::new(std::slice::from_ref(&obstacle)).unwrap();
        for p in &t.samples {
            assert!(!field.footprint_collides(&v, p.state.x_m, p.state.y_m, p.state.theta_rad));
        }
        let r = verify(
            &t,
            &v,
            std::slice::from_ref(&obstacle),
            &bounds(),
            &VerifyTolerances::default(),
        );
        assert!(!r.passed);
        assert!(
            r.violations
                .iter()
                .any(|x| matches!(x, Violation::Collision { obstacle: 0, .. })),
            "{r:?}"
        );
        assert_eq!(r.min_clearance_m, 0.0);
        assert!(!collision_free(&t, &v, &[obstacle], &bounds()));
    }

    #[test]
    fn defects_bounds_and_map_are_caught() {
        let v = VehicleParams::default();
        let mut t = straight(20, 0.1, 1.0);
        t.samples[10].state.y_m += 0.01;
        t.samples[5].state.omega_radps = 0.9;
        let r = verify(&t, &v, &[], &bounds(), &VerifyTolerances::default());
        assert!(
            r.violations
                .iter()
                .any(|x| matches!(x, Violation::Defect { interval: 9, .. })),
            "{r:?}"
        );
        assert!(r.violations.iter().any(|x| matches!(
            x,
            Violation::BoundExceeded { field: "omega_radps", value, .. } if *value == 0.9
        )));
        let small = Bounds {
            x_min: -11.0,
            x_max: -6.0,
            y_min: -5.0,
            y_max: 5.0,
        };
        let r = verify(
            &straight(20, 0.1, 1.0),
            &v,
            &[],
            &small,
            &VerifyTolerances::default(),
        );
        assert!(
            r.violations
                .iter()
                .any(|x| matches!(x, Violation::OutOfMap { .. })),
            "{r:?}"
        );
        assert!(!collision_free(&straight(20, 0.1, 1.0), &v, &[], &small));
    }

    #[test]
    fn malformed_input_is_reported_not_panicked() {
        let v = VehicleParams::default();
        let r = verify(
            &Trajectory::default(),
            &v,
            &[],
            &bounds(),
            &VerifyTolerances::default(),
        );
        assert!(!r.passed && matches!(r.violations[0], Violation::Malformed { .. }));
        let mut t = straight(3, 0.1, 0.0);
        t.samples[2].t_s = t.samples[1].t_s;
        t.samples[3].state.x_m = f64::NAN;
        let r = verify(&t, &v, &[], &bounds(), &VerifyTolerances::default());
        assert_eq!(r.violations.len(), 2);
        assert!(!collision_free(&t, &v, &[], &bounds()));
        let bad = Obstacle {
            vertices: vec![[0.0, 0.0]],
        };
        let r = verify(
            &straight(3, 0.1, 0.0),
            &v,
            &[bad],
            &bounds(),
            &VerifyTolerances::default(),
        );
        assert_eq!(r.violations, vec![Violation::BadObstacle { index: 0 }]);
    }
}
