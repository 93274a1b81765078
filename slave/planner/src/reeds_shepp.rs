//! Reeds-Shepp paths (forward and reverse, minimum turning radius) for the analytic expansion of
//! hybrid A*.
//!
//! Implements the CSC and CCC families of Reeds and Shepp (1990) with their time-flip, reflection
//! and backwards transforms (18 of the 48 words; the CCCC, CCSC and CCSCC families are not
//! included, so a returned path is the shortest of these families, not always the global
//! optimum). Every candidate is checked by integrating it to its end pose; a candidate that misses
//! the goal by more than 1e-6 (scaled) is discarded, so a returned path always reaches the goal.

use std::f64::consts::PI;

use shared::angle::wrap_to_pi;

/// Kind of a path segment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Steer {
    /// Full left turn.
    Left,
    /// Straight.
    Straight,
    /// Full right turn.
    Right,
}

/// One segment: a steering kind and a signed length in metres (negative = reversing).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// Steering of the segment.
    pub steer: Steer,
    /// Signed arc length, m (negative when reversing).
    pub length_m: f64,
}

/// A Reeds-Shepp path from a start pose to a goal pose.
#[derive(Debug, Clone, PartialEq)]
pub struct RsPath {
    /// Segments in order.
    pub segments: Vec<Segment>,
    /// Turning radius used, m.
    pub radius_m: f64,
}

impl RsPath {
    /// Total (unsigned) length, m.
    pub fn length_m(&self) -> f64 {
        self.segments.iter().map(|s| s.length_m.abs()).sum()
    }

    /// Poses `(x, y, theta, direction)` along the path, every `step_m` at most, starting with the
    /// start pose and ending with the goal; `direction` is +1 forward, -1 reverse.
    pub fn sample(&self, start: [f64; 3], step_m: f64) -> Vec<([f64; 3], f64)> {
        let step = step_m.max(1e-3);
        let mut out = vec![(
            start,
            self.segments.first().map_or(1.0, |s| s.length_m.signum()),
        )];
        let mut p = start;
        for seg in &self.segments {
            let n = ((seg.length_m.abs() / step).ceil() as usize).max(1);
            let dir = if seg.length_m < 0.0 { -1.0 } else { 1.0 };
            let q = p;
            for j in 1..=n {
                let l = seg.length_m * j as f64 / n as f64;
                out.push((advance(q, seg.steer, l, self.radius_m), dir));
            }
            p = advance(q, seg.steer, seg.length_m, self.radius_m);
        }
        out
    }
}

/// Moves a pose along one segment of signed length `l_m` with turning radius `r_m`.
fn advance(p: [f64; 3], steer: Steer, l_m: f64, r_m: f64) -> [f64; 3] {
    let [x, y, th] = p;
    match steer {
        Steer::Straight => [x + l_m * th.cos(), y + l_m * th.sin(), th],
        Steer::Left => {
            let v = l_m / r_m;
            [
                x + r_m * ((th + v).sin() - th.sin()),
                y + r_m * (-(th + v).cos() + th.cos()),
                th + v,
            ]
        }
        Steer::Right => {
            let v = l_m / r_m;
            [
                x + r_m * (-(th - v).sin() + th.sin()),
                y + r_m * ((th - v).cos() - th.cos()),
                th - v,
            ]
        }
    }
}

const ZERO: f64 = 1e-10;

fn mod2pi(a: f64) -> f64 {
    let v = a.rem_euclid(2.0 * PI);
    if v > PI {
        v - 2.0 * PI
    } else {
        v
    }
}

fn polar(x: f64, y: f64) -> (f64, f64) {
    (x.hypot(y), y.atan2(x))
}

fn lp_sp_lp(x: f64, y: f64, phi: f64) -> Option<[f64; 3]> {
    let (u, t) = polar(x - phi.sin(), y - 1.0 + phi.cos());
    if t >= -ZERO {
        let v = mod2pi(phi - t);
        if v >= -ZERO {
            return Some([t, u, v]);
        }
    }
    None
}

