//! Session recording to MCAP: the channel layout, the typed payloads, a background writer fed
//! from the hard-rate loops through a bounded queue, and the reader used by the report.
//!
//! The channels are one table ([`channels`], made by the `channel_table!` macro): each row gives a
//! record kind's [`Record`] variant and payload type, its topic and its schema name; the topic
//! constants, [`Record::topic`], [`Record::to_json`], [`Record::from_json`] and the JSON Schemas
//! all come from that row.
//!
//! Every channel uses JSON message encoding with a JSON Schema (`jsonschema` schema encoding),
//! which Foxglove and PlotJuggler open without plugins. Log times are the session's monotonic
//! nanoseconds (the simulated clock in `--sim`), so a lockstep run with the same seed writes a
//! bit-identical file.
//!
//! Real-time discipline: a loop never touches the file. It calls [`RecordSender::push`], a
//! non-blocking `try_send` into a preallocated bounded queue; when the queue is full the record
//! is dropped and counted ([`RecordSender::dropped`]). The writer thread serialises and writes.
//! Per-cycle records are small fixed-size structs; only trajectory records (sent when a
//! trajectory is adopted, not per cycle) carry a heap buffer, which the producer moves in.
//!
//! A recording is complete when [`RecorderThread::finish`] (or [`McapRecorder::finish`]) has
//! run: binaries call it from their Ctrl-C / SIGTERM path, so a signal still leaves a readable
//! file with summary and footer. [`Recording::read`] rejects truncated or corrupt files with a
//! [`RecordError`] naming the file.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;

use serde::{Deserialize, Serialize};

use crate::scenario::{Bounds, Pose};
use crate::state::{FullState, TrajectorySample};
use crate::vehicle::VehicleParams;

/// Static description of a session, written once at the start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionMeta {
    /// Which process wrote the file (`sim`, `slave`, `master`).
    pub writer: String,
    /// Scenario case id.
    pub case_id: u32,
    /// Seed of every random source of the session.
    pub seed: u64,
    /// One-way injected delay master -> slave, ms.
    pub delay_fwd_ms: f64,
    /// One-way injected delay slave -> master, ms.
    pub delay_back_ms: f64,
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// The vehicle.
    pub vehicle: VehicleParams,
    /// Map bounds.
    pub bounds: Bounds,
    /// Start pose.
    pub start: Pose,
    /// Final goal.
    pub goal: Pose,
    /// Middle goals (case 3), in order.
    pub middle_goals: Vec<Pose>,
    /// Every obstacle of the case (vertices, counter-clockwise, not closed).
    pub obstacles: Vec<Vec<[f64; 2]>>,
    /// Indices of obstacles unknown at start and revealed at `t0_s` (perception stand-in).
    pub revealed_at_t0: Vec<usize>,
    /// Event time of the case, s.
    pub t0_s: Option<f64>,
}

/// One operator command as sent by the master (or as received by the slave).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct OperatorCommandRec {
    /// Session time, s.
    pub t_s: f64,
    /// Sequence number.
    pub seq: u64,
    /// Axis 1 hand force, N.
    pub f1_n: f64,
    /// Axis 2 hand force, N.
    pub f2_n: f64,
    /// Speed reference v_r = k_F f1, m/s.
    pub v_ref_mps: f64,
    /// Age of the command when used (0 at the sender), ms.
    pub age_ms: f64,
}

/// One vehicle state of the slave's control loop, with tracking diagnostics.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct VehicleStateRec {
    /// Session time, s.
    pub t_s: f64,
    /// The state at `t_s` and the control applied from `t_s` to the next step (recorded flat:
    /// `x_m .. omega_radps`).
    #[serde(flatten)]
    pub state: FullState,
    /// Operator speed reference the slave used, m/s.
    pub v_ref_mps: f64,
    /// Lateral tracking error to the reference, m.
    pub cross_track_m: f64,
    /// Distance to the time-scaled reference point, m.
    pub tracking_error_m: f64,
    /// Heading error, rad.
    pub heading_error_rad: f64,
    /// Reference time on the current trajectory, s.
    pub tau_s: f64,
    /// Version of the trajectory being tracked.
    pub traj_version: u32,
}

