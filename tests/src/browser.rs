//! A page opened by a real browser: Debian's Chromium, headless, in a network namespace of its
//! own (no network at all: a page that reaches out fails here), its DOM after the scripts ran,
//! every message its console logged, and a screenshot decoded and checked for being drawn.

use crate::bounded::Bounded;
use std::path::{Path, PathBuf};
use std::process::Command;

/// What the browser made of a page.
pub struct Rendered {
    /// The DOM after the page's scripts ran (`--dump-dom`).
    pub dom: String,
    /// The console's messages (`CONSOLE` lines of Chromium's log): none for a clean page.
    pub console: Vec<String>,
    pub screenshot: PathBuf,
}

fn chromium(profile: &Path, args: &[String]) -> std::process::Output {
    let out = Command::new("unshare")
        .args(["-n", "chromium", "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars"])
        .args(["--enable-logging=stderr", "--v=0", "--no-first-run", "--disable-extensions"])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(args)
        .output_bounded()
        .expect("chromium (scripts/deps.sh installs it) under unshare -n");
    assert!(out.status.success(), "chromium {args:?}: {}", String::from_utf8_lossy(&out.stderr));
    out
}

/// A console line of Chromium's log that is the page's: not one of Chromium's own pages'
/// (`source: chrome://…`, such as its "Slow network is detected" from the resources of its
/// compose box, logged once on a loaded machine), which are the browser's, not ours.
fn page_console(line: &str) -> bool {
    line.contains(":CONSOLE") && !line.contains("source: chrome://") && !line.contains("source: chrome-extension://")
}

/// Opens `page` from disk, offline: its DOM, its console and a screenshot beside it (`.png`).
pub fn render(page: &Path) -> Rendered {
    let page = std::path::absolute(page).unwrap();
    let profile = page.with_extension("chromium-profile");
    let url = format!("file://{}", page.display());
    let out = chromium(&profile, &["--dump-dom".into(), url.clone()]);
    let console: Vec<String> =
        String::from_utf8_lossy(&out.stderr).lines().filter(|l| page_console(l)).map(str::to_string).collect();
    let screenshot = page.with_extension("png");
    chromium(&profile, &[format!("--screenshot={}", screenshot.display()), "--window-size=1100,1600".into(), url]);
    let _ = std::fs::remove_dir_all(&profile);
    Rendered { dom: String::from_utf8_lossy(&out.stdout).to_string(), console, screenshot }
}

/// (width, height, share of pixels that are not near-white, distinct colours) of a PNG.
pub fn drawn(png_path: &Path) -> (u32, u32, f64, usize) {
    let file = std::fs::File::open(png_path).unwrap_or_else(|e| panic!("{}: {e}", png_path.display()));
    let mut dec = png::Decoder::new(std::io::BufReader::new(file));
    dec.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = dec.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = info.color_type.samples();
    let px = &buf[..info.buffer_size()];
    let mut inked = 0usize;
    let mut colours = std::collections::HashSet::new();
    for p in px.chunks(channels) {
        let rgb = [p[0], p[channels.min(3) / 3], p[2 * channels.min(3) / 3]];
        if rgb.iter().any(|c| *c < 235) {
            inked += 1;
        }
        if colours.len() < 10_000 {
            colours.insert(rgb);
        }
    }
    let n = (info.width * info.height) as f64;
    (info.width, info.height, inked as f64 / n, colours.len())
}

/// Asserts that `page` renders offline without a console message, that its DOM holds every
/// text of `expect`, and that its screenshot is drawn; the DOM.
pub fn assert_renders(page: &Path, expect: &[&str]) -> String {
    let html = std::fs::read_to_string(page).unwrap_or_else(|e| panic!("{}: {e}", page.display()));
    // (an SVG's xmlns names a namespace, not a place: only what a browser would fetch counts)
    for far in ["src=\"http", "href=\"http", "url(http", "<link", "@import", "src=\"//", "href=\"//"] {
        assert!(!html.contains(far), "{} refers to the network ({far})", page.display());
    }
    let r = render(page);
    assert!(r.console.is_empty(), "{}: the browser's console: {:#?}", page.display(), r.console);
    for e in expect {
        assert!(r.dom.contains(e), "{}: the rendered page has no {e:?}", page.display());
    }
    // the zoom script ran: it adds three buttons to every chart
    assert!(r.dom.contains(">1×</button>"), "{}: the page's script did not run", page.display());
    let (w, h, inked, colours) = drawn(&r.screenshot);
    eprintln!("{}: screenshot {w}×{h}, {:.1} % inked, {colours} colours", page.display(), inked * 100.0);
    assert!(inked > 0.03 && colours > 20, "{}: the screenshot looks blank ({inked}, {colours})", page.display());
    r.dom
}

#[cfg(test)]
mod tests {
    use super::page_console;

    #[test]
    fn the_browsers_own_console_lines_are_not_the_pages() {
        let own = r#"[1750:1750:1224/100702.354190:INFO:CONSOLE:574] "Slow network is detected.", source: chrome://resources/cr_components/composebox/composebox_input.js (574)"#;
        let page = r#"[1:1:1224/100702.354190:INFO:CONSOLE:3] "Refused to execute inline script", source: file:///tmp/x/report.html (3)"#;
        assert!(!page_console(own));
        assert!(page_console(page));
        assert!(!page_console("[1:1:0:INFO:gpu_init.cc] not a console line"));
    }
}
