//! Latency distributions: an hdrhistogram recorder in nanoseconds and the summary every table row
//! prints (count, p50, p99, p99.9, max).

use hdrhistogram::Histogram;
use serde::Serialize;

/// Highest value a [`Recorder`] tracks exactly, ns (1000 s); larger values saturate to it.
pub const MAX_TRACKABLE_NS: u64 = 1_000_000_000_000;

/// Records latencies in nanoseconds into an hdrhistogram with 3 significant digits.
///
/// Recording never allocates and never panics: values outside `1 ..= MAX_TRACKABLE_NS` saturate
/// (0 is recorded as 1 ns, which is below every resolution this crate reports).
#[derive(Debug, Clone)]
pub struct Recorder {
    hist: Histogram<u64>,
}

impl Default for Recorder {
    fn default() -> Self {
        Self::new()
    }
}

impl Recorder {
    /// An empty recorder.
    pub fn new() -> Self {
        // The bounds are constants that hdrhistogram accepts (low >= 1, high >= 2 * low,
        // sigfig <= 5), so this cannot fail; fall back to auto-resizing just in case.
        let hist = Histogram::new_with_bounds(1, MAX_TRACKABLE_NS, 3).unwrap_or_else(|_| {
            let mut h = Histogram::new(3).unwrap_or_else(|_| Histogram::new(2).expect("sigfig 2"));
            h.auto(true);
            h
        });
        Self { hist }
    }

    /// Records one value, ns.
    pub fn record_ns(&mut self, value_ns: u64) {
        self.hist
            .saturating_record(value_ns.clamp(1, MAX_TRACKABLE_NS));
    }

    /// Records `count` occurrences of one value, ns.
    pub fn record_n_ns(&mut self, value_ns: u64, count: u64) {
        self.hist
            .saturating_record_n(value_ns.clamp(1, MAX_TRACKABLE_NS), count);
    }

    /// Records a duration given in (possibly fractional) seconds; negative and NaN record as 1 ns.
    pub fn record_s(&mut self, value_s: f64) {
        let ns = if value_s.is_finite() && value_s > 0.0 {
            (value_s * 1e9).min(MAX_TRACKABLE_NS as f64) as u64
        } else {
            1
        };
        self.record_ns(ns);
    }

    /// Number of recorded values.
    pub fn len(&self) -> u64 {
        self.hist.len()
    }

    /// Whether nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.hist.is_empty()
    }

    /// The summary, or `None` when nothing was recorded.
    pub fn summary(&self) -> Option<Summary> {
        if self.hist.is_empty() {
            return None;
        }
        Some(Summary {
            count: self.hist.len(),
            p50_ns: self.hist.value_at_quantile(0.50),
            p99_ns: self.hist.value_at_quantile(0.99),
            p999_ns: self.hist.value_at_quantile(0.999),
            max_ns: self.hist.max(),
        })
    }
}

/// The percentiles a row prints, ns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Summary {
    /// Number of samples.
    pub count: u64,
    /// Median, ns.
    pub p50_ns: u64,
    /// 99th percentile, ns.
    pub p99_ns: u64,
    /// 99.9th percentile, ns.
    pub p999_ns: u64,
    /// Largest sample, ns.
    pub max_ns: u64,
}

impl Summary {
    /// A summary from percentiles given in microseconds (e.g. the master's summary JSON).
    pub fn from_us(count: u64, p50_us: f64, p99_us: f64, p999_us: f64, max_us: f64) -> Self {
        let ns = |us: f64| {
            if us.is_finite() && us > 0.0 {
                (us * 1e3) as u64
            } else {
                0
            }
        };
        Self {
            count,
            p50_ns: ns(p50_us),
            p99_ns: ns(p99_us),
            p999_ns: ns(p999_us),
            max_ns: ns(max_us),
        }
    }
}

/// Formats nanoseconds with a unit that keeps 3-4 significant digits: `850 ns`, `12.3 us`,
/// `4.56 ms`, `1.23 s`.
pub fn format_ns(ns: u64) -> String {
    let v = ns as f64;
    if ns < 1_000 {
        format!("{ns} ns")
    } else if ns < 1_000_000 {
        format!("{} us", sig3(v / 1e3))
    } else if ns < 1_000_000_000 {
        format!("{} ms", sig3(v / 1e6))
    } else {
        format!("{} s", sig3(v / 1e9))
    }
}

fn sig3(v: f64) -> String {
    if v >= 100.0 {
        format!("{v:.0}")
    } else if v >= 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_a_uniform_ramp() {
        let mut r = Recorder::new();
        for v in 1..=10_000u64 {
            r.record_ns(v * 1_000);
        }
        let s = r.summary().expect("recorded");
        assert_eq!(s.count, 10_000);
        // 3 significant digits: within 0.1% of the true quantiles.
        assert!((s.p50_ns as f64 - 5.0e6).abs() / 5.0e6 < 1e-3, "{s:?}");
        assert!((s.p99_ns as f64 - 9.9e6).abs() / 9.9e6 < 1e-3, "{s:?}");
        assert!((s.p999_ns as f64 - 9.99e6).abs() / 9.99e6 < 1e-3, "{s:?}");
        assert!((s.max_ns as f64 - 1.0e7).abs() / 1.0e7 < 1e-3, "{s:?}");
    }

    #[test]
    fn empty_recorder_has_no_summary() {
        assert!(Recorder::new().summary().is_none());
        assert!(Recorder::new().is_empty());
    }

    #[test]
    fn out_of_range_values_saturate_instead_of_panicking() {
        let mut r = Recorder::new();
        r.record_ns(0);
        r.record_ns(u64::MAX);
        r.record_s(f64::NAN);
        r.record_s(-1.0);
        r.record_s(1e300);
        let s = r.summary().expect("recorded");
        assert_eq!(s.count, 5);
        assert_eq!(s.p50_ns, 1);
        assert!(s.max_ns >= MAX_TRACKABLE_NS * 999 / 1000);
    }

    #[test]
    fn formatting_picks_the_unit() {
        assert_eq!(format_ns(850), "850 ns");
        assert_eq!(format_ns(12_345), "12.3 us");
        assert_eq!(format_ns(4_561_000), "4.56 ms");
        assert_eq!(format_ns(123_000_000), "123 ms");
        assert_eq!(format_ns(1_230_000_000), "1.23 s");
    }

    #[test]
    fn summary_from_microseconds() {
        let s = Summary::from_us(500, 12.5, 80.0, 150.0, 300.0);
        assert_eq!(
            (s.p50_ns, s.p99_ns, s.p999_ns, s.max_ns),
            (12_500, 80_000, 150_000, 300_000)
        );
        assert_eq!(Summary::from_us(1, f64::NAN, -1.0, 0.0, 1.0).p50_ns, 0);
    }
}
