//! The two-host deployment on one machine: network namespaces joined by veth pairs, the
//! `delay-relay` for delay and jitter, nftables for loss and cuts, a real `hsc-link` in each
//! "host", and iceoryx2 probes in this process playing master (station prefix) and slave
//! (vehicle prefix; namespaces share /dev/shm, each side has its own prefix).
//!
//! Needs root, iproute2 and nftables; skipped with a message otherwise (CI installs them and
//! requires these tests to run). The namespaces share one CLOCK_MONOTONIC, so the vehicle's
//! bridge runs a synthetic clock (+5 s, 100 ppm) where the offset matters.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use hsc_ipc::node::{IpcNode, LinkReceiver, LinkSender};
use hsc_ipc::qos::link_qos;
use shared::delay_line::DelayProfile;
use shared::link::{OPERATOR_COMMAND_SERVICE, VEHICLE_STATE_SERVICE};
use shared::messages::{OperatorCommand, VehicleState};
use tests::netns::{
    read_relay_log, require, Need, NsChild, RelayDelays, TwoHosts, DIRECT_STATION_IP, RELAY_IP,
};
use tests::{bin_path, remove_iox_files, unique_prefix};

const STREAM_PORT: u16 = 7447;
const DATAGRAM_PORT: u16 = 7448;

fn mono_ns() -> u64 {
    shared::clock::monotonic_ns()
}

/// Certificates and both configurations in a temporary directory.
struct Setup {
    dir: tempfile::TempDir,
    station_cfg: PathBuf,
    vehicle_cfg: PathBuf,
    sp: String,
    vp: String,
}

