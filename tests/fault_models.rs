//! Random models through the whole pipeline: random chains of 1-5 bodies coupled by meshes,
//! shafts and rigid meshes, random normal forms, random known and unknown parameters (bad
//! ranges included), random controller sections, and random mutations of the shipped models'
//! text. Every input either yields a design and generated code, or errors that each name the
//! file and a line > 0; nothing panics. Every design that comes out is generated (C and Rust,
//! f32 and f64), its C f64 is compiled through the SIL harness and replayed against the
//! reference controller on a short closed-loop run: bit-identical, and the same closed loop.

mod common;

use gearforge::codegen::Precision;
use gearforge::core::model::ModelErrors;
use gearforge::sil::CLibrary;
use gearforge::verify;
use gearforge::{Project, Stage, StageError};
use proptest::prelude::*;
use proptest::test_runner::TestCaseError;

const FILE: &str = "fault.yaml";

/// Samples of each closed-loop replay.
const SAMPLES: usize = 300;

#[path = "fault_models/random.rs"]
mod random;

use random::*;

// ---------------------------------------------------------------------------------------------
// The pipeline and its checks.

/// What a case came to (for the coverage summary).
#[derive(Debug, PartialEq, Eq, Clone, Copy)]
enum Outcome {
    LoadError,
    DeriveError,
    DesignError,
    /// Designed and generated; the number of closed-loop SIL checks passed.
    Generated(usize),
}

fn located(stage: &str, text: &str, errs: &ModelErrors) -> Result<(), TestCaseError> {
    prop_assert!(!errs.is_empty(), "{stage}: no errors\n{text}");
    let lines = text.lines().count().max(1) as u32;
    for e in errs {
        prop_assert_eq!(&e.file, FILE, "{}: {}", stage, e);
        prop_assert!(
            e.loc.line > 0 && e.loc.column > 0,
            "{stage}: an error without a location: {e}\n{text}"
        );
        // One past the last line is where an end-of-input error may point.
        prop_assert!(
            e.loc.line <= lines + 1,
            "{stage}: line {} beyond the {lines} lines: {e}",
            e.loc.line
        );
        prop_assert!(
            !e.message.is_empty() && !e.message.contains('\n'),
            "{stage}: {e}"
        );
        let shown = e.to_string();
        prop_assert!(
            shown.starts_with(&format!("{FILE}:{}:{}:", e.loc.line, e.loc.column)),
            "{stage}: not file:line:col: {shown}"
        );
    }
    Ok(())
}

/// Generates every language and precision, then compiles the C f64 and replays the closed
/// loop of every scenario that sets up against the reference: bit-identical.
fn sil_check(project: &Project, text: &str) -> Result<usize, TestCaseError> {
    for backend in gearforge::codegen::backends() {
        let precisions = project
            .design()
            .map_or(&common::PRECISIONS[..], common::precisions);
        for &p in precisions {
            let files = gearforge::generate(project, *backend, p);
            prop_assert!(
                files.is_ok(),
                "{backend:?} {p:?}: {:?}\n{text}",
                files.err()
            );
        }
    }
    let mut checked = 0;
    for name in project.scenario_names() {
        let mut setup = match project.scenario(&name) {
            Ok(s) => s,
            Err(e) => {
                located("scenario", text, &e.errors)?;
                continue;
            }
        };
        verify::truncate(&mut setup, SAMPLES);
        let Ok((_, sub)) = setup.cfg.validate() else {
            continue;
        };
        if sub > 50 {
            continue; // a fine integration step: slow, and nothing new for the controller
        }
        let recorded = verify::record(&mut setup);
        let lib = CLibrary::build(&setup.design, Precision::F64, &[]);
        prop_assert!(lib.is_ok(), "{name}: {:?}\n{text}", lib.err());
        let lib = lib.map_err(|e| TestCaseError::fail(e.to_string()))?;
        let mut c = lib.controller();
        let closed = setup.run(&mut c, 1);
        match (recorded, closed) {
            (Ok((rec, want)), Ok(got)) => {
                let out =
                    verify::replay(&mut c, &rec, &|c: &gearforge::sil::CController| c.faults());
                let dev = verify::compare(&out, &rec.out);
                prop_assert_eq!(dev.bit_mismatches, 0, "{}: {:?}\n{}", name, dev, text);
                prop_assert_eq!(dev.fault_mismatches, 0, "{}: {:?}\n{}", name, dev, text);
                prop_assert_eq!(got.diverged_at, want.diverged_at, "{}\n{}", name, text);
                prop_assert_eq!(&got.metrics, &want.metrics, "{}\n{}", name, text);
                prop_assert_eq!(&got.u, &want.u, "{}\n{}", name, text);
                checked += 1;
            }
            (Err(a), Err(b)) => prop_assert_eq!(a, b),
            (a, b) => prop_assert!(
                false,
                "{name}: reference run {:?}, C run {:?}\n{text}",
                a.err(),
                b.err()
            ),
        }
    }
    Ok(checked)
}

