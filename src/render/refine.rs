//! A posteriori refinement (a departure from the paper, on purpose): after
//! reconstruction, pixels whose value the filter cannot predict from their
//! neighbours get a point of their own with the budget's full sample count,
//! and show it alone.
//!
//! The paper places points a priori, from the frequency analysis, and
//! reconstructs every other pixel from them. Where the radiance changes at
//! pixel scale (a lamp's highlight on a glossy sphere, a bright feature
//! entering a lobe) that prediction is biased whatever the points' sample
//! counts, so the sparse modes' error stops falling as their budget grows.
//! The test here is a measurement instead of a prediction: at every pixel
//! that holds a point, the filter's leave-one-out estimate (eq. 20 over the
//! other pixels' points) is compared with the point itself. Where the
//! squared difference exceeds `tolerance` relative to the pixel's squared
//! luminance, the filter fails there, so the pixel and its neighbours are
//! refined; each refined pixel's new point is tested the same way against
//! what the filter had given it, and the refinement spreads while it keeps
//! finding errors, up to the frame's budget of pixels, worst first.
//!
//! The difference is not discounted by the points' Monte Carlo variance: a
//! point whose noise alone fails the test is one the filter spreads over its
//! neighbours, and replacing them by estimates of their own with the full
//! sample count lowers every error metric further than sparing them does
//! (docs/method.md has the measurement).
//!
//! A refined pixel's value is its own point alone: an area-sampled MIS
//! estimate over the pixel's group, the estimator `mis` uses, unbiased
//! where the filter's blend of neighbours is not.
//!
//! The test is symmetric: a point its neighbours do not predict (a seed,
//! or a refinement point that fails in turn) does not predict them either,
//! so from then on only its own pixel reads it ([`Filter::local`]): a lamp
//! highlight, or one bright sample of a lamp, no longer spreads over the
//! pixels the filter's kernel reaches beyond the refined neighbourhood.

use glam::Vec3;
use rayon::prelude::*;
use serde::Serialize;

use crate::integrate::point::RadiancePoint;
use crate::math::luminance;
use crate::reconstruct::{estimate, Filter, FilterPoints, Reconstruction};
use crate::shading::gbuffer::NEIGHBOURHOOD_3X3;
use crate::shading::GBuffer;

/// How far the refinement goes.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct RefineSettings {
    /// Relative squared error above which the filter's value at a pixel is
    /// not trusted ([`prediction_error`]; its 0.01, the relative MSE
    /// metric's, keeps black pixels from counting as infinitely wrong).
    /// 0 turns the stage off.
    pub tolerance: f32,
    /// At most this fraction of the shadeable pixels is refined per frame.
    pub max_fraction: f32,
}

impl Default for RefineSettings {
    fn default() -> Self {
        RefineSettings {
            tolerance: 0.02,
            max_fraction: 0.3,
        }
    }
}

impl RefineSettings {
    /// The first setting out of range, by its flag.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.tolerance.is_finite() && self.tolerance >= 0.0) {
            return Err(format!(
                "--refine-tolerance {} must be a number >= 0",
                self.tolerance
            ));
        }
        if !(self.max_fraction.is_finite() && (0.0..=1.0).contains(&self.max_fraction)) {
            return Err(format!(
                "--refine-max {} must be a fraction in [0, 1]",
                self.max_fraction
            ));
        }
        Ok(())
    }

    fn enabled(&self) -> bool {
        self.tolerance > 0.0 && self.max_fraction > 0.0
    }
}

/// What the refinement did.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct RefineStats {
    /// Pixels where the filter's leave-one-out value missed their point.
    pub seeds: usize,
    /// Pixels given a point of their own.
    pub pixels: usize,
    /// Rounds of shading (each refines the previous round's neighbours).
    pub rounds: usize,
    /// The budget stopped it with pixels still failing the test.
    pub budget_exhausted: bool,
    /// The frame's earlier points on refined pixels, dropped (not cached).
    pub superseded: usize,
    /// Pixels shown by a refinement point the cache gave back (refined when
    /// it was shaded, and still valid): the refinement a frame did not have
    /// to do again.
    pub kept: usize,
    /// Refined pixels whose point this frame shaded was continued to the
    /// full count rather than shaded anew (`integrate::point::continue_point`).
    pub continued: usize,
}

