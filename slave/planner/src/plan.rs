//! The planning pipeline (paper section 4, eqs. 15-19) behind one pure function, [`plan`]:
//!
//! 1. check the start, goal and middle goals: outside the map or non-finite -> typed error; in
//!    collision (double-circle model) -> moved to the nearest free pose with the same heading
//!    (and the distance reported) or refused, per [`PosePolicy`]; the clearance margin
//!    ([`PlanOptions::clearance_margin_m`]) is capped by the room these poses have;
//! 2. explore ([`ExploreOptions`], plans from rest by default): one candidate per distinct
//!    warm start, in parallel on the rayon pool: hybrid A* with Reeds-Shepp expansion for
//!    each leg (start -> middle goals -> goal) under every configuration (configurations whose
//!    searches return the same paths share one candidate), the whole path time-parametrised with
//!    trapezoidal profiles (a middle goal is passed at the warm start's speed there, or at rest
//!    when that fails), then per leg the LIOM-style loop (corridor around the warm start -> OCP
//!    -> corridor rebuilt around the solution -> OCP ... while `t_f` improves) at a coarse
//!    screening resolution, one attempt per leg;
//! 3. refine: the best verified screened candidate(s), and the best unverified one when it
//!    screened faster, solved again at the full resolution from their screened solutions; the
//!    best verified plan wins (without exploration, or when nothing verified: the planner's own
//!    candidate at the full resolution);
//! 4. the independent verifier on every leg and on the result; when a leg fails, tighten (more
//!    nodes, larger box margin) and retry; never hand out an unverified trajectory.
//!
//! Deterministic: no randomness, no wall clock in the decisions except the optional deadline;
//! the candidates are compared by their results (t_f, then index), so the plan is the same for
//! any rayon pool width.

use std::time::Instant;

use serde::Serialize;
use shared::scenario::{Bounds, Obstacle, Pose};
use shared::state::FullState;
use shared::vehicle::VehicleParams;
use vehicle_model::bicycle::rk4_step;
use vehicle_model::trajectory::Trajectory;

use super::corridor::{build_corridor, build_corridor_padded, CorridorConfig, CorridorError};
use super::geometry::{disks_free, GeometryError, ObstacleField};
use super::hybrid_astar::{search, HybridAstarConfig, HybridAstarError, PathPose};
use super::ocp::{solve_ocp, OcpError, OcpOptions, OcpSolution, OcpSpec};
use super::types::NodeBoxes;
use super::verify::{verify_with_field, StartMargin, VerifyTolerances, Violation};
use super::warm_start::{resample_integrated, resample_uniform, time_parametrise, ProfileConfig};

/// What to do with a start, goal or middle goal whose footprint disks touch an obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PosePolicy {
    /// Refuse with [`PlanError::StartInCollision`] / [`PlanError::GoalInCollision`].
    Refuse,
    /// Move it (same heading) to the nearest collision-free position no farther than
    /// `max_move_m`; refuse beyond.
    MoveToFree {
        /// Largest accepted move, m.
        max_move_m: f64,
    },
}

/// One hybrid A* configuration of the exploration: the fields of [`HybridAstarConfig`] that
/// change which paths the search prefers (turn tightness, reversing, direction changes,
/// steering) and its grid. The other fields come from [`PlanOptions::astar`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WarmStartVariant {
    /// Steering angle of the turning primitives as a fraction of `phi_max`.
    pub steer_fraction: f64,
    /// Cost multiplier of reversing.
    pub reverse_factor: f64,
    /// Extra cost of a change of direction, m.
    pub switch_cost_m: f64,
    /// Extra cost per metre driven with the wheels turned.
    pub steer_cost_per_m: f64,
    /// Cell size in x and y, m.
    pub xy_resolution_m: f64,
}

impl WarmStartVariant {
    const fn new(steer_fraction: f64, reverse_factor: f64, switch_cost_m: f64) -> Self {
        Self {
            steer_fraction,
            reverse_factor,
            switch_cost_m,
            steer_cost_per_m: 0.1,
            xy_resolution_m: 0.5,
        }
    }

    /// `base` with this variant's fields.
    pub fn apply(&self, base: &HybridAstarConfig) -> HybridAstarConfig {
        HybridAstarConfig {
            steer_fraction: self.steer_fraction,
            reverse_factor: self.reverse_factor,
            switch_cost_m: self.switch_cost_m,
            steer_cost_per_m: self.steer_cost_per_m,
            xy_resolution_m: self.xy_resolution_m,
            ..*base
        }
    }
}

/// The default exploration's warm starts: the planner's own hybrid A* configuration first,
/// then preferences for forward arrival (costly reversing and direction changes), tight turns,
/// gentle turns and both. Chosen from the random-scene and paper-case measurements in
/// `docs/planner/README.md`.
pub const DEFAULT_WARM_STARTS: [WarmStartVariant; 5] = [
    WarmStartVariant::new(0.8, 2.0, 4.0),
    WarmStartVariant::new(0.8, 6.0, 30.0),
    WarmStartVariant::new(1.0, 2.0, 4.0),
    WarmStartVariant::new(0.5, 2.0, 4.0),
    WarmStartVariant::new(1.0, 6.0, 30.0),
];

/// Explore-then-refine: several structurally different warm starts (hybrid A* under different
/// preferences), each solved at a coarse screening resolution in parallel on the rayon pool,
/// the best screened plans re-solved at the full resolution from their screened solutions; the
/// best verified plan wins (ties: the earlier warm start). A screened plan that fails
/// verification at the coarse resolution is refined only when it screened faster than every
/// verified one; a refinement that fails or is slower keeps the best verified screened plan.
#[derive(Debug, Clone, PartialEq)]
pub struct ExploreOptions {
    /// Off: one warm start ([`PlanOptions::astar`]) solved at the full resolution.
    pub enabled: bool,
    /// Explore only plans that start at rest (`v = a = omega = 0`: initial plans and restarts);
    /// a plan from the moving vehicle (the think's intended plan, inside the live think's
    /// budget) uses one warm start.
    pub only_from_rest: bool,
    /// The warm starts, in order (the index breaks ties between equal t_f).
    pub warm_starts: Vec<WarmStartVariant>,
    /// Screening: OCP intervals per second of warm-start duration ...
    pub screen_intervals_per_s: f64,
    /// ... at least this many per leg ...
    pub screen_min_intervals: usize,
    /// ... with this many RK4 sub-steps per interval ...
    pub screen_rk4_substeps: usize,
    /// ... this many corridor rebuilds ...
    pub screen_corridor_rebuilds: usize,
    /// ... this many attempts per leg (a screened leg that fails verification on its last
    /// attempt is kept, unverified, as its refinement's guess: the refinement is the finer
    /// solve) ...
    pub screen_max_attempts: usize,
    /// ... at most this many SQP iterations per OCP (a screening solve that has not
    /// converged by then returns its feasible iterate, or fails) ...
    pub screen_max_sqp_iterations: usize,
    /// ... and this feasibility tolerance of the OCP (dynamics defects, state units; box
    /// violations, m).
    pub screen_tol_feasibility: f64,
    /// Screened plans refined at the full resolution, best first (0: keep the best screened
    /// plan).
    pub refine_top: usize,
    /// Only screened plans within this fraction of the best screened t_f are refined (the best
    /// always is).
    pub refine_within: f64,
    /// The first iterates the refinements start from, tried in order: the chosen plans are
    /// refined (in parallel) from the first, and from the next only when no refinement beat the
    /// best screened plan. The default: the screened solution interpolated between its nodes,
    /// then integrated with its held controls, which rescues refinements that the interpolated
    /// guess leads into a slower local optimum (`docs/planner/README.md`, "Refinement
    /// guesses").
    pub refine_guesses: Vec<GuessResampling>,
}

impl Default for ExploreOptions {
    fn default() -> Self {
        Self {
            enabled: true,
            only_from_rest: true,
            warm_starts: DEFAULT_WARM_STARTS.to_vec(),
            screen_intervals_per_s: 1.0,
            screen_min_intervals: 8,
            screen_rk4_substeps: 2,
            screen_corridor_rebuilds: 1,
            screen_max_attempts: 1,
            screen_max_sqp_iterations: 100,
            screen_tol_feasibility: 1e-4,
            refine_top: 1,
            refine_within: 0.03,
            refine_guesses: vec![GuessResampling::Interpolated, GuessResampling::Integrated],
        }
    }
}

impl ExploreOptions {
    /// No exploration: the planner's own warm start at the full resolution.
    pub fn off() -> Self {
        Self {
            enabled: false,
            ..Self::default()
        }
    }

    /// The slow reference mode (`slave plan --exhaustive`): a strict superset of the default's
    /// warm starts (the default's five first, then a grid over turn tightness and the costs of
    /// reversing and of direction changes, on the default and on a finer search grid), every one screened as by
    /// the default and every screened plan refined, from rest or not. Its t_f is never worse
    /// than the default's (it computes everything the default does).
    pub fn exhaustive() -> Self {
        let mut warm_starts = DEFAULT_WARM_STARTS.to_vec();
        for xy_resolution_m in [0.5, 0.25] {
            for steer_fraction in [0.5, 0.8, 1.0] {
                for (reverse_factor, switch_cost_m) in [(1.2, 2.0), (2.0, 4.0), (6.0, 30.0)] {
                    let v = WarmStartVariant {
                        xy_resolution_m,
                        ..WarmStartVariant::new(steer_fraction, reverse_factor, switch_cost_m)
                    };
                    if !warm_starts.contains(&v) {
                        warm_starts.push(v);
                    }
                }
            }
        }
        Self {
            enabled: true,
            only_from_rest: false,
            warm_starts,
            refine_top: usize::MAX,
            refine_within: f64::INFINITY,
            ..Self::default()
        }
    }

