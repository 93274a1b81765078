//! The two forwarded message types behind one trait: which frame kind, service and rate each
//! has, how it goes in and out of a frame payload, and how its stamp is rewritten.

use crate::hsc::{
    OperatorCommand, RunConfig, Stamped, VehicleState, OPERATOR_COMMAND_SERVICE,
    VEHICLE_STATE_SERVICE,
};
use crate::side::Side;
use crate::wire::{FrameKind, Payload};

/// A message the bridge forwards.
pub trait LinkMessage:
    Copy + Stamped + std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + 'static
{
    /// Frame kind.
    const KIND: FrameKind;
    /// The iceoryx2 service.
    const SERVICE: &'static str;
    /// The side that produces it.
    const FROM: Side;
    /// The publisher's rate in the run configuration (sizes the service's QoS), Hz.
    fn rate_hz(run: &RunConfig) -> f64;
    /// As a frame payload.
    fn into_payload(self) -> Payload;
    /// From a frame payload of the right kind.
    fn from_payload(p: &Payload) -> Option<Self>;
    /// The same message with another stamp.
    fn with_stamp(self, stamp_ns: u64) -> Self;
}

impl LinkMessage for OperatorCommand {
    const KIND: FrameKind = FrameKind::OperatorCommand;
    const SERVICE: &'static str = OPERATOR_COMMAND_SERVICE;
    const FROM: Side = Side::Station;
    fn rate_hz(run: &RunConfig) -> f64 {
        run.rates.master_hz
    }
    fn into_payload(self) -> Payload {
        Payload::OperatorCommand(self)
    }
    fn from_payload(p: &Payload) -> Option<Self> {
        match p {
            Payload::OperatorCommand(c) => Some(*c),
            _ => None,
        }
    }
    fn with_stamp(mut self, stamp_ns: u64) -> Self {
        self.stamp_ns = stamp_ns;
        self
    }
}

impl LinkMessage for VehicleState {
    const KIND: FrameKind = FrameKind::VehicleState;
    const SERVICE: &'static str = VEHICLE_STATE_SERVICE;
    const FROM: Side = Side::Vehicle;
    fn rate_hz(run: &RunConfig) -> f64 {
        run.rates.slave_hz
    }
    fn into_payload(self) -> Payload {
        Payload::VehicleState(self)
    }
    fn from_payload(p: &Payload) -> Option<Self> {
        match p {
            Payload::VehicleState(s) => Some(*s),
            _ => None,
        }
    }
    fn with_stamp(mut self, stamp_ns: u64) -> Self {
        self.stamp_ns = stamp_ns;
        self
    }
}
