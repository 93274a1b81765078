//! The two ends of the link and the Zenoh key expressions between them.
//!
//! The **station** is the operator's host (the master runs there): it listens, puts operator
//! commands and reads vehicle states. The **vehicle** runs the slave: it connects (as a vehicle
//! behind NAT would), puts vehicle states and reads operator commands. Each side also puts a
//! heartbeat frame when it has had no data to send for a while, so that round trip and clock
//! offset are measured before (and while) the master or slave is not running.
//!
//! Keys are versioned: `hsc/v1/<link>/operator_command`, `hsc/v1/<link>/vehicle_state`,
//! `hsc/v1/<link>/heartbeat/station`, `hsc/v1/<link>/heartbeat/vehicle`. `<link>` names one
//! station <-> vehicle pair (one Zenoh key segment).

use serde::{Deserialize, Serialize};

/// Version segment of every key expression; bumped with an incompatible wire change.
pub const KEY_VERSION: &str = "v1";

/// One end of the link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    /// The operator station (next to the master).
    #[value(alias = "master")]
    Station,
    /// The vehicle (next to the slave).
    #[value(alias = "slave")]
    Vehicle,
}

impl Side {
    /// The other end.
    pub fn peer(self) -> Side {
        match self {
            Side::Station => Side::Vehicle,
            Side::Vehicle => Side::Station,
        }
    }

    /// The role name, as used in certificate common names (`<role>.<device>`).
    pub fn role(self) -> &'static str {
        match self {
            Side::Station => "station",
            Side::Vehicle => "vehicle",
        }
    }

    /// Numeric code used in [`shared::link_stats::LinkStats::side`].
    pub fn code(self) -> u32 {
        match self {
            Side::Station => 0,
            Side::Vehicle => 1,
        }
    }
}

impl std::fmt::Display for Side {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.role())
    }
}

/// Why a link name cannot be used as a key segment.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("link name {name:?}: must be 1 to 64 characters of [A-Za-z0-9_-]")]
pub struct LinkNameError {
    /// The rejected name.
    pub name: String,
}

/// The key expressions of one link.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    /// Operator commands, station -> vehicle.
    pub operator_command: String,
    /// Vehicle states, vehicle -> station.
    pub vehicle_state: String,
    /// Heartbeats put by the station.
    pub heartbeat_station: String,
    /// Heartbeats put by the vehicle.
    pub heartbeat_vehicle: String,
    /// Bare ping-pong probes put by the station (benches only).
    pub probe_station: String,
    /// Bare ping-pong probes put by the vehicle (benches only).
    pub probe_vehicle: String,
}

impl Keys {
    /// The keys of link `name` (checked: one key segment without wildcards).
    pub fn new(name: &str) -> Result<Self, LinkNameError> {
        let ok = !name.is_empty()
            && name.len() <= 64
            && name
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
        if !ok {
            return Err(LinkNameError {
                name: name.to_string(),
            });
        }
        let k = |s: &str| format!("hsc/{KEY_VERSION}/{name}/{s}");
        Ok(Self {
            operator_command: k("operator_command"),
            vehicle_state: k("vehicle_state"),
            heartbeat_station: k("heartbeat/station"),
            heartbeat_vehicle: k("heartbeat/vehicle"),
            probe_station: k("probe/station"),
            probe_vehicle: k("probe/vehicle"),
        })
    }

    /// The data key `side` puts.
    pub fn data_out(&self, side: Side) -> &str {
        match side {
            Side::Station => &self.operator_command,
            Side::Vehicle => &self.vehicle_state,
        }
    }

    /// The heartbeat key `side` puts.
    pub fn heartbeat_out(&self, side: Side) -> &str {
        match side {
            Side::Station => &self.heartbeat_station,
            Side::Vehicle => &self.heartbeat_vehicle,
        }
    }

    /// The probe key `side` puts.
    pub fn probe_out(&self, side: Side) -> &str {
        match side {
            Side::Station => &self.probe_station,
            Side::Vehicle => &self.probe_vehicle,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_versioned_and_per_direction() {
        let k = Keys::new("car-07").unwrap();
        assert_eq!(k.operator_command, "hsc/v1/car-07/operator_command");
        assert_eq!(k.data_out(Side::Vehicle), "hsc/v1/car-07/vehicle_state");
        assert_eq!(
            k.heartbeat_out(Side::Station),
            "hsc/v1/car-07/heartbeat/station"
        );
        assert_eq!(Side::Station.peer(), Side::Vehicle);
        assert_eq!(Side::Vehicle.role(), "vehicle");
    }

    #[test]
    fn bad_link_names_are_refused() {
        for bad in ["", "a/b", "*", "a b", &"x".repeat(65)] {
            assert!(Keys::new(bad).is_err(), "{bad:?}");
        }
    }
}
