//! The `plan` subcommand of the `slave` binary: plans a scenario case with
//! [`planner::plan::plan`], writes the trajectory CSV, a JSON summary and optionally an
//! SVG drawing.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use planner::plan::{plan, ExploreOptions, PlanOptions, PlanRequest, PosePolicy};
use report::plan_svg::{draw, Scene};
use shared::scenario::{Pose, Scenario};
use shared::state::FullState;

/// Which middle goals to pass.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Via {
    /// Straight from start to goal.
    None,
    /// Through the case's `middle_goals` in order.
    Middle,
}

/// What to do with colliding start / goal poses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PoseHandling {
    /// Move to the nearest free pose (up to `--max-move-m`) and report the distance.
    Move,
    /// Refuse with an error.
    Refuse,
}

/// Arguments of the `plan` subcommand.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario file (the `scenarios/paper.toml` format).
    #[arg(long)]
    pub scenario: PathBuf,
    /// Case id.
    #[arg(long)]
    pub case: u32,
    /// Leave out obstacle K (1-based, as numbered in the file and the drawing).
    #[arg(long, value_name = "K")]
    pub without_obstacle: Option<usize>,
    /// Plan between the case's repaired poses (`[case.repaired]`: the published poses that
    /// overlap obstacles moved out by the smallest translation) instead of the published ones.
    #[arg(long)]
    pub repaired: bool,
    /// Pass through the case's middle goals.
    #[arg(long, value_enum, default_value_t = Via::None)]
    pub via: Via,
    /// Trajectory CSV to write (`t_s,x_m,y_m,theta_rad,v_mps,phi_rad,a_mps2,omega_radps`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// JSON summary to write (also written, with `verified: false` and `error`, on failure).
    #[arg(long)]
    pub summary_json: Option<PathBuf>,
    /// SVG drawing to write.
    #[arg(long)]
    pub svg: Option<PathBuf>,
    /// Handling of colliding start / goal / middle goals.
    #[arg(long, value_enum, default_value_t = PoseHandling::Move)]
    pub colliding_pose: PoseHandling,
    /// Largest move of a colliding pose, m.
    #[arg(long, default_value_t = 2.0)]
    pub max_move_m: f64,
    /// Deadline for the whole plan, ms.
    #[arg(long)]
    pub deadline_ms: Option<u64>,
    /// OCP intervals per second of warm-start duration (default: the planner's).
    #[arg(long)]
    pub intervals_per_s: Option<f64>,
    /// Corridor rebuilds around the OCP solution (LIOM outer loop; default: the planner's).
    #[arg(long)]
    pub corridor_rebuilds: Option<usize>,
    /// Hold the start's control over a whole uniform first interval instead of giving the
    /// first interval its own step length (`OcpOptions::free_boundary_steps`, on by default
    /// for plans).
    #[arg(long)]
    pub held_first_control: bool,
    /// The slow reference mode: many more warm starts, every screened plan refined
    /// (`ExploreOptions::exhaustive`); for tests and docs.
    #[arg(long, conflicts_with = "no_explore")]
    pub exhaustive: bool,
    /// One warm start at the full resolution (`ExploreOptions::off`).
    #[arg(long)]
    pub no_explore: bool,
    /// Size of the rayon pool that solves the candidates and legs (default: one thread per
    /// core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Planning clearance margin, m: the footprint keeps at least this much from every
    /// obstacle (`PlanOptions::clearance_margin_m`; capped by the room of the start, goal and
    /// middle goals).
    #[arg(long, default_value_t = 0.0)]
    pub clearance_margin_m: f64,
    /// Margin repairs per attempt (`PlanOptions::margin_repairs`; default: the planner's).
    #[arg(long)]
    pub margin_repairs: Option<usize>,
}

