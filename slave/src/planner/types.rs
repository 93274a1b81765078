//! Plain data types shared by the planner's parts (OCP, corridor, hybrid A*, verifier) and by
//! the splicer: the full boundary state and axis-aligned boxes.

use crate::trajectory::TrajectorySample;

/// The full state used at the two ends of an OCP and at splice junctions:
/// `[x, y, theta, v, phi, a, omega]`.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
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

    /// The full state of a trajectory sample.
    pub fn from_sample(s: &TrajectorySample) -> Self {
        Self {
            x_m: s.x_m,
            y_m: s.y_m,
            theta_rad: s.theta_rad,
            v_mps: s.v_mps,
            phi_rad: s.phi_rad,
            a_mps2: s.a_mps2,
            omega_radps: s.omega_radps,
        }
    }
}

/// An axis-aligned box, m. Used for the corridor of eq. 17: a disk centre must lie inside its box.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Aabb {
    /// Lower x, m.
    pub x_min: f64,
    /// Upper x, m.
    pub x_max: f64,
    /// Lower y, m.
    pub y_min: f64,
    /// Upper y, m.
    pub y_max: f64,
}

impl Aabb {
    /// True when (x, y) lies inside (inclusive).
    pub fn contains(&self, x_m: f64, y_m: f64) -> bool {
        self.contains_within(x_m, y_m, 0.0)
    }

    /// True when (x, y) lies inside the box grown by `tol_m` on every side.
    pub fn contains_within(&self, x_m: f64, y_m: f64, tol_m: f64) -> bool {
        x_m >= self.x_min - tol_m
            && x_m <= self.x_max + tol_m
            && y_m >= self.y_min - tol_m
            && y_m <= self.y_max + tol_m
    }
}

/// The corridor boxes of one OCP node: one box for each disk centre of the double-circle model.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NodeBoxes {
    /// Box for the front disk centre.
    pub front: Aabb,
    /// Box for the rear disk centre.
    pub rear: Aabb,
}
