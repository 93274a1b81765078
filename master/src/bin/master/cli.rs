//! The `master` binary's options and runner (the imperative shell around [`MasterCore`]).
//!
//! Each 50 Hz cycle, on absolute deadlines (`clock_nanosleep(TIMER_ABSTIME)`): read the newest
//! force, take the vehicle states that are due from the delay line, run [`MasterCore::step`],
//! publish the command, hand the cue to the force source, record lateness and work time. With a
//! two-host bridge on this host, take its link statistics too: into the summary and, with
//! `--record`, onto the recording's `/link/stats` channel.

use std::path::PathBuf;
use std::sync::atomic::Ordering;

use anyhow::Context;
use hsc_cli::CommonArgs;
use hsc_ipc::link_stats::LinkStatsReader;
use hsc_ipc::node::{start_node, StartedNode};
use hsc_ipc::qos::link_qos;
use hsc_ipc::rt::{enable_realtime, Periodic};
use master::joystick::JoystickSpec;
use master_core::step::{MasterCore, MasterCoreStats};
use serde::Serialize;
use shared::clock::{Clock, MonotonicClock, NS_PER_S};
use shared::config::Config;
use shared::link::{OPERATOR_COMMAND_SERVICE, VEHICLE_STATE_SERVICE};
use shared::link_stats::LinkStats;
use shared::messages::{OperatorCommand, VehicleState};
use shared::record::{LinkStatsRec, Record};
use shared::stats::{
    CycleLog, CycleRecord, Event, EventLog, PercentilesMs, PercentilesUs, UsHistogram,
};

/// Operator side of the haptic shared-control teleoperation stack.
#[derive(Debug, clap::Parser)]
#[command(name = "master", version)]
pub struct Args {
    /// Options shared with the slave.
    #[command(flatten)]
    pub common: CommonArgs,
    /// Force source: scripted:constant:F1,F2 | scripted:steps:T=F1,F2;... |
    /// scripted:sine:A1,A2,FREQ_HZ | scripted:csv:PATH | serial:PATH.
    #[arg(long, value_name = "SPEC", default_value = "scripted:constant:0,0")]
    pub joystick: String,
    /// Request SCHED_FIFO and mlockall (warns and continues if refused).
    #[arg(long)]
    pub realtime: bool,
    /// SCHED_FIFO priority used with --realtime.
    #[arg(long, default_value_t = 80)]
    pub rt_priority: i32,
    /// Write per-cycle timing (cycle, lateness_ns, work_ns, missed_before) as CSV at exit.
    #[arg(long, value_name = "PATH")]
    pub cycle_log: Option<PathBuf>,
    /// Record the station bridge's link statistics (`/link/stats`) to this MCAP file (two hosts;
    /// finished on exit, including SIGINT/SIGTERM).
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
}

/// What the master's summary says about the two-host link (only when a bridge published).
#[derive(Debug, Clone, Serialize)]
pub struct MasterLinkSummary {
    /// Link statistics received from the station's bridge.
    pub stats_received: u64,
    /// The bridge's measured round trip (median of its window) in its newest statistics, ms.
    pub rtt_p50_ms: f64,
    /// The newest statistics.
    pub last: LinkStats,
}

/// The master's summary JSON (`--summary-json`; the fields the README lists, plus extras).
#[derive(Debug, Clone, Serialize)]
pub struct MasterSummary {
    /// Cycles run.
    pub cycles: u64,
    /// Periods skipped because a wake-up came more than one period late.
    pub missed_periods: u64,
    /// Wake-up lateness after the deadline, us.
    pub lateness_us: PercentilesUs,
    /// Work time per cycle, us.
    pub work_us: PercentilesUs,
    /// Commands published.
    pub commands_sent: u64,
    /// Vehicle states delivered by the delay line.
    pub states_received: u64,
    /// States taken from the subscriber (before injected loss).
    pub states_arrived: u64,
    /// States lost (injected loss + sequence gaps + overflow).
    pub states_lost: u64,
    /// Age of each delivered state at the cycle that used it, ms.
    pub state_age_ms: PercentilesMs,
    /// Fault onsets (state went stale after being fresh, or the joystick faulted).
    pub faults: u64,
    /// Cycles with neutral cue (stale or no state yet).
    pub stale_cycles: u64,
    /// The vehicle state was stale (fault raised) at exit.
    pub stale_at_exit: bool,
    /// Send or receive errors.
    pub link_errors: u64,
    /// Dead iceoryx2 nodes cleaned up by this process.
    pub dead_nodes_cleaned: u64,
    /// SCHED_FIFO was granted.
    pub realtime_fifo: bool,
    /// Fault transitions and cleanups, in order.
    pub events: Vec<Event>,
    /// Core counters.
    pub core: MasterCoreStats,
    /// The effective configuration.
    pub config: Config,
    /// The two-host link, from the station bridge's statistics (absent without a bridge).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub link: Option<MasterLinkSummary>,
    /// Serial joystick link statistics (`--joystick serial:...` only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub joystick_link: Option<master_core::force_source::LinkStats>,
}

