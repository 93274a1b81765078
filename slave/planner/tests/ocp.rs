//! Optimality and robustness tests of the OCP solver (issue 5): closed-form bang-bang straight
//! drive, the connector of eq. 20 against IPOPT's optimum, the reversing lateral shift, bounds,
//! dynamics defects against an independent fine RK4 re-integration, corridor boxes, and typed
//! errors for invalid input, infeasible boxes and deadlines.

use std::time::Instant;

use planner::ocp::{
    chained_guess, connector_guess, solve_connector, solve_ocp, OcpError, OcpOptions, OcpSolution,
    OcpSpec,
};
use planner::types::{Aabb, NodeBoxes};
use shared::state::FullState;
use shared::vehicle::VehicleParams;
use vehicle_model::bicycle::{rk4_step, BicycleState};
use vehicle_model::trajectory::Trajectory;

fn connector_start_goal() -> (FullState, FullState) {
    let s = FullState {
        v_mps: 2.0,
        ..FullState::at_rest(0.0, 0.0, 0.0)
    };
    let g = FullState {
        v_mps: 2.0,
        ..FullState::at_rest(12.0, 3.0, 0.4)
    };
    (s, g)
}

fn report(name: &str, s: &OcpSolution) {
    eprintln!(
        "{name}: t_f {:.5} s, {} SQP its, {} QPs, defect {:.2e}, {:.1} ms, optimal {}",
        s.t_f_s,
        s.sqp_iterations,
        s.qp_solves,
        s.max_defect,
        1e3 * s.solve_time_s,
        s.optimal
    );
}

/// Largest difference between each node and a fine RK4 re-integration (200 steps) of the
/// previous node with the interval's zero-order-hold control: the transcription error.
fn fine_reintegration_error(traj: &Trajectory, wheelbase_m: f64) -> f64 {
    let mut worst = 0.0f64;
    for w in traj.samples.windows(2) {
        let h = w[1].t_s - w[0].t_s;
        let mut s = BicycleState::from(w[0].state).to_array();
        let u = [w[0].state.a_mps2, w[0].state.omega_radps];
        for _ in 0..200 {
            s = rk4_step(&s, &u, wheelbase_m, h / 200.0);
        }
        let e = BicycleState::from(w[1].state).to_array();
        for i in 0..5 {
            worst = worst.max((s[i] - e[i]).abs());
        }
    }
    worst
}

/// Every bound of Table 1 holds at every sample.
fn assert_bounds(traj: &Trajectory, veh: &VehicleParams) {
    let tol = 1e-7;
    for (k, p) in traj.samples.iter().enumerate() {
        assert!(
            p.state.v_mps.abs() <= veh.v_max_mps + tol,
            "v[{k}] = {}",
            p.state.v_mps
        );
        assert!(
            p.state.phi_rad.abs() <= veh.phi_max_rad + tol,
            "phi[{k}] = {}",
            p.state.phi_rad
        );
        assert!(
            p.state.a_mps2.abs() <= veh.a_max_mps2 + tol,
            "a[{k}] = {}",
            p.state.a_mps2
        );
        assert!(
            p.state.omega_radps.abs() <= veh.omega_max_radps + tol,
            "omega[{k}] = {}",
            p.state.omega_radps
        );
    }
    for w in traj.samples.windows(2) {
        assert!(w[1].t_s > w[0].t_s, "time not increasing at {}", w[0].t_s);
    }
}

fn assert_ends(traj: &Trajectory, start: &FullState, goal: &FullState) {
    let first = traj.samples[0].state;
    let last = traj.samples.last().unwrap().state;
    for (a, b) in first.to_array().iter().zip(start.to_array()) {
        assert!((a - b).abs() < 1e-9, "start {first:?} vs {start:?}");
    }
    let tau = std::f64::consts::TAU;
    for (i, (a, b)) in last.to_array().iter().zip(goal.to_array()).enumerate() {
        let d = if i == 2 {
            let d = (a - b).rem_euclid(tau);
            d.min(tau - d)
        } else {
            (a - b).abs()
        };
        assert!(d < 1e-9, "goal {last:?} vs {goal:?}");
    }
}

