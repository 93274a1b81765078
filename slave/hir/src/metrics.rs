//! Scoring a decoded stream against ground-truth labels: per-sample accuracy, detection latency of
//! true intention changes and false triggers per minute.
//!
//! Definitions (per sequence; results are pooled over sequences):
//! - A *true change* is a sample `t > 0` whose label differs from the label at `t - 1`; it starts a
//!   *segment* that lasts until the next true change. The segment starting at sample 0 is the
//!   *onset*: matching it is not a false trigger, but it has no latency.
//! - A change event at sample `s` *detects* the segment containing `s` when its new sector equals
//!   the segment's label, it is the first such event in the segment, and `s - start` is at most
//!   `max_latency_s`. Its latency is `(s - start) / sample_rate_hz`.
//! - Every other event is a *false trigger*. Segments never detected are *missed*.

/// One sequence's decoding, as the scorer sees it.
#[derive(Debug, Clone, Copy)]
pub struct ScoredSequence<'a> {
    /// Ground-truth sector per sample.
    pub labels: &'a [usize],
    /// Decoded sector per sample (same length as `labels`).
    pub decoded: &'a [usize],
    /// Change events as `(sample index, new sector)`, in time order.
    pub events: &'a [(usize, usize)],
}

/// Pooled scores.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodeMetrics {
    /// Samples scored.
    pub samples: usize,
    /// Fraction of samples whose decoded sector equals the label.
    pub accuracy: f64,
    /// True intention changes (onsets excluded).
    pub true_changes: usize,
    /// True changes detected within the latency window.
    pub detected: usize,
    /// Latencies of detected true changes (s), sorted ascending.
    pub latencies_s: Vec<f64>,
    /// Median latency (s), `None` if nothing was detected.
    pub median_latency_s: Option<f64>,
    /// 90th percentile (nearest rank) latency (s), `None` if nothing was detected.
    pub p90_latency_s: Option<f64>,
    /// Events that detected nothing.
    pub false_triggers: usize,
    /// Total scored time (min).
    pub duration_min: f64,
    /// `false_triggers / duration_min` (0 for an empty input).
    pub false_triggers_per_min: f64,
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
pub fn evaluate(
    sequences: &[ScoredSequence<'_>],
    sample_rate_hz: f64,
    max_latency_s: f64,
) -> DecodeMetrics {
    let mut samples = 0;
    let mut correct = 0;
    let mut true_changes = 0;
    let mut latencies = Vec::new();
    let mut false_triggers = 0;
    for s in sequences {
        let len = s.labels.len().min(s.decoded.len());
        samples += len;
        correct += s
            .labels
            .iter()
            .zip(s.decoded)
            .filter(|(a, b)| a == b)
            .count();
        let starts: Vec<usize> = std::iter::once(0)
            .chain((1..s.labels.len()).filter(|&t| s.labels[t] != s.labels[t - 1]))
            .collect();
        true_changes += starts.len() - usize::from(!starts.is_empty());
        let mut matched = vec![false; starts.len()];
        for &(at, to) in s.events {
            let seg = match starts.partition_point(|&st| st <= at) {
                0 => {
                    false_triggers += 1;
                    continue;
                }
                k => k - 1,
            };
            let start = starts[seg];
            let latency_s = (at - start) as f64 / sample_rate_hz;
            if !matched[seg] && s.labels.get(start) == Some(&to) && latency_s <= max_latency_s {
                matched[seg] = true;
                if seg > 0 {
                    latencies.push(latency_s);
                }
            } else {
                false_triggers += 1;
            }
        }
    }
    latencies.sort_by(f64::total_cmp);
    let duration_min = samples as f64 / sample_rate_hz / 60.0;
    DecodeMetrics {
        samples,
        accuracy: if samples > 0 {
            correct as f64 / samples as f64
        } else {
            0.0
        },
        true_changes,
        detected: latencies.len(),
        median_latency_s: percentile_sorted(&latencies, 0.5),
        p90_latency_s: percentile_sorted(&latencies, 0.9),
        latencies_s: latencies,
        false_triggers,
        duration_min,
        false_triggers_per_min: if duration_min > 0.0 {
            false_triggers as f64 / duration_min
        } else {
            0.0
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scores_latency_misses_and_false_triggers() {
        // 50 Hz; segments: [0..100) sector 1, [100..200) sector 4, [200..210) sector 2, [210..300) 4.
        let mut labels = vec![1; 100];
        labels.extend(vec![4; 100]);
        labels.extend(vec![2; 10]);
        labels.extend(vec![4; 90]);
        let mut decoded = labels.clone();
        decoded[100..103].iter_mut().for_each(|d| *d = 1);
        let events = [(1, 1), (103, 4), (150, 6), (151, 4), (215, 4)];
        let m = evaluate(
            &[ScoredSequence {
                labels: &labels,
                decoded: &decoded,
                events: &events,
            }],
            50.0,
            1.0,
        );
        assert_eq!(m.samples, 300);
        assert!((m.accuracy - 297.0 / 300.0).abs() < 1e-12);
        assert_eq!(m.true_changes, 3);
        // Onset matched (no latency), 103 detects the change at 100 (60 ms), 215 detects 210 (100 ms);
        // the segment of sector 2 is missed; (150, 6) and (151, 4) are false triggers.
        assert_eq!(m.detected, 2);
        assert_eq!(m.false_triggers, 2);
        assert!((m.latencies_s[0] - 0.06).abs() < 1e-12 && (m.latencies_s[1] - 0.1).abs() < 1e-12);
        assert!((m.median_latency_s.unwrap() - 0.06).abs() < 1e-12);
        assert!((m.p90_latency_s.unwrap() - 0.1).abs() < 1e-12);
        assert!((m.false_triggers_per_min - 2.0 / 0.1).abs() < 1e-9);
    }

    #[test]
    fn late_detection_counts_as_false_trigger_and_empty_input_is_zero() {
        let labels = [vec![0; 10], vec![1; 200]].concat();
        let m = evaluate(
            &[ScoredSequence {
                labels: &labels,
                decoded: &labels,
                events: &[(0, 0), (150, 1)],
            }],
            50.0,
            1.0,
        );
        assert_eq!(m.detected, 0);
        assert_eq!(m.false_triggers, 1);
        let e = evaluate(&[], 50.0, 1.0);
        assert_eq!(e.samples, 0);
        assert_eq!(e.median_latency_s, None);
        assert_eq!(e.false_triggers_per_min, 0.0);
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
