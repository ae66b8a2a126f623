//! Stage 1 of a sparse frame: the surfaces every pixel shows. The G-buffer
//! (`shading::gbuffer`), the per-pixel frequency inputs read off it
//! (curvature, area-averaged texture factor, world footprint) and the
//! boundary pixels' sub-pixel rays (`render::coverage`). They depend on the
//! scene, the camera and the seed of their jitter only, so a frame whose
//! three are the previous frame's keeps them.

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use crate::camera::Camera;
use crate::integrate::point::PointContext;
use crate::math::sampler::Sampler;
use crate::render::coverage::{self, Coverage, SubPixelRays, BRIGHT_FEATURE};
use crate::render::params::RenderParams;
use crate::shading::dimension::AREA_JITTER;
use crate::shading::{gbuffer, GBuffer, RayCounts, ShadingPoint, World};

/// What stage 1 gives: the G-buffer, the inputs read off it and the
/// boundary pixels' sub-pixel rays.
#[derive(Clone)]
pub(super) struct Surfaces {
    pub gbuffer: GBuffer,
    pub info: Vec<PixelInfo>,
    pub coverage: Coverage,
    /// The screen rectangle of every animated prim's bounds at this frame
    /// (the next frame's footprint of what moved).
    pub rects: Vec<Option<ScreenRect>>,
    /// Environment pixels that took the previous frame's radiance.
    pub environment_kept: usize,
    /// Pixels whose inputs and sub-pixel rays are the previous frame's
    /// ([`still_pixels`]).
    pub pixels_kept: usize,
}

/// Pixels `x0..x1` by `y0..y1`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct ScreenRect {
    pub x0: usize,
    pub y0: usize,
    pub x1: usize,
    pub y1: usize,
}

/// What a frame under the previous frame's camera and environment may
/// keep of its surfaces: the previous surfaces, and the prims that changed
/// since.
pub(super) struct SurfaceHistory<'a> {
    pub previous: &'a Surfaces,
    pub changed: &'a [usize],
}

impl Surfaces {
    /// Traces the G-buffer, the texture rays and the boundary sub-samples
    /// (their rays added to `rays`), their jitter seeded by `view_frame`
    /// ([`super::Seeds::view_frame`]); `history`: the previous frame's
    /// surfaces under the same camera and environment, whose pixels outside
    /// the footprint of what changed are kept ([`still_pixels`]).
    pub fn trace(
        ctx: &PointContext,
        params: &RenderParams,
        view_frame: u32,
        history: Option<SurfaceHistory>,
        rays: &mut RayCounts,
    ) -> Surfaces {
        let (world, camera) = (ctx.world, ctx.camera);
        let rects = prim_rects(world, camera);
        let keep_mask = history.as_ref().map(|h| {
            let mut keep = vec![true; camera.width * camera.height];
            for &prim in h.changed {
                for r in [rects.get(prim), h.previous.rects.get(prim)]
                    .into_iter()
                    .flatten()
                    .flatten()
                {
                    for y in r.y0..r.y1 {
                        keep[y * camera.width + r.x0..y * camera.width + r.x1].fill(false);
                    }
                }
            }
            keep
        });
        let previous = history.as_ref().map(|h| h.previous);
        let kept = previous.zip(keep_mask.as_deref());
        let gbuffer = gbuffer::build_keeping(
            world,
            camera,
            params.sampling.spp,
            params.sampling.seed,
            view_frame,
            kept.map(|(p, keep)| gbuffer::KeptPixels {
                gbuffer: &p.gbuffer,
                keep,
            }),
        );
        let environment_kept = kept.map_or(0, |(p, keep)| {
            (0..gbuffer.pixels.len())
                .filter(|&i| {
                    keep[i]
                        && gbuffer.pixels[i].sees_environment()
                        && p.gbuffer.pixels[i].sees_environment()
                })
                .count()
        });
        rays.add(&gbuffer.rays);
        let still_mask = kept.map(|(p, keep)| still_pixels(keep, &p.gbuffer));
        let still = previous.zip(still_mask.as_deref());
        let kept_info = still.map(|(p, still)| (&p.info[..], still));
        let info = pixel_inputs(world, camera, params, view_frame, &gbuffer, kept_info, rays);
        let edges = if params.sampling.coverage {
            coverage::boundary_pixels(&gbuffer)
        } else {
            Vec::new()
        };
        let sub_rays = SubPixelRays {
            count: params.sampling.spp,
            bright: BRIGHT_FEATURE * ctx.mean_radiance as f32,
            seed: params.sampling.seed,
            frame: view_frame,
        };
        let kept_coverage = still.map(|(p, keep)| coverage::KeptCoverage {
            coverage: &p.coverage,
            keep,
        });
        let coverage = coverage::trace(
            world,
            camera,
            &gbuffer,
            &edges,
            sub_rays,
            kept_coverage,
            rays,
        );
        let pixels_kept = still_mask.map_or(0, |s| s.iter().filter(|&&k| k).count());
        Surfaces {
            gbuffer,
            info,
            coverage,
            rects,
            environment_kept,
            pixels_kept,
        }
    }

