//! The safe corridor of eq. 17 (paper Fig. 5b): for every OCP node and each disk centre of the
//! double-circle model, an axis-aligned box grown from the centre in the four directions
//! (counter-clockwise: +x, +y, -x, -y) by steps of `step_m` until one more step would bring the
//! box closer than the disk radius R (plus a margin) to an obstacle, leave the map shrunk by R,
//! or exceed `limit_m` from the seed. Distances are exact (parry2d), not a grid.
//!
//! Growth is accelerated without changing its outcome: after an exact distance query the box
//! knows its slack (distance minus R); a step no longer than the remaining slack cannot create a
//! collision (a step of delta moves the box by delta in Hausdorff distance), so it is accepted
//! without a query. A seed that is itself infeasible is nudged to the nearest feasible point
//! (rings of `step_m / 2`), up to `nudge_max_m`.

use shared::scenario::Bounds;
use shared::vehicle::VehicleParams;
use vehicle_model::trajectory::Trajectory;

use super::geometry::ObstacleField;
use super::types::{Aabb, NodeBoxes};
use super::verify::StartMargin;

/// Tuning of the corridor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CorridorConfig {
    /// Growth step (the paper's delta), m.
    pub step_m: f64,
    /// Largest extension of a box from its seed in each direction (the paper's L_limit), m.
    pub limit_m: f64,
    /// Extra clearance beyond the disk radius for the interior nodes, m (grows on retries).
    pub margin_m: f64,
    /// Planning clearance margin beyond the disk radius for every node, the end nodes
    /// included, m (the plan's [`crate::plan::PlanOptions::clearance_margin_m`]; the end nodes'
    /// disk centres must keep it).
    pub clearance_margin_m: f64,
    /// A lower clearance margin near the start, by node time from the first node
    /// ([`StartMargin`]; `None`: `clearance_margin_m` at every node).
    pub start_margin: Option<StartMargin>,
    /// Farthest a blocked seed may be moved, m.
    pub nudge_max_m: f64,
}

impl Default for CorridorConfig {
    fn default() -> Self {
        Self {
            step_m: 0.1,
            limit_m: 4.0,
            margin_m: 0.0,
            clearance_margin_m: 0.0,
            start_margin: None,
            nudge_max_m: 2.0,
        }
    }
}

/// Why a corridor could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CorridorError {
    /// A seed had no feasible point within `nudge_max_m`.
    #[error("corridor: node {node} {disk} disk seed ({x_m:.3}, {y_m:.3}) has no free point within {nudge_max_m} m")]
    SeedBlocked {
        /// Node index.
        node: usize,
        /// "front" or "rear".
        disk: &'static str,
        /// Seed x, m.
        x_m: f64,
        /// Seed y, m.
        y_m: f64,
        /// The search radius, m.
        nudge_max_m: f64,
    },
    /// A parameter is not usable.
    #[error("corridor: invalid configuration: {what}")]
    InvalidConfig {
        /// What is wrong.
        what: &'static str,
    },
}

/// Statistics of a corridor build.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CorridorStats {
    /// Seeds that had to be nudged.
    pub nudged_seeds: usize,
    /// Largest nudge, m.
    pub max_nudge_m: f64,
    /// Exact distance queries made.
    pub distance_queries: usize,
}

struct Grower<'a> {
    field: &'a ObstacleField,
    /// Region the centre may occupy: the map shrunk by the clearance radius.
    inner: Aabb,
    bounds: Bounds,
    clearance_m: f64,
    cfg: &'a CorridorConfig,
    queries: usize,
}

