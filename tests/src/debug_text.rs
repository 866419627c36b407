//! The scanner for Rust's Debug text in what the rig prints and writes (tests/tests/no_debug_text.rs
//! and the tests that run the other binaries).

/// Debug renderings that no output of ours may contain: `Some(`, `Ok(`, `Err(`, a word `None`,
/// and a struct's `Name { field: ` form.
pub fn debug_text(s: &str) -> Option<String> {
    for pat in ["Some(", "Ok(", "Err("] {
        if let Some(i) = s.find(pat) {
            return Some(around(s, i));
        }
    }
    let b = s.as_bytes();
    for (i, _) in s.match_indices("None") {
        let before = i.checked_sub(1).map(|j| b[j]);
        let after = b.get(i + 4).copied();
        let word = |c: Option<u8>| c.is_some_and(|c| c.is_ascii_alphanumeric() || c == b'_');
        if !word(before) && !word(after) {
            return Some(around(s, i));
        }
    }
    // `Name { field: ` — a capitalised word, " { ", a lower-case field and a colon
    for (i, _) in s.match_indices(" { ") {
        let name_ok = s[..i].rsplit(|c: char| !c.is_alphanumeric()).next().is_some_and(|w| {
            w.chars().next().is_some_and(|c| c.is_ascii_uppercase()) && w.chars().all(|c| c.is_alphanumeric())
        });
        let field = s[i + 3..].split(':').next().unwrap_or("");
        let field_ok = !field.is_empty() && field.chars().all(|c| c.is_ascii_lowercase() || c == '_');
        if name_ok && field_ok && s[i + 3..].contains(':') {
            return Some(around(s, i));
        }
    }
    None
}

fn around(s: &str, i: usize) -> String {
    let mut lo = i.saturating_sub(60);
    while !s.is_char_boundary(lo) {
        lo -= 1;
    }
    let mut hi = (i + 60).min(s.len());
    while !s.is_char_boundary(hi) {
        hi += 1;
    }
    s[lo..hi].to_string()
}

pub fn assert_clean_text(what: &str, text: &str) {
    if let Some(hit) = debug_text(text) {
        panic!("{what} shows Debug text: …{hit}…");
    }
}
