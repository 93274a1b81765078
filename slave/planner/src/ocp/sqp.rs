//! The SQP iteration (trust-region SQP on S-l1-QP subproblems, Fletcher) for the transcription
//! of [`super`].
//!
//! Each iteration linearises at `z` and solves one QP in the step `d`:
//!
//! ```text
//! min  grad f' d + 1/2 d' H d + mu * (sum (p + q) + sum e)
//! s.t. c_ki + J_ki d = p_ki - q_ki,  p, q >= 0              (dynamics, elastic form)
//!      lo - e <= centre + G d <= hi + e,  e >= 0             (boxes, elastic)
//!      d_j = 0 for fixed boundary values, d_hk = d_h(k+1)
//!      max(lb_j - z_j, -r s_j) <= d_j <= min(ub_j - z_j, r s_j)   (bounds and trust region)
//! ```
//!
//! In the hard form (used once the max violation is below
//! [`OcpOptions::hard_qp_below_violation`](super::OcpOptions)) the dynamics rows have no `p, q`
//! (and, with `hard_qp_drops_box_slacks`, the box rows no `e`): a smaller KKT system; if such a
//! QP is infeasible or stalls, the elastic form is solved instead and used for the next three
//! iterations. `s_j` scales the trust-region radius `r` per variable kind (1 m for x, y; 0.5 rad
//! for theta; 1 m/s for v; 0.4 rad for phi; 1 m/s^2 for a; 0.35 rad/s for omega; a quarter of
//! the initial step length for h). A QP that hits clarabel's iteration cap
//! (`qp_max_iterations`) is a failed step: the radius shrinks.
//!
//! # Step acceptance
//! Default ([`OcpOptions::filter_acceptance`]): a filter (Fletcher-Leyffer) on the objective `f`
//! and the l1 violation `h` (dynamics defects plus box violations). A trial point is acceptable
//! when, against every filter entry and the current point, it reduces `h` by a factor
//! `1 - 1e-5` or `f` by `1e-5 h`. A step whose model predicts an objective decrease of at least
//! `1e-4 h^2` (f-type) must also realise a tenth of it; other steps (h-type) add the current
//! point to the filter. Unlike an l1 merit function with a large penalty, the filter accepts the
//! full SQP step although its second-order defect growth (summed over all `5N` defects) is large
//! compared with the predicted objective decrease: with the merit function almost every plain
//! step was rejected (Maratos effect), so every iteration solved a second QP and the radius
//! oscillated. The merit mode (`phi = f + mu (||c||_1 + ||box violation||_1)`, ratio of actual
//! to predicted merit decrease) is kept as an option.
//!
//! A second-order correction (same QP, constraints re-centred on the values at the trial point,
//! `c(z + d) - J d`) is tried only when the plain step would be rejected (ratio below
//! `soc_below_rho`). The radius doubles after a good step that the trust region limited
//! (ratio > 0.75 with the filter) and shrinks after poor or rejected ones.
//!
//! `H` is the exact Hessian of the Lagrangian at the QP duals, one 6x6 block per interval
//! projected onto the PSD cone, plus `hessian_proximal * I`. `mu` (the QP's elastic penalty) is
//! raised to `penalty_growth * max |lambda|` whenever `2 max |lambda| > mu`, over the multipliers
//! not saturated at `mu`.
//!
//! # Termination
//! Optimal: max violation <= `tol_feasibility` and the predicted decrease (objective model and
//! linearised violation) <= `tol_optimality * max(1, |f|)`, or the objective changed by at most
//! `tol_objective_change` (relative) on `flat_steps_to_converge` feasible accepted steps in a row.
//! Feasible but not proven optimal: `max_failed_steps_when_feasible` rejected or stalled steps in
//! a row at a feasible iterate, the iteration limit, or a radius below `trust_region_min`.

// Index loops over several parallel arrays read better than zipped iterators here.
#![allow(clippy::needless_range_loop)]

use std::time::Instant;

use nalgebra::{Matrix6, SymmetricEigen};
use shared::state::{FullState, TrajectorySample};
use vehicle_model::trajectory::Trajectory;

use super::ad::{interval_derivatives, interval_value, packed, NH, NP};
use super::guess::{check_boundary, initial_iterate, validate};
use super::layout::{Layout, PHI, TH, V, X, Y};
use super::qp::{Pattern, QpFailure, QpSolver, Rows};
use super::{OcpError, OcpOptions, OcpSolution, OcpSpec};
use crate::types::NodeBoxes;

/// Large finite stand-in for "no bound" (clarabel rows must stay finite for data updates).
const BIG: f64 = 1e9;

/// All data of one SQP run, allocated once.
struct Sqp<'a> {
    spec: &'a OcpSpec<'a>,
    opts: &'a OcpOptions,
    lay: Layout,
    boxes: Option<&'a [NodeBoxes]>,
    lb: Vec<f64>,
    ub: Vec<f64>,
    scale: Vec<f64>,
    fixed: Vec<(usize, f64)>,
    /// Intervals `k` with an equality row `h_k = h_{k+1}` (see [`step_ties`]).
    ties: Vec<usize>,
    free: Vec<usize>,
    /// Current iterate and trial point.
    z: Vec<f64>,
    zt: Vec<f64>,
    /// Defects at z, trial defects.
    c: Vec<f64>,
    ct: Vec<f64>,
    /// Jacobians (t_f coordinates) and Hessians (h coordinates) per interval.
    jac: Vec<[[f64; NP]; 5]>,
    hes: Vec<[[f64; NH]; 5]>,
    /// Projected Lagrangian Hessian blocks (t_f coordinates).
    blk: Vec<[f64; NH]>,
    /// Multiplier estimates: dynamics (5N) and box coordinates (4 per interior node).
    lam_dyn: Vec<f64>,
    lam_box: Vec<f64>,
    /// Saved trial point while a second-order correction is tried.
    zt_keep: Vec<f64>,
    ct_keep: Vec<f64>,
    /// The QP form in use and the other one (elastic S-l1-QP / hard linearised dynamics).
    form: Form,
    other: Form,
    mu: f64,
    /// Filter acceptance (instead of the l1 merit): on, its entries `(f, h)`, the largest
    /// accepted violation, and whether the last ratio was of an h-type step.
    filter_on: bool,
    filter: Vec<(f64, f64)>,
    h_max: f64,
    last_h_type: bool,
}

