//! Processor-in-the-loop on the emulated Cortex-M4F (`gearforge verify --target cortex-m4f`):
//! every shipped model's generated C, cross-compiled with arm-none-eabi-gcc and run bare-metal
//! under qemu-system-arm, replays its scenarios bit for bit against the host, and its costs on
//! the chip are measured. `.ci/run` installs the tools; without them these tests fail.

mod common;

use gearforge::codegen::Precision;
use gearforge::target::{self, TARGETS, Target};

fn cortex_m4f() -> &'static Target {
    target::find("cortex-m4f").expect("the Cortex-M4F target")
}

/// The models whose K-filter estimator needs f64 (a sensor finer than an f32 position), which
/// this chip computes in software.
const F64_ONLY: [&str; 2] = ["two_wheel_encoders", "vcm2012_output"];
/// The shipped models whose estimator is generated in f32 as well.
const F32_ESTIMATOR: [&str; 6] = [
    "conveyor4_encoder",
    "two_wheel_encoder",
    "three_body_encoder",
    "three_body_encoders",
    "robot_joint_encoder",
    "two_wheel_motor_encoder",
];

#[test]
fn every_shipped_model_replays_bit_for_bit_on_the_cortex_m4f() {
    let t = cortex_m4f();
    let mut table = Vec::new();
    for l in common::models() {
        let name = l.name().to_owned();
        // Two scenarios per model (all of them: `gearforge verify MODEL --target cortex-m4f`).
        let scenarios = l.project.scenario_names();
        let mut replays = Vec::new();
        let mut over = Vec::new();
        for s in scenarios.iter().take(2) {
            let v =
                target::verify(&l.project, Some(s), t).unwrap_or_else(|e| panic!("{name}: {e}"));
            // Green on every shipped model but the one whose estimator needs f64 (software on
            // this chip: about 19,000 instructions per step mid-run, over its 100 us): every
            // replay bit-identical, and some precision fits the budget.
            let budget_only = F64_ONLY.contains(&name.as_str())
                && v.failures()
                    .iter()
                    .all(|f| f.contains("more than the sample time"));
            assert!(v.passed() || budget_only, "{name}/{s}: {v}");
            over.extend(v.over_budget().iter().map(|p| p.precision));
            replays.extend(v.replays.clone());
            for r in &v.replays {
                assert_eq!(
                    (r.differ, r.fault_mismatches),
                    (0, 0),
                    "{name}/{s} {}: differs from {}",
                    r.report.precision.name(),
                    r.against
                );
                assert!(r.samples > 0);
            }
        }
        let precisions: Vec<Precision> = {
            let mut p: Vec<Precision> = replays.iter().map(|r| r.report.precision).collect();
            p.dedup();
            p
        };
        assert_eq!(
            precisions.contains(&Precision::F32),
            !F64_ONLY.contains(&name.as_str()),
            "{name}: {precisions:?}"
        );
        for r in &replays {
            let p = &r.report;
            assert_eq!(p.soft_float, p.precision == Precision::F64, "{name}");
            assert!(p.text > 0 && p.instructions > 0.0, "{name}");
            // The controller keeps everything in its state: no static data of its own.
            assert_eq!((p.data, p.bss), (0, 0), "{name}");
            if p.precision == Precision::F32 {
                // Measured 142 .. 262 instructions and 0 .. 8 bytes of stack for the full-state
                // law; with the f32 K-filters 489 and 56 (two_wheel_encoder, adapting), and
                // held 398 and 32 (three_body_encoder), 308 and 16 (robot_joint_encoder), 316
                // and 32 (two_wheel_motor_encoder).
                let (limit, stack) = if F32_ESTIMATOR.contains(&name.as_str()) {
                    (1500.0, 256)
                } else {
                    (400.0, 64)
                };
                assert!(p.instructions < limit && p.stack <= stack, "{name}: {p:?}");
            } else {
                // Software floating point: thousands of instructions (measured 2951 .. 15264).
                assert!(p.instructions > 1000.0, "{name}: {}", p.instructions);
            }
        }
        // Only f64 in software could miss the budget, and beside an f32 that fits (none does at
        // the shipped sample times) except where f32 is not generated.
        if !over.is_empty() && !F64_ONLY.contains(&name.as_str()) {
            assert!(
                over.iter().all(|p| *p == Precision::F64) && precisions.contains(&Precision::F32),
                "{name}: over budget in {over:?}"
            );
        }
        for p in [Precision::F32, Precision::F64] {
            if let Some(r) = replays.iter().find(|r| r.report.precision == p) {
                let rep = &r.report;
                table.push(format!(
                    "| `{name}` | {} | {} | {} | {:.0} | {:.2} us ({:.1} %) |",
                    p.name(),
                    rep.text,
                    rep.stack,
                    rep.instructions,
                    rep.step_time(t) * 1e6,
                    100.0 * rep.step_time(t) / l.design.sample_time
                ));
            }
        }
    }
    // The README's table.
    println!("{}", table.join("\n"));
}

