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
    /// Score the live intention against this truth side log (`joystick-emu --truth-log`, JSON
    /// lines) instead of the recording's `/hir/intention_truth` records.
    #[arg(long, value_name = "FILE")]
    pub truth_log: Option<PathBuf>,
}

/// Runs the `report` subcommand and prints the summary as JSON.
pub fn run(args: Args) -> anyhow::Result<()> {
    let out = args.out.clone().unwrap_or_else(|| {
        args.recording
            .parent()
            .map(|p| p.to_path_buf())
            .unwrap_or_else(|| PathBuf::from("."))
    });
    let options = report::ReportOptions {
        truth_log: args.truth_log.clone(),
    };
    let report = report::write_report_with(&args.recording, &out, &options)
        .with_context(|| format!("cannot report on {}", args.recording.display()))?;
    println!("{}", serde_json::to_string_pretty(&report.summary)?);
    eprintln!("{}", report.summary.intention_line());
    for f in &report.files {
        eprintln!("wrote {}", f.display());
    }
    Ok(())
}
