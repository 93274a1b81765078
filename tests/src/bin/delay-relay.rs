//! `delay-relay`: a userspace UDP relay that delays packets, for the two-host tests (this
//! kernel has no `sch_netem`). A client (the vehicle) sends to the relay's listen address; the
//! relay forwards each packet to the upstream address (the station) from a socket of its own per
//! client, and the replies back. Each direction gets a constant delay plus seeded uniform jitter,
//! never reordering (a packet leaves no earlier than the one before it in the same direction).
//! Every packet is logged with the delay applied (CSV, CLOCK_MONOTONIC ns), so tests compare
//! what the bridges measure with what was applied.
//!
//! ```text
//! delay-relay --pair LISTEN=UPSTREAM [--pair ...] [--to-upstream-ms MS] [--to-client-ms MS]
//!             [--jitter-ms MS] [--seed N] [--log FILE]
//! ```
//! Log columns: `dir` (`c2u` client -> upstream, `u2c` back), `pair`, `len`, `arrival_ns`,
//! `release_ns` (scheduled), `sent_ns` (actual), `delay_ns` (= sent - arrival).

use std::collections::{HashMap, VecDeque};
use std::io::Write;
use std::net::{SocketAddr, UdpSocket};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

use anyhow::{bail, Context};

fn mono_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: valid timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Dir {
    ToUpstream,
    ToClient,
}

impl Dir {
    fn label(self) -> &'static str {
        match self {
            Dir::ToUpstream => "c2u",
            Dir::ToClient => "u2c",
        }
    }
}

struct Packet {
    socket: Arc<UdpSocket>,
    dest: Option<SocketAddr>,
    bytes: Vec<u8>,
    pair: usize,
    arrival_ns: u64,
    release_ns: u64,
}

/// One direction: a FIFO of packets with non-decreasing release times.
struct Lane {
    dir: Dir,
    delay_ns: u64,
    jitter_ns: u64,
    state: Mutex<LaneState>,
    wake: Condvar,
}

struct LaneState {
    queue: VecDeque<Packet>,
    last_release_ns: u64,
    rng: u64,
}

impl Lane {
    fn new(dir: Dir, delay_ms: f64, jitter_ms: f64, seed: u64) -> Self {
        Self {
            dir,
            delay_ns: (delay_ms * 1e6) as u64,
            jitter_ns: (jitter_ms * 1e6) as u64,
            state: Mutex::new(LaneState {
                queue: VecDeque::new(),
                last_release_ns: 0,
                rng: seed ^ 0x9E37_79B9_7F4A_7C15,
            }),
            wake: Condvar::new(),
        }
    }

    fn push(&self, socket: Arc<UdpSocket>, dest: Option<SocketAddr>, bytes: Vec<u8>, pair: usize) {
        let arrival_ns = mono_ns();
        let mut st = self.state.lock().expect("lane lock");
        // splitmix64
        st.rng = st.rng.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = st.rng;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        let jitter = if self.jitter_ns == 0 {
            0i64
        } else {
            (z % (2 * self.jitter_ns + 1)) as i64 - self.jitter_ns as i64
        };
        let delay = (self.delay_ns as i64 + jitter).max(0) as u64;
        let release_ns = (arrival_ns + delay).max(st.last_release_ns);
        st.last_release_ns = release_ns;
        st.queue.push_back(Packet {
            socket,
            dest,
            bytes,
            pair,
            arrival_ns,
            release_ns,
        });
        self.wake.notify_one();
    }

    fn run(&self, log: Arc<Mutex<Box<dyn Write + Send>>>) {
        loop {
            let packet = {
                let mut st = self.state.lock().expect("lane lock");
                loop {
                    match st.queue.front() {
                        None => st = self.wake.wait(st).expect("lane wait"),
                        Some(p) => {
                            let now = mono_ns();
                            if p.release_ns <= now {
                                break st.queue.pop_front().expect("front exists");
                            }
                            let wait = Duration::from_nanos(p.release_ns - now);
                            st = self.wake.wait_timeout(st, wait).expect("lane wait").0;
                        }
                    }
                }
            };
            let res = match packet.dest {
                Some(d) => packet.socket.send_to(&packet.bytes, d),
                None => packet.socket.send(&packet.bytes),
            };
            let sent_ns = mono_ns();
            if res.is_ok() {
                let mut w = log.lock().expect("log lock");
                let _ = writeln!(
                    w,
                    "{},{},{},{},{},{},{}",
                    self.dir.label(),
                    packet.pair,
                    packet.bytes.len(),
                    packet.arrival_ns,
                    packet.release_ns,
                    sent_ns,
                    sent_ns - packet.arrival_ns
                );
                let _ = w.flush();
            }
        }
    }
}

