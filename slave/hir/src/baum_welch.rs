//! Baum-Welch training of the Gaussian HMM (paper eqs. 3-9) over several sequences.
//!
//! - **E step**: scaled forward-backward per sequence (see [`super::hmm`] for the numerics); the
//!   sufficient statistics of all sequences are summed in input order (deterministic even though
//!   sequences are processed in parallel with rayon). No transition is counted across a sequence
//!   boundary: each sequence contributes its own `gamma_1` to `pi` and its own `xi_t`, `t < T`.
//! - **M step** (eq. 8): `pi` = mean of `gamma_1`; `A` = expected transitions / expected departures;
//!   means and full covariances weighted by `gamma`. Each covariance gets
//!   [`TrainOptions::covariance_floor_n2`] added to its diagonal (regularisation; a state fitted to a
//!   single repeated force stays positive definite). A state whose expected occupancy is below
//!   [`TrainOptions::min_occupancy`] samples keeps its previous emission, and a state with no expected
//!   departures keeps its transition row (a generalised EM step: the likelihood still cannot drop).
//! - **Convergence**: stop when the relative log-likelihood change is below
//!   [`TrainOptions::tolerance`] or after [`TrainOptions::max_iterations`].
//! - **Initialisation** (it decides what BIC sees, so it is deliberate): restart 0 uses *fan-sector
//!   means*: the fan is cut into `N` equal sectors and each state starts at the mean and covariance
//!   of the forces whose angle falls in its sector (forces below [`TrainOptions::init_deadband_n`]
//!   are ignored; an empty sector starts on its centre ray at the median force magnitude with the
//!   pooled covariance). Restarts `1..` use seeded k-means++ followed by Lloyd iterations. Every
//!   restart starts from a *sticky* transition matrix (`A_ii =`
//!   [`TrainOptions::sticky_self_probability`], the rest spread evenly) and uniform `pi`: operators
//!   hold an intention for many 20 ms samples, and a random `A` (hmmlearn's default) lets EM explain
//!   fan data with fast-switching state pairs, which misleads BIC. The restart with the highest final
//!   log-likelihood is kept, except that a restart ending with a state of expected occupancy below
//!   [`TrainOptions::degenerate_occupancy`] (a Gaussian collapsed onto an outlier, whose likelihood
//!   grows without bound as its covariance shrinks) loses to any non-degenerate restart. k-means
//!   re-seeds clusters of a few points (outliers such as a 40 N spike) before they become states.

use nalgebra::Matrix2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::hmm::{check_sequence, predict, GaussianHmm, TrainingInfo, MAX_STATES, NEGLIGIBLE};
use super::sectors::{
    force_angle_rad, force_magnitude_n, sector_centre_rad, sector_of_angle,
    DEFAULT_FAN_HALF_ANGLE_RAD,
};
use super::HirError;

/// Options of [`train`].
#[derive(Debug, Clone, PartialEq)]
pub struct TrainOptions {
    /// Iteration cap per restart.
    pub max_iterations: usize,
    /// Convergence threshold on `|ll_k - ll_{k-1}| / max(|ll_{k-1}|, 1)`.
    pub tolerance: f64,
    /// Number of initialisations tried (at least 1); the best final log-likelihood is kept.
    pub restarts: usize,
    /// Seed of the k-means++ restarts.
    pub seed: u64,
    /// Added to the diagonal of every re-estimated covariance (N^2).
    pub covariance_floor_n2: f64,
    /// States with fewer expected samples than this keep their previous emission.
    pub min_occupancy: f64,
    /// Initial self-transition probability (sticky prior of the initial `A`).
    pub sticky_self_probability: f64,
    /// Half angle of the intention fan used by the fan-sector initialisation (rad).
    pub fan_half_angle_rad: f64,
    /// Forces weaker than this (N) are ignored by the initialisation.
    pub init_deadband_n: f64,
    /// A fitted state with fewer expected samples than this marks the restart *degenerate*
    /// (e.g. a state fitted to a single outlier); degenerate restarts are kept only if all are.
    pub degenerate_occupancy: f64,
    /// Process sequences in parallel (rayon) in the E step. Results do not depend on it.
    pub parallel: bool,
}

