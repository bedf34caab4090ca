//! Line charts as PNG files (plotters, bitmap backend), with the font shipped in
//! `assets/fonts` so that no system font is needed.
//!
//! Two entry points: [`line_chart`], any number of named series of (x, y) points, solid or
//! dashed, optionally with vertical error bars, on linear or logarithmic axes; and
//! [`bar_chart`], labelled bars each spanning an x interval, with lines over them.

use anyhow::{anyhow, Context, Result};
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;
use std::sync::Once;

/// The font every chart uses (DejaVu Sans, license in `assets/fonts/LICENSE`).
const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
/// The family name the font is registered under.
const FAMILY: &str = "sans-serif";

/// Line colours, in series order (repeated past the end).
const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// Title, axis labels, scales and size of a chart.
#[derive(Debug, Clone, PartialEq)]
pub struct ChartSpec {
    /// Title above the plot.
    pub title: String,
    /// Label of the x axis.
    pub x_label: String,
    /// Label of the y axis.
    pub y_label: String,
    /// Logarithmic x axis (points with x <= 0 are left out).
    pub log_x: bool,
    /// Logarithmic y axis (points with y <= 0 are left out).
    pub log_y: bool,
    /// Fixed y range (e.g. `(0.0, 1.0)` for probabilities) instead of one fitted to the data.
    pub y_range: Option<(f64, f64)>,
    /// Image size in pixels (width, height).
    pub size: (u32, u32),
}

impl ChartSpec {
    /// Linear axes, 1000 x 600 pixels.
    pub fn new(title: &str, x_label: &str, y_label: &str) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            log_x: false,
            log_y: false,
            y_range: None,
            size: (1000, 600),
        }
    }

    /// The same with both axes logarithmic (or not).
    pub fn log_log(mut self, log: bool) -> Self {
        self.log_x = log;
        self.log_y = log;
        self
    }
}

/// One line of a chart.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend entry.
    pub name: String,
    /// Points, drawn in order.
    pub points: Vec<(f64, f64)>,
    /// Half-widths of vertical error bars, one per point (e.g. standard deviations).
    pub error_bars: Option<Vec<f64>>,
    /// Dashed instead of solid.
    pub dashed: bool,
}

impl Series {
    /// A solid line without error bars.
    pub fn line(name: &str, points: Vec<(f64, f64)>) -> Self {
        Self {
            name: name.into(),
            points,
            error_bars: None,
            dashed: false,
        }
    }
}

/// One bar of a [`bar_chart`]: spans `lo..hi` on x and rises from 0 to `value`, with `label`
/// written above it.
#[derive(Debug, Clone, PartialEq)]
pub struct Bar {
    /// Left edge.
    pub lo: f64,
    /// Right edge.
    pub hi: f64,
    /// Height.
    pub value: f64,
    /// Written above the bar (e.g. how many samples it holds).
    pub label: String,
}

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The font is compiled in and known to parse (the tests draw with it).
        if register_font_bytes().is_err() {
            log::error!("the shipped font could not be registered");
        }
    });
}

fn register_font_bytes() -> Result<()> {
    plotters::style::register_font(FAMILY, FontStyle::Normal, FONT)
        .map_err(|_| anyhow!("the shipped font assets/fonts/DejaVuSans.ttf does not parse"))
}

/// The range of the values, padded by 5% (linear) or a factor (log), never empty.
fn axis_range(values: impl Iterator<Item = f64>, log: bool) -> Option<(f64, f64)> {
    let (lo, hi) = values
        .filter(|v| v.is_finite() && (!log || *v > 0.0))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if lo > hi {
        return None;
    }
    Some(if log {
        let (lo, hi) = if lo == hi {
            (lo / 2.0, hi * 2.0)
        } else {
            (lo, hi)
        };
        (lo / 1.2, hi * 1.2)
    } else {
        let pad = if lo == hi {
            lo.abs().max(1.0) * 0.05
        } else {
            (hi - lo) * 0.05
        };
        (lo - pad, hi + pad)
    })
}

