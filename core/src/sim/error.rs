use thiserror::Error;

/// Why a simulation could not be set up or run.
///
/// A run that diverges is not an error: it returns a [`Trace`](super::Trace) with
/// [`diverged_at`](super::Trace::diverged_at) set.
#[derive(Clone, Debug, PartialEq, Error)]
pub enum SimError {
    /// A scalar parameter is out of its admissible range (non-finite, negative, zero, ...).
    #[error("invalid {name}: {reason}")]
    InvalidParameter {
        /// The parameter, e.g. `sample_time` or `inertia[1]`.
        name: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A vector has the wrong length.
    #[error("{what} has length {found}, expected {expected}")]
    DimensionMismatch {
        /// The vector, e.g. `initial state`.
        what: String,
        /// The length required.
        expected: usize,
        /// The length given.
        found: usize,
    },
    /// An index (a coordinate of a physical train) is out of range.
    #[error("{what} index {index} is out of range for {len} coordinates")]
    IndexOutOfRange {
        /// The index, e.g. `output` or `links[0].b`.
        what: String,
        /// The index given.
        index: usize,
        /// The number of coordinates.
        len: usize,
    },
    /// The plant and the controller disagree on the order n of the normal form.
    #[error("controller order {controller} does not match plant order {plant}")]
    OrderMismatch {
        /// The plant's order.
        plant: usize,
        /// The controller's order.
        controller: usize,
    },
    /// The integration step does not divide the sample time.
    #[error("integration step {step:?} does not divide sample time {sample_time:?}")]
    StepNotDivisor {
        /// The sample time.
        sample_time: f64,
        /// The integration step.
        step: f64,
    },
    /// The reference cannot supply w and its first n derivatives.
    #[error("reference supplies {available} values (w and derivatives), {needed} are needed")]
    ReferenceTooShort {
        /// n + 1.
        needed: usize,
        /// What the reference supplies.
        available: usize,
    },
    /// The controller returned a different number of estimates than it has names for.
    #[error("controller returned {found} estimates for {expected} estimate names")]
    EstimateCount {
        /// The number of names.
        expected: usize,
        /// The number of values returned by `estimates()`.
        found: usize,
    },
    /// The mass matrix of a linear plant has no inverse.
    #[error("the mass matrix is singular at these parameter values")]
    SingularMass,
    /// The run would take more samples than [`MAX_SAMPLES`](super::MAX_SAMPLES).
    #[error("{samples} samples requested, at most {max} are allowed")]
    TooManySamples {
        /// round(duration / sample_time).
        samples: f64,
        /// The limit.
        max: usize,
    },
    /// The run would take more integration steps than [`MAX_STEPS`](super::MAX_STEPS).
    #[error(
        "{steps:e} integration steps requested (samples x substeps), at most {max:e} are allowed"
    )]
    TooManySteps {
        /// round(duration / sample_time) x round(sample_time / step).
        steps: f64,
        /// The limit.
        max: f64,
    },
}

impl SimError {
    pub(crate) fn invalid(name: impl Into<String>, reason: impl Into<String>) -> Self {
        SimError::InvalidParameter {
            name: name.into(),
            reason: reason.into(),
        }
    }

    pub(crate) fn dims(what: impl Into<String>, expected: usize, found: usize) -> Self {
        SimError::DimensionMismatch {
            what: what.into(),
            expected,
            found,
        }
    }
}

/// `Ok(())` if `v` is finite, else an [`SimError::InvalidParameter`].
pub(crate) fn check_finite(name: &str, v: f64) -> Result<(), SimError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(SimError::invalid(name, format!("{v:?} is not finite")))
    }
}

/// `Ok(())` if `v` is finite and `>= 0`.
pub(crate) fn check_nonneg(name: &str, v: f64) -> Result<(), SimError> {
    check_finite(name, v)?;
    if v >= 0.0 {
        Ok(())
    } else {
        Err(SimError::invalid(name, format!("{v:?} is negative")))
    }
}

/// `Ok(())` if `v` is finite and `> 0`.
pub(crate) fn check_positive(name: &str, v: f64) -> Result<(), SimError> {
    check_finite(name, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(SimError::invalid(name, format!("{v:?} is not positive")))
    }
}
