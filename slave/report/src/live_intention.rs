//! Live intention scoring: the intention a session decoded and committed, scored against the
//! scripted operator's true intention with [`hir::metrics::evaluate`] (the definitions
//! `slave hir decode` prints: committed-intention accuracy, precision, recall, false changes per
//! minute, missed changes, latency from sector entry).
//!
//! Inputs:
//! - the decoded side, from the session's recording: every decoded command is an
//!   `/operator/command` record (its sequence number, forces and age on arrival) followed at the
//!   same log time by its `/hir/intention` record (Viterbi state, committed intention) and, when
//!   the detector fired, its `/hir/change` record;
//! - the truth, either the `/hir/intention_truth` channel of a lockstep recording (one record
//!   per master cycle, stamped like the command the cycle sent) or the joystick emulator's truth
//!   side log (`joystick-emu --truth-log`, JSON lines of
//!   [`shared::record::IntentionTruthLine`], one per force sample, stamped on the local
//!   monotonic clock), read by [`read_truth_log`].
//!
//! The join ([`join`]): the truth is on the operator's clock, the decode happens at the vehicle
//! one link delay later. Each decoded sample is placed at the stamp of the command it decoded
//! (`log time - age`: the arrival time shifted back by that command's own measured one-way
//! delay, so jitter is removed sample by sample) and labelled with the newest truth sample at
//! or before that stamp (exact in lockstep, where truth and command share the stamp; within one
//! force sample, 20 ms, in process mode, where the master stamps the command after reading the
//! emulator's sample). The scored sequence is the master's command grid (one slot per command
//! period from the first decoded command); a slot whose command was not decoded (lost, or two
//! arrivals in one slave cycle) holds the previous decode, as the vehicle does. Latency is then
//! what the metrics define offline, from the force entering the sector to the decode of that
//! force, without the link delay (reported beside it as the median one-way delay; the latency
//! at the vehicle is the sum), and the metrics' 1 s matching window after sector entry is not
//! eaten up by the link delay.

use std::path::{Path, PathBuf};

use hir::metrics::{evaluate, percentile_sorted, DecodeMetrics, MetricOptions, ScoredSequence};
use hir::sectors::NO_INTENTION;
use hsc_record::Recording;
use shared::messages::INTENTION_NONE;
use shared::record::{IntentionTruthLine, OperatorCommandRec, Record};

/// The operator's true intention from `t_ns` on (operator clock, ns).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TruthSample {
    /// Time from which this intention holds, ns.
    pub t_ns: u64,
    /// The sector aimed at, `None` while the stick is released.
    pub sector: Option<usize>,
}

/// One command the session decoded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecodedSample {
    /// Command sequence number.
    pub seq: u64,
    /// Command stamp (operator clock), ns.
    pub stamp_ns: u64,
    /// Age of the command when the session decoded it (the measured one-way delay), ns.
    pub age_ns: u64,
    /// Raw hand force of the command, N.
    pub force_n: [f64; 2],
    /// Decoded Viterbi state.
    pub state: usize,
    /// Committed intention after this command.
    pub committed: Option<usize>,
    /// New sector of a committed change detected on this command.
    pub change_to: Option<usize>,
}

