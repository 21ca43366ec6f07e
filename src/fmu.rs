//! FMU export: the generated controller as an FMI 2.0 Co-Simulation FMU (a source FMU with a
//! binary for the host), for Simulink, OpenModelica, Dymola or any FMI importer.
//!
//! `<model>.fmu` holds `modelDescription.xml`, `sources/` (the generated f64 C and the FMI
//! wrapper `fmu/fmu.c`) and `binaries/<platform>/<model>.so` built from them with the flags of
//! every verification (`-std=c99 -O2 -ffp-contract=off`). Inputs are the reference w .. w^(n)
//! and the measurement (the state x, or the sensor reading y with an estimator), and with the
//! model's reference filter a set-point, which the parameter `use_setpoint` switches the
//! reference to (the generated filter then gives w .. w^(n)); outputs u, the
//! surface s, the estimates and the fault flags (an Integer). One `fmi2DoStep` is one
//! controller sample: the communication step is the sample time (the default experiment's
//! step size), and the outputs after a step are that sample's.

use crate::codegen::{self, Precision, backend::C};
use crate::core::control::Design;
use crate::sil::SilError;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The binaries folder of the host platform, as FMI names it.
pub fn platform() -> &'static str {
    match (std::env::consts::OS, std::env::consts::ARCH) {
        ("linux", "x86_64") => "linux64",
        ("linux", "x86") => "linux32",
        ("macos", _) => "darwin64",
        ("windows", "x86_64") => "win64",
        _ => "linux64",
    }
}

fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> SilError {
    let what = what.into();
    move |source| SilError::Io { what, source }
}

/// The FMU's input names: `w`, `w_d1` .. `w_dn`, then `x0` .. (or `y`, and `y2` with a second
/// sensor), and last `setpoint` with the model's reference filter.
pub fn input_names(design: &Design) -> Vec<String> {
    let n = design.order;
    let mut v: Vec<String> = (0..=n)
        .map(|k| {
            if k == 0 {
                "w".to_owned()
            } else {
                format!("w_d{k}")
            }
        })
        .collect();
    if design.estimator.is_some() || design.gap_plan.is_some() {
        v.push("y".to_owned());
        if design.inputs() == 2 {
            v.push("y2".to_owned());
        }
    } else {
        v.extend((0..n).map(|k| format!("x{k}")));
    }
    if design.reference_filter.is_some() {
        v.push("setpoint".to_owned());
    }
    v
}

/// A GUID from the first bytes of the generated C's SHA-256: the same model, the same GUID.
fn guid(c_source: &str) -> String {
    use sha2::Digest;
    let d = sha2::Sha256::digest(c_source.as_bytes());
    let hex: String = d.iter().take(16).map(|b| format!("{b:02x}")).collect();
    format!(
        "{{{}-{}-{}-{}-{}}}",
        &hex[0..8],
        &hex[8..12],
        &hex[12..16],
        &hex[16..20],
        &hex[20..32]
    )
}

/// XML text with `&`, `<`, `>` and `"` escaped.
fn xml(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The model description of `design`'s FMU.
pub fn model_description(design: &Design, guid: &str) -> String {
    let prefix = &design.model;
    let inputs = input_names(design);
    let mut vars = String::new();
    let mut index = 0usize;
    let mut outputs = Vec::new();
    for (vr, name) in inputs.iter().enumerate() {
        index += 1;
        let what = if name == "setpoint" {
            "the set-point, read when use_setpoint is true: the generated reference filter then gives w .. w^(n)"
        } else if name.starts_with('w') {
            "the reference or its derivative (unread when use_setpoint is true)"
        } else if name == "y" {
            "the sensor reading"
        } else if name == "y2" {
            "the second sensor's reading"
        } else {
            "the measured state"
        };
        vars += &format!(
            "    <ScalarVariable name=\"{name}\" valueReference=\"{vr}\" causality=\"input\" variability=\"continuous\" description=\"{what}\">\n      <Real start=\"0\"/>\n    </ScalarVariable>\n"
        );
    }
    let n_in = inputs.len();
    if design.reference_filter.is_some() {
        index += 1;
        vars += "    <ScalarVariable name=\"use_setpoint\" valueReference=\"0\" causality=\"parameter\" variability=\"fixed\" description=\"true: the generated reference filter turns the setpoint input into w .. w^(n); false: the w inputs are the reference\">\n      <Boolean start=\"false\"/>\n    </ScalarVariable>\n";
    }
    let mut output = |name: &str, vr: usize, ty: &str, description: &str| {
        index += 1;
        outputs.push(index);
        vars += &format!(
            "    <ScalarVariable name=\"{}\" valueReference=\"{vr}\" causality=\"output\" variability=\"discrete\" initial=\"calculated\" description=\"{}\">\n      <{ty}/>\n    </ScalarVariable>\n",
            xml(name),
            xml(description)
        );
    };
    output("u", n_in, "Real", "the control input of the last sample");
    output(
        "s",
        n_in + 1,
        "Real",
        "the sliding surface of the last good sample",
    );
    for (j, e) in design.estimates.iter().enumerate() {
        output(
            &format!("estimate_{}", e.name),
            n_in + 2 + j,
            "Real",
            "an adapted estimate",
        );
    }
    output(
        "faults",
        0,
        "Integer",
        "the fault flags of the last sample (1 non-finite input, 2 non-finite output, 4 saturated, 8 long saturation)",
    );
    let unknowns: String = outputs
        .iter()
        .map(|i| format!("      <Unknown index=\"{i}\"/>\n"))
        .collect();
    format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<fmiModelDescription fmiVersion=\"2.0\" modelName=\"{prefix}\" guid=\"{guid}\" description=\"adaptive sliding-mode tracking controller of {prefix} (gearforge)\" generationTool=\"gearforge {}\" variableNamingConvention=\"flat\" numberOfEventIndicators=\"0\">\n  <CoSimulation modelIdentifier=\"{prefix}\" canHandleVariableCommunicationStepSize=\"false\" canBeInstantiatedOnlyOncePerProcess=\"false\" canNotUseMemoryManagementFunctions=\"true\" canGetAndSetFMUstate=\"false\" canSerializeFMUstate=\"false\">\n    <SourceFiles>\n      <File name=\"{prefix}.c\"/>\n      <File name=\"fmu.c\"/>\n    </SourceFiles>\n  </CoSimulation>\n  <DefaultExperiment startTime=\"0\" stepSize=\"{}\"/>\n  <ModelVariables>\n{vars}  </ModelVariables>\n  <ModelStructure>\n    <Outputs>\n{unknowns}    </Outputs>\n    <InitialUnknowns>\n{unknowns}    </InitialUnknowns>\n  </ModelStructure>\n</fmiModelDescription>\n",
        env!("CARGO_PKG_VERSION"),
        design.sample_time,
    )
}

