//! The scene as the integrators see it at the current frame: the world (the
//! tracer, the BSDF and texture of every material, the environment and the
//! prims' transforms), the surfaces its rays hit, and the G-buffer of the
//! sparse modes, whose pixels know the surface they show.
//!
//! Owns: turning a frame of the scene into something rays can be traced
//! against (`World::set_frame` touches only what changed, like a Hydra render
//! delegate's `Sync`), the shading point of a hit, the camera rays of the
//! G-buffer, the one parallel loop over pixels ([`tiles::map_pixels`]), the
//! ray counters every stage reports, and the sampler dimensions every stage
//! draws from ([`dimension`]). Does not own what a surface reflects
//! (`integrate`), where points are placed (`sampling`), nor the frame loop
//! (`render`), all of which sit above it.

pub mod dimension;
pub mod gbuffer;
pub mod surface;
pub mod tiles;
pub mod world;

pub use gbuffer::{GBuffer, GPixel, ShadingPoint};
pub use surface::{shading_frame, Surface};
pub use world::{bsdf_of, World, WorldError};

/// Maximum mirror bounces before a path is cut (black): the G-buffer's
/// camera paths and the integrators' mirror recursion stop at the same depth.
pub const MAX_MIRROR_DEPTH: u32 = 8;

/// Rays traced, by kind.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct RayCounts {
    pub camera: u64,
    pub shadow: u64,
    pub mirror: u64,
}

impl RayCounts {
    pub fn total(&self) -> u64 {
        self.camera + self.shadow + self.mirror
    }

    pub fn add(&mut self, o: &RayCounts) {
        self.camera += o.camera;
        self.shadow += o.shadow;
        self.mirror += o.mirror;
    }
}
