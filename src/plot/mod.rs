//! Pictures of results, in pure Rust (plotters; SVG or PNG, no system libraries).
//!
//! Every figure is a value that implements [`Figure`]; [`save`] writes it as SVG or PNG by the
//! file's extension, [`svg_string`] returns its SVG text (the driver's card embeds one). The text
//! is laid out, and in PNG drawn, with DejaVu Sans, which is compiled into the binary
//! (`assets/fonts/`, with its licence) and registered with plotters before the first figure.
//!
//! - [`lap`]: one lap's trace against distance (speed, current, voltage, SOC, gear and motor
//!   speed over the elevation profile, corners marked), and the card's target-speed strip.
//! - [`convergence`]: a search's best race time (and lower bound) against evaluations.
//! - [`compare`]: strategies side by side, and race time against energy (Pareto front).
//! - [`cycle`]: an L7 driving cycle: target and actual speed, SOC and pitch against time.

pub mod assess;
pub mod calibration;
pub mod compare;
pub mod convergence;
pub mod cycle;
pub mod lap;
pub mod sensitivity;
pub mod stroke;

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::files::{WriteError, write_atomic};

/// DejaVu Sans (Bitstream Vera and Arev licences: `assets/fonts/LICENSE-DejaVu.txt`).
static FONT_TTF: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// The family name the font is registered under (and that SVG text asks for).
pub const FONT_FAMILY: &str = "sans-serif";

/// Why a picture could not be made.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The embedded font could not be parsed (a broken build).
    #[error("the embedded font cannot be read")]
    Font,
    /// The file name does not say SVG or PNG.
    #[error("{path}: unknown picture format (the name must end in .svg or .png)")]
    Format {
        /// The path.
        path: PathBuf,
    },
    /// Plotters failed to draw.
    #[error("{path}: cannot draw: {message}")]
    Draw {
        /// The picture's path (`<memory>` for SVG text).
        path: PathBuf,
        /// What plotters said.
        message: String,
    },
    /// The data cannot be drawn (empty, or not a number).
    #[error("{0}")]
    Data(String),
    /// An input file could not be read.
    #[error("{path}: {message}")]
    Read {
        /// The path.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The picture could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// A drawing failure inside a figure (the path is added by [`save`]).
#[derive(Debug, Clone, PartialEq)]
pub struct DrawError(pub String);

impl From<String> for DrawError {
    fn from(s: String) -> Self {
        DrawError(s)
    }
}

/// Turns plotters' drawing errors into [`DrawError`].
pub(crate) trait Drawn<T> {
    /// The result with plotters' error as text.
    fn drawn(self) -> Result<T, DrawError>;
}

impl<T, E: std::error::Error + Send + Sync> Drawn<T> for Result<T, DrawingAreaErrorKind<E>> {
    fn drawn(self) -> Result<T, DrawError> {
        self.map_err(|e| DrawError(e.to_string()))
    }
}

/// The picture formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageFormat {
    /// Scalable vector graphics (text stays text).
    Svg,
    /// A bitmap.
    Png,
}

impl ImageFormat {
    /// The file extension, without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            ImageFormat::Svg => "svg",
            ImageFormat::Png => "png",
        }
    }

    /// The format a path's extension names.
    pub fn of(path: &Path) -> Option<Self> {
        match path.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "svg" => Some(ImageFormat::Svg),
            "png" => Some(ImageFormat::Png),
            _ => None,
        }
    }
}

/// The picture that goes next to a data file: `attack1_trace.csv` → `attack1_trace.svg`.
pub fn picture_path(data: &Path, format: ImageFormat) -> PathBuf {
    data.with_extension(format.extension())
}

/// A figure: its size and how to draw it on any plotters backend.
pub trait Figure {
    /// Width and height, px (SVG user units).
    fn size_px(&self) -> (u32, u32);
    /// Draws the figure on `root` (already filled white).
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), DrawError>;
}

/// Registers the embedded font with plotters, once.
fn ensure_font() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, FONT_TTF).is_ok()
    });
    if ok { Ok(()) } else { Err(PlotError::Font) }
}

