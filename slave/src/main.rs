//! The `slave` binary: runs the vehicle side (default), or an offline subcommand. The package is
//! binary-only: the vehicle side's libraries are `session`, `planner`, `splice`, `hir`,
//! `tracking`, `vehicle-model` and `report`; this binary is their shell (iceoryx2 loop, think
//! worker and recorder wiring, command line).
//!
//! - [`cli`]: one module per subcommand (`run` is the default mode).
//! - [`deployed`]: the wired session inside the `slave` process (think worker, recorder).
//! - [`link`]: the two-host bridge's link statistics: command timeout, measured round trip.

mod cli;
mod deployed;
mod link;

use clap::{Parser, Subcommand};

/// Vehicle side of the haptic shared-control teleoperation stack.
#[derive(Debug, Parser)]
#[command(name = "slave", version, args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    run: cli::run::Args,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Human intention recognition: generate, train, decode.
    Hir(cli::hir::Args),
    /// Plan a minimum-time trajectory for a scenario case.
    Plan(cli::plan::Args),
    /// Plan the planner's fixed random scene set and compare with a stored reference.
    PlanSet(cli::plan_set::Args),
    /// Splice an intended trajectory into the original (offline).
    Splice(cli::splice::Args),
    /// Turn a session recording into the paper's figures and a summary.
    Report(cli::report::Args),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        None => cli::run::run(cli.run),
        Some(Command::Hir(a)) => cli::hir::run(a),
        Some(Command::Plan(a)) => cli::plan::run(a),
        Some(Command::PlanSet(a)) => cli::plan_set::run(a),
        Some(Command::Splice(a)) => cli::splice::run(a),
        Some(Command::Report(a)) => cli::report::run(a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("slave: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
