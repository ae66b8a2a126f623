//! Image reconstruction (section 6): the cross-bilateral filter of eq. 20-21
//! over the sparse radiance points.
//!
//! Owns: gathering, for every pixel, the points of its own group (same object,
//! seen directly or through the same mirror) and material within `f_max`
//! pixels (an object whose faces carry two materials, a GeomSubset split,
//! must not bleed one into the other across the seam), weighting
//! them by their feature distances {p, n, mu_v, sigma_v}, and multiplying the
//! texture after the filter. A pixel with no usable neighbour is reported as a
//! hole so the caller can give it a point of its own. Does not own where
//! points are (sampling) or their radiance (integrate).

use glam::Vec3;
use rayon::prelude::*;

use crate::integrate::point::RadiancePoint;
use crate::shading::GBuffer;

/// The reconstruction filter's settings.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct FilterSettings {
    /// Maximum reconstruction radius in pixels; B_min = 1 / (2 f_max) is
    /// the lowest density the sampling asks for (section 7).
    pub f_max: f32,
    /// Eq. 21's feature standard deviations.
    pub sigmas: FilterSigmas,
}

/// Largest `--fmax` accepted (pixels): the filter visits ~(2 f_max)^2 pixels.
pub const MAX_F_MAX: f32 = 64.0;

impl Default for FilterSettings {
    fn default() -> Self {
        FilterSettings {
            f_max: crate::frequency::F_MAX as f32,
            sigmas: FilterSigmas::default(),
        }
    }
}

impl FilterSettings {
    /// The first setting out of range, by its flag.
    pub fn validate(&self) -> Result<(), String> {
        // the radius lies in [1, f_max] pixels and B_min = 1/(2 f_max) must
        // stay a density below one point per pixel
        if !(self.f_max.is_finite() && (1.0..=MAX_F_MAX).contains(&self.f_max)) {
            return Err(format!(
                "--fmax {} must be a number of pixels in [1, {MAX_F_MAX}]",
                self.f_max
            ));
        }
        Ok(())
    }
}

/// User standard deviations of eq. 21's feature distances.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct FilterSigmas {
    /// World-space distance, in units of the local point spacing.
    pub position: f32,
    /// The same, for pixels seen through a mirror.
    pub position_mirrored: f32,
    /// Normal difference |n_i - n_p|.
    pub normal: f32,
    /// Mean-occluder-direction difference |mu_v,i - mu_v,p|.
    pub occluder_direction: f32,
    /// Occlusion coverage difference |sigma_v,i - sigma_v,p| (radians).
    pub occluder_spread: f32,
}

impl Default for FilterSigmas {
    fn default() -> Self {
        FilterSigmas {
            // 0.7 of the spacing: most of a reconstructed pixel's error on
            // smooth surfaces is its points' noise, which a wider kernel
            // averages down, and the pixels a wider kernel would blur (a
            // highlight one pixel wide) are the ones the refinement shows
            // alone, whose points it keeps out of their neighbours' sums
            // ([`Filter::local`]; docs/method.md)
            position: 0.7,
            // through a curved mirror the next pixel shows a place much
            // farther away than the spacing says (the ball's footprint is
            // about 30x the path's, docs/method.md): kept at the narrower
            // kernel the mirror-ball test holds
            position_mirrored: 0.35,
            normal: 0.25,
            occluder_direction: 0.3,
            occluder_spread: 0.15,
        }
    }
}

/// What each pixel knows for the filter, beyond the G-buffer: its own
/// visibility features (upsampled from the points) and the world-space
/// spacing between points around it.
#[derive(Clone, Copy, Debug, Default)]
pub struct PixelFeatures {
    pub mu_v: Vec3,
    pub sigma_v: f32,
    /// World distance between neighbouring points at this pixel's density.
    pub spacing: f32,
}

/// Points bucketed by the pixel they sit on (compressed rows).
pub struct PointGrid {
    width: usize,
    height: usize,
    start: Vec<u32>,
    ids: Vec<u32>,
}

impl PointGrid {
    pub fn new(width: usize, height: usize, points: &[RadiancePoint]) -> PointGrid {
        let mut count = vec![0u32; width * height + 1];
        for p in points {
            count[p.pixel as usize + 1] += 1;
        }
        for i in 1..count.len() {
            count[i] += count[i - 1];
        }
        let mut fill = count.clone();
        let mut ids = vec![0u32; points.len()];
        for (i, p) in points.iter().enumerate() {
            let slot = &mut fill[p.pixel as usize];
            ids[*slot as usize] = i as u32;
            *slot += 1;
        }
        PointGrid {
            width,
            height,
            start: count,
            ids,
        }
    }

