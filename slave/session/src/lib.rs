//! The slave's session core (pure: no IPC, recording file, CLI or plotting; the think runs behind
//! the [`think_port::ThinkPort`] seam): the fully wired slave step, operator command -> HIR
//! decoding -> (on an intention change) the temporary goal of eq. 18 and a think job ->
//! adoption of the spliced trajectory -> tracking of the current trajectory at the operator's
//! speed -> limited RK4 vehicle step -> recorded state.
//!
//! - this module: [`Session`], its error and counters, one method per phase of the step.
//! - [`params`]: the session parameters; every number of the policies below is a documented
//!   field there.
//! - [`think_port`]: the think port with its lockstep ([`think_port::SimThink`]) and deployed
//!   ([`think_port::WorkerThink`]) implementations, the product planner.
//! - [`control_loop`]: the direct-drive per-cycle step `SlaveCore` (no planner in the loop).
//! - [`setup`]: one of the paper's cases as session parameters, run configuration and recording
//!   metadata (lockstep and deployed).
//!
//! [`Session::step`] is a step function over plain data with an injected time (`now_ns`, the
//! only clock the core reads: job deadlines are on it too); the think worker sits behind the
//! port, so the same step runs in the `slave` process and in the lockstep simulation (where a
//! seed gives bit-identical output).
//!
//! Phases of one step, in order: [`Session::receive_command`], [`Session::perceive`] (the
//! reveal at t0), [`Session::plan_initial`], [`Session::collect_think_results`] (adoption,
//! retries, deferred intentions), [`Session::decode_intention`] (HIR and the intention's job),
//! [`Session::blocked_fallback`] (the operator timeout), [`Session::correct_arrival`] (the final
//! pose), [`Session::control`] (tracking and the vehicle step).
//!
//! Decisions (documented here because the paper leaves them open):
//! - **Perception stand-in**: obstacles listed in `revealed_at_t0` are unknown to the slave until
//!   `t0_s`; the initial plan ignores them; from `t0_s` on every plan and splice avoids them.
//!   Middle goals (case 3) are likewise announced at `t0_s`; every later think leads through
//!   the ones not passed yet (passed in order, within `middle_goal_pass_radius_m`), so a splice
//!   after a middle goal never drives back to it.
//! - **HIR input**: the raw force goes to the decoder, whose feature pipeline
//!   (`hir::features`, the one `slave hir train|decode` use) applies the deadband to the raw
//!   force and makes the observation; a released stick clears the committed intention.
//! - **Which changes replan**: a committed intention whose sector angle is at least
//!   `min_sector_angle_rad` off straight ahead, while a trajectory is being tracked. Pushing
//!   straight ahead never replans.
//! - **Newest intention wins, without starving**: a change that arrives while a job is
//!   outstanding supersedes it (a new job; the older one's result is discarded) when its
//!   temporary goal lies more than `supersede_distance_m` from the outstanding job's; closer
//!   changes are merged (the outstanding job stands, a retry uses the newest goal). After
//!   `max_supersedes` supersedes in a row a further distant change is deferred and submitted
//!   when the outstanding job finishes. So a burst of changes ends in an adopted splice at
//!   most `(max_supersedes + 1)` think times after its first change (plus one deferred job for
//!   its last goal). Every change records what was done with it (`IntentionAction`).
//! - **A change taken back is withdrawn**: when the committed intention returns to the one
//!   before, straight ahead, within `withdraw_within_s` (0.5 s) while the change's splice job
//!   is outstanding, the job is withdrawn (`IntentionAction::Withdrawn`; its result is
//!   discarded): a flick of the hand is not an intention (the paper leaves an intention's
//!   persistence open). When the splice was already adopted and the vehicle has not reached
//!   its first junction, the trajectory it replaced is restored (`IntentionAction::Undone`,
//!   adopted as `AdoptionReason::TakenBack`): up to that junction the two are one trajectory,
//!   so the tracker's progress stays valid.
//! - **Eq. 18**: `X_temp = X_prev + dt k_f R(theta) F` (`splice::temp_goal`, with its fallback
//!   inside free space): `F` the raw force `(f1, f2)` of the command whose decoding committed
//!   the change, rotated into the world frame by the heading of `X_prev`
//!   (`IntentParams::direction`; the sector centre is the option); `X_prev` the node the
//!   intended plan starts from (`IntentParams::x_prev`; the pose predicted `dt` ahead is the
//!   option); `dt` the measured round trip (the step's `measured_rtt_ns`, else twice the
//!   newest command's age, else the configured `intent_dt_s`; at least `min_intent_dt_s`; one
//!   way is the option `IntentParams::dt_rule`); `k_f = intent_gain_mps_per_n` (from
//!   `gains.k_f_temp_goal_mps_per_n`, default `params::IntentParams::default_k_f`). A goal closer to the plan's start node than its braking distance
//!   plus 1 m is pushed by the intended plan (our safety rule, `splice::intended::reachable_via`);
//!   `/hir/change` records eq. 18's reach, the push reach and `eq18_pushed`, and
//!   `SessionStats::temp_goal_pushes` counts the overrides.
//! - **Stale commands**: the vehicle brakes to a stop at a_max and the trajectory clock stops.
//! - **Arrival**: a trajectory played to its end with the vehicle standing outside the arrival
//!   tolerance of its final pose (`params::ArrivalPolicy`: 0.25 m, 0.1 rad, half the goal
//!   verdict's) gets a correction: a fresh plan from the standing vehicle to the goal
//!   (`goal_correction`, at most `max_corrections` per session), driven at the operator's
//!   speed like any trajectory. The minimum-time plan may end on a full-lock arc, where the
//!   steering has no authority left to correct an outward drift, and a standing car cannot
//!   remove a lateral offset by feedback.
//! - **Blocked trajectory** (safety): whenever an obstacle is revealed or a trajectory adopted,
//!   the rest of the current trajectory is checked against the known obstacles
//!   ([`tracking::StopPlan`]). If it is blocked, the speed reference along it is capped by
//!   a braking curve that ends at rest before the first contact, the reference never passes
//!   that stop, and a `stop_before_obstacle` fault records it. The cap holds until a
//!   collision-free trajectory is adopted (`trajectory_unblocked`).
//! - **Case 2: the operator decides**: while blocked, an intention change gives the splice
//!   through its temporary goal (`operator_splice`). Only a change decoded after the block
//!   (the reveal) counts: one committed before it was decided without the obstacle. The
//!   session plans around the obstacle itself (`fallback_splice`; once standing at the stop,
//!   a fresh plan from rest, `restart`) only when no operator job is outstanding and no
//!   operator splice was adopted within the operator timeout after the block: the measured
//!   round trip plus `reaction_allowance_s` (default 1 s). The round trip is an input of the
//!   step (`measured_rtt_ns`, e.g. from the link statistics across hosts); without it the
//!   session uses twice the newest command's age (one host, one clock: the age is the one-way
//!   delay). An `operator_timeout` fault records the fallback and the round trip used.
//! - **Think deadline** (real mode): the first junction of a splice lies `t_think` of plan time
//!   after t0; the vehicle covers at most one second of plan time per second, so the deadline is
//!   `t_think - margin` after the submit on the session's clock (longer while the playback runs
//!   below full rate, at most `max_deadline_s`); the worker converts it to its wall clock. A
//!   splice that failed, overran its deadline, or whose junction the vehicle passed, is
//!   re-requested from the vehicle's new state through the newest temporary goal with
//!   `t_think` grown (up to `max_budget_s`, at most `max_retries` times per intention change).

pub mod control_loop;
pub mod params;
pub mod setup;
pub mod think_port;

use std::sync::Arc;

