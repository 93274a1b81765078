//! The bridge pair on one host over loopback, as real `hsc-link` processes between iceoryx2
//! probes that play master and slave: forwarding both ways, restamped ages, a synthetic peer
//! clock (+-5 s, +-100 ppm) measured and removed, recovery after `kill -9` of either bridge, and
//! uplinks that forward each local message on its wake-up rather than on their backstop poll.

mod common;

use std::time::Duration;

use common::*;
use hsc_ipc::link_stats::LinkStatsReader;
use hsc_link::side::Side;
use shared::link_stats::link_flags;

struct Pair {
    pki: Pki,
    station_cfg: std::path::PathBuf,
    vehicle_cfg: std::path::PathBuf,
    sp: String,
    vp: String,
}

impl Pair {
    fn new(tag: &str) -> Self {
        let pki = Pki::new();
        let ports = free_ports();
        let (sc, sk) = pki.device(Side::Station, "desk", &["127.0.0.1"]);
        let (vc, vk) = pki.device(Side::Vehicle, "car", &[]);
        let ca = pki.path("ca.pem");
        let station_cfg = write_config(
            pki.dir.path(),
            "station",
            Side::Station,
            &endpoints(ports),
            &ca,
            &sc,
            &sk,
            "vehicle.car",
        );
        let vehicle_cfg = write_config(
            pki.dir.path(),
            "vehicle",
            Side::Vehicle,
            &endpoints(ports),
            &ca,
            &vc,
            &vk,
            "station.desk",
        );
        Self {
            pki,
            station_cfg,
            vehicle_cfg,
            sp: prefix(&format!("{tag}s")),
            vp: prefix(&format!("{tag}v")),
        }
    }

    fn station(&self, extra: &[&str]) -> Bridge {
        Bridge::start(
            self.pki.dir.path(),
            "station",
            &self.station_cfg,
            &self.sp,
            extra,
        )
    }

    fn vehicle(&self, extra: &[&str]) -> Bridge {
        Bridge::start(
            self.pki.dir.path(),
            "vehicle",
            &self.vehicle_cfg,
            &self.vp,
            extra,
        )
    }
}

impl Drop for Pair {
    fn drop(&mut self) {
        remove_iox(&self.sp);
        remove_iox(&self.vp);
    }
}

fn ages_ms(cmds: &[(hsc_link::hsc::OperatorCommand, u64)]) -> Vec<f64> {
    let mut a: Vec<f64> = cmds
        .iter()
        .map(|(c, at)| (*at as i64 - c.stamp_ns as i64) as f64 * 1e-6)
        .collect();
    a.sort_by(f64::total_cmp);
    a
}

fn pct(v: &[f64], q: f64) -> f64 {
    v[((v.len() as f64 * q) as usize).min(v.len() - 1)]
}

