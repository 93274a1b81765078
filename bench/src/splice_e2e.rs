//! The `e2e` row *intention change -> adopted spliced trajectory*: the real wired session
//! (`slave --session --record`, `joystick-emu --operator-case 2` running the scripted operator
//! closed loop on a pty, `master --joystick serial:LINK`, 0 ms injected delay, as `demo` runs
//! it) and, from the
//! slave's MCAP recording, per intention change the time until the control loop adopted the
//! splice its think job produced.
//!
//! Two start points per change: the slave's HIR decode (the [`IntentionChangeRec`] log time)
//! and the master's stamp of the command that caused it (decode time - the command's age at
//! the slave, from the [`OperatorCommandRec`] of the same control step). The end point is the
//! control step that adopted the result (the [`ThinkResultRec`] with `adopted`). Changes that
//! started no think job (another job was running, or the sector was too small) and jobs whose
//! result was rejected are counted, not timed: the row never invents a number.
//!
//! [`analyse`] is the pure part (records in, counts and latencies out); [`run_session`] the
//! process shell.
//!
//! [`IntentionChangeRec`]: shared::record::IntentionChangeRec
//! [`OperatorCommandRec`]: shared::record::OperatorCommandRec
//! [`ThinkResultRec`]: shared::record::ThinkResultRec

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use hsc_record::Recording;
use shared::record::Record;

use crate::procs::{scratch_dir, spawn_emulator_with, ChildGuard};
use crate::project_link::unique_prefix;
use crate::stats::Recorder;
use crate::table::{Outcome, Row};

const GROUP: &str = "e2e";
/// The paper's case whose obstacle reveal makes the operator change intention.
pub const CASE: u32 = 2;
/// Seed of the scripted operator and the session.
pub const SEED: u64 = 1;
/// Row id of the latency row.
pub const ROW_ID: &str = "e2e.intention_to_splice";
/// Row id of the master-stamp latency row.
pub const ROW_ID_MASTER: &str = "e2e.force_stamp_to_splice";
/// Row id of the think-time row.
pub const ROW_ID_THINK: &str = "e2e.session_think";

/// What the recording of one or more sessions says about intention changes and splices.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SpliceLatencies {
    /// Intention changes the slave's HIR detected.
    pub changes: u64,
    /// Of those, the ones that started a think (splice) job.
    pub jobs: u64,
    /// Jobs whose result the control loop adopted.
    pub adopted: u64,
    /// Jobs without a result before the session ended.
    pub unanswered: u64,
    /// Why results were not adopted (the think result's message), in order.
    pub rejections: Vec<String>,
    /// Per adopted splice: decode of the change -> adoption, ns.
    pub from_decode_ns: Vec<u64>,
    /// Per adopted splice: master's stamp of the causing command -> adoption, ns (only when the
    /// command's record was found in the same control step).
    pub from_master_stamp_ns: Vec<u64>,
    /// Think time of every answered splice job, ms (the worker's wall clock; failed and
    /// overrun jobs included).
    pub think_ms: Vec<f64>,
    /// Answered splice jobs that returned a trajectory.
    pub think_ok: u64,
}

impl SpliceLatencies {
    /// Adds another session's figures.
    pub fn merge(&mut self, other: SpliceLatencies) {
        self.changes += other.changes;
        self.jobs += other.jobs;
        self.adopted += other.adopted;
        self.unanswered += other.unanswered;
        self.rejections.extend(other.rejections);
        self.from_decode_ns.extend(other.from_decode_ns);
        self.from_master_stamp_ns.extend(other.from_master_stamp_ns);
        self.think_ms.extend(other.think_ms);
        self.think_ok += other.think_ok;
    }

    /// `a adopted / j think jobs / c intention changes`.
    pub fn counts_text(&self) -> String {
        format!(
            "{} adopted / {} splice jobs / {} intention changes",
            self.adopted, self.jobs, self.changes
        )
    }
}

