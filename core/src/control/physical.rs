//! Design from physical specifications: the rules that turn a bandwidth, a sample time and a
//! disturbance torque into the numbers the law needs (docs/method.md, section 5).
//!
//! - surface: n-1 poles at -bandwidth;
//! - delta_d: each disturbance torque referred to the input through the train's kinematic
//!   gain, times the largest |theta_g| over the parameter ranges;
//! - beta = [`SWITCHING_MARGIN`] delta_d (a reserve of 2 delta_d);
//! - the boundary layer phi = [`LAYER_SAMPLES`] beta T_s, so that inside the layer the sampled
//!   surface contracts by 1 - T_s beta / phi = 1/2 per sample instead of oscillating;
//! - the adaptation gains from a convergence time T_a (default
//!   [`CONVERGENCE_TIME_CONSTANTS`] / bandwidth): inside the layer s ~ -(phi / beta) Phi.rhotilde,
//!   so the law rhohat' = -Gamma Phi s makes each estimate error decay at the rate
//!   Gamma_jj Phi_j^2 phi / beta; Gamma_jj = beta / (phi T_a Phi_j^2) with Phi_j the regressor's
//!   amplitude on the design motion, y = sin(bandwidth t) rad on the nominal train.

use crate::expr::{Expr, Interval};
use crate::model::{Disturbance, Model, Parameter, Plant, Train};
use crate::reduce::NormalForm;
use nalgebra::Complex;
use std::collections::BTreeMap;

/// beta / delta_d when the design chooses beta. The sliding condition needs only > 1; the
/// reserve covers what a torque bound does not describe (backlash, a friction peak). Inside
/// the layer chosen with [`LAYER_SAMPLES`] the steady |s| is about 2 T_s |d| whatever beta is,
/// so the reserve costs switching torque (beta / theta_g), not precision.
pub const SWITCHING_MARGIN: f64 = 3.0;

/// phi / (beta T_s) when the design chooses the boundary layer: the in-layer contraction per
/// sample is 1 - 1 / LAYER_SAMPLES.
pub const LAYER_SAMPLES: f64 = 2.0;

/// T_a times the bandwidth when the design chooses the convergence time of the estimates: the
/// adaptation is this many tracking time constants slower than the surface.
pub const CONVERGENCE_TIME_CONSTANTS: f64 = 20.0;

/// The default convergence time with an estimator (`sensors:`), in units of 1 / bandwidth: ten
/// times slower, because the gradient then runs on the estimated state, whose error in the
/// reaching phase would otherwise drive the estimates to their box (measured: a shaft-coupled
/// mount from a 20-bit encoder lost the loop at 20 / bandwidth and tracked to one count at 200).
pub const OUTPUT_FEEDBACK_CONVERGENCE_TIME_CONSTANTS: f64 = 200.0;

/// The slowest surface pole may not be slower than this many rad per sample (|p| T_s): below
/// it the surface's time constant spans more than a million samples.
pub const MIN_POLE_SAMPLE_PRODUCT: f64 = 1e-6;

/// One number the design chose (or was given), with the rule that chose it.
#[derive(Clone, Debug, PartialEq)]
pub struct Choice {
    /// What it is (`surface poles`, `beta`, ...).
    pub quantity: String,
    /// Its value, formatted.
    pub value: String,
    /// Why: the key it was given by, or the rule that chose it.
    pub rule: String,
}

impl Choice {
    pub(crate) fn new(
        quantity: impl Into<String>,
        value: impl Into<String>,
        rule: impl Into<String>,
    ) -> Self {
        Choice {
            quantity: quantity.into(),
            value: value.into(),
            rule: rule.into(),
        }
    }
}

fn ranges(params: &BTreeMap<String, Parameter>) -> impl Fn(&str) -> Option<Interval> + '_ {
    |s: &str| {
        params.get(s).map(|p| {
            let (lo, hi) = p.range();
            Interval::new(lo, hi)
        })
    }
}

fn interval(e: &Expr, params: &BTreeMap<String, Parameter>) -> Interval {
    e.eval_interval(&ranges(params))
        .unwrap_or_else(|_| Interval::entire())
}

