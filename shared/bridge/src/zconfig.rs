//! The Zenoh session configuration of a bridge, built as JSON from the [`BridgeConfig`]: peer
//! mode with explicit endpoints and no scouting (the station listens, the vehicle connects and
//! reconnects), one QUIC stream link plus one QUIC datagram link per session
//! (`max_links = 2`), a short lease, mutual TLS 1.3 from the private CA, and a default-deny
//! access control list that lets only the configured peer identities put the peer's keys and
//! receive ours.

use serde_json::{json, Value};

use crate::config::BridgeConfig;
use crate::side::{Keys, Side};

/// Which keys the ACL opens besides the bridge's own.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AclScope {
    /// The bridge: data and heartbeats.
    Bridge,
    /// The bare ping-pong probe of the benches: probe keys only.
    Probe,
}

/// Zenoh's QUIC stream links carry the session; the 50 Hz data uses the datagram link.
pub const MAX_LINKS: usize = 2;

fn keys_put_by(keys: &Keys, side: Side, scope: AclScope) -> Vec<String> {
    match scope {
        AclScope::Bridge => vec![
            keys.data_out(side).to_string(),
            keys.heartbeat_out(side).to_string(),
        ],
        AclScope::Probe => vec![keys.probe_out(side).to_string()],
    }
}

/// The access control list for `side`: default deny; the peer identities (certificate CNs) may
/// put the peer's keys (ingress) and receive puts on ours (egress); subscriptions to these keys
/// may cross in both directions; nothing else (no queries, no liveliness, no other keys).
pub fn acl(side: Side, keys: &Keys, peer_cns: &[String], scope: AclScope) -> Value {
    let theirs = keys_put_by(keys, side.peer(), scope);
    let ours = keys_put_by(keys, side, scope);
    let all: Vec<String> = theirs.iter().chain(&ours).cloned().collect();
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": [
            {
                "id": "peer_puts_in",
                "permission": "allow",
                "flows": ["ingress"],
                "messages": ["put"],
                "key_exprs": theirs,
            },
            {
                "id": "our_puts_out",
                "permission": "allow",
                "flows": ["egress"],
                "messages": ["put"],
                "key_exprs": ours,
            },
            {
                "id": "subscriptions",
                "permission": "allow",
                "flows": ["ingress", "egress"],
                "messages": ["declare_subscriber"],
                "key_exprs": all,
            },
        ],
        "subjects": [
            { "id": "peer", "cert_common_names": peer_cns },
        ],
        "policies": [
            { "id": "peer_link", "rules": ["peer_puts_in", "our_puts_out", "subscriptions"], "subjects": ["peer"] },
        ],
    })
}

/// The whole session configuration for `cfg` (`scope` picks the ACL's keys).
pub fn session_config(cfg: &BridgeConfig, scope: AclScope) -> Value {
    let z = &cfg.zenoh;
    let tls = &cfg.tls;
    let path = |p: &std::path::Path| p.display().to_string();
    json!({
        "mode": "peer",
        "listen": {
            "endpoints": z.listen,
            "exit_on_failure": true,
        },
        "connect": {
            "endpoints": z.connect,
            "timeout_ms": -1,
            "exit_on_failure": false,
            "retry": {
                "period_init_ms": z.retry_min_ms,
                "period_max_ms": z.retry_max_ms,
                "period_increase_factor": 2.0,
            },
        },
        "scouting": {
            "multicast": { "enabled": false },
            "gossip": { "enabled": false },
        },
        "timestamping": { "enabled": false },
        "adminspace": { "enabled": false },
        "transport": {
            "unicast": {
                "open_timeout": z.open_timeout_ms,
                "accept_timeout": z.open_timeout_ms,
                "max_links": MAX_LINKS,
                "max_sessions": 8,
                "lowlatency": false,
                "qos": { "enabled": true },
            },
            "link": {
                "protocols": ["quic"],
                "tx": {
                    "lease": z.lease_ms,
                    "keep_alive": z.keep_alive,
                },
                "tls": {
                    "root_ca_certificate": path(&tls.ca),
                    "listen_private_key": path(&tls.key),
                    "listen_certificate": path(&tls.cert),
                    "connect_private_key": path(&tls.key),
                    "connect_certificate": path(&tls.cert),
                    "enable_mtls": true,
                    "verify_name_on_connect": tls.verify_name.unwrap_or(true),
                    "close_link_on_expiration": true,
                },
            },
        },
        "access_control": acl(cfg.side, &cfg.keys(), &cfg.peer.common_names, scope),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_acl_denies_by_default_and_opens_only_the_peers_keys() {
        let k = Keys::new("car").unwrap();
        let a = acl(Side::Station, &k, &["vehicle.car".into()], AclScope::Bridge);
        assert_eq!(a["default_permission"], "deny");
        assert_eq!(
            a["rules"][0]["key_exprs"],
            json!(["hsc/v1/car/vehicle_state", "hsc/v1/car/heartbeat/vehicle"])
        );
        assert_eq!(a["rules"][0]["flows"], json!(["ingress"]));
        assert_eq!(
            a["rules"][1]["key_exprs"],
            json!([
                "hsc/v1/car/operator_command",
                "hsc/v1/car/heartbeat/station"
            ])
        );
        assert_eq!(
            a["subjects"][0]["cert_common_names"],
            json!(["vehicle.car"])
        );
        let p = acl(Side::Vehicle, &k, &["station.x".into()], AclScope::Probe);
        assert_eq!(
            p["rules"][0]["key_exprs"],
            json!(["hsc/v1/car/probe/station"])
        );
    }
}
