//! The paper's figures from a recording, drawn with plotters into SVG and PNG:
//! - `trajectory`: obstacles (revealed ones dark), original and adopted trajectories, the
//!   driven path, start (black) and goal (red) arrows, middle goals, temporary goals
//!   (Fig. 7a, 8a-b, 9a-b);
//! - `footprints`: the vehicle rectangle along the driven path (Fig. 7b, 9c-d);
//! - `states`: v, phi, a, omega over time with the limits dashed (Fig. 7c-d, 8c-e, 9e);
//! - `feedback`: the operator's speed reference against the vehicle speed (Fig. 8f, 9f).

use std::path::{Path, PathBuf};

use hsc_record::Recording;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use shared::record::{AdoptionReason, OperatorCommandRec, Record, TrajectoryRec, VehicleStateRec};
use shared::scenario::Pose;

/// What the figures are drawn from, extracted once from a recording.
pub struct FigureData<'a> {
    /// The recording.
    pub rec: &'a Recording,
    /// Vehicle states.
    pub states: Vec<VehicleStateRec>,
    /// Operator commands.
    pub commands: Vec<OperatorCommandRec>,
    /// Adopted trajectories.
    pub trajectories: Vec<TrajectoryRec>,
    /// Goals of think jobs after the initial plan (temporary goals).
    pub temp_goals: Vec<Pose>,
}

impl<'a> FigureData<'a> {
    /// Extracts the figure data.
    pub fn new(rec: &'a Recording) -> Self {
        let jobs: Vec<Pose> = rec
            .iter(|r| match r {
                Record::ThinkJob(j) if j.job_id > 0 => Some(j.goal),
                _ => None,
            })
            .collect();
        Self {
            rec,
            states: rec.vehicle_states(),
            commands: rec.operator_commands(),
            trajectories: rec.trajectories(),
            temp_goals: jobs,
        }
    }
}

type DrawResult = Result<(), String>;

fn err<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

/// Square plot window around everything drawn, m.
fn scene_window(d: &FigureData) -> (f64, f64, f64, f64) {
    let mut xs: Vec<f64> = vec![];
    let mut ys: Vec<f64> = vec![];
    for o in &d.rec.meta.obstacles {
        for v in o {
            xs.push(v[0]);
            ys.push(v[1]);
        }
    }
    for s in &d.states {
        xs.push(s.state.x_m);
        ys.push(s.state.y_m);
    }
    for p in [d.rec.meta.start, d.rec.meta.goal] {
        xs.push(p.x);
        ys.push(p.y);
    }
    let fold = |v: &[f64]| {
        v.iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            })
    };
    let (x0, x1) = fold(&xs);
    let (y0, y1) = fold(&ys);
    let span = (x1 - x0).max(y1 - y0).max(1.0) + 4.0;
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    (
        cx - span / 2.0,
        cx + span / 2.0,
        cy - span / 2.0,
        cy + span / 2.0,
    )
}

fn arrow(p: &Pose, len_m: f64) -> Vec<Vec<(f64, f64)>> {
    let (s, c) = p.theta.sin_cos();
    let tip = (p.x + len_m * c, p.y + len_m * s);
    let back = 0.35 * len_m;
    let wing = 0.2 * len_m;
    let l = (tip.0 - back * c - wing * s, tip.1 - back * s + wing * c);
    let r = (tip.0 - back * c + wing * s, tip.1 - back * s - wing * c);
    vec![vec![(p.x, p.y), tip], vec![l, tip, r]]
}

