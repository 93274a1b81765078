//! The emulator's imperative shell: the sample clock on absolute deadlines, the line, fault
//! injection, the command log and the run summary, around the pure [`DeviceModel`].

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use firmware_proto::{
    encode_frame, encode_frame_with_crc_xor, Header, Message, MAX_WIRE_FRAME_LEN,
};
use hdrhistogram::Histogram;
use nix::poll::{poll, PollFd, PollFlags, PollTimeout};
use serde::Serialize;

use super::device::{DeviceCounters, DeviceModel, DeviceSpec};
use super::endpoint::{Endpoint, EndpointError, EndpointSpec};
use super::faults::{FaultInjector, FaultPlan, FrameFate, InjectedFaults, LinkPhase};
use super::profile::ForceProfile;
use shared::clock::monotonic_ns;

/// Everything a run needs.
#[derive(Debug, Clone)]
pub struct EmulatorConfig {
    /// The line.
    pub endpoint: EndpointSpec,
    /// Hand forces over time.
    pub profile: ForceProfile,
    /// The emulated device.
    pub device: DeviceSpec,
    /// Faults to inject.
    pub faults: FaultPlan,
    /// Stop after this many seconds (None: until `stop`).
    pub duration_s: Option<f64>,
    /// Write every received command as CSV here.
    pub command_log: Option<PathBuf>,
    /// Phase alignment (PROTOCOL.md section 5): shift the sample clock so samples arrive this
    /// long before the host's loop tick, estimated from the arrival of its commands, us.
    pub phase_lead_us: Option<u64>,
}

/// Largest sample-clock correction per received command, us (keeps the sample rate within 5 %).
const MAX_PHASE_STEP_US: f64 = 1_000.0;

