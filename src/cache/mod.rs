//! The object-space radiance cache across frames (paper sections 5.2-5.3 and
//! Algorithm 1): every prim owns a slot array of compact entries (64 bytes,
//! see [`ENTRY_BYTES`]) holding radiance points in the prim's object space,
//! so that a moving object carries its points with it. Each frame,
//! [`Cache::reproject`] moves every entry with its object's current
//! transform, projects it into the new camera and keeps it only if it passes,
//! in order, the tests of section 5.2-5.3: on screen, z-buffer (the pixel it
//! lands on shows the same group), spatial patch r_x, angular cone r_theta
//! (skipped for view-independent points), lifespan dt = 2 pi eps_t / B_t and
//! occlusion ratio within 0.125 of the pixel's (where prims moved under a
//! still dome, `render::sparse` tests the entries' visibility probes
//! instead, and keeps the ratio test only where the camera moved too:
//! [`OcclusionTest`]). The first failing test is the
//! discard's reason ([`DiscardReason`], with the paper's Figure 8 colours).
//! Failed entries and entries merged away are freed in one batch per frame;
//! [`Cache::insert`] reuses freed slots first and grows a full object cache
//! by 1.5x (or to what the batch needs), one reallocation per object per call.
//!
//! # Choices where the paper is silent
//!
//! - **Static frames cost nothing.** When neither the object nor the camera
//!   moved, an entry's world position equals the G-buffer hit it was shaded
//!   at up to f32 roundoff (the object-space round trip, f32 storage, the
//!   ray hit itself), so the spatial and angular tests compare with a slack:
//!   `d <= r_x + POSITION_TOLERANCE * s` with `s` the largest coordinate
//!   magnitude involved (entry, object-space entry, camera, eye distance),
//!   and `angle <= r_theta + ANGLE_TOLERANCE + slack_x / eye_distance`.
//!   Angles are computed as `2 atan2(|a - b|, |a + b|)`, exact near zero
//!   where `acos(dot)` in f32 cannot go below 3.4e-4 rad.
//! - **Mirror entries** (a point seen through a mirror, `group >> 32` the
//!   mirror's prim id) live in the reflected object's cache (the low 32 bits)
//!   like every other point. A [`RadiancePoint`] does not carry the mirror
//!   hit, so a mirror entry is anchored at the pixel it was shaded at: it is
//!   reused there while that pixel still shows the same reflected object
//!   through the same mirror, within r_x of the entry (moved with the
//!   reflected object) and, for the angular test, with the G-buffer pixel's
//!   own view direction within r_theta of the stored one. A static shot
//!   reuses mirror entries fully; under motion they fail B_x (or the z-test)
//!   rather than follow their reflection, which is conservative.
//! - **Lifespan** is symmetric in time (|age| < dt), so a chunk's warm-up
//!   frames or a re-render of an earlier time never keep entries the
//!   bandwidth says are stale.
//! - **Merging** (Figure 9): valid entries of one group landing on one pixel
//!   keep one survivor, the youngest (then the one with more samples). An
//!   older entry is folded into it when both spatial radii cover their
//!   distance and both angular radii cover the angle between their view
//!   directions (or both are view-independent): radiance and visibility
//!   statistics are averaged weighted by their spherical sample counts,
//!   bandwidths take the maximum, t_min the minimum, the birth time the
//!   older one (all conservative). Otherwise the older entry is dropped.
//!   Either way the merged-away slot is freed and counted in `merged`.
//! - **Sub-pixel landing.** The G-buffer knows the surface at pixel centres
//!   only; an entry that lands off-centre after the camera or its object
//!   moved is compared with the centre's hit, up to `offset x pixel
//!   footprint` away from where it really lands. The spatial test adds that
//!   distance to r_x (else a moving camera fails every entry whose r_x is
//!   below half a pixel, docs/method.md). A
//!   static frame lands exactly on the centres and gets no allowance.
//! - **Bandwidths stay in world units.** B_x is stored as shaded; an object
//!   whose scale is animated keeps its entries' r_x in world units.
//! - Entries of a prim missing from the frame (or with a singular transform)
//!   are discarded as off-screen; off-screen discards have no pixel, so
//!   `discard_map` lists only discards that landed on the screen.

mod entry;
#[cfg(test)]
mod tests;

use std::cmp::Ordering;

use glam::{DMat3, DMat4, Vec3};
use rayon::prelude::*;

use crate::camera::Camera;
use crate::frequency::validity::{angular_radius, lifespan, spatial_radius};
use crate::frequency::{OCCLUSION_RATIO_THRESHOLD, Q_EPS_T, Q_EPS_THETA, Q_EPS_X};
use crate::integrate::point::RadiancePoint;
use crate::scene::FrameScene;
use crate::shading::{GBuffer, ShadingPoint};

use entry::{
    oct_encode, Entry, HAS_MU_V, LIVE, MIRROR, MOVING, PARTIAL, REFINED, VIEW_INDEPENDENT,
};
pub use entry::{ENTRY_BYTES, OCT8_ANGLE_ERROR};

/// Relative slack of the spatial test, times the largest coordinate
/// magnitude involved: about 8 f32 ulps, above the one or two a static
/// frame's round trip costs and far below any motion worth testing.
pub const POSITION_TOLERANCE: f64 = 1e-6;

/// Absolute slack of the angular test (radians): the stored view
/// direction's octahedral code is off by up to [`entry::OCT_ANGLE_ERROR`]
/// (the f32 object-space round trip adds about 1e-7).
pub const ANGLE_TOLERANCE: f64 = entry::OCT_ANGLE_ERROR + 1e-5;

