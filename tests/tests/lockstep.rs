//! The per-cycle cores compose without IPC: MasterCore -> DelayLine -> SlaveCore -> DelayLine ->
//! MasterCore on a simulated clock (the shape of the lockstep `--sim` mode). Same seed, same
//! result bit for bit; the delay line's delay shows up in the loop as expected.

use master::core::MasterCore;
use master::force_source::{status, ForceReading};
use shared::clock::{Clock, SimClock};
use shared::config::Config;
use shared::delay_line::{DelayLine, DelayProfile, JitterKind};
use shared::messages::{OperatorCommand, VehicleState};
use shared::scenario::Pose;
use slave::control_loop::SlaveCore;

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
        if st.v_mps > 0.0 && run.first_move_ns.is_none() {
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
    // The cue follows the vehicle speed: 1 m/s at k_P = 1/3 -> 1/3 at steady state.
    let (p1, _) = *slow.cues.last().unwrap();
    assert!((p1 - 1.0 / 3.0).abs() < 1e-6, "cue {p1}");
    let last = slow.states.last().unwrap();
    assert!((last.v_mps - 1.0).abs() < 1e-9 && last.phi_rad > 0.0);
}
