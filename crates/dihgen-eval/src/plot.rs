//! Vector (SVG) plots of evaluation results, for papers: the precision–recall curve (the paper's
//! Figure 5) and per-landmark precision and recall (Figure 6), with axes, ticks, labels and a
//! legend. Plain SVG 1.1 text, no fonts or scripts embedded, so any browser or LaTeX
//! toolchain (after conversion) shows it the same.

use std::fmt::Write;

/// One named series with its colour (CSS hex).
#[derive(Debug, Clone)]
pub struct Series {
    pub name: String,
    pub colour: &'static str,
    /// Points in data coordinates; `None` breaks the line (no value there).
    pub points: Vec<Option<(f64, f64)>>,
}

/// The colours of the first and second series (as the PNG plots).
pub(crate) const BLUE: &str = "#1f77b4";
pub(crate) const ORANGE: &str = "#ff7f0e";

const W: f64 = 640.0;
const H: f64 = 480.0;
const LEFT: f64 = 64.0;
const RIGHT: f64 = 24.0;
const TOP: f64 = 40.0;
const BOTTOM: f64 = 72.0;

/// Escapes text for an SVG text node or attribute.
fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Plot area in pixels and the mapping of [0, 1] × [0, 1] into it (y up).
struct Frame {
    x0: f64,
    y0: f64,
    w: f64,
    h: f64,
}

impl Frame {
    fn new() -> Self {
        Self {
            x0: LEFT,
            y0: TOP,
            w: W - LEFT - RIGHT,
            h: H - TOP - BOTTOM,
        }
    }
    fn x(&self, u: f64) -> f64 {
        self.x0 + u.clamp(0.0, 1.0) * self.w
    }
    fn y(&self, v: f64) -> f64 {
        self.y0 + (1.0 - v.clamp(0.0, 1.0)) * self.h
    }
}

