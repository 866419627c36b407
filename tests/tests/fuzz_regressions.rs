//! The fuzz targets' inputs replayed on stable Rust: every file under `fuzz/regressions/<target>/`
//! (an input that once made a target crash or hang, kept after the fix) and `fuzz/seeds/<target>/`
//! (the seed corpus `scripts/fuzz.sh` starts from) goes through the same function the fuzzer
//! calls (`fuzz/targets.rs`). A panic fails the test, naming the file.

#[path = "../../fuzz/targets.rs"]
mod targets;

#[test]
fn every_kept_fuzz_input_passes_its_target() {
    let root = wmr_hil_tests::repo().join("fuzz");
    let mut replayed = 0;
    for (name, target) in targets::TARGETS {
        for kind in ["regressions", "seeds"] {
            let dir = root.join(kind).join(name);
            let Ok(entries) = std::fs::read_dir(&dir) else { continue };
            for e in entries.flatten() {
                let bytes = std::fs::read(e.path()).unwrap();
                let p = e.path();
                let r = std::panic::catch_unwind(|| target(&bytes));
                assert!(r.is_ok(), "{name}: {} panics", p.display());
                replayed += 1;
            }
        }
    }
    assert!(replayed >= targets::TARGETS.len(), "only {replayed} inputs: fuzz/seeds/ is missing");
}
