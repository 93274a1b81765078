//! Online adaptation of the model while the operator drives (paper Algorithm 1, lines 12-19:
//! "Time update ... and update A", "Observation ... and update B"): the emissions B and the
//! transitions A of the [`super::OnlineDecoder`]'s model follow the operator, guarded so that a
//! bad stretch of data cannot ruin the model. Off unless [`super::DecoderOptions::adaptation`] is
//! set; deterministic (no randomness); no allocation per sample (every buffer is allocated when
//! the decoder is built).
//!
//! **B (emissions), a hard E step at a fixed lag.** A sample updates the emission of its
//! online Viterbi state `j` (eq. 13) when three things hold: the state stayed `j` for
//! [`AdaptOptions::lag_samples`] observed samples after it (confirmed after the fact); the hand
//! held its direction over that window (the older and newer half differ by at most
//! [`AdaptOptions::max_turn_rad`]: a turning hand passes through the sectors between); and its
//! direction lies within a symmetric gate about state `j`'s current direction
//! ([`AdaptOptions::gate_fraction`] of the angle to the nearest other state), so that both tails
//! of the operator's spread are cut alike and a neighbour's samples stay out. With per-state
//! weight `W_j` (the trained model counts as [`AdaptOptions::prior_samples`], capped at
//! [`AdaptOptions::memory_samples`]: beyond it the statistics forget exponentially) and step
//! `eta = min(1 / W_j, max_step)`: `mu += eta (x - mu)`, `Sigma = (1 - eta) (Sigma + eta d d^T)`
//! with `d = x - mu_old` (the exponentially weighted mean and covariance).
//!
//! Why not the alternatives, measured on an operator biased by 3 degrees (`hir` tests of the
//! `operator-model` crate, seeds of their own): a soft E step with the filtered posterior moved
//! the middle states the wrong way (the sticky filter keeps the old state through a turn, and the
//! turns towards the side the bias leaves are the ones the detector commits late); the
//! detector's committed intention as the label did the same at first (its missed changes train
//! a state on its neighbour's direction) and made accuracy on the biased operator worse than no
//! adaptation for the first minute; the Viterbi state improves it from the first minute on.
//!
//! **A (transitions), online EM on the filtered two-slice posterior.** Every pair of consecutive
//! observed samples adds `xi(i, j) = alpha_{t-1}(i) a_ij b_j(o_t) / c_t` to a sum; every
//! [`AdaptOptions::transition_refresh_samples`] the rows move towards the sums' normalised
//! rows with the same weight rule (prior, memory, step cap).
//!
//! **Guards.** The covariance's eigenvalues stay within [`AdaptOptions::covariance_ratio`] of the
//! trained ones' range and above [`AdaptOptions::covariance_floor_n2`]; a mean stays within
//! [`AdaptOptions::max_mean_shift_fraction`] of half the distance from its trained mean to the
//! nearest other trained mean (a state never takes its neighbour's place: the sector it stands
//! for is the trained one). **Rollback**: the adapted model and the last accepted one both filter
//! the stream; each sample is scored by both *before* the adapted model learns from it (the
//! prequential log-likelihood `ln P(o_t | o_1..t-1)`, a held-out score). Every
//! [`AdaptOptions::check_samples`] observed samples, an adapted model that scored more than
//! [`AdaptOptions::rollback_nats_per_sample`] per sample below the accepted one is replaced by
//! it; otherwise it becomes the accepted one.
//!
//! Departure from the paper, ours: Algorithm 1 names the updates but not the estimator; B's E
//! step is the gated, lag-confirmed Viterbi state, not the state posterior.
//!
//! The change detector's angular hysteresis uses the directions of the (adapted) emission
//! means; the sector a state stands for (its `sector_angle_rad`, which the temporary goal uses)
//! is the trained one.

use nalgebra::Matrix2;

use super::hmm::{predict, GaussianHmm};
use super::online::wrap_pi;
use super::sectors::force_angle_rad;
use super::HirError;

