//! The distant environment light: a lat-long RGB radiance image (or a
//! constant) at infinity, with USD's dome-light orientation, and its
//! importance sampling.
//!
//! Conventions (light space = the dome's local frame, +Y up):
//! - row 0 of the image is the +Y pole: `v = acos(d.y) / pi`;
//! - `u = 0.5 + atan2(-d.x, d.z) / (2 pi)`: the centre column faces +Z,
//!   `u = 0.25` faces +X, `u = 0.75` faces -X, the left/right edge -Z;
//! - texel (x, y) covers `[x, x+1]/W x [y, y+1]/H`, centre at `(x + 0.5)/W`;
//! - radiance = texel x color x intensity x 2^exposure, applied at build.
//!
//! `eval` is bilinear (wrapping in u, clamping in v). Sampling uses a
//! piecewise-bilinear pdf in uv on the dual grid of texel centres, so that
//! it is proportional to the luminance of `eval` itself (up to the smooth
//! sin(theta) factor; this is what Mitsuba's hierarchical warp does): the
//! corner weight of texel (x, y) is its luminance times sin(theta) of its
//! row centre (never 0, also on the rows next to the poles). A cell spans
//! adjacent texel centres: `W` cells per row (u wraps), `H - 1` full rows
//! plus the half rows `v < 0.5/H` and `v > 1 - 0.5/H`, where `eval` clamps
//! v and the cell is constant in v. A cell is chosen with a
//! [`PiecewiseConstant2D`] over cell integrals (mean corner weight x cell
//! area), then a point inside it from the bilinear density of its corners
//! (pbrt-v4's `SampleBilinear`). The pdf is exactly the density of the
//! samples, continuous, > 0 exactly where `eval` is > 0 (poles aside), and
//! `luminance(eval) / pdf` varies only with sin(theta) across a cell, also
//! over the edge of a small bright lamp. `sample` returns `eval` and `pdf`
//! of its own direction bit for bit, as MIS requires.
//!
//! This module does not own visibility, MIS or the USD parsing of the dome.

use crate::light::distribution::{sample_bilinear, sample_bilinear_x8, PiecewiseConstant2D};
use crate::light::LightError;
use crate::math::trig;
use crate::math::warp::{sample_uniform_sphere, uniform_sphere_pdf};
use crate::math::{luminance, ONE_MINUS_EPSILON};
use glam::{Mat3, Vec2, Vec3};
use rayon::prelude::*;
use std::f32::consts::{FRAC_1_PI, PI, TAU};
use std::path::Path;
use wide::f32x8;

/// A direction drawn from the environment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnvSample {
    /// Unit direction towards the environment, world space.
    pub wi: Vec3,
    /// `eval(wi)`.
    pub radiance: Vec3,
    /// `pdf(wi)`, solid angle, > 0.
    pub pdf: f32,
}

/// A texel this many times the map's mean radiance is a lamp
/// ([`EnvMap::lamps`]).
pub const LAMP_CONTRAST: f32 = 20.0;

/// Two lamps are apart by more than this (radians, 5 degrees).
pub const LAMP_SEPARATION: f32 = 0.0873;

/// Environment (dome) light.
#[derive(Clone, Debug)]
pub struct EnvMap {
    source: Source,
    world_from_light: Mat3,
    light_from_world: Mat3,
}

#[derive(Clone, Debug)]
enum Source {
    Constant(Vec3),
    /// Boxed: the map's tables are a few hundred bytes of handles.
    LatLong(Box<LatLong>),
}

#[derive(Clone, Debug)]
struct LatLong {
    width: usize,
    height: usize,
    /// Radiance and pdf weight of each texel, side by side: `eval`, `pdf`
    /// and `sample` read both at the same texels.
    texels: Vec<Texel>,
    /// Cell choice: `(height + 1)` rows of `width` cells (see the module
    /// doc), weighted by their integral of the bilinear pdf. The pdf takes
    /// a cell's probability from here, as drawn.
    cells: PiecewiseConstant2D,
    /// Per cell, row by row as `cells`: what the solid-angle density of a
    /// direction in it is besides its bilinear weight and its polar sine
    /// ([`cell_density`]), so that a density costs one read and one
    /// division.
    cell_density: Vec<f32>,
    /// The sampled direction's angles by table ([`CellAngles`]); `None` for
    /// maps too coarse for its short series.
    angles: Option<CellAngles>,
}

/// Sines and cosines at the start of every cell column (azimuth) and cell
/// row (polar angle): a direction drawn inside a cell is the cell's start
/// plus an offset below one cell's angle, whose sine and cosine a short
/// series gives, so the draw needs no `sin_cos` of its own.
#[derive(Clone, Debug)]
struct CellAngles {
    /// `(sin, cos)` of `phi = 2 pi (iu + 0.5) / width - pi` per column.
    columns: Vec<(f32, f32)>,
    /// `(sin, cos)` of `theta = pi v0` per cell row, and the row's span
    /// `pi (v1 - v0)`.
    rows: Vec<(f32, f32, f32)>,
}

/// Largest cell angle (radians) the series of [`sin_cos_small`] serves:
/// their first omitted terms, `d^7 / 5040` and `d^6 / 720`, stay below 2e-9
/// there, under an f32 ulp of the results.
const MAX_CELL_ANGLE: f64 = 0.1;

/// `(sin d, cos d)` for `0 <= d <= MAX_CELL_ANGLE`, by their Taylor series.
fn sin_cos_small(d: f32) -> (f32, f32) {
    let d2 = d * d;
    let sin = d * (1.0 - d2 * (1.0 / 6.0) * (1.0 - d2 * (1.0 / 20.0)));
    let cos = 1.0 - d2 * 0.5 * (1.0 - d2 * (1.0 / 12.0) * (1.0 - d2 * (1.0 / 30.0)));
    (sin, cos)
}

/// `(sin (a + d), cos (a + d))` from those of `a` and `d`.
fn sin_cos_sum((sa, ca): (f32, f32), (sd, cd): (f32, f32)) -> (f32, f32) {
    (sa * cd + ca * sd, ca * cd - sa * sd)
}

/// [`sin_cos_small`] of eight lanes.
fn sin_cos_small_x8(d: f32x8) -> (f32x8, f32x8) {
    let (one, d2) = (f32x8::ONE, d * d);
    let c = f32x8::splat;
    let sin = d * (one - d2 * c(1.0 / 6.0) * (one - d2 * c(1.0 / 20.0)));
    let cos = one - d2 * c(0.5) * (one - d2 * c(1.0 / 12.0) * (one - d2 * c(1.0 / 30.0)));
    (sin, cos)
}

/// [`sin_cos_sum`] of eight lanes.
fn sin_cos_sum_x8((sa, ca): (f32x8, f32x8), (sd, cd): (f32x8, f32x8)) -> (f32x8, f32x8) {
    (sa * cd + ca * sd, ca * cd - sa * sd)
}

/// One texel: its radiance and its luminance x sin(theta of its row
/// centre), the corner weight of the bilinear pdf. Aligned to 16 bytes so a
/// texel never straddles two cache lines.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(16))]
struct Texel {
    radiance: Vec3,
    weight: f32,
}

/// Where a lat-long position falls between texel centres: its cell (see
/// the module doc), the texels at the cell's corners `[(0,0), (1,0), (0,1),
/// (1,1)]` (columns wrapped, rows clamped) and the bilinear fractions.
/// Shared by `eval` and `pdf`, so that they interpolate alike.
#[derive(Clone, Copy)]
struct Corners {
    cell: [usize; 2],
    texels: [usize; 4],
    frac: Vec2,
}

impl EnvMap {
    /// A uniform environment of the given radiance, sampled uniformly over
    /// the sphere (negative or NaN components become 0).
    pub fn constant(radiance: Vec3) -> Self {
        let fix = |x: f32| if x > 0.0 { x.min(f32::MAX) } else { 0.0 };
        let radiance = Vec3::new(fix(radiance.x), fix(radiance.y), fix(radiance.z));
        Self::with_source(Source::Constant(radiance))
    }

    /// A lat-long map from `width x height` texels in scanline order (row 0
    /// = +Y pole), scaled by `color * intensity * 2^exposure`.
    pub fn from_pixels(
        width: usize,
        height: usize,
        rgb: Vec<Vec3>,
        color: Vec3,
        intensity: f32,
        exposure: f32,
    ) -> Result<Self, LightError> {
        Self::build(
            Path::new("<pixels>"),
            width,
            height,
            rgb,
            color,
            intensity,
            exposure,
        )
    }

    /// Loads the first layer with R, G and B channels (f16, f32 or u32; any
    /// alpha is ignored) of a lat-long EXR file, scaled by
    /// `color * intensity * 2^exposure`.
    pub fn load(
        path: impl AsRef<Path>,
        color: Vec3,
        intensity: f32,
        exposure: f32,
    ) -> Result<Self, LightError> {
        let path = path.as_ref();
        let (width, height, rgb) = read_exr_rgb(path)?;
        Self::build(path, width, height, rgb, color, intensity, exposure)
    }