use hir::{DecoderOptions, GaussianHmm, HirError, IntentionChange, OnlineDecoder};
use shared::messages::{
    planner_status, vehicle_fault, OperatorCommand, VehicleState, INTENTION_NONE,
};
use shared::record::{
    AdoptionReason, FaultCode, FaultRec, IntentionAction, IntentionChangeRec, IntentionRec,
    OperatorCommandRec, Record, RecordSink, RevealRec, ThinkJobRec, ThinkResultRec, TrajectoryRec,
    VehicleStateRec,
};
use shared::scenario::{Obstacle, Pose};
use shared::state::FullState;
use splice::intended::{node_at_or_after, push_reach_m, IntendedStart};
use splice::temp_goal::{temporary_goal, TempGoalInput};
use splice::think::{decide_adoption, Adoption, Job};
use tracking::{track_step_capped, StopPlan, TrackerState};
use vehicle_model::bicycle::BicycleState;
use vehicle_model::trajectory::Trajectory;
use vehicle_model::vehicle_sim::{brake, step as vehicle_step};

use crate::params::{SessionParams, XPrevRule};
use crate::think_port::{ThinkPort, ThinkProduct};
use splice::error::error_chain;

/// Wall time, s, the tracker needs to cover `plan_s` of plan time when its playback rate is
/// `sigma` now and rises at most `rate_per_s` per second up to 1 (the soonest the vehicle can
/// reach a point `plan_s` ahead on its trajectory).
pub fn time_to_cover_s(plan_s: f64, sigma: f64, rate_per_s: f64) -> f64 {
    let d = plan_s.max(0.0);
    let s0 = if sigma.is_finite() {
        sigma.clamp(0.0, 1.0)
    } else {
        1.0
    };
    if !(rate_per_s.is_finite() && rate_per_s > 0.0) {
        return if s0 > 0.0 { d / s0 } else { f64::INFINITY };
    }
    let t1 = (1.0 - s0) / rate_per_s;
    let p1 = s0 * t1 + 0.5 * rate_per_s * t1 * t1;
    if d <= p1 {
        (-s0 + (s0 * s0 + 2.0 * rate_per_s * d).sqrt()) / rate_per_s
    } else {
        t1 + (d - p1)
    }
}

/// How far the standing vehicle `x` is from the final pose `end` of its trajectory, `(position
/// m, heading rad)`, when it is outside the arrival tolerance of `policy`; `None` inside it.
///
/// ```
/// use session::arrival_error;
/// use session::params::ArrivalPolicy;
/// use shared::state::FullState;
/// use vehicle_model::bicycle::BicycleState;
///
/// let end = FullState { x_m: 10.0, theta_rad: 0.4, ..Default::default() };
/// let p = ArrivalPolicy::default();
/// let near = BicycleState { x_m: 10.1, theta_rad: 0.45, ..Default::default() };
/// assert_eq!(arrival_error(&near, &end, &p), None);
/// let beside = BicycleState { x_m: 10.0, y_m: 0.4, theta_rad: 0.4, ..Default::default() };
/// let (off_m, off_rad) = arrival_error(&beside, &end, &p).unwrap();
/// assert!((off_m - 0.4).abs() < 1e-12 && off_rad.abs() < 1e-12);
/// ```
pub fn arrival_error(
    x: &BicycleState,
    end: &FullState,
    policy: &params::ArrivalPolicy,
) -> Option<(f64, f64)> {
    let off_m = (x.x_m - end.x_m).hypot(x.y_m - end.y_m);
    let off_rad = shared::angle::wrap_to_pi(x.theta_rad - end.theta_rad).abs();
    let inside = off_m <= policy.position_tolerance_m && off_rad <= policy.heading_tolerance_rad;
    // NaN compares false: a non-finite state is never "inside" (nor corrected: the planner
    // refuses it with a typed error).
    (!inside && off_m.is_finite() && off_rad.is_finite()).then_some((off_m, off_rad))
}

/// Why a session cannot start.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// The intention decoder refused the model or its options.
    #[error("cannot start the intention decoder")]
    Decoder(#[from] HirError),
    /// A session parameter is out of range.
    #[error("session parameter {field} = {value}: {reason}")]
    InvalidParams {
        /// Parameter name.
        field: &'static str,
        /// Offered value.
        value: String,
        /// What is wrong.
        reason: &'static str,
    },
    /// The model's states lie inside its own feature pipeline's deadband: they describe a
    /// released stick, and no push the pipeline observes could ever be decoded by them.
    #[error(
        "the HMM model's mean force magnitude {model_magnitude_n:.3} N is below the decoder's \
         deadband {deadband_n:.3} N: no push could ever be decoded"
    )]
    ModelBelowDeadband {
        /// Mean |mu| of the model's states, N.
        model_magnitude_n: f64,
        /// The deadband of the model's feature pipeline, N.
        deadband_n: f64,
    },
}

/// Counters of a session.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct SessionStats {
    /// Steps run.
    pub cycles: u64,
    /// Commands received.
    pub commands: u64,
    /// Commands rejected (non-finite).
    pub rejected_commands: u64,
    /// Steps braking or holding for lack of a fresh command.
    pub stale_cycles: u64,
    /// Times the link went stale after commands had arrived (each starts a brake to stop).
    pub stops_for_stale_link: u64,
    /// Path length driven, m.
    pub distance_m: f64,
    /// Intention changes detected.
    pub intention_changes: u64,
    /// Committed intentions cleared by a release of the stick.
    pub intention_releases: u64,
    /// Intention changes that superseded an outstanding job.
    pub superseded_jobs: u64,
    /// Intention changes merged into an outstanding job.
    pub merged_changes: u64,
    /// Intention changes whose temporary goal lay beyond the final goal (no replan).
    pub beyond_goal_changes: u64,
    /// Middle goals passed so far, in order (`IntentParams::middle_goal_pass_radius_m`).
    pub middle_goals_passed: u64,
    /// Intention changes deferred until the outstanding job finished.
    pub deferred_changes: u64,
    /// Operator splice jobs withdrawn because their change was taken back
    /// (`IntentParams::withdraw_within_s`).
    pub withdrawn_jobs: u64,
    /// Adopted operator splices undone because their change was taken back before their first
    /// junction (`AdoptionReason::TakenBack`).
    pub undone_splices: u64,
    /// Intention changes whose eq. 18 reach was capped at the next middle goal
    /// (`IntentParams::reach_to_next_middle_goal`).
    pub reach_capped_changes: u64,
    /// Think jobs submitted.
    pub think_jobs: u64,
    /// Trajectories adopted (initial included).
    pub adoptions: u64,
    /// Think results not adopted.
    pub think_rejections: u64,
    /// Times the current trajectory was found blocked (the stop cap engaged).
    pub blocked_events: u64,
    /// Control steps driven under the stop cap.
    pub blocked_cycles: u64,
    /// Times no usable intention arrived within the operator timeout while blocked.
    pub operator_timeouts: u64,
    /// Fresh plans from the standing vehicle adopted while blocked.
    pub restarts: u64,
    /// Splice re-requests after an overrun or a passed junction.
    pub think_retries: u64,
    /// Temporary goals of eq. 18 closer than the push reach (the push rule overrides eq. 18).
    pub temp_goal_pushes: u64,
    /// Corrections of the arrival requested (the vehicle finished its trajectory outside the
    /// arrival tolerance, `params::ArrivalPolicy`).
    pub goal_correction_requests: u64,
    /// Corrections of the arrival adopted.
    pub goal_corrections: u64,
}

/// Eq. 18's numbers for one intention change (recorded in `/hir/change`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Eq18Numbers {
    /// `dt k_f |F|`, m.
    reach_m: f64,
    /// Braking distance at the plan's start node plus the push margin, m.
    push_reach_m: f64,
    /// The goal lies closer than `push_reach_m` to the plan's start node.
    pushed: bool,
    /// The distance to the next middle goal the reach was capped to, m (0: not capped).
    capped_to_m: f64,
}

/// The job the session waits for.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Outstanding {
    version: u64,
    origin: AdoptionReason,
    /// The temporary goal it passes through (operator splices).
    temp: Option<Pose>,
}

