//! The one-command demo: runs one of the paper's cases and writes the recording, the figures
//! and the summary into a new run folder `runs/<timestamp>-case<N>/`, whose path it prints.
//!
//! `--sim` runs the lockstep simulation in this process (simulated clock, deterministic for a
//! seed; `--think-latency-s` sets the simulated think time). Without `--sim` the demo builds the
//! binaries (`cargo build --release --bins`) and runs the case as separate processes, the
//! scripted operator closed-loop inside `joystick-emu` (it watches the delayed vehicle state
//! over iceoryx2); `--replay` instead replays the forces of a lockstep run open loop. See
//! `--help` and the README.
//!
//! Every run prints a one-line verdict (`PASS`/`FAIL`: goal reached in position, heading and
//! speed, and no contact of the driven footprint) and under it the live intention scores
//! (`intention: precision .., recall .., false changes per minute, ...`, the decoded intention
//! against the scripted operator's true intention: the lockstep truth channel, or in process
//! mode the emulator's truth side log `intention_truth.jsonl` in the run folder). Lists run a
//! batch, one run folder each, and end with the pass table per case and delay and the pooled
//! intention table: `demo --case 1,2,3 --delay-ms 0,100,300 --seeds 1-10`.

use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use anyhow::{bail, Context};
use clap::Parser;
use hir::GaussianHmm;
use lockstep::SimOptions;
use session::setup::{setup_case, SetupOptions};
use session::think_port::SessionPlanner;

/// Run one of the paper's navigation cases end to end and report it.
#[derive(Debug, Parser)]
#[command(name = "demo", version)]
struct Args {
    /// Case(s) of scenarios/paper.toml: 1 (supervise), 2 (obstacle revealed at t0), 3 (middle
    /// goals); a comma-separated list runs each.
    #[arg(long, value_delimiter = ',', default_value = "2")]
    case: Vec<u32>,
    /// One-way injected delay, each way, ms; a comma-separated list runs each.
    #[arg(long, value_delimiter = ',', default_value = "100")]
    delay_ms: Vec<f64>,
    /// Seed of every random source (operator noise, delay lines).
    #[arg(long, default_value_t = 1, conflicts_with = "seeds")]
    seed: u64,
    /// A range of seeds `A-B` (inclusive) instead of `--seed`.
    #[arg(long, value_name = "A-B")]
    seeds: Option<String>,
    /// Lockstep simulation in one process on a simulated clock (deterministic).
    #[arg(long)]
    sim: bool,
    /// Scenario file (default: the built-in copy of scenarios/paper.toml).
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// HMM model file (default: the built-in copy of models/hir_default.toml).
    #[arg(long)]
    hir_model: Option<PathBuf>,
    /// Adapt the intention model online while the operator drives (`[intention] adapt = true`;
    /// process mode: in a configuration file the slave reads).
    #[arg(long)]
    adapt_intention: bool,
    /// Parent folder of the run folders.
    #[arg(long, default_value = "runs")]
    runs_dir: PathBuf,
    /// Exact run folder (overrides --runs-dir and the timestamped name).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Longest session, s.
    #[arg(long, default_value_t = 90.0)]
    max_duration_s: f64,
    /// Process mode: do not run `cargo build --workspace --release --bins` first.
    #[arg(long)]
    no_build: bool,
    /// `--sim`: simulated think time, s (the result is released this long after the submit;
    /// deterministic).
    #[arg(long, default_value_t = 0.5)]
    think_latency_s: f64,
    /// Process mode: how long master and slave run, s (default per case: 20, 45, 45).
    #[arg(long)]
    session_s: Option<f64>,
    /// Process mode: replay the scripted operator's forces from a lockstep run of the same case
    /// and seed (open loop) instead of running the operator closed-loop in the emulator.
    #[arg(long)]
    replay: bool,
}

