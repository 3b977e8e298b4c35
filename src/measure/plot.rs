//! The one plotting stack: small PNG charts for the reports (`strahl
//! converge`, `strahl bench --tradeoffs`, `strahl perf`'s growth plot):
//! panels of lines or labelled points, linear or logarithmic axes, drawn
//! with plotters into a buffer and encoded as PNG bytes, so that the caller
//! writes all of a report's files together; and the report helpers around
//! them (atomic file sets, least-squares lines, CSV fields).
//!
//! Text needs a TrueType font ([`font_ready`]: `STRAHL_FONT`, else DejaVu or
//! Liberation Sans); without one the charts have a frame, lines at each
//! power of ten on log axes, and no text.

use crate::error::{Error, Result};
use crate::io::atomic::write_file_atomic;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// How the points of a series are marked.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Marker {
    /// A filled circle.
    #[default]
    Circle,
    /// A filled triangle.
    Triangle,
    /// A cross.
    Cross,
    /// A filled square.
    Square,
}

impl Marker {
    /// The markers in the order they are handed out.
    pub const ALL: [Marker; 4] = [
        Marker::Circle,
        Marker::Triangle,
        Marker::Cross,
        Marker::Square,
    ];
}

/// One line (or set of points) of a panel.
#[derive(Clone, Debug, Default)]
pub struct Series {
    /// The legend's text (empty: not in the legend).
    pub label: String,
    /// The points, in data units.
    pub points: Vec<(f64, f64)>,
    /// Join the points (sorted by x) with a line.
    pub line: bool,
    /// A label per point (empty: none).
    pub point_labels: Vec<String>,
    /// The colour, an index into [`COLORS`] (`None`: the series' position).
    pub color: Option<usize>,
    /// How the points are marked.
    pub marker: Marker,
    /// A band per point, `(low, high)` in data units, shaded under the
    /// series (a filled area between neighbours and a bar at each point);
    /// empty: none.
    pub band: Vec<(f64, f64)>,
}

/// One chart.
#[derive(Clone, Debug, Default)]
pub struct Panel {
    /// The caption above the chart.
    pub title: String,
    /// The x axis's description.
    pub x_desc: String,
    /// The y axis's description.
    pub y_desc: String,
    /// A logarithmic x axis (points with x <= 0 are left out).
    pub log_x: bool,
    /// A logarithmic y axis (points with y <= 0 are left out).
    pub log_y: bool,
    /// The lines and point sets.
    pub series: Vec<Series>,
    /// Where the legend goes (`None`: no legend).
    pub legend: Option<SeriesLabelPosition>,
}

/// The colours of the series, in order.
pub const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// Register a TrueType font with plotters once: `STRAHL_FONT` (a path; set
/// but empty: none), else DejaVu Sans or Liberation Sans where the system
/// has them. Whether a font is there.
pub fn font_ready() -> bool {
    static READY: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *READY.get_or_init(|| {
        let candidates: Vec<PathBuf> = match std::env::var_os("STRAHL_FONT") {
            Some(p) if p.is_empty() => Vec::new(),
            Some(p) => vec![PathBuf::from(p)],
            None => [
                "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
                "/usr/share/fonts/TTF/DejaVuSans.ttf",
                "/usr/share/fonts/dejavu/DejaVuSans.ttf",
                "/usr/share/fonts/dejavu-sans-fonts/DejaVuSans.ttf",
                "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
                "/usr/share/fonts/liberation/LiberationSans-Regular.ttf",
                "/System/Library/Fonts/Supplemental/Arial.ttf",
                "/Library/Fonts/Arial.ttf",
                "C:\\Windows\\Fonts\\arial.ttf",
            ]
            .iter()
            .map(PathBuf::from)
            .collect(),
        };
        for p in candidates {
            if let Ok(bytes) = std::fs::read(&p) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font(
                    "sans-serif",
                    plotters::style::FontStyle::Normal,
                    bytes,
                )
                .is_ok()
                {
                    return true;
                }
            }
        }
        false
    })
}

/// Whether the charts get text (a font was found).
pub fn labelled() -> bool {
    font_ready()
}

