//! PNG figures in the spirit of the paper's Figs. 3–7 (joint and task-space tracking,
//! tracking errors, torques; FARC against PD), drawn with plotters and an embedded font
//! (no system font needed).

use std::path::Path;
use std::sync::Once;

use anyhow::{Context, Result};
use plotters::prelude::*;
use plotters::style::FontStyle;

use closed_loop::runner::Row;

const FONT: &str = "sans-serif";

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, epaint_default_fonts::UBUNTU_LIGHT)
            .map_err(|_| ())
            .expect("embedded font is valid");
    });
}

/// One line on a panel.
pub struct Series {
    pub label: String,
    pub color: RGBColor,
    pub dashed: bool,
    pub points: Vec<(f64, f64)>,
}

/// One chart: a set of lines over a shared x axis.
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Equal axis scales (for x-y paths): one metre is as many pixels on x as on y.
    pub equal_aspect: bool,
    /// Vertical markers: at x, with a label (e.g. the switch to orbit).
    pub marks: Vec<(f64, String)>,
}

/// A tick label without "-0" (a negative zero, or a value rounding to zero from below).
fn tick(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    match s.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
        _ => s,
    }
}

/// Decimals for ticks about `span / 20` apart to differ, none wasted on wide ranges.
fn tick_decimals(span: f64) -> usize {
    (-(span / 20.0).log10()).ceil().clamp(0.0, 12.0) as usize
}

/// The corner of an x-y plot with the fewest points near it (boxes of 35 % x 30 % of the
/// ranges), for the legend.
fn emptiest_corner(
    panel: &Panel,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
) -> SeriesLabelPosition {
    let (wx, wy) = (0.35 * (x1 - x0), 0.30 * (y1 - y0));
    let corners = [
        (SeriesLabelPosition::UpperRight, x1 - wx, x1, y1 - wy, y1),
        (SeriesLabelPosition::UpperLeft, x0, x0 + wx, y1 - wy, y1),
        (SeriesLabelPosition::LowerRight, x1 - wx, x1, y0, y0 + wy),
        (SeriesLabelPosition::LowerLeft, x0, x0 + wx, y0, y0 + wy),
    ];
    let count = |(a, b, c, d): (f64, f64, f64, f64)| {
        panel
            .series
            .iter()
            .flat_map(|s| s.points.iter())
            .filter(|&&(x, y)| x >= a && x <= b && y >= c && y <= d)
            .count()
    };
    let mut best = (usize::MAX, SeriesLabelPosition::UpperRight);
    for (pos, a, b, c, d) in corners {
        let n = count((a, b, c, d));
        if n < best.0 {
            best = (n, pos);
        }
    }
    best.1
}

pub const BLUE: RGBColor = RGBColor(31, 119, 180);
pub const RED: RGBColor = RGBColor(214, 39, 40);
pub const GREEN: RGBColor = RGBColor(44, 160, 44);
pub const GREY: RGBColor = RGBColor(90, 90, 90);
pub const ORANGE: RGBColor = RGBColor(255, 127, 14);

/// Fraction of a time plot's y range added on top per legend entry (at least 0.2), where
/// the legend goes.
const LEGEND_HEADROOM_PER_ENTRY: f64 = 0.13;

/// The axis ranges of `panel`, padded 5 % (and [`LEGEND_HEADROOM_PER_ENTRY`] per legend entry on top of a time plot); with `pixels` (the plotting area's width and
/// height), the ranges of an equal-aspect panel are widened to one scale on both axes.
fn bounds(panel: &Panel, pixels: Option<(u32, u32)>) -> ((f64, f64), (f64, f64)) {
    let mut xr = (f64::INFINITY, f64::NEG_INFINITY);
    let mut yr = (f64::INFINITY, f64::NEG_INFINITY);
    for s in &panel.series {
        for &(x, y) in &s.points {
            if x.is_finite() && y.is_finite() {
                xr = (xr.0.min(x), xr.1.max(x));
                yr = (yr.0.min(y), yr.1.max(y));
            }
        }
    }
    if !xr.0.is_finite() {
        return ((0.0, 1.0), (-1.0, 1.0));
    }
    let pad = |(a, b): (f64, f64)| {
        let span = (b - a).abs();
        if span <= 1e-12 * a.abs().max(b.abs()).max(1.0) {
            // A flat line: a visible band around it, not a range of rounding errors.
            let h = (0.05 * a.abs()).max(0.05);
            return (a - h, b + h);
        }
        (a - 0.05 * span, b + 0.05 * span)
    };
    let (mut xr, mut yr) = (pad(xr), pad(yr));
    if !panel.equal_aspect {
        // Headroom above the curves for the legend (upper right).
        let entries = panel.series.len() + panel.marks.len();
        yr.1 += (LEGEND_HEADROOM_PER_ENTRY * entries as f64).max(0.2) * (yr.1 - yr.0);
    }
    let pixels = pixels.filter(|_| panel.equal_aspect);
    if let Some((w, h)) = pixels {
        // Units per pixel equal on both axes: widen the tighter one about its centre.
        let (w, h) = (f64::from(w.max(1)), f64::from(h.max(1)));
        let upp = ((xr.1 - xr.0) / w).max((yr.1 - yr.0) / h);
        let (cx, cy) = ((xr.0 + xr.1) / 2.0, (yr.0 + yr.1) / 2.0);
        xr = (cx - upp * w / 2.0, cx + upp * w / 2.0);
        yr = (cy - upp * h / 2.0, cy + upp * h / 2.0);
    }
    (xr, yr)
}

