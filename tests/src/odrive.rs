//! The ODrive rig of the tests: drive-sim (emulated adapter and axes on pseudo-terminals, read
//! line by line, no sleeps), drive-bridge and `supervisor run --attach`, each test with its own
//! devices, run id and folders. Shared by `tests/odrive.rs` and `tests/odrive_safety.rs`.

use crate::bounded::Bounded;
use crate::bounded::BoundedChild;
use crate::*;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// The tests of this file run one at a time: each starts four to five processes that run at
/// 1 kHz (drive-sim, drive-bridge, supervisor, controller-proc), and eight of those at once on two
/// cores are a load no real rig sees. A panic in one test must not stop the others: poison is
/// ignored. They run as a real rig does, with `--rt` (SCHED_FIFO): at normal priority any other
/// load on the machine starves the 1 kHz chain and a bridge run fails (a bus queue that stays
/// full, a transient late by tens of ticks), which is not what these tests are about.
pub fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|p| p.into_inner())
}

/// Both firmware lines, as `[drive] firmware` names them.
pub const FIRMWARES: [&str; 2] = ["0.5.6", "0.6"];

/// A bridge config with its devices in `dir`: two buses, two axes each, right side reversed,
/// for drives of firmware `fw` (0.5.6 has none of 0.6's cyclic telemetry messages).
pub fn bridge_config(dir: &Path, fw: &str) -> PathBuf {
    let mut text = std::fs::read_to_string(repo().join("examples/odrive/bridge.toml")).unwrap();
    assert!(text.contains("firmware = \"0.6\""), "the example config is a 0.6 rig");
    text = text.replace("firmware = \"0.6\"", &format!("firmware = \"{fw}\""));
    if fw == "0.5.6" {
        text = text.lines().filter(|l| !l.contains("0.6 only")).collect::<Vec<_>>().join("\n");
    }
    // generous timeouts: eight processes at 1 kHz share two cores while the tests run in parallel,
    // and this VM stalls; the faults under test are silence and errors, not their timing
    let text = text
        .replace("/tmp/wmr-odrive/", &format!("{}/", dir.display()))
        .replace("feedback_timeout_ms = 20 ", &format!("feedback_timeout_ms = {FEEDBACK_TIMEOUT_MS} "))
        .replace("heartbeat_rate_ms = 100 ", "heartbeat_rate_ms = 100\nheartbeat_timeout_ms = 1000 ");
    let p = dir.join("bridge.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// A bridge config for `fw` with `key = value` lines set under `[drive]` (a key already there
/// is replaced).
pub fn config_with(dir: &Path, fw: &str, set: &[(&str, &str)]) -> PathBuf {
    let p = bridge_config(dir, fw);
    let mut text = std::fs::read_to_string(&p).unwrap();
    for (k, v) in set {
        let line = text.lines().find(|l| l.starts_with(&format!("{k} "))).map(str::to_string);
        text = match line {
            Some(l) => text.replace(&l, &format!("{k} = {v}")),
            None => text.replacen("[drive]\n", &format!("[drive]\n{k} = {v}\n"), 1),
        };
    }
    std::fs::write(&p, text).unwrap();
    p
}

pub struct Sim {
    pub child: Child,
    /// drive-sim's stdout, line by line, from a reader thread (so every wait has a bound).
    out: std::sync::mpsc::Receiver<String>,
    /// Every line drive-sim printed so far (what `wait_for` read past included).
    pub log: String,
}

/// How long a test waits for a line of drive-sim before it fails with what it saw (a run that
/// ended before the instant a test waits for must fail the test, never hang it).
pub const SIM_WAIT: std::time::Duration = std::time::Duration::from_secs(120);

impl Sim {
    /// Starts drive-sim and reads its output until it says `ready` (no sleeps).
    pub fn start(cfg: &Path, truth: &Path, faults: &[&str]) -> Sim {
        Sim::start_with(cfg, truth, faults, &[])
    }
    /// With drive-sim's own arguments too (`--firmware`, `--fw-version`, `--motor-limit-nm`).
    pub fn start_with(cfg: &Path, truth: &Path, faults: &[&str], extra: &[&str]) -> Sim {
        let mut c = Command::new(bin_dir().join("drive-sim"));
        c.args(extra);
        c.args(["--rt", "--scenario", &scenario("u-shape.toml"), "--watchdog-ms", "50", "--config"])
            .arg(cfg)
            .arg("--truth")
            .arg(truth);
        for f in faults {
            c.args(["--fault", f]);
        }
        let mut child = c.stdout(Stdio::piped()).spawn().expect("drive-sim");
        let stdout = BufReader::new(child.stdout.take().unwrap());
        let (tx, out) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in stdout.lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        // from here on Drop reaps it, whatever happens
        let mut sim = Sim { child, out, log: String::new() };
        sim.wait_for("drive-sim: ready", 1);
        sim
    }
    /// Reads drive-sim's lines until `n` contain `pat`; fails after [`SIM_WAIT`] with its log.
    pub fn wait_for(&mut self, pat: &str, n: usize) -> Vec<String> {
        let mut got = Vec::new();
        let until = std::time::Instant::now() + SIM_WAIT;
        while got.len() < n {
            let left = until.saturating_duration_since(std::time::Instant::now());
            let line = match self.out.recv_timeout(left) {
                Ok(l) => l,
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                    panic!("no `{pat}` ×{n} from drive-sim within {SIM_WAIT:?}; seen {got:?}; its log:\n{}", self.log)
                }
                Err(_) => panic!("drive-sim ended before `{pat}` ×{n}; seen {got:?}; its log:\n{}", self.log),
            };
            self.log += &line;
            self.log.push('\n');
            if line.contains(pat) {
                got.push(line.trim().to_string());
            }
        }
        got
    }
    pub fn stop(self) -> String {
        // SAFETY: plain kill(2) on our child.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
        // the reader thread ends with drive-sim's stdout (bounded: a drive-sim that ignores
        // SIGTERM is killed by Drop after this)
        let mut rest = String::new();
        while let Ok(l) = self.out.recv_timeout(SIM_WAIT) {
            rest += &l;
            rest.push('\n');
        }
        rest
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub fn bridge(id: &str, cfg: &Path) -> Child {
    bridge_with(id, cfg, Path::new(&scenario("u-shape.toml")))
}

pub fn bridge_with(id: &str, cfg: &Path, scn: &Path) -> Child {
    Command::new(bin_dir().join("drive-bridge"))
        .args(["--rt", "--run-id", id, "--scenario"])
        .arg(scn)
        .arg("--config")
        .arg(cfg)
        .stderr(Stdio::piped())
        .spawn()
        .expect("drive-bridge")
}

/// The U-shape scenario for a bridge whose own watchdog must not fire in a test about its data
/// path: a VM stall of over 100 ms (this VM stalls up to ~165 ms) is 100 ticks without torque,
/// and the plant's watchdog (`plant_watchdog_ticks` = 100, read by the bridge from its scenario)
/// rightly safe-stops the robot; the rig tests pass `--plant-watchdog-ticks` for the same reason.
/// The same watchdog for the supervisor (`--plant-watchdog-ticks`): it compares what the bridge
/// states it runs with its own before START.
pub const NO_PLANT_WATCHDOG: &str = "1000000000";

pub fn scenario_without_plant_watchdog(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(scenario("u-shape.toml")).unwrap();
    let text = text.replacen("[rig]\n", "[rig]\nplant_watchdog_ticks = 1000000000\n", 1);
    assert!(text.contains("plant_watchdog_ticks = 1000000000"), "u-shape.toml has no [rig] table");
    let p = dir.join("u-shape-no-plant-watchdog.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// The deadline policy of the tests' runs: escalate only after this many misses in a row, not
/// the rig's default 5 (debug builds of eight processes on two cores miss deadlines; the tests
/// are about faults, and misses are in the report) — but never not at all: with escalation off,
/// a starved host held one torque for 882 ticks in a row and the run "passed" without settling
/// (issue 33). Above the tests' [`FEEDBACK_TIMEOUT_MS`] (ticks of 1 ms), so an axis gone silent
/// or held in a backlog is named as the drive fault it is before its misses escalate.
pub const ESCALATE_AFTER_MISSES: u64 = 300;
const _: () = assert!(ESCALATE_AFTER_MISSES > FEEDBACK_TIMEOUT_MS);

/// The bridge's feedback timeout in the tests (the example's 20 ms is for a quiet host).
pub const FEEDBACK_TIMEOUT_MS: u64 = 250;

/// `supervisor run --attach --json` keeping the run folder; (exit code, report), escalating
/// after [`ESCALATE_AFTER_MISSES`].
pub fn run_attached(id: &str, dir: &Path, extra: &[&str]) -> (i32, serde_json::Value) {
    try_run_attached(id, dir, extra).unwrap_or_else(|e| panic!("{e}"))
}

/// [`run_attached`], a run without a report an error (the supervisor's stderr) for the test to
/// report with what else it knows (the bridge's stderr, say).
pub fn try_run_attached(id: &str, dir: &Path, extra: &[&str]) -> Result<(i32, serde_json::Value), String> {
    let out = supervisor()
        .args([
            "run",
            "--run-id",
            id,
            "--json",
            "--no-plots",
            "--attach",
            "--rt",
            "--scenario",
            &scenario("u-shape.toml"),
            "--out",
        ])
        .arg(dir.join("run"))
        .args(["--escalate-after", &ESCALATE_AFTER_MISSES.to_string()])
        .args(extra)
        .output_bounded()
        .unwrap();
    let rep = serde_json::from_slice(&out.stdout).unwrap_or(serde_json::Value::Null);
    if rep.is_null() {
        return Err(format!("no report: {}", String::from_utf8_lossy(&out.stderr)));
    }
    Ok((out.status.code().unwrap_or(-1), rep))
}

pub fn csv(p: &Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(p)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap_or(f64::NAN)).collect())
        .collect()
}

/// The bridge's start-up alone, against drive-sim with `sim_args`: its exit code and stderr.
/// A bridge that gets as far as READY (it would wait for a START that never comes) is killed
/// and the test fails, instead of hanging.
pub fn startup_only(fw: &str, faults: &[&str], sim_args: &[&str]) -> (Option<i32>, String) {
    match startup(fw, faults, sim_args) {
        Startup::Through(all) => panic!("{fw} {sim_args:?}: start-up went through: {all}"),
        Startup::Ended(code, all) => (code, all),
    }
}

/// How the bridge's start-up against drive-sim ended.
pub enum Startup {
    /// It brought every axis to closed loop (then it was killed); its stderr up to there.
    Through(String),
    /// It exited (exit code, stderr).
    Ended(Option<i32>, String),
}

/// The bridge's start-up alone against drive-sim, until every axis is in closed loop (the
/// bridge is killed there: it would wait for a START that never comes) or the bridge exits.
pub fn startup(fw: &str, faults: &[&str], sim_args: &[&str]) -> Startup {
    let dir = temp_dir("ods");
    let cfg = bridge_config(&dir, fw);
    let sim = Sim::start_with(&cfg, &dir.join("truth.csv"), faults, sim_args);
    let mut br = bridge(&run_id("ods"), &cfg);
    let mut err = BufReader::new(br.stderr.take().unwrap());
    let (mut all, mut line) = (String::new(), String::new());
    while err.read_line(&mut line).unwrap() > 0 {
        all += &line;
        if line.contains("axes in CLOSED_LOOP_CONTROL") {
            let _ = br.kill();
            let _ = br.wait();
            sim.stop();
            return Startup::Through(all);
        }
        line.clear();
    }
    let st = br.wait_bounded().unwrap();
    sim.stop();
    Startup::Ended(st.code(), all)
}

/// `supervisor run --attach --json` of 10 s into `dir/run`, read until it says the run started
/// (its stdout piped, for the report; its stderr returned so that it is not closed early).
pub fn started_attached_run(id: &str, dir: &Path) -> (Child, std::io::BufReader<std::process::ChildStderr>) {
    started_attached_run_with(id, dir, &[])
}

/// [`started_attached_run`] with more arguments.
pub fn started_attached_run_with(
    id: &str,
    dir: &Path,
    extra: &[&str],
) -> (Child, std::io::BufReader<std::process::ChildStderr>) {
    let mut sup = supervisor()
        .args(["run", "--run-id", id, "--json", "--no-plots", "--attach", "--duration", "10", "--scenario"])
        .arg(scenario("u-shape.toml"))
        // misses on a loaded machine must not end the run before the instant the test acts at
        // (a test that gives its own --escalate-after gives it in `extra`)
        .args(if extra.contains(&"--escalate-after") { &[][..] } else { &["--escalate-after", "1000000"][..] })
        .args(extra)
        .arg("--out")
        .arg(dir.join("run"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = stderr_of(&mut sup);
    let mut seen = String::new();
    read_until(&mut err, "started run", &mut seen);
    (sup, err)
}

/// A SIGKILLed bridge leaves its iceoryx2 files; the supervisor cleaned the dead node's, and a
/// frozen one's node is reclaimed once it is killed: sweep what remains of this test's prefix.
pub fn contract_clean(id: &str) -> usize {
    let mut n = 0;
    for f in residue(id) {
        if std::fs::remove_file(&f).is_ok() {
            n += 1;
        }
    }
    n
}

/// The truth's speed at rest, as the tests judge it when the host sets an axis IDLE: |u| below
/// this [m/s] (four times the bridge's default `at_rest_mps`, which it applies per wheel to its
/// odometry; the truth includes the slip odometry cannot see).
pub const TRUTH_AT_REST_MPS: f64 = 0.02;
/// And |r| below this [rad/s].
pub const TRUTH_AT_REST_RADPS: f64 = 0.1;

/// (t [s], u [m/s], r [rad/s]) of the truth that drive-sim prints beside an axis's change of
/// state: `… [truth t = 4.123 s, u = +0.0012 m/s, r = -0.0000 rad/s]`.
pub fn truth_of(line: &str) -> (f64, f64, f64) {
    let field = |key: &str| -> f64 {
        let rest = line.split(key).nth(1).unwrap_or_else(|| panic!("no `{key}` in {line}"));
        rest.trim_start().split(' ').next().unwrap().parse().unwrap_or_else(|e| panic!("{e}: {line}"))
    };
    (field("truth t = "), field("u = "), field("r = "))
}

/// Asserts that every axis was set IDLE by the host (never by its watchdog or an Estop) with
/// the truth at rest; returns the latest truth time of those lines [s].
pub fn idle_at_rest(what: &str, sim_log: &str, lines: &[String]) -> f64 {
    assert!(!sim_log.contains("watchdog expired") && !sim_log.contains("Estop"), "{what}: {sim_log}");
    let mut t_last: f64 = 0.0;
    for l in lines {
        let (t, u, r) = truth_of(l);
        assert!(u.abs() < TRUTH_AT_REST_MPS && r.abs() < TRUTH_AT_REST_RADPS, "{what}: moving at IDLE: {l}");
        t_last = t_last.max(t);
    }
    t_last
}

/// drive-sim's `--mark-at` line says the robot is moving (the stop under test has something to
/// brake): |u| at least 0.1 m/s.
pub fn moving_at_mark(line: &str) {
    let u: f64 =
        line.split("u = ").nth(1).and_then(|r| r.split(' ').next()).and_then(|x| x.parse().ok()).unwrap_or(0.0);
    assert!(u.abs() >= 0.1, "the robot is not moving at the mark: {line}");
}