/// Rest-to-rest straight drive of length d. Continuous optimum (bang-bang, speed cap):
/// `2 sqrt(d / a)` if `d <= v^2 / a`, else `d / v + v / a`. The transcription holds the start's
/// a = 0 on the first interval; with free boundary steps that interval shrinks, so
/// the discrete optimum approaches `t*` from above (with one uniform step it was at least
/// `t* N / (N - 1)`); ZOH switching off the grid and the regularisation add a little more.
fn straight_drive(d_m: f64, n: usize) -> (f64, OcpSolution) {
    let veh = VehicleParams::default();
    let (a, v) = (veh.a_max_mps2, veh.v_max_mps);
    let t_star = if d_m <= v * v / a {
        2.0 * (d_m / a).sqrt()
    } else {
        d_m / v + v / a
    };
    let s = FullState::at_rest(0.0, 0.0, 0.0);
    let g = FullState::at_rest(d_m, 0.0, 0.0);
    let free = OcpOptions {
        free_boundary_steps: true,
        ..OcpOptions::default()
    };
    let sol = solve_connector(&veh, s, g, n, &free).expect("straight drive");
    assert_bounds(&sol.trajectory, &veh);
    assert_ends(&sol.trajectory, &s, &g);
    (t_star, sol)
}

#[test]
fn straight_drive_with_speed_cap_matches_bang_bang() {
    let n = 50;
    let (t_star, sol) = straight_drive(10.0, n);
    report("straight 10 m", &sol);
    // No transcription beats the continuous optimum; the free first step gets within 0.3 % of it
    // (one uniform step could not: t* N / (N - 1) is 2 % above t* at N = 50).
    assert!(
        sol.t_f_s >= t_star - 1e-6,
        "t_f {} below the continuous optimum {t_star}",
        sol.t_f_s
    );
    assert!(sol.t_f_s <= t_star * 1.003, "t_f {} vs {t_star}", sol.t_f_s);
    // Bang-bang: full acceleration at the start, full braking at the end, cruise at v_max.
    let samples = &sol.trajectory.samples;
    assert!(
        (samples[2].state.a_mps2 - 2.0).abs() < 0.05,
        "a = {}",
        samples[2].state.a_mps2
    );
    assert!(
        (samples[n - 2].state.a_mps2 + 2.0).abs() < 0.05,
        "a = {}",
        samples[n - 2].state.a_mps2
    );
    assert!(
        (samples[n / 2].state.v_mps - 3.0).abs() < 1e-3,
        "v = {}",
        samples[n / 2].state.v_mps
    );
}

#[test]
fn short_straight_drive_without_cruise_matches_bang_bang() {
    let n = 40;
    let (t_star, sol) = straight_drive(3.0, n);
    report("straight 3 m", &sol);
    assert!(
        sol.t_f_s >= t_star - 1e-6,
        "t_f {} below the continuous optimum {t_star}",
        sol.t_f_s
    );
    assert!(sol.t_f_s <= t_star * 1.01, "t_f {} vs {t_star}", sol.t_f_s);
    let vmax = sol
        .trajectory
        .samples
        .iter()
        .map(|p| p.state.v_mps)
        .fold(0.0, f64::max);
    assert!(vmax < 3.0 - 0.1, "never reaches the cap: {vmax}");
}

#[test]
fn connector_matches_ipopt_within_one_percent() {
    let veh = VehicleParams::default();
    let (s, g) = connector_start_goal();
    let sol = solve_connector(&veh, s, g, 50, &OcpOptions::default()).expect("connector solves");
    report("connector", &sol);
    assert!(
        (sol.t_f_s - 4.3406).abs() <= 0.01 * 4.3406,
        "t_f = {}",
        sol.t_f_s
    );
    assert!(sol.optimal);
    assert_eq!(sol.trajectory.samples.len(), 51);
    assert_bounds(&sol.trajectory, &veh);
    assert_ends(&sol.trajectory, &s, &g);
    assert!(sol.max_defect <= 1e-6, "defect {}", sol.max_defect);
    let fine = fine_reintegration_error(&sol.trajectory, veh.wheelbase_m);
    eprintln!("connector fine RK4 re-integration error {fine:.2e}");
    assert!(fine < 1e-5, "re-integration error {fine}");
}