/// A trajectory adopted by the control loop (initial plan or spliced replacement).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TrajectoryRec {
    /// Session time of adoption, s.
    pub t_s: f64,
    /// Version (0 = initial plan).
    pub version: u32,
    /// `initial`, `splice`, ...
    pub reason: String,
    /// The tracker's reference time on the trajectory at adoption, s (splices keep the time
    /// axis of the trajectory they replace).
    pub tau_at_adoption_s: f64,
    /// Samples; their time is on the trajectory's own clock (see `TrajectoryRec::t_s`).
    pub samples: Vec<TrajectorySample>,
}

/// The decoded intention after one command.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct IntentionRec {
    /// Session time, s.
    pub t_s: f64,
    /// Decoded hidden state (sector index).
    pub state: u32,
    /// Sector angle of the state, rad (0 = straight ahead, > 0 left).
    pub sector_angle_rad: f64,
    /// Posterior probability of the decoded state.
    pub posterior: f64,
}

/// A detected intention change.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct IntentionChangeRec {
    /// Session time, s.
    pub t_s: f64,
    /// Previous state.
    pub from_state: u32,
    /// New state.
    pub to_state: u32,
    /// Sector angle of the new state, rad.
    pub sector_angle_rad: f64,
}

/// A job handed to the think worker.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ThinkJobRec {
    /// Session time, s.
    pub t_s: f64,
    /// Job id.
    pub job_id: u32,
    /// Temporary goal (eq. 18), or the final goal for the initial plan.
    pub goal: Pose,
    /// Trajectory time at which the job branches off the current trajectory, s.
    pub t0_traj_s: f64,
}

/// The outcome of a think job.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ThinkResultRec {
    /// Session time the result became available, s.
    pub t_s: f64,
    /// Job id.
    pub job_id: u32,
    /// True when a trajectory came back.
    pub ok: bool,
    /// True when the control loop adopted it.
    pub adopted: bool,
    /// Computing time of the job, ms (measured on the wall clock; informative in `--sim`).
    pub think_ms: f64,
    /// Duration of the returned trajectory, s.
    pub t_f_s: f64,
    /// Error or rejection reason when not adopted.
    pub message: String,
}

/// A fault raised by either process.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FaultRec {
    /// Session time, s.
    pub t_s: f64,
    /// Which part raised it.
    pub source: String,
    /// Short machine-readable code.
    pub code: String,
    /// Human-readable detail.
    pub message: String,
}

/// Periodic statistics of a hard-rate loop.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LoopStatsRec {
    /// Session time, s.
    pub t_s: f64,
    /// Cycles so far.
    pub cycles: u64,
    /// Missed periods so far.
    pub missed_periods: u64,
    /// Largest wake-up lateness in the window, us.
    pub lateness_max_us: f64,
    /// Largest work time in the window, us.
    pub work_max_us: f64,
    /// Records dropped by the recorder queue so far.
    pub dropped_records: u64,
}

/// An obstacle becoming known to the slave.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct RevealRec {
    /// Session time, s.
    pub t_s: f64,
    /// Index into [`SessionMeta::obstacles`].
    pub obstacle_index: usize,
}

