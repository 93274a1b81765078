//! The `splice` subcommand of the `slave` binary: an offline splice of a scenario case (paper
//! section 5.3.2 / 5.3.3, Fig. 8b, Table 3).
//!
//! `slave splice --scenario FILE --case N --n-original A --n-intention B
//! [--temp-goal x,y | --sector K --force-n F | --force f1,f2] [--sampling RULE] --out-dir DIR`
//! plans the original (case 2: without the obstacle revealed at t0), builds the temporary goal
//! (eq. 18 from the given force; case 2 default: the scripted operator's push,
//! `splice::cases::case2_scripted_force_n`; `--temp-goal` bypasses eq. 18), runs one think on the real
//! [`ThinkWorker`] and writes `original.csv`, `intended.csv`, `connector_<i>_<j>.csv`,
//! `integrated.csv`, `splice.json` and `splice.svg`. `--sweep` runs the Table 3 settings with both
//! sampling rules and prints our cost beside the paper's; `--find-reveal` plans case 2 without each obstacle in turn and
//! reports which original crosses the obstacle it was planned without.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use planner::verify::{verify, VerifyTolerances};
use report::splice_figure::{draw_png, draw_svg, SpliceFigure};
use serde_json::json;
use shared::scenario::{Bounds, Obstacle, Pose, Scenario};
use splice::candidates::SamplingRule;
use splice::cases::{
    case2_scripted_force_n, default_reveal, plan_original, splice_case, splice_case_at, SpliceCase,
};
use splice::intended::{plan_start_pose, IntendedStart};
use splice::planner_api::{ConnectorNodes, OcpSplicePlanner, SplicePlanner};
use splice::temp_goal::{
    farthest_feasible_on_segment, sector_angle_rad, temporary_goal, Eq18Direction, TempGoal,
    TempGoalInput,
};
use splice::think::{planner_think_fn, Job, ThinkOutput, ThinkReport, ThinkWorker};
use splice::SamplingSettings;
use vehicle_model::trajectory::Trajectory;

