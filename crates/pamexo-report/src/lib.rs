//! Figures for pamexo reports: simple 2-D charts (lines, markers, shaded spans, event markers,
//! band charts) rendered to SVG and PNG
//! with plotters. The font (DejaVu Sans, shipped in `assets/`) is compiled in, so no system
//! package or font is needed at build or run time.
//!
//! # Example
//!
//! ```
//! use pamexo_report::{Figure, Series, Style};
//!
//! let fig = Figure {
//!     name: "ramp".into(),
//!     title: "A ramp".into(),
//!     x_label: "time (s)".into(),
//!     y_label: "angle (deg)".into(),
//!     series: vec![Series {
//!         label: "theta".into(),
//!         points: vec![(0.0, 0.0), (1.0, 2.0)],
//!         style: Style::Line,
//!         color: 0,
//!     }],
//!     ..Default::default()
//! };
//! let svg = fig.to_svg().unwrap();
//! assert!(svg.starts_with("<svg"));
//! ```

pub mod page;
pub mod trace;

use plotters::coord::Shift;
use plotters::element::{Drawable, PointCollection};
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;
use thiserror::Error;

const FONT: &[u8] = include_bytes!("../../../assets/DejaVuSans.ttf");
static FONT_ONCE: Once = Once::new();

/// Registers the shipped font with plotters (its font table is process-global).
fn register_font() {
    FONT_ONCE.call_once(|| {
        // the bytes are a valid TrueType file compiled in; a failure here would be a build bug
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// A figure that could not be drawn or written.
#[derive(Debug, Error)]
#[error("figure {name}: {message}")]
pub struct FigureError {
    /// Figure name.
    pub name: String,
    /// What went wrong.
    pub message: String,
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Style {
    /// A polyline.
    Line,
    /// A dashed-looking thin line (drawn thinner).
    ThinLine,
    /// A dashed line (a second trace over a first).
    Dashed,
    /// Circles at the points.
    Markers,
    /// A reference value (the paper's): a cross in the series' colour at each point with a
    /// vertical bar over its tolerance band, from `lo` to `hi` (absolute y values). Its legend
    /// swatch is a black cross: the symbol, whatever the colour.
    Band {
        /// Lower end of the band.
        lo: f64,
        /// Upper end of the band.
        hi: f64,
    },
}

/// One data series.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend label (empty: not in the legend).
    pub label: String,
    /// (x, y) points.
    pub points: Vec<(f64, f64)>,
    /// Drawing style.
    pub style: Style,
    /// Index into the palette; series with the same index share a colour.
    pub color: usize,
}

/// A shaded rectangle behind the data, in data coordinates: a segment, a breach interval, a
/// valve state or a permitted range.
#[derive(Debug, Clone, PartialEq)]
pub struct Span {
    /// From and to on the x axis.
    pub x: (f64, f64),
    /// From and to on the y axis; `None`: the plot's whole height.
    pub y: Option<(f64, f64)>,
    /// Fill colour, RGB.
    pub rgb: (u8, u8, u8),
    /// Opacity, 0 to 1.
    pub alpha: f64,
    /// Legend label; spans with the same label share one legend entry (empty: none).
    pub label: String,
    /// Whether the axes widen to show the whole span; a span that does not (a wide permitted
    /// range behind small motions) is cut at the axes.
    pub widens: bool,
}

/// A labelled vertical marker at `x` (an event): a dashed line over the plot's height and its
/// label (keep it short: a number) above the plot.
#[derive(Debug, Clone, PartialEq)]
pub struct Mark {
    /// Position on the x axis.
    pub x: f64,
    /// Label drawn above the plot.
    pub label: String,
}

/// Where a rendered figure's data lie in its picture: its x range and the pixel columns and
/// rows of the plot area, for a cursor drawn over the picture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Axes {
    /// The x axis' range, data units.
    pub x: (f64, f64),
    /// Pixel columns of `x.0` and `x.1`.
    pub px: (i32, i32),
    /// Pixel rows of the plot area's top and bottom.
    pub py: (i32, i32),
}

/// A 2-D chart.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Figure {
    /// File stem and error name.
    pub name: String,
    /// Caption drawn on top.
    pub title: String,
    /// X axis label with unit.
    pub x_label: String,
    /// Y axis label with unit.
    pub y_label: String,
    /// The series.
    pub series: Vec<Series>,
    /// Shaded rectangles behind the series.
    pub spans: Vec<Span>,
    /// Labelled vertical markers.
    pub marks: Vec<Mark>,
    /// Names for a categorical y axis: category `i` spans y from `i` to `i + 1` and its name
    /// stands at `i + 0.5` (empty: a numeric axis).
    pub categories: Vec<String>,
    /// A fixed x range (so that stacked panels align); `None`: the data's.
    pub x_range: Option<(f64, f64)>,
}

/// Palette: Tableau 10 for the first ten series, then Kelly's colours of maximum contrast, so
/// that up to 30 series stay distinct; beyond, golden-ratio hues.
const PALETTE: [RGBColor; 30] = [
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
    RGBColor(0x87, 0x56, 0x92),
    RGBColor(0xF3, 0x84, 0x00),
    RGBColor(0xA1, 0xCA, 0xF1),
    RGBColor(0xBE, 0x00, 0x32),
    RGBColor(0xC2, 0xB2, 0x80),
    RGBColor(0x00, 0x88, 0x56),
    RGBColor(0xE6, 0x8F, 0xAC),
    RGBColor(0x00, 0x67, 0xA5),
    RGBColor(0xF9, 0x93, 0x79),
    RGBColor(0x60, 0x4E, 0x97),
    RGBColor(0xF6, 0xA6, 0x00),
    RGBColor(0xB3, 0x44, 0x6C),
    RGBColor(0xDC, 0xD3, 0x00),
    RGBColor(0x88, 0x2D, 0x17),
    RGBColor(0x8D, 0xB6, 0x00),
    RGBColor(0x65, 0x45, 0x22),
    RGBColor(0xE2, 0x58, 0x22),
    RGBColor(0x2B, 0x3D, 0x26),
    RGBColor(0xF3, 0xC3, 0x00),
    RGBColor(0x84, 0x84, 0x82),
];

/// The first colour index of the sequential map: [`SEQUENTIAL`] + k for k in 0..=100 is
/// viridis at k/100, for a series ordered by a quantity (a force map's pressure levels).
pub const SEQUENTIAL: usize = 1000;

/// Viridis at five stops, interpolated.
const VIRIDIS: [(f64, f64, f64); 5] = [
    (68.0, 1.0, 84.0),
    (59.0, 82.0, 139.0),
    (33.0, 145.0, 140.0),
    (94.0, 201.0, 98.0),
    (253.0, 231.0, 37.0),
];

/// The colour of index `i` as RGB (the palette, the sequential map, then golden-ratio hues).
pub fn rgb(i: usize) -> (u8, u8, u8) {
    let c = color(i);
    (c.0, c.1, c.2)
}

/// Colour `i`: the palette, the sequential map, then golden-ratio hues.
fn color(i: usize) -> RGBColor {
    if i < PALETTE.len() {
        return PALETTE[i];
    }
    if (SEQUENTIAL..=SEQUENTIAL + 100).contains(&i) {
        let f = (i - SEQUENTIAL) as f64 / 100.0 * 4.0;
        let k = (f.floor() as usize).min(3);
        let g = f - k as f64;
        let (a, b) = (VIRIDIS[k], VIRIDIS[k + 1]);
        let mix = |x: f64, y: f64| (x + g * (y - x)).round() as u8;
        return RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2));
    }
    let hue = (i as f64 * 0.618_033_988_75).fract();
    let c = HSLColor(hue, 0.65, 0.45).to_rgba();
    RGBColor(c.0, c.1, c.2)
}