/// One QP structure: its layout, sparsity patterns, vectors, clarabel solver and buffers.
struct Form {
    lay: Layout,
    a_pat: Pattern,
    p_pat: Pattern,
    /// Value buffers in emission order (scattered into the patterns).
    a_vals: Vec<f64>,
    p_vals: Vec<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
    /// First dynamics row (rows before it: fixed values, equal step lengths).
    row_dyn: usize,
    /// First box row.
    row_box: usize,
    qp: QpSolver,
    /// Primal and dual solution of the last QP and of the last second-order correction.
    x: Vec<f64>,
    duals: Vec<f64>,
    x_soc: Vec<f64>,
    duals_soc: Vec<f64>,
}

/// Solves the OCP; see the module docs.
pub fn solve(spec: &OcpSpec, opts: &OcpOptions) -> Result<OcpSolution, OcpError> {
    solve_counted(spec, opts).map_err(|(e, _, _)| e)
}

/// [`solve`], with the SQP iterations and QP solves spent attached to an error.
pub fn solve_counted(
    spec: &OcpSpec,
    opts: &OcpOptions,
) -> Result<OcpSolution, (OcpError, usize, usize)> {
    let t_start = Instant::now();
    validate(spec, opts).map_err(|e| (e, 0, 0))?;
    check_boundary(spec).map_err(|e| (e, 0, 0))?;
    let mut s = Sqp::new(spec, opts);
    s.run(t_start).map_err(|e| {
        let its = match &e {
            OcpError::NotConverged { iterations, .. }
            | OcpError::DeadlineExceeded { iterations, .. } => *iterations,
            OcpError::QpFailed { iteration, .. } => *iteration,
            _ => 0,
        };
        (e, its, s.qp_solves())
    })
}

fn put_state_bounds(lay: &Layout, spec: &OcpSpec, lb: &mut [f64], ub: &mut [f64]) {
    let v = spec.vehicle;
    for k in 0..=lay.n {
        for i in 0..5 {
            let j = lay.s(k, i);
            let lim = match i {
                V => v.v_max_mps,
                PHI => v.phi_max_rad,
                _ => BIG,
            };
            lb[j] = -lim;
            ub[j] = lim;
        }
    }
    for k in 0..lay.n {
        lb[lay.u(k, 0)] = -v.a_max_mps2;
        ub[lay.u(k, 0)] = v.a_max_mps2;
        lb[lay.u(k, 1)] = -v.omega_max_radps;
        ub[lay.u(k, 1)] = v.omega_max_radps;
    }
}

impl Form {
    /// An empty form (replaced in [`Sqp::new`]).
    fn placeholder(lay: Layout) -> Self {
        Self {
            lay,
            a_pat: Pattern::new(0, 0, &[]),
            p_pat: Pattern::new(0, 0, &[]),
            a_vals: Vec::new(),
            p_vals: Vec::new(),
            q: Vec::new(),
            b: Vec::new(),
            row_dyn: 0,
            row_box: 0,
            qp: QpSolver::new(Rows { n_eq: 0, n_ineq: 0 }, false, 1e-8, 50),
            x: Vec::new(),
            duals: Vec::new(),
            x_soc: Vec::new(),
            duals_soc: Vec::new(),
        }
    }
}

/// The intervals `k` whose step length is tied to the next one's (`h_k = h_{k+1}`). All of them
/// by default (one step length, `t_f = N h`). With [`OcpOptions::free_boundary_steps`] and at
/// least 3 intervals, the first interval (whose control is the start's) and, with
/// `fix_last_interval_control`, the last one (the goal's control) have their own step lengths:
/// a fixed control held for a whole uniform step can push the neighbouring node past a bound
/// (a connector ending at full lock with the steering still turning, `phi_N - omega h` past
/// `phi_max` for a long `h`), which made such OCPs locally infeasible.
fn step_ties(n: usize, opts: &OcpOptions) -> Vec<usize> {
    let free = opts.free_boundary_steps && n >= 3;
    let first = usize::from(free);
    let last = if free && opts.fix_last_interval_control {
        n - 2
    } else {
        n - 1
    };
    (first..last).collect()
}

