//! Round trip and clock offset from echoed stamps (the NTP exchange, run on every frame).
//!
//! Each frame carries the send stamp of the latest frame its sender received from us and how
//! long it held it. With t1 = our send stamp (echoed back), t3 = the peer's send stamp, the hold
//! h = t3 - t2 and t4 = our receive time:
//!
//! - round trip `rtt = (t4 - t1) - h` uses our clock only (h is a duration on the peer's clock);
//! - offset (peer clock - our clock) `theta = ((t2 - t1) + (t3 - t4)) / 2`, exact when both
//!   directions take equally long; in general it is off by `(forward - back) / 2` and always
//!   within `+- rtt / 2` of the truth.
//!
//! Samples with the smallest round trip had the least queueing, so they are the most symmetric:
//! the estimator keeps the minimum-RTT sample of each bucket (default 1 s) over a span of buckets
//! (default 8), fits the drift (rate difference) over those bucket minima by least squares, and
//! reports the offset of the minimum-RTT sample of the recent window (default 4 buckets)
//! projected to now with that drift. It reports nothing until it has `min_samples` samples in the
//! span and one in the window: callers hold still until then. When the peer restarts the caller
//! calls [`OffsetEstimator::reset`].

use crate::clock::diff_ns;

/// Largest number of buckets an estimator keeps.
pub const MAX_BUCKETS: usize = 32;

/// Settings of an [`OffsetEstimator`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorConfig {
    /// Bucket length, ns.
    pub bucket_ns: u64,
    /// Buckets in the drift fit (<= [`MAX_BUCKETS`]).
    pub fit_buckets: usize,
    /// Most recent buckets searched for the minimum round trip (<= `fit_buckets`).
    pub window_buckets: usize,
    /// Samples needed in the fit span before an estimate is reported.
    pub min_samples: u32,
    /// Fitted drifts are clamped to +- this, ppm.
    pub max_drift_ppm: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            bucket_ns: 1_000_000_000,
            fit_buckets: 8,
            window_buckets: 4,
            min_samples: 3,
            max_drift_ppm: 500.0,
        }
    }
}

/// One round-trip measurement.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RttSample {
    /// Our clock when the reply arrived (t4), ns.
    pub at_ns: u64,
    /// Round trip, ns.
    pub rtt_ns: u64,
    /// Offset estimate of this sample (peer - ours), ns.
    pub offset_ns: i64,
}

/// Largest amount a round trip may come out negative (the hold is measured on the peer's clock,
/// whose rate differs) before the sample is refused, ns.
pub const NEGATIVE_RTT_TOLERANCE_NS: i64 = 1_000_000;

/// The sample from one echo: t1 = `local_sent_ns`, t4 = `local_recv_ns` (our clock),
/// t3 = `peer_sent_ns` (peer clock), `hold_ns` = t3 - t2 (peer clock). `None` when the numbers
/// are inconsistent (the reply "arrived" before the request left, or the hold exceeds the trip).
pub fn sample_from_echo(
    local_sent_ns: u64,
    local_recv_ns: u64,
    peer_sent_ns: u64,
    hold_ns: u64,
) -> Option<RttSample> {
    let elapsed = diff_ns(local_recv_ns, local_sent_ns);
    let hold = i64::try_from(hold_ns).ok()?;
    if elapsed < 0 {
        return None;
    }
    let rtt = elapsed - hold;
    if rtt < -NEGATIVE_RTT_TOLERANCE_NS {
        return None;
    }
    let offset = (diff_ns(peer_sent_ns, local_sent_ns) as i128
        + diff_ns(peer_sent_ns, local_recv_ns) as i128
        - hold as i128)
        / 2;
    Some(RttSample {
        at_ns: local_recv_ns,
        rtt_ns: rtt.max(0) as u64,
        offset_ns: offset as i64,
    })
}