/// The channel table: one row per record kind, and everything derived from it (the topic
/// constants, the [`Record`] enum, its topic / JSON encoding / decoding, and [`channels`]).
///
/// Row: `Variant(payload) => TOPIC_CONST = "topic", "schema name", sample;` where `sample` is a
/// value of the payload's record type from which the channel's JSON Schema is derived (see
/// [`schema_of`]). Rows are in channel-id order: a writer registers the channels in this order.
macro_rules! channel_table {
    ($(
        $(#[$doc:meta])*
        $variant:ident($payload:ty) => $topic_const:ident = $topic:literal, $schema_name:literal,
            $sample:expr;
    )*) => {
        $(
            #[doc = concat!("Topic of [`Record::", stringify!($variant), "`] (`", $topic, "`).")]
            pub const $topic_const: &str = $topic;
        )*

        /// Everything a loop can record. Large payloads are boxed so the queue slots stay small.
        #[derive(Debug, Clone, PartialEq)]
        pub enum Record {
            $( $(#[$doc])* $variant($payload), )*
        }

        impl Record {
            /// The topic of the record's channel.
            pub fn topic(&self) -> &'static str {
                match self {
                    $( Record::$variant(_) => $topic_const, )*
                }
            }

            /// The record's JSON payload (the channel's message encoding).
            pub fn to_json(&self) -> Result<Vec<u8>, serde_json::Error> {
                match self {
                    $( Record::$variant(m) => serde_json::to_vec(m), )*
                }
            }

            /// Decodes a JSON payload read from channel `topic`; `None` for a topic that is not
            /// one of the table's (a foreign channel in the file).
            pub fn from_json(topic: &str, data: &[u8]) -> Result<Option<Self>, serde_json::Error> {
                Ok(Some(match topic {
                    $( $topic_const => Record::$variant(serde_json::from_slice(data)?), )*
                    _ => return Ok(None),
                }))
            }
        }

        /// The channels of a recording, in channel-id order.
        pub fn channels() -> Vec<Channel> {
            vec![
                $( Channel {
                    topic: $topic_const,
                    schema_name: $schema_name,
                    schema: schema_of(&$sample),
                }, )*
            ]
        }
    };
}

channel_table! {
    /// Session description.
    Meta(Box<SessionMeta>) => TOPIC_META = "/session/meta", "teleop.SessionMeta",
        SessionMeta::schema_sample();
    /// Operator command.
    Operator(OperatorCommandRec) => TOPIC_OPERATOR = "/operator/command", "teleop.OperatorCommand",
        OperatorCommandRec::default();
    /// Vehicle state.
    Vehicle(VehicleStateRec) => TOPIC_VEHICLE = "/vehicle/state", "teleop.VehicleState",
        VehicleStateRec::default();
    /// Adopted trajectory.
    Trajectory(Box<TrajectoryRec>) => TOPIC_TRAJECTORY = "/plan/trajectory", "teleop.Trajectory",
        TrajectoryRec::default();
    /// Decoded intention.
    Intention(IntentionRec) => TOPIC_INTENTION = "/hir/intention", "teleop.Intention",
        IntentionRec::default();
    /// Intention change.
    IntentionChange(IntentionChangeRec) => TOPIC_INTENTION_CHANGE = "/hir/change",
        "teleop.IntentionChange", IntentionChangeRec::default();
    /// Think job.
    ThinkJob(ThinkJobRec) => TOPIC_THINK_JOB = "/think/job", "teleop.ThinkJob",
        ThinkJobRec::schema_sample();
    /// Think result.
    ThinkResult(Box<ThinkResultRec>) => TOPIC_THINK_RESULT = "/think/result", "teleop.ThinkResult",
        ThinkResultRec::default();
    /// Fault.
    Fault(Box<FaultRec>) => TOPIC_FAULT = "/faults", "teleop.Fault",
        FaultRec::default();
    /// Loop statistics.
    LoopStats(LoopStatsRec) => TOPIC_LOOP_STATS = "/loop/stats", "teleop.LoopStats",
        LoopStatsRec::default();
    /// Obstacle revealed.
    Reveal(RevealRec) => TOPIC_REVEAL = "/perception/reveal", "teleop.Reveal",
        RevealRec::default();
}

/// One channel of a recording: its topic and the JSON Schema of its messages.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Channel {
    /// Topic.
    pub topic: &'static str,
    /// Schema name (`teleop.*`).
    pub schema_name: &'static str,
    /// JSON Schema (`jsonschema` encoding) of the messages.
    pub schema: String,
}

/// The JSON type name of a serialised value.
fn json_type(v: &serde_json::Value) -> &'static str {
    use serde_json::Value;
    match v {
        Value::Null => "null",
        Value::Bool(_) => "boolean",
        Value::Number(n) if n.is_f64() => "number",
        Value::Number(_) => "integer",
        Value::String(_) => "string",
        Value::Array(_) => "array",
        Value::Object(_) => "object",
    }
}

/// The JSON Schema of a record type, derived from the serde form of a `sample` value: one
/// property per serialised field with its JSON type. Deriving it (instead of listing the fields
/// by hand beside each struct) keeps the schemas complete when a field is added.
fn schema_of<T: Serialize>(sample: &T) -> String {
    let mut props = serde_json::Map::new();
    if let Ok(serde_json::Value::Object(fields)) = serde_json::to_value(sample) {
        for (name, value) in fields {
            props.insert(name, serde_json::json!({ "type": json_type(&value) }));
        }
    }
    serde_json::json!({ "type": "object", "properties": props }).to_string()
}

