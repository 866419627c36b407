//! On a real Slurm: a one-node cluster started for the test (scripts/slurm/local-cluster.sh:
//! munged, slurmctld, slurmd in a temporary folder), a sweep and a SIL suite submitted as array
//! jobs with their dependent merges (scripts/slurm/submit.sh), and the merged results compared
//! with the unsharded ones: the sweep's JSON byte for byte, the suite's table line for line.
//! The nodes run the cluster build (scripts/cluster-build.sh), the unsharded runs the test build.
//! Every daemon is stopped and its folder removed on every path (the guard's Drop).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};
use wmr_hil_tests::Bounded;
use wmr_hil_tests::*;

struct Cluster {
    dir: PathBuf,
    conf: String,
}

impl Cluster {
    /// None (with the reason printed) where the daemons cannot run.
    fn start(dir: &Path) -> Option<Cluster> {
        let out =
            Command::new(repo().join("scripts/slurm/local-cluster.sh")).arg("start").arg(dir).output_bounded().unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        if out.status.code() == Some(3) {
            eprintln!("SKIPPED: {}", String::from_utf8_lossy(&out.stderr).trim());
            return None;
        }
        let conf = text.trim().strip_prefix("export SLURM_CONF=").map(str::to_string);
        // from here the guard owns whatever was started, even on a failed start
        let c = Cluster { dir: dir.to_path_buf(), conf: conf.clone().unwrap_or_default() };
        assert!(
            out.status.success() && conf.is_some(),
            "the cluster did not start: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        Some(c)
    }
    fn cmd(&self, prog: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut c = Command::new(prog);
        c.env("SLURM_CONF", &self.conf);
        c
    }
    /// Waits (bounded) until the queue is empty.
    fn drain(&self, bound: Duration) {
        let until = Instant::now() + bound;
        loop {
            let q = self.cmd("squeue").args(["-h", "-o", "%i %T"]).output_bounded().unwrap();
            let q = String::from_utf8_lossy(&q.stdout).to_string();
            if q.trim().is_empty() {
                return;
            }
            assert!(Instant::now() < until, "jobs still queued after {bound:?}: {q}");
            // polling the queue (a condition), not timing anything
            std::thread::sleep(Duration::from_millis(200));
        }
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new(repo().join("scripts/slurm/local-cluster.sh")).arg("stop").arg(&self.dir).status();
    }
}

fn supervisor_out(args: &[&str]) -> Vec<u8> {
    let o = supervisor().args(args).output_bounded().unwrap();
    assert!(o.status.code().is_some_and(|c| c <= 1), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
    o.stdout
}

#[test]
fn a_sweep_and_a_sil_suite_as_array_jobs_merge_to_the_unsharded_results() {
    let dir = temp_dir("slurm");
    let Some(cluster) = Cluster::start(&dir.join("cluster")) else { return };
    let out = dir.join("shared");
    let submit_with = |args: &[&str], sil_only: bool| {
        let mut c = cluster.cmd(repo().join("scripts/slurm/submit.sh"));
        // the nodes run the cluster build (glibc 2.28, scripts/cluster-build.sh); the
        // unsharded results it is compared with come from the test build
        c.env("WMR_BIN", cluster_bin_dir()).args(args);
        if sil_only {
            c.env("WMR_SUITE_SIL_ONLY", "1");
        }
        c.output_bounded().unwrap()
    };
    let submit = |args: &[&str]| {
        let o = submit_with(args, false);
        assert!(o.status.success(), "submit {args:?}: {}", String::from_utf8_lossy(&o.stderr));
    };
    let u = scenario("u-shape.toml");
    let sweep_args = ["--scenario", u.as_str(), "--samples", "40", "--duration", "3"];
    let mut sweep = vec!["sweep", "4", out.to_str().unwrap(), "--"];
    sweep.extend(sweep_args);
    submit(&sweep);
    let suite = repo().join("suites/paper.toml").display().to_string();
    // paper.toml has lockstep cases a cluster cannot run: refused by name, unless said so
    let refused = submit_with(&["suite", "3", out.to_str().unwrap(), &suite], false);
    let err = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(2), "{err}");
    assert!(err.contains("fpp-nftsmc settles from (1.1, 1.1) (lockstep)"), "{err}");
    let o = submit_with(&["suite", "3", out.to_str().unwrap(), &suite], true);
    assert!(o.status.success(), "submit suite: {}", String::from_utf8_lossy(&o.stderr));
    cluster.drain(Duration::from_secs(600));

    // the sweep: byte for byte what one unsharded sweep prints
    let mut whole = vec!["sweep"];
    whole.extend(sweep_args);
    whole.push("--json");
    let merged = std::fs::read(out.join("sweep.json")).expect("the sweep's merge job wrote sweep.json");
    assert_eq!(
        String::from_utf8_lossy(&merged),
        String::from_utf8_lossy(&supervisor_out(&whole)),
        "merged sweep ≠ unsharded"
    );

    // the suite: the table line for line (the last line names the folder), exit 0, JUnit read
    let merged = std::fs::read_to_string(out.join("suite.txt")).expect("the suite's merge job wrote suite.txt");
    let one = dir.join("one");
    let whole =
        String::from_utf8(supervisor_out(&["test", &suite, "--mode", "sil", "--out", one.to_str().unwrap()])).unwrap();
    let table = |t: &str| t.lines().filter(|l| !l.starts_with("suite paper:")).map(str::to_string).collect::<Vec<_>>();
    assert_eq!(table(&merged), table(&whole), "merged suite table ≠ unsharded");
    assert_eq!(std::fs::read_to_string(out.join("suite.exit")).unwrap().trim(), "0");
    let xml = std::fs::read_to_string(out.join("suite.xml")).unwrap();
    assert_eq!(xml.matches("<testcase ").count(), table(&whole).len() - 1, "one testcase a criterion");
    drop(cluster);
    assert!(!dir.join("cluster").exists(), "the cluster's folder is removed");
    let left = Command::new("pgrep").args(["-f", dir.join("cluster").to_str().unwrap()]).output_bounded().unwrap();
    assert!(left.stdout.is_empty(), "daemons left: {}", String::from_utf8_lossy(&left.stdout));
    let _ = std::fs::remove_dir_all(dir);
}

/// A merge given a shard twice, or without one, refuses and names it (exit 2).
#[test]
fn a_missing_or_doubled_suite_shard_is_refused_by_name() {
    let dir = temp_dir("slm");
    let suite = repo().join("suites/paper.toml").display().to_string();
    for i in 0..2 {
        let d = dir.join(format!("s{i}"));
        supervisor_out(&[
            "test",
            &suite,
            "--mode",
            "sil",
            "--case",
            "fpp-nftsmc settles*",
            "--shard",
            &format!("{i}/2"),
            "--out",
            d.to_str().unwrap(),
        ]);
    }
    let s0 = dir.join("s0").display().to_string();
    let s1 = dir.join("s1").display().to_string();
    let o = supervisor().args(["test-merge", &s0]).output_bounded().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("shard 1/2 is missing"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let o = supervisor().args(["test-merge", &s0, &s0, &s1]).output_bounded().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("shard 0/2 is given 2 times"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let o = supervisor().args(["test-merge", &s1, &s0]).output_bounded().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let _ = std::fs::remove_dir_all(dir);
}