fn draw_on<DB: DrawingBackend, F: Figure>(
    fig: &F,
    root: DrawingArea<DB, Shift>,
) -> Result<(), DrawError> {
    root.fill(&WHITE).drawn()?;
    fig.draw(&root)?;
    root.present().drawn()
}

/// The figure as SVG text.
pub fn svg_string(fig: &impl Figure) -> Result<String, PlotError> {
    ensure_font()?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, fig.size_px()).into_drawing_area();
        draw_on(fig, root).map_err(|e| PlotError::Draw {
            path: PathBuf::from("<memory>"),
            message: e.0,
        })?;
    }
    Ok(svg)
}

/// Writes the figure to `path`, as SVG or PNG by its extension (atomically: a temporary file in
/// the same folder, then a rename).
pub fn save(fig: &impl Figure, path: &Path) -> Result<(), PlotError> {
    match ImageFormat::of(path) {
        Some(ImageFormat::Svg) => write_atomic(path, svg_string(fig)?.as_bytes())?,
        Some(ImageFormat::Png) => {
            ensure_font()?;
            // The encoder picks the format by the extension: keep `.png` last.
            let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("plot");
            let tmp = path.with_file_name(format!(".{stem}.tmp.png"));
            // Wide lines without plotters' mitred polygon (see `stroke`).
            let root =
                stroke::RoundJoins(BitMapBackend::new(&tmp, fig.size_px())).into_drawing_area();
            draw_on(fig, root).map_err(|e| PlotError::Draw {
                path: path.to_path_buf(),
                message: e.0,
            })?;
            std::fs::rename(&tmp, path).map_err(|source| WriteError::Io {
                path: path.to_path_buf(),
                source,
            })?;
        }
        None => {
            return Err(PlotError::Format {
                path: path.to_path_buf(),
            });
        }
    }
    Ok(())
}

/// Colours of the series, shared by every figure (tests find series by them).
pub mod palette {
    use plotters::style::RGBColor;

    /// Actual speed.
    pub const ACTUAL: RGBColor = RGBColor(31, 119, 180);
    /// Target speed.
    pub const TARGET: RGBColor = RGBColor(214, 39, 40);
    /// Battery current.
    pub const BATTERY: RGBColor = RGBColor(44, 160, 44);
    /// Motor current.
    pub const MOTOR: RGBColor = RGBColor(255, 127, 14);
    /// Battery voltage.
    pub const VOLTAGE: RGBColor = RGBColor(148, 103, 189);
    /// State of charge.
    pub const SOC: RGBColor = RGBColor(23, 190, 207);
    /// Gear.
    pub const GEAR: RGBColor = RGBColor(60, 60, 60);
    /// Motor speed.
    pub const RPM: RGBColor = RGBColor(140, 86, 75);
    /// Pitch.
    pub const PITCH: RGBColor = RGBColor(188, 189, 34);
    /// Elevation (filled, light).
    pub const ELEVATION: RGBColor = RGBColor(190, 190, 190);
    /// Limits and references (breaker rating, lower bound).
    pub const LIMIT: RGBColor = RGBColor(100, 100, 100);
    /// Lower bound.
    pub const BOUND: RGBColor = RGBColor(44, 160, 44);
    /// Search results.
    pub const SEARCH: RGBColor = RGBColor(31, 119, 180);
    /// Corner markers.
    pub const CORNER: RGBColor = RGBColor(170, 170, 170);
    /// One colour per attack.
    pub const ATTACKS: [RGBColor; 3] = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
    ];
}

/// Width and height of `text` at `size_px` in the figures' font, px (as the layout measures it).
pub fn text_size_px(text: &str, size_px: f64) -> Result<(u32, u32), PlotError> {
    ensure_font()?;
    font(size_px)
        .font
        .box_size(text)
        .map_err(|e| PlotError::Data(format!("cannot measure {text:?}: {e}")))
}

/// The text style of the figures at `size_px`.
pub(crate) fn font(size_px: f64) -> TextStyle<'static> {
    TextStyle::from((FONT_FAMILY, size_px).into_font()).color(&BLACK)
}