    /// The exploration that applies to a plan from `start` (`None`: one warm start).
    fn applies_to(&self, start: &FullState) -> Option<&Self> {
        let at_rest = start.v_mps == 0.0 && start.a_mps2 == 0.0 && start.omega_radps == 0.0;
        (self.enabled && !self.warm_starts.is_empty() && (at_rest || !self.only_from_rest))
            .then_some(self)
    }

    /// The hybrid A* configuration of every warm start.
    fn warm_start_configs(&self, base: &HybridAstarConfig) -> Vec<HybridAstarConfig> {
        self.warm_starts.iter().map(|v| v.apply(base)).collect()
    }

    /// The plan options of the screening solves.
    fn screening_options(&self, full: &PlanOptions) -> PlanOptions {
        let mut o = full.clone();
        o.intervals_per_s = self.screen_intervals_per_s;
        o.min_intervals = self.screen_min_intervals.clamp(1, o.max_intervals);
        o.corridor_rebuilds = self.screen_corridor_rebuilds;
        o.ocp.rk4_substeps = self.screen_rk4_substeps.max(1);
        o.max_attempts = self.screen_max_attempts.clamp(1, full.max_attempts.max(1));
        o.ocp.max_sqp_iterations = self.screen_max_sqp_iterations.max(1);
        o.ocp.tol_feasibility = self.screen_tol_feasibility;
        o
    }

    /// Checks the settings; names the field on error.
    fn validate(&self) -> Result<(), String> {
        if !(self.screen_intervals_per_s.is_finite() && self.screen_intervals_per_s > 0.0) {
            return Err(format!(
                "explore.screen_intervals_per_s must be finite and > 0, got {}",
                self.screen_intervals_per_s
            ));
        }
        if self.screen_min_intervals == 0
            || self.screen_rk4_substeps == 0
            || self.screen_max_attempts == 0
            || self.screen_max_sqp_iterations == 0
        {
            return Err(
                "explore.screen_min_intervals, screen_rk4_substeps, screen_max_attempts and \
                 screen_max_sqp_iterations must be >= 1"
                    .into(),
            );
        }
        if !(self.screen_tol_feasibility.is_finite() && self.screen_tol_feasibility > 0.0) {
            return Err(format!(
                "explore.screen_tol_feasibility must be finite and > 0, got {}",
                self.screen_tol_feasibility
            ));
        }
        if self.refine_guesses.is_empty() {
            return Err("explore.refine_guesses must not be empty".into());
        }
        if self.refine_within.is_nan() || self.refine_within < 0.0 {
            return Err(format!(
                "explore.refine_within must be >= 0, got {}",
                self.refine_within
            ));
        }
        for (i, v) in self.warm_starts.iter().enumerate() {
            let usable = v.steer_fraction > 0.0
                && v.steer_fraction <= 1.0
                && v.reverse_factor.is_finite()
                && v.reverse_factor > 0.0
                && v.switch_cost_m.is_finite()
                && v.switch_cost_m >= 0.0
                && v.steer_cost_per_m.is_finite()
                && v.steer_cost_per_m >= 0.0
                && v.xy_resolution_m.is_finite()
                && v.xy_resolution_m > 0.0;
            if !usable {
                return Err(format!("explore.warm_starts[{i}] is unusable: {v:?}"));
            }
        }
        Ok(())
    }
}

/// Options of [`plan`].
#[derive(Debug, Clone, PartialEq)]
pub struct PlanOptions {
    /// Hybrid A* tuning.
    pub astar: HybridAstarConfig,
    /// Trapezoidal profile of the warm start.
    pub profile: ProfileConfig,
    /// Corridor tuning (its `margin_m` grows on retries).
    pub corridor: CorridorConfig,
    /// OCP options (the deadline is taken from [`PlanOptions::deadline`]); by default with
    /// [`OcpOptions::free_boundary_steps`] on.
    pub ocp: OcpOptions,
    /// Verifier tolerances.
    pub verify: VerifyTolerances,
    /// Node policy: intervals per second of warm-start duration ...
    pub intervals_per_s: f64,
    /// ... clamped to at least this many ...
    pub min_intervals: usize,
    /// ... and at most this many per leg.
    pub max_intervals: usize,
    /// Most corridor rebuilds around an OCP solution per attempt (LIOM outer loop); a rebuild
    /// happens only while some disk centre touches its box (the corridor is active).
    pub corridor_rebuilds: usize,
    /// Stop rebuilding when `t_f` improves by less than this fraction.
    pub rebuild_min_gain: f64,
    /// SQP iteration cap of an OCP on a rebuilt corridor (`None`, the default: the OCP's own
    /// cap). A rebuild starts from a solution and is an improvement only; one that does not
    /// converge keeps the solution it started from. Capping it saves the failing rebuilds' time
    /// but also stops slow ones that gain (`docs/planner/README.md`, "Margin repair").
    pub rebuild_max_sqp_iterations: Option<usize>,
    /// Attempts per leg (each retry after a failed verification or OCP uses 50 % more nodes and
    /// `margin_step_m` more box margin).
    pub max_attempts: usize,
    /// Box margin added per retry, m.
    pub margin_step_m: f64,
    /// Margin repairs per attempt: when an attempt's solution fails verification only on
    /// clearance (the footprint dips below the margin, or touches, between nodes where the
    /// chord cuts an obstacle's corner), the corridor is rebuilt around it with the nodes on
    /// each side of every dip kept [`MARGIN_REPAIR_EXTRA_M`] plus the dip's depth farther away,
    /// and the OCP re-solved from it at the same nodes, before a retry with more nodes. A repair
    /// slower than the unrepaired solution by more than [`MARGIN_REPAIR_MAX_LOSS`] ends the
    /// repairs. 0 (the default) turns the repair off: it keeps the attempt's coarse grid, which
    /// is faster but can settle in a slower plan than the retry's finer one (coarse random
    /// scenes at a 0.3 m margin: 2 of 40 repaired, both slower, by 4 % and 9 %), and it keeps
    /// less room than the retry's extra box margin (`docs/planner/README.md`, "Margin repair").
    pub margin_repairs: usize,
    /// Handling of colliding start / goal / middle-goal poses.
    pub pose_policy: PosePolicy,
    /// Planning clearance margin, m (>= 0): the hybrid A* search and the corridor keep the
    /// footprint disks at least `R + margin` from every obstacle (and from the map edges), and
    /// the verifier refuses a footprint closer than the margin to an obstacle
    /// ([`VerifyTolerances::clearance_margin_m`]). The start, goal and middle goals cap it: a
    /// boundary pose whose disks keep only `R + s` (`s < 2 margin`) lowers the margin of the
    /// whole plan to `s / 2` (the margin used is [`PlanReport::clearance_margin_m`]), so a
    /// vehicle that already stands inside the margin can still be planned for. A moving start
    /// that was not moved out of an obstacle also lowers it near the start only: to half the
    /// smallest room along its braking rollout (full deceleration, steering held) for the
    /// rollout's duration, rising back to the plan's margin over [`START_MARGIN_RAMP_S`]
    /// ([`PlanReport::start_clearance_margin_m`]): a vehicle heading at speed toward an obstacle
    /// passes that close to it whatever the plan does. 0 (the default) plans at the bare disk
    /// radius.
    pub clearance_margin_m: f64,
    /// Explore-then-refine over several warm starts ([`ExploreOptions`]).
    pub explore: ExploreOptions,
    /// Absolute deadline for the whole plan.
    pub deadline: Option<Instant>,
}

impl Default for PlanOptions {
    fn default() -> Self {
        Self {
            astar: HybridAstarConfig::default(),
            profile: ProfileConfig::default(),
            corridor: CorridorConfig::default(),
            // Plans give the first interval its own step length: from rest, holding the start's
            // (a, omega) = (0, 0) over a uniform step idles for t_f / N (measurements in
            // `docs/planner/README.md`, "Free boundary steps").
            ocp: OcpOptions {
                free_boundary_steps: true,
                ..OcpOptions::default()
            },
            verify: VerifyTolerances::default(),
            intervals_per_s: 3.0,
            min_intervals: 20,
            max_intervals: 120,
            corridor_rebuilds: 1,
            rebuild_min_gain: 0.01,
            rebuild_max_sqp_iterations: None,
            max_attempts: 3,
            margin_step_m: 0.05,
            margin_repairs: 0,
            pose_policy: PosePolicy::MoveToFree { max_move_m: 2.0 },
            clearance_margin_m: 0.0,
            explore: ExploreOptions::default(),
            deadline: None,
        }
    }
}

/// One planning request.
#[derive(Debug, Clone)]
pub struct PlanRequest<'a> {
    /// The vehicle.
    pub vehicle: &'a VehicleParams,
    /// Map bounds.
    pub bounds: Bounds,
    /// Convex obstacle polygons.
    pub obstacles: &'a [Obstacle],
    /// Start (full state; a, omega are the first interval's control).
    pub start: FullState,
    /// Goal (full state).
    pub goal: FullState,
    /// Middle goals passed in order (poses).
    pub via: &'a [Pose],
    /// Options.
    pub options: PlanOptions,
}

