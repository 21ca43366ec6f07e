//! `gearforge::controller!`: the two-wheel controller generated from models/two_wheel.yaml at
//! compile time, run in closed loop on the physical train in the simulator, next to the
//! reference controller. Run with `cargo run --example macro_closed_loop`.
//!
//! Editing models/two_wheel.yaml rebuilds this example (the expansion `include_bytes!`s it); a
//! broken model is a compile error on the path literal, with the CLI's located message.

use gearforge::core::sim::Controller;

gearforge::controller!(
    /// The controller of models/two_wheel.yaml, in f64 (the default; `precision = f32` too).
    mod two_wheel = "models/two_wheel.yaml"
);

/// The generated controller as a simulator [`Controller`].
#[derive(Debug, Default)]
struct Generated {
    c: two_wheel::TwoWheelController,
    est: [f64; two_wheel::ESTIMATES],
}

impl Controller for Generated {
    fn order(&self) -> usize {
        two_wheel::ORDER
    }
    fn estimate_names(&self) -> Vec<String> {
        two_wheel::ESTIMATE_NAMES.map(str::to_owned).to_vec()
    }
    fn reset(&mut self) {
        self.c.reset();
        self.est = *self.c.estimates();
    }
    fn step(&mut self, w: &[f64], x: &[f64]) -> f64 {
        let w: &[f64; two_wheel::ORDER + 1] = w.try_into().expect("w has n + 1 entries");
        let x: &[f64; two_wheel::ORDER] = x[..two_wheel::ORDER].try_into().expect("n entries");
        let u = self.c.step(w, x);
        self.est = *self.c.estimates();
        u
    }
    fn surface(&self) -> f64 {
        self.c.surface()
    }
    fn estimates(&self) -> &[f64] {
        &self.est
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/two_wheel.yaml");
    let project = gearforge::Project::from_path(&path)?;
    println!(
        "two_wheel: order {}, estimates {:?}, Ts = {} s",
        two_wheel::ORDER,
        two_wheel::ESTIMATE_NAMES,
        two_wheel::SAMPLE_TIME
    );
    println!(
        "{:<12}{:>14}{:>14}{:>14}{:>14}  bit-identical u",
        "scenario", "max|e| macro", "max|e| ref", "max|u| macro", "rms u macro"
    );
    for name in ["sine", "rough_sine", "soft_mesh"] {
        let mut setup = project.scenario(name)?;
        let mut generated = Generated::default();
        let ours = setup.run(&mut generated, 10)?;
        let reference = setup.run_reference(10)?;
        let same = ours.u.len() == reference.u.len()
            && ours
                .u
                .iter()
                .zip(&reference.u)
                .all(|(a, b)| a.to_bits() == b.to_bits());
        println!(
            "{name:<12}{:>14.4e}{:>14.4e}{:>14.4e}{:>14.4e}  {}",
            ours.metrics.max_abs_e,
            reference.metrics.max_abs_e,
            ours.metrics.max_abs_u,
            ours.metrics.rms_u,
            if same { "yes" } else { "no" }
        );
    }
    Ok(())
}
