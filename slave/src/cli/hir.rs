//! The `hir` subcommand of the `slave` binary: human intention recognition tools.
//!
//! - `slave hir generate --preset human|jump --out data.csv --sequences 8 --samples 1500 --seed S`
//!   writes synthetic operator force sequences with ground truth (`seq_id,t_s,f1_n,f2_n,label`,
//!   label `-1` = stick released) from the operator model (`operator_model::generator`, the hand
//!   the scripted operator uses).
//! - `slave hir train --data data.csv --states 2..12 --restarts 5 --seed S --out model.toml
//!   --bic-csv bic.csv` sweeps the number of states (inclusive range; `8` or `2..=12` work too),
//!   prints the BIC table, writes it as CSV (`n_states,log_likelihood,kappa,bic,iterations,fit_s`)
//!   and saves the BIC-optimal model (TOML, or JSON for a `.json` name) with the command in its header;
//!   `--plot-svg fig.svg` also draws the BIC curve and the chosen Gaussians over the data.
//! - `slave hir decode --model model.toml --data data.csv --out decoded.csv` decodes every sequence
//!   online (through the model's feature pipeline, as the live session does) and writes
//!   `seq_id,t_s,state,sector_deg,posterior,change`; when the data has a `label` column it prints
//!   the metrics of `hir::metrics`: Viterbi state accuracy, committed-intention accuracy (settled
//!   and strict), latency from sector entry (median, p90), missed changes, false changes per
//!   minute with the matching window, precision and recall.
//!
//! `train` fits the model to the observations of the feature pipeline (`--features direction`
//! by default: the force direction at a fixed magnitude; pushes only, split at releases) and
//! stores the pipeline in the model file.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::{Parser, Subcommand};
use hir::baum_welch::TrainOptions;
use hir::bic::{select_by_bic, BicSelection};
use hir::csv_io::{write_decoded_csv, write_force_csv, DecodedRow, RecordedSequence};
use hir::features::{FeatureKind, FeatureOptions, FeaturePipeline};
use hir::metrics::{evaluate, DecodeMetrics, MetricOptions, ScoredSequence};
use hir::online::{DecodedSequence, DecoderOptions, OnlineDecoder, StartDistribution};
use hir::sectors::NO_INTENTION;
use hir::GaussianHmm;
use operator_model::generator::{GeneratorOptions, GeneratorPreset, HumanOptions};
use report::hir_figure::write_hir_figure;

/// Arguments of the `hir` subcommand.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// What to do.
    #[command(subcommand)]
    pub command: HirCommand,
}

/// The `hir` tools.
#[derive(Debug, Subcommand)]
pub enum HirCommand {
    /// Generate synthetic operator force sequences with ground-truth intentions.
    Generate(GenerateArgs),
    /// Train Gaussian HMMs over a range of state counts and keep the BIC-optimal one.
    Train(TrainArgs),
    /// Decode force sequences online with a trained model.
    Decode(DecodeArgs),
}

/// The generator presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Preset {
    /// Human-like hand: smooth turns, dips, overshoot, drift, coloured noise, tremor, pauses.
    Human,
    /// Jumps between sectors at a constant push with white noise (exactly a Gaussian HMM).
    Jump,
}

/// Options of `hir generate`.
#[derive(Debug, Parser)]
pub struct GenerateArgs {
    /// Which operator model.
    #[arg(long, value_enum, default_value = "human")]
    pub preset: Preset,
    /// Output CSV file.
    #[arg(long)]
    pub out: PathBuf,
    /// Number of sequences.
    #[arg(long, default_value_t = 8)]
    pub sequences: usize,
    /// Samples per sequence.
    #[arg(long, default_value_t = 1500)]
    pub samples: usize,
    /// Random seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Number of intention sectors.
    #[arg(long, default_value_t = 8)]
    pub sectors: usize,
    /// Sample rate (Hz).
    #[arg(long, default_value_t = 50.0)]
    pub rate_hz: f64,
    /// Half angle of the intention fan (deg).
    #[arg(long, default_value_t = 40.0)]
    pub fan_half_angle_deg: f64,
    /// Jump preset: push magnitude (N).
    #[arg(long, default_value_t = 10.0)]
    pub force_n: f64,
    /// Jump preset: noise along the push direction (N, standard deviation).
    #[arg(long, default_value_t = 1.0)]
    pub radial_sigma_n: f64,
    /// Jump preset: noise across the push direction (N, standard deviation).
    #[arg(long, default_value_t = 0.5)]
    pub tangential_sigma_n: f64,
    /// Jump preset: mean time an intention is held (s).
    #[arg(long, default_value_t = 2.0)]
    pub mean_dwell_s: f64,
    /// Jump preset: duration of the direction sweep after a switch (s); 0 = jump.
    #[arg(long, default_value_t = 0.0)]
    pub transition_s: f64,
    /// Human preset: constant bias of every push direction (deg, left positive).
    #[arg(long, default_value_t = 0.0)]
    pub direction_bias_deg: f64,
    /// Human preset: direction wobble of a held push (deg, standard deviation).
    #[arg(long)]
    pub angle_noise_deg: Option<f64>,
}

