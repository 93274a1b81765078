//! The `kernels` bench group: in-process timings of the algorithmic kernels (HMM Baum-Welch per
//! iteration and the online step, case-1 plan, connector OCP at N = 50, the whole case-2 think,
//! the think jobs of the recorded corpus per kind ([`crate::think_corpus`]), the collision
//! verifier per trajectory), against the reference figures the issues quote; the
//! case-1 plan and the connector against CasADi/IPOPT solving the same OCP in the same run
//! ([`crate::ipopt`]).
//!
//! Each repetition is timed with the monotonic clock around one call; the online step, far
//! shorter than a clock read, is timed in batches of [`ONLINE_BATCH`] steps and each batch
//! records its mean per step.

use std::hint::black_box;

use hir::baum_welch::{em_iteration, TrainOptions};
use hir::online::{DecoderOptions, OnlineDecoder};
use operator_model::generator::{generate, true_model, GeneratorOptions};
use planner::ocp::{solve_connector, OcpOptions};
use planner::plan::{plan, ExploreOptions, PlanOptions, PlanRequest};
use planner::verify::{verify, VerifyTolerances};
use shared::clock::monotonic_ns;
use shared::scenario::Scenario;
use shared::state::FullState;
use shared::vehicle::VehicleParams;
use splice::planner_api::OcpSplicePlanner;
use splice::think::think;
use splice::SamplingSettings;
use vehicle_model::trajectory::Trajectory;

use crate::cli::Settings;
use crate::clock::process_cpu_ns;
use crate::ipopt::{self, Reference};
use crate::stats::{Recorder, Summary};
use crate::table::{Baseline, Outcome, Row};

const GROUP: &str = "kernels";

/// Row id of IPOPT's connector solve (the baseline of the connector row).
pub const IPOPT_CONNECTOR_ID: &str = "kernels.ipopt.connector_n50";
/// Row id of IPOPT's case-1 solve (the baseline of the case-1 plan row).
pub const IPOPT_CASE1_ID: &str = "kernels.ipopt.case1";
/// The paper's connecting-trajectory time in MATLAB (section 5.3.2), ns.
pub const PAPER_THINK_NS: u64 = 3_865_700_000;
/// The planner's design target for the case-1 plan, ns.
pub const CASE1_TARGET_NS: u64 = 100_000_000;
/// The splicer's design target for the case-2 think (p99), ns.
pub const THINK_TARGET_NS: u64 = 50_000_000;
/// Target for the HMM online step (design brief: well under a microsecond), ns.
pub const ONLINE_STEP_TARGET_NS: u64 = 1_000;
/// Online steps per timed batch.
pub const ONLINE_BATCH: u64 = 100;

/// Times `reps` calls of `f` after `warmup` untimed ones; the first error stops the row.
pub fn time_reps<F>(reps: u64, warmup: u64, mut f: F) -> Result<Summary, String>
where
    F: FnMut() -> Result<(), String>,
{
    for _ in 0..warmup {
        f()?;
    }
    let mut rec = Recorder::new();
    for _ in 0..reps {
        let t0 = monotonic_ns();
        f()?;
        rec.record_ns(monotonic_ns() - t0);
    }
    rec.summary().ok_or_else(|| "no repetitions".to_string())
}

fn row_from(id: &str, name: &str, r: Result<Summary, String>) -> Row {
    match r {
        Ok(s) => Row::measured(id, GROUP, name, s),
        Err(e) => Row::with_outcome(id, GROUP, name, Outcome::Failed(e)),
    }
}