/// The correction of the next sample time that moves it toward `lead_us` before the host tick
/// that follows a command received at `cmd_us`: a proportional phase-locked loop, wrapped to
/// half a period, step-limited.
pub fn phase_correction_us(cmd_us: u64, next_tick_us: u64, period_us: u64, lead_us: u64) -> i64 {
    let period = period_us.max(1) as i64;
    let desired = cmd_us as i64 + period - (lead_us as i64 % period);
    let mut e = (desired - next_tick_us as i64) % period;
    if e > period / 2 {
        e -= period;
    } else if e <= -period / 2 {
        e += period;
    }
    (e as f64 * 0.25).clamp(-MAX_PHASE_STEP_US, MAX_PHASE_STEP_US) as i64
}

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
pub enum EmulatorError {
    /// The line could not be opened.
    #[error(transparent)]
    Endpoint(#[from] EndpointError),
    /// The command log could not be written.
    #[error("command log {path}: {source}")]
    CommandLog {
        /// File.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// The line failed while in use.
    #[error("line I/O failed on {path}: {source}")]
    Io {
        /// Host path.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// The round-trip histogram could not be created.
    #[error("cannot create the round-trip histogram: {0}")]
    Histogram(String),
}

/// Round-trip statistics (sample taken -> host loop -> PositionCommand echoing it received), us.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct RoundTripUs {
    /// Samples echoed.
    pub count: u64,
    /// Median.
    pub p50: u64,
    /// 99th percentile.
    pub p99: u64,
    /// Maximum.
    pub max: u64,
    /// Mean.
    pub mean: f64,
}

/// The summary JSON of a run.
#[derive(Debug, Clone, Serialize)]
pub struct EmulatorSummary {
    /// Path the host opens.
    pub device_path: String,
    /// Wall time run, s.
    pub duration_s: f64,
    /// Frames written (all messages, intact or corrupted).
    pub frames_sent: u64,
    /// ForceSamples produced.
    pub samples_sent: u64,
    /// PositionCommands received.
    pub commands_received: u64,
    /// Commands with the NEUTRAL flag.
    pub neutral_commands: u64,
    /// Cue round trip (sample taken -> cue echoing it received), us.
    pub cue_round_trip_us: RoundTripUs,
    /// The round trip minus the host's hold time of the sample (waiting for its loop tick):
    /// the two pty/serial hops plus decoding and encoding, us.
    pub link_round_trip_us: RoundTripUs,
    /// Faults injected.
    pub injected: InjectedFaults,
    /// Device counters.
    pub device: DeviceCounters,
    /// Bytes the line refused (host not reading).
    pub tx_bytes_refused: u64,
    /// Sample periods skipped because the emulator was late by more than one period.
    pub missed_ticks: u64,
    /// Last command targets received (p1, p2).
    pub last_command: Option<(f32, f32)>,
    /// Servo positions at the end.
    pub final_positions: (f64, f64),
    /// Latched device faults at the end.
    pub faults_latched: u16,
}

struct Tx {
    seq: u32,
    frames_sent: u64,
    refused: u64,
    buf: Vec<u8>,
}

impl Tx {
    fn queue(&mut self, now_us: u64, m: &Message, fate: FrameFate) {
        let mut frame = [0u8; MAX_WIRE_FRAME_LEN];
        let header = Header::new(self.seq, now_us);
        self.seq = self.seq.wrapping_add(1);
        let encoded = match fate {
            FrameFate::Drop => return,
            FrameFate::Send => encode_frame(&header, m, &mut frame),
            FrameFate::CorruptCrc => encode_frame_with_crc_xor(&header, m, &mut frame, 0xA5A5_5A5A),
        };
        if let Ok(n) = encoded {
            self.buf.extend_from_slice(&frame[..n]);
            self.frames_sent += 1;
        }
    }

    fn flush(&mut self, line: &mut Endpoint) -> std::io::Result<()> {
        if self.buf.is_empty() {
            return Ok(());
        }
        let n = line.write_nonblocking(&self.buf)?;
        self.refused += (self.buf.len() - n) as u64;
        self.buf.clear();
        Ok(())
    }
}

fn round_trip(h: &Histogram<u64>) -> RoundTripUs {
    RoundTripUs {
        count: h.len(),
        p50: h.value_at_quantile(0.5),
        p99: h.value_at_quantile(0.99),
        max: h.max(),
        mean: h.mean(),
    }
}

/// Runs the emulator until `duration_s` or `stop`. `on_path` is called with the host path when
/// the line is first opened and after every reconnect.
pub fn run(
    config: &EmulatorConfig,
    stop: &AtomicBool,
    on_path: impl FnMut(&Path),
) -> Result<EmulatorSummary, EmulatorError> {
    run_with_forces(config, stop, on_path, &mut |t_s| config.profile.at(t_s))
}

/// [`run`] with the hand forces from `forces` (called once per sample tick with the time since
/// the emulator started, s) instead of `config.profile`: the closed-loop scripted operator
/// ([`super::operator_link`]) plugs in here.
pub fn run_with_forces(
    config: &EmulatorConfig,
    stop: &AtomicBool,
    mut on_path: impl FnMut(&Path),
    forces: &mut dyn FnMut(f64) -> (f64, f64),
) -> Result<EmulatorSummary, EmulatorError> {
    let mut log = match &config.command_log {
        Some(p) => {
            let err = |source| EmulatorError::CommandLog {
                path: p.display().to_string(),
                source,
            };
            let mut w = std::io::BufWriter::new(std::fs::File::create(p).map_err(err)?);
            writeln!(
                w,
                "t_us,seq,p1,p2,flags,echo_seq,rtt_us,link_rtt_us,pos1,pos2"
            )
            .map_err(err)?;
            Some((w, p.clone()))
        }
        None => None,
    };
    let mut rtt = Histogram::<u64>::new_with_bounds(1, 60_000_000, 3)
        .map_err(|e| EmulatorError::Histogram(e.to_string()))?;
    let mut link_rtt = rtt.clone();
    let mut faults = FaultInjector::new(config.faults.clone());
    let mut device = DeviceModel::new(config.device.clone());
    let mut line = Some(Endpoint::open(&config.endpoint)?);
    let host_path = line
        .as_ref()
        .map(|l| l.host_path().display().to_string())
        .unwrap_or_default();
    if let Some(l) = &line {
        on_path(l.host_path());
    }
    let start_ns = monotonic_ns();
    let now_us = || (monotonic_ns() - start_ns) / 1000;
    let mut tx = Tx {
        seq: 0,
        frames_sent: 0,
        refused: 0,
        buf: Vec::with_capacity(4096),
    };
    let mut out: Vec<Message> = Vec::with_capacity(16);
    device.boot(0, &mut out);
    let mut next_tick_us = 0u64;
    let mut last_tick_us = 0u64;
    let mut missed_ticks = 0u64;
    let mut rx = [0u8; 1024];
    let mut logged = 0usize;
    loop {
        let t_us = now_us();
        let t_s = t_us as f64 * 1e-6;
        if stop.load(Ordering::Relaxed) || config.duration_s.is_some_and(|d| t_s >= d) {
            break;
        }
        let phase = faults.phase(t_s);
        match (phase, line.is_some()) {
            (LinkPhase::Unplugged, true) => {
                line = None;
                faults.injected.disconnects += 1;
                tx.buf.clear();
            }
            (LinkPhase::Up | LinkPhase::Stalled, false) => {
                let l = Endpoint::open(&config.endpoint)?;
                on_path(l.host_path());
                line = Some(l);
                faults.injected.reconnects += 1;
                device.boot(t_us, &mut out);
            }
            _ => {}
        }
        // wait for host bytes or the next tick
        let wait_ms = next_tick_us.saturating_sub(t_us).div_ceil(1000).min(50);
        if let Some(l) = line.as_mut() {
            let fd = l.fd();
            // SAFETY: `fd` stays open while `l` lives, which covers this poll.
            let bfd = unsafe { std::os::fd::BorrowedFd::borrow_raw(fd) };
            let mut fds = [PollFd::new(bfd, PollFlags::POLLIN)];
            let timeout = PollTimeout::try_from(wait_ms as i32).unwrap_or(PollTimeout::ZERO);
            let _ = poll(&mut fds, timeout);
            loop {
                let n = l
                    .read_available(&mut rx)
                    .map_err(|source| EmulatorError::Io {
                        path: host_path.clone(),
                        source,
                    })?;
                if n == 0 {
                    break;
                }
                device.receive(now_us(), &rx[..n], &mut out);
            }
        } else {
            std::thread::sleep(std::time::Duration::from_millis(wait_ms.max(1)));
        }
        let t_us = now_us();
        let tick_due = t_us >= next_tick_us;
        if tick_due {
            let period = device.sample_period_us();
            let dt_s = t_us.saturating_sub(last_tick_us) as f64 * 1e-6;
            last_tick_us = t_us;
            let f = forces(t_us as f64 * 1e-6);
            device.tick(t_us, f, &mut out);
            next_tick_us += period;
            if t_us > next_tick_us + period {
                let behind = (t_us - next_tick_us) / period;
                missed_ticks += behind;
                next_tick_us += behind * period;
            }
            if phase == LinkPhase::Up {
                faults.garbage(dt_s, &mut tx.buf);
            }
        }
        // everything the device said goes out now, unless stalled or unplugged
        let stalled = phase != LinkPhase::Up;
        for m in out.drain(..) {
            if stalled {
                if matches!(m, Message::ForceSample(_)) {
                    faults.injected.stalled_frames += 1;
                }
                continue;
            }
            let fate = faults.frame_fate();
            tx.queue(t_us, &m, fate);
        }
        if let Some(l) = line.as_mut() {
            if let Err(source) = tx.flush(l) {
                return Err(EmulatorError::Io {
                    path: host_path.clone(),
                    source,
                });
            }
        } else {
            tx.buf.clear();
        }
        // record round trips and the log of new commands
        for r in &device.command_log[logged..] {
            if let Some(lead) = config.phase_lead_us {
                let step =
                    phase_correction_us(r.t_us, next_tick_us, device.sample_period_us(), lead);
                next_tick_us = next_tick_us.saturating_add_signed(step);
            }
            if let Some(us) = r.rtt_us {
                let _ = rtt.record(us.clamp(1, 60_000_000));
            }
            if let Some(us) = r.link_rtt_us {
                let _ = link_rtt.record(us.clamp(1, 60_000_000));
            }
            if let Some((w, p)) = log.as_mut() {
                let text = |v: Option<u64>| v.map(|v| v.to_string()).unwrap_or_default();
                writeln!(
                    w,
                    "{},{},{},{},{},{},{},{},{:.6},{:.6}",
                    r.t_us,
                    r.seq,
                    r.p1,
                    r.p2,
                    r.flags,
                    r.echo_seq,
                    text(r.rtt_us),
                    text(r.link_rtt_us),
                    r.pos1,
                    r.pos2
                )
                .map_err(|source| EmulatorError::CommandLog {
                    path: p.display().to_string(),
                    source,
                })?;
            }
        }
        logged = device.command_log.len();
        if logged > 100_000 {
            device.command_log.clear();
            logged = 0;
        }
    }
    if let Some((mut w, p)) = log {
        w.flush().map_err(|source| EmulatorError::CommandLog {
            path: p.display().to_string(),
            source,
        })?;
    }
    let (latched, _) = device.faults();
    Ok(EmulatorSummary {
        device_path: host_path,
        duration_s: now_us() as f64 * 1e-6,
        frames_sent: tx.frames_sent,
        samples_sent: device.counters.samples,
        commands_received: device.counters.commands,
        neutral_commands: device.counters.neutral_commands,
        cue_round_trip_us: round_trip(&rtt),
        link_round_trip_us: round_trip(&link_rtt),
        injected: faults.injected,
        device: device.counters,
        tx_bytes_refused: tx.refused,
        missed_ticks,
        last_command: device.command_log.last().map(|r| (r.p1, r.p2)).or(None),
        final_positions: device.positions(),
        faults_latched: latched,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phase_loop_moves_the_sample_toward_the_lead_and_wraps() {
        // host ticks at 0, 20, 40 ms (commands arrive then); we want samples 3 ms before a tick
        // next sample planned at 30 ms, desired 37 ms: +7 ms error, step 1.75 ms clamped to 1 ms
        assert_eq!(phase_correction_us(20_000, 30_000, 20_000, 3_000), 1_000);
        // already aligned: no correction
        assert_eq!(phase_correction_us(20_000, 37_000, 20_000, 3_000), 0);
        // 2 ms late relative to the desired phase: step back by a quarter
        assert_eq!(phase_correction_us(20_000, 39_000, 20_000, 3_000), -500);
        // an error of most of a period wraps to a small one the other way
        assert_eq!(phase_correction_us(20_000, 56_000, 20_000, 3_000), 250);
    }
}
