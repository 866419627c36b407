//! The walls between the parts, checked on the tree as it is:
//! - every workspace crate has its row in docs/architecture.md's table, and every crate it
//!   depends on (`cargo metadata`, not our reading of Cargo.toml) is named in that row's "knows"
//!   cell: the picture and the crates agree;
//! - inside each crate, the top-level modules' `crate::` references form no cycle (a module that
//!   imports one that imports it back has no layer of its own). Test modules are left out: a
//!   test sits above what it tests. The one crate still with a cycle is listed below with what
//!   its split is (issue 44); the list may only shrink: a listed cycle that is gone fails too,
//!   so that it is taken off.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::process::Command;
use wmr_hil_tests::Bounded;
use wmr_hil_tests::*;

/// Cycles still there, per crate (the supervisor's run, report and run-folder code; the
/// supervisor's split into crates, issue 44, removes it).
const KNOWN_CYCLES: &[(&str, &[&str])] = &[("supervisor", &["output", "run", "runfile"])];

/// The workspace's crates (name → folder, normal dependencies inside the workspace).
fn crates() -> BTreeMap<String, (String, BTreeSet<String>)> {
    let o = Command::new(env!("CARGO"))
        .current_dir(repo())
        .args(["metadata", "--format-version", "1", "--no-deps", "--offline"])
        .output_bounded()
        .unwrap();
    assert!(o.status.success(), "cargo metadata: {}", String::from_utf8_lossy(&o.stderr));
    let m: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let pkgs = m["packages"].as_array().unwrap();
    let names: BTreeSet<String> = pkgs.iter().map(|p| p["name"].as_str().unwrap().to_string()).collect();
    let root = repo();
    pkgs.iter()
        .map(|p| {
            let manifest = Path::new(p["manifest_path"].as_str().unwrap());
            let dir = manifest.parent().unwrap().strip_prefix(&root).unwrap().display().to_string();
            let deps = p["dependencies"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|d| d["kind"].is_null() && names.contains(d["name"].as_str().unwrap()))
                .map(|d| d["name"].as_str().unwrap().to_string())
                .collect();
            (p["name"].as_str().unwrap().to_string(), (dir, deps))
        })
        .collect()
}

/// docs/architecture.md's crate table: folder (`common/`) → its "knows" cell.
fn documented() -> BTreeMap<String, String> {
    let text = std::fs::read_to_string(repo().join("docs/architecture.md")).unwrap();
    let table = text.split("## Crates").nth(1).expect("a \"## Crates\" section");
    table
        .lines()
        .take_while(|l| !l.starts_with("## "))
        .filter(|l| l.starts_with("| `"))
        .filter_map(|l| {
            let cells: Vec<&str> = l.split(" | ").collect();
            let folder = cells.first()?.trim_start_matches("| `").split('`').next()?.trim_end_matches('/');
            Some((folder.to_string(), cells.last()?.trim_end_matches(" |").to_string()))
        })
        .collect()
}

#[test]
fn every_crate_and_what_it_depends_on_is_in_the_architecture_page() {
    let docs = documented();
    let mut wrong = Vec::new();
    for (name, (dir, deps)) in crates() {
        let Some(knows) = docs.get(&dir) else {
            wrong.push(format!("{name} ({dir}/): no row in docs/architecture.md"));
            continue;
        };
        for d in deps {
            // "both" is the page's word for common and contract together
            let named = knows.contains(&format!("`{d}`"))
                || (knows.starts_with("both") && (d == "common" || d == "contract"))
                || knows.starts_with("— (above everything)");
            if !named {
                wrong.push(format!("{name} depends on {d}, which its row (\"{knows}\") does not name"));
            }
        }
    }
    assert!(wrong.is_empty(), "docs/architecture.md and the crates disagree:\n{}", wrong.join("\n"));
}

/// `{`, written so that a brace counter reading this file is not misled.
const OPEN_BRACE: char = '\u{7b}';

