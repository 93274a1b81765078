//! Point-versus-polygon geometry used by the temporary goal and by the test planner: the exact
//! Euclidean distance from a point to a convex obstacle polygon, and the double-circle clearance
//! test of a pose (eq. 16: both disk centres at least `R` from every obstacle and inside the map).

use shared::scenario::{Bounds, Obstacle};
use shared::vehicle::VehicleParams;

/// Distance from `p` to the convex polygon `vertices` (counter-clockwise), m; 0 inside.
/// An empty polygon is infinitely far away.
pub fn point_polygon_distance_m(p: [f64; 2], vertices: &[[f64; 2]]) -> f64 {
    let n = vertices.len();
    if n == 0 {
        return f64::INFINITY;
    }
    let mut inside = n >= 3;
    let mut best = f64::INFINITY;
    for k in 0..n {
        let a = vertices[k];
        let b = vertices[(k + 1) % n];
        let e = [b[0] - a[0], b[1] - a[1]];
        let w = [p[0] - a[0], p[1] - a[1]];
        // Counter-clockwise: the interior is on the left of every edge.
        if e[0] * w[1] - e[1] * w[0] < 0.0 {
            inside = false;
        }
        let len2 = e[0] * e[0] + e[1] * e[1];
        let s = if len2 > 0.0 {
            ((w[0] * e[0] + w[1] * e[1]) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let d = ((w[0] - s * e[0]).powi(2) + (w[1] - s * e[1]).powi(2)).sqrt();
        best = best.min(d);
    }
    if inside {
        0.0
    } else {
        best
    }
}

/// Smallest distance from `p` to any obstacle, m (infinite with no obstacles).
pub fn clearance_m(p: [f64; 2], obstacles: &[Obstacle]) -> f64 {
    obstacles
        .iter()
        .map(|o| point_polygon_distance_m(p, &o.vertices))
        .fold(f64::INFINITY, f64::min)
}

/// True when both disks of the double-circle footprint at rear-axle pose `(x, y, theta)` lie
/// inside `bounds` and keep at least `R + margin_m` from every obstacle.
pub fn pose_is_clear(
    vehicle: &VehicleParams,
    obstacles: &[Obstacle],
    bounds: &Bounds,
    pose: [f64; 3],
    margin_m: f64,
) -> bool {
    if !pose.iter().all(|v| v.is_finite()) {
        return false;
    }
    let r = vehicle.disk_radius_m() + margin_m;
    let (front, rear) = vehicle.disk_centres(pose[0], pose[1], pose[2]);
    [front, rear].iter().all(|c| {
        c[0] - r >= bounds.x_min
            && c[0] + r <= bounds.x_max
            && c[1] - r >= bounds.y_min
            && c[1] + r <= bounds.y_max
            && clearance_m(*c, obstacles) >= r
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_square() -> Vec<[f64; 2]> {
        vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
    }

    #[test]
    fn distance_is_zero_inside_and_euclidean_outside() {
        let sq = unit_square();
        assert_eq!(point_polygon_distance_m([0.5, 0.5], &sq), 0.0);
        assert!((point_polygon_distance_m([2.0, 0.5], &sq) - 1.0).abs() < 1e-12);
        assert!((point_polygon_distance_m([2.0, 2.0], &sq) - 2f64.sqrt()).abs() < 1e-12);
        assert!((point_polygon_distance_m([0.5, -0.25], &sq) - 0.25).abs() < 1e-12);
        assert_eq!(point_polygon_distance_m([0.5, 0.5], &[]), f64::INFINITY);
    }

    #[test]
    fn pose_clearance_sees_obstacles_bounds_and_nan() {
        let v = VehicleParams::default();
        let b = Bounds {
            x_min: -20.0,
            x_max: 20.0,
            y_min: -20.0,
            y_max: 20.0,
        };
        let obs = vec![Obstacle {
            vertices: unit_square(),
        }];
        assert!(pose_is_clear(&v, &obs, &b, [-8.0, 0.0, 0.0], 0.0));
        // Front disk centre ~2.6 m ahead of the rear axle: lands near the square.
        assert!(!pose_is_clear(&v, &obs, &b, [-2.5, 0.5, 0.0], 0.0));
        assert!(!pose_is_clear(&v, &[], &b, [19.0, 0.0, 0.0], 0.0));
        assert!(!pose_is_clear(&v, &[], &b, [f64::NAN, 0.0, 0.0], 0.0));
    }
}