/// The slave session (see the module doc).
pub struct Session {
    p: SessionParams,
    start_ns: u64,
    state: BicycleState,
    traj: Option<Arc<Trajectory>>,
    traj_version: u32,
    tracker: TrackerState,
    decoder: OnlineDecoder,
    last_command: Option<OperatorCommand>,
    last_command_age_ns: Option<u64>,
    /// The round trip the caller measured at the latest step (`Session::step`).
    measured_rtt_ns: Option<u64>,
    /// Eq. 18's numbers for the intention change being handled (for `/hir/change`).
    last_eq18: Option<Eq18Numbers>,
    stale: bool,
    known: Vec<bool>,
    middle_goals_known: bool,
    /// Middle goals passed, in order: splices lead through `middle_goals[passed..]` only.
    middle_goals_passed: usize,
    revealed: bool,
    next_version: u64,
    outstanding: Option<Outstanding>,
    intention: Option<usize>,
    seq: u64,
    stats: SessionStats,
    blocked: Option<StopPlan>,
    blocked_since_ns: Option<u64>,
    operator_timed_out: bool,
    last_blocked_request_ns: Option<u64>,
    think_budget_s: f64,
    last_temp: Option<Pose>,
    retries: u32,
    supersedes_in_row: u32,
    deferred: Option<Pose>,
    /// The change that submitted the outstanding operator splice (or superseded the one
    /// before): a quick return to its `from` withdraws the job.
    submitted_change: Option<SubmittedChange>,
    /// The job withdrawn last (its result is discarded when it arrives).
    withdrawn_version: Option<u64>,
    /// The latest adopted operator splice while it can still be undone: a quick return to its
    /// change's `from` before its first junction restores the trajectory it replaced.
    undoable: Option<UndoableSplice>,
    /// When the latest arrival correction was requested.
    last_correction_request_ns: Option<u64>,
}

/// An adopted operator splice and what it replaced.
#[derive(Debug, Clone)]
struct UndoableSplice {
    /// The trajectory before the splice (identical to it up to `first_junction_s`).
    replaced: Arc<Trajectory>,
    /// The splice's first junction, plan time, s.
    first_junction_s: f64,
    /// The intention change behind the splice.
    change: SubmittedChange,
}

/// The intention change behind the outstanding operator splice job.
#[derive(Debug, Clone, Copy)]
struct SubmittedChange {
    t_s: f64,
    from: Option<usize>,
    to: usize,
}

impl SubmittedChange {
    fn of(t_s: f64, ch: &IntentionChange) -> Self {
        Self {
            t_s,
            from: ch.from,
            to: ch.to,
        }
    }
}

impl Session {
    /// What the online adaptation of the intention model has done (`None`: adaptation off,
    /// `SessionParams::intent.adaptation`).
    pub fn intention_adaptation(&self) -> Option<hir::AdaptStats> {
        self.decoder.adaptation_stats()
    }

    /// A session at `start_ns` with the HMM `model` (decoder options default, online adaptation
    /// as `p.intent.adaptation` says). Checks the parameters and the model first.
    pub fn new(p: SessionParams, model: &GaussianHmm, start_ns: u64) -> Result<Self, SessionError> {
        p.validate()?;
        let decoder = OnlineDecoder::new(
            model,
            DecoderOptions {
                adaptation: p.intent.adaptation,
                ..DecoderOptions::default()
            },
        )?;
        let states = model.states();
        let model_magnitude_n = if states.is_empty() {
            0.0
        } else {
            states
                .iter()
                .map(|s| {
                    let m = s.emission.mean_n();
                    m[0].hypot(m[1])
                })
                .sum::<f64>()
                / states.len() as f64
        };
        let deadband_n = model.features().deadband_n;
        if !(model_magnitude_n.is_finite() && model_magnitude_n >= deadband_n) {
            return Err(SessionError::ModelBelowDeadband {
                model_magnitude_n,
                deadband_n,
            });
        }
        let mut known = vec![true; p.obstacles.len()];
        for &i in &p.revealed_at_t0 {
            if let Some(k) = known.get_mut(i) {
                *k = false;
            }
        }
        let state = BicycleState {
            x_m: p.start.x,
            y_m: p.start.y,
            theta_rad: shared::angle::wrap_to_pi(p.start.theta),
            v_mps: 0.0,
            phi_rad: 0.0,
        };
        let think_budget_s = p.sampling.t_think_s;
        Ok(Self {
            p,
            start_ns,
            state,
            traj: None,
            traj_version: 0,
            tracker: TrackerState::default(),
            decoder,
            last_command: None,
            last_command_age_ns: None,
            measured_rtt_ns: None,
            last_eq18: None,
            stale: false,
            known,
            middle_goals_known: false,
            middle_goals_passed: 0,
            revealed: false,
            next_version: 1,
            outstanding: None,
            intention: None,
            seq: 0,
            stats: SessionStats::default(),
            blocked: None,
            blocked_since_ns: None,
            operator_timed_out: false,
            last_blocked_request_ns: None,
            think_budget_s,
            last_temp: None,
            retries: 0,
            supersedes_in_row: 0,
            deferred: None,
            submitted_change: None,
            withdrawn_version: None,
            undoable: None,
            last_correction_request_ns: None,
        })
    }

    /// The vehicle state.
    pub fn state(&self) -> &BicycleState {
        &self.state
    }

    /// The tracker's reference time on the current trajectory, s.
    pub fn tau_s(&self) -> f64 {
        self.tracker.tau_s
    }

    /// Counters.
    pub fn stats(&self) -> SessionStats {
        SessionStats {
            middle_goals_passed: self.middle_goals_passed as u64,
            ..self.stats
        }
    }

    /// True while braking for a stale link (commands had arrived, none is fresh).
    pub fn is_stale(&self) -> bool {
        self.stale
    }

    /// The trajectory being tracked.
    pub fn trajectory(&self) -> Option<&Trajectory> {
        self.traj.as_deref()
    }

    /// The committed intention (sector index), if any.
    pub fn intention(&self) -> Option<usize> {
        self.intention
    }

    /// The obstacles the slave knows now.
    pub fn known_obstacles(&self) -> Vec<Obstacle> {
        self.p
            .obstacles
            .iter()
            .zip(&self.known)
            .filter(|(_, k)| **k)
            .map(|(o, _)| o.clone())
            .collect()
    }

    fn t_s(&self, now_ns: u64) -> f64 {
        now_ns.saturating_sub(self.start_ns) as f64 * 1e-9
    }

    /// The stop plan while the current trajectory is blocked.
    pub fn blocked(&self) -> Option<&StopPlan> {
        self.blocked.as_ref()
    }

    /// The think budget of the next splice (plan time from t0 to the first junction), s.
    pub fn think_budget_s(&self) -> f64 {
        self.think_budget_s
    }

    /// The round trip the operator timeout uses, ns: `measured_rtt_ns` when the caller has a
    /// measurement, else twice the newest command's age (one host, one clock), else the
    /// configured round trip of eq. 18.
    pub fn round_trip_ns(&self, measured_rtt_ns: Option<u64>) -> u64 {
        measured_rtt_ns
            .or(self.last_command_age_ns.map(|a| a.saturating_mul(2)))
            .unwrap_or((self.p.intent.intent_dt_s.max(0.0) * 1e9) as u64)
    }

    /// The operator timeout, ns: the round trip plus the reaction allowance.
    pub fn operator_timeout_ns(&self, measured_rtt_ns: Option<u64>) -> u64 {
        self.round_trip_ns(measured_rtt_ns)
            .saturating_add((self.p.blocked.reaction_allowance_s * 1e9) as u64)
    }

    /// Deadline of a splice with budget `budget_s` submitted at `now_ns`, on the session's
    /// clock: the earliest junction is `budget_s` of plan time ahead; the deadline is the
    /// soonest the vehicle can get there ([`time_to_cover_s`] from the current playback rate)
    /// minus the margin, at most `max_deadline_s` after the submit.
    fn deadline_ns(&self, now_ns: u64, budget_s: f64) -> Option<u64> {
        self.p.think.deadline_margin_s.map(|margin| {
            let t = time_to_cover_s(
                budget_s,
                self.tracker.sigma,
                self.p.tracker.sigma_rate_per_s,
            );
            let after_s = (t - margin.max(0.0)).clamp(0.0, self.p.think.max_deadline_s);
            now_ns.saturating_add((after_s * 1e9) as u64)
        })
    }

    /// Commands older than `ns` are stale from the next step on (the two-host policy: the slave
    /// shell sets it from the measured one-way delay, see `shared::link_stats::StalenessPolicy`).
    pub fn set_command_timeout_ns(&mut self, ns: u64) {
        self.p.command_timeout_ns = ns;
    }

