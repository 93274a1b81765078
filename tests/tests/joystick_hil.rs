//! Joystick hardware-in-the-loop: the real `joystick-emu` on a pseudo-terminal, the real
//! `master --joystick serial:PATH` and the real `slave`, as separate processes.
//!
//! Evidence used: the emulator's command log (every PositionCommand with its time and the cue
//! `p1 = k_P v`, i.e. the vehicle speed as the slave reported it back through the master), the
//! three summary JSON files, and the serial link statistics of the master.
//!
//! With the default gains (`k_F1 = v_max / full scale = 3 m/s / 20 N = 0.15 (m/s)/N`,
//! `k_P1 = 1 / v_max = 1/3 per m/s`, `shared::force_scale`), 10 N on axis 1 is a
//! `0.15 * 10 = 1.5 m/s` speed reference (cue `1.5 / 3 = 0.5`) and 16 N is `0.15 * 16 = 2.4 m/s`
//! (cue `2.4 / 3 = 0.8`).
//!
//! Needs the binaries: `cargo build --workspace --bins` first.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

fn bin(name: &str) -> PathBuf {
    tests::bin_path(name).unwrap_or_else(|e| panic!("{e:#}"))
}

/// A unique iceoryx2 prefix, its files removed when dropped.
struct Prefix(String);

impl Prefix {
    fn new(test: &str) -> Self {
        Self(tests::unique_prefix(test))
    }
}

impl Drop for Prefix {
    fn drop(&mut self) {
        tests::remove_iox_files(&self.0);
    }
}

impl std::ops::Deref for Prefix {
    type Target = str;
    fn deref(&self) -> &str {
        &self.0
    }
}

fn wait_for_slave(prefix: &str) {
    tests::StateProbe::wait_until_slave_runs(prefix, Duration::from_secs(20))
        .unwrap_or_else(|e| panic!("slave did not start publishing: {e:#}"));
}

/// A child process that is killed if the test fails before waiting for it.
struct Proc {
    name: &'static str,
    child: Option<Child>,
}

impl Proc {
    fn spawn(name: &'static str, cmd: &mut Command) -> Self {
        let child = cmd
            .spawn()
            .unwrap_or_else(|e| panic!("spawning {name}: {e}"));
        Self {
            name,
            child: Some(child),
        }
    }

    fn wait(mut self, timeout: Duration) {
        let mut child = self.child.take().expect("waited once");
        let start = Instant::now();
        loop {
            match child.try_wait() {
                Ok(Some(status)) => {
                    assert!(status.success(), "{} exited with {status}", self.name);
                    return;
                }
                Ok(None) if start.elapsed() < timeout => {
                    std::thread::sleep(Duration::from_millis(50))
                }
                _ => {
                    let _ = child.kill();
                    let _ = child.wait();
                    panic!("{} did not finish within {timeout:?}", self.name);
                }
            }
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

struct Run {
    dir: tempfile::TempDir,
}

impl Run {
    fn new() -> Self {
        Self {
            dir: tempfile::tempdir().expect("tempdir"),
        }
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// Starts the emulator with a stable symlink; returns it once it printed the path.
    fn emulator(&self, duration_s: f64, extra: &[&str]) -> Proc {
        let mut cmd = Command::new(bin("joystick-emu"));
        cmd.arg("--link")
            .arg(self.path("joy"))
            .arg("--duration-s")
            .arg(duration_s.to_string())
            .arg("--summary-json")
            .arg(self.path("emu.json"))
            .arg("--command-log")
            .arg(self.path("cmds.csv"))
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        let mut p = Proc::spawn("joystick-emu", &mut cmd);
        let stdout = p
            .child
            .as_mut()
            .and_then(|c| c.stdout.take())
            .expect("emulator stdout");
        let mut first = String::new();
        BufReader::new(stdout)
            .read_line(&mut first)
            .expect("emulator prints its device path");
        assert_eq!(
            first.trim(),
            self.path("joy").display().to_string(),
            "first stdout line is the device path"
        );
        p
    }

    fn slave(&self, prefix: &str, duration_s: f64) -> Proc {
        Proc::spawn(
            "slave",
            Command::new(bin("slave"))
                .args(["--iox-prefix", prefix, "--duration-s"])
                .arg(duration_s.to_string())
                .arg("--summary-json")
                .arg(self.path("slave.json")),
        )
    }

    fn master(&self, prefix: &str, duration_s: f64) -> Proc {
        Proc::spawn(
            "master",
            Command::new(bin("master"))
                .args(["--iox-prefix", prefix, "--duration-s"])
                .arg(duration_s.to_string())
                .arg("--joystick")
                .arg(format!("serial:{}", self.path("joy").display()))
                .arg("--summary-json")
                .arg(self.path("master.json")),
        )
    }

    fn json(&self, name: &str) -> Value {
        let p = self.path(name);
        let text =
            std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("reading {}: {e}", p.display()));
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("parsing {}: {e}", p.display()))
    }

    /// The command log rows as (t_s, p1, flags).
    fn commands(&self) -> Vec<(f64, f64, u64)> {
        let text = std::fs::read_to_string(self.path("cmds.csv")).expect("command log");
        text.lines()
            .skip(1)
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                (
                    f[0].parse::<f64>().expect("t_us") * 1e-6,
                    f[2].parse::<f64>().expect("p1"),
                    f[4].parse::<u64>().expect("flags"),
                )
            })
            .collect()
    }
}

