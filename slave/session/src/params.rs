//! The session's parameters: what the case is (vehicle, map, goals, obstacles, event time) and
//! every number of the session's policies (intention handling, think deadline and retries, the
//! blocked-trajectory path, the operator timeout), each a documented field with its unit and
//! default, and the checks [`SessionParams::validate`] runs before a session starts.

use shared::scenario::{Bounds, Obstacle, Pose};
use shared::vehicle::VehicleParams;
use splice::SamplingSettings;
use tracking::{StopSettings, TrackerGains};

use crate::SessionError;

/// Which delay is eq. 18's `dt` (see [`IntentParams::dt_rule`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum IntentDelay {
    /// The measured round trip (default): the operator pushes against what the screen showed one
    /// slave-to-master delay ago, and the push reaches the vehicle one master-to-slave delay
    /// later, so the force commands the motion over the whole round trip the operator cannot
    /// yet see.
    #[default]
    RoundTrip,
    /// Half the measured round trip: the command's own travel time (the vehicle moves that long
    /// between the push and its arrival).
    OneWay,
}

/// Which pose is eq. 18's `X_prev` (see [`IntentParams::x_prev`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum XPrevRule {
    /// The state the intended plan starts from (the current trajectory's first node at or after
    /// the vehicle's progress, or its state `t_think` later when the session stitches,
    /// `splice::intended::IntendedStart`), so the goal is measured from where the plan starts
    /// (default).
    #[default]
    PlanStartNode,
    /// The current trajectory's pose `dt` of plan time after the vehicle's progress: where the
    /// vehicle will be when the operator sees the change take effect.
    PredictedOverDt,
}

/// Intention handling: which changes replan, eq. 18, and how a change that arrives while a job
/// is outstanding is handled (supersede or merge).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntentParams {
    /// Smallest |sector angle| that replans, rad (default 12 degrees: between the centres of
    /// the two central sectors, +-5 degrees, and of their neighbours, +-15 degrees, for the
    /// paper's 8 sectors of 10 degrees, so pushing straight ahead never replans).
    pub min_sector_angle_rad: f64,
    /// dt of eq. 18 before any delay is measured, s (the configured round trip, at least
    /// `min_intent_dt_s`). Once a command arrives (one host: twice its age) or the link
    /// publishes its round trip (two hosts), `dt` is that measurement, see `dt_rule`.
    pub intent_dt_s: f64,
    /// Floor of eq. 18's dt, s (default 0.2 s: at no delay the temporary goal still lies
    /// ahead of the braking distance of a slow vehicle).
    pub min_intent_dt_s: f64,
    /// Which measured delay is dt (default the round trip).
    pub dt_rule: IntentDelay,
    /// k_f of eq. 18, (m/s)/N (`gains.k_f_temp_goal_mps_per_n` of the run configuration; default
    /// [`IntentParams::default_k_f`], 1.98 (m/s)/N for Table 1 and the 20 N full scale).
    pub intent_gain_mps_per_n: f64,
    /// Where eq. 18's direction comes from (default the force vector, as written).
    pub direction: splice::temp_goal::Eq18Direction,
    /// Which pose is `X_prev` (default the plan's start node).
    pub x_prev: XPrevRule,
    /// A change that arrives while a job is outstanding supersedes it when its temporary goal
    /// lies more than this from the outstanding job's, m (default 1.0 m, twice the goal
    /// tolerance); closer changes are merged into the outstanding job.
    pub supersede_distance_m: f64,
    /// At most this many supersedes in a row before an adoption (default 2); a further
    /// change beyond `supersede_distance_m` waits for the outstanding job and is submitted as
    /// soon as it finishes (deferred), so a burst of changes cannot starve the think.
    pub max_supersedes: u32,
    /// A middle goal counts as passed once the rear-axle centre comes this close to it, m
    /// (default 1.0 m, the report's middle-goal tolerance); middle goals are passed in order,
    /// and splices and fallback plans lead only through the ones not passed yet.
    pub middle_goal_pass_radius_m: f64,
    /// A change the operator takes back within this time (the committed intention returns to
    /// the straight-ahead one before it) withdraws the splice job it submitted, if that job is
    /// still outstanding, s (default 0.5 s; 0: never). A flick of the hand is not an intention: in
    /// the scripted operator's sessions the decoded changes that reverted within 0.24-0.40 s
    /// were all false (hand drift across a sector boundary), the true ones held 0.64 s and more.
    pub withdraw_within_s: f64,
    /// Caps eq. 18's reach at the distance from `X_prev` to the next middle goal not passed yet
    /// (default true). The reach `dt k_f |F|` grows with the round trip (26.8 m for a full
    /// push at 0.64 s); a temporary goal beyond the next middle goal makes the splice drive
    /// past it and turn back (case 3 at 300 ms each way: a 46.9 s splice). Without middle goals
    /// ahead the beyond-goal rule applies instead (`IntentionAction::BeyondGoal`).
    pub reach_to_next_middle_goal: bool,
    /// Online adaptation of the HMM (paper Algorithm 1; `[intention] adapt` of the run
    /// configuration); `None` (the default): the model stays as trained.
    pub adaptation: Option<hir::AdaptOptions>,
}

