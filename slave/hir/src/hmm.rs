//! The Gaussian HMM `lambda = (A, B, pi)` (paper section 3.2): parameters, validation, the
//! state-to-sector ordering and the scaled forward pass (log-likelihood) and batch Viterbi.
//!
//! Numerics: emissions are evaluated in log space and shifted by their per-sample maximum before
//! exponentiation (so the most likely state always has relative emission 1), relative emissions are
//! floored at [`EMISSION_FLOOR`], and the forward variables are renormalised every sample (Rabiner's
//! scaling). The log-likelihood is the sum of the log scale factors plus the shifts, so arbitrarily
//! long sequences and far outliers (e.g. a 40 N spike) neither underflow nor produce NaN.

use nalgebra::Matrix2;
use serde::{Deserialize, Serialize};

use super::features::FeatureOptions;
use super::gaussian::Gaussian2;
use super::sectors::{clamp_to_fan, force_angle_rad, sector_order, DEFAULT_FAN_HALF_ANGLE_RAD};
use super::HirError;

/// Largest number of hidden states supported (keeps per-sample work and stack buffers bounded).
pub const MAX_STATES: usize = 64;

/// Floor on the max-shifted emission likelihood `exp(log b_j(o) - max_k log b_k(o))`.
pub const EMISSION_FLOOR: f64 = 1e-300;

/// Largest force component accepted as an observation (N). Far beyond any joystick (a 40 N spike
/// is fine); it keeps squared Mahalanobis distances finite, so no NaN can arise from a sample.
pub const MAX_ABS_FORCE_N: f64 = 1e6;

/// Tolerance on the sum of a probability vector (pi or a row of A) when validating.
pub const STOCHASTIC_TOLERANCE: f64 = 1e-6;

/// The same type under the name the model file and the slave use.
pub type HmmModel = GaussianHmm;

/// One hidden state: its emission density and the fan angle it stands for.
#[derive(Debug, Clone, PartialEq)]
pub struct HmmState {
    /// Emission density of the force in this state (eq. 2).
    pub emission: Gaussian2,
    /// Angle of the mean force, clamped into the fan (rad, left positive).
    pub sector_angle_rad: f64,
}

/// What training reported about the data a model was fitted to (stored in the model file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingInfo {
    /// Log-likelihood of the training data under the model (natural log).
    pub log_likelihood: f64,
    /// Number of training samples.
    pub n_samples: usize,
    /// Number of training sequences.
    pub n_sequences: usize,
    /// Baum-Welch iterations of the kept restart.
    pub iterations: usize,
    /// Whether the kept restart met the convergence tolerance before the iteration cap.
    pub converged: bool,
}

/// A hidden Markov model with 2-D Gaussian emissions, states ordered by sector.
#[derive(Debug, Clone, PartialEq)]
pub struct GaussianHmm {
    pi: Vec<f64>,
    /// Row-major N x N transition matrix: `a[i * n + j] = P(next = j | now = i)`.
    transitions: Vec<f64>,
    states: Vec<HmmState>,
    fan_half_angle_rad: f64,
    training: Option<TrainingInfo>,
    features: FeatureOptions,
}

fn check_stochastic(field: &str, v: &[f64]) -> Result<(), HirError> {
    for (k, &p) in v.iter().enumerate() {
        if !p.is_finite() || p < 0.0 {
            return Err(HirError::InvalidModel {
                field: format!("{field}[{k}]"),
                reason: format!("probability must be finite and >= 0, got {p}"),
            });
        }
    }
    let s: f64 = v.iter().sum();
    if (s - 1.0).abs() > STOCHASTIC_TOLERANCE {
        return Err(HirError::InvalidModel {
            field: field.to_string(),
            reason: format!("probabilities sum to {s}, expected 1"),
        });
    }
    Ok(())
}