impl SessionMeta {
    /// The value the channel schema is derived from (`t0_s` set, so it is typed `number`).
    fn schema_sample() -> Self {
        let pose = Pose {
            x: 0.0,
            y: 0.0,
            theta: 0.0,
        };
        SessionMeta {
            writer: String::new(),
            case_id: 0,
            seed: 0,
            delay_fwd_ms: 0.0,
            delay_back_ms: 0.0,
            rate_hz: 0.0,
            vehicle: VehicleParams::default(),
            bounds: Bounds {
                x_min: 0.0,
                x_max: 0.0,
                y_min: 0.0,
                y_max: 0.0,
            },
            start: pose,
            goal: pose,
            middle_goals: Vec::new(),
            obstacles: Vec::new(),
            revealed_at_t0: Vec::new(),
            t0_s: Some(0.0),
        }
    }
}

impl ThinkJobRec {
    /// The value the channel schema is derived from (`Pose` has no default).
    fn schema_sample() -> Self {
        ThinkJobRec {
            t_s: 0.0,
            job_id: 0,
            goal: Pose {
                x: 0.0,
                y: 0.0,
                theta: 0.0,
            },
            t0_traj_s: 0.0,
        }
    }
}

/// Why a recording could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The file could not be created, written, or read.
    #[error("recording {path}: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// The MCAP layer failed (write) or the file is not a complete MCAP file (read).
    #[error("recording {path}: not a complete MCAP recording ({what}): {source}")]
    Mcap {
        /// File.
        path: PathBuf,
        /// What was being done.
        what: &'static str,
        /// Cause.
        source: mcap::McapError,
    },
    /// A message payload did not decode as its channel's type.
    #[error("recording {path}: message {index} on {topic}: bad payload: {source}")]
    Payload {
        /// File.
        path: PathBuf,
        /// Message index in file order.
        index: usize,
        /// Topic.
        topic: String,
        /// Cause.
        source: serde_json::Error,
    },
    /// A record could not be serialised.
    #[error("recording {path}: cannot serialise a {topic} record: {source}")]
    Serialise {
        /// File.
        path: PathBuf,
        /// Topic.
        topic: &'static str,
        /// Cause.
        source: serde_json::Error,
    },
    /// The file has no session description.
    #[error("recording {path}: no {TOPIC_META} message (not a session recording)")]
    NoMeta {
        /// File.
        path: PathBuf,
    },
    /// The writer thread panicked or vanished.
    #[error("recording {path}: the writer thread stopped unexpectedly")]
    WriterLost {
        /// File.
        path: PathBuf,
    },
}

/// Synchronous MCAP writer with the project's channels. Used directly by `--sim` and by the
/// background [`RecorderThread`].
pub struct McapRecorder {
    path: PathBuf,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    channel_ids: BTreeMap<&'static str, u16>,
    sequence: u32,
}

