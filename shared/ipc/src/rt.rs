//! Hard-rate loop timing: absolute deadlines with skip-and-count (no catch-up bursts), and the
//! optional real-time setup (SCHED_FIFO + mlockall) that warns instead of failing when refused.

/// Absolute-deadline schedule of a periodic loop.
///
/// Deadlines are `start + k x period`. When a wake-up comes more than one period late, the
/// periods that passed are counted as missed and skipped: the cycle runs once, aligned to the
/// latest deadline that has passed, and the next deadline stays on the original grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Periodic {
    period_ns: u64,
    next_deadline_ns: u64,
    missed_total: u64,
}

/// What one wake-up of a [`Periodic`] loop looked like.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Wake {
    /// The deadline this cycle runs for, ns.
    pub deadline_ns: u64,
    /// How late the wake-up was after that deadline, ns.
    pub lateness_ns: u64,
    /// Periods skipped before this cycle.
    pub missed: u64,
}

impl Periodic {
    /// First deadline at `start_ns`; `period_ns` must be > 0 (0 is treated as 1).
    pub fn new(start_ns: u64, period_ns: u64) -> Self {
        Self {
            period_ns: period_ns.max(1),
            next_deadline_ns: start_ns,
            missed_total: 0,
        }
    }

    /// The deadline to sleep until, ns.
    pub fn next_deadline_ns(&self) -> u64 {
        self.next_deadline_ns
    }

    /// The period, ns.
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Missed periods so far.
    pub fn missed_total(&self) -> u64 {
        self.missed_total
    }

    /// Accounts for a wake-up at `now_ns` and advances to the next deadline.
    /// A wake-up before the deadline (signal) is treated as on time.
    pub fn on_wake(&mut self, now_ns: u64) -> Wake {
        let late = now_ns.saturating_sub(self.next_deadline_ns);
        let missed = late / self.period_ns;
        let deadline_ns = self.next_deadline_ns + missed * self.period_ns;
        self.missed_total += missed;
        self.next_deadline_ns = deadline_ns + self.period_ns;
        Wake {
            deadline_ns,
            lateness_ns: now_ns.saturating_sub(deadline_ns),
            missed,
        }
    }
}

/// Outcome of [`enable_realtime`]: what was granted, and warnings for what was refused.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RealtimeStatus {
    /// SCHED_FIFO was granted.
    pub fifo: bool,
    /// mlockall succeeded.
    pub locked: bool,
    /// One line per refused request.
    pub warnings: Vec<String>,
}

/// Requests SCHED_FIFO at `priority` for the calling thread and locks all memory.
pub fn enable_realtime(priority: i32) -> RealtimeStatus {
    let mut st = RealtimeStatus::default();
    // SAFETY: plain syscalls with valid arguments.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc == 0 {
        st.locked = true;
    } else {
        st.warnings.push(format!(
            "mlockall refused: {} (continuing without locked memory)",
            std::io::Error::last_os_error()
        ));
    }
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `param` is valid; pid 0 is the calling thread.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc == 0 {
        st.fifo = true;
    } else {
        st.warnings.push(format!(
            "SCHED_FIFO priority {priority} refused: {} (continuing with the default scheduler)",
            std::io::Error::last_os_error()
        ));
    }
    st
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: u64 = 20_000_000;

    #[test]
    fn on_time_wakeups_follow_the_grid() {
        let mut p = Periodic::new(1_000, P);
        let w = p.on_wake(1_000 + 50_000);
        assert_eq!(
            w,
            Wake {
                deadline_ns: 1_000,
                lateness_ns: 50_000,
                missed: 0
            }
        );
        assert_eq!(p.next_deadline_ns(), 1_000 + P);
        let w = p.on_wake(1_000 + P + 10);
        assert_eq!((w.deadline_ns, w.lateness_ns, w.missed), (1_000 + P, 10, 0));
    }

    #[test]
    fn late_wakeups_skip_and_count_without_catch_up() {
        let mut p = Periodic::new(0, P);
        // 2.5 periods late: deadlines 0 and P are skipped, the cycle runs for 2P.
        let w = p.on_wake(2 * P + P / 2);
        assert_eq!(w.missed, 2);
        assert_eq!(w.deadline_ns, 2 * P);
        assert_eq!(w.lateness_ns, P / 2);
        assert_eq!(
            p.next_deadline_ns(),
            3 * P,
            "next deadline stays on the grid"
        );
        // The next wake-up is on time: no burst of catch-up cycles.
        let w = p.on_wake(3 * P + 5);
        assert_eq!(w.missed, 0);
        assert_eq!(p.missed_total(), 2);
    }

    #[test]
    fn early_wakeup_counts_as_on_time() {
        let mut p = Periodic::new(10 * P, P);
        let w = p.on_wake(5 * P);
        assert_eq!((w.lateness_ns, w.missed, w.deadline_ns), (0, 0, 10 * P));
    }

    #[test]
    fn realtime_request_never_fails_hard() {
        // Whether or not the container grants it, the call returns and explains refusals.
        let st = enable_realtime(10);
        assert_eq!(st.fifo && st.locked, st.warnings.is_empty());
        if st.fifo {
            // Go back to the normal scheduler so the test runner is not left at RT priority.
            let param = libc::sched_param { sched_priority: 0 };
            // SAFETY: valid arguments.
            unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) };
        }
        if st.locked {
            // SAFETY: plain syscall.
            unsafe { libc::munlockall() };
        }
    }
}