impl Default for TrainOptions {
    fn default() -> Self {
        Self {
            max_iterations: 300,
            tolerance: 1e-7,
            restarts: 3,
            seed: 0,
            covariance_floor_n2: 1e-3,
            min_occupancy: 2.0,
            sticky_self_probability: 0.95,
            fan_half_angle_rad: DEFAULT_FAN_HALF_ANGLE_RAD,
            init_deadband_n: 1.0,
            degenerate_occupancy: 5.0,
            parallel: true,
        }
    }
}

impl TrainOptions {
    fn validate(&self) -> Result<(), HirError> {
        let bad = |name, value: f64, reason| {
            Err(HirError::InvalidOption {
                name,
                value: value.to_string(),
                reason,
            })
        };
        if self.max_iterations == 0 {
            return bad("max_iterations", 0.0, "must be at least 1");
        }
        if self.restarts == 0 {
            return bad("restarts", 0.0, "must be at least 1");
        }
        if !(self.tolerance.is_finite() && self.tolerance >= 0.0) {
            return bad("tolerance", self.tolerance, "must be finite and >= 0");
        }
        if !(self.covariance_floor_n2.is_finite() && self.covariance_floor_n2 > 0.0) {
            return bad(
                "covariance_floor_n2",
                self.covariance_floor_n2,
                "must be finite and > 0",
            );
        }
        if !(self.min_occupancy.is_finite() && self.min_occupancy >= 0.0) {
            return bad(
                "min_occupancy",
                self.min_occupancy,
                "must be finite and >= 0",
            );
        }
        if !(self.sticky_self_probability > 0.0 && self.sticky_self_probability < 1.0) {
            return bad(
                "sticky_self_probability",
                self.sticky_self_probability,
                "must be in (0, 1)",
            );
        }
        if !(self.fan_half_angle_rad.is_finite() && self.fan_half_angle_rad > 0.0) {
            return bad(
                "fan_half_angle_rad",
                self.fan_half_angle_rad,
                "must be finite and > 0",
            );
        }
        if !(self.init_deadband_n.is_finite() && self.init_deadband_n >= 0.0) {
            return bad(
                "init_deadband_n",
                self.init_deadband_n,
                "must be finite and >= 0",
            );
        }
        if !(self.degenerate_occupancy.is_finite() && self.degenerate_occupancy >= 0.0) {
            return bad(
                "degenerate_occupancy",
                self.degenerate_occupancy,
                "must be finite and >= 0",
            );
        }
        Ok(())
    }
}

/// Result of [`train`]: the best restart.
#[derive(Debug, Clone)]
pub struct TrainResult {
    /// The trained model, states in sector order, with [`TrainingInfo`] attached.
    pub model: GaussianHmm,
    /// Log-likelihood of all training data under `model`.
    pub log_likelihood: f64,
    /// Baum-Welch iterations (M steps) of the kept restart.
    pub iterations: usize,
    /// Whether the kept restart converged before the iteration cap.
    pub converged: bool,
    /// Log-likelihood before every M step of the kept restart, then of the final model.
    pub log_likelihood_history: Vec<f64>,
    /// Final log-likelihood of every restart, in restart order.
    pub restart_log_likelihoods: Vec<f64>,
    /// Total number of samples.
    pub n_samples: usize,
    /// Smallest expected state occupancy (samples) under the final model.
    pub min_state_occupancy: f64,
}

/// Trains an `n_states` Gaussian HMM on `sequences` by Baum-Welch with restarts.
pub fn train(
    sequences: &[Vec<[f64; 2]>],
    n_states: usize,
    options: &TrainOptions,
) -> Result<TrainResult, HirError> {
    train_with_progress(sequences, n_states, options, &mut |_| {})
}

