//! `cyclictest` (Debian package rt-tests) as an external reference for the 50 Hz loop rows:
//! locate it, run it with the same period and count, parse its latency histogram.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::stats::{Recorder, Summary};

/// Failures of a cyclictest run.
#[derive(Debug, thiserror::Error)]
pub enum CyclictestError {
    /// `cyclictest` is not on PATH.
    #[error("cyclictest not installed (apt-get install rt-tests)")]
    NotInstalled,
    /// It could not be started.
    #[error("cannot start {path}: {source}")]
    Spawn {
        /// The executable.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// It exited with an error.
    #[error("{path} exited with {status}: {stderr}")]
    Exit {
        /// The executable.
        path: PathBuf,
        /// Exit status text.
        status: String,
        /// Its standard error (trimmed).
        stderr: String,
    },
    /// Its output could not be parsed.
    #[error("cyclictest output line {line}: cannot parse {text:?}")]
    Parse {
        /// 1-based line number in its standard output.
        line: usize,
        /// The offending line.
        text: String,
    },
    /// The histogram was empty.
    #[error("cyclictest printed no histogram samples")]
    Empty,
}

/// Histogram range requested from cyclictest, us; later samples count as overflows.
pub const HISTOGRAM_MAX_US: u64 = 20_000;

/// Finds `cyclictest` in `PATH` (or the usual sbin directories).
pub fn find() -> Option<PathBuf> {
    let mut dirs: Vec<PathBuf> = std::env::var_os("PATH")
        .map(|p| std::env::split_paths(&p).collect())
        .unwrap_or_default();
    dirs.extend(["/usr/bin", "/usr/sbin", "/usr/local/bin"].map(PathBuf::from));
    dirs.into_iter()
        .map(|d| d.join("cyclictest"))
        .find(|p| p.is_file())
}

/// Runs `cyclictest` for `loops` wake-ups every `interval_us`; `realtime` selects SCHED_FIFO 80
/// with mlockall, otherwise SCHED_OTHER. Returns the lateness distribution.
pub fn run(
    exe: &Path,
    interval_us: u64,
    loops: u64,
    realtime: bool,
) -> Result<Summary, CyclictestError> {
    let mut cmd = Command::new(exe);
    cmd.args(["-q", "--default-system", "-t", "1"])
        .arg(format!("-i{interval_us}"))
        .arg(format!("-l{loops}"))
        .arg(format!("-h{HISTOGRAM_MAX_US}"));
    if realtime {
        cmd.args(["-m", "-p", "80"]);
    } else {
        cmd.arg("--policy=other");
    }
    let out = cmd.output().map_err(|source| CyclictestError::Spawn {
        path: exe.to_path_buf(),
        source,
    })?;
    if !out.status.success() {
        return Err(CyclictestError::Exit {
            path: exe.to_path_buf(),
            status: out.status.to_string(),
            stderr: String::from_utf8_lossy(&out.stderr).trim().to_string(),
        });
    }
    parse_histogram(&String::from_utf8_lossy(&out.stdout))
}

/// Parses cyclictest's `-h` output (`BUCKET_US COUNT` lines, then `# ...` summary lines with
/// `# Max Latencies:` and `# Histogram Overflows:`). Overflows are recorded at the larger of
/// the histogram range and the reported maximum.
pub fn parse_histogram(text: &str) -> Result<Summary, CyclictestError> {
    let mut rec = Recorder::new();
    let mut max_us: Option<u64> = None;
    let mut overflows = 0u64;
    for (i, line) in text.lines().enumerate() {
        let t = line.trim();
        if t.is_empty() {
            continue;
        }
        let bad = || CyclictestError::Parse {
            line: i + 1,
            text: line.to_string(),
        };
        if let Some(rest) = t.strip_prefix('#') {
            let rest = rest.trim();
            if let Some(v) = rest.strip_prefix("Max Latencies:") {
                max_us = v.split_whitespace().next().and_then(|s| s.parse().ok());
            } else if let Some(v) = rest.strip_prefix("Histogram Overflows:") {
                overflows = v
                    .split_whitespace()
                    .next()
                    .and_then(|s| s.parse().ok())
                    .ok_or_else(bad)?;
            }
            continue;
        }
        let mut it = t.split_whitespace();
        let (Some(b), Some(c)) = (it.next(), it.next()) else {
            // e.g. "WARN: ..." chatter on stdout
            if t.chars().next().is_some_and(|c| c.is_ascii_digit()) {
                return Err(bad());
            }
            continue;
        };
        let (Ok(bucket_us), Ok(count)) = (b.parse::<u64>(), c.parse::<u64>()) else {
            if t.chars().next().is_some_and(|c| c.is_ascii_digit()) {
                return Err(bad());
            }
            continue;
        };
        if count > 0 {
            rec.record_n_ns(bucket_us * 1_000, count);
        }
    }
    if overflows > 0 {
        let at = max_us.unwrap_or(HISTOGRAM_MAX_US).max(HISTOGRAM_MAX_US);
        rec.record_n_ns(at * 1_000, overflows);
    }
    let mut s = rec.summary().ok_or(CyclictestError::Empty)?;
    if let Some(m) = max_us {
        s.max_ns = s.max_ns.max(m * 1_000);
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    const SAMPLE: &str = "WARN: not setting cpu_dma_latency from cyclictest\n# Histogram\n\
        000028 000002\n000030 000096\n000115 000002\n000116 000000\n# Total: 000000100\n\
        # Min Latencies: 00028\n# Avg Latencies: 00031\n# Max Latencies: 00115\n\
        # Histogram Overflows: 00000\n# Histogram Overflow at cycle number:\n# Thread 0:\n";

    #[test]
    fn parses_the_histogram() {
        let s = parse_histogram(SAMPLE).expect("parses");
        assert_eq!(s.count, 100);
        assert_eq!(s.p50_ns / 1_000, 30);
        assert_eq!(s.p99_ns / 1_000, 115);
        assert_eq!(s.max_ns / 1_000, 115);
    }

    #[test]
    fn overflows_are_counted_at_the_reported_maximum() {
        let text = "000010 000009\n# Max Latencies: 25000\n# Histogram Overflows: 00001\n";
        let s = parse_histogram(text).expect("parses");
        assert_eq!(s.count, 10);
        assert!(s.max_ns >= 24_990_000, "{s:?}");
    }

    #[test]
    fn garbage_and_empty_output_are_errors() {
        let e = parse_histogram("000010 abc\n").expect_err("bad count");
        assert!(matches!(e, CyclictestError::Parse { line: 1, .. }), "{e}");
        assert!(matches!(
            parse_histogram("# Histogram\n"),
            Err(CyclictestError::Empty)
        ));
        let e = parse_histogram("000010 000001\n# Histogram Overflows: x\n").expect_err("bad");
        assert!(e.to_string().contains("line 2"), "{e}");
    }

    #[test]
    fn missing_executable_is_a_spawn_error() {
        let e = run(Path::new("/nonexistent/cyclictest"), 20_000, 1, false).expect_err("absent");
        assert!(e.to_string().contains("/nonexistent/cyclictest"), "{e}");
    }
}
