//! The HIR figures of the paper as SVG (plotters): Fig. 3b (BIC against the number of states) and
//! Fig. 4b (training forces with the learned Gaussians: `+` at each mean, 2-sigma ellipses, in the
//! `(f1, f2)` plane so that intention angles are counter-clockwise from the f1 axis).

use std::path::Path;

use hir::bic::BicRow;
use hir::{GaussianHmm, HirError};
use plotters::prelude::*;

/// Largest number of force samples drawn (a strided subsample keeps the SVG small).
pub const MAX_SCATTER_POINTS: usize = 3000;

fn draw_err<E: std::fmt::Debug>(path: &Path) -> impl Fn(E) -> HirError + '_ {
    move |e| HirError::ModelSerialise {
        path: path.into(),
        reason: format!("drawing failed: {e:?}"),
    }
}

/// Points of the `k`-sigma ellipse of a 2x2 covariance around `mean`.
pub fn ellipse_points(
    mean: [f64; 2],
    cov: nalgebra::Matrix2<f64>,
    k_sigma: f64,
    n: usize,
) -> Vec<(f64, f64)> {
    let eig = cov.symmetric_eigen();
    let (l1, l2) = (
        eig.eigenvalues[0].max(0.0).sqrt(),
        eig.eigenvalues[1].max(0.0).sqrt(),
    );
    let (v1, v2) = (eig.eigenvectors.column(0), eig.eigenvectors.column(1));
    (0..=n)
        .map(|i| {
            let t = i as f64 / n as f64 * std::f64::consts::TAU;
            let (c, s) = (t.cos() * l1 * k_sigma, t.sin() * l2 * k_sigma);
            (
                mean[0] + c * v1[0] + s * v2[0],
                mean[1] + c * v1[1] + s * v2[1],
            )
        })
        .collect()
}