#[test]
fn connector_is_the_same_with_a_rebuilt_qp_each_iteration() {
    let veh = VehicleParams::default();
    let (s, g) = connector_start_goal();
    let a = solve_connector(&veh, s, g, 30, &OcpOptions::default()).unwrap();
    let rebuild = OcpOptions {
        rebuild_qp_every_iteration: true,
        ..OcpOptions::default()
    };
    let b = solve_connector(&veh, s, g, 30, &rebuild).unwrap();
    assert!(
        (a.t_f_s - b.t_f_s).abs() < 1e-6,
        "{} vs {}",
        a.t_f_s,
        b.t_f_s
    );
}

#[test]
fn rk4_substeps_reduce_the_transcription_error() {
    let veh = VehicleParams::default();
    let (s, g) = connector_start_goal();
    let one = solve_connector(&veh, s, g, 20, &OcpOptions::default()).unwrap();
    let four = OcpOptions {
        rk4_substeps: 4,
        ..OcpOptions::default()
    };
    let sub = solve_connector(&veh, s, g, 20, &four).unwrap();
    let e1 = fine_reintegration_error(&one.trajectory, veh.wheelbase_m);
    let e4 = fine_reintegration_error(&sub.trajectory, veh.wheelbase_m);
    eprintln!("N=20 fine re-integration error: 1 step {e1:.2e}, 4 steps {e4:.2e}");
    assert!(e4 < e1 / 20.0, "{e4} vs {e1}");
}

fn lateral_shift() -> (VehicleParams, FullState, FullState, Trajectory) {
    let veh = VehicleParams::default();
    let s = FullState::at_rest(0.0, 0.0, 0.0);
    let g = FullState::at_rest(0.0, 2.5, 0.0);
    // A three-point-turn-like guess: forward S-curve to (4, 2.5), reverse straight back.
    let guess = chained_guess(&veh, &[s, FullState::at_rest(4.0, 2.5, 0.0), g], 100);
    (veh, s, g, guess)
}

#[test]
fn lateral_shift_reverses_within_two_percent_of_ipopt() {
    let (veh, s, g, guess) = lateral_shift();
    let spec = OcpSpec {
        vehicle: &veh,
        start: s,
        goal: g,
        boxes: None,
        guess: &guess,
        n_intervals: 100,
    };
    // IPOPT solved the uniform-step transcription (the first interval, which holds the start's
    // control, as long as every other one): compare on that one.
    let uniform = OcpOptions {
        free_boundary_steps: false,
        ..OcpOptions::default()
    };
    let sol = solve_ocp(&spec, &uniform).expect("lateral shift solves");
    report("lateral shift", &sol);
    assert!(
        (sol.t_f_s - 6.958).abs() <= 0.02 * 6.958,
        "t_f = {}",
        sol.t_f_s
    );
    // Free boundary steps let that idle first interval shrink: never slower (to the SQP's
    // tolerance).
    let free_opts = OcpOptions {
        free_boundary_steps: true,
        ..OcpOptions::default()
    };
    let free = solve_ocp(&spec, &free_opts).expect("lateral shift solves");
    report("lateral shift, free boundary steps", &free);
    assert!(
        free.t_f_s <= sol.t_f_s * 1.001,
        "{} vs {}",
        free.t_f_s,
        sol.t_f_s
    );
    assert!(
        sol.trajectory.samples.iter().any(|p| p.state.v_mps < -0.1),
        "no reversing"
    );
    assert_bounds(&sol.trajectory, &veh);
    assert_ends(&sol.trajectory, &s, &g);
    let fine = fine_reintegration_error(&sol.trajectory, veh.wheelbase_m);
    eprintln!("lateral shift fine RK4 re-integration error {fine:.2e}");
    assert!(fine < 1e-5, "re-integration error {fine}");
}

