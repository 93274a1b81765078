//! The serial joystick force source: `--joystick serial:PATH[@BAUD]`.
//!
//! A reader thread owns the port and does all blocking I/O: it opens the path (reopening it
//! every 100 ms while it is absent, so unplug/replug or a re-pointed symlink reconnects without
//! restarting the master), runs the handshake of `firmware-proto/PROTOCOL.md`, decodes frames and
//! publishes the newest ForceSample through a wait-free [`slot`]. The 50 Hz loop calls
//! [`SerialForceSource::read`] (one atomic swap, no syscall) and
//! [`SerialForceSource::send_cue`], which encodes the PositionCommand into a stack buffer and
//! writes it with one non-blocking `write(2)` on a duplicate of the port's descriptor, handed
//! over by the reader thread through an atomic (no lock, no allocation). A sample older than the
//! stale timeout makes the reading [`status::STALE`] with zero force.

mod reader;
pub mod slot;
pub mod spec;
pub mod stats;

use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::sync::atomic::{AtomicBool, AtomicI32, AtomicU32, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use firmware_proto::message::{command_flags, sample_status};
use firmware_proto::{encode_frame, Header, Message, PositionCommand, MAX_WIRE_FRAME_LEN};
use hdrhistogram::Histogram;
use master_core::force_source::{status, AgeMs, ForceReading, ForceSource, HapticCue, LinkStats};
use stats::LinkCounters;

pub use spec::{SerialSpec, SerialSpecError, DEFAULT_BAUD};

/// Tunables of the serial source.
#[derive(Debug, Clone)]
pub struct SerialSourceConfig {
    /// Port to open.
    pub spec: SerialSpec,
    /// A sample older than this (host receive time) is stale, ns (default 100 ms: five periods).
    pub stale_timeout_ns: u64,
    /// Delay between attempts to open an absent port.
    pub reopen_interval: Duration,
    /// Read timeout of the reader thread (bounds its reaction to stop requests).
    pub read_timeout: Duration,
    /// Host Hello repetition until the device answers.
    pub hello_interval: Duration,
}

impl SerialSourceConfig {
    /// Defaults for `spec`.
    pub fn new(spec: SerialSpec) -> Self {
        Self {
            spec,
            stale_timeout_ns: 100_000_000,
            reopen_interval: Duration::from_millis(100),
            read_timeout: Duration::from_millis(20),
            hello_interval: Duration::from_millis(250),
        }
    }
}

/// Errors starting the serial source.
#[derive(Debug, thiserror::Error)]
pub enum SerialSourceError {
    /// The reader thread could not be spawned.
    #[error("cannot spawn the serial reader thread for {path}: {source}")]
    Spawn {
        /// Device path.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The sample-age histogram could not be created.
    #[error("cannot create the sample-age histogram: {reason}")]
    Histogram {
        /// hdrhistogram's reason.
        reason: String,
    },
}

/// The newest sample as handed from the reader thread to the loop.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SlotSample {
    /// Axis 1 force, N.
    pub f1_n: f32,
    /// Axis 2 force, N.
    pub f2_n: f32,
    /// ForceSample status bits.
    pub status: u8,
    /// Device sequence number.
    pub seq: u32,
    /// Device timestamp, us.
    pub t_us: u64,
    /// Host monotonic receive time, ns; 0 = no sample yet.
    pub rx_ns: u64,
}

/// State shared by the loop and the reader thread; all atomics.
#[derive(Debug, Default)]
struct Shared {
    counters: LinkCounters,
    /// Write descriptor handed to the loop (-1: none pending). Ownership moves with the swap.
    pending_write_fd: AtomicI32,
    /// The host's frame counter (shared by Hellos from the reader and commands from the loop).
    tx_seq: AtomicU32,
    connected: AtomicBool,
    version_ok: AtomicBool,
    stop: AtomicBool,
}

/// The serial joystick behind [`ForceSource`]; see the module doc.
pub struct SerialForceSource {
    shared: Arc<Shared>,
    newest: slot::SlotReader<SlotSample>,
    write_fd: Option<OwnedFd>,
    last_sample: SlotSample,
    last_status: u32,
    stale_timeout_ns: u64,
    age_us: Histogram<u64>,
    stale_cycles: u64,
    path: String,
    reader: Option<JoinHandle<()>>,
}

impl SerialForceSource {
    /// Starts the reader thread on `config.spec` (the port may appear later).
    pub fn start(config: SerialSourceConfig) -> Result<Self, SerialSourceError> {
        let shared = Arc::new(Shared {
            pending_write_fd: AtomicI32::new(-1),
            ..Shared::default()
        });
        let (writer, newest) = slot::newest_slot(SlotSample::default());
        let path = config.spec.path.display().to_string();
        let thread_shared = Arc::clone(&shared);
        let stale_timeout_ns = config.stale_timeout_ns;
        let reader = std::thread::Builder::new()
            .name("joystick-serial".into())
            .spawn(move || reader::run(config, thread_shared, writer))
            .map_err(|source| SerialSourceError::Spawn {
                path: path.clone(),
                source,
            })?;
        let age_us = Histogram::new_with_bounds(1, 60_000_000, 3).map_err(|e| {
            SerialSourceError::Histogram {
                reason: e.to_string(),
            }
        })?;
        Ok(Self {
            shared,
            newest,
            write_fd: None,
            last_sample: SlotSample::default(),
            last_status: status::STALE,
            stale_timeout_ns,
            age_us,
            stale_cycles: 0,
            path,
            reader: Some(reader),
        })
    }

    /// Whether the port is open now.
    pub fn connected(&self) -> bool {
        self.shared.connected.load(Ordering::Relaxed)
    }

    /// The link statistics so far.
    pub fn link_stats(&self) -> LinkStats {
        let c = &self.shared.counters;
        let g = LinkCounters::get;
        let ms = |q: f64| self.age_us.value_at_quantile(q) as f64 / 1000.0;
        LinkStats {
            path: self.path.clone(),
            frames_ok: g(&c.frames_ok),
            crc_errors: g(&c.crc_errors),
            resyncs: g(&c.resyncs),
            bytes_discarded: g(&c.bytes_discarded),
            sample_age_ms: AgeMs {
                p50: ms(0.5),
                p99: ms(0.99),
                max: self.age_us.max() as f64 / 1000.0,
                count: self.age_us.len(),
            },
            disconnects: g(&c.disconnects),
            reconnects: g(&c.reconnects),
            framing_errors: g(&c.framing_errors),
            payload_errors: g(&c.payload_errors),
            version_mismatches: g(&c.version_mismatches),
            samples: g(&c.samples),
            frames_lost: g(&c.frames_lost),
            handshakes: g(&c.handshakes),
            commands_sent: g(&c.commands_sent),
            commands_dropped: g(&c.commands_dropped),
            stale_cycles: self.stale_cycles,
            device_faults_latched: g(&c.device_faults_latched),
        }
    }

    /// Takes over a write descriptor the reader thread handed over, if any.
    fn adopt_write_fd(&mut self) {
        let fd = self.shared.pending_write_fd.swap(-1, Ordering::AcqRel);
        if fd >= 0 {
            // SAFETY: the reader thread created `fd` with dup(2) and gave up ownership when it
            // stored it; the swap above made this side the only owner.
            self.write_fd = Some(unsafe { OwnedFd::from_raw_fd(fd) });
        }
    }
}

impl ForceSource for SerialForceSource {
    fn link_stats(&self) -> Option<LinkStats> {
        Some(SerialForceSource::link_stats(self))
    }

    fn read(&mut self, now_ns: u64) -> ForceReading {
        let s = self.newest.latest();
        self.last_sample = s;
        let age_ns = now_ns.saturating_sub(s.rx_ns);
        let fresh = s.rx_ns != 0 && age_ns <= self.stale_timeout_ns;
        let sensor_fault = s.status & sample_status::SENSOR_FAULT != 0;
        let version_ok = self.shared.version_ok.load(Ordering::Relaxed);
        let mut st = status::OK;
        if !fresh {
            st |= status::STALE;
        }
        if !self.connected() {
            st |= status::DISCONNECTED | status::STALE;
        }
        if sensor_fault || !version_ok {
            st |= status::DEVICE_FAULT | status::STALE;
        }
        self.last_status = st;
        if st != status::OK {
            self.stale_cycles += 1;
            return ForceReading {
                f1_n: 0.0,
                f2_n: 0.0,
                stamp_ns: s.rx_ns,
                status: st,
            };
        }
        let _ = self.age_us.record((age_ns / 1000).clamp(1, 60_000_000));
        ForceReading {
            f1_n: f64::from(s.f1_n),
            f2_n: f64::from(s.f2_n),
            stamp_ns: s.rx_ns,
            status: st,
        }
    }

    fn send_cue(&mut self, cue: HapticCue, now_ns: u64) {
        self.adopt_write_fd();
        let Some(fd) = self.write_fd.as_ref() else {
            LinkCounters::add(&self.shared.counters.commands_dropped, 1);
            return;
        };
        let clamp = |p: f64| {
            if p.is_finite() {
                p.clamp(-1.0, 1.0) as f32
            } else {
                0.0
            }
        };
        let s = self.last_sample;
        let mut flags = 0;
        if self.last_status != status::OK {
            flags |= command_flags::NEUTRAL;
        }
        if s.rx_ns == 0 {
            flags |= command_flags::NO_ECHO;
        }
        let neutral = flags & command_flags::NEUTRAL != 0;
        let message = Message::PositionCommand(PositionCommand {
            p1: if neutral { 0.0 } else { clamp(cue.p1) },
            p2: if neutral { 0.0 } else { clamp(cue.p2) },
            flags,
            echo_seq: if s.rx_ns == 0 { 0 } else { s.seq },
            echo_t_us: if s.rx_ns == 0 { 0 } else { s.t_us },
            echo_hold_us: if s.rx_ns == 0 {
                0
            } else {
                (now_ns.saturating_sub(s.rx_ns) / 1000).min(u64::from(u32::MAX)) as u32
            },
        });
        let seq = self.shared.tx_seq.fetch_add(1, Ordering::Relaxed);
        let mut buf = [0u8; MAX_WIRE_FRAME_LEN];
        let Ok(n) = encode_frame(&Header::new(seq, now_ns / 1000), &message, &mut buf) else {
            LinkCounters::add(&self.shared.counters.commands_dropped, 1);
            return;
        };
        // SAFETY: `buf[..n]` is a valid initialised buffer and `fd` an open descriptor we own.
        let written = unsafe { libc::write(fd.as_raw_fd(), buf.as_ptr().cast(), n) };
        if written == n as isize {
            LinkCounters::add(&self.shared.counters.commands_sent, 1);
            return;
        }
        LinkCounters::add(&self.shared.counters.commands_dropped, 1);
        if written < 0 {
            let err = std::io::Error::last_os_error();
            if err.kind() != std::io::ErrorKind::WouldBlock
                && err.kind() != std::io::ErrorKind::Interrupted
            {
                // the port is gone; the reader thread reopens it and hands over a new descriptor
                self.write_fd = None;
            }
        }
        // a partial write leaves a cut frame: the device discards it at the next delimiter
    }
}

impl Drop for SerialForceSource {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(handle) = self.reader.take() {
            let _ = handle.join();
        }
        let fd = self.shared.pending_write_fd.swap(-1, Ordering::AcqRel);
        if fd >= 0 {
            // SAFETY: ownership of a pending descriptor is ours once the reader has stopped.
            drop(unsafe { OwnedFd::from_raw_fd(fd) });
        }
    }
}

