//! The `plan-set` subcommand of the `slave` binary: plans the planner's fixed random scene set
//! ([`planner::scenes::planning_set`]) with the default planner (or `--exhaustive`,
//! `--no-explore`), prints one line per scene and a summary (difficulty, verified count, CPU
//! and wall time percentiles, t_f against a stored reference), and writes the reference file
//! the planner's tests compare with (`--write-reference`).

use std::path::PathBuf;

use anyhow::{bail, Context};
use planner::geometry::ObstacleField;
use planner::plan::{plan, ExploreOptions, PlanOptions};
use planner::scenes::{parse_reference, planning_set, reversals, ReferenceRow, REFERENCE_HEADER};
use shared::scenario::Scenario;

/// Arguments of the `plan-set` subcommand.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Number of scenes (the first ones of the set).
    #[arg(long, default_value_t = 50)]
    pub scenes: usize,
    /// The slow reference mode (`ExploreOptions::exhaustive`).
    #[arg(long, conflicts_with = "no_explore")]
    pub exhaustive: bool,
    /// One warm start at the full resolution (`ExploreOptions::off`).
    #[arg(long)]
    pub no_explore: bool,
    /// Size of the rayon pool (default: one thread per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Planning clearance margin, m.
    #[arg(long, default_value_t = 0.0)]
    pub clearance_margin_m: f64,
    /// Margin repairs per attempt (`PlanOptions::margin_repairs`; default: the planner's).
    #[arg(long)]
    pub margin_repairs: Option<usize>,
    /// Reference file to compare t_f with (`seed,t_f_s,reversals`).
    #[arg(long)]
    pub against: Option<PathBuf>,
    /// Write this run's results as a reference file.
    #[arg(long)]
    pub write_reference: Option<PathBuf>,
    /// Write the per-scene results and the summary as JSON.
    #[arg(long)]
    pub summary_json: Option<PathBuf>,
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// Runs the `plan-set` subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    // Diagnostics of the planner's retries: RUST_LOG=planner=debug.
    let _ = tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .try_init();
    if !(args.clearance_margin_m.is_finite() && args.clearance_margin_m >= 0.0) {
        bail!(
            "--clearance-margin-m must be finite and >= 0, got {}",
            args.clearance_margin_m
        );
    }
    let vehicle = Scenario::paper()?.vehicle;
    let reference: Vec<ReferenceRow> = match &args.against {
        Some(p) => parse_reference(
            &std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
        )
        .with_context(|| format!("parsing {}", p.display()))?,
        None => Vec::new(),
    };
    let defaults = PlanOptions::default();
    let options = PlanOptions {
        explore: if args.exhaustive {
            ExploreOptions::exhaustive()
        } else if args.no_explore {
            ExploreOptions::off()
        } else {
            defaults.explore.clone()
        },
        clearance_margin_m: args.clearance_margin_m,
        margin_repairs: args.margin_repairs.unwrap_or(defaults.margin_repairs),
        ..defaults
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.unwrap_or(0))
        .build()
        .context("building the rayon pool")?;
    let scenes = planning_set(args.scenes, &vehicle);
    let map_area = 50.0 * 50.0;
    println!("seed  dist_m  density  t_f_s  cpu_ms  wall_ms  warm_start  reversals  ratio");
    let mut rows = Vec::new();
    let (mut cpu, mut wall, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
    let mut out_ref = format!(
        "# planner::scenes::planning_set({}), {} mode; regenerate: slave plan-set --scenes {} --exhaustive --write-reference FILE\n{REFERENCE_HEADER}\n",
        args.scenes,
        if args.exhaustive {
            "exhaustive"
        } else if args.no_explore {
            "single warm start"
        } else {
            "default"
        },
        args.scenes
    );
    let mut failed = 0;
    for sc in &scenes {
        let density = sc.obstacles.iter().map(|o| o.area_m2()).sum::<f64>() / map_area;
        let dist = (sc.start.x - sc.goal.x).hypot(sc.start.y - sc.goal.y);
        let req = sc.request(&vehicle, options.clone());
        // The scenes are valid by construction (checked again here for the record).
        ObstacleField::new(&sc.obstacles).context("scene obstacles")?;
        match pool.install(|| plan(&req)) {
            Ok(out) => {
                let r = &out.report;
                let rev = reversals(&out.trajectory);
                let ratio = reference
                    .iter()
                    .find(|x| x.seed == sc.seed)
                    .map(|x| r.t_f_s / x.t_f_s);
                println!(
                    "{:4}  {:6.2}  {:7.4}  {:6.3}  {:6.1}  {:7.1}  {:2} of {:2}  {:9}  {}",
                    sc.seed,
                    dist,
                    density,
                    r.t_f_s,
                    r.solve_cpu_ms,
                    r.solve_ms,
                    r.chosen_warm_start,
                    r.explored_warm_starts,
                    rev,
                    ratio.map_or("-".into(), |x| format!("{x:.4}"))
                );
                out_ref.push_str(&format!("{},{:.6},{}\n", sc.seed, r.t_f_s, rev));
                // Written after every scene, so a long exhaustive run keeps what it has.
                if let Some(p) = &args.write_reference {
                    std::fs::write(p, &out_ref)
                        .with_context(|| format!("writing {}", p.display()))?;
                }
                cpu.push(r.solve_cpu_ms);
                wall.push(r.solve_ms);
                if let Some(x) = ratio {
                    ratios.push(x);
                }
                rows.push(serde_json::json!({
                    "seed": sc.seed, "start_goal_m": dist, "obstacle_density": density,
                    "t_f_s": r.t_f_s, "solve_cpu_ms": r.solve_cpu_ms, "solve_ms": r.solve_ms,
                    "chosen_warm_start": r.chosen_warm_start, "reversals": rev,
                    "verified": r.verified, "ratio_to_reference": ratio,
                }));
            }
            Err(e) => {
                failed += 1;
                println!("{:4}  {:6.2}  {:7.4}  failed: {e}", sc.seed, dist, density);
                rows.push(
                    serde_json::json!({"seed": sc.seed, "verified": false, "error": e.to_string()}),
                );
            }
        }
    }
    cpu.sort_by(f64::total_cmp);
    wall.sort_by(f64::total_cmp);
    ratios.sort_by(f64::total_cmp);
    let n = scenes.len();
    let dists: Vec<f64> = scenes
        .iter()
        .map(|s| (s.start.x - s.goal.x).hypot(s.start.y - s.goal.y))
        .collect();
    let density_mean = scenes
        .iter()
        .map(|s| s.obstacles.iter().map(|o| o.area_m2()).sum::<f64>() / map_area)
        .sum::<f64>()
        / n.max(1) as f64;
    let with_reversal = reference.iter().filter(|r| r.reversals > 0).count();
    let within = |f: f64| ratios.iter().filter(|&&x| x <= 1.0 + f).count();
    println!(
        "{} scenes: {} verified, {failed} failed; obstacle density {:.3} (mean); start-goal {:.1}-{:.1} m (mean {:.1})",
        n,
        n - failed,
        density_mean,
        dists.iter().copied().fold(f64::INFINITY, f64::min),
        dists.iter().copied().fold(0.0, f64::max),
        dists.iter().sum::<f64>() / n.max(1) as f64
    );
    println!(
        "CPU p50 {:.1} ms / p99 {:.1} ms / max {:.1} ms; wall p50 {:.1} ms / p99 {:.1} ms / max {:.1} ms",
        percentile(&cpu, 0.5),
        percentile(&cpu, 0.99),
        cpu.last().copied().unwrap_or(f64::NAN),
        percentile(&wall, 0.5),
        percentile(&wall, 0.99),
        wall.last().copied().unwrap_or(f64::NAN)
    );
    if !ratios.is_empty() {
        println!(
            "t_f / reference over {} scenes: within 1 % on {}, within 3 % on {}, p50 {:.4}, max {:.4}, min {:.4}; reference: {} of {} need a reversal",
            ratios.len(),
            within(0.01),
            within(0.03),
            percentile(&ratios, 0.5),
            ratios.last().copied().unwrap_or(f64::NAN),
            ratios.first().copied().unwrap_or(f64::NAN),
            with_reversal,
            reference.len()
        );
    }
    if let Some(p) = &args.summary_json {
        let j = serde_json::json!({
            "scenes": rows,
            "cpu_ms": {"p50": percentile(&cpu, 0.5), "p99": percentile(&cpu, 0.99)},
            "wall_ms": {"p50": percentile(&wall, 0.5), "p99": percentile(&wall, 0.99)},
            "failed": failed,
        });
        std::fs::write(p, serde_json::to_string_pretty(&j)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    if failed > 0 {
        bail!("{failed} of {n} scenes failed");
    }
    Ok(())
}
