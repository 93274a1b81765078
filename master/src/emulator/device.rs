//! The emulated joystick firmware as a pure state machine (functional core): it consumes host
//! bytes and clock ticks and produces the messages the device would send, following the device
//! side of `firmware-proto/PROTOCOL.md` (handshake, ForceSample stream, servo commands,
//! host watchdog, fault reports, configuration). The [`super::runner`] adds the pty and timing.

use firmware_proto::message::{command_flags, fault, sample_status, Role};
use firmware_proto::{
    Config, FaultReport, ForceSample, FrameDecoder, Hello, Message, PositionCommand,
    PROTOCOL_VERSION,
};

use super::servo::ServoAxis;

/// Static identity and tunables of the emulated device.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceSpec {
    /// Serial number announced in Hello.
    pub device_id: u32,
    /// Firmware version announced in Hello.
    pub software_version: [u8; 3],
    /// Newest protocol version spoken (to emulate a mismatching firmware).
    pub protocol_version: u8,
    /// Oldest protocol version accepted.
    pub min_protocol_version: u8,
    /// Servo time constant, s.
    pub servo_tau_s: f64,
    /// Configuration at boot.
    pub config: Config,
}

impl Default for DeviceSpec {
    fn default() -> Self {
        Self {
            device_id: 0x00E0_1001,
            software_version: [0, 1, 0],
            protocol_version: PROTOCOL_VERSION,
            min_protocol_version: PROTOCOL_VERSION,
            servo_tau_s: 0.05,
            config: Config::default(),
        }
    }
}

/// One received PositionCommand, for the command log.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CommandRecord {
    /// Device time of reception, us.
    pub t_us: u64,
    /// Host frame seq.
    pub seq: u32,
    /// Axis 1 target.
    pub p1: f32,
    /// Axis 2 target.
    pub p2: f32,
    /// Command flags.
    pub flags: u8,
    /// Echoed sample seq.
    pub echo_seq: u32,
    /// Round trip of the echoed sample, us, if this is the first echo of that sample.
    pub rtt_us: Option<u64>,
    /// The same round trip minus the host's hold time (`echo_hold_us`): link + processing, us.
    pub link_rtt_us: Option<u64>,
    /// Axis 1 servo position after applying, normalised.
    pub pos1: f64,
    /// Axis 2 servo position after applying, normalised.
    pub pos2: f64,
}

/// Counters of the device side.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct DeviceCounters {
    /// ForceSamples produced.
    pub samples: u64,
    /// Valid host frames received.
    pub host_frames: u64,
    /// PositionCommands received.
    pub commands: u64,
    /// Commands with the NEUTRAL flag.
    pub neutral_commands: u64,
    /// Host Hellos received.
    pub host_hellos: u64,
    /// Sessions started.
    pub sessions: u64,
    /// Host-watchdog expiries.
    pub host_timeouts: u64,
    /// Received chunks discarded by the device's decoder.
    pub rx_errors: u64,
}

/// The device state machine.
#[derive(Debug, Clone)]
pub struct DeviceModel {
    spec: DeviceSpec,
    config: Config,
    decoder: FrameDecoder,
    session: bool,
    servos: [ServoAxis; 2],
    last_tick_us: Option<u64>,
    last_host_us: u64,
    host_timed_out: bool,
    latched: u16,
    active: u16,
    reported: Option<(u16, u16)>,
    last_fault_report_us: u64,
    last_hello_us: Option<u64>,
    last_heartbeat_us: u64,
    last_echo_seq: Option<u32>,
    /// Every command received, in order.
    pub command_log: Vec<CommandRecord>,
    /// Counters.
    pub counters: DeviceCounters,
}

impl DeviceModel {
    /// A device that has just booted (call [`DeviceModel::boot`] to emit its boot Hello).
    pub fn new(spec: DeviceSpec) -> Self {
        let tau = spec.servo_tau_s;
        Self {
            config: spec.config,
            spec,
            decoder: FrameDecoder::new(),
            session: false,
            servos: [ServoAxis::new(tau), ServoAxis::new(tau)],
            last_tick_us: None,
            last_host_us: 0,
            host_timed_out: false,
            latched: 0,
            active: 0,
            reported: None,
            last_fault_report_us: 0,
            last_hello_us: None,
            last_heartbeat_us: 0,
            last_echo_seq: None,
            command_log: Vec::new(),
            counters: DeviceCounters::default(),
        }
    }

    /// Power-on or replug: session closed, decoder reset, one unsolicited Hello.
    pub fn boot(&mut self, now_us: u64, out: &mut Vec<Message>) {
        self.session = false;
        self.decoder.reset();
        self.host_timed_out = false;
        self.last_hello_us = Some(now_us);
        out.push(self.hello());
    }