/// Why the truth side log could not be read.
#[derive(Debug, thiserror::Error)]
pub enum TruthLogError {
    /// The file could not be read (missing, unreadable).
    #[error("intention truth log {path}: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// A line is not an `IntentionTruthLine` or goes back in time.
    #[error("intention truth log {path}:{line}: {message}")]
    Malformed {
        /// File.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// The file has no samples.
    #[error("intention truth log {path}: no samples")]
    Empty {
        /// File.
        path: PathBuf,
    },
}

/// Why a run's live intention could not be scored.
#[derive(Debug, thiserror::Error)]
pub enum LiveIntentionError {
    /// The truth side log is unusable.
    #[error(transparent)]
    TruthLog(#[from] TruthLogError),
    /// No ground truth: the recording has no `/hir/intention_truth` records and no side log was
    /// given.
    #[error("no intention ground truth: the recording has no /hir/intention_truth records and no truth log was given")]
    NoTruth,
    /// The recording has no decoded command.
    #[error("no decoded intention in the recording (no /operator/command + /hir/intention pair)")]
    NoDecoded,
    /// The command stamps span far more command periods than there are commands (a clock jump).
    #[error("decoded commands span {slots} command periods for {samples} commands: the stamps are not on one clock")]
    Gaps {
        /// Command periods spanned.
        slots: u64,
        /// Decoded commands.
        samples: usize,
    },
}

/// A decoded stream joined with the truth on the command grid ([`join`]).
#[derive(Debug, Clone, PartialEq)]
pub struct JoinedSequence {
    /// Command rate of the grid, Hz.
    pub rate_hz: f64,
    /// True label per slot (sector, or [`NO_INTENTION`]).
    pub labels: Vec<usize>,
    /// Raw force per slot, N.
    pub forces_n: Vec<[f64; 2]>,
    /// Viterbi state per slot.
    pub decoded: Vec<usize>,
    /// Committed intention per slot.
    pub committed: Vec<Option<usize>>,
    /// Change events `(slot, new sector)`.
    pub events: Vec<(usize, usize)>,
    /// Slots without a decoded command (holding the previous decode).
    pub held: usize,
}

/// The live intention scores of a run (`summary.json` `live_intention`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LiveIntention {
    /// Where the truth came from (`/hir/intention_truth` or the side log's path).
    pub truth_source: String,
    /// Scored sequences (one per run).
    pub sequences: usize,
    /// Slots scored (master command periods).
    pub samples: usize,
    /// Slots without a decoded command.
    pub held_samples: usize,
    /// Scored time, min.
    pub duration_min: f64,
    /// True intention changes (onset excluded).
    pub true_changes: usize,
    /// True changes detected within the matching window.
    pub detected: usize,
    /// True changes not detected.
    pub missed: usize,
    /// Committed change events.
    pub events: usize,
    /// Events that detected no true change.
    pub false_changes: usize,
    /// Detected / events (1 without events).
    pub precision: f64,
    /// Detected / true changes (1 without changes).
    pub recall: f64,
    /// False changes per minute.
    pub false_changes_per_min: f64,
    /// Committed-intention accuracy outside the transitions.
    pub committed_accuracy_settled: f64,
    /// Committed-intention accuracy over every slot.
    pub committed_accuracy_strict: f64,
    /// Viterbi state accuracy over pushed slots.
    pub state_accuracy: f64,
    /// Latencies of the detected changes from sector entry (command clock), ms, ascending.
    pub latencies_ms: Vec<f64>,
    /// Median latency from sector entry, ms.
    pub latency_p50_ms: Option<f64>,
    /// 90th-percentile (nearest rank) latency from sector entry, ms.
    pub latency_p90_ms: Option<f64>,
    /// Median one-way delay of the decoded commands, ms (latency at the vehicle = latency +
    /// this).
    pub one_way_delay_ms_p50: Option<f64>,
}

impl LiveIntention {
    fn from_metrics(m: &DecodeMetrics, truth_source: String, held: usize, ages_ms: &[f64]) -> Self {
        let ms = |v: Option<f64>| v.map(|s| s * 1e3);
        Self {
            truth_source,
            sequences: usize::from(m.samples > 0),
            samples: m.samples,
            held_samples: held,
            duration_min: m.duration_min,
            true_changes: m.true_changes,
            detected: m.detected,
            missed: m.missed,
            events: m.events,
            false_changes: m.false_changes,
            precision: m.precision(),
            recall: m.recall(),
            false_changes_per_min: m.false_changes_per_min,
            committed_accuracy_settled: m.committed_accuracy_settled,
            committed_accuracy_strict: m.committed_accuracy_strict,
            state_accuracy: m.state_accuracy,
            latencies_ms: m.latencies_s.iter().map(|s| s * 1e3).collect(),
            latency_p50_ms: ms(m.median_latency_s),
            latency_p90_ms: ms(m.p90_latency_s),
            one_way_delay_ms_p50: percentile_sorted(ages_ms, 0.5),
        }
    }