/// A number in at most 3 significant digits, without trailing zeros.
pub fn short(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        let e = format!("{v:.2e}");
        let (m, x) = e.split_once('e').unwrap_or((&e, "0"));
        let m = m.trim_end_matches('0').trim_end_matches('.');
        return format!("{m}e{x}");
    }
    let digits = (2 - a.log10().floor() as i32).max(0) as usize;
    let s = format!("{v:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

fn tf(v: f64, log: bool) -> f64 {
    if log { v.log10() } else { v }
}

/// The axis range over some (transformed) values, padded.
fn range(vals: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return if log { (-1.0, 1.0) } else { (0.0, 1.0) };
    }
    let span = hi - lo;
    let pad = if span > 0.0 {
        span * 0.08
    } else if log {
        0.5
    } else {
        lo.abs().max(1.0) * 0.1
    };
    let (mut lo, hi) = (lo - pad, hi + pad);
    // A linear axis of positive values starts at 0 when that is near.
    if !log && lo > 0.0 && lo < span {
        lo = 0.0;
    }
    (lo, hi)
}

/// A linear axis with the ticks given (plotters' own f64 axis picks its
/// ticks, and its key-point wrapper loses the label formatter).
struct Axis {
    lo: f64,
    hi: f64,
    bold: Vec<f64>,
    light: Vec<f64>,
}

impl Axis {
    fn new(lo: f64, hi: f64, bold: Vec<f64>, light: Vec<f64>) -> Self {
        Axis {
            lo,
            hi,
            bold,
            light,
        }
    }
}

impl Ranged for Axis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;
    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        let t = (v - self.lo) / (self.hi - self.lo);
        limit.0 + (t * (limit.1 - limit.0) as f64 + 1e-3).floor() as i32
    }
    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.light.clone()
        } else {
            self.bold.clone()
        }
    }
    fn range(&self) -> std::ops::Range<f64> {
        self.lo..self.hi
    }
}

/// Tick positions (bold, light) in an axis's (transformed) range: on a
/// log axis 1, 2 and 5 times the powers of ten (only the powers over wide
/// ranges), else multiples of 1, 2 or 5 times a power of ten.
fn ticks(lo: f64, hi: f64, log: bool) -> (Vec<f64>, Vec<f64>) {
    let inside = |v: &f64| *v >= lo && *v <= hi;
    if log {
        let span = hi - lo;
        let ms: &[f64] = if span > 4.0 {
            &[1.0]
        } else if span > 1.5 {
            &[1.0, 2.0, 5.0]
        } else {
            &[1.0, 1.5, 2.0, 3.0, 5.0, 7.0]
        };
        let (k0, k1) = (lo.floor() as i32 - 1, hi.ceil() as i32 + 1);
        let mut bold = Vec::new();
        let mut light = Vec::new();
        for k in k0..=k1 {
            for m in 1..10 {
                let v = (m as f64).log10() + k as f64;
                if ms.contains(&(m as f64)) {
                    bold.push(v);
                }
                if span <= 6.0 {
                    light.push(v);
                }
            }
            if ms.contains(&1.5) {
                bold.push(1.5f64.log10() + k as f64);
            }
        }
        bold.retain(inside);
        bold.sort_by(f64::total_cmp);
        light.retain(inside);
        return (bold, light);
    }
    let span = (hi - lo).max(1e-300);
    let raw = span / 6.0;
    let p = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * p)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * p);
    let at = |st: f64| -> Vec<f64> {
        let (a, b) = ((lo / st).ceil() as i64, (hi / st).floor() as i64);
        (a..=b).map(|i| i as f64 * st).filter(inside).collect()
    };
    (at(step), at(step / 5.0))
}

