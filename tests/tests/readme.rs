//! Every command of the README's "Other things to run" runs as written (in a short form: one
//! second of run, a few sweep samples, temporary folders), or is named below with the reason it
//! cannot run here; every flag it gives is one its subcommand has. A line added to the README
//! without either fails this test.

use std::collections::BTreeMap;
use wmr_hil_tests::Bounded;
use wmr_hil_tests::*;

/// README lines that need what a test machine does not have, by a word they contain.
const NOT_HERE: [(&str, &str); 10] = [
    ("scripts/deps.sh", "installs Debian packages (test.sh ran `deps.sh --tests` before this suite)"),
    ("inject --run-id", "needs a rig running in another terminal (tests/tests/live.rs drives it)"),
    ("conform --run-id", "needs a plant started by hand (tests/tests/contract.rs does it)"),
    ("--remote-controller", "a second machine (tests/tests/two_machines.rs runs it in network namespaces)"),
    ("wmr-gateway certs", "writes credentials for a named host (tests/tests/link_security.rs makes them)"),
    ("--live", "serves a WebSocket on a fixed port (tests/tests/live.rs uses a free one)"),
    ("netns-pair.sh", "makes network namespaces for a minute (tests/tests/two_machines.rs)"),
    ("bench --seconds", "a benchmark of minutes (docs/performance.md)"),
    ("soak.sh", "an hour-long soak"),
    ("fuzz.sh", "cargo-fuzz on nightly (tests/tests/fuzz_regressions.rs replays its corpus)"),
];

fn readme_commands() -> Vec<String> {
    let text = std::fs::read_to_string(repo().join("README.md")).unwrap();
    let block = text.split("## Other things to run").nth(1).unwrap().split("```sh").nth(1).unwrap();
    let block = block.split("```").next().unwrap();
    let mut out = Vec::new();
    let mut cur = String::new();
    for l in block.lines() {
        let l = l.split(" # ").next().unwrap().trim_end();
        cur += l.trim_end_matches('\\');
        if l.ends_with('\\') {
            cur.push(' ');
            continue;
        }
        if !cur.trim().is_empty() {
            out.push(cur.split_whitespace().collect::<Vec<_>>().join(" "));
        }
        cur.clear();
    }
    out
}

fn help_of(sub: &str) -> String {
    let out = supervisor().args(sub.split(' ')).arg("--help").output_bounded().unwrap();
    String::from_utf8_lossy(&out.stdout).to_string()
}

/// The short form of a README line, run with `$S` = the supervisor: its words.
fn short_form(line: &str, dir: &std::path::Path, folder: &str) -> Vec<String> {
    let mut l = line.trim_start_matches("$S ").to_string();
    for (from, to) in
        [("--duration 60", "--duration 1"), ("--samples 200", "--samples 4"), ("--samples 10000", "--samples 8")]
    {
        l = l.replace(from, to);
    }
    // optional parts in brackets are left out
    while let (Some(a), Some(b)) = (l.find('['), l.find(']')) {
        if b < a {
            break;
        }
        l.replace_range(a..=b, "");
    }
    l = l.replace("runs/<folder>", folder).replace("/tmp/sim", &dir.join("sim").display().to_string());
    let mut words = shell_words(&l);
    // a run's short form is one second long
    if words.first().is_some_and(|w| w == "run") && !words.iter().any(|w| w == "--duration") {
        words.extend(["--duration".to_string(), "1".to_string()]);
    }
    words
}

