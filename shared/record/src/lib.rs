//! Session recording to MCAP over the channel table of `shared::record`: a synchronous writer,
//! a background writer thread fed from the hard-rate loops through a bounded queue, and the
//! reader used by the report. Not pure (files, a thread).
//!
//! Log times are the session's monotonic nanoseconds (the simulated clock in `--sim`), so a
//! lockstep run with the same seed writes a bit-identical file.
//!
//! Real-time discipline: a loop never touches the file. It calls [`RecordSender::push`] (or the
//! sender's `shared::record::RecordSink` impl), a non-blocking `try_send` into a preallocated
//! bounded queue; when the queue is full the record is dropped and counted
//! ([`RecordSender::dropped`]). The writer thread serialises and writes.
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
use shared::record::{
    channels, FaultRec, OperatorCommandRec, Record, RecordSink, SessionMeta, ThinkResultRec,
    TrajectoryRec, VehicleStateRec, TOPIC_META,
};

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

impl RecordSink for RecordSender {
    fn record(&mut self, t_ns: u64, record: Record) {
        self.push(t_ns, record);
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
    use shared::record::{RevealRec, TrajectoryRec};
    use shared::scenario::{Bounds, Pose};
    use shared::state::{FullState, TrajectorySample};
    use shared::vehicle::VehicleParams;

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
                    reason: shared::record::AdoptionReason::OperatorSplice,
                    tau_at_adoption_s: 1.0,
                    samples: vec![TrajectorySample::default(); 3],
                })),
            ),
            (
                60_000_000,
                Record::Fault(Box::new(FaultRec {
                    t_s: 0.06,
                    source: "slave".into(),
                    code: shared::record::FaultCode::CommandStale,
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
