//! The think-job corpus: every job a session hands its think worker, recorded with its full
//! input in a versioned format ([`ThinkJobRecord`], format [`FORMAT`] version
//! [`FORMAT_VERSION`]) so that the bench and the regression tests replay exactly the jobs the
//! session asks for ([`replay`]).
//!
//! - A record holds the job's input (kind, `t0`, current trajectory, via poses, goal, known
//!   obstacles, bounds, sampling, vehicle) and one [`Occurrence`] per time the job was seen
//!   (where from: case, seed, delay, mode; the wall-clock budget it had, s; what the live think
//!   returned). The budget is a duration (deadline minus the worker's pick-up), never an
//!   `Instant`.
//! - Files are JSON lines, one record per line; a path ending in `.zst` is zstd-compressed.
//!   Floats are written with the shortest representation that parses back to the same bits
//!   (serde_json with `float_roundtrip`), so a replayed job is bit-identical to the live one.
//! - [`JobRecorder`] writes records on the worker thread, after the think (off the control
//!   loop); [`merge`] folds identical inputs into one record with several occurrences.
//! - [`read_corpus`] rejects a corrupt file with an error naming the file and the line.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use shared::scenario::{Bounds, Obstacle, Pose};
use shared::state::FullState;
use shared::vehicle::VehicleParams;
use vehicle_model::trajectory::Trajectory;

use super::candidates::SamplingSettings;
use super::error::SpliceError;
use super::planner_api::{IntendedRequest, SplicePlanner};
use super::think::{think, Job, ThinkOutput};

/// The `format` field of every record.
pub const FORMAT: &str = "ThinkJobRecord";

/// The record layout version this code reads and writes.
pub const FORMAT_VERSION: u32 = 1;

/// What a think job asks for.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum JobKind {
    /// The first plan of a session, from rest at the start to the goal.
    Initial,
    /// A splice (Algorithm 2) from the moving vehicle's current trajectory.
    Splice,
    /// A fresh plan from the standing vehicle (blocked and at rest) to the goal.
    Restart,
}

impl JobKind {
    /// Every kind, in table order.
    pub const ALL: [JobKind; 3] = [JobKind::Initial, JobKind::Splice, JobKind::Restart];

    /// The kind of a session's job: a one-sample current trajectory is a plan from rest (the
    /// session's convention, see `session::think_port::run_job`); the first version of a session is its
    /// initial plan, later plans from rest are restarts; everything else is a splice.
    pub fn of(job: &Job) -> JobKind {
        match (job.current.samples.len(), job.version) {
            (1, 1) => JobKind::Initial,
            (1, _) => JobKind::Restart,
            _ => JobKind::Splice,
        }
    }

    /// `initial`, `splice` or `restart`.
    pub fn name(self) -> &'static str {
        match self {
            JobKind::Initial => "initial",
            JobKind::Splice => "splice",
            JobKind::Restart => "restart",
        }
    }
}

/// Where a job was recorded.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobSource {
    /// Paper case.
    pub case: u32,
    /// Seed of the session.
    pub seed: u64,
    /// Injected one-way delay, each way, ms.
    pub delay_ms: f64,
    /// `sim` (lockstep, simulated think latency) or `process` (real processes, think worker).
    pub mode: String,
}

/// What the live think returned.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LiveOutcome {
    /// Think time: the worker's wall clock (process mode) or the simulated latency (sim), ms.
    pub think_ms: f64,
    /// A trajectory came back.
    pub ok: bool,
    /// Duration of the returned trajectory (the integrated one for a splice), s.
    pub t_f_s: Option<f64>,
    /// First junction of a splice (current trajectory's time base), s.
    pub first_junction_s: Option<f64>,
    /// Wall time of a splice's intended plan, ms.
    pub intended_ms: Option<f64>,
    /// Wall time of a splice's connectors, selection and integration, ms.
    pub connectors_ms: Option<f64>,
    /// The error chain when the think failed.
    pub error: Option<String>,
}