    /// Pools runs (a batch): counts summed, precision / recall / false changes per minute from
    /// the sums, latencies pooled, accuracies weighted by the samples; `None` for no runs.
    pub fn pooled<'a>(runs: impl IntoIterator<Item = &'a LiveIntention>) -> Option<Self> {
        let runs: Vec<&LiveIntention> = runs.into_iter().collect();
        if runs.is_empty() {
            return None;
        }
        let sum = |f: fn(&LiveIntention) -> usize| runs.iter().map(|r| f(r)).sum::<usize>();
        let samples = sum(|r| r.samples);
        let weighted = |f: fn(&LiveIntention) -> f64| {
            if samples == 0 {
                0.0
            } else {
                runs.iter().map(|r| f(r) * r.samples as f64).sum::<f64>() / samples as f64
            }
        };
        let (true_changes, detected, events, false_changes) = (
            sum(|r| r.true_changes),
            sum(|r| r.detected),
            sum(|r| r.events),
            sum(|r| r.false_changes),
        );
        let duration_min: f64 = runs.iter().map(|r| r.duration_min).sum();
        let mut latencies_ms: Vec<f64> = runs.iter().flat_map(|r| r.latencies_ms.clone()).collect();
        latencies_ms.sort_by(f64::total_cmp);
        let mut delays: Vec<f64> = runs.iter().filter_map(|r| r.one_way_delay_ms_p50).collect();
        delays.sort_by(f64::total_cmp);
        Some(Self {
            truth_source: format!("{} runs", runs.len()),
            sequences: sum(|r| r.sequences),
            samples,
            held_samples: sum(|r| r.held_samples),
            duration_min,
            true_changes,
            detected,
            missed: sum(|r| r.missed),
            events,
            false_changes,
            precision: if events == 0 {
                1.0
            } else {
                (events - false_changes) as f64 / events as f64
            },
            recall: if true_changes == 0 {
                1.0
            } else {
                detected as f64 / true_changes as f64
            },
            false_changes_per_min: if duration_min > 0.0 {
                false_changes as f64 / duration_min
            } else {
                0.0
            },
            committed_accuracy_settled: weighted(|r| r.committed_accuracy_settled),
            committed_accuracy_strict: weighted(|r| r.committed_accuracy_strict),
            state_accuracy: weighted(|r| r.state_accuracy),
            latency_p50_ms: percentile_sorted(&latencies_ms, 0.5),
            latency_p90_ms: percentile_sorted(&latencies_ms, 0.9),
            latencies_ms,
            one_way_delay_ms_p50: percentile_sorted(&delays, 0.5),
        })
    }

    /// One line: precision, recall, false changes per minute, missed, latency, accuracy, delay.
    pub fn line(&self) -> String {
        let ms = |v: Option<f64>| v.map_or("n/a".into(), |v| format!("{v:.0}"));
        format!(
            "intention: precision {:.2}, recall {:.2} ({}/{} true changes, {} missed), {} false \
             changes ({:.2} /min over {:.2} min), latency p50/p90 {}/{} ms from sector entry, \
             committed accuracy {:.1} % settled / {:.1} % strict, one-way delay {} ms, {} \
             sequence(s), truth: {}",
            self.precision,
            self.recall,
            self.detected,
            self.true_changes,
            self.missed,
            self.false_changes,
            self.false_changes_per_min,
            self.duration_min,
            ms(self.latency_p50_ms),
            ms(self.latency_p90_ms),
            self.committed_accuracy_settled * 100.0,
            self.committed_accuracy_strict * 100.0,
            ms(self.one_way_delay_ms_p50),
            self.sequences,
            self.truth_source,
        )
    }
}

