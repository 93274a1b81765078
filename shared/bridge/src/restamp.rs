//! Restamping: a message stamped on the peer's clock gets a stamp on our clock, so that the
//! receivers' staleness checks and `DelayLine` (which compare a stamp with their own clock)
//! work unchanged across hosts.
//!
//! `local = remote - offset - margin`, where `offset` (peer - ours) comes from the
//! [`crate::sync::estimator`] and the margin makes every error go toward "older" (a larger age),
//! the safe direction for staleness:
//!
//! - a fixed `margin_ns` covering the estimator's noise;
//! - the drift uncertainty `max_drift x age of the estimate's sample`;
//! - with [`Asymmetry::Bound`], also half the minimum round trip, so that the age is never
//!   smaller than the true age whatever the path asymmetry (at the price of reading up to one
//!   round trip too old). With [`Asymmetry::Symmetric`] (default) the paths are assumed equally
//!   long, and an asymmetry biases ages by `(forward - back) / 2`.
//!
//! A restamped message is never younger than zero (the stamp never passes the arrival time).
//! Without an estimate there is no restamp: the caller holds the message back.

use crate::sync::estimator::OffsetEstimate;

/// How path asymmetry is treated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Asymmetry {
    /// Assume both directions take equally long.
    #[default]
    Symmetric,
    /// Assume the worst: ages are upper bounds.
    Bound,
}

/// The restamp policy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestampPolicy {
    /// Fixed margin toward "older", ns.
    pub margin_ns: u64,
    /// Bound on the clock rate difference, ppm (grows the margin with the estimate's age).
    pub max_drift_ppm: f64,
    /// Asymmetry treatment.
    pub asymmetry: Asymmetry,
}

impl Default for RestampPolicy {
    fn default() -> Self {
        Self {
            margin_ns: 200_000,
            max_drift_ppm: 200.0,
            asymmetry: Asymmetry::Symmetric,
        }
    }
}

impl RestampPolicy {
    /// The total margin subtracted for `est`, ns.
    pub fn margin_for(&self, est: &OffsetEstimate) -> u64 {
        let drift = (est.best_age_ns as f64 * self.max_drift_ppm * 1e-6).ceil() as u64;
        let asym = match self.asymmetry {
            Asymmetry::Symmetric => 0,
            Asymmetry::Bound => est.rtt_min_ns.div_ceil(2),
        };
        self.margin_ns.saturating_add(drift).saturating_add(asym)
    }
}

