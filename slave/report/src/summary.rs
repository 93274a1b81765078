//! The run summary computed from a recording: goal reached, time, clearance and collisions of
//! the driven footprint (checked with the planner's independent verifier), limits, replans,
//! think timings, tracking error, splice continuity, and the live intention scores against the
//! operator's true intention (`crate::live_intention`).

use std::path::Path;

use hsc_record::Recording;
use planner::verify::{verify, VerifyTolerances, Violation};
use shared::record::{AdoptionReason, FaultCode, TrajectoryRec, VehicleStateRec};
use shared::scenario::{Obstacle, Pose};
use shared::state::TrajectorySample;
use vehicle_model::trajectory::Trajectory;

use crate::live_intention::{score_recording, LiveIntention};

/// A goal counts as reached within this distance of the rear-axle centre, m.
pub const GOAL_TOLERANCE_M: f64 = 0.5;
/// ... and within this heading difference, rad.
pub const GOAL_HEADING_TOLERANCE_RAD: f64 = 0.2;
/// ... and below this speed, m/s.
pub const GOAL_SPEED_TOLERANCE_MPS: f64 = 0.1;
/// A middle goal counts as passed when the vehicle comes this close, m.
pub const MIDDLE_GOAL_TOLERANCE_M: f64 = 1.0;
/// Largest state jump accepted where a spliced trajectory takes over, per component.
pub const SPLICE_JUMP_TOLERANCE: f64 = 1e-3;

/// The summary of one run.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Summary {
    /// Scenario case.
    pub case_id: u32,
    /// Seed.
    pub seed: u64,
    /// Which process wrote the recording.
    pub writer: String,
    /// True when the final state is at the goal (pose and speed tolerances above).
    pub reached_goal: bool,
    /// Session time of the arrival for good: the first state of the final stretch of states at
    /// the goal, s (a vehicle that passed through the tolerance and was corrected arrives when
    /// the correction ends); `None` when the run did not end at the goal.
    pub time_to_goal_s: Option<f64>,
    /// Recorded duration, s.
    pub duration_s: f64,
    /// Distance of the planned goal from the scenario's goal (a colliding goal is moved), m.
    pub goal_moved_m: f64,
    /// Final distance to the (planned) goal, m.
    pub final_goal_distance_m: f64,
    /// Final heading difference to the goal, rad.
    pub final_goal_heading_error_rad: f64,
    /// Smallest footprint-to-obstacle distance of the driven motion over all obstacles
    /// (including ones revealed later), m.
    pub min_clearance_m: f64,
    /// Collisions the verifier found on the driven motion.
    pub collisions: usize,
    /// True when the driven motion passes the verifier (footprint, bounds, map, dynamics).
    pub driven_verified: bool,
    /// The verifier's violations on the driven motion, as text (first few).
    pub driven_violations: Vec<String>,
    /// True when the applied v, phi, a, omega never exceeded the limits.
    pub limits_respected: bool,
    /// Largest |v|, m/s.
    pub max_abs_v_mps: f64,
    /// Largest |phi|, rad.
    pub max_abs_phi_rad: f64,
    /// Largest |a|, m/s^2.
    pub max_abs_a_mps2: f64,
    /// Largest |omega|, rad/s.
    pub max_abs_omega_radps: f64,
    /// Adopted replacements of the initial trajectory.
    pub replans: usize,
    /// Think jobs started (the initial plan included).
    pub think_jobs: usize,
    /// Think results that failed or were rejected.
    pub think_failures: usize,
    /// Why think results were not adopted (first few).
    pub think_rejections: Vec<String>,
    /// Faults recorded, as `code: message` (first few).
    pub fault_messages: Vec<String>,
    /// Median think time, ms.
    pub think_ms_p50: Option<f64>,
    /// Largest think time, ms.
    pub think_ms_max: Option<f64>,
    /// Every adopted trajectory continuous (verifier defect) and equal to its predecessor where
    /// it took over.
    pub splice_continuous: bool,
    /// Largest state jump where a trajectory took over.
    pub splice_max_jump: f64,
    /// Intention changes detected.
    pub intention_changes: usize,
    /// Middle goals passed within [`MIDDLE_GOAL_TOLERANCE_M`], in order.
    pub middle_goals_passed: Vec<bool>,
    /// Closest approach to each middle goal, m.
    pub middle_goal_distance_m: Vec<f64>,
    /// Largest distance to the reference point after the first second, m.
    pub tracking_error_max_m: f64,
    /// RMS of the distance to the reference point, m.
    pub tracking_error_rms_m: f64,
    /// Largest lateral error, m.
    pub cross_track_max_m: f64,
    /// Faults recorded.
    pub faults: usize,
    /// Times the current trajectory was found blocked and the stop-before-obstacle cap engaged.
    pub safety_stops: usize,
    /// Fresh plans from the standing vehicle adopted while blocked.
    pub restarts: usize,
    /// Adopted splices through an operator's temporary goal (`operator_splice`).
    pub operator_splices: usize,
    /// Adopted fallback splices toward the goal after the operator timeout (`fallback_splice`).
    pub fallback_splices: usize,
    /// Operator splices undone because the operator took the change back before their first
    /// junction (`taken_back`: the trajectory before was restored).
    #[serde(default)]
    pub taken_back_splices: usize,
    /// Fresh plans from the standing vehicle adopted because it finished its trajectory
    /// outside the arrival tolerance (`goal_correction`).
    #[serde(default)]
    pub goal_corrections: usize,
    /// Splices re-requested after an overrun or a passed junction.
    pub think_retries: usize,
    /// Intention changes whose temporary goal of eq. 18 lay closer than the braking distance
    /// plus the push margin, so the push rule overrode eq. 18 (`/hir/change` `eq18_pushed`).
    #[serde(default)]
    pub temp_goal_pushes: usize,
    /// Records the recorder dropped (from the last loop statistics record).
    pub dropped_records: u64,
    /// Vehicle state records.
    pub vehicle_samples: usize,
    /// The decoded and committed intention scored against the operator's true intention
    /// (`crate::live_intention`); `None` when it could not be scored (`live_intention_error`).
    #[serde(default)]
    pub live_intention: Option<LiveIntention>,
    /// Why the live intention was not scored (no ground truth, an unreadable truth log, ...).
    #[serde(default)]
    pub live_intention_error: Option<String>,
}