fn wide(x0: f64, x1: f64, y0: f64, y1: f64) -> Aabb {
    Aabb {
        x_min: x0,
        x_max: x1,
        y_min: y0,
        y_max: y1,
    }
}

#[test]
fn corridor_boxes_force_a_detour_and_hold() {
    let veh = VehicleParams::default();
    let n = 40;
    let s = FullState::at_rest(0.0, 0.0, 0.0);
    let g = FullState::at_rest(20.0, 0.0, 0.0);
    let free = wide(-10.0, 30.0, -10.0, 10.0);
    // The middle third of the nodes must have both disk centres at y >= 1.5 m.
    let boxes: Vec<NodeBoxes> = (0..=n)
        .map(|k| {
            let b = if (n / 3..=2 * n / 3).contains(&k) {
                wide(-10.0, 30.0, 1.5, 10.0)
            } else {
                free
            };
            NodeBoxes { front: b, rear: b }
        })
        .collect();
    let guess = connector_guess(&veh, &s, &g, n);
    let spec = OcpSpec {
        vehicle: &veh,
        start: s,
        goal: g,
        boxes: Some(&boxes),
        guess: &guess,
        n_intervals: n,
    };
    let sol = solve_ocp(&spec, &OcpOptions::default()).expect("detour solves");
    report("detour", &sol);
    assert!(
        sol.max_box_violation_m <= 1e-7,
        "{}",
        sol.max_box_violation_m
    );
    for (k, p) in sol.trajectory.samples.iter().enumerate() {
        let (f, r) = veh.disk_centres(p.state.x_m, p.state.y_m, p.state.theta_rad);
        assert!(
            boxes[k].front.contains(f[0], f[1] + 1e-6),
            "front {k}: {f:?}"
        );
        assert!(boxes[k].rear.contains(r[0], r[1] + 1e-6), "rear {k}: {r:?}");
    }
    let free_sol = solve_connector(&veh, s, g, n, &OcpOptions::default()).unwrap();
    assert!(
        sol.t_f_s > free_sol.t_f_s + 0.1,
        "{} vs {}",
        sol.t_f_s,
        free_sol.t_f_s
    );
    assert_bounds(&sol.trajectory, &veh);
}

#[test]
fn contradictory_boxes_are_a_typed_error() {
    let veh = VehicleParams::default();
    let n = 20;
    let s = FullState::at_rest(0.0, 0.0, 0.0);
    let g = FullState::at_rest(10.0, 0.0, 0.0);
    let free = wide(-10.0, 30.0, -10.0, 10.0);
    // At node 10 the front centre must be 20 m ahead of the rear one: impossible (2.35 m apart).
    let boxes: Vec<NodeBoxes> = (0..=n)
        .map(|k| {
            if k == 10 {
                NodeBoxes {
                    front: wide(25.0, 26.0, -10.0, 10.0),
                    rear: wide(4.0, 5.0, -10.0, 10.0),
                }
            } else {
                NodeBoxes {
                    front: free,
                    rear: free,
                }
            }
        })
        .collect();
    let guess = connector_guess(&veh, &s, &g, n);
    let spec = OcpSpec {
        vehicle: &veh,
        start: s,
        goal: g,
        boxes: Some(&boxes),
        guess: &guess,
        n_intervals: n,
    };
    let opts = OcpOptions {
        max_sqp_iterations: 40,
        ..OcpOptions::default()
    };
    match solve_ocp(&spec, &opts) {
        Err(OcpError::NotConverged { violation, .. }) => assert!(violation > 1.0),
        Err(OcpError::Infeasible { .. }) => {}
        other => panic!("expected infeasibility, got {other:?}"),
    }
}