/// Reads the intention changes, the think jobs they started and the adoptions from one
/// session's records (in log order, log times in ns). Jobs not preceded by a change in the same
/// control step (the initial plan) are ignored.
pub fn analyse(records: &[(u64, Record)]) -> SpliceLatencies {
    let mut out = SpliceLatencies::default();
    // (log time, age ms) of the newest operator command record
    let mut last_cmd: Option<(u64, f64)> = None;
    // (log time, master stamp) of the newest change
    let mut last_change: Option<(u64, Option<u64>)> = None;
    // job id -> (change log time, master stamp)
    let mut open: BTreeMap<u32, (u64, Option<u64>)> = BTreeMap::new();
    // (log time, id) of the newest operator job not yet matched to its change
    let mut last_job: Option<(u64, u32)> = None;
    for (t_ns, r) in records {
        let t_ns = *t_ns;
        match r {
            Record::Operator(c) => last_cmd = Some((t_ns, c.age_ms)),
            Record::IntentionChange(_) => {
                out.changes += 1;
                let stamp = last_cmd
                    .filter(|(t, age)| *t == t_ns && age.is_finite() && *age >= 0.0)
                    .map(|(_, age)| t_ns.saturating_sub((age * 1e6).round() as u64));
                last_change = Some((t_ns, stamp));
                // The session records the job a change submits before the change itself.
                if let Some(id) = last_job
                    .take()
                    .filter(|(t, _)| *t == t_ns)
                    .map(|(_, id)| id)
                {
                    out.jobs += 1;
                    open.insert(id, (t_ns, stamp));
                }
            }
            Record::ThinkJob(j) => {
                if let Some((tc, stamp)) = last_change.filter(|(tc, _)| *tc == t_ns) {
                    out.jobs += 1;
                    open.insert(j.job_id, (tc, stamp));
                } else if j.origin == shared::record::AdoptionReason::OperatorSplice {
                    last_job = Some((t_ns, j.job_id));
                }
            }
            Record::ThinkResult(res) => {
                let Some((tc, stamp)) = open.remove(&res.job_id) else {
                    continue;
                };
                out.think_ms.push(res.think_ms);
                out.think_ok += u64::from(res.ok);
                if res.adopted {
                    out.adopted += 1;
                    out.from_decode_ns.push(t_ns.saturating_sub(tc));
                    if let Some(s) = stamp {
                        out.from_master_stamp_ns.push(t_ns.saturating_sub(s));
                    }
                } else {
                    out.rejections.push(format!(
                        "job {}: {}",
                        res.job_id,
                        if res.message.is_empty() {
                            "not adopted"
                        } else {
                            &res.message
                        }
                    ));
                }
            }
            _ => {}
        }
    }
    out.unanswered = open.len() as u64;
    out
}

/// The scripted operator's hand forces for the case (of the built-in paper scenarios) as the
/// emulator's CSV (`t,f1,f2`), from a lockstep run of the same case and seed with 0 ms delay (as
/// `demo` does), and the simulated session length, s.
pub fn operator_forces_csv() -> Result<(String, f64), String> {
    use session::setup::{setup_case, SetupOptions};
    let setup = setup_case(&SetupOptions {
        scenario: None,
        case_id: CASE,
        seed: SEED,
        delay_fwd_ms: 0.0,
        delay_back_ms: 0.0,
        reveal: None,
        writer: "sim".into(),
    })
    .map_err(|e| format!("case {CASE} set-up: {e}"))?;
    let model = hir::GaussianHmm::shipped().map_err(|e| format!("shipped HMM model: {e}"))?;
    let sim = lockstep::run(
        &setup,
        &model,
        session::think_port::SessionPlanner::new(setup.config.vehicle),
        &lockstep::SimOptions::default(),
    )
    .map_err(|e| format!("lockstep run of case {CASE}: {e}"))?;
    let mut csv = String::from("t,f1,f2\n");
    for (_, r) in &sim.records {
        if let Record::Operator(c) = r {
            csv.push_str(&format!(
                "{},{},{}\n",
                (c.t_s - c.age_ms * 1e-3).max(0.0),
                c.f1_n,
                c.f2_n
            ));
        }
    }
    Ok((csv, sim.duration_s))
}

/// One real-process session of a paper case (see [`run_session_spec`]).
#[derive(Debug, Clone, PartialEq)]
pub struct SessionSpec {
    /// Paper case (built-in scenarios).
    pub case: u32,
    /// Seed of the operator and the delay lines.
    pub seed: u64,
    /// Injected one-way delay, each way, ms.
    pub delay_ms: f64,
    /// How long master and emulator run, s (the slave two seconds longer).
    pub duration_s: f64,
    /// Ask the slave for its think corpus (`slave --think-corpus`).
    pub think_corpus: bool,
}

