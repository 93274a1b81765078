//! The think: one whole splice for a job ([`think`]), and the asynchronous worker that runs jobs
//! beside the control loop ([`ThinkWorker`]) with versions, supersede, deadline and the adoption
//! rule ([`decide_adoption`]).
//!
//! Protocol:
//! - The control loop submits a [`Job`] with a strictly increasing `version`. Submitting never
//!   blocks (unbounded channel); the newest version is published in an atomic.
//! - A job's deadline is on the submitter's clock (`Job::deadline_ns`, the clock that stamps
//!   `now_ns` of [`ThinkWorker::submit`]); the worker, the shell around the pure think, converts
//!   it once at submission into an [`Instant`] (`deadline_ns - now_ns` from the moment of the
//!   submit), so no pure code reads the wall clock to decide a deadline.
//! - The worker thread takes the newest queued job (older queued jobs are answered
//!   [`ThinkError::Superseded`] without running), runs the think closure with a [`CancelToken`]
//!   that turns true when a newer job arrives or the job's deadline passes, and sends a
//!   [`ThinkReport`] (version, measured think time, result) back through a channel.
//! - A result that finishes after its deadline is answered [`ThinkError::DeadlineExceeded`]; one
//!   overtaken by a newer job [`ThinkError::Superseded`]. Either way the control loop keeps its
//!   current trajectory.
//! - The control loop polls with [`ThinkWorker::try_recv`] (non-blocking) and adopts an
//!   integrated trajectory only if [`decide_adoption`] says so: the report is of the newest
//!   version and its first junction is still ahead of the vehicle; otherwise it discards it (and
//!   may re-request with a later t0).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, Sender, TryRecvError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use shared::scenario::{Bounds, Obstacle, Pose};
use vehicle_model::trajectory::Trajectory;

use super::candidates::{arrival_time_s, select, stitched_selection, SamplingSettings, Selection};
use super::error::SpliceError;
use super::intended::{
    plan_intended, plan_intended_stitched, stitch_time_s, IntendedStart, StartRelaxation,
    ViaAdjustment,
};
use super::planner_api::SplicePlanner;

/// One think request.
#[derive(Debug, Clone)]
pub struct Job {
    /// Strictly increasing per submitter; a newer version supersedes older ones.
    pub version: u64,
    /// Event time (intention change, obstacle discovery) on the current trajectory, s.
    pub t0_s: f64,
    /// The trajectory the vehicle is driving.
    pub current: Arc<Trajectory>,
    /// Poses the intended trajectory passes through (the temporary goal, or middle goals).
    pub via: Vec<Pose>,
    /// Final goal.
    pub goal: Pose,
    /// Every obstacle known at t0 (including a newly revealed one).
    pub obstacles: Arc<Vec<Obstacle>>,
    /// Map bounds.
    pub bounds: Bounds,
    /// Junction sampling.
    pub sampling: SamplingSettings,
    /// Cancel and keep the current trajectory after this time of the submitter's clock, ns
    /// (the clock of `now_ns` in [`ThinkWorker::submit`]; `None`: no deadline).
    pub deadline_ns: Option<u64>,
}

/// What a successful think returns.
#[derive(Debug, Clone)]
pub struct ThinkOutput {
    /// The intended trajectory (current time base).
    pub intended: Trajectory,
    /// The start state the intended plan used.
    pub intended_start: StartRelaxation,
    /// What the intended plan did with the temporary goal (kept, pushed, dropped).
    pub via_adjustment: ViaAdjustment,
    /// Wall time of the intended plan, ms.
    pub intended_ms: f64,
    /// Wall time of connectors + selection + integration, ms.
    pub connectors_ms: f64,
    /// Candidates and the integrated trajectory.
    pub selection: Selection,
}

impl ThinkOutput {
    /// First junction time of the integrated trajectory, s.
    pub fn first_junction_s(&self) -> f64 {
        self.selection.integrated.first_junction_s
    }
}