/// The document's opening tag, white background and title.
fn head(out: &mut String, title: &str) {
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(out, r#"<rect width="{W}" height="{H}" fill="white"/>"#);
    let _ = writeln!(
        out,
        r#"<text x="{:.1}" y="24" text-anchor="middle" font-size="15">{}</text>"#,
        W / 2.0,
        escape(title)
    );
}

/// The plot area's frame and the y axis label beside it.
fn border(out: &mut String, f: &Frame, y_label: &str) {
    let _ = writeln!(
        out,
        r#"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="none" stroke="black"/>"#,
        f.x0, f.y0, f.w, f.h
    );
    let _ = writeln!(
        out,
        r#"<text transform="translate(18 {:.1}) rotate(-90)" text-anchor="middle">{}</text>"#,
        f.y0 + f.h / 2.0,
        escape(y_label)
    );
}

/// The document head, title, grid every 0.1 on y (and on x when `x_grid`), the frame and the
/// y axis with its label.
fn open(out: &mut String, title: &str, y_label: &str, x_grid: bool) -> Frame {
    let f = Frame::new();
    head(out, title);
    for i in 0..=10 {
        let t = i as f64 / 10.0;
        let _ = writeln!(
            out,
            r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#dddddd"/>"##,
            f.x(0.0),
            f.y(t),
            f.x(1.0),
            f.y(t)
        );
        let _ = writeln!(
            out,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="end">{t:.1}</text>"#,
            f.x0 - 6.0,
            f.y(t) + 4.0
        );
        if x_grid {
            let _ = writeln!(
                out,
                r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#dddddd"/>"##,
                f.x(t),
                f.y(0.0),
                f.x(t),
                f.y(1.0)
            );
            let _ = writeln!(
                out,
                r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{t:.1}</text>"#,
                f.x(t),
                f.y(0.0) + 18.0
            );
        }
    }
    border(out, &f, y_label);
    f
}

/// The legend (one swatch per series) at the bottom right, and the closing tag.
fn close(out: &mut String, series: &[(&str, &str)]) {
    let mut x = W - RIGHT - 150.0 * series.len() as f64;
    for (name, colour) in series {
        let _ = writeln!(
            out,
            r#"<rect x="{x:.1}" y="{:.1}" width="14" height="14" fill="{colour}"/>"#,
            H - 26.0
        );
        let _ = writeln!(
            out,
            r#"<text x="{:.1}" y="{:.1}">{}</text>"#,
            x + 20.0,
            H - 14.0,
            escape(name)
        );
        x += 150.0;
    }
    out.push_str("</svg>\n");
}

/// A line plot of `series` over [0, 1] × [0, 1] (precision against recall): one polyline per
/// unbroken run of points, and a dot at every point.
pub fn lines(title: &str, x_label: &str, y_label: &str, series: &[Series]) -> String {
    let mut out = String::new();
    let f = open(&mut out, title, y_label, true);
    let _ = writeln!(
        out,
        r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
        f.x0 + f.w / 2.0,
        f.y(0.0) + 36.0,
        escape(x_label)
    );
    for s in series {
        for run in s.points.split(|p| p.is_none()) {
            let pts: Vec<String> = run
                .iter()
                .flatten()
                .map(|&(u, v)| format!("{:.2},{:.2}", f.x(u), f.y(v)))
                .collect();
            if pts.len() >= 2 {
                let _ = writeln!(
                    out,
                    r#"<polyline fill="none" stroke="{}" stroke-width="2" points="{}"/>"#,
                    s.colour,
                    pts.join(" ")
                );
            }
        }
        for &(u, v) in s.points.iter().flatten() {
            let _ = writeln!(
                out,
                r#"<circle cx="{:.2}" cy="{:.2}" r="3" fill="{}"/>"#,
                f.x(u),
                f.y(v),
                s.colour
            );
        }
    }
    let names: Vec<(&str, &str)> = series.iter().map(|s| (s.name.as_str(), s.colour)).collect();
    close(&mut out, &names);
    out
}

/// Grouped bars in [0, 1]: one group per category (labelled below, turned 45°), one bar per
/// series within it; `None` leaves the bar out.
pub fn bars(title: &str, y_label: &str, categories: &[String], series: &[Series]) -> String {
    let mut out = String::new();
    let f = open(&mut out, title, y_label, false);
    let n = categories.len().max(1) as f64;
    let group = f.w / n;
    let bar = group * 0.8 / series.len().max(1) as f64;
    for (i, name) in categories.iter().enumerate() {
        let gx = f.x0 + group * i as f64;
        for (k, s) in series.iter().enumerate() {
            if let Some(Some((_, v))) = s.points.get(i) {
                let x = gx + group * 0.1 + bar * k as f64;
                let _ = writeln!(
                    out,
                    r#"<rect x="{x:.2}" y="{:.2}" width="{bar:.2}" height="{:.2}" fill="{}"/>"#,
                    f.y(*v),
                    f.y(0.0) - f.y(*v),
                    s.colour
                );
            }
        }
        let (tx, ty) = (gx + group / 2.0, f.y(0.0) + 10.0);
        let _ = writeln!(
            out,
            r#"<text transform="translate({tx:.1} {ty:.1}) rotate(45)" font-size="10">{}</text>"#,
            escape(name)
        );
    }
    let names: Vec<(&str, &str)> = series.iter().map(|s| (s.name.as_str(), s.colour)).collect();
    close(&mut out, &names);
    out
}

/// Weight of the past in the smoothed loss curve (an exponential moving average).
pub const LOSS_SMOOTHING: f64 = 0.9;

/// The exponential moving average of `values` with weight `past` on the previous average,
/// bias-corrected so that it starts at the first value (as TensorBoard smooths); non-finite
/// values are skipped and left as they are.
pub fn smooth(values: &[f64], past: f64) -> Vec<f64> {
    let (mut avg, mut norm) = (0.0, 0.0);
    values
        .iter()
        .map(|&v| {
            if !v.is_finite() {
                return v;
            }
            avg = past * avg + (1.0 - past) * v;
            norm = past * norm + (1.0 - past);
            avg / norm
        })
        .collect()
}

/// The smoothed curve of `(iteration, loss)` points: [`smooth`] with [`LOSS_SMOOTHING`].
pub fn smoothed(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let losses: Vec<f64> = points.iter().map(|p| p.1).collect();
    points
        .iter()
        .zip(smooth(&losses, LOSS_SMOOTHING))
        .map(|(p, s)| (p.0, s))
        .collect()
}

/// A round step near `span / 5` (1, 2 or 5 times a power of ten) for axis ticks.
fn tick_step(span: f64) -> f64 {
    let raw = (span / 5.0).max(1e-12);
    let p = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * p)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * p)
}

/// A point a log-scale loss plot can show: finite, with a positive loss.
fn usable(&(i, l): &(f64, f64)) -> bool {
    i.is_finite() && l.is_finite() && l > 0.0
}

/// The axes of a loss plot: the iteration (x, linear, round ticks) against the loss (y, log
/// scale, a grid line and label per decade, and at 2 and 5 times it when the plot spans one
/// decade), spanning the usable points.
struct LogAxes {
    f: Frame,
    x_lo: f64,
    x_hi: f64,
    d_lo: f64,
    d_hi: f64,
}

