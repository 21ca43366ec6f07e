//! One step of the generated Rust controllers (through `gearforge::controller!`),
//! next to the reference controller in core, on the same inputs.
//!
//! `cargo bench --bench generated_step`

use criterion::{Criterion, criterion_group, criterion_main};
use gearforge::core::control::ReferenceController;
use gearforge::core::sim::Controller;
use std::hint::black_box;
use std::path::Path;

gearforge::controller!(
    #[allow(dead_code, clippy::all)]
    mod two_wheel_f64 = "models/two_wheel.yaml"
);
gearforge::controller!(
    #[allow(dead_code, clippy::all)]
    mod vcm2012_f64 = "models/vcm2012.yaml"
);

fn reference(file: &str) -> ReferenceController {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("models")
        .join(file);
    let project = gearforge::Project::from_path(&path).expect("model");
    ReferenceController::new(project.design().expect("design").clone())
}

/// Inputs that keep every branch of the law busy: a slowly varying reference and state.
fn inputs(k: usize) -> ([f64; 5], [f64; 4]) {
    let t = k as f64 * 1e-3;
    (
        [t.sin(), t.cos(), -t.sin(), -t.cos(), t.sin()],
        [0.9 * t.sin(), 0.9 * t.cos(), -0.8 * t.sin(), -0.7 * t.cos()],
    )
}

fn steps(c: &mut Criterion) {
    let table: Vec<_> = (0..1024).map(inputs).collect();
    let mut g = c.benchmark_group("step");
    let mut k = 0usize;
    let mut gen_tw = two_wheel_f64::TwoWheelController::new();
    g.bench_function("generated_rust/two_wheel_f64", |b| {
        b.iter(|| {
            k = (k + 1) & 1023;
            gen_tw.step(black_box(&table[k].0), black_box(&table[k].1))
        })
    });
    let mut gen_vcm = vcm2012_f64::Vcm2012Controller::new();
    g.bench_function("generated_rust/vcm2012_f64", |b| {
        b.iter(|| {
            k = (k + 1) & 1023;
            gen_vcm.step(black_box(&table[k].0), black_box(&table[k].1))
        })
    });
    for file in ["two_wheel.yaml", "vcm2012.yaml"] {
        let mut r = reference(file);
        g.bench_function(format!("reference/{file}"), |b| {
            b.iter(|| {
                k = (k + 1) & 1023;
                r.step(black_box(&table[k].0), black_box(&table[k].1))
            })
        });
    }
    g.finish();
}

criterion_group!(benches, steps);
criterion_main!(benches);
