//! The injectable network: a [`DelayLine`] holds received items (in the processes, the iceoryx2
//! samples themselves, not copies) until their source stamp plus a sampled delay has passed.
//!
//! Profiles ([`DelayProfile`]): constant delay, constant + uniform or normal jitter, Bernoulli
//! loss; all draws come from a seeded `ChaCha8Rng`, so a run is reproducible. Unless
//! [`DelayProfile::allow_reorder`] is set, release times are made non-decreasing
//! (`release_i = max(stamp_i + d_i, release_{i-1})`), so jitter never reorders items and never
//! pushes one later than `stamp + delay + jitter`. The line has a fixed capacity chosen by the
//! caller (see `hsc_ipc::qos::LinkQos`); when a push would overflow it, the oldest held item is
//! dropped and counted in [`DelayLineStats::overflow_dropped`], never silently.
//!
//! The logic is generic over the held item, so it is unit-tested on plain values and used
//! unchanged by the lockstep simulation.

use std::collections::VecDeque;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::clock::ms_to_ns;

/// Distribution of the jitter added to the constant delay.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum JitterKind {
    /// Uniform on [-jitter_ms, +jitter_ms].
    #[default]
    Uniform,
    /// Normal with standard deviation jitter_ms, truncated to +-3 standard deviations.
    Normal,
}

/// Delay, jitter and loss of one link direction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DelayProfile {
    /// Constant one-way delay, ms (>= 0).
    pub delay_ms: f64,
    /// Jitter magnitude, ms (>= 0): half-width (uniform) or standard deviation (normal).
    pub jitter_ms: f64,
    /// Jitter distribution.
    pub jitter: JitterKind,
    /// Bernoulli loss probability in [0, 1].
    pub loss: f64,
    /// Let jitter reorder items (release strictly by sampled time).
    pub allow_reorder: bool,
}

impl Default for DelayProfile {
    /// No delay, no jitter, no loss.
    fn default() -> Self {
        Self {
            delay_ms: 0.0,
            jitter_ms: 0.0,
            jitter: JitterKind::Uniform,
            loss: 0.0,
            allow_reorder: false,
        }
    }
}

impl DelayProfile {
    /// Checks ranges; on failure returns `(field, message)` with the field name relative to
    /// the profile (e.g. `"loss"`).
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        if !self.delay_ms.is_finite() || self.delay_ms < 0.0 {
            return Err((
                "delay_ms",
                format!("must be finite and >= 0, got {}", self.delay_ms),
            ));
        }
        if !self.jitter_ms.is_finite() || self.jitter_ms < 0.0 {
            return Err((
                "jitter_ms",
                format!("must be finite and >= 0, got {}", self.jitter_ms),
            ));
        }
        if !self.loss.is_finite() || !(0.0..=1.0).contains(&self.loss) {
            return Err(("loss", format!("must be in [0, 1], got {}", self.loss)));
        }
        Ok(())
    }

    /// The largest delay this profile can produce, ms.
    pub fn max_delay_ms(&self) -> f64 {
        let spread = match self.jitter {
            JitterKind::Uniform => self.jitter_ms,
            JitterKind::Normal => 3.0 * self.jitter_ms,
        };
        self.delay_ms + spread
    }
}

/// Why a [`DelayLine`] could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DelayLineError {
    /// A profile field is out of range.
    #[error("delay profile field `{field}`: {message}")]
    InvalidProfile {
        /// Field name.
        field: &'static str,
        /// What is wrong.
        message: String,
    },
    /// The capacity must hold at least one item.
    #[error("delay line capacity must be >= 1, got {0}")]
    ZeroCapacity(usize),
}

/// What [`DelayLine::push`] did with an item.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Admission {
    /// Held until `release_ns`.
    Queued {
        /// Monotonic release time, ns.
        release_ns: u64,
    },
    /// Dropped by the Bernoulli loss draw.
    Lost,
}

/// Counters of a [`DelayLine`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct DelayLineStats {
    /// Items offered with [`DelayLine::push`].
    pub pushed: u64,
    /// Items dropped by the loss draw.
    pub lost: u64,
    /// Held items dropped because the line was full (oldest first).
    pub overflow_dropped: u64,
    /// Items handed out by [`DelayLine::pop_due`].
    pub released: u64,
    /// Largest number of items held at once.
    pub max_held: u64,
}

/// An item handed out by [`DelayLine::pop_due`].
#[derive(Debug)]
pub struct Released<T> {
    /// The item.
    pub item: T,
    /// Its source stamp, ns.
    pub stamp_ns: u64,
    /// The release time that was drawn for it, ns.
    pub release_ns: u64,
}

