//! The per-cycle cores compose without IPC: MasterCore -> DelayLine -> SlaveCore -> DelayLine ->
//! MasterCore on a simulated clock (the shape of the lockstep `--sim` mode). Same seed, same
//! result bit for bit; the delay line's delay shows up in the loop as expected.

use master_core::force_source::{status, ForceReading};
use master_core::step::MasterCore;
use session::control_loop::SlaveCore;
use shared::clock::{Clock, SimClock};
use shared::config::Config;
use shared::delay_line::{DelayLine, DelayProfile, JitterKind};
use shared::messages::{OperatorCommand, VehicleState};
use shared::scenario::Pose;

struct Run {
    states: Vec<VehicleState>,
    cues: Vec<(f64, f64)>,
    first_move_ns: Option<u64>,
}

fn simulate(seed: u64, delay_ms: f64, loss: f64, steps: u64) -> Run {
    let mut cfg = Config::default();
    let profile = DelayProfile {
        delay_ms,
        jitter_ms: 5.0,
        jitter: JitterKind::Normal,
        loss,
        allow_reorder: false,
    };
    cfg.delay.master_to_slave = profile;
    cfg.delay.slave_to_master = profile;
    let clock = SimClock::new(1_000_000_000);
    let period = cfg.rates.master_period_ns();
    let mut master = MasterCore::new(&cfg);
    let mut slave = SlaveCore::new(
        &cfg,
        Pose {
            x: 0.0,
            y: 0.0,
            theta: 0.0,
        },
    );
    let mut to_slave: DelayLine<OperatorCommand> = DelayLine::new(profile, 64, seed).unwrap();
    let mut to_master: DelayLine<VehicleState> = DelayLine::new(profile, 64, seed ^ 1).unwrap();
    let start = clock.now_ns();
    let mut run = Run {
        states: Vec::new(),
        cues: Vec::new(),
        first_move_ns: None,
    };
    for _ in 0..steps {
        let now = clock.now_ns();
        let mut newest_state = None;
        while let Some(r) = to_master.pop_due(now) {
            newest_state = Some(r.item);
        }
        let force = ForceReading {
            f1_n: 10.0,
            f2_n: 2.0,
            stamp_ns: now,
            status: status::OK,
        };
        let (cmd, cue) = master.step(now, force, newest_state.as_ref());
        to_slave.push(cmd, cmd.stamp_ns);
        let mut newest_cmd = None;
        while let Some(r) = to_slave.pop_due(now) {
            newest_cmd = Some(r.item);
        }
        let st = slave.step(now, newest_cmd.as_ref());
        if st.state.v_mps > 0.0 && run.first_move_ns.is_none() {
            run.first_move_ns = Some(now - start);
        }
        to_master.push(st, st.stamp_ns);
        run.states.push(st);
        run.cues.push((cue.p1, cue.p2));
        clock.advance_ns(period);
    }
    run
}

#[test]
fn same_seed_same_run_bit_for_bit() {
    let a = simulate(11, 100.0, 0.1, 500);
    let b = simulate(11, 100.0, 0.1, 500);
    assert_eq!(a.states, b.states);
    assert_eq!(a.cues, b.cues);
    let c = simulate(12, 100.0, 0.1, 500);
    assert_ne!(
        a.states, c.states,
        "a different seed draws different delays and losses"
    );
}