/// Default floor of eq. 18's dt, s ([`IntentParams::min_intent_dt_s`]).
const DEFAULT_MIN_INTENT_DT_S: f64 = 0.2;

impl Default for IntentParams {
    fn default() -> Self {
        Self {
            min_sector_angle_rad: 12f64.to_radians(),
            intent_dt_s: 0.2,
            min_intent_dt_s: DEFAULT_MIN_INTENT_DT_S,
            dt_rule: IntentDelay::default(),
            intent_gain_mps_per_n: Self::default_k_f(
                shared::config::Gains::default().k_f1_mps_per_n,
                &VehicleParams::default(),
                DEFAULT_MIN_INTENT_DT_S,
            ),
            direction: splice::temp_goal::Eq18Direction::default(),
            x_prev: XPrevRule::default(),
            supersede_distance_m: 1.0,
            max_supersedes: 2,
            middle_goal_pass_radius_m: 1.0,
            withdraw_within_s: 0.5,
            reach_to_next_middle_goal: true,
            adaptation: None,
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

    /// The default k_f of eq. 18, (m/s)/N, for the axis-1 admittance gain `k_f1_mps_per_n` (so
    /// the full-scale force is `v_max / k_f1`), `vehicle` and the smallest dt `min_dt_s`: a
    /// full-scale push at the smallest dt reaches `d = b(v_max) + PUSH_MARGIN_M + length`, the
    /// push reach at `v_max` plus one vehicle length:
    /// `k_f = d / (min_dt F_full) = k_f1 d / (v_max min_dt)`.
    ///
    /// Why: eq. 18 then decides the temporary goal of a full push at every speed (the push
    /// rule of `splice::intended::reachable_via` only lifts weak pushes), and the goal of a full
    /// push lies a vehicle length beyond where the vehicle could stop, so the plan through it
    /// is a manoeuvre rather than a stop. The paper gives no value; the axis-1 admittance gain
    /// itself (0.15 (m/s)/N) gives 0.6 m for a full 20 N push at 0.2 s, below the 2.25 m braking
    /// distance, so the push rule would override eq. 18 for almost every change, and those
    /// goals beside the moving vehicle make the intended plan several times slower (measured
    /// in `docs/splice/README.md`). The reach does not depend on the force scale: a different
    /// full scale changes `k_f1` and `F_full` in inverse proportion.
    pub fn default_k_f(k_f1_mps_per_n: f64, vehicle: &VehicleParams, min_dt_s: f64) -> f64 {
        let reach_m =
            splice::intended::push_reach_m(vehicle, vehicle.v_max_mps) + vehicle.length_m();
        k_f1_mps_per_n * reach_m / (vehicle.v_max_mps * min_dt_s)
    }

    /// Eq. 18's dt for a round trip of `round_trip_s`, s (see `dt_rule`), at least
    /// `min_intent_dt_s`.
    pub fn dt_s(&self, round_trip_s: f64) -> f64 {
        let d = match self.dt_rule {
            IntentDelay::RoundTrip => round_trip_s,
            IntentDelay::OneWay => 0.5 * round_trip_s,
        };
        d.max(self.min_intent_dt_s)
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

/// The arrival at the goal: when the tracker has played the trajectory to its end and the
/// vehicle stands outside the arrival tolerance of the trajectory's final pose, the session
/// plans a correction from where the vehicle stands (`AdoptionReason::GoalCorrection`), as a
/// driver backs up and straightens out. A full-lock arc (the minimum-time plan ends on one
/// when the goal's heading demands it) leaves the steering no authority to correct an
/// outward drift, so the tracker can end up to about 0.4 m beside the goal; standing still,
/// no feedback removes a lateral offset.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArrivalPolicy {
    /// Plan corrections at all (default true).
    pub correct: bool,
    /// Arrival tolerance on the position, m (default 0.25: half the goal verdict's 0.5 m, so a
    /// correction starts before the verdict fails and its own tracking error has room).
    pub position_tolerance_m: f64,
    /// Arrival tolerance on the heading, rad (default 0.1: half the verdict's 0.2 rad).
    pub heading_tolerance_rad: f64,
    /// Corrections per session at most (default 2): a correction is a short manoeuvre whose
    /// own tracking error is far smaller; a third would mean the tolerance cannot be met.
    pub max_corrections: u32,
    /// Below this speed the vehicle at the trajectory's end counts as standing, m/s (default
    /// 0.02).
    pub at_rest_speed_mps: f64,
    /// Interval between correction requests when one fails, s (default 0.5).
    pub retry_interval_s: f64,
}

impl ArrivalPolicy {
    /// The policy the run configuration's `[arrival]` table gives (the tolerances, the count
    /// and the switch; the standing speed and the retry interval keep their defaults).
    pub fn from_config(c: &shared::config::ArrivalConfig) -> Self {
        Self {
            correct: c.correct,
            position_tolerance_m: c.position_tolerance_m,
            heading_tolerance_rad: c.heading_tolerance_rad,
            max_corrections: c.max_corrections,
            at_rest_speed_mps: 0.02,
            retry_interval_s: 0.5,
        }
    }
}

impl Default for ArrivalPolicy {
    /// The defaults of `[arrival]` (`shared::config::ArrivalConfig::default`).
    fn default() -> Self {
        Self::from_config(&shared::config::ArrivalConfig::default())
    }
}

/// How the simulated vehicle differs from the planner's model (a robustness knob of the
/// simulation: the session's vehicle step integrates the bicycle with these values while the
/// planner and the tracker keep `SessionParams::vehicle`). The default is no mismatch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantMismatch {
    /// The simulated wheelbase over the planner's (default 1: none). Above 1 the vehicle turns
    /// wider than planned at the same steering angle, as an under-steering car does.
    pub wheelbase_scale: f64,
}

impl Default for PlantMismatch {
    fn default() -> Self {
        Self {
            wheelbase_scale: 1.0,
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
    /// The arrival at the goal and its correction.
    pub arrival: ArrivalPolicy,
    /// The simulated vehicle's mismatch with the planner's model (default none).
    pub plant: PlantMismatch,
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
            ("arrival.retry_interval_s", self.arrival.retry_interval_s),
            (
                "arrival.position_tolerance_m",
                self.arrival.position_tolerance_m,
            ),
            (
                "arrival.heading_tolerance_rad",
                self.arrival.heading_tolerance_rad,
            ),
            ("arrival.at_rest_speed_mps", self.arrival.at_rest_speed_mps),
            (
                "intent.middle_goal_pass_radius_m",
                self.intent.middle_goal_pass_radius_m,
            ),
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
            ("intent.withdraw_within_s", self.intent.withdraw_within_s),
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
        let scale = self.plant.wheelbase_scale;
        if !(scale.is_finite() && (0.5..=2.0).contains(&scale)) {
            return bad(
                "plant.wheelbase_scale",
                scale,
                "must be finite and in [0.5, 2]",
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plant_mismatch_and_the_arrival_policy_are_checked() {
        let setup = crate::setup::setup_case(&crate::setup::SetupOptions::paper(1)).unwrap();
        let ok = setup.session;
        assert!(ok.validate().is_ok());
        let field_of = |p: &SessionParams| match p.validate() {
            Err(SessionError::InvalidParams { field, .. }) => field,
            other => panic!("expected InvalidParams, got {other:?}"),
        };
        for scale in [0.0, 0.4, 2.5, f64::NAN, f64::INFINITY] {
            let mut p = ok.clone();
            p.plant.wheelbase_scale = scale;
            assert_eq!(field_of(&p), "plant.wheelbase_scale", "{scale}");
        }
        let mut p = ok.clone();
        p.arrival.position_tolerance_m = 0.0;
        assert_eq!(field_of(&p), "arrival.position_tolerance_m");
        let mut p = ok.clone();
        p.arrival.heading_tolerance_rad = f64::NAN;
        assert_eq!(field_of(&p), "arrival.heading_tolerance_rad");
        let mut p = ok;
        p.arrival.at_rest_speed_mps = -1.0;
        assert_eq!(field_of(&p), "arrival.at_rest_speed_mps");
    }

    #[test]
    fn default_k_f_reaches_past_the_push_reach_at_full_scale_for_any_force_scale() {
        let v = VehicleParams::default();
        let reach = splice::intended::push_reach_m(&v, v.v_max_mps) + v.length_m();
        for full_scale_n in [20.0, 30.0] {
            let k_f1 = v.v_max_mps / full_scale_n;
            let k_f = IntentParams::default_k_f(k_f1, &v, 0.2);
            // Eq. 18's reach of a full-scale push at the smallest dt.
            assert!((0.2 * k_f * full_scale_n - reach).abs() < 1e-12);
        }
        let d = IntentParams::default();
        // The 20 N full scale: k_f1 = 3 m/s / 20 N = 0.15 (m/s)/N, the reach b(v_max) + margin +
        // length = 7.94 m, k_f = 0.15 * 7.94 / (3 * 0.2) = 1.985 (m/s)/N.
        assert!(
            (d.intent_gain_mps_per_n - 1.9848).abs() < 1e-3,
            "{}",
            d.intent_gain_mps_per_n
        );
        assert_eq!(d.dt_s(0.1), 0.2);
        assert_eq!(d.dt_s(0.5), 0.5);
        let one_way = IntentParams {
            dt_rule: IntentDelay::OneWay,
            ..d
        };
        assert_eq!(one_way.dt_s(0.6), 0.3);
    }
}
