//! The generated C under faults, through the SIL harness, for every shipped model designed with
//! `projection: auto`, in f64 and f32:
//!
//! - a NaN or infinite measurement or reference makes the step return the last good u (0
//!   before the first), raise the input fault flag and leave the estimates and s untouched;
//! - under any input sequence (random huge, tiny, zero, NaN and infinite values) u stays
//!   finite and the estimates stay inside their projection boxes, and the f64 code agrees
//!   with the reference controller bit for bit;
//! - the theta_g denominator cannot vanish: it is clamped to the theta_g interval, which
//!   excludes 0, and driving the estimates to their bounds leaves u finite.

mod common;

use gearforge::codegen::Precision;
use gearforge::codegen::backend::C;
use gearforge::core::control::{
    self, Design, FAULT_NONFINITE_ESTIMATE, FAULT_NONFINITE_INPUT, FAULT_NONFINITE_OUTPUT,
    FAULT_SATURATED, ReferenceController,
};
use gearforge::core::model::{FaultOutput, Projection};
use gearforge::core::sim::Controller;
use gearforge::sil::{CController, CLibrary};
use proptest::prelude::*;
use proptest::test_runner::{TestCaseError, TestRunner};

/// Every shipped model's design with projection forced on.
fn projected() -> Vec<(common::Loaded, Design)> {
    common::models()
        .into_iter()
        .map(|l| {
            let d = control::design(&l.model, &l.derivation.normal_form, Some(Projection::Auto))
                .unwrap_or_else(|e| panic!("{}: {e}", l.name()));
            assert!(d.projection);
            (l, d)
        })
        .collect()
}

/// `v` as the generated code of precision `p` sees it.
fn in_precision(p: Precision, v: f64) -> f64 {
    match p {
        Precision::F64 => v,
        Precision::F32 => f64::from(v as f32),
    }
}

fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// A good closed-loop-like sample k of order n: small smooth values.
fn good(n: usize, k: usize) -> (Vec<f64>, Vec<f64>) {
    let t = k as f64 * 0.01;
    let w = (0..=n).map(|i| (t + i as f64).sin() * 0.5).collect();
    let x = (0..n).map(|i| (t * 0.7 + i as f64).cos() * 0.3).collect();
    (w, x)
}

fn check_in_box(design: &Design, p: Precision, c: &CController) -> Result<(), String> {
    for (r, e) in c.estimates().iter().zip(&design.estimates) {
        let (lo, hi) = (in_precision(p, e.lo), in_precision(p, e.hi));
        if !(*r >= lo && *r <= hi) {
            return Err(format!(
                "{} {}: estimate {} = {r} outside [{lo}, {hi}]",
                design.model,
                p.name(),
                e.name
            ));
        }
    }
    Ok(())
}

/// Both fault outputs of every design: u = 0 (the default) and the last good u (`hold`).
fn both_fault_outputs() -> Vec<(common::Loaded, Design)> {
    projected()
        .into_iter()
        .flat_map(|(l, d)| {
            let hold = Design {
                fault_output: FaultOutput::Hold,
                ..d.clone()
            };
            let l2 = common::load(&l.path);
            [(l, d), (l2, hold)]
        })
        .collect()
}

