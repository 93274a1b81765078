//! Index layout of the decision vector and of the elastic slacks of the SQP's QP.
//!
//! Decision vector `z` (length `7N + 6`): node k holds `[x, y, theta, v, phi]` at `7k..7k+5`
//! and, for `k < N`, the interval control `[a, omega]` at `7k+5..7k+7`; `t_f` is last.
//! The QP appends one elastic slack per dynamics defect (`5N`) and, with boxes, one per disk
//! centre coordinate of each interior node (`4(N-1)`).

/// Index helpers for a transcription with `n` intervals.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Number of intervals N.
    pub n: usize,
    /// Whether box constraints (and their slacks) are present.
    pub with_boxes: bool,
}

/// State component offsets inside a node.
pub const X: usize = 0;
/// Offset of y.
pub const Y: usize = 1;
/// Offset of theta.
pub const TH: usize = 2;
/// Offset of v.
pub const V: usize = 3;
/// Offset of phi.
pub const PHI: usize = 4;

impl Layout {
    /// Index of state component `i` of node `k`.
    pub fn s(&self, k: usize, i: usize) -> usize {
        7 * k + i
    }
    /// Index of control component `j` (0 = a, 1 = omega) of interval `k`.
    pub fn u(&self, k: usize, j: usize) -> usize {
        7 * k + 5 + j
    }
    /// Index of t_f.
    pub fn tf(&self) -> usize {
        7 * self.n + 5
    }
    /// Length of the decision vector z.
    pub fn nz(&self) -> usize {
        7 * self.n + 6
    }
    /// Number of interior nodes carrying box constraints.
    pub fn n_box_nodes(&self) -> usize {
        if self.with_boxes {
            self.n.saturating_sub(1)
        } else {
            0
        }
    }
    /// Index (in the QP vector) of the slack of defect `i` of interval `k`.
    pub fn dyn_slack(&self, k: usize, i: usize) -> usize {
        self.nz() + 5 * k + i
    }
    /// Index of the slack of box coordinate `c` (0 front x, 1 front y, 2 rear x, 3 rear y) of
    /// interior node `k` (1..N-1).
    pub fn box_slack(&self, k: usize, c: usize) -> usize {
        self.nz() + 5 * self.n + 4 * (k - 1) + c
    }
    /// Number of QP variables (z step plus slacks).
    pub fn n_qp(&self) -> usize {
        self.nz() + 5 * self.n + 4 * self.n_box_nodes()
    }
    /// The six active inputs of interval k: theta_k, v_k, phi_k, a_k, omega_k, t_f.
    pub fn active(&self, k: usize) -> [usize; 6] {
        [
            self.s(k, TH),
            self.s(k, V),
            self.s(k, PHI),
            self.u(k, 0),
            self.u(k, 1),
            self.tf(),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indices_are_a_bijection() {
        let l = Layout {
            n: 4,
            with_boxes: true,
        };
        let mut seen = vec![false; l.n_qp()];
        let mut mark = |i: usize| {
            assert!(!seen[i], "index {i} used twice");
            seen[i] = true;
        };
        for k in 0..=l.n {
            for i in 0..5 {
                mark(l.s(k, i));
            }
        }
        for k in 0..l.n {
            mark(l.u(k, 0));
            mark(l.u(k, 1));
            for i in 0..5 {
                mark(l.dyn_slack(k, i));
            }
        }
        mark(l.tf());
        for k in 1..l.n {
            for c in 0..4 {
                mark(l.box_slack(k, c));
            }
        }
        assert!(seen.iter().all(|&s| s));
    }
}
