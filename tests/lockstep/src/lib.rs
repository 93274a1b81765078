//! The lockstep simulation (`--sim`): one process drives the same step functions as the deployed
//! master and slave, `ScriptedOperator` -> `MasterCore` -> `DelayLine` -> [`Session`] ->
//! `DelayLine` -> back to the operator and `MasterCore`, on a simulated clock (no sleeping, no
//! threads: the think is computed synchronously by [`SimThink`] and released after a fixed
//! simulated latency). The same seed gives a bit-identical recording.
//!
//! Each master cycle also records the scripted operator's true intention
//! (`/hir/intention_truth`, stamped like the command the cycle sends), the ground truth the
//! report scores the decoded intention against.
//!
//! The case itself (configuration, session parameters, recording metadata) comes from
//! `session::setup`; [`operator_scene`] adds what the scripted operator sees of it.
//!
//! This crate is the only place where both sides' cores meet (`master-core`, `operator-model`
//! and `session`), so that neither the `slave` nor the `master` package depends on the other
//! side. Pure apart from writing the recording (`hsc-record`) when asked to.

use std::path::{Path, PathBuf};

use hir::GaussianHmm;
use hsc_record::{McapRecorder, RecordError};
use master_core::force_source::ForceSource;
use master_core::step::MasterCore;
use operator_model::operator::{OperatorParams, OperatorScene, OperatorView, ScriptedOperator};
use session::setup::{CaseSetup, SetupError};
use session::think_port::{SimThink, ThinkPort};
use session::{Session, SessionError};
use shared::delay_line::DelayLine;
use shared::delay_line::DelayLineError;
use shared::messages::{OperatorCommand, VehicleState, INTENTION_NONE};
use shared::record::{IntentionTruthRec, LoopStatsRec, Record};
use splice::SplicePlanner;

/// Options of a lockstep run.
#[derive(Debug, Clone)]
pub struct SimOptions {
    /// Longest simulated time, s.
    pub max_duration_s: f64,
    /// The run ends this long after the vehicle came to rest at the end of its trajectory, s.
    pub settle_s: f64,
    /// Simulated think latency, s (the vehicle keeps driving the current trajectory meanwhile).
    pub think_latency_s: f64,
    /// Where to write the MCAP recording (none: records are returned only).
    pub recording: Option<PathBuf>,
    /// The scripted operator's parameters (tests give an operator that never reacts, a slower
    /// one, ...).
    pub operator: OperatorParams,
}

impl Default for SimOptions {
    fn default() -> Self {
        Self {
            max_duration_s: 90.0,
            settle_s: 1.0,
            think_latency_s: 0.5,
            recording: None,
            operator: OperatorParams::default(),
        }
    }
}

