//! Two hosts on one machine for the tests and benches: network namespaces joined by veth pairs,
//! optionally with a middle "network" namespace running the `delay-relay` (userspace delay,
//! since this kernel has no `sch_netem`) and nftables rules for loss and link cuts. Everything
//! is created with unique names by the test itself and removed on drop.
//!
//! Needs root, `ip` (iproute2) and, for loss and cuts, `nft` (nftables). Without them a test
//! calls [`require`] and is skipped with a message, except under CI (`CI` or
//! `HSC_REQUIRE_NETNS` set and not `0`; `.ci/run` sets the latter), where a missing capability
//! fails the test.
//!
//! Topologies (addresses are private to the namespaces, so parallel tests never collide):
//! - [`TwoHosts::direct`]: station `10.231.0.1` <-> vehicle `10.231.0.2` (one veth pair).
//! - [`TwoHosts::relayed`]: vehicle `10.231.1.2` <-> net `10.231.1.1` | net `10.231.2.1` <->
//!   station `10.231.2.2`; the vehicle connects to the relay at `10.231.1.1`, which forwards to
//!   the station. The station's certificate names `10.231.1.1` (the address its vehicles reach
//!   it at, as behind a port forward) and `10.231.0.1`.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};

/// Address the vehicle reaches the station at in [`TwoHosts::direct`].
pub const DIRECT_STATION_IP: &str = "10.231.0.1";
/// Address the vehicle reaches the station at in [`TwoHosts::relayed`] (the relay).
pub const RELAY_IP: &str = "10.231.1.1";
/// The station's own address in [`TwoHosts::relayed`].
pub const RELAYED_STATION_IP: &str = "10.231.2.2";

/// What a test needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Need {
    /// Namespaces and veth pairs.
    Namespaces,
    /// ... and nftables.
    NamespacesAndNft,
}

