//! Exact obstacle geometry for the planner, on parry2d-f64: the obstacle polygons, the vehicle's
//! rectangular footprint and disks, distances, and the map bounds.
//!
//! Everything here is a pure query over an [`ObstacleField`] built once per planning request.
//! Clearances are Euclidean distances in metres between the vehicle shape and the nearest
//! obstacle polygon (0 when they touch or overlap); a negative value is never returned.

use parry2d_f64::math::{Pose as PPose, Vector};
use parry2d_f64::query::{self, PointQuery};
use parry2d_f64::shape::{ConvexPolygon, Cuboid};
use shared::scenario::{Bounds, Obstacle};
use shared::vehicle::VehicleParams;

use super::types::Aabb;

/// Why obstacle polygons could not be turned into collision shapes.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeometryError {
    /// An obstacle polygon is degenerate (fewer than 3 distinct, non-collinear vertices) or
    /// has a non-finite vertex.
    #[error("obstacle {index}: degenerate or non-finite polygon ({vertices} vertices)")]
    DegenerateObstacle {
        /// Index of the obstacle in the request.
        index: usize,
        /// Number of vertices it had.
        vertices: usize,
    },
}

/// One obstacle as a parry convex polygon plus its bounding box (for cheap rejection).
#[derive(Debug, Clone)]
struct Shape {
    polygon: ConvexPolygon,
    bbox: Aabb,
}

/// The obstacles of one planning request, ready for exact distance queries.
#[derive(Debug, Clone)]
pub struct ObstacleField {
    shapes: Vec<Shape>,
}

fn v2(x: f64, y: f64) -> Vector {
    Vector::new(x, y)
}

/// Euclidean distance between two axis-aligned boxes (0 when they overlap), m.
fn aabb_gap_m(a: &Aabb, b: &Aabb) -> f64 {
    let dx = (a.x_min - b.x_max).max(b.x_min - a.x_max).max(0.0);
    let dy = (a.y_min - b.y_max).max(b.y_min - a.y_max).max(0.0);
    (dx * dx + dy * dy).sqrt()
}

impl ObstacleField {
    /// Builds the collision shapes of `obstacles` (convex, counter-clockwise, not closed).
    pub fn new(obstacles: &[Obstacle]) -> Result<Self, GeometryError> {
        let mut shapes = Vec::with_capacity(obstacles.len());
        for (index, o) in obstacles.iter().enumerate() {
            let bad = GeometryError::DegenerateObstacle {
                index,
                vertices: o.vertices.len(),
            };
            if o.vertices.len() < 3 || o.vertices.iter().flatten().any(|c| !c.is_finite()) {
                return Err(bad);
            }
            let pts: Vec<Vector> = o.vertices.iter().map(|p| v2(p[0], p[1])).collect();
            // from_convex_hull accepts either orientation and drops collinear points.
            let polygon = ConvexPolygon::from_convex_hull(&pts).ok_or(bad.clone())?;
            if polygon.points().len() < 3 {
                return Err(bad);
            }
            let mut bbox = Aabb {
                x_min: f64::INFINITY,
                x_max: f64::NEG_INFINITY,
                y_min: f64::INFINITY,
                y_max: f64::NEG_INFINITY,
            };
            for p in polygon.points() {
                bbox.x_min = bbox.x_min.min(p.x);
                bbox.x_max = bbox.x_max.max(p.x);
                bbox.y_min = bbox.y_min.min(p.y);
                bbox.y_max = bbox.y_max.max(p.y);
            }
            shapes.push(Shape { polygon, bbox });
        }
        Ok(Self { shapes })
    }

    /// Number of obstacles.
    pub fn len(&self) -> usize {
        self.shapes.len()
    }

    /// True when there are no obstacles.
    pub fn is_empty(&self) -> bool {
        self.shapes.is_empty()
    }

    /// Distance from a point to the nearest obstacle (0 inside one), m; `f64::INFINITY` when
    /// there are no obstacles. Also returns the index of that obstacle.
    pub fn point_clearance_m(&self, x_m: f64, y_m: f64) -> (f64, Option<usize>) {
        let p = v2(x_m, y_m);
        let mut best = (f64::INFINITY, None);
        for (i, s) in self.shapes.iter().enumerate() {
            let d = s.polygon.distance_to_point(&PPose::IDENTITY, p, true);
            if d < best.0 {
                best = (d, Some(i));
            }
        }
        best
    }

    /// Like [`ObstacleField::point_clearance_m`] but skips obstacles whose bounding box is at
    /// least `ignore_beyond_m` away: exact below `ignore_beyond_m`, otherwise >= it.
    pub fn point_clearance_within_m(&self, x_m: f64, y_m: f64, ignore_beyond_m: f64) -> f64 {
        let p = v2(x_m, y_m);
        let pt = Aabb {
            x_min: x_m,
            x_max: x_m,
            y_min: y_m,
            y_max: y_m,
        };
        let mut best = f64::INFINITY;
        for s in &self.shapes {
            if aabb_gap_m(&pt, &s.bbox) >= ignore_beyond_m.min(best) {
                continue;
            }
            best = best.min(s.polygon.distance_to_point(&PPose::IDENTITY, p, true));
        }
        best
    }

