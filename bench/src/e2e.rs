//! The `e2e` bench group: end-to-end latencies of the running system with zero injected delay
//! (so none has to be subtracted).
//!
//! - **Force step -> cue** ([`force_to_cue`]): real processes `slave`, `joystick-emu` (on a
//!   pty, replaying a force square wave: 0 N / [`STEP_FORCE_N`] on axis 1, an edge every
//!   [`EDGE_PERIOD_S`]) and `master --joystick serial:LINK`. The chain is: emulator sample ->
//!   master loop -> OperatorCommand -> slave control tick (speed follows the new reference
//!   within a_max) -> VehicleState -> master loop -> cue P_r = k_P v -> PositionCommand at the
//!   emulator. The emulator's command log shows when the cue starts moving in the new direction
//!   (by more than [`CUE_EPSILON`]); latency = that time - the edge time, both on the emulator's
//!   clock.
//! - **Intention change -> adopted splice** ([`crate::splice_e2e`]): the wired session
//!   (`slave --session`), timed from the slave's recording; and over real-process sessions of
//!   cases 2 and 3 the think time per job kind and the master's and slave's loop lateness
//!   while the think runs ([`crate::splice_e2e::measure_sessions`]).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use crate::cli::Settings;
use crate::procs::{find_bin, scratch_dir, spawn_emulator, spawn_master, ChildGuard};
use crate::project_link::unique_prefix;
use crate::stats::{Recorder, Summary};
use crate::table::{Outcome, Row};

const GROUP: &str = "e2e";

/// Axis-1 force of the high half of the square wave, N.
pub const STEP_FORCE_N: f64 = 15.0;
/// Time between force edges, s.
pub const EDGE_PERIOD_S: f64 = 0.5;
/// First edge, s after the emulator starts (time for master and slave to connect).
pub const FIRST_EDGE_S: f64 = 2.0;
/// Cue change that counts as the response (normalised position units; the first 20 ms slave
/// tick at a_max = 2 m/s^2 moves the cue by about 0.013).
pub const CUE_EPSILON: f64 = 0.002;
/// An edge without a response within this time counts as missed, s.
pub const RESPONSE_WINDOW_S: f64 = EDGE_PERIOD_S;

/// A force edge of the square wave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Edge {
    /// Emulator time of the edge, s.
    pub t_s: f64,
    /// True for 0 -> high, false for high -> 0.
    pub rising: bool,
}

/// The edges of a square wave lasting `duration_s`, leaving one period at the end.
pub fn edges(duration_s: f64) -> Vec<Edge> {
    let mut out = Vec::new();
    let mut t = FIRST_EDGE_S;
    let mut rising = true;
    while t + EDGE_PERIOD_S <= duration_s {
        out.push(Edge { t_s: t, rising });
        t += EDGE_PERIOD_S;
        rising = !rising;
    }
    out
}

/// The emulator's force CSV (`t,f1,f2`, linear interpolation) for `edges`: 1 ms ramps.
pub fn square_wave_csv(edges: &[Edge]) -> String {
    let mut s = String::from("t,f1,f2\n0,0,0\n");
    for e in edges {
        let (before, after) = if e.rising {
            (0.0, STEP_FORCE_N)
        } else {
            (STEP_FORCE_N, 0.0)
        };
        s.push_str(&format!(
            "{:.4},{before},0\n{:.4},{after},0\n",
            e.t_s - 0.001,
            e.t_s
        ));
    }
    s
}

