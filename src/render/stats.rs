//! What a frame reports (its stats JSON, `schemas/stats.schema.json`): the
//! rays it traced, seconds per stage, what changed and what the commit
//! rebuilt, the work it skipped, and the sparse modes' points and cache.

use serde::Serialize;

use super::params::Mode;
use super::refine::RefineStats;
use crate::cache::DiscardCounts;
use crate::scene::ChangeSet;
use crate::shading::RayCounts;
use crate::trace::CommitStats;

/// The process's peak resident set size (bytes), where the system says.
pub fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// CPU seconds the process has used so far, all threads, user and system
/// (Linux's `/proc/self/stat`, in clock ticks of 10 ms; absent elsewhere).
pub fn process_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // the fields after the command name, which is in parentheses and may
    // itself hold spaces: utime and stime are the 12th and 13th of them
    let rest = &stat[stat.rfind(')')? + 1..];
    let mut fields = rest.split_whitespace().skip(11);
    let utime: u64 = fields.next()?.parse().ok()?;
    let stime: u64 = fields.next()?.parse().ok()?;
    Some((utime + stime) as f64 / CLOCK_TICKS_PER_SECOND)
}

/// `sysconf(_SC_CLK_TCK)`: Linux reports `/proc` times in USER_HZ, which is
/// 100 on x86 and ARM.
const CLOCK_TICKS_PER_SECOND: f64 = 100.0;

/// Seconds spent per stage of a frame.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct StageSeconds {
    pub scene: f64,
    pub commit: f64,
    pub render: f64,
    pub total: f64,
    /// CPU seconds of the frame, all threads (see [`process_cpu_seconds`]):
    /// what a farm bills, and less sensitive than wall time to other work
    /// sharing the cores.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cpu: Option<f64>,
}

/// Per-frame statistics (the stats JSON).
#[derive(Clone, Debug, Serialize)]
pub struct FrameStats {
    pub frame: i64,
    pub mode: Mode,
    pub width: usize,
    pub height: usize,
    pub spp: u32,
    pub rays: RayCounts,
    pub rays_total: u64,
    pub rays_per_second: f64,
    pub seconds: StageSeconds,
    pub changes: ChangeSet,
    pub commit: CommitReport,
    /// Pixels whose radiance came out non-finite and were zeroed (should be 0).
    pub nonfinite_pixels: u64,
    /// The process's peak resident memory after the frame (bytes; Linux's
    /// VmHWM, absent elsewhere): a measurement, like the timings.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peak_rss_bytes: Option<u64>,
    /// The sparse modes' points, densities and stage times.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sparse: Option<SparseStats>,
    /// Work the frame skipped because the scene did not need it.
    pub skips: SkipStats,
}

/// What a frame skipped because the scene did not need it (the stats'
/// `skips`). Point and pixel counters are the sparse modes' (0 in `mis`,
/// which has no radiance points); cache counters are `cached`'s.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct SkipStats {
    /// Velocities (receivers', occluders') and the occluders' part of B_t
    /// are evaluated: something in the shot moves (prims or the dome).
    /// False on a static shot, and in `mis`, which never needs them.
    pub velocity_work: bool,
    /// Newly shaded points that evaluated no velocity (all of them on a
    /// static shot, none on an animated one).
    pub points_without_velocity_work: usize,
    pub points_with_velocity_work: usize,
    /// Newly shaded points whose BRDF cone is Lambert's fixed hemisphere:
    /// no lobe fit (the environment bandwidth is looked up once over the
    /// hemisphere), and their cache entries skip the view-cone test.
    pub cone_fits_skipped: usize,
    /// Cache entries that reached the view-cone test and skipped it
    /// (view-independent radiance).
    pub angular_tests_skipped: usize,
    /// Pixels whose camera ray reflected off a mirror: the G-buffer follows
    /// it to the reflected surface (or the environment) instead of
    /// integrating the mirror's hemisphere.
    pub mirror_pixels: usize,
    /// Newly shaded points on a surface seen through a mirror.
    pub mirror_points: usize,
    /// Hemispherical MIS pairs spent on mirror surfaces themselves (0:
    /// mirrors are traced, never integrated).
    pub mirror_surface_samples: u64,
    /// Newly shaded points that took one cosine-weighted sample because the
    /// environment is constant and nothing occludes them
    /// (`integrate::point::constant_environment_sample`).
    pub constant_environment_single_sample: usize,
    /// Nothing to rebuild, update or commit in the acceleration structures.
    pub acceleration_commit_skipped: bool,
    /// The change set is empty (not the first frame): in `cached` no
    /// initial and no new points are shaded, every valid entry is reused.
    pub unchanged_frame: bool,
    /// `cached`, prims changed under a still camera and environment:
    /// environment pixels that kept the previous frame's radiance (no
    /// changed prim's screen bounds, then or now, reach them), their
    /// jittered rays not traced again.
    pub environment_pixels_kept: usize,
    /// `cached`, prims changed under a still camera and environment:
    /// pixels whose G-buffer entry, curvature, texture rays and boundary
    /// sub-samples were the previous frame's (no changed prim's screen
    /// bounds reach their 3x3 neighbourhood, and none of it shows a mirror).
    pub surface_pixels_kept: usize,
    /// `cached`, where prims moved under a still camera: initial pixels
    /// whose cell already held two valid entries on their surface, not
    /// shaded (`CacheSettings::answer_initial`).
    pub initial_points_answered: usize,
    /// `cached`: validation, density and reconstruction were the previous
    /// frame's (`RenderParams::reuse_unchanged`); only environment pixels
    /// were traced.
    pub frame_reused: bool,
}