impl Grower<'_> {
    fn set_clearance(&mut self, c: f64) {
        self.clearance_m = c;
        self.inner = Aabb {
            x_min: self.bounds.x_min + c,
            x_max: self.bounds.x_max - c,
            y_min: self.bounds.y_min + c,
            y_max: self.bounds.y_max - c,
        };
    }

    fn slack(&mut self, b: &Aabb) -> f64 {
        self.queries += 1;
        self.field
            .box_clearance_m(b, self.clearance_m + self.cfg.limit_m * 2.0)
            - self.clearance_m
    }

    fn point_ok(&mut self, x: f64, y: f64) -> bool {
        self.inner.contains(x, y)
            && self.slack(&Aabb {
                x_min: x,
                x_max: x,
                y_min: y,
                y_max: y,
            }) >= 0.0
    }

    /// Nearest feasible point to `p`: `p` itself, else on rings of growing radius.
    fn nudge(&mut self, p: [f64; 2]) -> Option<[f64; 2]> {
        if self.point_ok(p[0], p[1]) {
            return Some(p);
        }
        let dr = (self.cfg.step_m / 2.0).max(0.01);
        let rings = (self.cfg.nudge_max_m / dr).ceil() as usize;
        for k in 1..=rings {
            let r = k as f64 * dr;
            let n = (8 * k).max(16);
            // Candidates on this ring, nearest angle order is irrelevant: all are at distance r.
            let mut best: Option<([f64; 2], f64)> = None;
            for j in 0..n {
                let a = 2.0 * std::f64::consts::PI * j as f64 / n as f64;
                let q = [p[0] + r * a.cos(), p[1] + r * a.sin()];
                if self.inner.contains(q[0], q[1]) {
                    self.queries += 1;
                    let s = self
                        .field
                        .point_clearance_within_m(q[0], q[1], self.clearance_m + 1.0)
                        - self.clearance_m;
                    if s >= 0.0 && best.is_none_or(|(_, bs)| s > bs) {
                        best = Some((q, s));
                    }
                }
            }
            if let Some((q, _)) = best {
                return Some(q);
            }
        }
        None
    }

    fn grow(&mut self, seed: [f64; 2]) -> Aabb {
        let mut b = Aabb {
            x_min: seed[0],
            x_max: seed[0],
            y_min: seed[1],
            y_max: seed[1],
        };
        let mut slack = self.slack(&b);
        let mut active = [true; 4];
        let step = self.cfg.step_m;
        let lim = self.cfg.limit_m;
        while active.iter().any(|&a| a) {
            for (dir, act) in active.iter_mut().enumerate() {
                if !*act {
                    continue;
                }
                let mut c = b;
                let room = match dir {
                    0 => (seed[0] + lim).min(self.inner.x_max) - b.x_max,
                    1 => (seed[1] + lim).min(self.inner.y_max) - b.y_max,
                    2 => b.x_min - (seed[0] - lim).max(self.inner.x_min),
                    _ => b.y_min - (seed[1] - lim).max(self.inner.y_min),
                };
                let d = step.min(room);
                if d <= 1e-12 {
                    *act = false;
                    continue;
                }
                match dir {
                    0 => c.x_max += d,
                    1 => c.y_max += d,
                    2 => c.x_min -= d,
                    _ => c.y_min -= d,
                }
                if d <= slack {
                    slack -= d;
                    b = c;
                } else {
                    let s = self.slack(&c);
                    if s >= 0.0 {
                        slack = s;
                        b = c;
                    } else {
                        *act = false;
                    }
                }
            }
        }
        b
    }
}

/// Builds the corridor for the disk centres of every sample of `nodes` (one [`NodeBoxes`] per
/// sample). Every returned box contains its (possibly nudged) seed and keeps
/// `R + clearance_margin + margin` from every obstacle and from the map edges; the first and last
/// boxes keep `R + clearance_margin`, are never nudged and so contain the boundary disk centres
/// (else [`CorridorError::SeedBlocked`]).
pub fn build_corridor(
    vehicle: &VehicleParams,
    field: &ObstacleField,
    bounds: &Bounds,
    nodes: &Trajectory,
    cfg: &CorridorConfig,
) -> Result<(Vec<NodeBoxes>, CorridorStats), CorridorError> {
    build_corridor_padded(vehicle, field, bounds, nodes, cfg, &[])
}