/// Group id of prim `prim` seen through `mirror` (u32::MAX: directly), as
/// `ShadingPoint::group` builds it.
pub fn group_of(prim: u32, mirror: u32) -> u64 {
    ((mirror as u64) << 32) | prim as u64
}

/// Slots tested per parallel task.
const CHUNK: usize = 4096;

/// Why a reprojected entry was discarded, in test order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
pub enum DiscardReason {
    /// Behind the camera or outside the raster.
    #[serde(rename = "off_screen")]
    OffScreen,
    /// The pixel it lands on shows another group (or nothing).
    #[serde(rename = "z_test")]
    ZTest,
    /// The surface seen at the pixel is farther than r_x.
    #[serde(rename = "b_x")]
    Bx,
    /// The view direction left the cone r_theta.
    #[serde(rename = "b_theta")]
    Btheta,
    /// Older than its lifespan 2 pi eps_t / B_t.
    #[serde(rename = "b_t")]
    Bt,
    /// The occlusion test failed: a direction of the entry's visibility
    /// probe changed (`OcclusionTest::Probe`, where prims moved), or its
    /// occlusion ratio differs from the pixel's by more than the threshold
    /// (the paper's test, `OcclusionTest::Ratio`, and wherever the probe
    /// does not run).
    #[serde(rename = "occlusion")]
    Occlusion,
    /// Something now blocks the key light, or the entry sees the
    /// environment's lamps otherwise than when it was shaded (beyond the
    /// paper: the probes of `render::sparse`, after the tests here).
    #[serde(rename = "key_light")]
    KeyLight,
}

/// Colour of reused points in the discard AOV (the paper's Figure 8a: black).
pub const REUSED_COLOR: [u8; 3] = [0, 0, 0];

impl DiscardReason {
    /// Every reason, in test order.
    pub const ALL: [DiscardReason; 7] = [
        DiscardReason::OffScreen,
        DiscardReason::ZTest,
        DiscardReason::Bx,
        DiscardReason::Btheta,
        DiscardReason::Bt,
        DiscardReason::Occlusion,
        DiscardReason::KeyLight,
    ];

    /// Stable name (stats JSON keys, AOV legends).
    pub fn as_str(self) -> &'static str {
        match self {
            DiscardReason::OffScreen => "off_screen",
            DiscardReason::ZTest => "z_test",
            DiscardReason::Bx => "b_x",
            DiscardReason::Btheta => "b_theta",
            DiscardReason::Bt => "b_t",
            DiscardReason::Occlusion => "occlusion",
            DiscardReason::KeyLight => "key_light",
        }
    }

    /// Figure 8a colour: B_x blue, B_theta red, B_t orange, occlusion purple;
    /// ours: z-test green, off-screen grey, key light yellow.
    pub fn color(self) -> [u8; 3] {
        match self {
            DiscardReason::OffScreen => [128, 128, 128],
            DiscardReason::ZTest => [0, 170, 0],
            DiscardReason::Bx => [0, 64, 255],
            DiscardReason::Btheta => [230, 0, 0],
            DiscardReason::Bt => [255, 150, 0],
            DiscardReason::Occlusion => [150, 0, 200],
            DiscardReason::KeyLight => [255, 230, 0],
        }
    }

    /// Code for a float AOV layer: 1..=7 in test order (0: no discard).
    pub fn code(self) -> u8 {
        self as u8 + 1
    }
}

/// Discards by reason.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct DiscardCounts {
    pub off_screen: usize,
    pub z_test: usize,
    pub b_x: usize,
    pub b_theta: usize,
    pub b_t: usize,
    pub occlusion: usize,
    pub key_light: usize,
}

impl DiscardCounts {
    pub fn get(&self, reason: DiscardReason) -> usize {
        match reason {
            DiscardReason::OffScreen => self.off_screen,
            DiscardReason::ZTest => self.z_test,
            DiscardReason::Bx => self.b_x,
            DiscardReason::Btheta => self.b_theta,
            DiscardReason::Bt => self.b_t,
            DiscardReason::Occlusion => self.occlusion,
            DiscardReason::KeyLight => self.key_light,
        }
    }

    pub fn add(&mut self, reason: DiscardReason) {
        *match reason {
            DiscardReason::OffScreen => &mut self.off_screen,
            DiscardReason::ZTest => &mut self.z_test,
            DiscardReason::Bx => &mut self.b_x,
            DiscardReason::Btheta => &mut self.b_theta,
            DiscardReason::Bt => &mut self.b_t,
            DiscardReason::Occlusion => &mut self.occlusion,
            DiscardReason::KeyLight => &mut self.key_light,
        } += 1;
    }

    pub fn total(&self) -> usize {
        DiscardReason::ALL.iter().map(|r| self.get(*r)).sum()
    }
}

