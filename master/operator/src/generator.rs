//! Synthetic operator: force sequences from an N-sector intention model with ground-truth labels,
//! in two presets ([`GeneratorPreset`]):
//!
//! - **human** ([`HumanOptions`], [`generate_human`]): the human-like hand of [`crate::hand`] (the
//!   one the scripted operator uses) driven by an intention process with a minimum dwell,
//!   neighbour-biased sector changes, a push magnitude that varies from segment to segment, and
//!   pauses with the stick released (label [`NO_INTENTION`]). The label is the sector the operator
//!   wants, from the moment it decides (the start of the hand's transition).
//! - **jump** ([`GeneratorOptions`], [`generate`]): the model-class data below.
//!
//! The jump preset:
//! The intention is a Markov chain over the equal-width sectors of the fan (sticky: each 20 ms
//! sample it switches with probability `1 / (mean_dwell_s * sample_rate_hz)` to a uniformly chosen
//! other sector). In sector `k` the operator pushes along the sector's centre ray at
//! `force_magnitude_n`, with independent Gaussian noise along the ray (`radial_sigma_n`) and across
//! it (`tangential_sigma_n`). With `transition_s = 0` the data are exactly a Gaussian HMM, whose
//! parameters [`true_model`] returns. With `transition_s > 0` the push direction sweeps linearly from
//! the old to the new ray over that time after a switch (a human does not jump), while the label
//! switches at the start of the sweep, so the generated data are harder than the model.
//! Deterministic for a seed (ChaCha8).

use hir::csv_io::LabelledSequence;
use hir::hmm::{GaussianHmm, MAX_STATES};
use hir::sectors::{sector_centre_rad, DEFAULT_FAN_HALF_ANGLE_RAD, NO_INTENTION};
use hir::HirError;
use nalgebra::Matrix2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::hand::{Hand, HandParams, HandTarget};

/// Parameters of the synthetic operator.
#[derive(Debug, Clone, PartialEq)]
pub struct GeneratorOptions {
    /// Number of sequences.
    pub n_sequences: usize,
    /// Samples per sequence.
    pub samples_per_sequence: usize,
    /// Sample rate (Hz).
    pub sample_rate_hz: f64,
    /// Number of intention sectors.
    pub n_sectors: usize,
    /// Half angle of the fan (rad).
    pub fan_half_angle_rad: f64,
    /// Nominal push magnitude (N).
    pub force_magnitude_n: f64,
    /// Noise standard deviation along the push direction (N).
    pub radial_sigma_n: f64,
    /// Noise standard deviation across the push direction (N).
    pub tangential_sigma_n: f64,
    /// Mean time an intention is held (s).
    pub mean_dwell_s: f64,
    /// Duration of the direction sweep after a switch (s); 0 = jump.
    pub transition_s: f64,
}

impl Default for GeneratorOptions {
    fn default() -> Self {
        Self {
            n_sequences: 8,
            samples_per_sequence: 1500,
            sample_rate_hz: 50.0,
            n_sectors: 8,
            fan_half_angle_rad: DEFAULT_FAN_HALF_ANGLE_RAD,
            force_magnitude_n: 10.0,
            radial_sigma_n: 1.0,
            tangential_sigma_n: 0.5,
            mean_dwell_s: 2.0,
            transition_s: 0.0,
        }
    }
}

