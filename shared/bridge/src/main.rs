//! `hsc-link`: the two-host bridge (see the crate docs), its certificate tool, a configuration
//! check, and the bare Zenoh probe of the benches.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Context};
use clap::{Parser, Subcommand};
use hsc_link::bridge::{run, BridgeOptions};
use hsc_link::clock::{ClockSkew, WireClock};
use hsc_link::config::BridgeConfig;
use hsc_link::hsc::{
    enable_realtime, load_run_config, mono_now_ns, stop_flag, validate_prefix, DEFAULT_IOX_PREFIX,
};
use hsc_link::side::Side;
use hsc_link::tls::{check_files, unix_now_s};
use hsc_link::{certs, probe};

/// The two-host bridge: forwards operator commands and vehicle states between this host's
/// iceoryx2 services and the peer bridge over Zenoh (QUIC, mutual TLS).
#[derive(Debug, Parser)]
#[command(name = "hsc-link", version, args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    cmd: Option<Cmd>,
    #[command(flatten)]
    bridge: BridgeArgs,
}

#[derive(Debug, clap::Args)]
struct BridgeArgs {
    /// Which end this is (must match the configuration's `side`): station (master) or vehicle
    /// (slave).
    #[arg(long, value_enum)]
    side: Option<Side>,
    /// The bridge configuration (TOML), e.g. shared/bridge/examples/station.toml.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// iceoryx2 prefix of this host's master or slave.
    #[arg(long, value_name = "PREFIX", default_value = DEFAULT_IOX_PREFIX)]
    iox_prefix: String,
    /// The master's/slave's run configuration (overrides the file's `run_config`).
    #[arg(long, value_name = "FILE")]
    run_config: Option<PathBuf>,
    /// Run this long, then exit 0 (default: until SIGINT/SIGTERM).
    #[arg(long, value_name = "T")]
    duration_s: Option<f64>,
    /// Write the run summary as JSON here at exit.
    #[arg(long, value_name = "PATH")]
    summary_json: Option<PathBuf>,
    /// Tests only: pretend this host's clock is off by this much, ns.
    #[arg(long, hide = true, allow_negative_numbers = true)]
    test_clock_offset_ns: Option<i64>,
    /// Tests only: ... and runs fast by this much, ppm.
    #[arg(long, hide = true, allow_negative_numbers = true)]
    test_clock_drift_ppm: Option<f64>,
    /// Tests only: monotonic time at which the offset holds exactly, ns (default: start).
    #[arg(long, hide = true)]
    test_clock_origin_ns: Option<u64>,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Make the private CA and device certificates.
    #[command(subcommand)]
    Certs(CertsCmd),
    /// Check a configuration and its TLS files; print this device's identity and expiry.
    Check {
        /// The bridge configuration.
        #[arg(long, value_name = "FILE")]
        config: PathBuf,
    },
    /// Bare Zenoh ping-pong with the same session configuration (benches).
    #[command(subcommand)]
    Probe(ProbeCmd),
}

#[derive(Debug, Subcommand)]
enum CertsCmd {
    /// A new private CA: DIR/ca.pem and DIR/ca.key (0600). Keep ca.key offline.
    Ca {
        /// Output directory.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// CA name.
        #[arg(long, default_value = "hsc private CA")]
        name: String,
        /// Validity, days.
        #[arg(long, default_value_t = 3650)]
        days: u32,
        /// Overwrite existing files.
        #[arg(long)]
        force: bool,
    },
    /// A device certificate signed by the CA: DIR/<role>.<device>.pem and .key (0600).
    Device {
        /// Directory holding ca.pem and ca.key.
        #[arg(long, value_name = "DIR")]
        ca_dir: PathBuf,
        /// The device's role.
        #[arg(long, value_enum)]
        role: Side,
        /// Device name ([A-Za-z0-9_-]); the CN is <role>.<device>.
        #[arg(long)]
        device: String,
        /// Address or DNS name the device is reached at (repeat; the vehicle checks the
        /// station's).
        #[arg(long = "san", value_name = "NAME_OR_IP")]
        sans: Vec<String>,
        /// Validity, days.
        #[arg(long, default_value_t = 365)]
        days: u32,
        /// Output directory.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Overwrite existing files.
        #[arg(long)]
        force: bool,
    },
}

