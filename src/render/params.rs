//! What a user sets for a render, grouped by the stage that reads it; each
//! group's defaults, documentation and range checks live beside that stage
//! (`sampling`, `integrate::point`, `reconstruct`, `cache`). Switches that
//! exist to measure a component against its absence are [`Ablations`], not
//! settings.

use serde::Serialize;

use crate::cache::CacheSettings;
use crate::integrate::point::{
    PointSettings, MAX_PROBE_BSDF_DIRECTIONS, MIN_PROBE_BSDF_DIRECTIONS,
};
use crate::reconstruct::FilterSettings;
use crate::sampling::SamplingSettings;

use super::refine::RefineSettings;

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

impl Mode {
    /// The mode's name on the command line and in the stats.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Mis => "mis",
            Mode::Adaptive => "adaptive",
            Mode::Cached => "cached",
        }
    }
}

/// Every setting of a render (the CLI's flags, the summary's `params`).
#[derive(Clone, Debug, Serialize)]
pub struct RenderParams {
    pub mode: Mode,
    /// The quality the budget settings below were derived from (the
    /// expert flags may have overridden some).
    pub quality: Quality,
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
    /// The sparse modes' a posteriori refinement.
    pub refine: RefineSettings,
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
            quality: Quality::default(),
            width,
            height,
            sampling: SamplingSettings::default(),
            points: PointSettings::default(),
            filter: FilterSettings::default(),
            cache: CacheSettings::default(),
            refine: RefineSettings::default(),
        }
    }

    /// These settings with every budget `q` moves ([`Quality`]): samples
    /// per pixel, pairs per point and the refinement.
    pub fn at_quality(mut self, q: Quality) -> RenderParams {
        self.quality = q;
        self.sampling.spp = q.spp();
        self.points = q.points();
        self.refine = q.refine();
        self.cache.probe_bsdf_directions = q.probe_bsdf_directions();
        self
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
        self.refine.validate()?;
        self.points.validate()
    }
}

/// The sparse modes' one quality control: `q` moves every budget setting
/// together along the time-error curve (docs/method.md measures it), so
/// that each doubling of `q` roughly doubles a frame's shading work:
/// 16 q samples per pixel (`mis`) or sub-pixel rays per environment,
/// texture and boundary pixel, N_max = 64 q and N_min = 8 q pairs per
/// point, refinement tolerance 0.02 / q (0.02 / q^1.5 above q = 1) and
/// budget min(1, 0.3 q) of the shadeable pixels, and from q = 1 on 4 q (at
/// most 12) directions of a glossy cache entry's visibility probe. 1 is the default; the expert
/// flags (`--spp`, `--nmax`, `--nmin`, `--refine-tolerance`,
/// `--refine-max`, `--probe-directions`) override single settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Quality(pub f32);

/// How fast the refinement's tolerance falls with `--quality` above 1
/// ([`Quality::refine`]).
pub const REFINE_TOLERANCE_EXPONENT: f32 = 1.5;

/// The range of `--quality`: below 1/8, N_min would round to one pair;
/// above 64, N_max exceeds 4096 pairs per point.
pub const QUALITY_RANGE: std::ops::RangeInclusive<f32> = 0.125..=64.0;

impl Default for Quality {
    fn default() -> Self {
        Quality(1.0)
    }
}

impl Quality {
    /// The value, or the flag's message when out of range.
    pub fn new(q: f32) -> Result<Quality, String> {
        if q.is_finite() && QUALITY_RANGE.contains(&q) {
            Ok(Quality(q))
        } else {
            Err(format!(
                "--quality {q} must be in [{}, {}]",
                QUALITY_RANGE.start(),
                QUALITY_RANGE.end()
            ))
        }
    }

    /// `mis`'s samples per pixel, and the sparse modes' sub-pixel rays per
    /// environment, texture and boundary pixel: 16 q.
    pub fn spp(self) -> u32 {
        (SamplingSettings::default().spp as f32 * self.0)
            .round()
            .max(1.0) as u32
    }

    pub fn points(self) -> PointSettings {
        let d = PointSettings::default();
        PointSettings {
            n_max: (d.n_max as f32 * self.0).round().max(1.0) as u32,
            n_min: (d.n_min as f32 * self.0).round().max(1.0) as u32,
            ..d
        }
    }

    /// BSDF directions of a view-dependent cache entry's visibility probe
    /// (`CacheSettings::probe_bsdf_directions`): 4 q within [4, 12]. The
    /// bias an occluder leaves when it enters a glossy lobe between k
    /// directions falls as 1 / k^2 (`integrate::point::visibility_probe`)
    /// and must keep below the points' noise as the budget lowers it; one
    /// shadow ray per glossy entry and frame each.
    pub fn probe_bsdf_directions(self) -> u32 {
        let k = (MIN_PROBE_BSDF_DIRECTIONS as f32 * self.0).round() as u32;
        k.clamp(MIN_PROBE_BSDF_DIRECTIONS, MAX_PROBE_BSDF_DIRECTIONS)
    }

    /// The refinement: tolerance 0.02 / q up to q = 1 and 0.02 / q^1.5
    /// above, budget min(1, 0.3 q). Above q = 1 the points' noise falls
    /// with the budget and `mis`'s with it, while the filter's bias at a
    /// pixel it reconstructs does not, so the test must tighten faster than
    /// the noise (docs/performance.md, "Twenty-second pass").
    pub fn refine(self) -> RefineSettings {
        let d = RefineSettings::default();
        let exponent = if self.0 > 1.0 {
            REFINE_TOLERANCE_EXPONENT
        } else {
            1.0
        };
        RefineSettings {
            tolerance: d.tolerance / self.0.powf(exponent),
            max_fraction: (d.max_fraction * self.0).min(1.0),
        }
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
    /// The refinement continues the points this frame shaded on its pixels
    /// to the full sample count (off: it shades them anew, the same
    /// estimate at more cost, for the test that says so).
    pub continue_points: bool,
    /// The tracer bakes small prims into its top-level scene in world
    /// space (off: every prim an Embree instance, for the bench that
    /// measures what baking buys; see `trace`).
    pub baked_prims: bool,
}

impl Default for Ablations {
    fn default() -> Self {
        Ablations {
            area_sampling: true,
            reuse_unchanged: true,
            continue_points: true,
            baked_prims: true,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::ValueEnum;

    #[test]
    fn the_refinement_tightens_faster_than_the_noise_above_quality_1() {
        let tolerance = |q: f32| Quality::new(q).unwrap().refine().tolerance;
        assert_eq!(tolerance(1.0), RefineSettings::default().tolerance);
        assert_eq!(tolerance(0.5), 2.0 * tolerance(1.0));
        // 4x the budget: 4x tighter up to 1, 8x above
        assert!((tolerance(1.0) / tolerance(4.0) - 8.0).abs() < 1e-4);
        assert!((tolerance(4.0) / tolerance(16.0) - 8.0).abs() < 1e-4);
        let qs = [0.125, 0.5, 1.0, 1.001, 2.0, 8.0, 64.0];
        for w in qs.windows(2) {
            assert!(tolerance(w[1]) < tolerance(w[0]), "{w:?}");
        }
    }

    #[test]
    fn a_modes_name_is_its_flag_value_and_its_stats_value() {
        for mode in Mode::value_variants() {
            let flag = mode.to_possible_value().unwrap();
            assert_eq!(mode.name(), flag.get_name());
            assert_eq!(serde_json::to_value(mode).unwrap(), mode.name());
        }
    }
}
