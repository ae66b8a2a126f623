//! Radiance points (section 4): the outgoing radiance of one shading point
//! with a hemispherical sample count adapted to the environment's bandwidth
//! in the BRDF cone, the BRDF and the occlusion, plus the statistics the
//! sampling density, the reconstruction filter and the cache read.
//!
//! A point first takes N_L = 4 B^2 MIS pairs (B the environment bandwidth
//! across the cone) whose shadow rays are closest-hit queries feeding the
//! visibility statistics of eq. 4-6 (and the occluders' angular speed for
//! eq. 19); eq. 3 then adds f_V pairs where the cone is occluded, up to N_max.

use glam::{DVec3, Vec2, Vec3};

use super::batch::{direct_pairs_with, PairLane, ShadowResolve, LANES};
use super::direct_pair;
use crate::frequency::brdf_cone::MAX_CONE_SIGMA;
use crate::frequency::sample_count::{
    cone_light_bandwidth, coverage_ratio, n_light_samples, spherical_sample_count,
};
use crate::frequency::temporal::{
    combined_temporal_bandwidth, dome_rotation_bandwidth, occluded_light_bandwidth,
    occluder_temporal_bandwidth, relative_angular_speed, LightMoments,
};
use crate::frequency::{
    occluded_bandwidths, ChainInputs, ChainParams, ConeFrame, OccluderHit, VisibilityStats,
};
use crate::material::cone::{brdf_cone, BrdfCone};
use crate::material::ViewedBsdf;
use crate::math::sampler::Sampler;
use crate::shading::dimension::{AREA_JITTER, PAIR_BSDF, PAIR_LIGHT};
use crate::shading::{gbuffer, shading_frame, RayCounts, ShadingPoint, Surface, World};
use crate::trace::Ray;

/// One shaded radiance point.
#[derive(Clone, Copy, Debug, Default)]
pub struct RadiancePoint {
    /// Pixel (y * width + x) it sits on in the current frame.
    pub pixel: u32,
    /// Reconstruction group (object, and the mirror it is seen through).
    pub group: u64,
    pub p: Vec3,
    pub n: Vec3,
    /// View direction it was shaded for (towards the viewer), unit.
    pub wo: Vec3,
    /// Radiance towards `wo` times the mirror throughput, before texturing.
    pub radiance: Vec3,
    /// Mean direction towards occluders (unit; zero when nothing occludes).
    pub mu_v: Vec3,
    /// Angular spread of the occluded samples (radians; 0 when none).
    pub sigma_v: f32,
    /// Fraction of the cone's BRDF weight that is occluded (the paper's ratio).
    pub occlusion_ratio: f32,
    /// Fraction of the first batch's radiance that occluders block (how deep
    /// the shadow is): 0 when occluders only hide dark parts of the sky.
    pub blocked: f32,
    /// Eq. 6's minimum occluder distance (+inf when nothing occludes).
    pub t_min: f32,
    /// Object-space bandwidths for the cache (cycles/unit, cycles/radian).
    pub b_x: f32,
    pub b_theta: f32,
    /// Temporal bandwidth (cycles/second, eq. 19 and the dome rotation).
    pub b_t: f32,
    /// Screen density the point stands for (points per pixel).
    pub density: f32,
    /// Spherical MIS pairs it took (N_Omega).
    pub samples: u32,
    /// Whether the cone is the whole hemisphere (view-independent radiance).
    pub view_independent: bool,
    /// Shaded by the a posteriori refinement (`render::refine`): where it
    /// lands, the pixel shows it alone.
    pub refined: bool,
    /// Area sampling lost some of its pairs to other surfaces sharing the
    /// pixel: the radiance averages only the part of the pixel this surface
    /// covered, which holds only while nothing moves.
    pub partial: bool,
    /// Direction (unit, world space) most of its unoccluded light came from
    /// ([`crate::frequency::temporal::key_light`]); zero where the light is
    /// not concentrated or nothing in the shot moves.
    pub key_light: Vec3,
    /// Bit k: lamp k of [`PointContext::lamps`] was visible from the point
    /// (above its horizon and unblocked) when it was shaded.
    pub lamps_seen: u8,
    /// Bit k: direction k of the point's [`visibility_probe`] was unblocked
    /// when the cache stored it (0 before, or where no probe is kept).
    pub visibility: u16,
    /// The pixel whose probe directions `visibility` holds: where the point
    /// was shaded.
    pub probe_pixel: u32,
}

/// How occluder velocities are modelled (eq. 18's v_dot).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum MotionModel {
    /// v + omega x r: rotation included (beyond the paper).
    Rigid,
    /// The paper's linear motion: the prim's origin velocity only.
    Linear,
}