fn lp_sp_rp(x: f64, y: f64, phi: f64) -> Option<[f64; 3]> {
    let (u1, t1) = polar(x + phi.sin(), y - 1.0 - phi.cos());
    let u1 = u1 * u1;
    if u1 >= 4.0 {
        let u = (u1 - 4.0).sqrt();
        let theta = 2.0f64.atan2(u);
        let t = mod2pi(t1 + theta);
        let v = mod2pi(t - phi);
        if t >= -ZERO && v >= -ZERO {
            return Some([t, u, v]);
        }
    }
    None
}

fn lp_rm_l(x: f64, y: f64, phi: f64) -> Option<[f64; 3]> {
    let xi = x - phi.sin();
    let eta = y - 1.0 + phi.cos();
    let (u1, theta) = polar(xi, eta);
    if u1 <= 4.0 {
        let u = -2.0 * (0.25 * u1).asin();
        let t = mod2pi(theta + 0.5 * u + PI);
        let v = mod2pi(phi - t + u);
        if t >= -ZERO && u <= ZERO {
            return Some([t, u, v]);
        }
    }
    None
}

type Word = [Steer; 3];
const LSL: Word = [Steer::Left, Steer::Straight, Steer::Left];
const RSR: Word = [Steer::Right, Steer::Straight, Steer::Right];
const LSR: Word = [Steer::Left, Steer::Straight, Steer::Right];
const RSL: Word = [Steer::Right, Steer::Straight, Steer::Left];
const LRL: Word = [Steer::Left, Steer::Right, Steer::Left];
const RLR: Word = [Steer::Right, Steer::Left, Steer::Right];

/// All candidate (word, normalised signed lengths) for a goal at (x, y, phi) in the start's frame
/// with unit turning radius.
fn candidates(x: f64, y: f64, phi: f64) -> Vec<(Word, [f64; 3])> {
    let mut c = Vec::with_capacity(18);
    let neg = |l: [f64; 3]| [-l[0], -l[1], -l[2]];
    let rev = |l: [f64; 3]| [l[2], l[1], l[0]];
    // CSC
    if let Some(l) = lp_sp_lp(x, y, phi) {
        c.push((LSL, l));
    }
    if let Some(l) = lp_sp_lp(-x, y, -phi) {
        c.push((LSL, neg(l)));
    }
    if let Some(l) = lp_sp_lp(x, -y, -phi) {
        c.push((RSR, l));
    }
    if let Some(l) = lp_sp_lp(-x, -y, phi) {
        c.push((RSR, neg(l)));
    }
    if let Some(l) = lp_sp_rp(x, y, phi) {
        c.push((LSR, l));
    }
    if let Some(l) = lp_sp_rp(-x, y, -phi) {
        c.push((LSR, neg(l)));
    }
    if let Some(l) = lp_sp_rp(x, -y, -phi) {
        c.push((RSL, l));
    }
    if let Some(l) = lp_sp_rp(-x, -y, phi) {
        c.push((RSL, neg(l)));
    }
    // CCC
    if let Some(l) = lp_rm_l(x, y, phi) {
        c.push((LRL, l));
    }
    if let Some(l) = lp_rm_l(-x, y, -phi) {
        c.push((LRL, neg(l)));
    }
    if let Some(l) = lp_rm_l(x, -y, -phi) {
        c.push((RLR, l));
    }
    if let Some(l) = lp_rm_l(-x, -y, phi) {
        c.push((RLR, neg(l)));
    }
    let xb = x * phi.cos() + y * phi.sin();
    let yb = x * phi.sin() - y * phi.cos();
    if let Some(l) = lp_rm_l(xb, yb, phi) {
        c.push((LRL, rev(l)));
    }
    if let Some(l) = lp_rm_l(-xb, yb, -phi) {
        c.push((LRL, neg(rev(l))));
    }
    if let Some(l) = lp_rm_l(xb, -yb, -phi) {
        c.push((RLR, rev(l)));
    }
    if let Some(l) = lp_rm_l(-xb, -yb, phi) {
        c.push((RLR, neg(rev(l))));
    }
    c
}

