//! The sampled-data controller interface and a trivial linear controller for tests.

use super::error::{SimError, check_finite};

/// A discrete-time controller of a plant in normal form of order n, run once per sample.
pub trait Controller {
    /// The order n of the normal form it controls.
    fn order(&self) -> usize;
    /// The names of the adapted estimates, in the order of [`estimates`](Controller::estimates)
    /// (e.g. `theta_f1`, `theta_g`); empty for a non-adaptive controller.
    fn estimate_names(&self) -> Vec<String>;
    /// Restores the initial state (initial estimates, zero surface). The simulator calls it once
    /// before the first sample.
    fn reset(&mut self);
    /// One sample: `w` holds n+1 entries (w, w', ..., w^(n)), `x` the n measured normal-form
    /// states (y, y', ..., y^(n-1)); returns the input u, held until the next sample.
    fn step(&mut self, w: &[f64], x: &[f64]) -> f64;
    /// The sliding surface s of the last [`step`](Controller::step).
    fn surface(&self) -> f64;
    /// The current estimates, one per name.
    fn estimates(&self) -> &[f64];
    /// The state (y, y', .., y^(n-1)) the last step's law used, when the controller estimates
    /// it from a sensor; `None` (the default) when it is given the state.
    fn state_estimate(&self) -> Option<&[f64]> {
        None
    }
    /// Moves the frame of the readings between two steps: from the next step on, reading `i`
    /// comes less `shift[i]` and w less `shift[0]`, and the controller moves the angles it
    /// stores likewise (`simulate`'s `origin`: firmware that keeps the angles it hands over
    /// small). The default refuses: a controller given the whole state stores no angle.
    fn rebase(&mut self, shift: &[f64]) -> Result<(), String> {
        Err(format!(
            "this controller stores no angle to move (frame shift {shift:?})"
        ))
    }
}

/// u = -K x + kr w: a static linear state feedback with reference gain (for tests). It has no
/// estimates and its surface is always 0.
///
/// ```
/// use gearforge_core::sim::{Controller, LinearStateFeedback};
/// let mut c = LinearStateFeedback::new(vec![2.0, 3.0], 0.5).unwrap();
/// assert_eq!(c.step(&[4.0, 0.0, 0.0], &[1.0, 1.0]), -3.0);
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct LinearStateFeedback {
    k: Vec<f64>,
    kr: f64,
}

impl LinearStateFeedback {
    /// Gains K (one per state, n = `k.len()` >= 1) and the reference gain kr, all finite.
    pub fn new(k: Vec<f64>, kr: f64) -> Result<Self, SimError> {
        if k.is_empty() {
            return Err(SimError::invalid("k", "at least one gain is needed"));
        }
        for (i, v) in k.iter().enumerate() {
            check_finite(&format!("k[{i}]"), *v)?;
        }
        check_finite("kr", kr)?;
        Ok(LinearStateFeedback { k, kr })
    }

    /// The state gains K.
    pub fn gains(&self) -> &[f64] {
        &self.k
    }

    /// The reference gain kr.
    pub fn reference_gain(&self) -> f64 {
        self.kr
    }
}

impl Controller for LinearStateFeedback {
    fn order(&self) -> usize {
        self.k.len()
    }

    fn estimate_names(&self) -> Vec<String> {
        Vec::new()
    }

    fn reset(&mut self) {}

    fn step(&mut self, w: &[f64], x: &[f64]) -> f64 {
        let mut u = self.kr * w.first().copied().unwrap_or(f64::NAN);
        for (k, xi) in self.k.iter().zip(x) {
            u -= k * xi;
        }
        u
    }

    fn surface(&self) -> f64 {
        0.0
    }

    fn estimates(&self) -> &[f64] {
        &[]
    }
}