/// Runs the master until `--duration-s` passes or SIGINT/SIGTERM.
pub fn run(args: Args) -> anyhow::Result<()> {
    let config = args.common.load_config()?;
    let spec: JoystickSpec = args.joystick.parse()?;
    let mut source = spec.open()?;
    let StartedNode {
        node,
        stop,
        mut dead_nodes_cleaned,
    } = start_node(&args.common.iox_prefix, "master")?;
    let mut sender = node.sender::<OperatorCommand>(
        OPERATOR_COMMAND_SERVICE,
        &link_qos(&config.link, config.rates.master_hz),
    )?;
    let mut receiver = node.receiver::<VehicleState>(
        VEHICLE_STATE_SERVICE,
        &link_qos(&config.link, config.rates.slave_hz),
        config.delay.slave_to_master,
        config.seed ^ 0x5eed_0002,
    )?;
    let mut link_stats = LinkStatsReader::open(&node)?;
    let mut link_stats_received = 0u64;
    let recorder = match &args.record {
        Some(p) => Some(hsc_record::spawn_recorder(p, 1_024)?),
        None => None,
    };
    let realtime_fifo = if args.realtime {
        let st = enable_realtime(args.rt_priority);
        for w in &st.warnings {
            tracing::warn!("{w}");
            eprintln!("master: warning: {w}");
        }
        st.fifo
    } else {
        false
    };

    let clock = MonotonicClock;
    let period_ns = config.rates.master_period_ns();
    let expected_cycles = args
        .common
        .duration_ns()
        .map(|d| (d / period_ns) as usize + 2)
        .unwrap_or(3_600 * config.rates.master_hz as usize);
    let mut log = CycleLog::with_capacity(expected_cycles);
    let mut lateness = UsHistogram::new();
    let mut work = UsHistogram::new();
    let mut age = UsHistogram::new();
    let mut core = MasterCore::new(&config);
    let mut link_errors = 0u64;
    let mut last_cleanup_ns = 0u64;
    let mut events = EventLog::with_capacity(1_024);
    let mut was_stale = false;
    let mut was_joystick_fault = false;
    let mut had_state = false;

    let start_ns = clock.now_ns() + period_ns;
    let end_ns = args.common.duration_ns().map(|d| start_ns + d);
    let mut sched = Periodic::new(start_ns, period_ns);
    let mut cycles = 0u64;
    while !stop.load(Ordering::Relaxed) {
        if end_ns.is_some_and(|e| sched.next_deadline_ns() >= e) {
            break;
        }
        clock.sleep_until_ns(sched.next_deadline_ns());
        let now_ns = clock.now_ns();
        if now_ns < sched.next_deadline_ns() {
            continue; // woken by a signal; the stop flag is checked above
        }
        let wake = sched.on_wake(now_ns);
        if end_ns.is_some_and(|e| wake.deadline_ns >= e) {
            break;
        }

        let force = source.read(now_ns);
        if receiver.pump().is_err() {
            link_errors += 1;
        }
        let mut newest: Option<VehicleState> = None;
        while let Some(r) = receiver.pop_due(now_ns) {
            let s = *r.item.payload();
            age.record_ns(now_ns.saturating_sub(s.stamp_ns));
            newest = Some(s);
        }
        match link_stats.poll(now_ns) {
            Ok(Some(s)) => {
                link_stats_received += 1;
                if let Some((tx, _)) = &recorder {
                    let t_s = now_ns.saturating_sub(start_ns) as f64 * 1e-9;
                    tx.push(now_ns, Record::LinkStats(LinkStatsRec::new(t_s, &s, 0.0)));
                }
            }
            Ok(None) => {}
            Err(_) => link_errors += 1,
        }
        let (cmd, cue) = core.step(now_ns, force, newest.as_ref());
        if sender.send(cmd).is_err() {
            link_errors += 1;
        }
        source.send_cue(cue, now_ns);
        let t_s = now_ns.saturating_sub(start_ns) as f64 * 1e-9;
        if !had_state && core.last_state().is_some() {
            had_state = true;
            events.push(t_s, "first_state", cmd.seq);
        }
        if core.is_stale() != was_stale {
            was_stale = core.is_stale();
            events.push(
                t_s,
                if was_stale {
                    "state_stale_fault"
                } else {
                    "state_recovered"
                },
                cmd.seq,
            );
        }
        if core.is_joystick_faulted() != was_joystick_fault {
            was_joystick_fault = core.is_joystick_faulted();
            let what = if was_joystick_fault {
                "joystick_fault"
            } else {
                "joystick_recovered"
            };
            events.push(t_s, what, force.status as u64);
        }
        // A stale peer may have crashed: clean its iceoryx2 resources, at most once a second.
        if core.is_stale() && now_ns.saturating_sub(last_cleanup_ns) >= NS_PER_S {
            last_cleanup_ns = now_ns;
            let cleaned = node.cleanup_dead_nodes().cleaned;
            if cleaned > 0 {
                events.push(t_s, "dead_nodes_cleaned", cleaned);
            }
            dead_nodes_cleaned += cleaned;
        }

        let work_ns = clock.now_ns().saturating_sub(now_ns);
        lateness.record_ns(wake.lateness_ns);
        work.record_ns(work_ns);
        log.push(CycleRecord {
            cycle: cycles,
            lateness_ns: wake.lateness_ns,
            work_ns,
            missed_before: wake.missed.min(u32::MAX as u64) as u32,
        });
        cycles += 1;
    }

    if let Some((tx, th)) = recorder {
        drop(tx);
        let st = th.finish()?;
        eprintln!(
            "master: recording finished: {} records written, {} dropped",
            st.written, st.dropped
        );
    }
    let rx = receiver.stats();
    let summary = MasterSummary {
        cycles,
        missed_periods: sched.missed_total(),
        lateness_us: lateness.percentiles_us(),
        work_us: work.percentiles_us(),
        commands_sent: sender.sent(),
        states_received: rx.delay_line.released,
        states_arrived: rx.received,
        states_lost: rx.lost(),
        state_age_ms: age.percentiles_ms(),
        faults: core.stats().faults,
        stale_cycles: core.stats().stale_cycles,
        stale_at_exit: core.is_stale(),
        link_errors,
        dead_nodes_cleaned,
        realtime_fifo,
        events: events.events().to_vec(),
        core: core.stats(),
        config,
        link: link_stats.last().map(|last| MasterLinkSummary {
            stats_received: link_stats_received,
            rtt_p50_ms: last.rtt_p50_ns as f64 * 1e-6,
            last: *last,
        }),
        joystick_link: source.link_stats(),
    };
    if let Some(path) = &args.common.summary_json {
        let json = serde_json::to_string_pretty(&summary)?;
        std::fs::write(path, json).with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = &args.cycle_log {
        let mut out = String::from("cycle,lateness_ns,work_ns,missed_before\n");
        for r in log.records() {
            out.push_str(&format!(
                "{},{},{},{}\n",
                r.cycle, r.lateness_ns, r.work_ns, r.missed_before
            ));
        }
        std::fs::write(path, out).with_context(|| format!("writing {}", path.display()))?;
    }
    for e in &summary.events {
        eprintln!("master: t = {:.3} s: {} ({})", e.t_s, e.event, e.value);
    }
    eprintln!(
        "master: {} cycles, {} missed, lateness p99 {} us, {} commands sent, {} states received, {} faults",
        summary.cycles,
        summary.missed_periods,
        summary.lateness_us.p99,
        summary.commands_sent,
        summary.states_received,
        summary.faults
    );
    Ok(())
}