    /// One control step at `now_ns` with the command delivered since the last step.
    /// `measured_rtt_ns` is the link's measured round trip when the caller has one (the link
    /// statistics across hosts), `None` to use twice the command age (one host).
    pub fn step(
        &mut self,
        now_ns: u64,
        newest_command: Option<&OperatorCommand>,
        measured_rtt_ns: Option<u64>,
        think: &mut dyn ThinkPort,
        sink: &mut dyn RecordSink,
    ) -> VehicleState {
        let t_s = self.t_s(now_ns);
        let mut faults = 0u32;
        self.stats.cycles += 1;
        self.measured_rtt_ns = measured_rtt_ns;
        let fresh_arrival = self.receive_command(now_ns, t_s, newest_command, &mut faults, sink);
        self.perceive(now_ns, t_s, sink);
        self.pass_middle_goals();
        self.plan_initial(now_ns, think, sink);
        self.collect_think_results(now_ns, t_s, think, sink);
        if let Some(c) = fresh_arrival {
            self.decode_intention(now_ns, t_s, &c, think, sink);
        }
        self.blocked_fallback(now_ns, t_s, measured_rtt_ns, think, sink);
        self.correct_arrival(now_ns, t_s, think, sink);
        self.control(now_ns, t_s, faults, sink)
    }

    /// Phase 1: takes the delivered command (rejecting non-finite ones); returns it when it is
    /// a fresh arrival for the decoder.
    fn receive_command(
        &mut self,
        now_ns: u64,
        t_s: f64,
        newest_command: Option<&OperatorCommand>,
        faults: &mut u32,
        sink: &mut dyn RecordSink,
    ) -> Option<OperatorCommand> {
        let c = newest_command?;
        self.stats.commands += 1;
        if !c.is_finite() {
            self.stats.rejected_commands += 1;
            *faults |= vehicle_fault::COMMAND_REJECTED;
            Self::fault(
                sink,
                now_ns,
                t_s,
                FaultCode::CommandRejected,
                format!("non-finite command seq {}", c.seq),
            );
            return None;
        }
        if self.last_command.is_some_and(|l| c.stamp_ns < l.stamp_ns) {
            return None;
        }
        self.last_command = Some(*c);
        let age_ns = now_ns.saturating_sub(c.stamp_ns);
        self.last_command_age_ns = Some(age_ns);
        sink.record(
            now_ns,
            Record::Operator(OperatorCommandRec {
                t_s,
                seq: c.seq,
                f1_n: c.f1_n,
                f2_n: c.f2_n,
                v_ref_mps: c.speed_ref_mps,
                age_ms: age_ns as f64 * 1e-6,
            }),
        );
        Some(*c)
    }

    /// Phase 2b: counts the next middle goal passed once the vehicle comes within the pass
    /// radius of it (in order, one per step at most).
    fn pass_middle_goals(&mut self) {
        if !self.middle_goals_known {
            return;
        }
        if let Some(g) = self.p.middle_goals.get(self.middle_goals_passed) {
            let d = (g.x - self.state.x_m).hypot(g.y - self.state.y_m);
            if d <= self.p.intent.middle_goal_pass_radius_m {
                self.middle_goals_passed += 1;
            }
        }
    }

    /// The announced middle goals not passed yet, in order (empty before they are announced).
    fn middle_goals_ahead(&self) -> &[Pose] {
        if self.middle_goals_known {
            self.p
                .middle_goals
                .get(self.middle_goals_passed..)
                .unwrap_or_default()
        } else {
            &[]
        }
    }

    /// Phase 2: the perception stand-in and the announced middle goals at t0.
    fn perceive(&mut self, now_ns: u64, t_s: f64, sink: &mut dyn RecordSink) {
        if self.revealed || !self.p.t0_s.is_some_and(|t0| t_s >= t0) {
            return;
        }
        self.revealed = true;
        self.middle_goals_known = !self.p.middle_goals.is_empty();
        for &i in &self.p.revealed_at_t0 {
            if let Some(k) = self.known.get_mut(i) {
                *k = true;
                sink.record(
                    now_ns,
                    Record::Reveal(RevealRec {
                        t_s,
                        obstacle_index: i,
                    }),
                );
            }
        }
        self.check_blocked(now_ns, t_s, sink);
    }

    /// Phase 3: the initial plan, once.
    fn plan_initial(&mut self, now_ns: u64, think: &mut dyn ThinkPort, sink: &mut dyn RecordSink) {
        if self.traj.is_none() && self.outstanding.is_none() && self.next_version == 1 {
            let job = self.plan_from_rest_job(0.0, 0.0, None);
            self.submit(now_ns, job, AdoptionReason::Initial, None, think, sink);
        }
    }

    /// Phase 4: finished thinks: adoption, retries, the deferred intention.
    fn collect_think_results(
        &mut self,
        now_ns: u64,
        t_s: f64,
        think: &mut dyn ThinkPort,
        sink: &mut dyn RecordSink,
    ) {
        let mut retry: Option<(Outstanding, f64)> = None;
        let mut adopted_any = false;
        while let Some(done) = think.poll(now_ns) {
            let latest = think.latest_version();
            let info = self.outstanding.filter(|o| o.version == done.version);
            if info.is_some() {
                self.outstanding = None;
            }
            let mut rec = ThinkResultRec {
                t_s,
                job_id: done.version as u32,
                ok: done.result.is_ok(),
                adopted: false,
                think_ms: done.think_ms,
                t_f_s: 0.0,
                message: String::new(),
            };
            // The adopted trajectory, why, and a splice's first junction (for the undo of a
            // taken-back change).
            let adopted = match (info, done.result) {
                (None, Ok(_)) if self.withdrawn_version == Some(done.version) => {
                    rec.message = "withdrawn: its intention change was taken back".into();
                    None
                }
                (None, Ok(_)) => {
                    rec.message = format!("superseded by job {latest}");
                    None
                }
                (None, Err(e)) => {
                    rec.message = error_chain(&e);
                    None
                }
                (Some(job), Ok(ThinkProduct::Initial(traj))) => {
                    rec.t_f_s = traj.duration_s();
                    self.adopt_plan_from_rest(job, traj, &mut rec)
                        .map(|(traj, reason)| (traj, reason, None))
                }
                (Some(job), Ok(ThinkProduct::Splice(out))) => {
                    let integ = out.selection.integrated.trajectory.clone();
                    rec.t_f_s = integ.duration_s();
                    match decide_adoption(
                        done.version,
                        latest,
                        out.first_junction_s(),
                        self.tracker.tau_s,
                    ) {
                        Adoption::Adopt => Some((integ, job.origin, Some(out.first_junction_s()))),
                        other => {
                            if matches!(other, Adoption::DiscardJunctionBehind { .. }) {
                                retry = Some((job, done.think_ms));
                            }
                            rec.message = format!("{other:?}");
                            None
                        }
                    }
                }
                (Some(job), Err(e)) => {
                    // A failed or overrun splice (not a plan from rest) is re-requested later,
                    // with the junctions further ahead.
                    if job.origin.is_splice() {
                        retry = Some((job, done.think_ms));
                    }
                    rec.message = error_chain(&e);
                    None
                }
            };
            if let Some((traj, reason, junction_s)) = adopted {
                adopted_any = true;
                rec.adopted = true;
                self.remember_undoable(reason, junction_s);
                self.adopt(now_ns, t_s, traj, reason, sink);
            } else {
                self.stats.think_rejections += 1;
            }
            sink.record(now_ns, Record::ThinkResult(Box::new(rec)));
        }
        if adopted_any {
            self.check_blocked(now_ns, t_s, sink);
        }
        if self.outstanding.is_some() {
            return;
        }
        // The newest intention first: a deferred one replaces any retry.
        if let Some(temp) = self.deferred.take() {
            self.supersedes_in_row = 0;
            self.retries = 0;
            self.request_splice(
                now_ns,
                Some(temp),
                AdoptionReason::OperatorSplice,
                think,
                sink,
            );
            return;
        }
        if let Some((job, think_ms)) = retry {
            self.retry(now_ns, t_s, job, think_ms, think, sink);
        }
    }