/// Arguments of the `splice` subcommand.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario file (the `scenarios/paper.toml` format).
    #[arg(long)]
    pub scenario: PathBuf,
    /// Case id (2: new obstacle; 3: middle goals).
    #[arg(long)]
    pub case: u32,
    /// Junction samples on the original trajectory, N_orig.
    #[arg(long, default_value_t = 3)]
    pub n_original: u32,
    /// Junction samples on the intended trajectory, N_int.
    #[arg(long, default_value_t = 3)]
    pub n_intention: u32,
    /// Temporary goal x,y in m (instead of eq. 18), for experiments.
    #[arg(long, value_parser = parse_xy, conflicts_with_all = ["sector", "force_n", "force"])]
    pub temp_goal: Option<[f64; 2]>,
    /// Recognised intention sector (HMM state index, 0 = rightmost); with --force-n, a push of
    /// that magnitude at the sector's centre.
    #[arg(long, requires = "force_n", conflicts_with = "force")]
    pub sector: Option<u32>,
    /// Operator force magnitude |F|, N (with --sector).
    #[arg(long, requires = "sector")]
    pub force_n: Option<f64>,
    /// Operator force f1,f2 in the joystick frame (axis 1 forward, axis 2 left), N, for eq. 18
    /// (default for case 2: the scripted operator's full-scale push toward the bypass,
    /// `splice::cases::case2_scripted_force_n`).
    #[arg(long, value_parser = parse_xy)]
    pub force: Option<[f64; 2]>,
    /// Where eq. 18's direction comes from.
    #[arg(long, value_enum, default_value_t = DirectionArg::ForceVector)]
    pub eq18_direction: DirectionArg,
    /// Number of intention sectors (HMM states) across the steering fan.
    #[arg(long, default_value_t = 8)]
    pub n_sectors: u32,
    /// dt of eq. 18, s (default: the round trip of the demo's 100 ms each way).
    #[arg(long, default_value_t = 0.2)]
    pub delay_s: f64,
    /// k_f of eq. 18, (m/s)/N (default: the session's, `session::params::IntentParams`).
    #[arg(long, default_value_t = session::params::IntentParams::default().intent_gain_mps_per_n)]
    pub k_f: f64,
    /// Obstacle revealed at t0, 1-based as in `slave plan --without-obstacle` (case 2 default:
    /// the documented choice, `splice::cases::CASE2_REVEAL_OBSTACLE`).
    #[arg(long)]
    pub reveal: Option<u32>,
    /// Event time t0, s (default: the case's `t0_s`).
    #[arg(long)]
    pub t0_s: Option<f64>,
    /// Think budget t_think: no junction before t0 + t_think, s.
    #[arg(long, default_value_t = SamplingSettings::default().t_think_s)]
    pub t_think_s: f64,
    /// Span of the original junction samples, s.
    #[arg(long, default_value_t = SamplingSettings::default().original_window_s)]
    pub original_window_s: f64,
    /// First intended junction sample, s after t0.
    #[arg(long, default_value_t = SamplingSettings::default().intention_start_s)]
    pub intention_start_s: f64,
    /// Span of the intended junction samples, s.
    #[arg(long, default_value_t = SamplingSettings::default().intention_window_s)]
    pub intention_window_s: f64,
    /// Which rule places the junctions (`--sweep` runs both).
    #[arg(long, value_enum, default_value_t = SamplingArg::RevertBackwards)]
    pub sampling: SamplingArg,
    /// Where the intended plan starts: at the event (the paper's reading, with connectors) or
    /// stitched at t0 + t_think (the live session's; no connector when it starts exactly).
    #[arg(long, value_enum, default_value_t = IntendedStartArg::AtEvent)]
    pub intended_start: IntendedStartArg,
    /// Solve every candidate (no lower-bound pruning), to compare with the pruned search.
    #[arg(long)]
    pub no_prune: bool,
    /// Intervals per second of the think's intended plan (default
    /// `splice::planner_api::SPLICE_INTENDED_INTERVALS_PER_S`).
    #[arg(long)]
    pub intended_intervals_per_s: Option<f64>,
    /// Smallest intervals per leg of the think's intended plan.
    #[arg(long)]
    pub intended_min_intervals: Option<usize>,
    /// RK4 sub-steps per interval of the think's intended plan (default
    /// `splice::planner_api::SPLICE_INTENDED_RK4_SUBSTEPS`).
    #[arg(long)]
    pub intended_rk4_substeps: Option<usize>,
    /// Corridor rebuilds of the think's intended plan.
    #[arg(long)]
    pub intended_corridor_rebuilds: Option<usize>,
    /// Connector intervals per second of expected duration (default: the splice default policy).
    #[arg(long, conflicts_with = "connector_intervals")]
    pub connector_intervals_per_s: Option<f64>,
    /// Fixed connector intervals (e.g. 25, the most the default policy gives).
    #[arg(long)]
    pub connector_intervals: Option<usize>,
    /// Worker threads for the connectors.
    #[arg(long, default_value_t = 2)]
    pub threads: u32,
    /// Think deadline, ms (none by default offline).
    #[arg(long)]
    pub deadline_ms: Option<f64>,
    /// Output directory.
    #[arg(long)]
    pub out_dir: Option<PathBuf>,
    /// Run the Table 3 settings and print our cost beside the paper's.
    #[arg(long)]
    pub sweep: bool,
    /// Case 2: plan without each obstacle and report which original crosses it.
    #[arg(long)]
    pub find_reveal: bool,
}

fn parse_xy(s: &str) -> Result<[f64; 2], String> {
    let parts: Vec<&str> = s.split(',').collect();
    if parts.len() != 2 {
        return Err(format!("expected x,y, got {s:?}"));
    }
    let x = parts[0]
        .trim()
        .parse::<f64>()
        .map_err(|e| format!("x in {s:?}: {e}"))?;
    let y = parts[1]
        .trim()
        .parse::<f64>()
        .map_err(|e| format!("y in {s:?}: {e}"))?;
    if !(x.is_finite() && y.is_finite()) {
        return Err(format!("x,y must be finite, got {s:?}"));
    }
    Ok([x, y])
}