#[cfg(test)]
mod tests {
    //! The serial source against the emulator on a real pseudo-terminal.

    use super::*;
    use crate::emulator::{
        self, DeviceSpec, EmulatorConfig, EndpointSpec, FaultPlan, ForceProfile,
    };
    use shared::clock::monotonic_ns;
    use std::path::PathBuf;
    use std::sync::atomic::AtomicBool;

    struct Emu {
        stop: Arc<AtomicBool>,
        handle: Option<JoinHandle<Result<emulator::EmulatorSummary, emulator::EmulatorError>>>,
    }

    impl Emu {
        fn start(link: PathBuf, faults: FaultPlan, duration_s: f64) -> Self {
            Self::start_with(link, faults, duration_s, DeviceSpec::default())
        }

        fn start_with(
            link: PathBuf,
            faults: FaultPlan,
            duration_s: f64,
            device: DeviceSpec,
        ) -> Self {
            Self::start_full(link, faults, duration_s, device, None)
        }

        fn start_full(
            link: PathBuf,
            faults: FaultPlan,
            duration_s: f64,
            device: DeviceSpec,
            phase_lead_us: Option<u64>,
        ) -> Self {
            let stop = Arc::new(AtomicBool::new(false));
            let config = EmulatorConfig {
                endpoint: EndpointSpec::Pty {
                    link: Some(link.clone()),
                },
                profile: ForceProfile::Constant {
                    f1_n: 12.5,
                    f2_n: -3.0,
                },
                device,
                faults,
                duration_s: Some(duration_s),
                command_log: None,
                phase_lead_us,
            };
            let s = Arc::clone(&stop);
            let handle = std::thread::spawn(move || emulator::run(&config, &s, |_| {}));
            // wait for the symlink
            for _ in 0..200 {
                if link.exists() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            Self {
                stop,
                handle: Some(handle),
            }
        }

        fn finish(mut self) -> emulator::EmulatorSummary {
            self.stop.store(true, Ordering::Relaxed);
            self.handle
                .take()
                .expect("joined once")
                .join()
                .expect("emulator thread")
                .expect("emulator run")
        }
    }

