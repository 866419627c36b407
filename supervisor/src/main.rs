//! `supervisor`: the rig's front end. `simulate` and `sweep` run the control core in-process;
//! `run` starts and watches the three-process rig.
//!
//! Exit codes (documented in README.md): 0 success, 1 a comparison or check found differences
//! (replay, conform, export, inject), 2 bad configuration or usage, 3 run failed by deadline
//! policy, 4 a peer was lost, 5 internal error, 6 a peer broke the contract, 7 the plant's drive
//! failed, 8 passed with its recording incomplete, 9 a test case could not run (`test`,
//! `check`; 1 there: a criterion failed), 130 interrupted.

use clap::{Parser, Subcommand};
use std::process::ExitCode;
use supervisor::{cli, exit};

#[derive(Parser)]
#[command(
    name = "supervisor",
    version,
    about = "wmr-hil supervisor: simulate, sweep, and run the three-process HIL rig"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run one or all controllers in-process on a scenario (deterministic, no IPC, no clock).
    Simulate(cli::simulate::Args),
    /// Monte-Carlo over initial poses: the distribution of settling times per controller.
    Sweep(cli::sweep::Args),
    /// Combine the JSON shards of `sweep --shard I/N` into the table a single sweep gives.
    SweepMerge(cli::sweep::MergeArgs),
    /// Run the three-process rig (plant-proc, controller-proc) over iceoryx2 and write a report.
    Run(Box<cli::run::Args>),
    /// Feed a run's recorded states through a controller and compare its torques tick by tick.
    Replay(cli::replay::Args),
    /// Write a run's trace.csv and timing.csv from its run.mcap (a long run's folder has none).
    Export(cli::export::Args),
    /// Inject a physical disturbance into a running rig ("at=now kind=force px=20 for=0.5s").
    Inject(cli::inject::Args),
    /// Check a running plant (or drive bridge) against every rule of the contract.
    Conform(cli::conform::Args),
    /// Summarise a finished run folder and render its plots again.
    Report(cli::report::Args),
    /// Run a suite's cases in their modes and judge each on its recording (JUnit with --junit).
    Test(cli::test::Args),
    /// Combine the suite folders of `test --shard I/N` into the verdict one unsharded run gives.
    TestMerge(cli::test::MergeArgs),
    /// Judge one case of a suite on a run folder that exists already.
    Check(cli::check::Args),
    /// List the run index (runs, or a case's verdicts); `runs trend CASE CRITERION` for one
    /// criterion across builds, regressions flagged.
    Runs(cli::runs::Args),
    /// The paper's plant or a controller as an FMI 2.0 co-simulation FMU (`fmu export`).
    #[command(subcommand)]
    Fmu(cli::fmu::Sub),
    /// Measure the rig against this machine's floor (a bare periodic loop, and cyclictest).
    Bench(cli::bench::Args),
    /// (internal) the bare periodic loop of `bench`.
    #[command(hide = true)]
    Floor(cli::bench::floor::FloorArgs),
    /// (internal) one side of the ping-pong of `bench`.
    #[command(hide = true)]
    Pingpong(cli::bench::pingpong::PingPongArgs),
    /// (internal) burn one CPU for `bench --load`.
    #[command(hide = true)]
    Burn(cli::bench::floor::BurnArgs),
}

/// `WMR_LOG` as tracing's target filter: a default level and `target=level` directives
/// (`info`, `warn,iceoryx2=debug`). tracing-subscriber's `EnvFilter` would read span and field
/// directives too, at the price of the `regex` crates in the build of every first run; unset,
/// warnings only, and a value that is no such filter says so and logs warnings.
fn log_filter() -> tracing_subscriber::filter::Targets {
    let warn = tracing_subscriber::filter::Targets::new().with_default(tracing::Level::WARN);
    match std::env::var("WMR_LOG") {
        Err(_) => warn,
        Ok(v) => v.parse().unwrap_or_else(|e| {
            eprintln!("supervisor: warning: WMR_LOG={v:?} is not a filter of `level` and `target=level` ({e}): logging warnings");
            warn
        }),
    }
}

fn main() -> ExitCode {
    use tracing_subscriber::layer::SubscriberExt;
    use tracing_subscriber::util::SubscriberInitExt;
    tracing_subscriber::registry()
        .with(tracing_subscriber::fmt::layer().with_writer(std::io::stderr))
        .with(log_filter())
        .init();
    let cli = Cli::parse();
    let r = match cli.cmd {
        Cmd::Simulate(a) => cli::simulate::run(a),
        Cmd::Sweep(a) => cli::sweep::run(a),
        Cmd::SweepMerge(a) => cli::sweep::merge(a),
        Cmd::Run(a) => cli::run::run(*a),
        Cmd::Report(a) => cli::report::run(a),
        Cmd::Test(a) => cli::test::run(a),
        Cmd::TestMerge(a) => cli::test::merge(a),
        Cmd::Check(a) => cli::check::run(a),
        Cmd::Runs(a) => cli::runs::run(a),
        Cmd::Fmu(s) => cli::fmu::run(s),
        Cmd::Conform(a) => cli::conform::run(a),
        Cmd::Replay(a) => cli::replay::run(a),
        Cmd::Export(a) => cli::export::run(a),
        Cmd::Inject(a) => cli::inject::run(a),
        Cmd::Bench(a) => cli::bench::run(a),
        Cmd::Floor(a) => cli::bench::floor::floor(a),
        Cmd::Burn(a) => cli::bench::floor::burn(a),
        Cmd::Pingpong(a) => cli::bench::pingpong::run(a),
    };
    exit::report(r)
}
