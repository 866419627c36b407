//! `supervisor fmu export`: the paper's plant or one of its controllers as an FMI 2.0
//! co-simulation FMU: modelDescription.xml (fmu-export's), the cdylib built beside this
//! executable as binaries/linux64/<model identifier>.so, and the scenario it runs in its
//! resources (docs/fmu.md).

use crate::exit::{self, Outcome, WithCode};
use anyhow::{anyhow, bail, Context, Result};
use common::control::ControllerKind;
use fmu_export::model::What;
use sha2::Digest;
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(clap::Subcommand)]
pub enum Sub {
    /// Package the plant or a controller as an FMI 2.0 co-simulation FMU.
    Export(ExportArgs),
}

#[derive(clap::Args)]
pub struct ExportArgs {
    /// plant, or controller (with --controller).
    #[arg(long)]
    pub what: String,
    /// The controller of a controller FMU (fpp-nftsmc, smc, nftsmc, ft-nftsmc).
    #[arg(long, default_value = "fpp-nftsmc")]
    pub controller: String,
    /// The scenario the FMU carries: the robot, its disturbances, the trajectory, the gains, h.
    #[arg(long)]
    pub scenario: PathBuf,
    /// The initial pose X,Y,θ (the plant's parameters' start values; default: the scenario's).
    #[arg(long, value_parser = crate::scenario::parse_pose, allow_hyphen_values = true)]
    pub initial: Option<[f64; 3]>,
    /// The .fmu to write (it must not exist).
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(s: Sub) -> Outcome {
    match s {
        Sub::Export(a) => export(a),
    }
}

/// The cdylib beside this executable (target/<profile>/libfmu_export.so).
fn binary() -> Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the supervisor executable")?;
    let dir = exe.parent().ok_or_else(|| anyhow!("the supervisor executable has no folder"))?;
    let so = dir.join("libfmu_export.so");
    if !so.exists() {
        bail!("{} is missing: build it beside the supervisor (cargo build -p fmu-export, --release for a release supervisor)", so.display());
    }
    Ok(so)
}

fn export(a: ExportArgs) -> Outcome {
    let what = match a.what.as_str() {
        "plant" => What::Plant,
        "controller" => {
            let k: ControllerKind = a
                .controller
                .parse()
                .map_err(|e: String| anyhow!("--controller {}: {e}", a.controller))
                .code(exit::CONFIG)?;
            What::Controller(k)
        }
        other => return Err(anyhow!("--what {other}: expected plant or controller")).code(exit::CONFIG),
    };
    let mut scn = common::scenario::Scenario::load(&a.scenario).code(exit::CONFIG)?;
    if let Some(p) = a.initial {
        scn.check_initial_pose(&a.scenario.display().to_string(), p).code(exit::CONFIG)?;
        scn.initial.pose = p;
    }
    if a.out.exists() {
        return Err(anyhow!("{}: exists already (give another --out)", a.out.display())).code(exit::CONFIG);
    }
    let so = binary().code(exit::CONFIG)?;
    let bytes = package(&what, &scn, &so, &a.out)
        .with_context(|| format!("writing {}", a.out.display()))
        .code(exit::INTERNAL)?;
    println!(
        "{}: FMI 2.0 co-simulation, model {} ({} kB), scenario {}, step {} s",
        a.out.display(),
        fmu_export::describe::model_identifier(&what),
        bytes / 1024,
        scn.name,
        scn.sim.step_s
    );
    Ok(exit::OK)
}

/// Writes the .fmu; its size in bytes.
fn package(what: &What, scn: &common::scenario::Scenario, so: &Path, out: &Path) -> Result<u64> {
    let scenario_toml = scn.to_toml().map_err(|e| anyhow!("the scenario as TOML: {e}"))?;
    let wmr_toml = match what {
        // the brake brings the robot to rest within the rig's limits, as plant-proc's safe-stop does
        What::Plant => format!(
            "what = \"plant\"\nbrake_decel_mps2 = {:?}\nbrake_alpha_radps2 = {:?}\n",
            contract::timing::BRAKE_DECEL_MPS2,
            contract::timing::BRAKE_ALPHA_RADPS2
        ),
        What::Controller(k) => format!("what = \"controller\"\ncontroller = \"{}\"\n", k.name()),
    };
    // the same scenario and model give the same GUID (a master may cache by it)
    let digest = sha2::Sha256::digest(format!("{wmr_toml}\n{scenario_toml}").as_bytes());
    let hex: String = digest.iter().map(|b| format!("{b:02x}")).collect();
    let guid = format!("{{{}-{}-{}-{}-{}}}", &hex[0..8], &hex[8..12], &hex[12..16], &hex[16..20], &hex[20..32]);
    let describe = fmu_export::describe::Describe {
        what,
        guid: &guid,
        scenario_name: &scn.name,
        step_s: scn.sim.step_s,
        stop_s: scn.sim.duration_s,
        pose0: scn.initial.pose,
        tool: concat!("wmr-hil ", env!("CARGO_PKG_VERSION")),
    };
    let xml = fmu_export::describe::model_description(&describe);
    let id = fmu_export::describe::model_identifier(what);
    let lib = std::fs::read(so).with_context(|| format!("reading {}", so.display()))?;
    let file = std::fs::File::create_new(out)?;
    let mut z = zip::ZipWriter::new(file);
    let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
    let exec = opts.unix_permissions(0o755);
    z.start_file("modelDescription.xml", opts)?;
    z.write_all(xml.as_bytes())?;
    z.start_file(format!("binaries/linux64/{id}.so"), exec)?;
    z.write_all(&lib)?;
    z.start_file("resources/wmr.toml", opts)?;
    z.write_all(wmr_toml.as_bytes())?;
    z.start_file("resources/scenario.toml", opts)?;
    z.write_all(scenario_toml.as_bytes())?;
    z.finish()?;
    Ok(std::fs::metadata(out)?.len())
}