impl<'a> Sqp<'a> {
    fn new(spec: &'a OcpSpec<'a>, opts: &'a OcpOptions) -> Self {
        let lay = Layout {
            n: spec.n_intervals,
            with_boxes: spec.boxes.is_some(),
            elastic: true,
            box_slacks: true,
        };
        let n = lay.n;
        let nz = lay.nz();
        let z = initial_iterate(spec, opts, &lay);
        let mut lb = vec![0.0; nz];
        let mut ub = vec![0.0; nz];
        put_state_bounds(&lay, spec, &mut lb, &mut ub);
        for k in 0..n {
            lb[lay.h(k)] = opts.t_f_min_s / n as f64;
            ub[lay.h(k)] = opts.t_f_max_s / n as f64;
        }
        let mut scale = vec![1.0; nz];
        for k in 0..=n {
            scale[lay.s(k, TH)] = 0.5;
            scale[lay.s(k, PHI)] = 0.4;
            if k < n {
                scale[lay.u(k, 1)] = 0.35;
            }
        }
        let h_scale = (0.25 * lay.t_f(&z) / n as f64).max(1e-3);
        for k in 0..n {
            scale[lay.h(k)] = h_scale;
        }
        // Fixed values: both boundary states and the first (and optionally last) control.
        let mut fixed = Vec::with_capacity(14);
        for i in 0..5 {
            fixed.push((lay.s(0, i), z[lay.s(0, i)]));
        }
        for i in 0..5 {
            fixed.push((lay.s(n, i), z[lay.s(n, i)]));
        }
        fixed.push((lay.u(0, 0), spec.start.a_mps2));
        fixed.push((lay.u(0, 1), spec.start.omega_radps));
        if opts.fix_last_interval_control && n >= 2 {
            fixed.push((lay.u(n - 1, 0), spec.goal.a_mps2));
            fixed.push((lay.u(n - 1, 1), spec.goal.omega_radps));
        }
        let mut is_fixed = vec![false; nz];
        for &(j, _) in &fixed {
            is_fixed[j] = true;
        }
        // Step-length ties h_k = h_{k+1}: all of them, or (`free_boundary_steps`) all but those
        // of the first interval and, with a fixed last control, the last one, whose controls
        // are fixed by the boundary states.
        let ties = step_ties(n, opts);
        // Variables with bound and trust-region rows: all but the fixed ones and the step
        // lengths tied to the previous one.
        for &k in &ties {
            is_fixed[lay.h(k + 1)] = true;
        }
        let free: Vec<usize> = (0..nz).filter(|&j| !is_fixed[j]).collect();
        let n_box = lay.n_box_nodes();
        let mut s = Self {
            spec,
            opts,
            lay,
            boxes: spec.boxes,
            lb,
            ub,
            scale,
            fixed,
            ties,
            free,
            zt: z.clone(),
            z,
            c: vec![0.0; 5 * n],
            ct: vec![0.0; 5 * n],
            jac: vec![[[0.0; NP]; 5]; n],
            hes: vec![[[0.0; NH]; 5]; n],
            blk: vec![[0.0; NH]; n],
            lam_dyn: vec![0.0; 5 * n],
            lam_box: vec![0.0; 4 * n_box],
            zt_keep: vec![0.0; nz],
            ct_keep: vec![0.0; 5 * n],
            form: Form::placeholder(lay),
            other: Form::placeholder(lay),
            mu: opts.penalty_initial,
            filter_on: opts.filter_acceptance,
            filter: Vec::with_capacity(64),
            h_max: f64::INFINITY,
            last_h_type: false,
        };
        // Build the hard form, stash it, then build the elastic one (the starting form).
        for elastic in [false, true] {
            let flay = Layout {
                elastic,
                box_slacks: elastic || !opts.hard_qp_drops_box_slacks,
                ..lay
            };
            let n_fixed = s.fixed.len();
            let row_dyn = n_fixed + s.ties.len();
            let n_eq = row_dyn + 5 * n;
            let row_box = n_eq + flay.n_dyn_slacks() + 2 * s.free.len();
            let m = row_box + 4 * flay.box_rows() * n_box;
            let rows = Rows {
                n_eq,
                n_ineq: m - n_eq,
            };
            let nq = flay.n_qp();
            s.form = Form {
                lay: flay,
                a_pat: Pattern::new(0, 0, &[]),
                p_pat: Pattern::new(0, 0, &[]),
                a_vals: Vec::new(),
                p_vals: Vec::new(),
                q: vec![0.0; nq],
                b: vec![0.0; m],
                row_dyn,
                row_box,
                qp: QpSolver::new(
                    rows,
                    opts.qp_iterative_refinement,
                    opts.qp_tol_gap,
                    opts.qp_max_iterations,
                ),
                x: vec![0.0; nq],
                duals: vec![0.0; m],
                x_soc: vec![0.0; nq],
                duals_soc: vec![0.0; m],
            };
            let mut a_entries = Vec::new();
            s.emit_a(&mut |r, c, _| a_entries.push((r, c)));
            s.form.a_pat = Pattern::new(m, nq, &a_entries);
            s.form.a_vals = Vec::with_capacity(a_entries.len());
            let mut p_entries = Vec::new();
            s.emit_p(&mut |r, c, _| p_entries.push((r, c)));
            s.form.p_pat = Pattern::new(nq, nq, &p_entries);
            s.form.p_vals = Vec::with_capacity(p_entries.len());
            if !elastic {
                std::mem::swap(&mut s.form, &mut s.other);
            }
        }
        s
    }

    /// Switches to the elastic (`true`) or hard (`false`) QP form, refilling its matrices.
    fn use_form(&mut self, elastic: bool) {
        if self.form.lay.elastic != elastic {
            std::mem::swap(&mut self.form, &mut self.other);
            self.fill_matrices();
        }
    }

    fn wheelbase(&self) -> f64 {
        self.spec.vehicle.wheelbase_m
    }

    /// Defects `c = F(s_k, u_k, h) - s_{k+1}` of `z` into `out`.
    fn defects(&self, z: &[f64], out: &mut [f64]) {
        let lay = self.lay;
        for k in 0..lay.n {
            let (s, u, h) = lay.interval_inputs(z, k);
            let f = interval_value(&s, &u, h, self.opts.rk4_substeps, self.wheelbase());
            for i in 0..5 {
                out[5 * k + i] = f[i] - z[lay.s(k + 1, i)];
            }
        }
    }

    /// Disk centre coordinate `c` (0 front x, 1 front y, 2 rear x, 3 rear y) of node k, its
    /// theta derivative and second derivative.
    fn centre(&self, z: &[f64], k: usize, c: usize) -> (f64, f64, f64) {
        let lay = self.lay;
        let veh = self.spec.vehicle;
        let off = if c < 2 {
            veh.front_disk_offset_m()
        } else {
            veh.rear_disk_offset_m()
        };
        let (sn, cs) = z[lay.s(k, TH)].sin_cos();
        if c.is_multiple_of(2) {
            (z[lay.s(k, X)] + off * cs, -off * sn, -off * cs)
        } else {
            (z[lay.s(k, Y)] + off * sn, off * cs, -off * sn)
        }
    }

    /// Box limits (lo, hi) of coordinate c at node k.
    fn limits(boxes: &[NodeBoxes], k: usize, c: usize) -> (f64, f64) {
        let bx = if c < 2 {
            &boxes[k].front
        } else {
            &boxes[k].rear
        };
        if c.is_multiple_of(2) {
            (bx.x_min, bx.x_max)
        } else {
            (bx.y_min, bx.y_max)
        }
    }