/// Options of the online adaptation (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptOptions {
    /// Weight of the trained model per state, in samples of that state: the first
    /// `prior_samples` samples of a state move its mean about halfway to theirs.
    pub prior_samples: f64,
    /// Largest weight of a state, samples: older samples are forgotten exponentially with this
    /// time constant (in samples of that state).
    pub memory_samples: f64,
    /// Largest step of one sample (0..1].
    pub max_step: f64,
    /// Observed samples the online Viterbi state must hold after a sample before the sample
    /// trains that state's emission.
    pub lag_samples: usize,
    /// A sample counts only when the mean direction of the older and of the newer half of its
    /// lag window differ by at most this, rad (a hand in mid-turn passes through the sectors
    /// between its old and new direction).
    pub max_turn_rad: f64,
    /// A sample trains its state's emission only when its direction lies within
    /// this fraction of the angle to the nearest other trained state of the state's current
    /// direction (0..1].
    pub gate_fraction: f64,
    /// Update the emissions B.
    pub update_emissions: bool,
    /// Update the transitions A.
    pub update_transitions: bool,
    /// Observed samples between two updates of A.
    pub transition_refresh_samples: usize,
    /// Absolute floor of a covariance eigenvalue, N^2.
    pub covariance_floor_n2: f64,
    /// A covariance's eigenvalues stay within `[min / ratio, max * ratio]` of its trained ones.
    pub covariance_ratio: f64,
    /// A mean moves at most this fraction of half the distance from its trained mean to the
    /// nearest other trained mean (0..1).
    pub max_mean_shift_fraction: f64,
    /// Observed samples per rollback check.
    pub check_samples: usize,
    /// Rollback when the adapted model's prequential log-likelihood over a check window is
    /// below the accepted one's by more than this per sample, nats.
    pub rollback_nats_per_sample: f64,
}

impl Default for AdaptOptions {
    fn default() -> Self {
        Self {
            prior_samples: 50.0,
            memory_samples: 1000.0,
            max_step: 0.05,
            lag_samples: 15,
            max_turn_rad: 4f64.to_radians(),
            gate_fraction: 0.6,
            update_emissions: true,
            update_transitions: true,
            transition_refresh_samples: 50,
            covariance_floor_n2: 1e-3,
            covariance_ratio: 4.0,
            max_mean_shift_fraction: 0.8,
            check_samples: 250,
            rollback_nats_per_sample: 0.02,
        }
    }
}

impl AdaptOptions {
    /// Checks the option ranges; the error names the option.
    pub fn validate(&self) -> Result<(), HirError> {
        let bad = |name, value: String, reason| {
            Err(HirError::InvalidOption {
                name,
                value,
                reason,
            })
        };
        for (name, v) in [
            ("adaptation.prior_samples", self.prior_samples),
            ("adaptation.memory_samples", self.memory_samples),
            ("adaptation.covariance_floor_n2", self.covariance_floor_n2),
            ("adaptation.max_turn_rad", self.max_turn_rad),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(name, v.to_string(), "must be finite and > 0");
            }
        }
        if self.memory_samples < self.prior_samples {
            return bad(
                "adaptation.memory_samples",
                self.memory_samples.to_string(),
                "must be at least prior_samples",
            );
        }
        if !(self.max_step > 0.0 && self.max_step <= 1.0) {
            return bad(
                "adaptation.max_step",
                self.max_step.to_string(),
                "must be in (0, 1]",
            );
        }
        if !(self.gate_fraction > 0.0 && self.gate_fraction <= 1.0) {
            return bad(
                "adaptation.gate_fraction",
                self.gate_fraction.to_string(),
                "must be in (0, 1]",
            );
        }
        if !(self.max_mean_shift_fraction >= 0.0 && self.max_mean_shift_fraction <= 1.0) {
            return bad(
                "adaptation.max_mean_shift_fraction",
                self.max_mean_shift_fraction.to_string(),
                "must be in [0, 1]",
            );
        }
        if !(self.covariance_ratio.is_finite() && self.covariance_ratio >= 1.0) {
            return bad(
                "adaptation.covariance_ratio",
                self.covariance_ratio.to_string(),
                "must be finite and >= 1",
            );
        }
        if !(self.rollback_nats_per_sample.is_finite() && self.rollback_nats_per_sample >= 0.0) {
            return bad(
                "adaptation.rollback_nats_per_sample",
                self.rollback_nats_per_sample.to_string(),
                "must be finite and >= 0",
            );
        }
        for (name, v) in [
            (
                "adaptation.transition_refresh_samples",
                self.transition_refresh_samples,
            ),
            ("adaptation.check_samples", self.check_samples),
        ] {
            if v == 0 {
                return bad(name, v.to_string(), "must be at least 1");
            }
        }
        if self.lag_samples > 1000 {
            return bad(
                "adaptation.lag_samples",
                self.lag_samples.to_string(),
                "must be at most 1000",
            );
        }
        Ok(())
    }
}