/// The text style at `size_px`, anchored at its left (or `h`) edge and vertical centre (or `v`).
pub(crate) fn anchored(size_px: f64, h: HPos, v: VPos) -> TextStyle<'static> {
    font(size_px).pos(Pos::new(h, v))
}

/// Draws `text` with its left edge and vertical centre at `at` (pixels of `area`).
pub(crate) fn left_text<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: &str,
    at: (i32, i32),
    size_px: f64,
) -> Result<(), DrawError> {
    area.draw(&Text::new(
        text.to_string(),
        at,
        anchored(size_px, HPos::Left, VPos::Center),
    ))
    .drawn()
}

/// Splits a strip of `height_px` off the top of `root`, writes `title` in it from `left_px`,
/// and returns the rest.
pub(crate) fn title_strip<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    height_px: u32,
    title: &str,
    left_px: i32,
) -> Result<DrawingArea<DB, Shift>, DrawError> {
    let (head, rest) = root.split_vertically(height_px);
    left_text(&head, title, (left_px, height_px as i32 / 2), 19.0)?;
    Ok(rest)
}

/// A panel's chart type: f64 on both axes.
pub(crate) type XY = Cartesian2d<RangedCoordf64, RangedCoordf64>;

/// Layout of a panel in a stack that shares its x axis: the same label areas everywhere, so
/// that the plotting areas line up.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PanelLayout {
    /// Left label area, px.
    pub left_px: u32,
    /// Right label area, px.
    pub right_px: u32,
    /// Bottom label area, px.
    pub bottom_px: u32,
}

/// A chart on `area` with a header strip (title and legend) above it.
pub(crate) struct Panel<'t> {
    /// Title at the left of the header.
    pub title: &'t str,
    /// Legend entries: label, colour, dashed.
    pub legend: &'t [(&'t str, RGBColor, bool)],
    /// y-axis description (with its unit).
    pub y_desc: &'t str,
    /// x-axis description, if this panel shows it.
    pub x_desc: Option<&'t str>,
}

/// The layout of a figure of one panel: room for the y labels left, the x labels and their
/// description below.
pub(crate) const SINGLE: PanelLayout = PanelLayout {
    left_px: 90,
    right_px: 30,
    bottom_px: 56,
};

/// Points per series: the lowest and highest value of about each pixel column.
pub(crate) const BUCKETS: usize = 1200;

/// Draws the series `(x, y)`, decimated to [`BUCKETS`] and clipped to the chart's ranges, solid
/// or dashed.
pub(crate) fn line<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, XY>,
    x: &[f64],
    y: &[f64],
    colour: RGBColor,
    width_px: u32,
    dashed: bool,
) -> Result<(), DrawError> {
    let pts = decimate(x, y, BUCKETS);
    clipped(chart, &pts, colour.stroke_width(width_px), dashed)
}

/// Draws the polyline `pts` clipped to the chart's ranges (one line per piece inside).
pub(crate) fn clipped<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, XY>,
    pts: &[(f64, f64)],
    style: ShapeStyle,
    dashed: bool,
) -> Result<(), DrawError> {
    let (xr, yr) = (chart.x_range(), chart.y_range());
    for piece in stroke::clip_polyline(pts, &xr, &yr) {
        if dashed {
            chart
                .draw_series(DashedLineSeries::new(piece, 8, 4, style))
                .drawn()?;
        } else {
            chart.draw_series(LineSeries::new(piece, style)).drawn()?;
        }
    }
    Ok(())
}

/// Height of a panel's header strip, px.
pub(crate) const HEADER_PX: u32 = 24;

