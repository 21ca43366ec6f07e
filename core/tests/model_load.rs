//! Every model in models/ and tests/fixtures/ loads without errors and survives a round trip
//! through `to_yaml`.
#![allow(clippy::unwrap_used)]

use gearforge_core::model::{Plant, load, load_str, to_yaml};
use std::path::{Path, PathBuf};

/// The shipped models and the test fixtures (the keys only a fixture uses round-trip too).
fn model_files() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files: Vec<PathBuf> = ["../models", "../tests/fixtures"]
        .iter()
        .flat_map(|d| std::fs::read_dir(root.join(d)).unwrap())
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "yaml"))
        .collect();
    files.sort();
    files
}

#[test]
fn every_model_loads_and_round_trips() {
    let files = model_files();
    assert!(files.len() >= 4, "{files:?}");
    for path in files {
        let m = load(&path).unwrap_or_else(|e| panic!("{}:\n{e}", path.display()));
        assert_eq!(m.file, path.display().to_string());
        let yaml = to_yaml(&m);
        let back = load_str(&yaml, &m.file).unwrap_or_else(|e| panic!("{e}\n{yaml}"));
        assert_eq!(back, m, "{}:\n{yaml}", path.display());
        // Writing is deterministic and idempotent.
        assert_eq!(to_yaml(&back), yaml);
    }
}

#[test]
fn vcm2012_is_the_paper_example() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/vcm2012.yaml");
    let m = load(&path).unwrap();
    assert_eq!(m.order_hint(), Some(4));
    let Plant::NormalForm(nf) = &m.plant else {
        panic!("not a normal form")
    };
    let tf: Vec<String> = nf.theta_f.iter().map(|e| e.value.to_string()).collect();
    assert_eq!(tf, ["0", "tf2", "tf3", "tf4"]);
    assert!(
        matches!(&m.disturbance, Some(gearforge_core::model::Disturbance::Bound(b)) if b.value == 0.5),
        "{:?}",
        m.disturbance
    );
    let names: Vec<&str> = m.scenarios.keys().map(String::as_str).collect();
    assert_eq!(
        names,
        [
            "paper",
            "paper_time_varying",
            "zero_start",
            "zero_start_projected"
        ]
    );
    assert_eq!(m.scenarios["paper"].initial_state, [0.2, 0.0, 0.0, 0.0]);
    assert_eq!(m.scenarios["paper_time_varying"].truth.len(), 3);
}

#[test]
fn orders_of_the_trains() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models");
    for (file, order) in [
        ("two_wheel.yaml", Some(4)),
        ("three_body.yaml", Some(6)),
        ("two_wheel_equations.yaml", None),
    ] {
        let m = load(&dir.join(file)).unwrap();
        assert_eq!(m.order_hint(), order, "{file}");
    }
}

#[test]
fn missing_file_is_a_located_error() {
    let e = load(Path::new("no/such/model.yaml")).unwrap_err();
    assert_eq!(e.len(), 1);
    assert!(
        e.to_string()
            .starts_with("no/such/model.yaml: cannot read the model file"),
        "{e}"
    );
}
