/// tanh(x) with `core`-only arithmetic (no floating-point library): for 2^-28 <= |x| <= 22,
/// tanh |x| = t / (t + 2) with t = expm1(2 |x|); below, tanh x = x to within rounding; above,
/// |tanh x| rounds to 1. Accurate to a few ulp (checked against the platform's tanh in
/// gearforge's tests).
fn tanh(x: f64) -> f64 {
    if x.is_nan() {
        return x;
    }
    let a = x.abs();
    if a < f64::from_bits(0x3e30_0000_0000_0000) {
        return x;
    }
    let t = if a > 22.0 {
        1.0
    } else {
        let e = expm1_reduced(2.0 * a);
        e / (e + 2.0)
    };
    if x < 0.0 { -t } else { t }
}

/// e^y - 1 for 2^-27 <= y <= 44: y = k ln2 + r with |r| <= ln2 / 2 (ln2 split in a high part
/// whose product with k is exact and a low part), expm1(r) by its Taylor polynomial to r^15
/// (truncation below 1e-19 relative), then expm1(y) = 2^k expm1(r) + (2^k - 1).
fn expm1_reduced(y: f64) -> f64 {
    // ln2 = LN2_HI + LN2_LO; LN2_HI has 25 significant bits.
    const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_f000_0000);
    const LN2_LO: f64 = f64::from_bits(0x3e5d_f473_de6a_f279);
    const INV_LN2: f64 = f64::from_bits(0x3ff7_1547_652b_82fe);
    // 1/2!, 1/3!, ..., 1/15!
    const C: [f64; 14] = [
        f64::from_bits(0x3fe0_0000_0000_0000),
        f64::from_bits(0x3fc5_5555_5555_5555),
        f64::from_bits(0x3fa5_5555_5555_5555),
        f64::from_bits(0x3f81_1111_1111_1111),
        f64::from_bits(0x3f56_c16c_16c1_6c17),
        f64::from_bits(0x3f2a_01a0_1a01_a01a),
        f64::from_bits(0x3efa_01a0_1a01_a01a),
        f64::from_bits(0x3ec7_1de3_a556_c734),
        f64::from_bits(0x3e92_7e4f_b778_9f5c),
        f64::from_bits(0x3e5a_e645_67f5_44e4),
        f64::from_bits(0x3e21_eed8_eff8_d898),
        f64::from_bits(0x3de6_1246_13a8_6d09),
        f64::from_bits(0x3da9_3974_a8c0_7c9d),
        f64::from_bits(0x3d6a_e7f3_e733_b81f),
    ];
    let k: i32 = if y < 0.5 * LN2_HI {
        0
    } else {
        (y * INV_LN2 + 0.5) as i32
    };
    let kf = k as f64;
    let r = (y - kf * LN2_HI) - kf * LN2_LO;
    let mut p = C[13];
    let mut i = 13;
    while i > 0 {
        i -= 1;
        p = C[i] + r * p;
    }
    let em = r + r * (r * p);
    if k == 0 {
        return em;
    }
    let two_k = f64::from_bits(((1023 + k) as u64) << 52);
    two_k * em + (two_k - 1.0)
}
