//! The generated Rust controllers of every shipped model and precision, compiled here through
//! `gearforge::controller!` (whose expansion is, text for text, what `gearforge generate --lang
//! rust` writes and what tests/snapshots/*_rs.snap hold: checked below), compiled by `rustc` as
//! a `#![no_std]` crate with warnings denied, and checked against the reference controller step
//! by step on recorded closed-loop inputs.
#![deny(warnings)]

mod common;

use common::{Loaded, MAX_SAMPLES, models};
use gearforge::codegen::Precision;
use gearforge::codegen::backend::Rust;
use gearforge::codegen::macro_support::{MacroOptions, expand};
use gearforge::core::control::{FAULT_NONFINITE_INPUT, FAULT_NONFINITE_OUTPUT, FAULT_SATURATED};
use gearforge::core::scenario;
use gearforge::verify::{self, Outputs, Recording};

// Each module is what `gearforge generate --lang rust` writes for the model and precision
// (every_module_is_the_generated_file); generated_modules_compile_as_no_std_with_rustc lints the
// same text as plain source.
gearforge::controller!(mod conveyor4_f32 = "models/conveyor4.yaml", precision = f32);
gearforge::controller!(mod conveyor4_f64 = "models/conveyor4.yaml");
gearforge::controller!(
    mod conveyor4_encoder_f32 = "models/conveyor4_encoder.yaml",
    precision = f32
);
gearforge::controller!(mod conveyor4_encoder_f64 = "models/conveyor4_encoder.yaml");
gearforge::controller!(mod gearbox2_f32 = "models/gearbox2.yaml", precision = f32);
gearforge::controller!(mod gearbox2_f64 = "models/gearbox2.yaml");
gearforge::controller!(mod robot_joint_f32 = "models/robot_joint.yaml", precision = f32);
gearforge::controller!(mod robot_joint_f64 = "models/robot_joint.yaml");
gearforge::controller!(
    mod robot_joint_encoder_f32 = "models/robot_joint_encoder.yaml",
    precision = f32
);
gearforge::controller!(mod robot_joint_encoder_f64 = "models/robot_joint_encoder.yaml");
gearforge::controller!(mod three_body_f32 = "models/three_body.yaml", precision = f32);
gearforge::controller!(mod three_body_f64 = "models/three_body.yaml");
gearforge::controller!(
    mod three_body_encoder_f32 = "models/three_body_encoder.yaml",
    precision = f32
);
gearforge::controller!(mod three_body_encoder_f64 = "models/three_body_encoder.yaml");
gearforge::controller!(
    mod three_body_encoders_f32 = "models/three_body_encoders.yaml",
    precision = f32
);
gearforge::controller!(mod three_body_encoders_f64 = "models/three_body_encoders.yaml");
gearforge::controller!(mod two_wheel_f32 = "models/two_wheel.yaml", precision = f32);
gearforge::controller!(mod two_wheel_f64 = "models/two_wheel.yaml");
gearforge::controller!(
    mod two_wheel_encoder_f32 = "models/two_wheel_encoder.yaml",
    precision = f32
);
gearforge::controller!(mod two_wheel_encoder_f64 = "models/two_wheel_encoder.yaml");
gearforge::controller!(mod two_wheel_encoders_f64 = "models/two_wheel_encoders.yaml");
gearforge::controller!(
    mod two_wheel_equations_f32 = "models/two_wheel_equations.yaml",
    precision = f32
);
gearforge::controller!(mod two_wheel_equations_f64 = "models/two_wheel_equations.yaml");
gearforge::controller!(mod two_wheel_motor_f32 = "models/two_wheel_motor.yaml", precision = f32);
gearforge::controller!(mod two_wheel_motor_f64 = "models/two_wheel_motor.yaml");
gearforge::controller!(
    mod two_wheel_motor_encoder_f32 = "models/two_wheel_motor_encoder.yaml",
    precision = f32
);
gearforge::controller!(mod two_wheel_motor_encoder_f64 = "models/two_wheel_motor_encoder.yaml");
gearforge::controller!(mod vcm2012_f32 = "models/vcm2012.yaml", precision = f32);
gearforge::controller!(mod vcm2012_f64 = "models/vcm2012.yaml");
gearforge::controller!(mod vcm2012_output_f64 = "models/vcm2012_output.yaml");

