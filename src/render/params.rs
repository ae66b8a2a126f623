//! What a user sets for a render, grouped by the stage that reads it; each
//! group's defaults, documentation and range checks live beside that stage
//! (`sampling`, `integrate::point`, `reconstruct`, `cache`). Switches that
//! exist to measure a component against its absence are [`Ablations`], not
//! settings.

use serde::Serialize;

use crate::cache::CacheSettings;
use crate::integrate::point::PointSettings;
use crate::reconstruct::FilterSettings;
use crate::sampling::SamplingSettings;

/// How a frame is rendered.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Every pixel, `spp` samples, environment + BSDF sampling with MIS.
    Mis,
    /// Frequency-driven sparse pixels, adaptive spherical sampling,
    /// cross-bilateral reconstruction; no cache (Durand et al. 2005-style).
    Adaptive,
    /// `adaptive` plus the object-space radiance cache across frames (the paper's method).
    Cached,
}

/// Every setting of a render (the CLI's flags, the summary's `params`).
#[derive(Clone, Debug, Serialize)]
pub struct RenderParams {
    pub mode: Mode,
    /// Output image size, pixels.
    pub width: usize,
    pub height: usize,
    /// Pixel samples, the initial points, boundary pixels.
    pub sampling: SamplingSettings,
    /// Samples per radiance point and the motion model.
    pub points: PointSettings,
    /// The reconstruction filter.
    pub filter: FilterSettings,
    /// The cache's validity tests (`cached`).
    pub cache: CacheSettings,
}

impl Default for RenderParams {
    fn default() -> Self {
        RenderParams::new(Mode::Mis, 640, 360)
    }
}

impl RenderParams {
    /// `mode` at `width x height`, every other setting at its default.
    pub fn new(mode: Mode, width: usize, height: usize) -> RenderParams {
        RenderParams {
            mode,
            width,
            height,
            sampling: SamplingSettings::default(),
            points: PointSettings::default(),
            filter: FilterSettings::default(),
            cache: CacheSettings::default(),
        }
    }

    /// Checks the settings a user sets, naming the flag of the first one out
    /// of range (a render never starts from values that would trip a clamp
    /// or an assertion deep inside a stage).
    pub fn validate(&self) -> Result<(), String> {
        if self.width == 0 || self.height == 0 {
            return Err("resolution must be at least 1x1".into());
        }
        self.sampling.validate()?;
        self.filter.validate()?;
        self.points.validate()
    }
}

/// Components a test or a comparison turns off to measure what they buy;
/// every one is on in a user's render.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Ablations {
    /// Radiance points average their pixel's area (a jittered camera ray per
    /// MIS pair) rather than its centre's surface.
    pub area_sampling: bool,
    /// `cached`: an unchanged frame after a quiet one takes the previous
    /// frame's validation, density and reconstruction and traces only its
    /// environment pixels (the same image; off: the full path, for the test
    /// that says so).
    pub reuse_unchanged: bool,
}

impl Default for Ablations {
    fn default() -> Self {
        Ablations {
            area_sampling: true,
            reuse_unchanged: true,
        }
    }
}
