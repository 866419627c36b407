//! PNG plots of traces (plotters, bitmap backend): per controller and overlays of several.

use anyhow::{anyhow, Context, Result};
use common::trace::Sample;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

const W: u32 = 1000;
const H: u32 = 600;
pub const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(0, 0, 0),
];

/// A W×H chart drawn by `draw` on white into an RGB buffer and written to `path` as a PNG: the encoding
/// plotters' own `bitmap_encoder` does through the `image` crate (8-bit RGB, fast deflate,
/// adaptive filtering), by the `png` crate alone, so the files are the same bytes.
fn png_file(path: &Path, draw: impl FnOnce(&DrawingArea<BitMapBackend, Shift>) -> Result<()>) -> Result<()> {
    super::font::ensure();
    let mut rgb = vec![0u8; (W * H * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
        draw(&root)?;
        root.present().map_err(|e| anyhow!("{e}"))?;
    }
    write_png(path, &rgb, W, H)
}

/// 8-bit RGB pixels `rgb` (w×h) to a PNG file.
fn write_png(path: &Path, rgb: &[u8], w: u32, h: u32) -> Result<()> {
    let file = std::fs::File::create(path).with_context(|| format!("writing {}", path.display()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_compression(png::Compression::Fast);
    enc.set_filter(png::FilterType::Sub);
    enc.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
    let mut writer = enc.write_header().with_context(|| format!("writing {}", path.display()))?;
    writer.write_image_data(rgb).with_context(|| format!("writing {}", path.display()))?;
    writer.finish().with_context(|| format!("writing {}", path.display()))
}

/// One curve of a chart.
pub struct Series<'a> {
    pub name: &'a str,
    pub points: Vec<(f64, f64)>,
    pub color: RGBColor,
    pub dashed: bool,
}

fn bounds(series: &[Series]) -> ((f64, f64), (f64, f64)) {
    let mut xr = (f64::INFINITY, f64::NEG_INFINITY);
    let mut yr = (f64::INFINITY, f64::NEG_INFINITY);
    for s in series {
        for &(x, y) in &s.points {
            if x.is_finite() && y.is_finite() {
                xr = (xr.0.min(x), xr.1.max(x));
                yr = (yr.0.min(y), yr.1.max(y));
            }
        }
    }
    let pad = |r: (f64, f64)| {
        if !r.0.is_finite() {
            return (0.0, 1.0);
        }
        let d = (r.1 - r.0).max(1e-12) * 0.05;
        (r.0 - d, r.1 + d)
    };
    (pad(xr), pad(yr))
}

/// A line chart; `equal_axes` keeps metres square for trajectories.
pub fn line_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    equal_axes: bool,
) -> Result<()> {
    line_chart_marked(path, title, x_label, y_label, series, equal_axes, &[])
}

/// A line chart with vertical markers (injections on the time axis: time, label).
pub fn line_chart_marked(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    equal_axes: bool,
    markers: &[(f64, String)],
) -> Result<()> {
    let ((mut x0, mut x1), (mut y0, mut y1)) = bounds(series);
    if equal_axes {
        let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        let half = ((x1 - x0) / 2.0).max((y1 - y0) / 2.0 * W as f64 / H as f64);
        (x0, x1) = (cx - half, cx + half);
        let half_y = half * H as f64 / W as f64;
        (y0, y1) = (cy - half_y, cy + half_y);
    }
    png_file(path, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| anyhow!("{e}"))?;
        chart.configure_mesh().x_desc(x_label).y_desc(y_label).draw().map_err(|e| anyhow!("{e}"))?;
        for s in series {
            let color = s.color;
            let pts = s.points.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite());
            let anno = if s.dashed {
                chart
                    .draw_series(DashedLineSeries::new(pts, 6, 4, color.stroke_width(1)))
                    .map_err(|e| anyhow!("{e}"))?
            } else {
                chart.draw_series(LineSeries::new(pts, color.stroke_width(2))).map_err(|e| anyhow!("{e}"))?
            };
            anno.label(s.name).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
        }
        for (t, label) in markers.iter().filter(|(t, _)| *t >= x0 && *t <= x1) {
            let m = RGBColor(160, 0, 160);
            chart
                .draw_series(DashedLineSeries::new([(*t, y0), (*t, y1)], 4, 4, m.stroke_width(1)))
                .map_err(|e| anyhow!("{e}"))?;
            chart
                .draw_series(std::iter::once(Text::new(
                    label.clone(),
                    (*t, y1 - (y1 - y0) * 0.03),
                    ("sans-serif", 14).into_font().color(&m),
                )))
                .map_err(|e| anyhow!("{e}"))?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        Ok(())
    })
}

fn pts(samples: &[Sample], f: impl Fn(&Sample) -> (f64, f64)) -> Vec<(f64, f64)> {
    samples.iter().map(f).collect()
}

/// Trajectory against the reference, e inside ±P, τ_L/τ_R and σ for one controller.
pub fn controller_plots(dir: &Path, name: &str, s: &[Sample]) -> Result<()> {
    controller_plots_marked(dir, name, s, &[])
}