#[test]
fn a_non_finite_input_outputs_zero_or_the_last_good_u_and_touches_nothing() {
    for (l, design) in both_fault_outputs() {
        assert_eq!(l.design.fault_output, FaultOutput::Zero, "the default");
        let n = design.order;
        for &p in common::precisions(&design) {
            let lib = CLibrary::build(&design, p, &[]).expect("build");
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                // w, then the measurement (the state, or the one sensor reading).
                for slot in 0..n + 1 + design.inputs() {
                    let poison = |w: &mut Vec<f64>, x: &mut Vec<f64>| {
                        if slot <= n {
                            w[slot] = bad;
                        } else {
                            x[slot - n - 1] = bad;
                        }
                    };
                    let what = format!("{} {} slot {slot} = {bad}", l.name(), p.name());
                    // Before the first good step: u = 0, the initial estimates, s = 0.
                    let mut c = lib.controller();
                    let est0 = c.estimates().to_vec();
                    let (mut w, mut x) = good(n, 0);
                    poison(&mut w, &mut x);
                    let u = c.step(&w, &x);
                    assert_eq!(u.to_bits(), 0f64.to_bits(), "{what}");
                    assert_eq!(c.faults(), FAULT_NONFINITE_INPUT, "{what}");
                    assert!(same_bits(c.estimates(), &est0), "{what}");
                    assert_eq!(c.surface().to_bits(), 0f64.to_bits(), "{what}");
                    // After some good steps: 0 or the last good u, untouched estimates and s.
                    let mut last = 0.0;
                    for k in 0..25 {
                        let (w, x) = good(n, k);
                        last = c.step(&w, &x);
                        assert_eq!(c.faults() & FAULT_NONFINITE_INPUT, 0, "{what}");
                    }
                    let est = c.estimates().to_vec();
                    let s = c.surface();
                    let (mut w, mut x) = good(n, 25);
                    poison(&mut w, &mut x);
                    let want = match design.fault_output {
                        FaultOutput::Zero => 0.0,
                        FaultOutput::Hold => last,
                    };
                    assert_ne!(last, 0.0, "{what}: the good steps drive");
                    for _ in 0..3 {
                        let u = c.step(&w, &x);
                        assert_eq!(u.to_bits(), want.to_bits(), "{what}");
                        assert_eq!(c.faults(), FAULT_NONFINITE_INPUT, "{what}");
                        assert!(same_bits(c.estimates(), &est), "{what}");
                        assert_eq!(c.surface().to_bits(), s.to_bits(), "{what}");
                    }
                    // The next good sample clears the flag.
                    let (w, x) = good(n, 26);
                    let u = c.step(&w, &x);
                    assert!(u.is_finite(), "{what}");
                    assert_eq!(c.faults() & FAULT_NONFINITE_INPUT, 0, "{what}");
                }
            }
        }
    }
}

/// One input value: ordinary, huge, tiny, zero or non-finite.
fn value() -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => -10.0..10.0f64,
        2 => prop::sample::select(vec![1e300, -1e300, 1.7e308, -1.7e308, 3e38, -3e38, 1e30, -1e30, 1e15]),
        1 => prop::sample::select(vec![1e-300, -1e-300, 5e-324, 1e-40, 0.0, -0.0]),
        1 => prop::sample::select(vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY]),
    ]
}

/// A sequence of samples; each sample either repeats a value across w and x (so that e
/// stays finite while the gradient overflows) or draws every entry.
fn sequence(n: usize) -> impl Strategy<Value = Vec<(Vec<f64>, Vec<f64>)>> {
    let sample = prop_oneof![
        (
            prop::collection::vec(value(), n + 1),
            prop::collection::vec(value(), n)
        ),
        (value(), -1.0..1.0f64).prop_map(move |(v, d)| (vec![v; n + 1], vec![v + d; n])),
    ];
    prop::collection::vec(sample, 1..60)
}