#[test]
fn commands_and_states_cross_the_pair_with_their_true_age() {
    let p = Pair::new("flow");
    let mut station = p.station(&[]);
    let mut vehicle = p.vehicle(&[]);
    let mut m = MasterProbe::new(&p.sp);
    let mut s = SlaveProbe::new(&p.vp);
    let stats_node = hsc_ipc::node::IpcNode::new(&p.sp, "test_stats").unwrap();
    let mut stats = LinkStatsReader::open(&stats_node).unwrap();
    let (cmds, states) = exchange(&mut m, &mut s, Duration::from_secs(8), |_| {});
    // The station's link statistics on its own host.
    stats.poll(hsc_link::hsc::mono_now_ns()).unwrap();
    let st = *stats.last().expect("the station publishes link statistics");
    assert!(
        st.has(link_flags::PEER_PRESENT) && st.has(link_flags::ESTIMATE_VALID),
        "{st:?}"
    );
    assert!(st.has(link_flags::TRANSPORT_UP), "{st:?}");
    assert_eq!(st.side, Side::Station.code());
    assert!(
        st.rtt_min_ns > 0 && st.rtt_min_ns <= st.rtt_p50_ns && st.rtt_p50_ns <= st.rtt_p90_ns,
        "{st:?}"
    );
    assert!(
        st.frames_received > 200 && st.forwarded > 200 && st.frames_sent > 200,
        "{st:?}"
    );
    assert!(
        st.rx_age_p50_ns > 0 && st.rx_age_p50_ns < 5_000_000,
        "{st:?}"
    );
    assert_eq!(
        (st.malformed, st.dropped, st.peer_restarts),
        (0, 0, 0),
        "{st:?}"
    );
    assert!(st.peer_silence_ns < 200_000_000, "{st:?}");
    drop(stats);
    drop(stats_node);
    let ss = station.stop();
    let vs = vehicle.stop();
    assert!(
        cmds.len() > 200,
        "{} commands crossed; {}",
        cmds.len(),
        vehicle.log()
    );
    assert!(
        states.len() > 200,
        "{} states crossed; {}",
        states.len(),
        station.log()
    );
    let a = ages_ms(&cmds);
    assert!(
        a[0] >= 0.0,
        "a restamped command is never younger than zero"
    );
    assert!(pct(&a, 0.5) < 5.0, "command age p50 {} ms", pct(&a, 0.5));
    // Same clock: the offset estimate is ~0.
    let off = vs["last_offset_ns"].as_f64().unwrap();
    assert!(off.abs() < 1e6, "offset {off} ns: {vs}");
    assert_eq!(
        ss["downlink"]["malformed"],
        serde_json::json!([0, 0, 0, 0, 0, 0, 0, 0])
    );
    assert!(vs["downlink"]["forwarded"].as_u64().unwrap() > 200, "{vs}");
    assert!(ss["rtt"]["p50_ns"].as_u64().unwrap() < 10_000_000, "{ss}");
}

fn synthetic_clock(offset_ns: i64, drift_ppm: f64) {
    let p = Pair::new("clk");
    let origin = hsc_link::hsc::mono_now_ns();
    let (o, d, g) = (
        offset_ns.to_string(),
        drift_ppm.to_string(),
        origin.to_string(),
    );
    let mut station = p.station(&[]);
    let mut vehicle = p.vehicle(&[
        "--test-clock-offset-ns",
        &o,
        "--test-clock-drift-ppm",
        &d,
        "--test-clock-origin-ns",
        &g,
    ]);
    let mut m = MasterProbe::new(&p.sp);
    let mut s = SlaveProbe::new(&p.vp);
    let (cmds, states) = exchange(&mut m, &mut s, Duration::from_secs(10), |_| {});
    let stop_at = hsc_link::hsc::mono_now_ns();
    let ss = station.stop();
    let _ = vehicle.stop();
    assert!(
        cmds.len() > 200 && states.len() > 200,
        "{} / {}",
        cmds.len(),
        states.len()
    );
    let a = ages_ms(&cmds);
    assert!(a[0] >= 0.0, "age {} ms < 0", a[0]);
    assert!(
        pct(&a, 0.5) < 5.0,
        "command age p50 {} ms with a skewed vehicle clock",
        pct(&a, 0.5)
    );
    let mut sa: Vec<f64> = states
        .iter()
        .map(|(st, at)| (*at as i64 - st.stamp_ns as i64) as f64 * 1e-6)
        .collect();
    sa.sort_by(f64::total_cmp);
    assert!(
        sa[0] >= 0.0 && pct(&sa, 0.5) < 5.0,
        "state age p50 {}",
        pct(&sa, 0.5)
    );
    // The station sees the vehicle's clock ahead by offset + drift x elapsed.
    let truth = offset_ns as f64 + drift_ppm * 1e-6 * (stop_at - origin) as f64;
    let est = ss["last_offset_ns"].as_f64().unwrap();
    assert!(
        (est - truth).abs() < 1e6,
        "offset estimate {est} ns vs true {truth} ns: {ss}"
    );
}

#[test]
fn a_peer_clock_5_s_ahead_drifting_100_ppm_is_measured_and_removed() {
    synthetic_clock(5_000_000_000, 100.0);
}

#[test]
fn a_peer_clock_5_s_behind_drifting_minus_100_ppm_is_measured_and_removed() {
    synthetic_clock(-5_000_000_000, -100.0);
}

