//! Scenario files in the `scenarios/paper.toml` format: vehicle, map bounds, HIR settings, the
//! results the paper reports, and navigation cases (start, goal, optional middle goals, obstacles).
//!
//! Loading validates everything a planner relies on: polygons are closed, convex and
//! counter-clockwise after normalisation, coordinates finite, headings wrapped to (-pi, pi].
//! Every error names the file and, where the TOML parser knows it, the line and the field.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::angle::wrap_to_pi;
use crate::vehicle::VehicleParams;

/// A planar pose of the rear-axle centre.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pose {
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// Heading, rad (wrapped to (-pi, pi] on load).
    pub theta: f64,
}

/// Axis-aligned map bounds, m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bounds {
    /// Lower x bound, m.
    pub x_min: f64,
    /// Upper x bound, m.
    pub x_max: f64,
    /// Lower y bound, m.
    pub y_min: f64,
    /// Upper y bound, m.
    pub y_max: f64,
}

impl Bounds {
    /// The square `[-half_m, half_m]^2` around the origin (the paper's maps are 50 m x 50 m).
    pub fn square(half_m: f64) -> Self {
        Self {
            x_min: -half_m,
            x_max: half_m,
            y_min: -half_m,
            y_max: half_m,
        }
    }

    /// True when the point lies inside the bounds (inclusive).
    pub fn contains(&self, x_m: f64, y_m: f64) -> bool {
        x_m >= self.x_min && x_m <= self.x_max && y_m >= self.y_min && y_m <= self.y_max
    }
}

/// HIR settings of a scenario file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HirSettings {
    /// Force sampling rate, Hz.
    pub sample_rate_hz: f64,
    /// Half angle of the steering fan, degrees.
    pub steering_fan_half_angle_deg: f64,
    /// State count the paper's BIC chose.
    pub states_chosen_by_bic: usize,
}

/// One row of the paper's Table 3.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Table3Row {
    /// Sampling points on the original trajectory.
    pub n_original: usize,
    /// Sampling points on the intended trajectory.
    pub n_intention: usize,
    /// Reported cost (total integrated trajectory time), s.
    pub cost_s: f64,
}

/// Results the paper reports, for side-by-side comparison.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Reported {
    /// Platform the paper ran on.
    #[serde(default)]
    pub platform: String,
    /// Time to generate the connecting trajectory in case 2, s.
    #[serde(default)]
    pub connecting_trajectory_generation_s: f64,
    /// Table 3 of the paper.
    #[serde(default)]
    pub table3: Vec<Table3Row>,
}

/// A convex obstacle polygon, counter-clockwise, stored without the repeated closing vertex.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Obstacle {
    /// Vertices (x, y), m, counter-clockwise, not closed.
    pub vertices: Vec<[f64; 2]>,
}

impl Obstacle {
    /// Shoelace area, m^2 (positive for counter-clockwise).
    pub fn area_m2(&self) -> f64 {
        signed_area(&self.vertices)
    }
}

/// One navigation case.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Case {
    /// Case id (1, 2, 3 in the paper).
    pub id: u32,
    /// Free text.
    pub description: String,
    /// Start pose.
    pub start: Pose,
    /// Final goal pose.
    pub goal: Pose,
    /// Time of the event of the case (obstacle discovery, middle goals added), s.
    pub t0_s: Option<f64>,
    /// Middle goals (case 3), in order.
    pub middle_goals: Vec<Pose>,
    /// Obstacles.
    pub obstacles: Vec<Obstacle>,
    /// The published poses repaired out of the obstacles, when some overlap (`[case.repaired]`).
    pub repaired: Option<RepairedPoses>,
}

/// A case's start, goal and middle goals with every pose that overlaps an obstacle replaced by
/// a collision-free one (the smallest translation out of the obstacles for the double-circle
/// footprint, as an independent reference solver repaired them); the other poses equal the
/// published ones.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RepairedPoses {
    /// Start pose.
    pub start: Pose,
    /// Final goal pose.
    pub goal: Pose,
    /// Middle goals, as many as the case has.
    #[serde(default)]
    pub middle_goals: Vec<Pose>,
    /// How the poses were repaired (free text).
    #[serde(default)]
    pub note: String,
}