#[test]
fn the_injected_delay_delays_the_vehicle_and_the_cue() {
    let fast = simulate(3, 0.0, 0.0, 300);
    let slow = simulate(3, 200.0, 0.0, 300);
    let (f, s) = (fast.first_move_ns.unwrap(), slow.first_move_ns.unwrap());
    // 200 ms +- 15 ms (3 sigma of the 5 ms normal jitter), quantised to the 20 ms step.
    let lag_ms = (s - f) as f64 / 1e6;
    assert!(
        (180.0..=240.0).contains(&lag_ms),
        "vehicle starts {lag_ms} ms later"
    );
    // 10 N forward at k_F1 = v_max / full scale = 3 m/s / 20 N = 0.15 (m/s)/N is a 1.5 m/s
    // reference, which the vehicle reaches; the cue follows the vehicle speed at
    // k_P1 = 1 / v_max = 1/3 per m/s: 1.5 / 3 = 0.5 at steady state.
    let (p1, _) = *slow.cues.last().unwrap();
    assert!((p1 - 0.5).abs() < 1e-6, "cue {p1}");
    let last = slow.states.last().unwrap();
    assert!((last.state.v_mps - 1.5).abs() < 1e-9 && last.state.phi_rad > 0.0);
}

// ---- The wired session's stop before an obstacle that blocks its trajectory. ----

mod blocked {
    use std::path::{Path, PathBuf};

    use hir::GaussianHmm;
    use lockstep::{run_with_think, SimOptions, SimOutcome};
    use planner::geometry::ObstacleField;
    use session::setup::{setup_case, SetupOptions};
    use session::think_port::{SessionPlanner, SimThink, ThinkDone, ThinkPort};
    use shared::record::{FaultCode, Record, VehicleStateRec};
    use splice::think::{Job, SubmitError, ThinkError};
    use splice::SpliceError;

    /// A straight drive from x = -18 to x = 14; a wall across it (x in [0, 1], |y| <= 4) is
    /// revealed at t0 = 2 s, after the vehicle has started on the straight original.
    const SCENE: &str = r#"
[bounds]
x_min = -25.0
x_max = 25.0
y_min = -25.0
y_max = 25.0

[[case]]
id = 1
start = { x = -18.0, y = 0.0, theta = 0.0 }
goal = { x = 14.0, y = 0.0, theta = 0.0 }
t0_s = 2.0
obstacles = [
  { x = [0.0, 1.0, 1.0, 0.0], y = [-4.0, -4.0, 4.0, 4.0] },
  { x = [-5.0, -4.0, -4.0, -5.0], y = [15.0, 15.0, 16.0, 16.0] },
]
"#;