impl GenerateArgs {
    /// The preset these options describe.
    pub fn preset(&self) -> GeneratorPreset {
        match self.preset {
            Preset::Jump => GeneratorPreset::Jump(GeneratorOptions {
                n_sequences: self.sequences,
                samples_per_sequence: self.samples,
                sample_rate_hz: self.rate_hz,
                n_sectors: self.sectors,
                fan_half_angle_rad: self.fan_half_angle_deg.to_radians(),
                force_magnitude_n: self.force_n,
                radial_sigma_n: self.radial_sigma_n,
                tangential_sigma_n: self.tangential_sigma_n,
                mean_dwell_s: self.mean_dwell_s,
                transition_s: self.transition_s,
            }),
            Preset::Human => {
                let mut o = HumanOptions {
                    n_sequences: self.sequences,
                    samples_per_sequence: self.samples,
                    sample_rate_hz: self.rate_hz,
                    n_sectors: self.sectors,
                    fan_half_angle_rad: self.fan_half_angle_deg.to_radians(),
                    ..HumanOptions::default()
                };
                o.hand.direction_bias_rad = self.direction_bias_deg.to_radians();
                if let Some(a) = self.angle_noise_deg {
                    o.hand.angle_noise_rad = a.to_radians();
                }
                GeneratorPreset::Human(Box::new(o))
            }
        }
    }
}

fn run_generate(a: GenerateArgs) -> anyhow::Result<()> {
    let seqs = a
        .preset()
        .generate(a.seed)
        .context("generating operator data")?;
    write_force_csv(&a.out, &seqs)?;
    let total: usize = seqs.iter().map(|s| s.labels.len()).sum();
    let changes: usize = seqs
        .iter()
        .map(|s| s.labels.windows(2).filter(|w| w[0] != w[1]).count())
        .sum();
    println!(
        "wrote {}: {:?} preset, {} sequences, {total} samples, {changes} label changes (seed {})",
        a.out.display(),
        a.preset,
        seqs.len(),
        a.seed
    );
    Ok(())
}

/// Options of `hir train`.
#[derive(Debug, Parser)]
pub struct TrainArgs {
    /// Input: a force CSV (`seq_id,t_s,f1_n,f2_n[,label]`) or a session recording (`.mcap`: the
    /// operator commands the slave used); repeat for several files.
    #[arg(long, required = true)]
    pub data: Vec<PathBuf>,
    /// State counts to try: `A..B` (inclusive), `A..=B` or a single number.
    #[arg(long, default_value = "2..12", value_parser = parse_state_range)]
    pub states: StateRange,
    /// Initialisations per state count (restart 0: fan-sector means; others: k-means++).
    #[arg(long, default_value_t = 5)]
    pub restarts: usize,
    /// Seed of the k-means++ restarts.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output model file (`.toml`, or `.json`).
    #[arg(long)]
    pub out: PathBuf,
    /// Optional BIC table CSV.
    #[arg(long)]
    pub bic_csv: Option<PathBuf>,
    /// Baum-Welch iteration cap per restart.
    #[arg(long, default_value_t = 300)]
    pub max_iterations: usize,
    /// Convergence tolerance on the relative log-likelihood change.
    #[arg(long, default_value_t = 1e-7)]
    pub tolerance: f64,
    /// Half angle of the intention fan (deg).
    #[arg(long, default_value_t = 40.0)]
    pub fan_half_angle_deg: f64,
    /// Optional SVG with the BIC curve (cf. Fig. 3b) and the chosen model over the data (cf. Fig. 4b).
    #[arg(long)]
    pub plot_svg: Option<PathBuf>,
    /// Extra text for the model file header (e.g. how the training data was made).
    #[arg(long)]
    pub comment: Option<String>,
    /// Observation of a push: `direction` (magnitude-invariant) or `raw` forces.
    #[arg(long, value_enum, default_value = "direction")]
    pub features: FeatureArg,
}

