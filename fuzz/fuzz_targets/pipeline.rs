//! The whole pipeline on arbitrary model text: load_str -> reduce::derive -> control::design
//! (the model's projection, then auto and none) -> codegen::generate (C and Rust, f32 and f64),
//! a few reference-controller steps on ordinary, huge and non-finite inputs, and every
//! scenario's set-up with a very short closed-loop run.
//!
//! A crash is a panic, an abort or a timeout anywhere in there, or a broken invariant asserted
//! here: every error names the fuzzed file with a line > 0, the generated files are non-empty
//! and end in a newline, and with projection every estimate stays in its box.
#![no_main]

use gearforge_codegen::{Precision, Provenance, generate};
use gearforge_core::control::{self, Design, ReferenceController};
use gearforge_core::Project;
use gearforge_core::model::{ModelErrors, Projection};
use gearforge_core::sim::Controller;
use libfuzzer_sys::fuzz_target;

const FILE: &str = "fuzz.yaml";

fn check_located(stage: &str, errs: &ModelErrors) {
    assert!(!errs.is_empty(), "{stage}: an empty error list");
    for e in errs {
        assert_eq!(e.file, FILE, "{stage}: {e}");
        assert!(e.loc.line > 0, "{stage}: an error without a location: {e}");
        assert!(!e.message.is_empty(), "{stage}: an empty message: {e}");
    }
}

fn step_reference(d: &Design) {
    let n = d.order;
    let mut c = ReferenceController::new(d.clone());
    let inputs: [f64; 9] = [
        0.0,
        1.0,
        -1.0,
        1e300,
        -1e300,
        1.7e308,
        1e-300,
        f64::NAN,
        f64::INFINITY,
    ];
    // One slot at a time, then every measurement at once (which overflows s with finite
    // inputs), then the reference slots at once.
    let steps = inputs.iter().enumerate().flat_map(|(k, a)| {
        let one = (
            (0..=n)
                .map(|i| if i == k % (n + 1) { *a } else { 0.1 })
                .collect::<Vec<f64>>(),
            (0..n)
                .map(|i| if i == k % n { -*a } else { 0.2 })
                .collect::<Vec<f64>>(),
        );
        let all_x = (vec![0.0; n + 1], vec![*a; n]);
        let all_w = (vec![*a; n + 1], vec![0.5; n]);
        [one, all_x, all_w]
    });
    for (w, x) in steps {
        let u = c.step(&w, &x);
        assert!(u.is_finite(), "u = {u} for w = {w:?}, x = {x:?}");
        if d.projection {
            for (r, e) in c.estimates().iter().zip(&d.estimates) {
                assert!(
                    *r >= e.lo && *r <= e.hi,
                    "estimate {} = {r} left its box [{}, {}]",
                    e.name,
                    e.lo,
                    e.hi
                );
            }
        }
    }
}

fn emit(d: &Design, prov: &Provenance) {
    for lang in gearforge_codegen::backends().iter().copied() {
        for p in [Precision::F64, Precision::F32] {
            if let Ok(files) = generate(d, lang, p, prov) {
                for f in &files {
                    assert!(
                        f.contents.ends_with('\n'),
                        "{} has no final newline",
                        f.name
                    );
                }
            }
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let project = match Project::from_bytes(text.as_bytes(), FILE) {
        Ok(p) => p,
        Err(e) => {
            check_located("load", &e.errors);
            return;
        }
    };
    let (m, d) = match project.derivation() {
        Ok(d) => (project.model(), d),
        Err(e) => {
            check_located("derive", &e.errors);
            return;
        }
    };
    let prov = Provenance::new("0.0.0", FILE, data);
    // The model's own design (what the pipeline uses), then both projection overrides.
    for proj in [None, Some(Projection::Auto), Some(Projection::None)] {
        match control::design(m, &d.normal_form, proj) {
            Ok(design) => {
                emit(&design, &prov);
                step_reference(&design);
            }
            Err(e) => check_located("design", &e),
        }
    }
    for name in project.scenario_names() {
        match project.scenario(&name) {
            Ok(mut s) => {
                // At most 20 samples, at most 64 RK4 substeps each.
                let ts = s.cfg.sample_time;
                s.cfg.duration = s.cfg.duration.min(20.0 * ts);
                s.cfg.settle_time = s.cfg.settle_time.min(s.cfg.duration);
                if s.cfg.validate().is_ok_and(|(_, sub)| sub <= 64) {
                    let _ = s.run_reference(1);
                }
            }
            Err(e) => check_located("scenario", &e.errors),
        }
    }
});