    /// A 50 Hz loop on absolute deadlines for `cycles`; returns the readings.
    fn run_loop(src: &mut SerialForceSource, cycles: usize, cue: HapticCue) -> Vec<ForceReading> {
        run_loop_from(src, monotonic_ns(), cycles, cue)
    }

    /// The same loop with its first deadline 20 ms after `start_ns`.
    fn run_loop_from(
        src: &mut SerialForceSource,
        start_ns: u64,
        cycles: usize,
        cue: HapticCue,
    ) -> Vec<ForceReading> {
        let mut out = Vec::with_capacity(cycles);
        let mut next = start_ns;
        for _ in 0..cycles {
            next += 20_000_000;
            let now = monotonic_ns();
            if next > now {
                std::thread::sleep(Duration::from_nanos(next - now));
            }
            let now = monotonic_ns();
            let r = src.read(now);
            src.send_cue(cue, now);
            out.push(r);
        }
        out
    }

    fn source(link: &std::path::Path) -> SerialForceSource {
        let spec: SerialSpec = link.display().to_string().parse().expect("spec");
        SerialForceSource::start(SerialSourceConfig::new(spec)).expect("start")
    }

    #[test]
    fn forces_arrive_and_cues_return_with_round_trip() {
        let dir = tempfile::tempdir().expect("tempdir");
        let link = dir.path().join("joy");
        let emu = Emu::start(link.clone(), FaultPlan::default(), 30.0);
        let mut src = source(&link);
        let cue = HapticCue { p1: 0.5, p2: -0.25 };
        let readings = run_loop(&mut src, 75, cue);
        let stats = src.link_stats();
        drop(src);
        let summary = emu.finish();
        let fresh: Vec<_> = readings.iter().filter(|r| r.status == status::OK).collect();
        assert!(fresh.len() >= 50, "only {} fresh readings", fresh.len());
        assert!(fresh.iter().all(|r| r.f1_n == 12.5 && r.f2_n == -3.0));
        assert!(stats.frames_ok >= 50, "{stats:?}");
        assert_eq!(stats.crc_errors, 0);
        assert_eq!(stats.handshakes, 1);
        assert!(stats.sample_age_ms.p99 < 100.0, "{stats:?}");
        assert!(summary.commands_received >= 50, "{summary:?}");
        assert_eq!(summary.last_command, Some((0.5, -0.25)));
        assert!(
            (summary.final_positions.0 - 0.5).abs() < 0.05,
            "{summary:?}"
        );
        assert!(summary.cue_round_trip_us.count >= 40, "{summary:?}");
        assert!(summary.cue_round_trip_us.p50 <= 40_000, "{summary:?}");
    }

