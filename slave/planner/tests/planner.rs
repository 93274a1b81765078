//! Behaviour of the whole planner (`planner::plan`): paper cases planned and verified,
//! colliding published poses moved or refused, infeasible requests rejected with typed errors,
//! and every returned trajectory passing the independent verifier (paper case 1 and seeded
//! random scenes).

use std::time::{Duration, Instant};

use planner::geometry::{disks_free, ObstacleField};
use planner::hybrid_astar::{HybridAstarConfig, HybridAstarError};
use planner::plan::{
    nearest_free, plan, PlanError, PlanOptions, PlanRequest, PosePolicy, MOVED_POSE_MARGIN_M,
    START_MARGIN_RAMP_S,
};
use planner::scenes::{random_scene, SceneSpec};
use planner::verify::{verify, StartMargin, VerifyTolerances};
use shared::scenario::{Bounds, Obstacle, Pose, Scenario};
use shared::state::FullState;
use shared::vehicle::VehicleParams;

fn paper() -> Scenario {
    Scenario::paper().expect("paper scenarios load")
}

fn at_rest(p: Pose) -> FullState {
    FullState::at_rest(p.x, p.y, p.theta)
}

fn request<'a>(
    v: &'a VehicleParams,
    bounds: Bounds,
    obstacles: &'a [Obstacle],
    start: FullState,
    goal: FullState,
) -> PlanRequest<'a> {
    PlanRequest {
        vehicle: v,
        bounds,
        obstacles,
        start,
        goal,
        via: &[],
        options: PlanOptions::default(),
    }
}

#[test]
fn paper_case_1_is_planned_verified_and_faster_than_its_warm_start() {
    let s = paper();
    let c = s.case(1).unwrap();
    let req = request(
        &s.vehicle,
        s.bounds,
        &c.obstacles,
        at_rest(c.start),
        at_rest(c.goal),
    );
    let out = plan(&req).expect("case 1 plans");
    let r = &out.report;
    assert!(r.verified);
    assert_eq!(out.trajectory.start_time_s(), 0.0);
    let again = verify(
        &out.trajectory,
        &s.vehicle,
        &c.obstacles,
        &s.bounds,
        &VerifyTolerances::default(),
    );
    assert!(again.passed, "{again:?}");
    let last = out.trajectory.samples.last().unwrap();
    assert!((last.state.x_m - c.goal.x).hypot(last.state.y_m - c.goal.y) < 1e-4);
    assert!(last.state.v_mps.abs() < 1e-4);
    // The minimum-time OCP beats the hybrid A* warm start and the straight-line lower bound
    // holds (21.9 m at <= 3 m/s after accelerating from rest).
    assert!(r.t_f_s < r.warm_start_t_f_s, "{r:?}");
    let dist = (c.goal.x - c.start.x).hypot(c.goal.y - c.start.y);
    assert!(r.t_f_s > dist / s.vehicle.v_max_mps, "{r:?}");
    assert_eq!(r.start_moved_m, 0.0);
    assert_eq!(r.goal_moved_m, 0.0);
    assert!(r.min_clearance_m > 0.0 && r.sqp_iterations > 0 && r.qp_solves >= r.sqp_iterations);
}