/// The kinematic gain g_b = phi_b / phi_input of `body` when every coupling is rigid (virtual
/// work: a torque tau on the body does the work of g_b tau at the input), enclosed over the
/// parameter ranges. A mesh gives phi_to = (r_from / r_to) phi_from, a shaft 1, a rigid mesh
/// 1 / ratio. `None` when the body is not connected to the input.
pub fn kinematic_gain(
    train: &Train,
    params: &BTreeMap<String, Parameter>,
    body: &str,
) -> Option<Interval> {
    let mut gain: BTreeMap<&str, Interval> = BTreeMap::new();
    gain.insert(train.input.value.as_str(), Interval::point(1.0));
    let mut frontier = vec![train.input.value.as_str()];
    while let Some(b) = frontier.pop() {
        let gb = gain[b];
        for c in &train.couplings {
            // phi_to = ratio * phi_from.
            let ratio = match &c.kind {
                crate::model::CouplingKind::Mesh { radii, .. } => {
                    interval(&radii[0].value, params) / interval(&radii[1].value, params)
                }
                crate::model::CouplingKind::Shaft { ratio: None, .. } => Interval::point(1.0),
                crate::model::CouplingKind::Shaft {
                    ratio: Some(ratio), ..
                } => Interval::point(1.0) / interval(&ratio.value, params),
                crate::model::CouplingKind::RigidMesh { ratio } => {
                    Interval::point(1.0) / interval(&ratio.value, params)
                }
            };
            let (next, g) = if c.from.value == b {
                (c.to.value.as_str(), gb * ratio)
            } else if c.to.value == b {
                (c.from.value.as_str(), gb / ratio)
            } else {
                continue;
            };
            if let std::collections::btree_map::Entry::Vacant(e) = gain.entry(next) {
                e.insert(g);
                frontier.push(next);
            }
        }
    }
    gain.get(body).copied()
}

/// delta_d from `disturbance`, with the rule. A torque bound tau_b on body b enters the normal
/// form as theta_g g_b tau_b below the train's first elastic mode (exactly for the input body),
/// so delta_d = max|theta_g| sum_b max|g_b| tau_b over the parameter ranges.
pub fn disturbance_bound(model: &Model, nf: &NormalForm, d: &Disturbance) -> (f64, String) {
    match d {
        Disturbance::Bound(b) => (b.value, "disturbance.bound (normal-form units)".to_owned()),
        Disturbance::Torques(ts) => {
            let g = &nf.theta_g.interval;
            let gmax = g.lo().abs().max(g.hi().abs());
            let mut referred = 0.0;
            let mut parts = Vec::new();
            for t in ts {
                let (gain, name) = match (&t.at, &model.plant) {
                    (Some(at), Plant::Train(train)) => (
                        kinematic_gain(train, &model.parameters, &at.value)
                            .map_or(f64::INFINITY, |i| i.lo().abs().max(i.hi().abs())),
                        at.value.as_str(),
                    ),
                    _ => (1.0, "the input"),
                };
                referred += gain * t.torque.value;
                let unit = match &t.at {
                    Some(at) => model.motion_of(&at.value).effort(),
                    None => model.input_motion().effort(),
                };
                parts.push(format!(
                    "{} {unit} on {name} (gain {})",
                    t.torque.value,
                    sig(gain)
                ));
            }
            (
                gmax * referred,
                format!(
                    "max|theta_g| {} x ({}) referred to the input",
                    sig(gmax),
                    parts.join(" + ")
                ),
            )
        }
    }
}

/// |Phi_j| on the design motion y = sin(omega t) (1 rad) of the nominal train: with
/// x_k = (i omega)^(k-1) and the input that drives it, U = ((i omega)^n - theta_f.x) / theta_g,
/// Phi_j = phi_j.x + gamma_j U.
pub fn regressor_amplitude(nf: &NormalForm, omega: f64, phi: &[f64], gamma: f64) -> f64 {
    let n = nf.order;
    let iw = Complex::new(0.0, omega);
    let x: Vec<Complex<f64>> = (0..n).map(|k| iw.powu(k as u32)).collect();
    let drift: Complex<f64> = nf
        .theta_f
        .iter()
        .zip(&x)
        .map(|(c, xk)| xk * c.nominal)
        .sum();
    let u = (iw.powu(n as u32) - drift) / nf.theta_g.nominal;
    let phix: Complex<f64> = phi.iter().zip(&x).map(|(p, xk)| xk * *p).sum();
    (phix + u * gamma).norm()
}

