//! One frame of the sparse modes (Algorithm 1): G-buffer, initial uniform
//! radiance points, upsampled visibility statistics, the screen-space
//! bandwidth B_S and its pixel density, rejection sampling of new points
//! where the density is not yet covered (by the initial points and, in
//! `cached` mode, by the points reused from the cache), and cross-bilateral
//! reconstruction. Without a cache this is the Durand et al. 2005-style
//! `adaptive` baseline.

use std::time::Instant;

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use super::params::RenderParams;
use super::stats::{CacheFrameStats, SkipStats, SparseStats};
use crate::cache::{Cache, CacheSettings};
use crate::camera::Camera;
use crate::frequency::{occluded_bandwidths, pixel_density, ChainInputs, ChainParams};
use crate::integrate::point::{
    light_bandwidth, shade_point, PixelGeometry, PointContext, PointReport, RadiancePoint,
};
use crate::material::cone::brdf_cone;
use crate::math::sampler::Sampler;
use crate::reconstruct::{reconstruct, Filter, PixelFeatures, PointGrid};
use crate::sampling::{covered_density, initial_pixels, rejection_sample};
use crate::shading::dimension::AREA_JITTER;
use crate::shading::{gbuffer, shading_frame, GBuffer, RayCounts, ShadingPoint, World};

use super::coverage::{self, Coverage};
use super::refine::refine;

/// The cache's part of a frame: the cache, its validity settings, the time
/// (seconds) and whether nothing changed since the previous frame.
pub struct CacheStep<'c> {
    pub cache: &'c mut Cache,
    pub settings: CacheSettings,
    pub time: f64,
    pub unchanged: bool,
}

/// What a sparse frame produces.
#[derive(Clone)]
pub struct SparseFrame {
    pub rgb: Vec<Vec3>,
    pub gbuffer: GBuffer,
    pub density: Vec<f32>,
    pub b_s: Vec<f32>,
    /// Spherical sample count at pixels holding a new point (0 elsewhere).
    pub samples: Vec<f32>,
    /// 1 where a new point was shaded, 2 where a reused point sits, 0 elsewhere.
    pub mask: Vec<f32>,
    /// Discard reason code (`DiscardReason::code`, 0 none) where a cached point landed and failed.
    pub discard: Vec<f32>,
    /// Newly shaded points (the cache inserts them).
    pub new_points: Vec<RadiancePoint>,
    pub rays: RayCounts,
    pub stats: SparseStats,
    /// The per-point and per-pixel counters of the frame's `skips`.
    pub skips: SkipStats,
    /// The visibility statistics upsampled to every pixel (an unchanged
    /// frame keeps them, with the density, from the frame before).
    upsampled: Vec<Upsampled>,
    /// The per-pixel inputs read off the G-buffer (kept with it).
    info: Vec<PixelInfo>,
    /// Boundary pixels' sub-pixel rays, and the radiance of their points
    /// of their own (kept with the G-buffer too: an unchanged frame would
    /// shade them again bit for bit).
    coverage: Coverage,
    edge_radiance: Vec<Vec3>,
}

impl SparseFrame {
    /// An unchanged `cached` frame that shaded nothing and left the cache
    /// as it found it (no discard, no merge, no insertion): the next
    /// unchanged frame would compute everything it did again, bit for bit,
    /// except the environment pixels' jitter (see [`reuse_unchanged`]).
    pub fn is_quiet(&self) -> bool {
        let s = &self.stats;
        s.points_initial + s.points_new + s.points_holes + s.points_refined == 0
            && s.cache
                .as_ref()
                .is_some_and(|c| c.unchanged_frame && c.discards.total() == 0 && c.merged == 0)
    }
}

