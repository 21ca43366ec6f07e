//! The whole pipeline as a library: load, derive, design, simulate and verify a model.
//! `cargo run --example pipeline [models/two_wheel.yaml]`
fn main() -> Result<(), gearforge::Error> {
    let path = std::env::args()
        .nth(1)
        .unwrap_or("models/two_wheel.yaml".into());
    let project = gearforge::Project::from_path(&path)?;
    println!("{}", gearforge::check(&project)?);
    for name in project.scenario_names() {
        let trace = project.scenario(&name)?.run_reference(100);
        let e = trace.map_or(f64::NAN, |t| t.metrics.max_abs_e_after_settle);
        println!("{name}: max|e| after settling {e:.3e} rad");
    }
    let verdict = gearforge::verify::verify(&project, None)?;
    println!(
        "verification: {}",
        if verdict.passed() { "ok" } else { "FAILED" }
    );
    Ok(())
}