/// Baum-Welch: one EM iteration on the generator's default data (8 x 1500 = 12,000 samples).
fn baum_welch(settings: &Settings) -> Row {
    let id = "kernels.hir.baum_welch_iter";
    let name = "HMM Baum-Welch, one iteration (N = 8, 12,000 samples)";
    let run = || -> Result<(Summary, usize), String> {
        let gen = GeneratorOptions::default();
        let data = generate(&gen, 42).map_err(|e| e.to_string())?;
        let seqs: Vec<Vec<[f64; 2]>> = data.into_iter().map(|s| s.forces_n).collect();
        let n_samples = seqs.iter().map(Vec::len).sum();
        let mut model = true_model(&gen).map_err(|e| e.to_string())?;
        let opts = TrainOptions::default();
        let s = time_reps(settings.kernel_reps_slow, 2, || {
            let (next, ll) = em_iteration(&model, &seqs, &opts).map_err(|e| e.to_string())?;
            black_box(ll);
            model = next;
            Ok(())
        })?;
        Ok((s, n_samples))
    };
    match run() {
        Ok((s, n)) => Row::measured(id, GROUP, name, s).note(format!(
            "hir::baum_welch::em_iteration, {n} samples in 8 sequences, rayon E step on {} threads",
            rayon::current_num_threads()
        )),
        Err(e) => Row::with_outcome(id, GROUP, name, Outcome::Failed(e)),
    }
}

/// The online decoder step (forward filter + online Viterbi + change detector), N = 8, with the
/// online adaptation of A and B off or on ([`hir::AdaptOptions::default`]), on the same
/// generated stream.
fn online_step(settings: &Settings, adapt: bool) -> Row {
    let (id, name) = if adapt {
        (
            "kernels.hir.online_step_adapting",
            "HMM online step with adaptation (A and B, rollback check; N = 8)",
        )
    } else {
        (
            "kernels.hir.online_step",
            "HMM online step (forward + Viterbi + detector, N = 8)",
        )
    };
    let run = || -> Result<Summary, String> {
        let gen = GeneratorOptions::default();
        let model = true_model(&gen).map_err(|e| e.to_string())?;
        let data = generate(&gen, 7).map_err(|e| e.to_string())?;
        let forces: Vec<[f64; 2]> = data.into_iter().flat_map(|s| s.forces_n).collect();
        if forces.is_empty() {
            return Err("generator produced no samples".into());
        }
        let options = DecoderOptions {
            adaptation: adapt.then(hir::AdaptOptions::default),
            ..DecoderOptions::default()
        };
        let mut dec = OnlineDecoder::new(&model, options).map_err(|e| e.to_string())?;
        let mut rec = Recorder::new();
        let batches = (settings.kernel_reps_fast / ONLINE_BATCH).max(1);
        let mut k = 0usize;
        for b in 0..batches + 10 {
            let t0 = monotonic_ns();
            for _ in 0..ONLINE_BATCH {
                let f = forces[k];
                k = (k + 1) % forces.len();
                black_box(dec.step(black_box(f[0]), black_box(f[1])));
            }
            let dt = monotonic_ns() - t0;
            if b >= 10 {
                rec.record_ns(dt / ONLINE_BATCH);
            }
        }
        rec.summary().ok_or_else(|| "no batches".into())
    };
    row_from(id, name, run())
        .note(format!(
            "mean per step over batches of {ONLINE_BATCH}; generated 8-sector forces"
        ))
        .baseline(Baseline::Constant {
            ns: ONLINE_STEP_TARGET_NS,
            label: "1 us target".into(),
        })
}

