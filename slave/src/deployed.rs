//! The fully wired session inside the deployed `slave` process (`slave --session`): the
//! [`Session`] step with the asynchronous think worker ([`WorkerThink`]) and the background MCAP
//! recorder ([`hsc_record::spawn_recorder`]).
//!
//! The session clock starts at the source stamp of the first operator command (master and slave
//! share CLOCK_MONOTONIC on one host), so the case's t0 (obstacle reveal, middle goals) is measured
//! from the moment the operator's joystick came alive. Until then the caller's direct-drive core
//! holds the vehicle still.
//!
//! The session's parameters and the HMM model are checked when the shell is built
//! ([`Wired::new`]), before the loop starts: a session that cannot start is reported once and
//! the process exits non-zero; it never falls back to direct drive.

use std::path::Path;

use anyhow::Context;
use hir::GaussianHmm;
use hsc_record::{spawn_recorder, RecordSender, RecorderThread};
use session::setup::{setup_case, CaseSetup, SetupOptions};
use session::think_port::{SessionPlanner, WorkerThink};
use session::{Session, SessionError};
use shared::config::Config;
use shared::link_stats::LinkStats;
use shared::messages::{OperatorCommand, VehicleState};
use shared::record::{LinkStatsRec, NullSink, Record, RecordSink};
use splice::corpus::{CorpusWriter, JobRecorder, JobSource};

/// Margin between a think's deadline and the vehicle reaching the splice's first junction, s.
pub const THINK_DEADLINE_MARGIN_S: f64 = 0.1;

/// Records queued between the loop and the writer thread.
pub const RECORD_QUEUE: usize = 16 * 1024;

/// A session not yet started (no command yet) or running.
pub struct Wired {
    setup: CaseSetup,
    model: GaussianHmm,
    session: Option<Session>,
    think: WorkerThink,
    recorder: Option<(RecordSender, RecorderThread)>,
    start_ns: u64,
}

impl Wired {
    /// Loads the case, the model and starts the think worker and the recorder.
    pub fn new(
        scenario: &Path,
        case_id: u32,
        config: &Config,
        hir_model: Option<&Path>,
        record: Option<&Path>,
        think_corpus: Option<&Path>,
    ) -> anyhow::Result<Self> {
        let model = GaussianHmm::load_or_shipped(hir_model).with_context(|| match hir_model {
            Some(p) => format!("cannot load the HMM model {}", p.display()),
            None => "cannot load the shipped HMM model".into(),
        })?;
        let mut setup = setup_case(&SetupOptions {
            scenario: Some(scenario.to_path_buf()),
            case_id,
            seed: config.seed,
            delay_fwd_ms: config.delay.master_to_slave.delay_ms,
            delay_back_ms: config.delay.slave_to_master.delay_ms,
            reveal: None,
            writer: "slave".into(),
        })?;
        setup.session.vehicle = config.vehicle;
        setup.session.dt_s = 1.0 / config.rates.slave_hz;
        setup.session.command_timeout_ns = config.command_timeout_ns();
        setup.session.intent.adaptation = config.intention.adapt.then(hir::AdaptOptions::default);
        // The deadline follows the splice's geometry (see `session`): the time until the
        // earliest junction minus this margin.
        setup.session.think.deadline_margin_s = Some(THINK_DEADLINE_MARGIN_S);
        // Fails here, once, with the reason, rather than at the first command.
        Session::new(setup.session.clone(), &model, 0).context("cannot start the session")?;
        let recorder = match think_corpus {
            Some(p) => Some(JobRecorder::new(
                CorpusWriter::create(p)?,
                JobSource {
                    case: case_id,
                    seed: config.seed,
                    delay_ms: config.delay.master_to_slave.delay_ms,
                    mode: "process".into(),
                },
                config.vehicle,
            )),
            None => None,
        };
        let think = WorkerThink::spawn_recording(
            SessionPlanner::with_planning(config.vehicle, &config.planning),
            2,
            recorder,
        )
        .context("cannot start the think worker")?;
        let recorder = match record {
            Some(p) => Some(spawn_recorder(p, RECORD_QUEUE)?),
            None => None,
        };
        Ok(Self {
            setup,
            model,
            session: None,
            think,
            recorder,
            start_ns: 0,
        })
    }

    /// One control step; `Ok(None)` until the first command started the session.
    /// `measured_rtt_ns` is the link's measured round trip when the shell has one (the
    /// session's operator timeout; `None`: twice the command age).
    pub fn step(
        &mut self,
        now_ns: u64,
        cmd: Option<&OperatorCommand>,
        measured_rtt_ns: Option<u64>,
    ) -> Result<Option<VehicleState>, SessionError> {
        if self.session.is_none() {
            let Some(c) = cmd else {
                return Ok(None);
            };
            let start_ns = c.stamp_ns.min(now_ns);
            self.start_ns = start_ns;
            self.session = Some(Session::new(
                self.setup.session.clone(),
                &self.model,
                start_ns,
            )?);
            if let Some((tx, _)) = &self.recorder {
                tx.push(start_ns, Record::Meta(Box::new(self.setup.meta.clone())));
            }
        }
        let Some(session) = self.session.as_mut() else {
            return Ok(None);
        };
        let mut null = NullSink;
        let sink: &mut dyn RecordSink = match self.recorder.as_mut() {
            Some((tx, _)) => tx,
            None => &mut null,
        };
        Ok(Some(session.step(
            now_ns,
            cmd,
            measured_rtt_ns,
            &mut self.think,
            sink,
        )))
    }

    /// The running session (none before the first command).
    pub fn session(&self) -> Option<&Session> {
        self.session.as_ref()
    }

    /// Commands older than `ns` are stale from the next step on (the two-host policy).
    pub fn set_command_timeout_ns(&mut self, ns: u64) {
        self.setup.session.command_timeout_ns = ns;
        if let Some(s) = self.session.as_mut() {
            s.set_command_timeout_ns(ns);
        }
    }

    /// Records the bridge's link statistics that arrived at `now_ns` with the command timeout
    /// they give (once the session started; nothing without `--record`).
    pub fn record_link_stats(&mut self, now_ns: u64, stats: &LinkStats, timeout_ns: u64) {
        if let (Some(_), Some((tx, _))) = (&self.session, &mut self.recorder) {
            let t_s = now_ns.saturating_sub(self.start_ns) as f64 * 1e-9;
            let rec = LinkStatsRec::new(t_s, stats, timeout_ns as f64 * 1e-6);
            tx.push(now_ns, Record::LinkStats(rec));
        }
    }

    /// Finishes the recording (call on exit, including after SIGINT/SIGTERM).
    pub fn finish(self) -> anyhow::Result<()> {
        if let Some((tx, th)) = self.recorder {
            drop(tx);
            let stats = th.finish()?;
            eprintln!(
                "slave: recording finished: {} records written, {} dropped",
                stats.written, stats.dropped
            );
        }
        Ok(())
    }
}
