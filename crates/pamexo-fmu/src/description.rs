//! The FMI 2.0 model description (`modelDescription.xml`) and the FMU archive.
//!
//! The archive holds `modelDescription.xml`, `binaries/linux64/pamexo_fmu.so` (this crate's
//! cdylib) and `resources/scenario.toml` (the scenario's text, which the binary compiles at
//! instantiation). The GUID is a hash of the scenario text and the crate's version, so the
//! binary refuses a description written for another scenario.

use crate::vars::{variables, Kind, Variable};
use pamexo_scenario::Scenario;
use std::fmt::Write as _;
use std::io::Write as _;

/// The model identifier: the binary's name inside the FMU.
pub const MODEL_IDENTIFIER: &str = "pamexo_fmu";

/// The GUID of the FMU of a scenario text.
pub fn guid(scenario_text: &str) -> String {
    // FNV-1a, 128 bits from two 64-bit lanes with different offsets
    let lane = |offset: u64| {
        let mut h = offset;
        for b in env!("CARGO_PKG_VERSION")
            .bytes()
            .chain(scenario_text.bytes())
        {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        h
    };
    let (a, b) = (lane(0xcbf2_9ce4_8422_2325), lane(0x8422_2325_cbf2_9ce4));
    format!(
        "{{{:08x}-{:04x}-{:04x}-{:04x}-{:012x}}}",
        a >> 32,
        (a >> 16) & 0xffff,
        a & 0xffff,
        b >> 48,
        b & 0xffff_ffff_ffff
    )
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn variable_xml(v: &Variable, x: &mut String) {
    let (causality, variability, initial, ty) = match v.kind {
        Kind::Output(_) => ("output", "continuous", None, "Real"),
        Kind::Input(_) => ("input", "discrete", None, "Integer"),
        Kind::Real(_) => ("parameter", "fixed", Some("exact"), "Real"),
        Kind::Integer(_) => ("parameter", "fixed", Some("exact"), "Integer"),
    };
    let _ = write!(
        x,
        "    <ScalarVariable name=\"{}\" valueReference=\"{}\" description=\"{}\" causality=\"{causality}\" variability=\"{variability}\"",
        escape(&v.name),
        v.vr,
        escape(&v.description)
    );
    if let Some(i) = initial {
        let _ = write!(x, " initial=\"{i}\"");
    }
    x.push_str(">\n      <");
    x.push_str(ty);
    if let Some(u) = v.unit {
        let _ = write!(x, " unit=\"{}\"", escape(u));
    }
    // an Integer's bounds are integers (xs:int), the nearest inside the range
    let bound = |v: f64, up: bool| match ty {
        "Integer" if up => format!("{}", v.floor().min(f64::from(i32::MAX)) as i64),
        "Integer" => format!("{}", v.ceil().max(f64::from(i32::MIN)) as i64),
        _ => format!("{v:e}"),
    };
    if let Some(lo) = v.range.0 {
        let _ = write!(x, " min=\"{}\"", bound(lo, false));
    }
    if let Some(hi) = v.range.1 {
        let _ = write!(x, " max=\"{}\"", bound(hi, true));
    }
    if let Some(s) = &v.start {
        let _ = write!(x, " start=\"{}\"", escape(s));
    }
    x.push_str("/>\n    </ScalarVariable>\n");
}

/// The model description of `scenario`, whose text is `scenario_text`.
pub fn model_description(scenario: &Scenario, scenario_text: &str) -> Result<String, String> {
    let vars = variables(scenario)?;
    let mut x = String::new();
    x.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let _ = writeln!(
        x,
        "<fmiModelDescription fmiVersion=\"2.0\" modelName=\"{}\" guid=\"{}\" description=\"{}\" generationTool=\"pamexo {}\" variableNamingConvention=\"structured\" numberOfEventIndicators=\"0\">",
        escape(&scenario.name),
        guid(scenario_text),
        escape(&format!("{} (pamexo scenario; inputs: valve states, outputs: angles, rates, torques, pressures, forces)", scenario.description)),
        env!("CARGO_PKG_VERSION")
    );
    let _ = writeln!(
        x,
        "  <CoSimulation modelIdentifier=\"{MODEL_IDENTIFIER}\" canHandleVariableCommunicationStepSize=\"true\" canInterpolateInputs=\"false\" maxOutputDerivativeOrder=\"0\" canRunAsynchronuously=\"false\" canBeInstantiatedOnlyOncePerProcess=\"false\" canNotUseMemoryManagementFunctions=\"true\" canGetAndSetFMUstate=\"true\" canSerializeFMUstate=\"false\" providesDirectionalDerivative=\"false\"/>"
    );
    x.push_str("  <UnitDefinitions>\n");
    let mut written: Vec<&str> = Vec::new();
    for (_, u, exps, factor) in crate::vars::UNITS {
        if written.contains(&u) {
            continue;
        }
        written.push(u);
        let factor = if factor == 1.0 {
            String::new()
        } else {
            format!(" factor=\"{factor:e}\"")
        };
        let exps = if exps.is_empty() {
            String::new()
        } else {
            format!(" {exps}")
        };
        let _ = writeln!(
            x,
            "    <Unit name=\"{}\"><BaseUnit{exps}{factor}/></Unit>",
            escape(u)
        );
    }
    x.push_str("  </UnitDefinitions>\n");
    x.push_str("  <DefaultExperiment startTime=\"0\"");
    let _ = write!(x, " stopTime=\"{}\"", scenario.simulation.end_time);
    let _ = write!(x, " tolerance=\"{:e}\"", scenario.solver.rtol);
    let _ = writeln!(x, " stepSize=\"{}\"/>", scenario.simulation.output_interval);
    x.push_str("  <ModelVariables>\n");
    for v in &vars {
        variable_xml(v, &mut x);
    }
    x.push_str("  </ModelVariables>\n  <ModelStructure>\n    <Outputs>\n");
    let outputs: Vec<usize> = vars
        .iter()
        .enumerate()
        .filter(|(_, v)| matches!(v.kind, Kind::Output(_)))
        .map(|(i, _)| i + 1)
        .collect();
    for i in &outputs {
        let _ = writeln!(x, "      <Unknown index=\"{i}\"/>");
    }
    x.push_str("    </Outputs>\n    <InitialUnknowns>\n");
    for i in &outputs {
        let _ = writeln!(x, "      <Unknown index=\"{i}\"/>");
    }
    x.push_str("    </InitialUnknowns>\n  </ModelStructure>\n</fmiModelDescription>\n");
    Ok(x)
}

/// Writes the FMU of `scenario` (text `scenario_text`) to `out`, with the compiled binary
/// `binary` (this crate's cdylib for linux64).
pub fn write_fmu(
    scenario: &Scenario,
    scenario_text: &str,
    binary: &[u8],
    out: &mut (impl std::io::Write + std::io::Seek),
) -> Result<(), String> {
    let xml = model_description(scenario, scenario_text)?;
    let mut zip = zip::ZipWriter::new(out);
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    let binary_name = format!("binaries/linux64/{MODEL_IDENTIFIER}.so");
    let files: [(&str, &[u8]); 3] = [
        ("modelDescription.xml", xml.as_bytes()),
        (&binary_name, binary),
        ("resources/scenario.toml", scenario_text.as_bytes()),
    ];
    for (name, bytes) in files {
        zip.start_file(name, opts)
            .map_err(|e| format!("cannot add {name} to the FMU: {e}"))?;
        zip.write_all(bytes)
            .map_err(|e| format!("cannot write {name} into the FMU: {e}"))?;
    }
    zip.finish()
        .map_err(|e| format!("cannot finish the FMU archive: {e}"))?;
    Ok(())
}
