//! Two machines on one box: the plant side (supervisor, plant-proc, wmr-gateway) and the
//! controller side (wmr-gateway, controller-proc) each in a network namespace of its own and a
//! mount namespace of its own with private /dev/shm and /tmp, so nothing but a veth pair joins
//! them. Each test makes its namespaces and addresses and removes them, whatever happens.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use wmr_hil_tests::*;

static NEXT: AtomicU32 = AtomicU32::new(0);

/// Two namespaces joined by a veth pair, 10.2XX.N.1 (plant side) and .2 (controller side).
struct Pair {
    a: String,
    b: String,
    veth_a: String,
    addr_a: String,
    children: Vec<Child>,
}

fn ip(args: &[&str]) {
    let o = Command::new("ip").args(args).output().expect("ip (iproute2)");
    assert!(o.status.success(), "ip {}: {}", args.join(" "), String::from_utf8_lossy(&o.stderr));
}

impl Pair {
    fn new() -> Pair {
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let tag = format!("{}{}", std::process::id() % 100_000, n);
        let (a, b) = (format!("wmra{tag}"), format!("wmrb{tag}"));
        let (va, vb) = (format!("va{tag}"), format!("vb{tag}"));
        // a subnet of its own per pair (pid and counter), inside 10.200.0.0/14
        let net = format!("10.{}.{}", 200 + (std::process::id() % 4), (std::process::id() / 4 % 64) * 4 + n % 4);
        let (addr_a, addr_b) = (format!("{net}.1"), format!("{net}.2"));
        ip(&["netns", "add", &a]);
        let p = Pair { a: a.clone(), b: b.clone(), veth_a: va.clone(), addr_a: addr_a.clone(), children: Vec::new() };
        ip(&["netns", "add", &b]);
        ip(&["link", "add", &va, "type", "veth", "peer", "name", &vb]);
        ip(&["link", "set", &va, "netns", &a]);
        ip(&["link", "set", &vb, "netns", &b]);
        for (ns, dev, addr) in [(&a, &va, &addr_a), (&b, &vb, &addr_b)] {
            ip(&["-n", ns, "addr", "add", &format!("{addr}/30"), "dev", dev]);
            ip(&["-n", ns, "link", "set", dev, "up"]);
            ip(&["-n", ns, "link", "set", "lo", "up"]);
        }
        p
    }

    /// `sh -c script` in namespace `ns` with private /dev/shm and /tmp. The repository (with the
    /// binaries and scenarios) may itself live under /tmp (a CI clone), so it is held at /mnt of
    /// the private mount namespace while /tmp is replaced, and bound back at its own path.
    fn on(&self, ns: &str, script: &str) -> Command {
        let r = repo();
        assert!(bin_dir().starts_with(&r), "the binaries must be inside the repository: {}", bin_dir().display());
        let r = r.display();
        let mut c = Command::new("ip");
        c.args(["netns", "exec", ns, "unshare", "-m", "--propagation", "private", "sh", "-c"])
            .arg(format!(
                "mkdir -p /mnt && mount --bind '{r}' /mnt && mount -t tmpfs tmpfs /dev/shm && mount -t tmpfs tmpfs /tmp \
                 && mkdir -p '{r}' && mount --bind /mnt '{r}' && cd '{r}' && {script}"
            ))
            .current_dir("/");
        c
    }

    fn endpoint(&self) -> String {
        format!("tcp/{}:7447", self.addr_a)
    }

    /// The controller side: its gateway connecting to ours, and controller-proc.
    fn start_controller_side(&mut self, id: &str, out: &std::path::Path) {
        let bin = bin_dir();
        let script = format!(
            "({gw} --run-id {id} --side controller --connect {ep} 2> {out}/gateway-b.err &) && exec {cp} --run-id {id} --scenario {scn} --controller fpp-nftsmc",
            gw = bin.join("wmr-gateway").display(),
            cp = bin.join("controller-proc").display(),
            ep = self.endpoint(),
            scn = scenario("u-shape.toml"),
            out = out.display(),
        );
        let c = self.on(&self.b, &script).stdout(Stdio::null()).stderr(Stdio::inherit()).spawn().unwrap();
        self.children.push(c);
    }

    /// The plant side's `supervisor run --remote-controller ... --json ARGS`.
    fn supervisor(&self, id: &str, out: &std::path::Path, args: &[&str]) -> Command {
        let script = format!(
            "exec {sup} run --run-id {id} --remote-controller {ep} --scenario {scn} --no-plots --json --out {out} {args}",
            sup = bin_dir().join("supervisor").display(),
            ep = self.endpoint(),
            scn = scenario("u-shape.toml"),
            out = out.join("run").display(),
            args = args.join(" "),
        );
        self.on(&self.a, &script)
    }

    fn link(&self, up: bool) {
        ip(&["-n", &self.a, "link", "set", &self.veth_a, if up { "up" } else { "down" }]);
    }
}

