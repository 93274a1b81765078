//! Initial iterates: the built-in connector guess (eq. 20) and the resampling of a caller's guess
//! onto the shooting nodes.

use shared::angle::wrap_to_pi;
use shared::state::{FullState, TrajectorySample};
use shared::vehicle::VehicleParams;
use vehicle_model::trajectory::Trajectory;

use super::layout::{Layout, PHI, TH, V, X, Y};
use super::{OcpError, OcpOptions, OcpSpec};

/// Direction of travel (+1 forward, -1 reverse) at boundary state `s` of a move from `from` to
/// `to`: the sign of its speed, or, at rest, whether the move's chord points along its heading.
fn travel_sign(s: &FullState, from: &FullState, to: &FullState) -> f64 {
    if s.v_mps > 0.0 {
        1.0
    } else if s.v_mps < 0.0 {
        -1.0
    } else {
        let (sn, cs) = s.theta_rad.sin_cos();
        let ahead = (to.x_m - from.x_m) * cs + (to.y_m - from.y_m) * sn;
        if ahead >= 0.0 {
            1.0
        } else {
            -1.0
        }
    }
}

/// A smooth guess from `start` to `goal` with `n_intervals + 1` samples: a cubic Hermite curve
/// whose end tangents follow the boundary headings (reversed when the end drives backwards),
/// timed by a trapezoidal speed profile along its arc length, with heading, speed and steering angle derived from the curve
/// (steering from curvature, clipped). It is generally infeasible; the SQP fixes that.
pub fn connector_guess(
    vehicle: &VehicleParams,
    start: &FullState,
    goal: &FullState,
    n_intervals: usize,
) -> Trajectory {
    paced_connector_guess(vehicle, start, goal, n_intervals, 1.0)
}