#[test]
fn start_outside_its_box_is_infeasible() {
    let veh = VehicleParams::default();
    let n = 10;
    let s = FullState::at_rest(0.0, 0.0, 0.0);
    let g = FullState::at_rest(10.0, 0.0, 0.0);
    let mut boxes = vec![
        NodeBoxes {
            front: wide(-10.0, 30.0, -10.0, 10.0),
            rear: wide(-10.0, 30.0, -10.0, 10.0),
        };
        n + 1
    ];
    boxes[0].rear = wide(5.0, 6.0, -1.0, 1.0);
    let guess = Trajectory::default();
    let spec = OcpSpec {
        vehicle: &veh,
        start: s,
        goal: g,
        boxes: Some(&boxes),
        guess: &guess,
        n_intervals: n,
    };
    let e = solve_ocp(&spec, &OcpOptions::default()).unwrap_err();
    assert!(
        matches!(&e, OcpError::Infeasible { what } if what.contains("start rear")),
        "{e}"
    );
}

#[test]
fn invalid_inputs_are_typed_errors() {
    let veh = VehicleParams::default();
    let (s, g) = connector_start_goal();
    let o = OcpOptions::default();
    for n in [0, 1] {
        let e = solve_connector(&veh, s, g, n, &o).unwrap_err();
        assert!(
            matches!(&e, OcpError::InvalidInput { what } if what.contains("n_intervals")),
            "{e}"
        );
    }
    let nan = FullState { y_m: f64::NAN, ..s };
    let e = solve_connector(&veh, nan, g, 20, &o).unwrap_err();
    assert!(
        matches!(&e, OcpError::InvalidInput { what } if what.contains("start.y_m")),
        "{e}"
    );
    let fast = FullState { v_mps: 5.0, ..g };
    let e = solve_connector(&veh, s, fast, 20, &o).unwrap_err();
    assert!(
        matches!(&e, OcpError::Infeasible { what } if what.contains("goal.v_mps")),
        "{e}"
    );
    let bad_veh = VehicleParams {
        wheelbase_m: -1.0,
        ..veh
    };
    let e = solve_connector(&bad_veh, s, g, 20, &o).unwrap_err();
    assert!(
        matches!(&e, OcpError::InvalidInput { what } if what.contains("wheelbase_m")),
        "{e}"
    );
    let bad_opts = OcpOptions {
        tol_feasibility: f64::NAN,
        ..OcpOptions::default()
    };
    let e = solve_connector(&veh, s, g, 20, &bad_opts).unwrap_err();
    assert!(
        matches!(&e, OcpError::InvalidInput { what } if what.contains("tol_feasibility")),
        "{e}"
    );
    let boxes = vec![
        NodeBoxes {
            front: wide(0.0, 1.0, 0.0, 1.0),
            rear: wide(0.0, 1.0, 0.0, 1.0),
        };
        3
    ];
    let guess = Trajectory::default();
    let spec = OcpSpec {
        vehicle: &veh,
        start: s,
        goal: g,
        boxes: Some(&boxes),
        guess: &guess,
        n_intervals: 20,
    };
    let e = solve_ocp(&spec, &o).unwrap_err();
    assert!(
        matches!(&e, OcpError::InvalidInput { what } if what.contains("boxes")),
        "{e}"
    );
    let mut bad_guess = connector_guess(&veh, &s, &g, 10);
    bad_guess.samples[3].state.x_m = f64::INFINITY;
    let spec = OcpSpec {
        boxes: None,
        guess: &bad_guess,
        ..spec
    };
    let e = solve_ocp(&spec, &o).unwrap_err();
    assert!(
        matches!(&e, OcpError::InvalidInput { what } if what.contains("guess.samples[3]")),
        "{e}"
    );
}

#[test]
fn a_passed_deadline_is_a_typed_error() {
    let veh = VehicleParams::default();
    let (s, g) = connector_start_goal();
    let o = OcpOptions {
        deadline: Some(Instant::now()),
        ..OcpOptions::default()
    };
    let e = solve_connector(&veh, s, g, 50, &o).unwrap_err();
    assert!(matches!(e, OcpError::DeadlineExceeded { .. }), "{e}");
}