/// A marker at `at`: a filled circle for the first ten colours, a triangle for the next ten,
/// a ring after, so that series stay apart by shape as well as by colour.
fn marker<C, DB>(at: C, shape: usize, color: RGBColor) -> DynElement<'static, DB, C>
where
    C: Copy + 'static,
    DB: DrawingBackend,
    Circle<C, i32>: Drawable<DB>,
    TriangleMarker<C, i32>: Drawable<DB>,
    for<'b> &'b Circle<C, i32>: PointCollection<'b, C>,
    for<'b> &'b TriangleMarker<C, i32>: PointCollection<'b, C>,
{
    match shape {
        0 => Circle::new(at, 4, color.filled()).into_dyn(),
        1 => TriangleMarker::new(at, 5, color.filled()).into_dyn(),
        _ => Circle::new(at, 4, color.stroke_width(2)).into_dyn(),
    }
}

/// The marker shape of colour index `i`: by tens of the palette (a circle, a triangle, a
/// ring), a filled circle on the sequential map (its colours tell the series apart).
fn shape_of(i: usize) -> usize {
    if i >= SEQUENTIAL {
        0
    } else {
        i / 10
    }
}

/// Height of one legend entry, px.
const LEGEND_ROW: i32 = 22;

/// A tick label: whole numbers without a decimal point, others with up to four significant
/// digits (no trailing zeros).
fn tick(v: f64) -> String {
    if v == v.round() && v.abs() < 1e9 {
        return format!("{}", v as i64);
    }
    let digits = (3 - v.abs().log10().floor() as i32).clamp(0, 12) as usize;
    let s = format!("{v:.digits$}");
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

/// Picture size in pixels.
pub const SIZE: (u32, u32) = (960, 640);

impl Figure {
    fn bounds(&self) -> ((f64, f64), (f64, f64)) {
        let (mut x0, mut x1, mut y0, mut y1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for s in &self.series {
            let band = match s.style {
                Style::Band { lo, hi } => vec![lo, hi],
                _ => Vec::new(),
            };
            for &(x, y) in &s.points {
                if x.is_finite() && y.is_finite() {
                    x0 = x0.min(x);
                    x1 = x1.max(x);
                    for v in band.iter().copied().chain([y]).filter(|v| v.is_finite()) {
                        y0 = y0.min(v);
                        y1 = y1.max(v);
                    }
                }
            }
        }
        for sp in &self.spans {
            for x in [sp.x.0, sp.x.1].into_iter().filter(|v| v.is_finite()) {
                x0 = x0.min(x);
                x1 = x1.max(x);
            }
            if let (Some((a, b)), true) = (sp.y, sp.widens) {
                for v in [a, b].into_iter().filter(|v| v.is_finite()) {
                    y0 = y0.min(v);
                    y1 = y1.max(v);
                }
            }
        }
        if let Some((a, b)) = self.x_range {
            (x0, x1) = (a, b);
        }
        if !self.categories.is_empty() {
            (y0, y1) = (0.0, self.categories.len() as f64);
            if !x0.is_finite() {
                (x0, x1) = (0.0, 1.0);
            }
            return ((x0, x1), (y0, y1));
        }
        if !x0.is_finite() || !y0.is_finite() {
            return ((0.0, 1.0), (0.0, 1.0));
        }
        let span = |a: f64, b: f64| (b - a).abs().max(1e-9 * a.abs().max(1.0));
        // a non-negative quantity whose values lie within a factor two of each other or more
        // apart starts at zero, so that the axis does not exaggerate the gaps between them
        let from_zero = y0 >= 0.0 && y0 <= 0.5 * y1;
        let y0 = if from_zero { 0.0 } else { y0 };
        let (sx, sy) = (span(x0, x1), span(y0, y1));
        // a fixed range is the range: panels stacked on one time axis align
        let pad = if self.x_range.is_some() { 0.0 } else { 0.05 };
        (
            (x0 - pad * sx, x1 + pad * sx),
            (if from_zero { 0.0 } else { y0 - 0.05 * sy }, y1 + 0.05 * sy),
        )
    }

    /// Width of the y axis' label area, px: room for the longest category name on a band
    /// chart (7.5 px a character at the tick font), 72 px for numbers.
    fn y_label_width(&self) -> u32 {
        let longest = self.categories.iter().map(|c| c.chars().count()).max();
        longest.map_or(72, |n| (40 + (7.5 * n as f64) as u32).clamp(72, 400))
    }

    /// Width of the legend column to the right of the plot, px (0 without labels): the legend
    /// sits outside the data, so it can cover nothing.
    pub fn legend_width(&self) -> u32 {
        let longest = self
            .legend_entries()
            .iter()
            .map(|e| e.label().chars().count())
            .max();
        longest.map_or(0, |n| (44 + 8 * n as u32).clamp(120, 360))
    }

    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<Axes, String>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let ((x0, x1), (y0, y1)) = self.bounds();
        let legend_width = self.legend_width();
        // the title over the whole width (plot and legend), smaller when it is long
        let size = (1700.0 / self.title.chars().count().max(1) as f64).clamp(12.0, 22.0);
        root.draw(&Text::new(
            self.title.clone(),
            (12, 10),
            ("sans-serif", size).into_font().color(&BLACK),
        ))
        .map_err(|e| e.to_string())?;
        let (plot, legend) = root.split_horizontally(SIZE.0 - legend_width);
        self.draw_legend(&legend)?;
        let mut chart = ChartBuilder::on(&plot)
            .margin(16)
            .margin_top(44)
            .x_label_area_size(48)
            .y_label_area_size(self.y_label_width())
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| e.to_string())?;
        let categories = &self.categories;
        let y_tick = |v: &f64| {
            if categories.is_empty() {
                return tick(*v);
            }
            // a category's name at its middle, nothing at its edges
            let i = (*v - 0.5).round();
            let at_middle = (*v - 0.5 - i).abs() < 1e-6;
            match categories.get(i as usize) {
                Some(name) if at_middle && i >= 0.0 => name.clone(),
                _ => String::new(),
            }
        };
        let mut mesh = chart.configure_mesh();
        mesh.x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 17))
            .light_line_style(RGBColor(235, 235, 235))
            .x_label_formatter(&|v| tick(*v))
            .y_label_formatter(&y_tick);
        if !categories.is_empty() {
            mesh.y_labels(2 * categories.len() + 1).disable_y_mesh();
        }
        mesh.draw().map_err(|e| e.to_string())?;
        self.draw_spans(&mut chart, (x0, x1), (y0, y1))?;
        self.draw_series(&mut chart)?;
        self.draw_marks(&mut chart, &plot, (y0, y1))?;
        let (p0, top) = chart.backend_coord(&(x0, y1));
        let (p1, bottom) = chart.backend_coord(&(x1, y0));
        root.present().map_err(|e| e.to_string())?;
        Ok(Axes {
            x: (x0, x1),
            px: (p0, p1),
            py: (top, bottom),
        })
    }

    /// The shaded rectangles, behind everything else.
    fn draw_spans<DB: DrawingBackend>(
        &self,
        chart: &mut Chart<'_, '_, DB>,
        x: (f64, f64),
        y: (f64, f64),
    ) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        // cut at the axes: a span beyond them would cover the axes and the labels
        let cut = |v: f64, (lo, hi): (f64, f64)| v.clamp(lo, hi);
        let rects = self.spans.iter().filter_map(|sp| {
            let (a, b) = sp.y.unwrap_or(y);
            let (a, b) = (cut(a.min(b), y), cut(a.max(b), y));
            let (x0, x1) = (cut(sp.x.0, x), cut(sp.x.1, x));
            let c = RGBColor(sp.rgb.0, sp.rgb.1, sp.rgb.2);
            (b > a && x1 > x0).then(|| Rectangle::new([(x0, a), (x1, b)], c.mix(sp.alpha).filled()))
        });
        chart.draw_series(rects).map_err(|e| e.to_string())?;
        Ok(())
    }

    /// The series, in their order.
    fn draw_series<DB: DrawingBackend>(&self, chart: &mut Chart<'_, '_, DB>) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        for s in &self.series {
            let color = color(s.color);
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .copied()
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .collect();
            match s.style {
                Style::Line | Style::ThinLine => {
                    let width = if s.style == Style::Line { 2 } else { 1 };
                    chart
                        .draw_series(LineSeries::new(pts, color.stroke_width(width)))
                        .map_err(|e| e.to_string())?;
                }
                Style::Dashed => {
                    chart
                        .draw_series(DashedLineSeries::new(pts, 7, 4, color.stroke_width(2)))
                        .map_err(|e| e.to_string())?;
                }
                Style::Markers => {
                    let shape = shape_of(s.color);
                    chart
                        .draw_series(pts.into_iter().map(|p| marker(p, shape, color)))
                        .map_err(|e| e.to_string())?;
                }
                Style::Band { lo, hi } => {
                    // the series' colour, so that a cross tells which series it belongs to
                    let bars = pts.iter().map(|&(x, _)| {
                        PathElement::new(vec![(x, lo), (x, hi)], color.mix(0.55).stroke_width(3))
                    });
                    chart.draw_series(bars).map_err(|e| e.to_string())?;
                    chart
                        .draw_series(
                            pts.into_iter()
                                .map(|p| Cross::new(p, 7, color.stroke_width(3))),
                        )
                        .map_err(|e| e.to_string())?;
                }
            }
        }
        Ok(())
    }

    /// The markers: a dashed grey line over the plot's height, its label above the plot.
    fn draw_marks<DB: DrawingBackend>(
        &self,
        chart: &mut Chart<'_, '_, DB>,
        plot: &DrawingArea<DB, Shift>,
        y: (f64, f64),
    ) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        let grey = RGBColor(90, 90, 90);
        for m in &self.marks {
            let dashes = (0..40).map(|i| {
                let (a, b) = (i as f64 / 40.0, (i as f64 + 0.5) / 40.0);
                let at = |f: f64| (m.x, y.0 + f * (y.1 - y.0));
                PathElement::new(vec![at(a), at(b)], grey.stroke_width(1))
            });
            chart.draw_series(dashes).map_err(|e| e.to_string())?;
            let (px, top) = chart.backend_coord(&(m.x, y.1));
            plot.draw(&Text::new(
                m.label.clone(),
                (px - 4, top - 14),
                ("sans-serif", 12).into_font().color(&grey),
            ))
            .map_err(|e| e.to_string())?;
        }
        Ok(())
    }

    /// The legend's entries: every labelled series, then every distinct span label.
    fn legend_entries(&self) -> Vec<Entry<'_>> {
        let mut entries: Vec<Entry<'_>> = self
            .series
            .iter()
            .filter(|s| !s.label.is_empty())
            .map(Entry::Series)
            .collect();
        let mut seen = std::collections::BTreeSet::new();
        for sp in self.spans.iter().filter(|sp| !sp.label.is_empty()) {
            if seen.insert(sp.label.as_str()) {
                entries.push(Entry::Span(sp));
            }
        }
        entries
    }

    /// The legend column: a swatch and the label of every entry, top down.
    fn draw_legend<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        let font = ("sans-serif", 14).into_font().color(&BLACK);
        let top = 56;
        for (i, e) in self.legend_entries().into_iter().enumerate() {
            let y = top + LEGEND_ROW * i as i32;
            let swatch: DynElement<'static, DB, (i32, i32)> = match e {
                Entry::Series(s) => {
                    let color = color(s.color);
                    match s.style {
                        Style::Markers => marker((16, y), shape_of(s.color), color),
                        Style::Band { .. } => {
                            Cross::new((16, y), 6, BLACK.stroke_width(2)).into_dyn()
                        }
                        Style::Dashed => {
                            // the first dash here, the second below
                            PathElement::new(vec![(4, y), (12, y)], color.stroke_width(2))
                                .into_dyn()
                        }
                        Style::ThinLine => {
                            PathElement::new(vec![(6, y), (26, y)], color.stroke_width(1))
                                .into_dyn()
                        }
                        _ => PathElement::new(vec![(6, y), (26, y)], color.stroke_width(2))
                            .into_dyn(),
                    }
                }
                Entry::Span(sp) => {
                    let c = RGBColor(sp.rgb.0, sp.rgb.1, sp.rgb.2);
                    Rectangle::new([(6, y - 7), (26, y + 7)], c.mix(sp.alpha.max(0.3)).filled())
                        .into_dyn()
                }
            };
            area.draw(&swatch).map_err(|e| e.to_string())?;
            if let Entry::Series(
                s @ Series {
                    style: Style::Dashed,
                    ..
                },
            ) = e
            {
                let second =
                    PathElement::new(vec![(18, y), (26, y)], color(s.color).stroke_width(2));
                area.draw(&second).map_err(|e| e.to_string())?;
            }
            area.draw(&Text::new(e.label().to_string(), (34, y - 8), font.clone()))
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    }

    /// Checks a rendering of this figure (its SVG): every element drawn in the legend column is
    /// a legend swatch on a legend row, so no data point or curve lies under the legend. The
    /// error names the first element that does.
    pub fn check_legend_clear(&self, svg: &str) -> Result<(), String> {
        let x0 = (SIZE.0 - self.legend_width()) as f64;
        let rows = self.legend_entries().len() as i32;
        let swatch = |x: f64, y: f64| {
            let row = (y - 56.0) / f64::from(LEGEND_ROW);
            x <= x0 + 32.0
                && (row - row.round()).abs() * f64::from(LEGEND_ROW) <= 8.0
                && row.round() >= 0.0
                && (row.round() as i32) < rows
        };
        let number = |tag: &str, key: &str| -> Option<f64> {
            let at = tag.find(&format!(" {key}=\""))? + key.len() + 3;
            tag[at..].split('"').next()?.parse().ok()
        };
        for tag in svg.split('<').filter(|t| !t.starts_with('/')) {
            let points: Vec<(f64, f64)> = if tag.starts_with("circle") {
                number(tag, "cx")
                    .zip(number(tag, "cy"))
                    .into_iter()
                    .collect()
            } else if tag.starts_with("polyline") || tag.starts_with("polygon") {
                let at = tag.find("points=\"").map_or(tag.len(), |i| i + 8);
                tag[at..]
                    .split('"')
                    .next()
                    .unwrap_or("")
                    .split_whitespace()
                    .filter_map(|p| {
                        let (x, y) = p.split_once(',')?;
                        Some((x.parse().ok()?, y.parse().ok()?))
                    })
                    .collect()
            } else if tag.starts_with("line") {
                [("x1", "y1"), ("x2", "y2")]
                    .iter()
                    .filter_map(|(a, b)| number(tag, a).zip(number(tag, b)))
                    .collect()
            } else {
                continue;
            };
            if let Some((x, y)) = points.iter().find(|(x, y)| *x >= x0 && !swatch(*x, *y)) {
                return Err(format!(
                    "figure {}: an element at ({x}, {y}) px lies in the legend column (x >= {x0}) but is no legend swatch: <{}",
                    self.name,
                    tag.chars().take(80).collect::<String>()
                ));
            }
        }
        Ok(())
    }

    /// The figure as an SVG document.
    pub fn to_svg(&self) -> Result<String, FigureError> {
        self.to_svg_with_axes().map(|(svg, _)| svg)
    }

    /// The figure as an SVG document, and where its data lie in it.
    pub fn to_svg_with_axes(&self) -> Result<(String, Axes), FigureError> {
        register_font();
        let mut text = String::new();
        let axes = {
            let root = SVGBackend::with_string(&mut text, SIZE).into_drawing_area();
            self.draw(root).map_err(|message| FigureError {
                name: self.name.clone(),
                message,
            })?
        };
        Ok((text, axes))
    }

    /// Writes the figure as a PNG file at `path`.
    pub fn write_png(&self, path: &Path) -> Result<(), FigureError> {
        register_font();
        let root = BitMapBackend::new(path, SIZE).into_drawing_area();
        self.draw(root).map(|_| ()).map_err(|message| FigureError {
            name: self.name.clone(),
            message,
        })
    }
}

