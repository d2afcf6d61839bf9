//! Figures of the report, each written as SVG and PNG by plotters with a bundled font (DejaVu
//! Sans, `assets/`), so that they render on a machine without system font libraries.
//!
//! Every figure keeps its legend outside the data (a column at the right), labels its axes in
//! one unit, and prints tick labels with the decimals the axis needs (never `-0.0`). Colours come
//! from Paul Tol's colour-blind-safe *muted* scheme.

use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Once;

/// One colour per controller, by its position in the scenario file (the same controller keeps
/// its colour in every figure): Paul Tol's *muted* scheme (nine hues distinguishable with the
/// common colour-vision deficiencies), then a dark grey.
pub const COLORS: [RGBColor; 10] = [
    RGBColor(0x33, 0x22, 0x88), // indigo
    RGBColor(0x88, 0xcc, 0xee), // cyan
    RGBColor(0x44, 0xaa, 0x99), // teal
    RGBColor(0x11, 0x77, 0x33), // green
    RGBColor(0x99, 0x99, 0x33), // olive
    RGBColor(0xdd, 0xcc, 0x77), // sand
    RGBColor(0xcc, 0x66, 0x77), // rose
    RGBColor(0x88, 0x22, 0x55), // wine
    RGBColor(0xaa, 0x44, 0x99), // purple
    RGBColor(0x55, 0x55, 0x55), // dark grey
];

/// The colour of references (dashed).
pub const REFERENCE: RGBColor = BLACK;

/// The colour of series `i`.
pub fn color(i: usize) -> RGBColor {
    COLORS[i % COLORS.len()]
}

const SIZE: (u32, u32) = (900, 600);
const FONT: &str = "sans-serif";
/// The width of the legend column at the right of a figure.
const LEGEND_WIDTH: u32 = 215;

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

/// One panel of a figure of stacked panels that share the time axis.
pub struct Panel {
    /// The y axis's label, in one unit.
    pub y_label: String,
    /// The panel's lines.
    pub series: Vec<Series>,
}

/// Draws with `$body` (which names the drawing area `$root`) into `<stem>.svg` and
/// `<stem>.png`.
macro_rules! both {
    ($stem:expr, |$root:ident| $body:expr) => {{
        register_font();
        let fail = |message: String| FigureError {
            figure: $stem.to_path_buf(),
            message,
        };
        let svg = $stem.with_extension("svg");
        {
            let $root = SVGBackend::new(&svg, SIZE).into_drawing_area();
            $root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
            $body.map_err(fail)?;
            $root
                .present()
                .map_err(|e| fail(format!("cannot write {}: {e}", svg.display())))?;
        }
        let png = $stem.with_extension("png");
        let $root = BitMapBackend::new(&png, SIZE).into_drawing_area();
        $root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
        $body.map_err(fail)?;
        $root
            .present()
            .map_err(|e| fail(format!("cannot write {}: {e}", png.display())))?;
        Ok(())
    }};
}

/// A figure could not be drawn or written.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FigureError {
    /// The figure: its path without the extension (it is written as `.svg` and `.png`).
    pub figure: PathBuf,
    /// What went wrong.
    pub message: String,
}

impl FigureError {
    fn new(figure: &Path, message: &str) -> Self {
        FigureError {
            figure: figure.to_path_buf(),
            message: message.to_string(),
        }
    }
}

impl std::fmt::Display for FigureError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.figure.display(), self.message)
    }
}

impl std::error::Error for FigureError {}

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

/// The decimals a tick label of an axis spanning `range` needs (its ticks are about a fifth of
/// the range apart, at 1, 2 or 5 times a power of ten).
fn tick_decimals(range: (f64, f64)) -> usize {
    let step = (range.1 - range.0).abs() / 10.0;
    if !(step > 0.0 && step.is_finite()) {
        return 0;
    }
    (-step.log10().floor()).clamp(0.0, 10.0) as usize
}

/// A tick label with `decimals` decimals; a value that rounds to zero is `0` (never `-0.0`).
pub fn tick_label(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    if s.trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        s.trim_start_matches('-').to_string()
    } else {
        s
    }
}

/// How a legend entry is drawn.
#[derive(Clone, Copy, PartialEq)]
enum Swatch {
    Line,
    Dashed,
}