/// [`train`] that calls `on_restart(k)` after restart `k` finished (for progress bars).
pub fn train_with_progress(
    sequences: &[Vec<[f64; 2]>],
    n_states: usize,
    options: &TrainOptions,
    on_restart: &mut dyn FnMut(usize),
) -> Result<TrainResult, HirError> {
    options.validate()?;
    let n_samples = check_training_data(sequences, n_states)?;
    let mut best: Option<TrainResult> = None;
    let mut restart_lls = Vec::with_capacity(options.restarts);
    for restart in 0..options.restarts {
        let init = initial_model(sequences, n_states, options, restart)?;
        let run = run_em(init, sequences, options)?;
        restart_lls.push(run.log_likelihood);
        on_restart(restart);
        let rank = |r: &TrainResult| {
            (
                r.min_state_occupancy >= options.degenerate_occupancy,
                r.log_likelihood,
            )
        };
        let better = best.as_ref().is_none_or(|b| {
            let (ok_r, ll_r) = rank(&run);
            let (ok_b, ll_b) = rank(b);
            (ok_r && !ok_b) || (ok_r == ok_b && ll_r > ll_b)
        });
        if better {
            best = Some(TrainResult {
                n_samples,
                restart_log_likelihoods: Vec::new(),
                ..run
            });
        }
    }
    let mut best = best.ok_or(HirError::NoSequences)?;
    best.restart_log_likelihoods = restart_lls;
    best.model = best.model.clone().with_training(TrainingInfo {
        log_likelihood: best.log_likelihood,
        n_samples,
        n_sequences: sequences.len(),
        iterations: best.iterations,
        converged: best.converged,
    });
    Ok(best)
}

/// Validates the training set; returns the total number of samples.
fn check_training_data(sequences: &[Vec<[f64; 2]>], n_states: usize) -> Result<usize, HirError> {
    if n_states == 0 || n_states > MAX_STATES {
        return Err(HirError::InvalidStateCount {
            n_states,
            max: MAX_STATES,
        });
    }
    if sequences.is_empty() {
        return Err(HirError::NoSequences);
    }
    for (i, s) in sequences.iter().enumerate() {
        check_sequence(i, s)?;
    }
    let n_samples: usize = sequences.iter().map(Vec::len).sum();
    if n_samples < n_states {
        return Err(HirError::TooFewSamples {
            samples: n_samples,
            n_states,
        });
    }
    Ok(n_samples)
}

fn run_em(
    mut model: GaussianHmm,
    sequences: &[Vec<[f64; 2]>],
    options: &TrainOptions,
) -> Result<TrainResult, HirError> {
    let mut history = Vec::new();
    let mut converged = false;
    let mut iterations = 0;
    let mut min_occ;
    loop {
        let stats = e_step(&model, sequences, options.parallel);
        let ll = stats.log_likelihood;
        min_occ = stats
            .occupancy
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        if let Some(&prev) = history.last() {
            if relative_change(prev, ll) < options.tolerance {
                history.push(ll);
                converged = true;
                break;
            }
        }
        history.push(ll);
        if iterations == options.max_iterations {
            break;
        }
        model = m_step(&model, &stats, options)?;
        iterations += 1;
    }
    let log_likelihood = *history.last().unwrap_or(&f64::NEG_INFINITY);
    Ok(TrainResult {
        model,
        log_likelihood,
        iterations,
        converged,
        log_likelihood_history: history,
        restart_log_likelihoods: Vec::new(),
        n_samples: 0,
        min_state_occupancy: min_occ,
    })
}

fn relative_change(prev: f64, now: f64) -> f64 {
    (now - prev).abs() / prev.abs().max(1.0)
}

