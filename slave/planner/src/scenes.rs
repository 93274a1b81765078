//! Seeded random scenes like the paper's (robustness test and bench): a square map, a number of
//! convex obstacle polygons (convex hulls of random points in a disk, areas comparable to the
//! paper's 15-50 m^2, not overlapping), and a start and goal pose in free space (double-circle
//! model, with a margin) at least `min_start_goal_m` apart. Same seed, same scene
//! (`rand_chacha::ChaCha8Rng`).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use shared::scenario::{Bounds, Obstacle, Pose};
use shared::vehicle::VehicleParams;

use super::geometry::{disks_free, ObstacleField};

/// Parameters of the generator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneSpec {
    /// Side of the square map centred on the origin, m.
    pub size_m: f64,
    /// Number of obstacles.
    pub n_obstacles: usize,
    /// Smallest obstacle disk radius, m.
    pub min_radius_m: f64,
    /// Largest obstacle disk radius, m.
    pub max_radius_m: f64,
    /// Smallest gap between the disks of two obstacles, m.
    pub min_gap_m: f64,
    /// Smallest start-goal distance, m.
    pub min_start_goal_m: f64,
    /// Clearance of start and goal beyond the disk radius, m.
    pub pose_margin_m: f64,
}

impl Default for SceneSpec {
    fn default() -> Self {
        Self {
            size_m: 50.0,
            n_obstacles: 5,
            min_radius_m: 2.5,
            max_radius_m: 4.5,
            min_gap_m: 1.0,
            min_start_goal_m: 20.0,
            pose_margin_m: 0.3,
        }
    }
}

/// One generated scene.
#[derive(Debug, Clone, PartialEq)]
pub struct RandomScene {
    /// The seed it was made from.
    pub seed: u64,
    /// Map bounds.
    pub bounds: Bounds,
    /// Convex counter-clockwise obstacles.
    pub obstacles: Vec<Obstacle>,
    /// Start pose (free).
    pub start: Pose,
    /// Goal pose (free).
    pub goal: Pose,
}

/// Why no scene was generated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneError {
    /// The parameters are unusable.
    #[error("scene spec: {what}")]
    InvalidSpec {
        /// What is wrong.
        what: &'static str,
    },
    /// The random placement did not succeed within its draw budget.
    #[error("seed {seed}: could not place {what} after {draws} draws")]
    PlacementFailed {
        /// Seed.
        seed: u64,
        /// "obstacles" or "start/goal".
        what: &'static str,
        /// Draws made.
        draws: usize,
    },
}

/// Counter-clockwise convex hull (Andrew's monotone chain), without collinear points.
fn convex_hull(mut p: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut h: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for &q in &p {
        while h.len() >= 2 && cross(h[h.len() - 2], h[h.len() - 1], q) <= 0.0 {
            h.pop();
        }
        h.push(q);
    }
    let lower = h.len() + 1;
    for &q in p.iter().rev().skip(1) {
        while h.len() >= lower && cross(h[h.len() - 2], h[h.len() - 1], q) <= 0.0 {
            h.pop();
        }
        h.push(q);
    }
    h.pop();
    h
}

