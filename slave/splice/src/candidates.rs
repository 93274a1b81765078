//! Candidate connectors and their selection (eq. 20 and the two loops of Algorithm 2).
//!
//! The paper says only that, once the intended trajectory is solved at `t0 + t_think`, it
//! "reverts backwards on the original trajectory and the intended trajectory, selects three
//! sampling points" on each. Two rules place the junctions ([`SamplingRule`]):
//!
//! - [`SamplingRule::RevertBackwards`] (the default; **our reading** of "reverts backwards"):
//!   both windows start at `a = t0 + t_think` (the vehicle keeps driving the original while the
//!   worker thinks, so no junction may lie before it). The original's window ends at its first
//!   contact with a known obstacle after `a` (the original was planned without the newly known
//!   obstacle, so that is the contact with it; double-circle footprint of eq. 16, checked every
//!   [`CONTACT_STEP_S`]), or at its end (also when the contact is already at `a`: no splice can
//!   avoid it, and every candidate's prefix collides). The intended's window ends at its arrival at the first
//!   pose it passes (the temporary goal `X_HIG`, or case 3's first middle goal; see
//!   [`arrival_time_s`]), or at its end when it passes none (the autonomous fallback). Each
//!   window `[a, b]` holds `N` interior samples `t = a + k (b - a) / (N + 1)`, `k = 1..N`
//!   ([`interior_times`]): distinct for any `N`, never a window end. A junction between two
//!   nodes gets its state by exact integration of the preceding interval with that interval's
//!   held control ([`junction_at`]; RK4 in steps of at most [`JUNCTION_RK4_STEP_S`]), so no
//!   sample is snapped to a node.
//! - [`SamplingRule::FixedWindows`]: `N_orig` times evenly spaced over
//!   `[t0 + t_think, t0 + t_think + original_window_s]` (just the first for `N_orig = 1`) and
//!   `N_int` over `[t0 + intention_start_s, t0 + intention_start_s + intention_window_s]`, both
//!   window ends included, each time snapped to the first node at or after it, duplicates
//!   removed ([`sample_nodes`]). With the default windows Table 3 gives the same total for every
//!   setting: the cost is monotone inside the short windows, so the first original and the last
//!   intended sample always win, and the intended plan's nodes are 0.5-0.7 s apart, so larger
//!   `N` only add duplicates.
//!
//! Table 3 for both rules (`slave splice --case 2 --sweep`) is in `docs/splice/README.md`; the
//! windows are not tuned towards the paper's numbers.
//!
//! The cost of a candidate is the total time of its integrated trajectory,
//! `(t_i - t_start) + T_connector + (t_end_intended - t_j)` (Table 3's cost); only `T_connector`
//! is unknown before its OCP is solved. A candidate is rejected when its connector fails, collides
//! (planner's collision check against all known obstacles), when the original between
//! `t0 + t_think` and its first junction collides, or when its whole future integrated trajectory
//! (from `t0 + t_think`) collides. The cheapest verified candidate wins (ties: lower `(i, j)`).
//!
//! Search (branch and bound, exact): every candidate gets a lower bound on its total,
//! `(t_i - t_start) + T_lb + (t_end_intended - t_j)` with `T_lb` from
//! [`super::bound::min_connector_time_s`] (chord, junction speeds, `v_max`, `a_max`) minus
//! [`LOWER_BOUND_SLACK_S`]. Candidates are solved in order of that bound, in batches as wide as
//! the rayon pool (the pool the caller installs; the think worker owns one), connectors of a
//! batch in parallel. Before each batch, a candidate whose bound cannot beat the best verified
//! total found so far is marked `pruned` and not solved. Since the bound never exceeds the true
//! total, the chosen candidate is the one exhaustive selection (`prune = false`, one batch of
//! all candidates) chooses. Batches depend only on the pool width, so the result, including
//! which candidates were pruned, is deterministic for a given width.

use std::time::Instant;

use rayon::prelude::*;
use shared::scenario::{Bounds, Obstacle};
use shared::state::TrajectorySample;
use vehicle_model::trajectory::{advance_held, Trajectory};

use super::bound::min_connector_time_s;
use super::error::SpliceError;
use super::geometry::pose_is_clear;
use super::integrate::{integrate_junctions, Integrated};
use super::intended::{node_at_or_after, IntendedStart};
use super::planner_api::{junction_guess_between, ConnectorRequest, SplicePlanner};

/// Which rule places the junction samples (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum SamplingRule {
    /// Windows from `t0 + t_think` to the original's first contact with the newly known
    /// obstacle (or its end) and to the intended's arrival at its first via pose (or its end);
    /// interior samples; junction states by exact integration (our reading of the paper).
    #[default]
    RevertBackwards,
    /// Fixed windows (`original_window_s`, `intention_start_s`, `intention_window_s`), both
    /// ends sampled, times snapped to nodes.
    FixedWindows,
}

/// The rule of a serialised [`SamplingSettings`] that names none: fixed windows (the rule of
/// every think-job record without the field).
fn rule_when_absent() -> SamplingRule {
    SamplingRule::FixedWindows
}

/// Time step of the contact search along the original ([`SamplingRule::RevertBackwards`]), s
/// (3 cm of path at the Table 1 `v_max` of 3 m/s).
pub const CONTACT_STEP_S: f64 = 0.01;

