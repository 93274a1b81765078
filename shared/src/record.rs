//! What a session records: the typed payloads (`*Rec`), the [`Record`] enum, and the one
//! channel table that gives each record kind its topic and JSON Schema. Pure data; the MCAP
//! writer, the background recorder thread and the reader are the `hsc-record` crate.
//!
//! The channels are one table ([`channels`], made by the `channel_table!` macro): each row gives a
//! record kind's [`Record`] variant and payload type, its topic and its schema name; the topic
//! constants, [`Record::topic`], [`Record::to_json`], [`Record::from_json`] and the JSON Schemas
//! all come from that row. Every channel uses JSON message encoding with a JSON Schema
//! (`jsonschema` schema encoding), which Foxglove and PlotJuggler open without plugins.
//!
//! Loops hand records to a [`RecordSink`]: a `Vec` in the lockstep simulation, the background
//! recorder's non-blocking sender in the deployed slave. Per-cycle records are small fixed-size
//! structs; only trajectory records (sent when a trajectory is adopted, not per cycle) carry a
//! heap buffer, which the producer moves in.

use serde::{Deserialize, Serialize};

use crate::link_stats::{link_flags, LinkStats};
use crate::scenario::{Bounds, Pose};
use crate::state::{FullState, TrajectorySample};
use crate::vehicle::VehicleParams;

/// Static description of a session, written once at the start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionMeta {
    /// Which process wrote the file (`sim`, `slave`, `master`).
    pub writer: String,
    /// Scenario case id.
    pub case_id: u32,
    /// Seed of every random source of the session.
    pub seed: u64,
    /// One-way injected delay master -> slave, ms.
    pub delay_fwd_ms: f64,
    /// One-way injected delay slave -> master, ms.
    pub delay_back_ms: f64,
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// The vehicle.
    pub vehicle: VehicleParams,
    /// Map bounds.
    pub bounds: Bounds,
    /// Start pose.
    pub start: Pose,
    /// Final goal.
    pub goal: Pose,
    /// Middle goals (case 3), in order.
    pub middle_goals: Vec<Pose>,
    /// Every obstacle of the case (vertices, counter-clockwise, not closed).
    pub obstacles: Vec<Vec<[f64; 2]>>,
    /// Indices of obstacles unknown at start and revealed at `t0_s` (perception stand-in).
    pub revealed_at_t0: Vec<usize>,
    /// Event time of the case, s.
    pub t0_s: Option<f64>,
}

/// One operator command as sent by the master (or as received by the slave).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct OperatorCommandRec {
    /// Session time, s.
    pub t_s: f64,
    /// Sequence number.
    pub seq: u64,
    /// Axis 1 hand force, N.
    pub f1_n: f64,
    /// Axis 2 hand force, N.
    pub f2_n: f64,
    /// Speed reference v_r = k_F f1, m/s.
    pub v_ref_mps: f64,
    /// Age of the command when used (0 at the sender), ms.
    pub age_ms: f64,
}

/// One vehicle state of the slave's control loop, with tracking diagnostics.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct VehicleStateRec {
    /// Session time, s.
    pub t_s: f64,
    /// The state at `t_s` and the control applied from `t_s` to the next step (recorded flat:
    /// `x_m .. omega_radps`).
    #[serde(flatten)]
    pub state: FullState,
    /// Operator speed reference the slave used, m/s.
    pub v_ref_mps: f64,
    /// Lateral tracking error to the reference, m.
    pub cross_track_m: f64,
    /// Distance to the time-scaled reference point, m.
    pub tracking_error_m: f64,
    /// Heading error, rad.
    pub heading_error_rad: f64,
    /// Reference time on the current trajectory, s.
    pub tau_s: f64,
    /// Version of the trajectory being tracked.
    pub traj_version: u32,
}

/// A trajectory adopted by the control loop (initial plan or spliced replacement).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TrajectoryRec {
    /// Session time of adoption, s.
    pub t_s: f64,
    /// Version (0 = initial plan).
    pub version: u32,
    /// What produced the trajectory.
    pub reason: AdoptionReason,
    /// The tracker's reference time on the trajectory at adoption, s (splices keep the time
    /// axis of the trajectory they replace).
    pub tau_at_adoption_s: f64,
    /// Samples; their time is on the trajectory's own clock (see `TrajectoryRec::t_s`).
    pub samples: Vec<TrajectorySample>,
}