/// The reference connector: (0,0,0,2,0,0,0) -> (12,3,0.4,2,0,0,0), N = 50, no obstacles (the
/// one `bench/ipopt/ocp_ref.py connector` solves).
fn connector_n50(
    settings: &Settings,
    vehicle: &VehicleParams,
    ipopt: &Result<Reference, String>,
) -> (Row, Option<vehicle_model::trajectory::Trajectory>) {
    let id = "kernels.ocp.connector_n50";
    let name = "connector OCP, N = 50 ((0,0,0,v=2) -> (12,3,0.4,v=2))";
    let start = FullState {
        v_mps: 2.0,
        ..FullState::default()
    };
    let goal = FullState {
        x_m: 12.0,
        y_m: 3.0,
        theta_rad: 0.4,
        v_mps: 2.0,
        ..FullState::default()
    };
    let opts = OcpOptions::default();
    let mut last = None;
    let mut iters = 0usize;
    let mut cpu = Vec::new();
    let r = time_reps(settings.kernel_reps_slow, 1, || {
        let c0 = process_cpu_ns();
        let sol = solve_connector(vehicle, start, goal, 50, &opts).map_err(|e| e.to_string())?;
        cpu.push(process_cpu_ns() - c0);
        iters = sol.sqp_iterations;
        last = Some(sol);
        Ok(())
    });
    let note = last
        .as_ref()
        .map(|s| {
            format!(
                "planner::ocp::solve_connector; t_f {:.4} s{}, {} SQP iterations, {} QP \
                 solves; CPU p50 {:.1} ms",
                s.t_f_s,
                t_f_vs_ipopt(s.t_f_s, ipopt),
                iters,
                s.qp_solves,
                median_ms(&mut cpu)
            )
        })
        .unwrap_or_default();
    (
        row_from(id, name, r).note(note).vs(IPOPT_CONNECTOR_ID),
        last.map(|s| s.trajectory),
    )
}

/// The independent verifier on one trajectory against a case's obstacles.
fn verifier(
    settings: &Settings,
    scenario: &Scenario,
    traj: Option<&Trajectory>,
    what: &str,
) -> Row {
    let id = "kernels.planner.verify";
    let name = "collision verifier (fine RK4 + bounds + footprint vs polygons), per trajectory";
    let Some(traj) = traj else {
        return Row::not_built(id, GROUP, name, "no trajectory to verify");
    };
    let Ok(case) = scenario.case(1) else {
        return Row::with_outcome(
            id,
            GROUP,
            name,
            Outcome::Failed("scenario has no case 1".into()),
        );
    };
    let tol = VerifyTolerances::default();
    let mut passed = false;
    let r = time_reps(settings.kernel_reps_slow.max(20), 2, || {
        let rep = verify(
            traj,
            &scenario.vehicle,
            &case.obstacles,
            &scenario.bounds,
            &tol,
        );
        passed = rep.passed;
        black_box(rep);
        Ok(())
    });
    row_from(id, name, r).note(format!(
        "planner::verify::verify on {what} ({} samples) vs the {} case-1 obstacles; passed = {passed}",
        traj.samples.len(),
        case.obstacles.len()
    ))
}

/// The case-1 plan start -> goal with the planner's default options.
fn case1_plan(
    settings: &Settings,
    scenario: &Scenario,
    ipopt: &Result<Reference, String>,
) -> (Row, Option<Trajectory>) {
    let id = "kernels.planner.case1";
    let name = "planner: case-1 plan start -> goal (hybrid A* + corridor + OCP + verify)";
    // against IPOPT's solve of the same case when it ran, else against the target
    let target = match ipopt {
        Ok(_) => Baseline::Row(IPOPT_CASE1_ID.into()),
        Err(_) => Baseline::Constant {
            ns: CASE1_TARGET_NS,
            label: "100 ms target".into(),
        },
    };
    let case = match scenario.case(1) {
        Ok(c) => c,
        Err(e) => {
            return (
                Row::with_outcome(id, GROUP, name, Outcome::Failed(e.to_string())).baseline(target),
                None,
            )
        }
    };
    let req = PlanRequest {
        vehicle: &scenario.vehicle,
        bounds: scenario.bounds,
        obstacles: &case.obstacles,
        start: FullState::at_rest(case.start.x, case.start.y, case.start.theta),
        goal: FullState::at_rest(case.goal.x, case.goal.y, case.goal.theta),
        via: &[],
        options: PlanOptions::default(),
    };
    let mut last = None;
    let mut cpu = Vec::new();
    let r = time_reps(settings.kernel_reps_slow, 1, || {
        let c0 = process_cpu_ns();
        let out = plan(&req).map_err(|e| e.to_string())?;
        cpu.push(process_cpu_ns() - c0);
        last = Some(out);
        Ok(())
    });
    let note = last
        .as_ref()
        .map(|o| {
            format!(
                "planner::plan::plan; t_f {:.3} s{}, {} OCP solves, {} SQP iterations, \
                 verified {}; CPU p50 {:.1} ms; target 100 ms",
                o.report.t_f_s,
                t_f_vs_ipopt(o.report.t_f_s, ipopt),
                o.report.ocp_solves,
                o.report.sqp_iterations,
                o.report.verified,
                median_ms(&mut cpu)
            )
        })
        .unwrap_or_default();
    (
        row_from(id, name, r).note(note).baseline(target),
        last.map(|o| o.trajectory),
    )
}

