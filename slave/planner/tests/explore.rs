//! Explore-then-refine quality (`planner::plan` with its default [`ExploreOptions`]): paper
//! case 3 between its repaired poses against the independent CasADi/IPOPT optimum, a fixed
//! subset of the random planning set against the stored exhaustive-mode results, and the same
//! plan for any rayon pool width.

use planner::plan::{
    plan, ExploreOptions, GuessResampling, PlanOptions, PlanOutput, PlanRequest,
    DEFAULT_WARM_STARTS,
};
use planner::scenes::{parse_reference, planning_set, ReferenceRow};
use planner::verify::{verify, VerifyTolerances};
use shared::scenario::{Bounds, Obstacle, Scenario};
use shared::state::FullState;
use shared::vehicle::VehicleParams;

/// The stored exhaustive-mode results of the planning set; regenerate with
/// `cargo build --workspace --release --bins && ./target/release/slave plan-set --scenes 50
/// --exhaustive --write-reference slave/planner/tests/data/random_set_exhaustive.csv`.
const REFERENCE: &str = include_str!("data/random_set_exhaustive.csv");

/// Case 3's start -> goal optimum of the independent CasADi/IPOPT solve (bench/ipopt/ocp_ref.py
/// `--free-start-control`: RK4 multiple shooting, N = 100, exact disk-polygon distances, first
/// interval's control free), between the repaired poses, s.
const IPOPT_CASE3_REPAIRED_S: f64 = 9.627;

/// How far above the IPOPT optimum the default planner's case-3 t_f may be. The target is 1 %;
/// the explore-then-refine planner reaches 10.095 s (x1.049; 10.248 s, x1.064, without the
/// integrated refinement guess), the planner without exploration 16.23 s (x1.686), so this
/// bound guards the gain while the last 4 % are open.
const CASE3_BOUND: f64 = 1.055;

/// The request from `start` to `goal` (both at rest) in scenario `s`.
fn case_request<'a>(
    s: &'a Scenario,
    obstacles: &'a [Obstacle],
    start: shared::scenario::Pose,
    goal: shared::scenario::Pose,
    options: PlanOptions,
) -> PlanRequest<'a> {
    PlanRequest {
        vehicle: &s.vehicle,
        bounds: s.bounds,
        obstacles,
        start: FullState::at_rest(start.x, start.y, start.theta),
        goal: FullState::at_rest(goal.x, goal.y, goal.theta),
        via: &[],
        options,
    }
}

fn plan_case(
    s: &Scenario,
    obstacles: &[Obstacle],
    start: shared::scenario::Pose,
    goal: shared::scenario::Pose,
    options: PlanOptions,
) -> PlanOutput {
    plan(&case_request(s, obstacles, start, goal, options)).expect("plans")
}

#[test]
fn paper_case_3_repaired_is_near_the_ipopt_optimum_and_verified() {
    let s = Scenario::paper().unwrap();
    let c = s
        .case(3)
        .unwrap()
        .repaired_case()
        .expect("case 3 has repaired poses");
    let out = plan_case(&s, &c.obstacles, c.start, c.goal, PlanOptions::default());
    let r = &out.report;
    assert!(r.verified);
    let again = verify(
        &out.trajectory,
        &s.vehicle,
        &c.obstacles,
        &s.bounds,
        &VerifyTolerances::default(),
    );
    assert!(again.passed, "{again:?}");
    assert!(
        r.t_f_s <= IPOPT_CASE3_REPAIRED_S * CASE3_BOUND,
        "t_f {} s against IPOPT {} s: {r:?}",
        r.t_f_s,
        IPOPT_CASE3_REPAIRED_S
    );
    assert!(r.explored_warm_starts > 1, "{r:?}");
}

/// Case 3's best screened plan (13 intervals of 0.79 s), interpolated to the refinement's 31
/// nodes, leads the refinement to 12.6 s, slower than the screened 10.248 s; integrated with its
/// held controls it refines to 10.095 s. The fallback guess is tried only then.
#[test]
fn a_refinement_slower_than_the_screened_plan_is_retried_from_the_integrated_guess() {
    let s = Scenario::paper().unwrap();
    let c = s.case(3).unwrap().repaired_case().unwrap();
    let only_interpolated = PlanOptions {
        explore: ExploreOptions {
            refine_guesses: vec![GuessResampling::Interpolated],
            ..ExploreOptions::default()
        },
        ..PlanOptions::default()
    };
    let first = plan_case(&s, &c.obstacles, c.start, c.goal, only_interpolated);
    assert!(!first.report.refined, "{:?}", first.report);
    let default = plan_case(&s, &c.obstacles, c.start, c.goal, PlanOptions::default());
    assert!(default.report.refined, "{:?}", default.report);
    assert_eq!(
        default.report.refine_guess,
        Some(GuessResampling::Integrated)
    );
    assert!(
        default.report.t_f_s < first.report.t_f_s - 0.1,
        "{} against {}",
        default.report.t_f_s,
        first.report.t_f_s
    );
    // Where the interpolated refinement beats its screened plan (case 1), it is kept.
    let c1 = s.case(1).unwrap();
    let one = plan_case(&s, &c1.obstacles, c1.start, c1.goal, PlanOptions::default());
    assert_eq!(one.report.refine_guess, Some(GuessResampling::Interpolated));
}

