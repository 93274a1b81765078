//! Trajectory tracking for the slave's control loop: time-scaled reference + Stanley-type
//! feedback on the kinematic bicycle, with every control clamped to the vehicle limits, and the
//! stop before an obstacle that blocks the trajectory ([`stop`], on the planner's exact
//! footprint geometry, hence its own crate above `planner`). Pure: no IPC, recording, CLI or
//! plotting.
//!
//! The operator's speed reference moves the vehicle along the planned trajectory (paper,
//! section 2): the tracker plays the trajectory back at a rate `sigma` in [0, 1] of plan time per
//! second, chosen so that the reference speed `sigma * |v_plan(tau)|` is the operator's speed
//! reference, capped by the plan's own speed (the plan is minimum-time, so it is already at the
//! vehicle's limits where it can be). `sigma` is rate-limited so the reference does not jump.
//!
//! Feedback, in the frame of the reference pose (along, lateral, heading errors):
//! - speed: `v_des = sigma v_ref - k_along e_along`, acceleration `a = sigma a_ref + k_v (v_des - v)`;
//! - steering: `phi_des = phi_ref - s k_heading e_heading - atan(k_lat e_lat / (|v| + v_soft))`
//!   with `s = sign(v_ref)` (Stanley's law, sign-corrected so reverse segments converge too),
//!   steering rate `omega = sigma omega_ref + k_phi (phi_des - phi)`.
//!
//! Off the path the playback slows down: above `slow_from_cross_track_m` of cross-track error
//! the rate falls linearly to `slow_min_fraction` of the operator's at `slow_full_cross_track_m`
//! (a fast reverse arc at full steering lock otherwise leaves the vehicle up to 0.9 m off).
//!
//! `a`, `omega` are clamped to `a_max`, `omega_max`; `a` is further limited so `|v| <= v_max`
//! after the step and `omega` so `|phi| <= phi_max`. The limits therefore hold by construction;
//! what the feedback cannot achieve shows up as tracking error, which is reported.
//!
//! [`track_step_capped`] adds the stop-before-obstacle cap of [`stop`]: the reference speed is
//! also at most the braking-curve cap, and the reference time never passes the stop point.

use shared::angle::wrap_to_pi;
use shared::state::TrajectorySample;
use shared::vehicle::VehicleParams;
use vehicle_model::bicycle::{BicycleControl, BicycleState};
use vehicle_model::trajectory::Trajectory;

pub mod stop;

pub use stop::{SpeedCap, StopPlan, StopSettings};

/// Gains of the tracker.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct TrackerGains {
    /// Along-track position gain, 1/s.
    pub k_along_per_s: f64,
    /// Speed gain, 1/s.
    pub k_v_per_s: f64,
    /// Heading gain (rad of steering per rad of heading error).
    pub k_heading: f64,
    /// Stanley lateral gain, 1/s.
    pub k_lat_per_s: f64,
    /// Stanley softening speed, m/s.
    pub v_soft_mps: f64,
    /// Steering-angle gain, 1/s.
    pub k_phi_per_s: f64,
    /// Largest change of the playback rate sigma, 1/s.
    pub sigma_rate_per_s: f64,
    /// Cross-track error above which the playback slows down, m.
    pub slow_from_cross_track_m: f64,
    /// Cross-track error at and above which the playback runs at `slow_min_fraction` of the
    /// operator's rate, m (linear in between).
    pub slow_full_cross_track_m: f64,
    /// Smallest fraction of the operator's rate the cross-track slowdown leaves, in (0, 1]
    /// (1: no slowdown).
    pub slow_min_fraction: f64,
}

impl Default for TrackerGains {
    fn default() -> Self {
        Self {
            k_along_per_s: 1.0,
            k_v_per_s: 4.0,
            k_heading: 1.0,
            k_lat_per_s: 1.5,
            v_soft_mps: 0.5,
            k_phi_per_s: 6.0,
            sigma_rate_per_s: 1.0,
            slow_from_cross_track_m: 0.25,
            slow_full_cross_track_m: 0.60,
            slow_min_fraction: 0.3,
        }
    }
}