    fn build(
        path: &Path,
        width: usize,
        height: usize,
        mut rgb: Vec<Vec3>,
        color: Vec3,
        intensity: f32,
        exposure: f32,
    ) -> Result<Self, LightError> {
        if height == 0 || width != 2 * height {
            return Err(LightError::NotLatLong {
                path: path.into(),
                width,
                height,
            });
        }
        if rgb.len() != width * height {
            let reason = format!("{} texels for {width}x{height}", rgb.len());
            return Err(LightError::Unsupported {
                path: path.into(),
                reason,
            });
        }
        check_texels(path, width, &rgb)?;
        let scale = color * intensity * exposure.exp2();
        if !scale.is_finite() || scale.min_element() < 0.0 {
            return Err(LightError::BadScale {
                path: path.into(),
                color: color.to_array(),
                intensity,
                exposure,
            });
        }
        // Scaling finite texels may still overflow: saturate instead.
        rgb.par_iter_mut()
            .for_each(|t| *t = (*t * scale).min(Vec3::splat(f32::MAX)));
        Ok(Self::with_source(Source::LatLong(Box::new(LatLong::new(
            width, height, rgb,
        )))))
    }

    fn with_source(source: Source) -> Self {
        Self {
            source,
            world_from_light: Mat3::IDENTITY,
            light_from_world: Mat3::IDENTITY,
        }
    }

    /// Sets the dome's world transform. Only its rotation matters: the
    /// columns are Gram-Schmidt orthonormalized (scale and shear dropped), a
    /// mirroring transform (negative determinant) stays mirroring, and a
    /// degenerate matrix (zero, NaN, rank < 2) leaves the identity.
    pub fn set_world_from_light(&mut self, m: Mat3) {
        self.world_from_light = orthonormalize(m).unwrap_or(Mat3::IDENTITY);
        self.light_from_world = self.world_from_light.transpose();
    }

    /// The orthonormal world-from-light rotation in use.
    pub fn world_from_light(&self) -> Mat3 {
        self.world_from_light
    }

    /// The inverse of [`Self::world_from_light`].
    pub fn light_from_world(&self) -> Mat3 {
        self.light_from_world
    }

    /// True for [`Self::constant`] maps.
    pub fn is_constant(&self) -> bool {
        matches!(self.source, Source::Constant(_))
    }

    /// Image width in texels (1 for a constant map).
    pub fn width(&self) -> usize {
        match &self.source {
            Source::Constant(_) => 1,
            Source::LatLong(m) => m.width,
        }
    }

    /// Image height in texels (1 for a constant map).
    pub fn height(&self) -> usize {
        match &self.source {
            Source::Constant(_) => 1,
            Source::LatLong(m) => m.height,
        }
    }

    /// Radiance of texel (x, y), scale applied; coordinates are clamped.
    pub fn texel(&self, x: usize, y: usize) -> Vec3 {
        match &self.source {
            Source::Constant(l) => *l,
            Source::LatLong(m) => m.texel(x.min(m.width - 1), y.min(m.height - 1)),
        }
    }

