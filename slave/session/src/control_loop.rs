//! The slave's per-cycle logic as a pure step function over plain data (no IPC, threads or
//! clocks): newest operator command -> control -> limited RK4 vehicle step -> [`VehicleState`].
//!
//! Until the planner is wired in, axis 1's speed reference drives the speed and axis 2's
//! steering reference the steering angle ([`vehicle_model::vehicle_sim::direct_drive`]). When the newest
//! command is older than the timeout, the vehicle brakes to a stop at a_max and recovers as soon
//! as a fresh command arrives. The binary's loop and the lockstep simulation both drive
//! [`SlaveCore::step`].

use shared::angle::wrap_to_pi;
use shared::config::Config;
use shared::messages::{
    planner_status, vehicle_fault, OperatorCommand, VehicleState, INTENTION_NONE,
};
use shared::scenario::Pose;
use shared::vehicle::VehicleParams;
use vehicle_model::bicycle::BicycleState;
use vehicle_model::vehicle_sim::{brake, direct_drive, step};

/// Counters of a [`SlaveCore`].
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct SlaveCoreStats {
    /// Steps run.
    pub cycles: u64,
    /// Commands handed to the core.
    pub commands: u64,
    /// Commands ignored because a field was not finite.
    pub rejected_commands: u64,
    /// Times the link went stale after commands had arrived (each starts a brake to stop).
    pub stops_for_stale_link: u64,
    /// Steps spent braking or holding for lack of a fresh command.
    pub stale_cycles: u64,
    /// Path length driven, m.
    pub distance_m: f64,
}

/// The slave's cycle logic.
#[derive(Debug, Clone)]
pub struct SlaveCore {
    params: VehicleParams,
    dt_s: f64,
    command_timeout_ns: u64,
    state: BicycleState,
    last_command: Option<OperatorCommand>,
    stale: bool,
    seq: u64,
    stats: SlaveCoreStats,
}

impl SlaveCore {
    /// A core for `config` with the vehicle at `start`, at rest.
    pub fn new(config: &Config, start: Pose) -> Self {
        Self::with(
            config.vehicle,
            1.0 / config.rates.slave_hz,
            config.command_timeout_ns(),
            start,
        )
    }

    /// A core with explicit parameters.
    pub fn with(params: VehicleParams, dt_s: f64, command_timeout_ns: u64, start: Pose) -> Self {
        Self {
            params,
            dt_s,
            command_timeout_ns,
            state: BicycleState {
                x_m: start.x,
                y_m: start.y,
                theta_rad: wrap_to_pi(start.theta),
                v_mps: 0.0,
                phi_rad: 0.0,
            },
            last_command: None,
            stale: false,
            seq: 0,
            stats: SlaveCoreStats::default(),
        }
    }

    /// Commands older than `ns` are stale from the next step on (the two-host policy).
    pub fn set_command_timeout_ns(&mut self, ns: u64) {
        self.command_timeout_ns = ns;
    }

    /// One step at `now_ns`; `newest_command` is the command delivered since the last step.
    pub fn step(&mut self, now_ns: u64, newest_command: Option<&OperatorCommand>) -> VehicleState {
        let mut faults = 0;
        if let Some(c) = newest_command {
            self.stats.commands += 1;
            if !c.is_finite() {
                self.stats.rejected_commands += 1;
                faults |= vehicle_fault::COMMAND_REJECTED;
            } else if self.last_command.is_none_or(|l| c.stamp_ns >= l.stamp_ns) {
                self.last_command = Some(*c);
            }
        }
        let fresh = self
            .last_command
            .filter(|c| now_ns.saturating_sub(c.stamp_ns) <= self.command_timeout_ns);
        let demand = match (fresh, self.last_command) {
            (Some(c), _) => {
                self.stale = false;
                direct_drive(
                    &self.state,
                    c.speed_ref_mps,
                    c.steer_ref_rad,
                    &self.params,
                    self.dt_s,
                )
            }
            (None, last) => {
                faults |= if last.is_some() {
                    vehicle_fault::COMMAND_STALE
                } else {
                    vehicle_fault::NO_COMMAND_YET
                };
                if last.is_some() && !self.stale {
                    self.stats.stops_for_stale_link += 1;
                }
                self.stale = last.is_some();
                self.stats.stale_cycles += 1;
                brake(&self.state, &self.params, self.dt_s)
            }
        };
        let (next, u) = step(&self.state, demand, &self.params, self.dt_s);
        self.stats.distance_m += (next.x_m - self.state.x_m).hypot(next.y_m - self.state.y_m);
        self.state = next;
        self.stats.cycles += 1;
        let out = VehicleState {
            seq: self.seq,
            stamp_ns: now_ns,
            applied_command_seq: fresh.map(|c| c.seq).unwrap_or(u64::MAX),
            state: next.with_control(&u),
            intention_state: INTENTION_NONE,
            planner_status: planner_status::DIRECT_DRIVE,
            fault_flags: faults,
            reserved: 0,
        };
        self.seq += 1;
        out
    }

