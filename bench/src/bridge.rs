//! The `bridge` bench group: the two-host link. 50 Hz round trips master -> slave -> master
//! through the bridge pair (`hsc-link` on each side, iceoryx2 at both ends) against a bare Zenoh
//! ping-pong (`hsc-link probe`: same session configuration, QoS and payload size) in the same
//! run, on loopback and across two network namespaces; and the command-age error through a
//! relay that injects 50 ms each way (with the vehicle bridge on a synthetic clock 5 s ahead,
//! 100 ppm fast, so the restamping is exercised).
//!
//! The namespace rows need root, `ip` and `nft` (else `n/a`); every row needs `hsc-link` and
//! `delay-relay` next to this binary (`cargo build --workspace --release --bins`).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use hsc_ipc::node::IpcNode;
use hsc_ipc::qos::link_qos;
use shared::clock::monotonic_ns;
use shared::delay_line::DelayProfile;
use shared::link::{OPERATOR_COMMAND_SERVICE, VEHICLE_STATE_SERVICE};
use shared::messages::{OperatorCommand, VehicleState};
use tests::netns::{self, Need, NsChild, TwoHosts};

use crate::cli::Settings;
use crate::procs::{find_bin, scratch_dir, ChildGuard};
use crate::project_link::unique_prefix;
use crate::stats::{Recorder, Summary};
use crate::table::{Baseline, Outcome, Row};

const GROUP: &str = "bridge";
const STREAM_PORT: u16 = 7447;
const DATAGRAM_PORT: u16 = 7448;
const RATE_HZ: f64 = 50.0;
const INJECTED_MS: f64 = 50.0;
/// SCHED_FIFO priority of the bridges and probes (`timing.sched_fifo_priority`): below the
/// stand-ins' [`crate::rt::FIFO_PRIORITY`], as the real bridge runs below the master's and
/// slave's 50 Hz loops.
const BRIDGE_FIFO_PRIORITY: u32 = 70;
/// The longest the slave stand-in sleeps on its wake-up before it checks the stop flag, ns.
const STOP_CHECK_NS: u64 = 50_000_000;

/// Where the rows run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Place {
    /// Both ends on 127.0.0.1.
    Loopback,
    /// One namespace per end, one veth pair.
    Namespaces,
}

impl Place {
    fn id(self) -> &'static str {
        match self {
            Place::Loopback => "loopback",
            Place::Namespaces => "netns",
        }
    }
    fn label(self) -> &'static str {
        match self {
            Place::Loopback => "loopback",
            Place::Namespaces => "two namespaces (veth)",
        }
    }
}

/// Certificates and configurations for one row.
struct Pki {
    dir: PathBuf,
    station: PathBuf,
    vehicle: PathBuf,
}