/// Draw `panels` side by side (`cols` per row) into a `width x height` PNG;
/// the PNG's bytes.
pub fn chart_png(panels: &[Panel], cols: usize, width: u32, height: u32) -> Result<Vec<u8>> {
    let fail = |e: String| Error::invalid(format!("plot: {e}"));
    let text = labelled();
    let mut buf = vec![255u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
        let cols = cols.clamp(1, panels.len().max(1));
        let rows = panels.len().div_ceil(cols).max(1);
        let areas = root.split_evenly((rows, cols));
        for (p, area) in panels.iter().zip(&areas) {
            let pts = || {
                p.series.iter().flat_map(|s| {
                    s.points.iter().copied().chain(
                        s.points
                            .iter()
                            .zip(&s.band)
                            .flat_map(|(&(x, _), &(lo, hi))| [(x, lo), (x, hi)]),
                    )
                })
            };
            let ok = |x: f64, y: f64| (!p.log_x || x > 0.0) && (!p.log_y || y > 0.0);
            let (x0, mut x1) = range(
                pts()
                    .filter(|&(x, y)| ok(x, y))
                    .map(|(x, _)| tf(x, p.log_x)),
                p.log_x,
            );
            // Room on the right for the points' labels.
            if p.series.iter().any(|s| !s.point_labels.is_empty()) {
                x1 += (x1 - x0) * 0.12;
            }
            let (y0, y1) = range(
                pts()
                    .filter(|&(x, y)| ok(x, y))
                    .map(|(_, y)| tf(y, p.log_y)),
                p.log_y,
            );
            let mut b = ChartBuilder::on(area);
            b.margin(14)
                .x_label_area_size(if text { 45 } else { 8 })
                .y_label_area_size(if text { 70 } else { 8 });
            if text && !p.title.is_empty() {
                b.caption(&p.title, ("sans-serif", 20));
            }
            let (xb, xl) = ticks(x0, x1, p.log_x);
            let (yb, yl) = ticks(y0, y1, p.log_y);
            let mut chart = b
                .build_cartesian_2d(Axis::new(x0, x1, xb, xl), Axis::new(y0, y1, yb, yl))
                .map_err(|e| fail(e.to_string()))?;
            let (lx, ly) = (p.log_x, p.log_y);
            if text {
                let fx = move |v: &f64| short(if lx { 10f64.powf(*v) } else { *v });
                let fy = move |v: &f64| short(if ly { 10f64.powf(*v) } else { *v });
                chart
                    .configure_mesh()
                    .x_desc(p.x_desc.as_str())
                    .y_desc(p.y_desc.as_str())
                    .x_label_formatter(&fx)
                    .y_label_formatter(&fy)
                    .label_style(("sans-serif", 14))
                    .draw()
                    .map_err(|e| fail(e.to_string()))?;
            } else {
                let grey = ShapeStyle::from(&BLACK.mix(0.3)).stroke_width(1);
                if lx {
                    let mut d = x0.ceil();
                    while d <= x1 {
                        chart
                            .draw_series(LineSeries::new([(d, y0), (d, y1)], grey))
                            .map_err(|e| fail(e.to_string()))?;
                        d += 1.0;
                    }
                }
                if ly {
                    let mut d = y0.ceil();
                    while d <= y1 {
                        chart
                            .draw_series(LineSeries::new([(x0, d), (x1, d)], grey))
                            .map_err(|e| fail(e.to_string()))?;
                        d += 1.0;
                    }
                }
                chart
                    .draw_series([Rectangle::new([(x0, y0), (x1, y1)], BLACK.stroke_width(1))])
                    .map_err(|e| fail(e.to_string()))?;
            }
            for (i, s) in p.series.iter().enumerate() {
                let color = COLORS[s.color.unwrap_or(i) % COLORS.len()];
                let mut v: Vec<(f64, f64, String)> = s
                    .points
                    .iter()
                    .enumerate()
                    .filter(|(_, (x, y))| ok(*x, *y) && x.is_finite() && y.is_finite())
                    .map(|(k, &(x, y))| {
                        (
                            tf(x, lx),
                            tf(y, ly),
                            s.point_labels.get(k).cloned().unwrap_or_default(),
                        )
                    })
                    .collect();
                // In x order: lines join neighbours, labels alternate between them.
                v.sort_by(|a, b| a.0.total_cmp(&b.0));
                if !s.band.is_empty() {
                    let mut b: Vec<(f64, f64, f64)> = s
                        .points
                        .iter()
                        .zip(&s.band)
                        .filter(|((x, _), (lo, hi))| {
                            ok(*x, *lo)
                                && ok(*x, *hi)
                                && x.is_finite()
                                && lo.is_finite()
                                && hi.is_finite()
                        })
                        .map(|(&(x, _), &(lo, hi))| (tf(x, lx), tf(lo, ly), tf(hi, ly)))
                        .collect();
                    b.sort_by(|a, b| a.0.total_cmp(&b.0));
                    let mut poly: Vec<(f64, f64)> = b.iter().map(|&(x, _, hi)| (x, hi)).collect();
                    poly.extend(b.iter().rev().map(|&(x, lo, _)| (x, lo)));
                    if b.len() > 1 {
                        chart
                            .draw_series([Polygon::new(poly, color.mix(0.18).filled())])
                            .map_err(|e| fail(e.to_string()))?;
                    }
                    let bar = ShapeStyle::from(&color.mix(0.5)).stroke_width(2);
                    for &(x, lo, hi) in &b {
                        chart
                            .draw_series(LineSeries::new([(x, lo), (x, hi)], bar))
                            .map_err(|e| fail(e.to_string()))?;
                    }
                }
                if s.line {
                    let style = ShapeStyle::from(&color).stroke_width(2);
                    let drawn = chart
                        .draw_series(LineSeries::new(v.iter().map(|p| (p.0, p.1)), style))
                        .map_err(|e| fail(e.to_string()))?;
                    if text && !s.label.is_empty() {
                        drawn.label(s.label.as_str()).legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                        });
                    }
                }
                // Each marker is its own element type, so each gets its own
                // arm (the same body).
                macro_rules! points {
                    ($m:expr) => {{
                        let m = $m;
                        let drawn = chart
                            .draw_series(v.iter().enumerate().map(|(k, (x, y, l))| {
                                let l = if text { l.clone() } else { String::new() };
                                // Labels of neighbouring points above and below.
                                let dy = if k.is_multiple_of(2) { -18 } else { 5 };
                                EmptyElement::at((*x, *y))
                                    + m((0, 0))
                                    + Text::new(l, (7, dy), ("sans-serif", 13))
                            }))
                            .map_err(|e| fail(e.to_string()))?;
                        if text && !s.line && !s.label.is_empty() {
                            drawn
                                .label(s.label.as_str())
                                .legend(move |(x, y)| m((x + 10, y)));
                        }
                    }};
                }
                match s.marker {
                    Marker::Circle => {
                        points!(move |c: (i32, i32)| Circle::new(c, 4, color.filled()))
                    }
                    Marker::Triangle => {
                        points!(move |c: (i32, i32)| TriangleMarker::new(c, 5, color.filled()))
                    }
                    Marker::Cross => points!(move |c: (i32, i32)| Cross::new(
                        c,
                        4,
                        ShapeStyle::from(&color).stroke_width(2)
                    )),
                    Marker::Square => points!(move |(x, y): (i32, i32)| Rectangle::new(
                        [(x - 4, y - 4), (x + 4, y + 4)],
                        color.filled()
                    )),
                }
            }
            if let Some(pos) = p.legend.clone()
                && text
                && p.series.iter().any(|s| !s.label.is_empty())
            {
                chart
                    .configure_series_labels()
                    .position(pos)
                    .border_style(BLACK.mix(0.5))
                    .background_style(WHITE.mix(0.85))
                    .label_font(("sans-serif", 14))
                    .draw()
                    .map_err(|e| fail(e.to_string()))?;
            }
        }
        root.present().map_err(|e| fail(e.to_string()))?;
    }
    rgb_png(width, height, buf)
}