/// Latencies of the cue response to each edge from the emulator's command log
/// (`t_us,seq,p1,...`). Returns (latencies in ns, edges without response).
pub fn cue_latencies(log: &str, edges: &[Edge]) -> Result<(Vec<u64>, usize), String> {
    let mut lines = log.lines();
    let header = lines.next().ok_or("empty command log")?;
    let cols: Vec<&str> = header.trim().split(',').collect();
    let ti = cols
        .iter()
        .position(|c| *c == "t_us")
        .ok_or_else(|| format!("command log header {header:?} lacks t_us"))?;
    let pi = cols
        .iter()
        .position(|c| *c == "p1")
        .ok_or_else(|| format!("command log header {header:?} lacks p1"))?;
    let mut rows: Vec<(f64, f64)> = Vec::new();
    for (i, line) in lines.enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        let parse = |k: usize| f.get(k).and_then(|s| s.trim().parse::<f64>().ok());
        match (parse(ti), parse(pi)) {
            (Some(t), Some(p)) => rows.push((t * 1e-6, p)),
            _ => return Err(format!("command log line {}: cannot parse {line:?}", i + 2)),
        }
    }
    let mut lat = Vec::new();
    let mut missed = 0;
    for e in edges {
        let p_edge = rows
            .iter()
            .take_while(|(t, _)| *t <= e.t_s)
            .last()
            .map(|r| r.1)
            .unwrap_or(0.0);
        let hit = rows.iter().find(|(t, p)| {
            *t > e.t_s
                && *t <= e.t_s + RESPONSE_WINDOW_S
                && if e.rising {
                    *p > p_edge + CUE_EPSILON
                } else {
                    *p < p_edge - CUE_EPSILON
                }
        });
        match hit {
            Some((t, _)) => lat.push(((t - e.t_s) * 1e9) as u64),
            None => missed += 1,
        }
    }
    Ok((lat, missed))
}

/// Whether `slave --help` mentions `option` (e.g. the run mode's `--iox-prefix`, the wired
/// session's `--session`).
fn slave_has(slave: &Path, option: &str) -> bool {
    Command::new(slave)
        .arg("--help")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).contains(option))
        .unwrap_or(false)
}

/// Runs the three processes for `duration_s` and returns the cue-latency distribution, the
/// number of edges and the number missed.
pub fn force_to_cue(
    bins: (&Path, &Path, &Path),
    duration_s: f64,
) -> Result<(Option<Summary>, usize, usize), String> {
    let (slave, emu, master) = bins;
    let dir = scratch_dir("e2e").map_err(|e| format!("scratch dir: {e}"))?;
    let result = (|| {
        let es = edges(duration_s);
        let csv = dir.join("force.csv");
        std::fs::write(&csv, square_wave_csv(&es))
            .map_err(|e| format!("{}: {e}", csv.display()))?;
        let link = dir.join("joystick");
        let log = dir.join("commands.csv");
        let prefix = unique_prefix("e2e");
        let scenario = dir.join("paper.toml");
        std::fs::write(&scenario, shared::scenario::PAPER_SCENARIO_TOML)
            .map_err(|e| format!("{}: {e}", scenario.display()))?;
        let quiet = |c: &mut Command| {
            c.stdout(Stdio::null()).stderr(Stdio::null());
        };
        let mut c = Command::new(slave);
        c.arg("--duration-s")
            .arg(format!("{}", duration_s + 2.0))
            .args([
                "--delay-ms",
                "0",
                "--iox-prefix",
                &prefix,
                "--case",
                "1",
                "--scenario",
            ])
            .arg(&scenario);
        quiet(&mut c);
        let slave_child = ChildGuard::spawn(c).map_err(|e| e.to_string())?;
        let emu_child = spawn_emulator(emu, &link, &csv, Some(&log), duration_s)?;
        let master_child = spawn_master(master, &link, &prefix, duration_s)?;
        let limit = Duration::from_secs_f64(duration_s + 20.0);
        emu_child.wait_timeout(limit).map_err(|e| e.to_string())?;
        drop(master_child);
        drop(slave_child);
        let text = std::fs::read_to_string(&log).map_err(|e| format!("{}: {e}", log.display()))?;
        let (lat, missed) = cue_latencies(&text, &es)?;
        let mut rec = Recorder::new();
        for v in lat {
            rec.record_ns(v);
        }
        Ok((rec.summary(), es.len(), missed))
    })();
    let _ = std::fs::remove_dir_all(&dir);
    result
}

fn bins(dir: &Path) -> Result<(PathBuf, PathBuf, PathBuf), &'static str> {
    let slave = find_bin(dir, "slave").ok_or("slave binary")?;
    let emu = find_bin(dir, "joystick-emu").ok_or("joystick-emu binary")?;
    let master = find_bin(dir, "master").ok_or("master binary")?;
    if !slave_has(&slave, "--iox-prefix") {
        return Err("slave run mode");
    }
    Ok((slave, emu, master))
}

