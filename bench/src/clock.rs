//! Absolute-deadline sleeping (`clock_nanosleep` with `TIMER_ABSTIME`, retried on signals) on
//! the clock every bench stamps with, [`shared::clock::monotonic_ns`] (CLOCK_MONOTONIC, the
//! clock the project's messages carry).

/// CPU time of this process, all threads, ns (CLOCK_PROCESS_CPUTIME_ID, as Python's
/// `time.process_time`): the load-robust figure beside a wall time on a shared machine.
pub fn process_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; the process CPU clock always exists on Linux.
    unsafe {
        libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts);
    }
    (ts.tv_sec as u64) * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until the absolute monotonic time `deadline_ns` (returns at once if it has passed).
/// Retries on signal interruption; never allocates.
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; a null remainder is allowed with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::clock::monotonic_ns;

    #[test]
    fn monotonic_and_sleep_until_does_not_return_early() {
        let t0 = monotonic_ns();
        let deadline = t0 + 2_000_000;
        sleep_until_ns(deadline);
        let t1 = monotonic_ns();
        assert!(t1 >= deadline, "woke {} ns early", deadline - t1);
        // a deadline in the past returns immediately (no wall-clock assert on how fast)
        sleep_until_ns(t0);
        assert!(monotonic_ns() >= t1);
    }
}
