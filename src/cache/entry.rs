//! One cache slot: a radiance point in its object's space, packed into 64
//! bytes (the paper's entry is about 136), and the encodings of its fields.
//!
//! | bytes | field | type | why this precision |
//! |---|---|---|---|
//! | 4 | birth time | f32 seconds after the cache's epoch (its first insertion) | an ulp is 1e-6 s at 10 s into a shot, 1e-3 s at 3 hours: far below a frame |
//! | 12 | position | f32x3, object space | the spatial test compares it with G-buffer hits at f32 ulps |
//! | 4 | mirror | u32 | the group's mirror id (u32::MAX: seen directly) |
//! | 4 | pixel | u32 | where it was shaded (the screen anchor of mirror entries) |
//! | 4 | view direction at insertion | 2 x u16 octahedral | error below [`OCT_ANGLE_ERROR`], which the angular test adds to r_theta |
//! | 4 | normal | 2 x u16 octahedral | reconstruction feature only |
//! | 2 | mean occluder direction | 2 x u8 octahedral | reconstruction feature only: error below [`OCT8_ANGLE_ERROR`] (a degree), a seventeenth of the filter's 0.3 scale for it; the `cached` sequences' errors do not move with it (docs/performance.md) |
//! | 2 | visibility probe | 16 bits | one bit per probe direction (8 to 16 of them, `integrate::point::PROBE_LIGHT_DIRECTIONS` and up to `MAX_PROBE_BSDF_DIRECTIONS`) |
//! | 7 | radiance | 3 x f16 and a shared power-of-two exponent (i8) | 2^-11 relative (0.05%, far below a point's Monte Carlo noise) on every channel within 1e-4 of the largest, over f32's range |
//! | 6 | B_x, B_theta, B_t | 3 x bf16 | 2^-8 relative on a radius (0.4%); f32's range, so a scene scaled by 1e-3 or 1e3 keeps its bandwidths |
//! | 6 | sigma_v, t_min, density | 3 x bf16 | statistics that weight the upsampling and the splat (0.4%) |
//! | 2 | occlusion ratio, lamps seen | u12 on [0, 1], 4 bits | 1.2e-4, against the test's 0.125; one bit per probed lamp |
//! | 2 | blocked | u16 on [0, 1] | 1.5e-5 |
//! | 2 | samples | u16 (saturating) | N_Omega, weights merges |
//! | 1 | flags | u8 | live, moving, view-independent, mirror path, has mu_v, refined, has key light, partial |
//! | 2 | key light, in the dome's light space | 2 x u8 octahedral | error below [`OCT8_ANGLE_ERROR`] (a degree): the probe ray aims at a lamp, and a shadow's edge moves by less than that between frames |
//!
//! `tests::entry_fields_round_trip_within_their_stated_precision` measures
//! every field's error against this table.

use glam::{Vec2, Vec3};
use half::{bf16, f16};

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
/// `key_light` holds a direction.
pub(super) const HAS_KEY_LIGHT: u8 = 64;
/// Shaded on a pixel it shared with other surfaces (`RadiancePoint::partial`).
pub(super) const PARTIAL: u8 = 128;

/// Largest angle (radians) between a unit vector and its 2 x 16-bit
/// octahedral code (the measured worst over the sphere is 6.0e-5).
pub const OCT_ANGLE_ERROR: f64 = 7e-5;

/// Largest angle (radians) between a unit vector and its 2 x 8-bit
/// octahedral code (the measured worst over the sphere is 1.64e-2).
pub const OCT8_ANGLE_ERROR: f64 = 1.75e-2;

/// One cache slot (see the module table for the layout).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct Entry {
    /// Seconds after the cache's epoch.
    pub birth: f32,
    pub p: [f32; 3],
    pub mirror: u32,
    pub pixel: u32,
    pub wo: [u16; 2],
    pub n: [u16; 2],
    mu_v: [u8; 2],
    /// Bit k: probe direction k was unblocked (`integrate::point::visibility_probe`).
    pub visibility: u16,
    radiance: [u16; 3],
    /// B_x, B_theta, B_t.
    bandwidths: [u16; 3],
    /// sigma_v, t_min, density.
    statistics: [u16; 3],
    occlusion_ratio: u16,
    blocked: u16,
    pub samples: u16,
    pub flags: u8,
    /// The radiance channels are f16 x 2^radiance_exponent.
    radiance_exponent: i8,
    key_light: [u8; 2],
}

/// Size of one cache entry in bytes (64; the paper's is about 136).
pub const ENTRY_BYTES: usize = std::mem::size_of::<Entry>();
const _: () = assert!(ENTRY_BYTES == 64);

fn to_bf16(x: f32) -> u16 {
    bf16::from_f32(x).to_bits()
}

fn from_bf16(b: u16) -> f32 {
    bf16::from_bits(b).to_f32()
}

/// [0, 1] on 16 bits.
fn to_unorm(x: f32) -> u16 {
    (x.clamp(0.0, 1.0) * 65535.0).round() as u16
}

fn from_unorm(b: u16) -> f32 {
    b as f32 / 65535.0
}

impl Entry {
    pub fn is(&self, flag: u8) -> bool {
        self.flags & flag != 0
    }

    pub fn normal(&self) -> Vec3 {
        oct_decode(self.n)
    }

    pub fn view(&self) -> Vec3 {
        oct_decode(self.wo)
    }

    pub fn radiance(&self) -> Vec3 {
        let scale = 2f32.powi(self.radiance_exponent as i32);
        Vec3::from_array(self.radiance.map(|b| f16::from_bits(b).to_f32())) * scale
    }