/// Runs `seq` through the C controller (and, in f64, the reference) and checks the
/// invariants after every step.
fn run_sequence(
    design: &Design,
    p: Precision,
    lib: &CLibrary,
    seq: &[(Vec<f64>, Vec<f64>)],
) -> Result<(), TestCaseError> {
    let mut c = lib.controller();
    let mut r = ReferenceController::new(design.clone());
    let mut last = 0.0f64;
    for (k, (w, x)) in seq.iter().enumerate() {
        let before = c.estimates().to_vec();
        let u = c.step(w, x);
        let f = c.faults();
        let measured = &x[..design.inputs()];
        let nonfinite_in = w
            .iter()
            .chain(measured)
            .any(|v| !in_precision(p, *v).is_finite());
        let at = format!("{} {} sample {k}: w {w:?} x {x:?}", design.model, p.name());
        prop_assert!(u.is_finite(), "{at}: u = {u}");
        prop_assert_eq!(
            f & !(FAULT_NONFINITE_INPUT | FAULT_NONFINITE_OUTPUT | FAULT_SATURATED),
            0,
            "{}",
            at
        );
        // What a faulted sample outputs: 0, or the last u with `fault_output: hold`.
        let faulted = match design.fault_output {
            FaultOutput::Zero => 0.0,
            FaultOutput::Hold => last,
        };
        if nonfinite_in {
            prop_assert_eq!(f, FAULT_NONFINITE_INPUT, "{}", at);
            prop_assert_eq!(u.to_bits(), faulted.to_bits(), "{}", at);
            prop_assert!(same_bits(c.estimates(), &before), "{at}");
        } else if f & FAULT_NONFINITE_OUTPUT != 0 {
            prop_assert_eq!(u.to_bits(), faulted.to_bits(), "{}", at);
            prop_assert!(same_bits(c.estimates(), &before), "{at}");
        }
        if let Some(limit) = design.actuator_limit {
            prop_assert!(u.abs() <= in_precision(p, limit), "{at}: u = {u}");
        }
        check_in_box(design, p, &c).map_err(|e| TestCaseError::fail(format!("{at}: {e}")))?;
        if p == Precision::F64 {
            let ur = r.step(w, x);
            let same = ur == u || ur.to_bits() == u.to_bits();
            prop_assert!(same, "{at}: C u {u}, reference u {ur}");
            prop_assert_eq!(r.faults(), f, "{}", at);
            for (a, b) in c.estimates().iter().zip(r.estimates()) {
                prop_assert!(
                    a == b,
                    "{at}: C estimates {:?}, reference {:?}",
                    c.estimates(),
                    r.estimates()
                );
            }
        }
        last = u;
    }
    Ok(())
}

#[test]
fn estimates_stay_in_their_boxes_under_any_input_sequence() {
    for (l, design) in both_fault_outputs() {
        for &p in common::precisions(&design) {
            let lib = CLibrary::build(&design, p, &[]).expect("build");
            let mut runner = TestRunner::new(ProptestConfig {
                // FAULT_GENERATED_CASES=n runs more (outside CI, to hunt for bugs).
                cases: std::env::var("FAULT_GENERATED_CASES")
                    .ok()
                    .and_then(|s| s.parse().ok())
                    .unwrap_or(64),
                failure_persistence: None,
                rng_algorithm: proptest::test_runner::RngAlgorithm::ChaCha,
                rng_seed: proptest::test_runner::RngSeed::Fixed(
                    std::env::var("FAULT_GENERATED_SEED")
                        .ok()
                        .and_then(|s| s.parse().ok())
                        .unwrap_or(11),
                ),
                ..ProptestConfig::default()
            });
            runner
                .run(&sequence(design.order), |seq| {
                    run_sequence(&design, p, &lib, &seq)
                })
                .unwrap_or_else(|e| panic!("{} {}: {e}", l.name(), p.name()));
        }
    }
}

#[test]
fn the_theta_g_denominator_is_clamped_away_from_zero() {
    for (l, design) in projected() {
        let (lo, hi) = design.g_bounds;
        assert!(
            lo.is_finite() && hi.is_finite() && (lo > 0.0 || hi < 0.0),
            "{}: theta_g bounds [{lo}, {hi}] contain 0",
            l.name()
        );
        // By construction: `den` is clamped to the theta_g interval right before `u = num / den`.
        for &p in common::precisions(&design) {
            let files = l.generate(&C, p);
            let c = &files[1].contents;
            let lines: Vec<&str> = c.lines().map(str::trim).collect();
            let div = lines
                .iter()
                .position(|s| s.ends_with("u = num / den;"))
                .unwrap_or_else(|| panic!("{}: no division\n{c}", l.name()));
            let real = |v: f64| gearforge::codegen::literal(in_precision(p, v), p, &C);
            // The gap plan divides by the input's gain, a known nonzero constant.
            if let Some(plan) = &design.gap_plan {
                assert!(plan.input_gain != 0.0, "{}", l.name());
                assert!(
                    lines.contains(&format!("double den = {};", real(plan.input_gain)).as_str()),
                    "{}: no constant den\n{c}",
                    l.name()
                );
                continue;
            }
            let clamp = lines[div - 1];
            assert!(
                clamp.starts_with(&format!("den = {}_clamp(den, ", l.name()))
                    && clamp.contains(&real(lo))
                    && clamp.contains(&real(hi)),
                "{}: the line before the division is `{clamp}`",
                l.name()
            );
        }
    }
}

