//! Stages 3 and 7 of a `cached` frame: reprojection and validation of the
//! cache's entries into this frame (section 5.2), and the cache update with
//! the frame's newly shaded points.

use rayon::prelude::*;

use super::statistics::Upsampler;
use glam::Vec3;

use crate::cache::{
    Cache, CacheSettings, DiscardReason, EntryRef, Observed, OcclusionTest, PixelOcclusion,
    Reprojection,
};
use crate::camera::Camera;
use crate::frequency::validity::lifespan;
use crate::integrate::point::{
    lamps_seen, visibility_probe, RadiancePoint, MIN_PROBE_BSDF_DIRECTIONS,
};
use crate::render::stats::CacheFrameStats;
use crate::sampling::thin_to_density;
use crate::scene::ChangeSet;
use crate::shading::{GBuffer, RayCounts, ShadingPoint, World};

/// The cache's part of a frame: the cache, its validity settings, the
/// time (seconds), whether anything (camera included) changed since the
/// previous frame, and how the reused entries' occlusion is tested.
pub struct CacheStep<'c> {
    pub cache: &'c mut Cache,
    pub settings: CacheSettings,
    pub time: f64,
    pub scene_changed: bool,
    pub occlusion: OcclusionCheck,
}

/// How a frame tests the reused entries' occlusion, decided once from the
/// change set.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct OcclusionCheck {
    /// Each entry's visibility probe is traced again
    /// (`OcclusionTest::Probe`): prims moved under a dome that stayed (the
    /// probe's light directions turn with the dome, so bits stored under
    /// another rotation are of other directions).
    pub probe: bool,
    /// The paper's occlusion-ratio test against the frame's initial points:
    /// wherever the probe does not run, and where the camera moved too (an
    /// entry then lands on a pixel that shows a nearby point of its
    /// surface, and the ratio test drops entries that sit elsewhere in a
    /// penumbra than the pixel they land on, which no occluder's motion
    /// tells).
    pub ratio: bool,
}

impl OcclusionCheck {
    pub fn decide(test: OcclusionTest, changes: &ChangeSet) -> OcclusionCheck {
        let prims_moved = !changes.transforms.is_empty() || !changes.points.is_empty();
        let probe = test == OcclusionTest::Probe && prims_moved && !changes.dome;
        OcclusionCheck {
            probe,
            ratio: !probe || changes.camera,
        }
    }
}

/// What stage 3 gives: the valid entries as points on the pixels they land
/// on, and the pixel and reason of every discard that landed on screen.
#[derive(Clone, Default)]
pub(super) struct Reprojected {
    pub points: Vec<RadiancePoint>,
    pub entries: Vec<EntryRef>,
    pub discard_map: Vec<(u32, DiscardReason)>,
    pub stats: Option<CacheFrameStats>,
    pub angular_tests_skipped: usize,
}

/// Reprojects and validates the cache; the occlusion-ratio test, where the
/// frame uses it, compares with the ratio the `initial` points measure
/// around each pixel. Where something changed since the previous frame,
/// partial entries fail and the valid entries are probed ([`probe`]).
pub(super) fn reproject(
    step: &mut CacheStep,
    world: &World,
    camera: &Camera,
    gb: &GBuffer,
    initial: &[RadiancePoint],
    stride: usize,
    lamps: &[Vec3],
    rays: &mut RayCounts,
) -> Reprojected {
    let frame = world
        .frame
        .as_ref()
        .expect("a frame is set before rendering");
    let pixel_occlusion = OcclusionAround {
        gbuffer: gb,
        upsampler: (step.occlusion.ratio && !initial.is_empty())
            .then(|| Upsampler::new(gb, initial.to_vec(), 2 * stride, stride)),
    };
    let seen = Observed {
        gbuffer: gb,
        pixel_occlusion: &pixel_occlusion,
        changed: step.scene_changed,
    };
    let mut rep = step
        .cache
        .reproject(frame, camera, &seen, step.time, &step.settings);
    let visibility = step
        .occlusion
        .probe
        .then_some(step.settings.probe_bsdf_directions as usize);
    if step.scene_changed && (step.settings.key_light || visibility.is_some()) {
        let key_lights = step.settings.key_light.then_some(lamps);
        probe(
            step.cache, world, gb, key_lights, visibility, &mut rep, rays,
        );
    }
    Reprojected {
        entries: rep.entries,
        stats: Some(CacheFrameStats {
            reused: rep.points.len(),
            discards: rep.discards,
            merged: rep.merged,
            demoted: rep.demoted,
            ..Default::default()
        }),
        discard_map: rep.discard_map,
        angular_tests_skipped: rep.angular_tests_skipped,
        points: rep.points,
    }
}