/// Counts what a newly shaded point skipped.
fn count_point(
    skips: &mut SkipStats,
    world: &World,
    sp: &ShadingPoint,
    report: &PointReport,
    samples: u32,
) {
    if report.velocity_work {
        skips.points_with_velocity_work += 1;
    } else {
        skips.points_without_velocity_work += 1;
    }
    skips.cone_fits_skipped += report.hemisphere_cone as usize;
    skips.constant_environment_single_sample += report.single_sample as usize;
    skips.mirror_points += sp.via_mirror.is_some() as usize;
    if matches!(
        world.bsdfs[sp.surface.material],
        crate::material::Bsdf::Mirror(_)
    ) {
        skips.mirror_surface_samples += samples as u64;
    }
}

/// Newly shaded points, their rays, how many were clamped and what they skipped.
struct Shaded {
    points: Vec<RadiancePoint>,
    rays: RayCounts,
    clamped: usize,
    skips: SkipStats,
}

impl Shaded {
    /// Adds the points' rays, clamps and skips to the frame's and hands the
    /// points over.
    fn account(
        self,
        rays: &mut RayCounts,
        stats: &mut SparseStats,
        skips: &mut SkipStats,
    ) -> Vec<RadiancePoint> {
        rays.add(&self.rays);
        stats.points_clamped += self.clamped;
        skips.add_points(&self.skips);
        self.points
    }
}

/// Per-pixel frequency inputs computed once from the G-buffer.
#[derive(Clone, Copy, Default)]
struct PixelInfo {
    curvature: f32,
    texture: Vec3,
    /// World size of one pixel at the shading point (for the filter spacing).
    footprint: f32,
}

/// Screen-space curvature estimate (section 7): the largest |dn| / |dp|
/// between a pixel and its neighbours of the same group, signed positive
/// where normals diverge (convex).
fn curvature(gb: &GBuffer, x: usize, y: usize) -> f32 {
    let Some(c) = &gb.at(x, y).shading else {
        return 0.0;
    };
    let mut best = 0.0f32;
    for (dx, dy) in [(1i64, 0i64), (0, 1), (-1, 0), (0, -1)] {
        let (nx, ny) = (x as i64 + dx, y as i64 + dy);
        if nx < 0 || ny < 0 || nx >= gb.width as i64 || ny >= gb.height as i64 {
            continue;
        }
        let Some(o) = &gb.at(nx as usize, ny as usize).shading else {
            continue;
        };
        if o.group() != c.group() {
            continue;
        }
        let dp = o.surface.p - c.surface.p;
        let dn = o.surface.ns - c.surface.ns;
        let len = dp.length();
        if len > 0.0 {
            let k = dn.length() / len * dn.dot(dp).signum();
            if k.abs() > best.abs() && k.is_finite() {
                best = k;
            }
        }
    }
    best
}

/// The texture factor of a pixel (section 6: multiplied after the filter),
/// averaged over `samples` jittered camera rays that hit the pixel's group,
/// as `mis` averages texture x radiance per camera sample: the centre's
/// value alone aliases every texture edge at any budget. Untextured
/// materials cost nothing.
fn pixel_texture(
    world: &World,
    camera: &Camera,
    sp: &ShadingPoint,
    pixel: usize,
    samples: u32,
    sampler: Sampler,
    rays: &mut RayCounts,
) -> Vec3 {
    if world.textures[sp.surface.material].is_none() || samples <= 1 {
        return world.texture(&sp.surface);
    }
    let w = camera.width;
    let corner = Vec2::new((pixel % w) as f32, (pixel / w) as f32);
    let (mut sum, mut count) = (Vec3::ZERO, 0u32);
    for k in 0..samples {
        let raster = corner + sampler.get_2d(k, AREA_JITTER);
        if let Some(hit) = gbuffer::pixel(world, camera, raster, rays).shading {
            if hit.group() == sp.group() && hit.surface.material == sp.surface.material {
                sum += world.texture(&hit.surface);
                count += 1;
            }
        }
    }
    if count == 0 {
        world.texture(&sp.surface)
    } else {
        sum / count as f32
    }
}