/// A legend in its own area (the column at the right of a figure): one row per entry, a swatch
/// of the entry's colour and its name.
fn legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(String, RGBColor, Swatch)],
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let (mut y, row) = (40, 22);
    for (name, c, swatch) in entries {
        let style = ShapeStyle::from(c).stroke_width(3);
        match swatch {
            Swatch::Line => area
                .draw(&PathElement::new(vec![(8, y), (34, y)], style))
                .map_err(e)?,
            Swatch::Dashed => {
                for x in [8, 22] {
                    area.draw(&PathElement::new(vec![(x, y), (x + 9, y)], style))
                        .map_err(e)?;
                }
            }
        }
        area.draw(&Text::new(
            name.clone(),
            (42, y - 8),
            (FONT, 14).into_font().color(&BLACK),
        ))
        .map_err(e)?;
        y += row;
    }
    Ok(())
}

/// The legend entries of `series` (each name once).
fn entries(series: &[&Series]) -> Vec<(String, RGBColor, Swatch)> {
    let mut out: Vec<(String, RGBColor, Swatch)> = Vec::new();
    for s in series {
        if !out.iter().any(|e| e.0 == s.name) {
            let w = if s.dashed {
                Swatch::Dashed
            } else {
                Swatch::Line
            };
            out.push((s.name.clone(), s.color, w));
        }
    }
    out
}

/// A line chart in `area` over `ranges`, with its mesh and tick labels.
fn line_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: Option<&str>,
    labels: (&str, &str),
    ranges: ((f64, f64), (f64, f64)),
    series: &[Series],
) -> Result<Chart<'a, DB>, String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let ((x0, x1), (y0, y1)) = ranges;
    let mut b = ChartBuilder::on(area);
    if let Some(c) = caption {
        b.caption(c, (FONT, 16));
    }
    let mut chart = b
        .margin(10)
        .x_label_area_size(if labels.0.is_empty() { 20 } else { 42 })
        .y_label_area_size(72)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(e)?;
    let (dx, dy) = (tick_decimals((x0, x1)), tick_decimals((y0, y1)));
    let fx = move |v: &f64| tick_label(*v, dx);
    let fy = move |v: &f64| tick_label(*v, dy);
    // At most one value label per 18 px of height (the labels are 14 px), so that a short panel
    // (one of five stacked) does not print its labels on top of each other.
    let y_labels = (chart.plotting_area().dim_in_pixel().1 as usize / 18).clamp(3, 10);
    chart
        .configure_mesh()
        .y_labels(y_labels)
        .x_desc(labels.0)
        .y_desc(labels.1)
        .x_label_formatter(&fx)
        .y_label_formatter(&fy)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 16))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(e)?;
    for s in series {
        let style = ShapeStyle::from(&s.color).stroke_width(2);
        if s.dashed {
            chart
                .draw_series(DashedLineSeries::new(s.points.iter().copied(), 8, 5, style))
                .map_err(e)?;
        } else {
            // A sharp turn of a thick line is drawn with a mitre that can reach far outside
            // the chart (a command switching between its limits every sample): the line is cut
            // at every turn of more than a right angle, so that no joint is sharp.
            let px: Vec<(i32, i32)> = s.points.iter().map(|p| chart.backend_coord(p)).collect();
            let mut from = 0;
            for k in 1..s.points.len().saturating_sub(1) {
                let (a, b, c) = (px[k - 1], px[k], px[k + 1]);
                let (u, v) = ((b.0 - a.0, b.1 - a.1), (c.0 - b.0, c.1 - b.1));
                if i64::from(u.0) * i64::from(v.0) + i64::from(u.1) * i64::from(v.1) < 0 {
                    chart
                        .draw_series(LineSeries::new(s.points[from..=k].iter().copied(), style))
                        .map_err(e)?;
                    from = k;
                }
            }
            chart
                .draw_series(LineSeries::new(s.points[from..].iter().copied(), style))
                .map_err(e)?;
        }
    }
    Ok(chart)
}

/// A drawing area in pixels.
type Area<DB> = DrawingArea<DB, Shift>;

/// The figure's title, and its area split into the plot and the legend column.
fn frame<'a, DB: DrawingBackend + 'a>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    with_legend: bool,
) -> Result<(Area<DB>, Area<DB>), String> {
    let area = root.titled(title, (FONT, 22)).map_err(|e| e.to_string())?;
    let w = area.dim_in_pixel().0;
    Ok(area.split_horizontally(if with_legend { w - LEGEND_WIDTH } else { w }))
}

