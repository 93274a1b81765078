//! The minimum-time optimal control problem of eq. 19 (and the obstacle-free connector of eq. 20),
//! solved by sequential quadratic programming on clarabel QPs.
//!
//! # Problem
//! States `s = [x, y, theta, v, phi]` (eq. 15), controls `u = [a, omega]`, free final time `t_f`:
//!
//! ```text
//! min  t_f + w_a * h * sum_k a_k^2 + w_omega * h * sum_k omega_k^2       (h = t_f / N)
//! s.t. s_{k+1} = F(s_k, u_k, h)          k = 0..N-1   (RK4, ZOH control, `rk4_substeps` steps)
//!      s_0 = start, s_N = goal, u_0 = (start.a, start.omega)
//!      |v_k| <= v_max, |phi_k| <= phi_max, |a_k| <= a_max, |omega_k| <= omega_max
//!      front/rear disk centres of node k inside their boxes (eq. 17), k = 1..N-1
//!      t_f in [t_f_min_s, t_f_max_s]
//! ```
//!
//! # Transcription (documented choices)
//! - Multiple shooting, one interval per node pair, controls piecewise constant (zero-order hold)
//!   as in [`vehicle_model::trajectory::Trajectory`]: sample `k`'s control acts on `[t_k, t_{k+1})`.
//!   Because `v' = a` and `phi' = omega` with constant controls, `v` and `phi` are linear in
//!   time inside an interval, so the node bounds on `v` and `phi` hold on the whole trajectory.
//! - Boundary `a, omega`: the start's are the control of the first interval (`u_0`), so the
//!   trajectory continues the acceleration it starts with. The goal's are written to the last
//!   sample, whose control is informative only under ZOH; with
//!   [`OcpOptions::fix_last_interval_control`] the last interval `u_{N-1}` must equal them too.
//!   Consequence for rest-to-rest problems: the first interval is idle, so the optimum on `N`
//!   intervals is (at least) the continuous optimum times `N / (N - 1)`, unless
//!   [`OcpOptions::free_boundary_steps`] gives that interval its own step length.
//! - The map `F` is [`vehicle_model::bicycle::rk4_step`] applied `rk4_substeps` times; its Jacobian and
//!   Hessians come from exact forward-mode second-order AD ([`ad`]) of the same operations.
//! - Heading is continuous (not wrapped): the guess is unwrapped and shifted to start at
//!   `start.theta`, and the goal heading is the representative `goal.theta + 2 pi n` nearest to the
//!   guess's final heading.
//! - Regularisation: `w_a * integral(a^2) + w_omega * integral(omega^2)` (defaults 1e-3 s^3/m^2
//!   and 1e-3 s): it makes the controls of singular and bang-bang arcs unique and the SQP
//!   well-posed; with the defaults it biases `t_f` by well under 1 % (measured in the tests).
//!
//! - Free final time: one step length `h_k` per interval, tied by the linear equalities
//!   `h_k = h_{k+1}` (so `t_f = N h`); a single `t_f` column would couple every interval and
//!   densify the KKT system ([`layout`]).
//! - Feasibility tolerance 1e-6 (state units, m for boxes) on the transcription's defects; the
//!   transcription itself matches a fine RK4 re-integration of the ZOH controls to ~1e-7 at
//!   N = 50..100 for the test manoeuvres (`rk4_substeps` reduces it further).
//!
//! # SQP
//! See [`sqp`]: trust-region SQP (Fletcher's S-l1-QP subproblems) with filter step acceptance
//! and second-order corrections only where the plain step would be rejected. Each QP minimises
//! the quadratic model of the objective plus `mu` times the l1 norm of the linearised dynamics
//! defects and box violations (elastic slacks, so every QP is feasible), inside an
//! infinity-norm trust region merged with the variable bounds. Once the violation is small
//! (`hard_qp_below_violation`), QPs with hard linearised dynamics (no slacks, a smaller KKT
//! system) are used, with the elastic QP as fallback. Hessian: exact Hessian of the Lagrangian
//! from the QP duals, assembled per interval (6x6 blocks over theta, v, phi, a, omega, h) and
//! projected onto the PSD cone block by block (eigenvalue clipping), so clarabel always sees a
//! convex QP. Each clarabel solver is built once and updated in place (`update_P/A/q/b`).
//! [`solve_connector`] retries from slower guesses when the SQP stops early without converging,
//! within one iteration cap for all attempts.

