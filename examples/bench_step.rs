//! Step-time figures (a benchmark, not a test): ns per step of the generated C (gcc -O2, f64
//! and f32) and of the reference controller, and the IR's operation count, for two_wheel and
//! vcm2012. Run with `cargo run --release --example bench_step`.
//!
//! Inputs are a recorded-like table: 1000 samples of the model's first scenario, recorded
//! from the reference in closed loop, cycled through 10^7 steps; each figure is the median of
//! 5 runs.

use gearforge::codegen::backend::C;
use gearforge::codegen::{self, ControllerIr, Precision, Provenance};
use gearforge::core::control::{self, ReferenceController};
use gearforge::core::sim::Controller;

use gearforge::verify;
use std::time::Instant;

const STEPS: usize = 10_000_000;
const TABLE: usize = 1000;

/// "median ns (min, max over the runs)".
fn spread(v: &[f64]) -> String {
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    format!(
        "{:.2} ns/step (min {lo:.2}, max {hi:.2} over {} runs)",
        median(v.to_vec()),
        v.len()
    )
}

/// The clock in GHz, from /proc/cpuinfo where it is available.
fn clock_ghz() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/cpuinfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("cpu MHz"))?;
    line.split(':')
        .nth(1)?
        .trim()
        .parse::<f64>()
        .ok()
        .map(|mhz| mhz / 1000.0)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn c_bench(design: &control::Design, p: Precision, rec: &verify::Recording) -> Vec<f64> {
    let prefix = &design.model;
    let real = if p == Precision::F64 {
        "double"
    } else {
        "float"
    };
    let files = codegen::generate(design, &C, p, &Provenance::new("bench", "bench.yaml", b""))
        .expect("generate");
    let dir = tempfile::tempdir().expect("temp dir");
    for f in &files {
        std::fs::write(dir.path().join(&f.name), &f.contents).expect("write");
    }
    let (n, k) = (rec.n, rec.len());
    let mut table = String::new();
    for i in 0..k {
        let row: Vec<String> = rec
            .w(i)
            .iter()
            .chain(rec.x(i))
            .map(|v| format!("{v:?}"))
            .collect();
        table.push_str(&format!("{{{}}},\n", row.join(", ")));
    }
    let src = format!(
        r#"#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>
#include "{prefix}.h"
static const double table[{k}][{cols}] = {{
{table}}};
int main(void)
{{
    static {real} w[{k}][{n1}], x[{k}][{n}];
    int i, j, run;
    for (i = 0; i < {k}; i++) {{
        for (j = 0; j < {n1}; j++) w[i][j] = ({real})table[i][j];
        for (j = 0; j < {n}; j++) x[i][j] = ({real})table[i][{n1} + j];
    }}
    for (run = 0; run < 5; run++) {{
        {prefix}_state st;
        volatile {real} sink = 0;
        struct timespec a, b;
        long s;
        {prefix}_init(&st);
        clock_gettime(CLOCK_MONOTONIC, &a);
        for (s = 0; s < {steps}L; s++) {{
            int r = (int)(s % {k});
            sink = {prefix}_step(&st, w[r], x[r]);
        }}
        clock_gettime(CLOCK_MONOTONIC, &b);
        (void)sink;
        printf("%.3f\n", ((double)(b.tv_sec - a.tv_sec) * 1e9 + (double)(b.tv_nsec - a.tv_nsec)) / {steps}.0);
    }}
    return 0;
}}
"#,
        cols = 2 * n + 1,
        n1 = n + 1,
        steps = STEPS,
    );
    std::fs::write(dir.path().join("bench.c"), src).expect("write");
    gearforge::sil::run_cc(
        dir.path(),
        &[
            "-std=c99",
            "-O2",
            "-o",
            "bench",
            &format!("{prefix}.c"),
            "bench.c",
            "-lm",
        ]
        .map(String::from),
    )
    .expect("compile");
    let out = std::process::Command::new(dir.path().join("bench"))
        .output()
        .expect("run");
    let runs: Vec<f64> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.trim().parse().ok())
        .collect();
    runs
}

fn reference_bench(design: &control::Design, rec: &verify::Recording) -> Vec<f64> {
    let mut runs = Vec::new();
    for _ in 0..5 {
        let mut c = ReferenceController::new(design.clone());
        let mut sink = 0.0;
        let t = Instant::now();
        for s in 0..STEPS {
            let r = s % rec.len();
            sink += c.step(
                std::hint::black_box(rec.w(r)),
                std::hint::black_box(rec.x(r)),
            );
        }
        std::hint::black_box(sink);
        runs.push(t.elapsed().as_nanos() as f64 / STEPS as f64);
    }
    runs
}

fn main() {
    for file in ["models/two_wheel.yaml", "models/vcm2012.yaml"] {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(file);
        let project = gearforge::Project::from_path(&path).expect("load");
        let design = project.design().expect("design").clone();
        let name = project.scenario_names()[0].clone();
        let mut setup = project.scenario(&name).expect("setup");
        setup.design = design.clone();
        verify::truncate(&mut setup, TABLE);
        let (rec, _) = verify::record(&mut setup).expect("run");
        let ops = ControllerIr::new(&design, Precision::F64)
            .expect("ir")
            .op_count();
        println!(
            "{} (scenario {name}): ops/step {} flops (add {}, mul {}, div {}), neg {}, compare {}, tanh {}, finite checks {}",
            project.name(),
            ops.flops(),
            ops.add,
            ops.mul,
            ops.div,
            ops.neg,
            ops.compare,
            ops.tanh,
            ops.finite_checks
        );
        let total = ops.flops() + ops.neg + ops.compare + ops.tanh + ops.finite_checks;
        if let Some(ghz) = clock_ghz() {
            println!(
                "  floor: {total} operations at one per cycle at {ghz:.2} GHz = {:.2} ns/step",
                total as f64 / ghz
            );
        }
        println!(
            "  C f64 (gcc -O2): {}",
            spread(&c_bench(&design, Precision::F64, &rec))
        );
        println!(
            "  C f32 (gcc -O2): {}",
            spread(&c_bench(&design, Precision::F32, &rec))
        );
        println!(
            "  reference (Rust, release): {}",
            spread(&reference_bench(&design, &rec))
        );
    }
}
