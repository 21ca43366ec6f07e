use super::language::{Expr, Math};
use super::number::Number;
use egg::{Id, Language, RecExpr, Symbol};

/// What a symbol's derivative is in one differentiation.
enum Seed {
    /// d/dx: 1 for `x`, 0 for every other symbol.
    Partial(String),
    /// d/dt: 1 for `t`, `s'` for the time-varying symbols, 0 for constants.
    Time(Box<dyn Fn(&str) -> bool>),
}

/// Builds derivative nodes, folding the trivial zeros and ones as it goes.
struct Builder {
    rec: RecExpr<Math>,
}

impl Builder {
    fn num(&mut self, n: i128) -> Id {
        self.rec.add(Math::Num(Number::int(n)))
    }
    fn is_num(&self, id: Id, n: i128) -> bool {
        matches!(&self.rec[id], Math::Num(x) if *x == Number::int(n))
    }
    fn add(&mut self, a: Option<Id>, b: Option<Id>) -> Option<Id> {
        match (a, b) {
            (None, x) | (x, None) => x,
            (Some(a), Some(b)) => Some(self.rec.add(Math::Add([a, b]))),
        }
    }
    fn sub(&mut self, a: Option<Id>, b: Option<Id>) -> Option<Id> {
        match (a, b) {
            (x, None) => x,
            (None, Some(b)) => Some(self.rec.add(Math::Neg([b]))),
            (Some(a), Some(b)) => Some(self.rec.add(Math::Sub([a, b]))),
        }
    }
    /// `a * db` with `db` possibly zero.
    fn mul(&mut self, a: Id, db: Option<Id>) -> Option<Id> {
        let db = db?;
        if self.is_num(db, 1) {
            return Some(a);
        }
        if self.is_num(a, 1) {
            return Some(db);
        }
        Some(self.rec.add(Math::Mul([a, db])))
    }
    fn div(&mut self, da: Option<Id>, b: Id) -> Option<Id> {
        let da = da?;
        Some(self.rec.add(Math::Div([da, b])))
    }
}

