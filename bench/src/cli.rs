//! The `bench` command line: which bench to run (`ipc`, `delay`, `loop`, `kernels`, `e2e`,
//! `bridge`, `all`), the global options, their validation, and the run settings derived from them.

use std::path::PathBuf;

use clap::{Parser, Subcommand};

/// Latency benches of the teleoperation stack, each against a baseline measured in the same run.
#[derive(Debug, Parser)]
#[command(name = "bench", version, allow_negative_numbers = true)]
pub struct Cli {
    /// The bench to run.
    #[command(subcommand)]
    pub bench: BenchName,
    /// Short run (< 5 min for `all`): fewer samples, 5 s loops unless --duration-s is given.
    #[arg(long, global = true)]
    pub quick: bool,
    /// Duration of each 50 Hz loop row, s (default 60, or 5 with --quick). Must be > 0.
    #[arg(long, global = true, value_parser = parse_duration_s, allow_hyphen_values = true)]
    pub duration_s: Option<f64>,
    /// Also write the table as Markdown to this file.
    #[arg(long, global = true)]
    pub markdown: Option<PathBuf>,
    /// Also write all rows as JSON to this file.
    #[arg(long, global = true)]
    pub json: Option<PathBuf>,
    /// Directory holding the project's binaries (master, slave, joystick-emu); default: the
    /// directory of this executable (target/release after `cargo build --workspace --release --bins`).
    #[arg(long, global = true)]
    pub bin_dir: Option<PathBuf>,
    /// Skip the CasADi/IPOPT reference of the kernels rows (no venv, no pip; its rows say n/a).
    #[arg(long, global = true)]
    pub no_ipopt: bool,
    /// Think-job corpus the `kernels` corpus rows replay (default:
    /// bench/corpus/think-jobs-v1.jsonl.zst below the current directory).
    #[arg(long, global = true)]
    pub corpus: Option<PathBuf>,
}

/// The benches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Subcommand)]
pub enum BenchName {
    /// Round trip through the project's channels vs a bare iceoryx2 ping-pong (busy-poll and
    /// event-driven).
    Ipc,
    /// DelayLine accuracy: injected 0 / 10 / 100 / 500 ms vs measured.
    Delay,
    /// 50 Hz loop lateness: master loop vs bare clock_nanosleep vs cyclictest, with and without
    /// SCHED_FIFO.
    Loop,
    /// In-process kernels: HMM Baum-Welch and online step, planner, connector OCP, think,
    /// verifier.
    Kernels,
    /// End to end: joystick force step -> slave -> cue back; intention change -> adopted splice.
    E2e,
    /// Two hosts: 50 Hz round trip through the bridge pair vs a bare Zenoh ping-pong, on
    /// loopback and across network namespaces; command-age error through a 50 ms relay.
    Bridge,
    /// Everything above, one table.
    All,
}

impl BenchName {
    /// All bench names as typed on the command line.
    pub const NAMES: [&'static str; 7] =
        ["ipc", "delay", "loop", "kernels", "e2e", "bridge", "all"];

    /// The groups this bench runs, in table order.
    pub fn groups(self) -> &'static [BenchName] {
        use BenchName::*;
        match self {
            All => &[Ipc, Delay, Loop, Kernels, E2e, Bridge],
            Ipc => &[Ipc],
            Delay => &[Delay],
            Loop => &[Loop],
            Kernels => &[Kernels],
            E2e => &[E2e],
            Bridge => &[Bridge],
        }
    }
}

/// Parses `--duration-s`: a finite number of seconds greater than zero.
pub fn parse_duration_s(text: &str) -> Result<f64, String> {
    let v: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("expected a number of seconds, got {text:?}"))?;
    if !v.is_finite() || v <= 0.0 {
        return Err(format!(
            "must be a positive number of seconds, got {text} (zero or negative durations measure nothing)"
        ));
    }
    if v > 86_400.0 {
        return Err(format!("must be at most 86400 s (one day), got {text}"));
    }
    Ok(v)
}

/// Parses the command line; an unknown bench name becomes a clear message listing the benches.
pub fn parse<I, T>(args: I) -> Result<Cli, clap::Error>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    Cli::try_parse_from(args)
}

/// If `err` is about an unknown bench name, the message to print instead of clap's.
pub fn unknown_bench_message(err: &clap::Error) -> Option<String> {
    use clap::error::{ContextKind, ContextValue, ErrorKind};
    if err.kind() != ErrorKind::InvalidSubcommand {
        return None;
    }
    let name = match err.get(ContextKind::InvalidSubcommand) {
        Some(ContextValue::String(s)) => s.clone(),
        _ => "?".to_string(),
    };
    Some(format!(
        "bench: error: unknown bench {name:?}; choose one of: {}",
        BenchName::NAMES.join(", ")
    ))
}

