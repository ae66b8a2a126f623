//! Energy-normalized modified Phong (Lafortune and Willems 1994):
//! `f = kd / pi + ks (e + 2) / (2 pi) cos^e(alpha)`, alpha the angle between
//! `wi` and the mirror direction of `wo`. The normalization makes the glossy
//! lobe's albedo exactly `ks` at normal incidence (less towards grazing,
//! where the lobe is clipped by the horizon), so `kd + ks <= 1` conserves
//! energy. Sampling mixes a cosine lobe and the Phong lobe around the mirror
//! direction, weighted by the max components of `kd` and `ks`.

use crate::material::{clamp_nan_low, finite_or_zero, sanitize_color, BsdfSample};
use crate::math::frame::{reflect_local, same_upper_hemisphere, Frame};
use crate::math::warp::{
    clamp_unit, cosine_hemisphere_pdf, sample_cosine_hemisphere, spherical_direction, INV_2PI,
};
use glam::{Vec2, Vec3};
use std::f32::consts::{FRAC_1_PI, TAU};

/// Normalized Phong reflector.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Phong {
    kd: Vec3,
    ks: Vec3,
    exponent: f32,
    /// Probability of sampling the diffuse lobe; 0 when both are black.
    diffuse_weight: f32,
    /// False when kd and ks are both black: nothing to sample.
    reflects: bool,
}

impl Phong {
    /// Phong with diffuse `kd`, specular `ks` and exponent `e >= 0`
    /// (negative or NaN inputs become 0).
    pub fn new(kd: Vec3, ks: Vec3, exponent: f32) -> Self {
        let (kd, ks) = (sanitize_color(kd), sanitize_color(ks));
        let (md, ms) = (kd.max_element(), ks.max_element());
        let reflects = md + ms > 0.0;
        Self {
            kd,
            ks,
            exponent: clamp_nan_low(exponent, 0.0, f32::MAX),
            diffuse_weight: if reflects { md / (md + ms) } else { 0.0 },
            reflects,
        }
    }

    /// Diffuse reflectance.
    pub fn kd(&self) -> Vec3 {
        self.kd
    }

    /// Specular reflectance at normal incidence.
    pub fn ks(&self) -> Vec3 {
        self.ks
    }

    /// Phong exponent.
    pub fn exponent(&self) -> f32 {
        self.exponent
    }

    /// cos^e of the angle between `wi` and the mirror direction of `wo`.
    fn lobe(&self, wo: Vec3, wi: Vec3) -> f32 {
        let cos_alpha = wi.dot(reflect_local(wo)).clamp(0.0, 1.0);
        cos_alpha.powf(self.exponent)
    }

    /// BRDF value above the horizon, 0 elsewhere.
    pub fn eval(&self, wo: Vec3, wi: Vec3) -> Vec3 {
        if !same_upper_hemisphere(wo, wi) {
            return Vec3::ZERO;
        }
        let glossy = (self.exponent + 2.0) * INV_2PI * self.lobe(wo, wi);
        finite_or_zero(self.kd * FRAC_1_PI + self.ks * glossy)
    }

    /// Mixture sample; `None` when `wo` is below the horizon, the BRDF is
    /// black, or the Phong lobe sends `wi` below the horizon.
    pub fn sample(&self, wo: Vec3, u: Vec2) -> Option<BsdfSample> {
        if wo.z <= 0.0 || !self.reflects {
            return None;
        }
        let wd = self.diffuse_weight;
        let wi = if u.x < wd {
            sample_cosine_hemisphere(Vec2::new(clamp_unit(u.x / wd), u.y))
        } else {
            let u0 = clamp_unit((u.x - wd) / (1.0 - wd));
            self.sample_lobe(wo, Vec2::new(u0, u.y))
        };
        let pdf = self.pdf(wo, wi);
        (pdf > 0.0).then(|| BsdfSample {
            wi,
            f: self.eval(wo, wi),
            pdf,
            delta: false,
        })
    }

