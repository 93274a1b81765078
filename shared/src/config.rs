//! Run configuration shared by both processes (serde + TOML, unknown fields rejected):
//! vehicle (Table 1 of the paper), admittance and cue gains k_F / k_P, loop rates, the delay
//! profile of each link direction, link capacity and safety timeouts.
//!
//! Every error names where it comes from: the file and the line (when the TOML parser or the key
//! lookup knows it) and the dotted field, e.g.
//! `run.toml:12: delay.master_to_slave.loss: must be in [0, 1], got 1.5`.
//!
//! Example (every table and field is optional; defaults are shown):
//! ```toml
//! seed = 1
//! [gains]
//! k_f1_mps_per_n = 0.15     # axis 1: speed reference per newton (3 m/s at the 20 N full scale)
//! k_f2_rad_per_n = 0.0425   # axis 2: steering-angle reference per newton
//! k_p1_per_mps = 0.3333     # axis 1 cue position per m/s of vehicle speed
//! k_p2_per_rad = 1.1765     # axis 2 cue position per rad of steering angle
//! force_limit_n = 100.0     # |F| above this (or NaN) is rejected
//! k_f_temp_goal_mps_per_n = 1.98 # k_f of eq. 18; default: a formula of the slave
//! [rates]
//! master_hz = 50.0
//! slave_hz = 50.0
//! receive_poll_hz = 1000.0  # how often the slave looks for due commands
//! [delay.master_to_slave]
//! delay_ms = 0.0
//! jitter_ms = 0.0
//! jitter = "uniform"        # or "normal"
//! loss = 0.0
//! allow_reorder = false
//! [delay.slave_to_master]
//! delay_ms = 0.0
//! [link]
//! max_delay_ms = 1000.0
//! [timeouts]
//! command_timeout_ms = 250.0   # default: 250 + largest master->slave delay
//! state_timeout_ms = 250.0     # default: 250 + largest slave->master delay
//! [timeouts.link]              # two hosts: while the vehicle's bridge publishes link statistics
//! base_ms = 250.0              # command timeout = min(base + gain x measured one-way delay, cap)
//! gain = 1.0
//! cap_ms = 450.0               # beyond: every command is stale, the vehicle brakes
//! [planning]                   # the live session's plans (not `slave plan`)
//! clearance_margin_m = 0.25            # initial plan, restarts, the think's intended plans
//! connector_clearance_margin_m = 0.20  # the splice's connectors, to 1 s past the seam
//! steering_reserve = 0.10              # fraction of phi_max the plans leave to the tracker
//! [intention]                  # the slave's intention recognition
//! adapt = false                # adapt the HMM's A and B online (paper Algorithm 1)
//! [arrival]                    # the slave's correction of an arrival off the goal's pose
//! correct = true
//! position_tolerance_m = 0.25
//! heading_tolerance_rad = 0.1
//! max_corrections = 2
//! ```

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::clock::ms_to_ns;
use crate::delay_line::DelayProfile;
use crate::link::LinkConfig;
use crate::link_stats::StalenessPolicy;
use crate::scenario::line_of_offset;
use crate::vehicle::VehicleParams;

/// Admittance (v_r = k_F F) and haptic-cue (P_r = k_P v) gains of the paper's eq. (1), per axis.
///
/// Axis 1 is longitudinal: force f1 -> speed reference, vehicle speed v -> cue position p1.
/// Axis 2 is steering: force f2 -> steering-angle reference, steering angle phi -> cue p2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Gains {
    /// k_F on axis 1: speed reference per newton, (m/s)/N.
    pub k_f1_mps_per_n: f64,
    /// k_F on axis 2: steering-angle reference per newton, rad/N.
    pub k_f2_rad_per_n: f64,
    /// k_P on axis 1: normalised joystick position per m/s of vehicle speed.
    pub k_p1_per_mps: f64,
    /// k_P on axis 2: normalised joystick position per rad of steering angle.
    pub k_p2_per_rad: f64,
    /// Largest accepted |force| per axis, N; larger or non-finite readings are rejected.
    pub force_limit_n: f64,
    /// k_f of eq. 18 (the temporary goal `X_prev + dt k_f F`), (m/s)/N; absent: the slave's
    /// formula from the vehicle and the force scale (`session::params::IntentParams::default_k_f`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k_f_temp_goal_mps_per_n: Option<f64>,
}