impl Panel<'_> {
    /// Draws the header and the mesh, and returns the chart for the series.
    pub fn build<'c, DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        layout: PanelLayout,
        x: Range<f64>,
        y: Range<f64>,
    ) -> Result<ChartContext<'c, DB, XY>, DrawError> {
        let mut chart = self.chart(area, layout, x, y, false)?;
        self.mesh(&mut chart)?;
        Ok(chart)
    }

    /// Draws the header and returns the chart without its mesh; with `right_axis` the chart has
    /// a right label area for a secondary axis (set it, then draw the mesh with [`Self::mesh`]).
    pub fn chart<'c, DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        layout: PanelLayout,
        x: Range<f64>,
        y: Range<f64>,
        right_axis: bool,
    ) -> Result<ChartContext<'c, DB, XY>, DrawError> {
        let (head, body) = area.split_vertically(HEADER_PX);
        self.header(&head, layout.left_px as i32)?;
        let mut builder = ChartBuilder::on(&body);
        builder
            .margin_top(4)
            .margin_left(8)
            .x_label_area_size(layout.bottom_px)
            .y_label_area_size(layout.left_px);
        if right_axis {
            builder
                .right_y_label_area_size(layout.right_px)
                .margin_right(8);
        } else {
            builder.margin_right(layout.right_px);
        }
        builder.build_cartesian_2d(x, y).drawn()
    }

    /// Draws the mesh, the tick labels and the axis descriptions of the primary axes.
    pub fn mesh<DB: DrawingBackend>(
        &self,
        chart: &mut ChartContext<'_, DB, XY>,
    ) -> Result<(), DrawError> {
        let mut mesh = chart.configure_mesh();
        mesh.label_style(font(13.0))
            .axis_desc_style(font(14.0))
            .y_desc(self.y_desc)
            .light_line_style(RGBColor(238, 238, 238))
            .bold_line_style(RGBColor(215, 215, 215))
            .x_labels(12)
            .y_labels(6)
            .x_label_formatter(&tick)
            .y_label_formatter(&tick);
        if let Some(d) = self.x_desc {
            mesh.x_desc(d);
        }
        mesh.draw().drawn()
    }

    fn header<DB: DrawingBackend>(
        &self,
        head: &DrawingArea<DB, Shift>,
        left_px: i32,
    ) -> Result<(), DrawError> {
        let y = HEADER_PX as i32 / 2;
        left_text(head, self.title, (left_px, y), 15.0)?;
        let title_w = head
            .estimate_text_size(self.title, &font(15.0))
            .map(|(w, _)| w as i32)
            .unwrap_or(8 * self.title.len() as i32);
        let mut x = left_px + title_w + 24;
        for (label, colour, dashed) in self.legend {
            let style = colour.stroke_width(3);
            if *dashed {
                for k in 0..3 {
                    let x0 = x + 10 * k;
                    head.draw(&PathElement::new(vec![(x0, y), (x0 + 6, y)], style))
                        .drawn()?;
                }
            } else {
                head.draw(&PathElement::new(vec![(x, y), (x + 26, y)], style))
                    .drawn()?;
            }
            left_text(head, label, (x + 32, y), 13.0)?;
            let w = head
                .estimate_text_size(label, &font(13.0))
                .map(|(w, _)| w as i32)
                .unwrap_or(7 * label.len() as i32);
            x += 32 + w + 22;
        }
        Ok(())
    }
}

/// A tick label: the shortest of 0–3 decimals that says the value (500, 2.5, 0.25).
pub fn tick(v: &f64) -> String {
    for d in 0..3 {
        let t = format!("{v:.d$}");
        if t.parse::<f64>()
            .is_ok_and(|p| (p - v).abs() <= 1e-9 * v.abs().max(1.0))
        {
            return t;
        }
    }
    format!("{v:.3}")
}

