//! The whole think of case 2 (intended trajectory + 3 x 3 connectors in parallel + selection +
//! integration), p50/p99 over 20 runs on a 2-thread pool. Baseline: the paper's 3.8657 s for the
//! connecting trajectory (MATLAB, i7-7700); target <= 50 ms p99.
//!
//! `cargo bench --workspace --bench think` (release profile). The original trajectory and the
//! temporary goal are computed once outside the timed loop; each timed run is one
//! [`slave::splice::think::think`] call inside the pool, exactly what the think worker runs.

use std::sync::Arc;
use std::time::Instant;

use hdrhistogram::Histogram;
use shared::scenario::{paper_scenario_path, Scenario};
use slave::planner::types::FullState;
use slave::splice::cases::{splice_case, CASE2_REVEAL_OBSTACLE, CASE2_TEMP_GOAL};
use slave::splice::planner_api::{IntendedRequest, OcpSplicePlanner, SplicePlanner};
use slave::splice::temp_goal::farthest_feasible_on_segment;
use slave::splice::think::{think, Job};
use slave::splice::SamplingSettings;

const RUNS: usize = 20;
const THREADS: usize = 2;

fn main() -> anyhow::Result<()> {
    // `cargo bench` passes `--bench`; a filter that does not match "think" skips this bench.
    if let Some(filter) = std::env::args().skip(1).find(|a| !a.starts_with('-')) {
        if !"think".contains(filter.as_str()) {
            return Ok(());
        }
    }
    let scenario = Scenario::load(paper_scenario_path())?;
    let case = scenario.case(2)?;
    let sc = splice_case(case, Some(CASE2_REVEAL_OBSTACLE))?;
    let planner = OcpSplicePlanner::new(scenario.vehicle);
    let original = planner
        .intended(&IntendedRequest {
            start: FullState::at_rest(case.start.x, case.start.y, case.start.theta),
            via: &[],
            goal: FullState::at_rest(case.goal.x, case.goal.y, case.goal.theta),
            obstacles: &sc.known_before,
            bounds: &scenario.bounds,
            deadline: None,
        })
        .map_err(|e| anyhow::anyhow!("original: {e}"))?;
    // Eq. 18's X_prev: the intended plan's start node (as `slave splice`).
    let at_t0 = slave::splice::intended::plan_start_pose(&original, sc.t0_s)
        .ok_or_else(|| anyhow::anyhow!("empty original"))?;
    let temp = farthest_feasible_on_segment(
        [at_t0.x, at_t0.y],
        at_t0.theta,
        CASE2_TEMP_GOAL,
        &scenario.vehicle,
        &sc.all,
        &scenario.bounds,
    )?;
    let job = Job {
        version: 1,
        t0_s: sc.t0_s,
        current: Arc::new(original),
        via: vec![temp.pose],
        goal: case.goal,
        obstacles: Arc::new(sc.all.clone()),
        bounds: scenario.bounds,
        sampling: SamplingSettings::default(),
        deadline: None,
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(THREADS)
        .build()?;
    let mut hist = Histogram::<u64>::new_with_bounds(1, 600_000_000, 3)?;
    let mut cost_s = 0.0;
    let (mut int_ms, mut conn_ms, mut solved) = (0.0, 0.0, 0);
    for _ in 0..RUNS {
        let t = Instant::now();
        let out = pool.install(|| think(&planner, &job, &|| false))?;
        hist.record(t.elapsed().as_micros().max(1) as u64)?;
        cost_s = out.selection.integrated.trajectory.duration_s();
        int_ms += out.intended_ms;
        conn_ms += out.connectors_ms;
        solved += out.selection.solved_count();
    }
    let ms = |q: f64| hist.value_at_quantile(q) as f64 / 1e3;
    println!(
        "think case 2 (intended + {} connectors + selection), {RUNS} runs on {THREADS} threads: \
         p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms; mean intended {:.1} ms + connectors {:.1} ms \
         ({:.1} connectors solved, rest pruned); cost {:.4} s; paper {:.1} ms (MATLAB), target <= 50 ms p99",
        SamplingSettings::default().n_original * SamplingSettings::default().n_intention,
        ms(0.5),
        ms(0.99),
        hist.max() as f64 / 1e3,
        int_ms / RUNS as f64,
        conn_ms / RUNS as f64,
        solved as f64 / RUNS as f64,
        cost_s,
        scenario.reported.connecting_trajectory_generation_s * 1e3,
    );
    Ok(())
}