/// The decoded commands of a recording, in order (see the module doc).
pub fn decoded_samples(rec: &Recording) -> Vec<DecodedSample> {
    let mut out: Vec<DecodedSample> = Vec::new();
    let mut command: Option<(u64, OperatorCommandRec)> = None;
    let mut last_decode_ns: Option<u64> = None;
    for (t_ns, r) in &rec.records {
        match r {
            Record::Operator(c) => command = Some((*t_ns, *c)),
            Record::Intention(i) => {
                if let Some((tc, c)) = command.take().filter(|(tc, _)| tc == t_ns) {
                    let age_ns = if c.age_ms.is_finite() && c.age_ms > 0.0 {
                        (c.age_ms * 1e6).round() as u64
                    } else {
                        0
                    };
                    out.push(DecodedSample {
                        seq: c.seq,
                        stamp_ns: tc.saturating_sub(age_ns),
                        age_ns,
                        force_n: [c.f1_n, c.f2_n],
                        state: i.state as usize,
                        committed: (i.committed != INTENTION_NONE).then_some(i.committed as usize),
                        change_to: None,
                    });
                    last_decode_ns = Some(*t_ns);
                }
            }
            Record::IntentionChange(ch) if last_decode_ns == Some(*t_ns) => {
                if let Some(last) = out.last_mut() {
                    last.change_to = Some(ch.to_state as usize);
                }
            }
            _ => {}
        }
    }
    out
}

/// The `/hir/intention_truth` records of a recording as truth samples (stamped like the
/// commands).
pub fn truth_from_recording(rec: &Recording) -> Vec<TruthSample> {
    rec.iter(|r| match r {
        Record::IntentionTruth(t) => Some(TruthSample {
            t_ns: t.stamp_ns,
            sector: (t.sector != INTENTION_NONE).then_some(t.sector as usize),
        }),
        _ => None,
    })
    .collect()
}

/// Parses the text of a truth side log (`path` names it in errors): one
/// [`IntentionTruthLine`] JSON object per line, blank lines skipped, times non-decreasing.
pub fn parse_truth_log(text: &str, path: &Path) -> Result<Vec<TruthSample>, TruthLogError> {
    let mut out: Vec<TruthSample> = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let line_no = k + 1;
        if line.trim().is_empty() {
            continue;
        }
        let malformed = |message: String| TruthLogError::Malformed {
            path: path.to_path_buf(),
            line: line_no,
            message,
        };
        let l: IntentionTruthLine =
            serde_json::from_str(line).map_err(|e| malformed(e.to_string()))?;
        if out.last().is_some_and(|p| l.t_ns < p.t_ns) {
            return Err(malformed(format!(
                "t_ns {} goes back from the previous line",
                l.t_ns
            )));
        }
        out.push(TruthSample {
            t_ns: l.t_ns,
            sector: l.sector.map(|s| s as usize),
        });
    }
    if out.is_empty() {
        return Err(TruthLogError::Empty {
            path: path.to_path_buf(),
        });
    }
    Ok(out)
}