/// One Baum-Welch iteration: returns the re-estimated model and the log-likelihood of `model`
/// (the input). Exposed for benches and for tests of monotonicity.
pub fn em_iteration(
    model: &GaussianHmm,
    sequences: &[Vec<[f64; 2]>],
    options: &TrainOptions,
) -> Result<(GaussianHmm, f64), HirError> {
    options.validate()?;
    check_training_data(sequences, model.n_states())?;
    let stats = e_step(model, sequences, options.parallel);
    Ok((m_step(model, &stats, options)?, stats.log_likelihood))
}

/// Expected sufficient statistics of the E step.
#[derive(Debug, Clone)]
struct Stats {
    log_likelihood: f64,
    /// Sum over sequences of gamma_1.
    gamma_first: Vec<f64>,
    /// Sum of gamma_t(i).
    occupancy: Vec<f64>,
    /// Sum of gamma_t(i) o_t.
    first_moment: Vec<[f64; 2]>,
    /// Sum of gamma_t(i) o_t o_t^T as (xx, xy, yy).
    second_moment: Vec<[f64; 3]>,
    /// Sum of xi_t(i, j), row-major.
    transitions: Vec<f64>,
}

impl Stats {
    fn zeros(n: usize) -> Self {
        Self {
            log_likelihood: 0.0,
            gamma_first: vec![0.0; n],
            occupancy: vec![0.0; n],
            first_moment: vec![[0.0; 2]; n],
            second_moment: vec![[0.0; 3]; n],
            transitions: vec![0.0; n * n],
        }
    }

    fn add(&mut self, o: &Stats) {
        self.log_likelihood += o.log_likelihood;
        let add = |a: &mut [f64], b: &[f64]| a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
        add(&mut self.gamma_first, &o.gamma_first);
        add(&mut self.occupancy, &o.occupancy);
        add(&mut self.transitions, &o.transitions);
        for (a, b) in self.first_moment.iter_mut().zip(&o.first_moment) {
            add(a, b);
        }
        for (a, b) in self.second_moment.iter_mut().zip(&o.second_moment) {
            add(a, b);
        }
    }
}

fn e_step(model: &GaussianHmm, sequences: &[Vec<[f64; 2]>], parallel: bool) -> Stats {
    let per_seq: Vec<Stats> = if parallel {
        sequences
            .par_iter()
            .map(|s| e_step_sequence(model, s))
            .collect()
    } else {
        sequences
            .iter()
            .map(|s| e_step_sequence(model, s))
            .collect()
    };
    let mut total = Stats::zeros(model.n_states());
    for s in &per_seq {
        total.add(s);
    }
    total
}

/// Per-thread work buffers of the forward-backward pass (emissions, forward variables, inverse
/// scales), reused across sequences and iterations: a fresh `T x N` allocation per sequence is
/// a fresh mapping of zeroed pages every iteration.
#[derive(Default)]
struct Scratch {
    b: Vec<f64>,
    alpha: Vec<f64>,
    inv_scale: Vec<f64>,
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::new(Scratch::default());
}

/// Scaled forward-backward over one (non-empty, finite) sequence.
fn e_step_sequence(model: &GaussianHmm, seq: &[[f64; 2]]) -> Stats {
    SCRATCH.with(|s| {
        let mut s = s.borrow_mut();
        let Scratch {
            b,
            alpha,
            inv_scale,
        } = &mut *s;
        let n = model.n_states();
        // Every entry is written before it is read.
        b.resize(seq.len() * n, 0.0);
        alpha.resize(seq.len() * n, 0.0);
        inv_scale.resize(seq.len(), 0.0);
        forward_backward(model, seq, b, alpha, inv_scale)
    })
}

