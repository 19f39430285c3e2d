//! `modelDescription.xml` for FMI 3.0 and FMI 2.0 co-simulation, from the variable table of
//! [`crate::model::variables`] (the same table the binary serves).

use std::fmt::Write as _;

use crate::model::{Causality, MODEL_IDENTIFIER, Value, VarType, Variability, Variable};

/// What the description says about the FMU besides its variables.
#[derive(Debug, Clone, PartialEq)]
pub struct Header<'a> {
    /// `modelName`.
    pub model_name: &'a str,
    /// `description`.
    pub description: &'a str,
    /// Instantiation token (FMI 3) / GUID (FMI 2).
    pub token: &'a str,
    /// The controller's period (s).
    pub dt: f64,
    /// The scenario's horizon (s), for `DefaultExperiment`.
    pub stop_time: f64,
}

/// Escapes text for an XML attribute.
pub fn escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&apos;"),
            c if (c as u32) < 0x20 && c != '\t' => o.push(' '),
            c => o.push(c),
        }
    }
    o
}

/// An `xs:double` that reads back as the same `f64` (shortest round trip; `INF`, `-INF`, `NaN`).
pub fn double(v: f64) -> String {
    if v.is_nan() {
        "NaN".into()
    } else if v.is_infinite() && v > 0.0 {
        "INF".into()
    } else if v.is_infinite() {
        "-INF".into()
    } else {
        format!("{v:?}")
    }
}

fn start_text(v: Value) -> String {
    match v {
        Value::Float64(f) => double(f),
        Value::Int32(i) => i.to_string(),
        Value::Boolean(b) => b.to_string(),
    }
}

fn causality(c: Causality) -> &'static str {
    match c {
        Causality::Independent => "independent",
        Causality::Input => "input",
        Causality::Output => "output",
        Causality::Parameter => "parameter",
    }
}

fn variability(v: Variability) -> &'static str {
    match v {
        Variability::Fixed => "fixed",
        Variability::Tunable => "tunable",
        Variability::Discrete => "discrete",
        Variability::Continuous => "continuous",
    }
}

const LOG_CATEGORIES: [(&str, &str); 3] = [
    ("logStatusError", "errors: refused calls and steps"),
    (
        "logStatusWarning",
        "warnings: inputs the controller refuses",
    ),
    ("logEvents", "instantiation and initialization"),
];

