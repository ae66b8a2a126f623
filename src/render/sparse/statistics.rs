//! Stage 4 of a sparse frame: the visibility statistics of the known points
//! (initial and reused) upsampled to every pixel, the screen-space
//! bandwidth B_S of each pixel (eq. 7-8) and its density (section 7), and
//! the pixels where rejection sampling asks for a new point because the
//! known points do not cover the density yet.

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use super::surfaces::PixelInfo;
use crate::camera::Camera;
use crate::frequency::{occluded_bandwidths, pixel_density, ChainInputs, ChainParams};
use crate::integrate::point::{light_bandwidth, PointContext, RadiancePoint};
use crate::material::cone::brdf_cone;
use crate::reconstruct::{PixelFeatures, PointGrid};
use crate::render::params::RenderParams;
use crate::sampling::{covered_density, rejection_sample};
use crate::shading::{shading_frame, GBuffer, ShadingPoint};

/// What stage 4 gives per pixel: the upsampled statistics, B_S and the
/// density (points per pixel asked for).
#[derive(Clone)]
pub(super) struct Statistics {
    pub upsampled: Vec<Upsampled>,
    pub b_s: Vec<f32>,
    pub density: Vec<f32>,
}

impl Statistics {
    /// The points the frame asks for: its density summed over the pixels
    /// with a surface, where a pixel the refinement gave a point of its own
    /// (among `points`) counts as one.
    pub fn target_points<'a>(
        &self,
        gb: &GBuffer,
        points: impl Iterator<Item = &'a RadiancePoint>,
    ) -> usize {
        let mut ask: Vec<f64> = self.density.iter().map(|&d| d as f64).collect();
        for p in points.filter(|p| p.refined) {
            ask[p.pixel as usize] = 1.0;
        }
        ask.iter()
            .zip(&gb.pixels)
            .filter(|(_, p)| p.shading.is_some())
            .map(|(d, _)| d)
            .sum::<f64>()
            .ceil() as usize
    }

    /// Mean density over the pixels with a surface.
    pub fn mean_density(&self, gb: &GBuffer) -> f64 {
        let (mut sum, mut count) = (0.0f64, 0usize);
        for (d, _) in self
            .density
            .iter()
            .zip(&gb.pixels)
            .filter(|(_, p)| p.shading.is_some())
        {
            sum += *d as f64;
            count += 1;
        }
        sum / count.max(1) as f64
    }
}

/// The pixels (with a surface, holding no known point) where rejection
/// sampling asks for a new point: the density is not covered yet by the
/// `known` points, each standing for its own density around its pixel.
pub(super) fn new_point_pixels(
    gb: &GBuffer,
    density: &[f32],
    known: &[RadiancePoint],
    seed: u32,
    frame: i64,
) -> Vec<usize> {
    let (w, h) = (gb.width, gb.height);
    let mut taken = vec![false; w * h];
    for p in known {
        taken[p.pixel as usize] = true;
    }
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
    rejection_sample(density, &covered, seed, frame)
        .into_iter()
        .filter(|&i| !taken[i] && gb.pixels[i].shading.is_some())
        .collect()
}

/// Visibility statistics at a pixel, bilaterally upsampled from points.
#[derive(Clone, Copy, Default)]
pub(super) struct Upsampled {
    pub features: PixelFeatures,
    /// Occlusion ratio around the pixel (NaN: no point near).
    pub occlusion: f32,
    pub inv_t_min: f32,
}

/// The bilateral upsampling of points' visibility statistics to pixels,
/// over a square window of `radius` pixels whose screen weight is a
/// Gaussian of standard deviation `radius / 2`.
pub(super) struct Upsampler {
    /// The points in pixel order (the order the window visits them in), so
    /// that a window reads them from contiguous memory.
    points: Vec<RadiancePoint>,
    grid: PointGrid,
    radius: usize,
    /// A window holding more points than this shrinks (never below half
    /// its radius): the points a window of `radius` holds at the density
    /// of the initial points, twice over. Where reused points crowd the
    /// initial ones, the statistics then stay as local, and as cheap, as
    /// the initial points alone would make them.
    most_points: usize,
    /// Per window radius r (index r - 1), the screen weight at each offset
    /// (|dx|, |dy|) within it, a Gaussian of standard deviation r / 2:
    /// points sit on pixel centres, so the offsets are whole pixels.
    screen_weights: Vec<Vec<f32>>,
}