/// [`build_corridor`] with more clearance at some interior nodes: node `k`'s boxes keep
/// `pad_m[k]` more from every obstacle (missing entries: 0; the end nodes are never padded).
/// The plan's margin repair uses it to push the nodes around a stretch where the footprint dips
/// below the margin between nodes.
pub fn build_corridor_padded(
    vehicle: &VehicleParams,
    field: &ObstacleField,
    bounds: &Bounds,
    nodes: &Trajectory,
    cfg: &CorridorConfig,
    pad_m: &[f64],
) -> Result<(Vec<NodeBoxes>, CorridorStats), CorridorError> {
    if pad_m.iter().any(|p| !(p.is_finite() && *p >= 0.0)) {
        return Err(CorridorError::InvalidConfig {
            what: "node pads must be finite and >= 0",
        });
    }
    if !(cfg.step_m > 0.0
        && cfg.limit_m >= 0.0
        && cfg.margin_m >= 0.0
        && cfg.clearance_margin_m >= 0.0
        && cfg.nudge_max_m >= 0.0)
    {
        return Err(CorridorError::InvalidConfig {
            what: "step_m must be > 0; limit_m, margin_m, clearance_margin_m, nudge_max_m >= 0",
        });
    }
    let r_end = vehicle.disk_radius_m() + cfg.clearance_margin_m;
    let r = r_end + cfg.margin_m;
    let mut g = Grower {
        field,
        inner: Aabb {
            x_min: bounds.x_min + r,
            x_max: bounds.x_max - r,
            y_min: bounds.y_min + r,
            y_max: bounds.y_max - r,
        },
        bounds: *bounds,
        clearance_m: r,
        cfg,
        queries: 0,
    };
    let mut stats = CorridorStats::default();
    let mut out = Vec::with_capacity(nodes.samples.len());
    let last = nodes.samples.len().saturating_sub(1);
    let t_first_s = nodes.samples.first().map_or(0.0, |s| s.t_s);
    for (k, s) in nodes.samples.iter().enumerate() {
        let (f, rr) = vehicle.disk_centres(s.state.x_m, s.state.y_m, s.state.theta_rad);
        let mut boxes = [None, None];
        // The two end nodes hold the fixed boundary states: their boxes are grown with the
        // radius R plus the clearance margin only and never nudged, so they always contain the
        // boundary disk centres (the caller ensures those keep that clearance).
        let end = k == 0 || k == last;
        // Near a moving start the margin is lowered (the node's time along the guess).
        let lowered_m = cfg.start_margin.map_or(0.0, |m| {
            cfg.clearance_margin_m - m.at_m(s.t_s - t_first_s, cfg.clearance_margin_m)
        });
        let pad = if end {
            0.0
        } else {
            pad_m.get(k).copied().unwrap_or(0.0)
        };
        g.set_clearance(if end { r_end } else { r + pad } - lowered_m);
        for (i, (c, name)) in [(f, "front"), (rr, "rear")].into_iter().enumerate() {
            let nudged = if end {
                g.point_ok(c[0], c[1]).then_some(c)
            } else {
                g.nudge(c)
            };
            let seed = nudged.ok_or(CorridorError::SeedBlocked {
                node: k,
                disk: name,
                x_m: c[0],
                y_m: c[1],
                nudge_max_m: cfg.nudge_max_m,
            })?;
            let moved = (seed[0] - c[0]).hypot(seed[1] - c[1]);
            if moved > 0.0 {
                stats.nudged_seeds += 1;
                stats.max_nudge_m = stats.max_nudge_m.max(moved);
            }
            boxes[i] = Some(g.grow(seed));
        }
        if let [Some(front), Some(rear)] = boxes {
            out.push(NodeBoxes { front, rear });
        }
    }
    stats.distance_queries = g.queries;
    Ok((out, stats))
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::scenario::Obstacle;
    use shared::state::{FullState, TrajectorySample};

    fn bounds() -> Bounds {
        Bounds::square(25.0)
    }

    fn one(x: f64, y: f64, th: f64) -> Trajectory {
        Trajectory {
            samples: vec![TrajectorySample {
                state: FullState {
                    x_m: x,
                    y_m: y,
                    theta_rad: th,
                    ..Default::default()
                },
                ..Default::default()
            }],
        }
    }

    /// Nodes at rest along the x axis, heading +x.
    fn along_x(xs: &[f64]) -> Trajectory {
        Trajectory {
            samples: xs
                .iter()
                .map(|&x| TrajectorySample {
                    state: FullState {
                        x_m: x,
                        ..Default::default()
                    },
                    ..Default::default()
                })
                .collect(),
        }
    }

    #[test]
    fn boxes_stop_at_r_from_obstacles_and_at_the_limit() {
        let v = VehicleParams::default();
        let r = v.disk_radius_m();
        let wall = Obstacle {
            vertices: vec![[5.0, -10.0], [6.0, -10.0], [6.0, 10.0], [5.0, 10.0]],
        };
        let field = ObstacleField::new(std::slice::from_ref(&wall)).unwrap();
        let cfg = CorridorConfig::default();
        let (b, stats) = build_corridor(&v, &field, &bounds(), &one(0.0, 0.0, 0.0), &cfg).unwrap();
        let front = b[0].front; // centre at x = 2.588
        let c = v.front_disk_offset_m();
        // +x stops within one step of 5 - R; other sides reach the limit.
        assert!(
            front.x_max <= 5.0 - r + 1e-9 && front.x_max > 5.0 - r - cfg.step_m,
            "{front:?}"
        );
        assert!((front.x_min - (c - 4.0)).abs() < 1e-9);
        assert!((front.y_max - 4.0).abs() < 1e-9 && (front.y_min + 4.0).abs() < 1e-9);
        assert!(field.box_clearance_m(&front, 10.0) >= r);
        // Far fewer exact queries than growth steps (2 disks x ~150 steps).
        assert!(stats.distance_queries < 200, "{stats:?}");
        assert_eq!(stats.nudged_seeds, 0);
    }

    #[test]
    fn accelerated_growth_equals_naive_growth() {
        let v = VehicleParams::default();
        let r = v.disk_radius_m();
        let obs = Obstacle {
            vertices: vec![[3.0, 1.0], [6.0, 2.5], [4.0, 5.0]],
        };
        let field = ObstacleField::new(&[obs]).unwrap();
        let cfg = CorridorConfig::default();
        let (b, _) = build_corridor(&v, &field, &bounds(), &one(-2.0, 0.5, 0.3), &cfg).unwrap();
        // Naive: query every step.
        let seed = v.disk_centres(-2.0, 0.5, 0.3).0;
        assert!(field.point_clearance_m(seed[0], seed[1]).0 > r);
        let mut nb = Aabb {
            x_min: seed[0],
            x_max: seed[0],
            y_min: seed[1],
            y_max: seed[1],
        };
        let mut active = [true; 4];
        while active.iter().any(|&a| a) {
            for (d, act) in active.iter_mut().enumerate() {
                if !*act {
                    continue;
                }
                let mut c = nb;
                match d {
                    0 => c.x_max = (c.x_max + 0.1).min(seed[0] + 4.0),
                    1 => c.y_max = (c.y_max + 0.1).min(seed[1] + 4.0),
                    2 => c.x_min = (c.x_min - 0.1).max(seed[0] - 4.0),
                    _ => c.y_min = (c.y_min - 0.1).max(seed[1] - 4.0),
                }
                if c == nb || field.box_clearance_m(&c, f64::INFINITY) < r {
                    *act = false;
                } else {
                    nb = c;
                }
            }
        }
        let f = b[0].front;
        for (p, q) in [
            (f.x_min, nb.x_min),
            (f.x_max, nb.x_max),
            (f.y_min, nb.y_min),
            (f.y_max, nb.y_max),
        ] {
            assert!((p - q).abs() < 1e-9, "{f:?} vs {nb:?}");
        }
    }

    #[test]
    fn padded_nodes_keep_their_pad_and_the_end_nodes_are_never_padded() {
        let v = VehicleParams::default();
        let r = v.disk_radius_m();
        // A wall 3 m above a straight line of three nodes.
        let wall = Obstacle {
            vertices: vec![[-20.0, 3.0], [20.0, 3.0], [20.0, 4.0], [-20.0, 4.0]],
        };
        let field = ObstacleField::new(std::slice::from_ref(&wall)).unwrap();
        let three = along_x(&[-5.0, 0.0, 5.0]);
        let cfg = CorridorConfig::default();
        let top = |b: &[NodeBoxes], k: usize| b[k].front.y_max;
        let (plain, _) = build_corridor(&v, &field, &bounds(), &three, &cfg).unwrap();
        let pad = 0.6;
        let (padded, _) =
            build_corridor_padded(&v, &field, &bounds(), &three, &cfg, &[pad, pad, pad]).unwrap();
        // The interior node's boxes stop `pad` lower (to within one growth step); the end nodes
        // are unchanged.
        assert!(top(&plain, 1) <= 3.0 - r + 1e-9 && top(&plain, 1) > 3.0 - r - cfg.step_m);
        assert!(
            top(&padded, 1) <= 3.0 - r - pad + 1e-9 && top(&padded, 1) > 3.0 - r - pad - cfg.step_m,
            "{:?}",
            padded[1]
        );
        assert!(field.box_clearance_m(&padded[1].front, 10.0) >= r + pad - 1e-9);
        for k in [0, 2] {
            assert_eq!(plain[k], padded[k], "end node {k}");
        }
        // Missing entries are 0; bad pads are refused.
        let (short, _) = build_corridor_padded(&v, &field, &bounds(), &three, &cfg, &[]).unwrap();
        assert_eq!(short, plain);
        for bad in [-0.1, f64::NAN, f64::INFINITY] {
            let e = build_corridor_padded(&v, &field, &bounds(), &three, &cfg, &[0.0, bad])
                .unwrap_err();
            assert!(matches!(e, CorridorError::InvalidConfig { .. }), "{e}");
        }
    }

    #[test]
    fn blocked_seeds_are_nudged_or_refused() {
        let v = VehicleParams::default();
        let r = v.disk_radius_m();
        let post = Obstacle {
            vertices: vec![[2.0, -0.5], [3.0, -0.5], [3.0, 0.5], [2.0, 0.5]],
        };
        let field = ObstacleField::new(&[post]).unwrap();
        let three = along_x(&[-10.0, 0.0, 10.0]);
        let (b, stats) =
            build_corridor(&v, &field, &bounds(), &three, &CorridorConfig::default()).unwrap();
        assert_eq!(stats.nudged_seeds, 1, "{stats:?}");
        assert!(
            stats.max_nudge_m > 1.5 && stats.max_nudge_m <= 2.0,
            "{stats:?}"
        );
        assert!(field.box_clearance_m(&b[1].front, 10.0) >= r - 1e-9);
        assert!(!b[1].front.contains(2.58775, 0.0));
        let tight = CorridorConfig {
            nudge_max_m: 0.3,
            ..Default::default()
        };
        let e = build_corridor(&v, &field, &bounds(), &three, &tight).unwrap_err();
        assert!(
            matches!(
                e,
                CorridorError::SeedBlocked {
                    node: 1,
                    disk: "front",
                    ..
                }
            ),
            "{e}"
        );
        // End nodes are never nudged: a blocked boundary state is refused.
        let e = build_corridor(
            &v,
            &field,
            &bounds(),
            &one(0.0, 0.0, 0.0),
            &CorridorConfig::default(),
        )
        .unwrap_err();
        assert!(
            matches!(
                e,
                CorridorError::SeedBlocked {
                    node: 0,
                    disk: "front",
                    ..
                }
            ),
            "{e}"
        );
        // Map edges: the box stays R inside.
        let (b, _) = build_corridor(
            &v,
            &field,
            &bounds(),
            &one(-22.0, -22.0, 0.0),
            &CorridorConfig::default(),
        )
        .unwrap();
        assert!(b[0].rear.x_min >= -25.0 + r - 1e-9 && b[0].rear.y_min >= -25.0 + r - 1e-9);
    }
}
