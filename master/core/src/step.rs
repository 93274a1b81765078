//! The master's per-cycle logic as a pure step function over plain data, separate from IPC,
//! threads and clocks: force reading -> admittance -> [`OperatorCommand`]; newest vehicle state
//! -> haptic cue, or the neutral cue and a fault when the state is stale.
//!
//! The binary's 50 Hz loop and the lockstep simulation both drive [`MasterCore::step`].

use shared::config::{Config, Gains};
use shared::messages::{joystick_status, master_fault, OperatorCommand, VehicleState};

use crate::force_source::{status, ForceReading, HapticCue};
use crate::haptics::{admittance, haptic_cue, NEUTRAL_CUE};

/// Counters of a [`MasterCore`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct MasterCoreStats {
    /// Commands produced.
    pub commands: u64,
    /// Vehicle states handed to the core.
    pub states_received: u64,
    /// Fault onsets: state-stale onsets plus joystick-fault onsets.
    pub faults: u64,
    /// Times the state went stale after having been fresh.
    pub state_faults: u64,
    /// Times the force source went from valid to faulted (non-OK status or rejected value).
    pub joystick_faults: u64,
    /// Cycles with a stale state or no state yet (neutral cue).
    pub stale_cycles: u64,
    /// Force readings rejected (non-OK status, non-finite or above the force limit).
    pub rejected_forces: u64,
}

/// The master's cycle logic.
#[derive(Debug, Clone)]
pub struct MasterCore {
    gains: Gains,
    state_timeout_ns: u64,
    seq: u64,
    last_state: Option<VehicleState>,
    stale: bool,
    joystick_fault: bool,
    stats: MasterCoreStats,
}

impl MasterCore {
    /// A core with the gains and state timeout of `config`.
    pub fn new(config: &Config) -> Self {
        Self::with(config.gains, config.state_timeout_ns())
    }

    /// A core with explicit gains and state timeout.
    pub fn with(gains: Gains, state_timeout_ns: u64) -> Self {
        Self {
            gains,
            state_timeout_ns,
            seq: 0,
            last_state: None,
            stale: false,
            joystick_fault: false,
            stats: MasterCoreStats::default(),
        }
    }

    /// One cycle at `now_ns`: `force` is the newest reading of the force source,
    /// `newest_state` the vehicle state delivered since the last cycle (if any).
    pub fn step(
        &mut self,
        now_ns: u64,
        force: ForceReading,
        newest_state: Option<&VehicleState>,
    ) -> (OperatorCommand, HapticCue) {
        if let Some(s) = newest_state {
            self.stats.states_received += 1;
            // Keep the newest by source stamp (a restarted slave starts a new sequence).
            if self.last_state.is_none_or(|l| s.stamp_ns >= l.stamp_ns) {
                self.last_state = Some(*s);
            }
        }
        let mut faults = 0;
        let cue = match self.last_state {
            None => {
                faults |= master_fault::NO_STATE_YET;
                self.stats.stale_cycles += 1;
                NEUTRAL_CUE
            }
            Some(s) if now_ns.saturating_sub(s.stamp_ns) > self.state_timeout_ns => {
                faults |= master_fault::STATE_STALE;
                self.stats.stale_cycles += 1;
                if !self.stale {
                    self.stats.faults += 1;
                    self.stats.state_faults += 1;
                }
                self.stale = true;
                NEUTRAL_CUE
            }
            Some(s) => {
                self.stale = false;
                haptic_cue(s.state.v_mps, s.state.phi_rad, &self.gains)
            }
        };
        let limit = self.gains.force_limit_n;
        let valid = |f: f64| f.is_finite() && f.abs() <= limit;
        let joystick_ok = force.status == status::OK && valid(force.f1_n) && valid(force.f2_n);
        if !joystick_ok && !self.joystick_fault {
            self.stats.faults += 1;
            self.stats.joystick_faults += 1;
        }
        self.joystick_fault = !joystick_ok;
        // A faulted joystick gets the neutral cue too (no motion feedback on a bad device).
        let cue = if joystick_ok { cue } else { NEUTRAL_CUE };
        let (f1, f2, js) = if joystick_ok {
            (force.f1_n, force.f2_n, joystick_status::OK)
        } else {
            self.stats.rejected_forces += 1;
            faults |= master_fault::JOYSTICK;
            let mut js = force.status;
            if !(valid(force.f1_n) && valid(force.f2_n)) {
                js |= joystick_status::REJECTED;
            }
            (0.0, 0.0, js)
        };
        let r = admittance(f1, f2, &self.gains);
        let cmd = OperatorCommand {
            seq: self.seq,
            stamp_ns: now_ns,
            f1_n: f1,
            f2_n: f2,
            speed_ref_mps: r.speed_ref_mps,
            steer_ref_rad: r.steer_ref_rad,
            joystick_status: js,
            master_faults: faults,
        };
        self.seq += 1;
        self.stats.commands += 1;
        (cmd, cue)
    }

    /// True while the vehicle state is stale (a fault is raised).
    pub fn is_stale(&self) -> bool {
        self.stale
    }

