//! The pages people open: `report.html` in every run folder ([`run_page`]) and `suite.html` in
//! every suite folder ([`suite_page`]). Self-contained: the charts are inline SVG (plotters,
//! [`chart`]), the style and the few lines of script (zoom) inline, no network, no file beside
//! it needed. Every number a reader may copy is text, formatted as report.json holds it.
//!
//! A run folder is outside input (anyone can hand one over): every value of it reaches a page
//! through [`Html`] — [`value`] and [`Html::text`] escape, [`Html::raw`] marks markup this code
//! built — and the page's Content-Security-Policy lets run only the one script below, by its
//! SHA-256 hash, never `'unsafe-inline'` script: a crafted report.json value is shown as text.

pub mod chart;
pub mod run_page;
pub mod suite_page;

use serde_json::Value;
use std::fmt::Write as _;

/// Markup safe to put in a page: text escaped on the way in, or markup this code built, said
/// so by [`Html::raw`].
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Html(String);

impl Html {
    /// Text, escaped for HTML content and attribute values.
    pub fn text(s: &str) -> Html {
        Html(esc(s))
    }
    /// Markup built here (tags around escaped values, an SVG drawn here): inserted as it is.
    pub fn raw(s: impl Into<String>) -> Html {
        Html(s.into())
    }
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Display for Html {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// A value of report.json, escaped: numbers as JSON writes them, `–` for null.
pub fn value(v: &Value) -> Html {
    Html::text(&text(v))
}

/// Text made safe for HTML content and attribute values.
pub fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&#39;"),
            c => o.push(c),
        }
    }
    o
}

const STYLE: &str = "
body{font:14px/1.4 system-ui,sans-serif;margin:0 auto;max-width:1000px;padding:0 16px 40px;color:#222}
h1{font-size:22px;margin:18px 0 4px} h2{font-size:17px;margin:26px 0 6px;border-bottom:1px solid #ddd}
.verdict{display:inline-block;padding:2px 10px;border-radius:4px;font-weight:600;color:#fff}
.pass{background:#2c7a2c} .fail{background:#c62828} .error{background:#8e24aa} .skipped{background:#777}
td.pass,td.fail,td.error,td.skipped{color:#fff;font-weight:600;text-align:center}
table{border-collapse:collapse;margin:6px 0} td,th{border:1px solid #ddd;padding:3px 8px;text-align:left;vertical-align:top}
th{background:#f4f4f4} td.num{font-family:ui-monospace,monospace;text-align:right}
.mono,code{font-family:ui-monospace,monospace}
.zoom{overflow-x:auto;border:1px solid #eee;margin:6px 0;position:relative}
.zoom svg.chart{width:100%;height:auto;display:block}
.zoom .tools{position:sticky;left:0;top:0;float:right;z-index:1}
.zoom button{font-size:12px;margin:2px;padding:0 6px}
.regress{color:#c62828;font-weight:600}
.note{color:#555} details pre{max-height:480px;overflow:auto;background:#f8f8f8;padding:8px}
";

/// Zoom buttons on every chart: widen the drawing inside its box (scrolls sideways), back to 1×.
const SCRIPT: &str = "
for (const z of document.querySelectorAll('.zoom')) {
  const svg = z.querySelector('svg.chart'); if (!svg) continue;
  let k = 1; const t = document.createElement('div'); t.className = 'tools';
  for (const [label, f] of [['+', 2], ['−', 0.5], ['1×', 0]]) {
    const b = document.createElement('button'); b.textContent = label; b.type = 'button';
    b.onclick = () => { k = f === 0 ? 1 : Math.min(16, Math.max(1, k * f)); svg.style.width = (100 * k) + '%'; };
    t.appendChild(b);
  }
  z.insertBefore(t, z.firstChild);
}
";

/// The CSP source of [`SCRIPT`]: `'sha256-…'` of its bytes, base64 (CSP Level 2 hash source).
pub fn script_hash() -> String {
    use base64::Engine as _;
    use sha2::Digest as _;
    let digest = sha2::Sha256::digest(SCRIPT.as_bytes());
    format!("'sha256-{}'", base64::engine::general_purpose::STANDARD.encode(digest))
}

/// The whole page around `body`: its only script allowed by hash, none inline besides.
pub fn page(title: &str, body: &str) -> String {
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\
         <meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; style-src 'unsafe-inline'; script-src {}; img-src data:\">\
         <title>{}</title><style>{STYLE}</style></head><body>\n{body}\n<script>{SCRIPT}</script></body></html>\n",
        script_hash(),
        esc(title)
    )
}

/// A chart in its zoomable box.
pub fn figure(svg: &str) -> String {
    format!("<div class=\"zoom\">{svg}</div>\n")
}

/// A value of report.json as text: numbers as JSON writes them, `–` for null.
pub fn text(v: &Value) -> String {
    match v {
        Value::Null => "–".into(),
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// `(label, value)` rows as a two-column table, numbers right-aligned in a fixed font.
pub fn kv_table(rows: &[(String, String)]) -> String {
    let mut s = String::from("<table>");
    for (k, v) in rows {
        let class = if v.parse::<f64>().is_ok() { " class=\"num\"" } else { "" };
        let _ = write!(s, "<tr><th>{}</th><td{class}>{}</td></tr>", esc(k), esc(v));
    }
    s.push_str("</table>\n");
    s
}

/// Every leaf of `v` as `(dotted.path, value)` (arrays of numbers kept whole, on one line).
pub fn flatten(v: &Value, prefix: &str, out: &mut Vec<(String, String)>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let p = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                flatten(x, &p, out);
            }
        }
        Value::Array(a) if !a.iter().all(|x| x.is_number()) => {
            for (i, x) in a.iter().enumerate() {
                flatten(x, &format!("{prefix}.{i}"), out);
            }
        }
        other => out.push((prefix.to_string(), text(other))),
    }
}

/// The CSS class of a verdict or outcome word.
pub fn class_of(word: &str) -> &'static str {
    match word.to_ascii_lowercase().as_str() {
        "pass" | "passed" | "completed" => "pass",
        "skipped" => "skipped",
        "error" => "error",
        _ => "fail",
    }
}

#[cfg(test)]
mod tests;
