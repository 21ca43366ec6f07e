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

// ---------------------------------------------------------------------------------------------
// Random model structures.

/// A number as YAML: mostly ordinary magnitudes, sometimes an edge case.
fn num() -> impl Strategy<Value = f64> {
    prop_oneof![
        20 => (-3i32..=3, 1u32..=9).prop_map(|(e, m)| f64::from(m) * 10f64.powi(e)),
        1 => prop::sample::select(vec![0.0, -1.0, 1e-300, 1e300, -0.5, 2.5e-7]),
    ]
}

#[derive(Clone, Debug)]
enum Param {
    Known(f64),
    /// nominal, lo, hi: usually lo < nominal < hi, sometimes not.
    Unknown(f64, f64, f64),
}

fn param() -> impl Strategy<Value = Param> {
    prop_oneof![
        3 => num().prop_map(Param::Known),
        1 => (num(), 1u32..=4, 0u32..=29).prop_map(|(nom, spread, bad)| {
            let w = f64::from(spread) * 0.1 * nom.abs();
            match bad {
                0 => Param::Unknown(nom, nom + w, nom - w), // empty range
                1 => Param::Unknown(nom + 2.0 * w + 1.0, nom - w, nom + w), // nominal outside
                2 => Param::Unknown(nom, -nom.abs() - 1.0, nom.abs() + 1.0), // crosses zero
                _ => Param::Unknown(nom, nom - w, nom + w),
            }
        }),
    ]
}

fn yaml_num(x: f64) -> String {
    // `{:?}` of an f64 round-trips and is a valid YAML float (1e-300, 0.001, 2.5).
    format!("{x:?}")
}

/// `p` made valid: a positive ordinary magnitude, a proper range around the nominal.
fn clean(p: &Param) -> Param {
    let fix = |v: f64| {
        let a = v.abs();
        if (1e-4..=1e4).contains(&a) { a } else { 1.0 }
    };
    match p {
        Param::Known(v) => Param::Known(fix(*v)),
        Param::Unknown(n, _, _) => {
            let n = fix(*n);
            Param::Unknown(n, 0.7 * n, 1.3 * n)
        }
    }
}

fn render_param(name: &str, p: &Param, ok: bool) -> String {
    let cleaned;
    let p = if ok {
        cleaned = clean(p);
        &cleaned
    } else {
        p
    };
    match p {
        Param::Known(v) => format!("  {name}: {{ value: {} }}\n", yaml_num(*v)),
        Param::Unknown(n, lo, hi) => format!(
            "  {name}: {{ nominal: {}, range: [{}, {}] }}\n",
            yaml_num(*n),
            yaml_num(*lo),
            yaml_num(*hi)
        ),
    }
}

#[derive(Clone, Debug)]
enum Coupling {
    Mesh(Param, Param, Param),
    Shaft(Param, Option<Param>),
    Rigid(Param),
}

fn coupling() -> impl Strategy<Value = Coupling> {
    prop_oneof![
        (param(), param(), param()).prop_map(|(a, b, k)| Coupling::Mesh(a, b, k)),
        (param(), prop::option::weighted(0.15, param())).prop_map(|(k, d)| Coupling::Shaft(k, d)),
        param().prop_map(Coupling::Rigid),
    ]
}

#[derive(Clone, Debug)]
struct Body {
    inertia: Param,
    damping: Option<Param>,
}

fn body() -> impl Strategy<Value = Body> {
    (param(), prop::option::weighted(0.5, param()))
        .prop_map(|(inertia, damping)| Body { inertia, damping })
}

#[derive(Clone, Debug)]
enum Plant {
    /// Bodies b1..bk in a chain, couplings between neighbours, input and output indices.
    Train(Vec<Body>, Vec<Coupling>, usize, usize),
    /// theta_f (entries: 0, a number or a parameter), theta_g.
    NormalForm(Vec<Option<Param>>, Param),
}

