//! Helpers for the integration tests: locating the built binaries, unique iceoryx2 prefixes,
//! starting, signalling and waiting for processes, reading summary JSON files. Not pure: this
//! crate is the process-level test harness (it spawns and kills the real binaries).
//!
//! The binaries must be built first (`cargo build --workspace --bins`); they are found next to
//! the test executable (`target/<profile>/deps/<test>` -> `target/<profile>/<bin>`).
//!
//! [`netns`]: two hosts on one machine (network namespaces, the `delay-relay` binary of this
//! crate, nftables), shared with the bridge benches.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};

pub mod netns;

/// Common start of every prefix the tests use (`.ci/run` removes `/dev/shm/hsct_*`).
pub const TEST_PREFIX_ROOT: &str = "hsct_";

/// Path of a built binary of this workspace (`master`, `slave`, ...).
pub fn bin_path(name: &str) -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the test executable")?;
    let profile_dir = exe
        .parent()
        .and_then(Path::parent)
        .context("test executable has no target/<profile> directory")?;
    let p = profile_dir.join(name);
    if !p.exists() {
        bail!(
            "binary {} not found: run `cargo build --workspace --bins` before the tests",
            p.display()
        );
    }
    Ok(p)
}

/// A file of this workspace (`scenarios/paper.toml`, `models/hir_default.toml`, ...).
pub fn workspace_file(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(relative)
}

/// A prefix no other test or run uses: `hsct_<name>_<pid>_<n>_`.
pub fn unique_prefix(name: &str) -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    let clean: String = name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .take(24)
        .collect();
    format!(
        "{TEST_PREFIX_ROOT}{clean}_{}_{}_",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

/// Removes the shared-memory and `/tmp/iceoryx2` files whose names start with `prefix`.
pub fn remove_iox_files(prefix: &str) {
    for dir in ["/dev/shm", "/tmp/iceoryx2/nodes", "/tmp/iceoryx2/services"] {
        remove_matching(Path::new(dir), prefix);
    }
}

fn remove_matching(dir: &Path, prefix: &str) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name();
        let p = e.path();
        if name.to_string_lossy().starts_with(prefix) {
            if p.is_dir() {
                let _ = std::fs::remove_dir_all(&p);
            } else {
                let _ = std::fs::remove_file(&p);
            }
        } else if p.is_dir() {
            remove_matching(&p, prefix);
        }
    }
}

/// A child process whose output goes to files; killed (SIGKILL) when dropped.
#[derive(Debug)]
pub struct Proc {
    child: Child,
    name: String,
    stderr_path: PathBuf,
}

impl Proc {
    /// Starts binary `bin` with `args`; stdout and stderr go to `<dir>/<name>.out|err`.
    pub fn spawn(bin: &str, name: &str, dir: &Path, args: &[String]) -> anyhow::Result<Self> {
        let path = bin_path(bin)?;
        let out = std::fs::File::create(dir.join(format!("{name}.out")))?;
        let err_path = dir.join(format!("{name}.err"));
        let err = std::fs::File::create(&err_path)?;
        let child = Command::new(&path)
            .args(args)
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .spawn()
            .with_context(|| format!("starting {}", path.display()))?;
        Ok(Self {
            child,
            name: name.to_string(),
            stderr_path: err_path,
        })
    }

    /// Process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Sends a signal (e.g. `libc::SIGINT`).
    pub fn signal(&self, sig: i32) -> anyhow::Result<()> {
        // SAFETY: plain syscall on our own child's pid.
        let rc = unsafe { libc::kill(self.child.id() as libc::pid_t, sig) };
        if rc != 0 {
            bail!(
                "kill({}, {sig}) failed: {}",
                self.child.id(),
                std::io::Error::last_os_error()
            );
        }
        Ok(())
    }

    /// SIGKILL and reap (a crash, as far as the peer can tell).
    pub fn kill9(&mut self) -> anyhow::Result<()> {
        self.child.kill().context("SIGKILL")?;
        self.child.wait().context("reaping after SIGKILL")?;
        Ok(())
    }

