//! The IR and printers: evaluation order, literals, op counts, prefix checks.

use gearforge_codegen::backend::{C, Rust};
use gearforge_codegen::{
    BinOp, ControllerIr, Expr, Operand, Precision, Printer, check_prefix, literal,
};

fn vcm() -> gearforge_core::control::Design {
    let yaml = include_bytes!("../../models/vcm2012.yaml");
    let p = gearforge_core::Project::from_bytes(yaml, "vcm2012.yaml").expect("load");
    p.design().expect("design").clone()
}

#[test]
fn literals_round_trip() {
    for v in [
        0.1,
        1e-9,
        3e7,
        123456.789,
        5e-324,
        1.7976931348623157e308,
        -2.5,
        0.0,
    ] {
        let s = literal(v, Precision::F64, &C);
        assert_eq!(s.parse::<f64>().expect(&s).to_bits(), v.to_bits(), "{s}");
        let s = literal(v, Precision::F32, &Rust);
        let t = s.trim_end_matches("_f32");
        assert_eq!(t.parse::<f32>().expect(t), v as f32, "{s}");
        let s = literal(v, Precision::F32, &C);
        assert!(s.ends_with('f'));
    }
    assert_eq!(literal(f64::INFINITY, Precision::F64, &C), "HUGE_VAL");
    assert_eq!(
        literal(f64::NEG_INFINITY, Precision::F32, &C),
        "(-HUGE_VALF)"
    );
    assert_eq!(literal(f64::NAN, Precision::F64, &Rust), "f64::NAN");
}

#[test]
fn printing_keeps_the_tree_association() {
    let p = Printer::new(&C, Precision::F64, "m");
    let v = |k| Expr::Op(Operand::X(k));
    let b = |op, a, c| Expr::Bin(op, Box::new(a), Box::new(c));
    // (x0 + x1) + x2  vs  x0 + (x1 + x2)
    assert_eq!(
        p.expr(&b(BinOp::Add, b(BinOp::Add, v(0), v(1)), v(2))),
        "x[0] + x[1] + x[2]"
    );
    assert_eq!(
        p.expr(&b(BinOp::Add, v(0), b(BinOp::Add, v(1), v(2)))),
        "x[0] + (x[1] + x[2])"
    );
    assert_eq!(
        p.expr(&b(BinOp::Sub, v(0), b(BinOp::Sub, v(1), v(2)))),
        "x[0] - (x[1] - x[2])"
    );
    assert_eq!(
        p.expr(&b(BinOp::Mul, b(BinOp::Add, v(0), v(1)), v(2))),
        "(x[0] + x[1]) * x[2]"
    );
    assert_eq!(
        p.expr(&b(BinOp::Div, v(0), b(BinOp::Mul, v(1), v(2)))),
        "x[0] / (x[1] * x[2])"
    );
    assert_eq!(
        p.expr(&Expr::Neg(Box::new(b(BinOp::Mul, v(0), v(1))))),
        "-(x[0] * x[1])"
    );
}

#[test]
fn zero_terms_and_unit_factors_are_dropped() {
    let ir = ControllerIr::new(&vcm(), Precision::F64).expect("ir");
    assert_eq!((ir.n, ir.m), (4, 4));
    let rust = gearforge_codegen::backend("rust").expect("registered");
    let p = Printer::new(rust, Precision::F64, &ir.prefix);
    let text: Vec<String> = ir
        .law
        .iter()
        .chain(&ir.adaptation)
        .map(|a| p.stmt(a))
        .collect();
    let text = text.join("\n");
    // theta_f1 is known 0: x[0] never multiplies; theta_g's regressor row is zero.
    assert!(!text.contains("* x[0]"), "{text}");
    for unit in [" 1.0 *", "(1.0 *", " 0.0 *", "(0.0 *"] {
        assert!(!text.contains(unit), "{unit}: {text}");
    }
    assert!(text.contains("let den = self.rho[3];"), "{text}");
    let c = ir.op_count();
    assert!(c.flops() > 20 && c.flops() < 60, "{c:?}");
    assert_eq!(c.tanh, 0);
}

#[test]
fn prefixes() {
    for ok in ["a", "two_wheel", "vcm2012", "a_1"] {
        assert!(check_prefix(ok).is_ok(), "{ok}");
    }
    for bad in [
        "",
        "A",
        "1a",
        "_a",
        "a-b",
        "int",
        "fn",
        "self",
        "a b",
        &"a".repeat(65),
    ] {
        assert!(check_prefix(bad).is_err(), "{bad}");
    }
}

