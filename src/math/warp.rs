//! Warps from the unit square to disks, hemispheres and spheres, with their
//! densities, plus spherical-coordinate helpers. Names follow pbrt-v4
//! (`sample_x` / `x_pdf`). Everything here lives in a local frame with +z as
//! the pole; it does not know about shading frames or BRDFs.

use crate::math::ONE_MINUS_EPSILON;
use glam::{Vec2, Vec3};
use std::f32::consts::{FRAC_1_PI, FRAC_PI_2, FRAC_PI_4, TAU};

/// `1 / (2 pi)`.
pub const INV_2PI: f32 = 0.5 * FRAC_1_PI;
/// `1 / (4 pi)`.
pub const INV_4PI: f32 = 0.25 * FRAC_1_PI;

/// Maps `u` in [0,1)^2 uniformly onto the unit disk with Shirley and Chiu's
/// concentric mapping, which keeps strata compact (good for QMC points).
pub fn sample_uniform_disk_concentric(u: Vec2) -> Vec2 {
    let o = 2.0 * u - Vec2::ONE;
    if o.x == 0.0 && o.y == 0.0 {
        return Vec2::ZERO;
    }
    let (r, theta) = if o.x.abs() > o.y.abs() {
        (o.x, FRAC_PI_4 * (o.y / o.x))
    } else {
        (o.y, FRAC_PI_2 - FRAC_PI_4 * (o.x / o.y))
    };
    r * Vec2::new(theta.cos(), theta.sin())
}

/// Density of [`sample_uniform_disk_concentric`] with respect to area.
pub fn uniform_disk_pdf() -> f32 {
    FRAC_1_PI
}

/// Cosine-weighted direction on the +z hemisphere (Malley's method).
/// The result may lie exactly on the horizon (z = 0) on the disk's rim.
pub fn sample_cosine_hemisphere(u: Vec2) -> Vec3 {
    let d = sample_uniform_disk_concentric(u);
    let z = (1.0 - d.length_squared()).max(0.0).sqrt();
    Vec3::new(d.x, d.y, z)
}

/// Solid-angle density of [`sample_cosine_hemisphere`]; 0 below the horizon.
pub fn cosine_hemisphere_pdf(cos_theta: f32) -> f32 {
    cos_theta.max(0.0) * FRAC_1_PI
}

