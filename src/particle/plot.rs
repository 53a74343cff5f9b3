//! The height map figure: h_p over the sphere, equirectangular in the
//! orientation angles (α, β), with a colour scale bar and the support
//! orientations marked by kind.

use super::convex::ConvexSupport;
use super::support::{CriticalKind, OrientationSet};
use crate::orient::r_from_angles;
use crate::report::plot::{colormap_viridis, init_fonts};
use plotters::prelude::*;
use std::path::Path;
use thiserror::Error;

/// Failure to draw or write the figure.
#[derive(Debug, Error)]
#[error("cannot draw the height map {path}: {msg}")]
pub struct PlotError {
    /// The output file.
    pub path: std::path::PathBuf,
    /// What went wrong.
    pub msg: String,
}

/// Draws h_p(r(α, β)) (mm) on a 360 × 180 cell grid in (α, β) (degrees)
/// with `set`'s orientations marked (▲ max, ▼ min, × saddle, ○ extra) and
/// writes a PNG to `path`.
pub fn height_map_png(
    hull: &ConvexSupport,
    set: &OrientationSet,
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    init_fonts();
    let err = |e: &dyn std::fmt::Display| PlotError {
        path: path.to_path_buf(),
        msg: e.to_string(),
    };
    const NA: usize = 360;
    const NB: usize = 180;
    let mut h = vec![0.0; NA * NB];
    let mut hints = [0usize; 2];
    for j in 0..NB {
        let beta = (-90.0 + (j as f64 + 0.5)).to_radians();
        for i in 0..NA {
            let alpha = (-180.0 + (i as f64 + 0.5)).to_radians();
            h[j * NA + i] = hull.height_m(&r_from_angles(alpha, beta), &mut hints) * 1e3;
        }
    }
    let lo = h.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = h.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let span = (hi - lo).max(1e-12);
    let root = BitMapBackend::new(path, (1100, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let (left, right) = root.split_horizontally(960);
    let mut chart = ChartBuilder::on(&left)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(-180.0..180.0, -90.0..90.0)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc("α / °")
        .y_desc("β / °")
        .x_labels(9)
        .y_labels(7)
        .disable_mesh()
        .draw()
        .map_err(|e| err(&e))?;
    chart
        .draw_series((0..NB).flat_map(|j| {
            let h = &h;
            (0..NA).map(move |i| {
                let (a0, b0) = (-180.0 + i as f64, -90.0 + j as f64);
                let c = colormap_viridis((h[j * NA + i] - lo) / span);
                Rectangle::new([(a0, b0), (a0 + 1.0, b0 + 1.0)], c.filled())
            })
        }))
        .map_err(|e| err(&e))?;
    let deg = |o: &super::support::SupportOrientation| (o.alpha.to_degrees(), o.beta.to_degrees());
    let of = |k: CriticalKind| set.orientations.iter().filter(move |o| o.kind == k);
    chart
        .draw_series(of(CriticalKind::Max).map(|o| TriangleMarker::new(deg(o), 7, RED.filled())))
        .map_err(|e| err(&e))?
        .label("max")
        .legend(|(x, y)| TriangleMarker::new((x, y), 6, RED.filled()));
    chart
        .draw_series(of(CriticalKind::Min).map(|o| Circle::new(deg(o), 5, WHITE.filled())))
        .map_err(|e| err(&e))?
        .label("min")
        .legend(|(x, y)| Circle::new((x, y), 5, WHITE.filled()));
    chart
        .draw_series(
            of(CriticalKind::Saddle).map(|o| Cross::new(deg(o), 5, MAGENTA.stroke_width(2))),
        )
        .map_err(|e| err(&e))?
        .label("saddle")
        .legend(|(x, y)| Cross::new((x, y), 5, MAGENTA.stroke_width(2)));
    chart
        .draw_series(of(CriticalKind::Extra).map(|o| Circle::new(deg(o), 4, BLACK.stroke_width(1))))
        .map_err(|e| err(&e))?
        .label("extra")
        .legend(|(x, y)| Circle::new((x, y), 4, BLACK.stroke_width(1)));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(|e| err(&e))?;
    // Colour bar.
    let mut bar = ChartBuilder::on(&right)
        .margin_top(46)
        .margin_bottom(52)
        .margin_right(10)
        .y_label_area_size(60)
        .caption("h_p / mm", ("sans-serif", 16))
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(|e| err(&e))?;
    bar.configure_mesh()
        .disable_x_axis()
        .disable_mesh()
        .y_labels(8)
        .y_label_formatter(&|v| format!("{v:.2}"))
        .draw()
        .map_err(|e| err(&e))?;
    let nbar = 200;
    bar.draw_series((0..nbar).map(|k| {
        let v0 = lo + span * k as f64 / nbar as f64;
        let v1 = lo + span * (k + 1) as f64 / nbar as f64;
        Rectangle::new(
            [(0.0, v0), (1.0, v1)],
            colormap_viridis((k as f64 + 0.5) / nbar as f64).filled(),
        )
    }))
    .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    Ok(())
}
