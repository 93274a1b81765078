//! `joystick-emu`: the haptic joystick emulator on a pseudo-terminal.
//!
//! Prints the device path the host should open on the first line of stdout (and the path again
//! after every reconnect), streams ForceSamples, applies PositionCommands, injects the requested
//! faults and writes a summary JSON at the end. Example:
//!
//! ```text
//! joystick-emu --link /tmp/joy0 --csv forces.csv --duration-s 10 --summary-json emu.json
//! master --joystick serial:/tmp/joy0 ...
//! ```
//!
//! `--operator-case N` puts the scripted operator behind the stick, closed loop: it watches the
//! vehicle state (iceoryx2 `VehicleState`, `--iox-prefix` of master and slave, delayed by
//! `--delay-ms`) and pushes the way an operator of case N would
//! (`master::emulator::operator_link`). `--csv` replays recorded forces instead (open loop).
//! With `--truth-log FILE` the operator's true intention per force sample goes into FILE (JSON
//! lines `{"t_ns":..,"command_stamp_ns":null,"sector":3}`, `sector` `null` while released; see
//! `master::emulator::operator_link`), the ground truth `demo` scores the decoded intention
//! against; it never goes on the wire.

use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use anyhow::{bail, Context, Result};
use clap::Parser;
use firmware_proto::Config;
use master::emulator::operator_link::{OperatorLink, OperatorLinkSpec, TruthLog};
use master::emulator::{self, DeviceSpec, EmulatorConfig, EndpointSpec, FaultPlan, ForceProfile};
use operator_model::operator::OperatorParams;

