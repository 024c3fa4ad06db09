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

/// The document head, title, grid every 0.1 on y (and on x when `x_grid`), the frame and the
/// y axis with its label.
fn open(out: &mut String, title: &str, y_label: &str, x_grid: bool) -> Frame {
    let f = Frame::new();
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

#[cfg(test)]
mod tests {
    use super::*;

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