#[test]
fn driving_the_estimates_to_their_bounds_leaves_u_finite() {
    for (l, mut design) in projected() {
        // Without an actuator limit, so that a saturated u does not freeze the adaptation.
        design.actuator_limit = None;
        let n = design.order;
        for &p in common::precisions(&design) {
            let lib = CLibrary::build(&design, p, &[]).expect("build");
            let mut hit = vec![false; design.estimates.len()];
            // A constant tracking error of either sign and growing size, for long enough that
            // the gradient pushes each estimate into a bound.
            for sign in [1.0, -1.0] {
                for mag in [1e-2, 1.0, 1e2, 1e4, 1e8] {
                    let mut c = lib.controller();
                    let w = vec![0.0; n + 1];
                    let mut x = vec![0.0; n];
                    for (i, xi) in x.iter_mut().enumerate() {
                        *xi = sign * mag * (1.0 + i as f64);
                    }
                    for k in 0..4000 {
                        // Alternate the rates so that regressors of both signs appear.
                        let mut xk = x.clone();
                        if k % 2 == 1 {
                            for v in xk.iter_mut().skip(1) {
                                *v = -*v;
                            }
                        }
                        let u = c.step(&w, &xk);
                        let at = format!("{} {} sign {sign} mag {mag} k {k}", l.name(), p.name());
                        assert!(u.is_finite(), "{at}: u = {u}");
                        assert_eq!(c.faults() & FAULT_NONFINITE_INPUT, 0, "{at}");
                        check_in_box(&design, p, &c).unwrap_or_else(|e| panic!("{at}: {e}"));
                        for (h, (r, e)) in hit
                            .iter_mut()
                            .zip(c.estimates().iter().zip(&design.estimates))
                        {
                            *h |= *r == in_precision(p, e.lo) || *r == in_precision(p, e.hi);
                        }
                    }
                }
            }
            assert!(
                hit.iter().all(|h| *h),
                "{} {}: not every estimate reached a bound: {:?}",
                l.name(),
                p.name(),
                design
                    .estimates
                    .iter()
                    .map(|e| &e.name)
                    .zip(&hit)
                    .collect::<Vec<_>>()
            );
        }
    }
}

/// Regression (found by the fuzz target): a finite but huge measurement made the adaptation
/// gradient overflow to infinity; the reference controller multiplied it by the zero entries of
/// the diagonal gain (0 * inf = NaN), so every other estimate became NaN and left its box,
/// while the generated code (which omits zero gains) kept them. Now both agree.
#[test]
fn an_overflowing_gradient_keeps_the_reference_estimates_in_their_boxes() {
    let (_, design) = projected()
        .into_iter()
        .find(|(l, _)| l.name() == "vcm2012")
        .expect("vcm2012 is shipped");
    let lib = CLibrary::build(&design, Precision::F64, &[]).expect("build");
    let mut c = lib.controller();
    let mut r = ReferenceController::new(design.clone());
    // The fuzz target's fourth step: w = (0.1, 0.1, 0.1, 1e300, 0.1), x = (-1e300, 0.2, ...)
    // after three ordinary ones; here x2 = 1e200 makes x2 * s overflow while u stays finite.
    let w = [0.1, 0.1, 0.1, 0.1, 0.1];
    let x = [0.2, 1e200, 0.2, 0.2];
    let u = r.step(&w, &x);
    assert!(u.is_finite());
    assert_eq!(u.to_bits(), c.step(&w, &x).to_bits());
    for (j, e) in design.estimates.iter().enumerate() {
        let v = r.estimates()[j];
        assert!(v >= e.lo && v <= e.hi, "{} = {v}", e.name);
        assert_eq!(v.to_bits(), c.estimates()[j].to_bits(), "{}", e.name);
    }
}

