//! A small line-chart writer producing SVG text: axes (linear or log10), ticks with labels, light
//! grid lines, a title, axis labels and a legend. Enough for the experiment's figures, no more.

use std::fmt::Write;

/// One line of a chart.
#[derive(Debug, Clone)]
pub struct Series {
    /// legend text
    pub name: String,
    /// (x, y) points, drawn in order; points that cannot be drawn (non-finite, or <= 0 on a log
    /// axis) break the line
    pub points: Vec<(f64, f64)>,
    /// dashed line
    pub dashed: bool,
}

/// Where the legend goes inside the plot area.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Corner {
    /// top right
    TopRight,
    /// bottom left
    BottomLeft,
}

/// An axis: its label, scale and optional fixed range.
#[derive(Debug, Clone)]
pub struct Axis {
    /// label under (x) or beside (y) the axis
    pub label: String,
    /// log10 scale
    pub log: bool,
    /// fixed (lo, hi) instead of the data's range
    pub range: Option<(f64, f64)>,
}

/// A line chart.
#[derive(Debug, Clone)]
pub struct Chart {
    /// title above the plot
    pub title: String,
    /// the horizontal axis
    pub x: Axis,
    /// the vertical axis
    pub y: Axis,
    /// the lines
    pub series: Vec<Series>,
    /// legend position
    pub legend: Corner,
}

const WIDTH: f64 = 760.0;
const HEIGHT: f64 = 500.0;
const LEFT: f64 = 84.0;
const RIGHT: f64 = 24.0;
const TOP: f64 = 48.0;
const BOTTOM: f64 = 64.0;
const COLOURS: [&str; 6] = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b"];

/// Escapes text for SVG.
fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

fn drawable(v: f64, log: bool) -> bool {
    v.is_finite() && (!log || v > 0.0)
}

/// A number as a short tick label (no trailing zeros, scientific outside 1e-4 ..= 1e6).
pub fn tick_label(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-4..1e6).contains(&a) {
        return format!("{v:e}");
    }
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

impl Axis {
    /// The axis range: fixed, or the data's range padded (by 10 % of a decade on a log axis, 5 %
    /// of the span on a linear one); a degenerate range is widened.
    fn bounds(&self, values: &[f64]) -> (f64, f64) {
        if let Some(r) = self.range {
            return r;
        }
        let vals: Vec<f64> = values.iter().copied().filter(|&v| drawable(v, self.log)).collect();
        let (mut lo, mut hi) = vals.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| (l.min(v), h.max(v)));
        if vals.is_empty() {
            (lo, hi) = (1.0, 10.0);
        }
        if self.log {
            let (l, h) = (lo.log10(), hi.log10());
            let pad = ((h - l) * 0.05).max(0.1);
            (10f64.powf(l - pad), 10f64.powf(h + pad))
        } else {
            if hi - lo < 1e-12 {
                (lo, hi) = (lo - 0.5, hi + 0.5);
            }
            let pad = (hi - lo) * 0.05;
            (lo - pad, hi + pad)
        }
    }

    /// Tick positions within (lo, hi): decades (with 2 and 5 when fewer than four decades show)
    /// on a log axis, steps of 1, 2 or 5 x 10^n giving about six ticks on a linear one.
    fn ticks(&self, lo: f64, hi: f64) -> Vec<f64> {
        let inside = |v: f64| v >= lo * (1.0 - 1e-9) && v <= hi * (1.0 + 1e-9);
        if self.log {
            let (d0, d1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
            let mults: &[f64] = if d1 - d0 <= 3 { &[1.0, 2.0, 5.0] } else { &[1.0] };
            let step = if d1 - d0 > 10 { 2 } else { 1 };
            let mut t = Vec::new();
            for d in (d0..=d1).step_by(step) {
                for m in mults {
                    let v = m * 10f64.powi(d);
                    if inside(v) {
                        t.push(v);
                    }
                }
            }
            t
        } else {
            let raw = (hi - lo) / 6.0;
            let mag = 10f64.powf(raw.log10().floor());
            let step = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag);
            let mut i = (lo / step).ceil() as i64;
            let mut t = Vec::new();
            while (i as f64) * step <= hi + step * 1e-9 {
                t.push(i as f64 * step);
                i += 1;
            }
            t
        }
    }
}

/// Maps data values to pixels along one axis.
struct Scale {
    lo: f64,
    hi: f64,
    log: bool,
    p0: f64,
    p1: f64,
}