    /// Sum and max of box violations at z.
    fn box_violation(&self, z: &[f64]) -> (f64, f64) {
        let Some(boxes) = self.boxes else {
            return (0.0, 0.0);
        };
        let (mut sum, mut max) = (0.0f64, 0.0f64);
        for k in 1..self.lay.n {
            for c in 0..4 {
                let (val, _, _) = self.centre(z, k, c);
                let (lo, hi) = Self::limits(boxes, k, c);
                let v = (lo - val).max(val - hi).max(0.0);
                sum += v;
                max = max.max(v);
            }
        }
        (sum, max)
    }

    fn objective(&self, z: &[f64]) -> f64 {
        let lay = self.lay;
        let mut f = 0.0;
        for k in 0..lay.n {
            let a = z[lay.u(k, 0)];
            let w = z[lay.u(k, 1)];
            f += z[lay.h(k)] * (1.0 + self.opts.weight_a * a * a + self.opts.weight_omega * w * w);
        }
        f
    }

    /// Merit value, max violation.
    fn merit(&self, z: &[f64], c: &[f64]) -> (f64, f64) {
        let l1: f64 = c.iter().map(|v| v.abs()).sum();
        let linf = c.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let (bs, bm) = self.box_violation(z);
        (self.objective(z) + self.mu * (l1 + bs), linf.max(bm))
    }

    /// Emits the constraint matrix entries in a fixed order (values from jac and z).
    fn emit_a(&self, put: &mut dyn FnMut(usize, usize, f64)) {
        let lay = self.lay;
        let flay = self.form.lay;
        let mut r = 0;
        for &(j, _) in &self.fixed {
            put(r, j, 1.0);
            r += 1;
        }
        for &k in &self.ties {
            put(r, lay.h(k), 1.0);
            put(r, lay.h(k + 1), -1.0);
            r += 1;
        }
        // Dynamics: c + J d - p + q = 0.
        for k in 0..lay.n {
            let act = lay.active(k);
            for i in 0..5 {
                if i < 2 {
                    put(r, lay.s(k, i), 1.0);
                }
                for (p, &col) in act.iter().enumerate() {
                    put(r, col, self.jac[k][i][p]);
                }
                put(r, lay.s(k + 1, i), -1.0);
                if flay.elastic {
                    let e = flay.dyn_slack(k, i);
                    put(r, e, -1.0);
                    put(r, e + 1, 1.0);
                }
                r += 1;
            }
        }
        // p, q >= 0.
        if flay.elastic {
            for k in 0..lay.n {
                for i in 0..5 {
                    let e = flay.dyn_slack(k, i);
                    put(r, e, -1.0);
                    put(r + 1, e + 1, -1.0);
                    r += 2;
                }
            }
        }
        for &j in &self.free {
            put(r, j, 1.0);
            put(r + 1, j, -1.0);
            r += 2;
        }
        if self.boxes.is_some() {
            for k in 1..lay.n {
                for c in 0..4 {
                    let (_, d1, _) = self.centre(&self.z, k, c);
                    let pos = if c.is_multiple_of(2) {
                        lay.s(k, X)
                    } else {
                        lay.s(k, Y)
                    };
                    put(r, pos, 1.0);
                    put(r, lay.s(k, TH), d1);
                    put(r + 1, pos, -1.0);
                    put(r + 1, lay.s(k, TH), -d1);
                    if flay.box_slacks {
                        let sl = flay.box_slack(k, c);
                        put(r, sl, -1.0);
                        put(r + 1, sl, -1.0);
                        put(r + 2, sl, -1.0);
                    }
                    r += flay.box_rows();
                }
            }
        }
    }

    /// Emits the upper triangle of the QP Hessian in a fixed order.
    fn emit_p(&self, put: &mut dyn FnMut(usize, usize, f64)) {
        let lay = self.lay;
        for k in 0..lay.n {
            let act = lay.active(k);
            for a in 0..NP {
                for b in a..NP {
                    put(act[a], act[b], self.blk[k][packed(a, b)]);
                }
            }
        }
        for j in 0..lay.nz() {
            put(j, j, self.opts.hessian_proximal);
        }
    }

    /// Jacobians, Hessians and projected Lagrangian blocks at z.
    fn linearise(&mut self) {
        let lay = self.lay;
        let n = lay.n;
        for k in 0..n {
            let z = &self.z;
            let (s, u, h) = lay.interval_inputs(z, k);
            let d = interval_derivatives(&s, &u, h, self.opts.rk4_substeps, self.wheelbase());
            for i in 0..5 {
                for p in 0..NP {
                    self.jac[k][i][p] = d[i].g[p];
                }
                self.hes[k][i] = d[i].h;
            }
            // Lagrangian block over (theta, v, phi, a, omega, h).
            let mut m = Matrix6::<f64>::zeros();
            for i in 0..5 {
                let lam = self.lam_dyn[5 * k + i];
                if lam == 0.0 {
                    continue;
                }
                for a in 0..NP {
                    for b in a..NP {
                        m[(a, b)] += lam * self.hes[k][i][packed(a, b)];
                    }
                }
            }
            let (wa, ww) = (self.opts.weight_a, self.opts.weight_omega);
            m[(3, 3)] += 2.0 * wa * h;
            m[(4, 4)] += 2.0 * ww * h;
            m[(3, 5)] += 2.0 * wa * u[0];
            m[(4, 5)] += 2.0 * ww * u[1];
            if self.boxes.is_some() && k >= 1 {
                for c in 0..4 {
                    let (_, _, d2) = self.centre(&self.z, k, c);
                    m[(0, 0)] += self.lam_box[4 * (k - 1) + c] * d2;
                }
            }
            for a in 0..NP {
                for b in 0..a {
                    m[(a, b)] = m[(b, a)];
                }
            }
            let eig = SymmetricEigen::new(m);
            let mut lam = eig.eigenvalues;
            for l in lam.iter_mut() {
                *l = l.max(0.0);
            }
            let v = eig.eigenvectors;
            for a in 0..NP {
                for b in a..NP {
                    let mut acc = 0.0;
                    for e in 0..NP {
                        acc += v[(a, e)] * lam[e] * v[(b, e)];
                    }
                    self.blk[k][packed(a, b)] = acc;
                }
            }
        }
    }

