//! Inline SVG line plots for reports (no JavaScript, no external resources).

use std::fmt::Write;

/// One named series of `(x, y)` points.
pub struct Series<'a> {
    pub name: &'a str,
    pub points: &'a [(f64, f64)],
}

const COLORS: [&str; 8] = [
    "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf",
];

/// Escapes text for HTML / SVG.
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn tick(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1e4 || v.abs() < 1e-2 {
        format!("{v:.1e}")
    } else {
        format!("{v:.3}")
            .trim_end_matches('0')
            .trim_end_matches('.')
            .to_string()
    }
}

/// Ticks at 1, 2 and 5 times the powers of ten inside `[lo, hi]` (both positive), at
/// most about 6 of them; the ends when none falls inside.
fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let (e0, e1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    for mantissas in [&[1.0, 2.0, 5.0][..], &[1.0][..]] {
        let ticks: Vec<f64> = (e0..=e1)
            .flat_map(|e| mantissas.iter().map(move |m| m * 10f64.powi(e)))
            .filter(|&v| v >= lo * (1.0 - 1e-9) && v <= hi * (1.0 + 1e-9))
            .collect();
        if ticks.len() >= 2 && ticks.len() <= 6 {
            return ticks;
        }
        if mantissas.len() == 1 && ticks.len() > 6 {
            let stride = ticks.len().div_ceil(6);
            return ticks.into_iter().step_by(stride).collect();
        }
    }
    vec![lo, hi]
}

/// A line plot of the series. The y axis is logarithmic when every value is positive
/// and they span more than a factor 3 (loss curves), with ticks at 1, 2 and 5 times the
/// powers of ten; the x ticks are whole numbers when every x is (training steps).
pub fn line_plot(title: &str, x_label: &str, series: &[Series], width: u32, height: u32) -> String {
    let pts = series
        .iter()
        .flat_map(|s| s.points.iter())
        .filter(|p| p.0.is_finite() && p.1.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    let mut integer_x = true;
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
        integer_x &= x.fract() == 0.0;
    }
    let mut svg = String::new();
    let (w, h) = (width as f64, height as f64);
    let _ = write!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}" role="img"><title>{}</title><rect width="100%" height="100%" fill="white"/>"#,
        escape(title)
    );
    let _ = write!(
        svg,
        r#"<text x="{}" y="16" font-size="13" text-anchor="middle" font-family="sans-serif">{}</text>"#,
        w / 2.0,
        escape(title)
    );
    if x0 > x1 {
        svg.push_str(
            r#"<text x="20" y="50" font-size="12" font-family="sans-serif">no data</text></svg>"#,
        );
        return svg;
    }
    let log = y0 > 0.0 && y1 / y0 > 3.0;
    let fy = |y: f64| if log { y.log10() } else { y };
    let (ly0, mut ly1) = (fy(y0), fy(y1));
    if ly1 - ly0 < 1e-12 {
        ly1 = ly0 + 1.0;
    }
    if x1 - x0 < 1e-12 {
        x1 = x0 + 1.0;
    }
    let y_ticks = if log {
        log_ticks(y0, y1)
    } else {
        (0..=4)
            .map(|k| ly0 + k as f64 / 4.0 * (ly1 - ly0))
            .collect()
    };
    let mut x_ticks: Vec<f64> = (0..=4).map(|k| x0 + k as f64 / 4.0 * (x1 - x0)).collect();
    if integer_x {
        x_ticks.iter_mut().for_each(|x| *x = x.round());
        x_ticks.dedup();
    }
    // With several series the legend takes a column right of the plot, off the curves.
    let r = if series.len() > 1 { 86.0 } else { 10.0 };
    let (l, t, b) = (58.0, 26.0, 34.0);
    let px = |x: f64| l + (x - x0) / (x1 - x0) * (w - l - r);
    let py = |y: f64| t + (1.0 - (fy(y) - ly0) / (ly1 - ly0)) * (h - t - b);
    let _ = write!(
        svg,
        r##"<rect x="{l}" y="{t}" width="{}" height="{}" fill="none" stroke="#999"/>"##,
        w - l - r,
        h - t - b
    );
    for &yv in &y_ticks {
        let yy = py(yv);
        let _ = write!(
            svg,
            r##"<line x1="{l}" x2="{}" y1="{yy:.1}" y2="{yy:.1}" stroke="#eee"/><text x="{}" y="{:.1}" font-size="10" text-anchor="end" font-family="sans-serif">{}</text>"##,
            w - r,
            l - 4.0,
            yy + 3.0,
            tick(yv)
        );
    }
    for &xv in &x_ticks {
        let _ = write!(
            svg,
            r#"<text x="{:.1}" y="{}" font-size="10" text-anchor="middle" font-family="sans-serif">{}</text>"#,
            px(xv),
            h - b + 13.0,
            if integer_x {
                format!("{xv:.0}")
            } else {
                tick(xv)
            }
        );
    }
    let _ = write!(
        svg,
        r#"<text x="{}" y="{}" font-size="11" text-anchor="middle" font-family="sans-serif">{}{}</text>"#,
        (l + w - r) / 2.0,
        h - 4.0,
        escape(x_label),
        if log { " (log y)" } else { "" }
    );
    for (i, s) in series.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        let mut d = String::new();
        for &(x, y) in s
            .points
            .iter()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
        {
            if log && y <= 0.0 {
                continue;
            }
            let _ = write!(
                d,
                "{}{:.1},{:.1}",
                if d.is_empty() { "M" } else { " L" },
                px(x),
                py(y)
            );
        }
        let _ = write!(
            svg,
            r#"<path d="{d}" fill="none" stroke="{color}" stroke-width="1.5" data-series="{}"/>"#,
            escape(s.name)
        );
        if series.len() > 1 {
            let _ = write!(
                svg,
                r#"<text x="{}" y="{}" font-size="10" fill="{color}" font-family="sans-serif">{}</text>"#,
                w - r + 6.0,
                t + 12.0 + 12.0 * i as f64,
                escape(s.name)
            );
        }
    }
    svg.push_str("</svg>");
    svg
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_ticks_are_round_numbers_inside_the_range() {
        assert_eq!(log_ticks(0.03, 0.7), vec![0.05, 0.1, 0.2, 0.5]);
        assert_eq!(
            log_ticks(1e-4, 10.0),
            vec![1e-4, 1e-3, 1e-2, 0.1, 1.0, 10.0]
        );
        assert_eq!(log_ticks(0.3, 0.4), vec![0.3, 0.4]);
    }

    #[test]
    fn step_axes_have_whole_ticks_and_losses_a_log_axis() {
        let pts: Vec<(f64, f64)> = (0..63)
            .map(|s| (s as f64, 1.0 / (1.0 + s as f64)))
            .collect();
        let svg = line_plot(
            "t",
            "step",
            &[Series {
                name: "fit",
                points: &pts,
            }],
            300,
            200,
        );
        assert!(svg.contains("(log y)"), "{svg}");
        assert!(
            !svg.contains(">15.5<") && svg.contains(">31<") && svg.contains(">62<"),
            "{svg}"
        );
        assert!(
            svg.contains(">0.1<") && svg.contains("data-series=\"fit\""),
            "{svg}"
        );
        let flat: Vec<(f64, f64)> = (0..4)
            .map(|s| (s as f64 * 0.5, 2.0 + s as f64 * 0.1))
            .collect();
        let svg = line_plot(
            "t",
            "x",
            &[Series {
                name: "a",
                points: &flat,
            }],
            300,
            200,
        );
        assert!(!svg.contains("(log y)") && svg.contains(">0.375<"), "{svg}");
    }
}
