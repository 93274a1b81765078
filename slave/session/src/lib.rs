//! The slave's session core (pure: no IPC, recording file, CLI or plotting; the think runs behind
//! the [`ThinkPort`] seam): the fully wired slave step, operator command -> HIR decoding -> (on an
//! intention change) the temporary goal of eq. 18 and a think job -> adoption of the spliced
//! trajectory -> tracking of the current trajectory at the operator's speed -> limited RK4
//! vehicle step -> recorded state.
//!
//! - this module: [`Session`], its parameters and counters, the think port with its lockstep
//!   ([`SimThink`]) and deployed ([`WorkerThink`]) implementations, the product planner.
//! - [`control_loop`]: the direct-drive per-cycle step `SlaveCore` (no planner in the loop).
//! - [`setup`]: one of the paper's cases as session parameters, run configuration and recording
//!   metadata (lockstep and deployed).
//!
//! [`Session::step`] is a step function over plain data with an injected time (`now_ns`); the
//! think worker sits behind [`ThinkPort`], so the same step runs
//! - in the `slave` process with [`WorkerThink`] (the splice module's asynchronous worker), and
//! - in the lockstep simulation with [`SimThink`] (the think is computed synchronously and its
//!   result released after a fixed simulated latency, so a seed gives bit-identical output).
//!
//! Decisions (documented here because the paper leaves them open):
//! - **Perception stand-in**: obstacles listed in `revealed_at_t0` are unknown to the slave until
//!   `t0_s`; the initial plan ignores them; from `t0_s` on every plan and splice avoids them.
//!   Middle goals (case 3) are likewise announced at `t0_s` and passed to every later think.
//! - **HIR input**: the decoder sees the force direction at the model's training magnitude (the
//!   mean |mu| of its states): the intention is the direction, the speed is the magnitude (eq. 1).
//! - **Which changes replan**: only a committed intention whose sector angle is at least
//!   `min_sector_angle_rad` off straight ahead, and only when a trajectory is being tracked and no
//!   job is outstanding. Pushing straight ahead (between the two central sectors) never replans.
//! - **Eq. 18**: `X_temp = X + dt k_f |F| (cos(theta + alpha), sin(theta + alpha))` with
//!   `dt = intent_dt_s` (the round-trip delay, at least its floor) and the gain `k_f =
//!   intent_gain_mps_per_n`, both in [`IntentParams`], see `splice::temp_goal` for the fallback.
//! - **Stale commands**: the vehicle brakes to a stop at a_max and the trajectory clock stops.
//! - **Blocked trajectory** (safety): whenever an obstacle is revealed or a trajectory adopted,
//!   the rest of the current trajectory is checked against the known obstacles
//!   ([`tracking::StopPlan`]). If it is blocked, the speed reference along it is capped by
//!   a braking curve (0.6 a_max) that ends at rest 0.5 m of path before the first contact, the
//!   reference never passes that stop, and a `stop_before_obstacle` fault records it. The cap
//!   holds until a collision-free trajectory is adopted (`trajectory_unblocked`). While blocked
//!   the session re-requests a think every [`BLOCKED_RETRY_S`]: a splice while moving; once at
//!   rest on the stop, a fresh plan from the standing vehicle to the goal (adopted as a
//!   `restart`). The operator's speed reference is still followed wherever it is below the cap.
//! - **Think deadline** (real mode): the first junction of a splice lies `t_think` of plan time
//!   after t0; the vehicle covers at most one second of plan time per second, so the deadline is
//!   `t_think - margin` after the submit (longer while the playback runs below full rate). A
//!   splice that failed, overran its deadline, or whose junction the vehicle passed, is
//!   re-requested from the vehicle's new state through the same temporary goal with `t_think`
//!   grown by half (up to [`MAX_THINK_BUDGET_S`], at most [`MAX_RETRIES`] times per intention
//!   change).

pub mod control_loop;
pub mod setup;

use std::sync::Arc;

