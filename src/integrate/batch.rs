//! Eq. 1 for many samples at once: the same estimator as
//! [`direct_pair`](super::direct_pair) and [`shade`](super::shade), bit for
//! bit, computed in stages over a batch of samples instead of one sample
//! after another.
//!
//! Stages let a batch's rays go to the tracer together, as 16-wide packets:
//! the samples of one pixel start from nearly the same point towards
//! nearly the same lamps, so their rays are coherent, and Embree traverses
//! a coherent packet for much less than its rays one by one (a helico
//! frame's tracing fell by a third, docs/performance.md). They are also
//! where vectorised kernels will go: each stage runs one step (the
//! environment samples, the BSDF samples, the MIS terms) over every lane.
//! Each sample's arithmetic is exactly the one-at-a-time estimator's, and
//! its terms are added in the same order, so images do not change.

use glam::{Vec2, Vec3};
use smallvec::SmallVec;

use super::{
    bsdf_direction, bsdf_term_lit, light_direction, light_term_reflected, mirror_ray, shade,
    PairTerm, SampleStream, StreamDimensions, STREAM_DRAWN,
};
use crate::light::envmap::EnvSample;
use crate::material::{Bsdf, BsdfSample, ViewedBsdf};
use crate::math::frame::Frame;
use crate::math::luminance;
use crate::shading::{shading_frame, RayCounts, Surface, World};
use crate::trace::Ray;

/// Most samples a stage runs over at once: four 16-wide packets of rays.
pub const LANES: usize = 64;

impl StreamDimensions {
    /// Appends to `out` the streams of samples `start..start + n` (`n <=
    /// LANES`), their leading dimensions drawn together.
    pub fn push_streams<'a>(
        &'a self,
        start: u32,
        n: usize,
        out: &mut impl Extend<SampleStream<'a>>,
    ) {
        let mut drawn = [[Vec2::ZERO; LANES]; STREAM_DRAWN];
        for (d, values) in self.first.iter().zip(&mut drawn) {
            d.get_many(start, &mut values[..n]);
        }
        out.extend((0..n).map(|k| SampleStream {
            dims: self,
            index: start.wrapping_add(k as u32),
            dim: 0,
            drawn: std::array::from_fn(|d| drawn[d][k]),
        }));
    }
}

/// One MIS pair to estimate: where, with which BSDF, and its two uniforms.
#[derive(Clone, Copy)]
pub struct PairLane<'w> {
    pub surface: Surface,
    pub frame: Frame,
    pub bsdf: &'w Bsdf,
    /// Towards the viewer, world space.
    pub wo: Vec3,
    pub u_light: Vec2,
    pub u_bsdf: Vec2,
}

/// What a shadow ray of a pair stands for, beside the ray itself.
#[derive(Clone, Copy, Default)]
pub struct ShadowTerm {
    /// The BSDF's pdf of the ray's direction.
    pub pdf_bsdf: f32,
    /// The luminance the term adds if the ray is unoccluded.
    pub contribution: f32,
}

/// Answers a batch of shadow rays: `blocked[j]` for `rays[j]`, in order
/// (the statistics of the sparse modes are gathered here, ray by ray).
pub type ShadowResolve<'a> = dyn FnMut(&[Ray], &[ShadowTerm], &mut [bool]) + 'a;

/// The pairs' estimates of eq. 1 into `out` (`out.len() == lanes.len() <=
/// LANES`): `direct_pair` of each, bit for bit, the shadow rays traced as
/// occlusion packets.
pub fn direct_pairs(world: &World, lanes: &[PairLane], rays: &mut RayCounts, out: &mut [Vec3]) {
    direct_pairs_with(world, lanes, rays, out, &mut |shadow, _, blocked| {
        world.tracer().occluded(shadow, blocked)
    })
}

