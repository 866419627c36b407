//! The pages' charts: SVG drawn by plotters (the same library as the PNGs), inlined into the
//! page. Long series are decimated for drawing — per bucket of time its smallest and largest
//! sample, so a spike survives any zoom level the page offers — and never change what a number
//! on the page says (those come from report.json or the verdict).

use plotters::coord::Shift;
use plotters::prelude::*;
use std::fmt::Write as _;

pub const W: u32 = 900;
pub const H: u32 = 300;
/// Buckets per series: 2 points each (their min and max).
pub const BUCKETS: usize = 1200;

pub const BLUE: RGBColor = RGBColor(31, 119, 180);
pub const RED: RGBColor = RGBColor(214, 39, 40);
pub const GREEN: RGBColor = RGBColor(44, 160, 44);
pub const ORANGE: RGBColor = RGBColor(255, 127, 14);
pub const PURPLE: RGBColor = RGBColor(148, 103, 189);
pub const GREY: RGBColor = RGBColor(120, 120, 120);
pub const PALETTE: [RGBColor; 5] = [BLUE, RED, GREEN, ORANGE, PURPLE];

/// A curve: its name, colour and (x, y) points in x order.
pub struct Line {
    pub name: String,
    pub color: RGBColor,
    pub points: Vec<(f64, f64)>,
    pub dashed: bool,
}

impl Line {
    pub fn new(name: &str, color: RGBColor, points: Vec<(f64, f64)>) -> Line {
        Line { name: name.into(), color, points, dashed: false }
    }
    pub fn dashed(mut self) -> Line {
        self.dashed = true;
        self
    }
}

/// What one chart shows besides its lines.
#[derive(Default)]
pub struct Chart<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    /// Horizontal lines (a limit: value, label).
    pub limits: Vec<(f64, String)>,
    /// A shaded span of x (the window a criterion judged).
    pub band: Option<(f64, f64)>,
    /// Vertical markers (events: x, label).
    pub markers: Vec<(f64, String)>,
    /// Metres square (a path in the plane).
    pub equal_axes: bool,
    pub log_x: bool,
    pub log_y: bool,
}

/// `(t, v)` reduced to at most 2 × `buckets` points: each bucket of equal time keeps its smallest
/// and largest sample, in time order. Non-finite samples are dropped (a gap in the line).
pub fn decimate(t: &[f64], v: &[f64], buckets: usize) -> Vec<(f64, f64)> {
    let pts: Vec<(f64, f64)> =
        t.iter().zip(v).map(|(a, b)| (*a, *b)).filter(|p| p.0.is_finite() && p.1.is_finite()).collect();
    if pts.len() <= 2 * buckets || buckets == 0 {
        return pts;
    }
    let (t0, t1) = (pts[0].0, pts[pts.len() - 1].0);
    let width = (t1 - t0).max(f64::MIN_POSITIVE) / buckets as f64;
    let mut out = Vec::with_capacity(2 * buckets);
    let mut i = 0;
    while i < pts.len() {
        let b = (((pts[i].0 - t0) / width) as usize).min(buckets - 1);
        let (mut lo, mut hi) = (i, i);
        let mut j = i;
        while j < pts.len() && (((pts[j].0 - t0) / width) as usize).min(buckets - 1) == b {
            if pts[j].1 < pts[lo].1 {
                lo = j;
            }
            if pts[j].1 > pts[hi].1 {
                hi = j;
            }
            j += 1;
        }
        out.push(pts[lo.min(hi)]);
        if lo != hi {
            out.push(pts[lo.max(hi)]);
        }
        i = j;
    }
    out
}

fn range(lines: &[Line], extra_y: &[f64], log: (bool, bool)) -> ((f64, f64), (f64, f64)) {
    let mut xr = (f64::INFINITY, f64::NEG_INFINITY);
    let mut yr = (f64::INFINITY, f64::NEG_INFINITY);
    for &(x, y) in lines.iter().flat_map(|l| &l.points) {
        if x.is_finite() && (!log.0 || x > 0.0) {
            xr = (xr.0.min(x), xr.1.max(x));
        }
        if y.is_finite() && (!log.1 || y > 0.0) {
            yr = (yr.0.min(y), yr.1.max(y));
        }
    }
    for &y in extra_y.iter().filter(|y| y.is_finite() && (!log.1 || **y > 0.0)) {
        yr = (yr.0.min(y), yr.1.max(y));
    }
    let pad = |r: (f64, f64), log: bool| {
        if !r.0.is_finite() {
            return if log { (1.0, 10.0) } else { (0.0, 1.0) };
        }
        if log {
            return (r.0 / 1.5, r.1 * 1.5);
        }
        let d = (r.1 - r.0).abs().max(r.1.abs() * 1e-6).max(1e-12) * 0.05;
        (r.0 - d, r.1 + d)
    };
    (pad(xr, log.0), pad(yr, log.1))
}

