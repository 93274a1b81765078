//! Candidate connectors and their selection (eq. 20 and the two loops of Algorithm 2).
//!
//! Sampling (the paper only says it "reverts backwards" on both trajectories and picks points):
//! - `N_orig` junction times on the **original** (current) trajectory, evenly spaced over
//!   `[t0 + t_think, t0 + t_think + original_window_s]` (just the first for `N_orig = 1`): the
//!   vehicle keeps driving the original while the worker thinks, so no junction may lie before
//!   `t0 + t_think`.
//! - `N_int` junction times on the **intended** trajectory, evenly spaced over
//!   `[t0 + intention_start_s, t0 + intention_start_s + intention_window_s]` (clamped to the
//!   intended trajectory).
//! - Every time is snapped to the first trajectory node at or after it, duplicates removed, so
//!   junctions are node states (see [`super::integrate`]).
//!
//! Every pair (i, j) gets a connector from the planner (no obstacle constraints), solved in
//! parallel with rayon (in the pool the caller installs; the think worker owns one). A candidate
//! is rejected when its connector fails, collides (planner's collision check against all known
//! obstacles) or when the original between `t0 + t_think` and its first junction collides. The
//! cost of a candidate is the total time of its integrated trajectory,
//! `(t_i - t_start) + T_connector + (t_end_intended - t_j)` (Table 3's cost). The cheapest
//! candidate whose whole future integrated trajectory (from `t0 + t_think`) is collision-free wins.

use std::time::Instant;

use rayon::prelude::*;
use shared::scenario::{Bounds, Obstacle};

use super::error::SpliceError;
use super::integrate::{integrate, Integrated};
use super::intended::node_at_or_after;
use super::planner_api::SplicePlanner;
use crate::planner::types::FullState;
use crate::trajectory::Trajectory;

/// How junctions are sampled (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SamplingSettings {
    /// Samples on the original trajectory, N_orig.
    pub n_original: usize,
    /// Samples on the intended trajectory, N_int.
    pub n_intention: usize,
    /// Think budget: no junction before `t0 + t_think_s`, s.
    pub t_think_s: f64,
    /// Span of the original samples after `t0 + t_think_s`, s.
    pub original_window_s: f64,
    /// First intended sample, s after t0.
    pub intention_start_s: f64,
    /// Span of the intended samples, s.
    pub intention_window_s: f64,
}

impl Default for SamplingSettings {
    /// The paper's 3 x 3 (nine candidates).
    fn default() -> Self {
        Self {
            n_original: 3,
            n_intention: 3,
            t_think_s: 0.2,
            original_window_s: 1.0,
            intention_start_s: 2.5,
            intention_window_s: 2.0,
        }
    }
}

impl SamplingSettings {
    /// Checks counts and times; names the offending field.
    pub fn validate(&self) -> Result<(), SpliceError> {
        let bad = |what: String| Err(SpliceError::InvalidInput { what });
        if self.n_original == 0 || self.n_intention == 0 {
            return bad(format!(
                "sampling: n_original = {} and n_intention = {} must be >= 1",
                self.n_original, self.n_intention
            ));
        }
        for (name, v) in [
            ("t_think_s", self.t_think_s),
            ("original_window_s", self.original_window_s),
            ("intention_start_s", self.intention_start_s),
            ("intention_window_s", self.intention_window_s),
        ] {
            if !v.is_finite() || v < 0.0 {
                return bad(format!("sampling: {name} = {v} must be finite and >= 0"));
            }
        }
        Ok(())
    }
}

/// Node indices for `n` times evenly spaced over `[from_s, from_s + span_s]`, deduplicated.
pub fn sample_nodes(traj: &Trajectory, from_s: f64, span_s: f64, n: usize) -> Vec<usize> {
    let mut out: Vec<usize> = Vec::with_capacity(n);
    for k in 0..n {
        let t = if n == 1 {
            from_s
        } else {
            from_s + span_s * k as f64 / (n - 1) as f64
        };
        if t > traj.end_time_s() + 1e-9 {
            break;
        }
        if let Some(idx) = node_at_or_after(traj, t) {
            if out.last() != Some(&idx) {
                out.push(idx);
            }
        }
    }
    out
}

