//! `gearforge::controller!` on a shipped model, run in closed loop in the simulator: its
//! expansion is the file `gearforge generate --lang rust` writes (text for text, in both
//! precisions), its every step equals, bit for bit, the reference controller's on the same
//! inputs, and replaying the logged inputs gives the same steps again.
#![deny(warnings)]

mod common;

use common::MAX_SAMPLES;
use gearforge::codegen::Precision;
use gearforge::codegen::backend::Rust;
use gearforge::codegen::macro_support::{MacroOptions, expand};
use gearforge::core::sim::Controller;
use gearforge::core::{control, scenario};
use gearforge::verify;

gearforge::controller!(
    /// The two-wheel controller, from the YAML at compile time.
    pub mod from_macro = "models/two_wheel.yaml"
);
gearforge::controller!(pub mod from_macro_f32 = "models/two_wheel.yaml", precision = f32);

/// One step as the simulator saw it: w, x, and what the controller returned, as bits.
#[derive(Clone, Debug, PartialEq, Eq)]
struct Step {
    w: Vec<u64>,
    x: Vec<u64>,
    u: u64,
    s: u64,
    estimates: Vec<u64>,
    faults: u32,
}

/// Wraps generated module `$m`'s struct `$t` (real type `$r`) as a simulator controller that
/// logs every step.
macro_rules! sim_controller {
    ($wrapper:ident, $m:ident, $t:ident, $r:ty) => {
        #[derive(Debug, Default)]
        struct $wrapper {
            c: $m::$t,
            est: Vec<f64>,
            log: Vec<Step>,
        }

        impl Controller for $wrapper {
            fn order(&self) -> usize {
                $m::ORDER
            }
            fn estimate_names(&self) -> Vec<String> {
                $m::ESTIMATE_NAMES.iter().map(|s| s.to_string()).collect()
            }
            fn reset(&mut self) {
                self.c.reset();
                self.est = self.c.estimates().iter().map(|v| f64::from(*v)).collect();
            }
            fn step(&mut self, w: &[f64], x: &[f64]) -> f64 {
                let mut wr = [0.0 as $r; $m::ORDER + 1];
                let mut xr = [0.0 as $r; $m::ORDER];
                for (d, s) in wr.iter_mut().zip(w) {
                    *d = *s as $r;
                }
                for (d, s) in xr.iter_mut().zip(x) {
                    *d = *s as $r;
                }
                let u = f64::from(self.c.step(&wr, &xr));
                self.est = self.c.estimates().iter().map(|v| f64::from(*v)).collect();
                self.log.push(Step {
                    w: w.iter().map(|v| v.to_bits()).collect(),
                    x: x.iter().map(|v| v.to_bits()).collect(),
                    u: u.to_bits(),
                    s: f64::from(self.c.surface()).to_bits(),
                    estimates: self.est.iter().map(|v| v.to_bits()).collect(),
                    faults: self.c.faults(),
                });
                u
            }
            fn surface(&self) -> f64 {
                f64::from(self.c.surface())
            }
            fn estimates(&self) -> &[f64] {
                &self.est
            }
        }
    };
}

sim_controller!(MacroF64, from_macro, TwoWheelController, f64);
sim_controller!(MacroF32, from_macro_f32, TwoWheelController, f32);

/// Replays logged inputs into `c` (after a reset) and returns its log.
fn replay<C: Controller>(c: &mut C, log: &[Step]) {
    c.reset();
    for s in log {
        let w: Vec<f64> = s.w.iter().map(|b| f64::from_bits(*b)).collect();
        let x: Vec<f64> = s.x.iter().map(|b| f64::from_bits(*b)).collect();
        c.step(&w, &x);
    }
}

fn first_difference(a: &[Step], b: &[Step]) -> Option<usize> {
    a.iter().zip(b).position(|(x, y)| x != y)
}

#[test]
fn macro_expansion_is_the_generated_file_in_both_precisions() {
    let l = common::load(&common::root().join("models/two_wheel.yaml"));
    for p in [Precision::F64, Precision::F32] {
        let opts = MacroOptions::default().with_precision(p);
        let e = expand("models/two_wheel.yaml", &common::root(), &opts).expect("expands");
        let (include, items) = e.source.split_once('\n').unwrap_or_default();
        assert!(
            include.starts_with("const _: &[u8] = include_bytes!("),
            "{include}"
        );
        assert_eq!(
            items,
            l.generate(&Rust, p).remove(0).contents,
            "{}: the macro's module is the generated file",
            p.name()
        );
        assert_eq!(e.struct_name, "TwoWheelController");
    }
}

