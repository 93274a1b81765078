//! Online decoding of the 50 Hz force stream (paper Algorithm 1, lines 10-19, eqs. 13-14).
//!
//! Every sample [`OnlineDecoder::step`] does, without allocating:
//! 1. **Forward filter**: time update `p_j = sum_i alpha_i a_ij`, observation update
//!    `alpha_j ∝ b_j(o) p_j` (max-shifted, floored emissions as in training), giving the filtered
//!    posterior `P(i_t = j | o_1..o_t)`.
//! 2. **Online Viterbi**: `delta_t(j) = max_i [delta_{t-1}(i) + ln a_ij] + ln b_j(o_t)` (eq. 13, in
//!    log space, re-shifted to max 0 every sample) and the back-pointers `psi_t(j)` (eq. 14). The
//!    decoded state is `argmax_j delta_t(j)`, the end of the most likely path so far.
//! 0. **Features**: the raw force goes through the model's [`FeaturePipeline`] (push/no-push on
//!    the raw force, then the observation). A released stick clears the committed intention and
//!    the next push starts from the start distribution again.
//! 3. **Change detector**: a *candidate* is the decoded state of an observed sample when it differs
//!    from the committed intention and the force direction is not turning faster than
//!    [`DecoderOptions::max_turn_rate_rad_per_s`] (a hand in mid-turn passes through the sectors
//!    between its old and new direction: those are not intentions). It becomes the
//!    committed intention (an [`IntentionChange`] is emitted) once it has been the decoded state
//!    for [`DecoderOptions::dwell_samples`] consecutive observed samples and, at the firing
//!    sample, its filtered posterior is at least [`DecoderOptions::enter_posterior`] while the
//!    posterior of the committed intention is at most [`DecoderOptions::exit_posterior`]
//!    (hysteresis; a sample that misses them holds the firing back but keeps the count), and
//!    once the force directions of the candidate's samples lie, on average, beyond the midpoint
//!    between the committed and the candidate sector's centres by at least
//!    [`DecoderOptions::boundary_margin_rad`] (angular hysteresis; until then the candidate keeps
//!    counting). The very first commitment is emitted with `from: None`.
//!
//! The angular hysteresis (default 3 degrees) is for a hand whose direction drifts slowly by a
//! few degrees: with the paper's 8 sectors of 10 degrees every push lies within 5 degrees of a
//! boundary, and such a hand crosses it for longer than any dwell that keeps the latency low.
//! On the frozen held-out human-like fixture (`slave hir decode --boundary-margin-deg M`) a
//! margin of 0 / 2 / 3 / 4 degrees gives 25.2 / 16.1 / 7.5 / 4.0 false changes per minute,
//! 92.9 / 94.5 / 95.7 / 93.6 % settled committed accuracy, p90 latency 240 / 220 / 260 / 340 ms
//! and 2.5 / 4.5 / 4.0 / 10.1 % missed changes; the jump preset (seed 1002) keeps 99.5 %, p90
//! 140 ms, 0 false changes up to 4 degrees. In a live session a false change into a
//! neighbouring sector is a spurious replan.
//!
//! Why the posterior gates only the firing sample: the posterior of a candidate that is the
//! held Viterbi state dips below `enter_posterior` for a sample whenever the noisy direction
//! falls back towards the boundary, and restarting the dwell there delays a real change by up
//! to a dwell. Keeping the count, on the
//! training data (`slave hir generate --preset human --sequences 16 --samples 1500 --seed 1`, and
//! seed 2 with 20 sequences; not the fixture) false changes per minute fall from 6.62 / 6.50 to
//! 6.12 / 5.90 with settled accuracy 96.61 / 95.00 -> 96.70 / 95.44 %, missed 3 / 7 -> 4 / 6
//! changes, p90 latency 260 / 280 -> 240 / 280 ms; on five more human-like sets (seeds 3-7, 20 x
//! 1500 samples each) settled accuracy rises on all five (by 0.18-0.42 points), false changes
//! fall on four (by 0.3-0.5 per minute; +0.1 on one) and p90 latency is equal or lower; on the
//! adaptation test's original operator (seed 7002) false changes rise from 7.4 to 8.6 per
//! minute. With the margin at 0 it would add false changes instead (the margin is what holds
//! a drift back).
//!
//! Samples the pipeline does not observe (released, inside the deadband, non-finite, beyond
//! `MAX_ABS_FORCE_N`) carry no information about the sector: for them only the time update runs,
//! the candidate is cleared and no change fires.