#[test]
fn colliding_published_poses_are_moved_and_reported_or_refused() {
    let s = paper();
    let v = s.vehicle;
    // (case, pose, expected colliding obstacle of the paper notes)
    let c2 = s.case(2).unwrap();
    let c3 = s.case(3).unwrap();
    for (obstacles, p) in [
        (&c2.obstacles, c2.start),
        (&c3.obstacles, c3.goal),
        (&c3.obstacles, c3.middle_goals[1]),
    ] {
        let field = ObstacleField::new(obstacles).unwrap();
        assert!(
            field.footprint_collides(&v, p.x, p.y, p.theta)
                || !disks_free(&v, &field, &s.bounds, [p.x, p.y, p.theta], 0.0)
        );
        let (q, moved) = nearest_free(&v, &field, &s.bounds, [p.x, p.y, p.theta], 2.0)
            .expect("a free pose within 2 m");
        assert!(moved > 0.0 && moved <= 2.0);
        assert!(((q[0] - p.x).hypot(q[1] - p.y) - moved).abs() < 1e-9);
        assert_eq!(q[2], p.theta);
        assert!(disks_free(
            &v,
            &field,
            &s.bounds,
            q,
            MOVED_POSE_MARGIN_M - 1e-9
        ));
        assert!(!field.footprint_collides(&v, q[0], q[1], q[2]));
    }
    // Refused when the policy says so: a typed error before any search.
    let mut req = request(
        &v,
        s.bounds,
        &c2.obstacles,
        at_rest(c2.start),
        at_rest(c2.goal),
    );
    req.options.pose_policy = PosePolicy::Refuse;
    assert!(matches!(
        plan(&req),
        Err(PlanError::StartInCollision { .. })
    ));
    let via = [c3.middle_goals[1]];
    let mut req = request(
        &v,
        s.bounds,
        &c3.obstacles,
        at_rest(c3.start),
        at_rest(c3.middle_goals[0]),
    );
    req.via = &via;
    req.options.pose_policy = PosePolicy::Refuse;
    assert!(
        matches!(plan(&req), Err(PlanError::GoalInCollision { ref what, .. }) if what == "via[0]")
    );
}

#[test]
fn infeasible_requests_give_typed_errors() {
    let v = VehicleParams::default();
    let b = Bounds {
        x_min: -25.0,
        x_max: 25.0,
        y_min: -25.0,
        y_max: 25.0,
    };
    let block = [Obstacle {
        vertices: vec![[0.0, 0.0], [12.0, 0.0], [12.0, 12.0], [0.0, 12.0]],
    }];
    let start = FullState::at_rest(-15.0, -15.0, 0.0);
    // Goal deep inside an obstacle: no free pose within the 2 m move limit.
    let e = plan(&request(
        &v,
        b,
        &block,
        start,
        FullState::at_rest(6.0, 6.0, 0.0),
    ))
    .unwrap_err();
    assert!(
        matches!(e, PlanError::GoalInCollision { ref what, .. } if what == "goal"),
        "{e}"
    );
    // Goal outside the map.
    let e = plan(&request(
        &v,
        b,
        &block,
        start,
        FullState::at_rest(30.0, 0.0, 0.0),
    ))
    .unwrap_err();
    assert!(
        matches!(e, PlanError::OutOfBounds { ref what, x_m, .. } if what == "goal" && x_m == 30.0),
        "{e}"
    );
    // Start outside the map.
    let e = plan(&request(
        &v,
        b,
        &block,
        FullState::at_rest(0.0, -26.0, 0.0),
        start,
    ))
    .unwrap_err();
    assert!(
        matches!(e, PlanError::OutOfBounds { ref what, .. } if what == "start"),
        "{e}"
    );
    // Non-finite input.
    let e = plan(&request(
        &v,
        b,
        &block,
        start,
        FullState::at_rest(f64::NAN, 0.0, 0.0),
    ))
    .unwrap_err();
    assert!(matches!(e, PlanError::InvalidRequest { .. }), "{e}");
    // A degenerate obstacle.
    let line = [Obstacle {
        vertices: vec![[0.0, 0.0], [1.0, 1.0]],
    }];
    let e = plan(&request(
        &v,
        b,
        &line,
        start,
        FullState::at_rest(10.0, -15.0, 0.0),
    ))
    .unwrap_err();
    assert!(matches!(e, PlanError::Geometry(_)), "{e}");
    // A goal enclosed by walls: hybrid A* exhausts its budget.
    let ring: Vec<Obstacle> = [
        [[10.0, 10.0], [22.0, 10.0], [22.0, 11.0], [10.0, 11.0]],
        [[10.0, 21.0], [22.0, 21.0], [22.0, 22.0], [10.0, 22.0]],
        [[10.0, 10.0], [11.0, 10.0], [11.0, 22.0], [10.0, 22.0]],
        [[21.0, 10.0], [22.0, 10.0], [22.0, 22.0], [21.0, 22.0]],
    ]
    .iter()
    .map(|r| Obstacle {
        vertices: r.to_vec(),
    })
    .collect();
    let mut req = request(&v, b, &ring, start, FullState::at_rest(15.0, 16.0, 0.0));
    req.options.astar = HybridAstarConfig {
        max_expansions: 2000,
        ..HybridAstarConfig::default()
    };
    let e = plan(&req).unwrap_err();
    assert!(
        matches!(
            e,
            PlanError::NoPath {
                leg: 0,
                source: HybridAstarError::NoPath { .. }
            }
        ),
        "{e}"
    );
    // A deadline already passed.
    let mut req = request(&v, b, &[], start, FullState::at_rest(10.0, -15.0, 0.0));
    req.options.deadline = Some(Instant::now() - Duration::from_millis(1));
    assert!(matches!(
        plan(&req),
        Err(PlanError::DeadlineExceeded { .. })
    ));
}