/// Reference results of the planning set (exhaustive mode), as the planner's tests use them.
const PLANNING_SET_REFERENCE: &str =
    include_str!("../../slave/planner/tests/data/random_set_exhaustive.csv");

/// One paper plan (case and poses as named), timed over repetitions with the default planner;
/// the note gives t_f, CPU p50 and the t_f ratio to the exhaustive mode (one exhaustive plan).
#[allow(clippy::too_many_arguments)]
fn paper_plan(
    settings: &Settings,
    scenario: &Scenario,
    id: &str,
    name: &str,
    case_id: u32,
    repaired: bool,
    via_middle: bool,
    options: PlanOptions,
    ipopt_s: Option<f64>,
) -> Row {
    let target = Baseline::Constant {
        ns: CASE1_TARGET_NS,
        label: "100 ms target".into(),
    };
    let case = match scenario.case(case_id).map(|c| {
        if repaired {
            c.repaired_case().unwrap_or_else(|| c.clone())
        } else {
            c.clone()
        }
    }) {
        Ok(c) => c,
        Err(e) => {
            return Row::with_outcome(id, GROUP, name, Outcome::Failed(e.to_string()))
                .baseline(target)
        }
    };
    let via = if via_middle {
        case.middle_goals.clone()
    } else {
        Vec::new()
    };
    let req = PlanRequest {
        vehicle: &scenario.vehicle,
        bounds: scenario.bounds,
        obstacles: &case.obstacles,
        start: FullState::at_rest(case.start.x, case.start.y, case.start.theta),
        goal: FullState::at_rest(case.goal.x, case.goal.y, case.goal.theta),
        via: &via,
        options,
    };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build();
    let Ok(pool) = pool else {
        return Row::with_outcome(id, GROUP, name, Outcome::Failed("rayon pool".into()));
    };
    let mut last = None;
    let mut cpu = Vec::new();
    let reps = settings.kernel_reps_slow.min(20);
    let r = time_reps(reps, 1, || {
        let c0 = process_cpu_ns();
        let out = pool.install(|| plan(&req)).map_err(|e| e.to_string())?;
        cpu.push(process_cpu_ns() - c0);
        last = Some(out);
        Ok(())
    });
    let exhaustive = pool
        .install(|| {
            plan(&PlanRequest {
                options: PlanOptions {
                    explore: ExploreOptions::exhaustive(),
                    ..req.options.clone()
                },
                ..req.clone()
            })
        })
        .ok()
        .map(|o| o.report.t_f_s);
    let note = last
        .as_ref()
        .map(|o| {
            format!(
                "planner::plan::plan, 2 threads; t_f {:.3} s (exhaustive {}{}), warm start {} of {}, \
                 {} OCP solves, verified {}; CPU p50 {:.1} ms; target 100 ms p99",
                o.report.t_f_s,
                exhaustive.map_or("n/a".into(), |e| format!(
                    "{e:.3} s, x{:.4}",
                    o.report.t_f_s / e
                )),
                ipopt_s.map_or(String::new(), |i| format!(
                    "; IPOPT {i:.4} s, x{:.4}",
                    o.report.t_f_s / i
                )),
                o.report.chosen_warm_start,
                o.report.explored_warm_starts,
                o.report.ocp_solves,
                o.report.verified,
                median_ms(&mut cpu)
            )
        })
        .unwrap_or_default();
    row_from(id, name, r).note(note).baseline(target)
}