fn pipeline(text: &str) -> Result<Outcome, TestCaseError> {
    let failed = |e: StageError| -> Result<Outcome, TestCaseError> {
        let (stage, outcome) = match e.stage {
            Stage::Load => ("load", Outcome::LoadError),
            Stage::Derive => ("derive", Outcome::DeriveError),
            Stage::Design | Stage::Scenario(_) | Stage::NoScenarios => {
                ("design", Outcome::DesignError)
            }
        };
        located(stage, text, &e.errors)?;
        if std::env::var_os("FAULT_MODELS_VERBOSE").is_some() {
            println!("{stage}: {}", e.errors.errors[0]);
        }
        Ok(outcome)
    };
    let project = match Project::from_bytes(text.as_bytes(), FILE) {
        Ok(p) => p,
        Err(e) => return failed(e),
    };
    if let Err(e) = project.design() {
        return failed(e);
    }
    Ok(Outcome::Generated(sil_check(&project, text)?))
}

fn shipped() -> Vec<String> {
    common::model_files()
        .iter()
        .map(|p| std::fs::read_to_string(p).expect("readable model"))
        .collect()
}

#[derive(Clone, Debug)]
enum Case {
    /// The plant, the controller, the reference kind, whether the parameters are cleaned.
    Random(Plant, Controller, u8, bool),
    Mutated(usize, Vec<Mutation>),
}

fn case() -> impl Strategy<Value = Case> {
    prop_oneof![
        3 => (plant(), controller(), 0u8..3, prop::bool::weighted(0.7))
            .prop_map(|(p, c, r, ok)| Case::Random(p, c, r, ok)),
        1 => (0usize..16, prop::collection::vec(mutation(), 1..3))
            .prop_map(|(m, v)| Case::Mutated(m, v)),
    ]
}

fn text_of(case: &Case, models: &[String]) -> String {
    match case {
        Case::Random(p, c, r, ok) => render(p, c, *r, *ok),
        Case::Mutated(k, muts) => {
            let base = &models[k % models.len()];
            // Keep the scenarios short: the SIL check replays each one.
            let base = base.replace("duration: 70", "duration: 0.02");
            let base = base.replace("duration: 100", "duration: 0.02");
            muts.iter().fold(base, |t, m| apply(&t, m))
        }
    }
}

