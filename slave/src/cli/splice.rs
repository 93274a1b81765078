//! The `splice` subcommand of the `slave` binary (filled in by its issue).

/// Arguments of the `splice` subcommand.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs the `splice` subcommand.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("the splice subcommand is not built yet")
}