impl Default for Gains {
    /// The full-scale force ([`crate::force_scale::FULL_SCALE_FORCE_N`], 20 N) gives the Table 1
    /// limits (3 m/s, 0.85 rad); the cue spans [-1, 1] over them.
    fn default() -> Self {
        let v = VehicleParams::default();
        let full = crate::force_scale::FULL_SCALE_FORCE_N;
        Self {
            k_f1_mps_per_n: v.v_max_mps / full,
            k_f2_rad_per_n: v.phi_max_rad / full,
            k_p1_per_mps: 1.0 / v.v_max_mps,
            k_p2_per_rad: 1.0 / v.phi_max_rad,
            force_limit_n: 100.0,
            k_f_temp_goal_mps_per_n: None,
        }
    }
}

/// Loop rates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Rates {
    /// Master hard-rate loop, Hz.
    pub master_hz: f64,
    /// Slave control loop, Hz.
    pub slave_hz: f64,
    /// How often the slave drains its subscriber and delay line between control ticks, Hz.
    pub receive_poll_hz: f64,
}

impl Default for Rates {
    fn default() -> Self {
        Self {
            master_hz: 50.0,
            slave_hz: 50.0,
            receive_poll_hz: 1_000.0,
        }
    }
}

impl Rates {
    /// Master period, ns.
    pub fn master_period_ns(&self) -> u64 {
        (1e9 / self.master_hz).round() as u64
    }
    /// Slave period, ns.
    pub fn slave_period_ns(&self) -> u64 {
        (1e9 / self.slave_hz).round() as u64
    }
    /// Slave receive-poll period, ns.
    pub fn receive_poll_period_ns(&self) -> u64 {
        (1e9 / self.receive_poll_hz).round() as u64
    }
}

/// Delay profile of each link direction (applied at the receiving side).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct DelayConfig {
    /// Operator commands, applied by the slave.
    pub master_to_slave: DelayProfile,
    /// Vehicle states, applied by the master.
    pub slave_to_master: DelayProfile,
}

/// Safety timeouts (defaults depend on the delay, see [`Config::command_timeout_ms`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Timeouts {
    /// Operator commands older than this make the slave brake to a stop, ms.
    pub command_timeout_ms: Option<f64>,
    /// Vehicle states older than this make the master raise a fault and cue neutral, ms.
    pub state_timeout_ms: Option<f64>,
    /// Two hosts: the command timeout from the measured delay while the vehicle's bridge
    /// publishes link statistics (instead of `command_timeout_ms`).
    pub link: StalenessPolicy,
}

/// Margins and reserves of the live session's plans: the room the planned trajectory leaves for
/// the tracker's deviation, so that the *driven* footprint keeps clear of every obstacle.
///
/// A minimum-time plan sits on the vehicle's limits (bang-bang steering rate, steering angle at
/// `phi_max` in the tight turns), and a trajectory planned at the steering limit leaves the
/// tracker's feedback no authority to correct a lateral error in that turn. In the lockstep
/// cases 1-3 at 0, 100 and 300 ms (seeds 1-10, `demo --sim`), planning at the full `phi_max` with
/// no connector margin gave tracking errors up to 2.2 m and footprint contacts in case 3;
/// reserving 10 % of `phi_max` and keeping 0.20 m around connectors gave 90 of 90 runs at the
/// goal with zero contacts. With the operator's intention driving the splices, 0.10 m around
/// connectors let the footprint touch the revealed obstacle in 5 of 10 case-2 seeds. The offline `slave plan` keeps the paper's limits (Table 1) and no
/// margin unless asked.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LivePlanning {
    /// Clearance every plan of the session keeps from every known obstacle (initial plan,
    /// restarts, the think's intended plans), m: covers the tracker's cross-track error. A plan
    /// whose start, goal or middle goal has less room lowers it to half that room; a moving
    /// start lowers it near the start only, by its braking room
    /// (`planner::plan::PlanOptions::clearance_margin_m`).
    pub clearance_margin_m: f64,
    /// Clearance a splice candidate must keep from where the vehicle will be through its
    /// connector to 1 s past the seam with the intended trajectory, m (the intended trajectory
    /// beyond keeps its own verified margin). Lower than `clearance_margin_m`: a connector joins
    /// two states of trajectories that keep the larger margin, and carries no obstacle
    /// constraints of its own.
    pub connector_clearance_margin_m: f64,
    /// Fraction of the steering-angle limit `phi_max` the session's plans leave unused, in
    /// [0, 0.5): plans use `(1 - steering_reserve) phi_max`, the tracker the full `phi_max`.
    pub steering_reserve: f64,
}