impl GeneratorOptions {
    /// Checks every field; errors name the field and value.
    pub fn validate(&self) -> Result<(), HirError> {
        let bad = |name, value: String, reason| {
            Err(HirError::InvalidOption {
                name,
                value,
                reason,
            })
        };
        if self.n_sectors == 0 || self.n_sectors > MAX_STATES {
            return bad("n_sectors", self.n_sectors.to_string(), "must be in 1..=64");
        }
        let positive = [
            ("sample_rate_hz", self.sample_rate_hz),
            ("fan_half_angle_rad", self.fan_half_angle_rad),
            ("force_magnitude_n", self.force_magnitude_n),
            ("radial_sigma_n", self.radial_sigma_n),
            ("tangential_sigma_n", self.tangential_sigma_n),
            ("mean_dwell_s", self.mean_dwell_s),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(name, v.to_string(), "must be finite and > 0");
            }
        }
        if !(self.transition_s.is_finite() && self.transition_s >= 0.0) {
            return bad(
                "transition_s",
                self.transition_s.to_string(),
                "must be finite and >= 0",
            );
        }
        if self.switch_probability() > 1.0 {
            return bad(
                "mean_dwell_s",
                self.mean_dwell_s.to_string(),
                "must be at least one sample period",
            );
        }
        Ok(())
    }

    /// The noise-free force of an operator holding sector `k`: `force_magnitude_n` along the
    /// sector's centre ray (for scripted operators that should match this model).
    pub fn nominal_force_n(&self, k: usize) -> [f64; 2] {
        let (s, c) = sector_centre_rad(k, self.n_sectors, self.fan_half_angle_rad).sin_cos();
        [self.force_magnitude_n * c, self.force_magnitude_n * s]
    }

    /// Per-sample probability of leaving the current sector.
    pub fn switch_probability(&self) -> f64 {
        if self.n_sectors <= 1 {
            return 0.0;
        }
        1.0 / (self.mean_dwell_s * self.sample_rate_hz)
    }
}

/// The HMM the generator samples from when `transition_s = 0` (uniform initial sector).
pub fn true_model(options: &GeneratorOptions) -> Result<GaussianHmm, HirError> {
    options.validate()?;
    let n = options.n_sectors;
    let p = options.switch_probability();
    let transitions = (0..n)
        .map(|i| {
            (0..n)
                .map(|j| if i == j { 1.0 - p } else { p / (n - 1) as f64 })
                .collect()
        })
        .collect();
    let mut means = Vec::with_capacity(n);
    let mut covs = Vec::with_capacity(n);
    for k in 0..n {
        let th = sector_centre_rad(k, n, options.fan_half_angle_rad);
        let (s, c) = th.sin_cos();
        means.push([options.force_magnitude_n * c, options.force_magnitude_n * s]);
        let rot = Matrix2::new(c, -s, s, c);
        let d = Matrix2::new(
            options.radial_sigma_n.powi(2),
            0.0,
            0.0,
            options.tangential_sigma_n.powi(2),
        );
        let cov = rot * d * rot.transpose();
        covs.push(Matrix2::new(
            cov[(0, 0)],
            cov[(0, 1)],
            cov[(0, 1)],
            cov[(1, 1)],
        ));
    }
    GaussianHmm::new(
        vec![1.0 / n as f64; n],
        transitions,
        means,
        covs,
        options.fan_half_angle_rad,
    )
}

/// Generates `options.n_sequences` labelled sequences, deterministic for `seed`.
pub fn generate(options: &GeneratorOptions, seed: u64) -> Result<Vec<LabelledSequence>, HirError> {
    options.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = options.n_sectors;
    let p = options.switch_probability();
    let dt = 1.0 / options.sample_rate_hz;
    let sweep_samples = (options.transition_s * options.sample_rate_hz).round() as usize;
    let centre = |k: usize| sector_centre_rad(k, n, options.fan_half_angle_rad);
    let mut out = Vec::with_capacity(options.n_sequences);
    for seq_id in 0..options.n_sequences {
        let len = options.samples_per_sequence;
        let mut seq = LabelledSequence {
            seq_id: seq_id as u64,
            t_s: Vec::with_capacity(len),
            forces_n: Vec::with_capacity(len),
            labels: Vec::with_capacity(len),
        };
        let mut sector = rng.random_range(0..n);
        let mut from_angle = centre(sector);
        let mut since_switch = usize::MAX;
        for t in 0..len {
            if t > 0 && rng.random::<f64>() < p {
                from_angle = current_angle(from_angle, centre(sector), since_switch, sweep_samples);
                let other = rng.random_range(0..n - 1);
                sector = if other >= sector { other + 1 } else { other };
                since_switch = 0;
            }
            let th = current_angle(from_angle, centre(sector), since_switch, sweep_samples);
            since_switch = since_switch.saturating_add(1);
            let nr: f64 = StandardNormal.sample(&mut rng);
            let nt: f64 = StandardNormal.sample(&mut rng);
            let r = options.force_magnitude_n + options.radial_sigma_n * nr;
            let tang = options.tangential_sigma_n * nt;
            let (s, c) = th.sin_cos();
            seq.forces_n.push([r * c - tang * s, r * s + tang * c]);
            seq.labels.push(sector);
            seq.t_s.push(t as f64 * dt);
        }
        out.push(seq);
    }
    Ok(out)
}

