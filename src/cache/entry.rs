//! One cache slot: a radiance point in its object's space, packed into 96
//! bytes (the paper's entry is about 136), and the octahedral encoding of the
//! unit vectors that only feed the reconstruction (normal, mean occluder
//! direction).
//!
//! | bytes | field | type | why this precision |
//! |---|---|---|---|
//! | 8 | birth time | f64 seconds | lifespans of 1e-4 s at shot times of 1e4 s |
//! | 12 | position | f32x3, object space | the spatial test compares it with G-buffer hits |
//! | 12 | view direction at insertion | f32x3, object space | the angular test needs it exact |
//! | 12 | radiance | f32x3 | HDR highlights exceed f16's 65504 |
//! | 12 | B_x, B_theta, B_t | f32 | cycles/unit, cycles/rad, cycles/s |
//! | 4 | occlusion ratio | f32 | tested against 0.125 |
//! | 12 | blocked, sigma_v, t_min | f32 | visibility statistics (upsampling, reconstruction) |
//! | 4 | density | f32 | the screen density the point stands for (splat) |
//! | 4 | mirror | u32 | the group's mirror id (u32::MAX: seen directly) |
//! | 4 | pixel | u32 | where it was shaded (the screen anchor of mirror entries) |
//! | 4 | normal | 2 x u16 octahedral | reconstruction feature only (error < 1e-4 rad) |
//! | 4 | mean occluder direction | 2 x u16 octahedral | reconstruction feature only |
//! | 2 | samples | u16 (saturating) | N_Omega, weights merges |
//! | 1 | flags | u8 | live, moving, view-independent, mirror path, has mu_v |
//! | 1 | padding | | |

use glam::{Vec2, Vec3};

/// The slot holds an entry (else it is on the free list).
pub(super) const LIVE: u8 = 1;
/// The object (or the mirror it is seen through) was moving at insertion.
pub(super) const MOVING: u8 = 2;
/// Lambert-like: the radiance does not depend on the view (no angular test).
pub(super) const VIEW_INDEPENDENT: u8 = 4;
/// Seen through a mirror (the group's high 32 bits are a prim id).
pub(super) const MIRROR: u8 = 8;
/// `mu_v` holds a direction (a zero mean occluder direction has no encoding).
pub(super) const HAS_MU_V: u8 = 16;
/// A refinement point (`render::refine`): its pixel shows it alone.
pub(super) const REFINED: u8 = 32;

/// One cache slot (see the module table for the layout).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct Entry {
    pub birth: f64,
    pub p: [f32; 3],
    pub wo: [f32; 3],
    pub radiance: [f32; 3],
    pub b_x: f32,
    pub b_theta: f32,
    pub b_t: f32,
    pub occlusion_ratio: f32,
    pub blocked: f32,
    pub sigma_v: f32,
    pub t_min: f32,
    pub density: f32,
    pub mirror: u32,
    pub pixel: u32,
    pub n: [u16; 2],
    pub mu_v: [u16; 2],
    pub samples: u16,
    pub flags: u8,
}

/// Size of one cache entry in bytes (96; the paper's is about 136).
pub const ENTRY_BYTES: usize = std::mem::size_of::<Entry>();
const _: () = assert!(ENTRY_BYTES == 96);

impl Entry {
    pub fn is(&self, flag: u8) -> bool {
        self.flags & flag != 0
    }

    pub fn normal(&self) -> Vec3 {
        oct_decode(self.n)
    }

    /// Mean occluder direction (zero when nothing occluded the point).
    pub fn mu_v(&self) -> Vec3 {
        if self.is(HAS_MU_V) {
            oct_decode(self.mu_v)
        } else {
            Vec3::ZERO
        }
    }

    /// Stores `mu` (object space); a zero or non-finite vector clears it.
    pub fn set_mu_v(&mut self, mu: Vec3) {
        let mu = mu.normalize_or_zero();
        if mu == Vec3::ZERO {
            self.mu_v = [0; 2];
            self.flags &= !HAS_MU_V;
        } else {
            self.mu_v = oct_encode(mu);
            self.flags |= HAS_MU_V;
        }
    }
}

fn sign_not_zero(x: f32) -> f32 {
    if x >= 0.0 {
        1.0
    } else {
        -1.0
    }
}

/// Octahedral encoding of a unit vector on 2 x 16 bits (a non-unit input is
/// normalised; zero or non-finite encodes +Z).
pub(super) fn oct_encode(v: Vec3) -> [u16; 2] {
    let v = v.normalize_or(Vec3::Z);
    let l1 = v.x.abs() + v.y.abs() + v.z.abs();
    let mut p = Vec2::new(v.x, v.y) / l1;
    if v.z < 0.0 {
        p = Vec2::new(
            (1.0 - p.y.abs()) * sign_not_zero(p.x),
            (1.0 - p.x.abs()) * sign_not_zero(p.y),
        );
    }
    let q = |x: f32| ((x.clamp(-1.0, 1.0) * 0.5 + 0.5) * 65535.0).round() as u16;
    [q(p.x), q(p.y)]
}

/// The unit vector of an octahedral code.
pub(super) fn oct_decode(c: [u16; 2]) -> Vec3 {
    let f = |x: u16| x as f32 / 65535.0 * 2.0 - 1.0;
    let (x, y) = (f(c[0]), f(c[1]));
    let z = 1.0 - x.abs() - y.abs();
    let (x, y) = if z < 0.0 {
        (
            (1.0 - y.abs()) * sign_not_zero(x),
            (1.0 - x.abs()) * sign_not_zero(y),
        )
    } else {
        (x, y)
    };
    Vec3::new(x, y, z).normalize()
}
