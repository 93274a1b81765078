//! The integrated trajectory: original up to the first junction, the connector, the intended
//! trajectory after the second junction (Algorithm 2, the green dotted line of Fig. 6).
//!
//! A junction ([`super::candidates::Junction`]) is either a node of its trajectory or a time
//! between two nodes whose state is the preceding node's state integrated with that interval's
//! held control, so the part of the trajectory before it is followed exactly. The connector
//! starts and ends exactly at the two junction full states (eq. 20 fixes
//! `x, y, theta, v, phi, a, omega` at both ends); this module measures the jump at both junctions
//! and refuses to build a trajectory whose jump exceeds [`JUNCTION_TOLERANCE`]. With the
//! zero-order hold convention of [`vehicle_model::trajectory`], the control of the first junction
//! sample is the connector's first control (equal to the original's by the boundary condition)
//! and the control of the second junction sample is the intended's.

use shared::state::{FullState, TrajectorySample};
use vehicle_model::trajectory::Trajectory;

use super::candidates::Junction;
use super::error::SpliceError;

/// Largest allowed jump in the full state at a junction (heading wrapped).
pub const JUNCTION_TOLERANCE: f64 = 1e-6;

/// An integrated trajectory and where its junctions are.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Integrated {
    /// The whole trajectory, in the original's time base.
    pub trajectory: Trajectory,
    /// Time of the first junction (original -> connector), s.
    pub first_junction_s: f64,
    /// Time of the second junction (connector -> intended) on the integrated trajectory, s.
    pub second_junction_s: f64,
    /// Measured full-state jumps at the (first, second) junction.
    pub jumps: [f64; 2],
}

/// Largest absolute difference between two samples over the full state, heading wrapped.
pub fn full_state_jump(a: &TrajectorySample, b: &TrajectorySample) -> f64 {
    let x = a.state.to_array();
    let y = b.state.to_array();
    (0..7)
        .map(|k| {
            let d = y[k] - x[k];
            if k == 2 {
                shared::angle::wrap_to_pi(d).abs()
            } else {
                d.abs()
            }
        })
        .fold(0.0, f64::max)
}

/// Builds `original[..=i] + connector + intended[j..]` for junctions at nodes `i` and `j`.
/// `connector` has times from 0; the intended part is shifted so that its sample `j` lands at the
/// connector's end.
pub fn integrate(
    original: &Trajectory,
    i: usize,
    connector: &Trajectory,
    intended: &Trajectory,
    j: usize,
) -> Result<Integrated, SpliceError> {
    let invalid = |what: String| SpliceError::InvalidInput { what };
    let o = original.samples.get(i).ok_or_else(|| {
        invalid(format!(
            "first junction index {i} beyond the original ({} samples)",
            original.samples.len()
        ))
    })?;
    let q = intended.samples.get(j).ok_or_else(|| {
        invalid(format!(
            "second junction index {j} beyond the intended ({} samples)",
            intended.samples.len()
        ))
    })?;
    let at = |node: usize, sample: &TrajectorySample| Junction {
        node,
        at_node: true,
        sample: *sample,
    };
    integrate_junctions(original, &at(i, o), connector, intended, &at(j, q))
}

