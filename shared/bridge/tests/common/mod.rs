//! Helpers of the bridge's integration tests: certificates, configurations, free ports, the
//! `hsc-link` process, and iceoryx2 probes that play master and slave.

#![allow(dead_code)]

use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use hsc_link::certs::{make_ca, make_device, write_pair, CertAndKey};
use hsc_link::hsc::{
    link_qos, mono_now_ns, DelayProfile, IpcNode, LinkReceiver, LinkSender, OperatorCommand,
    RunConfig, VehicleState, OPERATOR_COMMAND_SERVICE, VEHICLE_STATE_SERVICE,
};
use hsc_link::side::Side;

/// A unique iceoryx2 prefix (`hsct_` so CI removes leftovers).
pub fn prefix(tag: &str) -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    format!(
        "hsct_link_{tag}_{}_{}_",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

/// Removes the iceoryx2 files of `prefix`.
pub fn remove_iox(prefix: &str) {
    fn walk(dir: &Path, prefix: &str) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let p = e.path();
            if e.file_name().to_string_lossy().starts_with(prefix) {
                let _ = if p.is_dir() {
                    std::fs::remove_dir_all(&p)
                } else {
                    std::fs::remove_file(&p)
                };
            } else if p.is_dir() {
                walk(&p, prefix);
            }
        }
    }
    walk(Path::new("/dev/shm"), prefix);
    walk(Path::new("/tmp/iceoryx2"), prefix);
}

/// Two free UDP ports on 127.0.0.1.
pub fn free_ports() -> (u16, u16) {
    let a = UdpSocket::bind("127.0.0.1:0").unwrap();
    let b = UdpSocket::bind("127.0.0.1:0").unwrap();
    (
        a.local_addr().unwrap().port(),
        b.local_addr().unwrap().port(),
    )
}

/// A PKI in a temporary directory: the CA, a foreign CA, and device certificates.
pub struct Pki {
    pub dir: tempfile::TempDir,
    pub ca: CertAndKey,
}

impl Pki {
    pub fn new() -> Self {
        let dir = tempfile::tempdir().unwrap();
        let ca = make_ca("test CA", 30).unwrap();
        write_pair(dir.path(), "ca", &ca, false).unwrap();
        Self { dir, ca }
    }

    pub fn path(&self, f: &str) -> PathBuf {
        self.dir.path().join(f)
    }

    /// `<role>.<device>.pem|key` signed by this CA.
    pub fn device(&self, role: Side, device: &str, sans: &[&str]) -> (PathBuf, PathBuf) {
        let sans: Vec<String> = sans.iter().map(|s| s.to_string()).collect();
        let d = make_device(&self.ca, role, device, &sans, 30).unwrap();
        write_pair(
            self.dir.path(),
            &format!("{}.{device}", role.role()),
            &d,
            true,
        )
        .unwrap()
    }

    /// A device of a different CA, written with that CA as `foreign-ca.pem`.
    pub fn foreign_device(&self, role: Side, device: &str) -> (PathBuf, PathBuf, PathBuf) {
        let other = make_ca("foreign CA", 30).unwrap();
        let (ca, _) = write_pair(self.dir.path(), "foreign-ca", &other, true).unwrap();
        let d = make_device(&other, role, device, &[], 30).unwrap();
        let (c, k) = write_pair(
            self.dir.path(),
            &format!("foreign.{}.{device}", role.role()),
            &d,
            true,
        )
        .unwrap();
        (ca, c, k)
    }
}

