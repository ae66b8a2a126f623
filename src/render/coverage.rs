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
//!   centre, unless the pixel's own surface stands on it or the surface is
//!   seen in a mirror: that neighbour's reconstruction (one pixel away, the
//!   same approximation the filter makes; through a curved mirror one pixel
//!   further is another place on what it reflects);
//! - any other surface: a radiance point of its own, shaded on the pixel
//!   with the rays of that surface ([`Coverage::points`]). Glossy radiance
//!   can change completely within a pixel near a silhouette (a neighbour's
//!   highlight is not this pixel's), and so can a Lambert surface's light
//!   next to an object standing on it, in the contact shadow it casts
//!   ([`in_contact`]): neither is carried over.
//!
//! `tests/coverage.rs` measures what it buys on the silhouettes
//! (docs/method.md has the numbers).
//!
//! Owns: finding boundary pixels in the G-buffer, tracing their sub-pixel
//! rays and deciding where each reads its radiance (once per G-buffer), and
//! the resolve after reconstruction. Does not own shading (the caller shades
//! the points of their own) nor the reconstruction.

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use crate::camera::Camera;
use crate::material::cone::brdf_cone;
use crate::math::luminance;
use crate::math::sampler::Sampler;
use crate::shading::dimension::AREA_JITTER;
use crate::shading::gbuffer::{ENV_RELATIVE_ERROR, ENV_SPP_GROWTH};
use crate::shading::{gbuffer, shading_frame, GBuffer, GPixel, RayCounts, ShadingPoint, World};

/// What a camera ray ends on, for telling surfaces apart: the filter's
/// (group, material) of its shading point, or None for the environment.
pub type Key = Option<(u64, usize)>;

/// The key of a G-buffer entry.
pub fn key(px: &GPixel) -> Key {
    px.shading.map(|sp| sp.surface_key())
}

/// One sub-pixel camera ray of a boundary pixel, and where its radiance
/// comes from (decided once, when it is traced: the G-buffer fixes it).
#[derive(Clone, Copy, Debug)]
struct SubSample {
    /// The environment radiance it sees, or the texture factor of the
    /// surface it hits.
    value: Vec3,
    read: Read,
}

/// Where a sub-pixel ray reads its radiance.
#[derive(Clone, Copy, Debug)]
enum Read {
    /// The environment (already in `value`).
    Environment,
    /// The reconstruction at this pixel (the ray's pixel for its own
    /// surface, a neighbour for a view-independent one).
    Pixel(u32),
    /// A radiance point of its own: index into [`Coverage::points`].
    Own(u32),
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

/// Sub-pixel rays of every boundary pixel (compressed rows: the samples of
/// `pixels[k]` are `samples[start[k]..start[k + 1]]`) and the points of
/// their own the pixels need, one per surface and pixel.
#[derive(Clone, Debug, Default)]
pub struct Coverage {
    pixels: Vec<u32>,
    start: Vec<u32>,
    samples: Vec<SubSample>,
    pub points: Vec<EdgePoint>,
}

impl Coverage {
    /// Number of boundary pixels.
    pub fn pixel_count(&self) -> usize {
        self.pixels.len()
    }

    fn samples_of(&self, k: usize) -> &[SubSample] {
        &self.samples[self.start[k] as usize..self.start[k + 1] as usize]
    }

