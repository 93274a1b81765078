//! The splice figure in the style of the paper's Fig. 8b: obstacles (the revealed one darker),
//! the original trajectory (blue), the intended trajectory (magenta), every candidate connector
//! (grey dashed), the chosen connector (red), the integrated trajectory (bold green dashed), the
//! temporary goal or middle goals (cyan), start and goal arrows; SVG via plotters.

use std::path::Path;

use plotters::prelude::*;
use shared::scenario::{Obstacle, Pose};
use vehicle_model::trajectory::Trajectory;

/// Why the figure could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    /// The plotting backend failed (file not writable, ...).
    #[error("cannot draw {path}: {message}")]
    Draw {
        /// Output file.
        path: String,
        /// Backend message.
        message: String,
    },
}

/// Everything drawn in the figure.
#[derive(Debug, Clone, Copy)]
pub struct SpliceFigure<'a> {
    /// All obstacles.
    pub obstacles: &'a [Obstacle],
    /// Index of the obstacle revealed at t0 (drawn darker), if any.
    pub revealed: Option<usize>,
    /// Original trajectory.
    pub original: &'a Trajectory,
    /// Intended trajectory.
    pub intended: &'a Trajectory,
    /// Candidate connectors in absolute positions (any time base).
    pub candidates: &'a [&'a Trajectory],
    /// The chosen connector.
    pub chosen: Option<&'a Trajectory>,
    /// The integrated trajectory.
    pub integrated: &'a Trajectory,
    /// Temporary goal / middle goals.
    pub goals: &'a [Pose],
    /// Start and final goal poses.
    pub start: Pose,
    /// Final goal.
    pub goal: Pose,
}

fn xy(t: &Trajectory) -> Vec<(f64, f64)> {
    t.samples
        .iter()
        .map(|s| (s.state.x_m, s.state.y_m))
        .collect()
}

/// Draws `fig` to the SVG file `path` (800 x 800 px, equal axes around the content).
pub fn draw_svg(path: &Path, fig: &SpliceFigure<'_>) -> Result<(), FigureError> {
    draw_on(
        SVGBackend::new(path, (800, 800)).into_drawing_area(),
        path,
        fig,
    )
}

/// Draws `fig` to the PNG file `path` (800 x 800 px), same content as [`draw_svg`].
pub fn draw_png(path: &Path, fig: &SpliceFigure<'_>) -> Result<(), FigureError> {
    draw_on(
        BitMapBackend::new(path, (800, 800)).into_drawing_area(),
        path,
        fig,
    )
}

