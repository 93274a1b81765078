//! The arrival at the goal (`session::params::ArrivalPolicy`): a vehicle that finishes its
//! trajectory outside the arrival tolerance gets a correction planned from where it stands and
//! then reaches the goal's pose. The off-goal arrival is made by a simulated vehicle that turns
//! wider than the planner's model (`PlantMismatch::wheelbase_scale`); with the correction off
//! the same run misses the goal, so the test can fail.

use std::path::Path;

use hir::GaussianHmm;
use lockstep::{SimOptions, SimOutcome};
use report::summary::Summary;
use session::params::ArrivalPolicy;
use session::setup::{setup_case, SetupOptions};
use session::think_port::SessionPlanner;
use shared::record::{AdoptionReason, FaultCode, Record};

fn model() -> GaussianHmm {
    let ws = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    GaussianHmm::load(ws.join("models/hir_default.toml")).expect("shipped HMM model")
}

/// One lockstep run of `case` with the plant's wheelbase scaled and the arrival policy given;
/// the outcome and the report's summary of its recording.
fn run(case: u32, wheelbase_scale: f64, arrival: ArrivalPolicy) -> (SimOutcome, Summary) {
    let mut setup = setup_case(&SetupOptions::paper(case)).expect("case");
    setup.session.plant.wheelbase_scale = wheelbase_scale;
    setup.session.arrival = arrival;
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("run.mcap");
    let out = lockstep::run(
        &setup,
        &model(),
        SessionPlanner::with_planning(setup.config.vehicle, &setup.config.planning),
        &SimOptions {
            recording: Some(path.clone()),
            ..SimOptions::default()
        },
    )
    .expect("lockstep run");
    let rec = hsc_record::Recording::read(&path).expect("recording");
    (out, report::summary::summarise(&rec))
}

fn correction_jobs(out: &SimOutcome) -> usize {
    out.records
        .iter()
        .filter(
            |(_, r)| matches!(r, Record::ThinkJob(j) if j.origin == AdoptionReason::GoalCorrection),
        )
        .count()
}

fn correction_faults(out: &SimOutcome) -> Vec<(f64, String)> {
    out.records
        .iter()
        .filter_map(|(_, r)| match r {
            Record::Fault(f) if f.code == FaultCode::GoalCorrection => {
                Some((f.t_s, f.message.clone()))
            }
            _ => None,
        })
        .collect()
}

#[test]
fn a_vehicle_that_ends_off_the_goal_gets_a_correction_and_reaches_it() {
    // Case 2 on a vehicle whose wheelbase is 25 % longer than the planner's: the final reverse
    // arc ends about 0.77 m beside the goal.
    let off = ArrivalPolicy {
        correct: false,
        ..ArrivalPolicy::default()
    };
    let (out_off, s_off) = run(2, 1.25, off);
    assert!(
        !s_off.reached_goal && s_off.final_goal_distance_m > 0.5,
        "without the correction the mismatched vehicle should miss: {}",
        s_off.verdict_line()
    );
    assert_eq!(correction_jobs(&out_off), 0);
    // A run that does not end at the goal has no arrival time.
    assert_eq!(s_off.time_to_goal_s, None);
    assert_eq!(s_off.goal_corrections, 0);

    let (out, s) = run(2, 1.25, ArrivalPolicy::default());
    assert!(s.passed(), "{}", s.verdict_line());
    assert!(
        s.final_goal_distance_m <= ArrivalPolicy::default().position_tolerance_m,
        "{}",
        s.verdict_line()
    );
    assert_eq!(s.goal_corrections, 1, "{}", s.verdict_line());
    assert_eq!(out.stats.goal_corrections, 1);
    assert_eq!(correction_jobs(&out), 1);
    let faults = correction_faults(&out);
    assert_eq!(faults.len(), 1, "{faults:?}");
    let (corrected_at, message) = &faults[0];
    assert!(message.contains("off its final pose"), "{message}");
    // The arrival counts when the vehicle is at the goal for good: after the correction began.
    let arrived = s.time_to_goal_s.expect("arrived");
    assert!(
        arrived > *corrected_at,
        "arrived {arrived} s, corrected at {corrected_at} s"
    );
    // The correction starts where the vehicle stood: the splice continuity check skips it and
    // still holds for the operator's splice.
    assert!(s.splice_continuous);
    assert_eq!(s.collisions, 0);
}

#[test]
fn a_vehicle_inside_the_tolerance_gets_no_correction() {
    let (out, s) = run(1, 1.0, ArrivalPolicy::default());
    assert!(s.passed(), "{}", s.verdict_line());
    assert!(s.final_goal_distance_m <= ArrivalPolicy::default().position_tolerance_m);
    assert_eq!(correction_jobs(&out), 0);
    assert_eq!(s.goal_corrections, 0);
    assert!(correction_faults(&out).is_empty());
}

#[test]
fn corrections_stop_at_the_configured_count() {
    // A tolerance no tracker meets: every arrival asks for a correction, and the session stops
    // asking after `max_corrections`.
    let strict = ArrivalPolicy {
        position_tolerance_m: 1e-4,
        heading_tolerance_rad: 1e-5,
        max_corrections: 2,
        ..ArrivalPolicy::default()
    };
    let (out, s) = run(1, 1.0, strict);
    assert_eq!(out.stats.goal_correction_requests, 2);
    assert_eq!(correction_jobs(&out), 2);
    assert_eq!(correction_faults(&out).len(), 2);
    // Each correction still ends at the goal: the verdict holds.
    assert!(s.passed(), "{}", s.verdict_line());
}