use hir::{DecoderOptions, GaussianHmm, OnlineDecoder};
use shared::messages::{
    planner_status, vehicle_fault, OperatorCommand, VehicleState, INTENTION_NONE,
};
use shared::record::{
    FaultRec, IntentionChangeRec, IntentionRec, OperatorCommandRec, Record, RecordSink, RevealRec,
    ThinkJobRec, ThinkResultRec, TrajectoryRec, VehicleStateRec,
};
use shared::scenario::{Bounds, Obstacle, Pose};
use shared::state::FullState;
use shared::vehicle::VehicleParams;
use splice::corpus::{JobRecorder, LiveOutcome};
use splice::error::BoxError;
use splice::intended::plan_start_pose;
use splice::planner_api::{IntendedRequest, OcpSplicePlanner, SplicePlanner};
use splice::temp_goal::{temporary_goal, TempGoalInput};
use splice::think::{decide_adoption, think, Adoption, Job, ThinkOutput, ThinkWorker};
use splice::{SamplingSettings, SpliceError};
use tracking::{track_step_capped, StopPlan, StopSettings, TrackerGains, TrackerState};
use vehicle_model::bicycle::BicycleState;
use vehicle_model::trajectory::Trajectory;
use vehicle_model::vehicle_sim::{brake, step as vehicle_step};

/// Interval between think requests while the trajectory is blocked, s.
pub const BLOCKED_RETRY_S: f64 = 0.5;

/// Largest think budget (time from t0 to the first junction) a retry grows to, s.
pub const MAX_THINK_BUDGET_S: f64 = 4.0;

/// Re-requests after a failed or overrun splice or a passed junction, per intention change.
pub const MAX_RETRIES: u32 = 3;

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

/// What a think produced.
#[derive(Debug, Clone)]
pub enum ThinkProduct {
    /// The initial plan start -> goal (times from 0).
    Initial(Trajectory),
    /// A splice (intended + selection with the integrated trajectory).
    Splice(Box<ThinkOutput>),
}

/// A finished think.
#[derive(Debug)]
pub struct ThinkDone {
    /// Job version.
    pub version: u64,
    /// Measured computing time, ms.
    pub think_ms: f64,
    /// The product, or why there is none.
    pub result: Result<ThinkProduct, String>,
}

/// The think worker as seen by the control loop. `submit` and `poll` never block.
pub trait ThinkPort {
    /// Queues a job at `now_ns`.
    fn submit(&mut self, now_ns: u64, job: Job) -> Result<(), String>;
    /// A finished job, if one is due at `now_ns`.
    fn poll(&mut self, now_ns: u64) -> Option<ThinkDone>;
    /// The newest submitted version.
    fn latest_version(&self) -> u64;
}

/// `e` and its `source()` chain joined by `": "`, so a think rejection names the underlying
/// planner error (which leg, which solver failure), not only the splice stage.
pub fn error_chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut out = e.to_string();
    let mut cur = e.source();
    while let Some(s) = cur {
        let text = s.to_string();
        // Many errors already print their source; do not repeat it.
        if !out.ends_with(&text) {
            out.push_str(": ");
            out.push_str(&text);
        }
        cur = s.source();
    }
    out
}

/// Runs one job synchronously: a one-sample `current` trajectory means "initial plan from this
/// state"; otherwise the whole splice of Algorithm 2.
pub fn run_job<P: SplicePlanner + ?Sized>(
    planner: &P,
    job: &Job,
    cancelled: &(dyn Fn() -> bool + Sync),
) -> Result<ThinkProduct, SpliceError> {
    if job.current.samples.len() == 1 {
        let s = &job.current.samples[0];
        let req = IntendedRequest {
            start: s.state,
            via: &job.via,
            goal: FullState::at_rest(job.goal.x, job.goal.y, job.goal.theta),
            obstacles: &job.obstacles,
            bounds: &job.bounds,
            deadline: job.deadline,
        };
        let traj = planner
            .intended(&req)
            .map_err(|source| SpliceError::Intended { t0_s: 0.0, source })?;
        Ok(ThinkProduct::Initial(traj))
    } else {
        think(planner, job, cancelled).map(|o| ThinkProduct::Splice(Box::new(o)))
    }
}

