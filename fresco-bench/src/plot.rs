//! SVG plots of bench curves (plotters, SVG backend only: no system fonts
//! needed, text sizes are estimated). One generic [`Plot`] description
//! (title, axes, log or linear, series) and one writer, so that new figures
//! (cumulative time over frames, per-frame reuse) are a function building a
//! `Plot`, like [`rmse_vs_seconds`] (the paper's Figure 1).

use std::path::Path;

use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;

use super::format::sig;
use super::record::Curve;
use super::BenchError;

/// One series: points joined by a line (when `line`) and marked by dots.
#[derive(Clone, Debug)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub line: bool,
}

/// A 2D plot.
#[derive(Clone, Debug)]
pub struct Plot {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub log_x: bool,
    pub log_y: bool,
    /// Label only whole numbers on x (frames).
    pub integer_x: bool,
    pub series: Vec<Series>,
}

const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// An error against seconds, log-log, one series per curve (the paper's Figure 1).
pub fn error_vs_seconds(title: &str, metric: &str, curves: &[Curve]) -> Plot {
    Plot {
        title: title.to_string(),
        x_label: "seconds (render stage, median of repeats)".into(),
        y_label: format!("{metric} to the reference"),
        log_x: true,
        log_y: true,
        integer_x: false,
        series: curves
            .iter()
            .map(|c| Series {
                label: c.label.clone(),
                points: c.points.clone(),
                line: c.points.len() > 1,
            })
            .collect(),
    }
}

/// RMSE against seconds, log-log (the paper's Figure 1).
pub fn rmse_vs_seconds(title: &str, curves: &[Curve]) -> Plot {
    error_vs_seconds(title, "RMSE", curves)
}

/// Cumulative seconds against frame, linear axes (the paper's Figure 14).
pub fn cumulative_seconds(title: &str, series: Vec<Series>) -> Plot {
    Plot {
        title: title.to_string(),
        x_label: "frame".into(),
        y_label: "cumulative seconds (render stage)".into(),
        log_x: false,
        log_y: false,
        integer_x: true,
        series,
    }
}

/// A per-frame quantity against frame, linear axes (the paper's Figure 8b).
pub fn per_frame(title: &str, y_label: &str, series: Vec<Series>) -> Plot {
    Plot {
        title: title.to_string(),
        x_label: "frame".into(),
        y_label: y_label.to_string(),
        log_x: false,
        log_y: false,
        integer_x: true,
        series,
    }
}

/// Labels of a linear axis: three significant digits without trailing
/// zeros (`2`, `0.25`, not `2.00`, `0.250`).
pub fn linear_label(v: f64) -> String {
    let s = sig(v, 3);
    if s.contains('.') && !s.contains('e') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// Labels of a log axis: only 1, 2 and 5 times a power of ten (every
/// tick of a decade would overlap), with one significant digit.
pub fn log_label(v: f64) -> String {
    if !(v > 0.0) || !v.is_finite() {
        return String::new();
    }
    let mantissa = v / 10f64.powf(v.log10().floor());
    if [1.0, 2.0, 5.0, 10.0]
        .iter()
        .any(|m| (mantissa - m).abs() < 1e-6 * m)
    {
        sig(v, 1)
    } else {
        String::new()
    }
}

/// Padded data range of one axis (positive values only on a log axis).
fn axis_range(values: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite() && (!log || *v > 0.0)) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return if log { (0.1, 10.0) } else { (0.0, 1.0) };
    }
    if log {
        let (l, h) = (lo.log10(), hi.log10());
        let pad = ((h - l) * 0.08).max(0.1);
        (10f64.powf(l - pad), 10f64.powf(h + pad))
    } else {
        let pad = ((hi - lo) * 0.05).max(hi.abs().max(1e-9) * 0.05);
        (lo - pad, hi + pad)
    }
}

