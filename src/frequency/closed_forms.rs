//! Closed forms of the Appendix A operator chain: the object-space spatial
//! and angular variances and the image-space angular variance, unoccluded
//! (eq. 22-29) and occluded (eq. 30-32, limit a -> inf). Derived here from
//! the chain in [`super::operators`] (by hand, checked symbolically and by
//! the tests against the explicit chain), not copied from the paper's print.
//!
//! # Curvature sign convention: k > 0 is convex
//!
//! The chain is used exactly as printed, C_L = [[c_i, 0], [k, 1]] and
//! C_v = [[c_v, 0], [c_v k, -1]], and k > 0 means a convex surface (normal
//! diverging, e.g. k = +1/R on the outside of a sphere of radius R), k < 0
//! concave. Physics fixes this: for a mirror seen from distance d, turning
//! the eye ray by dalpha moves the hit point by c_v d dalpha along the
//! surface, turns the normal by k c_v d dalpha, so the reflected ray turns
//! by (1 + 2 c_v d k) dalpha. On a convex mirror the environment is
//! minified and its image-space angular frequency is multiplied by
//! (1 + 2 c_v d k) > 1; on a concave one it drops to 0 at the focal
//! distance d = 1 / (2 c_v |k|). The chain as printed gives exactly this
//! factor with k > 0 convex (tested against a 2D ray-traced circle), while
//! the paper's printed closed forms have (1 - 2 c_v d k), i.e. they assume
//! the opposite sign (docs/ARCHITECTURE.md, section 5).
//!
//! # The derivation (s = sigma_L^2, c = c_i, t = t_min)
//!
//! Unoccluded: Sigma_c = s v v^T with v = (k, 1); the bandlimit gives
//! Sigma_rho = L v v^T with L = s / (1 + b s); C_v^T v = (2 c_v k, -1) and
//! T(d)^T of that is (2 c_v k, -(1 + 2 c_v d k)), so
//!
//! - (sigma_S^o)^2 = 4 c_v^2 k^2 s / (1 + b s)
//! - (sigma_theta^o)^2 = s / (1 + b s)
//! - sigma_theta^2 = (1 + 2 c_v d k)^2 s / (1 + b s)
//!
//! Occluded: Sigma_c = a u u^T + s v v^T with u = (c - t k, -t); as
//! a -> inf, Sigma_c^-1 -> w w^T / s with w = (t, c - t k) / c, and
//! Sigma_rho = (Sigma_c^-1 + B)^-1 -> [[((c - tk)^2 + b c^2 s) / (b t^2),
//! -(c - tk) / (b t)], [-(c - tk) / (b t), 1 / b]]. Through C_v and T(d):
//!
//! - (sigma_S^o)^2 = c_v^2 ((c - 2 t k)^2 + b c^2 s) / (b t^2)
//! - (sigma_theta^o)^2 = 1 / b
//! - sigma_theta^2 = ((t - c_v d (c - 2 t k))^2 + b c_v^2 c^2 d^2 s) / (b t^2)
//!
//! (The print has c + 2 t k, and lacks the c_v^2 of (sigma_S^o)^2.) Note the
//! occluded forms do not tend to the unoccluded ones as t -> inf: sigma_theta^2
//! -> (1 + 2 c_v d k)^2 / b, the unoccluded value for an infinitely detailed
//! environment (s -> inf). Using a large t_min when nothing occludes (the
//! paper's choice, [`super::t_min_unoccluded`]) therefore biases the
//! bandwidth up to the BRDF's own bandlimit.
//!
//! The functions evaluate algebraically equal forms that stay finite for
//! every guarded [`ChainParams`] (b in [0, +inf], t >= MIN_T_MIN), e.g.
//! s / (1 + b s) as 1 / (1 / s + b). For a perfect mirror (b = 0) the
//! occluded forms are +inf (an occluder edge seen in a mirror has unbounded
//! frequency): returned on purpose; they may also overflow to +inf for b
//! within a few hundred orders of magnitude of 0.