use super::adapt::{AdaptOptions, AdaptStats, Adaptation};
use super::features::{Feature, FeatureOptions, FeaturePipeline};
use super::hmm::{argmax, predict, GaussianHmm};
use super::sectors::force_angle_rad;
use super::HirError;

/// Distribution of the intention at the first sample of a stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StartDistribution {
    /// Every sector equally likely. The default: a live stream starts at an arbitrary moment, and
    /// the model's `pi` (estimated from the first samples of a few training sequences) can be
    /// nearly zero for sectors that no training sequence started in.
    #[default]
    Uniform,
    /// The model's initial probabilities `pi` (the textbook HMM; matches batch decoding).
    ModelPi,
}

/// Options of the online decoder and its change detector.
#[derive(Debug, Clone, PartialEq)]
pub struct DecoderOptions {
    /// Distribution of the intention at the first sample (after `new` or `reset`).
    pub start: StartDistribution,
    /// Filtered posterior a new intention must reach (0..1).
    pub enter_posterior: f64,
    /// Filtered posterior the committed intention must have fallen to (0..1, <= enter).
    pub exit_posterior: f64,
    /// Consecutive samples the candidate must hold before the change fires (>= 1).
    pub dwell_samples: u32,
    /// Largest turn rate of the observed force direction at which a candidate counts, rad/s
    /// (infinite: no transition gate).
    pub max_turn_rate_rad_per_s: f64,
    /// Sample rate of the stream, Hz (turn rates).
    pub sample_rate_hz: f64,
    /// Angular hysteresis, rad (0: off): a candidate commits only once its samples' force
    /// directions lie, on average, farther from the committed sector's centre than the midpoint
    /// between the two sectors' centres plus this margin. A hand that drifts a few degrees
    /// around the boundary of two neighbouring sectors keeps its committed intention; a real
    /// change, which moves to the new sector's centre, passes at the dwell.
    pub boundary_margin_rad: f64,
    /// Online adaptation of A and B while decoding (paper Algorithm 1; [`super::adapt`]);
    /// `None`: the model stays as trained.
    pub adaptation: Option<AdaptOptions>,
}

impl Default for DecoderOptions {
    fn default() -> Self {
        Self {
            start: StartDistribution::Uniform,
            enter_posterior: 0.9,
            exit_posterior: 0.5,
            dwell_samples: 6,
            max_turn_rate_rad_per_s: f64::INFINITY,
            sample_rate_hz: 50.0,
            boundary_margin_rad: 3f64.to_radians(),
            adaptation: None,
        }
    }
}

impl DecoderOptions {
    /// Checks the option ranges.
    pub fn validate(&self) -> Result<(), HirError> {
        let bad = |name, value: f64, reason| {
            Err(HirError::InvalidOption {
                name,
                value: value.to_string(),
                reason,
            })
        };
        if !(self.enter_posterior > 0.0 && self.enter_posterior <= 1.0) {
            return bad("enter_posterior", self.enter_posterior, "must be in (0, 1]");
        }
        if !(self.exit_posterior >= 0.0 && self.exit_posterior <= self.enter_posterior) {
            return bad(
                "exit_posterior",
                self.exit_posterior,
                "must be in [0, enter_posterior]",
            );
        }
        if self.dwell_samples == 0 {
            return bad("dwell_samples", 0.0, "must be at least 1");
        }
        if self.max_turn_rate_rad_per_s.is_nan() || self.max_turn_rate_rad_per_s <= 0.0 {
            return bad(
                "max_turn_rate_rad_per_s",
                self.max_turn_rate_rad_per_s,
                "must be > 0 (infinite: off)",
            );
        }
        if !(self.boundary_margin_rad.is_finite() && self.boundary_margin_rad >= 0.0) {
            return bad(
                "boundary_margin_rad",
                self.boundary_margin_rad,
                "must be finite and >= 0",
            );
        }
        if !(self.sample_rate_hz.is_finite() && self.sample_rate_hz > 0.0) {
            return bad(
                "sample_rate_hz",
                self.sample_rate_hz,
                "must be finite and > 0",
            );
        }
        if let Some(a) = &self.adaptation {
            a.validate()?;
        }
        Ok(())
    }
}

