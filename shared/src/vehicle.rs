//! The vehicle of Table 1 of the paper: geometry, motion limits and the double-circle footprint (eq. 16).
//!
//! Poses are given at the centre of the rear axle, heading `theta_rad` along the vehicle's axis.
//! The rectangular footprint spans from `-rear_overhang_m` to `wheelbase_m + front_overhang_m`
//! along the axis and `width_m` across it. The double-circle model covers that rectangle with two
//! disks of radius [`VehicleParams::disk_radius_m`] centred at the quarter points of its length.

use serde::{Deserialize, Serialize};

/// Geometry and motion limits of the car-like vehicle (Table 1 of the paper).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleParams {
    /// L: wheelbase (rear axle to front axle), m.
    pub wheelbase_m: f64,
    /// N: front overhang (front axle to front bumper), m.
    pub front_overhang_m: f64,
    /// M: rear overhang (rear axle to rear bumper), m.
    pub rear_overhang_m: f64,
    /// Full vehicle width, m (Table 1's 1.942 m; see the notes in `scenarios/paper.toml`).
    pub width_m: f64,
    /// Speed limit |v|, m/s (reverse allowed).
    pub v_max_mps: f64,
    /// Acceleration limit |a|, m/s^2.
    pub a_max_mps2: f64,
    /// Steering angle limit |phi|, rad.
    pub phi_max_rad: f64,
    /// Steering rate limit |omega|, rad/s.
    pub omega_max_radps: f64,
}

impl Default for VehicleParams {
    /// The vehicle of Table 1 of the paper.
    fn default() -> Self {
        Self {
            wheelbase_m: 2.8,
            front_overhang_m: 0.96,
            rear_overhang_m: 0.929,
            width_m: 1.942,
            v_max_mps: 3.0,
            a_max_mps2: 2.0,
            phi_max_rad: 0.85,
            omega_max_radps: 0.7,
        }
    }
}

impl VehicleParams {
    /// Total length N + L + M of the rectangular footprint, m.
    pub fn length_m(&self) -> f64 {
        self.front_overhang_m + self.wheelbase_m + self.rear_overhang_m
    }

    /// Distance of the front disk centre ahead of the rear axle, (3L + 3N - M) / 4 (eq. 16), m.
    pub fn front_disk_offset_m(&self) -> f64 {
        (3.0 * self.wheelbase_m + 3.0 * self.front_overhang_m - self.rear_overhang_m) / 4.0
    }

    /// Distance of the rear disk centre ahead of the rear axle, (L + N - 3M) / 4 (eq. 16), m.
    pub fn rear_disk_offset_m(&self) -> f64 {
        (self.wheelbase_m + self.front_overhang_m - 3.0 * self.rear_overhang_m) / 4.0
    }

    /// Disk radius R = 1/2 sqrt(((N + L + M) / 2)^2 + W^2) of the double-circle model, m.
    pub fn disk_radius_m(&self) -> f64 {
        0.5 * ((self.length_m() / 2.0).powi(2) + self.width_m.powi(2)).sqrt()
    }

    /// Centres of the (front, rear) disks for a rear-axle pose.
    pub fn disk_centres(&self, x_m: f64, y_m: f64, theta_rad: f64) -> ([f64; 2], [f64; 2]) {
        let (s, c) = theta_rad.sin_cos();
        let f = self.front_disk_offset_m();
        let r = self.rear_disk_offset_m();
        ([x_m + f * c, y_m + f * s], [x_m + r * c, y_m + r * s])
    }

    /// Corners of the rectangular footprint for a rear-axle pose, counter-clockwise,
    /// starting at the rear right corner.
    pub fn footprint_corners(&self, x_m: f64, y_m: f64, theta_rad: f64) -> [[f64; 2]; 4] {
        let (s, c) = theta_rad.sin_cos();
        let back = -self.rear_overhang_m;
        let front = self.wheelbase_m + self.front_overhang_m;
        let half_w = self.width_m / 2.0;
        let local = [
            [back, -half_w],
            [front, -half_w],
            [front, half_w],
            [back, half_w],
        ];
        local.map(|[lx, ly]| [x_m + lx * c - ly * s, y_m + lx * s + ly * c])
    }

