//! The simulated vehicle: the kinematic bicycle (eq. 15, [`crate::bicycle`]) integrated with RK4,
//! with the Table 1 limits enforced on every step: |a| <= a_max, |omega| <= omega_max, and the
//! controls further limited so that |v| <= v_max and |phi| <= phi_max hold at the end of the step
//! (the control is constant over the step, so v and phi move linearly and the bound is exact).
//!
//! Also the direct-drive law used until the planner is wired: axis 1 speed reference -> speed
//! (reached at up to a_max), axis 2 steering reference -> steering angle (at up to omega_max).

use shared::angle::wrap_to_pi;
use shared::vehicle::VehicleParams;

use crate::bicycle::{rk4_step, BicycleControl, BicycleState};

/// Limits `demand` to Table 1 for a step of `dt_s` from `state`.
pub fn limit_control(
    state: &BicycleState,
    demand: BicycleControl,
    p: &VehicleParams,
    dt_s: f64,
) -> BicycleControl {
    let bound = |u: f64, x: f64, x_max: f64, u_max: f64| {
        let u = if u.is_finite() { u } else { 0.0 };
        if dt_s <= 0.0 {
            return u.clamp(-u_max, u_max);
        }
        let lo = (-x_max - x) / dt_s;
        let hi = (x_max - x) / dt_s;
        u.clamp(lo, hi).clamp(-u_max, u_max)
    };
    BicycleControl {
        a_mps2: bound(demand.a_mps2, state.v_mps, p.v_max_mps, p.a_max_mps2),
        omega_radps: bound(
            demand.omega_radps,
            state.phi_rad,
            p.phi_max_rad,
            p.omega_max_radps,
        ),
    }
}

/// One limited RK4 step; returns the new state (heading wrapped) and the control applied.
pub fn step(
    state: &BicycleState,
    demand: BicycleControl,
    p: &VehicleParams,
    dt_s: f64,
) -> (BicycleState, BicycleControl) {
    let u = limit_control(state, demand, p, dt_s);
    let s = rk4_step(
        &state.to_array(),
        &[u.a_mps2, u.omega_radps],
        p.wheelbase_m,
        dt_s,
    );
    let mut next = BicycleState::from_array(s);
    next.theta_rad = wrap_to_pi(next.theta_rad);
    // Remove rounding overshoot of the exact bounds.
    next.v_mps = next.v_mps.clamp(-p.v_max_mps, p.v_max_mps);
    next.phi_rad = next.phi_rad.clamp(-p.phi_max_rad, p.phi_max_rad);
    (next, u)
}

/// Direct drive: the control that moves v to `speed_ref_mps` and phi to `steer_ref_rad` as fast
/// as the limits allow (references are clamped to +-v_max, +-phi_max first).
pub fn direct_drive(
    state: &BicycleState,
    speed_ref_mps: f64,
    steer_ref_rad: f64,
    p: &VehicleParams,
    dt_s: f64,
) -> BicycleControl {
    let v_ref = speed_ref_mps.clamp(-p.v_max_mps, p.v_max_mps);
    let phi_ref = steer_ref_rad.clamp(-p.phi_max_rad, p.phi_max_rad);
    let dt = dt_s.max(1e-9);
    limit_control(
        state,
        BicycleControl {
            a_mps2: (v_ref - state.v_mps) / dt,
            omega_radps: (phi_ref - state.phi_rad) / dt,
        },
        p,
        dt_s,
    )
}

