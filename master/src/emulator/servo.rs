//! First-order servo model of one joystick axis: the position approaches the commanded target
//! with time constant `tau_s`, limited to the travel `[-limit, limit]`.

/// One axis of the emulated joystick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoAxis {
    /// Current position, normalised travel.
    pub position: f64,
    /// Commanded target, normalised travel.
    pub target: f64,
    /// Time constant, s (> 0).
    pub tau_s: f64,
}

impl ServoAxis {
    /// An axis at rest at 0 with time constant `tau_s` (clamped to at least 1 ms).
    pub fn new(tau_s: f64) -> Self {
        Self {
            position: 0.0,
            target: 0.0,
            tau_s: if tau_s.is_finite() {
                tau_s.max(1e-3)
            } else {
                0.05
            },
        }
    }

    /// Sets the target, clamped to `[-limit, limit]`; non-finite targets are ignored.
    pub fn command(&mut self, target: f64, limit: f64) {
        if target.is_finite() {
            self.target = target.clamp(-limit, limit);
        }
    }

    /// Advances the exact solution of `tau dp/dt = target - p` by `dt_s` (negative dt: no-op).
    pub fn step(&mut self, dt_s: f64) {
        if dt_s > 0.0 {
            let a = (-dt_s / self.tau_s).exp();
            self.position = self.target + (self.position - self.target) * a;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reaches_63_percent_after_one_time_constant() {
        let mut s = ServoAxis::new(0.1);
        s.command(1.0, 1.0);
        s.step(0.1);
        assert!((s.position - (1.0 - (-1.0f64).exp())).abs() < 1e-12);
    }

    #[test]
    fn target_is_clamped_and_nan_ignored() {
        let mut s = ServoAxis::new(0.1);
        s.command(5.0, 0.8);
        assert_eq!(s.target, 0.8);
        s.command(f64::NAN, 1.0);
        assert_eq!(s.target, 0.8);
        s.step(-1.0);
        assert_eq!(s.position, 0.0);
    }
}
