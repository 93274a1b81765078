//! The `hir` subcommand of the `slave` binary (filled in by its issue).

/// Arguments of the `hir` subcommand.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs the `hir` subcommand.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("the hir subcommand is not built yet")
}