impl Case {
    /// The case with its repaired poses (`None` when the file gives none).
    pub fn repaired_case(&self) -> Option<Case> {
        let r = self.repaired.as_ref()?;
        Some(Case {
            start: r.start,
            goal: r.goal,
            middle_goals: r.middle_goals.clone(),
            repaired: None,
            ..self.clone()
        })
    }
}

/// A whole scenario file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Scenario {
    /// Where it was loaded from.
    pub path: PathBuf,
    /// The vehicle.
    pub vehicle: VehicleParams,
    /// Map bounds.
    pub bounds: Bounds,
    /// HIR settings.
    pub hir: Option<HirSettings>,
    /// Reported results.
    pub reported: Reported,
    /// Cases.
    pub cases: Vec<Case>,
}

/// Why a scenario file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read scenario file {path}: {source}")]
    Read {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// The TOML is malformed or a field has the wrong type.
    #[error("{path}:{line}: {message}")]
    Parse {
        /// File.
        path: PathBuf,
        /// 1-based line (0 when unknown).
        line: usize,
        /// Parser message, naming the field.
        message: String,
    },
    /// A value is out of range or inconsistent.
    #[error("{path}: {field}: {message}")]
    Invalid {
        /// File.
        path: PathBuf,
        /// Dotted path of the offending field, e.g. `case[2].obstacles[3]`.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// The requested case id does not exist.
    #[error("{path}: no case with id {id} (available: {available:?})")]
    UnknownCase {
        /// File.
        path: PathBuf,
        /// Requested id.
        id: u32,
        /// Ids present.
        available: Vec<u32>,
    },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObstacle {
    x: Vec<f64>,
    y: Vec<f64>,
    #[serde(default)]
    area_m2: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCase {
    id: u32,
    #[serde(default)]
    description: String,
    start: Pose,
    goal: Pose,
    #[serde(default)]
    t0_s: Option<f64>,
    #[serde(default)]
    middle_goals: Vec<Pose>,
    #[serde(default)]
    obstacles: Vec<RawObstacle>,
    #[serde(default)]
    repaired: Option<RepairedPoses>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    #[serde(default)]
    vehicle: Option<VehicleParams>,
    bounds: Bounds,
    #[serde(default)]
    hir: Option<HirSettings>,
    #[serde(default)]
    reported: Option<Reported>,
    #[serde(rename = "case", default)]
    cases: Vec<RawCase>,
}

fn signed_area(v: &[[f64; 2]]) -> f64 {
    let n = v.len();
    let mut s = 0.0;
    for i in 0..n {
        let a = v[i];
        let b = v[(i + 1) % n];
        s += a[0] * b[1] - b[0] * a[1];
    }
    0.5 * s
}

/// 1-based line of a byte offset in `text`.
pub fn line_of_offset(text: &str, offset: usize) -> usize {
    text.as_bytes()[..offset.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

impl Scenario {
    /// Loads and validates a scenario file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref().to_path_buf();
        let text = std::fs::read_to_string(&path).map_err(|source| ScenarioError::Read {
            path: path.clone(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// The built-in copy of the paper's scenarios ([`PAPER_SCENARIO_TOML`]).
    pub fn paper() -> Result<Self, ScenarioError> {
        Self::parse(PAPER_SCENARIO_TOML, PathBuf::from(PAPER_SCENARIO_NAME))
    }

    /// The scenario file at `path`, or the built-in paper scenarios when `path` is `None`.
    pub fn load_or_paper(path: Option<&Path>) -> Result<Self, ScenarioError> {
        match path {
            Some(p) => Self::load(p),
            None => Self::paper(),
        }
    }

    /// Parses and validates scenario TOML; `path` is used in error messages only.
    pub fn parse(text: &str, path: PathBuf) -> Result<Self, ScenarioError> {
        let raw: RawScenario = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            path: path.clone(),
            line: e.span().map(|s| line_of_offset(text, s.start)).unwrap_or(0),
            message: e.message().trim().to_string(),
        })?;
        let invalid = |field: String, message: String| ScenarioError::Invalid {
            path: path.clone(),
            field,
            message,
        };
        let vehicle = raw.vehicle.unwrap_or_default();
        vehicle
            .validate()
            .map_err(|m| invalid("vehicle".into(), m))?;
        let b = raw.bounds;
        if ![b.x_min, b.x_max, b.y_min, b.y_max]
            .iter()
            .all(|v| v.is_finite())
            || b.x_min >= b.x_max
            || b.y_min >= b.y_max
        {
            return Err(invalid(
                "bounds".into(),
                format!("bounds must be finite with min < max, got {b:?}"),
            ));
        }
        let mut cases = Vec::with_capacity(raw.cases.len());
        for (ci, rc) in raw.cases.into_iter().enumerate() {
            let cname = format!("case[{ci}] (id {})", rc.id);
            if cases.iter().any(|c: &Case| c.id == rc.id) {
                return Err(invalid(cname, "duplicate case id".into()));
            }
            let check_pose = |p: Pose, what: &str| -> Result<Pose, ScenarioError> {
                if !(p.x.is_finite() && p.y.is_finite() && p.theta.is_finite()) {
                    return Err(invalid(
                        format!("{cname}.{what}"),
                        "non-finite value".into(),
                    ));
                }
                if !b.contains(p.x, p.y) {
                    return Err(invalid(
                        format!("{cname}.{what}"),
                        format!("({}, {}) lies outside the map bounds", p.x, p.y),
                    ));
                }
                Ok(Pose {
                    theta: wrap_to_pi(p.theta),
                    ..p
                })
            };
            let start = check_pose(rc.start, "start")?;
            let goal = check_pose(rc.goal, "goal")?;
            let mut middle_goals = Vec::new();
            for (mi, m) in rc.middle_goals.iter().enumerate() {
                middle_goals.push(check_pose(*m, &format!("middle_goals[{mi}]"))?);
            }
            if let Some(t0) = rc.t0_s {
                if !t0.is_finite() || t0 < 0.0 {
                    return Err(invalid(
                        format!("{cname}.t0_s"),
                        format!("must be >= 0, got {t0}"),
                    ));
                }
            }
            let repaired = match rc.repaired {
                None => None,
                Some(r) => {
                    if r.middle_goals.len() != middle_goals.len() {
                        return Err(invalid(
                            format!("{cname}.repaired.middle_goals"),
                            format!(
                                "{} poses, but the case has {} middle goals",
                                r.middle_goals.len(),
                                middle_goals.len()
                            ),
                        ));
                    }
                    let mut mg = Vec::with_capacity(r.middle_goals.len());
                    for (mi, m) in r.middle_goals.iter().enumerate() {
                        mg.push(check_pose(*m, &format!("repaired.middle_goals[{mi}]"))?);
                    }
                    Some(RepairedPoses {
                        start: check_pose(r.start, "repaired.start")?,
                        goal: check_pose(r.goal, "repaired.goal")?,
                        middle_goals: mg,
                        note: r.note,
                    })
                }
            };
            let mut obstacles = Vec::new();
            for (oi, ro) in rc.obstacles.iter().enumerate() {
                let oname = format!("{cname}.obstacles[{oi}]");
                obstacles.push(Self::obstacle_from_raw(ro).map_err(|m| invalid(oname, m))?);
            }
            cases.push(Case {
                id: rc.id,
                description: rc.description,
                start,
                goal,
                t0_s: rc.t0_s,
                middle_goals,
                obstacles,
                repaired,
            });
        }
        Ok(Self {
            path,
            vehicle,
            bounds: b,
            hir: raw.hir,
            reported: raw.reported.unwrap_or_default(),
            cases,
        })
    }

    fn obstacle_from_raw(ro: &RawObstacle) -> Result<Obstacle, String> {
        if ro.x.len() != ro.y.len() {
            return Err(format!(
                "x has {} vertices but y has {}",
                ro.x.len(),
                ro.y.len()
            ));
        }
        let mut v: Vec<[f64; 2]> = ro.x.iter().zip(&ro.y).map(|(&x, &y)| [x, y]).collect();
        if v.iter().any(|p| !(p[0].is_finite() && p[1].is_finite())) {
            return Err("non-finite vertex".into());
        }
        if v.len() >= 2 && v.first() == v.last() {
            v.pop();
        }
        if v.len() < 3 {
            return Err(format!(
                "a polygon needs at least 3 distinct vertices, got {}",
                v.len()
            ));
        }
        let area = signed_area(&v);
        if area.abs() < 1e-9 {
            return Err("polygon has zero area".into());
        }
        if area < 0.0 {
            v.reverse();
        }
        // Convexity: every turn must be to the left (counter-clockwise).
        let n = v.len();
        for i in 0..n {
            let a = v[i];
            let b = v[(i + 1) % n];
            let c = v[(i + 2) % n];
            let cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0]);
            if cross < -1e-9 {
                return Err(format!("polygon is not convex at vertex {}", (i + 1) % n));
            }
        }
        let obstacle = Obstacle { vertices: v };
        if let Some(expected) = ro.area_m2 {
            let got = obstacle.area_m2();
            if (got - expected).abs() > 0.01 * expected.abs().max(1.0) {
                return Err(format!(
                    "shoelace area {got:.4} m^2 does not match area_m2 = {expected}"
                ));
            }
        }
        Ok(obstacle)
    }

    /// The case with the given id.
    pub fn case(&self, id: u32) -> Result<&Case, ScenarioError> {
        self.cases
            .iter()
            .find(|c| c.id == id)
            .ok_or_else(|| ScenarioError::UnknownCase {
                path: self.path.clone(),
                id,
                available: self.cases.iter().map(|c| c.id).collect(),
            })
    }
}

/// The paper's scenarios, `scenarios/paper.toml` of the workspace, embedded at build time: the
/// default of every binary that takes a `--scenario`, so no binary depends on where it was built.
pub const PAPER_SCENARIO_TOML: &str = include_str!("../../scenarios/paper.toml");

/// The name [`Scenario::paper`] gives the built-in copy in error messages and `Scenario::path`.
pub const PAPER_SCENARIO_NAME: &str = "scenarios/paper.toml (built in)";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loads_the_paper_scenarios() {
        let s = Scenario::paper().unwrap();
        let file = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/paper.toml");
        assert_eq!(
            Scenario::load(file).unwrap().cases,
            s.cases,
            "built-in copy = the file"
        );
        assert_eq!(s.cases.len(), 3);
        let c1 = s.case(1).unwrap();
        assert_eq!(c1.obstacles.len(), 5);
        assert!(c1.obstacles.iter().all(|o| o.area_m2() > 0.0));
        // Headings are wrapped.
        assert!(c1.start.theta > -std::f64::consts::PI && c1.start.theta <= std::f64::consts::PI);
        assert_eq!(s.case(3).unwrap().middle_goals.len(), 2);
        assert_eq!(s.reported.table3.len(), 8);
        assert!(matches!(s.case(9), Err(ScenarioError::UnknownCase { .. })));
        // Repaired variants beside the published poses: case 2's start, case 3's goal and
        // middle goal 2 moved; the rest as published.
        assert!(s.case(1).unwrap().repaired_case().is_none());
        let c2 = s.case(2).unwrap();
        let r2 = c2.repaired_case().unwrap();
        assert!((r2.start.x - c2.start.x).hypot(r2.start.y - c2.start.y) > 0.4);
        assert_eq!((r2.goal, r2.obstacles.len()), (c2.goal, 5));
        let c3 = s.case(3).unwrap();
        let r3 = c3.repaired_case().unwrap();
        assert_eq!(r3.start, c3.start);
        assert!((r3.goal.x - c3.goal.x).hypot(r3.goal.y - c3.goal.y) > 1.2);
        assert_eq!(r3.middle_goals[0], c3.middle_goals[0]);
        assert_ne!(r3.middle_goals[1], c3.middle_goals[1]);
        assert!(r3.repaired.is_none() && r3.goal.theta <= std::f64::consts::PI);
    }

    #[test]
    fn repaired_poses_are_validated() {
        let case = |repaired: &str| {
            format!(
                "[bounds]\nx_min = -5.0\nx_max = 5.0\ny_min = -5.0\ny_max = 5.0\n\
                 [[case]]\nid = 1\nstart = {{ x = 0.0, y = 0.0, theta = 0.0 }}\n\
                 goal = {{ x = 1.0, y = 0.0, theta = 0.0 }}\n\
                 middle_goals = [{{ x = 0.5, y = 0.0, theta = 0.0 }}]\n{repaired}"
            )
        };
        let ok = "[case.repaired]\nstart = { x = 0.1, y = 0.0, theta = 7.0 }\n\
                  goal = { x = 1.0, y = 0.0, theta = 0.0 }\n\
                  middle_goals = [{ x = 0.5, y = 0.1, theta = 0.0 }]\n";
        let s = Scenario::parse(&case(ok), "ok.toml".into()).unwrap();
        let r = s.case(1).unwrap().repaired.clone().unwrap();
        assert!((r.start.theta - (7.0 - 2.0 * std::f64::consts::PI)).abs() < 1e-12);
        let missing = "[case.repaired]\nstart = { x = 0.1, y = 0.0, theta = 0.0 }\n\
                       goal = { x = 1.0, y = 0.0, theta = 0.0 }\n";
        let e = Scenario::parse(&case(missing), "m.toml".into()).unwrap_err();
        assert!(e.to_string().contains("repaired.middle_goals"), "{e}");
        let outside = "[case.repaired]\nstart = { x = 9.0, y = 0.0, theta = 0.0 }\n\
                       goal = { x = 1.0, y = 0.0, theta = 0.0 }\n\
                       middle_goals = [{ x = 0.5, y = 0.1, theta = 0.0 }]\n";
        let e = Scenario::parse(&case(outside), "o.toml".into()).unwrap_err();
        assert!(e.to_string().contains("repaired.start"), "{e}");
    }

    #[test]
    fn parse_error_names_file_line_and_field() {
        let text = "[bounds]\nx_min = -25.0\nx_max = \"wide\"\ny_min = -1.0\ny_max = 1.0\n";
        let e = Scenario::parse(text, "bad.toml".into()).unwrap_err();
        let msg = e.to_string();
        assert!(msg.starts_with("bad.toml:3:"), "{msg}");
        assert!(
            msg.contains("x_max") || msg.contains("invalid type"),
            "{msg}"
        );
    }

    #[test]
    fn rejects_non_convex_and_out_of_bounds() {
        let base = "[bounds]\nx_min = -5.0\nx_max = 5.0\ny_min = -5.0\ny_max = 5.0\n";
        let nonconvex = format!(
            "{base}[[case]]\nid = 1\nstart = {{ x = 0.0, y = 0.0, theta = 0.0 }}\ngoal = {{ x = 1.0, y = 0.0, theta = 0.0 }}\nobstacles = [ {{ x = [0.0, 2.0, 1.0, 2.0, 0.0], y = [0.0, 0.0, 0.5, 2.0, 2.0] }} ]\n"
        );
        let e = Scenario::parse(&nonconvex, "n.toml".into()).unwrap_err();
        assert!(e.to_string().contains("obstacles[0]"), "{e}");
        let outside = format!(
            "{base}[[case]]\nid = 1\nstart = {{ x = 9.0, y = 0.0, theta = 0.0 }}\ngoal = {{ x = 1.0, y = 0.0, theta = 0.0 }}\n"
        );
        let e = Scenario::parse(&outside, "o.toml".into()).unwrap_err();
        assert!(e.to_string().contains("start"), "{e}");
    }
}