/// Visibility statistics at a pixel, bilaterally upsampled from points.
#[derive(Clone, Copy, Default)]
struct Upsampled {
    features: PixelFeatures,
    /// Occlusion ratio around the pixel (NaN: no point near).
    occlusion: f32,
    inv_t_min: f32,
}

fn upsample(
    gb: &GBuffer,
    grid: &PointGrid,
    points: &[RadiancePoint],
    i: usize,
    radius: usize,
) -> Upsampled {
    let none = Upsampled {
        occlusion: f32::NAN,
        ..Upsampled::default()
    };
    let Some(sp) = &gb.pixels[i].shading else {
        return none;
    };
    let (x, y) = (i % gb.width, i / gb.width);
    let (mut wsum, mut mu, mut sv, mut inv_t, mut ratio) =
        (0.0f32, Vec3::ZERO, 0.0f32, 0.0f32, 0.0f32);
    // relative to the distance from the eye: the world origin is no scale
    let scale = sp.distance.max(1e-30);
    for id in grid.around(x, y, radius) {
        let p = &points[id as usize];
        if p.group != sp.group() {
            continue;
        }
        let (px, py) = (
            (p.pixel as usize % gb.width) as f32,
            (p.pixel as usize / gb.width) as f32,
        );
        let d2 = (px - x as f32).powi(2) + (py - y as f32).powi(2);
        let r = radius as f32 * 0.5;
        let w_screen = (-0.5 * d2 / (r * r)).exp();
        let w_normal = p.n.dot(sp.surface.ns).max(0.0).powi(8);
        let w_depth = (-((p.p - sp.surface.p).length() / scale * 20.0).powi(2)).exp();
        let w = w_screen * w_normal * w_depth.max(1e-3);
        wsum += w;
        mu += p.mu_v * w;
        sv += p.sigma_v * w;
        ratio += p.occlusion_ratio * w;
        // occluders that block little light barely change the radiance:
        // they count in proportion to the share of light they block
        inv_t += if p.t_min.is_finite() && p.t_min > 0.0 {
            w * p.blocked / p.t_min
        } else {
            0.0
        };
    }
    if wsum <= 0.0 {
        return none;
    }
    Upsampled {
        occlusion: ratio / wsum,
        features: PixelFeatures {
            mu_v: (mu / wsum).normalize_or_zero(),
            sigma_v: sv / wsum,
            spacing: 0.0,
        },
        inv_t_min: inv_t / wsum,
    }
}

/// The screen-space bandwidth B_S (eq. 7-8) of a pixel's shading point.
fn screen_bandwidth(ctx: &PointContext, sp: &ShadingPoint, curvature: f32, t_min: f64) -> f64 {
    let s = &sp.surface;
    let bsdf = &ctx.world.bsdfs[s.material];
    let frame = shading_frame(s, sp.wo);
    let cone = brdf_cone(bsdf, frame.n, sp.wo);
    let chain = ChainParams::new(ChainInputs {
        light_bandwidth: light_bandwidth(ctx, &cone),
        cos_theta_i: frame.n.dot(cone.mu).abs() as f64,
        cos_theta_v: frame.n.dot(sp.wo).abs() as f64,
        curvature: curvature as f64,
        eye_distance: sp.distance as f64,
        t_min,
        bandlimit: cone.bandlimit as f64,
    })
    .value;
    occluded_bandwidths(&chain).screen
}

/// Shades a point at each of `pixels` (those with a shading point).
/// `up`: the frame's upsampled statistics, where known (not for the
/// initial points, which measure them).
fn shade_pixels(
    ctx: &PointContext,
    gb: &GBuffer,
    pixels: &[usize],
    densities: &[f32],
    info: &[PixelInfo],
    up: Option<&[Upsampled]>,
    min_samples: u32,
) -> Shaded {
    let results: Vec<ShadedPoint> = pixels
        .par_iter()
        .filter_map(|&i| {
            let sp = gb.pixels[i].shading?;
            let mut rays = RayCounts::default();
            let geom = PixelGeometry {
                curvature: info[i].curvature,
                density: densities[i],
                unoccluded_neighbourhood: up.is_some_and(|u| u[i].occlusion == 0.0),
                min_samples,
            };
            let (point, report) = shade_point(ctx, &sp, i as u32, geom, &mut rays);
            Some((sp, point, report, rays))
        })
        .collect();
    gather(ctx, results)
}