    /// Fills P, A values and q at the current linearisation (no allocation: the value buffers
    /// keep their capacity).
    fn fill_matrices(&mut self) {
        let mut vals = std::mem::take(&mut self.form.a_vals);
        vals.clear();
        self.emit_a(&mut |_, _, v| vals.push(v));
        self.form.a_pat.clear();
        for (pos, &v) in vals.iter().enumerate() {
            self.form.a_pat.add(pos, v);
        }
        self.form.a_vals = vals;
        let mut vals = std::mem::take(&mut self.form.p_vals);
        vals.clear();
        self.emit_p(&mut |_, _, v| vals.push(v));
        self.form.p_pat.clear();
        for (pos, &v) in vals.iter().enumerate() {
            self.form.p_pat.add(pos, v);
        }
        self.form.p_vals = vals;
        self.fill_q();
    }

    fn fill_q(&mut self) {
        let lay = self.lay;
        self.form.q.iter_mut().for_each(|v| *v = 0.0);
        let (wa, ww) = (self.opts.weight_a, self.opts.weight_omega);
        for k in 0..lay.n {
            let a = self.z[lay.u(k, 0)];
            let w = self.z[lay.u(k, 1)];
            let h = self.z[lay.h(k)];
            self.form.q[lay.u(k, 0)] = 2.0 * wa * h * a;
            self.form.q[lay.u(k, 1)] = 2.0 * ww * h * w;
            self.form.q[lay.h(k)] = 1.0 + wa * a * a + ww * w * w;
        }
        for j in lay.nz()..self.form.lay.n_qp() {
            self.form.q[j] = self.mu;
        }
    }

    /// Fills b for trust-region radius `r` with the constraint values `cv` (dynamics) and `bv`
    /// (box coordinates of the interior nodes): the values at z for a normal step, the
    /// second-order-correction values `c(z + d) - J d` for a corrected step.
    fn fill_b(&mut self, r: f64, cv: &[f64], bv: &[f64]) {
        let lay = self.lay;
        let mut row = 0;
        for &(j, v) in &self.fixed {
            self.form.b[row] = v - self.z[j];
            row += 1;
        }
        for &k in &self.ties {
            self.form.b[row] = self.z[lay.h(k + 1)] - self.z[lay.h(k)];
            row += 1;
        }
        debug_assert_eq!(row, self.form.row_dyn);
        for &c in cv.iter().take(5 * lay.n) {
            self.form.b[row] = -c;
            row += 1;
        }
        for _ in 0..self.form.lay.n_dyn_slacks() {
            self.form.b[row] = 0.0;
            row += 1;
        }
        for &j in &self.free {
            let rad = r * self.scale[j];
            self.form.b[row] = (self.ub[j] - self.z[j]).min(rad);
            self.form.b[row + 1] = -((self.lb[j] - self.z[j]).max(-rad));
            row += 2;
        }
        debug_assert_eq!(row, self.form.row_box);
        if let Some(boxes) = self.boxes {
            for k in 1..lay.n {
                for c in 0..4 {
                    let val = bv[4 * (k - 1) + c];
                    let (lo, hi) = Self::limits(boxes, k, c);
                    self.form.b[row] = hi - val;
                    self.form.b[row + 1] = val - lo;
                    if self.form.lay.box_slacks {
                        self.form.b[row + 2] = 0.0;
                    }
                    row += self.form.lay.box_rows();
                }
            }
        }
    }

    /// Box coordinate values at `z` into `out` (4 per interior node).
    fn box_values(&self, z: &[f64], out: &mut [f64]) {
        if self.boxes.is_none() {
            return;
        }
        for k in 1..self.lay.n {
            for c in 0..4 {
                out[4 * (k - 1) + c] = self.centre(z, k, c).0;
            }
        }
    }

    /// Second-order-correction constraint values: `c(z + d) - J d` and `centre(z + d) - G d`.
    fn soc_values(&self, d: &[f64], cv: &mut [f64], bv: &mut [f64]) {
        let lay = self.lay;
        for k in 0..lay.n {
            let act = lay.active(k);
            for i in 0..5 {
                let mut jd = -d[lay.s(k + 1, i)];
                if i < 2 {
                    jd += d[lay.s(k, i)];
                }
                for (p, &col) in act.iter().enumerate() {
                    jd += self.jac[k][i][p] * d[col];
                }
                cv[5 * k + i] = self.ct[5 * k + i] - jd;
            }
        }
        if self.boxes.is_some() {
            for k in 1..lay.n {
                for c in 0..4 {
                    let (_, d1, _) = self.centre(&self.z, k, c);
                    let pos = if c.is_multiple_of(2) {
                        lay.s(k, X)
                    } else {
                        lay.s(k, Y)
                    };
                    let gd = d[pos] + d1 * d[lay.s(k, TH)];
                    bv[4 * (k - 1) + c] = self.centre(&self.zt, k, c).0 - gd;
                }
            }
        }
    }

    /// Value of the QP objective at x (unscaled, from our own copies of P and q).
    fn qp_objective(&self, x: &[f64]) -> f64 {
        let p = &self.form.p_pat.mat;
        let mut quad = 0.0;
        for col in 0..p.n {
            for idx in p.colptr[col]..p.colptr[col + 1] {
                let row = p.rowval[idx];
                let v = p.nzval[idx] * x[row] * x[col];
                quad += if row == col { 0.5 * v } else { v };
            }
        }
        let lin: f64 = self.form.q.iter().zip(x).map(|(q, x)| q * x).sum();
        quad + lin
    }