/// The fraction of the operator's playback rate left at cross-track error `e_lat_m`: 1 up to
/// `slow_from_cross_track_m`, falling linearly to `slow_min_fraction` at
/// `slow_full_cross_track_m`. A vehicle off its path slows down, so the steering (whose rate,
/// not angle, limits how fast a curvature change is followed) catches up.
fn cross_track_slowdown(gains: &TrackerGains, e_lat_m: f64) -> f64 {
    let lo = gains.slow_min_fraction.clamp(0.0, 1.0);
    let (from, full) = (gains.slow_from_cross_track_m, gains.slow_full_cross_track_m);
    let e = e_lat_m.abs();
    if !(e.is_finite() && from.is_finite() && full.is_finite()) || e <= from {
        return 1.0;
    }
    if full <= from {
        return lo;
    }
    (1.0 - (1.0 - lo) * (e - from) / (full - from)).clamp(lo, 1.0)
}

/// The tracker's memory between steps.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct TrackerState {
    /// Reference time on the current trajectory, s.
    pub tau_s: f64,
    /// Playback rate, plan seconds per second, in [0, 1].
    pub sigma: f64,
}

/// The result of one tracking step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrackingOutput {
    /// Control to apply for the next period (within the vehicle limits).
    pub control: BicycleControl,
    /// The reference sample at the new `tau_s`.
    pub reference: TrajectorySample,
    /// Position error along the reference heading, m (> 0: vehicle ahead).
    pub along_error_m: f64,
    /// Lateral error, m (> 0: vehicle left of the reference).
    pub cross_track_m: f64,
    /// Heading error, rad.
    pub heading_error_rad: f64,
    /// Distance to the reference point, m.
    pub distance_error_m: f64,
    /// True when the reference has reached the end of the trajectory.
    pub at_end: bool,
}

/// Errors of the vehicle relative to a reference sample: (along, lateral, heading).
pub fn pose_errors(x: &BicycleState, r: &TrajectorySample) -> (f64, f64, f64) {
    let (s, c) = r.state.theta_rad.sin_cos();
    let dx = x.x_m - r.state.x_m;
    let dy = x.y_m - r.state.y_m;
    (
        c * dx + s * dy,
        -s * dx + c * dy,
        wrap_to_pi(x.theta_rad - r.state.theta_rad),
    )
}

/// Largest rate `u` (clamped to `+-u_max`) keeping `|x + u dt| <= x_max`; when `x` is already
/// beyond a limit, the full rate back toward it. Used for the acceleration (`x` = speed) and the
/// steering rate (`x` = steering angle).
fn clamp_rate(u: f64, x: f64, x_max: f64, u_max: f64, dt_s: f64) -> f64 {
    let u = u.clamp(-u_max, u_max);
    let hi = ((x_max - x) / dt_s).min(u_max);
    let lo = ((-x_max - x) / dt_s).max(-u_max);
    if lo > hi {
        return if x > 0.0 { -u_max } else { u_max };
    }
    u.clamp(lo, hi)
}

/// `x` when finite and positive, else 0.
fn finite_or_zero(x: f64) -> f64 {
    if x.is_finite() {
        x.max(0.0)
    } else {
        0.0
    }
}

/// +1 forward, -1 reverse: the sign of the reference speed, or, where the plan is at rest
/// (its end, a cusp), the sign of the last moving sample at or before `tau_s` (the direction
/// the plan arrived in); +1 when the plan never moves.
fn travel_direction(traj: &Trajectory, tau_s: f64, r: &TrajectorySample) -> f64 {
    const MOVING_MPS: f64 = 1e-3;
    if r.state.v_mps.abs() > MOVING_MPS {
        return r.state.v_mps.signum();
    }
    let k = traj.samples.partition_point(|p| p.t_s <= tau_s);
    traj.samples[..k]
        .iter()
        .rev()
        .find(|p| p.state.v_mps.abs() > MOVING_MPS)
        .map_or(1.0, |p| p.state.v_mps.signum())
}

/// Largest acceleration keeping `|v + a dt| <= v_max`, clamped to `a_max`.
fn clamp_accel(a: f64, v: f64, vehicle: &VehicleParams, dt_s: f64) -> f64 {
    clamp_rate(a, v, vehicle.v_max_mps, vehicle.a_max_mps2, dt_s)
}