/// [`e_step_sequence`] in the given buffers (`T x N`, `T x N`, `T`).
fn forward_backward(
    model: &GaussianHmm,
    seq: &[[f64; 2]],
    b: &mut [f64],
    alpha: &mut [f64],
    inv_scale: &mut [f64],
) -> Stats {
    let n = model.n_states();
    let t_len = seq.len();
    let a = model.transitions_row_major();
    let mut stats = Stats::zeros(n);
    let mut scale_product = 1.0f64;
    let mut shift_sum = 0.0;
    // Forward.
    for t in 0..t_len {
        let shift = model.relative_emissions(seq[t], &mut b[t * n..(t + 1) * n]);
        let (done, rest) = alpha.split_at_mut(t * n);
        let cur = &mut rest[..n];
        if t == 0 {
            cur.copy_from_slice(model.pi());
        } else {
            predict(&done[(t - 1) * n..], a, cur);
        }
        let mut c = 0.0;
        for (aj, bj) in cur.iter_mut().zip(&b[t * n..(t + 1) * n]) {
            *aj *= bj;
            c += *aj;
        }
        let inv_c = 1.0 / c;
        cur.iter_mut().for_each(|v| *v *= inv_c);
        inv_scale[t] = inv_c;
        // ln c_t summed as the log of a running product (one `ln` per many samples). c_t <= 1
        // (the prediction sums to 1, the relative emissions are at most 1); the product stays
        // above 1e-300, far from underflow.
        shift_sum += shift;
        if c > 1e-100 {
            scale_product *= c;
            if scale_product < 1e-200 {
                stats.log_likelihood += scale_product.ln();
                scale_product = 1.0;
            }
        } else {
            stats.log_likelihood += c.ln();
        }
    }
    stats.log_likelihood += scale_product.ln() + shift_sum;
    // Backward, accumulating gamma and xi as we go.
    let mut beta = vec![1.0; n];
    let mut beta_prev = vec![0.0; n];
    let mut wb = vec![0.0; n];
    for t in (0..t_len).rev() {
        let al = &alpha[t * n..(t + 1) * n];
        // gamma_t = alpha_t * beta_t (already normalised up to rounding).
        let mut g_sum = 0.0;
        for i in 0..n {
            g_sum += al[i] * beta[i];
        }
        let inv_g = 1.0 / g_sum;
        let x = seq[t];
        let (xx, xy, yy) = (x[0] * x[0], x[0] * x[1], x[1] * x[1]);
        for i in 0..n {
            let g = al[i] * beta[i] * inv_g;
            if t == 0 {
                stats.gamma_first[i] += g;
            }
            if g < NEGLIGIBLE {
                continue;
            }
            stats.occupancy[i] += g;
            stats.first_moment[i][0] += g * x[0];
            stats.first_moment[i][1] += g * x[1];
            stats.second_moment[i][0] += g * xx;
            stats.second_moment[i][1] += g * xy;
            stats.second_moment[i][2] += g * yy;
        }
        if t == 0 {
            break;
        }
        // xi_{t-1}(i, j) = alpha_{t-1}(i) a_ij b_t(j) beta_t(j) / c_t, and beta_{t-1}.
        let inv_c = inv_scale[t];
        let bt = &b[t * n..(t + 1) * n];
        let mut wb_max = 0.0f64;
        for j in 0..n {
            wb[j] = bt[j] * beta[j] * inv_c;
            wb_max = wb_max.max(wb[j]);
        }
        // The states whose backward weight matters (the others are floored emissions).
        let mut active = [0usize; MAX_STATES];
        let mut n_active = 0;
        for (j, &w) in wb.iter().enumerate() {
            if w >= NEGLIGIBLE * wb_max {
                active[n_active] = j;
                n_active += 1;
            }
        }
        let active = &active[..n_active];
        let ap = &alpha[(t - 1) * n..t * n];
        let mut xi_sum = 0.0;
        for i in 0..n {
            let row = &a[i * n..(i + 1) * n];
            let mut acc = 0.0;
            for &j in active {
                acc += row[j] * wb[j];
            }
            beta_prev[i] = acc;
            xi_sum += ap[i] * acc;
        }
        let inv_xi = 1.0 / xi_sum;
        for i in 0..n {
            let w = ap[i] * inv_xi;
            if w < NEGLIGIBLE {
                continue;
            }
            let row = &a[i * n..(i + 1) * n];
            let acc = &mut stats.transitions[i * n..(i + 1) * n];
            for &j in active {
                acc[j] += w * row[j] * wb[j];
            }
        }
        std::mem::swap(&mut beta, &mut beta_prev);
    }
    stats
}

