//! `exp` and `ln` of eight f64 lanes, for the kernels that run a batch's
//! samples side by side (Beckmann's visible slopes). Plain IEEE operations
//! only (no fused multiply-add, no table): the same bits on every x86-64,
//! whatever instruction set the binary was built for, so an image does not
//! depend on the machine that rendered it. Both stay within 1 ulp of the
//! correctly rounded result (tests), where libm's are within 1 ulp too.

use std::f64::consts::LN_2;
use wide::{f64x8, u64x8};

/// `ln 2` split so that `k * LN2_HI` is exact for `|k| < 2^11`
/// (fdlibm's constants, written as fdlibm prints them).
#[allow(clippy::excessive_precision)]
const LN2_HI: f64 = 6.931_471_803_691_238_164_90e-1;
#[allow(clippy::excessive_precision)]
const LN2_LO: f64 = 1.908_214_929_270_587_700_02e-10;

/// Adding and subtracting `1.5 * 2^52` rounds an f64 below 2^51 in
/// magnitude to the nearest integer (ties to even).
const ROUNDING: f64 = 6_755_399_441_055_744.0;

/// `2^52`: an integer below it added to it lands in the mantissa bits.
const TWO_52: f64 = 4_503_599_627_370_496.0;

/// `e^x` lane by lane for `x` in [-708, 709] (clamped there): `x = k ln 2 + r` with `|r| <= ln 2 / 2`, the Taylor series of
/// `e^r` to degree 13 (its first omitted term is below 5e-18), times `2^k`
/// built in the exponent bits.
pub fn exp_x8(x: f64x8) -> f64x8 {
    let x = x.max(f64x8::splat(-708.0)).min(f64x8::splat(709.0));
    let k = (x * f64x8::splat(1.0 / LN_2) + f64x8::splat(ROUNDING)) - f64x8::splat(ROUNDING);
    let r = (x - k * f64x8::splat(LN2_HI)) - k * f64x8::splat(LN2_LO);
    // 1 / n! for n = 0 to 13
    const INVERSE_FACTORIALS: [f64; 14] = [
        1.0,
        1.0,
        0.5,
        1.0 / 6.0,
        1.0 / 24.0,
        1.0 / 120.0,
        1.0 / 720.0,
        1.0 / 5_040.0,
        1.0 / 40_320.0,
        1.0 / 362_880.0,
        1.0 / 3_628_800.0,
        1.0 / 39_916_800.0,
        1.0 / 479_001_600.0,
        1.0 / 6_227_020_800.0,
    ];
    let e_r = polynomial(INVERSE_FACTORIALS, r);
    // 2^k: k + 1023 (in [1, 2046]) as the exponent field
    let biased = (k + f64x8::splat(1023.0 + TWO_52)).to_bits();
    e_r * f64x8::from_bits(biased << 52u32)
}

/// `c[0] + c[1] x + ... + c[N - 1] x^(N - 1)` by Horner's rule.
pub fn polynomial<const N: usize>(c: [f64; N], x: f64x8) -> f64x8 {
    c.iter()
        .rev()
        .fold(f64x8::ZERO, |p, &c| p * x + f64x8::splat(c))
}

/// fdlibm's minimax coefficients of `(ln(1 + f) - 2 s) / s` in `s^2`,
/// `s = f / (2 + f)`.
#[allow(clippy::excessive_precision)]
const LG: [f64; 7] = [
    6.666_666_666_666_735_130e-1,
    3.999_999_999_940_941_908e-1,
    2.857_142_874_366_239_149e-1,
    2.222_219_843_214_978_396e-1,
    1.818_357_216_161_805_012e-1,
    1.531_383_769_920_937_332e-1,
    1.479_819_860_511_658_591e-1,
];

/// The upper 32 bits of `sqrt(2) / 2`: mantissas are brought into
/// `[sqrt(2) / 2, sqrt(2))`.
const HALF_SQRT_2_HIGH: u64 = 0x3fe6_a09e;

