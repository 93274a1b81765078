//! Planner bench: the start-to-goal plan of paper case 1 (target < 100 ms), and the
//! robustness run over seeded random scenes like the paper's (5 convex polygons, 50 m square,
//! start and goal in free space): success rate, mean t_f, solve-time p50 / p99 / max. Every
//! success is a trajectory that passed the independent verifier (the planner never returns
//! anything else). Times are wall clock and CPU time of the planning thread (the machine is
//! shared).
//!
//! `cargo bench --workspace --bench planner_scenes` (optionally `-- --scenes 50 --case1-runs 20`).

use std::time::Instant;

use planner::plan::{plan, PlanOptions, PlanRequest};
use planner::scenes::{random_scene, SceneSpec};
use shared::scenario::Scenario;
use shared::state::FullState;
use shared::vehicle::VehicleParams;

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let idx = ((p / 100.0) * (sorted.len() - 1) as f64).round() as usize;
    sorted[idx.min(sorted.len() - 1)]
}

/// CPU time of the calling thread, s.
fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec into the valid pointer we pass.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + 1e-9 * ts.tv_nsec as f64
}

fn arg(name: &str, default: usize) -> usize {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn summary(name: &str, wall_ms: &mut [f64], cpu_ms: &mut [f64]) {
    wall_ms.sort_by(f64::total_cmp);
    cpu_ms.sort_by(f64::total_cmp);
    println!(
        "{name}: n = {}, wall p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms; cpu p50 {:.1} ms, p99 {:.1} ms",
        wall_ms.len(),
        percentile(wall_ms, 50.0),
        percentile(wall_ms, 99.0),
        wall_ms.last().copied().unwrap_or(f64::NAN),
        percentile(cpu_ms, 50.0),
        percentile(cpu_ms, 99.0),
    );
}

fn main() -> anyhow::Result<()> {
    let s = Scenario::paper()?;
    let c = s.case(1)?;
    let req = PlanRequest {
        vehicle: &s.vehicle,
        bounds: s.bounds,
        obstacles: &c.obstacles,
        start: FullState::at_rest(c.start.x, c.start.y, c.start.theta),
        goal: FullState::at_rest(c.goal.x, c.goal.y, c.goal.theta),
        via: &[],
        options: PlanOptions::default(),
    };
    let runs = arg("--case1-runs", 20);
    let first = plan(&req)?;
    println!(
        "case 1: t_f = {:.4} s, {} SQP iterations, {} QP solves, {} OCP solves, n_intervals {:?}",
        first.report.t_f_s,
        first.report.sqp_iterations,
        first.report.qp_solves,
        first.report.ocp_solves,
        first.report.n_intervals
    );
    let (mut wall, mut cpu) = (Vec::new(), Vec::new());
    for _ in 0..runs {
        let (t, c0) = (Instant::now(), thread_cpu_s());
        let out = plan(&req)?;
        wall.push(t.elapsed().as_secs_f64() * 1e3);
        cpu.push((thread_cpu_s() - c0) * 1e3);
        assert_eq!(
            out.report.t_f_s, first.report.t_f_s,
            "plans are deterministic"
        );
    }
    summary("case 1 plan (target < 100 ms)", &mut wall, &mut cpu);

    let n = arg("--scenes", 50);
    let v = VehicleParams::default();
    let spec = SceneSpec::default();
    let (mut wall, mut cpu, mut tf) = (Vec::new(), Vec::new(), Vec::new());
    let mut failures = Vec::new();
    for seed in 0..n as u64 {
        let sc = random_scene(seed, &spec, &v)?;
        let req = sc.request(&v, PlanOptions::default());
        let (t, c0) = (Instant::now(), thread_cpu_s());
        let r = plan(&req);
        let w = t.elapsed().as_secs_f64() * 1e3;
        let cp = (thread_cpu_s() - c0) * 1e3;
        match r {
            Ok(out) => {
                wall.push(w);
                cpu.push(cp);
                tf.push(out.report.t_f_s);
            }
            Err(e) => failures.push(format!("seed {seed}: {e}")),
        }
    }
    let ok = tf.len();
    println!(
        "random scenes: {ok}/{n} planned and verified ({:.1} %), mean t_f {:.3} s",
        100.0 * ok as f64 / n.max(1) as f64,
        tf.iter().sum::<f64>() / ok.max(1) as f64
    );
    summary("random scenes, successful plans", &mut wall, &mut cpu);
    for f in &failures {
        println!("  failed: {}", f.chars().take(200).collect::<String>());
    }
    Ok(())
}
