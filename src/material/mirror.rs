//! Perfect specular reflection (a Dirac delta lobe) with a plain colour
//! tint: reflectance = `tint` at every angle, no Fresnel term (the tint is
//! the caller's full reflectance, e.g. a metal's base colour). It is never
//! hit by light sampling: `eval` and `pdf` are 0.

use crate::material::{finite_or_zero, sanitize_color, BsdfSample};
use crate::math::frame::reflect_local;
use glam::{Vec2, Vec3};

/// Smallest cosine the delta sample divides by, so `tint / cos` stays
/// finite for absurdly grazing `wo` (the weight is then slightly < tint).
const MIN_COS: f32 = 1e-7;

/// Ideal mirror.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mirror {
    tint: Vec3,
}

impl Mirror {
    /// Mirror reflecting `tint` (negative or NaN components become 0).
    pub fn new(tint: Vec3) -> Self {
        Self {
            tint: sanitize_color(tint),
        }
    }

    /// The reflectance.
    pub fn tint(&self) -> Vec3 {
        self.tint
    }

    /// Always 0: a delta lobe has no finite value for any given pair.
    pub fn eval(&self, _wo: Vec3, _wi: Vec3) -> Vec3 {
        Vec3::ZERO
    }

    /// The mirror direction, `delta: true`, `pdf = 1` and (pbrt's
    /// convention) `f = tint / cos(theta_i)`, so that `weight() == tint`.
    pub fn sample(&self, wo: Vec3, _u: Vec2) -> Option<BsdfSample> {
        if wo.z <= 0.0 {
            return None;
        }
        let wi = reflect_local(wo);
        Some(BsdfSample {
            wi,
            f: finite_or_zero(self.tint / wi.z.max(MIN_COS)),
            pdf: 1.0,
            delta: true,
        })
    }

    /// Always 0: a delta lobe is never chosen by another strategy.
    pub fn pdf(&self, _wo: Vec3, _wi: Vec3) -> f32 {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::material::testing::*;
    use crate::material::Bsdf;

    #[test]
    fn reflects_with_weight_equal_to_tint() {
        let tint = Vec3::new(0.9, 0.6, 0.3);
        let b: Bsdf = Mirror::new(tint).into();
        for deg in ANGLES {
            let wo = wo_at(deg);
            let s = b.sample(wo, Vec2::new(0.3, 0.7)).unwrap();
            assert!(s.delta);
            assert!((s.wi - Vec3::new(-wo.x, -wo.y, wo.z)).length() < 1e-6);
            assert!((s.weight() - tint).abs().max_element() < 1e-5, "{s:?}");
            assert_eq!(b.eval(wo, s.wi), Vec3::ZERO);
            assert_eq!(b.pdf(wo, s.wi), 0.0);
        }
        assert!(b.is_delta());
        assert!(b.sample(-Vec3::Z, Vec2::ZERO).is_none());
    }

    #[test]
    fn finite_at_grazing() {
        let b: Bsdf = Mirror::new(Vec3::ONE).into();
        assert_finite_at_grazing(&b);
        let s = b.sample(Vec3::new(1.0, 0.0, 1e-30), Vec2::ZERO).unwrap();
        assert!(s.f.is_finite() && s.weight().max_element() <= 1.0);
    }
}