/// The lockstep think: computes on submit, releases the result `latency_ns` later.
pub struct SimThink<P: SplicePlanner> {
    planner: P,
    latency_ns: u64,
    latest: u64,
    pending: Option<(u64, ThinkDone)>,
    /// Whether to measure wall-clock think time (false keeps records bit-identical).
    pub measure_wall_clock: bool,
}

impl<P: SplicePlanner> SimThink<P> {
    /// A simulated think with a fixed latency.
    pub fn new(planner: P, latency_s: f64) -> Self {
        Self {
            planner,
            latency_ns: (latency_s.max(0.0) * 1e9) as u64,
            latest: 0,
            pending: None,
            measure_wall_clock: false,
        }
    }
}

impl<P: SplicePlanner> ThinkPort for SimThink<P> {
    fn submit(&mut self, now_ns: u64, job: Job) -> Result<(), String> {
        if job.version <= self.latest {
            return Err(format!("stale job version {}", job.version));
        }
        self.latest = job.version;
        let t = std::time::Instant::now();
        let result = run_job(&self.planner, &job, &|| false).map_err(|e| error_chain(&e));
        let think_ms = if self.measure_wall_clock {
            t.elapsed().as_secs_f64() * 1e3
        } else {
            self.latency_ns as f64 * 1e-6
        };
        self.pending = Some((
            now_ns + self.latency_ns,
            ThinkDone {
                version: job.version,
                think_ms,
                result,
            },
        ));
        Ok(())
    }

    fn poll(&mut self, now_ns: u64) -> Option<ThinkDone> {
        if self.pending.as_ref().is_some_and(|(due, _)| *due <= now_ns) {
            return self.pending.take().map(|(_, d)| d);
        }
        None
    }

    fn latest_version(&self) -> u64 {
        self.latest
    }
}

/// The asynchronous think of the deployed slave: the splice module's [`ThinkWorker`].
pub struct WorkerThink {
    worker: ThinkWorker<ThinkProduct>,
}

impl WorkerThink {
    /// Starts the worker on `planner` with a rayon pool of `threads`.
    pub fn spawn<P: SplicePlanner + Send + 'static>(
        planner: P,
        threads: usize,
    ) -> Result<Self, String> {
        Self::spawn_recording(planner, threads, None)
    }

    /// As [`Self::spawn`]; with a `recorder`, the worker thread also writes every job it runs
    /// and what it returned to the think corpus (`splice::corpus`), after the think, so the
    /// control loop never serialises anything.
    pub fn spawn_recording<P: SplicePlanner + Send + 'static>(
        planner: P,
        threads: usize,
        mut recorder: Option<JobRecorder>,
    ) -> Result<Self, String> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads.max(1))
            .thread_name(|k| format!("think-{k}"))
            .build()
            .map_err(|e| e.to_string())?;
        let worker = ThinkWorker::spawn(move |job: &Job, token: &splice::think::CancelToken| {
            let picked_up = std::time::Instant::now();
            let result = pool.install(|| run_job(&planner, job, &|| token.is_cancelled()));
            if let Some(r) = recorder.as_mut() {
                r.record(
                    job,
                    picked_up,
                    Some(live_outcome(&result, picked_up.elapsed())),
                );
            }
            result
        })
        .map_err(|e| e.to_string())?;
        Ok(Self { worker })
    }
}

/// The corpus entry of a think's `result` after `elapsed`.
pub fn live_outcome(
    result: &Result<ThinkProduct, SpliceError>,
    elapsed: std::time::Duration,
) -> LiveOutcome {
    let ms = elapsed.as_secs_f64() * 1e3;
    match result {
        Ok(ThinkProduct::Initial(t)) => LiveOutcome::plan(t, ms),
        Ok(ThinkProduct::Splice(o)) => LiveOutcome::splice(o, ms),
        Err(e) => LiveOutcome::failed(e, ms),
    }
}

impl ThinkPort for WorkerThink {
    fn submit(&mut self, _now_ns: u64, job: Job) -> Result<(), String> {
        self.worker.submit(job).map_err(|e| e.to_string())
    }