/// How many samples a radiance point takes and how it models motion.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct PointSettings {
    /// Spherical sampling budget N_max per radiance point (MIS pairs).
    pub n_max: u32,
    /// Floor on N_Omega: 4 B^2 is a quadrature rate, a Monte Carlo estimate
    /// needs a few samples even for a smooth integrand (our addition).
    pub n_min: u32,
    /// Occluder velocities for the temporal bandwidth: rigid (v + omega x r)
    /// or the paper's linear.
    pub motion: MotionModel,
}

impl Default for PointSettings {
    fn default() -> Self {
        PointSettings {
            n_max: 64,
            n_min: 8,
            motion: MotionModel::Rigid,
        }
    }
}

impl PointSettings {
    /// The first setting out of range, by its flag.
    pub fn validate(&self) -> Result<(), String> {
        if self.n_max == 0 {
            return Err("--nmax must be at least 1".into());
        }
        if self.n_min == 0 || self.n_min > self.n_max {
            return Err(format!(
                "--nmin {} must be in [1, --nmax {}]",
                self.n_min, self.n_max
            ));
        }
        Ok(())
    }
}

/// Everything a point needs besides its shading point.
pub struct PointContext<'a> {
    pub world: &'a World<'a>,
    pub camera: &'a crate::camera::Camera,
    /// Each MIS pair starts from its own jittered camera ray in the point's
    /// pixel (pairs whose ray leaves the point's group are skipped), so a
    /// point is the pixel's area average rather than its centre's value.
    pub area_sampling: bool,
    /// The refinement continues the points this frame shaded on its pixels
    /// ([`continue_point`]) rather than shading them anew.
    pub continue_points: bool,
    pub bandwidth: &'a crate::light::bandwidth::EnvBandwidth,
    pub seed: u32,
    pub frame: u32,
    pub settings: PointSettings,
    /// Whether the points' temporal statistics are wanted: something in the
    /// scene moves and a cache will test the points in later frames (eq. 19's
    /// B_t, the key light). Else no velocity work at all, and the shadow
    /// rays past the first batch are plain occlusion queries.
    pub temporal: bool,
    /// t_min used where nothing occludes (Appendix A).
    pub t_min_unoccluded: f64,
    /// Mean luminance of the environment (the scale below which a blocked
    /// contribution is no visible shadow).
    pub mean_radiance: f64,
    /// The environment's lamps (world directions, at most [`MAX_LAMPS`])
    /// whose visibility each point records ([`lamps_seen`]) for the cache's
    /// lamp probe; empty where nothing could block them differently later
    /// (no cache, or nothing moves).
    pub lamps: &'a [Vec3],
}

/// At most this many lamps are probed (the bits of
/// [`RadiancePoint::lamps_seen`] a cache entry keeps).
pub const MAX_LAMPS: usize = 4;

/// Bit k: `lamps[k]` is above the geometric horizon of `s` and nothing
/// blocks it (one shadow ray each, counted in `rays`).
pub fn lamps_seen(world: &World, s: &Surface, lamps: &[Vec3], rays: &mut RayCounts) -> u8 {
    let lamps = lamps.iter().take(MAX_LAMPS).map(|&d| Some(d));
    unblocked(world, s, lamps, rays) as u8
}

/// Bit k: direction k of `directions` (at most 16; `None` for none) is
/// above the geometric horizon of `s` and nothing blocks it. The shadow
/// rays go to the tracer together and are counted in `rays`.
fn unblocked(
    world: &World,
    s: &Surface,
    directions: impl Iterator<Item = Option<Vec3>>,
    rays: &mut RayCounts,
) -> u16 {
    const MOST: usize = 16;
    let mut probes = [Ray::new(Vec3::ZERO, Vec3::Z); MOST];
    let mut bit = [0u32; MOST];
    let mut count = 0;
    for (k, dir) in directions.take(MOST).enumerate() {
        if let Some(d) = dir.filter(|d| d.dot(s.ng) > 0.0) {
            (probes[count], bit[count]) = (s.spawn(d, f32::INFINITY), k as u32);
            count += 1;
        }
    }
    let mut blocked = [false; MOST];
    world
        .tracer()
        .occluded(&probes[..count], &mut blocked[..count]);
    rays.shadow += count as u64;
    bit[..count]
        .iter()
        .zip(&blocked)
        .filter(|(_, &b)| !b)
        .fold(0u16, |seen, (&k, _)| seen | 1 << k)
}