/// The whole think of Algorithm 2 for `job`: intended trajectory, candidates, selection,
/// integration. With [`IntendedStart::Stitched`] the intended plan starts at `t0 + t_think`, and
/// when it starts from the exact state it is the splice ([`stitched_selection`]); otherwise (a
/// relaxed start, a colliding trajectory, or [`IntendedStart::AtEvent`]) the connectors are
/// sampled and selected. `deadline` is the job's deadline as the worker converted it (handed to
/// the planner's solvers); `cancelled` is polled between stages.
pub fn think<P: SplicePlanner + ?Sized>(
    planner: &P,
    job: &Job,
    deadline: Option<Instant>,
    cancelled: &(dyn Fn() -> bool + Sync),
) -> Result<ThinkOutput, SpliceError> {
    // The stages aim at a deadline `FINISH_RESERVE` early, so that a think out of time still
    // hands its best verified candidate back before the job's deadline.
    let deadline = deadline.map(|d| d.checked_sub(FINISH_RESERVE).unwrap_or(d));
    let t_intended = Instant::now();
    let t_stitch_s = stitch_time_s(&job.current, job.t0_s, job.sampling.t_think_s);
    let (plan, start_s) = match job.sampling.intended_start {
        IntendedStart::AtEvent => (plan_intended::<P> as PlanIntended<P>, job.t0_s),
        IntendedStart::Stitched => (plan_intended_stitched::<P> as PlanIntended<P>, t_stitch_s),
    };
    let intended = plan(
        planner,
        &job.current,
        start_s,
        &job.via,
        job.goal,
        &job.obstacles,
        &job.bounds,
        deadline,
    )?;
    let intended_ms = t_intended.elapsed().as_secs_f64() * 1e3;
    if cancelled() {
        return Err(SpliceError::Cancelled { stage: "intended" });
    }
    let t_connectors = Instant::now();
    // Stitched from the exact state, the intended trajectory is the splice.
    let stitched = (job.sampling.intended_start == IntendedStart::Stitched
        && intended.start == StartRelaxation::Exact)
        .then(|| {
            stitched_selection(
                planner,
                &job.current,
                &intended.trajectory,
                t_stitch_s,
                &job.obstacles,
                &job.bounds,
            )
        })
        .flatten();
    let selection = match stitched {
        Some(selection) => selection,
        None => {
            let arrival_s = first_via_planned(&job.via, &intended.via_adjustment)
                .and_then(|p| arrival_time_s(&intended.trajectory, [p.x, p.y]));
            select(
                planner,
                &job.current,
                &intended.trajectory,
                job.t0_s,
                arrival_s,
                &job.sampling,
                &job.obstacles,
                &job.bounds,
                deadline,
                cancelled,
            )?
        }
    };
    Ok(ThinkOutput {
        intended_ms,
        connectors_ms: t_connectors.elapsed().as_secs_f64() * 1e3,
        intended_start: intended.start,
        via_adjustment: intended.via_adjustment,
        intended: intended.trajectory,
        selection,
    })
}

/// [`plan_intended`] and [`plan_intended_stitched`], which differ only in where they start.
type PlanIntended<P> = fn(
    &P,
    &Trajectory,
    f64,
    &[Pose],
    Pose,
    &[Obstacle],
    &Bounds,
    Option<Instant>,
) -> Result<super::intended::Intended, SpliceError>;

/// The first pose the intended plan was planned through: the job's first via pose, as the push
/// rule moved it, or the next one when the push dropped it.
fn first_via_planned(via: &[Pose], adjustment: &ViaAdjustment) -> Option<Pose> {
    match adjustment {
        ViaAdjustment::Kept => via.first().copied(),
        ViaAdjustment::Pushed { to, .. } => Some(*to),
        ViaAdjustment::Dropped { .. } => via.get(1).copied(),
    }
}
/// How much earlier than the job's deadline the think's stages stop (the intended plan and the
/// connector OCPs get the earlier instant; selection returns the best verified candidate found
/// by then): room for the last candidates' collision checks and integration.
pub const FINISH_RESERVE: Duration = Duration::from_millis(20);