/// A detected change of intention.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntentionChange {
    /// Previously committed sector (`None` for the first commitment after start or reset).
    pub from: Option<usize>,
    /// The new sector (= state index).
    pub to: usize,
    /// Sector angle of the new state (rad, left positive, relative to the vehicle heading).
    pub sector_angle_rad: f64,
    /// Index of the sample (since start or reset) at which the change fired.
    pub sample: u64,
}

/// The result of one decoder step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecodeStep {
    /// Decoded state (online Viterbi, eq. 13): the end state of the most likely path.
    pub state: usize,
    /// Sector angle of `state` (rad).
    pub sector_angle_rad: f64,
    /// Filtered posterior probability of `state`.
    pub posterior: f64,
    /// The intention currently committed by the change detector.
    pub intention: Option<usize>,
    /// Whether this sample was used as an observation (a push, finite).
    pub observed: bool,
    /// Whether the stick counts as pushed (the pipeline's push/no-push decision).
    pub pressed: bool,
    /// A change event, when one fired at this sample.
    pub change: Option<IntentionChange>,
}

/// A whole sequence decoded by [`OnlineDecoder::decode_sequence`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DecodedSequence {
    /// Viterbi state per sample.
    pub states: Vec<usize>,
    /// Committed intention per sample.
    pub committed: Vec<Option<usize>>,
    /// Posterior of the Viterbi state per sample.
    pub posteriors: Vec<f64>,
    /// Change events as `(sample index, new sector)`.
    pub events: Vec<(usize, usize)>,
}

/// Per-sample decoder over a fixed model. All buffers are allocated in [`OnlineDecoder::new`].
#[derive(Debug, Clone)]
pub struct OnlineDecoder {
    model: GaussianHmm,
    options: DecoderOptions,
    /// Transposed log transition matrix: `log_a_t[j * n + i] = ln a_ij` (contiguous per target j).
    log_a_t: Vec<f64>,
    start_p: Vec<f64>,
    log_start: Vec<f64>,
    alpha: Vec<f64>,
    scratch: Vec<f64>,
    emissions: Vec<f64>,
    log_emissions: Vec<f64>,
    delta: Vec<f64>,
    delta_next: Vec<f64>,
    psi: Vec<usize>,
    samples: u64,
    fresh: bool,
    pipeline: FeaturePipeline,
    last_angle_rad: Option<f64>,
    committed: Option<usize>,
    candidate: Option<usize>,
    candidate_count: u32,
    /// Sum over the candidate's samples of their angle from the committed sector's centre
    /// toward the candidate's, rad (angular hysteresis).
    candidate_angle_sum_rad: f64,
    /// Online adaptation, when [`DecoderOptions::adaptation`] is set.
    adaptation: Option<Box<Adaptation>>,
}

impl OnlineDecoder {
    /// Creates a decoder for `model` (cloned) with the given detector options and the model's
    /// feature pipeline.
    pub fn new(model: &GaussianHmm, options: DecoderOptions) -> Result<Self, HirError> {
        Self::with_features(model, options, *model.features())
    }

    /// Like [`OnlineDecoder::new`] with another feature pipeline (e.g. a different deadband).
    pub fn with_features(
        model: &GaussianHmm,
        options: DecoderOptions,
        features: FeatureOptions,
    ) -> Result<Self, HirError> {
        options.validate()?;
        let pipeline = FeaturePipeline::new(features)?;
        let n = model.n_states();
        let adaptation = match options.adaptation {
            Some(a) => Some(Box::new(Adaptation::new(model, a)?)),
            None => None,
        };
        let start = match options.start {
            StartDistribution::Uniform => vec![1.0 / n as f64; n],
            StartDistribution::ModelPi => model.pi().to_vec(),
        };
        Ok(Self {
            log_a_t: (0..n * n)
                .map(|k| model.transition(k % n, k / n).ln())
                .collect(),
            start_p: start.clone(),
            log_start: start.iter().map(|p| p.ln()).collect(),
            alpha: vec![0.0; n],
            scratch: vec![0.0; n],
            emissions: vec![0.0; n],
            log_emissions: vec![0.0; n],
            delta: vec![0.0; n],
            delta_next: vec![0.0; n],
            psi: vec![0; n],
            samples: 0,
            fresh: true,
            pipeline,
            last_angle_rad: None,
            committed: None,
            candidate: None,
            candidate_count: 0,
            candidate_angle_sum_rad: 0.0,
            adaptation,
            model: model.clone(),
            options,
        })
    }