impl LogAxes {
    fn spanning<'a>(points: impl Iterator<Item = &'a (f64, f64)>) -> Self {
        let all: Vec<(f64, f64)> = points.filter(|p| usable(p)).copied().collect();
        let (mut x_lo, mut x_hi, mut d_lo, mut d_hi) = (0.0, 1.0, 0.0, 1.0);
        if !all.is_empty() {
            let fold = |g: fn(&(f64, f64)) -> f64| {
                all.iter()
                    .map(g)
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                        (a.min(v), b.max(v))
                    })
            };
            (x_lo, x_hi) = fold(|p| p.0);
            // Values within 5 % beyond a decade line do not open another decade (they touch
            // the frame instead): a run starting at exactly 1.001 still plots on 0.1–1.
            let (lo, hi) = fold(|p| p.1.log10());
            (d_lo, d_hi) = ((lo + 0.02).floor(), (hi - 0.02).ceil());
        }
        if x_hi <= x_lo {
            x_hi = x_lo + 1.0;
        }
        if d_hi <= d_lo {
            d_hi = d_lo + 1.0;
        }
        Self {
            f: Frame::new(),
            x_lo,
            x_hi,
            d_lo,
            d_hi,
        }
    }

    fn px(&self, i: f64) -> f64 {
        self.f.x((i - self.x_lo) / (self.x_hi - self.x_lo))
    }

    fn py(&self, l: f64) -> f64 {
        self.f.y((l.log10() - self.d_lo) / (self.d_hi - self.d_lo))
    }

    /// The document head, grid, tick labels, frame and axis labels.
    fn draw(&self, out: &mut String, title: &str, y_label: &str) {
        let f = &self.f;
        head(out, title);
        let mut ticks: Vec<f64> = Vec::new();
        for d in (self.d_lo as i32)..=(self.d_hi as i32) {
            ticks.push(10f64.powi(d));
            if self.d_hi - self.d_lo <= 1.0 && (d as f64) < self.d_hi {
                ticks.extend([2.0, 5.0].map(|m| m * 10f64.powi(d)));
            }
        }
        for v in ticks {
            let y = self.py(v);
            let _ = writeln!(
                out,
                r##"<line x1="{:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#dddddd"/>"##,
                f.x(0.0),
                f.x(1.0)
            );
            let _ = writeln!(
                out,
                r#"<text x="{:.1}" y="{:.1}" text-anchor="end">{v}</text>"#,
                f.x0 - 6.0,
                y + 4.0
            );
        }
        let step = tick_step(self.x_hi - self.x_lo);
        let mut t = (self.x_lo / step).ceil() * step;
        while t <= self.x_hi + 1e-9 * step {
            let x = self.px(t);
            let _ = writeln!(
                out,
                r##"<line x1="{x:.1}" y1="{:.1}" x2="{x:.1}" y2="{:.1}" stroke="#dddddd"/>"##,
                f.y(0.0),
                f.y(1.0)
            );
            let _ = writeln!(
                out,
                r#"<text x="{x:.1}" y="{:.1}" text-anchor="middle">{t}</text>"#,
                f.y(0.0) + 18.0
            );
            t += step;
        }
        border(out, f, y_label);
        let _ = writeln!(
            out,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">iteration</text>"#,
            f.x0 + f.w / 2.0,
            f.y(0.0) + 36.0
        );
    }

    /// One polyline per unbroken run of usable points (`dash`: extra attributes).
    fn polyline(
        &self,
        out: &mut String,
        points: &[(f64, f64)],
        colour: &str,
        width: f64,
        dash: &str,
    ) {
        for run in points.split(|p| !usable(p)) {
            if run.len() >= 2 {
                let pts: Vec<String> = run
                    .iter()
                    .map(|&(i, l)| format!("{:.2},{:.2}", self.px(i), self.py(l)))
                    .collect();
                let _ = writeln!(
                    out,
                    r#"<polyline fill="none" stroke="{colour}" stroke-width="{width}"{dash} points="{}"/>"#,
                    pts.join(" ")
                );
            }
        }
    }
}