/// The decoded intention after one command.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct IntentionRec {
    /// Session time, s.
    pub t_s: f64,
    /// Decoded hidden state (sector index).
    pub state: u32,
    /// Sector angle of the state, rad (0 = straight ahead, > 0 left).
    pub sector_angle_rad: f64,
    /// Posterior probability of the decoded state.
    pub posterior: f64,
    /// The intention the change detector has committed after this command
    /// ([`crate::messages::INTENTION_NONE`] when none: never committed, or the stick was
    /// released).
    #[serde(default = "intention_none")]
    pub committed: u32,
}

fn intention_none() -> u32 {
    crate::messages::INTENTION_NONE
}

/// The scripted operator's true intention at one master cycle: the ground truth the decoded
/// intention (`/hir/intention`, `/hir/change`) is scored against (`report::live_intention`).
/// Written by the lockstep simulation on the master side, once per master cycle, beside the
/// command that cycle sends; never on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct IntentionTruthRec {
    /// Master-side session time, s.
    pub t_s: f64,
    /// Monotonic time of the master cycle, ns: the stamp of the command it sent
    /// (`OperatorCommand::stamp_ns`).
    pub stamp_ns: u64,
    /// Sequence number of that command.
    pub seq: u64,
    /// The sector the operator aims at ([`crate::messages::INTENTION_NONE`] while the stick is
    /// released).
    pub sector: u32,
}

/// One line of the joystick emulator's truth side log (`joystick-emu --truth-log FILE`, JSON
/// lines, one per sample tick): the closed-loop scripted operator's true intention when it
/// produced a force sample. It stays in a file of the run folder, never on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct IntentionTruthLine {
    /// Local monotonic time of the sample, ns (`CLOCK_MONOTONIC`: on one host the master's
    /// command stamps are on the same clock).
    pub t_ns: u64,
    /// Stamp of the operator command that carried this sample, ns, when the writer knows it
    /// (the emulator does not: the master stamps its commands after reading the serial line).
    #[serde(default)]
    pub command_stamp_ns: Option<u64>,
    /// The sector the operator aims at; `null` while the stick is released.
    pub sector: Option<u32>,
}

/// A detected intention change.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct IntentionChangeRec {
    /// Session time, s.
    pub t_s: f64,
    /// Previous state.
    pub from_state: u32,
    /// New state.
    pub to_state: u32,
    /// Sector angle of the new state, rad.
    pub sector_angle_rad: f64,
    /// What the session did with the change.
    #[serde(default)]
    pub action: IntentionAction,
    /// Eq. 18's reach `dt k_f |F|` of the change's temporary goal, m (0 when none was computed).
    #[serde(default)]
    pub eq18_reach_m: f64,
    /// The smallest reach of a temporary goal at the plan's start node (braking distance plus
    /// the push margin, the push rule of `splice::intended::reachable_via`), m.
    #[serde(default)]
    pub push_reach_m: f64,
    /// True when the temporary goal lies closer than `push_reach_m`, so the push rule overrides
    /// eq. 18.
    #[serde(default)]
    pub eq18_pushed: bool,
    /// The distance from `X_prev` to the next middle goal when eq. 18's reach exceeded it and
    /// was capped there (`IntentParams::reach_to_next_middle_goal`), m; 0 when not capped.
    #[serde(default)]
    pub eq18_capped_to_m: f64,
}

/// What the session did with an intention change (`IntentionChangeRec::action`), recorded by
/// its stable snake_case name: a change is never dropped without saying why.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IntentionAction {
    /// Straight ahead (below the smallest sector angle that replans): no replan.
    #[default]
    StraightAhead,
    /// No trajectory is being tracked yet: no replan.
    NoTrajectory,
    /// No feasible temporary goal (a `temp_goal` fault says why).
    NoTempGoal,
    /// The temporary goal lies farther from the plan's start node than the final goal (no
    /// middle goals ahead): a splice through it would drive past the goal and back, so the
    /// current approach to the goal stands.
    BeyondGoal,
    /// A splice job through its temporary goal was submitted (no job was outstanding).
    Submitted,
    /// Its temporary goal moved beyond the supersede distance: a new job superseded the
    /// outstanding one.
    Superseded,
    /// Its temporary goal lies within the supersede distance of the outstanding job's: merged
    /// into that job (a retry uses the newest temporary goal).
    Merged,
    /// The committed intention returned to the straight-ahead one before the previous change
    /// within `withdraw_within_s`, while that change's splice job was outstanding: the job is
    /// withdrawn (its result is discarded).
    Withdrawn,
    /// As `Withdrawn`, but the change's splice was already adopted and the vehicle had not
    /// reached its first junction: the trajectory it replaced is restored
    /// (`AdoptionReason::TakenBack`).
    Undone,
    /// Beyond the supersede distance, but the outstanding job was already superseded the
    /// allowed number of times in a row: submitted as soon as the outstanding job finishes.
    Deferred,
}

