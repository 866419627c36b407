//! Names the build for the run index: `git describe --always --dirty --tags` of the tree the
//! supervisor is compiled from, as WMR_GIT_DESCRIBE ("" outside a git checkout: the crate's
//! version is used instead). Rerun when HEAD, the index or the supervisor's sources change, so
//! "-dirty" is as of the last build of this crate (WMR_BUILD at run time overrides it all).
use std::process::Command;

fn main() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    for p in [".git/HEAD", ".git/index", ".git/refs"] {
        let p = root.join(p);
        if p.exists() {
            println!("cargo:rerun-if-changed={}", p.display());
        }
    }
    println!("cargo:rerun-if-changed=src");
    // GIT_OPTIONAL_LOCKS=0: `--dirty` must not refresh (rewrite) .git/index, which this script
    // watches: it did, so every build of this crate made the next one run it again and rebuild
    // the crate (2–3 min a release build) with nothing changed
    let described = Command::new("git")
        .args(["describe", "--always", "--dirty", "--tags"])
        .env("GIT_OPTIONAL_LOCKS", "0")
        .current_dir(&root)
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default();
    println!("cargo:rustc-env=WMR_GIT_DESCRIBE={described}");
}
