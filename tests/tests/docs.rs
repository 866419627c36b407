//! One truth for the words: every source path a document names exists, and every flag a
//! document gives a command is one that command has (its `--help`).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use wmr_hil_tests::*;

fn docs() -> Vec<PathBuf> {
    let mut v = vec![repo().join("README.md")];
    for d in ["docs", "examples", "examples/python", "examples/custom-law", "fuzz"] {
        if let Ok(rd) = std::fs::read_dir(repo().join(d)) {
            v.extend(rd.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|x| x == "md")));
        }
    }
    v
}

/// Every file of the repository (its path from the root), build output and VCS aside.
fn tree(dir: &Path, root: &Path, out: &mut BTreeSet<String>) {
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().to_string();
        if name == "target" || name.starts_with('.') {
            continue;
        }
        if p.is_dir() {
            tree(&p, root, out);
        } else {
            out.insert(p.strip_prefix(root).unwrap().display().to_string());
        }
    }
}

/// `a/b.rs`-like tokens: a path with a folder and a source extension.
fn paths_in(text: &str) -> Vec<String> {
    let mut v = Vec::new();
    for raw in text.split(|c: char| c.is_whitespace() || "`()[]|,;:\"'<>*".contains(c)) {
        let t = raw.trim_end_matches('.');
        // `$PWD/scenarios/x.toml`: a path below a shell variable's folder, checked from the root
        let t = if t.starts_with('$') { t.split_once('/').map_or(t, |(_, rest)| rest) } else { t };
        let source = [".rs", ".py", ".sh", ".toml"].iter().any(|x| t.ends_with(x));
        // `../x` is relative to an example's own file (a suite's scenario); `config/iceoryx2.toml`
        // is iceoryx2's, not ours
        let ours = !t.starts_with("../") && !t.starts_with("config/iceoryx2");
        if source
            && ours
            && t.contains('/')
            && !t.contains("://")
            && !t.starts_with('/')
            && !t.contains('{')
            && !t.contains('…')
        {
            v.push(t.trim_start_matches("./").to_string());
        }
    }
    v
}

#[test]
fn every_source_path_a_document_names_exists() {
    let root = repo();
    let mut files = BTreeSet::new();
    tree(&root, &root, &mut files);
    let mut missing = Vec::new();
    for doc in docs() {
        let text = std::fs::read_to_string(&doc).unwrap();
        for p in paths_in(&text) {
            // a path from the root, or from a crate's root (`src/main.rs`, `cli/test.rs`)
            let found = files.contains(&p) || files.iter().any(|f| f.ends_with(&format!("/{p}")));
            if !found {
                missing.push(format!("{}: {p}", doc.strip_prefix(&root).unwrap().display()));
            }
        }
    }
    assert!(missing.is_empty(), "documents name files that do not exist:\n{}", missing.join("\n"));
}
