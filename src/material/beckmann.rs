//! Beckmann microfacet conductor (Walter et al. 2007):
//! `f = D(h) G(wo, wi) F(wo.h) / (4 cos_o cos_i)` with the Beckmann normal
//! distribution, the height-correlated Smith masking-shadowing
//! `G = 1 / (1 + Lambda(wo) + Lambda(wi))` using Walter's rational
//! approximation of Lambda, and Schlick's Fresnel with a colour `f0` (a
//! tinted metal; there is no diffuse layer). Sampling draws `h` from
//! `D(h) cos(theta_h)` (not the visible normals), then reflects `wo`.
//! Single scattering only: rough metals lose some energy.

use crate::material::{
    clamp_nan_low, finite_or_zero, sanitize_color, BsdfSample, MIN_BECKMANN_ALPHA,
};
use crate::math::frame::{reflect, same_upper_hemisphere, tan2_theta};
use crate::math::warp::{clamp_unit, spherical_direction};
use glam::{Vec2, Vec3};
use std::f32::consts::{PI, TAU};

/// Beckmann microfacet reflector.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Beckmann {
    alpha: f32,
    f0: Vec3,
}

impl Beckmann {
    /// Beckmann with RMS slope `alpha` (clamped to at least
    /// [`MIN_BECKMANN_ALPHA`]; NaN becomes that minimum) and normal-incidence
    /// reflectance `f0` (clamped to [0, 1]).
    pub fn new(alpha: f32, f0: Vec3) -> Self {
        Self {
            alpha: clamp_nan_low(alpha, MIN_BECKMANN_ALPHA, 1e3),
            f0: sanitize_color(f0).min(Vec3::ONE),
        }
    }

    /// RMS microfacet slope.
    pub fn alpha(&self) -> f32 {
        self.alpha
    }

    /// Reflectance at normal incidence.
    pub fn f0(&self) -> Vec3 {
        self.f0
    }

    /// Beckmann normal distribution D(h), normalized so that
    /// ∫ D(h) cos(theta_h) dh = 1.
    pub fn d(&self, h: Vec3) -> f32 {
        if h.z <= 0.0 {
            return 0.0;
        }
        let c2 = h.z * h.z;
        let a2 = self.alpha * self.alpha;
        let e = (-tan2_theta(h) / a2).exp();
        // Once exp underflows, the cos^4 denominator could be 0 as well.
        if e == 0.0 {
            return 0.0;
        }
        e / (PI * a2 * c2 * c2)
    }

    /// Smith Lambda for Beckmann, Walter et al.'s rational approximation.
    pub fn lambda(&self, w: Vec3) -> f32 {
        let tan2 = tan2_theta(w);
        if tan2 == 0.0 {
            return 0.0;
        }
        let a = 1.0 / (self.alpha * tan2.sqrt());
        if a >= 1.6 {
            return 0.0;
        }
        (1.0 - 1.259 * a + 0.396 * a * a) / (3.535 * a + 2.181 * a * a)
    }

    /// Height-correlated masking-shadowing (symmetric, so reciprocal).
    pub fn g(&self, wo: Vec3, wi: Vec3) -> f32 {
        1.0 / (1.0 + self.lambda(wo) + self.lambda(wi))
    }

    /// Schlick's Fresnel for the cosine between `wo` and the half vector.
    fn fresnel(&self, cos: f32) -> Vec3 {
        let m = (1.0 - cos.clamp(0.0, 1.0)).powi(5);
        self.f0 + (Vec3::ONE - self.f0) * m
    }

    /// BRDF value above the horizon, 0 elsewhere.
    pub fn eval(&self, wo: Vec3, wi: Vec3) -> Vec3 {
        if !same_upper_hemisphere(wo, wi) {
            return Vec3::ZERO;
        }
        let Some(h) = (wo + wi).try_normalize() else {
            return Vec3::ZERO;
        };
        let scalar = self.d(h) * self.g(wo, wi) / (4.0 * wo.z * wi.z);
        finite_or_zero(self.fresnel(wo.dot(h)) * scalar)
    }

    /// Reflects `wo` about `h ~ D(h) cos(theta_h)`; `None` when `wo` is
    /// below the horizon or the reflection leaves the hemisphere.
    pub fn sample(&self, wo: Vec3, u: Vec2) -> Option<BsdfSample> {
        if wo.z <= 0.0 {
            return None;
        }
        // tan^2 = -alpha^2 ln(1 - u); ln_1p keeps precision for small u, and
        // sin from tan (not from 1 - cos^2) keeps it near the pole, where
        // f32 would otherwise snap small slopes onto the exact normal.
        let tan2 = -self.alpha * self.alpha * (-clamp_unit(u.x)).ln_1p();
        let cos_h = 1.0 / (1.0 + tan2).sqrt();
        let sin_h = tan2.sqrt() * cos_h;
        let h = spherical_direction(sin_h, cos_h, TAU * u.y);
        if wo.dot(h) <= 0.0 {
            return None;
        }
        let wi = reflect(wo, h).normalize_or_zero();
        let pdf = self.pdf(wo, wi);
        (pdf > 0.0).then(|| BsdfSample {
            wi,
            f: self.eval(wo, wi),
            pdf,
            delta: false,
        })
    }

