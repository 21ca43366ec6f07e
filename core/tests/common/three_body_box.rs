//! three_body's encoder models over its parameter box: the shaft's stiffness at nominal and at
//! both ends of its range, on the scenarios with the mesh's backlash and Coulomb friction.

use gearforge_core::model::load_str;
use gearforge_core::reduce::derive;
use gearforge_core::scenario::setup;

/// The shaft stiffness at the box's ends and nominal (N m/rad).
pub const K_S: [f64; 3] = [350.0, 500.0, 650.0];

/// The scenarios run over the box.
pub const SCENARIOS: [&str; 4] = ["coulomb_step", "rough_step", "rough_sine", "sine"];

/// Runs each of [`SCENARIOS`] of the model `src` with the truth at each of [`K_S`] (the design
/// at nominal) and returns (scenario, k_s, max |e| after settling, max |u|, the design's
/// measurement length), after checking that none diverged.
pub fn runs(src: &str) -> Vec<(&'static str, f64, f64, f64, usize)> {
    let m = load_str(src, "three_body.yaml").expect("the model loads");
    let d = derive(&m).expect("the model derives");
    let mut out = Vec::new();
    for name in SCENARIOS {
        let base = setup(&m, &d, name).expect("the scenario sets up");
        assert!(base.design.estimator.is_some(), "{name}");
        for k_s in K_S {
            let truth = std::collections::BTreeMap::from([("k_s".to_owned(), k_s)]);
            let mut s = base.with_truth(&truth).expect("the truth is in the box");
            let t = s.run_reference(1).expect("the scenario runs");
            assert!(t.diverged_at.is_none(), "{name} k_s {k_s}");
            out.push((
                name,
                k_s,
                t.metrics.max_abs_e_after_settle,
                t.metrics.max_abs_u,
                s.design.inputs(),
            ));
        }
    }
    out
}
