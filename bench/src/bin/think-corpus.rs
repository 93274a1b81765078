//! `think-corpus`: records the think jobs sessions really submit (lockstep `--sim` runs in this
//! process, real-process sessions with `slave --think-corpus`), writes the merged corpus
//! (`ThinkJobRecord` v1, zstd JSON lines), lists every job of every session (kind, think time,
//! budget, adopted or why not), and replays a corpus with wall and CPU time per job.
//!
//! ```sh
//! cargo build --workspace --release --bins
//! ./target/release/think-corpus record            # regenerates bench/corpus/think-jobs-v1.jsonl.zst
//! ./target/release/think-corpus replay --kind splice
//! ```

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{bail, Context};
use bench::splice_e2e::{analyse, run_session_spec, SessionSpec};
use bench::think_corpus::{self, percentile, process_session_s, replay_timed, PhaseSums};
use clap::{Parser, Subcommand};
use shared::record::Record;
use splice::corpus::{self, JobKind, Replayed, ThinkJobRecord};

/// Record, list and replay the think-job corpus.
#[derive(Debug, Parser)]
#[command(name = "think-corpus", version)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Run sessions (every case x seed x delay x mode), print their jobs, write the corpus.
    Record {
        /// Output corpus (`.zst`: compressed).
        #[arg(long, default_value = think_corpus::DEFAULT_CORPUS)]
        out: PathBuf,
        /// Paper cases.
        #[arg(long, value_delimiter = ',', default_value = "1,2,3")]
        cases: Vec<u32>,
        /// Seeds.
        #[arg(long, value_delimiter = ',', default_value = "1,2")]
        seeds: Vec<u64>,
        /// One-way delays, each way, ms.
        #[arg(long, value_delimiter = ',', default_value = "0,100,300")]
        delays_ms: Vec<f64>,
        /// Modes: `sim` (lockstep) and/or `process` (real processes).
        #[arg(long, value_delimiter = ',', default_value = "sim,process")]
        modes: Vec<String>,
        /// Where `slave`, `master`, `joystick-emu` are (default: next to this binary).
        #[arg(long)]
        bin_dir: Option<PathBuf>,
        /// Also write the per-session job list as JSON.
        #[arg(long)]
        jobs_json: Option<PathBuf>,
    },
    /// Replay a corpus: wall and process CPU time per job on a 2-thread pool.
    Replay {
        /// The corpus.
        #[arg(long, default_value = think_corpus::DEFAULT_CORPUS)]
        corpus: PathBuf,
        /// Only this kind (`initial`, `splice`, `restart`).
        #[arg(long)]
        kind: Option<String>,
        /// Only jobs seen in this case.
        #[arg(long)]
        case: Option<u32>,
        /// Repetitions per job.
        #[arg(long, default_value_t = 1)]
        reps: usize,
        /// Print one line per job.
        #[arg(long)]
        verbose: bool,
    },
}

fn main() -> std::process::ExitCode {
    match run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("think-corpus: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    match cli.cmd {
        Cmd::Record {
            out,
            cases,
            seeds,
            delays_ms,
            modes,
            bin_dir,
            jobs_json,
        } => record(&out, &cases, &seeds, &delays_ms, &modes, bin_dir, jobs_json),
        Cmd::Replay {
            corpus,
            kind,
            case,
            reps,
            verbose,
        } => replay_cmd(&corpus, kind.as_deref(), case, reps, verbose),
    }
}

/// One job of one session, as the session saw it.
#[derive(Debug, Clone, serde::Serialize)]
struct JobLine {
    session: String,
    job: u64,
    kind: &'static str,
    think_ms: Option<f64>,
    budget_ms: Option<f64>,
    t_think_s: f64,
    adopted: bool,
    why_not: String,
}

/// The job list of a session: corpus records (kind, live think time, budget) joined with the
/// recording's think results (adopted, message) by job version.
fn job_lines(
    session: &str,
    records: &[ThinkJobRecord],
    recording: &[(u64, Record)],
) -> Vec<JobLine> {
    let mut results: BTreeMap<u64, (bool, String, f64)> = BTreeMap::new();
    for (_, r) in recording {
        if let Record::ThinkResult(res) = r {
            results.insert(
                u64::from(res.job_id),
                (res.adopted, res.message.clone(), res.think_ms),
            );
        }
    }
    records
        .iter()
        .map(|r| {
            let o = &r.occurrences[0];
            let res = results.get(&o.job_version);
            JobLine {
                session: session.to_string(),
                job: o.job_version,
                kind: r.kind().name(),
                think_ms: o.live.as_ref().map(|l| l.think_ms).or(res.map(|x| x.2)),
                budget_ms: o.budget_s.map(|b| b * 1e3),
                t_think_s: r.input.sampling.t_think_s,
                adopted: res.is_some_and(|x| x.0),
                why_not: match res {
                    None => "no result before the session ended".into(),
                    Some((true, _, _)) => String::new(),
                    Some((false, m, _)) if m.is_empty() => "not adopted".into(),
                    Some((false, m, _)) => m.clone(),
                },
            }
        })
        .collect()
}