/// Writes a bridge configuration.
#[allow(clippy::too_many_arguments)]
pub fn write_config(
    dir: &Path,
    name: &str,
    side: Side,
    endpoints: &[String],
    ca: &Path,
    cert: &Path,
    key: &Path,
    peer: &str,
) -> PathBuf {
    let list = endpoints
        .iter()
        .map(|e| format!("{e:?}"))
        .collect::<Vec<_>>()
        .join(", ");
    let which = match side {
        Side::Station => "listen",
        Side::Vehicle => "connect",
    };
    let text = format!(
        "side = \"{}\"\nlink = \"test\"\n[zenoh]\n{which} = [{list}]\n[tls]\nca = {:?}\ncert = {:?}\nkey = {:?}\n[peer]\ncommon_names = [\"{peer}\"]\n",
        side.role(),
        ca.display().to_string(),
        cert.display().to_string(),
        key.display().to_string(),
    );
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

/// Loopback endpoints for ports (stream, datagram).
pub fn endpoints(ports: (u16, u16)) -> Vec<String> {
    vec![
        format!("quic/127.0.0.1:{}", ports.0),
        format!("quic/127.0.0.1:{}?rel=0", ports.1),
    ]
}

/// An `hsc-link` process; SIGKILLed on drop.
pub struct Bridge {
    child: Child,
    pub stderr: PathBuf,
    pub summary: PathBuf,
}

impl Bridge {
    pub fn start(dir: &Path, name: &str, config: &Path, prefix: &str, extra: &[&str]) -> Self {
        let stderr = dir.join(format!("{name}.err"));
        let summary = dir.join(format!("{name}.json"));
        let child = Command::new(env!("CARGO_BIN_EXE_hsc-link"))
            .arg("--config")
            .arg(config)
            .args(["--iox-prefix", prefix])
            .arg("--summary-json")
            .arg(&summary)
            .args(extra)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&stderr).unwrap())
            .spawn()
            .unwrap();
        Self {
            child,
            stderr,
            summary,
        }
    }

    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    pub fn kill9(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// SIGTERM, wait for exit 0, return the summary.
    pub fn stop(&mut self) -> serde_json::Value {
        // SAFETY: signal to our own child.
        unsafe { libc::kill(self.child.id() as libc::pid_t, libc::SIGTERM) };
        let t0 = Instant::now();
        loop {
            if let Some(st) = self.child.try_wait().unwrap() {
                assert!(st.success(), "bridge exited {st}: {}", self.log());
                break;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(20),
                "bridge did not stop: {}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        let text = std::fs::read_to_string(&self.summary).unwrap();
        serde_json::from_str(&text).unwrap()
    }

    /// Waits until the process exits; returns its status code.
    pub fn wait_exit(&mut self, timeout: Duration) -> Option<i32> {
        let t0 = Instant::now();
        while t0.elapsed() < timeout {
            if let Some(st) = self.child.try_wait().unwrap() {
                return st.code();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Plays the master under `prefix`: publishes commands, reads states.
pub struct MasterProbe {
    _node: IpcNode,
    pub tx: LinkSender<OperatorCommand>,
    pub rx: LinkReceiver<VehicleState>,
    seq: u64,
}

impl MasterProbe {
    pub fn new(prefix: &str) -> Self {
        let run = RunConfig::default();
        let node = IpcNode::new(prefix, "test_master").unwrap();
        let tx = node
            .sender(
                OPERATOR_COMMAND_SERVICE,
                &link_qos(&run.link, run.rates.master_hz),
            )
            .unwrap();
        let rx = node
            .receiver(
                VEHICLE_STATE_SERVICE,
                &link_qos(&run.link, run.rates.slave_hz),
                DelayProfile::default(),
                0,
            )
            .unwrap();
        Self {
            _node: node,
            tx,
            rx,
            seq: 0,
        }
    }

    pub fn send(&mut self) {
        let c = OperatorCommand {
            seq: self.seq,
            stamp_ns: mono_now_ns(),
            f1_n: 1.0,
            ..Default::default()
        };
        self.seq += 1;
        self.tx.send(c).unwrap();
    }

    pub fn states(&mut self) -> Vec<(VehicleState, u64)> {
        self.rx.pump().unwrap();
        let mut v = Vec::new();
        while let Some(r) = self.rx.pop_due(u64::MAX) {
            v.push((*r.item.payload(), mono_now_ns()));
        }
        v
    }
}

/// Plays the slave under `prefix`: reads commands (with their age on arrival), publishes states.
pub struct SlaveProbe {
    _node: IpcNode,
    pub tx: LinkSender<VehicleState>,
    pub rx: LinkReceiver<OperatorCommand>,
    seq: u64,
}

impl SlaveProbe {
    pub fn new(prefix: &str) -> Self {
        let run = RunConfig::default();
        let node = IpcNode::new(prefix, "test_slave").unwrap();
        let tx = node
            .sender(
                VEHICLE_STATE_SERVICE,
                &link_qos(&run.link, run.rates.slave_hz),
            )
            .unwrap();
        let rx = node
            .receiver(
                OPERATOR_COMMAND_SERVICE,
                &link_qos(&run.link, run.rates.master_hz),
                DelayProfile::default(),
                0,
            )
            .unwrap();
        Self {
            _node: node,
            tx,
            rx,
            seq: 0,
        }
    }

    pub fn send(&mut self) {
        let s = VehicleState {
            seq: self.seq,
            stamp_ns: mono_now_ns(),
            ..Default::default()
        };
        self.seq += 1;
        self.tx.send(s).unwrap();
    }

    /// Commands received, with the time they were taken.
    pub fn commands(&mut self) -> Vec<(OperatorCommand, u64)> {
        self.rx.pump().unwrap();
        let mut v = Vec::new();
        while let Some(r) = self.rx.pop_due(u64::MAX) {
            v.push((*r.item.payload(), mono_now_ns()));
        }
        v
    }
}

/// Messages with the time they were taken, ns.
pub type Timed<T> = Vec<(T, u64)>;

/// Runs master and slave probes at 50 Hz for `dur`, calling `each` every cycle; returns the
/// commands the slave got and the states the master got.
pub fn exchange(
    m: &mut MasterProbe,
    s: &mut SlaveProbe,
    dur: Duration,
    mut each: impl FnMut(Duration),
) -> (Timed<OperatorCommand>, Timed<VehicleState>) {
    let t0 = Instant::now();
    let (mut cmds, mut states) = (Vec::new(), Vec::new());
    while t0.elapsed() < dur {
        m.send();
        s.send();
        for _ in 0..20 {
            cmds.extend(s.commands());
            states.extend(m.states());
            std::thread::sleep(Duration::from_millis(1));
        }
        each(t0.elapsed());
    }
    (cmds, states)
}