/// A generator preset with its options.
#[derive(Debug, Clone, PartialEq)]
pub enum GeneratorPreset {
    /// Human-like hand and intention process.
    Human(Box<HumanOptions>),
    /// Jumps between sectors at a constant push with white noise (a Gaussian HMM exactly).
    Jump(GeneratorOptions),
}

impl GeneratorPreset {
    /// Generates the preset's sequences, deterministic for `seed`.
    pub fn generate(&self, seed: u64) -> Result<Vec<LabelledSequence>, HirError> {
        match self {
            Self::Human(o) => generate_human(o.as_ref(), seed),
            Self::Jump(o) => generate(o, seed),
        }
    }
}

/// Parameters of the human-like preset (see the module doc; the hand's own parameters and their
/// sources are in [`HandParams`]).
#[derive(Debug, Clone, PartialEq)]
pub struct HumanOptions {
    /// Number of sequences.
    pub n_sequences: usize,
    /// Samples per sequence.
    pub samples_per_sequence: usize,
    /// Sample rate, Hz (the paper samples the force at 50 Hz).
    pub sample_rate_hz: f64,
    /// Number of intention sectors (paper: 8).
    pub n_sectors: usize,
    /// Half angle of the intention fan, rad (paper: 40 degrees).
    pub fan_half_angle_rad: f64,
    /// Push magnitude range, N: 30-80 % of the 20 N full scale (`shared::force_scale`), the range
    /// of the independent human-like data the intention recognition was checked against (7-16 N).
    pub push_n: (f64, f64),
    /// Standard deviation of the change of push magnitude from one segment to the next, N (the
    /// push follows the speed the operator wants, which changes gradually).
    pub push_step_n: f64,
    /// Shortest time an intention is held, s (a steering decision is held at least as long as the
    /// vehicle needs to respond; the scripted operator holds 1.2 s).
    pub min_dwell_s: f64,
    /// Mean of the exponential extra hold on top of the minimum, s.
    pub mean_extra_dwell_s: f64,
    /// Probability that the next sector is a neighbour (+-1): corrections are mostly small.
    pub neighbour_probability: f64,
    /// Probability that it is two sectors away (the rest: uniformly further).
    pub second_neighbour_probability: f64,
    /// Probability that the operator lets go after a segment.
    pub pause_probability: f64,
    /// Pause length range, s.
    pub pause_s: (f64, f64),
    /// The hand.
    pub hand: HandParams,
}

impl Default for HumanOptions {
    fn default() -> Self {
        Self {
            n_sequences: 8,
            samples_per_sequence: 1500,
            sample_rate_hz: 50.0,
            n_sectors: 8,
            fan_half_angle_rad: DEFAULT_FAN_HALF_ANGLE_RAD,
            push_n: (6.0, 16.0),
            push_step_n: 3.0,
            min_dwell_s: 1.0,
            mean_extra_dwell_s: 2.0,
            neighbour_probability: 0.6,
            second_neighbour_probability: 0.25,
            pause_probability: 0.1,
            pause_s: (0.5, 2.5),
            hand: HandParams::default(),
        }
    }
}