fn print_jobs(lines: &[JobLine]) {
    for l in lines {
        let ms = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.0}"));
        println!(
            "  job {:>2} {:<8} think {:>6} ms  budget {:>6} ms  t_think {:.2} s  {}",
            l.job,
            l.kind,
            ms(l.think_ms),
            ms(l.budget_ms),
            l.t_think_s,
            if l.adopted {
                "adopted".to_string()
            } else {
                format!("not adopted: {}", l.why_not)
            }
        );
    }
}

#[allow(clippy::too_many_arguments)]
fn record(
    out: &std::path::Path,
    cases: &[u32],
    seeds: &[u64],
    delays_ms: &[f64],
    modes: &[String],
    bin_dir: Option<PathBuf>,
    jobs_json: Option<PathBuf>,
) -> anyhow::Result<()> {
    for m in modes {
        if m != "sim" && m != "process" {
            bail!("--modes: unknown mode {m:?} (sim, process)");
        }
    }
    let bin_dir = match bin_dir {
        Some(d) => d,
        None => std::env::current_exe()?
            .parent()
            .context("think-corpus has no directory")?
            .to_path_buf(),
    };
    let bin = |name: &str| -> anyhow::Result<PathBuf> {
        bench::procs::find_bin(&bin_dir, name).with_context(|| {
            format!(
                "{name} not found in {} (cargo build --workspace --release --bins)",
                bin_dir.display()
            )
        })
    };
    let mut all: Vec<ThinkJobRecord> = Vec::new();
    let mut lines: Vec<JobLine> = Vec::new();
    let mut latencies_ms: Vec<f64> = Vec::new();
    for mode in modes {
        for &case in cases {
            for &seed in seeds {
                for &delay in delays_ms {
                    let label = format!("{mode} case {case} seed {seed} delay {delay} ms");
                    eprintln!("think-corpus: {label}");
                    let (records, recording) = if mode == "sim" {
                        think_corpus::record_sim(case, seed, delay).map_err(anyhow::Error::msg)?
                    } else {
                        let (slave, emu, master) =
                            (bin("slave")?, bin("joystick-emu")?, bin("master")?);
                        let run = run_session_spec(
                            (&slave, &emu, &master),
                            &SessionSpec {
                                case,
                                seed,
                                delay_ms: delay,
                                duration_s: process_session_s(case),
                                think_corpus: true,
                            },
                        )
                        .map_err(anyhow::Error::msg)
                        .with_context(|| label.clone())?;
                        let lat = analyse(&run.records);
                        latencies_ms.extend(lat.from_decode_ns.iter().map(|&n| n as f64 / 1e6));
                        (run.corpus, run.records)
                    };
                    println!("{label}: {} jobs", records.len());
                    let session_lines = job_lines(&label, &records, &recording);
                    print_jobs(&session_lines);
                    lines.extend(session_lines);
                    all.extend(records);
                }
            }
        }
    }
    let merged = corpus::merge(all);
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    corpus::write_corpus(out, &merged)?;
    let size = std::fs::metadata(out).map(|m| m.len()).unwrap_or(0);
    let mut per_kind: BTreeMap<&str, (usize, usize)> = BTreeMap::new();
    for r in &merged {
        let e = per_kind.entry(r.kind().name()).or_default();
        e.0 += 1;
        e.1 += r.occurrences.len();
    }
    println!(
        "wrote {} ({} bytes): {} distinct jobs; {}",
        out.display(),
        size,
        merged.len(),
        per_kind
            .iter()
            .map(|(k, (d, o))| format!("{k} {d} distinct / {o} seen"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let process: Vec<&JobLine> = lines
        .iter()
        .filter(|l| l.session.starts_with("process"))
        .collect();
    let splices: Vec<&&JobLine> = process.iter().filter(|l| l.kind == "splice").collect();
    let overran = splices
        .iter()
        .filter(|l| l.why_not.contains("overran"))
        .count();
    latencies_ms.sort_by(f64::total_cmp);
    println!(
        "process mode: {} splice jobs, {} adopted, {} dropped for overrunning; intention change -> \
         adopted splice p50 {:.0} ms, max {:.0} ms over {} adoptions",
        splices.len(),
        splices.iter().filter(|l| l.adopted).count(),
        overran,
        percentile(&latencies_ms, 0.5),
        latencies_ms.last().copied().unwrap_or(f64::NAN),
        latencies_ms.len()
    );
    if let Some(p) = jobs_json {
        std::fs::write(&p, serde_json::to_string_pretty(&lines)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}

fn replay_cmd(
    path: &std::path::Path,
    kind: Option<&str>,
    case: Option<u32>,
    reps: usize,
    verbose: bool,
) -> anyhow::Result<()> {
    let records = corpus::read_corpus(path)?;
    let kind = match kind {
        None => None,
        Some(k) => Some(
            JobKind::ALL
                .into_iter()
                .find(|x| x.name() == k)
                .with_context(|| format!("--kind {k:?}: initial, splice or restart"))?,
        ),
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(think_corpus::REPLAY_THREADS)
        .build()?;
    let mut by_kind: BTreeMap<JobKind, (Vec<f64>, Vec<f64>, PhaseSums, usize)> = BTreeMap::new();
    for (k, r) in records.iter().enumerate() {
        if kind.is_some_and(|x| x != r.kind()) {
            continue;
        }
        if case.is_some_and(|c| !r.occurrences.iter().any(|o| o.source.case == c)) {
            continue;
        }
        let planner = session::think_port::SessionPlanner::new(r.input.vehicle);
        let out = replay_timed(&planner, &pool, &r.input, reps);
        let e = by_kind.entry(r.kind()).or_default();
        e.0.extend(out.wall_ns.iter().map(|&n| n as f64 / 1e6));
        e.1.extend(out.cpu_ns.iter().map(|&n| n as f64 / 1e6));
        let live = r.occurrences.iter().find_map(|o| o.live.clone());
        let mut detail = String::new();
        match &out.result {
            Ok(x) => {
                if let Replayed::Splice(o) = x {
                    e.2.add(o);
                    detail = format!(
                        "intended {:.1} ms, connectors {:.1} ms ({} of {} solved)",
                        o.intended_ms,
                        o.connectors_ms,
                        o.selection.solved_count(),
                        o.selection.candidates.len()
                    );
                }
                detail.push_str(&format!(
                    "; t_f {:.3} s (live {})",
                    x.trajectory().duration_s(),
                    live.as_ref()
                        .and_then(|l| l.t_f_s)
                        .map_or("-".into(), |t| format!("{t:.3} s"))
                ));
            }
            Err(err) => {
                e.3 += 1;
                detail = format!("FAILED: {err}");
            }
        }
        if verbose {
            let o = &r.occurrences[0];
            println!(
                "#{k:<3} {:<7} case {} {} seed {} delay {:>3} ms x{}: wall {:>7.1} ms cpu {:>7.1} ms live {:>6} ms budget {:>6}; {detail}",
                r.kind().name(),
                o.source.case,
                o.source.mode,
                o.source.seed,
                o.source.delay_ms,
                r.occurrences.len(),
                out.wall_ns.iter().copied().min().unwrap_or(0) as f64 / 1e6,
                out.cpu_ns.iter().copied().min().unwrap_or(0) as f64 / 1e6,
                live.as_ref().map_or("-".into(), |l| format!("{:.0}", l.think_ms)),
                o.budget_s.map_or("-".into(), |b| format!("{:.0} ms", b * 1e3)),
            );
        }
    }
    for (k, (mut wall, mut cpu, phases, failed)) in by_kind {
        wall.sort_by(f64::total_cmp);
        cpu.sort_by(f64::total_cmp);
        println!(
            "{:<8} n {:>4}: wall p50 {:.1} / p99 {:.1} / max {:.1} ms; CPU p50 {:.1} / p99 {:.1} / max {:.1} ms; {failed} failed",
            k.name(),
            wall.len(),
            percentile(&wall, 0.5),
            percentile(&wall, 0.99),
            wall.last().copied().unwrap_or(f64::NAN),
            percentile(&cpu, 0.5),
            percentile(&cpu, 0.99),
            cpu.last().copied().unwrap_or(f64::NAN),
        );
        if k == JobKind::Splice {
            println!("         {}", phases.text());
        }
    }
    Ok(())
}