/// Relative squared error of the filter's `predicted` luminance against a
/// point's `observed` one: (Y_p - Y_o)^2 / (max(Y_p, Y_o)^2 + 0.01).
pub fn prediction_error(predicted: Vec3, observed: Vec3) -> f32 {
    let (lp, lo) = (luminance(predicted), luminance(observed));
    (lp - lo).powi(2) / (lp.max(lo).powi(2) + 0.01)
}

/// Shades a radiance point at each of the given pixels with the budget's
/// full sample count (pixels without a surface give none).
pub type ShadeAt<'a> = dyn FnMut(&[usize]) -> Vec<RadiancePoint> + 'a;

/// Refines `rec` in place (see the module doc). `points` are the points
/// `rec` was reconstructed from; the refinement's new points are appended to
/// `new_points` (the cache keeps them). A frame with nothing new to refine
/// (`held`: an unchanged `cached` frame, whose refinement points are all in
/// the cache already) only shows those again: refining anew would find the
/// filter's predictions shifted by the previous frame's refinement and shade
/// again a frame that has nothing new to say.
pub fn refine(
    settings: &RefineSettings,
    held: bool,
    filter: &Filter,
    points: &[RadiancePoint],
    rec: &mut Reconstruction,
    shade: &mut ShadeAt,
    new_points: &mut Vec<RadiancePoint>,
) -> RefineStats {
    let mut stats = RefineStats::default();
    let gb = filter.gbuffer;
    let (w, h) = (gb.width, gb.height);
    let n = w * h;
    let shadeable = gb.pixels.iter().filter(|p| p.shading.is_some()).count();
    let mut budget = (settings.max_fraction as f64 * shadeable as f64).round() as usize;
    let mut refined = vec![false; n];

    // each pixel's best point; a refinement point from the cache is shown
    // alone again (its pixel was refined when it was shaded)
    let mut own: Vec<Option<&RadiancePoint>> = vec![None; n];
    for p in points {
        let slot = &mut own[p.pixel as usize];
        if slot.is_none_or(|q| (p.refined, p.samples) > (q.refined, q.samples)) {
            *slot = Some(p);
        }
    }
    for (i, p) in own.iter().enumerate() {
        if let Some(p) = p.filter(|p| p.refined) {
            stats.kept += 1;
            refined[i] = true;
            rec.radiance[i] = p.radiance;
            rec.rgb[i] = p.radiance * filter.textures[i];
        }
    }
    if held || !settings.enabled() {
        return stats;
    }
    // seeds: pixels holding a point the filter does not predict
    let mut scored: Vec<(f32, usize)> = (0..n)
        .into_par_iter()
        .filter_map(|i| {
            let p = own[i]?;
            let predicted = rec.predicted[i]?;
            let e = prediction_error(predicted, p.radiance);
            (e > settings.tolerance).then_some((e, i))
        })
        .collect();
    stats.seeds = scored.len();
    let mut all: Vec<RadiancePoint> = points.to_vec();
    // pixels whose filter window holds a point the refinement added or
    // made local since they were last estimated: estimated again when the
    // next round tests them, and the rest once at the end (a pixel no later
    // point reaches gets the same estimate then as right after the point
    // that reached it)
    let mut stale = vec![false; n];
    // a seed's point is one its neighbours do not predict, so it does not
    // predict them either: only its own pixel reads it from now on
    let seeds: Vec<RadiancePoint> = scored
        .iter()
        .filter_map(|&(_, i)| own[i].copied())
        .collect();
    for p in &seeds {
        rec.local[p.pixel as usize] = true;
    }
    mark_within_reach(gb, &seeds, filter, &refined, &mut stale);
    let mut grid = (!seeds.is_empty()).then(|| FilterPoints::new(gb, &all));
    let mut frontier = neighbourhoods(gb, &mut scored, &refined);
    while !frontier.is_empty() && budget > 0 {
        stats.rounds += 1;
        frontier.truncate(budget);
        if let Some(grid) = &grid {
            reestimate(filter, grid, &frontier, &mut stale, rec);
        }
        let mut fresh = shade(&frontier);
        for p in &mut fresh {
            p.refined = true;
        }
        budget -= frontier.len();
        let mut failing: Vec<(f32, usize)> = Vec::new();
        for p in &fresh {
            let i = p.pixel as usize;
            let before = rec.predicted[i].unwrap_or(rec.radiance[i]);
            let e = prediction_error(before, p.radiance);
            if e > settings.tolerance {
                failing.push((e, i));
                rec.local[i] = true;
            }
            rec.radiance[i] = p.radiance;
            rec.rgb[i] = p.radiance * filter.textures[i];
        }
        for &i in &frontier {
            refined[i] = true;
        }
        stats.pixels += fresh.len();
        all.extend_from_slice(&fresh);
        new_points.extend_from_slice(&fresh);
        // the new points change what the filter gives the pixels around them
        mark_within_reach(gb, &fresh, filter, &refined, &mut stale);
        grid = Some(FilterPoints::new(gb, &all));
        frontier = neighbourhoods(gb, &mut failing, &refined);
    }
    if let Some(grid) = &grid {
        let left: Vec<usize> = (0..n).filter(|&i| stale[i] && !refined[i]).collect();
        reestimate(filter, grid, &left, &mut stale, rec);
    }
    stats.budget_exhausted = !frontier.is_empty() && budget == 0;
    stats
}