/// A shaded point with the shading point it was shaded at, its report and rays.
type ShadedPoint = (ShadingPoint, RadiancePoint, PointReport, RayCounts);

/// The points in order, with their rays, clamps and skips summed.
fn gather(ctx: &PointContext, results: Vec<ShadedPoint>) -> Shaded {
    let mut out = Shaded {
        points: Vec::with_capacity(results.len()),
        rays: RayCounts::default(),
        clamped: 0,
        skips: SkipStats::default(),
    };
    for (sp, p, report, r) in results {
        out.rays.add(&r);
        out.clamped += report.clamped as usize;
        count_point(&mut out.skips, ctx.world, &sp, &report, p.samples);
        out.points.push(p);
    }
    out
}

/// Shades the points of their own that boundary pixels need (each on its
/// pixel, with the frequency inputs of the nearest pixel showing its
/// surface, or a density of 1 and no curvature where none does). They are
/// not cached, so their samples are seeded by `env_frame` (the last frame
/// whose scene or camera changed in `cached`): a held frame's silhouettes
/// do not flicker, and an unchanged frame computes them bit for bit again.
fn shade_edge_points(
    ctx: &PointContext,
    env_frame: u32,
    points: &[coverage::EdgePoint],
    info: &[PixelInfo],
    density: &[f32],
) -> Shaded {
    let held = PointContext {
        frame: env_frame,
        ..*ctx
    };
    let results: Vec<ShadedPoint> = points
        .par_iter()
        .map(|e| {
            let mut rays = RayCounts::default();
            let geom = PixelGeometry {
                curvature: e.near.map_or(0.0, |j| info[j].curvature),
                density: e.near.map_or(1.0, |j| density[j]),
                unoccluded_neighbourhood: false,
                min_samples: 0,
            };
            let (point, report) = shade_point(&held, &e.shading, e.pixel as u32, geom, &mut rays);
            (e.shading, point, report, rays)
        })
        .collect();
    gather(ctx, results)
}

/// An unchanged `cached` frame after a quiet one ([`SparseFrame::is_quiet`]),
/// with every cache entry still alive: the G-buffer (same scene, same
/// camera, environment jitter seeded by the last frame that changed),
/// validation, density and reconstruction would repeat the previous
/// frame's bit for bit, so the frame is the previous one, traced and
/// shaded nothing (a test checks it against the full path).
pub fn reuse_unchanged(prev: &SparseFrame) -> SparseFrame {
    let mut out = prev.clone();
    out.rays = RayCounts::default();
    out.gbuffer.rays = RayCounts::default();
    out.new_points.clear();
    let s = &mut out.stats;
    s.seconds_gbuffer = 0.0;
    s.seconds_initial = 0.0;
    s.seconds_density = 0.0;
    s.seconds_shade = 0.0;
    s.seconds_reconstruct = 0.0;
    s.seconds_cache = 0.0;
    out.skips = SkipStats {
        mirror_pixels: prev.skips.mirror_pixels,
        frame_reused: true,
        ..SkipStats::default()
    };
    out
}

