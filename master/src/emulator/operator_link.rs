//! The closed-loop scripted operator behind the emulated joystick: the [`ScriptedOperator`]
//! sees what an operator would see (the vehicle state on its "screen", delayed like the link,
//! the scene, the obstacles revealed at t0) and its hand force drives the emulated stick.
//!
//! The screen is a subscriber of the project's `VehicleState` service (same `--iox-prefix` as
//! master and slave) behind a [`shared::delay_line::DelayLine`] with the link's slave -> master
//! delay. The operator's clock starts when the session does: the slave starts its session at
//! the first operator command, so the first state that applied a command, stamped `s`, gives
//! the origin `s - forward delay` (master and slave share `CLOCK_MONOTONIC` on one host). Until
//! then the hand rests (zero force), which is what the operator does before the plan exists.
//!
//! The operator knows what it means: [`OperatorLink::true_intention`] gives the sector it aims
//! at, and [`TruthLog`] writes it per force sample into the truth side log of the run folder
//! (`joystick-emu --truth-log FILE`): JSON lines of [`IntentionTruthLine`] (`t_ns` the local
//! monotonic time of the sample, `command_stamp_ns` always `null` here because the master
//! stamps its command only after reading the sample, `sector` the sector index, 0 = rightmost,
//! or `null` while the stick is released or the session has not started). The report joins it
//! by time with the slave's decoded intention (`report::live_intention`); it never goes on the
//! wire.

use std::io::Write;
use std::path::PathBuf;

use hsc_ipc::node::{IpcError, IpcNode, LinkReceiver};
use hsc_ipc::qos::link_qos;
use operator_model::operator::{OperatorParams, OperatorScene, OperatorView, ScriptedOperator};
use shared::config::Config;
use shared::delay_line::DelayProfile;
use shared::link::VEHICLE_STATE_SERVICE;
use shared::messages::VehicleState;
use shared::record::IntentionTruthLine;
use shared::scenario::{Case, Scenario, ScenarioError};

/// What the closed-loop operator needs.
#[derive(Debug, Clone, PartialEq)]
pub struct OperatorLinkSpec {
    /// Scenario file (the `scenarios/paper.toml` format); `None`: the built-in paper scenarios
    /// (`shared::scenario::PAPER_SCENARIO_TOML`).
    pub scenario: Option<PathBuf>,
    /// Case id within it.
    pub case_id: u32,
    /// Indices of the obstacles revealed at t0 (the operator sees them from then on).
    pub reveal: Vec<usize>,
    /// iceoryx2 prefix of the master and slave.
    pub iox_prefix: String,
    /// Delay of the operator's screen (the slave -> master link).
    pub screen_delay: DelayProfile,
    /// Delay of the master -> slave link (places the session's start), ms.
    pub forward_delay_ms: f64,
    /// Seed of the hand noise and of the screen's delay line.
    pub seed: u64,
    /// Operator behaviour.
    pub params: OperatorParams,
}

