//! Helpers for the integration tests in `tests/tests/`: locate the real binaries, give every rig
//! run its own run id (its own iceoryx2 namespace), and check that a run left nothing behind.
//!
//! The binaries are the workspace's own, built beside this test (`cargo build --workspace` before
//! `cargo test --workspace`, as the README's test command does).

pub mod bounded;
pub mod browser;
pub mod debug_text;
pub mod odrive;
pub mod pair;

pub use bounded::Bounded;
pub use bounded::BoundedChild;
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStderr, Command, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};

/// Folder with the workspace binaries of the profile this test was built in.
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable");
    // target/<profile>/deps/<test> → target/<profile>
    let dir = exe.parent().and_then(Path::parent).expect("target/<profile>").to_path_buf();
    for b in ["supervisor", "plant-proc", "controller-proc"] {
        assert!(
            dir.join(b).exists(),
            "{} is missing in {}: run `cargo build --workspace --bins` first",
            b,
            dir.display()
        );
    }
    dir
}

/// The folder of the cluster build's supervisor (scripts/cluster-build.sh, which
/// scripts/test.sh runs before the tests): target/x86_64-unknown-linux-gnu/cluster beside
/// target/<profile>.
pub fn cluster_bin_dir() -> PathBuf {
    let target = bin_dir().parent().expect("target/").to_path_buf();
    let dir = target.join("x86_64-unknown-linux-gnu/cluster");
    assert!(
        dir.join("supervisor").exists(),
        "the cluster build is missing in {}: run scripts/cluster-build.sh first (scripts/test.sh does)",
        dir.display()
    );
    dir
}

/// The supervisor, run from the repository root, with no run index (a test that wants one sets
/// WMR_RUN_INDEX on the command: the user's runs/index.sqlite never gets the tests' runs).
pub fn supervisor() -> Command {
    let mut c = Command::new(bin_dir().join("supervisor"));
    c.current_dir(repo()).env("WMR_RUN_INDEX", "");
    c
}

/// The repository root (scenarios/ lives there).
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("repo root").to_path_buf()
}

pub fn scenario(name: &str) -> String {
    repo().join("scenarios").join(name).display().to_string()
}

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// A run id unique to this test process and call.
pub fn run_id(tag: &str) -> String {
    format!("t{}-{}-{}", std::process::id(), tag, COUNTER.fetch_add(1, Ordering::Relaxed))
}

/// A fresh temporary folder for one test.
pub fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wmr-test-{}", run_id(tag)));
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// `simulate` of SMC on the line scenario for 2 s with `--out`: a fresh folder of its trace and
/// plots (asserted to have succeeded).
pub fn simulate_smc_out(tag: &str) -> PathBuf {
    let dir = temp_dir(tag);
    let out = supervisor()
        .args(["simulate", "--scenario", &scenario("line.toml"), "--controller", "smc", "--duration", "2", "--out"])
        .arg(&dir)
        .output_bounded()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    dir
}

pub fn json_of(out: &Output) -> serde_json::Value {
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "stdout is not JSON ({e}); stdout:\n{}\nstderr:\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

/// `simulate --json` for one controller; returns its result object.
pub fn simulate(scn: &str, controller: &str, extra: &[&str]) -> serde_json::Value {
    let out = supervisor()
        .args(["simulate", "--scenario", scn, "--controller", controller, "--json"])
        .args(extra)
        .output_bounded()
        .expect("run supervisor");
    assert!(out.status.success(), "simulate failed: {}", String::from_utf8_lossy(&out.stderr));
    json_of(&out)
}

/// Files of a run id still present in /dev/shm or under /tmp/iceoryx2.
pub fn residue(run_id: &str) -> Vec<String> {
    let prefix = format!("wmr_{run_id}_");
    let mut out = Vec::new();
    fn walk(dir: &Path, depth: usize, prefix: &str, out: &mut Vec<String>) {
        if let Ok(rd) = std::fs::read_dir(dir) {
            for e in rd.flatten() {
                let p = e.path();
                if p.is_dir() && depth > 0 {
                    walk(&p, depth - 1, prefix, out);
                } else if e.file_name().to_string_lossy().starts_with(prefix) {
                    out.push(p.display().to_string());
                }
            }
        }
    }
    walk(Path::new("/dev/shm"), 0, &prefix, &mut out);
    walk(Path::new("/tmp/iceoryx2"), 2, &prefix, &mut out);
    out
}

/// True while a process with this pid exists (and is not a zombie).
pub fn alive(pid: u64) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(s) => !s.rsplit(')').next().unwrap_or("").trim_start().starts_with('Z'),
        Err(_) => false,
    }
}

