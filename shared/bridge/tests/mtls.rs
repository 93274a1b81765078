//! Authentication and authorization of the bridge's link: a peer from a foreign CA, a client
//! without a certificate and an identity with the wrong role are refused (and the refusal is
//! logged with its reason); a bridge refuses to start with a group-readable key or a certificate
//! of the other role. The station runs as a real `hsc-link` process; the intruders are raw Zenoh
//! sessions where the bridge itself would refuse to run.

mod common;

use std::os::unix::fs::PermissionsExt;
use std::time::{Duration, Instant};

use common::*;
use hsc_link::config::BridgeConfig;
use hsc_link::side::Side;
use hsc_link::wire::{encode, Frame, Header, Payload, MAX_FRAME_LEN};
use hsc_link::zconfig::{session_config, AclScope};
use zenoh::Wait;

struct Station {
    pki: Pki,
    ports: (u16, u16),
    prefix: String,
    bridge: Bridge,
}

impl Station {
    fn start(tag: &str) -> Self {
        let pki = Pki::new();
        let ports = free_ports();
        let (c, k) = pki.device(Side::Station, "desk", &["127.0.0.1"]);
        let cfg = write_config(
            pki.dir.path(),
            "station",
            Side::Station,
            &endpoints(ports),
            &pki.path("ca.pem"),
            &c,
            &k,
            "vehicle.car",
        );
        let prefix = prefix(tag);
        let bridge = Bridge::start(pki.dir.path(), "station", &cfg, &prefix, &[]);
        Self {
            pki,
            ports,
            prefix,
            bridge,
        }
    }

    /// A vehicle configuration pointing at this station with the given files.
    fn vehicle_cfg(
        &self,
        name: &str,
        ca: &std::path::Path,
        cert: &std::path::Path,
        key: &std::path::Path,
    ) -> std::path::PathBuf {
        write_config(
            self.pki.dir.path(),
            name,
            Side::Vehicle,
            &endpoints(self.ports),
            ca,
            cert,
            key,
            "station.desk",
        )
    }