/// Largest RK4 step of the integration from a node to a junction between nodes, s (the RK4
/// error of the bicycle model over such a step is far below the 1e-9 continuity kept at the
/// junctions).
pub const JUNCTION_RK4_STEP_S: f64 = 0.005;

/// A junction: a time on a trajectory, the node at or before it and the full state there.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Junction {
    /// Index of the last node at or before the junction.
    pub node: usize,
    /// True when the junction is that node itself (its own state, no integration).
    pub at_node: bool,
    /// The junction's time and full state; the control is the one held from the node.
    pub sample: TrajectorySample,
}

/// The junction at `t_s` on `traj` (see the module doc): the node itself when `t_s` is within
/// 1e-9 s of one, else the preceding node's state integrated over `t_s - t_node` with its held
/// control. `None` for an empty trajectory or a time outside it.
pub fn junction_at(traj: &Trajectory, t_s: f64, wheelbase_m: f64) -> Option<Junction> {
    let first = traj.samples.first()?;
    let last = traj.samples.last()?;
    if !t_s.is_finite() || t_s < first.t_s - 1e-9 || t_s > last.t_s + 1e-9 {
        return None;
    }
    let k = traj
        .samples
        .partition_point(|s| s.t_s <= t_s + 1e-9)
        .saturating_sub(1);
    let node = &traj.samples[k];
    let h = t_s - node.t_s;
    if h <= 1e-9 {
        return Some(Junction {
            node: k,
            at_node: true,
            sample: *node,
        });
    }
    Some(Junction {
        node: k,
        at_node: false,
        sample: advance_held(node, t_s, wheelbase_m, JUNCTION_RK4_STEP_S),
    })
}

/// `n` interior times of `[a_s, b_s]`: `a + k (b - a) / (n + 1)`, `k = 1..n`. Empty when the
/// window is empty or not finite.
pub fn interior_times(a_s: f64, b_s: f64, n: usize) -> Vec<f64> {
    if !(a_s.is_finite() && b_s.is_finite()) || b_s <= a_s {
        return Vec::new();
    }
    (1..=n)
        .map(|k| a_s + k as f64 * (b_s - a_s) / (n + 1) as f64)
        .collect()
}

/// Time of the node of `traj` closest to `xy`: the intended trajectory's arrival at a via pose
/// it was planned through. `None` for an empty trajectory.
pub fn arrival_time_s(traj: &Trajectory, xy: [f64; 2]) -> Option<f64> {
    traj.samples
        .iter()
        .map(|s| ((s.state.x_m - xy[0]).hypot(s.state.y_m - xy[1]), s.t_s))
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, t)| t)
}

/// First time at or after `from_s` (in steps of [`CONTACT_STEP_S`], and at the end) at which the
/// double-circle footprint on `traj` (linear interpolation between nodes) touches an obstacle.
pub fn first_contact_s(
    traj: &Trajectory,
    from_s: f64,
    vehicle: &shared::vehicle::VehicleParams,
    obstacles: &[Obstacle],
) -> Option<f64> {
    if obstacles.is_empty() || !from_s.is_finite() {
        return None;
    }
    let unbounded = Bounds {
        x_min: f64::MIN,
        x_max: f64::MAX,
        y_min: f64::MIN,
        y_max: f64::MAX,
    };
    let end = traj.end_time_s();
    let mut t = from_s.max(traj.start_time_s());
    while t <= end {
        let s = traj.sample_at(t)?;
        let pose = [s.state.x_m, s.state.y_m, s.state.theta_rad];
        if !pose_is_clear(vehicle, obstacles, &unbounded, pose, 0.0) {
            return Some(t);
        }
        if t == end {
            break;
        }
        t = (t + CONTACT_STEP_S).min(end);
    }
    None
}

/// The two sampling windows of one selection, s (the original's and the intended's, each
/// `[a, b]`; for [`SamplingRule::FixedWindows`] the configured spans).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct JunctionWindows {
    /// Window on the original trajectory, s.
    pub original_s: [f64; 2],
    /// Window on the intended trajectory, s.
    pub intended_s: [f64; 2],
}

