use super::language::{Expr, Math};
use egg::Id;
use std::fmt;

// Binding strength of what a node prints as; a child printed below the strength its
// position needs gets parentheses.
const SUM: u8 = 1;
const PRODUCT: u8 = 2;
const UNARY: u8 = 3;
const POWER: u8 = 4;
const POSTFIX: u8 = 5;
const ATOM: u8 = 6;

fn strength(node: &Math) -> u8 {
    match node {
        Math::Add(_) | Math::Sub(_) => SUM,
        Math::Mul(_) | Math::Div(_) => PRODUCT,
        Math::Neg(_) => UNARY,
        Math::Pow(_) => POWER,
        Math::Dt(_) => POSTFIX,
        Math::Num(n) if n.is_negative() => UNARY,
        // Printed as `p/q` (neither an integer nor an exact decimal).
        Math::Num(n) if n.is_fraction() => PRODUCT,
        _ => ATOM,
    }
}

impl fmt::Display for Expr {
    /// The infix text, with the fewest parentheses that parse back to the same tree.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut out = String::new();
        infix(self, self.root(), 0, &mut out);
        f.write_str(&out)
    }
}

/// The left spine of a sum `((t0 ± t1) ± t2) ..`: t0, and the operators and terms after it,
/// last first.
fn sum_spine(e: &Expr, id: Id) -> (Id, Vec<(&'static str, Id)>) {
    let mut rest = Vec::new();
    let mut cur = id;
    loop {
        match e.node(cur) {
            Math::Add([a, b]) => {
                rest.push((" + ", *b));
                cur = *a;
            }
            Math::Sub([a, b]) => {
                rest.push((" - ", *b));
                cur = *a;
            }
            _ => return (cur, rest),
        }
    }
}

fn infix(e: &Expr, id: Id, need: u8, out: &mut String) {
    let node = e.node(id);
    let paren = strength(node) < need;
    if paren {
        out.push('(');
    }
    match node {
        Math::Add(_) | Math::Sub(_) => {
            // The left spine of a long sum iteratively (a sum of 10^5 terms is 10^5 deep).
            let (first, rest) = sum_spine(e, id);
            infix(e, first, SUM, out);
            for (op, b) in rest.iter().rev() {
                out.push_str(op);
                infix(e, *b, PRODUCT, out);
            }
        }
        Math::Mul([a, b]) | Math::Div([a, b]) => {
            infix(e, *a, PRODUCT, out);
            out.push(if matches!(node, Math::Mul(_)) {
                '*'
            } else {
                '/'
            });
            infix(e, *b, UNARY, out);
        }
        Math::Neg([a]) => {
            out.push('-');
            infix(e, *a, UNARY, out);
        }
        Math::Pow([a, b]) => {
            infix(e, *a, POSTFIX, out);
            out.push('^');
            infix(e, *b, UNARY, out);
        }
        Math::Dt([a]) => {
            infix(e, *a, POSTFIX, out);
            out.push('\'');
        }
        Math::Num(n) => {
            use std::fmt::Write;
            let _ = write!(out, "{n}");
        }
        Math::Symbol(s) => out.push_str(s.as_str()),
        f => {
            out.push_str(f.function_name().unwrap_or("?"));
            out.push('(');
            infix(e, f.children()[0], 0, out);
            out.push(')');
        }
    }
    if paren {
        out.push(')');
    }
}

use egg::Language;

impl Expr {
    /// The expression as LaTeX math (without the surrounding `$`).
    ///
    /// ```
    /// use gearforge_core::expr::Expr;
    /// let e = Expr::parse("c*cos(delta)^2/(J1*J2) + phi2''").unwrap();
    /// assert_eq!(e.to_latex(), r"\frac{c \cos^{2}\left(\delta\right)}{J_{1} J_{2}} + \ddot{\varphi}_{2}");
    /// ```
    pub fn to_latex(&self) -> String {
        let mut out = String::new();
        latex(self, self.root(), 0, &mut out);
        out
    }
}

const GREEK: [&str; 24] = [
    "alpha", "beta", "gamma", "delta", "epsilon", "zeta", "eta", "theta", "iota", "kappa",
    "lambda", "mu", "nu", "xi", "pi", "rho", "sigma", "tau", "upsilon", "phi", "chi", "psi",
    "omega", "Omega",
];

/// A symbol name as LaTeX: `J1` -> `J_{1}`, `phi2` -> `\varphi_{2}`, `theta_f` -> `\theta_{f}`.
pub fn latex_symbol(name: &str) -> String {
    let (stem, sub) = match name.split_once('_') {
        Some((a, b)) => (a, b.to_owned()),
        None => {
            let cut = name.trim_end_matches(|c: char| c.is_ascii_digit()).len();
            (&name[..cut], name[cut..].to_owned())
        }
    };
    let stem_tex = if stem == "phi" {
        r"\varphi".to_owned()
    } else if GREEK.contains(&stem) {
        format!(r"\{stem}")
    } else if stem.chars().count() > 1 {
        format!(r"\mathrm{{{stem}}}")
    } else {
        stem.to_owned()
    };
    if sub.is_empty() {
        stem_tex
    } else {
        format!("{stem_tex}_{{{}}}", sub.replace('_', r"\_"))
    }
}

fn latex(e: &Expr, id: Id, need: u8, out: &mut String) {
    let node = e.node(id);
    // Fractions and function calls delimit themselves.
    let own = match node {
        Math::Div(_) => ATOM,
        other => strength(other),
    };
    let paren = own < need;
    if paren {
        out.push_str(r"\left(");
    }
    match node {
        Math::Add(_) | Math::Sub(_) => {
            let (first, rest) = sum_spine(e, id);
            latex(e, first, SUM, out);
            for (op, b) in rest.iter().rev() {
                out.push_str(op);
                latex(e, *b, PRODUCT, out);
            }
        }
        Math::Mul([a, b]) => {
            latex(e, *a, PRODUCT, out);
            let numeric_next = matches!(e.node(*b), Math::Num(_));
            out.push_str(if numeric_next { r" \cdot " } else { " " });
            latex(e, *b, UNARY, out);
        }
        Math::Div([a, b]) => {
            out.push_str(r"\frac{");
            latex(e, *a, 0, out);
            out.push_str("}{");
            latex(e, *b, 0, out);
            out.push('}');
        }
        Math::Neg([a]) => {
            out.push('-');
            latex(e, *a, UNARY, out);
        }
        Math::Pow([a, b]) => {
            // f(x)^k is written f^{k}(x), as is usual.
            if let Some(name) = e.node(*a).function_name() {
                out.push_str(&format!(r"\{name}^{{"));
                latex(e, *b, 0, out);
                out.push_str(r"}\left(");
                latex(e, e.node(*a).children()[0], 0, out);
                out.push_str(r"\right)");
            } else {
                latex(e, *a, POSTFIX, out);
                out.push_str("^{");
                latex(e, *b, 0, out);
                out.push('}');
            }
        }
        Math::Dt(_) => {
            let mut order = 0;
            let mut inner = id;
            while let Math::Dt([x]) = e.node(inner) {
                order += 1;
                inner = *x;
            }
            let mut body = String::new();
            latex(e, inner, POSTFIX, &mut body);
            // Put the dot over the stem, keep the subscript outside.
            let (stem, sub) = match body.find("_{") {
                Some(i) if matches!(e.node(inner), Math::Symbol(_)) => {
                    (body[..i].to_owned(), body[i..].to_owned())
                }
                _ => (body.clone(), String::new()),
            };
            match order {
                1 => out.push_str(&format!(r"\dot{{{stem}}}{sub}")),
                2 => out.push_str(&format!(r"\ddot{{{stem}}}{sub}")),
                3 => out.push_str(&format!(r"\dddot{{{stem}}}{sub}")),
                k => out.push_str(&format!("{body}^{{({k})}}")),
            }
        }
        Math::Num(n) => {
            let s = n.to_string();
            match s.split_once('/') {
                Some((p, q)) => out.push_str(&format!(r"\frac{{{p}}}{{{q}}}")),
                None => out.push_str(&s),
            }
        }
        Math::Symbol(s) => out.push_str(&latex_symbol(s.as_str())),
        f => {
            let name = f.function_name().unwrap_or("?");
            if name == "sqrt" {
                out.push_str(r"\sqrt{");
                latex(e, f.children()[0], 0, out);
                out.push('}');
            } else {
                out.push_str(&format!(r"\{name}\left("));
                latex(e, f.children()[0], 0, out);
                out.push_str(r"\right)");
            }
        }
    }
    if paren {
        out.push_str(r"\right)");
    }
}
