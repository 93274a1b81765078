//! The one set of intention-recognition metrics: a decoded stream scored against ground truth
//! (offline in `slave hir decode`, live in the session report).
//!
//! Definitions (per sequence; results are pooled over sequences):
//! - A *segment* is a maximal run of equal labels; a label is a sector or [`NO_INTENTION`]
//!   (released stick). A *true change* is a segment with a sector label that starts at `t > 0`
//!   (from another sector or from a release); the segment at sample 0 is the *onset* (it may be
//!   matched, it has no latency and is not counted as a change).
//! - **Sector entry** of a segment: the first sample in it whose force is a push (`|F|` at least
//!   `deadband_n`) pointing into the labelled sector; the segment start if that never happens
//!   (counted in `never_entered`). The label switches when the operator decides, the hand then
//!   takes 100-300 ms to turn: latency is measured from the entry, not from the decision.
//! - A committed change event at sample `s` *detects* the segment containing `s` when its new
//!   sector equals the segment's label, it is the first such event there, and `s - entry` is at
//!   most `max_latency_s` (the **matching window**: from the decision until `max_latency_s`
//!   after sector entry). Its latency is `max(0, s - entry) / rate`. Every other event is a
//!   **false change**; true changes never detected are **missed**.
//! - **State accuracy**: fraction of pushed samples (label not [`NO_INTENTION`]) whose Viterbi
//!   state equals the label.
//! - **Committed accuracy**: fraction of samples whose committed intention equals the label
//!   (none = [`NO_INTENTION`]). *Strict* over every sample; *settled* leaves out each transition,
//!   from the decision until `settle_s` after sector entry (for a release: after the force fell
//!   below the deadband), the time the operator's hand and the detector are allowed.
//! - **Precision** = detected / events, **recall** = detected / true changes.

use super::sectors::{force_angle_rad, force_magnitude_n, sector_of_angle, NO_INTENTION};

/// One sequence's decoding, as the scorer sees it.
#[derive(Debug, Clone, Copy)]
pub struct ScoredSequence<'a> {
    /// Ground-truth label per sample (sector, or [`NO_INTENTION`]).
    pub labels: &'a [usize],
    /// Raw force per sample, N (sector entry).
    pub forces_n: &'a [[f64; 2]],
    /// Viterbi state per sample.
    pub decoded: &'a [usize],
    /// Committed intention per sample.
    pub committed: &'a [Option<usize>],
    /// Change events as `(sample index, new sector)`, in time order.
    pub events: &'a [(usize, usize)],
}

impl<'a> ScoredSequence<'a> {
    /// The scorer's view of a sequence decoded by
    /// [`super::online::OnlineDecoder::decode_sequence`], against its `labels`.
    pub fn of(
        labels: &'a [usize],
        forces_n: &'a [[f64; 2]],
        decoded: &'a super::online::DecodedSequence,
    ) -> Self {
        Self {
            labels,
            forces_n,
            decoded: &decoded.states,
            committed: &decoded.committed,
            events: &decoded.events,
        }
    }
}

/// Decodes each `(labels, forces)` sequence in order with `decoder`
/// ([`super::online::OnlineDecoder::decode_sequence`]: the stream restarts per sequence, an
/// adapting model carries over) and scores them together with [`evaluate`].
pub fn decode_and_evaluate<'a>(
    decoder: &mut super::online::OnlineDecoder,
    sequences: impl IntoIterator<Item = (&'a [usize], &'a [[f64; 2]])>,
    o: &MetricOptions,
) -> DecodeMetrics {
    let inputs: Vec<(&[usize], &[[f64; 2]])> = sequences.into_iter().collect();
    let decoded: Vec<_> = inputs
        .iter()
        .map(|(_, f)| decoder.decode_sequence(f))
        .collect();
    let scored: Vec<ScoredSequence<'_>> = inputs
        .iter()
        .zip(&decoded)
        .map(|((l, f), d)| ScoredSequence::of(l, f, d))
        .collect();
    evaluate(&scored, o)
}

