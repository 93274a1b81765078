//! The whole think of case 2 (intended trajectory + 3 x 3 connectors in parallel + selection +
//! integration), p50/p99 over 20 runs on a 2-thread pool. Baseline: the paper's 3.8657 s for the
//! connecting trajectory (MATLAB, i7-7700); target <= 50 ms p99. `bench kernels` times the same
//! think (its row in `BENCHMARKS.md`).
//!
//! `cargo bench --workspace --bench think` (release profile). The original trajectory and the
//! temporary goal are computed once outside the timed loop; each timed run is one
//! [`splice::think::think`] call inside the pool, exactly what the think worker runs.

use std::time::Instant;

use hdrhistogram::Histogram;
use shared::scenario::Scenario;
use splice::cases::case2_think;
use splice::planner_api::OcpSplicePlanner;
use splice::think::think;
use splice::SamplingSettings;

const RUNS: usize = 20;
const THREADS: usize = 2;

fn main() -> anyhow::Result<()> {
    // `cargo bench` passes `--bench`; a filter that does not match "think" skips this bench.
    if let Some(filter) = std::env::args().skip(1).find(|a| !a.starts_with('-')) {
        if !"think".contains(filter.as_str()) {
            return Ok(());
        }
    }
    let scenario = Scenario::paper()?;
    let planner = OcpSplicePlanner::new(scenario.vehicle);
    let job = case2_think(&scenario, &planner, SamplingSettings::default())
        .map_err(|e| anyhow::anyhow!(splice::error::error_chain(&e)))?
        .job;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(THREADS)
        .build()?;
    let mut hist = Histogram::<u64>::new_with_bounds(1, 600_000_000, 3)?;
    let mut cost_s = 0.0;
    let (mut int_ms, mut conn_ms, mut solved) = (0.0, 0.0, 0);
    for _ in 0..RUNS {
        let t = Instant::now();
        let out = pool.install(|| think(&planner, &job, None, &|| false))?;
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