/// A line chart of `series` against a shared x axis, its legend at the right.
pub fn lines(
    stem: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
) -> Result<(), FigureError> {
    let x = span(series.iter().flat_map(|s| s.points.iter().map(|p| p.0)));
    let y = span(series.iter().flat_map(|s| s.points.iter().map(|p| p.1)));
    fn draw<DB: DrawingBackend>(
        root: &DrawingArea<DB, Shift>,
        title: &str,
        labels: (&str, &str),
        ranges: ((f64, f64), (f64, f64)),
        series: &[Series],
    ) -> Result<(), String> {
        let (plot, side) = frame(root, title, true)?;
        line_chart(&plot, None, labels, ranges, series)?;
        legend(&side, &entries(&series.iter().collect::<Vec<_>>()))
    }
    both!(stem, |root| draw(
        &root,
        title,
        (x_label, y_label),
        (x, y),
        series
    ))
}

/// `(x, y)` ranges over the window `(x, y)` widened to the same scale on both axes in a plot
/// of `pixels` (width, height).
fn equal_scale(x: (f64, f64), y: (f64, f64), pixels: (f64, f64)) -> ((f64, f64), (f64, f64)) {
    let (mut x, mut y) = (x, y);
    let (w, h) = (x.1 - x.0, y.1 - y.0);
    let ratio = pixels.0 / pixels.1;
    if w / h < ratio {
        let extra = (h * ratio - w) / 2.0;
        x = (x.0 - extra, x.1 + extra);
    } else {
        let extra = (w / ratio - h) / 2.0;
        y = (y.0 - extra, y.1 + extra);
    }
    (x, y)
}

/// Paths in the plane, their legend at the right. The axes are fitted to the data, at the same
/// scale on both when the data's extent allows it (else each to its own: a 30 m by 2 m path
/// would be a line). With `zoom`, a second panel below shows that window of the plane at equal
/// scale (where the lag between the paths and the reference shows).
pub fn paths(
    stem: &Path,
    title: &str,
    labels: (&str, &str),
    series: &[Series],
    zoom: Option<[(f64, f64); 2]>,
) -> Result<(), FigureError> {
    let x = span(series.iter().flat_map(|s| s.points.iter().map(|p| p.0)));
    let y = span(series.iter().flat_map(|s| s.points.iter().map(|p| p.1)));
    fn draw<DB: DrawingBackend>(
        root: &DrawingArea<DB, Shift>,
        title: &str,
        labels: (&str, &str),
        ranges: ((f64, f64), (f64, f64)),
        series: &[Series],
        zoom: Option<[(f64, f64); 2]>,
    ) -> Result<(), String> {
        let (plot, side) = frame(root, title, true)?;
        let (whole, detail) = match zoom {
            Some(_) => {
                let h = plot.dim_in_pixel().1;
                let (a, b) = plot.split_vertically(h / 2);
                (a, Some(b))
            }
            None => (plot.clone(), None),
        };
        let pixels = |a: &DrawingArea<DB, Shift>| {
            let (w, h) = a.dim_in_pixel();
            ((w as f64 - 92.0).max(1.0), (h as f64 - 62.0).max(1.0))
        };
        let (x, y) = ranges;
        let (ex, ey) = equal_scale(x, y, pixels(&whole));
        // Equal scale when it leaves the data at least a third of each axis.
        let fitted =
            if (x.1 - x.0) / (ex.1 - ex.0) > 1.0 / 3.0 && (y.1 - y.0) / (ey.1 - ey.0) > 1.0 / 3.0 {
                (ex, ey)
            } else {
                (x, y)
            };
        let caption = detail.as_ref().map(|_| "the whole run");
        line_chart(&whole, caption, labels, fitted, series)?;
        if let (Some(area), Some([zx, zy])) = (detail, zoom) {
            let window = equal_scale(zx, zy, pixels(&area));
            let clipped: Vec<Series> = series
                .iter()
                .map(|s| Series {
                    name: s.name.clone(),
                    color: s.color,
                    points: s
                        .points
                        .iter()
                        .copied()
                        .filter(|p| {
                            (window.0 .0..=window.0 .1).contains(&p.0)
                                && (window.1 .0..=window.1 .1).contains(&p.1)
                        })
                        .collect(),
                    dashed: s.dashed,
                })
                .collect();
            line_chart(
                &area,
                Some(
                    "after settling, where the paths are farthest from the reference (equal scale)",
                ),
                labels,
                window,
                &clipped,
            )?;
        }
        legend(&side, &entries(&series.iter().collect::<Vec<_>>()))
    }
    both!(stem, |root| draw(
        &root,
        title,
        labels,
        (x, y),
        series,
        zoom
    ))
}