#[test]
fn every_plan_on_random_scenes_passes_the_verifier() {
    let v = VehicleParams::default();
    let spec = SceneSpec::default();
    let mut ok = 0;
    for seed in 0..3 {
        let sc = random_scene(seed, &spec, &v).unwrap();
        let req = request(
            &v,
            sc.bounds,
            &sc.obstacles,
            at_rest(sc.start),
            at_rest(sc.goal),
        );
        match plan(&req) {
            Ok(out) => {
                ok += 1;
                let r = verify(
                    &out.trajectory,
                    &v,
                    &sc.obstacles,
                    &sc.bounds,
                    &VerifyTolerances::default(),
                );
                assert!(r.passed, "seed {seed}: {r:?}");
                assert!(out.report.verified);
            }
            // Failure must be typed and must not be a verification bypass.
            Err(e) => eprintln!("seed {seed}: {e}"),
        }
    }
    assert!(ok >= 2, "only {ok} of 3 random scenes planned");
}

#[test]
fn paper_case_3_via_middle_goals_passes_them_in_order() {
    let s = paper();
    let c = s.case(3).unwrap();
    let mut req = request(
        &s.vehicle,
        s.bounds,
        &c.obstacles,
        at_rest(c.start),
        at_rest(c.goal),
    );
    req.via = &c.middle_goals;
    let out = plan(&req).expect("case 3 via middle goals plans");
    let r = &out.report;
    assert!(r.verified && r.via_moved_m.len() == 2);
    // Middle goal 2 overlaps obstacle 4 (paper notes) and is moved; middle goal 1 is free.
    assert_eq!(r.via_moved_m[0], 0.0);
    assert!(r.via_moved_m[1] > 0.0 && r.via_moved_m[1] <= 2.0);
    assert!(r.goal_moved_m > 0.0, "the case 3 goal overlaps obstacle 2");
    let pass_time = |p: Pose, tol: f64| {
        out.trajectory
            .samples
            .iter()
            .find(|q| (q.state.x_m - p.x).hypot(q.state.y_m - p.y) <= tol)
            .map(|q| q.t_s)
    };
    let t1 = pass_time(c.middle_goals[0], 1e-4).expect("passes middle goal 1 exactly");
    let t2 = pass_time(c.middle_goals[1], r.via_moved_m[1] + 1e-4).expect("passes middle goal 2");
    assert!(0.0 < t1 && t1 < t2 && t2 < r.t_f_s);
    let again = verify(
        &out.trajectory,
        &s.vehicle,
        &c.obstacles,
        &s.bounds,
        &VerifyTolerances::default(),
    );
    assert!(again.passed, "{again:?}");
}

