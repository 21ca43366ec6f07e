//! `gearforge::controller!` on a shipped model, run in closed loop in the simulator: its every
//! step equals, bit for bit, the controller of the committed generated file
//! (tests/generated/two_wheel_f64.rs, what `gearforge generate --lang rust` writes) on the same
//! inputs, and its f32 form equals the committed f32 file.
#![deny(warnings)]

mod common;

use common::MAX_SAMPLES;
use gearforge::core::sim::Controller;
use gearforge::core::{control, scenario};
use gearforge::verify;

gearforge::controller!(
    /// The two-wheel controller, from the YAML at compile time.
    pub mod from_macro = "models/two_wheel.yaml"
);
gearforge::controller!(pub mod from_macro_f32 = "models/two_wheel.yaml", precision = f32);

pub mod from_file {
    include!("generated/two_wheel_f64.rs");
}
pub mod from_file_f32 {
    include!("generated/two_wheel_f32.rs");
}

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
sim_controller!(FileF64, from_file, TwoWheelController, f64);
sim_controller!(MacroF32, from_macro_f32, TwoWheelController, f32);
sim_controller!(FileF32, from_file_f32, TwoWheelController, f32);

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
fn macro_controller_equals_the_generated_file_bit_for_bit_in_closed_loop() {
    let l = common::load(&common::root().join("models/two_wheel.yaml"));
    // Rough sine: backlash and Coulomb friction, so the loop switches and saturates.
    for name in ["sine", "rough_sine", "soft_mesh"] {
        let mut setup = scenario::setup(&l.model, &l.derivation, name).expect("setup");
        assert_eq!(setup.design, l.design, "{name}: the model's own design");
        verify::truncate(&mut setup, MAX_SAMPLES);

        let mut m64 = MacroF64::default();
        let mut f64c = FileF64::default();
        let tm = setup.run(&mut m64, 1).expect("macro run");
        let tf = setup.run(&mut f64c, 1).expect("file run");
        assert!(
            m64.log.len() >= MAX_SAMPLES / 2,
            "{name}: {}",
            m64.log.len()
        );
        assert_eq!(m64.log.len(), f64c.log.len(), "{name}");
        assert_eq!(
            first_difference(&m64.log, &f64c.log),
            None,
            "{name}: closed-loop steps differ"
        );
        assert_eq!(tm.u.len(), tf.u.len());
        for (a, b) in tm.u.iter().zip(&tf.u).chain(tm.y.iter().zip(&tf.y)) {
            assert_eq!(a.to_bits(), b.to_bits(), "{name}: traces differ");
        }
        assert!(tm.diverged_at.is_none(), "{name}: diverged");

        // The same inputs, replayed into the file's controller: the same outputs.
        let mut again = FileF64::default();
        replay(&mut again, &m64.log);
        assert_eq!(
            first_difference(&again.log, &m64.log),
            None,
            "{name}: replay"
        );

        // And against the reference controller (same discrete-time semantics), as the
        // generated-file tests do.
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

        // f32: the macro's f32 controller equals the committed f32 file bit for bit.
        let mut m32 = MacroF32::default();
        let mut f32c = FileF32::default();
        setup.run(&mut m32, 1).expect("macro f32 run");
        setup.run(&mut f32c, 1).expect("file f32 run");
        assert_eq!(m32.log.len(), f32c.log.len(), "{name}");
        assert_eq!(first_difference(&m32.log, &f32c.log), None, "{name}: f32");
    }
}

#[test]
fn macro_module_has_the_generated_constants() {
    assert_eq!(from_macro::ORDER, from_file::ORDER);
    assert_eq!(from_macro::ESTIMATES, from_file::ESTIMATES);
    assert_eq!(from_macro::ESTIMATE_NAMES, from_file::ESTIMATE_NAMES);
    assert_eq!(
        from_macro::SAMPLE_TIME.to_bits(),
        from_file::SAMPLE_TIME.to_bits()
    );
    assert_eq!(
        from_macro_f32::SAMPLE_TIME.to_bits(),
        from_file_f32::SAMPLE_TIME.to_bits()
    );
    assert_eq!(
        from_macro::TwoWheelController::new().estimates(),
        from_file::TwoWheelController::new().estimates()
    );
}