/// What the estimator knows at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OffsetEstimate {
    /// Peer clock - our clock, now, ns.
    pub offset_ns: i64,
    /// Fitted rate of the peer clock relative to ours, parts per billion (0 until fitted).
    pub drift_ppb: i64,
    /// Whether the drift comes from a fit (enough buckets over enough time).
    pub drift_fitted: bool,
    /// Round trip of the sample the offset comes from (the window minimum), ns. The offset is
    /// within +- half of it of the truth whatever the asymmetry.
    pub rtt_min_ns: u64,
    /// Age of that sample, ns.
    pub best_age_ns: u64,
    /// Samples in the fit span.
    pub samples: u32,
}

#[derive(Debug, Clone, Copy)]
struct Bucket {
    index: u64,
    best: RttSample,
    count: u32,
}

/// The offset estimator (see the module docs).
#[derive(Debug, Clone)]
pub struct OffsetEstimator {
    cfg: EstimatorConfig,
    buckets: [Option<Bucket>; MAX_BUCKETS],
    total: u64,
}

impl OffsetEstimator {
    /// An empty estimator; bucket counts are clamped to `1..=MAX_BUCKETS`.
    pub fn new(mut cfg: EstimatorConfig) -> Self {
        cfg.bucket_ns = cfg.bucket_ns.max(1);
        cfg.fit_buckets = cfg.fit_buckets.clamp(1, MAX_BUCKETS);
        cfg.window_buckets = cfg.window_buckets.clamp(1, cfg.fit_buckets);
        Self {
            cfg,
            buckets: [None; MAX_BUCKETS],
            total: 0,
        }
    }

    /// The settings in use.
    pub fn config(&self) -> &EstimatorConfig {
        &self.cfg
    }

    /// Forgets every sample (the peer restarted: its clock may be another one).
    pub fn reset(&mut self) {
        self.buckets = [None; MAX_BUCKETS];
        self.total = 0;
    }

    /// Samples added since the last reset.
    pub fn total_samples(&self) -> u64 {
        self.total
    }

    /// Adds a sample.
    pub fn add(&mut self, s: RttSample) {
        let index = s.at_ns / self.cfg.bucket_ns;
        let slot = &mut self.buckets[(index % self.cfg.fit_buckets as u64) as usize];
        match slot {
            Some(b) if b.index == index => {
                b.count += 1;
                if s.rtt_ns < b.best.rtt_ns {
                    b.best = s;
                }
            }
            Some(b) if b.index > index => return, // older than what the slot holds: ignore
            _ => {
                *slot = Some(Bucket {
                    index,
                    best: s,
                    count: 1,
                })
            }
        }
        self.total += 1;
    }

    /// The estimate at our time `now_ns`, or `None` while there are too few recent samples.
    pub fn estimate(&self, now_ns: u64) -> Option<OffsetEstimate> {
        let now_index = now_ns / self.cfg.bucket_ns;
        let in_span =
            |b: &&Bucket| b.index <= now_index && b.index + self.cfg.fit_buckets as u64 > now_index;
        let mut samples = 0u32;
        let mut best: Option<RttSample> = None;
        for b in self.buckets.iter().flatten().filter(in_span) {
            samples = samples.saturating_add(b.count);
            if b.index + self.cfg.window_buckets as u64 > now_index
                && best.is_none_or(|x| b.best.rtt_ns < x.rtt_ns)
            {
                best = Some(b.best);
            }
        }
        let best = best?;
        if samples < self.cfg.min_samples {
            return None;
        }
        let (drift_ppb, drift_fitted) = self.fit_drift_ppb(now_index);
        let age = now_ns.saturating_sub(best.at_ns);
        let projected = best.offset_ns as i128 + age as i128 * drift_ppb as i128 / 1_000_000_000;
        Some(OffsetEstimate {
            offset_ns: projected as i64,
            drift_ppb,
            drift_fitted,
            rtt_min_ns: best.rtt_ns,
            best_age_ns: age,
            samples,
        })
    }