/// The observation the feature pipeline makes of a push.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FeatureArg {
    /// The force direction at a fixed magnitude.
    Direction,
    /// The raw force.
    Raw,
}

impl FeatureArg {
    /// The pipeline options.
    pub fn options(self) -> FeatureOptions {
        match self {
            Self::Direction => FeatureOptions::default(),
            Self::Raw => FeatureOptions {
                kind: FeatureKind::Raw,
                ..FeatureOptions::default()
            },
        }
    }
}

/// Options of `hir decode`.
#[derive(Debug, Parser)]
pub struct DecodeArgs {
    /// Model file written by `hir train`.
    #[arg(long)]
    pub model: PathBuf,
    /// Input: a force CSV (`seq_id,t_s,f1_n,f2_n[,label]`) or a session recording (`.mcap`;
    /// scored when it has the simulation's intention truth).
    #[arg(long)]
    pub data: PathBuf,
    /// Output CSV (`seq_id,t_s,state,sector_deg,posterior,change`).
    #[arg(long)]
    pub out: PathBuf,
    /// Filtered posterior a new intention must reach.
    #[arg(long, default_value_t = DecoderOptions::default().enter_posterior)]
    pub enter_posterior: f64,
    /// Filtered posterior the committed intention must have fallen to.
    #[arg(long, default_value_t = DecoderOptions::default().exit_posterior)]
    pub exit_posterior: f64,
    /// Consecutive samples before a change fires.
    #[arg(long, default_value_t = DecoderOptions::default().dwell_samples)]
    pub dwell_samples: u32,
    /// Raw force below which the stick counts as released (N; default: the model's pipeline).
    #[arg(long)]
    pub deadband_n: Option<f64>,
    /// Largest turn rate of the force direction at which a change may commit (deg/s).
    #[arg(long)]
    pub max_turn_rate_deg_s: Option<f64>,
    /// Start each sequence from the model's `pi` instead of a uniform distribution.
    #[arg(long)]
    pub start_from_model_pi: bool,
    /// Angular hysteresis between neighbouring sectors (deg; 0: off).
    #[arg(long, default_value_t = DecoderOptions::default().boundary_margin_rad.to_degrees())]
    pub boundary_margin_deg: f64,
    /// Adapt A and B online while decoding (paper Algorithm 1; `hir::adapt`); the adaptation
    /// carries over from one sequence to the next, as over one operator's session.
    #[arg(long)]
    pub adapt: bool,
    /// With `--adapt`: weight of the trained model per state, samples.
    #[arg(long, default_value_t = hir::AdaptOptions::default().prior_samples)]
    pub adapt_prior_samples: f64,
    /// With `--adapt`: memory of a state, samples (exponential forgetting beyond it).
    #[arg(long, default_value_t = hir::AdaptOptions::default().memory_samples)]
    pub adapt_memory_samples: f64,
    /// With `--adapt`: leave A as trained (adapt the emissions B only).
    #[arg(long)]
    pub adapt_emissions_only: bool,
    /// Matching window: a change detected later than this after sector entry is a false change (s).
    #[arg(long, default_value_t = MetricOptions::default().max_latency_s)]
    pub max_latency_s: f64,
    /// Transition allowance of the settled committed accuracy after sector entry (s).
    #[arg(long, default_value_t = MetricOptions::default().settle_s)]
    pub settle_s: f64,
}

/// An inclusive range of state counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StateRange {
    /// Smallest state count.
    pub first: usize,
    /// Largest state count (inclusive).
    pub last: usize,
}