fn draw_scene<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    d: &FigureData,
    footprints: bool,
) -> DrawResult {
    let meta = &d.rec.meta;
    area.fill(&WHITE).map_err(err)?;
    let (x0, x1, y0, y1) = scene_window(d);
    let title = if footprints {
        format!("Case {}: vehicle footprints", meta.case_id)
    } else {
        format!("Case {}: trajectories", meta.case_id)
    };
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(44)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(err)?;
    for (i, o) in meta.obstacles.iter().enumerate() {
        let revealed = meta.revealed_at_t0.contains(&i);
        let fill = if revealed {
            RGBColor(70, 70, 70).mix(0.9)
        } else {
            RGBColor(170, 170, 170).mix(0.8)
        };
        let pts: Vec<(f64, f64)> = o.iter().map(|v| (v[0], v[1])).collect();
        chart
            .draw_series(std::iter::once(Polygon::new(pts.clone(), fill.filled())))
            .map_err(err)?;
        let mut closed = pts.clone();
        closed.extend(pts.first().copied());
        chart
            .draw_series(std::iter::once(PathElement::new(
                closed,
                BLACK.stroke_width(1),
            )))
            .map_err(err)?;
    }
    let veh = meta.vehicle;
    if footprints {
        let mut last_t = f64::NEG_INFINITY;
        for s in &d.states {
            if s.t_s - last_t < 0.5 {
                continue;
            }
            last_t = s.t_s;
            let c = veh.footprint_corners(s.state.x_m, s.state.y_m, s.state.theta_rad);
            let mut pts: Vec<(f64, f64)> = c.iter().map(|p| (p[0], p[1])).collect();
            pts.push(pts[0]);
            chart
                .draw_series(std::iter::once(PathElement::new(
                    pts,
                    RGBColor(30, 110, 200).stroke_width(1),
                )))
                .map_err(err)?;
        }
    } else {
        for (k, t) in d.trajectories.iter().enumerate() {
            let pts: Vec<(f64, f64)> = t
                .samples
                .iter()
                .map(|s| (s.state.x_m, s.state.y_m))
                .collect();
            // The legend says what produced each adopted trajectory (the recorded reason).
            let (label, style) = match (k, t.reason) {
                (0, _) => ("original plan", RGBColor(40, 90, 220).stroke_width(2)),
                (_, AdoptionReason::OperatorSplice) => (
                    "operator splice (intention)",
                    RGBColor(20, 160, 60).stroke_width(3),
                ),
                (_, AdoptionReason::FallbackSplice) => (
                    "fallback splice (no intention in time)",
                    RGBColor(230, 140, 0).stroke_width(3),
                ),
                (_, AdoptionReason::Restart) => {
                    ("restart from rest", RGBColor(150, 60, 170).stroke_width(3))
                }
                (_, AdoptionReason::GoalCorrection) => (
                    "goal correction from rest",
                    RGBColor(200, 40, 40).stroke_width(2),
                ),
                (_, AdoptionReason::TakenBack) => (
                    "restored (splice taken back)",
                    RGBColor(120, 120, 120).stroke_width(2),
                ),
                (_, AdoptionReason::Initial) => {
                    ("initial plan", RGBColor(40, 90, 220).stroke_width(2))
                }
            };
            if k == 0 {
                chart
                    .draw_series(std::iter::once(PathElement::new(pts, style)))
                    .map_err(err)?
                    .label(label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
            } else {
                chart
                    .draw_series(std::iter::once(DashedPathElement::new(pts, 8, 5, style)))
                    .map_err(err)?
                    .label(format!("{label} v{}", t.version))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
            }
        }
        let driven: Vec<(f64, f64)> = d
            .states
            .iter()
            .map(|s| (s.state.x_m, s.state.y_m))
            .collect();
        let red = RGBColor(220, 40, 40).stroke_width(1);
        chart
            .draw_series(std::iter::once(PathElement::new(driven, red)))
            .map_err(err)?
            .label("driven")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], red));
        for g in &d.temp_goals {
            chart
                .draw_series(std::iter::once(Circle::new(
                    (g.x, g.y),
                    6,
                    RGBColor(0, 190, 230).filled(),
                )))
                .map_err(err)?;
        }
    }
    for g in &meta.middle_goals {
        let h = 0.8;
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(g.x - h, g.y - h), (g.x + h, g.y + h)],
                RGBColor(140, 20, 40).stroke_width(2),
            )))
            .map_err(err)?;
        for seg in arrow(g, 2.0) {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    seg,
                    RGBColor(140, 20, 40).stroke_width(2),
                )))
                .map_err(err)?;
        }
    }
    for (p, col) in [(meta.start, BLACK), (meta.goal, RGBColor(220, 0, 0))] {
        for seg in arrow(&p, 3.0) {
            chart
                .draw_series(std::iter::once(PathElement::new(seg, col.stroke_width(3))))
                .map_err(err)?;
        }
    }
    if !footprints {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(err)?;
    }
    area.present().map_err(err)
}

type Series = (&'static str, RGBColor, Vec<(f64, f64)>);

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    y_desc: &str,
    series: &[Series],
    limit: Option<f64>,
) -> DrawResult {
    let (mut t0, mut t1, mut lo, mut hi) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (_, _, pts) in series {
        for &(t, v) in pts {
            t0 = t0.min(t);
            t1 = t1.max(t);
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if let Some(l) = limit {
        lo = lo.min(-l);
        hi = hi.max(l);
    }
    if !t0.is_finite() {
        (t0, t1, lo, hi) = (0.0, 1.0, -1.0, 1.0);
    }
    let pad = 0.08 * (hi - lo).max(1e-3);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d(t0..t1.max(t0 + 1e-3), (lo - pad)..(hi + pad))
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(y_desc)
        .draw()
        .map_err(err)?;
    for (name, col, pts) in series {
        let style = col.stroke_width(2);
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), style))
            .map_err(err)?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
    }
    if let Some(l) = limit {
        for v in [l, -l] {
            chart
                .draw_series(std::iter::once(DashedPathElement::new(
                    vec![(t0, v), (t1, v)],
                    6,
                    4,
                    RED.stroke_width(1),
                )))
                .map_err(err)?;
        }
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(err)?;
    Ok(())
}