/// Runs the `splice` subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    // Diagnostics of the planner and the think: RUST_LOG=slave=debug.
    let _ = tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .try_init();
    let scenario = Scenario::load(&args.scenario)?;
    let planner = think_planner(&args, &scenario)?;
    if args.find_reveal {
        return find_reveal(&args, &scenario, &planner);
    }
    let out_dir = args
        .out_dir
        .clone()
        .context("--out-dir is required (except with --find-reveal)")?;
    std::fs::create_dir_all(&out_dir)
        .with_context(|| format!("cannot create {}", out_dir.display()))?;
    let setup = Setup::new(&args, &scenario)?;
    let worker = ThinkWorker::spawn(planner_think_fn(planner.clone(), args.threads as usize)?)
        .context("cannot start the think worker")?;
    if args.sweep {
        return sweep(&args, &scenario, &setup, &worker, &out_dir);
    }
    let sampling = sampling(&args, args.n_original as usize, args.n_intention as usize);
    let (report, out) = think_once(&worker, &setup, sampling, 1, args.deadline_ms)?;
    write_outputs(&args, &scenario, &setup, &planner, &report, &out, &out_dir)
}

/// The planner of the think, with the node-policy overrides of the command line.
fn think_planner(args: &Args, scenario: &Scenario) -> anyhow::Result<OcpSplicePlanner> {
    let mut planner = OcpSplicePlanner::new(scenario.vehicle);
    if let Some(ips) = args.intended_intervals_per_s {
        if !(ips.is_finite() && ips > 0.0) {
            bail!("--intended-intervals-per-s must be finite and > 0, got {ips}");
        }
        planner.splice_intervals_per_s = ips;
    }
    if let Some(n) = args.intended_min_intervals {
        if n == 0 {
            bail!("--intended-min-intervals must be >= 1");
        }
        planner.splice_min_intervals = n;
    }
    if let Some(n) = args.intended_rk4_substeps {
        if n == 0 {
            bail!("--intended-rk4-substeps must be >= 1");
        }
        planner.splice_rk4_substeps = n;
    }
    if let Some(n) = args.intended_corridor_rebuilds {
        planner.splice_corridor_rebuilds = n;
    }
    if let Some(ips) = args.connector_intervals_per_s {
        if !(ips.is_finite() && ips > 0.0) {
            bail!("--connector-intervals-per-s must be finite and > 0, got {ips}");
        }
        if let ConnectorNodes::PerSecond {
            intervals_per_s, ..
        } = &mut planner.connector_nodes
        {
            *intervals_per_s = ips;
        }
    }
    if let Some(n) = args.connector_intervals {
        if n == 0 {
            bail!("--connector-intervals must be >= 1");
        }
        planner.connector_nodes = ConnectorNodes::Fixed(n);
    }
    Ok(planner)
}

/// Everything fixed before the think: original, event, temporary goal.
struct Setup {
    case: SpliceCase,
    start: Pose,
    goal: Pose,
    bounds: Bounds,
    original: Arc<Trajectory>,
    original_plan_ms: f64,
    temp_goal: Option<TempGoal>,
    via: Vec<Pose>,
}