#[test]
fn too_few_iterations_is_not_converged_not_a_bad_trajectory() {
    let (veh, s, g, guess) = lateral_shift();
    let spec = OcpSpec {
        vehicle: &veh,
        start: s,
        goal: g,
        boxes: None,
        guess: &guess,
        n_intervals: 100,
    };
    let o = OcpOptions {
        max_sqp_iterations: 2,
        ..OcpOptions::default()
    };
    let e = solve_ocp(&spec, &o).unwrap_err();
    assert!(
        matches!(e, OcpError::NotConverged { iterations: 2, .. }),
        "{e}"
    );
}

#[test]
fn fixing_the_last_interval_control_holds_the_goal_controls() {
    let veh = VehicleParams::default();
    let s = FullState {
        v_mps: 2.0,
        a_mps2: 0.5,
        omega_radps: 0.1,
        ..FullState::at_rest(0.0, 0.0, 0.0)
    };
    let g = FullState {
        v_mps: 2.0,
        a_mps2: -0.5,
        omega_radps: -0.2,
        ..FullState::at_rest(12.0, 3.0, 0.4)
    };
    let o = OcpOptions {
        fix_last_interval_control: true,
        ..OcpOptions::default()
    };
    let sol = solve_connector(&veh, s, g, 30, &o).unwrap();
    let p = &sol.trajectory.samples;
    assert!((p[0].state.a_mps2 - 0.5).abs() < 1e-9 && (p[0].state.omega_radps - 0.1).abs() < 1e-9);
    assert!(
        (p[29].state.a_mps2 + 0.5).abs() < 1e-9 && (p[29].state.omega_radps + 0.2).abs() < 1e-9
    );
    assert_ends(&sol.trajectory, &s, &g);
}

#[test]
fn heading_wraps_to_the_nearest_turn() {
    let veh = VehicleParams::default();
    // Goal heading given as -pi + 0.1 is reached as pi + 0.1 - no spurious full turn.
    let s = FullState {
        v_mps: 1.0,
        ..FullState::at_rest(0.0, 0.0, 3.0)
    };
    let g = FullState {
        v_mps: 1.0,
        ..FullState::at_rest(-8.0, -1.0, -std::f64::consts::PI + 0.1)
    };
    let sol = solve_connector(&veh, s, g, 30, &OcpOptions::default()).unwrap();
    let th = sol.trajectory.samples.last().unwrap().state.theta_rad;
    assert!((th - (std::f64::consts::PI + 0.1)).abs() < 1e-9, "{th}");
    assert!(sol.t_f_s < 6.0, "{}", sol.t_f_s);
}

