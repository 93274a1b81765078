//! The CasADi/IPOPT reference of the `kernels` rows, solved in the same run as ours.
//!
//! `bench/ipopt/ocp_ref.py` transcribes the planner's minimum-time OCP on its own (RK4 multiple
//! shooting, exact double-circle distances, see its module docs) and solves it with IPOPT. This
//! module gives it a Python: a venv under `target/ipopt-venv`, created once with `python3 -m venv`
//! and `pip install -r bench/ipopt/requirements.txt` (re-installed only when that file changes),
//! then runs the script for a problem and turns its JSON into a baseline row whose distribution is
//! IPOPT's warm solve times (the solver call only; the NLP construction is reported in the note).
//!
//! Nothing here fails the bench: `--no-ipopt`, no `python3`, no network for the one `pip install`,
//! a script error or an IPOPT failure all give an `n/a (...)` row with the reason.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use serde::Deserialize;

use crate::procs::{scratch_dir, ChildGuard};
use crate::stats::{Recorder, Summary};
use crate::table::{Outcome, Row};

/// The reference script.
pub fn script_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("ipopt")
        .join("ocp_ref.py")
}

/// Its pinned requirements.
pub fn requirements_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("ipopt")
        .join("requirements.txt")
}

/// Where the venv lives: `target/ipopt-venv` of the workspace.
pub fn venv_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("target")
        .join("ipopt-venv")
}

/// Copy of the requirements the venv was installed from (a changed file re-installs).
const STAMP: &str = "bench-requirements.txt";
/// Longest venv creation, pip install, or reference run.
const SETUP_TIMEOUT: Duration = Duration::from_secs(900);
const SOLVE_TIMEOUT: Duration = Duration::from_secs(1800);

/// The best solve of one `ocp_ref.py` run (its `"guess": "best"` line).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Reference {
    /// Final time, s.
    pub t_f_s: f64,
    /// IPOPT's return status.
    pub status: String,
    /// IPOPT iterations of the best solve.
    pub iterations: u64,
    /// NLP construction, ms (not part of the solve times).
    pub build_ms: f64,
    /// The initial guess that won.
    pub best_of: String,
    /// Wall time of each warm repetition of the best solve, ms.
    pub repeat_solve_ms: Vec<f64>,
    /// CPU time of the same repetitions, ms.
    pub repeat_solve_cpu_ms: Vec<f64>,
    /// CasADi version.
    pub casadi: String,
}

#[derive(Deserialize)]
struct Line {
    guess: String,
    success: bool,
    status: String,
}

impl Reference {
    /// The warm solve times as a distribution.
    pub fn solve_summary(&self) -> Option<Summary> {
        let mut rec = Recorder::new();
        for ms in &self.repeat_solve_ms {
            rec.record_s(ms / 1e3);
        }
        rec.summary()
    }

    /// Median CPU time of the warm solves, ms.
    pub fn cpu_p50_ms(&self) -> f64 {
        let mut v = self.repeat_solve_cpu_ms.clone();
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    }
}

/// Parses the script's output: the `"guess": "best"` line, or why there is none.
pub fn parse_output(stdout: &str) -> Result<Reference, String> {
    let best = stdout
        .lines()
        .filter(|l| l.trim_start().starts_with('{'))
        .find_map(|l| {
            let head: Line = serde_json::from_str(l).ok()?;
            (head.guess == "best").then_some((head, l))
        });
    let Some((head, line)) = best else {
        return Err("ocp_ref.py printed no best solve".into());
    };
    if !head.success {
        return Err(format!("IPOPT did not solve it: {}", head.status));
    }
    serde_json::from_str(line).map_err(|e| format!("ocp_ref.py output: {e}"))
}

/// A Python with the reference's requirements, or why there is none.
#[derive(Debug, Clone, PartialEq)]
pub enum Python {
    /// The venv's interpreter.
    Ready(PathBuf),
    /// Why the reference cannot run (the `n/a` text of its rows).
    Unavailable(String),
}