impl Setup {
    fn new(args: &Args, scenario: &Scenario) -> anyhow::Result<Self> {
        let case = scenario.case(args.case)?;
        let reveal = match args.reveal {
            Some(0) => bail!("--reveal is 1-based (as --without-obstacle of `slave plan`)"),
            Some(k) => Some(k as usize - 1),
            None => default_reveal(case),
        };
        let sc = match args.t0_s {
            Some(t0) => splice_case_at(case, reveal, t0)?,
            None => splice_case(case, reveal)?,
        };
        let t = Instant::now();
        // The original is what the vehicle drives before t0: always the planner's defaults, so
        // node-policy overrides of the think do not change the baseline.
        let original = plan_original(
            &OcpSplicePlanner::new(scenario.vehicle),
            case,
            &sc.known_before,
            &scenario.bounds,
        )
        .map_err(|e| anyhow::anyhow!(splice::error::error_chain(&e)))?;
        let original_plan_ms = t.elapsed().as_secs_f64() * 1e3;
        // Eq. 18's X_prev: the node the intended plan starts from (see `splice::intended`).
        let vehicle_pose =
            plan_start_pose(&original, sc.t0_s).context("the original trajectory is empty")?;
        let half = scenario
            .hir
            .map_or(40.0, |h| h.steering_fan_half_angle_deg)
            .to_radians();
        let eq18 = |sector_angle_rad: f64, force_n: [f64; 2]| {
            temporary_goal(
                &TempGoalInput {
                    x_prev: vehicle_pose,
                    sector_angle_rad,
                    force_n,
                    delay_s: args.delay_s,
                    k_f_mps_per_n: args.k_f,
                    direction: args.eq18_direction.into(),
                },
                &scenario.vehicle,
                &sc.all,
                &scenario.bounds,
            )
        };
        // The sector the force points into (for the sector-centre option).
        let sector_of = |f: [f64; 2]| {
            let alpha = f[1].atan2(f[0]);
            (0..args.n_sectors as usize)
                .filter_map(|k| sector_angle_rad(k, args.n_sectors as usize, half))
                .min_by(|a, b| (a - alpha).abs().total_cmp(&(b - alpha).abs()))
                .unwrap_or(alpha)
        };
        let temp_goal = match (args.temp_goal, args.sector, args.force_n, args.force) {
            (Some(xy), ..) => Some(farthest_feasible_on_segment(
                [vehicle_pose.x, vehicle_pose.y],
                vehicle_pose.theta,
                xy,
                &scenario.vehicle,
                &sc.all,
                &scenario.bounds,
            )?),
            (None, Some(k), Some(f), _) => {
                let angle = sector_angle_rad(k as usize, args.n_sectors as usize, half)
                    .with_context(|| {
                        format!("--sector {k} is not below --n-sectors {}", args.n_sectors)
                    })?;
                Some(eq18(angle, [f * angle.cos(), f * angle.sin()])?)
            }
            (None, _, _, Some(f)) => Some(eq18(sector_of(f), f)?),
            _ if sc.middle_goals.is_empty() => {
                let full_scale_n =
                    scenario.vehicle.v_max_mps / shared::config::Gains::default().k_f1_mps_per_n;
                let f = case2_scripted_force_n(
                    vehicle_pose,
                    full_scale_n,
                    half,
                    args.n_sectors as usize,
                )
                .context("--n-sectors must be >= 1")?;
                Some(eq18(sector_of(f), f)?)
            }
            _ => None,
        };
        let mut via = sc.middle_goals.clone();
        if let Some(g) = &temp_goal {
            via.insert(0, g.pose);
        }
        Ok(Self {
            case: sc,
            start: case.start,
            goal: case.goal,
            bounds: scenario.bounds,
            original: Arc::new(original),
            original_plan_ms,
            temp_goal,
            via,
        })
    }

    fn job(&self, version: u64, sampling: SamplingSettings, deadline_ms: Option<f64>) -> Job {
        Job {
            version,
            t0_s: self.case.t0_s,
            current: Arc::clone(&self.original),
            via: self.via.clone(),
            goal: self.goal,
            obstacles: Arc::new(self.case.all.clone()),
            bounds: self.bounds,
            sampling,
            deadline_ns: deadline_ms.map(|ms| (ms.max(0.0) * 1e6) as u64),
        }
    }
}

fn sampling(args: &Args, n_original: usize, n_intention: usize) -> SamplingSettings {
    SamplingSettings {
        n_original,
        n_intention,
        t_think_s: args.t_think_s,
        original_window_s: args.original_window_s,
        intention_start_s: args.intention_start_s,
        intention_window_s: args.intention_window_s,
        prune: !args.no_prune,
        rule: args.sampling.into(),
        intended_start: args.intended_start.into(),
    }
}

fn think_once(
    worker: &ThinkWorker<ThinkOutput>,
    setup: &Setup,
    sampling: SamplingSettings,
    version: u64,
    deadline_ms: Option<f64>,
) -> anyhow::Result<(ThinkReport<()>, ThinkOutput)> {
    // The job's deadline is relative to the submit (the offline tool's clock starts at 0).
    worker.submit(0, setup.job(version, sampling, deadline_ms))?;
    let report = worker
        .recv_timeout(Duration::from_secs(600))
        .context("the think worker sent no result within 600 s")?;
    let think_ms = report.think_ms;
    let out = report
        .outcome
        .with_context(|| format!("think (version {version}, {think_ms:.1} ms)"))?;
    Ok((
        ThinkReport {
            version: report.version,
            think_ms,
            outcome: Ok(()),
        },
        out,
    ))
}