    /// The scene in a file of its own per test (tests run in parallel).
    fn scene_file(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("hsc_blocked_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(format!("{name}.toml"));
        std::fs::write(&p, SCENE).unwrap();
        p
    }

    fn model() -> GaussianHmm {
        let ws = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        GaussianHmm::load(ws.join("models/hir_default.toml")).expect("shipped HMM model")
    }

    /// The simulated think with injected failures: the initial plan always goes through;
    /// splices and fresh plans from rest fail unless allowed.
    struct Faulty {
        inner: SimThink<SessionPlanner>,
        allow_splices: bool,
        allow_restarts: bool,
        latest: u64,
        failed: Option<(u64, u64)>,
        submitted: Vec<(u64, bool)>,
    }

    impl ThinkPort for Faulty {
        fn submit(&mut self, now_ns: u64, job: Job) -> Result<(), SubmitError> {
            self.latest = job.version;
            let splice = job.current.samples.len() > 1;
            self.submitted.push((job.version, splice));
            let allowed = job.version == 1
                || (splice && self.allow_splices)
                || (!splice && self.allow_restarts);
            if allowed {
                self.inner.submit(now_ns, job)
            } else {
                self.failed = Some((now_ns + 500_000_000, job.version));
                Ok(())
            }
        }

        fn poll(&mut self, now_ns: u64) -> Option<ThinkDone> {
            if let Some((due, version)) = self.failed.filter(|(due, _)| *due <= now_ns) {
                let _ = due;
                self.failed = None;
                return Some(ThinkDone {
                    version,
                    think_ms: 500.0,
                    // An injected failure: every candidate rejected.
                    result: Err(ThinkError::Splice {
                        version,
                        source: SpliceError::AllCandidatesRejected {
                            total: 0,
                            colliding: 0,
                            failed: 0,
                        },
                    }),
                });
            }
            self.inner.poll(now_ns)
        }

        fn latest_version(&self) -> u64 {
            self.latest
        }
    }

    fn run(allow_splices: bool, allow_restarts: bool, max_s: f64) -> (SimOutcome, Faulty) {
        let setup = setup_case(&SetupOptions {
            reveal: Some(0),
            ..SetupOptions {
                scenario: Some(scene_file(&format!(
                    "wall_{allow_splices}_{allow_restarts}"
                ))),
                ..SetupOptions::paper(1)
            }
        })
        .expect("wall scene");
        let mut think = Faulty {
            inner: SimThink::new(
                SessionPlanner::with_planning(setup.config.vehicle, &setup.config.planning),
                0.5,
            ),
            allow_splices,
            allow_restarts,
            latest: 0,
            failed: None,
            submitted: Vec::new(),
        };
        let out = run_with_think(
            &setup,
            &model(),
            &mut think,
            &SimOptions {
                max_duration_s: max_s,
                ..SimOptions::default()
            },
        )
        .expect("lockstep run");
        (out, think)
    }

    fn states(out: &SimOutcome) -> Vec<VehicleStateRec> {
        out.records
            .iter()
            .filter_map(|(_, r)| match r {
                Record::Vehicle(v) => Some(*v),
                _ => None,
            })
            .collect()
    }

    fn fault_codes(out: &SimOutcome) -> Vec<FaultCode> {
        out.records
            .iter()
            .filter_map(|(_, r)| match r {
                Record::Fault(f) => Some(f.code),
                _ => None,
            })
            .collect()
    }

    /// Smallest footprint clearance to the wall over the driven states, m.
    fn wall_clearance(xs: &[VehicleStateRec]) -> f64 {
        let wall = shared::scenario::Obstacle {
            vertices: vec![[0.0, -4.0], [1.0, -4.0], [1.0, 4.0], [0.0, 4.0]],
        };
        let field = ObstacleField::new(&[wall]).unwrap();
        let veh = shared::vehicle::VehicleParams::default();
        xs.iter()
            .map(|s| {
                field
                    .footprint_clearance_m(&veh, s.state.x_m, s.state.y_m, s.state.theta_rad)
                    .0
            })
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn a_blocked_trajectory_with_every_think_failing_stops_short_and_stays() {
        let (out, think) = run(false, false, 20.0);
        let xs = states(&out);
        let codes = fault_codes(&out);
        assert!(
            codes.contains(&FaultCode::StopBeforeObstacle),
            "no stop event: {codes:?}"
        );
        let clear = wall_clearance(&xs);
        assert!(
            clear > 0.05,
            "the vehicle reached the wall: clearance {clear} m"
        );
        let last = xs.last().unwrap();
        assert!(last.state.v_mps.abs() < 0.02, "not at rest: {last:?}");
        assert!(out.stats.blocked_events >= 1 && out.stats.blocked_cycles > 0);
        assert_eq!(out.stats.restarts, 0);
        // It kept asking for a way out while blocked (every 0.5 s, both kinds).
        let retries = think.submitted.iter().filter(|(v, _)| *v > 1).count();
        assert!(
            retries >= 10,
            "only {retries} re-requests: {:?}",
            think.submitted
        );
        assert!(think.submitted.iter().any(|(_, splice)| *splice));
        assert!(think.submitted.iter().any(|(v, splice)| *v > 1 && !*splice));
        // Before the reveal the vehicle was driving at the operator's reference (capped by the
        // plan and the limits): the cap only binds once blocked.
        let vmax = xs.iter().map(|s| s.state.v_mps).fold(0.0, f64::max);
        assert!(vmax > 2.0, "never got going: {vmax}");
        for s in &xs {
            assert!(
                s.state.v_mps <= s.v_ref_mps.max(0.0) + 0.35 && s.state.v_mps <= 3.0 + 1e-9,
                "{s:?}"
            );
        }
    }

    #[test]
    fn a_blocked_vehicle_resumes_after_a_fresh_plan_and_reaches_the_goal() {
        let (out, _) = run(false, true, 60.0);
        let xs = states(&out);
        let codes = fault_codes(&out);
        assert!(codes.contains(&FaultCode::StopBeforeObstacle), "{codes:?}");
        assert!(codes.contains(&FaultCode::TrajectoryUnblocked), "{codes:?}");
        assert!(out.stats.restarts >= 1, "{:?}", out.stats);
        let clear = wall_clearance(&xs);
        assert!(clear > 0.05, "clearance {clear} m");
        let last = xs.last().unwrap();
        assert!(
            (last.state.x_m - 14.0).hypot(last.state.y_m) < 0.5 && last.state.v_mps.abs() < 0.02,
            "goal not reached: {last:?}"
        );
    }

    #[test]
    fn with_a_working_think_the_blocked_vehicle_splices_around_without_stopping_for_ever() {
        let (out, _) = run(true, true, 60.0);
        let xs = states(&out);
        assert!(out.stats.blocked_events >= 1);
        assert!(out.stats.adoptions >= 2, "{:?}", out.stats);
        assert!(wall_clearance(&xs) > 0.05);
        let last = xs.last().unwrap();
        assert!(
            (last.state.x_m - 14.0).hypot(last.state.y_m) < 0.5,
            "goal not reached: {last:?}"
        );
    }
}

mod released_stick {
    //! A released stick means no intention: the scripted operator's released-stick noise (sensor
    //! noise, a resting hand, brushes that cross the deadband) for 60 s gives at most one false
    //! intention change per minute and no splice.

    use std::path::Path;

    use hir::GaussianHmm;
    use lockstep::SimOptions;
    use operator_model::operator::OperatorParams;
    use session::setup::{setup_case, SetupOptions};
    use session::think_port::SessionPlanner;
    use shared::force_scale::DEADBAND_N;
    use shared::record::{AdoptionReason, Record};

    #[test]
    fn sixty_seconds_released_give_no_splice_and_at_most_one_false_change() {
        let ws = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let model = GaussianHmm::load(ws.join("models/hir_default.toml")).expect("shipped model");
        // Case 1: nothing is revealed, so any replacement trajectory would come from a
        // (false) intention, not from the blocked-trajectory fallback.
        let setup = setup_case(&SetupOptions::paper(1)).expect("case 1");
        let out = lockstep::run(
            &setup,
            &model,
            SessionPlanner::new(setup.config.vehicle),
            &SimOptions {
                max_duration_s: 60.0,
                operator: OperatorParams {
                    start_delay_s: 1e9,
                    ..OperatorParams::default()
                },
                ..SimOptions::default()
            },
        )
        .expect("lockstep run");
        let forces: Vec<f64> = out
            .records
            .iter()
            .filter_map(|(_, r)| match r {
                Record::Operator(c) => Some(c.f1_n.hypot(c.f2_n)),
                _ => None,
            })
            .collect();
        let above = forces.iter().filter(|&&f| f >= DEADBAND_N).count();
        assert!(forces.len() > 2500, "{} commands", forces.len());
        assert!(above > 0, "the noise crosses the deadband sometimes");
        let changes = out
            .records
            .iter()
            .filter(|(_, r)| matches!(r, Record::IntentionChange(_)))
            .count();
        assert!(out.duration_s >= 59.0, "ran {} s", out.duration_s);
        assert!(changes <= 1, "{changes} intention changes in 60 s");
        let splices = out
            .records
            .iter()
            .filter(
                |(_, r)| matches!(r, Record::Trajectory(t) if t.reason != AdoptionReason::Initial),
            )
            .count();
        assert_eq!(splices, 0);
    }
}
