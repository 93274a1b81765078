//! The messages of the joystick link, with their units, ranges and bit flags.
//!
//! A message is the postcard encoding of [`Message`]: a varint tag (the variant index below)
//! followed by the fields in declaration order (`u8` as one byte, `f32` as 4 bytes
//! little-endian IEEE-754, `u16`/`u32`/`u64` as LEB128 varints, unit enums as a varint index).
//! [`Message::validate`] enforces the documented ranges; the encoder and the decoder both call it,
//! so a decoded message is always in range.

use serde::{Deserialize, Serialize};

use crate::error::FieldError;

/// Largest hand force magnitude a sample may carry, N.
pub const MAX_FORCE_N: f32 = 1000.0;

/// Which end of the link sent a [`Hello`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Role {
    /// The host (the master process). Encoded `0x00`.
    Host,
    /// The joystick device (firmware or emulator). Encoded `0x01`.
    Device,
}

/// Version handshake, sent both ways (tag 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Hello {
    /// Who sends it.
    pub role: Role,
    /// Newest protocol version the sender speaks (this crate: [`crate::PROTOCOL_VERSION`]).
    pub protocol_version: u8,
    /// Oldest protocol version the sender still accepts; `<= protocol_version`.
    pub min_protocol_version: u8,
    /// Sender firmware/software version `[major, minor, patch]`.
    pub software_version: [u8; 3],
    /// Device serial number (host: 0).
    pub device_id: u32,
}

/// Bits of [`ForceSample::status`].
pub mod sample_status {
    /// At least one axis is at or beyond the configured force range.
    pub const SATURATED: u8 = 1 << 0;
    /// The force sensor failed its self-check; the values are not valid.
    pub const SENSOR_FAULT: u8 = 1 << 1;
    /// The device's host watchdog expired: servos are relaxed to neutral.
    pub const HOST_TIMEOUT: u8 = 1 << 2;
    /// At least one fault is latched (see [`super::FaultReport`]).
    pub const FAULT_LATCHED: u8 = 1 << 3;
    /// All bits defined by protocol version 1.
    pub const ALL: u8 = SATURATED | SENSOR_FAULT | HOST_TIMEOUT | FAULT_LATCHED;
}

/// One hand-force measurement, device to host at the configured rate (tag 1). The frame
/// header's `seq` and `t_us` are the sample's sequence number and sampling time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ForceSample {
    /// Axis 1 (longitudinal, push forward positive) hand force, N, finite, `|f1_n| <= 1000`.
    pub f1_n: f32,
    /// Axis 2 (steering, left positive) hand force, N, finite, `|f2_n| <= 1000`.
    pub f2_n: f32,
    /// Bits of [`sample_status`]; undefined bits must be zero.
    pub status: u8,
}

/// Bits of [`PositionCommand::flags`].
pub mod command_flags {
    /// The host is in a fault state (stale joystick or vehicle state): go to neutral.
    pub const NEUTRAL: u8 = 1 << 0;
    /// The host has no valid sample to echo; the `echo_*` fields are zero.
    pub const NO_ECHO: u8 = 1 << 1;
    /// All bits defined by protocol version 1.
    pub const ALL: u8 = NEUTRAL | NO_ECHO;
}

/// The haptic cue, host to device once per host cycle (tag 2): servo target positions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PositionCommand {
    /// Axis 1 target position, normalised travel in `[-1, 1]` (from vehicle speed).
    pub p1: f32,
    /// Axis 2 target position, normalised travel in `[-1, 1]` (from steering angle).
    pub p2: f32,
    /// Bits of [`command_flags`]; undefined bits must be zero.
    pub flags: u8,
    /// `seq` of the newest [`ForceSample`] the host had when it computed this command.
    pub echo_seq: u32,
    /// `t_us` of that sample (device clock), for round-trip measurement at the device.
    pub echo_t_us: u64,
    /// How long the host held that sample before sending this command, us (saturating at
    /// `u32::MAX`): the device subtracts it to separate link latency from host loop phase.
    pub echo_hold_us: u32,
}

