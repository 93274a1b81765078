//! Regression over a small fixed subset of the think-job corpus
//! (`tests/data/think-jobs-subset.jsonl.zst` of the `tests` package: plans from rest and
//! stitched splices from `bench/corpus/think-jobs-v1.jsonl.zst`, splices at the event from that
//! corpus as commit 2b9b382 recorded it, whose sessions did not stitch; cases 2 and 3, lockstep,
//! seed 1, 100 ms each way), replayed with the live session's
//! planner (`session::think_port::SessionPlanner`, its margins and steering reserve): every job
//! replays, solves and comes back verified (collision-free against the job's
//! obstacles and bounds, a splice continuous at its junctions), and its trajectory is no longer
//! than the live session's by more than [`T_F_SLACK`]. Speed is the bench's business
//! (`bench kernels`, `think-corpus replay`), never asserted here.

use std::path::Path;

use shared::scenario::Obstacle;
use splice::corpus::{read_corpus, replay, JobKind, Replayed};
use splice::integrate::JUNCTION_TOLERANCE;
use splice::intended::IntendedStart;
use splice::planner_api::SplicePlanner;

/// Relative slack on t_f against the live run (a different but equally valid local optimum of
/// the intended plan may differ by a little).
const T_F_SLACK: f64 = 0.01;

fn subset() -> Vec<splice::corpus::ThinkJobRecord> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/think-jobs-subset.jsonl.zst");
    read_corpus(&path).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn the_subset_holds_every_kind_of_job_the_sessions_submit() {
    let jobs = subset();
    for kind in [JobKind::Initial, JobKind::Splice] {
        assert!(
            jobs.iter().any(|r| r.kind() == kind),
            "no {} job in the subset",
            kind.name()
        );
    }
    for start in [IntendedStart::AtEvent, IntendedStart::Stitched] {
        assert!(
            jobs.iter()
                .any(|r| r.kind() == JobKind::Splice && r.input.sampling.intended_start == start),
            "no splice job with {start:?} in the subset"
        );
    }
}

#[test]
fn every_subset_job_solves_and_verifies() {
    for (k, r) in subset().iter().enumerate() {
        let planner = session::think_port::SessionPlanner::new(r.input.vehicle);
        let out = replay(&planner, &r.input, None, &|| false)
            .unwrap_or_else(|e| panic!("job {k} ({}): {e}", r.kind().name()));
        let obstacles: Vec<Obstacle> = r
            .input
            .obstacles
            .iter()
            .map(|o| Obstacle {
                vertices: o.vertices.clone(),
            })
            .collect();
        let traj = out.trajectory();
        // A splice keeps the part already driven; from t0 on it must be free.
        let from = traj.samples.partition_point(|s| s.t_s < r.input.t0_s);
        let future = vehicle_model::trajectory::Trajectory {
            samples: traj.samples[from.min(traj.samples.len() - 1)..].to_vec(),
        };
        assert!(
            planner.collision_free(&future, &obstacles, &r.input.bounds),
            "job {k}: collides"
        );
        if let Replayed::Splice(o) = &out {
            let jumps = o.selection.integrated.jumps;
            assert!(
                jumps.iter().all(|j| *j <= JUNCTION_TOLERANCE),
                "job {k}: junction jumps {jumps:?}"
            );
        }
        let live = r
            .occurrences
            .iter()
            .filter_map(|o| o.live.as_ref().and_then(|l| l.t_f_s))
            .fold(f64::INFINITY, f64::min);
        let t_f = traj.duration_s();
        assert!(
            t_f <= live * (1.0 + T_F_SLACK) + 1e-9,
            "job {k} ({}): t_f {t_f:.3} s, live {live:.3} s",
            r.kind().name()
        );
    }
}
