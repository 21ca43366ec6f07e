#![allow(clippy::unwrap_used)]
//! The expression language: precedence, unary minus, powers, functions, primes, errors with
//! columns, evaluation, differentiation, intervals, and print-then-parse identity.

use gearforge_core::expr::{Expr, Interval};
use proptest::prelude::*;

#[test]
fn precedence_table() {
    let table = [
        ("a + b*c", "(+ a (* b c))"),
        ("a*b + c", "(+ (* a b) c)"),
        ("a - b - c", "(- (- a b) c)"),
        ("a / b / c", "(/ (/ a b) c)"),
        ("a / b * c", "(* (/ a b) c)"),
        ("a^b^c", "(^ a (^ b c))"),
        ("-a^2", "(neg (^ a 2))"),
        ("(-a)^2", "(^ (neg a) 2)"),
        ("2^-1", "(^ 2 (neg 1))"),
        ("a*-b", "(* a (neg b))"),
        ("a - -b", "(- a (neg b))"),
        ("--a", "(neg (neg a))"),
        ("-a*b", "(* (neg a) b)"),
        ("x''", "(d (d x))"),
        ("x'^2", "(^ (d x) 2)"),
        ("(x + y)'", "(d (+ x y))"),
        ("cos(delta)^2", "(^ (cos delta) 2)"),
        ("sin(0.5*t)", "(sin (* 0.5 t))"),
        (
            "sqrt(x)*exp(-x)/log(y)",
            "(/ (* (sqrt x) (exp (neg x))) (log y))",
        ),
        ("tan ( x )", "(tan x)"),
        ("1e-4*x", "(* 0.0001 x)"),
        (
            "c*r1^2*cos(delta)^2*(phi1 - r2/r1*phi2)",
            "(* (* (* c (^ r1 2)) (^ (cos delta) 2)) (- phi1 (* (/ r2 r1) phi2)))",
        ),
    ];
    for (text, sexp) in table {
        let e = Expr::parse(text).unwrap_or_else(|err| panic!("{text}: {err}"));
        assert_eq!(e.sexp(), sexp, "{text}");
    }
}

#[test]
fn printing_uses_fewest_parentheses() {
    let table = [
        ("((a)) + ((b*c))", "a + b*c"),
        ("a - (b - c)", "a - (b - c)"),
        ("(a - b) - c", "a - b - c"),
        ("a/(b*c)", "a/(b*c)"),
        ("(a^b)^c", "(a^b)^c"),
        ("-(a*b)", "-(a*b)"),
        ("J1*phi1'' + b1*phi1'", "J1*phi1'' + b1*phi1'"),
        ("(x+y)''", "(x + y)''"),
    ];
    for (text, printed) in table {
        assert_eq!(Expr::parse(text).unwrap().to_string(), printed, "{text}");
    }
}

#[test]
fn errors_name_the_column() {
    let table = [
        ("", 1, "expected an expression"),
        ("a +", 4, "found the end"),
        ("a + * b", 5, "operand before `*`"),
        ("2 * (x + 1", 11, "unclosed `(` opened at column 5"),
        ("x)", 2, "unmatched `)`"),
        ("foo(x)", 1, "unknown function `foo`"),
        ("cos x", 1, "needs an argument"),
        ("a $ b", 3, "found `$`"),
        ("2x", 2, "cannot follow the number"),
        ("1.2.3", 1, "not a number"),
        ("+a", 1, "unary `+`"),
        ("a b", 3, "found `b`"),
        ("()", 2, "before `)`"),
        ("f(", 3, "found the end"),
    ];
    for (text, column, needle) in table {
        let err = Expr::parse(text).expect_err(text);
        assert_eq!(err.column, column, "{text}: {err}");
        assert!(err.message.contains(needle), "{text}: {err}");
    }
}

#[test]
fn deep_nesting_is_refused_not_overflowed() {
    // Within the length bound, so that the depth bound is what refuses them.
    let deep = format!("{}x{}", "(".repeat(4_000), ")".repeat(4_000));
    let err = Expr::parse(&deep).unwrap_err();
    assert!(err.message.contains("nested deeper"), "{err}");
    let minus = format!("{}x", "-".repeat(9_000));
    assert!(
        Expr::parse(&minus)
            .unwrap_err()
            .message
            .contains("nested deeper")
    );
    let powers = format!("x{}", "^x".repeat(4_000));
    assert!(
        Expr::parse(&powers)
            .unwrap_err()
            .message
            .contains("nested deeper")
    );
    // Past it, the length bound refuses before any parsing.
    let long = format!("{}x{}", "(".repeat(100_000), ")".repeat(100_000));
    let err = Expr::parse(&long).unwrap_err();
    assert_eq!(err.column, gearforge_core::expr::MAX_LEN + 1);
    assert!(err.message.contains("longer than"), "{err}");
}

