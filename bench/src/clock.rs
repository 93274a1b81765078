//! Absolute-deadline sleeping (`clock_nanosleep` with `TIMER_ABSTIME`, retried on signals) on
//! the clock every bench stamps with, [`shared::clock::monotonic_ns`] (CLOCK_MONOTONIC, the
//! clock the project's messages carry).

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