#[test]
fn a_design_with_sensors_carries_the_estimator() {
    // The step takes the one reading and carries the K-filters, in f32 too when the sensor and
    // the filter allow it; the observer, which runs in simulation only, is refused.
    let yaml = include_str!("../../models/two_wheel.yaml").replace(
        "disturbance:",
        "sensors:\n  - { body: wheel2, kind: encoder, counts_per_rev: 131072 }\n\ndisturbance:",
    );
    let p = gearforge_core::Project::from_bytes(yaml.as_bytes(), "enc.yaml").expect("load");
    let d = p.design().expect("design");
    let ir = ControllerIr::new(d, Precision::F64).expect("f64");
    let est = ir.estimator.as_ref().expect("an estimator");
    assert_eq!((ir.inputs(), est.order), (1, 5));
    // The law reads the estimate, never a measured state entry.
    let printed: Vec<String> = ir
        .law
        .iter()
        .map(|a| Printer::new(&C, Precision::F64, "m").stmt(a))
        .collect();
    assert!(printed.iter().all(|l| !l.contains("x[")), "{printed:?}");
    assert!(printed.iter().any(|l| l.contains("xhat3")), "{printed:?}");
    // A 2^17-count encoder on this order-4 train: the scaled filters hold in f32.
    assert_eq!(
        gearforge_codegen::precisions(d),
        &[Precision::F64, Precision::F32]
    );
    assert!(ControllerIr::new(d, Precision::F32).is_ok());
    // A 2^24-count encoder is finer than an f32 reading within one revolution resolves.
    let fine = yaml.replace("counts_per_rev: 131072", "counts_per_rev: 16777216");
    let p = gearforge_core::Project::from_bytes(fine.as_bytes(), "fine.yaml").expect("load");
    let d = p.design().expect("design");
    assert_eq!(gearforge_codegen::precisions(d), &[Precision::F64]);
    let why = gearforge_codegen::f32_refusal(d).expect("a reason");
    assert!(
        why.contains("needs f64")
            && why.contains("f32 steps of a reading within the default travel"),
        "{why}"
    );
    let e = ControllerIr::new(d, Precision::F32)
        .unwrap_err()
        .to_string();
    assert!(e.contains(&why) && e.contains("--precision f64"), "{e}");
    let observer = yaml.replace(
        "  actuator_limit: 5.0 ",
        "  estimator: { kind: observer }\n  actuator_limit: 5.0 ",
    );
    let p = gearforge_core::Project::from_bytes(observer.as_bytes(), "obs.yaml").expect("load");
    let e = ControllerIr::new(p.design().expect("design"), Precision::F64)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("kind: observer") && e.contains("simulate"),
        "{e}"
    );
}

#[test]
fn a_scale_within_its_travel_is_generated_in_f32() {
    // A 1 um linear scale: 2.1 f32 steps of a position at one revolution, so f64 only by
    // default; its table's travel of 0.3 m, where f32 steps are 2^-25 m, resolves it.
    let yaml = include_str!("../../tests/fixtures/ball_screw.yaml")
        .replace("sample_time: 1.25e-4", "sample_time: 3.125e-5");
    let p = gearforge_core::Project::from_bytes(yaml.as_bytes(), "bs.yaml").expect("load");
    let d = p.design().expect("design");
    assert_eq!(gearforge_codegen::precisions(d), &[Precision::F64]);
    let why = gearforge_codegen::f32_refusal(d).expect("a reason");
    assert!(why.contains("within the default travel, 2 pi"), "{why}");
    let step_at = |x: f32| f64::from(f32::from_bits(x.to_bits() + 1) - x);
    assert!(1e-6 / step_at(std::f32::consts::TAU) < 8.0);
    assert!(1e-6 / step_at(0.3) >= 8.0);
    let travel = yaml.replace("resolution: 1.0e-6 }", "resolution: 1.0e-6, travel: 0.3 }");
    let p = gearforge_core::Project::from_bytes(travel.as_bytes(), "bs.yaml").expect("load");
    let d = p.design().expect("design");
    assert_eq!(
        gearforge_codegen::precisions(d),
        &[Precision::F64, Precision::F32]
    );
    assert!(ControllerIr::new(d, Precision::F32).is_ok());
    // The table is `motion: linear`: the generated comments give its reading in m.
    let provenance = gearforge_codegen::Provenance::new("0", "bs.yaml", travel.as_bytes());
    let files = gearforge_codegen::generate(
        d,
        &gearforge_codegen::backend::C,
        Precision::F32,
        &provenance,
    )
    .expect("generate");
    let header = files
        .iter()
        .find(|f| f.name.ends_with(".h"))
        .expect("a header");
    assert!(
        header.contents.contains("meas[0] = y (m)"),
        "{}",
        header.contents
    );
    // Its rebase speaks of positions on a track, not of turns.
    assert!(
        header.contents.contains("keep the positions it")
            && !header.contents.contains("counts turns"),
        "{}",
        header.contents
    );
    // A travel beyond a revolution is judged there: f64 only.
    let long = yaml.replace("resolution: 1.0e-6 }", "resolution: 1.0e-6, travel: 20 }");
    let p = gearforge_core::Project::from_bytes(long.as_bytes(), "bs.yaml").expect("load");
    let why = gearforge_codegen::f32_refusal(p.design().expect("design")).expect("a reason");
    assert!(why.contains("at the sensor's travel, 20"), "{why}");
}

#[test]
fn an_estimate_held_by_its_box_gets_no_update() {
    // three_body_encoder's design holds k_s at nominal (its box is the point 1): the clamp
    // would give that point back whatever the update, so the IR has no adaptation at all. With
    // the box widened again the update is there.
    let yaml = include_bytes!("../../models/three_body_encoder.yaml");
    let p = gearforge_core::Project::from_bytes(yaml, "three_body_encoder.yaml").expect("load");
    let mut d = p.design().expect("design").clone();
    let e = &d.estimates[0];
    assert_eq!((e.lo, e.hi), (e.initial, e.initial), "{e:?}");
    for precision in [Precision::F64, Precision::F32] {
        let ir = ControllerIr::new(&d, precision).expect("ir");
        assert!(ir.adaptation.is_empty() && ir.commit.is_empty());
    }
    d.estimates[0].hi = 1.3;
    let ir = ControllerIr::new(&d, Precision::F64).expect("ir");
    assert_eq!(ir.commit.len(), 1);
}