/// A job handed to the think worker.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ThinkJobRec {
    /// Session time, s.
    pub t_s: f64,
    /// Job id.
    pub job_id: u32,
    /// Temporary goal (eq. 18), or the final goal for the initial plan.
    pub goal: Pose,
    /// Trajectory time at which the job branches off the current trajectory, s.
    pub t0_traj_s: f64,
    /// What the job is for: the reason its trajectory is adopted under.
    #[serde(default)]
    pub origin: AdoptionReason,
}

/// The outcome of a think job.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ThinkResultRec {
    /// Session time the result became available, s.
    pub t_s: f64,
    /// Job id.
    pub job_id: u32,
    /// True when a trajectory came back.
    pub ok: bool,
    /// True when the control loop adopted it.
    pub adopted: bool,
    /// Computing time of the job, ms (measured on the wall clock; informative in `--sim`).
    pub think_ms: f64,
    /// Duration of the returned trajectory, s.
    pub t_f_s: f64,
    /// Error or rejection reason when not adopted.
    pub message: String,
}

/// What produced an adopted trajectory, recorded by its stable snake_case name
/// (`TrajectoryRec::reason`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AdoptionReason {
    /// The first plan from the start to the goal.
    #[default]
    Initial,
    /// A splice through the temporary goal of an operator's intention change (eq. 18).
    OperatorSplice,
    /// A splice straight toward the goal (and the known middle goals), requested by the
    /// session itself because the trajectory was blocked and no usable intention arrived
    /// within the operator timeout.
    FallbackSplice,
    /// A fresh plan from the standing vehicle while blocked at its stop.
    Restart,
    /// The trajectory an operator splice replaced, restored because the operator took the
    /// change back (`IntentParams::withdraw_within_s`) before the vehicle reached the splice's
    /// first junction (up to there both are the same trajectory).
    TakenBack,
    /// A fresh plan from the standing vehicle to the goal after the tracker finished the
    /// trajectory with the vehicle outside the arrival tolerance (the final approach left it
    /// off the goal's pose).
    GoalCorrection,
}

impl AdoptionReason {
    /// The recorded name.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Initial => "initial",
            Self::OperatorSplice => "operator_splice",
            Self::FallbackSplice => "fallback_splice",
            Self::Restart => "restart",
            Self::TakenBack => "taken_back",
            Self::GoalCorrection => "goal_correction",
        }
    }

    /// Whether the trajectory is spliced into its predecessor (continuous at the junction).
    pub fn is_splice(self) -> bool {
        matches!(self, Self::OperatorSplice | Self::FallbackSplice)
    }

    /// Whether the trajectory is a fresh plan from the standing vehicle (it begins where the
    /// vehicle stands, not on its predecessor: no junction).
    pub fn is_from_rest(self) -> bool {
        matches!(self, Self::Initial | Self::Restart | Self::GoalCorrection)
    }
}

impl std::fmt::Display for AdoptionReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Machine-readable fault and event codes (`FaultRec::code`), recorded by their stable
/// snake_case names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultCode {
    /// A command with a non-finite field was rejected.
    #[default]
    CommandRejected,
    /// The vehicle was placed at the planner's collision-free start.
    StartMoved,
    /// A splice that failed, overran its deadline or whose junction was passed is re-requested.
    ThinkRetry,
    /// No temporary goal for an intention change.
    TempGoal,
    /// The current trajectory is blocked: the stop cap engaged.
    StopBeforeObstacle,
    /// The current trajectory is collision-free again: the stop cap released.
    TrajectoryUnblocked,
    /// The think port refused a job.
    SubmitFailed,
    /// No usable intention arrived within the operator timeout after the trajectory was
    /// blocked: the session requests the fallback splice.
    OperatorTimeout,
    /// The command link went stale (no fresh command within the timeout).
    CommandStale,
    /// The vehicle finished its trajectory outside the arrival tolerance: the session plans
    /// a correction from where it stands.
    GoalCorrection,
}

