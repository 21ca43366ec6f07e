//! u's jitter from an encoder's counts (`control::jitter`): the design's forecast, from the
//! linear loop with the K-filters inside the layer, against the simulator's nonlinear loop on
//! the physical train; and a hum the forecast names against the verdict's limit cycle.

#[path = "common/key_error.rs"]
mod key_error;

use gearforge_core::control::{design, jitter::HUM_SHARE};
use gearforge_core::model::{Model, load_str};
use gearforge_core::reduce::derive;
use gearforge_core::scenario::setup;
use std::collections::BTreeMap;

const ROBOT: &str = include_str!("../../models/robot_joint_encoder.yaml");

/// The robot joint's `controller:` line that the estimator's keys follow.
const ZEROS: &str = "  zeros: compensate           # reduced form, reference through 1 / (1 + s D/K) at nominal K\n";

fn robot_with(estimator: Option<&str>, scenarios: &str) -> Model {
    let mut text = ROBOT.to_owned();
    if let Some(e) = estimator {
        assert_eq!(text.matches(ZEROS).count(), 1);
        text = text.replace(ZEROS, &format!("{ZEROS}  estimator: {e}\n"));
    }
    text.push_str(scenarios);
    load_str(&text, "robot_joint_encoder.yaml").expect("the model loads")
}

#[test]
fn the_forecast_rms_is_the_simulated_jitter_of_u() {
    // Two runs of the same weave at the nominal parameters, the second with a uniform error
    // of 3 counts on the reading: their u differ by the loop's response to that error (and to
    // the two runs' own roundings), which the forecast gives per step^2 / 12 of variance.
    let q = std::f64::consts::TAU / 1_048_576.0;
    let scenarios = format!(
        "  clean:\n    duration: 4\n    reference: {{ kind: sine, amplitude: 0.3, frequency: 2 }}\n    plant: physical\n  noisy:\n    duration: 4\n    reference: {{ kind: sine, amplitude: 0.3, frequency: 2 }}\n    plant: physical\n    measurement_noise: {{ kind: uniform, bound: {}, seed: 7 }}\n",
        3.0 * q
    );
    let m = robot_with(None, &scenarios);
    let d = derive(&m).expect("derives");
    let des = design(&m, &d.normal_form, None).expect("designs");
    let per_step = des
        .jitter()
        .and_then(|f| f.nominal())
        .expect("forecast")
        .rms;
    let clean = setup(&m, &d, "clean")
        .expect("set up")
        .run_reference(1)
        .expect("runs");
    let noisy = setup(&m, &d, "noisy")
        .expect("set up")
        .run_reference(1)
        .expect("runs");
    let diff: Vec<f64> = clean
        .t
        .iter()
        .zip(clean.u.iter().zip(&noisy.u))
        .filter(|(t, _)| **t >= 1.0)
        .map(|(_, (a, b))| b - a)
        .collect();
    let mean = diff.iter().sum::<f64>() / diff.len() as f64;
    let rms = (diff.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / diff.len() as f64).sqrt();
    // Uniform within 3 steps: variance 9 step^2 / 3 = 36 step^2 / 12; each run's rounding 1.
    let forecast = per_step * 38f64.sqrt();
    assert!(
        (rms / forecast - 1.0).abs() < 0.1,
        "simulated {rms:.4e} N m against the forecast {forecast:.4e}"
    );
}

#[test]
fn a_hum_the_design_forecasts_is_the_limit_cycle_the_verdict_finds() {
    // With the reading trusted as its counts say (noise factor 1), the loop's mode at the
    // light, stiff corner is barely damped and carries most of u's jitter: the design warns,
    // and the weave there hums at that frequency.
    let trusting = robot_with(Some("{ noise_factor: 1 }"), "");
    let d = derive(&trusting).expect("derives");
    let des = design(&trusting, &d.normal_form, None).expect("designs");
    let f = des.jitter().expect("forecast");
    let (at, hum) = f.hum.expect("a hum");
    assert!(hum.share >= HUM_SHARE && hum.damping < 0.01, "{hum:?}");
    assert!(
        f.points[at].0.contains("J_l = 0.6, K = 12000"),
        "{}",
        f.points[at].0
    );
    assert!(
        des.warnings
            .iter()
            .any(|w| w.key == "controller.estimator.noise_factor" && w.message.contains("hums")),
        "{:?}",
        des.warnings
    );
    let corner = BTreeMap::from([("J_l".to_owned(), 0.6), ("K".to_owned(), 1.2e4)]);
    let run = |m: &Model| {
        let s = setup(m, &d, "weave").expect("set up");
        let s = s.with_truth(&corner).expect("the corner");
        let t = s.clone().run_reference(1).expect("runs");
        s.judge(&t)
    };
    let judged = run(&trusting);
    let cycle = judged.cycle().expect("a limit cycle");
    assert!(!judged.passed(), "{judged}");
    assert!(
        (cycle.frequency / hum.frequency - 1.0).abs() < 0.02,
        "simulated {} Hz against the forecast {} Hz",
        cycle.frequency,
        hum.frequency
    );
    // Left to the design, it trusts the reading less until no mode hums, and says so.
    let m = robot_with(None, "");
    let des = design(&m, &d.normal_form, None).expect("designs");
    let f = des.jitter().expect("forecast");
    assert_eq!(f.hum, None);
    let (avoided_at, avoided) = f.avoided.expect("the first choice's hum");
    assert_eq!((avoided_at, avoided.frequency), (at, hum.frequency));
    assert!(des.warnings.iter().all(|w| !w.message.contains("hums")));
    let judged = run(&m);
    assert!(judged.passed() && judged.cycle().is_none(), "{judged}");
}

