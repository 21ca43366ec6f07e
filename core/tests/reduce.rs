#![allow(clippy::unwrap_used)]
//! The symbolic reduction against closed forms (PAPER.md section 2), its structure, its
//! determinism, and its refusals.

use gearforge_core::model::{Model, load, load_str};
use gearforge_core::reduce::{Derivation, derive, to_json};
use std::path::Path;

fn model(name: &str) -> Model {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../models")
        .join(name);
    load(&path).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// A deterministic generator of points in (lo, hi).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// theta_f[1..4], theta_g of PAPER.md section 2 in the physical parameters.
fn paper(p: &dyn Fn(&str) -> f64) -> ([f64; 4], f64) {
    let (j1, j2, r1, r2, b1, b2) = (p("J1"), p("J2"), p("r1"), p("r2"), p("b1"), p("b2"));
    let kappa = p("c") * p("delta").cos().powi(2);
    let g = kappa * r1 * r2 / (j1 * j2);
    let f2 = -kappa * (b1 * r2 * r2 + b2 * r1 * r1) / (j1 * j2);
    let f3 = -(kappa * (j1 * r2 * r2 + j2 * r1 * r1) + b1 * b2) / (j1 * j2);
    let f4 = -(b1 / j1 + b2 / j2);
    ([0.0, f2, f3, f4], g)
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * a.abs().max(b.abs()).max(1e-300)
}

fn check_against_paper(d: &Derivation, rename: &dyn Fn(&str) -> String) {
    let mut rng = Lcg(7);
    let names = ["J1", "J2", "r1", "r2", "b1", "b2", "c", "delta"];
    for _ in 0..300 {
        let vals: Vec<f64> = names
            .iter()
            .map(|n| match *n {
                "delta" => rng.next(-1.2, 1.2),
                "b1" | "b2" => rng.next(0.0, 2.0),
                _ => rng.next(0.05, 5.0),
            })
            .collect();
        let p = |s: &str| names.iter().position(|n| *n == s).map(|i| vals[i]);
        let model_value = |s: &str| names.iter().position(|n| rename(n) == s).map(|i| vals[i]);
        let (want_f, want_g) = paper(&|s| p(s).unwrap());
        let (got_f, got_g) = d.normal_form.eval_at(&model_value);
        for k in 0..4 {
            assert!(
                close(got_f[k], want_f[k], 1e-11),
                "theta_f[{}]: {} vs {}",
                k + 1,
                got_f[k],
                want_f[k]
            );
            // The egg-simplified form too.
            let simplified = d.normal_form.theta_f[k].expr.eval(&model_value).unwrap();
            assert!(
                close(simplified, want_f[k], 1e-11),
                "simplified theta_f[{}]",
                k + 1
            );
        }
        assert!(close(got_g, want_g, 1e-12));
        let simplified = d.normal_form.theta_g.expr.eval(&model_value).unwrap();
        assert!(close(simplified, want_g, 1e-12));
    }
}

#[test]
fn two_wheel_train_reproduces_the_paper_closed_forms() {
    let d = derive(&model("two_wheel.yaml")).unwrap();
    assert_eq!(d.normal_form.order, 4);
    check_against_paper(&d, &|s| s.to_owned());
}

#[test]
fn equations_form_reproduces_the_paper_closed_forms() {
    let d = derive(&model("two_wheel_equations.yaml")).unwrap();
    assert_eq!(d.source, "equations");
    check_against_paper(&d, &|s| s.to_owned());
}

/// Evaluates `lhs - rhs` of an equation text at a point; `x''` is read as the symbol `x_dd`.
fn residual(text: &str, coords: &[&str], value: &dyn Fn(&str) -> Option<f64>) -> f64 {
    let mut t = text.to_owned();
    for c in coords {
        t = t.replace(&format!("{c}''"), &format!("{c}_dd"));
        t = t.replace(&format!("{c}'"), &format!("{c}_d"));
    }
    let (l, r) = t.split_once(" = ").unwrap();
    let l = gearforge_core::expr::Expr::parse(l).unwrap();
    let r = gearforge_core::expr::Expr::parse(r).unwrap();
    l.eval(value).unwrap() - r.eval(value).unwrap()
}

#[test]
fn euler_lagrange_equations_of_the_two_wheel_train_are_equation_1() {
    let d = derive(&model("two_wheel.yaml")).unwrap();
    assert_eq!(d.equations.len(), 2);
    let mut rng = Lcg(11);
    for _ in 0..100 {
        let names = [
            "J1",
            "J2",
            "r1",
            "r2",
            "b1",
            "b2",
            "c",
            "delta",
            "wheel1",
            "wheel1_d",
            "wheel1_dd",
            "wheel2",
            "wheel2_d",
            "wheel2_dd",
            "u",
        ];
        let vals: Vec<f64> = names.iter().map(|_| rng.next(0.1, 3.0)).collect();
        let v = |s: &str| names.iter().position(|n| *n == s).map(|i| vals[i]);
        let p = |s: &str| v(s).unwrap();
        let k = p("c") * p("delta").cos().powi(2);
        let (i12, i21) = (p("r2") / p("r1"), p("r1") / p("r2"));
        // (1) with viscous friction M_f = b phi', everything moved to the left.
        let want1 = p("J1") * p("wheel1_dd")
            + k * p("r1").powi(2) * (p("wheel1") - i12 * p("wheel2"))
            + p("b1") * p("wheel1_d")
            - p("u");
        let want2 = p("J2") * p("wheel2_dd")
            + k * p("r2").powi(2) * (p("wheel2") - i21 * p("wheel1"))
            + p("b2") * p("wheel2_d");
        let got1 = residual(&d.equations[0].text, &["wheel1", "wheel2"], &v);
        let got2 = residual(&d.equations[1].text, &["wheel1", "wheel2"], &v);
        assert!(
            close(got1, want1, 1e-12),
            "{} vs {want1}: {}",
            got1,
            d.equations[0].text
        );
        assert!(
            close(got2, want2, 1e-12),
            "{} vs {want2}: {}",
            got2,
            d.equations[1].text
        );
    }
}

#[test]
fn two_wheel_structure_is_one_lumped_unknown() {
    let m = model("two_wheel.yaml");
    let d = derive(&m).unwrap();
    let nf = &d.normal_form;
    assert_eq!(nf.lumped.len(), 1, "{:?}", nf.lumped);
    let kappa = &nf.lumped[0];
    assert_eq!(kappa.name, "kappa");
    // kappa = c cos^2(delta), numerically.
    for (c, delta) in [(1.0e6, 0.35), (7.0e5, 0.31), (1.3e6, 0.39)] {
        let v = kappa
            .expr
            .eval(&|s: &str| match s {
                "c" => Some(c),
                "delta" => Some(delta),
                _ => None,
            })
            .unwrap();
        assert!(close(v, c * delta.cos().powi(2), 1e-14));
    }
    assert!(nf.theta_f[0].is_zero() && nf.theta_f[0].known);
    assert!(!nf.theta_f[1].known && !nf.theta_f[2].known);
    assert!(
        nf.theta_f[3].known,
        "theta_f[4] depends on known parameters only"
    );
    assert!(!nf.theta_g.known);
    assert_eq!(nf.theta_g.sign, Some(1), "theta_g > 0 over the ranges");
    // Every coefficient is affine in kappa with known coefficients: check at nominal.
    for c in nf.theta_f.iter().chain(std::iter::once(&nf.theta_g)) {
        let affine = c.constant.1
            + c.lumped
                .iter()
                .map(|(_, _, k)| k * kappa.nominal)
                .sum::<f64>();
        assert!(
            close(affine, c.nominal, 1e-12),
            "{} vs {}",
            affine,
            c.nominal
        );
    }
    // Intervals enclose sampled values over the ranges; kappa's range is exact.
    let mut rng = Lcg(3);
    for _ in 0..500 {
        let c = rng.next(6.0e5, 1.4e6);
        let delta = rng.next(0.3, 0.4);
        let v = |s: &str| match s {
            "c" => Some(c),
            "delta" => Some(delta),
            other => m.parameters.get(other).map(|p| p.nominal()),
        };
        let (f, g) = nf.eval_at(&v);
        for (k, coef) in nf.theta_f.iter().enumerate() {
            assert!(
                coef.interval.contains(f[k]),
                "theta_f[{}] = {} outside {:?}",
                k + 1,
                f[k],
                coef.interval
            );
        }
        assert!(nf.theta_g.interval.contains(g));
        assert!(kappa.interval.contains(c * delta.cos().powi(2)));
    }
    let lo = 6.0e5 * 0.4f64.cos().powi(2);
    let hi = 1.4e6 * 0.3f64.cos().powi(2);
    assert!(close(kappa.interval.lo(), lo, 1e-12) && close(kappa.interval.hi(), hi, 1e-12));
}

#[test]
fn rigid_mesh_reflects_inertia() {
    // motor =(ratio i)= wheel ~mesh~ load is the two-wheel train with J1 = Jm + Jw/i^2 and
    // r1 = rw/i (phi_wheel = phi_motor / i).
    let yaml = r#"
name: geared
description: "rigid gear stage in front of an elastic mesh"
parameters:
  Jm: { value: 0.5 }
  Jw: { value: 2.0 }
  J2: { value: 3.0 }
  i: { value: 4.0 }
  rw: { value: 0.8 }
  r2: { value: 1.5 }
  b1: { value: 0.1 }
  b2: { value: 0.2 }
  c: { nominal: 10.0, range: [5, 20] }
  delta: { nominal: 0.3, range: [0.2, 0.4] }
train:
  bodies:
    - { name: motor, inertia: Jm, damping: b1 }
    - { name: wheel, inertia: Jw }
    - { name: load, inertia: J2, damping: b2 }
  couplings:
    - { kind: rigid_mesh, from: motor, to: wheel, ratio: i }
    - { kind: mesh, from: wheel, to: load, radii: [rw, r2], stiffness: "c*cos(delta)^2" }
  input: motor
  output: load
disturbance: { bound: 0.1 }
controller:
  surface: { poles: [-2, -2, -2] }
  switching: { gain: 1 }
  adaptation: { gain: 1 }
  sample_time: 0.001
"#;
    let m = load_str(yaml, "geared.yaml").unwrap();
    let d = derive(&m).unwrap();
    assert_eq!(d.normal_form.order, 4);
    let v = |s: &str| m.parameters.get(s).map(|p| p.nominal());
    let (f, g) = d.normal_form.eval_at(&v);
    let p = |s: &str| v(s).unwrap();
    let j1 = p("Jm") + p("Jw") / p("i").powi(2);
    let r1 = p("rw") / p("i");
    let (wf, wg) = paper(&|s| match s {
        "J1" => j1,
        "r1" => r1,
        other => p(other),
    });
    for k in 0..4 {
        assert!(
            close(f[k], wf[k], 1e-12),
            "theta_f[{}]: {} vs {}",
            k + 1,
            f[k],
            wf[k]
        );
    }
    assert!(close(g, wg, 1e-12));
}

#[test]
fn derive_output_is_byte_identical() {
    for name in [
        "two_wheel.yaml",
        "three_body.yaml",
        "vcm2012.yaml",
        "two_wheel_equations.yaml",
    ] {
        let m = model(name);
        let first = to_json(&derive(&m).unwrap());
        let handles: Vec<_> = (0..4)
            .map(|_| {
                let m = m.clone();
                std::thread::spawn(move || to_json(&derive(&m).unwrap()))
            })
            .collect();
        for h in handles {
            assert_eq!(h.join().unwrap(), first, "{name}");
        }
        assert_eq!(
            gearforge_core::reduce::to_text(&derive(&m).unwrap()),
            gearforge_core::reduce::to_text(&derive(&m).unwrap())
        );
    }
}

#[test]
fn json_has_the_documented_schema() {
    let d = derive(&model("two_wheel.yaml")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&to_json(&d)).unwrap();
    assert_eq!(v["model"], "two_wheel");
    assert_eq!(v["order"], 4);
    assert_eq!(v["states"].as_array().unwrap().len(), 4);
    assert_eq!(v["theta_f"].as_array().unwrap().len(), 4);
    assert_eq!(v["theta_g"]["sign"], "+");
    assert_eq!(v["theta_f"][3]["known"], true);
    assert_eq!(v["theta_f"][0]["expr"], "0");
    assert_eq!(v["lumped"][0]["name"], "kappa");
    let iv = v["lumped"][0]["interval"].as_array().unwrap();
    assert!(iv[0].as_f64().unwrap() < iv[1].as_f64().unwrap());
    // The infix text reads back in the expression language and evaluates to the nominal value.
    let m = model("two_wheel.yaml");
    for c in v["theta_f"]
        .as_array()
        .unwrap()
        .iter()
        .chain([&v["theta_g"]])
    {
        let e = gearforge_core::expr::Expr::parse(c["expr"].as_str().unwrap()).unwrap();
        let x = e
            .eval(&|s: &str| m.parameters.get(s).map(|p| p.nominal()))
            .unwrap();
        assert!(close(x, c["nominal"].as_f64().unwrap(), 1e-12));
    }
}

fn three_body_variant(couplings: &str, output: &str) -> String {
    format!(
        r#"
name: variant
description: "three bodies"
parameters:
  J_m: {{ value: 1.0 }}
  J_w: {{ value: 2.0 }}
  J_l: {{ value: 3.0 }}
  r_m: {{ value: 0.5 }}
  r_w: {{ value: 1.0 }}
  k_m: {{ value: 100.0 }}
  k_s: {{ nominal: 50.0, range: [30, 70] }}
  c_s: {{ value: 0.3 }}
train:
  bodies:
    - {{ name: motor, inertia: J_m }}
    - {{ name: wheel, inertia: J_w }}
    - {{ name: load, inertia: J_l }}
  couplings:
{couplings}
  input: motor
  output: {output}
disturbance: {{ bound: 0.1 }}
controller:
  surface: {{ coefficients: [1, 5, 10, 10, 5] }}
  switching: {{ gain: 1 }}
  adaptation: {{ gain: 1 }}
  sample_time: 0.001
"#
    )
}

#[test]
fn a_damped_coupling_derives_with_its_zero_and_the_design_names_it() {
    let yaml = three_body_variant(
        "    - { kind: mesh, from: motor, to: wheel, radii: [r_m, r_w], stiffness: k_m }\n    - { kind: shaft, from: wheel, to: load, stiffness: k_s, damping: c_s }",
        "load",
    );
    let m = load_str(&yaml, "damped.yaml").unwrap();
    let d = derive(&m).unwrap();
    assert_eq!(d.normal_form.order, 6);
    assert_eq!(d.normal_form.relative_degree(), 5);
    let z = &d.normal_form.zeros[0];
    let v = |s: &str| m.parameters.get(s).map(|p| p.nominal()).unwrap();
    assert!(
        close(z.nominal, -v("k_s") / v("c_s"), 1e-12),
        "{}",
        z.nominal
    );
    // Without `controller.zeros`, the design refuses at the damped coupling.
    let e = gearforge_core::control::design(&m, &d.normal_form, None).unwrap_err();
    let e = e.iter().find(|x| x.key == "train.couplings[1]").unwrap();
    assert_eq!(e.loc.line, 20, "{e}");
    assert!(e.message.contains("relative degree is 5 < 6"), "{e}");
    assert!(e.message.contains("shaft wheel -> load"), "{e}");
}

#[test]
fn an_output_inside_an_undamped_chain_is_refused_naming_its_zeros() {
    // Beyond `wheel`, the load on its shaft held at the wheel: J_l s^2 + k_s, whose roots are
    // on the imaginary axis. Kharitonov's test cannot prove them stable (the s coefficient is 0).
    let yaml = three_body_variant(
        "    - { kind: mesh, from: motor, to: wheel, radii: [r_m, r_w], stiffness: k_m }\n    - { kind: shaft, from: wheel, to: load, stiffness: k_s }",
        "wheel",
    );
    let m = load_str(&yaml, "middle.yaml").unwrap();
    let e = derive(&m).unwrap_err();
    let e = e.iter().next().unwrap();
    assert_eq!(e.key, "train.bodies[1]", "{e}");
    for needle in ["beyond it (load)", "cannot be proven", "Kharitonov"] {
        assert!(e.message.contains(needle), "{needle}: {e}");
    }
}

#[test]
fn an_output_inside_a_damped_chain_has_the_zeros_of_the_part_beyond_it() {
    // With the load damped to ground (b_l), the part beyond `wheel` is J_l s^2 + b_l s + k_s
    // (up to sign), Hurwitz for every k_s in the box: y / u = theta_g (that polynomial
    // normalised to 1 at s = 0) / (the denominator), relative degree 4 of 6.
    let yaml = three_body_variant(
        "    - { kind: mesh, from: motor, to: wheel, radii: [r_m, r_w], stiffness: k_m }\n    - { kind: shaft, from: wheel, to: load, stiffness: k_s }",
        "wheel",
    )
    .replace("{ name: load, inertia: J_l }", "{ name: load, inertia: J_l, damping: c_s }");
    let m = load_str(&yaml, "middle.yaml").unwrap();
    let d = derive(&m).unwrap();
    let nf = &d.normal_form;
    assert_eq!(nf.relative_degree(), 4);
    let z = nf.internal.as_ref().unwrap();
    assert_eq!(z.bodies, vec!["load".to_owned()]);
    let v = |s: &str| m.parameters.get(s).map(|p| p.nominal()).unwrap();
    // Coefficients proportional to (k_s, c_s, J_l).
    let a: Vec<f64> = z.coefficients.iter().map(|c| c.1).collect();
    assert_eq!(a.len(), 3);
    let scale = a[2] / v("J_l");
    assert!(
        close(a[0], scale * v("k_s"), 1e-12) && close(a[1], scale * v("c_s"), 1e-12),
        "{a:?}"
    );
}

#[test]
fn a_branching_train_is_refused() {
    let yaml = three_body_variant(
        "    - { kind: mesh, from: motor, to: wheel, radii: [r_m, r_w], stiffness: k_m }\n    - { kind: shaft, from: motor, to: load, stiffness: k_s }",
        "load",
    );
    let m = load_str(&yaml, "branch.yaml").unwrap();
    let e = derive(&m).unwrap_err().to_string();
    assert!(e.contains("branches"), "{e}");
    assert!(e.contains("wheel"), "{e}");
}

fn equations_model(eq1: &str, eq2: &str) -> String {
    format!(
        r#"
name: eqs
description: "equations"
parameters:
  J1: {{ value: 1.0 }}
  J2: {{ value: 2.0 }}
  k: {{ nominal: 5.0, range: [4, 6] }}
  m: {{ nominal: 1.0, range: [-1, 2] }}
equations:
  coordinates: [p1, p2]
  input: u
  output: p2
  equations:
    - "{eq1}"
    - "{eq2}"
disturbance: {{ bound: 0.1 }}
controller:
  surface: {{ poles: [-1, -1, -1] }}
  switching: {{ gain: 1 }}
  adaptation: {{ gain: 1 }}
  sample_time: 0.001
"#
    )
}

#[test]
fn nonlinear_equations_are_refused_naming_the_equation() {
    let yaml = equations_model("J1*p1'' + k*sin(p1 - p2) = u", "J2*p2'' + k*(p2 - p1) = 0");
    let m = load_str(&yaml, "nl.yaml").unwrap();
    let e = derive(&m).unwrap_err();
    let e = e.iter().next().unwrap();
    assert_eq!(e.key, "equations.equations[0]", "{e}");
    assert!(e.message.contains("nonlinear"), "{e}");
    let yaml = equations_model("J1*p1'' + k*(p1 - p2) = u", "J2*p2''*p2 + k*(p2 - p1) = 0");
    let e = derive(&load_str(&yaml, "nl2.yaml").unwrap())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("equations.equations[1]") && e.contains("not linear"),
        "{e}"
    );
    let yaml = equations_model("J1*p1'' + k*(p1 - p2) = u + 1", "J2*p2'' + k*(p2 - p1) = 0");
    let e = derive(&load_str(&yaml, "c.yaml").unwrap())
        .unwrap_err()
        .to_string();
    assert!(e.contains("involves no coordinate"), "{e}");
}