impl SkipStats {
    /// Adds the per-point counters of `o`.
    pub fn add_points(&mut self, o: &SkipStats) {
        self.points_without_velocity_work += o.points_without_velocity_work;
        self.points_with_velocity_work += o.points_with_velocity_work;
        self.cone_fits_skipped += o.cone_fits_skipped;
        self.mirror_points += o.mirror_points;
        self.mirror_surface_samples += o.mirror_surface_samples;
        self.constant_environment_single_sample += o.constant_environment_single_sample;
    }
}

#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct CommitReport {
    pub meshes_rebuilt: u32,
    pub instances_updated: u32,
    pub top_level_committed: bool,
    pub prims_baked: u32,
}

impl From<CommitStats> for CommitReport {
    fn from(c: CommitStats) -> Self {
        CommitReport {
            meshes_rebuilt: c.meshes_rebuilt,
            instances_updated: c.instances_updated,
            top_level_committed: c.top_level_committed,
            prims_baked: c.prims_baked,
        }
    }
}

/// Per-frame statistics of the sparse modes.
#[derive(Clone, Debug, Default, Serialize)]
pub struct SparseStats {
    pub pixels_total: usize,
    /// Pixels with a surface to shade (not background, not mirror-to-sky).
    pub pixels_shadeable: usize,
    pub points_initial: usize,
    pub points_new: usize,
    pub points_reused: usize,
    /// Points given to pixels the filter left without neighbours.
    pub points_holes: usize,
    /// Newly shaded points whose radiance came out non-finite and was
    /// zeroed (0 expected; the pixel-level count is `nonfinite_pixels`).
    pub points_clamped: usize,
    /// Boundary pixels resolved from sub-pixel rays (`render::coverage`).
    pub edge_pixels: usize,
    /// Points shaded for surfaces of boundary pixels that no reconstruction
    /// stands for (glossy surfaces beside their centre's; counted in
    /// `shaded_fraction`, not stored in the cache).
    pub points_edge: usize,
    /// Newly shaded points (initial + new + holes + refined) and boundary
    /// points over all pixels.
    pub shaded_fraction: f64,
    /// Spherical MIS pairs per newly shaded point.
    pub samples_per_point_mean: f64,
    pub samples_per_point_max: u32,
    pub mean_density: f64,
    pub seconds_gbuffer: f64,
    pub seconds_initial: f64,
    pub seconds_density: f64,
    pub seconds_shade: f64,
    pub seconds_reconstruct: f64,
    /// Reprojection, validation and insertion of the cache.
    pub seconds_cache: f64,
    /// Points shaded by the a posteriori refinement (`render::refine`).
    pub points_refined: usize,
    pub seconds_refine: f64,
    pub refine: RefineStats,
    /// The cache's frame (mode `cached` only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cache: Option<CacheFrameStats>,
    /// Every stage of the frame, in the order it ran (the `seconds_*`
    /// fields above are their sums, kept for readers of older stats).
    pub stages: Vec<StageReport>,
}

/// One stage of a sparse frame: its seconds, the rays it traced and how
/// much it produced.
#[derive(Clone, Debug, Default, Serialize)]
pub struct StageReport {
    pub name: &'static str,
    pub seconds: f64,
    pub rays: u64,
    /// What the stage produced: pixels with a surface (`surfaces`), points
    /// shaded (`initial`, `new`, `reconstruction`: holes, refinement and
    /// boundary points), valid entries (`reprojection`), pixels with a
    /// density (`density`), entries evicted (`thinning`), entries stored
    /// (`cache_update`).
    pub count: usize,
}

impl SparseStats {
    /// Seconds of the stages named `names`.
    pub fn seconds_of(&self, names: &[&str]) -> f64 {
        self.stages
            .iter()
            .filter(|s| names.contains(&s.name))
            .map(|s| s.seconds)
            .sum()
    }
}

/// What the cache did in one frame.
#[derive(Clone, Debug, Default, Serialize)]
pub struct CacheFrameStats {
    /// Points reused from the cache.
    pub reused: usize,
    /// reused / (reused + newly shaded).
    pub reuse_ratio: f64,
    pub discards: DiscardCounts,
    pub merged: usize,
    /// Refinement entries that moved within their pixel, off the patch of
    /// its centre's hit, and were reused as points the filter blends rather
    /// than shown alone (counted before the visibility probe).
    pub demoted: usize,
    /// Newly shaded points the cache refused (non-finite position or
    /// radiance, or a singular object transform): a clamp, 0 expected.
    pub not_stored: usize,
    /// Entries after this frame's insertions.
    pub entries: usize,
    pub bytes: usize,
    pub bytes_per_entry: usize,
    /// (prim, entries, bytes).
    pub per_prim: Vec<(u32, usize, usize)>,
    /// Nothing moved since the last frame: initial points were skipped.
    pub unchanged_frame: bool,
    /// Valid entries after reprojection, before thinning (= `reused` on a
    /// frame that does not thin).
    pub entries_before_thinning: usize,
    /// Reused entries evicted because their cell held more points than the
    /// frame's density asks for (the best-sampled, youngest are kept).
    pub thinned: usize,
    /// Entries evicted, oldest first, to stay within `--cache-mb`.
    pub evicted_budget: usize,
    /// The frame's initial points not stored: their cell already held the
    /// density it asks for.
    pub initial_not_stored: usize,
    /// The points the frame's density asks for (its sum over the pixels
    /// with a surface).
    pub target_points: usize,
}