/// Draws `series` as a line chart into the PNG file `path`.
///
/// Points that cannot be shown (non-finite, or not positive on a log axis) are left out; an
/// error bar's lower end is clipped to the axis on a log scale.
pub fn line_chart(path: &Path, spec: &ChartSpec, series: &[Series]) -> Result<()> {
    register_font();
    let bars = |s: &Series, i: usize| s.error_bars.as_ref().map_or(0.0, |e| e[i]);
    for s in series {
        if let Some(e) = &s.error_bars {
            if e.len() != s.points.len() {
                return Err(anyhow!(
                    "series `{}`: {} error bars for {} points (need one per point)",
                    s.name,
                    e.len(),
                    s.points.len()
                ));
            }
        }
    }
    let xs = series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
    let ys = series.iter().flat_map(|s| {
        s.points
            .iter()
            .enumerate()
            .flat_map(move |(i, p)| [p.1 - bars(s, i), p.1 + bars(s, i)])
    });
    let (x0, x1) = axis_range(xs, spec.log_x).unwrap_or((1.0, 10.0));
    let (y0, y1) = match spec.y_range {
        Some((lo, hi)) if lo < hi && (!spec.log_y || lo > 0.0) => (lo, hi),
        Some((lo, hi)) => {
            return Err(anyhow!(
                "chart `{}`: y range {lo}..{hi} must be increasing (and positive on a log axis)",
                spec.title
            ))
        }
        None => axis_range(ys, spec.log_y).unwrap_or((1.0, 10.0)),
    };
    let root = BitMapBackend::new(path, spec.size).into_drawing_area();
    root.fill(&WHITE)
        .map_err(|e| anyhow!("{e}"))
        .with_context(|| format!("cannot draw {}", path.display()))?;
    let result = match (spec.log_x, spec.log_y) {
        (false, false) => draw(&root, spec, series, x0..x1, y0..y1),
        (true, false) => draw(&root, spec, series, (x0..x1).log_scale(), y0..y1),
        (false, true) => draw(&root, spec, series, x0..x1, (y0..y1).log_scale()),
        (true, true) => draw(
            &root,
            spec,
            series,
            (x0..x1).log_scale(),
            (y0..y1).log_scale(),
        ),
    };
    result
        .and_then(|()| root.present().map_err(|e| anyhow!("{e}")))
        .with_context(|| format!("cannot write the chart {}", path.display()))?;
    Ok(())
}

/// A tick label: up to 6 significant digits without trailing zeros, exponent form when tiny
/// or huge.
fn tick_label(v: &f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-4..1e6).contains(&a) {
        return format!("{v:.1e}");
    }
    let decimals = (5 - a.log10().floor().max(-5.0) as i32).max(0) as usize;
    let s = format!("{v:.decimals$}");
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    };
    if s == "-0" {
        "0".into()
    } else {
        s
    }
}

fn draw<X, Y>(
    root: &DrawingArea<BitMapBackend, Shift>,
    spec: &ChartSpec,
    series: &[Series],
    x: X,
    y: Y,
) -> Result<()>
where
    X: AsRangedCoord<Value = f64>,
    Y: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let mut chart = axes(root, spec, x, y)?;
    draw_lines(&mut chart, spec, series, 0)?;
    legend(&mut chart, SeriesLabelPosition::UpperRight)
}

/// A chart drawn on `DB` with the axes `X` and `Y`.
type Chart<'a, DB, X, Y> = ChartContext<
    'a,
    DB,
    Cartesian2d<<X as AsRangedCoord>::CoordDescType, <Y as AsRangedCoord>::CoordDescType>,
>;

/// The chart's axes with their ticks, grid and labels, and the title above.
fn axes<'a, DB: DrawingBackend, X, Y>(
    root: &'a DrawingArea<DB, Shift>,
    spec: &ChartSpec,
    x: X,
    y: Y,
) -> Result<Chart<'a, DB, X, Y>>
where
    X: AsRangedCoord<Value = f64>,
    Y: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let err = |e: DrawingAreaErrorKind<_>| anyhow!("{e}");
    let mut chart = ChartBuilder::on(root)
        .caption(&spec.title, (FAMILY, 24))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(x, y)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(&spec.x_label)
        .y_desc(&spec.y_label)
        .label_style((FAMILY, 14))
        .axis_desc_style((FAMILY, 16))
        .light_line_style(RGBColor(235, 235, 235))
        .x_label_formatter(&tick_label)
        .y_label_formatter(&tick_label)
        .draw()
        .map_err(err)?;
    Ok(chart)
}

/// The legend box, at `position`.
fn legend<'a, DB: DrawingBackend + 'a, X: Ranged, Y: Ranged>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    position: SeriesLabelPosition,
) -> Result<()> {
    chart
        .configure_series_labels()
        .label_font((FAMILY, 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(position)
        .draw()
        .map_err(|e| anyhow!("{e}"))
}

/// Draws `series` (colours from `first_colour` on in [`PALETTE`]) with their error bars and
/// legend entries.
fn draw_lines<'a, DB: DrawingBackend + 'a, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    spec: &ChartSpec,
    series: &[Series],
    first_colour: usize,
) -> Result<()>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let err = |e: DrawingAreaErrorKind<_>| anyhow!("{e}");
    let visible = |&(x, y): &(f64, f64)| {
        x.is_finite() && y.is_finite() && (!spec.log_x || x > 0.0) && (!spec.log_y || y > 0.0)
    };
    for (i, s) in series.iter().enumerate() {
        let color = PALETTE[(first_colour + i) % PALETTE.len()];
        let style = ShapeStyle::from(&color).stroke_width(2);
        let pts: Vec<(f64, f64)> = s.points.iter().copied().filter(visible).collect();
        let anno = if s.dashed {
            chart
                .draw_series(DashedLineSeries::new(pts, 8, 5, style))
                .map_err(err)?
        } else {
            chart
                .draw_series(LineSeries::new(pts, style))
                .map_err(err)?
        };
        anno.label(s.name.as_str())
            .legend(move |(lx, ly)| PathElement::new(vec![(lx, ly), (lx + 20, ly)], style));
        if let Some(e) = &s.error_bars {
            let floor = if spec.log_y {
                f64::MIN_POSITIVE
            } else {
                f64::NEG_INFINITY
            };
            let bars = s
                .points
                .iter()
                .zip(e)
                .filter(|(p, _)| visible(p))
                .map(|(&(x, y), &h)| {
                    ErrorBar::new_vertical(x, (y - h).max(floor), y, y + h, style, 8)
                });
            chart.draw_series(bars).map_err(err)?;
        }
    }
    Ok(())
}

