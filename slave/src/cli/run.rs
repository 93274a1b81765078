//! The default mode of the `slave` binary: the vehicle side's 50 Hz loop over iceoryx2.
//!
//! Between control ticks the loop wakes at the receive-poll rate (default 1 kHz) and at the
//! release time of the next held command, so commands leave the delay line when they are due
//! (the measured command age is the injected delay, not the delay rounded up to a tick). Each
//! tick runs the active core with the newest delivered command and publishes the
//! [`VehicleState`]: [`SlaveCore::step`] (direct drive), or in `--session` mode the wired
//! session ([`crate::deployed::Wired`]) once the first command started it (the direct-drive
//! core only holds the vehicle still before that). The summary, the stale-link events and the
//! dead-node cleanup follow the core that drove the vehicle. A session that cannot start is an
//! error before the loop (exit code 1), never a fallback to direct drive.
//! With a two-host bridge on this host, each tick also takes the command timeout from the
//! bridge's link statistics ([`LinkInput`]), records them, and hands the session the measured
//! round trip.

use std::path::PathBuf;
use std::sync::atomic::Ordering;

use anyhow::Context;
use hsc_cli::CommonArgs;
use hsc_ipc::node::{start_node, StartedNode};
use hsc_ipc::qos::link_qos;
use hsc_ipc::rt::{enable_realtime, Periodic};
use serde::Serialize;
use session::control_loop::{SlaveCore, SlaveCoreStats};
use session::SessionStats;
use shared::clock::{Clock, MonotonicClock, NS_PER_S};
use shared::config::Config;
use shared::link::{OPERATOR_COMMAND_SERVICE, VEHICLE_STATE_SERVICE};
use shared::messages::{OperatorCommand, VehicleState};
use shared::scenario::{Pose, Scenario};
use shared::stats::{Event, EventLog, PercentilesMs, PercentilesUs, UsHistogram};

use crate::link::LinkInput;

/// Arguments of the default (`run`) mode.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Options shared with the master.
    #[command(flatten)]
    pub common: CommonArgs,
    /// Scenario file (the `scenarios/paper.toml` format): start pose and obstacles.
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    /// Case id within the scenario file.
    #[arg(long, value_name = "N", default_value_t = 1, requires = "scenario")]
    pub case: u32,
    /// Request SCHED_FIFO and mlockall (warns and continues if refused).
    #[arg(long)]
    pub realtime: bool,
    /// Run the full session (plan, HIR, splice, tracking) instead of direct drive.
    #[arg(long, requires = "scenario")]
    pub session: bool,
    /// HMM model for the session (default: the built-in copy of models/hir_default.toml).
    #[arg(long, value_name = "FILE")]
    pub hir_model: Option<PathBuf>,
    /// Record every channel of the session to this MCAP file (finished on SIGINT/SIGTERM).
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    /// Write every think job of the session (input, budget, live result) to this JSON-lines
    /// file, on the think worker's thread (`splice::corpus`, format ThinkJobRecord v1).
    #[arg(long, value_name = "FILE", requires = "session")]
    pub think_corpus: Option<PathBuf>,
}

/// Final pose in the summary.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct FinalPose {
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// Heading, rad.
    pub theta: f64,
}

/// The slave's summary JSON (`--summary-json`; the fields the README lists, plus extras).
#[derive(Debug, Clone, Serialize)]
pub struct SlaveSummary {
    /// Control cycles run.
    pub cycles: u64,
    /// Commands delivered by the delay line.
    pub commands_received: u64,
    /// Commands lost (injected loss + sequence gaps + overflow).
    pub commands_lost: u64,
    /// Age of each command when the delay line delivered it, ms.
    pub command_age_ms: PercentilesMs,
    /// Pose at exit.
    pub final_pose: FinalPose,
    /// Path length driven, m.
    pub distance_m: f64,
    /// Times the vehicle started braking because commands went stale.
    pub stops_for_stale_link: u64,
    /// Commands taken from the subscriber (before injected loss).
    pub commands_arrived: u64,
    /// Commands dropped because the delay line was full.
    pub commands_overflow_dropped: u64,
    /// Times the master's sequence restarted.
    pub master_restarts: u64,
    /// Control-tick lateness, us.
    pub lateness_us: PercentilesUs,
    /// Skipped control periods.
    pub missed_periods: u64,
    /// Send or receive errors.
    pub link_errors: u64,
    /// Dead iceoryx2 nodes cleaned up by this process.
    pub dead_nodes_cleaned: u64,
    /// Scenario file and case, if any.
    pub scenario: Option<String>,
    /// Case id.
    pub case: Option<u32>,
    /// Obstacles of the case.
    pub obstacles: usize,
    /// Link transitions and cleanups, in order.
    pub events: Vec<Event>,
    /// Direct-drive core counters (in `--session` mode: the steps before the first command).
    pub core: SlaveCoreStats,
    /// The two-host link, from the vehicle bridge's statistics (absent without a bridge).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub link: Option<crate::link::LinkSummary>,
    /// Session counters (`--session` mode, once the first command started it).
    pub session: Option<SessionStats>,
    /// What the online adaptation of the intention model did (`[intention] adapt = true`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub intention_adaptation: Option<hir::AdaptStats>,
    /// The effective configuration.
    pub config: Config,
}

