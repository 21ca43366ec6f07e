//! Software in the loop: the generated C of every model and scenario, compiled with
//! `cc -std=c99 -O2 -fPIC -shared`, loaded with libloading and run as a `Controller`: step by
//! step against the reference on recorded closed-loop inputs (f64 bit-identical; f32 within the
//! documented bounds), in closed loop in the simulator, on non-finite inputs, and, built with
//! `-fsanitize=address,undefined`, as a standalone replay driver (an ASan-instrumented shared
//! library cannot be dlopen'ed into this uninstrumented test process).

mod common;

use common::{MAX_SAMPLES, models};
use gearforge::codegen::Precision;
use gearforge::core::control::{FAULT_NONFINITE_INPUT, ReferenceController};
use gearforge::core::scenario;
use gearforge::sil::{self, CController, CLibrary};
use gearforge::verify;

fn faults(c: &CController) -> u32 {
    c.faults()
}

#[test]
fn generated_c_matches_the_reference_for_every_model_and_scenario() {
    let mut report = Vec::new();
    for l in models() {
        for name in l.model.scenarios.keys() {
            let mut setup = scenario::setup(&l.model, &l.derivation, name).expect("setup");
            verify::truncate(&mut setup, MAX_SAMPLES);
            let (rec, trace) = verify::record(&mut setup).expect("run");
            assert!(!rec.is_empty());
            for &p in common::precisions(&setup.design) {
                let lib = CLibrary::build(&setup.design, p, &[]).expect("build");
                let mut c = lib.controller();
                let out = verify::replay(&mut c, &rec, &faults);
                let d = verify::compare(&out, &rec.out);
                report.push(format!(
                    "{}/{name} {}: u {:.2e} s {:.2e} est {:.2e}, {} bit mismatches",
                    l.name(),
                    p.name(),
                    d.u,
                    d.s,
                    d.estimates,
                    d.bit_mismatches
                ));
                match p {
                    Precision::F64 => {
                        assert!(
                            verify::check_f64(&d).is_empty(),
                            "{}/{name}: {d:?}",
                            l.name()
                        );
                        // C's tanh is the same libm tanh the reference calls: bit-identical.
                        assert_eq!(d.bit_mismatches, 0, "{}/{name}: {d:?}", l.name());
                        // Closed loop: the same controller gives the same trace.
                        let t = setup.run(&mut c, 1000).expect("run C");
                        assert_eq!(t.metrics, trace.metrics, "{}/{name}", l.name());
                        assert_eq!(t.diverged_at, trace.diverged_at);
                    }
                    Precision::F32 => {
                        let fails = verify::check_f32(
                            &setup.design,
                            &rec,
                            &out,
                            &d,
                            trace.diverged_at.is_some(),
                            verify::sensor_scale(&setup.design, &rec).as_ref(),
                        );
                        assert!(fails.is_empty(), "{}/{name}: {fails:?}", l.name());
                    }
                }
            }
        }
    }
    println!("{}", report.join("\n"));
}

#[test]
fn generated_c_handles_non_finite_inputs_like_the_reference() {
    for l in models() {
        let name = l.model.scenarios.keys().next().expect("a scenario").clone();
        let mut setup = scenario::setup(&l.model, &l.derivation, &name).expect("setup");
        verify::truncate(&mut setup, 200);
        let (mut rec, _) = verify::record(&mut setup).expect("run");
        let (n, nx) = (rec.n, rec.nx);
        rec.w[50 * (n + 1)] = f64::NAN;
        rec.x[60 * nx] = f64::INFINITY;
        rec.x[70 * nx + nx - 1] = f64::NEG_INFINITY;
        let mut reference = ReferenceController::new(setup.design.clone());
        let want = verify::replay(&mut reference, &rec, &|c| c.faults());
        for &p in common::precisions(&setup.design) {
            let lib = CLibrary::build(&setup.design, p, &[]).expect("build");
            let got = verify::replay(&mut lib.controller(), &rec, &faults);
            for k in [50, 60, 70] {
                assert_eq!(
                    got.faults[k],
                    FAULT_NONFINITE_INPUT,
                    "{} sample {k}",
                    l.name()
                );
                assert_eq!(want.faults[k], FAULT_NONFINITE_INPUT);
                // `fault_output: zero`, the default: the drive is released.
                assert_eq!(got.u[k], 0.0);
            }
            if p == Precision::F64 {
                assert_eq!(
                    verify::compare(&got, &want).bit_mismatches,
                    0,
                    "{}",
                    l.name()
                );
            }
        }
    }
}

