//! Lower bounds on a connector's duration, used to solve the candidates cheapest-first and to
//! prune those that cannot beat the best verified candidate (see [`super::candidates`]).
//!
//! The bound relaxes the car to a point that may drive in any direction: the connector's path is
//! at least the straight chord `d` between the junction positions, its speed `s = |v|` stays in
//! `[0, v_max]` and changes at most at `a_max` (`|d|v|/dt| <= |a| <= a_max`), and it starts and
//! ends at the junction speeds `|v0|`, `|v1|`. The largest distance such a speed profile covers in
//! time `T` is `D(T) = integral_0^T min(v_max, |v0| + a_max t, |v1| + a_max (T - t)) dt` (a
//! trapezoid), so the connector needs at least the smallest `T >= ||v1| - |v0|| / a_max` with
//! `D(T) >= d`. [`min_connector_time_s`] finds it by bisection on the exact piecewise-linear
//! integral. Heading, steering and the kinematic constraints only make the true connector longer,
//! so the bound is valid for every connector the OCP can return (the OCP bounds `v` and `a` by
//! the same limits as hard variable bounds).

/// Relative accuracy of the bisection; the returned value is the lower end of the bracket, so it
/// never exceeds the true minimum.
const BISECTION_STEPS: usize = 60;

/// The largest distance a speed profile starting at `s0` and ending at `s1` (both `>= 0`),
/// bounded by `v_max` and changing at most at `a_max`, covers in `t_s` seconds, m. Requires
/// `t_s >= |s1 - s0| / a_max` (otherwise no such profile exists; the value is then still the
/// integral of the pointwise minimum, a valid upper bound).
pub fn max_distance_m(t_s: f64, s0_mps: f64, s1_mps: f64, v_max_mps: f64, a_max_mps2: f64) -> f64 {
    if t_s <= 0.0 {
        return 0.0;
    }
    let f = |t: f64| {
        v_max_mps
            .min(s0_mps + a_max_mps2 * t)
            .min(s1_mps + a_max_mps2 * (t_s - t))
            .max(0.0)
    };
    // Breakpoints of the piecewise-linear envelope: where each ramp meets v_max and where the
    // two ramps cross. The trapezoid rule is exact between consecutive breakpoints.
    let mut pts = [
        0.0,
        t_s,
        (v_max_mps - s0_mps) / a_max_mps2,
        t_s - (v_max_mps - s1_mps) / a_max_mps2,
        (s1_mps - s0_mps + a_max_mps2 * t_s) / (2.0 * a_max_mps2),
    ];
    for p in &mut pts {
        *p = if p.is_finite() {
            p.clamp(0.0, t_s)
        } else {
            0.0
        };
    }
    pts.sort_by(f64::total_cmp);
    pts.windows(2)
        .map(|w| 0.5 * (f(w[0]) + f(w[1])) * (w[1] - w[0]))
        .sum()
}

/// A lower bound on the duration of any connector from speed `v0_mps` to `v1_mps` whose
/// positions are `chord_m` apart (see the module doc), s. Returns 0 for non-finite or
/// non-positive limits (no bound), so a bad input never prunes a candidate.
pub fn min_connector_time_s(
    chord_m: f64,
    v0_mps: f64,
    v1_mps: f64,
    v_max_mps: f64,
    a_max_mps2: f64,
) -> f64 {
    let finite = [chord_m, v0_mps, v1_mps, v_max_mps, a_max_mps2]
        .iter()
        .all(|v| v.is_finite());
    if !finite || v_max_mps <= 0.0 || a_max_mps2 <= 0.0 {
        return 0.0;
    }
    let s0 = v0_mps.abs().min(v_max_mps);
    let s1 = v1_mps.abs().min(v_max_mps);
    let d = chord_m.max(0.0);
    let mut lo = (s1 - s0).abs() / a_max_mps2;
    if max_distance_m(lo, s0, s1, v_max_mps, a_max_mps2) >= d {
        return lo;
    }
    // At T = lo + 2 v_max / a_max + d / v_max the profile can reach v_max and cruise the whole
    // chord, so D(T) >= d.
    let mut hi = lo + 2.0 * v_max_mps / a_max_mps2 + d / v_max_mps;
    for _ in 0..BISECTION_STEPS {
        let mid = 0.5 * (lo + hi);
        if max_distance_m(mid, s0, s1, v_max_mps, a_max_mps2) >= d {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    lo
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cruising_at_v_max_needs_chord_over_v_max() {
        let t = min_connector_time_s(9.0, 3.0, 3.0, 3.0, 2.0);
        assert!((t - 3.0).abs() < 1e-9, "{t}");
        // Reverse speeds count by magnitude.
        let t = min_connector_time_s(9.0, -3.0, 3.0, 3.0, 2.0);
        assert!((t - 3.0).abs() < 1e-9, "{t}");
    }

    #[test]
    fn from_rest_to_rest_is_the_bang_bang_time() {
        // Triangle profile: d = a T^2 / 4 -> T = 2 sqrt(d / a) while the peak a T / 2 <= v_max.
        let t = min_connector_time_s(2.0, 0.0, 0.0, 3.0, 2.0);
        assert!((t - 2.0).abs() < 1e-9, "{t}");
        // Long chord: accelerate 1.5 s, cruise, brake 1.5 s: T = d / v_max + v_max / a.
        let t = min_connector_time_s(30.0, 0.0, 0.0, 3.0, 2.0);
        assert!((t - (10.0 + 1.5)).abs() < 1e-9, "{t}");
    }

    #[test]
    fn a_speed_change_needs_its_ramp_even_for_a_zero_chord() {
        let t = min_connector_time_s(0.0, 0.0, 3.0, 3.0, 2.0);
        assert!((t - 1.5).abs() < 1e-12, "{t}");
        assert!(min_connector_time_s(0.0, 1.0, 1.0, 3.0, 2.0) == 0.0);
    }

    #[test]
    fn bound_never_exceeds_a_feasible_profile() {
        // A feasible profile: 1 -> 3 m/s in 1 s, cruise 2 s, 3 -> 2 in 0.5 s: 2 + 6 + 1.25 m.
        let d = 2.0 + 6.0 + 1.25;
        let t = min_connector_time_s(d, 1.0, 2.0, 3.0, 2.0);
        assert!(t <= 3.5 + 1e-12, "{t}");
        assert!(t > 3.0, "{t}");
        // And it is tight for the optimal profile of that chord: D(t) reaches d.
        assert!((max_distance_m(t, 1.0, 2.0, 3.0, 2.0) - d).abs() < 1e-6);
    }

    #[test]
    fn bad_limits_give_no_bound() {
        assert_eq!(min_connector_time_s(5.0, 0.0, 0.0, 0.0, 2.0), 0.0);
        assert_eq!(min_connector_time_s(5.0, 0.0, 0.0, 3.0, -1.0), 0.0);
        assert_eq!(min_connector_time_s(f64::NAN, 0.0, 0.0, 3.0, 2.0), 0.0);
    }
}
