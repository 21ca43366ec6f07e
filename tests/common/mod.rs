//! Helpers shared by the end-to-end tests: the shipped models, their designs and generated code.
#![allow(dead_code)]

use gearforge::Project;
use gearforge::codegen::{self, Backend, GeneratedFile, Precision, Provenance};
use gearforge::core::control::Design;
use gearforge::core::model::Model;
use gearforge::core::reduce::Derivation;
use gearforge::core::scenario::Setup;
use gearforge::verify::Recording;
use std::path::{Path, PathBuf};

/// The workspace root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every models/*.yaml, sorted by file name.
pub fn model_files() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join("models"))
        .expect("models/ exists")
        .map(|e| e.expect("readable entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "yaml"))
        .collect();
    v.sort();
    assert!(!v.is_empty(), "no models in models/");
    v
}

/// A loaded, derived and designed model (the project's stages, copied out for brevity).
pub struct Loaded {
    pub path: PathBuf,
    pub project: Project,
    pub model: Model,
    pub derivation: Derivation,
    pub design: Design,
    pub provenance: Provenance,
}

impl Loaded {
    /// The model's name (its symbol prefix).
    pub fn name(&self) -> &str {
        &self.model.name.value
    }

    /// A fresh set-up of scenario `name`.
    pub fn setup(&self, name: &str) -> Setup {
        self.project
            .scenario(name)
            .unwrap_or_else(|e| panic!("{}: {e}: {:?}", self.path.display(), e.details()))
    }

    /// Generated files with the provenance `gearforge generate models/<file>` prints.
    pub fn generate(&self, lang: &dyn Backend, precision: Precision) -> Vec<GeneratedFile> {
        codegen::generate(&self.design, lang, precision, &self.provenance)
            .unwrap_or_else(|e| panic!("{}: {e}", self.path.display()))
    }
}

/// Loads one model file.
pub fn load(path: &Path) -> Loaded {
    fn fail<T>(path: &Path) -> impl Fn(gearforge::StageError) -> T {
        move |e| panic!("{}: {e}: {:?}", path.display(), e.details())
    }
    let project = Project::from_path(path).unwrap_or_else(fail(path));
    let derivation = project.derivation().unwrap_or_else(fail(path)).clone();
    let design = project.design().unwrap_or_else(fail(path)).clone();
    Loaded {
        path: path.to_owned(),
        provenance: gearforge::provenance(&project),
        model: project.model().clone(),
        derivation,
        design,
        project,
    }
}

/// Every shipped model, loaded.
pub fn models() -> Vec<Loaded> {
    model_files().iter().map(|p| load(p)).collect()
}

/// Both precisions.
pub const PRECISIONS: [Precision; 2] = [Precision::F64, Precision::F32];

/// two_wheel_encoder.yaml, the shipped model with a reference filter, and its filter design.
pub fn encoder_reference_filter() -> (
    Loaded,
    gearforge::core::control::reference_filter::ReferenceFilterDesign,
) {
    let l = load(&root().join("models/two_wheel_encoder.yaml"));
    let rf = l
        .design
        .reference_filter
        .clone()
        .expect("a reference filter");
    (l, rf)
}

/// The set-points the reference-filter tests feed at sample k: rest, a unit step at sample 100,
/// then from sample 8000 a moving set-point (the C driver in sil.rs computes the same).
pub fn set_point(k: usize) -> f64 {
    match k {
        0..100 => 0.0,
        100..8000 => 1.0,
        _ => -0.3 + (k as f64 * 1e-3).sin(),
    }
}

/// The precisions `design` is generated in (f64 alone with an estimator).
pub fn precisions(design: &Design) -> &'static [Precision] {
    codegen::precisions(design)
}

/// The number of samples each replay is cut to, so that the suite stays fast.
pub const MAX_SAMPLES: usize = 20_000;

/// `rec` in a frame that moves every `every` samples by `step` (reading 0) and `1.7 step + 0.01`
/// (a second reading): the readings and w less the frame's origin, the shifts recorded as the
/// simulated firmware records them (`rebase_every`).
pub fn reframed(rec: &Recording, every: usize, step: f64) -> Recording {
    let mut out = rec.clone();
    let (n, nx) = (rec.n, rec.nx);
    let shift: Vec<f64> = (0..nx)
        .map(|i| if i == 0 { step } else { 1.7 * step + 0.01 })
        .collect();
    let mut origin = vec![0.0; nx];
    for k in 0..rec.len() {
        if k > 0 && k % every == 0 {
            out.rebases.push((k, shift.clone()));
            for (o, s) in origin.iter_mut().zip(&shift) {
                *o += s;
            }
        }
        for (x, o) in out.x[k * nx..(k + 1) * nx].iter_mut().zip(&origin) {
            *x -= o;
        }
        out.w[k * (n + 1)] -= origin[0];
    }
    // After the run's own shifts (a scenario with `rebase_every`), in sample order.
    out.rebases.sort_by_key(|(at, _)| *at);
    out
}
