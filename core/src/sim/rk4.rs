//! The classic fixed-step fourth-order Runge-Kutta integrator.

use super::error::{SimError, check_finite};
use super::plant::Plant;

/// Classic fixed-step RK4 for any [`Plant`], with u and d held constant over the step.
///
/// Owns its stage buffers, so stepping does not allocate. The global error is O(h^4).
///
/// ```
/// use gearforge_core::sim::{Coef, NormalFormPlant, Rk4};
/// // x' = -x, x(0) = 1
/// let p = NormalFormPlant::new(vec![Coef::Const(-1.0)], Coef::Const(0.0)).unwrap();
/// let mut rk = Rk4::new(1);
/// let mut x = [1.0];
/// let t = rk.integrate(&p, 0.0, &mut x, 0.0, 0.0, 0.01, 100).unwrap();
/// assert!((t - 1.0).abs() < 1e-12);
/// assert!((x[0] - (-1.0f64).exp()).abs() < 1e-10);
/// ```
#[derive(Clone, Debug)]
pub struct Rk4 {
    k1: Vec<f64>,
    k2: Vec<f64>,
    k3: Vec<f64>,
    k4: Vec<f64>,
    tmp: Vec<f64>,
}

impl Rk4 {
    /// An integrator for states of dimension `dim`.
    pub fn new(dim: usize) -> Self {
        Rk4 {
            k1: vec![0.0; dim],
            k2: vec![0.0; dim],
            k3: vec![0.0; dim],
            k4: vec![0.0; dim],
            tmp: vec![0.0; dim],
        }
    }

    /// The state dimension this integrator was built for.
    pub fn dim(&self) -> usize {
        self.tmp.len()
    }

    /// One step of size `h` from (t, x), overwriting `x` with the state at t + h. Does not
    /// check dimensions (see [`step`](Rk4::step)); a mismatch yields NaN, not a panic.
    #[inline]
    pub(crate) fn step_unchecked<P: Plant + ?Sized>(
        &mut self,
        plant: &P,
        t: f64,
        x: &mut [f64],
        u: f64,
        d: f64,
        h: f64,
    ) {
        let half = 0.5 * h;
        plant.derivative(t, x, u, d, &mut self.k1);
        for ((y, xi), k) in self.tmp.iter_mut().zip(x.iter()).zip(&self.k1) {
            *y = xi + half * k;
        }
        plant.derivative(t + half, &self.tmp, u, d, &mut self.k2);
        for ((y, xi), k) in self.tmp.iter_mut().zip(x.iter()).zip(&self.k2) {
            *y = xi + half * k;
        }
        plant.derivative(t + half, &self.tmp, u, d, &mut self.k3);
        for ((y, xi), k) in self.tmp.iter_mut().zip(x.iter()).zip(&self.k3) {
            *y = xi + h * k;
        }
        plant.derivative(t + h, &self.tmp, u, d, &mut self.k4);
        let stages = self.k1.iter().zip(&self.k2).zip(&self.k3).zip(&self.k4);
        for (xi, (((k1, k2), k3), k4)) in x.iter_mut().zip(stages) {
            *xi += h * (k1 + 2.0 * (k2 + k3) + k4) / 6.0;
        }
    }

    fn check<P: Plant + ?Sized>(&self, plant: &P, x: &[f64], h: f64) -> Result<(), SimError> {
        if plant.dim() != self.dim() {
            return Err(SimError::dims("plant state", self.dim(), plant.dim()));
        }
        if x.len() != self.dim() {
            return Err(SimError::dims("state", self.dim(), x.len()));
        }
        check_finite("step", h)
    }

    /// One RK4 step of size `h` from (t, x) with u and d held: overwrites `x` with the state at
    /// t + h. Errors if the dimensions of the plant, `x` and the integrator differ or `h` is not
    /// finite.
    pub fn step<P: Plant + ?Sized>(
        &mut self,
        plant: &P,
        t: f64,
        x: &mut [f64],
        u: f64,
        d: f64,
        h: f64,
    ) -> Result<(), SimError> {
        self.check(plant, x, h)?;
        self.step_unchecked(plant, t, x, u, d, h);
        Ok(())
    }

    /// `steps` RK4 steps of size `h` from (t0, x) with u and d held; returns the final time
    /// t0 + steps*h (computed as a product, not accumulated).
    #[allow(clippy::too_many_arguments)]
    pub fn integrate<P: Plant + ?Sized>(
        &mut self,
        plant: &P,
        t0: f64,
        x: &mut [f64],
        u: f64,
        d: f64,
        h: f64,
        steps: usize,
    ) -> Result<f64, SimError> {
        self.check(plant, x, h)?;
        for i in 0..steps {
            self.step_unchecked(plant, t0 + i as f64 * h, x, u, d, h);
        }
        Ok(t0 + steps as f64 * h)
    }
}