/// Numbers describing one plan.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanReport {
    /// Final time of the trajectory, s.
    pub t_f_s: f64,
    /// Wall time of the whole plan, ms.
    pub solve_ms: f64,
    /// CPU time of the process during the plan, ms: every thread that worked on it (robust
    /// against other load on a shared machine; includes any other work of the process meanwhile).
    pub solve_cpu_ms: f64,
    /// SQP iterations over all OCP solves.
    pub sqp_iterations: usize,
    /// QP solves over all OCP solves.
    pub qp_solves: usize,
    /// Margin repairs solved ([`PlanOptions::margin_repairs`]; also counted in `ocp_solves`).
    pub margin_repairs: usize,
    /// OCP solves (legs x attempts x corridor rebuilds).
    pub ocp_solves: usize,
    /// Largest defect found by the verifier.
    pub max_defect: f64,
    /// Smallest footprint clearance found by the verifier, m.
    pub min_clearance_m: f64,
    /// Clearance margin the plan kept, m: [`PlanOptions::clearance_margin_m`], capped by half
    /// the clearance of the start, goal and middle goals beyond the disk radius.
    pub clearance_margin_m: f64,
    /// The plan came from the brake-first warm start (a moving start for which no search from
    /// its pose led to a plan: the braking rollout, then the search from where it stops).
    pub brake_first: bool,
    /// Clearance margin the plan kept at its start, m: [`Self::clearance_margin_m`], or lower
    /// near a moving start ([`PlanOptions::clearance_margin_m`]).
    pub start_clearance_margin_m: f64,
    /// Verification result (always true for a returned plan).
    pub verified: bool,
    /// How far the start was moved to be collision-free, m.
    pub start_moved_m: f64,
    /// How far the goal was moved, m.
    pub goal_moved_m: f64,
    /// How far each middle goal was moved, m.
    pub via_moved_m: Vec<f64>,
    /// Intervals of each leg's accepted OCP.
    pub n_intervals: Vec<usize>,
    /// Attempts used per leg.
    pub attempts: Vec<usize>,
    /// Hybrid A* expansions over all legs.
    pub astar_expansions: usize,
    /// Duration of the warm start, s.
    pub warm_start_t_f_s: f64,
    /// Time in hybrid A* and the warm start, ms.
    pub warm_start_ms: f64,
    /// Time building corridors, ms.
    pub corridor_ms: f64,
    /// Time in the OCP solver, ms.
    pub ocp_ms: f64,
    /// Time verifying, ms.
    pub verify_ms: f64,
    /// Warm starts explored (1 without exploration).
    pub explored_warm_starts: usize,
    /// Index of the warm start the plan comes from.
    pub chosen_warm_start: usize,
    /// Screened t_f of every warm start, s (`None`: that one failed).
    pub screened_t_f_s: Vec<Option<f64>>,
    /// Whether every warm start's screened plan passed verification (false where it failed or
    /// kept a leg that did not verify at the screening resolution).
    pub screened_verified: Vec<bool>,
    /// Whether the plan is a refinement at the full resolution (false: a screened plan, or
    /// no exploration).
    pub refined: bool,
    /// The guess the refinement started from ([`ExploreOptions::refine_guesses`]; `None`: not
    /// a refinement).
    pub refine_guess: Option<GuessResampling>,
    /// Whether the deadline cut the exploration short: some screened candidates ran out of
    /// time, and the plan is the best verified one of those that finished (no refinement).
    pub deadline_cut: bool,
}

impl PlanReport {
    /// A report with every count at zero.
    fn empty() -> Self {
        Self {
            t_f_s: 0.0,
            solve_ms: 0.0,
            solve_cpu_ms: 0.0,
            sqp_iterations: 0,
            qp_solves: 0,
            ocp_solves: 0,
            margin_repairs: 0,
            max_defect: 0.0,
            min_clearance_m: f64::INFINITY,
            clearance_margin_m: 0.0,
            start_clearance_margin_m: 0.0,
            brake_first: false,
            verified: false,
            start_moved_m: 0.0,
            goal_moved_m: 0.0,
            via_moved_m: Vec::new(),
            n_intervals: Vec::new(),
            attempts: Vec::new(),
            astar_expansions: 0,
            warm_start_t_f_s: 0.0,
            warm_start_ms: 0.0,
            corridor_ms: 0.0,
            ocp_ms: 0.0,
            verify_ms: 0.0,
            explored_warm_starts: 0,
            chosen_warm_start: 0,
            screened_t_f_s: Vec::new(),
            screened_verified: Vec::new(),
            refined: false,
            refine_guess: None,
            deadline_cut: false,
        }
    }

    /// Adds this report's work counts (stage times, expansions, solves, iterations) to `r`.
    fn add_counts_to(&self, r: &mut PlanReport) {
        r.warm_start_ms += self.warm_start_ms;
        r.corridor_ms += self.corridor_ms;
        r.ocp_ms += self.ocp_ms;
        r.verify_ms += self.verify_ms;
        r.astar_expansions += self.astar_expansions;
        r.ocp_solves += self.ocp_solves;
        r.margin_repairs += self.margin_repairs;
        r.sqp_iterations += self.sqp_iterations;
        r.qp_solves += self.qp_solves;
    }
}

/// A verified plan.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanOutput {
    /// The trajectory, starting at t = 0.
    pub trajectory: Trajectory,
    /// The time-parametrised hybrid A* warm start of the whole route (for drawings).
    pub warm_start: Trajectory,
    /// Its numbers.
    pub report: PlanReport,
}

/// Why no trajectory was produced.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// A request field is unusable.
    #[error("invalid plan request: {what}")]
    InvalidRequest {
        /// Which field and why.
        what: String,
    },
    /// The start lies outside the map bounds.
    #[error("{what} ({x_m:.3}, {y_m:.3}) lies outside the map bounds {bounds:?}")]
    OutOfBounds {
        /// `"start"`, `"goal"` or `"via[i]"`.
        what: String,
        /// x, m.
        x_m: f64,
        /// y, m.
        y_m: f64,
        /// The bounds.
        bounds: Bounds,
    },
    /// The start is in collision and could not (or may not) be moved.
    #[error("start ({x_m:.3}, {y_m:.3}) is in collision (no free pose within {searched_m} m)")]
    StartInCollision {
        /// x, m.
        x_m: f64,
        /// y, m.
        y_m: f64,
        /// How far a free pose was searched, m (0 with `PosePolicy::Refuse`).
        searched_m: f64,
    },
    /// The goal (or a middle goal, named in `what`) is in collision and could not be moved.
    #[error("{what} ({x_m:.3}, {y_m:.3}) is in collision (no free pose within {searched_m} m)")]
    GoalInCollision {
        /// `"goal"` or `"via[i]"`.
        what: String,
        /// x, m.
        x_m: f64,
        /// y, m.
        y_m: f64,
        /// How far a free pose was searched, m.
        searched_m: f64,
    },
    /// An obstacle polygon is unusable.
    #[error(transparent)]
    Geometry(#[from] GeometryError),
    /// Hybrid A* found no path for a leg.
    #[error("no path for leg {leg}: {source}")]
    NoPath {
        /// Leg index.
        leg: usize,
        /// The search's reason.
        source: HybridAstarError,
    },
    /// The corridor could not be built.
    #[error("corridor for leg {leg}: {source}")]
    Corridor {
        /// Leg index.
        leg: usize,
        /// Reason.
        source: CorridorError,
    },
    /// The OCP failed on every attempt of a leg (the last error).
    #[error("OCP for leg {leg} failed after {attempts} attempts: {source}")]
    Ocp {
        /// Leg index.
        leg: usize,
        /// Attempts made.
        attempts: usize,
        /// The last OCP error.
        source: OcpError,
    },
    /// Every attempt produced a trajectory that failed verification.
    #[error("leg {leg}: verification failed after {attempts} attempts; first violations: {violations:?}")]
    VerificationFailed {
        /// Leg index (or the number of legs for the concatenated trajectory).
        leg: usize,
        /// Attempts made.
        attempts: usize,
        /// The first violations of the last attempt.
        violations: Vec<Violation>,
    },
    /// The deadline passed.
    #[error("plan deadline exceeded during {stage}")]
    DeadlineExceeded {
        /// Pipeline stage.
        stage: &'static str,
    },
}

/// CPU time consumed by this process (all its threads), ms.
fn process_cpu_ms() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime only writes one timespec into the valid pointer passed.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return f64::NAN;
    }
    ts.tv_sec as f64 * 1e3 + ts.tv_nsec as f64 * 1e-6
}

fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Clearance beyond the disk radius of a moved pose, m: a pose moved only to the edge of the
/// free space would leave its footprint corners touching the obstacle.
pub const MOVED_POSE_MARGIN_M: f64 = 0.05;

/// Nearest collision-free position (same heading) within `max_m`, on rings 2.5 cm apart; a moved
/// pose keeps [`MOVED_POSE_MARGIN_M`] beyond the disk radius.
pub fn nearest_free(
    vehicle: &VehicleParams,
    field: &ObstacleField,
    bounds: &Bounds,
    p: [f64; 3],
    max_m: f64,
) -> Option<([f64; 3], f64)> {
    nearest_free_with_margin(vehicle, field, bounds, p, max_m, MOVED_POSE_MARGIN_M)
}

/// [`nearest_free`] with `margin_m` of clearance beyond the disk radius for a moved pose (a pose
/// that is free as given is returned unmoved).
pub fn nearest_free_with_margin(
    vehicle: &VehicleParams,
    field: &ObstacleField,
    bounds: &Bounds,
    p: [f64; 3],
    max_m: f64,
    margin_m: f64,
) -> Option<([f64; 3], f64)> {
    if disks_free(vehicle, field, bounds, p, 0.0) {
        return Some((p, 0.0));
    }
    const DR: f64 = 0.025;
    let rings = (max_m / DR).ceil() as usize;
    for k in 1..=rings {
        let r = k as f64 * DR;
        let n = (16 * k).max(16);
        for j in 0..n {
            let a = 2.0 * std::f64::consts::PI * j as f64 / n as f64;
            let q = [p[0] + r * a.cos(), p[1] + r * a.sin(), p[2]];
            if disks_free(vehicle, field, bounds, q, margin_m) {
                return Some((q, r));
            }
        }
    }
    None
}

/// Rounding allowance subtracted from a boundary pose's slack before it caps the clearance
/// margin, m: the corridor's end boxes must still contain the pose's disk centres.
const MARGIN_ROUNDING_M: f64 = 1e-9;