use super::params::ChainParams;

/// s / (1 + b s), finite for s >= 0 and b in [0, +inf].
fn band_limited(sigma_l2: f64, b: f64) -> f64 {
    if sigma_l2 == 0.0 {
        0.0
    } else {
        1.0 / (1.0 / sigma_l2 + b)
    }
}

/// Unoccluded object-space spatial variance (sigma_S^o)^2 =
/// Sigma^o[1,1] = 4 c_v^2 k^2 sigma_L^2 / (1 + b sigma_L^2)
/// (Appendix A, eq. 28; (cycles / world unit)^2).
pub fn unoccluded_object_spatial_variance(p: &ChainParams) -> f64 {
    let ck = 2.0 * p.c_v() * p.curvature();
    ck * ck * band_limited(p.sigma_l2(), p.bandlimit())
}

/// Unoccluded object-space angular variance (sigma_theta^o)^2 =
/// Sigma^o[2,2] = sigma_L^2 / (1 + b sigma_L^2) (Appendix A, eq. 28;
/// (cycles / radian)^2).
pub fn unoccluded_object_angular_variance(p: &ChainParams) -> f64 {
    band_limited(p.sigma_l2(), p.bandlimit())
}

/// Unoccluded image-space angular variance sigma_theta^2 = Sigma[2,2] =
/// (1 + 2 c_v d k)^2 sigma_L^2 / (1 + b sigma_L^2) (Appendix A, eq. 29;
/// (cycles / radian)^2). Used for the statistic-smoothing filter sizes.
pub fn unoccluded_image_angular_variance(p: &ChainParams) -> f64 {
    let m = 1.0 + 2.0 * p.c_v() * p.eye_distance() * p.curvature();
    m * m * band_limited(p.sigma_l2(), p.bandlimit())
}

/// Occluded object-space spatial variance, lim a -> inf of Sigma^o[1,1] =
/// c_v^2 ((c_i - 2 t_min k)^2 + b c_i^2 sigma_L^2) / (b t_min^2)
/// (Appendix A, eq. 28 and 30-32; (cycles / world unit)^2). +inf for b = 0.
pub fn occluded_object_spatial_variance(p: &ChainParams) -> f64 {
    let b = p.bandlimit();
    if b == 0.0 {
        return f64::INFINITY;
    }
    let c_over_t = p.cos_theta_i() / p.t_min();
    let g = c_over_t - 2.0 * p.curvature();
    p.c_v() * p.c_v() * (g * g / b + c_over_t * c_over_t * p.sigma_l2())
}

/// Occluded object-space angular variance, lim a -> inf of Sigma^o[2,2] =
/// 1 / b (Appendix A, eq. 28 and 30-32; (cycles / radian)^2). +inf for b = 0.
pub fn occluded_object_angular_variance(p: &ChainParams) -> f64 {
    1.0 / p.bandlimit()
}

/// Occluded image-space angular variance, lim a -> inf of Sigma[2,2] =
/// ((t - c_v d (c_i - 2 t k))^2 + b c_v^2 c_i^2 d^2 sigma_L^2) / (b t^2),
/// t = t_min (Appendix A, eq. 29-32; (cycles / radian)^2). This is the
/// sigma_theta^2 of eq. 8. +inf for b = 0.
pub fn occluded_image_angular_variance(p: &ChainParams) -> f64 {
    let b = p.bandlimit();
    if b == 0.0 {
        return f64::INFINITY;
    }
    let c_over_t = p.cos_theta_i() / p.t_min();
    let g = c_over_t - 2.0 * p.curvature();
    let m = 1.0 - p.eye_distance() * p.c_v() * g;
    let e = p.c_v() * p.eye_distance() * c_over_t;
    m * m / b + e * e * p.sigma_l2()
}

#[cfg(test)]
mod tests {
    use super::super::operators::{chain_occluded, chain_occluded_in, chain_unoccluded, Scalar};
    use super::super::params::{ChainInputs, MIN_T_MIN};
    use super::*;
    use proptest::prelude::*;
    use std::ops::{Add, Div, Mul, Neg, Sub};