/// Builds original up to junction `first` + connector + intended from junction `second` on
/// (see the module doc). `connector` has times from 0; the intended part is shifted so that the
/// second junction lands at the connector's end.
pub fn integrate_junctions(
    original: &Trajectory,
    first: &Junction,
    connector: &Trajectory,
    intended: &Trajectory,
    second: &Junction,
) -> Result<Integrated, SpliceError> {
    let invalid = |what: String| SpliceError::InvalidInput { what };
    if first.node >= original.samples.len() || second.node >= intended.samples.len() {
        return Err(invalid(format!(
            "junction nodes {} / {} beyond the original ({} samples) / intended ({} samples)",
            first.node,
            second.node,
            original.samples.len(),
            intended.samples.len()
        )));
    }
    let (o, q) = (&first.sample, &second.sample);
    let (c0, c1) = match connector.samples.as_slice() {
        [first, .., last] => (first, last),
        _ => {
            return Err(invalid(format!(
                "connector has {} samples, needs >= 2",
                connector.samples.len()
            )))
        }
    };
    let t_c = c1.t_s - c0.t_s;
    if t_c.is_nan() || t_c <= 0.0 {
        return Err(invalid(format!(
            "connector duration {t_c} s is not positive"
        )));
    }
    let first_junction_s = o.t_s;
    let second_junction_s = first_junction_s + t_c;
    let jumps = [full_state_jump(o, c0), full_state_jump(c1, q)];
    for (k, (&jump, which)) in jumps.iter().zip(["first", "second"]).enumerate() {
        if jump.is_nan() || jump > JUNCTION_TOLERANCE {
            return Err(SpliceError::Discontinuity {
                which,
                t_s: if k == 0 {
                    first_junction_s
                } else {
                    second_junction_s
                },
                jump,
                tolerance: JUNCTION_TOLERANCE,
            });
        }
    }
    // Original nodes strictly before the junction (the node itself when the junction lies after it).
    let n_head = if first.at_node {
        first.node
    } else {
        first.node + 1
    };
    let tail = &intended.samples[second.node + 1..];
    let mut samples =
        Vec::with_capacity(n_head + connector.samples.len().saturating_sub(2) + 1 + tail.len());
    samples.extend_from_slice(&original.samples[..n_head]);
    // Junction 1: the original's state with the connector's first control.
    samples.push(TrajectorySample {
        state: FullState {
            a_mps2: c0.state.a_mps2,
            omega_radps: c0.state.omega_radps,
            ..o.state
        },
        ..*o
    });
    let n_c = connector.samples.len();
    samples.extend(
        connector.samples[1..n_c - 1]
            .iter()
            .map(|s| TrajectorySample {
                t_s: first_junction_s + (s.t_s - c0.t_s),
                ..*s
            }),
    );
    // Junction 2: the intended's state and control, then the intended's later nodes.
    let shift = second_junction_s - q.t_s;
    samples.push(TrajectorySample {
        t_s: second_junction_s,
        ..*q
    });
    samples.extend(tail.iter().map(|s| TrajectorySample {
        t_s: s.t_s + shift,
        ..*s
    }));
    Ok(Integrated {
        trajectory: Trajectory { samples },
        first_junction_s,
        second_junction_s,
        jumps,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner_api::test_support::lerp_trajectory;

    fn state(x: f64, y: f64, v: f64) -> FullState {
        FullState {
            x_m: x,
            y_m: y,
            v_mps: v,
            a_mps2: 0.3,
            ..FullState::default()
        }
    }

    #[test]
    fn integrated_is_continuous_at_both_junctions_and_strictly_timed() {
        let original = lerp_trajectory(state(0.0, 0.0, 1.0), state(10.0, 0.0, 1.0), 20);
        let intended =
            lerp_trajectory(state(0.0, 0.0, 1.0), state(10.0, 4.0, 1.0), 20).shifted(1.0);
        let (i, j) = (6, 12);
        let start = original.samples[i].state;
        let goal = intended.samples[j].state;
        let conn = lerp_trajectory(start, goal, 10);
        let out = integrate(&original, i, &conn, &intended, j).unwrap();
        assert!(out.jumps.iter().all(|&j| j <= JUNCTION_TOLERANCE));
        let s = &out.trajectory.samples;
        assert!(s.windows(2).all(|w| w[1].t_s > w[0].t_s));
        // The sample at each junction time equals both neighbours' full state.
        let at1 = out.trajectory.sample_at(out.first_junction_s).unwrap();
        assert!(full_state_jump(&at1, &original.samples[i]) < 1e-12);
        let at2 = out.trajectory.sample_at(out.second_junction_s).unwrap();
        assert!(full_state_jump(&at2, &intended.samples[j]) < 1e-12);
        assert_eq!(
            s.len(),
            i + 1 + (conn.samples.len() - 2) + (intended.samples.len() - j)
        );
        let t_total = out.trajectory.duration_s();
        let expect = original.samples[i].t_s
            + conn.duration_s()
            + (intended.end_time_s() - intended.samples[j].t_s);
        assert!((t_total - expect).abs() < 1e-12);
    }

    #[test]
    fn a_connector_that_misses_a_junction_is_refused() {
        let original = lerp_trajectory(state(0.0, 0.0, 1.0), state(10.0, 0.0, 1.0), 20);
        let intended = lerp_trajectory(state(0.0, 0.0, 1.0), state(10.0, 4.0, 1.0), 20);
        let start = original.samples[5].state;
        let mut goal = intended.samples[10].state;
        goal.phi_rad += 1e-3;
        let conn = lerp_trajectory(start, goal, 10);
        let e = integrate(&original, 5, &conn, &intended, 10).unwrap_err();
        assert!(
            matches!(
                e,
                SpliceError::Discontinuity {
                    which: "second",
                    ..
                }
            ),
            "{e}"
        );
        let e = integrate(&original, 99, &conn, &intended, 10).unwrap_err();
        assert!(matches!(e, SpliceError::InvalidInput { .. }), "{e}");
    }
}
