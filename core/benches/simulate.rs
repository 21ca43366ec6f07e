//! Simulation speed: the paper scenario end to end (700,000 controller samples), the physical
//! trains, one step of the reference controller, and what a sweep pays per run before it
//! simulates (a full set-up with design against a set-up rebuilt with other true values).
//!
//! `cargo bench -p gearforge-core --bench simulate`

use criterion::{Criterion, criterion_group, criterion_main};
use gearforge_core::control::ReferenceController;
use gearforge_core::model::load;
use gearforge_core::reduce::derive;
use gearforge_core::scenario::setup;
use gearforge_core::sim::Controller;
use std::collections::BTreeMap;
use std::hint::black_box;
use std::path::Path;

fn scenario(c: &mut Criterion, file: &str, name: &str, samples: usize) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../models")
        .join(file);
    let (Ok(m), true) = (load(&path), true) else {
        return;
    };
    let Ok(d) = derive(&m) else { return };
    let Ok(mut s) = setup(&m, &d, name) else {
        return;
    };
    let mut g = c.benchmark_group("scenario");
    g.sample_size(10);
    g.bench_function(format!("{file}/{name}"), |b| {
        b.iter(|| s.run_reference(samples).map(|t| t.metrics.samples))
    });
    g.finish();
}

fn scenarios(c: &mut Criterion) {
    // record_every = 1000: the metrics use every sample, the trace keeps a few.
    scenario(c, "vcm2012.yaml", "paper", 1000);
    scenario(c, "two_wheel.yaml", "sine", 1000);
    scenario(c, "two_wheel.yaml", "rough_sine", 1000);
    scenario(c, "three_body.yaml", "sine", 1000);
}

fn reference_step(c: &mut Criterion) {
    for file in ["vcm2012.yaml", "two_wheel.yaml"] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../models")
            .join(file);
        let Ok(m) = load(&path) else { return };
        let Ok(d) = derive(&m) else { return };
        let Ok(dsg) = gearforge_core::control::design(&m, &d.normal_form, None) else {
            return;
        };
        let n = dsg.order;
        let mut ctrl = ReferenceController::new(dsg);
        let w: Vec<f64> = (0..=n).map(|k| 0.1 * k as f64).collect();
        let x: Vec<f64> = (0..n).map(|k| 0.05 * k as f64 - 0.01).collect();
        c.bench_function(&format!("reference_step/{file}"), |b| {
            b.iter(|| ctrl.step(black_box(&w), black_box(&x)))
        });
    }
}

fn rebuild(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/two_wheel.yaml");
    let Ok(m) = load(&path) else { return };
    let Ok(d) = derive(&m) else { return };
    let Ok(base) = setup(&m, &d, "sine") else {
        return;
    };
    let overrides = BTreeMap::from([("c".to_owned(), 8.0e5), ("delta".to_owned(), 0.32)]);
    let mut g = c.benchmark_group("rebuild");
    g.bench_function("setup/two_wheel.yaml/sine", |b| {
        b.iter(|| setup(black_box(&m), &d, "sine").map(|s| s.x0.len()))
    });
    g.bench_function("with_truth/two_wheel.yaml/sine", |b| {
        b.iter(|| base.with_truth(black_box(&overrides)).map(|s| s.x0.len()))
    });
    g.finish();
}

criterion_group!(benches, scenarios, reference_step, rebuild);
criterion_main!(benches);