#[test]
fn generated_c_is_clean_under_address_and_undefined_behaviour_sanitizers() {
    // A standalone driver built with the sanitizers replays recorded inputs from a file; any
    // sanitizer report (on stderr) or a non-zero exit fails the run.
    for l in models() {
        for name in l.model.scenarios.keys().take(2) {
            let mut setup = scenario::setup(&l.model, &l.derivation, name).expect("setup");
            verify::truncate(&mut setup, 5000);
            let (mut rec, _) = verify::record(&mut setup).expect("run");
            // Include the fault paths.
            let n = rec.n;
            rec.w[100 * (n + 1)] = f64::NAN;
            let mut reference = ReferenceController::new(setup.design.clone());
            rec.out = verify::replay(&mut reference, &rec, &|c| c.faults());
            for &p in common::precisions(&setup.design) {
                let out = sil::run_driver(
                    &setup.design,
                    p,
                    &rec,
                    &[
                        "-fsanitize=address,undefined",
                        "-fno-sanitize-recover=all",
                        "-fno-omit-frame-pointer",
                        "-g",
                    ],
                )
                .unwrap_or_else(|e| panic!("{}/{name} {}: {e}", l.name(), p.name()));
                let d = verify::compare(&out, &rec.out);
                if p == Precision::F64 {
                    assert_eq!(d.bit_mismatches, 0, "{}/{name}: {d:?}", l.name());
                    assert_eq!(d.fault_mismatches, 0);
                } else if setup.design.estimator.is_none() {
                    // (With an estimator, f32 rounding moves u, and with it the saturation
                    // flag near the actuator limit; verify holds that replay to the sensor's
                    // noise instead.)
                    assert_eq!(d.fault_mismatches, 0, "{}/{name}: {d:?}", l.name());
                }
            }
        }
    }
}

#[test]
fn the_generated_c_reference_filter_is_the_reference_bit_for_bit() {
    // With its frame moved once (two_wheel_encoder_reference_rebase) on the way.
    let (l, rf) = common::encoder_reference_filter();
    let files = l.generate(&gearforge::codegen::backend::C, Precision::F64);
    let dir = tempfile::tempdir().expect("temp dir");
    gearforge::codegen::write_files(dir.path(), &files).expect("write");
    let samples = 12_000;
    let driver = format!(
        "#include <stdio.h>\n#include <string.h>\n#include <math.h>\n#include \"two_wheel_encoder.h\"\n\
         static double r_of(int k) {{ return k < 100 ? 0.0 : (k < 8000 ? 1.0 : -0.3 + sin((double)k * 1e-3)); }}\n\
         int main(void) {{ two_wheel_encoder_reference_state st; double w[5]; unsigned long long b; int k, i;\n\
         two_wheel_encoder_reference_init(&st);\n\
         for (k = 0; k < {samples}; k++) {{ if (k == 9000) two_wheel_encoder_reference_rebase(&st, 7.5);\n\
         two_wheel_encoder_reference_step(&st, k < 9000 ? r_of(k) : r_of(k) - 7.5, w);\n\
         for (i = 0; i < 5; i++) {{ memcpy(&b, &w[i], 8); printf(\"%016llx\\n\", b); }} }}\n\
         return 0; }}\n"
    );
    std::fs::write(dir.path().join("driver.c"), driver).expect("driver");
    let mut args: Vec<String> = sil::BASE_CFLAGS.iter().map(|s| s.to_string()).collect();
    args.extend(["-o", "driver", "two_wheel_encoder.c", "driver.c", "-lm"].map(String::from));
    sil::run_cc(dir.path(), &args).expect("cc");
    let out = std::process::Command::new(dir.path().join("driver"))
        .output()
        .expect("run");
    assert!(out.status.success());
    let got: Vec<u64> = String::from_utf8(out.stdout)
        .expect("utf8")
        .lines()
        .map(|l| u64::from_str_radix(l, 16).expect("hex"))
        .collect();
    assert_eq!(got.len(), samples * 5);
    let mut want = gearforge::core::control::reference_filter::ReferenceFilter::new(rf);
    let mut w = [0.0; 5];
    for k in 0..samples {
        // The driver's set-point: the same expression (sin of the same double) in C; from
        // sample 9000 on, in a frame moved by 7.5 rad (`_reference_rebase`).
        if k == 9000 {
            want.rebase(7.5);
        }
        let r = if k < 9000 {
            common::set_point(k)
        } else {
            common::set_point(k) - 7.5
        };
        want.step(r, &mut w);
        for i in 0..5 {
            assert_eq!(got[k * 5 + i], w[i].to_bits(), "sample {k}, w^({i})");
        }
    }
}

#[test]
fn verify_replays_the_set_points_into_the_generated_reference_filter() {
    let l = common::load(&common::root().join("models/two_wheel_encoder.yaml"));
    let mut setup = scenario::setup(&l.model, &l.derivation, "setpoint_steps").expect("setup");
    verify::truncate(&mut setup, MAX_SAMPLES);
    let v = verify::verify_scenario(setup.clone()).expect("verify");
    assert_eq!(v.reference_filter, Some((v.samples, 0)), "{v}");
    assert!(v.passed(), "{v}");
    assert!(v.to_string().contains("replay C reference filter"), "{v}");
    // A simulator whose filter is not the generated one (another bandwidth): caught.
    let rf = setup.design.reference_filter.as_ref().expect("a filter");
    let other = gearforge::core::control::reference_filter::design(
        setup.design.order,
        1.5 * rf.bandwidth,
        setup.cfg.sample_time,
    )
    .expect("design");
    setup.reference_filter = Some(other);
    let v = verify::verify_scenario(setup).expect("verify");
    let (samples, differ) = v.reference_filter.expect("replayed");
    assert!(differ > samples / 2, "{v}");
    assert!(
        v.failures
            .iter()
            .any(|f| f.contains("reference filter differs")),
        "{v}"
    );
}