    /// How many points sit on pixels within `radius` (a square window) of
    /// (x, y).
    pub fn count_around(&self, x: usize, y: usize, radius: usize) -> usize {
        self.rows_around(x, y, radius).map(|r| r.len()).sum()
    }

    /// The window of `radius` around (x, y) as one range of positions in
    /// the grid's order per row (see [`FilterPoints`]).
    fn rows_around(
        &self,
        x: usize,
        y: usize,
        radius: usize,
    ) -> impl Iterator<Item = std::ops::Range<usize>> + '_ {
        let (x0, x1) = (x.saturating_sub(radius), (x + radius + 1).min(self.width));
        let (y0, y1) = (y.saturating_sub(radius), (y + radius + 1).min(self.height));
        (y0..y1).map(move |yy| {
            let row = yy * self.width;
            self.start[row + x0] as usize..self.start[row + x1] as usize
        })
    }

    /// Ids of the points on pixels within `radius` (a square window) of (x, y).
    pub fn around(&self, x: usize, y: usize, radius: usize) -> impl Iterator<Item = u32> + '_ {
        self.rows_around(x, y, radius)
            .flat_map(move |r| self.ids[r].iter().copied())
    }
}

/// What eq. 20-21 read of a point: its features, radiance, pixel and
/// surface.
#[derive(Clone, Copy, Debug)]
pub struct FilterPoint {
    pub p: Vec3,
    pub n: Vec3,
    pub mu_v: Vec3,
    pub sigma_v: f32,
    pub radiance: Vec3,
    pub pixel: u32,
    pub group: u64,
    /// Material of the surface at the point's pixel ([`material_at`]).
    material: Option<usize>,
}

impl FilterPoint {
    pub fn new(point: &RadiancePoint, gbuffer: &GBuffer) -> FilterPoint {
        FilterPoint {
            p: point.p,
            n: point.n,
            mu_v: point.mu_v,
            sigma_v: point.sigma_v,
            radiance: point.radiance,
            pixel: point.pixel,
            group: point.group,
            material: material_at(gbuffer, point.pixel),
        }
    }
}

/// The filter weight of eq. 21 between a pixel and a point.
pub fn bilateral_weight(
    sig: &FilterSigmas,
    p_i: Vec3,
    n_i: Vec3,
    f_i: &PixelFeatures,
    point: &FilterPoint,
) -> f32 {
    let spacing = (f_i.spacing * sig.position).max(1e-20);
    let dp = (p_i - point.p).length_squared() / (spacing * spacing);
    let dn = (n_i - point.n).length_squared() / (sig.normal * sig.normal);
    let dmu = (f_i.mu_v - point.mu_v).length_squared()
        / (sig.occluder_direction * sig.occluder_direction);
    let ds = (f_i.sigma_v - point.sigma_v).powi(2) / (sig.occluder_spread * sig.occluder_spread);
    (-0.5 * (dp + dn + dmu + ds)).exp()
}

/// The points eq. 20 reads, bucketed by pixel, each bucket's points
/// side by side in the order they were given: a pixel's window reads one
/// contiguous run per row instead of every point's whole record and its
/// pixel's G-buffer entry.
pub struct FilterPoints {
    grid: PointGrid,
    points: Vec<FilterPoint>,
}

impl FilterPoints {
    pub fn new(gbuffer: &GBuffer, points: &[RadiancePoint]) -> FilterPoints {
        let grid = PointGrid::new(gbuffer.width, gbuffer.height, points);
        let points = grid
            .ids
            .iter()
            .map(|&id| FilterPoint::new(&points[id as usize], gbuffer))
            .collect();
        FilterPoints { grid, points }
    }

    /// The points on pixels within `radius` (a square window) of (x, y),
    /// row by row.
    fn around(&self, x: usize, y: usize, radius: usize) -> impl Iterator<Item = &FilterPoint> + '_ {
        self.grid
            .rows_around(x, y, radius)
            .flat_map(move |r| self.points[r].iter())
    }
}

/// Reconstructed radiance per pixel (texture applied), the same before the
/// texture (what a sub-pixel ray of the pixel's surface reads, see
/// `render::coverage`), the filter's prediction from the other pixels'
/// points alone, and the pixels left without any usable point.
pub struct Reconstruction {
    pub rgb: Vec<Vec3>,
    pub radiance: Vec<Vec3>,
    /// Eq. 20 without the points that sit on the pixel itself (a
    /// leave-one-out prediction; `None` where no other point is usable).
    /// Where a pixel has a point, the difference between the two tells how
    /// well the filter predicts it from its neighbours.
    pub predicted: Vec<Option<Vec3>>,
    pub holes: Vec<usize>,
    /// The filter's [`Filter::local`] pixels (the refinement adds to them).
    pub local: Vec<bool>,
}