/// A parameter's value at `point` (one of the [`parameter_points`]): its value there, else the
/// model's nominal (the points hold only the unknowns).
pub(super) fn value_at<'a>(
    model: &'a Model,
    point: &'a BTreeMap<String, f64>,
) -> impl Fn(&str) -> Option<f64> + 'a {
    move |s| {
        point
            .get(s)
            .copied()
            .or_else(|| model.parameters.get(s).map(Parameter::nominal))
    }
}

/// The parameter points a design is checked at: the nominal values, then every corner of the
/// box of unknown parameters (up to 2^10 corners; beyond, the nominal point only).
pub fn parameter_points(model: &Model) -> Vec<BTreeMap<String, f64>> {
    box_points(model, |_, lo, hi| (lo, hi))
}

/// The [`parameter_points`] of the box narrowed about nominal to `share` (in (0, 1]) of each
/// unknown's width, nominal - share (nominal - lo) .. nominal + share (hi - nominal), and the
/// narrowed ranges, for messages.
pub fn narrowed_points(model: &Model, share: f64) -> (Vec<BTreeMap<String, f64>>, Vec<String>) {
    let narrow = |nominal: f64, lo: f64, hi: f64| {
        (
            nominal - share * (nominal - lo),
            nominal + share * (hi - nominal),
        )
    };
    let ranges = model
        .parameters
        .iter()
        .filter(|(_, p)| !p.is_known())
        .map(|(name, p)| {
            let (lo, hi) = p.range();
            let (a, b) = narrow(p.nominal(), lo, hi);
            format!("{name} in [{}, {}]", super::sig(a), super::sig(b))
        })
        .collect();
    let mut points = box_points(model, narrow);
    if share == 0.0 {
        // Every corner is the nominal point.
        points.truncate(1);
    }
    (points, ranges)
}

/// The nominal point, then every corner of the box whose range of each unknown is
/// `range(nominal, lo, hi)` (only the nominal point beyond 10 unknowns).
fn box_points(
    model: &Model,
    range: impl Fn(f64, f64, f64) -> (f64, f64),
) -> Vec<BTreeMap<String, f64>> {
    let nominal: BTreeMap<String, f64> = model
        .parameters
        .iter()
        .map(|(k, p)| (k.clone(), p.nominal()))
        .collect();
    let unknown: Vec<(&String, (f64, f64))> = model
        .parameters
        .iter()
        .filter(|(_, p)| !p.is_known())
        .map(|(k, p)| {
            let (lo, hi) = p.range();
            (k, range(p.nominal(), lo, hi))
        })
        .collect();
    let mut points = vec![nominal.clone()];
    if unknown.len() <= 10 {
        for corner in 0..1usize << unknown.len() {
            let mut p = nominal.clone();
            for (i, (name, (lo, hi))) in unknown.iter().enumerate() {
                p.insert(
                    (*name).clone(),
                    if corner >> i & 1 == 1 { *hi } else { *lo },
                );
            }
            points.push(p);
        }
    }
    points
}

/// A parameter point as the symbols and values an expression is evaluated at.
pub(super) fn point_symbols(point: &BTreeMap<String, f64>) -> Vec<(egg::Symbol, f64)> {
    point
        .iter()
        .map(|(k, v)| (egg::Symbol::from(k.as_str()), *v))
        .collect()
}

/// theta_f and theta_g at a parameter point (`None` if a coefficient does not evaluate).
pub fn coefficients_at(nf: &NormalForm, point: &BTreeMap<String, f64>) -> Option<(Vec<f64>, f64)> {
    let point = point_symbols(point);
    let f: Option<Vec<f64>> = nf
        .theta_f
        .iter()
        .map(|c| c.expr.eval_at(&point).ok())
        .collect();
    let g = nf.theta_g.expr.eval_at(&point).ok()?;
    Some((f?, g))
}