/// What one real-process session left behind.
#[derive(Debug, Clone, Default)]
pub struct SessionRun {
    /// The slave's recording.
    pub records: Vec<(u64, Record)>,
    /// The slave's think corpus (empty unless asked for).
    pub corpus: Vec<splice::corpus::ThinkJobRecord>,
    /// The master's summary JSON.
    pub master_summary: Option<serde_json::Value>,
    /// The slave's summary JSON.
    pub slave_summary: Option<serde_json::Value>,
}

/// Runs one wired session as real processes (slave, emulator, master; 0 ms injected delay) for
/// `duration_s`, the emulator driven by the closed-loop scripted operator, on the built-in paper
/// scenarios, and returns the slave's recorded records.
pub fn run_session(
    bins: (&Path, &Path, &Path),
    duration_s: f64,
) -> Result<Vec<(u64, Record)>, String> {
    run_session_spec(
        bins,
        &SessionSpec {
            case: CASE,
            seed: SEED,
            delay_ms: 0.0,
            duration_s,
            think_corpus: false,
        },
    )
    .map(|r| r.records)
}

/// Runs the session `spec` as real processes (`slave --session --record`, `joystick-emu
/// --operator-case` on a pty, `master --joystick serial:LINK`, the injected delay on both
/// receivers, as `demo` runs it) and returns its recording, think corpus and summaries.
pub fn run_session_spec(
    bins: (&Path, &Path, &Path),
    spec: &SessionSpec,
) -> Result<SessionRun, String> {
    let (slave, emu, master) = bins;
    let dir = scratch_dir("splice").map_err(|e| format!("scratch dir: {e}"))?;
    let result = (|| {
        let link = dir.join("joystick");
        let recording = dir.join("recording.mcap");
        let corpus = dir.join("think-corpus.jsonl");
        let slave_json = dir.join("slave.json");
        let master_json = dir.join("master.json");
        let scenario = dir.join("paper.toml");
        std::fs::write(&scenario, shared::scenario::PAPER_SCENARIO_TOML)
            .map_err(|e| format!("{}: {e}", scenario.display()))?;
        let setup = session::setup::setup_case(&session::setup::SetupOptions {
            scenario: None,
            case_id: spec.case,
            seed: spec.seed,
            delay_fwd_ms: spec.delay_ms,
            delay_back_ms: spec.delay_ms,
            reveal: None,
            writer: "slave".into(),
        })
        .map_err(|e| format!("case {} set-up: {e}", spec.case))?;
        let prefix = unique_prefix("splice");
        let seed = spec.seed.to_string();
        let delay = format!("{}", spec.delay_ms);
        let mut c = Command::new(slave);
        c.arg("--scenario")
            .arg(&scenario)
            .args(["--case", &spec.case.to_string(), "--session", "--record"])
            .arg(&recording)
            .args([
                "--delay-ms",
                &delay,
                "--seed",
                &seed,
                "--iox-prefix",
                &prefix,
            ])
            .args(["--duration-s", &format!("{}", spec.duration_s + 2.0)])
            .arg("--summary-json")
            .arg(&slave_json)
            .stdout(Stdio::null())
            .stderr(Stdio::null());
        if spec.think_corpus {
            c.arg("--think-corpus").arg(&corpus);
        }
        let slave_child = ChildGuard::spawn(c).map_err(|e| e.to_string())?;
        // The closed-loop scripted operator (as `demo` runs it): it watches the vehicle state
        // over iceoryx2 and reacts to what the case reveals at t0.
        let mut source: Vec<std::ffi::OsString> = vec![
            "--operator-case".into(),
            spec.case.to_string().into(),
            "--scenario".into(),
            scenario.as_os_str().to_owned(),
            "--iox-prefix".into(),
            prefix.clone().into(),
            "--delay-ms".into(),
            delay.clone().into(),
            "--seed".into(),
            seed.clone().into(),
        ];
        for k in &setup.meta.revealed_at_t0 {
            source.push("--reveal".into());
            source.push(k.to_string().into());
        }
        let emu_child = spawn_emulator_with(emu, &link, &source, None, spec.duration_s + 1.0)?;
        let mut m = Command::new(master);
        m.arg("--joystick")
            .arg(format!("serial:{}", link.display()))
            .args(["--duration-s", &format!("{}", spec.duration_s)])
            .args([
                "--delay-ms",
                &delay,
                "--seed",
                &seed,
                "--iox-prefix",
                &prefix,
            ])
            .arg("--summary-json")
            .arg(&master_json)
            .stdout(Stdio::null())
            .stderr(Stdio::null());
        let master_child = ChildGuard::spawn(m).map_err(|e| e.to_string())?;
        let limit = Duration::from_secs_f64(spec.duration_s + 20.0);
        master_child
            .wait_timeout(limit)
            .map_err(|e| e.to_string())?;
        // the slave stops by itself two seconds later and finishes the recording
        slave_child
            .wait_timeout(Duration::from_secs(20))
            .map_err(|e| e.to_string())?;
        drop(emu_child);
        let rec = Recording::read(&recording).map_err(|e| e.to_string())?;
        let read_json = |p: &Path| {
            std::fs::read_to_string(p)
                .ok()
                .and_then(|t| serde_json::from_str(&t).ok())
        };
        let corpus = if spec.think_corpus {
            splice::corpus::read_corpus(&corpus).map_err(|e| e.to_string())?
        } else {
            Vec::new()
        };
        Ok(SessionRun {
            records: rec.records,
            corpus,
            master_summary: read_json(&master_json),
            slave_summary: read_json(&slave_json),
        })
    })();
    let _ = std::fs::remove_dir_all(&dir);
    result
}