/// Seeded random connectors like the splicer's (eq. 20): moderate pose changes, speeds in
/// [0, 3] m/s forward, small steering. Every solve must succeed or fail with a typed error, and
/// every success must be feasible; the success rate is reported and must be high.
#[test]
fn random_connectors_are_solved_or_typed_errors() {
    use rand::{Rng, SeedableRng};
    let veh = VehicleParams::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut ok = 0;
    let total = 24;
    for i in 0..total {
        let s = FullState {
            v_mps: rng.random_range(0.0..3.0),
            phi_rad: rng.random_range(-0.3..0.3),
            ..FullState::at_rest(0.0, 0.0, rng.random_range(-3.1..3.1))
        };
        let (sn, cs) = s.theta_rad.sin_cos();
        let ahead = rng.random_range(6.0..16.0);
        let side = rng.random_range(-4.0..4.0);
        let g = FullState {
            v_mps: rng.random_range(0.5..3.0),
            phi_rad: rng.random_range(-0.3..0.3),
            ..FullState::at_rest(
                ahead * cs - side * sn,
                ahead * sn + side * cs,
                s.theta_rad + rng.random_range(-0.8..0.8),
            )
        };
        // Every other case as the splicer calls it: controls at both ends, the last interval's
        // control fixed to the goal's.
        let splice_like = i % 2 == 1;
        let (s, g) = if splice_like {
            (
                FullState {
                    a_mps2: rng.random_range(-1.5..1.5),
                    omega_radps: rng.random_range(-0.5..0.5),
                    ..s
                },
                FullState {
                    a_mps2: rng.random_range(-1.5..1.5),
                    omega_radps: rng.random_range(-0.5..0.5),
                    ..g
                },
            )
        } else {
            (s, g)
        };
        let opts = OcpOptions {
            fix_last_interval_control: splice_like,
            ..OcpOptions::default()
        };
        match solve_connector(&veh, s, g, 40, &opts) {
            Ok(sol) => {
                ok += 1;
                assert!(
                    sol.max_defect <= 1e-6,
                    "case {i}: defect {}",
                    sol.max_defect
                );
                assert_bounds(&sol.trajectory, &veh);
                assert_ends(&sol.trajectory, &s, &g);
                if splice_like {
                    let p = &sol.trajectory.samples;
                    assert!((p[39].state.a_mps2 - g.a_mps2).abs() < 1e-9, "case {i}");
                    assert!(
                        (p[39].state.omega_radps - g.omega_radps).abs() < 1e-9,
                        "case {i}"
                    );
                }
            }
            Err(e) => eprintln!("case {i}: {e} ({s:?} -> {g:?})"),
        }
    }
    eprintln!("random connectors: {ok}/{total} solved");
    assert!(ok * 10 >= total * 9, "only {ok}/{total} solved");
}

/// A connector from the case-2 splice that does not converge (original node 17 -> intended
/// node 16): with the splicer's options its attempts together stay within the iteration cap
/// (the retries from slower guesses used to get the full cap each: 3 x 30 iterations).
#[test]
fn a_non_converging_connector_fails_within_its_iteration_cap() {
    let veh = VehicleParams::default();
    let s = FullState {
        x_m: 14.86230918766332,
        y_m: -9.665716800242297,
        theta_rad: 1.9205231303999726,
        v_mps: 2.9999999999709352,
        phi_rad: -0.6757987144571164,
        a_mps2: 0.0,
        omega_radps: 0.6999999994969665,
    };
    let g = FullState {
        x_m: 15.181763165803185,
        y_m: -5.301631977823878,
        theta_rad: 1.6331080187033709,
        v_mps: 2.7295342284071964,
        phi_rad: 0.4373768453565988,
        a_mps2: -1.9999999978419303,
        omega_radps: -0.6999999997875915,
    };
    for cap in [10, 30] {
        let opts = OcpOptions {
            fix_last_interval_control: true,
            max_sqp_iterations: cap,
            ..OcpOptions::default()
        };
        match solve_connector(&veh, s, g, 25, &opts) {
            Ok(sol) => {
                report("splice connector", &sol);
                assert!(sol.sqp_iterations <= cap, "{} > {cap}", sol.sqp_iterations);
                assert!(sol.max_defect <= 1e-6);
            }
            Err(OcpError::NotConverged { iterations, .. }) => {
                eprintln!("cap {cap}: not converged after {iterations} iterations");
                assert!(iterations <= cap, "{iterations} iterations > cap {cap}");
            }
            Err(e) => panic!("unexpected error {e}"),
        }
    }
}

/// A connector of the session's case-3 splice (original node 9 -> intended node 9): the goal is
/// at full speed while the intended trajectory brakes (`a = -1.61 m/s^2`). Holding that braking
/// control over the connector's last interval needs `v > v_max` one node earlier, so with
/// `fix_last_interval_control` the problem is infeasible (by `|a| h_min`) for every step length:
/// the SQP must say so quickly (the stalled elastic QP, not the whole iteration cap). Without the
/// fixed last control (the splicer's options) it is solved, and meets both full states.
fn braking_at_full_speed() -> (FullState, FullState) {
    let s = FullState {
        x_m: 4.194235964727055,
        y_m: -14.512911751156963,
        theta_rad: 0.7178168678339009,
        v_mps: 1.9766228439412699,
        phi_rad: 0.3008811922536899,
        a_mps2: 0.5811349182456214,
        omega_radps: -0.057527034809269226,
    };
    let g = FullState {
        x_m: 11.929259600358456,
        y_m: -9.323086945569704,
        theta_rad: 0.4101089414010327,
        v_mps: 2.9999999998980877,
        phi_rad: -0.4111944621597545,
        a_mps2: -1.6139929523444194,
        omega_radps: -0.6999999882179366,
    };
    (s, g)
}

