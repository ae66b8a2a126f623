//! Stage 6 of a sparse frame: the cross-bilateral reconstruction of every
//! pixel from the frame's points (eq. 20-21), points of their own for the
//! pixels the filter leaves without neighbours, the a posteriori
//! refinement (`render::refine`) and the boundary pixels' sub-pixel
//! resolve (`render::coverage`).

use glam::Vec3;

use super::points::{refine_pixels, shade_edge_points, shade_pixels, Ledger};
use super::statistics::Statistics;
use super::surfaces::Surfaces;
use crate::integrate::point::{PointContext, RadiancePoint};
use crate::reconstruct::{reconstruct, Filter, FilterPoints, PixelFeatures};
use crate::render::coverage;
use crate::render::params::RenderParams;
use crate::render::refine::{refine, RefineStats};

/// What stage 6 gives: the frame's colour, and the radiance of the boundary
/// pixels' points of their own (kept with the surfaces by a frame that
/// keeps them).
#[derive(Clone)]
pub(super) struct Reconstructed {
    pub rgb: Vec<Vec3>,
    pub edge_radiance: Vec<Vec3>,
    /// Pixels whose points the filter read for them alone (`Filter::local`),
    /// which a frame that holds this one reads the same way.
    pub local: Vec<bool>,
    /// Points the stage shaded: holes, refinement, boundary pixels.
    pub shaded: usize,
}

/// The inputs of stage 6 that come from earlier stages.
pub(super) struct ReconstructionInputs<'a> {
    pub ctx: &'a PointContext<'a>,
    pub params: &'a RenderParams,
    pub surfaces: &'a Surfaces,
    pub statistics: &'a Statistics,
    pub reused: &'a [RadiancePoint],
    /// Seeds the boundary pixels' points (see `shade_edge_points`).
    pub env_frame: u32,
    /// Nothing changed since the previous frame: the refinement only shows
    /// its cached points again.
    pub held: bool,
    /// The boundary pixels' radiance of the previous frame, when this frame
    /// keeps its surfaces.
    pub kept_edges: Option<&'a [Vec3]>,
    /// The previous frame's local pixels, when this frame holds it.
    pub kept_local: Option<&'a [bool]>,
}

/// Reconstructs the frame from `points` (the frame's newly shaded points,
/// to which the holes' and the refinement's are added, and from which the
/// points the refinement supersedes are removed) and the reused ones.
pub(super) fn reconstruct_frame(
    input: &ReconstructionInputs,
    points: &mut Vec<RadiancePoint>,
    ledger: &mut Ledger,
) -> Reconstructed {
    let ctx = input.ctx;
    let gb = &input.surfaces.gbuffer;
    let info = &input.surfaces.info;
    let density = &input.statistics.density;
    let up = &input.statistics.upsampled;
    let (w, h) = (gb.width, gb.height);
    let n = w * h;
    let mut all = points.clone();
    all.extend_from_slice(input.reused);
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
        gbuffer: gb,
        features: &features,
        textures: &textures,
        radius_px: &radius,
        f_max: input.params.filter.f_max,
        sigmas: &input.params.filter.sigmas,
        local: input.kept_local,
    };
    let mut rec = reconstruct(&filter, &FilterPoints::new(gb, &all));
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
        let fill = shade_pixels(ctx, gb, &empty, density, info, Some(up), 0).account(ledger);
        for p in &fill {
            rec.rgb[p.pixel as usize] = p.radiance * textures[p.pixel as usize];
            rec.radiance[p.pixel as usize] = p.radiance;
        }
        ledger.stats.points_holes = fill.len();
        all.extend_from_slice(&fill);
        points.extend(fill);
    }
    // pixels the filter does not predict get points of their own
    let mut refined = Vec::new();
    let t_refine = std::time::Instant::now();
    // the refinement continues the points this frame shaded on its pixels
    let mut this_frame: Vec<Option<RadiancePoint>> = vec![None; n];
    for p in points.iter().filter(|_| ctx.continue_points) {
        let slot = &mut this_frame[p.pixel as usize];
        if slot.is_none_or(|q| p.samples > q.samples) {
            *slot = Some(*p);
        }
    }
    let mut continued = 0;
    let refine_stats = {
        let mut shade_refined = |pixels: &[usize]| {
            let (shaded, c) = refine_pixels(ctx, gb, pixels, &this_frame, info, up);
            continued += c;
            shaded.account(ledger)
        };
        refine(
            &input.params.refine,
            input.held,
            &filter,
            &all,
            &mut rec,
            &mut shade_refined,
            &mut refined,
        )
    };
    ledger.stats.refine = RefineStats {
        continued,
        ..refine_stats
    };
    ledger.stats.points_refined = refined.len();
    // a refined pixel's earlier point is redundant (the refinement point
    // has more samples on the same pixel); stored too, the two would merge
    // in the cache a frame later
    let mut has_refined = vec![false; n];
    for p in &refined {
        has_refined[p.pixel as usize] = true;
    }
    let before = points.len();
    points.retain(|p| !has_refined[p.pixel as usize]);
    ledger.stats.refine.superseded = before - points.len();
    ledger.stats.seconds_refine = t_refine.elapsed().as_secs_f64();
    points.extend(refined);
    // boundary pixels: the mean of their sub-pixel rays (after the holes,
    // whose radiance the rays may read)
    let coverage = &input.surfaces.coverage;
    let edge_radiance = match input.kept_edges {
        Some(kept) => kept.to_vec(),
        None => {
            let edge = shade_edge_points(ctx, input.env_frame, &coverage.points, info, density)
                .account(ledger);
            ledger.stats.points_edge = edge.len();
            edge.iter().map(|p| p.radiance).collect()
        }
    };
    coverage::resolve(coverage, &rec.radiance, &edge_radiance, &mut rec.rgb);
    ledger.stats.edge_pixels = coverage.pixel_count();
    let stats = &ledger.stats;
    Reconstructed {
        rgb: rec.rgb,
        edge_radiance,
        local: rec.local,
        shaded: stats.points_holes + stats.points_refined + stats.points_edge,
    }
}
