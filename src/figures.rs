//! Figures of the report, each written as SVG and PNG by plotters with a bundled font (DejaVu
//! Sans, `assets/`), so that they render on a machine without system font libraries.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::full_palette::{BROWN, GREY, ORANGE, PINK, PURPLE, TEAL};
use std::path::Path;
use std::sync::Once;

/// One colour per controller, by its position in the scenario file (the same controller keeps
/// its colour in every figure).
pub const COLORS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    ORANGE,
    PURPLE,
    BROWN,
    PINK,
    TEAL,
    GREY,
    RGBColor(188, 189, 34),
];

/// The colour of series `i`.
pub fn color(i: usize) -> RGBColor {
    COLORS[i % COLORS.len()]
}

const SIZE: (u32, u32) = (900, 600);
const FONT: &str = "sans-serif";

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bundled font is valid TrueType; failing here is a build mistake.
        if plotters::style::register_font(
            FONT,
            FontStyle::Normal,
            include_bytes!("../assets/DejaVuSans.ttf"),
        )
        .is_err()
        {
            panic!("the bundled font assets/DejaVuSans.ttf does not load");
        }
    });
}

/// A line of a chart.
pub struct Series {
    /// Its legend.
    pub name: String,
    /// Its colour.
    pub color: RGBColor,
    /// Its points.
    pub points: Vec<(f64, f64)>,
    /// Dashed (references).
    pub dashed: bool,
}

/// Draws with `$body` (which names the drawing area `$root`) into `<stem>.svg` and
/// `<stem>.png`.
macro_rules! both {
    ($stem:expr, |$root:ident| $body:expr) => {{
        register_font();
        let svg = $stem.with_extension("svg");
        {
            let $root = SVGBackend::new(&svg, SIZE).into_drawing_area();
            $root.fill(&WHITE).map_err(|e| e.to_string())?;
            $body?;
            $root
                .present()
                .map_err(|e| format!("{}: {e}", svg.display()))?;
        }
        let png = $stem.with_extension("png");
        let $root = BitMapBackend::new(&png, SIZE).into_drawing_area();
        $root.fill(&WHITE).map_err(|e| e.to_string())?;
        $body?;
        $root
            .present()
            .map_err(|e| format!("{}: {e}", png.display()))?;
        Ok(())
    }};
}

/// A colour ramp over `t ∈ [0, 1]` (clamped): dark blue → teal → yellow.
fn ramp(t: f64) -> RGBColor {
    let t = t.clamp(0.0, 1.0);
    let (a, b, c) = (
        (68.0, 1.0, 84.0),
        (33.0, 145.0, 140.0),
        (253.0, 231.0, 37.0),
    );
    let mix = |p: (f64, f64, f64), q: (f64, f64, f64), s: f64| {
        RGBColor(
            (p.0 + (q.0 - p.0) * s) as u8,
            (p.1 + (q.1 - p.1) * s) as u8,
            (p.2 + (q.2 - p.2) * s) as u8,
        )
    };
    if t < 0.5 {
        mix(a, b, 2.0 * t)
    } else {
        mix(b, c, 2.0 * t - 1.0)
    }
}

/// A chart over `f64 × f64`.
type Chart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// The range of values with a 5 % margin (a unit range around a constant).
fn span(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    if hi - lo < 1e-12 {
        (lo - 0.5, hi + 0.5)
    } else {
        (lo - pad, hi + pad)
    }
}