/// Runs the `plan` subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    // Diagnostics of the planner's retries: RUST_LOG=slave=debug.
    let _ = tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .try_init();
    let scenario = Scenario::load(&args.scenario)?;
    let published = scenario.case(args.case)?;
    let repaired_case;
    let case = if args.repaired {
        repaired_case = published.repaired_case().with_context(|| {
            format!(
                "--repaired: case {} has no [case.repaired] poses",
                published.id
            )
        })?;
        &repaired_case
    } else {
        published
    };
    let mut obstacles = case.obstacles.clone();
    let mut labels: Vec<usize> = (1..=obstacles.len()).collect();
    if let Some(k) = args.without_obstacle {
        if k == 0 || k > obstacles.len() {
            bail!(
                "--without-obstacle {k}: case {} has obstacles 1..={}",
                case.id,
                obstacles.len()
            );
        }
        obstacles.remove(k - 1);
        labels.remove(k - 1);
    }
    let via: Vec<Pose> = match args.via {
        Via::None => Vec::new(),
        Via::Middle => {
            if case.middle_goals.is_empty() {
                bail!("--via middle: case {} has no middle_goals", case.id);
            }
            case.middle_goals.clone()
        }
    };
    if !(args.max_move_m.is_finite() && args.max_move_m >= 0.0) {
        bail!(
            "--max-move-m must be finite and >= 0, got {}",
            args.max_move_m
        );
    }
    if !(args.clearance_margin_m.is_finite() && args.clearance_margin_m >= 0.0) {
        bail!(
            "--clearance-margin-m must be finite and >= 0, got {}",
            args.clearance_margin_m
        );
    }
    let defaults = PlanOptions::default();
    if let Some(r) = args.intervals_per_s {
        if !(r.is_finite() && r > 0.0) {
            bail!("--intervals-per-s must be finite and > 0, got {r}");
        }
    }
    let mut ocp = defaults.ocp.clone();
    if args.held_first_control {
        ocp.free_boundary_steps = false;
    }
    let explore = if args.exhaustive {
        ExploreOptions::exhaustive()
    } else if args.no_explore {
        ExploreOptions::off()
    } else {
        defaults.explore.clone()
    };
    let options = PlanOptions {
        ocp,
        intervals_per_s: args.intervals_per_s.unwrap_or(defaults.intervals_per_s),
        corridor_rebuilds: args.corridor_rebuilds.unwrap_or(defaults.corridor_rebuilds),
        clearance_margin_m: args.clearance_margin_m,
        margin_repairs: args.margin_repairs.unwrap_or(defaults.margin_repairs),
        explore,
        pose_policy: match args.colliding_pose {
            PoseHandling::Move => PosePolicy::MoveToFree {
                max_move_m: args.max_move_m,
            },
            PoseHandling::Refuse => PosePolicy::Refuse,
        },
        deadline: args
            .deadline_ms
            .map(|ms| Instant::now() + Duration::from_millis(ms)),
        ..defaults
    };
    let req = PlanRequest {
        vehicle: &scenario.vehicle,
        bounds: scenario.bounds,
        obstacles: &obstacles,
        start: FullState::at_rest(case.start.x, case.start.y, case.start.theta),
        goal: FullState::at_rest(case.goal.x, case.goal.y, case.goal.theta),
        via: &via,
        options,
    };
    let context = serde_json::json!({
        "scenario": args.scenario.display().to_string(),
        "case": case.id,
        "without_obstacle": args.without_obstacle,
        "via": matches!(args.via, Via::Middle),
        "repaired": args.repaired,
    });
    let result = match args.threads {
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n.max(1))
            .build()
            .context("building the rayon pool")?
            .install(|| plan(&req)),
        None => plan(&req),
    };
    let out = match result {
        Ok(o) => o,
        Err(e) => {
            if let Some(p) = &args.summary_json {
                let mut j = context.clone();
                j["verified"] = serde_json::Value::Bool(false);
                j["error"] = serde_json::Value::String(e.to_string());
                std::fs::write(p, serde_json::to_string_pretty(&j)?)
                    .with_context(|| format!("writing {}", p.display()))?;
            }
            return Err(e).context(format!("planning case {}", case.id));
        }
    };
    if let Some(p) = &args.out {
        out.trajectory
            .write_csv(p)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    if let Some(p) = &args.summary_json {
        let mut j = serde_json::to_value(&out.report)?;
        if let (Some(obj), Some(ctx)) = (j.as_object_mut(), context.as_object()) {
            for (k, v) in ctx {
                obj.insert(k.clone(), v.clone());
            }
        }
        std::fs::write(p, serde_json::to_string_pretty(&j)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    if let Some(p) = &args.svg {
        let title = format!(
            "case {}{}{}: t_f = {:.3} s, {:.1} ms, min clearance {:.3} m",
            case.id,
            args.without_obstacle
                .map_or(String::new(), |k| format!(" without obstacle {k}")),
            if via.is_empty() {
                ""
            } else {
                " via middle goals"
            },
            out.report.t_f_s,
            out.report.solve_ms,
            out.report.min_clearance_m
        );
        let mut requested = vec![case.start];
        requested.extend(via.iter().copied());
        requested.push(case.goal);
        draw(
            p,
            &Scene {
                title: &title,
                vehicle: &scenario.vehicle,
                bounds: scenario.bounds,
                obstacles: &obstacles,
                obstacle_labels: &labels,
                trajectory: &out.trajectory,
                requested: &requested,
                reference: Some(&out.warm_start),
                boxes: None,
                footprint_every_s: 0.5,
            },
        )?;
    }
    let r = &out.report;
    println!(
        "case {}: verified t_f = {:.4} s, warm start {} of {} (refined {}), solve {:.1} ms wall, {:.1} ms CPU (warm start {:.1}, corridor {:.1}, OCP {:.1}, verify {:.1}), {} SQP iterations, {} QP solves, max defect {:.2e}, min clearance {:.3} m (margin {:.3} m), start moved {:.3} m, goal moved {:.3} m, via moved {:?} m",
        case.id,
        r.t_f_s,
        r.chosen_warm_start,
        r.explored_warm_starts,
        r.refined,
        r.solve_ms,
        r.solve_cpu_ms,
        r.warm_start_ms,
        r.corridor_ms,
        r.ocp_ms,
        r.verify_ms,
        r.sqp_iterations,
        r.qp_solves,
        r.max_defect,
        r.min_clearance_m,
        r.clearance_margin_m,
        r.start_moved_m,
        r.goal_moved_m,
        r.via_moved_m
    );
    Ok(())
}
