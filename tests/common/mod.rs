//! Helpers shared by the end-to-end tests: the shipped models, their designs and generated code.
#![allow(dead_code)]

use gearforge::codegen::{self, GeneratedFile, Lang, Precision, Provenance};
use gearforge::core::control::{self, Design};
use gearforge::core::model::{self, Model};
use gearforge::core::reduce::{self, Derivation};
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

/// A loaded, derived and designed model.
pub struct Loaded {
    pub path: PathBuf,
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

    /// Generated files with the provenance `gearforge generate models/<file>` prints.
    pub fn generate(&self, lang: Lang, precision: Precision) -> Vec<GeneratedFile> {
        codegen::generate(&self.design, lang, precision, &self.provenance)
            .unwrap_or_else(|e| panic!("{}: {e}", self.path.display()))
    }
}

/// Loads one model file.
pub fn load(path: &Path) -> Loaded {
    let model = model::load(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let derivation = reduce::derive(&model).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let design = control::design(&model, &derivation.normal_form, None)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let yaml = std::fs::read(path).expect("model readable");
    let provenance = Provenance::new(
        env!("CARGO_PKG_VERSION"),
        &path.display().to_string(),
        &yaml,
    );
    Loaded {
        path: path.to_owned(),
        model,
        derivation,
        design,
        provenance,
    }
}

/// Every shipped model, loaded.
pub fn models() -> Vec<Loaded> {
    model_files().iter().map(|p| load(p)).collect()
}

/// Both precisions.
pub const PRECISIONS: [Precision; 2] = [Precision::F64, Precision::F32];

/// The number of samples each replay is cut to, so that the suite stays fast.
pub const MAX_SAMPLES: usize = 20_000;