    /// Waits up to `timeout` for the process to exit; kills it and fails on timeout.
    pub fn wait_timeout(&mut self, timeout: Duration) -> anyhow::Result<ExitStatus> {
        let t0 = Instant::now();
        loop {
            if let Some(st) = self.child.try_wait()? {
                return Ok(st);
            }
            if t0.elapsed() > timeout {
                let _ = self.child.kill();
                let _ = self.child.wait();
                bail!(
                    "{} did not exit within {timeout:?}; stderr:\n{}",
                    self.name,
                    self.stderr()
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Waits for a successful exit (status 0), else fails with the stderr text.
    pub fn wait_success(&mut self, timeout: Duration) -> anyhow::Result<()> {
        let st = self.wait_timeout(timeout)?;
        if !st.success() {
            bail!("{} exited with {st}; stderr:\n{}", self.name, self.stderr());
        }
        Ok(())
    }

    /// What the process wrote to stderr so far.
    pub fn stderr(&self) -> String {
        std::fs::read_to_string(&self.stderr_path).unwrap_or_default()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Follows the slave's `VehicleState` stream from the test process (a real iceoryx2 subscriber
/// with the link's QoS and no injected delay).
pub struct StateProbe {
    _node: hsc_ipc::node::IpcNode,
    rx: hsc_ipc::node::LinkReceiver<shared::messages::VehicleState>,
    last: Option<shared::messages::VehicleState>,
}

impl StateProbe {
    /// Subscribes under `prefix`.
    pub fn new(prefix: &str) -> anyhow::Result<Self> {
        let node = hsc_ipc::node::IpcNode::new(prefix, "probe")?;
        let c = shared::config::Config::default();
        let rx = node.receiver(
            shared::link::VEHICLE_STATE_SERVICE,
            &hsc_ipc::qos::link_qos(&c.link, c.rates.slave_hz),
            shared::delay_line::DelayProfile::default(),
            0,
        )?;
        Ok(Self {
            _node: node,
            rx,
            last: None,
        })
    }

    /// Polls until `pred` holds for the newest state or `timeout` passes.
    pub fn wait_for(
        &mut self,
        timeout: Duration,
        pred: impl Fn(&shared::messages::VehicleState) -> bool,
    ) -> anyhow::Result<shared::messages::VehicleState> {
        let t0 = Instant::now();
        loop {
            self.rx.pump()?;
            while let Some(r) = self.rx.pop_due(u64::MAX) {
                self.last = Some(*r.item.payload());
            }
            if let Some(s) = self.last.filter(|s| pred(s)) {
                return Ok(s);
            }
            if t0.elapsed() > timeout {
                bail!(
                    "condition not reached within {timeout:?}; last state {:?}",
                    self.last
                );
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Waits until the slave publishes (its command subscriber exists by then).
    pub fn wait_until_slave_runs(prefix: &str, timeout: Duration) -> anyhow::Result<()> {
        Self::new(prefix)?.wait_for(timeout, |_| true).map(|_| ())
    }
}

/// Reads a summary JSON file.
pub fn read_json(path: &Path) -> anyhow::Result<serde_json::Value> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

/// A number at a JSON pointer (e.g. `/command_age_ms/p50`), failing with the path if absent.
pub fn num(v: &serde_json::Value, pointer: &str) -> anyhow::Result<f64> {
    v.pointer(pointer)
        .and_then(serde_json::Value::as_f64)
        .with_context(|| format!("summary has no number at {pointer}: {v}"))
}

/// Runs a binary to completion and returns (status, stderr).
pub fn run_to_end(
    bin: &str,
    args: &[&str],
    timeout: Duration,
) -> anyhow::Result<(ExitStatus, String)> {
    let dir = tempfile::tempdir()?;
    let args: Vec<String> = args.iter().map(|s| s.to_string()).collect();
    let mut p = Proc::spawn(bin, "run", dir.path(), &args)?;
    let st = p.wait_timeout(timeout)?;
    Ok((st, p.stderr()))
}

/// Owns a test's temporary directory and iceoryx2 prefix; removes the prefix's files on drop.
#[derive(Debug)]
pub struct TestEnv {
    /// The prefix to pass as `--iox-prefix`.
    pub prefix: String,
    /// Temporary directory for summaries and logs.
    pub dir: tempfile::TempDir,
}

impl TestEnv {
    /// A fresh environment for test `name`.
    pub fn new(name: &str) -> anyhow::Result<Self> {
        Ok(Self {
            prefix: unique_prefix(name),
            dir: tempfile::tempdir()?,
        })
    }

    /// A file path in the temporary directory.
    pub fn path(&self, file: &str) -> PathBuf {
        self.dir.path().join(file)
    }

    /// Starts `bin` with `--iox-prefix <prefix> --summary-json <dir>/<name>.json` plus `args`.
    pub fn spawn(&self, bin: &str, name: &str, args: &[&str]) -> anyhow::Result<Proc> {
        let mut all: Vec<String> = vec![
            "--iox-prefix".into(),
            self.prefix.clone(),
            "--summary-json".into(),
            self.path(&format!("{name}.json")).display().to_string(),
        ];
        all.extend(args.iter().map(|s| s.to_string()));
        Proc::spawn(bin, name, self.dir.path(), &all)
    }

    /// Reads `<dir>/<name>.json`.
    pub fn summary(&self, name: &str) -> anyhow::Result<serde_json::Value> {
        read_json(&self.path(&format!("{name}.json")))
    }
}

impl Drop for TestEnv {
    fn drop(&mut self) {
        remove_iox_files(&self.prefix);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefixes_are_unique_and_valid() {
        let a = unique_prefix("a b/c");
        let b = unique_prefix("a b/c");
        assert_ne!(a, b);
        assert!(a.starts_with("hsct_a_b_c_"));
        assert!(hsc_ipc::node::validate_prefix(&a).is_ok());
    }

    #[test]
    fn num_reports_missing_fields() {
        let v: serde_json::Value = serde_json::json!({"a": {"b": 2.5}});
        assert_eq!(num(&v, "/a/b").unwrap(), 2.5);
        assert!(num(&v, "/a/c").unwrap_err().to_string().contains("/a/c"));
    }
}