/// Robustness of the node policy: every paper configuration (case 1, case 2 with and without
/// obstacle 5, case 3, case 3 via the middle goals) plans and verifies at 2, 3 and 4 intervals
/// per second of warm start. Correctness only (no timing).
#[test]
fn paper_cases_plan_and_verify_at_two_three_and_four_intervals_per_second() {
    let s = paper();
    // (case, obstacle left out (1-based), via middle goals)
    let configs: [(u32, Option<usize>, bool); 5] = [
        (1, None, false),
        (2, None, false),
        (2, Some(5), false),
        (3, None, false),
        (3, None, true),
    ];
    let mut failures = Vec::new();
    for (id, without, via) in configs {
        let c = s.case(id).unwrap();
        let mut obstacles = c.obstacles.clone();
        if let Some(k) = without {
            obstacles.remove(k - 1);
        }
        for ips in [2.0, 3.0, 4.0] {
            let mut req = request(
                &s.vehicle,
                s.bounds,
                &obstacles,
                at_rest(c.start),
                at_rest(c.goal),
            );
            if via {
                req.via = &c.middle_goals;
            }
            req.options.intervals_per_s = ips;
            let name = format!("case {id} without {without:?} via {via} at {ips} intervals/s");
            match plan(&req) {
                Ok(out) => {
                    let again = verify(
                        &out.trajectory,
                        &s.vehicle,
                        &obstacles,
                        &s.bounds,
                        &VerifyTolerances::default(),
                    );
                    assert!(again.passed, "{name}: {again:?}");
                    assert!(out.report.verified, "{name}");
                    eprintln!(
                        "{name}: t_f {:.3} s, {} SQP its, {} QPs, N {:?}",
                        out.report.t_f_s,
                        out.report.sqp_iterations,
                        out.report.qp_solves,
                        out.report.n_intervals
                    );
                }
                Err(e) => failures.push(format!("{name}: {e}")),
            }
        }
    }
    assert!(failures.is_empty(), "failed: {failures:#?}");
}

/// A post just beside the straight line from start to goal: at margin 0 the plan passes within a
/// few centimetres of it; with a clearance margin the footprint keeps the margin (checked by the
/// planner's verifier and again here), and the report names the margin kept.
#[test]
fn the_clearance_margin_is_kept_and_verified() {
    let v = VehicleParams::default();
    let post = Obstacle {
        vertices: vec![[9.0, 1.05], [11.0, 1.05], [11.0, 3.0], [9.0, 3.0]],
    };
    let obstacles = [post];
    let bounds = Bounds::square(25.0);
    let mut req = request(
        &v,
        bounds,
        &obstacles,
        FullState::at_rest(0.0, 0.0, 0.0),
        FullState::at_rest(20.0, 0.0, 0.0),
    );
    let bare = plan(&req).expect("margin 0 plans");
    assert_eq!(bare.report.clearance_margin_m, 0.0);
    // A margin the margin-0 plan does not keep.
    let margin_m = bare.report.min_clearance_m + 0.2;
    req.options.clearance_margin_m = margin_m;
    let out = plan(&req).expect("the margin plans");
    let r = &out.report;
    assert!(r.verified);
    // The start's and goal's room may cap the margin (at half their room).
    let margin_m = r.clearance_margin_m;
    assert!(
        margin_m > 0.0 && margin_m <= bare.report.min_clearance_m + 0.2,
        "{r:?}"
    );
    assert!(r.min_clearance_m >= margin_m, "{r:?}");
    let check = verify(
        &out.trajectory,
        &v,
        &obstacles,
        &bounds,
        &VerifyTolerances {
            clearance_margin_m: margin_m,
            ..Default::default()
        },
    );
    assert!(check.passed, "{check:?}");
    // The margin-0 plan fails the margin check: the verifier enforces it.
    let strict = verify(
        &bare.trajectory,
        &v,
        &obstacles,
        &bounds,
        &VerifyTolerances {
            clearance_margin_m: margin_m,
            ..Default::default()
        },
    );
    assert_eq!(strict.passed, bare.report.min_clearance_m >= margin_m);
    assert!(strict.violations.iter().all(|x| matches!(
        x,
        planner::verify::Violation::BelowMargin { obstacle: 0, .. }
    )));
}

