//! PNG plots for reports: line plots, stacked line plots sharing a time
//! axis, and grouped bar charts.
//!
//! Text uses DejaVu Sans, embedded in the binary (`assets/DejaVuSans.ttf`,
//! licence beside it), so plots look the same on every machine and need no
//! system fonts. Axis ranges come from the data with a margin; non-finite
//! points are left out (a line breaks at them), and empty or constant series
//! still give a readable plot.

use std::io::BufWriter;
use std::ops::Range;
use std::path::Path;
use std::sync::OnceLock;

use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::FontStyle;

use super::LogError;

/// The embedded font, registered as plotters' "sans-serif".
const FONT_TTF: &[u8] = include_bytes!("assets/DejaVuSans.ttf");
const FONT: &str = "sans-serif";

/// Distinct line colours (the Tableau 10 palette), used in order.
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// Smallest and largest accepted image side [px].
const MIN_SIDE_PX: u32 = 200;
const MAX_SIDE_PX: u32 = 8192;

/// Line width [px].
const LINE_WIDTH_PX: u32 = 2;

/// One line of a plot. Points with a non-finite coordinate are skipped and
/// break the line; `xs` and `ys` are paired up to the shorter one.
#[derive(Debug, Clone, Copy)]
pub struct Series<'a> {
    /// Legend text.
    pub name: &'a str,
    pub xs: &'a [f64],
    pub ys: &'a [f64],
    /// Dashed, e.g. for references and bounds.
    pub dashed: bool,
}

/// One panel of [`stacked_line_plots`].
#[derive(Debug, Clone)]
pub struct Panel<'a> {
    pub title: &'a str,
    pub y_label: &'a str,
    pub series: Vec<Series<'a>>,
}

/// Draws `series` on one pair of axes and writes the PNG to `path`.
pub fn line_plot(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    size: (u32, u32),
) -> Result<(), LogError> {
    let fail = plot_error(path, title);
    render_png(path, title, size, |root| {
        let root = root.titled(title, (FONT, 24)).map_err(|e| e.to_string())?;
        let x_range = padded_range(
            series.iter().flat_map(|s| finite_points(s).map(|(x, _)| x)),
            0.0,
        );
        let axes = LineAxes {
            caption: None,
            x_label,
            y_label,
            x_range,
            y_label_width: None,
            show_x_labels: true,
        };
        draw_lines(&root, &axes, series)
    })
    .map_err(fail)
}

/// Draws `panels` stacked vertically, sharing one x range (the union of
/// the panels' data) labelled "time [s]" on the bottom panel.
pub fn stacked_line_plots(
    path: &Path,
    title: &str,
    panels: &[Panel],
    size: (u32, u32),
) -> Result<(), LogError> {
    let fail = plot_error(path, title);
    if panels.is_empty() {
        return Err(fail("no panels to draw".to_string()));
    }
    render_png(path, title, size, |root| {
        let root = root.titled(title, (FONT, 24)).map_err(|e| e.to_string())?;
        let x_range = padded_range(
            panels
                .iter()
                .flat_map(|p| p.series.iter())
                .flat_map(|s| finite_points(s).map(|(x, _)| x)),
            0.0,
        );
        // One y-label width for all panels, so their x axes line up.
        let y_label_width = panels
            .iter()
            .map(|p| label_area_width(&y_range_of(&p.series)))
            .max()
            .unwrap_or(60);
        let areas = root.split_evenly((panels.len(), 1));
        for (i, (panel, area)) in panels.iter().zip(&areas).enumerate() {
            let bottom = i + 1 == panels.len();
            let axes = LineAxes {
                caption: Some(panel.title),
                x_label: if bottom { "time [s]" } else { "" },
                y_label: panel.y_label,
                x_range: x_range.clone(),
                y_label_width: Some(y_label_width),
                show_x_labels: bottom,
            };
            draw_lines(area, &axes, &panel.series)?;
        }
        Ok(())
    })
    .map_err(fail)
}