/// Steering rate keeping `|phi + omega dt| <= phi_max`, clamped to `omega_max`.
fn clamp_omega(w: f64, phi: f64, vehicle: &VehicleParams, dt_s: f64) -> f64 {
    clamp_rate(w, phi, vehicle.phi_max_rad, vehicle.omega_max_radps, dt_s)
}

/// One tracking step of length `dt_s` with operator speed reference `v_op_mps` (>= 0; values
/// below zero mean "stop"). An empty trajectory or a non-finite input gives a braking control.
pub fn track_step(
    gains: &TrackerGains,
    vehicle: &VehicleParams,
    traj: &Trajectory,
    mem: &mut TrackerState,
    x: &BicycleState,
    v_op_mps: f64,
    dt_s: f64,
) -> TrackingOutput {
    track_step_capped(gains, vehicle, traj, mem, x, v_op_mps, dt_s, None)
}

/// [`track_step`] under an optional [`SpeedCap`] (the stop before a blocking obstacle, see
/// [`stop`]): the reference speed is `min(operator, plan, cap)`, the playback rate drops at once
/// (not rate-limited) when the cap demands it, and the reference time never passes
/// `cap.tau_max_s` (the playback stops there). A non-finite cap counts as zero.
#[allow(clippy::too_many_arguments)]
pub fn track_step_capped(
    gains: &TrackerGains,
    vehicle: &VehicleParams,
    traj: &Trajectory,
    mem: &mut TrackerState,
    x: &BicycleState,
    v_op_mps: f64,
    dt_s: f64,
    cap: Option<SpeedCap>,
) -> TrackingOutput {
    let brake = |x: &BicycleState| TrackingOutput {
        control: BicycleControl {
            a_mps2: clamp_accel(-x.v_mps / dt_s.max(1e-3), x.v_mps, vehicle, dt_s.max(1e-3)),
            omega_radps: 0.0,
        },
        ..Default::default()
    };
    let (Some(_), Some(last)) = (traj.samples.first(), traj.samples.last()) else {
        return brake(x);
    };
    if !(dt_s.is_finite() && dt_s > 0.0 && x.to_array().iter().all(|v| v.is_finite())) {
        return brake(x);
    }
    let v_op = if v_op_mps.is_finite() {
        v_op_mps.max(0.0)
    } else {
        0.0
    };
    let t_end = last.t_s;
    let here = traj.sample_at(mem.tau_s).unwrap_or(*last);
    let v_plan = here.state.v_mps.abs();
    let sigma_des = if v_plan < 0.3 {
        // At rest in the plan (start, cusp): follow it while the operator asks to move.
        if v_op > 0.05 {
            1.0
        } else {
            0.0
        }
    } else {
        (v_op / v_plan).clamp(0.0, 1.0)
    };
    let sigma_des = sigma_des * cross_track_slowdown(gains, pose_errors(x, &here).1);
    let ds = gains.sigma_rate_per_s * dt_s;
    mem.sigma = (mem.sigma + (sigma_des - mem.sigma).clamp(-ds, ds)).clamp(0.0, 1.0);
    let mut tau_max = t_end;
    let mut capped = false;
    if let Some(c) = cap {
        let v_cap = finite_or_zero(c.v_cap_mps);
        let sigma_cap = if v_plan < 0.3 {
            if v_cap > 0.05 {
                1.0
            } else {
                0.0
            }
        } else {
            (v_cap / v_plan).clamp(0.0, 1.0)
        };
        capped = sigma_cap < mem.sigma;
        mem.sigma = mem.sigma.min(sigma_cap);
        // NaN: no usable stop point, hold the reference where it is.
        let limit = if c.tau_max_s.is_nan() {
            mem.tau_s
        } else {
            c.tau_max_s
        };
        tau_max = tau_max.min(limit.max(mem.tau_s.min(t_end)));
        if mem.tau_s >= tau_max {
            mem.sigma = 0.0;
        }
    }
    mem.tau_s = (mem.tau_s + mem.sigma * dt_s).min(tau_max);
    let at_end = mem.tau_s >= t_end;
    let r = traj.sample_at(mem.tau_s).unwrap_or(*last);
    let (e_along, e_lat, e_head) = pose_errors(x, &r);
    let sigma = mem.sigma;
    let v_ff = sigma * r.state.v_mps;
    // The direction of travel: the plan's, or where the plan rests (the goal, a cusp) the
    // direction it arrived in, so the last reverse segment is finished in reverse.
    let dir = travel_direction(traj, mem.tau_s, &r);
    // Never drive against the plan's direction to correct an along-track error.
    let v_des = v_ff - gains.k_along_per_s * e_along;
    let v_des = if dir > 0.0 {
        v_des.max(0.0)
    } else {
        v_des.min(0.0)
    };
    // Under a cap the vehicle itself stays on the braking curve from where it is (not only its
    // reference): distance left = the reference's distance left minus the vehicle's lead.
    let v_des = match cap {
        Some(c) => {
            let lead = if dir < 0.0 { -e_along } else { e_along };
            let left = (finite_or_zero(c.remaining_m) - lead).max(0.0);
            let v_lim = (2.0 * finite_or_zero(c.decel_mps2) * left).sqrt();
            v_des.clamp(-v_lim, v_lim)
        }
        None => v_des,
    };
    // Under a binding cap the reference brakes on the cap's curve while it still moves (towards
    // zero speed: a deceleration forward, an acceleration in reverse), and holds (no
    // feedforward) once it has stopped.
    let a_ff = sigma * sigma * r.state.a_mps2;
    let a_ff = match cap {
        Some(c) if capped && sigma > 0.0 => {
            let brake_mps2 = finite_or_zero(c.decel_mps2);
            if dir < 0.0 {
                a_ff.max(brake_mps2)
            } else {
                a_ff.min(-brake_mps2)
            }
        }
        Some(_) if capped => 0.0,
        _ => a_ff,
    };
    let a = a_ff + gains.k_v_per_s * (v_des - x.v_mps);
    let s = dir;
    let phi_des = (r.state.phi_rad
        - s * gains.k_heading * e_head
        - (gains.k_lat_per_s * e_lat / (x.v_mps.abs() + gains.v_soft_mps)).atan())
    .clamp(-vehicle.phi_max_rad, vehicle.phi_max_rad);
    let w = sigma * r.state.omega_radps + gains.k_phi_per_s * (phi_des - x.phi_rad);
    TrackingOutput {
        control: BicycleControl {
            a_mps2: clamp_accel(a, x.v_mps, vehicle, dt_s),
            omega_radps: clamp_omega(w, x.phi_rad, vehicle, dt_s),
        },
        reference: r,
        along_error_m: e_along,
        cross_track_m: e_lat,
        heading_error_rad: e_head,
        distance_error_m: e_along.hypot(e_lat),
        at_end,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::state::FullState;
    use vehicle_model::bicycle::rk4_step;

    /// Drives an open-loop control sequence through RK4 and records it as a trajectory.
    fn rollout(x0: [f64; 5], controls: &[(f64, f64)], dt: f64, l: f64) -> Trajectory {
        let mut s = x0;
        let mut t = 0.0;
        let mut samples = Vec::new();
        for &(a, w) in controls {
            samples.push(TrajectorySample {
                t_s: t,
                state: FullState {
                    x_m: s[0],
                    y_m: s[1],
                    theta_rad: s[2],
                    v_mps: s[3],
                    phi_rad: s[4],
                    a_mps2: a,
                    omega_radps: w,
                },
            });
            s = rk4_step(&s, &[a, w], l, dt);
            t += dt;
        }
        samples.push(TrajectorySample {
            t_s: t,
            state: FullState {
                x_m: s[0],
                y_m: s[1],
                theta_rad: s[2],
                v_mps: s[3],
                phi_rad: s[4],
                a_mps2: 0.0,
                omega_radps: 0.0,
            },
        });
        Trajectory { samples }
    }

    /// Accelerate, curve left, straighten, brake: a feasible plan.
    fn s_curve(veh: &VehicleParams) -> Trajectory {
        let dt = 0.05;
        let mut u = vec![];
        u.extend(std::iter::repeat_n((1.5, 0.0), 30));
        u.extend(std::iter::repeat_n((0.0, 0.5), 20));
        u.extend(std::iter::repeat_n((0.0, -0.5), 20));
        u.extend(std::iter::repeat_n((-1.5, 0.0), 30));
        rollout([0.0, 0.0, 0.2, 0.0, 0.0], &u, dt, veh.wheelbase_m)
    }

    fn run(
        traj: &Trajectory,
        veh: &VehicleParams,
        x0: BicycleState,
        v_op: impl Fn(f64) -> f64,
        secs: f64,
    ) -> (BicycleState, f64, Vec<BicycleControl>, Vec<BicycleState>) {
        let g = TrackerGains::default();
        let mut mem = TrackerState::default();
        let mut x = x0;
        let dt = 0.02;
        let mut worst = 0.0f64;
        let mut us = vec![];
        let mut xs = vec![];
        let n = (secs / dt) as usize;
        for k in 0..n {
            let out = track_step(&g, veh, traj, &mut mem, &x, v_op(k as f64 * dt), dt);
            if k > 50 {
                worst = worst.max(out.distance_error_m);
            }
            us.push(out.control);
            x = BicycleState::from_array(rk4_step(
                &x.to_array(),
                &[out.control.a_mps2, out.control.omega_radps],
                veh.wheelbase_m,
                dt,
            ));
            xs.push(x);
        }
        (x, worst, us, xs)
    }

    #[test]
    fn tracks_a_feasible_plan_closely_and_stops_at_its_end() {
        let veh = VehicleParams::default();
        let traj = s_curve(&veh);
        let x0 = BicycleState::from(traj.samples[0].state);
        let (x, worst, us, _) = run(&traj, &veh, x0, |_| 3.0, traj.duration_s() + 3.0);
        let end = traj.samples.last().unwrap();
        assert!(worst < 0.15, "worst tracking error {worst}");
        assert!((x.x_m - end.state.x_m).hypot(x.y_m - end.state.y_m) < 0.1);
        assert!(x.v_mps.abs() < 0.05);
        for u in us {
            assert!(u.a_mps2.abs() <= veh.a_max_mps2 + 1e-12);
            assert!(u.omega_radps.abs() <= veh.omega_max_radps + 1e-12);
        }
    }

    #[test]
    fn converges_from_an_offset_start_within_limits() {
        let veh = VehicleParams::default();
        let traj = s_curve(&veh);
        let mut x0 = BicycleState::from(traj.samples[0].state);
        x0.y_m += 0.6;
        x0.theta_rad -= 0.15;
        let (_, _, _, xs) = run(&traj, &veh, x0, |_| 3.0, traj.duration_s() + 3.0);
        let last = xs.last().unwrap();
        let end = traj.samples.last().unwrap();
        assert!((last.x_m - end.state.x_m).hypot(last.y_m - end.state.y_m) < 0.2);
        for s in xs {
            assert!(s.v_mps.abs() <= veh.v_max_mps + 1e-9);
            assert!(s.phi_rad.abs() <= veh.phi_max_rad + 1e-9);
        }
    }

    #[test]
    fn operator_speed_scales_the_playback_and_zero_stops() {
        let veh = VehicleParams::default();
        let traj = s_curve(&veh);
        let x0 = BicycleState::from(traj.samples[0].state);
        // Slow operator: about 1 m/s (the rate-limited sigma overshoots while the plan accelerates).
        let (_, _, _, xs) = run(&traj, &veh, x0, |_| 1.0, 6.0);
        let vmax = xs.iter().map(|s| s.v_mps).fold(0.0, f64::max);
        assert!(vmax < 1.3 && vmax > 0.9, "vmax {vmax}");
        // Operator lets go after 2 s: the vehicle stops well before the end.
        let (x, _, _, _) = run(&traj, &veh, x0, |t| if t < 2.0 { 3.0 } else { 0.0 }, 8.0);
        let end = traj.samples.last().unwrap();
        assert!(x.v_mps.abs() < 0.05);
        assert!((x.x_m - end.state.x_m).hypot(x.y_m - end.state.y_m) > 3.0);
    }

    #[test]
    fn a_large_cross_track_error_slows_the_playback() {
        let veh = VehicleParams::default();
        let traj = s_curve(&veh);
        let on = BicycleState::from(traj.samples[0].state);
        let mut off = on;
        off.y_m += 0.6;
        let progress = |g: &TrackerGains, x0: BicycleState| {
            let mut mem = TrackerState::default();
            let mut x = x0;
            for _ in 0..50 {
                let out = track_step(g, &veh, &traj, &mut mem, &x, 3.0, 0.02);
                x = BicycleState::from_array(rk4_step(
                    &x.to_array(),
                    &[out.control.a_mps2, out.control.omega_radps],
                    veh.wheelbase_m,
                    0.02,
                ));
            }
            mem.tau_s
        };
        let g = TrackerGains::default();
        let (tau_on, tau_off) = (progress(&g, on), progress(&g, off));
        assert!(
            tau_off < 0.8 * tau_on,
            "on {tau_on} s, 0.6 m off {tau_off} s"
        );
        // Without the slowdown the offset does not change the playback.
        let plain = TrackerGains {
            slow_min_fraction: 1.0,
            ..g
        };
        assert!((progress(&plain, off) - progress(&plain, on)).abs() < 1e-9);
        assert_eq!(cross_track_slowdown(&g, 0.1), 1.0);
        assert!((cross_track_slowdown(&g, 0.425) - 0.65).abs() < 1e-12);
        assert_eq!(cross_track_slowdown(&g, 2.0), 0.3);
        assert_eq!(cross_track_slowdown(&g, f64::NAN), 1.0);
    }

    /// Runs the capped tracker with a fixed [`StopPlan`] recomputed never (as the session does).
    fn run_capped(
        traj: &Trajectory,
        veh: &VehicleParams,
        plan: &StopPlan,
        v_op: f64,
        secs: f64,
    ) -> (Vec<BicycleState>, Vec<f64>) {
        let g = TrackerGains::default();
        let mut mem = TrackerState::default();
        let mut x = BicycleState::from(traj.samples[0].state);
        let dt = 0.02;
        let (mut xs, mut caps) = (vec![], vec![]);
        for _ in 0..(secs / dt) as usize {
            let cap = plan.cap(mem.tau_s);
            caps.push(cap.v_cap_mps);
            let out = track_step_capped(&g, veh, traj, &mut mem, &x, v_op, dt, Some(cap));
            assert!(mem.tau_s <= plan.tau_stop_s + 1e-12);
            x = BicycleState::from_array(rk4_step(
                &x.to_array(),
                &[out.control.a_mps2, out.control.omega_radps],
                veh.wheelbase_m,
                dt,
            ));
            xs.push(x);
        }
        (xs, caps)
    }

    /// The s-curve driven in reverse (the same controls, negated accelerations).
    fn s_curve_reverse(veh: &VehicleParams) -> Trajectory {
        let dt = 0.05;
        let mut u = vec![];
        u.extend(std::iter::repeat_n((-1.5, 0.0), 30));
        u.extend(std::iter::repeat_n((0.0, 0.5), 20));
        u.extend(std::iter::repeat_n((0.0, -0.5), 20));
        u.extend(std::iter::repeat_n((1.5, 0.0), 30));
        rollout([0.0, 0.0, 0.2, 0.0, 0.0], &u, dt, veh.wheelbase_m)
    }

    /// A wall across `traj`'s path 1 m before its end (in the direction of travel `dir`,
    /// +1 forward, -1 reverse), 0.5 m thick towards the end: the plan drives through it. The
    /// capped tracker must bring the vehicle to rest on the stop point, clear of the wall, and
    /// hold it there; uncapped, the same run hits the wall.
    fn assert_stop_cap_stops_before_the_wall(traj: &Trajectory, dir: f64) {
        let veh = VehicleParams::default();
        let end = traj.samples.last().unwrap();
        let (c, s) = (
            dir * end.state.theta_rad.cos(),
            dir * end.state.theta_rad.sin(),
        );
        let (cx, cy) = (end.state.x_m - 1.0 * c, end.state.y_m - 1.0 * s);
        let wall = shared::scenario::Obstacle {
            vertices: vec![
                [cx + 3.0 * s, cy - 3.0 * c],
                [cx + 0.5 * c + 3.0 * s, cy + 0.5 * s - 3.0 * c],
                [cx + 0.5 * c - 3.0 * s, cy + 0.5 * s + 3.0 * c],
                [cx - 3.0 * s, cy + 3.0 * c],
            ],
        };
        let bounds = shared::scenario::Bounds {
            x_min: -50.0,
            x_max: 50.0,
            y_min: -50.0,
            y_max: 50.0,
        };
        let plan = StopPlan::find(
            traj,
            0.0,
            &veh,
            std::slice::from_ref(&wall),
            &bounds,
            &StopSettings::default(),
        )
        .expect("the wall blocks the plan");
        let (xs, caps) = run_capped(traj, &veh, &plan, 3.0, traj.duration_s() + 4.0);
        let field = planner::geometry::ObstacleField::new(&[wall]).unwrap();
        for (k, x) in xs.iter().enumerate() {
            let (d, _) = field.footprint_clearance_m(&veh, x.x_m, x.y_m, x.theta_rad);
            assert!(d > 0.1, "dir {dir}, step {k}: clearance {d} m");
            // The vehicle never runs much faster than the cap it was given.
            assert!(
                x.v_mps.abs() <= caps[k] + 0.35,
                "dir {dir}, step {k}: v {} cap {}",
                x.v_mps,
                caps[k]
            );
        }
        let last = xs.last().unwrap();
        assert!(last.v_mps.abs() < 0.02, "at rest: v {}", last.v_mps);
        let stop = traj.sample_at(plan.tau_stop_s).unwrap();
        // At rest on the stop point along the path (a lateral offset left from the curve cannot
        // be steered out at standstill).
        let (along, lat, _) = pose_errors(last, &stop);
        assert!(
            along.abs() < 0.1 && lat.abs() < 0.4,
            "dir {dir}: along {along} m, lateral {lat} m"
        );
        // Uncapped, the same run drives into the wall.
        let (_, _, _, free) = run(
            traj,
            &veh,
            BicycleState::from(traj.samples[0].state),
            |_| 3.0,
            8.0,
        );
        assert!(free.iter().any(|x| field
            .footprint_clearance_m(&veh, x.x_m, x.y_m, x.theta_rad)
            .0
            <= 0.0));
    }

    #[test]
    fn the_stop_cap_brings_the_vehicle_to_rest_before_the_contact_and_holds_it() {
        let veh = VehicleParams::default();
        assert_stop_cap_stops_before_the_wall(&s_curve(&veh), 1.0);
    }

    #[test]
    fn the_stop_cap_brakes_a_reversing_vehicle_before_the_contact() {
        let veh = VehicleParams::default();
        assert_stop_cap_stops_before_the_wall(&s_curve_reverse(&veh), -1.0);
    }

    #[test]
    fn a_cap_above_the_operator_changes_nothing_and_a_zero_or_nan_cap_stops() {
        let veh = VehicleParams::default();
        let traj = s_curve(&veh);
        let g = TrackerGains::default();
        let x0 = BicycleState::from(traj.samples[0].state);
        let loose = SpeedCap {
            v_cap_mps: 10.0,
            tau_max_s: f64::INFINITY,
            remaining_m: 1e3,
            decel_mps2: 2.0,
        };
        let (mut a, mut b) = (TrackerState::default(), TrackerState::default());
        let (mut xa, mut xb) = (x0, x0);
        for _ in 0..200 {
            let oa = track_step(&g, &veh, &traj, &mut a, &xa, 1.0, 0.02);
            let ob = track_step_capped(&g, &veh, &traj, &mut b, &xb, 1.0, 0.02, Some(loose));
            assert_eq!(oa.control, ob.control);
            xa = BicycleState::from_array(rk4_step(
                &xa.to_array(),
                &[oa.control.a_mps2, oa.control.omega_radps],
                veh.wheelbase_m,
                0.02,
            ));
            xb = xa;
        }
        // Operator speed is followed within the plan (about 1 m/s, as uncapped).
        assert!((xa.v_mps - 1.0).abs() < 0.3, "v {}", xa.v_mps);
        for bad in [0.0, f64::NAN] {
            let mut m = a;
            let tau = m.tau_s;
            let cap = SpeedCap {
                v_cap_mps: bad,
                tau_max_s: f64::NAN,
                remaining_m: bad,
                decel_mps2: 1.0,
            };
            let out = track_step_capped(&g, &veh, &traj, &mut m, &xa, 3.0, 0.02, Some(cap));
            assert_eq!(m.sigma, 0.0);
            assert_eq!(m.tau_s, tau);
            assert!(out.control.a_mps2 < 0.0);
        }
    }

    #[test]
    fn tracks_a_reverse_segment() {
        let veh = VehicleParams::default();
        let mut u = vec![];
        u.extend(std::iter::repeat_n((-1.0, 0.3), 40));
        u.extend(std::iter::repeat_n((1.0, -0.3), 40));
        let traj = rollout([0.0, 0.0, 0.0, 0.0, 0.0], &u, 0.05, veh.wheelbase_m);
        let mut x0 = BicycleState::from(traj.samples[0].state);
        x0.y_m += 0.3;
        let (x, _, _, _) = run(&traj, &veh, x0, |_| 3.0, traj.duration_s() + 3.0);
        let end = traj.samples.last().unwrap();
        assert!(
            (x.x_m - end.state.x_m).hypot(x.y_m - end.state.y_m) < 0.15,
            "end error {}",
            (x.x_m - end.state.x_m).hypot(x.y_m - end.state.y_m)
        );
    }

    #[test]
    fn a_plan_ending_in_reverse_is_finished_in_reverse_from_short_of_its_end() {
        let veh = VehicleParams::default();
        // Reverse straight back 2.25 m and stop.
        let mut u = vec![];
        u.extend(std::iter::repeat_n((-1.0, 0.0), 30));
        u.extend(std::iter::repeat_n((1.0, 0.0), 30));
        let traj = rollout([0.0, 0.0, 0.0, 0.0, 0.0], &u, 0.05, veh.wheelbase_m);
        let end = traj.samples.last().unwrap().state;
        assert!(end.x_m < -2.0 && end.v_mps.abs() < 1e-9);
        // The vehicle stands 0.4 m short of the end (in front of it), the reference at the end:
        // it must reverse onto the goal, not stay put (the plan's speed there is zero).
        let g = TrackerGains::default();
        let mut mem = TrackerState {
            tau_s: traj.duration_s(),
            sigma: 1.0,
        };
        let mut x = BicycleState {
            x_m: end.x_m + 0.4,
            ..BicycleState::default()
        };
        let dt = 0.02;
        for _ in 0..500 {
            let out = track_step(&g, &veh, &traj, &mut mem, &x, 3.0, dt);
            x = BicycleState::from_array(rk4_step(
                &x.to_array(),
                &[out.control.a_mps2, out.control.omega_radps],
                veh.wheelbase_m,
                dt,
            ));
        }
        let miss = (x.x_m - end.x_m).hypot(x.y_m - end.y_m);
        assert!(miss < 0.05, "stopped {miss:.3} m from the end: {x:?}");
        assert!(x.v_mps.abs() < 0.05);
    }

    #[test]
    fn bad_inputs_brake_instead_of_panicking() {
        let veh = VehicleParams::default();
        let g = TrackerGains::default();
        let mut mem = TrackerState::default();
        let x = BicycleState {
            v_mps: 2.0,
            ..Default::default()
        };
        let out = track_step(&g, &veh, &Trajectory::default(), &mut mem, &x, 3.0, 0.02);
        assert!(out.control.a_mps2 < 0.0);
        let traj = s_curve(&veh);
        let out = track_step(&g, &veh, &traj, &mut mem, &x, f64::NAN, f64::NAN);
        assert!(out.control.a_mps2 < 0.0 && out.control.a_mps2.is_finite());
        let nan = BicycleState { x_m: f64::NAN, ..x };
        let out = track_step(&g, &veh, &traj, &mut mem, &nan, 3.0, 0.02);
        assert!(out.control.a_mps2.is_finite() && out.control.omega_radps.is_finite());
    }
}
