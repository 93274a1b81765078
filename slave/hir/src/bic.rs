//! Choosing the number of hidden states by the Bayesian Information Criterion (paper eqs. 10-12).
//!
//! `BIC = -2 ln L + kappa ln n` with `n` the total number of samples and, for 2-D forces with full
//! covariances, `kappa = (N - 1) + 2N + 3N + N(N - 1) = N^2 + 5N - 1`. Each `N` of the sweep is
//! trained with [`super::train`] (all its restarts); the smallest BIC wins (ties: the smaller `N`).

use std::time::Instant;

use super::baum_welch::{train_with_progress, TrainOptions, TrainResult};
use super::HirError;

/// Number of free parameters of an `n_states` model with 2-D full-covariance emissions (eq. 12).
pub fn kappa(n_states: usize) -> usize {
    let n = n_states;
    (n * n + 5 * n).saturating_sub(1)
}

/// `-2 ln L + kappa ln n` (eq. 10).
pub fn bic(log_likelihood: f64, n_states: usize, n_samples: usize) -> f64 {
    -2.0 * log_likelihood + kappa(n_states) as f64 * (n_samples.max(1) as f64).ln()
}

/// One row of the BIC table.
#[derive(Debug, Clone, PartialEq)]
pub struct BicRow {
    /// Number of states.
    pub n_states: usize,
    /// Best log-likelihood over the restarts.
    pub log_likelihood: f64,
    /// Free parameters (eq. 12).
    pub kappa: usize,
    /// BIC (eq. 10).
    pub bic: f64,
    /// Baum-Welch iterations of the kept restart.
    pub iterations: usize,
    /// Wall time of all restarts for this `N` (s; informative only).
    pub fit_s: f64,
}

/// Result of the sweep.
#[derive(Debug, Clone)]
pub struct BicSelection {
    /// One row per `N`, in sweep order.
    pub rows: Vec<BicRow>,
    /// The `N` with the smallest BIC.
    pub best_n_states: usize,
    /// The trained model for `best_n_states`.
    pub best: TrainResult,
}

/// Trains every `N` in `states` and returns the table and the BIC-optimal model.
/// `on_restart(n_states, restart)` is called after every restart (progress reporting).
pub fn select_by_bic(
    sequences: &[Vec<[f64; 2]>],
    states: impl IntoIterator<Item = usize>,
    options: &TrainOptions,
    on_restart: &mut dyn FnMut(usize, usize),
) -> Result<BicSelection, HirError> {
    let mut rows = Vec::new();
    let mut best: Option<(f64, TrainResult)> = None;
    for n in states {
        let start = Instant::now();
        let result = train_with_progress(sequences, n, options, &mut |r| on_restart(n, r))?;
        let row = BicRow {
            n_states: n,
            log_likelihood: result.log_likelihood,
            kappa: kappa(n),
            bic: bic(result.log_likelihood, n, result.n_samples),
            iterations: result.iterations,
            fit_s: start.elapsed().as_secs_f64(),
        };
        if best.as_ref().is_none_or(|(b, _)| row.bic < *b) {
            best = Some((row.bic, result));
        }
        rows.push(row);
    }
    let (_, best) = best.ok_or(HirError::InvalidOption {
        name: "states",
        value: "(empty range)".into(),
        reason: "the sweep needs at least one number of states",
    })?;
    Ok(BicSelection {
        best_n_states: best.model.n_states(),
        rows,
        best,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kappa_matches_eq_12_and_eq_11() {
        for n in 1..20 {
            let eq11 = (n - 1) + 2 * n + 3 * n + n * (n - 1);
            assert_eq!(kappa(n), eq11);
            assert_eq!(kappa(n), n * n + 5 * n - 1);
        }
        assert_eq!(kappa(8), 103);
        assert!((bic(-100.0, 2, 100) - (200.0 + 13.0 * 100f64.ln())).abs() < 1e-9);
    }

    #[test]
    fn empty_sweep_is_an_error() {
        let data = vec![vec![[1.0, 0.0]; 10]];
        let e = select_by_bic(
            &data,
            std::iter::empty(),
            &TrainOptions::default(),
            &mut |_, _| {},
        );
        assert!(matches!(
            e,
            Err(HirError::InvalidOption { name: "states", .. })
        ));
    }
}