/// [`coefficients_at`] at each of `points`, in order; `None` if any does not evaluate.
pub fn coefficients_over(
    nf: &NormalForm,
    points: &[BTreeMap<String, f64>],
) -> Option<Vec<(Vec<f64>, f64)>> {
    points.iter().map(|p| coefficients_at(nf, p)).collect()
}

/// The natural frequencies (rad/s) of the train's oscillatory modes: the complex roots of the
/// normal form's characteristic polynomial lambda^n - theta_f.(1, lambda, ..) at every
/// [`parameter_points`] point. The lowest and highest, `None` without oscillatory modes.
pub fn mode_frequencies(model: &Model, nf: &NormalForm) -> Option<(f64, f64)> {
    let mut lo = f64::INFINITY;
    let mut hi: f64 = 0.0;
    for point in parameter_points(model) {
        let Some((f, _)) = coefficients_at(nf, &point) else {
            continue;
        };
        let a: Vec<f64> = f.iter().map(|v| -v).collect();
        for (re, im) in super::roots(&a) {
            if im > 1e-9 * re.hypot(im) {
                let w = re.hypot(im);
                lo = lo.min(w);
                hi = hi.max(w);
            }
        }
    }
    (hi > 0.0).then_some((lo, hi))
}

/// The normal form's companion system augmented with a held input, [A B; 0 0], in the state
/// scaled by `omega` (x_k = omega^k xs_k, a similarity: the eigenvalues are unchanged, and the
/// entries stay of the order of omega so that its exponential is accurate).
pub(super) fn scaled_companion(f: &[f64], g: f64, omega: f64) -> nalgebra::DMatrix<f64> {
    let n = f.len();
    let scale = |k: usize| omega.powi(k as i32);
    let mut m = nalgebra::DMatrix::<f64>::zeros(n + 1, n + 1);
    for k in 0..n.saturating_sub(1) {
        m[(k, k + 1)] = omega;
    }
    for (k, fk) in f.iter().enumerate() {
        m[(n - 1, k)] += fk * scale(k) / scale(n - 1);
    }
    m[(n - 1, n)] = g / scale(n - 1);
    m
}

/// The spectral radius of the sampled closed loop inside the boundary layer, estimates frozen
/// at `(est_f, est_g)`, on the normal form with true coefficients `(f, g)`: the plant is the
/// companion system discretised exactly with u held over T_s (zero-order hold), the law
/// u = K x its linear part for w = 0 (s = -a.x, v = -a.shift(x) + (beta / phi) s). Below 1 the
/// sampled loop is stable there; at or above 1 it diverges whatever the continuous argument says.
/// The state is scaled by `omega^(k-1)` (a similarity, eigenvalues unchanged) to keep the
/// companion matrix well conditioned.
#[allow(clippy::too_many_arguments)]
pub fn sampled_loop_radius(
    surface: &[f64],
    slope: f64,
    ts: f64,
    f: &[f64],
    g: f64,
    est_f: &[f64],
    est_g: f64,
    omega: f64,
) -> f64 {
    let n = f.len();
    let scale = |k: usize| omega.powi(k as i32);
    let k_gain = layer_gain(surface, slope, est_f, est_g);
    let e = (scaled_companion(f, g, omega) * ts).exp();
    let phi = e.view((0, 0), (n, n)).into_owned();
    let gamma = e.view((0, n), (n, 1)).into_owned();
    let k_scaled = nalgebra::DMatrix::from_fn(1, n, |_, j| k_gain[j] * scale(j));
    matrix_radius(phi + gamma * k_scaled)
}

/// The spectral radius of a loop's matrix: the largest eigenvalue's modulus, or where the Schur
/// iteration does not converge [`gelfand_radius`].
pub(super) fn matrix_radius(closed: nalgebra::DMatrix<f64>) -> f64 {
    match super::eigenvalues(closed.clone()) {
        Some(ev) => ev.iter().map(|(re, im)| re.hypot(*im)).fold(0.0, f64::max),
        None => gelfand_radius(closed),
    }
}