/// Valid entries on one surface that answer for a cell's initial point:
/// twice the density (one point per cell) the initial points exist to
/// guarantee, so that the cell keeps it without its own.
const ENTRIES_ANSWERING_A_CELL: usize = 2;

/// The initial pixels (`initial`, in their order) the cache cannot answer:
/// those whose `stride x stride` cell holds fewer than
/// [`ENTRIES_ANSWERING_A_CELL`] valid entries on the pixel's surface (group
/// and material). Where it holds them, stage 4 reads their statistics for
/// the cell, measured when they were shaded and still valid by every test
/// of stage 3, where the paper shades an initial point again (beyond the
/// paper).
pub(super) fn unanswered_initial(
    gb: &GBuffer,
    initial: Vec<usize>,
    reused: &[RadiancePoint],
    stride: usize,
) -> Vec<usize> {
    let cells_x = gb.width.div_ceil(stride);
    let cell = |i: usize| (i / gb.width / stride) * cells_x + (i % gb.width) / stride;
    let surface = |i: usize| gb.pixels[i].shading.as_ref().map(|sp| sp.surface_key());
    let mut held: Vec<(usize, (u64, usize))> = reused
        .iter()
        .filter_map(|p| Some((cell(p.pixel as usize), surface(p.pixel as usize)?)))
        .collect();
    held.sort_unstable();
    let held_in = |key| held.partition_point(|&x| x <= key) - held.partition_point(|&x| x < key);
    initial
        .into_iter()
        .filter(|&i| surface(i).is_none_or(|k| held_in((cell(i), k)) < ENTRIES_ANSWERING_A_CELL))
        .collect()
}

/// The occlusion ratio the initial points measure around a pixel,
/// upsampled where an entry asks for it (none without initial points).
struct OcclusionAround<'a> {
    gbuffer: &'a GBuffer,
    upsampler: Option<Upsampler>,
}

impl PixelOcclusion for OcclusionAround<'_> {
    fn at(&self, pixel: usize) -> Option<f32> {
        let upsampler = self.upsampler.as_ref()?;
        (pixel < self.gbuffer.pixels.len()).then(|| upsampler.at(self.gbuffer, pixel).occlusion)
    }
}

