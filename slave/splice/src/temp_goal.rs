//! The temporary goal of eq. 18, `X_temp = X_prev + dt * k_f * F`, and its fallback.
//!
//! The paper gives only the formula; what each symbol is here (every choice the caller makes is
//! a field of [`TempGoalInput`]):
//! - `X_prev` is the pose the caller passes ([`TempGoalInput::x_prev`]). The session and
//!   `slave splice` pass the node the intended plan starts from
//!   ([`super::intended::plan_start_pose`]: the current trajectory's first node at or after the
//!   event), so the temporary goal is measured from where the plan starts; the session can
//!   instead pass that trajectory's pose predicted `dt` ahead (`session::params::XPrevRule`).
//! - `F` is the operator's force vector in the joystick frame (axis 1 forward, axis 2 left; the
//!   instantaneous force of the command whose decoding committed the intention change, not a
//!   filtered one). [`Eq18Direction::ForceVector`] (eq. 18 as written) rotates it into the world
//!   frame by the heading of `X_prev`: `psi = theta + atan2(f2, f1)`.
//!   [`Eq18Direction::SectorCentre`] (a deviation, kept as an option) takes the direction from
//!   the recognised HMM sector instead: `psi = theta + sector_angle_rad` (see
//!   [`sector_angle_rad`] for the paper's 80 degree fan split into equal sectors).
//! - The **reach** is `dt * k_f * |F|` in both: the distance covered during `dt` at the
//!   admittance speed `k_f |F|` (eq. 1), `k_f` in (m/s)/N, `dt` in s (the caller's measured
//!   delay; the session uses the round trip, see `session::params::IntentParams`).
//! - So `X_temp = X_prev + dt * k_f * |F| * (cos psi, sin psi)`.
//! - Feasible means the double-circle footprint at `X_temp` with the heading of the approach
//!   direction (from `X_prev` towards `X_temp`) keeps both disk centres at least `R` from every
//!   obstacle (obstacles inflated by `R`) and inside the map bounds. If `X_temp` is not feasible the
//!   segment from `X_prev` to `X_temp` is scanned from its far end back towards the vehicle in
//!   steps of at most [`SEGMENT_STEP_M`]; the farthest feasible point wins (the paper: "finds a
//!   suitable intermediate target point on the connection line"). If none is feasible the
//!   result is [`SpliceError::NoFeasibleTempGoal`].
//!
//! A goal closer than the braking distance is then pushed by the intended plan (a safety rule of
//! ours, [`super::intended::reachable_via`]), not here.

use shared::scenario::{Bounds, Obstacle, Pose};
use shared::vehicle::VehicleParams;

use super::error::SpliceError;
use super::geometry::pose_is_clear;

/// Largest step of the fallback scan along the segment, m.
pub const SEGMENT_STEP_M: f64 = 0.05;

/// Where eq. 18's direction comes from (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum Eq18Direction {
    /// The force vector, rotated from the joystick frame into the world frame by the heading
    /// (eq. 18 as written).
    #[default]
    ForceVector,
    /// The centre of the recognised intention sector (the force only gives the reach).
    SectorCentre,
}

/// Inputs of eq. 18.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TempGoalInput {
    /// `X_prev`: rear-axle pose the goal is measured from (position and the heading that
    /// rotates the force into the world frame).
    pub x_prev: Pose,
    /// Centre angle of the recognised intention sector relative to the heading, rad (+ = left);
    /// used by [`Eq18Direction::SectorCentre`].
    pub sector_angle_rad: f64,
    /// Operator force `F = (f1, f2)` in the joystick frame (axis 1 forward, axis 2 left), N.
    pub force_n: [f64; 2],
    /// dt of eq. 18, s.
    pub delay_s: f64,
    /// k_f of eq. 18, (m/s)/N.
    pub k_f_mps_per_n: f64,
    /// Where the direction comes from.
    pub direction: Eq18Direction,
}