/// Draws a grouped bar chart: one group of bars per entry of `groups`
/// (e.g. controllers), one bar per entry of `bars` in each group (e.g.
/// energy terms), `bars[k].1[g]` being the value of bar `k` in group `g`.
/// Non-finite values leave their bar out.
pub fn bar_chart(
    path: &Path,
    title: &str,
    y_label: &str,
    groups: &[&str],
    bars: &[(&str, Vec<f64>)],
    size: (u32, u32),
) -> Result<(), LogError> {
    let fail = plot_error(path, title);
    if groups.is_empty() || bars.is_empty() {
        return Err(fail(format!(
            "{} groups and {} bars: need at least one of each",
            groups.len(),
            bars.len()
        )));
    }
    if let Some((name, values)) = bars.iter().find(|(_, v)| v.len() != groups.len()) {
        return Err(fail(format!(
            "bar '{name}' has {} values for {} groups",
            values.len(),
            groups.len()
        )));
    }
    render_png(path, title, size, |full| {
        let root = full.titled(title, (FONT, 24)).map_err(|e| e.to_string())?;
        // Bars start at 0, so 0 is always inside the y range.
        let values = bars
            .iter()
            .flat_map(|(_, v)| v.iter().copied())
            .filter(|v| v.is_finite());
        let y_range = padded_range(values.chain([0.0]), 0.05);
        // Group g spans [g, g + 1] on x; its name is written under g + 0.5.
        let group_count = groups.len() as f64;
        let mut chart = ChartBuilder::on(&root)
            .margin(12)
            .margin_right(24)
            .x_label_area_size(40)
            .y_label_area_size(label_area_width(&y_range))
            .build_cartesian_2d(0.0..group_count, y_range.clone())
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(0)
            .y_desc(y_label)
            .y_label_formatter(&|y| tick_label(*y, &y_range))
            .axis_desc_style((FONT, 18))
            .label_style((FONT, 15))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(|e| e.to_string())?;
        // Group names under the x axis, centred on their group.
        let name_style = TextStyle::from((FONT, 16).into_font())
            .color(&BLACK)
            .pos(Pos::new(HPos::Center, VPos::Top));
        for (g, name) in groups.iter().enumerate() {
            let (x_px, y_px) = chart.backend_coord(&(g as f64 + 0.5, y_range.start));
            full.draw(&Text::new(
                name.to_string(),
                (x_px, y_px + 8),
                name_style.clone(),
            ))
            .map_err(|e| e.to_string())?;
        }
        // Bars: 80 % of each group's width, split evenly between the bars.
        let bar_width = 0.8 / bars.len() as f64;
        for (k, (name, values)) in bars.iter().enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            let rects = values
                .iter()
                .enumerate()
                .filter(|(_, v)| v.is_finite())
                .map(move |(g, &v)| {
                    let left = g as f64 + 0.1 + k as f64 * bar_width;
                    Rectangle::new([(left, 0.0), (left + bar_width * 0.92, v)], color.filled())
                });
            chart
                .draw_series(rects)
                .map_err(|e| e.to_string())?
                .label(*name)
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 6), (x + 14, y + 6)], color.filled())
                });
        }
        // The zero line.
        chart
            .draw_series(LineSeries::new(
                [(0.0, 0.0), (group_count, 0.0)],
                BLACK.stroke_width(1),
            ))
            .map_err(|e| e.to_string())?;
        // The legend goes where it hides the least: sample each bar along its height.
        let samples = bars.iter().enumerate().flat_map(|(k, (_, values))| {
            values
                .iter()
                .enumerate()
                .filter(|(_, v)| v.is_finite())
                .flat_map(move |(g, &v)| {
                    let x = g as f64 + 0.1 + (k as f64 + 0.5) * bar_width;
                    (0..=10).map(move |i| (x, v * i as f64 / 10.0))
                })
        });
        let names: Vec<&str> = bars.iter().map(|(name, _)| *name).collect();
        let corner = legend_corner(
            samples,
            &(0.0..group_count),
            &y_range,
            &names,
            chart.plotting_area().dim_in_pixel(),
        );
        draw_legend(&mut chart, corner)
    })
    .map_err(fail)
}

/// How one chart of line series is framed.
struct LineAxes<'a> {
    /// Title above the chart (a panel title; the image title is drawn apart).
    caption: Option<&'a str>,
    /// Empty for none.
    x_label: &'a str,
    y_label: &'a str,
    x_range: Range<f64>,
    /// Width of the y tick-label area [px]; `None`: from this chart's range.
    y_label_width: Option<u32>,
    show_x_labels: bool,
}

/// The y range of `series` with a 5 % margin.
fn y_range_of(series: &[Series]) -> Range<f64> {
    padded_range(
        series.iter().flat_map(|s| finite_points(s).map(|(_, y)| y)),
        0.05,
    )
}