pub mod ad;
mod guess;
pub mod layout;
pub mod options;
mod qp;
pub mod sqp;

use std::time::Instant;

use shared::state::FullState;
use shared::vehicle::VehicleParams;
use vehicle_model::trajectory::Trajectory;

use crate::types::NodeBoxes;

pub use guess::{chained_guess, connector_guess, paced_connector_guess};
pub use options::{OcpOptionsBuilder, OcpOptionsError};

/// One minimum-time OCP instance (eq. 19).
#[derive(Debug, Clone, Copy)]
pub struct OcpSpec<'a> {
    /// Vehicle geometry and motion limits.
    pub vehicle: &'a VehicleParams,
    /// Full start state (x, y, theta, v, phi, a, omega), fixed.
    pub start: FullState,
    /// Full goal state, fixed.
    pub goal: FullState,
    /// Corridor boxes, one per node (`n_intervals + 1`): front and rear disk centres must lie in
    /// them (eq. 17). `None`: no obstacle constraints.
    pub boxes: Option<&'a [NodeBoxes]>,
    /// Initial guess, any number of samples (resampled to the nodes); may be infeasible.
    /// Fewer than two samples or zero duration: the built-in [`connector_guess`] is used.
    pub guess: &'a Trajectory,
    /// Number of shooting intervals N (nodes N + 1).
    pub n_intervals: usize,
}

/// Solver options. [`Default`] gives the tuned values; [`OcpOptions::builder`] builds validated
/// ones, and the solvers refuse unusable settings ([`OcpOptions::validate`]).
#[derive(Debug, Clone, PartialEq)]
pub struct OcpOptions {
    /// Maximum number of SQP iterations (accepted or rejected trust-region steps).
    pub max_sqp_iterations: usize,
    /// Feasibility tolerance on dynamics defects (state units) and box violations (m).
    pub tol_feasibility: f64,
    /// Optimality tolerance: predicted merit decrease relative to `max(1, |objective|)`.
    pub tol_optimality: f64,
    /// Weight `w_a` of the integral of a^2 in the objective, s^3/m^2.
    pub weight_a: f64,
    /// Weight `w_omega` of the integral of omega^2 in the objective, s (per rad^2).
    pub weight_omega: f64,
    /// RK4 sub-steps per shooting interval.
    pub rk4_substeps: usize,
    /// Also fix the last interval's control to the goal's (a, omega).
    pub fix_last_interval_control: bool,
    /// Lower bound on t_f, s.
    pub t_f_min_s: f64,
    /// Upper bound on t_f, s.
    pub t_f_max_s: f64,
    /// Initial trust-region radius (scaled infinity norm, see [`sqp`]).
    pub trust_region_initial: f64,
    /// Largest trust-region radius.
    pub trust_region_max: f64,
    /// Smallest trust-region radius before giving up.
    pub trust_region_min: f64,
    /// Initial l1 penalty weight mu (s per unit of violation).
    pub penalty_initial: f64,
    /// Largest l1 penalty weight.
    pub penalty_max: f64,
    /// Proximal regularisation added to the Hessian diagonal (keeps the QP strictly convex).
    pub hessian_proximal: f64,
    /// Absolute deadline; `None` = no deadline.
    pub deadline: Option<Instant>,
    /// Rebuild the clarabel solver every QP instead of updating it in place (for benchmarking).
    pub rebuild_qp_every_iteration: bool,
    /// clarabel's iterative refinement of KKT solves. Off by default: the SQP re-evaluates the
    /// nonlinear constraints after every QP, so QP accuracy beyond the gap tolerance only costs
    /// time (about 40 % of the connector's solve time with it on; same optimum).
    pub qp_iterative_refinement: bool,
    /// clarabel's absolute and relative duality-gap tolerance.
    pub qp_tol_gap: f64,
    /// Use QPs with hard linearised dynamics (no elastic slacks: a smaller KKT system) once the
    /// max constraint violation is at most this; the elastic QP is the fallback whenever a hard
    /// QP is infeasible. 0 = always elastic.
    pub hard_qp_below_violation: f64,
    /// The hard QP form also drops the box slacks (hard linearised corridor rows: the smallest
    /// KKT system); an infeasible hard QP falls back to the elastic form as above.
    pub hard_qp_drops_box_slacks: bool,
    /// clarabel's interior-point iteration cap per QP. A QP that hits it is a failed SQP step
    /// (the trust region shrinks), not an error.
    pub qp_max_iterations: u32,
    /// Convergence on a flat objective: feasible, and the objective changed by at most this
    /// fraction on each of the last [`OcpOptions::flat_steps_to_converge`] accepted steps.
    pub tol_objective_change: f64,
    /// Accepted feasible steps in a row with a flat objective that count as converged.
    pub flat_steps_to_converge: usize,
    /// Rejected or stalled steps in a row at a feasible iterate after which the SQP stops with
    /// that iterate (the model no longer predicts the functions at any radius tried).
    pub max_failed_steps_when_feasible: usize,
    /// The first interval (and, with `fix_last_interval_control`, the last) gets its own step
    /// length instead of the uniform one: their controls are fixed by the boundary states, and
    /// held for a whole uniform step they can make the problem infeasible (see `step_ties` in
    /// [`sqp`]) or, from rest, idle for `t_f / N`. Off in [`OcpOptions::default`] (the bare
    /// connector); on in the planner's defaults (`crate::plan::PlanOptions`) and for the
    /// think's connectors and intended plan. Measurements: `docs/planner/README.md`, "Free
    /// boundary steps".
    pub free_boundary_steps: bool,
    /// Consecutive infeasible iterates at which the elastic QP cannot reduce the linearised
    /// violation (each one raises the penalty tenfold) after which the SQP stops with
    /// [`OcpError::NotConverged`]: a local infeasibility, which a smaller trust region cannot
    /// cure. 0 = stop at the first one.
    pub max_infeasible_stalls: usize,
    /// A second-order correction is tried only when the plain step's ratio of actual to
    /// predicted merit decrease is below this (the step would be rejected: Maratos effect).
    pub soc_below_rho: f64,
    /// Multipliers of elastic rows above this fraction of mu count as saturated (their slack
    /// is active) and do not raise the penalty.
    pub penalty_saturation: f64,
    /// When `2 max |lambda| > mu`, mu becomes this factor times `max |lambda|`.
    pub penalty_growth: f64,
    /// On a rejected step the radius becomes this fraction of the step's scaled norm.
    pub reject_shrink: f64,
    /// Accept steps with a filter (Fletcher-Leyffer: objective and l1 violation as two
    /// criteria) instead of the l1 merit function; the QPs and their penalty are unchanged.
    pub filter_acceptance: bool,
}