/// `remote_ns` (peer clock) on our clock, for a message that arrived at our `arrival_ns`.
pub fn restamp(
    remote_ns: u64,
    arrival_ns: u64,
    est: &OffsetEstimate,
    policy: &RestampPolicy,
) -> u64 {
    let local = remote_ns
        .wrapping_sub(est.offset_ns as u64)
        .wrapping_sub(policy.margin_for(est));
    // Never younger than zero.
    if (local.wrapping_sub(arrival_ns) as i64) > 0 {
        arrival_ns
    } else {
        local
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::diff_ns;
    use crate::sync::estimator::{sample_from_echo, EstimatorConfig, OffsetEstimator};
    use proptest::prelude::*;

    const MS: u64 = 1_000_000;
    const S: u64 = 1_000_000_000;

    fn est(offset_ns: i64, rtt_min_ns: u64, best_age_ns: u64) -> OffsetEstimate {
        OffsetEstimate {
            offset_ns,
            drift_ppb: 0,
            drift_fitted: false,
            rtt_min_ns,
            best_age_ns,
            samples: 10,
        }
    }

    #[test]
    fn offset_is_removed_and_the_margin_makes_it_older() {
        let p = RestampPolicy::default();
        let e = est(5 * S as i64, 100 * MS, 0);
        // Sent at peer time 105 s (= our 100 s), arrived at our 100.05 s.
        let local = restamp(105 * S, 100 * S + 50 * MS, &e, &p);
        assert_eq!(local, 100 * S - p.margin_ns);
        let bound = RestampPolicy {
            asymmetry: Asymmetry::Bound,
            ..p
        };
        assert_eq!(
            restamp(105 * S, 100 * S + 50 * MS, &e, &bound),
            100 * S - p.margin_ns - 50 * MS
        );
    }

    #[test]
    fn the_margin_grows_with_the_estimates_age() {
        let p = RestampPolicy::default();
        assert_eq!(p.margin_for(&est(0, 0, 0)), 200_000);
        // 200 ppm x 2 s = 400 us.
        assert_eq!(p.margin_for(&est(0, 0, 2 * S)), 600_000);
    }

    #[test]
    fn never_younger_than_zero() {
        let e = est(-(10 * MS as i64), 0, 0);
        // An estimate that is off would put the stamp after the arrival: clamp to the arrival.
        assert_eq!(
            restamp(100 * S, 100 * S, &e, &RestampPolicy::default()),
            100 * S
        );
    }

    /// Whole chain: the peer's clock is offset by +-5 s and drifts 100 ppm; the estimator runs
    /// on echoed stamps with 50 ms each way (jittered); restamped commands read their true age.
    fn command_ages_with_peer_clock(offset_ns: i64, drift_ppb: i64) {
        let peer = |t: u64| {
            (t as i128 + offset_ns as i128 + (t as i128 * drift_ppb as i128) / 1_000_000_000) as u64
        };
        let mut e = OffsetEstimator::new(EstimatorConfig::default());
        let p = RestampPolicy::default();
        let mut rng = 99u64;
        let mut jitter = || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            rng % (3 * MS)
        };
        let t0 = 3_000 * S;
        let mut worst = 0i64;
        for k in 0..500u64 {
            let t1 = t0 + k * 20 * MS; // our send
            let (fwd, back) = (50 * MS + jitter(), 50 * MS + jitter());
            let t2 = t1 + fwd;
            let t3 = t2 + 4 * MS;
            let t4 = t3 + back;
            if let Some(s) = sample_from_echo(t1, t4, peer(t3), peer(t3) - peer(t2)) {
                e.add(s);
            }
            // A command stamped by the peer at its time peer(t3) arrives at t4.
            if let Some(est) = e.estimate(t4) {
                let local = restamp(peer(t3), t4, &est, &p);
                let age = diff_ns(t4, local);
                let true_age = (t4 - t3) as i64;
                let err = age - true_age;
                assert!(err >= -(2 * MS as i64), "younger than true by {err} ns");
                if k > 100 {
                    worst = worst.max(err.abs());
                }
            }
        }
        assert!(worst < 3 * MS as i64, "age error up to {worst} ns");
    }

    #[test]
    fn command_ages_are_right_with_a_peer_clock_5_s_ahead_drifting_100_ppm() {
        command_ages_with_peer_clock(5 * S as i64, 100_000);
    }

    #[test]
    fn command_ages_are_right_with_a_peer_clock_5_s_behind_drifting_100_ppm() {
        command_ages_with_peer_clock(-(5 * S as i64), -100_000);
    }

    proptest! {
        #[test]
        fn bound_mode_never_reads_younger_than_the_truth(
            offset in -10_000_000_000i64..10_000_000_000,
            fwd in 0u64..300_000_000,
            back in 0u64..300_000_000,
        ) {
            // One exchange measures the offset (biased by the asymmetry); a message then takes
            // `fwd` to arrive.
            let t1 = 10_000 * S;
            let t4 = t1 + fwd + back;
            let s = sample_from_echo(t1, t4, (t1 + fwd).wrapping_add(offset as u64), 0).unwrap();
            let e = est(s.offset_ns, s.rtt_ns, 0);
            let p = RestampPolicy { asymmetry: Asymmetry::Bound, margin_ns: 0, ..Default::default() };
            let sent_local = t4 + 1_000;
            let arrival = sent_local + fwd;
            let local = restamp(sent_local.wrapping_add(offset as u64), arrival, &e, &p);
            prop_assert!(diff_ns(arrival, local) >= fwd as i64, "age {} < true {}", diff_ns(arrival, local), fwd);
        }
    }
}