/// Directions of the visibility probe drawn from the environment's
/// importance ([`visibility_probe`]).
pub const PROBE_LIGHT_DIRECTIONS: u32 = 4;
/// Fewest directions of the visibility probe drawn from the BSDF: the
/// default budget's, and every Lambert entry's (its cosine lobe spans the
/// hemisphere, where an occluder that enters between the directions covers
/// a small part of the light, and the lamps it may cross have probes of
/// their own, [`lamps_seen`]).
pub const MIN_PROBE_BSDF_DIRECTIONS: u32 = 4;
/// Most directions of the visibility probe drawn from the BSDF (the
/// budget sets how many, `CacheSettings::probe_bsdf_directions`).
pub const MAX_PROBE_BSDF_DIRECTIONS: u32 = 12;
// one bit each in `RadiancePoint::visibility`
const _: () = assert!(PROBE_LIGHT_DIRECTIONS + MAX_PROBE_BSDF_DIRECTIONS <= 16);
/// The probe's sampler seed: its directions depend on the pixel alone, so
/// that the same pixel probes the same directions in every frame.
const PROBE_SEED: u32 = 0x5eed_0b5e;

/// Which of a small fixed set of directions are unblocked from `s` seen
/// from `wo`: bit k of the first [`PROBE_LIGHT_DIRECTIONS`] for samples of
/// the environment, then of the next `bsdf_directions` (at most
/// [`MAX_PROBE_BSDF_DIRECTIONS`]) for samples of the BSDF (a direction
/// below the geometric horizon counts as blocked). An occluder that enters
/// a glossy lobe between its directions goes unseen: one covering a
/// fraction f of the lobe is missed with probability (1 - f)^k over k
/// directions and changes the radiance by about f, so the largest bias
/// it leaves, f^2 (1 - f)^k at f = 2 / (k + 2), falls as 1 / k^2, and the
/// budget that lowers the points' noise raises k. The directions come from
/// a sampler seeded by `pixel` alone, stratified as a point's own samples
/// are and nested (the first k of more directions are the k), so the probe
/// of the same surface point in an unchanged scene gives the same bits in
/// every frame, and a change of bits is an occluder that moved across one
/// of the directions that carry the point's light (the cache's occlusion
/// test, `render::sparse`).
pub fn visibility_probe(
    world: &World,
    s: &Surface,
    wo: Vec3,
    pixel: u32,
    bsdf_directions: usize,
    rays: &mut RayCounts,
) -> u16 {
    const L: usize = PROBE_LIGHT_DIRECTIONS as usize;
    const B: usize = MAX_PROBE_BSDF_DIRECTIONS as usize;
    let b = bsdf_directions.min(B);
    let sampler = Sampler::new(PROBE_SEED, 0, pixel);
    let frame = shading_frame(s, wo);
    let viewed = world.bsdfs[s.material].at_view(frame.to_local(wo));
    // each set drawn in one call, bit for bit the draws one by one
    let (mut u_light, mut u_bsdf) = ([Vec2::ZERO; L], [Vec2::ZERO; B]);
    sampler.dimension_2d(PAIR_LIGHT).get_many(0, &mut u_light);
    sampler
        .dimension_2d(PAIR_BSDF)
        .get_many(0, &mut u_bsdf[..b]);
    let (mut light, mut bsdf) = ([None; L], [None; B]);
    world.env.sample_many(&u_light, &mut light);
    ViewedBsdf::sample_many(&[viewed; B][..b], &u_bsdf[..b], &mut bsdf[..b]);
    let directions = (light.iter().map(|e| e.map(|e| e.wi)))
        .chain(bsdf[..b].iter().map(|b| b.map(|b| frame.to_world(b.wi))));
    unblocked(world, s, directions, rays)
}

/// Geometry of the pixel the point is shaded for, from the G-buffer.
#[derive(Clone, Copy, Debug, Default)]
pub struct PixelGeometry {
    /// Curvature (1/unit, > 0 convex), from the screen-space estimator.
    pub curvature: f32,
    /// Seen through a mirror, the world size of the pixel on what it
    /// shows, measured from its neighbours' hits; 0 seen directly.
    pub mirror_span: f32,
    /// Density the pixel asked for.
    pub density: f32,
    /// The frame's points around the pixel (same group) saw no occluder at
    /// all (their upsampled occlusion ratio is 0); false where unknown.
    pub unoccluded_neighbourhood: bool,
    /// Floor on N_Omega beyond the settings' (a refinement point asks for
    /// the budget's full count); 0 for none.
    pub min_samples: u32,
}

/// What a point's shading skipped, for the frame's `skips` counters.
#[derive(Clone, Copy, Debug, Default)]
pub struct PointReport {
    /// The radiance came out non-finite and was zeroed.
    pub clamped: bool,
    /// Receiver and occluder velocities were evaluated (the shot moves).
    pub velocity_work: bool,
    /// The BRDF cone is Lambert's fixed hemisphere: no lobe fit, no view
    /// dependence (the environment bandwidth is still looked up once, over
    /// the hemisphere).
    pub hemisphere_cone: bool,
    /// One cosine-weighted sample under a constant environment
    /// ([`constant_environment_sample`]) instead of `n_min` MIS pairs.
    pub single_sample: bool,
}

