//! The `slave` binary: runs the vehicle side (default), or an offline subcommand.

use clap::{Parser, Subcommand};

/// Vehicle side of the haptic shared-control teleoperation stack.
#[derive(Debug, Parser)]
#[command(name = "slave", version, args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    run: slave::cli::run::Args,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Human intention recognition: generate data, train, decode.
    Hir(slave::cli::hir::Args),
    /// Plan a minimum-time trajectory for a scenario case.
    Plan(slave::cli::plan::Args),
    /// Splice an intended trajectory into the original (offline).
    Splice(slave::cli::splice::Args),
    /// Turn a session recording into the paper's figures and a summary.
    Report(slave::cli::report::Args),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        None => slave::cli::run::run(cli.run),
        Some(Command::Hir(a)) => slave::cli::hir::run(a),
        Some(Command::Plan(a)) => slave::cli::plan::run(a),
        Some(Command::Splice(a)) => slave::cli::splice::run(a),
        Some(Command::Report(a)) => slave::cli::report::run(a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("slave: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
