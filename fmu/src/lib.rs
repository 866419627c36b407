//! FMI 2.0 co-simulation FMUs as the rig's plant or controller, behind a small trait of ours
//! ([`CoSim`]): load an .fmu with the `fmi` crate (pinned), check at load that it can serve the
//! run ([`check`]: co-simulation, a binary for this platform, no execution tool, the scenario's
//! step), map its variables to the contract's signals ([`mapping`]), instantiate, set the
//! parameters, initialise, step, and terminate and free on every path (Drop). Knows no IPC and
//! no contract: plant-proc and controller-proc wrap it as a Drive and as a ControlLaw.

pub mod mapping;

use fmi::fmi2::import::Fmi2Import;
use fmi::fmi2::instance::{CoSimulation, Common, InstanceCS};
use fmi::schema::fmi2 as schema;
use fmi::traits::FmiImport;
use std::path::{Path, PathBuf};

/// Why an FMU is refused or a call failed; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum FmuError {
    #[error("{file}: cannot be read as an FMU: {source}")]
    Load {
        file: PathBuf,
        #[source]
        source: fmi::Error,
    },
    #[error("{file}: {reason}")]
    Refused { file: PathBuf, reason: String },
    #[error("{file}: variable `{variable}`: {reason}")]
    Variable { file: PathBuf, variable: String, reason: String },
    #[error("{file}: the mapping {map}: {reason}")]
    Mapping { file: PathBuf, map: PathBuf, reason: String },
    #[error("{file}: {call} failed: {source}")]
    Call {
        file: PathBuf,
        call: &'static str,
        #[source]
        source: fmi::fmi2::Fmi2Error,
    },
}

/// A variable's causality, as far as the rig cares.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    Input,
    Output,
    Parameter,
    Other,
}

/// One scalar variable of the model description.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    pub name: String,
    pub vr: u32,
    pub causality: Causality,
    /// Only Real variables can carry a signal.
    pub real: bool,
    /// A parameter that may change after initialisation (FMI 2.0 `tunable`).
    pub tunable: bool,
}

/// What the rig reads of a model description.
#[derive(Debug, Clone, PartialEq)]
pub struct Description {
    pub fmi_version: String,
    pub model_name: String,
    /// None: Model Exchange only.
    pub cs_model_identifier: Option<String>,
    pub needs_execution_tool: bool,
    pub can_handle_variable_step: bool,
    pub default_step_s: Option<f64>,
    pub variables: Vec<Variable>,
}

impl Description {
    fn from_schema(md: &schema::Fmi2ModelDescription) -> Description {
        let cs = md.co_simulation.as_ref();
        let variables = md
            .model_variables
            .variables
            .iter()
            .map(|v| Variable {
                name: v.name.clone(),
                vr: v.value_reference,
                causality: match v.causality {
                    schema::Causality::Input => Causality::Input,
                    schema::Causality::Output => Causality::Output,
                    schema::Causality::Parameter => Causality::Parameter,
                    _ => Causality::Other,
                },
                real: matches!(v.elem, schema::ScalarVariableElement::Real(_)),
                tunable: v.variability == Some(schema::Variability::Tunable),
            })
            .collect();
        Description {
            fmi_version: md.fmi_version.clone(),
            model_name: md.model_name.clone(),
            cs_model_identifier: cs.map(|c| c.model_identifier.clone()),
            needs_execution_tool: cs.and_then(|c| c.needs_execution_tool).unwrap_or(false),
            can_handle_variable_step: cs.and_then(|c| c.can_handle_variable_communication_step_size).unwrap_or(false),
            default_step_s: md.default_experiment.as_ref().and_then(|d| d.step_size),
            variables,
        }
    }

    pub fn variable(&self, name: &str) -> Option<&Variable> {
        self.variables.iter().find(|v| v.name == name)
    }
}

/// Whether an FMU described by `d` can run at the step `h_s`; the reason it cannot. An FMU that
/// needs its execution tool is refused unless the user says the tool is there (`tool_provided`:
/// the mapping's `execution_tool = "provided"`, e.g. a pythonfmu FMU with libpython preloaded).
pub fn check(d: &Description, h_s: f64, binary_present: bool, tool_provided: bool) -> Result<(), String> {
    if !d.fmi_version.starts_with("2.") {
        return Err(format!("FMI {}: this importer takes FMI 2.0 co-simulation FMUs", d.fmi_version));
    }
    let Some(id) = &d.cs_model_identifier else {
        return Err("Model Exchange only: the rig runs co-simulation FMUs (the FMU brings its own solver)".into());
    };
    if d.needs_execution_tool && !tool_provided {
        return Err(format!(
            "{id} needs its execution tool (needsExecutionTool=\"true\"): it cannot run alone (if the tool is there, say so in the mapping: execution_tool = \"provided\")"
        ));
    }
    if !binary_present {
        return Err(format!("no binary for this platform: binaries/linux64/{id}.so is missing"));
    }
    if !d.can_handle_variable_step {
        if let Some(s) = d.default_step_s {
            // the only step such an FMU promises is its own
            if (s - h_s).abs() > 1e-12 * h_s.max(s) {
                return Err(format!(
                    "its step is fixed at {s} s (canHandleVariableCommunicationStepSize=\"false\"), the scenario's is {h_s} s"
                ));
            }
        }
    }
    Ok(())
}