#[derive(Debug)]
struct Held<T> {
    release_ns: u64,
    stamp_ns: u64,
    item: T,
}

/// A fixed-capacity, seeded delay/jitter/loss line. No allocation after construction.
#[derive(Debug)]
pub struct DelayLine<T> {
    profile: DelayProfile,
    delay_ns: u64,
    jitter_ns: f64,
    rng: ChaCha8Rng,
    queue: VecDeque<Held<T>>,
    capacity: usize,
    last_release_ns: u64,
    stats: DelayLineStats,
}

impl<T> DelayLine<T> {
    /// A line for `profile` holding at most `capacity` items, drawing from `seed`.
    pub fn new(profile: DelayProfile, capacity: usize, seed: u64) -> Result<Self, DelayLineError> {
        profile
            .validate()
            .map_err(|(field, message)| DelayLineError::InvalidProfile { field, message })?;
        if capacity == 0 {
            return Err(DelayLineError::ZeroCapacity(capacity));
        }
        Ok(Self {
            profile,
            delay_ns: ms_to_ns(profile.delay_ms),
            jitter_ns: profile.jitter_ms * 1e6,
            rng: ChaCha8Rng::seed_from_u64(seed),
            queue: VecDeque::with_capacity(capacity),
            capacity,
            last_release_ns: 0,
            stats: DelayLineStats::default(),
        })
    }

    /// The profile.
    pub fn profile(&self) -> &DelayProfile {
        &self.profile
    }

    /// Maximum number of held items.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Number of held items.
    pub fn len(&self) -> usize {
        self.queue.len()
    }

    /// True when nothing is held.
    pub fn is_empty(&self) -> bool {
        self.queue.is_empty()
    }

    /// Counters.
    pub fn stats(&self) -> DelayLineStats {
        self.stats
    }

    /// Release time of the next item to come out, ns.
    pub fn next_release_ns(&self) -> Option<u64> {
        self.queue.front().map(|h| h.release_ns)
    }

    /// Offers an item stamped `stamp_ns` at its source. Draws the loss and the jitter (always
    /// both, so the random stream does not depend on outcomes).
    pub fn push(&mut self, item: T, stamp_ns: u64) -> Admission {
        self.stats.pushed += 1;
        let loss_draw: f64 = self.rng.random();
        let jitter_ns = self.draw_jitter_ns();
        if loss_draw < self.profile.loss {
            self.stats.lost += 1;
            return Admission::Lost;
        }
        let delay_ns = (self.delay_ns as f64 + jitter_ns).max(0.0).round() as u64;
        let mut release_ns = stamp_ns.saturating_add(delay_ns);
        if !self.profile.allow_reorder {
            release_ns = release_ns.max(self.last_release_ns);
        }
        self.last_release_ns = self.last_release_ns.max(release_ns);
        if self.queue.len() >= self.capacity {
            self.drop_oldest();
        }
        let held = Held {
            release_ns,
            stamp_ns,
            item,
        };
        if self.profile.allow_reorder {
            // Keep the queue sorted by release time; equal times keep arrival order.
            let at = self.queue.partition_point(|h| h.release_ns <= release_ns);
            self.queue.insert(at, held);
        } else {
            self.queue.push_back(held);
        }
        self.stats.max_held = self.stats.max_held.max(self.queue.len() as u64);
        Admission::Queued { release_ns }
    }

    /// Hands out the next item whose release time is <= `now_ns`, if any.
    pub fn pop_due(&mut self, now_ns: u64) -> Option<Released<T>> {
        if self.queue.front()?.release_ns > now_ns {
            return None;
        }
        let h = self.queue.pop_front()?;
        self.stats.released += 1;
        Some(Released {
            item: h.item,
            stamp_ns: h.stamp_ns,
            release_ns: h.release_ns,
        })
    }

    /// Drops every held item (e.g. when the peer restarted); they count as overflow drops.
    pub fn clear(&mut self) {
        self.stats.overflow_dropped += self.queue.len() as u64;
        self.queue.clear();
    }

    fn drop_oldest(&mut self) {
        // The oldest item is the one with the earliest source stamp (the front unless reordered).
        let oldest = self
            .queue
            .iter()
            .enumerate()
            .min_by_key(|(_, h)| h.stamp_ns)
            .map(|(i, _)| i);
        if let Some(i) = oldest {
            self.queue.remove(i);
            self.stats.overflow_dropped += 1;
        }
    }