/// As [`controller_plots`], with markers on the time axes.
pub fn controller_plots_marked(dir: &Path, name: &str, s: &[Sample], markers: &[(f64, String)]) -> Result<()> {
    line_chart(
        &dir.join(format!("trajectory-{name}.png")),
        &format!("{name}: trajectory of T"),
        "X [m]",
        "Y [m]",
        &[
            Series { name: "reference", points: pts(s, |s| (s.xd_m[0], s.xd_m[1])), color: PALETTE[5], dashed: true },
            Series { name: "robot (T)", points: pts(s, |s| (s.z[0], s.z[1])), color: PALETTE[0], dashed: false },
        ],
        true,
    )?;
    line_chart_marked(
        &dir.join(format!("errors-{name}.png")),
        &format!("{name}: tracking error inside the funnel ±P(t)"),
        "t [s]",
        "e [m]",
        &[
            Series { name: "+P", points: pts(s, |s| (s.t_s, s.p_m)), color: PALETTE[5], dashed: true },
            Series { name: "-P", points: pts(s, |s| (s.t_s, -s.p_m)), color: PALETTE[5], dashed: true },
            Series { name: "e_X", points: pts(s, |s| (s.t_s, s.error_m()[0])), color: PALETTE[0], dashed: false },
            Series { name: "e_Y", points: pts(s, |s| (s.t_s, s.error_m()[1])), color: PALETTE[1], dashed: false },
        ],
        false,
        markers,
    )?;
    line_chart_marked(
        &dir.join(format!("torques-{name}.png")),
        &format!("{name}: wheel torques"),
        "t [s]",
        "torque [N·m]",
        &[
            Series { name: "tau_L", points: pts(s, |s| (s.t_s, s.tau_wheel_nm[0])), color: PALETTE[0], dashed: false },
            Series { name: "tau_R", points: pts(s, |s| (s.t_s, s.tau_wheel_nm[1])), color: PALETTE[1], dashed: false },
        ],
        false,
        markers,
    )?;
    line_chart_marked(
        &dir.join(format!("sigma-{name}.png")),
        &format!("{name}: sliding variable"),
        "t [s]",
        "sigma",
        &[
            Series { name: "sigma_X", points: pts(s, |s| (s.t_s, s.sigma[0])), color: PALETTE[0], dashed: false },
            Series { name: "sigma_Y", points: pts(s, |s| (s.t_s, s.sigma[1])), color: PALETTE[1], dashed: false },
        ],
        false,
        markers,
    )
}

/// Overlays of several controllers on one scenario: trajectories, ‖e‖ and τ_u.
pub fn overlay_plots(dir: &Path, scenario: &str, runs: &[(&str, &[Sample])]) -> Result<()> {
    let mut traj = vec![Series {
        name: "reference",
        points: pts(runs[0].1, |s| (s.xd_m[0], s.xd_m[1])),
        color: PALETTE[5],
        dashed: true,
    }];
    let mut err =
        vec![Series { name: "P(t)", points: pts(runs[0].1, |s| (s.t_s, s.p_m)), color: PALETTE[5], dashed: true }];
    let mut tau = Vec::new();
    for (i, (name, s)) in runs.iter().enumerate() {
        let c = PALETTE[i % 5];
        traj.push(Series { name, points: pts(s, |s| (s.z[0], s.z[1])), color: c, dashed: false });
        err.push(Series {
            name,
            points: pts(s, |s| {
                let e = s.error_m();
                (s.t_s, e[0].abs().max(e[1].abs()))
            }),
            color: c,
            dashed: false,
        });
        tau.push(Series { name, points: pts(s, |s| (s.t_s, s.tau_body_nm[0])), color: c, dashed: false });
    }
    line_chart(
        &dir.join("overlay-trajectory.png"),
        &format!("{scenario}: trajectories"),
        "X [m]",
        "Y [m]",
        &traj,
        true,
    )?;
    line_chart(
        &dir.join("overlay-errors.png"),
        &format!("{scenario}: max(|e_X|,|e_Y|) against P(t)"),
        "t [s]",
        "error [m]",
        &err,
        false,
    )?;
    line_chart(
        &dir.join("overlay-torque.png"),
        &format!("{scenario}: tau_u = tau_L + tau_R"),
        "t [s]",
        "torque [N·m]",
        &tau,
        false,
    )
}

/// What the run plots need besides the trace and the tick timings.
pub struct RunPlotInfo<'a> {
    pub controller: &'a str,
    /// Injections on the time axis: (start time, kind).
    pub markers: Vec<(f64, String)>,
    pub misses_per_second: &'a [u64],
    pub deadline_us: f64,
    /// 1, or the ticks per point of a long run's series (each point their maximum).
    pub stride: u64,
}

