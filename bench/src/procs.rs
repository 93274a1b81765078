//! Starting the project's binaries as real processes: locating them, running one to completion
//! under a timeout, and a guard that stops a background child (by its own pid) when dropped.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// Failures around child processes.
#[derive(Debug, thiserror::Error)]
pub enum ProcError {
    /// The binary could not be started.
    #[error("cannot start {path}: {source}")]
    Spawn {
        /// The executable.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// It did not finish in time (it was killed).
    #[error("{path} did not exit within {timeout_s} s (killed)")]
    Timeout {
        /// The executable.
        path: PathBuf,
        /// The timeout, s.
        timeout_s: u64,
    },
    /// It exited with an error.
    #[error("{path} exited with {status}: {stderr}")]
    Exit {
        /// The executable.
        path: PathBuf,
        /// Exit status.
        status: ExitStatus,
        /// Last lines of its standard error.
        stderr: String,
    },
    /// Waiting failed.
    #[error("waiting for {path}: {source}")]
    Wait {
        /// The executable.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
}

/// The binary `name` in `bin_dir`, if it exists.
pub fn find_bin(bin_dir: &Path, name: &str) -> Option<PathBuf> {
    let p = bin_dir.join(name);
    p.is_file().then_some(p)
}

/// A background child that is killed (SIGKILL to its own pid) and reaped when dropped.
#[derive(Debug)]
pub struct ChildGuard {
    child: Option<Child>,
    path: PathBuf,
}

impl ChildGuard {
    /// Spawns `cmd` (stdout and stderr discarded unless the caller configured them).
    pub fn spawn(mut cmd: Command) -> Result<Self, ProcError> {
        let path = PathBuf::from(cmd.get_program());
        let child = cmd.spawn().map_err(|source| ProcError::Spawn {
            path: path.clone(),
            source,
        })?;
        Ok(Self {
            child: Some(child),
            path,
        })
    }

    /// The child, e.g. to read its stdout.
    pub fn child_mut(&mut self) -> Option<&mut Child> {
        self.child.as_mut()
    }

    /// Waits up to `timeout` for the child to exit by itself; kills it after that.
    pub fn wait_timeout(mut self, timeout: Duration) -> Result<ExitStatus, ProcError> {
        let Some(mut child) = self.child.take() else {
            return Err(ProcError::Timeout {
                path: self.path.clone(),
                timeout_s: 0,
            });
        };
        let t0 = Instant::now();
        loop {
            match child.try_wait() {
                Ok(Some(status)) => return Ok(status),
                Ok(None) if t0.elapsed() < timeout => std::thread::sleep(Duration::from_millis(20)),
                Ok(None) => {
                    let _ = child.kill();
                    let _ = child.wait();
                    return Err(ProcError::Timeout {
                        path: self.path.clone(),
                        timeout_s: timeout.as_secs(),
                    });
                }
                Err(source) => {
                    let _ = child.kill();
                    let _ = child.wait();
                    return Err(ProcError::Wait {
                        path: self.path.clone(),
                        source,
                    });
                }
            }
        }
    }
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            // Ask politely first (SIGTERM lets the binaries write their summaries), then kill.
            // SAFETY: plain kill(2) on our own child's pid.
            unsafe {
                libc::kill(c.id() as libc::pid_t, libc::SIGTERM);
            }
            let t0 = Instant::now();
            while t0.elapsed() < Duration::from_secs(3) {
                if let Ok(Some(_)) = c.try_wait() {
                    return;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Runs `cmd` to completion (stdout/stderr captured) with a timeout; a non-zero exit is an error.
pub fn run_to_end(mut cmd: Command, timeout: Duration) -> Result<(), ProcError> {
    let path = PathBuf::from(cmd.get_program());
    let errfile = tempfile_path(&path);
    let err = std::fs::File::create(&errfile).map_err(|source| ProcError::Spawn {
        path: path.clone(),
        source,
    })?;
    cmd.stdout(Stdio::null()).stderr(err);
    let status = ChildGuard::spawn(cmd).and_then(|c| c.wait_timeout(timeout));
    let stderr = std::fs::read_to_string(&errfile).unwrap_or_default();
    let _ = std::fs::remove_file(&errfile);
    let status = status?;
    if !status.success() {
        let tail: Vec<&str> = stderr.lines().rev().take(5).collect();
        return Err(ProcError::Exit {
            path,
            status,
            stderr: tail.into_iter().rev().collect::<Vec<_>>().join(" | "),
        });
    }
    Ok(())
}

/// Removes the iceoryx2 management segments this process's unique prefixes left in /dev/shm
/// (`<prefix>...global_mgmt`; iceoryx2 keeps one per prefix). Call at exit, when every node of
/// this process is gone. Returns how many were removed.
pub fn remove_own_iceoryx2_segments(prefix_start: &str) -> usize {
    let Ok(dir) = std::fs::read_dir("/dev/shm") else {
        return 0;
    };
    dir.flatten()
        .filter(|e| {
            let n = e.file_name().to_string_lossy().into_owned();
            n.starts_with(prefix_start) && n.ends_with("global_mgmt")
        })
        .filter(|e| std::fs::remove_file(e.path()).is_ok())
        .count()
}

/// A fresh scratch directory for one bench row under the system temp dir.
pub fn scratch_dir(what: &str) -> std::io::Result<PathBuf> {
    static N: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("hsc-bench-{}-{n}-{what}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
}

fn tempfile_path(program: &Path) -> PathBuf {
    static N: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let stem = program
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "child".into());
    std::env::temp_dir().join(format!(
        "hsc-bench-{}-{n}-{stem}.stderr",
        std::process::id()
    ))
}

/// Waits until `path` exists (true) or `timeout` passes (false).
pub fn wait_for(path: &Path, timeout: Duration) -> bool {
    let t0 = Instant::now();
    while t0.elapsed() < timeout {
        if path.exists() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    false
}

/// Starts `joystick-emu` replaying the force CSV `csv` for `duration_s` on a pty reachable at
/// `link` (logging the PositionCommands it receives to `command_log`) and waits for the link.
/// Output is discarded.
pub fn spawn_emulator(
    emu: &Path,
    link: &Path,
    csv: &Path,
    command_log: Option<&Path>,
    duration_s: f64,
) -> Result<ChildGuard, String> {
    let source = [
        std::ffi::OsString::from("--csv"),
        csv.as_os_str().to_owned(),
    ];
    spawn_emulator_with(emu, link, &source, command_log, duration_s)
}

/// [`spawn_emulator`] with the hand-force source given as joystick-emu arguments (`--csv F`,
/// or `--operator-case N ...` for the closed-loop scripted operator).
pub fn spawn_emulator_with(
    emu: &Path,
    link: &Path,
    force_source: &[std::ffi::OsString],
    command_log: Option<&Path>,
    duration_s: f64,
) -> Result<ChildGuard, String> {
    let mut c = Command::new(emu);
    c.arg("--link").arg(link).args(force_source);
    if let Some(log) = command_log {
        c.arg("--command-log").arg(log);
    }
    c.args(["--duration-s", &format!("{duration_s}")])
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    let child = ChildGuard::spawn(c).map_err(|e| e.to_string())?;
    if !wait_for(link, Duration::from_secs(5)) {
        return Err(format!("joystick-emu did not create {}", link.display()));
    }
    Ok(child)
}

/// Starts `master --joystick serial:LINK` on the iceoryx2 `prefix` with 0 ms injected delay for
/// `duration_s`. Output is discarded.
pub fn spawn_master(
    master: &Path,
    link: &Path,
    prefix: &str,
    duration_s: f64,
) -> Result<ChildGuard, String> {
    let mut c = Command::new(master);
    c.arg("--joystick")
        .arg(format!("serial:{}", link.display()))
        .args(["--duration-s", &format!("{duration_s}")])
        .args(["--delay-ms", "0", "--iox-prefix", prefix])
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    ChildGuard::spawn(c).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failing_and_missing_programs_are_errors_with_the_path() {
        let e = run_to_end(Command::new("/nonexistent/x"), Duration::from_secs(5)).expect_err("no");
        assert!(matches!(e, ProcError::Spawn { .. }) && e.to_string().contains("/nonexistent/x"));
        let mut cmd = Command::new("sh");
        cmd.args(["-c", "echo oops >&2; exit 3"]);
        let e = run_to_end(cmd, Duration::from_secs(5)).expect_err("exit 3");
        assert!(e.to_string().contains("oops"), "{e}");
    }

    #[test]
    fn a_hanging_child_is_killed_at_the_timeout() {
        let mut cmd = Command::new("sleep");
        cmd.arg("30");
        let e = run_to_end(cmd, Duration::from_millis(200)).expect_err("timeout");
        assert!(matches!(e, ProcError::Timeout { .. }), "{e}");
    }

    #[test]
    fn find_bin_only_finds_files() {
        assert!(find_bin(Path::new("/bin"), "sh").is_some());
        assert!(find_bin(Path::new("/"), "bin").is_none());
    }
}