/// The chart as an SVG element (no XML declaration: it goes inside the page).
pub fn svg(c: &Chart, lines: &[Line]) -> String {
    // the layout of the text is measured with the built-in font
    crate::output::font::ensure();
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (W, H)).into_drawing_area();
        // a drawing error leaves a note in the chart's place, never a missing page
        if let Err(e) = draw(&root, c, lines) {
            let _ = root.fill(&WHITE);
            let _ =
                root.draw_text(&format!("chart not drawn: {e}"), &("sans-serif", 14).into_text_style(&root), (10, 20));
        }
        let _ = root.present();
    }
    scalable(&buf, (W, H), c.title)
}

/// plotters' SVG document as an element of the page: without its XML declaration, and with a
/// viewBox in place of its fixed size, so the page scales it (zoom) without drawing it again.
fn scalable(doc: &str, (w, h): (u32, u32), title: &str) -> String {
    let head = format!(r#"<svg width="{w}" height="{h}""#);
    let view = format!(r#"<svg class="chart" viewBox="0 0 {w} {h}" role="img" aria-label="{}""#, super::esc(title));
    let body = doc.split_once("?>").map_or(doc, |(_, b)| b).trim_start();
    body.replacen(&head, &view, 1)
}

type Err = DrawingAreaErrorKind<<SVGBackend<'static> as DrawingBackend>::ErrorType>;

fn draw(root: &DrawingArea<SVGBackend, Shift>, c: &Chart, lines: &[Line]) -> Result<(), String> {
    let e = |x: Err| x.to_string();
    root.fill(&WHITE).map_err(|x| x.to_string())?;
    let limits: Vec<f64> = c.limits.iter().map(|l| l.0).collect();
    let ((mut x0, mut x1), (mut y0, mut y1)) = range(lines, &limits, (c.log_x, c.log_y));
    if c.equal_axes {
        let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        let half = ((x1 - x0) / 2.0).max((y1 - y0) / 2.0 * f64::from(W) / f64::from(H));
        (x0, x1) = (cx - half, cx + half);
        (y0, y1) = (cy - half * f64::from(H) / f64::from(W), cy + half * f64::from(H) / f64::from(W));
    }
    let mut b = ChartBuilder::on(root);
    b.caption(c.title, ("sans-serif", 16)).margin(8).x_label_area_size(36).y_label_area_size(64);
    macro_rules! body {
        ($chart:expr) => {{
            let mut chart = $chart.map_err(|x| x.to_string())?;
            chart
                .configure_mesh()
                .x_desc(c.x_label)
                .y_desc(c.y_label)
                .light_line_style(WHITE.mix(0.0))
                .draw()
                .map_err(|x| x.to_string())?;
            if let Some((a, z)) = c.band {
                let shade = RGBColor(255, 200, 0).mix(0.18).filled();
                chart
                    .draw_series(std::iter::once(Rectangle::new([(a.max(x0), y0), (z.min(x1), y1)], shade)))
                    .map_err(e)?;
            }
            for l in lines {
                let color = l.color;
                let pts = l.points.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite());
                let s = if l.dashed {
                    chart.draw_series(DashedLineSeries::new(pts, 5, 4, color.stroke_width(1))).map_err(e)?
                } else {
                    chart.draw_series(LineSeries::new(pts, color.stroke_width(1))).map_err(e)?
                };
                s.label(l.name.as_str())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2)));
            }
            for (v, label) in c.limits.iter().filter(|l| l.0.is_finite()) {
                chart.draw_series(DashedLineSeries::new([(x0, *v), (x1, *v)], 6, 3, RED.stroke_width(2))).map_err(e)?;
                let at = (x0 + (x1 - x0) * 0.01, *v);
                chart
                    .draw_series(std::iter::once(Text::new(
                        label.clone(),
                        at,
                        ("sans-serif", 12).into_font().color(&RED),
                    )))
                    .map_err(e)?;
            }
            for (t, label) in c.markers.iter().filter(|m| m.0 >= x0 && m.0 <= x1) {
                chart
                    .draw_series(DashedLineSeries::new([(*t, y0), (*t, y1)], 3, 3, PURPLE.stroke_width(1)))
                    .map_err(e)?;
                let at = (*t, y1);
                chart
                    .draw_series(std::iter::once(Text::new(
                        label.clone(),
                        at,
                        ("sans-serif", 11).into_font().color(&PURPLE),
                    )))
                    .map_err(e)?;
            }
            if lines.len() > 1 {
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.85))
                    .border_style(GREY)
                    .position(SeriesLabelPosition::UpperRight)
                    .draw()
                    .map_err(|x| x.to_string())?;
            }
        }};
    }
    match (c.log_x, c.log_y) {
        (false, false) => body!(b.build_cartesian_2d(x0..x1, y0..y1)),
        (false, true) => body!(b.build_cartesian_2d(x0..x1, (y0..y1).log_scale())),
        (true, false) => body!(b.build_cartesian_2d((x0..x1).log_scale(), y0..y1)),
        (true, true) => body!(b.build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())),
    }
    Ok(())
}