    /// Checks that every parameter is finite and positive; names the first offending field.
    pub fn validate(&self) -> Result<(), String> {
        let fields = [
            ("wheelbase_m", self.wheelbase_m),
            ("front_overhang_m", self.front_overhang_m),
            ("rear_overhang_m", self.rear_overhang_m),
            ("width_m", self.width_m),
            ("v_max_mps", self.v_max_mps),
            ("a_max_mps2", self.a_max_mps2),
            ("phi_max_rad", self.phi_max_rad),
            ("omega_max_radps", self.omega_max_radps),
        ];
        for (name, value) in fields {
            if !value.is_finite() || value <= 0.0 {
                return Err(format!(
                    "vehicle.{name} must be finite and > 0, got {value}"
                ));
            }
        }
        if self.phi_max_rad >= std::f64::consts::FRAC_PI_2 {
            return Err(format!(
                "vehicle.phi_max_rad must be < pi/2, got {}",
                self.phi_max_rad
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn double_circle_matches_paper_notes() {
        let v = VehicleParams::default();
        assert!((v.disk_radius_m() - 1.5222).abs() < 1e-4);
        assert!((v.length_m() - 4.689).abs() < 1e-12);
        // Quarter points of the footprint length, measured from the rear bumper.
        let quarter = v.length_m() / 4.0;
        assert!((v.rear_disk_offset_m() - (quarter - v.rear_overhang_m)).abs() < 1e-12);
        assert!((v.front_disk_offset_m() - (3.0 * quarter - v.rear_overhang_m)).abs() < 1e-12);
    }

    #[test]
    fn eq16_radius_and_centres_are_the_papers_formula() {
        // Eq. 16 with L, N (front overhang), M (rear overhang), 2B (width) of an odd vehicle.
        let (l, n, m, w) = (2.3, 0.7, 1.1, 1.6);
        let v = VehicleParams {
            wheelbase_m: l,
            front_overhang_m: n,
            rear_overhang_m: m,
            width_m: w,
            ..VehicleParams::default()
        };
        let r = 0.5 * (((n + l + m) / 2.0).powi(2) + w.powi(2)).sqrt();
        assert!((v.disk_radius_m() - r).abs() < 1e-12);
        let theta: f64 = 0.7;
        let (front, rear) = v.disk_centres(1.0, -2.0, theta);
        let f = (3.0 * l + 3.0 * n - m) / 4.0;
        let b = (l + n - 3.0 * m) / 4.0;
        assert!((front[0] - (1.0 + f * theta.cos())).abs() < 1e-12);
        assert!((front[1] - (-2.0 + f * theta.sin())).abs() < 1e-12);
        assert!((rear[0] - (1.0 + b * theta.cos())).abs() < 1e-12);
        assert!((rear[1] - (-2.0 + b * theta.sin())).abs() < 1e-12);
    }

    #[test]
    fn disks_cover_the_rectangle_corners() {
        let v = VehicleParams::default();
        let (f, r) = v.disk_centres(1.0, 2.0, 0.7);
        for corner in v.footprint_corners(1.0, 2.0, 0.7) {
            let df = ((corner[0] - f[0]).powi(2) + (corner[1] - f[1]).powi(2)).sqrt();
            let dr = ((corner[0] - r[0]).powi(2) + (corner[1] - r[1]).powi(2)).sqrt();
            assert!(df.min(dr) <= v.disk_radius_m() + 1e-9);
        }
    }

    #[test]
    fn validate_rejects_bad_values() {
        let mut v = VehicleParams::default();
        assert!(v.validate().is_ok());
        v.a_max_mps2 = f64::NAN;
        assert!(v.validate().unwrap_err().contains("a_max_mps2"));
    }
}
