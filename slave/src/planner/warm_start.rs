//! Time parametrisation of the geometric warm start (issue 5, item 2): a hybrid A* path is cut
//! at its direction changes, each piece gets a trapezoidal speed profile (accelerate, cruise,
//! brake; at rest at every change of direction), and the result is a [`Trajectory`] that the OCP
//! takes as its initial guess. Also uniform resampling to the OCP's node times.

use shared::angle::wrap_to_pi;
use shared::vehicle::VehicleParams;

use super::hybrid_astar::PathPose;
use crate::trajectory::{Trajectory, TrajectorySample};

/// Speed and acceleration of the trapezoidal profile as fractions of the vehicle's limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProfileConfig {
    /// Cruise speed as a fraction of `v_max`.
    pub speed_fraction: f64,
    /// Acceleration and braking as a fraction of `a_max`.
    pub accel_fraction: f64,
}

impl Default for ProfileConfig {
    fn default() -> Self {
        Self {
            speed_fraction: 0.9,
            accel_fraction: 0.9,
        }
    }
}

/// Time along a trapezoidal profile of length `len_m` with boundary speeds `v0`, `v1`, cruise
/// `vc` and acceleration `a`, at arc length `s_m`; also the speed there and the signed
/// acceleration. Boundary speeds that cannot be met are relaxed (it is only a guess).
fn profile_at(s_m: f64, len_m: f64, v0: f64, v1: f64, vc: f64, a: f64) -> (f64, f64, f64) {
    let vp = vc
        .min(
            ((2.0 * a * len_m + v0 * v0 + v1 * v1) / 2.0)
                .max(0.0)
                .sqrt(),
        )
        .max(v0.min(v1));
    let s_acc = ((vp * vp - v0 * v0) / (2.0 * a)).max(0.0);
    let s_dec = ((vp * vp - v1 * v1) / (2.0 * a)).max(0.0);
    let s_cruise = (len_m - s_acc - s_dec).max(0.0);
    let t_acc = (vp - v0).max(0.0) / a;
    let t_cruise = if vp > 0.0 { s_cruise / vp } else { 0.0 };
    if s_m <= s_acc {
        let v = (v0 * v0 + 2.0 * a * s_m).sqrt();
        ((v - v0) / a, v, a)
    } else if s_m <= s_acc + s_cruise {
        (t_acc + (s_m - s_acc) / vp.max(1e-9), vp, 0.0)
    } else {
        let rem = (len_m - s_m).max(0.0);
        let v = (v1 * v1 + 2.0 * a * rem).sqrt().min(vp);
        (t_acc + t_cruise + (vp - v) / a, v, -a)
    }
}

/// Turns a geometric path into a trajectory with a trapezoidal speed profile per direction
/// segment. `v_start_mps` / `v_end_mps` are the signed boundary speeds (used when their sign
/// matches the first / last segment's direction, else the profile starts / ends at rest).
/// Returns an empty trajectory for an empty path.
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
    // Segment boundaries: pose i starts a new segment when its direction differs from i-1's.
    let mut bounds_idx = vec![0usize];
    for i in 2..path.len() {
        if path[i].direction != path[i - 1].direction {
            bounds_idx.push(i - 1);
        }
    }
    bounds_idx.push(path.len() - 1);
    let n_seg = bounds_idx.len() - 1;
    let mut t0 = 0.0;
    for (j, w) in bounds_idx.windows(2).enumerate() {
        let (i0, i1) = (w[0], w[1]);
        let dir = path[(i0 + 1).min(i1)].direction;
        let mut s_acc = vec![0.0];
        for i in i0 + 1..=i1 {
            let d = (path[i].x_m - path[i - 1].x_m).hypot(path[i].y_m - path[i - 1].y_m);
            s_acc.push(s_acc.last().copied().unwrap_or(0.0) + d);
        }
        let len = s_acc.last().copied().unwrap_or(0.0);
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
        let first = if j == 0 { i0 } else { i0 + 1 };
        for i in first..=i1 {
            let (t, v, acc) = profile_at(s_acc[i - i0], len, v0, v1, vc, a);
            let p = path[i];
            let t_s = t0 + t;
            if let Some(last) = samples.last() {
                if t_s <= last.t_s + 1e-9 {
                    continue;
                }
            }
            samples.push(TrajectorySample {
                t_s,
                x_m: p.x_m,
                y_m: p.y_m,
                theta_rad: p.theta_rad,
                v_mps: dir * v,
                phi_rad: path[(i + 1).min(i1)].steer_rad,
                a_mps2: dir * acc,
                omega_radps: 0.0,
            });
        }
        t0 += profile_at(len, len, v0, v1, vc, a).0;
    }
    // Make the heading continuous (unwrapped) so interpolation and the OCP see no 2 pi jumps.
    for i in 1..samples.len() {
        let d = wrap_to_pi(samples[i].theta_rad - samples[i - 1].theta_rad);
        samples[i].theta_rad = samples[i - 1].theta_rad + d;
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

#[cfg(test)]
mod tests {
    use super::*;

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
        };
        // 20 m at v_max 3, a_max 2: 1.5 s up (2.25 m), 15.5 m cruise (5.1667 s), 1.5 s down.
        let t = time_parametrise(&line(200, 1.0), &v, &cfg, 0.0, 0.0);
        assert!(
            (t.duration_s() - (3.0 + 15.5 / 3.0)).abs() < 1e-6,
            "{}",
            t.duration_s()
        );
        assert!(t
            .samples
            .iter()
            .all(|s| s.v_mps >= 0.0 && s.v_mps <= 3.0 + 1e-9));
        // Short and reversing: 2 m, peak sqrt(a d) = 2 m/s, total 2 s.
        let t = time_parametrise(&line(20, -1.0), &v, &cfg, 0.0, 0.0);
        assert!((t.duration_s() - 2.0).abs() < 1e-6);
        assert!(t.samples.iter().all(|s| s.v_mps <= 0.0));
        let r = resample_uniform(&t, 10);
        assert_eq!(r.samples.len(), 11);
        assert!((r.samples[10].x_m + 2.0).abs() < 1e-9);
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
            .find(|s| (s.x_m - 2.0).abs() < 1e-9)
            .unwrap();
        assert_eq!(turn.v_mps, 0.0);
        assert!(t.samples.windows(2).all(|w| w[1].t_s > w[0].t_s));
        assert!(
            time_parametrise(&[], &v, &ProfileConfig::default(), 0.0, 0.0)
                .samples
                .is_empty()
        );
    }
}