    /// The vehicle state.
    pub fn state(&self) -> &BicycleState {
        &self.state
    }

    /// True while braking for a stale link.
    pub fn is_stale(&self) -> bool {
        self.stale
    }

    /// Counters.
    pub fn stats(&self) -> SlaveCoreStats {
        self.stats
    }

    /// The step length, s.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;
    const DT_NS: u64 = 20 * MS;

    fn core() -> SlaveCore {
        SlaveCore::with(
            VehicleParams::default(),
            0.02,
            250 * MS,
            Pose {
                x: 1.0,
                y: 2.0,
                theta: 0.0,
            },
        )
    }

    fn cmd(seq: u64, stamp_ns: u64, v: f64, phi: f64) -> OperatorCommand {
        OperatorCommand {
            seq,
            stamp_ns,
            speed_ref_mps: v,
            steer_ref_rad: phi,
            ..OperatorCommand::default()
        }
    }

    #[test]
    fn holds_still_without_commands() {
        let mut c = core();
        let s = c.step(0, None);
        assert_eq!((s.state.x_m, s.state.y_m, s.state.v_mps), (1.0, 2.0, 0.0));
        assert_ne!(s.fault_flags & vehicle_fault::NO_COMMAND_YET, 0);
        assert_eq!(c.stats().stops_for_stale_link, 0);
    }

    #[test]
    fn drives_from_the_speed_reference_and_publishes_sequence() {
        let mut c = core();
        let mut last = VehicleState::default();
        for i in 0..100u64 {
            let now = i * DT_NS;
            last = c.step(now, Some(&cmd(i, now, 2.0, 0.0)));
            assert_eq!(last.seq, i);
            assert_eq!(last.applied_command_seq, i);
        }
        assert!((last.state.v_mps - 2.0).abs() < 1e-9);
        assert!(last.state.x_m > 1.0 + 2.0);
        assert!((c.stats().distance_m - (last.state.x_m - 1.0)).abs() < 1e-9);
        assert_eq!(last.fault_flags, 0);
    }

    #[test]
    fn stale_commands_brake_to_stop_and_fresh_ones_resume() {
        let mut c = core();
        let mut now = 0;
        for i in 0..100u64 {
            now = i * DT_NS;
            c.step(now, Some(&cmd(i, now, 3.0, 0.0)));
        }
        assert!((c.state().v_mps - 3.0).abs() < 1e-9);
        // Commands stop. Within the timeout the vehicle keeps going.
        let t_last = now;
        let mut braking_started = None;
        for k in 1..200u64 {
            now = t_last + k * DT_NS;
            let s = c.step(now, None);
            if s.fault_flags & vehicle_fault::COMMAND_STALE != 0 && braking_started.is_none() {
                braking_started = Some(now - t_last);
                assert!((s.state.a_mps2 + 2.0).abs() < 1e-12, "brakes at a_max");
            }
        }
        let after = braking_started.unwrap();
        assert!(
            after > 250 * MS && after <= 270 * MS,
            "stale after the timeout, got {after}"
        );
        assert_eq!(c.state().v_mps, 0.0);
        assert_eq!(c.stats().stops_for_stale_link, 1);
        // A restarted master (sequence from 0) resumes driving.
        now += DT_NS;
        let s = c.step(now, Some(&cmd(0, now, 1.0, 0.0)));
        assert_eq!(s.fault_flags, 0);
        assert!(s.state.v_mps > 0.0);
        assert!(!c.is_stale());
    }

    #[test]
    fn non_finite_commands_are_rejected() {
        let mut c = core();
        c.step(0, Some(&cmd(0, 0, 1.0, 0.0)));
        let s = c.step(DT_NS, Some(&cmd(1, DT_NS, f64::NAN, 0.0)));
        assert_ne!(s.fault_flags & vehicle_fault::COMMAND_REJECTED, 0);
        assert!(
            s.state.v_mps.is_finite() && s.state.v_mps > 0.0,
            "keeps the last valid command"
        );
        assert_eq!(c.stats().rejected_commands, 1);
    }
}