#[test]
fn random_models_give_a_result_or_located_errors_and_pass_sil() {
    let models = shipped();
    let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
        // FAULT_MODELS_CASES=n runs more (outside CI, to hunt for bugs).
        cases: std::env::var("FAULT_MODELS_CASES")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(32),
        // Deterministic: the same cases on every run (a failure prints the case).
        rng_algorithm: proptest::test_runner::RngAlgorithm::ChaCha,
        // FAULT_MODELS_SEED=n picks other cases.
        rng_seed: proptest::test_runner::RngSeed::Fixed(
            std::env::var("FAULT_MODELS_SEED")
                .ok()
                .and_then(|s| s.parse().ok())
                .unwrap_or(7),
        ),
        failure_persistence: None,
        max_shrink_iters: 64,
        ..ProptestConfig::default()
    });
    let outcomes = std::sync::Mutex::new(Vec::new());
    let result = runner.run(&case(), |c| {
        let text = text_of(&c, &models);
        let o = pipeline(&text)?;
        outcomes.lock().expect("lock").push(o);
        Ok(())
    });
    let outcomes = outcomes.into_inner().expect("lock");
    let count = |f: &dyn Fn(&Outcome) -> bool| outcomes.iter().filter(|o| f(o)).count();
    println!(
        "{} cases: {} load errors, {} derive errors, {} design errors, {} generated ({} closed-loop SIL replays)",
        outcomes.len(),
        count(&|o| *o == Outcome::LoadError),
        count(&|o| *o == Outcome::DeriveError),
        count(&|o| *o == Outcome::DesignError),
        count(&|o| matches!(o, Outcome::Generated(_))),
        outcomes
            .iter()
            .map(|o| match o {
                Outcome::Generated(k) => *k,
                _ => 0,
            })
            .sum::<usize>()
    );
    if let Err(e) = result {
        panic!("{e}");
    }
}

#[test]
fn a_valid_random_train_goes_all_the_way() {
    // A fixed case of the generator, so that the SIL path is exercised whatever the seed.
    let p = Param::Known;
    let plant = Plant::Train(
        vec![
            Body {
                inertia: p(0.01),
                damping: Some(p(0.001)),
            },
            Body {
                inertia: p(0.05),
                damping: None,
            },
            Body {
                inertia: p(0.02),
                damping: Some(p(0.01)),
            },
        ],
        vec![
            Coupling::Rigid(p(3.0)),
            Coupling::Shaft(Param::Unknown(200.0, 100.0, 300.0), None),
        ],
        0,
        2,
    );
    let c = Controller {
        pole: -20.0,
        surface_off: 0,
        coefficients: false,
        gain: 1e3,
        function: 1,
        width: 1.0,
        per_coefficient: false,
        gamma: None,
        adapt_gain: 1e-3,
        projection: true,
        sigma: None,
        sample_time: 1e-3,
        limit: Some(10.0),
        bound: 0.1,
    };
    let text = render(&plant, &c, 0, false);
    match pipeline(&text) {
        Ok(Outcome::Generated(1)) => {}
        other => panic!("{other:?}\n{text}"),
    }
}

/// Regression: with a full, non-diagonal adaptation gain, finite inputs whose gradients
/// overflow to +inf and -inf give Gamma g = inf - inf = NaN; the projection sends a NaN to the
/// box's lower bound (`control::project`), so the estimates never leave their boxes, in the
/// reference and in the generated code alike.
#[test]
fn a_full_gain_keeps_the_estimates_in_their_boxes_when_the_gradients_overflow() {
    use gearforge::core::control::ReferenceController;
    use gearforge::core::sim::Controller;
    let yaml = "name: m\ndescription: d\nparameters:\n  a: { nominal: 1, range: [0, 2] }\n  \
                b: { nominal: 1, range: [0, 2] }\nnormal_form: { order: 2, theta_f: [a, b], theta_g: 1 }\n\
                disturbance: { bound: 0.1 }\ncontroller: { surface: { coefficients: [1] }, switching: { gain: 1 }, \
                adaptation: { structure: per_coefficient, gain: [[1, 0.5], [0.5, 1]] }, sample_time: 0.001 }\n";
    let project = Project::from_bytes(yaml.as_bytes(), FILE).expect("loads");
    let design = project.design().expect("designs").clone();
    assert!(design.projection);
    let lib = CLibrary::build(&design, Precision::F64, &[]).expect("build");
    let mut c = lib.controller();
    let mut r = ReferenceController::new(design.clone());
    // s = 1e200 (finite), u = 3e200 (finite), g = x s = (+inf, -inf).
    let (w, x) = ([0.0; 3], [1e200, -2e200]);
    assert!(c.step(&w, &x).is_finite());
    assert!(r.step(&w, &x).is_finite());
    for (j, e) in design.estimates.iter().enumerate() {
        for (who, v) in [("C", c.estimates()[j]), ("reference", r.estimates()[j])] {
            assert!(v >= e.lo && v <= e.hi, "{who}: {} = {v}", e.name);
        }
    }
}