/// Draw panels in a grid with `cols` columns into a PNG of `width` x `height` pixels.
pub fn draw(
    path: &Path,
    title: &str,
    panels: &[Panel],
    cols: usize,
    size: (u32, u32),
) -> Result<()> {
    register_font();
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(title, (FONT, 26))?;
    let rows = panels.len().div_ceil(cols);
    let areas = root.split_evenly((rows, cols));
    for (panel, area) in panels.iter().zip(areas.iter()) {
        // The plotting area inside the caption (~26 px), the margins (8 px each side) and
        // the label areas (70 px left, 36 px below).
        let (aw, ah) = area.dim_in_pixel();
        let plot_px = (aw.saturating_sub(70 + 16), ah.saturating_sub(36 + 16 + 26));
        let ((x0, x1), (y0, y1)) = bounds(panel, Some(plot_px));
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, (FONT, 18))
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        // Enough decimals for ticks ~span/20 apart to differ (delta near 1 moves by 1e-5),
        // none wasted on wide ranges, and no "-0".
        let (xd, yd) = (tick_decimals(x1 - x0), tick_decimals(y1 - y0));
        let x_fmt = move |v: &f64| tick(*v, xd);
        let y_fmt = move |v: &f64| tick(*v, yd);
        chart
            .configure_mesh()
            .x_desc(&panel.x_label)
            .y_desc(&panel.y_label)
            .x_label_formatter(&x_fmt)
            .y_label_formatter(&y_fmt)
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 14))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        for (x, label) in &panel.marks {
            let grey = ShapeStyle::from(&GREY).stroke_width(1);
            chart
                .draw_series(DashedLineSeries::new([(*x, y0), (*x, y1)], 4, 4, grey))?
                .label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], GREY));
        }
        // Solid lines first, dashed ones (references) on top: a reference stays visible
        // where the actual path lies on it.
        let ordered = panel
            .series
            .iter()
            .filter(|s| !s.dashed)
            .chain(panel.series.iter().filter(|s| s.dashed));
        for s in ordered {
            let style = ShapeStyle::from(&s.color).stroke_width(2);
            let pts = s
                .points
                .iter()
                .copied()
                .filter(|(x, y)| x.is_finite() && y.is_finite());
            let color = s.color;
            if s.dashed {
                chart
                    .draw_series(DashedLineSeries::new(pts, 6, 4, style))?
                    .label(&s.label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color));
            } else {
                chart
                    .draw_series(LineSeries::new(pts, style))?
                    .label(&s.label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color));
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(GREY)
            .label_font((FONT, 13))
            .position(if panel.equal_aspect {
                emptiest_corner(panel, (x0, x1), (y0, y1))
            } else {
                SeriesLabelPosition::UpperRight
            })
            .draw()?;
    }
    root.present()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Decimate to at most ~2000 points per line (plots only; the CSV keeps every row).
fn stride(rows: &[Row]) -> usize {
    (rows.len() / 2000).max(1)
}

fn line(
    rows: &[Row],
    label: &str,
    color: RGBColor,
    dashed: bool,
    f: impl Fn(&Row) -> f64,
) -> Series {
    Series {
        label: label.to_string(),
        color,
        dashed,
        points: rows
            .iter()
            .step_by(stride(rows))
            .map(|r| (r.t, f(r)))
            .collect(),
    }
}

fn panel(title: &str, y: &str, series: Vec<Series>) -> Panel {
    Panel {
        title: title.into(),
        x_label: "t (s)".into(),
        y_label: y.into(),
        series,
        equal_aspect: false,
        marks: Vec::new(),
    }
}