fn write_outputs(
    args: &Args,
    scenario: &Scenario,
    setup: &Setup,
    planner: &OcpSplicePlanner,
    report: &ThinkReport<()>,
    out: &ThinkOutput,
    dir: &Path,
) -> anyhow::Result<()> {
    let sel = &out.selection;
    let integrated = &sel.integrated.trajectory;
    let csv = |t: &Trajectory, name: &str| -> anyhow::Result<()> {
        let p = dir.join(name);
        t.write_csv(&p)
            .with_context(|| format!("cannot write {}", p.display()))
    };
    csv(&setup.original, "original.csv")?;
    csv(&out.intended, "intended.csv")?;
    csv(integrated, "integrated.csv")?;
    let mut placed: Vec<Trajectory> = Vec::new();
    for (rep, conn) in sel.candidates.iter().zip(&sel.connectors) {
        if let Some(c) = conn {
            let c = c.shifted(rep.t_original_s);
            csv(&c, &format!("connector_{}_{}.csv", rep.i, rep.j))?;
            placed.push(c);
        }
    }
    let check = verify(
        integrated,
        &scenario.vehicle,
        &setup.case.all,
        &scenario.bounds,
        &VerifyTolerances::default(),
    );
    let chosen = sel.chosen_report();
    let cost_s = integrated.duration_s();
    let summary = json!({
        "scenario": args.scenario.display().to_string(),
        "case": args.case,
        "t0_s": setup.case.t0_s,
        "revealed_obstacle": setup.case.revealed,
        "temp_goal": setup.temp_goal,
        "via": setup.via,
        "sampling": sampling(args, args.n_original as usize, args.n_intention as usize),
        "threads": args.threads,
        "original_plan_ms": setup.original_plan_ms,
        "original_t_f_s": setup.original.duration_s(),
        "intended_t_f_s": out.intended.duration_s(),
        "intended_start": out.intended_start,
        "temp_goal_rule": "X_temp of eq. 18 is measured from the intended plan's start node (first \
    node of the original at or after t0); when it lies closer to that node than the braking distance \
    v^2/(2 a_max) + 1 m it is pushed along the operator's direction to that distance (first clear \
    pose within 3 m further), else dropped; see via_adjustment",
        "via_adjustment": out.via_adjustment,
        "pruning": sampling(args, args.n_original as usize, args.n_intention as usize).prune,
        "connectors_solved": sel.solved_count(),
        "connector_nodes": planner.connector_nodes,
        "intended_intervals_per_s": planner.splice_intervals_per_s,
        "intended_min_intervals": planner.splice_min_intervals,
        "intended_rk4_substeps": planner.splice_rk4_substeps,
        "intended_corridor_rebuilds": planner.splice_corridor_rebuilds,
        "intended_ms": out.intended_ms,
        "connectors_ms": out.connectors_ms,
        "think_ms": report.think_ms,
        "candidates": sel.candidates,
        "chosen": { "i": chosen.i, "j": chosen.j },
        "total_s": cost_s,
        "first_junction_s": sel.integrated.first_junction_s,
        "second_junction_s": sel.integrated.second_junction_s,
        "junction_jumps": sel.integrated.jumps,
        "verified": check.passed,
        "min_clearance_m": check.min_clearance_m,
        "max_defect": check.max_defect,
        "violations": check.violations.iter().map(|v| format!("{v:?}")).collect::<Vec<_>>(),
        "paper_connecting_s": scenario.reported.connecting_trajectory_generation_s,
    });
    let p = dir.join("splice.json");
    std::fs::write(&p, serde_json::to_string_pretty(&summary)?)
        .with_context(|| format!("cannot write {}", p.display()))?;
    let chosen_conn = sel.connectors[sel.chosen]
        .as_ref()
        .map(|c| c.shifted(chosen.t_original_s));
    let refs: Vec<&Trajectory> = placed.iter().collect();
    let figure = SpliceFigure {
        obstacles: &setup.case.all,
        revealed: setup.case.revealed,
        original: &setup.original,
        intended: &out.intended,
        candidates: &refs,
        chosen: chosen_conn.as_ref(),
        integrated,
        goals: &setup.via,
        start: setup.start,
        goal: setup.goal,
    };
    draw_svg(&dir.join("splice.svg"), &figure)?;
    draw_png(&dir.join("splice.png"), &figure)?;
    println!(
        "case {}: think {:.1} ms (intended {:.1} ms + connectors {:.1} ms) on {} threads, \
         {} candidates ({} solved), chosen ({}, {}), total {:.4} s, \
         jumps {:.1e}/{:.1e}, verified {} (min clearance {:.3} m)",
        args.case,
        report.think_ms,
        out.intended_ms,
        out.connectors_ms,
        args.threads,
        sel.candidates.len(),
        sel.solved_count(),
        chosen.i,
        chosen.j,
        cost_s,
        sel.integrated.jumps[0],
        sel.integrated.jumps[1],
        check.passed,
        check.min_clearance_m
    );
    if !check.passed {
        bail!(
            "the integrated trajectory failed verification: {:?}",
            check.violations
        );
    }
    Ok(())
}