/// Drops the valid entries whose probes changed: with `visibility` (the
/// probe's BSDF directions), those
/// whose visibility probe ([`entry_visibility`]) gives other bits than
/// when they were stored (an occluder moved across the directions their
/// light comes from); with `key_lights` (the lamps), beyond the paper,
/// those whose key light something now blocks
/// ([`crate::frequency::temporal::key_light`]: one shadow ray per entry
/// that has one, from the surface its pixel shows) and those that see the
/// environment's lamps otherwise than when they were shaded
/// ([`lamps_seen`]: a thin occluder that arrived in front of a lamp, or
/// left it, which the entry's own statistics cannot know), one shadow ray
/// per lamp above the surface's horizon. The rays are counted in `rays`;
/// the entries are evicted and their discards recorded with the others.
fn probe(
    cache: &mut Cache,
    world: &World,
    gb: &GBuffer,
    key_lights: Option<&[Vec3]>,
    visibility: Option<usize>,
    rep: &mut Reprojection,
    rays: &mut RayCounts,
) {
    // why to drop each entry, and the rays its probes traced
    let probed: Vec<(Option<DiscardReason>, RayCounts)> = rep
        .points
        .par_iter()
        .map(|p| {
            let mut traced = RayCounts::default();
            let Some(sp) = gb.pixels[p.pixel as usize].shading else {
                return (None, traced);
            };
            if let Some(bsdf_directions) = visibility {
                if entry_visibility(world, p, &sp, bsdf_directions, &mut traced) != p.visibility {
                    return (Some(DiscardReason::Occlusion), traced);
                }
            }
            let Some(lamps) = key_lights else {
                return (None, traced);
            };
            let s = &sp.surface;
            let key_blocked = p.key_light != Vec3::ZERO && p.key_light.dot(s.ng) > 0.0 && {
                traced.shadow += 1;
                world.occluded(&s.spawn(p.key_light, f32::INFINITY))
            };
            let lamps_changed =
                !lamps.is_empty() && lamps_seen(world, s, lamps, &mut traced) != p.lamps_seen;
            let drop = key_blocked || lamps_changed;
            (drop.then_some(DiscardReason::KeyLight), traced)
        })
        .collect();
    for (_, traced) in &probed {
        rays.add(traced);
    }
    let mut evict = Vec::new();
    let (mut points, mut entries) = (Vec::new(), Vec::new());
    for ((p, e), (drop, _)) in rep.points.iter().zip(&rep.entries).zip(&probed) {
        if let Some(reason) = *drop {
            evict.push(*e);
            rep.discards.add(reason);
            rep.discard_map.push((p.pixel, reason));
        } else {
            points.push(*p);
            entries.push(*e);
        }
    }
    if evict.is_empty() {
        return;
    }
    cache.evict(&evict);
    rep.discard_map.sort_unstable();
    (rep.points, rep.entries) = (points, entries);
}

/// The visibility probe of point `p` ([`visibility_probe`]) from where it
/// sits on the surface `sp` shows, seen from the view it was shaded for,
/// along the directions of the pixel it was shaded on (`bsdf_directions`
/// of them from a view-dependent BSDF, [`MIN_PROBE_BSDF_DIRECTIONS`]
/// from a Lambert one): the same rays when
/// it is stored and in a later frame, as long as its object and the camera
/// ray it was shaded for stay.
fn entry_visibility(
    world: &World,
    p: &RadiancePoint,
    sp: &ShadingPoint,
    bsdf_directions: usize,
    rays: &mut RayCounts,
) -> u16 {
    let s = crate::shading::Surface {
        p: p.p,
        ns: p.n,
        ..sp.surface
    };
    let bsdf_directions = if p.view_independent {
        MIN_PROBE_BSDF_DIRECTIONS as usize
    } else {
        bsdf_directions
    };
    visibility_probe(world, &s, p.wo, p.probe_pixel, bsdf_directions, rays)
}

/// `points` with their visibility probes ([`entry_visibility`]), the rays
/// added to `rays`. A point whose lifespan ends before the next time code
/// gets none: the lifespan test comes first and drops it.
fn with_visibility(
    world: &World,
    gb: &GBuffer,
    points: &[RadiancePoint],
    settings: &CacheSettings,
    rays: &mut RayCounts,
) -> Vec<RadiancePoint> {
    let frame_seconds = world.scene.stage.seconds_per_code();
    let outlives_frame = |p: &RadiancePoint| {
        !settings.temporal || lifespan(p.b_t as f64, settings.q_t) > frame_seconds
    };
    let (probed, traced): (Vec<RadiancePoint>, Vec<RayCounts>) = points
        .par_iter()
        .map(|p| {
            let mut traced = RayCounts::default();
            let visibility = match gb.pixels[p.pixel as usize].shading {
                Some(sp) if outlives_frame(p) => entry_visibility(
                    world,
                    p,
                    &sp,
                    settings.probe_bsdf_directions as usize,
                    &mut traced,
                ),
                _ => 0,
            };
            (RadiancePoint { visibility, ..*p }, traced)
        })
        .unzip();
    traced.iter().for_each(|t| rays.add(t));
    probed
}