/// Finds `python3` on PATH.
pub fn find_python3() -> Option<PathBuf> {
    std::env::var_os("PATH")
        .map(|p| std::env::split_paths(&p).collect::<Vec<_>>())
        .unwrap_or_default()
        .into_iter()
        .map(|d| d.join("python3"))
        .find(|p| p.is_file())
}

/// The venv interpreter, creating the venv and installing the requirements when missing or
/// stale. `enabled = false` (`--no-ipopt`) skips everything.
pub fn prepare(enabled: bool, progress: &mut dyn FnMut(&str)) -> Python {
    if !enabled {
        return Python::Unavailable("IPOPT reference skipped: --no-ipopt".into());
    }
    match try_prepare(progress) {
        Ok(p) => Python::Ready(p),
        Err(e) => Python::Unavailable(e),
    }
}

fn try_prepare(progress: &mut dyn FnMut(&str)) -> Result<PathBuf, String> {
    let venv = venv_dir();
    let python = venv.join("bin").join("python");
    let wanted = std::fs::read_to_string(requirements_path())
        .map_err(|e| format!("cannot read {}: {e}", requirements_path().display()))?;
    let stamp = venv.join(STAMP);
    if python.is_file() && std::fs::read_to_string(&stamp).ok().as_deref() == Some(&wanted) {
        return Ok(python);
    }
    if !python.is_file() {
        let Some(py3) = find_python3() else {
            return Err("python3 not found on PATH".into());
        };
        progress("kernels.ipopt: python3 -m venv target/ipopt-venv");
        let mut cmd = Command::new(&py3);
        cmd.arg("-m").arg("venv").arg(&venv);
        run(cmd, SETUP_TIMEOUT).map_err(|e| format!("python3 -m venv failed: {e}"))?;
    }
    progress("kernels.ipopt: pip install -r bench/ipopt/requirements.txt");
    let mut cmd = Command::new(&python);
    cmd.args(["-m", "pip", "install", "--quiet", "-r"])
        .arg(requirements_path());
    run(cmd, SETUP_TIMEOUT).map_err(|e| format!("pip install failed (no network?): {e}"))?;
    std::fs::write(&stamp, wanted).map_err(|e| format!("writing {}: {e}", stamp.display()))?;
    Ok(python)
}

/// Runs `ocp_ref.py ARGS --repeat REPEAT` (the NLP is built once; the best of its initial
/// guesses is solved `repeat` more times) with one BLAS/OpenMP thread, as our solver runs.
pub fn solve(python: &Python, args: &[&str], repeat: u64) -> Result<Reference, String> {
    let exe = match python {
        Python::Ready(p) => p,
        Python::Unavailable(why) => return Err(why.clone()),
    };
    let mut cmd = Command::new(exe);
    cmd.arg(script_path())
        .arg("--repeat")
        .arg(repeat.max(1).to_string())
        .args(args)
        .env("OMP_NUM_THREADS", "1")
        .env("OPENBLAS_NUM_THREADS", "1");
    parse_output(&run(cmd, SOLVE_TIMEOUT)?)
}

/// Runs `cmd` to completion under `timeout`; its stdout, or the tail of its stderr on failure.
fn run(mut cmd: Command, timeout: Duration) -> Result<String, String> {
    let dir = scratch_dir("ipopt").map_err(|e| format!("scratch dir: {e}"))?;
    let (out_path, err_path) = (dir.join("stdout"), dir.join("stderr"));
    let files =
        std::fs::File::create(&out_path).and_then(|o| Ok((o, std::fs::File::create(&err_path)?)));
    let (out, err) = files.map_err(|e| format!("scratch files: {e}"))?;
    cmd.stdin(Stdio::null()).stdout(out).stderr(err);
    let status = ChildGuard::spawn(cmd)
        .and_then(|c| c.wait_timeout(timeout))
        .map_err(|e| e.to_string());
    let stdout = std::fs::read_to_string(&out_path).unwrap_or_default();
    let stderr = std::fs::read_to_string(&err_path).unwrap_or_default();
    let _ = std::fs::remove_dir_all(&dir);
    let status = status?;
    if status.success() {
        return Ok(stdout);
    }
    let tail: Vec<&str> = stderr.lines().rev().take(3).collect();
    let tail: Vec<&str> = tail.into_iter().rev().collect();
    Err(format!("{status}: {}", tail.join(" | ")))
}

