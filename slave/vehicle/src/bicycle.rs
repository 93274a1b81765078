//! The kinematic bicycle model of the paper (eq. 15) and its RK4 integration.
//!
//! State `[x, y, theta, v, phi]` at the rear-axle centre; controls `[a, omega]`:
//! x' = v cos(theta), y' = v sin(theta), theta' = v tan(phi) / L, v' = a, phi' = omega.

use shared::state::FullState;

/// Vehicle state of the kinematic bicycle.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct BicycleState {
    /// Rear-axle x, m.
    pub x_m: f64,
    /// Rear-axle y, m.
    pub y_m: f64,
    /// Heading, rad.
    pub theta_rad: f64,
    /// Longitudinal speed, m/s (negative when reversing).
    pub v_mps: f64,
    /// Steering angle, rad.
    pub phi_rad: f64,
}

/// Controls of the kinematic bicycle.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct BicycleControl {
    /// Longitudinal acceleration, m/s^2.
    pub a_mps2: f64,
    /// Steering rate, rad/s.
    pub omega_radps: f64,
}

impl BicycleState {
    /// As an array `[x, y, theta, v, phi]`.
    pub fn to_array(&self) -> [f64; 5] {
        [self.x_m, self.y_m, self.theta_rad, self.v_mps, self.phi_rad]
    }

    /// The full state with the control `u` applied from this state on.
    pub fn with_control(&self, u: &BicycleControl) -> FullState {
        FullState {
            x_m: self.x_m,
            y_m: self.y_m,
            theta_rad: self.theta_rad,
            v_mps: self.v_mps,
            phi_rad: self.phi_rad,
            a_mps2: u.a_mps2,
            omega_radps: u.omega_radps,
        }
    }

    /// From an array `[x, y, theta, v, phi]`.
    pub fn from_array(s: [f64; 5]) -> Self {
        Self {
            x_m: s[0],
            y_m: s[1],
            theta_rad: s[2],
            v_mps: s[3],
            phi_rad: s[4],
        }
    }
}

impl From<FullState> for BicycleState {
    /// The state part `[x, y, theta, v, phi]` (the control is dropped).
    fn from(s: FullState) -> Self {
        Self {
            x_m: s.x_m,
            y_m: s.y_m,
            theta_rad: s.theta_rad,
            v_mps: s.v_mps,
            phi_rad: s.phi_rad,
        }
    }
}

/// Time derivative of the state (eq. 15) for wheelbase `wheelbase_m`.
pub fn derivative(s: &[f64; 5], u: &[f64; 2], wheelbase_m: f64) -> [f64; 5] {
    let (sin_t, cos_t) = s[2].sin_cos();
    [
        s[3] * cos_t,
        s[3] * sin_t,
        s[3] * s[4].tan() / wheelbase_m,
        u[0],
        u[1],
    ]
}

/// One classical RK4 step of length `dt_s` with the control held constant.
pub fn rk4_step(s: &[f64; 5], u: &[f64; 2], wheelbase_m: f64, dt_s: f64) -> [f64; 5] {
    let add = |a: &[f64; 5], k: &[f64; 5], h: f64| -> [f64; 5] {
        [
            a[0] + h * k[0],
            a[1] + h * k[1],
            a[2] + h * k[2],
            a[3] + h * k[3],
            a[4] + h * k[4],
        ]
    };
    let k1 = derivative(s, u, wheelbase_m);
    let k2 = derivative(&add(s, &k1, dt_s / 2.0), u, wheelbase_m);
    let k3 = derivative(&add(s, &k2, dt_s / 2.0), u, wheelbase_m);
    let k4 = derivative(&add(s, &k3, dt_s), u, wheelbase_m);
    let mut out = *s;
    for i in 0..5 {
        out[i] += dt_s / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_line_at_constant_speed() {
        let mut s = [0.0, 0.0, 0.3, 2.0, 0.0];
        for _ in 0..100 {
            s = rk4_step(&s, &[0.0, 0.0], 2.8, 0.01);
        }
        assert!((s[0] - 2.0 * 0.3f64.cos()).abs() < 1e-9);
        assert!((s[1] - 2.0 * 0.3f64.sin()).abs() < 1e-9);
    }

    #[test]
    fn constant_steering_drives_a_circle_of_radius_l_over_tan_phi() {
        let l = 2.8;
        let phi: f64 = 0.4;
        let radius = l / phi.tan();
        let mut s = [0.0, 0.0, 0.0, 1.5, phi];
        for _ in 0..2000 {
            s = rk4_step(&s, &[0.0, 0.0], l, 0.01);
            // Centre of the circle is at (0, radius).
            let r = (s[0].powi(2) + (s[1] - radius).powi(2)).sqrt();
            assert!((r - radius).abs() < 1e-6, "r = {r}, expected {radius}");
        }
    }
}
