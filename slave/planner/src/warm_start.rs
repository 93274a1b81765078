//! Time parametrisation of the geometric warm start: a hybrid A* path is cut
//! at its direction changes, each piece gets a trapezoidal speed profile (accelerate, cruise,
//! brake; at rest at every change of direction) that also slows down where the smoothed steering
//! changes faster than `omega_max` allows, and the result is a [`Trajectory`] that the OCP takes
//! as its initial guess. Also uniform resampling to the OCP's node times: by interpolation (the
//! warm start's controls are only the profile's) or, for a solved trajectory whose samples
//! hold their controls over the interval that follows, by integrating those controls.

use shared::angle::wrap_to_pi;
use shared::state::{FullState, TrajectorySample};
use shared::vehicle::VehicleParams;
use vehicle_model::trajectory::{advance_held, Trajectory};

use super::hybrid_astar::PathPose;

/// Speed and acceleration of the trapezoidal profile as fractions of the vehicle's limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProfileConfig {
    /// Cruise speed as a fraction of `v_max`.
    pub speed_fraction: f64,
    /// Acceleration and braking as a fraction of `a_max`, steering rate as a fraction of
    /// `omega_max`.
    pub accel_fraction: f64,
    /// Window of the moving average that smooths the primitives' steering, m of arc length.
    pub steer_smoothing_m: f64,
}

impl Default for ProfileConfig {
    fn default() -> Self {
        Self {
            speed_fraction: 0.9,
            accel_fraction: 0.9,
            steer_smoothing_m: 1.5,
        }
    }
}