/// The law inside the layer for w = 0 as u = K x (unscaled): with a = (a1 .. a(n-1), 1) over
/// x1..xn, K_j = -(a_(j-1) + slope a_j + est_f_j) / est_g.
pub(super) fn layer_gain(surface: &[f64], slope: f64, est_f: &[f64], est_g: f64) -> Vec<f64> {
    let mut a = surface.to_vec();
    a.push(1.0);
    (0..a.len())
        .map(|j| {
            let shift = if j > 0 { a[j - 1] } else { 0.0 };
            (-shift - slope * a[j] - est_f[j]) / est_g
        })
        .collect()
}

/// The spectral radius as the limit of ||A^k||^(1/k) (Gelfand), by repeated squaring with
/// rescaling: the fallback where the Schur iteration does not converge. Not finite when `a` is
/// not (the loop is then refused as unstable).
pub(super) fn gelfand_radius(mut a: nalgebra::DMatrix<f64>) -> f64 {
    // radius(A) = exp(log_scale) * radius(A / exp(log_scale)); after j squarings the estimate
    // is ||A^(2^j)||^(2^-j).
    let mut log_scale = 0.0f64;
    let mut estimate = f64::INFINITY;
    for j in 0..40 {
        let norm = a.norm();
        if !norm.is_finite() {
            return f64::INFINITY;
        }
        if norm == 0.0 {
            return 0.0;
        }
        estimate = (log_scale + norm.ln() / 2f64.powi(j)).exp();
        a /= norm;
        log_scale += norm.ln() / 2f64.powi(j);
        a = &a * &a;
    }
    estimate
}

/// `x` rounded to three significant digits: the numbers the design chooses are rules of thumb,
/// and rounded they read well in the generated code (`6.39e5`, not `638867.4652183882`).
pub(crate) fn round3(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let e = x.abs().log10().floor() as i32 - 2;
    let p = 10f64.powi(e.abs());
    if e >= 0 {
        (x / p).round() * p
    } else {
        (x * p).round() / p
    }
}

/// Four significant digits.
pub(crate) fn sig(x: f64) -> String {
    format!("{x:.4e}")
}

impl super::Design {
    /// The design as `gearforge design` prints it: every number with the rule that chose it,
    /// then the warnings.
    pub fn explain(&self) -> String {
        let mut out = format!(
            "design of {} (order {}, sample time {} s)\n",
            self.model, self.order, self.sample_time
        );
        let width = self
            .rationale
            .iter()
            .map(|c| c.quantity.len())
            .max()
            .unwrap_or(0);
        for c in &self.rationale {
            out.push_str(&format!(
                "  {:width$}  {}\n  {:width$}    ({})\n",
                c.quantity, c.value, "", c.rule
            ));
        }
        for w in &self.warnings {
            out.push_str(&format!("warning: {w}\n"));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::{gelfand_radius, round3};
    use nalgebra::DMatrix;

    #[test]
    fn three_significant_digits() {
        assert_eq!(round3(638867.4652183882), 639000.0);
        assert_eq!(round3(127.77349304367766), 128.0);
        assert_eq!(round3(1.5255607996755828e-9), 1.53e-9);
        assert_eq!(round3(-0.0012345), -0.00123);
        assert_eq!(round3(0.0), 0.0);
    }

    #[test]
    fn gelfand_radius_agrees_with_the_eigenvalues() {
        // A rotation-and-scale block (radius 0.9), a Jordan block (radius 0.5) and a nilpotent
        // shift (radius 0).
        let (c, s) = (0.9 * 0.3f64.cos(), 0.9 * 0.3f64.sin());
        let table = [
            (DMatrix::from_row_slice(2, 2, &[c, -s, s, c]), 0.9),
            (DMatrix::from_row_slice(2, 2, &[0.5, 1e3, 0.0, 0.5]), 0.5),
            (DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]), 0.0),
        ];
        for (m, want) in table {
            let got = gelfand_radius(m);
            assert!((got - want).abs() < 1e-6, "{got} vs {want}");
        }
    }
}