    #[test]
    fn a_phase_aligned_device_cuts_the_sample_age() {
        let dir = tempfile::tempdir().expect("tempdir");
        let link = dir.path().join("joy");
        let emu = Emu::start_full(
            link.clone(),
            FaultPlan::default(),
            30.0,
            DeviceSpec::default(),
            Some(3_000),
        );
        let mut src = source(&link);
        // find when samples arrive, then tick 1 ms before each arrival: unaligned, every sample
        // would wait ~19 ms for the loop
        let first = (0..200)
            .find_map(|_| {
                std::thread::sleep(Duration::from_millis(5));
                let r = src.read(monotonic_ns());
                (r.status == status::OK).then_some(r.stamp_ns)
            })
            .expect("a first sample");
        let start = first + 20_000_000 - 1_000_000;
        // let the device lock on (1 ms per period at most), then measure
        let _ = run_loop_from(&mut src, start, 40, HapticCue::default());
        let before = src.link_stats().sample_age_ms.count;
        let _ = run_loop_from(&mut src, start + 40 * 20_000_000, 60, HapticCue::default());
        let stats = src.link_stats();
        drop(src);
        let summary = emu.finish();
        assert!(stats.sample_age_ms.count >= before + 50, "{stats:?}");
        // free-running, the age is anywhere in 0..20 ms; locked, about the 3 ms lead
        assert!(stats.sample_age_ms.p50 < 8.0, "{stats:?}");
        assert!(summary.link_round_trip_us.p50 < summary.cue_round_trip_us.p50 + 1);
    }