    /// Forgets the stream (start of a new sequence); keeps the model (as adapted so far) and
    /// options.
    pub fn reset(&mut self) {
        if let Some(a) = self.adaptation.as_mut() {
            a.restart_stream();
        }
        self.samples = 0;
        self.fresh = true;
        self.pipeline.reset();
        self.last_angle_rad = None;
        self.committed = None;
        self.candidate = None;
        self.candidate_count = 0;
    }

    /// The model being decoded (as adapted so far, with adaptation on).
    pub fn model(&self) -> &GaussianHmm {
        &self.model
    }

    /// What the online adaptation has done, `None` with adaptation off.
    pub fn adaptation_stats(&self) -> Option<AdaptStats> {
        self.adaptation.as_ref().map(|a| a.stats())
    }

    /// Returns to the trained model and forgets what the adaptation learned (the stream is
    /// restarted too). Nothing happens with adaptation off.
    pub fn reset_adaptation(&mut self) {
        if let Some(a) = self.adaptation.as_mut() {
            a.reset(&mut self.model);
            self.rebuild_log_transitions(u64::MAX);
            self.reset();
        }
    }

    /// Recomputes `log_a_t` for the rows of A in the bit set `rows`.
    fn rebuild_log_transitions(&mut self, rows: u64) {
        let n = self.alpha.len();
        for i in (0..n).filter(|&i| rows & (1 << i) != 0) {
            for j in 0..n {
                self.log_a_t[j * n + i] = self.model.transition(i, j).ln();
            }
        }
    }

    /// Filtered posterior over all states after the last step.
    pub fn posterior(&self) -> &[f64] {
        &self.alpha
    }

    /// Back-pointers `psi_t(j)` of the last step (eq. 14).
    pub fn backpointers(&self) -> &[usize] {
        &self.psi
    }

    /// The committed intention, if any.
    pub fn intention(&self) -> Option<usize> {
        self.committed
    }

    /// Resets and decodes a whole recorded sequence of raw forces (offline tools and tests).
    pub fn decode_sequence(&mut self, forces_n: &[[f64; 2]]) -> DecodedSequence {
        self.reset();
        let mut out = DecodedSequence {
            states: Vec::with_capacity(forces_n.len()),
            committed: Vec::with_capacity(forces_n.len()),
            posteriors: Vec::with_capacity(forces_n.len()),
            events: Vec::new(),
        };
        for (t, f) in forces_n.iter().enumerate() {
            let s = self.step(f[0], f[1]);
            out.states.push(s.state);
            out.committed.push(s.intention);
            out.posteriors.push(s.posterior);
            if let Some(c) = s.change {
                out.events.push((t, c.to));
            }
        }
        out
    }

    /// The feature pipeline.
    pub fn features(&self) -> &FeatureOptions {
        self.pipeline.options()
    }