#[test]
fn an_unreachable_output_is_refused() {
    let yaml = equations_model("J1*p1'' + k*p1 = u", "J2*p2'' + k*p2 = 0");
    let e = derive(&load_str(&yaml, "apart.yaml").unwrap())
        .unwrap_err()
        .to_string();
    assert!(e.contains("not reachable from the input"), "{e}");
}

#[test]
fn a_vanishing_leading_coefficient_is_refused() {
    // An inertia whose range contains 0: the highest coefficient is not provably non-zero.
    let yaml = equations_model("m*p1'' + k*(p1 - p2) = u", "J2*p2'' + k*(p2 - p1) = 0");
    let e = derive(&load_str(&yaml, "zero.yaml").unwrap())
        .unwrap_err()
        .to_string();
    assert!(e.contains("equations.equations[0]"), "{e}");
    assert!(e.contains("highest derivative"), "{e}");
    // A massless body is a static relation: the order drops, exactly.
    let yaml = equations_model(
        "(J1 - J1)*p1'' + k*(p1 - p2) = u",
        "J2*p2'' + k*(p2 - p1) = 0",
    );
    let d = derive(&load_str(&yaml, "massless.yaml").unwrap()).unwrap();
    assert_eq!(d.normal_form.order, 2);
    assert_eq!(d.normal_form.theta_g.expr.to_string(), "1/J2");
    // The coupling coefficient k may vanish over its range.
    let yaml = equations_model("J1*p1'' + k*(p1 - p2) = u", "J2*p2'' + k*(p2 - p1) = 0")
        .replace("range: [4, 6]", "range: [-1, 6]");
    let e = derive(&load_str(&yaml, "k0.yaml").unwrap())
        .unwrap_err()
        .to_string();
    assert!(e.contains("not provably non-zero"), "{e}");
}

