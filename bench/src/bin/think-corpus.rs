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
        /// Connectors from the junctions' guess first (the live session uses the planner's own
        /// guesses only).
        #[arg(long)]
        junction_guess: bool,
        /// Cap each connector's duration by what could still beat the best candidate so far
        /// (the live session does not).
        #[arg(long)]
        connector_cap: bool,
        /// Connector intervals per second of expected duration (default: the planner's).
        #[arg(long)]
        connector_intervals_per_s: Option<f64>,
        /// Fewest and most connector intervals (with `--connector-intervals-per-s`).
        #[arg(long, value_delimiter = ',', num_args = 2)]
        connector_interval_range: Option<Vec<usize>>,
        /// Extra corridor box margin of the think's intended plan, m (default: the planner's).
        #[arg(long)]
        intended_box_margin_m: Option<f64>,
        /// SQP iteration cap of each OCP of the think's intended plan (default: the planner's).
        #[arg(long)]
        intended_max_sqp_iterations: Option<usize>,
        /// Corridor rebuilds of the exploration's screening solves (plans from rest; default:
        /// the planner's).
        #[arg(long)]
        screen_corridor_rebuilds: Option<usize>,
        /// SQP iteration cap of the exploration's screening solves (plans from rest; default:
        /// the planner's).
        #[arg(long)]
        screen_max_sqp_iterations: Option<usize>,
        /// Only the first K of the exploration's warm starts (plans from rest).
        #[arg(long)]
        warm_starts: Option<usize>,
        /// SQP iteration cap of a connector (default: the planner's).
        #[arg(long)]
        connector_max_sqp_iterations: Option<usize>,
        /// Margin repairs per attempt of the think's intended plan
        /// (`OcpSplicePlanner::splice_margin_repairs`; default: the planner's).
        #[arg(long)]
        margin_repairs: Option<usize>,
        /// SQP iteration cap of an OCP on a rebuilt corridor, every plan, initial and intended
        /// (`PlanOptions::rebuild_max_sqp_iterations`; default: the planner's).
        #[arg(long)]
        rebuild_max_sqp_iterations: Option<usize>,
        /// Also plan each plan from rest once more through `planner::plan` and print its report
        /// (warm starts, corridor, OCP and verification times, SQP iterations, intervals).
        #[arg(long)]
        plan_phases: bool,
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
    // `RUST_LOG=planner=debug,splice=debug` prints the planner's per-plan reports (stage times,
    // iterations, attempts) of a replay; silent by default.
    let _ = tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .try_init();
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
            junction_guess,
            connector_cap,
            connector_intervals_per_s,
            connector_interval_range,
            connector_max_sqp_iterations,
            margin_repairs,
            rebuild_max_sqp_iterations,
            intended_box_margin_m,
            intended_max_sqp_iterations,
            screen_corridor_rebuilds,
            screen_max_sqp_iterations,
            warm_starts,
            plan_phases,
        } => replay_cmd(
            &corpus,
            &ReplayFilter {
                kind: kind.as_deref(),
                case,
            },
            reps,
            verbose,
            &|p: &mut session::think_port::SessionPlanner| {
                p.splice.connector_guess_from_junctions = junction_guess;
                p.splice.cap_connectors = connector_cap;
                if let Some(per_s) = connector_intervals_per_s {
                    let r = connector_interval_range.clone().unwrap_or(vec![10, 25]);
                    p.splice.connector_nodes = splice::planner_api::ConnectorNodes::PerSecond {
                        intervals_per_s: per_s,
                        min: r[0],
                        max: r[1],
                    };
                }
                if let Some(m) = intended_box_margin_m {
                    p.splice.splice_box_margin_m = m;
                }
                if let Some(n) = intended_max_sqp_iterations {
                    p.splice.splice_max_sqp_iterations = n;
                }
                if let Some(n) = screen_corridor_rebuilds {
                    p.splice.plan_options.explore.screen_corridor_rebuilds = n;
                }
                if let Some(n) = screen_max_sqp_iterations {
                    p.splice.plan_options.explore.screen_max_sqp_iterations = n;
                }
                if let Some(k) = warm_starts {
                    p.splice.plan_options.explore.warm_starts.truncate(k.max(1));
                }
                if let Some(n) = connector_max_sqp_iterations {
                    p.splice.connector_options.max_sqp_iterations = n;
                }
                if let Some(n) = margin_repairs {
                    p.splice.splice_margin_repairs = n;
                }
                if rebuild_max_sqp_iterations.is_some() {
                    p.splice.plan_options.rebuild_max_sqp_iterations = rebuild_max_sqp_iterations;
                }
            },
            plan_phases,
        ),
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