fn timestamp() -> String {
    let secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let days = secs / 86_400;
    let rem = secs % 86_400;
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// One run of a batch.
#[derive(Debug, Clone, Copy)]
struct RunSpec {
    case: u32,
    delay_ms: f64,
    seed: u64,
}

fn run_folder(args: &Args, spec: &RunSpec, batch: bool) -> anyhow::Result<PathBuf> {
    let dir = match &args.out {
        Some(d) if !batch => d.clone(),
        _ => {
            let name = if batch {
                format!(
                    "{}-case{}-d{}-s{}",
                    timestamp(),
                    spec.case,
                    spec.delay_ms,
                    spec.seed
                )
            } else {
                format!("{}-case{}", timestamp(), spec.case)
            };
            let base = args.out.as_ref().unwrap_or(&args.runs_dir).join(name);
            let mut dir = base.clone();
            let mut k = 1;
            while dir.exists() {
                dir = PathBuf::from(format!("{}-{k}", base.display()));
                k += 1;
            }
            dir
        }
    };
    std::fs::create_dir_all(&dir)
        .with_context(|| format!("cannot create run folder {}", dir.display()))?;
    Ok(dir)
}

fn main() -> std::process::ExitCode {
    match run(Args::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("demo: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// `A-B` or `A` -> the seeds.
fn parse_seeds(text: &str) -> anyhow::Result<Vec<u64>> {
    let (a, b) = text.split_once('-').unwrap_or((text, text));
    let a: u64 = a
        .trim()
        .parse()
        .with_context(|| format!("--seeds {text}: not A-B"))?;
    let b: u64 = b
        .trim()
        .parse()
        .with_context(|| format!("--seeds {text}: not A-B"))?;
    if b < a || b - a > 10_000 {
        bail!("--seeds {text}: need A <= B and at most 10000 seeds");
    }
    Ok((a..=b).collect())
}

fn run(args: Args) -> anyhow::Result<()> {
    for &c in &args.case {
        if !(1..=3).contains(&c) {
            bail!("unknown case {c} (the paper has cases 1, 2 and 3)");
        }
    }
    let seeds = match &args.seeds {
        Some(t) => parse_seeds(t)?,
        None => vec![args.seed],
    };
    let mut specs = Vec::new();
    for &case in &args.case {
        for &delay_ms in &args.delay_ms {
            for &seed in &seeds {
                specs.push(RunSpec {
                    case,
                    delay_ms,
                    seed,
                });
            }
        }
    }
    let batch = specs.len() > 1;
    let mut built = args.no_build;
    let mut results: Vec<(RunSpec, Option<bool>)> = Vec::new();
    let mut intentions: Vec<(RunSpec, report::live_intention::LiveIntention)> = Vec::new();
    for spec in &specs {
        let outcome = run_one(&args, spec, batch, !built);
        built = true;
        match outcome {
            Ok(summary) => {
                println!(
                    "verdict: {} (delay {} ms)",
                    summary.verdict_line(),
                    spec.delay_ms
                );
                println!("  {}", summary.intention_line());
                results.push((*spec, Some(summary.passed())));
                if let Some(l) = summary.live_intention {
                    intentions.push((*spec, l));
                }
            }
            Err(e) if batch => {
                println!(
                    "verdict: ERROR: case {} seed {} (delay {} ms): {e:#}",
                    spec.case, spec.seed, spec.delay_ms
                );
                results.push((*spec, None));
            }
            Err(e) => return Err(e),
        }
    }
    if batch {
        println!("| case | delay each way | passed | failed | errors |");
        println!("|---|---|---|---|---|");
        for &case in &args.case {
            for &delay_ms in &args.delay_ms {
                let r: Vec<Option<bool>> = results
                    .iter()
                    .filter(|(s, _)| s.case == case && s.delay_ms == delay_ms)
                    .map(|(_, p)| *p)
                    .collect();
                println!(
                    "| {case} | {delay_ms} ms | {}/{} | {} | {} |",
                    r.iter().filter(|p| **p == Some(true)).count(),
                    r.len(),
                    r.iter().filter(|p| **p == Some(false)).count(),
                    r.iter().filter(|p| p.is_none()).count()
                );
            }
        }
        println!();
        println!(
            "| case | delay each way | runs scored | precision | recall (detected/true) | false \
             changes/min | missed | latency p50/p90 from sector entry |"
        );
        println!("|---|---|---|---|---|---|---|---|");
        for &case in &args.case {
            for &delay_ms in &args.delay_ms {
                let runs: Vec<&report::live_intention::LiveIntention> = intentions
                    .iter()
                    .filter(|(s, _)| s.case == case && s.delay_ms == delay_ms)
                    .map(|(_, l)| l)
                    .collect();
                let n = runs.len();
                let Some(p) = report::live_intention::LiveIntention::pooled(runs) else {
                    println!("| {case} | {delay_ms} ms | 0 | - | - | - | - | - |");
                    continue;
                };
                let ms = |v: Option<f64>| v.map_or("n/a".into(), |v| format!("{v:.0}"));
                println!(
                    "| {case} | {delay_ms} ms | {n} | {:.2} | {:.2} ({}/{}) | {:.2} ({} in {:.1} \
                     min) | {} | {}/{} ms |",
                    p.precision,
                    p.recall,
                    p.detected,
                    p.true_changes,
                    p.false_changes_per_min,
                    p.false_changes,
                    p.duration_min,
                    p.missed,
                    ms(p.latency_p50_ms),
                    ms(p.latency_p90_ms),
                );
            }
        }
        if results.iter().any(|(_, p)| *p != Some(true)) {
            bail!("not every run passed");
        }
    }
    Ok(())
}

/// One run: set up, run (lockstep or processes), report; the summary.
fn run_one(
    args: &Args,
    spec: &RunSpec,
    batch: bool,
    build: bool,
) -> anyhow::Result<report::Summary> {
    if !(args.think_latency_s.is_finite() && args.think_latency_s >= 0.0) {
        bail!(
            "--think-latency-s {}: must be a finite time >= 0",
            args.think_latency_s
        );
    }
    if let Some(d) = args.session_s {
        if !(d.is_finite() && d > 0.0) {
            bail!("--session-s {d}: must be a finite time > 0");
        }
    }
    let model =
        GaussianHmm::load_or_shipped(args.hir_model.as_deref()).with_context(|| {
            match &args.hir_model {
                Some(p) => format!("cannot load the HMM model {}", p.display()),
                None => "cannot load the shipped HMM model".into(),
            }
        })?;
    let mut setup = setup_case(&SetupOptions {
        scenario: args.scenario.clone(),
        case_id: spec.case,
        seed: spec.seed,
        delay_fwd_ms: spec.delay_ms,
        delay_back_ms: spec.delay_ms,
        reveal: None,
        writer: if args.sim { "sim" } else { "slave" }.into(),
    })?;
    if args.adapt_intention {
        setup.config.intention.adapt = true;
        setup.session.intent.adaptation = Some(hir::AdaptOptions::default());
    }
    let dir = run_folder(args, spec, batch)?;
    if !args.sim {
        return run_processes(args, spec, build, batch, &setup, &model, &dir);
    }
    let recording = dir.join("recording.mcap");
    let planner = SessionPlanner::with_planning(setup.config.vehicle, &setup.config.planning);
    let t = std::time::Instant::now();
    let outcome = lockstep::run(
        &setup,
        &model,
        planner,
        &SimOptions {
            max_duration_s: args.max_duration_s,
            think_latency_s: args.think_latency_s,
            recording: Some(recording.clone()),
            ..SimOptions::default()
        },
    )?;
    eprintln!(
        "demo: case {} simulated {:.1} s in {:.1} s wall time",
        spec.case,
        outcome.duration_s,
        t.elapsed().as_secs_f64()
    );
    let report = report::write_report(&recording, &dir)?;
    if !batch {
        println!("{}", serde_json::to_string_pretty(&report.summary)?);
    }
    println!("run folder: {}", dir.display());
    Ok(report.summary)
}

/// The emulator's truth side log in a process-mode run folder (`joystick-emu --truth-log`).
const TRUTH_LOG: &str = "intention_truth.jsonl";

/// Process mode: `slave --session --record`, `joystick-emu` on a pty with the closed-loop
/// scripted operator (or, with `--replay`, the forces of a lockstep run) and
/// `master --joystick serial:PTY` run as separate processes with the injected delay.
fn run_processes(
    args: &Args,
    spec: &RunSpec,
    build: bool,
    batch: bool,
    setup: &session::setup::CaseSetup,
    model: &GaussianHmm,
    dir: &Path,
) -> anyhow::Result<report::Summary> {
    use std::io::BufRead;
    use std::process::{Command, Stdio};
    if build {
        // In the current directory: `cargo run --release --bin demo` runs from the workspace.
        eprintln!("demo: cargo build --workspace --release --bins");
        let st = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
            .args(["build", "--workspace", "--release", "--bins"])
            .status()
            .context("cannot run cargo build")?;
        if !st.success() {
            bail!(
                "cargo build --workspace --release --bins failed ({st}); run the demo from the \
                 workspace, or build first and pass --no-build"
            );
        }
    }
    let exe = std::env::current_exe().context("locating the demo binary")?;
    let bins = exe
        .parent()
        .context("demo binary has no directory")?
        .to_path_buf();
    // The slave and the emulator read the scenario from a file: the one given, or the built-in
    // copy written into the run folder.
    let scenario = match &args.scenario {
        Some(p) => p.clone(),
        None => {
            let p = dir.join("scenario.toml");
            std::fs::write(&p, shared::scenario::PAPER_SCENARIO_TOML)
                .with_context(|| format!("writing {}", p.display()))?;
            p
        }
    };
    let prefix = format!(
        "hscdemo_{}_c{}_d{}_s{}_",
        std::process::id(),
        spec.case,
        spec.delay_ms as u64,
        spec.seed
    );
    let delay = format!("{}", spec.delay_ms);
    // What drives the stick: the scripted operator closed-loop (default) or a replay.
    let (emu_args, duration): (Vec<std::ffi::OsString>, f64) = if args.replay {
        let sim = lockstep::run(
            setup,
            model,
            SessionPlanner::with_planning(setup.config.vehicle, &setup.config.planning),
            &SimOptions {
                max_duration_s: args.max_duration_s,
                ..SimOptions::default()
            },
        )?;
        let mut csv = String::from("t,f1,f2\n");
        for (_, r) in &sim.records {
            if let shared::record::Record::Operator(c) = r {
                csv.push_str(&format!(
                    "{},{},{}\n",
                    (c.t_s - c.age_ms * 1e-3).max(0.0),
                    c.f1_n,
                    c.f2_n
                ));
            }
        }
        let forces = dir.join("operator_forces.csv");
        std::fs::write(&forces, csv).with_context(|| format!("writing {}", forces.display()))?;
        (
            vec!["--csv".into(), forces.into_os_string()],
            args.session_s.unwrap_or(sim.duration_s + 4.0),
        )
    } else {
        let mut a: Vec<std::ffi::OsString> = vec![
            "--operator-case".into(),
            spec.case.to_string().into(),
            "--scenario".into(),
            scenario.clone().into_os_string(),
            "--iox-prefix".into(),
            prefix.clone().into(),
            "--delay-ms".into(),
            delay.clone().into(),
            "--seed".into(),
            spec.seed.to_string().into(),
        ];
        for k in &setup.meta.revealed_at_t0 {
            a.push("--reveal".into());
            a.push(k.to_string().into());
        }
        a.push("--truth-log".into());
        a.push(dir.join(TRUTH_LOG).into_os_string());
        let default_s = match spec.case {
            1 => 20.0,
            2 => 45.0,
            _ => 45.0,
        };
        (a, args.session_s.unwrap_or(default_s))
    };
    let recording = dir.join("recording.mcap");
    let slave_config = if setup.config.intention.adapt {
        let path = dir.join("slave-config.toml");
        std::fs::write(&path, "[intention]\nadapt = true\n")
            .with_context(|| format!("writing {}", path.display()))?;
        Some(path)
    } else {
        None
    };
    let mut slave = Command::new(bins.join("slave"))
        .args(["--scenario"])
        .arg(&scenario)
        .args(["--case", &spec.case.to_string(), "--session", "--record"])
        .arg(&recording)
        .args(["--delay-ms", &delay, "--seed", &spec.seed.to_string()])
        .args([
            "--iox-prefix",
            &prefix,
            "--duration-s",
            &format!("{}", duration + 2.0),
        ])
        .arg("--summary-json")
        .arg(dir.join("slave.json"))
        .args(
            slave_config
                .iter()
                .flat_map(|c| [std::ffi::OsStr::new("--config"), c.as_os_str()]),
        )
        .args(
            args.hir_model
                .iter()
                .flat_map(|m| [std::ffi::OsStr::new("--hir-model"), m.as_os_str()]),
        )
        .stderr(Stdio::from(std::fs::File::create(dir.join("slave.log"))?))
        .spawn()
        .context("cannot start the slave")?;
    std::thread::sleep(std::time::Duration::from_millis(500));
    let mut emu = Command::new(bins.join("joystick-emu"))
        .args(&emu_args)
        .args(["--duration-s", &format!("{}", duration + 1.0)])
        .arg("--summary-json")
        .arg(dir.join("joystick-emu.json"))
        .stdout(Stdio::piped())
        .stderr(Stdio::from(std::fs::File::create(
            dir.join("joystick-emu.log"),
        )?))
        .spawn()
        .context("cannot start joystick-emu")?;
    let mut line = String::new();
    if let Some(out) = emu.stdout.take() {
        std::io::BufReader::new(out).read_line(&mut line)?;
    }
    let pty = line.trim().to_string();
    if pty.is_empty() {
        let _ = slave.kill();
        let _ = emu.kill();
        bail!("joystick-emu printed no device path");
    }
    eprintln!("demo: joystick-emu on {pty}; master and slave running for {duration:.0} s");
    let master = Command::new(bins.join("master"))
        .args(["--joystick", &format!("serial:{pty}")])
        .args(["--delay-ms", &delay, "--seed", &spec.seed.to_string()])
        .args([
            "--iox-prefix",
            &prefix,
            "--duration-s",
            &format!("{duration}"),
        ])
        .arg("--summary-json")
        .arg(dir.join("master.json"))
        .stderr(Stdio::from(std::fs::File::create(dir.join("master.log"))?))
        .status()
        .context("cannot run the master")?;
    let slave_status = slave.wait()?;
    let _ = emu.wait();
    // Every process of this run has exited: iceoryx2 leaves its global management segment of
    // the run's prefix behind (one file per run in /dev/shm), so remove what carries the prefix.
    remove_run_shm(&prefix);
    if !master.success() || !slave_status.success() {
        bail!(
            "master ({master}) or slave ({slave_status}) failed; logs in {}",
            dir.display()
        );
    }
    // The closed-loop operator's truth side log; a replay has no operator, so no truth.
    let options = report::ReportOptions {
        truth_log: (!args.replay).then(|| dir.join(TRUTH_LOG)),
    };
    let report = report::write_report_with(&recording, dir, &options)?;
    if !batch {
        println!("{}", serde_json::to_string_pretty(&report.summary)?);
    }
    println!("run folder: {}", dir.display());
    Ok(report.summary)
}

/// Removes the shared-memory files of this run's iceoryx2 prefix (`/dev/shm/<prefix>*`) once
/// all of its processes have exited; a file that cannot be removed is reported, not fatal.
fn remove_run_shm(prefix: &str) {
    let Ok(entries) = std::fs::read_dir("/dev/shm") else {
        return;
    };
    for e in entries.flatten() {
        if e.file_name().to_string_lossy().starts_with(prefix) {
            if let Err(err) = std::fs::remove_file(e.path()) {
                eprintln!("demo: cannot remove {}: {err}", e.path().display());
            }
        }
    }
}