/// Runs `runs` sessions and returns the merged figures (or the first error).
pub fn measure(
    bins: (&Path, &Path, &Path),
    runs: u64,
    progress: &mut dyn FnMut(&str),
) -> Result<SpliceLatencies, String> {
    // The lockstep run of the same case gives the session length.
    let (_, sim_duration_s) = operator_forces_csv()?;
    let mut all = SpliceLatencies::default();
    for k in 0..runs {
        progress(&format!("{ROW_ID} (session {} of {runs})", k + 1));
        let records = run_session(bins, sim_duration_s + 3.0)?;
        all.merge(analyse(&records));
    }
    Ok(all)
}

/// Row id prefix of the think time per job kind over the sessions of cases 2 and 3.
pub const ROW_ID_KIND_THINK: &str = "e2e.sessions_think";
/// Row id prefix of the loop lateness while the think runs.
pub const ROW_ID_LOOPS: &str = "e2e.loops_while_thinking";
/// One-way delay of those sessions, ms (the paper's).
pub const SESSIONS_DELAY_MS: f64 = 100.0;

/// One job the worker ran: think ms, budget ms (none without a deadline), adopted.
pub type JobFigure = (f64, Option<f64>, bool);

/// One loop's figures of a session: lateness p50, p99, p99.9, max (us), cycles, missed periods.
pub type LoopFigures = ([f64; 4], u64, u64);

/// Think jobs and loop figures of real-process sessions of cases 2 and 3.
#[derive(Debug, Clone, Default)]
pub struct SessionsFigures {
    /// Sessions run.
    pub sessions: u64,
    /// Per job kind: (think ms, budget ms if any, adopted) of every job the worker ran.
    pub jobs: BTreeMap<&'static str, Vec<JobFigure>>,
    /// Splice results dropped because they overran their deadline.
    pub overruns: u64,
    /// Sum of think time, s, and of session time, s (how busy the worker was).
    pub busy_s: (f64, f64),
    /// Per session (master, slave): lateness p50, p99, p99.9, max (us), cycles, missed periods.
    pub loops: Vec<[LoopFigures; 2]>,
}

fn loop_figures(summary: &Option<serde_json::Value>) -> LoopFigures {
    let v = |path: &[&str]| {
        let mut cur = summary.as_ref();
        for k in path {
            cur = cur.and_then(|c| c.get(*k));
        }
        cur.and_then(serde_json::Value::as_f64).unwrap_or(f64::NAN)
    };
    (
        [
            v(&["lateness_us", "p50"]),
            v(&["lateness_us", "p99"]),
            v(&["lateness_us", "p999"]),
            v(&["lateness_us", "max"]),
        ],
        v(&["cycles"]) as u64,
        v(&["missed_periods"]) as u64,
    )
}

