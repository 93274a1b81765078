//! The reader thread of the serial source: open (and reopen) the port, handshake, decode,
//! publish. All blocking I/O of the serial link happens here, never in the 50 Hz loop.

use std::io::{ErrorKind, Read, Write};
use std::os::fd::AsRawFd;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use firmware_proto::message::Role;
use firmware_proto::{
    encode_frame, DecoderStats, Frame, FrameDecoder, Header, Hello, Message, MAX_WIRE_FRAME_LEN,
    PROTOCOL_VERSION,
};
use serialport::{DataBits, FlowControl, Parity, StopBits, TTYPort};

use super::slot::SlotWriter;
use super::stats::LinkCounters;
use shared::clock::monotonic_ns;

use super::{SerialSourceConfig, Shared, SlotSample};

/// Software version the host announces in its Hello.
const HOST_SOFTWARE_VERSION: [u8; 3] = [0, 1, 0];

fn open(config: &SerialSourceConfig) -> Result<TTYPort, serialport::Error> {
    serialport::new(config.spec.path.to_string_lossy(), config.spec.baud)
        .data_bits(DataBits::Eight)
        .parity(Parity::None)
        .stop_bits(StopBits::One)
        .flow_control(FlowControl::None)
        .timeout(config.read_timeout)
        .open_native()
}

/// Hands a non-blocking duplicate of the port's descriptor to the loop.
fn hand_over_write_fd(port: &TTYPort, shared: &Shared) {
    // SAFETY: plain fcntl/dup on a descriptor `port` keeps open for the duration of the call.
    let dup = unsafe { libc::fcntl(port.as_raw_fd(), libc::F_DUPFD_CLOEXEC, 0) };
    if dup < 0 {
        return;
    }
    // O_NONBLOCK lives on the open file description, shared with `port`; serialport polls
    // before every read and write, so the reader side is unaffected.
    // SAFETY: as above, on the descriptor we just created.
    unsafe {
        let flags = libc::fcntl(dup, libc::F_GETFL);
        libc::fcntl(dup, libc::F_SETFL, flags | libc::O_NONBLOCK);
    }
    let previous = shared.pending_write_fd.swap(dup, Ordering::AcqRel);
    if previous >= 0 {
        // SAFETY: a pending descriptor the loop never took is still owned by the slot.
        unsafe { libc::close(previous) };
    }
}

fn send(port: &mut TTYPort, shared: &Shared, message: &Message, leading_flush: bool) -> bool {
    let seq = shared.tx_seq.fetch_add(1, Ordering::Relaxed);
    let mut buf = [0u8; MAX_WIRE_FRAME_LEN + 1];
    let start = usize::from(leading_flush);
    let Ok(n) = encode_frame(
        &Header::new(seq, monotonic_ns() / 1000),
        message,
        &mut buf[start..],
    ) else {
        return false;
    };
    port.write_all(&buf[..start + n]).is_ok()
}

fn host_hello() -> Message {
    Message::Hello(Hello {
        role: Role::Host,
        protocol_version: PROTOCOL_VERSION,
        min_protocol_version: PROTOCOL_VERSION,
        software_version: HOST_SOFTWARE_VERSION,
        device_id: 0,
    })
}

fn publish_decoder_stats(counters: &LinkCounters, now: DecoderStats, before: &mut DecoderStats) {
    let add = |c: &std::sync::atomic::AtomicU64, a: u64, b: u64| {
        LinkCounters::add(c, a.wrapping_sub(b));
    };
    add(&counters.frames_ok, now.frames_ok, before.frames_ok);
    add(&counters.crc_errors, now.crc_errors, before.crc_errors);
    add(&counters.resyncs, now.resyncs, before.resyncs);
    add(
        &counters.bytes_discarded,
        now.bytes_discarded,
        before.bytes_discarded,
    );
    add(
        &counters.framing_errors,
        now.framing_errors,
        before.framing_errors,
    );
    add(
        &counters.payload_errors,
        now.payload_errors,
        before.payload_errors,
    );
    add(
        &counters.version_mismatches,
        now.version_mismatches,
        before.version_mismatches,
    );
    *before = now;
}

/// Per-connection handshake and sequence state.
struct Session {
    handshake_done: bool,
    last_hello: Instant,
    last_rx_seq: Option<u32>,
}