/// Per pixel, from the G-buffer: curvature, the area-averaged texture
/// factor (its camera rays added to `rays`) and the world footprint.
fn pixel_inputs(
    world: &World,
    camera: &Camera,
    params: &RenderParams,
    env_frame: u32,
    gb: &GBuffer,
    rays: &mut RayCounts,
) -> Vec<PixelInfo> {
    let w = camera.width;
    let n = w * camera.height;
    let info_rays: Vec<(PixelInfo, RayCounts)> = (0..n)
        .into_par_iter()
        .map(|i| {
            let Some(sp) = &gb.pixels[i].shading else {
                return (PixelInfo::default(), RayCounts::default());
            };
            let footprint = camera.pixel_angle() * sp.distance;
            let mut texture_rays = RayCounts::default();
            let texture = pixel_texture(
                world,
                camera,
                sp,
                i,
                params.sampling.spp,
                Sampler::new(params.sampling.seed, env_frame, i as u32),
                &mut texture_rays,
            );
            let info = PixelInfo {
                curvature: curvature(gb, i % w, i / w),
                texture,
                footprint,
            };
            (info, texture_rays)
        })
        .collect();
    info_rays
        .iter()
        .map(|(info, r)| {
            rays.add(r);
            *info
        })
        .collect()
}

/// Per pixel: the visibility statistics upsampled from `known` points, the
/// screen bandwidth B_S (eq. 7-8) and its density (section 7).
fn pixel_statistics(
    gb: &GBuffer,
    ctx: &PointContext,
    params: &RenderParams,
    camera: &Camera,
    info: &[PixelInfo],
    known: &[RadiancePoint],
    stride: usize,
) -> (Vec<Upsampled>, Vec<f32>, Vec<f32>) {
    let (w, h) = (camera.width, camera.height);
    let n = w * h;
    let grid = PointGrid::new(w, h, known);
    let up: Vec<Upsampled> = (0..n)
        .into_par_iter()
        .map(|i| upsample(gb, &grid, known, i, 2 * stride))
        .collect();
    let (fov_x, fov_y) = camera.fov();
    let b_s: Vec<f32> = (0..n)
        .into_par_iter()
        .map(|i| match &gb.pixels[i].shading {
            Some(sp) => {
                let t_min = if up[i].inv_t_min > 0.0 {
                    1.0 / up[i].inv_t_min as f64
                } else {
                    ctx.t_min_unoccluded
                };
                screen_bandwidth(ctx, sp, info[i].curvature, t_min) as f32
            }
            None => 0.0,
        })
        .collect();
    let density: Vec<f32> = (0..n)
        .map(|i| match gb.pixels[i].shading {
            Some(_) => {
                pixel_density(
                    b_s[i] as f64,
                    fov_x,
                    fov_y,
                    w as u32,
                    h as u32,
                    params.filter.f_max as f64,
                )
                .value as f32
            }
            None => 0.0,
        })
        .collect();
    (up, b_s, density)
}

/// The frame before an unchanged `cached` frame: its per-pixel statistics
/// are kept, and its G-buffer too when `same_gbuffer` (it is this frame's,
/// bit for bit, so it is not traced again).
#[derive(Clone, Copy)]
pub struct Unchanged<'a> {
    pub frame: &'a SparseFrame,
    pub same_gbuffer: bool,
}