    /// Double-double arithmetic (~32 digits), to run the occluded chain at
    /// a = 1e12 without f64's eps * a cancellation.
    #[derive(Clone, Copy, Debug, PartialEq)]
    struct Dd {
        hi: f64,
        lo: f64,
    }

    fn two_sum(a: f64, b: f64) -> (f64, f64) {
        let s = a + b;
        let bb = s - a;
        (s, (a - (s - bb)) + (b - bb))
    }

    fn quick_two_sum(a: f64, b: f64) -> Dd {
        let s = a + b;
        Dd {
            hi: s,
            lo: b - (s - a),
        }
    }

    impl Add for Dd {
        type Output = Dd;
        fn add(self, y: Dd) -> Dd {
            let (s, e) = two_sum(self.hi, y.hi);
            let (t, f) = two_sum(self.lo, y.lo);
            let r = quick_two_sum(s, e + t);
            quick_two_sum(r.hi, r.lo + f)
        }
    }

    impl Neg for Dd {
        type Output = Dd;
        fn neg(self) -> Dd {
            Dd {
                hi: -self.hi,
                lo: -self.lo,
            }
        }
    }

    impl Sub for Dd {
        type Output = Dd;
        fn sub(self, y: Dd) -> Dd {
            self + -y
        }
    }

    impl Mul for Dd {
        type Output = Dd;
        fn mul(self, y: Dd) -> Dd {
            let p = self.hi * y.hi;
            let e = self.hi.mul_add(y.hi, -p) + (self.hi * y.lo + self.lo * y.hi);
            quick_two_sum(p, e)
        }
    }

    impl Div for Dd {
        type Output = Dd;
        fn div(self, y: Dd) -> Dd {
            let q1 = self.hi / y.hi;
            let r = self - y * Dd::from_f64(q1);
            let q2 = r.hi / y.hi;
            let r = r - y * Dd::from_f64(q2);
            let q3 = r.hi / y.hi;
            quick_two_sum(q1, q2) + Dd::from_f64(q3)
        }
    }

    impl Scalar for Dd {
        fn from_f64(x: f64) -> Self {
            Dd { hi: x, lo: 0.0 }
        }
        fn to_f64(self) -> f64 {
            self.hi + self.lo
        }
    }

    #[test]
    fn double_double_arithmetic() {
        let third = Dd::from_f64(1.0) / Dd::from_f64(3.0);
        let back = third * Dd::from_f64(3.0) - Dd::from_f64(1.0);
        assert!(back.to_f64().abs() < 1e-30);
        let big = Dd::from_f64(1e16) + Dd::from_f64(1.0) - Dd::from_f64(1e16);
        assert_eq!(big.to_f64(), 1.0);
    }

    fn params(b_l: f64, ci: f64, cos_v: f64, k: f64, d: f64, t: f64, b: f64) -> ChainParams {
        ChainParams::new(ChainInputs {
            light_bandwidth: b_l,
            cos_theta_i: ci,
            cos_theta_v: cos_v,
            curvature: k,
            eye_distance: d,
            t_min: t,
            bandlimit: b,
        })
        .value
    }

    fn rel_err(got: f64, want: f64) -> f64 {
        (got - want).abs() / want.abs().max(1e-300)
    }

    fn occluded_errors(p: &ChainParams, a: f64) -> [f64; 3] {
        let c = chain_occluded_in::<Dd>(p, a);
        let (object_space, image_space) = (c.object_space.to_f64(), c.image_space.to_f64());
        occluded_errors_of(p, object_space, image_space)
    }

    fn occluded_errors_of(
        p: &ChainParams,
        object_space: super::super::operators::Mat2,
        image_space: super::super::operators::Mat2,
    ) -> [f64; 3] {
        struct C {
            object_space: super::super::operators::Mat2,
            image_space: super::super::operators::Mat2,
        }
        let c = C {
            object_space,
            image_space,
        };
        [
            rel_err(c.object_space.at(0, 0), occluded_object_spatial_variance(p)),
            rel_err(c.object_space.at(1, 1), occluded_object_angular_variance(p)),
            rel_err(c.image_space.at(1, 1), occluded_image_angular_variance(p)),
        ]
    }

