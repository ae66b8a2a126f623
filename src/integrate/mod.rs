//! Radiance at a shading point: the direct-lighting estimator of eq. 1 with
//! multiple importance sampling (one environment sample and one BSDF sample
//! per pair, power heuristic) and Whitted-style mirror recursion.
//!
//! Textures are not applied here: like the paper (eq. 20) a diffuse texture
//! multiplies the reflected radiance after shading, in every mode, so that
//! `mis` and the reconstructed modes render the same image.

pub mod batch;
pub mod point;

use glam::{Vec2, Vec3};

use crate::light::envmap::EnvSample;
use crate::material::{Bsdf, BsdfSample, ViewedBsdf};
use crate::math::frame::Frame;
use crate::math::luminance;
use crate::math::sampler::{Dimension2D, Sampler};
use crate::shading::{shading_frame, RayCounts, Surface, World, MAX_MIRROR_DEPTH};
use crate::trace::Ray;

/// The dimensions a `mis` pixel's samples draw from, with the scrambles of
/// the first ones (the camera jitter and the first surface's pair, which
/// every sample uses) hashed once per pixel rather than once per sample.
pub struct StreamDimensions {
    sampler: Sampler,
    first: [Dimension2D; STREAM_DRAWN],
}

/// How many leading dimensions [`StreamDimensions`] hashes up front and
/// [`StreamDimensions::streams`] draws for a whole batch: the camera jitter
/// and one (light, BSDF) pair.
const STREAM_DRAWN: usize = 3;

impl StreamDimensions {
    pub fn new(sampler: Sampler) -> StreamDimensions {
        StreamDimensions {
            sampler,
            first: std::array::from_fn(|d| sampler.dimension_2d(d as u32)),
        }
    }
}

/// Successive 2D sample dimensions of one `mis` pixel sample: the camera
/// jitter, then one (light, BSDF) pair per surface along the mirror path
/// (see `shading::dimension` for the sparse modes' fixed dimensions).
pub struct SampleStream<'a> {
    dims: &'a StreamDimensions,
    index: u32,
    dim: u32,
    /// The values of the first dimensions, drawn with the batch's.
    drawn: [Vec2; STREAM_DRAWN],
}

impl<'a> SampleStream<'a> {
    pub fn next_2d(&mut self) -> Vec2 {
        let u = match self.drawn.get(self.dim as usize) {
            Some(u) => *u,
            None => self.dims.sampler.get_2d(self.index, self.dim),
        };
        self.dim += 1;
        u
    }
}

/// The power heuristic (beta = 2) weight of `a` against `b`.
pub fn power_heuristic(a: f32, b: f32) -> f32 {
    let (a2, b2) = (a * a, b * b);
    if a2 + b2 > 0.0 && a2.is_finite() {
        a2 / (a2 + b2)
    } else if a2.is_finite() {
        0.0
    } else {
        1.0
    }
}

/// One MIS pair: an environment sample `u_light` and a BSDF sample `u_bsdf`.
/// Returns the estimate of the reflected radiance and per-direction results
/// the adaptive integrator accumulates statistics from.
pub fn direct_pair(
    world: &World,
    s: &Surface,
    frame: &Frame,
    bsdf: &Bsdf,
    wo: Vec3,
    u_light: Vec2,
    u_bsdf: Vec2,
    rays: &mut RayCounts,
) -> Vec3 {
    direct_pair_with(
        world,
        s,
        frame,
        bsdf,
        wo,
        u_light,
        u_bsdf,
        rays,
        &mut |ray, _, _| world.occluded(ray),
    )
}

/// [`direct_pair`] with the shadow query supplied by the caller: `occluded`
/// gets each shadow ray, its direction's BSDF pdf and the luminance the
/// sample contributes if unoccluded (the adaptive integrator records
/// visibility statistics through it).
#[allow(clippy::too_many_arguments)]
pub fn direct_pair_with(
    world: &World,
    s: &Surface,
    frame: &Frame,
    bsdf: &Bsdf,
    wo: Vec3,
    u_light: Vec2,
    u_bsdf: Vec2,
    rays: &mut RayCounts,
    occluded: &mut dyn FnMut(&Ray, f32, f32) -> bool,
) -> Vec3 {
    let viewed = bsdf.at_view(frame.to_local(wo));
    // Both directions are drawn, and both contributions evaluated, before
    // either shadow ray is traced: the environment's table lookups miss the
    // cache, and the independent work behind them (the BSDF sample, the
    // other direction's lookups) then overlaps those misses instead of
    // waiting behind a shadow ray. The rays are traced in the same order.
    let light_sample = world.env.sample(u_light);
    let scattered = viewed.sample(u_bsdf);
    let light = light_sample.and_then(|e| light_term(s, frame, &viewed, &e));
    let scattered = scattered.and_then(|bs| bsdf_term(world, s, frame, &bs));
    let mut l = Vec3::ZERO;
    for t in [light, scattered].into_iter().flatten() {
        rays.shadow += 1;
        if !occluded(
            &s.spawn(t.wi, f32::INFINITY),
            t.pdf_bsdf,
            luminance(t.value),
        ) {
            l += t.value;
        }
    }
    l
}

