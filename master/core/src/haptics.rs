//! The paper's eq. (1) per axis: admittance v_r = k_F F (hand force -> reference) and haptic cue
//! P_r = k_P v (vehicle motion -> joystick target position).
//!
//! Axis 1 (longitudinal): f1 (N) -> speed reference (m/s); vehicle speed v (m/s) -> cue p1.
//! Axis 2 (steering): f2 (N) -> steering-angle reference (rad), positive left; steering angle
//! phi (rad) -> cue p2. Cue positions are normalised joystick deflections, clamped to [-1, 1].
//! The references are not clamped here: the slave enforces the vehicle limits of Table 1.

use shared::config::Gains;

use crate::force_source::HapticCue;

/// The neutral cue (joystick centred), output when the vehicle state is stale.
pub const NEUTRAL_CUE: HapticCue = HapticCue { p1: 0.0, p2: 0.0 };

/// Output of the admittance law.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Reference {
    /// Axis 1: k_F1 f1, m/s.
    pub speed_ref_mps: f64,
    /// Axis 2: k_F2 f2, rad.
    pub steer_ref_rad: f64,
}

/// v_r = k_F F per axis.
pub fn admittance(f1_n: f64, f2_n: f64, gains: &Gains) -> Reference {
    Reference {
        speed_ref_mps: gains.k_f1_mps_per_n * f1_n,
        steer_ref_rad: gains.k_f2_rad_per_n * f2_n,
    }
}

/// P_r = k_P v per axis, clamped to [-1, 1]; non-finite inputs give the neutral position.
pub fn haptic_cue(v_mps: f64, phi_rad: f64, gains: &Gains) -> HapticCue {
    let axis = |k: f64, x: f64| {
        let p = k * x;
        if p.is_finite() {
            p.clamp(-1.0, 1.0)
        } else {
            0.0
        }
    };
    HapticCue {
        p1: axis(gains.k_p1_per_mps, v_mps),
        p2: axis(gains.k_p2_per_rad, phi_rad),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn admittance_is_linear_per_axis() {
        let g = Gains::default();
        let full = shared::force_scale::FULL_SCALE_FORCE_N;
        let r = admittance(full, -full, &g);
        assert!((r.speed_ref_mps - 3.0).abs() < 1e-12, "full scale -> v_max");
        assert!(
            (r.steer_ref_rad + 0.85).abs() < 1e-12,
            "-full scale -> -phi_max (right)"
        );
        assert_eq!(admittance(0.0, 0.0, &g), Reference::default());
        let half = admittance(10.0, 5.0, &g);
        assert!((half.speed_ref_mps - 1.5).abs() < 1e-12);
        assert!((half.steer_ref_rad - 0.2125).abs() < 1e-12);
    }

    #[test]
    fn cue_maps_speed_and_steering_and_saturates() {
        let g = Gains::default();
        let c = haptic_cue(1.5, -0.425, &g);
        assert!((c.p1 - 0.5).abs() < 1e-12);
        assert!((c.p2 + 0.5).abs() < 1e-12);
        let sat = haptic_cue(10.0, -10.0, &g);
        assert_eq!((sat.p1, sat.p2), (1.0, -1.0));
        assert_eq!(haptic_cue(f64::NAN, f64::INFINITY, &g), NEUTRAL_CUE);
    }
}