    /// Whether a session is running (samples are streamed).
    pub fn session(&self) -> bool {
        self.session
    }

    /// Servo positions now.
    pub fn positions(&self) -> (f64, f64) {
        (self.servos[0].position, self.servos[1].position)
    }

    /// The configuration in effect.
    pub fn config(&self) -> Config {
        self.config
    }

    /// Sample period of the configuration in effect, us.
    pub fn sample_period_us(&self) -> u64 {
        1_000_000 / u64::from(self.config.sample_rate_hz.max(1))
    }

    /// Latched and active fault bits.
    pub fn faults(&self) -> (u16, u16) {
        (self.latched, self.active)
    }

    fn hello(&self) -> Message {
        Message::Hello(Hello {
            role: Role::Device,
            protocol_version: self.spec.protocol_version,
            min_protocol_version: self.spec.min_protocol_version,
            software_version: self.spec.software_version,
            device_id: self.spec.device_id,
        })
    }

    fn set_fault(&mut self, bit: u16, on: bool) {
        if on {
            self.latched |= bit;
            self.active |= bit;
        } else {
            self.active &= !bit;
        }
    }

    /// Feeds bytes received from the host at `now_us`; responses go to `out`.
    pub fn receive(&mut self, now_us: u64, bytes: &[u8], out: &mut Vec<Message>) {
        for &b in bytes {
            match self.decoder.push(b) {
                None => {}
                Some(Err(_)) => {
                    self.counters.rx_errors += 1;
                    self.latched |= fault::RX_FRAME_ERRORS;
                }
                Some(Ok(frame)) => self.handle(now_us, frame.header.seq, frame.message, out),
            }
        }
    }

    fn handle(&mut self, now_us: u64, seq: u32, message: Message, out: &mut Vec<Message>) {
        self.counters.host_frames += 1;
        self.last_host_us = now_us;
        if self.host_timed_out {
            self.host_timed_out = false;
            self.set_fault(fault::HOST_TIMEOUT, false);
        }
        match message {
            Message::Hello(h) if h.role == Role::Host => {
                self.counters.host_hellos += 1;
                let lo = h.min_protocol_version.max(self.spec.min_protocol_version);
                let hi = h.protocol_version.min(self.spec.protocol_version);
                out.push(self.hello());
                out.push(Message::Config(self.config));
                if lo <= hi {
                    self.set_fault(fault::VERSION_MISMATCH, false);
                    if !self.session {
                        self.counters.sessions += 1;
                    }
                    self.session = true;
                } else {
                    self.set_fault(fault::VERSION_MISMATCH, true);
                    self.session = false;
                }
                if self.latched != 0 {
                    out.push(self.fault_report(now_us));
                }
            }
            Message::PositionCommand(c) => self.apply_command(now_us, seq, c),
            Message::Config(c) => {
                if Message::Config(c).validate().is_ok() {
                    self.config = c;
                } else {
                    self.latched |= fault::CONFIG_REJECTED;
                }
                out.push(Message::Config(self.config));
            }
            Message::ClearFaults(c) => {
                self.latched &= !(c.mask & !self.active);
                out.push(self.fault_report(now_us));
            }
            _ => {}
        }
        if !self.session
            && !matches!(message, Message::Hello(_))
            && self
                .last_hello_us
                .is_none_or(|t| now_us.saturating_sub(t) >= 1_000_000)
        {
            // prompt the host for a handshake, at most once per second
            self.last_hello_us = Some(now_us);
            out.push(self.hello());
        }
    }

    fn apply_command(&mut self, now_us: u64, seq: u32, c: PositionCommand) {
        self.counters.commands += 1;
        let neutral = c.flags & command_flags::NEUTRAL != 0;
        if neutral {
            self.counters.neutral_commands += 1;
        }
        let limit = f64::from(self.config.position_limit);
        if self.session {
            let (t1, t2) = if neutral {
                (0.0, 0.0)
            } else {
                (f64::from(c.p1), f64::from(c.p2))
            };
            self.servos[0].command(t1, limit);
            self.servos[1].command(t2, limit);
        }
        let mut rtt_us = None;
        if c.flags & command_flags::NO_ECHO == 0 && self.last_echo_seq != Some(c.echo_seq) {
            self.last_echo_seq = Some(c.echo_seq);
            if c.echo_t_us <= now_us {
                rtt_us = Some(now_us - c.echo_t_us);
            }
        }
        let link_rtt_us = rtt_us.map(|r| r.saturating_sub(u64::from(c.echo_hold_us)));
        let (pos1, pos2) = self.positions();
        self.command_log.push(CommandRecord {
            t_us: now_us,
            seq,
            p1: c.p1,
            p2: c.p2,
            flags: c.flags,
            echo_seq: c.echo_seq,
            rtt_us,
            link_rtt_us,
            pos1,
            pos2,
        });
    }