/// Joint and task-space tracking of one run (the layout of the paper's Figs. 3–6):
/// q1, q2 against their references, x and y against theirs, and the x-y path.
pub fn tracking_figure(path: &Path, title: &str, rows: &[Row]) -> Result<()> {
    let n = rows.first().map_or(0, |r| r.q.len());
    let mut panels = Vec::new();
    for i in 0..n {
        panels.push(panel(
            &format!("joint {}", i + 1),
            "q (rad)",
            vec![
                line(rows, "reference", RED, true, |r| r.q_ref[i]),
                line(rows, "actual", BLUE, false, |r| r.q[i]),
            ],
        ));
    }
    for (k, name) in ["x", "y"].into_iter().enumerate() {
        panels.push(panel(
            &format!("end effector {name} (base frame)"),
            &format!("{name} (m)"),
            vec![
                line(rows, "reference", RED, true, |r| r.ee_ref[k]),
                line(rows, "actual", BLUE, false, |r| r.ee[k]),
            ],
        ));
    }
    let s = stride(rows);
    panels.push(Panel {
        title: "end-effector path".into(),
        x_label: "x (m)".into(),
        y_label: "y (m)".into(),
        series: vec![
            Series {
                label: "reference".into(),
                color: RED,
                dashed: true,
                points: rows
                    .iter()
                    .step_by(s)
                    .map(|r| (r.ee_ref[0], r.ee_ref[1]))
                    .collect(),
            },
            Series {
                label: "actual".into(),
                color: BLUE,
                dashed: false,
                points: rows.iter().step_by(s).map(|r| (r.ee[0], r.ee[1])).collect(),
            },
        ],
        equal_aspect: true,
        marks: Vec::new(),
    });
    panels.push(panel(
        "joint torques",
        "tau (N m)",
        (0..n)
            .map(|i| {
                line(
                    rows,
                    &format!("tau_{}", i + 1),
                    [BLUE, RED, GREEN, ORANGE][i % 4],
                    false,
                    |r| r.tau[i],
                )
            })
            .collect(),
    ));
    draw(path, title, &panels, 2, (1400, 1200))
}

