//! The core-only tanh of the generated Rust (templates/rust/tanh_*.rs) against the platform's.

/// Points over the whole range: a fine grid, powers of two, the branch thresholds.
fn points() -> Vec<f64> {
    let mut v: Vec<f64> = (-40_000..=40_000).map(|i| f64::from(i) * 6.1e-4).collect();
    for e in -40..6 {
        let p = 2f64.powi(e);
        v.extend([p, -p, p * 1.5, -p * 1.5, p.next_up(), p.next_down()]);
    }
    v.extend([
        0.0,
        -0.0,
        9.0,
        22.0,
        0.17328679513998632,
        1e-300,
        5e-324,
        1e300,
    ]);
    v
}

mod t64 {
    include!("../../templates/rust/tanh_f64.rs");

    #[test]
    fn tanh_f64_is_within_4_ulp_of_libm() {
        let mut worst = 0.0f64;
        for x in super::points() {
            let (got, want) = (tanh(x), x.tanh());
            if want == 0.0 {
                assert_eq!(got.to_bits(), want.to_bits(), "{x}: sign of zero");
                continue;
            }
            let ulp = (want.abs().next_up() - want.abs()).max(f64::MIN_POSITIVE);
            let err = (got - want).abs() / ulp;
            worst = worst.max(err);
            assert!(
                err <= 4.0,
                "tanh({x:e}) = {got:e}, libm {want:e}: {err} ulp"
            );
        }
        assert!(tanh(f64::NAN).is_nan());
        assert_eq!(tanh(f64::INFINITY), 1.0);
        assert_eq!(tanh(f64::NEG_INFINITY), -1.0);
        println!("tanh f64: worst {worst} ulp");
    }
}

mod t32 {
    include!("../../templates/rust/tanh_f32.rs");

    #[test]
    fn tanh_f32_is_within_4_ulp_of_the_correctly_rounded_value() {
        let mut worst = 0.0f64;
        for x in super::points() {
            let x = x as f32;
            let got = tanh(x);
            let want = f64::from(x).tanh();
            if want == 0.0 {
                assert_eq!(got.to_bits(), (want as f32).to_bits(), "{x}: sign of zero");
                continue;
            }
            let w32 = want as f32;
            let ulp = f64::from((w32.abs().next_up() - w32.abs()).max(f32::MIN_POSITIVE));
            let err = (f64::from(got) - want).abs() / ulp;
            worst = worst.max(err);
            assert!(
                err <= 4.0,
                "tanh({x:e}) = {got:e}, want {want:e}: {err} ulp"
            );
        }
        assert!(tanh(f32::NAN).is_nan());
        assert_eq!(tanh(f32::INFINITY), 1.0);
        println!("tanh f32: worst {worst} ulp");
    }
}
