//! Plants: the [`Plant`] trait, the normal form itself and the physical gear train.

use super::error::{SimError, check_finite, check_nonneg, check_positive};
use std::fmt;

/// A continuous-time plant x' = f(t, x, u, d) with a scalar input u, a scalar lumped disturbance
/// d and a scalar output y, as seen by the simulator.
///
/// Implementations must not panic: called with slices of the wrong length they write NaN into
/// `dx` / `out` (the simulator then reports divergence) or return NaN.
pub trait Plant {
    /// The dimension of the state x.
    fn dim(&self) -> usize;
    /// Writes x'(t) into `dx` (length [`dim`](Plant::dim)) for input `u` and disturbance `d`.
    fn derivative(&self, t: f64, x: &[f64], u: f64, d: f64, dx: &mut [f64]);
    /// The output y = h(x).
    fn output(&self, x: &[f64]) -> f64;
    /// Writes the normal-form state (y, y', ..., y^(n-1)) that the controller measures into
    /// `out` (length [`order`](Plant::order)).
    fn normal_state(&self, t: f64, x: &[f64], out: &mut [f64]);
    /// The order n of the input-output normal form.
    fn order(&self) -> usize;
    /// What a second sensor reads, the angle of another body (`None` without one).
    fn second_reading(&self, _x: &[f64]) -> Option<f64> {
        None
    }
    /// The largest |eigenvalue| of the linear part (rad/s), where the plant knows it.
    fn fastest_mode(&self) -> Option<f64> {
        None
    }
}

/// A coefficient of the normal form: a constant or a function of time.
///
/// ```
/// use gearforge_core::sim::Coef;
/// let c = Coef::func(|t| 1.0 + 0.4 * (0.5 * t).sin());
/// assert_eq!(c.eval(0.0), 1.0);
/// assert_eq!(Coef::from(3.0).eval(7.0), 3.0);
/// ```
pub enum Coef {
    /// A constant value (the fast path).
    Const(f64),
    /// A function of time t.
    Func(Box<dyn Fn(f64) -> f64 + Send + Sync>),
}

impl Coef {
    /// Wraps a closure of time.
    pub fn func(f: impl Fn(f64) -> f64 + Send + Sync + 'static) -> Self {
        Coef::Func(Box::new(f))
    }

    /// The value at time `t`.
    #[inline]
    pub fn eval(&self, t: f64) -> f64 {
        match self {
            Coef::Const(c) => *c,
            Coef::Func(f) => f(t),
        }
    }

    /// `true` for [`Coef::Const`].
    pub fn is_const(&self) -> bool {
        matches!(self, Coef::Const(_))
    }
}

impl From<f64> for Coef {
    fn from(c: f64) -> Self {
        Coef::Const(c)
    }
}

impl fmt::Debug for Coef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Coef::Const(c) => f.debug_tuple("Const").field(c).finish(),
            Coef::Func(_) => f.write_str("Func(<fn>)"),
        }
    }
}

/// The uncertain normal form (5) of the paper, simulated directly:
///
/// x_k' = x_{k+1} (k < n),   x_n' = sum_k theta_f\[k\](t) x_k + theta_g(t) u + d.
///
/// `theta_f` has one coefficient per state x_1..x_n (gearforge indexing). The output is x_1 and
/// the normal-form state is x itself.
///
/// ```
/// use gearforge_core::sim::{Coef, NormalFormPlant, Plant};
/// // x'' = -x + 2 u + d
/// let p = NormalFormPlant::new(vec![Coef::Const(-1.0), Coef::Const(0.0)], Coef::Const(2.0)).unwrap();
/// let mut dx = [0.0; 2];
/// p.derivative(0.0, &[1.0, 3.0], 0.5, 0.25, &mut dx);
/// assert_eq!(dx, [3.0, 0.25]);
/// assert_eq!(p.order(), 2);
/// ```
#[derive(Debug)]
pub struct NormalFormPlant {
    theta_f: Vec<Coef>,
    theta_g: Coef,
    /// theta_f as numbers when every entry is constant (the fast path).
    theta_f_const: Option<Vec<f64>>,
}