impl McapRecorder {
    /// Creates the file and writes the header, schemas and channels.
    pub fn create(path: impl AsRef<Path>) -> Result<Self, RecordError> {
        let path = path.as_ref().to_path_buf();
        let file = File::create(&path).map_err(|source| RecordError::Io {
            path: path.clone(),
            source,
        })?;
        let mcap_err = |what, source| RecordError::Mcap {
            path: path.clone(),
            what,
            source,
        };
        let mut writer = mcap::WriteOptions::new()
            .profile("")
            .compression(Some(mcap::Compression::Zstd))
            .compression_threads(0)
            .create(BufWriter::new(file))
            .map_err(|e| mcap_err("create", e))?;
        let mut channel_ids = BTreeMap::new();
        for c in channels() {
            let sid = writer
                .add_schema(c.schema_name, "jsonschema", c.schema.as_bytes())
                .map_err(|e| mcap_err("add schema", e))?;
            let cid = writer
                .add_channel(sid, c.topic, "json", &BTreeMap::new())
                .map_err(|e| mcap_err("add channel", e))?;
            channel_ids.insert(c.topic, cid);
        }
        Ok(Self {
            path,
            writer: Some(writer),
            channel_ids,
            sequence: 0,
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes one record at log time `log_time_ns`.
    pub fn write(&mut self, log_time_ns: u64, record: &Record) -> Result<(), RecordError> {
        let topic = record.topic();
        let data = record.to_json().map_err(|source| RecordError::Serialise {
            path: self.path.clone(),
            topic,
            source,
        })?;
        let channel_id = self.channel_ids.get(topic).copied().unwrap_or(0);
        let Some(w) = self.writer.as_mut() else {
            return Ok(());
        };
        self.sequence = self.sequence.wrapping_add(1);
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id,
                sequence: self.sequence,
                log_time: log_time_ns,
                publish_time: log_time_ns,
            },
            &data,
        )
        .map_err(|source| RecordError::Mcap {
            path: self.path.clone(),
            what: "write message",
            source,
        })
    }

    /// Writes the summary and footer and flushes. Idempotent.
    pub fn finish(&mut self) -> Result<(), RecordError> {
        if let Some(mut w) = self.writer.take() {
            w.finish().map_err(|source| RecordError::Mcap {
                path: self.path.clone(),
                what: "finish",
                source,
            })?;
            let mut inner = w.into_inner();
            std::io::Write::flush(&mut inner).map_err(|source| RecordError::Io {
                path: self.path.clone(),
                source,
            })?;
        }
        Ok(())
    }
}

impl Drop for McapRecorder {
    fn drop(&mut self) {
        let _ = self.finish();
    }
}

/// A record with its log time, ns.
type Timed = (u64, Record);

/// The loop side of a background recorder: pushes records without blocking.
#[derive(Clone)]
pub struct RecordSender {
    tx: SyncSender<(u64, Record)>,
    dropped: Arc<AtomicU64>,
}

impl RecordSender {
    /// Queues a record; never blocks. Returns false (and counts) when the queue was full or the
    /// writer has gone.
    pub fn push(&self, log_time_ns: u64, record: Record) -> bool {
        match self.tx.try_send((log_time_ns, record)) {
            Ok(()) => true,
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }

    /// Records dropped so far because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// Statistics of a finished background recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct RecorderStats {
    /// Records written.
    pub written: u64,
    /// Records dropped on queue overflow.
    pub dropped: u64,
}

/// The writer thread of a background recorder.
pub struct RecorderThread {
    path: PathBuf,
    handle: Option<JoinHandle<Result<u64, RecordError>>>,
    dropped: Arc<AtomicU64>,
}

/// Starts a background recorder writing to `path` with a queue of `capacity` records.
pub fn spawn_recorder(
    path: impl AsRef<Path>,
    capacity: usize,
) -> Result<(RecordSender, RecorderThread), RecordError> {
    let mut rec = McapRecorder::create(path.as_ref())?;
    let (tx, rx): (SyncSender<Timed>, Receiver<Timed>) = sync_channel(capacity.max(1));
    let dropped = Arc::new(AtomicU64::new(0));
    let handle = std::thread::Builder::new()
        .name("mcap-writer".into())
        .spawn(move || {
            let mut written = 0u64;
            while let Ok((t, r)) = rx.recv() {
                rec.write(t, &r)?;
                written += 1;
            }
            rec.finish()?;
            Ok(written)
        })
        .map_err(|source| RecordError::Io {
            path: path.as_ref().to_path_buf(),
            source,
        })?;
    Ok((
        RecordSender {
            tx,
            dropped: dropped.clone(),
        },
        RecorderThread {
            path: path.as_ref().to_path_buf(),
            handle: Some(handle),
            dropped,
        },
    ))
}

impl RecorderThread {
    /// Waits until every sender is dropped, then finishes the file. Drop all [`RecordSender`]
    /// clones first (the thread drains the queue and stops when the last one is gone).
    pub fn finish(mut self) -> Result<RecorderStats, RecordError> {
        let lost = || RecordError::WriterLost {
            path: self.path.clone(),
        };
        let handle = self.handle.take().ok_or_else(lost)?;
        let written = handle.join().map_err(|_| lost())??;
        Ok(RecorderStats {
            written,
            dropped: self.dropped.load(Ordering::Relaxed),
        })
    }
}

/// Checks the summary section CRC of the footer (the streaming reader skips the summary).
fn check_summary_crc(bytes: &[u8], footer: &mcap::records::Footer) -> Result<(), mcap::McapError> {
    if footer.summary_start == 0 || footer.summary_crc == 0 {
        return Ok(());
    }
    // Footer body: summary_start u64, summary_offset_start u64, summary_crc u32; then the magic.
    let crc_end = bytes.len().saturating_sub(mcap::MAGIC.len() + 4);
    let start = usize::try_from(footer.summary_start).unwrap_or(usize::MAX);
    if start >= crc_end {
        return Err(mcap::McapError::BadFooter);
    }
    let calculated = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC).checksum(&bytes[start..crc_end]);
    if calculated != footer.summary_crc {
        return Err(mcap::McapError::BadSummaryCrc {
            saved: footer.summary_crc,
            calculated,
        });
    }
    Ok(())
}

/// A recording read back into typed records, in file order.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// The file.
    pub path: PathBuf,
    /// Session description (the first [`Record::Meta`]).
    pub meta: SessionMeta,
    /// Every record with its log time, ns.
    pub records: Vec<(u64, Record)>,
}

