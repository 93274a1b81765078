//! Index layout of the decision vector and of the elastic slacks of the SQP's QP.
//!
//! Decision vector `z` (length `8N + 5`): node k holds `[x, y, theta, v, phi]` at `8k..8k+5`
//! and, for `k < N`, the interval control `[a, omega]` at `8k+5..8k+7` and the interval's step
//! length `h_k` at `8k+7`. The step lengths are tied by the linear equalities
//! `h_k = h_{k+1}` and `t_f = sum h_k`: one global `t_f` column would couple every interval and
//! make the KKT matrix dense (fill-in in the LDL factor); per-interval copies keep it banded.
//! The QP appends two elastic slacks `p, q >= 0` per dynamics defect (`10N`; the defect row is
//! `c + J d = p - q`, whose slacks have degree one in the KKT graph and cause no fill-in) and,
//! with boxes, one per disk centre coordinate of each interior node (`4(N-1)`). The hard QP form
//! has no dynamics slacks, and optionally no box slacks either ([`Layout::box_slacks`]).

/// Index helpers for a transcription with `n` intervals.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Number of intervals N.
    pub n: usize,
    /// Whether box constraints (and their slacks) are present.
    pub with_boxes: bool,
    /// Whether the QP has elastic slacks on the dynamics (S-l1-QP) or hard linearised dynamics.
    pub elastic: bool,
    /// Whether the box rows have elastic slacks (always in the elastic form; optional in the
    /// hard form).
    pub box_slacks: bool,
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
        8 * k + i
    }
    /// Index of control component `j` (0 = a, 1 = omega) of interval `k`.
    pub fn u(&self, k: usize, j: usize) -> usize {
        8 * k + 5 + j
    }
    /// Index of the step length h_k of interval `k`.
    pub fn h(&self, k: usize) -> usize {
        8 * k + 7
    }
    /// Length of the decision vector z.
    pub fn nz(&self) -> usize {
        8 * self.n + 5
    }
    /// Final time `sum h_k` of z.
    pub fn t_f(&self, z: &[f64]) -> f64 {
        (0..self.n).map(|k| z[self.h(k)]).sum()
    }
    /// Number of interior nodes carrying box constraints.
    pub fn n_box_nodes(&self) -> usize {
        if self.with_boxes {
            self.n.saturating_sub(1)
        } else {
            0
        }
    }
    /// Index (in the QP vector) of the positive-part slack `p` of defect `i` of interval `k`;
    /// the negative part `q` follows it.
    pub fn dyn_slack(&self, k: usize, i: usize) -> usize {
        self.nz() + 10 * k + 2 * i
    }
    /// Index of the slack of box coordinate `c` (0 front x, 1 front y, 2 rear x, 3 rear y) of
    /// interior node `k` (1..N-1).
    pub fn box_slack(&self, k: usize, c: usize) -> usize {
        self.nz() + self.n_dyn_slacks() + 4 * (k - 1) + c
    }
    /// Number of dynamics slacks of the QP (`10N` elastic, 0 hard).
    pub fn n_dyn_slacks(&self) -> usize {
        if self.elastic {
            10 * self.n
        } else {
            0
        }
    }
    /// Number of box slacks of the QP (`4(N-1)` with boxes and box slacks, else 0).
    pub fn n_box_slacks(&self) -> usize {
        if self.box_slacks {
            4 * self.n_box_nodes()
        } else {
            0
        }
    }
    /// Whether the box rows are elastic.
    pub fn elastic_boxes(&self) -> bool {
        self.box_slacks
    }
    /// QP rows per box coordinate: upper, lower (and slack >= 0 with box slacks).
    pub fn box_rows(&self) -> usize {
        if self.box_slacks {
            3
        } else {
            2
        }
    }
    /// Number of QP variables (z step plus slacks).
    pub fn n_qp(&self) -> usize {
        self.nz() + self.n_dyn_slacks() + self.n_box_slacks()
    }
    /// Node k's state `[x, y, theta, v, phi]`, interval k's control `[a, omega]` and its step
    /// length `h_k`, read from `z` (the inputs of the interval's RK4 map).
    pub fn interval_inputs(&self, z: &[f64], k: usize) -> ([f64; 5], [f64; 2], f64) {
        let s = std::array::from_fn(|i| z[self.s(k, i)]);
        (s, [z[self.u(k, 0)], z[self.u(k, 1)]], z[self.h(k)])
    }

    /// The six active inputs of interval k: theta_k, v_k, phi_k, a_k, omega_k, h_k.
    pub fn active(&self, k: usize) -> [usize; 6] {
        [
            self.s(k, TH),
            self.s(k, V),
            self.s(k, PHI),
            self.u(k, 0),
            self.u(k, 1),
            self.h(k),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interval_inputs_reads_node_state_control_and_step() {
        let l = Layout {
            n: 3,
            with_boxes: false,
            elastic: false,
            box_slacks: false,
        };
        let z: Vec<f64> = (0..l.nz()).map(|i| i as f64).collect();
        let (s, u, h) = l.interval_inputs(&z, 1);
        assert_eq!(s, [8.0, 9.0, 10.0, 11.0, 12.0]);
        assert_eq!(u, [13.0, 14.0]);
        assert_eq!(h, 15.0);
    }

    #[test]
    fn indices_are_a_bijection() {
        let l = Layout {
            n: 4,
            with_boxes: true,
            elastic: true,
            box_slacks: true,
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
            mark(l.h(k));
            for i in 0..5 {
                mark(l.dyn_slack(k, i));
                mark(l.dyn_slack(k, i) + 1);
            }
        }
        for k in 1..l.n {
            for c in 0..4 {
                mark(l.box_slack(k, c));
            }
        }
        assert!(seen.iter().all(|&s| s));
    }
}

#[cfg(test)]
mod hard_tests {
    use super::*;

    #[test]
    fn hard_form_without_box_slacks_has_only_the_step() {
        let l = Layout {
            n: 4,
            with_boxes: true,
            elastic: false,
            box_slacks: false,
        };
        assert_eq!(l.n_qp(), l.nz());
        assert_eq!(l.box_rows(), 2);
        let e = Layout {
            elastic: true,
            box_slacks: true,
            ..l
        };
        assert_eq!(e.n_qp(), e.nz() + 10 * 4 + 4 * 3);
        assert_eq!(e.box_rows(), 3);
    }
}
