//! Hybrid A* over (x, y, theta) (issue 5, item 2): the geometric warm start of the OCP.
//!
//! Motion primitives are arcs of fixed length at a few steering angles (full lock left, straight,
//! full lock right, at a fraction of `phi_max`), driven forward and in reverse. Each primitive is
//! collision-checked on the double-circle model every `check_step_m` with exact parry2d
//! distances, the same model the corridor and the OCP use, so the warm start lies inside the
//! space the OCP can represent. The heuristic is the larger of the Euclidean distance and a
//! holonomic 8-connected Dijkstra distance around the obstacles. A Reeds-Shepp analytic
//! expansion to the exact goal pose is tried as the search gets close and every few expansions.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap};
use std::time::Instant;

use shared::angle::wrap_to_pi;
use shared::scenario::Bounds;
use shared::vehicle::VehicleParams;

use super::geometry::{disks_free, ObstacleField};
use super::reeds_shepp::{all_paths, Steer};

/// Tuning of the search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HybridAstarConfig {
    /// Cell size in x and y, m.
    pub xy_resolution_m: f64,
    /// Number of heading cells over 2 pi.
    pub theta_bins: usize,
    /// Arc length of one motion primitive, m.
    pub step_m: f64,
    /// Spacing of collision checks along a primitive or an analytic expansion, m.
    pub check_step_m: f64,
    /// Steering angle of the turning primitives as a fraction of `phi_max`.
    pub steer_fraction: f64,
    /// Cost multiplier of reversing.
    pub reverse_factor: f64,
    /// Extra cost of a change of direction, m.
    pub switch_cost_m: f64,
    /// Extra cost per metre driven with the wheels turned.
    pub steer_cost_per_m: f64,
    /// Most node expansions before giving up.
    pub max_expansions: usize,
    /// Try the analytic expansion on every expansion within this heuristic distance, m
    /// (and on every 8th expansion otherwise).
    pub analytic_range_m: f64,
    /// Extra clearance beyond the disk radius, m.
    pub margin_m: f64,
}

impl Default for HybridAstarConfig {
    fn default() -> Self {
        Self {
            xy_resolution_m: 0.5,
            theta_bins: 72,
            step_m: 1.0,
            check_step_m: 0.25,
            steer_fraction: 0.8,
            reverse_factor: 2.0,
            switch_cost_m: 4.0,
            steer_cost_per_m: 0.1,
            max_expansions: 40_000,
            analytic_range_m: 12.0,
            margin_m: 0.0,
        }
    }
}

/// One pose of the geometric path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathPose {
    /// Rear-axle x, m.
    pub x_m: f64,
    /// Rear-axle y, m.
    pub y_m: f64,
    /// Heading, rad.
    pub theta_rad: f64,
    /// +1 driving forward into this pose, -1 reversing.
    pub direction: f64,
    /// Steering angle used to reach this pose, rad.
    pub steer_rad: f64,
}

/// A collision-free geometric path from start to goal.
#[derive(Debug, Clone, PartialEq)]
pub struct HybridPath {
    /// Poses from the start to the exact goal, at most `check_step_m` apart.
    pub poses: Vec<PathPose>,
    /// Node expansions the search took.
    pub expansions: usize,
}

/// Why the search found no path.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HybridAstarError {
    /// The start pose's disks touch an obstacle or the map edge.
    #[error("hybrid A*: start pose ({x_m:.3}, {y_m:.3}) is not collision-free")]
    StartBlocked {
        /// x, m.
        x_m: f64,
        /// y, m.
        y_m: f64,
    },
    /// The goal pose's disks touch an obstacle or the map edge.
    #[error("hybrid A*: goal pose ({x_m:.3}, {y_m:.3}) is not collision-free")]
    GoalBlocked {
        /// x, m.
        x_m: f64,
        /// y, m.
        y_m: f64,
    },
    /// The open set ran empty or the expansion budget ran out.
    #[error("hybrid A*: no path after {expansions} expansions")]
    NoPath {
        /// Expansions done.
        expansions: usize,
    },
    /// The deadline passed.
    #[error("hybrid A*: deadline passed after {expansions} expansions")]
    DeadlineExceeded {
        /// Expansions done.
        expansions: usize,
    },
    /// A parameter is not usable.
    #[error("hybrid A*: invalid configuration: {what}")]
    InvalidConfig {
        /// What is wrong.
        what: &'static str,
    },
}