    fn remaining_s(&self) -> f64 {
        match self.opts.deadline {
            Some(d) => d.saturating_duration_since(Instant::now()).as_secs_f64(),
            None => f64::INFINITY,
        }
    }

    /// Solves the current form's QP with its current b into `x`/`duals` (or the SOC buffers).
    /// Errors carry clarabel's status.
    fn solve_qp(&mut self, soc: bool) -> Result<(), QpFailure> {
        let rebuild = self.opts.rebuild_qp_every_iteration;
        let time_limit = self.remaining_s().min(1e6);
        let f = &mut self.form;
        let r =
            f.qp.solve(&f.p_pat.mat, &f.q, &f.a_pat.mat, &f.b, rebuild, time_limit)?;
        let (x, duals) = if soc {
            (&mut f.x_soc, &mut f.duals_soc)
        } else {
            (&mut f.x, &mut f.duals)
        };
        x.copy_from_slice(r.x);
        duals.copy_from_slice(r.z);
        Ok(())
    }

    fn deadline_error(&self, iterations: usize, t_start: Instant) -> Option<OcpError> {
        (self.remaining_s() <= 0.0).then(|| OcpError::DeadlineExceeded {
            iterations,
            elapsed_s: t_start.elapsed().as_secs_f64(),
        })
    }

    fn qp_solves(&self) -> usize {
        self.form.qp.solves + self.other.qp.solves
    }

    /// Trial point z + d into zt, its defects into ct; returns its merit.
    fn trial(&mut self, d: &[f64]) -> f64 {
        for j in 0..self.lay.nz() {
            self.zt[j] = self.z[j] + d[j];
        }
        let mut ct = std::mem::take(&mut self.ct);
        self.defects(&self.zt, &mut ct);
        self.ct = ct;
        self.merit(&self.zt, &self.ct).0
    }

    fn scaled_norm(&self, d: &[f64]) -> f64 {
        self.free
            .iter()
            .fold(0.0f64, |m, &j| m.max(d[j].abs() / self.scale[j]))
    }

    /// l1 norm of the constraint violation (dynamics defects and box violations) at z.
    fn violation_l1(&self, z: &[f64], c: &[f64]) -> f64 {
        c.iter().map(|v| v.abs()).sum::<f64>() + self.box_violation(z).0
    }

    /// The QP objective without the slack (penalty) terms: the model of the objective change.
    fn qp_model_objective(&self, x: &[f64]) -> f64 {
        let nz = self.lay.nz();
        let slack: f64 = (nz..self.form.lay.n_qp())
            .map(|j| self.form.q[j] * x[j])
            .sum();
        self.qp_objective(x) - slack
    }

    /// Sum of the QP's elastic slacks: the l1 violation of the linearised constraints.
    fn qp_slack_sum(&self, x: &[f64]) -> f64 {
        (self.lay.nz()..self.form.lay.n_qp())
            .map(|j| x[j].max(0.0))
            .sum()
    }

    /// Acceptance ratio of the trial point in `zt`/`ct`: >= 0.1 accepts. Merit mode: actual over
    /// predicted decrease of the l1 merit. Filter mode (Fletcher-Leyffer): the trial must be
    /// acceptable to the filter and the current point; an f-type step (the model predicts an
    /// objective decrease of at least `kappa h^2`) must also realise a tenth of it (ratio of
    /// objective decreases); an h-type step gets the ratio of violation decreases.
    #[allow(clippy::too_many_arguments)]
    fn ratio(
        &mut self,
        merit_z: f64,
        merit_t: f64,
        pred: f64,
        f: f64,
        h_z: f64,
        dq: f64,
        h_lin: f64,
    ) -> f64 {
        if !self.filter_on {
            return if pred > 0.0 {
                (merit_z - merit_t) / pred
            } else {
                -1.0
            };
        }
        const GAMMA: f64 = 1e-5;
        const KAPPA: f64 = 1e-4;
        let f_t = self.objective(&self.zt);
        let h_t = self.violation_l1(&self.zt, &self.ct);
        if !(f_t.is_finite() && h_t.is_finite()) || h_t > self.h_max {
            return -1.0;
        }
        let acceptable = std::iter::once(&(f, h_z))
            .chain(self.filter.iter())
            .all(|&(fj, hj)| h_t <= (1.0 - GAMMA) * hj || f_t <= fj - GAMMA * h_t);
        if !acceptable {
            return -1.0;
        }
        if dq > 0.0 && dq >= KAPPA * h_z * h_z {
            self.last_h_type = false;
            (f - f_t) / dq
        } else {
            self.last_h_type = true;
            let pred_h = h_z - h_lin;
            if pred_h > 0.0 {
                ((h_z - h_t) / pred_h).max(0.1)
            } else {
                0.1
            }
        }
    }

    /// Adds `(f, h)` to the filter, dropping the entries it dominates.
    fn filter_add(&mut self, f: f64, h: f64) {
        self.filter.retain(|&(fj, hj)| !(fj >= f && hj >= h));
        self.filter.push((f, h));
    }

