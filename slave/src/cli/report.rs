//! The `report` subcommand: a recording -> the paper's figures (SVG, PNG) and `summary.json`.

use std::path::PathBuf;

use anyhow::Context;

/// Arguments of the `report` subcommand.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The MCAP recording of a session.
    pub recording: PathBuf,
    /// Output directory (default: next to the recording).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Runs the `report` subcommand and prints the summary as JSON.
pub fn run(args: Args) -> anyhow::Result<()> {
    let out = args.out.clone().unwrap_or_else(|| {
        args.recording
            .parent()
            .map(|p| p.to_path_buf())
            .unwrap_or_else(|| PathBuf::from("."))
    });
    let report = report::write_report(&args.recording, &out)
        .with_context(|| format!("cannot report on {}", args.recording.display()))?;
    println!("{}", serde_json::to_string_pretty(&report.summary)?);
    for f in &report.files {
        eprintln!("wrote {}", f.display());
    }
    Ok(())
}