/// Haptic joystick emulator (device side of firmware-proto/PROTOCOL.md) on a pty.
#[derive(Debug, Parser)]
#[command(name = "joystick-emu", version)]
struct Args {
    /// Keep a symlink at this path pointing at the current pty slave (re-pointed on replug).
    #[arg(long)]
    link: Option<PathBuf>,
    /// Use an existing serial device instead of a pty (PATH or PATH@BAUD).
    #[arg(long, conflicts_with = "link")]
    device: Option<String>,
    /// Force CSV `t,f1,f2` (s, N, N); linear interpolation, last row held.
    #[arg(long, conflicts_with_all = ["profile", "operator_case"])]
    csv: Option<PathBuf>,
    /// Closed-loop scripted operator of this case of `--scenario` (sees the delayed vehicle
    /// state over iceoryx2 and pushes the stick).
    #[arg(long, value_name = "N", conflicts_with = "profile")]
    operator_case: Option<u32>,
    /// Scenario file of `--operator-case` (default: the built-in copy of `scenarios/paper.toml`).
    #[arg(long, value_name = "FILE")]
    scenario: Option<PathBuf>,
    /// `--operator-case`: write the operator's true intention per force sample here (JSON
    /// lines: local monotonic time, command stamp if known, sector or null).
    #[arg(long, value_name = "FILE", requires = "operator_case")]
    truth_log: Option<PathBuf>,
    /// Obstacle index (0-based) the operator sees revealed at t0 (repeatable).
    #[arg(long, value_name = "K")]
    reveal: Vec<usize>,
    /// iceoryx2 prefix of master and slave (the operator's screen).
    #[arg(long, default_value = hsc_cli::DEFAULT_IOX_PREFIX)]
    iox_prefix: String,
    /// One-way link delay, each way, ms: the operator's screen lags the vehicle by it.
    #[arg(long, default_value_t = 0.0)]
    delay_ms: f64,
    /// Scripted profile: `constant:F1,F2` or `sine:A1,A2,FREQ_HZ` (default constant:0,0).
    #[arg(long)]
    profile: Option<String>,
    /// Stop after this many seconds (default: until SIGINT/SIGTERM).
    #[arg(long)]
    duration_s: Option<f64>,
    /// Write the run summary JSON here.
    #[arg(long)]
    summary_json: Option<PathBuf>,
    /// Log every PositionCommand received as CSV here.
    #[arg(long)]
    command_log: Option<PathBuf>,
    /// ForceSample rate, Hz.
    #[arg(long, default_value_t = 50)]
    rate_hz: u16,
    /// Servo time constant, s.
    #[arg(long, default_value_t = 0.05)]
    servo_tau_s: f64,
    /// Device host-watchdog timeout, ms.
    #[arg(long, default_value_t = 500)]
    host_timeout_ms: u16,
    /// Protocol version the emulated firmware speaks (to test a mismatch).
    #[arg(long, default_value_t = firmware_proto::PROTOCOL_VERSION)]
    protocol_version: u8,
    /// Garbage bytes per second written between frames.
    #[arg(long, default_value_t = 0.0)]
    garbage_bytes_per_s: f64,
    /// Probability a frame is dropped.
    #[arg(long, default_value_t = 0.0)]
    drop_prob: f64,
    /// Probability a frame is sent with a corrupted CRC.
    #[arg(long, default_value_t = 0.0)]
    corrupt_crc_prob: f64,
    /// Transmitter stall start, s (with --stall-for-s).
    #[arg(long, requires = "stall_for_s")]
    stall_at_s: Option<f64>,
    /// Transmitter stall length, s.
    #[arg(long, requires = "stall_at_s")]
    stall_for_s: Option<f64>,
    /// Unplug at this time, s (with --reconnect-after-s).
    #[arg(long, requires = "reconnect_after_s")]
    disconnect_at_s: Option<f64>,
    /// Plug in again this many seconds after the unplug (new pty, symlink re-pointed).
    #[arg(long, requires = "disconnect_at_s")]
    reconnect_after_s: Option<f64>,
    /// Align the sample clock so samples arrive this long before the host's loop tick
    /// (estimated from its commands); cuts the sample's wait in the host. Off by default.
    #[arg(long)]
    phase_lead_ms: Option<f64>,
    /// Seed of the fault injector.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

fn probability(name: &str, p: f64) -> Result<f64> {
    if !(0.0..=1.0).contains(&p) {
        bail!("--{name} must be in [0, 1], got {p}");
    }
    Ok(p)
}

fn main() -> Result<()> {
    let args = Args::parse();
    let endpoint = match &args.device {
        Some(spec) => {
            let s: master::serial_source::SerialSpec = spec.parse()?;
            EndpointSpec::Device {
                path: s.path,
                baud: s.baud,
            }
        }
        None => EndpointSpec::Pty {
            link: args.link.clone(),
        },
    };
    let profile = match (&args.csv, &args.profile) {
        (Some(csv), _) => ForceProfile::from_csv_file(csv)?,
        (None, Some(p)) => ForceProfile::parse(p)?,
        (None, None) => ForceProfile::Constant {
            f1_n: 0.0,
            f2_n: 0.0,
        },
    };
    let config = Config {
        sample_rate_hz: args.rate_hz,
        host_timeout_ms: args.host_timeout_ms,
        ..Config::default()
    };
    firmware_proto::Message::Config(config)
        .validate()
        .context("--rate-hz / --host-timeout-ms")?;
    if !args.garbage_bytes_per_s.is_finite() || args.garbage_bytes_per_s < 0.0 {
        bail!("--garbage-bytes-per-s must be >= 0");
    }
    let positive = |name: &str, v: Option<f64>| -> Result<Option<f64>> {
        match v {
            Some(x) if !x.is_finite() || x < 0.0 => bail!("--{name} must be >= 0, got {x}"),
            other => Ok(other),
        }
    };
    let stall = match (
        positive("stall-at-s", args.stall_at_s)?,
        positive("stall-for-s", args.stall_for_s)?,
    ) {
        (Some(a), Some(b)) => Some((a, b)),
        _ => None,
    };
    let disconnect = match (
        positive("disconnect-at-s", args.disconnect_at_s)?,
        positive("reconnect-after-s", args.reconnect_after_s)?,
    ) {
        (Some(a), Some(b)) => Some((a, b)),
        _ => None,
    };
    let emu = EmulatorConfig {
        endpoint,
        profile,
        device: DeviceSpec {
            protocol_version: args.protocol_version,
            min_protocol_version: args.protocol_version,
            servo_tau_s: args.servo_tau_s,
            config,
            ..DeviceSpec::default()
        },
        faults: FaultPlan {
            garbage_bytes_per_s: args.garbage_bytes_per_s,
            drop_prob: probability("drop-prob", args.drop_prob)?,
            corrupt_crc_prob: probability("corrupt-crc-prob", args.corrupt_crc_prob)?,
            stall,
            disconnect,
            seed: args.seed,
        },
        duration_s: args.duration_s,
        command_log: args.command_log.clone(),
        phase_lead_us: positive("phase-lead-ms", args.phase_lead_ms)?
            .map(|ms| (ms * 1000.0) as u64),
    };
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = Arc::clone(&stop);
        ctrlc::set_handler(move || stop.store(true, std::sync::atomic::Ordering::Relaxed))
            .context("installing the SIGINT/SIGTERM handler")?;
    }
    let on_path = |path: &std::path::Path| {
        let mut out = std::io::stdout().lock();
        let _ = writeln!(out, "{}", path.display());
        let _ = out.flush();
    };
    let (summary, operator) = match args.operator_case {
        Some(case_id) => {
            if !(args.delay_ms.is_finite() && args.delay_ms >= 0.0) {
                bail!(
                    "--delay-ms must be a finite delay >= 0, got {}",
                    args.delay_ms
                );
            }
            let screen_delay = shared::delay_line::DelayProfile {
                delay_ms: args.delay_ms,
                ..Default::default()
            };
            let mut link = OperatorLink::open(&OperatorLinkSpec {
                scenario: args.scenario.clone(),
                case_id,
                reveal: args.reveal.clone(),
                iox_prefix: args.iox_prefix.clone(),
                screen_delay,
                forward_delay_ms: args.delay_ms,
                seed: args.seed,
                params: OperatorParams::default(),
            })?;
            let mut truth = args
                .truth_log
                .as_deref()
                .map(TruthLog::create)
                .transpose()?;
            let summary = emulator::run_with_forces(&emu, &stop, on_path, &mut |_t_s| {
                let now_ns = shared::clock::monotonic_ns();
                let f = link.force(now_ns);
                if let Some(t) = truth.as_mut() {
                    t.write(now_ns, link.true_intention());
                }
                f
            })?;
            let truth_lines = truth.map(TruthLog::finish).transpose()?;
            let op = serde_json::json!({
                "case": case_id,
                "states_seen": link.states_seen(),
                "session_seen": link.started(),
                "receive_errors": link.receive_errors(),
                "truth_log_lines": truth_lines,
            });
            (summary, Some(op))
        }
        None => (emulator::run(&emu, &stop, on_path)?, None),
    };
    let mut value = serde_json::to_value(&summary)?;
    if let (Some(op), Some(obj)) = (operator, value.as_object_mut()) {
        obj.insert("operator".into(), op);
    }
    let json = serde_json::to_string_pretty(&value)?;
    match &args.summary_json {
        Some(p) => std::fs::write(p, json + "\n")
            .with_context(|| format!("writing the summary to {}", p.display()))?,
        None => eprintln!("{json}"),
    }
    Ok(())
}
