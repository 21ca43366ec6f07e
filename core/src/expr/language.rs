use super::number::Number;
use egg::{Id, Language, RecExpr, Symbol, define_language};
use std::collections::BTreeSet;
use std::fmt;

define_language! {
    /// The nodes of the expression language.
    ///
    /// `d` is the time derivative: the text `phi1''` is `(d (d phi1))`.
    pub enum Math {
        "+" = Add([Id; 2]),
        "-" = Sub([Id; 2]),
        "*" = Mul([Id; 2]),
        "/" = Div([Id; 2]),
        "^" = Pow([Id; 2]),
        "neg" = Neg([Id; 1]),
        "sin" = Sin([Id; 1]),
        "cos" = Cos([Id; 1]),
        "tan" = Tan([Id; 1]),
        "exp" = Exp([Id; 1]),
        "log" = Log([Id; 1]),
        "sqrt" = Sqrt([Id; 1]),
        "d" = Dt([Id; 1]),
        Num(Number),
        Symbol(Symbol),
    }
}

/// The names of the functions of the language, in the order of [`Math`].
pub const FUNCTIONS: [&str; 6] = ["sin", "cos", "tan", "exp", "log", "sqrt"];

impl Math {
    /// Builds the function node `name(arg)`, if `name` is one of [`FUNCTIONS`].
    pub fn function(name: &str, arg: Id) -> Option<Math> {
        Some(match name {
            "sin" => Math::Sin([arg]),
            "cos" => Math::Cos([arg]),
            "tan" => Math::Tan([arg]),
            "exp" => Math::Exp([arg]),
            "log" => Math::Log([arg]),
            "sqrt" => Math::Sqrt([arg]),
            _ => return None,
        })
    }

    /// The function name of a function node.
    pub fn function_name(&self) -> Option<&'static str> {
        Some(match self {
            Math::Sin(_) => "sin",
            Math::Cos(_) => "cos",
            Math::Tan(_) => "tan",
            Math::Exp(_) => "exp",
            Math::Log(_) => "log",
            Math::Sqrt(_) => "sqrt",
            _ => return None,
        })
    }
}

/// An expression: an egg [`RecExpr`] over [`Math`], its root the last node.
///
/// ```
/// use gearforge_core::expr::Expr;
/// let e = Expr::parse("-x^2 + phi1''").unwrap();
/// assert_eq!(e.to_string(), "-x^2 + phi1''");
/// assert_eq!(e.sexp(), "(+ (neg (^ x 2)) (d (d phi1)))");
/// ```
#[derive(Clone, PartialEq, Eq, Hash)]
pub struct Expr(RecExpr<Math>);

impl fmt::Debug for Expr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Expr({})", self)
    }
}

impl Expr {
    /// Wraps a non-empty [`RecExpr`] (its root is its last node).
    pub fn from_rec(rec: RecExpr<Math>) -> Option<Expr> {
        (!rec.as_ref().is_empty()).then_some(Expr(rec))
    }

    /// The underlying egg expression.
    pub fn rec(&self) -> &RecExpr<Math> {
        &self.0
    }

    /// The root node's id.
    pub fn root(&self) -> Id {
        Id::from(self.0.as_ref().len() - 1)
    }

    /// The node at `id`.
    pub fn node(&self, id: Id) -> &Math {
        &self.0[id]
    }

    /// The s-expression form (egg's own syntax).
    pub fn sexp(&self) -> String {
        self.0.to_string()
    }

    /// A number.
    pub fn num(n: Number) -> Expr {
        let mut rec = RecExpr::default();
        rec.add(Math::Num(n));
        Expr(rec)
    }

    /// A symbol.
    pub fn sym(name: &str) -> Expr {
        let mut rec = RecExpr::default();
        rec.add(Math::Symbol(Symbol::from(name)));
        Expr(rec)
    }

    /// `op(self, other)` for a binary node constructor such as `Math::Add`.
    pub fn binary(&self, other: &Expr, op: fn([Id; 2]) -> Math) -> Expr {
        let mut rec = self.0.clone();
        let a = self.root();
        let b = append(&mut rec, other);
        rec.add(op([a, b]));
        Expr(rec)
    }

    /// `op(self)` for a unary node constructor such as `Math::Neg`.
    pub fn unary(&self, op: fn([Id; 1]) -> Math) -> Expr {
        let mut rec = self.0.clone();
        let a = self.root();
        rec.add(op([a]));
        Expr(rec)
    }