/// Regression (found by the proptest above): a finite measurement of 1.7e308 overflowed s to
/// -inf while u stayed finite (sign switching: psi = -1), and the gradient x2 * s = 0 * -inf
/// made the estimates NaN in both the generated code and the reference. An overflowed s is now
/// a `FAULT_NONFINITE_OUTPUT`: the last good u is returned and nothing is updated.
#[test]
fn an_overflowing_surface_is_a_fault_and_updates_nothing() {
    let (_, design) = projected()
        .into_iter()
        .find(|(l, _)| l.name() == "vcm2012")
        .expect("vcm2012 is shipped");
    let w = [0.0; 5];
    let x = [1.7e308, 0.0, 0.0, 0.0];
    for p in common::PRECISIONS {
        let lib = CLibrary::build(&design, p, &[]).expect("build");
        let mut c = lib.controller();
        let est = c.estimates().to_vec();
        // In f32, 1.7e308 is infinite (an input fault): 1.7e38 overflows s there.
        let x = match p {
            Precision::F64 => x,
            Precision::F32 => [1.7e38, 0.0, 0.0, 0.0],
        };
        let u = c.step(&w, &x);
        assert_eq!(u.to_bits(), 0f64.to_bits(), "{}", p.name());
        assert_eq!(c.faults(), FAULT_NONFINITE_OUTPUT, "{}", p.name());
        assert!(same_bits(c.estimates(), &est), "{}", p.name());
    }
    let mut r = ReferenceController::new(design.clone());
    let est = r.estimates().to_vec();
    assert_eq!(r.step(&w, &x).to_bits(), 0f64.to_bits());
    assert_eq!(r.faults(), FAULT_NONFINITE_OUTPUT);
    assert!(same_bits(r.estimates(), &est));
}

/// Without projection, one finite reading large enough to overflow the adaptation gradient
/// (1e20 in f32, 1e160 in f64) leaves the estimates as they were and raises
/// `FAULT_NONFINITE_ESTIMATE`, instead of committing an infinite estimate that would fault
/// every later step; the next good sample is served normally. The f64 code agrees with the
/// reference controller bit for bit through the spike.
#[test]
fn an_overflowing_update_is_not_committed_without_projection() {
    let l = common::models()
        .into_iter()
        .find(|l| l.name() == "vcm2012")
        .expect("vcm2012 is shipped");
    let design = control::design(&l.model, &l.derivation.normal_form, Some(Projection::None))
        .expect("design");
    assert!(!design.projection);
    let n = design.order;
    for p in common::PRECISIONS {
        let spike = match p {
            Precision::F64 => 1e160,
            Precision::F32 => 1e20,
        };
        let lib = CLibrary::build(&design, p, &[]).expect("build");
        let mut c = lib.controller();
        let mut r = ReferenceController::new(design.clone());
        for k in 0..50 {
            let (w, x) = good(n, k);
            c.step(&w, &x);
            r.step(&w, &x);
        }
        let (w, mut x) = good(n, 50);
        x[1] = spike;
        let before = c.estimates().to_vec();
        let u = c.step(&w, &x);
        assert!(u.is_finite(), "{}: u {u}", p.name());
        assert_eq!(c.faults(), FAULT_NONFINITE_ESTIMATE, "{}", p.name());
        assert!(same_bits(c.estimates(), &before), "{}", p.name());
        let (w2, x2) = good(n, 51);
        let u2 = c.step(&w2, &x2);
        assert!(
            u2.is_finite() && c.faults() == 0,
            "{}: u {u2}, faults {}",
            p.name(),
            c.faults()
        );
        assert!(c.estimates().iter().all(|e| e.is_finite()), "{}", p.name());
        if p == Precision::F64 {
            assert_eq!(r.step(&w, &x).to_bits(), u.to_bits());
            assert_eq!(r.faults(), FAULT_NONFINITE_ESTIMATE);
            assert_eq!(r.step(&w2, &x2).to_bits(), u2.to_bits());
            assert!(same_bits(r.estimates(), c.estimates()));
        }
    }
}