#[test]
fn kill_9_of_either_bridge_and_a_restart_resume_forwarding() {
    let p = Pair::new("kill");
    let mut station = p.station(&[]);
    let mut vehicle = p.vehicle(&[]);
    let mut m = MasterProbe::new(&p.sp);
    let mut s = SlaveProbe::new(&p.vp);
    let (cmds, _) = exchange(&mut m, &mut s, Duration::from_secs(5), |_| {});
    assert!(cmds.len() > 100, "flow before the crash: {}", cmds.len());

    vehicle.kill9();
    let (cmds, _) = exchange(&mut m, &mut s, Duration::from_secs(2), |_| {});
    assert!(
        cmds.is_empty(),
        "nothing crosses without the vehicle bridge"
    );
    let mut vehicle = p.vehicle(&[]);
    let (cmds, states) = exchange(&mut m, &mut s, Duration::from_secs(10), |_| {});
    assert!(
        cmds.len() > 200 && states.len() > 200,
        "after the vehicle bridge restart: {} commands, {} states; {}",
        cmds.len(),
        states.len(),
        vehicle.log()
    );

    station.kill9();
    let _ = exchange(&mut m, &mut s, Duration::from_secs(2), |_| {});
    let mut station = p.station(&[]);
    let (cmds, states) = exchange(&mut m, &mut s, Duration::from_secs(10), |_| {});
    assert!(
        cmds.len() > 200 && states.len() > 200,
        "after the station bridge restart: {} commands, {} states; {}",
        cmds.len(),
        states.len(),
        station.log()
    );
    let vs = vehicle.stop();
    let ss = station.stop();
    assert!(
        vs["downlink"]["peer_restarts"].as_u64().unwrap() >= 1,
        "{vs}"
    );
    assert!(vs["peer_lost"].as_u64().unwrap() >= 1, "{vs}");
    assert!(vs["peer_returned"].as_u64().unwrap() >= 1, "{vs}");
    assert!(ss["downlink"]["forwarded"].as_u64().unwrap() > 200, "{ss}");
}

#[test]
fn the_uplinks_forward_on_each_local_send_not_on_their_backstop_poll() {
    let p = Pair::new("wake");
    // A 100 ms backstop: polling alone would forward a 50 Hz stream in bursts of five.
    for cfg in [&p.station_cfg, &p.vehicle_cfg] {
        let mut text = std::fs::read_to_string(cfg).unwrap();
        text.push_str("[timing]\nlocal_poll_us = 100000\n");
        std::fs::write(cfg, text).unwrap();
    }
    let mut station = p.station(&[]);
    let mut vehicle = p.vehicle(&[]);
    let mut m = MasterProbe::new(&p.sp);
    let mut s = SlaveProbe::new(&p.vp);
    let (cmds, states) = exchange(&mut m, &mut s, Duration::from_secs(5), |_| {});
    let ss = station.stop();
    let vs = vehicle.stop();
    assert!(
        cmds.len() > 100 && states.len() > 100,
        "{} commands, {} states; {} {}",
        cmds.len(),
        states.len(),
        station.log(),
        vehicle.log()
    );
    for summary in [&ss, &vs] {
        let n = |k: &str| summary[k].as_u64().unwrap();
        assert!(n("data_sent") > 100, "{summary}");
        assert_eq!(n("data_sent"), n("local_received"), "{summary}");
        // Nearly every message ended a wait of its own (a wake-up), not a 100 ms timeout.
        assert!(
            n("local_wakes") >= n("data_sent") / 2,
            "{} wakes for {} messages: {summary}",
            n("local_wakes"),
            n("data_sent")
        );
        // Every timed-out wait lasted at least min(heartbeat 50 ms, backstop 100 ms).
        let run_s = summary["run_s"].as_f64().unwrap();
        assert!(
            n("local_wait_timeouts") as f64 <= run_s * 20.0 + 2.0,
            "{} timeouts in {run_s} s: {summary}",
            n("local_wait_timeouts")
        );
    }
}