impl HumanOptions {
    /// Checks every field; errors name the field and value.
    pub fn validate(&self) -> Result<(), HirError> {
        let bad = |name, value: String, reason| {
            Err(HirError::InvalidOption {
                name,
                value,
                reason,
            })
        };
        if self.n_sectors == 0 || self.n_sectors > MAX_STATES {
            return bad("n_sectors", self.n_sectors.to_string(), "must be in 1..=64");
        }
        for (name, v) in [
            ("sample_rate_hz", self.sample_rate_hz),
            ("fan_half_angle_rad", self.fan_half_angle_rad),
            ("min_dwell_s", self.min_dwell_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(name, v.to_string(), "must be finite and > 0");
            }
        }
        for (name, v) in [
            ("push_step_n", self.push_step_n),
            ("mean_extra_dwell_s", self.mean_extra_dwell_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(name, v.to_string(), "must be finite and >= 0");
            }
        }
        for (name, v) in [
            ("neighbour_probability", self.neighbour_probability),
            (
                "second_neighbour_probability",
                self.second_neighbour_probability,
            ),
            ("pause_probability", self.pause_probability),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return bad(name, v.to_string(), "must be in [0, 1]");
            }
        }
        if self.neighbour_probability + self.second_neighbour_probability > 1.0 {
            return bad(
                "second_neighbour_probability",
                self.second_neighbour_probability.to_string(),
                "with neighbour_probability must not exceed 1",
            );
        }
        for (name, (lo, hi)) in [("push_n", self.push_n), ("pause_s", self.pause_s)] {
            if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi >= lo) {
                return bad(
                    name,
                    format!("({lo}, {hi})"),
                    "must be 0 < lo <= hi, finite",
                );
            }
        }
        Ok(())
    }

    /// Draws the next sector after `from`: a neighbour, a second neighbour or any other sector.
    pub fn next_sector(&self, rng: &mut impl Rng, from: usize) -> usize {
        let n = self.n_sectors;
        if n <= 1 {
            return 0;
        }
        let at = |d: isize| {
            let k = from as isize + d;
            (k >= 0 && k < n as isize).then_some(k as usize)
        };
        let u: f64 = rng.random();
        let pick = |cands: [Option<usize>; 2], rng: &mut dyn rand::RngCore| match cands {
            [Some(a), Some(b)] => Some(if rng.random::<bool>() { a } else { b }),
            [Some(a), None] | [None, Some(a)] => Some(a),
            [None, None] => None,
        };
        let near = if u < self.neighbour_probability {
            pick([at(-1), at(1)], rng)
        } else if u < self.neighbour_probability + self.second_neighbour_probability {
            pick([at(-2), at(2)], rng)
        } else {
            None
        };
        near.unwrap_or_else(|| {
            let other = rng.random_range(0..n - 1);
            if other >= from {
                other + 1
            } else {
                other
            }
        })
    }
}

