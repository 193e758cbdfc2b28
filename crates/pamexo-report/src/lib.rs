//! Figures for pamexo reports: simple 2-D charts (lines and markers) rendered to SVG and PNG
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
//! };
//! let svg = fig.to_svg().unwrap();
//! assert!(svg.starts_with("<svg"));
//! ```

use plotters::coord::Shift;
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
    /// Circles at the points.
    Markers,
    /// A reference value (the paper's): a black cross at each point with a vertical bar over
    /// its tolerance band, from `lo` to `hi` (absolute y values).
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

/// A 2-D chart.
#[derive(Debug, Clone, PartialEq)]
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
}

/// Palette (Tableau 10).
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

/// Colour `i`: the palette, then golden-ratio hues so that many series stay distinct.
fn color(i: usize) -> RGBColor {
    if i < PALETTE.len() {
        return PALETTE[i];
    }
    let hue = (i as f64 * 0.618_033_988_75).fract();
    let c = HSLColor(hue, 0.65, 0.45).to_rgba();
    RGBColor(c.0, c.1, c.2)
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
        if !x0.is_finite() {
            return ((0.0, 1.0), (0.0, 1.0));
        }
        let span = |a: f64, b: f64| (b - a).abs().max(1e-9 * a.abs().max(1.0));
        let (sx, sy) = (span(x0, x1), span(y0, y1));
        // headroom above the data for the legend (about 24 px per entry of a 520 px plot), so
        // that the legend never covers a curve or a point
        let labels = self.series.iter().filter(|s| !s.label.is_empty()).count();
        let legend = if labels == 0 {
            0.05
        } else {
            0.1 + 0.055 * labels as f64
        };
        let frac = legend.min(0.6);
        let top = y1 + 0.05 * sy + frac / (1.0 - frac) * sy;
        ((x0 - 0.05 * sx, x1 + 0.05 * sx), (y0 - 0.05 * sy, top))
    }

    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let ((x0, x1), (y0, y1)) = self.bounds();
        let mut chart = ChartBuilder::on(&root)
            .caption(&self.title, ("sans-serif", 22))
            .margin(16)
            .x_label_area_size(48)
            .y_label_area_size(72)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 17))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(|e| e.to_string())?;
        let mut any_label = false;
        for s in &self.series {
            let color = color(s.color);
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .copied()
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .collect();
            let anno = match s.style {
                Style::Line | Style::ThinLine => {
                    let width = if s.style == Style::Line { 2 } else { 1 };
                    chart
                        .draw_series(LineSeries::new(pts, color.stroke_width(width)))
                        .map_err(|e| e.to_string())?
                }
                Style::Markers => chart
                    .draw_series(pts.into_iter().map(|p| Circle::new(p, 4, color.filled())))
                    .map_err(|e| e.to_string())?,
                Style::Band { lo, hi } => {
                    let bars = pts.iter().map(|&(x, _)| {
                        PathElement::new(vec![(x, lo), (x, hi)], BLACK.mix(0.6).stroke_width(3))
                    });
                    chart.draw_series(bars).map_err(|e| e.to_string())?;
                    chart
                        .draw_series(
                            pts.into_iter()
                                .map(|p| Cross::new(p, 6, BLACK.stroke_width(2))),
                        )
                        .map_err(|e| e.to_string())?
                }
            };
            if !s.label.is_empty() {
                any_label = true;
                let style = s.style;
                anno.label(s.label.clone()).legend(
                    move |(x, y)| -> DynElement<'static, DB, (i32, i32)> {
                        match style {
                            Style::Markers => {
                                Circle::new((x + 10, y), 4, color.filled()).into_dyn()
                            }
                            Style::Band { .. } => {
                                Cross::new((x + 10, y), 6, BLACK.stroke_width(2)).into_dyn()
                            }
                            _ => PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                                .into_dyn(),
                        }
                    },
                );
            }
        }
        if any_label {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 14))
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(|e| e.to_string())?;
        }
        root.present().map_err(|e| e.to_string())?;
        Ok(())
    }

    /// The figure as an SVG document.
    pub fn to_svg(&self) -> Result<String, FigureError> {
        register_font();
        let mut text = String::new();
        {
            let root = SVGBackend::with_string(&mut text, SIZE).into_drawing_area();
            self.draw(root).map_err(|message| FigureError {
                name: self.name.clone(),
                message,
            })?;
        }
        Ok(text)
    }

    /// Writes the figure as a PNG file at `path`.
    pub fn write_png(&self, path: &Path) -> Result<(), FigureError> {
        register_font();
        let root = BitMapBackend::new(path, SIZE).into_drawing_area();
        self.draw(root).map_err(|message| FigureError {
            name: self.name.clone(),
            message,
        })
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
        }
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
