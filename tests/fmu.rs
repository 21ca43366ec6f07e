//! FMU export (`gearforge generate MODEL --lang fmu`): every shipped model's FMU passes FMPy's
//! validation, and co-simulated in FMPy with the inputs of a gearforge closed-loop run (the
//! reference and the measurements it recorded), it gives that run's u sample by sample.
//! `.ci/run` installs FMPy (pip); without it these tests fail.

mod common;

use std::fmt::Write as _;
use std::process::Command;

/// The FMPy side: validate, then simulate with the inputs of `in.csv` (time first) at the
/// sample time, and write u, s and the faults after each step to `out.csv`.
const SCRIPT: &str = r#"
import sys, numpy as np
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu
fmu, inputs, outputs, ts = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4])
start = {"use_setpoint": True} if sys.argv[5:] == ["use_setpoint"] else {}
problems = validate_fmu(fmu)
if problems:
    print("\n".join(problems)); sys.exit(3)
data = np.genfromtxt(inputs, delimiter=",", names=True)
n = len(data) - 1
r = simulate_fmu(fmu, start_time=0.0, stop_time=n * ts, step_size=ts, output_interval=ts,
                 input=data, output=["u", "s", "faults"], start_values=start)
with open(outputs, "w") as f:
    for row in r[1:]:
        f.write("%r,%r,%d\n" % (float(row["u"]), float(row["s"]), int(row["faults"])))
"#;

const SAMPLES: usize = 2_000;

/// The FMU of `scenario`'s design co-simulated in FMPy with the inputs `rec` recorded: the
/// reference w .. w^(n) (or, with `setpoint`, the set-point at each sample, the FMU's own
/// reference filter giving w .. w^(n)) and the measurements. Returns the recording and FMPy's
/// rows (u, s, faults after each step).
fn cosimulate(
    l: &common::Loaded,
    scenario: &str,
    setpoint: bool,
) -> (gearforge::verify::Recording, Vec<Vec<f64>>) {
    let name = l.name().to_owned();
    let dir = tempfile::tempdir().expect("a temporary folder");
    let mut setup = l.project.scenario(scenario).expect("the scenario sets up");
    // The scenario's design (a scenario may override the projection).
    let fmu = gearforge::fmu::export(&setup.design, &l.provenance, dir.path())
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    assert_eq!(
        fmu.file_name().expect("a file name"),
        format!("{name}.fmu").as_str()
    );
    let (mut rec, _) = gearforge::verify::record(&mut setup).expect("it runs");
    rec.truncate(SAMPLES);
    let ts = setup.design.sample_time;
    // The inputs at the communication points, one more row for the end time; the set-point
    // (the scenario's reference, sampled at k Ts as the firmware's is) where the FMU has one.
    let names = gearforge::fmu::input_names(&setup.design);
    let has_setpoint = names.last().is_some_and(|n| n == "setpoint");
    assert!(has_setpoint || !setpoint, "{name} has no reference filter");
    let mut csv = format!("time,{}\n", names.join(","));
    for k in 0..=rec.len() {
        let j = k.min(rec.len() - 1);
        let _ = write!(csv, "{:?}", k as f64 * ts);
        let w: Vec<f64> = if setpoint {
            vec![0.0; rec.w(j).len()]
        } else {
            rec.w(j).to_vec()
        };
        for v in w.iter().chain(rec.x(j)) {
            let _ = write!(csv, ",{v:?}");
        }
        if has_setpoint {
            let mut r = [0.0];
            setup.reference.eval(j as f64 * ts, &mut r);
            let _ = write!(csv, ",{:?}", if setpoint { r[0] } else { 0.0 });
        }
        csv.push('\n');
    }
    std::fs::write(dir.path().join("in.csv"), csv).expect("in.csv written");
    let mut python = Command::new("python3");
    python
        .args(["-c", SCRIPT])
        .arg(&fmu)
        .arg(dir.path().join("in.csv"))
        .arg(dir.path().join("out.csv"))
        .arg(format!("{ts:?}"));
    if setpoint {
        python.arg("use_setpoint");
    }
    let out = python.output().expect("python3 runs");
    assert!(
        out.status.success(),
        "{name}: FMPy failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(dir.path().join("out.csv")).expect("FMPy wrote out.csv");
    let rows = text
        .lines()
        .map(|l| l.split(',').map(|v| v.parse().expect("a number")).collect())
        .collect();
    (rec, rows)
}

/// The largest |u - u_rec| over the rows, relative to max |u_rec|, with the fault flags equal
/// on every sample.
fn u_off(name: &str, rec: &gearforge::verify::Recording, rows: &[Vec<f64>]) -> f64 {
    assert_eq!(rows.len(), rec.len(), "{name}");
    let scale = rec
        .out
        .u
        .iter()
        .fold(0.0f64, |m, u| m.max(u.abs()))
        .max(1e-300);
    let mut worst = 0.0f64;
    for (k, row) in rows.iter().enumerate() {
        worst = worst.max((row[0] - rec.out.u[k]).abs() / scale);
        assert_eq!(row[2] as u32, rec.out.faults[k], "{name}: faults at {k}");
    }
    worst
}

#[test]
fn every_shipped_model_exports_an_fmu_that_validates_and_replays_its_closed_loop() {
    for l in common::models() {
        let name = l.name().to_owned();
        let scenario = l.project.scenario_names()[0].clone();
        let (rec, rows) = cosimulate(&l, &scenario, false);
        let worst = u_off(&name, &rec, &rows);
        // Exactly equal on every model: the same C, the same flags, and the inputs given at
        // the communication points.
        assert!(worst == 0.0, "{name}: u off by {worst:e} of max|u|");
    }
}

/// Firmware's view in an FMI tool: two_wheel_encoder's `setpoint_steps` (1 rad, then back to
/// 0.2 rad, through the model's reference filter), the FMU given only the set-point and the
/// encoder's reading with `use_setpoint`: its own generated filter gives the law w .. w^(4),
/// and u equals the closed-loop run's on every sample.
#[test]
fn an_fmu_with_the_reference_filter_runs_from_the_set_point_alone() {
    let l = common::load(&common::root().join("models/two_wheel_encoder.yaml"));
    let (rec, rows) = cosimulate(&l, "setpoint_steps", true);
    // The run's reference moved: the set-point's first step is inside the samples compared.
    assert!(rec.out.u.iter().any(|u| u.abs() > 1e-2));
    let worst = u_off("two_wheel_encoder", &rec, &rows);
    assert!(worst == 0.0, "u off by {worst:e} of max|u|");
}

#[test]
fn the_model_description_names_inputs_outputs_and_the_sample_time() {
    let l = common::load(&common::root().join("models/two_wheel_encoder.yaml"));
    let xml = gearforge::fmu::model_description(&l.design, "{0}");
    for needle in [
        "fmiVersion=\"2.0\"",
        "<CoSimulation modelIdentifier=\"two_wheel_encoder\"",
        "name=\"w_d4\"",
        "name=\"y\"",
        "name=\"estimate_kappa\"",
        "stepSize=\"0.0001\"",
    ] {
        assert!(xml.contains(needle), "{needle}");
    }
    assert_eq!(
        gearforge::fmu::input_names(&l.design),
        ["w", "w_d1", "w_d2", "w_d3", "w_d4", "y", "setpoint"]
    );
    assert!(
        xml.contains("name=\"use_setpoint\" valueReference=\"0\" causality=\"parameter\"")
            && xml.contains("<Boolean start=\"false\"/>")
    );
}