    /// The map's lamps: light-space directions of up to `most` texels at least
    /// [`LAMP_CONTRAST`] times the map's mean radiance (luminance), the
    /// brightest first, each more than [`LAMP_SEPARATION`] radians from the
    /// ones before it (a lamp's other texels). None for a constant map.
    pub fn lamps(&self, most: usize) -> Vec<Vec3> {
        let Source::LatLong(m) = &self.source else {
            return Vec::new();
        };
        let (w, h) = (m.width, m.height);
        let threshold = (LAMP_CONTRAST as f64 * self.mean_luminance()) as f32;
        let mut bright: Vec<(f32, usize)> = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let l = luminance(m.texel(x, y));
                if l >= threshold && l > 0.0 {
                    bright.push((l, y * w + x));
                }
            }
        }
        bright.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        let mut lamps: Vec<Vec3> = Vec::new();
        for (_, i) in bright {
            let d = self.texel_light_direction(i % w, i / w);
            if lamps.iter().all(|l| l.dot(d) < LAMP_SEPARATION.cos()) {
                lamps.push(d);
                if lamps.len() == most {
                    break;
                }
            }
        }
        lamps
    }

    /// Mean luminance over the sphere: texels weighted by their solid angle
    /// (sin theta).
    pub fn mean_luminance(&self) -> f64 {
        let (w, h) = (self.width(), self.height());
        let (mut sum, mut weight) = (0.0f64, 0.0f64);
        for y in 0..h {
            let sin = (std::f64::consts::PI * (y as f64 + 0.5) / h as f64).sin();
            for x in 0..w {
                sum += luminance(self.texel(x, y)) as f64 * sin;
                weight += sin;
            }
        }
        if weight > 0.0 {
            sum / weight
        } else {
            0.0
        }
    }

    /// World direction through the centre of texel (x, y).
    pub fn texel_direction(&self, x: usize, y: usize) -> Vec3 {
        self.world_from_light * self.texel_light_direction(x, y)
    }

    /// Light-space direction through the centre of texel (x, y).
    fn texel_light_direction(&self, x: usize, y: usize) -> Vec3 {
        let (w, h) = (self.width() as f32, self.height() as f32);
        Self::uv_to_direction(Vec2::new((x as f32 + 0.5) / w, (y as f32 + 0.5) / h))
    }

    /// Lat-long coordinates in [0, 1]^2 of a unit light-space direction.
    /// theta is atan2(sin theta, cos theta) rather than acos(y): one
    /// branch-free routine for both angles, and exact near the poles where
    /// acos loses digits.
    pub fn direction_to_uv(d: Vec3) -> Vec2 {
        let u = 0.5 + trig::atan2(-d.x, d.z) * (1.0 / TAU);
        // atan2 = +pi (exactly -Z) gives u = 1: wrap onto the left edge.
        let u = if u >= 1.0 { u - 1.0 } else { u.max(0.0) };
        let sin_theta = (d.x * d.x + d.z * d.z).sqrt();
        Vec2::new(u, (trig::atan2(sin_theta, d.y) * FRAC_1_PI).min(1.0))
    }

    /// Unit light-space direction of lat-long coordinates.
    pub fn uv_to_direction(uv: Vec2) -> Vec3 {
        Self::uv_to_direction_and_sin_theta(uv).0
    }

    /// [`Self::uv_to_direction`] and the sine of the polar angle it used.
    fn uv_to_direction_and_sin_theta(uv: Vec2) -> (Vec3, f32) {
        let (sin_p, cos_p) = ((uv.x - 0.5) * TAU).sin_cos();
        let (sin_t, cos_t) = (uv.y * PI).sin_cos();
        (Vec3::new(-sin_t * sin_p, cos_t, sin_t * cos_p), sin_t)
    }

    /// Radiance arriving from world direction `dir` (need not be unit;
    /// a zero or non-finite direction gives 0).
    pub fn eval(&self, dir: Vec3) -> Vec3 {
        match &self.source {
            Source::Constant(l) => *l,
            Source::LatLong(m) => match (self.light_from_world * dir).try_normalize() {
                Some(d) => m.bilinear(&m.corners(Self::direction_to_uv(d))),
                None => Vec3::ZERO,
            },
        }
    }

    /// `(eval(dir), pdf(dir))`, finding the direction's texels once for both.
    pub fn eval_and_pdf(&self, dir: Vec3) -> (Vec3, f32) {
        match &self.source {
            Source::Constant(l) => (*l, uniform_sphere_pdf()),
            Source::LatLong(m) => match (self.light_from_world * dir).try_normalize() {
                Some(d) => {
                    let c = m.corners(Self::direction_to_uv(d));
                    (m.bilinear(&c), Self::solid_angle_pdf(m, &c, d))
                }
                None => (Vec3::ZERO, 0.0),
            },
        }
    }

    /// [`Self::eval_and_pdf`] of each of `dirs` into `out` (same length), bit
    /// for bit, the directions' change of frame, normalisation and lat-long
    /// mapping eight at a time ([`trig::atan2_x8`]).
    pub fn eval_and_pdf_many(&self, dirs: &[Vec3], out: &mut [(Vec3, f32)]) {
        assert_eq!(dirs.len(), out.len(), "eval_and_pdf_many: lengths differ");
        let Source::LatLong(m) = &self.source else {
            for (o, d) in out.iter_mut().zip(dirs) {
                *o = self.eval_and_pdf(*d);
            }
            return;
        };
        for (dc, oc) in dirs.chunks(8).zip(out.chunks_mut(8)) {
            let (d, corners) = self.corners_x8(m, dc, true);
            for (o, (c, d)) in oc.iter_mut().zip(corners.iter().zip(d)) {
                *o = match c {
                    Some(c) => (m.bilinear(c), Self::solid_angle_pdf(m, c, d)),
                    None => (Vec3::ZERO, 0.0),
                };
            }
        }
    }

    /// [`Self::eval`] of each of `dirs` into `out` (same length), bit for
    /// bit, the directions mapped eight at a time as in
    /// [`Self::eval_and_pdf_many`].
    pub fn eval_many(&self, dirs: &[Vec3], out: &mut [Vec3]) {
        assert_eq!(dirs.len(), out.len(), "eval_many: lengths differ");
        let Source::LatLong(m) = &self.source else {
            for (o, d) in out.iter_mut().zip(dirs) {
                *o = self.eval(*d);
            }
            return;
        };
        for (dc, oc) in dirs.chunks(8).zip(out.chunks_mut(8)) {
            let (_, corners) = self.corners_x8(m, dc, false);
            for (o, c) in oc.iter_mut().zip(&corners) {
                *o = c.as_ref().map_or(Vec3::ZERO, |c| m.bilinear(c));
            }
        }
    }

    /// Up to eight world directions in light space (normalised) and the
    /// corners of those that normalise, their texels (and with `density`
    /// the cells' probabilities) asked for together before any is read.
    fn corners_x8(
        &self,
        m: &LatLong,
        dirs: &[Vec3],
        density: bool,
    ) -> ([Vec3; 8], [Option<Corners>; 8]) {
        let (d, uv, valid) = self.light_directions_x8(dirs);
        let mut corners = [None; 8];
        for (k, c) in corners[..dirs.len()].iter_mut().enumerate() {
            if valid[k] {
                let found = m.corners(uv[k]);
                m.prefetch_texels(&found);
                if density {
                    m.prefetch_density(&found);
                }
                *c = Some(found);
            }
        }
        (d, corners)
    }

    /// Up to eight world directions in light space, normalised, with their
    /// lat-long positions and whether they normalise at all: what
    /// `light_from_world * dir`, `try_normalize` and [`Self::direction_to_uv`]
    /// give lane by lane, bit for bit.
    fn light_directions_x8(&self, dirs: &[Vec3]) -> ([Vec3; 8], [Vec2; 8], [bool; 8]) {
        let lane = |f: &dyn Fn(Vec3) -> f32| {
            f32x8::from(std::array::from_fn::<f32, 8, _>(|k| {
                dirs.get(k).map_or(1.0, |d| f(*d))
            }))
        };
        let m = &self.light_from_world;
        let row = |c: usize| {
            let (a, b, e) = (m.x_axis[c], m.y_axis[c], m.z_axis[c]);
            lane(&|d| d.x) * f32x8::splat(a)
                + lane(&|d| d.y) * f32x8::splat(b)
                + lane(&|d| d.z) * f32x8::splat(e)
        };
        let (x, y, z) = (row(0), row(1), row(2));
        let rcp = f32x8::ONE / (x * x + y * y + z * z).sqrt();
        let valid = rcp.is_finite() & rcp.simd_gt(f32x8::ZERO);
        let (x, y, z) = (x * rcp, y * rcp, z * rcp);
        let u = f32x8::splat(0.5) + trig::atan2_x8(-x, z) * f32x8::splat(1.0 / TAU);
        let u = u
            .simd_ge(f32x8::ONE)
            .select(u - f32x8::ONE, u.max(f32x8::ZERO));
        let sin_theta = (x * x + z * z).sqrt();
        let v = (trig::atan2_x8(sin_theta, y) * f32x8::splat(FRAC_1_PI)).min(f32x8::ONE);
        let (x, y, z, u, v) = (
            x.to_array(),
            y.to_array(),
            z.to_array(),
            u.to_array(),
            v.to_array(),
        );
        let valid = valid.to_array();
        (
            std::array::from_fn(|k| Vec3::new(x[k], y[k], z[k])),
            std::array::from_fn(|k| Vec2::new(u[k], v[k])),
            std::array::from_fn(|k| valid[k] != 0.0),
        )
    }

    /// Draws a world direction from `u` in [0, 1)^2, with its radiance
    /// and density read off the cell it was drawn in (the texels and the
    /// fractions `eval` and `pdf` find again from the direction, up to
    /// rounding); `None` only for a direction the pdf cannot represent
    /// (exactly at a pole).
    pub fn sample(&self, u: Vec2) -> Option<EnvSample> {
        match &self.source {
            Source::Constant(l) => Some(EnvSample {
                wi: sample_uniform_sphere(u),
                radiance: *l,
                pdf: uniform_sphere_pdf(),
            }),
            Source::LatLong(m) => {
                let (uv, c) = m.sample_uv(u);
                self.sample_drawn(m, uv, &c)
            }
        }
    }

    /// [`Self::sample`] of each of `us` into `out` (same length), bit for
    /// bit, eight at a time through the bilinear warp
    /// ([`sample_bilinear_x8`]).
    pub fn sample_many(&self, us: &[Vec2], out: &mut [Option<EnvSample>]) {
        assert_eq!(us.len(), out.len(), "sample_many: lengths differ");
        let Source::LatLong(m) = &self.source else {
            for (o, u) in out.iter_mut().zip(us) {
                *o = self.sample(*u);
            }
            return;
        };
        for (uc, oc) in us.chunks(8).zip(out.chunks_mut(8)) {
            // lanes past the chunk warp a flat cell, unread
            let (mut r, mut w) = ([Vec2::splat(0.5); 8], [[1.0f32; 4]; 8]);
            let mut drawn = [([0usize; 2], [0usize; 4]); 8];
            let mut chosen = [([0usize; 2], 0.0f32, Vec2::ZERO); 8];
            m.cells.sample_discrete_many(uc, &mut chosen[..uc.len()]);
            // every lane's texels and density asked for before any is read,
            // so that their cache misses overlap
            for (k, &([iu, iv], _, rk)) in chosen[..uc.len()].iter().enumerate() {
                let texels = m.cell_texels(iu, iv);
                m.prefetch_texel_indices(&texels);
                m.prefetch_cell_density([iu, iv]);
                (r[k], drawn[k]) = (rk, ([iu, iv], texels));
            }
            for (wk, (_, texels)) in w.iter_mut().zip(&drawn[..uc.len()]) {
                *wk = m.cell_corners_at(texels);
            }
            let p = sample_bilinear_x8(r, w);
            let Some(angles) = &m.angles else {
                for (k, o) in oc.iter_mut().enumerate() {
                    let (uv, c) = m.at_drawn(drawn[k].0, drawn[k].1, p[k]);
                    *o = self.sample_drawn(m, uv, &c);
                }
                continue;
            };
            let cells = std::array::from_fn(|k| drawn[k].0);
            let (wi, sin_theta) = self.drawn_directions_x8(m, angles, &cells, &p);
            for (k, o) in oc.iter_mut().enumerate() {
                let c = Corners {
                    cell: drawn[k].0,
                    texels: drawn[k].1,
                    frac: p[k],
                };
                *o = wi[k].and_then(|wi| Self::sample_read_off(m, &c, wi, sin_theta[k]));
            }
        }
    }

    /// The world directions, where they normalise, and the sines of the
    /// polar angles of eight points drawn at fractions `p` of `cells`: what
    /// [`LatLong::direction_in_cell`], `world_from_light *` and
    /// `try_normalize` give lane by lane, bit for bit (the same IEEE
    /// operations in the same order).
    fn drawn_directions_x8(
        &self,
        m: &LatLong,
        angles: &CellAngles,
        cells: &[[usize; 2]; 8],
        p: &[Vec2; 8],
    ) -> ([Option<Vec3>; 8], [f32; 8]) {
        let lanes = |f: &dyn Fn(usize) -> f32| f32x8::from(std::array::from_fn::<f32, 8, _>(f));
        let column = |k: usize| angles.columns[cells[k][0]];
        let row = |k: usize| angles.rows[cells[k][1]];
        let d_phi = lanes(&|k| p[k].x) * f32x8::splat(TAU / m.width as f32);
        let (sin_p, cos_p) = sin_cos_sum_x8(
            (lanes(&|k| column(k).0), lanes(&|k| column(k).1)),
            sin_cos_small_x8(d_phi),
        );
        let span = lanes(&|k| row(k).2);
        let (sin_t, cos_t) = sin_cos_sum_x8(
            (lanes(&|k| row(k).0), lanes(&|k| row(k).1)),
            sin_cos_small_x8(lanes(&|k| p[k].y) * span),
        );
        let sin_t = sin_t.max(f32x8::ZERO);
        let d = [-sin_t * sin_p, cos_t, sin_t * cos_p];
        let w = &self.world_from_light;
        let world = |c: usize| {
            f32x8::splat(w.x_axis[c]) * d[0]
                + f32x8::splat(w.y_axis[c]) * d[1]
                + f32x8::splat(w.z_axis[c]) * d[2]
        };
        let (x, y, z) = (world(0), world(1), world(2));
        let rcp = f32x8::ONE / (x * x + y * y + z * z).sqrt();
        let valid = (rcp.is_finite() & rcp.simd_gt(f32x8::ZERO)).to_array();
        let (x, y, z) = (
            (x * rcp).to_array(),
            (y * rcp).to_array(),
            (z * rcp).to_array(),
        );
        (
            std::array::from_fn(|k| (valid[k] != 0.0).then(|| Vec3::new(x[k], y[k], z[k]))),
            sin_t.to_array(),
        )
    }

    /// The sample at lat-long `uv`, drawn at `c`: its world direction, and
    /// the radiance and density read off the cell.
    fn sample_drawn(&self, m: &LatLong, uv: Vec2, c: &Corners) -> Option<EnvSample> {
        let (d, sin_theta) = m.direction_in_cell(c.cell[0], c.cell[1], c.frac, uv);
        let wi = (self.world_from_light * d).try_normalize()?;
        Self::sample_read_off(m, c, wi, sin_theta)
    }

    /// The sample towards `wi`, drawn at `c` with polar sine `sin_theta`:
    /// its radiance and density read off the cell (none where the density
    /// is 0).
    fn sample_read_off(m: &LatLong, c: &Corners, wi: Vec3, sin_theta: f32) -> Option<EnvSample> {
        let pdf = Self::pdf_at(m, c, sin_theta.min(1.0));
        (pdf > 0.0).then(|| EnvSample {
            wi,
            radiance: m.bilinear(c),
            pdf,
        })
    }

    /// Solid-angle density of [`Self::sample`] for world direction `dir`:
    /// `pdf_uv / (2 pi^2 sin theta)`, 0 exactly at the poles.
    pub fn pdf(&self, dir: Vec3) -> f32 {
        match &self.source {
            Source::Constant(_) => uniform_sphere_pdf(),
            Source::LatLong(m) => match (self.light_from_world * dir).try_normalize() {
                Some(d) => Self::solid_angle_pdf(m, &m.corners(Self::direction_to_uv(d)), d),
                None => 0.0,
            },
        }
    }

    /// The density of unit light-space direction `d`, whose texels are `c`.
    fn solid_angle_pdf(m: &LatLong, c: &Corners, d: Vec3) -> f32 {
        Self::pdf_at(m, c, (d.x * d.x + d.z * d.z).sqrt().min(1.0))
    }

    /// The solid-angle density at the direction whose texels are `c` and
    /// whose polar angle has sine `sin_theta`: the uv density over the
    /// Jacobian `2 pi^2 sin theta`, 0 at the poles.
    fn pdf_at(m: &LatLong, c: &Corners, sin_theta: f32) -> f32 {
        if sin_theta <= 0.0 {
            return 0.0;
        }
        let pdf = m.pdf_uv_over_2_pi2(c) / sin_theta;
        if pdf.is_finite() {
            pdf
        } else {
            0.0
        }
    }
}