impl GaussianHmm {
    /// Builds and validates a model. `transitions[i][j]` is `P(j | i)`. States are reordered by the
    /// angle of their means (state index = sector index) and probability vectors renormalised.
    pub fn new(
        pi: Vec<f64>,
        transitions: Vec<Vec<f64>>,
        means_n: Vec<[f64; 2]>,
        covariances_n2: Vec<Matrix2<f64>>,
        fan_half_angle_rad: f64,
    ) -> Result<Self, HirError> {
        let n = pi.len();
        if n == 0 || n > MAX_STATES {
            return Err(HirError::InvalidStateCount {
                n_states: n,
                max: MAX_STATES,
            });
        }
        if !(fan_half_angle_rad.is_finite() && fan_half_angle_rad > 0.0) {
            return Err(HirError::InvalidModel {
                field: "fan_half_angle_rad".into(),
                reason: format!("must be finite and > 0, got {fan_half_angle_rad}"),
            });
        }
        for (name, len) in [
            ("transitions", transitions.len()),
            ("means", means_n.len()),
            ("covariances", covariances_n2.len()),
        ] {
            if len != n {
                return Err(HirError::InvalidModel {
                    field: name.into(),
                    reason: format!("has {len} entries, pi has {n}"),
                });
            }
        }
        check_stochastic("pi", &pi)?;
        let mut flat = Vec::with_capacity(n * n);
        for (i, row) in transitions.iter().enumerate() {
            if row.len() != n {
                return Err(HirError::InvalidModel {
                    field: format!("transitions[{i}]"),
                    reason: format!("has {} entries, expected {n}", row.len()),
                });
            }
            check_stochastic(&format!("transitions[{i}]"), row)?;
            let s: f64 = row.iter().sum();
            flat.extend(row.iter().map(|p| p / s));
        }
        let mut states = Vec::with_capacity(n);
        for (i, (m, c)) in means_n.iter().zip(&covariances_n2).enumerate() {
            let emission = Gaussian2::new(*m, *c, &format!("states[{i}]"))?;
            states.push(HmmState {
                emission,
                sector_angle_rad: clamp_to_fan(force_angle_rad(*m), fan_half_angle_rad),
            });
        }
        let s: f64 = pi.iter().sum();
        let pi = pi.iter().map(|p| p / s).collect();
        let model = Self {
            pi,
            transitions: flat,
            states,
            fan_half_angle_rad,
            training: None,
            features: FeatureOptions::raw(),
        };
        Ok(model.ordered_by_sector())
    }

    /// Same model with states permuted so that their mean angles increase (sector order).
    fn ordered_by_sector(self) -> Self {
        let means: Vec<[f64; 2]> = self.states.iter().map(|s| s.emission.mean_n()).collect();
        let order = sector_order(&means);
        if order.iter().enumerate().all(|(k, &o)| k == o) {
            return self;
        }
        let n = order.len();
        let pi = order.iter().map(|&o| self.pi[o]).collect();
        let mut transitions = vec![0.0; n * n];
        for (i, &oi) in order.iter().enumerate() {
            for (j, &oj) in order.iter().enumerate() {
                transitions[i * n + j] = self.transitions[oi * n + oj];
            }
        }
        let states = order.iter().map(|&o| self.states[o].clone()).collect();
        Self {
            pi,
            transitions,
            states,
            ..self
        }
    }

    /// Number of hidden states N.
    pub fn n_states(&self) -> usize {
        self.pi.len()
    }

    /// Initial state probabilities pi.
    pub fn pi(&self) -> &[f64] {
        &self.pi
    }

    /// Transition probability `P(next = j | now = i)`.
    pub fn transition(&self, i: usize, j: usize) -> f64 {
        self.transitions[i * self.n_states() + j]
    }

    /// Row-major transition matrix A (N x N).
    pub fn transitions_row_major(&self) -> &[f64] {
        &self.transitions
    }

    /// Transition matrix as nested rows.
    pub fn transitions(&self) -> Vec<Vec<f64>> {
        self.transitions
            .chunks(self.n_states())
            .map(<[f64]>::to_vec)
            .collect()
    }

    /// The states, in sector order (index 0 = rightmost).
    pub fn states(&self) -> &[HmmState] {
        &self.states
    }

    /// Sector angle of state `k` (rad, left positive), `None` if `k` is out of range.
    pub fn sector_angle_rad(&self, k: usize) -> Option<f64> {
        self.states.get(k).map(|s| s.sector_angle_rad)
    }

    /// Half angle of the intention fan the model was built for (rad).
    pub fn fan_half_angle_rad(&self) -> f64 {
        self.fan_half_angle_rad
    }