/// Parses `A..B` / `A..=B` (both inclusive) or `N`.
pub fn parse_state_range(s: &str) -> Result<StateRange, String> {
    let num = |t: &str| {
        t.trim()
            .parse::<usize>()
            .map_err(|_| format!("`{t}` is not a state count in `{s}`"))
    };
    let (first, last) = if let Some((a, b)) = s.split_once("..=") {
        (num(a)?, num(b)?)
    } else if let Some((a, b)) = s.split_once("..") {
        (num(a)?, num(b)?)
    } else {
        let n = num(s)?;
        (n, n)
    };
    if first == 0 || first > last {
        return Err(format!("state range `{s}` must satisfy 1 <= first <= last"));
    }
    Ok(StateRange { first, last })
}

/// Runs the `hir` subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        HirCommand::Generate(a) => run_generate(a),
        HirCommand::Train(a) => run_train(a),
        HirCommand::Decode(a) => run_decode(a),
    }
}

/// The training observations of recorded sequences: the pipeline's runs of pushes.
fn observations(
    seqs: &[RecordedSequence],
    features: FeatureOptions,
) -> anyhow::Result<Vec<Vec<[f64; 2]>>> {
    let pipeline = FeaturePipeline::new(features)?;
    Ok(seqs
        .iter()
        .flat_map(|s| pipeline.observation_runs(&s.forces_n, 10))
        .collect())
}