fn draw<XS, YS>(
    root: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    plot: &Plot,
    xs: XS,
    ys: YS,
) -> Result<(), String>
where
    XS: AsRangedCoord<Value = f64>,
    YS: AsRangedCoord<Value = f64>,
    XS::CoordDescType: ValueFormatter<f64>,
    YS::CoordDescType: ValueFormatter<f64>,
{
    let e = |e: &dyn std::fmt::Display| e.to_string();
    let mut chart = ChartBuilder::on(root)
        .caption(&plot.title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(64)
        .build_cartesian_2d(xs, ys)
        .map_err(|x| e(&x))?;
    let (log_x, log_y) = (plot.log_x, plot.log_y);
    let integer_x = plot.integer_x;
    let fx = move |v: &f64| match (log_x, integer_x) {
        (_, true) if v.fract().abs() > 1e-9 => String::new(),
        (true, _) => log_label(*v),
        (false, _) => linear_label(*v),
    };
    let fy = move |v: &f64| {
        if log_y {
            log_label(*v)
        } else {
            linear_label(*v)
        }
    };
    chart
        .configure_mesh()
        .x_desc(plot.x_label.as_str())
        .y_desc(plot.y_label.as_str())
        .x_label_formatter(&fx)
        .y_label_formatter(&fy)
        .bold_line_style(RGBColor(225, 225, 225))
        .light_line_style(TRANSPARENT)
        .draw()
        .map_err(|x| e(&x))?;
    for (i, s) in plot.series.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|&(x, y)| {
                x.is_finite()
                    && y.is_finite()
                    && (!plot.log_x || x > 0.0)
                    && (!plot.log_y || y > 0.0)
            })
            .collect();
        if s.line && pts.len() > 1 {
            chart
                .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
                .map_err(|x| e(&x))?;
        }
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled())))
            .map_err(|x| e(&x))?
            .label(s.label.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|x| e(&x))?;
    Ok(())
}

/// Writes `plot` as an SVG of `size` pixels to `path` (atomically).
pub fn write_svg(path: &Path, plot: &Plot, size: (u32, u32)) -> Result<(), BenchError> {
    write_svg_panels(path, std::slice::from_ref(plot), size)
}

/// Writes `plots` side by side, as one SVG of `size` pixels in all.
pub fn write_svg_panels(path: &Path, plots: &[Plot], size: (u32, u32)) -> Result<(), BenchError> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        let fail = |e: String| BenchError(format!("{}: plot: {e}", path.display()));
        root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
        let panels = root.split_evenly((1, plots.len().max(1)));
        for (plot, area) in plots.iter().zip(&panels) {
            let all = || plot.series.iter().flat_map(|s| s.points.iter());
            let (x0, x1) = axis_range(all().map(|p| p.0), plot.log_x);
            let (y0, y1) = axis_range(all().map(|p| p.1), plot.log_y);
            match (plot.log_x, plot.log_y) {
                (true, true) => draw(area, plot, (x0..x1).log_scale(), (y0..y1).log_scale()),
                (true, false) => draw(area, plot, (x0..x1).log_scale(), y0..y1),
                (false, true) => draw(area, plot, x0..x1, (y0..y1).log_scale()),
                (false, false) => draw(area, plot, x0..x1, y0..y1),
            }
            .map_err(fail)?;
        }
        root.present().map_err(|e| fail(e.to_string()))?;
    }
    fresco::output::write_atomically(path, |tmp| {
        std::fs::write(tmp, svg).map_err(|e| e.to_string())
    })?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_axis_labels_only_one_two_five() {
        assert_eq!(log_label(0.01), "0.01");
        assert_eq!(log_label(0.2), "0.2");
        assert_eq!(log_label(50.0), "50");
        assert_eq!(log_label(0.03), "");
        assert_eq!(log_label(0.0), "");
    }

    #[test]
    fn linear_axis_labels_drop_trailing_zeros() {
        assert_eq!(linear_label(2.0), "2");
        assert_eq!(linear_label(0.25), "0.25");
        assert_eq!(linear_label(12.5), "12.5");
        assert_eq!(linear_label(0.0), "0");
        assert_eq!(linear_label(1500.0), "1500");
    }

    #[test]
    fn writes_a_log_log_svg() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.svg");
        let curves = vec![
            Curve {
                label: "mis".into(),
                points: vec![(0.01, 0.2), (0.02, 0.14), (0.04, 0.1)],
            },
            Curve {
                label: "cached".into(),
                points: vec![(0.015, 0.05)],
            },
        ];
        write_svg(&path, &rmse_vs_seconds("helico", &curves), (640, 420)).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("<svg"), "{}", &text[..40.min(text.len())]);
        assert!(text.contains("mis") && text.contains("cached"));
        let two = [
            rmse_vs_seconds("a", &curves),
            error_vs_seconds("b", "display RMSE", &curves),
        ];
        write_svg_panels(&path, &two, (1200, 420)).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains("display RMSE to the reference"));
    }
}