/// Runs the group and returns its rows.
pub fn run(settings: &Settings, progress: &mut dyn FnMut(&str)) -> Vec<Row> {
    let id = "e2e.force_to_cue";
    let name = "force step at joystick-emu -> master -> slave -> vehicle -> cue at emulator";
    let row = match bins(&settings.bin_dir) {
        Err(what) => Row::not_built(id, GROUP, name, what),
        Ok((slave, emu, master)) => {
            progress(id);
            match force_to_cue((&slave, &emu, &master), settings.e2e_duration_s) {
                Ok((Some(s), n, missed)) => Row::measured(id, GROUP, name, s).note(format!(
                    "{n} force edges ({STEP_FORCE_N} N square wave), {missed} without response; \
                     0 ms injected delay; pty + iceoryx2; 50 Hz emulator, master and slave"
                )),
                Ok((None, n, _)) => Row::with_outcome(
                    id,
                    GROUP,
                    name,
                    Outcome::Failed(format!("no cue response to any of {n} edges")),
                ),
                Err(e) => Row::with_outcome(id, GROUP, name, Outcome::Failed(e)),
            }
        }
    };
    let splice_name = "intention change -> adopted spliced trajectory";
    let splice_rows = match bins(&settings.bin_dir) {
        Err(what) => vec![Row::not_built(
            crate::splice_e2e::ROW_ID,
            GROUP,
            splice_name,
            what,
        )],
        Ok((slave, _, _)) if !slave_has(&slave, "--session") => vec![Row::not_built(
            crate::splice_e2e::ROW_ID,
            GROUP,
            splice_name,
            "slave --session",
        )],
        Ok((slave, emu, master)) => {
            let runs = settings.splice_runs;
            let m = crate::splice_e2e::measure((&slave, &emu, &master), runs, progress);
            let mut rows = crate::splice_e2e::rows(&m, runs);
            let sessions = crate::splice_e2e::measure_sessions(
                (&slave, &emu, &master),
                settings.think_sessions,
                progress,
            );
            rows.extend(crate::splice_e2e::session_rows(&sessions));
            rows
        }
    };
    let mut rows = vec![row];
    rows.extend(splice_rows);
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn square_wave_alternates_and_leaves_a_period_at_the_end() {
        let es = edges(4.0);
        assert_eq!(es.len(), 4);
        assert!(es[0].rising && !es[1].rising && es[2].rising && !es[3].rising);
        assert!((es[3].t_s - 3.5).abs() < 1e-12);
        let csv = square_wave_csv(&es);
        assert!(
            csv.starts_with("t,f1,f2\n0,0,0\n1.9990,0,0\n2.0000,15,0\n"),
            "{csv}"
        );
        assert!(edges(1.0).is_empty());
    }

    #[test]
    fn latencies_follow_the_cue_direction() {
        let es = [
            Edge {
                t_s: 1.0,
                rising: true,
            },
            Edge {
                t_s: 2.0,
                rising: false,
            },
            Edge {
                t_s: 3.0,
                rising: true,
            },
        ];
        // rising response 60 ms after the edge; the cue keeps rising 40 ms after the falling
        // edge, then falls at +80 ms; no response to the last edge
        let log = "t_us,seq,p1,p2\n900000,1,0,0\n1040000,2,0.001,0\n1060000,3,0.02,0\n\
                   2000000,4,0.30,0\n2040000,5,0.31,0\n2080000,6,0.29,0\n3000000,7,0.0,0\n";
        let (lat, missed) = cue_latencies(log, &es).expect("parses");
        assert_eq!(lat, vec![60_000_000, 80_000_000]);
        assert_eq!(missed, 1);
    }

    #[test]
    fn malformed_logs_are_errors() {
        assert!(cue_latencies("", &[]).is_err());
        assert!(cue_latencies("t_us,seq\n", &[]).is_err());
        let e = cue_latencies("t_us,p1\n1,x\n", &[]).expect_err("bad row");
        assert!(e.contains("line 2"), "{e}");
    }
}