    /// Consumes one raw force sample (N). Never allocates.
    pub fn step(&mut self, f1_n: f64, f2_n: f64) -> DecodeStep {
        let n = self.alpha.len();
        let (observed, x) = match self.pipeline.step(f1_n, f2_n) {
            Feature::Observed(x) => (true, x),
            Feature::Hold => (false, [0.0; 2]),
            Feature::Released => {
                if let Some(a) = self.adaptation.as_mut() {
                    a.restart_stream();
                }
                self.committed = None;
                self.candidate = None;
                self.candidate_count = 0;
                self.last_angle_rad = None;
                self.fresh = true;
                (false, [0.0; 2])
            }
        };
        let angle_rad = if observed { force_angle_rad(x) } else { 0.0 };
        let turn_rate = if observed {
            let a = angle_rad;
            let rate = self
                .last_angle_rad
                .map_or(0.0, |l| wrap_pi(a - l).abs() * self.options.sample_rate_hz);
            self.last_angle_rad = Some(a);
            rate
        } else {
            0.0
        };
        let mut log_shift = 0.0;
        if observed {
            log_shift =
                self.model
                    .relative_log_emissions(x, &mut self.log_emissions, &mut self.emissions);
        } else {
            self.emissions.iter_mut().for_each(|e| *e = 1.0);
            self.log_emissions.iter_mut().for_each(|e| *e = 0.0);
        }
        let first = self.fresh;
        self.fresh = false;
        // Forward filter.
        if first {
            self.scratch.copy_from_slice(&self.start_p);
        } else {
            predict(
                &self.alpha,
                self.model.transitions_row_major(),
                &mut self.scratch,
            );
        }
        let mut c = 0.0;
        for (s, e) in self.scratch.iter_mut().zip(&self.emissions) {
            *s *= e;
            c += *s;
        }
        let inv_c = 1.0 / c;
        if let Some(a) = self.adaptation.as_mut() {
            if observed && !first {
                a.add_two_slice(&self.model, &self.alpha, &self.emissions, inv_c);
            }
        }
        for (a, s) in self.alpha.iter_mut().zip(&self.scratch) {
            *a = s * inv_c;
        }
        // Online Viterbi in log space.
        for j in 0..n {
            let lb = self.log_emissions[j];
            if first {
                self.delta_next[j] = self.log_start[j] + lb;
                self.psi[j] = j;
            } else {
                let col = &self.log_a_t[j * n..(j + 1) * n];
                let mut best = f64::NEG_INFINITY;
                let mut best_i = 0;
                for (i, (d, la)) in self.delta.iter().zip(col).enumerate() {
                    let v = d + la;
                    let better = v > best;
                    best = if better { v } else { best };
                    best_i = if better { i } else { best_i };
                }
                self.delta_next[j] = best + lb;
                self.psi[j] = best_i;
            }
        }
        let (state, top) = argmax(&self.delta_next);
        for (d, dn) in self.delta.iter_mut().zip(&self.delta_next) {
            *d = if top.is_finite() { dn - top } else { 0.0 };
        }
        let posterior = self.alpha[state];
        let turning = turn_rate > self.options.max_turn_rate_rad_per_s;
        let change = self.detect(observed && !turning, state, posterior, angle_rad);
        if self.adaptation.is_some() {
            self.adapt(observed, x, angle_rad, c.ln() + log_shift, state);
        }
        self.samples += 1;
        DecodeStep {
            state,
            sector_angle_rad: self.model.states()[state].sector_angle_rad,
            posterior,
            intention: self.committed,
            observed,
            pressed: self.pipeline.pressed(),
            change,
        }
    }

    /// One sample of online adaptation after the detector ran: score (rollback check), the
    /// emission at the lag (labelled by the online Viterbi state `state`), the transitions at
    /// their refresh.
    fn adapt(
        &mut self,
        observed: bool,
        x: [f64; 2],
        angle_rad: f64,
        ln_predictive: f64,
        state: usize,
    ) {
        let Some(a) = self.adaptation.as_mut() else {
            return;
        };
        if !observed {
            a.skip(&self.start_p);
            return;
        }
        let rolled_back = a.score(&mut self.model, &self.start_p, x, ln_predictive);
        a.push_observed(&mut self.model, x, angle_rad, state);
        let rows = a.refresh_transitions(&mut self.model);
        self.rebuild_log_transitions(if rolled_back { u64::MAX } else { rows });
    }

    /// Signed angle of `angle_rad` from the committed sector's centre toward the candidate
    /// `state`'s, and the angle it must reach on average (midpoint + margin); `None` without a
    /// committed intention or without a margin.
    fn toward_candidate(&self, state: usize, angle_rad: f64) -> Option<(f64, f64)> {
        let margin = self.options.boundary_margin_rad;
        let c = self.committed.filter(|_| margin > 0.0)?;
        // The directions of the emission means: the sector centres as trained, the operator's
        // own directions once adaptation has moved them.
        let states = self.model.states();
        let (to, from) = (
            force_angle_rad(states[state].emission.mean_n()),
            force_angle_rad(states[c].emission.mean_n()),
        );
        let gap = wrap_pi(to - from);
        let toward = wrap_pi(angle_rad - from) * gap.signum();
        Some((toward, 0.5 * gap.abs() + margin))
    }