#[test]
fn intervals_enclose_the_box_and_are_at_most_twice_its_sampled_span() {
    let geared = {
        let s = include_str!("reduce.rs");
        let a = s.find("name: geared\n").unwrap();
        let b = a + s[a..].find("\"#;").unwrap();
        s[a..b].replace(
            "i: { value: 4.0 }",
            "i: { nominal: 4.0, range: [3.5, 4.5] }",
        )
    };
    let mut models: Vec<(String, Model)> = [
        "two_wheel",
        "three_body",
        "gearbox2",
        "robot_joint",
        "conveyor4",
    ]
    .iter()
    .map(|n| (n.to_string(), model(&format!("{n}.yaml"))))
    .collect();
    models.push(("geared".into(), load_str(&geared, "geared.yaml").unwrap()));
    for (name, m) in &models {
        let d = derive(m).unwrap();
        let nf = &d.normal_form;
        // A coefficient that is 0 is known, even over an unknown ratio's denominator.
        for c in nf.theta_f.iter().filter(|c| c.is_zero()) {
            assert!(c.known, "{name}: a zero coefficient marked unknown");
        }
        let unknown: Vec<(&String, f64, f64)> = m
            .parameters
            .iter()
            .filter_map(|(k, p)| {
                let (lo, hi) = p.range();
                (hi > lo).then_some((k, lo, hi))
            })
            .collect();
        let points = 9usize.pow(unknown.len() as u32);
        let mut quantities: Vec<(String, gearforge_core::expr::Interval, Vec<f64>)> = nf
            .theta_f
            .iter()
            .enumerate()
            .filter(|(_, c)| !c.known)
            .map(|(k, c)| (format!("theta_f[{}]", k + 1), c.interval, Vec::new()))
            .chain(
                (!nf.theta_g.known)
                    .then(|| ("theta_g".to_owned(), nf.theta_g.interval, Vec::new())),
            )
            .chain(
                nf.lumped
                    .iter()
                    .map(|l| (l.name.clone(), l.interval, Vec::new())),
            )
            .collect();
        for index in 0..points {
            let value = |s: &str| -> Option<f64> {
                match unknown.iter().position(|u| u.0 == s) {
                    Some(i) => {
                        let (_, lo, hi) = unknown[i];
                        let cell = (index / 9usize.pow(i as u32)) % 9;
                        Some(lo + (hi - lo) * cell as f64 / 8.0)
                    }
                    None => m.parameters.get(s).map(|p| p.nominal()),
                }
            };
            let (f, g) = nf.eval_at(&value);
            let mut q = 0;
            for (k, c) in nf.theta_f.iter().enumerate() {
                if !c.known {
                    quantities[q].2.push(f[k]);
                    q += 1;
                }
            }
            if !nf.theta_g.known {
                quantities[q].2.push(g);
                q += 1;
            }
            for l in &nf.lumped {
                quantities[q].2.push(l.expr.eval(&value).unwrap());
                q += 1;
            }
        }
        for (what, iv, samples) in &quantities {
            let lo = samples.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = samples.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let slack = 1e-9 * lo.abs().max(hi.abs());
            assert!(
                iv.lo() <= lo + slack && iv.hi() >= hi - slack,
                "{name} {what}: [{}, {}] misses the sampled [{lo}, {hi}]",
                iv.lo(),
                iv.hi()
            );
            assert!(
                iv.hi() - iv.lo() <= 2.0 * (hi - lo) + slack,
                "{name} {what}: [{}, {}] is more than twice the sampled [{lo}, {hi}]",
                iv.lo(),
                iv.hi()
            );
        }
    }
}