/// A line chart; with `equal`, the axes have the same scale (paths in the plane).
pub fn lines(
    stem: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    equal: bool,
) -> Result<(), String> {
    let (mut x0, mut x1) = span(series.iter().flat_map(|s| s.points.iter().map(|p| p.0)));
    let (mut y0, mut y1) = span(series.iter().flat_map(|s| s.points.iter().map(|p| p.1)));
    if equal {
        // The plot area is about 820 × 500 pixels.
        let (w, h) = (x1 - x0, y1 - y0);
        let ratio = 820.0 / 500.0;
        if w / h < ratio {
            let extra = (h * ratio - w) / 2.0;
            x0 -= extra;
            x1 += extra;
        } else {
            let extra = (w / ratio - h) / 2.0;
            y0 -= extra;
            y1 += extra;
        }
    }
    fn draw<DB: DrawingBackend>(
        root: &DrawingArea<DB, Shift>,
        title: &str,
        labels: (&str, &str),
        ranges: ((f64, f64), (f64, f64)),
        series: &[Series],
    ) -> Result<(), String> {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        let ((x0, x1), (y0, y1)) = ranges;
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT, 22))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(65)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc(labels.0)
            .y_desc(labels.1)
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(e)?;
        for s in series {
            let style = ShapeStyle::from(&s.color).stroke_width(2);
            let drawn = if s.dashed {
                chart
                    .draw_series(DashedLineSeries::new(s.points.iter().copied(), 8, 5, style))
                    .map_err(e)?
            } else {
                chart
                    .draw_series(LineSeries::new(s.points.iter().copied(), style))
                    .map_err(e)?
            };
            drawn
                .label(s.name.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        }
        chart
            .configure_series_labels()
            .label_font((FONT, 14))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(e)
    }
    let ranges = ((x0, x1), (y0, y1));
    both!(stem, |root| draw(
        &root,
        title,
        (x_label, y_label),
        ranges,
        series
    ))
}

/// A chart with one category per name along x (at 0, 1, …) and `0..top` along y, its mesh
/// drawn.
fn category_chart<'a, DB: DrawingBackend>(
    root: &'a DrawingArea<DB, Shift>,
    title: &str,
    y_label: &str,
    names: &[String],
    top: f64,
) -> Result<Chart<'a, DB>, String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let n = names.len() as f64;
    let mut chart = ChartBuilder::on(root)
        .caption(title, (FONT, 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(65)
        .build_cartesian_2d(-0.5..n - 0.5, 0.0..top)
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(names.len())
        .x_label_formatter(&|x| {
            let i = x.round();
            if (x - i).abs() < 0.01 && i >= 0.0 && (i as usize) < names.len() {
                names[i as usize].clone()
            } else {
                String::new()
            }
        })
        .y_desc(y_label)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 16))
        .draw()
        .map_err(e)?;
    Ok(chart)
}

/// Grouped bars: per group (a controller, with its colour), one bar per measure, each measure a
/// shade of the group's colour; `values[m][g]` is measure `m` of group `g`.
pub fn bars(
    stem: &Path,
    title: &str,
    y_label: &str,
    groups: &[(String, RGBColor)],
    measures: &[(&str, Vec<f64>)],
) -> Result<(), String> {
    let top = measures
        .iter()
        .flat_map(|m| m.1.iter().copied())
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max)
        .max(1e-9)
        * 1.1;
    fn draw<DB: DrawingBackend>(
        root: &DrawingArea<DB, Shift>,
        title: &str,
        y_label: &str,
        groups: &[(String, RGBColor)],
        measures: &[(&str, Vec<f64>)],
        top: f64,
    ) -> Result<(), String> {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        let names: Vec<String> = groups.iter().map(|g| g.0.clone()).collect();
        let mut chart = category_chart(root, title, y_label, &names, top)?;
        let k = measures.len().max(1) as f64;
        let width = 0.8 / k;
        for (m, (label, values)) in measures.iter().enumerate() {
            let shade = 1.0 - 0.45 * m as f64 / k;
            let rects = groups
                .iter()
                .zip(values)
                .enumerate()
                .map(|(g, ((_, c), v))| {
                    let x = g as f64 - 0.4 + m as f64 * width;
                    let fill = c.mix(shade).filled();
                    Rectangle::new([(x, 0.0), (x + width * 0.95, v.max(0.0))], fill)
                });
            let grey = BLACK.mix(shade);
            chart
                .draw_series(rects)
                .map_err(e)?
                .label(*label)
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], grey.filled()));
        }
        chart
            .configure_series_labels()
            .label_font((FONT, 14))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(e)
    }
    both!(stem, |root| draw(
        &root, title, y_label, groups, measures, top
    ))
}