impl Upsampler {
    /// `radius`: the window's radius in pixels, `stride`: the initial
    /// points' spacing (the window's point budget, `most_points`).
    pub fn new(
        gb: &GBuffer,
        mut points: Vec<RadiancePoint>,
        radius: usize,
        stride: usize,
    ) -> Upsampler {
        points.sort_by_key(|p| p.pixel);
        let grid = PointGrid::new(gb.width, gb.height, &points);
        let screen_weights = (1..=radius).map(screen_weights).collect();
        let side = (2 * radius + 1) as f64;
        Upsampler {
            points,
            grid,
            radius,
            most_points: (2.0 * side * side / (stride * stride).max(1) as f64).ceil() as usize,
            screen_weights,
        }
    }

    /// The radius of the window at (x, y): `radius`, or less where the
    /// window holds more than `most_points` points (the count falls with
    /// the square of the radius).
    fn radius_at(&self, x: usize, y: usize) -> usize {
        let count = self.grid.count_around(x, y, self.radius);
        if count <= self.most_points {
            return self.radius;
        }
        let shrink = (self.most_points as f64 / count as f64).sqrt();
        ((self.radius as f64 * shrink).floor() as usize).clamp(self.radius.div_ceil(2), self.radius)
    }

    /// The statistics at pixel `i` of `gb`.
    pub fn at(&self, gb: &GBuffer, i: usize) -> Upsampled {
        let none = Upsampled {
            occlusion: f32::NAN,
            ..Upsampled::default()
        };
        let Some(sp) = &gb.pixels[i].shading else {
            return none;
        };
        let (x, y) = (i % gb.width, i / gb.width);
        let radius = self.radius_at(x, y);
        let side = radius + 1;
        let screen_weights = &self.screen_weights[radius - 1];
        let (mut wsum, mut mu, mut sv, mut inv_t, mut ratio) =
            (0.0f32, Vec3::ZERO, 0.0f32, 0.0f32, 0.0f32);
        // relative to the distance from the eye: the world origin is no scale
        let scale = sp.distance.max(1e-30);
        for id in self.grid.around(x, y, radius) {
            let p = &self.points[id as usize];
            if p.group != sp.group() {
                continue;
            }
            let (px, py) = (p.pixel as usize % gb.width, p.pixel as usize / gb.width);
            let w_screen = screen_weights[py.abs_diff(y) * side + px.abs_diff(x)];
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
}

/// The screen weights of a window of `radius` pixels, by offset (|dx|,
/// |dy|): a Gaussian of standard deviation `radius / 2`.
fn screen_weights(radius: usize) -> Vec<f32> {
    let r = radius as f32 * 0.5;
    let side = radius + 1;
    (0..side * side)
        .map(|k| {
            let (dx, dy) = ((k % side) as f32, (k / side) as f32);
            let d2 = dx.powi(2) + dy.powi(2);
            (-0.5 * d2 / (r * r)).exp()
        })
        .collect()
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

impl Statistics {
    /// Per pixel: the visibility statistics upsampled from the `known`
    /// points, the screen bandwidth B_S (eq. 7-8) and its density (section 7).
    pub fn measure(
        gb: &GBuffer,
        ctx: &PointContext,
        params: &RenderParams,
        camera: &Camera,
        info: &[PixelInfo],
        known: Vec<RadiancePoint>,
        stride: usize,
    ) -> Statistics {
        let (w, h) = (camera.width, camera.height);
        let n = w * h;
        let upsampler = Upsampler::new(gb, known, 2 * stride, stride);
        let up: Vec<Upsampled> = (0..n)
            .into_par_iter()
            .map(|i| upsampler.at(gb, i))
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
        Statistics {
            upsampled: up,
            b_s,
            density,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shading::{GPixel, RayCounts};

    #[test]
    fn a_window_crowded_past_the_initial_density_shrinks() {
        let (w, stride) = (64usize, 4usize);
        let gb = GBuffer {
            width: w,
            height: w,
            pixels: vec![GPixel::default(); w * w],
            rays: RayCounts::default(),
        };
        let every = |step: usize| -> Upsampler {
            let points = (0..w)
                .step_by(step)
                .flat_map(|y| (0..w).step_by(step).map(move |x| (y * w + x) as u32))
                .map(|pixel| RadiancePoint {
                    pixel,
                    ..RadiancePoint::default()
                })
                .collect();
            Upsampler::new(&gb, points, 2 * stride, stride)
        };
        // the initial points' density: 25 points in the window, the full radius
        assert_eq!(every(stride).radius_at(32, 32), 2 * stride);
        // four times that: 81 points shrink the window to 25 again
        let dense = every(2);
        assert_eq!(dense.radius_at(32, 32), 5);
        assert!(dense.grid.count_around(32, 32, 5) <= dense.most_points);
        // never below half the radius
        assert_eq!(every(1).radius_at(32, 32), stride);
    }
}