fn handle_frame(
    frame: Frame,
    session: &mut Session,
    port: &mut TTYPort,
    shared: &Shared,
    slot: &mut SlotWriter<SlotSample>,
) {
    let counters = &shared.counters;
    if let Some(prev) = session.last_rx_seq {
        // every frame the device sends takes the next seq: a gap of g means g - 1 lost frames
        // (a jump of 1000 or more, or backwards, is a device restart, not a loss)
        let gap = frame.header.seq.wrapping_sub(prev);
        if gap > 1 && gap < 1_000 {
            LinkCounters::add(&counters.frames_lost, u64::from(gap - 1));
        }
    }
    session.last_rx_seq = Some(frame.header.seq);
    match frame.message {
        Message::ForceSample(s) => {
            LinkCounters::add(&counters.samples, 1);
            slot.publish(SlotSample {
                f1_n: s.f1_n,
                f2_n: s.f2_n,
                status: s.status,
                seq: frame.header.seq,
                t_us: frame.header.t_us,
                rx_ns: monotonic_ns().max(1),
            });
        }
        Message::Hello(h) if h.role == Role::Device => {
            let compatible = h.min_protocol_version <= PROTOCOL_VERSION
                && PROTOCOL_VERSION <= h.protocol_version;
            shared.version_ok.store(compatible, Ordering::Relaxed);
            if compatible {
                if !session.handshake_done {
                    LinkCounters::add(&counters.handshakes, 1);
                }
                session.handshake_done = true;
                // an unsolicited device Hello (device reboot): answer, rate-limited to 1 Hz
                if session.last_hello.elapsed() > Duration::from_secs(1) {
                    session.last_hello = Instant::now();
                    send(port, shared, &host_hello(), false);
                }
            } else {
                LinkCounters::add(&counters.version_mismatches, 1);
                tracing::warn!(
                    device_min = h.min_protocol_version,
                    device_max = h.protocol_version,
                    host = PROTOCOL_VERSION,
                    "joystick protocol version mismatch"
                );
            }
        }
        Message::FaultReport(f) => {
            counters
                .device_faults_latched
                .store(u64::from(f.latched), Ordering::Relaxed);
        }
        _ => {}
    }
}

/// The reader thread body; returns when `shared.stop` is set.
pub(super) fn run(
    config: SerialSourceConfig,
    shared: Arc<Shared>,
    mut slot: SlotWriter<SlotSample>,
) {
    let mut decoder = FrameDecoder::new();
    let mut published = DecoderStats::default();
    let mut ever_opened = false;
    let mut reported_absent = false;
    let mut buf = [0u8; 512];
    while !shared.stop.load(Ordering::Relaxed) {
        let mut port = match open(&config) {
            Ok(port) => port,
            Err(e) => {
                if !reported_absent {
                    tracing::warn!(path = %config.spec.path.display(), error = %e, "joystick port not available, retrying");
                    reported_absent = true;
                }
                std::thread::sleep(config.reopen_interval);
                continue;
            }
        };
        if ever_opened {
            LinkCounters::add(&shared.counters.reconnects, 1);
        }
        ever_opened = true;
        reported_absent = false;
        tracing::info!(path = %config.spec.path.display(), "joystick port open");
        decoder.reset();
        // a (re)plugged device is judged by its own Hello
        shared.version_ok.store(true, Ordering::Relaxed);
        hand_over_write_fd(&port, &shared);
        shared.connected.store(true, Ordering::Relaxed);
        let mut session = Session {
            handshake_done: false,
            last_hello: Instant::now(),
            last_rx_seq: None,
        };
        send(&mut port, &shared, &host_hello(), true);
        loop {
            if shared.stop.load(Ordering::Relaxed) {
                break;
            }
            match port.read(&mut buf) {
                Ok(0) => {
                    break;
                }
                Ok(n) => {
                    for &b in &buf[..n] {
                        if let Some(Ok(frame)) = decoder.push(b) {
                            handle_frame(frame, &mut session, &mut port, &shared, &mut slot);
                        }
                    }
                    publish_decoder_stats(&shared.counters, decoder.stats(), &mut published);
                }
                Err(e) if e.kind() == ErrorKind::TimedOut || e.kind() == ErrorKind::Interrupted => {
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => {
                    std::thread::sleep(Duration::from_millis(1));
                }
                Err(e) => {
                    tracing::warn!(path = %config.spec.path.display(), error = %e, "joystick port failed");
                    break;
                }
            }
            if !session.handshake_done && session.last_hello.elapsed() >= config.hello_interval {
                session.last_hello = Instant::now();
                if !send(&mut port, &shared, &host_hello(), false) {
                    break;
                }
            }
        }
        shared.connected.store(false, Ordering::Relaxed);
        if shared.stop.load(Ordering::Relaxed) {
            break;
        }
        LinkCounters::add(&shared.counters.disconnects, 1);
        drop(port);
        std::thread::sleep(config.reopen_interval);
    }
}