/// Latched/active fault bits of [`FaultReport`].
pub mod fault {
    /// The force sensor saturated.
    pub const SENSOR_SATURATED: u16 = 1 << 0;
    /// The force sensor failed.
    pub const SENSOR_FAILURE: u16 = 1 << 1;
    /// Servo 1 over-current or over-temperature.
    pub const SERVO1: u16 = 1 << 2;
    /// Servo 2 over-current or over-temperature.
    pub const SERVO2: u16 = 1 << 3;
    /// No valid host frame within the host timeout.
    pub const HOST_TIMEOUT: u16 = 1 << 4;
    /// The host's protocol version is not accepted.
    pub const VERSION_MISMATCH: u16 = 1 << 5;
    /// Supply under-voltage.
    pub const UNDERVOLTAGE: u16 = 1 << 6;
    /// The device dropped received frames (CRC or framing errors).
    pub const RX_FRAME_ERRORS: u16 = 1 << 7;
    /// A [`super::Config`] was out of range and was not applied.
    pub const CONFIG_REJECTED: u16 = 1 << 8;
    /// All bits defined by protocol version 1.
    pub const ALL: u16 = 0x01FF;
}

/// Fault state, device to host on every change and at 1 Hz while any fault is latched (tag 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct FaultReport {
    /// Faults latched since the last [`ClearFaults`] (bits of [`fault`]).
    pub latched: u16,
    /// Faults active now (bits of [`fault`]); `active` is a subset of `latched`.
    pub active: u16,
}

/// Link configuration (tag 5): host to device as a request, device to host as the values in
/// effect (sent after every request and after the device's [`Hello`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Config {
    /// ForceSample rate, Hz, `1..=1000` (default 50).
    pub sample_rate_hz: u16,
    /// Force range per axis, N, `0 < force_range_n <= 1000` (default 100).
    pub force_range_n: f32,
    /// Servo travel limit, normalised, `0 < position_limit <= 1` (default 1).
    pub position_limit: f32,
    /// Device host-watchdog timeout, ms, `20..=10000` (default 500).
    pub host_timeout_ms: u16,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            sample_rate_hz: 50,
            force_range_n: 100.0,
            position_limit: 1.0,
            host_timeout_ms: 500,
        }
    }
}

/// Host to device (tag 6): clear the latched faults in `mask` that are no longer active.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ClearFaults {
    /// Bits of [`fault`] to clear.
    pub mask: u16,
}

/// Every message of protocol version 1. The variant index is the wire tag.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Message {
    /// Tag 0: version handshake.
    Hello(Hello),
    /// Tag 1: hand force sample (device to host).
    ForceSample(ForceSample),
    /// Tag 2: haptic cue (host to device).
    PositionCommand(PositionCommand),
    /// Tag 3: keep-alive without payload, both ways.
    Heartbeat,
    /// Tag 4: fault state (device to host).
    FaultReport(FaultReport),
    /// Tag 5: configuration request / configuration in effect.
    Config(Config),
    /// Tag 6: clear latched faults (host to device).
    ClearFaults(ClearFaults),
}

fn finite_within(field: &'static str, value: f32, lo: f32, hi: f32) -> Result<(), FieldError> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(FieldError {
            field,
            value: f64::from(value),
        })
    }
}

fn int_within(field: &'static str, value: u64, lo: u64, hi: u64) -> Result<(), FieldError> {
    if value >= lo && value <= hi {
        Ok(())
    } else {
        Err(FieldError {
            field,
            value: value as f64,
        })
    }
}

impl Message {
    /// The wire tag of this message (the postcard variant index).
    pub fn tag(&self) -> u8 {
        match self {
            Message::Hello(_) => 0,
            Message::ForceSample(_) => 1,
            Message::PositionCommand(_) => 2,
            Message::Heartbeat => 3,
            Message::FaultReport(_) => 4,
            Message::Config(_) => 5,
            Message::ClearFaults(_) => 6,
        }
    }

