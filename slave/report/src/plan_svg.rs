//! SVG (or PNG) drawing of a plan (plotters): map bounds, obstacle polygons, the corridor
//! boxes if given, the rear-axle path, footprint rectangles along the trajectory, start, goal and
//! middle goals.

use std::path::Path;

use planner::types::NodeBoxes;
use plotters::prelude::*;
use shared::scenario::{Bounds, Obstacle, Pose};
use shared::vehicle::VehicleParams;
use vehicle_model::trajectory::Trajectory;

/// Why a drawing could not be written.
#[derive(Debug, thiserror::Error)]
#[error("cannot draw {path}: {message}")]
pub struct SvgError {
    /// Target file.
    pub path: String,
    /// The backend's message.
    pub message: String,
}

/// What to draw.
#[derive(Debug, Clone, Copy)]
pub struct Scene<'a> {
    /// Caption.
    pub title: &'a str,
    /// The vehicle (footprints).
    pub vehicle: &'a VehicleParams,
    /// Map bounds (the plot's extent).
    pub bounds: Bounds,
    /// Obstacles.
    pub obstacles: &'a [Obstacle],
    /// Label of each obstacle (e.g. its 1-based number in the scenario file); numbered 1.. when
    /// shorter than `obstacles`.
    pub obstacle_labels: &'a [usize],
    /// The trajectory.
    pub trajectory: &'a Trajectory,
    /// Requested start and goal poses (drawn as outlines; they may differ from the
    /// trajectory's ends when a colliding pose was moved).
    pub requested: &'a [Pose],
    /// A second trajectory drawn as a dashed grey line (e.g. the warm start), if any.
    pub reference: Option<&'a Trajectory>,
    /// Corridor boxes to draw, if any.
    pub boxes: Option<&'a [NodeBoxes]>,
    /// Time between drawn footprints, s.
    pub footprint_every_s: f64,
}

fn rect(v: &VehicleParams, x: f64, y: f64, th: f64) -> Vec<(f64, f64)> {
    let c = v.footprint_corners(x, y, th);
    let mut p: Vec<(f64, f64)> = c.iter().map(|q| (q[0], q[1])).collect();
    p.push(p[0]);
    p
}

/// Writes the drawing of `scene` to `path` (800 x 800 px): SVG, or PNG when the file name ends
/// in `.png`.
pub fn draw(path: &Path, scene: &Scene) -> Result<(), SvgError> {
    let png = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if png {
        draw_on(
            path,
            BitMapBackend::new(path, (800, 800)).into_drawing_area(),
            scene,
        )
    } else {
        draw_on(
            path,
            SVGBackend::new(path, (800, 800)).into_drawing_area(),
            scene,
        )
    }
}

fn draw_on<DB: DrawingBackend>(
    path: &Path,
    root: DrawingArea<DB, plotters::coord::Shift>,
    scene: &Scene,
) -> Result<(), SvgError> {
    crate::fonts::register();
    let err = |e: &dyn std::fmt::Display| SvgError {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let b = scene.bounds;
    let mut chart = ChartBuilder::on(&root)
        .caption(scene.title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(40)
        .build_cartesian_2d(b.x_min..b.x_max, b.y_min..b.y_max)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .light_line_style(WHITE)
        .draw()
        .map_err(|e| err(&e))?;
    if let Some(boxes) = scene.boxes {
        for nb in boxes {
            for a in [nb.front, nb.rear] {
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(a.x_min, a.y_min), (a.x_max, a.y_max)],
                        ShapeStyle::from(&GREEN.mix(0.25)).stroke_width(1),
                    )))
                    .map_err(|e| err(&e))?;
            }
        }
    }
    for (i, o) in scene.obstacles.iter().enumerate() {
        let pts: Vec<(f64, f64)> = o.vertices.iter().map(|p| (p[0], p[1])).collect();
        chart
            .draw_series(std::iter::once(Polygon::new(
                pts.clone(),
                RGBColor(90, 90, 90).mix(0.7).filled(),
            )))
            .map_err(|e| err(&e))?;
        let (cx, cy) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
        let n = pts.len().max(1) as f64;
        chart
            .draw_series(std::iter::once(Text::new(
                format!("{}", scene.obstacle_labels.get(i).copied().unwrap_or(i + 1)),
                (cx / n, cy / n),
                ("sans-serif", 14).into_font().color(&WHITE),
            )))
            .map_err(|e| err(&e))?;
    }
    if let Some(r) = scene.reference {
        chart
            .draw_series(DashedLineSeries::new(
                r.samples.iter().map(|s| (s.state.x_m, s.state.y_m)),
                6,
                4,
                RGBColor(120, 120, 120).stroke_width(1),
            ))
            .map_err(|e| err(&e))?
            .label("hybrid A* warm start")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(120, 120, 120)));
    }
    let t = scene.trajectory;
    let mut next_t = t.start_time_s();
    for s in &t.samples {
        if s.t_s + 1e-9 >= next_t {
            let colour = if s.state.v_mps < 0.0 {
                RED.mix(0.5)
            } else {
                BLUE.mix(0.35)
            };
            chart
                .draw_series(std::iter::once(PathElement::new(
                    rect(scene.vehicle, s.state.x_m, s.state.y_m, s.state.theta_rad),
                    colour,
                )))
                .map_err(|e| err(&e))?;
            next_t += scene.footprint_every_s.max(0.05);
        }
    }
    chart
        .draw_series(LineSeries::new(
            t.samples.iter().map(|s| (s.state.x_m, s.state.y_m)),
            BLACK.stroke_width(2),
        ))
        .map_err(|e| err(&e))?
        .label("rear axle (red footprints: reversing)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    for p in scene.requested {
        chart
            .draw_series(std::iter::once(PathElement::new(
                rect(scene.vehicle, p.x, p.y, p.theta),
                RGBColor(160, 0, 80).stroke_width(2),
            )))
            .map_err(|e| err(&e))?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::state::{FullState, TrajectorySample};

    #[test]
    fn writes_an_svg_and_reports_a_bad_path() {
        let v = VehicleParams::default();
        let traj = Trajectory {
            samples: (0..10)
                .map(|k| TrajectorySample {
                    t_s: k as f64 * 0.5,
                    state: FullState {
                        x_m: k as f64,
                        v_mps: 1.0,
                        ..Default::default()
                    },
                })
                .collect(),
        };
        let obstacles = [Obstacle {
            vertices: vec![[0.0, 5.0], [4.0, 5.0], [2.0, 8.0]],
        }];
        let scene = Scene {
            title: "test",
            vehicle: &v,
            bounds: Bounds {
                x_min: -10.0,
                x_max: 20.0,
                y_min: -10.0,
                y_max: 20.0,
            },
            obstacles: &obstacles,
            obstacle_labels: &[],
            trajectory: &traj,
            requested: &[Pose {
                x: 0.0,
                y: 0.0,
                theta: 0.0,
            }],
            reference: Some(&traj),
            boxes: None,
            footprint_every_s: 1.0,
        };
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("plan.svg");
        draw(&p, &scene).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(text.starts_with("<svg") && text.contains("<polygon") && text.contains("polyline"));
        let bad = dir.path().join("missing-dir").join("x.svg");
        assert!(draw(&bad, &scene).is_err());
    }
}
