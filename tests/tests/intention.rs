//! The operator's intention drives the splice: in the paper's case 2 the adopted splice comes
//! from the operator's intention change after the reveal (its temporary goal on the side the
//! operator pushed); without guidance the session's fallback is adopted only after the
//! operator timeout. Newest intention wins without starving: a change during an outstanding
//! job supersedes it, and a burst of changes ends in an adopted splice within the stated
//! bound. A released stick clears the committed intention.

use std::path::Path;

use hir::GaussianHmm;
use lockstep::{SimOptions, SimOutcome};
use operator_model::operator::OperatorParams;
use session::setup::{setup_case, SetupOptions};
use session::think_port::{SessionPlanner, SimThink};
use session::Session;
use shared::force_scale::FULL_SCALE_FORCE_N;
use shared::messages::{OperatorCommand, INTENTION_NONE};
use shared::record::{
    AdoptionReason, FaultCode, IntentionAction, IntentionChangeRec, Record, ThinkJobRec,
    TrajectoryRec, VehicleStateRec,
};

fn model() -> GaussianHmm {
    let ws = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    GaussianHmm::load(ws.join("models/hir_default.toml")).expect("shipped HMM model")
}

fn case2(operator: OperatorParams, delay_ms: f64) -> (SimOutcome, f64) {
    let setup = setup_case(&SetupOptions {
        delay_fwd_ms: delay_ms,
        delay_back_ms: delay_ms,
        ..SetupOptions::paper(2)
    })
    .expect("case 2");
    let t0 = setup.case.t0_s.expect("case 2 has t0");
    let out = lockstep::run(
        &setup,
        &model(),
        SessionPlanner::with_planning(setup.config.vehicle, &setup.config.planning),
        &SimOptions {
            operator,
            ..SimOptions::default()
        },
    )
    .expect("lockstep run");
    (out, t0)
}

fn trajectories(out: &SimOutcome) -> Vec<TrajectoryRec> {
    out.records
        .iter()
        .filter_map(|(_, r)| match r {
            Record::Trajectory(t) => Some((**t).clone()),
            _ => None,
        })
        .collect()
}

fn jobs(out: &SimOutcome) -> Vec<ThinkJobRec> {
    out.records
        .iter()
        .filter_map(|(_, r)| match r {
            Record::ThinkJob(j) => Some(*j),
            _ => None,
        })
        .collect()
}

fn changes(out: &SimOutcome) -> Vec<IntentionChangeRec> {
    out.records
        .iter()
        .filter_map(|(_, r)| match r {
            Record::IntentionChange(c) => Some(*c),
            _ => None,
        })
        .collect()
}

fn state_at(out: &SimOutcome, t_s: f64) -> VehicleStateRec {
    out.records
        .iter()
        .rev()
        .find_map(|(_, r)| match r {
            Record::Vehicle(v) if v.t_s <= t_s + 1e-9 => Some(*v),
            _ => None,
        })
        .expect("a state before t")
}

