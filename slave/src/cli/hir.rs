//! The `hir` subcommand of the `slave` binary: human intention recognition tools. (Synthetic
//! training data come from the operator side's `hir-generate` binary: the vehicle binary does not
//! carry the operator model.)
//!
//! - `slave hir train --data data.csv --states 2..12 --restarts 5 --seed S --out model.toml
//!   --bic-csv bic.csv` sweeps the number of states (inclusive range; `8` or `2..=12` work too),
//!   prints the BIC table, writes it as CSV (`n_states,log_likelihood,kappa,bic,iterations,fit_s`)
//!   and saves the BIC-optimal model (TOML, or JSON for a `.json` name) with the command in its header;
//!   `--plot-svg fig.svg` also draws the BIC curve and the chosen Gaussians over the data.
//! - `slave hir decode --model model.toml --data data.csv --out decoded.csv` decodes every sequence
//!   online and writes `seq_id,t_s,state,sector_deg,posterior,change`; when the data has a `label`
//!   column it prints per-sample accuracy, change-detection latency (median, p90) and false triggers
//!   per minute.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::{Parser, Subcommand};
use hir::baum_welch::TrainOptions;
use hir::bic::{select_by_bic, BicSelection};
use hir::csv_io::{read_force_csv, write_decoded_csv, DecodedRow, RecordedSequence};
use hir::metrics::{evaluate, DecodeMetrics, ScoredSequence};
use hir::online::{DecoderOptions, OnlineDecoder, StartDistribution};
use hir::GaussianHmm;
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
    /// Train Gaussian HMMs over a range of state counts and keep the BIC-optimal one.
    Train(TrainArgs),
    /// Decode force sequences online with a trained model.
    Decode(DecodeArgs),
}

/// Options of `hir train`.
#[derive(Debug, Parser)]
pub struct TrainArgs {
    /// Input CSV (`seq_id,t_s,f1_n,f2_n[,label]`).
    #[arg(long)]
    pub data: PathBuf,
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
}

/// Options of `hir decode`.
#[derive(Debug, Parser)]
pub struct DecodeArgs {
    /// Model file written by `hir train`.
    #[arg(long)]
    pub model: PathBuf,
    /// Input CSV (`seq_id,t_s,f1_n,f2_n[,label]`).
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
    /// Force magnitude below which no intention is read (N).
    #[arg(long, default_value_t = DecoderOptions::default().deadband_n)]
    pub deadband_n: f64,
    /// Start each sequence from the model's `pi` instead of a uniform distribution.
    #[arg(long)]
    pub start_from_model_pi: bool,
    /// A change detected later than this after the true change counts as a false trigger (s).
    #[arg(long, default_value_t = 1.0)]
    pub max_latency_s: f64,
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
        HirCommand::Train(a) => run_train(a),
        HirCommand::Decode(a) => run_decode(a),
    }
}

fn forces(seqs: &[RecordedSequence]) -> Vec<Vec<[f64; 2]>> {
    seqs.iter().map(|s| s.forces_n.clone()).collect()
}

