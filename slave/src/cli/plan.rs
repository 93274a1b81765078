//! The `plan` subcommand of the `slave` binary (filled in by its issue).

/// Arguments of the `plan` subcommand.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs the `plan` subcommand.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("the plan subcommand is not built yet")
}