#[test]
fn an_infeasible_fixed_last_control_fails_fast_and_the_free_one_solves() {
    let veh = VehicleParams::default();
    let (s, g) = braking_at_full_speed();
    let cap = 60;
    let fixed = OcpOptions {
        fix_last_interval_control: true,
        max_sqp_iterations: cap,
        ..OcpOptions::default()
    };
    match solve_connector(&veh, s, g, 20, &fixed) {
        Err(OcpError::NotConverged {
            iterations,
            violation,
        }) => {
            eprintln!("fixed last control: {iterations} iterations, violation {violation:.2e}");
            assert!(violation > 1e-4, "violation {violation}");
            // Without the stall rule the attempts shrink the trust region to nothing instead.
            let patient = OcpOptions {
                max_infeasible_stalls: usize::MAX,
                ..fixed.clone()
            };
            let slow = match solve_connector(&veh, s, g, 20, &patient) {
                Err(OcpError::NotConverged { iterations, .. }) => iterations,
                other => panic!("expected NotConverged, got {other:?}"),
            };
            eprintln!("without the stall rule: {slow} iterations");
            assert!(iterations < slow, "{iterations} vs {slow}");
        }
        other => panic!("expected NotConverged, got {other:?}"),
    }
    let free = OcpOptions {
        fix_last_interval_control: false,
        free_boundary_steps: true,
        max_sqp_iterations: cap,
        ..OcpOptions::default()
    };
    let sol = solve_connector(&veh, s, g, 20, &free).expect("free last control solves");
    report("braking at full speed", &sol);
    assert!(sol.max_defect <= 1e-6);
    assert_bounds(&sol.trajectory, &veh);
    assert_ends(&sol.trajectory, &s, &g);
}

/// With free boundary steps the first interval, which holds the start's control, may be shorter
/// than the others: a start braking hard (`a = -2`) although the goal lies ahead wants that
/// interval as short as possible; with one uniform step it brakes (and reverses) for a whole
/// tenth of the manoeuvre.
#[test]
fn the_first_interval_may_be_shorter_than_the_rest() {
    let veh = VehicleParams::default();
    let s = FullState {
        v_mps: 0.3,
        a_mps2: -2.0,
        ..FullState::at_rest(0.0, 0.0, 0.0)
    };
    let g = FullState::at_rest(8.0, 2.0, 0.0);
    let free = OcpOptions {
        free_boundary_steps: true,
        ..OcpOptions::default()
    };
    let sol = solve_connector(&veh, s, g, 10, &free).expect("solves");
    report("braking start, free boundary steps", &sol);
    let p = &sol.trajectory.samples;
    let h0 = p[1].t_s - p[0].t_s;
    let h1 = p[2].t_s - p[1].t_s;
    assert!(h0 < 0.15, "first step {h0} s");
    assert!(h1 > 2.0 * h0, "h0 {h0} h1 {h1}");
    for w in p[1..].windows(2) {
        assert!(
            ((w[1].t_s - w[0].t_s) - h1).abs() < 1e-9,
            "interior steps are uniform"
        );
    }
    assert_bounds(&sol.trajectory, &veh);
    assert_ends(&sol.trajectory, &s, &g);
    let uniform = OcpOptions {
        free_boundary_steps: false,
        ..OcpOptions::default()
    };
    let u = solve_connector(&veh, s, g, 10, &uniform).expect("solves");
    report("braking start, uniform steps", &u);
    assert!(sol.t_f_s < u.t_f_s, "{} vs {}", sol.t_f_s, u.t_f_s);
}