/// Draws `bars` (named `name` in the legend, each labelled above) and `lines` over them as a
/// chart on linear axes into the PNG file `path`; x spans `x_range`, y `spec.y_range` or one
/// fitted to the bars and lines.
pub fn bar_chart(
    path: &Path,
    spec: &ChartSpec,
    name: &str,
    bars: &[Bar],
    lines: &[Series],
    x_range: (f64, f64),
) -> Result<()> {
    register_font();
    let ys = bars
        .iter()
        .flat_map(|b| [0.0, b.value])
        .chain(lines.iter().flat_map(|s| s.points.iter().map(|p| p.1)));
    let (y0, y1) = match spec.y_range {
        Some((lo, hi)) if lo < hi => (lo, hi),
        Some((lo, hi)) => {
            return Err(anyhow!(
                "chart `{}`: y range {lo}..{hi} must be increasing",
                spec.title
            ))
        }
        None => axis_range(ys, false).unwrap_or((0.0, 1.0)),
    };
    let (x0, x1) = x_range;
    let root = BitMapBackend::new(path, spec.size).into_drawing_area();
    let drawn =
        (|| {
            let err = |e: DrawingAreaErrorKind<_>| anyhow!("{e}");
            root.fill(&WHITE).map_err(err)?;
            let mut chart = axes(&root, spec, x0..x1, y0..y1)?;
            let colour = PALETTE[0];
            let fill = colour.mix(0.55).filled();
            let shown: Vec<&Bar> = bars
                .iter()
                .filter(|b| b.lo.is_finite() && b.hi.is_finite() && b.value.is_finite())
                .collect();
            chart
                .draw_series(
                    shown
                        .iter()
                        .map(|b| Rectangle::new([(b.lo, 0.0), (b.hi, b.value)], fill)),
                )
                .map_err(err)?
                .label(name)
                .legend(move |(lx, ly)| Rectangle::new([(lx, ly - 6), (lx + 20, ly + 6)], fill));
            chart
                .draw_series(shown.iter().map(|b| {
                    Rectangle::new([(b.lo, 0.0), (b.hi, b.value)], colour.stroke_width(1))
                }))
                .map_err(err)?;
            let above =
                TextStyle::from((FAMILY, 13).into_font()).pos(Pos::new(HPos::Center, VPos::Bottom));
            chart
                .draw_series(shown.iter().map(|b| {
                    Text::new(
                        b.label.clone(),
                        ((b.lo + b.hi) / 2.0, b.value),
                        above.clone(),
                    )
                }))
                .map_err(err)?;
            draw_lines(&mut chart, spec, lines, 1)?;
            legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
            root.present().map_err(err)
        })();
    drawn.with_context(|| format!("cannot draw the chart {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_are_short() {
        assert_eq!(tick_label(&100.0), "100");
        assert_eq!(tick_label(&0.05), "0.05");
        assert_eq!(tick_label(&-0.15), "-0.15");
        assert_eq!(tick_label(&0.0), "0");
        assert_eq!(tick_label(&1e-5), "1.0e-5");
    }

    #[test]
    fn draws_log_and_linear_charts_with_error_bars() {
        let dir = std::env::temp_dir().join(format!("stork-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let pts: Vec<(f64, f64)> = (1..50).map(|i| (i as f64, 1.0 / i as f64)).collect();
        let mut bars = Series::line("with bars", pts.clone());
        bars.error_bars = Some(vec![0.01; pts.len()]);
        let mut dashed = Series::line("dashed", pts.iter().map(|p| (p.0, p.1 * 2.0)).collect());
        dashed.dashed = true;
        for log in [false, true] {
            let path = dir.join(format!("chart-{log}.png"));
            let spec = ChartSpec::new("test", "x", "y").log_log(log);
            line_chart(&path, &spec, &[bars.clone(), dashed.clone()]).unwrap();
            let bytes = std::fs::read(&path).unwrap();
            assert_eq!(&bytes[1..4], b"PNG");
        }
        let mut fixed = ChartSpec::new("posterior", "step", "p");
        fixed.y_range = Some((0.0, 1.0));
        line_chart(&dir.join("fixed.png"), &fixed, &[dashed.clone()]).unwrap();
        fixed.y_range = Some((1.0, 0.0));
        let e = line_chart(&dir.join("fixed.png"), &fixed, &[dashed.clone()]);
        assert!(e.unwrap_err().to_string().contains("must be increasing"));
        let mut bad = bars.clone();
        bad.error_bars = Some(vec![0.1]);
        let e = line_chart(&dir.join("bad.png"), &ChartSpec::new("t", "x", "y"), &[bad]);
        assert!(e
            .unwrap_err()
            .to_string()
            .contains("1 error bars for 49 points"));
    }
}