fn have(cmd: &str, arg: &str) -> bool {
    Command::new(cmd)
        .arg(arg)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// Why the machine cannot run a test needing `need`, if it cannot.
pub fn missing(need: Need) -> Option<String> {
    // SAFETY: plain syscall.
    if unsafe { libc::geteuid() } != 0 {
        return Some("not root (network namespaces need CAP_SYS_ADMIN)".into());
    }
    if !have("ip", "-V") {
        return Some("`ip` (iproute2) not found".into());
    }
    if need == Need::NamespacesAndNft && !have("nft", "--version") {
        return Some("`nft` (nftables) not found".into());
    }
    None
}

/// Whether the test `name` can run; prints why it is skipped if not. Under CI a missing
/// capability is a failure (panics), since CI runs as root with the tools installed.
pub fn require(need: Need, name: &str) -> bool {
    match missing(need) {
        None => true,
        Some(why) => {
            let set = |k: &str| std::env::var(k).is_ok_and(|v| !v.is_empty() && v != "0");
            let ci = set("CI") || set("HSC_REQUIRE_NETNS");
            if ci {
                panic!("{name}: cannot run the two-host test under CI: {why}");
            }
            eprintln!("SKIPPED {name}: {why} (run as root with iproute2 and nftables installed)");
            false
        }
    }
}

fn run(cmd: &[&str]) -> anyhow::Result<()> {
    let out = Command::new(cmd[0])
        .args(&cmd[1..])
        .output()
        .with_context(|| format!("running {}", cmd.join(" ")))?;
    if !out.status.success() {
        bail!(
            "{} failed: {}",
            cmd.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(())
}

fn run_stdin(cmd: &[&str], input: &str) -> anyhow::Result<()> {
    use std::io::Write;
    let mut child = Command::new(cmd[0])
        .args(&cmd[1..])
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("running {}", cmd.join(" ")))?;
    child
        .stdin
        .take()
        .context("stdin")?
        .write_all(input.as_bytes())?;
    let out = child.wait_with_output()?;
    if !out.status.success() {
        bail!(
            "{} failed: {}",
            cmd.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(())
}

/// A network namespace, deleted on drop.
#[derive(Debug)]
pub struct Netns {
    name: String,
}

impl Netns {
    /// Creates namespace `name` with its loopback up.
    pub fn create(name: &str) -> anyhow::Result<Self> {
        let _ = run(&["ip", "netns", "del", name]);
        run(&["ip", "netns", "add", name])?;
        let ns = Self {
            name: name.to_string(),
        };
        ns.ip(&["link", "set", "lo", "up"])?;
        Ok(ns)
    }

    /// The name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Runs `ip -n <ns> args`.
    pub fn ip(&self, args: &[&str]) -> anyhow::Result<()> {
        let mut v = vec!["ip", "-n", &self.name];
        v.extend_from_slice(args);
        run(&v)
    }

    /// Loads an nftables script in the namespace.
    pub fn nft(&self, script: &str) -> anyhow::Result<()> {
        run_stdin(
            &["ip", "netns", "exec", &self.name, "nft", "-f", "-"],
            script,
        )
    }

    /// A command that runs `program` inside the namespace.
    pub fn command(&self, program: &Path) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.name]).arg(program);
        c
    }
}

impl Drop for Netns {
    fn drop(&mut self) {
        let _ = run(&["ip", "netns", "del", &self.name]);
    }
}

fn unique(tag: &str) -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    let clean: String = tag
        .chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .take(8)
        .collect();
    format!(
        "hsct{clean}{}x{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

fn veth(
    a: &Netns,
    a_if: &str,
    a_ip: &str,
    b: &Netns,
    b_if: &str,
    b_ip: &str,
) -> anyhow::Result<()> {
    run(&[
        "ip",
        "link",
        "add",
        a_if,
        "netns",
        a.name(),
        "type",
        "veth",
        "peer",
        "name",
        b_if,
        "netns",
        b.name(),
    ])?;
    a.ip(&["addr", "add", a_ip, "dev", a_if])?;
    b.ip(&["addr", "add", b_ip, "dev", b_if])?;
    a.ip(&["link", "set", a_if, "up"])?;
    b.ip(&["link", "set", b_if, "up"])?;
    Ok(())
}

/// The station and vehicle "hosts" (see the module docs).
#[derive(Debug)]
pub struct TwoHosts {
    /// The station's namespace.
    pub station: Netns,
    /// The vehicle's namespace.
    pub vehicle: Netns,
    /// The middle namespace of the relayed topology.
    pub net: Option<Netns>,
    /// The address the vehicle connects to.
    pub station_addr: &'static str,
    loss_percent: u32,
}

const NFT_TABLE: &str = "hsclink";

impl TwoHosts {
    /// Station and vehicle joined by one veth pair.
    pub fn direct(tag: &str) -> anyhow::Result<Self> {
        let base = unique(tag);
        let station = Netns::create(&format!("{base}s"))?;
        let vehicle = Netns::create(&format!("{base}v"))?;
        veth(
            &station,
            "hs0",
            "10.231.0.1/30",
            &vehicle,
            "hv0",
            "10.231.0.2/30",
        )?;
        let h = Self {
            station,
            vehicle,
            net: None,
            station_addr: DIRECT_STATION_IP,
            loss_percent: 0,
        };
        h.filter_ns().nft(&h.ruleset(false))?;
        Ok(h)
    }

    /// Vehicle - net - station; start the relay in `net` with [`TwoHosts::spawn_relay`].
    pub fn relayed(tag: &str) -> anyhow::Result<Self> {
        let base = unique(tag);
        let station = Netns::create(&format!("{base}s"))?;
        let vehicle = Netns::create(&format!("{base}v"))?;
        let net = Netns::create(&format!("{base}n"))?;
        veth(
            &vehicle,
            "hv0",
            "10.231.1.2/24",
            &net,
            "hn1",
            "10.231.1.1/24",
        )?;
        veth(
            &net,
            "hn2",
            "10.231.2.1/24",
            &station,
            "hs0",
            "10.231.2.2/24",
        )?;
        let h = Self {
            station,
            vehicle,
            net: Some(net),
            station_addr: RELAY_IP,
            loss_percent: 0,
        };
        h.filter_ns().nft(&h.ruleset(false))?;
        Ok(h)
    }

    fn filter_ns(&self) -> &Netns {
        self.net.as_ref().unwrap_or(&self.vehicle)
    }

    fn ruleset(&self, cut: bool) -> String {
        let mut rules = String::new();
        if cut {
            rules.push_str("meta l4proto udp drop\n");
        } else if self.loss_percent > 0 {
            rules.push_str(&format!(
                "meta l4proto udp numgen random mod 100 < {} drop\n",
                self.loss_percent
            ));
        }
        // The relayed topology filters what enters the relay (both directions pass its input);
        // the direct one filters the vehicle's input and output.
        let chains: &[&str] = if self.net.is_some() {
            &["input"]
        } else {
            &["input", "output"]
        };
        let mut s = format!(
            "table inet {NFT_TABLE}\ndelete table inet {NFT_TABLE}\ntable inet {NFT_TABLE} {{\n"
        );
        for c in chains {
            s.push_str(&format!(
                "  chain {c} {{\n    type filter hook {c} priority 0; policy accept;\n"
            ));
            for r in rules.lines() {
                s.push_str(&format!("    {r}\n"));
            }
            s.push_str("  }\n");
        }
        s.push_str("}\n");
        s
    }

    /// Drops `percent` % of the UDP packets (each direction; nftables `numgen random`).
    pub fn set_loss_percent(&mut self, percent: u32) -> anyhow::Result<()> {
        self.loss_percent = percent.min(100);
        self.filter_ns().nft(&self.ruleset(false))
    }

    /// Cuts the link: every UDP packet is dropped.
    pub fn cut(&self) -> anyhow::Result<()> {
        self.filter_ns().nft(&self.ruleset(true))
    }

    /// Restores the link (and the configured loss).
    pub fn restore(&self) -> anyhow::Result<()> {
        self.filter_ns().nft(&self.ruleset(false))
    }

    /// Starts the relay in the middle namespace for the station's ports with `delays`; it logs
    /// every packet to `log`.
    pub fn spawn_relay(
        &self,
        relay_bin: &Path,
        ports: &[u16],
        delays: RelayDelays,
        log: &Path,
    ) -> anyhow::Result<NsChild> {
        let net = self
            .net
            .as_ref()
            .context("the direct topology has no relay")?;
        let mut c = net.command(relay_bin);
        for p in ports {
            c.arg("--pair")
                .arg(format!("{RELAY_IP}:{p}={RELAYED_STATION_IP}:{p}"));
        }
        c.args(["--to-upstream-ms", &delays.to_station_ms.to_string()])
            .args(["--to-client-ms", &delays.to_vehicle_ms.to_string()])
            .args(["--jitter-ms", &delays.jitter_ms.to_string()])
            .args(["--seed", &delays.seed.to_string()])
            .arg("--log")
            .arg(log);
        NsChild::spawn(c, "relay", log.parent().unwrap_or(Path::new(".")))
    }
}

/// What the relay applies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelayDelays {
    /// Vehicle -> station, ms.
    pub to_station_ms: f64,
    /// Station -> vehicle, ms.
    pub to_vehicle_ms: f64,
    /// Uniform jitter half-width, ms (never reorders).
    pub jitter_ms: f64,
    /// Jitter seed.
    pub seed: u64,
}

impl RelayDelays {
    /// `to_station_ms` and `to_vehicle_ms` with jitter `jitter_ms` (seed 1).
    pub fn new(to_station_ms: f64, to_vehicle_ms: f64, jitter_ms: f64) -> Self {
        Self {
            to_station_ms,
            to_vehicle_ms,
            jitter_ms,
            seed: 1,
        }
    }
}

/// A process started inside a namespace (`ip netns exec` execs it, so the pid is the
/// program's); killed with SIGKILL on drop.
#[derive(Debug)]
pub struct NsChild {
    child: Child,
    name: String,
    stderr: PathBuf,
}

impl NsChild {
    /// Spawns `cmd`; stdout and stderr go to `<dir>/<name>.out|err`.
    pub fn spawn(mut cmd: Command, name: &str, dir: &Path) -> anyhow::Result<Self> {
        let stderr = dir.join(format!("{name}.err"));
        let child = cmd
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(dir.join(format!("{name}.out")))?)
            .stderr(std::fs::File::create(&stderr)?)
            .spawn()
            .with_context(|| format!("starting {name}"))?;
        Ok(Self {
            child,
            name: name.to_string(),
            stderr,
        })
    }

    /// Process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// What it wrote to stderr so far.
    pub fn stderr(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    /// SIGKILL and reap.
    pub fn kill9(&mut self) -> anyhow::Result<()> {
        self.child.kill().context("SIGKILL")?;
        self.child.wait().context("reaping")?;
        Ok(())
    }

    /// SIGTERM, then wait up to `timeout` for a clean exit (status 0).
    pub fn stop(&mut self, timeout: Duration) -> anyhow::Result<()> {
        // SAFETY: signal to our own child.
        unsafe { libc::kill(self.child.id() as libc::pid_t, libc::SIGTERM) };
        self.wait_success(timeout)
    }

    /// Waits up to `timeout` for exit status 0.
    pub fn wait_success(&mut self, timeout: Duration) -> anyhow::Result<()> {
        let t0 = Instant::now();
        loop {
            if let Some(st) = self.child.try_wait()? {
                if !st.success() {
                    bail!("{} exited with {st}; stderr:\n{}", self.name, self.stderr());
                }
                return Ok(());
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
}

impl Drop for NsChild {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// One line of the relay's log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RelayPacket {
    /// True for client -> upstream (vehicle -> station).
    pub to_station: bool,
    /// Pair index (port order given to the relay).
    pub pair: usize,
    /// Bytes.
    pub len: usize,
    /// Arrival at the relay, CLOCK_MONOTONIC ns.
    pub arrival_ns: u64,
    /// Sent on, ns.
    pub sent_ns: u64,
    /// Delay applied, ns.
    pub delay_ns: u64,
}

/// Reads the relay's log.
pub fn read_relay_log(path: &Path) -> anyhow::Result<Vec<RelayPacket>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = Vec::new();
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 7 {
            continue; // a line being written
        }
        out.push(RelayPacket {
            to_station: f[0] == "c2u",
            pair: f[1].parse()?,
            len: f[2].parse()?,
            arrival_ns: f[3].parse()?,
            sent_ns: f[5].parse()?,
            delay_ns: f[6].parse()?,
        });
    }
    Ok(out)
}