impl Summary {
    /// The run's verdict: the goal reached (position, heading and speed), every middle goal
    /// passed (within [`MIDDLE_GOAL_TOLERANCE_M`], in order) and the driven footprint never
    /// touched an obstacle (no collision, positive clearance).
    pub fn passed(&self) -> bool {
        self.reached_goal
            && self.middle_goals_passed.iter().all(|p| *p)
            && self.collisions == 0
            && self.min_clearance_m > 0.0
    }

    /// One line: PASS/FAIL, goal distance, heading error, clearance, collisions and what
    /// produced the adopted trajectories.
    pub fn verdict_line(&self) -> String {
        let middle = if self.middle_goals_passed.is_empty() {
            String::new()
        } else {
            format!(
                ", middle goals {}/{}",
                self.middle_goals_passed.iter().filter(|p| **p).count(),
                self.middle_goals_passed.len()
            )
        };
        format!(
            "{}: case {} seed {}: goal {} ({:.3} m, {:.3} rad){middle}, clearance {:.3} m, \
             collisions {}, tracking max {:.2} m, splices {} operator / {} fallback, restarts {}, \
             goal corrections {}, {:.1} s",
            if self.passed() { "PASS" } else { "FAIL" },
            self.case_id,
            self.seed,
            if self.reached_goal {
                "reached"
            } else {
                "missed"
            },
            self.final_goal_distance_m,
            self.final_goal_heading_error_rad,
            self.min_clearance_m,
            self.collisions,
            self.tracking_error_max_m,
            self.operator_splices,
            self.fallback_splices,
            self.restarts,
            self.goal_corrections,
            self.time_to_goal_s.unwrap_or(self.duration_s),
        )
    }

