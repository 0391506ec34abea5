//! `tgm report`: a self-contained HTML page of what the pipeline computed.
//!
//! One file, inline CSS and SVG, no script and no network: it opens from a mail attachment or
//! an air-gapped lab machine the same as from the dataset folder, and cannot fetch or run
//! anything. Every text that comes from a recording or a dataset (session ids, paths, reasons)
//! is escaped, so a hostile name shows as text. Nothing in the page depends on the clock or the
//! machine, so the same input gives the same bytes.

pub mod dataset;
pub mod session;
pub mod svg;

use std::fmt::Write;

/// Marks a page as `tgm report`'s, so a rerun may replace it and nothing else.
pub const GENERATOR: &str = concat!("tgm ", env!("CARGO_PKG_VERSION"), " report");

/// Text made safe for HTML element content and attribute values.
pub fn escape(text: &str) -> String {
    let mut escaped = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => escaped.push_str("&amp;"),
            '<' => escaped.push_str("&lt;"),
            '>' => escaped.push_str("&gt;"),
            '"' => escaped.push_str("&quot;"),
            '\'' => escaped.push_str("&#39;"),
            // Control characters would be invisible or break the layout, and bidirectional
            // overrides would show text in another order than it has: shown as escapes.
            c if c.is_control()
                || matches!(c, '\u{202a}'..='\u{202e}' | '\u{2066}'..='\u{2069}') =>
            {
                escaped.extend(c.escape_default())
            }
            c => escaped.push(c),
        }
    }
    escaped
}

/// A page under construction: a title, then sections of HTML.
pub struct Page {
    title: String,
    body: String,
}

impl Page {
    pub fn new(title: &str) -> Page {
        Page {
            title: title.to_string(),
            body: String::new(),
        }
    }

    /// A section with a heading; `id` names it for links and for tests.
    pub fn section(&mut self, id: &str, heading: &str, content: &str) {
        let _ = write!(
            self.body,
            r#"<section id="{}"><h2>{}</h2>{content}</section>"#,
            escape(id),
            escape(heading)
        );
    }

    pub fn html(&self) -> String {
        format!(
            r#"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><meta name="generator" content="{GENERATOR}">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{title}</title>
<style>{STYLE}</style></head>
<body><h1>{title}</h1>
{body}
</body></html>
"#,
            title = escape(&self.title),
            body = self.body
        )
    }
}

/// A figure: a chart with a caption; `kind` groups figures of one sort (`class="plot <kind>"`).
pub fn figure(kind: &str, caption: &str, chart: &str) -> String {
    format!(
        r#"<figure class="plot {}">{chart}<figcaption>{}</figcaption></figure>"#,
        escape(kind),
        escape(caption)
    )
}

/// An HTML table from the card's tables (the same rows `tgm stats` prints).
pub fn table(table: &crate::dataset::card::Table, class: &str) -> String {
    let mut html = format!(r#"<table class="{}">"#, escape(class));
    if !table.header.iter().all(String::is_empty) {
        html.push_str("<thead><tr>");
        for cell in &table.header {
            let _ = write!(html, "<th>{}</th>", escape(cell));
        }
        html.push_str("</tr></thead>");
    }
    html.push_str("<tbody>");
    for row in &table.rows {
        html.push_str("<tr>");
        for (column, cell) in row.iter().enumerate() {
            let class = if column < table.labels {
                ""
            } else {
                r#" class="n""#
            };
            let _ = write!(html, "<td{class}>{}</td>", escape(cell));
        }
        html.push_str("</tr>");
    }
    html.push_str("</tbody></table>");
    html
}

/// A paragraph of plain text.
pub fn paragraph(text: &str) -> String {
    format!("<p>{}</p>", escape(text))
}

const STYLE: &str = "body{font:14px/1.45 system-ui,sans-serif;margin:2em auto;max-width:1320px;\
padding:0 1em;color:#222}h1{font-size:1.5em}h2{font-size:1.2em;border-bottom:1px solid #ccc;\
margin-top:2em}table{border-collapse:collapse;margin:.5em 0}td,th{padding:2px 8px;\
border-bottom:1px solid #eee;text-align:left}td.n{text-align:right;font-variant-numeric:\
tabular-nums}figure{display:inline-block;margin:.5em 1em .5em 0;vertical-align:top}\
figure.feature{width:330px}\
figcaption{font-size:12px;color:#555}svg text{font-size:11px;fill:#333}.legend span{margin-right:\
1em}.legend i{display:inline-block;width:10px;height:10px;margin-right:4px}.warning{color:#a40}\
.empty{font-style:italic}";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hostile_text_stays_text() {
        assert_eq!(
            escape(r#"<img src=x onerror="alert('1')">&"#),
            "&lt;img src=x onerror=&quot;alert(&#39;1&#39;)&quot;&gt;&amp;"
        );
        assert_eq!(escape("a\u{7}b"), "a\\u{7}b");
        // A right-to-left override would show "p1.exe" reversed in place; it is shown as what
        // it is.
        assert_eq!(escape("p\u{202e}1"), "p\\u{202e}1");
    }
}