fn plant() -> impl Strategy<Value = Plant> {
    prop_oneof![
        3 => prop_oneof![1 => Just(1usize), 6 => 2usize..=5]
            .prop_flat_map(|k| {
                (
                    prop::collection::vec(body(), k),
                    prop::collection::vec(coupling(), k - 1),
                    prop_oneof![9 => Just(0usize), 1 => 0..k],
                    prop_oneof![9 => Just(k - 1), 1 => 0..k],
                )
            })
            .prop_map(|(b, c, i, o)| Plant::Train(b, c, i, o)),
        1 => (1usize..=4)
            .prop_flat_map(|n| {
                (
                    prop::collection::vec(prop::option::of(param()), n),
                    param(),
                )
            })
            .prop_map(|(f, g)| Plant::NormalForm(f, g)),
    ]
}

#[derive(Clone, Debug)]
struct Controller {
    /// The pole (all poles equal); the surface length is off by `surface_off`.
    pole: f64,
    surface_off: i32,
    coefficients: bool,
    gain: f64,
    function: u8,
    width: f64,
    per_coefficient: bool,
    /// The theta_g gain of per_coefficient adaptation.
    gamma: Option<f64>,
    adapt_gain: f64,
    projection: bool,
    sigma: Option<f64>,
    sample_time: f64,
    limit: Option<f64>,
    bound: f64,
}

fn controller() -> impl Strategy<Value = Controller> {
    (
        (
            prop_oneof![9 => prop::sample::select(vec![-1.0, -5.0, -20.0, -40.0]), 1 => Just(0.5)],
            prop_oneof![9 => Just(0i32), 1 => -1i32..=1],
            prop::bool::weighted(0.2),
            prop_oneof![9 => prop::sample::select(vec![1.0, 10.0, 1e3, 1e6]), 1 => Just(0.01)],
            0u8..3,
            prop_oneof![9 => prop::sample::select(vec![0.05, 1.0, 1e3]), 1 => Just(0.0)],
        ),
        (
            (
                any::<bool>(),
                prop::option::weighted(0.8, prop::sample::select(vec![0.1, 1e-6])),
            ),
            prop::sample::select(vec![1e-9, 1e-3, 1.0, 50.0]),
            prop::bool::weighted(0.7),
            prop::option::weighted(0.2, prop::sample::select(vec![0.0, 0.1, 1.0])),
            prop::sample::select(vec![1e-4, 1e-3, 1e-2]),
            prop::option::weighted(0.4, prop::sample::select(vec![1.0, 10.0, 1e3])),
            prop::sample::select(vec![0.1, 0.5]),
        ),
    )
        .prop_map(
            |(
                (pole, surface_off, coefficients, gain, function, width),
                (
                    (per_coefficient, gamma),
                    adapt_gain,
                    projection,
                    sigma,
                    sample_time,
                    limit,
                    bound,
                ),
            )| Controller {
                pole,
                surface_off,
                coefficients,
                gain,
                function,
                width,
                per_coefficient,
                gamma,
                adapt_gain,
                projection,
                sigma,
                sample_time,
                limit,
                bound,
            },
        )
}

fn binom(n: usize, k: usize) -> f64 {
    (0..k).fold(1.0, |acc, i| acc * (n - i) as f64 / (i + 1) as f64)
}