/// Tracking errors of several runs (the paper's Fig. 7): e_x, e_y and each e_qi, one row
/// each, all runs on common axes on the left and the first run alone at its own scale on the
/// right (a PD's error in orbit is ~1000x FARC's: on common axes FARC's is a flat line).
/// Dashed vertical lines mark `marks` (time \[s\], label: the switches to orbit).
pub fn error_figure(
    path: &Path,
    title: &str,
    runs: &[(&str, &[Row])],
    marks: &[(f64, String)],
) -> Result<()> {
    let colors = [BLUE, RED, GREEN, ORANGE];
    let n = runs
        .first()
        .and_then(|(_, r)| r.first())
        .map_or(0, |r| r.q.len());
    /// A plotted quantity: title, unit, value of a row.
    type Quantity = (String, &'static str, Box<dyn Fn(&Row) -> f64>);
    let mut quantities: Vec<Quantity> = Vec::new();
    for (k, name) in ["x", "y"].into_iter().enumerate() {
        quantities.push((
            format!("task error e_{name}"),
            "m",
            Box::new(move |r: &Row| r.ee_ref[k] - r.ee[k]),
        ));
    }
    for i in 0..n {
        quantities.push((
            format!("joint error e_q{}", i + 1),
            "rad",
            Box::new(move |r: &Row| r.q_ref[i] - r.q[i]),
        ));
    }
    let mut panels = Vec::new();
    for (name, unit, f) in &quantities {
        let mut all = panel(
            name,
            unit,
            runs.iter()
                .enumerate()
                .map(|(c, (label, rows))| line(rows, label, colors[c % 4], false, f))
                .collect(),
        );
        all.marks = marks.to_vec();
        panels.push(all);
        if let Some((label, rows)) = runs.first().filter(|_| runs.len() > 1) {
            let mut alone = panel(
                &format!("{name}: {label} alone (its own scale)"),
                unit,
                vec![line(rows, label, colors[0], false, f)],
            );
            alone.marks = marks.to_vec();
            panels.push(alone);
        }
    }
    let cols = if runs.len() > 1 { 2 } else { 1 };
    let height = 300 * panels.len().div_ceil(cols) as u32;
    draw(path, title, &panels, cols, (1400, height.max(600)))
}

/// Base pose in orbit (x0, y0, theta0) of one or more runs.
pub fn base_figure(path: &Path, title: &str, runs: &[(&str, &[Row])]) -> Result<()> {
    let colors = [BLUE, RED, GREEN, ORANGE];
    let panels: Vec<Panel> = [("x0", "m"), ("y0", "m"), ("theta0", "rad")]
        .iter()
        .enumerate()
        .map(|(k, (name, unit))| {
            panel(
                &format!("base {name}"),
                unit,
                runs.iter()
                    .enumerate()
                    .map(|(c, (label, rows))| {
                        line(rows, label, colors[c % 4], false, |r| r.base[k])
                    })
                    .collect(),
            )
        })
        .collect();
    draw(path, title, &panels, 3, (1500, 450))
}

/// The controller's adaptive state and live prediction error over time (from its
/// `/diagnostics`, one point per status) of one or more runs: `delta`; the Frobenius norms
/// of `theta_u` and `theta_w`; their largest components; the largest
/// robust-gain estimate; the fraction of periods at the torque limit; and the RMS relative
/// prediction error of `U_hat + W_hat tau` (1 = predicts nothing). Missing values are left
/// out, and a panel that no run has a value for.
pub fn adaptive_figure(
    path: &Path,
    title: &str,
    runs: &[(&str, &[crate::analysis::AdaptiveSample])],
) -> Result<()> {
    use crate::analysis::AdaptiveSample;
    let colors = [BLUE, RED, GREEN, ORANGE];
    let series = |label: String,
                  c: usize,
                  dashed: bool,
                  s: &[AdaptiveSample],
                  f: fn(&AdaptiveSample) -> Option<f64>| Series {
        label,
        color: colors[c % 4],
        dashed,
        points: s.iter().filter_map(|a| f(a).map(|v| (a.t, v))).collect(),
    };
    let one = |title: &str, y: &str, f: fn(&AdaptiveSample) -> Option<f64>| {
        panel(
            title,
            y,
            runs.iter()
                .enumerate()
                .map(|(c, (label, s))| series(label.to_string(), c, false, s, f))
                .collect(),
        )
    };
    let pair = |title: &str,
                fu: fn(&AdaptiveSample) -> Option<f64>,
                fw: fn(&AdaptiveSample) -> Option<f64>| {
        panel(
            title,
            "",
            runs.iter()
                .enumerate()
                .flat_map(|(c, (label, s))| {
                    [
                        series(format!("{label} theta_u"), 2 * c, false, s, fu),
                        series(format!("{label} theta_w"), 2 * c + 1, false, s, fw),
                    ]
                })
                .collect(),
        )
    };
    let panels: Vec<Panel> = vec![
        one("delta", "delta", |a| a.delta),
        pair(
            "||theta|| (Frobenius)",
            |a| a.theta_u_norm,
            |a| a.theta_w_norm,
        ),
        pair(
            "largest |theta| component",
            |a| a.theta_u_max,
            |a| a.theta_w_max,
        ),
        one("largest robust-gain estimate", "eps_hat", |a| a.eps_hat_max),
        one("periods at the torque limit", "fraction", |a| {
            a.saturated_fraction
        }),
        one(
            "prediction error |H[U_hat + W_hat tau] - H[qdd]| / |H[qdd]| (RMS, window)",
            "relative",
            |a| a.prediction_error,
        ),
    ];
    // A quantity no run has (the offline soak has no live prediction error) gets no panel.
    let panels: Vec<Panel> = panels
        .into_iter()
        .filter(|p| p.series.iter().any(|s| !s.points.is_empty()))
        .collect();
    draw(path, title, &panels, 2, (1400, 1200))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_never_show_negative_zero() {
        assert_eq!(tick(-0.0, 1), "0.0");
        assert_eq!(tick(-0.00004, 3), "0.000");
        assert_eq!(tick(-0.25, 2), "-0.25");
        assert_eq!(tick(-10.0, 0), "-10");
    }

    /// An x-y path is drawn with one scale on both axes: as many units per pixel on x as
    /// on y, whatever the plotting area's shape, and the path still inside.
    #[test]
    fn equal_aspect_panels_have_one_scale_per_pixel_on_both_axes() {
        let circle: Vec<(f64, f64)> = (0..100)
            .map(|k| {
                let a = k as f64 * 0.0628;
                (0.85 + 0.3 * a.cos(), 0.3 * a.sin())
            })
            .collect();
        let mut p = panel("path", "y", vec![]);
        p.series.push(Series {
            label: "path".into(),
            color: BLUE,
            dashed: false,
            points: circle,
        });
        p.equal_aspect = true;
        for px in [(600, 250), (250, 600), (400, 400)] {
            let ((x0, x1), (y0, y1)) = bounds(&p, Some(px));
            let upp_x = (x1 - x0) / f64::from(px.0);
            let upp_y = (y1 - y0) / f64::from(px.1);
            assert!(
                (upp_x / upp_y - 1.0).abs() < 1e-12,
                "{px:?}: {upp_x} vs {upp_y}"
            );
            assert!(x0 < 0.55 && x1 > 1.15 && y0 < -0.3 && y1 > 0.3, "{px:?}");
        }
    }
}
