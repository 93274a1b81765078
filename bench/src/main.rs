//! The `bench` command: runs the selected bench group(s) and prints one table (see the crate
//! docs of `bench` and BENCHMARKS.md at the workspace root).

use std::process::ExitCode;

use anyhow::Context;
use bench::cli::{self, Settings};
use bench::machine::Machine;
use bench::table::{render_markdown, render_text, Row};

fn main() -> ExitCode {
    let cli = match cli::parse(std::env::args_os()) {
        Ok(c) => c,
        Err(e) => {
            if let Some(msg) = cli::unknown_bench_message(&e) {
                eprintln!("{msg}");
                return ExitCode::from(2);
            }
            e.exit();
        }
    };
    match run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("bench: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: &cli::Cli) -> anyhow::Result<()> {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let settings = Settings::from_cli(cli);
    let machine = Machine::detect();
    let started = std::time::Instant::now();
    eprintln!("bench: {}", machine.describe());
    let mut progress = |id: &str| {
        eprintln!("bench: [{:6.1} s] {id}", started.elapsed().as_secs_f64());
    };
    let rows: Vec<Row> = bench::suite::run(cli.bench, &settings, &mut progress);
    // every node is gone now: drop the per-prefix management segments iceoryx2 leaves behind
    bench::procs::remove_own_iceoryx2_segments(&bench::project_link::own_prefix_start());
    let elapsed_s = started.elapsed().as_secs_f64();
    let args: Vec<String> = std::env::args().skip(1).collect();
    println!(
        "bench {}  ({}; {elapsed_s:.0} s)",
        args.join(" "),
        machine.describe()
    );
    print!("{}", render_text(&rows));
    if let Some(path) = &cli.markdown {
        let text = format!(
            "Command: `bench {}`  \nMachine: {}  \nRun time: {elapsed_s:.0} s\n\n{}",
            args.join(" "),
            machine.describe(),
            render_markdown(&rows)
        );
        std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = &cli.json {
        let doc = serde_json::json!({
            "machine": machine,
            "args": args,
            "elapsed_s": elapsed_s,
            "rows": rows,
        });
        let text = serde_json::to_string_pretty(&doc)?;
        std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
