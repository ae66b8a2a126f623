//! World transforms and rigid motion.
//!
//! A sampled world matrix is decomposed once into translation, rotation and
//! scale, so that evaluation between samples interpolates translation and
//! scale linearly and rotation by slerp (what the scene contract asks). Motion
//! is derived from neighbouring samples as a screw (the SE(3) logarithm of the
//! relative transform), which is exact for a constant-rate rotation about any
//! fixed axis and for constant-velocity translation: the velocity of a point
//! `p` is `linear + angular x (p - origin)`.
//!
//! Everything is f64: scenes at scale 1e5 keep their precision here; the
//! renderer converts to f32 at the tracing boundary.

use glam::{DMat3, DMat4, DQuat, DVec3};

use super::samples::{Bracket, Interpolate, TimeSamples};

/// A world transform with its decomposition.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Xform {
    pub matrix: DMat4,
    pub translation: DVec3,
    pub rotation: DQuat,
    pub scale: DVec3,
    /// False when the matrix has shear (or is singular): then interpolation
    /// blends matrices entry-wise instead of by components.
    pub decomposable: bool,
}

impl Xform {
    pub const IDENTITY: Xform = Xform {
        matrix: DMat4::IDENTITY,
        translation: DVec3::ZERO,
        rotation: DQuat::IDENTITY,
        scale: DVec3::ONE,
        decomposable: true,
    };

    /// Decomposes a world matrix (column-vector convention).
    pub fn from_matrix(matrix: DMat4) -> Xform {
        let (scale, rotation, translation) = matrix.to_scale_rotation_translation();
        let rebuilt = DMat4::from_scale_rotation_translation(scale, rotation, translation);
        let size = matrix
            .abs()
            .to_cols_array()
            .iter()
            .fold(1.0_f64, |m, x| m.max(*x));
        let error = (rebuilt - matrix)
            .abs()
            .to_cols_array()
            .iter()
            .fold(0.0_f64, |m, x| m.max(*x));
        let decomposable = scale.is_finite()
            && rotation.is_finite()
            && scale.min_element().abs() > 0.0
            && error <= 1e-6 * size;
        Xform {
            matrix,
            translation,
            rotation: rotation.normalize(),
            scale,
            decomposable,
        }
    }

    /// The matrix from USD's 16 numbers (row-major, row vectors): read
    /// column-major they are exactly the column-vector matrix.
    pub fn from_usd(m: &[f64; 16]) -> Xform {
        Xform::from_matrix(DMat4::from_cols_array(m))
    }

    /// The rotation part as a matrix (no scale).
    pub fn rotation_matrix(&self) -> DMat3 {
        DMat3::from_quat(self.rotation)
    }
}

impl Interpolate for Xform {
    fn interpolate(a: &Xform, b: &Xform, alpha: f64) -> Xform {
        if !(a.decomposable && b.decomposable) {
            return Xform::from_matrix(a.matrix * (1.0 - alpha) + b.matrix * alpha);
        }
        let translation = a.translation.lerp(b.translation, alpha);
        let scale = a.scale.lerp(b.scale, alpha);
        let rotation = a.rotation.slerp(b.rotation, alpha).normalize();
        Xform {
            matrix: DMat4::from_scale_rotation_translation(scale, rotation, translation),
            translation,
            rotation,
            scale,
            decomposable: true,
        }
    }
}

/// The rigid motion of a prim at one instant, in world units per second and
/// radians per second.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RigidMotion {
    /// World position of the prim's origin.
    pub origin: DVec3,
    /// Velocity of the origin.
    pub linear: DVec3,
    /// Angular velocity (axis times rate, right-handed).
    pub angular: DVec3,
}

impl RigidMotion {
    /// Velocity of a world point moving with the prim: `v + omega x (p - origin)`.
    pub fn velocity_at(&self, p: DVec3) -> DVec3 {
        self.linear + self.angular.cross(p - self.origin)
    }

    pub fn is_static(&self) -> bool {
        self.linear == DVec3::ZERO && self.angular == DVec3::ZERO
    }
}

/// A constant twist: the velocity field `x -> v0 + omega x x` over world space.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Twist {
    omega: DVec3,
    v0: DVec3,
}