/// Draws line series on one chart in `area`.
fn draw_lines(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    axes: &LineAxes,
    series: &[Series],
) -> Result<(), String> {
    let LineAxes {
        caption,
        x_label,
        y_label,
        ref x_range,
        y_label_width,
        show_x_labels,
    } = *axes;
    let y_range = y_range_of(series);
    let mut builder = ChartBuilder::on(area);
    builder
        .margin(10)
        // Room for the last x tick label, centred on the right edge.
        .margin_right(28)
        .x_label_area_size(if x_label.is_empty() { 28 } else { 44 })
        .y_label_area_size(y_label_width.unwrap_or_else(|| label_area_width(&y_range)));
    if let Some(caption) = caption {
        builder.caption(caption, (FONT, 18));
    }
    let mut chart = builder
        .build_cartesian_2d(x_range.clone(), y_range.clone())
        .map_err(|e| e.to_string())?;
    // At most one tick label per 60 px across and 30 px up.
    let (plot_w, plot_h) = chart.plotting_area().dim_in_pixel();
    let mut mesh = chart.configure_mesh();
    mesh.x_labels((plot_w / 60).clamp(4, 12) as usize)
        .y_labels((plot_h / 30).clamp(4, 12) as usize)
        .x_desc(x_label)
        .y_desc(y_label)
        .axis_desc_style((FONT, 17))
        .label_style((FONT, 14))
        .light_line_style(RGBColor(235, 235, 235));
    let x_ticks = |x: &f64| {
        if show_x_labels {
            tick_label(*x, x_range)
        } else {
            String::new()
        }
    };
    let y_ticks = |y: &f64| tick_label(*y, &y_range);
    mesh.x_label_formatter(&x_ticks).y_label_formatter(&y_ticks);
    mesh.draw().map_err(|e| e.to_string())?;

    for (k, s) in series.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        let style = color.stroke_width(LINE_WIDTH_PX);
        // One drawn segment per run of finite points; the legend entry is
        // attached once, to the first (possibly empty) segment.
        let mut segments = finite_segments(s);
        if segments.is_empty() {
            segments.push(Vec::new());
        }
        for (i, segment) in segments.into_iter().enumerate() {
            let annotation = if s.dashed {
                chart.draw_series(DashedLineSeries::new(segment, 10, 6, style))
            } else {
                chart.draw_series(LineSeries::new(segment, style))
            }
            .map_err(|e| e.to_string())?;
            if i == 0 {
                let entry = annotation.label(s.name);
                if s.dashed {
                    entry.legend(move |(x, y)| {
                        DashedPathElement::new(vec![(x, y), (x + 22, y)], 6, 4, style)
                    });
                } else {
                    entry.legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], style));
                }
            }
        }
    }
    if !series.is_empty() {
        let names: Vec<&str> = series.iter().map(|s| s.name).collect();
        let points = series.iter().flat_map(|s| finite_points(s));
        let corner = legend_corner(
            points,
            x_range,
            &y_range,
            &names,
            chart.plotting_area().dim_in_pixel(),
        );
        draw_legend(&mut chart, corner)?;
    }
    Ok(())
}

/// The corner of the plotting area (`plot_px` pixels) where a legend of
/// `names` covers the fewest of `points`; upper right on a tie.
fn legend_corner(
    points: impl Iterator<Item = (f64, f64)>,
    x_range: &Range<f64>,
    y_range: &Range<f64>,
    names: &[&str],
    (width_px, height_px): (u32, u32),
) -> SeriesLabelPosition {
    // Legend size as a fraction of the plotting area (14 px text, 20 px rows).
    let longest = names.iter().map(|n| n.chars().count()).max().unwrap_or(0);
    let box_w = ((longest as f64 * 8.0 + 60.0) / f64::from(width_px.max(1))).min(1.0);
    let box_h = ((names.len() as f64 * 20.0 + 20.0) / f64::from(height_px.max(1))).min(1.0);
    let (x_span, y_span) = (x_range.end - x_range.start, y_range.end - y_range.start);
    // Points covered in each corner: upper right, upper left, lower right, lower left.
    let mut covered = [0_usize; 4];
    for (x, y) in points {
        let u = (x - x_range.start) / x_span;
        let v = (y - y_range.start) / y_span;
        let (right, left, upper, lower) = (u > 1.0 - box_w, u < box_w, v > 1.0 - box_h, v < box_h);
        covered[0] += usize::from(right && upper);
        covered[1] += usize::from(left && upper);
        covered[2] += usize::from(right && lower);
        covered[3] += usize::from(left && lower);
    }
    let best = (0..4).min_by_key(|&i| covered[i]).unwrap_or(0);
    [
        SeriesLabelPosition::UpperRight,
        SeriesLabelPosition::UpperLeft,
        SeriesLabelPosition::LowerRight,
        SeriesLabelPosition::LowerLeft,
    ][best]
        .clone()
}

fn draw_legend<'a, 'b: 'a, X, Y>(
    chart: &mut ChartContext<'a, BitMapBackend<'b>, Cartesian2d<X, Y>>,
    position: SeriesLabelPosition,
) -> Result<(), String>
where
    X: Ranged,
    Y: Ranged,
{
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(160, 160, 160))
        .label_font((FONT, 14))
        .draw()
        .map_err(|e| e.to_string())
}