/// Runs `runs` real-process sessions alternating cases 2 and 3 (seeds 1, 2, ...; 100 ms each
/// way) with the think corpus on, and collects the think time per job kind (the worker's wall
/// clock), the budgets, the adoptions and the master's and slave's loop lateness.
pub fn measure_sessions(
    bins: (&Path, &Path, &Path),
    runs: u64,
    progress: &mut dyn FnMut(&str),
) -> Result<SessionsFigures, String> {
    let mut out = SessionsFigures::default();
    for k in 0..runs {
        let case = if k % 2 == 0 { 2 } else { 3 };
        progress(&format!(
            "{ROW_ID_KIND_THINK} (session {} of {runs}: case {case})",
            k + 1
        ));
        let duration_s = crate::think_corpus::process_session_s(case);
        let run = run_session_spec(
            bins,
            &SessionSpec {
                case,
                seed: 1 + k / 2,
                delay_ms: SESSIONS_DELAY_MS,
                duration_s,
                think_corpus: true,
            },
        )?;
        let mut adopted: BTreeMap<u32, (bool, String)> = BTreeMap::new();
        for (_, r) in &run.records {
            if let Record::ThinkResult(res) = r {
                adopted.insert(res.job_id, (res.adopted, res.message.clone()));
            }
        }
        for r in &run.corpus {
            let o = &r.occurrences[0];
            let Some(live) = &o.live else { continue };
            let res = adopted.get(&(o.job_version as u32));
            if res.is_some_and(|(_, m)| m.contains("overran")) {
                out.overruns += 1;
            }
            out.busy_s.0 += live.think_ms * 1e-3;
            out.jobs.entry(r.kind().name()).or_default().push((
                live.think_ms,
                o.budget_s.map(|b| b * 1e3),
                res.is_some_and(|(a, _)| *a),
            ));
        }
        out.busy_s.1 += duration_s;
        out.loops.push([
            loop_figures(&run.master_summary),
            loop_figures(&run.slave_summary),
        ]);
        out.sessions += 1;
    }
    Ok(out)
}

/// The rows of [`measure_sessions`]: think time per kind, master and slave loop lateness.
pub fn session_rows(m: &Result<SessionsFigures, String>) -> Vec<Row> {
    let m = match m {
        Ok(m) => m,
        Err(e) => {
            return vec![Row::with_outcome(
                ROW_ID_KIND_THINK,
                GROUP,
                "think time per job kind, real-process sessions of cases 2 and 3",
                Outcome::Failed(e.clone()),
            )]
        }
    };
    let context = format!(
        "{} sessions alternating cases 2 and 3, {SESSIONS_DELAY_MS} ms each way",
        m.sessions
    );
    let mut rows = Vec::new();
    for (kind, jobs) in &m.jobs {
        let mut r = Recorder::new();
        for (ms, _, _) in jobs {
            r.record_s(ms * 1e-3);
        }
        let mut budgets: Vec<f64> = jobs.iter().filter_map(|j| j.1).collect();
        budgets.sort_by(f64::total_cmp);
        let adopted = jobs.iter().filter(|j| j.2).count();
        let id = format!("{ROW_ID_KIND_THINK}.{kind}");
        let name =
            format!("think time of the sessions' {kind} jobs (worker wall clock, 2 threads)");
        if let Some(s) = r.summary() {
            rows.push(Row::measured(&id, GROUP, name, s).note(format!(
                "{context}; {} jobs, {adopted} adopted{}; budget (deadline - pick-up) {}",
                jobs.len(),
                if *kind == "splice" {
                    format!(", {} dropped for overrunning", m.overruns)
                } else {
                    String::new()
                },
                if budgets.is_empty() {
                    "none (no deadline)".to_string()
                } else {
                    format!(
                        "min {:.0} ms, p50 {:.0} ms",
                        budgets[0],
                        budgets[budgets.len() / 2]
                    )
                }
            )));
        }
    }
    for (side, name) in [(0, "master"), (1, "slave")] {
        let worst = |k: usize| {
            m.loops
                .iter()
                .map(|l| l[side].0[k])
                .filter(|v| v.is_finite())
                .fold(f64::NAN, f64::max)
        };
        let cycles: u64 = m.loops.iter().map(|l| l[side].1).sum();
        let missed: u64 = m.loops.iter().map(|l| l[side].2).sum();
        let id = format!("{ROW_ID_LOOPS}.{name}");
        let title = format!("{name} 50 Hz loop lateness during sessions with the think running");
        if worst(3).is_nan() {
            rows.push(Row::with_outcome(
                &id,
                GROUP,
                title,
                Outcome::Unavailable(format!("no {name} summary JSON")),
            ));
            continue;
        }
        rows.push(
            Row::measured(
                &id,
                GROUP,
                title,
                crate::stats::Summary::from_us(cycles, worst(0), worst(1), worst(2), worst(3)),
            )
            .note(format!(
                "{context}; worst session's percentiles; {cycles} cycles, {missed} missed periods;                  think worker busy {:.0} % of the session time",
                100.0 * m.busy_s.0 / m.busy_s.1.max(1e-9)
            )),
        );
    }
    rows
}

