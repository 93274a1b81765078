//! A running bridge: the Zenoh side, an uplink thread (local messages -> frames -> Zenoh; it
//! sleeps on the local service's wake-up event, bounded by the next heartbeat and
//! `timing.local_poll_us`) and a downlink thread (Zenoh frames -> restamped local messages, link statistics), and the summary
//! at exit. The threads own their iceoryx2 ports; they share only the echo cell, atomics and the
//! Zenoh publishers.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError};
use std::sync::Arc;
use std::time::Duration;

use crate::clock::WireClock;
use crate::config::BridgeConfig;
use crate::downlink::{Downlink, DownlinkConfig, DownlinkCounters, Outcome};
use crate::hsc::{
    mono_now_ns, sleep_until_mono_ns, OperatorCommand, RunConfig, VehicleState, WaitOutcome,
};
use crate::message::LinkMessage;
use crate::shell::local::{LocalSink, LocalSource};
use crate::shell::zenoh::{RawFrame, ZenohError, ZenohLink};
use crate::side::Side;
use crate::sync::echo::EchoCell;
use crate::uplink::Uplink;
use crate::wire::{encode, MalformedReason, MAX_FRAME_LEN};
use shared::link_stats::{link_flags, LinkStats};

/// Why the bridge could not run.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// Zenoh side.
    #[error(transparent)]
    Zenoh(#[from] ZenohError),
    /// iceoryx2 side.
    #[error("iceoryx2 ({what}): {source}")]
    Ipc {
        /// Which port.
        what: &'static str,
        /// Cause.
        source: crate::hsc::IpcError,
    },
    /// A thread could not start or panicked.
    #[error("bridge thread {0}")]
    Thread(String),
}

/// Everything a bridge run needs.
#[derive(Debug, Clone)]
pub struct BridgeOptions {
    /// The bridge configuration.
    pub config: BridgeConfig,
    /// The master's/slave's run configuration (service QoS).
    pub run: RunConfig,
    /// iceoryx2 prefix of this host's master or slave.
    pub iox_prefix: String,
    /// The bridge's clock (real, or synthetic in tests).
    pub clock: WireClock,
    /// Stop after this long, ns (default: until the stop flag).
    pub duration_ns: Option<u64>,
}

/// Counters of the uplink thread.
#[derive(Debug, Default)]
pub struct UplinkCounters {
    /// Local messages taken from the service.
    pub local_received: AtomicU64,
    /// Data frames put.
    pub data_sent: AtomicU64,
    /// Heartbeats put.
    pub heartbeats_sent: AtomicU64,
    /// Puts that failed.
    pub put_failed: AtomicU64,
    /// Sequence gaps of the local producer.
    pub local_gaps: AtomicU64,
    /// Restarts of the local producer.
    pub local_restarts: AtomicU64,
    /// Waits on the local wake-up event that a local send ended.
    pub local_wakes: AtomicU64,
    /// Waits on the local wake-up event that ended at their timeout (heartbeat or
    /// `timing.local_poll_us`).
    pub local_wait_timeouts: AtomicU64,
}

/// Percentiles over the whole run, ns.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct RunPercentiles {
    /// Samples.
    pub count: u64,
    /// Median.
    pub p50_ns: u64,
    /// 99th percentile.
    pub p99_ns: u64,
    /// Largest.
    pub max_ns: u64,
}