    /// A plan from rest that came back: the initial plan, or a restart while blocked (adopted
    /// only while the vehicle still stands where the plan starts).
    fn adopt_plan_from_rest(
        &self,
        job: Outstanding,
        traj: Trajectory,
        rec: &mut ThinkResultRec,
    ) -> Option<(Trajectory, AdoptionReason)> {
        match job.origin {
            AdoptionReason::Initial if self.traj.is_none() => Some((traj, AdoptionReason::Initial)),
            origin @ (AdoptionReason::Restart | AdoptionReason::GoalCorrection) => {
                let from = traj
                    .samples
                    .first()
                    .map_or([f64::NAN; 2], |f| [f.state.x_m, f.state.y_m]);
                let moved = (from[0] - self.state.x_m).hypot(from[1] - self.state.y_m);
                let b = &self.p.blocked;
                // A restart replaces a blocked trajectory; a correction a finished, free one.
                let applies = match origin {
                    AdoptionReason::Restart => self.blocked.is_some(),
                    _ => self.blocked.is_none(),
                };
                if applies
                    && self.state.v_mps.abs() < b.restart_max_speed_mps
                    && moved < b.restart_max_offset_m
                {
                    Some((traj, origin))
                } else {
                    rec.message = format!(
                        "{origin} plan dropped: blocked {}, speed {:.3} m/s, {moved:.3} m from its start",
                        self.blocked.is_some(),
                        self.state.v_mps
                    );
                    None
                }
            }
            other => {
                rec.message = format!("plan from rest arrived for a {other} job");
                None
            }
        }
    }

    /// Switches to an adopted trajectory.
    fn adopt(
        &mut self,
        now_ns: u64,
        t_s: f64,
        traj: Trajectory,
        reason: AdoptionReason,
        sink: &mut dyn RecordSink,
    ) {
        match reason {
            AdoptionReason::Restart | AdoptionReason::GoalCorrection => {
                self.traj_version += 1;
                if reason == AdoptionReason::Restart {
                    self.stats.restarts += 1;
                } else {
                    self.stats.goal_corrections += 1;
                }
                self.tracker = TrackerState::default();
            }
            AdoptionReason::Initial => {
                self.traj_version = 0;
                self.tracker = TrackerState::default();
                // The planner may have moved a colliding start pose to the nearest free one
                // (see scenarios/paper.toml): place the resting vehicle there.
                if let Some(first) = traj.samples.first() {
                    let moved =
                        (first.state.x_m - self.state.x_m).hypot(first.state.y_m - self.state.y_m);
                    if self.state.v_mps == 0.0 && moved > 1e-9 {
                        Self::fault(
                            sink,
                            now_ns,
                            t_s,
                            FaultCode::StartMoved,
                            format!("vehicle placed at the planner's collision-free start, {moved:.3} m from the requested one"),
                        );
                        self.state.x_m = first.state.x_m;
                        self.state.y_m = first.state.y_m;
                        self.state.theta_rad = first.state.theta_rad;
                    }
                }
            }
            AdoptionReason::OperatorSplice
            | AdoptionReason::FallbackSplice
            | AdoptionReason::TakenBack => {
                self.traj_version += 1;
            }
        }
        if reason == AdoptionReason::OperatorSplice {
            self.supersedes_in_row = 0;
            self.submitted_change = None;
        }
        self.stats.adoptions += 1;
        sink.record(
            now_ns,
            Record::Trajectory(Box::new(TrajectoryRec {
                t_s,
                version: self.traj_version,
                reason,
                tau_at_adoption_s: self.tracker.tau_s,
                samples: traj.samples.clone(),
            })),
        );
        self.traj = Some(Arc::new(traj));
    }

    /// Too slow for the junction, or failed after `think_ms`: grows the budget and re-requests
    /// from the new state (through the newest temporary goal for an operator splice).
    fn retry(
        &mut self,
        now_ns: u64,
        t_s: f64,
        job: Outstanding,
        think_ms: f64,
        think: &mut dyn ThinkPort,
        sink: &mut dyn RecordSink,
    ) {
        let tp = self.p.think;
        let grown = (self.think_budget_s * tp.budget_growth)
            .max(think_ms * 1e-3 * tp.budget_per_think_time);
        self.think_budget_s = grown.min(tp.max_budget_s);
        if self.retries >= tp.max_retries {
            return;
        }
        self.retries += 1;
        self.stats.think_retries += 1;
        let temp = match job.origin {
            AdoptionReason::OperatorSplice => self.last_temp.or(job.temp),
            _ => None,
        };
        Self::fault(
            sink,
            now_ns,
            t_s,
            FaultCode::ThinkRetry,
            format!(
                "{} failed or too late for its first junction: re-requested from plan time {:.2} s with t_think {:.2} s",
                job.origin, self.tracker.tau_s, self.think_budget_s
            ),
        );
        self.request_splice(now_ns, temp, job.origin, think, sink);
    }

    /// Phase 5: HIR on a fresh command; an intention change may submit, supersede, merge or
    /// defer a splice.
    fn decode_intention(
        &mut self,
        now_ns: u64,
        t_s: f64,
        c: &OperatorCommand,
        think: &mut dyn ThinkPort,
        sink: &mut dyn RecordSink,
    ) {
        let committed_before = self.decoder.intention();
        let d = self.decoder.step(c.f1_n, c.f2_n);
        if committed_before.is_some() && !d.pressed && d.intention.is_none() {
            // The operator let go: the pipeline released the push and cleared the intention.
            self.stats.intention_releases += 1;
        }
        self.intention = d.intention;
        sink.record(
            now_ns,
            Record::Intention(IntentionRec {
                t_s,
                state: d.state as u32,
                sector_angle_rad: d.sector_angle_rad,
                posterior: d.posterior,
                committed: self.intention.map_or(INTENTION_NONE, |i| i as u32),
            }),
        );
        if let Some(ch) = d.change {
            self.stats.intention_changes += 1;
            self.last_eq18 = None;
            let action = self.on_intention_change(now_ns, t_s, &ch, [c.f1_n, c.f2_n], think, sink);
            let eq18 = self.last_eq18.take().unwrap_or_default();
            sink.record(
                now_ns,
                Record::IntentionChange(IntentionChangeRec {
                    t_s,
                    from_state: ch.from.map_or(u32::MAX, |f| f as u32),
                    to_state: ch.to as u32,
                    sector_angle_rad: ch.sector_angle_rad,
                    action,
                    eq18_reach_m: eq18.reach_m,
                    push_reach_m: eq18.push_reach_m,
                    eq18_pushed: eq18.pushed,
                    eq18_capped_to_m: eq18.capped_to_m,
                }),
            );
        }
    }

    /// What an intention change (raw force `force_n = (f1, f2)`) does.
    fn on_intention_change(
        &mut self,
        now_ns: u64,
        t_s: f64,
        ch: &IntentionChange,
        force_n: [f64; 2],
        think: &mut dyn ThinkPort,
        sink: &mut dyn RecordSink,
    ) -> IntentionAction {
        if self.take_back(t_s, ch) {
            return IntentionAction::Withdrawn;
        }
        if self.undo_taken_back(now_ns, t_s, ch, sink) {
            return IntentionAction::Undone;
        }
        if ch.sector_angle_rad.abs() < self.p.intent.min_sector_angle_rad {
            return IntentionAction::StraightAhead;
        }
        if self.traj.is_none() {
            return IntentionAction::NoTrajectory;
        }
        // The operator's intention fixes the temporary goal; retries keep the newest.
        let Some(temp) = self.temp_goal_for(now_ns, t_s, (ch.sector_angle_rad, force_n), sink)
        else {
            return IntentionAction::NoTempGoal;
        };
        // Near the goal a temporary goal beyond it is a detour, not guidance (the paper's
        // temporary goals steer around what lies between the vehicle and the goal).
        if self.middle_goals_ahead().is_empty() && self.beyond_goal(&temp) {
            self.stats.beyond_goal_changes += 1;
            return IntentionAction::BeyondGoal;
        }
        self.last_temp = Some(temp);
        let Some(out) = self.outstanding else {
            self.retries = 0;
            self.supersedes_in_row = 0;
            self.request_splice(
                now_ns,
                Some(temp),
                AdoptionReason::OperatorSplice,
                think,
                sink,
            );
            self.submitted_change = Some(SubmittedChange::of(t_s, ch));
            return IntentionAction::Submitted;
        };
        let moved_m = out
            .temp
            .map_or(f64::INFINITY, |g| (g.x - temp.x).hypot(g.y - temp.y));
        if moved_m <= self.p.intent.supersede_distance_m {
            self.stats.merged_changes += 1;
            IntentionAction::Merged
        } else if self.supersedes_in_row < self.p.intent.max_supersedes {
            self.supersedes_in_row += 1;
            self.retries = 0;
            self.deferred = None;
            self.stats.superseded_jobs += 1;
            self.request_splice(
                now_ns,
                Some(temp),
                AdoptionReason::OperatorSplice,
                think,
                sink,
            );
            self.submitted_change = Some(SubmittedChange::of(t_s, ch));
            IntentionAction::Superseded
        } else {
            self.deferred = Some(temp);
            self.stats.deferred_changes += 1;
            IntentionAction::Deferred
        }
    }