    /// Pixels with a surface to shade.
    pub fn shadeable(&self) -> usize {
        self.gbuffer
            .pixels
            .iter()
            .filter(|p| p.shading.is_some())
            .count()
    }
}

/// The pixels whose G-buffer entries, per-pixel inputs and boundary
/// sub-samples the same rays would give again: no changed prim reaches
/// their 3x3 neighbourhood (`keep`; curvature and the sub-samples' choice
/// of where to read look at the neighbours) and none of it showed a mirror
/// in the `previous` frame (whose reflected rays leave the footprint).
fn still_pixels(keep: &[bool], previous: &GBuffer) -> Vec<bool> {
    let (w, h) = (previous.width, previous.height);
    (0..w * h)
        .into_par_iter()
        .map(|i| {
            let (x, y) = (i % w, i / w);
            (y.saturating_sub(1)..(y + 2).min(h)).all(|yy| {
                (x.saturating_sub(1)..(x + 2).min(w)).all(|xx| {
                    let j = yy * w + xx;
                    keep[j] && !previous.pixels[j].through_mirror
                })
            })
        })
        .collect()
}

/// The screen rectangle (one pixel wider on every side, for the pixels'
/// jittered rays) of every animated prim's bounding box at this frame;
/// `None` for static prims and prims off screen, the whole screen for a box
/// reaching behind the camera.
fn prim_rects(world: &World, camera: &Camera) -> Vec<Option<ScreenRect>> {
    let scene = world.scene;
    let frame = world
        .frame
        .as_ref()
        .expect("a frame is set before rendering");
    let (w, h) = (camera.width, camera.height);
    let whole = ScreenRect {
        x0: 0,
        y0: 0,
        x1: w,
        y1: h,
    };
    scene
        .prims
        .iter()
        .zip(&frame.prims)
        .map(|(prim, state)| {
            if prim.is_static() {
                return None;
            }
            let points = state
                .points
                .as_deref()
                .unwrap_or(&scene.meshes[prim.mesh].points);
            let (lo, hi) = points.iter().fold(
                (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
                |(lo, hi), p| (lo.min(*p), hi.max(*p)),
            );
            if !(lo.is_finite() && hi.is_finite()) {
                return None;
            }
            let (mut r0, mut r1) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
            for k in 0..8 {
                let corner = Vec3::new(
                    if k & 1 == 0 { lo.x } else { hi.x },
                    if k & 2 == 0 { lo.y } else { hi.y },
                    if k & 4 == 0 { lo.z } else { hi.z },
                );
                let world_corner = state
                    .world_from_object
                    .transform_point3(corner.as_dvec3())
                    .as_vec3();
                match camera.project(world_corner) {
                    Some((raster, _)) if raster.is_finite() => {
                        r0 = r0.min(raster);
                        r1 = r1.max(raster);
                    }
                    _ => return Some(whole),
                }
            }
            let x0 = (r0.x.floor() - 1.0).clamp(0.0, w as f32) as usize;
            let y0 = (r0.y.floor() - 1.0).clamp(0.0, h as f32) as usize;
            let x1 = (r1.x.ceil() + 1.0).clamp(0.0, w as f32) as usize;
            let y1 = (r1.y.ceil() + 1.0).clamp(0.0, h as f32) as usize;
            (x0 < x1 && y0 < y1).then_some(ScreenRect { x0, y0, x1, y1 })
        })
        .collect()
}

/// Per-pixel frequency inputs computed once from the G-buffer.
#[derive(Clone, Copy, Default)]
pub(super) struct PixelInfo {
    pub curvature: f32,
    /// Seen through a mirror, the world distance to the neighbours' hits
    /// of the same group ([`mirror_span`]); 0 seen directly.
    pub mirror_span: f32,
    pub texture: Vec3,
    /// World size of one pixel at the shading point (for the filter spacing).
    pub footprint: f32,
}

/// The shading points of the 4-neighbours of pixel (x, y) (right, down,
/// left, up) that show the same group as `centre`.
fn same_group_neighbours<'a>(
    gb: &'a GBuffer,
    x: usize,
    y: usize,
    centre: &'a ShadingPoint,
) -> impl Iterator<Item = &'a ShadingPoint> + 'a {
    [(1i64, 0i64), (0, 1), (-1, 0), (0, -1)]
        .into_iter()
        .filter_map(move |(dx, dy)| {
            let (nx, ny) = (x as i64 + dx, y as i64 + dy);
            if nx < 0 || ny < 0 || nx >= gb.width as i64 || ny >= gb.height as i64 {
                return None;
            }
            gb.at(nx as usize, ny as usize).shading.as_ref()
        })
        .filter(move |o| o.group() == centre.group())
}

