//! The one vocabulary of the vehicle state: [`FullState`] `[x, y, theta, v, phi, a, omega]` and
//! the time-stamped [`TrajectorySample`] built on it.
//!
//! Every place that carries the state uses these types: the planner's OCP boundaries and splice
//! junctions, trajectories, the link message `messages::VehicleState` (which embeds a
//! `FullState`) and the recorded `record::VehicleStateRec` / `record::TrajectoryRec` (which
//! flatten it, so the recorded JSON keeps the field names `x_m .. omega_radps`). The kinematic
//! bicycle's own 5-state `[x, y, theta, v, phi]` converts at that edge (the `vehicle` crate).

use iceoryx2_bb_derive_macros::ZeroCopySend;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// The full state used at the two ends of an OCP, at splice junctions, in trajectories, on the
/// link and in recordings: `[x, y, theta, v, phi, a, omega]`. `#[repr(C)]` so that it can sit
/// inside the zero-copy link message.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
pub struct FullState {
    /// Rear-axle x, m.
    pub x_m: f64,
    /// Rear-axle y, m.
    pub y_m: f64,
    /// Heading, rad.
    pub theta_rad: f64,
    /// Speed, m/s.
    pub v_mps: f64,
    /// Steering angle, rad.
    pub phi_rad: f64,
    /// Acceleration, m/s^2.
    pub a_mps2: f64,
    /// Steering rate, rad/s.
    pub omega_radps: f64,
}

impl FullState {
    /// A state at rest with straight wheels at pose (x, y, theta).
    pub fn at_rest(x_m: f64, y_m: f64, theta_rad: f64) -> Self {
        Self {
            x_m,
            y_m,
            theta_rad,
            ..Self::default()
        }
    }

    /// The full state of the bicycle model's state `x = [x, y, theta, v, phi]` and control
    /// `u = [a, omega]` (the model's array order, as `vehicle_model::bicycle::rk4_step` takes it).
    ///
    /// ```
    /// use shared::state::FullState;
    ///
    /// let s = FullState::from_model([1.0, 2.0, 0.5, 3.0, 0.1], [0.2, -0.3]);
    /// assert_eq!(s.model_state(), [1.0, 2.0, 0.5, 3.0, 0.1]);
    /// assert_eq!((s.a_mps2, s.omega_radps), (0.2, -0.3));
    /// ```
    pub fn from_model(x: [f64; 5], u: [f64; 2]) -> Self {
        Self {
            x_m: x[0],
            y_m: x[1],
            theta_rad: x[2],
            v_mps: x[3],
            phi_rad: x[4],
            a_mps2: u[0],
            omega_radps: u[1],
        }
    }

    /// The bicycle model's state `[x, y, theta, v, phi]`.
    pub fn model_state(&self) -> [f64; 5] {
        [self.x_m, self.y_m, self.theta_rad, self.v_mps, self.phi_rad]
    }

    /// As an array `[x, y, theta, v, phi, a, omega]`.
    pub fn to_array(&self) -> [f64; 7] {
        [
            self.x_m,
            self.y_m,
            self.theta_rad,
            self.v_mps,
            self.phi_rad,
            self.a_mps2,
            self.omega_radps,
        ]
    }
}

/// One sample of a trajectory: the state at time `t_s`. Serialised flat
/// (`t_s, x_m, y_m, theta_rad, v_mps, phi_rad, a_mps2, omega_radps`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TrajectorySample {
    /// Time, s.
    pub t_s: f64,
    /// The state at `t_s`; its control `(a, omega)` is the one applied from `t_s` on.
    #[serde(flatten)]
    pub state: FullState,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_serialise_flat_in_field_order() {
        let s = TrajectorySample {
            t_s: 0.5,
            state: FullState {
                x_m: 1.0,
                y_m: 2.0,
                theta_rad: 0.25,
                v_mps: 3.0,
                phi_rad: -0.125,
                a_mps2: 0.0,
                omega_radps: 1.5,
            },
        };
        let json = serde_json::to_string(&s).unwrap();
        assert_eq!(
            json,
            r#"{"t_s":0.5,"x_m":1.0,"y_m":2.0,"theta_rad":0.25,"v_mps":3.0,"phi_rad":-0.125,"a_mps2":0.0,"omega_radps":1.5}"#
        );
        assert_eq!(serde_json::from_str::<TrajectorySample>(&json).unwrap(), s);
    }
}