impl Default for LivePlanning {
    fn default() -> Self {
        Self {
            clearance_margin_m: 0.25,
            connector_clearance_margin_m: 0.20,
            steering_reserve: 0.10,
        }
    }
}

impl LivePlanning {
    /// The vehicle the session's planner plans for: `vehicle` with `phi_max` reduced by the
    /// steering reserve (the tracker and the vehicle model keep `vehicle`).
    ///
    /// ```
    /// use shared::config::LivePlanning;
    /// use shared::vehicle::VehicleParams;
    /// let v = VehicleParams::default();
    /// let planned = LivePlanning::default().planned_vehicle(&v);
    /// assert!((planned.phi_max_rad - 0.9 * v.phi_max_rad).abs() < 1e-12);
    /// assert_eq!(planned.omega_max_radps, v.omega_max_radps);
    /// ```
    pub fn planned_vehicle(&self, vehicle: &VehicleParams) -> VehicleParams {
        VehicleParams {
            phi_max_rad: vehicle.phi_max_rad * (1.0 - self.steering_reserve),
            ..*vehicle
        }
    }

    /// Checks the ranges; the error is `(field, message)` with the field relative to
    /// `[planning]`.
    pub fn validate(&self) -> Result<(), (String, String)> {
        for (name, v) in [
            ("clearance_margin_m", self.clearance_margin_m),
            (
                "connector_clearance_margin_m",
                self.connector_clearance_margin_m,
            ),
        ] {
            if !v.is_finite() || !(0.0..=2.0).contains(&v) {
                return Err((name.into(), format!("must be in [0, 2] m, got {v}")));
            }
        }
        let r = self.steering_reserve;
        if !r.is_finite() || !(0.0..0.5).contains(&r) {
            return Err((
                "steering_reserve".into(),
                format!("must be in [0, 0.5), got {r}"),
            ));
        }
        Ok(())
    }
}

/// The slave's intention recognition.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IntentionConfig {
    /// Adapt the HMM's transitions A and emissions B online while the operator drives (paper
    /// Algorithm 1; `hir::adapt`, its default options). Off by default: the model stays as
    /// trained.
    pub adapt: bool,
}

/// The slave's arrival at the goal: a trajectory played to its end with the vehicle standing
/// outside this tolerance of its final pose gets a correction planned from where the vehicle
/// stands (`session::params::ArrivalPolicy`, which documents the defaults).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArrivalConfig {
    /// Plan corrections at all.
    pub correct: bool,
    /// Arrival tolerance on the position, m, in (0, 5].
    pub position_tolerance_m: f64,
    /// Arrival tolerance on the heading, rad, in (0, pi].
    pub heading_tolerance_rad: f64,
    /// Corrections per session at most, <= 10.
    pub max_corrections: u32,
}

impl Default for ArrivalConfig {
    fn default() -> Self {
        Self {
            correct: true,
            position_tolerance_m: 0.25,
            heading_tolerance_rad: 0.1,
            max_corrections: 2,
        }
    }
}

impl ArrivalConfig {
    /// Checks the ranges; the error is `(field, message)` with the field relative to
    /// `[arrival]`.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let p = self.position_tolerance_m;
        if !(p.is_finite() && p > 0.0 && p <= 5.0) {
            return Err((
                "position_tolerance_m".into(),
                format!("must be in (0, 5] m, got {p}"),
            ));
        }
        let h = self.heading_tolerance_rad;
        if !(h.is_finite() && h > 0.0 && h <= std::f64::consts::PI) {
            return Err((
                "heading_tolerance_rad".into(),
                format!("must be in (0, pi] rad, got {h}"),
            ));
        }
        if self.max_corrections > 10 {
            return Err((
                "max_corrections".into(),
                format!("must be at most 10, got {}", self.max_corrections),
            ));
        }
        Ok(())
    }
}

/// Base of the default timeouts, ms (the configured delay is added).
pub const DEFAULT_TIMEOUT_BASE_MS: f64 = 250.0;