    /// One line of the live intention scores (precision, recall, false changes per minute, ...),
    /// or why they are missing.
    pub fn intention_line(&self) -> String {
        match (&self.live_intention, &self.live_intention_error) {
            (Some(l), _) => l.line(),
            (None, Some(e)) => format!("intention: not scored: {e}"),
            (None, None) => "intention: not scored".into(),
        }
    }
}

/// The driven motion as a trajectory (applied controls as the zero-order hold). The vehicle
/// model integrates exactly one period per control step, so sample times are snapped to the
/// step grid of `rate_hz` (a deployed loop's wake-up jitter is not vehicle motion).
pub fn driven_trajectory(states: &[VehicleStateRec], rate_hz: f64) -> Trajectory {
    let mut samples: Vec<TrajectorySample> = Vec::with_capacity(states.len());
    let rate = if rate_hz.is_finite() && rate_hz > 0.0 {
        rate_hz
    } else {
        50.0
    };
    let t0 = states.first().map_or(0.0, |s| s.t_s);
    for (k, s) in states.iter().enumerate() {
        let t = t0 + k as f64 / rate;
        if samples.last().is_some_and(|p| t <= p.t_s) {
            continue;
        }
        samples.push(TrajectorySample {
            t_s: t,
            state: s.state,
        });
    }
    Trajectory { samples }
}

/// A recorded trajectory as a [`Trajectory`].
pub fn to_trajectory(t: &TrajectoryRec) -> Trajectory {
    Trajectory {
        samples: t.samples.clone(),
    }
}

/// The obstacles of a recording's session.
pub fn obstacles_of(rec: &Recording) -> Vec<Obstacle> {
    rec.meta
        .obstacles
        .iter()
        .map(|v| Obstacle {
            vertices: v.clone(),
        })
        .collect()
}

fn at_goal(s: &VehicleStateRec, goal: &Pose) -> bool {
    (s.state.x_m - goal.x).hypot(s.state.y_m - goal.y) <= GOAL_TOLERANCE_M
        && shared::angle::wrap_to_pi(s.state.theta_rad - goal.theta).abs()
            <= GOAL_HEADING_TOLERANCE_RAD
        && s.state.v_mps.abs() <= GOAL_SPEED_TOLERANCE_MPS
}

fn percentile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted.get(i).copied()
}

/// Computes the summary of a recording, scoring the live intention against the recording's own
/// `/hir/intention_truth` records (lockstep).
pub fn summarise(rec: &Recording) -> Summary {
    summarise_with_truth(rec, None)
}