/// The whole model text.
fn render(plant: &Plant, c: &Controller, ref_kind: u8, ok: bool) -> String {
    let render_param = |name: &str, p: &Param| render_param(name, p, ok);
    let mut params = String::new();
    let mut body = String::new();
    let order = match plant {
        Plant::Train(bodies, couplings, input, output) => {
            body.push_str("train:\n  bodies:\n");
            for (i, b) in bodies.iter().enumerate() {
                params.push_str(&render_param(&format!("J{i}"), &b.inertia));
                let damping = match &b.damping {
                    Some(d) => {
                        params.push_str(&render_param(&format!("b{i}"), d));
                        format!(", damping: b{i}")
                    }
                    None => String::new(),
                };
                body.push_str(&format!("    - {{ name: w{i}, inertia: J{i}{damping} }}\n"));
            }
            body.push_str(if couplings.is_empty() {
                "  couplings: []\n"
            } else {
                "  couplings:\n"
            });
            let mut rigid = 0;
            for (i, cp) in couplings.iter().enumerate() {
                let ends = format!("from: w{i}, to: w{}", i + 1);
                match cp {
                    Coupling::Mesh(a, b, k) => {
                        params.push_str(&render_param(&format!("ra{i}"), a));
                        params.push_str(&render_param(&format!("rb{i}"), b));
                        params.push_str(&render_param(&format!("k{i}"), k));
                        body.push_str(&format!(
                            "    - {{ kind: mesh, {ends}, radii: [ra{i}, rb{i}], stiffness: k{i} }}\n"
                        ));
                    }
                    Coupling::Shaft(k, d) => {
                        params.push_str(&render_param(&format!("k{i}"), k));
                        let damping = match d {
                            Some(d) => {
                                params.push_str(&render_param(&format!("c{i}"), d));
                                format!(", damping: c{i}")
                            }
                            None => String::new(),
                        };
                        body.push_str(&format!(
                            "    - {{ kind: shaft, {ends}, stiffness: k{i}{damping} }}\n"
                        ));
                    }
                    Coupling::Rigid(r) => {
                        rigid += 1;
                        params.push_str(&render_param(&format!("i{i}"), r));
                        body.push_str(&format!(
                            "    - {{ kind: rigid_mesh, {ends}, ratio: i{i} }}\n"
                        ));
                    }
                }
            }
            body.push_str(&format!("  input: w{input}\n  output: w{output}\n"));
            2 * (bodies.len() - rigid)
        }
        Plant::NormalForm(f, g) => {
            let mut terms = Vec::new();
            for (i, t) in f.iter().enumerate() {
                match t {
                    Some(p) => {
                        params.push_str(&render_param(&format!("f{i}"), p));
                        terms.push(format!("f{i}"));
                    }
                    None => terms.push("\"0\"".to_owned()),
                }
            }
            params.push_str(&render_param("g", g));
            body.push_str(&format!(
                "normal_form:\n  order: {}\n  theta_f: [{}]\n  theta_g: g\n",
                f.len(),
                terms.join(", ")
            ));
            f.len()
        }
    };
    let len = (order as i32 - 1 + c.surface_off).max(0) as usize;
    let surface = if c.coefficients {
        // The coefficients of (l - pole)^(n-1): a_k = C(n-1, k) (-pole)^(n-1-k), k < n-1.
        let a: Vec<String> = (0..len)
            .map(|k| yaml_num(binom(len, k) * (-c.pole).powi((len - k) as i32)))
            .collect();
        format!("{{ coefficients: [{}] }}", a.join(", "))
    } else {
        format!("{{ poles: [{}] }}", vec![yaml_num(c.pole); len].join(", "))
    };
    let function = ["sign", "saturation", "tanh"][usize::from(c.function)];
    let width = if c.function == 0 {
        String::new()
    } else {
        format!(", width: {}", yaml_num(c.width))
    };
    let mut adaptation = format!(
        "{{ structure: {}, gain: {}, projection: {}",
        if c.per_coefficient {
            "per_coefficient"
        } else {
            "lumped"
        },
        yaml_num(c.adapt_gain),
        if c.projection { "auto" } else { "none" }
    );
    if let Some(g) = c.gamma.filter(|_| c.per_coefficient) {
        adaptation.push_str(&format!(", gamma: {}", yaml_num(g)));
    }
    if let Some(s) = c.sigma {
        adaptation.push_str(&format!(", sigma: {}", yaml_num(s)));
    }
    adaptation.push_str(" }");
    let limit = c
        .limit
        .map(|l| format!("  actuator_limit: {}\n", yaml_num(l)))
        .unwrap_or_default();
    let reference = match ref_kind {
        0 => "{ kind: sine, amplitude: 1, frequency: 1 }",
        1 => "{ kind: smooth_step, amplitude: 1, rise_time: 0.01 }",
        _ => "{ kind: expression, expr: \"0.5*sin(3*t) + 0.1*t\" }",
    };
    format!(
        "name: fm\ndescription: \"a random model\"\nparameters:\n{params}{body}\
         disturbance: {{ bound: {} }}\n\
         controller:\n  surface: {surface}\n  switching: {{ gain: {}, function: {function}{width} }}\n  \
         adaptation: {adaptation}\n  sample_time: {}\n{limit}\
         scenarios:\n  short:\n    duration: {}\n    reference: {reference}\n",
        yaml_num(c.bound),
        yaml_num(c.gain),
        yaml_num(c.sample_time),
        yaml_num(c.sample_time * SAMPLES as f64),
    )
}