/// Expressions whose expansion is out of reach are refused quickly with their location, never
/// wrapped around or computed for minutes: nested powers past the exponent limit (their
/// exponents multiply: 64^5 would wrap an i32 to a wrong answer or recurse), and a stiffness
/// whose square needs more term products than the product budget.
#[test]
fn expansions_out_of_reach_are_refused_with_a_location() {
    let base = include_str!("../../models/two_wheel.yaml")
        .replace("parameters:\n", "parameters:\n  one: { value: 1.0 }\n");
    for (stiffness, says) in [
        ("c*(((((one^64)^64)^64)^64)^64)^2", "exponent limit 1024"),
        ("c*(((((one^64)^64)^64)^64)^64)^4", "exponent limit 1024"),
        ("c*(J1+J2+r1+r2+b1+b2)^12", "term products"),
    ] {
        let text = base.replace("\"c*cos(delta)^2\"", &format!("\"{stiffness}\""));
        assert_ne!(text, base);
        let m = gearforge_core::model::load_str(&text, "big.yaml").expect("loads");
        let start = std::time::Instant::now();
        let e = gearforge_core::reduce::derive(&m)
            .expect_err(stiffness)
            .to_string();
        assert!(
            e.contains(says) && e.contains("big.yaml:"),
            "{stiffness}: {e}"
        );
        // Not a timing assertion on the machine: minutes against a budget of about a second.
        assert!(
            start.elapsed().as_secs() < 30,
            "{stiffness} took {:?}",
            start.elapsed()
        );
    }
}