/// Validity parameters (section 5.2, 7); the defaults are the paper's.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct CacheSettings {
    /// Quality threshold of the spatial patch, eps_x = acos(1 - q_x).
    pub q_x: f64,
    /// Quality threshold of the angular cone.
    pub q_theta: f64,
    /// Quality threshold of the lifespan.
    pub q_t: f64,
    /// How the reused entries' occlusion is tested where occluders moved.
    pub occlusion_test: OcclusionTest,
    /// Largest accepted |occlusion ratio - pixel's ratio|
    /// ([`OcclusionTest::Ratio`]).
    pub occlusion_threshold: f64,
    /// The B_t (lifespan) test; `false` is the ghosting comparison (Figure 10).
    pub temporal: bool,
    /// The key-light probe of the reused entries where something moved
    /// (beyond the paper, `render::sparse`); `false` is the comparison of
    /// the arrival ghosts.
    pub key_light: bool,
    /// A frame's initial point is shaded only where the cache does not
    /// already hold twice the initial density in its cell on the same
    /// surface (beyond the paper,
    /// `render::sparse::cache_step::unanswered_initial`); `false` shades
    /// every cell's, as the paper does.
    pub answer_initial: bool,
    /// Directions of a view-dependent entry's visibility probe drawn from
    /// its BSDF (`integrate::point::visibility_probe`, at most
    /// `MAX_PROBE_BSDF_DIRECTIONS`; a Lambert entry's probe keeps
    /// `MIN_PROBE_BSDF_DIRECTIONS`): more
    /// find the occluders that enter a glossy lobe sooner, at one shadow
    /// ray each per entry and frame (`Quality::probe_bsdf_directions`).
    pub probe_bsdf_directions: u32,
    /// Largest memory the entries may take (bytes, `--cache-mb`): an
    /// insertion that would pass it evicts the oldest entries first
    /// ([`Cache::enforce_budget`]).
    pub budget_bytes: usize,
}

/// The occlusion test of the reused entries (section 5.2's last test).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum OcclusionTest {
    /// Beyond the paper: each entry's visibility probe (a few fixed
    /// directions of its light and its BSDF, traced when it was stored) is
    /// traced again from it where prims moved; any direction that changed
    /// drops it. Measured on the same directions, it does not mistake the
    /// Monte Carlo noise of two estimates for a moving occluder.
    Probe,
    /// The paper's: the entry's occlusion ratio against the one the frame's
    /// initial points measure around its pixel, within
    /// [`CacheSettings::occlusion_threshold`].
    Ratio,
}

/// Default cache budget (`--cache-mb`): 4 M entries, about 45 frames' worth
/// of every pixel at 1920x1080, far above what thinning to the frame's
/// density keeps.
pub const DEFAULT_BUDGET_MB: usize = 256;

impl Default for CacheSettings {
    fn default() -> CacheSettings {
        CacheSettings {
            q_x: Q_EPS_X,
            q_theta: Q_EPS_THETA,
            q_t: Q_EPS_T,
            occlusion_test: OcclusionTest::Probe,
            occlusion_threshold: OCCLUSION_RATIO_THRESHOLD,
            temporal: true,
            key_light: true,
            answer_initial: true,
            probe_bsdf_directions: crate::integrate::point::MIN_PROBE_BSDF_DIRECTIONS,
            budget_bytes: DEFAULT_BUDGET_MB << 20,
        }
    }
}

/// What a frame has seen that the validity tests read: its G-buffer, the
/// occlusion ratio its initial points measure per pixel (empty, NaN or
/// negative: unknown, the occlusion test is skipped) and whether anything,
/// camera included, changed since the previous frame (then an entry shaded
/// on a pixel it shared with other surfaces fails the z-test: the part of
/// the pixel it averaged may have changed; beyond the paper).
#[derive(Clone, Copy)]
pub struct Observed<'a, O: PixelOcclusion + ?Sized = [f32]> {
    pub gbuffer: &'a GBuffer,
    pub pixel_occlusion: &'a O,
    pub changed: bool,
}

/// The occlusion ratio a frame measures around a pixel (None, NaN or
/// negative: unknown), read only where a valid entry lands: per pixel
/// (`[f32]`) or computed on demand.
pub trait PixelOcclusion: Sync {
    fn at(&self, pixel: usize) -> Option<f32>;
}

impl PixelOcclusion for [f32] {
    fn at(&self, pixel: usize) -> Option<f32> {
        self.get(pixel).copied()
    }
}

/// What one frame's reprojection gives.
#[derive(Clone, Debug, Default)]
pub struct Reprojection {
    /// Valid entries as world-space points, `pixel` the pixel they land on,
    /// sorted by pixel then group; at most one per (pixel, group).
    pub points: Vec<RadiancePoint>,
    /// The slot and birth of each of `points` (for [`Cache::evict`]).
    pub entries: Vec<EntryRef>,
    pub discards: DiscardCounts,
    /// Entries folded into (or dropped for) another entry of their pixel.
    pub merged: usize,
    /// Refinement entries reused as points the filter blends: they moved
    /// within their pixel, off the patch of its centre's hit.
    pub demoted: usize,
    /// Pixel and reason of every discard that landed on the screen (all but
    /// off-screen ones), for the Figure 8a AOV.
    pub discard_map: Vec<(u32, DiscardReason)>,
    /// Entries that reached the view-cone test (4) and skipped it because
    /// their radiance is view independent (Lambert), kept or not.
    pub angular_tests_skipped: usize,
}

/// Where a reprojected entry lives, and when it was shaded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EntryRef {
    pub prim: u32,
    pub slot: u32,
    /// Shading time (seconds).
    pub birth: f64,
}

/// Size of the cache.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct CacheStats {
    /// Live entries.
    pub entries: usize,
    /// Slots (live + free).
    pub capacity: usize,
    /// Bytes allocated: slot arrays plus free lists.
    pub bytes: usize,
    /// Live entries flagged moving.
    pub moving: usize,
    /// Slot-array reallocations since the cache was created.
    pub growths: usize,
    /// (prim, live entries, bytes) of every prim with slots.
    pub per_prim: Vec<(u32, usize, usize)>,
}

