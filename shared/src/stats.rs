//! Allocation-free run statistics for the loops: an HDR histogram of microsecond values with
//! fixed bounds (recording never allocates) and a preallocated per-cycle record buffer, plus the
//! percentile summaries written into the summary JSON files.

use hdrhistogram::Histogram;
use serde::Serialize;

/// Largest recordable value, us (1 h); larger values saturate.
pub const MAX_RECORDABLE_US: u64 = 3_600_000_000;

/// Percentiles of a microsecond quantity, reported in microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct PercentilesUs {
    /// Median, us.
    pub p50: f64,
    /// 99th percentile, us.
    pub p99: f64,
    /// 99.9th percentile, us.
    pub p999: f64,
    /// Maximum, us.
    pub max: f64,
}

/// Percentiles of an age, reported in milliseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct PercentilesMs {
    /// Median, ms.
    pub p50: f64,
    /// 99th percentile, ms.
    pub p99: f64,
    /// Maximum, ms.
    pub max: f64,
}

/// A histogram of non-negative durations in microseconds (3 significant digits).
#[derive(Debug, Clone)]
pub struct UsHistogram {
    hist: Histogram<u64>,
}

impl Default for UsHistogram {
    fn default() -> Self {
        Self::new()
    }
}

impl UsHistogram {
    /// An empty histogram covering 1 us .. [`MAX_RECORDABLE_US`].
    pub fn new() -> Self {
        // Constant, valid bounds (low >= 1, high >= 2 x low, sigfig <= 5): cannot fail.
        let hist = Histogram::new_with_bounds(1, MAX_RECORDABLE_US, 3)
            .expect("constant histogram bounds are valid");
        Self { hist }
    }

    /// Records a duration in nanoseconds (rounded to us; values above the bound saturate).
    pub fn record_ns(&mut self, ns: u64) {
        self.hist.saturating_record(ns / 1_000);
    }

    /// Number of recorded values.
    pub fn len(&self) -> u64 {
        self.hist.len()
    }

    /// True when nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.hist.is_empty()
    }

    /// p50 / p99 / p99.9 / max in us (zeros when empty).
    pub fn percentiles_us(&self) -> PercentilesUs {
        if self.hist.is_empty() {
            return PercentilesUs::default();
        }
        PercentilesUs {
            p50: self.hist.value_at_quantile(0.5) as f64,
            p99: self.hist.value_at_quantile(0.99) as f64,
            p999: self.hist.value_at_quantile(0.999) as f64,
            max: self.hist.max() as f64,
        }
    }

    /// p50 / p99 / max in ms (zeros when empty).
    pub fn percentiles_ms(&self) -> PercentilesMs {
        let p = self.percentiles_us();
        PercentilesMs {
            p50: p.p50 / 1_000.0,
            p99: p.p99 / 1_000.0,
            max: p.max / 1_000.0,
        }
    }
}

/// Per-cycle timing of a hard-rate loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct CycleRecord {
    /// Cycle index.
    pub cycle: u64,
    /// Wake-up lateness after the deadline, ns.
    pub lateness_ns: u64,
    /// Work time of the cycle, ns.
    pub work_ns: u64,
    /// Periods skipped before this cycle.
    pub missed_before: u32,
}

/// A fixed-capacity record buffer: keeps the first `capacity` cycles, counts the rest.
#[derive(Debug, Clone)]
pub struct CycleLog {
    records: Vec<CycleRecord>,
    capacity: usize,
    not_stored: u64,
}

impl CycleLog {
    /// Preallocates room for `capacity` records.
    pub fn with_capacity(capacity: usize) -> Self {
        Self {
            records: Vec::with_capacity(capacity),
            capacity,
            not_stored: 0,
        }
    }

    /// Stores a record if room is left (never reallocates).
    pub fn push(&mut self, r: CycleRecord) {
        if self.records.len() < self.capacity {
            self.records.push(r);
        } else {
            self.not_stored += 1;
        }
    }

    /// The stored records.
    pub fn records(&self) -> &[CycleRecord] {
        &self.records
    }

    /// Records that did not fit.
    pub fn not_stored(&self) -> u64 {
        self.not_stored
    }
}

/// One entry of an [`EventLog`]: a state change of a loop (fault raised or cleared, cleanup).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Event {
    /// Seconds since the loop started.
    pub t_s: f64,
    /// What happened, e.g. `state_stale`.
    pub event: &'static str,
    /// An associated count or id (0 when none).
    pub value: u64,
}

/// A fixed-capacity event log filled inside a hard-rate loop (no allocation, no I/O) and
/// printed or written after the loop ends.
#[derive(Debug, Clone)]
pub struct EventLog {
    events: Vec<Event>,
    capacity: usize,
    dropped: u64,
}

impl EventLog {
    /// Preallocates room for `capacity` events.
    pub fn with_capacity(capacity: usize) -> Self {
        Self {
            events: Vec::with_capacity(capacity),
            capacity,
            dropped: 0,
        }
    }

    /// Records an event if room is left, else counts it as dropped.
    pub fn push(&mut self, t_s: f64, event: &'static str, value: u64) {
        if self.events.len() < self.capacity {
            self.events.push(Event { t_s, event, value });
        } else {
            self.dropped += 1;
        }
    }

    /// The recorded events.
    pub fn events(&self) -> &[Event] {
        &self.events
    }

    /// Events that did not fit.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_a_known_distribution() {
        let mut h = UsHistogram::new();
        assert_eq!(h.percentiles_us(), PercentilesUs::default());
        for us in 1..=1000u64 {
            h.record_ns(us * 1_000);
        }
        let p = h.percentiles_us();
        assert!((p.p50 - 500.0).abs() <= 1.0, "{p:?}");
        assert!((p.p99 - 990.0).abs() <= 1.0, "{p:?}");
        assert!((p.max - 1000.0).abs() <= 1.0, "{p:?}");
        assert!((h.percentiles_ms().p50 - 0.5).abs() < 0.002);
        h.record_ns(u64::MAX);
        assert_eq!(h.len(), 1001, "huge values saturate instead of failing");
    }

    #[test]
    fn event_log_keeps_the_first_events_and_counts_the_rest() {
        let mut log = EventLog::with_capacity(2);
        log.push(0.5, "a", 1);
        log.push(1.0, "b", 0);
        log.push(2.0, "c", 0);
        assert_eq!(log.events().len(), 2);
        assert_eq!(
            log.events()[0],
            Event {
                t_s: 0.5,
                event: "a",
                value: 1
            }
        );
        assert_eq!(log.dropped(), 1);
    }

    #[test]
    fn cycle_log_never_grows_past_capacity() {
        let mut log = CycleLog::with_capacity(3);
        let cap = log.records.capacity();
        for i in 0..5 {
            log.push(CycleRecord {
                cycle: i,
                ..CycleRecord::default()
            });
        }
        assert_eq!(log.records().len(), 3);
        assert_eq!(log.not_stored(), 2);
        assert_eq!(log.records.capacity(), cap);
    }
}