/// Reused points are thinned to this many times the frame's density.
pub const KEEP_FACTOR: f32 = 2.0;

/// What thinning the reused points to the frame's density gives.
pub(super) struct Thinned {
    /// The reused points kept, in their order.
    pub points: Vec<RadiancePoint>,
    /// Pixels whose initial point is not stored: the kept reused points
    /// already give their cell the density it asks for.
    pub initial_not_stored: Vec<bool>,
    /// Reused entries evicted.
    pub evicted: usize,
}

/// Thins the reused points to the frame's `density` (`sampling::
/// thin_to_density`), best first: refinement points always stay (the
/// refinement chose their pixels), then more samples, then younger. The
/// others are evicted from the cache. The frame's `initial` points are then
/// stored only in cells the kept points leave short of their density.
pub(super) fn thin(
    step: &mut CacheStep,
    gb: &GBuffer,
    density: &[f32],
    reprojected: &Reprojected,
    initial: &[RadiancePoint],
) -> Thinned {
    let (w, h) = (gb.width, gb.height);
    let reused = &reprojected.points;
    let mut order: Vec<usize> = (0..reused.len()).collect();
    order.sort_by(|&a, &b| {
        let (p, q) = (&reused[a], &reused[b]);
        q.refined
            .cmp(&p.refined)
            .then(q.samples.cmp(&p.samples))
            .then(
                reprojected.entries[b]
                    .birth
                    .total_cmp(&reprojected.entries[a].birth),
            )
            .then(a.cmp(&b))
    });
    // the reused points in their order, then the initial ones
    let candidates: Vec<(usize, bool)> = order
        .iter()
        .map(|&k| (reused[k].pixel as usize, reused[k].refined))
        .chain(initial.iter().map(|p| (p.pixel as usize, false)))
        .collect();
    let ask: Vec<f32> = density.iter().map(|d| d * KEEP_FACTOR).collect();
    let keep = thin_to_density(w, h, &ask, candidates.iter().copied());
    let mut kept = vec![false; reused.len()];
    for (&k, &keep) in order.iter().zip(&keep) {
        kept[k] = keep;
    }
    let mut initial_not_stored = vec![false; w * h];
    for (p, &keep) in initial.iter().zip(&keep[reused.len()..]) {
        initial_not_stored[p.pixel as usize] = !keep;
    }
    let evict: Vec<EntryRef> = (0..reused.len())
        .filter(|&k| !kept[k])
        .map(|k| reprojected.entries[k])
        .collect();
    let evicted = step.cache.evict(&evict);
    Thinned {
        points: (0..reused.len())
            .filter(|&k| kept[k])
            .map(|k| reused[k])
            .collect(),
        initial_not_stored,
        evicted,
    }
}

