//! The bridge's configuration file (TOML, unknown fields refused). Paths are relative to the
//! file's directory. Example for the station (the vehicle's differs in `side`, `connect` instead
//! of `listen`, its certificate and the peer's common names; see `shared/bridge/examples/`):
//!
//! ```toml
//! side = "station"
//! link = "car-07"                 # names the pair: keys hsc/v1/car-07/...
//! run_config = "run.toml"         # optional: the master's/slave's --config (rates, buffers)
//! [zenoh]
//! listen = ["quic/0.0.0.0:7447", "quic/0.0.0.0:7448?rel=0"]   # stream link + datagram link
//! lease_ms = 1000
//! [tls]
//! ca = "certs/ca.pem"
//! cert = "certs/station.op-desk.pem"
//! key = "certs/station.op-desk.key"
//! [peer]
//! common_names = ["vehicle.car-07"]
//! ```

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::restamp::{Asymmetry, RestampPolicy};
use crate::side::{Keys, Side};
use crate::sync::estimator::EstimatorConfig;

/// Zenoh session settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ZenohSection {
    /// Endpoints to listen on (the station), e.g. `quic/0.0.0.0:7447` (stream link) and
    /// `quic/0.0.0.0:7448?rel=0` (datagram link).
    pub listen: Vec<String>,
    /// Endpoints to connect to (the vehicle), the station's two endpoints.
    pub connect: Vec<String>,
    /// Link lease: a silent peer is dropped after this, ms.
    pub lease_ms: u64,
    /// Keep-alive messages per lease.
    pub keep_alive: u32,
    /// Timeout of one link open/accept (handshake), ms.
    pub open_timeout_ms: u64,
    /// Reconnect back-off, first and largest period, ms.
    pub retry_min_ms: u64,
    /// See `retry_min_ms`.
    pub retry_max_ms: u64,
}

impl Default for ZenohSection {
    fn default() -> Self {
        Self {
            listen: Vec::new(),
            connect: Vec::new(),
            lease_ms: 1_000,
            keep_alive: 4,
            open_timeout_ms: 2_000,
            retry_min_ms: 200,
            retry_max_ms: 1_000,
        }
    }
}

/// Certificates and key (mutual TLS 1.3 over QUIC).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct TlsSection {
    /// The private CA's certificate (PEM); may hold several CAs during a CA rotation.
    pub ca: PathBuf,
    /// This device's certificate (PEM), CN `<role>.<device>`.
    pub cert: PathBuf,
    /// This device's private key (PEM, PKCS#8); must not be readable by group or others.
    pub key: PathBuf,
    /// Check that the station's certificate names the address the vehicle connects to
    /// (default true).
    pub verify_name: Option<bool>,
    /// Warn when a certificate expires within this many days (default 30).
    pub expiry_warning_days: Option<u32>,
}

/// Who the peer may be.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct PeerSection {
    /// Certificate common names accepted as the peer (`<peer role>.<device>`); the ACL lets
    /// only these put the peer's keys and receive ours.
    pub common_names: Vec<String>,
}

/// Loop timing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TimingSection {
    /// The uplink sleeps on the local service's wake-up event (every local send notifies it)
    /// for at most this long before it checks the service anyway, us: the backstop for a
    /// sender that does not notify, and the bound on how late a stop is seen.
    pub local_poll_us: u64,
    /// A heartbeat is sent when nothing was sent for this long, ms.
    pub heartbeat_ms: u64,
    /// Link statistics publication rate, Hz.
    pub stats_hz: f64,
    /// The peer is absent after this long without a frame, ms.
    pub peer_timeout_ms: u64,
    /// Frames queued between Zenoh's callback and the publishing thread.
    pub rx_queue: usize,
    /// SCHED_FIFO priority of every thread of the bridge (and of `hsc-link probe`), with
    /// `mlockall`; 0 keeps the default scheduler. Refusals are logged, not fatal.
    pub sched_fifo_priority: u32,
}