fn m_step(
    model: &GaussianHmm,
    stats: &Stats,
    options: &TrainOptions,
) -> Result<GaussianHmm, HirError> {
    let n = model.n_states();
    let g1: f64 = stats.gamma_first.iter().sum();
    let pi: Vec<f64> = if g1 > 0.0 && g1.is_finite() {
        stats.gamma_first.iter().map(|g| g / g1).collect()
    } else {
        model.pi().to_vec()
    };
    let mut transitions = model.transitions();
    for (i, row) in transitions.iter_mut().enumerate() {
        let counts = &stats.transitions[i * n..(i + 1) * n];
        let s: f64 = counts.iter().sum();
        if s > 1e-12 && s.is_finite() {
            row.iter_mut().zip(counts).for_each(|(r, c)| *r = c / s);
        }
    }
    let mut means = Vec::with_capacity(n);
    let mut covs = Vec::with_capacity(n);
    for (i, state) in model.states().iter().enumerate() {
        let occ = stats.occupancy[i];
        let old = (state.emission.mean_n(), state.emission.covariance_n2());
        let new = if occ >= options.min_occupancy.max(1e-12) && occ.is_finite() {
            let m = [
                stats.first_moment[i][0] / occ,
                stats.first_moment[i][1] / occ,
            ];
            let [sxx, sxy, syy] = stats.second_moment[i];
            let f = options.covariance_floor_n2;
            let cxx = (sxx / occ - m[0] * m[0]).max(0.0) + f;
            let cyy = (syy / occ - m[1] * m[1]).max(0.0) + f;
            let cxy = sxy / occ - m[0] * m[1];
            let det = cxx * cyy - cxy * cxy;
            if det > 0.0 && det.is_finite() && m.iter().all(|v| v.is_finite()) {
                (m, Matrix2::new(cxx, cxy, cxy, cyy))
            } else {
                old
            }
        } else {
            old
        };
        means.push(new.0);
        covs.push(new.1);
    }
    GaussianHmm::new(pi, transitions, means, covs, options.fan_half_angle_rad)
}

/// Initial model of restart `restart` (see the module doc).
fn initial_model(
    sequences: &[Vec<[f64; 2]>],
    n: usize,
    options: &TrainOptions,
    restart: usize,
) -> Result<GaussianHmm, HirError> {
    let all: Vec<[f64; 2]> = sequences.iter().flatten().copied().collect();
    let active: Vec<[f64; 2]> = {
        let a: Vec<[f64; 2]> = all
            .iter()
            .copied()
            .filter(|x| force_magnitude_n(*x) >= options.init_deadband_n)
            .collect();
        if a.len() >= n {
            a
        } else {
            all
        }
    };
    let floor = options.covariance_floor_n2;
    let pooled = covariance(&active, floor);
    let labels: Vec<usize> = if restart == 0 {
        active
            .iter()
            .map(|x| sector_of_angle(force_angle_rad(*x), n, options.fan_half_angle_rad))
            .collect()
    } else {
        let mut rng = ChaCha8Rng::seed_from_u64(
            options
                .seed
                .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                .wrapping_add(restart as u64),
        );
        kmeans_labels(&active, n, &mut rng)
    };
    let mut mags: Vec<f64> = active.iter().map(|x| force_magnitude_n(*x)).collect();
    mags.sort_by(f64::total_cmp);
    let median_mag = mags.get(mags.len() / 2).copied().unwrap_or(1.0);
    let mut means = Vec::with_capacity(n);
    let mut covs = Vec::with_capacity(n);
    for k in 0..n {
        let members: Vec<[f64; 2]> = active
            .iter()
            .zip(&labels)
            .filter(|(_, &l)| l == k)
            .map(|(x, _)| *x)
            .collect();
        if members.is_empty() {
            let c = sector_centre_rad(k, n, options.fan_half_angle_rad);
            means.push([median_mag * c.cos(), median_mag * c.sin()]);
            covs.push(pooled);
        } else {
            means.push(mean(&members));
            covs.push(if members.len() >= 3 {
                covariance(&members, floor)
            } else {
                pooled
            });
        }
    }
    let p = options.sticky_self_probability;
    let transitions = (0..n)
        .map(|i| {
            (0..n)
                .map(|j| {
                    if n == 1 {
                        1.0
                    } else if i == j {
                        p
                    } else {
                        (1.0 - p) / (n - 1) as f64
                    }
                })
                .collect()
        })
        .collect();
    GaussianHmm::new(
        vec![1.0 / n as f64; n],
        transitions,
        means,
        covs,
        options.fan_half_angle_rad,
    )
}