/// The calls a step of the rig makes on an FMU. No allocation in them.
pub trait CoSim {
    fn set_real(&mut self, vr: &[u32], v: &[f64]) -> Result<(), fmi::fmi2::Fmi2Error>;
    fn get_real(&mut self, vr: &[u32], v: &mut [f64]) -> Result<(), fmi::fmi2::Fmi2Error>;
    fn do_step(&mut self, t_s: f64, h_s: f64) -> Result<(), fmi::fmi2::Fmi2Error>;
}

/// A loaded, instantiated FMU. Dropping it terminates the instance (if it was initialised), frees
/// it, and removes the extracted folder.
pub struct Fmu {
    pub file: PathBuf,
    pub description: Description,
    // field order: the instance is freed before the import (its library and folder) goes
    instance: InstanceCS,
    initialised: bool,
    _import: Fmi2Import,
}

impl Fmu {
    /// Loads `file`, checks it can run at `h_s` and instantiates it (not initialised yet).
    pub fn open(file: &Path, h_s: f64, tool_provided: bool) -> Result<Fmu, FmuError> {
        let err = |reason: String| FmuError::Refused { file: file.to_path_buf(), reason };
        let import: Fmi2Import = fmi::import::from_path(file).map_err(|source| {
            // an FMI 3.0 FMU fails FMI 2.0's parse: say which version it is when it can be told
            match fmi::import::peek_descr_path(file) {
                Ok(m) if !m.fmi_version.starts_with("2.") => FmuError::Refused {
                    file: file.to_path_buf(),
                    reason: format!("FMI {}: this importer takes FMI 2.0 co-simulation FMUs", m.fmi_version),
                },
                _ => FmuError::Load { file: file.to_path_buf(), source },
            }
        })?;
        let description = Description::from_schema(import.model_description());
        let id = description.cs_model_identifier.clone().unwrap_or_default();
        let binary = import.archive_path().join("binaries/linux64").join(format!("{id}.so"));
        check(&description, h_s, binary.exists(), tool_provided).map_err(err)?;
        let name = file.file_stem().map_or("fmu".into(), |s| s.to_string_lossy().to_string());
        let instance = import
            .instantiate_cs(&name, false, false)
            .map_err(|source| FmuError::Load { file: file.to_path_buf(), source })?;
        Ok(Fmu { file: file.to_path_buf(), description, instance, initialised: false, _import: import })
    }

    fn call(&self, call: &'static str, r: Result<fmi::fmi2::Fmi2Res, fmi::fmi2::Fmi2Error>) -> Result<(), FmuError> {
        r.map(|_| ()).map_err(|source| FmuError::Call { file: self.file.clone(), call, source })
    }

    /// Sets the parameters (value references and values), then initialises from `t0_s`.
    pub fn initialise(&mut self, params: &[(u32, f64)], t0_s: f64) -> Result<(), FmuError> {
        let r = self.instance.setup_experiment(None, t0_s, None);
        self.call("fmi2SetupExperiment", r)?;
        let r = self.instance.enter_initialization_mode();
        self.call("fmi2EnterInitializationMode", r)?;
        for (vr, v) in params {
            let r = self.instance.set_real(&[*vr], &[*v]);
            self.call("fmi2SetReal (a parameter)", r)?;
        }
        let r = self.instance.exit_initialization_mode();
        self.call("fmi2ExitInitializationMode", r)?;
        self.initialised = true;
        Ok(())
    }
}

impl CoSim for Fmu {
    #[inline]
    fn set_real(&mut self, vr: &[u32], v: &[f64]) -> Result<(), fmi::fmi2::Fmi2Error> {
        self.instance.set_real(vr, v).map(|_| ())
    }
    #[inline]
    fn get_real(&mut self, vr: &[u32], v: &mut [f64]) -> Result<(), fmi::fmi2::Fmi2Error> {
        self.instance.get_real(vr, v).map(|_| ())
    }
    #[inline]
    fn do_step(&mut self, t_s: f64, h_s: f64) -> Result<(), fmi::fmi2::Fmi2Error> {
        self.instance.do_step(t_s, h_s, true).map(|_| ())
    }
}

impl Drop for Fmu {
    fn drop(&mut self) {
        if self.initialised {
            let _ = self.instance.terminate();
        }
        // the instance's own Drop frees it (fmi2FreeInstance), then the import's removes the folder
    }
}

#[cfg(test)]
mod tests;