/// Runs the slave until `--duration-s` passes or SIGINT/SIGTERM.
pub fn run(args: Args) -> anyhow::Result<()> {
    // Diagnostics of the session, the think worker and the planner: RUST_LOG=slave=debug.
    let _ = tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .try_init();
    let config = args.common.load_config()?;
    let (start, obstacles) = match &args.scenario {
        Some(path) => {
            let sc = Scenario::load(path)?;
            let case = sc.case(args.case)?;
            (case.start, case.obstacles.len())
        }
        None => (
            Pose {
                x: 0.0,
                y: 0.0,
                theta: 0.0,
            },
            0,
        ),
    };
    let StartedNode {
        node,
        stop,
        mut dead_nodes_cleaned,
    } = start_node(&args.common.iox_prefix, "slave")?;
    let mut receiver = node.receiver::<OperatorCommand>(
        OPERATOR_COMMAND_SERVICE,
        &link_qos(&config.link, config.rates.master_hz),
        config.delay.master_to_slave,
        config.seed ^ 0x5eed_0001,
    )?;
    let mut sender = node.sender::<VehicleState>(
        VEHICLE_STATE_SERVICE,
        &link_qos(&config.link, config.rates.slave_hz),
    )?;
    let mut link = LinkInput::open(&node, &config)?;
    if args.realtime {
        for w in enable_realtime(80).warnings {
            eprintln!("slave: warning: {w}");
        }
    }

    let clock = MonotonicClock;
    let period_ns = config.rates.slave_period_ns();
    let poll_ns = config.rates.receive_poll_period_ns();
    let mut core = SlaveCore::new(&config, start);
    let mut age = UsHistogram::new();
    let mut lateness = UsHistogram::new();
    let mut link_errors = 0u64;
    let mut last_cleanup_ns = 0u64;
    let mut pending: Option<OperatorCommand> = None;
    let mut wired = match (&args.scenario, args.session) {
        (Some(path), true) => Some(crate::deployed::Wired::new(
            path,
            args.case,
            &config,
            args.hir_model.as_deref(),
            args.record.as_deref(),
            args.think_corpus.as_deref(),
        )?),
        _ => None,
    };
    let mut events = EventLog::with_capacity(1_024);
    let mut was_stale = false;
    let mut restarts_seen = 0u64;
    let mut failure: Option<anyhow::Error> = None;

    let start_ns = clock.now_ns() + period_ns;
    let end_ns = args.common.duration_ns().map(|d| start_ns + d);
    let mut sched = Periodic::new(start_ns, period_ns);
    let mut next_poll_ns = clock.now_ns();
    while !stop.load(Ordering::Relaxed) {
        let tick_ns = sched.next_deadline_ns();
        if end_ns.is_some_and(|e| tick_ns >= e) {
            break;
        }
        let mut wake_ns = tick_ns.min(next_poll_ns);
        if let Some(r) = receiver.next_release_ns() {
            wake_ns = wake_ns.min(r);
        }
        clock.sleep_until_ns(wake_ns);
        let now_ns = clock.now_ns();
        if now_ns >= next_poll_ns {
            if receiver.pump().is_err() {
                link_errors += 1;
            }
            next_poll_ns = now_ns + poll_ns;
        }
        while let Some(r) = receiver.pop_due(now_ns) {
            let c = *r.item.payload();
            age.record_ns(now_ns.saturating_sub(c.stamp_ns));
            pending = Some(c);
        }
        if now_ns < tick_ns {
            continue;
        }
        let wake = sched.on_wake(now_ns);
        if end_ns.is_some_and(|e| wake.deadline_ns >= e) {
            break;
        }
        lateness.record_ns(wake.lateness_ns);
        let arrived = link.poll(now_ns).unwrap_or_else(|_| {
            link_errors += 1;
            None
        });
        let timeout_ns = link.command_timeout_ns(now_ns);
        core.set_command_timeout_ns(timeout_ns);
        if let Some(w) = wired.as_mut() {
            w.set_command_timeout_ns(timeout_ns);
            if let Some(s) = &arrived {
                w.record_link_stats(now_ns, s, timeout_ns);
            }
        }
        let cmd = pending.take();
        let stepped = match wired.as_mut() {
            // The round trip: the bridge's measurement across hosts; on one host (`None`) the
            // session takes twice the command age.
            Some(w) => match w.step(now_ns, cmd.as_ref(), link.measured_rtt_ns(now_ns)) {
                Ok(s) => s,
                Err(e) => {
                    failure = Some(anyhow::Error::new(e).context("cannot start the session"));
                    break;
                }
            },
            None => None,
        };
        let state = match stepped {
            Some(s) => s,
            None => core.step(now_ns, cmd.as_ref()),
        };
        if sender.send(state).is_err() {
            link_errors += 1;
        }
        let t_s = now_ns.saturating_sub(start_ns) as f64 * 1e-9;
        let stale = match wired.as_ref().and_then(|w| w.session()) {
            Some(session) => session.is_stale(),
            None => core.is_stale(),
        };
        if stale != was_stale {
            was_stale = stale;
            events.push(
                t_s,
                if was_stale {
                    "command_stale_braking"
                } else {
                    "command_recovered"
                },
                state.seq,
            );
        }
        let restarts = receiver.stats().peer_restarts;
        if restarts != restarts_seen {
            restarts_seen = restarts;
            events.push(t_s, "master_restarted", restarts);
        }
        // A stale master may have crashed: clean its iceoryx2 resources, at most once a second.
        if stale && now_ns.saturating_sub(last_cleanup_ns) >= NS_PER_S {
            last_cleanup_ns = now_ns;
            let cleaned = node.cleanup_dead_nodes().cleaned;
            if cleaned > 0 {
                events.push(t_s, "dead_nodes_cleaned", cleaned);
            }
            dead_nodes_cleaned += cleaned;
        }
    }

    let session = wired.as_ref().and_then(|w| w.session());
    let session_stats = session.map(|s| s.stats());
    let intention_adaptation = session.and_then(|s| s.intention_adaptation());
    let s = *session.map_or(core.state(), |s| s.state());
    let cycles = core.stats().cycles + session_stats.map_or(0, |s| s.cycles);
    let distance_m = core.stats().distance_m + session_stats.map_or(0.0, |s| s.distance_m);
    let stale_stops =
        core.stats().stops_for_stale_link + session_stats.map_or(0, |s| s.stops_for_stale_link);
    if let Some(w) = wired.take() {
        w.finish()?;
    }
    if let Some(e) = failure {
        return Err(e);
    }
    let rx = receiver.stats();
    let summary = SlaveSummary {
        cycles,
        commands_received: rx.delay_line.released,
        commands_lost: rx.lost(),
        command_age_ms: age.percentiles_ms(),
        final_pose: FinalPose {
            x: s.x_m,
            y: s.y_m,
            theta: s.theta_rad,
        },
        distance_m,
        stops_for_stale_link: stale_stops,
        commands_arrived: rx.received,
        commands_overflow_dropped: rx.delay_line.overflow_dropped,
        master_restarts: rx.peer_restarts,
        lateness_us: lateness.percentiles_us(),
        missed_periods: sched.missed_total(),
        link_errors,
        dead_nodes_cleaned,
        scenario: args.scenario.as_ref().map(|p| p.display().to_string()),
        case: args.scenario.as_ref().map(|_| args.case),
        obstacles,
        events: events.events().to_vec(),
        core: core.stats(),
        link: link.summary(clock.now_ns()),
        session: session_stats,
        intention_adaptation,
        config,
    };
    if let Some(path) = &args.common.summary_json {
        let json = serde_json::to_string_pretty(&summary)?;
        std::fs::write(path, json).with_context(|| format!("writing {}", path.display()))?;
    }
    for e in &summary.events {
        eprintln!("slave: t = {:.3} s: {} ({})", e.t_s, e.event, e.value);
    }
    eprintln!(
        "slave: {} cycles, {} commands received, {} lost, age p50 {} ms, distance {:.2} m, {} stale stops",
        summary.cycles,
        summary.commands_received,
        summary.commands_lost,
        summary.command_age_ms.p50,
        summary.distance_m,
        summary.stops_for_stale_link
    );
    Ok(())
}
