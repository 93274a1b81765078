//! The session's parameters: what the case is (vehicle, map, goals, obstacles, event time) and
//! every number of the session's policies (intention handling, think deadline and retries, the
//! blocked-trajectory path, the operator timeout), each a documented field with its unit and
//! default, and the checks [`SessionParams::validate`] runs before a session starts.

use shared::scenario::{Bounds, Obstacle, Pose};
use shared::vehicle::VehicleParams;
use splice::SamplingSettings;
use tracking::{StopSettings, TrackerGains};

use crate::SessionError;

/// Intention handling: which changes replan, eq. 18, and how a change that arrives while a job
/// is outstanding is handled (supersede or merge).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntentParams {
    /// Smallest |sector angle| that replans, rad (default 12 degrees: between the centres of
    /// the two central sectors, +-5 degrees, and of their neighbours, +-15 degrees, for the
    /// paper's 8 sectors of 10 degrees, so pushing straight ahead never replans).
    pub min_sector_angle_rad: f64,
    /// dt of eq. 18, s (the round-trip delay, at least `min_intent_dt_s`).
    pub intent_dt_s: f64,
    /// Floor of `intent_dt_s`, s (default 0.2 s: at no delay the temporary goal still lies
    /// ahead of the braking distance of a slow vehicle).
    pub min_intent_dt_s: f64,
    /// k_f of eq. 18, (m/s)/N (default 1.2).
    pub intent_gain_mps_per_n: f64,
    /// A change that arrives while a job is outstanding supersedes it when its temporary goal
    /// lies more than this from the outstanding job's, m (default 1.0 m, twice the goal
    /// tolerance); closer changes are merged into the outstanding job.
    pub supersede_distance_m: f64,
    /// At most this many supersedes in a row before an adoption (default 2); a further
    /// change beyond `supersede_distance_m` waits for the outstanding job and is submitted as
    /// soon as it finishes (deferred), so a burst of changes cannot starve the think.
    pub max_supersedes: u32,
}

impl Default for IntentParams {
    fn default() -> Self {
        Self {
            min_sector_angle_rad: 12f64.to_radians(),
            intent_dt_s: 0.2,
            min_intent_dt_s: 0.2,
            intent_gain_mps_per_n: 1.2,
            supersede_distance_m: 1.0,
            max_supersedes: 2,
        }
    }
}

impl IntentParams {
    /// The defaults with dt of eq. 18 for a one-way delay each way: the round trip, at least
    /// `min_intent_dt_s`.
    pub fn for_delays(fwd_ms: f64, back_ms: f64) -> Self {
        let d = Self::default();
        Self {
            intent_dt_s: ((fwd_ms + back_ms) * 1e-3).max(d.min_intent_dt_s),
            ..d
        }
    }
}

/// The think's deadline and retry policy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThinkPolicy {
    /// Real mode: safety margin of the think deadline, s. The deadline is the soonest the
    /// vehicle can reach the splice's earliest junction (`t_think` of plan time after t0)
    /// minus this margin. `None`: no deadline (the lockstep simulation).
    pub deadline_margin_s: Option<f64>,
    /// Longest deadline ever given to a job, s (default 10 s: a playback rate near zero
    /// would otherwise give an unbounded wait).
    pub max_deadline_s: f64,
    /// Largest think budget (plan time from t0 to the first junction) a retry grows to, s
    /// (default 4 s).
    pub max_budget_s: f64,
    /// Re-requests after a failed or overrun splice or a passed junction, per intention change
    /// (default 3).
    pub max_retries: u32,
    /// A retry multiplies the think budget by this factor (default 1.5).
    pub budget_growth: f64,
    /// ... and gives at least the measured think time times this factor, so the next job has
    /// time to finish (default 1.25).
    pub budget_per_think_time: f64,
}

impl Default for ThinkPolicy {
    fn default() -> Self {
        Self {
            deadline_margin_s: None,
            max_deadline_s: 10.0,
            max_budget_s: 4.0,
            max_retries: 3,
            budget_growth: 1.5,
            budget_per_think_time: 1.25,
        }
    }
}