/// A chart of filled cells `z[j][i]` centred at `xs[i]`, `ys[j]` (a regular grid), coloured by
/// `color`, with labelled axes; the caller draws its lines and legend on it.
#[allow(clippy::too_many_arguments)]
fn cell_chart<'a, DB: DrawingBackend>(
    root: &'a DrawingArea<DB, Shift>,
    title: &str,
    caption: u32,
    labels: (&str, &str),
    xs: &[f64],
    ys: &[f64],
    z: &[Vec<Option<f64>>],
    color: &dyn Fn(Option<f64>) -> RGBColor,
) -> Result<Chart<'a, DB>, String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let dx = if xs.len() > 1 { xs[1] - xs[0] } else { 1.0 };
    let dy = if ys.len() > 1 { ys[1] - ys[0] } else { 1.0 };
    let (x0, x1) = (xs[0] - dx / 2.0, xs[xs.len() - 1] + dx / 2.0);
    let (y0, y1) = (ys[0] - dy / 2.0, ys[ys.len() - 1] + dy / 2.0);
    let mut chart = ChartBuilder::on(root)
        .caption(title, (FONT, caption))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(65)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(labels.0)
        .y_desc(labels.1)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 16))
        .draw()
        .map_err(e)?;
    let cells = ys.iter().zip(z).flat_map(|(&y, row)| {
        xs.iter().zip(row).map(move |(&x, v)| {
            Rectangle::new(
                [(x - dx / 2.0, y - dy / 2.0), (x + dx / 2.0, y + dy / 2.0)],
                color(*v).filled(),
            )
        })
    });
    chart.draw_series(cells).map_err(e)?;
    Ok(chart)
}

/// A grid of cells: the centres on each axis and the values by row.
type Grid<'a> = (&'a [f64], &'a [f64], &'a [Vec<Option<f64>>]);

/// The legend of a cell chart: white on a dark box at `position`.
fn white_legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    position: SeriesLabelPosition,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .label_font((FONT, 14).into_font().color(&WHITE))
        .background_style(BLACK.mix(0.6))
        .border_style(WHITE)
        .position(position)
        .draw()
        .map_err(|e| e.to_string())
}

/// A heat map of `z[j][i]` over `xs[i]`, `ys[j]` (cell centres on a regular grid): colour from
/// the smallest (dark blue) to the largest (yellow) value on a log scale, black where `None`
/// (the run diverged). `line` draws `y = x`.
pub fn heat_map(
    stem: &Path,
    title: &str,
    labels: (&str, &str),
    xs: &[f64],
    ys: &[f64],
    z: &[Vec<Option<f64>>],
) -> Result<(), String> {
    if xs.is_empty() || ys.is_empty() {
        return Err(format!("{}: an empty grid", stem.display()));
    }
    let finite: Vec<f64> = z
        .iter()
        .flatten()
        .flatten()
        .copied()
        .filter(|v| *v > 0.0)
        .collect();
    let lo = finite.iter().copied().fold(f64::INFINITY, f64::min).ln();
    let hi = finite
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max)
        .ln();
    let color = move |v: Option<f64>| match v {
        Some(v) if v > 0.0 && hi > lo => ramp((v.ln() - lo) / (hi - lo)),
        Some(_) => ramp(0.0),
        None => BLACK,
    };
    fn draw<DB: DrawingBackend>(
        root: &DrawingArea<DB, Shift>,
        title: &str,
        labels: (&str, &str),
        (xs, ys, z): Grid<'_>,
        color: &dyn Fn(Option<f64>) -> RGBColor,
    ) -> Result<(), String> {
        let mut chart = cell_chart(root, title, 20, labels, xs, ys, z, color)?;
        let (a, b) = (xs[0].max(ys[0]), xs[xs.len() - 1].min(ys[ys.len() - 1]));
        chart
            .draw_series(LineSeries::new([(a, a), (b, b)], WHITE.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label("sacrificed gain = tracked gain")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], WHITE.stroke_width(2)));
        white_legend(&mut chart, SeriesLabelPosition::LowerRight)
    }
    both!(stem, |root| draw(&root, title, labels, (xs, ys, z), &color))
}