    fn draw_jitter_ns(&mut self) -> f64 {
        match self.profile.jitter {
            JitterKind::Uniform => {
                let u: f64 = self.rng.random();
                (2.0 * u - 1.0) * self.jitter_ns
            }
            JitterKind::Normal => {
                let z: f64 = self.rng.sample(StandardNormal);
                z.clamp(-3.0, 3.0) * self.jitter_ns
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;
    const PERIOD: u64 = 20 * MS;

    fn profile(delay_ms: f64, jitter_ms: f64, jitter: JitterKind, loss: f64) -> DelayProfile {
        DelayProfile {
            delay_ms,
            jitter_ms,
            jitter,
            loss,
            allow_reorder: false,
        }
    }

    /// Pushes `n` items at 50 Hz, then drains; returns (seq, stamp, release) of released items.
    fn run(line: &mut DelayLine<u64>, n: u64) -> Vec<(u64, u64, u64)> {
        let mut out = Vec::new();
        for i in 0..n {
            let stamp = 1_000 * MS + i * PERIOD;
            line.push(i, stamp);
            while let Some(r) = line.pop_due(stamp) {
                out.push((r.item, r.stamp_ns, r.release_ns));
            }
        }
        while let Some(r) = line.pop_due(u64::MAX) {
            out.push((r.item, r.stamp_ns, r.release_ns));
        }
        out
    }

    #[test]
    fn constant_delay_releases_exactly_at_stamp_plus_delay() {
        let mut line =
            DelayLine::new(profile(100.0, 0.0, JitterKind::Uniform, 0.0), 16, 1).unwrap();
        assert_eq!(
            line.push(7u64, 5 * MS),
            Admission::Queued {
                release_ns: 105 * MS
            }
        );
        assert!(line.pop_due(105 * MS - 1).is_none(), "released early");
        let r = line.pop_due(105 * MS).unwrap();
        assert_eq!((r.item, r.stamp_ns, r.release_ns), (7, 5 * MS, 105 * MS));
        assert!(line.is_empty());
    }

    #[test]
    fn jitter_stays_in_bounds_and_never_reorders() {
        for kind in [JitterKind::Uniform, JitterKind::Normal] {
            let mut line = DelayLine::new(profile(100.0, 30.0, kind, 0.0), 64, 42).unwrap();
            let out = run(&mut line, 2_000);
            assert_eq!(out.len(), 2_000);
            let spread = if kind == JitterKind::Normal {
                90.0
            } else {
                30.0
            };
            let mut min_d = f64::MAX;
            let mut max_d = 0.0f64;
            for w in out.windows(2) {
                assert!(w[1].0 == w[0].0 + 1, "{kind:?}: reordered {:?}", w);
                assert!(w[1].2 >= w[0].2, "{kind:?}: release times decrease");
            }
            for &(_, stamp, release) in &out {
                let d_ms = (release - stamp) as f64 / MS as f64;
                assert!(
                    d_ms >= 100.0 - spread - 1e-6 && d_ms <= 100.0 + spread + 1e-6,
                    "{kind:?}: {d_ms}"
                );
                min_d = min_d.min(d_ms);
                max_d = max_d.max(d_ms);
            }
            // The jitter is really there (not a constant delay in disguise).
            assert!(
                max_d - min_d > 10.0,
                "{kind:?}: spread only {}",
                max_d - min_d
            );
        }
    }

    #[test]
    fn reordering_happens_only_when_allowed() {
        let mut p = profile(100.0, 30.0, JitterKind::Uniform, 0.0);
        p.allow_reorder = true;
        let mut line = DelayLine::new(p, 64, 3).unwrap();
        let out = run(&mut line, 500);
        assert_eq!(out.len(), 500);
        assert!(
            out.windows(2).any(|w| w[1].0 < w[0].0),
            "expected some reordering"
        );
        assert!(
            out.windows(2).all(|w| w[1].2 >= w[0].2),
            "release order must follow time"
        );
    }

    #[test]
    fn loss_rate_matches_probability_and_is_counted() {
        let mut line = DelayLine::new(profile(0.0, 0.0, JitterKind::Uniform, 0.2), 8, 9).unwrap();
        let out = run(&mut line, 10_000);
        let s = line.stats();
        assert_eq!(s.pushed, 10_000);
        assert_eq!(s.lost + s.released, 10_000);
        assert_eq!(out.len() as u64, s.released);
        let rate = s.lost as f64 / 10_000.0;
        assert!((rate - 0.2).abs() < 0.02, "loss rate {rate}");
        assert_eq!(s.overflow_dropped, 0);
    }

    #[test]
    fn loss_extremes() {
        let mut all = DelayLine::new(profile(0.0, 0.0, JitterKind::Uniform, 1.0), 4, 1).unwrap();
        assert!(run(&mut all, 100).is_empty());
        let mut none = DelayLine::new(profile(0.0, 0.0, JitterKind::Uniform, 0.0), 4, 1).unwrap();
        assert_eq!(run(&mut none, 100).len(), 100);
    }

    #[test]
    fn overflow_drops_the_oldest_and_counts_it() {
        let mut line =
            DelayLine::new(profile(1_000.0, 0.0, JitterKind::Uniform, 0.0), 3, 1).unwrap();
        for i in 0..5u64 {
            line.push(i, i * PERIOD);
        }
        assert_eq!(line.len(), 3);
        let s = line.stats();
        assert_eq!(s.overflow_dropped, 2);
        assert_eq!(s.max_held, 3);
        let items: Vec<u64> =
            std::iter::from_fn(|| line.pop_due(u64::MAX).map(|r| r.item)).collect();
        assert_eq!(
            items,
            vec![2, 3, 4],
            "the two oldest must be the ones dropped"
        );
    }

    #[test]
    fn same_seed_same_output_different_seed_different_output() {
        let p = profile(50.0, 10.0, JitterKind::Normal, 0.1);
        let a = run(&mut DelayLine::new(p, 32, 5).unwrap(), 300);
        let b = run(&mut DelayLine::new(p, 32, 5).unwrap(), 300);
        let c = run(&mut DelayLine::new(p, 32, 6).unwrap(), 300);
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn invalid_profiles_and_capacity_are_rejected() {
        let bad = [
            (profile(-1.0, 0.0, JitterKind::Uniform, 0.0), "delay_ms"),
            (profile(f64::NAN, 0.0, JitterKind::Uniform, 0.0), "delay_ms"),
            (profile(0.0, -2.0, JitterKind::Uniform, 0.0), "jitter_ms"),
            (profile(0.0, 0.0, JitterKind::Uniform, 1.5), "loss"),
            (profile(0.0, 0.0, JitterKind::Uniform, f64::NAN), "loss"),
        ];
        for (p, field) in bad {
            match DelayLine::<u8>::new(p, 4, 0) {
                Err(DelayLineError::InvalidProfile { field: f, .. }) => assert_eq!(f, field),
                other => panic!("expected invalid {field}, got {other:?}"),
            }
        }
        assert_eq!(
            DelayLine::<u8>::new(DelayProfile::default(), 0, 0).unwrap_err(),
            DelayLineError::ZeroCapacity(0)
        );
    }

    proptest::proptest! {
        #[test]
        fn accounting_and_ordering_hold_for_any_profile(
            delay_ms in 0.0f64..300.0,
            jitter_ms in 0.0f64..50.0,
            normal in proptest::bool::ANY,
            loss in 0.0f64..=1.0,
            reorder in proptest::bool::ANY,
            capacity in 1usize..40,
            seed in proptest::num::u64::ANY,
            gaps_ms in proptest::collection::vec(0u64..40, 1..300),
        ) {
            let p = DelayProfile {
                delay_ms,
                jitter_ms,
                jitter: if normal { JitterKind::Normal } else { JitterKind::Uniform },
                loss,
                allow_reorder: reorder,
            };
            let mut line = DelayLine::new(p, capacity, seed).unwrap();
            let mut stamp = 0u64;
            let mut out: Vec<(u64, u64, u64)> = Vec::new();
            for (i, g) in gaps_ms.iter().enumerate() {
                stamp += g * MS;
                line.push(i as u64, stamp);
                proptest::prop_assert!(line.len() <= capacity);
                while let Some(r) = line.pop_due(stamp) {
                    proptest::prop_assert!(r.release_ns <= stamp);
                    out.push((r.item, r.stamp_ns, r.release_ns));
                }
            }
            let held = line.len() as u64;
            while let Some(r) = line.pop_due(u64::MAX) {
                out.push((r.item, r.stamp_ns, r.release_ns));
            }
            let s = line.stats();
            proptest::prop_assert_eq!(s.pushed, gaps_ms.len() as u64);
            proptest::prop_assert_eq!(s.released + s.lost + s.overflow_dropped, s.pushed);
            proptest::prop_assert!(held <= capacity as u64);
            let spread_ns = p.max_delay_ms() * 1e6 + 1.0;
            for w in out.windows(2) {
                proptest::prop_assert!(w[1].2 >= w[0].2, "release times never decrease");
                if !reorder {
                    proptest::prop_assert!(w[1].0 > w[0].0, "no reordering unless allowed");
                }
            }
            for &(_, st, rel) in &out {
                proptest::prop_assert!(rel >= st);
                proptest::prop_assert!((rel - st) as f64 <= spread_ns);
            }
        }
    }
}
