//! A point on a surface where a ray landed, and the frame it is shaded in.

use glam::{Vec2, Vec3};

use crate::math::frame::Frame;
use crate::trace::Ray;

/// A shading point on a surface, in world space.
#[derive(Clone, Copy, Debug)]
pub struct Surface {
    pub p: Vec3,
    /// Geometric normal, flipped to face the incoming ray's origin.
    pub ng: Vec3,
    /// Shading normal (interpolated), on the same side as `ng`.
    pub ns: Vec3,
    pub uv: Option<Vec2>,
    pub prim: u32,
    pub triangle: u32,
    /// Index into [`World::bsdfs`](super::World::bsdfs) (the last entry is
    /// the fallback material).
    pub material: usize,
    /// Distance along the ray.
    pub t: f32,
    /// Offset scale for rays leaving the surface (relative float error).
    pub eps: f32,
}

impl Surface {
    /// A ray leaving the surface towards `dir`, offset off the surface on the
    /// side `dir` points to.
    pub fn spawn(&self, dir: Vec3, tfar: f32) -> Ray {
        let side = if dir.dot(self.ng) >= 0.0 {
            self.ng
        } else {
            -self.ng
        };
        Ray::segment(self.p + side * self.eps, dir, 0.0, tfar)
    }
}

/// The shading frame of a surface seen from `wo`: the shading normal where
/// `wo` is above it, else the geometric normal (shading normals can tilt
/// past the viewer at silhouettes).
pub fn shading_frame(s: &Surface, wo: Vec3) -> Frame {
    if s.ns.dot(wo) > 0.0 {
        Frame::from_normal(s.ns)
    } else {
        Frame::from_normal(s.ng)
    }
}