#[test]
fn case_2_splices_through_the_operators_intention_on_the_side_pushed() {
    for delay_ms in [0.0, 100.0, 300.0] {
        let (out, t0) = case2(OperatorParams::default(), delay_ms);
        let trajs = trajectories(&out);
        let first_after_reveal = trajs
            .iter()
            .find(|t| t.t_s >= t0)
            .unwrap_or_else(|| panic!("{delay_ms} ms: nothing adopted after the reveal"));
        assert_eq!(
            first_after_reveal.reason,
            AdoptionReason::OperatorSplice,
            "{delay_ms} ms: the first trajectory after the reveal comes from the operator"
        );
        assert!(
            !trajs
                .iter()
                .any(|t| t.reason == AdoptionReason::FallbackSplice),
            "{delay_ms} ms: the operator answered in time, no fallback"
        );
        // The adopted operator job: its temporary goal lies on the side the operator pushed.
        let job = jobs(&out)
            .into_iter()
            .rev()
            .find(|j| j.origin == AdoptionReason::OperatorSplice && j.t_s >= t0)
            .filter(|j| j.t_s <= first_after_reveal.t_s)
            .expect("the operator job of the adopted splice");
        let change = changes(&out)
            .into_iter()
            .find(|c| (c.t_s - job.t_s).abs() < 1e-9)
            .expect("the change that submitted it");
        assert!(matches!(
            change.action,
            IntentionAction::Submitted | IntentionAction::Superseded
        ));
        let v = state_at(&out, job.t_s).state;
        let (dx, dy) = (job.goal.x - v.x_m, job.goal.y - v.y_m);
        let side = v.theta_rad.cos() * dy - v.theta_rad.sin() * dx;
        assert!(
            side * change.sector_angle_rad > 0.0,
            "{delay_ms} ms: temporary goal on the other side ({side:.2} m) than the push ({:.2} rad)",
            change.sector_angle_rad
        );
        // Only changes after the reveal count for the obstacle.
        assert!(change.t_s >= t0);
    }
}

#[test]
fn without_guidance_the_fallback_is_adopted_only_after_the_operator_timeout() {
    // An operator who never reacts to the obstacle (it is never "in range").
    let params = OperatorParams {
        react_range_m: -1e6,
        ..OperatorParams::default()
    };
    let (out, t0) = case2(params, 100.0);
    let trajs = trajectories(&out);
    let fallback = trajs
        .iter()
        .find(|t| t.reason == AdoptionReason::FallbackSplice || t.reason == AdoptionReason::Restart)
        .expect("the fallback is adopted");
    assert!(
        !trajs
            .iter()
            .any(|t| t.reason == AdoptionReason::OperatorSplice),
        "no operator splice without guidance"
    );
    // The first fallback job went out no earlier than the timeout after the block: the round
    // trip (2 x 100 ms) plus the default reaction allowance (1 s).
    let first_fallback_job = jobs(&out)
        .into_iter()
        .find(|j| {
            matches!(
                j.origin,
                AdoptionReason::FallbackSplice | AdoptionReason::Restart
            )
        })
        .expect("a fallback job");
    assert!(
        first_fallback_job.t_s >= t0 + 0.2 + 1.0 - 0.021,
        "fallback at {:.3} s, reveal at {t0} s",
        first_fallback_job.t_s
    );
    assert!(fallback.t_s > first_fallback_job.t_s);
    let timeout = out
        .records
        .iter()
        .find_map(|(_, r)| match r {
            Record::Fault(f) if f.code == FaultCode::OperatorTimeout => Some(f.t_s),
            _ => None,
        })
        .expect("an operator_timeout fault");
    assert!((timeout - first_fallback_job.t_s).abs() < 1e-9);
    assert_eq!(out.stats.operator_timeouts, 1);
}

// ---- Supersede, merge, defer, and the release of the stick on the bare session. ----

const MS: u64 = 1_000_000;
const START_NS: u64 = 1_000_000_000;

/// An open straight road: start (-18, 0) -> goal (14, 0), one far obstacle.
const ROAD: &str = r#"
[bounds]
x_min = -25.0
x_max = 25.0
y_min = -25.0
y_max = 25.0

[[case]]
id = 1
start = { x = -18.0, y = 0.0, theta = 0.0 }
goal = { x = 14.0, y = 0.0, theta = 0.0 }
obstacles = [
  { x = [-5.0, -4.0, -4.0, -5.0], y = [20.0, 20.0, 21.0, 21.0] },
]
"#;

/// Drives a bare session on the road with `force(t_s)` (N) for `duration_s`, commands
/// delivered 100 ms after their stamp; returns the records.
fn drive(
    name: &str,
    latency_s: f64,
    duration_s: f64,
    force: impl Fn(f64) -> (f64, f64),
) -> (Vec<(u64, Record)>, session::SessionStats) {
    drive_scene(name, ROAD, latency_s, duration_s, force)
}