/// Generates `options.n_sequences` human-like labelled sequences, deterministic for `seed`.
pub fn generate_human(
    options: &HumanOptions,
    seed: u64,
) -> Result<Vec<LabelledSequence>, HirError> {
    options.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = options.n_sectors;
    let dt = 1.0 / options.sample_rate_hz;
    let centre = |k: usize| sector_centre_rad(k, n, options.fan_half_angle_rad);
    let dwell = |rng: &mut ChaCha8Rng| {
        let e: f64 = rand_distr::Exp1.sample(rng);
        options.min_dwell_s + options.mean_extra_dwell_s * e
    };
    let uniform = |rng: &mut ChaCha8Rng, (lo, hi): (f64, f64)| lo + (hi - lo) * rng.random::<f64>();
    let mut out = Vec::with_capacity(options.n_sequences);
    for seq_id in 0..options.n_sequences {
        let len = options.samples_per_sequence;
        let mut hand = Hand::new(options.hand, rng.random());
        let mut seq = LabelledSequence {
            seq_id: seq_id as u64,
            t_s: Vec::with_capacity(len),
            forces_n: Vec::with_capacity(len),
            labels: Vec::with_capacity(len),
        };
        // Start released for a moment, then push into a random sector.
        let mut sector: Option<usize> = None;
        let mut last_sector = rng.random_range(0..n);
        let mut push = uniform(&mut rng, options.push_n);
        let mut until_s = uniform(&mut rng, (0.2, 1.0));
        for t in 0..len {
            let t_s = t as f64 * dt;
            if t_s >= until_s {
                match sector {
                    Some(k) if rng.random::<f64>() < options.pause_probability => {
                        last_sector = k;
                        sector = None;
                        until_s = t_s + uniform(&mut rng, options.pause_s);
                    }
                    Some(k) => {
                        sector = Some(options.next_sector(&mut rng, k));
                        let z: f64 = StandardNormal.sample(&mut rng);
                        push = (push + options.push_step_n * z)
                            .clamp(options.push_n.0, options.push_n.1);
                        until_s = t_s + dwell(&mut rng);
                    }
                    None => {
                        // After a pause: anywhere, most likely near where the operator was.
                        let k = if rng.random::<bool>() {
                            last_sector
                        } else {
                            options.next_sector(&mut rng, last_sector)
                        };
                        sector = Some(k);
                        push = uniform(&mut rng, options.push_n);
                        until_s = t_s + dwell(&mut rng);
                    }
                }
            }
            let target = sector.map(|k| HandTarget {
                magnitude_n: push,
                angle_rad: centre(k),
            });
            seq.forces_n.push(hand.step(dt, target));
            seq.labels.push(sector.unwrap_or(NO_INTENTION));
            seq.t_s.push(t_s);
        }
        out.push(seq);
    }
    Ok(out)
}

/// Push direction `since` samples after a switch from `from` to `to` with a sweep of `sweep` samples.
fn current_angle(from: f64, to: f64, since: usize, sweep: usize) -> f64 {
    if sweep == 0 || since >= sweep {
        return to;
    }
    let f = (since + 1) as f64 / (sweep + 1) as f64;
    from + f * (to - from)
}

#[cfg(test)]
mod tests {
    use super::*;
    use hir::sectors::{force_angle_rad, sector_of_angle};

    #[test]
    fn same_seed_same_data_different_seed_different_data() {
        let o = GeneratorOptions {
            n_sequences: 2,
            samples_per_sequence: 200,
            ..Default::default()
        };
        let a = generate(&o, 7).unwrap();
        assert_eq!(a, generate(&o, 7).unwrap());
        assert_ne!(a, generate(&o, 8).unwrap());
        assert_eq!(a.len(), 2);
        assert!(a
            .iter()
            .all(|s| s.forces_n.len() == 200 && s.labels.len() == 200 && s.t_s.len() == 200));
        assert!((a[0].t_s[1] - 0.02).abs() < 1e-12);
    }

    #[test]
    fn forces_point_into_the_labelled_sector_and_switching_is_sticky() {
        let o = GeneratorOptions {
            n_sequences: 1,
            samples_per_sequence: 5000,
            ..Default::default()
        };
        let s = &generate(&o, 1).unwrap()[0];
        let hits = s
            .forces_n
            .iter()
            .zip(&s.labels)
            .filter(|(f, &l)| sector_of_angle(force_angle_rad(**f), 8, o.fan_half_angle_rad) == l)
            .count();
        assert!(hits as f64 / 5000.0 > 0.6, "{hits}");
        let switches = s.labels.windows(2).filter(|w| w[0] != w[1]).count();
        // Expected 5000 / 100 = 50 switches.
        assert!((25..=80).contains(&switches), "{switches}");
        assert!(s.labels.iter().all(|&l| l < 8));
    }

