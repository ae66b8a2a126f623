//! fresco: a frequency-based radiance-cache renderer for animated USD shots lit
//! by a distant environment (Dubouchet, Belcour, Nowrouzezahrai, EGSR 2017).
//!
//! Modules follow the data flow (DESIGN.md section 2): `scene` (USD shot in,
//! time-sampled scene graph with per-prim motion out) feeds `render`, which
//! syncs `trace` (Embree) with what changed, shades with `integrate` over
//! `material` and `light`, and hands images to `output`.

pub mod cache;
pub mod camera;
pub mod cli;
pub mod frequency;
pub mod integrate;
pub mod light;
pub mod material;
pub mod math;
pub mod metrics;
pub mod output;
pub mod reconstruct;
pub mod render;
pub mod sampling;
pub mod scene;
pub mod shading;
pub mod texture;
pub mod trace;