fn env(s: &str) -> Option<f64> {
    match s {
        "x" => Some(0.7),
        "y" => Some(-1.3),
        "t" => Some(2.0),
        _ => None,
    }
}

#[test]
fn evaluation_matches_closed_forms() {
    let (x, y, t) = (0.7f64, -1.3f64, 2.0f64);
    let table: [(&str, f64); 8] = [
        ("x + y*t", x + y * t),
        ("-x^2", -(x * x)),
        ("x^-2", 1.0 / (x * x)),
        ("2^0.5", 2f64.sqrt()),
        ("sin(x)*cos(y) - tan(x)", x.sin() * y.cos() - x.tan()),
        ("exp(y)/log(t)", y.exp() / t.ln()),
        ("sqrt(t)/(x - y)", t.sqrt() / (x - y)),
        ("1 + 0.4*sin(0.5*t)", 1.0 + 0.4 * (0.5 * t).sin()),
    ];
    for (text, want) in table {
        let got = Expr::parse(text).unwrap().eval(&env).unwrap();
        assert!(
            (got - want).abs() <= 1e-14 * want.abs().max(1.0),
            "{text}: {got} vs {want}"
        );
    }
    assert!(Expr::parse("z + 1").unwrap().eval(&env).is_err());
    assert!(Expr::parse("x'").unwrap().eval(&env).is_err());
}

#[test]
fn differentiation_matches_finite_differences() {
    let cases = [
        "x^3 - 2*x",
        "sin(x)*cos(2*x)",
        "x/(1 + x^2)",
        "exp(-x)*sqrt(x)",
        "log(x)^2",
        "tan(x)",
        "x^x",
        "-(x*y)^2",
    ];
    for text in cases {
        let e = Expr::parse(text).unwrap();
        let d = e.diff("x");
        let at = |x: f64| {
            e.eval(&|s: &str| match s {
                "x" => Some(x),
                other => env(other),
            })
            .unwrap()
        };
        let x0 = 0.7;
        let h = 1e-6;
        let fd = (at(x0 + h) - at(x0 - h)) / (2.0 * h);
        let sym = d.eval(&env).unwrap();
        assert!(
            (fd - sym).abs() < 1e-6 * fd.abs().max(1.0),
            "{text}: d = {d}, {sym} vs {fd}"
        );
    }
}

#[test]
fn time_derivative_of_a_reference() {
    // w = sin(0.1 t): w'''' = 1e-4 sin(0.1 t)
    let mut w = Expr::parse("sin(0.1*t)").unwrap();
    for _ in 0..4 {
        w = w.time_derivative(|_| false);
    }
    let t = 3.0f64;
    let got = w.eval(&|s: &str| (s == "t").then_some(t)).unwrap();
    assert!((got - 1e-4 * (0.1 * t).sin()).abs() < 1e-16, "{w}");
    let d = Expr::parse("k*phi^2")
        .unwrap()
        .time_derivative(|s| s == "phi");
    assert_eq!(d.to_string(), "k*(2*phi*phi')");
}

#[test]
fn intervals_enclose_sampled_values() {
    let cases = [
        "c*cos(delta)^2",
        "c*r1*r2*cos(delta)^2/(J1*J2)",
        "sin(delta)*c - r1",
        "-(b1/J1 + b2/J2)",
        "sqrt(c)*exp(-delta)",
        "tan(delta)^3 - c*delta",
    ];
    let ranges = [
        ("c", 0.5, 2.0),
        ("delta", -0.4, 1.5),
        ("r1", 0.01, 0.03),
        ("r2", 0.04, 0.05),
        ("J1", 1.0, 1.5),
        ("J2", 2.0, 3.0),
        ("b1", 0.1, 0.2),
        ("b2", 0.0, 0.3),
    ];
    let iv = |s: &str| {
        ranges
            .iter()
            .find(|r| r.0 == s)
            .map(|r| Interval::new(r.1, r.2))
    };
    for text in cases {
        let e = Expr::parse(text).unwrap();
        let bound = e.eval_interval(&iv).unwrap();
        for k in 0..200usize {
            let f = |i: usize| ((k * (i + 3) * 7919) % 1000) as f64 / 999.0;
            let val = |s: &str| {
                let i = ranges.iter().position(|r| r.0 == s)?;
                let r = ranges[i];
                Some(r.1 + (r.2 - r.1) * f(i))
            };
            let v = e.eval(&val).unwrap();
            assert!(bound.contains(v), "{text}: {v} outside {bound:?}");
        }
    }
    // Over [-0.4, 1.9], cos(delta)^2 reaches 0 (at pi/2): no sign can be proven.
    let g = Expr::parse("c*cos(delta)^2").unwrap();
    let wide = g.eval_interval(&|s: &str| match s {
        "c" => Some(Interval::new(0.5, 2.0)),
        "delta" => Some(Interval::new(-0.4, 1.9)),
        _ => None,
    });
    assert_eq!(wide.unwrap().sign(), None);
    let narrow = g.eval_interval(&|s: &str| match s {
        "c" => Some(Interval::new(0.5, 2.0)),
        "delta" => Some(Interval::new(0.3, 0.4)),
        _ => None,
    });
    assert_eq!(narrow.unwrap().sign(), Some(1));
}