/// Why a job produced nothing to adopt.
#[derive(Debug, thiserror::Error)]
pub enum ThinkError {
    /// A newer job arrived before or while this one ran.
    #[error("job version {version} superseded by version {latest}")]
    Superseded {
        /// This job.
        version: u64,
        /// The newest submitted version.
        latest: u64,
    },
    /// The job ran past its deadline; the current trajectory is kept.
    #[error("job version {version} overran its deadline by {overrun_ms:.1} ms")]
    DeadlineExceeded {
        /// This job.
        version: u64,
        /// How late, ms.
        overrun_ms: f64,
    },
    /// The splice itself failed.
    #[error("job version {version}: splice failed")]
    Splice {
        /// This job.
        version: u64,
        /// The splice failure.
        #[source]
        source: SpliceError,
    },
}

/// A result sent back by the worker.
#[derive(Debug)]
pub struct ThinkReport<T> {
    /// Version of the job.
    pub version: u64,
    /// Measured think time (worker pick-up to result), ms; 0 for jobs skipped unrun.
    pub think_ms: f64,
    /// The result.
    pub outcome: Result<T, ThinkError>,
}

/// Cancellation state of a running job: a newer version or a passed deadline.
#[derive(Debug, Clone)]
pub struct CancelToken {
    version: u64,
    latest: Arc<AtomicU64>,
    deadline: Option<Instant>,
}

impl CancelToken {
    /// The job's deadline as a wall-clock instant (converted at submission).
    pub fn deadline(&self) -> Option<Instant> {
        self.deadline
    }

    /// True when a newer job was submitted or the deadline passed.
    pub fn is_cancelled(&self) -> bool {
        self.latest.load(Ordering::Acquire) > self.version
            || self.deadline.is_some_and(|d| Instant::now() > d)
    }
}

/// Why a submission was refused.
#[derive(Debug, thiserror::Error)]
pub enum SubmitError {
    /// Versions must increase strictly.
    #[error("job version {version} is not newer than the last submitted version {latest}")]
    StaleVersion {
        /// Offered version.
        version: u64,
        /// Last submitted version.
        latest: u64,
    },
    /// The worker thread is gone.
    #[error("the think worker has stopped")]
    WorkerStopped,
}

/// The asynchronous think worker: one thread (plus whatever pool the think closure uses).
pub struct ThinkWorker<T: Send + 'static> {
    jobs: Option<Sender<(Job, Option<Instant>)>>,
    results: Receiver<ThinkReport<T>>,
    latest: Arc<AtomicU64>,
    handle: Option<JoinHandle<()>>,
}

