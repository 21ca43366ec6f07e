//! A second encoder on another body (docs/method.md, section 3.6): its angle as a map of the
//! law's state, the held filter's correction by it, and the loop tracked from both encoders.

use gearforge_core::control::{parameter_points, second_reading};
use gearforge_core::model::load_str;
use gearforge_core::reduce::derive;

#[test]
fn the_motor_angle_of_two_wheel_is_its_closed_form_in_the_load_state() {
    // Wheel 2 obeys J2 y'' = -b2 y' + r2 k (r1 phi1 - r2 y) with k = c cos(delta)^2, so
    // phi1 = (k r2^2 y + b2 y' + J2 y'') / (k r1 r2), and no y''' term.
    let src = include_str!("../../models/two_wheel_encoder.yaml");
    let m = load_str(src, "two_wheel_encoder.yaml").unwrap();
    let d = derive(&m).unwrap();
    for (c, delta) in [(1.0e6, 0.35), (6.0e5, 0.4), (1.4e6, 0.3)] {
        let mut point = parameter_points(&m)[0].clone();
        point.insert("c".into(), c);
        point.insert("delta".into(), delta);
        let map = second_reading::map_at(&m, &d.normal_form, "wheel1", &point).unwrap();
        let (j2, r1, r2, b2) = (1.2e-2, 0.02, 0.05, 5.0e-3);
        let k = c * f64::cos(delta).powi(2);
        let want = [r2 / r1, b2 / (k * r1 * r2), j2 / (k * r1 * r2), 0.0];
        for (i, (got, want)) in map.iter().zip(want).enumerate() {
            let scale = want.abs().max(1e-12 * (r2 / r1));
            assert!(
                (got - want).abs() <= 1e-9 * scale,
                "entry {i} at c = {c}: {got:e} against {want:e}"
            );
        }
        // The output's own map is y itself.
        let own = second_reading::map_at(&m, &d.normal_form, "wheel2", &point).unwrap();
        assert!((own[0] - 1.0).abs() < 1e-12 && own[1..].iter().all(|v| v.abs() < 1e-12));
    }
}