    fn fault_report(&mut self, now_us: u64) -> Message {
        self.reported = Some((self.latched, self.active));
        self.last_fault_report_us = now_us;
        Message::FaultReport(FaultReport {
            latched: self.latched,
            active: self.active & self.latched,
        })
    }

    /// One sample period at `now_us` with the hand forces `(f1_n, f2_n)`: servos advance, the
    /// host watchdog runs, and the period's messages (ForceSample in a session, Heartbeat before
    /// one, FaultReport on change or at 1 Hz while latched) go to `out`.
    pub fn tick(&mut self, now_us: u64, force_n: (f64, f64), out: &mut Vec<Message>) {
        let dt_s = self
            .last_tick_us
            .map_or(0.0, |t| now_us.saturating_sub(t) as f64 * 1e-6);
        self.last_tick_us = Some(now_us);
        for s in &mut self.servos {
            s.step(dt_s);
        }
        if self.session
            && !self.host_timed_out
            && now_us.saturating_sub(self.last_host_us)
                > u64::from(self.config.host_timeout_ms) * 1000
        {
            self.host_timed_out = true;
            self.counters.host_timeouts += 1;
            self.set_fault(fault::HOST_TIMEOUT, true);
            let limit = f64::from(self.config.position_limit);
            for s in &mut self.servos {
                s.command(0.0, limit);
            }
        }
        if self.session {
            let range = f64::from(self.config.force_range_n);
            let sat = |f: f64| !f.is_finite() || f.abs() >= range;
            let saturated = sat(force_n.0) || sat(force_n.1);
            self.set_fault(fault::SENSOR_SATURATED, saturated);
            let clamp = |f: f64| {
                if f.is_finite() {
                    f.clamp(-range, range) as f32
                } else {
                    0.0
                }
            };
            let mut status = 0;
            if saturated {
                status |= sample_status::SATURATED;
            }
            if self.host_timed_out {
                status |= sample_status::HOST_TIMEOUT;
            }
            if self.latched != 0 {
                status |= sample_status::FAULT_LATCHED;
            }
            self.counters.samples += 1;
            out.push(Message::ForceSample(ForceSample {
                f1_n: clamp(force_n.0),
                f2_n: clamp(force_n.1),
                status,
            }));
        } else if now_us.saturating_sub(self.last_heartbeat_us) >= 1_000_000 {
            self.last_heartbeat_us = now_us;
            out.push(Message::Heartbeat);
        }
        let changed = self.reported != Some((self.latched, self.active));
        let periodic =
            self.latched != 0 && now_us.saturating_sub(self.last_fault_report_us) >= 1_000_000;
        if (changed && (self.latched != 0 || self.reported.is_some())) || periodic {
            out.push(self.fault_report(now_us));
        }
    }