/// Screen-space curvature estimate (section 7): the largest |dn| / |dp|
/// between a pixel and its neighbours of the same group, signed positive
/// where normals diverge (convex).
fn curvature(gb: &GBuffer, x: usize, y: usize) -> f32 {
    let Some(c) = &gb.at(x, y).shading else {
        return 0.0;
    };
    let mut best = 0.0f32;
    for o in same_group_neighbours(gb, x, y, c) {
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

/// How far apart, on what a mirror shows, a pixel's hit and its
/// neighbours' of the same group lie (the largest distance): a curved
/// mirror spreads a pixel's rays over far more of the reflected surface
/// than the path's length says (car's mirror ball by about 30x), so the
/// footprint a point averages is measured there. 0 for a pixel seen
/// directly, whose footprint the camera gives.
fn mirror_span(gb: &GBuffer, x: usize, y: usize) -> f32 {
    let Some(c) = gb
        .at(x, y)
        .shading
        .as_ref()
        .filter(|c| c.via_mirror.is_some())
    else {
        return 0.0;
    };
    same_group_neighbours(gb, x, y, c)
        .map(|o| (o.surface.p - c.surface.p).length())
        .filter(|d| d.is_finite())
        .fold(0.0f32, f32::max)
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
    let jitter = sampler.dimension_2d(AREA_JITTER);
    let (mut sum, mut count) = (Vec3::ZERO, 0u32);
    for k in 0..samples {
        let raster = corner + jitter.get(k);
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

/// Per pixel, from the G-buffer: curvature, the area-averaged texture
/// factor (its camera rays added to `rays`) and the world footprint; the
/// pixels `kept` marks take the earlier frame's, which the same rays and
/// neighbours would give again.
fn pixel_inputs(
    world: &World,
    camera: &Camera,
    params: &RenderParams,
    view_frame: u32,
    gb: &GBuffer,
    kept: Option<(&[PixelInfo], &[bool])>,
    rays: &mut RayCounts,
) -> Vec<PixelInfo> {
    let w = camera.width;
    let n = w * camera.height;
    let info_rays: Vec<(PixelInfo, RayCounts)> = (0..n)
        .into_par_iter()
        .map(|i| {
            if let Some((earlier, _)) = kept.filter(|(_, keep)| keep[i]) {
                return (earlier[i], RayCounts::default());
            }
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
                Sampler::new(params.sampling.seed, view_frame, i as u32),
                &mut texture_rays,
            );
            let info = PixelInfo {
                curvature: curvature(gb, i % w, i / w),
                mirror_span: mirror_span(gb, i % w, i / w),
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