impl FaultCode {
    /// The recorded name.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::CommandRejected => "command_rejected",
            Self::StartMoved => "start_moved",
            Self::ThinkRetry => "think_retry",
            Self::TempGoal => "temp_goal",
            Self::StopBeforeObstacle => "stop_before_obstacle",
            Self::TrajectoryUnblocked => "trajectory_unblocked",
            Self::SubmitFailed => "submit_failed",
            Self::OperatorTimeout => "operator_timeout",
            Self::CommandStale => "command_stale",
            Self::GoalCorrection => "goal_correction",
        }
    }
}

impl std::fmt::Display for FaultCode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A fault raised by either process.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FaultRec {
    /// Session time, s.
    pub t_s: f64,
    /// Which part raised it.
    pub source: String,
    /// Short machine-readable code.
    pub code: FaultCode,
    /// Human-readable detail.
    pub message: String,
}

/// Periodic statistics of a hard-rate loop.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LoopStatsRec {
    /// Session time, s.
    pub t_s: f64,
    /// Cycles so far.
    pub cycles: u64,
    /// Missed periods so far.
    pub missed_periods: u64,
    /// Largest wake-up lateness in the window, us.
    pub lateness_max_us: f64,
    /// Largest work time in the window, us.
    pub work_max_us: f64,
    /// Records dropped by the recorder queue so far.
    pub dropped_records: u64,
}

/// An obstacle becoming known to the slave.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct RevealRec {
    /// Session time, s.
    pub t_s: f64,
    /// Index into [`SessionMeta::obstacles`].
    pub obstacle_index: usize,
}

/// The link statistics of the host's two-host bridge, as the master or slave read them (only
/// when a bridge runs on the host).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LinkStatsRec {
    /// Session time, s.
    pub t_s: f64,
    /// Smallest round trip in the bridge's window, ms.
    pub rtt_min_ms: f64,
    /// Median round trip, ms.
    pub rtt_p50_ms: f64,
    /// 90th-percentile round trip, ms.
    pub rtt_p90_ms: f64,
    /// Peer clock minus ours, ms.
    pub offset_ms: f64,
    /// The offset is within +- this of the truth, ms.
    pub offset_bound_ms: f64,
    /// Rate of the peer's clock relative to ours, ppm.
    pub drift_ppm: f64,
    /// Measured one-way delay of the data arriving on this host (median restamped age), ms.
    pub one_way_ms: f64,
    /// Largest restamped age in the window, ms.
    pub rx_age_max_ms: f64,
    /// Loss over the window, parts per million.
    pub loss_ppm: u32,
    /// Frames received from the peer.
    pub frames_received: u64,
    /// Frames missing from the peer's sequence.
    pub frames_lost: u64,
    /// Malformed frames from the peer.
    pub malformed: u64,
    /// Peer restarts seen.
    pub peer_restarts: u32,
    /// A frame from the peer arrived recently.
    pub peer_present: bool,
    /// The clock offset is estimated (arrivals are forwarded).
    pub estimate_valid: bool,
    /// The command timeout the slave applies from these statistics, ms (0 on the master).
    pub command_timeout_ms: f64,
}

impl LinkStatsRec {
    /// The record of `s` at session time `t_s`, with the reader's command timeout (0: none).
    pub fn new(t_s: f64, s: &LinkStats, command_timeout_ms: f64) -> Self {
        let ms = |ns: u64| ns as f64 * 1e-6;
        Self {
            t_s,
            rtt_min_ms: ms(s.rtt_min_ns),
            rtt_p50_ms: ms(s.rtt_p50_ns),
            rtt_p90_ms: ms(s.rtt_p90_ns),
            offset_ms: s.offset_ns as f64 * 1e-6,
            offset_bound_ms: ms(s.offset_bound_ns),
            drift_ppm: s.drift_ppb as f64 * 1e-3,
            one_way_ms: ms(s.rx_age_p50_ns),
            rx_age_max_ms: ms(s.rx_age_max_ns),
            loss_ppm: s.loss_ppm,
            frames_received: s.frames_received,
            frames_lost: s.frames_lost,
            malformed: s.malformed,
            peer_restarts: s.peer_restarts,
            peer_present: s.has(link_flags::PEER_PRESENT),
            estimate_valid: s.has(link_flags::ESTIMATE_VALID),
            command_timeout_ms,
        }
    }
}