#[derive(Debug, Clone, Copy)]
struct Node {
    pose: [f64; 3],
    g: f64,
    parent: Option<usize>,
    direction: f64,
    steer_rad: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Open {
    f: f64,
    node: usize,
}

impl Eq for Open {}

impl Ord for Open {
    fn cmp(&self, other: &Self) -> Ordering {
        // Min-heap on f, ties broken by node index for determinism.
        other
            .f
            .total_cmp(&self.f)
            .then_with(|| other.node.cmp(&self.node))
    }
}

impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// The 2-D holonomic distance-to-goal grid used as heuristic.
struct HoloGrid {
    x0: f64,
    y0: f64,
    res: f64,
    nx: usize,
    ny: usize,
    dist: Vec<f64>,
}

impl HoloGrid {
    fn build(
        vehicle: &VehicleParams,
        field: &ObstacleField,
        bounds: &Bounds,
        goal: [f64; 2],
        res: f64,
    ) -> Self {
        let nx = ((bounds.x_max - bounds.x_min) / res).ceil() as usize + 1;
        let ny = ((bounds.y_max - bounds.y_min) / res).ceil() as usize + 1;
        // The rear axle lies within |rear_disk_offset| of the rear disk centre, which keeps R
        // from obstacles; minus half a cell diagonal keeps the heuristic optimistic.
        let need =
            (vehicle.disk_radius_m() - vehicle.rear_disk_offset_m().abs() - res * 0.7072).max(0.0);
        let mut blocked = vec![false; nx * ny];
        for iy in 0..ny {
            for ix in 0..nx {
                let x = bounds.x_min + ix as f64 * res;
                let y = bounds.y_min + iy as f64 * res;
                blocked[iy * nx + ix] = field.point_clearance_within_m(x, y, need) < need;
            }
        }
        let mut dist = vec![f64::INFINITY; nx * ny];
        let cell = |x: f64, y: f64| -> Option<usize> {
            let ix = ((x - bounds.x_min) / res).round();
            let iy = ((y - bounds.y_min) / res).round();
            (ix >= 0.0 && iy >= 0.0 && (ix as usize) < nx && (iy as usize) < ny)
                .then(|| iy as usize * nx + ix as usize)
        };
        let mut heap = BinaryHeap::new();
        if let Some(g) = cell(goal[0], goal[1]) {
            dist[g] = 0.0;
            heap.push(Open { f: 0.0, node: g });
        }
        let diag = res * std::f64::consts::SQRT_2;
        while let Some(Open { f, node }) = heap.pop() {
            if f > dist[node] {
                continue;
            }
            let (ix, iy) = ((node % nx) as i64, (node / nx) as i64);
            for (dx, dy, c) in [
                (1, 0, res),
                (-1, 0, res),
                (0, 1, res),
                (0, -1, res),
                (1, 1, diag),
                (1, -1, diag),
                (-1, 1, diag),
                (-1, -1, diag),
            ] {
                let (jx, jy) = (ix + dx, iy + dy);
                if jx < 0 || jy < 0 || jx >= nx as i64 || jy >= ny as i64 {
                    continue;
                }
                let j = jy as usize * nx + jx as usize;
                if blocked[j] {
                    continue;
                }
                let nd = f + c;
                if nd < dist[j] {
                    dist[j] = nd;
                    heap.push(Open { f: nd, node: j });
                }
            }
        }
        Self {
            x0: bounds.x_min,
            y0: bounds.y_min,
            res,
            nx,
            ny,
            dist,
        }
    }