/// One time a job was seen.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Occurrence {
    /// The session it came from.
    pub source: JobSource,
    /// Job version within that session.
    pub job_version: u64,
    /// Wall-clock budget from the worker's pick-up to the job's deadline, s (`None`: no
    /// deadline, as in the lockstep simulation and for plans from rest).
    pub budget_s: Option<f64>,
    /// What the live think returned (`None` when the session ended first).
    pub live: Option<LiveOutcome>,
}

/// An obstacle polygon as recorded (counter-clockwise vertices, m).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordedObstacle {
    /// Vertices `[x, y]`, m.
    pub vertices: Vec<[f64; 2]>,
}

/// The input of a think job: everything [`replay`] needs.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobInput {
    /// What the job asks for.
    pub kind: JobKind,
    /// Event time on the current trajectory, s.
    pub t0_s: f64,
    /// The trajectory the vehicle drives (one sample: the state a plan from rest starts in).
    pub current: Trajectory,
    /// Poses the plan passes through (temporary goal, middle goals).
    pub via: Vec<Pose>,
    /// Final goal.
    pub goal: Pose,
    /// Obstacles known at t0.
    pub obstacles: Vec<RecordedObstacle>,
    /// Map bounds.
    pub bounds: Bounds,
    /// Junction sampling (its `t_think_s` is the plan-time budget to the first junction, s).
    pub sampling: SamplingSettings,
    /// The vehicle planned for.
    pub vehicle: VehicleParams,
}

/// One corpus line (see the module doc).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThinkJobRecord {
    /// Always [`FORMAT`].
    pub format: String,
    /// Always [`FORMAT_VERSION`] for records this code writes.
    pub version: u32,
    /// The job.
    pub input: JobInput,
    /// Every time it was seen.
    pub occurrences: Vec<Occurrence>,
}

impl JobInput {
    /// The input of `job` for `vehicle`.
    pub fn of(job: &Job, vehicle: &VehicleParams) -> Self {
        Self {
            kind: JobKind::of(job),
            t0_s: job.t0_s,
            current: (*job.current).clone(),
            via: job.via.clone(),
            goal: job.goal,
            obstacles: job
                .obstacles
                .iter()
                .map(|o| RecordedObstacle {
                    vertices: o.vertices.clone(),
                })
                .collect(),
            bounds: job.bounds,
            sampling: job.sampling,
            vehicle: *vehicle,
        }
    }

    /// The job to run again, as version `version` (no deadline on the job: a replay hands its
    /// deadline to the think directly).
    pub fn to_job(&self, version: u64) -> Job {
        Job {
            version,
            t0_s: self.t0_s,
            current: Arc::new(self.current.clone()),
            via: self.via.clone(),
            goal: self.goal,
            obstacles: Arc::new(
                self.obstacles
                    .iter()
                    .map(|o| Obstacle {
                        vertices: o.vertices.clone(),
                    })
                    .collect(),
            ),
            bounds: self.bounds,
            sampling: self.sampling,
            deadline_ns: None,
        }
    }

    /// Checks what a replay relies on; names the offending field.
    pub fn validate(&self) -> Result<(), String> {
        let n = self.current.samples.len();
        match (self.kind, n) {
            (_, 0) => return Err("input.current: no samples".into()),
            (JobKind::Splice, 1) => {
                return Err("input.current: a splice needs >= 2 samples, got 1".into())
            }
            (JobKind::Initial | JobKind::Restart, n) if n != 1 => {
                return Err(format!(
                    "input.current: a plan from rest has exactly 1 sample, got {n}"
                ))
            }
            _ => {}
        }
        if !self.t0_s.is_finite() {
            return Err(format!("input.t0_s = {} is not finite", self.t0_s));
        }
        if self.obstacles.iter().any(|o| o.vertices.len() < 3) {
            return Err("input.obstacles: a polygon has fewer than 3 vertices".into());
        }
        self.sampling.validate().map_err(|e| e.to_string())
    }
}