fn sweep(
    args: &Args,
    scenario: &Scenario,
    setup: &Setup,
    worker: &ThinkWorker<ThinkOutput>,
    dir: &Path,
) -> anyhow::Result<()> {
    let rows = &scenario.reported.table3;
    if rows.is_empty() {
        bail!("{}: [reported].table3 is empty", scenario.path.display());
    }
    let t0 = setup.case.t0_s;
    let rules = [SamplingRule::FixedWindows, SamplingRule::RevertBackwards];
    println!(
        "Table 3, case 2 (t0 = {t0:.4} s). Per rule: total t_f s, t_f - t0 s, chosen (i, j), \
         connectors solved/pruned, think ms."
    );
    println!(
        "N_orig  N_int  paper_s  | fixed-windows: total   t_f-t0  chosen    solv/prun  think_ms \
         | revert-backwards: total   t_f-t0  chosen    solv/prun  think_ms"
    );
    let mut out_rows = Vec::new();
    let mut version = 0;
    for row in rows {
        let mut line = format!(
            "{:>6}  {:>5}  {:>7.4}",
            row.n_original, row.n_intention, row.cost_s
        );
        let mut per_rule = serde_json::Map::new();
        for rule in rules {
            version += 1;
            let s = SamplingSettings {
                rule,
                ..sampling(args, row.n_original, row.n_intention)
            };
            match think_once(worker, setup, s, version, args.deadline_ms) {
                Ok((rep, out)) => {
                    let sel = &out.selection;
                    let cost = sel.integrated.trajectory.duration_s();
                    let end = sel.integrated.trajectory.end_time_s();
                    let c = sel.chosen_report();
                    let pruned = sel.candidates.len() - sel.solved_count();
                    line += &format!(
                        "  | {:>21.4}  {:>7.4}  {:<8}  {:>4}/{:<4}  {:>8.1}",
                        cost,
                        end - t0,
                        format!("({}, {})", c.i, c.j),
                        sel.solved_count(),
                        pruned,
                        rep.think_ms
                    );
                    per_rule.insert(
                        rule_name(rule).into(),
                        json!({
                            "total_s": cost, "t_f_minus_t0_s": end - t0,
                            "think_ms": rep.think_ms,
                            "intended_ms": out.intended_ms, "connectors_ms": out.connectors_ms,
                            "connectors_solved": sel.solved_count(), "connectors_pruned": pruned,
                            "windows": sel.windows,
                            "candidates": sel.candidates,
                            "chosen": {"i": c.i, "j": c.j,
                                       "t_original_s": c.t_original_s,
                                       "t_intended_s": c.t_intended_s},
                        }),
                    );
                }
                Err(e) => {
                    line += &format!("  | failed: {e:#}");
                    per_rule.insert(rule_name(rule).into(), json!({"error": format!("{e:#}")}));
                }
            }
        }
        println!("{line}");
        out_rows.push(json!({
            "n_original": row.n_original, "n_intention": row.n_intention,
            "paper_s": row.cost_s, "rules": per_rule,
        }));
    }
    let p = dir.join("sweep.json");
    std::fs::write(&p, serde_json::to_string_pretty(&out_rows)?)
        .with_context(|| format!("cannot write {}", p.display()))?;
    Ok(())
}

/// The command-line name of a sampling rule.
fn rule_name(rule: SamplingRule) -> &'static str {
    match rule {
        SamplingRule::RevertBackwards => "revert-backwards",
        SamplingRule::FixedWindows => "fixed-windows",
    }
}