/// Room of a pose's double-circle disks beyond their radius, m: the smaller distance of the two
/// disk centres to an obstacle or a map edge, minus the radius (negative on overlap).
fn pose_slack_m(
    vehicle: &VehicleParams,
    field: &ObstacleField,
    bounds: &Bounds,
    p: [f64; 3],
) -> f64 {
    let (f, r) = vehicle.disk_centres(p[0], p[1], p[2]);
    [f, r]
        .iter()
        .map(|c| {
            let edge = (c[0] - bounds.x_min)
                .min(bounds.x_max - c[0])
                .min(c[1] - bounds.y_min)
                .min(bounds.y_max - c[1]);
            edge.min(field.point_clearance_m(c[0], c[1]).0)
        })
        .fold(f64::INFINITY, f64::min)
        - vehicle.disk_radius_m()
}

/// Step of the stopping rollout of [`stopping_slack_m`], s.
const STOPPING_STEP_S: f64 = 0.02;

/// How long a moving start's lowered margin takes to rise back to the plan's margin after its
/// braking rollout's duration, s ([`PlanOptions::clearance_margin_m`]).
pub const START_MARGIN_RAMP_S: f64 = 1.0;

/// What a margin repair adds beyond a dip's depth to the clearance of the nodes around it, m
/// ([`PlanOptions::margin_repairs`]).
pub const MARGIN_REPAIR_EXTRA_M: f64 = 0.02;

/// A margin repair whose t_f exceeds the unrepaired solution's by more than this fraction is
/// discarded and the attempt retried with more nodes ([`PlanOptions::margin_repairs`]): a dip
/// that a small change cannot fix is one the finer grid fixes better.
pub const MARGIN_REPAIR_MAX_LOSS: f64 = 0.01;

/// The braking rollout of a moving start: full deceleration `a_max` against the motion with the
/// steering held, RK4 steps of at most [`STOPPING_STEP_S`], until the speed reaches zero.
/// `visit` sees every state after the start's (`[x, y, theta, v, phi]`) and stops the rollout by
/// returning `false`; the result is the last state reached and whether the rollout ran to its
/// end. A start at rest (or a non-finite speed or deceleration) has no rollout.
fn braking_rollout(
    vehicle: &VehicleParams,
    start: &FullState,
    mut visit: impl FnMut(&[f64; 5]) -> bool,
) -> ([f64; 5], bool) {
    let mut s = [
        start.x_m,
        start.y_m,
        start.theta_rad,
        start.v_mps,
        start.phi_rad,
    ];
    let a = vehicle.a_max_mps2;
    if start.v_mps == 0.0 || !start.v_mps.is_finite() || !a.is_finite() || a <= 0.0 {
        return (s, true);
    }
    let dir = start.v_mps.signum();
    let steps = ((start.v_mps.abs() / a / STOPPING_STEP_S).ceil() as usize).min(10_000);
    for _ in 0..steps {
        let dt = (s[3].abs() / a).min(STOPPING_STEP_S);
        if dt <= 0.0 {
            break;
        }
        s = rk4_step(&s, &[-dir * a, 0.0], vehicle.wheelbase_m, dt);
        if !visit(&s) {
            return (s, false);
        }
        if s[3] * dir <= 0.0 {
            break;
        }
    }
    (s, true)
}

/// Smallest [`pose_slack_m`] along the [`braking_rollout`] of a moving start and the rollout's
/// duration, s; the start's own slack and 0 s when it is at rest.
fn stopping_slack_m(
    vehicle: &VehicleParams,
    field: &ObstacleField,
    bounds: &Bounds,
    start: &FullState,
) -> (f64, f64) {
    let slack_at = |s: &[f64; 3]| pose_slack_m(vehicle, field, bounds, *s);
    let mut slack = slack_at(&[start.x_m, start.y_m, start.theta_rad]);
    braking_rollout(vehicle, start, |s| {
        slack = slack.min(slack_at(&[s[0], s[1], s[2]]));
        true
    });
    let a = vehicle.a_max_mps2;
    let hold_s = if a.is_finite() && a > 0.0 && start.v_mps.is_finite() {
        start.v_mps.abs() / a
    } else {
        0.0
    };
    (slack, hold_s)
}

struct Checked {
    pose: [f64; 3],
    moved_m: f64,
}

fn check_pose(
    what: &str,
    is_start: bool,
    p: [f64; 3],
    req: &PlanRequest,
    field: &ObstacleField,
) -> Result<Checked, PlanError> {
    if !p.iter().all(|v| v.is_finite()) {
        return Err(PlanError::InvalidRequest {
            what: format!("{what} has a non-finite coordinate: {p:?}"),
        });
    }
    if !req.bounds.contains(p[0], p[1]) {
        return Err(PlanError::OutOfBounds {
            what: what.to_string(),
            x_m: p[0],
            y_m: p[1],
            bounds: req.bounds,
        });
    }
    let max_m = match req.options.pose_policy {
        PosePolicy::Refuse => 0.0,
        PosePolicy::MoveToFree { max_move_m } => max_move_m.max(0.0),
    };
    // A pose that must move anyway moves far enough to keep the planning clearance margin
    // (else the tracker's deviation at the goal would touch the obstacle it was moved off);
    // when the search radius has no such pose, the smallest move wins.
    let margin_m = req.options.clearance_margin_m.max(MOVED_POSE_MARGIN_M);
    let found = nearest_free_with_margin(req.vehicle, field, &req.bounds, p, max_m, margin_m)
        .or_else(|| nearest_free(req.vehicle, field, &req.bounds, p, max_m));
    match found {
        Some((pose, moved_m)) => Ok(Checked { pose, moved_m }),
        None if is_start => Err(PlanError::StartInCollision {
            x_m: p[0],
            y_m: p[1],
            searched_m: max_m,
        }),
        None => Err(PlanError::GoalInCollision {
            what: what.to_string(),
            x_m: p[0],
            y_m: p[1],
            searched_m: max_m,
        }),
    }
}

fn deadline_passed(d: Option<Instant>) -> bool {
    d.is_some_and(|d| Instant::now() >= d)
}

