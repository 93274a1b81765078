//! The 2-D Gaussian emission density of one hidden state (paper eq. 2), with full covariance.
//!
//! The covariance is held as a nalgebra [`Matrix2`]; its inverse and log-normaliser are cached so
//! that [`Gaussian2::log_pdf`] is a handful of multiply-adds (it runs once per state per sample).

use nalgebra::Matrix2;

use super::HirError;

/// A bivariate normal density `N(mean, covariance)` over forces in newtons.
#[derive(Debug, Clone, PartialEq)]
pub struct Gaussian2 {
    mean_n: [f64; 2],
    covariance_n2: Matrix2<f64>,
    /// Upper triangle of the inverse covariance: (xx, xy, yy).
    precision: [f64; 3],
    /// `-ln(2 pi) - 0.5 ln det(covariance)`.
    log_norm: f64,
}

impl Gaussian2 {
    /// Builds the density; the covariance must be finite, symmetric (within 1e-9 relative) and
    /// positive definite. `field` names the owner in error messages (e.g. `states[3]`).
    pub fn new(
        mean_n: [f64; 2],
        covariance_n2: Matrix2<f64>,
        field: &str,
    ) -> Result<Self, HirError> {
        if !mean_n.iter().all(|v| v.is_finite()) {
            return Err(HirError::InvalidModel {
                field: format!("{field}.mean_n"),
                reason: format!("not finite: {mean_n:?}"),
            });
        }
        let (a, b, b2, c) = (
            covariance_n2[(0, 0)],
            covariance_n2[(0, 1)],
            covariance_n2[(1, 0)],
            covariance_n2[(1, 1)],
        );
        if ![a, b, b2, c].iter().all(|v| v.is_finite()) {
            return Err(HirError::InvalidModel {
                field: format!("{field}.covariance_n2"),
                reason: format!("not finite: [[{a}, {b}], [{b2}, {c}]]"),
            });
        }
        if (b - b2).abs() > 1e-9 * (a.abs() + c.abs()).max(1e-300) {
            return Err(HirError::InvalidModel {
                field: format!("{field}.covariance_n2"),
                reason: format!("not symmetric: off-diagonals {b} and {b2}"),
            });
        }
        let det = a * c - b * b;
        if a <= 0.0 || c <= 0.0 || det <= 0.0 || !det.is_finite() {
            return Err(HirError::InvalidModel {
                field: format!("{field}.covariance_n2"),
                reason: format!("not positive definite: [[{a}, {b}], [{b}, {c}]], det {det}"),
            });
        }
        let sym = Matrix2::new(a, b, b, c);
        Ok(Self {
            mean_n,
            covariance_n2: sym,
            precision: [c / det, -b / det, a / det],
            log_norm: -(2.0 * std::f64::consts::PI).ln() - 0.5 * det.ln(),
        })
    }

    /// Replaces mean and covariance in place when the covariance is finite, symmetric and
    /// positive definite (it is symmetrised from its upper triangle); returns `false` and leaves
    /// the density unchanged otherwise. Never allocates (online adaptation).
    pub(crate) fn try_set(&mut self, mean_n: [f64; 2], covariance_n2: Matrix2<f64>) -> bool {
        let (a, b, c) = (
            covariance_n2[(0, 0)],
            covariance_n2[(0, 1)],
            covariance_n2[(1, 1)],
        );
        let det = a * c - b * b;
        let finite = mean_n
            .iter()
            .chain([a, b, c, det].iter())
            .all(|v| v.is_finite());
        if !finite || a <= 0.0 || c <= 0.0 || det <= 0.0 {
            return false;
        }
        self.mean_n = mean_n;
        self.covariance_n2 = Matrix2::new(a, b, b, c);
        self.precision = [c / det, -b / det, a / det];
        self.log_norm = -(2.0 * std::f64::consts::PI).ln() - 0.5 * det.ln();
        true
    }

    /// Mean force (N).
    pub fn mean_n(&self) -> [f64; 2] {
        self.mean_n
    }

    /// Covariance (N^2).
    pub fn covariance_n2(&self) -> Matrix2<f64> {
        self.covariance_n2
    }

    /// Natural log of the density at force `x_n`.
    #[inline]
    pub fn log_pdf(&self, x_n: [f64; 2]) -> f64 {
        let dx = x_n[0] - self.mean_n[0];
        let dy = x_n[1] - self.mean_n[1];
        let [pxx, pxy, pyy] = self.precision;
        let q = pxx * dx * dx + 2.0 * pxy * dx * dy + pyy * dy * dy;
        self.log_norm - 0.5 * q
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_pdf_matches_closed_form_for_isotropic_density() {
        let g = Gaussian2::new([1.0, -2.0], Matrix2::new(4.0, 0.0, 0.0, 4.0), "g").unwrap();
        // At the mean: 1 / (2 pi * 4).
        let at_mean = g.log_pdf([1.0, -2.0]);
        assert!((at_mean - (1.0 / (8.0 * std::f64::consts::PI)).ln()).abs() < 1e-12);
        // One sigma away along x: exp(-0.5) smaller.
        assert!((g.log_pdf([3.0, -2.0]) - (at_mean - 0.5)).abs() < 1e-12);
    }

    #[test]
    fn correlated_density_uses_full_inverse() {
        let cov = Matrix2::new(2.0, 0.8, 0.8, 1.0);
        let g = Gaussian2::new([0.0, 0.0], cov, "g").unwrap();
        let inv = cov.try_inverse().unwrap();
        let x = nalgebra::Vector2::new(0.7, -1.3);
        let q = (x.transpose() * inv * x)[(0, 0)];
        let expected = -(2.0 * std::f64::consts::PI).ln() - 0.5 * cov.determinant().ln() - 0.5 * q;
        assert!((g.log_pdf([0.7, -1.3]) - expected).abs() < 1e-12);
    }

    #[test]
    fn rejects_singular_asymmetric_and_non_finite_covariances() {
        let e =
            Gaussian2::new([0.0, 0.0], Matrix2::new(1.0, 1.0, 1.0, 1.0), "states[2]").unwrap_err();
        assert!(e.to_string().contains("states[2].covariance_n2"), "{e}");
        assert!(Gaussian2::new([0.0, 0.0], Matrix2::new(1.0, 0.5, 0.1, 1.0), "g").is_err());
        assert!(Gaussian2::new([0.0, f64::NAN], Matrix2::identity(), "g").is_err());
        assert!(Gaussian2::new([0.0, 0.0], Matrix2::new(-1.0, 0.0, 0.0, 1.0), "g").is_err());
    }
}