/// [`summarise`] with the live intention scored against the truth side log `truth_log` (process
/// mode: `joystick-emu --truth-log`) when one is given. A missing or malformed log leaves the
/// rest of the summary intact and says why in `live_intention_error`.
pub fn summarise_with_truth(rec: &Recording, truth_log: Option<&Path>) -> Summary {
    let meta = &rec.meta;
    let veh = meta.vehicle;
    let states = rec.vehicle_states();
    let obstacles = obstacles_of(rec);
    let driven = driven_trajectory(&states, meta.rate_hz);
    // Driven states are integrated with one RK4 step per period; the verifier's fine
    // re-integration agrees to ~1e-7, so its default tolerances apply unchanged.
    let report = if driven.samples.len() >= 2 {
        Some(verify(
            &driven,
            &veh,
            &obstacles,
            &meta.bounds,
            &VerifyTolerances::default(),
        ))
    } else {
        None
    };
    let collisions = report.as_ref().map_or(0, |r| {
        r.violations
            .iter()
            .filter(|v| matches!(v, Violation::Collision { .. }))
            .count()
    });
    let slack = 1.0 + 1e-6;
    let max_abs =
        |f: fn(&VehicleStateRec) -> f64| states.iter().map(|s| f(s).abs()).fold(0.0, f64::max);
    let max_abs_v_mps = max_abs(|s| s.state.v_mps);
    let max_abs_phi_rad = max_abs(|s| s.state.phi_rad);
    let max_abs_a_mps2 = max_abs(|s| s.state.a_mps2);
    let max_abs_omega_radps = max_abs(|s| s.state.omega_radps);
    let limits_respected = max_abs_v_mps <= veh.v_max_mps * slack
        && max_abs_phi_rad <= veh.phi_max_rad * slack
        && max_abs_a_mps2 <= veh.a_max_mps2 * slack
        && max_abs_omega_radps <= veh.omega_max_radps * slack;
    let last = states.last().copied().unwrap_or_default();
    let trajs = rec.trajectories();
    // The planner moves a goal that collides with an obstacle to the nearest free pose (see
    // scenarios/paper.toml): the goal reached is the end of the last adopted trajectory.
    let goal = trajs
        .last()
        .and_then(|t| t.samples.last())
        .map(|s| Pose {
            x: s.state.x_m,
            y: s.state.y_m,
            theta: s.state.theta_rad,
        })
        .unwrap_or(meta.goal);
    let goal_moved_m = (goal.x - meta.goal.x).hypot(goal.y - meta.goal.y);
    let reached_goal = !states.is_empty() && at_goal(&last, &goal);
    let time_to_goal_s = reached_goal
        .then(|| {
            let k = states
                .iter()
                .rposition(|s| !at_goal(s, &goal))
                .map_or(0, |k| k + 1);
            states.get(k).map(|s| s.t_s)
        })
        .flatten();
    let mut splice_continuous = true;
    let mut splice_max_jump = 0.0f64;
    for w in trajs.windows(2) {
        let (old, new) = (to_trajectory(&w[0]), to_trajectory(&w[1]));
        let tau = w[1].tau_at_adoption_s;
        // A restart or a goal correction (fresh plans from the standing vehicle) begins where
        // the vehicle stands, not on its predecessor: no junction to compare.
        let junction = (!w[1].reason.is_from_rest())
            .then(|| old.sample_at(tau).zip(new.sample_at(tau)))
            .flatten();
        if let Some((a, b)) = junction {
            let (fa, fb) = (a.state.to_array(), b.state.to_array());
            // The controls (a, omega) are zero-order held: compare the state part only.
            for k in 0..5 {
                let d = if k == 2 {
                    shared::angle::wrap_to_pi(fa[k] - fb[k]).abs()
                } else {
                    (fa[k] - fb[k]).abs()
                };
                splice_max_jump = splice_max_jump.max(d);
            }
        }
        let vr = verify(
            &new,
            &veh,
            &[],
            &meta.bounds,
            &VerifyTolerances {
                min_clearance_m: f64::NEG_INFINITY,
                ..VerifyTolerances::default()
            },
        );
        if !vr.passed {
            splice_continuous = false;
        }
    }
    if splice_max_jump > SPLICE_JUMP_TOLERANCE {
        splice_continuous = false;
    }

    let results = rec.think_results();
    let mut think: Vec<f64> = results
        .iter()
        .filter(|r| r.ok)
        .map(|r| r.think_ms)
        .collect();
    think.sort_by(f64::total_cmp);
    let think_jobs = rec
        .iter(|r| matches!(r, shared::record::Record::ThinkJob(_)).then_some(()))
        .count();
    let intention_changes = rec
        .iter(|r| matches!(r, shared::record::Record::IntentionChange(_)).then_some(()))
        .count();
    let temp_goal_pushes = rec
        .iter(|r| match r {
            shared::record::Record::IntentionChange(c) if c.eq18_pushed => Some(()),
            _ => None,
        })
        .count();
    let middle_goal_distance_m: Vec<f64> = meta
        .middle_goals
        .iter()
        .map(|g| {
            states
                .iter()
                .map(|s| (s.state.x_m - g.x).hypot(s.state.y_m - g.y))
                .fold(f64::INFINITY, f64::min)
        })
        .collect();
    let settled: Vec<&VehicleStateRec> = states
        .iter()
        .filter(|s| s.t_s >= states.first().map_or(0.0, |f| f.t_s) + 1.0)
        .collect();
    let tracking_error_max_m = settled
        .iter()
        .map(|s| s.tracking_error_m)
        .fold(0.0, f64::max);
    let tracking_error_rms_m = if states.is_empty() {
        0.0
    } else {
        (states
            .iter()
            .map(|s| s.tracking_error_m.powi(2))
            .sum::<f64>()
            / states.len() as f64)
            .sqrt()
    };
    let dropped_records = rec
        .iter(|r| match r {
            shared::record::Record::LoopStats(l) => Some(l.dropped_records),
            _ => None,
        })
        .last()
        .unwrap_or(0);
    let live = score_recording(rec, truth_log);
    Summary {
        case_id: meta.case_id,
        seed: meta.seed,
        writer: meta.writer.clone(),
        reached_goal,
        time_to_goal_s,
        duration_s: match (states.first(), states.last()) {
            (Some(a), Some(b)) => b.t_s - a.t_s,
            _ => 0.0,
        },
        goal_moved_m,
        final_goal_distance_m: (last.state.x_m - goal.x).hypot(last.state.y_m - goal.y),
        final_goal_heading_error_rad: shared::angle::wrap_to_pi(last.state.theta_rad - goal.theta)
            .abs(),
        min_clearance_m: report.as_ref().map_or(f64::INFINITY, |r| r.min_clearance_m),
        collisions,
        driven_verified: report.as_ref().is_some_and(|r| r.passed),
        driven_violations: report
            .as_ref()
            .map(|r| {
                r.violations
                    .iter()
                    .take(8)
                    .map(|v| format!("{v:?}"))
                    .collect()
            })
            .unwrap_or_default(),
        limits_respected,
        max_abs_v_mps,
        max_abs_phi_rad,
        max_abs_a_mps2,
        max_abs_omega_radps,
        replans: trajs.iter().filter(|t| t.version > 0).count(),
        think_jobs,
        think_failures: results.iter().filter(|r| !r.adopted).count(),
        think_rejections: results
            .iter()
            .filter(|r| !r.adopted)
            .take(6)
            .map(|r| format!("job {} at {:.2} s: {}", r.job_id, r.t_s, r.message))
            .collect(),
        fault_messages: rec
            .faults()
            .iter()
            .take(6)
            .map(|f| format!("{:.2} s {}: {}", f.t_s, f.code, f.message))
            .collect(),
        think_ms_p50: percentile(&think, 0.5),
        think_ms_max: think.last().copied(),
        splice_continuous,
        splice_max_jump,
        intention_changes,
        middle_goals_passed: middle_goal_distance_m
            .iter()
            .map(|d| *d <= MIDDLE_GOAL_TOLERANCE_M)
            .collect(),
        middle_goal_distance_m,
        tracking_error_max_m,
        tracking_error_rms_m,
        cross_track_max_m: states
            .iter()
            .map(|s| s.cross_track_m.abs())
            .fold(0.0, f64::max),
        faults: rec.faults().len(),
        safety_stops: rec
            .faults()
            .iter()
            .filter(|f| f.code == FaultCode::StopBeforeObstacle)
            .count(),
        restarts: trajs
            .iter()
            .filter(|t| t.reason == AdoptionReason::Restart)
            .count(),
        operator_splices: trajs
            .iter()
            .filter(|t| t.reason == AdoptionReason::OperatorSplice)
            .count(),
        fallback_splices: trajs
            .iter()
            .filter(|t| t.reason == AdoptionReason::FallbackSplice)
            .count(),
        taken_back_splices: trajs
            .iter()
            .filter(|t| t.reason == AdoptionReason::TakenBack)
            .count(),
        goal_corrections: trajs
            .iter()
            .filter(|t| t.reason == AdoptionReason::GoalCorrection)
            .count(),
        think_retries: rec
            .faults()
            .iter()
            .filter(|f| f.code == FaultCode::ThinkRetry)
            .count(),
        temp_goal_pushes,
        dropped_records,
        vehicle_samples: states.len(),
        live_intention: live.as_ref().ok().cloned(),
        live_intention_error: live.err().map(|e| e.to_string()),
    }
}
