//! Random model structures and random mutations of model text.

use crate::SAMPLES;
use proptest::prelude::*;

// ---------------------------------------------------------------------------------------------
// Random model structures.

/// A number as YAML: mostly ordinary magnitudes, sometimes an edge case.
pub(crate) fn num() -> impl Strategy<Value = f64> {
    prop_oneof![
        20 => (-3i32..=3, 1u32..=9).prop_map(|(e, m)| f64::from(m) * 10f64.powi(e)),
        1 => prop::sample::select(vec![0.0, -1.0, 1e-300, 1e300, -0.5, 2.5e-7]),
    ]
}

#[derive(Clone, Debug)]
pub(crate) enum Param {
    Known(f64),
    /// nominal, lo, hi: usually lo < nominal < hi, sometimes not.
    Unknown(f64, f64, f64),
}

pub(crate) fn param() -> impl Strategy<Value = Param> {
    prop_oneof![
        3 => num().prop_map(Param::Known),
        1 => (num(), 1u32..=4, 0u32..=29).prop_map(|(nom, spread, bad)| {
            let w = f64::from(spread) * 0.1 * nom.abs();
            match bad {
                0 => Param::Unknown(nom, nom + w, nom - w), // empty range
                1 => Param::Unknown(nom + 2.0 * w + 1.0, nom - w, nom + w), // nominal outside
                2 => Param::Unknown(nom, -nom.abs() - 1.0, nom.abs() + 1.0), // crosses zero
                _ => Param::Unknown(nom, nom - w, nom + w),
            }
        }),
    ]
}

pub(crate) fn yaml_num(x: f64) -> String {
    // `{:?}` of an f64 round-trips and is a valid YAML float (1e-300, 0.001, 2.5).
    format!("{x:?}")
}

/// `p` made valid: a positive ordinary magnitude, a proper range around the nominal.
pub(crate) fn clean(p: &Param) -> Param {
    let fix = |v: f64| {
        let a = v.abs();
        if (1e-4..=1e4).contains(&a) { a } else { 1.0 }
    };
    match p {
        Param::Known(v) => Param::Known(fix(*v)),
        Param::Unknown(n, _, _) => {
            let n = fix(*n);
            Param::Unknown(n, 0.7 * n, 1.3 * n)
        }
    }
}

pub(crate) fn render_param(name: &str, p: &Param, ok: bool) -> String {
    let cleaned;
    let p = if ok {
        cleaned = clean(p);
        &cleaned
    } else {
        p
    };
    match p {
        Param::Known(v) => format!("  {name}: {{ value: {} }}\n", yaml_num(*v)),
        Param::Unknown(n, lo, hi) => format!(
            "  {name}: {{ nominal: {}, range: [{}, {}] }}\n",
            yaml_num(*n),
            yaml_num(*lo),
            yaml_num(*hi)
        ),
    }
}

#[derive(Clone, Debug)]
pub(crate) enum Coupling {
    Mesh(Param, Param, Param),
    Shaft(Param, Option<Param>),
    Rigid(Param),
}

pub(crate) fn coupling() -> impl Strategy<Value = Coupling> {
    prop_oneof![
        (param(), param(), param()).prop_map(|(a, b, k)| Coupling::Mesh(a, b, k)),
        (param(), prop::option::weighted(0.15, param())).prop_map(|(k, d)| Coupling::Shaft(k, d)),
        param().prop_map(Coupling::Rigid),
    ]
}

#[derive(Clone, Debug)]
pub(crate) struct Body {
    pub(crate) inertia: Param,
    pub(crate) damping: Option<Param>,
}

pub(crate) fn body() -> impl Strategy<Value = Body> {
    (param(), prop::option::weighted(0.5, param()))
        .prop_map(|(inertia, damping)| Body { inertia, damping })
}

#[derive(Clone, Debug)]
pub(crate) enum Plant {
    /// Bodies b1..bk in a chain, couplings between neighbours, input and output indices.
    Train(Vec<Body>, Vec<Coupling>, usize, usize),
    /// theta_f (entries: 0, a number or a parameter), theta_g.
    NormalForm(Vec<Option<Param>>, Param),
}