/// All Reeds-Shepp candidate paths of the implemented families from `start` to `goal`
/// (poses `[x, y, theta]`), shortest first, each verified to reach the goal.
pub fn all_paths(start: [f64; 3], goal: [f64; 3], radius_m: f64) -> Vec<RsPath> {
    if radius_m.is_nan()
        || radius_m <= 0.0
        || start.iter().chain(goal.iter()).any(|v| !v.is_finite())
    {
        return Vec::new();
    }
    let (dx, dy) = (goal[0] - start[0], goal[1] - start[1]);
    let (s, c) = start[2].sin_cos();
    let x = (c * dx + s * dy) / radius_m;
    let y = (-s * dx + c * dy) / radius_m;
    let phi = wrap_to_pi(goal[2] - start[2]);
    let mut out: Vec<RsPath> = candidates(x, y, phi)
        .into_iter()
        .map(|(word, l)| RsPath {
            segments: word
                .iter()
                .zip(l)
                .filter(|(_, len)| len.abs() > 1e-9)
                .map(|(&steer, len)| Segment {
                    steer,
                    length_m: len * radius_m,
                })
                .collect(),
            radius_m,
        })
        .filter(|p| {
            let mut q = start;
            for seg in &p.segments {
                q = advance(q, seg.steer, seg.length_m, radius_m);
            }
            let tol = 1e-6 * (1.0 + radius_m);
            (q[0] - goal[0]).abs() < tol
                && (q[1] - goal[1]).abs() < tol
                && wrap_to_pi(q[2] - goal[2]).abs() < 1e-6
        })
        .collect();
    out.sort_by(|a, b| a.length_m().total_cmp(&b.length_m()));
    out
}

/// The shortest Reeds-Shepp path of the implemented families, if any.
pub fn shortest_path(start: [f64; 3], goal: [f64; 3], radius_m: f64) -> Option<RsPath> {
    all_paths(start, goal, radius_m).into_iter().next()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_ahead_and_behind_are_single_segments() {
        let p = shortest_path([0.0, 0.0, 0.0], [5.0, 0.0, 0.0], 2.0).unwrap();
        assert!((p.length_m() - 5.0).abs() < 1e-9, "{p:?}");
        let p = shortest_path([0.0, 0.0, 0.0], [-5.0, 0.0, 0.0], 2.0).unwrap();
        assert!((p.length_m() - 5.0).abs() < 1e-9);
        assert!(p.segments.iter().all(|s| s.length_m < 0.0));
    }

    #[test]
    fn quarter_turn_is_an_arc() {
        // A left quarter circle of radius 2 ends at (2, 2, pi/2).
        let p = shortest_path([0.0, 0.0, 0.0], [2.0, 2.0, PI / 2.0], 2.0).unwrap();
        assert!((p.length_m() - PI).abs() < 1e-6, "{p:?}");
    }

    #[test]
    fn random_goals_are_reached_by_the_samples() {
        let mut found = 0;
        for i in 0..200 {
            let f = i as f64;
            let goal = [
                10.0 * (f * 0.37).sin(),
                10.0 * (f * 0.71).cos(),
                3.0 * (f * 1.3).sin(),
            ];
            let start = [1.0, -2.0, 0.4];
            if let Some(p) = shortest_path(start, goal, 2.5) {
                found += 1;
                let pts = p.sample(start, 0.1);
                let last = pts.last().unwrap().0;
                assert!((last[0] - goal[0]).abs() < 1e-6 && (last[1] - goal[1]).abs() < 1e-6);
                // Consecutive samples are at most one step apart.
                for w in pts.windows(2) {
                    assert!((w[1].0[0] - w[0].0[0]).hypot(w[1].0[1] - w[0].0[1]) <= 0.1 + 1e-9);
                }
                // No shorter than the straight-line distance.
                assert!(p.length_m() + 1e-9 >= (goal[0] - start[0]).hypot(goal[1] - start[1]));
            }
        }
        // CSC and CCC together connect almost every pair of poses.
        assert!(found >= 190, "found {found}");
    }

    #[test]
    fn bad_input_gives_no_path() {
        assert!(shortest_path([0.0, 0.0, 0.0], [f64::NAN, 0.0, 0.0], 2.0).is_none());
        assert!(shortest_path([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], 0.0).is_none());
    }
}
