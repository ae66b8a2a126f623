//! fresco: a frequency-based radiance-cache renderer for animated USD shots lit
//! by a distant environment (Dubouchet, Belcour, Nowrouzezahrai, EGSR 2017).
//!
//! Modules follow the data flow of `docs/ARCHITECTURE.md`, top layer first:
//! `cli`; `render` (the frame loop); `cache` and `reconstruct`; `integrate`
//! (radiance at a shading point); `shading` (the world as the integrators see
//! it, the G-buffer) and `sampling`; `camera`, `light`, `material`,
//! `texture`; and the leaves `frequency`, `math`, `metrics`, `output`,
//! `scene`, `trace`. Every import points down (`tests/layout.rs`).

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
