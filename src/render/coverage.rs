//! Coverage at boundaries (our addition to section 6): a pixel that straddles
//! a silhouette, a material seam or the horizon shows several surfaces, and
//! the sky, in proportions; `mis` (and the reference) average them over the
//! pixel, while the reconstruction gives every pixel the surface of its
//! centre. Boundary pixels are resolved from jittered sub-pixel camera rays
//! instead: each ray reads the environment it sees, or the radiance of the
//! surface it hits times that surface's texture.
//!
//! Where that radiance comes from, per surface (group and material) of a
//! boundary pixel:
//! - the pixel's own surface: its reconstruction;
//! - a view-independent (Lambert) surface shown by a neighbouring pixel
//!   centre: that neighbour's reconstruction (one pixel away, the same
//!   approximation the filter makes);
//! - any other surface: a radiance point of its own, shaded on the pixel
//!   with the rays of that surface ([`plan`]). Glossy radiance can change
//!   completely within a pixel near a silhouette (killeroo's knot: a
//!   neighbour's highlight read by the rays beside it put 1-5 into pixels
//!   whose reference is 0.15-0.25), so it is never carried over.
//!
//! Measured on frame 1 of the fixtures at 240x135 before this existed:
//! boundary pixels were 6-7% of the image and carried 44-57% of the squared
//! display error against the reference.
//!
//! Owns: finding boundary pixels in the G-buffer, tracing their sub-pixel
//! rays (once per G-buffer), which surfaces need a point of their own, and
//! the resolve after reconstruction. Does not own shading (the caller shades
//! the planned points) nor the reconstruction.

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use crate::camera::Camera;
use crate::integrate::{shading_frame, RayCounts};
use crate::material::cone::brdf_cone;
use crate::math::sampler::Sampler;

use super::gbuffer::{self, GBuffer, GPixel, ShadingPoint};
use super::world::World;

/// What a camera ray ends on, for telling surfaces apart: the filter's
/// (group, material) of its shading point, or None for the environment.
pub type Key = Option<(u64, usize)>;

/// The key of a G-buffer entry.
pub fn key(px: &GPixel) -> Key {
    px.shading.map(|sp| (sp.group(), sp.surface.material))
}

/// One sub-pixel camera ray of a boundary pixel.
#[derive(Clone, Copy, Debug)]
struct SubSample {
    key: Key,
    /// The environment radiance it sees (key None), or the texture factor
    /// of the surface it hits.
    value: Vec3,
    /// The surface it hits and whether its radiance is view-independent.
    shading: Option<ShadingPoint>,
    view_independent: bool,
}

/// Sub-pixel rays of every boundary pixel (compressed rows: the samples of
/// `pixels[k]` are `samples[start[k]..start[k + 1]]`).
#[derive(Clone, Debug, Default)]
pub struct Coverage {
    pixels: Vec<u32>,
    start: Vec<u32>,
    samples: Vec<SubSample>,
}

impl Coverage {
    /// Number of boundary pixels.
    pub fn pixel_count(&self) -> usize {
        self.pixels.len()
    }

    fn samples_of(&self, k: usize) -> &[SubSample] {
        &self.samples[self.start[k] as usize..self.start[k + 1] as usize]
    }
}

/// Pixels whose 3x3 neighbourhood shows more than one key. Two environment
/// pixels never make a boundary: the G-buffer already averages the
/// environment over the pixel.
pub fn boundary_pixels(gb: &GBuffer) -> Vec<usize> {
    let (w, h) = (gb.width, gb.height);
    (0..w * h)
        .into_par_iter()
        .filter(|&i| {
            let (x, y) = (i % w, i / w);
            let own = key(&gb.pixels[i]);
            (y.saturating_sub(1)..(y + 2).min(h))
                .any(|yy| (x.saturating_sub(1)..(x + 2).min(w)).any(|xx| key(gb.at(xx, yy)) != own))
        })
        .collect()
}

/// Whether the radiance of the surface at `sp` is the same from every view
/// (its BRDF cone is the whole hemisphere: Lambert).
fn view_independent(world: &World, sp: &ShadingPoint) -> bool {
    let bsdf = &world.bsdfs[sp.surface.material];
    let frame = shading_frame(&sp.surface, sp.wo);
    brdf_cone(bsdf, frame.n, sp.wo).is_hemisphere()
}

/// Traces `count` jittered camera rays through each of `pixels` (sorted), at
/// the sub-pixel positions the pixel's texture average and its radiance
/// point's area samples use.
pub fn trace(
    world: &World,
    camera: &Camera,
    pixels: &[usize],
    count: u32,
    seed: u32,
    frame: u32,
    rays: &mut RayCounts,
) -> Coverage {
    let w = camera.width;
    let traced: Vec<(Vec<SubSample>, RayCounts)> = pixels
        .par_iter()
        .map(|&i| {
            let mut r = RayCounts::default();
            let sampler = Sampler::new(seed, frame, i as u32);
            let corner = Vec2::new((i % w) as f32, (i / w) as f32);
            let subs = (0..count.max(1))
                .map(|k| {
                    let dimension = super::adaptive::TEXTURE_JITTER_DIMENSION;
                    let raster = corner + sampler.get_2d(k, dimension);
                    let px = gbuffer::pixel(world, camera, raster, &mut r);
                    SubSample {
                        key: key(&px),
                        value: px
                            .shading
                            .map_or(px.direct, |sp| world.texture(&sp.surface)),
                        shading: px.shading,
                        view_independent: px.shading.is_none_or(|sp| view_independent(world, &sp)),
                    }
                })
                .collect();
            (subs, r)
        })
        .collect();
    let mut cov = Coverage {
        pixels: pixels.iter().map(|&i| i as u32).collect(),
        start: vec![0],
        samples: Vec::new(),
    };
    for (subs, r) in traced {
        rays.add(&r);
        cov.samples.extend(subs);
        cov.start.push(cov.samples.len() as u32);
    }
    cov
}