    /// `D(h) cos(theta_h) / (4 wo.h)` with `h` the half vector of (wo, wi),
    /// 0 below the horizon (where samples are rejected).
    pub fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        if !same_upper_hemisphere(wo, wi) {
            return 0.0;
        }
        let Some(h) = (wo + wi).try_normalize() else {
            return 0.0;
        };
        let wo_h = wo.dot(h);
        if wo_h <= 0.0 {
            return 0.0;
        }
        let pdf = self.d(h) * h.z / (4.0 * wo_h);
        if pdf.is_finite() {
            pdf
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::material::testing::*;
    use crate::material::Bsdf;
    use crate::math::chi2::{integrate_sphere, ThetaSpacing};

    const ALPHAS: [f32; 3] = [0.05, 0.2, 0.6];

    #[test]
    fn distribution_is_normalized() {
        for alpha in ALPHAS {
            let b = Beckmann::new(alpha, Vec3::ONE);
            let total = integrate_sphere(Vec3::Z, ThetaSpacing::Power(2.0), (64, 16), 1e-9, |h| {
                (b.d(h) * h.z.max(0.0)) as f64
            });
            assert!((total - 1.0).abs() < 1e-4, "alpha={alpha}: {total}");
        }
    }

    #[test]
    fn chi2_sample_matches_pdf() {
        let tests = ALPHAS.len() * ANGLES.len();
        for alpha in ALPHAS {
            for deg in ANGLES {
                let b: Bsdf = Beckmann::new(alpha, Vec3::new(0.9, 0.7, 0.5)).into();
                let out = chi2(&b, wo_at(deg), alpha <= 0.2, tests);
                assert!(out.passed(), "alpha={alpha} wo={deg}: {out:?}");
            }
        }
    }

    #[test]
    fn sample_carries_eval_and_pdf() {
        for alpha in ALPHAS {
            let b: Bsdf = Beckmann::new(alpha, Vec3::new(0.9, 0.7, 0.5)).into();
            for deg in ANGLES {
                assert_sample_matches_eval(&b, wo_at(deg));
            }
        }
    }

    #[test]
    fn white_furnace() {
        for alpha in ALPHAS {
            let b: Bsdf = Beckmann::new(alpha, Vec3::ONE).into();
            for deg in [0.0, 45.0, 85.0] {
                let a = albedo(&b, wo_at(deg)).x;
                assert!(a <= 1.0 + 1e-4 && a > 0.0, "alpha={alpha} wo={deg}: {a}");
                let mc = sampled_albedo(&b, wo_at(deg), 200_000).x;
                assert!(
                    (mc - a).abs() < 0.02 * a,
                    "alpha={alpha} wo={deg}: {mc} vs {a}"
                );
            }
        }
        let smooth: Bsdf = Beckmann::new(0.05, Vec3::ONE).into();
        let a = albedo(&smooth, wo_at(0.0)).x;
        assert!(a > 0.9, "{a}");
    }

    #[test]
    fn fresnel_tints_towards_white_at_grazing() {
        let b = Beckmann::new(0.3, Vec3::new(0.9, 0.5, 0.1));
        assert!((b.fresnel(1.0) - b.f0()).length() < 1e-6);
        assert!((b.fresnel(0.0) - Vec3::ONE).length() < 1e-6);
    }

    #[test]
    fn reciprocal_and_finite() {
        for alpha in [MIN_BECKMANN_ALPHA, 0.05, 0.2, 0.6, 1.0] {
            let b: Bsdf = Beckmann::new(alpha, Vec3::new(0.9, 0.7, 0.5)).into();
            assert_reciprocal(&b);
            assert_finite_at_grazing(&b);
        }
        assert_eq!(
            Beckmann::new(f32::NAN, Vec3::ONE).alpha(),
            MIN_BECKMANN_ALPHA
        );
        // cos^4 underflows to 0 here: D must still be 0, not NaN.
        let h = Vec3::new(1.0, 0.0, 1e-20);
        assert_eq!(Beckmann::new(0.5, Vec3::ONE).d(h), 0.0);
    }
}
