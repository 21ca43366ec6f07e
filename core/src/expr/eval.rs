use super::interval::Interval;
use super::language::{Expr, Math};
use super::number::Number;
use thiserror::Error;

/// Why an expression could not be evaluated.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
pub enum EvalError {
    /// A symbol without a value.
    #[error("no value for symbol `{0}`")]
    UnknownSymbol(String),
    /// A time derivative, which has no value without a trajectory.
    #[error("a time derivative cannot be evaluated to a number")]
    Derivative,
}

/// The arithmetic an expression can be evaluated in (f64, intervals).
pub(crate) trait Value: Clone {
    fn number(n: &Number) -> Self;
    fn add(&self, o: &Self) -> Self;
    fn sub(&self, o: &Self) -> Self;
    fn mul(&self, o: &Self) -> Self;
    fn div(&self, o: &Self) -> Self;
    /// `self^o`; `exponent` is the exact exponent when it is a literal number.
    fn pow(&self, o: &Self, exponent: Option<&Number>) -> Self;
    fn neg(&self) -> Self;
    fn apply(&self, f: &Math) -> Self;
}

impl Value for f64 {
    fn number(n: &Number) -> Self {
        n.to_f64()
    }
    fn add(&self, o: &Self) -> Self {
        self + o
    }
    fn sub(&self, o: &Self) -> Self {
        self - o
    }
    fn mul(&self, o: &Self) -> Self {
        self * o
    }
    fn div(&self, o: &Self) -> Self {
        self / o
    }
    fn pow(&self, o: &Self, exponent: Option<&Number>) -> Self {
        match exponent.and_then(Number::to_integer) {
            Some(k) if k.unsigned_abs() <= 64 => self.powi(k as i32),
            _ => self.powf(*o),
        }
    }
    fn neg(&self) -> Self {
        -self
    }
    fn apply(&self, f: &Math) -> Self {
        match f {
            Math::Sin(_) => self.sin(),
            Math::Cos(_) => self.cos(),
            Math::Tan(_) => self.tan(),
            Math::Exp(_) => self.exp(),
            Math::Log(_) => self.ln(),
            Math::Sqrt(_) => self.sqrt(),
            _ => f64::NAN,
        }
    }
}

/// Evaluates bottom-up (a [`egg::RecExpr`] lists children before parents: no recursion).
pub(crate) fn fold<V: Value>(e: &Expr, env: &dyn Fn(&str) -> Option<V>) -> Result<V, EvalError> {
    fold_symbols(e, &|s: egg::Symbol| env(s.as_str()))
}

/// [`fold`] with the symbols' values looked up by interned symbol (no string per lookup).
pub(crate) fn fold_symbols<V: Value>(
    e: &Expr,
    env: &dyn Fn(egg::Symbol) -> Option<V>,
) -> Result<V, EvalError> {
    let nodes = e.rec().as_ref();
    let mut vals: Vec<V> = Vec::with_capacity(nodes.len());
    for node in nodes {
        let v = |id: &egg::Id| &vals[usize::from(*id)];
        let value = match node {
            Math::Num(n) => V::number(n),
            Math::Symbol(s) => {
                env(*s).ok_or_else(|| EvalError::UnknownSymbol(s.as_str().to_owned()))?
            }
            Math::Add([a, b]) => v(a).add(v(b)),
            Math::Sub([a, b]) => v(a).sub(v(b)),
            Math::Mul([a, b]) => v(a).mul(v(b)),
            Math::Div([a, b]) => v(a).div(v(b)),
            Math::Pow([a, b]) => {
                let exact = match &nodes[usize::from(*b)] {
                    Math::Num(n) => Some(n),
                    _ => None,
                };
                v(a).pow(v(b), exact)
            }
            Math::Neg([a]) => v(a).neg(),
            Math::Dt(_) => return Err(EvalError::Derivative),
            f @ (Math::Sin([a])
            | Math::Cos([a])
            | Math::Tan([a])
            | Math::Exp([a])
            | Math::Log([a])
            | Math::Sqrt([a])) => v(a).apply(f),
        };
        vals.push(value);
    }
    vals.pop().ok_or(EvalError::Derivative)
}

impl Expr {
    /// Evaluates with the symbol values `env` gives.
    ///
    /// ```
    /// use gearforge_core::expr::Expr;
    /// let e = Expr::parse("1 + 0.4*sin(0.5*t)").unwrap();
    /// let v = e.eval(&|s: &str| (s == "t").then_some(std::f64::consts::PI)).unwrap();
    /// assert!((v - 1.4).abs() < 1e-15);
    /// ```
    pub fn eval(&self, env: &dyn Fn(&str) -> Option<f64>) -> Result<f64, EvalError> {
        fold(self, env)
    }

    /// [`eval`](Expr::eval) with the values given as `(symbol, value)` pairs, looked up by
    /// interned symbol: for evaluating many large expressions at one point (a model has tens of
    /// parameters, so a scan of the pairs beats resolving or hashing a string per occurrence).
    ///
    /// ```
    /// use gearforge_core::expr::Expr;
    /// let e = Expr::parse("a*b + a").unwrap();
    /// let point = [(egg::Symbol::from("a"), 2.0), (egg::Symbol::from("b"), 3.0)];
    /// assert_eq!(e.eval_at(&point).unwrap(), 8.0);
    /// ```
    pub fn eval_at(&self, point: &[(egg::Symbol, f64)]) -> Result<f64, EvalError> {
        fold_symbols(self, &|s| {
            point.iter().find(|(k, _)| *k == s).map(|(_, v)| *v)
        })
    }

    /// [`eval_interval`](Expr::eval_interval) with the intervals given as `(symbol, interval)`
    /// pairs, looked up by interned symbol (as [`eval_at`](Expr::eval_at)).
    pub fn eval_interval_at(
        &self,
        box_: &[(egg::Symbol, Interval)],
    ) -> Result<Interval, EvalError> {
        fold_symbols(self, &|s| {
            box_.iter().find(|(k, _)| *k == s).map(|(_, v)| *v)
        })
    }

    /// Encloses the expression's value when every symbol lies in the interval `env` gives.
    ///
    /// ```
    /// use gearforge_core::expr::{Expr, Interval};
    /// let e = Expr::parse("c*cos(delta)^2").unwrap();
    /// let iv = e.eval_interval(&|s: &str| match s {
    ///     "c" => Some(Interval::new(1.0, 2.0)),
    ///     "delta" => Some(Interval::new(0.0, 0.1)),
    ///     _ => None,
    /// }).unwrap();
    /// assert!(iv.lo() <= 0.1f64.cos().powi(2) && iv.hi() >= 2.0);
    /// assert!(iv.lo() > 0.0);
    /// ```
    pub fn eval_interval(
        &self,
        env: &dyn Fn(&str) -> Option<Interval>,
    ) -> Result<Interval, EvalError> {
        fold(self, env)
    }
}