    fn wait_log(&self, needle: &str, timeout: Duration) -> bool {
        let t0 = Instant::now();
        while t0.elapsed() < timeout {
            if self.bridge.log().contains(needle) {
                return true;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        false
    }
}

impl Drop for Station {
    fn drop(&mut self) {
        remove_iox(&self.prefix);
    }
}

fn raw_session(json: serde_json::Value) -> zenoh::Session {
    let cfg = zenoh::Config::from_json5(&json.to_string()).unwrap();
    zenoh::open(cfg).wait().unwrap()
}

fn transports(s: &zenoh::Session) -> usize {
    s.info().transports().wait().count()
}

#[test]
fn a_vehicle_of_a_foreign_ca_is_refused() {
    let st = Station::start("foreign");
    let (ca, c, k) = st.pki.foreign_device(Side::Vehicle, "car");
    let cfg = st.vehicle_cfg("foreign", &ca, &c, &k);
    let vp = prefix("foreignv");
    let mut vehicle = Bridge::start(st.pki.dir.path(), "vehicle", &cfg, &vp, &[]);
    let mut m = MasterProbe::new(&st.prefix);
    let mut s = SlaveProbe::new(&vp);
    let (cmds, states) = exchange(&mut m, &mut s, Duration::from_secs(5), |_| {});
    assert!(
        cmds.is_empty() && states.is_empty(),
        "data crossed a foreign-CA link"
    );
    let log = st.bridge.log();
    assert!(
        log.contains("UnknownIssuer")
            || log.contains("unknown issuer")
            || log.contains("BadCertificate"),
        "the station logs why: {log}"
    );
    let vs = vehicle.stop();
    assert_eq!(vs["links_up"], 0, "{vs}");
    eprintln!("station log:\n{log}\nvehicle log:\n{}", vehicle.log());
    drop((m, s));
    remove_iox(&vp);
}

#[test]
fn a_client_without_a_certificate_is_refused() {
    let st = Station::start("nocert");
    let (c, k) = st.pki.device(Side::Vehicle, "car", &[]);
    let cfg =
        BridgeConfig::load(&st.vehicle_cfg("nocert", &st.pki.path("ca.pem"), &c, &k)).unwrap();
    let mut json = session_config(&cfg, AclScope::Bridge);
    let tls = &mut json["transport"]["link"]["tls"];
    for f in [
        "connect_private_key",
        "connect_certificate",
        "listen_private_key",
        "listen_certificate",
    ] {
        tls.as_object_mut().unwrap().remove(f);
    }
    tls["enable_mtls"] = serde_json::json!(false);
    let session = raw_session(json);
    std::thread::sleep(Duration::from_secs(4));
    assert_eq!(
        transports(&session),
        0,
        "a transport opened without a client certificate"
    );
    eprintln!("station log:\n{}", st.bridge.log());
    assert!(
        st.wait_log("QUIC", Duration::from_secs(2)),
        "the station logs the refused handshake: {}",
        st.bridge.log()
    );
    let _ = session.close().wait();
}

#[test]
fn an_identity_with_the_wrong_role_gets_nothing_and_is_logged() {
    let mut st = Station::start("role");
    // A certificate of the right CA whose CN says station: it cannot act as the vehicle.
    let (c, k) = st.pki.device(Side::Station, "rogue", &[]);
    let cfg = BridgeConfig::load(&st.vehicle_cfg("rogue", &st.pki.path("ca.pem"), &c, &k)).unwrap();
    let session = raw_session(session_config(&cfg, AclScope::Bridge));
    let keys = cfg.keys();
    let got = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let g = got.clone();
    let _sub = session
        .declare_subscriber(keys.operator_command.clone())
        .callback(move |_| {
            g.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        })
        .wait()
        .unwrap();
    let publisher = session
        .declare_publisher(keys.vehicle_state.clone())
        .wait()
        .unwrap();
    let mut m = MasterProbe::new(&st.prefix);
    let t0 = Instant::now();
    let mut seq = 0;
    let mut states = 0;
    while t0.elapsed() < Duration::from_secs(5) {
        m.send();
        let mut buf = [0u8; MAX_FRAME_LEN];
        let n = encode(
            &Frame {
                header: Header {
                    epoch: 77,
                    tx_seq: seq,
                    tx_stamp_ns: hsc_link::hsc::mono_now_ns(),
                    echo: None,
                },
                payload: Payload::VehicleState(Default::default()),
            },
            &mut buf,
        );
        seq += 1;
        publisher.put(&buf[..n]).wait().unwrap();
        states += m.states().len();
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(transports(&session) >= 1, "TLS itself succeeds: same CA");
    assert_eq!(
        got.load(std::sync::atomic::Ordering::Relaxed),
        0,
        "commands reached a station identity"
    );
    assert_eq!(states, 0, "states from a station identity were forwarded");
    assert!(
        st.wait_log(
            "refused peer identity \"station.rogue\"",
            Duration::from_secs(2)
        ),
        "{}",
        st.bridge.log()
    );
    let _ = session.close().wait();
    let ss = st.bridge.stop();
    assert!(ss["refused_identities"].as_u64().unwrap() >= 1, "{ss}");
    assert_eq!(ss["downlink"]["frames_received"], 0, "{ss}");
}

#[test]
fn a_bridge_refuses_to_start_with_an_exposed_key_or_the_other_roles_certificate() {
    let pki = Pki::new();
    let ports = free_ports();
    let (c, k) = pki.device(Side::Vehicle, "car", &[]);
    let cfg = write_config(
        pki.dir.path(),
        "v",
        Side::Vehicle,
        &endpoints(ports),
        &pki.path("ca.pem"),
        &c,
        &k,
        "station.desk",
    );
    std::fs::set_permissions(&k, std::fs::Permissions::from_mode(0o644)).unwrap();
    let p = prefix("refuse");
    let mut b = Bridge::start(pki.dir.path(), "v", &cfg, &p, &[]);
    assert_eq!(b.wait_exit(Duration::from_secs(10)), Some(1));
    assert!(
        b.log().contains("readable by group or others"),
        "{}",
        b.log()
    );
    std::fs::set_permissions(&k, std::fs::Permissions::from_mode(0o600)).unwrap();
    // A station certificate on the vehicle side.
    let (sc, sk) = pki.device(Side::Station, "desk", &[]);
    let cfg = write_config(
        pki.dir.path(),
        "v2",
        Side::Vehicle,
        &endpoints(ports),
        &pki.path("ca.pem"),
        &sc,
        &sk,
        "station.desk",
    );
    let mut b = Bridge::start(pki.dir.path(), "v2", &cfg, &p, &[]);
    assert_eq!(b.wait_exit(Duration::from_secs(10)), Some(1));
    assert!(
        b.log()
            .contains("has role \"station\", expected \"vehicle\""),
        "{}",
        b.log()
    );
    remove_iox(&p);
}