/// Panels stacked over a shared x axis (`x_label` under the lowest), each with its own y axis
/// in one unit; the legend at the right unless every panel holds a single line (its y label
/// then names it).
pub fn panels(
    stem: &Path,
    title: &str,
    x_label: &str,
    panels: &[Panel],
) -> Result<(), FigureError> {
    if panels.is_empty() {
        return Err(FigureError::new(stem, "no panels"));
    }
    let all = || panels.iter().flat_map(|p| p.series.iter());
    let x = span(all().flat_map(|s| s.points.iter().map(|p| p.0)));
    let ys: Vec<(f64, f64)> = panels
        .iter()
        .map(|p| span(p.series.iter().flat_map(|s| s.points.iter().map(|q| q.1))))
        .collect();
    let with_legend = panels.iter().any(|p| p.series.len() > 1);
    fn draw<DB: DrawingBackend>(
        root: &DrawingArea<DB, Shift>,
        title: &str,
        x_label: &str,
        panels: &[Panel],
        (x, ys): ((f64, f64), &[(f64, f64)]),
        with_legend: bool,
    ) -> Result<(), String> {
        let (plot, side) = frame(root, title, with_legend)?;
        let areas = plot.split_evenly((panels.len(), 1));
        for (k, ((p, area), y)) in panels.iter().zip(&areas).zip(ys).enumerate() {
            let last = k + 1 == panels.len();
            line_chart(
                area,
                None,
                (if last { x_label } else { "" }, &p.y_label),
                (x, *y),
                &p.series,
            )?;
        }
        if with_legend {
            let series: Vec<&Series> = panels.iter().flat_map(|p| p.series.iter()).collect();
            legend(&side, &entries(&series))?;
        }
        Ok(())
    }
    both!(stem, |root| draw(
        &root,
        title,
        x_label,
        panels,
        (x, &ys),
        with_legend
    ))
}