/// The planning set (first 50 scenes of `planner::scenes::planning_set`), one default plan per
/// scene on 2 threads: plan time over the scenes, t_f against the stored exhaustive results.
fn planning_set_row(settings: &Settings, vehicle: &VehicleParams) -> Row {
    let id = "kernels.planner.random_set";
    let n = if settings.quick { 20 } else { 50 };
    let name = format!("planner: random planning set, {n} scenes, one plan each, 2 threads");
    let target = Baseline::Constant {
        ns: CASE1_TARGET_NS,
        label: "100 ms target".into(),
    };
    let reference = planner::scenes::parse_reference(PLANNING_SET_REFERENCE).unwrap_or_default();
    let Ok(pool) = rayon::ThreadPoolBuilder::new().num_threads(2).build() else {
        return Row::with_outcome(id, GROUP, name, Outcome::Failed("rayon pool".into()));
    };
    let mut rec = Recorder::new();
    let mut cpu = Vec::new();
    let (mut ratios, mut failed) = (Vec::new(), 0);
    for sc in planner::scenes::planning_set(n, vehicle) {
        let req = sc.request(vehicle, PlanOptions::default());
        let (t0, c0) = (monotonic_ns(), process_cpu_ns());
        match pool.install(|| plan(&req)) {
            Ok(out) => {
                rec.record_ns(monotonic_ns() - t0);
                cpu.push(process_cpu_ns() - c0);
                if let Some(r) = reference.iter().find(|r| r.seed == sc.seed) {
                    ratios.push(out.report.t_f_s / r.t_f_s);
                }
            }
            Err(_) => failed += 1,
        }
    }
    ratios.sort_by(f64::total_cmp);
    let within = |f: f64| ratios.iter().filter(|&&x| x <= 1.0 + f).count();
    let note = format!(
        "planner::plan::plan on planner::scenes::planning_set({n}); {failed} failed; t_f / exhaustive: \
         within 1 % on {} of {}, within 3 % on {}, max x{:.4}; CPU p50 {:.1} ms; target 100 ms p99",
        within(0.01),
        ratios.len(),
        within(0.03),
        ratios.last().copied().unwrap_or(f64::NAN),
        median_ms(&mut cpu)
    );
    match rec.summary() {
        Some(s) => Row::measured(id, GROUP, name, s)
            .note(note)
            .baseline(target),
        None => Row::with_outcome(id, GROUP, name, Outcome::Failed(note)),
    }
}

/// Median of CPU times (ns) in ms; NaN when empty.
fn median_ms(ns: &mut [u64]) -> f64 {
    ns.sort_unstable();
    ns.get(ns.len() / 2).map_or(f64::NAN, |&v| v as f64 / 1e6)
}

/// ` (IPOPT 4.3375 s, x1.000)`: our t_f against IPOPT's, or nothing without a reference.
fn t_f_vs_ipopt(t_f_s: f64, ipopt: &Result<Reference, String>) -> String {
    match ipopt {
        Ok(r) => format!(" (IPOPT {:.4} s, x{:.3})", r.t_f_s, t_f_s / r.t_f_s),
        Err(_) => String::new(),
    }
}

/// Mean intended ms, mean connectors ms, mean connectors solved of a think row.
type ThinkSplit = (f64, f64, f64);