/// The skip of a constant environment: the radiance of an unoccluded
/// Lambert surface under a constant dome L is kd L, and one cosine-weighted
/// sample returns exactly that (f cos / pdf = kd); MIS pairs (a uniform
/// sphere sample besides the cosine one) and the `n_min` floor only add
/// variance there. It is exact only without occlusion, which one ray cannot
/// prove, so it is taken where (1) the environment is constant, (2) the
/// BSDF is Lambert (a glossy lobe's f cos / pdf varies with the sample:
/// one sample is not exact), (3) the shading normal is the geometric one
/// (else part of the cosine lobe falls below the surface), (4) the frame's
/// points around the pixel saw no occluder and (5) the sample's own shadow
/// ray is unoccluded. Anything else returns `None` and the point takes its
/// usual samples. Where a small occluder hides between the neighbours, the
/// error is bounded by the share of the hemisphere it covers.
pub fn constant_environment_sample(
    ctx: &PointContext,
    sp: &ShadingPoint,
    unoccluded_neighbourhood: bool,
    u: glam::Vec2,
    rays: &mut RayCounts,
) -> Option<Vec3> {
    let s = &sp.surface;
    let bsdf = &ctx.world.bsdfs[s.material];
    // a constant map, or an image whose texels are all equal (zero bandwidth)
    if !(ctx.bandwidth.is_zero()
        && unoccluded_neighbourhood
        && matches!(bsdf, crate::material::Bsdf::Lambert(_))
        && s.ns.dot(s.ng).abs() >= 1.0 - 1e-5)
    {
        return None;
    }
    let frame = shading_frame(s, sp.wo);
    let bs = bsdf.sample(frame.to_local(sp.wo), u)?;
    let wi = frame.to_world(bs.wi);
    if bs.pdf <= 0.0 || wi.dot(s.ng) <= 0.0 {
        return None;
    }
    rays.shadow += 1;
    if ctx.world.occluded(&s.spawn(wi, f32::INFINITY)) {
        return None;
    }
    Some(bs.f * ctx.world.env.eval(wi) * (bs.wi.z / bs.pdf) * sp.throughput)
}

/// Environment bandwidth B_L (cycles/radian) over a cone.
pub fn light_bandwidth(ctx: &PointContext, cone: &BrdfCone) -> f64 {
    light_bandwidth_widened(ctx, cone, 0.0)
}

/// B_L over the BRDF cone widened by `extra` radians of half angle.
fn light_bandwidth_widened(ctx: &PointContext, cone: &BrdfCone, extra: f32) -> f64 {
    if ctx.bandwidth.is_zero() {
        return 0.0;
    }
    let local = ctx.world.env.light_from_world() * cone.mu;
    let half_angle = (3.0 * cone.sigma + extra.max(0.0)).min(std::f32::consts::FRAC_PI_2);
    ctx.bandwidth.query(local, half_angle) as f64
}

/// How far the BRDF cone's axis swings over the pixel an area-sampled point
/// averages (radians, half the pixel each way): its MIS pairs start from
/// hits all over the pixel, whose normals turn by the curvature times the
/// surface distance the pixel spans (foreshortened), and a reflection turns
/// twice as far. Without it B_L is read at the centre's cone only, and a
/// point whose centre cone sees a smooth sky (few pairs) can catch a lamp
/// from a sub-pixel hit with too few pairs to average it.
fn footprint_swing(ctx: &PointContext, sp: &ShadingPoint, cos_v: f32, geom: &PixelGeometry) -> f32 {
    if !ctx.area_sampling || geom.curvature == 0.0 {
        return 0.0;
    }
    // through a curved mirror the pixel covers more than its path's length
    // says: its neighbours' hits tell how much
    let span = (sp.pixel_footprint(ctx.camera, cos_v) as f32).max(geom.mirror_span);
    let swing = geom.curvature.abs() * span; // 2 x (normal turn over half the pixel)
    if swing.is_finite() {
        swing
    } else {
        std::f32::consts::FRAC_PI_2
    }
}

fn velocity(ctx: &PointContext, prim: u32, p: Vec3) -> DVec3 {
    let Some(frame) = &ctx.world.frame else {
        return DVec3::ZERO;
    };
    let m = &frame.prims[prim as usize].motion;
    match ctx.settings.motion {
        MotionModel::Rigid => m.velocity_at(p.as_dvec3()),
        MotionModel::Linear => m.linear,
    }
}

