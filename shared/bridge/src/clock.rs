//! The bridge's wire clock: the time base of every stamp it puts on the wire and of every clock
//! measurement it makes. Normally it is the host's `CLOCK_MONOTONIC`. For tests on one machine
//! (where both "hosts" share one `CLOCK_MONOTONIC`) it can be a synthetic clock with an offset and
//! a rate error, `wire = mono + offset + drift x (mono - origin)`, so that the bridge behaves as if
//! its host clock were off by that much; stamps of the local processes are mapped from and to
//! monotonic time at the edges.
//!
//! Timestamps are `u64` ns; differences between clocks are taken with wrapping arithmetic, so a
//! negative offset near zero time stays well defined.

use crate::hsc::mono_now_ns;

/// Parts per billion in one part per million.
const PPB_PER_PPM: f64 = 1_000.0;

/// A synthetic clock error: offset at `origin_mono_ns` and rate error.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ClockSkew {
    /// Offset from `CLOCK_MONOTONIC` at the origin, ns (wire - mono).
    pub offset_ns: i64,
    /// Rate error, parts per billion (100 ppm = 100_000 ppb).
    pub drift_ppb: i64,
    /// Monotonic time at which the offset is `offset_ns`, ns.
    pub origin_mono_ns: u64,
}

impl ClockSkew {
    /// A skew of `offset_ns` and `drift_ppm` starting at `origin_mono_ns`.
    pub fn new(offset_ns: i64, drift_ppm: f64, origin_mono_ns: u64) -> Self {
        Self {
            offset_ns,
            drift_ppb: (drift_ppm * PPB_PER_PPM).round() as i64,
            origin_mono_ns,
        }
    }

    /// wire - mono at monotonic time `mono_ns`, ns.
    pub fn offset_at_ns(&self, mono_ns: u64) -> i64 {
        let since = mono_ns.wrapping_sub(self.origin_mono_ns) as i64 as i128;
        (self.offset_ns as i128 + since * self.drift_ppb as i128 / 1_000_000_000) as i64
    }
}

/// The bridge's time base (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WireClock {
    skew: Option<ClockSkew>,
}

impl WireClock {
    /// The host's monotonic clock.
    pub fn real() -> Self {
        Self { skew: None }
    }

    /// A synthetic clock (tests).
    pub fn skewed(skew: ClockSkew) -> Self {
        Self { skew: Some(skew) }
    }

    /// The synthetic skew, if any.
    pub fn skew(&self) -> Option<ClockSkew> {
        self.skew
    }

    /// Monotonic time -> wire time.
    pub fn to_wire(&self, mono_ns: u64) -> u64 {
        match self.skew {
            None => mono_ns,
            Some(s) => mono_ns.wrapping_add(s.offset_at_ns(mono_ns) as u64),
        }
    }

    /// Wire time -> monotonic time (the inverse of [`Self::to_wire`], to the ns).
    pub fn to_mono(&self, wire_ns: u64) -> u64 {
        match self.skew {
            None => wire_ns,
            Some(s) => {
                // wire - origin - offset = (mono - origin) (1 + d)
                let rel = wire_ns
                    .wrapping_sub(s.origin_mono_ns)
                    .wrapping_sub(s.offset_ns as u64) as i64 as i128;
                let since = rel * 1_000_000_000 / (1_000_000_000 + s.drift_ppb as i128);
                let mut mono = s.origin_mono_ns.wrapping_add(since as i64 as u64);
                // Integer rounding: step to the exact preimage when there is one.
                for _ in 0..4 {
                    let w = self.to_wire(mono);
                    if w == wire_ns {
                        break;
                    }
                    if (w.wrapping_sub(wire_ns) as i64) > 0 {
                        mono = mono.wrapping_sub(1);
                    } else {
                        mono = mono.wrapping_add(1);
                    }
                }
                mono
            }
        }
    }

    /// The wire clock now, ns.
    pub fn now_ns(&self) -> u64 {
        self.to_wire(mono_now_ns())
    }
}

/// `a - b` as a signed difference of two wrapping timestamps, ns.
pub fn diff_ns(a: u64, b: u64) -> i64 {
    a.wrapping_sub(b) as i64
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn real_clock_is_the_identity() {
        let c = WireClock::real();
        assert_eq!(c.to_wire(123), 123);
        assert_eq!(c.to_mono(456), 456);
    }

    #[test]
    fn skewed_clock_has_offset_and_drift() {
        let origin = 1_000 * 1_000_000_000u64;
        let c = WireClock::skewed(ClockSkew::new(5_000_000_000, 100.0, origin));
        assert_eq!(c.to_wire(origin), origin + 5_000_000_000);
        // 10 s later, 100 ppm has added 1 ms.
        let later = origin + 10_000_000_000;
        assert_eq!(c.to_wire(later), later + 5_000_000_000 + 1_000_000);
        let neg = WireClock::skewed(ClockSkew::new(-5_000_000_000, -100.0, origin));
        assert_eq!(diff_ns(neg.to_wire(later), later), -5_001_000_000);
    }

    #[test]
    fn a_negative_offset_near_zero_wraps_consistently() {
        let c = WireClock::skewed(ClockSkew::new(-5_000_000_000, 0.0, 0));
        let w = c.to_wire(1_000);
        assert_eq!(diff_ns(w, 1_000), -5_000_000_000);
        assert_eq!(c.to_mono(w), 1_000);
    }

    proptest! {
        #[test]
        fn to_mono_inverts_to_wire(
            mono in 0u64..(1u64 << 50),
            offset in -10_000_000_000i64..10_000_000_000,
            ppm in -500.0f64..500.0,
            origin in 0u64..(1u64 << 50),
        ) {
            let c = WireClock::skewed(ClockSkew::new(offset, ppm, origin));
            let w = c.to_wire(mono);
            let back = c.to_mono(w);
            // A slow clock maps two neighbouring ns to one wire ns: either preimage is exact.
            prop_assert_eq!(c.to_wire(back), w);
            prop_assert!(diff_ns(back, mono).abs() <= 1, "{} -> {} -> {}", mono, w, back);
        }
    }
}
