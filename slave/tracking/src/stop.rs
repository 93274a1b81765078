//! The stop-before-obstacle cap: when a known obstacle blocks the trajectory being tracked (an
//! obstacle revealed after it was planned, and no collision-free splice adopted yet), the
//! vehicle must come to rest before the first colliding point and stay there.
//!
//! [`StopPlan::find`] walks the trajectory from the tracker's reference time in small time steps
//! (at most [`CHECK_STEP_S`] of plan time, a few centimetres of travel), checks the exact
//! footprint rectangle against every known obstacle and the map bounds, and returns the first
//! contact. The stop point lies `margin_m` of path length before that contact. The cap on the
//! speed reference along the path is the braking curve `v_cap(s) = sqrt(2 a_b (s_stop - s))`
//! with `a_b = decel_fraction * a_max`, so the reference comes to rest at the stop point with
//! braking authority to spare (the feedback needs it to absorb tracking lag). The tracker also
//! never moves its reference time past [`StopPlan::tau_stop_s`].
//!
//! Pure functions over plain data; [`StopPlan::find`] allocates the arc-length table once per
//! blocked trajectory (not per control step).

use planner::geometry::{footprint_in_bounds, ObstacleField};
use shared::scenario::{Bounds, Obstacle};
use shared::vehicle::VehicleParams;
use vehicle_model::trajectory::Trajectory;

/// Largest plan-time step between two footprint checks, s (6 cm at 3 m/s).
pub const CHECK_STEP_S: f64 = 0.02;

/// How the stop point is placed and approached.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StopSettings {
    /// Path length kept between the stop point and the first contact, m.
    pub margin_m: f64,
    /// Fraction of `a_max` the speed cap brakes with, in (0, 1].
    pub decel_fraction: f64,
    /// Clearance the trajectory's footprint must keep from every known obstacle, m: a point
    /// closer than this counts as a contact, so a trajectory that cannot keep the planning
    /// clearance margin (the tracking error it leaves room for) is blocked. Default 0 (only an
    /// actual contact blocks).
    #[serde(default)]
    pub required_clearance_m: f64,
}

impl Default for StopSettings {
    fn default() -> Self {
        Self {
            margin_m: 0.5,
            decel_fraction: 0.6,
            required_clearance_m: 0.0,
        }
    }
}

/// Where and how the vehicle stops on a blocked trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct StopPlan {
    /// Plan time of the first footprint contact (or leaving the map), s.
    pub tau_contact_s: f64,
    /// Plan time of the stop point, s (the tracker's reference never passes it).
    pub tau_stop_s: f64,
    /// Path length from `tau_from_s` to the contact, m.
    pub s_contact_m: f64,
    /// Path length from `tau_from_s` to the stop point, m (0: stop where the check started).
    pub s_stop_m: f64,
    /// Deceleration of the speed cap, m/s^2.
    pub decel_mps2: f64,
    /// Index (in the obstacle list given to [`StopPlan::find`]) of the obstacle touched first;
    /// `None` when the footprint leaves the map first.
    pub obstacle: Option<usize>,
    /// (plan time, path length from `tau_from_s`) at every checked step up to the contact.
    arc: Vec<(f64, f64)>,
}

impl StopPlan {
    /// The first contact of `traj` from plan time `tau_from_s` on, and the stop before it;
    /// `None` when the rest of the trajectory is collision-free (or empty). A malformed obstacle
    /// list counts as blocking at `tau_from_s` (stop now): safety does not assume it is free.
    pub fn find(
        traj: &Trajectory,
        tau_from_s: f64,
        vehicle: &VehicleParams,
        obstacles: &[Obstacle],
        bounds: &Bounds,
        settings: &StopSettings,
    ) -> Option<Self> {
        let t_end = traj.samples.last()?.t_s;
        let tau0 = tau_from_s.max(traj.samples.first()?.t_s).min(t_end);
        let decel_mps2 = (settings.decel_fraction.clamp(0.05, 1.0) * vehicle.a_max_mps2).max(1e-3);
        let field = ObstacleField::new(obstacles).ok();
        let mut arc = Vec::with_capacity(((t_end - tau0) / CHECK_STEP_S).ceil() as usize + 2);
        let mut s_m = 0.0;
        let mut prev: Option<(f64, f64)> = None;
        let mut tau = tau0;
        loop {
            let p = traj.sample_at(tau)?;
            if let Some((px, py)) = prev {
                s_m += (p.state.x_m - px).hypot(p.state.y_m - py);
            }
            prev = Some((p.state.x_m, p.state.y_m));
            arc.push((tau, s_m));
            let contact = match &field {
                None => Some(None),
                Some(f) => {
                    let (d, idx) = f.footprint_clearance_m(
                        vehicle,
                        p.state.x_m,
                        p.state.y_m,
                        p.state.theta_rad,
                    );
                    if !footprint_in_bounds(
                        vehicle,
                        bounds,
                        p.state.x_m,
                        p.state.y_m,
                        p.state.theta_rad,
                    ) {
                        Some(None)
                    } else if d <= settings.required_clearance_m.max(0.0) {
                        Some(idx)
                    } else {
                        None
                    }
                }
            };
            if let Some(obstacle) = contact {
                let s_stop_m = (s_m - settings.margin_m.max(0.0)).max(0.0);
                let mut plan = Self {
                    tau_contact_s: tau,
                    tau_stop_s: tau0,
                    s_contact_m: s_m,
                    s_stop_m,
                    decel_mps2,
                    obstacle,
                    arc,
                };
                plan.tau_stop_s = plan.tau_at_s(s_stop_m);
                return Some(plan);
            }
            if tau >= t_end {
                return None;
            }
            tau = (tau + CHECK_STEP_S).min(t_end);
        }
    }