impl<T: Send + 'static> ThinkWorker<T> {
    /// Starts the worker thread running `think_fn` for each job.
    pub fn spawn<F>(mut think_fn: F) -> std::io::Result<Self>
    where
        F: FnMut(&Job, &CancelToken) -> Result<T, SpliceError> + Send + 'static,
    {
        let (job_tx, job_rx) = mpsc::channel::<(Job, Option<Instant>)>();
        let (res_tx, res_rx) = mpsc::channel::<ThinkReport<T>>();
        let latest = Arc::new(AtomicU64::new(0));
        let latest_w = Arc::clone(&latest);
        let handle = std::thread::Builder::new()
            .name("think".into())
            .spawn(move || {
                while let Ok((mut job, mut deadline)) = job_rx.recv() {
                    // Take the newest queued job; answer the skipped ones.
                    loop {
                        match job_rx.try_recv() {
                            Ok((newer, newer_deadline)) => {
                                let skipped = std::mem::replace(&mut job, newer);
                                deadline = newer_deadline;
                                let report = ThinkReport {
                                    version: skipped.version,
                                    think_ms: 0.0,
                                    outcome: Err(ThinkError::Superseded {
                                        version: skipped.version,
                                        latest: job.version,
                                    }),
                                };
                                if res_tx.send(report).is_err() {
                                    return;
                                }
                            }
                            Err(TryRecvError::Empty) => break,
                            Err(TryRecvError::Disconnected) => break,
                        }
                    }
                    let token = CancelToken {
                        version: job.version,
                        latest: Arc::clone(&latest_w),
                        deadline,
                    };
                    let started = Instant::now();
                    let result = think_fn(&job, &token);
                    let finished = Instant::now();
                    let think_ms = (finished - started).as_secs_f64() * 1e3;
                    let newest = latest_w.load(Ordering::Acquire);
                    let outcome = if newest > job.version {
                        Err(ThinkError::Superseded {
                            version: job.version,
                            latest: newest,
                        })
                    } else if let Some(d) = deadline.filter(|&d| finished > d) {
                        Err(ThinkError::DeadlineExceeded {
                            version: job.version,
                            overrun_ms: (finished - d).as_secs_f64() * 1e3,
                        })
                    } else {
                        result.map_err(|source| ThinkError::Splice {
                            version: job.version,
                            source,
                        })
                    };
                    tracing::debug!(
                        version = job.version,
                        think_ms,
                        ok = outcome.is_ok(),
                        "think done"
                    );
                    let report = ThinkReport {
                        version: job.version,
                        think_ms,
                        outcome,
                    };
                    if res_tx.send(report).is_err() {
                        return;
                    }
                }
            })?;
        Ok(Self {
            jobs: Some(job_tx),
            results: res_rx,
            latest,
            handle: Some(handle),
        })
    }

    /// Queues a job submitted at `now_ns` of the submitter's clock (the clock of
    /// `job.deadline_ns`); it supersedes every older one. The deadline becomes the instant
    /// `deadline_ns - now_ns` from now. Never blocks.
    pub fn submit(&self, now_ns: u64, job: Job) -> Result<(), SubmitError> {
        let latest = self.latest.load(Ordering::Acquire);
        if job.version <= latest {
            return Err(SubmitError::StaleVersion {
                version: job.version,
                latest,
            });
        }
        let deadline = job
            .deadline_ns
            .map(|d| Instant::now() + Duration::from_nanos(d.saturating_sub(now_ns)));
        self.latest.store(job.version, Ordering::Release);
        self.jobs
            .as_ref()
            .ok_or(SubmitError::WorkerStopped)?
            .send((job, deadline))
            .map_err(|_| SubmitError::WorkerStopped)
    }

    /// The newest submitted version (0 before the first).
    pub fn latest_version(&self) -> u64 {
        self.latest.load(Ordering::Acquire)
    }

    /// A finished report, if any (non-blocking).
    pub fn try_recv(&self) -> Option<ThinkReport<T>> {
        self.results.try_recv().ok()
    }

    /// Waits up to `timeout` for a report (offline use, tests).
    pub fn recv_timeout(&self, timeout: Duration) -> Option<ThinkReport<T>> {
        self.results.recv_timeout(timeout).ok()
    }
}

impl<T: Send + 'static> Drop for ThinkWorker<T> {
    fn drop(&mut self) {
        // Closing the job channel ends the worker loop after its current job.
        self.jobs.take();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// What the control loop does with a report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Adoption {
    /// Switch to the integrated trajectory now.
    Adopt,
    /// A newer job is outstanding: drop this result.
    DiscardSuperseded {
        /// Report version.
        version: u64,
        /// Newest submitted version.
        latest: u64,
    },
    /// The vehicle is already past the first junction: drop it (and maybe re-request).
    DiscardJunctionBehind {
        /// First junction time, s.
        junction_s: f64,
        /// Vehicle time, s.
        now_s: f64,
    },
}

