//! Local frequency bandwidth of the environment ("dome") light, B_L (section
//! 4, "Incident Lighting Bandwidth", Figure 4; FFT details in section 7).
//! Owns the precomputed mip-like hierarchy of local bandwidths of a lat-long
//! luminance image and its query by a cone footprint (mean direction
//! `mu_rho`, half angle `3 sigma_rho`). All bandwidths and frequencies are in
//! cycles per radian on the unit sphere; window sizes are in texels, angles
//! in radians. Directions are in the dome's local frame (the image's frame:
//! row 0 is the +Y pole, `u = 0.5 + atan2(-x, z) / (2 pi)`, `v = acos(y) /
//! pi`); callers rotate world directions into it first. Does not own the
//! image itself, BRDF footprints, visibility or sampling rates.
//!
//! Construction: levels of square windows of `s = 16, 32, 64, ...` texels
//! up to the image height, window centres every `s / 2` texels in `u`
//! (wrapping) and in `v` (windows kept inside the image, the last one flush
//! with the bottom row). Each window's luminance is multiplied by the
//! separable cosine window `w(x) w(y)`, `w(x) = cos(pi x / s)` at texel
//! centres `x` in `(-s/2, s/2)` (the paper's "cosine-windowed Fourier
//! transforms"; not Hann, which is `cos^2`), transformed with a 2D FFT, and
//! the bandwidth is the 95th percentile radius of the 2D power spectrum
//! including DC: the smallest `r` with at least 95% of the power at `|f| <=
//! r`. The window's own leakage of the local mean is removed before the FFT
//! (the FFT sees `w (L - m)` with `m` the window-weighted mean, and DC gets
//! back its exact power `(sum w L)^2`), so a constant patch has bandwidth 0
//! exactly. Bin `(kx, ky)` (cycles per window) maps to `(kx / (s 2 pi
//! sin(theta_c) / W), ky / (s pi / H))` cycles per radian, with `sin(theta_c)`
//! clamped below by the sine of half the window's angular size near the
//! poles. Values are clamped to [`EnvBandwidth::max_frequency`], one sample
//! per texel: `0.5 H / pi`.

use glam::Vec3;
use rayon::prelude::*;
use rustfft::num_complex::Complex;
use rustfft::FftPlanner;
use std::f64::consts::PI as PI64;

/// Smallest window of the hierarchy, in texels (section 7: "for footprints
/// smaller than 16x16 pixels, we return the maximum possible frequency").
pub const MIN_WINDOW: usize = 16;

/// Fraction of the spectrum's power (DC included) below the bandwidth.
pub const POWER_PERCENTILE: f64 = 0.95;

/// One level of the hierarchy: square windows of `size` texels.
#[derive(Clone, Debug)]
struct Level {
    /// Window side in texels.
    size: usize,
    /// Window angular size `size pi / H` (radians, vertical extent).
    angle: f32,
    /// Number of window centres around `u`.
    columns: usize,
    /// Polar angle of each row of window centres, top to bottom.
    row_theta: Vec<f32>,
    /// `(sin, cos)` of each row's polar angle.
    row_sin_cos: Vec<(f32, f32)>,
    /// `u` of column 0's centre; column `i` is at `u0 + i du`.
    u0: f32,
    /// `u` spacing of the columns.
    du: f32,
    /// Unit centre direction of window `row * columns + column`.
    centres: Vec<Vec3>,
    /// Bandwidth of window `row * columns + column` (cycles / radian).
    values: Vec<f32>,
}

/// The environment's local bandwidth hierarchy (Figure 4): precomputed once
/// per environment image, queried per BRDF footprint with
/// [`EnvBandwidth::query`].
#[derive(Clone, Debug)]
pub struct EnvBandwidth {
    height: usize,
    /// The image is constant: every query is 0.
    zero: bool,
    levels: Vec<Level>,
}

impl EnvBandwidth {
    /// The hierarchy of a constant environment, built without an image:
    /// every query returns 0, [`is_zero`](Self::is_zero) is true,
    /// [`levels`](Self::levels) and [`max_frequency`](Self::max_frequency)
    /// are 0.
    pub fn zero() -> Self {
        Self {
            height: 0,
            zero: true,
            levels: Vec::new(),
        }
    }