    #[test]
    fn garbage_and_bad_crcs_are_counted_and_skipped() {
        let dir = tempfile::tempdir().expect("tempdir");
        let link = dir.path().join("joy");
        let faults = FaultPlan {
            garbage_bytes_per_s: 2_000.0,
            corrupt_crc_prob: 0.1,
            seed: 3,
            ..FaultPlan::default()
        };
        let emu = Emu::start(link.clone(), faults, 30.0);
        let mut src = source(&link);
        let readings = run_loop(&mut src, 100, HapticCue::default());
        let stats = src.link_stats();
        drop(src);
        let summary = emu.finish();
        assert!(summary.injected.garbage_bytes > 1_000, "{summary:?}");
        assert!(stats.crc_errors >= 3, "{stats:?}");
        assert!(stats.resyncs >= stats.crc_errors, "{stats:?}");
        assert!(stats.bytes_discarded > 1_000, "{stats:?}");
        let fresh = readings.iter().filter(|r| r.status == status::OK).count();
        assert!(fresh >= 70, "only {fresh} fresh readings: {stats:?}");
        assert!(readings
            .iter()
            .filter(|r| r.status == status::OK)
            .all(|r| r.f1_n == 12.5));
    }

    #[test]
    fn unplug_makes_the_reading_stale_and_replug_reconnects() {
        let dir = tempfile::tempdir().expect("tempdir");
        let link = dir.path().join("joy");
        let faults = FaultPlan {
            disconnect: Some((1.0, 1.0)),
            ..FaultPlan::default()
        };
        let emu = Emu::start(link.clone(), faults, 30.0);
        let mut src = source(&link);
        // 0..1 s up, 1..2 s unplugged, 2..3.6 s up again
        let readings = run_loop(&mut src, 180, HapticCue::default());
        let stats = src.link_stats();
        drop(src);
        let summary = emu.finish();
        let ok_at = |range: std::ops::Range<usize>| {
            readings[range]
                .iter()
                .filter(|r| r.status == status::OK)
                .count()
        };
        assert!(ok_at(10..45) >= 30, "before unplug");
        let during = &readings[60..95];
        assert!(
            during
                .iter()
                .all(|r| r.status & status::STALE != 0 && r.f1_n == 0.0),
            "unplugged readings must be stale with zero force"
        );
        assert!(ok_at(150..180) >= 25, "after replug: {stats:?}");
        assert_eq!(stats.disconnects, 1, "{stats:?}");
        assert_eq!(stats.reconnects, 1, "{stats:?}");
        assert_eq!(stats.handshakes, 2, "{stats:?}");
        assert_eq!(summary.injected.reconnects, 1);
    }