impl TempGoalInput {
    /// The reach of eq. 18 before any fallback, `dt * k_f * |F|`, m.
    pub fn reach_m(&self) -> f64 {
        self.delay_s * self.k_f_mps_per_n * self.force_n[0].hypot(self.force_n[1])
    }

    /// The world-frame direction of eq. 18, rad.
    pub fn direction_rad(&self) -> f64 {
        match self.direction {
            Eq18Direction::ForceVector => {
                self.x_prev.theta + self.force_n[1].atan2(self.force_n[0])
            }
            Eq18Direction::SectorCentre => self.x_prev.theta + self.sector_angle_rad,
        }
    }
}

/// A temporary goal and how it was found.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TempGoal {
    /// The goal pose: position on the segment, heading of the approach direction.
    pub pose: Pose,
    /// The point eq. 18 asked for (before any fallback), m.
    pub requested_xy_m: [f64; 2],
    /// Position of the chosen point on the segment, 0 = vehicle, 1 = requested point.
    pub fraction: f64,
    /// True when the requested point was infeasible and the segment search moved it.
    pub fell_back: bool,
}

/// Centre angle of sector `state` of `n_states` equal sectors spanning `[-half, +half]`, rad.
/// Sector 0 is the rightmost; angles grow to the left. `None` for `state >= n_states`.
pub fn sector_angle_rad(state: usize, n_states: usize, half_angle_rad: f64) -> Option<f64> {
    if state >= n_states || !half_angle_rad.is_finite() {
        return None;
    }
    let width = 2.0 * half_angle_rad / n_states as f64;
    Some(-half_angle_rad + (state as f64 + 0.5) * width)
}

/// Eq. 18 with the fallback described in the module doc.
pub fn temporary_goal(
    input: &TempGoalInput,
    vehicle: &VehicleParams,
    obstacles: &[Obstacle],
    bounds: &Bounds,
) -> Result<TempGoal, SpliceError> {
    let fields = [
        ("x_prev.x", input.x_prev.x),
        ("x_prev.y", input.x_prev.y),
        ("x_prev.theta", input.x_prev.theta),
        ("sector_angle_rad", input.sector_angle_rad),
        ("force_n[0]", input.force_n[0]),
        ("force_n[1]", input.force_n[1]),
        ("delay_s", input.delay_s),
        ("k_f_mps_per_n", input.k_f_mps_per_n),
    ];
    if let Some((name, value)) = fields.iter().find(|(_, v)| !v.is_finite()) {
        return Err(SpliceError::InvalidInput {
            what: format!("temporary goal: {name} = {value} is not finite"),
        });
    }
    if input.delay_s < 0.0 || input.k_f_mps_per_n < 0.0 {
        return Err(SpliceError::InvalidInput {
            what: format!(
                "temporary goal: delay_s = {} and k_f_mps_per_n = {} must be >= 0",
                input.delay_s, input.k_f_mps_per_n
            ),
        });
    }
    let reach_m = input.reach_m();
    let psi = input.direction_rad();
    let to = [
        input.x_prev.x + reach_m * psi.cos(),
        input.x_prev.y + reach_m * psi.sin(),
    ];
    farthest_feasible_on_segment(
        [input.x_prev.x, input.x_prev.y],
        input.x_prev.theta,
        to,
        vehicle,
        obstacles,
        bounds,
    )
}