/// What the adaptation has done since the decoder was built (or since
/// [`super::OnlineDecoder::reset_adaptation`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct AdaptStats {
    /// Samples that updated an emission.
    pub emission_updates: u64,
    /// Updates of A (each one refresh of every row with mass).
    pub transition_updates: u64,
    /// Rollback checks run.
    pub checks: u64,
    /// Checks that replaced the adapted model by the accepted one.
    pub rollbacks: u64,
    /// Prequential log-likelihood gain of the adapted over the accepted model in the last
    /// check window, nats per sample.
    pub last_gain_nats_per_sample: f64,
    /// Largest distance an adapted mean has reached from its trained mean since the adaptation
    /// started or the last rollback (a rollback restarts it at the restored model's), N.
    pub max_mean_shift_n: f64,
}

/// Filtered posterior below which a row's two-slice terms are not summed.
const MIN_ROW_MASS: f64 = 1e-6;

/// One entry of the lag ring.
#[derive(Debug, Clone, Copy, Default)]
struct Lagged {
    x: [f64; 2],
    /// Direction of the observation, rad.
    angle_rad: f64,
    /// Online Viterbi state at the sample.
    state: usize,
}

/// The adaptation state the decoder owns (allocated once).
#[derive(Debug, Clone)]
pub(crate) struct Adaptation {
    options: AdaptOptions,
    /// The trained model (trust region, eigenvalue range, reset).
    trained: GaussianHmm,
    /// The last accepted model (rollback target, reference filter).
    accepted: GaussianHmm,
    /// Per-state emission weights, samples; and the accepted model's.
    weights: Vec<f64>,
    accepted_weights: Vec<f64>,
    /// Per-row transition weights; and the accepted model's.
    row_weights: Vec<f64>,
    accepted_row_weights: Vec<f64>,
    /// Largest mean shift per state, N.
    max_shift_n: Vec<f64>,
    /// Angular gate per state, rad.
    gate_rad: Vec<f64>,
    /// Trained covariance eigenvalue range per state, N^2.
    eig_range: Vec<(f64, f64)>,
    /// Sum of the two-slice posteriors since the last update of A (row-major).
    xi_sum: Vec<f64>,
    xi_samples: usize,
    /// Reference (accepted-model) forward filter.
    ref_alpha: Vec<f64>,
    ref_scratch: Vec<f64>,
    ref_emissions: Vec<f64>,
    ref_fresh: bool,
    /// Prequential log-likelihoods of the current check window.
    ll_adapted: f64,
    ll_accepted: f64,
    window: usize,
    ring: Vec<Lagged>,
    ring_head: usize,
    ring_len: usize,
    stats: AdaptStats,
}