/// One object's slot array.
#[derive(Clone, Debug, Default)]
struct ObjectCache {
    /// `len()` is the capacity; dead slots have no `LIVE` flag.
    slots: Vec<Entry>,
    /// Free slot indices, popped from the end.
    free: Vec<u32>,
    live: usize,
    growths: usize,
}

impl ObjectCache {
    /// Makes room for `incoming` entries with at most one reallocation: a
    /// first allocation of exactly what is asked, later ones of 1.5x the
    /// capacity or what is needed if more.
    fn reserve(&mut self, incoming: usize) {
        if incoming <= self.free.len() {
            return;
        }
        let cap = self.slots.len();
        let needed = self.live + incoming;
        let new_cap = if cap == 0 {
            needed
        } else {
            needed.max(cap + cap.div_ceil(2))
        };
        self.slots.reserve_exact(new_cap - cap);
        self.slots.resize(new_cap, Entry::default());
        // freed slots are popped before the new ones
        let mut free: Vec<u32> = Vec::with_capacity(new_cap - self.live);
        free.extend((cap as u32..new_cap as u32).rev());
        free.append(&mut self.free);
        self.free = free;
        self.growths += 1;
    }

    fn put(&mut self, e: Entry) -> u32 {
        let slot = self.free.pop().expect("reserve() made room");
        self.slots[slot as usize] = e;
        self.live += 1;
        slot
    }

    fn remove(&mut self, slot: u32) {
        let e = &mut self.slots[slot as usize];
        debug_assert!(e.is(LIVE), "slot {slot} freed twice");
        if e.is(LIVE) {
            e.flags = 0;
            self.free.push(slot);
            self.live -= 1;
        }
    }

    fn bytes(&self) -> usize {
        self.slots.capacity() * ENTRY_BYTES + self.free.capacity() * std::mem::size_of::<u32>()
    }

    /// Moves the live entries to the front and frees the rest of the
    /// memory, once fewer than half the slots are live: evictions then give
    /// memory back. Slots are renumbered, so only between frames.
    fn compact(&mut self) {
        if self.live * 2 >= self.slots.len() {
            return;
        }
        self.slots.retain(|e| e.is(LIVE));
        self.slots.shrink_to_fit();
        self.free = Vec::new();
    }
}

/// A prim's world transform with what points, directions and normals need.
#[derive(Clone, Copy, Debug)]
struct ObjectXf {
    world_from_object: DMat4,
    object_from_world: DMat4,
    linear: DMat3,
    inv_linear: DMat3,
}

impl ObjectXf {
    /// `None` for a singular or non-finite transform.
    fn new(world_from_object: DMat4) -> Option<ObjectXf> {
        let det = world_from_object.determinant();
        if !det.is_finite() || det == 0.0 {
            return None;
        }
        let object_from_world = world_from_object.inverse();
        if !object_from_world.is_finite() {
            return None;
        }
        Some(ObjectXf {
            world_from_object,
            object_from_world,
            linear: DMat3::from_mat4(world_from_object),
            inv_linear: DMat3::from_mat4(object_from_world),
        })
    }

    fn point_to_object(&self, p: Vec3) -> Vec3 {
        self.object_from_world
            .transform_point3(p.as_dvec3())
            .as_vec3()
    }

    fn point_to_world(&self, p: Vec3) -> Vec3 {
        self.world_from_object
            .transform_point3(p.as_dvec3())
            .as_vec3()
    }

    fn dir_to_object(&self, d: Vec3) -> Vec3 {
        (self.inv_linear * d.as_dvec3())
            .normalize_or_zero()
            .as_vec3()
    }

    fn dir_to_world(&self, d: Vec3) -> Vec3 {
        (self.linear * d.as_dvec3()).normalize_or_zero().as_vec3()
    }

    /// Normals transform by the inverse transpose: object <- world is M^T.
    fn normal_to_object(&self, n: Vec3) -> Vec3 {
        (self.linear.transpose() * n.as_dvec3())
            .normalize_or_zero()
            .as_vec3()
    }

    fn normal_to_world(&self, n: Vec3) -> Vec3 {
        (self.inv_linear.transpose() * n.as_dvec3())
            .normalize_or_zero()
            .as_vec3()
    }
}

/// Angle between two unit vectors, accurate near 0 and pi (radians).
fn angle_between(a: Vec3, b: Vec3) -> f64 {
    let (a, b) = (a.as_dvec3(), b.as_dvec3());
    2.0 * (a - b).length().atan2((a + b).length())
}

fn max_abs(v: Vec3) -> f64 {
    v.abs().max_element() as f64
}

/// A valid entry, before merging.
#[derive(Clone, Copy, Debug)]
struct Candidate {
    pixel: u32,
    prim: u32,
    slot: u32,
    group: u64,
    birth: f64,
    samples: u16,
    view_independent: bool,
    /// World position and stored view direction.
    p: Vec3,
    wo: Vec3,
    r_x: f64,
    r_theta: f64,
    slack_x: f64,
    /// A refinement entry that moved off its pixel centre's patch: reused
    /// as a point the filter blends, no longer shown alone.
    demoted: bool,
}

/// A failed entry: its slot, the pixel it landed on (none off-screen), why.
#[derive(Clone, Copy, Debug)]
struct Discard {
    prim: u32,
    slot: u32,
    pixel: Option<u32>,
    reason: DiscardReason,
}