/// The farthest feasible point on the segment `from -> to` (see the module doc). The heading is
/// the approach direction, or `fallback_heading_rad` when the segment is shorter than 1 mm.
pub fn farthest_feasible_on_segment(
    from: [f64; 2],
    fallback_heading_rad: f64,
    to: [f64; 2],
    vehicle: &VehicleParams,
    obstacles: &[Obstacle],
    bounds: &Bounds,
) -> Result<TempGoal, SpliceError> {
    if !(from.iter().chain(to.iter()).all(|v| v.is_finite()) && fallback_heading_rad.is_finite()) {
        return Err(SpliceError::InvalidInput {
            what: format!("temporary goal segment {from:?} -> {to:?} is not finite"),
        });
    }
    let d = [to[0] - from[0], to[1] - from[1]];
    let len = (d[0] * d[0] + d[1] * d[1]).sqrt();
    let heading = if len < 1e-3 {
        fallback_heading_rad
    } else {
        d[1].atan2(d[0])
    };
    let steps = (len / SEGMENT_STEP_M).ceil().max(1.0) as usize;
    for k in (0..=steps).rev() {
        let s = k as f64 / steps as f64;
        let p = [from[0] + s * d[0], from[1] + s * d[1]];
        if pose_is_clear(vehicle, obstacles, bounds, [p[0], p[1], heading], 0.0) {
            return Ok(TempGoal {
                pose: Pose {
                    x: p[0],
                    y: p[1],
                    theta: heading,
                },
                requested_xy_m: to,
                fraction: s,
                fell_back: k != steps,
            });
        }
    }
    Err(SpliceError::NoFeasibleTempGoal {
        from_x_m: from[0],
        from_y_m: from[1],
        to_x_m: to[0],
        to_y_m: to[1],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::clearance_m;

    fn bounds() -> Bounds {
        Bounds::square(25.0)
    }

    /// Sector rule, a 10 N push straight ahead: reach 0.5 s x 2 (m/s)/N x 10 N = 10 m.
    fn input(sector: f64) -> TempGoalInput {
        TempGoalInput {
            x_prev: Pose {
                x: 0.0,
                y: 0.0,
                theta: 0.0,
            },
            sector_angle_rad: sector,
            force_n: [10.0, 0.0],
            delay_s: 0.5,
            k_f_mps_per_n: 2.0,
            direction: Eq18Direction::SectorCentre,
        }
    }

    #[test]
    fn eq18_goal_follows_the_force_direction_in_the_world_frame_and_scales_with_dt_and_kf() {
        let v = VehicleParams::default();
        let base = TempGoalInput {
            x_prev: Pose {
                x: 1.0,
                y: -2.0,
                theta: 0.4,
            },
            // The sector is deliberately not the force's direction: the force wins.
            sector_angle_rad: -0.6,
            force_n: [8.0, 6.0],
            delay_s: 0.2,
            k_f_mps_per_n: 0.1,
            direction: Eq18Direction::ForceVector,
        };
        let goal = |i: &TempGoalInput| {
            let g = temporary_goal(i, &v, &[], &bounds()).unwrap();
            assert!(!g.fell_back);
            [g.pose.x - i.x_prev.x, g.pose.y - i.x_prev.y]
        };
        // X_temp - X_prev = dt k_f R(theta) F: 0.2 x 0.1 x |(8, 6)| = 0.2 m at theta + atan2(6, 8).
        let d = goal(&base);
        let psi = 0.4 + 6f64.atan2(8.0);
        assert!((d[0] - 0.2 * psi.cos()).abs() < 1e-12 && (d[1] - 0.2 * psi.sin()).abs() < 1e-12);
        // Rotating the force by 90 degrees (same sector) rotates the goal by 90 degrees.
        let turned = goal(&TempGoalInput {
            force_n: [-6.0, 8.0],
            ..base
        });
        assert!((turned[0] + d[1]).abs() < 1e-12 && (turned[1] - d[0]).abs() < 1e-12);
        // Linear in dt and in k_f.
        for (dt, kf) in [(0.6, 0.1), (0.2, 1.2), (0.45, 0.15)] {
            let g = goal(&TempGoalInput {
                delay_s: dt,
                k_f_mps_per_n: kf,
                ..base
            });
            let scale = dt * kf / (0.2 * 0.1);
            assert!((g[0] - scale * d[0]).abs() < 1e-12 && (g[1] - scale * d[1]).abs() < 1e-12);
        }
        // The sector option ignores the force's direction.
        let s = goal(&TempGoalInput {
            direction: Eq18Direction::SectorCentre,
            ..base
        });
        assert!((s[1].atan2(s[0]) - (0.4 - 0.6)).abs() < 1e-12);
        assert!((s[0].hypot(s[1]) - 0.2).abs() < 1e-12);
    }

    #[test]
    fn eq18_direction_is_heading_plus_sector_and_reach_is_dt_kf_f() {
        let v = VehicleParams::default();
        let mut i = input(0.3);
        i.x_prev.theta = 0.5;
        let g = temporary_goal(&i, &v, &[], &bounds()).unwrap();
        assert!(!g.fell_back);
        assert!((g.pose.x - 10.0 * 0.8f64.cos()).abs() < 1e-12);
        assert!((g.pose.y - 10.0 * 0.8f64.sin()).abs() < 1e-12);
        assert!((g.pose.theta - 0.8).abs() < 1e-12);
    }

    #[test]
    fn goal_inside_an_obstacle_falls_back_to_the_farthest_feasible_point() {
        let v = VehicleParams::default();
        // A block across the segment from x = 6 m to beyond the requested 10 m.
        let wall = Obstacle {
            vertices: vec![[6.0, -5.0], [14.0, -5.0], [14.0, 5.0], [6.0, 5.0]],
        };
        let i = TempGoalInput {
            direction: Eq18Direction::ForceVector,
            ..input(0.0)
        };
        let g = temporary_goal(&i, &v, std::slice::from_ref(&wall), &bounds()).unwrap();
        assert!(g.fell_back && g.fraction < 1.0);
        let (front, rear) = v.disk_centres(g.pose.x, g.pose.y, g.pose.theta);
        let r = v.disk_radius_m();
        assert!(clearance_m(front, std::slice::from_ref(&wall)) >= r);
        assert!(clearance_m(rear, std::slice::from_ref(&wall)) >= r);
        // Farthest: one step further would not be clear.
        let front_gap = 6.0 - front[0];
        assert!(front_gap - r < SEGMENT_STEP_M + 1e-9, "gap {front_gap}");
    }

    #[test]
    fn no_feasible_point_and_bad_inputs_are_typed_errors() {
        let v = VehicleParams::default();
        let blob = Obstacle {
            vertices: vec![[-9.0, -9.0], [12.0, -9.0], [12.0, 9.0], [-9.0, 9.0]],
        };
        let e = temporary_goal(&input(0.0), &v, &[blob], &bounds()).unwrap_err();
        assert!(matches!(e, SpliceError::NoFeasibleTempGoal { .. }), "{e}");
        let mut bad = input(0.0);
        bad.force_n[1] = f64::NAN;
        let e = temporary_goal(&bad, &v, &[], &bounds()).unwrap_err();
        assert!(e.to_string().contains("force_n"), "{e}");
    }

    #[test]
    fn out_of_bounds_goal_is_pulled_inside() {
        let v = VehicleParams::default();
        let mut i = input(0.0);
        i.x_prev.x = 15.0;
        let g = temporary_goal(&i, &v, &[], &bounds()).unwrap();
        assert!(g.fell_back);
        let (front, _) = v.disk_centres(g.pose.x, g.pose.y, g.pose.theta);
        assert!(front[0] + v.disk_radius_m() <= 25.0);
    }

    #[test]
    fn sectors_split_the_fan_evenly() {
        let half = 40f64.to_radians();
        assert!((sector_angle_rad(0, 8, half).unwrap() + 35f64.to_radians()).abs() < 1e-12);
        assert!((sector_angle_rad(7, 8, half).unwrap() - 35f64.to_radians()).abs() < 1e-12);
        assert_eq!(sector_angle_rad(8, 8, half), None);
    }
}
