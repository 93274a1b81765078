//! The bare 50 Hz baseline loop: `clock_nanosleep(TIMER_ABSTIME)` on absolute deadlines with
//! skip-and-count of missed periods and nothing else, the floor any hard-rate loop of the
//! project (the master's) is compared with.

use crate::clock::sleep_until_ns;
use crate::rt::{enter_realtime, leave_realtime, RtGrant};
use crate::stats::{Recorder, Summary};
use shared::clock::monotonic_ns;

/// Result of one bare loop run.
#[derive(Debug, Clone)]
pub struct LoopRun {
    /// Wake-up lateness (wake time - deadline) per cycle.
    pub lateness: Option<Summary>,
    /// Cycles executed.
    pub cycles: u64,
    /// Periods skipped because a wake-up came more than one period late.
    pub missed_periods: u64,
    /// What the realtime request got, when one was made.
    pub grant: Option<RtGrant>,
}

/// Runs the loop for `cycles` periods of `period_ns` on a fresh thread, under SCHED_FIFO +
/// mlockall when `realtime`. The thread is joined before returning.
pub fn run_bare_loop(period_ns: u64, cycles: u64, realtime: bool) -> LoopRun {
    let handle = std::thread::spawn(move || {
        let grant = realtime.then(enter_realtime);
        let mut lateness = Recorder::new();
        let mut missed = 0u64;
        let mut done = 0u64;
        let period = period_ns.max(1);
        let mut deadline = monotonic_ns() + period;
        while done < cycles {
            sleep_until_ns(deadline);
            let woke = monotonic_ns();
            lateness.record_ns(woke.saturating_sub(deadline));
            done += 1;
            deadline += period;
            // skip-and-count: never a catch-up burst
            while deadline + period <= woke {
                deadline += period;
                missed += 1;
            }
        }
        if realtime {
            leave_realtime();
        }
        LoopRun {
            lateness: lateness.summary(),
            cycles: done,
            missed_periods: missed,
            grant,
        }
    });
    handle.join().unwrap_or(LoopRun {
        lateness: None,
        cycles: 0,
        missed_periods: 0,
        grant: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_the_requested_cycles_and_records_every_wakeup() {
        let run = run_bare_loop(1_000_000, 20, false);
        assert_eq!(run.cycles, 20);
        assert_eq!(run.lateness.expect("recorded").count, 20);
        assert!(run.grant.is_none());
    }

    #[test]
    fn zero_cycles_records_nothing() {
        let run = run_bare_loop(1_000_000, 0, true);
        assert_eq!(run.cycles, 0);
        assert!(run.lateness.is_none());
        assert!(run.grant.is_some());
    }
}