#[test]
fn the_noise_factor_is_refused_where_it_means_nothing() {
    let at = |estimator: &str| ROBOT.replace(ZEROS, &format!("{ZEROS}  estimator: {estimator}\n"));
    key_error::refused_at(
        &at("{ noise_factor: 0 }"),
        "controller.estimator.noise_factor",
        "must be > 0",
    );
    key_error::refused_at(
        &at("{ kind: observer, noise_factor: 4 }"),
        "controller.estimator.noise_factor",
        "K-filters'",
    );
}

/// The design of the model `text` (named `file` in its messages).
fn designed(text: &str, file: &str) -> gearforge_core::control::Design {
    let m = load_str(text, file).expect("the model loads");
    let d = derive(&m).expect("derives");
    design(&m, &d.normal_form, None).expect("designs")
}

/// The largest forecast RMS of u's jitter over the box.
fn top(des: &gearforge_core::control::Design) -> f64 {
    des.jitter()
        .expect("forecast")
        .points
        .iter()
        .filter_map(|(_, j)| j.as_ref().map(|j| j.rms))
        .fold(0.0, f64::max)
}

/// The design's loud-jitter warning at `sensors`.
fn jitter_warning(des: &gearforge_core::control::Design) -> &gearforge_core::model::ModelError {
    des.warnings
        .iter()
        .find(|w| w.key == "sensors" && w.message.contains("u jitters by"))
        .unwrap_or_else(|| panic!("no jitter warning in {:?}", des.warnings))
}

/// The number in `text` between the first `before` and the next `until`.
fn number_between(text: &str, before: &str, until: &str) -> Option<f64> {
    text.split(before).nth(1)?.split(until).next()?.parse().ok()
}

/// A rotary cross-cut knife read by a coarse 13-bit drum encoder.
const KNIFE: &str = include_str!("../../tests/fixtures/knife.yaml");

#[test]
fn a_coarse_encoder_s_loud_jitter_is_a_warning_with_the_factor_that_quiets_it() {
    let designed = |text: &str| designed(text, "knife.yaml");
    let des = designed(KNIFE);
    let loud = top(&des);
    assert!(loud > 0.01 * 3.0, "{loud}");
    let w = jitter_warning(&des);
    // The hint's factor, designed: the forecast it quotes, under 1 % of the limit.
    let factor = number_between(&w.message, "noise_factor: ", "`")
        .unwrap_or_else(|| panic!("no factor in {w}"));
    let quiet = designed(&KNIFE.replace(
        "  actuator_limit: 3.0\n",
        &format!("  actuator_limit: 3.0\n  estimator: {{ noise_factor: {factor} }}\n"),
    ));
    let rms = top(&quiet);
    assert!(
        rms <= 0.01 * 3.0 && rms < loud / 2.0,
        "{rms} against {loud}"
    );
    assert!(w.message.contains(&format!("{rms:.4e}")), "{w}");
    assert!(
        quiet
            .warnings
            .iter()
            .all(|w| !w.message.contains("u jitters"))
    );
}

/// A satellite antenna's azimuth read by a 22-bit dish encoder and a 16-bit servo encoder.
const ANTENNA: &str = include_str!("../../tests/fixtures/antenna_az.yaml");

#[test]
fn a_loud_jitter_no_noise_factor_quiets_names_its_reading_and_the_encoder_that_would() {
    // The antenna's sixth-order estimate jitters u by about 5 % of its 3 N m, nearly all of it
    // from the dish's counts (the servo's reading is barely trusted: its map to the dish is
    // off over the box). The hint sizes a finer dish encoder for the same filters: with its
    // steps f times finer and the noise factor f^2 (the Kalman design, noise against the
    // counts, unchanged) the forecast is 1 % of the limit.
    let designed = |text: &str| designed(text, "antenna_az.yaml");
    let des = designed(ANTENNA);
    assert!(top(&des) > 0.04 * 3.0, "{}", top(&des));
    let w = jitter_warning(&des);
    assert!(
        w.message
            .contains("no `controller.estimator.noise_factor` larger than the chosen 1")
            && w.message
                .contains("from `dish`'s counts and < 0.1 % from `servo`'s counts"),
        "{w}"
    );
    let finer = number_between(
        &w.message,
        "`dish` at 2^25 counts per revolution (",
        " x finer",
    )
    .unwrap_or_else(|| panic!("no finer dish encoder in {w}"));
    assert!(finer > 4.0 && finer < 8.0, "{finer}");
    let counts = 4_194_304.0 * finer;
    let fine = designed(
        &ANTENNA
            .replace(
                "counts_per_rev: 4194304",
                &format!("counts_per_rev: {}", counts.round()),
            )
            .replace(
                "  adaptation: { hold: true }\n",
                &format!(
                    "  adaptation: {{ hold: true }}\n  estimator: {{ noise_factor: {} }}\n",
                    finer * finer
                ),
            ),
    );
    // The factor is quoted to three digits: within 0.2 % of 1 % of the limit.
    let rms = top(&fine);
    assert!((rms / 0.03 - 1.0).abs() < 2e-3, "{rms}");
}