/// Plans a verified minimum-time trajectory (see the module doc).
pub fn plan(req: &PlanRequest) -> Result<PlanOutput, PlanError> {
    let t_start = Instant::now();
    let cpu_start = process_cpu_ms();
    let opts = &req.options;
    req.vehicle
        .validate()
        .map_err(|what| PlanError::InvalidRequest { what })?;
    let b = req.bounds;
    if ![b.x_min, b.x_max, b.y_min, b.y_max]
        .iter()
        .all(|v| v.is_finite())
        || b.x_min >= b.x_max
        || b.y_min >= b.y_max
    {
        return Err(PlanError::InvalidRequest {
            what: format!("bounds must be finite with min < max, got {b:?}"),
        });
    }
    if !(opts.clearance_margin_m.is_finite() && opts.clearance_margin_m >= 0.0) {
        return Err(PlanError::InvalidRequest {
            what: format!(
                "options: clearance_margin_m must be finite and >= 0, got {}",
                opts.clearance_margin_m
            ),
        });
    }
    opts.explore
        .validate()
        .map_err(|what| PlanError::InvalidRequest { what })?;
    if opts.max_attempts == 0 || opts.min_intervals == 0 || opts.max_intervals < opts.min_intervals
    {
        return Err(PlanError::InvalidRequest {
            what: "options: max_attempts >= 1 and 1 <= min_intervals <= max_intervals required"
                .into(),
        });
    }
    let field = ObstacleField::new(req.obstacles)?;
    let sv = req.start.to_array();
    if !sv.iter().all(|v| v.is_finite()) || !req.goal.to_array().iter().all(|v| v.is_finite()) {
        return Err(PlanError::InvalidRequest {
            what: "start and goal must be finite".into(),
        });
    }
    // 1. Poses.
    let start = check_pose(
        "start",
        true,
        [req.start.x_m, req.start.y_m, req.start.theta_rad],
        req,
        &field,
    )?;
    let mut vias = Vec::with_capacity(req.via.len());
    for (i, v) in req.via.iter().enumerate() {
        vias.push(check_pose(
            &format!("via[{i}]"),
            false,
            [v.x, v.y, v.theta],
            req,
            &field,
        )?);
    }
    let goal = check_pose(
        "goal",
        false,
        [req.goal.x_m, req.goal.y_m, req.goal.theta_rad],
        req,
        &field,
    )?;
    // The margin the whole plan keeps: the requested one, capped by half the boundary poses'
    // room (the end boxes need room to grow, and the vehicle to move away from the obstacle).
    let margin_m = [start.pose, goal.pose]
        .iter()
        .chain(vias.iter().map(|c| &c.pose))
        .map(|p| 0.5 * pose_slack_m(req.vehicle, &field, &req.bounds, *p) - MARGIN_ROUNDING_M)
        .fold(opts.clearance_margin_m, f64::min)
        .max(0.0);
    // Near a moving start, half the room along its braking rollout.
    let start_margin = (start.moved_m == 0.0)
        .then(|| stopping_slack_m(req.vehicle, &field, &req.bounds, &req.start))
        .map(|(room_m, hold_s)| StartMargin {
            margin_m: (0.5 * room_m - MARGIN_ROUNDING_M).max(0.0),
            hold_s,
            ramp_s: START_MARGIN_RAMP_S,
        })
        .filter(|m| m.margin_m < margin_m);
    let mut with_margin = req.clone();
    with_margin.options.astar.margin_m += margin_m;
    with_margin.options.corridor.clearance_margin_m += margin_m;
    with_margin.options.verify.clearance_margin_m =
        with_margin.options.verify.clearance_margin_m.max(margin_m);
    if let Some(m) = start_margin {
        let verify_full = with_margin.options.verify.clearance_margin_m;
        with_margin.options.corridor.start_margin = Some(StartMargin {
            margin_m: m.margin_m + (with_margin.options.corridor.clearance_margin_m - margin_m),
            ramp_s: 0.0,
            ..m
        });
        with_margin.options.verify.start_margin = Some(StartMargin {
            margin_m: m.margin_m.min(verify_full),
            ..m
        });
    }
    let req = &with_margin;
    let opts = &req.options;
    let mut report = PlanReport {
        start_moved_m: start.moved_m,
        goal_moved_m: goal.moved_m,
        via_moved_m: vias.iter().map(|c| c.moved_m).collect(),
        clearance_margin_m: margin_m,
        start_clearance_margin_m: start_margin.map_or(margin_m, |m| m.margin_m),
        ..PlanReport::empty()
    };
    // 2.-4. One candidate per warm-start configuration (hybrid A* per leg -> OCP per leg); when
    // exploring, every candidate is screened at a coarse resolution in parallel and the best
    // screened plan(s) refined at the full resolution. The choice depends only on the results
    // (t_f, then the candidate's index), never on the schedule: identical for any pool width.
    let mut waypoints = vec![start.pose];
    waypoints.extend(vias.iter().map(|c| c.pose));
    waypoints.push(goal.pose);
    let explore = opts.explore.applies_to(&req.start);
    let configs: Vec<HybridAstarConfig> = match explore {
        Some(e) => e.warm_start_configs(&opts.astar),
        None => vec![opts.astar],
    };
    let screen_options = explore.map(|e| e.screening_options(opts));
    // Hybrid A* for every configuration first (cheap), then one OCP candidate per distinct set
    // of warm paths: configurations whose searches return the same paths would solve alike, so
    // a later one shares the earliest one's result (deterministic: by index).
    let screen = screen_options.as_ref().unwrap_or(opts);
    let searched: Vec<Result<WarmPaths, PlanError>> = {
        use rayon::prelude::*;
        configs
            .par_iter()
            .map(|cfg| warm_paths(req, screen, &field, &waypoints, cfg))
            .collect()
    };
    let same_as: Vec<usize> = (0..searched.len())
        .map(|i| match &searched[i] {
            Ok(p) => (0..i)
                .find(|&j| matches!(&searched[j], Ok(q) if q.paths == p.paths))
                .unwrap_or(i),
            Err(_) => i,
        })
        .collect();
    let distinct: Vec<usize> = (0..searched.len()).filter(|&i| same_as[i] == i).collect();
    let solved: Vec<Result<Candidate, PlanError>> = {
        use rayon::prelude::*;
        distinct
            .par_iter()
            .map(|&i| match &searched[i] {
                Ok(p) => candidate(
                    req,
                    screen,
                    &field,
                    p,
                    &start,
                    &vias,
                    &goal,
                    explore.is_some(),
                ),
                Err(e) => Err(e.clone()),
            })
            .collect()
    };
    report.explored_warm_starts = configs.len();
    let mut first_err = None;
    // A candidate that ran out of time does not end the plan: the best verified candidate that
    // finished is the answer (a typed deadline error only when none did).
    let mut deadline_hit: Option<PlanError> = None;
    let mut cands: Vec<(usize, Candidate)> = Vec::with_capacity(distinct.len());
    // `distinct` is ascending, so the solved candidates come in configuration order.
    let mut solved = solved.into_iter();
    for (i, &first) in same_as.iter().enumerate() {
        if first != i {
            // A configuration that shares an earlier one's warm paths shares its result.
            report.screened_t_f_s.push(report.screened_t_f_s[first]);
            report
                .screened_verified
                .push(report.screened_verified[first]);
            continue;
        }
        let Some(r) = solved.next() else { break };
        match r {
            Ok(c) => {
                c.report.add_counts_to(&mut report);
                report.screened_t_f_s.push(Some(c.t_f_s));
                report.screened_verified.push(c.verified);
                cands.push((i, c));
            }
            Err(e) => {
                report.screened_t_f_s.push(None);
                report.screened_verified.push(false);
                if matches!(e, PlanError::DeadlineExceeded { .. }) {
                    deadline_hit.get_or_insert(e);
                } else {
                    first_err.get_or_insert(e);
                }
            }
        }
    }
    // Best first; ties by candidate index (deterministic).
    cands.sort_by(|a, b| a.1.t_f_s.total_cmp(&b.1.t_f_s).then(a.0.cmp(&b.0)));
    // Distinct candidates (two warm paths may converge to the same plan).
    cands.dedup_by(|b, a| (a.1.t_f_s - b.1.t_f_s).abs() <= 1e-9 * a.1.t_f_s.max(1.0));
    // The best verified plan so far: the best verified screened plan (or, without exploration,
    // the only one).
    let mut best: Option<(usize, Candidate)> = cands
        .iter()
        .position(|(_, c)| c.verified)
        .map(|k| cands.remove(k));
    if let Some(e) = deadline_hit {
        // Out of time: no refinement and no further search.
        if best.is_none() {
            return Err(e);
        }
        report.deadline_cut = true;
    }
    if let Some(e) = explore.filter(|e| e.refine_top > 0 && !report.deadline_cut) {
        // Refine at the full resolution, each from its screened solution: the best verified
        // screened plans (those within `refine_within` of the best, at most `refine_top`), and
        // the best unverified one when it screened faster than every verified one (a coarse plan
        // that cuts a corner between its nodes is still the finer plan's guess).
        let best_t = best.as_ref().map_or(f64::INFINITY, |(_, c)| c.t_f_s);
        let mut chosen: Vec<(usize, &Candidate)> = best.iter().map(|(i, c)| (*i, c)).collect();
        for (i, c) in cands.iter().filter(|(_, c)| c.verified) {
            if chosen.len() >= e.refine_top {
                break;
            }
            if c.t_f_s <= best_t * (1.0 + e.refine_within) {
                chosen.push((*i, c));
            }
        }
        if let Some((i, c)) = cands.iter().find(|(_, c)| !c.verified && c.t_f_s < best_t) {
            chosen.push((*i, c));
        }
        // The chosen plans are refined in parallel from the first refinement guess; the next
        // guess only when no refinement beat the best screened plan (a refinement that fails
        // or is slower keeps it).
        for &guess in &e.refine_guesses {
            let refined: Vec<(usize, Result<Candidate, PlanError>)> = {
                use rayon::prelude::*;
                chosen
                    .par_iter()
                    .map(|(i, c)| (*i, refine(req, &field, c, guess)))
                    .collect()
            };
            let mut best_refined: Option<(usize, Candidate)> = None;
            let mut out_of_time = false;
            for (i, r) in refined {
                match r {
                    Ok(c) => {
                        c.report.add_counts_to(&mut report);
                        let better = best_refined.as_ref().is_none_or(|(bi, b)| {
                            c.t_f_s < b.t_f_s || (c.t_f_s == b.t_f_s && i < *bi)
                        });
                        if better {
                            best_refined = Some((i, c));
                        }
                    }
                    Err(PlanError::DeadlineExceeded { .. }) => {
                        out_of_time = true;
                        break;
                    }
                    Err(err) => {
                        tracing::debug!(candidate = i, ?guess, error = %err, "refinement failed")
                    }
                }
            }
            if let Some((i, c)) = best_refined.filter(|(_, c)| c.t_f_s <= best_t) {
                best = Some((i, c));
                report.refined = true;
                report.refine_guess = Some(guess);
                break;
            }
            if out_of_time {
                break;
            }
            tracing::debug!(?guess, "no refinement beat the best screened plan");
        }
    }
    if best.is_none() && explore.is_some() {
        // No screened plan verified and no refinement did (e.g. every coarse plan cuts a
        // corner): the planner's own warm start at the full resolution, with all its attempts,
        // as without exploration.
        let full = warm_paths(req, opts, &field, &waypoints, &opts.astar)
            .and_then(|p| candidate(req, opts, &field, &p, &start, &vias, &goal, false));
        match full {
            Ok(c) => {
                c.report.add_counts_to(&mut report);
                best = Some((0, c));
            }
            Err(e @ PlanError::DeadlineExceeded { .. }) => return Err(e),
            Err(e) => first_err = Some(e),
        }
    }
    if best.is_none() && req.start.v_mps != 0.0 && start.moved_m == 0.0 {
        // A moving start that no warm start from its pose led to a plan: the search from where
        // it stops, behind its braking rollout, at the full resolution.
        let braked = brake_first_paths(req, opts, &field, &waypoints, &opts.astar)
            .and_then(|p| candidate(req, opts, &field, &p, &start, &vias, &goal, false));
        match braked {
            Ok(c) => {
                c.report.add_counts_to(&mut report);
                report.brake_first = true;
                best = Some((configs.len(), c));
            }
            Err(e @ PlanError::DeadlineExceeded { .. }) => return Err(e),
            Err(e) => tracing::debug!(error = %e, "brake-first warm start failed"),
        }
    }
    let Some((best_i, best)) = best else {
        return Err(first_err.unwrap_or(PlanError::InvalidRequest {
            what: "no warm-start configuration".into(),
        }));
    };
    report.chosen_warm_start = best_i;
    report.n_intervals = best.report.n_intervals.clone();
    report.attempts = best.report.attempts.clone();
    report.warm_start_t_f_s = best.whole_warm.duration_s();
    let (legs, whole_traj) = (best.legs, best.whole_warm);
    // Concatenate: the junction sample of leg i is replaced by leg i+1's first sample (same
    // state, the control that follows).
    let mut samples = Vec::new();
    let mut t0 = 0.0;
    for (i, l) in legs.iter().enumerate() {
        let n = l.samples.len();
        let take = if i + 1 < legs.len() {
            n.saturating_sub(1)
        } else {
            n
        };
        let base = l.start_time_s();
        for s in &l.samples[..take] {
            let mut s = *s;
            s.t_s = t0 + (s.t_s - base);
            samples.push(s);
        }
        t0 += l.duration_s();
    }
    let trajectory = Trajectory { samples };
    let t_v = Instant::now();
    let vr = verify_with_field(&trajectory, req.vehicle, &field, &req.bounds, &opts.verify);
    report.verify_ms += ms_since(t_v);
    if !vr.passed {
        return Err(PlanError::VerificationFailed {
            leg: legs.len(),
            attempts: 1,
            violations: vr.violations.into_iter().take(8).collect(),
        });
    }
    report.verified = true;
    report.max_defect = vr.max_defect;
    report.min_clearance_m = vr.min_clearance_m;
    report.t_f_s = trajectory.duration_s();
    report.solve_ms = ms_since(t_start);
    report.solve_cpu_ms = process_cpu_ms() - cpu_start;
    Ok(PlanOutput {
        trajectory,
        warm_start: whole_traj,
        report,
    })
}