    fn poll(&mut self, _now_ns: u64) -> Option<ThinkDone> {
        self.worker.try_recv().map(|r| ThinkDone {
            version: r.version,
            think_ms: r.think_ms,
            result: r.outcome.map_err(|e| error_chain(&e)),
        })
    }

    fn latest_version(&self) -> u64 {
        self.worker.latest_version()
    }
}

/// The product planner of a session: [`planner::plan::plan`] for initial and intended
/// trajectories, the splice module's [`OcpSplicePlanner`] (connector OCPs of eq. 20, footprint
/// collision filter) for the rest.
#[derive(Debug, Clone)]
pub struct SessionPlanner {
    /// Intended plans, connectors and collision checks (its `plan_options` are those of every
    /// intended `plan` call; the deadline is replaced by the job's).
    pub splice: OcpSplicePlanner,
}

impl SessionPlanner {
    /// Default options for `vehicle`.
    pub fn new(vehicle: VehicleParams) -> Self {
        Self {
            splice: OcpSplicePlanner::new(vehicle),
        }
    }
}

impl SplicePlanner for SessionPlanner {
    fn vehicle(&self) -> &VehicleParams {
        &self.splice.vehicle
    }

    fn intended(&self, req: &IntendedRequest<'_>) -> Result<Trajectory, BoxError> {
        self.splice.intended(req)
    }

    fn splice_intended(&self, req: &IntendedRequest<'_>) -> Result<Trajectory, BoxError> {
        self.splice.splice_intended(req)
    }

    fn connector(
        &self,
        start: FullState,
        goal: FullState,
        deadline: Option<std::time::Instant>,
    ) -> Result<Trajectory, BoxError> {
        self.splice.connector(start, goal, deadline)
    }

    fn collision_free(&self, traj: &Trajectory, obstacles: &[Obstacle], bounds: &Bounds) -> bool {
        self.splice.collision_free(traj, obstacles, bounds)
    }
}

/// Intention handling parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntentParams {
    /// Smallest |sector angle| that replans, rad.
    pub min_sector_angle_rad: f64,
    /// dt of eq. 18, s.
    pub intent_dt_s: f64,
    /// k_f of eq. 18, (m/s)/N.
    pub intent_gain_mps_per_n: f64,
}

impl IntentParams {
    /// dt of eq. 18 for a one-way delay each way: the round trip, at least 0.2 s.
    pub fn for_delays(fwd_ms: f64, back_ms: f64) -> Self {
        Self {
            min_sector_angle_rad: 12f64.to_radians(),
            intent_dt_s: ((fwd_ms + back_ms) * 1e-3).max(0.2),
            intent_gain_mps_per_n: 1.2,
        }
    }
}

/// Everything a session needs to know.
#[derive(Debug, Clone)]
pub struct SessionParams {
    /// The vehicle.
    pub vehicle: VehicleParams,
    /// Map bounds.
    pub bounds: Bounds,
    /// Start pose (already moved out of collision if the planner needed that).
    pub start: Pose,
    /// Final goal.
    pub goal: Pose,
    /// Middle goals announced at `t0_s`.
    pub middle_goals: Vec<Pose>,
    /// All obstacles of the scene.
    pub obstacles: Vec<Obstacle>,
    /// Indices of obstacles unknown until `t0_s`.
    pub revealed_at_t0: Vec<usize>,
    /// Event time of the case, s.
    pub t0_s: Option<f64>,
    /// Control period, s.
    pub dt_s: f64,
    /// Commands older than this are stale, ns.
    pub command_timeout_ns: u64,
    /// Tracker gains.
    pub tracker: TrackerGains,
    /// Intention handling.
    pub intent: IntentParams,
    /// Junction sampling of the splice.
    pub sampling: SamplingSettings,
    /// Real mode: safety margin of the think deadline, s. The deadline is the time until the
    /// earliest junction of the splice (`t_think` after t0) minus this margin. `None` in the
    /// simulation (no wall-clock deadline).
    pub think_deadline_s: Option<f64>,
    /// Where and how the vehicle stops before an obstacle that blocks its trajectory.
    pub stop: StopSettings,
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
    /// Intention changes detected.
    pub intention_changes: u64,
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
    /// Fresh plans from the standing vehicle adopted while blocked.
    pub restarts: u64,
    /// Splice re-requests after an overrun or a passed junction.
    pub think_retries: u64,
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
    decode_magnitude_n: f64,
    last_command: Option<OperatorCommand>,
    known: Vec<bool>,
    middle_goals_known: bool,
    revealed: bool,
    next_version: u64,
    outstanding: Option<u64>,
    intention: Option<usize>,
    seq: u64,
    stats: SessionStats,
    blocked: Option<StopPlan>,
    restart: Option<(u64, [f64; 2])>,
    last_blocked_request_ns: Option<u64>,
    think_budget_s: f64,
    last_temp: Option<Pose>,
    retries: u32,
}