fn u(v: &Value, path: &[&str]) -> u64 {
    let mut x = v;
    for k in path {
        x = &x[*k];
    }
    x.as_u64()
        .unwrap_or_else(|| panic!("{path:?} missing or not an integer in {v}"))
}

fn f(v: &Value, path: &[&str]) -> f64 {
    let mut x = v;
    for k in path {
        x = &x[*k];
    }
    x.as_f64()
        .unwrap_or_else(|| panic!("{path:?} missing or not a number in {v}"))
}

/// Median cue p1 of the commands received in `[from_s, to_s)` of emulator time.
fn median_p1(rows: &[(f64, f64, u64)], from_s: f64, to_s: f64) -> f64 {
    let mut v: Vec<f64> = rows
        .iter()
        .filter(|r| r.0 >= from_s && r.0 < to_s)
        .map(|r| r.1)
        .collect();
    assert!(
        v.len() >= 10,
        "only {} commands in [{from_s}, {to_s}) s",
        v.len()
    );
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn csv_forces_reach_the_slave_and_the_cue_returns_to_the_emulator() {
    let run = Run::new();
    let csv = run.path("forces.csv");
    std::fs::write(&csv, "t,f1,f2\n0,10,0\n4.0,10,0\n4.02,16,0\n").expect("csv");
    let pre = Prefix::new("hil_csv");
    let emu = run.emulator(9.0, &["--csv", csv.to_str().expect("utf-8 path")]);
    let slave = run.slave(&pre, 8.5);
    wait_for_slave(&pre);
    let master = run.master(&pre, 7.5);
    master.wait(Duration::from_secs(30));
    slave.wait(Duration::from_secs(30));
    emu.wait(Duration::from_secs(30));

    let m = run.json("master.json");
    let link = &m["joystick_link"];
    assert!(u(link, &["frames_ok"]) >= 300, "{link}");
    assert_eq!(u(link, &["crc_errors"]), 0, "{link}");
    assert_eq!(u(link, &["disconnects"]), 0, "{link}");
    // The master uses fresh samples: the median age stays within a few 50 Hz periods. Only the
    // median is bounded: its tail measures the host's scheduling under load, not the link.
    assert!(f(link, &["sample_age_ms", "p50"]) < 60.0, "{link}");
    let rows = run.commands();
    // 10 N -> 0.15 * 10 = 1.5 m/s -> cue 0.5; then 16 N -> 2.4 m/s -> cue 0.8 (the vehicle speed
    // itself, reported by the slave and mapped back by the master)
    let before = median_p1(&rows, 3.0, 4.0);
    let after = median_p1(&rows, 6.0, 7.5);
    assert!((before - 0.5).abs() < 0.06, "cue at 10 N: {before}");
    assert!((after - 0.8).abs() < 0.06, "cue at 16 N: {after}");
    let e = run.json("emu.json");
    assert!(u(&e, &["commands_received"]) >= 300, "{e}");
    assert!(u(&e, &["cue_round_trip_us", "count"]) >= 250, "{e}");
    let s = run.json("slave.json");
    assert!(f(&s, &["distance_m"]) > 5.0, "{s}");
}

#[test]
fn garbage_and_crc_errors_are_counted_while_the_master_keeps_50_hz() {
    let run = Run::new();
    let pre = Prefix::new("hil_garbage");
    let emu = run.emulator(
        8.0,
        &[
            "--profile",
            "constant:10,0",
            "--garbage-bytes-per-s",
            "3000",
            "--corrupt-crc-prob",
            "0.05",
            "--drop-prob",
            "0.02",
            "--seed",
            "11",
        ],
    );
    let slave = run.slave(&pre, 7.0);
    wait_for_slave(&pre);
    let master = run.master(&pre, 6.0);
    master.wait(Duration::from_secs(30));
    slave.wait(Duration::from_secs(30));
    emu.wait(Duration::from_secs(30));

    let m = run.json("master.json");
    let cycles = u(&m, &["cycles"]);
    let missed = u(&m, &["missed_periods"]);
    // 6 s at 50 Hz = 300 periods; the loop's schedule never depends on the serial line
    assert!(
        cycles + missed >= 298 && cycles + missed <= 302,
        "{cycles} + {missed}"
    );
    assert!(missed <= 6, "missed {missed} periods");
    let link = &m["joystick_link"];
    // 5 % of ~300 frames are corrupted (~15); a corrupted frame counts as a CRC error when it
    // arrives whole, but the garbage bytes around it turn some into framing errors instead, so
    // the count depends on timing (4 observed under load): at least one shows it is counted.
    assert!(u(link, &["crc_errors"]) >= 1, "{link}");
    assert!(u(link, &["resyncs"]) >= u(link, &["crc_errors"]), "{link}");
    assert!(u(link, &["bytes_discarded"]) >= 5_000, "{link}");
    assert!(u(link, &["frames_ok"]) >= 200, "{link}");
    // dropped and corrupted frames leave gaps in the device's sequence numbers
    assert!(u(link, &["frames_lost"]) >= 5, "{link}");
    let e = run.json("emu.json");
    assert!(u(&e, &["injected", "garbage_bytes"]) >= 10_000, "{e}");
    // the forces still get through and the vehicle answers: 10 N -> 1.5 m/s, cue ~0.5 at the end
    let rows = run.commands();
    let last = rows.last().expect("commands").0;
    let p1 = median_p1(&rows, last - 1.5, last + 0.1);
    assert!((p1 - 0.5).abs() < 0.08, "cue under garbage: {p1}");
}

#[test]
fn unplugging_the_joystick_stops_the_vehicle_and_replugging_recovers() {
    let run = Run::new();
    let pre = Prefix::new("hil_unplug");
    // 10 N -> 1.5 m/s (cue 0.5); up 0..3.5 s, unplugged 3.5..6.0 s (new pty, symlink re-pointed),
    // up again until 11 s
    let emu = run.emulator(
        11.0,
        &[
            "--profile",
            "constant:10,0",
            "--disconnect-at-s",
            "3.5",
            "--reconnect-after-s",
            "2.5",
        ],
    );
    let slave = run.slave(&pre, 10.5);
    wait_for_slave(&pre);
    let master = run.master(&pre, 10.0);
    // watch the vehicle itself: it drives, stops while the joystick is unplugged, drives again
    let mut probe = tests::StateProbe::new(&pre).expect("state probe");
    let wait = |probe: &mut tests::StateProbe, what: &str, pred: fn(f64) -> bool| {
        probe
            .wait_for(Duration::from_secs(12), |s| pred(s.state.v_mps))
            .unwrap_or_else(|e| panic!("vehicle never {what}: {e:#}"));
    };
    wait(&mut probe, "reached 1.5 m/s", |v| (v - 1.5).abs() < 0.05);
    wait(&mut probe, "stopped", |v| v.abs() < 1e-3);
    wait(&mut probe, "drove again", |v| (v - 1.5).abs() < 0.05);
    master.wait(Duration::from_secs(40));
    slave.wait(Duration::from_secs(40));
    emu.wait(Duration::from_secs(40));

    let m = run.json("master.json");
    let link = &m["joystick_link"];
    assert_eq!(u(link, &["disconnects"]), 1, "{link}");
    assert_eq!(u(link, &["reconnects"]), 1, "{link}");
    assert_eq!(u(link, &["handshakes"]), 2, "{link}");
    // ~2.5 s without a joystick: zero speed reference with the fault flag (rejected forces)
    let rejected = u(&m, &["core", "rejected_forces"]);
    assert!(rejected >= 100, "rejected forces {rejected}");
    let e = run.json("emu.json");
    assert_eq!(u(&e, &["injected", "reconnects"]), 1, "{e}");
    let rows = run.commands();
    let before = median_p1(&rows, 2.5, 3.5);
    assert!((before - 0.5).abs() < 0.06, "cue before unplug: {before}");
    // (the emulator checks its unplug time once per loop pass, at most 50 ms apart)
    let while_unplugged: Vec<_> = rows.iter().filter(|r| r.0 >= 3.55 && r.0 < 6.0).collect();
    assert!(
        while_unplugged.is_empty(),
        "no command can arrive while unplugged: {while_unplugged:?}"
    );
    // the first cue after replug is the vehicle at rest: it stopped while the joystick was gone
    let first_after = rows
        .iter()
        .find(|r| r.0 >= 6.0)
        .expect("commands after replug");
    assert!(
        first_after.1.abs() < 0.05,
        "vehicle still moving at replug: cue {}",
        first_after.1
    );
    // and it drives again
    let recovered = median_p1(&rows, 8.5, 10.0);
    assert!(
        (recovered - 0.5).abs() < 0.06,
        "cue after replug: {recovered}"
    );
}