/// One solved candidate: the verified legs of one warm start.
#[derive(Debug, Clone)]
struct Candidate {
    /// The solved legs, each verified.
    legs: Vec<Trajectory>,
    /// The time-parametrised warm start of the whole route.
    whole_warm: Trajectory,
    /// The boundary state of every leg (start, middle goals, goal).
    leg_states: Vec<FullState>,
    /// Sum of the legs' durations, s.
    t_f_s: f64,
    /// Every leg passed verification (a screening candidate may keep a leg that did not, as
    /// the guess of its refinement).
    verified: bool,
    /// The candidate's counts (stage times, iterations, intervals and attempts of its legs).
    report: PlanReport,
}

/// The hybrid A* paths of one warm-start configuration, one per leg.
#[derive(Debug, Clone)]
struct WarmPaths {
    /// The geometric path of every leg (start -> middle goals -> goal).
    paths: Vec<Vec<PathPose>>,
    /// Search expansions over the legs.
    expansions: usize,
    /// Time of the searches, ms.
    ms: f64,
}

/// Hybrid A* per leg with `astar`.
fn warm_paths(
    req: &PlanRequest,
    opts: &PlanOptions,
    field: &ObstacleField,
    waypoints: &[[f64; 3]],
    astar: &HybridAstarConfig,
) -> Result<WarmPaths, PlanError> {
    let t_ws = Instant::now();
    let mut paths: Vec<Vec<PathPose>> = Vec::with_capacity(waypoints.len() - 1);
    let mut expansions = 0;
    for (leg, w) in waypoints.windows(2).enumerate() {
        let p = search(
            req.vehicle,
            field,
            &req.bounds,
            w[0],
            w[1],
            astar,
            opts.deadline,
        )
        .map_err(|source| match source {
            HybridAstarError::DeadlineExceeded { .. } => {
                PlanError::DeadlineExceeded { stage: "hybrid A*" }
            }
            source => PlanError::NoPath { leg, source },
        })?;
        expansions += p.expansions;
        paths.push(p.poses);
    }
    Ok(WarmPaths {
        paths,
        expansions,
        ms: ms_since(t_ws),
    })
}

/// Hybrid A* per leg, the first leg from where a moving start stops: the braking rollout of
/// [`stopping_slack_m`] (full deceleration, steering held) as the path's first segment, then the
/// search from the stopped pose. The warm start of a vehicle at speed toward an obstacle that it
/// must stop short of (the search from the start pose ignores the speed). `NoPath` when the
/// rollout itself touches an obstacle.
fn brake_first_paths(
    req: &PlanRequest,
    opts: &PlanOptions,
    field: &ObstacleField,
    waypoints: &[[f64; 3]],
    astar: &HybridAstarConfig,
) -> Result<WarmPaths, PlanError> {
    let t_ws = Instant::now();
    let v = req.vehicle;
    let st = &req.start;
    let pose = |s: &[f64; 5]| PathPose {
        x_m: s[0],
        y_m: s[1],
        theta_rad: s[2],
        direction: st.v_mps.signum(),
        steer_rad: st.phi_rad,
    };
    let mut rollout = vec![pose(&[st.x_m, st.y_m, st.theta_rad, st.v_mps, st.phi_rad])];
    let (s, clear) = braking_rollout(v, st, |s| {
        let free = disks_free(v, field, &req.bounds, [s[0], s[1], s[2]], 0.0);
        if free {
            rollout.push(pose(s));
        }
        free
    });
    if !clear {
        // Where the rollout touches (only logged: the caller keeps the searches' error).
        return Err(PlanError::NoPath {
            leg: 0,
            source: HybridAstarError::StartBlocked {
                x_m: s[0],
                y_m: s[1],
            },
        });
    }
    let mut stopped = waypoints.to_vec();
    stopped[0] = [s[0], s[1], s[2]];
    let mut warm = warm_paths(req, opts, field, &stopped, astar)?;
    let first = &mut warm.paths[0];
    rollout.extend_from_slice(first.get(1..).unwrap_or_default());
    *first = rollout;
    warm.ms = ms_since(t_ws);
    Ok(warm)
}

/// One candidate from a configuration's warm paths: the whole-route time parametrisation, then
/// the OCP per leg with `opts` (the screening or the full resolution). With `keep_unverified`,
/// a leg whose last attempt fails verification keeps that solution (the candidate is then not
/// verified).
#[allow(clippy::too_many_arguments)]
fn candidate(
    req: &PlanRequest,
    opts: &PlanOptions,
    field: &ObstacleField,
    warm: &WarmPaths,
    start: &Checked,
    vias: &[Checked],
    goal: &Checked,
    keep_unverified: bool,
) -> Result<Candidate, PlanError> {
    let mut report = PlanReport {
        astar_expansions: warm.expansions,
        ..PlanReport::empty()
    };
    let t_ws = Instant::now();
    let paths = &warm.paths;
    // Whole-path timing gives the speed at each middle goal.
    let mut whole: Vec<PathPose> = Vec::new();
    for (i, p) in paths.iter().enumerate() {
        let skip = usize::from(i > 0);
        whole.extend_from_slice(&p[skip..]);
    }
    let whole_traj = time_parametrise(
        &whole,
        req.vehicle,
        &opts.profile,
        req.start.v_mps,
        req.goal.v_mps,
    );
    let mut leg_states = vec![FullState {
        x_m: start.pose[0],
        y_m: start.pose[1],
        theta_rad: start.pose[2],
        ..req.start
    }];
    for c in vias {
        // The warm start's speed where it passes the middle goal (0 at a change of direction).
        let v = whole_traj
            .samples
            .iter()
            .find(|s| (s.state.x_m - c.pose[0]).hypot(s.state.y_m - c.pose[1]) < 1e-6)
            .map_or(0.0, |s| s.state.v_mps);
        leg_states.push(FullState {
            v_mps: v,
            ..FullState::at_rest(c.pose[0], c.pose[1], c.pose[2])
        });
    }
    leg_states.push(FullState {
        x_m: goal.pose[0],
        y_m: goal.pose[1],
        theta_rad: goal.pose[2],
        ..req.goal
    });
    let warms = |states: &[FullState]| -> Vec<Trajectory> {
        paths
            .iter()
            .enumerate()
            .map(|(leg, path)| {
                let (s0, s1) = (states[leg], states[leg + 1]);
                time_parametrise(path, req.vehicle, &opts.profile, s0.v_mps, s1.v_mps)
            })
            .collect()
    };
    report.warm_start_ms = warm.ms + ms_since(t_ws);
    // OCP per leg; when passing a middle goal at speed fails, all legs again with every middle
    // goal at rest.
    let legs = match solve_legs(
        req,
        opts,
        field,
        &warms(&leg_states),
        &leg_states,
        GuessResampling::Interpolated,
        keep_unverified,
        &mut report,
    ) {
        Ok(l) => l,
        Err(e)
            if !matches!(e, PlanError::DeadlineExceeded { .. })
                && leg_states[1..leg_states.len() - 1]
                    .iter()
                    .any(|s| s.v_mps != 0.0) =>
        {
            let n = leg_states.len();
            for s in &mut leg_states[1..n - 1] {
                s.v_mps = 0.0;
            }
            report.n_intervals.clear();
            report.attempts.clear();
            solve_legs(
                req,
                opts,
                field,
                &warms(&leg_states),
                &leg_states,
                GuessResampling::Interpolated,
                keep_unverified,
                &mut report,
            )?
        }
        Err(e) => return Err(e),
    };
    let (legs, verified) = legs;
    let t_f_s = legs.iter().map(|l| l.duration_s()).sum();
    Ok(Candidate {
        legs,
        whole_warm: whole_traj,
        leg_states,
        t_f_s,
        verified,
        report,
    })
}

/// Re-solves a screened candidate's legs at the full resolution of `req.options`, each from its
/// screened solution as the guess.
fn refine(
    req: &PlanRequest,
    field: &ObstacleField,
    c: &Candidate,
    resampling: GuessResampling,
) -> Result<Candidate, PlanError> {
    let mut report = PlanReport::empty();
    let (legs, verified) = solve_legs(
        req,
        &req.options,
        field,
        &c.legs,
        &c.leg_states,
        resampling,
        false,
        &mut report,
    )?;
    let t_f_s = legs.iter().map(|l| l.duration_s()).sum();
    Ok(Candidate {
        legs,
        whole_warm: c.whole_warm.clone(),
        leg_states: c.leg_states.clone(),
        t_f_s,
        verified,
        report,
    })
}

/// True when some inner node's disk centre lies within 1 mm of a side of its box, i.e. the
/// corridor constrains the solution.
fn boxes_active(vehicle: &VehicleParams, t: &Trajectory, boxes: &[NodeBoxes]) -> bool {
    const EPS_M: f64 = 1e-3;
    let n = t.samples.len().min(boxes.len());
    (1..n.saturating_sub(1)).any(|k| {
        let s = &t.samples[k];
        let (f, r) = vehicle.disk_centres(s.state.x_m, s.state.y_m, s.state.theta_rad);
        [(f, boxes[k].front), (r, boxes[k].rear)]
            .iter()
            .any(|(c, b)| {
                c[0] - b.x_min < EPS_M
                    || b.x_max - c[0] < EPS_M
                    || c[1] - b.y_min < EPS_M
                    || b.y_max - c[1] < EPS_M
            })
    })
}