/// Two bar charts side by side, one bar per controller in its colour, the names along the
/// shared vertical axis: `total` on a linear axis and `settled` on a logarithmic one (the costs
/// after settling differ by orders of magnitude). Each measure is `(axis label, values)`.
pub fn cost_bars(
    stem: &Path,
    title: &str,
    groups: &[(String, RGBColor)],
    total: (&str, &[f64]),
    settled: (&str, &[f64]),
) -> Result<(), FigureError> {
    fn draw<DB: DrawingBackend>(
        root: &DrawingArea<DB, Shift>,
        title: &str,
        groups: &[(String, RGBColor)],
        total: (&str, &[f64]),
        settled: (&str, &[f64]),
    ) -> Result<(), String> {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        let (plot, _) = frame(root, title, false)?;
        let w = plot.dim_in_pixel().0;
        let (left, right) = plot.split_horizontally(w * 55 / 100);
        let n = groups.len() as f64;
        let names: Vec<String> = groups.iter().map(|g| g.0.clone()).collect();
        let name_of = |y: &f64| {
            let i = y.round();
            if (y - i).abs() < 0.01 && i >= 0.0 && (i as usize) < names.len() {
                names[names.len() - 1 - i as usize].clone()
            } else {
                String::new()
            }
        };
        // The first controller at the top.
        let row = |g: usize| (groups.len() - 1 - g) as f64;
        let top = total
            .1
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .fold(0.0f64, f64::max)
            .max(1e-9)
            * 1.08;
        let mut chart = ChartBuilder::on(&left)
            .margin(10)
            .x_label_area_size(42)
            .y_label_area_size(190)
            .build_cartesian_2d(0.0..top, -0.5..n - 0.5)
            .map_err(e)?;
        let dx = tick_decimals((0.0, top));
        let fx = move |v: &f64| tick_label(*v, dx);
        chart
            .configure_mesh()
            .disable_y_mesh()
            .y_labels(groups.len())
            .y_label_formatter(&name_of)
            .x_label_formatter(&fx)
            .x_desc(total.0)
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(e)?;
        chart
            .draw_series(
                groups
                    .iter()
                    .zip(total.1)
                    .enumerate()
                    .map(|(g, ((_, c), v))| {
                        let y = row(g);
                        Rectangle::new([(0.0, y - 0.35), (v.max(0.0), y + 0.35)], c.filled())
                    }),
            )
            .map_err(e)?;
        // The log axis: whole powers of ten around the positive values.
        let positive: Vec<f64> = settled
            .1
            .iter()
            .copied()
            .filter(|v| v.is_finite() && *v > 0.0)
            .collect();
        let lo = positive.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = positive.iter().copied().fold(0.0f64, f64::max);
        let (lo, hi) = if positive.is_empty() {
            (1e-3, 1.0)
        } else {
            (
                10f64.powf(lo.log10().floor()),
                10f64.powf((hi.log10() + 1e-9).ceil()).max(lo * 10.0),
            )
        };
        let mut chart = ChartBuilder::on(&right)
            .margin(10)
            .margin_right(24)
            .x_label_area_size(42)
            .y_label_area_size(10)
            .build_cartesian_2d((lo..hi).log_scale(), -0.5..n - 0.5)
            .map_err(e)?;
        let power = |v: &f64| {
            let k = v.log10();
            if (k - k.round()).abs() < 1e-9 {
                format!("1e{}", k.round() as i32)
            } else {
                String::new()
            }
        };
        let blank = |_: &f64| String::new();
        chart
            .configure_mesh()
            .disable_y_mesh()
            .y_labels(groups.len())
            .y_label_formatter(&blank)
            .x_label_formatter(&power)
            .x_desc(settled.0)
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(e)?;
        chart
            .draw_series(
                groups
                    .iter()
                    .zip(settled.1)
                    .enumerate()
                    .map(|(g, ((_, c), v))| {
                        let y = row(g);
                        let v = if v.is_finite() { v.clamp(lo, hi) } else { hi };
                        Rectangle::new([(lo, y - 0.35), (v, y + 0.35)], c.filled())
                    }),
            )
            .map_err(e)?;
        Ok(())
    }
    if total.1.len() != groups.len() || settled.1.len() != groups.len() {
        return Err(FigureError::new(stem, "one value per bar"));
    }
    both!(stem, |root| draw(&root, title, groups, total, settled))
}

/// A chart of filled cells `z[j][i]` centred at `xs[i]`, `ys[j]` (a regular grid), coloured by
/// `color`, with labelled axes; the caller draws its lines on it.
#[allow(clippy::too_many_arguments)]
fn cell_chart<'a, DB: DrawingBackend>(
    root: &'a DrawingArea<DB, Shift>,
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
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(65)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(e)?;
    let (tx, ty) = (tick_decimals((x0, x1)), tick_decimals((y0, y1)));
    let fx = move |v: &f64| tick_label(*v, tx);
    let fy = move |v: &f64| tick_label(*v, ty);
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(labels.0)
        .y_desc(labels.1)
        .x_label_formatter(&fx)
        .y_label_formatter(&fy)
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