impl Recording {
    /// Reads and decodes a whole recording. Truncated, corrupt or foreign files are errors.
    pub fn read(path: impl AsRef<Path>) -> Result<Self, RecordError> {
        let path = path.as_ref().to_path_buf();
        let bytes = std::fs::read(&path).map_err(|source| RecordError::Io {
            path: path.clone(),
            source,
        })?;
        Self::from_bytes(&bytes, path)
    }

    /// Decodes a recording held in memory; `path` is used in errors only.
    pub fn from_bytes(bytes: &[u8], path: PathBuf) -> Result<Self, RecordError> {
        let mcap_err = |what, source| RecordError::Mcap {
            path: path.clone(),
            what,
            source,
        };
        // A complete file ends with the footer and magic: check before streaming so a
        // truncated file is reported as such even when its messages parse.
        let footer = mcap::read::footer(bytes).map_err(|e| mcap_err("footer", e))?;
        check_summary_crc(bytes, &footer).map_err(|e| mcap_err("summary", e))?;
        let stream = mcap::MessageStream::new_with_options(
            bytes,
            mcap::read::Options::ValidateChunkCrcs.into(),
        )
        .map_err(|e| mcap_err("header", e))?;
        let mut records = Vec::new();
        let mut meta = None;
        for (index, msg) in stream.enumerate() {
            let msg = msg.map_err(|e| mcap_err("messages", e))?;
            let topic = msg.channel.topic.clone();
            match Record::from_json(&topic, &msg.data) {
                Ok(Some(r)) => {
                    if let (None, Record::Meta(m)) = (&meta, &r) {
                        meta = Some((**m).clone());
                    }
                    records.push((msg.log_time, r));
                }
                Ok(None) => {}
                Err(source) => {
                    return Err(RecordError::Payload {
                        path: path.clone(),
                        index,
                        topic,
                        source,
                    })
                }
            }
        }
        let meta = meta.ok_or_else(|| RecordError::NoMeta { path: path.clone() })?;
        Ok(Self {
            path,
            meta,
            records,
        })
    }

    /// Iterates the records of one kind, e.g. `rec.iter(|r| match r { Record::Vehicle(v) => Some(v), _ => None })`.
    pub fn iter<'a, T: 'a>(
        &'a self,
        pick: impl Fn(&'a Record) -> Option<T> + 'a,
    ) -> impl Iterator<Item = T> + 'a {
        self.records.iter().filter_map(move |(_, r)| pick(r))
    }

    /// All vehicle states.
    pub fn vehicle_states(&self) -> Vec<VehicleStateRec> {
        self.iter(|r| match r {
            Record::Vehicle(v) => Some(*v),
            _ => None,
        })
        .collect()
    }

    /// All operator commands.
    pub fn operator_commands(&self) -> Vec<OperatorCommandRec> {
        self.iter(|r| match r {
            Record::Operator(v) => Some(*v),
            _ => None,
        })
        .collect()
    }