impl Scale {
    fn at(&self, v: f64) -> f64 {
        let f = if self.log {
            (v.log10() - self.lo.log10()) / (self.hi.log10() - self.lo.log10())
        } else {
            (v - self.lo) / (self.hi - self.lo)
        };
        self.p0 + f * (self.p1 - self.p0)
    }
}

impl Chart {
    /// The chart as an SVG document.
    pub fn to_svg(&self) -> String {
        let xs: Vec<f64> = self.series.iter().flat_map(|s| s.points.iter().map(|p| p.0)).collect();
        let ys: Vec<f64> = self.series.iter().flat_map(|s| s.points.iter().map(|p| p.1)).collect();
        let (x0, x1) = self.x.bounds(&xs);
        let (y0, y1) = self.y.bounds(&ys);
        let (pl, pr, pt, pb) = (LEFT, WIDTH - RIGHT, TOP, HEIGHT - BOTTOM);
        let sx = Scale { lo: x0, hi: x1, log: self.x.log, p0: pl, p1: pr };
        let sy = Scale { lo: y0, hi: y1, log: self.y.log, p0: pb, p1: pt };
        let mut s = String::new();
        // write! into a String cannot fail
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{WIDTH}" height="{HEIGHT}" viewBox="0 0 {WIDTH} {HEIGHT}" font-family="DejaVu Sans, Helvetica, Arial, sans-serif" font-size="13">"#
        );
        let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
        let _ = writeln!(
            s,
            r#"<text x="{}" y="28" text-anchor="middle" font-size="16" font-weight="bold">{}</text>"#,
            (pl + pr) / 2.0,
            esc(&self.title)
        );
        // grid and ticks
        for t in self.x.ticks(x0, x1) {
            let px = sx.at(t);
            let _ = writeln!(s, r##"<line x1="{px:.1}" y1="{pt}" x2="{px:.1}" y2="{pb}" stroke="#e4e4e4"/>"##);
            let _ = writeln!(s, r#"<line x1="{px:.1}" y1="{pb}" x2="{px:.1}" y2="{}" stroke="black"/>"#, pb + 5.0);
            let _ = writeln!(
                s,
                r#"<text x="{px:.1}" y="{}" text-anchor="middle">{}</text>"#,
                pb + 20.0,
                esc(&tick_label(t))
            );
        }
        for t in self.y.ticks(y0, y1) {
            let py = sy.at(t);
            let _ = writeln!(s, r##"<line x1="{pl}" y1="{py:.1}" x2="{pr}" y2="{py:.1}" stroke="#e4e4e4"/>"##);
            let _ = writeln!(s, r#"<line x1="{}" y1="{py:.1}" x2="{pl}" y2="{py:.1}" stroke="black"/>"#, pl - 5.0);
            let _ = writeln!(
                s,
                r#"<text x="{}" y="{:.1}" text-anchor="end">{}</text>"#,
                pl - 8.0,
                py + 4.5,
                esc(&tick_label(t))
            );
        }
        let _ = writeln!(
            s,
            r#"<rect x="{pl}" y="{pt}" width="{}" height="{}" fill="none" stroke="black"/>"#,
            pr - pl,
            pb - pt
        );
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
            (pl + pr) / 2.0,
            HEIGHT - 18.0,
            esc(&self.x.label)
        );
        let (lx, ly) = (22.0, (pt + pb) / 2.0);
        let _ = writeln!(
            s,
            r#"<text x="{lx}" y="{ly}" text-anchor="middle" transform="rotate(-90 {lx} {ly})">{}</text>"#,
            esc(&self.y.label)
        );
        // lines and markers, clipped to the plot area
        let _ = writeln!(
            s,
            r#"<clipPath id="plot"><rect x="{pl}" y="{pt}" width="{}" height="{}"/></clipPath><g clip-path="url(#plot)">"#,
            pr - pl,
            pb - pt
        );
        for (i, series) in self.series.iter().enumerate() {
            let colour = COLOURS[i % COLOURS.len()];
            let dash = if series.dashed { r#" stroke-dasharray="7 4""# } else { "" };
            let mut runs: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
            for &(x, y) in &series.points {
                if drawable(x, self.x.log) && drawable(y, self.y.log) {
                    if let Some(run) = runs.last_mut() {
                        run.push((sx.at(x), sy.at(y)));
                    }
                } else if runs.last().is_some_and(|r| !r.is_empty()) {
                    runs.push(Vec::new());
                }
            }
            for run in runs.iter().filter(|r| r.len() > 1) {
                let pts: Vec<String> = run.iter().map(|(x, y)| format!("{x:.1},{y:.1}")).collect();
                let _ = writeln!(
                    s,
                    r#"<polyline points="{}" fill="none" stroke="{colour}" stroke-width="2"{dash}/>"#,
                    pts.join(" ")
                );
            }
            for (x, y) in runs.iter().flatten() {
                let _ = writeln!(s, r#"<circle cx="{x:.1}" cy="{y:.1}" r="3.5" fill="{colour}"/>"#);
            }
        }
        let _ = writeln!(s, "</g>");
        // legend
        let n = self.series.len() as f64;
        let longest = self.series.iter().map(|s| s.name.chars().count()).max().unwrap_or(0) as f64;
        let (w, h) = (longest * 7.4 + 52.0, n * 20.0 + 10.0);
        let (bx, by) = match self.legend {
            Corner::TopRight => (pr - w - 10.0, pt + 10.0),
            Corner::BottomLeft => (pl + 10.0, pb - h - 10.0),
        };
        let _ = writeln!(
            s,
            r##"<rect x="{bx:.1}" y="{by:.1}" width="{w:.1}" height="{h:.1}" fill="white" fill-opacity="0.9" stroke="#999"/>"##
        );
        for (i, series) in self.series.iter().enumerate() {
            let colour = COLOURS[i % COLOURS.len()];
            let dash = if series.dashed { r#" stroke-dasharray="7 4""# } else { "" };
            let y = by + 15.0 + i as f64 * 20.0;
            let _ = writeln!(
                s,
                r#"<line x1="{:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="{colour}" stroke-width="2"{dash}/><circle cx="{:.1}" cy="{y:.1}" r="3.5" fill="{colour}"/>"#,
                bx + 8.0,
                bx + 36.0,
                bx + 22.0
            );
            let _ = writeln!(s, r#"<text x="{:.1}" y="{:.1}">{}</text>"#, bx + 44.0, y + 4.5, esc(&series.name));
        }
        let _ = writeln!(s, "</svg>");
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chart(log: bool) -> Chart {
        Chart {
            title: "t <&>".into(),
            x: Axis { label: "cell size (m)".into(), log: true, range: None },
            y: Axis { label: "ms".into(), log, range: None },
            series: vec![
                Series { name: "a".into(), points: vec![(0.1, 100.0), (1.0, 1.0), (8.0, 0.01)], dashed: false },
                Series { name: "b".into(), points: vec![(0.1, 5.0), (1.0, f64::NAN), (8.0, 0.5)], dashed: true },
            ],
            legend: Corner::TopRight,
        }
    }

    #[test]
    fn log_ticks_are_decades_with_2_and_5_over_a_short_range() {
        let a = Axis { label: String::new(), log: true, range: None };
        assert_eq!(a.ticks(0.08, 10.0), vec![0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0]);
        assert_eq!(a.ticks(1e-3, 1e3), vec![1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0, 1000.0]);
    }

    #[test]
    fn linear_ticks_use_round_steps() {
        let a = Axis { label: String::new(), log: false, range: None };
        let labels: Vec<String> = a.ticks(-0.05, 1.05).into_iter().map(tick_label).collect();
        assert_eq!(labels, ["0", "0.2", "0.4", "0.6", "0.8", "1"]);
        assert_eq!(tick_label(-0.4), "-0.4");
        assert_eq!(tick_label(1e-6), "1e-6");
        assert_eq!(tick_label(250.0), "250");
    }

    #[test]
    fn the_svg_has_every_series_escaped_text_and_a_broken_line_for_nan() {
        let s = chart(true).to_svg();
        assert!(s.starts_with("<svg ") && s.trim_end().ends_with("</svg>"));
        assert!(s.contains("t &lt;&amp;&gt;"));
        assert!(s.contains(">a</text>") && s.contains(">b</text>"));
        // series a is one polyline of 3 points; b's NaN leaves two single points and no polyline
        assert_eq!(s.matches("<polyline").count(), 1);
        assert_eq!(s.matches("<circle").count(), 3 + 2 + 2, "5 data markers and 2 legend markers");
        // a log axis spanning 1e-2 .. 1e2 labels its decades
        for label in [">0.01<", ">0.1<", ">1<", ">10<", ">100<"] {
            assert!(s.contains(label), "{label} missing");
        }
    }
}
