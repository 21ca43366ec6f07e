//! Located model errors: `file:line:col: key: message`.

use super::types::Loc;
use std::fmt;
use thiserror::Error;

/// One thing wrong with a model, at a place in its file.
///
/// ```
/// use gearforge_core::model::{Loc, ModelError};
/// let e = ModelError::new("m.yaml", Loc { line: 3, column: 7 }, "train.input", "no body `motor`");
/// assert_eq!(e.to_string(), "m.yaml:3:7: train.input: no body `motor`");
/// ```
#[derive(Clone, Debug, PartialEq, Eq, Error)]
pub struct ModelError {
    /// The model file, as given to the loader.
    pub file: String,
    /// Where in the file (line 0 when there is no location, e.g. the file cannot be read).
    pub loc: Loc,
    /// Dotted key path of the offending node, like `train.couplings[0].radii[1]` (empty when
    /// the YAML is malformed before any key could be read).
    pub key: String,
    /// Lower-case, one line: what is wrong and what would be valid.
    pub message: String,
}

impl ModelError {
    /// An error at a location of a model file (also used by later stages: derivation, design).
    pub fn new(
        file: impl Into<String>,
        loc: Loc,
        key: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        ModelError {
            file: file.into(),
            loc,
            key: key.into(),
            message: message.into(),
        }
    }
}

impl fmt::Display for ModelError {
    /// `file:line:col: key: message`; the location is left out when the line is 0 and the key
    /// when it is empty.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:", self.file)?;
        if self.loc.line > 0 {
            write!(f, "{}:", self.loc)?;
        }
        if !self.key.is_empty() {
            write!(f, " {}:", self.key)?;
        }
        write!(f, " {}", self.message)
    }
}

/// Every error found in a model (validation does not stop at the first).
///
/// ```
/// use gearforge_core::model::load_str;
/// let errs = load_str("name: Bad\n", "m.yaml").unwrap_err();
/// assert!(errs.to_string().starts_with("m.yaml:"));
/// ```
#[derive(Clone, Debug, PartialEq, Eq, Error)]
pub struct ModelErrors {
    /// The errors, in file order.
    pub errors: Vec<ModelError>,
}

impl ModelErrors {
    /// Wraps errors.
    pub fn new(errors: Vec<ModelError>) -> Self {
        ModelErrors { errors }
    }
    /// The number of errors.
    pub fn len(&self) -> usize {
        self.errors.len()
    }
    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.errors.is_empty()
    }
    /// Iterates over the errors.
    pub fn iter(&self) -> std::slice::Iter<'_, ModelError> {
        self.errors.iter()
    }
}

impl From<ModelError> for ModelErrors {
    fn from(e: ModelError) -> Self {
        ModelErrors { errors: vec![e] }
    }
}

impl<'a> IntoIterator for &'a ModelErrors {
    type Item = &'a ModelError;
    type IntoIter = std::slice::Iter<'a, ModelError>;
    fn into_iter(self) -> Self::IntoIter {
        self.errors.iter()
    }
}

impl fmt::Display for ModelErrors {
    /// One error per line, no trailing newline.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, e) in self.errors.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{e}")?;
        }
        Ok(())
    }
}