/// What the bridge did, written as JSON at exit.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BridgeSummary {
    /// Side.
    pub side: Side,
    /// This run's epoch.
    pub epoch: u32,
    /// Run time, s.
    pub run_s: f64,
    /// Local messages taken.
    pub local_received: u64,
    /// Data frames sent.
    pub data_sent: u64,
    /// Heartbeats sent.
    pub heartbeats_sent: u64,
    /// Failed puts.
    pub put_failed: u64,
    /// Sequence gaps of the local producer.
    pub local_gaps: u64,
    /// Waits of the uplink that a local send ended.
    pub local_wakes: u64,
    /// Waits of the uplink that ended at their timeout.
    pub local_wait_timeouts: u64,
    /// Downlink counters (frames, loss, forwarded, held, malformed per reason, restarts).
    pub downlink: DownlinkCounters,
    /// Malformed frames per reason.
    pub malformed: Vec<(MalformedReason, u64)>,
    /// Frames dropped at the queue between Zenoh and the publishing thread.
    pub rx_queue_full: u64,
    /// Messages that could not be published locally.
    pub publish_failed: u64,
    /// Round trips over the whole run.
    pub rtt: RunPercentiles,
    /// Restamped ages of forwarded messages over the whole run.
    pub rx_age: RunPercentiles,
    /// Time from a local message's stamp to its put on Zenoh (wake-up + encoding).
    pub uplink_latency: RunPercentiles,
    /// Time from a frame's arrival (Zenoh callback) to its local publication (queue hand-off,
    /// decode, restamp, iceoryx2 send).
    pub downlink_latency: RunPercentiles,
    /// Last offset estimate (peer - ours), ns.
    pub last_offset_ns: Option<i64>,
    /// Times the peer went absent (link cut, peer crash).
    pub peer_lost: u64,
    /// Times it came back.
    pub peer_returned: u64,
    /// Links opened to allowed identities.
    pub links_up: u64,
    /// Links closed.
    pub links_down: u64,
    /// Links of refused identities.
    pub refused_identities: u64,
    /// Statistics publications.
    pub stats_published: u64,
}

/// A random non-zero epoch.
pub fn new_epoch() -> u32 {
    let mut b = [0u8; 4];
    // SAFETY: valid buffer of the given length.
    let n = unsafe { libc::getrandom(b.as_mut_ptr().cast(), b.len(), 0) };
    let mut e = u32::from_le_bytes(b);
    if n != 4 {
        e = (mono_now_ns() as u32) ^ std::process::id().rotate_left(16);
    }
    e.max(1)
}

fn histogram() -> hdrhistogram::Histogram<u64> {
    hdrhistogram::Histogram::new_with_bounds(1_000, 600_000_000_000, 3)
        .expect("constant bounds are valid")
}

fn percentiles(h: &hdrhistogram::Histogram<u64>) -> RunPercentiles {
    if h.is_empty() {
        return RunPercentiles::default();
    }
    RunPercentiles {
        count: h.len(),
        p50_ns: h.value_at_quantile(0.5),
        p99_ns: h.value_at_quantile(0.99),
        max_ns: h.max(),
    }
}

/// Runs a bridge until `stop` is raised (or the duration passes); returns its summary.
pub fn run(opts: BridgeOptions, stop: Arc<AtomicBool>) -> Result<BridgeSummary, BridgeError> {
    match opts.config.side {
        Side::Station => run_typed::<OperatorCommand, VehicleState>(opts, stop),
        Side::Vehicle => run_typed::<VehicleState, OperatorCommand>(opts, stop),
    }
}

struct DownlinkResult {
    counters: DownlinkCounters,
    rtt: RunPercentiles,
    rx_age: RunPercentiles,
    latency: RunPercentiles,
    last_offset_ns: Option<i64>,
    peer_lost: u64,
    peer_returned: u64,
    publish_failed: u64,
    stats_published: u64,
}