fn draw_on<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    path: &Path,
    fig: &SpliceFigure<'_>,
) -> Result<(), FigureError> {
    crate::fonts::register();
    let err = |e: String| FigureError::Draw {
        path: path.display().to_string(),
        message: e,
    };
    let mut pts: Vec<(f64, f64)> = fig
        .obstacles
        .iter()
        .flat_map(|o| o.vertices.iter().map(|v| (v[0], v[1])))
        .collect();
    pts.extend(xy(fig.original));
    pts.extend(xy(fig.intended));
    pts.extend(xy(fig.integrated));
    let (mut x0, mut x1, mut y0, mut y1) = pts.iter().fold(
        (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ),
        |(a, b, c, d), &(x, y)| (a.min(x), b.max(x), c.min(y), d.max(y)),
    );
    if !(x0.is_finite() && x1.is_finite() && y0.is_finite() && y1.is_finite()) {
        (x0, x1, y0, y1) = (-1.0, 1.0, -1.0, 1.0);
    }
    let span = (x1 - x0).max(y1 - y0) + 4.0;
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let mut chart = ChartBuilder::on(&root)
        .margin(20)
        .x_label_area_size(30)
        .y_label_area_size(40)
        .build_cartesian_2d(
            (cx - span / 2.0)..(cx + span / 2.0),
            (cy - span / 2.0)..(cy + span / 2.0),
        )
        .map_err(|e| err(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .draw()
        .map_err(|e| err(e.to_string()))?;
    for (k, o) in fig.obstacles.iter().enumerate() {
        let colour = if Some(k) == fig.revealed {
            RGBColor(90, 90, 90)
        } else {
            RGBColor(200, 200, 200)
        };
        let poly: Vec<(f64, f64)> = o.vertices.iter().map(|v| (v[0], v[1])).collect();
        chart
            .draw_series(std::iter::once(Polygon::new(poly, colour.filled())))
            .map_err(|e| err(e.to_string()))?;
    }
    let grey = RGBColor(150, 150, 150);
    for c in fig.candidates {
        chart
            .draw_series(DashedLineSeries::new(xy(c), 4, 4, grey.stroke_width(1)))
            .map_err(|e| err(e.to_string()))?;
    }
    chart
        .draw_series(LineSeries::new(xy(fig.original), BLUE.stroke_width(2)))
        .map_err(|e| err(e.to_string()))?
        .label("original")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLUE));
    chart
        .draw_series(LineSeries::new(xy(fig.intended), MAGENTA.stroke_width(2)))
        .map_err(|e| err(e.to_string()))?
        .label("intended")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], MAGENTA));
    if let Some(c) = fig.chosen {
        chart
            .draw_series(LineSeries::new(xy(c), RED.stroke_width(3)))
            .map_err(|e| err(e.to_string()))?
            .label("connecting")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], RED));
    }
    let green = RGBColor(0, 160, 0);
    chart
        .draw_series(DashedLineSeries::new(
            xy(fig.integrated),
            8,
            5,
            green.stroke_width(4),
        ))
        .map_err(|e| err(e.to_string()))?
        .label("integrated")
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], green.stroke_width(3)));
    let cyan = RGBColor(0, 180, 230);
    chart
        .draw_series(
            fig.goals
                .iter()
                .map(|g| TriangleMarker::new((g.x, g.y), 8, cyan.filled())),
        )
        .map_err(|e| err(e.to_string()))?;
    for (p, colour) in [(fig.start, BLACK), (fig.goal, RED)] {
        let tip = (p.x + 1.5 * p.theta.cos(), p.y + 1.5 * p.theta.sin());
        chart
            .draw_series(std::iter::once(PathElement::new(
                [(p.x, p.y), tip],
                colour.stroke_width(3),
            )))
            .map_err(|e| err(e.to_string()))?;
        chart
            .draw_series(std::iter::once(Circle::new(tip, 3, colour.filled())))
            .map_err(|e| err(e.to_string()))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(e.to_string()))?;
    root.present().map_err(|e| err(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::state::{FullState, TrajectorySample};

    /// A straight 10-interval trajectory from the origin to (5, 1).
    fn straight() -> Trajectory {
        Trajectory {
            samples: (0..=10)
                .map(|k| TrajectorySample {
                    t_s: 0.3 * k as f64,
                    state: FullState {
                        x_m: 0.5 * k as f64,
                        y_m: 0.1 * k as f64,
                        ..FullState::default()
                    },
                })
                .collect(),
        }
    }

    #[test]
    fn draws_an_svg_and_reports_unwritable_paths() {
        let a = straight();
        let pose = Pose {
            x: 0.0,
            y: 0.0,
            theta: 0.0,
        };
        let obstacles = [Obstacle {
            vertices: vec![[1.0, 2.0], [2.0, 2.0], [2.0, 3.0]],
        }];
        let fig = SpliceFigure {
            obstacles: &obstacles,
            revealed: Some(0),
            original: &a,
            intended: &a,
            candidates: &[&a],
            chosen: Some(&a),
            integrated: &a,
            goals: &[pose],
            start: pose,
            goal: pose,
        };
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.svg");
        draw_svg(&p, &fig).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(text.contains("<svg") && text.contains("polygon"));
        let bad = dir.path().join("missing").join("f.svg");
        assert!(matches!(
            draw_svg(&bad, &fig),
            Err(FigureError::Draw { .. })
        ));
    }
}