    /// `self + o`.
    pub fn add(&self, o: &Expr) -> Expr {
        self.binary(o, Math::Add)
    }
    /// `self - o`.
    pub fn sub(&self, o: &Expr) -> Expr {
        self.binary(o, Math::Sub)
    }
    /// `self * o`.
    pub fn mul(&self, o: &Expr) -> Expr {
        self.binary(o, Math::Mul)
    }
    /// `self / o`.
    pub fn div(&self, o: &Expr) -> Expr {
        self.binary(o, Math::Div)
    }
    /// `self ^ o`.
    pub fn pow(&self, o: &Expr) -> Expr {
        self.binary(o, Math::Pow)
    }
    /// `-self`.
    pub fn neg(&self) -> Expr {
        self.unary(Math::Neg)
    }

    /// `t0 ± t1 ± t2 ...` (left-nested), built into one expression in linear time; `negate[0]`
    /// makes the first term `-t0`. Empty: 0.
    pub fn signed_sum(terms: &[(bool, Expr)]) -> Expr {
        let mut b = Builder::default();
        let mut acc: Option<Id> = None;
        for (neg, t) in terms {
            let id = b.append(t);
            acc = Some(b.signed(acc, *neg, id));
        }
        b.finish()
    }

    /// Every symbol that occurs, sorted (a symbol under a derivative counts).
    pub fn symbols(&self) -> BTreeSet<String> {
        self.0
            .as_ref()
            .iter()
            .filter_map(|n| match n {
                Math::Symbol(s) => Some(s.as_str().to_owned()),
                _ => None,
            })
            .collect()
    }

    /// Whether the expression contains a time derivative.
    pub fn has_derivative(&self) -> bool {
        self.0.as_ref().iter().any(|n| matches!(n, Math::Dt(_)))
    }

    /// The sub-expression rooted at `id`, as an expression of its own.
    pub fn subexpr(&self, id: Id) -> Expr {
        let mut rec = RecExpr::default();
        copy_into(&mut rec, &self.0, id);
        Expr(rec)
    }

    /// Replaces every symbol for which `f` returns an expression by that expression.
    pub fn substitute(&self, f: &dyn Fn(&str) -> Option<Expr>) -> Expr {
        let mut out = RecExpr::default();
        let mut map: Vec<Id> = Vec::with_capacity(self.0.as_ref().len());
        for node in self.0.as_ref() {
            let id = match node {
                Math::Symbol(s) => match f(s.as_str()) {
                    Some(e) => append(&mut out, &e),
                    None => out.add(node.clone()),
                },
                other => out.add(other.clone().map_children(|c| map[usize::from(c)])),
            };
            map.push(id);
        }
        Expr(out)
    }
}

/// An expression built node by node, children before parents, in one buffer (no copy of the
/// growing expression per operation, as [`Expr::binary`] makes).
#[derive(Debug, Default)]
pub struct Builder(RecExpr<Math>);

impl Builder {
    /// A node whose children are already in the builder.
    pub fn push(&mut self, node: Math) -> Id {
        self.0.add(node)
    }
    /// A copy of `e`; its root's id.
    pub fn append(&mut self, e: &Expr) -> Id {
        append(&mut self.0, e)
    }
    /// The running sum `acc ± term` (`±term` for the first term, `acc` `None`).
    pub fn signed(&mut self, acc: Option<Id>, neg: bool, term: Id) -> Id {
        match acc {
            None if neg => self.push(Math::Neg([term])),
            None => term,
            Some(a) if neg => self.push(Math::Sub([a, term])),
            Some(a) => self.push(Math::Add([a, term])),
        }
    }
    /// The expression (rooted at the last node); 0 when empty.
    pub fn finish(self) -> Expr {
        if self.0.as_ref().is_empty() {
            Expr::num(Number::zero())
        } else {
            Expr(self.0)
        }
    }
}

/// Appends `src` to `dst`, returning the id of `src`'s root in `dst`.
pub(crate) fn append(dst: &mut RecExpr<Math>, src: &Expr) -> Id {
    let offset = dst.as_ref().len();
    for node in src.0.as_ref() {
        dst.add(
            node.clone()
                .map_children(|c| Id::from(usize::from(c) + offset)),
        );
    }
    Id::from(dst.as_ref().len() - 1)
}

/// Copies the sub-expression of `src` rooted at `id` into `dst`; returns its new id.
fn copy_into(dst: &mut RecExpr<Math>, src: &RecExpr<Math>, id: Id) -> Id {
    // Iterative: collect reachable nodes in index order (children precede parents).
    let n = usize::from(id) + 1;
    let mut reach = vec![false; n];
    reach[usize::from(id)] = true;
    for i in (0..n).rev() {
        if reach[i] {
            for c in src[Id::from(i)].children() {
                reach[usize::from(*c)] = true;
            }
        }
    }
    let mut map = vec![Id::from(0usize); n];
    let mut last = Id::from(0usize);
    for i in 0..n {
        if reach[i] {
            last = dst.add(
                src[Id::from(i)]
                    .clone()
                    .map_children(|c| map[usize::from(c)]),
            );
            map[i] = last;
        }
    }
    last
}