    #[test]
    fn true_model_matches_the_generator_parameters() {
        let o = GeneratorOptions::default();
        let m = true_model(&o).unwrap();
        assert_eq!(m.n_states(), 8);
        for k in 0..8 {
            assert_eq!(m.states()[k].emission.mean_n(), o.nominal_force_n(k));
        }
        assert!((m.transition(3, 3) - 0.99).abs() < 1e-12);
        assert!((m.sector_angle_rad(0).unwrap().to_degrees() + 35.0).abs() < 1e-9);
        let c = m.states()[4].emission.covariance_n2();
        // Trace = radial^2 + tangential^2.
        assert!((c[(0, 0)] + c[(1, 1)] - 1.25).abs() < 1e-12);
    }

    #[test]
    fn invalid_options_are_rejected() {
        for o in [
            GeneratorOptions {
                n_sectors: 0,
                ..Default::default()
            },
            GeneratorOptions {
                sample_rate_hz: 0.0,
                ..Default::default()
            },
            GeneratorOptions {
                tangential_sigma_n: f64::NAN,
                ..Default::default()
            },
            GeneratorOptions {
                mean_dwell_s: 0.001,
                ..Default::default()
            },
            GeneratorOptions {
                transition_s: -1.0,
                ..Default::default()
            },
        ] {
            assert!(
                matches!(generate(&o, 0), Err(HirError::InvalidOption { .. })),
                "{o:?}"
            );
        }
    }

    #[test]
    fn human_preset_is_deterministic_smooth_and_pauses() {
        let o = HumanOptions {
            n_sequences: 2,
            samples_per_sequence: 3000,
            ..Default::default()
        };
        let a = generate_human(&o, 5).unwrap();
        assert_eq!(a, generate_human(&o, 5).unwrap());
        assert_ne!(a, generate_human(&o, 6).unwrap());
        let s = &a[0];
        let released = s.labels.iter().filter(|&&l| l == NO_INTENTION).count();
        assert!(released > 0, "some pauses");
        let changes: Vec<(usize, usize)> = s
            .labels
            .windows(2)
            .filter(|w| w[0] != w[1] && w[0] != NO_INTENTION && w[1] != NO_INTENTION)
            .map(|w| (w[0], w[1]))
            .collect();
        let near = changes.iter().filter(|(a, b)| a.abs_diff(*b) == 1).count();
        assert!(
            near * 2 > changes.len(),
            "{near} of {} to a neighbour",
            changes.len()
        );
        // Dwell of at least min_dwell_s (50 samples) between changes.
        let starts: Vec<usize> = (1..s.labels.len())
            .filter(|&t| s.labels[t] != s.labels[t - 1])
            .collect();
        assert!(starts.windows(2).all(|w| w[1] - w[0] >= 25), "{starts:?}");
        let mags: Vec<f64> = s
            .forces_n
            .iter()
            .zip(&s.labels)
            .filter(|(_, &l)| l != NO_INTENTION)
            .map(|(f, _)| f[0].hypot(f[1]))
            .collect();
        let mean = mags.iter().sum::<f64>() / mags.len() as f64;
        assert!((5.0..17.0).contains(&mean), "{mean}");
    }

    #[test]
    fn human_options_are_validated() {
        for o in [
            HumanOptions {
                n_sectors: 0,
                ..Default::default()
            },
            HumanOptions {
                push_n: (5.0, 1.0),
                ..Default::default()
            },
            HumanOptions {
                neighbour_probability: 0.9,
                second_neighbour_probability: 0.2,
                ..Default::default()
            },
            HumanOptions {
                min_dwell_s: f64::NAN,
                ..Default::default()
            },
        ] {
            assert!(generate_human(&o, 0).is_err(), "{o:?}");
        }
    }

    #[test]
    fn sweep_moves_direction_gradually() {
        assert_eq!(current_angle(0.0, 1.0, usize::MAX, 3), 1.0);
        assert!((current_angle(0.0, 1.0, 0, 3) - 0.25).abs() < 1e-12);
        assert_eq!(current_angle(0.0, 1.0, 3, 3), 1.0);
        assert_eq!(current_angle(0.0, 1.0, 0, 0), 1.0);
    }
}