    fn run(&mut self, t_start: Instant) -> Result<OcpSolution, OcpError> {
        let lay = self.lay;
        let nz = lay.nz();
        let opts = self.opts;
        let mut z_c = std::mem::take(&mut self.c);
        self.defects(&self.z, &mut z_c);
        self.c = z_c;
        let h0 = self.violation_l1(&self.z, &self.c);
        self.h_max = (10.0 * h0).max(1.0);
        let mut radius = opts.trust_region_initial;
        let mut step = vec![0.0; nz];
        let mut step_soc = vec![0.0; nz];
        let mut cv = vec![0.0; 5 * lay.n];
        let mut bv = vec![0.0; self.lam_box.len()];
        let mut iterations = 0;
        let mut need_linearise = true;
        let mut optimal = false;
        // Hard-dynamics QPs are used once the violation is small, unless one failed recently.
        let mut hard_blocked_until = 0usize;
        // Consecutive rejected or stalled steps, and accepted feasible steps in a row whose
        // relative objective change was below `tol_objective_change`.
        let mut failed_in_row = 0usize;
        let mut flat_in_row = 0usize;
        // Consecutive elastic QPs that could not reduce the linearised violation (see
        // `OcpOptions::max_infeasible_stalls`).
        let mut stalled_infeasible = 0usize;
        loop {
            let (merit_z, viol_z) = self.merit(&self.z, &self.c);
            let feasible = viol_z <= opts.tol_feasibility;
            if iterations >= opts.max_sqp_iterations {
                break;
            }
            if feasible && failed_in_row >= opts.max_failed_steps_when_feasible {
                // Feasible, and the model no longer predicts what the functions do at any
                // radius tried: stop with the feasible iterate (not proven optimal).
                break;
            }
            if radius < opts.trust_region_min {
                break;
            }
            iterations += 1;
            if let Some(e) = self.deadline_error(iterations, t_start) {
                return Err(e);
            }
            if need_linearise {
                self.linearise();
                self.fill_matrices();
                need_linearise = false;
            }
            let want_hard =
                viol_z <= opts.hard_qp_below_violation && iterations >= hard_blocked_until;
            self.use_form(!want_hard);
            cv.copy_from_slice(&self.c);
            self.box_values(&self.z, &mut bv);
            self.fill_b(radius, &cv, &bv);
            let mut solved = self.solve_qp(false);
            if let Err(fail) = &solved {
                if let Some(e) = self.deadline_error(iterations, t_start) {
                    return Err(e);
                }
                if !self.form.lay.elastic {
                    // Linearised constraints inconsistent with the trust region (or a stalled
                    // hard QP): the elastic QP, which is always feasible.
                    tracing::trace!(iteration = iterations, %fail, "hard QP failed, elastic fallback");
                    hard_blocked_until = iterations + 3;
                    self.use_form(true);
                    self.fill_b(radius, &cv, &bv);
                    solved = self.solve_qp(false);
                }
            }
            if let Err(fail) = solved {
                if let Some(e) = self.deadline_error(iterations, t_start) {
                    return Err(e);
                }
                match fail {
                    QpFailure::Stalled(status) => {
                        // clarabel's iteration cap or no progress: a failed step.
                        tracing::trace!(
                            iteration = iterations,
                            status,
                            radius,
                            "QP stalled, shrinking"
                        );
                        radius *= 0.25;
                        failed_in_row += 1;
                        continue;
                    }
                    QpFailure::Failed(status) => {
                        return Err(OcpError::QpFailed {
                            iteration: iterations,
                            status,
                        })
                    }
                }
            }
            step.copy_from_slice(&self.form.x[..nz]);
            let f = self.objective(&self.z);
            let h_z = self.violation_l1(&self.z, &self.c);
            let tol_f = opts.tol_optimality * f.abs().max(1.0);
            let model_f = self.qp_model_objective(&self.form.x);
            let pred = merit_z - (f + self.qp_objective(&self.form.x));
            // Filter quantities: predicted objective decrease and linearised violation left.
            let dq = -model_f;
            let h_lin = self.qp_slack_sum(&self.form.x);
            let step_norm = self.scaled_norm(&step);
            // An infeasible iterate at which the elastic QP, not limited by the trust region,
            // cannot reduce the linearised violation: a stationary point of the violation for
            // this penalty. The penalty is raised tenfold (the multipliers of active elastic
            // rows saturate at mu, so `update_penalty` never raises it here); when that does not
            // help either, the iterate is a local infeasibility and the SQP gives up instead of
            // shrinking the trust region to nothing (which cost failing connectors 20-40
            // iterations).
            let stuck = !feasible
                && self.form.lay.elastic
                && h_lin >= (1.0 - 1e-3) * h_z
                && step_norm < 0.5 * radius;
            if stuck {
                stalled_infeasible += 1;
                tracing::trace!(
                    iteration = iterations,
                    h_z,
                    h_lin,
                    mu = self.mu,
                    stalled_infeasible,
                    "elastic QP cannot reduce the violation"
                );
                if stalled_infeasible > opts.max_infeasible_stalls || self.mu >= opts.penalty_max {
                    return Err(OcpError::NotConverged {
                        iterations,
                        violation: viol_z,
                    });
                }
                self.mu = (10.0 * self.mu).min(opts.penalty_max);
                // z and the multipliers are unchanged, so the linearisation is too: only the
                // slacks' cost (mu) in q changes (a form switch refills everything anyway).
                self.fill_q();
                continue;
            }
            stalled_infeasible = 0;
            let done = if self.filter_on {
                dq <= tol_f && h_lin <= opts.tol_feasibility
            } else {
                pred <= tol_f
            };
            if feasible && (done || step_norm <= 1e-12) {
                optimal = true;
                break;
            }
            let merit_t = self.trial(&step);
            let mut rho = self.ratio(merit_z, merit_t, pred, f, h_z, dq, h_lin);
            let rho_plain = rho;
            let mut used_soc = false;
            if rho < opts.soc_below_rho && (pred > 0.0 || self.filter_on) {
                // Second-order correction (Maratos effect): same QP, constraints re-centred on
                // the values at the trial point; only when the plain step would be rejected.
                self.soc_values(&step, &mut cv, &mut bv);
                self.fill_b(radius, &cv, &bv);
                self.zt_keep.copy_from_slice(&self.zt);
                self.ct_keep.copy_from_slice(&self.ct);
                let soc_ok = match self.solve_qp(true) {
                    Ok(()) => true,
                    Err(fail) => {
                        if let Some(e) = self.deadline_error(iterations, t_start) {
                            return Err(e);
                        }
                        tracing::trace!(iteration = iterations, %fail, "SOC QP failed");
                        false
                    }
                };
                let mut improved = false;
                if soc_ok {
                    step_soc.copy_from_slice(&self.form.x_soc[..nz]);
                    let merit_s = self.trial(&step_soc);
                    let rho_s = self.ratio(merit_z, merit_s, pred, f, h_z, dq, h_lin);
                    if rho_s > rho {
                        rho = rho_s;
                        used_soc = true;
                        improved = true;
                        std::mem::swap(&mut step, &mut step_soc);
                        let f = &mut self.form;
                        std::mem::swap(&mut f.duals, &mut f.duals_soc);
                    }
                }
                if !improved {
                    std::mem::swap(&mut self.zt, &mut self.zt_keep);
                    std::mem::swap(&mut self.ct, &mut self.ct_keep);
                }
            }
            tracing::trace!(
                iteration = iterations,
                merit = merit_z,
                violation = viol_z,
                pred,
                rho_plain,
                rho,
                used_soc,
                elastic = self.form.lay.elastic,
                step_norm,
                radius,
                mu = self.mu,
                qp_ipm_iterations = self.form.qp.last_iterations,
                qp_ms = 1e3 * self.form.qp.last_time_s,
                t_f_s = lay.t_f(&self.z),
                dq,
                h_lin,
                "sqp step"
            );
            if rho >= 0.1 {
                if self.filter_on && self.last_h_type {
                    self.filter_add(f, h_z);
                }
                failed_in_row = 0;
                let f_new = self.objective(&self.zt);
                let (_, viol_new) = self.merit(&self.zt, &self.ct);
                let both_feasible = feasible && viol_new <= opts.tol_feasibility;
                let converged_on_change =
                    both_feasible && (f - f_new).abs() <= tol_f && pred <= 10.0 * tol_f;
                if both_feasible && (f - f_new).abs() <= opts.tol_objective_change * f.abs() {
                    flat_in_row += 1;
                } else {
                    flat_in_row = 0;
                }
                std::mem::swap(&mut self.z, &mut self.zt);
                std::mem::swap(&mut self.c, &mut self.ct);
                self.update_penalty();
                // Expand only after a step that the plain linearisation predicted well and
                // that the trust region limited; shrink after a poor one.
                let expand = if self.filter_on {
                    rho > 0.75
                } else {
                    rho > 0.9 && !used_soc
                };
                if expand && step_norm >= 0.99 * radius {
                    radius = (2.0 * radius).min(opts.trust_region_max);
                } else if rho < 0.25 {
                    radius = 0.5 * step_norm.min(radius);
                }
                need_linearise = true;
                if converged_on_change || flat_in_row >= opts.flat_steps_to_converge {
                    optimal = true;
                    break;
                }
            } else {
                failed_in_row += 1;
                flat_in_row = 0;
                radius = opts.reject_shrink * step_norm.min(radius);
            }
        }
        let (_, viol) = self.merit(&self.z, &self.c);
        if viol > opts.tol_feasibility {
            return Err(OcpError::NotConverged {
                iterations,
                violation: viol,
            });
        }
        Ok(self.solution(t_start, iterations, optimal))
    }