/// Box plots, one per group: the box from the 25th to the 75th percentile with the median, the
/// whiskers to the 5th and 95th, and the worst value as a dot.
pub fn boxes(
    stem: &Path,
    title: &str,
    y_label: &str,
    groups: &[(String, RGBColor, Vec<f64>)],
) -> Result<(), String> {
    let q = |v: &[f64], p: f64| -> f64 {
        if v.is_empty() {
            return f64::NAN;
        }
        v[((p * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)]
    };
    let sorted: Vec<Vec<f64>> = groups
        .iter()
        .map(|g| {
            let mut v: Vec<f64> = g.2.iter().copied().filter(|x| x.is_finite()).collect();
            v.sort_by(f64::total_cmp);
            v
        })
        .collect();
    let top = sorted
        .iter()
        .filter_map(|v| v.last().copied())
        .fold(1e-9f64, f64::max)
        * 1.05;
    let stats: Vec<[f64; 6]> = sorted
        .iter()
        .map(|v| {
            [
                q(v, 0.05),
                q(v, 0.25),
                q(v, 0.5),
                q(v, 0.75),
                q(v, 0.95),
                q(v, 1.0),
            ]
        })
        .collect();
    fn draw<DB: DrawingBackend>(
        root: &DrawingArea<DB, Shift>,
        title: &str,
        y_label: &str,
        groups: &[(String, RGBColor, Vec<f64>)],
        stats: &[[f64; 6]],
        top: f64,
    ) -> Result<(), String> {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        let names: Vec<String> = groups.iter().map(|g| g.0.clone()).collect();
        let mut chart = category_chart(root, title, y_label, &names, top)?;
        for (g, (grp, st)) in groups.iter().zip(stats).enumerate() {
            if st.iter().any(|v| !v.is_finite()) {
                continue;
            }
            let x = g as f64;
            let c = grp.1;
            let [p5, p25, p50, p75, p95, worst] = *st;
            chart
                .draw_series([
                    Rectangle::new([(x - 0.3, p25), (x + 0.3, p75)], c.mix(0.5).filled()),
                    Rectangle::new([(x - 0.3, p25), (x + 0.3, p75)], c.stroke_width(2)),
                ])
                .map_err(e)?;
            chart
                .draw_series([
                    PathElement::new(vec![(x - 0.3, p50), (x + 0.3, p50)], BLACK.stroke_width(2)),
                    PathElement::new(vec![(x, p75), (x, p95)], c.stroke_width(2)),
                    PathElement::new(vec![(x, p25), (x, p5)], c.stroke_width(2)),
                    PathElement::new(vec![(x - 0.15, p95), (x + 0.15, p95)], c.stroke_width(2)),
                    PathElement::new(vec![(x - 0.15, p5), (x + 0.15, p5)], c.stroke_width(2)),
                ])
                .map_err(e)?;
            chart
                .draw_series([Circle::new((x, worst), 4, c.filled())])
                .map_err(e)?;
        }
        Ok(())
    }
    both!(stem, |root| draw(
        &root, title, y_label, groups, &stats, top
    ))
}

/// The segments of the contour `z = level` of `z[j][i]` over the cell centres `xs[i]`, `ys[j]`
/// (marching squares, linear interpolation along the cell edges; cells with a missing corner
/// have none).
pub fn contour(xs: &[f64], ys: &[f64], z: &[Vec<Option<f64>>], level: f64) -> Vec<[(f64, f64); 2]> {
    let mut out = Vec::new();
    for j in 0..ys.len().saturating_sub(1) {
        for i in 0..xs.len().saturating_sub(1) {
            let corners = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)];
            let values: Option<Vec<f64>> = corners.iter().map(|&(a, b)| z[b][a]).collect();
            let Some(v) = values else { continue };
            // The points where the edges cross the level, in order around the cell.
            let mut cross = Vec::new();
            for k in 0..4 {
                let (p, q) = (corners[k], corners[(k + 1) % 4]);
                let (a, b) = (v[k] - level, v[(k + 1) % 4] - level);
                if (a < 0.0) != (b < 0.0) {
                    let t = a / (a - b);
                    let at = |c: (usize, usize)| (xs[c.0], ys[c.1]);
                    let (pa, pb) = (at(p), at(q));
                    cross.push((pa.0 + t * (pb.0 - pa.0), pa.1 + t * (pb.1 - pa.1)));
                }
            }
            match cross.len() {
                2 => out.push([cross[0], cross[1]]),
                // A saddle: two segments, paired by the centre's side.
                4 => {
                    let centre = v.iter().sum::<f64>() / 4.0 - level;
                    if (centre < 0.0) == (v[0] - level < 0.0) {
                        out.push([cross[0], cross[3]]);
                        out.push([cross[1], cross[2]]);
                    } else {
                        out.push([cross[0], cross[1]]);
                        out.push([cross[2], cross[3]]);
                    }
                }
                _ => {}
            }
        }
    }
    out
}

