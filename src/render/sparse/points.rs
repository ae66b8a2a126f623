//! Shading radiance points at pixels (every stage that shades calls this):
//! one point per pixel, in parallel, with what it traced, clamped and
//! skipped added to the frame's [`Ledger`].

use rayon::prelude::*;

use super::statistics::Upsampled;
use super::surfaces::PixelInfo;
use crate::integrate::point::{
    continue_point, shade_point, PixelGeometry, PointContext, PointReport, RadiancePoint,
};
use crate::render::coverage::EdgePoint;
use crate::render::stats::{SkipStats, SparseStats};
use crate::shading::{GBuffer, RayCounts, ShadingPoint, World};

/// What the frame's stages add to as they go: its rays, point counters and
/// skips.
pub(crate) struct Ledger {
    pub rays: RayCounts,
    pub stats: SparseStats,
    pub skips: SkipStats,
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
pub(super) struct Shaded {
    points: Vec<RadiancePoint>,
    rays: RayCounts,
    clamped: usize,
    skips: SkipStats,
}

impl Shaded {
    /// Adds the points' rays, clamps and skips to the frame's and hands the
    /// points over.
    pub(super) fn account(self, ledger: &mut Ledger) -> Vec<RadiancePoint> {
        ledger.rays.add(&self.rays);
        ledger.stats.points_clamped += self.clamped;
        ledger.skips.add_points(&self.skips);
        self.points
    }
}

/// Shades a point at each of `pixels` (those with a shading point).
/// `up`: the frame's upsampled statistics, where known (not for the
/// initial points, which measure them).
pub(super) fn shade_pixels(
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
            let geom = pixel_geometry(info, up, i, densities[i], min_samples);
            let (point, report) = shade_point(ctx, &sp, i as u32, geom, &mut rays);
            Some((sp, point, report, rays))
        })
        .collect();
    gather(ctx, results)
}

/// The frequency inputs of a point at pixel `i` asking for `density`:
/// `up`, the frame's upsampled statistics where known.
fn pixel_geometry(
    info: &[PixelInfo],
    up: Option<&[Upsampled]>,
    i: usize,
    density: f32,
    min_samples: u32,
) -> PixelGeometry {
    PixelGeometry {
        curvature: info[i].curvature,
        mirror_span: info[i].mirror_span,
        density,
        unoccluded_neighbourhood: up.is_some_and(|u| u[i].occlusion == 0.0),
        min_samples,
    }
}

/// A shaded point with the shading point it was shaded at, its report and rays.
type ShadedPoint = (ShadingPoint, RadiancePoint, PointReport, RayCounts);

/// Shades the refinement's points at `pixels`, each with `n_max` pairs and
/// a density of 1 (`shade_pixels` with the budget's full count), except that
/// a pixel holding a point this frame shaded (`this_frame`, by pixel)
/// continues it ([`continue_point`]): the fresh point would take the same
/// first pairs. Returns the points and how many were continued.
pub(super) fn refine_pixels(
    ctx: &PointContext,
    gb: &GBuffer,
    pixels: &[usize],
    this_frame: &[Option<RadiancePoint>],
    info: &[PixelInfo],
    up: &[Upsampled],
) -> (Shaded, usize) {
    let n_max = ctx.settings.n_max;
    let results: Vec<(ShadedPoint, bool)> = pixels
        .par_iter()
        .filter_map(|&i| {
            let sp = gb.pixels[i].shading?;
            let mut rays = RayCounts::default();
            let continued = this_frame[i]
                .as_ref()
                .and_then(|q| continue_point(ctx, &sp, i as u32, q, n_max, &mut rays));
            if let Some(point) = continued {
                let point = RadiancePoint {
                    density: 1.0,
                    ..point
                };
                let report = PointReport {
                    velocity_work: ctx.temporal,
                    ..PointReport::default()
                };
                return Some(((sp, point, report, rays), true));
            }
            let geom = pixel_geometry(info, Some(up), i, 1.0, n_max);
            let (point, report) = shade_point(ctx, &sp, i as u32, geom, &mut rays);
            Some(((sp, point, report, rays), false))
        })
        .collect();
    let continued = results.iter().filter(|(_, c)| *c).count();
    (
        gather(ctx, results.into_iter().map(|(r, _)| r).collect()),
        continued,
    )
}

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
pub(super) fn shade_edge_points(
    ctx: &PointContext,
    env_frame: u32,
    points: &[EdgePoint],
    info: &[PixelInfo],
    density: &[f32],
) -> Shaded {
    // not cached: no lamp probe reads them
    let held = PointContext {
        frame: env_frame,
        lamps: &[],
        ..*ctx
    };
    let results: Vec<ShadedPoint> = points
        .par_iter()
        .map(|e| {
            let mut rays = RayCounts::default();
            let geom = PixelGeometry {
                curvature: e.near.map_or(0.0, |j| info[j].curvature),
                mirror_span: e.near.map_or(0.0, |j| info[j].mirror_span),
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