/// A training-loss plot on [`LogAxes`]: the per-iteration loss (light), its smoothed curve
/// ([`smooth`] with [`LOSS_SMOOTHING`]), the validation loss (dots and line) and, dashed, the
/// smoothed loss of predicting zeros on the same batches (a run near it has learnt nothing).
/// Points with a loss that is not a positive number are left out (a gap), so one NaN does not
/// hide the rest and the first spike does not flatten the curve.
pub fn loss_curve(
    title: &str,
    train: &[(f64, f64)],
    validation: &[(f64, f64)],
    zeros: &[(f64, f64)],
) -> String {
    let axes = LogAxes::spanning(train.iter().chain(validation).chain(zeros));
    let mut out = String::new();
    axes.draw(&mut out, title, "loss (log scale)");
    const LIGHT: &str = "#aec7e8";
    const GREY: &str = "#7f7f7f";
    axes.polyline(
        &mut out,
        &smoothed(zeros),
        GREY,
        1.5,
        r#" stroke-dasharray="6 4""#,
    );
    axes.polyline(&mut out, train, LIGHT, 1.0, "");
    axes.polyline(&mut out, &smoothed(train), BLUE, 2.0, "");
    axes.polyline(&mut out, validation, ORANGE, 2.0, "");
    for &(i, l) in validation.iter().filter(|p| usable(p)) {
        let _ = writeln!(
            out,
            r#"<circle cx="{:.2}" cy="{:.2}" r="3" fill="{ORANGE}"/>"#,
            axes.px(i),
            axes.py(l)
        );
    }
    let mut legend = vec![("loss", LIGHT), ("smoothed", BLUE), ("validation", ORANGE)];
    if !zeros.is_empty() {
        legend.push(("all-zeros loss", GREY));
    }
    close(&mut out, &legend);
    out
}

/// Colours of the runs of [`loss_comparison`], in order (then repeated).
const RUN_COLOURS: [&str; 8] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf",
];

