//! The `run` subcommand of the `slave` binary (filled in by its issue).

/// Arguments of the `run` subcommand.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs the `run` subcommand.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("the run subcommand is not built yet")
}