/// The whole run configuration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Seed of every random draw (delay lines, scripted noise).
    pub seed: u64,
    /// The vehicle (Table 1).
    pub vehicle: VehicleParams,
    /// Gains.
    pub gains: Gains,
    /// Rates.
    pub rates: Rates,
    /// Delay per direction.
    pub delay: DelayConfig,
    /// Link capacity.
    pub link: LinkConfig,
    /// Timeouts.
    pub timeouts: Timeouts,
    /// Margins and reserves of the live session's plans.
    pub planning: LivePlanning,
    /// Intention recognition.
    pub intention: IntentionConfig,
    /// The arrival at the goal.
    pub arrival: ArrivalConfig,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            seed: 1,
            vehicle: VehicleParams::default(),
            gains: Gains::default(),
            rates: Rates::default(),
            delay: DelayConfig::default(),
            link: LinkConfig::default(),
            timeouts: Timeouts::default(),
            planning: LivePlanning::default(),
            intention: IntentionConfig::default(),
            arrival: ArrivalConfig::default(),
        }
    }
}

/// Why a configuration could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config file {path}: {source}")]
    Read {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// Malformed TOML, unknown field or wrong type.
    #[error("{path}:{line}: {message}")]
    Parse {
        /// File.
        path: PathBuf,
        /// 1-based line (0 when unknown).
        line: usize,
        /// Parser message (names the field).
        message: String,
    },
    /// A value is out of range.
    #[error("{origin}{}: {field}: {message}", line.map(|l| format!(":{l}")).unwrap_or_default())]
    Invalid {
        /// The file, or `command line`.
        origin: String,
        /// 1-based line of the field, when known.
        line: Option<usize>,
        /// Dotted field, e.g. `delay.master_to_slave.loss`, or the flag, e.g. `--loss`.
        field: String,
        /// What is wrong.
        message: String,
    },
}

/// Command-line overrides; delay, jitter and loss apply to both directions.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Overrides {
    /// `--delay-ms`.
    pub delay_ms: Option<f64>,
    /// `--jitter-ms`.
    pub jitter_ms: Option<f64>,
    /// `--loss`.
    pub loss: Option<f64>,
    /// `--seed`.
    pub seed: Option<u64>,
}

