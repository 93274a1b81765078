//! Angle helpers: wrapping headings to (-pi, pi].

use std::f64::consts::PI;

/// Wraps an angle in radians to the interval (-pi, pi].
pub fn wrap_to_pi(angle_rad: f64) -> f64 {
    if !angle_rad.is_finite() {
        return angle_rad;
    }
    let mut a = angle_rad.rem_euclid(2.0 * PI);
    if a > PI {
        a -= 2.0 * PI;
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wraps_into_half_open_interval() {
        assert!((wrap_to_pi(-5.7537) - (-5.7537 + 2.0 * PI)).abs() < 1e-12);
        assert!((wrap_to_pi(PI) - PI).abs() < 1e-12);
        assert!((wrap_to_pi(-PI) - PI).abs() < 1e-12);
        assert!((wrap_to_pi(3.0 * PI + 0.1) - (-PI + 0.1)).abs() < 1e-9);
        assert_eq!(wrap_to_pi(0.3), 0.3);
    }
}