fn summary_ns(values: &[u64]) -> Option<crate::stats::Summary> {
    let mut r = Recorder::new();
    for v in values {
        r.record_ns(*v);
    }
    r.summary()
}

/// The rows of `measure`'s result over `runs` sessions.
pub fn rows(m: &Result<SpliceLatencies, String>, runs: u64) -> Vec<Row> {
    let name = "intention change (slave HIR decode) -> adopted spliced trajectory";
    let name_master = "intention change (master's command stamp) -> adopted spliced trajectory";
    let name_think = "think time of the session's splice jobs (worker, 2 threads)";
    let m = match m {
        Ok(m) => m,
        Err(e) => {
            return vec![Row::with_outcome(
                ROW_ID,
                GROUP,
                name,
                Outcome::Failed(e.clone()),
            )]
        }
    };
    let context = format!(
        "{runs} session(s) of case {CASE}, 0 ms injected delay; {}",
        m.counts_text()
    );
    let rejected = if m.rejections.is_empty() && m.unanswered == 0 {
        String::new()
    } else {
        let mut shown: Vec<&str> = m.rejections.iter().take(2).map(String::as_str).collect();
        if m.rejections.len() > 2 {
            shown.push("...");
        }
        format!(
            "; {} not adopted ({}), {} unanswered at the end",
            m.rejections.len(),
            shown.join("; "),
            m.unanswered
        )
    };
    let latency_row = |id: &str, name: &str, values: &[u64]| match summary_ns(values) {
        Some(s) => Row::measured(id, GROUP, name, s).note(format!("{context}{rejected}")),
        None => Row::with_outcome(
            id,
            GROUP,
            name,
            Outcome::Unavailable(format!("no splice adopted: {}{rejected}", m.counts_text())),
        )
        .note(format!(
            "{runs} session(s) of case {CASE}, 0 ms injected delay"
        )),
    };
    let mut think = Recorder::new();
    for ms in &m.think_ms {
        think.record_s(ms * 1e-3);
    }
    let think_row = match think.summary() {
        Some(s) => Row::measured(ROW_ID_THINK, GROUP, name_think, s).note(format!(
            "ThinkResult.think_ms of {} answered splice jobs ({} returned a trajectory); \
             paper 3.87 s (MATLAB)",
            m.think_ms.len(),
            m.think_ok
        )),
        None => Row::with_outcome(
            ROW_ID_THINK,
            GROUP,
            name_think,
            Outcome::Unavailable(format!("no splice job answered: {}", m.counts_text())),
        ),
    };
    vec![
        latency_row(ROW_ID, name, &m.from_decode_ns),
        latency_row(ROW_ID_MASTER, name_master, &m.from_master_stamp_ns),
        think_row,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::record::{IntentionChangeRec, OperatorCommandRec, ThinkJobRec, ThinkResultRec};
    use shared::scenario::Pose;

    const MS: u64 = 1_000_000;

    fn cmd(age_ms: f64) -> Record {
        Record::Operator(OperatorCommandRec {
            age_ms,
            ..Default::default()
        })
    }
    fn change() -> Record {
        Record::IntentionChange(IntentionChangeRec::default())
    }
    fn job(id: u32) -> Record {
        Record::ThinkJob(ThinkJobRec {
            t_s: 0.0,
            job_id: id,
            goal: Pose {
                x: 0.0,
                y: 0.0,
                theta: 0.0,
            },
            t0_traj_s: 0.0,
            origin: shared::record::AdoptionReason::OperatorSplice,
        })
    }
    fn result(id: u32, adopted: bool, message: &str) -> Record {
        Record::ThinkResult(Box::new(ThinkResultRec {
            job_id: id,
            ok: true,
            adopted,
            think_ms: 300.0,
            message: message.into(),
            ..Default::default()
        }))
    }

    fn failed(id: u32, message: &str) -> Record {
        Record::ThinkResult(Box::new(ThinkResultRec {
            job_id: id,
            ok: false,
            think_ms: 1_030.0,
            message: message.into(),
            ..Default::default()
        }))
    }

    #[test]
    fn adopted_splices_are_timed_from_decode_and_from_the_master_stamp() {
        let recs = vec![
            // the initial plan: a job without a change in the same step is ignored
            (1_000 * MS, job(1)),
            (1_400 * MS, result(1, true, "")),
            // change at 2 s from a command 15 ms old; its job adopted at 2.34 s
            (2_000 * MS, cmd(15.0)),
            (2_000 * MS, change()),
            (2_000 * MS, job(2)),
            // a change while job 2 runs starts no job
            (2_100 * MS, cmd(12.0)),
            (2_100 * MS, change()),
            (2_340 * MS, result(2, true, "")),
            // a rejected job, and one never answered
            (3_000 * MS, cmd(10.0)),
            (3_000 * MS, change()),
            (3_000 * MS, job(3)),
            (4_000 * MS, result(3, false, "overran its deadline")),
            (5_000 * MS, change()),
            (5_000 * MS, job(4)),
        ];
        let m = analyse(&recs);
        assert_eq!(
            (m.changes, m.jobs, m.adopted, m.unanswered),
            (4, 3, 1, 1),
            "{m:?}"
        );
        assert_eq!(m.from_decode_ns, vec![340 * MS]);
        assert_eq!(m.from_master_stamp_ns, vec![355 * MS]);
        assert_eq!(m.think_ms, vec![300.0, 300.0]);
        assert_eq!(m.think_ok, 2);
        assert_eq!(
            m.rejections,
            vec!["job 3: overran its deadline".to_string()]
        );
        let rows = rows(&Ok(m), 1);
        assert_eq!(rows.len(), 3);
        assert_eq!(rows[0].summary().map(|s| s.count), Some(1));
        assert!(rows[0]
            .note
            .contains("1 adopted / 3 splice jobs / 4 intention changes"));
    }

    #[test]
    fn a_session_without_adoption_says_so_instead_of_a_number() {
        let recs = vec![
            (2_000 * MS, change()),
            (2_000 * MS, job(2)),
            (3_000 * MS, failed(2, "job version 2 overran its deadline")),
        ];
        let m = analyse(&recs);
        assert_eq!((m.changes, m.jobs, m.adopted), (1, 1, 0));
        // no command record in the change's step: no master-stamp figure
        assert!(m.from_master_stamp_ns.is_empty());
        let rows = rows(&Ok(m), 1);
        assert!(rows[0].summary().is_none());
        match &rows[0].outcome {
            Outcome::Unavailable(why) => {
                assert!(
                    why.contains("0 adopted / 1 splice jobs / 1 intention changes"),
                    "{why}"
                );
                assert!(why.contains("overran its deadline"), "{why}");
            }
            other => panic!("expected Unavailable, got {other:?}"),
        }
        // the think time of the failed job is still measured
        assert_eq!(rows[2].summary().map(|s| s.count), Some(1));
        assert!(
            rows[2].note.contains("1 answered splice jobs (0 returned"),
            "{}",
            rows[2].note
        );
    }

    #[test]
    fn a_failed_session_is_a_failed_row() {
        let rows = rows(&Err("slave exited with 1".into()), 1);
        assert_eq!(rows.len(), 1);
        assert_eq!(
            rows[0].outcome,
            Outcome::Failed("slave exited with 1".into())
        );
    }

    #[test]
    fn merging_adds_counts_and_samples() {
        let mut a = SpliceLatencies {
            changes: 2,
            jobs: 1,
            adopted: 1,
            from_decode_ns: vec![5],
            ..Default::default()
        };
        a.merge(SpliceLatencies {
            changes: 3,
            jobs: 2,
            adopted: 1,
            unanswered: 1,
            from_decode_ns: vec![7],
            ..Default::default()
        });
        assert_eq!((a.changes, a.jobs, a.adopted, a.unanswered), (5, 3, 2, 1));
        assert_eq!(a.from_decode_ns, vec![5, 7]);
    }
}
