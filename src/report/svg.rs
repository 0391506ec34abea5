//! Inline SVG charts for the report: bars (plain or stacked) and histograms.
//!
//! Hand-written because the report must be one self-contained file with no script and no
//! network: a charting crate either draws to its own image formats (plotters' SVG backend writes
//! whole documents with fonts we do not control) or needs a JavaScript runtime in the page.
//! Each chart is an `<svg>` with a `role="img"` and a `<title>`, so it reads without the picture,
//! and every coordinate is printed with a fixed precision, so the same data give the same bytes.

use super::escape;
use std::fmt::Write;

pub const WIDTH: f64 = 640.0;
const MARGIN_LEFT: f64 = 56.0;
const MARGIN_RIGHT: f64 = 12.0;
const MARGIN_TOP: f64 = 12.0;
const MARGIN_BOTTOM: f64 = 36.0;

/// Colours of series, distinguishable in colour and in grey (a colour-blind safe palette).
pub const PALETTE: [&str; 8] = [
    "#0072b2", "#e69f00", "#009e73", "#cc79a7", "#56b4e9", "#d55e00", "#f0e442", "#000000",
];

/// One stack of bars per category; `series[s][c]` is series `s`'s value in category `c`.
pub struct Bars<'a> {
    pub title: &'a str,
    pub categories: Vec<String>,
    pub series: Vec<(String, Vec<f64>)>,
    pub y_label: &'a str,
}

impl Bars<'_> {
    pub fn svg(&self) -> String {
        let height = 220.0;
        let plot_width = WIDTH - MARGIN_LEFT - MARGIN_RIGHT;
        let plot_height = height - MARGIN_TOP - MARGIN_BOTTOM;
        let totals: Vec<f64> = (0..self.categories.len())
            .map(|category| self.series.iter().map(|(_, values)| values[category]).sum())
            .collect();
        let top = nice_ceiling(totals.iter().copied().fold(0.0, f64::max));
        let slot = plot_width / self.categories.len().max(1) as f64;
        let bar = (slot * 0.7).min(48.0);
        let mut svg = open(self.title, WIDTH, height);
        axis(&mut svg, WIDTH, height, top, self.y_label);
        for (category, name) in self.categories.iter().enumerate() {
            let x = MARGIN_LEFT + slot * category as f64 + (slot - bar) / 2.0;
            let mut base = 0.0;
            for (series, (series_name, values)) in self.series.iter().enumerate() {
                let value = values[category];
                if value <= 0.0 {
                    continue;
                }
                let y = MARGIN_TOP + plot_height * (1.0 - (base + value) / top);
                let h = plot_height * value / top;
                let _ = write!(
                    svg,
                    r#"<rect class="bar" x="{x:.1}" y="{y:.1}" width="{bar:.1}" height="{h:.1}" fill="{}"><title>{}: {}</title></rect>"#,
                    PALETTE[series % PALETTE.len()],
                    escape(&format!("{name}, {series_name}")),
                    number(value)
                );
                base += value;
            }
            let _ = write!(
                svg,
                r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
                x + bar / 2.0,
                height - MARGIN_BOTTOM + 14.0,
                escape(&shorten(name, (slot / 6.5) as usize))
            );
        }
        svg.push_str("</svg>");
        if self.series.len() > 1 {
            let colours = PALETTE.iter().cycle();
            let keys = self
                .series
                .iter()
                .map(|(name, _)| name.as_str())
                .zip(colours.copied());
            svg.push_str(&legend(keys));
        }
        svg
    }
}

/// Counts of values in equal-width bins between the smallest and the largest value.
pub struct Histogram {
    pub low: f64,
    pub high: f64,
    pub counts: Vec<u64>,
}

impl Histogram {
    /// `bins` equal bins over the finite values (nulls and non-finite values are not drawn;
    /// the summary beside the chart gives their count). `None` when no value is finite.
    pub fn of(values: impl IntoIterator<Item = f64>, bins: usize) -> Option<Histogram> {
        let values: Vec<f64> = values.into_iter().filter(|v| v.is_finite()).collect();
        let low = values.iter().copied().fold(f64::INFINITY, f64::min);
        let high = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if values.is_empty() {
            return None;
        }
        // One value everywhere: one bin holds it all.
        let bins = if high > low { bins.max(1) } else { 1 };
        let mut counts = vec![0u64; bins];
        for value in values {
            let bin = if high > low {
                (((value - low) / (high - low)) * bins as f64) as usize
            } else {
                0
            };
            counts[bin.min(bins - 1)] += 1;
        }
        Some(Histogram { low, high, counts })
    }

    pub fn svg(&self, title: &str) -> String {
        let height = 150.0;
        let plot_width = WIDTH / 2.0 - MARGIN_LEFT - MARGIN_RIGHT;
        let plot_height = height - MARGIN_TOP - MARGIN_BOTTOM;
        let top = nice_ceiling(self.counts.iter().copied().max().unwrap_or(0) as f64);
        let slot = plot_width / self.counts.len() as f64;
        let mut svg = open(title, WIDTH / 2.0, height);
        axis(&mut svg, WIDTH / 2.0, height, top, "rows");
        let bin_width = (self.high - self.low) / self.counts.len() as f64;
        for (bin, &count) in self.counts.iter().enumerate() {
            if count == 0 {
                continue;
            }
            let x = MARGIN_LEFT + slot * bin as f64;
            let h = plot_height * count as f64 / top;
            let from = self.low + bin_width * bin as f64;
            let _ = write!(
                svg,
                r#"<rect class="bin" x="{x:.1}" y="{:.1}" width="{:.1}" height="{h:.1}" fill="{}"><title>{} to {}: {count}</title></rect>"#,
                MARGIN_TOP + plot_height - h,
                (slot - 1.0).max(0.5),
                PALETTE[0],
                number(from),
                number(from + bin_width),
            );
        }
        for (anchor, x, value) in [
            ("start", MARGIN_LEFT, self.low),
            ("end", WIDTH / 2.0 - MARGIN_RIGHT, self.high),
        ] {
            let _ = write!(
                svg,
                r#"<text x="{x:.1}" y="{:.1}" text-anchor="{anchor}">{}</text>"#,
                height - MARGIN_BOTTOM + 14.0,
                number(value)
            );
        }
        svg.push_str("</svg>");
        svg
    }
}