/// The channel table: one row per record kind, and everything derived from it (the topic
/// constants, the [`Record`] enum, its topic / JSON encoding / decoding, and [`channels`]).
///
/// Row: `Variant(payload) => TOPIC_CONST = "topic", "schema name", sample;` where `sample` is a
/// value of the payload's record type from which the channel's JSON Schema is derived (see
/// [`schema_of`]). Rows are in channel-id order: a writer registers the channels in this order.
macro_rules! channel_table {
    ($(
        $(#[$doc:meta])*
        $variant:ident($payload:ty) => $topic_const:ident = $topic:literal, $schema_name:literal,
            $sample:expr;
    )*) => {
        $(
            #[doc = concat!("Topic of [`Record::", stringify!($variant), "`] (`", $topic, "`).")]
            pub const $topic_const: &str = $topic;
        )*

        /// Everything a loop can record. Large payloads are boxed so the queue slots stay small.
        #[derive(Debug, Clone, PartialEq)]
        pub enum Record {
            $( $(#[$doc])* $variant($payload), )*
        }

        impl Record {
            /// The topic of the record's channel.
            pub fn topic(&self) -> &'static str {
                match self {
                    $( Record::$variant(_) => $topic_const, )*
                }
            }

            /// The record's JSON payload (the channel's message encoding).
            pub fn to_json(&self) -> Result<Vec<u8>, serde_json::Error> {
                match self {
                    $( Record::$variant(m) => serde_json::to_vec(m), )*
                }
            }

            /// Decodes a JSON payload read from channel `topic`; `None` for a topic that is not
            /// one of the table's (a foreign channel in the file).
            pub fn from_json(topic: &str, data: &[u8]) -> Result<Option<Self>, serde_json::Error> {
                Ok(Some(match topic {
                    $( $topic_const => Record::$variant(serde_json::from_slice(data)?), )*
                    _ => return Ok(None),
                }))
            }
        }

        /// The channels of a recording, in channel-id order.
        pub fn channels() -> Vec<Channel> {
            vec![
                $( Channel {
                    topic: $topic_const,
                    schema_name: $schema_name,
                    schema: schema_of(&$sample),
                }, )*
            ]
        }
    };
}

channel_table! {
    /// Session description.
    Meta(Box<SessionMeta>) => TOPIC_META = "/session/meta", "teleop.SessionMeta",
        SessionMeta::schema_sample();
    /// Operator command.
    Operator(OperatorCommandRec) => TOPIC_OPERATOR = "/operator/command", "teleop.OperatorCommand",
        OperatorCommandRec::default();
    /// Vehicle state.
    Vehicle(VehicleStateRec) => TOPIC_VEHICLE = "/vehicle/state", "teleop.VehicleState",
        VehicleStateRec::default();
    /// Adopted trajectory.
    Trajectory(Box<TrajectoryRec>) => TOPIC_TRAJECTORY = "/plan/trajectory", "teleop.Trajectory",
        TrajectoryRec::default();
    /// Decoded intention.
    Intention(IntentionRec) => TOPIC_INTENTION = "/hir/intention", "teleop.Intention",
        IntentionRec::default();
    /// Intention change.
    IntentionChange(IntentionChangeRec) => TOPIC_INTENTION_CHANGE = "/hir/change",
        "teleop.IntentionChange", IntentionChangeRec::default();
    /// Think job.
    ThinkJob(ThinkJobRec) => TOPIC_THINK_JOB = "/think/job", "teleop.ThinkJob",
        ThinkJobRec::schema_sample();
    /// Think result.
    ThinkResult(Box<ThinkResultRec>) => TOPIC_THINK_RESULT = "/think/result", "teleop.ThinkResult",
        ThinkResultRec::default();
    /// Fault.
    Fault(Box<FaultRec>) => TOPIC_FAULT = "/faults", "teleop.Fault",
        FaultRec::default();
    /// Loop statistics.
    LoopStats(LoopStatsRec) => TOPIC_LOOP_STATS = "/loop/stats", "teleop.LoopStats",
        LoopStatsRec::default();
    /// Obstacle revealed.
    Reveal(RevealRec) => TOPIC_REVEAL = "/perception/reveal", "teleop.Reveal",
        RevealRec::default();
    /// Link statistics of the host's bridge (two hosts).
    LinkStats(LinkStatsRec) => TOPIC_LINK_STATS = "/link/stats", "teleop.LinkStats",
        LinkStatsRec::default();
    /// The scripted operator's true intention (lockstep), the ground truth of `/hir/intention`.
    IntentionTruth(IntentionTruthRec) => TOPIC_INTENTION_TRUTH = "/hir/intention_truth",
        "teleop.IntentionTruth", IntentionTruthRec::default();
}

/// One channel of a recording: its topic and the JSON Schema of its messages.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Channel {
    /// Topic.
    pub topic: &'static str,
    /// Schema name (`teleop.*`).
    pub schema_name: &'static str,
    /// JSON Schema (`jsonschema` encoding) of the messages.
    pub schema: String,
}

/// The JSON type name of a serialised value.
fn json_type(v: &serde_json::Value) -> &'static str {
    use serde_json::Value;
    match v {
        Value::Null => "null",
        Value::Bool(_) => "boolean",
        Value::Number(n) if n.is_f64() => "number",
        Value::Number(_) => "integer",
        Value::String(_) => "string",
        Value::Array(_) => "array",
        Value::Object(_) => "object",
    }
}

