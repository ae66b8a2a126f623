//! Stages 3 and 7 of a `cached` frame: reprojection and validation of the
//! cache's entries into this frame (section 5.2), and the cache update with
//! the frame's newly shaded points.

use rayon::prelude::*;

use super::statistics::upsample;
use crate::cache::{Cache, CacheSettings, DiscardReason};
use crate::camera::Camera;
use crate::integrate::point::RadiancePoint;
use crate::reconstruct::PointGrid;
use crate::render::stats::CacheFrameStats;
use crate::shading::{GBuffer, World};

/// The cache's part of a frame: the cache, its validity settings and the
/// time (seconds).
pub struct CacheStep<'c> {
    pub cache: &'c mut Cache,
    pub settings: CacheSettings,
    pub time: f64,
}

/// What stage 3 gives: the valid entries as points on the pixels they land
/// on, and the pixel and reason of every discard that landed on screen.
#[derive(Clone, Default)]
pub(super) struct Reprojected {
    pub points: Vec<RadiancePoint>,
    pub discard_map: Vec<(u32, DiscardReason)>,
    pub stats: Option<CacheFrameStats>,
    pub angular_tests_skipped: usize,
}

/// Reprojects and validates the cache; the occlusion-ratio test compares
/// with the ratio the `initial` points measure around each pixel.
pub(super) fn reproject(
    step: &mut CacheStep,
    world: &World,
    camera: &Camera,
    gb: &GBuffer,
    initial: &[RadiancePoint],
    stride: usize,
) -> Reprojected {
    let (w, h) = (gb.width, gb.height);
    let frame = world
        .frame
        .as_ref()
        .expect("a frame is set before rendering");
    let pixel_occlusion = if initial.is_empty() {
        Vec::new()
    } else {
        let grid = PointGrid::new(w, h, initial);
        (0..w * h)
            .into_par_iter()
            .map(|i| upsample(gb, &grid, initial, i, 2 * stride).occlusion)
            .collect()
    };
    let rep = step.cache.reproject(
        frame,
        camera,
        gb,
        step.time,
        &pixel_occlusion,
        &step.settings,
    );
    Reprojected {
        stats: Some(CacheFrameStats {
            reused: rep.points.len(),
            discards: rep.discards,
            merged: rep.merged,
            ..Default::default()
        }),
        discard_map: rep.discard_map,
        angular_tests_skipped: rep.angular_tests_skipped,
        points: rep.points,
    }
}

/// Stores the frame's newly shaded `points` and fills in the cache's
/// stats; `reused`: how many points the frame reused. Returns how many
/// were stored.
pub(super) fn update(
    step: &mut CacheStep,
    world: &World,
    points: &[RadiancePoint],
    reused: usize,
    unchanged: bool,
    stats: &mut CacheFrameStats,
) -> usize {
    let frame = world
        .frame
        .as_ref()
        .expect("a frame is set before rendering");
    let stored = step.cache.insert(points, frame, step.time);
    let c = step.cache.stats();
    stats.reuse_ratio = reused as f64 / (reused + points.len()).max(1) as f64;
    stats.not_stored = points.len() - stored;
    stats.entries = c.entries;
    stats.bytes = c.bytes;
    stats.bytes_per_entry = crate::cache::ENTRY_BYTES;
    stats.per_prim = c.per_prim;
    stats.unchanged_frame = unchanged;
    stored
}