fn run_train(a: TrainArgs) -> anyhow::Result<()> {
    let data = read_force_csv(&a.data)?;
    if data.is_empty() {
        bail!("{}: no data rows", a.data.display());
    }
    let seqs = forces(&data);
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
    if let Some(path) = &a.plot_svg {
        let all: Vec<[f64; 2]> = seqs.iter().flatten().copied().collect();
        write_hir_figure(path, &sel.rows, &sel.best.model, &all)?;
        println!("figure written to {}", path.display());
    }
    let command = recorded_command(std::env::args().skip(1));
    let n_samples: usize = seqs.iter().map(Vec::len).sum();
    let comment = format!(
        "Gaussian HMM for human intention recognition (slave::hir), chosen by BIC: N = {}.\n\
         Produced by: {}\n\
         Training data: {} ({} sequences, {n_samples} samples); log-likelihood {:.3}.",
        sel.best_n_states,
        command,
        a.data.display(),
        seqs.len(),
        sel.best.log_likelihood
    );
    let comment = match &a.comment {
        Some(extra) => format!("{comment}\n{extra}"),
        None => comment,
    };
    sel.best.model.save_with_comment(&a.out, Some(&comment))?;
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

/// A change event as `(sample index, new sector)`.
type ChangeAt = (usize, usize);

fn run_decode(a: DecodeArgs) -> anyhow::Result<()> {
    let model = GaussianHmm::load(&a.model)?;
    let data = read_force_csv(&a.data)?;
    let options = DecoderOptions {
        start: if a.start_from_model_pi {
            StartDistribution::ModelPi
        } else {
            StartDistribution::Uniform
        },
        enter_posterior: a.enter_posterior,
        exit_posterior: a.exit_posterior,
        dwell_samples: a.dwell_samples,
        deadband_n: a.deadband_n,
    };
    let mut decoder = OnlineDecoder::new(&model, options)?;
    let mut rows = Vec::with_capacity(data.iter().map(|s| s.t_s.len()).sum());
    let mut decoded: Vec<(Vec<usize>, Vec<ChangeAt>)> = Vec::with_capacity(data.len());
    for seq in &data {
        decoder.reset();
        let mut states = Vec::with_capacity(seq.t_s.len());
        let mut events = Vec::new();
        for (t, (&t_s, f)) in seq.t_s.iter().zip(&seq.forces_n).enumerate() {
            let step = decoder.step(f[0], f[1]);
            states.push(step.state);
            if let Some(c) = step.change {
                events.push((t, c.to));
            }
            rows.push(DecodedRow {
                seq_id: seq.seq_id,
                t_s,
                state: step.state,
                sector_deg: step.sector_angle_rad.to_degrees(),
                posterior: step.posterior,
                change: step.change.is_some(),
            });
        }
        decoded.push((states, events));
    }
    write_decoded_csv(&a.out, &rows)?;
    let n_events: usize = decoded.iter().map(|d| d.1.len()).sum();
    println!(
        "decoded {} sequences, {} samples with a {}-state model; {n_events} change events; written to {}",
        data.len(),
        rows.len(),
        model.n_states(),
        a.out.display()
    );
    if data.iter().all(|s| s.labels.is_some()) && !data.is_empty() {
        let scored: Vec<ScoredSequence<'_>> = data
            .iter()
            .zip(&decoded)
            .map(|(s, d)| ScoredSequence {
                labels: s.labels.as_deref().unwrap_or(&[]),
                decoded: &d.0,
                events: &d.1,
            })
            .collect();
        let max_label = data
            .iter()
            .flat_map(|s| s.labels.iter().flatten())
            .copied()
            .max()
            .unwrap_or(0);
        if max_label + 1 != model.n_states() {
            println!(
                "note: labels use {} sectors but the model has {} states; accuracy compares indices",
                max_label + 1,
                model.n_states()
            );
        }
        print_metrics(&evaluate(&scored, sample_rate_hz(&data), a.max_latency_s));
    }
    Ok(())
}

fn print_metrics(m: &DecodeMetrics) {
    let ms = |v: Option<f64>| v.map_or("n/a".to_string(), |s| format!("{:.0} ms", s * 1e3));
    println!(
        "per-sample sector accuracy: {:.2} % ({} samples)",
        m.accuracy * 100.0,
        m.samples
    );
    println!(
        "intention changes: {} true, {} detected ({:.1} %), latency median {}, p90 {}",
        m.true_changes,
        m.detected,
        if m.true_changes > 0 {
            100.0 * m.detected as f64 / m.true_changes as f64
        } else {
            0.0
        },
        ms(m.median_latency_s),
        ms(m.p90_latency_s)
    );
    println!(
        "false triggers: {} in {:.2} min = {:.2} /min",
        m.false_triggers, m.duration_min, m.false_triggers_per_min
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

    /// What `hir-generate --out PATH --sequences 4 --samples 600 --seed 3` writes.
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
