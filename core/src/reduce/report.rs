//! The derivation as text, JSON and LaTeX.
//!
//! JSON schema (stable; keys sorted):
//!
//! ```text
//! {
//!   "model": str, "source": "train" | "equations" | "normal_form", "order": n,
//!   "output": str, "states": [str; n],
//!   "theta_f": [C; n],          // coefficient of x1 first
//!   "theta_g": C,
//!   "lumped": [{"name", "expr", "nominal", "interval": [lo, hi], "sign"}],
//!   "equations": [{"coordinate", "text"}],
//!   "steps": [{"coordinate", "from_equation_of", "terms": [{"derivative": k, "expr"}]}],
//!   "relative_degree": r,       // n minus the number of zeros
//!   "zeros": [{"coupling", "key", "expr", "nominal", "interval": [lo, hi]}],
//!   "internal_zeros": null | {"bodies": [str], "coefficients": [{"expr", "nominal",
//!                     "interval": [lo, hi]}]}   // the polynomial beyond an inner output
//! }
//! With zeros (damped couplings), y / u = theta_g prod_k (1 - s / z_k) / (s^n - sum_k
//! theta_f[k] s^(k-1)): theta_f is exact and theta_g is the numerator's value at s = 0.
//! C = {"expr": infix, "known": bool, "nominal": number, "interval": [lo, hi],
//!      "sign": "+" | "-" | null,
//!      "affine": {"constant": infix, "lumped": [{"name", "coefficient": infix}]}}
//! ```
//!
//! Infix text uses `+ - * / ^`, parentheses, numbers, parameter names and
//! `sin cos tan exp log sqrt`.

use super::simplify;
use super::structure::{Coefficient, NormalForm};
use super::{Derivation, Frac};
use crate::expr::{Expr, Interval};
use serde_json::{Value, json};

fn num(x: f64) -> Value {
    serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number)
}

fn interval(iv: &Interval) -> Value {
    json!([num(iv.lo()), num(iv.hi())])
}

fn sign(s: Option<i8>) -> Value {
    match s {
        Some(1) => json!("+"),
        Some(_) => json!("-"),
        None => Value::Null,
    }
}

fn coefficient(nf: &NormalForm, c: &Coefficient) -> Value {
    json!({
        "expr": c.expr.to_string(),
        "known": c.known,
        "nominal": num(c.nominal),
        "interval": interval(&c.interval),
        "sign": sign(c.sign),
        "affine": {
            "constant": c.constant.0.to_string(),
            "lumped": c.lumped.iter().map(|(j, e, _)| json!({
                "name": nf.lumped[*j].name,
                "coefficient": e.to_string(),
            })).collect::<Vec<_>>(),
        },
    })
}

fn frac_text(f: &Frac, d: &Derivation) -> String {
    frac_expr(f, d).to_string()
}

fn frac_expr(f: &Frac, d: &Derivation) -> Expr {
    simplify::simplify(f, &d.normal_form.atoms).unwrap_or_else(|_| f.to_expr(&d.normal_form.atoms))
}