impl Default for TimingSection {
    fn default() -> Self {
        Self {
            local_poll_us: 2_000,
            heartbeat_ms: 50,
            stats_hz: 10.0,
            peer_timeout_ms: 500,
            rx_queue: 64,
            sched_fifo_priority: 0,
        }
    }
}

/// Clock measurement and restamping.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClockSection {
    /// Bucket of the min-RTT filter, ms.
    pub bucket_ms: u64,
    /// Buckets in the drift fit.
    pub fit_buckets: usize,
    /// Recent buckets searched for the minimum round trip.
    pub window_buckets: usize,
    /// Samples needed before forwarding starts.
    pub min_samples: u32,
    /// Fixed restamp margin toward "older", us.
    pub restamp_margin_us: u64,
    /// Bound on the clock rate difference, ppm.
    pub max_drift_ppm: f64,
    /// Path asymmetry treatment: `symmetric` or `bound`.
    pub asymmetry: Asymmetry,
}

impl Default for ClockSection {
    fn default() -> Self {
        let e = EstimatorConfig::default();
        let r = RestampPolicy::default();
        Self {
            bucket_ms: e.bucket_ns / 1_000_000,
            fit_buckets: e.fit_buckets,
            window_buckets: e.window_buckets,
            min_samples: e.min_samples,
            restamp_margin_us: r.margin_ns / 1_000,
            max_drift_ppm: r.max_drift_ppm,
            asymmetry: r.asymmetry,
        }
    }
}

impl ClockSection {
    /// The estimator settings.
    pub fn estimator(&self) -> EstimatorConfig {
        EstimatorConfig {
            bucket_ns: self.bucket_ms * 1_000_000,
            fit_buckets: self.fit_buckets,
            window_buckets: self.window_buckets,
            min_samples: self.min_samples,
            max_drift_ppm: 2.5 * self.max_drift_ppm,
        }
    }

    /// The restamp policy.
    pub fn restamp(&self) -> RestampPolicy {
        RestampPolicy {
            margin_ns: self.restamp_margin_us * 1_000,
            max_drift_ppm: self.max_drift_ppm,
            asymmetry: self.asymmetry,
        }
    }
}

/// The whole bridge configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BridgeConfig {
    /// Which end this is.
    pub side: Side,
    /// Link name (one key segment).
    #[serde(default = "default_link")]
    pub link: String,
    /// The master's/slave's run configuration (rates and buffers size the local services).
    #[serde(default)]
    pub run_config: Option<PathBuf>,
    /// Zenoh.
    #[serde(default)]
    pub zenoh: ZenohSection,
    /// TLS.
    pub tls: TlsSection,
    /// The peer's identities.
    #[serde(default)]
    pub peer: PeerSection,
    /// Timing.
    #[serde(default)]
    pub timing: TimingSection,
    /// Clock.
    #[serde(default)]
    pub clock: ClockSection,
}

fn default_link() -> String {
    "default".to_string()
}

/// Why a configuration is unusable.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// Cannot read the file.
    #[error("cannot read {path}: {source}")]
    Read {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// Not valid TOML for this schema.
    #[error("{path}: {message}")]
    Parse {
        /// File.
        path: PathBuf,
        /// The parser's message (names the field and line).
        message: String,
    },
    /// A value is out of range or inconsistent.
    #[error("{origin}: {field}: {message}")]
    Invalid {
        /// The file or `command line`.
        origin: String,
        /// Dotted field.
        field: &'static str,
        /// What is wrong.
        message: String,
    },
}