impl Default for OcpOptions {
    fn default() -> Self {
        Self {
            max_sqp_iterations: 100,
            tol_feasibility: 1e-6,
            tol_optimality: 1e-6,
            weight_a: 1e-3,
            weight_omega: 1e-3,
            rk4_substeps: 1,
            fix_last_interval_control: false,
            t_f_min_s: 0.05,
            t_f_max_s: 600.0,
            trust_region_initial: 1.0,
            trust_region_max: 100.0,
            trust_region_min: 1e-7,
            penalty_initial: 10.0,
            penalty_max: 1e5,
            hessian_proximal: 1e-6,
            deadline: None,
            rebuild_qp_every_iteration: false,
            qp_iterative_refinement: false,
            qp_tol_gap: 1e-7,
            hard_qp_below_violation: 1.0,
            hard_qp_drops_box_slacks: false,
            qp_max_iterations: 50,
            tol_objective_change: 1e-5,
            flat_steps_to_converge: 2,
            max_failed_steps_when_feasible: 3,
            max_infeasible_stalls: 2,
            free_boundary_steps: false,
            soc_below_rho: 0.1,
            penalty_saturation: 0.99,
            penalty_growth: 4.0,
            reject_shrink: 0.25,
            filter_acceptance: true,
        }
    }
}

/// A solved OCP.
#[derive(Debug, Clone, PartialEq)]
pub struct OcpSolution {
    /// Node samples `t = 0, h, ..., t_f` with all 8 fields; sample k's control acts on
    /// `[t_k, t_{k+1})`, the last sample carries the goal's (a, omega).
    pub trajectory: Trajectory,
    /// Final time, s.
    pub t_f_s: f64,
    /// SQP iterations (linearisations).
    pub sqp_iterations: usize,
    /// QP solves (including re-solves after rejected steps or penalty increases).
    pub qp_solves: usize,
    /// Largest dynamics defect of the transcription at the solution (state units).
    pub max_defect: f64,
    /// Largest box violation at the solution, m (0 without boxes).
    pub max_box_violation_m: f64,
    /// Wall time of the solve, s.
    pub solve_time_s: f64,
    /// True when the optimality test passed; false when the solution is feasible (within
    /// tolerance) but the iteration stopped on the iteration limit or a vanishing trust region.
    pub optimal: bool,
    /// Objective value (t_f plus regularisation), s.
    pub objective: f64,
}

