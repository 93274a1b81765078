//! `hir-generate`: writes synthetic operator force sequences with ground truth as
//! `seq_id,t_s,f1_n,f2_n,label` (the HMM's training and held-out data), from the synthetic
//! operator of `operator_model::generator`. Example:
//!
//! ```text
//! hir-generate --out data.csv --sequences 8 --samples 1500 --seed 1
//! slave hir train --data data.csv --states 2..12 --out model.toml
//! ```

use std::path::PathBuf;

use anyhow::Context;
use clap::Parser;
use hir::csv_io::write_force_csv;
use operator_model::generator::{generate, GeneratorOptions};

/// Synthetic operator force sequences with ground-truth sectors, for training and testing the
/// intention recognition (`slave hir train`, `slave hir decode`).
#[derive(Debug, Parser)]
#[command(name = "hir-generate", version)]
struct Args {
    /// Output CSV file.
    #[arg(long)]
    out: PathBuf,
    /// Number of sequences.
    #[arg(long, default_value_t = 8)]
    sequences: usize,
    /// Samples per sequence.
    #[arg(long, default_value_t = 1500)]
    samples: usize,
    /// Random seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Number of intention sectors.
    #[arg(long, default_value_t = 8)]
    sectors: usize,
    /// Sample rate (Hz).
    #[arg(long, default_value_t = 50.0)]
    rate_hz: f64,
    /// Half angle of the intention fan (deg).
    #[arg(long, default_value_t = 40.0)]
    fan_half_angle_deg: f64,
    /// Nominal push magnitude (N).
    #[arg(long, default_value_t = 10.0)]
    force_n: f64,
    /// Noise along the push direction (N, standard deviation).
    #[arg(long, default_value_t = 1.0)]
    radial_sigma_n: f64,
    /// Noise across the push direction (N, standard deviation).
    #[arg(long, default_value_t = 0.5)]
    tangential_sigma_n: f64,
    /// Mean time an intention is held (s).
    #[arg(long, default_value_t = 2.0)]
    mean_dwell_s: f64,
    /// Duration of the direction sweep after an intention switch (s); 0 = jump.
    #[arg(long, default_value_t = 0.0)]
    transition_s: f64,
}

fn main() -> std::process::ExitCode {
    match run(Args::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hir-generate: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(a: Args) -> anyhow::Result<()> {
    let options = GeneratorOptions {
        n_sequences: a.sequences,
        samples_per_sequence: a.samples,
        sample_rate_hz: a.rate_hz,
        n_sectors: a.sectors,
        fan_half_angle_rad: a.fan_half_angle_deg.to_radians(),
        force_magnitude_n: a.force_n,
        radial_sigma_n: a.radial_sigma_n,
        tangential_sigma_n: a.tangential_sigma_n,
        mean_dwell_s: a.mean_dwell_s,
        transition_s: a.transition_s,
    };
    let seqs = generate(&options, a.seed).context("generating operator data")?;
    write_force_csv(&a.out, &seqs)?;
    let total: usize = seqs.iter().map(|s| s.labels.len()).sum();
    let changes: usize = seqs
        .iter()
        .map(|s| s.labels.windows(2).filter(|w| w[0] != w[1]).count())
        .sum();
    println!(
        "wrote {}: {} sequences, {total} samples, {changes} intention changes (seed {})",
        a.out.display(),
        seqs.len(),
        a.seed
    );
    Ok(())
}