    /// Direction around the mirror direction with density
    /// `(e + 1) / (2 pi) cos^e(alpha)` over the sphere.
    fn sample_lobe(&self, wo: Vec3, u: Vec2) -> Vec3 {
        // cos = u^(1/(e+1)); sin via expm1 so that large exponents do not
        // snap directions near the axis onto it through 1 - cos^2.
        let log_cos = u.x.ln() / (self.exponent + 1.0);
        let cos_alpha = log_cos.exp();
        let sin_alpha = (-(2.0 * log_cos).exp_m1()).max(0.0).sqrt();
        let local = spherical_direction(sin_alpha, cos_alpha, TAU * u.y);
        let axis = reflect_local(wo).normalize_or(Vec3::Z);
        Frame::from_normal(axis).to_world(local)
    }

    /// Mixture density of [`Self::sample`].
    pub fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        if !same_upper_hemisphere(wo, wi) || !self.reflects {
            return 0.0;
        }
        let wd = self.diffuse_weight;
        let lobe_pdf = (self.exponent + 1.0) * INV_2PI * self.lobe(wo, wi);
        let pdf = wd * cosine_hemisphere_pdf(wi.z) + (1.0 - wd) * lobe_pdf;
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

    const EXPONENTS: [f32; 4] = [1.0, 10.0, 100.0, 1000.0];

    #[test]
    fn chi2_sample_matches_pdf() {
        let tests = EXPONENTS.len() * ANGLES.len() * 2;
        for e in EXPONENTS {
            for deg in ANGLES {
                // A mixture of both lobes, then the glossy lobe alone.
                for kd in [0.3, 0.0] {
                    let b: Bsdf = Phong::new(Vec3::splat(kd), Vec3::splat(0.7), e).into();
                    let out = chi2(&b, wo_at(deg), e >= 100.0, tests);
                    assert!(out.passed(), "e={e} wo={deg} kd={kd}: {out:?}");
                }
            }
        }
    }

    #[test]
    fn sample_carries_eval_and_pdf() {
        for e in EXPONENTS {
            let b: Bsdf = Phong::new(Vec3::new(0.1, 0.3, 0.2), Vec3::new(0.5, 0.4, 0.6), e).into();
            for deg in ANGLES {
                assert_sample_matches_eval(&b, wo_at(deg));
            }
        }
    }

    #[test]
    fn white_furnace() {
        for e in EXPONENTS {
            let glossy: Bsdf = Phong::new(Vec3::ZERO, Vec3::ONE, e).into();
            for deg in [0.0, 45.0, 85.0] {
                let a = albedo(&glossy, wo_at(deg)).x;
                assert!(a <= 1.0 + 1e-4, "e={e} wo={deg}: {a}");
                if deg == 0.0 {
                    // The lobe is entirely above the horizon: exactly ks.
                    assert!((a - 1.0).abs() < 1e-3, "e={e}: {a}");
                }
                let mc = sampled_albedo(&glossy, wo_at(deg), 200_000).x;
                assert!(
                    (mc - a).abs() < 0.02 * a.max(0.05),
                    "e={e} wo={deg}: {mc} vs {a}"
                );
            }
            let mixed: Bsdf = Phong::new(Vec3::splat(0.5), Vec3::splat(0.5), e).into();
            let a = albedo(&mixed, wo_at(0.0)).x;
            assert!((a - 1.0).abs() < 1e-3, "e={e}: {a}");
        }
    }

    #[test]
    fn reciprocal_and_finite() {
        for e in EXPONENTS {
            let b: Bsdf = Phong::new(Vec3::splat(0.2), Vec3::splat(0.8), e).into();
            assert_reciprocal(&b);
            assert_finite_at_grazing(&b);
        }
        let black: Bsdf = Phong::new(Vec3::ZERO, Vec3::ZERO, 10.0).into();
        assert!(black.sample(Vec3::Z, Vec2::splat(0.5)).is_none());
        assert_eq!(black.pdf(Vec3::Z, Vec3::Z), 0.0);
    }
}