    /// Precompute the hierarchy of a `width x height` lat-long luminance
    /// image (row-major, row 0 the +Y pole). Non-finite texels count as 0.
    /// A constant image (or an empty one) gives the zero hierarchy at this
    /// resolution; an image less than 16 texels high has no levels and every
    /// query of a non-constant image returns the maximum frequency.
    ///
    /// # Panics
    /// If `luminance.len() != width * height`.
    pub fn new(width: usize, height: usize, luminance: &[f32]) -> Self {
        assert_eq!(
            luminance.len(),
            width * height,
            "luminance has {} texels, expected {width} x {height}",
            luminance.len()
        );
        let texels: Vec<f32> = luminance
            .iter()
            .map(|&l| if l.is_finite() { l } else { 0.0 })
            .collect();
        let mut out = Self {
            height,
            zero: true,
            levels: Vec::new(),
        };
        let (lo, hi) = texels
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &l| {
                (lo.min(l), hi.max(l))
            });
        if texels.is_empty() || hi - lo <= f32::EPSILON * hi.abs().max(lo.abs()) {
            return out;
        }
        out.zero = false;
        let max_frequency = out.max_frequency();
        let mut planner = FftPlanner::<f64>::new();
        let mut size = MIN_WINDOW;
        while size <= height {
            out.levels.push(build_level(
                width,
                height,
                &texels,
                size,
                max_frequency,
                &mut planner,
            ));
            size *= 2;
        }
        out
    }

    /// B_L(mu_rho, 3 sigma_rho): the lighting bandwidth within the cone of
    /// half angle `cone_half_angle` (radians) about `dir_local` (dome frame,
    /// need not be unit), in cycles per radian. The footprint diameter
    /// `d = 2 cone_half_angle` picks the level of the largest window not
    /// larger than the footprint (`s pi / H <= d < 2 s pi / H`; like a mip
    /// level, the footprint spans a few of its windows), and the result is
    /// the maximum over that level's windows whose centres lie within
    /// `cone_half_angle` plus half a window of `dir_local` (at least the
    /// window containing it; section 7, "we conservatively take the
    /// maximum value over the resulting pixels"). Footprints smaller than
    /// a 16-texel window return [`max_frequency`](Self::max_frequency);
    /// footprints at least as large as the largest window (`pi` radians),
    /// i.e. a half angle of `pi / 2` or more (the whole hemisphere, e.g.
    /// Lambert), use the largest level's windows centred in the hemisphere
    /// about `dir_local`. A constant environment gives 0; a zero or
    /// non-finite direction, or a NaN angle, gives the maximum frequency
    /// (conservative).
    pub fn query(&self, dir_local: Vec3, cone_half_angle: f32) -> f32 {
        if self.zero {
            return 0.0;
        }
        let max_frequency = self.max_frequency();
        let d = dir_local.normalize_or_zero();
        if d == Vec3::ZERO || !d.is_finite() || cone_half_angle.is_nan() {
            return max_frequency;
        }
        let half = cone_half_angle.max(0.0);
        let diameter = 2.0 * half;
        let Some(first) = self.levels.first() else {
            return max_frequency;
        };
        if diameter < first.angle {
            return max_frequency;
        }
        let hemisphere = half >= std::f32::consts::FRAC_PI_2;
        let level = if hemisphere {
            self.levels.last().unwrap()
        } else {
            self.levels
                .iter()
                .rev()
                .find(|l| l.angle <= diameter)
                .unwrap_or(first)
        };
        let radius = if hemisphere {
            std::f32::consts::FRAC_PI_2
        } else {
            half + 0.5 * level.angle
        };
        level.max_within(d, radius)
    }

    /// The maximum representable frequency, one sample per texel: 0.5
    /// cycles per texel = `0.5 H / pi` cycles per radian (0 for
    /// [`zero`](Self::zero)).
    pub fn max_frequency(&self) -> f32 {
        (0.5 * self.height as f64 / PI64) as f32
    }

    /// True for a constant environment: every query returns 0.
    pub fn is_zero(&self) -> bool {
        self.zero
    }

    /// Number of levels (window sizes 16, 32, ... up to the image height).
    pub fn levels(&self) -> usize {
        self.levels.len()
    }

    /// Window side in texels of level `level` (`16 << level`), `None` past
    /// the last level.
    pub fn level_size(&self, level: usize) -> Option<usize> {
        self.levels.get(level).map(|l| l.size)
    }
}

