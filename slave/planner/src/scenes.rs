//! Seeded random scenes like the paper's (robustness test and bench): a square map, a number of
//! convex obstacle polygons (convex hulls of random points in a disk, areas comparable to the
//! paper's 15-50 m^2, not overlapping), and a start and goal pose in free space (double-circle
//! model, with a margin) at least `min_start_goal_m` apart. Same seed, same scene
//! (`rand_chacha::ChaCha8Rng`).
//!
//! The planning set ([`planning_set`], [`PLANNING_SET_SPEC`]) is the fixed seeded set the
//! planner's quality is measured on (`slave plan-set`), with its stored exhaustive-mode results
//! ([`ReferenceRow`], `slave/planner/tests/data/random_set_exhaustive.csv`).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use shared::scenario::{Bounds, Obstacle, Pose};
use shared::state::FullState;
use shared::vehicle::VehicleParams;

use super::geometry::{disks_free, ObstacleField};
use super::plan::{PlanOptions, PlanRequest};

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

/// The planning set's generator: the paper's 50 m x 50 m map, five convex obstacles of about
/// 10-50 m^2 (hulls of points in disks of radius 2.5-4.5 m, 1 m apart), start and goal at
/// least 15 m apart with 0.3 m of clearance beyond the disk radius.
pub const PLANNING_SET_SPEC: SceneSpec = SceneSpec {
    size_m: 50.0,
    n_obstacles: 5,
    min_radius_m: 2.5,
    max_radius_m: 4.5,
    min_gap_m: 1.0,
    min_start_goal_m: 15.0,
    pose_margin_m: 0.3,
};

/// The first `n` scenes of the planning set: [`PLANNING_SET_SPEC`] from seed 0 on, skipping the
/// seeds whose placement fails (deterministic).
pub fn planning_set(n: usize, vehicle: &VehicleParams) -> Vec<RandomScene> {
    let mut out = Vec::with_capacity(n);
    let mut seed = 0u64;
    // Placement fails for few seeds; the bound only keeps a bad spec from looping.
    while out.len() < n && seed < 100 * n as u64 + 100 {
        if let Ok(s) = random_scene(seed, &PLANNING_SET_SPEC, vehicle) {
            out.push(s);
        }
        seed += 1;
    }
    out
}

/// One stored result of the planning set (a line `seed,t_f_s,reversals` of the reference
/// file).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceRow {
    /// The scene's seed.
    pub seed: u64,
    /// Verified t_f of the reference plan, s.
    pub t_f_s: f64,
    /// Changes of driving direction in the reference plan.
    pub reversals: usize,
}

/// Why a reference file could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("reference line {line}: {what}")]
pub struct ReferenceError {
    /// 1-based line.
    pub line: usize,
    /// What is wrong.
    pub what: String,
}

/// Header line of a reference file.
pub const REFERENCE_HEADER: &str = "seed,t_f_s,reversals";

/// Parses a reference file (header [`REFERENCE_HEADER`], `#` comments, one row per scene).
pub fn parse_reference(text: &str) -> Result<Vec<ReferenceRow>, ReferenceError> {
    let mut rows = Vec::new();
    for (i, l) in text.lines().enumerate() {
        let l = l.trim();
        if l.is_empty() || l.starts_with('#') || l == REFERENCE_HEADER {
            continue;
        }
        let err = |what: String| ReferenceError { line: i + 1, what };
        let f: Vec<&str> = l.split(',').collect();
        if f.len() != 3 {
            return Err(err(format!("expected 3 fields, got {}", f.len())));
        }
        let seed = f[0].parse().map_err(|e| err(format!("seed: {e}")))?;
        let t_f_s: f64 = f[1].parse().map_err(|e| err(format!("t_f_s: {e}")))?;
        if !(t_f_s.is_finite() && t_f_s > 0.0) {
            return Err(err(format!("t_f_s must be finite and > 0, got {t_f_s}")));
        }
        let reversals = f[2].parse().map_err(|e| err(format!("reversals: {e}")))?;
        rows.push(ReferenceRow {
            seed,
            t_f_s,
            reversals,
        });
    }
    Ok(rows)
}

/// Changes of driving direction along a trajectory (sign changes of the speed, ignoring
/// |v| < 1e-3 m/s).
pub fn reversals(traj: &vehicle_model::trajectory::Trajectory) -> usize {
    let mut last = 0.0f64;
    let mut n = 0;
    for s in &traj.samples {
        let v = s.state.v_mps;
        if v.abs() < 1e-3 {
            continue;
        }
        if last != 0.0 && v.signum() != last {
            n += 1;
        }
        last = v.signum();
    }
    n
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

impl RandomScene {
    /// The plan request from this scene's start to its goal, both at rest, with `options`.
    pub fn request<'a>(
        &'a self,
        vehicle: &'a VehicleParams,
        options: PlanOptions,
    ) -> PlanRequest<'a> {
        PlanRequest {
            vehicle,
            bounds: self.bounds,
            obstacles: &self.obstacles,
            start: FullState::at_rest(self.start.x, self.start.y, self.start.theta),
            goal: FullState::at_rest(self.goal.x, self.goal.y, self.goal.theta),
            via: &[],
            options,
        }
    }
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
    fn the_planning_set_is_fixed_and_the_reference_format_round_trips() {
        let v = VehicleParams::default();
        let a = planning_set(6, &v);
        assert_eq!(a.len(), 6);
        assert_eq!(a, planning_set(6, &v));
        assert!(a.windows(2).all(|w| w[0].seed < w[1].seed));
        for s in &a {
            assert!((s.start.x - s.goal.x).hypot(s.start.y - s.goal.y) >= 15.0);
        }
        let text = format!("# comment\n{REFERENCE_HEADER}\n3,12.5,1\n\n7,9.25,0\n");
        let rows = parse_reference(&text).unwrap();
        assert_eq!(
            rows,
            vec![
                ReferenceRow {
                    seed: 3,
                    t_f_s: 12.5,
                    reversals: 1
                },
                ReferenceRow {
                    seed: 7,
                    t_f_s: 9.25,
                    reversals: 0
                }
            ]
        );
        let e = parse_reference("1,x,0\n").unwrap_err();
        assert_eq!(e.line, 1);
        assert!(parse_reference("1,-2.0,0\n").is_err());
        assert!(parse_reference("1,2.0\n").is_err());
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
