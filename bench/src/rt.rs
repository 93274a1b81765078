//! Real-time scheduling for the `--realtime` rows: SCHED_FIFO for the calling thread and
//! `mlockall`, each reported as granted or refused (never fatal: the row says what it got).

/// SCHED_FIFO priority the realtime rows request (same as `cyclictest -p 80`).
pub const FIFO_PRIORITY: i32 = 80;

/// What the kernel granted.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RtGrant {
    /// `Ok` when SCHED_FIFO was set on the calling thread, else the refusal.
    pub fifo: Result<(), String>,
    /// `Ok` when `mlockall(MCL_CURRENT | MCL_FUTURE)` succeeded, else the refusal.
    pub mlock: Result<(), String>,
}

impl RtGrant {
    /// A short text for the table's note column.
    pub fn describe(&self) -> String {
        let f = match &self.fifo {
            Ok(()) => format!("SCHED_FIFO {FIFO_PRIORITY}"),
            Err(e) => format!("SCHED_FIFO refused ({e})"),
        };
        let m = match &self.mlock {
            Ok(()) => "mlockall".to_string(),
            Err(e) => format!("mlockall refused ({e})"),
        };
        format!("{f}, {m}")
    }
}

/// Puts the calling thread under SCHED_FIFO at [`FIFO_PRIORITY`] and locks the process memory.
pub fn enter_realtime() -> RtGrant {
    let param = libc::sched_param {
        sched_priority: FIFO_PRIORITY,
    };
    // SAFETY: pthread_self() is the calling thread; `param` is a valid sched_param.
    let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    let fifo = if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::from_raw_os_error(rc).to_string())
    };
    // SAFETY: plain syscall with constant flags.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    let mlock = if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error().to_string())
    };
    RtGrant { fifo, mlock }
}

/// Returns the calling thread to SCHED_OTHER and unlocks the process memory.
pub fn leave_realtime() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: as in `enter_realtime`; failures leave the thread as it was, which is harmless.
    unsafe {
        libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_OTHER, &param);
        libc::munlockall();
    }
}

/// The calling thread's scheduling policy (`libc::SCHED_*`).
pub fn current_policy() -> i32 {
    let mut policy = 0;
    let mut param = libc::sched_param { sched_priority: 0 };
    // SAFETY: valid out-pointers for the calling thread.
    unsafe { libc::pthread_getschedparam(libc::pthread_self(), &mut policy, &mut param) };
    policy
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn realtime_is_granted_or_refused_with_a_reason_and_can_be_left() {
        let handle = std::thread::spawn(|| {
            let grant = enter_realtime();
            let policy_in = current_policy();
            leave_realtime();
            (grant, policy_in, current_policy())
        });
        let (grant, policy_in, policy_out) = handle.join().expect("thread");
        match &grant.fifo {
            Ok(()) => assert_eq!(policy_in, libc::SCHED_FIFO),
            Err(e) => {
                assert!(!e.is_empty());
                assert_eq!(policy_in, libc::SCHED_OTHER);
            }
        }
        assert_eq!(policy_out, libc::SCHED_OTHER);
        assert!(grant.describe().contains("SCHED_FIFO"));
    }
}