/// A start with less than twice the margin of room caps the margin of the whole plan at half its
/// room (the vehicle can still be planned for); a negative or non-finite margin is refused.
#[test]
fn a_moving_start_lowers_the_margin_near_the_start_only() {
    let v = VehicleParams::default();
    let r = v.disk_radius_m();
    // At v_max = 3 m/s the vehicle needs v^2 / (2 a_max) = 2.25 m (1.5 s) to stop. A post to
    // the left, 2.0-2.6 m ahead of the front disk centre, leaves 0.4 m beside the disks'
    // straight path: braking, the vehicle passes that close to it, while the start pose itself
    // keeps more than twice the requested margin.
    let (f, _) = v.disk_centres(0.0, 0.0, 0.0);
    let gap_m = 0.4;
    let post = Obstacle {
        vertices: vec![
            [f[0] + 2.0, f[1] + r + gap_m],
            [f[0] + 2.6, f[1] + r + gap_m],
            [f[0] + 2.6, f[1] + r + gap_m + 0.6],
            [f[0] + 2.0, f[1] + r + gap_m + 0.6],
        ],
    };
    let start_room_m = (2.0f64).hypot(r + gap_m) - r;
    assert!(
        0.5 * start_room_m > 0.5,
        "the start pose alone must not cap the margin"
    );
    let obstacles = [post];
    let moving = FullState {
        v_mps: v.v_max_mps,
        ..FullState::at_rest(0.0, 0.0, 0.0)
    };
    let mut req = request(
        &v,
        Bounds::square(25.0),
        &obstacles,
        moving,
        FullState::at_rest(16.0, -2.0, 0.0),
    );
    req.options.clearance_margin_m = 0.5;
    let out = plan(&req).expect("moving start plans");
    let rep = &out.report;
    assert_eq!(rep.clearance_margin_m, 0.5, "{rep:?}");
    assert!(
        (rep.start_clearance_margin_m - 0.5 * gap_m).abs() < 0.01,
        "start margin {} vs {}: {rep:?}",
        rep.start_clearance_margin_m,
        0.5 * gap_m
    );
    assert!(
        rep.min_clearance_m >= rep.start_clearance_margin_m,
        "{rep:?}"
    );
    assert_eq!(rep.start_moved_m, 0.0);
    // Past the braking time and the ramp the whole margin holds again.
    let field = ObstacleField::new(&obstacles).expect("field");
    let hold_s = v.v_max_mps / v.a_max_mps2;
    for s in &out.trajectory.samples {
        let (d, _) = field.footprint_clearance_m(&v, s.state.x_m, s.state.y_m, s.state.theta_rad);
        if s.t_s >= hold_s + START_MARGIN_RAMP_S {
            assert!(d >= 0.5 - 1e-6, "clearance {d} at {} s", s.t_s);
        }
    }
    // The same start at rest has the room for the whole requested margin.
    req.start = FullState::at_rest(0.0, 0.0, 0.0);
    let out = plan(&req).expect("rest start plans");
    assert_eq!(out.report.clearance_margin_m, 0.5, "{:?}", out.report);
    assert_eq!(out.report.start_clearance_margin_m, 0.5, "{:?}", out.report);
    assert!(out.report.min_clearance_m >= 0.5, "{:?}", out.report);
}