/// One candidate connector and its verdict (a row of `splice.json`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CandidateReport {
    /// Index among the original samples.
    pub i: usize,
    /// Index among the intended samples.
    pub j: usize,
    /// Node of the original at the first junction.
    pub original_node: usize,
    /// Node of the intended at the second junction.
    pub intended_node: usize,
    /// First junction time (original time base), s.
    pub t_original_s: f64,
    /// Second junction time on the intended trajectory (its own time base), s.
    pub t_intended_s: f64,
    /// Connector duration, s (`None` when the solver failed).
    pub connector_s: Option<f64>,
    /// Connector (or the original before it) collides with a known obstacle.
    pub collision: bool,
    /// Total integrated time, s (`None` when the solver failed).
    pub total_s: Option<f64>,
    /// Solver error text, when it failed.
    pub error: Option<String>,
    /// Solve wall time of this connector, ms.
    pub solve_ms: f64,
}

/// The outcome of candidate selection.
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// Every candidate, in (i, j) order.
    pub candidates: Vec<CandidateReport>,
    /// Index into `candidates` of the chosen one.
    pub chosen: usize,
    /// Every solved connector (times from 0), parallel to `candidates`.
    pub connectors: Vec<Option<Trajectory>>,
    /// The integrated trajectory of the chosen candidate.
    pub integrated: Integrated,
}

impl Selection {
    /// The chosen candidate's report.
    pub fn chosen_report(&self) -> &CandidateReport {
        &self.candidates[self.chosen]
    }
}