fn draw_states<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, d: &FigureData) -> DrawResult {
    area.fill(&WHITE).map_err(err)?;
    let veh = d.rec.meta.vehicle;
    let panels = area.split_evenly((4, 1));
    let pick = |f: fn(&VehicleStateRec) -> f64| -> Vec<(f64, f64)> {
        d.states.iter().map(|s| (s.t_s, f(s))).collect()
    };
    let blue = RGBColor(30, 90, 200);
    draw_panel(
        &panels[0],
        "velocity",
        "v (m/s)",
        &[("v", blue, pick(|s| s.state.v_mps))],
        Some(veh.v_max_mps),
    )?;
    draw_panel(
        &panels[1],
        "steering angle",
        "phi (rad)",
        &[("phi", blue, pick(|s| s.state.phi_rad))],
        Some(veh.phi_max_rad),
    )?;
    draw_panel(
        &panels[2],
        "acceleration",
        "a (m/s^2)",
        &[("a", blue, pick(|s| s.state.a_mps2))],
        Some(veh.a_max_mps2),
    )?;
    draw_panel(
        &panels[3],
        "steering rate (angular acceleration of the paper)",
        "omega (rad/s)",
        &[("omega", blue, pick(|s| s.state.omega_radps))],
        Some(veh.omega_max_radps),
    )?;
    area.present().map_err(err)
}

fn draw_feedback<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, d: &FigureData) -> DrawResult {
    area.fill(&WHITE).map_err(err)?;
    let vref: Vec<(f64, f64)> = d.commands.iter().map(|c| (c.t_s, c.v_ref_mps)).collect();
    let v: Vec<(f64, f64)> = d.states.iter().map(|s| (s.t_s, s.state.v_mps)).collect();
    let force: Vec<(f64, f64)> = d.commands.iter().map(|c| (c.t_s, c.f2_n)).collect();
    let panels = area.split_evenly((2, 1));
    draw_panel(
        &panels[0],
        "joystick feedback: operator speed reference vs vehicle speed",
        "m/s",
        &[
            ("operator v_r = k_F f1", RGBColor(30, 90, 200), vref),
            ("vehicle v (cue P_r = k_P v)", RGBColor(230, 80, 30), v),
        ],
        None,
    )?;
    draw_panel(
        &panels[1],
        "operator steering force",
        "f2 (N)",
        &[("f2", RGBColor(90, 90, 90), force)],
        None,
    )?;
    area.present().map_err(err)
}

/// Why a figure could not be written.
#[derive(Debug, thiserror::Error)]
#[error("figure {path}: {message}")]
pub struct FigureError {
    /// Output file.
    pub path: PathBuf,
    /// What went wrong.
    pub message: String,
}

fn render(
    dir: &Path,
    name: &str,
    size: (u32, u32),
    draw_svg: impl Fn(&DrawingArea<SVGBackend, Shift>) -> DrawResult,
    draw_png: impl Fn(&DrawingArea<BitMapBackend, Shift>) -> DrawResult,
) -> Result<Vec<PathBuf>, FigureError> {
    crate::fonts::register();
    let svg = dir.join(format!("{name}.svg"));
    let png = dir.join(format!("{name}.png"));
    {
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        draw_svg(&root).map_err(|message| FigureError {
            path: svg.clone(),
            message,
        })?;
    }
    {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        draw_png(&root).map_err(|message| FigureError {
            path: png.clone(),
            message,
        })?;
    }
    Ok(vec![svg, png])
}

/// Writes every figure as SVG and PNG into `dir`; returns the files written.
pub fn write_figures(d: &FigureData, dir: &Path) -> Result<Vec<PathBuf>, FigureError> {
    let mut files = vec![];
    files.extend(render(
        dir,
        "trajectory",
        (900, 900),
        |a| draw_scene(a, d, false),
        |a| draw_scene(a, d, false),
    )?);
    files.extend(render(
        dir,
        "footprints",
        (900, 900),
        |a| draw_scene(a, d, true),
        |a| draw_scene(a, d, true),
    )?);
    files.extend(render(
        dir,
        "states",
        (900, 1100),
        |a| draw_states(a, d),
        |a| draw_states(a, d),
    )?);
    files.extend(render(
        dir,
        "feedback",
        (900, 650),
        |a| draw_feedback(a, d),
        |a| draw_feedback(a, d),
    )?);
    Ok(files)
}