    /// Path length from the start of the check to plan time `tau_s`, m (clamped to the table).
    pub fn s_at_tau(&self, tau_s: f64) -> f64 {
        let k = self.arc.partition_point(|&(t, _)| t <= tau_s);
        match (
            k.checked_sub(1).and_then(|i| self.arc.get(i)),
            self.arc.get(k),
        ) {
            (None, _) => 0.0,
            (Some(&(_, s)), None) => s,
            (Some(&(t0, s0)), Some(&(t1, s1))) => {
                let w = if t1 > t0 {
                    (tau_s - t0) / (t1 - t0)
                } else {
                    0.0
                };
                s0 + w.clamp(0.0, 1.0) * (s1 - s0)
            }
        }
    }

    /// The earliest plan time at which the path length reaches `s_m` (clamped to the table).
    fn tau_at_s(&self, s_m: f64) -> f64 {
        let k = self.arc.partition_point(|&(_, s)| s < s_m);
        match (
            k.checked_sub(1).and_then(|i| self.arc.get(i)),
            self.arc.get(k),
        ) {
            (_, None) => self.arc.last().map_or(0.0, |&(t, _)| t),
            (None, Some(&(t, _))) => t,
            (Some(&(t0, s0)), Some(&(t1, s1))) => {
                let w = if s1 > s0 { (s_m - s0) / (s1 - s0) } else { 0.0 };
                t0 + w.clamp(0.0, 1.0) * (t1 - t0)
            }
        }
    }

    /// Path length left from plan time `tau_s` to the stop point, m (never negative).
    pub fn remaining_m(&self, tau_s: f64) -> f64 {
        (self.s_stop_m - self.s_at_tau(tau_s)).max(0.0)
    }

    /// The speed cap at plan time `tau_s`: `sqrt(2 a_b remaining)`, m/s (0 at and past the stop).
    pub fn speed_cap_mps(&self, tau_s: f64) -> f64 {
        if tau_s >= self.tau_stop_s {
            return 0.0;
        }
        (2.0 * self.decel_mps2 * self.remaining_m(tau_s)).sqrt()
    }

    /// The cap for the tracker at plan time `tau_s`.
    pub fn cap(&self, tau_s: f64) -> SpeedCap {
        SpeedCap {
            v_cap_mps: self.speed_cap_mps(tau_s),
            tau_max_s: self.tau_stop_s,
            remaining_m: self.remaining_m(tau_s),
            decel_mps2: self.decel_mps2,
        }
    }

    /// Whether a vehicle at speed `v_mps` can still stop (at `a_max`) before the contact when
    /// its reference is at `tau_s`.
    pub fn stoppable(&self, tau_s: f64, v_mps: f64, a_max_mps2: f64) -> bool {
        let left = self.s_contact_m - self.s_at_tau(tau_s);
        v_mps * v_mps / (2.0 * a_max_mps2.max(1e-6)) < left
    }
}

