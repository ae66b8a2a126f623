//! Small numeric toolbox shared by materials, lights and integrators: local
//! shading frames, square-to-domain warps, the low-discrepancy sampler, a
//! branch-free atan2 for the environment's lat-long mapping and
//! (in tests only) a chi-square harness for directional samplers. It owns no
//! scene data and knows nothing about materials or lights.

#[cfg(test)]
pub mod chi2;
pub mod frame;
pub mod lanes;
pub mod sampler;
pub mod trig;
pub mod warp;

/// The largest f32 strictly below 1, used to keep remapped uniforms in [0, 1).
pub const ONE_MINUS_EPSILON: f32 = 1.0 - f32::EPSILON / 2.0;

/// Asks for the cache line of `value` ahead of its read: a hint, which
/// reads nothing and never faults (a no-op off x86-64).
#[inline]
pub fn prefetch<T>(value: &T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE is part of x86-64; the address is a live reference's.
    unsafe {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        _mm_prefetch::<_MM_HINT_T0>((value as *const T).cast());
    }
}

/// Rec. 709 luminance of a linear RGB colour.
pub fn luminance(c: glam::Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}
