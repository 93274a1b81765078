//! OCP solver bench (issue 5): the connector of eq. 20 at N = 50 (`bench kernels` measures its
//! CasADi/IPOPT baseline in the same run), with clarabel's in-place data update versus a fresh
//! clarabel setup every QP, plus the rest-to-rest lateral shift (N = 100) and a
//! straight 10 m drive. Prints p50 / p99 / max of the wall time of whole solves.
//!
//! `cargo bench --workspace --bench ocp` (optionally `-- --runs 50 --only connector`).
//!
//! Measured 2026-12-13 on the shared 2-core Xeon VM under load ~10 (other builds running), so
//! thread CPU time is the meaningful column: connector N=50 CPU p50 19.2 ms / p99 20.9 ms
//! (wall p50 38 ms); rebuilding clarabel every QP 24.8 ms; elastic QPs only 30.7 ms; lateral
//! shift N=100 CPU p50 0.59 s (75 SQP iterations; IPOPT: 203 iterations, 0.5 s).

use std::time::Instant;

use planner::ocp::{chained_guess, solve_connector, solve_ocp, OcpOptions, OcpSolution, OcpSpec};
use shared::state::FullState;
use shared::vehicle::VehicleParams;

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let idx = ((p / 100.0) * (sorted.len() - 1) as f64).round() as usize;
    sorted[idx.min(sorted.len() - 1)]
}

/// CPU time of the calling thread, s (robust against other processes on a shared machine).
fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec into the valid pointer we pass.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + 1e-9 * ts.tv_nsec as f64
}

fn run(name: &str, runs: usize, mut f: impl FnMut() -> OcpSolution) {
    let args: Vec<String> = std::env::args().collect();
    if let Some(only) = args
        .iter()
        .position(|a| a == "--only")
        .and_then(|i| args.get(i + 1))
    {
        if !name.contains(only.as_str()) {
            return;
        }
    }
    let first = f();
    let mut wall = Vec::with_capacity(runs);
    let mut cpu = Vec::with_capacity(runs);
    for _ in 0..runs {
        let t = Instant::now();
        let c = thread_cpu_s();
        let s = f();
        cpu.push(1e3 * (thread_cpu_s() - c));
        wall.push(1e3 * t.elapsed().as_secs_f64());
        std::hint::black_box(s);
    }
    wall.sort_by(f64::total_cmp);
    cpu.sort_by(f64::total_cmp);
    println!(
        "{name:<34} t_f {:>7.4} s its {:>3} QPs {:>3} | wall p50 {:>7.2} p99 {:>7.2} ms | cpu p50 {:>7.2} p99 {:>7.2} ms (n = {runs})",
        first.t_f_s,
        first.sqp_iterations,
        first.qp_solves,
        percentile(&wall, 50.0),
        percentile(&wall, 99.0),
        percentile(&cpu, 50.0),
        percentile(&cpu, 99.0),
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let runs = args
        .iter()
        .position(|a| a == "--runs")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(30usize);
    let veh = VehicleParams::default();
    let start = FullState {
        v_mps: 2.0,
        ..FullState::at_rest(0.0, 0.0, 0.0)
    };
    let goal = FullState {
        v_mps: 2.0,
        ..FullState::at_rest(12.0, 3.0, 0.4)
    };
    println!("baseline: CasADi/IPOPT connector N=50, same run: `bench kernels`");
    let opts = OcpOptions::default();
    run("connector N=50 (update in place)", runs, || {
        solve_connector(&veh, start, goal, 50, &opts).expect("connector")
    });
    let rebuild = OcpOptions {
        rebuild_qp_every_iteration: true,
        ..OcpOptions::default()
    };
    run("connector N=50 (rebuild each QP)", runs, || {
        solve_connector(&veh, start, goal, 50, &rebuild).expect("connector")
    });
    let merit = OcpOptions {
        filter_acceptance: false,
        ..OcpOptions::default()
    };
    run("connector N=50 (l1 merit acceptance)", runs, || {
        solve_connector(&veh, start, goal, 50, &merit).expect("connector")
    });
    for (label, thr) in [("always elastic QPs", 0.0), ("hard QPs from start", 1e3)] {
        let o = OcpOptions {
            hard_qp_below_violation: thr,
            ..OcpOptions::default()
        };
        run(&format!("connector N=50 ({label})"), runs, || {
            solve_connector(&veh, start, goal, 50, &o).expect("connector")
        });
    }
    let s0 = FullState::at_rest(0.0, 0.0, 0.0);
    let g0 = FullState::at_rest(0.0, 2.5, 0.0);
    let guess = chained_guess(&veh, &[s0, FullState::at_rest(4.0, 2.5, 0.0), g0], 100);
    run("lateral shift N=100", runs.min(10), || {
        let spec = OcpSpec {
            vehicle: &veh,
            start: s0,
            goal: g0,
            boxes: None,
            guess: &guess,
            n_intervals: 100,
        };
        solve_ocp(&spec, &opts).expect("lateral shift")
    });
    let g1 = FullState::at_rest(10.0, 0.0, 0.0);
    run("straight 10 m N=50", runs, || {
        solve_connector(&veh, s0, g1, 50, &opts).expect("straight")
    });
}