    /// Withdraws the outstanding operator splice when `ch` takes back the change that submitted
    /// it within `withdraw_within_s` (back to the intention committed before); true when it did.
    fn take_back(&mut self, t_s: f64, ch: &IntentionChange) -> bool {
        let (Some(out), Some(sc)) = (self.outstanding, self.submitted_change) else {
            return false;
        };
        if out.origin != AdoptionReason::OperatorSplice || !self.takes_back(&sc, t_s, ch) {
            return false;
        }
        self.outstanding = None;
        self.withdrawn_version = Some(out.version);
        self.submitted_change = None;
        self.forget_pending_replans();
        self.stats.withdrawn_jobs += 1;
        true
    }

    /// Drops what a taken-back change left pending: its temporary goal, a deferred change, the
    /// retry and supersede counts.
    fn forget_pending_replans(&mut self) {
        self.last_temp = None;
        self.deferred = None;
        self.retries = 0;
        self.supersedes_in_row = 0;
    }

    /// Keeps what an operator splice about to be adopted replaces (with the splice's first
    /// junction `first_junction_s`, plan time) so a quick take-back can undo it; any other
    /// adoption ends the chance.
    fn remember_undoable(&mut self, reason: AdoptionReason, first_junction_s: Option<f64>) {
        self.undoable = match (
            reason,
            self.submitted_change,
            self.traj.clone(),
            first_junction_s,
        ) {
            (
                AdoptionReason::OperatorSplice,
                Some(change),
                Some(replaced),
                Some(first_junction_s),
            ) => Some(UndoableSplice {
                replaced,
                first_junction_s,
                change,
            }),
            _ => None,
        };
    }

    /// Restores the trajectory an adopted operator splice replaced when `ch` takes its change
    /// back within `withdraw_within_s` and the vehicle has not reached the splice's first
    /// junction yet (up to there the two trajectories are one); true when it did.
    fn undo_taken_back(
        &mut self,
        now_ns: u64,
        t_s: f64,
        ch: &IntentionChange,
        sink: &mut dyn RecordSink,
    ) -> bool {
        let undoable = self.undoable.as_ref().is_some_and(|u| {
            self.takes_back(&u.change, t_s, ch) && self.tracker.tau_s < u.first_junction_s
        });
        if self.outstanding.is_some() || !undoable {
            return false;
        }
        let Some(u) = self.undoable.take() else {
            return false;
        };
        self.forget_pending_replans();
        self.stats.undone_splices += 1;
        let replaced = Arc::unwrap_or_clone(u.replaced);
        self.adopt(now_ns, t_s, replaced, AdoptionReason::TakenBack, sink);
        self.check_blocked(now_ns, t_s, sink);
        true
    }

    /// Whether `ch` (at `t_s`) takes the change `sc` back: within `withdraw_within_s` it returns
    /// from the intention `sc` changed to back to the straight-ahead one it came from, a flick
    /// out of the cruise push. (A swing back to another turning intention is a new intention:
    /// the supersede rules handle it.)
    fn takes_back(&self, sc: &SubmittedChange, t_s: f64, ch: &IntentionChange) -> bool {
        ch.from == Some(sc.to)
            && sc.from == Some(ch.to)
            && ch.sector_angle_rad.abs() < self.p.intent.min_sector_angle_rad
            && t_s - sc.t_s <= self.p.intent.withdraw_within_s
    }

    /// The state a splice submitted now plans from: the current trajectory's first node at or
    /// after the tracker's progress ([`IntendedStart::AtEvent`]) or its state `t_think` (the
    /// current think budget) later ([`IntendedStart::Stitched`]); `None` without a trajectory.
    fn plan_start_state(&self) -> Option<FullState> {
        let traj = self.traj.as_deref()?;
        let tau = self.tracker.tau_s;
        match self.p.sampling.intended_start {
            IntendedStart::AtEvent => traj.samples.get(node_at_or_after(traj, tau)?),
            IntendedStart::Stitched => {
                return traj.sample_at(tau + self.think_budget_s).map(|s| s.state)
            }
        }
        .map(|s| s.state)
    }

    /// Whether `temp` lies farther from the plan's start ([`Self::plan_start_state`], else the
    /// vehicle) than the final goal: where the current trajectory ends (every adopted
    /// trajectory ends at the goal the planner reached, which it moves out of an obstacle when
    /// the published pose overlaps one, as in case 3), else the configured goal.
    fn beyond_goal(&self, temp: &Pose) -> bool {
        let (x, y) = self
            .plan_start_state()
            .map_or((self.state.x_m, self.state.y_m), |s| (s.x_m, s.y_m));
        let (gx, gy) = self
            .traj
            .as_ref()
            .and_then(|t| t.samples.last())
            .map_or((self.p.goal.x, self.p.goal.y), |s| {
                (s.state.x_m, s.state.y_m)
            });
        (gx - x).hypot(gy - y) < (temp.x - x).hypot(temp.y - y)
    }

    /// Phase 6: while blocked and the operator timeout has passed without an operator job,
    /// plan around the obstacle (a splice while moving, a fresh plan once at rest on the stop).
    fn blocked_fallback(
        &mut self,
        now_ns: u64,
        t_s: f64,
        measured_rtt_ns: Option<u64>,
        think: &mut dyn ThinkPort,
        sink: &mut dyn RecordSink,
    ) {
        let Some(sp) = &self.blocked else {
            return;
        };
        if self.outstanding.is_some() || self.deferred.is_some() {
            return;
        }
        let since = *self.blocked_since_ns.get_or_insert(now_ns);
        let timeout_ns = self.operator_timeout_ns(measured_rtt_ns);
        if now_ns.saturating_sub(since) < timeout_ns {
            return;
        }
        let due = self.last_blocked_request_ns.is_none_or(|l| {
            now_ns.saturating_sub(l) as f64 * 1e-9 >= self.p.blocked.retry_interval_s
        });
        if !due {
            return;
        }
        let at_stop = self.tracker.tau_s >= sp.tau_stop_s - 1e-9;
        if !self.operator_timed_out {
            self.operator_timed_out = true;
            self.stats.operator_timeouts += 1;
            Self::fault(
                sink,
                now_ns,
                t_s,
                FaultCode::OperatorTimeout,
                format!(
                    "no usable intention within {:.2} s of the block (round trip {:.0} ms + reaction allowance {:.2} s): planning around it",
                    timeout_ns as f64 * 1e-9,
                    self.round_trip_ns(measured_rtt_ns) as f64 * 1e-6,
                    self.p.blocked.reaction_allowance_s
                ),
            );
        }
        self.last_blocked_request_ns = Some(now_ns);
        if at_stop && self.state.v_mps.abs() < self.p.blocked.at_rest_speed_mps {
            self.request_plan_from_rest(now_ns, AdoptionReason::Restart, think, sink);
        } else {
            self.request_splice(now_ns, None, AdoptionReason::FallbackSplice, think, sink);
        }
    }