impl ThinkJobRecord {
    /// A record of `input` seen once.
    pub fn new(input: JobInput, occurrence: Occurrence) -> Self {
        Self {
            format: FORMAT.into(),
            version: FORMAT_VERSION,
            input,
            occurrences: vec![occurrence],
        }
    }

    /// The kind of the recorded job.
    pub fn kind(&self) -> JobKind {
        self.input.kind
    }
}

/// Why a corpus could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum CorpusError {
    /// The file could not be opened, read or written.
    #[error("think corpus {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A line is not a valid record.
    #[error("think corpus {path}, record on line {line}: {what}")]
    Record {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        what: String,
    },
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> CorpusError + '_ {
    move |source| CorpusError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn is_zstd(path: &Path) -> bool {
    path.extension().is_some_and(|e| e == "zst")
}

/// Parses the records of `text`'s lines (blank lines skipped); `path` names the source in errors.
pub fn parse_records(
    reader: impl BufRead,
    path: &Path,
) -> Result<Vec<ThinkJobRecord>, CorpusError> {
    let mut out = Vec::new();
    for (k, line) in reader.lines().enumerate() {
        let line_no = k + 1;
        let line = line.map_err(io_err(path))?;
        if line.trim().is_empty() {
            continue;
        }
        let bad = |what: String| CorpusError::Record {
            path: path.to_path_buf(),
            line: line_no,
            what,
        };
        // The header fields first, so a record of another format or version says so instead
        // of failing on a field it does not have.
        #[derive(serde::Deserialize)]
        struct Header {
            format: Option<String>,
            version: Option<u32>,
        }
        let header: Header = serde_json::from_str(&line).map_err(|e| bad(e.to_string()))?;
        if header.format.as_deref() != Some(FORMAT) {
            return Err(bad(format!(
                "format {:?}, expected {FORMAT:?}",
                header.format
            )));
        }
        if header.version != Some(FORMAT_VERSION) {
            return Err(bad(format!(
                "version {:?}, this build reads version {FORMAT_VERSION}",
                header.version
            )));
        }
        let rec: ThinkJobRecord = serde_json::from_str(&line).map_err(|e| bad(e.to_string()))?;
        rec.input.validate().map_err(bad)?;
        out.push(rec);
    }
    Ok(out)
}

/// Reads a corpus file (JSON lines; zstd-compressed when the name ends in `.zst`).
pub fn read_corpus(path: &Path) -> Result<Vec<ThinkJobRecord>, CorpusError> {
    let file = std::fs::File::open(path).map_err(io_err(path))?;
    if is_zstd(path) {
        let dec = zstd::Decoder::new(file).map_err(io_err(path))?;
        parse_records(BufReader::new(dec), path)
    } else {
        parse_records(BufReader::new(file), path)
    }
}

/// Reads a corpus from memory (`name` names it in errors; `.zst` names are decompressed).
pub fn read_corpus_bytes(bytes: &[u8], name: &Path) -> Result<Vec<ThinkJobRecord>, CorpusError> {
    if is_zstd(name) {
        let mut text = Vec::new();
        zstd::Decoder::new(bytes)
            .and_then(|mut d| d.read_to_end(&mut text))
            .map_err(io_err(name))?;
        parse_records(BufReader::new(text.as_slice()), name)
    } else {
        parse_records(BufReader::new(bytes), name)
    }
}

/// One record as a JSON line (no trailing newline).
pub fn to_line(rec: &ThinkJobRecord) -> String {
    // Plain data (numbers, strings, vectors): serialisation cannot fail.
    serde_json::to_string(rec).unwrap_or_default()
}