    /// The point on obstacle `index`'s boundary nearest to (x, y), and whether (x, y) is inside.
    pub fn project_to_boundary(
        &self,
        index: usize,
        x_m: f64,
        y_m: f64,
    ) -> Option<([f64; 2], bool)> {
        let s = self.shapes.get(index)?;
        let inside = s.polygon.contains_point(&PPose::IDENTITY, v2(x_m, y_m));
        let proj = s
            .polygon
            .project_point(&PPose::IDENTITY, v2(x_m, y_m), false);
        Some(([proj.point.x, proj.point.y], inside))
    }

    /// Distance from an axis-aligned box to the nearest obstacle (0 on overlap), m. Obstacles
    /// whose bounding boxes are already farther than `ignore_beyond_m` are skipped, so the result
    /// is exact when below `ignore_beyond_m` and otherwise some value >= `ignore_beyond_m`.
    pub fn box_clearance_m(&self, b: &Aabb, ignore_beyond_m: f64) -> f64 {
        let hx = ((b.x_max - b.x_min) / 2.0).max(0.0);
        let hy = ((b.y_max - b.y_min) / 2.0).max(0.0);
        let cuboid = Cuboid::new(v2(hx, hy));
        let pose =
            PPose::from_translation(v2((b.x_min + b.x_max) / 2.0, (b.y_min + b.y_max) / 2.0));
        let mut best = f64::INFINITY;
        for s in &self.shapes {
            if aabb_gap_m(b, &s.bbox) >= ignore_beyond_m.min(best) {
                continue;
            }
            let d = query::distance(&pose, &cuboid, &PPose::IDENTITY, &s.polygon)
                .map(|d| d.distance)
                .unwrap_or(0.0);
            best = best.min(d);
        }
        best
    }

    /// Distance from the rectangular footprint at a rear-axle pose to the nearest obstacle
    /// (0 on overlap), m, and the index of that obstacle. `f64::INFINITY` without obstacles.
    pub fn footprint_clearance_m(
        &self,
        vehicle: &VehicleParams,
        x_m: f64,
        y_m: f64,
        theta_rad: f64,
    ) -> (f64, Option<usize>) {
        let (pose, cuboid) = footprint_shape(vehicle, x_m, y_m, theta_rad);
        let bbox = footprint_aabb(vehicle, x_m, y_m, theta_rad);
        let mut best = (f64::INFINITY, None);
        for (i, s) in self.shapes.iter().enumerate() {
            if aabb_gap_m(&bbox, &s.bbox) >= best.0 {
                continue;
            }
            let d = query::distance(&pose, &cuboid, &PPose::IDENTITY, &s.polygon)
                .map(|d| d.distance)
                .unwrap_or(0.0);
            if d < best.0 {
                best = (d, Some(i));
            }
        }
        best
    }

    /// True when the rectangular footprint at the pose overlaps (or touches) an obstacle.
    pub fn footprint_collides(
        &self,
        vehicle: &VehicleParams,
        x_m: f64,
        y_m: f64,
        theta_rad: f64,
    ) -> bool {
        let (pose, cuboid) = footprint_shape(vehicle, x_m, y_m, theta_rad);
        let bbox = footprint_aabb(vehicle, x_m, y_m, theta_rad);
        self.shapes.iter().any(|s| {
            aabb_gap_m(&bbox, &s.bbox) <= 0.0
                && query::intersection_test(&pose, &cuboid, &PPose::IDENTITY, &s.polygon)
                    .map(|r| r.intersecting)
                    .unwrap_or(true)
        })
    }

    /// Smallest clearance of the two disks of the double-circle model minus their radius, m
    /// (negative when a disk overlaps an obstacle).
    pub fn disk_slack_m(&self, vehicle: &VehicleParams, x_m: f64, y_m: f64, theta_rad: f64) -> f64 {
        let (f, r) = vehicle.disk_centres(x_m, y_m, theta_rad);
        let df = self.point_clearance_m(f[0], f[1]).0;
        let dr = self.point_clearance_m(r[0], r[1]).0;
        df.min(dr) - vehicle.disk_radius_m()
    }
}

/// True when both disks of the double-circle model at the pose keep at least
/// `R + margin_m` from every obstacle and from the map edges.
pub fn disks_free(
    vehicle: &VehicleParams,
    field: &ObstacleField,
    bounds: &Bounds,
    pose: [f64; 3],
    margin_m: f64,
) -> bool {
    let r = vehicle.disk_radius_m() + margin_m;
    let (f, b) = vehicle.disk_centres(pose[0], pose[1], pose[2]);
    [f, b].iter().all(|c| {
        c[0] - bounds.x_min >= r
            && bounds.x_max - c[0] >= r
            && c[1] - bounds.y_min >= r
            && bounds.y_max - c[1] >= r
            && field.point_clearance_within_m(c[0], c[1], r) >= r
    })
}