/// Braking to a stop at a_max (the last step lands exactly on v = 0), steering held.
pub fn brake(state: &BicycleState, p: &VehicleParams, dt_s: f64) -> BicycleControl {
    direct_drive(state, 0.0, state.phi_rad, p, dt_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.02;

    fn run(
        mut s: BicycleState,
        n: usize,
        f: impl Fn(&BicycleState) -> BicycleControl,
    ) -> Vec<(BicycleState, BicycleControl)> {
        let p = VehicleParams::default();
        let mut out = Vec::new();
        for _ in 0..n {
            let (next, u) = step(&s, f(&s), &p, DT);
            out.push((next, u));
            s = next;
        }
        out
    }

    #[test]
    fn straight_line_at_constant_speed() {
        let s0 = BicycleState {
            theta_rad: 0.5,
            v_mps: 2.0,
            ..Default::default()
        };
        let out = run(s0, 100, |_| BicycleControl::default());
        let s = out.last().unwrap().0;
        assert!((s.x_m - 4.0 * 0.5f64.cos()).abs() < 1e-9);
        assert!((s.y_m - 4.0 * 0.5f64.sin()).abs() < 1e-9);
        assert!((s.theta_rad - 0.5).abs() < 1e-12);
    }

    #[test]
    fn constant_steering_gives_circle_of_radius_l_over_tan_phi() {
        let p = VehicleParams::default();
        let phi = 0.3f64;
        let r = p.wheelbase_m / phi.tan();
        let s0 = BicycleState {
            v_mps: 2.0,
            phi_rad: phi,
            ..Default::default()
        };
        for (s, _) in run(s0, 1_000, |_| BicycleControl::default()) {
            let d = (s.x_m.powi(2) + (s.y_m - r).powi(2)).sqrt();
            assert!((d - r).abs() < 1e-6, "distance to centre {d}, radius {r}");
        }
    }

    #[test]
    fn limits_of_table_1_hold() {
        let p = VehicleParams::default();
        let wild = |_: &BicycleState| BicycleControl {
            a_mps2: 50.0,
            omega_radps: -9.0,
        };
        let out = run(BicycleState::default(), 300, wild);
        for (s, u) in &out {
            assert!(u.a_mps2.abs() <= p.a_max_mps2 + 1e-12);
            assert!(u.omega_radps.abs() <= p.omega_max_radps + 1e-12);
            assert!(s.v_mps.abs() <= p.v_max_mps + 1e-12);
            assert!(s.phi_rad.abs() <= p.phi_max_rad + 1e-12);
        }
        let last = out.last().unwrap().0;
        assert!(
            (last.v_mps - p.v_max_mps).abs() < 1e-9,
            "saturates at v_max"
        );
        assert!(
            (last.phi_rad + p.phi_max_rad).abs() < 1e-9,
            "saturates at -phi_max"
        );
        // Non-finite demands are treated as zero.
        let (_, u) = step(
            &last,
            BicycleControl {
                a_mps2: f64::NAN,
                omega_radps: f64::INFINITY,
            },
            &p,
            DT,
        );
        assert_eq!(u.a_mps2, 0.0);
        assert!(u.omega_radps.abs() <= p.omega_max_radps);
    }

    #[test]
    fn direct_drive_reaches_references_at_the_rate_limits() {
        let p = VehicleParams::default();
        let out = run(BicycleState::default(), 100, |s| {
            direct_drive(s, 1.0, 0.2, &p, DT)
        });
        // 1 m/s at 2 m/s^2 takes 0.5 s = 25 steps; 0.2 rad at 0.7 rad/s takes ~0.29 s.
        assert!((out[12].0.v_mps - 13.0 * DT * p.a_max_mps2).abs() < 1e-9);
        assert!((out[30].0.v_mps - 1.0).abs() < 1e-12);
        assert!((out[30].0.phi_rad - 0.2).abs() < 1e-12);
        let over = run(BicycleState::default(), 200, |s| {
            direct_drive(s, 99.0, 0.0, &p, DT)
        });
        assert!((over.last().unwrap().0.v_mps - p.v_max_mps).abs() < 1e-12);
    }

    #[test]
    fn brake_stops_at_a_max() {
        let p = VehicleParams::default();
        let s0 = BicycleState {
            v_mps: 3.0,
            ..Default::default()
        };
        let out = run(s0, 100, |s| brake(s, &p, DT));
        // 3 m/s at 2 m/s^2: 1.5 s = 75 steps, then standing still.
        assert!((out[0].1.a_mps2 + p.a_max_mps2).abs() < 1e-12);
        assert!(out[73].0.v_mps > 0.0);
        assert!(out[74].0.v_mps.abs() < 1e-9);
        assert!(out[99].0.v_mps.abs() < 1e-12);
        let stop_x = out[99].0.x_m;
        assert!(
            (stop_x - 3.0 * 3.0 / (2.0 * p.a_max_mps2)).abs() < 1e-6,
            "braking distance v^2/2a, got {stop_x}"
        );
    }
}