impl Drop for Pair {
    fn drop(&mut self) {
        // every process still in either namespace (a gateway whose run never reached it, a
        // controller still waiting after a cut link), not only our direct children: a process
        // outlives a deleted namespace
        for ns in [&self.a, &self.b] {
            if let Ok(o) = Command::new("ip").args(["netns", "pids", ns]).output() {
                for pid in String::from_utf8_lossy(&o.stdout).split_whitespace().filter_map(|p| p.parse::<i32>().ok()) {
                    // SAFETY: kill(2) on a process of this test's own namespace
                    unsafe { libc::kill(pid, libc::SIGKILL) };
                }
            }
        }
        for c in &mut self.children {
            let _ = c.kill();
            let _ = c.wait();
        }
        // removing a namespace removes its end of the veth pair, and so the pair
        for ns in [&self.a, &self.b] {
            let _ = Command::new("ip").args(["netns", "del", ns]).status();
        }
    }
}

/// Not under /tmp: each side's /tmp is its own.
fn out_dir(tag: &str) -> PathBuf {
    let d = repo().join("target").join("two-machines").join(run_id(tag));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn report(out: &std::process::Output) -> serde_json::Value {
    json_of(out)
}

/// Lockstep across the pair gives simulate's trace_sha256; the report names the remote
/// controller and how its timing is measured.
#[test]
fn lockstep_across_the_pair_equals_simulate() {
    let mut p = Pair::new();
    let (id, out) = (run_id("tml"), out_dir("tml"));
    p.start_controller_side(&id, &out);
    let o = p.supervisor(&id, &out, &["--lockstep", "--duration", "2"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rep = report(&o);
    let sim = simulate(&scenario("u-shape.toml"), "fpp-nftsmc", &["--duration", "2"]);
    assert_eq!(rep["trace_sha256"], sim["trace_sha256"]);
    assert_eq!(rep["remote_controller"]["endpoint"], p.endpoint());
    assert!(rep["remote_controller"]["clocks"].as_str().unwrap().contains("plant's clock"));
    assert_eq!(rep["contract_violations"].as_array().unwrap().len(), 0);
    let _ = std::fs::remove_dir_all(out);
}

/// Real time across the pair with a deadline sized for the link: the run completes with its
/// report, and the share of ticks whose torque came after D is reported. Sized for a debug
/// build (the suite's): Zenoh unoptimised takes about 1 ms a round trip here, so h = 5 ms and
/// D = 4 ms; a release build holds 1 kHz (docs/two-machines.md has its figures).
#[test]
fn a_real_time_run_across_the_pair_completes_with_its_report() {
    let mut p = Pair::new();
    let (id, out) = (run_id("tmr"), out_dir("tmr"));
    p.start_controller_side(&id, &out);
    let o = p
        .supervisor(
            &id,
            &out,
            &["--duration", "3", "--step-us", "5000", "--deadline-us", "4000", "--miss-policy", "warn"],
        )
        .output()
        .unwrap();
    let rep = report(&o);
    assert!(o.status.success(), "{}\n{:#}", String::from_utf8_lossy(&o.stderr), rep["timing"]);
    assert_eq!(rep["outcome"], "passed");
    assert_eq!(rep["timing"]["cycles"], 600);
    let share = rep["remote_controller"]["late_share"].as_f64().unwrap();
    let misses = rep["timing"]["deadline_misses"]["total"].as_f64().unwrap();
    assert_eq!(share, misses / 600.0);
    assert!(rep["timing"]["loop_latency_us"]["count"].as_u64().unwrap() > 0);
    let _ = std::fs::remove_dir_all(out);
}

/// Cutting the link mid-run: the plant safe-stops through its own watchdog, the supervisor names
/// the lost link, and bringing the link back does not resume the run.
#[test]
fn cutting_the_link_safe_stops_the_plant_and_the_report_names_the_link() {
    let mut p = Pair::new();
    let (id, out) = (run_id("tmc"), out_dir("tmc"));
    p.start_controller_side(&id, &out);
    let mut sup = p
        .supervisor(&id, &out, &["--duration", "20", "--miss-policy", "warn"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = BufReader::new(sup.stderr.take().unwrap());
    let mut line = String::new();
    let mut seen = Vec::new();
    // the run goes: cut the link; the loss is declared: bring it back
    let mut cut = false;
    while err.read_line(&mut line).unwrap() > 0 {
        seen.push(line.clone());
        if !cut && line.contains("started run") {
            p.link(false);
            cut = true;
        }
        if line.contains("controller lost") {
            p.link(true);
        }
        line.clear();
    }
    let o = sup.wait_with_output().unwrap();
    assert!(cut, "{seen:?}");
    assert_eq!(o.status.code(), Some(4), "{seen:?}");
    let rep = report(&o);
    assert_eq!(rep["outcome"], "peer_lost");
    let how = rep["loss"]["how"].as_str().unwrap();
    assert!(how.contains("link to the remote controller"), "{how}");
    // the plant had stopped the robot on its own before the supervisor declared the loss, and
    // stayed stopped: no tick after it was driven again
    assert!(rep["timing"]["deadline_misses"]["safe_stop_ticks"].as_u64().unwrap() > 0);
    assert!(rep["timing"]["cycles"].as_u64().unwrap() < 20_000);
    let _ = std::fs::remove_dir_all(out);
}