/// The module names above, `<model>_<precision>`.
const MODULES: &[&str] = &[
    "conveyor4_f32",
    "conveyor4_f64",
    "conveyor4_encoder_f32",
    "conveyor4_encoder_f64",
    "gearbox2_f32",
    "gearbox2_f64",
    "robot_joint_f32",
    "robot_joint_f64",
    "robot_joint_encoder_f32",
    "robot_joint_encoder_f64",
    "three_body_f32",
    "three_body_f64",
    "three_body_encoder_f32",
    "three_body_encoder_f64",
    "three_body_encoders_f32",
    "three_body_encoders_f64",
    "two_wheel_f32",
    "two_wheel_f64",
    "two_wheel_encoder_f32",
    "two_wheel_encoder_f64",
    "two_wheel_encoders_f64",
    "two_wheel_equations_f32",
    "two_wheel_equations_f64",
    "two_wheel_motor_f32",
    "two_wheel_motor_f64",
    "two_wheel_motor_encoder_f32",
    "two_wheel_motor_encoder_f64",
    "vcm2012_f32",
    "vcm2012_f64",
    "vcm2012_output_f64",
];

/// Replays a recording through a generated controller (module `$m`, struct `$t`, real `$r`).
macro_rules! replay_with {
    ($m:ident, $t:ident, $r:ty, $rec:expr) => {{
        use $m as g;
        let rec: &Recording = $rec;
        const N: usize = g::ORDER;
        const NX: usize = g::INPUTS;
        assert_eq!(g::ESTIMATES, rec.m);
        assert_eq!(g::FAULT_NONFINITE_INPUT, FAULT_NONFINITE_INPUT);
        assert_eq!(g::FAULT_NONFINITE_OUTPUT, FAULT_NONFINITE_OUTPUT);
        assert_eq!(g::FAULT_SATURATED, FAULT_SATURATED);
        assert!(g::SAMPLE_TIME > 0.0);
        assert_eq!(g::ESTIMATE_NAMES.len(), g::ESTIMATES);
        let mut c = g::$t::default();
        c.step(&[0.5; N + 1], &[0.25; NX]);
        c.reset();
        assert_eq!(c, g::$t::new());
        let mut out = Outputs::with_capacity(rec.len(), rec.m);
        let mut w = [0.0 as $r; N + 1];
        let mut x = [0.0 as $r; NX];
        for k in 0..rec.len() {
            for (d, s) in w.iter_mut().zip(rec.w(k)) {
                *d = *s as $r;
            }
            for (d, s) in x.iter_mut().zip(rec.x(k)) {
                *d = *s as $r;
            }
            let u = c.step(&w, &x);
            let est: Vec<f64> = c.estimates().iter().map(|v| f64::from(*v)).collect();
            out.push(f64::from(u), f64::from(c.surface()), &est, c.faults());
        }
        out
    }};
}