/// [`direct_pairs`] with the shadow rays answered by `resolve`:
/// `direct_pair_with` of each pair, bit for bit, `resolve` seeing the rays
/// in the order `direct_pair_with` passes them to its `occluded`.
pub fn direct_pairs_with(
    world: &World,
    lanes: &[PairLane],
    rays: &mut RayCounts,
    out: &mut [Vec3],
    resolve: &mut ShadowResolve,
) {
    assert!(lanes.len() <= LANES && lanes.len() == out.len());
    let n = lanes.len();
    let viewed: SmallVec<[ViewedBsdf; LANES]> = lanes
        .iter()
        .map(|l| l.bsdf.at_view(l.frame.to_local(l.wo)))
        .collect();

    let mut u_light = [Vec2::ZERO; LANES];
    for (u, l) in u_light.iter_mut().zip(lanes) {
        *u = l.u_light;
    }
    let mut light_samples: [Option<EnvSample>; LANES] = [None; LANES];
    world
        .env
        .sample_many(&u_light[..n], &mut light_samples[..n]);
    let mut u_bsdf = [Vec2::ZERO; LANES];
    for (u, l) in u_bsdf.iter_mut().zip(lanes) {
        *u = l.u_bsdf;
    }
    let mut scattered: [Option<BsdfSample>; LANES] = [None; LANES];
    ViewedBsdf::sample_many(&viewed[..n], &u_bsdf[..n], &mut scattered[..n]);
    // the environment along the BSDF samples that can reflect it, looked
    // up together
    let mut toward = [None; LANES];
    let (mut lit_dirs, mut lit_of) = ([Vec3::ZERO; LANES], [0usize; LANES]);
    let mut lit = 0;
    for k in 0..n {
        let l = &lanes[k];
        let wi = scattered[k].and_then(|bs| bsdf_direction(&l.surface, &l.frame, &bs));
        toward[k] = wi;
        if let Some(wi) = wi {
            (lit_dirs[lit], lit_of[k]) = (wi, lit);
            lit += 1;
        }
    }
    let mut lookups = [(Vec3::ZERO, 0.0f32); LANES];
    world
        .env
        .eval_and_pdf_many(&lit_dirs[..lit], &mut lookups[..lit]);
    // the BSDF along the environment samples above both horizons,
    // evaluated together (along the normal where there is none, unread)
    let mut light_dirs = [None; LANES];
    let mut towards_light = [Vec3::Z; LANES];
    for k in 0..n {
        let l = &lanes[k];
        let wi_l = light_samples[k].and_then(|e| light_direction(&l.surface, &l.frame, &e));
        light_dirs[k] = wi_l;
        towards_light[k] = wi_l.unwrap_or(Vec3::Z);
    }
    let mut reflected = [(Vec3::ZERO, 0.0f32); LANES];
    ViewedBsdf::eval_and_pdf_many(&viewed, &towards_light[..n], &mut reflected[..n]);
    // the terms in the order the one-at-a-time estimator traces and adds
    // them: each lane's light term, then its BSDF term
    let mut terms: [[Option<PairTerm>; 2]; LANES] = [[None, None]; LANES];
    for k in 0..n {
        terms[k] = [
            light_samples[k]
                .zip(light_dirs[k])
                .and_then(|(e, wi_l)| light_term_reflected(&e, wi_l, reflected[k])),
            scattered[k]
                .zip(toward[k])
                .and_then(|(bs, wi)| bsdf_term_lit(&bs, wi, lookups[lit_of[k]])),
        ];
    }
    let mut shadow = [Ray::new(Vec3::ZERO, Vec3::ZERO); 2 * LANES];
    let mut shadow_terms = [ShadowTerm::default(); 2 * LANES];
    let mut count = 0;
    for (k, t) in terms[..n].iter().enumerate() {
        for t in t.iter().flatten() {
            shadow[count] = lanes[k].surface.spawn(t.wi, f32::INFINITY);
            shadow_terms[count] = ShadowTerm {
                pdf_bsdf: t.pdf_bsdf,
                contribution: luminance(t.value),
            };
            count += 1;
        }
    }
    let mut blocked = [false; 2 * LANES];
    resolve(
        &shadow[..count],
        &shadow_terms[..count],
        &mut blocked[..count],
    );
    rays.shadow += count as u64;
    let mut next = 0;
    for (o, t) in out.iter_mut().zip(&terms[..n]) {
        let mut l = Vec3::ZERO;
        for t in t.iter().flatten() {
            if !blocked[next] {
                l += t.value;
            }
            next += 1;
        }
        *o = l;
    }
}

/// What a batch of camera samples of one pixel returns.
pub struct CameraSamples {
    /// The radiance of each sample (environment where the ray escapes,
    /// texture applied).
    pub radiance: [Vec3; LANES],
    /// The surface each camera ray hit, if any.
    pub hits: [Option<Surface>; LANES],
}

