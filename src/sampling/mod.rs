//! Screen-space sampling (section 5.1): where radiance points go.
//!
//! Owns: the initial uniform sparse points, the splat of the density that
//! existing points already cover, and rejection sampling of new points from
//! the difference (a density of 1 yields exactly one point, 0 none). Does not
//! own the densities themselves (the frequency analysis gives them) or the
//! shading of points.

use glam::Vec2;
use serde::Serialize;

use crate::math::sampler::Rng;

/// Where a frame samples and how many sub-pixel rays a pixel takes.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct SamplingSettings {
    /// Samples per pixel: `mis`'s camera samples (each one MIS pair), and
    /// the sparse modes' sub-pixel rays per environment, texture and
    /// boundary pixel.
    pub spp: u32,
    /// Seeds every sampler (with the frame and the pixel).
    pub seed: u32,
    /// Stride of the initial uniform radiance points, pixels (density
    /// 1 / stride^2).
    pub init_stride: usize,
    /// Boundary pixels (silhouettes, seams, horizon) are the mean of `spp`
    /// sub-pixel rays (`render::coverage`); off, each shows its centre's
    /// surface.
    pub coverage: bool,
}

/// Largest `--init-stride` accepted (pixels).
pub const MAX_INIT_STRIDE: usize = 64;

impl Default for SamplingSettings {
    fn default() -> Self {
        SamplingSettings {
            spp: 16,
            seed: 0,
            init_stride: 4,
            coverage: true,
        }
    }
}

impl SamplingSettings {
    /// The first setting out of range, by its flag.
    pub fn validate(&self) -> Result<(), String> {
        if self.spp == 0 {
            return Err("--spp must be at least 1".into());
        }
        if !(1..=MAX_INIT_STRIDE).contains(&self.init_stride) {
            return Err(format!(
                "--init-stride {} must be in [1, {MAX_INIT_STRIDE}]",
                self.init_stride
            ));
        }
        Ok(())
    }
}

/// Pixels of the initial uniform sampling: one jittered pixel per
/// `stride x stride` cell (density 1 / stride^2), deterministic per frame.
pub fn initial_pixels(
    width: usize,
    height: usize,
    stride: usize,
    seed: u32,
    frame: i64,
) -> Vec<(usize, usize)> {
    let stride = stride.max(1);
    let mut out = Vec::with_capacity(width.div_ceil(stride) * height.div_ceil(stride));
    for cy in 0..height.div_ceil(stride) {
        for cx in 0..width.div_ceil(stride) {
            let mut rng = Rng::new(
                ((seed as u64) << 32) ^ (frame as u64),
                ((cy * width.div_ceil(stride) + cx) as u64) << 1 | 1,
            );
            let w = stride.min(width - cx * stride);
            let h = stride.min(height - cy * stride);
            let x = cx * stride + ((rng.next_f32() * w as f32) as usize).min(w - 1);
            let y = cy * stride + ((rng.next_f32() * h as f32) as usize).min(h - 1);
            out.push((x, y));
        }
    }
    out
}

/// The radius (pixels) of the disc one point covers at `density` points per
/// pixel: pi r^2 density = 1.
pub fn coverage_radius(density: f32) -> f32 {
    (1.0 / (std::f32::consts::PI * density.max(1e-6))).sqrt()
}

/// Splats the density existing points already provide: each point spreads one
/// unit of "points" uniformly over the disc it covers (radius from the
/// density it was placed for), so a region sampled at density d reads d.
pub fn covered_density(
    width: usize,
    height: usize,
    points: impl Iterator<Item = (Vec2, f32)>,
) -> Vec<f32> {
    let mut covered = vec![0.0f32; width * height];
    for (raster, density) in points {
        splat(&mut covered, width, height, raster, density);
    }
    covered
}

/// Adds one point placed for `density` at `raster`: one unit spread
/// uniformly over the pixel centres of the disc it covers.
fn splat(covered: &mut [f32], width: usize, height: usize, raster: Vec2, density: f32) {
    let r = coverage_radius(density).max(0.5);
    let (x0, x1) = (
        (raster.x - r).floor().max(0.0) as usize,
        ((raster.x + r).ceil() as usize).min(width),
    );
    let (y0, y1) = (
        (raster.y - r).floor().max(0.0) as usize,
        ((raster.y + r).ceil() as usize).min(height),
    );
    // count the pixel centres inside the disc so the splat sums to one point
    let inside = |x: usize, y: usize| {
        (Vec2::new(x as f32 + 0.5, y as f32 + 0.5) - raster).length_squared() <= r * r
    };
    let n = (y0..y1)
        .flat_map(|y| (x0..x1).map(move |x| (x, y)))
        .filter(|&(x, y)| inside(x, y))
        .count();
    if n == 0 {
        let (x, y) = (raster.x as usize, raster.y as usize);
        if x < width && y < height {
            covered[y * width + x] += 1.0;
        }
        return;
    }
    let share = 1.0 / n as f32;
    for y in y0..y1 {
        for x in x0..x1 {
            if inside(x, y) {
                covered[y * width + x] += share;
            }
        }
    }
}

/// Side (pixels) of the cells [`thin_to_density`] counts points in: large
/// enough that a cell's fractional target rounds up by a few percent, small
/// enough to follow the density's changes across the screen.
pub const THINNING_CELL: usize = 8;