/// Turns a geometric path into a trajectory. Per direction segment (at rest at every change of
/// direction): the steering of the primitives is smoothed over `steer_smoothing_m` of arc length,
/// the speed is limited by `v_max` and by the steering-rate limit (`|dphi/ds| * v <= omega_max`),
/// then a forward pass (acceleration) and a backward pass (braking) at `a_max` give the
/// trapezoid-shaped time-optimal profile along the path. Controls are the finite differences
/// (a, omega per interval, clamped to their bounds). `v_start_mps` / `v_end_mps` are the signed
/// boundary speeds (used when their sign matches the first / last segment's direction, else the
/// profile starts / ends at rest). Returns an empty trajectory for an empty path.
pub fn time_parametrise(
    path: &[PathPose],
    vehicle: &VehicleParams,
    cfg: &ProfileConfig,
    v_start_mps: f64,
    v_end_mps: f64,
) -> Trajectory {
    let mut samples: Vec<TrajectorySample> = Vec::with_capacity(path.len());
    if path.is_empty() {
        return Trajectory { samples };
    }
    let vc = (cfg.speed_fraction * vehicle.v_max_mps).max(1e-3);
    let a = (cfg.accel_fraction * vehicle.a_max_mps2).max(1e-3);
    let om = (cfg.accel_fraction * vehicle.omega_max_radps).max(1e-3);
    // Segment boundaries: pose i starts a new segment when its direction differs from i-1's.
    let mut cuts = vec![0usize];
    for i in 2..path.len() {
        if path[i].direction != path[i - 1].direction {
            cuts.push(i - 1);
        }
    }
    cuts.push(path.len() - 1);
    let n_seg = cuts.len() - 1;
    let mut t0 = 0.0;
    for (j, w) in cuts.windows(2).enumerate() {
        let (i0, i1) = (w[0], w[1]);
        let m = i1 - i0 + 1;
        let dir = path[(i0 + 1).min(i1)].direction;
        let mut s_m = vec![0.0; m];
        for k in 1..m {
            let (p, q) = (path[i0 + k - 1], path[i0 + k]);
            s_m[k] = s_m[k - 1] + (q.x_m - p.x_m).hypot(q.y_m - p.y_m);
        }
        // Steering of pose k: the one that drives the interval after it (last: the one before).
        let raw: Vec<f64> = (0..m)
            .map(|k| path[i0 + (k + 1).min(m - 1)].steer_rad)
            .collect();
        let half = cfg.steer_smoothing_m / 2.0;
        let mut phi = vec![0.0; m];
        let (mut lo, mut hi) = (0usize, 0usize);
        let mut sum = 0.0;
        for k in 0..m {
            while hi < m && s_m[hi] <= s_m[k] + half {
                sum += raw[hi];
                hi += 1;
            }
            while s_m[lo] < s_m[k] - half {
                sum -= raw[lo];
                lo += 1;
            }
            phi[k] =
                (sum / (hi - lo).max(1) as f64).clamp(-vehicle.phi_max_rad, vehicle.phi_max_rad);
        }
        let v0 = if j == 0 && v_start_mps * dir > 0.0 {
            v_start_mps.abs().min(vehicle.v_max_mps)
        } else {
            0.0
        };
        let v1 = if j + 1 == n_seg && v_end_mps * dir > 0.0 {
            v_end_mps.abs().min(vehicle.v_max_mps)
        } else {
            0.0
        };
        let mut v = vec![vc; m];
        for k in 0..m {
            let ds_phi = if k + 1 < m {
                (phi[k + 1] - phi[k]).abs() / (s_m[k + 1] - s_m[k]).max(1e-9)
            } else {
                0.0
            };
            let ds_prev = if k > 0 {
                (phi[k] - phi[k - 1]).abs() / (s_m[k] - s_m[k - 1]).max(1e-9)
            } else {
                0.0
            };
            let rate = ds_phi.max(ds_prev);
            if rate > 0.0 {
                v[k] = v[k].min(om / rate);
            }
        }
        v[0] = v0;
        v[m - 1] = v[m - 1].min(v1);
        for k in 1..m {
            v[k] = v[k].min((v[k - 1] * v[k - 1] + 2.0 * a * (s_m[k] - s_m[k - 1])).sqrt());
        }
        for k in (0..m - 1).rev() {
            v[k] = v[k].min((v[k + 1] * v[k + 1] + 2.0 * a * (s_m[k + 1] - s_m[k])).sqrt());
        }
        let mut t = t0;
        let first = if j == 0 { 0 } else { 1 };
        for k in 0..m {
            if k > 0 {
                let ds = s_m[k] - s_m[k - 1];
                let vm = v[k] + v[k - 1];
                if ds > 0.0 {
                    t += if vm > 1e-9 { 2.0 * ds / vm } else { ds.sqrt() };
                }
            }
            if k < first {
                continue;
            }
            let p = path[i0 + k];
            if let Some(last) = samples.last() {
                if t <= last.t_s + 1e-9 {
                    continue;
                }
            }
            samples.push(TrajectorySample {
                t_s: t,
                state: FullState {
                    x_m: p.x_m,
                    y_m: p.y_m,
                    theta_rad: p.theta_rad,
                    v_mps: dir * v[k],
                    phi_rad: phi[k],
                    a_mps2: 0.0,
                    omega_radps: 0.0,
                },
            });
        }
        t0 = t;
    }
    // Controls: finite differences over each interval, within the bounds.
    for k in 0..samples.len().saturating_sub(1) {
        let dt = samples[k + 1].t_s - samples[k].t_s;
        samples[k].state.a_mps2 = ((samples[k + 1].state.v_mps - samples[k].state.v_mps) / dt)
            .clamp(-vehicle.a_max_mps2, vehicle.a_max_mps2);
        samples[k].state.omega_radps = ((samples[k + 1].state.phi_rad - samples[k].state.phi_rad)
            / dt)
            .clamp(-vehicle.omega_max_radps, vehicle.omega_max_radps);
    }
    // Make the heading continuous (unwrapped) so interpolation and the OCP see no 2 pi jumps.
    for i in 1..samples.len() {
        let d = wrap_to_pi(samples[i].state.theta_rad - samples[i - 1].state.theta_rad);
        samples[i].state.theta_rad = samples[i - 1].state.theta_rad + d;
    }
    Trajectory { samples }
}

/// `n_intervals + 1` samples of `traj` uniformly spaced in time from its start to its end
/// (linear interpolation; see [`Trajectory::sample_at`]). Empty for an empty trajectory.
pub fn resample_uniform(traj: &Trajectory, n_intervals: usize) -> Trajectory {
    let n = n_intervals.max(1);
    let (t0, t1) = (traj.start_time_s(), traj.end_time_s());
    let samples = (0..=n)
        .filter_map(|k| traj.sample_at(t0 + (t1 - t0) * k as f64 / n as f64))
        .collect();
    Trajectory { samples }
}

/// Largest RK4 step of [`resample_integrated`], s.
const RESAMPLE_RK4_STEP_S: f64 = 0.05;