    fn at(&self, x: f64, y: f64) -> f64 {
        let ix = ((x - self.x0) / self.res).round();
        let iy = ((y - self.y0) / self.res).round();
        if ix < 0.0 || iy < 0.0 || ix as usize >= self.nx || iy as usize >= self.ny {
            return f64::INFINITY;
        }
        // Unreachable cells (blocked or enclosed) fall back to a large finite cost so the search
        // still explores them rather than failing on a coarse grid artefact.
        let d = self.dist[iy as usize * self.nx + ix as usize];
        if d.is_finite() {
            (d - self.res).max(0.0)
        } else {
            1e3
        }
    }
}

/// Most cells of the holonomic heuristic grid (bounds the memory of one search).
pub const MAX_GRID_CELLS: f64 = 4.0e6;

/// Searches a collision-free path from `start` to `goal` (poses `[x, y, theta]`).
pub fn search(
    vehicle: &VehicleParams,
    field: &ObstacleField,
    bounds: &Bounds,
    start: [f64; 3],
    goal: [f64; 3],
    cfg: &HybridAstarConfig,
    deadline: Option<Instant>,
) -> Result<HybridPath, HybridAstarError> {
    if !(cfg.xy_resolution_m > 0.0
        && cfg.step_m > 0.0
        && cfg.check_step_m > 0.0
        && cfg.theta_bins >= 8
        && cfg.steer_fraction > 0.0
        && cfg.steer_fraction <= 1.0)
    {
        return Err(HybridAstarError::InvalidConfig {
            what: "resolutions and steps must be > 0, theta_bins >= 8, steer_fraction in (0, 1]",
        });
    }
    let cells = ((bounds.x_max - bounds.x_min) / cfg.xy_resolution_m + 1.0)
        * ((bounds.y_max - bounds.y_min) / cfg.xy_resolution_m + 1.0);
    if !(cells.is_finite() && cells <= MAX_GRID_CELLS) {
        return Err(HybridAstarError::InvalidConfig {
            what: "map too large for the heuristic grid at this resolution",
        });
    }
    let free = |p: [f64; 3]| disks_free(vehicle, field, bounds, p, cfg.margin_m);
    if !start.iter().all(|v| v.is_finite()) || !free(start) {
        return Err(HybridAstarError::StartBlocked {
            x_m: start[0],
            y_m: start[1],
        });
    }
    if !goal.iter().all(|v| v.is_finite()) || !free(goal) {
        return Err(HybridAstarError::GoalBlocked {
            x_m: goal[0],
            y_m: goal[1],
        });
    }
    let steer = cfg.steer_fraction * vehicle.phi_max_rad;
    let radius_m = vehicle.wheelbase_m / steer.tan();
    let holo = HoloGrid::build(
        vehicle,
        field,
        bounds,
        [goal[0], goal[1]],
        cfg.xy_resolution_m,
    );
    let h = |p: [f64; 3]| -> f64 {
        let e = (p[0] - goal[0]).hypot(p[1] - goal[1]);
        e.max(holo.at(p[0], p[1]))
    };
    let key = |p: [f64; 3]| -> (i64, i64, i64) {
        let bin = 2.0 * std::f64::consts::PI / cfg.theta_bins as f64;
        (
            ((p[0] - bounds.x_min) / cfg.xy_resolution_m).floor() as i64,
            ((p[1] - bounds.y_min) / cfg.xy_resolution_m).floor() as i64,
            (wrap_to_pi(p[2]) / bin).round() as i64 % cfg.theta_bins as i64,
        )
    };
    let mut nodes = vec![Node {
        pose: start,
        g: 0.0,
        parent: None,
        direction: 1.0,
        steer_rad: 0.0,
    }];
    let mut best: HashMap<(i64, i64, i64), usize> = HashMap::new();
    best.insert(key(start), 0);
    let mut open = BinaryHeap::new();
    open.push(Open {
        f: h(start),
        node: 0,
    });
    let mut closed: HashMap<(i64, i64, i64), ()> = HashMap::new();
    let n_sub = ((cfg.step_m / cfg.check_step_m).ceil() as usize).max(1);
    let mut expansions = 0usize;
    let primitives: Vec<(f64, f64)> = [1.0, -1.0]
        .iter()
        .flat_map(|&d| [-steer, 0.0, steer].map(move |s| (d, s)))
        .collect();
    while let Some(Open { node, .. }) = open.pop() {
        let cur = nodes[node];
        let k = key(cur.pose);
        if closed.contains_key(&k) {
            continue;
        }
        closed.insert(k, ());
        expansions += 1;
        if expansions > cfg.max_expansions {
            break;
        }
        if expansions.is_multiple_of(128) && deadline.is_some_and(|d| Instant::now() >= d) {
            return Err(HybridAstarError::DeadlineExceeded { expansions });
        }
        // Analytic expansion.
        let hd = h(cur.pose);
        if hd <= cfg.analytic_range_m || expansions % 8 == 1 {
            for rs in all_paths(cur.pose, goal, radius_m).into_iter().take(4) {
                let mut ok = true;
                let mut tail = Vec::new();
                let mut p = cur.pose;
                for seg in &rs.segments {
                    let n = ((seg.length_m.abs() / cfg.check_step_m).ceil() as usize).max(1);
                    let s = match seg.steer {
                        Steer::Left => steer,
                        Steer::Straight => 0.0,
                        Steer::Right => -steer,
                    };
                    let dir = seg.length_m.signum();
                    let q0 = p;
                    for j in 1..=n {
                        let l = seg.length_m * j as f64 / n as f64;
                        let q = drive(q0, l, s, vehicle.wheelbase_m);
                        if !free(q) {
                            ok = false;
                            break;
                        }
                        tail.push(PathPose {
                            x_m: q[0],
                            y_m: q[1],
                            theta_rad: q[2],
                            direction: dir,
                            steer_rad: s,
                        });
                    }
                    if !ok {
                        break;
                    }
                    p = drive(q0, seg.length_m, s, vehicle.wheelbase_m);
                }
                if ok {
                    let mut poses = reconstruct(&nodes, node, vehicle, n_sub, cfg.step_m);
                    poses.extend(tail);
                    if let Some(last) = poses.last_mut() {
                        last.x_m = goal[0];
                        last.y_m = goal[1];
                        last.theta_rad = goal[2];
                    }
                    return Ok(HybridPath { poses, expansions });
                }
            }
        }
        'prim: for &(dir, s) in &primitives {
            let mut q = cur.pose;
            for j in 1..=n_sub {
                q = drive(
                    cur.pose,
                    dir * cfg.step_m * j as f64 / n_sub as f64,
                    s,
                    vehicle.wheelbase_m,
                );
                if !free(q) {
                    continue 'prim;
                }
            }
            let kq = key(q);
            if closed.contains_key(&kq) {
                continue;
            }
            let mut cost = cfg.step_m * if dir < 0.0 { cfg.reverse_factor } else { 1.0 };
            if s != 0.0 {
                cost += cfg.steer_cost_per_m * cfg.step_m;
            }
            if cur.parent.is_some() && dir != cur.direction {
                cost += cfg.switch_cost_m;
            }
            let g = cur.g + cost;
            if let Some(&other) = best.get(&kq) {
                if nodes[other].g <= g {
                    continue;
                }
            }
            nodes.push(Node {
                pose: q,
                g,
                parent: Some(node),
                direction: dir,
                steer_rad: s,
            });
            let id = nodes.len() - 1;
            best.insert(kq, id);
            open.push(Open {
                f: g + h(q),
                node: id,
            });
        }
    }
    Err(HybridAstarError::NoPath { expansions })
}

