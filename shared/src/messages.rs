//! The two messages that cross the master <-> slave link, as fixed-size `#[repr(C)]` payloads
//! that iceoryx2 can place in shared memory ([`ZeroCopySend`] from iceoryx2's own
//! `iceoryx2-bb-elementary-traits`, derived; stable `#[type_name]`). This crate does not depend
//! on iceoryx2 itself: `hsc-ipc` sends and receives these types.
//!
//! Every message carries a sequence number and a source timestamp (monotonic ns, stamped by the
//! sender) so that the receiver can measure age and loss. Fields are ordered largest-first so the
//! layout has no implicit padding.

use iceoryx2_bb_derive_macros::ZeroCopySend;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

use crate::state::FullState;

/// Bits of [`OperatorCommand::joystick_status`] (the master's `ForceReading::status` bits).
pub mod joystick_status {
    /// The reading is valid.
    pub const OK: u32 = 0;
    /// No valid sample within the source's timeout.
    pub const STALE: u32 = 1 << 0;
    /// The device reported a fault.
    pub const DEVICE_FAULT: u32 = 1 << 1;
    /// The link to the device is disconnected.
    pub const DISCONNECTED: u32 = 1 << 2;
    /// The value was rejected (non-finite or out of range) and replaced by zero.
    pub const REJECTED: u32 = 1 << 3;
}

/// Bits of [`OperatorCommand::master_faults`].
pub mod master_fault {
    /// The vehicle state is older than the configured timeout; the cue is neutral.
    pub const STATE_STALE: u32 = 1 << 0;
    /// No vehicle state was ever received.
    pub const NO_STATE_YET: u32 = 1 << 1;
    /// The force source reported a non-OK status; the command carries zero force.
    pub const JOYSTICK: u32 = 1 << 2;
}

/// Bits of [`VehicleState::fault_flags`].
pub mod vehicle_fault {
    /// Operator commands are older than the timeout: the vehicle brakes to a stop at a_max.
    pub const COMMAND_STALE: u32 = 1 << 0;
    /// No operator command was ever received; the vehicle holds still.
    pub const NO_COMMAND_YET: u32 = 1 << 1;
    /// A received command had a non-finite field and was ignored.
    pub const COMMAND_REJECTED: u32 = 1 << 2;
}

/// Values of [`VehicleState::planner_status`].
pub mod planner_status {
    /// No planner in the loop: axis 1 drives the speed, axis 2 the steering angle directly.
    pub const DIRECT_DRIVE: u32 = 0;
    /// Tracking a planned trajectory.
    pub const TRACKING: u32 = 1;
    /// A re-plan is in progress; the current trajectory is kept.
    pub const THINKING: u32 = 2;
    /// The last plan failed or timed out; the current trajectory is kept.
    pub const PLAN_FAILED: u32 = 3;
}

/// [`VehicleState::intention_state`] when no intention recognition runs.
pub const INTENTION_NONE: u32 = u32::MAX;

/// Master -> slave, once per master cycle (50 Hz).
///
/// The speed reference is the admittance law v_r = k_F F of the paper (eq. 1) applied per axis:
/// axis 1 (longitudinal) gives a speed, axis 2 (steering) a steering angle.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("hsc::OperatorCommand.v1")]
pub struct OperatorCommand {
    /// Sequence number, +1 per published command, starting at 0.
    pub seq: u64,
    /// Monotonic time the master produced the command, ns.
    pub stamp_ns: u64,
    /// Axis 1 (longitudinal) hand force, N.
    pub f1_n: f64,
    /// Axis 2 (steering) hand force, N; positive steers left.
    pub f2_n: f64,
    /// Axis 1 admittance output k_F1 f1: speed reference, m/s.
    pub speed_ref_mps: f64,
    /// Axis 2 admittance output k_F2 f2: steering-angle reference, rad.
    pub steer_ref_rad: f64,
    /// Joystick status bits ([`joystick_status`]).
    pub joystick_status: u32,
    /// Master fault bits ([`master_fault`]).
    pub master_faults: u32,
}

/// Slave -> master, once per slave cycle (50 Hz).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("hsc::VehicleState.v1")]
pub struct VehicleState {
    /// Sequence number, +1 per published state, starting at 0.
    pub seq: u64,
    /// Monotonic time the slave produced the state, ns.
    pub stamp_ns: u64,
    /// Sequence number of the operator command applied in this cycle (`u64::MAX` if none yet).
    pub applied_command_seq: u64,
    /// The vehicle state after this cycle's step: pose (heading wrapped to (-pi, pi]), speed,
    /// steering angle, and the acceleration and steering rate applied in the step.
    pub state: FullState,
    /// Decoded human intention state ([`INTENTION_NONE`] when none).
    pub intention_state: u32,
    /// Planner status ([`planner_status`]).
    pub planner_status: u32,
    /// Vehicle fault bits ([`vehicle_fault`]).
    pub fault_flags: u32,
    /// Reserved, zero (keeps the size a multiple of 8 without implicit padding).
    pub reserved: u32,
}

/// Access to the sequence number and source stamp every link message carries.
pub trait Stamped {
    /// Sequence number.
    fn seq(&self) -> u64;
    /// Source timestamp, monotonic ns.
    fn stamp_ns(&self) -> u64;
}

impl Stamped for OperatorCommand {
    fn seq(&self) -> u64 {
        self.seq
    }
    fn stamp_ns(&self) -> u64 {
        self.stamp_ns
    }
}

impl Stamped for VehicleState {
    fn seq(&self) -> u64 {
        self.seq
    }
    fn stamp_ns(&self) -> u64 {
        self.stamp_ns
    }
}

impl OperatorCommand {
    /// True when every floating-point field is finite.
    pub fn is_finite(&self) -> bool {
        [self.f1_n, self.f2_n, self.speed_ref_mps, self.steer_ref_rad]
            .iter()
            .all(|v| v.is_finite())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layouts_have_no_implicit_padding() {
        assert_eq!(
            core::mem::size_of::<OperatorCommand>(),
            2 * 8 + 4 * 8 + 2 * 4
        );
        assert_eq!(core::mem::size_of::<VehicleState>(), 3 * 8 + 7 * 8 + 4 * 4);
        assert_eq!(core::mem::align_of::<VehicleState>(), 8);
        // The embedded state keeps the v1 wire layout: x_m .. omega_radps at bytes 24..80.
        assert_eq!(core::mem::offset_of!(VehicleState, state.x_m), 24);
        assert_eq!(core::mem::offset_of!(VehicleState, state.omega_radps), 72);
        assert_eq!(core::mem::offset_of!(VehicleState, intention_state), 80);
    }

    #[test]
    fn type_names_are_stable() {
        // SAFETY: `type_name` is only unsafe to implement, not to call.
        unsafe {
            assert_eq!(
                <OperatorCommand as ZeroCopySend>::type_name(),
                "hsc::OperatorCommand.v1"
            );
            assert_eq!(
                <VehicleState as ZeroCopySend>::type_name(),
                "hsc::VehicleState.v1"
            );
        }
    }

    #[test]
    fn non_finite_command_is_detected() {
        let mut c = OperatorCommand::default();
        assert!(c.is_finite());
        c.steer_ref_rad = f64::NAN;
        assert!(!c.is_finite());
    }
}