/// The shadeable, unrefined pixels of the 3x3 neighbourhoods of `failing`
/// (worst first), each once.
fn neighbourhoods(gb: &GBuffer, failing: &mut [(f32, usize)], refined: &[bool]) -> Vec<usize> {
    failing.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    let (w, h) = (gb.width as i64, gb.height as i64);
    let mut queued = vec![false; refined.len()];
    let mut out = Vec::new();
    for &(_, i) in failing.iter() {
        let (x, y) = ((i as i64) % w, (i as i64) / w);
        // the pixel itself first, then its neighbours
        for (dx, dy) in NEIGHBOURHOOD_3X3 {
            let (nx, ny) = (x + dx, y + dy);
            if nx < 0 || ny < 0 || nx >= w || ny >= h {
                continue;
            }
            let j = (ny * w + nx) as usize;
            if refined[j] || queued[j] || gb.pixels[j].shading.is_none() {
                continue;
            }
            queued[j] = true;
            out.push(j);
        }
    }
    out
}

/// Marks in `stale` the unrefined pixels whose filter window may hold one
/// of `fresh`.
fn mark_within_reach(
    gb: &GBuffer,
    fresh: &[RadiancePoint],
    filter: &Filter,
    refined: &[bool],
    stale: &mut [bool],
) {
    let (w, h) = (gb.width, gb.height);
    let reach = filter.f_max.ceil() as usize;
    for p in fresh {
        let (x, y) = (p.pixel as usize % w, p.pixel as usize / w);
        for yy in y.saturating_sub(reach)..(y + reach + 1).min(h) {
            for xx in x.saturating_sub(reach)..(x + reach + 1).min(w) {
                let j = yy * w + xx;
                if refined[j] || stale[j] || gb.pixels[j].shading.is_none() {
                    continue;
                }
                // only pixels whose own radius reaches the point
                let r = filter.radius_px[j].clamp(1.0, filter.f_max).ceil() as usize;
                if xx.abs_diff(x) <= r && yy.abs_diff(y) <= r {
                    stale[j] = true;
                }
            }
        }
    }
}

/// Estimates again the stale ones of `pixels` from `points` (eq. 20 and its
/// leave-one-out prediction), the points of `rec.local` read by their own
/// pixels alone, and clears their marks.
fn reestimate(
    filter: &Filter,
    points: &FilterPoints,
    pixels: &[usize],
    stale: &mut [bool],
    rec: &mut Reconstruction,
) {
    let filter = Filter {
        local: Some(&rec.local),
        ..*filter
    };
    let updated: Vec<_> = pixels
        .par_iter()
        .filter(|&&i| stale[i])
        .map(|&i| (i, estimate(&filter, points, i)))
        .collect();
    for (i, e) in updated {
        stale[i] = false;
        if let Some(l) = e.radiance {
            rec.radiance[i] = l;
            rec.rgb[i] = e.rgb;
        }
        rec.predicted[i] = e.predicted;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prediction_error_is_relative() {
        let l = |y: f32| Vec3::splat(y);
        // a highlight twice its neighbours' value fails
        assert!(prediction_error(l(1.0), l(2.0)) > 0.2);
        assert_eq!(prediction_error(l(2.0), l(2.0)), 0.0);
        // dark pixels: 0.01 keeps a tiny absolute difference small
        assert!(prediction_error(l(0.0), l(0.01)) < 0.01);
        // scale-free above the offset, and symmetric
        let a = prediction_error(l(10.0), l(12.0));
        let b = prediction_error(l(120.0), l(100.0));
        assert!((a - b).abs() < 1e-3, "{a} {b}");
    }
}