/// `ln x` lane by lane for positive normal `x` (what the samplers feed it;
/// 0, subnormals, infinities and NaN give garbage): fdlibm's reduction
/// `x = 2^k (1 + f)` with `1 + f` in `[sqrt(2) / 2, sqrt(2))` and its
/// minimax polynomial in `s = f / (2 + f)`.
pub fn ln_x8(x: f64x8) -> f64x8 {
    let bits = x.to_bits();
    // the exponent of x, shifted so that mantissas above sqrt(2) carry into it
    let high = (bits >> 32u32) + u64x8::splat(0x3ff0_0000 - HALF_SQRT_2_HIGH);
    let biased_k = high >> 20u32;
    let m_high = (high & u64x8::splat(0x000f_ffff)) + u64x8::splat(HALF_SQRT_2_HIGH);
    let m = f64x8::from_bits((m_high << 32u32) | (bits & u64x8::splat(0xffff_ffff)));
    let k =
        f64x8::from_bits(biased_k | f64x8::splat(TWO_52).to_bits()) - f64x8::splat(TWO_52 + 1023.0);
    let f = m - f64x8::ONE;
    let hfsq = f64x8::splat(0.5) * f * f;
    let s = f / (f64x8::splat(2.0) + f);
    let z = s * s;
    let w = z * z;
    let t1 = w * (f64x8::splat(LG[1]) + w * (f64x8::splat(LG[3]) + w * f64x8::splat(LG[5])));
    let t2 = z
        * (f64x8::splat(LG[0])
            + w * (f64x8::splat(LG[2]) + w * (f64x8::splat(LG[4]) + w * f64x8::splat(LG[6]))));
    let r = t2 + t1;
    s * (hfsq + r) + k * f64x8::splat(LN2_LO) - hfsq + f + k * f64x8::splat(LN2_HI)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::sampler::Rng;

    /// Distance in ulp of `a` from `b` (both finite).
    fn ulps(a: f64, b: f64) -> f64 {
        let spacing = f64::EPSILON * b.abs().max(f64::MIN_POSITIVE);
        (a - b).abs() / spacing
    }

    fn lanes(f: impl Fn(f64x8) -> f64x8, x: f64) -> f64 {
        f(f64x8::splat(x)).to_array()[0]
    }

    #[test]
    fn exp_is_within_an_ulp() {
        let mut rng = Rng::new(5, 8);
        let mut worst = 0.0f64;
        let mut check = |x: f64| {
            let (got, want) = (lanes(exp_x8, x), x.exp());
            worst = worst.max(ulps(got, want));
        };
        for x in [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.5 * LN_2,
            -0.5 * LN_2,
            -36.0,
            -708.0,
            709.0,
        ] {
            check(x);
        }
        for _ in 0..200_000 {
            let u = rng.next_f32() as f64 + rng.next_f32() as f64 * 1e-7;
            check(-40.0 + 41.0 * u);
            check(-708.0 + 1417.0 * u);
        }
        assert!(worst <= 1.0, "{worst} ulp");
        assert_eq!(lanes(exp_x8, 0.0), 1.0);
    }

    #[test]
    fn ln_is_within_an_ulp() {
        let mut rng = Rng::new(6, 8);
        let mut worst = 0.0f64;
        let mut check = |x: f64| {
            let (got, want) = (lanes(ln_x8, x), x.ln());
            // near 1 the result is small: count ulps of the argument's scale
            let scale = want.abs().max(f64::EPSILON);
            worst = worst.max((got - want).abs() / (f64::EPSILON * scale));
        };
        for x in [
            1.0,
            2.0,
            0.5,
            std::f64::consts::SQRT_2,
            2e-15,
            1.0 - 1e-16,
            1e300,
            1e-300,
        ] {
            check(x);
        }
        for _ in 0..200_000 {
            let u = rng.next_f32() as f64 + rng.next_f32() as f64 * 1e-7;
            check(u.max(1e-12));
            check((u * 1400.0 - 700.0).exp());
            check(1.0 + (u - 0.5) * 1e-6);
        }
        assert!(worst <= 1.0, "{worst} ulp");
        assert_eq!(lanes(ln_x8, 1.0), 0.0);
    }
}