/// Angular velocity of the lighting as seen from a receiver on `prim`, in
/// the receiver's object space (where its cache entry lives): the dome's
/// rotation minus the receiver's own (radians / second). A spinning object
/// carries its entries with it while the distant light stays put, so its
/// shading changes as if the dome turned the other way (Egan et al. 2009
/// applied to the receiver; beyond the paper). The paper's linear motion
/// model has no angular velocity, so there only the dome counts.
fn lighting_rotation(ctx: &PointContext, prim: u32) -> DVec3 {
    let Some(frame) = &ctx.world.frame else {
        return DVec3::ZERO;
    };
    let receiver = match ctx.settings.motion {
        MotionModel::Rigid if ctx.temporal => frame.prims[prim as usize].motion.angular,
        _ => DVec3::ZERO,
    };
    frame.dome.angular_velocity - receiver
}

/// The MIS pairs of a radiance point's pixel: pair i starts from the
/// pixel's centre, or with area sampling from the hit of the pixel's i-th
/// jittered camera ray where it stays on the point's surface (its group and
/// material). A point's radiance is read before the texture and with its
/// own material's BSDF: a pixel across a material seam of one object
/// averages each side in a point of its own (`render::coverage`), so a
/// point that took the other side's pairs would count them twice, with
/// the wrong BSDF. The sequence is
/// the pixel's, so a point with more pairs takes the same first ones.
struct PixelPairs<'a> {
    ctx: &'a PointContext<'a>,
    sp: &'a ShadingPoint,
    sampler: Sampler,
    corner: glam::Vec2,
}