#[test]
fn contraction_on_the_target_is_caught_as_a_difference_from_the_host() {
    // The same chip built with plain -O2 (GCC fuses a * b + c into vfma.f32): the f32 replay
    // no longer matches the host's build, and the comparison says so.
    let base = cortex_m4f();
    let fused = Box::leak(Box::new(Target {
        name: "cortex-m4f-fused",
        cflags: &[
            "-mcpu=cortex-m4",
            "-mthumb",
            "-mfloat-abi=hard",
            "-mfpu=fpv4-sp-d16",
            "-O2",
        ],
        ..*base
    }));
    let l = common::load(&common::root().join("models/two_wheel.yaml"));
    let v = target::verify(&l.project, Some("sine"), fused).unwrap();
    let f32 = v
        .replays
        .iter()
        .find(|r| r.report.precision == Precision::F32)
        .unwrap();
    assert!(f32.differ > 0, "{f32:?}");
    assert!(!v.passed());
    assert!(
        v.failures()
            .iter()
            .any(|f| f.contains("differs from the host's f32 build"))
    );
    // The f64 build goes through the software helpers, which do not fuse: still identical.
    let f64 = v
        .replays
        .iter()
        .find(|r| r.report.precision == Precision::F64)
        .unwrap();
    assert_eq!(f64.differ, 0);
}

/// three_body_encoder sampled at 20 us: its f64 step in software (about 6,900 instructions
/// at rest, 12,900 moving) does not fit the sample time on the Cortex-M4F, its f32 step (about
/// 400) does.
fn fast_three_body() -> gearforge::core::Project {
    let text = std::fs::read_to_string(common::root().join("models/three_body_encoder.yaml"))
        .expect("the shipped model")
        .replace("sample_time: 1.0e-4", "sample_time: 2.0e-5");
    gearforge::core::Project::from_bytes(text.as_bytes(), "three_body_fast.yaml").expect("load")
}

#[test]
fn the_budget_refuses_a_step_that_cannot_fit_the_sample_time() {
    // vcm2012_output's f64 K-filters in software (its 2^24-count sensor is finer than an f32
    // position, so f32 is not generated): about 19,000 instructions per step mid-run, which
    // do not fit 50 us (nor its own 100 us) at 168 MHz, even at one instruction per cycle.
    let text = std::fs::read_to_string(common::root().join("models/vcm2012_output.yaml"))
        .unwrap()
        .replace("sample_time: 1.0e-4", "sample_time: 5.0e-5");
    let project = gearforge::core::Project::from_bytes(text.as_bytes(), "fast.yaml").expect("load");
    let v = target::verify(&project, Some("paper"), cortex_m4f()).unwrap();
    assert!(v.replays.iter().all(|r| r.differ == 0));
    assert!(!v.some_precision_fits());
    assert!(!v.passed());
    let f = v.failures();
    assert!(
        f.len() == 1 && f[0].contains("more than the sample time of 50 us"),
        "{f:?}"
    );
    assert!(v.to_string().contains("verdict: FAILED"));
    assert!(TARGETS.iter().all(|t| !t.name.is_empty()));
    // three_body_encoder's f64 (about 12,900 instructions) does not fit 20 us either, but
    // its f32 does: a warning.
    let project = fast_three_body();
    let v = target::verify(&project, Some("sine"), cortex_m4f()).unwrap();
    assert_eq!(v.over_budget().len(), 1);
    assert!(v.passed(), "{v}");
    assert!(
        v.to_string().contains("deploy a precision that fits"),
        "{v}"
    );
}

#[test]
fn the_generated_build_snippet_has_the_flags_every_verification_builds_with() {
    let l = common::load(&common::root().join("models/two_wheel.yaml"));
    let files = gearforge::codegen::generate(
        &l.design,
        &gearforge::codegen::backend::C,
        Precision::F32,
        &l.provenance,
    )
    .unwrap();
    let mk = files.iter().find(|f| f.name.ends_with(".mk")).unwrap();
    let text = mk.contents.as_str();
    let flags: Vec<&str> = text
        .lines()
        .find_map(|l| l.strip_prefix("TWO_WHEEL_CFLAGS := "))
        .unwrap()
        .split_whitespace()
        .collect();
    assert!(flags.contains(&"-ffp-contract=off"), "{flags:?}");
    for f in &flags {
        assert!(
            gearforge::sil::BASE_CFLAGS.contains(f),
            "host build lacks {f}"
        );
        for t in TARGETS {
            assert!(t.cflags.contains(f), "{} lacks {f}", t.name);
        }
    }
    assert!(text.contains("TWO_WHEEL_SOURCES := two_wheel.c"));
}

#[test]
fn the_cortex_m7_runs_the_f64_estimators_in_hardware_within_the_budget() {
    // The same harness on a Cortex-M7 with a double-precision FPU (one more entry of
    // TARGETS): the K-filter models, whose f64 is software on the Cortex-M4F, fit with f64 in
    // hardware.
    let t = target::find("cortex-m7").expect("the Cortex-M7 target");
    assert!(t.double_fpu);
    for (model, scenario) in [("vcm2012_output", "paper"), ("three_body_encoder", "sine")] {
        let l = common::load(&common::root().join(format!("models/{model}.yaml")));
        let v = target::verify(&l.project, Some(scenario), t).unwrap();
        assert!(v.passed(), "{model}: {v}");
        let r = &v.replays[0];
        assert_eq!(r.differ, 0);
        assert!(!r.report.soft_float);
        // Measured 497 and 366 instructions, against 15,264 and 12,946 on the Cortex-M4F in
        // software.
        assert!(
            r.report.instructions < 4000.0,
            "{model}: {}",
            r.report.instructions
        );
    }
}

