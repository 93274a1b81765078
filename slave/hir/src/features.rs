//! The one feature pipeline: raw joystick force -> the decoder's observation. `slave hir train`,
//! `slave hir decode` and the live session all go through [`FeaturePipeline`] (the options are
//! stored in the model file, so a model is always decoded with the features it was trained on).
//!
//! Per sample, on the **raw** force (before any normalisation):
//! 1. **Push/no-push decision** (hysteresis): a released stick becomes a push once `|F|` reaches
//!    [`FeatureOptions::press_n`]; a push becomes released after
//!    [`FeatureOptions::release_samples`] consecutive samples below [`FeatureOptions::deadband_n`].
//!    A released stick is no intention ([`Feature::Released`]); the decoder then clears the
//!    committed intention. Defaults: `shared::force_scale` (deadband 1 N, press 3 N of a 20 N full
//!    scale), so sensor noise and a brush of the resting hand are no intention.
//! 2. **Observation** of a push ([`FeatureKind`]): the raw force (`Raw`), or its direction at a
//!    fixed magnitude, `reference_n F / |F|` (`Direction`: magnitude-invariant; the push
//!    magnitude is the speed the operator wants, eq. 1, not the sector).
//!
//! Samples that carry nothing (non-finite, beyond `MAX_ABS_FORCE_N`, a pushed sample inside the
//! deadband before the release count is reached, or, for `Direction`, a pull backwards out of the
//! forward half plane) are [`Feature::Hold`]: no observation, the intention is kept.
//!
//! Allocation-free per sample ([`FeaturePipeline::step`]); the batch helper
//! [`FeaturePipeline::observation_runs`] splits a recorded sequence at releases for training.

use serde::{Deserialize, Serialize};

use super::hmm::MAX_ABS_FORCE_N;
use super::HirError;

/// Raw hand force below which the stick counts as released, N (`shared::force_scale`).
pub const DEFAULT_DEADBAND_N: f64 = shared::force_scale::DEADBAND_N;

/// Raw hand force a push must reach before it is read, N (`shared::force_scale`).
pub const DEFAULT_PRESS_N: f64 = shared::force_scale::PRESS_THRESHOLD_N;

/// What the decoder observes of a push.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum FeatureKind {
    /// The raw force `[f1, f2]`, N.
    Raw,
    /// The force direction at a fixed magnitude, `reference_n F / |F|`, N.
    #[default]
    Direction,
}

/// Options of the feature pipeline (stored in the model file's `[features]` table).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeatureOptions {
    /// The observation of a push.
    pub kind: FeatureKind,
    /// Magnitude of a `Direction` observation, N.
    pub reference_n: f64,
    /// Raw |F| below which the stick counts as released, N.
    pub deadband_n: f64,
    /// Raw |F| a released stick must reach to count as a push, N (>= `deadband_n`).
    pub press_n: f64,
    /// Consecutive samples below the deadband that release a push (>= 1).
    pub release_samples: u32,
}

impl Default for FeatureOptions {
    fn default() -> Self {
        Self {
            kind: FeatureKind::Direction,
            reference_n: 10.0,
            deadband_n: DEFAULT_DEADBAND_N,
            press_n: DEFAULT_PRESS_N,
            release_samples: 3,
        }
    }
}

impl FeatureOptions {
    /// Raw forces with a plain deadband (press = deadband, release after one sample): the
    /// pipeline of a model file without a `[features]` table.
    pub fn raw() -> Self {
        Self {
            kind: FeatureKind::Raw,
            reference_n: 10.0,
            deadband_n: DEFAULT_DEADBAND_N,
            press_n: DEFAULT_DEADBAND_N,
            release_samples: 1,
        }
    }

    /// Checks the option ranges.
    pub fn validate(&self) -> Result<(), HirError> {
        let bad = |name, value: f64, reason| {
            Err(HirError::InvalidOption {
                name,
                value: value.to_string(),
                reason,
            })
        };
        if !(self.reference_n.is_finite() && self.reference_n > 0.0) {
            return bad("reference_n", self.reference_n, "must be finite and > 0");
        }
        if !(self.deadband_n.is_finite() && self.deadband_n >= 0.0) {
            return bad("deadband_n", self.deadband_n, "must be finite and >= 0");
        }
        if !(self.press_n.is_finite() && self.press_n >= self.deadband_n) {
            return bad("press_n", self.press_n, "must be finite and >= deadband_n");
        }
        if self.release_samples == 0 {
            return bad("release_samples", 0.0, "must be at least 1");
        }
        Ok(())
    }
}

/// The pipeline's verdict on one raw sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Feature {
    /// A push: the decoder's observation.
    Observed([f64; 2]),
    /// Nothing to observe; the intention is kept.
    Hold,
    /// The stick is released: no intention.
    Released,
}

/// The per-sample pipeline state (see the module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct FeaturePipeline {
    options: FeatureOptions,
    pressed: bool,
    below: u32,
}

impl FeaturePipeline {
    /// A pipeline starting with the stick released.
    pub fn new(options: FeatureOptions) -> Result<Self, HirError> {
        options.validate()?;
        Ok(Self {
            options,
            pressed: false,
            below: 0,
        })
    }

    /// The options.
    pub fn options(&self) -> &FeatureOptions {
        &self.options
    }