/// The twist that carries the rigid part of `a` to that of `b` in `dt` seconds
/// (the SE(3) logarithm of `b a^-1`, divided by `dt`).
fn twist_between(a: &Xform, b: &Xform, dt: f64) -> Twist {
    let mut q = (b.rotation * a.rotation.inverse()).normalize();
    if q.w < 0.0 {
        q = -q; // the short way round
    }
    let sin_half = q.xyz().length();
    let theta = 2.0 * sin_half.atan2(q.w);
    let axis_angle = if sin_half > 0.0 {
        q.xyz() * (theta / sin_half)
    } else {
        DVec3::ZERO
    };
    let rel = DMat3::from_quat(q);
    let d = b.translation - rel * a.translation;
    let v = se3_left_jacobian(axis_angle);
    let v0 = v.inverse() * d;
    Twist {
        omega: axis_angle / dt,
        v0: v0 / dt,
    }
}

/// V(w) = I + (1 - cos t)/t^2 [w]x + (t - sin t)/t^3 [w]x^2, with t = |w|: the
/// matrix that maps a twist's linear part to the translation it produces.
fn se3_left_jacobian(w: DVec3) -> DMat3 {
    let t2 = w.length_squared();
    let (a, b) = if t2 < 1e-8 {
        (0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0)
    } else {
        let t = t2.sqrt();
        ((1.0 - t.cos()) / t2, (t - t.sin()) / (t2 * t))
    };
    let k = skew(w);
    DMat3::IDENTITY + k * a + (k * k) * b
}

fn skew(w: DVec3) -> DMat3 {
    DMat3::from_cols(
        DVec3::new(0.0, w.z, -w.y),
        DVec3::new(-w.z, 0.0, w.x),
        DVec3::new(w.y, -w.x, 0.0),
    )
}

/// Relative size, against a matrix's largest entry, of the entry-wise
/// difference below which two samples are one pose. f64 resolves an entry to
/// half an ulp, and the exporter's matrices are a few products of USD's op
/// matrices, so a pose repeated through another path differs by a few ulps:
/// no motion can be read below that.
const POSE_ROUNDOFF: f64 = 4.0 * f64::EPSILON;

/// True when two samples are the same placement up to the round-off of the
/// numbers that hold them (a held key, a parent that stopped).
fn same_pose(a: &Xform, b: &Xform) -> bool {
    let (a, b) = (a.matrix.to_cols_array(), b.matrix.to_cols_array());
    let size = a.iter().chain(&b).fold(0.0_f64, |m, x| m.max(x.abs()));
    let difference = a
        .iter()
        .zip(&b)
        .fold(0.0_f64, |m, (x, y)| m.max((y - x).abs()));
    difference <= POSE_ROUNDOFF * size
}