impl NormalFormPlant {
    /// A normal-form plant of order n = `theta_f.len()` (at least 1). Constant coefficients must
    /// be finite.
    pub fn new(theta_f: Vec<Coef>, theta_g: Coef) -> Result<Self, SimError> {
        if theta_f.is_empty() {
            return Err(SimError::invalid("theta_f", "the order must be at least 1"));
        }
        for (k, c) in theta_f.iter().enumerate() {
            if let Coef::Const(v) = c {
                check_finite(&format!("theta_f[{k}]"), *v)?;
            }
        }
        if let Coef::Const(v) = &theta_g {
            check_finite("theta_g", *v)?;
        }
        let theta_f_const = theta_f
            .iter()
            .map(|c| match c {
                Coef::Const(v) => Some(*v),
                Coef::Func(_) => None,
            })
            .collect();
        Ok(NormalFormPlant {
            theta_f,
            theta_g,
            theta_f_const,
        })
    }

    /// The coefficients theta_f\[0..n\] of x_1..x_n.
    pub fn theta_f(&self) -> &[Coef] {
        &self.theta_f
    }

    /// The input gain theta_g.
    pub fn theta_g(&self) -> &Coef {
        &self.theta_g
    }
}

impl Plant for NormalFormPlant {
    fn dim(&self) -> usize {
        self.theta_f.len()
    }

    #[inline]
    fn derivative(&self, t: f64, x: &[f64], u: f64, d: f64, dx: &mut [f64]) {
        let n = self.theta_f.len();
        if x.len() != n || dx.len() != n {
            dx.fill(f64::NAN);
            return;
        }
        // One pass: shift x into dx (a separate copy loop would become a memmove call, which
        // dominates at these sizes) and accumulate theta_f . x in index order.
        let mut last = 0.0;
        match &self.theta_f_const {
            Some(theta) => {
                last += theta[0] * x[0];
                for k in 1..n {
                    dx[k - 1] = x[k];
                    last += theta[k] * x[k];
                }
            }
            None => {
                last += self.theta_f[0].eval(t) * x[0];
                for k in 1..n {
                    dx[k - 1] = x[k];
                    last += self.theta_f[k].eval(t) * x[k];
                }
            }
        }
        last += self.theta_g.eval(t) * u + d;
        dx[n - 1] = last;
    }

    fn output(&self, x: &[f64]) -> f64 {
        x.first().copied().unwrap_or(f64::NAN)
    }

    fn normal_state(&self, _t: f64, x: &[f64], out: &mut [f64]) {
        if x.len() == out.len() {
            out.copy_from_slice(x);
        } else {
            out.fill(f64::NAN);
        }
    }

    fn order(&self) -> usize {
        self.theta_f.len()
    }
}

/// The velocity scale of the smoothed Coulomb friction, in rad/s:
/// -F sign(q') is simulated as -F tanh(q' / `COULOMB_V_EPS`).
pub const COULOMB_V_EPS: f64 = 1e-4;

/// An elastic coupling (gear mesh, shaft) between coordinates `a` and `b` of a
/// [`PhysicalTrain`].
///
/// Relative displacement delta = ga q\[a\] - gb q\[b\]; with f = stiffness dz(delta) + damping
/// (ga q'\[a\] - gb q'\[b\]) the link applies -ga f to a and +gb f to b, where dz is the dead zone of
/// half-width `backlash` (dz(x) = 0 for |x| <= w, x - w sign(x) otherwise; backlash 0 = linear).
#[derive(Clone, Debug, PartialEq)]
pub struct Link {
    /// First coordinate.
    pub a: usize,
    /// Second coordinate.
    pub b: usize,
    /// Lever (radius) on a.
    pub ga: f64,
    /// Lever (radius) on b.
    pub gb: f64,
    /// Stiffness k >= 0.
    pub stiffness: f64,
    /// Damping c >= 0 on the relative velocity.
    pub damping: f64,
    /// Dead-zone half-width w >= 0 on delta.
    pub backlash: f64,
}