    /// Boundary pixel `i`'s sub-pixel rays and points of its own, the
    /// points numbered from 0 as [`trace`] numbers a pixel's before it
    /// appends them (`None` where `i` is no boundary pixel). A pixel's
    /// points are contiguous, each made by one of its rays.
    fn pixel_entry(&self, i: usize) -> Option<(Vec<SubSample>, Vec<EdgePoint>)> {
        let k = self.pixels.binary_search(&(i as u32)).ok()?;
        let subs = self.samples_of(k);
        let own = |s: &SubSample| match s.read {
            Read::Own(j) => Some(j),
            _ => None,
        };
        let (Some(first), Some(last)) = (
            subs.iter().filter_map(own).min(),
            subs.iter().filter_map(own).max(),
        ) else {
            return Some((subs.to_vec(), Vec::new()));
        };
        let local = subs
            .iter()
            .map(|s| match s.read {
                Read::Own(j) => SubSample {
                    read: Read::Own(j - first),
                    ..*s
                },
                _ => *s,
            })
            .collect();
        Some((local, self.points[first as usize..=last as usize].to_vec()))
    }
}

/// An earlier frame's boundary pixels under the same camera and
/// environment, and the pixels whose sub-pixel rays would find the same
/// surfaces again (`keep`: no changed prim reaches their 3x3 neighbourhood,
/// which decides where each ray reads, and none showed a mirror).
#[derive(Clone, Copy)]
pub struct KeptCoverage<'a> {
    pub coverage: &'a Coverage,
    pub keep: &'a [bool],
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

/// Within this many of its pixel footprints, a surface standing on another
/// one darkens it within the pixel (a contact shadow).
pub const CONTACT_FOOTPRINTS: f64 = 4.0;

/// Whether `centre`, the surface a boundary pixel's centre shows, stands on
/// `other`, a surface one of the pixel's rays hit: above its tangent plane
/// (by more than a hundredth of a footprint, so that a material seam on
/// one plane is no contact) and within [`CONTACT_FOOTPRINTS`] of the
/// pixel's footprint there. Its contact shadow then darkens `other` within
/// the pixel (killeroo's ground beside the metal strip is 4x darker there
/// than one pixel further), so a neighbour's light is not this pixel's.
fn in_contact(camera: &Camera, centre: &ShadingPoint, other: &ShadingPoint) -> bool {
    let s = &other.surface;
    let n = if s.ns.dot(other.wo) < 0.0 {
        -s.ns
    } else {
        s.ns
    };
    let footprint = other.pixel_footprint(camera, n.dot(other.wo).abs());
    let d = (centre.surface.p - s.p).as_dvec3();
    let height = d.dot(n.as_dvec3());
    height > 0.01 * footprint && d.length() < CONTACT_FOOTPRINTS * footprint
}

/// How many sub-pixel rays a boundary pixel takes.
#[derive(Clone, Copy, Debug)]
pub struct SubPixelRays {
    /// Rays every boundary pixel takes (the sparse modes' `--spp`).
    pub count: u32,
    /// Luminance above which the environment a sub-pixel ray sees (directly
    /// or in a mirror) is a bright feature, a lamp: [`BRIGHT_FEATURE`]
    /// times the environment's mean luminance.
    pub bright: f32,
    pub seed: u32,
    pub frame: u32,
}

/// A sub-pixel ray that sees environment this many times brighter than the
/// environment's mean sees a lamp (or the sun). The sky near the horizon,
/// whose radiance is about the mean, never is one.
pub const BRIGHT_FEATURE: f32 = 8.0;

/// Traces jittered camera rays through each of `pixels` (sorted), at the
/// sub-pixel positions the pixel's texture average and its radiance point's
/// area samples use, and decides where each reads its radiance: the sky;
/// the pixel's own reconstruction; a neighbour's for a view-independent
/// surface a neighbouring centre shows, seen directly, that the pixel's own
/// surface does not stand on; else a point of its own, one per surface of
/// the pixel (see the module doc).
///
/// A pixel takes `sub_rays.count` rays, and more, doubling up to `count` x
/// [`ENV_SPP_GROWTH`] as the environment pixels do, while it sees a bright
/// feature ([`SubPixelRays::bright`]) and the environment's share of its
/// mean is uncertain: a lamp's edge, or a lamp a curved mirror shrinks to a
/// few pixels, covers a fraction of the pixel that 16 rays estimate to
/// about 12 %, and those few pixels would otherwise hold most of the image's
/// linear error (beyond the paper).
///
/// With `kept`, a pixel it keeps that was a boundary pixel then takes its
/// rays from there: with the same seed they are the same rays, bit for
/// bit, untraced.
pub fn trace(
    world: &World,
    camera: &Camera,
    gb: &GBuffer,
    pixels: &[usize],
    sub_rays: SubPixelRays,
    kept: Option<KeptCoverage>,
    rays: &mut RayCounts,
) -> Coverage {
    let w = camera.width;
    let count = sub_rays.count.max(1);
    let traced: Vec<(Vec<SubSample>, Vec<EdgePoint>, RayCounts)> = pixels
        .par_iter()
        .map(|&i| {
            let earlier = kept
                .filter(|k| k.keep[i])
                .and_then(|k| k.coverage.pixel_entry(i));
            if let Some((subs, own)) = earlier {
                return (subs, own, RayCounts::default());
            }
            let mut r = RayCounts::default();
            let sampler = Sampler::new(sub_rays.seed, sub_rays.frame, i as u32);
            let jitter = sampler.dimension_2d(AREA_JITTER);
            let corner = Vec2::new((i % w) as f32, (i / w) as f32);
            let (x, y) = (i % w, i / w);
            let centre = key(&gb.pixels[i]);
            let centre_point = gb.pixels[i].shading;
            let mut own: Vec<(Key, EdgePoint)> = Vec::new();
            let mut sub_sample = |k: u32, r: &mut RayCounts| {
                let raster = corner + jitter.get(k);
                let px = gbuffer::pixel(world, camera, raster, r);
                let Some(sp) = px.shading else {
                    return SubSample {
                        value: px.direct,
                        read: Read::Environment,
                    };
                };
                let value = world.texture(&sp.surface);
                let surface = key(&px);
                if surface == centre {
                    return SubSample {
                        value,
                        read: Read::Pixel(i as u32),
                    };
                }
                let near = nearest_showing(gb, x, y, surface);
                let read = match near {
                    Some(j)
                        if sp.via_mirror.is_none()
                            && view_independent(world, &sp)
                            && !centre_point.is_some_and(|c| in_contact(camera, &c, &sp)) =>
                    {
                        Read::Pixel(j as u32)
                    }
                    _ => {
                        let slot =
                            own.iter()
                                .position(|(k, _)| *k == surface)
                                .unwrap_or_else(|| {
                                    own.push((
                                        surface,
                                        EdgePoint {
                                            pixel: i,
                                            shading: sp,
                                            near,
                                        },
                                    ));
                                    own.len() - 1
                                });
                        Read::Own(slot as u32)
                    }
                };
                SubSample { value, read }
            };
            let mut subs: Vec<SubSample> = Vec::with_capacity(count as usize);
            let mut target = count;
            loop {
                for k in subs.len() as u32..target {
                    subs.push(sub_sample(k, &mut r));
                }
                if target >= count * ENV_SPP_GROWTH
                    || !bright_share_uncertain(&subs, sub_rays.bright)
                {
                    break;
                }
                target *= 2;
            }
            (subs, own.into_iter().map(|(_, e)| e).collect(), r)
        })
        .collect();
    let mut cov = Coverage {
        pixels: pixels.iter().map(|&i| i as u32).collect(),
        start: vec![0],
        ..Coverage::default()
    };
    for (subs, own, r) in traced {
        rays.add(&r);
        // the pixel's own-point slots become indices into `points`
        let base = cov.points.len() as u32;
        cov.samples.extend(subs.into_iter().map(|s| match s.read {
            Read::Own(slot) => SubSample {
                read: Read::Own(base + slot),
                ..s
            },
            _ => s,
        }));
        cov.points.extend(own);
        cov.start.push(cov.samples.len() as u32);
    }
    cov
}

/// Whether `subs` see a bright feature (environment luminance above
/// `bright`) whose share of the pixel's mean is uncertain: the standard
/// error of the mean of the rays' environment luminance (0 for a ray on a
/// surface, whose radiance the bright feature dwarfs) is above
/// [`ENV_RELATIVE_ERROR`] of that mean.
fn bright_share_uncertain(subs: &[SubSample], bright: f32) -> bool {
    let environment = subs.iter().map(|s| match s.read {
        Read::Environment => luminance(s.value) as f64,
        _ => 0.0,
    });
    let (mut sum, mut sum_sq, mut brightest) = (0.0f64, 0.0f64, 0.0f64);
    for l in environment {
        sum += l;
        sum_sq += l * l;
        brightest = brightest.max(l);
    }
    let n = subs.len() as f64;
    let sees_bright = brightest > bright as f64;
    if !sees_bright || n < 2.0 {
        return false;
    }
    let mean = sum / n;
    let standard_error = ((sum_sq / n - mean * mean).max(0.0) / n).sqrt();
    standard_error > ENV_RELATIVE_ERROR as f64 * mean
}

/// Replaces each boundary pixel of `rgb` by the mean of its sub-pixel rays:
/// the environment a ray sees, or its surface's radiance times its texture
/// (`radiance`: the untextured reconstruction per pixel; `own`: the radiance
/// of [`Coverage::points`], in order).
pub fn resolve(cov: &Coverage, radiance: &[Vec3], own: &[Vec3], rgb: &mut [Vec3]) {
    let resolved: Vec<Vec3> = (0..cov.pixels.len())
        .into_par_iter()
        .map(|k| {
            let subs = cov.samples_of(k);
            let sum: Vec3 = subs
                .iter()
                .map(|s| match s.read {
                    Read::Environment => s.value,
                    Read::Pixel(j) => radiance[j as usize] * s.value,
                    Read::Own(e) => own[e as usize] * s.value,
                })
                .sum();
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
    gbuffer::NEIGHBOURHOOD_3X3.iter().find_map(|&(dx, dy)| {
        let (xx, yy) = (x as i64 + dx, y as i64 + dy);
        if xx < 0 || yy < 0 || xx >= gb.width as i64 || yy >= gb.height as i64 {
            return None;
        }
        let j = yy as usize * gb.width + xx as usize;
        (key(&gb.pixels[j]) == wanted).then_some(j)
    })
}