fn run_typed<Out: LinkMessage, In: LinkMessage>(
    opts: BridgeOptions,
    stop: Arc<AtomicBool>,
) -> Result<BridgeSummary, BridgeError> {
    let started = mono_now_ns();
    let epoch = new_epoch();
    let cfg = opts.config.clone();
    let (tx, rx) = sync_channel::<RawFrame>(cfg.timing.rx_queue);
    let link = Arc::new(ZenohLink::open(&cfg, opts.clock, tx)?);
    let echo = Arc::new(EchoCell::new());
    let up_counters = Arc::new(UplinkCounters::default());
    let halt = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready_rx) = sync_channel::<Result<(), BridgeError>>(2);

    let down = {
        let (opts, echo, link, halt, up, ready) = (
            opts.clone(),
            echo.clone(),
            link.clone(),
            halt.clone(),
            up_counters.clone(),
            ready_tx.clone(),
        );
        std::thread::Builder::new()
            .name("hsc-link-down".into())
            .spawn(move || downlink_thread::<In>(opts, epoch, rx, echo, link, halt, up, ready))
            .map_err(|e| BridgeError::Thread(e.to_string()))?
    };
    let up = {
        let (opts, echo, link, halt, counters) = (
            opts.clone(),
            echo.clone(),
            link.clone(),
            halt.clone(),
            up_counters.clone(),
        );
        std::thread::Builder::new()
            .name("hsc-link-up".into())
            .spawn(move || uplink_thread::<Out>(opts, epoch, echo, link, halt, counters, ready_tx))
            .map_err(|e| BridgeError::Thread(e.to_string()))?
    };
    let mut startup = Ok(());
    for _ in 0..2 {
        match ready_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                startup = Err(e);
                break;
            }
            Err(_) => {
                startup = Err(BridgeError::Thread("exited during start-up".into()));
                break;
            }
        }
    }
    if startup.is_ok() {
        tracing::info!(
            "hsc-link {} running: epoch {epoch:08x}, iceoryx2 prefix {:?}, keys hsc/v1/{}/...",
            cfg.side,
            opts.iox_prefix,
            cfg.link
        );
        let end = opts.duration_ns.map(|d| started.saturating_add(d));
        while !stop.load(Ordering::SeqCst) && end.is_none_or(|e| mono_now_ns() < e) {
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    halt.store(true, Ordering::SeqCst);
    let up_res = up
        .join()
        .map_err(|_| BridgeError::Thread("uplink panicked".into()))?;
    let down_res = down
        .join()
        .map_err(|_| BridgeError::Thread("downlink panicked".into()))?;
    startup?;
    let down_res = down_res?;
    let zc = link.counters().clone();
    if let Ok(link) = Arc::try_unwrap(link) {
        link.close();
    }
    let c = &up_counters;
    Ok(BridgeSummary {
        side: cfg.side,
        epoch,
        run_s: (mono_now_ns() - started) as f64 * 1e-9,
        local_received: c.local_received.load(Ordering::Relaxed),
        data_sent: c.data_sent.load(Ordering::Relaxed),
        heartbeats_sent: c.heartbeats_sent.load(Ordering::Relaxed),
        put_failed: c.put_failed.load(Ordering::Relaxed),
        local_gaps: c.local_gaps.load(Ordering::Relaxed),
        local_wakes: c.local_wakes.load(Ordering::Relaxed),
        local_wait_timeouts: c.local_wait_timeouts.load(Ordering::Relaxed),
        malformed: MalformedReason::ALL
            .iter()
            .map(|r| (*r, down_res.counters.malformed[r.index()]))
            .filter(|(_, n)| *n > 0)
            .collect(),
        downlink: down_res.counters,
        rx_queue_full: zc.rx_queue_full.load(Ordering::Relaxed),
        publish_failed: down_res.publish_failed,
        rtt: down_res.rtt,
        rx_age: down_res.rx_age,
        uplink_latency: up_res,
        downlink_latency: down_res.latency,
        last_offset_ns: down_res.last_offset_ns,
        peer_lost: down_res.peer_lost,
        peer_returned: down_res.peer_returned,
        links_up: zc.links_up.load(Ordering::Relaxed),
        links_down: zc.links_down.load(Ordering::Relaxed),
        refused_identities: zc.refused_identities.load(Ordering::Relaxed),
        stats_published: down_res.stats_published,
    })
}

fn uplink_thread<M: LinkMessage>(
    opts: BridgeOptions,
    epoch: u32,
    echo: Arc<EchoCell>,
    link: Arc<ZenohLink>,
    halt: Arc<AtomicBool>,
    counters: Arc<UplinkCounters>,
    ready: std::sync::mpsc::SyncSender<Result<(), BridgeError>>,
) -> RunPercentiles {
    let cfg = &opts.config;
    let node_name = format!("hsc_link_{}_up", cfg.side);
    let mut source = match LocalSource::<M>::open(&opts.iox_prefix, &node_name, &opts.run) {
        Ok(s) => {
            let _ = ready.send(Ok(()));
            s
        }
        Err(source) => {
            let _ = ready.send(Err(BridgeError::Ipc {
                what: "local source",
                source,
            }));
            return RunPercentiles::default();
        }
    };
    let mut latency = histogram();
    let clock = opts.clock;
    let max_wait_ns = cfg.timing.local_poll_us * 1_000;
    let mut wait_failures_logged = 0u32;
    let mut up = Uplink::new(
        epoch,
        cfg.timing.heartbeat_ms * 1_000_000,
        DownlinkConfig::default().max_echo_hold_ns,
    );
    let mut buf = [0u8; MAX_FRAME_LEN];
    let mut failures_logged = 0u32;
    let mut put = |result: Result<(), ZenohError>, sent: &AtomicU64| match result {
        Ok(()) => {
            sent.fetch_add(1, Ordering::Relaxed);
        }
        Err(e) => {
            counters.put_failed.fetch_add(1, Ordering::Relaxed);
            if failures_logged < 5 {
                failures_logged += 1;
                tracing::warn!("{e}");
            }
        }
    };
    while !halt.load(Ordering::Relaxed) {
        let drained = source.drain(|msg| {
            counters.local_received.fetch_add(1, Ordering::Relaxed);
            let stamp_mono = msg.stamp_ns();
            let msg = msg.with_stamp(clock.to_wire(stamp_mono));
            let now = clock.now_ns();
            let n = encode(&up.data(msg, now, echo.load()), &mut buf);
            put(link.put_data(&buf[..n]), &counters.data_sent);
            let waited = mono_now_ns().saturating_sub(stamp_mono);
            let _ = latency.record(waited.clamp(1_000, 600_000_000_000));
        });
        if let Err(e) = drained {
            tracing::warn!("local receive: {e}");
        }
        let now = clock.now_ns();
        if up.heartbeat_due(now) {
            let n = encode(&up.heartbeat(now, echo.load()), &mut buf);
            put(link.put_heartbeat(&buf[..n]), &counters.heartbeats_sent);
        }
        let st = source.stats();
        counters.local_gaps.store(st.seq_gaps, Ordering::Relaxed);
        counters
            .local_restarts
            .store(st.peer_restarts, Ordering::Relaxed);
        // Sleep until a local send wakes us, the next heartbeat is due, or `local_poll_us`
        // passes (the backstop for a sender that does not notify).
        let to_heartbeat_ns = up.next_heartbeat_ns().saturating_sub(clock.now_ns());
        match source.wait_ns(to_heartbeat_ns.clamp(1, max_wait_ns)) {
            Ok(WaitOutcome::Sent) => {
                counters.local_wakes.fetch_add(1, Ordering::Relaxed);
            }
            Ok(WaitOutcome::TimedOut) => {
                counters.local_wait_timeouts.fetch_add(1, Ordering::Relaxed);
            }
            Ok(WaitOutcome::Interrupted) => {}
            Err(e) => {
                if wait_failures_logged < 5 {
                    wait_failures_logged += 1;
                    tracing::warn!("local wake-up: {e}; polling every {max_wait_ns} ns");
                }
                sleep_until_mono_ns(mono_now_ns() + max_wait_ns);
            }
        }
    }
    percentiles(&latency)
}

/// The downlink thread's state: the pure core plus the shell's counters and histograms.
struct DownlinkShell<M: LinkMessage> {
    down: Downlink<M>,
    sink: LocalSink<M>,
    clock: WireClock,
    echo: Arc<EchoCell>,
    rtt_hist: hdrhistogram::Histogram<u64>,
    age_hist: hdrhistogram::Histogram<u64>,
    latency_hist: hdrhistogram::Histogram<u64>,
    publish_failed: u64,
    malformed_logged: u64,
    holding_logged: bool,
    peer_present: bool,
    peer_lost: u64,
    peer_returned: u64,
    stats_seq: u64,
}

impl<M: LinkMessage> DownlinkShell<M> {
    fn handle(&mut self, raw: RawFrame) {
        let Some(bytes) = raw.payload() else {
            self.down.on_oversize();
            return;
        };
        let step = self.down.on_frame(raw.key, bytes, raw.arrival_ns);
        if let Some(rtt) = step.rtt_ns {
            let _ = self.rtt_hist.record(rtt.clamp(1_000, 600_000_000_000));
        }
        if let Some(e) = step.echo {
            self.echo.store(e);
        }
        if step.peer_restarted {
            tracing::warn!(
                "peer restarted (new epoch): clock estimate reset, holding until re-estimated"
            );
            self.holding_logged = false;
        }
        match step.outcome {
            Outcome::Forward(msg) => {
                let age = raw.arrival_ns.wrapping_sub(msg.stamp_ns());
                let _ = self.age_hist.record(age.clamp(1_000, 600_000_000_000));
                let local = msg.with_stamp(self.clock.to_mono(msg.stamp_ns()));
                if self.sink.publish(local).is_err() {
                    self.publish_failed += 1;
                }
                let took = mono_now_ns().saturating_sub(self.clock.to_mono(raw.arrival_ns));
                let _ = self.latency_hist.record(took.clamp(1_000, 600_000_000_000));
                self.holding_logged = false;
            }
            Outcome::Held if !self.holding_logged => {
                self.holding_logged = true;
                tracing::info!("holding peer data until the clock offset is estimated");
            }
            Outcome::Malformed(reason) => {
                self.malformed_logged += 1;
                let n = self.malformed_logged;
                if n <= 10 || n.is_multiple_of(1_000) {
                    tracing::warn!(
                        "malformed frame from the peer ({reason:?}, {} bytes); {n} so far",
                        raw.len
                    );
                }
            }
            _ => {}
        }
    }

    fn publish_stats(&mut self, now: u64, side: Side, link: &ZenohLink, up: &UplinkCounters) {
        let snap = self.down.snapshot(self.clock.to_wire(now));
        if snap.peer_present != self.peer_present {
            if snap.peer_present {
                self.peer_returned += u64::from(self.peer_lost > 0);
                tracing::info!("peer present");
            } else {
                self.peer_lost += 1;
                tracing::warn!(
                    "peer absent: no frame for {} ms",
                    snap.peer_silence_ns.unwrap_or(0) / 1_000_000
                );
            }
            self.peer_present = snap.peer_present;
        }
        let zc = link.counters();
        let mut flags = 0;
        if snap.peer_present {
            flags |= link_flags::PEER_PRESENT;
        }
        if let Some(e) = &snap.estimate {
            flags |= link_flags::ESTIMATE_VALID;
            if e.drift_fitted {
                flags |= link_flags::DRIFT_FITTED;
            }
        }
        if zc.allowed_links_open.load(Ordering::Relaxed) > 0 {
            flags |= link_flags::TRANSPORT_UP;
        }
        let c = &snap.counters;
        let stats = LinkStats {
            seq: self.stats_seq,
            stamp_ns: now,
            rtt_min_ns: snap.rtt.min,
            rtt_p50_ns: snap.rtt.p50,
            rtt_p90_ns: snap.rtt.p90,
            offset_ns: snap.estimate.map_or(0, |e| e.offset_ns),
            offset_bound_ns: snap.estimate.map_or(0, |e| e.rtt_min_ns / 2),
            drift_ppb: snap.estimate.map_or(0, |e| e.drift_ppb),
            rx_age_p50_ns: snap.rx_age.p50,
            rx_age_max_ns: snap.rx_age.max,
            peer_silence_ns: snap.peer_silence_ns.unwrap_or(u64::MAX),
            frames_received: c.frames_received,
            frames_lost: c.frames_lost,
            forwarded: c.forwarded,
            held_no_estimate: c.held_no_estimate,
            malformed: c.malformed_total(),
            dropped: zc.rx_queue_full.load(Ordering::Relaxed)
                + self.publish_failed
                + up.put_failed.load(Ordering::Relaxed),
            frames_sent: up.data_sent.load(Ordering::Relaxed)
                + up.heartbeats_sent.load(Ordering::Relaxed),
            loss_ppm: snap.loss_ppm,
            peer_restarts: c.peer_restarts as u32,
            flags,
            side: side.code(),
            peer_epoch: snap.peer_epoch.unwrap_or(0),
            reserved: 0,
        };
        if self.sink.publish_stats(stats).is_err() {
            self.publish_failed += 1;
        }
        self.stats_seq += 1;
    }

    fn finish(self) -> DownlinkResult {
        let snap = self.down.snapshot(self.clock.now_ns());
        DownlinkResult {
            counters: snap.counters,
            rtt: percentiles(&self.rtt_hist),
            rx_age: percentiles(&self.age_hist),
            latency: percentiles(&self.latency_hist),
            last_offset_ns: snap.estimate.map(|e| e.offset_ns),
            peer_lost: self.peer_lost,
            peer_returned: self.peer_returned,
            publish_failed: self.publish_failed,
            stats_published: self.stats_seq,
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn downlink_thread<M: LinkMessage>(
    opts: BridgeOptions,
    epoch: u32,
    rx: Receiver<RawFrame>,
    echo: Arc<EchoCell>,
    link: Arc<ZenohLink>,
    halt: Arc<AtomicBool>,
    up: Arc<UplinkCounters>,
    ready: std::sync::mpsc::SyncSender<Result<(), BridgeError>>,
) -> Result<DownlinkResult, BridgeError> {
    let cfg = &opts.config;
    let node_name = format!("hsc_link_{}_down", cfg.side);
    let sink = match LocalSink::<M>::open(&opts.iox_prefix, &node_name, &opts.run) {
        Ok(s) => {
            let _ = ready.send(Ok(()));
            s
        }
        Err(source) => {
            let _ = ready.send(Err(BridgeError::Ipc {
                what: "local sink",
                source,
            }));
            return Err(BridgeError::Thread("downlink start-up failed".into()));
        }
    };
    let dcfg = DownlinkConfig {
        estimator: cfg.clock.estimator(),
        restamp: cfg.clock.restamp(),
        peer_timeout_ns: cfg.timing.peer_timeout_ms * 1_000_000,
        ..DownlinkConfig::default()
    };
    let mut shell = DownlinkShell {
        down: Downlink::<M>::new(dcfg, epoch),
        sink,
        clock: opts.clock,
        echo,
        rtt_hist: histogram(),
        age_hist: histogram(),
        latency_hist: histogram(),
        publish_failed: 0,
        malformed_logged: 0,
        holding_logged: false,
        peer_present: false,
        peer_lost: 0,
        peer_returned: 0,
        stats_seq: 0,
    };
    let stats_period_ns = (1e9 / cfg.timing.stats_hz).round() as u64;
    let mut next_stats = mono_now_ns();
    while !halt.load(Ordering::Relaxed) {
        let wait = next_stats.saturating_sub(mono_now_ns()).min(50_000_000);
        match rx.recv_timeout(Duration::from_nanos(wait)) {
            Ok(raw) => {
                shell.handle(raw);
                while let Ok(raw) = rx.try_recv() {
                    shell.handle(raw);
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        let now = mono_now_ns();
        if now >= next_stats {
            next_stats = now + stats_period_ns;
            shell.publish_stats(now, cfg.side, &link, &up);
        }
    }
    Ok(shell.finish())
}