/// Renders one sparse frame (with the cache's step in `cached` mode).
/// `env_frame` seeds the environment pixels' jitter: the frame, or in
/// `cached` the last frame whose scene or camera changed, so that a held
/// frame's sky does not flicker (and an unchanged frame can be reused
/// whole, [`reuse_unchanged`]).
/// `previous`: the frame before, when nothing changed since (`cached`).
pub fn render_sparse(
    world: &World,
    camera: &Camera,
    params: &RenderParams,
    ctx: &PointContext,
    env_frame: u32,
    previous: Option<Unchanged>,
    mut cache: Option<CacheStep>,
) -> SparseFrame {
    let same_gbuffer = previous
        .filter(|p| p.same_gbuffer)
        .map(|p| &p.frame.gbuffer);
    let previous = previous.map(|p| p.frame);
    let (w, h) = (camera.width, camera.height);
    let n = w * h;
    let mut stats = SparseStats {
        pixels_total: n,
        ..Default::default()
    };
    let t0 = Instant::now();
    let (gb, mut rays) = match same_gbuffer {
        Some(gb) => (gb.clone(), RayCounts::default()),
        None => {
            let gb = gbuffer::build(
                world,
                camera,
                params.sampling.spp,
                params.sampling.seed,
                env_frame,
            );
            let rays = gb.rays;
            (gb, rays)
        }
    };
    // the frame before, when this frame's G-buffer is its own
    let same_view = previous.filter(|_| same_gbuffer.is_some());
    let (info, coverage) = match same_view {
        // the same G-buffer gives the same inputs: no texture rays again
        Some(prev) => (prev.info.clone(), prev.coverage.clone()),
        None => {
            let info = pixel_inputs(world, camera, params, env_frame, &gb, &mut rays);
            let edges = if params.sampling.coverage {
                coverage::boundary_pixels(&gb)
            } else {
                Vec::new()
            };
            let cov = coverage::trace(
                world,
                camera,
                &gb,
                &edges,
                params.sampling.spp,
                params.sampling.seed,
                env_frame,
                &mut rays,
            );
            (info, cov)
        }
    };
    stats.pixels_shadeable = gb.pixels.iter().filter(|p| p.shading.is_some()).count();
    stats.seconds_gbuffer = t0.elapsed().as_secs_f64();

    // initial uniform points (density B_min = 1 / stride^2)
    let t1 = Instant::now();
    let stride = params.sampling.init_stride.max(1);
    let init_density = 1.0 / (stride * stride) as f32;
    let init: Vec<usize> = initial_pixels(w, h, stride, params.sampling.seed, ctx.frame as i64)
        .into_iter()
        .map(|(x, y)| y * w + x)
        .collect();
    // an unchanged frame (nothing moved, same camera) keeps every cached point:
    // it needs no fresh statistics
    let unchanged = cache
        .as_ref()
        .is_some_and(|c| c.unchanged && !c.cache.is_empty());
    let init = if unchanged { Vec::new() } else { init };
    let mut skips = SkipStats {
        mirror_pixels: gb.pixels.iter().filter(|p| p.through_mirror).count(),
        ..SkipStats::default()
    };
    let mut points = shade_pixels(ctx, &gb, &init, &vec![init_density; n], &info, None, 0)
        .account(&mut rays, &mut stats, &mut skips);
    stats.points_initial = points.len();
    stats.seconds_initial = t1.elapsed().as_secs_f64();

    // reproject and validate the cache (section 5.2); the occlusion-ratio test
    // compares with the ratio the initial points measured around each pixel
    let t_cache = Instant::now();
    let mut discard_map = Vec::new();
    let reused: Vec<RadiancePoint> = match cache.as_mut() {
        Some(step) => {
            let frame = world
                .frame
                .as_ref()
                .expect("a frame is set before rendering");
            let pixel_occlusion = if points.is_empty() {
                Vec::new()
            } else {
                let grid = PointGrid::new(w, h, &points);
                (0..n)
                    .into_par_iter()
                    .map(|i| upsample(&gb, &grid, &points, i, 2 * stride).occlusion)
                    .collect()
            };
            let rep = step.cache.reproject(
                frame,
                camera,
                &gb,
                step.time,
                &pixel_occlusion,
                &step.settings,
            );
            skips.angular_tests_skipped = rep.angular_tests_skipped;
            stats.cache = Some(CacheFrameStats {
                reused: rep.points.len(),
                discards: rep.discards,
                merged: rep.merged,
                ..Default::default()
            });
            discard_map = rep.discard_map;
            rep.points
        }
        None => Vec::new(),
    };
    let reused = &reused[..];
    stats.seconds_cache = t_cache.elapsed().as_secs_f64();

    // statistics, bandwidth and density per pixel
    let t2 = Instant::now();
    let mut known: Vec<RadiancePoint> = points.clone();
    known.extend_from_slice(reused);
    // an unchanged frame keeps the previous frame's statistics: nothing they
    // depend on moved, and recomputing them from the reused points alone
    // (the previous frame had its initial points) would shift the filter's
    // features and open holes in a frame that has nothing new to say
    let held = previous.filter(|_| unchanged);
    let (up, b_s, density) = match held {
        Some(prev) => (
            prev.upsampled.clone(),
            prev.b_s.clone(),
            prev.density.clone(),
        ),
        None => pixel_statistics(&gb, ctx, params, camera, &info, &known, stride),
    };
    let mut taken = vec![false; n];
    for p in &known {
        taken[p.pixel as usize] = true;
    }
    // an unchanged frame asks for exactly what the previous one already placed
    let new_pixels: Vec<usize> = if unchanged {
        Vec::new()
    } else {
        let covered = covered_density(
            w,
            h,
            known.iter().map(|p| {
                (
                    Vec2::new(
                        (p.pixel as usize % w) as f32 + 0.5,
                        (p.pixel as usize / w) as f32 + 0.5,
                    ),
                    p.density,
                )
            }),
        );
        rejection_sample(&density, &covered, params.sampling.seed, ctx.frame as i64)
            .into_iter()
            .filter(|&i| !taken[i] && gb.pixels[i].shading.is_some())
            .collect()
    };
    stats.seconds_density = t2.elapsed().as_secs_f64();

    // new points where the density is not covered yet
    let t3 = Instant::now();
    let new_points = shade_pixels(ctx, &gb, &new_pixels, &density, &info, Some(&up), 0)
        .account(&mut rays, &mut stats, &mut skips);
    stats.points_new = new_points.len();
    points.extend(new_points);
    stats.seconds_shade = t3.elapsed().as_secs_f64();

    // reconstruction (eq. 20-21); pixels left without neighbours get a point
    let t4 = Instant::now();
    let mut all = points.clone();
    all.extend_from_slice(reused);
    let features: Vec<PixelFeatures> = (0..n)
        .map(|i| {
            let spacing = info[i].footprint / density[i].max(1e-6).sqrt();
            PixelFeatures {
                spacing,
                ..up[i].features
            }
        })
        .collect();
    let textures: Vec<Vec3> = info.iter().map(|p| p.texture).collect();
    let radius: Vec<f32> = density.iter().map(|d| 2.0 / d.max(1e-6).sqrt()).collect();
    let filter = Filter {
        gbuffer: &gb,
        features: &features,
        textures: &textures,
        radius_px: &radius,
        f_max: params.filter.f_max,
        sigmas: &params.filter.sigmas,
    };
    let mut rec = reconstruct(&filter, &all, &PointGrid::new(w, h, &all));
    // a hole with a point of its own (whose features matched nothing) keeps it
    let mut own: Vec<Option<usize>> = vec![None; n];
    for (k, p) in all.iter().enumerate() {
        own[p.pixel as usize] = Some(k);
    }
    let empty: Vec<usize> = rec
        .holes
        .iter()
        .copied()
        .filter(|&i| match own[i] {
            Some(k) => {
                rec.rgb[i] = all[k].radiance * textures[i];
                rec.radiance[i] = all[k].radiance;
                false
            }
            None => true,
        })
        .collect();
    if !empty.is_empty() {
        let fill = shade_pixels(ctx, &gb, &empty, &density, &info, Some(&up), 0)
            .account(&mut rays, &mut stats, &mut skips);
        for p in &fill {
            rec.rgb[p.pixel as usize] = p.radiance * textures[p.pixel as usize];
            rec.radiance[p.pixel as usize] = p.radiance;
        }
        stats.points_holes = fill.len();
        all.extend_from_slice(&fill);
        points.extend(fill);
    }
    // pixels the filter does not predict get points of their own
    let full = vec![1.0f32; n];
    let mut refined = Vec::new();
    let mut shade_refined = |pixels: &[usize]| {
        shade_pixels(
            ctx,
            &gb,
            pixels,
            &full,
            &info,
            Some(&up),
            ctx.settings.n_max,
        )
        .account(&mut rays, &mut stats, &mut skips)
    };
    let t_refine = Instant::now();
    stats.refine = refine(
        &params.refine,
        unchanged,
        &filter,
        &all,
        &mut rec,
        &mut shade_refined,
        &mut refined,
    );
    stats.points_refined = refined.len();
    // a refined pixel's earlier point is redundant (the refinement point
    // has more samples on the same pixel); stored too, the two would merge
    // in the cache a frame later
    let mut has_refined = vec![false; n];
    for p in &refined {
        has_refined[p.pixel as usize] = true;
    }
    let before = points.len();
    points.retain(|p| !has_refined[p.pixel as usize]);
    stats.refine.superseded = before - points.len();
    stats.seconds_refine = t_refine.elapsed().as_secs_f64();
    points.extend(refined);
    // boundary pixels: the mean of their sub-pixel rays (after the holes,
    // whose radiance the rays may read)
    let edge_radiance = match same_view {
        Some(prev) => prev.edge_radiance.clone(),
        None => {
            let edge = shade_edge_points(ctx, env_frame, &coverage.points, &info, &density)
                .account(&mut rays, &mut stats, &mut skips);
            stats.points_edge = edge.len();
            edge.iter().map(|p| p.radiance).collect()
        }
    };
    coverage::resolve(&coverage, &rec.radiance, &edge_radiance, &mut rec.rgb);
    stats.edge_pixels = coverage.pixel_count();
    stats.seconds_reconstruct = t4.elapsed().as_secs_f64();

    let mut samples = vec![0.0f32; n];
    let mut mask = vec![0.0f32; n];
    for p in reused {
        mask[p.pixel as usize] = 2.0;
    }
    for p in &points {
        samples[p.pixel as usize] = p.samples as f32;
        mask[p.pixel as usize] = 1.0;
    }
    let shaded = points.len();
    stats.points_reused = reused.len();
    stats.shaded_fraction = (shaded + stats.points_edge) as f64 / n.max(1) as f64;
    stats.samples_per_point_mean =
        points.iter().map(|p| p.samples as f64).sum::<f64>() / shaded.max(1) as f64;
    stats.samples_per_point_max = points.iter().map(|p| p.samples).max().unwrap_or(0);
    let shadeable: Vec<f32> = density
        .iter()
        .zip(&gb.pixels)
        .filter(|(_, p)| p.shading.is_some())
        .map(|(d, _)| *d)
        .collect();
    stats.mean_density =
        shadeable.iter().map(|&d| d as f64).sum::<f64>() / shadeable.len().max(1) as f64;
    let mut discard = vec![0.0f32; n];
    for (pixel, reason) in &discard_map {
        discard[*pixel as usize] = reason.code() as f32;
    }
    if let Some(step) = cache.as_mut() {
        let t = Instant::now();
        let frame = world
            .frame
            .as_ref()
            .expect("a frame is set before rendering");
        let stored = step.cache.insert(&points, frame, step.time);
        let c = step.cache.stats();
        if let Some(cs) = stats.cache.as_mut() {
            cs.reuse_ratio = reused.len() as f64 / (reused.len() + shaded).max(1) as f64;
            cs.not_stored = points.len() - stored;
            cs.entries = c.entries;
            cs.bytes = c.bytes;
            cs.bytes_per_entry = crate::cache::ENTRY_BYTES;
            cs.per_prim = c.per_prim;
            cs.unchanged_frame = unchanged;
        }
        stats.seconds_cache += t.elapsed().as_secs_f64();
    }
    SparseFrame {
        discard,
        rgb: rec.rgb,
        gbuffer: gb,
        density,
        b_s,
        samples,
        mask,
        new_points: points,
        rays,
        stats,
        skips,
        upsampled: up,
        info,
        coverage,
        edge_radiance,
    }
}
