//! The SQP's quadratic programs on clarabel: a fixed sparsity pattern built once, numeric values
//! scattered into it every iteration, and a solver that is created once and then updated in place
//! (`update_P`, `update_A`, `update_q`, `update_b`), which skips clarabel's setup (equilibration,
//! KKT assembly, AMD ordering and symbolic factorisation) on every later solve.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

/// A CSC pattern plus the map from emission order to CSC slot (duplicates are summed).
#[derive(Debug, Clone)]
pub struct Pattern {
    /// Matrix with the pattern; `nzval` holds the current values.
    pub mat: CscMatrix<f64>,
    /// CSC slot of each emitted entry.
    pub map: Vec<usize>,
}

impl Pattern {
    /// Builds the pattern of an `m x n` matrix from entries `(row, col)` in emission order.
    pub fn new(m: usize, n: usize, entries: &[(usize, usize)]) -> Self {
        let mut order: Vec<usize> = (0..entries.len()).collect();
        order.sort_unstable_by_key(|&e| (entries[e].1, entries[e].0));
        let mut colptr = vec![0usize; n + 1];
        let mut rowval = Vec::with_capacity(entries.len());
        let mut map = vec![0usize; entries.len()];
        let mut last: Option<(usize, usize)> = None;
        for &e in &order {
            let (r, c) = entries[e];
            if last != Some((r, c)) {
                rowval.push(r);
                colptr[c + 1] += 1;
                last = Some((r, c));
            }
            map[e] = rowval.len() - 1;
        }
        for c in 0..n {
            colptr[c + 1] += colptr[c];
        }
        let nnz = rowval.len();
        Self {
            mat: CscMatrix::new(m, n, colptr, rowval, vec![0.0; nnz]),
            map,
        }
    }

    /// Zeroes the values before a new scatter.
    pub fn clear(&mut self) {
        self.mat.nzval.iter_mut().for_each(|v| *v = 0.0);
    }

    /// Adds the value of emitted entry `pos`.
    pub fn add(&mut self, pos: usize, val: f64) {
        self.mat.nzval[self.map[pos]] += val;
    }
}

/// Cone layout of the QP rows: `n_eq` equality rows first, then `n_ineq` rows `A x <= b`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rows {
    /// Equality rows.
    pub n_eq: usize,
    /// Inequality rows.
    pub n_ineq: usize,
}

/// Why a QP solve produced no usable step.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum QpFailure {
    /// clarabel stopped on its iteration cap or without progress: the QP is badly conditioned
    /// at this trust-region radius (a failed step for the SQP, not a fatal error).
    Stalled(String),
    /// Primal or dual infeasible, or any other status.
    Failed(String),
}

impl std::fmt::Display for QpFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Stalled(s) => write!(f, "stalled: {s}"),
            Self::Failed(s) => f.write_str(s),
        }
    }
}

/// The clarabel solver for one QP structure.
pub struct QpSolver {
    solver: Option<DefaultSolver<f64>>,
    rows: Rows,
    refine: bool,
    tol_gap: f64,
    max_iter: u32,
    /// Solves done.
    pub solves: usize,
    /// Interior-point iterations of the last solve.
    pub last_iterations: u32,
    /// clarabel's own time of the last solve, s.
    pub last_time_s: f64,
}

/// Result of one QP solve, borrowed from the solver.
pub struct QpResult<'a> {
    /// Primal solution.
    pub x: &'a [f64],
    /// Duals of the rows.
    pub z: &'a [f64],
}

impl QpSolver {
    /// An empty solver for the given row layout (created at the first solve), with clarabel's
    /// iterative refinement on or off, its absolute and relative duality-gap tolerance and its
    /// interior-point iteration cap.
    pub fn new(rows: Rows, refine: bool, tol_gap: f64, max_iter: u32) -> Self {
        Self {
            solver: None,
            rows,
            refine,
            tol_gap,
            max_iter,
            solves: 0,
            last_iterations: 0,
            last_time_s: 0.0,
        }
    }

    fn settings(&self, time_limit_s: f64) -> DefaultSettings<f64> {
        DefaultSettings {
            verbose: false,
            presolve_enable: false,
            input_sparse_dropzeros: false,
            max_iter: self.max_iter,
            time_limit: time_limit_s,
            iterative_refinement_enable: self.refine,
            tol_gap_abs: self.tol_gap,
            tol_gap_rel: self.tol_gap,
            ..DefaultSettings::default()
        }
    }

