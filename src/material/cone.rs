//! The view-evaluated BRDF cone of section 4 (Figure 3): the lobe's mean
//! direction mu_rho and standard deviation sigma_rho, and the BRDF bandlimit b
//! of eq. 25, per BSDF. The formulas live in `frequency::brdf_cone`; this maps
//! each BSDF kind onto them.

use glam::Vec3;

use super::Bsdf;
use crate::frequency::brdf_cone::{
    beckmann_to_phong_exponent, brdf_bandlimit, phong_cone_sigma, LAMBERT_PHONG_EXPONENT,
    MAX_CONE_SIGMA,
};

/// A BRDF's footprint seen from `wo`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BrdfCone {
    /// Mean direction (world, unit): the normal for Lambert, the mirror direction of `wo` for lobes.
    pub mu: Vec3,
    /// Standard deviation (radians); 3 sigma = pi/2 covers the hemisphere.
    pub sigma: f32,
    /// Phong-equivalent exponent of the lobe (1 for Lambert, +inf for a mirror).
    pub exponent: f32,
    /// Eq. 25's bandlimit b = 4 pi^2 / s.
    pub bandlimit: f32,
    /// Whether any of the inputs had to be clamped.
    pub clamped: bool,
}

impl BrdfCone {
    /// True when the lobe is the whole hemisphere (its radiance does not depend on the view).
    pub fn is_hemisphere(&self) -> bool {
        self.sigma as f64 >= MAX_CONE_SIGMA - 1e-9 && self.mu.is_finite()
    }
}

fn reflect(wo: Vec3, n: Vec3) -> Vec3 {
    (2.0 * wo.dot(n) * n - wo).normalize_or_zero()
}

/// The cone of `bsdf` at a surface with normal `n` seen from `wo` (both world, unit).
pub fn brdf_cone(bsdf: &Bsdf, n: Vec3, wo: Vec3) -> BrdfCone {
    let hemisphere = |s: f64, clamped: bool| {
        let b = brdf_bandlimit(s);
        BrdfCone {
            mu: n,
            sigma: MAX_CONE_SIGMA as f32,
            exponent: s as f32,
            bandlimit: b.value as f32,
            clamped: clamped || b.clamped,
        }
    };
    let lobe = |e: f64, clamped: bool| {
        let sigma = phong_cone_sigma(e);
        let b = brdf_bandlimit(e);
        BrdfCone {
            mu: reflect(wo, n),
            sigma: sigma.value as f32,
            exponent: e as f32,
            bandlimit: b.value as f32,
            clamped: clamped || b.clamped,
        }
    };
    match bsdf {
        Bsdf::Lambert(_) => hemisphere(LAMBERT_PHONG_EXPONENT, false),
        Bsdf::Phong(p) if p.kd().max_element() > 0.0 => {
            // the diffuse part spans the hemisphere; band-limit as the sharper lobe
            let c = lobe(p.exponent() as f64, false);
            BrdfCone {
                mu: n,
                sigma: MAX_CONE_SIGMA as f32,
                ..c
            }
        }
        Bsdf::Phong(p) => lobe(p.exponent() as f64, false),
        Bsdf::Beckmann(b) => {
            let e = beckmann_to_phong_exponent(b.alpha() as f64);
            lobe(e.value, e.clamped)
        }
        Bsdf::Mirror(_) => BrdfCone {
            mu: reflect(wo, n),
            sigma: 0.0,
            exponent: f32::INFINITY,
            bandlimit: 0.0,
            clamped: false,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::material::{Beckmann, Lambert};

    #[test]
    fn lambert_is_the_hemisphere_and_lobes_shrink_with_gloss() {
        let n = Vec3::Z;
        let wo = Vec3::new(0.6, 0.0, 0.8);
        let l = brdf_cone(&Bsdf::Lambert(Lambert::new(Vec3::ONE)), n, wo);
        assert!(l.is_hemisphere() && l.mu == n);
        let rough = brdf_cone(&Bsdf::Beckmann(Beckmann::new(0.3, Vec3::ONE)), n, wo);
        let sharp = brdf_cone(&Bsdf::Beckmann(Beckmann::new(0.05, Vec3::ONE)), n, wo);
        assert!(sharp.sigma < rough.sigma && rough.sigma < l.sigma);
        assert!((sharp.mu - Vec3::new(-0.6, 0.0, 0.8)).length() < 1e-5);
        assert!(
            sharp.bandlimit < rough.bandlimit,
            "shinier lobes band-limit less"
        );
    }
}