#[test]
fn run_reports_a_step_over_the_budget_without_failing_the_job() {
    // `run` names no chip: the Cortex-M4F replay of three_body_encoder at 20 us is
    // bit-identical, and its f64 step over the budget is a warning in the summary, not a
    // failure (`verify --target cortex-m4f` refuses it).
    let project = fast_three_body();
    let job = gearforge::job::run(&project).unwrap();
    let Some(Ok(tv)) = &job.target else {
        panic!(
            "the target replay did not run: {:?}",
            job.target.as_ref().map(|r| r.as_ref().err())
        );
    };
    assert!(tv.mismatches().is_empty());
    assert_eq!(tv.over_budget().len(), 1);
    assert!(job.passed());
    assert!(
        job.summary
            .contains("warning: f64 does not fit the sample time"),
        "{}",
        job.summary
    );
    assert!(job.files.iter().any(|f| f.name == "target_cortex-m4f.txt"));
}

#[test]
fn the_target_moves_its_frame_bit_for_bit() {
    // A recording whose readings' frame moves every 500 samples (as firmware that counts turns
    // moves it): on the chip, the f64 build (software) is the reference bit for bit and the
    // f32 build the host's f32 build, one encoder (two_wheel_encoder) and two
    // (three_body_encoders), the shifts read from the replay's input beside the readings.
    let t = cortex_m4f();
    for file in [
        "models/two_wheel_encoder.yaml",
        "models/three_body_encoders.yaml",
    ] {
        let l = common::load(&common::root().join(file));
        let name = l.project.scenario_names()[0].clone();
        let mut setup = l.setup(&name);
        gearforge::verify::truncate(&mut setup, 3000);
        let (rec, _) = gearforge::verify::record(&mut setup).expect("run");
        let moved = common::reframed(&rec, 500, 3.5);
        assert_eq!(
            moved.rebases.len(),
            rec.rebases.len() + (rec.len() - 1) / 500
        );
        let mut reference = gearforge::core::control::ReferenceController::new(l.design.clone());
        let want64 = gearforge::verify::replay(&mut reference, &moved, &|c| c.faults());
        for (precision, want) in [
            (Precision::F64, want64.clone()),
            (
                Precision::F32,
                gearforge::sil::run_driver(&l.design, Precision::F32, &moved, &[]).expect("host"),
            ),
        ] {
            let got = target::run(t, &l.design, precision, &moved).expect("target");
            let d = gearforge::verify::compare(&got.outputs, &want);
            assert_eq!(
                (d.bit_mismatches, d.fault_mismatches),
                (0, 0),
                "{file} {}: {d:?}",
                precision.name()
            );
        }
    }
}

#[test]
fn a_software_f64_difference_is_traced_to_the_arithmetic_it_comes_from() {
    // Doubles in hardware: every probe correctly rounded (the emulated FPU is IEEE 754's), so
    // a probe that blames the arithmetic can tell.
    let m7 = target::find("cortex-m7").expect("the Cortex-M7 target");
    let p = target::probe_arithmetic(m7).expect("the probe runs");
    assert_eq!((p.cases, p.wrong), (4 * target::PROBE_CASES, 0), "{p}");
    // The knife's index on the Cortex-M4F, f64 in software: either bit-identical, or the probe
    // found the arithmetic wrong and the failure says so (measured: from sample 706 on, one
    // estimate's last bit, a subtraction that falls below 1; 8 of 4000 probes wrong).
    let l = common::load(&common::root().join("tests/fixtures/knife.yaml"));
    let v = target::verify(&l.project, Some("index"), cortex_m4f()).expect("replays");
    for r in &v.replays {
        match r.report.precision {
            Precision::F32 => assert_eq!(r.differ, 0, "{v}"),
            Precision::F64 if r.differ == 0 => assert!(v.arithmetic.is_none(), "{v}"),
            Precision::F64 => {
                let p = v
                    .arithmetic
                    .clone()
                    .expect("probed")
                    .expect("the probe runs");
                assert!(p.wrong > 0 && p.first.is_some(), "{p}");
                assert!(
                    v.failures()
                        .iter()
                        .any(|f| f.contains("not IEEE 754's") && f.contains("deploy f32")),
                    "{v}"
                );
                // The last bits, carried on by the filters and the estimates (measured 2.3e-12
                // of the range), and the failure says how far.
                assert!(r.deviation > 0.0 && r.deviation < 1e-9, "{v}");
                let reach = format!("by up to {:.3e} of its range", r.deviation);
                assert!(v.failures().iter().any(|f| f.contains(&reach)), "{v}");
            }
        }
    }
}