#[test]
fn the_default_planner_is_within_three_percent_of_the_stored_exhaustive_results() {
    let v = VehicleParams::default();
    let reference: Vec<ReferenceRow> = parse_reference(REFERENCE).unwrap();
    assert!(!reference.is_empty());
    // A fixed subset (the first three scenes) keeps the test short.
    let scenes = planning_set(3, &v);
    for sc in &scenes {
        let row = reference
            .iter()
            .find(|r| r.seed == sc.seed)
            .expect("every scene has a reference row");
        let out = plan(&sc.request(&v, PlanOptions::default()))
            .unwrap_or_else(|e| panic!("seed {}: {e}", sc.seed));
        assert!(out.report.verified);
        let ratio = out.report.t_f_s / row.t_f_s;
        assert!(
            ratio <= 1.03,
            "seed {}: t_f {} s against exhaustive {} s (x{ratio:.4})",
            sc.seed,
            out.report.t_f_s,
            row.t_f_s
        );
    }
}

#[test]
fn the_plan_is_identical_for_any_pool_width() {
    let s = Scenario::paper().unwrap();
    let c = s.case(1).unwrap();
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| plan_case(&s, &c.obstacles, c.start, c.goal, PlanOptions::default()))
    };
    let one = run(1);
    assert!(one.report.explored_warm_starts > 1);
    for threads in [2, 3] {
        let other = run(threads);
        assert_eq!(other.trajectory, one.trajectory, "{threads} threads");
        assert_eq!(other.report.screened_t_f_s, one.report.screened_t_f_s);
        assert_eq!(other.report.chosen_warm_start, one.report.chosen_warm_start);
    }
}

/// Exploration applies to plans from rest by default; a plan from a moving start (the think's
/// intended plan) uses one warm start, and `ExploreOptions::off` turns it off.
#[test]
fn exploration_applies_to_plans_from_rest_only_by_default() {
    let v = VehicleParams::default();
    let bounds = Bounds::square(25.0);
    let post = Obstacle {
        vertices: vec![[4.0, -1.0], [6.0, -1.0], [6.0, 1.0], [4.0, 1.0]],
    };
    let obstacles = [post];
    let mut req = PlanRequest {
        vehicle: &v,
        bounds,
        obstacles: &obstacles,
        start: FullState::at_rest(-8.0, 0.0, 0.0),
        goal: FullState::at_rest(16.0, 2.0, 0.0),
        via: &[],
        options: PlanOptions::default(),
    };
    let from_rest = plan(&req).unwrap();
    assert_eq!(
        from_rest.report.explored_warm_starts,
        ExploreOptions::default().warm_starts.len()
    );
    req.start.v_mps = 1.5;
    let moving = plan(&req).unwrap();
    assert_eq!(moving.report.explored_warm_starts, 1);
    assert!(!moving.report.refined);
    req.start.v_mps = 0.0;
    req.options.explore = ExploreOptions::off();
    let off = plan(&req).unwrap();
    assert_eq!(off.report.explored_warm_starts, 1);
    let mut bad = PlanOptions::default();
    bad.explore.screen_intervals_per_s = 0.0;
    req.options = bad;
    assert!(plan(&req).is_err());
    let mut bad = PlanOptions::default();
    bad.explore.screen_max_attempts = 0;
    req.options = bad;
    let err = plan(&req).unwrap_err().to_string();
    assert!(err.contains("screen_max_attempts"), "{err}");
}