/// A row of small bars (counts per second: the misses), as SVG.
pub fn bars(title: &str, y_label: &str, counts: &[u64]) -> String {
    crate::output::font::ensure();
    let pts: Vec<(f64, f64)> = counts.iter().enumerate().map(|(i, n)| (i as f64, *n as f64)).collect();
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (W, H / 2 + 40)).into_drawing_area();
        let _ = root.fill(&WHITE);
        let top = pts.iter().map(|p| p.1).fold(1.0, f64::max) * 1.1;
        let n = counts.len().max(1) as f64;
        if let Ok(mut chart) = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(64)
            .build_cartesian_2d(0.0..n, 0.0..top)
        {
            let _ = chart.configure_mesh().x_desc("t [s]").y_desc(y_label).light_line_style(WHITE.mix(0.0)).draw();
            let _ = chart.draw_series(
                pts.iter().map(|(x, y)| Rectangle::new([(*x + 0.1, 0.0), (*x + 0.9, *y)], RED.mix(0.7).filled())),
            );
        }
        let _ = root.present();
    }
    scalable(&buf, (W, H / 2 + 40), title)
}

/// A small line of the last values of a criterion (the suite page's trend), as inline SVG;
/// points in red where they regressed or failed.
pub fn sparkline(values: &[(Option<f64>, bool)], limit: Option<f64>) -> String {
    let (w, h) = (160.0, 32.0);
    let finite: Vec<f64> = values.iter().filter_map(|v| v.0).chain(limit).filter(|v| v.is_finite()).collect();
    let (lo, hi) = finite.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, v| (a.0.min(*v), a.1.max(*v)));
    let span = if hi > lo { hi - lo } else { 1.0 };
    let x = |i: usize| 4.0 + (w - 8.0) * i as f64 / (values.len().max(2) - 1) as f64;
    let y = |v: f64| h - 4.0 - (h - 8.0) * (v - lo) / span;
    let mut s = format!(r#"<svg class="spark" width="{w}" height="{h}" viewBox="0 0 {w} {h}">"#);
    if let Some(l) = limit.filter(|l| l.is_finite()) {
        let _ = write!(
            s,
            r##"<line x1="0" x2="{w}" y1="{0:.1}" y2="{0:.1}" stroke="#d62728" stroke-dasharray="3 2"/>"##,
            y(l)
        );
    }
    let pts: Vec<String> =
        values.iter().enumerate().filter_map(|(i, v)| v.0.map(|v| format!("{:.1},{:.1}", x(i), y(v)))).collect();
    let _ = write!(s, r##"<polyline fill="none" stroke="#1f77b4" points="{}"/>"##, pts.join(" "));
    for (i, (v, bad)) in values.iter().enumerate() {
        if let Some(v) = v {
            let c = if *bad { "#d62728" } else { "#1f77b4" };
            let _ = write!(s, r#"<circle cx="{:.1}" cy="{:.1}" r="2.5" fill="{c}"/>"#, x(i), y(*v));
        }
    }
    s.push_str("</svg>");
    s
}