    fn detect(
        &mut self,
        observed: bool,
        state: usize,
        posterior: f64,
        angle_rad: f64,
    ) -> Option<IntentionChange> {
        if !observed || Some(state) == self.committed {
            self.candidate = None;
            self.candidate_count = 0;
            return None;
        }
        let toward = self.toward_candidate(state, angle_rad);
        let step = toward.map_or(0.0, |(t, _)| t);
        if self.candidate == Some(state) {
            self.candidate_count += 1;
            self.candidate_angle_sum_rad += step;
        } else {
            self.candidate = Some(state);
            self.candidate_count = 1;
            self.candidate_angle_sum_rad = step;
        }
        // The posterior hysteresis gates the firing sample only: a candidate whose posterior
        // dips for a sample keeps its count and its angles.
        let committed_low = self
            .committed
            .is_none_or(|c| self.alpha[c] <= self.options.exit_posterior);
        if posterior < self.options.enter_posterior
            || !committed_low
            || self.candidate_count < self.options.dwell_samples
        {
            return None;
        }
        // Angular hysteresis: the candidate's samples must lie beyond the midpoint by the margin
        // on average; until then the candidate keeps counting.
        if let Some((_, needed)) = toward {
            if self.candidate_angle_sum_rad / f64::from(self.candidate_count) < needed {
                return None;
            }
        }
        let change = IntentionChange {
            from: self.committed,
            to: state,
            sector_angle_rad: self.model.states()[state].sector_angle_rad,
            sample: self.samples,
        };
        self.committed = Some(state);
        self.candidate = None;
        self.candidate_count = 0;
        Some(change)
    }
}