/// Samples, solves, checks and selects (see the module doc). `cancelled` is polled between
/// stages and before each connector.
#[allow(clippy::too_many_arguments)]
pub fn select<P: SplicePlanner + ?Sized>(
    planner: &P,
    original: &Trajectory,
    intended: &Trajectory,
    t0_s: f64,
    settings: &SamplingSettings,
    obstacles: &[Obstacle],
    bounds: &Bounds,
    deadline: Option<Instant>,
    cancelled: &(dyn Fn() -> bool + Sync),
) -> Result<Selection, SpliceError> {
    settings.validate()?;
    if original.samples.len() < 2 || intended.samples.len() < 2 {
        return Err(SpliceError::InvalidInput {
            what: format!(
                "select: original has {} and intended {} samples, both need >= 2",
                original.samples.len(),
                intended.samples.len()
            ),
        });
    }
    let t_from = t0_s + settings.t_think_s;
    let orig_nodes = sample_nodes(
        original,
        t_from,
        settings.original_window_s,
        settings.n_original,
    );
    let int_nodes = sample_nodes(
        intended,
        t0_s + settings.intention_start_s,
        settings.intention_window_s,
        settings.n_intention,
    );
    if orig_nodes.is_empty() || int_nodes.is_empty() {
        return Err(SpliceError::InvalidInput {
            what: format!(
                "select: no junction samples (original ends at {:.3} s, first junction {t_from:.3} s; \
                 intended ends at {:.3} s)",
                original.end_time_s(),
                intended.end_time_s()
            ),
        });
    }
    let from_node = node_at_or_after(original, t_from).unwrap_or(0);
    // The vehicle still drives the original from t_from to each first junction.
    let prefix_clear: Vec<bool> = orig_nodes
        .iter()
        .map(|&i| {
            let seg = Trajectory {
                samples: original.samples[from_node.min(i)..=i].to_vec(),
            };
            planner.collision_free(&seg, obstacles, bounds)
        })
        .collect();
    let pairs: Vec<(usize, usize)> = (0..orig_nodes.len())
        .flat_map(|i| (0..int_nodes.len()).map(move |j| (i, j)))
        .collect();
    let t_start = original.start_time_s();
    let t_end_int = intended.end_time_s();
    let solved: Vec<(CandidateReport, Option<Trajectory>)> = pairs
        .par_iter()
        .map(|&(i, j)| {
            let on = orig_nodes[i];
            let jn = int_nodes[j];
            let o = &original.samples[on];
            let q = &intended.samples[jn];
            let mut rep = CandidateReport {
                i,
                j,
                original_node: on,
                intended_node: jn,
                t_original_s: o.t_s,
                t_intended_s: q.t_s,
                connector_s: None,
                collision: false,
                total_s: None,
                error: None,
                solve_ms: 0.0,
            };
            if cancelled() {
                rep.error = Some("cancelled".into());
                return (rep, None);
            }
            let t = Instant::now();
            let res = planner.connector(
                FullState::from_sample(o),
                FullState::from_sample(q),
                deadline,
            );
            rep.solve_ms = t.elapsed().as_secs_f64() * 1e3;
            match res {
                Ok(c) => {
                    let t_c = c.duration_s();
                    rep.connector_s = Some(t_c);
                    rep.total_s = Some((o.t_s - t_start) + t_c + (t_end_int - q.t_s));
                    rep.collision = !prefix_clear[i]
                        || !planner.collision_free(&c.shifted(o.t_s), obstacles, bounds);
                    (rep, Some(c))
                }
                Err(e) => {
                    rep.error = Some(e.to_string());
                    (rep, None)
                }
            }
        })
        .collect();
    if cancelled() {
        return Err(SpliceError::Cancelled {
            stage: "connectors",
        });
    }
    let (mut candidates, connectors): (Vec<_>, Vec<_>) = solved.into_iter().unzip();
    let mut order: Vec<usize> = (0..candidates.len())
        .filter(|&k| candidates[k].total_s.is_some() && !candidates[k].collision)
        .collect();
    order.sort_by(|&a, &b| {
        let ta = candidates[a].total_s.unwrap_or(f64::INFINITY);
        let tb = candidates[b].total_s.unwrap_or(f64::INFINITY);
        ta.total_cmp(&tb).then(a.cmp(&b))
    });
    let mut first_error = None;
    for k in order {
        let (Some(conn), rep) = (&connectors[k], &candidates[k]) else {
            continue;
        };
        let integrated = match integrate(
            original,
            rep.original_node,
            conn,
            intended,
            rep.intended_node,
        ) {
            Ok(x) => x,
            Err(e) => {
                first_error.get_or_insert(e);
                continue;
            }
        };
        let future = Trajectory {
            samples: integrated.trajectory.samples[from_node.min(rep.original_node)..].to_vec(),
        };
        if planner.collision_free(&future, obstacles, bounds) {
            return Ok(Selection {
                candidates,
                chosen: k,
                connectors,
                integrated,
            });
        }
        candidates[k].collision = true;
    }
    if let Some(e) = first_error {
        return Err(e);
    }
    let colliding = candidates.iter().filter(|c| c.collision).count();
    let failed = candidates.iter().filter(|c| c.total_s.is_none()).count();
    Err(SpliceError::AllCandidatesRejected {
        total: candidates.len(),
        colliding,
        failed,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::splice::planner_api::test_support::{lerp_trajectory, LerpPlanner};

    fn bounds() -> Bounds {
        Bounds {
            x_min: -30.0,
            x_max: 30.0,
            y_min: -30.0,
            y_max: 30.0,
        }
    }

    fn moving(x: f64, y: f64) -> FullState {
        FullState {
            v_mps: 1.0,
            ..FullState::at_rest(x, y, 0.0)
        }
    }

    /// Original along y = 0, intended along y = 6 after a ramp; total times make the candidates
    /// with the latest intended junction cheapest.
    fn setup() -> (Trajectory, Trajectory) {
        let original = lerp_trajectory(moving(0.0, 0.0), moving(20.0, 0.0), 60);
        let intended = lerp_trajectory(moving(0.0, 0.0), moving(20.0, 6.0), 60);
        (original, intended)
    }

    fn settings() -> SamplingSettings {
        SamplingSettings {
            n_original: 3,
            n_intention: 3,
            t_think_s: 0.5,
            original_window_s: 1.0,
            intention_start_s: 2.0,
            intention_window_s: 4.0,
        }
    }

    #[test]
    fn picks_the_shortest_collision_free_candidate() {
        let (o, q) = setup();
        let p = LerpPlanner::default();
        let s = select(&p, &o, &q, 0.0, &settings(), &[], &bounds(), None, &|| {
            false
        })
        .unwrap();
        assert_eq!(s.candidates.len(), 9);
        let best = s
            .candidates
            .iter()
            .filter_map(|c| c.total_s)
            .fold(f64::INFINITY, f64::min);
        assert_eq!(s.chosen_report().total_s, Some(best));
        assert!((s.integrated.trajectory.duration_s() - best).abs() < 1e-9);
        assert!(s.candidates.iter().all(|c| c.t_original_s >= 0.5));
    }

    #[test]
    fn a_candidate_crossing_an_obstacle_is_never_chosen() {
        let (o, q) = setup();
        // A tiny vehicle (R ~ 0.07 m) so a small obstacle can block exactly one connector.
        let p = LerpPlanner {
            vehicle: shared::vehicle::VehicleParams {
                wheelbase_m: 0.1,
                front_overhang_m: 0.05,
                rear_overhang_m: 0.05,
                width_m: 0.1,
                ..Default::default()
            },
            ..LerpPlanner::default()
        };
        let free = select(&p, &o, &q, 0.0, &settings(), &[], &bounds(), None, &|| {
            false
        })
        .unwrap();
        let best = free.chosen;
        // A small obstacle on the best connector's midpoint, away from both trajectories.
        let conn = free.connectors[best].as_ref().unwrap();
        let mid = conn.sample_at(conn.duration_s() / 2.0).unwrap();
        let (c, _) = p.vehicle.disk_centres(mid.x_m, mid.y_m, mid.theta_rad);
        let obstacle = Obstacle {
            vertices: vec![
                [c[0] - 0.1, c[1] - 0.1],
                [c[0] + 0.1, c[1] - 0.1],
                [c[0] + 0.1, c[1] + 0.1],
                [c[0] - 0.1, c[1] + 0.1],
            ],
        };
        let obs = [obstacle];
        let s = select(&p, &o, &q, 0.0, &settings(), &obs, &bounds(), None, &|| {
            false
        })
        .unwrap();
        assert!(s.candidates[best].collision);
        assert_ne!(s.chosen, best);
        let chosen = s.connectors[s.chosen].as_ref().unwrap();
        assert!(p.collision_free(chosen, &obs, &bounds()));
        assert!(s.chosen_report().total_s >= free.chosen_report().total_s);
    }

    #[test]
    fn all_candidates_colliding_is_a_typed_failure() {
        let (o, q) = setup();
        let p = LerpPlanner::default();
        // A wall across everything ahead of the junctions.
        let wall = Obstacle {
            vertices: vec![[8.0, -20.0], [9.0, -20.0], [9.0, 20.0], [8.0, 20.0]],
        };
        let e = select(
            &p,
            &o,
            &q,
            0.0,
            &settings(),
            &[wall],
            &bounds(),
            None,
            &|| false,
        )
        .unwrap_err();
        match e {
            SpliceError::AllCandidatesRejected {
                total, colliding, ..
            } => assert_eq!((total, colliding), (9, 9)),
            other => panic!("unexpected {other}"),
        }
    }

    #[test]
    fn solver_failures_are_reported_and_skipped() {
        let (o, q) = setup();
        let p = LerpPlanner {
            fail_connector_beyond_x_m: 5.0,
            ..LerpPlanner::default()
        };
        let s = select(&p, &o, &q, 0.0, &settings(), &[], &bounds(), None, &|| {
            false
        })
        .unwrap();
        let failed = s.candidates.iter().filter(|c| c.error.is_some()).count();
        assert!(failed > 0 && failed < 9, "failed {failed}");
        assert!(s.chosen_report().error.is_none());
        let p_all = LerpPlanner {
            fail_connector_beyond_x_m: -1.0,
            ..LerpPlanner::default()
        };
        let e = select(
            &p_all,
            &o,
            &q,
            0.0,
            &settings(),
            &[],
            &bounds(),
            None,
            &|| false,
        )
        .unwrap_err();
        assert!(
            matches!(e, SpliceError::AllCandidatesRejected { failed: 9, .. }),
            "{e}"
        );
    }

    #[test]
    fn bad_settings_and_cancellation_are_typed() {
        let (o, q) = setup();
        let p = LerpPlanner::default();
        let bad = SamplingSettings {
            n_original: 0,
            ..settings()
        };
        let e = select(&p, &o, &q, 0.0, &bad, &[], &bounds(), None, &|| false).unwrap_err();
        assert!(e.to_string().contains("n_original"), "{e}");
        let e = select(&p, &o, &q, 0.0, &settings(), &[], &bounds(), None, &|| true).unwrap_err();
        assert!(matches!(e, SpliceError::Cancelled { .. }), "{e}");
    }

    #[test]
    fn sample_nodes_snaps_and_dedups() {
        let (o, _) = setup();
        let dt = o.samples[1].t_s;
        let nodes = sample_nodes(&o, dt * 2.5, dt * 0.2, 3);
        assert_eq!(nodes, vec![3]);
        assert_eq!(sample_nodes(&o, 0.0, dt * 4.0, 5), vec![0, 1, 2, 3, 4]);
        assert!(sample_nodes(&o, o.end_time_s() + 1.0, 1.0, 3).is_empty());
    }
}
