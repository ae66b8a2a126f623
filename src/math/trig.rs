//! Branch-free `atan2` for the hot direction -> lat-long mapping of the
//! environment light, which runs for every light and BSDF sample. libm's
//! `atan2f` and `acosf` branch on their argument's range, and the branches
//! follow random sample directions; this one selects instead and stays
//! within a few ulp of the correctly rounded result (see the test), which
//! is as exact as the mapping needs: the environment's pdf and radiance are
//! read at the same `uv`, so a deterministic error of a few ulp moves the
//! lookup by a few ulp, as rounding already does.

use std::f32::consts::{FRAC_PI_2, FRAC_PI_4, PI};
use wide::f32x8;

/// tan(pi / 8): above it the argument is reduced by atan(a) = pi/4 +
/// atan((a - 1) / (a + 1)), which lands in [-tan(pi/8), tan(pi/8)].
const TAN_PI_8: f32 = 0.414_213_57;

/// atan(lo / hi) for 0 <= lo <= hi: Cephes' `atanf` minimax polynomial on
/// the reduced argument |t| <= tan(pi/8). The reduction is folded into the
/// one division, (lo/hi - 1) / (lo/hi + 1) = (lo - hi) / (lo + hi), which
/// is also exact where lo/hi would round first.
fn atan_ratio(lo: f32, hi: f32) -> f32 {
    let reduce = lo > TAN_PI_8 * hi;
    let (num, den) = if reduce { (lo - hi, lo + hi) } else { (lo, hi) };
    // den == 0 only at the origin, where the ratio is taken as 0 (and a
    // NaN fails the test: the sum carries it on).
    let t = if den > 0.0 { num / den } else { num + den };
    let offset = if reduce { FRAC_PI_4 } else { 0.0 };
    let z = t * t;
    let p = ((8.053_744_5e-2 * z - 1.387_768_6e-1) * z + 1.997_771_1e-1) * z - 3.333_295e-1;
    offset + (p * z * t + t)
}

/// The angle of `(x, y)` in (-pi, pi], as `f32::atan2` (the signs of
/// zeros included: `atan2(-0, 1) = -0`, `atan2(0, -1) = pi`), 0 for
/// `(0, 0)`; NaN in, NaN out.
pub fn atan2(y: f32, x: f32) -> f32 {
    let (ax, ay) = (x.abs(), y.abs());
    let swap = ay > ax;
    let (lo, hi) = if swap { (ax, ay) } else { (ay, ax) };
    let r = atan_ratio(lo, hi);
    // Undo the octant folding: swap, then mirror in x, then the sign of y.
    let r = if swap { FRAC_PI_2 - r } else { r };
    let r = if x.is_sign_negative() { PI - r } else { r };
    r.copysign(y)
}

/// [`atan2`] of eight lanes, bit for bit lane by lane (the same IEEE
/// operations in the same order, the branches as selects).
pub fn atan2_x8(y: f32x8, x: f32x8) -> f32x8 {
    let (ax, ay) = (x.abs(), y.abs());
    let swap = ay.simd_gt(ax);
    let (lo, hi) = (swap.select(ax, ay), swap.select(ay, ax));
    let r = atan_ratio_x8(lo, hi);
    let r = swap.select(f32x8::splat(FRAC_PI_2) - r, r);
    let r = x.is_sign_negative().select(f32x8::splat(PI) - r, r);
    r.copysign(y)
}

/// [`atan_ratio`] of eight lanes.
fn atan_ratio_x8(lo: f32x8, hi: f32x8) -> f32x8 {
    let reduce = lo.simd_gt(f32x8::splat(TAN_PI_8) * hi);
    let (num, den) = (reduce.select(lo - hi, lo), reduce.select(lo + hi, hi));
    let t = den.simd_gt(f32x8::ZERO).select(num / den, num + den);
    let offset = reduce.select(f32x8::splat(FRAC_PI_4), f32x8::ZERO);
    let z = t * t;
    let p = ((f32x8::splat(8.053_744_5e-2) * z - f32x8::splat(1.387_768_6e-1)) * z
        + f32x8::splat(1.997_771_1e-1))
        * z
        - f32x8::splat(3.333_295e-1);
    offset + (p * z * t + t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::sampler::Rng;

    /// Distance in ulp of `a` from the f64 reference `b`.
    fn ulp_error(a: f32, b: f64) -> f64 {
        let spacing = (b.abs() as f32).max(f32::MIN_POSITIVE);
        let ulp = (f32::from_bits(spacing.to_bits() + 1) - spacing) as f64;
        (a as f64 - b).abs() / ulp
    }

    #[test]
    fn atan2_is_within_a_few_ulp_of_f64() {
        let mut rng = Rng::new(31, 4);
        let mut worst = 0.0f64;
        for i in 0..2_000_000 {
            // Unit directions (the environment's use) and raw pairs over
            // many magnitudes.
            let (y, x) = if i % 2 == 0 {
                let t = (rng.next_f32() - 0.5) * 2.0 * PI;
                (t.sin(), t.cos())
            } else {
                let e = |r: &mut Rng| (r.next_f32() * 40.0 - 20.0).exp2() * (r.next_f32() - 0.5);
                (e(&mut rng), e(&mut rng))
            };
            let exact = (y as f64).atan2(x as f64);
            let err = ulp_error(atan2(y, x), exact);
            assert!(err <= 4.0, "atan2({y}, {x}) = {} vs {exact}", atan2(y, x));
            worst = worst.max(err);
        }
        assert!(worst > 0.0);
    }

    #[test]
    fn eight_atan2_at_once_are_the_scalar_ones() {
        let mut rng = Rng::new(13, 2);
        let specials = [0.0f32, -0.0, 1.0, -1.0, 0.414_213_57, 3.0, -2.5e-30, 7e30];
        for i in 0..200_000 {
            let pick = |r: &mut Rng, k: usize| match (i + k) % 5 {
                0 => specials[(r.next_f32() * 8.0) as usize % 8],
                _ => (r.next_f32() * 80.0 - 40.0).exp2() * (r.next_f32() - 0.5),
            };
            let y: [f32; 8] = std::array::from_fn(|k| pick(&mut rng, k));
            let x: [f32; 8] = std::array::from_fn(|k| pick(&mut rng, k + 3));
            let lanes = atan2_x8(f32x8::from(y), f32x8::from(x)).to_array();
            for k in 0..8 {
                assert_eq!(
                    lanes[k].to_bits(),
                    atan2(y[k], x[k]).to_bits(),
                    "atan2({}, {})",
                    y[k],
                    x[k]
                );
            }
        }
    }

    #[test]
    fn atan2_special_values_match_std() {
        for (y, x) in [
            (0.0f32, 1.0f32),
            (-0.0, 1.0),
            (0.0, -1.0),
            (-0.0, -1.0),
            (1.0, 0.0),
            (-1.0, 0.0),
            (1.0, 1.0),
            (-1.0, -1.0),
            (0.0, 0.0),
            (-0.0, 0.0),
            (3.0, -0.0),
        ] {
            let (a, b) = (atan2(y, x), y.atan2(x));
            assert!(
                a == b && a.is_sign_negative() == b.is_sign_negative() || (a - b).abs() <= 1e-7,
                "atan2({y}, {x}) = {a} vs {b}"
            );
        }
        // The environment's seam and equator rely on these being exact.
        assert_eq!(atan2(0.0, -1.0), PI);
        assert_eq!(atan2(1.0, 0.0), FRAC_PI_2);
        assert!(atan2(f32::NAN, 1.0).is_nan() && atan2(1.0, f32::NAN).is_nan());
    }
}