/// Sets the pose of the first and last sample to the boundary states'.
fn pin_ends(t: &mut Trajectory, s0: &FullState, s1: &FullState) {
    if let Some(f) = t.samples.first_mut() {
        (f.state.x_m, f.state.y_m, f.state.theta_rad) = (s0.x_m, s0.y_m, s0.theta_rad);
    }
    if let Some(l) = t.samples.last_mut() {
        // Keep the heading's unwrapped representative nearest to the guess.
        let th = l.state.theta_rad + shared::angle::wrap_to_pi(s1.theta_rad - l.state.theta_rad);
        (l.state.x_m, l.state.y_m, l.state.theta_rad) = (s1.x_m, s1.y_m, th);
    }
}

/// Node 1 of the OCP is fixed by the start state and the start's control, which the first
/// interval holds (eq. 20's boundary condition): sets the guess's sample 1 to the start
/// integrated over the guess's first step, so that the corridor box of node 1 is grown around
/// where node 1 can be. For a start at rest this is the start itself; a box grown around the
/// warm start's sample 1 instead may not contain it, which makes the OCP infeasible.
fn pin_first_interval(t: &mut Trajectory, s0: &FullState, wheelbase_m: f64) {
    if t.samples.len() < 3 {
        return;
    }
    let h_s = t.samples[1].t_s - t.samples[0].t_s;
    let s = [s0.x_m, s0.y_m, s0.theta_rad, s0.v_mps, s0.phi_rad];
    let s = rk4_step(&s, &[s0.a_mps2, s0.omega_radps], wheelbase_m, h_s);
    let p = &mut t.samples[1];
    (
        p.state.x_m,
        p.state.y_m,
        p.state.theta_rad,
        p.state.v_mps,
        p.state.phi_rad,
    ) = (s[0], s[1], s[2], s[3], s[4]);
}

/// When the box of node 1 misses the disk centres of the guess's node 1 (set by
/// [`pin_first_interval`]: where the start's state and control take the vehicle) but the box of
/// node 0 holds them, node 1 gets node 0's box: it is free of obstacles for the disk radius plus
/// the clearance margin (the end boxes are grown without the interior margin) and lets node 1 be where the dynamics put it. The
/// corridor's interior boxes keep an extra margin and nudge blocked seeds, so near an obstacle
/// node 1's box can exclude a start that is itself free.
fn first_box_reaches_start(boxes: &mut [NodeBoxes], guess: &Trajectory, vehicle: &VehicleParams) {
    let (Some(p), true) = (guess.samples.get(1), boxes.len() >= 3) else {
        return;
    };
    let (f, r) = vehicle.disk_centres(p.state.x_m, p.state.y_m, p.state.theta_rad);
    let holds = |b: &NodeBoxes| b.front.contains(f[0], f[1]) && b.rear.contains(r[0], r[1]);
    if !holds(&boxes[1]) && holds(&boxes[0]) {
        boxes[1] = boxes[0];
    }
}

/// Solves every leg between consecutive `states` along its warm-start path.
///
/// The legs are independent (each one's end states are fixed), so they are solved in parallel on
/// the current rayon pool (the think worker's own pool inside a think); the result and the report
/// do not depend on the schedule: the legs are merged in order and the first failing leg's error
/// is returned. The report's stage times are summed over the legs (thread time, not wall time).
#[allow(clippy::too_many_arguments)]
fn solve_legs(
    req: &PlanRequest,
    opts: &PlanOptions,
    field: &ObstacleField,
    warms: &[Trajectory],
    states: &[FullState],
    resampling: GuessResampling,
    keep_unverified: bool,
    report: &mut PlanReport,
) -> Result<(Vec<Trajectory>, bool), PlanError> {
    use rayon::prelude::*;
    let solved: Vec<(Result<SolvedLeg, PlanError>, LegReport)> = warms
        .par_iter()
        .enumerate()
        .map(|(leg, warm)| {
            let (s0, s1) = (states[leg], states[leg + 1]);
            let mut lr = LegReport::default();
            let inputs = LegInputs {
                req,
                opts,
                field,
                leg,
                s0,
                s1,
                warm,
                resampling,
            };
            let r = solve_leg(&inputs, keep_unverified, &mut lr);
            (r, lr)
        })
        .collect();
    let mut legs = Vec::with_capacity(warms.len());
    let mut verified = true;
    let mut first_err = None;
    for (r, lr) in solved {
        lr.merge_into(report);
        match r {
            Ok((t, v)) => {
                legs.push(t);
                verified &= v;
            }
            Err(e) => {
                first_err.get_or_insert(e);
            }
        }
    }
    match first_err {
        Some(e) => Err(e),
        None => Ok((legs, verified)),
    }
}

/// Debug log of one solved OCP of a leg (`corridor`: around the warm start or rebuilt).
fn log_solved(leg: usize, attempt: usize, n: usize, s: &OcpSolution, corridor: &str, ms: f64) {
    tracing::debug!(
        leg,
        attempt,
        n,
        corridor,
        t_f_s = s.t_f_s,
        sqp_iterations = s.sqp_iterations,
        optimal = s.optimal,
        ms,
        "OCP solved"
    );
}

/// A leg's trajectory and whether it passed verification.
type SolvedLeg = (Trajectory, bool);

/// Why [`resolve_around`] gave no solution.
#[derive(Debug, thiserror::Error)]
enum ResolveError {
    /// The corridor around the solution could not be built.
    #[error("{0}")]
    Corridor(CorridorError),
    /// The OCP on it failed.
    #[error("{0}")]
    Ocp(OcpError),
}

/// Rebuilds the corridor around `around` (its end samples set exactly to `spec`'s boundary
/// states, which the solver meets only to its tolerance; node `k` kept `pads[k]` farther from
/// the obstacles) and solves `spec` on it from `around`. The corridor and OCP times and the solve
/// go into `report`; returns the solution and the OCP's time, ms.
#[allow(clippy::too_many_arguments)]
fn resolve_around(
    req: &PlanRequest,
    field: &ObstacleField,
    cfg: &CorridorConfig,
    pads: &[f64],
    spec: &OcpSpec,
    around: &Trajectory,
    ocp_opts: &OcpOptions,
    report: &mut LegReport,
) -> Result<(OcpSolution, f64), ResolveError> {
    let t_c = Instant::now();
    let mut seeds = around.clone();
    pin_ends(&mut seeds, &spec.start, &spec.goal);
    let built = build_corridor_padded(req.vehicle, field, &req.bounds, &seeds, cfg, pads);
    report.corridor_ms += ms_since(t_c);
    let (mut boxes, _) = built.map_err(ResolveError::Corridor)?;
    first_box_reaches_start(&mut boxes, &seeds, req.vehicle);
    let spec = OcpSpec {
        boxes: Some(&boxes),
        guess: around,
        ..*spec
    };
    let t_o = Instant::now();
    let sol = solve_ocp(&spec, ocp_opts);
    let ms = ms_since(t_o);
    report.ocp_ms += ms;
    report.ocp_solves += 1;
    sol.map(|s| (s, ms)).map_err(ResolveError::Ocp)
}

/// What one leg adds to the [`PlanReport`] (kept per leg so the legs can run in parallel).
#[derive(Debug, Default)]
struct LegReport {
    corridor_ms: f64,
    ocp_ms: f64,
    verify_ms: f64,
    ocp_solves: usize,
    margin_repairs: usize,
    sqp_iterations: usize,
    qp_solves: usize,
    /// Intervals and attempts of the accepted OCP (none when the leg failed).
    accepted: Option<(usize, usize)>,
}

impl LegReport {
    fn merge_into(&self, r: &mut PlanReport) {
        r.corridor_ms += self.corridor_ms;
        r.ocp_ms += self.ocp_ms;
        r.verify_ms += self.verify_ms;
        r.ocp_solves += self.ocp_solves;
        r.margin_repairs += self.margin_repairs;
        r.sqp_iterations += self.sqp_iterations;
        r.qp_solves += self.qp_solves;
        if let Some((n, attempts)) = self.accepted {
            r.n_intervals.push(n);
            r.attempts.push(attempts);
        }
    }
}

/// Intervals of attempt `attempt` (from 0) of a leg whose first attempt has `base_n`: 50 % more
/// per retry, at least `min_intervals`.
fn attempt_intervals(base_n: usize, attempt: usize, min_intervals: usize) -> usize {
    let n = ((base_n as f64) * 1.5f64.powi(attempt as i32)).round() as usize;
    n.max(min_intervals)
}

/// Adds to `pads[k]` (one per node) the depth of the deepest dip below the clearance margin on
/// the intervals on either side of node `k` plus [`MARGIN_REPAIR_EXTRA_M`] (`deficit`: one per
/// interval, as [`crate::verify::VerifyReport::margin_deficit_m`]).
fn add_dip_pads(deficit: &[f64], pads: &mut [f64]) {
    for (k, pad) in pads.iter_mut().enumerate() {
        let before = k.checked_sub(1).and_then(|j| deficit.get(j)).copied();
        let dip = before
            .unwrap_or(0.0)
            .max(deficit.get(k).copied().unwrap_or(0.0));
        if dip > 0.0 {
            *pad += dip + MARGIN_REPAIR_EXTRA_M;
        }
    }
}

/// How a leg's warm trajectory becomes the first iterate at an attempt's nodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum GuessResampling {
    /// Interpolated between its samples ([`resample_uniform`]): every hybrid A* warm start
    /// (whose controls are only its profile's) and, by default, a refinement's first guess.
    Interpolated,
    /// Integrated with its held controls ([`resample_integrated`]): a solved trajectory, whose
    /// samples its controls connect (by default, the screened plan of a refinement that the
    /// interpolated guess did not improve).
    Integrated,
}