/// How to score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MetricOptions {
    /// Sample rate, Hz.
    pub sample_rate_hz: f64,
    /// Matching window after sector entry, s.
    pub max_latency_s: f64,
    /// Transition allowance of the settled committed accuracy after sector entry, s.
    pub settle_s: f64,
    /// Sectors of the labels (sector entry).
    pub n_sectors: usize,
    /// Half angle of the fan, rad.
    pub fan_half_angle_rad: f64,
    /// Raw |F| below which the stick counts as released, N.
    pub deadband_n: f64,
}

impl Default for MetricOptions {
    fn default() -> Self {
        Self {
            sample_rate_hz: 50.0,
            max_latency_s: 1.0,
            settle_s: 0.15,
            n_sectors: 8,
            fan_half_angle_rad: super::sectors::DEFAULT_FAN_HALF_ANGLE_RAD,
            deadband_n: super::features::DEFAULT_DEADBAND_N,
        }
    }
}

/// Pooled scores.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodeMetrics {
    /// Samples scored.
    pub samples: usize,
    /// Viterbi state accuracy over pushed samples.
    pub state_accuracy: f64,
    /// Committed-intention accuracy over every sample.
    pub committed_accuracy_strict: f64,
    /// Committed-intention accuracy outside the transitions.
    pub committed_accuracy_settled: f64,
    /// True intention changes (onsets excluded).
    pub true_changes: usize,
    /// True changes detected within the matching window.
    pub detected: usize,
    /// True changes not detected.
    pub missed: usize,
    /// Segments whose force never entered the labelled sector.
    pub never_entered: usize,
    /// Latencies from sector entry of detected true changes (s), sorted ascending.
    pub latencies_s: Vec<f64>,
    /// Median latency (s), `None` if nothing was detected.
    pub median_latency_s: Option<f64>,
    /// 90th percentile (nearest rank) latency (s), `None` if nothing was detected.
    pub p90_latency_s: Option<f64>,
    /// Change events.
    pub events: usize,
    /// Events that detected nothing.
    pub false_changes: usize,
    /// Total scored time (min).
    pub duration_min: f64,
    /// `false_changes / duration_min` (0 for an empty input).
    pub false_changes_per_min: f64,
}

impl DecodeMetrics {
    /// Missed true changes as a fraction of the true changes (0 without changes).
    pub fn missed_fraction(&self) -> f64 {
        ratio(self.missed, self.true_changes)
    }

    /// Detected / events (1 without events).
    pub fn precision(&self) -> f64 {
        if self.events == 0 {
            1.0
        } else {
            ratio(self.detected_events(), self.events)
        }
    }

    /// Detected / true changes (1 without changes).
    pub fn recall(&self) -> f64 {
        if self.true_changes == 0 {
            1.0
        } else {
            ratio(self.detected, self.true_changes)
        }
    }

    fn detected_events(&self) -> usize {
        self.events - self.false_changes
    }
}

fn ratio(a: usize, b: usize) -> f64 {
    if b == 0 {
        0.0
    } else {
        a as f64 / b as f64
    }
}

/// Nearest-rank percentile of sorted values (`q` in 0..=1).
pub fn percentile_sorted(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let rank = (q * sorted.len() as f64).ceil().max(1.0) as usize;
    Some(sorted[rank.min(sorted.len()) - 1])
}