/// What the tests of one frame read.
struct Validator<'a, O: PixelOcclusion + ?Sized> {
    camera: &'a Camera,
    gbuffer: &'a GBuffer,
    eye: Vec3,
    /// The frame's time, in seconds after the cache's epoch.
    time: f64,
    epoch: f64,
    pixel_occlusion: &'a O,
    settings: &'a CacheSettings,
    /// Something, camera included, changed since the previous frame.
    changed: bool,
}

impl<O: PixelOcclusion + ?Sized> Validator<'_, O> {
    /// The footprint of the pixel showing `sp`: the G-buffer only knows the
    /// surface at pixel centres, so an entry landing off-centre is compared
    /// with a point up to this far (times the offset) from where it really
    /// lands.
    fn pixel_footprint(&self, sp: &ShadingPoint) -> f64 {
        sp.pixel_footprint(self.camera, sp.surface.ns.dot(sp.wo).abs())
    }

    /// The tests of section 5.2-5.3 in order; the first failure is the
    /// reason. `angular_skipped` counts the entries that reach the view-cone
    /// test and skip it (view-independent radiance).
    fn validate(
        &self,
        e: &Entry,
        prim: u32,
        slot: u32,
        xf: &ObjectXf,
        angular_skipped: &mut usize,
    ) -> Result<Candidate, (Option<u32>, DiscardReason)> {
        let s = self.settings;
        let (w, h) = (self.gbuffer.width, self.gbuffer.height);
        let p_obj = Vec3::from(e.p);
        let p = xf.point_to_world(p_obj);
        let mirror = e.is(MIRROR);

        // (1) on screen; `sub_pixel`: how far (pixels) from the centre of its
        // pixel the entry lands
        let (pixel, sub_pixel) = if mirror {
            if (e.pixel as usize) < w * h {
                (e.pixel, 0.0)
            } else {
                return Err((None, DiscardReason::OffScreen));
            }
        } else {
            match self.camera.project(p) {
                Some((r, _)) if r.x >= 0.0 && r.y >= 0.0 && r.x < w as f32 && r.y < h as f32 => {
                    let (x, y) = ((r.x as usize).min(w - 1), (r.y as usize).min(h - 1));
                    let centre = glam::Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                    ((y * w + x) as u32, (r - centre).length() as f64)
                }
                _ => return Err((None, DiscardReason::OffScreen)),
            }
        };
        let fail = |reason| Err((Some(pixel), reason));

        // (2) z-buffer: the pixel shows the same object through the same
        // mirror, and (seen directly) at the entry's depth and from the
        // side it was shaded on: a hidden part of the same object (its far
        // side, a fold behind the visible one) is not what the pixel shows.
        // A partial entry averaged the part of its pixel its surface
        // covered then; once anything changes that part may have
        if e.is(PARTIAL) && self.changed {
            return fail(DiscardReason::ZTest);
        }
        let eye_distance = (self.eye - p).length() as f64;
        let scale = max_abs(p)
            .max(max_abs(p_obj))
            .max(max_abs(self.eye))
            .max(eye_distance);
        let slack_x = POSITION_TOLERANCE * scale;
        let group = group_of(prim, e.mirror);
        let sp = match self
            .gbuffer
            .pixels
            .get(pixel as usize)
            .and_then(|g| g.shading)
        {
            Some(sp) if sp.group() == group => sp,
            _ => return fail(DiscardReason::ZTest),
        };
        if !mirror {
            // an entry off the pixel's centre sits up to its offset times
            // the footprint nearer or farther than the centre's hit
            let depth_gap = (eye_distance - sp.distance as f64).abs();
            let visible = depth_gap <= slack_x + (sub_pixel + 0.5) * self.pixel_footprint(&sp);
            let same_side = xf.normal_to_world(e.normal()).dot(sp.surface.ns) >= 0.0;
            if !(visible && same_side) {
                return fail(DiscardReason::ZTest);
            }
        }

        // (3) spatial patch; an entry off its pixel's centre is granted its
        // offset when the filter blends it (weighing it by where it sits).
        // A refinement point, which its pixel shows alone, is shown alone
        // only inside the patch of its pixel centre's hit; moved within its
        // pixel (a turning object, a moving camera) it is still a point of
        // the budget's full count, which the filter blends as any other
        let [b_x, b_theta, b_t] = e.bandwidths();
        let r_x = spatial_radius(b_x as f64, s.q_x);
        let d = (sp.surface.p - p).length() as f64;
        let patch = r_x + slack_x;
        let on_centre = d <= patch;
        let demoted = e.is(REFINED) && !on_centre;
        let inside_patch = d <= patch + sub_pixel * self.pixel_footprint(&sp); // false for NaN
        if !inside_patch {
            return fail(DiscardReason::Bx);
        }

        // (4) angular cone (not for view-independent radiance)
        let view_independent = e.is(VIEW_INDEPENDENT);
        let wo = xf.dir_to_world(e.view());
        let r_theta = if view_independent {
            f64::INFINITY
        } else {
            angular_radius(b_theta as f64, s.q_theta)
        };
        if view_independent {
            *angular_skipped += 1;
        } else {
            let (now, slack) = if mirror {
                (sp.wo, ANGLE_TOLERANCE)
            } else {
                (
                    (self.eye - p).normalize_or_zero(),
                    ANGLE_TOLERANCE + slack_x / eye_distance.max(f64::MIN_POSITIVE),
                )
            };
            let inside_cone = angle_between(now, wo) <= r_theta + slack;
            if !inside_cone {
                return fail(DiscardReason::Btheta);
            }
        }

        // (5) lifespan
        if s.temporal {
            let age = (self.time - e.birth as f64).abs();
            let young = age < lifespan(b_t as f64, s.q_t);
            if !young {
                return fail(DiscardReason::Bt);
            }
        }

        // (6) occlusion ratio (unknown at the pixel: NaN or negative, or no data)
        if let Some(ratio) = self.pixel_occlusion.at(pixel as usize) {
            let known = ratio.is_finite() && ratio >= 0.0;
            let close = ((e.occlusion_ratio() - ratio).abs() as f64) <= s.occlusion_threshold;
            if known && !close {
                return fail(DiscardReason::Occlusion);
            }
        }

        Ok(Candidate {
            pixel,
            prim,
            slot,
            group,
            birth: self.epoch + e.birth as f64,
            samples: e.samples,
            view_independent,
            p,
            wo,
            r_x,
            r_theta,
            slack_x,
            demoted,
        })
    }
}