    proptest! {
        #[test]
        fn unoccluded_closed_forms_match_chain(
            b_l in 0.0..30.0f64, ci in 0.0..1.0f64, cos_v in 0.05..1.0f64,
            k in -20.0..20.0f64, d in 0.0..50.0f64, b in 0.0..50.0f64,
        ) {
            let p = params(b_l, ci, cos_v, k, d, 1.0, b);
            let c = chain_unoccluded(&p);
            let tol = 1e-12;
            let scale = 1.0 + c.image_space.at(1, 1).abs();
            prop_assert!((c.object_space.at(0, 0) - unoccluded_object_spatial_variance(&p)).abs()
                <= tol * (1.0 + c.object_space.at(0, 0).abs()));
            prop_assert!((c.object_space.at(1, 1) - unoccluded_object_angular_variance(&p)).abs()
                <= tol * (1.0 + c.object_space.at(1, 1).abs()));
            prop_assert!((c.image_space.at(1, 1) - unoccluded_image_angular_variance(&p)).abs()
                <= tol * scale);
            // Off-diagonals of the derivation: -2 c_v k L and
            // -2 c_v k (1 + 2 c_v d k) L.
            let l = unoccluded_object_angular_variance(&p);
            let ck = 2.0 * p.c_v() * k;
            prop_assert!((c.object_space.at(0, 1) + ck * l).abs() <= tol * (1.0 + (ck * l).abs()));
            let img01 = -ck * (1.0 + ck * d) * l;
            prop_assert!((c.image_space.at(0, 1) - img01).abs() <= tol * (1.0 + img01.abs()));
        }

        #[test]
        fn occluded_closed_forms_match_chain_at_large_a(
            b_l in 0.0..30.0f64, ci in 0.05..1.0f64, cos_v in 0.1..1.0f64,
            k in -5.0..5.0f64, d in 0.1..20.0f64, t in 0.1..20.0f64, b in 1e-3..50.0f64,
        ) {
            let p = params(b_l, ci, cos_v, k, d, t, b);
            // Double-double chain at a = 1e12: the limit to ~1e-7.
            for e in occluded_errors(&p, 1e12) {
                prop_assert!(e < 1e-6, "{e}");
            }
            // The f64 chain agrees too, to the precision f64 allows.
            let c = chain_occluded(&p, 1e7);
            for e in occluded_errors_of(&p, c.object_space, c.image_space) {
                prop_assert!(e < 1e-2, "{e}");
            }
        }

        #[test]
        fn scaling_the_scene_scales_spatial_bandwidth_only(
            b_l in 0.0..30.0f64, ci in 0.0..1.0f64, cos_v in 0.01..1.0f64,
            k in -20.0..20.0f64, d in 0.0..50.0f64, t in 1e-3..50.0f64,
            b in 0.0..50.0f64, s in 1e-3..1e3f64,
        ) {
            let p = params(b_l, ci, cos_v, k, d, t, b);
            let q = params(b_l, ci, cos_v, k / s, d * s, t * s, b);
            let close = |x: f64, y: f64| x == y || (x - y).abs() <= 1e-9 * x.abs().max(y.abs());
            let su = unoccluded_object_spatial_variance(&p);
            prop_assert!(close(unoccluded_object_spatial_variance(&q), su / (s * s)));
            prop_assert!(close(unoccluded_object_angular_variance(&q),
                unoccluded_object_angular_variance(&p)));
            prop_assert!(close(unoccluded_image_angular_variance(&q),
                unoccluded_image_angular_variance(&p)));
            let so = occluded_object_spatial_variance(&p);
            prop_assert!(close(occluded_object_spatial_variance(&q), so / (s * s)));
            prop_assert!(close(occluded_object_angular_variance(&q),
                occluded_object_angular_variance(&p)));
            prop_assert!(close(occluded_image_angular_variance(&q),
                occluded_image_angular_variance(&p)));
        }
    }