/// The junctions of both trajectories for `settings` (see the module doc).
/// `intended_arrival_s`: the intended's arrival at its first via pose, when it has one.
#[allow(clippy::too_many_arguments)]
pub fn sample_junctions(
    settings: &SamplingSettings,
    original: &Trajectory,
    intended: &Trajectory,
    t0_s: f64,
    intended_arrival_s: Option<f64>,
    vehicle: &shared::vehicle::VehicleParams,
    obstacles: &[Obstacle],
) -> (Vec<Junction>, Vec<Junction>, JunctionWindows) {
    let a = t0_s + settings.t_think_s;
    let l = vehicle.wheelbase_m;
    match settings.rule {
        SamplingRule::FixedWindows => {
            let at_nodes = |traj: &Trajectory, nodes: Vec<usize>| -> Vec<Junction> {
                nodes
                    .into_iter()
                    .map(|k| Junction {
                        node: k,
                        at_node: true,
                        sample: traj.samples[k],
                    })
                    .collect()
            };
            let o = sample_nodes(original, a, settings.original_window_s, settings.n_original);
            let from_int = t0_s + settings.intention_start_s;
            let q = sample_nodes(
                intended,
                from_int,
                settings.intention_window_s,
                settings.n_intention,
            );
            (
                at_nodes(original, o),
                at_nodes(intended, q),
                JunctionWindows {
                    original_s: [a, a + settings.original_window_s],
                    intended_s: [from_int, from_int + settings.intention_window_s],
                },
            )
        }
        SamplingRule::RevertBackwards => {
            // A contact already at `a` cannot be avoided by a splice: the window then runs to
            // the original's end, and every candidate's prefix collides (rejected, typed).
            let b_o = first_contact_s(original, a, vehicle, obstacles)
                .filter(|&t| t > a)
                .unwrap_or(original.end_time_s());
            let b_i = intended_arrival_s
                .filter(|&t| t > a)
                .unwrap_or(intended.end_time_s());
            let a_i = a.max(intended.start_time_s());
            let pick = |traj: &Trajectory, a: f64, b: f64, n: usize| -> Vec<Junction> {
                interior_times(a, b, n)
                    .into_iter()
                    .filter_map(|t| junction_at(traj, t, l))
                    .collect()
            };
            (
                pick(original, a, b_o, settings.n_original),
                pick(intended, a_i, b_i, settings.n_intention),
                JunctionWindows {
                    original_s: [a, b_o],
                    intended_s: [a_i, b_i],
                },
            )
        }
    }
}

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
    /// Solve cheapest lower bound first and skip candidates that cannot beat the best verified
    /// one (exact: the same candidate is chosen as without pruning).
    #[serde(default = "prune_default")]
    pub prune: bool,
    /// Which rule places the junctions (the span fields apply to
    /// [`SamplingRule::FixedWindows`] only).
    #[serde(default = "rule_when_absent")]
    pub rule: SamplingRule,
    /// Where the think's intended plan starts; stitched at `t0 + t_think`, an intended plan from
    /// the exact state is the splice and no connector is sampled (default and absent in a
    /// record: [`IntendedStart::AtEvent`]).
    #[serde(default)]
    pub intended_start: IntendedStart,
}

fn prune_default() -> bool {
    true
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
            prune: true,
            rule: SamplingRule::default(),
            intended_start: IntendedStart::default(),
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
    /// Node of the original at or before the first junction.
    pub original_node: usize,
    /// Node of the intended at or before the second junction.
    pub intended_node: usize,
    /// First junction time (original time base), s.
    pub t_original_s: f64,
    /// Second junction time on the intended trajectory (its own time base), s.
    pub t_intended_s: f64,
    /// Lower bound on the total time of this candidate (known original and intended parts plus
    /// [`super::bound::min_connector_time_s`] for the connector), s.
    pub lower_bound_s: f64,
    /// Not solved: its lower bound cannot beat the best verified candidate found before it.
    pub pruned: bool,
    /// Connector duration, s (`None` when the solver failed or the candidate was pruned).
    pub connector_s: Option<f64>,
    /// Connector (or the original before it, or the integrated future) collides with a known
    /// obstacle.
    pub collision: bool,
    /// Total integrated time, s (`None` when the solver failed or the candidate was pruned).
    pub total_s: Option<f64>,
    /// Solver (or integration) error text, when it failed.
    pub error: Option<String>,
    /// Solve wall time of this connector, ms.
    pub solve_ms: f64,
    /// Wall time of this candidate's collision checks (connector and integrated future), ms.
    pub check_ms: f64,
    /// Wall time of this candidate's integration, ms.
    pub integrate_ms: f64,
    /// The intended trajectory itself, stitched at the first junction
    /// ([`IntendedStart::Stitched`]): no connector (its duration 0), both junctions one.
    pub stitched: bool,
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
    /// The sampling windows used.
    pub windows: JunctionWindows,
}

impl Selection {
    /// The chosen candidate's report.
    pub fn chosen_report(&self) -> &CandidateReport {
        &self.candidates[self.chosen]
    }

    /// Number of connectors actually solved (not pruned).
    pub fn solved_count(&self) -> usize {
        self.candidates.iter().filter(|c| !c.pruned).count()
    }
}

/// Absolute slack subtracted from every connector lower bound, s: the OCP meets its bounds and
/// boundary conditions only to `tol_feasibility` (1e-6), so a bound this much below the exact one
/// can never exceed a returned connector's duration.
pub const LOWER_BOUND_SLACK_S: f64 = 1e-4;

/// A candidate's collision check covers the integrated trajectory up to this long past the
/// second junction (the seam where the connector joins the intended trajectory), s; the
/// intended trajectory beyond was verified when it was planned.
pub const INTENDED_SEAM_S: f64 = 1.0;

/// The error text of candidates left unsolved because the think ran out of time with a verified
/// candidate in hand.
pub const NOT_SOLVED_OUT_OF_TIME: &str =
    "not solved: out of time (the best candidate found so far is chosen)";

/// What solving one candidate produced.
struct Evaluated {
    connector: Option<Trajectory>,
    integrated: Option<Integrated>,
    connector_s: Option<f64>,
    total_s: Option<f64>,
    collision: bool,
    error: Option<SpliceError>,
    solver_error: Option<String>,
    solve_ms: f64,
    check_ms: f64,
    integrate_ms: f64,
}

