//! Ideal diffuse reflection, `f = albedo / pi`, sampled with a cosine
//! distribution (which makes the sample weight exactly the albedo). Owns
//! nothing else; textured albedo is resolved by the caller.

use crate::material::{sanitize_color, BsdfSample};
use crate::math::frame::same_upper_hemisphere;
use crate::math::warp::{cosine_hemisphere_pdf, sample_cosine_hemisphere};
use glam::{Vec2, Vec3};
use std::f32::consts::FRAC_1_PI;

/// Lambertian reflector.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lambert {
    albedo: Vec3,
}

impl Lambert {
    /// Lambertian with the given albedo (negative or NaN components become 0;
    /// values above 1 are kept, they are the caller's choice).
    pub fn new(albedo: Vec3) -> Self {
        Self {
            albedo: sanitize_color(albedo),
        }
    }

    /// The albedo (hemispherical reflectance).
    pub fn albedo(&self) -> Vec3 {
        self.albedo
    }

    /// `albedo / pi` above the horizon, 0 elsewhere.
    pub fn eval(&self, wo: Vec3, wi: Vec3) -> Vec3 {
        if same_upper_hemisphere(wo, wi) {
            self.albedo * FRAC_1_PI
        } else {
            Vec3::ZERO
        }
    }

    /// Cosine-weighted `wi`; `None` for `wo` below the horizon or a draw on
    /// the horizon itself.
    pub fn sample(&self, wo: Vec3, u: Vec2) -> Option<BsdfSample> {
        if wo.z <= 0.0 {
            return None;
        }
        let wi = sample_cosine_hemisphere(u);
        let pdf = self.pdf(wo, wi);
        (pdf > 0.0).then(|| BsdfSample {
            wi,
            f: self.eval(wo, wi),
            pdf,
            delta: false,
        })
    }

    /// `cos(theta_i) / pi` above the horizon.
    pub fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        if same_upper_hemisphere(wo, wi) {
            cosine_hemisphere_pdf(wi.z)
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

    #[test]
    fn chi2_sample_matches_pdf() {
        let b: Bsdf = Lambert::new(Vec3::splat(0.5)).into();
        for deg in ANGLES {
            let out = chi2(&b, wo_at(deg), false, ANGLES.len());
            assert!(out.passed(), "wo={deg}: {out:?}");
        }
    }

    #[test]
    fn sample_carries_eval_and_pdf() {
        let b: Bsdf = Lambert::new(Vec3::new(0.2, 0.5, 0.9)).into();
        for deg in ANGLES {
            assert_sample_matches_eval(&b, wo_at(deg));
        }
    }

    #[test]
    fn white_furnace_is_one() {
        let b: Bsdf = Lambert::new(Vec3::ONE).into();
        for deg in ANGLES {
            let a = albedo(&b, wo_at(deg));
            assert!((a - Vec3::ONE).abs().max_element() < 1e-4, "wo={deg}: {a}");
            let mc = sampled_albedo(&b, wo_at(deg), 10_000);
            assert!(
                (mc - Vec3::ONE).abs().max_element() < 1e-5,
                "wo={deg}: {mc}"
            );
        }
    }

    #[test]
    fn reciprocal_and_finite() {
        let b: Bsdf = Lambert::new(Vec3::splat(0.7)).into();
        assert_reciprocal(&b);
        assert_finite_at_grazing(&b);
        assert_eq!(b.eval(wo_at(30.0), -Vec3::Z), Vec3::ZERO);
        assert_eq!(b.eval(-Vec3::Z, wo_at(30.0)), Vec3::ZERO);
        assert!(b.sample(-Vec3::Z, Vec2::splat(0.3)).is_none());
    }
}