    /// Training summary, when the model came from [`super::train`] or a model file that has one.
    pub fn training(&self) -> Option<&TrainingInfo> {
        self.training.as_ref()
    }

    /// The feature pipeline the model's observations come from (raw forces unless set).
    pub fn features(&self) -> &FeatureOptions {
        &self.features
    }

    /// Sets the feature pipeline the model's observations come from.
    pub fn with_features(mut self, features: FeatureOptions) -> Self {
        self.features = features;
        self
    }

    /// Attaches a training summary.
    pub fn with_training(mut self, info: TrainingInfo) -> Self {
        self.training = Some(info);
        self
    }

    /// Replaces state `k`'s emission in place (see [`Gaussian2`]'s `try_set`); the sector angle,
    /// the intention the state stands for, is kept. `false` (nothing changed) for an invalid
    /// covariance or `k` out of range.
    pub(crate) fn set_emission(
        &mut self,
        k: usize,
        mean_n: [f64; 2],
        covariance_n2: Matrix2<f64>,
    ) -> bool {
        self.states
            .get_mut(k)
            .is_some_and(|s| s.emission.try_set(mean_n, covariance_n2))
    }

    /// Row `i` of A, mutable (online adaptation keeps it stochastic).
    pub(crate) fn transition_row_mut(&mut self, i: usize) -> &mut [f64] {
        let n = self.n_states();
        &mut self.transitions[i * n..(i + 1) * n]
    }

    /// Copies pi, A and the emissions of `other` (same state count) without allocating.
    pub(crate) fn copy_parameters_from(&mut self, other: &GaussianHmm) {
        debug_assert_eq!(self.n_states(), other.n_states());
        self.pi.copy_from_slice(&other.pi);
        self.transitions.copy_from_slice(&other.transitions);
        self.states.clone_from_slice(&other.states);
    }

    /// Max-shifted emissions: writes `exp(log b_j(x) - m)` (floored) into `out` and returns `m`.
    #[inline]
    pub(crate) fn relative_emissions(&self, x_n: [f64; 2], out: &mut [f64]) -> f64 {
        let mut m = f64::NEG_INFINITY;
        for (o, s) in out.iter_mut().zip(&self.states) {
            *o = s.emission.log_pdf(x_n);
            m = m.max(*o);
        }
        if !m.is_finite() {
            // Every density is 0 (or the model is broken): the sample carries no information.
            out.iter_mut().for_each(|o| *o = 1.0);
            return f64::MIN;
        }
        let ln_floor = EMISSION_FLOOR.ln();
        for o in out.iter_mut() {
            // Below the floor's log the exponential would be floored anyway: skip it.
            let d = *o - m;
            *o = if d <= ln_floor {
                EMISSION_FLOOR
            } else {
                d.exp().max(EMISSION_FLOOR)
            };
        }
        m
    }

    /// Like [`Self::relative_emissions`], also writing the logs of the (floored) relative
    /// emissions into `log_out` (used by the online Viterbi recursion; saves a `ln` per state).
    #[inline]
    pub(crate) fn relative_log_emissions(
        &self,
        x_n: [f64; 2],
        log_out: &mut [f64],
        out: &mut [f64],
    ) -> f64 {
        let mut m = f64::NEG_INFINITY;
        for (o, s) in log_out.iter_mut().zip(&self.states) {
            *o = s.emission.log_pdf(x_n);
            m = m.max(*o);
        }
        if !m.is_finite() {
            out.iter_mut().for_each(|o| *o = 1.0);
            log_out.iter_mut().for_each(|o| *o = 0.0);
            return f64::MIN;
        }
        let ln_floor = EMISSION_FLOOR.ln();
        for (lo, o) in log_out.iter_mut().zip(out.iter_mut()) {
            *lo = (*lo - m).max(ln_floor);
            *o = lo.exp();
        }
        m
    }