/// What every attempt of one leg solves: the request and options, the leg's index, its
/// boundary states and its warm trajectory with how it is resampled.
#[derive(Clone, Copy)]
struct LegInputs<'a> {
    req: &'a PlanRequest<'a>,
    opts: &'a PlanOptions,
    field: &'a ObstacleField,
    leg: usize,
    s0: FullState,
    s1: FullState,
    warm: &'a Trajectory,
    resampling: GuessResampling,
}

/// What one attempt of a leg gave ([`solve_attempt`]).
enum Attempt {
    /// A solution that passed verification.
    Verified(Trajectory),
    /// A solution the verifier refused, with why.
    Refused(Trajectory, PlanError),
    /// No solution: the corridor or the OCP failed.
    Failed(PlanError),
}

/// Warm start -> corridor -> OCP -> rebuilt corridor -> OCP ... -> verify, with retries. With
/// `keep_unverified`, the last attempt's solution is returned (flagged `false`) when only its
/// verification fails.
fn solve_leg(
    inputs: &LegInputs,
    keep_unverified: bool,
    report: &mut LegReport,
) -> Result<SolvedLeg, PlanError> {
    let LegInputs {
        opts, leg, warm, ..
    } = *inputs;
    let t_leg = Instant::now();
    let base_n = ((warm.duration_s() * opts.intervals_per_s).ceil() as usize)
        .clamp(opts.min_intervals, opts.max_intervals);
    let mut last_err: Option<PlanError> = None;
    for attempt in 0..opts.max_attempts {
        if deadline_passed(opts.deadline) {
            return Err(PlanError::DeadlineExceeded { stage: "OCP" });
        }
        let n = attempt_intervals(base_n, attempt, opts.min_intervals);
        match solve_attempt(inputs, attempt, n, report)? {
            Attempt::Verified(t) => {
                tracing::debug!(
                    leg,
                    attempt,
                    n,
                    t_f_s = t.duration_s(),
                    ms = ms_since(t_leg),
                    "leg planned"
                );
                report.accepted = Some((n, attempt + 1));
                return Ok((t, true));
            }
            Attempt::Refused(t, e) => {
                if keep_unverified && attempt + 1 == opts.max_attempts {
                    report.accepted = Some((n, attempt + 1));
                    return Ok((t, false));
                }
                last_err = Some(e);
            }
            Attempt::Failed(e) => last_err = Some(e),
        }
    }
    Err(last_err.unwrap_or(PlanError::InvalidRequest {
        what: "no attempt was made".into(),
    }))
}

/// Attempt `attempt` of a leg (see [`solve_leg`]) at `n` intervals: its box margin, corridor,
/// OCP, corridor rebuilds, margin repairs and verification. A passed deadline is the only error.
fn solve_attempt(
    inputs: &LegInputs,
    attempt: usize,
    n: usize,
    report: &mut LegReport,
) -> Result<Attempt, PlanError> {
    let LegInputs {
        req,
        opts,
        field,
        leg,
        s0,
        s1,
        warm,
        resampling,
    } = *inputs;
    let mut ocp_opts = opts.ocp.clone();
    ocp_opts.deadline = opts.deadline;
    let rebuild_opts = OcpOptions {
        max_sqp_iterations: opts
            .rebuild_max_sqp_iterations
            .map_or(ocp_opts.max_sqp_iterations, |cap| {
                cap.clamp(1, ocp_opts.max_sqp_iterations.max(1))
            }),
        ..ocp_opts.clone()
    };
    // A moving start's lowered margin belongs to the first leg (times from the plan's start).
    let leg_tolerances = VerifyTolerances {
        start_margin: opts.verify.start_margin.filter(|_| leg == 0),
        ..opts.verify
    };
    let verify_leg = |t: &Trajectory, report: &mut LegReport| {
        let t_v = Instant::now();
        let vr = verify_with_field(t, req.vehicle, field, &req.bounds, &leg_tolerances);
        report.verify_ms += ms_since(t_v);
        vr
    };
    let corridor_cfg = CorridorConfig {
        margin_m: opts.corridor.margin_m + opts.margin_step_m * attempt as f64,
        start_margin: opts.corridor.start_margin.filter(|_| leg == 0),
        ..opts.corridor
    };
    let mut guess = match resampling {
        GuessResampling::Interpolated => resample_uniform(warm, n),
        GuessResampling::Integrated => resample_integrated(warm, n, req.vehicle.wheelbase_m),
    };
    pin_ends(&mut guess, &s0, &s1);
    pin_first_interval(&mut guess, &s0, req.vehicle.wheelbase_m);
    let t_c = Instant::now();
    let boxes = build_corridor(req.vehicle, field, &req.bounds, &guess, &corridor_cfg)
        .map_err(|source| PlanError::Corridor { leg, source });
    report.corridor_ms += ms_since(t_c);
    let boxes = match boxes {
        Ok((mut b, stats)) => {
            if stats.nudged_seeds > 0 {
                tracing::debug!(
                    leg,
                    attempt,
                    n,
                    nudged_seeds = stats.nudged_seeds,
                    max_nudge_m = stats.max_nudge_m,
                    "corridor seeds nudged"
                );
            }
            first_box_reaches_start(&mut b, &guess, req.vehicle);
            b
        }
        Err(e) => {
            tracing::debug!(leg, attempt, n, error = %e, "corridor failed");
            return Ok(Attempt::Failed(e));
        }
    };
    let spec = OcpSpec {
        vehicle: req.vehicle,
        start: s0,
        goal: s1,
        boxes: Some(&boxes),
        guess: &guess,
        n_intervals: n,
    };
    let t_o = Instant::now();
    let sol = solve_ocp(&spec, &ocp_opts);
    if let Ok(s) = &sol {
        log_solved(leg, attempt, n, s, "warm start", ms_since(t_o));
    }
    report.ocp_ms += ms_since(t_o);
    report.ocp_solves += 1;
    let mut sol = match sol {
        Ok(s) => s,
        Err(OcpError::DeadlineExceeded { .. }) => {
            return Err(PlanError::DeadlineExceeded { stage: "OCP" })
        }
        Err(source) => {
            tracing::debug!(leg, attempt, n, error = %source, "OCP failed");
            return Ok(Attempt::Failed(PlanError::Ocp {
                leg,
                attempts: attempt + 1,
                source,
            }));
        }
    };
    report.sqp_iterations += sol.sqp_iterations;
    report.qp_solves += sol.qp_solves;
    // LIOM outer loop: rebuild the corridor around the solution while t_f improves.
    for _ in 0..opts.corridor_rebuilds {
        // Rebuilding helps only when the corridor limits the solution.
        if deadline_passed(opts.deadline) || !boxes_active(req.vehicle, &sol.trajectory, &boxes) {
            break;
        }
        let next = resolve_around(
            req,
            field,
            &corridor_cfg,
            &[],
            &spec,
            &sol.trajectory,
            &rebuild_opts,
            report,
        );
        match next {
            Err(ResolveError::Corridor(_)) => break,
            Ok((s2, ms)) => {
                log_solved(leg, attempt, n, &s2, "rebuilt", ms);
                report.sqp_iterations += s2.sqp_iterations;
                report.qp_solves += s2.qp_solves;
                let gain = (sol.t_f_s - s2.t_f_s) / sol.t_f_s.max(1e-9);
                if s2.t_f_s < sol.t_f_s {
                    sol = s2;
                }
                if gain < opts.rebuild_min_gain {
                    break;
                }
            }
            Err(ResolveError::Ocp(e)) => {
                tracing::debug!(leg, attempt, n, error = %e, "OCP on the rebuilt corridor failed");
                break;
            }
        }
    }
    let mut vr = verify_leg(&sol.trajectory, report);
    // Margin repair: push the nodes around each dip out, re-solve from the solution.
    let mut pads: Vec<f64> = Vec::new();
    let unrepaired_t_f_s = sol.t_f_s;
    for _ in 0..opts.margin_repairs {
        let clearance_only = vr.violations.iter().all(|v| {
            matches!(
                v,
                Violation::BelowMargin { .. } | Violation::Collision { .. }
            )
        });
        let deficit = &vr.margin_deficit_m;
        if vr.passed
            || !clearance_only
            || deficit.len() + 1 != sol.trajectory.samples.len()
            || deadline_passed(opts.deadline)
        {
            break;
        }
        pads.resize(sol.trajectory.samples.len(), 0.0);
        add_dip_pads(deficit, &mut pads);
        let next = resolve_around(
            req,
            field,
            &corridor_cfg,
            &pads,
            &spec,
            &sol.trajectory,
            &ocp_opts,
            report,
        );
        let repaired = match next {
            Ok((s3, ms)) => {
                report.margin_repairs += 1;
                log_solved(leg, attempt, n, &s3, "margin repair", ms);
                s3
            }
            Err(ResolveError::Ocp(OcpError::DeadlineExceeded { .. })) => {
                return Err(PlanError::DeadlineExceeded { stage: "OCP" })
            }
            Err(e) => {
                tracing::debug!(leg, attempt, n, error = %e, "margin repair failed");
                break;
            }
        };
        report.sqp_iterations += repaired.sqp_iterations;
        report.qp_solves += repaired.qp_solves;
        if repaired.t_f_s > unrepaired_t_f_s * (1.0 + MARGIN_REPAIR_MAX_LOSS) {
            tracing::debug!(
                leg,
                attempt,
                n,
                t_f_s = repaired.t_f_s,
                "margin repair too slow"
            );
            break;
        }
        vr = verify_leg(&repaired.trajectory, report);
        sol = repaired;
    }
    if vr.passed {
        return Ok(Attempt::Verified(sol.trajectory));
    }
    tracing::debug!(leg, attempt, n, violations = ?&vr.violations[..vr.violations.len().min(4)], "verification failed");
    let refused = PlanError::VerificationFailed {
        leg,
        attempts: attempt + 1,
        violations: vr.violations.into_iter().take(8).collect(),
    };
    Ok(Attempt::Refused(sol.trajectory, refused))
}