/// Generates the scene of `seed`.
pub fn random_scene(
    seed: u64,
    spec: &SceneSpec,
    vehicle: &VehicleParams,
) -> Result<RandomScene, SceneError> {
    if !(spec.size_m > 10.0
        && spec.min_radius_m > 0.0
        && spec.max_radius_m >= spec.min_radius_m
        && spec.min_gap_m >= 0.0
        && spec.min_start_goal_m >= 0.0
        && spec.pose_margin_m >= 0.0)
    {
        return Err(SceneError::InvalidSpec {
            what: "size_m > 10, 0 < min_radius_m <= max_radius_m, gaps and margins >= 0",
        });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let h = spec.size_m / 2.0;
    let bounds = Bounds {
        x_min: -h,
        x_max: h,
        y_min: -h,
        y_max: h,
    };
    let mut disks: Vec<([f64; 2], f64)> = Vec::new();
    let mut obstacles = Vec::new();
    const DRAWS: usize = 10_000;
    let mut draws = 0;
    while obstacles.len() < spec.n_obstacles {
        draws += 1;
        if draws > DRAWS {
            return Err(SceneError::PlacementFailed {
                seed,
                what: "obstacles",
                draws,
            });
        }
        let r = rng.random_range(spec.min_radius_m..=spec.max_radius_m);
        let c = [
            rng.random_range(-h + r..h - r),
            rng.random_range(-h + r..h - r),
        ];
        if disks
            .iter()
            .any(|(d, rd)| (d[0] - c[0]).hypot(d[1] - c[1]) < r + rd + spec.min_gap_m)
        {
            continue;
        }
        let pts: Vec<[f64; 2]> = (0..8)
            .map(|_| {
                let a = rng.random_range(0.0..2.0 * std::f64::consts::PI);
                let rr = r * rng.random_range(0.6f64..1.0).sqrt();
                [c[0] + rr * a.cos(), c[1] + rr * a.sin()]
            })
            .collect();
        let hull = convex_hull(pts);
        if hull.len() < 3 {
            continue;
        }
        disks.push((c, r));
        obstacles.push(Obstacle { vertices: hull });
    }
    let field = ObstacleField::new(&obstacles).map_err(|_| SceneError::PlacementFailed {
        seed,
        what: "obstacles",
        draws,
    })?;
    let pose = |rng: &mut ChaCha8Rng| -> Option<Pose> {
        for _ in 0..DRAWS {
            let p = Pose {
                x: rng.random_range(-h..h),
                y: rng.random_range(-h..h),
                theta: rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
            };
            if disks_free(
                vehicle,
                &field,
                &bounds,
                [p.x, p.y, p.theta],
                spec.pose_margin_m,
            ) {
                return Some(p);
            }
        }
        None
    };
    for _ in 0..1000 {
        let (Some(start), Some(goal)) = (pose(&mut rng), pose(&mut rng)) else {
            break;
        };
        if (start.x - goal.x).hypot(start.y - goal.y) >= spec.min_start_goal_m {
            return Ok(RandomScene {
                seed,
                bounds,
                obstacles,
                start,
                goal,
            });
        }
    }
    Err(SceneError::PlacementFailed {
        seed,
        what: "start/goal",
        draws: DRAWS,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scenes_are_deterministic_convex_and_free() {
        let v = VehicleParams::default();
        let spec = SceneSpec::default();
        for seed in 0..20 {
            let a = random_scene(seed, &spec, &v).unwrap();
            assert_eq!(a, random_scene(seed, &spec, &v).unwrap());
            assert_eq!(a.obstacles.len(), 5);
            for o in &a.obstacles {
                let area = o.area_m2();
                assert!(area > 5.0 && area < 70.0, "area {area}");
                let n = o.vertices.len();
                for i in 0..n {
                    let (p, q, r) = (
                        o.vertices[i],
                        o.vertices[(i + 1) % n],
                        o.vertices[(i + 2) % n],
                    );
                    assert!((q[0] - p[0]) * (r[1] - q[1]) - (q[1] - p[1]) * (r[0] - q[0]) > 0.0);
                }
            }
            let f = ObstacleField::new(&a.obstacles).unwrap();
            for p in [a.start, a.goal] {
                assert!(disks_free(
                    &v,
                    &f,
                    &a.bounds,
                    [p.x, p.y, p.theta],
                    spec.pose_margin_m
                ));
            }
            assert!((a.start.x - a.goal.x).hypot(a.start.y - a.goal.y) >= 20.0);
        }
        assert_ne!(
            random_scene(1, &spec, &v).unwrap(),
            random_scene(2, &spec, &v).unwrap()
        );
    }

    #[test]
    fn impossible_specs_fail_with_typed_errors() {
        let v = VehicleParams::default();
        let crowded = SceneSpec {
            n_obstacles: 200,
            ..Default::default()
        };
        assert!(matches!(
            random_scene(0, &crowded, &v),
            Err(SceneError::PlacementFailed {
                what: "obstacles",
                ..
            })
        ));
        let far = SceneSpec {
            min_start_goal_m: 100.0,
            ..Default::default()
        };
        assert!(matches!(
            random_scene(0, &far, &v),
            Err(SceneError::PlacementFailed {
                what: "start/goal",
                ..
            })
        ));
        let bad = SceneSpec {
            min_radius_m: -1.0,
            ..Default::default()
        };
        assert!(matches!(
            random_scene(0, &bad, &v),
            Err(SceneError::InvalidSpec { .. })
        ));
    }
}