/// Points of `(x, y)` reduced to at most about `2 · buckets`: the first and last point and, in
/// each of `buckets` equal runs of indices, the lowest and the highest value in their order, so
/// that peaks survive. Non-finite values are dropped.
pub fn decimate(x: &[f64], y: &[f64], buckets: usize) -> Vec<(f64, f64)> {
    let n = x.len().min(y.len());
    let pts: Vec<(f64, f64)> = (0..n)
        .filter(|&i| x[i].is_finite() && y[i].is_finite())
        .map(|i| (x[i], y[i]))
        .collect();
    let buckets = buckets.max(1);
    if pts.len() <= 2 * buckets + 2 {
        return pts;
    }
    let mut out = Vec::with_capacity(2 * buckets + 2);
    out.push(pts[0]);
    let per = pts.len() as f64 / buckets as f64;
    for b in 0..buckets {
        let (lo, hi) = (
            (b as f64 * per) as usize,
            (((b + 1) as f64 * per) as usize).min(pts.len()),
        );
        if lo >= hi {
            continue;
        }
        let run = &pts[lo..hi];
        let (mut imin, mut imax) = (0, 0);
        for (i, p) in run.iter().enumerate() {
            if p.1 < run[imin].1 {
                imin = i;
            }
            if p.1 > run[imax].1 {
                imax = i;
            }
        }
        let (a, b) = if imin <= imax {
            (imin, imax)
        } else {
            (imax, imin)
        };
        for p in [run[a], run[b]] {
            if out.last() != Some(&p) {
                out.push(p);
            }
        }
    }
    let last = pts[pts.len() - 1];
    if out.last() != Some(&last) {
        out.push(last);
    }
    out
}

/// A range covering `values` with `pad` of its span on each side (a unit span if flat), never
/// below `floor` if given.
pub(crate) fn padded_range(
    values: impl IntoIterator<Item = f64>,
    pad: f64,
    floor: Option<f64>,
) -> Range<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.into_iter().filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return 0.0..1.0;
    }
    let span = if hi > lo {
        hi - lo
    } else {
        lo.abs().max(1.0) * 0.1
    };
    let (mut a, b) = (lo - pad * span, hi + pad * span);
    if let Some(f) = floor {
        a = a.max(f).min(lo);
    }
    a..b
}

/// A step line through `(x_i, y_i)`: the value holds until the next point (for gears).
pub(crate) fn steps(x: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::new();
    for (i, (&xi, &yi)) in x.iter().zip(y).enumerate() {
        match out.last() {
            None => out.push((xi, yi)),
            Some(&(_, prev)) if prev != yi => {
                out.push((xi, prev));
                out.push((xi, yi));
            }
            _ if i + 1 == x.len() => out.push((xi, yi)),
            _ => {}
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_the_peaks_and_the_ends() {
        let x: Vec<f64> = (0..10_000).map(|i| i as f64).collect();
        let mut y: Vec<f64> = x.iter().map(|v| (v / 500.0).sin()).collect();
        y[4321] = 50.0;
        y[777] = -50.0;
        let d = decimate(&x, &y, 100);
        assert!(d.len() <= 202, "{}", d.len());
        assert_eq!(d.first(), Some(&(0.0, y[0])));
        assert_eq!(d.last(), Some(&(9999.0, y[9999])));
        assert!(d.contains(&(4321.0, 50.0)));
        assert!(d.contains(&(777.0, -50.0)));
        assert!(d.windows(2).all(|w| w[0].0 < w[1].0), "in order");
    }

    #[test]
    fn ticks_are_short() {
        assert_eq!(tick(&500.0), "500");
        assert_eq!(tick(&2.5), "2.5");
        assert_eq!(tick(&0.25), "0.25");
        assert_eq!(tick(&-10.0), "-10");
    }

    #[test]
    fn steps_hold_until_the_change() {
        let s = steps(&[0.0, 1.0, 2.0, 3.0], &[1.0, 1.0, 2.0, 2.0]);
        assert_eq!(s, vec![(0.0, 1.0), (2.0, 1.0), (2.0, 2.0), (3.0, 2.0)]);
    }

    #[test]
    fn formats_by_extension() {
        assert_eq!(
            ImageFormat::of(Path::new("a/b.SVG")),
            Some(ImageFormat::Svg)
        );
        assert_eq!(ImageFormat::of(Path::new("b.png")), Some(ImageFormat::Png));
        assert_eq!(ImageFormat::of(Path::new("b.csv")), None);
        assert_eq!(
            picture_path(Path::new("r/attack1_trace.csv"), ImageFormat::Png),
            PathBuf::from("r/attack1_trace.png")
        );
    }
}