/// Whether two valid entries on one pixel agree (Figure 9): each one's
/// spatial radius covers their distance and each one's angular radius the
/// angle between their view directions (unless both are view-independent).
fn overlap(a: &Candidate, b: &Candidate) -> bool {
    let d = (a.p - b.p).length() as f64;
    let slack = a.slack_x.max(b.slack_x);
    let close = d <= a.r_x.min(b.r_x) + slack;
    if !close {
        return false;
    }
    if a.view_independent && b.view_independent {
        return true;
    }
    angle_between(a.wo, b.wo) <= a.r_theta.min(b.r_theta) + ANGLE_TOLERANCE
}

/// Folds entry `b` into `a` (same object): sample-weighted means of the
/// radiance and visibility statistics, conservative bandwidths and birth.
fn fold(a: &mut Entry, b: &Entry) {
    let (wa, wb) = (a.samples.max(1) as f32, b.samples.max(1) as f32);
    let mean = |x: f32, y: f32| (x * wa + y * wb) / (wa + wb);
    a.set_radiance((a.radiance() * wa + b.radiance() * wb) / (wa + wb));
    a.set_occlusion_ratio(mean(a.occlusion_ratio(), b.occlusion_ratio()));
    a.set_blocked(mean(a.blocked(), b.blocked()));
    let ([sa, ta, da], [sb, tb, db]) = (a.statistics(), b.statistics());
    a.set_statistics([mean(sa, sb), ta.min(tb), da.max(db)]);
    let mu = a.mu_v() * wa + b.mu_v() * wb;
    a.set_mu_v(mu);
    let (ba, bb) = (a.bandwidths(), b.bandwidths());
    a.set_bandwidths([0, 1, 2].map(|k| ba[k].max(bb[k])));
    a.birth = a.birth.min(b.birth);
    a.samples = a.samples.saturating_add(b.samples);
    a.flags |= b.flags & (MOVING | REFINED | PARTIAL);
    if a.key_light().is_none() {
        if let Some(d) = b.key_light() {
            a.set_key_light(d);
        }
    }
    if !b.is(VIEW_INDEPENDENT) {
        a.flags &= !VIEW_INDEPENDENT;
    }
}

/// Merge order within one (pixel, group): youngest first, then more samples.
fn survivor_order(a: &Candidate, b: &Candidate) -> Ordering {
    (a.pixel, a.group)
        .cmp(&(b.pixel, b.group))
        .then(b.birth.total_cmp(&a.birth))
        .then(b.samples.cmp(&a.samples))
        .then((a.prim, a.slot).cmp(&(b.prim, b.slot)))
}

/// The object-space radiance caches of every prim.
#[derive(Clone, Debug, Default)]
pub struct Cache {
    /// Indexed by prim id.
    objects: Vec<ObjectCache>,
    /// The time of the first insertion (seconds): entries store their
    /// birth after it, in f32.
    epoch: Option<f64>,
}

impl Cache {
    pub fn new() -> Cache {
        Cache::default()
    }