/// Why a lockstep run failed.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The case could not be set up.
    #[error(transparent)]
    Setup(#[from] SetupError),
    /// The recording failed.
    #[error(transparent)]
    Record(#[from] RecordError),
    /// A delay line refused its profile.
    #[error("simulation: delay line")]
    DelayLine(#[from] DelayLineError),
    /// The session could not start.
    #[error("simulation: the session could not start")]
    Session(#[from] SessionError),
    /// A simulation option is out of range.
    #[error("simulation: {name} = {value}: {reason}")]
    InvalidOption {
        /// Option name.
        name: &'static str,
        /// Offered value.
        value: f64,
        /// What is wrong.
        reason: &'static str,
    },
}

/// The result of a lockstep run.
#[derive(Debug)]
pub struct SimOutcome {
    /// Every record, in order (also in the recording when one was written).
    pub records: Vec<(u64, Record)>,
    /// Simulated duration, s.
    pub duration_s: f64,
    /// Session counters.
    pub stats: session::SessionStats,
    /// The recording file, when one was written.
    pub recording: Option<PathBuf>,
}

/// First simulated instant, ns (non-zero so "no time yet" stays distinguishable).
pub const SIM_START_NS: u64 = 1_000_000_000;

/// Runs one case in lockstep with the simulated think ([`SimThink`], latency
/// `opts.think_latency_s`).
pub fn run<P: SplicePlanner>(
    setup: &CaseSetup,
    model: &GaussianHmm,
    planner: P,
    opts: &SimOptions,
) -> Result<SimOutcome, SimError> {
    if !(opts.think_latency_s.is_finite() && opts.think_latency_s >= 0.0) {
        return Err(SimError::InvalidOption {
            name: "think_latency_s",
            value: opts.think_latency_s,
            reason: "must be a finite, non-negative time",
        });
    }
    let mut think = SimThink::new(planner, opts.think_latency_s);
    run_with_think(setup, model, &mut think, opts)
}

/// Runs one case in lockstep with any [`ThinkPort`] (deterministic as long as the port is;
/// tests inject failing or slow thinks here). `opts.think_latency_s` is not used.
pub fn run_with_think(
    setup: &CaseSetup,
    model: &GaussianHmm,
    think: &mut dyn ThinkPort,
    opts: &SimOptions,
) -> Result<SimOutcome, SimError> {
    let cfg = &setup.config;
    let period_ns = cfg.rates.slave_period_ns();
    let cap = 1024;
    let mut fwd: DelayLine<OperatorCommand> =
        DelayLine::new(cfg.delay.master_to_slave, cap, setup.seed.wrapping_add(1))?;
    let mut back: DelayLine<VehicleState> =
        DelayLine::new(cfg.delay.slave_to_master, cap, setup.seed.wrapping_add(2))?;
    let mut master = MasterCore::new(cfg);
    let mut operator = ScriptedOperator::new(operator_scene(setup), opts.operator, setup.seed);
    let mut session = Session::new(setup.session.clone(), model, SIM_START_NS)?;
    let recorder = match &opts.recording {
        Some(p) => Some(McapRecorder::create(p)?),
        None => None,
    };
    let mut records: Vec<(u64, Record)> = Vec::with_capacity(64 * 1024);
    records.push((SIM_START_NS, Record::Meta(Box::new(setup.meta.clone()))));
    let max_cycles = (opts.max_duration_s * 1e9 / period_ns as f64).ceil() as u64;
    let settle_cycles = (opts.settle_s * 1e9 / period_ns as f64).ceil() as u64;
    let mut at_rest_cycles = 0u64;
    let mut k = 0u64;
    while k < max_cycles {
        let now = SIM_START_NS + k * period_ns;
        // Master side: the delayed vehicle state, the operator's hand, the master step.
        let mut delivered_state = None;
        while let Some(r) = back.pop_due(now) {
            delivered_state = Some(r.item);
        }
        if let Some(s) = delivered_state {
            operator.observe(OperatorView::from(&s.state));
        }
        let force = operator.read(now);
        let (cmd, cue) = master.step(now, force, delivered_state.as_ref());
        operator.send_cue(cue, now);
        // The ground truth beside the command: what the operator meant with this force.
        records.push((
            now,
            Record::IntentionTruth(IntentionTruthRec {
                t_s: (now - SIM_START_NS) as f64 * 1e-9,
                stamp_ns: cmd.stamp_ns,
                seq: cmd.seq,
                sector: operator
                    .true_intention()
                    .map_or(INTENTION_NONE, |k| k as u32),
            }),
        ));
        fwd.push(cmd, cmd.stamp_ns);
        // Slave side.
        let mut delivered_cmd = None;
        while let Some(r) = fwd.pop_due(now) {
            delivered_cmd = Some(r.item);
        }
        // One host, one clock: the session measures the round trip from the command age.
        let state = session.step(now, delivered_cmd.as_ref(), None, think, &mut records);
        back.push(state, state.stamp_ns);
        if k.is_multiple_of(50) {
            records.push((
                now,
                Record::LoopStats(LoopStatsRec {
                    t_s: (now - SIM_START_NS) as f64 * 1e-9,
                    cycles: k + 1,
                    missed_periods: 0,
                    lateness_max_us: 0.0,
                    work_max_us: 0.0,
                    dropped_records: 0,
                }),
            ));
        }
        // End: at rest at the end of an adopted trajectory for `settle_s`, with no think
        // outstanding (a correction of the arrival may be on its way).
        let at_end = session
            .trajectory()
            .is_some_and(|t| session.tau_s() >= t.end_time_s() - 1e-9);
        let thinking = state.planner_status == shared::messages::planner_status::THINKING;
        if at_end && !thinking && state.state.v_mps.abs() < 1e-3 {
            at_rest_cycles += 1;
            if at_rest_cycles >= settle_cycles {
                k += 1;
                break;
            }
        } else {
            at_rest_cycles = 0;
        }
        k += 1;
    }
    if let Some(mut r) = recorder {
        for (t, rec) in &records {
            r.write(*t, rec)?;
        }
        r.finish()?;
    }
    Ok(SimOutcome {
        duration_s: k as f64 * period_ns as f64 * 1e-9,
        stats: session.stats(),
        records,
        recording: opts.recording.clone(),
    })
}

/// The scripted operator's view of a case: goal, middle goals, t0 and the obstacles revealed at
/// t0 (those of the setup's recording metadata).
pub fn operator_scene(setup: &CaseSetup) -> OperatorScene {
    let case = &setup.case;
    let reveal = &setup.meta.revealed_at_t0;
    OperatorScene {
        case_id: case.id,
        t0_s: case.t0_s,
        goal_xy_m: [case.goal.x, case.goal.y],
        middle_goals_xy_m: case.middle_goals.iter().map(|p| [p.x, p.y]).collect(),
        revealed_obstacles: reveal
            .iter()
            .map(|&k| case.obstacles[k].vertices.clone())
            .collect(),
    }
}

/// Runs a case and writes its recording to `path` (helper for the CLI and tests).
pub fn run_to_file<P: SplicePlanner>(
    setup: &CaseSetup,
    model: &GaussianHmm,
    planner: P,
    path: &Path,
) -> Result<SimOutcome, SimError> {
    run(
        setup,
        model,
        planner,
        &SimOptions {
            recording: Some(path.to_path_buf()),
            ..SimOptions::default()
        },
    )
}