/// The whole case-2 think (as `bench/benches/think.rs`): original planned without the revealed
/// obstacle, temporary goal of the splice module's case-2 setting, then one `think` per run on a
/// 2-thread rayon pool.
fn case2_think(settings: &Settings, scenario: &Scenario) -> Row {
    let id = "kernels.splice.think_case2";
    let base = Baseline::Constant {
        ns: PAPER_THINK_NS,
        label: "paper 3.87 s".into(),
    };
    let sampling = SamplingSettings::default();
    let name = format!(
        "case-2 think (intended + {}x{} connectors + selection), 2 threads",
        sampling.n_original, sampling.n_intention
    );
    let run = || -> Result<(Summary, f64, ThinkSplit), String> {
        let planner = OcpSplicePlanner::new(scenario.vehicle);
        let job = splice::cases::case2_think(scenario, &planner, sampling)
            .map_err(|e| splice::error::error_chain(&e))?
            .job;
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .map_err(|e| e.to_string())?;
        let mut cost_s = 0.0;
        // Sums of the intended / connector split and of the solved connectors over the runs.
        let mut split = (0.0, 0.0, 0usize, 0usize);
        let s = time_reps(settings.kernel_reps_slow, 1, || {
            let out = pool
                .install(|| think(&planner, &job, None, &|| false))
                .map_err(|e| e.to_string())?;
            cost_s = out.selection.integrated.trajectory.duration_s();
            split.0 += out.intended_ms;
            split.1 += out.connectors_ms;
            split.2 += out.selection.solved_count();
            split.3 += 1;
            Ok(())
        })?;
        let runs = split.3.max(1) as f64;
        let split = (split.0 / runs, split.1 / runs, split.2 as f64 / runs);
        Ok((s, cost_s, split))
    };
    match run() {
        Ok((s, cost, (int_ms, conn_ms, solved))) => {
            Row::measured(id, GROUP, name, s).note(format!(
                "splice::think::think with OcpSplicePlanner; mean intended {int_ms:.0} ms + \
             connectors {conn_ms:.0} ms ({solved:.1} of 9 solved, rest pruned); integrated cost \
             {cost:.3} s; target p99 <= 50 ms"
            ))
        }
        // The splicer's planner adapter reports this until `plan` is wired into it.
        Err(e) if e.contains("not merged yet") => Row::not_built(
            id,
            GROUP,
            name,
            "splice OcpSplicePlanner::intended (plan not wired)",
        ),
        Err(e) => Row::with_outcome(id, GROUP, name, Outcome::Failed(e)),
    }
    .baseline(base)
}

/// A paper-case plan row: id, label, case, repaired poses, via the middle goals, the options,
/// and the IPOPT reference t_f (s) when there is one.
type PaperPlanRow = (
    &'static str,
    &'static str,
    u32,
    bool,
    bool,
    PlanOptions,
    Option<f64>,
);