/// Which jobs of a corpus to replay.
struct ReplayFilter<'a> {
    kind: Option<&'a str>,
    case: Option<u32>,
}

/// The report of planning a plan-from-rest job once more through `planner::plan`.
fn plan_phases_line(
    planner: &session::think_port::SessionPlanner,
    input: &corpus::JobInput,
) -> String {
    let job = input.to_job(1);
    let Some(s) = job.current.samples.first() else {
        return "no start".into();
    };
    let mut options = planner.splice.plan_options.clone();
    options.deadline = None;
    let req = planner::plan::PlanRequest {
        vehicle: &planner.splice.vehicle,
        bounds: job.bounds,
        obstacles: &job.obstacles,
        start: s.state,
        goal: shared::state::FullState::at_rest(job.goal.x, job.goal.y, job.goal.theta),
        via: &job.via,
        options,
    };
    match planner::plan::plan(&req) {
        Ok(o) => {
            let r = &o.report;
            format!(
                "plan: t_f {:.3} s, cpu {:.0} ms; warm starts {:.0} ms, corridors {:.0} ms, OCP {:.0} ms, \
                 verify {:.0} ms (summed over threads); {} OCP solves, {} SQP it., {} QPs; intervals {:?}; \
                 screened {:?}, chosen {} refined {}",
                r.t_f_s,
                r.solve_cpu_ms,
                r.warm_start_ms,
                r.corridor_ms,
                r.ocp_ms,
                r.verify_ms,
                r.ocp_solves,
                r.sqp_iterations,
                r.qp_solves,
                r.n_intervals,
                r.screened_t_f_s
                    .iter()
                    .map(|t| t.map_or("-".into(), |t| format!("{t:.2}")))
                    .collect::<Vec<_>>(),
                r.chosen_warm_start,
                r.refined
            )
        }
        Err(e) => format!("plan failed: {e}"),
    }
}

fn replay_cmd(
    path: &std::path::Path,
    filter: &ReplayFilter<'_>,
    reps: usize,
    verbose: bool,
    configure: &dyn Fn(&mut session::think_port::SessionPlanner),
    plan_phases: bool,
) -> anyhow::Result<()> {
    let (kind, case) = (filter.kind, filter.case);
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
        let mut planner = session::think_port::SessionPlanner::new(r.input.vehicle);
        configure(&mut planner);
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
            if let Ok(Replayed::Splice(o)) = &out.result {
                for c in &o.selection.candidates {
                    println!(
                        "       ({}, {}) lb {:.3} s{} solve {:.1} ms check {:.1} ms -> {}",
                        c.i,
                        c.j,
                        c.lower_bound_s,
                        if c.pruned { " pruned" } else { "" },
                        c.solve_ms,
                        c.check_ms,
                        match (&c.total_s, &c.error, c.collision) {
                            (_, Some(e), _) => format!("failed: {e}"),
                            (Some(t), None, true) => format!("total {t:.3} s, collides"),
                            (Some(t), None, false) => format!("total {t:.3} s"),
                            _ => "-".into(),
                        }
                    );
                }
            }
        }
        if plan_phases && r.kind() != JobKind::Splice {
            println!("       {}", plan_phases_line(&planner, &r.input));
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