impl LatLong {
    fn new(width: usize, height: usize, texels: Vec<Vec3>) -> Self {
        let texels: Vec<Texel> = texels
            .par_chunks(width)
            .enumerate()
            .flat_map_iter(|(y, row)| {
                let sin_theta = ((y as f32 + 0.5) / height as f32 * PI).sin();
                row.iter().map(move |&t| Texel {
                    radiance: t,
                    weight: luminance(t) * sin_theta,
                })
            })
            .collect();
        let mut map = Self {
            width,
            height,
            texels,
            // Replaced below, once the corner weights can be looked up.
            cells: PiecewiseConstant2D::new(&[1.0], 1, 1),
            cell_density: Vec::new(),
            angles: None,
        };
        let integrals: Vec<f32> = (0..width * (height + 1))
            .into_par_iter()
            .map(|k| {
                let (iu, iv) = (k % width, k / width);
                let mean = map
                    .cell_corners(iu, iv)
                    .iter()
                    .map(|&w| w as f64)
                    .sum::<f64>()
                    / 4.0;
                let (v0, v1) = map.cell_rows(iv);
                // In units of a texel's area.
                (mean * ((v1 - v0) * height as f32) as f64).min(f32::MAX as f64) as f32
            })
            .collect();
        map.cells = PiecewiseConstant2D::new(&integrals, width, height + 1);
        map.angles = map.cell_angles();
        let row_density: Vec<f64> = (0..=height)
            .map(|iv| {
                let (v0, v1) = map.cell_rows(iv);
                map.cells.marginal_pmf(iv) as f64 * width as f64 / (v1 - v0) as f64
            })
            .collect();
        map.cell_density = (0..width * (height + 1))
            .into_par_iter()
            .map(|k| {
                // the inverse of `cell_index`
                let (iu, iv) = (k % width, k / width);
                let cell_pdf = map.cells.conditional_pmf(iu, iv) * row_density[iv];
                cell_density(cell_pdf, map.cell_corners(iu, iv))
            })
            .collect();
        map
    }

    fn texel(&self, x: usize, y: usize) -> Vec3 {
        self.texels[y * self.width + x].radiance
    }

    /// Texel indices at the corners of cell `(iu, iv)`: columns `iu`,
    /// `iu + 1` (wrapping) and rows `iv - 1`, `iv` (clamped, as `eval`
    /// does; equal in the half rows).
    fn cell_texels(&self, iu: usize, iv: usize) -> [usize; 4] {
        let (w, h) = (self.width, self.height);
        let c1 = if iu + 1 == w { 0 } else { iu + 1 };
        let r0 = iv.saturating_sub(1).min(h - 1) * w;
        let r1 = iv.min(h - 1) * w;
        [r0 + iu, r0 + c1, r1 + iu, r1 + c1]
    }

    /// Corner weights `[w(0,0), w(1,0), w(0,1), w(1,1)]` of cell `(iu, iv)`.
    fn cell_corners(&self, iu: usize, iv: usize) -> [f32; 4] {
        self.cell_corners_at(&self.cell_texels(iu, iv))
    }

    /// The weights of a cell's corner `texels`.
    fn cell_corners_at(&self, texels: &[usize; 4]) -> [f32; 4] {
        texels.map(|i| self.texels[i].weight)
    }

    /// Asks the cache for the corner texels of `c` ahead of their reads.
    fn prefetch_texels(&self, c: &Corners) {
        self.prefetch_texel_indices(&c.texels);
    }

    /// Asks the cache for `texels` ahead of their reads.
    fn prefetch_texel_indices(&self, texels: &[usize; 4]) {
        for &i in texels {
            crate::math::prefetch(&self.texels[i]);
        }
    }

    /// The cell, corner texels and fractions of `uv` (see [`Corners`]).
    fn corners(&self, uv: Vec2) -> Corners {
        let (w, h) = (self.width as i64, self.height as i64);
        let x = uv.x * self.width as f32 - 0.5;
        let y = uv.y * self.height as f32 - 0.5;
        let (xi, yi) = (floor_i64(x), floor_i64(y));
        let (x0, y0) = (xi as f32, yi as f32);
        // x0 is in [-1, w - 1] for u in [0, 1]; anything else wraps too.
        let iu = if (0..w).contains(&xi) {
            xi
        } else {
            xi.rem_euclid(w)
        } as usize;
        let iv = (yi + 1).clamp(0, h) as usize;
        Corners {
            cell: [iu, iv],
            texels: self.cell_texels(iu, iv),
            frac: Vec2::new(x - x0, y - y0),
        }
    }

    /// The cells' start angles, for maps whose cells span at most
    /// [`MAX_CELL_ANGLE`] each way.
    fn cell_angles(&self) -> Option<CellAngles> {
        let (w, h) = (self.width as f64, self.height as f64);
        if std::f64::consts::TAU / w > MAX_CELL_ANGLE || std::f64::consts::PI / h > MAX_CELL_ANGLE {
            return None;
        }
        let sin_cos = |a: f64| (a.sin() as f32, a.cos() as f32);
        let columns = (0..self.width)
            .map(|iu| sin_cos(std::f64::consts::TAU * (iu as f64 + 0.5) / w - std::f64::consts::PI))
            .collect();
        let rows = (0..=self.height)
            .map(|iv| {
                let (v0, v1) = self.cell_rows(iv);
                let (s, c) = sin_cos(std::f64::consts::PI * v0 as f64);
                (s, c, (std::f64::consts::PI * (v1 - v0) as f64) as f32)
            })
            .collect();
        Some(CellAngles { columns, rows })
    }

    /// The unit light-space direction, and the sine of its polar angle, of
    /// the point at fractions `p` of cell `(iu, iv)`: what
    /// `uv_to_direction_and_sin_theta` gives at the point's uv, from the
    /// tables where the map has them.
    fn direction_in_cell(&self, iu: usize, iv: usize, p: Vec2, uv: Vec2) -> (Vec3, f32) {
        let Some(a) = &self.angles else {
            return EnvMap::uv_to_direction_and_sin_theta(uv);
        };
        let d_phi = p.x * (TAU / self.width as f32);
        let (sin_p, cos_p) = sin_cos_sum(a.columns[iu], sin_cos_small(d_phi));
        let (s0, c0, span) = a.rows[iv];
        let (sin_t, cos_t) = sin_cos_sum((s0, c0), sin_cos_small(p.y * span));
        // (the series keeps sin theta >= 0 on [0, pi]: a row starts at
        // v0 >= 0 and spans at most MAX_CELL_ANGLE)
        let sin_t = sin_t.max(0.0);
        (Vec3::new(-sin_t * sin_p, cos_t, sin_t * cos_p), sin_t)
    }