impl<'a> PixelPairs<'a> {
    fn new(ctx: &'a PointContext<'a>, sp: &'a ShadingPoint, pixel: u32) -> PixelPairs<'a> {
        let w = ctx.camera.width;
        PixelPairs {
            ctx,
            sp,
            sampler: Sampler::new(ctx.seed, ctx.frame, pixel),
            corner: glam::Vec2::new((pixel as usize % w) as f32, (pixel as usize / w) as f32),
        }
    }

    /// The shading point of each pair of `range` into `out` (None: its
    /// jittered camera ray left the point's surface), the camera rays
    /// traced as packets.
    fn subpoints(
        &self,
        range: std::ops::Range<u32>,
        rays: &mut RayCounts,
        out: &mut [Option<ShadingPoint>],
    ) {
        if !self.ctx.area_sampling {
            out.fill(Some(*self.sp));
            return;
        }
        let n = out.len();
        let mut rasters = [Vec2::ZERO; LANES];
        self.sampler
            .dimension_2d(AREA_JITTER)
            .get_many(range.start, &mut rasters[..n]);
        for r in &mut rasters[..n] {
            *r += self.corner;
        }
        gbuffer::shading_points(self.ctx.world, self.ctx.camera, &rasters[..n], rays, out);
        let key = self.sp.surface_key();
        for o in out.iter_mut() {
            *o = o.filter(|h| h.surface_key() == key);
        }
    }

    /// Pairs `range` of the point, added to `acc` in order (each times its
    /// subpoint's throughput), their shadow rays answered by `resolve` a
    /// batch at a time: `direct_pair_with` of each at its subpoint, bit for
    /// bit (`integrate::batch`).
    fn add_pairs(
        &self,
        range: std::ops::Range<u32>,
        rays: &mut RayCounts,
        acc: &mut PairSum,
        resolve: &mut ShadowResolve,
    ) {
        let world = self.ctx.world;
        let mut lanes: smallvec::SmallVec<[PairLane; LANES]> = smallvec::SmallVec::new();
        let mut throughput = [Vec3::ZERO; LANES];
        let mut out = [Vec3::ZERO; LANES];
        let mut subs = [None; LANES];
        let (light_dim, bsdf_dim) = (
            self.sampler.dimension_2d(PAIR_LIGHT),
            self.sampler.dimension_2d(PAIR_BSDF),
        );
        let (mut u_light, mut u_bsdf) = ([Vec2::ZERO; LANES], [Vec2::ZERO; LANES]);
        let mut start = range.start;
        while start < range.end {
            let end = range.end.min(start + LANES as u32);
            let n = (end - start) as usize;
            lanes.clear();
            self.subpoints(start..end, rays, &mut subs[..n]);
            light_dim.get_many(start, &mut u_light[..n]);
            bsdf_dim.get_many(start, &mut u_bsdf[..n]);
            for (k, sub) in subs[..n].iter().enumerate() {
                let Some(sub) = sub else {
                    acc.skipped += 1;
                    continue;
                };
                throughput[lanes.len()] = sub.throughput;
                lanes.push(PairLane {
                    surface: sub.surface,
                    frame: shading_frame(&sub.surface, sub.wo),
                    bsdf: &world.bsdfs[sub.surface.material],
                    wo: sub.wo,
                    u_light: u_light[k],
                    u_bsdf: u_bsdf[k],
                });
            }
            let out = &mut out[..lanes.len()];
            direct_pairs_with(world, &lanes, rays, out, resolve);
            for (l, t) in out.iter().zip(&throughput) {
                acc.sum += *l * *t;
                acc.taken += 1;
            }
            start = end;
        }
    }
}

/// A point's running sum of pairs, and how many it took and skipped (their
/// jittered camera ray left the point's surface).
#[derive(Default)]
struct PairSum {
    sum: Vec3,
    taken: u32,
    skipped: u32,
}

/// Closest hits of a batch of shadow rays.
fn closest_hits(ctx: &PointContext, shadow: &[Ray]) -> [Option<crate::trace::Hit>; 2 * LANES] {
    let mut hits = [None; 2 * LANES];
    ctx.world
        .tracer()
        .intersect(shadow, &mut hits[..shadow.len()]);
    hits
}

/// The weight of an occluded shadow ray in eq. 19's statistics: its BSDF
/// pdf, kept above zero so that an occluder only light samples meet (at
/// the lobe's edge) still sets B_t.
fn motion_weight(pdf_bsdf: f32) -> f64 {
    (pdf_bsdf as f64).max(f64::MIN_POSITIVE)
}

/// The occluder a closest-hit shadow ray from `s` found, with its angular
/// speed seen from `s` (moving at `receiver_velocity`) times the bandwidth
/// `b` it slides across (eq. 18, [`occluded_light_bandwidth`]).
fn occluder_hit(
    ctx: &PointContext,
    s: &Surface,
    receiver_velocity: DVec3,
    b: f64,
    ray: &Ray,
    hit: &Option<crate::trace::Hit>,
) -> Option<OccluderHit> {
    hit.map(|h| {
        let offset = ray.dir * h.t;
        let speed = if ctx.temporal {
            let q = ray.org + offset;
            relative_angular_speed(
                q.as_dvec3(),
                velocity(ctx, h.instance, q),
                s.p.as_dvec3(),
                receiver_velocity,
            )
        } else {
            0.0
        };
        OccluderHit {
            point: offset.as_dvec3(),
            angular_speed_times_b: occluder_temporal_bandwidth(speed, b),
        }
    })
}

/// Shades one radiance point at `sp` for pixel `pixel`; the report says
/// whether its radiance came out non-finite and was zeroed (a clamp the
/// stats count) and which work it skipped.
pub fn shade_point(
    ctx: &PointContext,
    sp: &ShadingPoint,
    pixel: u32,
    geom: PixelGeometry,
    rays: &mut RayCounts,
) -> (RadiancePoint, PointReport) {
    let world = ctx.world;
    let s = &sp.surface;
    let bsdf = &world.bsdfs[s.material];
    let frame = shading_frame(s, sp.wo);
    let cone = brdf_cone(bsdf, frame.n, sp.wo);
    let b_l = light_bandwidth(ctx, &cone);
    let sigma = cone.sigma as f64;
    // the sample count follows the light over the whole pixel the point
    // averages; the frequency chain (and so the cache) keeps the centre's
    let swing = footprint_swing(ctx, sp, frame.n.dot(sp.wo).abs(), &geom);
    let b_l_pixel = light_bandwidth_widened(ctx, &cone, swing).max(b_l);
    let n_l = n_light_samples(cone_light_bandwidth(b_l_pixel, sigma), ctx.settings.n_max).value;
    let pairs = PixelPairs::new(ctx, sp, pixel);
    let sampler = &pairs.sampler;
    let cone_frame = ConeFrame::from_axis(cone.mu.as_dvec3());
    let mut stats = VisibilityStats::new(cone_frame);
    let receiver_velocity = if ctx.temporal {
        velocity(ctx, s.prim, s.p)
    } else {
        DVec3::ZERO
    };
    let cos_cone = (3.0 * sigma).min(std::f64::consts::FRAC_PI_2).cos() as f32;
    let mut sum = Vec3::ZERO;
    let (mut energy, mut energy_blocked) = (0.0f64, 0.0f64);
    // the key light's moments over the unoccluded shadow rays of both
    // batches (only a moving shot has occluders that can arrive)
    let mut light = LightMoments::default();

    let single = constant_environment_sample(
        ctx,
        sp,
        geom.unoccluded_neighbourhood,
        sampler.get_2d(0, PAIR_BSDF),
        rays,
    );
    let mut taken = 0u32;
    if let Some(l) = single {
        sum = l;
        energy = crate::math::luminance(l) as f64;
        taken = 1;
    }
    // eq. 4-6 read the BRDF cone only
    let in_cone = |ray: &Ray| -> bool {
        ray.dir.dot(cone.mu) >= cos_cone - 1e-6 || cone.sigma as f64 >= MAX_CONE_SIGMA
    };
    let b_occluded = occluded_light_bandwidth(b_l, sigma);
    let occluder_of = |ray: &Ray, hit: &Option<crate::trace::Hit>| {
        occluder_hit(ctx, s, receiver_velocity, b_occluded, ray, hit)
    };
    // eq. 19 over every sample, both batches: a thin moving occluder that the
    // first N_L samples miss but the remaining ones hit darkens the point, so
    // its lifespan must know it (else it stays, a dark dot, after the
    // occluder has moved on). Beyond the paper, outside the BRDF cone too: a
    // light sample that finds an occluder blocking a lamp at the lobe's edge
    // darkens the point as much ([`motion_weight`]); empty on a static
    // shot, whose B_t is 0
    let mut motion = VisibilityStats::new(cone_frame);

    // first batch: closest-hit shadow rays that feed eq. 4-6 (and eq. 19)
    let first_batch = if single.is_some() { 0 } else { n_l };
    let mut acc = PairSum {
        sum,
        taken,
        skipped: 0,
    };
    pairs.add_pairs(
        0..first_batch,
        rays,
        &mut acc,
        &mut |shadow, terms, blocked| {
            let hits = closest_hits(ctx, shadow);
            for (((ray, t), hit), b) in shadow.iter().zip(terms).zip(&hits).zip(blocked) {
                energy += t.contribution as f64;
                if hit.is_some() {
                    energy_blocked += t.contribution as f64;
                } else if ctx.temporal {
                    light.add(ray.dir.as_dvec3(), t.contribution as f64);
                }
                let occluder = occluder_of(ray, hit);
                if in_cone(ray) {
                    stats.add(t.pdf_bsdf as f64, occluder);
                }
                if ctx.temporal {
                    motion.add(motion_weight(t.pdf_bsdf), occluder);
                }
                *b = hit.is_some();
            }
        },
    );
    let first_pairs = acc.taken.max(1);
    let occlusion = stats.finish();
    let coverage = occlusion
        .as_ref()
        .map(|o| coverage_ratio(o.angular_spread, sigma));
    let n_omega = if single.is_some() {
        1
    } else {
        spherical_sample_count(n_l, coverage, ctx.settings.n_max)
            .max(n_l)
            .max(ctx.settings.n_min)
            .max(geom.min_samples)
    };

    // remaining samples: the same estimator, with plain occlusion queries on
    // a static shot and closest hits feeding eq. 19 on an animated one
    let rest = if single.is_some() { 0..0 } else { n_l..n_omega };
    if ctx.temporal {
        pairs.add_pairs(rest, rays, &mut acc, &mut |shadow, terms, blocked| {
            let hits = closest_hits(ctx, shadow);
            for (((ray, t), hit), b) in shadow.iter().zip(terms).zip(&hits).zip(blocked) {
                motion.add(motion_weight(t.pdf_bsdf), occluder_of(ray, hit));
                if hit.is_none() {
                    light.add(ray.dir.as_dvec3(), t.contribution as f64);
                }
                *b = hit.is_some();
            }
        });
    } else {
        pairs.add_pairs(rest, rays, &mut acc, &mut |shadow, _, blocked| {
            world.tracer().occluded(shadow, blocked)
        });
    }
    let PairSum {
        mut sum,
        mut taken,
        skipped,
    } = acc;
    if taken == 0 {
        // every jittered ray left the surface: fall back to the centre
        let (ul, ub) = (sampler.get_2d(0, PAIR_LIGHT), sampler.get_2d(0, PAIR_BSDF));
        sum = direct_pair(world, s, &frame, bsdf, sp.wo, ul, ub, rays) * sp.throughput;
        taken = 1;
    }
    let radiance = sum / taken as f32;

    let (mu_v, sigma_v, ratio, t_min) = match &occlusion {
        Some(o) => {
            let m = cone_frame.tangent * o.mu_o.x
                + cone_frame.binormal * o.mu_o.y
                + cone_frame.axis * o.mu_o.z;
            (
                m.normalize_or_zero().as_vec3(),
                o.angular_spread as f32,
                o.occlusion_ratio as f32,
                o.t_min.value,
            )
        }
        None => (Vec3::ZERO, 0.0, 0.0, f64::INFINITY),
    };
    let b_occ = motion.finish().map_or(0.0, |o| o.temporal_bandwidth());
    let b_dome = dome_rotation_bandwidth(lighting_rotation(ctx, s.prim), b_l);
    let chain = ChainParams::new(ChainInputs {
        light_bandwidth: b_l,
        cos_theta_i: frame.n.dot(cone.mu).abs() as f64,
        cos_theta_v: frame.n.dot(sp.wo).abs() as f64,
        curvature: geom.curvature as f64,
        eye_distance: sp.distance as f64,
        t_min: if t_min.is_finite() {
            t_min
        } else {
            ctx.t_min_unoccluded
        },
        bandlimit: cone.bandlimit as f64,
    })
    .value;
    let bw = occluded_bandwidths(&chain);
    let clamped = !radiance.is_finite();
    let point = RadiancePoint {
        pixel,
        group: sp.group(),
        p: s.p,
        n: s.ns,
        wo: sp.wo,
        radiance: if clamped { Vec3::ZERO } else { radiance },
        mu_v,
        sigma_v,
        occlusion_ratio: ratio,
        // relative to the point's light, but never to less than the
        // environment's mean radiance: blocking light that is dark anyway
        // makes no visible shadow
        blocked: (energy_blocked
            / energy
                .max(ctx.mean_radiance * first_pairs as f64)
                .max(1e-30)) as f32,
        t_min: t_min as f32,
        b_x: bw.spatial as f32,
        b_theta: bw.angular as f32,
        b_t: combined_temporal_bandwidth(b_occ, b_dome) as f32,
        density: geom.density,
        samples: n_omega,
        view_independent: cone.is_hemisphere(),
        refined: false,
        partial: skipped > 0,
        key_light: light.key_light().map_or(Vec3::ZERO, |d| d.as_vec3()),
        lamps_seen: lamps_seen(world, s, ctx.lamps, rays),
        visibility: 0,
        probe_pixel: pixel,
    };
    let report = PointReport {
        clamped,
        velocity_work: ctx.temporal,
        hemisphere_cone: matches!(bsdf, crate::material::Bsdf::Lambert(_)),
        single_sample: single.is_some(),
    };
    (point, report)
}
/// `existing`, a point this frame shaded at `sp` for `pixel`, continued to
/// `n_target` pairs: a fresh point with `n_target` pairs takes the same
/// first pairs of the pixel's sequence ([`PixelPairs`]), so only pairs
/// `existing.samples..n_target` are traced and added to its sum. The first
/// batch's statistics, and so the bandwidths, stay the existing point's;
/// the new pairs' moving occluders raise its B_t (eq. 19 over them) where
/// they are faster. None where the existing sum is not known: an
/// area-sampled point that lost pairs to another surface (its radiance
/// averages the pairs it kept), a single-sample one, or a point of another
/// pixel or group.
pub fn continue_point(
    ctx: &PointContext,
    sp: &ShadingPoint,
    pixel: u32,
    existing: &RadiancePoint,
    n_target: u32,
    rays: &mut RayCounts,
) -> Option<RadiancePoint> {
    let first = existing.samples;
    let continuable = !existing.partial
        && first > 1
        && existing.pixel == pixel
        && existing.group == sp.group()
        && existing.radiance.is_finite();
    if !continuable {
        return None;
    }
    if first >= n_target {
        return Some(*existing);
    }
    let world = ctx.world;
    let s = &sp.surface;
    let pairs = PixelPairs::new(ctx, sp, pixel);
    let frame = shading_frame(s, sp.wo);
    let cone = brdf_cone(&world.bsdfs[s.material], frame.n, sp.wo);
    let mut motion = VisibilityStats::new(ConeFrame::from_axis(cone.mu.as_dvec3()));
    let (b_occluded, receiver_velocity) = if ctx.temporal {
        let b_l = light_bandwidth(ctx, &cone);
        (
            occluded_light_bandwidth(b_l, cone.sigma as f64),
            velocity(ctx, s.prim, s.p),
        )
    } else {
        (0.0, DVec3::ZERO)
    };
    let mut acc = PairSum::default();
    if ctx.temporal {
        pairs.add_pairs(
            first..n_target,
            rays,
            &mut acc,
            &mut |shadow, terms, blocked| {
                let hits = closest_hits(ctx, shadow);
                for (((ray, t), hit), b) in shadow.iter().zip(terms).zip(&hits).zip(blocked) {
                    let occluder = occluder_hit(ctx, s, receiver_velocity, b_occluded, ray, hit);
                    motion.add(motion_weight(t.pdf_bsdf), occluder);
                    *b = hit.is_some();
                }
            },
        );
    } else {
        pairs.add_pairs(
            first..n_target,
            rays,
            &mut acc,
            &mut |shadow, _, blocked| world.tracer().occluded(shadow, blocked),
        );
    }
    let (sum, taken) = (acc.sum, acc.taken);
    let radiance = (existing.radiance * first as f32 + sum) / (first + taken) as f32;
    let b_occ = motion.finish().map_or(0.0, |o| o.temporal_bandwidth()) as f32;
    Some(RadiancePoint {
        radiance: if radiance.is_finite() {
            radiance
        } else {
            existing.radiance
        },
        b_t: existing.b_t.max(b_occ),
        samples: n_target,
        partial: taken < n_target - first,
        ..*existing
    })
}