/// One MIS-weighted sample of eq. 1, before its shadow ray.
#[derive(Clone, Copy)]
struct PairTerm {
    /// World direction of the shadow ray.
    wi: Vec3,
    /// The BSDF's pdf of `wi` (what the adaptive statistics record).
    pdf_bsdf: f32,
    /// f L cos / pdf times the power-heuristic weight, if unoccluded.
    value: Vec3,
}

/// The environment sample's term, once it is above both horizons and the
/// BSDF reflects it.
fn light_term(s: &Surface, frame: &Frame, bsdf: &ViewedBsdf, e: &EnvSample) -> Option<PairTerm> {
    let wi_l = light_direction(s, frame, e)?;
    light_term_reflected(e, wi_l, bsdf.eval_and_pdf(wi_l))
}

/// The environment sample's local direction, where its term can be
/// nonzero: above both horizons.
fn light_direction(s: &Surface, frame: &Frame, e: &EnvSample) -> Option<Vec3> {
    let wi_l = frame.to_local(e.wi);
    (e.wi.dot(s.ng) > 0.0 && wi_l.z > 0.0).then_some(wi_l)
}

/// The environment sample's term along local `wi_l` ([`light_direction`]),
/// given the BSDF's value and pdf there.
fn light_term_reflected(e: &EnvSample, wi_l: Vec3, (f, pdf_bsdf): (Vec3, f32)) -> Option<PairTerm> {
    if f == Vec3::ZERO || e.radiance == Vec3::ZERO {
        return None;
    }
    let value = f * e.radiance * (wi_l.z * power_heuristic(e.pdf, pdf_bsdf) / e.pdf);
    Some(PairTerm {
        wi: e.wi,
        pdf_bsdf,
        value,
    })
}

/// The BSDF sample's term (none for a delta lobe, which MIS cannot weigh).
fn bsdf_term(world: &World, s: &Surface, frame: &Frame, bs: &BsdfSample) -> Option<PairTerm> {
    let wi = bsdf_direction(s, frame, bs)?;
    bsdf_term_lit(bs, wi, world.env.eval_and_pdf(wi))
}

/// The BSDF sample's world direction, where its term can be nonzero: not a
/// delta lobe, reflected above both horizons.
fn bsdf_direction(s: &Surface, frame: &Frame, bs: &BsdfSample) -> Option<Vec3> {
    if !(!bs.delta && bs.pdf > 0.0 && bs.wi.z > 0.0 && bs.f != Vec3::ZERO) {
        return None;
    }
    let wi = frame.to_world(bs.wi);
    // (a NaN dot product is below the horizon too)
    (wi.dot(s.ng) > 0.0).then_some(wi)
}

/// The BSDF sample's term along `wi` ([`bsdf_direction`]), given the
/// environment's radiance and pdf there.
fn bsdf_term_lit(bs: &BsdfSample, wi: Vec3, (radiance, pdf_env): (Vec3, f32)) -> Option<PairTerm> {
    if radiance == Vec3::ZERO {
        return None;
    }
    let value = bs.f * radiance * (bs.wi.z * power_heuristic(bs.pdf, pdf_env) / bs.pdf);
    Some(PairTerm {
        wi,
        pdf_bsdf: bs.pdf,
        value,
    })
}

/// Radiance leaving surface `s` towards `wo` (unit, pointing away from the
/// surface), with one MIS pair per call and mirrors followed, textures applied.
pub fn shade(
    world: &World,
    s: &Surface,
    wo: Vec3,
    stream: &mut SampleStream,
    depth: u32,
    rays: &mut RayCounts,
) -> Vec3 {
    let bsdf = &world.bsdfs[s.material];
    let tex = world.texture(s);
    match bsdf {
        Bsdf::Mirror(_) => mirror(world, s, wo, bsdf, stream, depth, rays) * tex,
        _ => {
            let frame = shading_frame(s, wo);
            let (ul, ub) = (stream.next_2d(), stream.next_2d());
            direct_pair(world, s, &frame, bsdf, wo, ul, ub, rays) * tex
        }
    }
}

/// A perfect mirror: the reflected ray's radiance times the mirror's
/// reflectance; the environment where it escapes.
pub fn mirror(
    world: &World,
    s: &Surface,
    wo: Vec3,
    bsdf: &Bsdf,
    stream: &mut SampleStream,
    depth: u32,
    rays: &mut RayCounts,
) -> Vec3 {
    if depth >= MAX_MIRROR_DEPTH {
        return Vec3::ZERO;
    }
    let Some((ray, wi, weight)) = mirror_ray(s, wo, bsdf) else {
        return Vec3::ZERO;
    };
    rays.mirror += 1;
    let incoming = match world.intersect(&ray) {
        Some(hit) => shade(world, &hit, -wi, stream, depth + 1, rays),
        None => world.env.eval(wi),
    };
    incoming * weight
}

/// The ray a perfect mirror at `s` reflects `wo` into, its direction and
/// the mirror's weight; `None` where the reflection leaves the surface.
pub fn mirror_ray(s: &Surface, wo: Vec3, bsdf: &Bsdf) -> Option<(Ray, Vec3, Vec3)> {
    let frame = shading_frame(s, wo);
    let bs = bsdf.sample(frame.to_local(wo), Vec2::ZERO)?;
    let wi = frame.to_world(bs.wi);
    (wi.dot(s.ng) > 0.0).then(|| (s.spawn(wi, f32::INFINITY), wi, bs.weight()))
}
