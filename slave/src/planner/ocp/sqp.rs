//! The SQP iteration (S-l1-QP trust region, Fletcher) for the transcription of [`super`].
//!
//! Merit function: `phi(z) = f(z) + mu * (||c(z)||_1 + ||box violation(z)||_1)` with `c` the
//! dynamics defects. Each iteration linearises at `z` and solves one QP in the step `d` and
//! elastic slacks `e >= 0`:
//!
//! ```text
//! min  grad f' d + 1/2 d' H d + mu * sum e
//! s.t. -e_ki <= c_ki + J_ki d <= e_ki                      (dynamics, elastic)
//!      lo - e <= centre + G d <= hi + e,  e >= 0             (boxes, elastic)
//!      d_j = 0 for fixed boundary values
//!      max(lb_j - z_j, -r s_j) <= d_j <= min(ub_j - z_j, r s_j)   (bounds and trust region)
//! ```
//!
//! `s_j` scales the trust-region radius `r` per variable kind (1 m for x, y; 0.5 rad for theta;
//! 1 m/s for v; 0.4 rad for phi; 1 m/s^2 for a; 0.35 rad/s for omega; a quarter of the initial
//! t_f for t_f). The step is accepted when the actual merit decrease is at least 10 % of the
//! decrease predicted by the QP model; the radius doubles on very good steps at the boundary and
//! shrinks on poor or rejected ones. `H` is the exact Hessian of the Lagrangian at the QP duals,
//! one 6x6 block per interval projected onto the PSD cone. `mu` grows tenfold whenever a
//! multiplier approaches it (exactness of the l1 penalty needs `mu > max |lambda|`).
//! Convergence: max violation <= `tol_feasibility` and predicted decrease <=
//! `tol_optimality * max(1, |f|)`.

// Index loops over several parallel arrays read better than zipped iterators here.
#![allow(clippy::needless_range_loop)]

use std::time::Instant;

use nalgebra::{Matrix6, SymmetricEigen};

use super::ad::{interval_derivatives, interval_value, packed, NH, NP};
use super::guess::{check_boundary, initial_iterate, validate};
use super::layout::{Layout, PHI, TH, V, X, Y};
use super::qp::{Pattern, QpSolver, Rows};
use super::{OcpError, OcpOptions, OcpSolution, OcpSpec};
use crate::planner::types::NodeBoxes;
use crate::trajectory::{Trajectory, TrajectorySample};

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
    a_pat: Pattern,
    p_pat: Pattern,
    q: Vec<f64>,
    b: Vec<f64>,

    row_dyn: usize,
    row_box: usize,
    qp: QpSolver,
    mu: f64,
}