    /// Live entries over all prims.
    pub fn len(&self) -> usize {
        self.objects.iter().map(|o| o.live).sum()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Drops every entry and frees the memory.
    pub fn clear(&mut self) {
        self.objects.clear();
        self.epoch = None;
    }

    /// Stores `points` (world space, shaded at `time_seconds`) in their
    /// prims' object spaces at `frame`'s transforms; the prim is the low 32
    /// bits of the group (for a point seen through a mirror: the reflected
    /// object). Points of prims missing from the frame, with a singular
    /// transform or with a non-finite position or radiance are skipped.
    /// Freed slots are reused first; an object whose free slots do not
    /// suffice grows once for the whole batch, so inserting all of a frame's
    /// new points in one call grows each object at most once per frame.
    /// Returns how many were stored.
    pub fn insert(
        &mut self,
        points: &[RadiancePoint],
        frame: &FrameScene,
        time_seconds: f64,
    ) -> usize {
        let n_prims = frame.prims.len();
        let prim_of = |pt: &RadiancePoint| -> Option<usize> {
            let prim = pt.group as u32 as usize;
            (prim < n_prims && pt.p.is_finite() && pt.radiance.is_finite()).then_some(prim)
        };
        let mut counts = vec![0usize; n_prims];
        for pt in points {
            if let Some(prim) = prim_of(pt) {
                counts[prim] += 1;
            }
        }
        let mut xfs: Vec<Option<ObjectXf>> = vec![None; n_prims];
        for (prim, &count) in counts.iter().enumerate() {
            if count == 0 {
                continue;
            }
            xfs[prim] = ObjectXf::new(frame.prims[prim].world_from_object);
            if xfs[prim].is_some() {
                if self.objects.len() <= prim {
                    self.objects.resize_with(prim + 1, ObjectCache::default);
                }
                self.objects[prim].reserve(count);
            }
        }
        let moving = |prim: usize| {
            frame
                .prims
                .get(prim)
                .is_some_and(|s| !s.motion.is_static() || s.point_velocities.is_some())
        };
        // key lights live in the dome's space, where a distant lamp stays put
        let light_from_world = frame.dome.world_from_light.transpose().as_mat3();
        let mut stored = 0;
        for pt in points {
            let Some(prim) = prim_of(pt) else {
                continue;
            };
            let Some(xf) = &xfs[prim] else {
                continue;
            };
            let mirror = (pt.group >> 32) as u32;
            let mut flags = LIVE;
            if moving(prim) || (mirror != u32::MAX && moving(mirror as usize)) {
                flags |= MOVING;
            }
            if pt.view_independent {
                flags |= VIEW_INDEPENDENT;
            }
            if mirror != u32::MAX {
                flags |= MIRROR;
            }
            if pt.refined {
                flags |= REFINED;
            }
            if pt.partial {
                flags |= PARTIAL;
            }
            let epoch = *self.epoch.get_or_insert(time_seconds);
            let mut e = Entry::default();
            e.birth = (time_seconds - epoch) as f32;
            e.p = xf.point_to_object(pt.p).into();
            e.wo = oct_encode(xf.dir_to_object(pt.wo));
            e.n = oct_encode(xf.normal_to_object(pt.n));
            e.mirror = mirror;
            e.pixel = pt.pixel;
            e.samples = pt.samples.min(u16::MAX as u32) as u16;
            e.flags = flags;
            e.set_radiance(pt.radiance);
            e.set_bandwidths([pt.b_x, pt.b_theta, pt.b_t]);
            e.set_statistics([pt.sigma_v, pt.t_min, pt.density]);
            e.set_occlusion_ratio(pt.occlusion_ratio);
            e.set_lamps_seen(pt.lamps_seen);
            e.visibility = pt.visibility;
            e.set_blocked(pt.blocked);
            e.set_mu_v(xf.dir_to_object(pt.mu_v));
            e.set_key_light(light_from_world * pt.key_light);
            self.objects[prim].put(e);
            stored += 1;
        }
        stored
    }

    /// Moves every entry with its object's transform at `frame`, projects it
    /// into `camera` and validates it against what the frame has `seen`
    /// (module doc: on screen, z-test, r_x, r_theta, lifespan, occlusion
    /// ratio, in order). Failed entries are freed (one batch), entries of
    /// one group on one pixel merged, and the valid ones returned as
    /// world-space points on the pixel they land on.
    pub fn reproject<O: PixelOcclusion + ?Sized>(
        &mut self,
        frame: &FrameScene,
        camera: &Camera,
        seen: &Observed<O>,
        time_seconds: f64,
        settings: &CacheSettings,
    ) -> Reprojection {
        let Observed {
            gbuffer,
            pixel_occlusion,
            changed,
        } = *seen;
        let xfs: Vec<Option<ObjectXf>> = (0..self.objects.len())
            .map(|prim| {
                if self.objects[prim].live == 0 {
                    return None;
                }
                frame
                    .prims
                    .get(prim)
                    .and_then(|s| ObjectXf::new(s.world_from_object))
            })
            .collect();
        let validator = Validator {
            camera,
            gbuffer,
            eye: camera.position(),
            time: time_seconds - self.epoch.unwrap_or(0.0),
            epoch: self.epoch.unwrap_or(0.0),
            pixel_occlusion,
            settings,
            changed,
        };
        let tested: Vec<(Vec<Candidate>, Vec<Discard>, usize)> = self
            .objects
            .par_iter()
            .enumerate()
            .filter(|(_, o)| o.live > 0)
            .flat_map(|(prim, obj)| {
                let xf = xfs[prim];
                let validator = &validator;
                obj.slots
                    .par_chunks(CHUNK)
                    .enumerate()
                    .map(move |(c, chunk)| {
                        let (mut ok, mut bad, mut angular_skipped) = (Vec::new(), Vec::new(), 0);
                        for (j, e) in chunk.iter().enumerate() {
                            if !e.is(LIVE) {
                                continue;
                            }
                            let (prim, slot) = (prim as u32, (c * CHUNK + j) as u32);
                            let result = match &xf {
                                Some(xf) => {
                                    validator.validate(e, prim, slot, xf, &mut angular_skipped)
                                }
                                None => Err((None, DiscardReason::OffScreen)),
                            };
                            match result {
                                Ok(cand) => ok.push(cand),
                                Err((pixel, reason)) => bad.push(Discard {
                                    prim,
                                    slot,
                                    pixel,
                                    reason,
                                }),
                            }
                        }
                        (ok, bad, angular_skipped)
                    })
            })
            .collect();

        let mut out = Reprojection::default();
        let mut candidates = Vec::with_capacity(tested.iter().map(|t| t.0.len()).sum());
        for (ok, bad, angular_skipped) in tested {
            candidates.extend(ok);
            out.angular_tests_skipped += angular_skipped;
            for d in bad {
                out.discards.add(d.reason);
                if let Some(pixel) = d.pixel {
                    out.discard_map.push((pixel, d.reason));
                }
                self.objects[d.prim as usize].remove(d.slot);
            }
        }
        out.discard_map.sort_unstable();

        // merge entries of one group on one pixel (candidates of a run share a prim)
        candidates.sort_unstable_by(survivor_order);
        let mut survivors: Vec<Candidate> = Vec::with_capacity(candidates.len());
        for c in candidates {
            match survivors.last_mut() {
                Some(s) if s.pixel == c.pixel && s.group == c.group => {
                    let obj = &mut self.objects[c.prim as usize];
                    if overlap(s, &c) {
                        let other = obj.slots[c.slot as usize];
                        fold(&mut obj.slots[s.slot as usize], &other);
                        s.r_x = s.r_x.min(c.r_x);
                        s.r_theta = s.r_theta.min(c.r_theta);
                        s.view_independent &= c.view_independent;
                        s.demoted |= c.demoted;
                    }
                    obj.remove(c.slot);
                    out.merged += 1;
                }
                _ => survivors.push(c),
            }
        }
        out.demoted = survivors.iter().filter(|c| c.demoted).count();

        out.entries = survivors
            .iter()
            .map(|c| EntryRef {
                prim: c.prim,
                slot: c.slot,
                birth: c.birth,
            })
            .collect();
        let world_from_light = frame.dome.world_from_light.as_mat3();
        out.points = survivors
            .iter()
            .map(|c| {
                let xf = xfs[c.prim as usize].expect("valid entries have a transform");
                let e = &self.objects[c.prim as usize].slots[c.slot as usize];
                RadiancePoint {
                    pixel: c.pixel,
                    group: c.group,
                    p: c.p,
                    n: xf.normal_to_world(e.normal()),
                    wo: c.wo,
                    radiance: e.radiance(),
                    mu_v: if e.is(HAS_MU_V) {
                        xf.dir_to_world(e.mu_v())
                    } else {
                        Vec3::ZERO
                    },
                    sigma_v: e.statistics()[0],
                    occlusion_ratio: e.occlusion_ratio(),
                    blocked: e.blocked(),
                    t_min: e.statistics()[1],
                    b_x: e.bandwidths()[0],
                    b_theta: e.bandwidths()[1],
                    b_t: e.bandwidths()[2],
                    density: e.statistics()[2],
                    samples: e.samples as u32,
                    view_independent: e.is(VIEW_INDEPENDENT),
                    refined: e.is(REFINED) && !c.demoted,
                    partial: e.is(PARTIAL),
                    key_light: e.key_light().map_or(Vec3::ZERO, |d| world_from_light * d),
                    lamps_seen: e.lamps_seen(),
                    visibility: e.visibility,
                    probe_pixel: e.pixel,
                }
            })
            .collect();
        out
    }

    /// Frees the given entries (of this frame's reprojection, before any
    /// insertion); returns how many were live.
    pub fn evict(&mut self, entries: &[EntryRef]) -> usize {
        let mut freed = 0;
        for e in entries {
            if let Some(obj) = self.objects.get_mut(e.prim as usize) {
                if obj.slots.get(e.slot as usize).is_some_and(|s| s.is(LIVE)) {
                    obj.remove(e.slot);
                    freed += 1;
                }
            }
        }
        freed
    }

    /// Keeps the live entries within `budget_bytes` of slots: the oldest
    /// entries go first (then those with fewer samples, then by prim and
    /// slot, so that the order is deterministic), and objects whose slots
    /// are mostly free give their memory back. Returns how many entries
    /// were evicted.
    pub fn enforce_budget(&mut self, budget_bytes: usize) -> usize {
        let allowed = budget_bytes / ENTRY_BYTES;
        let live = self.len();
        let mut evicted = 0;
        if live > allowed {
            let mut order: Vec<(f64, u16, u32, u32)> = Vec::with_capacity(live);
            for (prim, o) in self.objects.iter().enumerate() {
                for (slot, e) in o.slots.iter().enumerate() {
                    if e.is(LIVE) {
                        order.push((e.birth as f64, e.samples, prim as u32, slot as u32));
                    }
                }
            }
            order.sort_unstable_by(|a, b| {
                a.0.total_cmp(&b.0)
                    .then(a.1.cmp(&b.1))
                    .then((a.2, a.3).cmp(&(b.2, b.3)))
            });
            for &(_, _, prim, slot) in &order[..live - allowed] {
                self.objects[prim as usize].remove(slot);
                evicted += 1;
            }
        }
        for o in &mut self.objects {
            o.compact();
        }
        evicted
    }

    /// Whether every live entry passes the lifespan test at `time_seconds`
    /// (always with the temporal test off): then validation does not depend
    /// on the time, and an unchanged frame validates exactly as the one
    /// before it did.
    pub fn all_alive_at(&self, time_seconds: f64, settings: &CacheSettings) -> bool {
        !settings.temporal
            || self.objects.iter().all(|o| {
                o.slots.iter().filter(|e| e.is(LIVE)).all(|e| {
                    let age = (time_seconds - self.epoch.unwrap_or(0.0) - e.birth as f64).abs();
                    age < lifespan(e.bandwidths()[2] as f64, settings.q_t)
                })
            })
    }

    /// Entries, slots and bytes, in total and per prim.
    pub fn stats(&self) -> CacheStats {
        let mut s = CacheStats::default();
        for (prim, o) in self.objects.iter().enumerate() {
            if o.slots.is_empty() {
                continue;
            }
            s.entries += o.live;
            s.capacity += o.slots.len();
            s.bytes += o.bytes();
            s.growths += o.growths;
            s.moving += o
                .slots
                .iter()
                .filter(|e| e.is(LIVE) && e.is(MOVING))
                .count();
            s.per_prim.push((prim as u32, o.live, o.bytes()));
        }
        s
    }
}