impl Config {
    /// Loads and validates a TOML file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref().to_path_buf();
        let text = std::fs::read_to_string(&path).map_err(|source| ConfigError::Read {
            path: path.clone(),
            source,
        })?;
        Self::parse(&text, &path)
    }

    /// Parses and validates TOML text; `path` is used in messages only.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let cfg: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: path.to_path_buf(),
            line: e.span().map(|s| line_of_offset(text, s.start)).unwrap_or(0),
            message: e.message().trim().to_string(),
        })?;
        cfg.validate()
            .map_err(|(field, message)| ConfigError::Invalid {
                origin: path.display().to_string(),
                line: find_key_line(text, &field),
                field,
                message,
            })?;
        Ok(cfg)
    }

    /// Applies command-line overrides (each checked first, named by its flag), then re-validates.
    pub fn apply_overrides(&mut self, o: &Overrides) -> Result<(), ConfigError> {
        let cli_err = |field: &str, message: String| ConfigError::Invalid {
            origin: "command line".into(),
            line: None,
            field: field.into(),
            message,
        };
        if let Some(d) = o.delay_ms {
            if !d.is_finite() || d < 0.0 {
                return Err(cli_err(
                    "--delay-ms",
                    format!("must be finite and >= 0, got {d}"),
                ));
            }
            self.delay.master_to_slave.delay_ms = d;
            self.delay.slave_to_master.delay_ms = d;
        }
        if let Some(j) = o.jitter_ms {
            if !j.is_finite() || j < 0.0 {
                return Err(cli_err(
                    "--jitter-ms",
                    format!("must be finite and >= 0, got {j}"),
                ));
            }
            self.delay.master_to_slave.jitter_ms = j;
            self.delay.slave_to_master.jitter_ms = j;
        }
        if let Some(l) = o.loss {
            if !l.is_finite() || !(0.0..=1.0).contains(&l) {
                return Err(cli_err("--loss", format!("must be in [0, 1], got {l}")));
            }
            self.delay.master_to_slave.loss = l;
            self.delay.slave_to_master.loss = l;
        }
        if let Some(s) = o.seed {
            self.seed = s;
        }
        self.validate()
            .map_err(|(field, message)| cli_err(&field, message))
    }

    /// Checks every range; returns the dotted field and the problem.
    pub fn validate(&self) -> Result<(), (String, String)> {
        self.vehicle.validate().map_err(|m| {
            let field = m.split_whitespace().next().unwrap_or("vehicle").to_string();
            (field, m)
        })?;
        let g = &self.gains;
        for (name, v, min) in [
            ("gains.k_f1_mps_per_n", g.k_f1_mps_per_n, f64::MIN_POSITIVE),
            ("gains.k_f2_rad_per_n", g.k_f2_rad_per_n, f64::MIN_POSITIVE),
            ("gains.k_p1_per_mps", g.k_p1_per_mps, 0.0),
            ("gains.k_p2_per_rad", g.k_p2_per_rad, 0.0),
            ("gains.force_limit_n", g.force_limit_n, f64::MIN_POSITIVE),
            (
                "gains.k_f_temp_goal_mps_per_n",
                g.k_f_temp_goal_mps_per_n.unwrap_or(1.0),
                f64::MIN_POSITIVE,
            ),
        ] {
            if !v.is_finite() || v < min {
                return Err((name.into(), format!("must be finite and >= {min}, got {v}")));
            }
        }
        let r = &self.rates;
        for (name, v) in [
            ("rates.master_hz", r.master_hz),
            ("rates.slave_hz", r.slave_hz),
        ] {
            if !v.is_finite() || v <= 0.0 || v > 1_000.0 {
                return Err((name.into(), format!("must be in (0, 1000], got {v}")));
            }
        }
        if !r.receive_poll_hz.is_finite()
            || r.receive_poll_hz < r.slave_hz
            || r.receive_poll_hz > 20_000.0
        {
            return Err((
                "rates.receive_poll_hz".into(),
                format!(
                    "must be in [rates.slave_hz = {}, 20000], got {}",
                    r.slave_hz, r.receive_poll_hz
                ),
            ));
        }
        self.link
            .validate()
            .map_err(|(f, m)| (format!("link.{f}"), m))?;
        for (dir, p) in [
            ("master_to_slave", &self.delay.master_to_slave),
            ("slave_to_master", &self.delay.slave_to_master),
        ] {
            p.validate()
                .map_err(|(f, m)| (format!("delay.{dir}.{f}"), m))?;
            if p.max_delay_ms() > self.link.max_delay_ms {
                return Err((
                    format!("delay.{dir}.delay_ms"),
                    format!(
                        "delay + jitter spread = {} ms exceeds link.max_delay_ms = {} ms",
                        p.max_delay_ms(),
                        self.link.max_delay_ms
                    ),
                ));
            }
        }
        for (name, v) in [
            (
                "timeouts.command_timeout_ms",
                self.timeouts.command_timeout_ms,
            ),
            ("timeouts.state_timeout_ms", self.timeouts.state_timeout_ms),
        ] {
            if let Some(v) = v {
                if !v.is_finite() || v <= 0.0 {
                    return Err((name.into(), format!("must be finite and > 0, got {v}")));
                }
            }
        }
        self.timeouts
            .link
            .validate()
            .map_err(|(f, m)| (format!("timeouts.link.{f}"), m))?;
        self.planning
            .validate()
            .map_err(|(f, m)| (format!("planning.{f}"), m))?;
        self.arrival
            .validate()
            .map_err(|(f, m)| (format!("arrival.{f}"), m))?;
        Ok(())
    }

    /// Command timeout: configured, or 250 ms + the largest master -> slave delay.
    pub fn command_timeout_ms(&self) -> f64 {
        self.timeouts
            .command_timeout_ms
            .unwrap_or(DEFAULT_TIMEOUT_BASE_MS + self.delay.master_to_slave.max_delay_ms())
    }

    /// State timeout: configured, or 250 ms + the largest slave -> master delay.
    pub fn state_timeout_ms(&self) -> f64 {
        self.timeouts
            .state_timeout_ms
            .unwrap_or(DEFAULT_TIMEOUT_BASE_MS + self.delay.slave_to_master.max_delay_ms())
    }

    /// [`Config::command_timeout_ms`] in ns.
    pub fn command_timeout_ns(&self) -> u64 {
        ms_to_ns(self.command_timeout_ms())
    }

    /// [`Config::state_timeout_ms`] in ns.
    pub fn state_timeout_ns(&self) -> u64 {
        ms_to_ns(self.state_timeout_ms())
    }
}