fn derive(e: &Expr, seed: &Seed) -> Expr {
    let mut b = Builder {
        rec: RecExpr::default(),
    };
    let nodes = e.rec().as_ref();
    // val[i]: the node i copied into the output; der[i]: its derivative (None = 0).
    let mut val: Vec<Id> = Vec::with_capacity(nodes.len());
    let mut der: Vec<Option<Id>> = Vec::with_capacity(nodes.len());
    for node in nodes {
        let copied = b
            .rec
            .add(node.clone().map_children(|c| val[usize::from(c)]));
        let v = |id: &Id| val[usize::from(*id)];
        let d = |id: &Id| der[usize::from(*id)];
        let dv = match node {
            Math::Num(_) => None,
            Math::Symbol(s) => match seed {
                Seed::Partial(x) if s.as_str() == x => Some(b.num(1)),
                Seed::Partial(_) => None,
                Seed::Time(_) if s.as_str() == "t" => Some(b.num(1)),
                Seed::Time(varying) if varying(s.as_str()) => {
                    let sym = b.rec.add(Math::Symbol(Symbol::from(s.as_str())));
                    Some(b.rec.add(Math::Dt([sym])))
                }
                Seed::Time(_) => None,
            },
            Math::Add([x, y]) => b.add(d(x), d(y)),
            Math::Sub([x, y]) => b.sub(d(x), d(y)),
            Math::Neg([x]) => b.sub(None, d(x)),
            Math::Mul([x, y]) => {
                let l = b.mul(v(y), d(x));
                let r = b.mul(v(x), d(y));
                b.add(l, r)
            }
            Math::Div([x, y]) => {
                // (x/y)' = x'/y - x y'/y^2
                let l = b.div(d(x), v(y));
                let two = b.num(2);
                let ysq = b.rec.add(Math::Pow([v(y), two]));
                let xdy = b.mul(v(x), d(y));
                let r = b.div(xdy, ysq);
                b.sub(l, r)
            }
            Math::Pow([x, y]) => match (&nodes[usize::from(*y)], d(y)) {
                (Math::Num(n), _) => {
                    // (x^n)' = n x^(n-1) x'
                    let n1 = n.checked_sub(&Number::one());
                    match n1 {
                        Some(n1) => {
                            let e = b.rec.add(Math::Num(n1));
                            let p = if n1.is_one() {
                                v(x)
                            } else {
                                b.rec.add(Math::Pow([v(x), e]))
                            };
                            let c = b.rec.add(Math::Num(*n));
                            let cp = b.rec.add(Math::Mul([c, p]));
                            b.mul(cp, d(x))
                        }
                        None => Some(b.rec.add(Math::Num(Number::zero()))),
                    }
                }
                (_, dy) => {
                    // (x^y)' = x^y (y' ln x + y x'/x)
                    let ln = b.rec.add(Math::Log([v(x)]));
                    let l = b.mul(ln, dy);
                    let ydx = b.mul(v(y), d(x));
                    let r = b.div(ydx, v(x));
                    let s = b.add(l, r);
                    b.mul(copied, s)
                }
            },
            Math::Sin([x]) => {
                let c = b.rec.add(Math::Cos([v(x)]));
                b.mul(c, d(x))
            }
            Math::Cos([x]) => {
                let s = b.rec.add(Math::Sin([v(x)]));
                let m = b.mul(s, d(x));
                b.sub(None, m)
            }
            Math::Tan([x]) => {
                let c = b.rec.add(Math::Cos([v(x)]));
                let two = b.num(2);
                let c2 = b.rec.add(Math::Pow([c, two]));
                b.div(d(x), c2)
            }
            Math::Exp([x]) => b.mul(copied, d(x)),
            Math::Log([x]) => b.div(d(x), v(x)),
            Math::Sqrt([x]) => {
                let two = b.num(2);
                let t = b.rec.add(Math::Mul([two, copied]));
                b.div(d(x), t)
            }
            Math::Dt([x]) => match seed {
                Seed::Time(_) => Some(b.rec.add(Math::Dt([copied]))),
                Seed::Partial(_) => d(x).map(|dx| b.rec.add(Math::Dt([dx]))),
            },
        };
        val.push(copied);
        der.push(dv);
    }
    let root = der.last().copied().flatten();
    match root {
        Some(r) => Expr::from_rec(RecExpr::from(b.rec.as_ref()[..=usize::from(r)].to_vec()))
            .map(|e| e.subexpr(e.root()))
            .unwrap_or_else(|| Expr::num(Number::zero())),
        None => Expr::num(Number::zero()),
    }
}

impl Expr {
    /// The partial derivative with respect to the symbol `x` (every other symbol constant).
    ///
    /// ```
    /// use gearforge_core::expr::Expr;
    /// let d = Expr::parse("x^3 + sin(2*x)").unwrap().diff("x");
    /// let v = d.eval(&|s: &str| (s == "x").then_some(0.0)).unwrap();
    /// assert_eq!(v, 2.0);
    /// ```
    pub fn diff(&self, x: &str) -> Expr {
        derive(self, &Seed::Partial(x.to_owned()))
    }

    /// The total time derivative: `t` has derivative 1, each symbol for which `varying` is
    /// true has derivative `s'`, every other symbol is constant.
    ///
    /// ```
    /// use gearforge_core::expr::Expr;
    /// let d = Expr::parse("k*phi^2").unwrap().time_derivative(|s| s == "phi");
    /// assert_eq!(d.to_string(), "k*(2*phi*phi')");
    /// ```
    pub fn time_derivative(&self, varying: impl Fn(&str) -> bool + 'static) -> Expr {
        derive(self, &Seed::Time(Box::new(varying)))
    }
}