/// The splice of an intended trajectory stitched at `t_stitch_s` ([`IntendedStart::Stitched`],
/// planned from the original's exact state there): the original up to the stitch, the intended
/// trajectory from it, one candidate with no connector. `None` when the two do not meet within
/// [`super::integrate::JUNCTION_TOLERANCE`] at the stitch or the intended trajectory's first
/// [`INTENDED_SEAM_S`] fail the planner's collision filter (the connectors' rule: beyond, it
/// stands on the planner's own verification); the think then samples connectors as at the event.
pub fn stitched_selection<P: SplicePlanner + ?Sized>(
    planner: &P,
    original: &Trajectory,
    intended: &Trajectory,
    t_stitch_s: f64,
    obstacles: &[Obstacle],
    bounds: &Bounds,
) -> Option<Selection> {
    let junction = junction_at(original, t_stitch_s, planner.vehicle().wheelbase_m)?;
    let first = intended.samples.first()?;
    let jump = super::integrate::full_state_jump(&junction.sample, first);
    if !(jump <= super::integrate::JUNCTION_TOLERANCE && (first.t_s - t_stitch_s).abs() <= 1e-9) {
        return None;
    }
    let t = Instant::now();
    let seam_end_s = t_stitch_s + INTENDED_SEAM_S;
    let end = intended
        .samples
        .iter()
        .position(|s| s.t_s > seam_end_s)
        .map_or(intended.samples.len(), |k| k + 1);
    let seam = Trajectory {
        samples: intended.samples[..end].to_vec(),
    };
    let clear = planner.collision_free(&seam, obstacles, bounds);
    let check_ms = t.elapsed().as_secs_f64() * 1e3;
    if !clear {
        return None;
    }
    let t = Instant::now();
    let mut samples: Vec<TrajectorySample> = original
        .samples
        .iter()
        .take_while(|s| s.t_s < t_stitch_s - 1e-9)
        .copied()
        .collect();
    samples.extend_from_slice(&intended.samples);
    let trajectory = Trajectory { samples };
    let integrate_ms = t.elapsed().as_secs_f64() * 1e3;
    let total_s = trajectory.duration_s();
    Some(Selection {
        candidates: vec![CandidateReport {
            i: 0,
            j: 0,
            original_node: junction.node,
            intended_node: 0,
            t_original_s: t_stitch_s,
            t_intended_s: t_stitch_s,
            lower_bound_s: total_s,
            pruned: false,
            connector_s: Some(0.0),
            collision: false,
            total_s: Some(total_s),
            error: None,
            solve_ms: 0.0,
            check_ms,
            integrate_ms,
            stitched: true,
        }],
        chosen: 0,
        connectors: vec![None],
        integrated: Integrated {
            trajectory,
            first_junction_s: t_stitch_s,
            second_junction_s: t_stitch_s,
            jumps: [jump, 0.0],
        },
        windows: JunctionWindows {
            original_s: [t_stitch_s, t_stitch_s],
            intended_s: [t_stitch_s, t_stitch_s],
        },
    })
}

/// True when candidate `k` with lower bound `lb_s` cannot beat `best = (total_s, index)` in the
/// selection order `(total_s, index)`.
fn cannot_beat(lb_s: f64, k: usize, best: Option<(f64, usize)>) -> bool {
    best.is_some_and(|(t, b)| lb_s > t || (lb_s == t && k > b))
}