    /// Solves `min 1/2 x'Px + q'x  s.t.  A x = b (first rows), A x <= b (rest)`. With
    /// `rebuild`, a new clarabel solver is set up; otherwise the existing one is updated.
    #[allow(clippy::ptr_arg)] // clarabel's update_q/update_b take sized data (Vec).
    pub fn solve(
        &mut self,
        p: &CscMatrix<f64>,
        q: &Vec<f64>,
        a: &CscMatrix<f64>,
        b: &Vec<f64>,
        rebuild: bool,
        time_limit_s: f64,
    ) -> Result<QpResult<'_>, QpFailure> {
        let cones = [
            SupportedConeT::ZeroConeT(self.rows.n_eq),
            SupportedConeT::NonnegativeConeT(self.rows.n_ineq),
        ];
        let fresh = rebuild || self.solver.is_none();
        if fresh {
            let s = DefaultSolver::new(p, q, a, b, &cones, self.settings(time_limit_s))
                .map_err(|e| QpFailure::Failed(format!("setup: {e}")))?;
            self.solver = Some(s);
        }
        let Some(solver) = self.solver.as_mut() else {
            return Err(QpFailure::Failed("solver missing".into()));
        };
        if !fresh {
            solver
                .update_P(&p.nzval)
                .map_err(|e| QpFailure::Failed(format!("update_P: {e}")))?;
            solver
                .update_A(&a.nzval)
                .map_err(|e| QpFailure::Failed(format!("update_A: {e}")))?;
            solver
                .update_q(q)
                .map_err(|e| QpFailure::Failed(format!("update_q: {e}")))?;
            solver
                .update_b(b)
                .map_err(|e| QpFailure::Failed(format!("update_b: {e}")))?;
        }
        solver.solve();
        self.solves += 1;
        self.last_iterations = solver.solution.iterations;
        self.last_time_s = solver.solution.solve_time;
        match solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => Ok(QpResult {
                x: &solver.solution.x,
                z: &solver.solution.z,
            }),
            other @ (SolverStatus::MaxIterations
            | SolverStatus::InsufficientProgress
            | SolverStatus::NumericalError) => Err(QpFailure::Stalled(format!("{other:?}"))),
            other => Err(QpFailure::Failed(format!("{other:?}"))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pattern_sums_duplicates_and_sorts_rows() {
        let mut p = Pattern::new(2, 2, &[(1, 1), (0, 0), (0, 1), (1, 1)]);
        assert_eq!(p.mat.colptr, vec![0, 1, 3]);
        assert_eq!(p.mat.rowval, vec![0, 0, 1]);
        p.clear();
        p.add(0, 2.0);
        p.add(3, 3.0);
        p.add(1, 1.0);
        assert_eq!(p.mat.nzval, vec![1.0, 0.0, 5.0]);
    }

    #[test]
    fn solves_and_updates_a_small_qp() {
        // min x^2 + y^2 - 2x  s.t. x + y = 1, x <= b.
        let pp = Pattern::new(2, 2, &[(0, 0), (1, 1)]);
        let mut p = pp.mat.clone();
        p.nzval = vec![2.0, 2.0];
        let ap = Pattern::new(2, 2, &[(0, 0), (0, 1), (1, 0)]);
        let mut a = ap.mat.clone();
        a.nzval = vec![1.0, 1.0, 1.0];
        let mut s = QpSolver::new(Rows { n_eq: 1, n_ineq: 1 }, true, 1e-8, 50);
        let r = s
            .solve(&p, &vec![-2.0, 0.0], &a, &vec![1.0, 10.0], false, 1.0)
            .unwrap();
        assert!((r.x[0] - 1.0).abs() < 1e-6 && r.x[1].abs() < 1e-6);
        let r = s
            .solve(&p, &vec![-2.0, 0.0], &a, &vec![1.0, 0.25], false, 1.0)
            .unwrap();
        assert!((r.x[0] - 0.25).abs() < 1e-6, "{:?}", r.x);
        // Infeasible: x + y = 1 and x <= -1, y free -> feasible; make it infeasible by x = ... fine.
        assert_eq!(s.solves, 2);
    }

    #[test]
    fn infeasible_qp_is_an_error() {
        let pp = Pattern::new(1, 1, &[(0, 0)]);
        let mut p = pp.mat.clone();
        p.nzval = vec![1.0];
        let ap = Pattern::new(2, 1, &[(0, 0), (1, 0)]);
        let mut a = ap.mat.clone();
        a.nzval = vec![1.0, -1.0];
        // x <= -1 and -x <= -1 (x >= 1).
        let mut s = QpSolver::new(Rows { n_eq: 0, n_ineq: 2 }, true, 1e-8, 50);
        let e = s
            .solve(&p, &vec![0.0], &a, &vec![-1.0, -1.0], false, 1.0)
            .err()
            .unwrap();
        assert!(
            matches!(&e, QpFailure::Failed(s) if s.contains("Infeasible")),
            "{e}"
        );
    }

    #[test]
    fn iteration_cap_is_a_stall_not_a_failure() {
        // A well-posed QP that needs more than one interior-point iteration.
        let pp = Pattern::new(2, 2, &[(0, 0), (1, 1)]);
        let mut p = pp.mat.clone();
        p.nzval = vec![2.0, 2.0];
        let ap = Pattern::new(2, 2, &[(0, 0), (1, 1)]);
        let mut a = ap.mat.clone();
        a.nzval = vec![1.0, 1.0];
        let mut s = QpSolver::new(Rows { n_eq: 0, n_ineq: 2 }, false, 1e-8, 1);
        let e = s
            .solve(&p, &vec![-2.0, -2.0], &a, &vec![0.5, 0.5], false, 1.0)
            .err()
            .unwrap();
        assert!(
            matches!(&e, QpFailure::Stalled(s) if s.contains("MaxIterations")),
            "{e}"
        );
    }
}