pub(crate) fn plant() -> impl Strategy<Value = Plant> {
    prop_oneof![
        3 => prop_oneof![1 => Just(1usize), 6 => 2usize..=5]
            .prop_flat_map(|k| {
                (
                    prop::collection::vec(body(), k),
                    prop::collection::vec(coupling(), k - 1),
                    prop_oneof![9 => Just(0usize), 1 => 0..k],
                    prop_oneof![9 => Just(k - 1), 1 => 0..k],
                )
            })
            .prop_map(|(b, c, i, o)| Plant::Train(b, c, i, o)),
        1 => (1usize..=4)
            .prop_flat_map(|n| {
                (
                    prop::collection::vec(prop::option::of(param()), n),
                    param(),
                )
            })
            .prop_map(|(f, g)| Plant::NormalForm(f, g)),
    ]
}

#[derive(Clone, Debug)]
pub(crate) struct Controller {
    /// The pole (all poles equal); the surface length is off by `surface_off`.
    pub(crate) pole: f64,
    pub(crate) surface_off: i32,
    pub(crate) coefficients: bool,
    pub(crate) gain: f64,
    pub(crate) function: u8,
    pub(crate) width: f64,
    pub(crate) per_coefficient: bool,
    /// The theta_g gain of per_coefficient adaptation.
    pub(crate) gamma: Option<f64>,
    pub(crate) adapt_gain: f64,
    pub(crate) projection: bool,
    pub(crate) sigma: Option<f64>,
    pub(crate) sample_time: f64,
    pub(crate) limit: Option<f64>,
    pub(crate) bound: f64,
}

pub(crate) fn controller() -> impl Strategy<Value = Controller> {
    (
        (
            prop_oneof![9 => prop::sample::select(vec![-1.0, -5.0, -20.0, -40.0]), 1 => Just(0.5)],
            prop_oneof![9 => Just(0i32), 1 => -1i32..=1],
            prop::bool::weighted(0.2),
            prop_oneof![9 => prop::sample::select(vec![1.0, 10.0, 1e3, 1e6]), 1 => Just(0.01)],
            0u8..3,
            prop_oneof![9 => prop::sample::select(vec![0.05, 1.0, 1e3]), 1 => Just(0.0)],
        ),
        (
            (
                any::<bool>(),
                prop::option::weighted(0.8, prop::sample::select(vec![0.1, 1e-6])),
            ),
            prop::sample::select(vec![1e-9, 1e-3, 1.0, 50.0]),
            prop::bool::weighted(0.7),
            prop::option::weighted(0.2, prop::sample::select(vec![0.0, 0.1, 1.0])),
            prop::sample::select(vec![1e-4, 1e-3, 1e-2]),
            prop::option::weighted(0.4, prop::sample::select(vec![1.0, 10.0, 1e3])),
            prop::sample::select(vec![0.1, 0.5]),
        ),
    )
        .prop_map(
            |(
                (pole, surface_off, coefficients, gain, function, width),
                (
                    (per_coefficient, gamma),
                    adapt_gain,
                    projection,
                    sigma,
                    sample_time,
                    limit,
                    bound,
                ),
            )| Controller {
                pole,
                surface_off,
                coefficients,
                gain,
                function,
                width,
                per_coefficient,
                gamma,
                adapt_gain,
                projection,
                sigma,
                sample_time,
                limit,
                bound,
            },
        )
}

pub(crate) fn binom(n: usize, k: usize) -> f64 {
    (0..k).fold(1.0, |acc, i| acc * (n - i) as f64 / (i + 1) as f64)
}