    /// Log-likelihood `ln P(O | lambda)` of one sequence by the scaled forward pass.
    pub fn log_likelihood(&self, sequence: &[[f64; 2]]) -> Result<f64, HirError> {
        check_sequence(0, sequence)?;
        let n = self.n_states();
        let mut alpha = self.pi.clone();
        let mut next = vec![0.0; n];
        let mut b = vec![0.0; n];
        let mut ll = 0.0;
        for (t, &x) in sequence.iter().enumerate() {
            let m = self.relative_emissions(x, &mut b);
            if t == 0 {
                next.copy_from_slice(&self.pi);
            } else {
                predict(&alpha, &self.transitions, &mut next);
            }
            let mut c = 0.0;
            for (nj, bj) in next.iter_mut().zip(&b) {
                *nj *= bj;
                c += *nj;
            }
            for nj in next.iter_mut() {
                *nj /= c;
            }
            std::mem::swap(&mut alpha, &mut next);
            ll += c.ln() + m;
        }
        Ok(ll)
    }

    /// Most likely state path of a whole sequence (eqs. 13-14 with traceback) and its log probability.
    pub fn viterbi(&self, sequence: &[[f64; 2]]) -> Result<(Vec<usize>, f64), HirError> {
        check_sequence(0, sequence)?;
        let n = self.n_states();
        let log_a: Vec<f64> = self.transitions.iter().map(|p| p.ln()).collect();
        let mut delta: Vec<f64> = vec![0.0; n];
        let mut next = vec![0.0; n];
        let mut psi = vec![0usize; n * sequence.len()];
        for (t, &x) in sequence.iter().enumerate() {
            for (j, nj) in next.iter_mut().enumerate() {
                let lb = self.states[j].emission.log_pdf(x);
                if t == 0 {
                    *nj = self.pi[j].ln() + lb;
                } else {
                    let (best_i, best) = (0..n).map(|i| (i, delta[i] + log_a[i * n + j])).fold(
                        (0, f64::NEG_INFINITY),
                        |acc, v| if v.1 > acc.1 { v } else { acc },
                    );
                    psi[t * n + j] = best_i;
                    *nj = best + lb;
                }
            }
            std::mem::swap(&mut delta, &mut next);
        }
        let (mut state, best) = argmax(&delta);
        let mut path = vec![0; sequence.len()];
        for t in (0..sequence.len()).rev() {
            path[t] = state;
            if t > 0 {
                state = psi[t * n + state];
            }
        }
        Ok((path, best))
    }
}

/// Terms of a normalised distribution (it sums to 1) below this are negligible: skipping them
/// changes no sum of probabilities of order 1 by more than its rounding.
pub(crate) const NEGLIGIBLE: f64 = 1e-18;

/// `next_j = sum_i alpha_i a_ij` (time update of the forward filter). Rows of a normalised
/// `alpha` below [`NEGLIGIBLE`] are skipped: their terms change no sum by more than its rounding.
#[inline]
pub(crate) fn predict(alpha: &[f64], a: &[f64], next: &mut [f64]) {
    let n = alpha.len();
    next.iter_mut().for_each(|v| *v = 0.0);
    for (i, &ai) in alpha.iter().enumerate() {
        if ai < NEGLIGIBLE {
            continue;
        }
        let row = &a[i * n..(i + 1) * n];
        for (nj, &aij) in next.iter_mut().zip(row) {
            *nj += ai * aij;
        }
    }
}

/// Index and value of the largest entry (first on ties); `(0, -inf)` for an empty slice.
pub(crate) fn argmax(v: &[f64]) -> (usize, f64) {
    v.iter().copied().enumerate().fold(
        (0, f64::NEG_INFINITY),
        |acc, (i, x)| if x > acc.1 { (i, x) } else { acc },
    )
}

/// Rejects empty sequences and non-finite or implausibly large samples (|f| > [`MAX_ABS_FORCE_N`]).
pub(crate) fn check_sequence(index: usize, sequence: &[[f64; 2]]) -> Result<(), HirError> {
    if sequence.is_empty() {
        return Err(HirError::EmptySequence { index });
    }
    for (t, x) in sequence.iter().enumerate() {
        for (c, &v) in x.iter().enumerate() {
            if !v.is_finite() || v.abs() > MAX_ABS_FORCE_N {
                return Err(HirError::NonFiniteSample {
                    sequence: index,
                    sample: t,
                    component: c,
                    value: v,
                });
            }
        }
    }
    Ok(())
}