impl BridgeConfig {
    /// Loads, resolves relative paths against the file's directory, and validates.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let mut c: BridgeConfig = toml::from_str(&text).map_err(|e| ConfigError::Parse {
            path: path.to_path_buf(),
            message: e.to_string().trim().to_string(),
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        c.resolve_paths(base);
        c.validate(&path.display().to_string())?;
        Ok(c)
    }

    fn resolve_paths(&mut self, base: &Path) {
        let fix = |p: &mut PathBuf| {
            if p.as_os_str().is_empty() || p.is_absolute() {
                return;
            }
            *p = base.join(&*p);
        };
        fix(&mut self.tls.ca);
        fix(&mut self.tls.cert);
        fix(&mut self.tls.key);
        if let Some(r) = &mut self.run_config {
            fix(r);
        }
    }

    /// The key expressions.
    pub fn keys(&self) -> Keys {
        // validated in `validate`
        Keys::new(&self.link).unwrap_or_else(|_| Keys::new("default").expect("valid"))
    }

    /// Checks ranges and consistency; `origin` names the file in messages.
    pub fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        let bad = |field: &'static str, message: String| ConfigError::Invalid {
            origin: origin.to_string(),
            field,
            message,
        };
        Keys::new(&self.link).map_err(|e| bad("link", e.to_string()))?;
        let z = &self.zenoh;
        match self.side {
            Side::Station if z.listen.is_empty() => {
                return Err(bad(
                    "zenoh.listen",
                    "the station listens: give its endpoints, e.g. [\"quic/0.0.0.0:7447\", \"quic/0.0.0.0:7448?rel=0\"]".into(),
                ))
            }
            Side::Vehicle if z.connect.is_empty() => {
                return Err(bad(
                    "zenoh.connect",
                    "the vehicle connects: give the station's endpoints".into(),
                ))
            }
            _ => {}
        }
        for e in z.listen.iter().chain(&z.connect) {
            if !e.starts_with("quic/") {
                return Err(bad(
                    "zenoh.listen/connect",
                    format!("{e:?}: only quic/ endpoints are supported (mutual TLS)"),
                ));
            }
        }
        if !(100..=60_000).contains(&z.lease_ms) {
            return Err(bad(
                "zenoh.lease_ms",
                format!("must be in [100, 60000], got {}", z.lease_ms),
            ));
        }
        if !(1..=100).contains(&z.keep_alive) {
            return Err(bad(
                "zenoh.keep_alive",
                format!("must be in [1, 100], got {}", z.keep_alive),
            ));
        }
        if z.retry_min_ms == 0 || z.retry_max_ms < z.retry_min_ms {
            return Err(bad(
                "zenoh.retry_max_ms",
                "retry_min_ms must be > 0 and <= retry_max_ms".into(),
            ));
        }
        for (field, p) in [
            ("tls.ca", &self.tls.ca),
            ("tls.cert", &self.tls.cert),
            ("tls.key", &self.tls.key),
        ] {
            if p.as_os_str().is_empty() {
                return Err(bad(field, "is required (mutual TLS)".into()));
            }
        }
        if self.peer.common_names.is_empty() {
            return Err(bad(
                "peer.common_names",
                format!(
                    "list the {} identities allowed as the peer, e.g. [\"{}.<device>\"]",
                    self.side.peer(),
                    self.side.peer().role()
                ),
            ));
        }
        for cn in &self.peer.common_names {
            crate::tls::check_role(cn, self.side.peer())
                .map_err(|e| bad("peer.common_names", e.to_string()))?;
        }
        let t = &self.timing;
        if !(10..=100_000).contains(&t.local_poll_us) {
            return Err(bad(
                "timing.local_poll_us",
                format!("must be in [10, 100000], got {}", t.local_poll_us),
            ));
        }
        if t.sched_fifo_priority > 99 {
            return Err(bad(
                "timing.sched_fifo_priority",
                format!(
                    "must be 0 (default scheduler) or in [1, 99], got {}",
                    t.sched_fifo_priority
                ),
            ));
        }
        if !(5..=10_000).contains(&t.heartbeat_ms) {
            return Err(bad(
                "timing.heartbeat_ms",
                format!("must be in [5, 10000], got {}", t.heartbeat_ms),
            ));
        }
        if !t.stats_hz.is_finite() || !(0.1..=1_000.0).contains(&t.stats_hz) {
            return Err(bad(
                "timing.stats_hz",
                format!("must be in [0.1, 1000], got {}", t.stats_hz),
            ));
        }
        if t.peer_timeout_ms < 2 * t.heartbeat_ms {
            return Err(bad(
                "timing.peer_timeout_ms",
                format!(
                    "must be at least two heartbeats ({} ms), got {}",
                    2 * t.heartbeat_ms,
                    t.peer_timeout_ms
                ),
            ));
        }
        if !(4..=65_536).contains(&t.rx_queue) {
            return Err(bad(
                "timing.rx_queue",
                format!("must be in [4, 65536], got {}", t.rx_queue),
            ));
        }
        let c = &self.clock;
        if !(10..=60_000).contains(&c.bucket_ms) {
            return Err(bad(
                "clock.bucket_ms",
                format!("must be in [10, 60000], got {}", c.bucket_ms),
            ));
        }
        if !(1..=crate::sync::estimator::MAX_BUCKETS).contains(&c.fit_buckets)
            || c.window_buckets == 0
            || c.window_buckets > c.fit_buckets
        {
            return Err(bad(
                "clock.window_buckets",
                format!(
                    "need 1 <= window_buckets <= fit_buckets <= {}",
                    crate::sync::estimator::MAX_BUCKETS
                ),
            ));
        }
        if c.min_samples == 0 {
            return Err(bad("clock.min_samples", "must be >= 1".into()));
        }
        if !c.max_drift_ppm.is_finite() || !(0.0..=10_000.0).contains(&c.max_drift_ppm) {
            return Err(bad(
                "clock.max_drift_ppm",
                format!("must be in [0, 10000], got {}", c.max_drift_ppm),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, text: &str) -> PathBuf {
        let p = dir.join("bridge.toml");
        std::fs::write(&p, text).unwrap();
        p
    }

    const STATION: &str = r#"
side = "station"
link = "car-07"
[zenoh]
listen = ["quic/0.0.0.0:7447", "quic/0.0.0.0:7448?rel=0"]
[tls]
ca = "certs/ca.pem"
cert = "certs/station.pem"
key = "/abs/station.key"
[peer]
common_names = ["vehicle.car-07"]
"#;

    #[test]
    fn loads_with_defaults_and_resolves_relative_paths() {
        let d = tempfile::tempdir().unwrap();
        let c = BridgeConfig::load(&write(d.path(), STATION)).unwrap();
        assert_eq!(c.side, Side::Station);
        assert_eq!(c.tls.ca, d.path().join("certs/ca.pem"));
        assert_eq!(c.tls.key, PathBuf::from("/abs/station.key"));
        assert_eq!(c.zenoh.lease_ms, 1_000);
        assert_eq!(c.keys().operator_command, "hsc/v1/car-07/operator_command");
        assert_eq!(c.clock.restamp().margin_ns, 200_000);
    }

    #[test]
    fn errors_name_the_field() {
        let d = tempfile::tempdir().unwrap();
        let cases = [
            (STATION.replace("listen = [", "connect = ["), "zenoh.listen"),
            (
                STATION.replace("quic/0.0.0.0:7447", "tcp/0.0.0.0:7447"),
                "quic/",
            ),
            (
                STATION.replace("vehicle.car-07", "station.car-07"),
                "peer.common_names",
            ),
            (
                STATION.replace("link = \"car-07\"", "link = \"a/b\""),
                "link",
            ),
            (
                format!("{STATION}\n[timing]\nlocal_poll_us = 1\n"),
                "timing.local_poll_us",
            ),
            (
                format!("{STATION}\n[timing]\nsched_fifo_priority = 100\n"),
                "timing.sched_fifo_priority",
            ),
            (
                format!("{STATION}\n[clock]\nwindow_buckets = 40\n"),
                "clock.window_buckets",
            ),
            (
                STATION.replace("cert = \"certs/station.pem\"\n", ""),
                "tls.cert",
            ),
        ];
        for (text, needle) in cases {
            let e = BridgeConfig::load(&write(d.path(), &text))
                .unwrap_err()
                .to_string();
            assert!(e.contains(needle), "{needle}: {e}");
        }
        let e = BridgeConfig::load(&write(d.path(), &format!("{STATION}\nbogus = 1\n")))
            .unwrap_err()
            .to_string();
        assert!(e.contains("bogus"), "{e}");
    }
}