/// The whole model text.
pub(crate) fn render(plant: &Plant, c: &Controller, ref_kind: u8, ok: bool) -> String {
    let render_param = |name: &str, p: &Param| render_param(name, p, ok);
    let mut params = String::new();
    let mut body = String::new();
    let order = match plant {
        Plant::Train(bodies, couplings, input, output) => {
            body.push_str("train:\n  bodies:\n");
            for (i, b) in bodies.iter().enumerate() {
                params.push_str(&render_param(&format!("J{i}"), &b.inertia));
                let damping = match &b.damping {
                    Some(d) => {
                        params.push_str(&render_param(&format!("b{i}"), d));
                        format!(", damping: b{i}")
                    }
                    None => String::new(),
                };
                body.push_str(&format!("    - {{ name: w{i}, inertia: J{i}{damping} }}\n"));
            }
            body.push_str(if couplings.is_empty() {
                "  couplings: []\n"
            } else {
                "  couplings:\n"
            });
            let mut rigid = 0;
            for (i, cp) in couplings.iter().enumerate() {
                let ends = format!("from: w{i}, to: w{}", i + 1);
                match cp {
                    Coupling::Mesh(a, b, k) => {
                        params.push_str(&render_param(&format!("ra{i}"), a));
                        params.push_str(&render_param(&format!("rb{i}"), b));
                        params.push_str(&render_param(&format!("k{i}"), k));
                        body.push_str(&format!(
                            "    - {{ kind: mesh, {ends}, radii: [ra{i}, rb{i}], stiffness: k{i} }}\n"
                        ));
                    }
                    Coupling::Shaft(k, d) => {
                        params.push_str(&render_param(&format!("k{i}"), k));
                        let damping = match d {
                            Some(d) => {
                                params.push_str(&render_param(&format!("c{i}"), d));
                                format!(", damping: c{i}")
                            }
                            None => String::new(),
                        };
                        body.push_str(&format!(
                            "    - {{ kind: shaft, {ends}, stiffness: k{i}{damping} }}\n"
                        ));
                    }
                    Coupling::Rigid(r) => {
                        rigid += 1;
                        params.push_str(&render_param(&format!("i{i}"), r));
                        body.push_str(&format!(
                            "    - {{ kind: rigid_mesh, {ends}, ratio: i{i} }}\n"
                        ));
                    }
                }
            }
            body.push_str(&format!("  input: w{input}\n  output: w{output}\n"));
            2 * (bodies.len() - rigid)
        }
        Plant::NormalForm(f, g) => {
            let mut terms = Vec::new();
            for (i, t) in f.iter().enumerate() {
                match t {
                    Some(p) => {
                        params.push_str(&render_param(&format!("f{i}"), p));
                        terms.push(format!("f{i}"));
                    }
                    None => terms.push("\"0\"".to_owned()),
                }
            }
            params.push_str(&render_param("g", g));
            body.push_str(&format!(
                "normal_form:\n  order: {}\n  theta_f: [{}]\n  theta_g: g\n",
                f.len(),
                terms.join(", ")
            ));
            f.len()
        }
    };
    let len = (order as i32 - 1 + c.surface_off).max(0) as usize;
    let surface = if c.coefficients {
        // The coefficients of (l - pole)^(n-1): a_k = C(n-1, k) (-pole)^(n-1-k), k < n-1.
        let a: Vec<String> = (0..len)
            .map(|k| yaml_num(binom(len, k) * (-c.pole).powi((len - k) as i32)))
            .collect();
        format!("{{ coefficients: [{}] }}", a.join(", "))
    } else {
        format!("{{ poles: [{}] }}", vec![yaml_num(c.pole); len].join(", "))
    };
    let function = ["sign", "saturation", "tanh"][usize::from(c.function)];
    let width = if c.function == 0 {
        String::new()
    } else {
        format!(", width: {}", yaml_num(c.width))
    };
    let mut adaptation = format!(
        "{{ structure: {}, gain: {}, projection: {}",
        if c.per_coefficient {
            "per_coefficient"
        } else {
            "lumped"
        },
        yaml_num(c.adapt_gain),
        if c.projection { "auto" } else { "none" }
    );
    if let Some(g) = c.gamma.filter(|_| c.per_coefficient) {
        adaptation.push_str(&format!(", gamma: {}", yaml_num(g)));
    }
    if let Some(s) = c.sigma {
        adaptation.push_str(&format!(", sigma: {}", yaml_num(s)));
    }
    adaptation.push_str(" }");
    let limit = c
        .limit
        .map(|l| format!("  actuator_limit: {}\n", yaml_num(l)))
        .unwrap_or_default();
    let reference = match ref_kind {
        0 => "{ kind: sine, amplitude: 1, frequency: 1 }",
        1 => "{ kind: smooth_step, amplitude: 1, rise_time: 0.01 }",
        _ => "{ kind: expression, expr: \"0.5*sin(3*t) + 0.1*t\" }",
    };
    format!(
        "name: fm\ndescription: \"a random model\"\nparameters:\n{params}{body}\
         disturbance: {{ bound: {} }}\n\
         controller:\n  surface: {surface}\n  switching: {{ gain: {}, function: {function}{width} }}\n  \
         adaptation: {adaptation}\n  sample_time: {}\n{limit}\
         scenarios:\n  short:\n    duration: {}\n    reference: {reference}\n",
        yaml_num(c.bound),
        yaml_num(c.gain),
        yaml_num(c.sample_time),
        yaml_num(c.sample_time * SAMPLES as f64),
    )
}