#[test]
fn a_moving_start_that_must_stop_short_of_an_obstacle_plans_from_where_it_stops() {
    let v = VehicleParams::default();
    let r = v.disk_radius_m();
    // A post 1.6 m ahead of the front disk, straight ahead; at 2 m/s the vehicle stops in
    // 1.0 m, short of it, and must then pass it to reach the goal beyond.
    let (f, _) = v.disk_centres(0.0, 0.0, 0.0);
    let post_x = f[0] + r + 1.6;
    let post = Obstacle {
        vertices: vec![
            [post_x, -0.3],
            [post_x + 0.6, -0.3],
            [post_x + 0.6, 0.3],
            [post_x, 0.3],
        ],
    };
    let obstacles = [post];
    let at = |v_mps: f64| FullState {
        v_mps,
        ..FullState::at_rest(0.0, 0.0, 0.0)
    };
    let beyond = FullState::at_rest(16.0, 6.0, 0.0);
    let out = plan(&request(
        &v,
        Bounds::square(25.0),
        &obstacles,
        at(2.0),
        beyond,
    ))
    .expect("a moving start that can stop plans");
    assert!(
        out.report.verified && out.report.brake_first,
        "{:?}",
        out.report
    );
    assert!(out.report.min_clearance_m > 0.0, "{:?}", out.report);
    let first = out.trajectory.samples[0].state;
    assert!(
        (first.v_mps - 2.0).abs() < 1e-9,
        "starts at the start's speed"
    );
    // A goal behind needs no stop short of the post: the search from the start pose does.
    let behind = FullState::at_rest(-10.0, 0.0, 0.0);
    let out = plan(&request(
        &v,
        Bounds::square(25.0),
        &obstacles,
        at(2.0),
        behind,
    ))
    .expect("goal behind plans");
    assert!(!out.report.brake_first, "{:?}", out.report);
    // At 3 m/s the braking distance (2.25 m) reaches the post: no plan, a typed error.
    let e = plan(&request(
        &v,
        Bounds::square(25.0),
        &obstacles,
        at(3.0),
        beyond,
    ))
    .unwrap_err();
    assert!(
        matches!(
            e,
            PlanError::Ocp { .. } | PlanError::VerificationFailed { .. }
        ),
        "{e}"
    );
}

#[test]
fn the_start_margin_holds_then_ramps_to_the_full_margin() {
    let m = StartMargin {
        margin_m: 0.1,
        hold_s: 1.0,
        ramp_s: 2.0,
    };
    assert_eq!(m.at_m(0.0, 0.5), 0.1);
    assert_eq!(m.at_m(1.0, 0.5), 0.1);
    assert!((m.at_m(2.0, 0.5) - 0.3).abs() < 1e-12);
    assert_eq!(m.at_m(3.0, 0.5), 0.5);
    assert_eq!(m.at_m(10.0, 0.5), 0.5);
    // Never above the full margin, and no ramp means a step.
    assert_eq!(m.at_m(0.0, 0.05), 0.05);
    let step = StartMargin { ramp_s: 0.0, ..m };
    assert_eq!(step.at_m(0.99, 0.5), 0.1);
    assert_eq!(step.at_m(1.01, 0.5), 0.5);
    let tol = VerifyTolerances {
        clearance_margin_m: 0.5,
        start_margin: Some(m),
        ..VerifyTolerances::default()
    };
    assert_eq!(tol.margin_at_m(0.5), 0.1);
    assert_eq!(
        VerifyTolerances {
            start_margin: None,
            ..tol
        }
        .margin_at_m(0.5),
        0.5
    );
}

#[test]
fn the_clearance_margin_is_capped_by_the_start_and_validated() {
    let v = VehicleParams::default();
    let r = v.disk_radius_m();
    // A wall 0.6 m beyond the disks' side.
    let (f, b) = v.disk_centres(0.0, 0.0, 0.0);
    let wall_y = f[1].max(b[1]) + r + 0.6;
    let wall = Obstacle {
        vertices: vec![
            [-5.0, wall_y],
            [5.0, wall_y],
            [5.0, wall_y + 1.0],
            [-5.0, wall_y + 1.0],
        ],
    };
    let obstacles = [wall];
    let bounds = Bounds::square(25.0);
    let mut req = request(
        &v,
        bounds,
        &obstacles,
        FullState::at_rest(0.0, 0.0, 0.0),
        FullState::at_rest(18.0, -1.0, 0.0),
    );
    req.options.clearance_margin_m = 1.0;
    let out = plan(&req).expect("capped margin plans");
    let m = out.report.clearance_margin_m;
    assert!(m > 0.29 && m < 0.3 + 1e-9, "{:?}", out.report);
    assert!(out.report.min_clearance_m >= m, "{:?}", out.report);
    assert_eq!(out.report.start_moved_m, 0.0);
    for bad in [-0.1, f64::NAN, f64::INFINITY] {
        req.options.clearance_margin_m = bad;
        let e = plan(&req).unwrap_err();
        assert!(
            matches!(&e, PlanError::InvalidRequest { what } if what.contains("clearance_margin_m")),
            "{e}"
        );
    }
}

