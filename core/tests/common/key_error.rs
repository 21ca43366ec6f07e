//! The model errors the key-table tests look for.

use gearforge_core::model::{ModelError, load_str};

/// The error at `key` that loading `text` gives (it must be refused), checked to say `needle`.
pub fn refused_at(text: &str, key: &str, needle: &str) -> ModelError {
    let e = load_str(text, "s.yaml").expect_err("the model is refused");
    let hit = e
        .iter()
        .find(|x| x.key == key)
        .unwrap_or_else(|| panic!("no {key} in {e}"))
        .clone();
    assert!(hit.message.contains(needle), "{hit}");
    hit
}