/// `--eq18-direction`: where eq. 18's direction comes from
/// (`splice::temp_goal::Eq18Direction`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DirectionArg {
    /// The force vector rotated into the world frame by the heading (eq. 18 as written).
    ForceVector,
    /// The centre of the sector the force points into.
    SectorCentre,
}

impl From<DirectionArg> for Eq18Direction {
    fn from(a: DirectionArg) -> Self {
        match a {
            DirectionArg::ForceVector => Eq18Direction::ForceVector,
            DirectionArg::SectorCentre => Eq18Direction::SectorCentre,
        }
    }
}

/// `--intended-start`: where the intended plan starts (`splice::intended::IntendedStart`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum IntendedStartArg {
    /// At the event: the first node at or after t0; the splice is a connector.
    AtEvent,
    /// At t0 + t_think, the current trajectory's exact state; the intended plan is the splice.
    Stitched,
}

impl From<IntendedStartArg> for IntendedStart {
    fn from(a: IntendedStartArg) -> Self {
        match a {
            IntendedStartArg::AtEvent => IntendedStart::AtEvent,
            IntendedStartArg::Stitched => IntendedStart::Stitched,
        }
    }
}

/// `--sampling`: which rule places the junctions (`splice::candidates::SamplingRule`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SamplingArg {
    /// Windows from t0 + t_think to the original's first contact with the revealed obstacle and
    /// to the intended's arrival at the temporary goal; interior samples (our reading of the
    /// paper).
    RevertBackwards,
    /// The fixed windows of `--original-window-s`, `--intention-start-s`,
    /// `--intention-window-s`, snapped to nodes.
    FixedWindows,
}

impl From<SamplingArg> for SamplingRule {
    fn from(a: SamplingArg) -> Self {
        match a {
            SamplingArg::RevertBackwards => SamplingRule::RevertBackwards,
            SamplingArg::FixedWindows => SamplingRule::FixedWindows,
        }
    }
}

fn find_reveal(args: &Args, scenario: &Scenario, planner: &OcpSplicePlanner) -> anyhow::Result<()> {
    let case = scenario.case(args.case)?;
    let t0_s = args.t0_s.or(case.t0_s).unwrap_or(0.0);
    println!("K (1-based)  original_t_f_s  crosses_K  first_contact_s  clear_until_t0  min_clearance_to_K_m");
    for k in 0..case.obstacles.len() {
        let without: Vec<Obstacle> = case
            .obstacles
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != k)
            .map(|(_, o)| o.clone())
            .collect();
        match plan_original(planner, case, &without, &scenario.bounds) {
            Ok(t) => {
                let only_k = std::slice::from_ref(&case.obstacles[k]);
                let r = verify(
                    &t,
                    &scenario.vehicle,
                    only_k,
                    &scenario.bounds,
                    &VerifyTolerances::default(),
                );
                let crosses = !planner.collision_free(&t, only_k, &scenario.bounds);
                // First sample whose footprint touches obstacle K.
                let first_contact = t.samples.iter().find(|s| {
                    let one = Trajectory { samples: vec![**s] };
                    !planner.collision_free(&one, only_k, &scenario.bounds)
                });
                let first_contact_s = first_contact.map_or(f64::NAN, |s| s.t_s);
                let clear_until_t0 = first_contact_s.is_nan() || first_contact_s > t0_s;
                println!(
                    "{:>11}  {:>14.4}  {:>9}  {:>15.3}  {:>14}  {:>20.3}",
                    k + 1,
                    t.duration_s(),
                    crosses,
                    first_contact_s,
                    clear_until_t0,
                    r.min_clearance_m
                );
            }
            Err(e) => println!(
                "{:>11}  plan failed: {}",
                k + 1,
                splice::error::error_chain(&e)
            ),
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_xy_and_names_the_bad_part() {
        assert_eq!(parse_xy("1.5, -2").unwrap(), [1.5, -2.0]);
        assert!(parse_xy("1.5").unwrap_err().contains("x,y"));
        assert!(parse_xy("a,2").unwrap_err().contains("x in"));
        assert!(parse_xy("1,NaN").unwrap_err().contains("finite"));
    }
}