/// The source of a file without comments and without a trailing `#[cfg(test)] mod tests { … }`.
fn code_of(text: &str) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let end = (0..lines.len())
        .find(|&i| {
            lines[i].trim() == "#[cfg(test)]"
                && lines.get(i + 1).is_some_and(|n| n.trim().starts_with("mod ") && n.trim().ends_with(OPEN_BRACE))
        })
        .unwrap_or(lines.len());
    lines[..end].iter().map(|l| l.split("//").next().unwrap_or("")).collect::<Vec<_>>().join("\n")
}

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The top-level modules of `src` and which others each references by `crate::`.
fn module_graph(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mods: BTreeSet<String> = std::fs::read_dir(src)
        .unwrap()
        .flatten()
        .filter_map(|e| {
            let n = e.file_name().to_string_lossy().to_string();
            let n = n.strip_suffix(".rs").map(str::to_string).unwrap_or(n);
            (!["main", "lib", "bin"].contains(&n.as_str())).then_some(n)
        })
        .collect();
    let mut g = BTreeMap::new();
    for m in &mods {
        let mut files = Vec::new();
        let file = src.join(format!("{m}.rs"));
        if file.exists() {
            files.push(file);
        }
        rust_files(&src.join(m), &mut files);
        let mut to = BTreeSet::new();
        for f in files {
            let name = f.file_name().unwrap().to_string_lossy().to_string();
            if name.ends_with("tests.rs") || f.components().any(|c| c.as_os_str() == "tests") {
                continue;
            }
            let code = code_of(&std::fs::read_to_string(&f).unwrap());
            for (i, _) in code.match_indices("crate::") {
                let rest = &code[i + 7..];
                let id: String = rest.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect();
                if id != *m && mods.contains(&id) {
                    to.insert(id);
                }
            }
        }
        g.insert(m.clone(), to);
    }
    g
}

/// The modules on a cycle: those that reach themselves.
fn on_cycles(g: &BTreeMap<String, BTreeSet<String>>) -> BTreeSet<String> {
    let reach = |from: &str| {
        let mut seen = BTreeSet::new();
        let mut todo: Vec<String> = g[from].iter().cloned().collect();
        while let Some(n) = todo.pop() {
            if seen.insert(n.clone()) {
                todo.extend(g.get(&n).into_iter().flatten().cloned());
            }
        }
        seen
    };
    g.keys().filter(|m| reach(m).contains(*m)).cloned().collect()
}

#[test]
fn no_crate_has_modules_that_import_each_other_round() {
    let mut wrong = Vec::new();
    for (name, (dir, _)) in crates() {
        let src = repo().join(&dir).join("src");
        if !src.is_dir() {
            continue;
        }
        let cyc = on_cycles(&module_graph(&src));
        let known: BTreeSet<String> = KNOWN_CYCLES
            .iter()
            .filter(|(c, _)| *c == name)
            .flat_map(|(_, ms)| ms.iter().map(|m| m.to_string()))
            .collect();
        if cyc != known {
            wrong.push(format!("{name}: modules on a cycle {cyc:?}, listed {known:?}"));
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

/// The check itself finds a cycle it is shown (a test that cannot fail proves nothing).
#[test]
fn the_cycle_check_finds_a_cycle() {
    let g: BTreeMap<String, BTreeSet<String>> = [
        ("a".to_string(), BTreeSet::from(["b".to_string()])),
        ("b".to_string(), BTreeSet::from(["a".to_string()])),
        ("c".to_string(), BTreeSet::from(["a".to_string()])),
    ]
    .into();
    assert_eq!(on_cycles(&g), BTreeSet::from(["a".to_string(), "b".to_string()]));
    let dir = temp_dir("layers");
    std::fs::create_dir_all(dir.join("src/x")).unwrap();
    std::fs::write(dir.join("src/lib.rs"), "mod x; mod y;").unwrap();
    std::fs::write(dir.join("src/x/mod.rs"), "use crate::y::Y; // crate::z in a comment\n").unwrap();
    std::fs::write(dir.join("src/y.rs"), "pub struct Y;\n#[cfg(test)]\nmod tests {\n use crate::x::*;\n}\n").unwrap();
    let g = module_graph(&dir.join("src"));
    assert!(on_cycles(&g).is_empty(), "a test module's import is not an edge: {g:?}");
    std::fs::write(dir.join("src/y.rs"), "use crate::x::X;\n").unwrap();
    assert_eq!(on_cycles(&module_graph(&dir.join("src"))).len(), 2);
    let _ = std::fs::remove_dir_all(dir);
}