/// Encode an RGB8 buffer as PNG bytes.
pub fn rgb_png(width: u32, height: u32, buf: Vec<u8>) -> Result<Vec<u8>> {
    let img = image::RgbImage::from_raw(width, height, buf)
        .ok_or_else(|| Error::invalid("plot: the buffer is not width x height x 3"))?;
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| Error::invalid(format!("PNG encoding: {e}")))?;
    Ok(png)
}

/// Draw text onto an RGB8 buffer (nothing without a font).
pub fn draw_text(
    buf: &mut [u8],
    width: u32,
    height: u32,
    items: &[(String, i32, i32)],
    size: u32,
) -> Result<()> {
    if !labelled() {
        return Ok(());
    }
    let fail = |e: String| Error::invalid(format!("plot: {e}"));
    let root = BitMapBackend::with_buffer(buf, (width, height)).into_drawing_area();
    for (s, x, y) in items {
        root.draw(&Text::new(s.as_str(), (*x, *y), ("sans-serif", size)))
            .map_err(|e| fail(e.to_string()))?;
    }
    root.present().map_err(|e| fail(e.to_string()))?;
    Ok(())
}

/// Write a report's files into `dir` (made if missing), each atomically;
/// when one fails, the ones this call wrote are removed again (and `dir`,
/// if this call made it), so a failed report leaves no partial set.
pub fn write_files(dir: &Path, files: &[(String, Vec<u8>)]) -> Result<Vec<PathBuf>> {
    if dir.exists() && !dir.is_dir() {
        return Err(Error::invalid(format!(
            "{}: exists and is not a directory",
            dir.display()
        )));
    }
    let created = !dir.exists();
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut done: Vec<PathBuf> = Vec::new();
    for (name, bytes) in files {
        let p = dir.join(name);
        if let Err(e) = write_file_atomic(&p, |w| w.write_all(bytes)) {
            for d in &done {
                let _ = std::fs::remove_file(d);
            }
            if created {
                let _ = std::fs::remove_dir(dir);
            }
            return Err(e);
        }
        done.push(p);
    }
    Ok(done)
}