    #[test]
    fn occluded_chain_converges_to_closed_form_as_a_grows() {
        // The finite-a chain (double-double) approaches the closed forms
        // like 1/a: each factor 100 in a cuts the error by ~100.
        for &(b_l, ci, cos_v, k, d, t, b) in &[
            (6.0, 0.8, 0.6, 0.3, 3.0, 1.5, 0.5),
            (20.0, 0.3, 0.9, -2.0, 10.0, 0.4, 4.0),
            (1.0, 1.0, 1.0, 0.0, 1.0, 5.0, 40.0),
            (0.0, 0.05, 0.1, 0.0, 0.1, 19.0, 43.0),
        ] {
            let p = params(b_l, ci, cos_v, k, d, t, b);
            let errs: Vec<f64> = [1e4, 1e6, 1e8, 1e10, 1e12]
                .iter()
                .map(|&a| occluded_errors(&p, a).into_iter().fold(0.0, f64::max))
                .collect();
            for w in errs.windows(2) {
                assert!(w[1] < w[0] * 0.02 || w[1] < 1e-13, "{errs:?}");
            }
            assert!(errs[4] < 1e-8, "{errs:?}");
        }
    }

    /// Reflects eye rays off a circle (2D) and returns |d phi / d alpha| of
    /// the reflected direction, the distance and cos theta_v at the hit.
    fn circle_mirror_magnification(
        convex: bool,
        r: f64,
        eye: [f64; 2],
        alpha: f64,
    ) -> (f64, f64, f64) {
        let trace = |a: f64| {
            let u = [a.cos(), a.sin()];
            let eu = eye[0] * u[0] + eye[1] * u[1];
            let disc = eu * eu - (eye[0] * eye[0] + eye[1] * eye[1]) + r * r;
            assert!(disc > 0.0);
            let s = if convex {
                -eu - disc.sqrt()
            } else {
                -eu + disc.sqrt()
            };
            assert!(s > 0.0);
            let hit = [eye[0] + s * u[0], eye[1] + s * u[1]];
            let sign = if convex { 1.0 } else { -1.0 };
            let n = [sign * hit[0] / r, sign * hit[1] / r];
            let un = u[0] * n[0] + u[1] * n[1];
            let refl = [u[0] - 2.0 * un * n[0], u[1] - 2.0 * un * n[1]];
            (refl[1].atan2(refl[0]), s, -un)
        };
        let h = 1e-6;
        let (p1, _, _) = trace(alpha + h);
        let (p0, _, _) = trace(alpha - h);
        let mut dphi = p1 - p0;
        if dphi > std::f64::consts::PI {
            dphi -= 2.0 * std::f64::consts::PI;
        }
        if dphi < -std::f64::consts::PI {
            dphi += 2.0 * std::f64::consts::PI;
        }
        let (_, d, cos_v) = trace(alpha);
        ((dphi / (2.0 * h)).abs(), d, cos_v)
    }

    #[test]
    fn convex_positive_curvature_matches_ray_traced_mirror() {
        // Eye outside (convex) or inside (concave) a circle of radius 2,
        // several oblique rays. The image-space angular frequency of a
        // reflected environment is B_L * |d phi / d alpha|; the closed form
        // with b = 0 must reproduce it with k = +1/R convex, -1/R concave.
        let r = 2.0;
        for (convex, eye, alphas) in [
            (true, [0.3, 6.0], [-1.45, -1.55, -1.7, -1.3]),
            (false, [0.2, -0.5], [1.3, 1.5, 1.7, 1.9]),
        ] {
            let k = if convex { 1.0 / r } else { -1.0 / r };
            for alpha in alphas {
                let (mag, d, cos_v) = circle_mirror_magnification(convex, r, eye, alpha);
                let p = params(3.0, 1.0, cos_v, k, d, 1.0, 0.0);
                let closed = (unoccluded_image_angular_variance(&p) / p.sigma_l2()).sqrt();
                assert!(
                    (closed - mag).abs() < 1e-5 * mag.max(1.0),
                    "{convex} {alpha}: {closed} vs {mag}"
                );
                let print_sign = (1.0 - 2.0 * p.c_v() * d * k).abs();
                assert!(
                    (print_sign - mag).abs() > 1e-2,
                    "the printed sign must not match"
                );
            }
        }
    }