/// Why the closed-loop operator could not start.
#[derive(Debug, thiserror::Error)]
pub enum OperatorLinkError {
    /// The scenario file is unusable or lacks the case.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The iceoryx2 subscriber could not be created.
    #[error("operator screen (VehicleState subscriber, prefix {prefix:?}): {source}")]
    Ipc {
        /// iceoryx2 prefix.
        prefix: String,
        /// Underlying error.
        source: IpcError,
    },
    /// The truth side log could not be created or written.
    #[error("intention truth log {path}: {source}")]
    TruthLog {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// An option is out of range.
    #[error("operator: {field} = {value}: {message}")]
    Invalid {
        /// Option.
        field: &'static str,
        /// Offered value.
        value: String,
        /// What is wrong.
        message: String,
    },
}

/// The operator's view of a case: goal, middle goals, t0 and the revealed obstacles.
pub fn scene_of(case: &Case, reveal: &[usize]) -> Result<OperatorScene, OperatorLinkError> {
    let mut revealed_obstacles = Vec::with_capacity(reveal.len());
    for &k in reveal {
        let o = case
            .obstacles
            .get(k)
            .ok_or_else(|| OperatorLinkError::Invalid {
                field: "reveal",
                value: k.to_string(),
                message: format!("case {} has {} obstacles", case.id, case.obstacles.len()),
            })?;
        revealed_obstacles.push(o.vertices.clone());
    }
    Ok(OperatorScene {
        case_id: case.id,
        t0_s: case.t0_s,
        goal_xy_m: [case.goal.x, case.goal.y],
        middle_goals_xy_m: case.middle_goals.iter().map(|p| [p.x, p.y]).collect(),
        revealed_obstacles,
    })
}

/// The closed-loop operator (see the module doc).
pub struct OperatorLink {
    operator: ScriptedOperator,
    receiver: LinkReceiver<VehicleState>,
    _node: IpcNode,
    forward_delay_ns: u64,
    origin_ns: Option<u64>,
    states_seen: u64,
    receive_errors: u64,
}

impl OperatorLink {
    /// Loads the case and subscribes to the vehicle state.
    pub fn open(spec: &OperatorLinkSpec) -> Result<Self, OperatorLinkError> {
        if !(spec.forward_delay_ms.is_finite() && spec.forward_delay_ms >= 0.0) {
            return Err(OperatorLinkError::Invalid {
                field: "forward_delay_ms",
                value: spec.forward_delay_ms.to_string(),
                message: "must be a finite delay >= 0".into(),
            });
        }
        let scenario = Scenario::load_or_paper(spec.scenario.as_deref())?;
        let case = scenario.case(spec.case_id)?;
        let scene = scene_of(case, &spec.reveal)?;
        let ipc = |source| OperatorLinkError::Ipc {
            prefix: spec.iox_prefix.clone(),
            source,
        };
        let node = IpcNode::new(&spec.iox_prefix, "operator").map_err(ipc)?;
        let config = Config::default();
        let receiver = node
            .receiver::<VehicleState>(
                VEHICLE_STATE_SERVICE,
                &link_qos(&config.link, config.rates.slave_hz),
                spec.screen_delay,
                spec.seed ^ 0x5eed_0003,
            )
            .map_err(ipc)?;
        Ok(Self {
            operator: ScriptedOperator::new(scene, spec.params, spec.seed),
            receiver,
            _node: node,
            forward_delay_ns: (spec.forward_delay_ms * 1e6) as u64,
            origin_ns: None,
            states_seen: 0,
            receive_errors: 0,
        })
    }

    /// The hand force `(f1, f2)`, N, at monotonic time `now_ns`: takes the states now due on
    /// the screen, shows the newest to the operator, advances it.
    pub fn force(&mut self, now_ns: u64) -> (f64, f64) {
        if self.receiver.pump().is_err() {
            self.receive_errors += 1;
        }
        let mut newest = None;
        while let Some(r) = self.receiver.pop_due(now_ns) {
            newest = Some(*r.item.payload());
        }
        if let Some(s) = newest {
            self.states_seen += 1;
            if self.origin_ns.is_none() && s.applied_command_seq != u64::MAX {
                self.origin_ns = Some(s.stamp_ns.saturating_sub(self.forward_delay_ns));
            }
            self.operator.observe(OperatorView::from(&s.state));
        }
        match self.origin_ns {
            Some(o) => self
                .operator
                .force_at(now_ns.saturating_sub(o) as f64 * 1e-9),
            None => (0.0, 0.0),
        }
    }

    /// Vehicle states shown so far.
    pub fn states_seen(&self) -> u64 {
        self.states_seen
    }

    /// Failed receive calls.
    pub fn receive_errors(&self) -> u64 {
        self.receive_errors
    }

    /// Whether the session's start has been seen.
    pub fn started(&self) -> bool {
        self.origin_ns.is_some()
    }