/// Check that a report's directory can be made or used, before the work.
pub fn check_dir(dir: &Path) -> Result<()> {
    if dir.exists() {
        if !dir.is_dir() {
            return Err(Error::invalid(format!(
                "{}: exists and is not a directory",
                dir.display()
            )));
        }
        return Ok(());
    }
    // The nearest existing ancestor must be a directory.
    let mut p = dir.parent();
    while let Some(a) = p {
        if a.as_os_str().is_empty() || a.is_dir() {
            return Ok(());
        }
        if a.exists() {
            return Err(Error::invalid(format!(
                "{}: {} is not a directory",
                dir.display(),
                a.display()
            )));
        }
        p = a.parent();
    }
    Ok(())
}

/// Least squares `y = a + b x`: `(b, a)`, or `None` with fewer than two
/// distinct `x`.
pub fn fit_line(pts: &[(f64, f64)]) -> Option<(f64, f64)> {
    let pts: Vec<&(f64, f64)> = pts
        .iter()
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .collect();
    // (`strahl perf`'s growth fits and `strahl converge`'s slopes.)
    let n = pts.len() as f64;
    if pts.len() < 2 {
        return None;
    }
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx) * (p.0 - mx)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    if sxx <= 1e-12 * n {
        return None;
    }
    let b = sxy / sxx;
    Some((b, my - b * mx))
}

/// A CSV field: quoted when it has a comma, quote or newline.
pub fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fit_recovers_a_line() {
        let pts: Vec<(f64, f64)> = (0..5).map(|i| (i as f64, 2.0 - 0.5 * i as f64)).collect();
        let (b, a) = fit_line(&pts).unwrap();
        assert!((b + 0.5).abs() < 1e-12 && (a - 2.0).abs() < 1e-12);
        assert!(fit_line(&[(1.0, 1.0)]).is_none());
        assert!(fit_line(&[(1.0, 1.0), (1.0, 2.0)]).is_none());
    }

    #[test]
    fn short_numbers() {
        assert_eq!(short(0.05), "0.05");
        assert_eq!(short(123.456), "123");
        assert_eq!(short(1.5), "1.5");
        assert_eq!(short(1e-5), "1e-5");
        assert_eq!(short(2.5e6), "2.5e6");
    }

    #[test]
    fn charts_encode() {
        let p = Panel {
            title: "t".into(),
            x_desc: "x".into(),
            y_desc: "y".into(),
            log_x: true,
            log_y: true,
            series: vec![Series {
                label: "a".into(),
                points: vec![(1.0, 1.0), (10.0, 0.1), (0.0, 1.0)],
                line: true,
                point_labels: vec![],
                ..Default::default()
            }],
            legend: Some(SeriesLabelPosition::UpperRight),
        };
        let png = chart_png(&[p.clone(), p.clone()], 2, 400, 200).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        // Every marker, with and without a line, coloured by index.
        let mut q = p;
        q.series = Marker::ALL
            .iter()
            .enumerate()
            .map(|(i, &m)| Series {
                label: format!("{m:?}"),
                points: vec![(1.0 + i as f64, 2.0), (3.0, 1.0 + i as f64)],
                line: i % 2 == 0,
                color: Some(i / 2),
                marker: m,
                ..Default::default()
            })
            .collect();
        let png = chart_png(&[q], 1, 400, 300).unwrap();
        assert_eq!(&png[1..4], b"PNG");
    }
}
