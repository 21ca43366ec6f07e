//! The state estimators of an output-feedback design (docs/method.md, section 3.6): the law
//! needs x = (y, y', .., y^(n-1)) and a drive measures y.
//!
//! `kfilter` (the default, [`super::kfilter`]): filters of y and u that do not depend on the
//! unknown coefficients, the estimate affine in the adapted ones.
//!
//! `observer` (the comparison): a current-estimator observer of the nominal normal form,
//!
//! ```text
//! xbar = xh + L (y_measured - xh_1)            (correct with this sample's reading)
//! u    = the law evaluated at xbar
//! xh   = Phi xbar + Gamma u  [+ Ts e_n sum_j (rho_j - nominal_j) Phi_j(xbar, u)]
//! ```
//!
//! (Phi, Gamma) is the exact zero-order-hold discretisation of the nominal normal form, and the
//! bracket feeds the adapted estimates back into the prediction (to first order in T_s). L
//! places the eigenvalues of the estimation error e_{k+1} = (Phi - Phi L C) e_k at
//! exp(-bandwidth T_s) (Ackermann's formula on the observable pair (Phi, C = e_1)). Its error
//! equation holds only at the nominal coefficients.

use crate::model::EstimatorKind;
use crate::reduce::NormalForm;
use nalgebra::DMatrix;

/// A designed estimator.
#[derive(Clone, Debug, PartialEq)]
pub enum EstimatorDesign {
    /// K-filters.
    KFilter(super::kfilter::KFilter),
    /// The nominal observer.
    Observer(Observer),
}

impl EstimatorDesign {
    /// The sensor's quantisation step (rad), 0 for an ideal angle sensor.
    pub fn resolution(&self) -> f64 {
        match self {
            EstimatorDesign::KFilter(k) => k.resolution,
            EstimatorDesign::Observer(o) => o.resolution,
        }
    }

    /// The method.
    pub fn kind(&self) -> EstimatorKind {
        match self {
            EstimatorDesign::KFilter(_) => EstimatorKind::KFilter,
            EstimatorDesign::Observer(_) => EstimatorKind::Observer,
        }
    }
}

/// The numbers of the nominal observer.
#[derive(Clone, Debug, PartialEq)]
pub struct Observer {
    /// Its bandwidth (rad/s): every eigenvalue of the error dynamics at exp(-bandwidth T_s).
    pub bandwidth: f64,
    /// Phi (n x n).
    pub phi: Vec<Vec<f64>>,
    /// Gamma (n).
    pub gamma: Vec<f64>,
    /// L (n).
    pub gain: Vec<f64>,
    /// The sensor's quantisation step (rad), 0 for an ideal angle sensor.
    pub resolution: f64,
}

/// Designs the nominal observer: `None` if the pair is not observable numerically (it always
/// is for the companion form with C = e_1, unless the numbers overflow).
pub fn design_observer(
    nf: &NormalForm,
    bandwidth: f64,
    ts: f64,
    resolution: f64,
) -> Option<Observer> {
    let n = nf.order;
    let f: Vec<f64> = nf.theta_f.iter().map(|c| c.nominal).collect();
    let g = nf.theta_g.nominal;
    let omega = bandwidth;
    let e = (super::physical::scaled_companion(&f, g, omega) * ts).exp();
    let phi_s = e.view((0, 0), (n, n)).into_owned();
    let gamma_s = e.view((0, n), (n, 1)).into_owned();
    // Observability matrix of (Phi_s, e_1) and Ackermann's formula for the predictor gain.
    let mut obs = DMatrix::<f64>::zeros(n, n);
    let mut row = DMatrix::<f64>::zeros(1, n);
    row[(0, 0)] = 1.0;
    for k in 0..n {
        obs.set_row(k, &row.row(0));
        row = &row * &phi_s;
    }
    let r = (-bandwidth * ts).exp();
    let eye = DMatrix::<f64>::identity(n, n);
    let mut p = eye.clone();
    for _ in 0..n {
        p = &p * (&phi_s - &eye * r);
    }
    let mut en = DMatrix::<f64>::zeros(n, 1);
    en[(n - 1, 0)] = 1.0;
    let predictor = p * obs.lu().solve(&en)?;
    let current = phi_s.clone().lu().solve(&predictor)?;
    let scale = |k: usize| omega.powi(k as i32);
    let phi = (0..n)
        .map(|i| {
            (0..n)
                .map(|j| phi_s[(i, j)] * scale(i) / scale(j))
                .collect()
        })
        .collect();
    let gamma = (0..n).map(|i| gamma_s[(i, 0)] * scale(i)).collect();
    let gain: Vec<f64> = (0..n).map(|i| current[(i, 0)] * scale(i)).collect();
    gain.iter().all(|v| v.is_finite()).then_some(Observer {
        bandwidth,
        phi,
        gamma,
        gain,
        resolution,
    })
}

/// The spectral radius of the estimation error dynamics Phi (I - L C) (unscaled), for tests and
/// the design's rationale.
pub fn error_radius(d: &Observer) -> f64 {
    let n = d.gain.len();
    let phi = DMatrix::from_fn(n, n, |i, j| d.phi[i][j]);
    let mut ilc = DMatrix::<f64>::identity(n, n);
    for i in 0..n {
        ilc[(i, 0)] -= d.gain[i];
    }
    super::eigenvalues(phi * ilc).map_or(f64::INFINITY, |ev| {
        ev.iter().map(|(re, im)| re.hypot(*im)).fold(0.0, f64::max)
    })
}