    /// Phase 6b: the arrival. When the tracker has played the trajectory to its end, the
    /// vehicle stands, nothing is blocked, pending or outstanding, and the vehicle is outside
    /// the arrival tolerance of the trajectory's final pose, plans a correction from where it
    /// stands to the goal (`params::ArrivalPolicy`; at most `max_corrections` requests).
    fn correct_arrival(
        &mut self,
        now_ns: u64,
        t_s: f64,
        think: &mut dyn ThinkPort,
        sink: &mut dyn RecordSink,
    ) {
        let ap = self.p.arrival;
        if !ap.correct
            || self.stats.goal_correction_requests >= u64::from(ap.max_corrections)
            || self.blocked.is_some()
            || self.outstanding.is_some()
            || self.deferred.is_some()
            || !self.middle_goals_ahead().is_empty()
            || self.state.v_mps.abs() >= ap.at_rest_speed_mps
        {
            return;
        }
        let Some(end) = self.traj.as_deref().and_then(|t| t.samples.last()) else {
            return;
        };
        if self.tracker.tau_s < end.t_s - 1e-9 {
            return;
        }
        let Some((off_m, off_rad)) = arrival_error(&self.state, &end.state, &ap) else {
            return;
        };
        let due = self
            .last_correction_request_ns
            .is_none_or(|l| now_ns.saturating_sub(l) as f64 * 1e-9 >= ap.retry_interval_s);
        if !due {
            return;
        }
        self.last_correction_request_ns = Some(now_ns);
        self.stats.goal_correction_requests += 1;
        Self::fault(
            sink,
            now_ns,
            t_s,
            FaultCode::GoalCorrection,
            format!(
                "trajectory v{} finished {off_m:.3} m and {off_rad:.3} rad off its final pose (arrival tolerance {:.2} m, {:.2} rad): correction {} of at most {} planned from the standing vehicle",
                self.traj_version,
                ap.position_tolerance_m,
                ap.heading_tolerance_rad,
                self.stats.goal_correction_requests,
                ap.max_corrections
            ),
        );
        self.request_plan_from_rest(now_ns, AdoptionReason::GoalCorrection, think, sink);
    }

    /// Phase 7: tracking at the operator's speed under the stop cap (or braking for a stale
    /// link), the vehicle step, the recorded state and the state sent back.
    fn control(
        &mut self,
        now_ns: u64,
        t_s: f64,
        mut faults: u32,
        sink: &mut dyn RecordSink,
    ) -> VehicleState {
        let dt = self.p.dt_s;
        let fresh = self
            .last_command
            .filter(|c| now_ns.saturating_sub(c.stamp_ns) <= self.p.command_timeout_ns);
        let stale_now = fresh.is_none() && self.last_command.is_some();
        if stale_now && !self.stale {
            self.stats.stops_for_stale_link += 1;
        }
        self.stale = stale_now;
        let mut out = tracking::TrackingOutput::default();
        let demand = match (&fresh, &self.traj) {
            (Some(c), Some(traj)) => {
                let cap = self.blocked.as_ref().map(|b| b.cap(self.tracker.tau_s));
                if cap.is_some() {
                    self.stats.blocked_cycles += 1;
                }
                out = track_step_capped(
                    &self.p.tracker,
                    &self.p.vehicle,
                    traj,
                    &mut self.tracker,
                    &self.state,
                    c.speed_ref_mps,
                    dt,
                    cap,
                );
                out.control
            }
            (f, _) => {
                if f.is_none() {
                    self.stats.stale_cycles += 1;
                    faults |= if self.last_command.is_some() {
                        vehicle_fault::COMMAND_STALE
                    } else {
                        vehicle_fault::NO_COMMAND_YET
                    };
                }
                self.tracker.sigma = 0.0;
                brake(&self.state, &self.p.vehicle, dt)
            }
        };
        let plant = shared::vehicle::VehicleParams {
            wheelbase_m: self.p.vehicle.wheelbase_m * self.p.plant.wheelbase_scale,
            ..self.p.vehicle
        };
        let (next, u) = vehicle_step(&self.state, demand, &plant, dt);
        let now_state = self.state;
        self.stats.distance_m += (next.x_m - now_state.x_m).hypot(next.y_m - now_state.y_m);
        self.state = next;
        let v_ref = fresh.map_or(0.0, |c| c.speed_ref_mps);
        // Recorded as a zero-order-hold sample: the state at `t_s` and the control applied from
        // `t_s` to the next step (the convention of `Trajectory`).
        sink.record(
            now_ns,
            Record::Vehicle(VehicleStateRec {
                t_s,
                state: now_state.with_control(&u),
                v_ref_mps: v_ref,
                cross_track_m: out.cross_track_m,
                tracking_error_m: out.distance_error_m,
                heading_error_rad: out.heading_error_rad,
                tau_s: self.tracker.tau_s,
                traj_version: self.traj_version,
            }),
        );
        let status = if self.outstanding.is_some() {
            planner_status::THINKING
        } else if self.traj.is_some() {
            planner_status::TRACKING
        } else {
            planner_status::PLAN_FAILED
        };
        let msg = VehicleState {
            seq: self.seq,
            stamp_ns: now_ns,
            applied_command_seq: fresh.map_or(u64::MAX, |c| c.seq),
            state: next.with_control(&u),
            intention_state: self.intention.map_or(INTENTION_NONE, |i| i as u32),
            planner_status: status,
            fault_flags: faults,
            reserved: 0,
        };
        self.seq += 1;
        msg
    }

    /// The temporary goal of eq. 18 for an intention (`sector_angle_rad`, raw force `force_n`)
    /// (see the module doc); a `temp_goal` fault and `None` when there is none. Leaves eq. 18's
    /// numbers in `last_eq18` and counts a push.
    fn temp_goal_for(
        &mut self,
        now_ns: u64,
        t_s: f64,
        (sector_angle_rad, force_n): (f64, [f64; 2]),
        sink: &mut dyn RecordSink,
    ) -> Option<Pose> {
        let ip = self.p.intent;
        let dt_s = ip.dt_s(self.round_trip_ns(self.measured_rtt_ns) as f64 * 1e-9);
        let vehicle = FullState {
            x_m: self.state.x_m,
            y_m: self.state.y_m,
            theta_rad: self.state.theta_rad,
            v_mps: self.state.v_mps,
            ..Default::default()
        };
        // The state the intended plan starts from; the vehicle itself without a trajectory.
        let tau = self.tracker.tau_s;
        let start = self.plan_start_state().unwrap_or(vehicle);
        let x_prev = match ip.x_prev {
            XPrevRule::PlanStartNode => Some(start),
            XPrevRule::PredictedOverDt => self
                .traj
                .as_deref()
                .and_then(|traj| traj.sample_at(tau + dt_s))
                .map(|s| s.state),
        }
        .unwrap_or(start);
        let mut input = TempGoalInput {
            x_prev: Pose {
                x: x_prev.x_m,
                y: x_prev.y_m,
                theta: x_prev.theta_rad,
            },
            sector_angle_rad,
            force_n,
            delay_s: dt_s,
            k_f_mps_per_n: ip.intent_gain_mps_per_n,
            direction: ip.direction,
        };
        let reach_m = input.reach_m();
        // The reach ends at the next middle goal (a shorter dt: same direction); one within
        // its pass radius of `X_prev` counts as reached, the one after it caps.
        let pass_radius_m = ip.middle_goal_pass_radius_m;
        let next_middle_m = self
            .middle_goals_ahead()
            .iter()
            .map(|g| (g.x - x_prev.x_m).hypot(g.y - x_prev.y_m))
            .find(|d_m| *d_m > pass_radius_m);
        let capped_to_m = match next_middle_m {
            Some(to_next_m)
                if ip.reach_to_next_middle_goal && reach_m > to_next_m && reach_m > 0.0 =>
            {
                input.delay_s = dt_s * to_next_m / reach_m;
                self.stats.reach_capped_changes += 1;
                to_next_m
            }
            _ => 0.0,
        };
        let obstacles = self.known_obstacles();
        match temporary_goal(&input, &self.p.vehicle, &obstacles, &self.p.bounds) {
            Ok(tg) => {
                // The push rule measures from the plan's start node.
                let push_reach_m = push_reach_m(&self.p.vehicle, start.v_mps);
                let from_start_m = (tg.pose.x - start.x_m).hypot(tg.pose.y - start.y_m);
                let pushed = from_start_m < push_reach_m;
                self.stats.temp_goal_pushes += u64::from(pushed);
                self.last_eq18 = Some(Eq18Numbers {
                    reach_m,
                    push_reach_m,
                    pushed,
                    capped_to_m,
                });
                Some(tg.pose)
            }
            Err(e) => {
                Self::fault(sink, now_ns, t_s, FaultCode::TempGoal, e.to_string());
                None
            }
        }
    }

