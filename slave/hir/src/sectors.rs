//! Geometry of the intention fan (paper Fig. 3a) and the ordering of learned states into sectors.
//!
//! Angles are `atan2(f2, f1)` in the joystick plane (from the longitudinal axis toward the steering
//! axis, left positive). The fan spans `[-half, +half]`; with `N` sectors of equal width, sector `k`
//! covers `[-half + k w, -half + (k+1) w]` with `w = 2 half / N`, so sector 0 is the rightmost.

/// The paper's steering limit for the intention fan: 40 degrees each side.
pub const DEFAULT_FAN_HALF_ANGLE_RAD: f64 = 40.0 * std::f64::consts::PI / 180.0;

/// The label of a sample in which the operator expresses no intention (the stick is released).
pub const NO_INTENTION: usize = usize::MAX;

/// Intention angle of a force: `atan2(f2, f1)` (rad, left positive). Zero force gives 0.
pub fn force_angle_rad(force_n: [f64; 2]) -> f64 {
    force_n[1].atan2(force_n[0])
}

/// Euclidean magnitude of a force (N).
pub fn force_magnitude_n(force_n: [f64; 2]) -> f64 {
    force_n[0].hypot(force_n[1])
}

/// Clamps an angle into the fan `[-half, +half]`.
pub fn clamp_to_fan(angle_rad: f64, fan_half_angle_rad: f64) -> f64 {
    angle_rad.clamp(-fan_half_angle_rad, fan_half_angle_rad)
}

/// Centre angle of sector `k` of `n` equal sectors in the fan (rad). `n = 0` gives 0.
pub fn sector_centre_rad(k: usize, n: usize, fan_half_angle_rad: f64) -> f64 {
    if n == 0 {
        return 0.0;
    }
    let width = 2.0 * fan_half_angle_rad / n as f64;
    -fan_half_angle_rad + (k as f64 + 0.5) * width
}

/// Index of the equal-width sector containing `angle_rad` (angles outside the fan go to the
/// nearest edge sector). `n` must be at least 1; `n = 0` gives 0.
pub fn sector_of_angle(angle_rad: f64, n: usize, fan_half_angle_rad: f64) -> usize {
    if n == 0 || !angle_rad.is_finite() || fan_half_angle_rad <= 0.0 {
        return 0;
    }
    let width = 2.0 * fan_half_angle_rad / n as f64;
    let k = ((angle_rad + fan_half_angle_rad) / width).floor();
    (k.max(0.0) as usize).min(n - 1)
}

/// Permutation that sorts states by the angle of their mean force, rightmost first:
/// `order[new_index] = old_index`. Ties keep their original order.
pub fn sector_order(means_n: &[[f64; 2]]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..means_n.len()).collect();
    order.sort_by(|&i, &j| force_angle_rad(means_n[i]).total_cmp(&force_angle_rad(means_n[j])));
    order
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eight_sectors_cover_the_fan_right_to_left() {
        let h = DEFAULT_FAN_HALF_ANGLE_RAD;
        assert_eq!(sector_of_angle(-h + 1e-9, 8, h), 0);
        assert_eq!(sector_of_angle(h - 1e-9, 8, h), 7);
        assert_eq!(
            sector_of_angle(-1.0, 8, h),
            0,
            "outside the fan goes to the edge"
        );
        assert_eq!(sector_of_angle(1.0, 8, h), 7);
        assert_eq!(sector_of_angle(0.01, 8, h), 4);
        assert_eq!(sector_of_angle(-0.01, 8, h), 3);
        for k in 0..8 {
            assert_eq!(sector_of_angle(sector_centre_rad(k, 8, h), 8, h), k);
        }
        assert!((sector_centre_rad(0, 8, h).to_degrees() + 35.0).abs() < 1e-9);
    }

    #[test]
    fn left_steering_force_has_positive_angle() {
        assert!(force_angle_rad([10.0, 2.0]) > 0.0);
        assert!(force_angle_rad([10.0, -2.0]) < 0.0);
        assert_eq!(force_angle_rad([0.0, 0.0]), 0.0);
    }

    #[test]
    fn order_sorts_by_mean_angle() {
        let means = [[10.0, 3.0], [10.0, -3.0], [10.0, 0.0]];
        assert_eq!(sector_order(&means), vec![1, 2, 0]);
    }
}
