//! Runs the real `master` binary for a while and reads back its 50 Hz loop timing: the summary
//! JSON (cycles, missed periods, whether SCHED_FIFO was granted) and the per-cycle log
//! (`cycle,lateness_ns,work_ns,missed_before`), from which exact distributions are built.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use crate::procs::{run_to_end, scratch_dir, ProcError};
use crate::project_link::unique_prefix;
use crate::stats::{Recorder, Summary};

/// Failures of a master run.
#[derive(Debug, thiserror::Error)]
pub enum MasterRunError {
    /// The process failed.
    #[error(transparent)]
    Proc(#[from] ProcError),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The cycle log or summary is malformed.
    #[error("{path} line {line}: {what}")]
    Parse {
        /// The file.
        path: String,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        what: String,
    },
}

/// Timing of one master run.
#[derive(Debug, Clone)]
pub struct MasterRun {
    /// Wake-up lateness per cycle.
    pub lateness: Option<Summary>,
    /// Work time per cycle.
    pub work: Option<Summary>,
    /// Cycles run (summary JSON).
    pub cycles: u64,
    /// Missed periods (summary JSON).
    pub missed_periods: u64,
    /// Whether SCHED_FIFO was granted (summary JSON).
    pub realtime_fifo: bool,
}

/// Parses the master's cycle log into (lateness, work) recorders.
pub fn parse_cycle_log(text: &str, path: &str) -> Result<(Recorder, Recorder), MasterRunError> {
    let mut lines = text.lines().enumerate();
    let header = lines.next().map(|(_, l)| l.trim()).unwrap_or("");
    let cols: Vec<&str> = header.split(',').collect();
    let find = |name: &str| {
        cols.iter()
            .position(|c| *c == name)
            .ok_or_else(|| MasterRunError::Parse {
                path: path.to_string(),
                line: 1,
                what: format!("header {header:?} lacks column {name}"),
            })
    };
    let (li, wi) = (find("lateness_ns")?, find("work_ns")?);
    let (mut lat, mut work) = (Recorder::new(), Recorder::new());
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        let get = |k: usize, name: &str| -> Result<u64, MasterRunError> {
            f.get(k)
                .and_then(|s| s.trim().parse().ok())
                .ok_or_else(|| MasterRunError::Parse {
                    path: path.to_string(),
                    line: i + 1,
                    what: format!("{name} is not an integer in {line:?}"),
                })
        };
        lat.record_ns(get(li, "lateness_ns")?);
        work.record_ns(get(wi, "work_ns")?);
    }
    Ok((lat, work))
}

/// Runs `master` for `duration_s` (scripted constant force, its own iceoryx2 prefix, no slave)
/// and returns its loop timing.
pub fn run_master(
    master: &Path,
    duration_s: f64,
    realtime: bool,
) -> Result<MasterRun, MasterRunError> {
    let dir = scratch_dir("master").map_err(|source| MasterRunError::Io {
        path: std::env::temp_dir().display().to_string(),
        source,
    })?;
    let summary_path = dir.join("summary.json");
    let log_path = dir.join("cycles.csv");
    let mut cmd = Command::new(master);
    cmd.arg("--duration-s")
        .arg(format!("{duration_s}"))
        .arg("--summary-json")
        .arg(&summary_path)
        .arg("--cycle-log")
        .arg(&log_path)
        .arg("--iox-prefix")
        .arg(unique_prefix("master"))
        .arg("--joystick")
        .arg("scripted:constant:5,0");
    if realtime {
        cmd.arg("--realtime");
    }
    let res = run_to_end(cmd, Duration::from_secs_f64(duration_s + 30.0));
    let out = res.map_err(MasterRunError::from).and_then(|()| {
        let read = |p: &Path| {
            std::fs::read_to_string(p).map_err(|source| MasterRunError::Io {
                path: p.display().to_string(),
                source,
            })
        };
        let log = read(&log_path)?;
        let (lat, work) = parse_cycle_log(&log, &log_path.display().to_string())?;
        let summary_text = read(&summary_path)?;
        let json: serde_json::Value =
            serde_json::from_str(&summary_text).map_err(|e| MasterRunError::Parse {
                path: summary_path.display().to_string(),
                line: e.line(),
                what: e.to_string(),
            })?;
        Ok(MasterRun {
            lateness: lat.summary(),
            work: work.summary(),
            cycles: json["cycles"].as_u64().unwrap_or(lat.len()),
            missed_periods: json["missed_periods"].as_u64().unwrap_or(0),
            realtime_fifo: json["realtime_fifo"].as_bool().unwrap_or(false),
        })
    });
    let _ = std::fs::remove_dir_all(&dir);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_cycle_log() {
        let text = "cycle,lateness_ns,work_ns,missed_before\n0,1000,500,0\n1,3000,700,0\n";
        let (lat, work) = parse_cycle_log(text, "c.csv").expect("parses");
        assert_eq!(lat.len(), 2);
        assert_eq!(work.summary().expect("work").max_ns, 700);
    }

    #[test]
    fn malformed_cycle_logs_name_file_and_line() {
        let e = parse_cycle_log("cycle,x\n", "c.csv").expect_err("no column");
        assert!(e.to_string().contains("c.csv line 1"), "{e}");
        let e = parse_cycle_log("cycle,lateness_ns,work_ns\n0,12,zz\n", "c.csv").expect_err("bad");
        assert!(e.to_string().contains("c.csv line 2"), "{e}");
    }
}