// ---------------------------------------------------------------------------------------------
// Mutations of the shipped models.

#[derive(Clone, Debug)]
pub(crate) enum Mutation {
    /// Replace the k-th number (mod the count) with this text.
    Number(usize, &'static str),
    DeleteLine(usize),
    DuplicateLine(usize),
    SwapLines(usize, usize),
    /// Insert text at a byte offset (mod the length, moved back to a char boundary).
    Insert(usize, String),
}

pub(crate) fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        4 => (
            any::<usize>(),
            prop::sample::select(vec![
                "0", "-1", "1.0e300", "1.0e-300", ".nan", "-.inf", "2", "0.5", "-0.0", "1e9", "7"
            ])
        )
            .prop_map(|(k, s)| Mutation::Number(k, s)),
        1 => any::<usize>().prop_map(Mutation::DeleteLine),
        1 => any::<usize>().prop_map(Mutation::DuplicateLine),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Mutation::SwapLines(a, b)),
        1 => (any::<usize>(), "[ -~\\n]{1,6}").prop_map(|(at, s)| Mutation::Insert(at, s)),
    ]
}

pub(crate) fn apply(text: &str, m: &Mutation) -> String {
    let mut lines: Vec<&str> = text.lines().collect();
    let nl = lines.len().max(1);
    match m {
        Mutation::Number(k, to) => {
            // Numbers outside comments, strings and names: a digit run not preceded by a
            // letter, `_` or another number character.
            let bytes = text.as_bytes();
            let mut spans = Vec::new();
            let mut i = 0;
            while i < bytes.len() {
                let prev_ok = i == 0
                    || !(bytes[i - 1].is_ascii_alphanumeric()
                        || bytes[i - 1] == b'_'
                        || bytes[i - 1] == b'.');
                if bytes[i].is_ascii_digit() && prev_ok {
                    let start = i;
                    while i < bytes.len()
                        && (bytes[i].is_ascii_digit()
                            || matches!(bytes[i], b'.' | b'e' | b'E')
                            || ((bytes[i] == b'-' || bytes[i] == b'+')
                                && matches!(bytes[i - 1], b'e' | b'E')))
                    {
                        i += 1;
                    }
                    spans.push((start, i));
                } else {
                    i += 1;
                }
            }
            if spans.is_empty() {
                return text.to_owned();
            }
            let (a, b) = spans[k % spans.len()];
            format!("{}{to}{}", &text[..a], &text[b..])
        }
        Mutation::DeleteLine(k) => {
            lines.remove(k % nl);
            lines.join("\n") + "\n"
        }
        Mutation::DuplicateLine(k) => {
            let l = lines[k % nl];
            lines.insert(k % nl, l);
            lines.join("\n") + "\n"
        }
        Mutation::SwapLines(a, b) => {
            lines.swap(a % nl, b % nl);
            lines.join("\n") + "\n"
        }
        Mutation::Insert(at, s) => {
            let mut at = at % (text.len() + 1);
            while !text.is_char_boundary(at) {
                at -= 1;
            }
            format!("{}{s}{}", &text[..at], &text[at..])
        }
    }
}
