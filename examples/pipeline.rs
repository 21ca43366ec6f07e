//! The whole pipeline as a library: load, derive, design, simulate and verify a model.
//! `cargo run --example pipeline [models/two_wheel.yaml]`
fn main() -> Result<(), gearforge::Error> {
    let path = std::env::args()
        .nth(1)
        .unwrap_or("models/two_wheel.yaml".into());
    let project = gearforge::Project::from_path(&path)?; // load and validate
    println!("{}", gearforge::check(&project)?); // derive, design, every stage's checks
    for name in project.scenario_names() {
        let (setup, trace) = gearforge::simulate(&project, &name, None)?; // closed loop
        println!("{name}: {}", setup.judge(&trace)); // judged by the scenario's `expect:`
    }
    let verdict = gearforge::verify::verify(&project, None)?; // generated C vs reference
    println!("{verdict}");
    Ok(())
}
