//! Setting up one of the paper's cases for a session (lockstep or deployed): the run
//! configuration, the slave's [`SessionParams`] and the recording's [`SessionMeta`]. (What the
//! scripted operator of the lockstep simulation sees of the case is the `lockstep` crate's.)
//!
//! Case 2 reveals [`splice::cases::CASE2_REVEAL_OBSTACLE`] at t0 (the obstacle the
//! original trajectory, planned without it, crosses); other cases reveal nothing.

use std::path::PathBuf;

use shared::config::Config;
use shared::delay_line::DelayProfile;
use shared::record::SessionMeta;
use shared::scenario::{Case, Scenario, ScenarioError};
use splice::candidates::SamplingRule;
use splice::intended::IntendedStart;
use splice::SamplingSettings;
use tracking::TrackerGains;

use crate::params::{
    ArrivalPolicy, BlockedPolicy, IntentParams, PlantMismatch, SessionParams, ThinkPolicy,
};

/// What to set up.
#[derive(Debug, Clone, PartialEq)]
pub struct SetupOptions {
    /// Scenario file; `None`: the built-in paper scenarios
    /// (`shared::scenario::PAPER_SCENARIO_TOML`).
    pub scenario: Option<PathBuf>,
    /// Case id.
    pub case_id: u32,
    /// Seed of every random source.
    pub seed: u64,
    /// One-way delay master -> slave, ms.
    pub delay_fwd_ms: f64,
    /// One-way delay slave -> master, ms.
    pub delay_back_ms: f64,
    /// Obstacle revealed at t0 (default: case 2's, none otherwise).
    pub reveal: Option<usize>,
    /// Who writes the recording (`sim`, `slave`).
    pub writer: String,
}

impl SetupOptions {
    /// The paper's scenarios (built in), case `case_id`, 100 ms each way, seed 1.
    pub fn paper(case_id: u32) -> Self {
        Self {
            scenario: None,
            case_id,
            seed: 1,
            delay_fwd_ms: 100.0,
            delay_back_ms: 100.0,
            reveal: None,
            writer: "sim".into(),
        }
    }
}

/// Why a case could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// The scenario file is unusable or has no such case.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// An option is out of range.
    #[error("setup: {field} = {value}: {message}")]
    Invalid {
        /// Option name.
        field: &'static str,
        /// Offered value.
        value: String,
        /// What is wrong.
        message: String,
    },
}

/// Everything a session of one case needs.
#[derive(Debug, Clone)]
pub struct CaseSetup {
    /// How far the start was moved out of collision, m.
    pub start_moved_m: f64,
    /// Seed.
    pub seed: u64,
    /// The case.
    pub case: Case,
    /// Run configuration (vehicle, gains, rates, delays, timeouts).
    pub config: Config,
    /// The slave session's parameters.
    pub session: SessionParams,
    /// Recording metadata.
    pub meta: SessionMeta,
}