/// Reads a truth side log ([`parse_truth_log`]).
pub fn read_truth_log(path: &Path) -> Result<Vec<TruthSample>, TruthLogError> {
    let text = std::fs::read_to_string(path).map_err(|source| TruthLogError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_truth_log(&text, path)
}

/// Largest number of command periods a run may span per decoded command (beyond it the stamps
/// are taken to be on different clocks).
const MAX_SLOTS_PER_SAMPLE: u64 = 8;

/// Joins decoded samples (in order) with the truth (non-decreasing times) on the command grid;
/// `fallback_rate_hz` is the command rate when the stamps cannot tell it (fewer than two
/// consecutive commands). See the module doc.
pub fn join(
    truth: &[TruthSample],
    decoded: &[DecodedSample],
    fallback_rate_hz: f64,
) -> Result<JoinedSequence, LiveIntentionError> {
    let first = decoded.first().ok_or(LiveIntentionError::NoDecoded)?;
    // The command period: the median stamp step between consecutive sequence numbers.
    let mut steps: Vec<f64> = decoded
        .windows(2)
        .filter(|w| w[1].seq == w[0].seq + 1 && w[1].stamp_ns > w[0].stamp_ns)
        .map(|w| (w[1].stamp_ns - w[0].stamp_ns) as f64)
        .collect();
    steps.sort_by(f64::total_cmp);
    let fallback_period = if fallback_rate_hz.is_finite() && fallback_rate_hz > 0.0 {
        1e9 / fallback_rate_hz
    } else {
        2e7
    };
    let period_ns = percentile_sorted(&steps, 0.5).unwrap_or(fallback_period);
    let slot_of =
        |stamp: u64| (stamp.saturating_sub(first.stamp_ns) as f64 / period_ns).round() as u64;
    let mut slots: Vec<u64> = Vec::with_capacity(decoded.len());
    for d in decoded {
        let s = slot_of(d.stamp_ns);
        // Keep the slots strictly increasing (two stamps rounding onto one slot).
        let s = slots.last().map_or(s, |&p| s.max(p + 1));
        slots.push(s);
    }
    let n_slots = slots.last().map_or(0, |&s| s + 1);
    let bound = MAX_SLOTS_PER_SAMPLE * decoded.len() as u64 + 1000;
    if n_slots > bound {
        return Err(LiveIntentionError::Gaps {
            slots: n_slots,
            samples: decoded.len(),
        });
    }
    let n = n_slots as usize;
    let truth_at = |t_ns: u64| -> usize {
        let k = truth.partition_point(|s| s.t_ns <= t_ns);
        k.checked_sub(1)
            .and_then(|k| truth[k].sector)
            .unwrap_or(NO_INTENTION)
    };
    let mut j = JoinedSequence {
        rate_hz: 1e9 / period_ns,
        labels: Vec::with_capacity(n),
        forces_n: Vec::with_capacity(n),
        decoded: Vec::with_capacity(n),
        committed: Vec::with_capacity(n),
        events: Vec::new(),
        held: 0,
    };
    let mut next = 0usize;
    let mut current = *first;
    let mut current_slot = 0u64;
    for slot in 0..n_slots {
        let stamp = if next < decoded.len() && slots[next] == slot {
            current = decoded[next];
            current_slot = slot;
            next += 1;
            if let Some(to) = current.change_to {
                j.events.push((slot as usize, to));
            }
            current.stamp_ns
        } else {
            j.held += 1;
            current.stamp_ns + ((slot - current_slot) as f64 * period_ns) as u64
        };
        j.labels.push(truth_at(stamp));
        j.forces_n.push(current.force_n);
        j.decoded.push(current.state);
        j.committed.push(current.committed);
    }
    Ok(j)
}

/// Joins and scores with the metrics' default options (the scripted operator's 8 sectors of
/// the +-40 degree fan, the 1 N deadband, the 1 s matching window) at the grid's rate.
pub fn score(
    truth: &[TruthSample],
    decoded: &[DecodedSample],
    fallback_rate_hz: f64,
    truth_source: String,
) -> Result<LiveIntention, LiveIntentionError> {
    let j = join(truth, decoded, fallback_rate_hz)?;
    let options = MetricOptions {
        sample_rate_hz: j.rate_hz,
        ..MetricOptions::default()
    };
    let m = evaluate(
        &[ScoredSequence {
            labels: &j.labels,
            forces_n: &j.forces_n,
            decoded: &j.decoded,
            committed: &j.committed,
            events: &j.events,
        }],
        &options,
    );
    let mut ages: Vec<f64> = decoded.iter().map(|d| d.age_ns as f64 * 1e-6).collect();
    ages.sort_by(f64::total_cmp);
    Ok(LiveIntention::from_metrics(&m, truth_source, j.held, &ages))
}

/// Scores a recording against the truth side log `truth_log`, or against its own
/// `/hir/intention_truth` records when none is given.
pub fn score_recording(
    rec: &Recording,
    truth_log: Option<&Path>,
) -> Result<LiveIntention, LiveIntentionError> {
    let (truth, source) = match truth_log {
        Some(p) => (read_truth_log(p)?, p.display().to_string()),
        None => {
            let t = truth_from_recording(rec);
            if t.is_empty() {
                return Err(LiveIntentionError::NoTruth);
            }
            (t, shared::record::TOPIC_INTENTION_TRUTH.to_string())
        }
    };
    score(&truth, &decoded_samples(rec), rec.meta.rate_hz, source)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn force(k: usize) -> [f64; 2] {
        let a = hir::sectors::sector_centre_rad(k, 8, 40f64.to_radians());
        [10.0 * a.cos(), 10.0 * a.sin()]
    }

    /// 50 Hz commands stamped from 1 s; the operator releases (0 .. 0.2 s), pushes sector 4
    /// (0.2 .. 4 s), sector 1 (4 .. 6 s), sector 4 again (6 s ..), 10 s in all. Truth samples
    /// at the command stamps; the hand enters a sector 2 commands after the decision.
    fn truth_and_forces() -> (Vec<TruthSample>, Vec<[f64; 2]>) {
        let label = |k: u64| match k {
            0..=9 => None,
            10..=199 => Some(4),
            200..=299 => Some(1),
            _ => Some(4),
        };
        let truth = (0..500)
            .map(|k| TruthSample {
                t_ns: 1_000 * MS + k * 20 * MS,
                sector: label(k),
            })
            .collect();
        let forces = (0..500u64)
            .map(|k| match label(k.saturating_sub(2)) {
                None => [0.0, 0.0],
                Some(s) => force(s),
            })
            .collect();
        (truth, forces)
    }

    /// The decoder of the test: commits `lag` commands after the hand entered the sector, decodes
    /// every command `delay_ms` after its stamp, plus `extra` events.
    fn decoded(delay_ms: u64, lag: u64, extra: &[(u64, usize)]) -> Vec<DecodedSample> {
        let (truth, forces) = truth_and_forces();
        let mut committed = None;
        (0..500u64)
            .map(|k| {
                let seen = k
                    .checked_sub(2 + lag)
                    .and_then(|i| truth[i as usize].sector);
                let mut change_to = (seen != committed && seen.is_some()).then(|| seen.unwrap());
                committed = seen;
                if let Some(&(_, to)) = extra.iter().find(|(at, _)| *at == k) {
                    change_to = Some(to);
                }
                DecodedSample {
                    seq: k,
                    stamp_ns: truth[k as usize].t_ns,
                    age_ns: delay_ms * MS,
                    force_n: forces[k as usize],
                    state: seen.unwrap_or(0),
                    committed,
                    change_to,
                }
            })
            .collect()
    }

    #[test]
    fn the_join_places_each_decode_at_its_command_stamp_whatever_the_delay() {
        let (truth, _) = truth_and_forces();
        // A false change at 8 s (sector 6, nothing true there).
        for delay_ms in [0, 100, 300] {
            let d = decoded(delay_ms, 3, &[(400, 6)]);
            let live = score(&truth, &d, 50.0, "test".into()).unwrap();
            assert_eq!(live.sequences, 1);
            assert_eq!(live.samples, 500);
            assert_eq!(live.held_samples, 0);
            // True changes: release -> 4, 4 -> 1, 1 -> 4; all detected 3 commands (60 ms)
            // after sector entry; the extra event is the one false change.
            assert_eq!(
                (live.true_changes, live.detected, live.missed),
                (3, 3, 0),
                "{live:?}"
            );
            assert_eq!((live.events, live.false_changes), (4, 1));
            assert!((live.precision - 0.75).abs() < 1e-12);
            assert_eq!(live.recall, 1.0);
            assert!((live.false_changes_per_min - 1.0 / (10.0 / 60.0)).abs() < 1e-9);
            assert_eq!(live.latencies_ms, vec![60.0, 60.0, 60.0]);
            assert_eq!(live.one_way_delay_ms_p50, Some(delay_ms as f64));
        }
    }

    #[test]
    fn a_late_decoder_misses_and_lost_commands_hold_the_previous_decode() {
        let (truth, _) = truth_and_forces();
        // Committed 1.2 s after sector entry: outside the 1 s window, each a miss and a false
        // change.
        let late = score(&truth, &decoded(100, 60, &[]), 50.0, "test".into()).unwrap();
        assert_eq!((late.detected, late.missed, late.false_changes), (0, 3, 3));
        assert_eq!((late.precision, late.recall), (0.0, 0.0));
        // Every fifth command lost: the grid keeps its 500 slots; a change decoded on a lost
        // command is detected on the next one, 20 ms later.
        let mut d = decoded(100, 3, &[]);
        let mut pending = None;
        let mut kept = Vec::new();
        for s in d.drain(..) {
            if s.seq % 5 == 0 && s.seq > 0 {
                pending = pending.or(s.change_to);
                continue;
            }
            let change_to = match s.change_to {
                Some(to) => Some(to),
                None => pending.take(),
            };
            kept.push(DecodedSample { change_to, ..s });
        }
        let lossy = score(&truth, &kept, 50.0, "test".into()).unwrap();
        assert_eq!(lossy.samples, 500);
        assert_eq!(lossy.held_samples, 99);
        assert_eq!((lossy.detected, lossy.false_changes), (3, 0));
    }

    #[test]
    fn truth_logs_are_parsed_and_bad_ones_name_the_file_and_line() {
        let p = Path::new("/run/intention_truth.jsonl");
        let ok = parse_truth_log(
            "{\"t_ns\":5,\"command_stamp_ns\":null,\"sector\":null}\n\n{\"t_ns\":25,\"sector\":3}\n",
            p,
        )
        .unwrap();
        assert_eq!(
            ok,
            vec![
                TruthSample {
                    t_ns: 5,
                    sector: None
                },
                TruthSample {
                    t_ns: 25,
                    sector: Some(3)
                }
            ]
        );
        let e = parse_truth_log("{\"t_ns\":5,\"sector\":1}\n{\"t_ns\":x}\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("intention_truth.jsonl:2"), "{e}");
        let e = parse_truth_log("{\"t_ns\":5,\"sector\":1}\n{\"t_ns\":4,\"sector\":1}\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains(":2") && e.contains("goes back"), "{e}");
        let e = parse_truth_log("\n", p).unwrap_err().to_string();
        assert!(
            e.contains("intention_truth.jsonl") && e.contains("no samples"),
            "{e}"
        );
        let e = read_truth_log(Path::new("/nonexistent/truth.jsonl"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/truth.jsonl"), "{e}");
        assert!(matches!(
            join(&[], &[], 50.0),
            Err(LiveIntentionError::NoDecoded)
        ));
    }

    #[test]
    fn pooling_sums_the_counts() {
        let (truth, _) = truth_and_forces();
        let a = score(&truth, &decoded(0, 3, &[(400, 6)]), 50.0, "a".into()).unwrap();
        let b = score(&truth, &decoded(0, 3, &[]), 50.0, "b".into()).unwrap();
        let p = LiveIntention::pooled([&a, &b]).unwrap();
        assert_eq!(
            (p.sequences, p.true_changes, p.detected, p.false_changes),
            (2, 6, 6, 1)
        );
        assert!((p.precision - 6.0 / 7.0).abs() < 1e-12);
        assert!((p.false_changes_per_min - 1.0 / (20.0 / 60.0)).abs() < 1e-9);
        assert_eq!(p.latencies_ms.len(), 6);
        assert!(LiveIntention::pooled([]).is_none());
    }
}