fn arb_expr() -> impl Strategy<Value = String> {
    let leaf = prop_oneof![
        "[a-z][a-z0-9_]{0,3}".prop_filter("not a function name", |s| {
            !["sin", "cos", "tan", "exp", "log", "sqrt"].contains(&s.as_str())
        }),
        (0u32..1000, 0i32..4).prop_map(|(n, k)| {
            let x = f64::from(n) / 10f64.powi(k);
            format!("{x}")
        }),
    ];
    leaf.prop_recursive(6, 64, 2, |inner| {
        prop_oneof![
            (inner.clone(), inner.clone(), 0usize..5)
                .prop_map(|(a, b, op)| { format!("({a}){}({b})", ["+", "-", "*", "/", "^"][op]) }),
            inner.clone().prop_map(|a| format!("-({a})")),
            inner.clone().prop_map(|a| format!("({a})'")),
            (inner, 0usize..6).prop_map(|(a, f)| {
                format!("{}({a})", ["sin", "cos", "tan", "exp", "log", "sqrt"][f])
            }),
        ]
    })
}

proptest! {
    #[test]
    fn print_then_parse_is_the_identity(text in arb_expr()) {
        let e = Expr::parse(&text).unwrap();
        let printed = e.to_string();
        let back = Expr::parse(&printed).unwrap();
        prop_assert_eq!(back.sexp(), e.sexp(), "{} printed as {}", text, printed);
        prop_assert_eq!(back.to_string(), printed);
    }

    #[test]
    fn parser_never_panics(text in "\\PC{0,40}") {
        let _ = Expr::parse(&text);
    }
}

/// A sum of 300,000 terms (the expanded coefficients of long chains) prints without
/// exhausting the stack (its left spine is 300,000 deep), in text and in LaTeX.
#[test]
fn very_long_sums_print_without_deep_recursion() {
    let terms: Vec<(bool, gearforge_core::expr::Expr)> = (0..300_000)
        .map(|i| {
            (
                i % 3 == 1,
                gearforge_core::expr::Expr::sym(if i % 2 == 0 { "a" } else { "b" }),
            )
        })
        .collect();
    let e = gearforge_core::expr::Expr::signed_sum(&terms);
    let run = std::thread::Builder::new()
        .stack_size(1 << 20)
        .spawn(move || (e.to_string(), e.to_latex()))
        .expect("thread");
    let (text, latex) = run.join().expect("prints within a 1 MiB stack");
    assert!(text.starts_with("a - b + a + b - a + b"), "{}", &text[..40]);
    assert_eq!(text.matches(" - ").count(), 100_000);
    assert_eq!(
        latex.matches(" + ").count() + latex.matches(" - ").count(),
        299_999
    );
}

/// Integer powers of intervals at the extremes of i32 (|i32::MIN| is no i32) return at once.
#[test]
fn interval_powers_at_the_i32_extremes() {
    use gearforge_core::expr::Interval;
    // [2, 3]^(-2^31) is 0 to within an outward rounding; [0.5, 2] straddles 1 and gives an
    // enclosure of (0, inf).
    let tiny = Interval::new(2.0, 3.0).powi(i32::MIN);
    assert!(
        tiny.lo() <= 0.0 && tiny.hi() >= 0.0 && tiny.hi() < 1e-300,
        "{tiny:?}"
    );
    let wide = Interval::new(0.5, 2.0).powi(i32::MIN);
    assert!(wide.lo() <= 0.0 && wide.hi() == f64::INFINITY, "{wide:?}");
    let big = Interval::new(2.0, 3.0).powi(i32::MAX);
    assert!(big.lo().is_infinite() || big.lo() > 1e300, "{big:?}");
    // An ordinary negative power still encloses its value tightly.
    let inv = Interval::new(2.0, 3.0).powi(-2);
    assert!(
        inv.lo() <= 1.0 / 9.0 && inv.hi() >= 0.25 && inv.hi() - 0.25 < 1e-15,
        "{inv:?}"
    );
}

