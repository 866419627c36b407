//! Two machines on one box, for the tests of the link: the plant side and the controller side
//! each in a network namespace of its own (and, for what runs there, a mount namespace with a
//! private /dev/shm and /tmp), joined only by a veth pair, with the pair's own credentials.
//! Each pair makes its namespaces, addresses and certificates and removes them, whatever
//! happens.

use crate::bounded::Bounded;
use crate::{bin_dir, repo, run_id, scenario};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};

static NEXT: AtomicU32 = AtomicU32::new(0);

/// Two namespaces joined by a veth pair, 10.2XX.N.1 (plant side) and .2 (controller side).
pub struct Pair {
    pub a: String,
    pub b: String,
    veth_a: String,
    pub addr_a: String,
    /// The credentials of `wmr-gateway certs` for this pair (the plant side's address in its
    /// certificate), in the repository's target folder (both namespaces see it).
    pub certs: PathBuf,
    /// The scenario both sides read (the controller's period must be the plant's: its endpoint
    /// refuses states whose t_s is not k·h): u-shape.toml, or [`Pair::with_period_us`]'s copy.
    pub scenario: String,
    children: Vec<Child>,
}

fn ip(args: &[&str]) {
    let o = Command::new("ip").args(args).output_bounded().expect("ip (iproute2)");
    assert!(o.status.success(), "ip {}: {}", args.join(" "), String::from_utf8_lossy(&o.stderr));
}

impl Default for Pair {
    fn default() -> Self {
        Pair::new()
    }
}

impl Pair {
    pub fn new() -> Pair {
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let tag = format!("{}{}", std::process::id() % 100_000, n);
        let (a, b) = (format!("wmra{tag}"), format!("wmrb{tag}"));
        let (va, vb) = (format!("va{tag}"), format!("vb{tag}"));
        // a subnet of its own per pair (pid and counter), inside 10.200.0.0/14
        let net = format!("10.{}.{}", 200 + (std::process::id() % 4), (std::process::id() / 4 % 64) * 4 + n % 4);
        let (addr_a, addr_b) = (format!("{net}.1"), format!("{net}.2"));
        ip(&["netns", "add", &a]);
        let certs = out_dir(&format!("certs{tag}")).join("certs");
        let p = Pair {
            a: a.clone(),
            b: b.clone(),
            veth_a: va.clone(),
            addr_a: addr_a.clone(),
            certs,
            scenario: scenario("u-shape.toml"),
            children: Vec::new(),
        };
        ip(&["netns", "add", &b]);
        ip(&["link", "add", &va, "type", "veth", "peer", "name", &vb]);
        ip(&["link", "set", &va, "netns", &a]);
        ip(&["link", "set", &vb, "netns", &b]);
        for (ns, dev, addr) in [(&a, &va, &addr_a), (&b, &vb, &addr_b)] {
            ip(&["-n", ns, "addr", "add", &format!("{addr}/30"), "dev", dev]);
            ip(&["-n", ns, "link", "set", dev, "up"]);
            ip(&["-n", ns, "link", "set", "lo", "up"]);
        }
        let made = Command::new(bin_dir().join("wmr-gateway"))
            .args(["certs", "--days", "1", "--plant-host", &addr_a, "--out"])
            .arg(&p.certs)
            .output_bounded()
            .expect("wmr-gateway certs");
        assert!(made.status.success(), "wmr-gateway certs: {}", String::from_utf8_lossy(&made.stderr));
        p
    }

