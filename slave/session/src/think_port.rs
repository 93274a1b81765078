//! The think as the session sees it: the [`ThinkPort`] seam (submit and poll, never blocking),
//! what a finished think carries ([`ThinkDone`], typed errors), its lockstep implementation
//! ([`SimThink`], computed on submit and released after a fixed simulated latency) and its
//! deployed one ([`WorkerThink`], the splice crate's asynchronous worker), and the product
//! planner of a session ([`SessionPlanner`]).

use std::time::Instant;

use shared::config::LivePlanning;
use shared::scenario::{Bounds, Obstacle};
use shared::state::FullState;
use shared::vehicle::VehicleParams;
use splice::corpus::{JobRecorder, LiveOutcome};
use splice::error::BoxError;
use splice::planner_api::{IntendedRequest, OcpSplicePlanner, SplicePlanner};
use splice::think::{think, Job, SubmitError, ThinkError, ThinkOutput, ThinkWorker};
use splice::SpliceError;
use vehicle_model::trajectory::Trajectory;

/// What a think produced.
#[derive(Debug, Clone)]
pub enum ThinkProduct {
    /// A plan from a standing vehicle to the goal (the initial plan, or a restart from rest).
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
    pub result: Result<ThinkProduct, ThinkError>,
}

/// The think worker as seen by the control loop. `submit` and `poll` never block; `now_ns` is
/// the session's clock (the clock of `Job::deadline_ns`).
pub trait ThinkPort {
    /// Queues a job at `now_ns`; it supersedes every older job (whose result comes back as
    /// [`ThinkError::Superseded`] or not at all).
    fn submit(&mut self, now_ns: u64, job: Job) -> Result<(), SubmitError>;
    /// A finished job, if one is due at `now_ns`.
    fn poll(&mut self, now_ns: u64) -> Option<ThinkDone>;
    /// The newest submitted version.
    fn latest_version(&self) -> u64;
}

/// Runs one job synchronously: a one-sample `current` trajectory means "plan from this
/// state"; otherwise the whole splice of Algorithm 2. `deadline` is the job's deadline as the
/// caller converted it to the wall clock (none in the lockstep simulation).
pub fn run_job<P: SplicePlanner + ?Sized>(
    planner: &P,
    job: &Job,
    deadline: Option<Instant>,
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
            deadline,
        };
        let traj = planner
            .intended(&req)
            .map_err(|source| SpliceError::Intended { t0_s: 0.0, source })?;
        Ok(ThinkProduct::Initial(traj))
    } else {
        think(planner, job, deadline, cancelled).map(|o| ThinkProduct::Splice(Box::new(o)))
    }
}

/// The lockstep think: computes on submit, releases the result `latency_ns` later. A job
/// submitted while another is pending supersedes it: the older one is answered
/// [`ThinkError::Superseded`] at the next poll.
pub struct SimThink<P: SplicePlanner> {
    planner: P,
    latency_ns: u64,
    latest: u64,
    pending: Option<(u64, ThinkDone)>,
    superseded: Option<ThinkDone>,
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
            superseded: None,
            measure_wall_clock: false,
        }
    }
}

impl<P: SplicePlanner> ThinkPort for SimThink<P> {
    fn submit(&mut self, now_ns: u64, job: Job) -> Result<(), SubmitError> {
        if job.version <= self.latest {
            return Err(SubmitError::StaleVersion {
                version: job.version,
                latest: self.latest,
            });
        }
        self.latest = job.version;
        if let Some((_, old)) = self.pending.take() {
            self.superseded = Some(ThinkDone {
                version: old.version,
                think_ms: 0.0,
                result: Err(ThinkError::Superseded {
                    version: old.version,
                    latest: job.version,
                }),
            });
        }
        let t = Instant::now();
        let version = job.version;
        let result = run_job(&self.planner, &job, None, &|| false)
            .map_err(|source| ThinkError::Splice { version, source });
        let think_ms = if self.measure_wall_clock {
            t.elapsed().as_secs_f64() * 1e3
        } else {
            self.latency_ns as f64 * 1e-6
        };
        self.pending = Some((
            now_ns + self.latency_ns,
            ThinkDone {
                version,
                think_ms,
                result,
            },
        ));
        Ok(())
    }

    fn poll(&mut self, now_ns: u64) -> Option<ThinkDone> {
        if let Some(s) = self.superseded.take() {
            return Some(s);
        }
        if self.pending.as_ref().is_some_and(|(due, _)| *due <= now_ns) {
            return self.pending.take().map(|(_, d)| d);
        }
        None
    }

    fn latest_version(&self) -> u64 {
        self.latest
    }
}