/// The blocked-trajectory path (safety): the operator timeout, the fallback and the restart
/// from rest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlockedPolicy {
    /// Added to the measured round trip to give the operator timeout, s: while the trajectory
    /// is blocked, the session waits this long (plus the round trip) for an intention change
    /// before it plans around the obstacle itself. Default 1.0 s: the scripted operator
    /// reacts 0.3 s after it sees the obstacle, the decoder commits within about 0.1 s, and a
    /// human's choice reaction time is 0.5-1.0 s.
    pub reaction_allowance_s: f64,
    /// Interval between fallback requests while the trajectory stays blocked, s (default
    /// 0.5 s).
    pub retry_interval_s: f64,
    /// Below this speed the vehicle at its stop counts as standing: the fallback is a fresh
    /// plan from rest instead of a splice, m/s (default 0.02).
    pub at_rest_speed_mps: f64,
    /// A fresh plan from rest is adopted only while the vehicle is still slower than this,
    /// m/s (default 0.05) ...
    pub restart_max_speed_mps: f64,
    /// ... and within this of the plan's start, m (default 0.1).
    pub restart_max_offset_m: f64,
}

impl Default for BlockedPolicy {
    fn default() -> Self {
        Self {
            reaction_allowance_s: 1.0,
            retry_interval_s: 0.5,
            at_rest_speed_mps: 0.02,
            restart_max_speed_mps: 0.05,
            restart_max_offset_m: 0.1,
        }
    }
}

/// Everything a session needs to know.
#[derive(Debug, Clone)]
pub struct SessionParams {
    /// The vehicle.
    pub vehicle: VehicleParams,
    /// Map bounds.
    pub bounds: Bounds,
    /// Start pose (already moved out of collision if the planner needed that).
    pub start: Pose,
    /// Final goal.
    pub goal: Pose,
    /// Middle goals announced at `t0_s`.
    pub middle_goals: Vec<Pose>,
    /// All obstacles of the scene.
    pub obstacles: Vec<Obstacle>,
    /// Indices of obstacles unknown until `t0_s`.
    pub revealed_at_t0: Vec<usize>,
    /// Event time of the case, s.
    pub t0_s: Option<f64>,
    /// Control period, s.
    pub dt_s: f64,
    /// Commands older than this are stale, ns.
    pub command_timeout_ns: u64,
    /// Tracker gains.
    pub tracker: TrackerGains,
    /// Intention handling.
    pub intent: IntentParams,
    /// Junction sampling of the splice.
    pub sampling: SamplingSettings,
    /// Think deadline and retries.
    pub think: ThinkPolicy,
    /// The blocked-trajectory path.
    pub blocked: BlockedPolicy,
    /// Where and how the vehicle stops before an obstacle that blocks its trajectory.
    pub stop: StopSettings,
}

impl SessionParams {
    /// Checks the values a session cannot run with.
    pub fn validate(&self) -> Result<(), SessionError> {
        let bad = |field: &'static str, value: f64, reason: &'static str| {
            Err(SessionError::InvalidParams {
                field,
                value: value.to_string(),
                reason,
            })
        };
        let positive = [
            ("dt_s", self.dt_s),
            (
                "intent.intent_gain_mps_per_n",
                self.intent.intent_gain_mps_per_n,
            ),
            ("think.max_budget_s", self.think.max_budget_s),
            ("think.max_deadline_s", self.think.max_deadline_s),
            ("blocked.retry_interval_s", self.blocked.retry_interval_s),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, v, "must be finite and > 0");
            }
        }
        let non_negative = [
            (
                "intent.min_sector_angle_rad",
                self.intent.min_sector_angle_rad,
            ),
            ("intent.intent_dt_s", self.intent.intent_dt_s),
            (
                "intent.supersede_distance_m",
                self.intent.supersede_distance_m,
            ),
            (
                "blocked.reaction_allowance_s",
                self.blocked.reaction_allowance_s,
            ),
        ];
        for (field, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, v, "must be finite and >= 0");
            }
        }
        if !(self.think.budget_growth.is_finite() && self.think.budget_growth >= 1.0) {
            return bad(
                "think.budget_growth",
                self.think.budget_growth,
                "must be finite and >= 1",
            );
        }
        if self.command_timeout_ns == 0 {
            return bad("command_timeout_ns", 0.0, "must be > 0");
        }
        for (field, p) in [("start", self.start), ("goal", self.goal)] {
            if !(p.x.is_finite() && p.y.is_finite() && p.theta.is_finite()) {
                return bad(field, f64::NAN, "pose must be finite");
            }
        }
        Ok(())
    }
}