/// Several runs' smoothed loss curves on one plot of [`LogAxes`] (`dihgen plot losses`), each in
/// its own colour and named in a legend inside the plot's bottom left corner.
pub fn loss_comparison(title: &str, y_label: &str, runs: &[(String, Vec<(f64, f64)>)]) -> String {
    let smooth_runs: Vec<Vec<(f64, f64)>> = runs.iter().map(|r| smoothed(&r.1)).collect();
    let axes = LogAxes::spanning(smooth_runs.iter().flatten());
    let mut out = String::new();
    axes.draw(&mut out, title, y_label);
    for (k, points) in smooth_runs.iter().enumerate() {
        axes.polyline(
            &mut out,
            points,
            RUN_COLOURS[k % RUN_COLOURS.len()],
            2.0,
            "",
        );
    }
    // Loss curves fall: the bottom left corner is where they are not.
    let (x, n) = (axes.f.x0 + 10.0, runs.len() as f64);
    let top = axes.f.y0 + axes.f.h - 10.0 - 18.0 * n;
    let _ = writeln!(
        out,
        r##"<rect x="{:.1}" y="{:.1}" width="220" height="{:.1}" fill="white" fill-opacity="0.85" stroke="#dddddd"/>"##,
        x - 4.0,
        top - 4.0,
        18.0 * n + 6.0
    );
    for (k, (name, _)) in runs.iter().enumerate() {
        let y = top + 18.0 * k as f64;
        let colour = RUN_COLOURS[k % RUN_COLOURS.len()];
        let _ = writeln!(
            out,
            r#"<rect x="{x:.1}" y="{:.1}" width="14" height="4" fill="{colour}"/>"#,
            y + 5.0
        );
        let _ = writeln!(
            out,
            r#"<text x="{:.1}" y="{:.1}">{}</text>"#,
            x + 20.0,
            y + 11.0,
            escape(name)
        );
    }
    out.push_str("</svg>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_loss_plot_has_log_axes_labels_a_smoothed_curve_and_the_validation_loss() {
        // A spike at the start, then a fall from 200 to 2; one NaN; validation every 10.
        let train: Vec<(f64, f64)> = (1..=50)
            .map(|i| {
                let l = if i == 1 {
                    5000.0
                } else {
                    200.0 * (-(i as f64) / 10.8).exp()
                };
                (i as f64, if i == 20 { f64::NAN } else { l })
            })
            .collect();
        let val: Vec<(f64, f64)> = (1..=5)
            .map(|k| (10.0 * k as f64, 150.0 / k as f64))
            .collect();
        let zeros: Vec<(f64, f64)> = (1..=50).map(|i| (i as f64, 150.0)).collect();
        let svg = loss_curve("RPM-2S", &train, &val, &zeros);
        assert!(svg.contains(">iteration</text>") && svg.contains(">loss (log scale)</text>"));
        // One label per decade from 1 to 10,000, x ticks every 10 iterations.
        for d in ["1", "10", "100", "1000", "10000"] {
            assert!(svg.contains(&format!(">{d}</text>")), "decade {d}");
        }
        for t in ["10", "20", "30", "40", "50"] {
            assert!(
                svg.contains(&format!("text-anchor=\"middle\">{t}</text>")),
                "tick {t}"
            );
        }
        // The NaN breaks the raw curve in two; the smoothed curve too; the validation line and
        // the dashed all-zeros line are one each.
        assert_eq!(svg.matches("<polyline").count(), 2 + 2 + 1 + 1);
        assert_eq!(svg.matches("stroke-dasharray").count(), 1);
        assert!(svg.contains(">all-zeros loss</text>"));
        assert!(!loss_curve("", &train, &val, &[]).contains("all-zeros"));
        assert_eq!(svg.matches("<circle").count(), 5);
        assert!(svg.contains(">smoothed</text>") && svg.contains(">validation</text>"));
        // The smoothed curve starts at the first value and follows the fall.
        let s = smooth(&[4.0, 2.0, f64::NAN, 2.0], 0.5);
        assert_eq!(s[0], 4.0);
        assert!(s[1] < 4.0 && s[1] > 2.0 && s[2].is_nan() && s[3] < s[1]);
    }

    #[test]
    fn a_loss_comparison_draws_one_named_curve_per_run_with_ticks_inside_a_decade() {
        let run = |scale: f64| -> Vec<(f64, f64)> {
            (1..=100)
                .map(|i| (i as f64, scale * (1.0 - i as f64 / 200.0)))
                .collect()
        };
        let runs = vec![
            ("lr 1e-5".to_string(), run(0.9)),
            ("lr <1e-4>".to_string(), run(0.6)),
        ];
        let svg = loss_comparison("sweep", "loss ÷ all-zeros loss", &runs);
        assert!(svg.starts_with("<svg ") && svg.ends_with("</svg>\n"));
        assert_eq!(svg.matches("<polyline").count(), 2);
        assert!(svg.contains(">lr 1e-5</text>") && svg.contains(">lr &lt;1e-4&gt;</text>"));
        assert!(svg.contains(">loss ÷ all-zeros loss</text>") && svg.contains(">iteration</text>"));
        // 0.3–0.9 lies within one decade: labels at 0.1, 0.2, 0.5 and 1.
        for v in ["0.1", "0.2", "0.5", "1"] {
            assert!(
                svg.contains(&format!("text-anchor=\"end\">{v}</text>")),
                "tick {v}"
            );
        }
    }

    #[test]
    fn a_line_plot_maps_points_into_the_frame_and_breaks_at_gaps() {
        let s = Series {
            name: "complete <body>".into(),
            colour: BLUE,
            points: vec![Some((0.0, 1.0)), Some((1.0, 0.0)), None, Some((0.5, 0.5))],
        };
        let svg = lines("PR", "recall", "precision", &[s]);
        assert!(svg.starts_with("<svg ") && svg.ends_with("</svg>\n"));
        assert_eq!(svg.matches("<polyline").count(), 1);
        assert_eq!(svg.matches("<circle").count(), 3);
        // (0, 1) is the top-left corner of the plot area, (1, 0) the bottom right.
        let f = Frame::new();
        assert!(svg.contains(&format!(
            "points=\"{:.2},{:.2} {:.2},{:.2}\"",
            f.x0,
            f.y0,
            f.x0 + f.w,
            f.y0 + f.h
        )));
        assert!(svg.contains("complete &lt;body&gt;"));
    }

    #[test]
    fn bars_have_one_rect_per_value_and_a_label_per_category() {
        let cats: Vec<String> = ["Nose", "Neck"].iter().map(|s| s.to_string()).collect();
        let p = Series {
            name: "precision".into(),
            colour: BLUE,
            points: vec![Some((0.0, 0.5)), None],
        };
        let r = Series {
            name: "recall".into(),
            colour: ORANGE,
            points: vec![Some((0.0, 1.0)), Some((1.0, 0.25))],
        };
        let svg = bars("per landmark", "value", &cats, &[p, r]);
        // Background, frame, two legend swatches and three bars.
        assert_eq!(svg.matches("<rect").count(), 2 + 2 + 3);
        assert!(svg.contains(">Nose</text>") && svg.contains(">Neck</text>"));
        let f = Frame::new();
        assert!(svg.contains(&format!("height=\"{:.2}\"", f.h)));
        assert!(svg.contains(&format!("height=\"{:.2}\"", f.h * 0.5)));
    }
}