/// A surface of a boundary pixel that needs a radiance point of its own.
#[derive(Clone, Copy, Debug)]
pub struct EdgePoint {
    /// The boundary pixel (y * width + x).
    pub pixel: usize,
    /// Its shading point: the first sub-pixel ray that hit the surface.
    pub shading: ShadingPoint,
    /// The nearest pixel whose centre shows the same surface, if any in the
    /// 3x3 neighbourhood (for the frequency inputs of the point).
    pub near: Option<usize>,
}

/// Which surface a sub-pixel ray of pixel (x, y) reads its radiance from.
enum Source {
    Environment,
    /// The reconstruction at this pixel (the pixel's own surface, or a
    /// neighbour's view-independent one).
    Pixel(usize),
    /// A radiance point of its own, shaded on the pixel ([`plan`]).
    Own,
}

fn source(gb: &GBuffer, i: usize, s: &SubSample) -> Source {
    let (x, y) = (i % gb.width, i / gb.width);
    if s.key.is_none() {
        return Source::Environment;
    }
    if s.key == key(&gb.pixels[i]) {
        return Source::Pixel(i);
    }
    match nearest_showing(gb, x, y, s.key) {
        Some(j) if s.view_independent => Source::Pixel(j),
        _ => Source::Own,
    }
}

/// The surfaces of boundary pixels that need a point of their own: for
/// boundary pixel k, `points[first[k]..first[k + 1]]`, one per surface in
/// the order its first sub-pixel ray appears.
#[derive(Clone, Debug, Default)]
pub struct Plan {
    pub points: Vec<EdgePoint>,
    first: Vec<usize>,
}

/// The surfaces of each boundary pixel that read no reconstruction, each
/// the first time one of its sub-pixel rays appears.
fn own_surfaces<'a>(cov: &'a Coverage, gb: &'a GBuffer, k: usize) -> Vec<&'a SubSample> {
    let i = cov.pixels[k] as usize;
    let mut out: Vec<&SubSample> = Vec::new();
    for s in cov.samples_of(k) {
        if matches!(source(gb, i, s), Source::Own) && out.iter().all(|o| o.key != s.key) {
            out.push(s);
        }
    }
    out
}

/// Plans the points of their own that boundary pixels need.
pub fn plan(cov: &Coverage, gb: &GBuffer) -> Plan {
    let mut plan = Plan::default();
    for k in 0..cov.pixels.len() {
        plan.first.push(plan.points.len());
        let i = cov.pixels[k] as usize;
        let (x, y) = (i % gb.width, i / gb.width);
        for s in own_surfaces(cov, gb, k) {
            plan.points.push(EdgePoint {
                pixel: i,
                shading: s
                    .shading
                    .expect("a sub-pixel ray with a key has a shading point"),
                near: nearest_showing(gb, x, y, s.key),
            });
        }
    }
    plan.first.push(plan.points.len());
    plan
}

/// Replaces each boundary pixel of `rgb` by the mean of its sub-pixel rays:
/// the environment a ray sees, or its surface's radiance (see the module
/// doc; `radiance` is the untextured reconstruction per pixel, `own` the
/// radiance of the plan's points, in its order) times its texture.
pub fn resolve(
    cov: &Coverage,
    gb: &GBuffer,
    plan: &Plan,
    radiance: &[Vec3],
    own: &[Vec3],
    rgb: &mut [Vec3],
) {
    let resolved: Vec<Vec3> = (0..cov.pixels.len())
        .into_par_iter()
        .map(|k| {
            let i = cov.pixels[k] as usize;
            let mine = &plan.points[plan.first[k]..plan.first[k + 1]];
            let subs = cov.samples_of(k);
            let mut sum = Vec3::ZERO;
            for s in subs {
                sum += match source(gb, i, s) {
                    Source::Environment => s.value,
                    Source::Pixel(j) => radiance[j] * s.value,
                    Source::Own => {
                        let slot = mine
                            .iter()
                            .position(|e| {
                                Some((e.shading.group(), e.shading.surface.material)) == s.key
                            })
                            .expect("the plan holds every surface of its own");
                        own[plan.first[k] + slot] * s.value
                    }
                };
            }
            sum / subs.len().max(1) as f32
        })
        .collect();
    for (k, v) in resolved.into_iter().enumerate() {
        if v.is_finite() {
            rgb[cov.pixels[k] as usize] = v;
        }
    }
}

/// The pixel of the 3x3 neighbourhood of (x, y) nearest to it whose centre
/// shows `key` (the pixel itself, then its edge neighbours, then corners).
fn nearest_showing(gb: &GBuffer, x: usize, y: usize, wanted: Key) -> Option<usize> {
    const ORDER: [(i64, i64); 9] = [
        (0, 0),
        (1, 0),
        (-1, 0),
        (0, 1),
        (0, -1),
        (1, 1),
        (-1, 1),
        (1, -1),
        (-1, -1),
    ];
    ORDER.iter().find_map(|&(dx, dy)| {
        let (xx, yy) = (x as i64 + dx, y as i64 + dy);
        if xx < 0 || yy < 0 || xx >= gb.width as i64 || yy >= gb.height as i64 {
            return None;
        }
        let j = yy as usize * gb.width + xx as usize;
        (key(&gb.pixels[j]) == wanted).then_some(j)
    })
}