/// `n_intervals + 1` samples of `traj` uniformly spaced in time from its start to its end, as
/// [`resample_uniform`], but each state integrated (RK4, steps of at most 0.05 s) from the
/// sample before it with that sample's held control `(a, omega)`: the samples lie on the
/// trajectory the controls drive, not on the chords between its samples. For a solved
/// trajectory (zero-order-hold controls, as the OCP returns and the verifier integrates) the
/// resampled guess is then dynamically consistent wherever its intervals do not straddle a
/// control switch; the last sample is `traj`'s own end. Empty for an empty trajectory.
pub fn resample_integrated(traj: &Trajectory, n_intervals: usize, wheelbase_m: f64) -> Trajectory {
    let n = n_intervals.max(1);
    let (Some(first), Some(last)) = (traj.samples.first(), traj.samples.last()) else {
        return Trajectory::default();
    };
    let (t0, t1) = (first.t_s, last.t_s);
    let mut samples = Vec::with_capacity(n + 1);
    for k in 0..=n {
        let t_s = t0 + (t1 - t0) * k as f64 / n as f64;
        if k == n {
            samples.push(TrajectorySample { t_s, ..*last });
            continue;
        }
        let j = traj.samples.partition_point(|s| s.t_s <= t_s).max(1) - 1;
        samples.push(advance_held(
            &traj.samples[j],
            t_s,
            wheelbase_m,
            RESAMPLE_RK4_STEP_S,
        ));
    }
    Trajectory { samples }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vehicle_model::bicycle::rk4_step;

    /// A solved-looking trajectory: `n` intervals of `h_s`, each control held over its
    /// interval, states integrated finely (what the verifier would find).
    fn zoh_trajectory(controls: &[[f64; 2]], h_s: f64, wheelbase_m: f64) -> Trajectory {
        let mut x = [1.0, -2.0, 0.3, 0.5, 0.0];
        let mut samples = Vec::new();
        for (k, u) in controls.iter().enumerate() {
            samples.push(sample_of(k as f64 * h_s, &x, u));
            for _ in 0..200 {
                x = rk4_step(&x, u, wheelbase_m, h_s / 200.0);
            }
        }
        samples.push(sample_of(controls.len() as f64 * h_s, &x, &[0.0, 0.0]));
        Trajectory { samples }
    }

    fn sample_of(t_s: f64, x: &[f64; 5], u: &[f64; 2]) -> TrajectorySample {
        TrajectorySample {
            t_s,
            state: FullState::from_model(*x, *u),
        }
    }

    /// Largest gap between a resampled node integrated over one interval with its own
    /// control and the next node (the OCP's dynamics defect of the first iterate).
    fn max_defect(t: &Trajectory, wheelbase_m: f64) -> f64 {
        t.samples
            .windows(2)
            .map(|w| {
                let h = w[1].t_s - w[0].t_s;
                let x = advance_held(&w[0], w[1].t_s, wheelbase_m, h / 50.0)
                    .state
                    .model_state();
                let e = &w[1].state;
                e.model_state()
                    .iter()
                    .zip(&x)
                    .fold(0.0f64, |m, (p, q)| m.max((p - q).abs()))
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn integrated_resampling_keeps_a_solved_trajectory_consistent_where_interpolation_cuts_chords()
    {
        let l = VehicleParams::default().wheelbase_m;
        // Accelerate while steering in, cruise on the arc, brake while steering out: 1 s
        // intervals, as a screened plan has.
        let controls = [
            [1.0, 0.3],
            [0.5, 0.0],
            [0.0, 0.0],
            [-0.5, -0.3],
            [-1.0, 0.0],
        ];
        let coarse = zoh_trajectory(&controls, 1.0, l);
        // Three fine intervals per coarse one: no fine interval straddles a control switch.
        let integrated = resample_integrated(&coarse, 15, l);
        let interpolated = resample_uniform(&coarse, 15);
        assert_eq!(integrated.samples.len(), 16);
        assert!(
            max_defect(&integrated, l) < 1e-6,
            "{}",
            max_defect(&integrated, l)
        );
        assert!(
            max_defect(&interpolated, l) > 1e-3,
            "{}",
            max_defect(&interpolated, l)
        );
        // The nodes it shares with the coarse trajectory are the coarse samples.
        for (k, c) in coarse.samples.iter().enumerate() {
            let f = &integrated.samples[3 * k].state;
            assert!(
                (f.x_m - c.state.x_m).abs() < 1e-9
                    && (f.theta_rad - c.state.theta_rad).abs() < 1e-9
            );
            assert_eq!(integrated.samples[3 * k].t_s, c.t_s);
        }
        assert!(resample_integrated(&Trajectory::default(), 4, l)
            .samples
            .is_empty());
    }

    fn line(n: usize, dir: f64) -> Vec<PathPose> {
        (0..=n)
            .map(|i| PathPose {
                x_m: dir * i as f64 * 0.1,
                y_m: 0.0,
                theta_rad: 0.0,
                direction: dir,
                steer_rad: 0.0,
            })
            .collect()
    }

    #[test]
    fn straight_rest_to_rest_matches_the_trapezoid() {
        let v = VehicleParams::default();
        let cfg = ProfileConfig {
            speed_fraction: 1.0,
            accel_fraction: 1.0,
            steer_smoothing_m: 1.0,
        };
        // 20 m at v_max 3, a_max 2: 1.5 s up (2.25 m), 15.5 m cruise (5.1667 s), 1.5 s down.
        let t = time_parametrise(&line(200, 1.0), &v, &cfg, 0.0, 0.0);
        assert!(
            (t.duration_s() - (3.0 + 15.5 / 3.0)).abs() < 1e-3,
            "{}",
            t.duration_s()
        );
        assert!(t
            .samples
            .iter()
            .all(|s| s.state.v_mps >= 0.0 && s.state.v_mps <= 3.0 + 1e-9));
        // Short and reversing: 2 m, peak sqrt(a d) = 2 m/s, total 2 s.
        let t = time_parametrise(&line(20, -1.0), &v, &cfg, 0.0, 0.0);
        assert!((t.duration_s() - 2.0).abs() < 1e-2, "{}", t.duration_s());
        assert!(t.samples.iter().all(|s| s.state.v_mps <= 0.0));
        let r = resample_uniform(&t, 10);
        assert_eq!(r.samples.len(), 11);
        assert!((r.samples[10].state.x_m + 2.0).abs() < 1e-9);
    }

    #[test]
    fn steering_changes_slow_the_car_down() {
        let v = VehicleParams::default();
        let cfg = ProfileConfig::default();
        // 20 m straight, the steering jumping from 0 to 0.68 rad at 10 m.
        let mut p = line(200, 1.0);
        for q in p.iter_mut().skip(100) {
            q.steer_rad = 0.68;
        }
        let t = time_parametrise(&p, &v, &cfg, 0.0, 0.0);
        let mid = t
            .samples
            .iter()
            .find(|s| (s.state.x_m - 10.0).abs() < 1e-9)
            .unwrap();
        // Smoothed over 1.5 m: dphi/ds = 0.68 / 1.5, so v <= 0.9 * 0.7 / (0.68 / 1.5) = 1.39.
        assert!(mid.state.v_mps <= 0.9 * 0.7 * 1.5 / 0.68 + 1e-9, "{mid:?}");
        assert!(
            t.samples.iter().any(|s| s.state.v_mps > 2.6),
            "cruises elsewhere"
        );
        assert!(t
            .samples
            .iter()
            .all(|s| s.state.omega_radps.abs() <= 0.7 && s.state.a_mps2.abs() <= 2.0));
        let last = t.samples.last().unwrap();
        assert!((last.state.phi_rad - 0.68).abs() < 1e-9);
    }

    #[test]
    fn direction_change_stops_the_car() {
        let v = VehicleParams::default();
        let mut p = line(20, 1.0);
        let back: Vec<PathPose> = (1..=10)
            .map(|i| PathPose {
                x_m: 2.0 - i as f64 * 0.1,
                direction: -1.0,
                ..p[0]
            })
            .collect();
        p.extend(back);
        let t = time_parametrise(&p, &v, &ProfileConfig::default(), 0.0, 0.0);
        let turn = t
            .samples
            .iter()
            .find(|s| (s.state.x_m - 2.0).abs() < 1e-9)
            .unwrap();
        assert_eq!(turn.state.v_mps, 0.0);
        assert!(t.samples.windows(2).all(|w| w[1].t_s > w[0].t_s));
        assert!(
            time_parametrise(&[], &v, &ProfileConfig::default(), 0.0, 0.0)
                .samples
                .is_empty()
        );
    }
}