/// Writes `records` to `path` (zstd level 19 when the name ends in `.zst`), replacing it.
pub fn write_corpus(path: &Path, records: &[ThinkJobRecord]) -> Result<(), CorpusError> {
    let mut text = String::new();
    for r in records {
        text.push_str(&to_line(r));
        text.push('\n');
    }
    let bytes = if is_zstd(path) {
        zstd::encode_all(text.as_bytes(), 19).map_err(io_err(path))?
    } else {
        text.into_bytes()
    };
    std::fs::write(path, bytes).map_err(io_err(path))
}

/// Folds records with identical inputs into one, their occurrences in order; the records keep
/// the order in which their input first appeared.
pub fn merge(records: impl IntoIterator<Item = ThinkJobRecord>) -> Vec<ThinkJobRecord> {
    let mut out: Vec<ThinkJobRecord> = Vec::new();
    let mut index: BTreeMap<String, usize> = BTreeMap::new();
    for r in records {
        let key = serde_json::to_string(&r.input).unwrap_or_default();
        match index.get(&key) {
            Some(&k) => out[k].occurrences.extend(r.occurrences),
            None => {
                index.insert(key, out.len());
                out.push(r);
            }
        }
    }
    out
}

/// Appends records to a plain JSON-lines file, one line per job, flushed at once (a session
/// killed by a signal keeps every finished record).
pub struct CorpusWriter {
    path: PathBuf,
    out: BufWriter<std::fs::File>,
}

impl CorpusWriter {
    /// Creates (truncates) `path`.
    pub fn create(path: &Path) -> Result<Self, CorpusError> {
        let file = std::fs::File::create(path).map_err(io_err(path))?;
        Ok(Self {
            path: path.to_path_buf(),
            out: BufWriter::new(file),
        })
    }

    /// Appends one record.
    pub fn append(&mut self, rec: &ThinkJobRecord) -> Result<(), CorpusError> {
        let line = to_line(rec);
        self.out
            .write_all(line.as_bytes())
            .and_then(|()| self.out.write_all(b"\n"))
            .and_then(|()| self.out.flush())
            .map_err(io_err(&self.path))
    }

    /// The file written.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Records the jobs of one session on the worker thread (see the module doc).
pub struct JobRecorder {
    writer: CorpusWriter,
    source: JobSource,
    vehicle: VehicleParams,
    failed: bool,
}

impl JobRecorder {
    /// Records into `writer`, every occurrence tagged with `source`, inputs with `vehicle`.
    pub fn new(writer: CorpusWriter, source: JobSource, vehicle: VehicleParams) -> Self {
        Self {
            writer,
            source,
            vehicle,
            failed: false,
        }
    }

    /// Writes the record of `job`, picked up by the worker at `picked_up` with the worker's
    /// `deadline` for it, with what the think returned. A write error is logged once and
    /// recording stops; the think is unaffected.
    pub fn record(
        &mut self,
        job: &Job,
        picked_up: Instant,
        deadline: Option<Instant>,
        live: Option<LiveOutcome>,
    ) {
        if self.failed {
            return;
        }
        let budget_s = deadline.map(|d| d.saturating_duration_since(picked_up).as_secs_f64());
        let rec = ThinkJobRecord::new(
            JobInput::of(job, &self.vehicle),
            Occurrence {
                source: self.source.clone(),
                job_version: job.version,
                budget_s,
                live,
            },
        );
        if let Err(e) = self.writer.append(&rec) {
            tracing::warn!(error = %e, "think corpus: recording stopped");
            self.failed = true;
        }
    }
}

/// What a replayed job produced.
#[derive(Debug, Clone)]
pub enum Replayed {
    /// A plan from rest (initial or restart), times from 0.
    Plan(Trajectory),
    /// A splice.
    Splice(Box<ThinkOutput>),
}

impl Replayed {
    /// The trajectory the session would adopt (the integrated one for a splice).
    pub fn trajectory(&self) -> &Trajectory {
        match self {
            Replayed::Plan(t) => t,
            Replayed::Splice(o) => &o.selection.integrated.trajectory,
        }
    }
}

/// Runs `input` again with `planner` the way the session's think does (a plan from rest through
/// [`SplicePlanner::intended`], a splice through [`think`]), with `deadline`.
pub fn replay<P: SplicePlanner + ?Sized>(
    planner: &P,
    input: &JobInput,
    deadline: Option<Instant>,
    cancelled: &(dyn Fn() -> bool + Sync),
) -> Result<Replayed, SpliceError> {
    input
        .validate()
        .map_err(|what| SpliceError::InvalidInput { what })?;
    let job = input.to_job(1);
    match input.kind {
        JobKind::Initial | JobKind::Restart => {
            let s = &job.current.samples[0];
            let req = IntendedRequest {
                start: s.state,
                via: &job.via,
                goal: FullState::at_rest(job.goal.x, job.goal.y, job.goal.theta),
                obstacles: &job.obstacles,
                bounds: &job.bounds,
                deadline,
            };
            planner
                .intended(&req)
                .map(Replayed::Plan)
                .map_err(|source| SpliceError::Intended { t0_s: 0.0, source })
        }
        JobKind::Splice => {
            think(planner, &job, deadline, cancelled).map(|o| Replayed::Splice(Box::new(o)))
        }
    }
}

impl LiveOutcome {
    /// A plan from rest that returned `traj` after `think_ms`.
    pub fn plan(traj: &Trajectory, think_ms: f64) -> Self {
        Self {
            think_ms,
            ok: true,
            t_f_s: Some(traj.duration_s()),
            ..Self::default()
        }
    }