impl Adaptation {
    pub(crate) fn new(model: &GaussianHmm, options: AdaptOptions) -> Result<Self, HirError> {
        options.validate()?;
        let n = model.n_states();
        let means: Vec<[f64; 2]> = model.states().iter().map(|s| s.emission.mean_n()).collect();
        let angles: Vec<f64> = means.iter().map(|m| force_angle_rad(*m)).collect();
        // The smallest `dist(k, j)` over the other states `j` (infinite for a single state).
        let nearest = |k: usize, dist: &dyn Fn(usize) -> f64| {
            (0..n)
                .filter(|&j| j != k)
                .map(dist)
                .fold(f64::INFINITY, f64::min)
        };
        let max_shift_n = (0..n)
            .map(|k| {
                let d = nearest(k, &|j| {
                    (means[j][0] - means[k][0]).hypot(means[j][1] - means[k][1])
                });
                if d.is_finite() {
                    0.5 * d * options.max_mean_shift_fraction
                } else {
                    0.0
                }
            })
            .collect();
        let gate_rad = (0..n)
            .map(|k| {
                let d = nearest(k, &|j| wrap_pi(angles[j] - angles[k]).abs());
                if d.is_finite() {
                    d * options.gate_fraction
                } else {
                    std::f64::consts::PI
                }
            })
            .collect();
        let eig_range = model
            .states()
            .iter()
            .map(|s| {
                let (lo, hi) = eigenvalues(&s.emission.covariance_n2());
                (
                    (lo / options.covariance_ratio).max(options.covariance_floor_n2),
                    (hi * options.covariance_ratio).max(options.covariance_floor_n2),
                )
            })
            .collect();
        Ok(Self {
            options,
            trained: model.clone(),
            accepted: model.clone(),
            weights: vec![options.prior_samples; n],
            accepted_weights: vec![options.prior_samples; n],
            row_weights: vec![options.prior_samples; n],
            accepted_row_weights: vec![options.prior_samples; n],
            max_shift_n,
            gate_rad,
            eig_range,
            xi_sum: vec![0.0; n * n],
            xi_samples: 0,
            ref_alpha: vec![0.0; n],
            ref_scratch: vec![0.0; n],
            ref_emissions: vec![0.0; n],
            ref_fresh: true,
            ll_adapted: 0.0,
            ll_accepted: 0.0,
            window: 0,
            ring: vec![Lagged::default(); options.lag_samples + 1],
            ring_head: 0,
            ring_len: 0,
            stats: AdaptStats::default(),
        })
    }

    pub(crate) fn stats(&self) -> AdaptStats {
        self.stats
    }

    /// The stream restarts (new sequence, release): the filters and the lag ring restart, the
    /// learned parameters stay.
    pub(crate) fn restart_stream(&mut self) {
        self.ref_fresh = true;
        self.ring_len = 0;
    }

    /// A sample the pipeline does not observe (held inside the deadband): the reference filter
    /// runs its time update only, as the decoder's does.
    pub(crate) fn skip(&mut self, start_p: &[f64]) {
        self.ref_predict(start_p);
        self.ref_alpha.copy_from_slice(&self.ref_scratch);
    }

    /// The reference filter's time update into `ref_scratch` (`start_p` on a fresh stream).
    fn ref_predict(&mut self, start_p: &[f64]) {
        if self.ref_fresh {
            self.ref_scratch.copy_from_slice(start_p);
            self.ref_fresh = false;
        } else {
            predict(
                &self.ref_alpha,
                self.accepted.transitions_row_major(),
                &mut self.ref_scratch,
            );
        }
    }

    /// Back to the trained model: writes it into `model` and forgets everything learned.
    pub(crate) fn reset(&mut self, model: &mut GaussianHmm) {
        model.copy_parameters_from(&self.trained);
        self.accepted.copy_parameters_from(&self.trained);
        let w = self.options.prior_samples;
        for v in [
            &mut self.weights,
            &mut self.accepted_weights,
            &mut self.row_weights,
            &mut self.accepted_row_weights,
        ] {
            v.iter_mut().for_each(|x| *x = w);
        }
        self.xi_sum.iter_mut().for_each(|x| *x = 0.0);
        self.xi_samples = 0;
        self.ll_adapted = 0.0;
        self.ll_accepted = 0.0;
        self.window = 0;
        self.stats = AdaptStats::default();
        self.restart_stream();
    }