fn replay_generated(module: &str, rec: &Recording) -> Outputs {
    match module {
        "conveyor4_f32" => replay_with!(conveyor4_f32, Conveyor4Controller, f32, rec),
        "conveyor4_f64" => replay_with!(conveyor4_f64, Conveyor4Controller, f64, rec),
        "conveyor4_encoder_f32" => {
            replay_with!(conveyor4_encoder_f32, Conveyor4EncoderController, f32, rec)
        }
        "conveyor4_encoder_f64" => {
            replay_with!(conveyor4_encoder_f64, Conveyor4EncoderController, f64, rec)
        }
        "gearbox2_f32" => replay_with!(gearbox2_f32, Gearbox2Controller, f32, rec),
        "gearbox2_f64" => replay_with!(gearbox2_f64, Gearbox2Controller, f64, rec),
        "robot_joint_f32" => replay_with!(robot_joint_f32, RobotJointController, f32, rec),
        "robot_joint_f64" => replay_with!(robot_joint_f64, RobotJointController, f64, rec),
        "two_wheel_motor_f32" => {
            replay_with!(two_wheel_motor_f32, TwoWheelMotorController, f32, rec)
        }
        "two_wheel_motor_f64" => {
            replay_with!(two_wheel_motor_f64, TwoWheelMotorController, f64, rec)
        }
        "two_wheel_motor_encoder_f32" => {
            replay_with!(
                two_wheel_motor_encoder_f32,
                TwoWheelMotorEncoderController,
                f32,
                rec
            )
        }
        "two_wheel_motor_encoder_f64" => {
            replay_with!(
                two_wheel_motor_encoder_f64,
                TwoWheelMotorEncoderController,
                f64,
                rec
            )
        }
        "three_body_f32" => replay_with!(three_body_f32, ThreeBodyController, f32, rec),
        "three_body_f64" => replay_with!(three_body_f64, ThreeBodyController, f64, rec),
        "robot_joint_encoder_f32" => {
            replay_with!(
                robot_joint_encoder_f32,
                RobotJointEncoderController,
                f32,
                rec
            )
        }
        "robot_joint_encoder_f64" => {
            replay_with!(
                robot_joint_encoder_f64,
                RobotJointEncoderController,
                f64,
                rec
            )
        }
        "three_body_encoder_f32" => {
            replay_with!(three_body_encoder_f32, ThreeBodyEncoderController, f32, rec)
        }
        "three_body_encoder_f64" => {
            replay_with!(three_body_encoder_f64, ThreeBodyEncoderController, f64, rec)
        }
        "three_body_encoders_f32" => {
            replay_with!(
                three_body_encoders_f32,
                ThreeBodyEncodersController,
                f32,
                rec
            )
        }
        "three_body_encoders_f64" => {
            replay_with!(
                three_body_encoders_f64,
                ThreeBodyEncodersController,
                f64,
                rec
            )
        }
        "two_wheel_f32" => replay_with!(two_wheel_f32, TwoWheelController, f32, rec),
        "two_wheel_f64" => replay_with!(two_wheel_f64, TwoWheelController, f64, rec),
        "two_wheel_encoder_f32" => {
            replay_with!(two_wheel_encoder_f32, TwoWheelEncoderController, f32, rec)
        }
        "two_wheel_encoder_f64" => {
            replay_with!(two_wheel_encoder_f64, TwoWheelEncoderController, f64, rec)
        }
        "two_wheel_encoders_f64" => {
            replay_with!(two_wheel_encoders_f64, TwoWheelEncodersController, f64, rec)
        }
        "two_wheel_equations_f32" => {
            replay_with!(
                two_wheel_equations_f32,
                TwoWheelEquationsController,
                f32,
                rec
            )
        }
        "two_wheel_equations_f64" => {
            replay_with!(
                two_wheel_equations_f64,
                TwoWheelEquationsController,
                f64,
                rec
            )
        }
        "vcm2012_f32" => replay_with!(vcm2012_f32, Vcm2012Controller, f32, rec),
        "vcm2012_f64" => replay_with!(vcm2012_f64, Vcm2012Controller, f64, rec),
        "vcm2012_output_f64" => {
            replay_with!(vcm2012_output_f64, Vcm2012OutputController, f64, rec)
        }
        other => panic!("no generated module {other}: add it to tests/generated_rust.rs"),
    }
}

/// The model file of a loaded model, relative to the workspace root (as the macro calls say it).
fn model_file(l: &Loaded) -> String {
    format!(
        "models/{}",
        l.path.file_name().unwrap_or_default().to_string_lossy()
    )
}

#[test]
fn every_module_is_the_generated_file() {
    let root = common::root();
    let mut seen = Vec::new();
    for l in models() {
        for &p in common::precisions(&l.design) {
            let module = format!("{}_{}", l.name(), p.name());
            assert!(
                MODULES.contains(&module.as_str()),
                "model {} has no module {module} in tests/generated_rust.rs",
                l.name()
            );
            seen.push(module.clone());
            // What the module's `controller!` call expands to, minus its include_bytes! line,
            // is what `gearforge generate --lang rust` writes.
            let opts = MacroOptions::default().with_precision(p);
            let e = expand(&model_file(&l), &root, &opts).unwrap_or_else(|e| panic!("{e}"));
            let (_, items) = e.source.split_once('\n').unwrap_or_default();
            let file = l.generate(&Rust, p).remove(0).contents;
            assert_eq!(items, file, "{module}");
        }
    }
    seen.sort();
    let mut listed = MODULES.to_vec();
    listed.sort_unstable();
    assert_eq!(seen, listed, "MODULES lists a module of no shipped model");
}