    /// Multiplier estimates from the duals of the accepted QP, and the l1 penalty raised when
    /// they approach it. Dynamics rows are equalities; each box coordinate has an upper and a
    /// lower row (lambda = z_upper - z_lower). Exactness of the l1 penalty needs mu > |lambda|
    /// for the multipliers of constraints the QP could satisfy; multipliers of elastic rows
    /// near mu (an active elastic slack) say nothing about the needed penalty and are skipped.
    fn update_penalty(&mut self) {
        let lay = self.lay;
        let opts = self.opts;
        let mut lam_dyn_max = 0.0f64;
        let mut lam_box_max = 0.0f64;
        let saturated = opts.penalty_saturation * self.mu;
        let elastic = self.form.lay.elastic;
        let box_elastic = self.form.lay.elastic_boxes();
        let duals = &self.form.duals;
        for d in 0..5 * lay.n {
            let l = duals[self.form.row_dyn + d];
            self.lam_dyn[d] = l;
            if !elastic || l.abs() < saturated {
                lam_dyn_max = lam_dyn_max.max(l.abs());
            }
        }
        let br = self.form.lay.box_rows();
        for i in 0..self.lam_box.len() {
            let r = self.form.row_box + br * i;
            let l = duals[r] - duals[r + 1];
            self.lam_box[i] = l;
            if !box_elastic || l.abs() < saturated {
                lam_box_max = lam_box_max.max(l.abs());
            }
        }
        let lam_max = lam_dyn_max.max(lam_box_max);
        tracing::trace!(
            lam_dyn_max,
            lam_box_max,
            mu = self.mu,
            elastic,
            "multipliers"
        );
        if 2.0 * lam_max > self.mu {
            self.mu = (opts.penalty_growth * lam_max).min(opts.penalty_max);
        }
    }

    fn solution(&self, t_start: Instant, iterations: usize, optimal: bool) -> OcpSolution {
        let lay = self.lay;
        let z = &self.z;
        let t_f = lay.t_f(z);
        let mut samples = Vec::with_capacity(lay.n + 1);
        let mut t_s = 0.0;
        for k in 0..=lay.n {
            let (a, w) = if k < lay.n {
                (z[lay.u(k, 0)], z[lay.u(k, 1)])
            } else {
                (self.spec.goal.a_mps2, self.spec.goal.omega_radps)
            };
            samples.push(TrajectorySample {
                t_s,
                state: FullState {
                    x_m: z[lay.s(k, X)],
                    y_m: z[lay.s(k, Y)],
                    theta_rad: z[lay.s(k, TH)],
                    v_mps: z[lay.s(k, V)],
                    phi_rad: z[lay.s(k, PHI)],
                    a_mps2: a,
                    omega_radps: w,
                },
            });
            if k < lay.n {
                t_s += z[lay.h(k)];
            }
        }
        let max_defect = self.c.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let (_, max_box) = self.box_violation(z);
        OcpSolution {
            trajectory: Trajectory { samples },
            t_f_s: t_f,
            sqp_iterations: iterations,
            qp_solves: self.qp_solves(),
            max_defect,
            max_box_violation_m: max_box,
            solve_time_s: t_start.elapsed().as_secs_f64(),
            optimal,
            objective: self.objective(z),
        }
    }
}