/// Stores `points` (the frame's newly shaded ones worth keeping), with
/// their visibility probes where later frames may test them (`animated`:
/// the shot moves), keeps the cache within its byte budget and fills in
/// the cache's stats; `reused` and `shaded`: how many points the frame
/// reused and shaded. Returns how many were stored.
#[allow(clippy::too_many_arguments)]
pub(super) fn update(
    step: &mut CacheStep,
    world: &World,
    gb: &GBuffer,
    animated: bool,
    points: &[RadiancePoint],
    reused: usize,
    shaded: usize,
    unchanged: bool,
    stats: &mut CacheFrameStats,
    rays: &mut RayCounts,
) -> usize {
    let frame = world
        .frame
        .as_ref()
        .expect("a frame is set before rendering");
    let probed;
    let points = if animated && step.settings.occlusion_test == OcclusionTest::Probe {
        probed = with_visibility(world, gb, points, &step.settings, rays);
        &probed[..]
    } else {
        points
    };
    let stored = step.cache.insert(points, frame, step.time);
    stats.evicted_budget = step.cache.enforce_budget(step.settings.budget_bytes);
    let c = step.cache.stats();
    stats.reuse_ratio = reused as f64 / (reused + shaded).max(1) as f64;
    stats.not_stored = points.len() - stored;
    stats.entries = c.entries;
    stats.bytes = c.bytes;
    stats.bytes_per_entry = crate::cache::ENTRY_BYTES;
    stats.per_prim = c.per_prim;
    stats.unchanged_frame = unchanged;
    stored
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shading::GPixel;

    /// An 8x4 G-buffer of prim 0, but for column 3, prim 1.
    fn two_prims() -> GBuffer {
        let pixels = (0..32)
            .map(|i| {
                let prim = u32::from(i % 8 == 3);
                GPixel {
                    shading: Some(ShadingPoint::facing_viewer(Vec3::ZERO, prim)),
                    ..GPixel::default()
                }
            })
            .collect();
        GBuffer {
            width: 8,
            height: 4,
            pixels,
            rays: RayCounts::default(),
        }
    }

    #[test]
    fn a_cell_is_answered_by_two_entries_on_the_initial_pixels_surface() {
        let gb = two_prims();
        let at = |x: usize, y: usize| y * 8 + x;
        let entry = |x, y| RadiancePoint {
            pixel: at(x, y) as u32,
            ..RadiancePoint::default()
        };
        // stride 4: cells x 0-3 and x 4-7. Cell 0 holds two entries on prim
        // 0 and one on prim 1; cell 1 one on prim 0.
        let reused = [entry(0, 0), entry(2, 3), entry(3, 1), entry(4, 2)];
        let initial = vec![at(1, 1), at(3, 2), at(5, 1)];
        assert_eq!(
            unanswered_initial(&gb, initial.clone(), &reused, 4),
            vec![at(3, 2), at(5, 1)]
        );
        // a second entry on prim 1 answers its pixel too
        let more = [&reused[..], &[entry(3, 3)]].concat();
        assert_eq!(
            unanswered_initial(&gb, initial.clone(), &more, 4),
            vec![at(5, 1)]
        );
        // entries of the next cell never count
        let next = [entry(4, 0), entry(5, 2), entry(6, 3)];
        assert_eq!(
            unanswered_initial(&gb, vec![at(1, 1), at(5, 1)], &next, 4),
            vec![at(1, 1)]
        );
        assert_eq!(unanswered_initial(&gb, initial.clone(), &[], 4), initial);
    }

    #[test]
    fn the_probe_runs_where_prims_moved_under_a_still_dome() {
        let check = |test, moved: bool, camera, dome| {
            let changes = ChangeSet {
                transforms: if moved { vec![3] } else { Vec::new() },
                camera,
                dome,
                ..ChangeSet::default()
            };
            let c = OcclusionCheck::decide(test, &changes);
            (c.probe, c.ratio)
        };
        let probe = OcclusionTest::Probe;
        // (prims moved, camera moved, dome turned) -> (probe, ratio)
        assert_eq!(check(probe, true, false, false), (true, false));
        assert_eq!(check(probe, true, true, false), (true, true));
        assert_eq!(check(probe, true, false, true), (false, true));
        assert_eq!(check(probe, false, true, false), (false, true));
        assert_eq!(check(probe, false, false, false), (false, true));
        // deformed points count as moved
        let deformed = ChangeSet {
            points: vec![1],
            ..ChangeSet::default()
        };
        assert!(OcclusionCheck::decide(probe, &deformed).probe);
        // the paper's test everywhere when asked for
        for (moved, camera, dome) in [(true, false, false), (false, true, true)] {
            assert_eq!(
                check(OcclusionTest::Ratio, moved, camera, dome),
                (false, true)
            );
        }
    }
}