#[test]
fn generated_modules_compile_as_no_std_with_rustc() {
    // A real `#![no_std]` library crate holding the generated module of every model and
    // precision, compiled by rustc with warnings denied: proves the modules need nothing beyond
    // `core`, and lints them as plain source (not as a macro expansion).
    let dir = tempfile::tempdir().expect("temp dir");
    let mut src = String::from("#![no_std]\n#![deny(warnings)]\n");
    for l in models() {
        for &p in common::precisions(&l.design) {
            let m = format!("{}_{}", l.name(), p.name());
            let path = dir.path().join(format!("{m}.rs"));
            std::fs::write(&path, l.generate(&Rust, p).remove(0).contents).expect("write module");
            src.push_str(&format!(
                "pub mod {m} {{\n    include!({:?});\n}}\n",
                path.display().to_string()
            ));
        }
    }
    let lib = dir.path().join("lib.rs");
    std::fs::write(&lib, src).expect("write lib.rs");
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".to_owned());
    let out = std::process::Command::new(rustc)
        .args([
            "--edition",
            "2024",
            "--crate-type",
            "rlib",
            "--emit",
            "metadata",
        ])
        .arg("--crate-name")
        .arg("gearforge_generated_no_std")
        .arg("--out-dir")
        .arg(dir.path())
        .arg(&lib)
        .output()
        .expect("run rustc");
    assert!(
        out.status.success(),
        "rustc failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn scenarios_of(l: &Loaded) -> Vec<String> {
    l.model.scenarios.keys().cloned().collect()
}

#[test]
fn generated_rust_matches_the_reference_step_by_step() {
    let mut report = Vec::new();
    for l in models() {
        for name in scenarios_of(&l) {
            let mut setup = scenario::setup(&l.model, &l.derivation, &name).expect("setup");
            if setup.design != l.design {
                // A scenario with its own projection setting has another controller; the
                // modules above are the model's design. (Verified through C in sil.rs.)
                continue;
            }
            verify::truncate(&mut setup, MAX_SAMPLES);
            let (rec, trace) = verify::record(&mut setup).expect("run");
            for &p in common::precisions(&setup.design) {
                let module = format!("{}_{}", l.name(), p.name());
                let out = replay_generated(&module, &rec);
                let d = verify::compare(&out, &rec.out);
                report.push(format!(
                    "{module}/{name}: u {:.2e} s {:.2e} est {:.2e}, {} bit mismatches",
                    d.u, d.s, d.estimates, d.bit_mismatches
                ));
                let fails = match p {
                    Precision::F64 => verify::check_f64(&d),
                    Precision::F32 => verify::check_f32(
                        &setup.design,
                        &rec,
                        &out,
                        &d,
                        trace.diverged_at.is_some(),
                        verify::sensor_scale(&setup.design, &rec).as_ref(),
                    ),
                };
                assert!(fails.is_empty(), "{module}/{name}: {fails:?}");
                if p == Precision::F64
                    && l.design.switching != gearforge::core::model::SwitchFunction::Tanh
                {
                    // Without tanh (whose core-only implementation may differ from libm's in
                    // the last bit) the generated f64 code is bit-identical.
                    assert_eq!(d.bit_mismatches, 0, "{module}/{name}: {d:?}");
                }
            }
        }
    }
    println!("{}", report.join("\n"));
}

#[test]
fn generated_rust_handles_non_finite_inputs_like_the_reference() {
    for l in models() {
        let name = scenarios_of(&l)[0].clone();
        let mut setup = scenario::setup(&l.model, &l.derivation, &name).expect("setup");
        setup.design = l.design.clone();
        verify::truncate(&mut setup, 200);
        let (mut rec, _) = verify::record(&mut setup).expect("run");
        let (n, nx) = (rec.n, rec.nx);
        rec.w[50 * (n + 1)] = f64::NAN;
        rec.x[60 * nx + nx - 1] = f64::INFINITY;
        rec.w[70 * (n + 1) + n] = f64::NEG_INFINITY;
        let mut reference = gearforge::core::control::ReferenceController::new(l.design.clone());
        let want = verify::replay(&mut reference, &rec, &|c| c.faults());
        for &p in common::precisions(&l.design) {
            let module = format!("{}_{}", l.name(), p.name());
            let got = replay_generated(&module, &rec);
            for k in [50, 60, 70] {
                assert_eq!(got.faults[k], FAULT_NONFINITE_INPUT, "{module} sample {k}");
                assert_eq!(want.faults[k], FAULT_NONFINITE_INPUT);
                // `fault_output: zero`, the default: the drive is released.
                assert_eq!(got.u[k], 0.0, "{module}: u = 0 on a fault");
            }
            if p == Precision::F64 {
                let d = verify::compare(&got, &want);
                assert!(verify::check_f64(&d).is_empty(), "{module}: {d:?}");
            }
        }
    }
}

#[test]
fn the_generated_rust_reference_filter_is_the_reference_bit_for_bit() {
    use two_wheel_encoder_f64 as g;
    let (_, rf) = common::encoder_reference_filter();
    let mut want = gearforge::core::control::reference_filter::ReferenceFilter::new(rf);
    let mut got = g::ReferenceFilter::default();
    let mut w = [0.0; 5];
    for k in 0..12_000usize {
        let r = common::set_point(k);
        want.step(r, &mut w);
        let v = got.step(r);
        for i in 0..5 {
            assert_eq!(v[i].to_bits(), w[i].to_bits(), "sample {k}, w^({i})");
        }
    }
    // At rest again after a reset.
    got = g::ReferenceFilter::new();
    assert_eq!(got.step(1.0), [0.0; 5]);
}

#[test]
fn generated_rust_raises_the_off_layer_fault_like_the_reference() {
    // two_wheel_encoder sets `layer_fault_after: 0.05` (500 samples). Its recorded sine, with
    // the reference moved 1 rad away from sample 300 on (after the start's 160 samples outside
    // the layer; the replay's readings do not follow), keeps s far outside the layer: the flag
    // rises on the 501st of those samples, in the reference and the generated modules alike,
    // and the f64 module agrees on every sample.
    let l = models()
        .into_iter()
        .find(|l| l.name() == "two_wheel_encoder")
        .expect("two_wheel_encoder ships");
    assert_eq!(l.design.layer_fault_samples, Some(500));
    let mut setup = scenario::setup(&l.model, &l.derivation, "sine").expect("setup");
    setup.design = l.design.clone();
    verify::truncate(&mut setup, 1000);
    let (mut rec, _) = verify::record(&mut setup).expect("run");
    let n = rec.n;
    for k in 300..rec.len() {
        rec.w[k * (n + 1)] += 1.0;
    }
    let mut reference = gearforge::core::control::ReferenceController::new(l.design.clone());
    let want = verify::replay(&mut reference, &rec, &|c| c.faults());
    let off = gearforge::core::control::FAULT_OFF_LAYER_LONG;
    let first = want.faults.iter().position(|f| f & off != 0);
    assert_eq!(first, Some(300 + 500), "{:?}", &want.faults[795..805]);
    for (module, real) in [
        ("two_wheel_encoder_f64", Precision::F64),
        ("two_wheel_encoder_f32", Precision::F32),
    ] {
        let got = replay_generated(module, &rec);
        let raised = got.faults.iter().position(|f| f & off != 0);
        assert_eq!(raised, first, "{module}");
        if real == Precision::F64 {
            assert_eq!(got.faults, want.faults, "{module}");
        }
    }
    assert_eq!(two_wheel_encoder_f64::FAULT_OFF_LAYER_LONG, off);
}

/// Replays a recording with frame shifts through a generated controller that has `rebase`
/// (module `$m`, struct `$t`, f64).
macro_rules! replay_rebased {
    ($m:ident, $t:ident, $rec:expr) => {{
        use $m as g;
        let rec: &Recording = $rec;
        let mut c = g::$t::new();
        let mut out = Outputs::with_capacity(rec.len(), rec.m);
        let mut w = [0.0; g::ORDER + 1];
        let mut x = [0.0; g::INPUTS];
        let mut shift = [0.0; g::INPUTS];
        for k in 0..rec.len() {
            if let Some(s) = rec.rebases.iter().find(|(at, _)| *at == k).map(|(_, s)| s) {
                shift.copy_from_slice(s);
                c.rebase(&shift);
            }
            w.copy_from_slice(rec.w(k));
            x.copy_from_slice(rec.x(k));
            let u = c.step(&w, &x);
            out.push(u, c.surface(), c.estimates(), c.faults());
        }
        out
    }};
}

#[test]
fn generated_rust_moves_its_frame_like_the_reference() {
    // The K-filters held, modal, behind the reading's filter of a zero, and with two encoders:
    // replayed in a frame that moves every 400 samples, the generated f64 Rust is the reference
    // bit for bit.
    let mut seen = 0;
    for l in models() {
        let module = l.name().to_owned();
        let name = scenarios_of(&l)[0].clone();
        let mut setup = scenario::setup(&l.model, &l.derivation, &name).expect("setup");
        setup.design = l.design.clone();
        verify::truncate(&mut setup, 3000);
        let (rec, _) = verify::record(&mut setup).expect("run");
        let moved = common::reframed(&rec, 400, 1.375);
        let got = match module.as_str() {
            "two_wheel_encoder" => {
                replay_rebased!(two_wheel_encoder_f64, TwoWheelEncoderController, &moved)
            }
            "vcm2012_output" => {
                replay_rebased!(vcm2012_output_f64, Vcm2012OutputController, &moved)
            }
            "robot_joint_encoder" => {
                replay_rebased!(robot_joint_encoder_f64, RobotJointEncoderController, &moved)
            }
            "three_body_encoders" => {
                replay_rebased!(three_body_encoders_f64, ThreeBodyEncodersController, &moved)
            }
            _ => continue,
        };
        let mut reference = gearforge::core::control::ReferenceController::new(l.design.clone());
        let want = verify::replay(&mut reference, &moved, &|c| c.faults());
        let d = verify::compare(&got, &want);
        assert_eq!(d.bit_mismatches, 0, "{module}: {d:?}");
        assert_eq!(moved.rebases.len(), rec.rebases.len() + 7);
        seen += 1;
    }
    assert_eq!(seen, 4);
}

#[test]
fn the_generated_rust_reference_filter_moves_its_frame_like_the_reference() {
    // Moved by 7.5 rad at sample 9000 with the set-point moved alike: bit for bit with the
    // reference's filter, and the same w, w' .. as in the fixed frame to rounding.
    use two_wheel_encoder_f64 as g;
    let (_, rf) = common::encoder_reference_filter();
    let mut want = gearforge::core::control::reference_filter::ReferenceFilter::new(rf.clone());
    let mut fixed = gearforge::core::control::reference_filter::ReferenceFilter::new(rf);
    let mut got = g::ReferenceFilter::default();
    let (mut w, mut w_fixed) = ([0.0; 5], [0.0; 5]);
    let shift = 7.5;
    for k in 0..12_000usize {
        let moved = k >= 9000;
        if k == 9000 {
            want.rebase(shift);
            got.rebase(shift);
        }
        let r = common::set_point(k);
        fixed.step(r, &mut w_fixed);
        let r = if moved { r - shift } else { r };
        want.step(r, &mut w);
        let v = got.step(r);
        for i in 0..5 {
            assert_eq!(v[i].to_bits(), w[i].to_bits(), "sample {k}, w^({i})");
            let back = if moved && i == 0 { w[0] + shift } else { w[i] };
            let scale = if i == 0 {
                1.0
            } else {
                w_fixed[i].abs().max(1.0)
            };
            assert!(
                (back - w_fixed[i]).abs() <= 1e-9 * scale,
                "sample {k}, w^({i}): {back} vs {}",
                w_fixed[i]
            );
        }
    }
}