impl Session {
    /// A session at `start_ns` with the HMM `model` (decoder options default).
    pub fn new(p: SessionParams, model: &GaussianHmm, start_ns: u64) -> Result<Self, String> {
        let decoder =
            OnlineDecoder::new(model, DecoderOptions::default()).map_err(|e| e.to_string())?;
        let states = model.states();
        let decode_magnitude_n = if states.is_empty() {
            1.0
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
            decode_magnitude_n,
            last_command: None,
            known,
            middle_goals_known: false,
            revealed: false,
            next_version: 1,
            outstanding: None,
            intention: None,
            seq: 0,
            stats: SessionStats::default(),
            blocked: None,
            restart: None,
            last_blocked_request_ns: None,
            think_budget_s,
            last_temp: None,
            retries: 0,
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
        self.stats
    }

    /// The trajectory being tracked.
    pub fn trajectory(&self) -> Option<&Trajectory> {
        self.traj.as_deref()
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

    /// Wall-clock deadline of a splice with budget `budget_s`: the earliest junction is
    /// `budget_s` of plan time ahead; the deadline is the soonest the vehicle can get there
    /// ([`time_to_cover_s`] from the current playback rate) minus the margin.
    fn deadline(&self, budget_s: f64) -> Option<std::time::Instant> {
        self.p.think_deadline_s.map(|margin| {
            let t = time_to_cover_s(
                budget_s,
                self.tracker.sigma,
                self.p.tracker.sigma_rate_per_s,
            );
            std::time::Instant::now()
                + std::time::Duration::from_secs_f64((t - margin.max(0.0)).clamp(0.0, 10.0))
        })
    }

    /// The temporary goal of eq. 18 for an intention (`sector_angle_rad`, force `mag_n`) from
    /// the current state; a `temp_goal` fault and `None` when there is none.
    fn temp_goal_for(
        &self,
        now_ns: u64,
        t_s: f64,
        (sector_angle_rad, mag_n): (f64, f64),
        sink: &mut dyn RecordSink,
    ) -> Option<Pose> {
        // Eq. 18's X_prev is the node the intended plan starts from (the current trajectory's
        // first node at or after the vehicle's progress), not the vehicle itself.
        let vehicle = Pose {
            x: self.state.x_m,
            y: self.state.y_m,
            theta: self.state.theta_rad,
        };
        let x_prev = self
            .traj
            .as_deref()
            .and_then(|traj| plan_start_pose(traj, self.tracker.tau_s))
            .unwrap_or(vehicle);
        let input = TempGoalInput {
            vehicle: x_prev,
            sector_angle_rad,
            force_n: mag_n,
            delay_s: self.p.intent.intent_dt_s,
            k_f_mps_per_n: self.p.intent.intent_gain_mps_per_n,
        };
        let obstacles = self.known_obstacles();
        match temporary_goal(&input, &self.p.vehicle, &obstacles, &self.p.bounds) {
            Ok(tg) => Some(tg.pose),
            Err(e) => {
                Self::fault(sink, now_ns, t_s, "temp_goal", e.to_string());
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
            (Some(sp), _) => {
                self.stats.blocked_events += 1;
                let can = sp.stoppable(
                    self.tracker.tau_s,
                    self.state.v_mps,
                    self.p.vehicle.a_max_mps2,
                );
                Self::fault(
                    sink,
                    now_ns,
                    t_s,
                    "stop_before_obstacle",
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
            (None, true) => Self::fault(
                sink,
                now_ns,
                t_s,
                "trajectory_unblocked",
                format!(
                    "trajectory v{} is collision-free: stop cap released",
                    self.traj_version
                ),
            ),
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
            deadline: self.deadline(self.think_budget_s),
        };
        self.next_version += 1;
        let goal = temp.unwrap_or(self.p.goal);
        self.submit(now_ns, job, goal, think, sink);
    }

    /// Submits a fresh plan from the standing vehicle to the goal (blocked and at rest).
    fn request_restart(
        &mut self,
        now_ns: u64,
        think: &mut dyn ThinkPort,
        sink: &mut dyn RecordSink,
    ) {
        let version = self.next_version;
        let job = self.plan_from_rest_job(self.tracker.tau_s, self.state.phi_rad);
        self.restart = Some((version, [self.state.x_m, self.state.y_m]));
        let goal = self.p.goal;
        self.submit(now_ns, job, goal, think, sink);
    }

    /// A think job that plans from the standing vehicle (steering angle `phi_rad`) to the goal
    /// through the middle goals, stamped `t0_s`; takes the next version.
    fn plan_from_rest_job(&mut self, t0_s: f64, phi_rad: f64) -> Job {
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
            via: self.via(None),
            goal: self.p.goal,
            obstacles: Arc::new(self.known_obstacles()),
            bounds: self.p.bounds,
            sampling: self.p.sampling,
            deadline: None,
        };
        self.next_version += 1;
        job
    }

    fn via(&self, temp: Option<Pose>) -> Vec<Pose> {
        let mut v: Vec<Pose> = temp.into_iter().collect();
        if self.middle_goals_known {
            v.extend(self.p.middle_goals.iter().copied());
        }
        v
    }

    fn submit(
        &mut self,
        now_ns: u64,
        job: Job,
        goal: Pose,
        think: &mut dyn ThinkPort,
        sink: &mut dyn RecordSink,
    ) {
        let t_s = self.t_s(now_ns);
        let version = job.version;
        let t0 = job.t0_s;
        match think.submit(now_ns, job) {
            Ok(()) => {
                self.outstanding = Some(version);
                self.stats.think_jobs += 1;
                sink.record(
                    now_ns,
                    Record::ThinkJob(ThinkJobRec {
                        t_s,
                        job_id: version as u32,
                        goal,
                        t0_traj_s: t0,
                    }),
                );
            }
            Err(e) => sink.record(
                now_ns,
                Record::Fault(Box::new(FaultRec {
                    t_s,
                    source: "slave.think".into(),
                    code: "submit_failed".into(),
                    message: e,
                })),
            ),
        }
    }

    fn fault(sink: &mut dyn RecordSink, now_ns: u64, t_s: f64, code: &str, message: String) {
        sink.record(
            now_ns,
            Record::Fault(Box::new(FaultRec {
                t_s,
                source: "slave".into(),
                code: code.into(),
                message,
            })),
        );
    }

    /// One control step at `now_ns` with the command delivered since the last step.
    pub fn step(
        &mut self,
        now_ns: u64,
        newest_command: Option<&OperatorCommand>,
        think: &mut dyn ThinkPort,
        sink: &mut dyn RecordSink,
    ) -> VehicleState {
        let t_s = self.t_s(now_ns);
        let dt = self.p.dt_s;
        let mut faults = 0u32;
        self.stats.cycles += 1;

        // 1. The command.
        let mut fresh_arrival = None;
        if let Some(c) = newest_command {
            self.stats.commands += 1;
            if !c.is_finite() {
                self.stats.rejected_commands += 1;
                faults |= vehicle_fault::COMMAND_REJECTED;
                Self::fault(
                    sink,
                    now_ns,
                    t_s,
                    "command_rejected",
                    format!("non-finite command seq {}", c.seq),
                );
            } else if self.last_command.is_none_or(|l| c.stamp_ns >= l.stamp_ns) {
                self.last_command = Some(*c);
                fresh_arrival = Some(*c);
                sink.record(
                    now_ns,
                    Record::Operator(OperatorCommandRec {
                        t_s,
                        seq: c.seq,
                        f1_n: c.f1_n,
                        f2_n: c.f2_n,
                        v_ref_mps: c.speed_ref_mps,
                        age_ms: now_ns.saturating_sub(c.stamp_ns) as f64 * 1e-6,
                    }),
                );
            }
        }
        let fresh = self
            .last_command
            .filter(|c| now_ns.saturating_sub(c.stamp_ns) <= self.p.command_timeout_ns);

        // 2. Perception stand-in and announced middle goals.
        if !self.revealed && self.p.t0_s.is_some_and(|t0| t_s >= t0) {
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

        // 3. The initial plan.
        if self.traj.is_none() && self.outstanding.is_none() && self.next_version == 1 {
            let job = self.plan_from_rest_job(0.0, 0.0);
            let goal = self.p.goal;
            self.submit(now_ns, job, goal, think, sink);
        }

        // 4. Think results.
        let mut retry_intent: Option<Option<Pose>> = None;
        let mut adopted_any = false;
        while let Some(done) = think.poll(now_ns) {
            let latest = think.latest_version();
            if self.outstanding == Some(done.version) {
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
            let is_restart = self.restart.is_some_and(|(v, _)| v == done.version);
            if is_restart {
                self.restart = None;
            }
            let mut retry = false;
            let adopted = match done.result {
                Ok(ThinkProduct::Initial(traj)) if self.traj.is_none() => {
                    rec.t_f_s = traj.duration_s();
                    Some((traj, "initial"))
                }
                Ok(ThinkProduct::Initial(traj)) if is_restart => {
                    rec.t_f_s = traj.duration_s();
                    let from = traj
                        .samples
                        .first()
                        .map_or([f64::NAN; 2], |f| [f.state.x_m, f.state.y_m]);
                    let moved = (from[0] - self.state.x_m).hypot(from[1] - self.state.y_m);
                    if self.blocked.is_some() && self.state.v_mps.abs() < 0.05 && moved < 0.1 {
                        Some((traj, "restart"))
                    } else {
                        rec.message = format!(
                            "restart plan dropped: blocked {}, speed {:.3} m/s, {moved:.3} m from its start",
                            self.blocked.is_some(),
                            self.state.v_mps
                        );
                        None
                    }
                }
                Ok(ThinkProduct::Initial(_)) => {
                    rec.message = "initial plan arrived after a trajectory was adopted".into();
                    None
                }
                Ok(ThinkProduct::Splice(out)) => {
                    let integ = out.selection.integrated.trajectory.clone();
                    rec.t_f_s = integ.duration_s();
                    match decide_adoption(
                        done.version,
                        latest,
                        out.first_junction_s(),
                        self.tracker.tau_s,
                    ) {
                        Adoption::Adopt => Some((integ, "splice")),
                        other => {
                            retry = matches!(other, Adoption::DiscardJunctionBehind { .. });
                            rec.message = format!("{other:?}");
                            None
                        }
                    }
                }
                Err(e) => {
                    // A failed or overrun splice (not the initial plan, not a restart) is
                    // re-requested later, with the junctions further ahead.
                    retry = done.version > 1 && !is_restart;
                    rec.message = e;
                    None
                }
            };
            // Too slow for the junction: grow the budget and re-request from the new state.
            if retry && self.outstanding.is_none() {
                let grown = (self.think_budget_s * 1.5).max(done.think_ms * 1e-3 * 1.25);
                self.think_budget_s = grown.min(MAX_THINK_BUDGET_S);
                if self.retries < MAX_RETRIES {
                    self.retries += 1;
                    self.stats.think_retries += 1;
                    retry_intent = Some(self.last_temp);
                }
            }
            if let Some((traj, reason)) = adopted {
                adopted_any = true;
                if reason == "restart" {
                    self.traj_version += 1;
                    self.stats.restarts += 1;
                    self.tracker = TrackerState::default();
                } else if reason == "initial" {
                    self.traj_version = 0;
                    self.tracker = TrackerState::default();
                    // The planner may have moved a colliding start pose to the nearest free one
                    // (see scenarios/paper.toml): place the resting vehicle there.
                    if let Some(first) = traj.samples.first() {
                        let moved = (first.state.x_m - self.state.x_m)
                            .hypot(first.state.y_m - self.state.y_m);
                        if self.state.v_mps == 0.0 && moved > 1e-9 {
                            Self::fault(
                                sink,
                                now_ns,
                                t_s,
                                "start_moved",
                                format!("vehicle placed at the planner's collision-free start, {moved:.3} m from the requested one"),
                            );
                            self.state.x_m = first.state.x_m;
                            self.state.y_m = first.state.y_m;
                            self.state.theta_rad = first.state.theta_rad;
                        }
                    }
                } else {
                    self.traj_version += 1;
                }
                rec.adopted = true;
                self.stats.adoptions += 1;
                sink.record(
                    now_ns,
                    Record::Trajectory(Box::new(TrajectoryRec {
                        t_s,
                        version: self.traj_version,
                        reason: reason.into(),
                        tau_at_adoption_s: self.tracker.tau_s,
                        samples: traj.samples.clone(),
                    })),
                );
                self.traj = Some(Arc::new(traj));
            } else {
                self.stats.think_rejections += 1;
            }
            sink.record(now_ns, Record::ThinkResult(Box::new(rec)));
        }
        if adopted_any {
            self.check_blocked(now_ns, t_s, sink);
        }
        if let Some(intent) = retry_intent {
            Self::fault(
                sink,
                now_ns,
                t_s,
                "think_retry",
                format!(
                    "splice failed or too late for its first junction: re-requested from plan time {:.2} s with t_think {:.2} s",
                    self.tracker.tau_s, self.think_budget_s
                ),
            );
            self.request_splice(now_ns, intent, think, sink);
        }

        // 5. HIR on every fresh command.
        if let Some(c) = fresh_arrival {
            let mag = c.f1_n.hypot(c.f2_n);
            let scale = if mag > 1e-9 {
                self.decode_magnitude_n / mag
            } else {
                0.0
            };
            let d = self.decoder.step(c.f1_n * scale, c.f2_n * scale);
            self.intention = d.intention;
            sink.record(
                now_ns,
                Record::Intention(IntentionRec {
                    t_s,
                    state: d.state as u32,
                    sector_angle_rad: d.sector_angle_rad,
                    posterior: d.posterior,
                }),
            );
            if let Some(ch) = d.change {
                self.stats.intention_changes += 1;
                sink.record(
                    now_ns,
                    Record::IntentionChange(IntentionChangeRec {
                        t_s,
                        from_state: ch.from.map_or(u32::MAX, |f| f as u32),
                        to_state: ch.to as u32,
                        sector_angle_rad: ch.sector_angle_rad,
                    }),
                );
                let replan = ch.sector_angle_rad.abs() >= self.p.intent.min_sector_angle_rad
                    && self.outstanding.is_none();
                if replan && self.traj.is_some() {
                    // The operator's intention fixes the temporary goal; retries keep it.
                    if let Some(temp) =
                        self.temp_goal_for(now_ns, t_s, (ch.sector_angle_rad, mag), sink)
                    {
                        self.last_temp = Some(temp);
                        self.retries = 0;
                        self.request_splice(now_ns, Some(temp), think, sink);
                    }
                }
            }
        }

        // 5b. Blocked: keep asking for a way out (a splice while moving, a fresh plan at rest).
        if let (Some(sp), None) = (&self.blocked, self.outstanding) {
            let due = self
                .last_blocked_request_ns
                .is_none_or(|l| now_ns.saturating_sub(l) as f64 * 1e-9 >= BLOCKED_RETRY_S);
            if due {
                let at_stop = self.tracker.tau_s >= sp.tau_stop_s - 1e-9;
                self.last_blocked_request_ns = Some(now_ns);
                if at_stop && self.state.v_mps.abs() < 0.02 {
                    self.request_restart(now_ns, think, sink);
                } else {
                    self.request_splice(now_ns, None, think, sink);
                }
            }
        }

        // 6. Control.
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
        let (next, u) = vehicle_step(&self.state, demand, &self.p.vehicle, dt);
        let now_state = self.state;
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