    /// All adopted trajectories, in adoption order.
    pub fn trajectories(&self) -> Vec<TrajectoryRec> {
        self.iter(|r| match r {
            Record::Trajectory(v) => Some((**v).clone()),
            _ => None,
        })
        .collect()
    }

    /// All think results.
    pub fn think_results(&self) -> Vec<ThinkResultRec> {
        self.iter(|r| match r {
            Record::ThinkResult(v) => Some((**v).clone()),
            _ => None,
        })
        .collect()
    }

    /// All faults.
    pub fn faults(&self) -> Vec<FaultRec> {
        self.iter(|r| match r {
            Record::Fault(v) => Some((**v).clone()),
            _ => None,
        })
        .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meta() -> SessionMeta {
        SessionMeta {
            writer: "test".into(),
            case_id: 2,
            seed: 7,
            delay_fwd_ms: 100.0,
            delay_back_ms: 100.0,
            rate_hz: 50.0,
            vehicle: VehicleParams::default(),
            bounds: Bounds {
                x_min: -25.0,
                x_max: 25.0,
                y_min: -25.0,
                y_max: 25.0,
            },
            start: Pose {
                x: 1.0,
                y: 2.0,
                theta: 0.5,
            },
            goal: Pose {
                x: 3.0,
                y: 4.0,
                theta: -0.5,
            },
            middle_goals: vec![],
            obstacles: vec![vec![[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]],
            revealed_at_t0: vec![0],
            t0_s: Some(2.8),
        }
    }

    fn sample_records() -> Vec<(u64, Record)> {
        vec![
            (0, Record::Meta(Box::new(meta()))),
            (
                20_000_000,
                Record::Vehicle(VehicleStateRec {
                    t_s: 0.02,
                    state: FullState {
                        x_m: 1.5,
                        v_mps: 0.1,
                        ..Default::default()
                    },
                    ..Default::default()
                }),
            ),
            (
                40_000_000,
                Record::Trajectory(Box::new(TrajectoryRec {
                    t_s: 0.04,
                    version: 1,
                    reason: "splice".into(),
                    tau_at_adoption_s: 1.0,
                    samples: vec![TrajectorySample::default(); 3],
                })),
            ),
            (
                60_000_000,
                Record::Fault(Box::new(FaultRec {
                    t_s: 0.06,
                    source: "slave".into(),
                    code: "stale".into(),
                    message: "no command".into(),
                })),
            ),
        ]
    }

    #[test]
    fn writes_and_reads_back_every_record() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.mcap");
        let mut w = McapRecorder::create(&p).unwrap();
        for (t, r) in sample_records() {
            w.write(t, &r).unwrap();
        }
        w.finish().unwrap();
        let rec = Recording::read(&p).unwrap();
        assert_eq!(rec.records, sample_records());
        assert_eq!(rec.meta, meta());
        assert_eq!(rec.vehicle_states().len(), 1);
        assert_eq!(rec.trajectories()[0].samples.len(), 3);
    }

    #[test]
    fn background_recorder_drains_queue_and_counts_drops() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bg.mcap");
        let (tx, th) = spawn_recorder(&p, 4096).unwrap();
        for (t, r) in sample_records() {
            assert!(tx.push(t, r));
        }
        drop(tx);
        let stats = th.finish().unwrap();
        assert_eq!(stats.written, 4);
        assert_eq!(stats.dropped, 0);
        assert_eq!(Recording::read(&p).unwrap().records.len(), 4);
    }

    #[test]
    fn full_queue_drops_and_counts() {
        // A zero-consumer queue: create the channel pair directly to fill it deterministically.
        let (tx, _rx) = sync_channel(2);
        let s = RecordSender {
            tx,
            dropped: Arc::new(AtomicU64::new(0)),
        };
        let r = Record::Reveal(RevealRec::default());
        assert!(s.push(0, r.clone()));
        assert!(s.push(1, r.clone()));
        assert!(!s.push(2, r));
        assert_eq!(s.dropped(), 1);
    }