    /// The v interval of cell row `iv`: between the centres of texel rows
    /// `iv - 1` and `iv`, cut at the poles.
    fn cell_rows(&self, iv: usize) -> (f32, f32) {
        let h = self.height as f32;
        (
            ((iv as f32 - 0.5) / h).max(0.0),
            ((iv as f32 + 0.5) / h).min(1.0),
        )
    }

    /// Draws lat-long coordinates from the piecewise-bilinear density, with
    /// the cell, corner texels and fractions they were drawn at.
    fn sample_uv(&self, u: Vec2) -> (Vec2, Corners) {
        let ([iu, iv], _, r) = self.cells.sample_discrete(u);
        let texels = self.cell_texels(iu, iv);
        let p = sample_bilinear(r, self.cell_corners_at(&texels));
        self.at_drawn([iu, iv], texels, p)
    }

    /// The lat-long position and corners of the point at fractions `p` of
    /// cell `(iu, iv)`, whose corner texels are `texels`.
    fn at_drawn(&self, [iu, iv]: [usize; 2], texels: [usize; 4], p: Vec2) -> (Vec2, Corners) {
        // f64: at large widths f32 would quantize the offset in the cell.
        let x = (iu as f64 + 0.5 + p.x as f64) / self.width as f64;
        let x = if x >= 1.0 { x - 1.0 } else { x };
        let (v0, v1) = self.cell_rows(iv);
        let y = v0 as f64 + p.y as f64 * (v1 - v0) as f64;
        let uv = Vec2::new(
            (x as f32).min(ONE_MINUS_EPSILON),
            (y as f32).clamp(0.0, 1.0),
        );
        // in a half row at a pole both texel rows are the same, so the
        // fraction along v changes neither the radiance nor the pdf
        let c = Corners {
            cell: [iu, iv],
            texels,
            frac: p,
        };
        (uv, c)
    }

    /// Density in uv of [`Self::sample_uv`] over `2 pi^2` (the Jacobian's
    /// constant, [`EnvMap::pdf_at`]): the cell's probability (its row's,
    /// then its own in the row) times the bilinear density inside it over
    /// the cell's area, all but the bilinear weight read from
    /// `cell_density`. The cell and the fractions inside it are found
    /// exactly as `bilinear` does. A cell without mass has probability 0;
    /// in a map without any, every cell is drawn uniformly and the bilinear
    /// density is 1.
    fn pdf_uv_over_2_pi2(&self, c: &Corners) -> f32 {
        let p = c.frac;
        if !((0.0..=1.0).contains(&p.x) && (0.0..=1.0).contains(&p.y)) {
            return 0.0;
        }
        let k = self.cell_density[self.cell_index(c.cell)];
        if k < 0.0 {
            return -k;
        }
        let w = c.texels.map(|i| self.texels[i].weight);
        let top = w[0] + p.x * (w[1] - w[0]);
        let bottom = w[2] + p.x * (w[3] - w[2]);
        k * (top + p.y * (bottom - top))
    }

    /// Asks the cache for what the density at `c` reads besides its texels.
    fn prefetch_density(&self, c: &Corners) {
        self.prefetch_cell_density(c.cell);
    }

    /// Asks the cache for the density table's entry of `cell`.
    fn prefetch_cell_density(&self, cell: [usize; 2]) {
        if let Some(k) = self.cell_density.get(self.cell_index(cell)) {
            crate::math::prefetch(k);
        }
    }

    /// Index of cell `[iu, iv]` in the per-cell tables (`cell_density`).
    fn cell_index(&self, [iu, iv]: [usize; 2]) -> usize {
        iv * self.width + iu
    }

    #[inline(always)]
    fn bilinear(&self, c: &Corners) -> Vec3 {
        let t = c.texels.map(|i| self.texels[i].radiance);
        let top = t[0].lerp(t[1], c.frac.x);
        let bottom = t[2].lerp(t[3], c.frac.x);
        top.lerp(bottom, c.frac.y)
    }
}

/// `x.floor() as i64`, without the libm call `f32::floor` compiles to on
/// baseline x86-64 (no SSE4.1 rounding instruction): truncate, then step
/// down where truncation rounded a negative value up. Exact wherever the
/// cast is (|x| < 2^63); NaN gives 0, as the cast of `floor(NaN)` does.
fn floor_i64(x: f32) -> i64 {
    let t = x as i64;
    if t as f32 > x {
        t - 1
    } else {
        t
    }
}

/// A cell's factor of the solid-angle density (`LatLong::cell_density`):
/// its probability over its uv area (`cell_pdf`), times the bilinear
/// density's normalisation `4 / sum(w)` over the corner weights `w`, over
/// the Jacobian's `2 pi^2`; the density at a point of the cell is this times
/// the bilinear interpolation of `w` there, over the polar sine. A cell
/// whose corners weigh nothing (a map without any mass, drawn uniformly)
/// has a flat bilinear density of 1, which a negative factor stands for.
fn cell_density(cell_pdf: f64, w: [f32; 4]) -> f32 {
    let sum: f64 = w.iter().map(|&v| v as f64).sum();
    let jacobian = 2.0 * std::f64::consts::PI * std::f64::consts::PI;
    if sum > 0.0 {
        (cell_pdf * 4.0 / sum / jacobian) as f32
    } else {
        -((cell_pdf / jacobian) as f32)
    }
}

/// First NaN, infinite or negative texel, in scanline then R, G, B order.
fn check_texels(path: &Path, width: usize, rgb: &[Vec3]) -> Result<(), LightError> {
    let bad = rgb.iter().enumerate().find_map(|(i, t)| {
        let (k, value) = t
            .to_array()
            .into_iter()
            .enumerate()
            .find(|(_, v)| !(v.is_finite() && *v >= 0.0))?;
        Some((i, ['R', 'G', 'B'][k], value))
    });
    match bad {
        None => Ok(()),
        Some((i, channel, value)) => Err(LightError::BadTexel {
            path: path.into(),
            x: i % width,
            y: i / width,
            channel,
            value,
        }),
    }
}

/// Gram-Schmidt on the columns, keeping the handedness of `m`.
fn orthonormalize(m: Mat3) -> Option<Mat3> {
    let x = m.x_axis.try_normalize()?;
    let y = (m.y_axis - x * x.dot(m.y_axis)).try_normalize()?;
    let z = x.cross(y);
    let z = if m.determinant() < 0.0 { -z } else { z };
    Some(Mat3::from_cols(x, y, z))
}

type FlatLayer = exr::prelude::Layer<exr::prelude::AnyChannels<exr::prelude::FlatSamples>>;
type FlatChannel = exr::prelude::AnyChannel<exr::prelude::FlatSamples>;

/// The channel of `layer` named exactly `name`.
fn channel<'a>(layer: &'a FlatLayer, name: &str) -> Option<&'a FlatChannel> {
    layer.channel_data.list.iter().find(|c| c.name == *name)
}