#[test]
fn macro_controller_equals_the_reference_bit_for_bit_in_closed_loop() {
    let l = common::load(&common::root().join("models/two_wheel.yaml"));
    // Rough sine: backlash and Coulomb friction, so the loop switches and saturates.
    for name in ["sine", "rough_sine", "soft_mesh"] {
        let mut setup = scenario::setup(&l.model, &l.derivation, name).expect("setup");
        assert_eq!(setup.design, l.design, "{name}: the model's own design");
        verify::truncate(&mut setup, MAX_SAMPLES);

        let mut m64 = MacroF64::default();
        let tm = setup.run(&mut m64, 1).expect("macro run");
        assert!(
            m64.log.len() >= MAX_SAMPLES / 2,
            "{name}: {}",
            m64.log.len()
        );
        assert!(tm.diverged_at.is_none(), "{name}: diverged");

        // The same inputs, replayed into a fresh controller: the same outputs.
        let mut again = MacroF64::default();
        replay(&mut again, &m64.log);
        assert_eq!(
            first_difference(&again.log, &m64.log),
            None,
            "{name}: replay"
        );
        // A second closed-loop run: the same steps and the same traces.
        let mut twice = MacroF64::default();
        let t2 = setup.run(&mut twice, 1).expect("second run");
        assert_eq!(twice.log.len(), m64.log.len(), "{name}");
        assert_eq!(tm.u.len(), t2.u.len());
        assert_eq!(first_difference(&twice.log, &m64.log), None, "{name}");
        for (a, b) in tm.u.iter().zip(&t2.u).chain(tm.y.iter().zip(&t2.y)) {
            assert_eq!(a.to_bits(), b.to_bits(), "{name}: traces differ");
        }

        // And against the reference controller (same discrete-time semantics), as the
        // generated-module tests do.
        let mut reference = control::ReferenceController::new(l.design.clone());
        reference.reset();
        for (k, s) in m64.log.iter().enumerate() {
            let w: Vec<f64> = s.w.iter().map(|b| f64::from_bits(*b)).collect();
            let x: Vec<f64> = s.x.iter().map(|b| f64::from_bits(*b)).collect();
            let u = reference.step(&w, &x);
            assert_eq!(
                u.to_bits(),
                s.u,
                "{name}: sample {k} differs from the reference"
            );
        }

        // f32: the macro's f32 controller runs the loop, and replaying its inputs gives its
        // steps again.
        let mut m32 = MacroF32::default();
        setup.run(&mut m32, 1).expect("macro f32 run");
        assert_eq!(m32.log.len(), m64.log.len(), "{name}");
        let mut again32 = MacroF32::default();
        replay(&mut again32, &m32.log);
        assert_eq!(
            first_difference(&again32.log, &m32.log),
            None,
            "{name}: f32"
        );
    }
}

#[test]
fn macro_module_has_the_designed_constants() {
    let l = common::load(&common::root().join("models/two_wheel.yaml"));
    let d = &l.design;
    let names: Vec<&str> = d.estimates.iter().map(|e| e.name.as_str()).collect();
    assert_eq!(from_macro::ORDER, d.order);
    assert_eq!(from_macro_f32::ORDER, d.order);
    assert_eq!(from_macro::ESTIMATES, d.estimates.len());
    assert_eq!(from_macro::ESTIMATE_NAMES, names.as_slice());
    assert_eq!(from_macro_f32::ESTIMATE_NAMES, from_macro::ESTIMATE_NAMES);
    assert_eq!(from_macro::SAMPLE_TIME.to_bits(), d.sample_time.to_bits());
    assert_eq!(
        from_macro_f32::SAMPLE_TIME.to_bits(),
        (d.sample_time as f32).to_bits()
    );
    let initial: Vec<f64> = d.estimates.iter().map(|e| e.initial).collect();
    assert_eq!(
        from_macro::TwoWheelController::new().estimates(),
        initial.as_slice()
    );
    let initial32: Vec<f32> = initial.iter().map(|v| *v as f32).collect();
    assert_eq!(
        from_macro_f32::TwoWheelController::new().estimates(),
        initial32.as_slice()
    );
}