fn mean(xs: &[[f64; 2]]) -> [f64; 2] {
    let k = xs.len().max(1) as f64;
    let s = xs
        .iter()
        .fold([0.0, 0.0], |a, x| [a[0] + x[0], a[1] + x[1]]);
    [s[0] / k, s[1] / k]
}

/// Sample covariance plus `floor` on the diagonal (always positive definite).
fn covariance(xs: &[[f64; 2]], floor: f64) -> Matrix2<f64> {
    let m = mean(xs);
    let k = xs.len().max(1) as f64;
    let (mut xx, mut xy, mut yy) = (0.0, 0.0, 0.0);
    for x in xs {
        let (dx, dy) = (x[0] - m[0], x[1] - m[1]);
        xx += dx * dx;
        xy += dx * dy;
        yy += dy * dy;
    }
    let (xx, xy, yy) = (xx / k + floor, xy / k, yy / k + floor);
    // Shrink the correlation if rounding made it (numerically) singular.
    let lim = 0.999 * (xx * yy).sqrt();
    Matrix2::new(xx, xy.clamp(-lim, lim), xy.clamp(-lim, lim), yy)
}

fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

/// k-means++ seeding then Lloyd iterations on (a strided subsample of) `xs`; labels of all of `xs`.
fn kmeans_labels(xs: &[[f64; 2]], k: usize, rng: &mut ChaCha8Rng) -> Vec<usize> {
    const MAX_POINTS: usize = 4000;
    const LLOYD_ITERATIONS: usize = 15;
    const RESEED_ROUNDS: usize = 3;
    let stride = xs.len().div_ceil(MAX_POINTS).max(1);
    let pts: Vec<[f64; 2]> = xs.iter().step_by(stride).copied().collect();
    let mut centres: Vec<[f64; 2]> = Vec::with_capacity(k);
    centres.push(pts[rng.random_range(0..pts.len())]);
    let mut d2: Vec<f64> = pts.iter().map(|p| dist2(*p, centres[0])).collect();
    while centres.len() < k {
        let total: f64 = d2.iter().sum();
        let idx = if total > 0.0 {
            let mut r = rng.random::<f64>() * total;
            let mut idx = pts.len() - 1;
            for (i, d) in d2.iter().enumerate() {
                if r < *d {
                    idx = i;
                    break;
                }
                r -= d;
            }
            idx
        } else {
            rng.random_range(0..pts.len())
        };
        centres.push(pts[idx]);
        for (d, p) in d2.iter_mut().zip(&pts) {
            *d = d.min(dist2(*p, pts[idx]));
        }
    }
    let nearest = |p: [f64; 2], centres: &[[f64; 2]]| {
        centres
            .iter()
            .enumerate()
            .map(|(i, c)| (i, dist2(p, *c)))
            .fold((0, f64::INFINITY), |a, v| if v.1 < a.1 { v } else { a })
            .0
    };
    // Clusters smaller than this (outliers such as a single force spike) are re-seeded on a random
    // point of the largest cluster, up to RESEED_ROUNDS times.
    let tiny = (pts.len() as f64 * 0.002).max(3.0);
    for round in 0..=RESEED_ROUNDS {
        let mut sums = vec![[0.0f64; 3]; k];
        for _ in 0..LLOYD_ITERATIONS {
            sums = vec![[0.0f64; 3]; k];
            for p in &pts {
                let c = nearest(*p, &centres);
                sums[c][0] += p[0];
                sums[c][1] += p[1];
                sums[c][2] += 1.0;
            }
            for (c, s) in centres.iter_mut().zip(&sums) {
                if s[2] > 0.0 {
                    *c = [s[0] / s[2], s[1] / s[2]];
                }
            }
        }
        let small: Vec<usize> = (0..k).filter(|&c| sums[c][2] < tiny).collect();
        if small.is_empty() || round == RESEED_ROUNDS || pts.len() < k * 4 {
            break;
        }
        let largest = (0..k)
            .max_by(|&a, &b| sums[a][2].total_cmp(&sums[b][2]))
            .unwrap_or(0);
        let members: Vec<[f64; 2]> = pts
            .iter()
            .copied()
            .filter(|p| nearest(*p, &centres) == largest)
            .collect();
        for c in small {
            if !members.is_empty() {
                centres[c] = members[rng.random_range(0..members.len())];
            }
        }
    }
    xs.iter().map(|p| nearest(*p, &centres)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn degenerate_inputs_give_errors_or_finite_models() {
        let o = TrainOptions {
            restarts: 2,
            max_iterations: 20,
            ..Default::default()
        };
        assert!(matches!(train(&[], 3, &o), Err(HirError::NoSequences)));
        assert!(matches!(
            train(&[vec![]], 3, &o),
            Err(HirError::EmptySequence { index: 0 })
        ));
        assert!(matches!(
            train(&[vec![[1.0, 0.0]]], 3, &o),
            Err(HirError::TooFewSamples { .. })
        ));
        assert!(matches!(
            train(&[vec![[1.0, 0.0]; 5]], 0, &o),
            Err(HirError::InvalidStateCount { .. })
        ));
        assert!(matches!(
            train(&[vec![[1.0, f64::INFINITY]]], 1, &o),
            Err(HirError::NonFiniteSample {
                sequence: 0,
                sample: 0,
                component: 1,
                ..
            })
        ));
        assert!(matches!(
            train(&[vec![[1.0, 0.0]], vec![[2.0, 1e7]]], 1, &o),
            Err(HirError::NonFiniteSample {
                sequence: 1,
                sample: 0,
                component: 1,
                ..
            })
        ));
        assert!(matches!(
            train(
                &[vec![[1.0, 0.0]; 5]],
                1,
                &TrainOptions {
                    restarts: 0,
                    ..o.clone()
                }
            ),
            Err(HirError::InvalidOption {
                name: "restarts",
                ..
            })
        ));
        let finite = |m: &GaussianHmm| {
            m.pi()
                .iter()
                .chain(m.transitions_row_major())
                .all(|v| v.is_finite())
                && m.states().iter().all(|s| {
                    let c = s.emission.covariance_n2();
                    s.emission.mean_n().iter().all(|v| v.is_finite())
                        && c.iter().all(|v| v.is_finite())
                        && s.sector_angle_rad.is_finite()
                })
        };
        // One sample, one state.
        let r = train(&[vec![[8.0, 1.0]]], 1, &o).unwrap();
        assert!(finite(&r.model) && r.log_likelihood.is_finite());
        // Constant force, several states; and a sequence of length one next to a long one.
        let r = train(&[vec![[10.0, 0.0]; 300], vec![[10.0, 0.0]]], 4, &o).unwrap();
        assert!(finite(&r.model) && r.log_likelihood.is_finite());
        // All-zero force (joystick never touched).
        let r = train(&[vec![[0.0, 0.0]; 100]], 3, &o).unwrap();
        assert!(finite(&r.model) && r.log_likelihood.is_finite());
    }
}