/// Renders into an RGB buffer with `draw`, then encodes it as PNG at `path`.
fn render_png(
    path: &Path,
    title: &str,
    (width, height): (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend, plotters::coord::Shift>) -> Result<(), String>,
) -> Result<(), String> {
    register_font()?;
    for side in [width, height] {
        if !(MIN_SIDE_PX..=MAX_SIDE_PX).contains(&side) {
            return Err(format!(
                "size {width}x{height} px: each side must be in {MIN_SIDE_PX}..={MAX_SIDE_PX}"
            ));
        }
    }
    let mut rgb = vec![0_u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        draw(&root)?;
        root.present().map_err(|e| e.to_string())?;
    }
    write_png(path, &rgb, width, height).map_err(|e| format!("writing '{title}' as PNG: {e}"))
}

/// Encodes 8-bit RGB pixels as a PNG file, through the output layer (a
/// temporary file renamed onto `path`; never through a link to an input).
fn write_png(path: &Path, rgb: &[u8], width: u32, height: u32) -> Result<(), String> {
    let mut out = crate::output::AtomicFile::create(path).map_err(|e| e.to_string())?;
    {
        let mut encoder = png::Encoder::new(BufWriter::new(out.file()), width, height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().map_err(|e| e.to_string())?;
        writer.write_image_data(rgb).map_err(|e| e.to_string())?;
        writer.finish().map_err(|e| e.to_string())?;
    }
    out.commit().map(|_| ()).map_err(|e| e.to_string())
}

/// Registers the embedded font once per process.
fn register_font() -> Result<(), String> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font(FONT, FontStyle::Normal, FONT_TTF)
                .map_err(|_| "the embedded DejaVuSans.ttf is not a valid font".to_string())
        })
        .clone()
}

/// The points of `s` whose coordinates are both finite.
fn finite_points<'a>(s: &Series<'a>) -> impl Iterator<Item = (f64, f64)> + 'a {
    s.xs.iter()
        .zip(s.ys)
        .map(|(&x, &y)| (x, y))
        .filter(|(x, y)| x.is_finite() && y.is_finite())
}

/// Runs of consecutive finite points of `s`.
fn finite_segments(s: &Series) -> Vec<Vec<(f64, f64)>> {
    let mut segments = Vec::new();
    let mut current = Vec::new();
    for (&x, &y) in s.xs.iter().zip(s.ys) {
        if x.is_finite() && y.is_finite() {
            current.push((x, y));
        } else if !current.is_empty() {
            segments.push(std::mem::take(&mut current));
        }
    }
    if !current.is_empty() {
        segments.push(current);
    }
    segments
}

/// `[min, max]` of `values` widened by `margin` of the span on each side;
/// a constant gets ±5 % of its size (or ±0.5 around 0), nothing gives 0..1.
fn padded_range(values: impl Iterator<Item = f64>, margin: f64) -> Range<f64> {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !(lo.is_finite() && hi.is_finite()) {
        return 0.0..1.0;
    }
    let span = hi - lo;
    if span <= f64::EPSILON * lo.abs().max(hi.abs()).max(f64::MIN_POSITIVE) {
        let pad = if lo.abs() > 0.0 { 0.05 * lo.abs() } else { 0.5 };
        return (lo - pad)..(hi + pad);
    }
    (lo - margin * span)..(hi + margin * span)
}

/// A tick label with as many decimals as the tick spacing of `range` needs
/// (about 8 ticks), scientific for very large or very small values, and
/// "0" rather than "-0.0" at zero.
fn tick_label(value: f64, range: &Range<f64>) -> String {
    let span = (range.end - range.start).abs();
    let magnitude = range.start.abs().max(range.end.abs());
    if !(span > 0.0 && span.is_finite()) {
        return format!("{value}");
    }
    // Snap rounding noise at zero.
    let value = if value.abs() < span * 1e-9 {
        0.0
    } else {
        value
    };
    let decimals = (-(span / 8.0).log10().floor()).max(0.0) as usize;
    if magnitude >= 1e6 || decimals > 5 {
        return format!("{value:.2e}");
    }
    format!("{value:.decimals$}")
}

/// Width of the y tick-label area [px], from the widest likely label.
fn label_area_width(range: &Range<f64>) -> u32 {
    let widest = [range.start, range.end]
        .iter()
        .map(|v| tick_label(*v, range).len())
        .max()
        .unwrap_or(4);
    // ~9 px per character at 14 px plus room for the axis description.
    (widest as u32 * 9 + 40).clamp(60, 140)
}

/// The error of a failed plot, naming file and title.
fn plot_error<'a>(path: &'a Path, title: &'a str) -> impl Fn(String) -> LogError + 'a {
    move |message| LogError::Plot {
        path: path.to_path_buf(),
        title: title.to_string(),
        message,
    }
}