/// The parameters of a [`PhysicalTrain`]: a chain of rotating bodies in its own coordinates q.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainParams {
    /// Inertia per coordinate, > 0.
    pub inertia: Vec<f64>,
    /// Viscous damping to ground per coordinate, >= 0.
    pub damping: Vec<f64>,
    /// Elastic couplings.
    pub links: Vec<Link>,
    /// Coulomb friction torque magnitude per coordinate, >= 0 (0 = none).
    pub coulomb: Vec<f64>,
    /// The coordinate the input acts on: generalised force `input_gain * u` on q\[input\].
    pub input: usize,
    /// The input gain.
    pub input_gain: f64,
    /// The output coordinate: y = q\[output\].
    pub output: usize,
    /// d enters as `disturbance_gain[j] * d` on q\[j\].
    pub disturbance_gain: Vec<f64>,
}

/// A physical gear train: bodies with inertia, viscous damping to ground and Coulomb friction,
/// coupled by elastic [`Link`]s with dead-zone backlash. State z = (q, q'), dim = 2m for m
/// coordinates; each body obeys inertia\[j\] q''\[j\] = sum of forces on q\[j\].
///
/// Coulomb friction -F sign(q') is smoothed as -F tanh(q' / [`COULOMB_V_EPS`]) so that RK4 sees a
/// continuous right-hand side. Near q' = 0 this makes the model stiff (slope
/// F / (inertia v_eps)): explicit RK4 is stable only for steps h < 2.78 inertia v_eps / F, e.g.
/// h < 2.8e-5 s for inertia 0.1 and F = 1.
///
/// The order is n = 2m. [`Plant::normal_state`] returns y^(k) = C A^k z for k = 0..n-1 where
/// (A, C) is the LINEAR part of the model (no backlash, no Coulomb friction) at these parameter
/// values; these are the true output derivatives of the linear part when its relative degree is n
/// (C A^k B = 0 for k < n-1, see [`relative_degree`](PhysicalTrain::relative_degree)), as for the
/// two-wheel train with the load angle as output. The controller sees the nonlinearities only
/// as disturbance.
///
/// ```
/// use gearforge_core::sim::{Link, PhysicalTrain, Plant, TrainParams};
/// // Two wheels in mesh (paper eq. (2)): motor on q[0], load angle q[1] is the output.
/// let train = PhysicalTrain::new(TrainParams {
///     inertia: vec![0.1, 0.4],
///     damping: vec![0.01, 0.02],
///     links: vec![Link { a: 0, b: 1, ga: 0.05, gb: 0.1, stiffness: 2e4, damping: 0.0, backlash: 0.0 }],
///     coulomb: vec![0.0, 0.0],
///     input: 0,
///     input_gain: 1.0,
///     output: 1,
///     disturbance_gain: vec![0.0, 1.0],
/// }).unwrap();
/// assert_eq!(train.order(), 4);
/// assert_eq!(train.relative_degree(), Some(4));
/// ```
#[derive(Clone, Debug)]
pub struct PhysicalTrain {
    params: TrainParams,
    /// Rows C A^k, k = 0..n-1, each of length 2m, row-major; with a relative degree below n,
    /// the rows n_0 h A^k of the reduced form's state instead (see [`PhysicalTrain::new`]).
    rows: Vec<f64>,
    /// Whether `rows` are those of the reduced form (relative degree below n).
    reduced: bool,
    /// The relative degree of the linear part (from C A^k B).
    relative_degree: Option<usize>,
    /// Whether any backlash or Coulomb friction is present.
    nonlinear: bool,
    /// A second sensor's body: its coordinate and gear ratio (angle = ratio q[coordinate]).
    second: Option<(usize, f64)>,
    /// The linear part A (row-major, 2m x 2m).
    linear: Vec<f64>,
    /// The order the controller measures: 2m, or a design's lower order where the train has
    /// modes the design neglects ([`PhysicalTrain::with_measured_order`]).
    measured: usize,
}