/// 1-based line where the dotted `field` (e.g. `delay.master_to_slave.loss`) is assigned in
/// `text`, found by tracking `[table]` headers; `None` when it is not written in the file.
pub fn find_key_line(text: &str, field: &str) -> Option<usize> {
    let (table, key) = match field.rsplit_once('.') {
        Some((t, k)) => (t, k),
        None => ("", field),
    };
    let mut current = String::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.starts_with('[') && line.ends_with(']') {
            current = line
                .trim_matches(|c| c == '[' || c == ']')
                .trim()
                .to_string();
            continue;
        }
        if let Some((k, _)) = line.split_once('=') {
            let k = k.trim();
            let full = if current.is_empty() {
                k.to_string()
            } else {
                format!("{current}.{k}")
            };
            if full == field || (current == table && k == key) {
                return Some(i + 1);
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Config, ConfigError> {
        Config::parse(text, Path::new("run.toml"))
    }

    #[test]
    fn empty_file_gives_defaults_and_defaults_are_valid() {
        let c = parse("").unwrap();
        assert_eq!(c, Config::default());
        assert_eq!(c.rates.master_period_ns(), 20_000_000);
        assert!((c.command_timeout_ms() - 250.0).abs() < 1e-12);
    }

    #[test]
    fn full_file_parses() {
        let text = r#"
seed = 7
[gains]
k_f1_mps_per_n = 0.2
[delay.master_to_slave]
delay_ms = 100.0
jitter_ms = 5.0
jitter = "normal"
loss = 0.1
[delay.slave_to_master]
delay_ms = 40.0
[timeouts]
state_timeout_ms = 500.0
"#;
        let c = parse(text).unwrap();
        assert_eq!(c.seed, 7);
        assert_eq!(c.gains.k_f1_mps_per_n, 0.2);
        assert_eq!(
            c.delay.master_to_slave.jitter,
            crate::delay_line::JitterKind::Normal
        );
        // Default command timeout = 250 + 100 + 3 x 5 (normal jitter spread).
        assert!((c.command_timeout_ms() - 365.0).abs() < 1e-9);
        assert!((c.state_timeout_ms() - 500.0).abs() < 1e-9);
    }

    #[test]
    fn intention_adaptation_is_off_unless_asked_and_its_table_is_checked() {
        assert!(!parse("").unwrap().intention.adapt);
        assert!(
            parse("[intention]\nadapt = true\n")
                .unwrap()
                .intention
                .adapt
        );
        let e = parse("[intention]\nadapt = true\nadapt_rate = 2.0\n").unwrap_err();
        assert!(e.to_string().starts_with("run.toml:3:"), "{e}");
        assert!(e.to_string().contains("adapt_rate"), "{e}");
        assert!(parse("[intention]\nadapt = \"yes\"\n").is_err());
    }

    #[test]
    fn the_arrival_table_is_read_and_checked() {
        let d = parse("").unwrap().arrival;
        assert_eq!(d, ArrivalConfig::default());
        assert!(d.correct);
        let c = parse("[arrival]\ncorrect = false\nmax_corrections = 1\n")
            .unwrap()
            .arrival;
        assert!(!c.correct);
        assert_eq!(c.max_corrections, 1);
        let e = parse("[arrival]\nposition_tolerance_m = -0.1\n").unwrap_err();
        assert!(e.to_string().starts_with("run.toml:2:"), "{e}");
        assert!(
            e.to_string().contains("arrival.position_tolerance_m"),
            "{e}"
        );
        let e = parse("[arrival]\nheading_tolerance_rad = nan\n").unwrap_err();
        assert!(
            e.to_string().contains("arrival.heading_tolerance_rad"),
            "{e}"
        );
        let e = parse("[arrival]\nmax_corrections = 11\n").unwrap_err();
        assert!(e.to_string().contains("arrival.max_corrections"), "{e}");
        let e = parse("[arrival]\ntolerance = 1.0\n").unwrap_err();
        assert!(e.to_string().contains("tolerance"), "{e}");
    }

    #[test]
    fn malformed_toml_names_file_and_line() {
        let e = parse("seed = 1\n[gains]\nk_f1_mps_per_n = = 3\n").unwrap_err();
        let msg = e.to_string();
        assert!(msg.starts_with("run.toml:3:"), "{msg}");
    }

    #[test]
    fn unknown_field_names_file_line_and_field() {
        let e = parse("[rates]\nmaster_hz = 50.0\nmaster_hertz = 40.0\n").unwrap_err();
        let msg = e.to_string();
        assert!(msg.starts_with("run.toml:3:"), "{msg}");
        assert!(msg.contains("master_hertz"), "{msg}");
    }

    #[test]
    fn out_of_range_values_name_file_line_and_field() {
        let e = parse("seed = 1\n\n[delay.master_to_slave]\ndelay_ms = 10.0\nloss = 1.5\n")
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "run.toml:5: delay.master_to_slave.loss: must be in [0, 1], got 1.5"
        );
        let e = parse("[delay.slave_to_master]\ndelay_ms = -3.0\n").unwrap_err();
        assert!(
            e.to_string()
                .starts_with("run.toml:2: delay.slave_to_master.delay_ms"),
            "{e}"
        );
        let e = parse("[rates]\nmaster_hz = 0.0\n").unwrap_err();
        assert!(
            e.to_string().starts_with("run.toml:2: rates.master_hz"),
            "{e}"
        );
        let e = parse("[delay.master_to_slave]\ndelay_ms = 2000.0\n").unwrap_err();
        assert!(e.to_string().contains("exceeds link.max_delay_ms"), "{e}");
        let e = parse("[vehicle]\nwheelbase_m = -2.8\nfront_overhang_m = 0.96\nrear_overhang_m = 0.929\nwidth_m = 1.942\nv_max_mps = 3.0\na_max_mps2 = 2.0\nphi_max_rad = 0.85\nomega_max_radps = 0.7\n").unwrap_err();
        assert!(
            e.to_string().starts_with("run.toml:2: vehicle.wheelbase_m"),
            "{e}"
        );
    }

    #[test]
    fn overrides_apply_to_both_directions_and_are_checked() {
        let mut c = Config::default();
        c.apply_overrides(&Overrides {
            delay_ms: Some(100.0),
            loss: Some(0.2),
            seed: Some(9),
            ..Overrides::default()
        })
        .unwrap();
        assert_eq!(c.delay.master_to_slave.delay_ms, 100.0);
        assert_eq!(c.delay.slave_to_master.delay_ms, 100.0);
        assert_eq!(c.delay.slave_to_master.loss, 0.2);
        assert_eq!(c.seed, 9);
        assert!((c.command_timeout_ms() - 350.0).abs() < 1e-9);
        for (o, flag) in [
            (
                Overrides {
                    delay_ms: Some(-1.0),
                    ..Default::default()
                },
                "--delay-ms",
            ),
            (
                Overrides {
                    jitter_ms: Some(f64::NAN),
                    ..Default::default()
                },
                "--jitter-ms",
            ),
            (
                Overrides {
                    loss: Some(1.2),
                    ..Default::default()
                },
                "--loss",
            ),
        ] {
            let e = Config::default().apply_overrides(&o).unwrap_err();
            assert!(
                e.to_string().starts_with(&format!("command line: {flag}:")),
                "{e}"
            );
        }
        let e = Config::default()
            .apply_overrides(&Overrides {
                delay_ms: Some(5_000.0),
                ..Default::default()
            })
            .unwrap_err();
        assert!(
            e.to_string().contains("delay.master_to_slave.delay_ms"),
            "{e}"
        );
    }

    #[test]
    fn key_lines_are_found_per_table() {
        let text =
            "seed = 3\n[delay.master_to_slave]\nloss = 0.1\n[delay.slave_to_master]\nloss = 2\n";
        assert_eq!(find_key_line(text, "seed"), Some(1));
        assert_eq!(find_key_line(text, "delay.master_to_slave.loss"), Some(3));
        assert_eq!(find_key_line(text, "delay.slave_to_master.loss"), Some(5));
        assert_eq!(find_key_line(text, "gains.k_f1_mps_per_n"), None);
    }

    #[test]
    fn the_two_host_staleness_policy_is_read_and_checked() {
        let c = parse("[timeouts.link]\nbase_ms = 200.0\ncap_ms = 500.0\n").unwrap();
        assert_eq!(c.timeouts.link.base_ms, 200.0);
        assert_eq!(c.timeouts.link.gain, 1.0);
        assert_eq!(c.timeouts.link.timeout_ms(Some(150.0)), 350.0);
        assert_eq!(
            Config::default().timeouts.link.timeout_ms(Some(150.0)),
            400.0
        );
        let e = parse("[timeouts.link]\ncap_ms = 100.0\n").unwrap_err();
        assert!(
            e.to_string()
                .starts_with("run.toml:2: timeouts.link.cap_ms"),
            "{e}"
        );
    }
}