/// Solves the OCP; see the module docs.
pub fn solve(spec: &OcpSpec, opts: &OcpOptions) -> Result<OcpSolution, OcpError> {
    let t_start = Instant::now();
    validate(spec, opts)?;
    check_boundary(spec)?;
    if opts.fix_last_interval_control
        && (spec.start.a_mps2 != spec.goal.a_mps2
            || spec.start.omega_radps != spec.goal.omega_radps)
        && spec.n_intervals < 2
    {
        return Err(OcpError::InvalidInput {
            what: "fix_last_interval_control needs n_intervals >= 2".into(),
        });
    }
    let mut s = Sqp::new(spec, opts);
    s.run(t_start)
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

impl<'a> Sqp<'a> {
    fn new(spec: &'a OcpSpec<'a>, opts: &'a OcpOptions) -> Self {
        let lay = Layout {
            n: spec.n_intervals,
            with_boxes: spec.boxes.is_some(),
        };
        let n = lay.n;
        let nz = lay.nz();
        let z = initial_iterate(spec, opts, &lay);
        let mut lb = vec![0.0; nz];
        let mut ub = vec![0.0; nz];
        put_state_bounds(&lay, spec, &mut lb, &mut ub);
        lb[lay.tf()] = opts.t_f_min_s;
        ub[lay.tf()] = opts.t_f_max_s;
        let mut scale = vec![1.0; nz];
        for k in 0..=n {
            scale[lay.s(k, TH)] = 0.5;
            scale[lay.s(k, PHI)] = 0.4;
            if k < n {
                scale[lay.u(k, 1)] = 0.35;
            }
        }
        scale[lay.tf()] = (0.25 * z[lay.tf()]).max(0.05);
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
        let free: Vec<usize> = (0..nz).filter(|&j| !is_fixed[j]).collect();
        let n_box = lay.n_box_nodes();
        let row_dyn = fixed.len();
        let row_box = row_dyn + 10 * n + 2 * free.len();
        let m = row_box + 12 * n_box;
        let rows = Rows {
            n_eq: fixed.len(),
            n_ineq: m - fixed.len(),
        };
        let mut s = Self {
            spec,
            opts,
            lay,
            boxes: spec.boxes,
            lb,
            ub,
            scale,
            fixed,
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
            a_pat: Pattern::new(0, 0, &[]),
            p_pat: Pattern::new(0, 0, &[]),
            q: vec![0.0; lay.n_qp()],
            b: vec![0.0; m],

            row_dyn,
            row_box,
            qp: QpSolver::new(rows),
            mu: opts.penalty_initial,
        };
        let mut a_entries = Vec::new();
        s.emit_a(&mut |r, c, _| a_entries.push((r, c)));
        s.a_pat = Pattern::new(m, lay.n_qp(), &a_entries);
        let mut p_entries = Vec::new();
        s.emit_p(&mut |r, c, _| p_entries.push((r, c)));
        s.p_pat = Pattern::new(lay.n_qp(), lay.n_qp(), &p_entries);
        s
    }

    fn wheelbase(&self) -> f64 {
        self.spec.vehicle.wheelbase_m
    }

    /// Defects `c = F(s_k, u_k, h) - s_{k+1}` of `z` into `out`.
    fn defects(&self, z: &[f64], out: &mut [f64]) {
        let lay = self.lay;
        let h = z[lay.tf()] / lay.n as f64;
        for k in 0..lay.n {
            let s = [
                z[lay.s(k, 0)],
                z[lay.s(k, 1)],
                z[lay.s(k, 2)],
                z[lay.s(k, 3)],
                z[lay.s(k, 4)],
            ];
            let u = [z[lay.u(k, 0)], z[lay.u(k, 1)]];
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
        let t_f = z[lay.tf()];
        let mut e = 0.0;
        for k in 0..lay.n {
            let a = z[lay.u(k, 0)];
            let w = z[lay.u(k, 1)];
            e += self.opts.weight_a * a * a + self.opts.weight_omega * w * w;
        }
        t_f + t_f / lay.n as f64 * e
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
        let mut r = 0;
        for &(j, _) in &self.fixed {
            put(r, j, 1.0);
            r += 1;
        }
        for k in 0..lay.n {
            let act = lay.active(k);
            for i in 0..5 {
                let e = lay.dyn_slack(k, i);
                for sgn in [1.0, -1.0] {
                    if i < 2 {
                        put(r, lay.s(k, i), sgn);
                    }
                    for (p, &col) in act.iter().enumerate() {
                        put(r, col, sgn * self.jac[k][i][p]);
                    }
                    put(r, lay.s(k + 1, i), -sgn);
                    put(r, e, -1.0);
                    r += 1;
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
                    let sl = lay.box_slack(k, c);
                    put(r, pos, 1.0);
                    put(r, lay.s(k, TH), d1);
                    put(r, sl, -1.0);
                    put(r + 1, pos, -1.0);
                    put(r + 1, lay.s(k, TH), -d1);
                    put(r + 1, sl, -1.0);
                    put(r + 2, sl, -1.0);
                    r += 3;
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
        let inv_n = 1.0 / n as f64;
        let t_f = self.z[lay.tf()];
        let h = t_f * inv_n;
        for k in 0..n {
            let z = &self.z;
            let s = [
                z[lay.s(k, 0)],
                z[lay.s(k, 1)],
                z[lay.s(k, 2)],
                z[lay.s(k, 3)],
                z[lay.s(k, 4)],
            ];
            let u = [z[lay.u(k, 0)], z[lay.u(k, 1)]];
            let d = interval_derivatives(&s, &u, h, self.opts.rk4_substeps, self.wheelbase());
            for i in 0..5 {
                for p in 0..NP {
                    self.jac[k][i][p] = d[i].g[p] * if p == 5 { inv_n } else { 1.0 };
                }
                self.hes[k][i] = d[i].h;
            }
            // Lagrangian block in t_f coordinates.
            let mut m = Matrix6::<f64>::zeros();
            for i in 0..5 {
                let lam = self.lam_dyn[5 * k + i];
                if lam == 0.0 {
                    continue;
                }
                for a in 0..NP {
                    for b in a..NP {
                        let sa = if a == 5 { inv_n } else { 1.0 };
                        let sb = if b == 5 { inv_n } else { 1.0 };
                        m[(a, b)] += lam * self.hes[k][i][packed(a, b)] * sa * sb;
                    }
                }
            }
            let (wa, ww) = (self.opts.weight_a, self.opts.weight_omega);
            m[(3, 3)] += 2.0 * wa * h;
            m[(4, 4)] += 2.0 * ww * h;
            m[(3, 5)] += 2.0 * wa * u[0] * inv_n;
            m[(4, 5)] += 2.0 * ww * u[1] * inv_n;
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

    /// Fills P, A values and q at the current linearisation.
    fn fill_matrices(&mut self) {
        let mut a_pat = std::mem::replace(&mut self.a_pat, Pattern::new(0, 0, &[]));
        a_pat.clear();
        let mut pos = 0;
        self.emit_a(&mut |_, _, v| {
            a_pat.add(pos, v);
            pos += 1;
        });
        self.a_pat = a_pat;
        let mut p_pat = std::mem::replace(&mut self.p_pat, Pattern::new(0, 0, &[]));
        p_pat.clear();
        let mut pos = 0;
        self.emit_p(&mut |_, _, v| {
            p_pat.add(pos, v);
            pos += 1;
        });
        self.p_pat = p_pat;
        self.fill_q();
    }

    fn fill_q(&mut self) {
        let lay = self.lay;
        let n = lay.n;
        let t_f = self.z[lay.tf()];
        let h = t_f / n as f64;
        self.q.iter_mut().for_each(|v| *v = 0.0);
        let (wa, ww) = (self.opts.weight_a, self.opts.weight_omega);
        let mut e = 0.0;
        for k in 0..n {
            let a = self.z[lay.u(k, 0)];
            let w = self.z[lay.u(k, 1)];
            self.q[lay.u(k, 0)] = 2.0 * wa * h * a;
            self.q[lay.u(k, 1)] = 2.0 * ww * h * w;
            e += wa * a * a + ww * w * w;
        }
        self.q[lay.tf()] = 1.0 + e / n as f64;
        for j in lay.nz()..lay.n_qp() {
            self.q[j] = self.mu;
        }
    }

    /// Fills b for trust-region radius `r` with the constraint values `cv` (dynamics) and `bv`
    /// (box coordinates of the interior nodes): the values at z for a normal step, the
    /// second-order-correction values `c(z + d) - J d` for a corrected step.
    fn fill_b(&mut self, r: f64, cv: &[f64], bv: &[f64]) {
        let lay = self.lay;
        let mut row = 0;
        for &(j, v) in &self.fixed {
            self.b[row] = v - self.z[j];
            row += 1;
        }
        debug_assert_eq!(row, self.row_dyn);
        for &c in cv.iter().take(5 * lay.n) {
            self.b[row] = -c;
            self.b[row + 1] = c;
            row += 2;
        }
        for &j in &self.free {
            let rad = r * self.scale[j];
            self.b[row] = (self.ub[j] - self.z[j]).min(rad);
            self.b[row + 1] = -((self.lb[j] - self.z[j]).max(-rad));
            row += 2;
        }
        debug_assert_eq!(row, self.row_box);
        if let Some(boxes) = self.boxes {
            for k in 1..lay.n {
                for c in 0..4 {
                    let val = bv[4 * (k - 1) + c];
                    let (lo, hi) = Self::limits(boxes, k, c);
                    self.b[row] = hi - val;
                    self.b[row + 1] = val - lo;
                    self.b[row + 2] = 0.0;
                    row += 3;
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
        let p = &self.p_pat.mat;
        let mut quad = 0.0;
        for col in 0..p.n {
            for idx in p.colptr[col]..p.colptr[col + 1] {
                let row = p.rowval[idx];
                let v = p.nzval[idx] * x[row] * x[col];
                quad += if row == col { 0.5 * v } else { v };
            }
        }
        let lin: f64 = self.q.iter().zip(x).map(|(q, x)| q * x).sum();
        quad + lin
    }

    fn remaining_s(&self) -> f64 {
        match self.opts.deadline {
            Some(d) => d.saturating_duration_since(Instant::now()).as_secs_f64(),
            None => f64::INFINITY,
        }
    }

    /// Solves the QP with the current b; copies the step and the duals out.
    fn solve_qp(
        &mut self,
        iteration: usize,
        t_start: Instant,
        x: &mut [f64],
        duals: &mut [f64],
    ) -> Result<(), OcpError> {
        if self.remaining_s() <= 0.0 {
            return Err(OcpError::DeadlineExceeded {
                iterations: iteration,
                elapsed_s: t_start.elapsed().as_secs_f64(),
            });
        }
        let rebuild = self.opts.rebuild_qp_every_iteration;
        let time_limit = self.remaining_s().min(1e6);
        match self.qp.solve(
            &self.p_pat.mat,
            &self.q,
            &self.a_pat.mat,
            &self.b,
            rebuild,
            time_limit,
        ) {
            Ok(r) => {
                x.copy_from_slice(r.x);
                duals.copy_from_slice(r.z);
                Ok(())
            }
            Err(status) => {
                if self.remaining_s() <= 0.0 {
                    Err(OcpError::DeadlineExceeded {
                        iterations: iteration,
                        elapsed_s: t_start.elapsed().as_secs_f64(),
                    })
                } else {
                    Err(OcpError::QpFailed { iteration, status })
                }
            }
        }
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

    fn run(&mut self, t_start: Instant) -> Result<OcpSolution, OcpError> {
        let lay = self.lay;
        let nz = lay.nz();
        let nq = lay.n_qp();
        let mut z_c = std::mem::take(&mut self.c);
        self.defects(&self.z, &mut z_c);
        self.c = z_c;
        let mut radius = self.opts.trust_region_initial;
        let mut x = vec![0.0; nq];
        let mut x_soc = vec![0.0; nq];
        let mut duals = vec![0.0; self.b.len()];
        let mut duals_soc = vec![0.0; self.b.len()];
        let mut cv = vec![0.0; 5 * lay.n];
        let mut bv = vec![0.0; self.lam_box.len()];
        let mut iterations = 0;
        let mut need_linearise = true;
        let mut optimal = false;
        let trace = std::env::var_os("OCP_TRACE").is_some();
        loop {
            let (merit_z, viol_z) = self.merit(&self.z, &self.c);
            if iterations >= self.opts.max_sqp_iterations {
                break;
            }
            iterations += 1;
            if need_linearise {
                self.linearise();
                self.fill_matrices();
                need_linearise = false;
            }
            cv.copy_from_slice(&self.c);
            self.box_values(&self.z, &mut bv);
            self.fill_b(radius, &cv, &bv);
            self.solve_qp(iterations, t_start, &mut x, &mut duals)?;
            let f = self.objective(&self.z);
            let pred = merit_z - (f + self.qp_objective(&x));
            let step_norm = self.scaled_norm(&x[..nz]);
            if viol_z <= self.opts.tol_feasibility
                && (pred <= self.opts.tol_optimality * f.abs().max(1.0) || step_norm <= 1e-12)
            {
                optimal = true;
                break;
            }
            let merit_t = self.trial(&x[..nz]);
            let mut rho = if pred > 0.0 {
                (merit_z - merit_t) / pred
            } else {
                -1.0
            };
            let mut used_soc = false;
            if rho < 0.75 && pred > 0.0 {
                // Second-order correction (Maratos effect): same QP, constraints re-centred on
                // the values at the trial point.
                self.soc_values(&x[..nz], &mut cv, &mut bv);
                self.fill_b(radius, &cv, &bv);
                let zt_keep = self.zt.clone();
                let ct_keep = self.ct.clone();
                self.solve_qp(iterations, t_start, &mut x_soc, &mut duals_soc)?;
                let merit_s = self.trial(&x_soc[..nz]);
                let rho_s = (merit_z - merit_s) / pred;
                if rho_s > rho {
                    rho = rho_s;
                    used_soc = true;
                    std::mem::swap(&mut x, &mut x_soc);
                    std::mem::swap(&mut duals, &mut duals_soc);
                } else {
                    self.zt.copy_from_slice(&zt_keep);
                    self.ct.copy_from_slice(&ct_keep);
                }
            }
            if trace {
                eprintln!(
                    "it {iterations:3} merit {merit_z:.8} viol {viol_z:.2e} pred {pred:.2e} rho {rho:.3} soc {used_soc} |d| {step_norm:.2e} r {radius:.2e} mu {:.1e} tf {:.5}",
                    self.mu,
                    self.z[lay.tf()]
                );
            }
            if rho >= 0.1 {
                std::mem::swap(&mut self.z, &mut self.zt);
                std::mem::swap(&mut self.c, &mut self.ct);
                // Multipliers from the row duals (lambda = z_plus - z_minus).
                let mut lam_max = 0.0f64;
                for d in 0..5 * lay.n {
                    let l = duals[self.row_dyn + 2 * d] - duals[self.row_dyn + 2 * d + 1];
                    self.lam_dyn[d] = l;
                    lam_max = lam_max.max(l.abs());
                }
                for i in 0..self.lam_box.len() {
                    let r = self.row_box + 3 * i;
                    let l = duals[r] - duals[r + 1];
                    self.lam_box[i] = l;
                    lam_max = lam_max.max(l.abs());
                }
                if rho > 0.75 && step_norm >= 0.5 * radius {
                    radius = (2.0 * radius).min(self.opts.trust_region_max);
                } else if rho < 0.25 {
                    radius = 0.5 * step_norm.max(self.opts.trust_region_min);
                }
                if lam_max > 0.5 * self.mu && self.mu < self.opts.penalty_max {
                    self.mu = (10.0 * self.mu).min(self.opts.penalty_max);
                }
                need_linearise = true;
            } else {
                radius = 0.25 * step_norm.min(radius);
                if radius < self.opts.trust_region_min {
                    break;
                }
            }
        }
        let (_, viol) = self.merit(&self.z, &self.c);
        if viol > self.opts.tol_feasibility {
            return Err(OcpError::NotConverged {
                iterations,
                violation: viol,
            });
        }
        Ok(self.solution(t_start, iterations, optimal))
    }

    fn solution(&self, t_start: Instant, iterations: usize, optimal: bool) -> OcpSolution {
        let lay = self.lay;
        let z = &self.z;
        let t_f = z[lay.tf()];
        let h = t_f / lay.n as f64;
        let mut samples = Vec::with_capacity(lay.n + 1);
        for k in 0..=lay.n {
            let (a, w) = if k < lay.n {
                (z[lay.u(k, 0)], z[lay.u(k, 1)])
            } else {
                (self.spec.goal.a_mps2, self.spec.goal.omega_radps)
            };
            samples.push(TrajectorySample {
                t_s: if k == lay.n { t_f } else { k as f64 * h },
                x_m: z[lay.s(k, X)],
                y_m: z[lay.s(k, Y)],
                theta_rad: z[lay.s(k, TH)],
                v_mps: z[lay.s(k, V)],
                phi_rad: z[lay.s(k, PHI)],
                a_mps2: a,
                omega_radps: w,
            });
        }
        let max_defect = self.c.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let (_, max_box) = self.box_violation(z);
        OcpSolution {
            trajectory: Trajectory { samples },
            t_f_s: t_f,
            sqp_iterations: iterations,
            qp_solves: self.qp.solves,
            max_defect,
            max_box_violation_m: max_box,
            solve_time_s: t_start.elapsed().as_secs_f64(),
            optimal,
            objective: self.objective(z),
        }
    }
}