/// The derivation as JSON (pretty-printed, final newline).
pub fn to_json(d: &Derivation) -> String {
    let nf = &d.normal_form;
    let v = json!({
        "model": d.model,
        "source": d.source,
        "order": nf.order,
        "output": nf.output,
        "states": nf.states,
        "theta_f": nf.theta_f.iter().map(|c| coefficient(nf, c)).collect::<Vec<_>>(),
        "theta_g": coefficient(nf, &nf.theta_g),
        "lumped": nf.lumped.iter().map(|l| json!({
            "name": l.name,
            "expr": l.expr.to_string(),
            "nominal": num(l.nominal),
            "interval": interval(&l.interval),
            "sign": sign(l.sign),
        })).collect::<Vec<_>>(),
        "equations": d.equations.iter().map(|e| json!({"coordinate": e.coordinate, "text": e.text})).collect::<Vec<_>>(),
        "steps": d.steps.iter().map(|s| json!({
            "coordinate": s.coordinate,
            "from_equation_of": s.from_equation_of,
            "terms": s.terms.iter().map(|(k, f)| json!({"derivative": k, "expr": frac_text(f, d)})).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
        "relative_degree": nf.relative_degree(),
        "zeros": nf.zeros.iter().map(|z| json!({
            "coupling": z.coupling,
            "key": z.key,
            "expr": z.expr.to_string(),
            "nominal": num(z.nominal),
            "interval": interval(&z.interval),
        })).collect::<Vec<_>>(),
        "internal_zeros": nf.internal.as_ref().map(|z| json!({
            "bodies": z.bodies,
            "coefficients": z.coefficients.iter().map(|(e, v, iv)| json!({
                "expr": e.to_string(),
                "nominal": num(*v),
                "interval": interval(iv),
            })).collect::<Vec<_>>(),
        })),
    });
    let mut s = serde_json::to_string_pretty(&v).unwrap_or_default();
    s.push('\n');
    s
}

fn deriv_name(y: &str, k: usize) -> String {
    format!("{y}{}", "'".repeat(k))
}

fn fmt_iv(iv: &Interval) -> String {
    format!("[{:.6e}, {:.6e}]", iv.lo(), iv.hi())
}

/// The derivation as a person would write it.
pub fn to_text(d: &Derivation) -> String {
    let nf = &d.normal_form;
    let mut out = String::new();
    out.push_str(&format!(
        "model {} (from its {} description)\n",
        d.model, d.source
    ));
    if !d.equations.is_empty() {
        out.push_str("\nequations of motion\n");
        for e in &d.equations {
            out.push_str(&format!("  [{}]  {}\n", e.coordinate, e.text));
        }
    }
    if !d.steps.is_empty() {
        out.push_str("\nelimination (far end first)\n");
        for s in &d.steps {
            let terms: Vec<String> = s
                .terms
                .iter()
                .map(|(k, f)| format!("({})*{}", frac_text(f, d), deriv_name(&nf.output, *k)))
                .collect();
            out.push_str(&format!(
                "  the equation of {} gives {} = {}\n",
                s.from_equation_of,
                s.coordinate,
                terms.join(" + ")
            ));
        }
    }
    out.push_str(&format!(
        "\nnormal form (order {}), x = ({})\n",
        nf.order,
        nf.states.join(", ")
    ));
    out.push_str(&format!(
        "  x{}' = sum_k theta_f[k]*x_k + theta_g*u + d\n",
        nf.order
    ));
    let line = |name: String, c: &Coefficient| {
        format!(
            "  {name:<12} = {}\n  {:<12}   {}, nominal {:.6e}, interval {}{}\n",
            c.expr,
            "",
            if c.is_zero() {
                "zero"
            } else if c.known {
                "known"
            } else {
                "unknown"
            },
            c.nominal,
            fmt_iv(&c.interval),
            match c.sign {
                Some(1) => ", positive",
                Some(_) => ", negative",
                None => "",
            }
        )
    };
    for (k, c) in nf.theta_f.iter().enumerate() {
        out.push_str(&line(format!("theta_f[{}]", k + 1), c));
    }
    out.push_str(&line("theta_g".into(), &nf.theta_g));
    if let Some(z) = &nf.internal {
        out.push_str(&format!(
            "\nzeros of y / u beyond the output (relative degree {} < {}): the roots of A(s) = sum_k a_k s^k, the part of the chain beyond the output ({}) held at the output; stable over the box (Kharitonov)\n",
            nf.relative_degree(),
            nf.order,
            z.bodies.join(", ")
        ));
        for (k, (e, v, iv)) in z.coefficients.iter().enumerate() {
            out.push_str(&format!(
                "  a_{k} = {e}, nominal {v:.6e}, interval {}\n",
                fmt_iv(iv)
            ));
        }
    }
    if !nf.zeros.is_empty() {
        out.push_str(&format!(
            "\nzeros of y / u (relative degree {} < {}): y / u = theta_g prod_k (1 - s/z_k) / (s^{} - sum_k theta_f[k] s^(k-1))\n",
            nf.relative_degree(),
            nf.order,
            nf.order
        ));
        for z in &nf.zeros {
            out.push_str(&format!(
                "  z = {}, nominal {:.6e}, interval {}, negative over the box ({})\n",
                z.expr,
                z.nominal,
                fmt_iv(&z.interval),
                z.coupling
            ));
        }
    }
    out.push_str(&format!("\nlumped unknowns ({})\n", nf.lumped.len()));
    for l in &nf.lumped {
        out.push_str(&format!(
            "  {} = {}, nominal {:.6e}, interval {}\n",
            l.name,
            l.expr,
            l.nominal,
            fmt_iv(&l.interval)
        ));
    }
    out.push_str("\naffine structure (theta = k0 + sum k_j * lumped_j, every k known)\n");
    let affine = |name: String, c: &Coefficient| {
        let mut parts = Vec::new();
        if c.constant.1 != 0.0 || c.lumped.is_empty() {
            parts.push(c.constant.0.to_string());
        }
        for (j, e, v) in &c.lumped {
            let l = &nf.lumped[*j].name;
            parts.push(if *v == 1.0 && e.to_string() == "1" {
                l.clone()
            } else {
                format!("({e})*{l}")
            });
        }
        format!("  {name:<12} = {}\n", parts.join(" + "))
    };
    for (k, c) in nf.theta_f.iter().enumerate() {
        out.push_str(&affine(format!("theta_f[{}]", k + 1), c));
    }
    out.push_str(&affine("theta_g".into(), &nf.theta_g));
    out
}

/// The derivation as a compilable LaTeX fragment (needs amsmath).
pub fn to_latex(d: &Derivation) -> String {
    let nf = &d.normal_form;
    let y = crate::expr::Expr::sym(&nf.output).to_latex();
    let mut out = String::new();
    out.push_str(&format!(
        "% @generated by gearforge {} (derivation of model {})\n",
        env!("CARGO_PKG_VERSION"),
        d.model
    ));
    if !d.equations.is_empty() {
        out.push_str("\\paragraph{Equations of motion}\n\\begin{align*}\n");
        for (i, e) in d.equations.iter().enumerate() {
            let (l, r) = e.text.split_once(" = ").unwrap_or((&e.text, "0"));
            let lt = Expr::parse(l).map(|x| x.to_latex()).unwrap_or_default();
            let rt = Expr::parse(r).map(|x| x.to_latex()).unwrap_or_default();
            let end = if i + 1 < d.equations.len() {
                " \\\\"
            } else {
                ""
            };
            out.push_str(&format!("  {lt} &= {rt}{end}\n"));
        }
        out.push_str("\\end{align*}\n");
    }
    if !d.steps.is_empty() {
        out.push_str("\\paragraph{Elimination}\n\\begin{align*}\n");
        for (i, s) in d.steps.iter().enumerate() {
            let mut acc: Option<Expr> = None;
            for (k, f) in &s.terms {
                let mut yk = Expr::sym(&nf.output);
                for _ in 0..*k {
                    yk = yk.unary(crate::expr::Math::Dt);
                }
                let term = frac_expr(f, d).mul(&yk);
                acc = Some(match acc {
                    None => term,
                    Some(a) => a.add(&term),
                });
            }
            let rhs = acc.map(|e| e.to_latex()).unwrap_or_else(|| "0".into());
            let end = if i + 1 < d.steps.len() { " \\\\" } else { "" };
            out.push_str(&format!(
                "  {} &= {rhs}{end}\n",
                Expr::sym(&s.coordinate).to_latex()
            ));
        }
        out.push_str("\\end{align*}\n");
    }
    out.push_str(&format!(
        "\\paragraph{{Normal form}} With $x = ({})$, $\\dot x_k = x_{{k+1}}$ and\n\\begin{{align*}}\n",
        (0..nf.order)
            .map(|k| {
                let mut e = Expr::sym(&nf.output);
                for _ in 0..k {
                    e = e.unary(crate::expr::Math::Dt);
                }
                e.to_latex()
            })
            .collect::<Vec<_>>()
            .join(", ")
    ));
    let _ = y;
    for (k, c) in nf.theta_f.iter().enumerate() {
        out.push_str(&format!(
            "  \\theta_{{f,{}}} &= {} \\\\\n",
            k + 1,
            c.expr.to_latex()
        ));
    }
    out.push_str(&format!(
        "  \\theta_g &= {}\n\\end{{align*}}\n",
        nf.theta_g.expr.to_latex()
    ));
    if let Some(z) = &nf.internal {
        out.push_str(&format!(
            "\\paragraph{{Zeros beyond the output}} Relative degree {} $<$ {}: the roots of $A(s) = \\sum_k a_k s^k$ (the bodies {} held at the output), stable over the box, with\n\\begin{{align*}}\n",
            nf.relative_degree(),
            nf.order,
            z.bodies.join(", ")
        ));
        for (k, (e, _, iv)) in z.coefficients.iter().enumerate() {
            let end = if k + 1 < z.coefficients.len() {
                " \\\\"
            } else {
                ""
            };
            out.push_str(&format!(
                "  a_{{{k}}} &= {} \\in [{:.4e}, {:.4e}]{end}\n",
                e.to_latex(),
                iv.lo(),
                iv.hi()
            ));
        }
        out.push_str("\\end{align*}\n");
    }
    if !nf.zeros.is_empty() {
        out.push_str(&format!(
            "\\paragraph{{Zeros}} Relative degree {} $<$ {}: $y/u = \\theta_g \\prod_k (1 - s/z_k) / (s^{{{}}} - \\sum_k \\theta_{{f,k}} s^{{k-1}})$ with\n\\begin{{align*}}\n",
            nf.relative_degree(),
            nf.order,
            nf.order
        ));
        for (i, z) in nf.zeros.iter().enumerate() {
            let end = if i + 1 < nf.zeros.len() { " \\\\" } else { "" };
            out.push_str(&format!(
                "  z_{{{}}} &= {} \\in [{:.4e}, {:.4e}]{end}\n",
                i + 1,
                z.expr.to_latex(),
                z.interval.lo(),
                z.interval.hi()
            ));
        }
        out.push_str("\\end{align*}\n");
    }
    if !nf.lumped.is_empty() {
        out.push_str("\\paragraph{Lumped unknowns}\n\\begin{align*}\n");
        for (i, l) in nf.lumped.iter().enumerate() {
            let end = if i + 1 < nf.lumped.len() { " \\\\" } else { "" };
            out.push_str(&format!(
                "  {} &= {} \\in [{:.4e}, {:.4e}]{end}\n",
                crate::expr::latex_symbol(&l.name),
                l.expr.to_latex(),
                l.interval.lo(),
                l.interval.hi()
            ));
        }
        out.push_str("\\end{align*}\n");
    }
    out
}