/// Runs the group and returns its rows.
pub fn run(settings: &Settings, progress: &mut dyn FnMut(&str)) -> Vec<Row> {
    let mut rows = Vec::new();
    progress("kernels.hir.baum_welch_iter");
    rows.push(baum_welch(settings));
    progress("kernels.hir.online_step");
    rows.push(online_step(settings, false));
    progress("kernels.hir.online_step_adapting");
    rows.push(online_step(settings, true));
    let scenario = Scenario::paper();
    let vehicle = scenario.as_ref().map(|s| s.vehicle).unwrap_or_default();
    progress("kernels.ipopt.setup");
    let python = ipopt::prepare(settings.ipopt, &mut *progress);
    progress(IPOPT_CASE1_ID);
    let reps = if settings.quick { 10 } else { 30 };
    let ipopt_case1 = ipopt::solve(&python, &["case", "--case", "1"], reps);
    rows.push(ipopt::row(
        IPOPT_CASE1_ID,
        GROUP,
        "CasADi/IPOPT: case-1 OCP start -> goal, N = 100, exact footprint distances",
        &ipopt_case1,
    ));
    progress("kernels.planner.case1");
    let case1_traj = match &scenario {
        Ok(sc) => {
            let (row, traj) = case1_plan(settings, sc, &ipopt_case1);
            rows.push(row);
            traj
        }
        Err(e) => {
            rows.push(Row::with_outcome(
                "kernels.planner.case1",
                GROUP,
                "planner: case-1 plan start -> goal",
                Outcome::Failed(e.to_string()),
            ));
            None
        }
    };
    if let Ok(sc) = &scenario {
        let single = PlanOptions {
            explore: ExploreOptions::off(),
            ocp: OcpOptions::default(),
            ..PlanOptions::default()
        };
        let paper: [PaperPlanRow; 5] = [
            (
                "kernels.planner.case1_single",
                "planner: case-1 plan, one warm start, held first control (the planner without exploration)",
                1,
                false,
                false,
                single,
                None,
            ),
            (
                "kernels.planner.case1_explore",
                "planner: case-1 plan, explore-then-refine (default), 2 threads",
                1,
                false,
                false,
                PlanOptions::default(),
                Some(10.0995),
            ),
            (
                "kernels.planner.case2_repaired",
                "planner: case-2 plan between the repaired poses, all obstacles, 2 threads",
                2,
                true,
                false,
                PlanOptions::default(),
                Some(17.074),
            ),
            (
                "kernels.planner.case3_repaired",
                "planner: case-3 plan start -> repaired goal, 2 threads",
                3,
                true,
                false,
                PlanOptions::default(),
                Some(9.627),
            ),
            (
                "kernels.planner.case3_via_repaired",
                "planner: case-3 plan via the repaired middle goals, 2 threads",
                3,
                true,
                true,
                PlanOptions::default(),
                None,
            ),
        ];
        for (id, name, case, repaired, via, options, ipopt_s) in paper {
            progress(id);
            rows.push(paper_plan(
                settings, sc, id, name, case, repaired, via, options, ipopt_s,
            ));
        }
    }
    progress("kernels.planner.random_set");
    rows.push(planning_set_row(settings, &vehicle));
    progress(IPOPT_CONNECTOR_ID);
    let ipopt_connector = ipopt::solve(&python, &["connector"], settings.kernel_reps_slow);
    rows.push(ipopt::row(
        IPOPT_CONNECTOR_ID,
        GROUP,
        "CasADi/IPOPT: connector OCP, N = 50 ((0,0,0,v=2) -> (12,3,0.4,v=2))",
        &ipopt_connector,
    ));
    progress("kernels.ocp.connector_n50");
    let (row, connector_traj) = connector_n50(settings, &vehicle, &ipopt_connector);
    rows.push(row);
    progress("kernels.splice.think_case2");
    rows.push(match &scenario {
        Ok(sc) => case2_think(settings, sc),
        Err(e) => Row::with_outcome(
            "kernels.splice.think_case2",
            GROUP,
            "case-2 think",
            Outcome::Failed(e.to_string()),
        ),
    });
    rows.extend(crate::think_corpus::kernel_rows(
        &settings.corpus,
        settings.corpus_reps,
        &mut *progress,
    ));
    progress("kernels.planner.verify");
    let (traj, what) = match (&case1_traj, &connector_traj) {
        (Some(t), _) => (Some(t), "the case-1 plan"),
        (None, t) => (t.as_ref(), "the N = 50 connector"),
    };
    rows.push(match &scenario {
        Ok(sc) => verifier(settings, sc, traj, what),
        Err(e) => Row::with_outcome(
            "kernels.planner.verify",
            GROUP,
            "collision verifier, per trajectory",
            Outcome::Failed(e.to_string()),
        ),
    });
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_reps_counts_and_propagates_errors() {
        let mut calls = 0;
        let s = time_reps(5, 2, || {
            calls += 1;
            Ok(())
        })
        .expect("ok");
        assert_eq!((s.count, calls), (5, 7));
        let mut n = 0;
        let e = time_reps(5, 0, || {
            n += 1;
            if n == 3 {
                Err("third failed".into())
            } else {
                Ok(())
            }
        })
        .expect_err("fails");
        assert_eq!(e, "third failed");
        assert!(time_reps(0, 0, || Ok(())).is_err());
    }
}