/// The footprint rectangle as a parry cuboid and its pose.
fn footprint_shape(vehicle: &VehicleParams, x_m: f64, y_m: f64, theta_rad: f64) -> (PPose, Cuboid) {
    let centre_ahead_m =
        (vehicle.wheelbase_m + vehicle.front_overhang_m - vehicle.rear_overhang_m) / 2.0;
    let (s, c) = theta_rad.sin_cos();
    let pose = PPose::new(
        v2(x_m + centre_ahead_m * c, y_m + centre_ahead_m * s),
        theta_rad,
    );
    let cuboid = Cuboid::new(v2(vehicle.length_m() / 2.0, vehicle.width_m / 2.0));
    (pose, cuboid)
}

/// Bounding box of the rectangular footprint at a rear-axle pose.
pub fn footprint_aabb(vehicle: &VehicleParams, x_m: f64, y_m: f64, theta_rad: f64) -> Aabb {
    let corners = vehicle.footprint_corners(x_m, y_m, theta_rad);
    let mut b = Aabb {
        x_min: f64::INFINITY,
        x_max: f64::NEG_INFINITY,
        y_min: f64::INFINITY,
        y_max: f64::NEG_INFINITY,
    };
    for [x, y] in corners {
        b.x_min = b.x_min.min(x);
        b.x_max = b.x_max.max(x);
        b.y_min = b.y_min.min(y);
        b.y_max = b.y_max.max(y);
    }
    b
}

/// True when the whole rectangular footprint lies inside the map bounds.
pub fn footprint_in_bounds(
    vehicle: &VehicleParams,
    bounds: &Bounds,
    x_m: f64,
    y_m: f64,
    theta_rad: f64,
) -> bool {
    vehicle
        .footprint_corners(x_m, y_m, theta_rad)
        .iter()
        .all(|&[x, y]| bounds.contains(x, y))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(cx: f64, cy: f64, h: f64) -> Obstacle {
        Obstacle {
            vertices: vec![
                [cx - h, cy - h],
                [cx + h, cy - h],
                [cx + h, cy + h],
                [cx - h, cy + h],
            ],
        }
    }

    #[test]
    fn distances_match_hand_geometry() {
        let f = ObstacleField::new(&[square(10.0, 0.0, 1.0)]).unwrap();
        assert!((f.point_clearance_m(5.0, 0.0).0 - 4.0).abs() < 1e-9);
        assert_eq!(f.point_clearance_m(10.0, 0.5).0, 0.0);
        let b = Aabb {
            x_min: 0.0,
            x_max: 7.0,
            y_min: -1.0,
            y_max: 1.0,
        };
        assert!((f.box_clearance_m(&b, f64::INFINITY) - 2.0).abs() < 1e-9);
        // A zero-size box is a point.
        let p = Aabb {
            x_min: 3.0,
            x_max: 3.0,
            y_min: 0.0,
            y_max: 0.0,
        };
        assert!((f.box_clearance_m(&p, f64::INFINITY) - 6.0).abs() < 1e-9);
        // Skipped beyond the limit: returns something >= the limit.
        assert!(f.box_clearance_m(&p, 1.0) >= 1.0);
        let v = VehicleParams::default();
        // Footprint front bumper at x = 3.76 for a pose at the origin heading +x.
        let d = f.footprint_clearance_m(&v, 0.0, 0.0, 0.0).0;
        assert!((d - (9.0 - 3.76)).abs() < 1e-9, "{d}");
        assert!(!f.footprint_collides(&v, 0.0, 0.0, 0.0));
        assert!(f.footprint_collides(&v, 6.0, 0.0, 0.0));
        assert_eq!(f.footprint_clearance_m(&v, 6.0, 0.0, 0.0), (0.0, Some(0)));
    }

    #[test]
    fn rejects_degenerate_polygons() {
        let line = Obstacle {
            vertices: vec![[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]],
        };
        assert_eq!(
            ObstacleField::new(&[square(0.0, 0.0, 1.0), line]).unwrap_err(),
            GeometryError::DegenerateObstacle {
                index: 1,
                vertices: 3
            }
        );
        let nan = Obstacle {
            vertices: vec![[0.0, 0.0], [f64::NAN, 0.0], [2.0, 1.0]],
        };
        assert!(ObstacleField::new(&[nan]).is_err());
    }

    #[test]
    fn bounds_check_uses_the_rectangle() {
        let v = VehicleParams::default();
        let b = Bounds {
            x_min: -10.0,
            x_max: 10.0,
            y_min: -10.0,
            y_max: 10.0,
        };
        assert!(footprint_in_bounds(&v, &b, 0.0, 0.0, 0.0));
        assert!(!footprint_in_bounds(&v, &b, 7.0, 0.0, 0.0));
        assert!(footprint_in_bounds(&v, &b, 7.0, 0.0, std::f64::consts::PI));
    }
}