    /// Adds sample `t`'s two-slice posterior `xi(i, j) = alpha_{t-1}(i) a_ij b_j / c` to the
    /// transition sums (`alpha_prev` the filtered posterior before the sample, `emissions` the
    /// relative emissions, `inv_c` the inverse of their normaliser).
    pub(crate) fn add_two_slice(
        &mut self,
        model: &GaussianHmm,
        alpha_prev: &[f64],
        emissions: &[f64],
        inv_c: f64,
    ) {
        if !self.options.update_transitions {
            return;
        }
        let n = alpha_prev.len();
        let a = model.transitions_row_major();
        for (i, &ai) in alpha_prev.iter().enumerate() {
            // A row the filter gives (almost) no mass adds (almost) nothing: the posterior of a
            // held push sits on one or two states, so most rows are skipped.
            if ai < MIN_ROW_MASS {
                continue;
            }
            let w = ai * inv_c;
            let row = &a[i * n..(i + 1) * n];
            let sum = &mut self.xi_sum[i * n..(i + 1) * n];
            for ((s, &aij), &bj) in sum.iter_mut().zip(row).zip(emissions) {
                *s += w * aij * bj;
            }
        }
        self.xi_samples += 1;
    }

    /// Scores an observed sample `x` under the accepted model (reference filter) beside the
    /// adapted model's prequential log-likelihood `ll_adapted`, and runs the rollback check at
    /// the end of a window. Returns `true` when the adapted model was rolled back (the caller
    /// rebuilds what it derives from the model).
    pub(crate) fn score(
        &mut self,
        model: &mut GaussianHmm,
        start_p: &[f64],
        x: [f64; 2],
        ll_adapted: f64,
    ) -> bool {
        let m = self.accepted.relative_emissions(x, &mut self.ref_emissions);
        self.ref_predict(start_p);
        let mut c = 0.0;
        for (s, e) in self.ref_scratch.iter_mut().zip(&self.ref_emissions) {
            *s *= e;
            c += *s;
        }
        for (a, s) in self.ref_alpha.iter_mut().zip(&self.ref_scratch) {
            *a = s / c;
        }
        if c.is_finite() && c > 0.0 && ll_adapted.is_finite() {
            self.ll_accepted += c.ln() + m;
            self.ll_adapted += ll_adapted;
            self.window += 1;
        }
        if self.window < self.options.check_samples {
            return false;
        }
        let gain = (self.ll_adapted - self.ll_accepted) / self.window as f64;
        self.stats.checks += 1;
        self.stats.last_gain_nats_per_sample = gain;
        self.ll_adapted = 0.0;
        self.ll_accepted = 0.0;
        self.window = 0;
        if gain < -self.options.rollback_nats_per_sample {
            self.stats.rollbacks += 1;
            model.copy_parameters_from(&self.accepted);
            self.weights.copy_from_slice(&self.accepted_weights);
            self.row_weights.copy_from_slice(&self.accepted_row_weights);
            self.xi_sum.iter_mut().for_each(|v| *v = 0.0);
            self.xi_samples = 0;
            self.stats.max_mean_shift_n = self.max_shift_now(model);
            true
        } else {
            self.accepted.copy_parameters_from(model);
            self.accepted_weights.copy_from_slice(&self.weights);
            self.accepted_row_weights.copy_from_slice(&self.row_weights);
            false
        }
    }

