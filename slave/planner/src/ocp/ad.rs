//! Second-order forward-mode automatic differentiation of one shooting interval.
//!
//! Owns the derivatives of the interval map `s_{k+1} = F(s_k, u_k, h)` (RK4 with zero-order-hold
//! controls, `m` sub-steps) that the SQP needs: the Jacobian and every output's Hessian with
//! respect to the six active inputs `p = [theta, v, phi, a, omega, h]`. The positions `x, y` enter
//! `F` only through the identity (translation invariance of eq. 15), so they are not AD inputs.
//!
//! The generic RK4 ([`rk4_step_generic`]) performs the same floating-point operations in the same
//! order as [`vehicle_model::bicycle::rk4_step`], so its `f64` instance reproduces the model bit for bit
//! (tested), and the derivatives are exact derivatives of the function the solver evaluates.

/// Number of active inputs of one interval: theta, v, phi, a, omega, h.
pub const NP: usize = 6;
/// Number of packed upper-triangular Hessian entries for [`NP`] inputs.
pub const NH: usize = NP * (NP + 1) / 2;

/// Index of entry (i, j) in a packed upper-triangular `NP x NP` matrix (row-major upper part).
pub const fn packed(i: usize, j: usize) -> usize {
    let (i, j) = if i <= j { (i, j) } else { (j, i) };
    // Row i starts after rows 0..i, which hold NP, NP-1, ..., NP-i+1 entries.
    i * (2 * NP - i + 1) / 2 + (j - i)
}

/// The scalar operations the bicycle RK4 needs; implemented for `f64` and [`Hd`].
pub trait Scalar: Copy {
    /// A constant (zero derivatives).
    fn cst(v: f64) -> Self;
    /// Sum.
    fn add(self, o: Self) -> Self;
    /// Product.
    fn mul(self, o: Self) -> Self;
    /// Product with a constant.
    fn mul_c(self, c: f64) -> Self;
    /// Quotient by a constant.
    fn div_c(self, c: f64) -> Self;
    /// Sine and cosine.
    fn sin_cos(self) -> (Self, Self);
    /// Tangent.
    fn tan(self) -> Self;
}

impl Scalar for f64 {
    fn cst(v: f64) -> Self {
        v
    }
    fn add(self, o: Self) -> Self {
        self + o
    }
    fn mul(self, o: Self) -> Self {
        self * o
    }
    fn mul_c(self, c: f64) -> Self {
        c * self
    }
    fn div_c(self, c: f64) -> Self {
        self / c
    }
    fn sin_cos(self) -> (Self, Self) {
        f64::sin_cos(self)
    }
    fn tan(self) -> Self {
        f64::tan(self)
    }
}

/// A hyper-dual number: value, gradient and packed Hessian with respect to [`NP`] inputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hd {
    /// Value.
    pub v: f64,
    /// Gradient.
    pub g: [f64; NP],
    /// Packed upper-triangular Hessian (see [`packed`]).
    pub h: [f64; NH],
}

impl Hd {
    /// Input variable number `i` with value `v`.
    pub fn var(v: f64, i: usize) -> Self {
        let mut g = [0.0; NP];
        g[i] = 1.0;
        Self { v, g, h: [0.0; NH] }
    }

    /// Applies a scalar function with first and second derivatives `d1`, `d2` at `self.v`.
    fn chain(self, f: f64, d1: f64, d2: f64) -> Self {
        let mut out = Self {
            v: f,
            g: [0.0; NP],
            h: [0.0; NH],
        };
        for i in 0..NP {
            out.g[i] = d1 * self.g[i];
        }
        let mut idx = 0;
        for i in 0..NP {
            for j in i..NP {
                out.h[idx] = d1 * self.h[idx] + d2 * self.g[i] * self.g[j];
                idx += 1;
            }
        }
        out
    }
}

impl Scalar for Hd {
    fn cst(v: f64) -> Self {
        Self {
            v,
            g: [0.0; NP],
            h: [0.0; NH],
        }
    }
    fn add(self, o: Self) -> Self {
        let mut out = self;
        out.v += o.v;
        for i in 0..NP {
            out.g[i] += o.g[i];
        }
        for i in 0..NH {
            out.h[i] += o.h[i];
        }
        out
    }
    fn mul(self, o: Self) -> Self {
        let mut out = Self {
            v: self.v * o.v,
            g: [0.0; NP],
            h: [0.0; NH],
        };
        for i in 0..NP {
            out.g[i] = self.v * o.g[i] + o.v * self.g[i];
        }
        let mut idx = 0;
        for i in 0..NP {
            for j in i..NP {
                out.h[idx] =
                    self.v * o.h[idx] + o.v * self.h[idx] + self.g[i] * o.g[j] + self.g[j] * o.g[i];
                idx += 1;
            }
        }
        out
    }
    fn mul_c(self, c: f64) -> Self {
        let mut out = self;
        out.v *= c;
        for g in &mut out.g {
            *g *= c;
        }
        for h in &mut out.h {
            *h *= c;
        }
        out
    }
    fn div_c(self, c: f64) -> Self {
        let mut out = self;
        out.v /= c;
        for g in &mut out.g {
            *g /= c;
        }
        for h in &mut out.h {
            *h /= c;
        }
        out
    }
    fn sin_cos(self) -> (Self, Self) {
        let (s, c) = self.v.sin_cos();
        (self.chain(s, c, -s), self.chain(c, -s, -c))
    }
    fn tan(self) -> Self {
        let t = self.v.tan();
        let d1 = 1.0 + t * t;
        self.chain(t, d1, 2.0 * t * d1)
    }
}

