#!/usr/bin/env python3
"""Runs the workspace's test binaries as `cargo test --workspace` does, with odrive.rs beside the
rest instead of after it (scripts/test.sh calls it).

Why: `cargo test` runs one test binary after another. odrive.rs, whose tests run one at a time
by design (tests/src/odrive.rs, `one_at_a_time`: each is a 1 kHz chain of four to five
processes at SCHED_FIFO) and wait on the real time, not on the CPU, was a quarter of the suite
(250 s of 1 027). So two lanes: one runs the binaries of BESIDE, the other every other binary
one after another, in cargo's order, as cargo does. Each binary is run exactly as cargo runs it
(in its package's folder, with cargo's environment, under libtest with its own threads and any
arguments given after `--`), so what a test sees does not change but for odrive.rs's load beside
it. (All binaries two at a time was tried: 665 s against 1 027, but two binaries of the rest at
once — the browser's pages beside the two-machines link — overloaded the machine into a failed
run.) Each binary's output is printed whole when it ends, so no two interleave; a binary that
outlives WMR_TEST_TIMEOUT_S (default 1800) is killed and failed. Ctrl-C kills every running
binary's process group and exits 130.

cargo-nextest does this and more, but it runs each test in a process of its own (the in-process
one_at_a_time lock would no longer hold) and is a build of its own on every fresh machine.

Exit: 0 when every binary passed, 101 (cargo test's code) when one failed or timed out, 2 when
the build failed, 130 when interrupted.
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time

# the binaries that run in the lane beside the rest
BESIDE = ["odrive"]
T0 = time.monotonic()


def say(text):
    print(f"test-lanes: [{time.monotonic() - T0:.0f} s] {text}", flush=True)


def test_binaries(cargo):
    """Builds every test target of the workspace (`cargo test --no-run`) and returns them as
    (name, source, executable, package folder, package name, version), in cargo's order."""
    cmd = [cargo, "test", "--workspace", "--no-run", "--message-format=json-render-diagnostics"]
    out = subprocess.run(cmd, stdout=subprocess.PIPE, text=True)
    if out.returncode != 0:
        sys.exit(2)
    found = []
    for line in out.stdout.splitlines():
        msg = json.loads(line)
        if msg.get("reason") != "compiler-artifact" or not msg.get("profile", {}).get("test"):
            continue
        exe = msg.get("executable")
        if not exe:
            continue
        # package_id: "path+file:///…/tests#wmr-hil-tests@0.1.0", or "…/fmu#0.1.0" when the
        # package is named as its folder
        url, _, fragment = msg["package_id"].rpartition("#")
        pkg, _, version = fragment.rpartition("@")
        pkg = pkg or os.path.basename(url)
        folder = os.path.dirname(msg["manifest_path"])
        found.append((msg["target"]["name"], msg["target"]["src_path"], exe, folder, pkg, version))
    return found


def environment(exe, folder, pkg, version, cargo):
    """What cargo sets for a test binary it runs (the rest is inherited)."""
    env = dict(os.environ)
    env.update(CARGO=cargo, CARGO_MANIFEST_DIR=folder, CARGO_PKG_NAME=pkg, CARGO_PKG_VERSION=version)
    deps = os.path.dirname(exe)
    env["LD_LIBRARY_PATH"] = os.pathsep.join(
        p for p in [deps, os.path.dirname(deps), os.environ.get("LD_LIBRARY_PATH", "")] if p
    )
    return env


class Lanes:
    """The running binaries and what became of each."""

    def __init__(self, queues, args, cargo, timeout_s):
        self.queues = [list(q) for q in queues]
        self.args, self.cargo, self.timeout_s = args, cargo, timeout_s
        self.lock = threading.Lock()
        self.running = {}
        self.results = []
        self.interrupted = False

    def take(self, lane):
        with self.lock:
            queue = self.queues[lane]
            return queue.pop(0) if queue and not self.interrupted else None

    def lane(self, lane):
        while (job := self.take(lane)) is not None:
            self.run_one(*job)

    def run_one(self, name, src, exe, folder, pkg, version):
        started = time.monotonic()
        with tempfile.TemporaryFile(mode="w+") as log:
            p = subprocess.Popen(
                [exe, *self.args],
                cwd=folder,
                env=environment(exe, folder, pkg, version, self.cargo),
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
            with self.lock:
                self.running[p.pid] = p
            try:
                code = p.wait(timeout=self.timeout_s)
                why = "ok" if code == 0 else f"FAILED (exit {code})"
            except subprocess.TimeoutExpired:
                kill_group(p)
                code, why = -1, f"FAILED (timed out after {self.timeout_s} s)"
            with self.lock:
                self.running.pop(p.pid, None)
            took_s = time.monotonic() - started
            log.seek(0)
            text = log.read()
        with self.lock:
            print(f"     Running {os.path.relpath(src)} ({exe})\n{text}", end="", flush=True)
            say(f"{pkg} {name}: {why} in {took_s:.0f} s")
            self.results.append((name, pkg, code, took_s, text))

    def kill_all(self):
        with self.lock:
            self.interrupted = True
            for p in self.running.values():
                kill_group(p)


def kill_group(p):
    try:
        os.killpg(p.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    p.wait()


def interrupt(*_):
    raise KeyboardInterrupt


def counts(text):
    """passed, failed over a binary's `test result:` lines."""
    passed = failed = 0
    for line in text.splitlines():
        if line.startswith("test result:"):
            words = line.replace(";", "").split()
            passed += int(words[words.index("passed") - 1])
            failed += int(words[words.index("failed") - 1])
    return passed, failed


def main():
    args = sys.argv[1:]
    if args[:1] == ["--"]:
        args = args[1:]
    cargo = os.environ.get("CARGO") or shutil.which("cargo") or "cargo"
    timeout_s = int(os.environ.get("WMR_TEST_TIMEOUT_S", "1800"))
    found = test_binaries(cargo)
    beside = [b for b in found if b[0] in BESIDE]
    rest = [b for b in found if b[0] not in BESIDE]
    say(f"{len(found)} test binaries: {len(beside)} beside the other {len(rest)}")
    lanes = Lanes([beside, rest], args, cargo, timeout_s)
    # SIGTERM (a CI runner's stop) ends the run as Ctrl-C does: no binary is left running
    signal.signal(signal.SIGTERM, interrupt)
    threads = [threading.Thread(target=lanes.lane, args=(i,), daemon=True) for i in range(2)]
    for t in threads:
        t.start()
    try:
        for t in threads:
            while t.is_alive():
                t.join(0.5)
    except KeyboardInterrupt:
        lanes.kill_all()
        say("interrupted: every running test binary killed")
        sys.exit(130)
    passed = sum(counts(r[4])[0] for r in lanes.results)
    failed_tests = sum(counts(r[4])[1] for r in lanes.results)
    bad = [f"{r[1]} {r[0]}" for r in lanes.results if r[2] != 0]
    say(f"{len(lanes.results)} binaries, {passed} tests passed, {failed_tests} failed")
    for r in sorted(lanes.results, key=lambda r: -r[3])[:8]:
        say(f"  {r[3]:6.0f} s  {r[1]} {r[0]}")
    if bad:
        say("FAILED: " + ", ".join(bad))
        sys.exit(101)


if __name__ == "__main__":
    main()
