//! Optimality tests of the OCP solver (issue 5): closed-form bang-bang straight drive, the
//! connector of eq. 20 against IPOPT's optimum, the reversing lateral shift, bounds, defects
//! against an independent fine RK4 re-integration, and typed errors.

use shared::vehicle::VehicleParams;
use slave::planner::ocp::{solve_connector, OcpOptions, OcpSolution};
use slave::planner::types::FullState;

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
}