    /// True while the force source is faulted (the last reading was rejected).
    pub fn is_joystick_faulted(&self) -> bool {
        self.joystick_fault
    }

    /// Age of the newest vehicle state at `now_ns`, ns.
    pub fn state_age_ns(&self, now_ns: u64) -> Option<u64> {
        self.last_state.map(|s| now_ns.saturating_sub(s.stamp_ns))
    }

    /// The newest vehicle state.
    pub fn last_state(&self) -> Option<&VehicleState> {
        self.last_state.as_ref()
    }

    /// Counters.
    pub fn stats(&self) -> MasterCoreStats {
        self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::state::FullState;

    const MS: u64 = 1_000_000;

    fn force(f1: f64, f2: f64) -> ForceReading {
        ForceReading {
            f1_n: f1,
            f2_n: f2,
            stamp_ns: 0,
            status: status::OK,
        }
    }

    fn state(stamp_ns: u64, v: f64, phi: f64) -> VehicleState {
        VehicleState {
            stamp_ns,
            state: FullState {
                v_mps: v,
                phi_rad: phi,
                ..FullState::default()
            },
            ..VehicleState::default()
        }
    }

    fn core() -> MasterCore {
        MasterCore::with(Gains::default(), 250 * MS)
    }

    #[test]
    fn command_carries_force_admittance_and_sequence() {
        let mut c = core();
        let (a, _) = c.step(1_000, force(10.0, -2.0), None);
        let (b, _) = c.step(2_000, force(10.0, -2.0), None);
        assert_eq!((a.seq, b.seq), (0, 1));
        assert_eq!(a.stamp_ns, 1_000);
        assert!((a.speed_ref_mps - 1.5).abs() < 1e-12);
        assert!((a.steer_ref_rad + 0.085).abs() < 1e-12);
        assert_eq!((a.f1_n, a.f2_n), (10.0, -2.0));
    }

    #[test]
    fn no_state_yet_gives_neutral_cue_without_counting_a_fault() {
        let mut c = core();
        let (cmd, cue) = c.step(0, force(1.0, 0.0), None);
        assert_eq!(cue, NEUTRAL_CUE);
        assert_ne!(cmd.master_faults & master_fault::NO_STATE_YET, 0);
        assert_eq!(c.stats().faults, 0);
    }

    #[test]
    fn fresh_state_gives_cue_stale_state_faults_and_recovers() {
        let mut c = core();
        let (_, cue) = c.step(100 * MS, force(0.0, 0.0), Some(&state(90 * MS, 1.5, 0.425)));
        assert!((cue.p1 - 0.5).abs() < 1e-12 && (cue.p2 - 0.5).abs() < 1e-12);
        assert!(!c.is_stale());
        // 250 ms after the stamp the state is still fresh; after that it is stale.
        let (_, cue) = c.step(340 * MS, force(0.0, 0.0), None);
        assert!(cue.p1 > 0.0);
        let (cmd, cue) = c.step(341 * MS, force(0.0, 0.0), None);
        assert_eq!(cue, NEUTRAL_CUE);
        assert_ne!(cmd.master_faults & master_fault::STATE_STALE, 0);
        c.step(361 * MS, force(0.0, 0.0), None);
        assert_eq!(c.stats().faults, 1, "one fault onset, not one per cycle");
        assert_eq!(c.stats().stale_cycles, 2);
        let (cmd, cue) = c.step(400 * MS, force(0.0, 0.0), Some(&state(395 * MS, -3.0, 0.0)));
        assert_eq!(cmd.master_faults, 0);
        assert_eq!(cue.p1, -1.0);
        assert!(!c.is_stale());
        assert_eq!(c.state_age_ns(400 * MS), Some(5 * MS));
    }

    #[test]
    fn invalid_forces_are_rejected_to_zero() {
        let mut c = core();
        c.step(0, force(0.0, 0.0), Some(&state(0, 1.5, 0.0)));
        for (f, bit) in [
            (force(f64::NAN, 0.0), joystick_status::REJECTED),
            (force(0.0, 1e6), joystick_status::REJECTED),
            (
                ForceReading {
                    status: status::STALE,
                    ..force(10.0, 0.0)
                },
                joystick_status::STALE,
            ),
        ] {
            let (cmd, cue) = c.step(1, f, None);
            assert_eq!(cue, NEUTRAL_CUE, "faulted joystick gets the neutral cue");
            assert_eq!((cmd.f1_n, cmd.speed_ref_mps), (0.0, 0.0));
            assert_ne!(cmd.joystick_status & bit, 0);
            assert_ne!(cmd.master_faults & master_fault::JOYSTICK, 0);
        }
        assert_eq!(c.stats().rejected_forces, 3);
        assert_eq!(
            c.stats().joystick_faults,
            1,
            "one onset for three bad readings in a row"
        );
        assert!(c.is_joystick_faulted());
        let (cmd, cue) = c.step(2, force(1.0, 0.0), None);
        assert_eq!(cmd.master_faults, 0);
        assert!(cue.p1 > 0.0, "recovers with the next valid reading");
        assert!(!c.is_joystick_faulted());
    }
}