/// A coarse single-warm-start plan at a 0.3 m margin on random scene `seed`.
fn coarse_margin_request<'a>(
    v: &'a VehicleParams,
    sc: &'a planner::scenes::RandomScene,
    margin_repairs: usize,
) -> PlanRequest<'a> {
    let mut req = request(
        v,
        sc.bounds,
        &sc.obstacles,
        at_rest(sc.start),
        at_rest(sc.goal),
    );
    req.options.explore = planner::plan::ExploreOptions::off();
    req.options.clearance_margin_m = 0.3;
    req.options.intervals_per_s = 1.0;
    req.options.min_intervals = 8;
    req.options.ocp.rk4_substeps = 2;
    req.options.margin_repairs = margin_repairs;
    req
}

/// Over random scenes 0-39 (coarse plans at a 0.3 m margin), the margin repair changes only
/// the plans whose first attempt dips below the margin between nodes, and saves each of them a
/// retry at more nodes; every other plan is the same with and without it. Seeds 10 and 33 are
/// repaired (the seed of `a_dip_below_the_margin_is_repaired_at_the_same_nodes` comes from
/// here). About 3 s in a release build.
#[test]
fn the_margin_repair_changes_only_plans_that_dip_and_saves_them_a_retry() {
    let v = VehicleParams::default();
    let spec = SceneSpec::default();
    let mut repaired = Vec::new();
    for seed in 0..40 {
        let sc = random_scene(seed, &spec, &v).unwrap();
        let with = plan(&coarse_margin_request(&v, &sc, 2))
            .unwrap_or_else(|e| panic!("seed {seed}: with the repair: {e}"));
        let without = plan(&coarse_margin_request(&v, &sc, 0))
            .unwrap_or_else(|e| panic!("seed {seed}: without the repair: {e}"));
        let (w, o) = (&with.report, &without.report);
        assert!(w.verified && o.verified, "seed {seed}: {w:?} / {o:?}");
        if w.margin_repairs == 0 {
            assert_eq!(w.t_f_s, o.t_f_s, "seed {seed}");
            assert_eq!(w.attempts, o.attempts, "seed {seed}");
        } else {
            repaired.push(seed);
            assert!(
                w.attempts.iter().sum::<usize>() < o.attempts.iter().sum::<usize>(),
                "seed {seed}: {:?} / {:?}",
                w.attempts,
                o.attempts
            );
        }
    }
    assert_eq!(repaired, vec![10, 33]);
}

#[test]
fn a_dip_below_the_margin_is_repaired_at_the_same_nodes() {
    let v = VehicleParams::default();
    let sc = random_scene(10, &SceneSpec::default(), &v).unwrap();
    // Without the repair the first attempt's solution dips below the margin between nodes and
    // the retry with 50 % more nodes passes.
    let plain = plan(&coarse_margin_request(&v, &sc, 0)).expect("plans without repair");
    assert_eq!(plain.report.attempts, vec![2], "{:?}", plain.report);
    assert_eq!(plain.report.margin_repairs, 0);
    // With it the first attempt passes at its own nodes, after pushing the nodes around the dip.
    let req = coarse_margin_request(&v, &sc, 2);
    let out = plan(&req).expect("plans with repair");
    let rep = &out.report;
    assert_eq!(rep.attempts, vec![1], "{rep:?}");
    assert!(rep.margin_repairs >= 1, "{rep:?}");
    assert!(rep.n_intervals[0] < plain.report.n_intervals[0], "{rep:?}");
    assert!(rep.verified && rep.min_clearance_m >= 0.3, "{rep:?}");
    // An independent check at the margin.
    let tol = VerifyTolerances {
        clearance_margin_m: 0.3,
        ..Default::default()
    };
    let r = verify(&out.trajectory, &v, &sc.obstacles, &sc.bounds, &tol);
    assert!(r.passed, "{r:?}");
    assert!(r.margin_deficit_m.iter().all(|d| *d == 0.0));
}