/// Eq. 15 over a generic scalar, same operations as [`vehicle_model::bicycle::derivative`].
fn derivative_generic<S: Scalar>(s: &[S; 5], u: &[S; 2], wheelbase_m: f64) -> [S; 5] {
    let (sin_t, cos_t) = s[2].sin_cos();
    [
        s[3].mul(cos_t),
        s[3].mul(sin_t),
        s[3].mul(s[4].tan()).div_c(wheelbase_m),
        u[0],
        u[1],
    ]
}

/// One RK4 step over a generic scalar, same operations as [`vehicle_model::bicycle::rk4_step`].
pub fn rk4_step_generic<S: Scalar>(s: &[S; 5], u: &[S; 2], wheelbase_m: f64, dt: S) -> [S; 5] {
    let add = |a: &[S; 5], k: &[S; 5], h: S| -> [S; 5] {
        [
            a[0].add(h.mul(k[0])),
            a[1].add(h.mul(k[1])),
            a[2].add(h.mul(k[2])),
            a[3].add(h.mul(k[3])),
            a[4].add(h.mul(k[4])),
        ]
    };
    let half = dt.div_c(2.0);
    let k1 = derivative_generic(s, u, wheelbase_m);
    let k2 = derivative_generic(&add(s, &k1, half), u, wheelbase_m);
    let k3 = derivative_generic(&add(s, &k2, half), u, wheelbase_m);
    let k4 = derivative_generic(&add(s, &k3, dt), u, wheelbase_m);
    let sixth = dt.div_c(6.0);
    let mut out = *s;
    for i in 0..5 {
        let sum = k1[i].add(k2[i].mul_c(2.0)).add(k3[i].mul_c(2.0)).add(k4[i]);
        out[i] = out[i].add(sixth.mul(sum));
    }
    out
}

/// The interval map `F(s, u, h)`: `substeps` RK4 steps of length `h / substeps`, values only.
pub fn interval_value(
    s: &[f64; 5],
    u: &[f64; 2],
    h_s: f64,
    substeps: usize,
    wheelbase_m: f64,
) -> [f64; 5] {
    let dt = h_s / substeps as f64;
    let mut x = *s;
    for _ in 0..substeps {
        x = vehicle_model::bicycle::rk4_step(&x, u, wheelbase_m, dt);
    }
    x
}

/// The interval map with first and second derivatives of every output with respect to
/// `[theta, v, phi, a, omega, h]`. `x` and `y` have unit derivative on their own outputs.
pub fn interval_derivatives(
    s: &[f64; 5],
    u: &[f64; 2],
    h_s: f64,
    substeps: usize,
    wheelbase_m: f64,
) -> [Hd; 5] {
    let mut x = [
        Hd::cst(s[0]),
        Hd::cst(s[1]),
        Hd::var(s[2], 0),
        Hd::var(s[3], 1),
        Hd::var(s[4], 2),
    ];
    let uu = [Hd::var(u[0], 3), Hd::var(u[1], 4)];
    let dt = Hd::var(h_s, 5).div_c(substeps as f64);
    for _ in 0..substeps {
        x = rk4_step_generic(&x, &uu, wheelbase_m, dt);
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packed_index_enumerates_the_upper_triangle_in_order() {
        let mut idx = 0;
        for i in 0..NP {
            for j in i..NP {
                assert_eq!(packed(i, j), idx, "({i},{j})");
                assert_eq!(packed(j, i), idx);
                idx += 1;
            }
        }
        assert_eq!(idx, NH);
    }

    #[test]
    fn generic_f64_rk4_is_bitwise_the_model() {
        let s = [1.0, -2.0, 0.7, 2.3, -0.4];
        let u = [1.1, -0.3];
        let a = rk4_step_generic(&s, &u, 2.8, 0.13);
        let b = vehicle_model::bicycle::rk4_step(&s, &u, 2.8, 0.13);
        assert_eq!(a, b);
        let h = interval_derivatives(&s, &u, 0.13, 1, 2.8);
        for i in 0..5 {
            assert_eq!(h[i].v, b[i]);
        }
    }

    #[test]
    fn derivatives_match_central_differences() {
        let s = [0.5, 0.2, 0.3, 1.7, 0.25];
        let u = [0.8, -0.4];
        let h_s = 0.2;
        let sub = 2;
        let d = interval_derivatives(&s, &u, h_s, sub, 2.8);
        let p0 = [s[2], s[3], s[4], u[0], u[1], h_s];
        let eval = |p: &[f64; 6]| {
            interval_value(
                &[s[0], s[1], p[0], p[1], p[2]],
                &[p[3], p[4]],
                p[5],
                sub,
                2.8,
            )
        };
        let eps = 1e-5;
        for j in 0..NP {
            let mut pp = p0;
            let mut pm = p0;
            pp[j] += eps;
            pm[j] -= eps;
            let fp = eval(&pp);
            let fm = eval(&pm);
            let dp = interval_derivatives(
                &[s[0], s[1], pp[0], pp[1], pp[2]],
                &[pp[3], pp[4]],
                pp[5],
                sub,
                2.8,
            );
            let dm = interval_derivatives(
                &[s[0], s[1], pm[0], pm[1], pm[2]],
                &[pm[3], pm[4]],
                pm[5],
                sub,
                2.8,
            );
            for i in 0..5 {
                let fd = (fp[i] - fm[i]) / (2.0 * eps);
                assert!(
                    (fd - d[i].g[j]).abs() < 1e-7,
                    "dF{i}/dp{j}: {fd} vs {}",
                    d[i].g[j]
                );
                for k in 0..NP {
                    let fd2 = (dp[i].g[k] - dm[i].g[k]) / (2.0 * eps);
                    let an = d[i].h[packed(j, k)];
                    assert!((fd2 - an).abs() < 1e-6, "d2F{i}/dp{j}dp{k}: {fd2} vs {an}");
                }
            }
        }
    }
}
