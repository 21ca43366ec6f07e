//! Serializing a [`Model`] back to the YAML language.

use super::types::*;
use std::collections::BTreeMap;
use std::fmt::Write;

/// A YAML double-quoted string (control characters and the YAML line breaks escaped).
fn q(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\t' => out.push_str("\\t"),
            '\r' => out.push_str("\\r"),
            c if c.is_control() || matches!(c, '\u{2028}' | '\u{2029}' | '\u{feff}' | '\u{85}') => {
                let _ = write!(out, "\\u{:04x}", u32::from(c));
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// A float that reads back to the same value (`{:?}` round-trips; validated models are finite).
fn f(x: f64) -> String {
    format!("{x:?}")
}

fn fs(xs: &[f64]) -> String {
    let v: Vec<String> = xs.iter().map(|x| f(*x)).collect();
    format!("[{}]", v.join(", "))
}

fn e(x: &LocExpr) -> String {
    q(&x.value.to_string())
}

/// Serializes `model` to the YAML language; [`super::load_str`] of the result equals `model`
/// (locations aside).
///
/// ```
/// use gearforge_core::model::{load_str, to_yaml};
/// let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../models/vcm2012.yaml")).unwrap();
/// let m = load_str(&text, "vcm2012.yaml").unwrap();
/// assert_eq!(load_str(&to_yaml(&m), "vcm2012.yaml").unwrap(), m);
/// ```
pub fn to_yaml(model: &Model) -> String {
    let mut o = String::new();
    let w = &mut o;
    let _ = writeln!(w, "name: {}", q(&model.name.value));
    let _ = writeln!(w, "description: {}", q(&model.description));
    if model.parameters.is_empty() {
        let _ = writeln!(w, "parameters: {{}}");
    } else {
        let _ = writeln!(w, "parameters:");
        for (name, p) in &model.parameters {
            let body = match p.kind {
                ParamKind::Known { value } => format!("value: {}", f(value)),
                ParamKind::Unknown { nominal, lo, hi } => {
                    format!("nominal: {}, range: [{}, {}]", f(nominal), f(lo), f(hi))
                }
            };
            let unit = p
                .unit
                .as_ref()
                .map(|u| format!(", unit: {}", q(u)))
                .unwrap_or_default();
            let _ = writeln!(w, "  {}: {{ {body}{unit} }}", q(name));
        }
    }
    plant(w, &model.plant);
    if let Some(d) = &model.disturbance {
        match d {
            Disturbance::Bound(b) => {
                let _ = writeln!(w, "disturbance: {{ bound: {} }}", f(b.value));
            }
            Disturbance::Torques(ts) => {
                let entries: Vec<String> = ts
                    .iter()
                    .map(|t| {
                        let at =
                            t.at.as_ref()
                                .map(|a| format!(", at: {}", q(&a.value)))
                                .unwrap_or_default();
                        format!("{{ torque: {}{at} }}", f(t.torque.value))
                    })
                    .collect();
                let _ = writeln!(w, "disturbance: {{ torques: [{}] }}", entries.join(", "));
            }
        }
    }
    if let Some(c) = &model.controller {
        controller(w, c);
    }
    if !model.sensors.is_empty() {
        let _ = writeln!(w, "sensors:");
        for s in &model.sensors {
            let counts = s
                .counts_per_rev
                .as_ref()
                .map(|c| format!(", counts_per_rev: {}", f(c.value)))
                .or_else(|| {
                    s.step
                        .as_ref()
                        .map(|r| format!(", resolution: {}", f(r.value)))
                })
                .unwrap_or_default();
            let backlash = s
                .backlash
                .as_ref()
                .map(|b| format!(", backlash: {}", f(b.value)))
                .into_iter()
                .chain(
                    s.travel
                        .as_ref()
                        .map(|t| format!(", travel: {}", f(t.value))),
                )
                .collect::<String>();
            let _ = writeln!(
                w,
                "  - {{ body: {}, kind: {}{counts}{backlash} }}",
                q(&s.body.value),
                s.kind.keyword()
            );
        }
    }
    if model.scenarios.is_empty() {
        let _ = writeln!(w, "scenarios: {{}}");
    } else {
        let _ = writeln!(w, "scenarios:");
        for (name, s) in &model.scenarios {
            scenario(w, name, s);
        }
    }
    o
}

fn plant(w: &mut String, p: &Plant) {
    match p {
        Plant::Train(t) => {
            let _ = writeln!(w, "train:");
            let _ = writeln!(w, "  bodies:");
            for b in &t.bodies {
                let damping = b
                    .damping
                    .as_ref()
                    .map(|d| format!(", damping: {}", e(d)))
                    .unwrap_or_default();
                let motion = match b.motion {
                    crate::model::Motion::Rotary => "",
                    crate::model::Motion::Linear => ", motion: linear",
                };
                let _ = writeln!(
                    w,
                    "    - {{ name: {}, inertia: {}{damping}{motion} }}",
                    q(&b.name.value),
                    e(&b.inertia)
                );
            }
            if t.couplings.is_empty() {
                let _ = writeln!(w, "  couplings: []");
            } else {
                let _ = writeln!(w, "  couplings:");
            }
            for c in &t.couplings {
                let rest = match &c.kind {
                    CouplingKind::Mesh { radii, stiffness } => format!(
                        ", radii: [{}, {}], stiffness: {}",
                        e(&radii[0]),
                        e(&radii[1]),
                        e(stiffness)
                    ),
                    CouplingKind::Shaft {
                        ratio,
                        stiffness,
                        damping,
                    } => format!(
                        "{}, stiffness: {}{}",
                        ratio
                            .as_ref()
                            .map(|r| format!(", ratio: {}", e(r)))
                            .unwrap_or_default(),
                        e(stiffness),
                        damping
                            .as_ref()
                            .map(|d| format!(", damping: {}", e(d)))
                            .unwrap_or_default()
                    ),
                    CouplingKind::RigidMesh { ratio } => format!(", ratio: {}", e(ratio)),
                };
                let backlash = c
                    .backlash
                    .as_ref()
                    .map(|b| format!(", backlash: {}", f(b.value)))
                    .unwrap_or_default();
                let _ = writeln!(
                    w,
                    "    - {{ kind: {}, from: {}, to: {}{rest}{backlash} }}",
                    c.kind.kind().keyword(),
                    q(&c.from.value),
                    q(&c.to.value)
                );
            }
            let _ = writeln!(w, "  input: {}", q(&t.input.value));
            let _ = writeln!(w, "  output: {}", q(&t.output.value));
        }
        Plant::Equations(eq) => {
            let coords: Vec<String> = eq.coordinates.iter().map(|c| q(&c.value)).collect();
            let _ = writeln!(w, "equations:");
            let _ = writeln!(w, "  coordinates: [{}]", coords.join(", "));
            let _ = writeln!(w, "  input: {}", q(&eq.input.value));
            let _ = writeln!(w, "  output: {}", q(&eq.output.value));
            let _ = writeln!(w, "  equations:");
            for x in &eq.equations {
                let _ = writeln!(w, "    - {}", q(&x.text));
            }
        }
        Plant::NormalForm(n) => {
            let tf: Vec<String> = n.theta_f.iter().map(e).collect();
            let _ = writeln!(w, "normal_form:");
            let _ = writeln!(w, "  order: {}", n.order.value);
            let _ = writeln!(w, "  theta_f: [{}]", tf.join(", "));
            let _ = writeln!(w, "  theta_g: {}", e(&n.theta_g));
        }
    }
}

fn controller(w: &mut String, c: &ControllerSpec) {
    let _ = writeln!(w, "controller:");
    match &c.surface.value {
        Surface::Poles(p) => {
            let _ = writeln!(w, "  surface: {{ poles: {} }}", fs(p));
        }
        Surface::Coefficients(a) => {
            let _ = writeln!(w, "  surface: {{ coefficients: {} }}", fs(a));
        }
        Surface::Bandwidth(b) => {
            let _ = writeln!(w, "  bandwidth: {}", f(*b));
        }
    }
    let sw = &c.switching;
    let mut keys = vec![format!("function: {}", sw.function.keyword())];
    for (k, v) in [
        ("gain", &sw.gain),
        ("margin", &sw.margin),
        ("width", &sw.width),
    ] {
        if let Some(v) = v {
            keys.push(format!("{k}: {}", f(v.value)));
        }
    }
    let _ = writeln!(w, "  switching: {{ {} }}", keys.join(", "));
    let a = &c.adaptation;
    let _ = writeln!(w, "  adaptation:");
    let structure = a.structure.keyword();
    let _ = writeln!(w, "    structure: {structure}");
    if let Some(g) = &a.gain {
        let gain = match &g.value {
            Gain::Scalar(x) => f(*x),
            Gain::Diagonal(d) => fs(d),
            Gain::Matrix(m) => {
                let rows: Vec<String> = m.iter().map(|r| fs(r)).collect();
                format!("[{}]", rows.join(", "))
            }
        };
        let _ = writeln!(w, "    gain: {gain}");
    }
    if let Some(t) = &a.convergence_time {
        let _ = writeln!(w, "    convergence_time: {}", f(t.value));
    }
    if let Some(g) = &a.gamma {
        let _ = writeln!(w, "    gamma: {}", f(g.value));
    }
    if !a.initial.is_empty() {
        let _ = writeln!(w, "    initial: {}", num_map(&a.initial));
    }
    let _ = writeln!(w, "    projection: {}", a.projection.keyword());
    if let Some(s) = &a.sigma {
        let _ = writeln!(w, "    sigma: {}", f(s.value));
    }
    if let Some(h) = &a.hold {
        let _ = writeln!(w, "    hold: {}", h.value);
    }
    let _ = writeln!(w, "  sample_time: {}", f(c.sample_time.value));
    if let Some(l) = &c.actuator_limit {
        let _ = writeln!(w, "  actuator_limit: {}", f(l.value));
    }
    if let Some(t) = &c.saturation_fault_after {
        let _ = writeln!(w, "  saturation_fault_after: {}", f(t.value));
    }
    if let Some(t) = &c.layer_fault_after {
        let _ = writeln!(w, "  layer_fault_after: {}", f(t.value));
    }
    if let Some(z) = &c.zeros {
        let _ = writeln!(w, "  zeros: {}", z.value.keyword());
    }
    if let Some(b) = &c.backlash {
        let _ = writeln!(w, "  backlash: {}", b.value.keyword());
    }
    if c.fault_output != FaultOutput::Zero {
        let _ = writeln!(w, "  fault_output: {}", c.fault_output.keyword());
    }
    if let Some(b) = &c.reference_filter {
        let _ = writeln!(w, "  reference_filter: {{ bandwidth: {} }}", f(b.value));
    }
    let est = &c.estimator;
    let bandwidth = est
        .bandwidth
        .map(|b| format!(", bandwidth: {}", f(b)))
        .unwrap_or_default()
        + &est
            .disturbance_bandwidth
            .as_ref()
            .map(|b| format!(", disturbance_bandwidth: {}", f(b.value)))
            .unwrap_or_default()
        + &est
            .noise_factor
            .as_ref()
            .map(|b| format!(", noise_factor: {}", f(b.value)))
            .unwrap_or_default();
    if est.kind != EstimatorKind::KFilter
        || est.bandwidth.is_some()
        || est.disturbance_bandwidth.is_some()
        || est.noise_factor.is_some()
    {
        let _ = writeln!(
            w,
            "  estimator: {{ kind: {}{bandwidth} }}",
            est.kind.keyword()
        );
    }
}

fn num_map(m: &BTreeMap<String, Located<f64>>) -> String {
    let v: Vec<String> = m
        .iter()
        .map(|(k, x)| format!("{}: {}", q(k), f(x.value)))
        .collect();
    format!("{{ {} }}", v.join(", "))
}

fn noise(n: &Noise) -> String {
    let kind = n.kind.keyword();
    format!(
        "{{ kind: {kind}, bound: {}, seed: {} }}",
        f(n.bound),
        n.seed
    )
}

fn scenario(w: &mut String, name: &str, s: &Scenario) {
    let _ = writeln!(w, "  {}:", q(name));
    let _ = writeln!(w, "    duration: {}", f(s.duration.value));
    if let Some(h) = &s.step {
        let _ = writeln!(w, "    step: {}", f(h.value));
    }
    let fields = match &s.reference.value {
        Reference::Sine {
            amplitude,
            frequency,
        } => format!("amplitude: {}, frequency: {}", f(*amplitude), f(*frequency)),
        Reference::SmoothStep {
            amplitude,
            start,
            rise_time,
        } => format!(
            "amplitude: {}, start: {}, rise_time: {}",
            f(*amplitude),
            f(*start),
            f(*rise_time)
        ),
        Reference::Expression(x) => format!("expr: {}", q(&x.to_string())),
        Reference::Move {
            distance,
            start,
            max_velocity,
            max_acceleration,
            max_jerk,
        } => {
            let mut v = format!(
                "distance: {}, start: {}, max_velocity: {}",
                f(*distance),
                f(*start),
                f(*max_velocity)
            );
            if let Some(a) = max_acceleration {
                v.push_str(&format!(", max_acceleration: {}", f(*a)));
            }
            if let Some(j) = max_jerk {
                v.push_str(&format!(", max_jerk: {}", f(*j)));
            }
            v
        }
        Reference::Steps(steps) => {
            let pairs: Vec<String> = steps
                .iter()
                .map(|(t, v)| format!("[{}, {}]", f(*t), f(*v)))
                .collect();
            format!("steps: [{}]", pairs.join(", "))
        }
    };
    let kind = s.reference.value.kind().keyword();
    let _ = writeln!(w, "    reference: {{ kind: {kind}, {fields} }}");
    if !s.initial_state.is_empty() {
        let _ = writeln!(w, "    initial_state: {}", fs(&s.initial_state));
    }
    if let Some(n) = &s.noise {
        let _ = writeln!(w, "    noise: {}", noise(n));
    }
    if let Some(n) = &s.measurement_noise {
        let _ = writeln!(w, "    measurement_noise: {}", noise(n));
    }
    if !s.truth.is_empty() {
        let v: Vec<String> = s
            .truth
            .iter()
            .map(|(k, x)| format!("{}: {}", q(k), e(x)))
            .collect();
        let _ = writeln!(w, "    truth: {{ {} }}", v.join(", "));
    }
    let plant = s.plant.keyword();
    let _ = writeln!(w, "    plant: {plant}");
    if let Some(p) = s.projection {
        let _ = writeln!(w, "    projection: {}", p.keyword());
    }
    if s.reference_filter {
        let _ = writeln!(w, "    reference_filter: true");
    }
    if s.sensor_delay != 0 {
        let _ = writeln!(w, "    sensor_delay: {}", s.sensor_delay);
    }
    if let Some(r) = &s.rebase_every {
        let _ = writeln!(w, "    rebase_every: {}", f(r.value));
    }
    if let Some(j) = &s.jitter {
        let _ = writeln!(w, "    jitter: {}", noise(j));
    }
    if let Some(l) = &s.actuator_limit {
        let _ = writeln!(w, "    actuator_limit: {}", f(l.value));
    }
    match &s.expect {
        Expect::Diverges(_) => {
            let _ = writeln!(w, "    expect: {{ diverges: true }}");
        }
        Expect::Track {
            max_error,
            after,
            allow_limit_cycle,
        } => {
            let mut v = Vec::new();
            if let Some(m) = max_error {
                v.push(format!("max_error: {}", f(m.value)));
            }
            if let Some(a) = after {
                v.push(format!("after: {}", f(a.value)));
            }
            if allow_limit_cycle.is_some() {
                v.push("allow_limit_cycle: true".to_owned());
            }
            if !v.is_empty() {
                let _ = writeln!(w, "    expect: {{ {} }}", v.join(", "));
            }
        }
    }
    if !s.backlash.is_empty() {
        let v: Vec<String> = s
            .backlash
            .iter()
            .map(|b| {
                format!(
                    "{{ coupling: {}, width: {} }}",
                    b.coupling.value,
                    f(b.width)
                )
            })
            .collect();
        let _ = writeln!(w, "    backlash: [{}]", v.join(", "));
    }
    if !s.compliance.is_empty() {
        let v: Vec<String> = s
            .compliance
            .iter()
            .map(|c| {
                format!(
                    "{{ coupling: {}, stiffness: {} }}",
                    c.coupling.value,
                    f(c.stiffness)
                )
            })
            .collect();
        let _ = writeln!(w, "    compliance: [{}]", v.join(", "));
    }
    if !s.coulomb.is_empty() {
        let v: Vec<String> = s
            .coulomb
            .iter()
            .map(|c| format!("{{ body: {}, torque: {} }}", q(&c.body.value), f(c.torque)))
            .collect();
        let _ = writeln!(w, "    coulomb: [{}]", v.join(", "));
    }
}
