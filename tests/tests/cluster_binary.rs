//! The cluster build (scripts/cluster-build.sh, docs/cluster.md) read by binutils, not by us:
//! every glibc symbol version it needs is 2.28 or older (RHEL/Rocky 8), it needs no shared
//! library beyond glibc's own, and it computes what the test build computes (a SIL trace bit
//! for bit, a suite's table line for line). The Slurm test (slurm.rs) runs it on the nodes.

use std::process::Command;
use wmr_hil_tests::Bounded;
use wmr_hil_tests::*;

/// glibc's own libraries: present on every node that has a glibc at all.
const GLIBC_LIBS: [&str; 7] =
    ["libc.so.6", "libm.so.6", "libpthread.so.0", "libdl.so.2", "librt.so.1", "ld-linux-x86-64.so.2", "libutil.so.1"];

fn tool(prog: &str, args: &[&str]) -> String {
    let o = Command::new(prog).args(args).output_bounded().unwrap_or_else(|e| panic!("{prog}: {e}"));
    assert!(o.status.success(), "{prog} {args:?}: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).to_string()
}

/// "GLIBC_2.17" → (2, 17).
fn version(v: &str) -> Option<(u32, u32)> {
    let mut it = v.strip_prefix("GLIBC_")?.split('.').map(|p| p.parse::<u32>().ok());
    Some((it.next()??, it.next().flatten().unwrap_or(0)))
}

#[test]
fn the_cluster_supervisor_needs_glibc_2_28_at_most_and_no_other_library() {
    let bin = cluster_bin_dir().join("supervisor");
    let b = bin.to_str().unwrap();
    // the versions of the dynamic symbols it imports (objdump -T), and its NEEDED entries
    let syms = tool("objdump", &["-T", b]);
    let words: Vec<&str> = syms.split_whitespace().map(|w| w.trim_matches(|c| c == '(' || c == ')')).collect();
    assert!(!words.contains(&"GLIBC_PRIVATE"), "needs glibc's private symbols");
    let versions: Vec<(u32, u32)> =
        words.iter().filter(|w| w.starts_with("GLIBC_")).filter_map(|w| version(w)).collect();
    assert!(!versions.is_empty(), "no GLIBC_ symbol versions read: {syms}");
    let highest = versions.iter().max().unwrap();
    assert!(*highest <= (2, 28), "needs GLIBC_{}.{}: newer than RHEL/Rocky 8's 2.28", highest.0, highest.1);
    assert!(!words.iter().any(|w| w.starts_with("GLIBCXX") || w.starts_with("CXXABI")), "needs libstdc++");
    let dynamic = tool("readelf", &["-d", "-W", b]);
    let needed: Vec<&str> = dynamic
        .lines()
        .filter(|l| l.contains("(NEEDED)"))
        .filter_map(|l| l.split('[').nth(1)?.split(']').next())
        .collect();
    assert!(needed.contains(&"libc.so.6"), "{dynamic}");
    let other: Vec<&&str> = needed.iter().filter(|n| !GLIBC_LIBS.contains(n)).collect();
    assert!(other.is_empty(), "needs libraries a node may lack: {other:?}");
    let interp = tool("readelf", &["-l", "-W", b]);
    assert!(interp.contains("[Requesting program interpreter: /lib64/ld-linux-x86-64.so.2]"), "{interp}");
}

#[test]
fn the_cluster_supervisor_computes_what_the_test_build_computes() {
    let cluster = cluster_bin_dir().join("supervisor");
    let scn = scenario("u-shape.toml");
    let args = ["simulate", "--scenario", scn.as_str(), "--controller", "fpp-nftsmc", "--json"];
    let o = Command::new(&cluster).current_dir(repo()).args(args).output_bounded().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let theirs = json_of(&o);
    let ours = simulate(&scn, "fpp-nftsmc", &[]);
    assert!(ours["trace_sha256"].is_string(), "{ours:#}");
    assert_eq!(theirs["trace_sha256"], ours["trace_sha256"], "the cluster build's trace differs");
    assert_eq!(theirs["final_state"], ours["final_state"]);
    // a suite (sil), its verdict table line for line
    let dir = temp_dir("cluster-suite");
    let suite = repo().join("suites/paper.toml");
    let table = |prog: &std::path::Path, out: &str| {
        let o = Command::new(prog)
            .current_dir(repo())
            .env("WMR_RUN_INDEX", "")
            .arg("test")
            .arg(&suite)
            .args(["--mode", "sil", "--out"])
            .arg(dir.join(out))
            .output_bounded()
            .unwrap();
        assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
        let t = String::from_utf8_lossy(&o.stdout).to_string();
        t.lines().filter(|l| !l.starts_with("suite paper:")).map(str::to_string).collect::<Vec<_>>()
    };
    let theirs = table(&cluster, "cluster");
    assert!(theirs.iter().any(|l| l.ends_with("pass")), "{theirs:#?}");
    assert_eq!(theirs, table(&bin_dir().join("supervisor"), "test-build"));
    let _ = std::fs::remove_dir_all(dir);
}