fn run_train(a: TrainArgs) -> anyhow::Result<()> {
    let mut data = Vec::new();
    for path in &a.data {
        let seqs = super::hir_data::read_force_data(path)?;
        if seqs.is_empty() {
            bail!("{}: no data rows", path.display());
        }
        data.extend(seqs);
    }
    let files = a
        .data
        .iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(", ");
    let features = a.features.options();
    let seqs = observations(&data, features)?;
    if seqs.is_empty() {
        bail!("{files}: no pushes in the data");
    }
    let options = TrainOptions {
        max_iterations: a.max_iterations,
        tolerance: a.tolerance,
        restarts: a.restarts,
        seed: a.seed,
        fan_half_angle_rad: a.fan_half_angle_deg.to_radians(),
        ..TrainOptions::default()
    };
    let n_values = a.states.last - a.states.first + 1;
    let bar = indicatif::ProgressBar::new((n_values * a.restarts.max(1)) as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} fits {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let sel = select_by_bic(
        &seqs,
        a.states.first..=a.states.last,
        &options,
        &mut |n, r| {
            bar.set_message(format!("N = {n}, restart {r}"));
            bar.inc(1);
        },
    );
    bar.finish_and_clear();
    let sel = sel.context("training")?;
    print_bic_table(&sel);
    if let Some(path) = &a.bic_csv {
        write_bic_csv(path, &sel)?;
    }
    let model = sel.best.model.clone().with_features(features);
    if let Some(path) = &a.plot_svg {
        let all: Vec<[f64; 2]> = seqs.iter().flatten().copied().collect();
        write_hir_figure(path, &sel.rows, &model, &all)?;
        println!("figure written to {}", path.display());
    }
    let command = recorded_command(std::env::args().skip(1));
    let n_samples: usize = seqs.iter().map(Vec::len).sum();
    let comment = format!(
        "Gaussian HMM for human intention recognition (slave::hir), chosen by BIC: N = {}.\n\
         Produced by: {}\n\
         Training data: {} ({} sequences, {} push runs, {n_samples} observed samples, {:?} features); log-likelihood {:.3}.",
        sel.best_n_states,
        command,
        files,
        data.len(),
        seqs.len(),
        features.kind,
        sel.best.log_likelihood
    );
    let comment = match &a.comment {
        Some(extra) => format!("{comment}\n{extra}"),
        None => comment,
    };
    model.save_with_comment(&a.out, Some(&comment))?;
    println!(
        "chosen N = {} (minimum BIC); {} iterations, converged: {}; model written to {}",
        sel.best_n_states,
        sel.best.iterations,
        sel.best.converged,
        a.out.display()
    );
    Ok(())
}

/// The command line as recorded in the model header: program shown as `slave`, the `--comment`
/// option left out (its text follows in the header), arguments with spaces single-quoted.
fn recorded_command(args: impl Iterator<Item = String>) -> String {
    let mut out = vec!["slave".to_string()];
    let mut skip_next = false;
    for a in args {
        if std::mem::take(&mut skip_next) {
            continue;
        }
        if a == "--comment" {
            skip_next = true;
            continue;
        }
        if a.starts_with("--comment=") {
            continue;
        }
        out.push(if a.contains(char::is_whitespace) {
            format!("'{a}'")
        } else {
            a
        });
    }
    out.join(" ")
}

fn print_bic_table(sel: &BicSelection) {
    println!(
        "{:>8} {:>16} {:>6} {:>16} {:>10} {:>8}",
        "n_states", "log_likelihood", "kappa", "bic", "iterations", "fit_s"
    );
    for r in &sel.rows {
        let mark = if r.n_states == sel.best_n_states {
            "  <- min"
        } else {
            ""
        };
        println!(
            "{:>8} {:>16.3} {:>6} {:>16.3} {:>10} {:>8.2}{mark}",
            r.n_states, r.log_likelihood, r.kappa, r.bic, r.iterations, r.fit_s
        );
    }
}

fn write_bic_csv(path: &std::path::Path, sel: &BicSelection) -> anyhow::Result<()> {
    let mut w = std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?,
    );
    writeln!(w, "n_states,log_likelihood,kappa,bic,iterations,fit_s")?;
    for r in &sel.rows {
        writeln!(
            w,
            "{},{:.6},{},{:.6},{},{:.4}",
            r.n_states, r.log_likelihood, r.kappa, r.bic, r.iterations, r.fit_s
        )?;
    }
    w.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Sample rate estimated from the time stamps (falls back to 50 Hz).
fn sample_rate_hz(data: &[RecordedSequence]) -> f64 {
    data.iter()
        .find(|s| s.t_s.len() > 1)
        .map(|s| (s.t_s.len() - 1) as f64 / (s.t_s[s.t_s.len() - 1] - s.t_s[0]))
        .filter(|r| r.is_finite() && *r > 0.0)
        .unwrap_or(50.0)
}

fn run_decode(a: DecodeArgs) -> anyhow::Result<()> {
    let model = GaussianHmm::load(&a.model)?;
    let data = super::hir_data::read_force_data(&a.data)?;
    let rate_hz = sample_rate_hz(&data);
    let defaults = DecoderOptions::default();
    let options = DecoderOptions {
        start: if a.start_from_model_pi {
            StartDistribution::ModelPi
        } else {
            StartDistribution::Uniform
        },
        enter_posterior: a.enter_posterior,
        exit_posterior: a.exit_posterior,
        dwell_samples: a.dwell_samples,
        max_turn_rate_rad_per_s: a
            .max_turn_rate_deg_s
            .map_or(defaults.max_turn_rate_rad_per_s, f64::to_radians),
        sample_rate_hz: rate_hz,
        boundary_margin_rad: a.boundary_margin_deg.to_radians(),
        adaptation: a.adapt.then(|| hir::AdaptOptions {
            prior_samples: a.adapt_prior_samples,
            memory_samples: a.adapt_memory_samples,
            update_transitions: !a.adapt_emissions_only,
            ..Default::default()
        }),
    };
    let mut features = *model.features();
    if let Some(d) = a.deadband_n {
        features.deadband_n = d;
        features.press_n = features.press_n.max(d);
    }
    let mut decoder = OnlineDecoder::with_features(&model, options, features)?;
    let mut rows = Vec::with_capacity(data.iter().map(|s| s.t_s.len()).sum());
    let mut decoded: Vec<DecodedSequence> = Vec::with_capacity(data.len());
    for seq in &data {
        let d = decoder.decode_sequence(&seq.forces_n);
        for (t, &t_s) in seq.t_s.iter().enumerate() {
            let state = d.states[t];
            rows.push(DecodedRow {
                seq_id: seq.seq_id,
                t_s,
                state,
                sector_deg: model.sector_angle_rad(state).unwrap_or(0.0).to_degrees(),
                posterior: d.posteriors[t],
                change: d.events.iter().any(|e| e.0 == t),
            });
        }
        decoded.push(d);
    }
    write_decoded_csv(&a.out, &rows)?;
    if let Some(st) = decoder.adaptation_stats() {
        println!(
            "adaptation: {} emission updates, {} updates of A, {} checks, {} rollbacks, last window gain {:.4} nats/sample, largest mean shift {:.3} N",
            st.emission_updates,
            st.transition_updates,
            st.checks,
            st.rollbacks,
            st.last_gain_nats_per_sample,
            st.max_mean_shift_n
        );
    }
    let n_events: usize = decoded.iter().map(|d| d.events.len()).sum();
    println!(
        "decoded {} sequences, {} samples with a {}-state model ({:?} features, deadband {} N, press {} N); {n_events} change events; written to {}",
        data.len(),
        rows.len(),
        model.n_states(),
        features.kind,
        features.deadband_n,
        features.press_n,
        a.out.display()
    );
    if data.iter().all(|s| s.labels.is_some()) && !data.is_empty() {
        let scored: Vec<ScoredSequence<'_>> = data
            .iter()
            .zip(&decoded)
            .map(|(s, d)| ScoredSequence::of(s.labels.as_deref().unwrap_or(&[]), &s.forces_n, d))
            .collect();
        let max_label = data
            .iter()
            .flat_map(|s| s.labels.iter().flatten())
            .copied()
            .filter(|&l| l != NO_INTENTION)
            .max()
            .unwrap_or(0);
        if max_label + 1 != model.n_states() {
            println!(
                "note: labels use {} sectors but the model has {} states; accuracy compares indices",
                max_label + 1,
                model.n_states()
            );
        }
        let metric_options = MetricOptions {
            sample_rate_hz: rate_hz,
            max_latency_s: a.max_latency_s,
            settle_s: a.settle_s,
            n_sectors: max_label + 1,
            fan_half_angle_rad: model.fan_half_angle_rad(),
            deadband_n: features.deadband_n,
        };
        print_metrics(&evaluate(&scored, &metric_options), &metric_options);
    }
    Ok(())
}

/// Prints the metrics (definitions: `hir::metrics`).
pub fn print_metrics(m: &DecodeMetrics, o: &MetricOptions) {
    let ms = |v: Option<f64>| v.map_or("n/a".to_string(), |s| format!("{:.0} ms", s * 1e3));
    println!(
        "Viterbi state accuracy (pushed samples): {:.2} % ({} samples, {:.2} min)",
        m.state_accuracy * 100.0,
        m.samples,
        m.duration_min
    );
    println!(
        "committed-intention accuracy: settled {:.2} % (transitions left out: decision .. sector entry + {:.0} ms), strict {:.2} %",
        m.committed_accuracy_settled * 100.0,
        o.settle_s * 1e3,
        m.committed_accuracy_strict * 100.0
    );
    println!(
        "intention changes: {} true, {} detected, {} missed ({:.2} %); latency from sector entry median {}, p90 {}",
        m.true_changes,
        m.detected,
        m.missed,
        m.missed_fraction() * 100.0,
        ms(m.median_latency_s),
        ms(m.p90_latency_s)
    );
    println!(
        "false changes: {} of {} events in {:.2} min = {:.2} /min (matching window: decision .. sector entry + {:.0} ms); precision {:.3}, recall {:.3}",
        m.false_changes,
        m.events,
        m.duration_min,
        m.false_changes_per_min,
        o.max_latency_s * 1e3,
        m.precision(),
        m.recall()
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use hir::csv_io::write_force_csv;
    use operator_model::generator::{generate, GeneratorOptions};

    #[derive(Debug, Parser)]
    struct TestCli {
        #[command(subcommand)]
        command: HirCommand,
    }

    fn run_cli(args: &[&str]) -> anyhow::Result<()> {
        let cli = TestCli::try_parse_from(std::iter::once("hir").chain(args.iter().copied()))?;
        run(Args {
            command: cli.command,
        })
    }

    /// Jump-preset data (4 sequences of 600 samples, seed 3) written to `path`.
    fn generate_data(path: &str) {
        let options = GeneratorOptions {
            n_sequences: 4,
            samples_per_sequence: 600,
            sample_rate_hz: 50.0,
            n_sectors: 8,
            fan_half_angle_rad: 40f64.to_radians(),
            force_magnitude_n: 10.0,
            radial_sigma_n: 1.0,
            tangential_sigma_n: 0.5,
            mean_dwell_s: 2.0,
            transition_s: 0.0,
        };
        let seqs = generate(&options, 3).unwrap();
        write_force_csv(std::path::Path::new(path), &seqs).unwrap();
    }

    #[test]
    fn generate_train_decode_round_trip_through_real_files() {
        let dir = tempfile::tempdir().unwrap();
        let p = |n: &str| dir.path().join(n).to_string_lossy().into_owned();
        let (data, model, bic, out) = (
            p("data.csv"),
            p("model.toml"),
            p("bic.csv"),
            p("decoded.csv"),
        );
        generate_data(&data);
        run_cli(&[
            "train",
            "--data",
            &data,
            "--states",
            "7..9",
            "--restarts",
            "1",
            "--seed",
            "3",
            "--out",
            &model,
            "--bic-csv",
            &bic,
            "--comment",
            "test data",
        ])
        .unwrap();
        let m = GaussianHmm::load(&model).unwrap();
        let header = std::fs::read_to_string(&model).unwrap();
        assert!(
            header.starts_with("# Gaussian HMM") && header.contains("# test data"),
            "{header}"
        );
        let bic_text = std::fs::read_to_string(&bic).unwrap();
        let lines: Vec<&str> = bic_text.lines().collect();
        assert_eq!(
            lines[0],
            "n_states,log_likelihood,kappa,bic,iterations,fit_s"
        );
        assert_eq!(lines.len(), 4);
        let rows: Vec<(usize, usize, f64)> = lines[1..]
            .iter()
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                (
                    f[0].parse().unwrap(),
                    f[2].parse().unwrap(),
                    f[3].parse().unwrap(),
                )
            })
            .collect();
        assert_eq!(
            rows.iter().map(|r| (r.0, r.1)).collect::<Vec<_>>(),
            vec![(7, 83), (8, 103), (9, 125)]
        );
        let min = rows.iter().min_by(|a, b| a.2.total_cmp(&b.2)).unwrap();
        assert_eq!(m.n_states(), min.0, "the saved model is the BIC minimum");
        run_cli(&["decode", "--model", &model, "--data", &data, "--out", &out]).unwrap();
        let decoded = std::fs::read_to_string(&out).unwrap();
        assert_eq!(
            decoded.lines().next(),
            Some("seq_id,t_s,state,sector_deg,posterior,change")
        );
        assert_eq!(decoded.lines().count(), 2401);
        assert!(
            decoded.lines().skip(1).any(|l| l.ends_with(",1")),
            "some change events"
        );
    }

    /// A session recording as the slave writes it (meta, the operator commands it used, and the
    /// simulation's intention truth), trained on and decoded like a CSV.
    #[test]
    fn train_and_decode_from_a_session_recording() {
        use shared::record::{IntentionTruthRec, OperatorCommandRec, Record, SessionMeta};
        use shared::scenario::{Bounds, Pose};
        let dir = tempfile::tempdir().unwrap();
        let rec_path = dir.path().join("run.mcap");
        let human = operator_model::generator::HumanOptions {
            n_sequences: 2,
            samples_per_sequence: 1500,
            ..Default::default()
        };
        let seqs = operator_model::generator::generate_human(&human, 5).unwrap();
        let mut w = hsc_record::McapRecorder::create(&rec_path).unwrap();
        let pose = Pose {
            x: 0.0,
            y: 0.0,
            theta: 0.0,
        };
        let meta = SessionMeta {
            writer: "sim".into(),
            case_id: 1,
            seed: 5,
            delay_fwd_ms: 0.0,
            delay_back_ms: 0.0,
            rate_hz: 50.0,
            vehicle: shared::vehicle::VehicleParams::default(),
            bounds: Bounds {
                x_min: -25.0,
                x_max: 25.0,
                y_min: -25.0,
                y_max: 25.0,
            },
            start: pose,
            goal: pose,
            middle_goals: vec![],
            obstacles: vec![],
            revealed_at_t0: vec![],
            t0_s: None,
        };
        w.write(0, &Record::Meta(Box::new(meta))).unwrap();
        // The two sequences back to back, 100 sequence numbers apart (an outage).
        for (k, s) in seqs.iter().enumerate() {
            for (t, (f, l)) in s.forces_n.iter().zip(&s.labels).enumerate() {
                let seq = (k * 1600 + t) as u64;
                let t_s = seq as f64 * 0.02;
                let ns = seq * 20_000_000;
                w.write(
                    ns,
                    &Record::IntentionTruth(IntentionTruthRec {
                        t_s,
                        stamp_ns: ns,
                        seq,
                        sector: if *l == hir::sectors::NO_INTENTION {
                            shared::messages::INTENTION_NONE
                        } else {
                            *l as u32
                        },
                    }),
                )
                .unwrap();
                w.write(
                    ns,
                    &Record::Operator(OperatorCommandRec {
                        t_s,
                        seq,
                        f1_n: f[0],
                        f2_n: f[1],
                        ..OperatorCommandRec::default()
                    }),
                )
                .unwrap();
            }
        }
        w.finish().unwrap();
        let read = super::super::hir_data::read_force_data(&rec_path).unwrap();
        assert_eq!(read.len(), 2);
        assert_eq!(read[1].forces_n, seqs[1].forces_n);
        assert_eq!(read[1].labels.as_ref(), Some(&seqs[1].labels));
        let p = |n: &str| dir.path().join(n).to_string_lossy().into_owned();
        let (model, out) = (p("model.toml"), p("decoded.csv"));
        let data = rec_path.to_string_lossy().into_owned();
        run_cli(&[
            "train",
            "--data",
            &data,
            "--states",
            "8",
            "--restarts",
            "1",
            "--out",
            &model,
        ])
        .unwrap();
        let m = GaussianHmm::load(&model).unwrap();
        assert_eq!(m.n_states(), 8);
        let header = std::fs::read_to_string(&model).unwrap();
        assert!(header.contains("run.mcap (2 sequences"), "{header}");
        run_cli(&["decode", "--model", &model, "--data", &data, "--out", &out]).unwrap();
        assert_eq!(std::fs::read_to_string(&out).unwrap().lines().count(), 3001);
        // A recording without operator commands is refused, naming the file.
        let empty = dir.path().join("empty.mcap");
        let mut w = hsc_record::McapRecorder::create(&empty).unwrap();
        w.finish().unwrap();
        let e =
            run_cli(&["train", "--data", &empty.to_string_lossy(), "--out", &model]).unwrap_err();
        assert!(format!("{e:#}").contains("empty.mcap"), "{e:#}");
    }

    #[test]
    fn bad_inputs_fail_with_file_and_line() {
        let dir = tempfile::tempdir().unwrap();
        let data = dir.path().join("bad.csv");
        std::fs::write(&data, "seq_id,t_s,f1_n,f2_n\n0,0.0,10,1\n0,0.02,ten,1\n").unwrap();
        let model = dir.path().join("m.toml");
        let e = run_cli(&[
            "train",
            "--data",
            data.to_str().unwrap(),
            "--states",
            "2",
            "--out",
            model.to_str().unwrap(),
        ])
        .unwrap_err();
        let msg = format!("{e:#}");
        assert!(msg.contains("bad.csv:3") && msg.contains("f1_n"), "{msg}");
        assert!(!model.exists());
        assert!(
            run_cli(&["train", "--data", "x.csv", "--states", "0..3", "--out", "m.toml"]).is_err()
        );
        let e = run_cli(&[
            "decode",
            "--model",
            "missing.toml",
            "--data",
            "x.csv",
            "--out",
            "o.csv",
        ])
        .unwrap_err();
        assert!(format!("{e:#}").contains("missing.toml"));
    }

    #[test]
    fn recorded_command_drops_the_comment_and_quotes_spaces() {
        let args = [
            "hir",
            "train",
            "--comment",
            "x y",
            "--out",
            "a b.toml",
            "--comment=z",
        ]
        .map(String::from);
        assert_eq!(
            recorded_command(args.into_iter()),
            "slave hir train --out 'a b.toml'"
        );
    }

    #[test]
    fn state_ranges_parse_inclusively_and_reject_nonsense() {
        assert_eq!(
            parse_state_range("2..12"),
            Ok(StateRange { first: 2, last: 12 })
        );
        assert_eq!(
            parse_state_range("2..=12"),
            Ok(StateRange { first: 2, last: 12 })
        );
        assert_eq!(parse_state_range("8"), Ok(StateRange { first: 8, last: 8 }));
        assert!(parse_state_range("0..3").is_err());
        assert!(parse_state_range("5..3").is_err());
        assert!(parse_state_range("a..3").is_err());
        assert!(parse_state_range("").is_err());
    }
}