/// All plots of a rig run: the controller plots, the latency distribution on the "nines" axis
/// (from the run's histograms), wake-up lateness over time and misses per second, injections
/// marked on the time axes. A long run's series has one point per `stride` ticks.
pub fn run_plots(
    dir: &Path,
    p: &RunPlotInfo,
    s: &[Sample],
    ticks: &[crate::run::ticks::TickTiming],
    hists: [&hdrhistogram::Histogram<u64>; 4],
) -> Result<()> {
    let m = &p.markers;
    controller_plots_marked(dir, p.controller, s, m)?;
    let curves: Vec<(&str, &hdrhistogram::Histogram<u64>)> =
        crate::run::ticks::TIMING_NAMES.iter().copied().zip(hists).collect();
    nines_from_histograms(
        &dir.join("latency-nines.png"),
        "latency by percentile (x: 1/(1−p); 10 = p90, 1000 = p99.9)",
        &curves,
    )?;
    let late: Vec<(f64, f64)> = ticks.iter().filter_map(|t| Some((t.t_s, t.lateness_ns? as f64 / 1000.0))).collect();
    if !late.is_empty() {
        let title = if p.stride > 1 {
            format!("wake-up lateness t_wake − t_nominal, max of every {} ticks", p.stride)
        } else {
            "wake-up lateness t_wake − t_nominal per tick".to_string()
        };
        line_chart_marked(
            &dir.join("lateness.png"),
            &title,
            "t [s]",
            "lateness [µs]",
            &[Series { name: "lateness", points: late, color: PALETTE[0], dashed: false }],
            false,
            m,
        )?;
    }
    let per_s = p.misses_per_second;
    // start at zero so the axis shows absolute counts
    let mut steps = vec![(0.0, 0.0)];
    for (i, c) in per_s.iter().enumerate() {
        steps.push((i as f64, *c as f64));
        steps.push((i as f64 + 1.0, *c as f64));
    }
    line_chart_marked(
        &dir.join("misses.png"),
        &format!("deadline misses per second (D = {} µs)", p.deadline_us),
        "t [s]",
        "misses",
        &[Series { name: "misses/s", points: steps, color: PALETTE[1], dashed: false }],
        false,
        m,
    )
}

/// Several HdrHistograms on the "nines" axis (values in ns, drawn in µs).
pub fn nines_from_histograms(path: &Path, title: &str, curves: &[(&str, &hdrhistogram::Histogram<u64>)]) -> Result<()> {
    let mut x_max: f64 = 10.0;
    let mut y_max: f64 = 1.0;
    let mut lines = Vec::new();
    for (i, (name, h)) in curves.iter().enumerate() {
        if h.is_empty() {
            continue;
        }
        let n = h.len() as f64;
        let mut pts = Vec::new();
        let mut x = 0.0f64;
        while x <= n.log10() {
            let q = 1.0 - 10f64.powf(-x);
            pts.push((10f64.powf(x), (h.value_at_quantile(q) as f64 / 1000.0).max(0.1)));
            x += 0.05;
        }
        x_max = x_max.max(n);
        y_max = y_max.max(h.max() as f64 / 1000.0);
        lines.push((*name, pts, PALETTE[i % PALETTE.len()]));
    }
    png_file(path, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d((1f64..x_max).log_scale(), (0.1f64..y_max * 1.5).log_scale())
            .map_err(|e| anyhow!("{e}"))?;
        chart.configure_mesh().x_desc("1/(1−percentile)").y_desc("µs").draw().map_err(|e| anyhow!("{e}"))?;
        for (name, pts, c) in lines {
            chart
                .draw_series(LineSeries::new(pts, c.stroke_width(2)))
                .map_err(|e| anyhow!("{e}"))?
                .label(name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        Ok(())
    })
}

/// `supervisor replay`'s plots: the recorded and the replayed wheel torques over time
/// (`replay-torques.png`) and their difference max(|Δτ_L|, |Δτ_R|) (`replay-delta.png`). Each
/// row is (t, recorded L, recorded R, replayed L, replayed R).
pub fn replay_plots(dir: &Path, rows: &[(f64, [f64; 4])], title: &str) -> Result<()> {
    let col = |i: usize| rows.iter().map(|(t, v)| (*t, v[i])).filter(|p| p.1.is_finite()).collect::<Vec<_>>();
    line_chart(
        &dir.join("replay-torques.png"),
        &format!("wheel torques: recorded vs {title}"),
        "t [s]",
        "τ [N·m]",
        &[
            Series { name: "τ_L recorded", points: col(0), color: PALETTE[0], dashed: false },
            Series { name: "τ_R recorded", points: col(1), color: PALETTE[1], dashed: false },
            Series { name: "τ_L replayed", points: col(2), color: PALETTE[2], dashed: true },
            Series { name: "τ_R replayed", points: col(3), color: PALETTE[3], dashed: true },
        ],
        false,
    )?;
    let delta = rows
        .iter()
        .map(|(t, v)| (*t, (v[2] - v[0]).abs().max((v[3] - v[1]).abs())))
        .filter(|p| p.1.is_finite())
        .collect();
    line_chart(
        &dir.join("replay-delta.png"),
        &format!("max(|Δτ_L|, |Δτ_R|): {title} − recorded"),
        "t [s]",
        "|Δτ| [N·m]",
        &[Series { name: "|Δτ|", points: delta, color: PALETTE[4], dashed: false }],
        false,
    )
}