/// A cap the tracker applies on top of the operator's speed reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedCap {
    /// Largest reference speed along the path now, m/s.
    pub v_cap_mps: f64,
    /// The reference time never passes this, s.
    pub tau_max_s: f64,
    /// Path length from the reference to the stop point, m (the tracker also brakes the
    /// vehicle itself on this curve, measured from where it is, so tracking lag cannot carry it
    /// past the stop).
    pub remaining_m: f64,
    /// Deceleration of the braking curve, m/s^2.
    pub decel_mps2: f64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::state::{FullState, TrajectorySample};

    /// Straight along +x at a constant 2 m/s from x = -20 for 15 s.
    fn straight() -> Trajectory {
        Trajectory {
            samples: (0..=150)
                .map(|k| {
                    let t = k as f64 * 0.1;
                    TrajectorySample {
                        t_s: t,
                        state: FullState {
                            x_m: -20.0 + 2.0 * t,
                            v_mps: 2.0,
                            ..Default::default()
                        },
                    }
                })
                .collect(),
        }
    }

    fn wall(x0: f64) -> Obstacle {
        let v = vec![[x0, -3.0], [x0 + 1.0, -3.0], [x0 + 1.0, 3.0], [x0, 3.0]];
        Obstacle { vertices: v }
    }

    fn bounds() -> Bounds {
        Bounds::square(25.0)
    }

    #[test]
    fn finds_the_first_contact_and_stops_a_margin_before_it() {
        let veh = VehicleParams::default();
        let traj = straight();
        let st = StopSettings::default();
        let p = StopPlan::find(&traj, 1.0, &veh, &[wall(0.0)], &bounds(), &st).unwrap();
        // The front bumper (rear axle + wheelbase + front overhang) touches x = 0.
        let front = veh.wheelbase_m + veh.front_overhang_m;
        let x_contact = -20.0 + 2.0 * p.tau_contact_s;
        assert!(
            (x_contact + front).abs() < 2.0 * CHECK_STEP_S * 2.0 + 1e-9,
            "contact at rear axle x {x_contact}"
        );
        assert_eq!(p.obstacle, Some(0));
        assert!((p.s_contact_m - p.s_stop_m - st.margin_m).abs() < 1e-9);
        let x_stop = -20.0 + 2.0 * p.tau_stop_s;
        assert!((x_contact - x_stop - st.margin_m).abs() < 1e-6);
        // The cap: zero at the stop, the braking curve before it.
        assert_eq!(p.speed_cap_mps(p.tau_stop_s), 0.0);
        let cap1 = p.speed_cap_mps(1.0);
        let expect = (2.0 * 0.6 * veh.a_max_mps2 * p.s_stop_m).sqrt();
        assert!((cap1 - expect).abs() < 1e-9, "{cap1} vs {expect}");
        assert!(p.stoppable(1.0, 2.0, veh.a_max_mps2));
        assert!(!p.stoppable(p.tau_contact_s - 0.05, 2.0, veh.a_max_mps2));
    }

    #[test]
    fn a_trajectory_that_cannot_keep_the_required_clearance_is_blocked() {
        let veh = VehicleParams::default();
        let traj = straight();
        // A block beside the road: the footprint passes it at a small clearance.
        let half_width = veh.width_m / 2.0;
        let y0 = half_width + 0.2;
        let side = Obstacle {
            vertices: vec![[0.0, y0], [1.0, y0], [1.0, y0 + 1.0], [0.0, y0 + 1.0]],
        };
        let free = StopSettings::default();
        assert!(StopPlan::find(
            &traj,
            0.0,
            &veh,
            std::slice::from_ref(&side),
            &bounds(),
            &free
        )
        .is_none());
        let strict = StopSettings {
            required_clearance_m: 0.3,
            ..StopSettings::default()
        };
        let p = StopPlan::find(
            &traj,
            0.0,
            &veh,
            std::slice::from_ref(&side),
            &bounds(),
            &strict,
        )
        .expect("closer than the required clearance: blocked");
        assert_eq!(p.obstacle, Some(0));
        let loose = StopSettings {
            required_clearance_m: 0.1,
            ..StopSettings::default()
        };
        assert!(StopPlan::find(&traj, 0.0, &veh, &[side], &bounds(), &loose).is_none());
    }

    #[test]
    fn a_free_trajectory_has_no_stop_and_an_obstacle_behind_does_not_block() {
        let veh = VehicleParams::default();
        let traj = straight();
        let st = StopSettings::default();
        assert!(StopPlan::find(&traj, 0.0, &veh, &[], &bounds(), &st).is_none());
        // Wall behind the start of the check (the vehicle has passed it).
        let behind = wall(-18.5);
        assert!(StopPlan::find(&traj, 3.0, &veh, &[behind], &bounds(), &st).is_none());
        assert!(StopPlan::find(&Trajectory::default(), 0.0, &veh, &[], &bounds(), &st).is_none());
    }

    #[test]
    fn contact_closer_than_the_margin_stops_at_once_and_bad_obstacles_block() {
        let veh = VehicleParams::default();
        let traj = straight();
        let st = StopSettings::default();
        // Contact 0.2 m of travel ahead of the check start.
        let front = veh.wheelbase_m + veh.front_overhang_m;
        let x_rear = -20.0 + 2.0 * 5.0;
        let p = StopPlan::find(
            &traj,
            5.0,
            &veh,
            &[wall(x_rear + front + 0.2)],
            &bounds(),
            &st,
        )
        .unwrap();
        assert_eq!(p.s_stop_m, 0.0);
        assert_eq!(p.tau_stop_s, 5.0);
        assert_eq!(p.speed_cap_mps(5.0), 0.0);
        // A degenerate obstacle (two vertices) cannot be checked: stop now.
        let bad = Obstacle {
            vertices: vec![[0.0, 0.0], [1.0, 0.0]],
        };
        let p = StopPlan::find(&traj, 2.0, &veh, &[bad], &bounds(), &st).unwrap();
        assert_eq!(p.tau_contact_s, 2.0);
        assert_eq!(p.speed_cap_mps(2.0), 0.0);
    }
}