    /// Stores a finite, non-negative radiance: the exponent brings the
    /// largest channel to [1, 2), where f16 has its full 11 bits.
    pub fn set_radiance(&mut self, l: Vec3) {
        let l = l.max(Vec3::ZERO);
        let largest = l.max_element();
        let exponent = if largest > 0.0 && largest.is_finite() {
            largest.log2().floor().clamp(-126.0, 127.0) as i8
        } else {
            0
        };
        let scale = 2f32.powi(-(exponent as i32));
        self.radiance_exponent = exponent;
        self.radiance = (l * scale)
            .to_array()
            .map(|c| f16::from_f32(c.min(f16::MAX.to_f32())).to_bits());
    }

    /// B_x, B_theta, B_t.
    pub fn bandwidths(&self) -> [f32; 3] {
        self.bandwidths.map(from_bf16)
    }

    pub fn set_bandwidths(&mut self, b: [f32; 3]) {
        self.bandwidths = b.map(to_bf16);
    }

    /// sigma_v, t_min, density.
    pub fn statistics(&self) -> [f32; 3] {
        self.statistics.map(from_bf16)
    }

    pub fn set_statistics(&mut self, s: [f32; 3]) {
        self.statistics = s.map(to_bf16);
    }

    /// The upper 12 bits of its field (the lower 4 are [`Self::lamps_seen`]).
    pub fn occlusion_ratio(&self) -> f32 {
        (self.occlusion_ratio >> 4) as f32 / 4095.0
    }

    pub fn set_occlusion_ratio(&mut self, r: f32) {
        let ratio = (r.clamp(0.0, 1.0) * 4095.0).round() as u16;
        self.occlusion_ratio = (ratio << 4) | (self.occlusion_ratio & 0xF);
    }

    /// Which of the frame's lamps the point saw (`RadiancePoint::lamps_seen`).
    pub fn lamps_seen(&self) -> u8 {
        (self.occlusion_ratio & 0xF) as u8
    }

    pub fn set_lamps_seen(&mut self, seen: u8) {
        self.occlusion_ratio = (self.occlusion_ratio & !0xF) | (seen & 0xF) as u16;
    }

    pub fn blocked(&self) -> f32 {
        from_unorm(self.blocked)
    }

    pub fn set_blocked(&mut self, b: f32) {
        self.blocked = to_unorm(b);
    }

    /// Mean occluder direction (zero when nothing occluded the point).
    pub fn mu_v(&self) -> Vec3 {
        if self.is(HAS_MU_V) {
            oct8_decode(self.mu_v)
        } else {
            Vec3::ZERO
        }
    }

    /// The key light (light space; None when the point has none).
    pub fn key_light(&self) -> Option<Vec3> {
        self.is(HAS_KEY_LIGHT).then(|| oct8_decode(self.key_light))
    }

    /// Stores a key light (light space); a zero or non-finite vector clears it.
    pub fn set_key_light(&mut self, d: Vec3) {
        let d = d.normalize_or_zero();
        if d == Vec3::ZERO {
            self.key_light = [0; 2];
            self.flags &= !HAS_KEY_LIGHT;
        } else {
            self.key_light = oct8_encode(d);
            self.flags |= HAS_KEY_LIGHT;
        }
    }

    /// Stores `mu` (object space); a zero or non-finite vector clears it.
    pub fn set_mu_v(&mut self, mu: Vec3) {
        let mu = mu.normalize_or_zero();
        if mu == Vec3::ZERO {
            self.mu_v = [0; 2];
            self.flags &= !HAS_MU_V;
        } else {
            self.mu_v = oct8_encode(mu);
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

/// A unit vector (normalised here; zero or non-finite gives +Z) on the
/// octahedron's square [-1, 1]^2.
fn oct_to_square(v: Vec3) -> [f32; 2] {
    let v = v.normalize_or(Vec3::Z);
    let l1 = v.x.abs() + v.y.abs() + v.z.abs();
    let mut p = Vec2::new(v.x, v.y) / l1;
    if v.z < 0.0 {
        p = Vec2::new(
            (1.0 - p.y.abs()) * sign_not_zero(p.x),
            (1.0 - p.x.abs()) * sign_not_zero(p.y),
        );
    }
    [p.x, p.y]
}

/// The unit vector of a point of the octahedron's square.
fn square_to_oct([x, y]: [f32; 2]) -> Vec3 {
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

/// [-1, 1] on the integers 0..=max.
fn quantize(x: f32, max: u32) -> u32 {
    ((x.clamp(-1.0, 1.0) * 0.5 + 0.5) * max as f32).round() as u32
}

fn dequantize(q: u32, max: u32) -> f32 {
    q as f32 / max as f32 * 2.0 - 1.0
}

/// Octahedral encoding of a unit vector on 2 x 8 bits (as [`oct_encode`]).
fn oct8_encode(v: Vec3) -> [u8; 2] {
    oct_to_square(v).map(|x| quantize(x, u8::MAX as u32) as u8)
}

/// The unit vector of an 8-bit octahedral code.
fn oct8_decode(c: [u8; 2]) -> Vec3 {
    square_to_oct(c.map(|b| dequantize(b as u32, u8::MAX as u32)))
}

/// Octahedral encoding of a unit vector on 2 x 16 bits (a non-unit input is
/// normalised; zero or non-finite encodes +Z).
pub(super) fn oct_encode(v: Vec3) -> [u16; 2] {
    oct_to_square(v).map(|x| quantize(x, u16::MAX as u32) as u16)
}

/// The unit vector of an octahedral code.
pub(super) fn oct_decode(c: [u16; 2]) -> Vec3 {
    square_to_oct(c.map(|b| dequantize(b as u32, u16::MAX as u32)))
}
