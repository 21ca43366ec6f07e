//! The scenarios over two_wheel's parameter box that the output-feedback tests run: a 1 rad sine
//! on the elastic train and a smooth 1 rad step against 5 mN m of Coulomb friction on the
//! motor, each with the truth at the nominal point and at every corner (c, delta).

/// The parameter box's nominal point and its four corners (c, delta).
pub const POINTS: [(f64, f64); 5] = [
    (1.0e6, 0.35),
    (6.0e5, 0.3),
    (6.0e5, 0.4),
    (1.4e6, 0.3),
    (1.4e6, 0.4),
];

/// The `sine<i>` and `step<i>` scenarios at every point, as the lines of a `scenarios:` map.
#[allow(dead_code)] // (a test binary that includes this file for its points alone)
pub fn scenarios() -> String {
    let mut scenarios = String::new();
    for (i, (c, delta)) in POINTS.iter().enumerate() {
        scenarios += &format!(
            "  sine{i}:\n    duration: 5\n    reference: {{ kind: sine, amplitude: 1, frequency: 2 }}\n    plant: physical\n    truth: {{ c: {c}, delta: {delta} }}\n  \
             step{i}:\n    duration: 3\n    step: 1.0e-5\n    reference: {{ kind: smooth_step, amplitude: 1, start: 0.1, rise_time: 0.5 }}\n    plant: physical\n    coulomb: [{{ body: wheel1, torque: 0.005 }}]\n    truth: {{ c: {c}, delta: {delta} }}\n"
        );
    }
    scenarios
}

/// Runs every scenario of the model `yaml` (whose scenarios are [`scenarios`]) with its
/// reference controller and returns (scenario, max |e| after settling, max |u|, the design's
/// measurement length), after checking that each has an estimator and none diverged.
#[allow(dead_code)] // (a test binary that includes this file for its scenarios alone)
pub fn runs(yaml: &str) -> Vec<(String, f64, f64, usize)> {
    let m = gearforge_core::model::load_str(yaml, "enc.yaml").expect("the model loads");
    let d = gearforge_core::reduce::derive(&m).expect("the model derives");
    m.scenarios
        .keys()
        .map(|name| {
            let mut s = gearforge_core::scenario::setup(&m, &d, name).expect("it sets up");
            assert!(s.design.estimator.is_some(), "{name}");
            let t = s.run_reference(1).expect("it runs");
            assert!(t.diverged_at.is_none(), "{name}");
            let m = &t.metrics;
            (
                name.clone(),
                m.max_abs_e_after_settle,
                m.max_abs_u,
                s.design.inputs(),
            )
        })
        .collect()
}