/// Why an OCP could not be solved. No trajectory is ever returned with a violated constraint.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OcpError {
    /// An input is unusable (names the field and the value).
    #[error("invalid OCP input: {what}")]
    InvalidInput {
        /// Which input and why.
        what: String,
    },
    /// A boundary state violates a bound or its box, or the SQP converged to an infeasible
    /// stationary point of the constraint violation.
    #[error("OCP infeasible: {what}")]
    Infeasible {
        /// What is infeasible.
        what: String,
    },
    /// clarabel did not solve a QP.
    #[error("QP failed at SQP iteration {iteration}: {status}")]
    QpFailed {
        /// SQP iteration.
        iteration: usize,
        /// clarabel status or setup error.
        status: String,
    },
    /// The iteration limit or a vanishing trust region stopped the SQP before feasibility.
    #[error(
        "SQP did not converge after {iterations} iterations (constraint violation {violation:.3e})"
    )]
    NotConverged {
        /// Iterations done.
        iterations: usize,
        /// Remaining constraint violation (max norm).
        violation: f64,
    },
    /// The deadline passed before a feasible solution was found.
    #[error("OCP deadline exceeded after {iterations} iterations ({elapsed_s:.4} s)")]
    DeadlineExceeded {
        /// Iterations done.
        iterations: usize,
        /// Time spent, s.
        elapsed_s: f64,
    },
}

/// Solves the minimum-time OCP of eq. 19.
pub fn solve_ocp(spec: &OcpSpec, opts: &OcpOptions) -> Result<OcpSolution, OcpError> {
    sqp::solve(spec, opts)
}

/// Eq. 20: full state fixed at both ends, no obstacles, minimum time. Builds its own guess
/// ([`connector_guess`]); if the SQP stops without converging before using up
/// [`OcpOptions::max_sqp_iterations`], the remaining iterations go to a retry from a slower,
/// gentler guess ([`paced_connector_guess`] at pace 0.5, then 0.25). The cap bounds the
/// iterations of all attempts together, so a connector that does not converge fails after at
/// most that many iterations. The returned counts cover all attempts.
pub fn solve_connector(
    vehicle: &VehicleParams,
    start: FullState,
    goal: FullState,
    n_intervals: usize,
    opts: &OcpOptions,
) -> Result<OcpSolution, OcpError> {
    /// A retry with fewer iterations left than this cannot converge: fail instead.
    const MIN_RETRY_ITERATIONS: usize = 5;
    let t0 = Instant::now();
    let (mut its, mut qps) = (0, 0);
    let mut last_err = None;
    for pace in [1.0, 0.5, 0.25] {
        let left = opts.max_sqp_iterations.saturating_sub(its);
        if last_err.is_some() && left < MIN_RETRY_ITERATIONS {
            break;
        }
        let attempt_opts = OcpOptions {
            max_sqp_iterations: left,
            ..opts.clone()
        };
        let guess = paced_connector_guess(vehicle, &start, &goal, n_intervals.max(1), pace);
        let spec = OcpSpec {
            vehicle,
            start,
            goal,
            boxes: None,
            guess: &guess,
            n_intervals,
        };
        match sqp::solve_counted(&spec, &attempt_opts) {
            Ok(mut sol) => {
                sol.sqp_iterations += its;
                sol.qp_solves += qps;
                sol.solve_time_s = t0.elapsed().as_secs_f64();
                return Ok(sol);
            }
            Err((e @ OcpError::NotConverged { .. }, i, q)) => {
                its += i;
                qps += q;
                last_err = Some(e);
            }
            Err((e, _, _)) => return Err(e),
        }
    }
    Err(match last_err {
        Some(OcpError::NotConverged { violation, .. }) => OcpError::NotConverged {
            iterations: its,
            violation,
        },
        Some(e) => e,
        None => OcpError::InvalidInput {
            what: "no connector attempt ran".into(),
        },
    })
}