    /// Whether the stick currently counts as pushed.
    pub fn pressed(&self) -> bool {
        self.pressed
    }

    /// Back to a released stick.
    pub fn reset(&mut self) {
        self.pressed = false;
        self.below = 0;
    }

    /// The observation of a push force (no push/no-push decision): `None` if it carries nothing.
    pub fn observe(&self, f: [f64; 2]) -> Option<[f64; 2]> {
        let m = f[0].hypot(f[1]);
        if !(m.is_finite() && f[0].abs() <= MAX_ABS_FORCE_N && f[1].abs() <= MAX_ABS_FORCE_N) {
            return None;
        }
        match self.options.kind {
            FeatureKind::Raw => Some(f),
            FeatureKind::Direction => {
                if f[0] <= 0.0 || m <= 0.0 {
                    return None;
                }
                let k = self.options.reference_n / m;
                Some([f[0] * k, f[1] * k])
            }
        }
    }

    /// One raw sample, N.
    pub fn step(&mut self, f1_n: f64, f2_n: f64) -> Feature {
        let f = [f1_n, f2_n];
        let m = f1_n.hypot(f2_n);
        if !(m.is_finite() && f1_n.abs() <= MAX_ABS_FORCE_N && f2_n.abs() <= MAX_ABS_FORCE_N) {
            return Feature::Hold;
        }
        if !self.pressed {
            if m < self.options.press_n {
                return Feature::Released;
            }
            self.pressed = true;
            self.below = 0;
        } else if m < self.options.deadband_n {
            self.below += 1;
            if self.below >= self.options.release_samples {
                self.pressed = false;
                self.below = 0;
                return Feature::Released;
            }
            return Feature::Hold;
        } else {
            self.below = 0;
        }
        match self.observe(f) {
            Some(x) => Feature::Observed(x),
            None => Feature::Hold,
        }
    }

    /// Splits a recorded force sequence into runs of consecutive observations (a release or a
    /// sample without information ends a run); runs shorter than `min_len` are dropped. The
    /// training data of a model with these options.
    pub fn observation_runs(&self, forces_n: &[[f64; 2]], min_len: usize) -> Vec<Vec<[f64; 2]>> {
        let mut p = Self {
            options: self.options,
            pressed: false,
            below: 0,
        };
        let mut runs = Vec::new();
        let mut cur = Vec::new();
        for f in forces_n {
            match p.step(f[0], f[1]) {
                Feature::Observed(x) => cur.push(x),
                Feature::Hold | Feature::Released => {
                    if cur.len() >= min_len.max(1) {
                        runs.push(std::mem::take(&mut cur));
                    } else {
                        cur.clear();
                    }
                }
            }
        }
        if cur.len() >= min_len.max(1) {
            runs.push(cur);
        }
        runs
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn press_and_release_hysteresis_on_the_raw_force() {
        let mut p = FeaturePipeline::new(FeatureOptions::default()).unwrap();
        // A brush above the deadband but below the press threshold is no push.
        assert_eq!(p.step(2.0, 0.0), Feature::Released);
        assert!(!p.pressed());
        // A push: observed at the reference magnitude.
        match p.step(6.0, 0.0) {
            Feature::Observed(x) => assert!((x[0] - 10.0).abs() < 1e-12 && x[1] == 0.0),
            other => panic!("{other:?}"),
        }
        // Between deadband and press while pushed: still observed.
        assert!(matches!(p.step(1.5, 0.5), Feature::Observed(_)));
        // Below the deadband: held for release_samples - 1 samples, then released.
        assert_eq!(p.step(0.2, 0.0), Feature::Hold);
        assert_eq!(p.step(0.2, 0.0), Feature::Hold);
        assert_eq!(p.step(0.2, 0.0), Feature::Released);
        assert!(!p.pressed());
    }

    #[test]
    fn nonsense_holds_and_backward_pulls_carry_no_direction() {
        let mut p = FeaturePipeline::new(FeatureOptions::default()).unwrap();
        assert_eq!(p.step(f64::NAN, 1.0), Feature::Hold);
        assert_eq!(p.step(1e9, 0.0), Feature::Hold);
        assert!(matches!(p.step(5.0, 1.0), Feature::Observed(_)));
        assert_eq!(p.step(-5.0, 0.0), Feature::Hold);
        let raw = FeaturePipeline::new(FeatureOptions::raw()).unwrap();
        assert_eq!(raw.observe([-5.0, 0.0]), Some([-5.0, 0.0]));
    }

    #[test]
    fn runs_split_at_releases_and_bad_options_are_rejected() {
        let p = FeaturePipeline::new(FeatureOptions::default()).unwrap();
        let mut f = vec![[8.0, 1.0]; 10];
        f.extend(vec![[0.0, 0.0]; 5]);
        f.extend(vec![[8.0, -1.0]; 4]);
        let runs = p.observation_runs(&f, 2);
        assert_eq!(runs.iter().map(Vec::len).collect::<Vec<_>>(), vec![10, 4]);
        for o in [
            FeatureOptions {
                press_n: 0.5,
                ..Default::default()
            },
            FeatureOptions {
                release_samples: 0,
                ..Default::default()
            },
            FeatureOptions {
                reference_n: 0.0,
                ..Default::default()
            },
        ] {
            assert!(FeaturePipeline::new(o).is_err());
        }
    }
}