impl Level {
    /// Maximum over the windows whose centres are within `radius` radians of
    /// unit direction `d`, and always the window containing `d`.
    fn max_within(&self, d: Vec3, radius: f32) -> f32 {
        let theta = d.y.clamp(-1.0, 1.0).acos();
        let u = 0.5 + (-d.x).atan2(d.z) / std::f32::consts::TAU;
        let cols = self.columns;
        // The window containing d: nearest row, nearest column.
        let (near_row, _) = self
            .row_theta
            .iter()
            .enumerate()
            .map(|(j, &t)| (j, (t - theta).abs()))
            .fold((0, f32::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
        let near_col = ((u - self.u0) / self.du).round().rem_euclid(cols as f32) as usize % cols;
        let mut best = self.values[near_row * cols + near_col];
        let radius = radius.min(std::f32::consts::PI);
        let cos_r = radius.cos() - 1e-5;
        let (sin_t, cos_t) = theta.sin_cos();
        for (j, &tj) in self.row_theta.iter().enumerate() {
            if (tj - theta).abs() > radius + 1e-5 {
                continue;
            }
            let row = &self.values[j * cols..(j + 1) * cols];
            let centres = &self.centres[j * cols..(j + 1) * cols];
            let (sin_j, cos_j) = self.row_sin_cos[j];
            let denom = sin_t * sin_j;
            // cos(distance) = cos_t cos_j + sin_t sin_j cos(dphi) >= cos_r
            // bounds the columns to test; each is then checked exactly.
            let c = if denom > 1e-6 {
                (cos_r - cos_t * cos_j) / denom
            } else {
                -2.0
            };
            if c > 1.0 {
                continue;
            }
            let (lo, hi) = if c <= -1.0 {
                (0, cols as i64 - 1)
            } else {
                let du = c.acos() / std::f32::consts::TAU;
                let lo = ((u - du - self.u0) / self.du).floor() as i64 - 1;
                let hi = ((u + du - self.u0) / self.du).ceil() as i64 + 1;
                if hi - lo + 1 >= cols as i64 {
                    (0, cols as i64 - 1)
                } else {
                    (lo, hi)
                }
            };
            for i in lo..=hi {
                let i = i.rem_euclid(cols as i64) as usize;
                if d.dot(centres[i]) >= cos_r {
                    best = best.max(row[i]);
                }
            }
        }
        best
    }
}

/// One level: window side `size` texels over the whole image.
fn build_level(
    width: usize,
    height: usize,
    texels: &[f32],
    size: usize,
    max_frequency: f32,
    planner: &mut FftPlanner<f64>,
) -> Level {
    let stride = size / 2;
    let columns = width.div_ceil(stride);
    let mut tops: Vec<usize> = (0..)
        .map(|j| j * stride)
        .take_while(|&t| t + size <= height)
        .collect();
    if tops.last().is_some_and(|&t| t + size < height) {
        tops.push(height - size);
    }
    let rows = tops.len();
    let (w, h) = (width as f64, height as f64);
    let row_theta: Vec<f64> = tops
        .iter()
        .map(|&t| (t as f64 + 0.5 * size as f64) / h * PI64)
        .collect();
    let u0 = 0.5 * size as f64 / w;
    let du = stride as f64 / w;
    let centres: Vec<Vec3> = (0..rows * columns)
        .map(|k| {
            let theta = row_theta[k / columns];
            let phi = (u0 + (k % columns) as f64 * du - 0.5) * 2.0 * PI64;
            let (st, ct) = theta.sin_cos();
            Vec3::new((-st * phi.sin()) as f32, ct as f32, (st * phi.cos()) as f32)
        })
        .collect();

    // Separable cosine window at texel centres.
    let window: Vec<f64> = (0..size)
        .map(|i| (PI64 * (i as f64 + 0.5 - 0.5 * size as f64) / size as f64).cos())
        .collect();
    let fft = planner.plan_fft_forward(size);
    // Per row of centres: the spectrum bins sorted by radius (cycles /
    // radian), shared by the row's windows.
    let angle = size as f64 * PI64 / h;
    let min_sin = (0.5 * angle).sin();
    let signed = |k: usize| -> f64 {
        if k <= size / 2 {
            k as f64
        } else {
            k as f64 - size as f64
        }
    };
    let orders: Vec<Vec<(f32, u32)>> = row_theta
        .par_iter()
        .map(|&theta| {
            let fy = h / (size as f64 * PI64);
            let fx = w / (size as f64 * 2.0 * PI64 * theta.sin().max(min_sin));
            let mut bins: Vec<(f32, u32)> = (0..size * size)
                .map(|b| {
                    // Layout after the two passes: b = kx * size + ky.
                    let (kx, ky) = (signed(b / size), signed(b % size));
                    (
                        ((kx * fx).powi(2) + (ky * fy).powi(2)).sqrt() as f32,
                        b as u32,
                    )
                })
                .collect();
            bins.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
            bins
        })
        .collect();

    let scratch_len = fft.get_inplace_scratch_len();
    let values: Vec<f32> = (0..rows * columns)
        .into_par_iter()
        .map_init(
            || {
                (
                    vec![Complex::new(0.0, 0.0); size * size],
                    vec![Complex::new(0.0, 0.0); size * size],
                    vec![Complex::new(0.0, 0.0); scratch_len],
                )
            },
            |(buf, tbuf, scratch), k| {
                let (row, col) = (k / columns, k % columns);
                let top = tops[row];
                let left = col * stride;
                // Window-weighted mean.
                let (mut sum_wl, mut sum_w) = (0.0f64, 0.0f64);
                for y in 0..size {
                    let line = &texels[(top + y) * width..(top + y + 1) * width];
                    for x in 0..size {
                        let wt = window[x] * window[y];
                        let l = line[(left + x) % width] as f64;
                        sum_wl += wt * l;
                        sum_w += wt;
                        buf[y * size + x] = Complex::new(l, 0.0);
                    }
                }
                let mean = sum_wl / sum_w;
                for y in 0..size {
                    for x in 0..size {
                        let b = &mut buf[y * size + x];
                        b.re = window[x] * window[y] * (b.re - mean);
                    }
                }
                // Rows along x, transpose, rows along y.
                fft.process_with_scratch(buf, scratch);
                for y in 0..size {
                    for kx in 0..size {
                        tbuf[kx * size + y] = buf[y * size + kx];
                    }
                }
                fft.process_with_scratch(tbuf, scratch);
                let dc = sum_wl * sum_wl;
                let power = |b: usize| if b == 0 { dc } else { tbuf[b].norm_sqr() };
                let total: f64 = (0..size * size).map(power).sum();
                percentile_radius(&orders[row], power, total).min(max_frequency)
            },
        )
        .collect();

    Level {
        size,
        angle: angle as f32,
        columns,
        row_theta: row_theta.iter().map(|&t| t as f32).collect(),
        row_sin_cos: row_theta
            .iter()
            .map(|&t| (t.sin() as f32, t.cos() as f32))
            .collect(),
        u0: u0 as f32,
        du: du as f32,
        centres,
        values,
    }
}

/// The smallest radius of `order` (bins sorted by radius) at which the
/// cumulative power reaches [`POWER_PERCENTILE`] of `total`; 0 for a window
/// without power.
fn percentile_radius(order: &[(f32, u32)], power: impl Fn(usize) -> f64, total: f64) -> f32 {
    if total.is_nan() || total <= 0.0 || !total.is_finite() {
        return 0.0;
    }
    let target = POWER_PERCENTILE * total;
    let mut cumulative = 0.0;
    for &(r, b) in order {
        cumulative += power(b as usize);
        if cumulative >= target {
            return r;
        }
    }
    order.last().map_or(0.0, |o| o.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::{FRAC_PI_2, PI, TAU};
    use std::time::Instant;

    const W: usize = 512;
    const H: usize = 256;

    fn uv_dir(u: f32, v: f32) -> Vec3 {
        let phi = (u - 0.5) * TAU;
        let (st, ct) = (v * PI).sin_cos();
        Vec3::new(-st * phi.sin(), ct, st * phi.cos())
    }

    fn map(f: impl Fn(f32, f32) -> f32) -> Vec<f32> {
        (0..W * H)
            .map(|k| {
                let (i, j) = (k % W, k / W);
                f((i as f32 + 0.5) / W as f32, (j as f32 + 0.5) / H as f32)
            })
            .collect()
    }

    /// Cone half angle that selects the level of window side `s` texels:
    /// a footprint diameter of 1.5 windows.
    fn half_for(s: usize) -> f32 {
        0.75 * s as f32 * PI / H as f32
    }

    /// Bandwidth of the window of level `level` whose centre is nearest to
    /// `d` (brute force).
    fn nearest_window(bw: &EnvBandwidth, level: usize, d: Vec3) -> f32 {
        let l = &bw.levels[level];
        let k = (0..l.centres.len())
            .max_by(|&a, &b| d.dot(l.centres[a]).total_cmp(&d.dot(l.centres[b])))
            .unwrap();
        l.values[k]
    }

    /// Reference query: brute force over all windows of the level.
    fn reference_query(bw: &EnvBandwidth, d: Vec3, half: f32) -> f32 {
        if 2.0 * half < bw.levels[0].angle {
            return bw.max_frequency();
        }
        let hemi = half >= FRAC_PI_2;
        let l = if hemi {
            bw.levels.last().unwrap()
        } else {
            // Window sizes double: the level with s <= d < 2 s.
            let k = ((2.0 * half / bw.levels[0].angle).log2().floor() as usize)
                .min(bw.levels.len() - 1);
            &bw.levels[k]
        };
        let r = if hemi {
            FRAC_PI_2
        } else {
            half + 0.5 * l.angle
        };
        let d = d.normalize();
        let mut best = nearest_window(
            bw,
            bw.levels.iter().position(|x| x.size == l.size).unwrap(),
            d,
        );
        for (c, v) in l.centres.iter().zip(&l.values) {
            if d.dot(*c).clamp(-1.0, 1.0).acos() <= r - 1e-4 {
                best = best.max(*v);
            }
        }
        best
    }

    fn level_of(bw: &EnvBandwidth, s: usize) -> usize {
        bw.levels.iter().position(|l| l.size == s).unwrap()
    }

    #[test]
    fn constant_map_is_zero_everywhere() {
        for value in [0.0, 3.0, 1e6] {
            let bw = EnvBandwidth::new(W, H, &vec![value; W * H]);
            assert!(bw.is_zero());
            for &(u, v) in &[(0.5, 0.5), (0.1, 0.01), (0.9, 0.99), (0.3, 0.0)] {
                for half in [0.0, 0.01, 0.1, 0.5, 1.0, FRAC_PI_2, 3.0] {
                    assert_eq!(bw.query(uv_dir(u, v), half), 0.0);
                }
            }
            assert_eq!(bw.max_frequency(), 0.5 * H as f32 / PI);
        }
        let z = EnvBandwidth::zero();
        assert!(z.is_zero());
        assert_eq!(z.levels(), 0);
        assert_eq!(z.query(Vec3::Y, 0.001), 0.0);
        assert_eq!(z.query(Vec3::Z, 2.0), 0.0);
    }

    /// The FFT path itself (not the constant short-cut) gives 0 on a
    /// constant patch: the window's leakage of the mean is removed.
    #[test]
    fn constant_patches_of_a_nonconstant_map_are_zero() {
        // Constant except for one texel at the bottom-right.
        let mut lum = vec![2.5; W * H];
        lum[W * H - 1] = 3.0;
        let bw = EnvBandwidth::new(W, H, &lum);
        assert!(!bw.is_zero());
        assert_eq!(bw.levels(), 5);
        for (li, l) in bw.levels.iter().enumerate() {
            if l.size == H {
                continue;
            }
            // Windows in the top rows never see the odd texel.
            let cols = l.columns;
            for (k, v) in l.values[..cols].iter().enumerate() {
                assert_eq!(*v, 0.0, "level {li} window {k}");
            }
        }
        assert_eq!(bw.query(Vec3::Y, 0.3), 0.0);
    }

    #[test]
    fn cosine_in_v_measures_its_frequency() {
        // cos(2 pi n v): n / pi cycles per radian; n s / H cycles per window.
        for &(n, s) in &[(8.0f32, 64usize), (16.0, 32), (16.0, 64), (4.0, 128)] {
            let lum = map(|_, v| 1.0 + 0.8 * (TAU * n * v).cos());
            let bw = EnvBandwidth::new(W, H, &lum);
            let expected = n / PI;
            let resolution = H as f32 / (s as f32 * PI);
            let eq = uv_dir(0.5, 0.5);
            let window = nearest_window(&bw, level_of(&bw, s), eq);
            let query = bw.query(eq, half_for(s));
            eprintln!(
                "v: n {n} s {s}: expected {expected:.3}, window {window:.3}, query {query:.3}, resolution {resolution:.3}"
            );
            assert!(
                (window - expected).abs() <= resolution,
                "{window} vs {expected}"
            );
            assert!(
                (query - expected).abs() <= resolution,
                "{query} vs {expected}"
            );
        }
    }

    #[test]
    fn cosine_in_u_measures_its_frequency() {
        // cos(2 pi n u): n / (2 pi sin theta) cycles per radian.
        for &(n, s, v) in &[
            (16.0f32, 64usize, 0.5f32),
            (32.0, 32, 0.5),
            (16.0, 128, 0.5),
            (16.0, 64, 0.375),
            // 8 cycles per window: fine enough to see the 1 / sin(theta).
            (32.0, 128, 0.25),
        ] {
            let lum = map(|u, _| 1.0 + 0.8 * (TAU * n * u).cos());
            let bw = EnvBandwidth::new(W, H, &lum);
            let sin_t = (v * PI).sin();
            let expected = n / (TAU * sin_t);
            // Horizontal frequency resolution: 1 cycle per window width.
            let resolution = W as f32 / (s as f32 * TAU * sin_t);
            let d = uv_dir(0.5, v);
            let window = nearest_window(&bw, level_of(&bw, s), d);
            let query = bw.query(d, half_for(s));
            eprintln!(
                "u: n {n} s {s} v {v}: expected {expected:.3}, window {window:.3}, query {query:.3}, resolution {resolution:.3}"
            );
            assert!(
                (window - expected).abs() <= resolution,
                "{window} vs {expected}"
            );
            // The query also sees windows nearer the poles, where the same
            // pattern has more cycles per radian: bound it by the pattern's
            // frequency at the footprint's most polar latitude.
            assert!(query >= window);
            let reach = half_for(s) + 0.5 * s as f32 * PI / H as f32;
            // Window centres stay half a window away from the poles.
            let half_window = 0.5 * s as f32 * PI / H as f32;
            let sin_min = (v * PI - reach).max(half_window).sin();
            let bound = (n + W as f32 / s as f32) / (TAU * sin_min);
            assert!(query <= bound, "{query} > {bound}");
        }
    }

    #[test]
    fn bright_disc_raises_the_bandwidth_near_it() {
        let disc = uv_dir(0.25, 0.4);
        // Smooth sky gradient plus a small bright disc (radius 0.05 rad).
        let lum = map(|u, v| {
            let d = uv_dir(u, v);
            let sky = 1.0 + 0.5 * d.y;
            if d.dot(disc).clamp(-1.0, 1.0).acos() < 0.05 {
                50.0
            } else {
                sky
            }
        });
        let bw = EnvBandwidth::new(W, H, &lum);
        let far = uv_dir(0.75, 0.6);
        let sky = EnvBandwidth::new(W, H, &map(|u, v| 1.0 + 0.5 * uv_dir(u, v).y));
        for s in [16usize, 32, 64, 128] {
            let half = half_for(s);
            let near_q = bw.query(disc, half);
            let far_q = bw.query(far, half);
            let sky_q = sky.query(far, half);
            let resolution = H as f32 / (s as f32 * PI);
            eprintln!("disc s {s}: near {near_q:.3} far {far_q:.3} sky {sky_q:.3}");
            assert!(near_q > 3.0 * far_q.max(resolution), "{near_q} vs {far_q}");
            assert!(far_q <= resolution, "{far_q}");
            assert!(sky_q <= resolution, "{sky_q}");
            assert_eq!(far_q, sky_q);
        }
    }

    #[test]
    fn footprint_selects_the_level() {
        let lum = map(|u, v| {
            let d = uv_dir(u, v);
            1.0 + (9.0 * d.x).sin() * (5.0 * d.z).cos()
                + if (u * 40.0) as i32 % 2 == 0 { 0.5 } else { 0.0 }
        });
        let bw = EnvBandwidth::new(W, H, &lum);
        let maxf = bw.max_frequency();
        assert_eq!(maxf, 0.5 * 256.0 / PI);
        // Tiny footprints: below a 16-texel window.
        let min_half = 0.5 * 16.0 * PI / H as f32;
        for half in [0.0, -1.0, 1e-4, 0.05, min_half * 0.99] {
            assert_eq!(bw.query(uv_dir(0.3, 0.5), half), maxf, "{half}");
        }
        assert!(bw.query(uv_dir(0.3, 0.5), min_half * 1.01) < maxf);
        // Huge footprints use the top level.
        let top = bw.levels.last().unwrap();
        assert_eq!(top.size, H);
        for d in [Vec3::Z, Vec3::Y, Vec3::new(0.3, -0.8, 0.2)] {
            let hemi: f32 = top
                .centres
                .iter()
                .zip(&top.values)
                .filter(|(c, _)| d.normalize().dot(**c) >= -1e-4)
                .map(|(_, v)| *v)
                .fold(0.0, f32::max);
            for half in [FRAC_PI_2, 2.0, PI, 10.0] {
                assert_eq!(bw.query(d, half), hemi);
            }
        }
        // Everything in between matches a brute-force reference.
        let mut k = 0u32;
        let mut rnd = || {
            k = k.wrapping_mul(1664525).wrapping_add(1013904223);
            (k >> 8) as f32 / (1u32 << 24) as f32
        };
        for _ in 0..2000 {
            let u = rnd();
            let v = if rnd() < 0.3 { 0.05 * rnd() } else { rnd() };
            let d = uv_dir(u, v);
            let half = rnd() * 1.6;
            let q = bw.query(d, half);
            let r = reference_query(&bw, d, half);
            assert_eq!(q, r, "dir {d} half {half}");
        }
    }

    #[test]
    fn finite_everywhere() {
        let mut spike = vec![0.0; W * H];
        spike[3] = 1e6;
        spike[W * 128 + 200] = 1e6;
        let mut nonfinite = map(|u, v| u + v);
        nonfinite[10] = f32::NAN;
        nonfinite[W * 255 + 7] = f32::INFINITY;
        let maps = [
            vec![0.0; W * H],
            spike,
            map(|u, v| ((u * 1e4).sin() * (v * 7e3).cos()).abs()),
            nonfinite,
        ];
        for lum in &maps {
            let bw = EnvBandwidth::new(W, H, lum);
            let maxf = bw.max_frequency();
            for l in &bw.levels {
                assert!(l
                    .values
                    .iter()
                    .all(|v| v.is_finite() && (0.0..=maxf).contains(v)));
            }
            let dirs = [
                Vec3::Y,
                -Vec3::Y,
                Vec3::new(1e-4, 1.0, 0.0),
                Vec3::new(0.0, -1.0, 1e-6),
                Vec3::new(-1.0, 0.0, 0.0),
                Vec3::new(0.0, 0.0, -1.0),
                uv_dir(0.999, 0.001),
                Vec3::ZERO,
                Vec3::splat(f32::NAN),
            ];
            for d in dirs {
                for half in [
                    0.0,
                    0.1,
                    0.2,
                    0.4,
                    0.8,
                    1.5,
                    FRAC_PI_2,
                    4.0,
                    f32::NAN,
                    f32::INFINITY,
                ] {
                    let q = bw.query(d, half);
                    assert!(q.is_finite() && (0.0..=maxf).contains(&q), "{d} {half} {q}");
                }
            }
        }
        // The spike raises the bandwidth around it, at the pole too.
        let bw = EnvBandwidth::new(W, H, &maps[1]);
        assert!(bw.query(uv_dir(3.5 / W as f32, 0.5 / H as f32), 0.3) > 0.0);
        // A tiny image: no levels, max frequency.
        let tiny = EnvBandwidth::new(8, 4, &(0..32).map(|i| i as f32).collect::<Vec<_>>());
        assert_eq!(tiny.levels(), 0);
        assert_eq!(tiny.query(Vec3::Z, 3.0), tiny.max_frequency());
    }

    #[test]
    fn build_is_fast_and_query_is_cheap() {
        let lum = map(|u, v| ((u * 97.0).sin() * (v * 53.0).cos()).abs() + u);
        let t = Instant::now();
        let bw = EnvBandwidth::new(W, H, &lum);
        let build = t.elapsed();
        let t = Instant::now();
        let mut acc = 0.0;
        let n = 200_000;
        for i in 0..n {
            let f = i as f32 / n as f32;
            acc += bw.query(uv_dir(f * 37.0 % 1.0, f), 0.05 + 0.6 * (f * 13.0 % 1.0));
        }
        let per_query = t.elapsed() / n;
        eprintln!("build {build:?}, query {per_query:?} ({acc})");
        assert!(build.as_secs_f64() < 1.0, "{build:?}");
    }
}
