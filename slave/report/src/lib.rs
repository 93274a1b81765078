//! Recording -> the paper's figures and a run summary, and the figures of the algorithm crates
//! (HIR, plans, splices). Not pure: reads MCAP recordings (`hsc-record`), draws with plotters,
//! writes files. The algorithm crates it draws for depend on no plotting crate.
//!
//! - [`fonts`]: the built-in font (DejaVu Sans) the figures draw their text with: no system font.
//! - [`summary`]: goal, time, clearance and collisions (the planner's verifier on the driven
//!   footprint), limits, replans, think timings, tracking error, splice continuity, live
//!   intention scores.
//! - [`live_intention`]: the decoded intention joined with the operator's true intention (the
//!   lockstep truth channel or the emulator's truth side log) and scored with `hir::metrics`.
//! - [`figures`]: SVG and PNG figures with plotters.
//! - [`hir_figure`]: the paper's HIR figures (Fig. 3b BIC curve, Fig. 4b Gaussians over the
//!   forces) as SVG.
//! - [`plan_svg`]: SVG (or PNG) drawings of plans: bounds, obstacles, corridor boxes, footprints.
//! - [`splice_figure`]: the splice figure (Fig. 8b): original, intended, candidate connectors,
//!   the chosen one and the integrated trajectory.

pub mod figures;
pub mod fonts;
pub mod hir_figure;
pub mod live_intention;
pub mod plan_svg;
pub mod splice_figure;
pub mod summary;

use std::path::{Path, PathBuf};

use hsc_record::{RecordError, Recording};

pub use summary::{summarise, summarise_with_truth, Summary};

/// Why a report could not be produced.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The recording could not be read.
    #[error(transparent)]
    Recording(#[from] RecordError),
    /// The output directory could not be created or written.
    #[error("report output {path}: {source}")]
    Io {
        /// Path.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// A figure could not be drawn.
    #[error(transparent)]
    Figure(#[from] figures::FigureError),
}

/// The files a report wrote and its summary.
#[derive(Debug, Clone)]
pub struct ReportOutput {
    /// The summary (also written as `summary.json`).
    pub summary: Summary,
    /// Every file written.
    pub files: Vec<PathBuf>,
}

/// What a report scores beyond the recording.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReportOptions {
    /// The operator's truth side log (process mode, `joystick-emu --truth-log`) the live
    /// intention is scored against; `None`: the recording's own `/hir/intention_truth` records.
    pub truth_log: Option<PathBuf>,
}

/// Reads `recording`, writes the figures and `summary.json` into `out_dir` (created if needed).
pub fn write_report(recording: &Path, out_dir: &Path) -> Result<ReportOutput, ReportError> {
    write_report_with(recording, out_dir, &ReportOptions::default())
}

/// [`write_report`] with `options`.
pub fn write_report_with(
    recording: &Path,
    out_dir: &Path,
    options: &ReportOptions,
) -> Result<ReportOutput, ReportError> {
    let rec = Recording::read(recording)?;
    report_from_with(&rec, out_dir, options)
}

/// Like [`write_report`] for a recording already read.
pub fn report_from(rec: &Recording, out_dir: &Path) -> Result<ReportOutput, ReportError> {
    report_from_with(rec, out_dir, &ReportOptions::default())
}

/// Like [`write_report_with`] for a recording already read.
pub fn report_from_with(
    rec: &Recording,
    out_dir: &Path,
    options: &ReportOptions,
) -> Result<ReportOutput, ReportError> {
    let io = |source| ReportError::Io {
        path: out_dir.to_path_buf(),
        source,
    };
    std::fs::create_dir_all(out_dir).map_err(io)?;
    let summary = summarise_with_truth(rec, options.truth_log.as_deref());
    let data = figures::FigureData::new(rec);
    let mut files = figures::write_figures(&data, out_dir)?;
    let path = out_dir.join("summary.json");
    let text =
        serde_json::to_string_pretty(&summary).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"));
    std::fs::write(&path, text + "\n").map_err(|source| ReportError::Io {
        path: path.clone(),
        source,
    })?;
    files.push(path);
    Ok(ReportOutput { summary, files })
}
