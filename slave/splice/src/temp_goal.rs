//! The temporary goal of eq. 18, `X_temp = X_prev + dt * k_f * F`, and its fallback.
//!
//! How the recognised sector and the force combine (the paper gives only the formula):
//! - `X_prev` is the vehicle's rear-axle position when the intention change is detected (t0).
//! - The **direction** is the vehicle heading plus the centre angle of the recognised sector:
//!   `psi = theta + sector_angle_rad`, positive to the left (counter-clockwise). The sector angle
//!   comes from the HMM state (see [`sector_angle_rad`] for the paper's 80 degree fan split into
//!   equal sectors); it is a plain argument here.
//! - The **magnitude** is `dt_delay_s * k_f * |F|`: the distance the vehicle would cover during
//!   one communication delay at the operator's admittance speed `v_r = k_F |F|` (eq. 1), with
//!   `k_f` in m/s per N.
//! - So `X_temp = X_prev + dt * k_f * |F| * (cos psi, sin psi)`.
//! - Feasible means the double-circle footprint at `X_temp` with the heading of the approach
//!   direction (from `X_prev` towards `X_temp`) keeps both disk centres at least `R` from every
//!   obstacle (obstacles inflated by `R`) and inside the map bounds. If `X_temp` is not feasible the
//!   segment from `X_prev` to `X_temp` is scanned from its far end back towards the vehicle in
//!   steps of at most [`SEGMENT_STEP_M`]; the farthest feasible point wins. If none is feasible the
//!   result is [`SpliceError::NoFeasibleTempGoal`].

use shared::scenario::{Bounds, Obstacle, Pose};
use shared::vehicle::VehicleParams;

use super::error::SpliceError;
use super::geometry::pose_is_clear;

/// Largest step of the fallback scan along the segment, m.
pub const SEGMENT_STEP_M: f64 = 0.05;

/// Inputs of eq. 18.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TempGoalInput {
    /// Vehicle rear-axle pose when the change is detected (`X_prev` and the heading).
    pub vehicle: Pose,
    /// Centre angle of the recognised intention sector relative to the heading, rad (+ = left).
    pub sector_angle_rad: f64,
    /// Magnitude of the operator force |F|, N.
    pub force_n: f64,
    /// Communication delay dt (configured or measured from message stamps), s.
    pub delay_s: f64,
    /// Admittance gain k_f, (m/s)/N.
    pub k_f_mps_per_n: f64,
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
        ("vehicle.x", input.vehicle.x),
        ("vehicle.y", input.vehicle.y),
        ("vehicle.theta", input.vehicle.theta),
        ("sector_angle_rad", input.sector_angle_rad),
        ("force_n", input.force_n),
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
    let reach_m = input.delay_s * input.k_f_mps_per_n * input.force_n.abs();
    let psi = input.vehicle.theta + input.sector_angle_rad;
    let to = [
        input.vehicle.x + reach_m * psi.cos(),
        input.vehicle.y + reach_m * psi.sin(),
    ];
    farthest_feasible_on_segment(
        [input.vehicle.x, input.vehicle.y],
        input.vehicle.theta,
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

    fn input(sector: f64) -> TempGoalInput {
        TempGoalInput {
            vehicle: Pose {
                x: 0.0,
                y: 0.0,
                theta: 0.0,
            },
            sector_angle_rad: sector,
            force_n: 10.0,
            delay_s: 0.5,
            k_f_mps_per_n: 2.0,
        }
    }

    #[test]
    fn eq18_direction_is_heading_plus_sector_and_reach_is_dt_kf_f() {
        let v = VehicleParams::default();
        let mut i = input(0.3);
        i.vehicle.theta = 0.5;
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
        let g = temporary_goal(&input(0.0), &v, std::slice::from_ref(&wall), &bounds()).unwrap();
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
        bad.force_n = f64::NAN;
        let e = temporary_goal(&bad, &v, &[], &bounds()).unwrap_err();
        assert!(e.to_string().contains("force_n"), "{e}");
    }

    #[test]
    fn out_of_bounds_goal_is_pulled_inside() {
        let v = VehicleParams::default();
        let mut i = input(0.0);
        i.vehicle.x = 15.0;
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
