//! fresco: a frequency-based radiance-cache renderer for animated USD shots lit
//! by a distant environment (Dubouchet, Belcour, Nowrouzezahrai, EGSR 2017).
//!
//! Modules follow the data flow (DESIGN.md section 2): `scene` (USD shot in,
//! time-sampled scene graph with per-prim motion out) feeds the renderer.

pub mod camera;
pub mod cli;
pub mod metrics;
pub mod output;
pub mod scene;
pub mod texture;
