//! What the intention decoder sees of the operator's raw hand force: the deadband on the raw
//! force, then the normalisation to the model's training magnitude, and the release of the
//! stick that clears the committed intention.
//!
//! One small seam ([`DecoderInput::observe`]) so the feature pipeline of the `hir` crate can
//! replace it without touching the session: raw force in, the decoder's observation (or "no
//! intention expressed") out.
//!
//! - **Deadband first**: a raw force weaker than [`DecoderInput::deadband_n`] means the
//!   operator let go (or barely holds the stick): it is not an observation, and the decoder
//!   gets a zero force (its own deadband then runs only the time update).
//! - **Normalisation after the deadband** (kept, documented): a push above the deadband is
//!   scaled to the mean |mu| of the model's states, because the model was trained on forces
//!   of that magnitude and the intention is the force's *direction*; the speed is its
//!   magnitude (eq. 1), which the admittance law already uses.
//! - **Release clears the intention**: [`DecoderInput::release_samples`] consecutive samples
//!   below the deadband end the committed intention (the session resets the decoder), so a
//!   released stick never keeps an old intention alive.

/// Raw force -> decoder observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecoderInput {
    /// Raw hand forces weaker than this carry no intention, N (default 2 N, the decoder's
    /// deadband: the scripted operator's released-stick noise stays well below it).
    pub deadband_n: f64,
    /// Consecutive samples below the deadband that count as a release and clear the
    /// committed intention (default 3 = 60 ms at 50 Hz, the decoder's dwell).
    pub release_samples: u32,
}

impl Default for DecoderInput {
    fn default() -> Self {
        Self {
            deadband_n: 2.0,
            release_samples: 3,
        }
    }
}

/// The decoder's view of one raw force sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Observation {
    /// A push above the deadband, scaled to the model's training magnitude, N.
    Push([f64; 2]),
    /// Below the deadband or not finite: no intention expressed.
    Released,
}

impl Observation {
    /// The force to hand to the decoder, N (zero when released).
    pub fn force_n(self) -> [f64; 2] {
        match self {
            Self::Push(f) => f,
            Self::Released => [0.0, 0.0],
        }
    }
}

impl DecoderInput {
    /// The observation of the raw force `(f1_n, f2_n)` for a model whose states' mean force
    /// magnitude is `model_magnitude_n`.
    pub fn observe(&self, f1_n: f64, f2_n: f64, model_magnitude_n: f64) -> Observation {
        let mag = f1_n.hypot(f2_n);
        if !(mag.is_finite() && mag >= self.deadband_n && mag > 0.0) {
            return Observation::Released;
        }
        let scale = model_magnitude_n / mag;
        Observation::Push([f1_n * scale, f2_n * scale])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_deadband_applies_to_the_raw_force_before_the_normalisation() {
        let d = DecoderInput::default();
        // Released-stick noise: 1.5 N would be scaled up to a full push by a normalisation
        // first; with the deadband on the raw force it is no observation.
        assert_eq!(d.observe(1.0, -1.1, 10.0), Observation::Released);
        assert_eq!(d.observe(0.0, 0.0, 10.0), Observation::Released);
        assert_eq!(d.observe(f64::NAN, 0.0, 10.0), Observation::Released);
        // A push keeps its direction at the model's magnitude.
        match d.observe(30.0, 0.0, 10.0) {
            Observation::Push(f) => assert!((f[0] - 10.0).abs() < 1e-12 && f[1] == 0.0),
            other => panic!("{other:?}"),
        }
        assert_eq!(Observation::Released.force_n(), [0.0, 0.0]);
    }
}
