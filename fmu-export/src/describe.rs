//! `modelDescription.xml` (FMI 2.0, co-simulation) of the plant or a controller, from the
//! variable tables of [`crate::vars`] and the scenario the FMU carries.

use crate::model::What;
use crate::vars::{Causality, Var};
use std::fmt::Write as _;

/// What the description says beside the variables.
pub struct Describe<'a> {
    pub what: &'a What,
    pub guid: &'a str,
    pub scenario_name: &'a str,
    pub step_s: f64,
    pub stop_s: f64,
    /// The plant's initial pose (its parameters' start values).
    pub pose0: [f64; 3],
    pub tool: &'a str,
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// The model identifier (the binary's name under binaries/linux64/).
pub fn model_identifier(w: &What) -> String {
    match w {
        What::Plant => "wmr_plant".into(),
        What::Controller(k) => format!("wmr_{}", k.name().replace('-', "_")),
    }
}

fn variable(s: &mut String, v: &Var, pose0: [f64; 3]) {
    let (causality, variability, initial, start) = match v.causality {
        Causality::Output => ("output", "continuous", " initial=\"calculated\"", None),
        Causality::Input => ("input", "continuous", "", Some(0.0)),
        Causality::Parameter => ("parameter", "fixed", " initial=\"exact\"", Some(pose0[(v.vr - 30) as usize])),
    };
    let _ = write!(
        s,
        "    <ScalarVariable name=\"{}\" valueReference=\"{}\" description=\"{}\" causality=\"{causality}\" variability=\"{variability}\"{initial}>\n      <Real",
        v.name,
        v.vr,
        esc(v.description)
    );
    if !v.unit.is_empty() {
        let _ = write!(s, " unit=\"{}\"", esc(v.unit));
    }
    if let Some(x) = start {
        // Rust's shortest round-trip form: the FMU's start value is the scenario's, bit for bit
        let _ = write!(s, " start=\"{x:?}\"");
    }
    s.push_str("/>\n    </ScalarVariable>\n");
}

/// The whole document.
pub fn model_description(d: &Describe) -> String {
    let table = crate::model::table(d.what);
    let id = model_identifier(d.what);
    let (name, about) = match d.what {
        What::Plant => (
            "wmr-plant".to_string(),
            "the four-wheel mobile robot of Nguyen & Kim (2025) with slip, skid and external forces".to_string(),
        ),
        What::Controller(k) => {
            (format!("wmr-{}", k.name()), format!("the {} controller of Nguyen & Kim (2025)", k.name()))
        }
    };
    let mut s = String::new();
    let _ = write!(
        s,
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<fmiModelDescription fmiVersion=\"2.0\" modelName=\"{name}\" guid=\"{}\" \
         description=\"{}, scenario {}\" generationTool=\"{}\" variableNamingConvention=\"flat\" numberOfEventIndicators=\"0\">\n",
        esc(d.guid),
        esc(&about),
        esc(d.scenario_name),
        esc(d.tool)
    );
    let _ = writeln!(
        s,
        "  <CoSimulation modelIdentifier=\"{id}\" needsExecutionTool=\"false\" canHandleVariableCommunicationStepSize=\"true\" \
         canInterpolateInputs=\"false\" maxOutputDerivativeOrder=\"0\" canRunAsynchronuously=\"false\" \
         canBeInstantiatedOnlyOncePerProcess=\"false\" canNotUseMemoryManagementFunctions=\"true\" \
         canGetAndSetFMUstate=\"false\" canSerializeFMUstate=\"false\" providesDirectionalDerivative=\"false\"/>"
    );
    let mut units: Vec<&str> = table.iter().map(|v| v.unit).filter(|u| !u.is_empty()).collect();
    units.sort_unstable();
    units.dedup();
    s.push_str("  <UnitDefinitions>\n");
    for u in units {
        let _ = writeln!(s, "    <Unit name=\"{}\"/>", esc(u));
    }
    s.push_str("  </UnitDefinitions>\n");
    let _ =
        writeln!(s, "  <DefaultExperiment startTime=\"0.0\" stopTime=\"{:?}\" stepSize=\"{:?}\"/>", d.stop_s, d.step_s);
    s.push_str("  <ModelVariables>\n");
    for v in table {
        variable(&mut s, v, d.pose0);
    }
    s.push_str("  </ModelVariables>\n  <ModelStructure>\n    <Outputs>\n");
    // indices are 1-based positions in ModelVariables; a controller's outputs depend on every
    // input (feedthrough), the plant's on none (they come from its state)
    let inputs: Vec<String> = table
        .iter()
        .enumerate()
        .filter(|(_, v)| v.causality == Causality::Input)
        .map(|(i, _)| (i + 1).to_string())
        .collect();
    let deps = match d.what {
        What::Plant => String::new(),
        What::Controller(_) => inputs.join(" "),
    };
    let outputs: Vec<usize> =
        table.iter().enumerate().filter(|(_, v)| v.causality == Causality::Output).map(|(i, _)| i + 1).collect();
    for i in &outputs {
        let _ = writeln!(s, "      <Unknown index=\"{i}\" dependencies=\"{deps}\"/>");
    }
    s.push_str("    </Outputs>\n    <InitialUnknowns>\n");
    for i in &outputs {
        let _ = writeln!(s, "      <Unknown index=\"{i}\"/>");
    }
    s.push_str("    </InitialUnknowns>\n  </ModelStructure>\n</fmiModelDescription>\n");
    s
}