/// Reads (width, height, texels) of the first layer with R, G, B.
fn read_exr_rgb(path: &Path) -> Result<(usize, usize, Vec<Vec3>), LightError> {
    crate::output::exr::check_exr_size(path).map_err(|reason| LightError::Unsupported {
        path: path.into(),
        reason,
    })?;
    let image = exr::prelude::read_all_flat_layers_from_file(path).map_err(|e| match e {
        exr::error::Error::Io(io) if io.kind() == std::io::ErrorKind::NotFound => {
            LightError::NotFound { path: path.into() }
        }
        source => LightError::Read {
            path: path.into(),
            source,
        },
    })?;
    let Some((layer, [r, g, b])) = image
        .layer_data
        .iter()
        .find_map(|l| Some((l, [channel(l, "R")?, channel(l, "G")?, channel(l, "B")?])))
    else {
        let found = image.layer_data.first().map_or(String::new(), |l| {
            let names: Vec<String> = l
                .channel_data
                .list
                .iter()
                .map(|c| c.name.to_string())
                .collect();
            names.join(", ")
        });
        return Err(LightError::MissingChannels {
            path: path.into(),
            found,
        });
    };
    let (width, height) = (layer.size.width(), layer.size.height());
    let n = width * height;
    if [r, g, b].iter().any(|c| c.sample_data.len() != n) {
        let reason = "subsampled channels".to_string();
        return Err(LightError::Unsupported {
            path: path.into(),
            reason,
        });
    }
    let rgb = r
        .sample_data
        .values_as_f32()
        .zip(g.sample_data.values_as_f32())
        .zip(b.sample_data.values_as_f32())
        .map(|((r, g), b)| Vec3::new(r, g, b))
        .collect();
    Ok((width, height, rgb))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lamps_are_the_brightest_texels_far_enough_apart() {
        let (w, h) = (64, 32);
        let mut rgb = vec![Vec3::splat(0.5); w * h];
        // a lamp of two texels, a dimmer one elsewhere, a texel only 10x the sky
        rgb[10 * w + 20] = Vec3::splat(400.0);
        rgb[10 * w + 21] = Vec3::splat(300.0);
        rgb[20 * w + 50] = Vec3::splat(100.0);
        rgb[5 * w + 5] = Vec3::splat(5.0);
        let map = EnvMap::from_pixels(w, h, rgb, Vec3::ONE, 1.0, 0.0).unwrap();
        let lamps = map.lamps(4);
        assert_eq!(lamps.len(), 2, "{lamps:?}");
        assert!((lamps[0] - map.texel_light_direction(20, 10)).length() < 1e-6);
        assert!((lamps[1] - map.texel_light_direction(50, 20)).length() < 1e-6);
        assert_eq!(map.lamps(1).len(), 1);
        // an even sky has none
        let sky = EnvMap::from_pixels(w, h, vec![Vec3::ONE; w * h], Vec3::ONE, 1.0, 0.0).unwrap();
        assert!(sky.lamps(4).is_empty());
        assert!(EnvMap::constant(Vec3::ONE).lamps(4).is_empty());
    }
    use crate::math::chi2::{integrate_sphere, DirectionalChi2, ThetaSpacing};
    use crate::math::sampler::{Rng, Sampler};
    use crate::math::warp::sample_uniform_sphere;

    /// A map whose texel (x, y) holds (x, y, 1).
    fn index_map() -> EnvMap {
        let (w, h) = (16, 8);
        let rgb = (0..w * h)
            .map(|i| Vec3::new((i % w) as f32, (i / w) as f32, 1.0))
            .collect();
        EnvMap::from_pixels(w, h, rgb, Vec3::ONE, 1.0, 0.0).unwrap()
    }

    /// Dim sky with three bright spots: one mid-latitude, one next to the
    /// +Y pole and one across the u wrap seam.
    fn spots_map() -> EnvMap {
        let (w, h) = (64, 32);
        let mut rgb = vec![Vec3::splat(0.05); w * h];
        rgb[12 * w + 20] = Vec3::new(400.0, 300.0, 200.0);
        rgb[w + 40] = Vec3::new(0.0, 0.0, 900.0);
        rgb[20 * w + 63] = Vec3::splat(250.0);
        rgb[20 * w] = Vec3::splat(100.0);
        EnvMap::from_pixels(w, h, rgb, Vec3::ONE, 1.0, 0.0).unwrap()
    }

    /// A smooth sky: bright towards +Y and towards one azimuth.
    fn smooth_map() -> EnvMap {
        let (w, h) = (64, 32);
        let rgb = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32 / w as f32, (i / w) as f32 / h as f32);
                let s = 1.0 + 4.0 * (1.0 - y) * (1.0 + (TAU * x).cos());
                Vec3::new(s, 0.8 * s, 0.5 + s)
            })
            .collect();
        EnvMap::from_pixels(w, h, rgb, Vec3::ONE, 1.0, 0.0).unwrap()
    }

    fn rotation() -> Mat3 {
        Mat3::from_axis_angle(Vec3::new(0.3, 1.0, -0.5).normalize(), 1.1)
    }

    fn close(a: Vec3, b: Vec3, tol: f32) -> bool {
        (a - b).abs().max_element() <= tol * b.abs().max_element().max(1.0)
    }

    #[test]
    fn axis_directions_land_on_documented_texels() {
        let uv = EnvMap::direction_to_uv;
        assert_eq!(uv(Vec3::Z), Vec2::new(0.5, 0.5));
        assert!((uv(Vec3::X) - Vec2::new(0.25, 0.5)).length() < 1e-6);
        assert!((uv(-Vec3::X) - Vec2::new(0.75, 0.5)).length() < 1e-6);
        assert_eq!(uv(-Vec3::Z), Vec2::new(0.0, 0.5));
        assert_eq!(uv(Vec3::Y).y, 0.0);
        assert_eq!(uv(-Vec3::Y).y, 1.0);
        for (u, d) in [
            (0.5, Vec3::Z),
            (0.25, Vec3::X),
            (0.75, -Vec3::X),
            (0.0, -Vec3::Z),
        ] {
            let back = EnvMap::uv_to_direction(Vec2::new(u, 0.5));
            assert!((back - d).length() < 1e-6, "u={u}: {back}");
        }
        assert!((EnvMap::uv_to_direction(Vec2::ZERO) - Vec3::Y).length() < 1e-6);
        // Bilinear lookups of a map encoding (x, y): axes fall between the
        // documented columns / rows, poles on the clamped first/last row.
        let m = index_map();
        let e = |d: Vec3| m.eval(d);
        assert!(
            close(e(Vec3::Z), Vec3::new(7.5, 3.5, 1.0), 1e-5),
            "{}",
            e(Vec3::Z)
        );
        assert!(
            close(e(Vec3::X), Vec3::new(3.5, 3.5, 1.0), 1e-5),
            "{}",
            e(Vec3::X)
        );
        assert!(
            close(e(-Vec3::X), Vec3::new(11.5, 3.5, 1.0), 1e-5),
            "{}",
            e(-Vec3::X)
        );
        let seam = 0.5 * (m.texel(15, 3) + m.texel(0, 4));
        let seam = 0.5 * (seam + 0.5 * (m.texel(15, 4) + m.texel(0, 3)));
        assert!(close(e(-Vec3::Z), seam, 1e-5), "{}", e(-Vec3::Z));
        assert!(
            close(e(Vec3::Y), Vec3::new(7.5, 0.0, 1.0), 1e-5),
            "{}",
            e(Vec3::Y)
        );
        assert!(
            close(e(-Vec3::Y), Vec3::new(7.5, 7.0, 1.0), 1e-5),
            "{}",
            e(-Vec3::Y)
        );
        // Through a texel centre, eval returns that texel exactly.
        for y in 0..m.height() {
            for x in 0..m.width() {
                let d = m.texel_direction(x, y);
                assert!(
                    close(m.eval(d), Vec3::new(x as f32, y as f32, 1.0), 1e-4),
                    "{x},{y}"
                );
                let c = EnvMap::direction_to_uv(d) * Vec2::new(16.0, 8.0);
                assert!((c - Vec2::new(x as f32 + 0.5, y as f32 + 0.5)).length() < 1e-3);
            }
        }
    }

    #[test]
    fn floor_i64_is_floor() {
        let mut rng = Rng::new(5, 5);
        let specials = [-1.0f32, -0.5, -1e-9, -0.0, 0.0, 0.5, 1.0, 511.5, -8e6, 3e9];
        for x in specials
            .into_iter()
            .chain((0..100_000).map(|_| (rng.next_f32() - 0.3) * 1100.0))
        {
            assert_eq!(floor_i64(x), x.floor() as i64, "{x}");
            assert_eq!(floor_i64(x) as f32, x.floor(), "{x}");
        }
        assert_eq!(floor_i64(f32::NAN), 0);
    }

    #[test]
    fn chi2_sample_matches_pdf() {
        for (name, map) in [("spots", spots_map()), ("smooth", smooth_map())] {
            for rotated in [false, true] {
                let mut map = map.clone();
                if rotated {
                    map.set_world_from_light(rotation());
                }
                let out = DirectionalChi2::default()
                    .with_axis(Vec3::Y)
                    .with_significance(0.01 / 4.0)
                    .run(|u| map.sample(u).map(|s| s.wi), |w| map.pdf(w));
                assert!(out.passed(), "{name} rotated={rotated}: {out:?}");
            }
        }
    }

    /// The maps the batched paths are checked on: lat-long with spots,
    /// smooth, and constant, all turned.
    fn rotated_maps() -> [EnvMap; 3] {
        [
            spots_map(),
            smooth_map(),
            EnvMap::constant(Vec3::splat(2.0)),
        ]
        .map(|mut m| {
            m.set_world_from_light(rotation());
            m
        })
    }

    /// Batch sizes on both sides of the eight lanes.
    const BATCH_SIZES: [usize; 5] = [1, 7, 8, 9, 64];

    #[test]
    fn many_lookups_at_once_are_the_lookups_one_by_one() {
        let mut rng = Rng::new(6, 2);
        for map in rotated_maps() {
            for n in BATCH_SIZES {
                // directions of every length, the poles, the seam and zero
                let dirs: Vec<Vec3> = (0..n)
                    .map(|i| match i % 9 {
                        0 => Vec3::ZERO,
                        1 => Vec3::Y,
                        2 => -Vec3::Z * 3.0,
                        _ => (rng.next_vec2().extend(rng.next_f32()) - 0.5) * 10.0,
                    })
                    .collect();
                let mut many = vec![(Vec3::ZERO, 0.0); n];
                map.eval_and_pdf_many(&dirs, &mut many);
                for (d, got) in dirs.iter().zip(&many) {
                    let want = map.eval_and_pdf(*d);
                    assert!(
                        got.0.to_array().map(f32::to_bits) == want.0.to_array().map(f32::to_bits)
                            && got.1.to_bits() == want.1.to_bits(),
                        "{d}: {got:?} vs {want:?}"
                    );
                }
                let mut radiance = vec![Vec3::NAN; n];
                map.eval_many(&dirs, &mut radiance);
                for (d, got) in dirs.iter().zip(&radiance) {
                    let want = map.eval(*d);
                    assert!(
                        got.to_array().map(f32::to_bits) == want.to_array().map(f32::to_bits),
                        "{d}: {got} vs {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn many_samples_at_once_are_the_samples_one_by_one() {
        let mut rng = Rng::new(4, 9);
        for map in rotated_maps() {
            for n in BATCH_SIZES {
                let us: Vec<Vec2> = (0..n).map(|_| rng.next_vec2()).collect();
                let mut many = vec![None; n];
                map.sample_many(&us, &mut many);
                let one: Vec<_> = us.iter().map(|u| map.sample(*u)).collect();
                assert_eq!(many, one);
            }
        }
    }

    #[test]
    fn cell_angle_tables_give_the_direction_of_the_drawn_uv() {
        let coarse = EnvMap::from_pixels(16, 8, vec![Vec3::ONE; 128], Vec3::ONE, 1.0, 0.0).unwrap();
        for (map, tabled) in [(spots_map(), true), (smooth_map(), true), (coarse, false)] {
            let Source::LatLong(m) = &map.source else {
                unreachable!()
            };
            assert_eq!(m.angles.is_some(), tabled);
            let mut rng = Rng::new(9, 1);
            for _ in 0..100_000 {
                let (uv, c) = m.sample_uv(rng.next_vec2());
                let (d, sin_t) = m.direction_in_cell(c.cell[0], c.cell[1], c.frac, uv);
                let (e, sin_e) = EnvMap::uv_to_direction_and_sin_theta(uv);
                assert!(
                    (d - e).abs().max_element() <= 2e-6 && (sin_t - sin_e).abs() <= 2e-6,
                    "{uv}: {d} {e}"
                );
                assert!((d.length() - 1.0).abs() <= 2e-6 && sin_t >= 0.0);
            }
        }
    }

    #[test]
    fn sample_returns_eval_and_pdf_of_its_direction() {
        let mut map = spots_map();
        map.set_world_from_light(rotation());
        let mut rng = Rng::new(2, 2);
        let mut hits = 0;
        for _ in 0..100_000 {
            let Some(s) = map.sample(rng.next_vec2()) else {
                continue;
            };
            hits += 1;
            assert!((s.wi.length() - 1.0).abs() < 1e-5);
            // the same texels and fractions, found again from the direction
            // (to the rounding of the f32 direction: sin theta from it is
            // within 1e-3 relative of the sampled one over these draws)
            let (pdf, radiance) = (map.pdf(s.wi), map.eval(s.wi));
            assert!((s.pdf - pdf).abs() <= 1e-3 * pdf, "{} {pdf}", s.pdf);
            let tolerance = 1e-3 * radiance.max_element();
            assert!(
                (s.radiance - radiance).abs().max_element() <= tolerance,
                "{} {radiance}",
                s.radiance
            );
            assert!(s.pdf > 0.0 && s.pdf.is_finite());
        }
        assert!(hits > 99_990, "{hits}");
    }

    #[test]
    fn pdf_integrates_to_one() {
        for map in [spots_map(), smooth_map()] {
            for rotated in [false, true] {
                let mut map = map.clone();
                if rotated {
                    map.set_world_from_light(rotation());
                }
                let total = integrate_sphere(Vec3::Z, ThetaSpacing::Cosine, (64, 128), 1e-7, |w| {
                    map.pdf(w) as f64
                });
                assert!((total - 1.0).abs() < 1e-3, "rotated={rotated}: {total}");
            }
        }
    }

    #[test]
    fn importance_sampled_irradiance_matches_quadrature() {
        // Unbiasedness of light sampling with the bilinear pdf:
        // E[eval cos / pdf] = ∫ eval cos.
        let mut map = spots_map();
        map.set_world_from_light(rotation());
        for n in [Vec3::Y, Vec3::new(1.0, -0.2, 0.4).normalize()] {
            let exact = integrate_sphere(n, ThetaSpacing::Cosine, (64, 128), 1e-7, |w| {
                (luminance(map.eval(w)) * w.dot(n).max(0.0)) as f64
            });
            let sampler = Sampler::new(1, 0, 0);
            let count = 1 << 18;
            let estimate: f64 = (0..count)
                .filter_map(|i| map.sample(sampler.get_2d(i, 0)))
                .map(|s| (luminance(s.radiance) * s.wi.dot(n).max(0.0) / s.pdf) as f64)
                .sum::<f64>()
                / count as f64;
            assert!(
                (estimate - exact).abs() < 0.01 * exact,
                "n={n}: {estimate} vs {exact}"
            );
        }
    }

    /// A 256x128 sky of radiance 1 with a lamp of radiance 1000: the ~50
    /// texels whose centres lie within `LAMP_RADIUS` of a mid-latitude
    /// direction (the helico fixture's lamps, scaled down).
    fn lamp_map() -> (EnvMap, Vec3) {
        let (w, h) = (256, 128);
        let centre = EnvMap::uv_to_direction(Vec2::new(0.3, 0.4));
        let mut rgb = vec![Vec3::ONE; w * h];
        let mut lit = 0;
        for y in 0..h {
            for x in 0..w {
                let uv = Vec2::new((x as f32 + 0.5) / w as f32, (y as f32 + 0.5) / h as f32);
                if EnvMap::uv_to_direction(uv).dot(centre) > LAMP_RADIUS.cos() {
                    rgb[y * w + x] = Vec3::splat(1000.0);
                    lit += 1;
                }
            }
        }
        assert!((40..=60).contains(&lit), "{lit} lamp texels");
        let map = EnvMap::from_pixels(w, h, rgb, Vec3::ONE, 1.0, 0.0).unwrap();
        (map, centre)
    }

    const LAMP_RADIUS: f32 = 0.095;

    #[test]
    fn radiance_over_pdf_is_nearly_constant_over_a_lamp() {
        // Light sampling of a small bright lamp is only noise-free when
        // L / pdf is flat over it, edges (where the bilinear eval falls off
        // towards the sky) included. Measured max/min: 38.7 with the former
        // piecewise-constant pdf over texels (3x3 tent of the luminance),
        // 1.015 (the sin(theta) variation) with the bilinear pdf.
        let (mut map, centre) = lamp_map();
        for rotated in [false, true] {
            if rotated {
                map.set_world_from_light(rotation());
            }
            let axis = map.world_from_light() * centre;
            let frame = crate::math::frame::Frame::from_normal(axis);
            let mut rng = Rng::new(12, 7);
            let (mut lo, mut hi) = (f32::INFINITY, 0.0f32);
            for _ in 0..50_000 {
                // Uniform in the cone of half-angle LAMP_RADIUS.
                let u = rng.next_vec2();
                let cos_t = 1.0 - u.x * (1.0 - LAMP_RADIUS.cos());
                let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
                let phi = TAU * u.y;
                let d = frame.to_world(Vec3::new(sin_t * phi.cos(), sin_t * phi.sin(), cos_t));
                let ratio = luminance(map.eval(d)) / map.pdf(d);
                lo = lo.min(ratio);
                hi = hi.max(ratio);
            }
            assert!(
                hi / lo < 1.5,
                "rotated={rotated}: L/pdf in [{lo}, {hi}], max/min {}",
                hi / lo
            );
        }
    }

    #[test]
    fn pdf_is_positive_exactly_where_eval_is() {
        // Black sky, one lit texel and one lit row next to the -Y pole.
        let (w, h) = (32, 16);
        let mut rgb = vec![Vec3::ZERO; w * h];
        rgb[5 * w + 9] = Vec3::new(0.0, 0.0, 3.0);
        rgb[(h - 1) * w..].fill(Vec3::splat(0.5));
        let mut map = EnvMap::from_pixels(w, h, rgb, Vec3::ONE, 1.0, 0.0).unwrap();
        map.set_world_from_light(rotation());
        let mut rng = Rng::new(4, 9);
        let (mut lit, mut dark) = (0, 0);
        for i in 0..200_000 {
            let d = if i % 2 == 0 {
                sample_uniform_sphere(rng.next_vec2())
            } else {
                match map.sample(rng.next_vec2()) {
                    Some(s) => s.wi,
                    None => continue,
                }
            };
            let (l, p) = (map.eval(d), map.pdf(d));
            assert_eq!(l.max_element() > 0.0, p > 0.0, "{d}: {l} {p}");
            if p > 0.0 {
                lit += 1;
            } else {
                dark += 1;
            }
        }
        assert!(lit > 100_000 && dark > 50_000, "{lit} {dark}");
    }

    #[test]
    fn black_map_still_samples_a_normalized_pdf() {
        let map = EnvMap::from_pixels(16, 8, vec![Vec3::ZERO; 128], Vec3::ONE, 1.0, 0.0).unwrap();
        let mut rng = Rng::new(7, 7);
        for _ in 0..10_000 {
            let s = map.sample(rng.next_vec2()).unwrap();
            assert_eq!(s.radiance, Vec3::ZERO);
            let pdf = map.pdf(s.wi);
            assert!(s.pdf > 0.0 && (s.pdf - pdf).abs() <= 1e-3 * pdf, "{s:?}");
        }
        let total = integrate_sphere(Vec3::Z, ThetaSpacing::Cosine, (64, 128), 1e-7, |w| {
            map.pdf(w) as f64
        });
        assert!((total - 1.0).abs() < 1e-3, "{total}");
    }

    #[test]
    fn constant_map_is_constant_and_gives_pi_l_irradiance() {
        let l = Vec3::new(0.5, 1.0, 2.0);
        let mut map = EnvMap::constant(l);
        map.set_world_from_light(rotation());
        assert!(map.is_constant());
        let mut rng = Rng::new(3, 3);
        for _ in 0..1000 {
            assert_eq!(map.eval(sample_uniform_sphere(rng.next_vec2())), l);
        }
        let n = Vec3::new(0.2, 0.9, -0.3).normalize();
        let sampler = Sampler::new(4, 0, 0);
        let count = 1 << 16;
        let sum: Vec3 = (0..count)
            .filter_map(|i| map.sample(sampler.get_2d(i, 0)))
            .map(|s| s.radiance * s.wi.dot(n).max(0.0) / s.pdf)
            .sum();
        let e = sum / count as f32;
        assert!(close(e, PI * l, 2e-3), "{e} vs {}", PI * l);
        assert_eq!(map.pdf(Vec3::X), 1.0 / (4.0 * PI));
        assert!(!smooth_map().is_constant());
    }

    #[test]
    fn dome_transform_rotates_lookups_and_samples() {
        let base = smooth_map();
        let r = rotation();
        let mut rotated = base.clone();
        // Scale is dropped: only the rotation applies.
        rotated.set_world_from_light(r * 3.0);
        assert!((rotated.world_from_light() - r).abs_diff_eq(Mat3::ZERO, 1e-5));
        let mut rng = Rng::new(6, 1);
        for _ in 0..2000 {
            let d = sample_uniform_sphere(rng.next_vec2());
            assert!(close(rotated.eval(r * d), base.eval(d), 1e-4));
            let (p, q) = (rotated.pdf(r * d), base.pdf(d));
            assert!((p - q).abs() <= 1e-3 * q.max(1e-3), "{p} vs {q}");
            let u = rng.next_vec2();
            if let (Some(a), Some(b)) = (rotated.sample(u), base.sample(u)) {
                assert!((a.wi - r * b.wi).length() < 1e-4);
            }
        }
        // A mirroring transform mirrors the lookup.
        let mut mirrored = base.clone();
        mirrored.set_world_from_light(Mat3::from_diagonal(Vec3::new(-1.0, 1.0, 1.0)));
        assert!(close(mirrored.eval(-Vec3::X), base.eval(Vec3::X), 1e-6));
        // Degenerate transforms fall back to the identity.
        let mut degenerate = base.clone();
        degenerate.set_world_from_light(Mat3::ZERO);
        assert_eq!(degenerate.world_from_light(), Mat3::IDENTITY);
    }

    #[test]
    fn scale_applies_color_intensity_and_exposure() {
        let rgb = vec![Vec3::ONE; 8];
        let m =
            EnvMap::from_pixels(4, 2, rgb.clone(), Vec3::new(1.0, 0.5, 0.25), 3.0, 2.0).unwrap();
        assert_eq!(m.texel(1, 1), Vec3::new(12.0, 6.0, 3.0));
        assert!(close(
            m.eval(Vec3::new(0.3, 0.1, 0.9)),
            Vec3::new(12.0, 6.0, 3.0),
            1e-6
        ));
        let bad = EnvMap::from_pixels(4, 2, rgb.clone(), Vec3::ONE, f32::NAN, 0.0);
        assert!(matches!(bad, Err(LightError::BadScale { .. })));
        let bad = EnvMap::from_pixels(4, 2, rgb, Vec3::ONE, 1.0, 1e3);
        assert!(matches!(bad, Err(LightError::BadScale { .. })));
        let short = EnvMap::from_pixels(4, 2, vec![Vec3::ONE; 7], Vec3::ONE, 1.0, 0.0);
        assert!(matches!(short, Err(LightError::Unsupported { .. })));
    }

    /// A scratch directory per test, removed when dropped.
    struct TempDir(std::path::PathBuf);

    impl TempDir {
        fn new(test: &str) -> Self {
            let name = format!("fresco-envmap-{}-{test}", std::process::id());
            let dir = std::env::temp_dir().join(name);
            std::fs::create_dir_all(&dir).unwrap();
            Self(dir)
        }

        fn path(&self, file: &str) -> std::path::PathBuf {
            self.0.join(file)
        }
    }

    impl Drop for TempDir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    #[test]
    fn load_reads_f16_f32_u32_channels() {
        use exr::prelude::{f16, write_rgb_file, write_rgba_file};
        let dir = TempDir::new("load");
        let path = dir.path("mixed.exr");
        write_rgb_file(&path, 8, 4, |x, y| {
            (
                f16::from_f32(x as f32 * 0.5),
                y as f32 + 0.25,
                (x + y) as u32,
            )
        })
        .unwrap();
        let m = EnvMap::load(&path, Vec3::ONE, 2.0, -1.0).unwrap();
        assert_eq!((m.width(), m.height()), (8, 4));
        assert_eq!(m.texel(3, 2), Vec3::new(1.5, 2.25, 5.0));
        let rgba = dir.path("rgba.exr");
        write_rgba_file(&rgba, 4, 2, |x, _| (x as f32, 1.0f32, 2.0f32, 0.0f32)).unwrap();
        let m = EnvMap::load(&rgba, Vec3::ONE, 1.0, 0.0).unwrap();
        assert_eq!(m.texel(3, 1), Vec3::new(3.0, 1.0, 2.0));
    }

    #[test]
    fn load_errors_name_the_file_and_the_problem() {
        use exr::prelude::{write_rgb_file, Image, SpecificChannels, WritableImage};
        let dir = TempDir::new("errors");
        let missing = dir.path("does-not-exist.exr");
        let err = EnvMap::load(&missing, Vec3::ONE, 1.0, 0.0).unwrap_err();
        assert!(matches!(err, LightError::NotFound { .. }), "{err}");
        assert!(err.to_string().contains("does-not-exist.exr"), "{err}");

        let wide = dir.path("wide.exr");
        write_rgb_file(&wide, 12, 4, |_, _| (1.0f32, 1.0f32, 1.0f32)).unwrap();
        let err = EnvMap::load(&wide, Vec3::ONE, 1.0, 0.0).unwrap_err();
        assert!(
            matches!(
                err,
                LightError::NotLatLong {
                    width: 12,
                    height: 4,
                    ..
                }
            ),
            "{err}"
        );
        assert!(err.to_string().contains("wide.exr"), "{err}");

        let nan = dir.path("nan.exr");
        write_rgb_file(&nan, 8, 4, |x, y| {
            let g = if (x, y) == (3, 1) { f32::NAN } else { 1.0 };
            let b = if (x, y) == (5, 2) { -1.0 } else { 1.0 };
            (1.0f32, g, b)
        })
        .unwrap();
        let err = EnvMap::load(&nan, Vec3::ONE, 1.0, 0.0).unwrap_err();
        assert!(
            matches!(
                err,
                LightError::BadTexel {
                    x: 3,
                    y: 1,
                    channel: 'G',
                    ..
                }
            ),
            "{err}"
        );
        assert!(err.to_string().contains("nan.exr") && err.to_string().contains("(3, 1)"));

        let inf = dir.path("inf.exr");
        write_rgb_file(&inf, 8, 4, |x, y| {
            let r = if (x, y) == (7, 3) { f32::INFINITY } else { 0.0 };
            (r, 0.0f32, 0.0f32)
        })
        .unwrap();
        let err = EnvMap::load(&inf, Vec3::ONE, 1.0, 0.0).unwrap_err();
        assert!(
            matches!(
                err,
                LightError::BadTexel {
                    x: 7,
                    y: 3,
                    channel: 'R',
                    ..
                }
            ),
            "{err}"
        );

        let luma = dir.path("luma.exr");
        let channels = SpecificChannels::build()
            .with_channel("Y")
            .with_pixel_fn(|_| (0.5f32,));
        Image::from_channels((8, 4), channels)
            .write()
            .to_file(&luma)
            .unwrap();
        let err = EnvMap::load(&luma, Vec3::ONE, 1.0, 0.0).unwrap_err();
        assert!(
            matches!(err, LightError::MissingChannels { ref found, .. } if found == "Y"),
            "{err}"
        );

        let junk = dir.path("junk.exr");
        std::fs::write(&junk, b"not an exr file").unwrap();
        let err = EnvMap::load(&junk, Vec3::ONE, 1.0, 0.0).unwrap_err();
        assert!(matches!(err, LightError::Read { .. }), "{err}");
        assert!(err.to_string().contains("junk.exr"), "{err}");
    }
}