/// Words as a shell splits them: on blanks, except inside double quotes.
fn shell_words(l: &str) -> Vec<String> {
    let (mut out, mut cur, mut quoted) = (Vec::new(), String::new(), false);
    for c in l.chars() {
        match c {
            '"' => quoted = !quoted,
            c if c.is_whitespace() && !quoted => {
                if !cur.is_empty() {
                    out.push(std::mem::take(&mut cur));
                }
            }
            c => cur.push(c),
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// A lockstep run's folder, for the commands that read one.
fn a_run_folder(dir: &std::path::Path) -> String {
    let f = dir.join("run");
    let out = supervisor()
        .args(["run", "--scenario", &scenario("u-shape.toml"), "--lockstep", "--duration", "1"])
        .args(["--run-id", &run_id("rdm"), "--out"])
        .arg(&f)
        .output_bounded()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    f.display().to_string()
}

/// Shard files and FMUs into the test's folder, scenarios and examples from the repository.
fn with_paths(words: Vec<String>, dir: &std::path::Path) -> Vec<String> {
    words
        .into_iter()
        .map(|w| {
            if (w.ends_with(".json") && w.starts_with('s')) || w.ends_with(".fmu") {
                dir.join(&w).display().to_string()
            } else if w.starts_with("scenarios/") || w.starts_with("examples/") {
                repo().join(&w).display().to_string()
            } else {
                w
            }
        })
        .collect()
}

#[test]
fn every_readme_command_runs_as_written_or_says_why_not() {
    let dir = temp_dir("readme");
    let lines = readme_commands();
    assert!(lines.len() > 10, "{lines:?}");
    let mut helps = BTreeMap::new();
    let mut folder = None;
    let mut failures = Vec::new();
    for (n, line) in lines.iter().enumerate() {
        if let Some((_, why)) = NOT_HERE.iter().find(|(w, _)| line.contains(w)) {
            eprintln!("not here: {line} ({why})");
            continue;
        }
        if line.starts_with("cargo ") && !line.contains("cargo bench") {
            continue; // the build itself, which the test suite has done
        }
        if line.starts_with("cargo bench") {
            eprintln!("not here: {line} (a benchmark)");
            continue;
        }
        assert!(line.starts_with("$S ") || line.starts_with("S="), "a README command this test does not know: {line}");
        if line.starts_with("S=") {
            continue;
        }
        // `fmu export`: a subcommand's own subcommand (its second word is no flag)
        let words: Vec<&str> = line.split_whitespace().collect();
        let sub = match words.get(2) {
            Some(w) if words[1] == "fmu" && !w.starts_with('-') => format!("{} {w}", words[1]),
            _ => words[1].to_string(),
        };
        let help = helps.entry(sub.clone()).or_insert_with(|| help_of(&sub));
        for flag in line.split_whitespace().filter(|w| w.starts_with("--")) {
            let flag = flag.trim_start_matches('[').split('=').next().unwrap();
            if !help.contains(flag) {
                failures.push(format!("{line}: `supervisor {sub}` has no {flag}"));
            }
        }
        // a folder for the commands that read one: the first lockstep run's
        let folder_path = folder.get_or_insert_with(|| a_run_folder(&dir));
        let mut words = short_form(line, &dir, folder_path);
        if words.first().is_some_and(|w| w == "run") && !words.iter().any(|w| w == "--run-id") {
            words.extend(["--run-id".to_string(), run_id("rdm")]);
        }
        if words.first().is_some_and(|w| w == "run" || w == "test") && !words.iter().any(|w| w == "--out") {
            words.extend(["--out".to_string(), dir.join(format!("r{n}")).display().to_string()]);
        }
        // a redirect into a shard file: stdout captured into it
        let (words, into) = match words.iter().position(|w| w == ">") {
            Some(i) => (words[..i].to_vec(), Some(dir.join(&words[i + 1]))),
            None => (words, None),
        };
        let words = with_paths(words, &dir);
        // the README's commands share one run index (`runs` reads what the runs before it wrote)
        let out = supervisor().env("WMR_RUN_INDEX", dir.join("index.sqlite")).args(&words).output_bounded().unwrap();
        if let Some(p) = into {
            std::fs::write(p, &out.stdout).unwrap();
        }
        if !out.status.success() {
            failures.push(format!(
                "{line}\n  ran as: supervisor {}\n  exit {:?}: {}",
                words.join(" "),
                out.status.code(),
                String::from_utf8_lossy(&out.stderr).lines().last().unwrap_or("")
            ));
        }
        if line.contains("--shard 0/4") {
            // the README merges four shards; the other three as the first
            for k in 1..4 {
                let w: Vec<String> = words.iter().map(|w| w.replace("0/4", &format!("{k}/4"))).collect();
                let o = supervisor().args(&w).output_bounded().unwrap();
                std::fs::write(dir.join(format!("s{k}.json")), &o.stdout).unwrap();
            }
        }
    }
    assert!(failures.is_empty(), "README commands that do not run as written:\n{}", failures.join("\n"));
    let _ = std::fs::remove_dir_all(dir);
}