/// Configurations whose hybrid A* searches return the same paths share one screening solve:
/// the default warm starts listed twice plan the same trajectory with the same OCP solves.
#[test]
fn configurations_with_the_same_warm_paths_share_one_solve() {
    let s = Scenario::paper().unwrap();
    let c = s.case(1).unwrap();
    let once = plan_case(&s, &c.obstacles, c.start, c.goal, PlanOptions::default());
    let mut twice = PlanOptions::default();
    twice
        .explore
        .warm_starts
        .extend_from_slice(&DEFAULT_WARM_STARTS);
    let twice = plan_case(&s, &c.obstacles, c.start, c.goal, twice);
    let n = DEFAULT_WARM_STARTS.len();
    assert_eq!(twice.report.explored_warm_starts, 2 * n);
    assert_eq!(twice.trajectory, once.trajectory);
    assert_eq!(twice.report.ocp_solves, once.report.ocp_solves);
    assert_eq!(
        twice.report.screened_t_f_s[n..],
        once.report.screened_t_f_s[..]
    );
    // Case 1's five searches return three distinct path sets.
    let distinct = once
        .report
        .screened_t_f_s
        .iter()
        .enumerate()
        .filter(|(i, t)| !once.report.screened_t_f_s[..*i].contains(t))
        .count();
    assert!(distinct < n, "{:?}", once.report.screened_t_f_s);
}

/// A screened plan that cuts a corner between its coarse nodes (it fails verification at the
/// screening resolution) is still refined when it screened faster than every verified one:
/// scene 3 of the planning set, whose best route comes from such a plan.
#[test]
fn a_screened_plan_that_fails_verification_is_refined_when_it_screened_fastest() {
    let v = VehicleParams::default();
    let reference: Vec<ReferenceRow> = parse_reference(REFERENCE).unwrap();
    let sc = planning_set(4, &v)
        .into_iter()
        .find(|s| s.seed == 3)
        .expect("scene 3");
    let out = plan(&sc.request(&v, PlanOptions::default())).expect("plans");
    let r = &out.report;
    assert!(r.verified && r.refined, "{r:?}");
    assert!(!r.screened_verified[r.chosen_warm_start], "{r:?}");
    let best_verified_screen = r
        .screened_t_f_s
        .iter()
        .zip(&r.screened_verified)
        .filter_map(|(t, v)| t.filter(|_| *v))
        .fold(f64::INFINITY, f64::min);
    assert!(r.t_f_s < best_verified_screen, "{r:?}");
    let row = reference.iter().find(|r| r.seed == 3).unwrap();
    assert!(
        r.t_f_s <= row.t_f_s * 1.01,
        "t_f {} against {}",
        r.t_f_s,
        row.t_f_s
    );
}

/// A deadline that passes while the candidates are screened gives the best verified candidate
/// that finished (`PlanReport::deadline_cut`, never refined and never better than the whole
/// exploration), or the typed deadline error when none finished; never another error and
/// never an unverified plan. Deadlines at fractions of the unhurried plan's time, on one
/// thread so the candidates finish one after another.
#[test]
fn a_deadline_during_screening_keeps_the_best_candidate_that_finished() {
    use std::time::{Duration, Instant};
    let s = Scenario::paper().unwrap();
    let c = s.case(1).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let t = Instant::now();
    let full =
        pool.install(|| plan_case(&s, &c.obstacles, c.start, c.goal, PlanOptions::default()));
    let full_s = t.elapsed().as_secs_f64();
    assert!(full.report.verified && !full.report.deadline_cut);
    let mut outcomes = Vec::new();
    for k in 1..=24 {
        let fraction = k as f64 / 20.0;
        let options = PlanOptions {
            deadline: Some(Instant::now() + Duration::from_secs_f64(fraction * full_s)),
            ..PlanOptions::default()
        };
        let req = case_request(&s, &c.obstacles, c.start, c.goal, options);
        match pool.install(|| plan(&req)) {
            Ok(out) => {
                assert!(out.report.verified, "fraction {fraction}");
                let v = verify(
                    &out.trajectory,
                    &s.vehicle,
                    &c.obstacles,
                    &s.bounds,
                    &VerifyTolerances::default(),
                );
                assert!(v.passed, "fraction {fraction}: {v:?}");
                if out.report.deadline_cut {
                    assert!(!out.report.refined, "fraction {fraction}");
                    assert!(
                        out.report.t_f_s >= full.report.t_f_s - 1e-6,
                        "fraction {fraction}"
                    );
                }
                outcomes.push((fraction, Some(out.report.deadline_cut), out.report.t_f_s));
            }
            Err(planner::plan::PlanError::DeadlineExceeded { .. }) => {
                outcomes.push((fraction, None, f64::NAN))
            }
            Err(e) => panic!("fraction {fraction}: {e}"),
        }
    }
    // Between "nothing finished" and "everything finished" some deadline falls while the
    // candidates are screened (on this machine 0.2-0.5 of the unhurried time): there the plan
    // is cut, not failed.
    assert!(
        outcomes.iter().any(|(_, cut, _)| *cut == Some(true)),
        "unhurried {full_s:.3} s; (fraction, deadline_cut, t_f): {outcomes:?}"
    );
}