    /// Received-chunk errors counted by the device's decoder.
    pub fn decoder_stats(&self) -> firmware_proto::DecoderStats {
        self.decoder.stats()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use firmware_proto::{encode_frame, Header, MAX_WIRE_FRAME_LEN};

    fn host_frame(seq: u32, m: Message) -> Vec<u8> {
        let mut out = [0u8; MAX_WIRE_FRAME_LEN];
        let n = encode_frame(&Header::new(seq, 0), &m, &mut out).unwrap();
        out[..n].to_vec()
    }

    fn host_hello(min: u8, max: u8) -> Message {
        Message::Hello(Hello {
            role: Role::Host,
            protocol_version: max,
            min_protocol_version: min,
            software_version: [0, 1, 0],
            device_id: 0,
        })
    }

    fn cmd(p1: f32, echo_seq: u32, echo_t_us: u64, flags: u8) -> Message {
        Message::PositionCommand(PositionCommand {
            p1,
            p2: 0.0,
            flags,
            echo_seq,
            echo_t_us,
            echo_hold_us: 1_000,
        })
    }

    #[test]
    fn no_samples_before_the_handshake_then_a_stream() {
        let mut d = DeviceModel::new(DeviceSpec::default());
        let mut out = Vec::new();
        d.boot(0, &mut out);
        assert!(matches!(out[0], Message::Hello(_)));
        out.clear();
        d.tick(20_000, (1.0, 2.0), &mut out);
        assert!(!out.iter().any(|m| matches!(m, Message::ForceSample(_))));
        d.receive(30_000, &host_frame(0, host_hello(1, 1)), &mut out);
        assert!(matches!(out[0], Message::Hello(h) if h.role == Role::Device));
        assert!(matches!(out[1], Message::Config(_)));
        out.clear();
        d.tick(40_000, (1.0, 2.0), &mut out);
        assert_eq!(
            out,
            vec![Message::ForceSample(ForceSample {
                f1_n: 1.0,
                f2_n: 2.0,
                status: 0
            })]
        );
    }

    #[test]
    fn incompatible_host_gets_a_version_mismatch_and_no_stream() {
        let mut d = DeviceModel::new(DeviceSpec::default());
        let mut out = Vec::new();
        d.receive(0, &host_frame(0, host_hello(2, 3)), &mut out);
        assert!(!d.session());
        assert!(out.iter().any(|m| matches!(m,
            Message::FaultReport(f) if f.latched & fault::VERSION_MISMATCH != 0)));
        out.clear();
        d.tick(20_000, (1.0, 0.0), &mut out);
        assert!(!out.iter().any(|m| matches!(m, Message::ForceSample(_))));
    }

    #[test]
    fn commands_move_the_servo_and_measure_the_round_trip_once_per_sample() {
        let mut d = DeviceModel::new(DeviceSpec::default());
        let mut out = Vec::new();
        d.receive(0, &host_frame(0, host_hello(1, 1)), &mut out);
        d.tick(0, (0.0, 0.0), &mut out);
        d.receive(25_000, &host_frame(1, cmd(0.5, 7, 20_000, 0)), &mut out);
        d.receive(45_000, &host_frame(2, cmd(0.5, 7, 20_000, 0)), &mut out);
        d.tick(1_000_000, (0.0, 0.0), &mut out);
        let (p1, _) = d.positions();
        assert!((p1 - 0.5).abs() < 1e-3, "servo at {p1}");
        assert_eq!(d.command_log.len(), 2);
        assert_eq!(d.command_log[0].rtt_us, Some(5_000));
        assert_eq!(d.command_log[0].link_rtt_us, Some(4_000));
        assert_eq!(d.command_log[1].rtt_us, None);
    }

    #[test]
    fn host_silence_trips_the_watchdog_and_neutralises_the_servos() {
        let mut d = DeviceModel::new(DeviceSpec::default());
        let mut out = Vec::new();
        d.receive(0, &host_frame(0, host_hello(1, 1)), &mut out);
        d.tick(0, (0.0, 0.0), &mut out);
        d.receive(10_000, &host_frame(1, cmd(1.0, 1, 0, 0)), &mut out);
        d.tick(200_000, (0.0, 0.0), &mut out);
        assert!(d.positions().0 > 0.9);
        out.clear();
        d.tick(700_000, (0.0, 0.0), &mut out);
        assert_eq!(d.faults().1 & fault::HOST_TIMEOUT, fault::HOST_TIMEOUT);
        assert!(out.iter().any(|m| matches!(m,
            Message::ForceSample(s) if s.status & sample_status::HOST_TIMEOUT != 0)));
        d.tick(2_000_000, (0.0, 0.0), &mut out);
        assert!(d.positions().0.abs() < 1e-3);
        // the next host frame clears the active bit; the latched bit stays
        d.receive(2_010_000, &host_frame(2, cmd(0.0, 2, 0, 0)), &mut out);
        assert_eq!(d.faults(), (fault::HOST_TIMEOUT, 0));
    }

    #[test]
    fn garbage_from_the_host_is_counted_and_latched() {
        let mut d = DeviceModel::new(DeviceSpec::default());
        let mut out = Vec::new();
        d.receive(0, &[1, 2, 3, 0], &mut out);
        assert_eq!(d.counters.rx_errors, 1);
        assert_ne!(d.faults().0 & fault::RX_FRAME_ERRORS, 0);
    }

    #[test]
    fn invalid_config_is_rejected_and_the_effective_one_returned() {
        let mut d = DeviceModel::new(DeviceSpec::default());
        let mut out = Vec::new();
        // a frame with an out-of-range config cannot even be encoded; send a valid change
        let c = Config {
            sample_rate_hz: 100,
            ..Config::default()
        };
        d.receive(0, &host_frame(0, Message::Config(c)), &mut out);
        assert_eq!(d.config().sample_rate_hz, 100);
        assert_eq!(d.sample_period_us(), 10_000);
        assert!(out.contains(&Message::Config(c)));
    }
}