#[derive(Debug, Subcommand)]
enum ProbeCmd {
    /// Echo every ping.
    Echo {
        /// The bridge configuration (endpoints, certificates).
        #[arg(long, value_name = "FILE")]
        config: PathBuf,
        /// Run this long (default: until SIGINT/SIGTERM).
        #[arg(long, value_name = "T")]
        duration_s: Option<f64>,
    },
    /// Send pings and print the round trips as JSON.
    Ping {
        /// The bridge configuration.
        #[arg(long, value_name = "FILE")]
        config: PathBuf,
        /// Ping rate, Hz.
        #[arg(long, default_value_t = 50.0)]
        rate_hz: f64,
        /// Measured pings.
        #[arg(long, default_value_t = 500)]
        count: u64,
        /// How long to wait for the first echo, s.
        #[arg(long, default_value_t = 20.0)]
        peer_timeout_s: f64,
        /// Also write the JSON here.
        #[arg(long, value_name = "PATH")]
        json: Option<PathBuf>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
        // Zenoh's warning that gossip is off (we turn it off on purpose) is noise here.
        tracing_subscriber::EnvFilter::new("warn,hsc_link=info,zenoh::net::routing::hat=error")
    });
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .init();
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let result = match cli.cmd {
        Some(Cmd::Certs(c)) => run_certs(c),
        Some(Cmd::Check { config }) => run_check(&config),
        Some(Cmd::Probe(p)) => run_probe(p),
        None => run_bridge(cli.bridge),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hsc-link: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn duration_ns(s: Option<f64>) -> anyhow::Result<Option<u64>> {
    match s {
        Some(d) if !d.is_finite() || d <= 0.0 => bail!("--duration-s: must be > 0, got {d}"),
        Some(d) => Ok(Some((d * 1e9).round() as u64)),
        None => Ok(None),
    }
}

fn load(config: &std::path::Path) -> anyhow::Result<BridgeConfig> {
    Ok(BridgeConfig::load(config)?)
}

/// Puts the calling thread, and so every thread it starts later (Zenoh's runtime, the bridge's
/// threads), under SCHED_FIFO at `timing.sched_fifo_priority` and locks memory; no-op at 0.
fn apply_scheduling(cfg: &BridgeConfig) {
    let priority = cfg.timing.sched_fifo_priority;
    if priority == 0 {
        return;
    }
    let st = enable_realtime(priority as i32);
    for w in &st.warnings {
        tracing::warn!("{w}");
    }
    if st.fifo {
        tracing::info!("SCHED_FIFO priority {priority}");
    }
}

/// Checks the TLS files, logs warnings; fails on what would make the link insecure or dead.
fn check_tls(cfg: &BridgeConfig) -> anyhow::Result<String> {
    let warn_days = cfg.tls.expiry_warning_days.unwrap_or(30);
    let report = check_files(
        &cfg.tls.ca,
        &cfg.tls.cert,
        &cfg.tls.key,
        cfg.side,
        unix_now_s(),
        warn_days,
    )?;
    for (path, cn, days) in report.expiring() {
        tracing::warn!(
            "certificate {cn:?} ({}) expires in {days} days: rotate it (see shared/bridge/README.md)",
            path.display()
        );
    }
    Ok(report.common_name)
}

fn run_bridge(a: BridgeArgs) -> anyhow::Result<()> {
    let Some(path) = &a.config else {
        bail!("--config FILE is required (see `hsc-link --help`)");
    };
    let cfg = load(path)?;
    if let Some(side) = a.side {
        if side != cfg.side {
            bail!(
                "--side {side} but {} configures side = {:?}",
                path.display(),
                cfg.side.role()
            );
        }
    }
    validate_prefix(&a.iox_prefix)?;
    let duration_ns = duration_ns(a.duration_s)?;
    let run_path = a.run_config.clone().or_else(|| cfg.run_config.clone());
    let run_cfg = load_run_config(run_path.as_deref())?;
    let cn = check_tls(&cfg)?;
    tracing::info!(
        "identity {cn}, peer must be one of {:?}",
        cfg.peer.common_names
    );
    apply_scheduling(&cfg);
    let clock = match (a.test_clock_offset_ns, a.test_clock_drift_ppm) {
        (None, None) => WireClock::real(),
        (offset, drift) => {
            let skew = ClockSkew::new(
                offset.unwrap_or(0),
                drift.unwrap_or(0.0),
                a.test_clock_origin_ns.unwrap_or_else(mono_now_ns),
            );
            tracing::warn!("test clock: {skew:?}");
            WireClock::skewed(skew)
        }
    };
    {
        let cfg = cfg.clone();
        std::thread::spawn(move || loop {
            std::thread::sleep(Duration::from_secs(3_600));
            if let Err(e) = check_tls(&cfg) {
                tracing::error!("TLS files: {e:#}");
            }
        });
    }
    let stop: Arc<AtomicBool> = stop_flag()?;
    let summary = run(
        BridgeOptions {
            config: cfg,
            run: run_cfg,
            iox_prefix: a.iox_prefix,
            clock,
            duration_ns,
        },
        stop,
    )?;
    let json = serde_json::to_string_pretty(&summary)?;
    eprintln!(
        "hsc-link {}: {} frames sent, {} received ({} lost), {} forwarded, {} held, {} malformed, rtt p50 {:.2} ms p99 {:.2} ms, peer lost {} / returned {}",
        summary.side,
        summary.data_sent + summary.heartbeats_sent,
        summary.downlink.frames_received,
        summary.downlink.frames_lost,
        summary.downlink.forwarded,
        summary.downlink.held_no_estimate,
        summary.downlink.malformed_total(),
        summary.rtt.p50_ns as f64 * 1e-6,
        summary.rtt.p99_ns as f64 * 1e-6,
        summary.peer_lost,
        summary.peer_returned,
    );
    if let Some(p) = a.summary_json {
        std::fs::write(&p, json).with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}

fn run_certs(c: CertsCmd) -> anyhow::Result<()> {
    match c {
        CertsCmd::Ca {
            out,
            name,
            days,
            force,
        } => {
            let ca = certs::make_ca(&name, days)?;
            let (cert, key) = certs::write_pair(&out, "ca", &ca, force)?;
            println!(
                "CA certificate {}\nCA key {} (keep it offline)",
                cert.display(),
                key.display()
            );
        }
        CertsCmd::Device {
            ca_dir,
            role,
            device,
            sans,
            days,
            out,
            force,
        } => {
            let ca = certs::read_pair(&ca_dir.join("ca.pem"), &ca_dir.join("ca.key"))?;
            let dev = certs::make_device(&ca, role, &device, &sans, days)?;
            let stem = format!("{}.{device}", role.role());
            let (cert, key) = certs::write_pair(&out, &stem, &dev, force)?;
            println!(
                "device certificate {} (CN {stem})\ndevice key {}",
                cert.display(),
                key.display()
            );
        }
    }
    Ok(())
}

fn run_check(config: &std::path::Path) -> anyhow::Result<()> {
    let cfg = load(config)?;
    let warn_days = cfg.tls.expiry_warning_days.unwrap_or(30);
    let report = check_files(
        &cfg.tls.ca,
        &cfg.tls.cert,
        &cfg.tls.key,
        cfg.side,
        unix_now_s(),
        warn_days,
    )?;
    println!("side {} identity {}", cfg.side, report.common_name);
    for (path, cn, state) in &report.validity {
        println!("  {cn:?} ({}): {state:?}", path.display());
    }
    println!("peer identities allowed: {:?}", cfg.peer.common_names);
    println!("keys: hsc/v1/{}/...", cfg.link);
    Ok(())
}

fn run_probe(p: ProbeCmd) -> anyhow::Result<()> {
    match p {
        ProbeCmd::Echo { config, duration_s } => {
            let cfg = load(&config)?;
            check_tls(&cfg)?;
            apply_scheduling(&cfg);
            let n = probe::echo(&cfg, stop_flag()?, duration_ns(duration_s)?)?;
            eprintln!("hsc-link probe echo: {n} echoed");
        }
        ProbeCmd::Ping {
            config,
            rate_hz,
            count,
            peer_timeout_s,
            json,
        } => {
            let cfg = load(&config)?;
            check_tls(&cfg)?;
            if !rate_hz.is_finite() || rate_hz <= 0.0 || rate_hz > 10_000.0 {
                bail!("--rate-hz: must be in (0, 10000], got {rate_hz}");
            }
            apply_scheduling(&cfg);
            let s = probe::ping(
                &cfg,
                rate_hz,
                count,
                Duration::from_secs_f64(peer_timeout_s.max(0.1)),
            )?;
            let text = serde_json::to_string_pretty(&s)?;
            println!("{text}");
            if let Some(p) = json {
                std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))?;
            }
        }
    }
    Ok(())
}