/// The baseline row of one reference solve: IPOPT's warm solve times, or `n/a` with the reason.
pub fn row(id: &str, group: &str, name: &str, r: &Result<Reference, String>) -> Row {
    match r {
        Ok(rf) => match rf.solve_summary() {
            Some(s) => Row::measured(id, group, name, s)
                .as_baseline()
                .note(format!(
                "bench/ipopt/ocp_ref.py, CasADi {} / IPOPT (MUMPS, exact Hessian): solver call \
                 only, warm repeats of the best of 3 guesses ({}); t_f {:.4} s, {} iterations, \
                 {}; CPU p50 {:.1} ms; NLP construction {:.0} ms (not timed)",
                rf.casadi,
                rf.best_of,
                rf.t_f_s,
                rf.iterations,
                rf.status,
                rf.cpu_p50_ms(),
                rf.build_ms
            )),
            None => Row::with_outcome(
                id,
                group,
                name,
                Outcome::Unavailable("IPOPT reference printed no solve times".into()),
            ),
        },
        Err(why) => Row::with_outcome(id, group, name, Outcome::Unavailable(why.clone())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const BEST: &str = r#"{"guess": "best", "success": true, "status": "Solve_Succeeded", "t_f_s": 4.3375, "iterations": 16, "build_ms": 120.5, "best_of": "path", "repeat_solve_ms": [30.0, 32.0, 31.0], "repeat_solve_cpu_ms": [29.0, 30.0, 31.0], "casadi": "3.7.2", "solve_ms": 35.0}"#;

    #[test]
    fn parses_the_best_line_among_others() {
        let out = format!(
            "some banner\n{{\"guess\": \"line\", \"success\": true, \"status\": \"x\"}}\n{BEST}\n"
        );
        let r = parse_output(&out).expect("parses");
        assert_eq!((r.t_f_s, r.iterations), (4.3375, 16));
        assert_eq!(r.best_of, "path");
        let s = r.solve_summary().expect("times");
        assert_eq!(s.count, 3);
        assert!((s.p50_ns as f64 - 31e6).abs() < 0.01 * 31e6, "{s:?}");
        assert_eq!(r.cpu_p50_ms(), 30.0);
    }

    #[test]
    fn failures_and_missing_output_are_reasons_not_panics() {
        assert!(parse_output("").unwrap_err().contains("no best solve"));
        let failed = r#"{"guess": "best", "success": false, "status": "no guess solved"}"#;
        assert!(parse_output(failed)
            .unwrap_err()
            .contains("no guess solved"));
        assert!(parse_output(r#"{"guess": "best", "success": true, "status": "ok"}"#).is_err());
    }

    #[test]
    fn rows_are_baselines_or_na_with_the_reason() {
        let ok = parse_output(BEST);
        let row = row("kernels.ipopt.x", "kernels", "IPOPT x", &ok);
        assert_eq!(row.baseline, crate::table::Baseline::IsBaseline);
        assert!(row.note.contains("t_f 4.3375 s"), "{}", row.note);
        let na = row_from_err("python3 not found on PATH");
        assert_eq!(
            na.outcome,
            Outcome::Unavailable("python3 not found on PATH".into())
        );
        let text = crate::table::render_text(&[na]);
        assert!(text.contains("n/a (python3 not found on PATH)"), "{text}");
    }

    fn row_from_err(why: &str) -> Row {
        row(
            "kernels.ipopt.x",
            "kernels",
            "IPOPT x",
            &Err(why.to_string()),
        )
    }

    #[test]
    fn no_ipopt_skips_setup() {
        let mut seen = Vec::new();
        let p = prepare(false, &mut |s| seen.push(s.to_string()));
        assert!(matches!(p, Python::Unavailable(ref w) if w.contains("--no-ipopt")));
        assert!(seen.is_empty());
        assert!(solve(&p, &["connector"], 1)
            .unwrap_err()
            .contains("--no-ipopt"));
    }
}