    /// A splice that returned `out` after `think_ms`.
    pub fn splice(out: &ThinkOutput, think_ms: f64) -> Self {
        Self {
            think_ms,
            ok: true,
            t_f_s: Some(out.selection.integrated.trajectory.duration_s()),
            first_junction_s: Some(out.first_junction_s()),
            intended_ms: Some(out.intended_ms),
            connectors_ms: Some(out.connectors_ms),
            error: None,
        }
    }

    /// A replayed job's outcome after `think_ms`.
    pub fn replayed(r: &Replayed, think_ms: f64) -> Self {
        match r {
            Replayed::Plan(t) => Self::plan(t, think_ms),
            Replayed::Splice(o) => Self::splice(o, think_ms),
        }
    }

    /// A think that failed with `e` (its source chain joined by `": "`) after `think_ms`.
    pub fn failed(e: &(dyn std::error::Error + 'static), think_ms: f64) -> Self {
        Self {
            think_ms,
            ok: false,
            error: Some(crate::error::error_chain(e)),
            ..Self::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner_api::test_support::{lerp_trajectory, LerpPlanner};
    use rand::{Rng, SeedableRng};

    fn splice_job(version: u64) -> Job {
        let moving = |x: f64| FullState {
            v_mps: 1.0,
            ..FullState::at_rest(x, 0.0, 0.0)
        };
        Job {
            version,
            t0_s: 1.0,
            current: Arc::new(lerp_trajectory(moving(0.0), moving(20.0), 60)),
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
            obstacles: Arc::new(vec![Obstacle {
                vertices: vec![[30.0, 30.0], [31.0, 30.0], [31.0, 31.0]],
            }]),
            bounds: Bounds::square(40.0),
            sampling: SamplingSettings {
                t_think_s: 0.5,
                ..SamplingSettings::default()
            },
            deadline_ns: None,
        }
    }

    fn record(job: &Job) -> ThinkJobRecord {
        ThinkJobRecord::new(
            JobInput::of(job, &VehicleParams::default()),
            Occurrence {
                source: JobSource {
                    case: 2,
                    seed: 1,
                    delay_ms: 100.0,
                    mode: "sim".into(),
                },
                job_version: job.version,
                budget_s: Some(0.35),
                live: None,
            },
        )
    }

    #[test]
    fn kinds_follow_the_sessions_convention() {
        let mut j = splice_job(1);
        assert_eq!(JobKind::of(&j), JobKind::Splice);
        j.current = Arc::new(Trajectory {
            samples: vec![j.current.samples[0]],
        });
        assert_eq!(JobKind::of(&j), JobKind::Initial);
        j.version = 4;
        assert_eq!(JobKind::of(&j), JobKind::Restart);
    }

    #[test]
    fn floats_survive_the_json_line_bit_for_bit() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut job = splice_job(2);
        let mut cur = (*job.current).clone();
        for s in &mut cur.samples {
            s.state.x_m = rng.random_range(-50.0..50.0);
            s.state.theta_rad = rng.random::<f64>() * 1e-7;
            s.t_s += rng.random::<f64>() * 1e-3;
        }
        job.current = Arc::new(cur);
        let rec = record(&job);
        let back = read_corpus_bytes(to_line(&rec).as_bytes(), Path::new("mem.jsonl")).unwrap();
        assert_eq!(back, vec![rec.clone()]);
        for (a, b) in rec
            .input
            .current
            .samples
            .iter()
            .zip(&back[0].input.current.samples)
        {
            assert_eq!(a.state.x_m.to_bits(), b.state.x_m.to_bits());
            assert_eq!(a.t_s.to_bits(), b.t_s.to_bits());
        }
    }

    #[test]
    fn a_replayed_record_gives_the_live_jobs_result() {
        let p = LerpPlanner::default();
        let job = splice_job(1);
        let live = think(&p, &job, None, &|| false).unwrap();
        let rec = read_corpus_bytes(to_line(&record(&job)).as_bytes(), Path::new("m")).unwrap();
        let again = replay(&p, &rec[0].input, None, &|| false).unwrap();
        assert_eq!(again.trajectory(), &live.selection.integrated.trajectory);
    }

    #[test]
    fn compressed_files_round_trip_and_merge_folds_identical_inputs() {
        let dir = std::env::temp_dir().join(format!("corpus-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("c.jsonl.zst");
        let a = record(&splice_job(1));
        let mut b = record(&splice_job(3));
        b.occurrences[0].source.seed = 2;
        let mut c = record(&splice_job(1));
        c.input.t0_s = 1.5;
        let merged = merge([a.clone(), b, c.clone()]);
        assert_eq!(merged.len(), 2);
        assert_eq!(merged[0].occurrences.len(), 2);
        write_corpus(&path, &merged).unwrap();
        assert_eq!(read_corpus(&path).unwrap(), merged);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_corrupt_corpus_names_the_file_and_the_line() {
        let good = to_line(&record(&splice_job(1)));
        let text =
            format!("{good}\n\n{{\"format\":\"ThinkJobRecord\",\"version\":1,\"input\":3}}\n");
        let e = read_corpus_bytes(text.as_bytes(), Path::new("jobs.jsonl")).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("jobs.jsonl") && msg.contains("line 3"),
            "{msg}"
        );
        let e = read_corpus_bytes(b"not json\n", Path::new("x.jsonl")).unwrap_err();
        assert!(matches!(e, CorpusError::Record { line: 1, .. }), "{e}");
        let v2 = good.replacen("\"version\":1", "\"version\":2", 1);
        let e = read_corpus_bytes(v2.as_bytes(), Path::new("x.jsonl")).unwrap_err();
        assert!(e.to_string().contains("version Some(2)"), "{e}");
        // A splice with a one-sample current trajectory is refused, not replayed.
        let mut bad = record(&splice_job(1));
        bad.input.current.samples.truncate(1);
        let e = read_corpus_bytes(to_line(&bad).as_bytes(), Path::new("x.jsonl")).unwrap_err();
        assert!(e.to_string().contains("input.current"), "{e}");
        let e = read_corpus(Path::new("/nonexistent/corpus.jsonl")).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/corpus.jsonl"), "{e}");
        // Bad compressed bytes are an I/O error naming the file.
        let e = read_corpus_bytes(b"garbage", Path::new("y.jsonl.zst")).unwrap_err();
        assert!(e.to_string().contains("y.jsonl.zst"), "{e}");
    }
}