// ---------------------------------------------------------------------------------------------
// Mutations of the shipped models.

#[derive(Clone, Debug)]
enum Mutation {
    /// Replace the k-th number (mod the count) with this text.
    Number(usize, &'static str),
    DeleteLine(usize),
    DuplicateLine(usize),
    SwapLines(usize, usize),
    /// Insert text at a byte offset (mod the length, moved back to a char boundary).
    Insert(usize, String),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        4 => (
            any::<usize>(),
            prop::sample::select(vec![
                "0", "-1", "1.0e300", "1.0e-300", ".nan", "-.inf", "2", "0.5", "-0.0", "1e9", "7"
            ])
        )
            .prop_map(|(k, s)| Mutation::Number(k, s)),
        1 => any::<usize>().prop_map(Mutation::DeleteLine),
        1 => any::<usize>().prop_map(Mutation::DuplicateLine),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Mutation::SwapLines(a, b)),
        1 => (any::<usize>(), "[ -~\\n]{1,6}").prop_map(|(at, s)| Mutation::Insert(at, s)),
    ]
}

fn apply(text: &str, m: &Mutation) -> String {
    let mut lines: Vec<&str> = text.lines().collect();
    let nl = lines.len().max(1);
    match m {
        Mutation::Number(k, to) => {
            // Numbers outside comments, strings and names: a digit run not preceded by a
            // letter, `_` or another number character.
            let bytes = text.as_bytes();
            let mut spans = Vec::new();
            let mut i = 0;
            while i < bytes.len() {
                let prev_ok = i == 0
                    || !(bytes[i - 1].is_ascii_alphanumeric()
                        || bytes[i - 1] == b'_'
                        || bytes[i - 1] == b'.');
                if bytes[i].is_ascii_digit() && prev_ok {
                    let start = i;
                    while i < bytes.len()
                        && (bytes[i].is_ascii_digit()
                            || matches!(bytes[i], b'.' | b'e' | b'E')
                            || ((bytes[i] == b'-' || bytes[i] == b'+')
                                && matches!(bytes[i - 1], b'e' | b'E')))
                    {
                        i += 1;
                    }
                    spans.push((start, i));
                } else {
                    i += 1;
                }
            }
            if spans.is_empty() {
                return text.to_owned();
            }
            let (a, b) = spans[k % spans.len()];
            format!("{}{to}{}", &text[..a], &text[b..])
        }
        Mutation::DeleteLine(k) => {
            lines.remove(k % nl);
            lines.join("\n") + "\n"
        }
        Mutation::DuplicateLine(k) => {
            let l = lines[k % nl];
            lines.insert(k % nl, l);
            lines.join("\n") + "\n"
        }
        Mutation::SwapLines(a, b) => {
            lines.swap(a % nl, b % nl);
            lines.join("\n") + "\n"
        }
        Mutation::Insert(at, s) => {
            let mut at = at % (text.len() + 1);
            while !text.is_char_boundary(at) {
                at -= 1;
            }
            format!("{}{s}{}", &text[..at], &text[at..])
        }
    }
}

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
        for p in common::PRECISIONS {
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
            Stage::Design | Stage::Scenario(_) => ("design", Outcome::DesignError),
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