impl Drop for Pki {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn run_ok(cmd: &mut Command) -> anyhow::Result<()> {
    let out = cmd.output()?;
    if !out.status.success() {
        anyhow::bail!(
            "{:?} failed: {}",
            cmd.get_program(),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(())
}

fn pki(link: &Path, station_addr: &str, listen_ip: &str) -> anyhow::Result<Pki> {
    let dir = scratch_dir("bridge")?;
    let certs = dir.join("certs");
    let c = certs.to_string_lossy().into_owned();
    run_ok(Command::new(link).args(["certs", "ca", "--out", &c, "--days", "2"]))?;
    run_ok(Command::new(link).args([
        "certs",
        "device",
        "--ca-dir",
        &c,
        "--role",
        "station",
        "--device",
        "desk",
        "--san",
        station_addr,
        "--days",
        "2",
        "--out",
        &c,
    ]))?;
    run_ok(Command::new(link).args([
        "certs", "device", "--ca-dir", &c, "--role", "vehicle", "--device", "car", "--days", "2",
        "--out", &c,
    ]))?;
    let station = dir.join("station.toml");
    std::fs::write(
        &station,
        format!(
            "side = \"station\"\nlink = \"bench\"\n[zenoh]\nlisten = [\"quic/{listen_ip}:{STREAM_PORT}\", \"quic/{listen_ip}:{DATAGRAM_PORT}?rel=0\"]\n[tls]\nca = \"certs/ca.pem\"\ncert = \"certs/station.desk.pem\"\nkey = \"certs/station.desk.key\"\n[peer]\ncommon_names = [\"vehicle.car\"]\n[timing]\nsched_fifo_priority = {BRIDGE_FIFO_PRIORITY}\n"
        ),
    )?;
    let vehicle = dir.join("vehicle.toml");
    std::fs::write(
        &vehicle,
        format!(
            "side = \"vehicle\"\nlink = \"bench\"\n[zenoh]\nconnect = [\"quic/{station_addr}:{STREAM_PORT}\", \"quic/{station_addr}:{DATAGRAM_PORT}?rel=0\"]\n[tls]\nca = \"certs/ca.pem\"\ncert = \"certs/vehicle.car.pem\"\nkey = \"certs/vehicle.car.key\"\n[peer]\ncommon_names = [\"station.desk\"]\n[timing]\nsched_fifo_priority = {BRIDGE_FIFO_PRIORITY}\n"
        ),
    )?;
    Ok(Pki {
        dir,
        station,
        vehicle,
    })
}

/// A process on loopback or in a namespace, stopped on drop.
enum Proc {
    Host(ChildGuard),
    Ns(NsChild),
}

impl Proc {
    /// SIGTERM and wait (a bridge writes its summary at exit).
    fn stop(self) {
        match self {
            Proc::Host(g) => drop(g),
            Proc::Ns(mut c) => {
                let _ = c.stop(Duration::from_secs(10));
            }
        }
    }

    /// Waits for a successful exit (killed after `timeout`).
    fn wait(self, timeout: Duration, what: &str) -> anyhow::Result<()> {
        match self {
            Proc::Ns(mut c) => c.wait_success(timeout),
            Proc::Host(g) => {
                let st = g.wait_timeout(timeout)?;
                if !st.success() {
                    anyhow::bail!("{what} exited with {st}");
                }
                Ok(())
            }
        }
    }
}

fn spawn(ns: Option<&netns::Netns>, bin: &Path, args: &[&str], log: &Path) -> anyhow::Result<Proc> {
    let mut cmd = match ns {
        Some(ns) => ns.command(bin),
        None => Command::new(bin),
    };
    cmd.args(args);
    match ns {
        Some(_) => Ok(Proc::Ns(NsChild::spawn(
            cmd,
            &log.file_name().unwrap_or_default().to_string_lossy(),
            log.parent().unwrap_or(Path::new(".")),
        )?)),
        None => {
            cmd.stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(std::fs::File::create(log)?);
            Ok(Proc::Host(ChildGuard::spawn(cmd)?))
        }
    }
}

/// The bare Zenoh ping-pong: `probe echo` on the station side, `probe ping` on the vehicle side.
fn bare_zenoh(
    link: &Path,
    hosts: Option<&TwoHosts>,
    pki: &Pki,
    pings: u64,
) -> anyhow::Result<Summary> {
    let station_cfg = pki.station.to_string_lossy().into_owned();
    let vehicle_cfg = pki.vehicle.to_string_lossy().into_owned();
    let _echo = spawn(
        hosts.map(|h| &h.station),
        link,
        &["probe", "echo", "--config", &station_cfg],
        &pki.dir.join("echo.err"),
    )?;
    let json = pki.dir.join("ping.json");
    let json_s = json.to_string_lossy().into_owned();
    let count = pings.to_string();
    let ping = spawn(
        hosts.map(|h| &h.vehicle),
        link,
        &[
            "probe",
            "ping",
            "--config",
            &vehicle_cfg,
            "--count",
            &count,
            "--json",
            &json_s,
        ],
        &pki.dir.join("ping.err"),
    )?;
    let timeout = Duration::from_secs_f64(pings as f64 / RATE_HZ + 60.0);
    ping.wait(timeout, "hsc-link probe ping").map_err(|e| {
        anyhow::anyhow!(
            "{e}: {}",
            std::fs::read_to_string(pki.dir.join("ping.err")).unwrap_or_default()
        )
    })?;
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json)?)?;
    let r = &v["rtt"];
    let ns = |k: &str| r[k].as_u64().unwrap_or(0);
    Ok(Summary {
        count: ns("count"),
        p50_ns: ns("p50_ns"),
        p99_ns: ns("p99_ns"),
        p999_ns: ns("p99_ns"),
        max_ns: ns("max_ns"),
    })
}

/// Round trips and command ages through the bridge pair.
struct PairResult {
    /// Median time in each bridge from local stamp to Zenoh put and from arrival to local
    /// publication, station then vehicle (from their summaries), ns.
    inside_ns: [(u64, u64); 2],
    rtt: Option<Summary>,
    age_error: Option<Summary>,
    age_error_signed_ms: (f64, f64),
    lost: u64,
}

/// Starts both bridges, then a master stand-in (station prefix) sends 50 Hz commands and a slave
/// stand-in (vehicle prefix) echoes each as a state; round trip on this process's clock. Both
/// stand-ins sleep on their receive service's wake-up event (`hsc_ipc::wake`), which the
/// bridges' local senders notify, as the bridges' uplinks do on the stand-ins' sends.
#[allow(clippy::too_many_arguments)]
fn bridge_pair(
    link: &Path,
    hosts: Option<&TwoHosts>,
    pki: &Pki,
    pings: u64,
    vehicle_extra: &[&str],
    injected_ms: Option<f64>,
) -> anyhow::Result<PairResult> {
    let sp = unique_prefix("bridge_st");
    let vp = unique_prefix("bridge_ve");
    let station_cfg = pki.station.to_string_lossy().into_owned();
    let vehicle_cfg = pki.vehicle.to_string_lossy().into_owned();
    let station_json = pki.dir.join("station.json").to_string_lossy().into_owned();
    let vehicle_json = pki.dir.join("vehicle.json").to_string_lossy().into_owned();
    let station = spawn(
        hosts.map(|h| &h.station),
        link,
        &[
            "--config",
            &station_cfg,
            "--iox-prefix",
            &sp,
            "--summary-json",
            &station_json,
        ],
        &pki.dir.join("station.err"),
    )?;
    let mut vargs = vec![
        "--config",
        &vehicle_cfg,
        "--iox-prefix",
        &vp,
        "--summary-json",
        &vehicle_json,
    ];
    vargs.extend_from_slice(vehicle_extra);
    let vehicle = spawn(
        hosts.map(|h| &h.vehicle),
        link,
        &vargs,
        &pki.dir.join("vehicle.err"),
    )?;
    let stop = Arc::new(AtomicBool::new(false));
    let echo = {
        let (vp, stop) = (vp.clone(), stop.clone());
        std::thread::spawn(move || echo_slave(&vp, &stop, injected_ms))
    };
    let result = {
        let sp = sp.clone();
        std::thread::spawn(move || ping_master(&sp, pings))
            .join()
            .map_err(|_| anyhow::anyhow!("master thread panicked"))
            .and_then(|r| r)
    };
    stop.store(true, Ordering::SeqCst);
    let mut errors_ms = echo
        .join()
        .map_err(|_| anyhow::anyhow!("echo thread panicked"))??;
    let (rtt, lost) = result?;
    let mut abs = Recorder::new();
    for e in &errors_ms {
        abs.record_s(e.abs() * 1e-3);
    }
    errors_ms.sort_by(f64::total_cmp);
    let signed = if errors_ms.is_empty() {
        (0.0, 0.0)
    } else {
        (
            errors_ms[errors_ms.len() / 2],
            errors_ms[errors_ms.len() - 1],
        )
    };
    let age_error = abs.summary();
    // SIGTERM both bridges (their summaries are written at exit), then read the summaries.
    vehicle.stop();
    station.stop();
    let inside = |path: &str| -> (u64, u64) {
        let v: serde_json::Value = std::fs::read_to_string(path)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or_default();
        (
            v["uplink_latency"]["p50_ns"].as_u64().unwrap_or(0),
            v["downlink_latency"]["p50_ns"].as_u64().unwrap_or(0),
        )
    };
    Ok(PairResult {
        inside_ns: [inside(&station_json), inside(&vehicle_json)],
        rtt,
        age_error,
        age_error_signed_ms: signed,
        lost,
    })
}

/// The slave stand-in: every command back as a state with `applied_command_seq` = its seq;
/// returns the command-age errors (age - injected, ms) when `injected_ms` is given.
fn echo_slave(
    prefix: &str,
    stop: &AtomicBool,
    injected_ms: Option<f64>,
) -> anyhow::Result<Vec<f64>> {
    let _rt = crate::rt::enter_realtime();
    let c = shared::config::Config::default();
    let node = IpcNode::new(prefix, "bench_slave")?;
    let cmd_qos = link_qos(&c.link, c.rates.master_hz);
    let mut rx = node.receiver::<OperatorCommand>(
        OPERATOR_COMMAND_SERVICE,
        &cmd_qos,
        DelayProfile::default(),
        0,
    )?;
    let wake = node.wake_listener(OPERATOR_COMMAND_SERVICE, &cmd_qos)?;
    let mut tx =
        node.sender::<VehicleState>(VEHICLE_STATE_SERVICE, &link_qos(&c.link, c.rates.slave_hz))?;
    let mut errors = Vec::new();
    let mut seq = 0;
    while !stop.load(Ordering::Relaxed) {
        rx.pump()?;
        while let Some(r) = rx.pop_due(u64::MAX) {
            let cmd = *r.item.payload();
            let now = monotonic_ns();
            if let Some(inj) = injected_ms {
                let age_ms = (now as i64 - cmd.stamp_ns as i64) as f64 * 1e-6;
                errors.push(age_ms - inj);
            }
            tx.send(VehicleState {
                seq,
                stamp_ns: now,
                applied_command_seq: cmd.seq,
                ..Default::default()
            })?;
            seq += 1;
        }
        // Until the station bridge publishes the next command (50 ms bounds the stop).
        wake.wait_ns(STOP_CHECK_NS)?;
    }
    Ok(errors)
}

/// The master stand-in: waits for the link (first echo), settles 2 s, then sends `pings`
/// commands at 50 Hz and matches the echoed states by sequence number (round trips may be longer
/// than the period).
fn ping_master(prefix: &str, pings: u64) -> anyhow::Result<(Option<Summary>, u64)> {
    let _rt = crate::rt::enter_realtime();
    let c = shared::config::Config::default();
    let node = IpcNode::new(prefix, "bench_master")?;
    let mut tx = node.sender::<OperatorCommand>(
        OPERATOR_COMMAND_SERVICE,
        &link_qos(&c.link, c.rates.master_hz),
    )?;
    let state_qos = link_qos(&c.link, c.rates.slave_hz);
    let mut rx = node.receiver::<VehicleState>(
        VEHICLE_STATE_SERVICE,
        &state_qos,
        DelayProfile::default(),
        0,
    )?;
    let wake = node.wake_listener(VEHICLE_STATE_SERVICE, &state_qos)?;
    let period = (1e9 / RATE_HZ) as u64;
    const RING: usize = 1 << 14;
    let mut sent_at = vec![0u64; RING];
    let mut seq = 0u64;
    let send = |tx: &mut hsc_ipc::node::LinkSender<OperatorCommand>,
                sent_at: &mut [u64],
                seq: &mut u64| {
        let now = monotonic_ns();
        sent_at[(*seq as usize) % RING] = now;
        let r = tx.send(OperatorCommand {
            seq: *seq,
            stamp_ns: now,
            ..Default::default()
        });
        *seq += 1;
        r
    };
    // Replies (seq, arrival) until `until`, woken by each state the vehicle bridge publishes.
    let poll = |rx: &mut hsc_ipc::node::LinkReceiver<VehicleState>,
                until: u64,
                out: &mut Vec<(u64, u64)>|
     -> anyhow::Result<()> {
        loop {
            rx.pump()?;
            while let Some(r) = rx.pop_due(u64::MAX) {
                out.push((r.item.payload().applied_command_seq, monotonic_ns()));
            }
            let now = monotonic_ns();
            if now >= until {
                return Ok(());
            }
            wake.wait_ns(until - now)?;
        }
    };
    let mut replies = Vec::new();
    let t0 = monotonic_ns();
    while replies.is_empty() {
        send(&mut tx, &mut sent_at, &mut seq)?;
        poll(&mut rx, monotonic_ns() + period, &mut replies)?;
        if monotonic_ns() - t0 > 30_000_000_000 {
            anyhow::bail!("no echo through the bridge pair within 30 s");
        }
    }
    let settle_end = monotonic_ns() + 2_000_000_000;
    while monotonic_ns() < settle_end {
        send(&mut tx, &mut sent_at, &mut seq)?;
        poll(&mut rx, monotonic_ns() + period, &mut replies)?;
    }
    replies.clear();
    let first = seq;
    let start = monotonic_ns();
    for k in 0..pings {
        send(&mut tx, &mut sent_at, &mut seq)?;
        poll(&mut rx, start + (k + 1) * period, &mut replies)?;
    }
    poll(&mut rx, monotonic_ns() + 1_000_000_000, &mut replies)?;
    let mut rec = Recorder::new();
    let mut got = 0u64;
    for (s, at) in replies {
        if s >= first && s < first + pings {
            rec.record_ns(at - sent_at[(s as usize) % RING]);
            got += 1;
        }
    }
    Ok((rec.summary(), pings.saturating_sub(got)))
}

fn failed(id: &str, name: &str, e: impl std::fmt::Display) -> Row {
    Row::with_outcome(id, GROUP, name, Outcome::Failed(e.to_string()))
}

fn place_rows(place: Place, link: &Path, pings: u64, progress: &mut dyn FnMut(&str)) -> Vec<Row> {
    let zid = format!("bridge.zenoh.{}", place.id());
    let pid = format!("bridge.pair.{}", place.id());
    let zname = format!("bare zenoh ping-pong 104 B, 50 Hz, {}", place.label());
    let pname = format!(
        "bridge pair master->slave->master, 50 Hz, {}",
        place.label()
    );
    let hosts = match place {
        Place::Loopback => None,
        Place::Namespaces => {
            if let Some(why) = netns::missing(Need::Namespaces) {
                return vec![
                    Row::with_outcome(&zid, GROUP, zname, Outcome::Unavailable(why.clone())),
                    Row::with_outcome(&pid, GROUP, pname, Outcome::Unavailable(why)),
                ];
            }
            match TwoHosts::direct("bench") {
                Ok(h) => Some(h),
                Err(e) => return vec![failed(&zid, &zname, &e), failed(&pid, &pname, e)],
            }
        }
    };
    let (addr, listen) = match place {
        Place::Loopback => ("127.0.0.1", "127.0.0.1"),
        Place::Namespaces => (netns::DIRECT_STATION_IP, "0.0.0.0"),
    };
    let pki = match pki(link, addr, listen) {
        Ok(p) => p,
        Err(e) => return vec![failed(&zid, &zname, &e), failed(&pid, &pname, e)],
    };
    let mut rows = Vec::new();
    progress(&zid);
    rows.push(
        match bare_zenoh(link, hosts.as_ref(), &pki, pings) {
            Ok(s) => Row::measured(&zid, GROUP, &zname, s),
            Err(e) => failed(&zid, &zname, e),
        }
        .as_baseline()
        .note(format!("hsc-link probe: QUIC stream + datagram links, mTLS, ACL, best effort/Drop/RealTime/express; echo from the callback; SCHED_FIFO {BRIDGE_FIFO_PRIORITY}")),
    );
    progress(&pid);
    rows.push(
        match bridge_pair(link, hosts.as_ref(), &pki, pings, &[], None) {
            Ok(r) => match r.rtt {
                Some(s) => Row::measured(&pid, GROUP, &pname, s).note(format!(
                    "iceoryx2 -> hsc-link -> zenoh -> hsc-link -> iceoryx2 and back; {} lost; inside the bridges p50: local stamp -> put {} / {}, arrival -> local publish {} / {} (station / vehicle); bridges and stand-ins wake on each local send (iceoryx2 event); bridges SCHED_FIFO {BRIDGE_FIFO_PRIORITY}, stand-ins {}",
                    r.lost,
                    crate::stats::format_ns(r.inside_ns[0].0),
                    crate::stats::format_ns(r.inside_ns[1].0),
                    crate::stats::format_ns(r.inside_ns[0].1),
                    crate::stats::format_ns(r.inside_ns[1].1),
                    crate::rt::FIFO_PRIORITY,
                )),
                None => failed(&pid, &pname, "no round trip completed"),
            },
            Err(e) => failed(&pid, &pname, e),
        }
        .vs(&zid),
    );
    rows
}

fn age_row(link: &Path, relay: Option<PathBuf>, pings: u64, progress: &mut dyn FnMut(&str)) -> Row {
    let id = "bridge.age.netns50";
    let name =
        "command-age error |measured - injected|, 50 ms each way, vehicle clock +5 s/100 ppm";
    progress(id);
    if let Some(why) = netns::missing(Need::Namespaces) {
        return Row::with_outcome(id, GROUP, name, Outcome::Unavailable(why));
    }
    let Some(relay) = relay else {
        return Row::not_built(
            id,
            GROUP,
            name,
            "delay-relay (cargo build --workspace --release --bins)",
        );
    };
    let run = || -> anyhow::Result<(PairResult, Vec<netns::RelayPacket>)> {
        let hosts = TwoHosts::relayed("benchage")?;
        let pki = pki(link, netns::RELAY_IP, "0.0.0.0")?;
        let log = pki.dir.join("relay.csv");
        let _relay = hosts.spawn_relay(
            &relay,
            &[STREAM_PORT, DATAGRAM_PORT],
            netns::RelayDelays::new(INJECTED_MS, INJECTED_MS, 0.0),
            &log,
        )?;
        let origin = monotonic_ns().to_string();
        let r = bridge_pair(
            link,
            Some(&hosts),
            &pki,
            pings,
            &[
                "--test-clock-offset-ns",
                "5000000000",
                "--test-clock-drift-ppm",
                "100",
                "--test-clock-origin-ns",
                &origin,
            ],
            Some(INJECTED_MS),
        )?;
        Ok((r, netns::read_relay_log(&log)?))
    };
    match run() {
        Ok((r, packets)) => {
            let mut relay_rec = Recorder::new();
            for p in packets.iter().filter(|p| !p.to_station) {
                relay_rec.record_ns(p.delay_ns);
            }
            let relay_note = relay_rec.summary().map_or(String::new(), |s| {
                format!(
                    "; the relay applied p50 {:.2} ms, max {:.2} ms to the vehicle",
                    s.p50_ns as f64 * 1e-6,
                    s.max_ns as f64 * 1e-6
                )
            });
            match r.age_error {
                Some(s) => Row::measured(id, GROUP, name, s)
                    .baseline(Baseline::None)
                    .note(format!(
                        "error p50 {:.2} ms, max {:.2} ms (includes the station bridge's local wake-up and both iceoryx2 hops){relay_note}; rtt p50 {}",
                        r.age_error_signed_ms.0,
                        r.age_error_signed_ms.1,
                        r.rtt.map_or("-".into(), |s| crate::stats::format_ns(s.p50_ns)),
                    )),
                None => failed(id, name, "no command crossed"),
            }
        }
        Err(e) => failed(id, name, e),
    }
}

/// Runs the group and returns its rows.
pub fn run(settings: &Settings, progress: &mut dyn FnMut(&str)) -> Vec<Row> {
    // --quick: 1000 round trips, so that a p99 is the 10th-largest sample rather than one outlier.
    let pings = if settings.quick { 1_000 } else { 1_500 };
    let Some(link) = find_bin(&settings.bin_dir, "hsc-link") else {
        return [
            "bridge.zenoh.loopback",
            "bridge.pair.loopback",
            "bridge.zenoh.netns",
            "bridge.pair.netns",
            "bridge.age.netns50",
        ]
        .iter()
        .map(|id| {
            Row::not_built(
                id,
                GROUP,
                *id,
                "hsc-link (cargo build --workspace --release --bins)",
            )
        })
        .collect();
    };
    let relay = find_bin(&settings.bin_dir, "delay-relay");
    let mut rows = place_rows(Place::Loopback, &link, pings, progress);
    rows.extend(place_rows(Place::Namespaces, &link, pings, progress));
    rows.push(age_row(&link, relay, pings, progress));
    rows
}