/// The rigid motion of time-sampled transforms at time `t` (time codes), with
/// `seconds_per_code` converting time codes to seconds.
///
/// Between two samples the motion is the screw joining them; exactly at an
/// interior sample it is the mean of the two adjacent screws (a side where the
/// prim holds still is left out); held (static) before the first and after the
/// last sample.
pub fn motion_at(samples: &TimeSamples<Xform>, t: f64, seconds_per_code: f64) -> RigidMotion {
    let at = samples.eval(t);
    let mut motion = RigidMotion {
        origin: at.translation,
        ..Default::default()
    };
    if samples.is_constant() {
        return motion;
    }
    let times = samples.times();
    let values = samples.values();
    let screw = |i: usize| {
        twist_between(
            &values[i],
            &values[i + 1],
            (times[i + 1] - times[i]) * seconds_per_code,
        )
    };
    let n = times.len();
    let twist = match samples.bracket(t) {
        Bracket::Between(i, _) => screw(i),
        Bracket::At(i) => {
            let outside = t < times[0] || t > times[n - 1];
            // a side on which the prim holds still is ignored, so motion that
            // starts or stops at a key is reported at full speed; stillness is
            // read from the samples, not from their screw, whose logarithm turns
            // round-off into a tiny twist that would halve the other side
            let moves = |j: usize| !same_pose(&values[j], &values[j + 1]);
            let left = (i > 0 && !outside && moves(i - 1)).then(|| screw(i - 1));
            let right = (i + 1 < n && !outside && moves(i)).then(|| screw(i));
            match (left, right) {
                (Some(l), Some(r)) => Twist {
                    omega: (l.omega + r.omega) * 0.5,
                    v0: (l.v0 + r.v0) * 0.5,
                },
                (Some(s), None) | (None, Some(s)) => s,
                (None, None) => Twist::default(),
            }
        }
    };
    motion.angular = twist.omega;
    motion.linear = twist.v0 + twist.omega.cross(at.translation);
    motion
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rot_y(deg: f64, t: DVec3) -> Xform {
        Xform::from_matrix(DMat4::from_rotation_translation(
            DQuat::from_rotation_y(deg.to_radians()),
            t,
        ))
    }

    fn samples(xs: Vec<(f64, Xform)>) -> TimeSamples<Xform> {
        let (t, v): (Vec<_>, Vec<_>) = xs.into_iter().unzip();
        TimeSamples::new(t, v).unwrap()
    }

    #[test]
    fn usd_matrix_order_is_column_major_read() {
        // USD: translation in the last row (elements 12..14)
        let mut m = [0.0; 16];
        m[0] = 1.0;
        m[5] = 1.0;
        m[10] = 1.0;
        m[15] = 1.0;
        m[12] = 3.0;
        m[13] = 4.0;
        m[14] = 5.0;
        let x = Xform::from_usd(&m);
        assert_eq!(
            x.matrix.transform_point3(DVec3::ZERO),
            DVec3::new(3.0, 4.0, 5.0)
        );
    }

    #[test]
    fn rotation_about_offset_axis_is_exact() {
        // a point orbiting the world Y axis at radius 2: 10 degrees per code, 24 codes/s
        let s = samples(
            (0..5)
                .map(|i| (i as f64, rot_y(10.0 * i as f64, DVec3::ZERO)))
                .collect(),
        );
        let child = samples(
            (0..5)
                .map(|i| {
                    let parent = rot_y(10.0 * i as f64, DVec3::ZERO).matrix;
                    (
                        i as f64,
                        Xform::from_matrix(
                            parent * DMat4::from_translation(DVec3::new(2.0, 0.0, 0.0)),
                        ),
                    )
                })
                .collect(),
        );
        let rate = 10.0_f64.to_radians() * 24.0;
        for t in [1.0, 1.5, 2.0, 3.25] {
            let m = motion_at(&s, t, 1.0 / 24.0);
            assert!((m.angular - DVec3::new(0.0, rate, 0.0)).length() < 1e-12);
            assert!(m.linear.length() < 1e-12);
            let c = motion_at(&child, t, 1.0 / 24.0);
            let expected = DVec3::new(0.0, rate, 0.0).cross(c.origin);
            assert!(
                (c.linear - expected).length() < 1e-9,
                "{:?} vs {:?}",
                c.linear,
                expected
            );
            assert!((c.angular - DVec3::new(0.0, rate, 0.0)).length() < 1e-12);
        }
    }

    #[test]
    fn translation_is_exact_and_held_outside() {
        let s = samples(
            (0..3)
                .map(|i| (i as f64, rot_y(0.0, DVec3::new(0.5 * i as f64, 0.0, 0.0))))
                .collect(),
        );
        let m = motion_at(&s, 1.0, 1.0 / 48.0);
        assert!((m.linear - DVec3::new(24.0, 0.0, 0.0)).length() < 1e-12);
        assert!(m.angular.length() < 1e-15);
        assert!(motion_at(&s, 5.0, 1.0 / 48.0).is_static());
        // at the last sample, the one-sided screw
        assert!((motion_at(&s, 2.0, 1.0 / 48.0).linear.x - 24.0).abs() < 1e-12);
    }

    #[test]
    fn interpolation_slerps_rotation_and_lerps_translation() {
        let a = rot_y(0.0, DVec3::ZERO);
        let b = rot_y(90.0, DVec3::new(2.0, 0.0, 0.0));
        let mid = Xform::interpolate(&a, &b, 0.5);
        assert!((mid.translation - DVec3::new(1.0, 0.0, 0.0)).length() < 1e-12);
        let angle = mid.rotation.angle_between(DQuat::IDENTITY);
        assert!((angle - 45.0_f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn sheared_matrices_blend_entrywise() {
        let shear = DMat4::from_cols_array(&[
            1.0, 0.0, 0.0, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
        ]);
        let x = Xform::from_matrix(shear);
        assert!(!x.decomposable);
        let mid = Xform::interpolate(&x, &Xform::IDENTITY, 0.5);
        assert!((mid.matrix.col(1).x - 0.25).abs() < 1e-12);
    }
}