/// The chart of a figure: plotters' context on f64 axes.
type Chart<'a, 'b, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// One legend entry.
enum Entry<'a> {
    Series(&'a Series),
    Span(&'a Span),
}

impl Entry<'_> {
    fn label(&self) -> &str {
        match self {
            Entry::Series(s) => &s.label,
            Entry::Span(sp) => &sp.label,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn figure() -> Figure {
        Figure {
            name: "t".into(),
            title: "test".into(),
            x_label: "x (m)".into(),
            y_label: "y (N)".into(),
            series: vec![
                Series {
                    label: "line".into(),
                    points: vec![(0.0, 0.0), (1.0, 2.0)],
                    style: Style::Line,
                    color: 0,
                },
                Series {
                    label: "points".into(),
                    points: vec![(0.5, 1.0)],
                    style: Style::Markers,
                    color: 1,
                },
            ],
            ..Default::default()
        }
    }

    #[test]
    fn the_legend_sits_beside_the_data_and_covers_none_of_it() {
        // data in the top right corner, where a legend inside the plot would sit
        let mut f = figure();
        f.series[1].points = vec![(1.0, 2.0), (0.98, 1.95), (0.0, 0.0)];
        let svg = f.to_svg().unwrap();
        f.check_legend_clear(&svg).unwrap();
        // both labels are written in the legend column
        let x0 = (SIZE.0 - f.legend_width()) as f64;
        let in_legend = svg
            .split("<text x=\"")
            .skip(1)
            .filter_map(|s| s.split('"').next()?.parse::<f64>().ok())
            .filter(|x| *x >= x0)
            .count();
        assert_eq!(in_legend, 2);
        // the check does see an element in the legend column
        let bad = svg.replacen("<circle cx=\"", &format!("<circle cx=\"{}", SIZE.0 - 20), 1);
        assert!(f.check_legend_clear(&bad).is_err());
        // tick labels: whole numbers without a decimal point
        assert_eq!(tick(2.0), "2");
        assert_eq!(tick(-0.0), "0");
        assert_eq!(tick(0.125), "0.125");
        assert_eq!(tick(2.5e-5), "0.000025");
    }

    #[test]
    fn twenty_five_marker_series_differ_by_colour_and_shape_and_the_legend_stays_clear() {
        let series: Vec<Series> = (0..25)
            .map(|i| Series {
                label: format!("{} bar", i),
                points: vec![(i as f64, (i * i) as f64), (i as f64 + 0.5, 1.0)],
                style: Style::Markers,
                color: i,
            })
            .collect();
        let colours: std::collections::BTreeSet<_> = (0..25)
            .map(|i| {
                let c = color(i);
                (c.0, c.1, c.2)
            })
            .collect();
        assert_eq!(colours.len(), 25);
        let f = Figure {
            name: "many".into(),
            title: "many".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            series,
            ..Default::default()
        };
        let svg = f.to_svg().unwrap();
        assert!(svg.contains("<polygon"), "triangles for the second ten");
        f.check_legend_clear(&svg).unwrap();
    }

    #[test]
    fn a_non_negative_axis_starts_at_zero_unless_its_values_are_close_together() {
        let mut f = figure();
        f.series = vec![Series {
            label: String::new(),
            points: vec![(0.0, 2.8), (1.0, 11.3)],
            style: Style::Markers,
            color: 0,
        }];
        assert_eq!(f.bounds().1 .0, 0.0);
        f.series[0].points = vec![(0.0, 4.0), (1.0, 6.0)];
        assert!(f.bounds().1 .0 > 3.0);
        f.series[0].points = vec![(0.0, -1.0), (1.0, 6.0)];
        assert!(f.bounds().1 .0 < -1.0);
    }

    #[test]
    fn svg_and_png_are_valid_images() {
        let svg = figure().to_svg().unwrap();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains("x (m)"));
        let dir = std::env::temp_dir().join(format!("pamexo-report-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let png = dir.join("t.png");
        figure().write_png(&png).unwrap();
        let bytes = std::fs::read(&png).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