/// Taylor-mode derivatives against closed forms: the Leibniz rule for sin(2t)/(1+t) up to
/// order 16 (its symbolic derivatives swell to gigabytes), and elementary functions up to 8.
#[test]
fn taylor_derivatives_match_closed_forms() {
    let e = Expr::parse("sin(2*t)/(1+t)").unwrap();
    let t = 0.3f64;
    let d = e.derivatives("t", t, 16, &|_| None).unwrap();
    let binom = |n: u64, k: u64| (0..k).fold(1.0, |acc, i| acc * (n - i) as f64 / (i + 1) as f64);
    let fact = |n: u64| (1..=n).fold(1.0, |acc, i| acc * i as f64);
    for (k, got) in d.iter().enumerate() {
        let k = k as u64;
        let exact: f64 = (0..=k)
            .map(|j| {
                let sin_j =
                    2f64.powi(j as i32) * (2.0 * t + j as f64 * std::f64::consts::FRAC_PI_2).sin();
                let inv =
                    (-1f64).powi((k - j) as i32) * fact(k - j) / (1.0 + t).powi((k - j + 1) as i32);
                binom(k, j) * sin_j * inv
            })
            .sum();
        let scale = exact.abs().max(1.0);
        assert!(
            (got - exact).abs() <= 1e-12 * scale,
            "order {k}: {got} vs {exact}"
        );
    }
    let x = 0.7f64;
    type Exact = Box<dyn Fn(usize) -> f64>;
    let table: [(&str, Exact); 6] = [
        (
            "exp(3*t)",
            Box::new(move |k| 3f64.powi(k as i32) * (3.0 * x).exp()),
        ),
        (
            "cos(t)",
            Box::new(move |k| (x + k as f64 * std::f64::consts::FRAC_PI_2).cos()),
        ),
        (
            "log(t)",
            Box::new(move |k| match k {
                0 => x.ln(),
                k => (-1f64).powi(k as i32 - 1) * fact(k as u64 - 1) / x.powi(k as i32),
            }),
        ),
        (
            "t^5",
            Box::new(move |k| {
                if k <= 5 {
                    fact(5) / fact(5 - k as u64) * x.powi(5 - k as i32)
                } else {
                    0.0
                }
            }),
        ),
        (
            "sqrt(t)",
            Box::new(move |k| {
                // d^k t^(1/2) = (1/2)(1/2 - 1)..(1/2 - k + 1) t^(1/2 - k)
                (0..k).fold(1.0, |acc, i| acc * (0.5 - i as f64)) * x.powf(0.5 - k as f64)
            }),
        ),
        (
            "t^2.5",
            Box::new(move |k| {
                (0..k).fold(1.0, |acc, i| acc * (2.5 - i as f64)) * x.powf(2.5 - k as f64)
            }),
        ),
    ];
    for (text, exact) in table {
        let d = Expr::parse(text)
            .unwrap()
            .derivatives("t", x, 8, &|_| None)
            .unwrap();
        for (k, got) in d.iter().enumerate() {
            let want = exact(k);
            assert!(
                (got - want).abs() <= 1e-11 * want.abs().max(1.0),
                "{text} order {k}: {got} vs {want}"
            );
        }
    }
}

/// Taylor-mode and symbolic derivatives agree on expressions mixing every operation (order 5),
/// and a constant is padded with zero derivatives.
#[test]
fn taylor_derivatives_match_symbolic_ones() {
    for text in [
        "tan(0.3*t) * exp(-t^2) + 2/(3 + cos(t))",
        "sqrt(1 + t^2) * log(2 + sin(t)) - t^3/7",
        "(1 + t)^(0.5*t) + a*t",
    ] {
        let e = Expr::parse(text).unwrap();
        let env = |s: &str| match s {
            "a" => Some(1.7),
            _ => None,
        };
        let d = e.derivatives("t", 0.4, 5, &env).unwrap();
        let mut cur = e.clone();
        for (k, got) in d.iter().enumerate() {
            let want = cur
                .eval(&|s: &str| if s == "t" { Some(0.4) } else { env(s) })
                .unwrap();
            assert!(
                (got - want).abs() <= 1e-10 * want.abs().max(1.0),
                "{text} order {k}: {got} vs {want}"
            );
            cur = cur.diff("t");
        }
    }
    let c = Expr::parse("2*a")
        .unwrap()
        .derivatives("t", 1.0, 3, &|_| Some(3.0))
        .unwrap();
    assert_eq!(c, [6.0, 0.0, 0.0, 0.0]);
}