struct Options {
    pairs: Vec<(SocketAddr, SocketAddr)>,
    to_upstream_ms: f64,
    to_client_ms: f64,
    jitter_ms: f64,
    seed: u64,
    log: Option<String>,
}

fn parse() -> anyhow::Result<Options> {
    let mut o = Options {
        pairs: Vec::new(),
        to_upstream_ms: 0.0,
        to_client_ms: 0.0,
        jitter_ms: 0.0,
        seed: 1,
        log: None,
    };
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().with_context(|| format!("{a} needs a value"));
        match a.as_str() {
            "--pair" => {
                let v = value()?;
                let (l, u) = v.split_once('=').context("--pair LISTEN=UPSTREAM")?;
                o.pairs.push((l.parse()?, u.parse()?));
            }
            "--to-upstream-ms" => o.to_upstream_ms = value()?.parse()?,
            "--to-client-ms" => o.to_client_ms = value()?.parse()?,
            "--jitter-ms" => o.jitter_ms = value()?.parse()?,
            "--seed" => o.seed = value()?.parse()?,
            "--log" => o.log = Some(value()?),
            other => bail!("unknown option {other}"),
        }
    }
    if o.pairs.is_empty() {
        bail!("give at least one --pair LISTEN=UPSTREAM");
    }
    for v in [o.to_upstream_ms, o.to_client_ms, o.jitter_ms] {
        if !v.is_finite() || v < 0.0 {
            bail!("delays must be finite and >= 0, got {v}");
        }
    }
    Ok(o)
}

fn main() -> anyhow::Result<()> {
    let o = parse()?;
    let log: Box<dyn Write + Send> = match &o.log {
        Some(p) => Box::new(std::fs::File::create(p).with_context(|| format!("creating {p}"))?),
        None => Box::new(std::io::sink()),
    };
    let log = Arc::new(Mutex::new(log));
    writeln!(
        log.lock().expect("log lock"),
        "dir,pair,len,arrival_ns,release_ns,sent_ns,delay_ns"
    )?;
    let up = Arc::new(Lane::new(
        Dir::ToUpstream,
        o.to_upstream_ms,
        o.jitter_ms,
        o.seed,
    ));
    let down = Arc::new(Lane::new(
        Dir::ToClient,
        o.to_client_ms,
        o.jitter_ms,
        o.seed.wrapping_mul(31).wrapping_add(7),
    ));
    for lane in [up.clone(), down.clone()] {
        let log = log.clone();
        std::thread::spawn(move || lane.run(log));
    }
    let mut handles = Vec::new();
    for (pair, (listen, upstream)) in o.pairs.iter().copied().enumerate() {
        let listener =
            Arc::new(UdpSocket::bind(listen).with_context(|| format!("binding {listen}"))?);
        let (up, down) = (up.clone(), down.clone());
        handles.push(std::thread::spawn(move || {
            let mut clients: HashMap<SocketAddr, Arc<UdpSocket>> = HashMap::new();
            let mut buf = vec![0u8; 65_536];
            loop {
                let Ok((n, from)) = listener.recv_from(&mut buf) else {
                    continue;
                };
                let sock = match clients.get(&from) {
                    Some(s) => s.clone(),
                    None => {
                        let bind: SocketAddr = if upstream.is_ipv4() {
                            "0.0.0.0:0".parse().expect("valid")
                        } else {
                            "[::]:0".parse().expect("valid")
                        };
                        let Ok(s) = UdpSocket::bind(bind) else {
                            continue;
                        };
                        if s.connect(upstream).is_err() {
                            continue;
                        }
                        let s = Arc::new(s);
                        clients.insert(from, s.clone());
                        let (back, listener, down) = (s.clone(), listener.clone(), down.clone());
                        std::thread::spawn(move || {
                            let mut buf = vec![0u8; 65_536];
                            loop {
                                match back.recv(&mut buf) {
                                    Ok(n) => down.push(
                                        listener.clone(),
                                        Some(from),
                                        buf[..n].to_vec(),
                                        pair,
                                    ),
                                    // ICMP port unreachable while the upstream is down: keep going
                                    Err(_) => std::thread::sleep(Duration::from_millis(1)),
                                }
                            }
                        });
                        s
                    }
                };
                up.push(sock, None, buf[..n].to_vec(), pair);
            }
        }));
    }
    eprintln!("delay-relay: {} pair(s) up", o.pairs.len());
    for h in handles {
        let _ = h.join();
    }
    Ok(())
}
