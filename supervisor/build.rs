//! Names the build for the run index: `git describe --always --tags` of the tree the
//! supervisor is compiled from, with `-dirty` when the work tree differs from HEAD, as
//! WMR_GIT_DESCRIBE ("" outside a git checkout: the crate's version is used instead). Rerun
//! when HEAD, the index or the supervisor's sources change, so "-dirty" is as of the last build
//! of this crate (WMR_BUILD at run time overrides it all).
//!
//! Nothing here may write `.git/index`, which this script watches: `git describe --dirty`
//! refreshes it, so every build of this crate made the next one run the script again and
//! rebuild the crate with nothing changed (2–3 min a release build). `describe` without
//! `--dirty` and `diff-index` (which compares without refreshing) only read it.
use std::process::Command;

fn git(root: &std::path::Path, args: &[&str]) -> Option<std::process::Output> {
    Command::new("git").args(args).env("GIT_OPTIONAL_LOCKS", "0").current_dir(root).output().ok()
}

fn main() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    for p in [".git/HEAD", ".git/index", ".git/refs"] {
        let p = root.join(p);
        if p.exists() {
            println!("cargo:rerun-if-changed={}", p.display());
        }
    }
    println!("cargo:rerun-if-changed=src");
    let described = git(&root, &["describe", "--always", "--tags"])
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default();
    // exit 1: the tracked files differ from HEAD (a file only touched counts too: no refresh)
    let dirty = git(&root, &["diff-index", "--quiet", "HEAD", "--"]).is_some_and(|o| o.status.code() == Some(1));
    let name = if dirty && !described.is_empty() { format!("{described}-dirty") } else { described };
    println!("cargo:rustc-env=WMR_GIT_DESCRIBE={name}");
}