/// The radiance along each of `camera` (at most [`LANES`] rays) with one
/// MIS pair per surface and mirrors followed: [`shade`](super::shade) of
/// each hit, or the environment, bit for bit. `streams` are the samples'
/// dimensions, past the camera jitter.
pub fn camera_samples(
    world: &World,
    camera: &[Ray],
    streams: &mut [SampleStream],
    rays: &mut RayCounts,
) -> CameraSamples {
    let n = camera.len();
    assert!(n <= LANES && streams.len() == n);
    let mut hits = [None; LANES];
    world.intersect_many(camera, &mut hits[..n]);
    rays.camera += n as u64;
    let mut out = CameraSamples {
        radiance: [Vec3::ZERO; LANES],
        hits,
    };
    let mut lanes: SmallVec<[PairLane; LANES]> = SmallVec::new();
    let mut lane_of = [0usize; LANES];
    // what multiplies a lane's direct light after it: the texture of the
    // surface it shades, then, seen in a mirror, the mirror's weight
    let mut seen_in_mirror = [None; LANES];
    let mut tex = [Vec3::ONE; LANES];
    // lanes whose first hit is a mirror: lane, reflected direction, weight
    let mut mirrored = [(0usize, Vec3::ZERO, Vec3::ZERO); LANES];
    let mut n_mirrored = 0;
    let mut mirror_rays = [Ray::new(Vec3::ZERO, Vec3::ZERO); LANES];
    // the environment along the rays that escape, looked up together
    let (mut escaped, mut escaped_dirs, mut n_escaped) = ([0usize; LANES], [Vec3::ZERO; LANES], 0);
    for k in 0..n {
        let ray = &camera[k];
        let Some(s) = hits[k] else {
            (escaped[n_escaped], escaped_dirs[n_escaped]) = (k, ray.dir);
            n_escaped += 1;
            continue;
        };
        let wo = -ray.dir;
        let bsdf = &world.bsdfs[s.material];
        tex[k] = world.texture(&s);
        if let Bsdf::Mirror(_) = bsdf {
            // the first bounce's rays are traced together below
            if let Some((ray, wi, weight)) = mirror_ray(&s, wo, bsdf) {
                rays.mirror += 1;
                (mirror_rays[n_mirrored], mirrored[n_mirrored]) = (ray, (k, wi, weight));
                n_mirrored += 1;
            }
            continue;
        }
        let (u_light, u_bsdf) = (streams[k].next_2d(), streams[k].next_2d());
        lane_of[lanes.len()] = k;
        lanes.push(PairLane {
            surface: s,
            frame: shading_frame(&s, wo),
            bsdf,
            wo,
            u_light,
            u_bsdf,
        });
    }
    let mut seen = [None; LANES];
    world.intersect_many(&mirror_rays[..n_mirrored], &mut seen[..n_mirrored]);
    // (the mirrors' escaped rays join the camera's, after them)
    let mut escaped_weights = [(Vec3::ONE, Vec3::ONE); LANES];
    for (&(k, wi, weight), hit) in mirrored[..n_mirrored].iter().zip(seen) {
        let Some(h) = hit else {
            (escaped[n_escaped], escaped_dirs[n_escaped]) = (k, wi);
            escaped_weights[n_escaped] = (weight, tex[k]);
            n_escaped += 1;
            continue;
        };
        let bsdf = &world.bsdfs[h.material];
        if let Bsdf::Mirror(_) = bsdf {
            let incoming = shade(world, &h, -wi, &mut streams[k], 1, rays);
            out.radiance[k] = incoming * weight * tex[k];
            continue;
        }
        let (u_light, u_bsdf) = (streams[k].next_2d(), streams[k].next_2d());
        seen_in_mirror[lanes.len()] = Some((world.texture(&h), weight));
        lane_of[lanes.len()] = k;
        lanes.push(PairLane {
            surface: h,
            frame: shading_frame(&h, -wi),
            bsdf,
            wo: -wi,
            u_light,
            u_bsdf,
        });
    }
    let mut sky = [Vec3::ZERO; LANES];
    world
        .env
        .eval_many(&escaped_dirs[..n_escaped], &mut sky[..n_escaped]);
    for j in 0..n_escaped {
        let (weight, tex) = escaped_weights[j];
        out.radiance[escaped[j]] = sky[j] * weight * tex;
    }
    let mut direct = [Vec3::ZERO; LANES];
    direct_pairs(world, &lanes, rays, &mut direct[..lanes.len()]);
    for (j, l) in direct[..lanes.len()].iter().enumerate() {
        let k = lane_of[j];
        out.radiance[k] = match seen_in_mirror[j] {
            Some((tex_seen, weight)) => *l * tex_seen * weight * tex[k],
            None => *l * tex[k],
        };
    }
    out
}