    /// `sh -c script` in namespace `ns` with private /dev/shm and /tmp. The repository (with the
    /// scenarios, and the binaries unless CI's build cache holds them) may itself live under
    /// /tmp (a CI clone), so it is held at /mnt of the private mount namespace while /tmp is
    /// replaced, and bound back at its own path.
    pub fn on(&self, ns: &str, script: &str) -> Command {
        let r = repo();
        // the binaries are seen there if they are in the repository or outside the /tmp the
        // namespace replaces (a build cache under /var/cache)
        let bins = bin_dir();
        assert!(
            bins.starts_with(&r) || !bins.starts_with("/tmp"),
            "the binaries must be inside the repository or outside /tmp: {}",
            bins.display()
        );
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

    /// Both sides run the U-shape scenario at period `h_us` (a copy beside the certificates).
    pub fn with_period_us(mut self, h_us: u64) -> Pair {
        let text = std::fs::read_to_string(scenario("u-shape.toml")).expect("u-shape.toml");
        let want = format!("step_s = {}", h_us as f64 * 1e-6);
        let copy = text.replacen("step_s = 0.001", &want, 1);
        assert!(copy.contains(&want), "u-shape.toml has no `step_s = 0.001`");
        let path = self.certs.with_file_name(format!("u-shape-{h_us}us.toml"));
        std::fs::write(&path, copy).expect("scenario copy");
        self.scenario = path.display().to_string();
        self
    }

    /// A child of the test's own in one of the namespaces, reaped with the pair.
    pub fn adopt(&mut self, c: Child) {
        self.children.push(c);
    }

    /// The plant side's endpoint: mutual TLS (QUIC) on its veth address.
    pub fn endpoint(&self) -> String {
        format!("quic/{}:7447", self.addr_a)
    }

    /// The controller side: its gateway connecting to ours (mutual TLS, the controller side's
    /// certificate; `gw_args` added), and controller-proc.
    pub fn start_controller_side(&mut self, id: &str, out: &Path, gw_args: &[&str]) {
        let cp = bin_dir().join("controller-proc");
        let controller = format!("{} --run-id {id} --scenario {} --controller fpp-nftsmc", cp.display(), self.scenario);
        self.start_controller_side_with(id, out, gw_args, &controller);
    }

    /// The controller side with a controller of the far host's own: `controller` is its
    /// command line (run in the far namespace after its gateway).
    pub fn start_controller_side_with(&mut self, id: &str, out: &Path, gw_args: &[&str], controller: &str) {
        let script = format!(
            "({gw} --run-id {id} --side controller --connect {ep} --certs {certs} {extra} > {out}/gateway-b.out 2> {out}/gateway-b.err &) && exec {controller}",
            gw = bin_dir().join("wmr-gateway").display(),
            ep = self.endpoint(),
            certs = self.certs.display(),
            extra = gw_args.join(" "),
            out = out.display(),
        );
        let c = self.on(&self.b, &script).stdout(Stdio::null()).stderr(Stdio::inherit()).spawn().unwrap();
        self.children.push(c);
    }

    /// The plant side's `supervisor run --remote-controller ... --link-certs ... --json ARGS`.
    pub fn supervisor(&self, id: &str, out: &Path, args: &[&str]) -> Command {
        let script = format!(
            "exec {sup} run --run-id {id} --remote-controller {ep} --link-certs {certs} --scenario {scn} --no-plots --json --out {out} {args}",
            sup = bin_dir().join("supervisor").display(),
            ep = self.endpoint(),
            certs = self.certs.display(),
            scn = self.scenario,
            out = out.join("run").display(),
            args = args.join(" "),
        );
        self.on(&self.a, &script)
    }

    /// The far side's gateway summary (`{"summary": …}` on its stdout), once every process of
    /// the far namespace has ended (the gateway ends after the run's FINAL); None if they are
    /// still there after `within_s` or it printed none.
    pub fn far_summary(&self, out: &Path, within_s: u64) -> Option<serde_json::Value> {
        let until = std::time::Instant::now() + std::time::Duration::from_secs(within_s);
        loop {
            let o = Command::new("ip").args(["netns", "pids", &self.b]).output_bounded().ok()?;
            if o.stdout.iter().all(u8::is_ascii_whitespace) {
                break;
            }
            if std::time::Instant::now() > until {
                return None;
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        let text = std::fs::read_to_string(out.join("gateway-b.out")).ok()?;
        text.lines()
            .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
            .find_map(|v| v.get("summary").cloned())
    }

    pub fn link(&self, up: bool) {
        ip(&["-n", &self.a, "link", "set", &self.veth_a, if up { "up" } else { "down" }]);
    }
}

impl Drop for Pair {
    fn drop(&mut self) {
        // every process still in either namespace (a gateway whose run never reached it, a
        // controller still waiting after a cut link), not only our direct children: a process
        // outlives a deleted namespace
        for ns in [&self.a, &self.b] {
            if let Ok(o) = Command::new("ip").args(["netns", "pids", ns]).output_bounded() {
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
        if let Some(d) = self.certs.parent() {
            let _ = std::fs::remove_dir_all(d);
        }
    }
}

/// Not under /tmp: each side's /tmp is its own.
pub fn out_dir(tag: &str) -> PathBuf {
    let d = repo().join("target").join("two-machines").join(run_id(tag));
    std::fs::create_dir_all(&d).unwrap();
    d
}