/// A colour bar in `area`: the ramp from `lo` (bottom) to `hi` (top) with `ticks` labelled,
/// then a legend of further `entries` below it.
fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    caption: &str,
    ramp_at: &dyn Fn(f64) -> RGBColor,
    ticks: &[(f64, String)],
    entries: &[(String, RGBColor)],
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let (top, bottom, x0, x1) = (40i32, 380i32, 10i32, 34i32);
    area.draw(&Text::new(
        caption.to_string(),
        (x0, 12),
        (FONT, 14).into_font().color(&BLACK),
    ))
    .map_err(e)?;
    let steps = 100;
    for k in 0..steps {
        let t = (k as f64 + 0.5) / steps as f64;
        let y = bottom - ((bottom - top) as f64 * (k + 1) as f64 / steps as f64) as i32;
        let y2 = bottom - ((bottom - top) as f64 * k as f64 / steps as f64) as i32;
        area.draw(&Rectangle::new([(x0, y), (x1, y2)], ramp_at(t).filled()))
            .map_err(e)?;
    }
    area.draw(&Rectangle::new(
        [(x0, top), (x1, bottom)],
        BLACK.stroke_width(1),
    ))
    .map_err(e)?;
    for (t, label) in ticks {
        let y = bottom - ((bottom - top) as f64 * t) as i32;
        area.draw(&PathElement::new(
            vec![(x1, y), (x1 + 5, y)],
            BLACK.stroke_width(1),
        ))
        .map_err(e)?;
        area.draw(&Text::new(
            label.clone(),
            (x1 + 8, y - 7),
            (FONT, 13).into_font().color(&BLACK),
        ))
        .map_err(e)?;
    }
    let mut y = bottom + 30;
    for (label, c) in entries {
        area.draw(&Rectangle::new([(x0, y - 7), (x1, y + 7)], c.filled()))
            .map_err(e)?;
        area.draw(&Rectangle::new(
            [(x0, y - 7), (x1, y + 7)],
            BLACK.stroke_width(1),
        ))
        .map_err(e)?;
        // Long labels wrap onto a second line.
        let mut line = String::new();
        let mut ly = y - 8;
        for word in label.split(' ') {
            if line.len() + word.len() > 18 && !line.is_empty() {
                area.draw(&Text::new(
                    line.clone(),
                    (x1 + 8, ly),
                    (FONT, 13).into_font().color(&BLACK),
                ))
                .map_err(e)?;
                line.clear();
                ly += 16;
            }
            if !line.is_empty() {
                line.push(' ');
            }
            line.push_str(word);
        }
        area.draw(&Text::new(
            line,
            (x1 + 8, ly),
            (FONT, 13).into_font().color(&BLACK),
        ))
        .map_err(e)?;
        y = ly + 30;
    }
    Ok(())
}

/// The labels of a log colour scale from `lo` to `hi`, at their position in `[0, 1]`: its powers
/// of ten, or where it spans less than two of them, the values 1, 2 and 5 times a power of ten.
fn log_ticks(lo: f64, hi: f64) -> Vec<(f64, String)> {
    let (a, b) = (lo.log10(), hi.log10());
    if !(a.is_finite() && b.is_finite()) || b <= a {
        return vec![(0.5, format!("{lo:.3}"))];
    }
    let at = |v: f64| (v.log10() - a) / (b - a);
    let powers: Vec<i32> = (a.ceil() as i32..=b.floor() as i32).collect();
    if powers.len() >= 2 {
        return powers
            .iter()
            .map(|&k| (at(10f64.powi(k)), format!("1e{k}")))
            .collect();
    }
    let mut out = Vec::new();
    for k in (a.floor() as i32)..=(b.ceil() as i32) {
        for m in [1.0, 2.0, 5.0] {
            let v = m * 10f64.powi(k);
            if v >= lo * (1.0 - 1e-12) && v <= hi * (1.0 + 1e-12) {
                out.push((at(v), tick_label(v, (-k).max(0) as usize)));
            }
        }
    }
    if out.len() < 2 {
        let d = tick_decimals((lo, hi)) + 1;
        out = vec![(0.0, tick_label(lo, d)), (1.0, tick_label(hi, d))];
    }
    out
}

/// A heat map of `z[j][i]` over `xs[i]`, `ys[j]` (cell centres on a regular grid): colour from
/// the smallest (dark blue) to the largest (yellow) value on a log scale, with its colour bar,
/// black where `None` (`missing` says what that means). A white line draws `y = x`.
pub fn heat_map(
    stem: &Path,
    title: &str,
    labels: (&str, &str),
    xs: &[f64],
    ys: &[f64],
    z: &[Vec<Option<f64>>],
    missing: &str,
) -> Result<(), FigureError> {
    if xs.is_empty() || ys.is_empty() {
        return Err(FigureError::new(stem, "an empty grid"));
    }
    let finite: Vec<f64> = z
        .iter()
        .flatten()
        .flatten()
        .copied()
        .filter(|v| *v > 0.0 && v.is_finite())
        .collect();
    let lo = finite.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (l0, l1) = (lo.ln(), hi.ln());
    let color = move |v: Option<f64>| match v {
        Some(v) if v > 0.0 && l1 > l0 => ramp((v.ln() - l0) / (l1 - l0)),
        Some(_) => ramp(0.0),
        None => BLACK,
    };
    let ticks = if finite.is_empty() {
        Vec::new()
    } else {
        log_ticks(lo, hi)
    };
    fn draw<DB: DrawingBackend>(
        root: &DrawingArea<DB, Shift>,
        title: &str,
        labels: (&str, &str),
        (xs, ys, z): Grid<'_>,
        color: &dyn Fn(Option<f64>) -> RGBColor,
        (ticks, missing): (&[(f64, String)], &str),
    ) -> Result<(), String> {
        let (plot, side) = frame(root, title, true)?;
        let mut chart = cell_chart(&plot, labels, xs, ys, z, color)?;
        let (a, b) = (xs[0].max(ys[0]), xs[xs.len() - 1].min(ys[ys.len() - 1]));
        chart
            .draw_series(LineSeries::new([(a, a), (b, b)], WHITE.stroke_width(2)))
            .map_err(|e| e.to_string())?;
        colour_bar(
            &side,
            "cost (45), log scale",
            &ramp,
            ticks,
            &[
                (missing.to_string(), BLACK),
                ("white line: heading gain = tracked gain".to_string(), WHITE),
            ],
        )
    }
    both!(stem, |root| draw(
        &root,
        title,
        labels,
        (xs, ys, z),
        &color,
        (&ticks, missing)
    ))
}

