//! The equations of motion of an `equations:` model as a plant: `M q'' + C q' + K q = b (u + d)`.

use super::error::SimError;
use super::plant::Plant;
use nalgebra::{DMatrix, DVector};

/// `z' = A z + b (u + d)` with z = (q, q'), from numeric second-order matrices; it measures the
/// output derivatives `y^(k) = C A^k z`, exact for a relative degree equal to the order 2 m.
///
/// ```
/// use gearforge_core::sim::{LinearPlant, Plant};
/// // One body: q'' + 2 q' + 3 q = 4 (u + d), output q.
/// let p = LinearPlant::new(&[vec![1.0]], &[vec![2.0]], &[vec![3.0]], &[4.0], 0).unwrap();
/// assert_eq!((p.dim(), p.order()), (2, 2));
/// let mut dz = [0.0; 2];
/// p.derivative(0.0, &[1.0, 0.5], 1.0, 0.0, &mut dz);
/// assert_eq!(dz, [0.5, 4.0 - 3.0 - 1.0]);
/// assert!(LinearPlant::new(&[vec![0.0]], &[vec![0.0]], &[vec![0.0]], &[1.0], 0).is_err());
/// ```
#[derive(Clone, Debug)]
pub struct LinearPlant {
    a: DMatrix<f64>,
    b: DVector<f64>,
    rows: DMatrix<f64>,
    output: usize,
}

impl LinearPlant {
    /// From numeric mass M, damping C and stiffness K (m x m, M invertible), the input vector b
    /// (m entries) and the index of the output coordinate (< m).
    pub fn new(
        mass: &[Vec<f64>],
        damping: &[Vec<f64>],
        stiffness: &[Vec<f64>],
        input: &[f64],
        output: usize,
    ) -> Result<LinearPlant, SimError> {
        let m = mass.len();
        for (what, x) in [
            ("mass", mass),
            ("damping", damping),
            ("stiffness", stiffness),
        ] {
            if x.len() != m {
                return Err(SimError::dims(format!("{what} matrix"), m, x.len()));
            }
            for (i, row) in x.iter().enumerate() {
                if row.len() != m {
                    return Err(SimError::dims(
                        format!("{what} matrix row {i}"),
                        m,
                        row.len(),
                    ));
                }
            }
        }
        if input.len() != m {
            return Err(SimError::dims("input vector", m, input.len()));
        }
        if output >= m {
            return Err(SimError::IndexOutOfRange {
                what: "output".into(),
                index: output,
                len: m,
            });
        }
        let mat = |x: &[Vec<f64>]| DMatrix::from_fn(m, m, |i, j| x[i][j]);
        let minv = mat(mass).try_inverse().ok_or(SimError::SingularMass)?;
        let mc = -&minv * mat(damping);
        let mk = -&minv * mat(stiffness);
        let mb = &minv * DVector::from_column_slice(input);
        let mut a = DMatrix::zeros(2 * m, 2 * m);
        let mut b = DVector::zeros(2 * m);
        for i in 0..m {
            a[(i, m + i)] = 1.0;
            for j in 0..m {
                a[(m + i, j)] = mk[(i, j)];
                a[(m + i, m + j)] = mc[(i, j)];
            }
            b[m + i] = mb[i];
        }
        let mut rows = DMatrix::zeros(2 * m, 2 * m);
        let mut row = DMatrix::<f64>::zeros(1, 2 * m);
        row[(0, output)] = 1.0;
        for k in 0..2 * m {
            rows.set_row(k, &row.row(0));
            row = &row * &a;
        }
        Ok(LinearPlant { a, b, rows, output })
    }
}

impl Plant for LinearPlant {
    fn dim(&self) -> usize {
        self.b.len()
    }
    fn derivative(&self, _t: f64, x: &[f64], u: f64, d: f64, dx: &mut [f64]) {
        if x.len() != self.b.len() || dx.len() != self.b.len() {
            dx.fill(f64::NAN);
            return;
        }
        for (i, o) in dx.iter_mut().enumerate() {
            let mut acc = self.b[i] * (u + d);
            for (j, xj) in x.iter().enumerate() {
                acc += self.a[(i, j)] * xj;
            }
            *o = acc;
        }
    }
    fn output(&self, x: &[f64]) -> f64 {
        x.get(self.output).copied().unwrap_or(f64::NAN)
    }
    fn normal_state(&self, _t: f64, x: &[f64], out: &mut [f64]) {
        if x.len() != self.b.len() || out.len() > self.b.len() {
            out.fill(f64::NAN);
            return;
        }
        for (k, o) in out.iter_mut().enumerate() {
            *o = (0..x.len()).map(|j| self.rows[(k, j)] * x[j]).sum();
        }
    }
    fn order(&self) -> usize {
        self.b.len()
    }
}