/// Why the deployed think worker could not start.
#[derive(Debug, thiserror::Error)]
pub enum WorkerSpawnError {
    /// The think's thread pool could not be built.
    #[error("cannot build the think thread pool")]
    Pool(#[from] rayon::ThreadPoolBuildError),
    /// The worker thread could not be spawned.
    #[error("cannot spawn the think worker thread")]
    Thread(#[from] std::io::Error),
}

/// The asynchronous think of the deployed slave: the splice module's [`ThinkWorker`], which
/// converts each job's deadline from the session's clock to the wall clock at submission.
pub struct WorkerThink {
    worker: ThinkWorker<ThinkProduct>,
}

impl WorkerThink {
    /// Starts the worker on `planner` with a rayon pool of `threads`.
    pub fn spawn<P: SplicePlanner + Send + 'static>(
        planner: P,
        threads: usize,
    ) -> Result<Self, WorkerSpawnError> {
        Self::spawn_recording(planner, threads, None)
    }

    /// As [`Self::spawn`]; with a `recorder`, the worker thread also writes every job it runs
    /// and what it returned to the think corpus (`splice::corpus`), after the think, so the
    /// control loop never serialises anything.
    pub fn spawn_recording<P: SplicePlanner + Send + 'static>(
        planner: P,
        threads: usize,
        mut recorder: Option<JobRecorder>,
    ) -> Result<Self, WorkerSpawnError> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads.max(1))
            .thread_name(|k| format!("think-{k}"))
            .build()?;
        let worker = ThinkWorker::spawn(move |job: &Job, token: &splice::think::CancelToken| {
            let picked_up = Instant::now();
            let result =
                pool.install(|| run_job(&planner, job, token.deadline(), &|| token.is_cancelled()));
            if let Some(r) = recorder.as_mut() {
                r.record(
                    job,
                    picked_up,
                    token.deadline(),
                    Some(live_outcome(&result, picked_up.elapsed())),
                );
            }
            result
        })?;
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
    fn submit(&mut self, now_ns: u64, job: Job) -> Result<(), SubmitError> {
        self.worker.submit(now_ns, job)
    }

    fn poll(&mut self, _now_ns: u64) -> Option<ThinkDone> {
        self.worker.try_recv().map(|r| ThinkDone {
            version: r.version,
            think_ms: r.think_ms,
            result: r.outcome,
        })
    }

    fn latest_version(&self) -> u64 {
        self.worker.latest_version()
    }
}

/// The product planner of a session: [`planner::plan::plan`] for initial and intended
/// trajectories, the splice module's [`OcpSplicePlanner`] (connector OCPs of eq. 20, footprint
/// collision filter) for the rest, with the live margins and steering reserve of
/// [`LivePlanning`] (`[planning]` in the run configuration).
#[derive(Debug, Clone)]
pub struct SessionPlanner {
    /// Intended plans, connectors and collision checks (its `plan_options` are those of every
    /// intended `plan` call; the deadline is replaced by the job's). Its vehicle is the planned
    /// one ([`LivePlanning::planned_vehicle`]).
    pub splice: OcpSplicePlanner,
}

impl SessionPlanner {
    /// The default [`LivePlanning`] for `vehicle`.
    pub fn new(vehicle: VehicleParams) -> Self {
        Self::with_planning(vehicle, &LivePlanning::default())
    }

    /// `planning`'s margins and steering reserve for `vehicle` (the vehicle the tracker drives;
    /// the plans use [`LivePlanning::planned_vehicle`]).
    pub fn with_planning(vehicle: VehicleParams, planning: &LivePlanning) -> Self {
        let mut splice = OcpSplicePlanner::new(planning.planned_vehicle(&vehicle));
        splice.plan_options.clearance_margin_m = planning.clearance_margin_m;
        splice.connector_clearance_margin_m = planning.connector_clearance_margin_m;
        Self { splice }
    }

    /// `req` with its start's steering angle inside the planned bound: a restart from a vehicle
    /// whose wheels stand beyond `(1 - steering_reserve) phi_max` starts its plan at the bound
    /// (the tracker closes the difference at `omega_max`, 0.12 s for the default reserve).
    fn within_bounds<'a>(&self, req: &IntendedRequest<'a>) -> IntendedRequest<'a> {
        let phi_max = self.splice.vehicle.phi_max_rad;
        let mut start = req.start;
        start.phi_rad = start.phi_rad.clamp(-phi_max, phi_max);
        IntendedRequest { start, ..*req }
    }
}

impl SplicePlanner for SessionPlanner {
    fn vehicle(&self) -> &VehicleParams {
        &self.splice.vehicle
    }

    fn intended(&self, req: &IntendedRequest<'_>) -> Result<Trajectory, BoxError> {
        self.splice.intended(&self.within_bounds(req))
    }

    fn splice_intended(&self, req: &IntendedRequest<'_>) -> Result<Trajectory, BoxError> {
        self.splice.splice_intended(&self.within_bounds(req))
    }

    fn connector(
        &self,
        start: FullState,
        goal: FullState,
        deadline: Option<Instant>,
    ) -> Result<Trajectory, BoxError> {
        self.splice.connector(start, goal, deadline)
    }

    fn collision_free(&self, traj: &Trajectory, obstacles: &[Obstacle], bounds: &Bounds) -> bool {
        self.splice.collision_free(traj, obstacles, bounds)
    }
}