/// The adoption rule: adopt only the newest version, and only while its first junction is still
/// strictly ahead of the vehicle (`junction_s > now_s`).
pub fn decide_adoption(version: u64, latest: u64, first_junction_s: f64, now_s: f64) -> Adoption {
    if version < latest {
        return Adoption::DiscardSuperseded { version, latest };
    }
    if first_junction_s.is_nan() || now_s.is_nan() || first_junction_s <= now_s {
        return Adoption::DiscardJunctionBehind {
            junction_s: first_junction_s,
            now_s,
        };
    }
    Adoption::Adopt
}

/// Runs [`think`] with `planner` inside a rayon pool of `threads` threads: the closure for
/// [`ThinkWorker::spawn`] used by the slave and the offline tools.
pub fn planner_think_fn<P>(
    planner: P,
    threads: usize,
) -> Result<
    impl FnMut(&Job, &CancelToken) -> Result<ThinkOutput, SpliceError> + Send + 'static,
    rayon::ThreadPoolBuildError,
>
where
    P: SplicePlanner + Send + 'static,
{
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .thread_name(|k| format!("think-{k}"))
        .build()?;
    Ok(move |job: &Job, token: &CancelToken| {
        pool.install(|| think(&planner, job, token.deadline(), &|| token.is_cancelled()))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner_api::test_support::{lerp_trajectory, LerpPlanner};
    use shared::state::FullState;

    fn job(version: u64, deadline_ns: Option<u64>) -> Job {
        let current = lerp_trajectory(
            FullState {
                v_mps: 1.0,
                ..FullState::at_rest(0.0, 0.0, 0.0)
            },
            FullState {
                v_mps: 1.0,
                ..FullState::at_rest(20.0, 0.0, 0.0)
            },
            60,
        );
        Job {
            version,
            t0_s: 1.0,
            current: Arc::new(current),
            via: vec![Pose {
                x: 10.0,
                y: 4.0,
                theta: 0.3,
            }],
            goal: Pose {
                x: 20.0,
                y: 0.0,
                theta: 0.0,
            },
            obstacles: Arc::new(Vec::new()),
            bounds: Bounds {
                x_min: -30.0,
                x_max: 30.0,
                y_min: -30.0,
                y_max: 30.0,
            },
            sampling: SamplingSettings {
                t_think_s: 0.5,
                ..SamplingSettings::default()
            },
            deadline_ns,
        }
    }

    const WAIT: Duration = Duration::from_secs(10);

    #[test]
    fn a_real_think_runs_on_the_worker_and_is_adopted_while_the_junction_is_ahead() {
        let f = planner_think_fn(LerpPlanner::default(), 2).unwrap();
        let w = ThinkWorker::spawn(f).unwrap();
        w.submit(0, job(1, None)).unwrap();
        let r = w.recv_timeout(WAIT).unwrap();
        assert_eq!(r.version, 1);
        let out = r.outcome.unwrap();
        let tj = out.first_junction_s();
        assert!(tj >= 1.5);
        assert_eq!(
            decide_adoption(1, w.latest_version(), tj, 1.2),
            Adoption::Adopt
        );
    }

    #[test]
    fn a_result_whose_junction_is_behind_the_vehicle_is_discarded() {
        assert_eq!(
            decide_adoption(3, 3, 2.0, 2.5),
            Adoption::DiscardJunctionBehind {
                junction_s: 2.0,
                now_s: 2.5
            }
        );
        assert!(matches!(
            decide_adoption(3, 3, 2.0, 2.0),
            Adoption::DiscardJunctionBehind { .. }
        ));
        assert_eq!(decide_adoption(3, 3, 2.0, 1.99), Adoption::Adopt);
    }

    #[test]
    fn a_superseded_jobs_result_is_discarded() {
        // The first job blocks until the test has submitted the second one.
        let (gate_tx, gate_rx) = mpsc::channel::<()>();
        let w = ThinkWorker::spawn(move |job: &Job, token: &CancelToken| {
            if job.version == 1 {
                let _ = gate_rx.recv_timeout(WAIT);
                assert!(token.is_cancelled());
            }
            Ok(job.version)
        })
        .unwrap();
        w.submit(0, job(1, None)).unwrap();
        // Job 1 is running (or about to): either way version 2 supersedes it.
        w.submit(0, job(2, None)).unwrap();
        gate_tx.send(()).unwrap();
        let r1 = w.recv_timeout(WAIT).unwrap();
        assert_eq!(r1.version, 1);
        assert!(matches!(
            r1.outcome,
            Err(ThinkError::Superseded {
                version: 1,
                latest: 2
            })
        ));
        let r2 = w.recv_timeout(WAIT).unwrap();
        assert_eq!((r2.version, r2.outcome.unwrap()), (2, 2));
        // The control side refuses an old version even if it had succeeded.
        assert!(matches!(
            decide_adoption(1, w.latest_version(), 10.0, 0.0),
            Adoption::DiscardSuperseded { .. }
        ));
        assert!(matches!(
            w.submit(0, job(2, None)),
            Err(SubmitError::StaleVersion { .. })
        ));
    }

    #[test]
    fn queued_older_jobs_are_skipped_unrun() {
        let (gate_tx, gate_rx) = mpsc::channel::<()>();
        let (started_tx, started_rx) = mpsc::channel::<()>();
        let ran = Arc::new(std::sync::Mutex::new(Vec::new()));
        let ran_w = Arc::clone(&ran);
        let w = ThinkWorker::spawn(move |job: &Job, _t: &CancelToken| {
            if job.version == 1 {
                let _ = started_tx.send(());
                let _ = gate_rx.recv_timeout(WAIT);
            }
            ran_w.lock().map(|mut v| v.push(job.version)).ok();
            Ok(())
        })
        .unwrap();
        w.submit(0, job(1, None)).unwrap();
        started_rx.recv_timeout(WAIT).unwrap();
        for v in 2..=4 {
            w.submit(0, job(v, None)).unwrap();
        }
        gate_tx.send(()).unwrap();
        let versions: Vec<(u64, bool)> = (0..4)
            .map(|_| {
                let r = w.recv_timeout(WAIT).unwrap();
                (r.version, r.outcome.is_ok())
            })
            .collect();
        assert_eq!(
            versions,
            vec![(1, false), (2, false), (3, false), (4, true)]
        );
        assert_eq!(*ran.lock().unwrap(), vec![1, 4]);
    }

    #[test]
    fn a_deadline_overrun_cancels_and_keeps_the_current_trajectory() {
        let w = ThinkWorker::spawn(|job: &Job, token: &CancelToken| {
            while !token.is_cancelled() {
                std::thread::sleep(Duration::from_millis(1));
            }
            Ok(job.version)
        })
        .unwrap();
        let submitted = Instant::now();
        w.submit(1_000, job(1, Some(1_000 + 30_000_000))).unwrap();
        let r = w.recv_timeout(WAIT).unwrap();
        match r.outcome {
            Err(ThinkError::DeadlineExceeded {
                version: 1,
                overrun_ms,
            }) => {
                assert!(overrun_ms >= 0.0)
            }
            other => panic!("unexpected {other:?}"),
        }
        // The worker only gave up once the deadline had passed.
        assert!(submitted.elapsed() >= Duration::from_millis(30) && r.think_ms > 0.0);
    }

    #[test]
    fn a_stitched_job_splices_the_intended_trajectory_at_t0_plus_t_think_without_a_connector() {
        let mut j = job(1, None);
        j.sampling.intended_start = IntendedStart::Stitched;
        let planner = LerpPlanner::default();
        let out = think(&planner, &j, None, &|| false).unwrap();
        let t_stitch = j.t0_s + j.sampling.t_think_s;
        assert!((out.first_junction_s() - t_stitch).abs() < 1e-12);
        assert_eq!(out.intended_start, StartRelaxation::Exact);
        let sel = &out.selection;
        assert_eq!(sel.candidates.len(), 1);
        assert!(sel.candidates[0].stitched && sel.connectors[0].is_none());
        assert_eq!(
            sel.integrated.second_junction_s,
            sel.integrated.first_junction_s
        );
        // The original's own samples before the stitch, the intended's from it on.
        let traj = &sel.integrated.trajectory;
        let k = traj
            .samples
            .iter()
            .position(|s| s.t_s >= t_stitch - 1e-9)
            .unwrap();
        assert!(k > 0 && traj.samples[k - 1].t_s < t_stitch);
        assert_eq!(&traj.samples[..k], &j.current.samples[..k]);
        assert_eq!(&traj.samples[k..], &out.intended.samples[..]);
        // The stitch is the original's exact state there (between two of its nodes).
        let jn = crate::candidates::junction_at(&j.current, t_stitch, planner.vehicle.wheelbase_m)
            .unwrap();
        assert!(!jn.at_node);
        assert!(crate::integrate::full_state_jump(&jn.sample, &traj.samples[k]) <= 1e-12);
        // At the event the same job is a connector from the original to a later intended node.
        let at_event = think(&planner, &job(1, None), None, &|| false).unwrap();
        assert!(at_event.selection.candidates.len() > 1);
        assert!(!at_event.selection.chosen_report().stitched);
        assert!(at_event.selection.connectors[at_event.selection.chosen].is_some());
    }

    #[test]
    fn a_stitched_intended_trajectory_that_collides_falls_back_to_the_connectors() {
        let mut j = job(1, None);
        j.sampling.intended_start = IntendedStart::Stitched;
        // The stand-in's intended trajectory ignores obstacles and crosses this wall within
        // `INTENDED_SEAM_S` of the stitch (near x = 1.5): the stitched candidate is refused and
        // the N_orig x N_int connectors are sampled (and rejected too).
        j.obstacles = Arc::new(vec![Obstacle {
            vertices: vec![[2.0, -20.0], [2.3, -20.0], [2.3, 20.0], [2.0, 20.0]],
        }]);
        match think(&LerpPlanner::default(), &j, None, &|| false) {
            Err(SpliceError::AllCandidatesRejected { total, .. }) => {
                assert_eq!(total, j.sampling.n_original * j.sampling.n_intention)
            }
            other => panic!("unexpected {:?}", other.map(|_| ())),
        }
    }

    #[test]
    fn a_stitch_past_the_current_trajectorys_end_is_its_end() {
        let mut j = job(1, None);
        j.sampling.intended_start = IntendedStart::Stitched;
        let end_s = j.current.end_time_s();
        j.t0_s = end_s - 0.1;
        let out = think(&LerpPlanner::default(), &j, None, &|| false).unwrap();
        assert!((out.first_junction_s() - end_s).abs() < 1e-12);
        assert!(out.selection.chosen_report().stitched);
    }

    #[test]
    fn all_candidates_colliding_comes_back_as_a_typed_failure() {
        let f = planner_think_fn(LerpPlanner::default(), 2).unwrap();
        let w = ThinkWorker::spawn(f).unwrap();
        let mut j = job(1, None);
        // A wall across the road after the junction window blocks every connector.
        j.obstacles = Arc::new(vec![Obstacle {
            vertices: vec![[4.5, -20.0], [5.0, -20.0], [5.0, 20.0], [4.5, 20.0]],
        }]);
        w.submit(0, j).unwrap();
        let r = w.recv_timeout(WAIT).unwrap();
        assert!(
            matches!(
                r.outcome,
                Err(ThinkError::Splice {
                    source: SpliceError::AllCandidatesRejected { .. },
                    ..
                })
            ),
            "{:?}",
            r.outcome.map(|_| ())
        );
    }
}
