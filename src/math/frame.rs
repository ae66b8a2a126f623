//! Orthonormal shading frames and the local-frame trigonometry used by BRDFs.
//!
//! Owns the convention that a local frame has the normal along +z, so
//! `cos_theta(w) == w.z`. It does not decide which normal (geometric or
//! shading) a caller builds the frame from.

use glam::Vec3;

/// A right-handed orthonormal frame: `t x b = n`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// First tangent.
    pub t: Vec3,
    /// Second tangent (bitangent).
    pub b: Vec3,
    /// Normal, the local +z axis.
    pub n: Vec3,
}

impl Frame {
    /// Builds a frame around the unit normal `n` with the branchless method of
    /// Duff et al. 2017 ("Building an Orthonormal Basis, Revisited"), which is
    /// continuous everywhere except across `n.z = 0` sign changes and has no
    /// precision loss near `n = -z` (unlike Frisvad's).
    pub fn from_normal(n: Vec3) -> Self {
        let sign = 1.0f32.copysign(n.z);
        let a = -1.0 / (sign + n.z);
        let b = n.x * n.y * a;
        let t = Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x);
        let bt = Vec3::new(b, sign + n.y * n.y * a, -n.y);
        Self { t, b: bt, n }
    }

    /// Expresses the world vector `v` in this frame.
    pub fn to_local(&self, v: Vec3) -> Vec3 {
        Vec3::new(v.dot(self.t), v.dot(self.b), v.dot(self.n))
    }

    /// Expresses the local vector `v` in world space.
    pub fn to_world(&self, v: Vec3) -> Vec3 {
        self.t * v.x + self.b * v.y + self.n * v.z
    }
}

/// Cosine of the polar angle of a local direction.
#[inline]
pub fn cos_theta(w: Vec3) -> f32 {
    w.z
}

/// Squared cosine of the polar angle.
#[inline]
pub fn cos2_theta(w: Vec3) -> f32 {
    w.z * w.z
}

/// Squared sine of the polar angle of a unit vector, as `x^2 + y^2`: unlike
/// `1 - z^2` it keeps full precision near the pole, where peaked lobes live.
#[inline]
pub fn sin2_theta(w: Vec3) -> f32 {
    (w.x * w.x + w.y * w.y).min(1.0)
}

/// Sine of the polar angle.
#[inline]
pub fn sin_theta(w: Vec3) -> f32 {
    sin2_theta(w).sqrt()
}

/// Squared tangent of the polar angle; `f32::INFINITY` on the horizon.
#[inline]
pub fn tan2_theta(w: Vec3) -> f32 {
    let c2 = cos2_theta(w);
    if c2 > 0.0 {
        sin2_theta(w) / c2
    } else {
        f32::INFINITY
    }
}

/// Mirror reflection of `w` about the unit normal `n` (both pointing away).
#[inline]
pub fn reflect(w: Vec3, n: Vec3) -> Vec3 {
    2.0 * w.dot(n) * n - w
}

/// Mirror reflection of a local direction about the local normal +z.
#[inline]
pub fn reflect_local(w: Vec3) -> Vec3 {
    Vec3::new(-w.x, -w.y, w.z)
}

/// True when both local directions are strictly above the surface.
#[inline]
pub fn same_upper_hemisphere(wo: Vec3, wi: Vec3) -> bool {
    wo.z > 0.0 && wi.z > 0.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::warp::sample_uniform_sphere;
    use glam::Vec2;

    fn test_normals() -> Vec<Vec3> {
        let mut ns = vec![
            Vec3::X,
            Vec3::Y,
            Vec3::Z,
            -Vec3::X,
            -Vec3::Y,
            -Vec3::Z,
            Vec3::new(1e-8, -1e-8, -1.0).normalize(),
            Vec3::new(0.0, 1e-7, 1.0).normalize(),
        ];
        for i in 0..500 {
            let u = Vec2::new((i as f32 + 0.5) / 500.0, (i as f32 * 0.618_034).fract());
            ns.push(sample_uniform_sphere(u));
        }
        ns
    }

    #[test]
    fn frame_is_orthonormal_and_right_handed() {
        for n in test_normals() {
            let f = Frame::from_normal(n);
            assert!((f.t.length() - 1.0).abs() < 1e-5, "{n}");
            assert!((f.b.length() - 1.0).abs() < 1e-5, "{n}");
            assert!(f.t.dot(f.b).abs() < 1e-5, "{n}");
            assert!(f.t.dot(f.n).abs() < 1e-5, "{n}");
            assert!(f.b.dot(f.n).abs() < 1e-5, "{n}");
            assert!((f.t.cross(f.b) - f.n).length() < 1e-5, "{n}");
        }
    }

    #[test]
    fn local_world_round_trip() {
        for n in test_normals() {
            let f = Frame::from_normal(n);
            assert!((f.to_local(n) - Vec3::Z).length() < 1e-5);
            let v = Vec3::new(0.3, -0.5, 0.8);
            assert!((f.to_local(f.to_world(v)) - v).length() < 1e-5);
            assert!((f.to_world(f.to_local(v)) - v).length() < 1e-5);
        }
    }

    #[test]
    fn reflection_and_trig() {
        let w = Vec3::new(0.6, 0.0, 0.8);
        assert_eq!(reflect_local(w), Vec3::new(-0.6, 0.0, 0.8));
        assert!((reflect(w, Vec3::Z) - reflect_local(w)).length() < 1e-6);
        assert!((sin_theta(w) - 0.6).abs() < 1e-6);
        assert!((tan2_theta(w) - 0.5625).abs() < 1e-5);
        assert_eq!(tan2_theta(Vec3::X), f32::INFINITY);
        assert!(same_upper_hemisphere(w, w) && !same_upper_hemisphere(w, Vec3::X));
    }
}