    #[test]
    fn truncated_and_corrupt_files_are_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.mcap");
        let mut w = McapRecorder::create(&p).unwrap();
        for (t, r) in sample_records() {
            w.write(t, &r).unwrap();
        }
        w.finish().unwrap();
        let bytes = std::fs::read(&p).unwrap();
        let cut = dir.path().join("cut.mcap");
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        let e = Recording::read(&cut).unwrap_err().to_string();
        assert!(
            e.contains("cut.mcap") && e.contains("not a complete MCAP"),
            "{e}"
        );
        let junk = dir.path().join("junk.mcap");
        std::fs::write(
            &junk,
            b"this is not an mcap file at all, just some text bytes",
        )
        .unwrap();
        let e = Recording::read(&junk).unwrap_err().to_string();
        assert!(e.contains("junk.mcap"), "{e}");
        let missing = dir.path().join("missing.mcap");
        assert!(matches!(
            Recording::read(&missing),
            Err(RecordError::Io { .. })
        ));
        let mut flipped = bytes.clone();
        let mid = flipped.len() / 2;
        for b in &mut flipped[mid..mid + 16] {
            *b ^= 0xA5;
        }
        assert!(Recording::from_bytes(&flipped, "flip.mcap".into()).is_err());
    }

    #[test]
    fn recording_without_meta_is_rejected() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("nometa.mcap");
        let mut w = McapRecorder::create(&p).unwrap();
        w.write(0, &Record::Reveal(RevealRec::default())).unwrap();
        w.finish().unwrap();
        assert!(matches!(
            Recording::read(&p),
            Err(RecordError::NoMeta { .. })
        ));
    }

    #[test]
    fn schemas_list_every_serialised_field_with_its_type() {
        let table = channels();
        assert_eq!(table.len(), 11, "one channel per record kind");
        let schema = |topic: &str| -> serde_json::Value {
            let c = table.iter().find(|c| c.topic == topic).expect(topic);
            serde_json::from_str(&c.schema).expect("valid JSON")
        };
        let vehicle = schema(TOPIC_VEHICLE);
        let props = vehicle["properties"].as_object().expect("properties");
        assert_eq!(props.len(), 14, "{props:?}");
        assert_eq!(props["x_m"]["type"], "number");
        assert_eq!(props["traj_version"]["type"], "integer");
        // fields the hand-written lists had missed
        let traj = schema(TOPIC_TRAJECTORY);
        assert_eq!(traj["properties"]["tau_at_adoption_s"]["type"], "number");
        assert_eq!(traj["properties"]["samples"]["type"], "array");
        let job = schema(TOPIC_THINK_JOB);
        assert_eq!(job["properties"]["goal"]["type"], "object");
        let meta = schema(TOPIC_META);
        assert_eq!(meta["properties"]["writer"]["type"], "string");
        assert_eq!(meta["properties"]["t0_s"]["type"], "number");
        assert_eq!(
            schema(TOPIC_THINK_RESULT)["properties"]["adopted"]["type"],
            "boolean"
        );
    }

    #[test]
    fn vehicle_state_records_keep_their_flat_json_layout() {
        let r = Record::Vehicle(VehicleStateRec {
            t_s: 0.02,
            state: FullState {
                x_m: 1.5,
                v_mps: 0.25,
                ..Default::default()
            },
            traj_version: 2,
            ..Default::default()
        });
        let json = String::from_utf8(r.to_json().unwrap()).unwrap();
        assert_eq!(
            json,
            r#"{"t_s":0.02,"x_m":1.5,"y_m":0.0,"theta_rad":0.0,"v_mps":0.25,"phi_rad":0.0,"a_mps2":0.0,"omega_radps":0.0,"v_ref_mps":0.0,"cross_track_m":0.0,"tracking_error_m":0.0,"heading_error_rad":0.0,"tau_s":0.0,"traj_version":2}"#
        );
        assert_eq!(
            Record::from_json(TOPIC_VEHICLE, json.as_bytes()).unwrap(),
            Some(r)
        );
    }

    #[test]
    fn same_records_give_identical_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let mut files = vec![];
        for name in ["a.mcap", "b.mcap"] {
            let p = dir.path().join(name);
            let mut w = McapRecorder::create(&p).unwrap();
            for (t, r) in sample_records() {
                w.write(t, &r).unwrap();
            }
            w.finish().unwrap();
            files.push(std::fs::read(&p).unwrap());
        }
        assert_eq!(files[0], files[1]);
    }
}