/// Writes the two-panel figure: BIC curve (left; empty if `rows` is empty) and the forces with the
/// model (right). PNG when `path` ends in `.png`, SVG otherwise.
pub fn write_hir_figure(
    path: &Path,
    rows: &[BicRow],
    model: &GaussianHmm,
    forces_n: &[[f64; 2]],
) -> Result<(), HirError> {
    const SIZE: (u32, u32) = (1200, 520);
    if path
        .extension()
        .is_some_and(|x| x.eq_ignore_ascii_case("png"))
    {
        draw(
            BitMapBackend::new(path, SIZE).into_drawing_area(),
            path,
            rows,
            model,
            forces_n,
        )
    } else {
        draw(
            SVGBackend::new(path, SIZE).into_drawing_area(),
            path,
            rows,
            model,
            forces_n,
        )
    }
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    path: &Path,
    rows: &[BicRow],
    model: &GaussianHmm,
    forces_n: &[[f64; 2]],
) -> Result<(), HirError> {
    crate::fonts::register();
    let e = draw_err(path);
    root.fill(&WHITE).map_err(&e)?;
    let (left, right) = root.split_horizontally(560);
    if !rows.is_empty() {
        let n0 = rows.iter().map(|r| r.n_states).min().unwrap_or(1) as f64;
        let n1 = rows.iter().map(|r| r.n_states).max().unwrap_or(1) as f64;
        let b0 = rows.iter().map(|r| r.bic).fold(f64::INFINITY, f64::min);
        let b1 = rows.iter().map(|r| r.bic).fold(f64::NEG_INFINITY, f64::max);
        let pad = ((b1 - b0) * 0.05).max(1.0);
        let mut c = ChartBuilder::on(&left)
            .caption(
                "BIC vs number of hidden states (cf. Fig. 3b)",
                ("sans-serif", 20),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d((n0 - 0.5)..(n1 + 0.5), (b0 - pad)..(b1 + pad))
            .map_err(&e)?;
        c.configure_mesh()
            .x_desc("N (states)")
            .y_desc("BIC")
            .draw()
            .map_err(&e)?;
        let pts: Vec<(f64, f64)> = rows.iter().map(|r| (r.n_states as f64, r.bic)).collect();
        c.draw_series(LineSeries::new(pts.clone(), &BLUE))
            .map_err(&e)?;
        c.draw_series(pts.iter().map(|p| Circle::new(*p, 4, BLUE.filled())))
            .map_err(&e)?;
        if let Some(best) = rows.iter().min_by(|a, b| a.bic.total_cmp(&b.bic)) {
            c.draw_series(std::iter::once(Circle::new(
                (best.n_states as f64, best.bic),
                8,
                RED.stroke_width(2),
            )))
            .map_err(&e)?;
        }
    }
    let stride = forces_n.len().div_ceil(MAX_SCATTER_POINTS).max(1);
    let sample: Vec<(f64, f64)> = forces_n
        .iter()
        .step_by(stride)
        .map(|f| (f[0], f[1]))
        .collect();
    let ellipses: Vec<Vec<(f64, f64)>> = model
        .states()
        .iter()
        .map(|s| ellipse_points(s.emission.mean_n(), s.emission.covariance_n2(), 2.0, 64))
        .collect();
    let all = sample.iter().chain(ellipses.iter().flatten());
    let (mut x0, mut x1, mut y0, mut y1) = (0.0f64, 1.0f64, -1.0f64, 1.0f64);
    for &(x, y) in all {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    let mut c = ChartBuilder::on(&right)
        .caption(
            format!(
                "Forces and {} learned Gaussians, 2 sigma (cf. Fig. 4b)",
                model.n_states()
            ),
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d((x0 - 0.5)..(x1 + 0.5), (y0 - 0.5)..(y1 + 0.5))
        .map_err(&e)?;
    c.configure_mesh()
        .x_desc("f1 (N, forward)")
        .y_desc("f2 (N, left)")
        .draw()
        .map_err(&e)?;
    c.draw_series(
        sample
            .iter()
            .map(|p| Circle::new(*p, 1, RGBColor(150, 150, 150).filled())),
    )
    .map_err(&e)?;
    for (k, (el, s)) in ellipses.iter().zip(model.states()).enumerate() {
        let color = Palette99::pick(k).to_rgba();
        c.draw_series(LineSeries::new(el.clone(), color.stroke_width(2)))
            .map_err(&e)?;
        let m = s.emission.mean_n();
        c.draw_series(std::iter::once(Cross::new(
            (m[0], m[1]),
            6,
            color.stroke_width(2),
        )))
        .map_err(&e)?;
    }
    root.present().map_err(&e)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use operator_model::generator::{generate, true_model, GeneratorOptions};

    #[test]
    fn ellipse_has_the_right_radii() {
        let cov = nalgebra::Matrix2::new(4.0, 0.0, 0.0, 1.0);
        let pts = ellipse_points([1.0, 1.0], cov, 2.0, 4);
        let r: Vec<f64> = pts.iter().map(|(x, y)| (x - 1.0).hypot(y - 1.0)).collect();
        let (lo, hi) = r
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(*v), b.max(*v)));
        assert!((lo - 2.0).abs() < 1e-9 && (hi - 4.0).abs() < 1e-9, "{r:?}");
    }

    #[test]
    fn figure_is_written_with_one_ellipse_per_state() {
        let o = GeneratorOptions {
            n_sequences: 1,
            samples_per_sequence: 500,
            ..Default::default()
        };
        let data = generate(&o, 1).unwrap().remove(0).forces_n;
        let model = true_model(&o).unwrap();
        let rows: Vec<BicRow> = (6..=10)
            .map(|n| BicRow {
                n_states: n,
                log_likelihood: 0.0,
                kappa: 0,
                bic: (n as f64 - 8.0).powi(2),
                iterations: 1,
                fit_s: 0.0,
            })
            .collect();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("hir.svg");
        write_hir_figure(&p, &rows, &model, &data).unwrap();
        let svg = std::fs::read_to_string(&p).unwrap();
        assert!(svg.starts_with("<svg"), "{}", &svg[..40.min(svg.len())]);
        assert!(svg.contains("Fig. 3b") && svg.contains("Fig. 4b"));
        assert!(
            svg.matches("<polyline").count() > 8,
            "BIC line + 8 ellipses"
        );
        let png = dir.path().join("hir.png");
        write_hir_figure(&png, &rows, &model, &data).unwrap();
        let bytes = std::fs::read(&png).unwrap();
        assert!(
            bytes.starts_with(b"\x89PNG"),
            "{:?}",
            &bytes[..bytes.len().min(8)]
        );
        let bad = dir.path().join("no/such/dir/x.svg");
        assert!(write_hir_figure(&bad, &rows, &model, &data).is_err());
    }
}