/// The JSON Schema of a record type, derived from the serde form of a `sample` value: one
/// property per serialised field with its JSON type. Deriving it (instead of listing the fields
/// by hand beside each struct) keeps the schemas complete when a field is added.
fn schema_of<T: Serialize>(sample: &T) -> String {
    let mut props = serde_json::Map::new();
    if let Ok(serde_json::Value::Object(fields)) = serde_json::to_value(sample) {
        for (name, value) in fields {
            props.insert(name, serde_json::json!({ "type": json_type(&value) }));
        }
    }
    serde_json::json!({ "type": "object", "properties": props }).to_string()
}

impl SessionMeta {
    /// The value the channel schema is derived from (`t0_s` set, so it is typed `number`).
    fn schema_sample() -> Self {
        let pose = Pose {
            x: 0.0,
            y: 0.0,
            theta: 0.0,
        };
        SessionMeta {
            writer: String::new(),
            case_id: 0,
            seed: 0,
            delay_fwd_ms: 0.0,
            delay_back_ms: 0.0,
            rate_hz: 0.0,
            vehicle: VehicleParams::default(),
            bounds: Bounds {
                x_min: 0.0,
                x_max: 0.0,
                y_min: 0.0,
                y_max: 0.0,
            },
            start: pose,
            goal: pose,
            middle_goals: Vec::new(),
            obstacles: Vec::new(),
            revealed_at_t0: Vec::new(),
            t0_s: Some(0.0),
        }
    }
}

impl ThinkJobRec {
    /// The value the channel schema is derived from (`Pose` has no default).
    fn schema_sample() -> Self {
        ThinkJobRec {
            t_s: 0.0,
            job_id: 0,
            goal: Pose {
                x: 0.0,
                y: 0.0,
                theta: 0.0,
            },
            t0_traj_s: 0.0,
            origin: AdoptionReason::Initial,
        }
    }
}

/// Where a loop writes its records.
pub trait RecordSink {
    /// Takes one record at log time `t_ns`.
    fn record(&mut self, t_ns: u64, record: Record);
}

impl RecordSink for Vec<(u64, Record)> {
    fn record(&mut self, t_ns: u64, record: Record) {
        self.push((t_ns, record));
    }
}

/// A sink that drops everything.
pub struct NullSink;