impl Default for GaussianHmm {
    /// A neutral 1-state model pointing straight ahead (useful only as a placeholder).
    fn default() -> Self {
        Self {
            pi: vec![1.0],
            transitions: vec![1.0],
            states: vec![HmmState {
                emission: Gaussian2::new([1.0, 0.0], Matrix2::identity(), "states[0]")
                    .expect("identity covariance is positive definite"),
                sector_angle_rad: 0.0,
            }],
            fan_half_angle_rad: DEFAULT_FAN_HALF_ANGLE_RAD,
            training: None,
            features: FeatureOptions::raw(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_state() -> GaussianHmm {
        GaussianHmm::new(
            vec![0.5, 0.5],
            vec![vec![0.9, 0.1], vec![0.2, 0.8]],
            vec![[10.0, 2.0], [10.0, -2.0]],
            vec![Matrix2::identity(); 2],
            DEFAULT_FAN_HALF_ANGLE_RAD,
        )
        .unwrap()
    }

    #[test]
    fn states_are_reordered_right_to_left_with_transitions_permuted() {
        let m = two_state();
        assert!(
            m.states()[0].emission.mean_n()[1] < 0.0,
            "state 0 is the rightmost"
        );
        assert!((m.transition(0, 0) - 0.8).abs() < 1e-12);
        assert!((m.transition(1, 1) - 0.9).abs() < 1e-12);
        assert!((m.transition(0, 1) - 0.2).abs() < 1e-12);
        assert!(m.sector_angle_rad(0).unwrap() < 0.0 && m.sector_angle_rad(1).unwrap() > 0.0);
        assert_eq!(m.sector_angle_rad(2), None);
    }

    #[test]
    fn forward_matches_brute_force_for_a_short_sequence() {
        let m = two_state();
        let obs = [[10.0, 1.0], [9.0, -1.5], [11.0, 2.5]];
        // Enumerate all 2^3 paths.
        let mut total = 0.0;
        for path in 0..8usize {
            let s: Vec<usize> = (0..3).map(|t| (path >> t) & 1).collect();
            let mut p = m.pi()[s[0]] * m.states()[s[0]].emission.log_pdf(obs[0]).exp();
            for t in 1..3 {
                p *= m.transition(s[t - 1], s[t]) * m.states()[s[t]].emission.log_pdf(obs[t]).exp();
            }
            total += p;
        }
        let ll = m.log_likelihood(&obs).unwrap();
        assert!((ll - total.ln()).abs() < 1e-10, "{ll} vs {}", total.ln());
    }

    #[test]
    fn long_sequences_and_outliers_do_not_underflow() {
        let m = two_state();
        let mut obs = vec![[10.0, 2.0]; 20_000];
        obs[500] = [40.0, 40.0];
        obs[501] = [-1e6, 1e6];
        let ll = m.log_likelihood(&obs).unwrap();
        assert!(ll.is_finite() && ll < 0.0, "{ll}");
        let (path, lp) = m.viterbi(&obs).unwrap();
        assert!(lp.is_finite());
        assert_eq!(path[0], 1);
    }

    #[test]
    fn invalid_parameters_are_rejected_with_the_field_named() {
        let e = GaussianHmm::new(
            vec![0.5, 0.6],
            vec![vec![1.0, 0.0], vec![0.0, 1.0]],
            vec![[1.0, 0.0]; 2],
            vec![Matrix2::identity(); 2],
            1.0,
        )
        .unwrap_err();
        assert!(e.to_string().contains("pi"), "{e}");
        let e = GaussianHmm::new(
            vec![0.5, 0.5],
            vec![vec![1.0, 0.0], vec![0.3, 0.3]],
            vec![[1.0, 0.0]; 2],
            vec![Matrix2::identity(); 2],
            1.0,
        )
        .unwrap_err();
        assert!(e.to_string().contains("transitions[1]"), "{e}");
        assert!(GaussianHmm::new(vec![], vec![], vec![], vec![], 1.0).is_err());
        let m = two_state();
        assert!(matches!(
            m.log_likelihood(&[]),
            Err(HirError::EmptySequence { .. })
        ));
        assert!(matches!(
            m.log_likelihood(&[[f64::NAN, 0.0]]),
            Err(HirError::NonFiniteSample {
                sample: 0,
                component: 0,
                ..
            })
        ));
    }
}