/// Exact kinematic-bicycle motion over signed arc length `l_m` at constant steering `steer_rad`.
fn drive(p: [f64; 3], l_m: f64, steer_rad: f64, wheelbase_m: f64) -> [f64; 3] {
    let k = steer_rad.tan() / wheelbase_m;
    if k.abs() < 1e-12 {
        return [p[0] + l_m * p[2].cos(), p[1] + l_m * p[2].sin(), p[2]];
    }
    let th = p[2] + k * l_m;
    [
        p[0] + ((th).sin() - p[2].sin()) / k,
        p[1] + (-(th).cos() + p[2].cos()) / k,
        th,
    ]
}

/// The poses from the start to node `end`, densified every `step_m / n_sub`.
fn reconstruct(
    nodes: &[Node],
    end: usize,
    vehicle: &VehicleParams,
    n_sub: usize,
    step_m: f64,
) -> Vec<PathPose> {
    let mut chain = vec![end];
    while let Some(p) = nodes[*chain.last().unwrap_or(&0)].parent {
        chain.push(p);
    }
    chain.reverse();
    let first = nodes[chain[0]];
    let mut out = vec![PathPose {
        x_m: first.pose[0],
        y_m: first.pose[1],
        theta_rad: first.pose[2],
        direction: nodes
            .get(chain.get(1).copied().unwrap_or(0))
            .map_or(1.0, |n| n.direction),
        steer_rad: 0.0,
    }];
    for w in chain.windows(2) {
        let (a, b) = (nodes[w[0]], nodes[w[1]]);
        for j in 1..=n_sub {
            let q = drive(
                a.pose,
                b.direction * step_m * j as f64 / n_sub as f64,
                b.steer_rad,
                vehicle.wheelbase_m,
            );
            out.push(PathPose {
                x_m: q[0],
                y_m: q[1],
                theta_rad: q[2],
                direction: b.direction,
                steer_rad: b.steer_rad,
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::scenario::Obstacle;

    fn bounds() -> Bounds {
        Bounds::square(25.0)
    }

    /// `search` inside [`bounds`] without a deadline.
    fn search_in(
        v: &VehicleParams,
        field: &ObstacleField,
        start: [f64; 3],
        goal: [f64; 3],
        cfg: &HybridAstarConfig,
    ) -> Result<HybridPath, HybridAstarError> {
        search(v, field, &bounds(), start, goal, cfg, None)
    }

    fn check_path(
        v: &VehicleParams,
        field: &ObstacleField,
        p: &HybridPath,
        start: [f64; 3],
        goal: [f64; 3],
    ) {
        let first = p.poses[0];
        assert!((first.x_m - start[0]).abs() < 1e-9 && (first.y_m - start[1]).abs() < 1e-9);
        let last = p.poses.last().unwrap();
        assert!((last.x_m - goal[0]).abs() < 1e-6 && (last.y_m - goal[1]).abs() < 1e-6);
        for q in &p.poses {
            assert!(disks_free(
                v,
                field,
                &bounds(),
                [q.x_m, q.y_m, q.theta_rad],
                -1e-6
            ));
        }
        for w in p.poses.windows(2) {
            assert!((w[1].x_m - w[0].x_m).hypot(w[1].y_m - w[0].y_m) <= 0.26);
        }
    }

    #[test]
    fn finds_a_way_around_a_wall() {
        let v = VehicleParams::default();
        let wall = Obstacle {
            vertices: vec![[-1.0, -15.0], [1.0, -15.0], [1.0, 5.0], [-1.0, 5.0]],
        };
        let field = ObstacleField::new(&[wall]).unwrap();
        let (s, g) = ([-10.0, 0.0, 0.0], [10.0, 0.0, 0.0]);
        let p = search_in(&v, &field, s, g, &HybridAstarConfig::default()).unwrap();
        check_path(&v, &field, &p, s, g);
        // It must go around the top end of the wall (y > 5 + R).
        assert!(p.poses.iter().any(|q| q.y_m > 6.0));
    }

    #[test]
    fn lateral_shift_needs_reversing_and_arrives_exactly() {
        let v = VehicleParams::default();
        let field = ObstacleField::new(&[]).unwrap();
        let (s, g) = ([0.0, 0.0, 0.0], [0.0, 2.5, 0.0]);
        let p = search_in(&v, &field, s, g, &HybridAstarConfig::default()).unwrap();
        check_path(&v, &field, &p, s, g);
        assert!(p.poses.iter().any(|q| q.direction < 0.0));
    }

    #[test]
    fn blocked_and_enclosed_goals_fail_with_typed_errors() {
        let v = VehicleParams::default();
        let block = Obstacle {
            vertices: vec![[5.0, -3.0], [9.0, -3.0], [9.0, 3.0], [5.0, 3.0]],
        };
        let field = ObstacleField::new(&[block]).unwrap();
        let cfg = HybridAstarConfig::default();
        let e = search_in(&v, &field, [-10.0, 0.0, 0.0], [7.0, 0.0, 0.0], &cfg).unwrap_err();
        assert!(matches!(e, HybridAstarError::GoalBlocked { .. }));
        let e = search_in(&v, &field, [6.0, 0.0, 0.0], [-10.0, 0.0, 0.0], &cfg).unwrap_err();
        assert!(matches!(e, HybridAstarError::StartBlocked { .. }));
        // A goal enclosed by a ring of four walls.
        let ring = [
            [[10.0, 10.0], [20.0, 10.0], [20.0, 11.0], [10.0, 11.0]],
            [[10.0, 19.0], [20.0, 19.0], [20.0, 20.0], [10.0, 20.0]],
            [[10.0, 10.0], [11.0, 10.0], [11.0, 20.0], [10.0, 20.0]],
            [[19.0, 10.0], [20.0, 10.0], [20.0, 20.0], [19.0, 20.0]],
        ];
        let obs: Vec<Obstacle> = ring
            .iter()
            .map(|r| Obstacle {
                vertices: r.to_vec(),
            })
            .collect();
        let field = ObstacleField::new(&obs).unwrap();
        let cfg = HybridAstarConfig {
            max_expansions: 3000,
            ..cfg
        };
        let e = search_in(&v, &field, [-10.0, 0.0, 0.0], [13.5, 15.0, 0.0], &cfg).unwrap_err();
        assert!(matches!(e, HybridAstarError::NoPath { .. }), "{e:?}");
        let huge = Bounds {
            x_min: -1e5,
            x_max: 1e5,
            y_min: -1e5,
            y_max: 1e5,
        };
        assert!(matches!(
            search(
                &v,
                &field,
                &huge,
                [-10.0, 0.0, 0.0],
                [0.0, 0.0, 0.0],
                &cfg,
                None
            ),
            Err(HybridAstarError::InvalidConfig { .. })
        ));
        let bad = HybridAstarConfig { step_m: 0.0, ..cfg };
        assert!(matches!(
            search_in(&v, &field, [-10.0, 0.0, 0.0], [0.0, 0.0, 0.0], &bad),
            Err(HybridAstarError::InvalidConfig { .. })
        ));
    }
}
