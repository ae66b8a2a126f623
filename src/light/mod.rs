//! Light sources: the distant environment ("dome") light, its loading from
//! lat-long EXR files, and the piecewise-constant tables used to importance
//! sample it. Owns radiance lookup in world directions, light sampling with
//! solid-angle pdfs, and the errors of building a light. Does not own
//! visibility, MIS weighting or BSDFs (the integrator combines those).

pub mod bandwidth;
pub mod distribution;
pub mod envmap;

pub use envmap::{EnvMap, EnvSample};

use std::path::PathBuf;

/// Why an environment light could not be built. Every variant names the
/// source file (`<pixels>` for in-memory images).
#[derive(Debug, thiserror::Error)]
pub enum LightError {
    /// The file does not exist.
    #[error("environment map {}: file not found", .path.display())]
    NotFound {
        /// The file.
        path: PathBuf,
    },
    /// The file exists but is not a readable EXR.
    #[error("environment map {}: cannot read EXR: {source}", .path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The decoder's error.
        source: exr::error::Error,
    },
    /// No layer has all of the R, G and B channels.
    #[error("environment map {}: no layer with R, G and B channels (found: {found})", .path.display())]
    MissingChannels {
        /// The file.
        path: PathBuf,
        /// Channel names of the first layer, comma separated.
        found: String,
    },
    /// The layout is valid EXR but not supported here (subsampled channels,
    /// pixel count not matching the size).
    #[error("environment map {}: unsupported: {reason}", .path.display())]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// What is unsupported.
        reason: String,
    },
    /// Not a lat-long image: the width must be twice the height.
    #[error("environment map {}: {width}x{height} is not lat-long (width must be 2 x height)", .path.display())]
    NotLatLong {
        /// The file.
        path: PathBuf,
        /// Image width in texels.
        width: usize,
        /// Image height in texels.
        height: usize,
    },
    /// A texel is NaN, infinite or negative (the first one in scanline order).
    #[error("environment map {}: texel ({x}, {y}) channel {channel} is {value}; radiance must be finite and >= 0", .path.display())]
    BadTexel {
        /// The file.
        path: PathBuf,
        /// Column (0 = left).
        x: usize,
        /// Row (0 = top, the +Y pole).
        y: usize,
        /// 'R', 'G' or 'B'.
        channel: char,
        /// The offending value.
        value: f32,
    },
    /// color x intensity x 2^exposure is not finite and non-negative.
    #[error("environment map {}: invalid scale (color {color:?}, intensity {intensity}, exposure {exposure})", .path.display())]
    BadScale {
        /// The file.
        path: PathBuf,
        /// The light's color.
        color: [f32; 3],
        /// The light's intensity.
        intensity: f32,
        /// The light's exposure (stops).
        exposure: f32,
    },
}