    /// Least-squares slope of the bucket minima's offsets over time, ppb; `(0, false)` with fewer
    /// than three buckets or less than two buckets of time between the first and the last.
    fn fit_drift_ppb(&self, now_index: u64) -> (i64, bool) {
        let pts = || {
            self.buckets.iter().flatten().filter(move |b| {
                b.index <= now_index && b.index + self.cfg.fit_buckets as u64 > now_index
            })
        };
        let n = pts().count();
        if n < 3 {
            return (0, false);
        }
        let t0 = pts().map(|b| b.best.at_ns).min().unwrap_or(0);
        let t1 = pts().map(|b| b.best.at_ns).max().unwrap_or(0);
        if t1 - t0 < 2 * self.cfg.bucket_ns {
            return (0, false);
        }
        // Weighted least squares: a bucket minimum whose round trip exceeds the span's smallest
        // by `x` can be off by up to x / 2 (its extra queueing may all be on one side), so it
        // is weighted by 1 / (x / 2 + 0.1 ms)^2.
        let rtt_floor = pts().map(|b| b.best.rtt_ns).min().unwrap_or(0);
        let y0 = pts().next().map(|b| b.best.offset_ns).unwrap_or(0);
        let (mut sw, mut sx, mut sy, mut sxx, mut sxy) = (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for b in pts() {
            let bound_ns = (b.best.rtt_ns - rtt_floor) as f64 / 2.0 + 100_000.0;
            let w = 1.0 / (bound_ns * bound_ns);
            let x = (b.best.at_ns - t0) as f64 * 1e-9; // s
            let y = (b.best.offset_ns - y0) as f64; // ns
            sw += w;
            sx += w * x;
            sy += w * y;
            sxx += w * x * x;
            sxy += w * x * y;
        }
        let den = sw * sxx - sx * sx;
        if den <= 0.0 {
            return (0, false);
        }
        let slope = (sw * sxy - sx * sy) / den; // ns per s = ppb
        let max = self.cfg.max_drift_ppm * 1_000.0;
        (slope.clamp(-max, max).round() as i64, true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const MS: u64 = 1_000_000;
    const S: u64 = 1_000_000_000;

    /// A simulated exchange: our clock = t, the peer's = t + offset + drift (t - t_ref). A frame
    /// we send at t1 arrives after `fwd` ns, is held `hold`, comes back after `back` ns.
    fn exchange(t1: u64, offset: i64, drift_ppb: i64, fwd: u64, hold: u64, back: u64) -> RttSample {
        let peer = |t: u64| {
            (t as i128 + offset as i128 + t as i128 * drift_ppb as i128 / 1_000_000_000) as u64
        };
        let t2_true = t1 + fwd;
        let t3_true = t2_true + hold;
        let t4 = t3_true + back;
        let hold_peer = peer(t3_true) - peer(t2_true);
        sample_from_echo(t1, t4, peer(t3_true), hold_peer).unwrap()
    }

    #[test]
    fn symmetric_paths_give_the_exact_offset_and_rtt() {
        let s = exchange(1_000 * S, 5 * S as i64, 0, 50 * MS, 7 * MS, 50 * MS);
        assert_eq!(s.rtt_ns, 100 * MS);
        assert_eq!(s.offset_ns, 5 * S as i64);
        let s = exchange(1_000 * S, -5 * S as i64, 0, 50 * MS, 0, 50 * MS);
        assert_eq!(s.offset_ns, -5 * S as i64);
    }

    #[test]
    fn asymmetric_paths_bias_the_offset_by_half_the_difference() {
        let s = exchange(1_000 * S, 0, 0, 70 * MS, 3 * MS, 30 * MS);
        assert_eq!(s.rtt_ns, 100 * MS);
        assert_eq!(s.offset_ns, (70 - 30) * MS as i64 / 2);
    }

    #[test]
    fn inconsistent_echoes_are_refused() {
        assert!(
            sample_from_echo(100, 50, 0, 0).is_none(),
            "reply before request"
        );
        assert!(
            sample_from_echo(0, 10 * MS, 0, 20 * MS).is_none(),
            "hold longer than the trip"
        );
        assert!(sample_from_echo(0, 10 * MS, 0, u64::MAX).is_none());
    }

    #[test]
    fn nothing_until_min_samples_then_the_min_rtt_sample_wins() {
        let mut e = OffsetEstimator::new(EstimatorConfig::default());
        let t = 500 * S;
        assert!(e.estimate(t).is_none());
        e.add(exchange(t, 1_000, 0, 30 * MS, 0, 10 * MS)); // biased +10 ms
        e.add(exchange(t + 20 * MS, 1_000, 0, 12 * MS, 0, 10 * MS)); // nearly symmetric
        assert!(
            e.estimate(t + 100 * MS).is_none(),
            "two samples < min_samples"
        );
        e.add(exchange(t + 40 * MS, 1_000, 0, 10 * MS, 0, 25 * MS));
        let est = e.estimate(t + 100 * MS).unwrap();
        assert_eq!(est.rtt_min_ns, 22 * MS);
        assert_eq!(est.offset_ns, 1_000 + MS as i64);
        assert!(!est.drift_fitted);
        e.reset();
        assert!(e.estimate(t + 100 * MS).is_none(), "reset forgets");
    }

    #[test]
    fn old_samples_expire() {
        let mut e = OffsetEstimator::new(EstimatorConfig::default());
        let t = 100 * S;
        for k in 0..5 {
            e.add(exchange(t + k * 20 * MS, 0, 0, 5 * MS, 0, 5 * MS));
        }
        assert!(e.estimate(t + S).is_some());
        assert!(
            e.estimate(t + 5 * S).is_none(),
            "no sample in the 4-bucket window"
        );
    }

    #[test]
    fn drift_of_100_ppm_is_fitted_and_projected() {
        let mut e = OffsetEstimator::new(EstimatorConfig::default());
        let t0 = 1_000 * S;
        let drift = 100_000; // 100 ppm in ppb
        let mut rng = 12345u64;
        let mut jitter = || {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (rng >> 33) % (5 * MS)
        };
        let mut t = t0;
        while t < t0 + 10 * S {
            let (f, b) = (20 * MS + jitter(), 20 * MS + jitter());
            e.add(exchange(t, 5 * S as i64, drift, f, 2 * MS, b));
            t += 20 * MS;
        }
        let now = t0 + 10 * S;
        let est = e.estimate(now).unwrap();
        assert!(est.drift_fitted);
        assert!(
            (est.drift_ppb - drift).abs() < 50_000,
            "drift {} ppb",
            est.drift_ppb
        );
        // The true offset at `now` (peer - ours) is 5 s + 100 ppm x now.
        let truth = 5 * S as i64 + (now as i128 * drift as i128 / 1_000_000_000) as i64;
        let err = est.offset_ns - truth;
        assert!(err.abs() < MS as i64, "offset error {err} ns");
    }

    proptest! {
        /// With symmetric (but jittered per exchange) delay, the estimate is within half the
        /// smallest round-trip jitter spread of the truth, for any offset.
        #[test]
        fn symmetric_delay_gives_sub_millisecond_offsets(
            offset in -10_000_000_000i64..10_000_000_000,
            base_ms in 1u64..150,
            seed in any::<u64>(),
        ) {
            let mut e = OffsetEstimator::new(EstimatorConfig::default());
            let mut rng = seed | 1;
            let t0 = 2_000 * S;
            for k in 0..200u64 {
                rng ^= rng << 13; rng ^= rng >> 7; rng ^= rng << 17;
                let j = rng % (2 * MS);
                e.add(exchange(t0 + k * 20 * MS, offset, 0, base_ms * MS + j, MS, base_ms * MS + j));
            }
            let est = e.estimate(t0 + 200 * 20 * MS).unwrap();
            prop_assert!((est.offset_ns - offset).abs() <= 1, "{} vs {}", est.offset_ns, offset);
        }

        #[test]
        fn the_truth_is_within_half_the_rtt(
            offset in -10_000_000_000i64..10_000_000_000,
            fwd in 0u64..300_000_000,
            back in 0u64..300_000_000,
            hold in 0u64..50_000_000,
        ) {
            let s = exchange(10_000 * S, offset, 0, fwd, hold, back);
            prop_assert!((s.offset_ns - offset).unsigned_abs() <= s.rtt_ns / 2 + 1);
            prop_assert_eq!(s.rtt_ns, fwd + back);
        }
    }
}