/// Box plots, one per group (its name, colour and `[p5, p25, median, p75, p95, worst]`): the box
/// from the 25th to the 75th percentile with the median, the whiskers to the 5th and 95th, and
/// the worst value as a dot; a group with a value that is not finite is left empty.
pub fn boxes(
    stem: &Path,
    title: &str,
    y_label: &str,
    groups: &[(String, RGBColor, [f64; 6])],
) -> Result<(), FigureError> {
    let stats: Vec<[f64; 6]> = groups.iter().map(|g| g.2).collect();
    let top = stats
        .iter()
        .map(|s| s[5])
        .filter(|v| v.is_finite())
        .fold(1e-9f64, f64::max)
        * 1.05;
    fn draw<DB: DrawingBackend>(
        root: &DrawingArea<DB, Shift>,
        title: &str,
        y_label: &str,
        groups: &[(String, RGBColor, [f64; 6])],
        stats: &[[f64; 6]],
        top: f64,
    ) -> Result<(), String> {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        let names: Vec<String> = groups.iter().map(|g| g.0.clone()).collect();
        let n = names.len() as f64;
        let (plot, _) = frame(root, title, false)?;
        let mut chart = ChartBuilder::on(&plot)
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(72)
            .build_cartesian_2d(-0.5..n - 0.5, 0.0..top)
            .map_err(e)?;
        let name_of = |x: &f64| {
            let i = x.round();
            if (x - i).abs() < 0.01 && i >= 0.0 && (i as usize) < names.len() {
                names[i as usize].clone()
            } else {
                String::new()
            }
        };
        let dy = tick_decimals((0.0, top));
        let fy = move |v: &f64| tick_label(*v, dy);
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(names.len())
            .x_label_formatter(&name_of)
            .y_label_formatter(&fy)
            .y_desc(y_label)
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .draw()
            .map_err(e)?;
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
/// from 0 (dark blue) to 1 (yellow) on a linear scale with its colour bar, red above 1
/// (unstable) and black where the loop has no steady motion, with the `ρ = 1` contour in white.
pub fn rho_map(
    stem: &Path,
    title: &str,
    labels: (&str, &str),
    xs: &[f64],
    ys: &[f64],
    z: &[Vec<Option<f64>>],
) -> Result<(), FigureError> {
    if xs.len() < 2 || ys.len() < 2 {
        return Err(FigureError::new(stem, "a map needs at least 2 × 2 cells"));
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
        let (plot, side) = frame(root, title, true)?;
        let mut chart = cell_chart(&plot, labels, xs, ys, z, color)?;
        for seg in lines {
            chart
                .draw_series(LineSeries::new(seg.iter().copied(), WHITE.stroke_width(3)))
                .map_err(|e| e.to_string())?;
        }
        let ticks: Vec<(f64, String)> = (0..=5)
            .map(|k| (k as f64 / 5.0, tick_label(k as f64 / 5.0, 1)))
            .collect();
        colour_bar(
            &side,
            "ρ (stable below 1)",
            &ramp,
            &ticks,
            &[
                ("red: ρ ≥ 1, unstable".to_string(), RGBColor(200, 40, 40)),
                ("black: no steady motion".to_string(), BLACK),
                ("white line: ρ = 1".to_string(), WHITE),
            ],
        )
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