/// Asserts that the run left no process and no file behind.
pub fn assert_clean(run_id: &str, report: &serde_json::Value) {
    let left = residue(run_id);
    assert!(left.is_empty(), "run {run_id} left files behind: {left:?}");
    for who in ["plant", "controller"] {
        if let Some(pid) = report["pids"][who].as_u64() {
            assert!(!alive(pid), "{who} (pid {pid}) of run {run_id} is still running");
        }
    }
}

/// The rig's flags for a real-time run whose test is not about timing: no miss ends the run
/// and the plant's own watchdog waits 1e9 ticks. This VM stalls for more than the default 100
/// ticks now and then; a real-time run that must pass has to say so (the brief: no timing
/// thresholds in tests). Timing itself is judged in the benchmarks and the rig's reports.
pub const NO_TIMING: [&str; 4] = ["--miss-policy", "warn", "--plant-watchdog-ticks", "1000000000"];

/// `supervisor run ... --json` to completion; returns (exit code, report, stderr).
pub fn run_rig(run_id: &str, args: &[&str]) -> (i32, serde_json::Value, String) {
    let dir = temp_dir("rig");
    let out = supervisor()
        .args(["run", "--run-id", run_id, "--json", "--no-plots", "--out"])
        .arg(&dir)
        .args(args)
        .output_bounded()
        .expect("run supervisor");
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    let code = out.status.code().unwrap_or(-1);
    let report = if out.stdout.is_empty() { serde_json::Value::Null } else { json_of(&out) };
    if !report.is_null() {
        // the report on stdout is the one in the run folder
        let on_disk: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).expect("report.json")).unwrap();
        assert_eq!(on_disk["trace_sha256"], report["trace_sha256"]);
    }
    let _ = std::fs::remove_dir_all(dir);
    (code, report, stderr)
}

/// The rules a `supervisor conform --json` output failed, timing rules left out: their limits are
/// latencies, which this shared VM may break under a parallel test load (timing lives in the
/// reports, not in test asserts).
pub fn conform_failures(v: &serde_json::Value) -> Vec<String> {
    v["rules"]
        .as_array()
        .expect("conform JSON has rules")
        .iter()
        .filter(|r| r["pass"] == false && r["timing"] == false)
        .map(|r| r["rule"].as_str().unwrap_or("?").to_string())
        .collect()
}

/// `supervisor conform --role ROLE --phase PHASE --json` against peers started by `start` (one
/// per phase: each ends by itself, on FINAL or STOP), to the end: its exit code and JSON.
pub fn conform(id: &str, scn: &str, role: &str, phase: &str, start: &dyn Fn() -> Child) -> (i32, serde_json::Value) {
    let c = supervisor()
        .args(["conform", "--role", role, "--run-id", id, "--scenario", scn, "--phase", phase, "--json"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn conform");
    let phases = if phase == "all" { 2 } else { 1 };
    for _ in 0..phases {
        let st = start().wait_bounded().expect("wait peer");
        assert!(st.success(), "{role}: {st}");
    }
    let out = c.wait_with_output_bounded().expect("conform");
    let code = out.status.code().unwrap_or(-1);
    let v = serde_json::from_slice(&out.stdout).unwrap_or_else(|_| {
        panic!(
            "conform printed no JSON: {}\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
    });
    (code, v)
}

/// `supervisor run --run-id ID --json --no-plots --scenario u-shape.toml --out DIR EXTRA…`,
/// spawned with stdout and stderr piped (the caller reads and reaps it).
pub fn spawn_run(id: &str, dir: &Path, extra: &[&str]) -> Child {
    supervisor()
        .args(["run", "--run-id", id, "--json", "--no-plots", "--scenario", &scenario("u-shape.toml"), "--out"])
        .arg(dir)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn supervisor")
}

/// Reads `err` until a line contains `pat` (a process says where it is: no sleeps) and returns
/// that line; `seen` collects every line read. Panics if the stream ends first.
pub fn read_until(err: &mut impl BufRead, pat: &str, seen: &mut String) -> String {
    let mut line = String::new();
    loop {
        line.clear();
        let n = err.read_line(&mut line).unwrap_or(0);
        assert!(n > 0, "the process ended before saying `{pat}`:\n{seen}");
        seen.push_str(&line);
        if line.contains(pat) {
            return line;
        }
    }
}

/// The stderr of a spawned child, for [`read_until`].
pub fn stderr_of(child: &mut Child) -> std::io::BufReader<ChildStderr> {
    std::io::BufReader::new(child.stderr.take().expect("stderr piped"))
}