/// Writes `<dir>/<model>.fmu` for `design` (f64) and returns its path.
pub fn export(
    design: &Design,
    provenance: &codegen::Provenance,
    dir: &Path,
) -> Result<PathBuf, SilError> {
    let prefix = &design.model;
    let files = codegen::generate(design, &C, Precision::F64, provenance)?;
    let c_source = files
        .iter()
        .find(|f| f.name == format!("{prefix}.c"))
        .map(|f| f.contents.clone())
        .unwrap_or_default();
    let guid = guid(&c_source);
    let n_x = design.inputs();
    let wrapper = include_str!("fmu/fmu.c")
        .replace("PREFIX", prefix)
        .replace("REAL", "double")
        .replace("N_W", &(design.order + 1).to_string())
        .replace("N_X", &n_x.to_string())
        .replace("N_EST", &design.estimates.len().to_string())
        .replace(
            "FILTERED",
            if design.reference_filter.is_some() {
                "1"
            } else {
                "0"
            },
        )
        .replace("\"GUID\"", &format!("\"{guid}\""));
    let build = tempfile::tempdir().map_err(io("cannot make a temporary folder"))?;
    codegen::write_files(build.path(), &files)?;
    std::fs::write(build.path().join("fmu.c"), &wrapper).map_err(io("cannot write fmu.c"))?;
    let lib = format!("{prefix}.so");
    let mut args: Vec<String> = crate::sil::BASE_CFLAGS
        .iter()
        .map(|s| s.to_string())
        .collect();
    args.extend(
        [
            "-fPIC",
            "-shared",
            "-fvisibility=hidden",
            "-o",
            &lib,
            &format!("{prefix}.c"),
            "fmu.c",
            "-lm",
        ]
        .map(String::from),
    );
    crate::sil::run_cc(build.path(), &args)?;
    let binary =
        std::fs::read(build.path().join(&lib)).map_err(io("cannot read the FMU binary"))?;
    let mut entries: Vec<(String, Vec<u8>)> = vec![(
        "modelDescription.xml".to_owned(),
        model_description(design, &guid).into_bytes(),
    )];
    for f in &files {
        entries.push((
            format!("sources/{}", f.name),
            f.contents.clone().into_bytes(),
        ));
    }
    entries.push(("sources/fmu.c".to_owned(), wrapper.into_bytes()));
    entries.push((format!("binaries/{}/{lib}", platform()), binary));
    std::fs::create_dir_all(dir).map_err(io(format!("cannot make {}", dir.display())))?;
    let path = dir.join(format!("{prefix}.fmu"));
    // Staged in a fresh temporary, renamed over the FMU once complete.
    let tmp = codegen::staging_file(dir, &path).map_err(io("cannot write the FMU"))?;
    {
        let mut zip = zip::ZipWriter::new(tmp.as_file());
        let options = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated)
            .last_modified_time(zip::DateTime::default());
        for (name, bytes) in &entries {
            zip.start_file(name.as_str(), options)
                .map_err(|e| SilError::Driver(format!("cannot write the FMU: {e}")))?;
            zip.write_all(bytes).map_err(io("cannot write the FMU"))?;
        }
        zip.finish()
            .map_err(|e| SilError::Driver(format!("cannot write the FMU: {e}")))?;
    }
    tmp.persist(&path)
        .map_err(|e| e.error)
        .map_err(io("cannot write the FMU"))?;
    Ok(path)
}