/// The rows n_0 h A^k (k < n) of the reduced form's state (see [`PhysicalTrain::new`]), from
/// the linear part `a` (row-major, n x n) and the rows C A^k; `None` if the controllability
/// matrix is singular or the numbers are not finite. Computed in time-scaled coordinates
/// (A / sigma, sigma the largest row sum of |A|) to keep the powers of A in range.
fn reduced_rows(a: &[f64], p: &TrainParams, c_rows: &[f64]) -> Option<Vec<f64>> {
    use nalgebra::{DMatrix, DVector};
    let n = 2 * p.inertia.len();
    let m = p.inertia.len();
    let sigma = (0..n)
        .map(|i| a[i * n..(i + 1) * n].iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    let a_s = DMatrix::from_row_slice(n, n, a) / sigma;
    let mut b = DVector::zeros(n);
    b[m + p.input] = p.input_gain / p.inertia[p.input];
    // Scaled controllability matrix [b, A_s b, .., A_s^(n-1) b]; h_s ctrb = e_n^T.
    let mut ctrb = DMatrix::zeros(n, n);
    let mut col = b.clone();
    for k in 0..n {
        ctrb.set_column(k, &col);
        col = &a_s * col;
    }
    let mut e_n = DVector::zeros(n);
    e_n[n - 1] = 1.0;
    let h_s = ctrb.transpose().lu().solve(&e_n)?;
    // T_s rows h_s A_s^k; y = c = sum_i n_i h A^i, and h A^i = sigma^(i - n + 1) h_s A_s^i.
    let mut t_s = DMatrix::zeros(n, n);
    let mut row = h_s.transpose();
    for k in 0..n {
        t_s.set_row(k, &row);
        row *= &a_s;
    }
    let c = DVector::from_row_slice(&c_rows[..n]);
    // c^T = coef^T T_s with coef_i = n_i sigma^(i - n + 1): n_0 = coef_0 sigma^(n - 1).
    let coef = t_s.transpose().lu().solve(&c)?;
    // h A^k = sigma^(k - n + 1) h_s A_s^k and n_0 = coef_0 sigma^(n - 1): the row n_0 h A^k is
    // coef_0 sigma^k h_s A_s^k.
    let mut rows = vec![0.0; n * n];
    for k in 0..n {
        let scale = coef[0] * sigma.powi(k as i32);
        for j in 0..n {
            rows[k * n + j] = scale * t_s[(k, j)];
        }
    }
    rows.iter().all(|v| v.is_finite()).then_some(rows)
}

/// The dead-zone function of half-width `w`.
#[inline]
fn dead_zone(x: f64, w: f64) -> f64 {
    if x > w {
        x - w
    } else if x < -w {
        x + w
    } else {
        0.0
    }
}

impl PhysicalTrain {
    /// Validates the parameters (sizes, positivity, finiteness, indices) and precomputes the
    /// normal-form rows C A^k.
    ///
    /// When the relative degree r from u to y is below n (a damped coupling between input and
    /// output puts zeros in y / u = N(s) / D(s)), y's derivatives beyond r - 1 depend on u and
    /// are not a state of the normal form (5). The rows are then those of the reduced form's
    /// state: with psi = h z the latent variable of D(s) psi = u (h A^k B = 0 for k < n - 1,
    /// h A^(n-1) B = 1) and y = sum_i n_i psi^(i), the measured state is
    /// x_k = n_0 h A^k z = (N(0) / N(s)) y and its derivatives, which obey
    /// D(s) x_0 = N(0) u exactly: the plant the design with `controller.zeros: neglect` is
    /// made for. The output y itself stays the true one.
    pub fn new(params: TrainParams) -> Result<Self, SimError> {
        let m = params.inertia.len();
        if m == 0 {
            return Err(SimError::invalid(
                "inertia",
                "at least one coordinate is needed",
            ));
        }
        for (name, v) in [
            ("damping", &params.damping),
            ("coulomb", &params.coulomb),
            ("disturbance_gain", &params.disturbance_gain),
        ] {
            if v.len() != m {
                return Err(SimError::dims(name, m, v.len()));
            }
        }
        for j in 0..m {
            check_positive(&format!("inertia[{j}]"), params.inertia[j])?;
            check_nonneg(&format!("damping[{j}]"), params.damping[j])?;
            check_nonneg(&format!("coulomb[{j}]"), params.coulomb[j])?;
            check_finite(
                &format!("disturbance_gain[{j}]"),
                params.disturbance_gain[j],
            )?;
        }
        for (what, index) in [("input", params.input), ("output", params.output)] {
            if index >= m {
                return Err(SimError::IndexOutOfRange {
                    what: what.into(),
                    index,
                    len: m,
                });
            }
        }
        check_finite("input_gain", params.input_gain)?;
        for (i, l) in params.links.iter().enumerate() {
            for (what, index) in [("a", l.a), ("b", l.b)] {
                if index >= m {
                    return Err(SimError::IndexOutOfRange {
                        what: format!("links[{i}].{what}"),
                        index,
                        len: m,
                    });
                }
            }
            if l.a == l.b {
                return Err(SimError::invalid(
                    format!("links[{i}]"),
                    "a link must connect two different coordinates",
                ));
            }
            check_finite(&format!("links[{i}].ga"), l.ga)?;
            check_finite(&format!("links[{i}].gb"), l.gb)?;
            check_nonneg(&format!("links[{i}].stiffness"), l.stiffness)?;
            check_nonneg(&format!("links[{i}].damping"), l.damping)?;
            check_nonneg(&format!("links[{i}].backlash"), l.backlash)?;
        }

        // Linear part: A = [[0, I], [-M^-1 K, -M^-1 D]], dense 2m x 2m, row-major.
        let dim = 2 * m;
        let mut stiff = vec![0.0; m * m];
        let mut damp = vec![0.0; m * m];
        for j in 0..m {
            damp[j * m + j] += params.damping[j];
        }
        for l in &params.links {
            let (a, b) = (l.a, l.b);
            for (mat, k) in [(&mut stiff, l.stiffness), (&mut damp, l.damping)] {
                mat[a * m + a] += k * l.ga * l.ga;
                mat[a * m + b] -= k * l.ga * l.gb;
                mat[b * m + a] -= k * l.ga * l.gb;
                mat[b * m + b] += k * l.gb * l.gb;
            }
        }
        let mut a_mat = vec![0.0; dim * dim];
        for i in 0..m {
            a_mat[i * dim + m + i] = 1.0;
            let inertia = params.inertia[i];
            for j in 0..m {
                a_mat[(m + i) * dim + j] = -stiff[i * m + j] / inertia;
                a_mat[(m + i) * dim + m + j] = -damp[i * m + j] / inertia;
            }
        }
        let n = dim;
        let mut rows = vec![0.0; n * dim];
        rows[params.output] = 1.0;
        for k in 1..n {
            let (done, rest) = rows.split_at_mut(k * dim);
            let prev = &done[(k - 1) * dim..];
            let next = &mut rest[..dim];
            for (i, &r) in prev.iter().enumerate() {
                if r != 0.0 {
                    for (nj, &aij) in next.iter_mut().zip(&a_mat[i * dim..(i + 1) * dim]) {
                        *nj += r * aij;
                    }
                }
            }
        }
        let nonlinear = params.links.iter().any(|l| l.backlash > 0.0)
            || params.coulomb.iter().any(|c| *c > 0.0);
        let b = params.input_gain / params.inertia[params.input];
        let relative_degree =
            (0..n).find_map(|k| (rows[k * dim + m + params.input] * b != 0.0).then_some(k + 1));
        let mut train = PhysicalTrain {
            params,
            rows,
            reduced: false,
            relative_degree,
            nonlinear,
            second: None,
            linear: Vec::new(),
            measured: n,
        };
        if relative_degree.is_some_and(|r| r < n)
            && let Some(rows) = reduced_rows(&a_mat, &train.params, &train.rows)
        {
            train.rows = rows;
            train.reduced = true;
        }
        train.linear = a_mat;
        Ok(train)
    }

    /// The output derivatives along the true (nonlinear) flow with u = d = 0, which is exact
    /// for y^(k), k < n, when the relative degree is n: y' and y'' come from the true vector
    /// field f(z) (dead zone and Coulomb friction included), and the higher ones from the
    /// local Jacobian J of the piecewise-affine part, w_1 = f(z), w_k = J w_(k-1). This is the
    /// state a perfect observer of the true plant reports; Coulomb friction is taken as
    /// locally constant in J (its smoothed slope near zero velocity is not physical).
    fn local_derivatives(&self, t: f64, z: &[f64], out: &mut [f64]) {
        let p = &self.params;
        let m = p.inertia.len();
        let dim = 2 * m;
        let mut w = vec![0.0; dim];
        self.derivative(t, z, 0.0, 0.0, &mut w);
        // J = [[0, I], [-M^-1 K_loc, -M^-1 D]], with a link's stiffness off inside its dead zone.
        let mut jac = vec![0.0; dim * dim];
        for i in 0..m {
            jac[i * dim + m + i] = 1.0;
            jac[(m + i) * dim + m + i] -= p.damping[i] / p.inertia[i];
        }
        for l in &p.links {
            let delta = l.ga * z[l.a] - l.gb * z[l.b];
            let k = if delta.abs() > l.backlash {
                l.stiffness
            } else {
                0.0
            };
            for (off, c) in [(0, k), (m, l.damping)] {
                let (a, b) = (l.a, l.b);
                jac[(m + a) * dim + off + a] -= c * l.ga * l.ga / p.inertia[a];
                jac[(m + a) * dim + off + b] += c * l.ga * l.gb / p.inertia[a];
                jac[(m + b) * dim + off + a] += c * l.ga * l.gb / p.inertia[b];
                jac[(m + b) * dim + off + b] -= c * l.gb * l.gb / p.inertia[b];
            }
        }
        // The measured combination: y, or the reduced form's n_0 h (row 0).
        let pick = |v: &[f64]| -> f64 {
            if self.reduced {
                self.rows[..dim].iter().zip(v).map(|(r, x)| r * x).sum()
            } else {
                v[p.output]
            }
        };
        out[0] = pick(z);
        let mut next = vec![0.0; dim];
        for (k, o) in out.iter_mut().enumerate().skip(1) {
            if k > 1 {
                for (i, nx) in next.iter_mut().enumerate() {
                    *nx = jac[i * dim..(i + 1) * dim]
                        .iter()
                        .zip(&w)
                        .map(|(a, b)| a * b)
                        .sum();
                }
                std::mem::swap(&mut w, &mut next);
            }
            *o = pick(&w);
        }
    }

    /// With a second sensor on the body whose angle is `ratio` q\[`coordinate`\]
    /// ([`Plant::second_reading`]; a coordinate out of range reads NaN).
    #[must_use]
    pub fn with_second_reading(mut self, coordinate: usize, ratio: f64) -> Self {
        self.second = Some((coordinate, ratio));
        self
    }

    /// The same train measured by a controller of the lower order `n` (a design that takes
    /// some of its couplings as rigid): the state it reads is y .. y^(n-1), exact where the
    /// train's relative degree is its order (no zeros), which it must be. `Err` with the reason
    /// where it is not, or `n` is above the train's order.
    pub fn with_measured_order(mut self, n: usize) -> Result<Self, String> {
        let order = 2 * self.params.inertia.len();
        if n > order || self.reduced || self.relative_degree != Some(order) {
            return Err(format!(
                "the train simulated with its compliance has y / u of relative degree {} \
                 and order {order}: only a train without zeros (no damper, the output at the \
                 chain's far end) is measured by a design of order {n}",
                self.relative_degree
                    .map_or_else(|| "none".to_owned(), |r| r.to_string())
            ));
        }
        self.measured = n;
        Ok(self)
    }

    /// The parameters.
    pub fn params(&self) -> &TrainParams {
        &self.params
    }

    /// The row of the measured state's entry k (length 2m), for k < n: C A^k of the linear part,
    /// or with a relative degree below n the reduced form's n_0 h A^k; `None` otherwise.
    pub fn normal_row(&self, k: usize) -> Option<&[f64]> {
        let dim = 2 * self.params.inertia.len();
        self.rows.get(k * dim..(k + 1) * dim)
    }

    /// The normal form of the linear part (no backlash or Coulomb friction) from the train's own
    /// matrices: y^(n) = sum_k f_k y^(k) + g u with C A^n = sum_k f_k C A^k and
    /// g = C A^(n-1) B, n = 2m. Computed in time-scaled coordinates (A / sigma, the rates
    /// scaled by sigma, sigma the largest row sum of |A|) so that the powers of A stay in range.
    /// `None` where the relative degree is below n or the numbers are singular or not finite.
    pub fn normal_coefficients(&self) -> Option<(Vec<f64>, f64)> {
        use nalgebra::{DMatrix, DVector};
        let p = &self.params;
        let m = p.inertia.len();
        let n = 2 * m;
        if self.relative_degree != Some(n) || self.linear.len() != n * n {
            return None;
        }
        let a = DMatrix::from_row_slice(n, n, &self.linear);
        let sigma = a
            .row_iter()
            .map(|r| r.iter().map(|v| v.abs()).sum::<f64>())
            .fold(0.0, f64::max);
        if !(sigma > 0.0 && sigma.is_finite()) {
            return None;
        }
        let a_s = &a / sigma;
        // rows[k] = C (A / sigma)^k, k = 0..n.
        let mut rows = DMatrix::<f64>::zeros(n + 1, n);
        rows[(0, p.output)] = 1.0;
        for k in 1..=n {
            let next = rows.row(k - 1) * &a_s;
            rows.set_row(k, &next);
        }
        let mut col = DMatrix::<f64>::identity(n, n);
        for j in m..n {
            col[(j, j)] = sigma;
        }
        let t = rows.rows(0, n) * &col;
        let last = rows.row(n) * &col;
        let fs = t.transpose().lu().solve(&last.transpose())?;
        let f: Vec<f64> = (0..n).map(|k| fs[k] * sigma.powi((n - k) as i32)).collect();
        let mut b = DVector::<f64>::zeros(n);
        b[m + p.input] = p.input_gain / p.inertia[p.input];
        let g = rows.row(n - 1).dot(&b.transpose()) * sigma.powi(n as i32 - 1);
        (f.iter().all(|v| v.is_finite()) && g.is_finite()).then_some((f, g))
    }

    /// The relative degree r of the linear part from u to y: the smallest r with
    /// C A^(r-1) B exactly nonzero, `None` if there is none up to n (e.g. `input_gain` = 0).
    pub fn relative_degree(&self) -> Option<usize> {
        self.relative_degree
    }
}

impl Plant for PhysicalTrain {
    fn dim(&self) -> usize {
        2 * self.params.inertia.len()
    }

    fn derivative(&self, _t: f64, z: &[f64], u: f64, d: f64, dz: &mut [f64]) {
        let p = &self.params;
        let m = p.inertia.len();
        if z.len() != 2 * m || dz.len() != 2 * m {
            dz.fill(f64::NAN);
            return;
        }
        let (q, v) = z.split_at(m);
        let (dq, dv) = dz.split_at_mut(m);
        dq.copy_from_slice(v);
        for j in 0..m {
            let mut f = -p.damping[j] * v[j] + p.disturbance_gain[j] * d;
            if p.coulomb[j] != 0.0 {
                f -= p.coulomb[j] * (v[j] / COULOMB_V_EPS).tanh();
            }
            dv[j] = f;
        }
        dv[p.input] += p.input_gain * u;
        for l in &p.links {
            let delta = l.ga * q[l.a] - l.gb * q[l.b];
            let rate = l.ga * v[l.a] - l.gb * v[l.b];
            let f = l.stiffness * dead_zone(delta, l.backlash) + l.damping * rate;
            dv[l.a] -= l.ga * f;
            dv[l.b] += l.gb * f;
        }
        for (a, j) in dv.iter_mut().zip(&p.inertia) {
            *a /= j;
        }
    }

    fn output(&self, z: &[f64]) -> f64 {
        if z.len() == self.dim() {
            z[self.params.output]
        } else {
            f64::NAN
        }
    }

    fn normal_state(&self, t: f64, z: &[f64], out: &mut [f64]) {
        let dim = self.dim();
        if z.len() != dim || out.len() != self.measured {
            out.fill(f64::NAN);
            return;
        }
        if self.nonlinear {
            self.local_derivatives(t, z, out);
            return;
        }
        for (o, row) in out.iter_mut().zip(self.rows.chunks_exact(dim)) {
            *o = row.iter().zip(z).map(|(r, x)| r * x).sum();
        }
    }

    fn order(&self) -> usize {
        self.measured
    }

    fn fastest_mode(&self) -> Option<f64> {
        let n = self.dim();
        (self.linear.len() == n * n).then(|| {
            nalgebra::DMatrix::from_row_slice(n, n, &self.linear)
                .complex_eigenvalues()
                .iter()
                .map(|l| l.norm())
                .fold(0.0, f64::max)
        })
    }

    fn second_reading(&self, z: &[f64]) -> Option<f64> {
        self.second.map(|(k, ratio)| {
            if z.len() == self.dim() && k < self.params.inertia.len() {
                ratio * z[k]
            } else {
                f64::NAN
            }
        })
    }
}