    /// The operator's true intention behind the last force: the sector it aims at, `None`
    /// while the stick is released or before the session started.
    pub fn true_intention(&self) -> Option<usize> {
        self.origin_ns.and(self.operator.true_intention())
    }
}

/// The truth side log (see the module doc): one [`IntentionTruthLine`] per force sample,
/// buffered. A write error is kept (the stick keeps running) and returned by
/// [`TruthLog::finish`].
pub struct TruthLog {
    path: PathBuf,
    out: std::io::BufWriter<std::fs::File>,
    lines: u64,
    error: Option<std::io::Error>,
}

impl TruthLog {
    /// Creates (truncates) the log at `path`.
    pub fn create(path: &std::path::Path) -> Result<Self, OperatorLinkError> {
        let file = std::fs::File::create(path).map_err(|source| OperatorLinkError::TruthLog {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(Self {
            path: path.to_path_buf(),
            out: std::io::BufWriter::new(file),
            lines: 0,
            error: None,
        })
    }

    /// Appends the truth of the sample taken at monotonic time `t_ns`.
    pub fn write(&mut self, t_ns: u64, sector: Option<usize>) {
        if self.error.is_some() {
            return;
        }
        let line = IntentionTruthLine {
            t_ns,
            command_stamp_ns: None,
            sector: sector.map(|s| s as u32),
        };
        let result = serde_json::to_writer(&mut self.out, &line)
            .map_err(std::io::Error::other)
            .and_then(|()| self.out.write_all(b"\n"));
        match result {
            Ok(()) => self.lines += 1,
            Err(e) => self.error = Some(e),
        }
    }

    /// Flushes the log; the number of lines written, or the first write error.
    pub fn finish(mut self) -> Result<u64, OperatorLinkError> {
        let result = match self.error.take() {
            Some(e) => Err(e),
            None => self.out.flush(),
        };
        result
            .map(|()| self.lines)
            .map_err(|source| OperatorLinkError::TruthLog {
                path: self.path.clone(),
                source,
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scene_of_case_2_carries_the_revealed_obstacle_and_bad_indices_are_refused() {
        let sc = Scenario::paper().unwrap();
        let case = sc.case(2).unwrap();
        let scene = scene_of(case, &[4]).unwrap();
        assert_eq!(scene.case_id, 2);
        assert_eq!(scene.revealed_obstacles.len(), 1);
        assert_eq!(scene.revealed_obstacles[0], case.obstacles[4].vertices);
        assert_eq!(scene.t0_s, case.t0_s);
        let e = scene_of(case, &[9]).unwrap_err().to_string();
        assert!(e.contains("reveal") && e.contains('9'), "{e}");
    }

    #[test]
    fn the_truth_log_writes_one_json_line_per_sample_and_names_a_bad_path() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("intention_truth.jsonl");
        let mut log = TruthLog::create(&p).unwrap();
        log.write(10, None);
        log.write(30, Some(4));
        assert_eq!(log.finish().unwrap(), 2);
        let text = std::fs::read_to_string(&p).unwrap();
        let lines: Vec<IntentionTruthLine> = text
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(lines.len(), 2);
        assert_eq!((lines[0].t_ns, lines[0].sector), (10, None));
        assert_eq!((lines[1].t_ns, lines[1].sector), (30, Some(4)));
        assert!(text.starts_with("{\"t_ns\":10,\"command_stamp_ns\":null,\"sector\":null}\n"));
        let e = TruthLog::create(&dir.path().join("missing/dir/truth.jsonl"))
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("missing/dir/truth.jsonl"), "{e}");
    }

    #[test]
    fn open_refuses_a_missing_scenario_and_a_bad_delay() {
        let spec = OperatorLinkSpec {
            scenario: Some(PathBuf::from("/nonexistent/scene.toml")),
            case_id: 1,
            reveal: vec![],
            iox_prefix: "hsc_oplink_test_".into(),
            screen_delay: DelayProfile::default(),
            forward_delay_ms: 100.0,
            seed: 1,
            params: OperatorParams::default(),
        };
        let e = OperatorLink::open(&spec).err().unwrap().to_string();
        assert!(e.contains("scene.toml"), "{e}");
        let bad = OperatorLinkSpec {
            forward_delay_ms: f64::NAN,
            ..spec
        };
        let e = OperatorLink::open(&bad).err().unwrap().to_string();
        assert!(e.contains("forward_delay_ms"), "{e}");
    }
}