fn hsc_link(args: &[&str]) {
    let out = Command::new(bin_path("hsc-link").unwrap())
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "hsc-link {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

impl Setup {
    fn new(tag: &str, station_addr: &str) -> Self {
        let dir = tempfile::tempdir().unwrap();
        let certs = dir.path().join("certs");
        let c = certs.to_str().unwrap();
        hsc_link(&["certs", "ca", "--out", c, "--days", "2"]);
        hsc_link(&[
            "certs",
            "device",
            "--ca-dir",
            c,
            "--role",
            "station",
            "--device",
            "desk",
            "--san",
            RELAY_IP,
            "--san",
            DIRECT_STATION_IP,
            "--days",
            "2",
            "--out",
            c,
        ]);
        hsc_link(&[
            "certs", "device", "--ca-dir", c, "--role", "vehicle", "--device", "car", "--days",
            "2", "--out", c,
        ]);
        let station_cfg = dir.path().join("station.toml");
        std::fs::write(
            &station_cfg,
            format!(
                "side = \"station\"\nlink = \"t\"\n[zenoh]\nlisten = [\"quic/0.0.0.0:{STREAM_PORT}\", \"quic/0.0.0.0:{DATAGRAM_PORT}?rel=0\"]\n[tls]\nca = \"certs/ca.pem\"\ncert = \"certs/station.desk.pem\"\nkey = \"certs/station.desk.key\"\n[peer]\ncommon_names = [\"vehicle.car\"]\n"
            ),
        )
        .unwrap();
        let vehicle_cfg = dir.path().join("vehicle.toml");
        std::fs::write(
            &vehicle_cfg,
            format!(
                "side = \"vehicle\"\nlink = \"t\"\n[zenoh]\nconnect = [\"quic/{station_addr}:{STREAM_PORT}\", \"quic/{station_addr}:{DATAGRAM_PORT}?rel=0\"]\n[tls]\nca = \"certs/ca.pem\"\ncert = \"certs/vehicle.car.pem\"\nkey = \"certs/vehicle.car.key\"\n[peer]\ncommon_names = [\"station.desk\"]\n"
            ),
        )
        .unwrap();
        Self {
            dir,
            station_cfg,
            vehicle_cfg,
            sp: unique_prefix(&format!("{tag}_st")),
            vp: unique_prefix(&format!("{tag}_ve")),
        }
    }

    fn path(&self, f: &str) -> PathBuf {
        self.dir.path().join(f)
    }

    fn bridge(&self, hosts: &TwoHosts, side: &str, extra: &[&str]) -> NsChild {
        let (ns, cfg, prefix) = match side {
            "station" => (&hosts.station, &self.station_cfg, &self.sp),
            _ => (&hosts.vehicle, &self.vehicle_cfg, &self.vp),
        };
        let mut c = ns.command(&bin_path("hsc-link").unwrap());
        c.arg("--config")
            .arg(cfg)
            .args(["--iox-prefix", prefix])
            .arg("--summary-json")
            .arg(self.path(&format!("{side}.json")))
            .args(extra);
        NsChild::spawn(c, side, self.dir.path()).unwrap()
    }

    fn summary(&self, side: &str) -> serde_json::Value {
        let text = std::fs::read_to_string(self.path(&format!("{side}.json"))).unwrap();
        serde_json::from_str(&text).unwrap()
    }
}

impl Drop for Setup {
    fn drop(&mut self) {
        remove_iox_files(&self.sp);
        remove_iox_files(&self.vp);
    }
}

/// Master and slave stand-ins: commands out on the station prefix, states out on the vehicle
/// prefix, both read back on the other side with the time they arrived.
struct Probes {
    _nodes: (IpcNode, IpcNode),
    cmd_tx: LinkSender<OperatorCommand>,
    cmd_rx: LinkReceiver<OperatorCommand>,
    state_tx: LinkSender<VehicleState>,
    state_rx: LinkReceiver<VehicleState>,
    seq: u64,
}

/// (sent or stamped ns, arrival ns) of each message that crossed.
type Arrivals = Vec<(u64, u64)>;

impl Probes {
    fn new(sp: &str, vp: &str) -> Self {
        let c = shared::config::Config::default();
        let qm = link_qos(&c.link, c.rates.master_hz);
        let qs = link_qos(&c.link, c.rates.slave_hz);
        let m = IpcNode::new(sp, "test_master").unwrap();
        let s = IpcNode::new(vp, "test_slave").unwrap();
        Self {
            cmd_tx: m.sender(OPERATOR_COMMAND_SERVICE, &qm).unwrap(),
            state_rx: m
                .receiver(VEHICLE_STATE_SERVICE, &qs, DelayProfile::default(), 0)
                .unwrap(),
            state_tx: s.sender(VEHICLE_STATE_SERVICE, &qs).unwrap(),
            cmd_rx: s
                .receiver(OPERATOR_COMMAND_SERVICE, &qm, DelayProfile::default(), 0)
                .unwrap(),
            _nodes: (m, s),
            seq: 0,
        }
    }

    /// 50 Hz both ways for `dur`; `each` is called once per cycle with the elapsed time.
    fn run(&mut self, dur: Duration, mut each: impl FnMut(Duration)) -> (Arrivals, Arrivals) {
        let t0 = Instant::now();
        let (mut cmds, mut states) = (Vec::new(), Vec::new());
        let mut next = mono_ns();
        while t0.elapsed() < dur {
            let now = mono_ns();
            self.cmd_tx
                .send(OperatorCommand {
                    seq: self.seq,
                    stamp_ns: now,
                    ..Default::default()
                })
                .unwrap();
            self.state_tx
                .send(VehicleState {
                    seq: self.seq,
                    stamp_ns: now,
                    ..Default::default()
                })
                .unwrap();
            self.seq += 1;
            next += 20_000_000;
            while mono_ns() < next {
                self.cmd_rx.pump().unwrap();
                while let Some(r) = self.cmd_rx.pop_due(u64::MAX) {
                    cmds.push((r.item.payload().stamp_ns, mono_ns()));
                }
                self.state_rx.pump().unwrap();
                while let Some(r) = self.state_rx.pop_due(u64::MAX) {
                    states.push((r.item.payload().stamp_ns, mono_ns()));
                }
                std::thread::sleep(Duration::from_micros(300));
            }
            each(t0.elapsed());
        }
        (cmds, states)
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    assert!(!v.is_empty(), "no samples");
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn ages_ms(a: &Arrivals, after_ns: u64) -> Vec<f64> {
    a.iter()
        .filter(|(_, at)| *at > after_ns)
        .map(|(stamp, at)| (*at as i64 - *stamp as i64) as f64 * 1e-6)
        .collect()
}

/// Median delay the relay applied, ms, per direction (to the station, to the vehicle).
fn relay_medians_ms(log: &Path) -> (f64, f64) {
    let p = read_relay_log(log).unwrap();
    let pick = |to_station: bool| {
        median(
            p.iter()
                .filter(|x| x.to_station == to_station)
                .map(|x| x.delay_ns as f64 * 1e-6)
                .collect(),
        )
    };
    (pick(true), pick(false))
}

/// What a relayed run produced.
struct RelayedRun {
    setup: Setup,
    cmds: Arrivals,
    states: Arrivals,
    /// Median delay the relay applied toward the station, ms.
    to_station_ms: f64,
    /// ... toward the vehicle, ms.
    to_vehicle_ms: f64,
    /// Arrivals after this time are past the start-up, ns.
    settled_ns: u64,
}

fn relayed_run(
    tag: &str,
    to_station_ms: f64,
    to_vehicle_ms: f64,
    jitter_ms: f64,
    vehicle_clock: &[&str],
) -> Option<RelayedRun> {
    if !require(Need::NamespacesAndNft, tag) {
        return None;
    }
    let hosts = TwoHosts::relayed(tag).unwrap();
    let s = Setup::new(tag, RELAY_IP);
    let log = s.path("relay.csv");
    let _relay = hosts
        .spawn_relay(
            &bin_path("delay-relay").unwrap(),
            &[STREAM_PORT, DATAGRAM_PORT],
            RelayDelays {
                seed: 7,
                ..RelayDelays::new(to_station_ms, to_vehicle_ms, jitter_ms)
            },
            &log,
        )
        .unwrap();
    let mut station = s.bridge(&hosts, "station", &[]);
    let mut vehicle = s.bridge(&hosts, "vehicle", vehicle_clock);
    let mut p = Probes::new(&s.sp, &s.vp);
    let t_start = mono_ns();
    let (cmds, states) = p.run(Duration::from_secs(14), |_| {});
    vehicle.stop(Duration::from_secs(20)).unwrap();
    station.stop(Duration::from_secs(20)).unwrap();
    let settled = t_start + 6_000_000_000;
    assert!(
        ages_ms(&cmds, settled).len() > 300,
        "commands crossed: {}; vehicle: {}",
        cmds.len(),
        vehicle.stderr()
    );
    let (to_station_ms, to_vehicle_ms) = relay_medians_ms(&log);
    Some(RelayedRun {
        setup: s,
        cmds,
        states,
        to_station_ms,
        to_vehicle_ms,
        settled_ns: settled,
    })
}

#[test]
fn command_ages_match_the_relay_delay_with_a_skewed_peer_clock() {
    let origin = mono_ns().to_string();
    let Some(RelayedRun {
        setup: s,
        cmds,
        states,
        to_station_ms: to_station,
        to_vehicle_ms: to_vehicle,
        settled_ns: settled,
    }) = relayed_run(
        "skew",
        50.0,
        50.0,
        2.0,
        &[
            "--test-clock-offset-ns",
            "5000000000",
            "--test-clock-drift-ppm",
            "100",
            "--test-clock-origin-ns",
            &origin,
        ],
    )
    else {
        return;
    };
    let cmd_age = median(ages_ms(&cmds, settled));
    let state_age = median(ages_ms(&states, settled));
    eprintln!(
        "relay median {to_vehicle:.2} ms to the vehicle, {to_station:.2} ms to the station; command age p50 {cmd_age:.2} ms, state age p50 {state_age:.2} ms"
    );
    // The ages include the local polling hops (< 1 ms each) on top of the network delay.
    assert!(
        (cmd_age - to_vehicle).abs() < 5.0,
        "command age {cmd_age} ms vs relay {to_vehicle} ms"
    );
    assert!(
        (state_age - to_station).abs() < 5.0,
        "state age {state_age} ms vs relay {to_station} ms"
    );
    // Every restamped command is at least as old as the network made it (errs older).
    let youngest = ages_ms(&cmds, settled).into_iter().fold(f64::MAX, f64::min);
    assert!(
        youngest > to_vehicle - 5.0,
        "youngest command {youngest} ms"
    );
    // The station's estimate of the vehicle clock: +5 s plus 100 ppm since the origin.
    let ss = s.summary("station");
    let est = ss["last_offset_ns"].as_f64().unwrap();
    let origin: f64 = origin.parse().unwrap();
    // The estimate was taken at the station's exit, moments ago (100 ppm: 0.1 ms per second).
    let truth = 5e9 + 100e-6 * (mono_ns() as f64 - origin);
    let err = (est - truth).abs();
    eprintln!("offset estimate {est:.0} ns, true {truth:.0} ns, error {err:.0} ns");
    assert!(err < 1e6, "offset estimate {est} ns, true {truth} ns: {ss}");
}

#[test]
fn asymmetric_delay_biases_the_offset_by_half_the_difference() {
    let Some(RelayedRun {
        setup: s,
        to_station_ms: to_station,
        to_vehicle_ms: to_vehicle,
        ..
    }) = relayed_run("asym", 70.0, 30.0, 0.0, &[])
    else {
        return;
    };
    // The station estimates vehicle - station = true 0 + (to_vehicle - to_station) / 2.
    let expected = (to_vehicle - to_station) / 2.0 * 1e6;
    let ss = s.summary("station");
    let est = ss["last_offset_ns"].as_f64().unwrap();
    eprintln!(
        "offset estimate {:.3} ms, expected bias {:.3} ms",
        est * 1e-6,
        expected * 1e-6
    );
    assert!(
        (est - expected).abs() < 1e6,
        "offset {est} ns vs bias {expected} ns: {ss}"
    );
    let vs = s.summary("vehicle");
    let est_v = vs["last_offset_ns"].as_f64().unwrap();
    assert!(
        (est_v + expected).abs() < 1e6,
        "vehicle's estimate {est_v} ns: {vs}"
    );
}

#[test]
fn a_link_cut_stops_forwarding_and_the_link_recovers_by_itself() {
    if !require(Need::NamespacesAndNft, "cut") {
        return;
    }
    let hosts = TwoHosts::direct("cut").unwrap();
    let s = Setup::new("cut", DIRECT_STATION_IP);
    let mut station = s.bridge(&hosts, "station", &[]);
    let mut vehicle = s.bridge(&hosts, "vehicle", &[]);
    let mut p = Probes::new(&s.sp, &s.vp);
    let (before, _) = p.run(Duration::from_secs(6), |_| {});
    assert!(
        before.len() > 150,
        "no flow before the cut: {}",
        vehicle.stderr()
    );
    hosts.cut().unwrap();
    let cut_at = mono_ns();
    let (during, _) = p.run(Duration::from_secs(4), |_| {});
    hosts.restore().unwrap();
    let restored_at = mono_ns();
    let (after, after_states) = p.run(Duration::from_secs(10), |_| {});
    vehicle.stop(Duration::from_secs(20)).unwrap();
    station.stop(Duration::from_secs(20)).unwrap();
    // Packets in flight at the cut may still arrive for a few ms; nothing after that.
    assert!(
        during.iter().all(|(_, at)| *at < cut_at + 100_000_000),
        "commands crossed a cut link"
    );
    let first_back = after
        .first()
        .map(|(_, at)| (*at - restored_at) as f64 * 1e-9);
    eprintln!("forwarding resumed {first_back:?} s after the link came back");
    assert!(
        first_back.is_some_and(|t| t < 6.0),
        "no recovery: {}",
        vehicle.stderr()
    );
    assert!(
        after.len() > 150 && after_states.len() > 150,
        "{} / {}",
        after.len(),
        after_states.len()
    );
    for side in ["station", "vehicle"] {
        let j = s.summary(side);
        assert!(j["peer_lost"].as_u64().unwrap() >= 1, "{side}: {j}");
        assert!(j["peer_returned"].as_u64().unwrap() >= 1, "{side}: {j}");
    }
}

#[test]
fn two_percent_loss_with_50_ms_each_way_keeps_the_link_up() {
    if !require(Need::NamespacesAndNft, "loss") {
        return;
    }
    let mut hosts = TwoHosts::relayed("loss").unwrap();
    hosts.set_loss_percent(2).unwrap();
    let s = Setup::new("loss", RELAY_IP);
    let log = s.path("relay.csv");
    let _relay = hosts
        .spawn_relay(
            &bin_path("delay-relay").unwrap(),
            &[STREAM_PORT, DATAGRAM_PORT],
            RelayDelays {
                seed: 3,
                ..RelayDelays::new(50.0, 50.0, 0.0)
            },
            &log,
        )
        .unwrap();
    let mut station = s.bridge(&hosts, "station", &[]);
    let mut vehicle = s.bridge(&hosts, "vehicle", &[]);
    let mut p = Probes::new(&s.sp, &s.vp);
    let t0 = mono_ns();
    let (cmds, states) = p.run(Duration::from_secs(15), |_| {});
    vehicle.stop(Duration::from_secs(20)).unwrap();
    station.stop(Duration::from_secs(20)).unwrap();
    let settled = t0 + 5_000_000_000;
    let crossed = ages_ms(&cmds, settled).len();
    // 10 s at 50 Hz after settling, 2 % dropped on the way.
    assert!(crossed > 450, "{crossed} commands crossed");
    let age = median(ages_ms(&cmds, settled));
    let (_, to_vehicle) = relay_medians_ms(&log);
    assert!(
        (age - to_vehicle).abs() < 5.0,
        "age {age} vs relay {to_vehicle}"
    );
    assert!(ages_ms(&states, settled).len() > 450);
    let vs = s.summary("vehicle");
    let lost = vs["downlink"]["frames_lost"].as_f64().unwrap();
    let rx = vs["downlink"]["frames_received"].as_f64().unwrap();
    let loss = lost / (lost + rx);
    assert!((0.003..0.08).contains(&loss), "measured loss {loss}: {vs}");
}

/// Paper case 1 as real processes across the link: joystick-emu (closed-loop scripted operator)
/// and master on the station prefix, slave on the vehicle prefix, one bridge per namespace,
/// 50 ms each way and 2 % loss. No `--delay-ms` anywhere: the delay is the relay's, and the
/// slave's measured command age must match what the relay logged.
#[test]
fn demo_case_1_reaches_the_goal_across_the_link() {
    use std::io::BufRead;
    if !require(Need::NamespacesAndNft, "e2e") {
        return;
    }
    let mut hosts = TwoHosts::relayed("e2e").unwrap();
    hosts.set_loss_percent(2).unwrap();
    let s = Setup::new("e2e", RELAY_IP);
    let log = s.path("relay.csv");
    let _relay = hosts
        .spawn_relay(
            &bin_path("delay-relay").unwrap(),
            &[STREAM_PORT, DATAGRAM_PORT],
            RelayDelays {
                seed: 11,
                ..RelayDelays::new(50.0, 50.0, 0.0)
            },
            &log,
        )
        .unwrap();
    let mut station = s.bridge(&hosts, "station", &[]);
    let mut vehicle = s.bridge(&hosts, "vehicle", &[]);
    let scenario = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/paper.toml");
    let scenario = scenario.to_str().unwrap();
    let duration = 22.0;
    let rec = s.path("recording.mcap");
    let mut slave = tests::Proc::spawn(
        "slave",
        "slave",
        s.dir.path(),
        &[
            "--scenario",
            scenario,
            "--case",
            "1",
            "--session",
            "--record",
            rec.to_str().unwrap(),
            "--seed",
            "4",
            "--iox-prefix",
            &s.vp,
            "--duration-s",
            &format!("{}", duration + 2.0),
            "--summary-json",
            s.path("slave.json").to_str().unwrap(),
        ]
        .map(String::from),
    )
    .unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let mut emu = Command::new(bin_path("joystick-emu").unwrap())
        .args([
            "--operator-case",
            "1",
            "--scenario",
            scenario,
            "--iox-prefix",
            &s.sp,
            "--seed",
            "4",
            "--duration-s",
            &format!("{}", duration + 1.0),
            "--summary-json",
            s.path("emu.json").to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::fs::File::create(s.path("emu.err")).unwrap())
        .spawn()
        .unwrap();
    let mut pty = String::new();
    std::io::BufReader::new(emu.stdout.take().unwrap())
        .read_line(&mut pty)
        .unwrap();
    let mut master = tests::Proc::spawn(
        "master",
        "master",
        s.dir.path(),
        &[
            "--joystick".to_string(),
            format!("serial:{}", pty.trim()),
            "--seed".into(),
            "4".into(),
            "--iox-prefix".into(),
            s.sp.clone(),
            "--duration-s".into(),
            format!("{duration}"),
            "--summary-json".into(),
            s.path("master.json").display().to_string(),
        ],
    )
    .unwrap();
    master.wait_success(Duration::from_secs(90)).unwrap();
    slave.wait_success(Duration::from_secs(90)).unwrap();
    let _ = emu.wait();
    vehicle.stop(Duration::from_secs(20)).unwrap();
    station.stop(Duration::from_secs(20)).unwrap();
    let out = Command::new(bin_path("slave").unwrap())
        .arg("report")
        .arg(&rec)
        .arg("--out")
        .arg(s.path("report"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary = tests::read_json(&s.path("report/summary.json")).unwrap();
    assert_eq!(
        summary["reached_goal"],
        serde_json::Value::Bool(true),
        "{summary:#}"
    );
    assert_eq!(summary["collisions"], serde_json::json!(0), "{summary:#}");
    let slave_json = tests::read_json(&s.path("slave.json")).unwrap();
    let age = tests::num(&slave_json, "/command_age_ms/p50").unwrap();
    let (_, to_vehicle) = relay_medians_ms(&log);
    eprintln!("slave command age p50 {age:.2} ms, relay to the vehicle {to_vehicle:.2} ms");
    assert!(
        (age - to_vehicle).abs() < 5.0,
        "measured {age} ms vs relay {to_vehicle} ms"
    );
}

/// The safety path across hosts, with the real master and slave: a link cut makes the slave
/// brake on stale commands and the master raise its stale-state fault; a `kill -9` of the
/// vehicle's bridge and a restart do the same; both times the link returns and both processes
/// resume without a restart of their own.
#[test]
fn a_link_cut_and_a_bridge_crash_brake_the_vehicle_and_both_sides_resume() {
    if !require(Need::NamespacesAndNft, "safety") {
        return;
    }
    let hosts = TwoHosts::direct("safety").unwrap();
    let s = Setup::new("safety", DIRECT_STATION_IP);
    let mut station = s.bridge(&hosts, "station", &[]);
    let mut vehicle = s.bridge(&hosts, "vehicle", &[]);
    let mut slave = tests::Proc::spawn(
        "slave",
        "slave",
        s.dir.path(),
        &[
            "--iox-prefix",
            &s.vp,
            "--duration-s",
            "24",
            "--summary-json",
            s.path("slave.json").to_str().unwrap(),
        ]
        .map(String::from),
    )
    .unwrap();
    tests::StateProbe::wait_until_slave_runs(&s.vp, Duration::from_secs(15)).unwrap();
    let mut master = tests::Proc::spawn(
        "master",
        "master",
        s.dir.path(),
        &[
            "--iox-prefix",
            &s.sp,
            "--duration-s",
            "20",
            "--joystick",
            "scripted:constant:10,0",
            "--summary-json",
            s.path("master.json").to_str().unwrap(),
        ]
        .map(String::from),
    )
    .unwrap();
    std::thread::sleep(Duration::from_secs(5));
    hosts.cut().unwrap();
    std::thread::sleep(Duration::from_secs(3));
    hosts.restore().unwrap();
    std::thread::sleep(Duration::from_secs(4));
    vehicle.kill9().unwrap();
    std::thread::sleep(Duration::from_secs(2));
    let mut vehicle = s.bridge(&hosts, "vehicle", &[]);
    master.wait_success(Duration::from_secs(60)).unwrap();
    slave.wait_success(Duration::from_secs(60)).unwrap();
    vehicle.stop(Duration::from_secs(20)).unwrap();
    station.stop(Duration::from_secs(20)).unwrap();
    let m = tests::read_json(&s.path("master.json")).unwrap();
    let sl = tests::read_json(&s.path("slave.json")).unwrap();
    eprintln!(
        "slave: stops {} received {} distance {} m; master: faults {} stale cycles {}",
        sl["stops_for_stale_link"],
        sl["commands_received"],
        sl["distance_m"],
        m["faults"],
        m["stale_cycles"]
    );
    // The cut and the crash each made the commands stale (the master's exit adds one more).
    assert!(
        tests::num(&sl, "/stops_for_stale_link").unwrap() >= 2.0,
        "{sl}"
    );
    assert!(tests::num(&m, "/faults").unwrap() >= 2.0, "{m}");
    assert_eq!(
        m["stale_at_exit"],
        serde_json::Value::Bool(false),
        "recovered: {m}"
    );
    // 20 s at 50 Hz minus about 3 s of cut, 3 s of crash and the start-up.
    let received = tests::num(&sl, "/commands_received").unwrap();
    assert!(received > 450.0, "{sl}");
    assert!(tests::num(&sl, "/distance_m").unwrap() > 5.0, "{sl}");
}