/// Scores decoded sequences; see the module doc for the definitions.
pub fn evaluate(sequences: &[ScoredSequence<'_>], o: &MetricOptions) -> DecodeMetrics {
    let rate = if o.sample_rate_hz > 0.0 {
        o.sample_rate_hz
    } else {
        50.0
    };
    let settle = (o.settle_s.max(0.0) * rate).round() as usize;
    let window = o.max_latency_s.max(0.0) * rate;
    let mut m = DecodeMetrics {
        samples: 0,
        state_accuracy: 0.0,
        committed_accuracy_strict: 0.0,
        committed_accuracy_settled: 0.0,
        true_changes: 0,
        detected: 0,
        missed: 0,
        never_entered: 0,
        latencies_s: Vec::new(),
        median_latency_s: None,
        p90_latency_s: None,
        events: 0,
        false_changes: 0,
        duration_min: 0.0,
        false_changes_per_min: 0.0,
    };
    let (mut pushed, mut state_ok, mut strict_ok, mut settled_n, mut settled_ok) = (0, 0, 0, 0, 0);
    for s in sequences {
        let len = s
            .labels
            .len()
            .min(s.decoded.len())
            .min(s.committed.len())
            .min(s.forces_n.len());
        let labels = &s.labels[..len];
        m.samples += len;
        let starts: Vec<usize> = std::iter::once(0)
            .chain((1..len).filter(|&t| labels[t] != labels[t - 1]))
            .filter(|_| len > 0)
            .collect();
        let end_of = |k: usize| starts.get(k + 1).copied().unwrap_or(len);
        let in_sector = |t: usize, k: usize| {
            let f = s.forces_n[t];
            force_magnitude_n(f) >= o.deadband_n
                && sector_of_angle(force_angle_rad(f), o.n_sectors, o.fan_half_angle_rad) == k
        };
        let entries: Vec<usize> = (0..starts.len())
            .map(|k| {
                let (a, b) = (starts[k], end_of(k));
                let label = labels[a];
                let hit = if label == NO_INTENTION {
                    (a..b).find(|&t| force_magnitude_n(s.forces_n[t]) < o.deadband_n)
                } else {
                    (a..b).find(|&t| in_sector(t, label))
                };
                if hit.is_none() && label != NO_INTENTION {
                    m.never_entered += 1;
                }
                hit.unwrap_or(a)
            })
            .collect();
        // Accuracy.
        for (t, &l) in labels.iter().enumerate() {
            let truth = (l != NO_INTENTION).then_some(l);
            if truth.is_some() {
                pushed += 1;
                state_ok += usize::from(s.decoded[t] == l);
            }
            let ok = s.committed[t] == truth;
            strict_ok += usize::from(ok);
            let seg = starts.partition_point(|&st| st <= t).saturating_sub(1);
            let transition = seg > 0 && t < entries[seg] + settle;
            if !transition {
                settled_n += 1;
                settled_ok += usize::from(ok);
            }
        }
        // Changes.
        let mut matched = vec![false; starts.len()];
        for &(at, to) in s.events {
            if at >= len {
                continue;
            }
            m.events += 1;
            let seg = starts.partition_point(|&st| st <= at).saturating_sub(1);
            let entry = entries[seg];
            let ok =
                !matched[seg] && labels[starts[seg]] == to && (at as f64) <= entry as f64 + window;
            if ok {
                matched[seg] = true;
                if seg > 0 {
                    m.latencies_s.push(at.saturating_sub(entry) as f64 / rate);
                }
            } else {
                m.false_changes += 1;
            }
        }
        for k in 1..starts.len() {
            if labels[starts[k]] != NO_INTENTION {
                m.true_changes += 1;
                if matched[k] {
                    m.detected += 1;
                } else {
                    m.missed += 1;
                }
            }
        }
    }
    m.latencies_s.sort_by(f64::total_cmp);
    m.median_latency_s = percentile_sorted(&m.latencies_s, 0.5);
    m.p90_latency_s = percentile_sorted(&m.latencies_s, 0.9);
    let frac = |a: usize, b: usize| if b > 0 { a as f64 / b as f64 } else { 0.0 };
    m.state_accuracy = frac(state_ok, pushed);
    m.committed_accuracy_strict = frac(strict_ok, m.samples);
    m.committed_accuracy_settled = frac(settled_ok, settled_n);
    m.duration_min = m.samples as f64 / rate / 60.0;
    m.false_changes_per_min = if m.duration_min > 0.0 {
        m.false_changes as f64 / m.duration_min
    } else {
        0.0
    };
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    fn force(k: usize) -> [f64; 2] {
        let a = super::super::sectors::sector_centre_rad(k, 8, 40f64.to_radians());
        [10.0 * a.cos(), 10.0 * a.sin()]
    }

    #[test]
    fn latency_is_measured_from_sector_entry_and_false_changes_are_counted() {
        // 50 Hz: [0..100) sector 1, [100..200) sector 4 (the hand enters it at 105),
        // [200..250) released, [250..300) sector 4 again.
        let mut labels = vec![1; 100];
        labels.extend(vec![4; 100]);
        labels.extend(vec![NO_INTENTION; 50]);
        labels.extend(vec![4; 50]);
        let mut forces: Vec<[f64; 2]> = labels
            .iter()
            .map(|&l| {
                if l == NO_INTENTION {
                    [0.1, 0.0]
                } else {
                    force(l)
                }
            })
            .collect();
        forces[100..105].iter_mut().for_each(|f| *f = force(2));
        let decoded: Vec<usize> = labels.iter().map(|&l| l.min(7)).collect();
        let mut committed: Vec<Option<usize>> = labels
            .iter()
            .map(|&l| (l != NO_INTENTION).then_some(l))
            .collect();
        committed[100..108].iter_mut().for_each(|c| *c = Some(1));
        let events = [(2, 1), (108, 4), (150, 6), (255, 4)];
        let m = evaluate(
            &[ScoredSequence {
                labels: &labels,
                forces_n: &forces,
                decoded: &decoded,
                committed: &committed,
                events: &events,
            }],
            &MetricOptions::default(),
        );
        assert_eq!(m.samples, 300);
        assert_eq!(m.true_changes, 2);
        assert_eq!((m.detected, m.missed), (2, 0));
        // 108 - 105 = 3 samples = 60 ms; 255 - 250 = 100 ms.
        assert!(
            (m.latencies_s[0] - 0.06).abs() < 1e-12,
            "{:?}",
            m.latencies_s
        );
        assert!((m.latencies_s[1] - 0.1).abs() < 1e-12);
        assert_eq!((m.events, m.false_changes), (4, 1));
        assert!((m.precision() - 0.75).abs() < 1e-12 && m.recall() == 1.0);
        assert!((m.committed_accuracy_strict - 292.0 / 300.0).abs() < 1e-12);
        // The 8 wrong samples lie inside the transition window (100 .. 105 + 7.5).
        assert_eq!(m.committed_accuracy_settled, 1.0);
        assert!((m.false_changes_per_min - 1.0 / 0.1).abs() < 1e-9);
    }

    #[test]
    fn late_detection_is_a_false_change_and_a_miss_and_empty_input_is_zero() {
        let labels = [vec![0; 10], vec![1; 200]].concat();
        let forces: Vec<[f64; 2]> = labels.iter().map(|&l| force(l)).collect();
        let committed: Vec<Option<usize>> = labels.iter().map(|&l| Some(l)).collect();
        let m = evaluate(
            &[ScoredSequence {
                labels: &labels,
                forces_n: &forces,
                decoded: &labels,
                committed: &committed,
                events: &[(0, 0), (150, 1)],
            }],
            &MetricOptions::default(),
        );
        assert_eq!((m.detected, m.missed, m.false_changes), (0, 1, 1));
        assert_eq!(m.missed_fraction(), 1.0);
        let e = evaluate(&[], &MetricOptions::default());
        assert_eq!(e.samples, 0);
        assert_eq!(e.median_latency_s, None);
        assert_eq!(e.false_changes_per_min, 0.0);
    }

    #[test]
    fn percentile_is_nearest_rank() {
        let v: Vec<f64> = (1..=10).map(f64::from).collect();
        assert_eq!(percentile_sorted(&v, 0.9), Some(9.0));
        assert_eq!(percentile_sorted(&v, 0.5), Some(5.0));
        assert_eq!(percentile_sorted(&v, 0.0), Some(1.0));
        assert_eq!(percentile_sorted(&[], 0.5), None);
    }
}
