//! Time sources for the loops: the [`Clock`] trait, the real [`MonotonicClock`]
//! (`CLOCK_MONOTONIC`, absolute sleeps with `clock_nanosleep(TIMER_ABSTIME)`) and the
//! deterministic [`SimClock`] for lockstep simulation and tests.
//!
//! All times are nanoseconds on the monotonic time line. Master and slave on one host share
//! `CLOCK_MONOTONIC`, so a source stamp from one process is comparable in the other; across
//! hosts the stamps would need a clock offset estimate (not part of this crate).

use std::cell::Cell;

/// Nanoseconds per second.
pub const NS_PER_S: u64 = 1_000_000_000;
/// Nanoseconds per millisecond.
pub const NS_PER_MS: u64 = 1_000_000;

/// `CLOCK_MONOTONIC`, ns: the clock of every loop, link stamp and joystick sample of the
/// project (never fails on Linux; returns 0 if it ever did).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    if rc != 0 {
        return 0;
    }
    (ts.tv_sec as u64) * NS_PER_S + ts.tv_nsec as u64
}

/// A monotonic time source that can also wait until an absolute time.
pub trait Clock {
    /// Current monotonic time, ns.
    fn now_ns(&self) -> u64;
    /// Blocks (real clock) or jumps (simulated clock) until `deadline_ns`; returns at once when
    /// the deadline has passed. Returns early only when interrupted by a signal.
    fn sleep_until_ns(&self, deadline_ns: u64);
}

/// The system's `CLOCK_MONOTONIC`.
#[derive(Debug, Clone, Copy, Default)]
pub struct MonotonicClock;

impl Clock for MonotonicClock {
    fn now_ns(&self) -> u64 {
        monotonic_ns()
    }

    fn sleep_until_ns(&self, deadline_ns: u64) {
        let ts = libc::timespec {
            tv_sec: (deadline_ns / NS_PER_S) as libc::time_t,
            tv_nsec: (deadline_ns % NS_PER_S) as libc::c_long,
        };
        // SAFETY: valid timespec; a null remainder is allowed with TIMER_ABSTIME.
        // An EINTR return (signal) simply ends the sleep early; callers re-check the time.
        unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            );
        }
    }
}

/// A simulated clock: time only moves when [`SimClock::advance_ns`], [`SimClock::set_ns`] or
/// [`Clock::sleep_until_ns`] move it. Deterministic; not shared across threads.
#[derive(Debug, Default)]
pub struct SimClock {
    now_ns: Cell<u64>,
}

impl SimClock {
    /// A simulated clock starting at `start_ns`.
    pub fn new(start_ns: u64) -> Self {
        Self {
            now_ns: Cell::new(start_ns),
        }
    }

    /// Moves time forward by `dt_ns`.
    pub fn advance_ns(&self, dt_ns: u64) {
        self.now_ns.set(self.now_ns.get().saturating_add(dt_ns));
    }

    /// Sets the time; ignored if it would move time backwards (the clock is monotonic).
    pub fn set_ns(&self, t_ns: u64) {
        if t_ns > self.now_ns.get() {
            self.now_ns.set(t_ns);
        }
    }
}

impl Clock for SimClock {
    fn now_ns(&self) -> u64 {
        self.now_ns.get()
    }

    fn sleep_until_ns(&self, deadline_ns: u64) {
        self.set_ns(deadline_ns);
    }
}

/// Converts nanoseconds to seconds.
pub fn ns_to_s(ns: u64) -> f64 {
    ns as f64 / NS_PER_S as f64
}

/// Converts a non-negative duration in milliseconds to nanoseconds (negative or NaN -> 0).
pub fn ms_to_ns(ms: f64) -> u64 {
    if ms.is_finite() && ms > 0.0 {
        (ms * NS_PER_MS as f64).round() as u64
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_clock_never_goes_back_and_sleeps_until_deadline() {
        let c = MonotonicClock;
        let t0 = c.now_ns();
        assert!(t0 > 0);
        let deadline = t0 + 2 * NS_PER_MS;
        c.sleep_until_ns(deadline);
        let t1 = c.now_ns();
        assert!(t1 >= deadline, "woke at {t1} before deadline {deadline}");
        // A deadline in the past returns at once (and time still moves forward).
        c.sleep_until_ns(t0);
        assert!(c.now_ns() >= t1);
    }

    #[test]
    fn sim_clock_moves_only_forward_and_only_when_told() {
        let c = SimClock::new(100);
        assert_eq!(c.now_ns(), 100);
        c.advance_ns(50);
        assert_eq!(c.now_ns(), 150);
        c.sleep_until_ns(1_000);
        assert_eq!(c.now_ns(), 1_000);
        c.set_ns(10);
        assert_eq!(c.now_ns(), 1_000, "time must not move backwards");
        c.sleep_until_ns(500);
        assert_eq!(c.now_ns(), 1_000);
    }

    #[test]
    fn unit_conversions() {
        assert_eq!(ms_to_ns(100.0), 100 * NS_PER_MS);
        assert_eq!(ms_to_ns(-3.0), 0);
        assert_eq!(ms_to_ns(f64::NAN), 0);
        assert!((ns_to_s(1_500_000_000) - 1.5).abs() < 1e-12);
    }
}