    /// Every `transition_refresh_samples` two-slice samples, moves the rows of A towards the
    /// normalised sums. Returns the rows changed as a bit set (`u64`: at most 64 states).
    pub(crate) fn refresh_transitions(&mut self, model: &mut GaussianHmm) -> u64 {
        if !self.options.update_transitions
            || self.xi_samples < self.options.transition_refresh_samples
        {
            return 0;
        }
        let n = model.n_states();
        let mut changed = 0u64;
        for i in 0..n {
            let sum = &mut self.xi_sum[i * n..(i + 1) * n];
            let mass: f64 = sum.iter().sum();
            if mass.is_finite() && mass > 1e-9 {
                let w = (self.row_weights[i] + mass).min(self.options.memory_samples);
                let eta = (mass / w).min(self.options.max_step * mass).min(1.0);
                self.row_weights[i] = w;
                let row = model.transition_row_mut(i);
                let mut total = 0.0;
                for (a, s) in row.iter_mut().zip(sum.iter()) {
                    *a = (1.0 - eta) * *a + eta * s / mass;
                    total += *a;
                }
                if total.is_finite() && total > 0.0 {
                    row.iter_mut().for_each(|a| *a /= total);
                    changed |= 1 << i;
                }
            }
            sum.iter_mut().for_each(|v| *v = 0.0);
        }
        self.xi_samples = 0;
        if changed != 0 {
            self.stats.transition_updates += 1;
        }
        changed
    }

    /// Pushes an observed sample, its direction and its online Viterbi state into the lag ring;
    /// when the oldest sample's state has held for `lag_samples` samples since, the hand held
    /// its direction and the sample lies within the state's gate, the sample updates that
    /// state's emission.
    pub(crate) fn push_observed(
        &mut self,
        model: &mut GaussianHmm,
        x: [f64; 2],
        angle_rad: f64,
        state: usize,
    ) {
        if !self.options.update_emissions {
            return;
        }
        let cap = self.ring.len();
        let slot = (self.ring_head + self.ring_len) % cap;
        self.ring[slot] = Lagged {
            x,
            angle_rad,
            state,
        };
        if self.ring_len < cap {
            self.ring_len += 1;
        } else {
            self.ring_head = (self.ring_head + 1) % cap;
        }
        if self.ring_len < cap {
            return;
        }
        let head = self.ring_head;
        let oldest = self.ring[head];
        if self.ring.iter().any(|e| e.state != oldest.state) {
            return;
        }
        // The hand holds its direction: the older and the newer half of the window point the
        // same way (a turn, which the detector may commit late, stays out).
        let half = cap / 2;
        let (mut older, mut newer) = (0.0, 0.0);
        for i in 0..cap {
            let a = wrap_once(self.ring[(head + i) % cap].angle_rad - oldest.angle_rad);
            if i < half {
                older += a;
            } else if i >= cap - half {
                newer += a;
            }
        }
        if half > 0 && ((newer - older) / half as f64).abs() > self.options.max_turn_rad {
            return;
        }
        // A symmetric gate about the state's current direction: a sample of a change the
        // detector missed (a neighbour's direction) stays out, and both tails of the operator's
        // own spread are cut alike, so the mean is not pulled either way.
        let k = oldest.state;
        let Some(state) = model.states().get(k) else {
            return;
        };
        let mean_angle = force_angle_rad(state.emission.mean_n());
        if wrap_pi(oldest.angle_rad - mean_angle).abs() > self.gate_rad[k] {
            return;
        }
        self.update_emission(model, k, oldest.x);
    }

    /// One sample `x` for state `k`'s emission.
    fn update_emission(&mut self, model: &mut GaussianHmm, k: usize, x: [f64; 2]) {
        let Some(state) = model.states().get(k) else {
            return;
        };
        let mu = state.emission.mean_n();
        let sigma = state.emission.covariance_n2();
        let w = (self.weights[k] + 1.0).min(self.options.memory_samples);
        let eta = (1.0 / w).min(self.options.max_step);
        let d = [x[0] - mu[0], x[1] - mu[1]];
        let mut mean = [mu[0] + eta * d[0], mu[1] + eta * d[1]];
        // Trust region around the trained mean.
        let t = self.trained.states()[k].emission.mean_n();
        let (dx, dy) = (mean[0] - t[0], mean[1] - t[1]);
        let r = dx.hypot(dy);
        let r_max = self.max_shift_n[k];
        if r > r_max {
            let s = if r > 0.0 { r_max / r } else { 0.0 };
            mean = [t[0] + dx * s, t[1] + dy * s];
        }
        let outer = Matrix2::new(d[0] * d[0], d[0] * d[1], d[0] * d[1], d[1] * d[1]);
        let cov = clamp_eigenvalues((sigma + outer * eta) * (1.0 - eta), self.eig_range[k]);
        if model.set_emission(k, mean, cov) {
            self.weights[k] = w;
            self.stats.emission_updates += 1;
            let shift = (mean[0] - t[0]).hypot(mean[1] - t[1]);
            self.stats.max_mean_shift_n = self.stats.max_mean_shift_n.max(shift);
        }
    }