/// A map of a closed loop's spectral radius `z[j][i]` over two gains `xs[i]`, `ys[j]`: colour
/// from 0 (dark blue) to 1 (yellow) on a linear scale, red above 1 (unstable) and black where the
/// loop has no steady motion, with the `ρ = 1` contour in white.
pub fn rho_map(
    stem: &Path,
    title: &str,
    labels: (&str, &str),
    xs: &[f64],
    ys: &[f64],
    z: &[Vec<Option<f64>>],
) -> Result<(), String> {
    if xs.len() < 2 || ys.len() < 2 {
        return Err(format!(
            "{}: a map needs at least 2 × 2 cells",
            stem.display()
        ));
    }
    let lines = contour(xs, ys, z, 1.0);
    let color = |v: Option<f64>| match v {
        // Unstable: red, darker the faster it grows.
        Some(rho) if rho >= 1.0 => {
            let t = ((rho - 1.0) / 0.5).clamp(0.0, 1.0);
            RGBColor(220 - (90.0 * t) as u8, 40, 40)
        }
        Some(rho) => ramp(rho),
        None => BLACK,
    };
    fn draw<DB: DrawingBackend>(
        root: &DrawingArea<DB, Shift>,
        title: &str,
        labels: (&str, &str),
        (xs, ys, z): Grid<'_>,
        color: &dyn Fn(Option<f64>) -> RGBColor,
        lines: &[[(f64, f64); 2]],
    ) -> Result<(), String> {
        let mut chart = cell_chart(root, title, 18, labels, xs, ys, z, color)?;
        let mut first = true;
        for seg in lines {
            let s = chart
                .draw_series(LineSeries::new(seg.iter().copied(), WHITE.stroke_width(3)))
                .map_err(|e| e.to_string())?;
            if std::mem::take(&mut first) {
                s.label("ρ = 1 (red: unstable, black: no steady motion)")
                    .legend(|(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], WHITE.stroke_width(3))
                    });
            }
        }
        white_legend(&mut chart, SeriesLabelPosition::LowerLeft)
    }
    both!(stem, |root| draw(
        &root,
        title,
        labels,
        (xs, ys, z),
        &color,
        &lines
    ))
}