    #[test]
    fn convex_mirror_raises_and_flat_mirror_keeps_bandwidth() {
        for b in [0.0, 0.05, 4.0] {
            let flat = params(6.0, 0.9, 0.7, 0.0, 3.0, 2.0, b);
            let convex = params(6.0, 0.9, 0.7, 0.5, 3.0, 2.0, b);
            assert!(
                unoccluded_image_angular_variance(&convex)
                    > unoccluded_image_angular_variance(&flat)
            );
            if b > 0.0 {
                assert!(
                    occluded_image_angular_variance(&convex)
                        > occluded_image_angular_variance(&flat)
                );
            }
        }
        let flat_mirror = params(6.0, 0.9, 0.7, 0.0, 3.0, 2.0, 0.0);
        assert_eq!(unoccluded_image_angular_variance(&flat_mirror), 4.0);
    }

    #[test]
    fn occluded_tends_to_brdf_bandlimit_for_far_occluders() {
        let p = params(6.0, 0.9, 0.7, 0.3, 3.0, 1e9, 0.2);
        let m = 1.0 + 2.0 * p.c_v() * 3.0 * 0.3;
        assert!(rel_err(occluded_image_angular_variance(&p), m * m / 0.2) < 1e-6);
        assert_eq!(occluded_object_angular_variance(&p), 5.0);
    }

    #[test]
    fn no_nan_anywhere_on_the_extreme_grid() {
        let b_ls = [0.0, 1.0, 1e6];
        let cis = [0.0, 1e-7, 0.5, 1.0];
        let cos_vs = [0.0, 1e-7, 1e-3, 0.5, 1.0];
        let ks = [0.0, 1.0, -1.0, 1e6, -1e6];
        let ds = [0.0, 1e-3, 1.0, 1e6];
        let ts = [-1.0, 0.0, 1e-12, 1e-3, 1.0, 1e6];
        let bs = [
            0.0,
            4e-5,
            1.0,
            4.0 * std::f64::consts::PI.powi(2),
            f64::INFINITY,
        ];
        for &b_l in &b_ls {
            for &ci in &cis {
                for &cv in &cos_vs {
                    for &k in &ks {
                        for &d in &ds {
                            for &t in &ts {
                                for &b in &bs {
                                    let p = params(b_l, ci, cv, k, d, t, b);
                                    assert!(p.t_min() >= MIN_T_MIN);
                                    let un = [
                                        unoccluded_object_spatial_variance(&p),
                                        unoccluded_object_angular_variance(&p),
                                        unoccluded_image_angular_variance(&p),
                                    ];
                                    let oc = [
                                        occluded_object_spatial_variance(&p),
                                        occluded_object_angular_variance(&p),
                                        occluded_image_angular_variance(&p),
                                    ];
                                    for v in un {
                                        assert!(v.is_finite() && v >= 0.0, "{p:?}");
                                    }
                                    for v in oc {
                                        if b == 0.0 {
                                            assert_eq!(v, f64::INFINITY);
                                        } else {
                                            assert!(v.is_finite() && v >= 0.0, "{p:?} {v}");
                                        }
                                    }
                                    if b.is_finite() {
                                        let c = chain_unoccluded(&p);
                                        assert!(
                                            c.object_space.is_finite() && c.image_space.is_finite()
                                        );
                                        let c = chain_occluded(&p, 1e8);
                                        assert!(
                                            c.object_space.is_finite() && c.image_space.is_finite()
                                        );
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
    }
}