    /// Re-checks the rest of the current trajectory against the known obstacles and engages
    /// or releases the stop cap (see the module doc).
    fn check_blocked(&mut self, now_ns: u64, t_s: f64, sink: &mut dyn RecordSink) {
        let Some(traj) = self.traj.clone() else {
            return;
        };
        let obstacles = self.known_obstacles();
        let plan = StopPlan::find(
            &traj,
            self.tracker.tau_s,
            &self.p.vehicle,
            &obstacles,
            &self.p.bounds,
            &self.p.stop,
        );
        match (&plan, self.blocked.is_some()) {
            (Some(sp), was_blocked) => {
                self.stats.blocked_events += 1;
                if !was_blocked {
                    self.blocked_since_ns = Some(now_ns);
                    self.operator_timed_out = false;
                    self.last_blocked_request_ns = None;
                }
                let can = sp.stoppable(
                    self.tracker.tau_s,
                    self.state.v_mps,
                    self.p.vehicle.a_max_mps2,
                );
                Self::fault(
                    sink,
                    now_ns,
                    t_s,
                    FaultCode::StopBeforeObstacle,
                    format!(
                        "trajectory v{} blocked: first contact at plan time {:.2} s ({:.2} m ahead, {}); stopping {:.2} m ahead at plan time {:.2} s{}",
                        self.traj_version,
                        sp.tau_contact_s,
                        sp.s_contact_m,
                        sp.obstacle.map_or("map bounds".to_string(), |i| format!("known obstacle {i}")),
                        sp.s_stop_m,
                        sp.tau_stop_s,
                        if can { "" } else { "; cannot stop in time even at a_max, braking fully" }
                    ),
                );
            }
            (None, true) => {
                self.blocked_since_ns = None;
                Self::fault(
                    sink,
                    now_ns,
                    t_s,
                    FaultCode::TrajectoryUnblocked,
                    format!(
                        "trajectory v{} is collision-free: stop cap released",
                        self.traj_version
                    ),
                )
            }
            (None, false) => {}
        }
        self.blocked = plan;
    }

    /// Submits a splice through the temporary goal `temp` (none: straight to the goal and the
    /// middle goals) from the current state with the current think budget.
    fn request_splice(
        &mut self,
        now_ns: u64,
        temp: Option<Pose>,
        origin: AdoptionReason,
        think: &mut dyn ThinkPort,
        sink: &mut dyn RecordSink,
    ) {
        let Some(traj) = self.traj.clone() else {
            return;
        };
        let obstacles = self.known_obstacles();
        let mut sampling = self.p.sampling;
        sampling.t_think_s = self.think_budget_s;
        let job = Job {
            version: self.next_version,
            t0_s: self.tracker.tau_s,
            current: traj,
            via: self.via(temp),
            goal: self.p.goal,
            obstacles: Arc::new(obstacles),
            bounds: self.p.bounds,
            sampling,
            deadline_ns: self.deadline_ns(now_ns, self.think_budget_s),
        };
        self.next_version += 1;
        self.submit(now_ns, job, origin, temp, think, sink);
    }

    /// Submits a fresh plan from the standing vehicle to the goal, adopted as `origin` (a
    /// restart while blocked at the stop, a goal correction after the arrival).
    fn request_plan_from_rest(
        &mut self,
        now_ns: u64,
        origin: AdoptionReason,
        think: &mut dyn ThinkPort,
        sink: &mut dyn RecordSink,
    ) {
        let job = self.plan_from_rest_job(self.tracker.tau_s, self.state.phi_rad, None);
        self.submit(now_ns, job, origin, None, think, sink);
    }

    /// A think job that plans from the standing vehicle (steering angle `phi_rad`) to the goal
    /// through `temp` and the middle goals, stamped `t0_s`; takes the next version.
    fn plan_from_rest_job(&mut self, t0_s: f64, phi_rad: f64, temp: Option<Pose>) -> Job {
        let start = shared::state::TrajectorySample {
            state: FullState {
                x_m: self.state.x_m,
                y_m: self.state.y_m,
                theta_rad: self.state.theta_rad,
                phi_rad,
                ..Default::default()
            },
            ..Default::default()
        };
        let job = Job {
            version: self.next_version,
            t0_s,
            current: Arc::new(Trajectory {
                samples: vec![start],
            }),
            via: self.via(temp),
            goal: self.p.goal,
            obstacles: Arc::new(self.known_obstacles()),
            bounds: self.p.bounds,
            sampling: self.p.sampling,
            deadline_ns: None,
        };
        self.next_version += 1;
        job
    }

    fn via(&self, temp: Option<Pose>) -> Vec<Pose> {
        let mut v: Vec<Pose> = temp.into_iter().collect();
        v.extend(self.middle_goals_ahead().iter().copied());
        v
    }

    fn submit(
        &mut self,
        now_ns: u64,
        job: Job,
        origin: AdoptionReason,
        temp: Option<Pose>,
        think: &mut dyn ThinkPort,
        sink: &mut dyn RecordSink,
    ) {
        let t_s = self.t_s(now_ns);
        let version = job.version;
        let t0 = job.t0_s;
        match think.submit(now_ns, job) {
            Ok(()) => {
                self.outstanding = Some(Outstanding {
                    version,
                    origin,
                    temp,
                });
                self.stats.think_jobs += 1;
                sink.record(
                    now_ns,
                    Record::ThinkJob(ThinkJobRec {
                        t_s,
                        job_id: version as u32,
                        goal: temp.unwrap_or(self.p.goal),
                        t0_traj_s: t0,
                        origin,
                    }),
                );
            }
            Err(e) => sink.record(
                now_ns,
                Record::Fault(Box::new(FaultRec {
                    t_s,
                    source: "slave.think".into(),
                    code: FaultCode::SubmitFailed,
                    message: error_chain(&e),
                })),
            ),
        }
    }

    fn fault(sink: &mut dyn RecordSink, now_ns: u64, t_s: f64, code: FaultCode, message: String) {
        sink.record(
            now_ns,
            Record::Fault(Box::new(FaultRec {
                t_s,
                source: "slave".into(),
                code,
                message,
            })),
        );
    }
}
#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn session_time_to_cover_follows_the_playback_rate() {
        // Full rate: plan time is wall time.
        assert!((time_to_cover_s(1.2, 1.0, 1.0) - 1.2).abs() < 1e-12);
        // From rest at 1/s: 0.5 s of plan time takes 1 s (area under the ramp).
        assert!((time_to_cover_s(0.5, 0.0, 1.0) - 1.0).abs() < 1e-12);
        // Past the ramp: 1 s ramp (0.5 s covered) plus the rest at full rate.
        assert!((time_to_cover_s(2.0, 0.0, 1.0) - 2.5).abs() < 1e-12);
        // Half rate, ramp 0.5 s covers 0.375 s; 1 s plan -> 0.5 + 0.625.
        assert!((time_to_cover_s(1.0, 0.5, 1.0) - 1.125).abs() < 1e-12);
        // Never less than the plan time; degenerate inputs do not panic.
        for sigma in [0.0, 0.3, 1.0, f64::NAN] {
            assert!(time_to_cover_s(1.0, sigma, 1.0) >= 1.0 - 1e-12);
        }
        assert_eq!(time_to_cover_s(1.0, 0.0, 0.0), f64::INFINITY);
        assert_eq!(time_to_cover_s(-1.0, 0.5, 1.0), 0.0);
    }
}