/// [`drive`] on the scenario text `scene` (case 1).
fn drive_scene(
    name: &str,
    scene_toml: &str,
    latency_s: f64,
    duration_s: f64,
    force: impl Fn(f64) -> (f64, f64),
) -> (Vec<(u64, Record)>, session::SessionStats) {
    let (records, stats, _) =
        drive_scene_adapting(name, scene_toml, latency_s, duration_s, force, None);
    (records, stats)
}

/// [`drive_scene`] with the intention model's online adaptation set to `adaptation`; also
/// returns what the adaptation did.
fn drive_scene_adapting(
    name: &str,
    scene_toml: &str,
    latency_s: f64,
    duration_s: f64,
    force: impl Fn(f64) -> (f64, f64),
    adaptation: Option<hir::AdaptOptions>,
) -> (
    Vec<(u64, Record)>,
    session::SessionStats,
    Option<hir::AdaptStats>,
) {
    let dir = std::env::temp_dir().join(format!("hsc_intent_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scene = dir.join(format!("{name}.toml"));
    std::fs::write(&scene, scene_toml).unwrap();
    let setup = setup_case(&SetupOptions {
        scenario: Some(scene),
        ..SetupOptions::paper(1)
    })
    .expect("road");
    let mut params = setup.session.clone();
    params.intent.adaptation = adaptation;
    let mut s = Session::new(params, &model(), START_NS).expect("session");
    let mut think = SimThink::new(
        SessionPlanner::with_planning(setup.config.vehicle, &setup.config.planning),
        latency_s,
    );
    let mut records = Vec::new();
    let period = 20 * MS;
    let steps = (duration_s / 0.02) as u64;
    for k in 0..steps {
        let now = START_NS + k * period;
        let t = k as f64 * 0.02;
        let (f1, f2) = force(t);
        let cmd = OperatorCommand {
            seq: k,
            stamp_ns: now - 100 * MS,
            f1_n: f1,
            f2_n: f2,
            // The admittance of the default gains: 3 m/s at the 20 N full scale.
            speed_ref_mps: 0.15 * f1.hypot(f2).min(FULL_SCALE_FORCE_N),
            ..OperatorCommand::default()
        };
        s.step(now, Some(&cmd), None, &mut think, &mut records);
    }
    (records, s.stats(), s.intention_adaptation())
}

/// A full-scale push toward `alpha_deg` (left positive).
fn push(alpha_deg: f64) -> (f64, f64) {
    let a = alpha_deg.to_radians();
    (FULL_SCALE_FORCE_N * a.cos(), FULL_SCALE_FORCE_N * a.sin())
}

#[test]
fn an_intention_change_during_an_outstanding_job_supersedes_it() {
    // Straight for 4 s (the initial plan is adopted), then left; 0.6 s later, while the left
    // job (0.8 s simulated think) is outstanding, right: the goal moves across the road.
    let (records, stats) = drive("supersede", 0.8, 9.0, |t| {
        if t < 4.0 {
            push(0.0)
        } else if t < 4.6 {
            push(35.0)
        } else {
            push(-35.0)
        }
    });
    let changes: Vec<IntentionChangeRec> = records
        .iter()
        .filter_map(|(_, r)| match r {
            Record::IntentionChange(c) => Some(*c),
            _ => None,
        })
        .collect();
    let actions: Vec<IntentionAction> = changes.iter().map(|c| c.action).collect();
    assert!(actions.contains(&IntentionAction::Submitted), "{actions:?}");
    assert!(
        actions.contains(&IntentionAction::Superseded),
        "{actions:?}"
    );
    assert!(stats.superseded_jobs >= 1);
    // The superseded (left) job's result is never adopted; the adopted splice is the right one.
    let superseding = changes
        .iter()
        .find(|c| c.action == IntentionAction::Superseded)
        .unwrap();
    assert!(superseding.sector_angle_rad < 0.0);
    let results: Vec<_> = records
        .iter()
        .filter_map(|(_, r)| match r {
            Record::ThinkResult(r) => Some((**r).clone()),
            _ => None,
        })
        .collect();
    let jobs: Vec<ThinkJobRec> = records
        .iter()
        .filter_map(|(_, r)| match r {
            Record::ThinkJob(j) => Some(*j),
            _ => None,
        })
        .collect();
    let left = jobs
        .iter()
        .find(|j| j.origin == AdoptionReason::OperatorSplice)
        .unwrap();
    assert!(left.goal.y > 0.0, "the first job goes left: {left:?}");
    assert!(results
        .iter()
        .filter(|r| r.job_id == left.job_id)
        .all(|r| !r.adopted));
    let adopted: Vec<_> = records
        .iter()
        .filter_map(|(_, r)| match r {
            Record::Trajectory(t) if t.reason == AdoptionReason::OperatorSplice => Some(t.t_s),
            _ => None,
        })
        .collect();
    assert!(
        !adopted.is_empty(),
        "the newest intention's splice is adopted"
    );
    let right: Vec<u32> = jobs
        .iter()
        .filter(|j| j.origin == AdoptionReason::OperatorSplice && j.goal.y < 0.0)
        .map(|j| j.job_id)
        .collect();
    assert!(results
        .iter()
        .any(|r| right.contains(&r.job_id) && r.adopted));
}

#[test]
fn a_burst_of_changes_ends_in_an_adopted_splice_within_the_bound() {
    // Left/right every 0.4 s for 2.4 s with a 0.5 s think: every change moves the temporary
    // goal across the road. Bound: the first adopted operator splice comes at most
    // (max_supersedes + 1) think latencies after the burst's first change (plus one step).
    let latency = 0.5;
    let (records, stats) = drive("burst", latency, 12.0, |t| {
        if t < 4.0 {
            push(0.0)
        } else if t < 6.4 {
            let k = ((t - 4.0) / 0.4) as u32;
            push(if k.is_multiple_of(2) { 35.0 } else { -35.0 })
        } else {
            push(0.0)
        }
    });
    let changes: Vec<IntentionChangeRec> = records
        .iter()
        .filter_map(|(_, r)| match r {
            Record::IntentionChange(c) => Some(*c),
            _ => None,
        })
        .filter(|c| c.action != IntentionAction::StraightAhead)
        .collect();
    assert!(changes.len() >= 4, "a burst: {changes:?}");
    // Never dropped silently: every change records what was done with it.
    for c in &changes {
        assert!(matches!(
            c.action,
            IntentionAction::Submitted
                | IntentionAction::Superseded
                | IntentionAction::Merged
                | IntentionAction::Deferred
        ));
    }
    let first = changes[0].t_s;
    let adopted = records
        .iter()
        .find_map(|(_, r)| match r {
            Record::Trajectory(t) if t.reason == AdoptionReason::OperatorSplice => Some(t.t_s),
            _ => None,
        })
        .expect("an adopted operator splice");
    let bound = (session::params::IntentParams::default().max_supersedes as f64 + 1.0) * latency;
    assert!(
        adopted - first <= bound + 0.02 + 1e-9,
        "adopted {:.2} s after the first change (bound {bound:.2} s): {changes:?}",
        adopted - first
    );
    assert!(
        stats.deferred_changes + stats.superseded_jobs >= 1,
        "{stats:?}"
    );
}

#[test]
fn releasing_the_stick_clears_the_committed_intention() {
    // Left for 5 s, then released (0.5 N of hand noise), then left again.
    let (records, stats) = drive("release", 0.5, 9.0, |t| {
        if t < 5.0 {
            push(35.0)
        } else if t < 7.0 {
            (0.5 * (t * 37.0).sin(), 0.5 * (t * 23.0).cos())
        } else {
            push(35.0)
        }
    });
    let committed: Vec<(f64, u32)> = records
        .iter()
        .filter_map(|(_, r)| match r {
            Record::Intention(i) => Some((i.t_s, i.committed)),
            _ => None,
        })
        .collect();
    let at = |t: f64| committed.iter().rev().find(|(ts, _)| *ts <= t).unwrap().1;
    assert_ne!(at(4.9), INTENTION_NONE, "committed while pushing");
    assert_eq!(at(5.2), INTENTION_NONE, "released: no intention");
    assert_eq!(
        at(6.9),
        INTENTION_NONE,
        "noise below the deadband never commits"
    );
    assert_ne!(at(8.9), INTENTION_NONE, "pushing again commits again");
    assert!(stats.intention_releases >= 1);
    // No change was decoded from the released stick's noise.
    assert!(!records.iter().any(|(_, r)| matches!(
        r,
        Record::IntentionChange(c) if c.t_s > 5.0 && c.t_s < 7.0
    )));
}

#[test]
fn after_arriving_at_a_moved_goal_a_push_does_not_replan() {
    // Straight to the goal, which the planner moves back out of the block; stopped there, a
    // light push left: its temporary goal, a metre or so off, is nearer than the configured
    // goal but beyond the goal the vehicle reached, so the vehicle stays.
    const LIGHT: f64 = 0.175;
    // ROAD with a block over the goal's front: the planner moves the goal back out of it.
    let scene = ROAD.replace(
        "{ x = [-5.0, -4.0, -4.0, -5.0], y = [20.0, 20.0, 21.0, 21.0] }",
        "{ x = [16.5, 18.0, 18.0, 16.5], y = [-3.0, -3.0, 3.0, 3.0] }",
    );
    let (records, stats) = drive_scene("moved_goal", &scene, 0.5, 22.0, |t| {
        if (18.0..19.5).contains(&t) {
            let (f1, f2) = push(35.0);
            (f1 * LIGHT, f2 * LIGHT)
        } else if t < 16.0 {
            push(0.0)
        } else {
            (0.0, 0.0)
        }
    });
    let end = records
        .iter()
        .rev()
        .find_map(|(_, r)| match r {
            Record::Trajectory(t) => t.samples.last().copied(),
            _ => None,
        })
        .expect("a trajectory");
    // The goal moved back 1.86 m; the push's temporary goal lies 1.39 m off.
    assert!(
        14.0 - end.state.x_m > 1.5,
        "the goal was moved back: {end:?}"
    );
    let late = only_beyond_goal_changes_from(&records, 18.0);
    assert!(stats.beyond_goal_changes >= late.len() as u64);
}

/// Asserts that from `t_s` on the operator's changes (other than straight ahead) are decoded,
/// are all `beyond_goal`, and that no operator splice is ever submitted; returns them.
fn only_beyond_goal_changes_from(records: &[(u64, Record)], t_s: f64) -> Vec<IntentionChangeRec> {
    let late: Vec<IntentionChangeRec> = records
        .iter()
        .filter_map(|(_, r)| match r {
            Record::IntentionChange(c) if c.t_s >= t_s => Some(*c),
            _ => None,
        })
        .filter(|c| c.action != IntentionAction::StraightAhead)
        .collect();
    assert!(!late.is_empty(), "the push left is decoded");
    for c in &late {
        assert_eq!(c.action, IntentionAction::BeyondGoal, "{late:?}");
    }
    assert!(
        !records.iter().any(|(_, r)| matches!(
            r,
            Record::ThinkJob(j) if j.origin == AdoptionReason::OperatorSplice
        )),
        "no operator splice is submitted"
    );
    late
}

#[test]
fn a_change_whose_temporary_goal_lies_beyond_the_goal_does_not_replan() {
    // Straight until the vehicle is a few metres from the goal, then a full push left: the
    // temporary goal (about 8 m ahead at 3 m/s) lies beyond the goal, so the approach stands.
    let (records, stats) = drive("beyond", 0.5, 16.0, |t| {
        if (10.0..11.5).contains(&t) {
            push(35.0)
        } else {
            push(0.0)
        }
    });
    let late = only_beyond_goal_changes_from(&records, 10.0);
    assert_eq!(stats.beyond_goal_changes, late.len() as u64);
    // The vehicle was within the temporary goal's reach of the goal when it pushed.
    let goal_x = 14.0;
    let v = records
        .iter()
        .find_map(|(_, r)| match r {
            Record::Vehicle(v) if v.t_s >= late[0].t_s => Some(*v),
            _ => None,
        })
        .unwrap();
    assert!(goal_x - v.state.x_m < 8.0, "x {}", v.state.x_m);
}

/// [`ROAD`] with a middle goal on it at (-4, 0), announced at 0.5 s.
fn road_with_middle_goal() -> String {
    let goal = "goal = { x = 14.0, y = 0.0, theta = 0.0 }";
    assert!(ROAD.contains(goal));
    ROAD.replace(
        goal,
        &format!("{goal}\nt0_s = 0.5\nmiddle_goals = [{{ x = -4.0, y = 0.0, theta = 0.0 }}]"),
    )
}

#[test]
fn a_splice_after_a_middle_goal_leads_only_through_the_ones_ahead() {
    // Straight past the middle goal at x = -4 (announced at 0.5 s), then a push left at 7 s
    // (the vehicle near x = -0.5 when the splice is adopted):
    // the operator's splice leads through its temporary goal to the goal, not back to the
    // middle goal already passed.
    let (records, stats) = drive_scene("middle", &road_with_middle_goal(), 0.5, 14.0, |t| {
        if (7.0..8.0).contains(&t) {
            push(35.0)
        } else {
            push(0.0)
        }
    });
    assert_eq!(stats.middle_goals_passed, 1, "{stats:?}");
    let splice = records
        .iter()
        .find_map(|(_, r)| match r {
            Record::Trajectory(t) if t.reason == AdoptionReason::OperatorSplice => Some(t),
            _ => None,
        })
        .expect("the push left is adopted as an operator splice");
    let x_at_adoption = records
        .iter()
        .find_map(|(_, r)| match r {
            Record::Vehicle(v) if v.t_s >= splice.t_s => Some(v.state.x_m),
            _ => None,
        })
        .unwrap();
    assert!(
        x_at_adoption > -3.0,
        "1 m past the middle goal at x = -4: x {x_at_adoption}"
    );
    // From the junction on, the splice never returns towards the middle goal at x = -4.
    let after: Vec<f64> = splice
        .samples
        .iter()
        .filter(|s| s.t_s >= splice.tau_at_adoption_s)
        .map(|s| s.state.x_m)
        .collect();
    let x_min = after.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(
        x_min > x_at_adoption - 3.0,
        "the splice drives back to x {x_min:.2} (adopted at x {x_at_adoption:.2})"
    );
}

/// The cruise push (5 degrees, the centre of the sector left of straight ahead), a push into
/// the next sector (16 degrees) from 4.0 s for `hold_s`, the cruise push again; think latency
/// 1.0 s.
fn flick(name: &str, hold_s: f64) -> (Vec<(u64, Record)>, session::SessionStats) {
    flick_thought_in(name, hold_s, 1.0)
}

/// [`flick`] with a think latency of `latency_s`.
fn flick_thought_in(
    name: &str,
    hold_s: f64,
    latency_s: f64,
) -> (Vec<(u64, Record)>, session::SessionStats) {
    drive(name, latency_s, 8.0, move |t| {
        if (4.0..4.0 + hold_s).contains(&t) {
            push(16.0)
        } else {
            push(5.0)
        }
    })
}

/// The intention changes recorded after `t_s` and what was done with each.
fn actions_after(
    records: &[(u64, Record)],
    t_s: f64,
) -> (Vec<IntentionChangeRec>, Vec<IntentionAction>) {
    let late: Vec<IntentionChangeRec> = records
        .iter()
        .filter_map(|(_, r)| match r {
            Record::IntentionChange(c) if c.t_s > t_s => Some(*c),
            _ => None,
        })
        .collect();
    let acts = late.iter().map(|c| c.action).collect();
    (late, acts)
}

#[test]
fn a_change_taken_back_within_the_withdraw_time_withdraws_its_splice() {
    let (records, stats) = flick("flick", 0.2);
    let (late, acts) = actions_after(&records, 3.9);
    assert_eq!(
        acts,
        [IntentionAction::Submitted, IntentionAction::Withdrawn],
        "{late:?}"
    );
    assert_eq!(stats.withdrawn_jobs, 1, "{stats:?}");
    assert!(
        !records.iter().any(|(_, r)| matches!(
            r,
            Record::Trajectory(t) if t.reason == AdoptionReason::OperatorSplice
        )),
        "the withdrawn splice is not adopted"
    );
    assert!(
        records.iter().any(|(_, r)| matches!(
            r,
            Record::ThinkResult(t) if !t.adopted && t.message.starts_with("withdrawn")
        )),
        "its result is discarded as withdrawn"
    );
    // Held longer than the withdraw time, the same push is an intention: its splice is adopted.
    let (records, stats) = flick("hold", 1.2);
    assert_eq!(stats.withdrawn_jobs, 0, "{stats:?}");
    assert!(records.iter().any(|(_, r)| matches!(
        r,
        Record::Trajectory(t) if t.reason == AdoptionReason::OperatorSplice
    )));
}

#[test]
fn an_adopted_splice_taken_back_before_its_junction_is_undone() {
    // Thought in 50 ms, the flick's splice is adopted before the hand returns: the take-back
    // restores the trajectory it replaced (identical up to the splice's first junction).
    let (records, stats) = flick_thought_in("undo", 0.2, 0.05);
    let (late, acts) = actions_after(&records, 3.9);
    assert_eq!(
        acts,
        [IntentionAction::Submitted, IntentionAction::Undone],
        "{late:?}"
    );
    assert_eq!(
        (stats.undone_splices, stats.withdrawn_jobs),
        (1, 0),
        "{stats:?}"
    );
    let trajs: Vec<&TrajectoryRec> = records
        .iter()
        .filter_map(|(_, r)| match r {
            Record::Trajectory(t) => Some(t.as_ref()),
            _ => None,
        })
        .collect();
    let reasons: Vec<AdoptionReason> = trajs.iter().map(|t| t.reason).collect();
    assert_eq!(
        reasons,
        [
            AdoptionReason::Initial,
            AdoptionReason::OperatorSplice,
            AdoptionReason::TakenBack
        ]
    );
    assert_eq!(
        trajs[2].samples, trajs[0].samples,
        "the restored trajectory is the one the splice replaced"
    );
    let junction_s = trajs[1]
        .samples
        .iter()
        .zip(&trajs[0].samples)
        .find(|(a, b)| a != b)
        .map(|(a, _)| a.t_s)
        .expect("the splice leaves the original trajectory");
    assert!(
        trajs[2].tau_at_adoption_s < junction_s,
        "restored at plan time {} before the junction at {junction_s}",
        trajs[2].tau_at_adoption_s
    );
    // Held longer than the withdraw time, the adopted splice stands.
    let (records, stats) = flick_thought_in("undo_hold", 1.2, 0.05);
    assert_eq!(stats.undone_splices, 0, "{stats:?}");
    let last = records
        .iter()
        .filter_map(|(_, r)| match r {
            Record::Trajectory(t) => Some(t.reason),
            _ => None,
        })
        .next_back();
    assert_eq!(last, Some(AdoptionReason::OperatorSplice));
}

/// [`ROAD`] with a middle goal at (`x_m`, 0), announced at 0.5 s.
fn road_with_middle_goal_at(x_m: f64) -> String {
    road_with_middle_goal().replace("{ x = -4.0, y = 0.0", &format!("{{ x = {x_m:.1}, y = 0.0"))
}

#[test]
fn eq18_reach_ends_at_the_next_middle_goal() {
    // A full push 35 degrees left at 3 s, the middle goal 8 m ahead of the vehicle and a few
    // metres ahead of the plan's start (the stitch, `t_think` of plan time further on): eq. 18's
    // reach (dt k_f |F|, 8 m and more at the 0.2 s floor) is capped at the middle goal's
    // distance, so the temporary goal does not lie beyond it.
    let middle_x_m = -7.0;
    let scene = road_with_middle_goal_at(middle_x_m);
    let left = |t: f64| {
        if (3.0..4.5).contains(&t) {
            push(35.0)
        } else {
            push(0.0)
        }
    };
    let (records, stats) = drive_scene("reach_cap", &scene, 0.5, 5.0, left);
    let change = records
        .iter()
        .find_map(|(_, r)| match r {
            Record::IntentionChange(c) if c.t_s > 2.9 && c.action == IntentionAction::Submitted => {
                Some(*c)
            }
            _ => None,
        })
        .expect("the push left is submitted");
    assert!(stats.reach_capped_changes >= 1, "{stats:?}");
    assert!(
        change.eq18_capped_to_m > 1.0 && change.eq18_capped_to_m < change.eq18_reach_m,
        "capped to {} m of a {} m reach",
        change.eq18_capped_to_m,
        change.eq18_reach_m
    );
    let goal = records
        .iter()
        .find_map(|(_, r)| match r {
            Record::ThinkJob(j) if j.origin == AdoptionReason::OperatorSplice => Some(j.goal),
            _ => None,
        })
        .expect("a splice job for the push");
    assert!(
        goal.x < middle_x_m + 0.5,
        "the temporary goal ({:.2}, {:.2}) lies short of the middle goal at x = {middle_x_m}",
        goal.x,
        goal.y
    );
    // Without a middle goal ahead the same push keeps its reach.
    let (_, stats) = drive_scene("reach_free", ROAD, 0.5, 5.0, left);
    assert_eq!(stats.reach_capped_changes, 0, "{stats:?}");
}

/// With `[intention] adapt` on, the session's decoder adapts to the operator while it drives
/// (a push 3 degrees off a sector's trained direction) and commits the same intentions as
/// without; off (the default) it reports nothing.
#[test]
fn the_sessions_intention_model_adapts_only_when_asked() {
    let force = |t: f64| {
        if t < 3.0 {
            push(0.0)
        } else {
            push(18.0)
        }
    };
    let actions = |records: &[(u64, Record)]| -> Vec<(u32, u32, IntentionAction)> {
        records
            .iter()
            .filter_map(|(_, r)| match r {
                Record::IntentionChange(c) => Some((c.from_state, c.to_state, c.action)),
                _ => None,
            })
            .collect()
    };
    let (plain, _, off) = drive_scene_adapting("adapt_off", ROAD, 0.2, 12.0, force, None);
    let (adapting, _, on) = drive_scene_adapting(
        "adapt_on",
        ROAD,
        0.2,
        12.0,
        force,
        Some(hir::AdaptOptions::default()),
    );
    assert!(off.is_none());
    let on = on.expect("adaptation on");
    assert!(on.emission_updates > 300, "{on:?}");
    assert!(on.max_mean_shift_n > 0.1, "{on:?}");
    assert_eq!(actions(&adapting), actions(&plain));
    assert!(!actions(&plain).is_empty());
}
