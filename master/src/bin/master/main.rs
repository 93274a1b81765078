//! The `master` binary: the operator side's 50 Hz hard-rate loop (see `cli`).

mod cli;

use clap::Parser;

fn main() -> std::process::ExitCode {
    let args = cli::Args::parse();
    match cli::run(args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("master: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