    #[test]
    fn a_device_of_another_protocol_version_is_reported_and_never_fresh() {
        let dir = tempfile::tempdir().expect("tempdir");
        let link = dir.path().join("joy");
        let device = DeviceSpec {
            protocol_version: 2,
            min_protocol_version: 2,
            ..DeviceSpec::default()
        };
        let emu = Emu::start_with(link.clone(), FaultPlan::default(), 30.0, device);
        let mut src = source(&link);
        let readings = run_loop(&mut src, 40, HapticCue::default());
        let stats = src.link_stats();
        drop(src);
        let summary = emu.finish();
        assert!(stats.version_mismatches >= 1, "{stats:?}");
        assert_eq!(stats.handshakes, 0, "{stats:?}");
        assert!(readings[10..]
            .iter()
            .all(|r| r.status & status::DEVICE_FAULT != 0 && r.f1_n == 0.0));
        assert_eq!(
            summary.samples_sent, 0,
            "the device must not stream without a session"
        );
        assert_ne!(
            summary.faults_latched & firmware_proto::message::fault::VERSION_MISMATCH,
            0
        );
    }

    #[test]
    fn a_stalled_device_is_stale_while_connected_and_fresh_again_after() {
        let dir = tempfile::tempdir().expect("tempdir");
        let link = dir.path().join("joy");
        let faults = FaultPlan {
            stall: Some((1.0, 0.6)),
            ..FaultPlan::default()
        };
        let emu = Emu::start(link.clone(), faults, 30.0);
        let mut src = source(&link);
        // 0..1 s streaming, 1..1.6 s silent, then streaming again until 2.4 s
        let readings = run_loop(&mut src, 120, HapticCue::default());
        let stats = src.link_stats();
        drop(src);
        let summary = emu.finish();
        assert!(summary.injected.stalled_frames >= 25, "{summary:?}");
        let stale_connected = readings
            .iter()
            .filter(|r| r.status == status::STALE && r.f1_n == 0.0)
            .count();
        // 0.6 s of silence minus the 100 ms stale timeout: about 25 stale cycles, link still up
        assert!(
            stale_connected >= 15,
            "{stale_connected} stale cycles: {stats:?}"
        );
        assert!(readings[105..].iter().all(|r| r.status == status::OK));
        assert_eq!(stats.disconnects, 0);
        assert!(stats.stale_cycles >= 15);
    }

    #[test]
    fn absent_port_is_stale_and_disconnected() {
        let dir = tempfile::tempdir().expect("tempdir");
        let mut src = source(&dir.path().join("nothing-here"));
        let r = src.read(monotonic_ns());
        assert_ne!(r.status & status::STALE, 0);
        assert_ne!(r.status & status::DISCONNECTED, 0);
        src.send_cue(HapticCue::default(), monotonic_ns());
        assert_eq!(src.link_stats().commands_dropped, 1);
    }
}