/// Samples, solves, checks and selects (see the module doc). `intended_arrival_s` is the
/// intended trajectory's arrival at its first via pose ([`arrival_time_s`]; `None` when it passes
/// none). `cancelled` is polled between batches and before each connector.
#[allow(clippy::too_many_arguments)]
pub fn select<P: SplicePlanner + ?Sized>(
    planner: &P,
    original: &Trajectory,
    intended: &Trajectory,
    t0_s: f64,
    intended_arrival_s: Option<f64>,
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
    let (orig_junctions, int_junctions, windows) = sample_junctions(
        settings,
        original,
        intended,
        t0_s,
        intended_arrival_s,
        planner.vehicle(),
        obstacles,
    );
    if orig_junctions.is_empty() || int_junctions.is_empty() {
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
    let prefix_clear: Vec<bool> = orig_junctions
        .iter()
        .map(|jn| {
            let i = jn.node;
            let mut samples = original.samples[from_node.min(i)..=i].to_vec();
            if !jn.at_node {
                samples.push(jn.sample);
            }
            planner.collision_free(&Trajectory { samples }, obstacles, bounds)
        })
        .collect();
    let t_start = original.start_time_s();
    let t_end_int = intended.end_time_s();
    let vehicle = planner.vehicle();
    let n_int = int_junctions.len();
    let mut candidates: Vec<CandidateReport> = (0..orig_junctions.len())
        .flat_map(|i| (0..n_int).map(move |j| (i, j)))
        .map(|(i, j)| {
            let on = orig_junctions[i].node;
            let jn = int_junctions[j].node;
            let o = &orig_junctions[i].sample;
            let q = &int_junctions[j].sample;
            let chord_m = (q.state.x_m - o.state.x_m).hypot(q.state.y_m - o.state.y_m);
            let lb_conn = min_connector_time_s(
                chord_m,
                o.state.v_mps,
                q.state.v_mps,
                vehicle.v_max_mps,
                vehicle.a_max_mps2,
            );
            CandidateReport {
                i,
                j,
                original_node: on,
                intended_node: jn,
                t_original_s: o.t_s,
                t_intended_s: q.t_s,
                lower_bound_s: (o.t_s - t_start)
                    + (lb_conn - LOWER_BOUND_SLACK_S).max(0.0)
                    + (t_end_int - q.t_s),
                pruned: false,
                connector_s: None,
                collision: false,
                total_s: None,
                error: None,
                solve_ms: 0.0,
                check_ms: 0.0,
                integrate_ms: 0.0,
                stitched: false,
            }
        })
        .collect();
    // Cheapest lower bound first; ties in candidate order.
    let mut order: Vec<usize> = (0..candidates.len()).collect();
    order.sort_by(|&a, &b| {
        candidates[a]
            .lower_bound_s
            .total_cmp(&candidates[b].lower_bound_s)
            .then(a.cmp(&b))
    });
    // One batch per pool width keeps both threads busy and the result independent of timing;
    // without pruning everything is one batch.
    let batch = if settings.prune {
        rayon::current_num_threads().max(1)
    } else {
        order.len()
    };
    // (i, j) of every candidate, for the solving closure.
    let keys: Vec<(usize, usize)> = candidates.iter().map(|c| (c.i, c.j)).collect();
    // A candidate's connector can only win while it is shorter than the best total minus the
    // candidate's known original and intended parts.
    let known_s = |k: usize| {
        let (ci, cj) = keys[k];
        (orig_junctions[ci].sample.t_s - t_start) + (t_end_int - int_junctions[cj].sample.t_s)
    };
    let evaluate = |k: usize, best_total_s: Option<f64>| -> Evaluated {
        let (ci, cj) = keys[k];
        let (oj, ij) = (&orig_junctions[ci], &int_junctions[cj]);
        let on = oj.node;
        let mut ev = Evaluated {
            connector: None,
            integrated: None,
            connector_s: None,
            total_s: None,
            collision: false,
            error: None,
            solver_error: None,
            solve_ms: 0.0,
            check_ms: 0.0,
            integrate_ms: 0.0,
        };
        if cancelled() {
            ev.solver_error = Some("cancelled".into());
            return ev;
        }
        let o = &oj.sample;
        let q = &ij.sample;
        let t = Instant::now();
        let guess = junction_guess_between(o, intended, q);
        let res = planner.candidate_connector(&ConnectorRequest {
            start: o.state,
            goal: q.state,
            guess: guess.as_ref(),
            max_duration_s: best_total_s.map(|b| b - known_s(k) + LOWER_BOUND_SLACK_S),
            deadline,
        });
        ev.solve_ms = t.elapsed().as_secs_f64() * 1e3;
        let c = match res {
            Ok(c) => c,
            Err(e) => {
                ev.solver_error = Some(e.to_string());
                return ev;
            }
        };
        let t_c = c.duration_s();
        ev.connector_s = Some(t_c);
        ev.total_s = Some((o.t_s - t_start) + t_c + (t_end_int - q.t_s));
        let t_check = Instant::now();
        ev.collision =
            !prefix_clear[ci] || !planner.collision_free(&c.shifted(o.t_s), obstacles, bounds);
        ev.check_ms = t_check.elapsed().as_secs_f64() * 1e3;
        if !ev.collision {
            let t_integrate = Instant::now();
            let integrated = integrate_junctions(original, oj, &c, intended, ij);
            ev.integrate_ms = t_integrate.elapsed().as_secs_f64() * 1e3;
            match integrated {
                Ok(x) => {
                    let t_check = Instant::now();
                    // From where the vehicle will be to one seam past the second junction:
                    // the intended trajectory beyond it stands on the planner's own
                    // verification (at the margin its goal and middle goals leave, which may
                    // be below the connector margin).
                    let seam_end_s = x.second_junction_s + INTENDED_SEAM_S;
                    let samples = &x.trajectory.samples[from_node.min(on)..];
                    let end = samples
                        .iter()
                        .position(|s| s.t_s > seam_end_s)
                        .map_or(samples.len(), |k| k + 1);
                    let future = Trajectory {
                        samples: samples[..end].to_vec(),
                    };
                    if planner.collision_free(&future, obstacles, bounds) {
                        ev.integrated = Some(x);
                    } else {
                        ev.collision = true;
                    }
                    ev.check_ms += t_check.elapsed().as_secs_f64() * 1e3;
                }
                Err(e) => ev.error = Some(e),
            }
        }
        ev.connector = Some(c);
        ev
    };
    let mut connectors: Vec<Option<Trajectory>> = vec![None; candidates.len()];
    let mut best: Option<(f64, usize, Integrated)> = None;
    let mut first_error = None;
    let out_of_time = || deadline.is_some_and(|d| Instant::now() >= d);
    for (n_chunk, chunk) in order.chunks(batch).enumerate() {
        // Out of time with a verified candidate: it is the answer (the best found so far).
        if best.is_some() && out_of_time() {
            for &k in &order[n_chunk * batch..] {
                candidates[k].error = Some(NOT_SOLVED_OUT_OF_TIME.into());
            }
            break;
        }
        if cancelled() {
            return Err(SpliceError::Cancelled {
                stage: "connectors",
            });
        }
        let key = best.as_ref().map(|(t, k, _)| (*t, *k));
        let todo: Vec<usize> = chunk
            .iter()
            .copied()
            .filter(|&k| {
                let skip = settings.prune && cannot_beat(candidates[k].lower_bound_s, k, key);
                candidates[k].pruned = skip;
                !skip
            })
            .collect();
        let best_total_s = key.map(|(t, _)| t);
        let results: Vec<(usize, Evaluated)> = todo
            .par_iter()
            .map(|&k| (k, evaluate(k, best_total_s)))
            .collect();
        for (k, ev) in results {
            let rep = &mut candidates[k];
            rep.connector_s = ev.connector_s;
            rep.total_s = ev.total_s;
            rep.collision = ev.collision;
            rep.solve_ms = ev.solve_ms;
            rep.check_ms = ev.check_ms;
            rep.integrate_ms = ev.integrate_ms;
            rep.error = ev
                .solver_error
                .or_else(|| ev.error.as_ref().map(|e| e.to_string()));
            if let Some(e) = ev.error {
                first_error.get_or_insert(e);
            }
            connectors[k] = ev.connector;
            if let (Some(x), Some(t)) = (ev.integrated, ev.total_s) {
                let better = best
                    .as_ref()
                    .is_none_or(|(bt, bk, _)| t < *bt || (t == *bt && k < *bk));
                if better {
                    best = Some((t, k, x));
                }
            }
        }
    }
    if cancelled() && !(best.is_some() && out_of_time()) {
        return Err(SpliceError::Cancelled {
            stage: "connectors",
        });
    }
    if let Some((_, chosen, integrated)) = best {
        return Ok(Selection {
            candidates,
            chosen,
            connectors,
            integrated,
            windows,
        });
    }
    if let Some(e) = first_error {
        return Err(e);
    }
    let colliding = candidates.iter().filter(|c| c.collision).count();
    let failed = candidates
        .iter()
        .filter(|c| !c.pruned && c.total_s.is_none())
        .count();
    Err(SpliceError::AllCandidatesRejected {
        total: candidates.len(),
        colliding,
        failed,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner_api::test_support::{lerp_trajectory, LerpPlanner};
    use shared::state::FullState;

    fn bounds() -> Bounds {
        Bounds::square(30.0)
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
            prune: true,
            rule: SamplingRule::FixedWindows,
            intended_start: IntendedStart::AtEvent,
        }
    }

    fn exhaustive() -> SamplingSettings {
        SamplingSettings {
            prune: false,
            ..settings()
        }
    }

    /// A state at `v_max` (3 m/s) and the stand-in whose connectors drive the chord at `v_max`:
    /// the lower bound equals the connector time, as tight as it gets.
    fn fast(x: f64, y: f64) -> FullState {
        FullState {
            v_mps: 3.0,
            ..FullState::at_rest(x, y, 0.0)
        }
    }

    fn fast_planner() -> LerpPlanner {
        LerpPlanner {
            connector_speed_mps: Some(3.0),
            ..LerpPlanner::default()
        }
    }

    #[test]
    fn pruning_skips_candidates_and_chooses_what_exhaustive_selection_chooses() {
        let o = lerp_trajectory(fast(0.0, 0.0), fast(20.0, 0.0), 60);
        let q = lerp_trajectory(fast(0.0, 0.0), fast(20.0, 6.0), 60);
        let p = fast_planner();
        let run = |s: &SamplingSettings| {
            select(&p, &o, &q, 0.0, None, s, &[], &bounds(), None, &|| false).unwrap()
        };
        let pruned = run(&settings());
        let full = run(&exhaustive());
        assert_eq!(pruned.chosen, full.chosen);
        assert_eq!(pruned.integrated, full.integrated);
        assert_eq!(full.solved_count(), 9);
        assert!(pruned.solved_count() < 9, "nothing pruned");
        let best = pruned.chosen_report().total_s.unwrap();
        for (c, f) in pruned.candidates.iter().zip(&full.candidates) {
            // Every bound is below the candidate's true total ...
            assert!(f.lower_bound_s <= f.total_s.unwrap(), "{f:?}");
            // ... and a pruned candidate's bound is above the best total.
            if c.pruned {
                assert!(c.lower_bound_s >= best && c.total_s.is_none(), "{c:?}");
            }
        }
    }

    #[test]
    fn pruning_is_exact_on_random_scenes_with_failures_and_obstacles() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
        let mut pruned_any = 0;
        for _ in 0..40 {
            let end = fast(rng.random_range(12.0..25.0), rng.random_range(-8.0..8.0));
            let o = lerp_trajectory(fast(0.0, 0.0), fast(20.0, 0.0), 60);
            let q = lerp_trajectory(fast(0.0, 0.0), end, 60);
            let p = LerpPlanner {
                fail_connector_beyond_x_m: rng.random_range(3.0..30.0),
                ..fast_planner()
            };
            let c = [rng.random_range(2.0..12.0), rng.random_range(-4.0..4.0)];
            let obs = [Obstacle {
                vertices: vec![
                    [c[0] - 0.3, c[1] - 0.3],
                    [c[0] + 0.3, c[1] - 0.3],
                    [c[0] + 0.3, c[1] + 0.3],
                    [c[0] - 0.3, c[1] + 0.3],
                ],
            }];
            // Both rules (the revert-backwards windows end at the obstacle's first contact).
            let s = SamplingSettings {
                n_original: rng.random_range(1..5),
                n_intention: rng.random_range(1..5),
                rule: if rng.random_bool(0.5) {
                    SamplingRule::RevertBackwards
                } else {
                    SamplingRule::FixedWindows
                },
                ..settings()
            };
            let run = |s: &SamplingSettings| {
                select(&p, &o, &q, 0.0, None, s, &obs, &bounds(), None, &|| false)
            };
            let a = run(&s);
            let b = run(&SamplingSettings { prune: false, ..s });
            match (a, b) {
                (Ok(a), Ok(b)) => {
                    assert_eq!((a.chosen, &a.integrated), (b.chosen, &b.integrated));
                    pruned_any += usize::from(a.solved_count() < b.solved_count());
                }
                (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string()),
                (a, b) => panic!("pruned {:?} vs exhaustive {:?}", a.is_ok(), b.is_ok()),
            }
        }
        assert!(pruned_any > 0, "pruning never skipped a candidate");
    }

    #[test]
    fn picks_the_shortest_collision_free_candidate() {
        let (o, q) = setup();
        let p = LerpPlanner::default();
        let s = select(
            &p,
            &o,
            &q,
            0.0,
            None,
            &settings(),
            &[],
            &bounds(),
            None,
            &|| false,
        )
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
        let free = select(
            &p,
            &o,
            &q,
            0.0,
            None,
            &settings(),
            &[],
            &bounds(),
            None,
            &|| false,
        )
        .unwrap();
        let best = free.chosen;
        // A small obstacle on the best connector's midpoint, away from both trajectories.
        let conn = free.connectors[best].as_ref().unwrap();
        let mid = conn.sample_at(conn.duration_s() / 2.0).unwrap();
        let (c, _) = p
            .vehicle
            .disk_centres(mid.state.x_m, mid.state.y_m, mid.state.theta_rad);
        let obstacle = Obstacle {
            vertices: vec![
                [c[0] - 0.1, c[1] - 0.1],
                [c[0] + 0.1, c[1] - 0.1],
                [c[0] + 0.1, c[1] + 0.1],
                [c[0] - 0.1, c[1] + 0.1],
            ],
        };
        let obs = [obstacle];
        let s = select(
            &p,
            &o,
            &q,
            0.0,
            None,
            &settings(),
            &obs,
            &bounds(),
            None,
            &|| false,
        )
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
            None,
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
        let s = select(
            &p,
            &o,
            &q,
            0.0,
            None,
            &exhaustive(),
            &[],
            &bounds(),
            None,
            &|| false,
        )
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
            None,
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

    /// A stand-in whose connectors take `delay` each (to run out of time mid-selection).
    struct SlowPlanner {
        inner: LerpPlanner,
        delay: std::time::Duration,
    }

    impl SplicePlanner for SlowPlanner {
        fn vehicle(&self) -> &shared::vehicle::VehicleParams {
            self.inner.vehicle()
        }
        fn intended(
            &self,
            req: &crate::planner_api::IntendedRequest<'_>,
        ) -> Result<Trajectory, crate::error::BoxError> {
            self.inner.intended(req)
        }
        fn connector(
            &self,
            start: FullState,
            goal: FullState,
            deadline: Option<Instant>,
        ) -> Result<Trajectory, crate::error::BoxError> {
            std::thread::sleep(self.delay);
            self.inner.connector(start, goal, deadline)
        }
        fn collision_free(
            &self,
            traj: &Trajectory,
            obstacles: &[Obstacle],
            bounds: &Bounds,
        ) -> bool {
            self.inner.collision_free(traj, obstacles, bounds)
        }
    }

    #[test]
    fn out_of_time_returns_the_best_verified_candidate_found_so_far() {
        let (o, q) = setup();
        let p = SlowPlanner {
            inner: LerpPlanner::default(),
            delay: std::time::Duration::from_millis(40),
        };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        // The first batch (2 connectors) ends after the deadline: its best is the answer.
        let deadline = Instant::now() + std::time::Duration::from_millis(10);
        let s = pool
            .install(|| {
                select(
                    &p,
                    &o,
                    &q,
                    0.0,
                    None,
                    &exhaustive_pruned(),
                    &[],
                    &bounds(),
                    Some(deadline),
                    &|| false,
                )
            })
            .unwrap();
        let solved = s.candidates.iter().filter(|c| c.total_s.is_some()).count();
        assert_eq!(solved, 2, "{:?}", s.candidates);
        assert!(s
            .candidates
            .iter()
            .filter(|c| c.total_s.is_none())
            .all(|c| c.error.as_deref() == Some(NOT_SOLVED_OUT_OF_TIME)));
        assert!(s.chosen_report().total_s.is_some());
        // Out of time before any candidate is verified: a typed failure.
        let past = Instant::now();
        let e = pool
            .install(|| {
                select(
                    &p,
                    &o,
                    &q,
                    0.0,
                    None,
                    &exhaustive_pruned(),
                    &[],
                    &bounds(),
                    Some(past),
                    &|| Instant::now() >= past,
                )
            })
            .unwrap_err();
        assert!(matches!(e, SpliceError::Cancelled { .. }), "{e}");
    }

    /// Pruning on, with windows wide enough that every candidate is distinct.
    fn exhaustive_pruned() -> SamplingSettings {
        settings()
    }

    #[test]
    fn bad_settings_and_cancellation_are_typed() {
        let (o, q) = setup();
        let p = LerpPlanner::default();
        let bad = SamplingSettings {
            n_original: 0,
            ..settings()
        };
        let e = select(&p, &o, &q, 0.0, None, &bad, &[], &bounds(), None, &|| false).unwrap_err();
        assert!(e.to_string().contains("n_original"), "{e}");
        let e = select(
            &p,
            &o,
            &q,
            0.0,
            None,
            &settings(),
            &[],
            &bounds(),
            None,
            &|| true,
        )
        .unwrap_err();
        assert!(matches!(e, SpliceError::Cancelled { .. }), "{e}");
    }

    /// The Table 3 settings of `scenarios/paper.toml`.
    const TABLE3: [(usize, usize); 8] = [
        (1, 3),
        (1, 6),
        (3, 6),
        (3, 9),
        (5, 3),
        (5, 6),
        (5, 9),
        (5, 20),
    ];

    #[test]
    fn revert_backwards_places_distinct_interior_junctions_continuous_for_every_table3_n() {
        let (o, q) = setup();
        let p = LerpPlanner::default();
        // A block ahead on the original (y = 0), clear of the intended (which climbs to y = 6).
        let block = Obstacle {
            vertices: vec![[15.0, -0.3], [16.0, -0.3], [16.0, 0.3], [15.0, 0.3]],
        };
        let obs = [block];
        let contact = first_contact_s(&o, 0.5, &p.vehicle, &obs).unwrap();
        assert!(
            contact > 0.5 && contact < o.end_time_s(),
            "contact {contact}"
        );
        let arrival = arrival_time_s(&q, [10.0, 3.0]).unwrap();
        for (n_o, n_i) in TABLE3 {
            let s = SamplingSettings {
                n_original: n_o,
                n_intention: n_i,
                rule: SamplingRule::RevertBackwards,
                prune: false,
                ..settings()
            };
            let (oj, ij, w) = sample_junctions(&s, &o, &q, 0.0, Some(arrival), &p.vehicle, &obs);
            assert_eq!(w.original_s, [0.5, contact]);
            assert_eq!(w.intended_s, [0.5, arrival]);
            for (js, n, [a, b]) in [(&oj, n_o, w.original_s), (&ij, n_i, w.intended_s)] {
                assert_eq!(js.len(), n, "{n_o} x {n_i}");
                for (k, j) in js.iter().enumerate() {
                    let t = a + (k + 1) as f64 * (b - a) / (n + 1) as f64;
                    assert!(
                        (j.sample.t_s - t).abs() < 1e-12,
                        "{k}: {} vs {t}",
                        j.sample.t_s
                    );
                    assert!(j.sample.t_s > a && j.sample.t_s < b);
                }
                // No duplicates: strictly increasing times.
                assert!(js.windows(2).all(|p| p[1].sample.t_s > p[0].sample.t_s));
            }
            let sel = select(
                &p,
                &o,
                &q,
                0.0,
                Some(arrival),
                &s,
                &obs,
                &bounds(),
                None,
                &|| false,
            )
            .unwrap();
            assert_eq!(sel.candidates.len(), n_o * n_i);
            for (c, conn) in sel.candidates.iter().zip(&sel.connectors) {
                let conn = conn.as_ref().unwrap();
                let x = integrate_junctions(&o, &oj[c.i], conn, &q, &ij[c.j]).unwrap();
                assert!(x.jumps.iter().all(|&j| j <= 1e-9), "{:?}", x.jumps);
                let ts = &x.trajectory.samples;
                assert!(ts.windows(2).all(|p| p[1].t_s > p[0].t_s));
                let at1 = x.trajectory.sample_at(x.first_junction_s).unwrap();
                assert!(crate::integrate::full_state_jump(&at1, &oj[c.i].sample) <= 1e-9);
                let at2 = x.trajectory.sample_at(x.second_junction_s).unwrap();
                let mut q2 = ij[c.j].sample;
                q2.t_s = x.second_junction_s;
                assert!(crate::integrate::full_state_jump(&at2, &q2) <= 1e-9);
            }
        }
    }

    #[test]
    fn a_junction_between_nodes_is_the_exact_integration_of_its_interval() {
        use vehicle_model::bicycle::rk4_step;
        // One interval of 0.8 s with a held control, integrated finely as the reference.
        let l = VehicleParamsForTest::wheelbase();
        let s0 = [1.0, 2.0, 0.3, 2.0, 0.2];
        let u = [0.5, -0.1];
        let fine = |h: f64| {
            let mut x = s0;
            for _ in 0..4000 {
                x = rk4_step(&x, &u, l, h / 4000.0);
            }
            x
        };
        let node = |t: f64, x: [f64; 5]| TrajectorySample {
            t_s: t,
            state: FullState::from_model(x, u),
        };
        let traj = Trajectory {
            samples: vec![node(1.0, s0), node(1.8, fine(0.8))],
        };
        let j = junction_at(&traj, 1.3, l).unwrap();
        assert!(!j.at_node && j.node == 0);
        let r = fine(0.3);
        let got = j.sample.state.to_array();
        for k in 0..5 {
            assert!((got[k] - r[k]).abs() < 1e-9, "{k}: {got:?} vs {r:?}");
        }
        assert_eq!([got[5], got[6]], u);
        // At a node: that node, no integration.
        let at = junction_at(&traj, 1.8, l).unwrap();
        assert!(at.at_node && at.node == 1 && at.sample == traj.samples[1]);
        assert!(junction_at(&traj, 2.5, l).is_none());
        assert!(interior_times(1.0, 1.0, 3).is_empty());
        assert_eq!(interior_times(0.0, 4.0, 3), vec![1.0, 2.0, 3.0]);
    }

    /// The default vehicle's wheelbase.
    struct VehicleParamsForTest;
    impl VehicleParamsForTest {
        fn wheelbase() -> f64 {
            shared::vehicle::VehicleParams::default().wheelbase_m
        }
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