    fn max_shift_now(&self, model: &GaussianHmm) -> f64 {
        model
            .states()
            .iter()
            .zip(self.trained.states())
            .map(|(a, t)| {
                let (p, q) = (a.emission.mean_n(), t.emission.mean_n());
                (p[0] - q[0]).hypot(p[1] - q[1])
            })
            .fold(0.0, f64::max)
    }
}

/// The difference `d` of two angles in `[-pi, pi)` wrapped into `[-pi, pi)` (one step is
/// enough; cheaper than `wrap_pi`'s remainder in the per-sample window scan).
#[inline]
fn wrap_once(d: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if d >= PI {
        d - TAU
    } else if d < -PI {
        d + TAU
    } else {
        d
    }
}

/// Eigenvalues `(smallest, largest)` of a symmetric 2x2 matrix.
fn eigenvalues(m: &Matrix2<f64>) -> (f64, f64) {
    let (a, b, c) = (m[(0, 0)], m[(0, 1)], m[(1, 1)]);
    let mid = 0.5 * (a + c);
    let rad = (0.25 * (a - c) * (a - c) + b * b).sqrt();
    (mid - rad, mid + rad)
}

/// The symmetric 2x2 `m` with its eigenvalues clamped into `[lo, hi]` (eigenvectors kept).
fn clamp_eigenvalues(m: Matrix2<f64>, (lo, hi): (f64, f64)) -> Matrix2<f64> {
    let (a, b, c) = (m[(0, 0)], m[(0, 1)], m[(1, 1)]);
    let (l1, l2) = eigenvalues(&m);
    let (c1, c2) = (l1.clamp(lo, hi), l2.clamp(lo, hi));
    if c1 == l1 && c2 == l2 {
        return Matrix2::new(a, b, b, c);
    }
    // Unit eigenvector of the largest eigenvalue.
    let (vx, vy) = if b.abs() > 1e-300 {
        (l2 - c, b)
    } else if a >= c {
        (1.0, 0.0)
    } else {
        (0.0, 1.0)
    };
    let norm = vx.hypot(vy);
    let (ux, uy) = (vx / norm, vy / norm);
    // m = c2 u u^T + c1 (I - u u^T).
    Matrix2::new(
        c1 + (c2 - c1) * ux * ux,
        (c2 - c1) * ux * uy,
        (c2 - c1) * ux * uy,
        c1 + (c2 - c1) * uy * uy,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eigenvalue_clamp_keeps_the_eigenvectors() {
        let m = Matrix2::new(2.0, 0.9, 0.9, 1.0);
        let (lo, hi) = eigenvalues(&m);
        let clamped = clamp_eigenvalues(m, (lo, hi));
        assert!((clamped - m).norm() < 1e-12);
        let c = clamp_eigenvalues(m, (0.6, 1.5));
        let (l1, l2) = eigenvalues(&c);
        assert!(
            (l1 - 0.6).abs() < 1e-12 && (l2 - 1.5).abs() < 1e-12,
            "{l1} {l2}"
        );
        // The largest eigenvector is unchanged.
        let e = m.symmetric_eigen();
        let k = if e.eigenvalues[0] > e.eigenvalues[1] {
            0
        } else {
            1
        };
        let u = e.eigenvectors.column(k);
        let cu = c * u;
        assert!((cu - u * 1.5).norm() < 1e-9);
    }

    /// A check window in which the adapted model predicted the stream worse than the accepted
    /// one rolls it back to the accepted one; a window in which it did as well makes it the
    /// accepted one (the next rollback returns there).
    #[test]
    fn a_worse_window_rolls_back_and_a_better_one_is_accepted() {
        let trained = GaussianHmm::shipped().unwrap();
        let options = AdaptOptions {
            check_samples: 10,
            ..Default::default()
        };
        let mut a = Adaptation::new(&trained, options).unwrap();
        let mut model = trained.clone();
        let start = vec![1.0 / 8.0; 8];
        let x = trained.states()[3].emission.mean_n();
        let nudge = [x[0], x[1] + 0.3];
        // The adapted model learns something, then predicts far worse than the accepted one.
        a.update_emission(&mut model, 3, nudge);
        assert_ne!(model, trained);
        let worse: Vec<bool> = (0..10)
            .map(|_| a.score(&mut model, &start, x, -50.0))
            .collect();
        assert_eq!(
            worse.iter().filter(|r| **r).count(),
            1,
            "one check, one rollback"
        );
        assert!(worse[9]);
        assert_eq!(
            model, trained,
            "rolled back to the accepted (trained) model"
        );
        assert_eq!(a.stats().rollbacks, 1);
        // Learns again and predicts as well as the accepted model: accepted.
        a.update_emission(&mut model, 3, nudge);
        let learned = model.clone();
        for _ in 0..10 {
            assert!(!a.score(&mut model, &start, x, 10.0));
        }
        assert_eq!(model, learned);
        assert_eq!(a.stats().checks, 2);
        assert!(a.stats().last_gain_nats_per_sample > 0.0);
        // A later bad window returns to the learned model, not to the trained one.
        a.update_emission(&mut model, 3, [x[0], x[1] - 0.5]);
        for _ in 0..10 {
            a.score(&mut model, &start, x, -50.0);
        }
        assert_eq!(model, learned);
        assert_eq!(a.stats().rollbacks, 2);
    }

    /// The trust region: however far the samples lie, a mean stays within its bound of the
    /// trained mean, and the covariance within its eigenvalue range.
    #[test]
    fn a_mean_never_leaves_its_trust_region() {
        let trained = GaussianHmm::shipped().unwrap();
        let mut a = Adaptation::new(&trained, AdaptOptions::default()).unwrap();
        let mut model = trained.clone();
        let t = trained.states()[4].emission.mean_n();
        let far = trained.states()[6].emission.mean_n();
        for _ in 0..5000 {
            a.update_emission(&mut model, 4, far);
        }
        let m = model.states()[4].emission.mean_n();
        let shift = (m[0] - t[0]).hypot(m[1] - t[1]);
        assert!(
            shift <= a.max_shift_n[4] + 1e-9,
            "{shift} > {}",
            a.max_shift_n[4]
        );
        assert!(shift > 0.9 * a.max_shift_n[4], "it did move: {shift}");
        let (lo, hi) = eigenvalues(&model.states()[4].emission.covariance_n2());
        let (min, max) = a.eig_range[4];
        assert!(
            lo >= min - 1e-12 && hi <= max + 1e-12,
            "{lo} {hi} vs {min} {max}"
        );
        assert_eq!(
            model.states()[4].sector_angle_rad,
            trained.states()[4].sector_angle_rad
        );
    }

    #[test]
    fn invalid_options_name_the_option() {
        let e = AdaptOptions {
            max_step: 0.0,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().contains("adaptation.max_step"), "{e}");
        assert!(AdaptOptions {
            memory_samples: 10.0,
            prior_samples: 20.0,
            ..Default::default()
        }
        .validate()
        .is_err());
        assert!(AdaptOptions {
            check_samples: 0,
            ..Default::default()
        }
        .validate()
        .is_err());
        assert!(AdaptOptions::default().validate().is_ok());
    }
}