/// Thins candidate points to a target density: in each
/// [`THINNING_CELL`]-square cell of the screen, the candidates are taken in
/// the given order (best first) until the cell holds the number of points
/// its density asks for (the sum over its pixels, rounded up); `forced`
/// candidates are always kept, and count. A cell holding fewer candidates
/// than it asks for keeps them all. Candidates are (pixel, forced);
/// returns the keep flags, in the candidates' order.
pub fn thin_to_density(
    width: usize,
    height: usize,
    density: &[f32],
    candidates: impl Iterator<Item = (usize, bool)>,
) -> Vec<bool> {
    let cells_x = width.div_ceil(THINNING_CELL);
    let cell_of =
        |pixel: usize| (pixel / width / THINNING_CELL) * cells_x + (pixel % width) / THINNING_CELL;
    let mut target = vec![0.0f64; cells_x * height.div_ceil(THINNING_CELL)];
    for (pixel, &d) in density.iter().enumerate() {
        target[cell_of(pixel)] += d.max(0.0) as f64;
    }
    let mut room: Vec<usize> = target.iter().map(|t| t.ceil() as usize).collect();
    candidates
        .map(|(pixel, forced)| {
            let cell = cell_of(pixel);
            let keep = forced || room[cell] > 0;
            if keep {
                room[cell] = room[cell].saturating_sub(1);
            }
            keep
        })
        .collect()
}

/// Rejection sampling of new points: pixel i gets one if a uniform number is
/// below `density[i] - covered[i]` (clamped to [0, 1]): a remaining density of
/// 1 always yields one point, 0 never does.
pub fn rejection_sample(density: &[f32], covered: &[f32], seed: u32, frame: i64) -> Vec<usize> {
    let mut rng = Rng::new(((seed as u64) << 32) ^ (frame as u64) ^ 0x5eed_0000_0000, 7);
    let mut out = Vec::new();
    for (i, (&d, &c)) in density.iter().zip(covered).enumerate() {
        let remaining = (d - c).clamp(0.0, 1.0);
        let u = rng.next_f32();
        if remaining >= 1.0 || u < remaining {
            out.push(i);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn initial_pixels_one_per_cell() {
        let px = initial_pixels(37, 21, 4, 1, 3);
        assert_eq!(px.len(), 10 * 6);
        for &(x, y) in &px {
            assert!(x < 37 && y < 21);
        }
        assert_eq!(px, initial_pixels(37, 21, 4, 1, 3), "deterministic");
    }

    #[test]
    fn rejection_sampling_expected_count_is_the_summed_density() {
        let n = 200_000;
        let density: Vec<f32> = (0..n).map(|i| (i % 100) as f32 / 99.0).collect();
        let covered = vec![0.0; n];
        let expected: f32 = density.iter().sum();
        let got = rejection_sample(&density, &covered, 3, 1).len() as f32;
        // binomial std is below sqrt(n)/2 ~ 224
        assert!((got - expected).abs() < 5.0 * 224.0, "{got} vs {expected}");
        // density 1 always, 0 never
        let ones = rejection_sample(&[1.0; 100], &[0.0; 100], 1, 1);
        assert_eq!(ones.len(), 100);
        assert!(rejection_sample(&[0.0; 100], &[0.0; 100], 1, 1).is_empty());
        // covered density is subtracted
        assert!(rejection_sample(&[1.0; 100], &[1.0; 100], 1, 1).is_empty());
    }

    #[test]
    fn thinning_keeps_what_the_density_asks_for() {
        let (w, h) = (64, 64);
        // every pixel holds a candidate, the target is 1/4 on the left half
        // and 1 on the right
        let density: Vec<f32> = (0..w * h)
            .map(|i| if i % w < w / 2 { 0.25 } else { 1.0 })
            .collect();
        let keep = thin_to_density(w, h, &density, (0..w * h).map(|i| (i, false)));
        let kept = |left: bool| {
            (0..w * h)
                .filter(|&i| keep[i] && ((i % w) < w / 2) == left)
                .count() as f32
        };
        let half = (w * h / 2) as f32;
        assert_eq!(kept(true) / half, 0.25);
        assert_eq!(kept(false) / half, 1.0);
        // the first candidates of a cell are the ones kept
        assert!(keep[0] && !keep[7 * w + 7]);
        // forced candidates are always kept, others not where nothing is asked
        let zero = vec![0.0; w * h];
        let all = thin_to_density(w, h, &zero, (0..w * h).map(|i| (i, true)));
        assert!(all.iter().all(|&k| k));
        let none = thin_to_density(w, h, &zero, (0..w * h).map(|i| (i, false)));
        assert!(none.iter().all(|&k| !k));
    }

    #[test]
    fn splatting_a_uniform_sampling_reads_its_density() {
        let (w, h) = (64, 64);
        let pts: Vec<(Vec2, f32)> = initial_pixels(w, h, 4, 2, 1)
            .into_iter()
            .map(|(x, y)| (Vec2::new(x as f32 + 0.5, y as f32 + 0.5), 1.0 / 16.0))
            .collect();
        let total: f32 = covered_density(w, h, pts.iter().copied()).iter().sum();
        assert!(
            (total - pts.len() as f32).abs() < 0.05 * pts.len() as f32,
            "{total} vs {}",
            pts.len()
        );
        let covered = covered_density(w, h, pts.into_iter());
        let interior: Vec<f32> = (8..56)
            .flat_map(|y| (8..56).map(move |x| (x, y)))
            .map(|(x, y)| covered[y * w + x])
            .collect();
        let mean = interior.iter().sum::<f32>() / interior.len() as f32;
        assert!(
            (mean - 1.0 / 16.0).abs() < 0.01,
            "mean covered density {mean}"
        );
    }
}