/// Sample counts and durations of one run, from the options.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// Short run.
    pub quick: bool,
    /// Duration of each loop row, s.
    pub loop_duration_s: f64,
    /// Measured round trips per IPC row.
    pub ipc_round_trips: u64,
    /// Unrecorded warm-up round trips per IPC row.
    pub ipc_warmup: u64,
    /// Duration of each DelayLine accuracy row (after the delay has filled), s.
    pub delay_duration_s: f64,
    /// Repetitions of the slow kernels (Baum-Welch, plans, think).
    pub kernel_reps_slow: u64,
    /// Repetitions of the fast kernels (online step).
    pub kernel_reps_fast: u64,
    /// Duration of each end-to-end row, s.
    pub e2e_duration_s: f64,
    /// Wired case-2 sessions of the intention -> splice row (about 30 s each; 10 in a full run,
    /// so the p99 rests on at least ten sessions).
    pub splice_runs: u64,
    /// Real-process sessions of cases 2 and 3 whose think jobs and loop lateness `e2e` reports.
    pub think_sessions: u64,
    /// Where the project's binaries are.
    pub bin_dir: PathBuf,
    /// Run the CasADi/IPOPT reference (`bench/ipopt/ocp_ref.py`) of the kernels rows.
    pub ipopt: bool,
    /// The think-job corpus of the `kernels` corpus rows.
    pub corpus: PathBuf,
    /// Replays of each corpus job.
    pub corpus_reps: usize,
}

impl Settings {
    /// Settings from the parsed options.
    pub fn from_cli(cli: &Cli) -> Self {
        let quick = cli.quick;
        let bin_dir = cli.bin_dir.clone().unwrap_or_else(|| {
            std::env::current_exe()
                .ok()
                .and_then(|p| p.parent().map(PathBuf::from))
                .unwrap_or_else(|| PathBuf::from("."))
        });
        Self {
            quick,
            loop_duration_s: cli.duration_s.unwrap_or(if quick { 5.0 } else { 60.0 }),
            ipc_round_trips: if quick { 20_000 } else { 200_000 },
            ipc_warmup: if quick { 1_000 } else { 5_000 },
            delay_duration_s: if quick { 3.0 } else { 10.0 },
            kernel_reps_slow: if quick { 20 } else { 100 },
            kernel_reps_fast: if quick { 200_000 } else { 2_000_000 },
            e2e_duration_s: if quick { 8.0 } else { 20.0 },
            splice_runs: if quick { 1 } else { 10 },
            think_sessions: if quick { 2 } else { 10 },
            bin_dir,
            ipopt: !cli.no_ipopt,
            corpus: crate::think_corpus::corpus_path(cli.corpus.as_deref()),
            corpus_reps: if quick { 1 } else { 3 },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::error::ErrorKind;

    #[test]
    fn all_quick_parses() {
        let cli = parse(["bench", "all", "--quick"]).expect("parses");
        assert_eq!(cli.bench, BenchName::All);
        let s = Settings::from_cli(&cli);
        assert!(s.quick);
        assert_eq!(s.loop_duration_s, 5.0);
        // options are global: before or after the bench name
        let cli = parse(["bench", "--quick", "--duration-s", "2.5", "loop"]).expect("parses");
        assert_eq!(Settings::from_cli(&cli).loop_duration_s, 2.5);
        assert_eq!(BenchName::All.groups().len(), 6);
    }

    #[test]
    fn ipopt_reference_is_on_unless_no_ipopt() {
        let on = parse(["bench", "kernels", "--quick"]).expect("parses");
        assert!(Settings::from_cli(&on).ipopt);
        let off = parse(["bench", "kernels", "--no-ipopt"]).expect("parses");
        assert!(!Settings::from_cli(&off).ipopt);
    }

    #[test]
    fn default_loop_duration_is_60_s() {
        let cli = parse(["bench", "loop"]).expect("parses");
        assert_eq!(Settings::from_cli(&cli).loop_duration_s, 60.0);
    }

    #[test]
    fn zero_negative_and_garbage_durations_are_rejected_clearly() {
        for bad in ["0", "-5", "-0.1", "nan", "inf", "abc", "100000"] {
            let err = parse(["bench", "loop", "--duration-s", bad]).expect_err(bad);
            assert_eq!(err.kind(), ErrorKind::ValueValidation, "{bad}: {err}");
            let text = err.to_string();
            assert!(text.contains("--duration-s"), "{bad}: {text}");
        }
        let err = parse(["bench", "loop", "--duration-s", "0"]).expect_err("zero");
        assert!(err.to_string().contains("positive"), "{err}");
    }

    #[test]
    fn unknown_bench_names_the_choices() {
        let err = parse(["bench", "ipcc"]).expect_err("unknown");
        let msg = unknown_bench_message(&err).expect("invalid subcommand");
        assert!(msg.contains("\"ipcc\""), "{msg}");
        for n in BenchName::NAMES {
            assert!(msg.contains(n), "{msg}");
        }
        // other errors are left to clap
        let err = parse(["bench", "ipc", "--nope"]).expect_err("unknown flag");
        assert!(unknown_bench_message(&err).is_none());
    }

    #[test]
    fn missing_bench_is_an_error() {
        assert!(parse(["bench"]).is_err());
    }
}