/// Material of the surface at the pixel a point sits on: where it was shaded,
/// or for a reused point where it landed, which the cache's z-test and
/// spatial test tie to the same surface.
fn material_at(gbuffer: &GBuffer, pixel: u32) -> Option<usize> {
    let sp = gbuffer.pixels.get(pixel as usize)?.shading.as_ref()?;
    Some(sp.surface.material)
}

/// What eq. 20 reads of the pixels (the points come separately, with
/// their grid).
#[derive(Clone, Copy)]
pub struct Filter<'a> {
    pub gbuffer: &'a GBuffer,
    pub features: &'a [PixelFeatures],
    pub textures: &'a [Vec3],
    /// Per pixel, the radius asked for (clamped to [1, f_max]).
    pub radius_px: &'a [f32],
    pub f_max: f32,
    pub sigmas: &'a FilterSigmas,
    /// Pixels whose points only their own pixel reads (`None`: none): the
    /// points the refinement found its filter cannot predict, which for
    /// the same reason must not predict their neighbours.
    pub local: Option<&'a [bool]>,
}

/// One pixel's filter output.
#[derive(Clone, Copy, Debug)]
pub struct PixelEstimate {
    /// Texture applied (the pixel's direct value where it has no surface).
    pub rgb: Vec3,
    /// Before the texture; `None` for a hole.
    pub radiance: Option<Vec3>,
    /// From the other pixels' points only.
    pub predicted: Option<Vec3>,
}

/// Eq. 20 at pixel `i`: L_i = T_i sum_p W_{p->i} L_p / sum_p W_{p->i}, over
/// the points of the pixel's group within `radius_px(i)` pixels (at most
/// `f_max`), and the same sum without the points on pixel `i`.
pub fn estimate(f: &Filter, points: &FilterPoints, i: usize) -> PixelEstimate {
    let px = &f.gbuffer.pixels[i];
    let Some(sp) = &px.shading else {
        return PixelEstimate {
            rgb: px.direct,
            radiance: Some(Vec3::ZERO),
            predicted: None,
        };
    };
    let w = f.gbuffer.width;
    let group = sp.group();
    let material = Some(sp.surface.material);
    let (x, y) = (i % w, i / w);
    let radius = f.radius_px[i].clamp(1.0, f.f_max).ceil() as usize;
    let (mut sum, mut weight) = (Vec3::ZERO, 0.0f32);
    let (mut own_sum, mut own_weight) = (Vec3::ZERO, 0.0f32);
    let local = |p: &FilterPoint| f.local.is_some_and(|l| l[p.pixel as usize]);
    let mirrored;
    let sigmas = if sp.via_mirror.is_some() {
        mirrored = FilterSigmas {
            position: f.sigmas.position_mirrored,
            ..*f.sigmas
        };
        &mirrored
    } else {
        f.sigmas
    };
    for p in points.around(x, y, radius) {
        if p.group != group || p.material != material || (p.pixel as usize != i && local(p)) {
            continue;
        }
        let wgt = bilateral_weight(sigmas, sp.surface.p, sp.surface.ns, &f.features[i], p);
        sum += p.radiance * wgt;
        weight += wgt;
        if p.pixel as usize == i {
            own_sum += p.radiance * wgt;
            own_weight += wgt;
        }
    }
    let mean = |s: Vec3, w: f32| (w > 1e-6 && s.is_finite()).then(|| s / w);
    let radiance = mean(sum, weight);
    PixelEstimate {
        rgb: radiance.map_or(Vec3::ZERO, |l| l * f.textures[i]),
        radiance,
        predicted: mean(sum - own_sum, weight - own_weight),
    }
}

