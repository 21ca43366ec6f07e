//! Derivation speed: every shipped model, and chains of 2, 3, 4, 6, 8 bodies.
//!
//! `cargo bench -p gearforge-core --bench derive`

use criterion::{Criterion, criterion_group, criterion_main};
use gearforge_core::model::load_str;
use gearforge_core::reduce::derive;
use std::hint::black_box;

#[path = "../tests/common/chain.rs"]
mod chain;
use chain::chain_yaml;

fn models(c: &mut Criterion) {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../models");
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "yaml"))
        .collect();
    files.sort();
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap_or_default();
        let name = f
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let Ok(m) = load_str(&text, &name) else {
            continue;
        };
        c.bench_function(&format!("load/{name}"), |b| {
            b.iter(|| load_str(black_box(&text), "m"))
        });
        c.bench_function(&format!("derive/{name}"), |b| {
            b.iter(|| derive(black_box(&m)))
        });
    }
}

fn chains(c: &mut Criterion) {
    let mut g = c.benchmark_group("derive_chain");
    g.sample_size(10);
    for n in [2, 3, 4, 6, 8] {
        let m = match load_str(&chain_yaml(n), "chain") {
            Ok(m) => m,
            Err(e) => panic!("chain {n}: {e}"),
        };
        g.bench_function(format!("{n}_bodies"), |b| b.iter(|| derive(black_box(&m))));
    }
    g.finish();
}

criterion_group!(benches, models, chains);
criterion_main!(benches);