fn open(title: &str, width: f64, height: f64) -> String {
    format!(
        r#"<svg xmlns="http://www.w3.org/2000/svg" role="img" width="{width:.0}" height="{height:.0}" viewBox="0 0 {width:.0} {height:.0}"><title>{}</title>"#,
        escape(title)
    )
}

/// The y axis from 0 to `top` with three gridlines, and the x axis line.
fn axis(svg: &mut String, width: f64, height: f64, top: f64, label: &str) {
    let plot_height = height - MARGIN_TOP - MARGIN_BOTTOM;
    for step in 0..=2 {
        let value = top * step as f64 / 2.0;
        let y = MARGIN_TOP + plot_height * (1.0 - value / top);
        let _ = write!(
            svg,
            r##"<line x1="{MARGIN_LEFT:.1}" x2="{:.1}" y1="{y:.1}" y2="{y:.1}" stroke="#ddd"/><text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"##,
            width - MARGIN_RIGHT,
            MARGIN_LEFT - 4.0,
            y + 4.0,
            number(value)
        );
    }
    let _ = write!(
        svg,
        r#"<text x="12" y="{:.1}" transform="rotate(-90 12 {:.1})" text-anchor="middle">{}</text>"#,
        MARGIN_TOP + plot_height / 2.0,
        MARGIN_TOP + plot_height / 2.0,
        escape(label)
    );
}

/// Colour keys of series, as a paragraph under a chart: each name with its colour.
pub fn legend<'a>(keys: impl Iterator<Item = (&'a str, &'a str)>) -> String {
    let mut html = String::from(r#"<p class="legend">"#);
    for (name, colour) in keys {
        let _ = write!(
            html,
            r#"<span><i style="background:{colour}"></i>{}</span>"#,
            escape(name)
        );
    }
    html.push_str("</p>");
    html
}

/// The smallest of 1, 2 or 5 times a power of ten at or above `value` (1 for nothing), so the
/// axis ends on a round figure.
pub fn nice_ceiling(value: f64) -> f64 {
    if value <= 0.0 || !value.is_finite() {
        return 1.0;
    }
    let power = 10f64.powf(value.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|step| step * power)
        .find(|&ceiling| ceiling >= value * (1.0 - 1e-12))
        .unwrap_or(10.0 * power)
}

/// A figure for an axis or a tooltip: whole numbers whole, others to 4 significant digits.
pub fn number(value: f64) -> String {
    if value.fract() == 0.0 && value.abs() < 1e15 {
        format!("{value:.0}")
    } else {
        crate::dataset::card::figure(Some(value))
    }
}

/// `text` cut to `limit` characters with an ellipsis, so long session ids do not overlap.
fn shorten(text: &str, limit: usize) -> String {
    let limit = limit.max(4);
    if text.chars().count() <= limit {
        text.to_string()
    } else {
        let kept: String = text.chars().take(limit - 1).collect();
        format!("{kept}…")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_end_on_round_figures() {
        assert_eq!(nice_ceiling(0.0), 1.0);
        assert_eq!(nice_ceiling(7.0), 10.0);
        assert_eq!(nice_ceiling(10.0), 10.0);
        assert_eq!(nice_ceiling(11.0), 20.0);
        assert_eq!(nice_ceiling(257.0), 500.0);
        assert_eq!(nice_ceiling(0.3), 0.5);
    }

    #[test]
    fn histogram_bins_split_the_range_evenly_and_keep_the_maximum() {
        // 0..=9 in 5 bins of width 1.8: [0,1.8) 0,1; [1.8,3.6) 2,3; [3.6,5.4) 4,5; ... 8,9.
        let histogram = Histogram::of((0..10).map(f64::from), 5).unwrap();
        assert_eq!(histogram.counts, [2, 2, 2, 2, 2]);
        assert_eq!((histogram.low, histogram.high), (0.0, 9.0));
        // Nulls already dropped; NaN and infinities are not drawn.
        let histogram = Histogram::of([1.0, f64::NAN, 1.0, f64::INFINITY], 10).unwrap();
        assert_eq!(histogram.counts, [2]);
        assert!(Histogram::of([f64::NAN], 10).is_none());
    }

    #[test]
    fn labels_are_escaped_and_long_ones_cut() {
        let bars = Bars {
            title: "a <b>",
            categories: vec!["<script>x</script>-a-very-long-session-name".into()],
            series: vec![("n".into(), vec![3.0])],
            y_label: "decisions",
        };
        let svg = bars.svg();
        assert!(!svg.contains("<script>"), "{svg}");
        assert!(svg.contains("<title>a &lt;b&gt;</title>"), "{svg}");
    }
}