impl RecordSink for NullSink {
    fn record(&mut self, _t_ns: u64, _record: Record) {}
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_and_reasons_are_recorded_by_their_stable_names() {
        use FaultCode::*;
        for c in [
            CommandRejected,
            StartMoved,
            ThinkRetry,
            TempGoal,
            StopBeforeObstacle,
            TrajectoryUnblocked,
            SubmitFailed,
            OperatorTimeout,
            CommandStale,
            GoalCorrection,
        ] {
            let json = serde_json::to_string(&c).unwrap();
            assert_eq!(json, format!("\"{}\"", c.as_str()));
            assert_eq!(serde_json::from_str::<FaultCode>(&json).unwrap(), c);
        }
        for r in [
            AdoptionReason::Initial,
            AdoptionReason::OperatorSplice,
            AdoptionReason::FallbackSplice,
            AdoptionReason::Restart,
            AdoptionReason::TakenBack,
            AdoptionReason::GoalCorrection,
        ] {
            let json = serde_json::to_string(&r).unwrap();
            assert_eq!(json, format!("\"{}\"", r.as_str()));
            assert_eq!(serde_json::from_str::<AdoptionReason>(&json).unwrap(), r);
        }
        // The names the reports and older recordings use.
        assert_eq!(StopBeforeObstacle.as_str(), "stop_before_obstacle");
        assert_eq!(AdoptionReason::Restart.as_str(), "restart");
        // Plans from rest have no junction with their predecessor; splices do.
        for r in [
            AdoptionReason::Initial,
            AdoptionReason::Restart,
            AdoptionReason::GoalCorrection,
        ] {
            assert!(r.is_from_rest() && !r.is_splice(), "{r}");
        }
        for r in [
            AdoptionReason::OperatorSplice,
            AdoptionReason::FallbackSplice,
        ] {
            assert!(!r.is_from_rest() && r.is_splice(), "{r}");
        }
        assert!(!AdoptionReason::TakenBack.is_from_rest());
    }

    #[test]
    fn schemas_list_every_serialised_field_with_its_type() {
        let table = channels();
        assert_eq!(table.len(), 13, "one channel per record kind");
        let schema = |topic: &str| -> serde_json::Value {
            let c = table.iter().find(|c| c.topic == topic).expect(topic);
            serde_json::from_str(&c.schema).expect("valid JSON")
        };
        let vehicle = schema(TOPIC_VEHICLE);
        let props = vehicle["properties"].as_object().expect("properties");
        assert_eq!(props.len(), 14, "{props:?}");
        assert_eq!(props["x_m"]["type"], "number");
        assert_eq!(props["traj_version"]["type"], "integer");
        // fields the hand-written lists had missed
        let traj = schema(TOPIC_TRAJECTORY);
        assert_eq!(traj["properties"]["tau_at_adoption_s"]["type"], "number");
        assert_eq!(traj["properties"]["samples"]["type"], "array");
        let job = schema(TOPIC_THINK_JOB);
        assert_eq!(job["properties"]["goal"]["type"], "object");
        let meta = schema(TOPIC_META);
        assert_eq!(meta["properties"]["writer"]["type"], "string");
        assert_eq!(meta["properties"]["t0_s"]["type"], "number");
        assert_eq!(
            schema(TOPIC_THINK_RESULT)["properties"]["adopted"]["type"],
            "boolean"
        );
        let truth = schema(TOPIC_INTENTION_TRUTH);
        assert_eq!(truth["properties"]["sector"]["type"], "integer");
        assert_eq!(truth["properties"]["stamp_ns"]["type"], "integer");
    }

    #[test]
    fn vehicle_state_records_keep_their_flat_json_layout() {
        let r = Record::Vehicle(VehicleStateRec {
            t_s: 0.02,
            state: FullState {
                x_m: 1.5,
                v_mps: 0.25,
                ..Default::default()
            },
            traj_version: 2,
            ..Default::default()
        });
        let json = String::from_utf8(r.to_json().unwrap()).unwrap();
        assert_eq!(
            json,
            r#"{"t_s":0.02,"x_m":1.5,"y_m":0.0,"theta_rad":0.0,"v_mps":0.25,"phi_rad":0.0,"a_mps2":0.0,"omega_radps":0.0,"v_ref_mps":0.0,"cross_track_m":0.0,"tracking_error_m":0.0,"heading_error_rad":0.0,"tau_s":0.0,"traj_version":2}"#
        );
        assert_eq!(
            Record::from_json(TOPIC_VEHICLE, json.as_bytes()).unwrap(),
            Some(r)
        );
    }
}