/// Uniform direction on the +z hemisphere.
pub fn sample_uniform_hemisphere(u: Vec2) -> Vec3 {
    let z = u.x;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = TAU * u.y;
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// Solid-angle density of [`sample_uniform_hemisphere`].
pub fn uniform_hemisphere_pdf() -> f32 {
    INV_2PI
}

/// Uniform direction on the unit sphere.
pub fn sample_uniform_sphere(u: Vec2) -> Vec3 {
    let z = 1.0 - 2.0 * u.x;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = TAU * u.y;
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// Solid-angle density of [`sample_uniform_sphere`].
pub fn uniform_sphere_pdf() -> f32 {
    INV_4PI
}

/// Direction from the sine and cosine of its polar angle and its azimuth,
/// clamping the trigonometric inputs so round-off cannot leave the sphere.
pub fn spherical_direction(sin_theta: f32, cos_theta: f32, phi: f32) -> Vec3 {
    let s = sin_theta.clamp(-1.0, 1.0);
    Vec3::new(s * phi.cos(), s * phi.sin(), cos_theta.clamp(-1.0, 1.0))
}

/// Polar angle of a unit vector, in [0, pi].
pub fn spherical_theta(v: Vec3) -> f32 {
    v.z.clamp(-1.0, 1.0).acos()
}

/// Azimuth of a vector, in [0, 2 pi).
pub fn spherical_phi(v: Vec3) -> f32 {
    let p = v.y.atan2(v.x);
    let p = if p < 0.0 { p + TAU } else { p };
    // atan2 may round -tiny + 2 pi up to exactly 2 pi.
    if p >= TAU {
        0.0
    } else {
        p
    }
}

/// Clamps a remapped uniform into [0, 1) so that warps never see 1.
pub fn clamp_unit(u: f32) -> f32 {
    u.clamp(0.0, ONE_MINUS_EPSILON)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::chi2::{chi2_test, DirectionalChi2};
    use crate::math::sampler::Rng;

    #[test]
    fn warps_produce_unit_vectors_in_their_domain() {
        let mut rng = Rng::new(1, 0);
        for _ in 0..10_000 {
            let u = rng.next_vec2();
            let d = sample_uniform_disk_concentric(u);
            assert!(d.length() <= 1.0 + 1e-6);
            let c = sample_cosine_hemisphere(u);
            assert!((c.length() - 1.0).abs() < 1e-5 && c.z >= 0.0);
            let h = sample_uniform_hemisphere(u);
            assert!((h.length() - 1.0).abs() < 1e-5 && h.z >= 0.0);
            let s = sample_uniform_sphere(u);
            assert!((s.length() - 1.0).abs() < 1e-5);
        }
        assert_eq!(sample_uniform_disk_concentric(Vec2::splat(0.5)), Vec2::ZERO);
    }

    #[test]
    fn concentric_disk_is_uniform_in_area() {
        // Bin by (r^2, angle): equal-area cells, so the expected counts are flat.
        let (nr, na, n) = (8, 16, 200_000);
        let mut obs = vec![0.0f64; nr * na];
        let mut rng = Rng::new(2, 0);
        for _ in 0..n {
            let d = sample_uniform_disk_concentric(rng.next_vec2());
            let r2 = (d.length_squared() as f64).min(0.999_999);
            let a = spherical_phi(Vec3::new(d.x, d.y, 0.0)) as f64 / std::f64::consts::TAU;
            let i = (r2 * nr as f64) as usize;
            let j = ((a * na as f64) as usize).min(na - 1);
            obs[i * na + j] += 1.0;
        }
        let exp = vec![n as f64 / (nr * na) as f64; nr * na];
        let out = chi2_test(&obs, &exp, 5.0);
        assert!(out.p_value > 0.01, "{out:?}");
    }

    #[test]
    fn chi2_cosine_hemisphere() {
        let out = DirectionalChi2::default().run(
            |u| Some(sample_cosine_hemisphere(u)),
            |w| cosine_hemisphere_pdf(w.z),
        );
        assert!(out.passed(), "{out:?}");
    }

    #[test]
    fn chi2_uniform_hemisphere_and_sphere() {
        let hemi = DirectionalChi2::default().run(
            |u| Some(sample_uniform_hemisphere(u)),
            |w| {
                if w.z >= 0.0 {
                    uniform_hemisphere_pdf()
                } else {
                    0.0
                }
            },
        );
        assert!(hemi.passed(), "{hemi:?}");
        let sphere = DirectionalChi2::default()
            .run(|u| Some(sample_uniform_sphere(u)), |_| uniform_sphere_pdf());
        assert!(sphere.passed(), "{sphere:?}");
    }

    #[test]
    fn chi2_rejects_a_wrong_pdf() {
        // Cosine samples judged against the uniform density must fail: this
        // is the harness's own sanity check.
        let out = DirectionalChi2::default().run(
            |u| Some(sample_cosine_hemisphere(u)),
            |w| {
                if w.z >= 0.0 {
                    uniform_hemisphere_pdf()
                } else {
                    0.0
                }
            },
        );
        assert!(!out.passed(), "{out:?}");
    }

    #[test]
    fn spherical_helpers_round_trip() {
        let mut rng = Rng::new(3, 0);
        for _ in 0..1000 {
            let w = sample_uniform_sphere(rng.next_vec2());
            let (t, p) = (spherical_theta(w), spherical_phi(w));
            assert!((0.0..=std::f32::consts::PI).contains(&t) && (0.0..TAU).contains(&p));
            let back = spherical_direction(t.sin(), t.cos(), p);
            assert!((back - w).length() < 1e-5);
        }
        assert_eq!(spherical_phi(Vec3::new(1.0, -1e-9, 0.0)), 0.0);
        assert_eq!(clamp_unit(1.0), ONE_MINUS_EPSILON);
    }
}