/// The FMI 3.0 co-simulation model description.
pub fn fmi3(h: &Header<'_>, vars: &[Variable]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        s,
        r#"<fmiModelDescription fmiVersion="3.0" modelName="{}" description="{}" instantiationToken="{}" generationTool="pwlctl {}" variableNamingConvention="flat">"#,
        escape(h.model_name),
        escape(h.description),
        escape(h.token),
        env!("CARGO_PKG_VERSION")
    );
    let _ = writeln!(
        s,
        r#"  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" canHandleVariableCommunicationStepSize="true" fixedInternalStepSize="{}" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="false" canSerializeFMUState="false" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" hasEventMode="false" providesIntermediateUpdate="false" canReturnEarlyAfterIntermediateUpdate="false"/>"#,
        double(h.dt)
    );
    s.push_str("  <LogCategories>\n");
    for (n, d) in LOG_CATEGORIES {
        let _ = writeln!(s, r#"    <Category name="{n}" description="{d}"/>"#);
    }
    s.push_str("  </LogCategories>\n");
    let _ = writeln!(
        s,
        r#"  <DefaultExperiment startTime="0.0" stopTime="{}" stepSize="{}"/>"#,
        double(h.stop_time),
        double(h.dt)
    );
    s.push_str("  <ModelVariables>\n");
    for v in vars {
        let tag = match v.ty {
            VarType::Float64 => "Float64",
            VarType::Int32 => "Int32",
            VarType::Boolean => "Boolean",
        };
        let _ = write!(
            s,
            r#"    <{tag} name="{}" valueReference="{}" description="{}" causality="{}" variability="{}""#,
            escape(&v.name),
            v.vr,
            escape(&v.description),
            causality(v.causality),
            variability(v.variability)
        );
        if let Some(st) = v.start {
            let _ = write!(s, r#" start="{}""#, start_text(st));
        }
        s.push_str("/>\n");
    }
    s.push_str("  </ModelVariables>\n  <ModelStructure>\n");
    let inputs: Vec<String> = vars
        .iter()
        .filter(|v| v.causality == Causality::Input)
        .map(|v| v.vr.to_string())
        .collect();
    let deps = inputs.join(" ");
    for tag in ["Output", "InitialUnknown"] {
        for v in vars.iter().filter(|v| v.causality == Causality::Output) {
            let _ = writeln!(
                s,
                r#"    <{tag} valueReference="{}" dependencies="{deps}"/>"#,
                v.vr
            );
        }
    }
    s.push_str("  </ModelStructure>\n</fmiModelDescription>\n");
    s
}

/// The FMI 2.0 co-simulation model description (`time` is implicit in FMI 2 and not listed).
pub fn fmi2(h: &Header<'_>, vars: &[Variable]) -> String {
    let vars: Vec<&Variable> = vars
        .iter()
        .filter(|v| v.causality != Causality::Independent)
        .collect();
    let mut s = String::new();
    let _ = writeln!(s, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        s,
        r#"<fmiModelDescription fmiVersion="2.0" modelName="{}" description="{}" guid="{}" generationTool="pwlctl {}" variableNamingConvention="flat" numberOfEventIndicators="0">"#,
        escape(h.model_name),
        escape(h.description),
        escape(h.token),
        env!("CARGO_PKG_VERSION")
    );
    let _ = writeln!(
        s,
        r#"  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="false" canSerializeFMUstate="false" providesDirectionalDerivative="false"/>"#
    );
    s.push_str("  <LogCategories>\n");
    for (n, d) in LOG_CATEGORIES {
        let _ = writeln!(s, r#"    <Category name="{n}" description="{d}"/>"#);
    }
    s.push_str("  </LogCategories>\n");
    let _ = writeln!(
        s,
        r#"  <DefaultExperiment startTime="0.0" stopTime="{}" stepSize="{}"/>"#,
        double(h.stop_time),
        double(h.dt)
    );
    s.push_str("  <ModelVariables>\n");
    for (i, v) in vars.iter().enumerate() {
        let _ = write!(
            s,
            "    <!-- index {} -->\n    <ScalarVariable name=\"{}\" valueReference=\"{}\" description=\"{}\" causality=\"{}\" variability=\"{}\"",
            i + 1,
            escape(&v.name),
            v.vr,
            escape(&v.description),
            causality(v.causality),
            variability(v.variability)
        );
        if v.causality == Causality::Parameter {
            s.push_str(r#" initial="exact""#);
        }
        let tag = match v.ty {
            VarType::Float64 => "Real",
            VarType::Int32 => "Integer",
            VarType::Boolean => "Boolean",
        };
        match v.start {
            Some(st) => {
                let _ = writeln!(s, ">\n      <{tag} start=\"{}\"/>", start_text(st));
            }
            None => {
                let _ = writeln!(s, ">\n      <{tag}/>");
            }
        }
        s.push_str("    </ScalarVariable>\n");
    }
    s.push_str("  </ModelVariables>\n  <ModelStructure>\n");
    let inputs: Vec<String> = vars
        .iter()
        .enumerate()
        .filter(|(_, v)| v.causality == Causality::Input)
        .map(|(i, _)| (i + 1).to_string())
        .collect();
    let deps = inputs.join(" ");
    for tag in ["Outputs", "InitialUnknowns"] {
        let _ = writeln!(s, "    <{tag}>");
        for (i, _) in vars
            .iter()
            .enumerate()
            .filter(|(_, v)| v.causality == Causality::Output)
        {
            let _ = writeln!(
                s,
                r#"      <Unknown index="{}" dependencies="{deps}"/>"#,
                i + 1
            );
        }
        let _ = writeln!(s, "    </{tag}>");
    }
    s.push_str("  </ModelStructure>\n</fmiModelDescription>\n");
    s
}