/// [`connector_guess`] with the profile's speed, acceleration and steering-rate limits scaled by
/// `pace` in (0, 1]: a slower, gentler (longer) guess for retries.
pub fn paced_connector_guess(
    vehicle: &VehicleParams,
    start: &FullState,
    goal: &FullState,
    n_intervals: usize,
    pace: f64,
) -> Trajectory {
    let pace = if pace.is_finite() {
        pace.clamp(0.05, 1.0)
    } else {
        1.0
    };
    let n = n_intervals.max(1);
    let dx = goal.x_m - start.x_m;
    let dy = goal.y_m - start.y_m;
    let chord = (dx * dx + dy * dy).sqrt().max(0.1);
    let s0 = travel_sign(start, start, goal);
    let s1 = travel_sign(goal, start, goal);
    let (sn0, cs0) = start.theta_rad.sin_cos();
    let (sn1, cs1) = goal.theta_rad.sin_cos();
    let t0 = [s0 * chord * cs0, s0 * chord * sn0];
    let t1 = [s1 * chord * cs1, s1 * chord * sn1];
    let p0 = [start.x_m, start.y_m];
    let p1 = [goal.x_m, goal.y_m];
    // Hermite basis and its derivatives at tau.
    let curve = |tau: f64| -> ([f64; 2], [f64; 2], [f64; 2]) {
        let t2 = tau * tau;
        let t3 = t2 * tau;
        let h = [
            2.0 * t3 - 3.0 * t2 + 1.0,
            t3 - 2.0 * t2 + tau,
            -2.0 * t3 + 3.0 * t2,
            t3 - t2,
        ];
        let d = [
            6.0 * t2 - 6.0 * tau,
            3.0 * t2 - 4.0 * tau + 1.0,
            -6.0 * t2 + 6.0 * tau,
            3.0 * t2 - 2.0 * tau,
        ];
        let dd = [
            12.0 * tau - 6.0,
            6.0 * tau - 4.0,
            -12.0 * tau + 6.0,
            6.0 * tau - 2.0,
        ];
        let mut p = [0.0; 2];
        let mut dp = [0.0; 2];
        let mut ddp = [0.0; 2];
        for c in 0..2 {
            p[c] = h[0] * p0[c] + h[1] * t0[c] + h[2] * p1[c] + h[3] * t1[c];
            dp[c] = d[0] * p0[c] + d[1] * t0[c] + d[2] * p1[c] + d[3] * t1[c];
            ddp[c] = dd[0] * p0[c] + dd[1] * t0[c] + dd[2] * p1[c] + dd[3] * t1[c];
        }
        (p, dp, ddp)
    };
    // Arc length table s(tau) by the trapezoidal rule on a fine grid.
    let fine = 16 * n;
    let mut arc = Vec::with_capacity(fine + 1);
    arc.push(0.0);
    let mut prev_norm = {
        let (_, d, _) = curve(0.0);
        (d[0] * d[0] + d[1] * d[1]).sqrt()
    };
    for i in 1..=fine {
        let (_, d, _) = curve(i as f64 / fine as f64);
        let norm = (d[0] * d[0] + d[1] * d[1]).sqrt();
        let last = arc[i - 1];
        arc.push(last + 0.5 * (prev_norm + norm) / fine as f64);
        prev_norm = norm;
    }
    let length_m = arc[fine].max(1e-6);
    // Trapezoidal speed profile along the arc (speeds as magnitudes; the sign is the travel
    // direction): accelerate from |v0|, cruise at most at 0.9 v_max, brake to |v1|.
    let a_prof = 0.8 * pace * vehicle.a_max_mps2;
    let v_top = 0.9 * pace * vehicle.v_max_mps;
    let (v0, v1) = (start.v_mps.abs().min(v_top), goal.v_mps.abs().min(v_top));
    let speed_at = |s_m: f64| -> f64 {
        (v0 * v0 + 2.0 * a_prof * s_m)
            .sqrt()
            .min((v1 * v1 + 2.0 * a_prof * (length_m - s_m).max(0.0)).sqrt())
            .min(v_top)
            .max(0.05)
    };
    // Steering angle the curve needs at each fine point (clipped), for the steering-rate limit.
    let phi_lim = 0.95 * vehicle.phi_max_rad;
    let phi_at = |tau: f64, sign: f64| -> f64 {
        let (_, dp, ddp) = curve(tau);
        let speed = (dp[0] * dp[0] + dp[1] * dp[1]).sqrt();
        if speed <= 1e-9 {
            return 0.0;
        }
        let kappa = (dp[0] * ddp[1] - dp[1] * ddp[0]) / speed.powi(3);
        (sign * vehicle.wheelbase_m * kappa)
            .atan()
            .clamp(-phi_lim, phi_lim)
    };
    // Time at each fine grid point: the longer of driving the segment at the profile speed
    // (midpoint speeds keep rest-to-rest profiles finite) and turning the wheels through the
    // segment's steering change at 80 % of the steering-rate limit.
    let omega_prof = 0.8 * pace * vehicle.omega_max_radps;
    let mut time = Vec::with_capacity(fine + 1);
    time.push(0.0);
    let mut phi_prev = start.phi_rad;
    for i in 1..=fine {
        let tau = i as f64 / fine as f64;
        let ds = arc[i] - arc[i - 1];
        let phi = if i == fine {
            goal.phi_rad
        } else {
            phi_at(tau, if tau < 0.5 { s0 } else { s1 })
        };
        let dt =
            (ds / speed_at(0.5 * (arc[i] + arc[i - 1]))).max((phi - phi_prev).abs() / omega_prof);
        phi_prev = phi;
        let last = time[i - 1];
        time.push(last + dt);
    }
    let t_f_s = time[fine].max(0.2);
    let h_s = t_f_s / n as f64;
    let mut samples = Vec::with_capacity(n + 1);
    let mut prev_theta = start.theta_rad;
    let mut j = 0;
    for k in 0..=n {
        let t_k = (k as f64 * h_s).min(time[fine]);
        while j + 1 < fine && time[j + 1] < t_k {
            j += 1;
        }
        let w = if time[j + 1] > time[j] {
            ((t_k - time[j]) / (time[j + 1] - time[j])).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let tau = (j as f64 + w) / fine as f64;
        let s_m = arc[j] + w * (arc[j + 1] - arc[j]);
        let (p, dp, ddp) = curve(tau);
        let sign = if tau < 0.5 { s0 } else { s1 };
        let speed = (dp[0] * dp[0] + dp[1] * dp[1]).sqrt();
        let (theta, v, phi) = if speed > 1e-9 {
            let psi = dp[1].atan2(dp[0]);
            let heading = if sign > 0.0 {
                psi
            } else {
                psi + std::f64::consts::PI
            };
            let kappa = (dp[0] * ddp[1] - dp[1] * ddp[0]) / speed.powi(3);
            let phi = (sign * vehicle.wheelbase_m * kappa)
                .atan()
                .clamp(-phi_lim, phi_lim);
            (heading, sign * speed_at(s_m), phi)
        } else {
            (prev_theta, 0.0, 0.0)
        };
        let theta = prev_theta + wrap_to_pi(theta - prev_theta);
        prev_theta = theta;
        samples.push(TrajectorySample {
            t_s: k as f64 * h_s,
            state: FullState {
                x_m: p[0],
                y_m: p[1],
                theta_rad: theta,
                v_mps: v.clamp(-vehicle.v_max_mps, vehicle.v_max_mps),
                phi_rad: phi,
                a_mps2: 0.0,
                omega_radps: 0.0,
            },
        });
    }
    // Boundary values exactly, heading of the goal continuous with the curve.
    let first = &mut samples[0];
    first.state.theta_rad = start.theta_rad;
    first.state.v_mps = start.v_mps;
    first.state.phi_rad = start.phi_rad;
    let last = &mut samples[n];
    last.state.theta_rad = goal.theta_rad + nearest_turns(last.state.theta_rad - goal.theta_rad);
    last.state.v_mps = goal.v_mps;
    last.state.phi_rad = goal.phi_rad;
    for k in 0..n {
        let (a, b) = (samples[k], samples[k + 1]);
        samples[k].state.a_mps2 =
            ((b.state.v_mps - a.state.v_mps) / h_s).clamp(-vehicle.a_max_mps2, vehicle.a_max_mps2);
        samples[k].state.omega_radps = ((b.state.phi_rad - a.state.phi_rad) / h_s)
            .clamp(-vehicle.omega_max_radps, vehicle.omega_max_radps);
    }
    samples[0].state.a_mps2 = start.a_mps2;
    samples[0].state.omega_radps = start.omega_radps;
    samples[n].state.a_mps2 = goal.a_mps2;
    samples[n].state.omega_radps = goal.omega_radps;
    Trajectory { samples }
}

/// A guess through a sequence of full states (e.g. a three-point manoeuvre with a cusp at rest):
/// the [`connector_guess`]es between consecutive states, joined in time. `n_intervals` is split
/// over the legs in proportion to their durations (at least one interval each).
pub fn chained_guess(
    vehicle: &VehicleParams,
    states: &[FullState],
    n_intervals: usize,
) -> Trajectory {
    let mut out = Trajectory::default();
    if states.len() < 2 {
        return out;
    }
    let legs = states.len() - 1;
    let per_leg = (n_intervals / legs).max(1);
    for w in states.windows(2) {
        let leg = connector_guess(vehicle, &w[0], &w[1], per_leg);
        let t0 = out.end_time_s();
        let skip = usize::from(!out.samples.is_empty());
        if let Some(last) = out.samples.last_mut() {
            // The junction sample takes the next leg's first control.
            last.state.a_mps2 = leg.samples[0].state.a_mps2;
            last.state.omega_radps = leg.samples[0].state.omega_radps;
        }
        out.samples
            .extend(leg.samples.iter().skip(skip).map(|s| TrajectorySample {
                t_s: s.t_s + t0,
                ..*s
            }));
    }
    out
}

/// `2 pi m` with integer `m` nearest to `d`.
fn nearest_turns(d: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    (d / tau).round() * tau
}

/// Checks the scalar inputs of a spec; names the first bad field.
pub fn validate(spec: &OcpSpec, opts: &OcpOptions) -> Result<(), OcpError> {
    let bad = |what: String| Err(OcpError::InvalidInput { what });
    if let Err(e) = spec.vehicle.validate() {
        return bad(e);
    }
    if spec.n_intervals < 2 {
        return bad(format!(
            "n_intervals must be >= 2, got {}",
            spec.n_intervals
        ));
    }
    if spec.n_intervals > 100_000 {
        return bad(format!(
            "n_intervals must be <= 100000, got {}",
            spec.n_intervals
        ));
    }
    for (name, s) in [("start", &spec.start), ("goal", &spec.goal)] {
        let fields = [
            "x_m",
            "y_m",
            "theta_rad",
            "v_mps",
            "phi_rad",
            "a_mps2",
            "omega_radps",
        ];
        for (f, v) in fields.iter().zip(s.to_array()) {
            if !v.is_finite() {
                return bad(format!("{name}.{f} must be finite, got {v}"));
            }
        }
    }
    opts.validate().map_err(|e| OcpError::InvalidInput {
        what: e.to_string(),
    })?;
    if let Some(b) = spec.boxes {
        if b.len() != spec.n_intervals + 1 {
            return bad(format!(
                "boxes: expected n_intervals + 1 = {} node boxes, got {}",
                spec.n_intervals + 1,
                b.len()
            ));
        }
        for (k, nb) in b.iter().enumerate() {
            for (which, bx) in [("front", &nb.front), ("rear", &nb.rear)] {
                let vals = [bx.x_min, bx.x_max, bx.y_min, bx.y_max];
                if vals.iter().any(|v| !v.is_finite()) || bx.x_min > bx.x_max || bx.y_min > bx.y_max
                {
                    return bad(format!(
                        "boxes[{k}].{which} is not a finite non-empty box: {bx:?}"
                    ));
                }
            }
        }
    }
    for (i, s) in spec.guess.samples.iter().enumerate() {
        let vals = [
            s.t_s,
            s.state.x_m,
            s.state.y_m,
            s.state.theta_rad,
            s.state.v_mps,
            s.state.phi_rad,
            s.state.a_mps2,
            s.state.omega_radps,
        ];
        if vals.iter().any(|v| !v.is_finite()) {
            return bad(format!("guess.samples[{i}] has a non-finite field: {s:?}"));
        }
        if i > 0 && s.t_s <= spec.guess.samples[i - 1].t_s {
            return bad(format!(
                "guess.samples[{i}].t_s = {} is not increasing",
                s.t_s
            ));
        }
    }
    Ok(())
}

/// Checks that the fixed boundary values respect the bounds and their boxes.
pub fn check_boundary(spec: &OcpSpec) -> Result<(), OcpError> {
    let veh = spec.vehicle;
    let tol = 1e-9;
    for (name, s) in [("start", &spec.start), ("goal", &spec.goal)] {
        let checks = [
            ("v_mps", s.v_mps, veh.v_max_mps),
            ("phi_rad", s.phi_rad, veh.phi_max_rad),
            ("a_mps2", s.a_mps2, veh.a_max_mps2),
            ("omega_radps", s.omega_radps, veh.omega_max_radps),
        ];
        for (f, v, lim) in checks {
            if v.abs() > lim + tol {
                return Err(OcpError::Infeasible {
                    what: format!("{name}.{f} = {v} exceeds its bound {lim}"),
                });
            }
        }
    }
    if let Some(boxes) = spec.boxes {
        let n = spec.n_intervals;
        // Within a tenth of the feasibility tolerance: a box grown around a pose of an earlier
        // solution (a corridor rebuild) that is blocked at once has the disk centre on its edge
        // up to rounding; without the tolerance such a rebuild is refused as infeasible.
        const TOL_M: f64 = 1e-7;
        for (name, s, k) in [("start", &spec.start, 0), ("goal", &spec.goal, n)] {
            let (f, r) = veh.disk_centres(s.x_m, s.y_m, s.theta_rad);
            for (which, c, bx) in [("front", f, &boxes[k].front), ("rear", r, &boxes[k].rear)] {
                if !bx.contains_within(c[0], c[1], TOL_M) {
                    return Err(OcpError::Infeasible {
                        what: format!(
                            "{name} {which} disk centre ({:.4}, {:.4}) lies outside boxes[{k}].{which} {bx:?}",
                            c[0], c[1]
                        ),
                    });
                }
            }
        }
        // A start at rest with zero acceleration does not move during the first interval
        // (its control is fixed to the start's): node 1 has the start's pose.
        let s = &spec.start;
        if n >= 2 && s.v_mps == 0.0 && s.a_mps2 == 0.0 {
            let (f, r) = veh.disk_centres(s.x_m, s.y_m, s.theta_rad);
            for (which, c, bx) in [("front", f, &boxes[1].front), ("rear", r, &boxes[1].rear)] {
                if !bx.contains_within(c[0], c[1], TOL_M) {
                    return Err(OcpError::Infeasible {
                        what: format!(
                            "the start is at rest, so node 1 keeps its pose, but its {which} disk centre ({:.4}, {:.4}) lies outside boxes[1].{which} {bx:?}",
                            c[0], c[1]
                        ),
                    });
                }
            }
        }
    }
    Ok(())
}

/// The initial iterate z: the guess resampled at the nodes (or the connector guess), heading
/// unwrapped and aligned with the start, boundary values fixed, controls from finite
/// differences of v and phi, everything clipped to the bounds.
pub fn initial_iterate(spec: &OcpSpec, opts: &OcpOptions, lay: &Layout) -> Vec<f64> {
    let n = lay.n;
    let veh = spec.vehicle;
    let builtin;
    let guess = if spec.guess.samples.len() >= 2 && spec.guess.duration_s() > 0.0 {
        spec.guess
    } else {
        builtin = connector_guess(veh, &spec.start, &spec.goal, n);
        &builtin
    };
    let t0 = guess.start_time_s();
    let dur = guess.duration_s();
    let t_f = dur.clamp(opts.t_f_min_s, opts.t_f_max_s);
    let h = t_f / n as f64;
    let mut z = vec![0.0; lay.nz()];
    let mut prev_theta = 0.0;
    for k in 0..=n {
        let Some(smp) = guess.sample_at(t0 + dur * k as f64 / n as f64) else {
            continue;
        };
        let theta = if k == 0 {
            smp.state.theta_rad
        } else {
            prev_theta + wrap_to_pi(smp.state.theta_rad - prev_theta)
        };
        prev_theta = theta;
        z[lay.s(k, X)] = smp.state.x_m;
        z[lay.s(k, Y)] = smp.state.y_m;
        z[lay.s(k, TH)] = theta;
        z[lay.s(k, V)] = smp.state.v_mps.clamp(-veh.v_max_mps, veh.v_max_mps);
        z[lay.s(k, PHI)] = smp.state.phi_rad.clamp(-veh.phi_max_rad, veh.phi_max_rad);
    }
    // Align the whole heading sequence with the start (whole turns only).
    let shift = nearest_turns(spec.start.theta_rad - z[lay.s(0, TH)]);
    for k in 0..=n {
        z[lay.s(k, TH)] += shift;
    }
    let goal_theta = spec.goal.theta_rad + nearest_turns(z[lay.s(n, TH)] - spec.goal.theta_rad);
    let set_state = |z: &mut [f64], k: usize, s: &FullState, theta: f64| {
        z[lay.s(k, X)] = s.x_m;
        z[lay.s(k, Y)] = s.y_m;
        z[lay.s(k, TH)] = theta;
        z[lay.s(k, V)] = s.v_mps;
        z[lay.s(k, PHI)] = s.phi_rad;
    };
    set_state(&mut z, 0, &spec.start, spec.start.theta_rad);
    set_state(&mut z, n, &spec.goal, goal_theta);
    for k in 0..n {
        let a = (z[lay.s(k + 1, V)] - z[lay.s(k, V)]) / h;
        let w = (z[lay.s(k + 1, PHI)] - z[lay.s(k, PHI)]) / h;
        z[lay.u(k, 0)] = a.clamp(-veh.a_max_mps2, veh.a_max_mps2);
        z[lay.u(k, 1)] = w.clamp(-veh.omega_max_radps, veh.omega_max_radps);
    }
    if opts.fix_last_interval_control {
        z[lay.u(n - 1, 0)] = spec.goal.a_mps2;
        z[lay.u(n - 1, 1)] = spec.goal.omega_radps;
    }
    z[lay.u(0, 0)] = spec.start.a_mps2;
    z[lay.u(0, 1)] = spec.start.omega_radps;
    for k in 0..n {
        z[lay.h(k)] = h;
    }
    z
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn connector_guess_hits_both_ends_and_has_n_plus_one_samples() {
        let veh = VehicleParams::default();
        let s = FullState {
            v_mps: 2.0,
            ..FullState::at_rest(0.0, 0.0, 0.0)
        };
        let g = FullState {
            v_mps: 2.0,
            ..FullState::at_rest(12.0, 3.0, 0.4)
        };
        let t = connector_guess(&veh, &s, &g, 50);
        assert_eq!(t.samples.len(), 51);
        let l = t.samples.last().unwrap();
        assert!((l.state.x_m - 12.0).abs() < 1e-12 && (l.state.y_m - 3.0).abs() < 1e-12);
        assert!((l.state.theta_rad - 0.4).abs() < 1e-12);
        assert!(t
            .samples
            .iter()
            .all(|p| p.state.phi_rad.abs() <= veh.phi_max_rad));
        assert!(t.duration_s() > 12.0 / veh.v_max_mps);
        assert!(t.duration_s() < 1.3 * 4.3406, "{}", t.duration_s());
    }

    #[test]
    fn reversing_end_gets_negative_speed() {
        let veh = VehicleParams::default();
        let s = FullState::at_rest(0.0, 0.0, 0.0);
        let g = FullState::at_rest(-6.0, 0.0, 0.0);
        let t = connector_guess(&veh, &s, &g, 20);
        assert!(t.samples[10].state.v_mps < 0.0);
        assert!(t.samples[10].state.theta_rad.abs() < 1e-9);
    }
}