    /// Checks every field against the documented range; names the first offending field.
    pub fn validate(&self) -> Result<(), FieldError> {
        match self {
            Message::Hello(h) => int_within(
                "hello.min_protocol_version",
                u64::from(h.min_protocol_version),
                0,
                u64::from(h.protocol_version),
            ),
            Message::ForceSample(s) => {
                finite_within("force_sample.f1_n", s.f1_n, -MAX_FORCE_N, MAX_FORCE_N)?;
                finite_within("force_sample.f2_n", s.f2_n, -MAX_FORCE_N, MAX_FORCE_N)?;
                int_within(
                    "force_sample.status",
                    u64::from(s.status & !sample_status::ALL),
                    0,
                    0,
                )
            }
            Message::PositionCommand(c) => {
                finite_within("position_command.p1", c.p1, -1.0, 1.0)?;
                finite_within("position_command.p2", c.p2, -1.0, 1.0)?;
                int_within(
                    "position_command.flags",
                    u64::from(c.flags & !command_flags::ALL),
                    0,
                    0,
                )
            }
            Message::Heartbeat => Ok(()),
            Message::FaultReport(f) => {
                int_within(
                    "fault_report.latched",
                    u64::from(f.latched & !fault::ALL),
                    0,
                    0,
                )?;
                int_within(
                    "fault_report.active",
                    u64::from(f.active & !f.latched),
                    0,
                    0,
                )
            }
            Message::Config(c) => {
                int_within(
                    "config.sample_rate_hz",
                    u64::from(c.sample_rate_hz),
                    1,
                    1000,
                )?;
                finite_within(
                    "config.force_range_n",
                    c.force_range_n,
                    f32::MIN_POSITIVE,
                    MAX_FORCE_N,
                )?;
                finite_within(
                    "config.position_limit",
                    c.position_limit,
                    f32::MIN_POSITIVE,
                    1.0,
                )?;
                int_within(
                    "config.host_timeout_ms",
                    u64::from(c.host_timeout_ms),
                    20,
                    10_000,
                )
            }
            Message::ClearFaults(c) => {
                int_within("clear_faults.mask", u64::from(c.mask & !fault::ALL), 0, 0)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn non_finite_force_is_rejected_and_named() {
        let m = Message::ForceSample(ForceSample {
            f1_n: 1.0,
            f2_n: f32::NAN,
            status: 0,
        });
        let e = m.validate().unwrap_err();
        assert_eq!(e.field, "force_sample.f2_n");
    }

    #[test]
    fn position_outside_travel_is_rejected() {
        let m = Message::PositionCommand(PositionCommand {
            p1: 1.5,
            p2: 0.0,
            flags: 0,
            echo_seq: 0,
            echo_t_us: 0,
            echo_hold_us: 0,
        });
        assert_eq!(m.validate().unwrap_err().field, "position_command.p1");
    }

    #[test]
    fn active_fault_must_be_latched() {
        let m = Message::FaultReport(FaultReport {
            latched: 0,
            active: fault::SERVO1,
        });
        assert_eq!(m.validate().unwrap_err().field, "fault_report.active");
        let ok = Message::FaultReport(FaultReport {
            latched: fault::SERVO1,
            active: fault::SERVO1,
        });
        assert!(ok.validate().is_ok());
    }

    #[test]
    fn default_config_is_valid_and_zero_rate_is_not() {
        assert!(Message::Config(Config::default()).validate().is_ok());
        let bad = Message::Config(Config {
            sample_rate_hz: 0,
            ..Config::default()
        });
        assert_eq!(bad.validate().unwrap_err().field, "config.sample_rate_hz");
    }

    #[test]
    fn undefined_status_bits_are_rejected() {
        let m = Message::ForceSample(ForceSample {
            f1_n: 0.0,
            f2_n: 0.0,
            status: 0x80,
        });
        assert_eq!(m.validate().unwrap_err().field, "force_sample.status");
    }
}