/// `a` wrapped into `[-pi, pi)`.
pub(crate) fn wrap_pi(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn start_distribution_decides_the_first_sample() {
        let model = GaussianHmm::new(
            vec![1.0, 0.0],
            vec![vec![0.99, 0.01], vec![0.01, 0.99]],
            vec![[10.0, -2.0], [10.0, 2.0]],
            vec![nalgebra::Matrix2::identity(); 2],
            crate::sectors::DEFAULT_FAN_HALF_ANGLE_RAD,
        )
        .unwrap();
        let first = |start| {
            let mut d = OnlineDecoder::new(
                &model,
                DecoderOptions {
                    start,
                    ..Default::default()
                },
            )
            .unwrap();
            d.step(10.0, 2.0).state
        };
        assert_eq!(first(StartDistribution::Uniform), 1);
        assert_eq!(
            first(StartDistribution::ModelPi),
            0,
            "pi = [1, 0] rules out state 1 at t = 0"
        );
    }

    /// A 15 N push at `deg` degrees (left positive).
    fn push(deg: f64) -> (f64, f64) {
        let a = deg.to_radians();
        (15.0 * a.cos(), 15.0 * a.sin())
    }

    /// A push that drifts just past the boundary into the neighbouring sector keeps the
    /// committed intention with the angular hysteresis and changes it without; a push to the
    /// neighbour's centre changes it either way, at the same sample.
    #[test]
    fn angular_hysteresis_holds_a_drift_across_the_boundary_not_a_real_change() {
        let model = GaussianHmm::shipped().unwrap();
        // 1 s at 5 degrees (the cruise sector's centre), then 1 s at `then_deg`; the sample of
        // the change away from the cruise sector, if any.
        let run = |margin_deg: f64, then_deg: f64| -> (Option<usize>, Option<u64>) {
            let mut d = OnlineDecoder::new(
                &model,
                DecoderOptions {
                    boundary_margin_rad: margin_deg.to_radians(),
                    ..Default::default()
                },
            )
            .unwrap();
            let mut cruise = None;
            let mut changed_at = None;
            for k in 0..100u64 {
                let (f1, f2) = push(if k < 50 { 5.0 } else { then_deg });
                let step = d.step(f1, f2);
                if k == 49 {
                    cruise = step.intention;
                }
                if k >= 50 && changed_at.is_none() && step.change.is_some() {
                    changed_at = Some(k);
                }
            }
            assert!(cruise.is_some(), "the cruise push commits");
            (d.intention().filter(|i| Some(*i) != cruise), changed_at)
        };
        // -1 degree: 1 degree past the boundary at 0, inside the 3-degree margin.
        assert_eq!(run(3.0, -1.0), (None, None));
        let (to, _) = run(0.0, -1.0);
        assert!(to.is_some(), "without the margin the drift is a change");
        // -5 degrees: the neighbour's centre.
        let (with, at_with) = run(3.0, -5.0);
        let (without, at_without) = run(0.0, -5.0);
        assert!(with.is_some() && with == without);
        assert_eq!(at_with, at_without);
        assert!(OnlineDecoder::new(
            &model,
            DecoderOptions {
                boundary_margin_rad: -0.1,
                ..Default::default()
            }
        )
        .is_err());
    }

    /// A candidate whose posterior dips below `enter_posterior` for one sample while its
    /// Viterbi state holds keeps its count: the change fires at the same sample as without the
    /// dip (the count restarting would delay it by a dwell).
    #[test]
    fn a_one_sample_posterior_dip_does_not_restart_the_dwell() {
        let model = GaussianHmm::shipped().unwrap();
        // 1 s at 5 degrees, then -5 degrees, with sample `dip_at` at `dip_deg`; returns the
        // sample of the change and, at the dip, the state and its posterior.
        let run = |dip_at: u64, dip_deg: f64| {
            let mut d = OnlineDecoder::new(&model, DecoderOptions::default()).unwrap();
            let (mut changed_at, mut at_dip) = (None, None);
            for k in 0..100u64 {
                let deg = match k {
                    _ if k == dip_at => dip_deg,
                    0..50 => 5.0,
                    _ => -5.0,
                };
                let (f1, f2) = push(deg);
                let step = d.step(f1, f2);
                if k == dip_at {
                    at_dip = Some((step.state, step.posterior));
                }
                if k >= 50 && changed_at.is_none() && step.change.is_some() {
                    changed_at = Some((k, step.state));
                }
            }
            (changed_at, at_dip)
        };
        let (plain, _) = run(u64::MAX, 0.0);
        let (plain_at, to) = plain.expect("the push to the neighbour's centre commits");
        // 2 degrees: 2 degrees short of the 3-degree margin past the boundary at 0.
        let (dipped, at_dip) = run(plain_at - 2, 2.0);
        let (state, posterior) = at_dip.unwrap();
        assert_eq!(state, to, "the Viterbi state holds through the dip");
        assert!(
            posterior < DecoderOptions::default().enter_posterior,
            "{posterior}"
        );
        assert_eq!(dipped, Some((plain_at, to)));
    }
}

#[cfg(test)]
mod adaptation_tests {
    use super::*;

    fn push(deg: f64) -> (f64, f64) {
        let a = deg.to_radians();
        (12.0 * a.cos(), 12.0 * a.sin())
    }

    /// A steady push 3 degrees left of a sector's trained direction moves that state's mean
    /// towards it, and only that state's.
    #[test]
    fn a_steady_biased_push_moves_its_state_towards_it() {
        let model = GaussianHmm::shipped().unwrap();
        let k = 3;
        let trained_deg = force_angle_rad(model.states()[k].emission.mean_n()).to_degrees();
        let target = trained_deg + 3.0;
        let mut d = OnlineDecoder::new(
            &model,
            DecoderOptions {
                adaptation: Some(AdaptOptions::default()),
                ..Default::default()
            },
        )
        .unwrap();
        for t in 0..2000 {
            // A deterministic +-1 degree wobble.
            let (f1, f2) = push(target + ((t % 7) as f64 - 3.0) / 3.0);
            d.step(f1, f2);
        }
        assert_eq!(d.intention(), Some(k));
        let adapted = d.model();
        let now = force_angle_rad(adapted.states()[k].emission.mean_n()).to_degrees();
        assert!(
            (now - target).abs() < 0.5,
            "state {k}: {trained_deg:.2} -> {now:.2}, operator {target:.2}"
        );
        for j in (0..model.n_states()).filter(|&j| j != k) {
            assert_eq!(
                adapted.states()[j],
                model.states()[j],
                "state {j} untouched"
            );
        }
        let st = d.adaptation_stats().unwrap();
        assert!(st.emission_updates > 1900, "{st:?}");
    }
}