/// Builds the setup of a case.
pub fn setup_case(o: &SetupOptions) -> Result<CaseSetup, SetupError> {
    for (field, v) in [
        ("delay_fwd_ms", o.delay_fwd_ms),
        ("delay_back_ms", o.delay_back_ms),
    ] {
        if !(v.is_finite() && (0.0..=1000.0).contains(&v)) {
            return Err(SetupError::Invalid {
                field,
                value: v.to_string(),
                message: "must be a finite delay in [0, 1000] ms".into(),
            });
        }
    }
    let scenario = Scenario::load_or_paper(o.scenario.as_deref())?;
    let case = scenario.case(o.case_id)?.clone();
    let reveal: Vec<usize> = match (o.reveal, case.id) {
        (Some(k), _) => vec![k],
        (None, 2) => vec![splice::cases::CASE2_REVEAL_OBSTACLE],
        _ => vec![],
    };
    if let Some(&k) = reveal.iter().find(|&&k| k >= case.obstacles.len()) {
        return Err(SetupError::Invalid {
            field: "reveal",
            value: k.to_string(),
            message: format!("case {} has {} obstacles", case.id, case.obstacles.len()),
        });
    }
    if !reveal.is_empty() && case.t0_s.is_none() {
        return Err(SetupError::Invalid {
            field: "reveal",
            value: format!("{reveal:?}"),
            message: format!("case {} has no t0_s to reveal at", case.id),
        });
    }
    let mut config = Config {
        seed: o.seed,
        vehicle: scenario.vehicle,
        ..Config::default()
    };
    config.delay.master_to_slave = constant_delay(o.delay_fwd_ms);
    config.delay.slave_to_master = constant_delay(o.delay_back_ms);
    // The vehicle cannot stand inside an obstacle (revealed later or not): a colliding start
    // (case 2, see scenarios/paper.toml) is moved to the nearest free pose, as the planner would.
    let field = planner::geometry::ObstacleField::new(&case.obstacles).map_err(|e| {
        SetupError::Invalid {
            field: "obstacles",
            value: format!("case {}", case.id),
            message: e.to_string(),
        }
    })?;
    let (moved, start_moved_m) = planner::plan::nearest_free(
        &scenario.vehicle,
        &field,
        &scenario.bounds,
        [case.start.x, case.start.y, case.start.theta],
        3.0,
    )
    .ok_or_else(|| SetupError::Invalid {
        field: "start",
        value: format!("{:?}", case.start),
        message: "no collision-free pose within 3 m".into(),
    })?;
    let start = shared::scenario::Pose {
        x: moved[0],
        y: moved[1],
        theta: moved[2],
    };
    let session = SessionParams {
        vehicle: scenario.vehicle,
        bounds: scenario.bounds,
        start,
        goal: case.goal,
        middle_goals: case.middle_goals.clone(),
        obstacles: case.obstacles.clone(),
        revealed_at_t0: reveal.clone(),
        t0_s: case.t0_s,
        dt_s: 1.0 / config.rates.slave_hz,
        command_timeout_ns: config.command_timeout_ns(),
        tracker: TrackerGains::default(),
        intent: {
            let d = IntentParams::for_delays(o.delay_fwd_ms, o.delay_back_ms);
            IntentParams {
                intent_gain_mps_per_n: config.gains.k_f_temp_goal_mps_per_n.unwrap_or_else(|| {
                    IntentParams::default_k_f(
                        config.gains.k_f1_mps_per_n,
                        &scenario.vehicle,
                        d.min_intent_dt_s,
                    )
                }),
                adaptation: config.intention.adapt.then(hir::AdaptOptions::default),
                ..d
            }
        },
        sampling: SamplingSettings {
            t_think_s: 1.0,
            // The live session samples fixed windows: in the lockstep cases 1-3 (seeds 1-5, 0/100/
            // 300 ms) both rules reach the goal in every run, and fixed windows arrive earlier
            // (case 2: 22.0 s vs 22.8 s mean, case 3: 24.3 s vs 31.0 s) with a cheaper think
            // (docs/splice/README.md); the paper's reading is the offline sweep's default.
            rule: SamplingRule::FixedWindows,
            // The intended plan starts where the vehicle is when the think's budget ends, and is
            // the splice (no connector): in the think-job corpus it cuts the think 4-8x and
            // solves the splices whose connectors all failed (docs/splice/README.md).
            intended_start: IntendedStart::Stitched,
            ..SamplingSettings::default()
        },
        think: ThinkPolicy::default(),
        blocked: BlockedPolicy::default(),
        stop: tracking::StopSettings::default(),
        arrival: ArrivalPolicy::from_config(&config.arrival),
        plant: PlantMismatch::default(),
    };
    let meta = SessionMeta {
        writer: o.writer.clone(),
        case_id: case.id,
        seed: o.seed,
        delay_fwd_ms: o.delay_fwd_ms,
        delay_back_ms: o.delay_back_ms,
        rate_hz: config.rates.slave_hz,
        vehicle: scenario.vehicle,
        bounds: scenario.bounds,
        start: case.start,
        goal: case.goal,
        middle_goals: case.middle_goals.clone(),
        obstacles: case.obstacles.iter().map(|o| o.vertices.clone()).collect(),
        revealed_at_t0: reveal,
        t0_s: case.t0_s,
    };
    Ok(CaseSetup {
        start_moved_m,
        seed: o.seed,
        case,
        config,
        session,
        meta,
    })
}

/// A constant-delay profile of `ms` milliseconds.
pub fn constant_delay(ms: f64) -> DelayProfile {
    DelayProfile {
        delay_ms: ms,
        ..DelayProfile::default()
    }
}