/// Eq. 20 at every pixel.
pub fn reconstruct(f: &Filter, points: &FilterPoints) -> Reconstruction {
    let results: Vec<PixelEstimate> = (0..f.gbuffer.pixels.len())
        .into_par_iter()
        .map(|i| estimate(f, points, i))
        .collect();
    let holes = results
        .iter()
        .enumerate()
        .filter(|(_, r)| r.radiance.is_none())
        .map(|(i, _)| i)
        .collect();
    Reconstruction {
        rgb: results.iter().map(|r| r.rgb).collect(),
        radiance: results
            .iter()
            .map(|r| r.radiance.unwrap_or(Vec3::ZERO))
            .collect(),
        predicted: results.iter().map(|r| r.predicted).collect(),
        holes,
        local: f
            .local
            .map_or_else(|| vec![false; results.len()], <[bool]>::to_vec),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_finds_points_in_the_window() {
        let mut pts = Vec::new();
        for (i, px) in [0u32, 5, 5, 17, 99].iter().enumerate() {
            pts.push(RadiancePoint {
                pixel: *px,
                radiance: Vec3::splat(i as f32),
                ..RadiancePoint::default()
            });
        }
        let grid = PointGrid::new(10, 10, &pts);
        let mut found: Vec<u32> = grid.around(5, 0, 0).collect();
        found.sort();
        assert_eq!(found, vec![1, 2]);
        let mut near: Vec<u32> = grid.around(6, 1, 1).collect();
        near.sort();
        assert_eq!(near, vec![1, 2, 3]);
        assert_eq!(grid.around(9, 9, 0).collect::<Vec<_>>(), vec![4]);
    }

    /// A row of eight pixels on one flat surface, one point on each, all
    /// of radiance 1 but a bright one on pixel 3.
    fn flat_row() -> (GBuffer, Vec<RadiancePoint>) {
        use crate::shading::gbuffer::GPixel;
        use crate::shading::{RayCounts, ShadingPoint};
        let at = |x: usize| Vec3::new(x as f32, 0.0, 0.0);
        let pixels = (0..8)
            .map(|x| GPixel {
                shading: Some(ShadingPoint::facing_viewer(at(x), 0)),
                ..GPixel::default()
            })
            .collect();
        let gb = GBuffer {
            width: 8,
            height: 1,
            pixels,
            rays: RayCounts::default(),
        };
        let group = gb.pixels[0].shading.unwrap().group();
        let points = (0..8)
            .map(|x| RadiancePoint {
                pixel: x as u32,
                group,
                p: at(x),
                n: Vec3::Z,
                radiance: Vec3::splat(if x == 3 { 100.0 } else { 1.0 }),
                ..RadiancePoint::default()
            })
            .collect();
        (gb, points)
    }

    #[test]
    fn a_local_point_is_read_by_its_own_pixel_alone() {
        let (gb, points) = flat_row();
        let features = vec![
            PixelFeatures {
                spacing: 1.0,
                ..PixelFeatures::default()
            };
            8
        ];
        let textures = vec![Vec3::ONE; 8];
        let radius = vec![3.0f32; 8];
        let mut local = vec![false; 8];
        local[3] = true;
        let sigmas = FilterSigmas::default();
        let blended = Filter {
            gbuffer: &gb,
            features: &features,
            textures: &textures,
            radius_px: &radius,
            f_max: 8.0,
            sigmas: &sigmas,
            local: None,
        };
        let kept_apart = Filter {
            local: Some(&local),
            ..blended
        };
        let grid = FilterPoints::new(&gb, &points);
        let luma = |e: PixelEstimate| e.radiance.unwrap().x;
        // blended, the bright point lifts its neighbours
        assert!(luma(estimate(&blended, &grid, 4)) > 10.0);
        // local, they read only the others; its own pixel still reads it
        let beside = estimate(&kept_apart, &grid, 4);
        assert!((luma(beside) - 1.0).abs() < 1e-6, "{beside:?}");
        assert!((beside.predicted.unwrap().x - 1.0).abs() < 1e-6);
        assert!(luma(estimate(&kept_apart, &grid, 3)) > 10.0);
    }

    #[test]
    fn weight_is_one_for_identical_features_and_falls_off() {
        let s = FilterSigmas::default();
        let f = PixelFeatures {
            mu_v: Vec3::ZERO,
            sigma_v: 0.0,
            spacing: 1.0,
        };
        let p = FilterPoint {
            p: Vec3::ZERO,
            n: Vec3::Z,
            mu_v: Vec3::ZERO,
            sigma_v: 0.0,
            radiance: Vec3::ZERO,
            pixel: 0,
            group: 0,
            material: Some(0),
        };
        assert_eq!(bilateral_weight(&s, Vec3::ZERO, Vec3::Z, &f, &p), 1.0);
        let far = bilateral_weight(&s, Vec3::new(3.0, 0.0, 0.0), Vec3::Z, &f, &p);
        let turned = bilateral_weight(&s, Vec3::ZERO, Vec3::X, &f, &p);
        assert!(far < 0.02 && turned < 0.01, "{far} {turned}");
    }
}
