//! A fixed-capacity window of recent `(time, value)` pairs with percentiles over the entries
//! younger than a horizon. No allocation: the ring and the sort buffer are arrays.

/// Entries a [`Window`] holds.
pub const WINDOW_CAPACITY: usize = 512;

/// Percentiles of the values in a window.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct WindowSummary {
    /// Entries summarised.
    pub count: u32,
    /// Smallest.
    pub min: u64,
    /// Median.
    pub p50: u64,
    /// 90th percentile.
    pub p90: u64,
    /// Largest.
    pub max: u64,
}

/// The window (see the module docs).
#[derive(Debug, Clone)]
pub struct Window {
    at_ns: [u64; WINDOW_CAPACITY],
    values: [u64; WINDOW_CAPACITY],
    next: usize,
    len: usize,
    horizon_ns: u64,
}

impl Window {
    /// An empty window that summarises the entries of the last `horizon_ns`.
    pub fn new(horizon_ns: u64) -> Self {
        Self {
            at_ns: [0; WINDOW_CAPACITY],
            values: [0; WINDOW_CAPACITY],
            next: 0,
            len: 0,
            horizon_ns,
        }
    }

    /// Forgets every entry.
    pub fn clear(&mut self) {
        self.len = 0;
        self.next = 0;
    }

    /// Adds `value` observed at `at_ns` (the oldest entry is overwritten when full).
    pub fn push(&mut self, at_ns: u64, value: u64) {
        self.at_ns[self.next] = at_ns;
        self.values[self.next] = value;
        self.next = (self.next + 1) % WINDOW_CAPACITY;
        self.len = (self.len + 1).min(WINDOW_CAPACITY);
    }

    /// Percentiles (nearest rank) of the entries not older than the horizon at `now_ns`.
    pub fn summary(&self, now_ns: u64) -> WindowSummary {
        let mut buf = [0u64; WINDOW_CAPACITY];
        let mut n = 0;
        for i in 0..self.len {
            if now_ns.saturating_sub(self.at_ns[i]) <= self.horizon_ns {
                buf[n] = self.values[i];
                n += 1;
            }
        }
        if n == 0 {
            return WindowSummary::default();
        }
        let v = &mut buf[..n];
        v.sort_unstable();
        let rank = |q: f64| v[(((q * n as f64).ceil() as usize).max(1) - 1).min(n - 1)];
        WindowSummary {
            count: n as u32,
            min: v[0],
            p50: rank(0.5),
            p90: rank(0.9),
            max: v[n - 1],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_over_the_horizon_only() {
        let mut w = Window::new(1_000);
        assert_eq!(w.summary(0).count, 0);
        w.push(0, 999); // expires
        for v in 1..=10 {
            w.push(5_000 + v, v * 10);
        }
        let s = w.summary(5_500);
        assert_eq!(s.count, 10);
        assert_eq!((s.min, s.p50, s.p90, s.max), (10, 50, 90, 100));
        w.clear();
        assert_eq!(w.summary(5_500).count, 0);
    }

    #[test]
    fn overwrites_the_oldest_when_full() {
        let mut w = Window::new(u64::MAX);
        for v in 0..(WINDOW_CAPACITY as u64 + 10) {
            w.push(v, v);
        }
        let s = w.summary(10_000);
        assert_eq!(s.count as usize, WINDOW_CAPACITY);
        assert_eq!(s.min, 10);
    }
}
