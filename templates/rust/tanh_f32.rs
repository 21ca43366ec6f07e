/// tanh(x) in f32 with `core`-only arithmetic (no floating-point library): for 2^-12 <= |x| <= 9,
/// tanh |x| = t / (t + 2) with t = expm1(2 |x|); below, tanh x = x to within rounding; above,
/// |tanh x| rounds to 1. Accurate to a few ulp (checked against the platform's tanhf in
/// gearforge's tests).
fn tanh(x: f32) -> f32 {
    if x.is_nan() {
        return x;
    }
    let a = x.abs();
    if a < f32::from_bits(0x3980_0000) {
        return x;
    }
    let t = if a > 9.0 {
        1.0
    } else {
        let e = expm1_reduced(2.0 * a);
        e / (e + 2.0)
    };
    if x < 0.0 { -t } else { t }
}

/// e^y - 1 for 2^-11 <= y <= 18: y = k ln2 + r with |r| <= ln2 / 2 (ln2 split in a high part
/// whose product with k is exact and a low part), expm1(r) by its Taylor polynomial to r^8,
/// then expm1(y) = 2^k expm1(r) + (2^k - 1).
fn expm1_reduced(y: f32) -> f32 {
    // ln2 = LN2_HI + LN2_LO; LN2_HI has 12 significant bits.
    const LN2_HI: f32 = f32::from_bits(0x3f31_7000);
    const LN2_LO: f32 = f32::from_bits(0x3805_fdf4);
    const INV_LN2: f32 = f32::from_bits(0x3fb8_aa3b);
    // 1/2!, 1/3!, ..., 1/8!
    const C: [f32; 7] = [
        f32::from_bits(0x3f00_0000),
        f32::from_bits(0x3e2a_aaab),
        f32::from_bits(0x3d2a_aaab),
        f32::from_bits(0x3c08_8889),
        f32::from_bits(0x3ab6_0b61),
        f32::from_bits(0x3950_0d01),
        f32::from_bits(0x37d0_0d01),
    ];
    let k: i32 = if y < 0.5 * LN2_HI {
        0
    } else {
        (y * INV_LN2 + 0.5) as i32
    };
    let kf = k as f32;
    let r = (y - kf * LN2_HI) - kf * LN2_LO;
    let mut p = C[6];
    let mut i = 6;
    while i > 0 {
        i -= 1;
        p = C[i] + r * p;
    }
    let em = r + r * (r * p);
    if k == 0 {
        return em;
    }
    let two_k = f32::from_bits(((127 + k) as u32) << 23);
    two_k * em + (two_k - 1.0)
}
