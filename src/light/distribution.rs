//! Piecewise-constant 1D and 2D distributions (pbrt-v4's
//! `PiecewiseConstant1D/2D`) for importance sampling tabulated functions,
//! used either as densities or as discrete choices of a bin (with the
//! uniform remapped into the bin for further sampling), and the linear /
//! bilinear densities on the unit interval / square (pbrt-v4's
//! `SampleLinear`, `SampleBilinear`, `BilinearPDF`) to sample inside a bin.
//! Owns the CDF tables and the exact densities of what they sample; it does
//! not know what the tabulated function means (see the environment map).
//!
//! CDFs are accumulated in f64 so that a bin's sampled mass matches its
//! claimed density even for large, high-dynamic-range tables. The 1D tables
//! keep them in f64; the 2D table's conditional rows, its bulk, keep them in
//! f32 (see [`PiecewiseConstant2D`]) and derive every probability from the
//! stored values.

use crate::math::{prefetch, ONE_MINUS_EPSILON};
use glam::Vec2;
use wide::f32x8;

/// A piecewise-constant density on `[min, max]` proportional to `|func|`.
#[derive(Clone, Debug, PartialEq)]
pub struct PiecewiseConstant1D {
    func: Vec<f32>,
    cdf: Vec<f64>,
    /// `pmf[o]`, [`Self::pmf`] of each bin, tabulated once.
    pmf: Vec<f32>,
    /// The guide table of the cutpoint method (Chen and Asau 1974):
    /// `guide[k]` is the bin drawn by `u = k / (guide.len() - 1)`, so the bin
    /// of any `u` lies between two neighbouring entries and the search is
    /// over those few bins only. The length less one is a power of two,
    /// which makes `k / (guide.len() - 1)` exact.
    guide: Vec<u32>,
    min: f32,
    max: f32,
    integral: f64,
}

impl PiecewiseConstant1D {
    /// Tabulates `func` over `[min, max]`. Negative values count by their
    /// magnitude and NaN as 0. A table with no mass (all zero, or empty)
    /// becomes uniform so sampling still works.
    pub fn new(func: &[f32], min: f32, max: f32) -> Self {
        let clean = |v: f32| if v.is_finite() { v.abs() } else { 0.0 };
        let mut func: Vec<f32> = func.iter().map(|&v| clean(v)).collect();
        if func.is_empty() {
            func.push(1.0);
        }
        let width = (max - min) as f64 / func.len() as f64;
        let mut cdf = Self::running_sum(&func, width);
        let mut integral = cdf[func.len()];
        if !(integral > 0.0 && integral.is_finite()) {
            func.iter_mut().for_each(|v| *v = 1.0);
            cdf = Self::running_sum(&func, width);
            integral = cdf[func.len()];
        }
        cdf.iter_mut().for_each(|c| *c /= integral);
        let mut table = Self {
            func,
            cdf,
            pmf: Vec::new(),
            guide: Vec::new(),
            min,
            max,
            integral,
        };
        table.pmf = (0..table.func.len()).map(|o| table.bin_mass(o)).collect();
        let cells = table.func.len().next_power_of_two();
        table.guide = (0..=cells)
            .map(|k| table.search_interval(k as f64 / cells as f64) as u32)
            .collect();
        table
    }

    fn running_sum(func: &[f32], width: f64) -> Vec<f64> {
        let mut cdf = Vec::with_capacity(func.len() + 1);
        let mut acc = 0.0f64;
        cdf.push(0.0);
        for &v in func {
            acc += v as f64 * width;
            cdf.push(acc);
        }
        cdf
    }

    /// Number of bins.
    pub fn len(&self) -> usize {
        self.func.len()
    }

    /// Always false: empty tables become one uniform bin.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Integral of the (cleaned) function over `[min, max]`.
    pub fn integral(&self) -> f32 {
        self.integral as f32
    }

    /// The (cleaned) tabulated values.
    pub fn func(&self) -> &[f32] {
        &self.func
    }

    /// Bin whose CDF interval contains `u`: the largest `i` with
    /// `cdf[i] <= u`, so zero-mass bins (flat CDF) are never chosen.
    /// Searches only between the guide entries around `u`, which hold the
    /// bins of the cell's ends (the bin is monotone in `u`).
    fn find_interval(&self, u: f64) -> usize {
        let cells = self.guide.len() - 1;
        if !(0.0..1.0).contains(&u) {
            return self.search_interval(u);
        }
        let k = (u * cells as f64) as usize;
        let (lo, hi) = (self.guide[k] as usize, self.guide[k + 1] as usize);
        lo + self.cdf[lo + 1..=hi].partition_point(|&c| c <= u)
    }

    /// [`Self::find_interval`] by bisection over the whole CDF.
    fn search_interval(&self, u: f64) -> usize {
        let n = self.func.len();
        self.cdf
            .partition_point(|&c| c <= u)
            .saturating_sub(1)
            .min(n - 1)
    }

    /// Maps `u` in [0, 1) to `(x, pdf(x), bin)`; `pdf` is with respect to
    /// `x` and is > 0 for every `x` returned from a bin with mass.
    pub fn sample_continuous(&self, u: f32) -> (f32, f32, usize) {
        let u = u as f64;
        let o = self.find_interval(u);
        let mass = self.cdf[o + 1] - self.cdf[o];
        let du = if mass > 0.0 {
            ((u - self.cdf[o]) / mass).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let t = (o as f64 + du) / self.func.len() as f64;
        let x = self.min as f64 + t * (self.max - self.min) as f64;
        // Round-off must not push x onto the next bin's edge.
        let x = (x as f32).clamp(self.min, self.max);
        (x, self.pdf_of_bin(o), o)
    }

    fn pdf_of_bin(&self, o: usize) -> f32 {
        (self.func[o] as f64 / self.integral) as f32
    }

    /// Draws bin `o` with probability [`Self::pmf`]`(o)`; returns `(o,
    /// pmf, u')` with `u'` in [0, 1) the position of `u` inside the bin's
    /// CDF interval, uniform and independent of the choice.
    pub fn sample_discrete(&self, u: f32) -> (usize, f32, f32) {
        let u = u as f64;
        let o = self.find_interval(u);
        let mass = self.cdf[o + 1] - self.cdf[o];
        let remapped = if mass > 0.0 {
            ((u - self.cdf[o]) / mass).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (o, self.pmf(o), (remapped as f32).min(ONE_MINUS_EPSILON))
    }

    /// Probability that [`Self::sample_discrete`] draws bin `o` (0 past the
    /// last bin).
    pub fn pmf(&self, o: usize) -> f32 {
        self.pmf.get(o).copied().unwrap_or(0.0)
    }

    fn bin_mass(&self, o: usize) -> f32 {
        let width = (self.max - self.min) as f64 / self.func.len() as f64;
        (self.func[o] as f64 * width / self.integral) as f32
    }

    /// Bin containing `x` (clamped to the domain).
    pub fn bin(&self, x: f32) -> usize {
        let n = self.func.len();
        let t = (x - self.min) / (self.max - self.min);
        ((t * n as f32).max(0.0) as usize).min(n - 1)
    }

    /// Density at `x` (0 outside the domain).
    pub fn pdf(&self, x: f32) -> f32 {
        if !(x >= self.min && x <= self.max) {
            return 0.0;
        }
        self.pdf_of_bin(self.bin(x))
    }

    /// The `u` that [`Self::sample_continuous`] maps to `x`; `None` outside
    /// the domain.
    pub fn invert(&self, x: f32) -> Option<f32> {
        if !(x >= self.min && x <= self.max) {
            return None;
        }
        let o = self.bin(x);
        let n = self.func.len() as f64;
        let t = (x - self.min) as f64 / (self.max - self.min) as f64;
        let du = (t * n - o as f64).clamp(0.0, 1.0);
        Some((self.cdf[o] + du * (self.cdf[o + 1] - self.cdf[o])) as f32)
    }
}

/// A piecewise-constant density on [0, 1]^2 over an `nu x nv` table stored
/// row by row (`func[v * nu + u]`), sampled as marginal in v then
/// conditional in u.
///
/// The conditionals are the large part (one CDF per row) and are looked up
/// at random rows, so they are kept compact and flat, row after row in one
/// array each: the CDF values in f32 and the guide tables in u16, with no
/// per-row table to load first. Each f32 CDF value is the f64 one rounded
/// up, which picks the same bin for every f32 `u` as the f64 values would
/// (`u >= c` exactly when `u >= ceil_f32(c)`); a bin with mass keeps at
/// least one f32 step, so it can still be drawn. Every probability and
/// density is derived from these stored values, so they are exactly those of
/// the draws. The marginal (one small table) stays in f64.
#[derive(Clone, Debug, PartialEq)]
pub struct PiecewiseConstant2D {
    nu: usize,
    /// Row `iv`'s CDF at `[iv * (nu + 1), (iv + 1) * (nu + 1))`: from 0 to
    /// exactly 1, flat over the bins without mass.
    cdf: Vec<f32>,
    /// Row `iv`'s guide table (see [`PiecewiseConstant1D`]) at
    /// `[iv * (cells + 1), (iv + 1) * (cells + 1))`, `cells` =
    /// [`guide_cells`]`(nu)`.
    guide: Vec<u16>,
    marginal: PiecewiseConstant1D,
}

impl PiecewiseConstant2D {
    /// Tabulates `func` (`nu * nv` values, rows of constant v). Rows have at
    /// most 2^16 bins (the guide's bin indices are 16-bit).
    pub fn new(func: &[f32], nu: usize, nv: usize) -> Self {
        assert_eq!(func.len(), nu * nv, "table size must be nu * nv");
        assert!(nu > 0 && nv > 0, "table must not be empty");
        assert!(nu <= 1 << 16, "rows must have at most 2^16 bins");
        let conditional: Vec<PiecewiseConstant1D> = func
            .chunks_exact(nu)
            .map(|row| PiecewiseConstant1D::new(row, 0.0, 1.0))
            .collect();
        // Rows with no mass became uniform: weigh them by their true mass, 0.
        let row_mass: Vec<f32> = func
            .chunks_exact(nu)
            .zip(&conditional)
            .map(|(row, c)| {
                if row.iter().any(|v| v.abs() > 0.0) {
                    c.integral()
                } else {
                    0.0
                }
            })
            .collect();
        let marginal = PiecewiseConstant1D::new(&row_mass, 0.0, 1.0);
        let cells = guide_cells(nu);
        let mut cdf = Vec::with_capacity((nu + 1) * nv);
        let mut guide = Vec::with_capacity((cells + 1) * nv);
        for row in &conditional {
            let row_cdf = quantized_cdf(&row.func, &row.cdf);
            guide.extend((0..=cells).map(|k| {
                let u = k as f32 / cells as f32;
                search_cdf(&row_cdf, u) as u16
            }));
            cdf.extend(row_cdf);
        }
        Self {
            nu,
            cdf,
            guide,
            marginal,
        }
    }

    /// Table resolution `(nu, nv)`.
    pub fn resolution(&self) -> (usize, usize) {
        (self.nu, self.marginal.len())
    }

    /// Integral of the table over [0, 1]^2.
    pub fn integral(&self) -> f32 {
        self.marginal.integral()
    }

    /// The stored CDF of row `iv`, `nu + 1` values.
    fn row_cdf(&self, iv: usize) -> &[f32] {
        let n = self.nu + 1;
        &self.cdf[iv * n..(iv + 1) * n]
    }

    /// Bin of row `iv` whose CDF interval contains `u`: the largest `i` with
    /// `cdf[i] <= u`, searched only between the guide entries around `u`
    /// (as [`PiecewiseConstant1D`] does).
    fn find_in_row(&self, iv: usize, u: f32) -> usize {
        let cdf = self.row_cdf(iv);
        let Some(g) = self.guide_entry(iv, u) else {
            return search_cdf(cdf, u);
        };
        let (lo, hi) = (self.guide[g] as usize, self.guide[g + 1] as usize);
        lo + cdf[lo + 1..=hi].partition_point(|&c| c <= u)
    }

    /// Where in `guide` the entry of row `iv` at `u` sits (its end is the
    /// next one); None for `u` outside [0, 1), which is searched in full.
    fn guide_entry(&self, iv: usize, u: f32) -> Option<usize> {
        let cells = guide_cells(self.nu);
        // Exact: cells is a power of two.
        (0.0..1.0)
            .contains(&u)
            .then(|| iv * (cells + 1) + (u * cells as f32) as usize)
    }

    /// Probability of bin `iu` within row `iv`, from the stored CDF.
    fn conditional_mass(cdf: &[f32], iu: usize) -> f64 {
        cdf[iu + 1] as f64 - cdf[iu] as f64
    }

    /// Draws bin `iu` of row `iv`; returns it, its conditional probability
    /// and the position of `u` inside its CDF interval (the remapped `u`).
    fn sample_row(&self, iv: usize, u: f32) -> (usize, f64, f64) {
        let iu = self.find_in_row(iv, u);
        let cdf = self.row_cdf(iv);
        let mass = Self::conditional_mass(cdf, iu);
        let remapped = if mass > 0.0 {
            ((u as f64 - cdf[iu] as f64) / mass).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (iu, mass, remapped)
    }

    /// Maps `u` in [0, 1)^2 to `(p, pdf(p), [iu, iv])`.
    pub fn sample_continuous(&self, u: Vec2) -> (Vec2, f32, [usize; 2]) {
        let (v, pdf_v, iv) = self.marginal.sample_continuous(u.y);
        let (iu, mass, du) = self.sample_row(iv, u.x);
        let x = ((iu as f64 + du) / self.nu as f64) as f32;
        // Round-off must not push x onto the next bin's edge.
        let x = x.clamp(0.0, 1.0);
        let pdf_u = (mass * self.nu as f64) as f32;
        (Vec2::new(x, v), pdf_u * pdf_v, [iu, iv])
    }

    /// Draws the bin `[iu, iv]` with probability [`Self::pmf`]; returns it,
    /// its probability and `u` remapped to [0, 1)^2 inside the bin (uniform
    /// and independent of the choice), for sampling within the bin.
    pub fn sample_discrete(&self, u: Vec2) -> ([usize; 2], f32, Vec2) {
        self.sample_in_row(self.marginal.sample_discrete(u.y), u.x)
    }

    /// The second half of [`Self::sample_discrete`]: the bin of the row
    /// `(iv, pmf_v, rv)` the marginal drew, at `u`.
    fn sample_in_row(&self, (iv, pmf_v, rv): (usize, f32, f32), u: f32) -> ([usize; 2], f32, Vec2) {
        let (iu, mass, ru) = self.sample_row(iv, u);
        let pmf = (mass * pmf_v as f64) as f32;
        let ru = (ru as f32).min(ONE_MINUS_EPSILON);
        ([iu, iv], pmf, Vec2::new(ru, rv))
    }

    /// [`Self::sample_discrete`] of each of `us` (at most eight), bit for
    /// bit, in passes over all of them: the marginal draws, then the rows'
    /// guide entries, then their searches, each pass prefetching what the
    /// next reads, so that the rows' cache misses (a row's CDF is 2 KiB of
    /// a table of half a megabyte) overlap instead of following one another.
    pub fn sample_discrete_many(&self, us: &[Vec2], out: &mut [([usize; 2], f32, Vec2)]) {
        assert!(us.len() <= 8 && us.len() == out.len());
        let mut rows = [(0usize, 0.0f32, 0.0f32); 8];
        for (row, u) in rows.iter_mut().zip(us) {
            *row = self.marginal.sample_discrete(u.y);
            if let Some(g) = self.guide_entry(row.0, u.x) {
                prefetch(&self.guide[g]);
            }
        }
        for (row, u) in rows.iter().zip(us) {
            if let Some(g) = self.guide_entry(row.0, u.x) {
                prefetch(&self.cdf[row.0 * (self.nu + 1) + self.guide[g] as usize]);
            }
        }
        for ((o, &row), u) in out.iter_mut().zip(&rows).zip(us) {
            *o = self.sample_in_row(row, u.x);
        }
    }

    /// Probability that [`Self::sample_discrete`] draws bin `(iu, iv)` (0
    /// outside the table): [`Self::conditional_pmf`] times
    /// [`Self::marginal_pmf`].
    pub fn pmf(&self, iu: usize, iv: usize) -> f32 {
        (self.conditional_pmf(iu, iv) * self.marginal_pmf(iv) as f64) as f32
    }

    /// Probability that [`Self::sample_discrete`] draws row `iv` (0 outside
    /// the table).
    pub fn marginal_pmf(&self, iv: usize) -> f32 {
        self.marginal.pmf(iv)
    }

    /// Probability that [`Self::sample_discrete`] draws bin `iu` once it
    /// has drawn row `iv` (0 outside the table), in f64 as stored.
    pub fn conditional_pmf(&self, iu: usize, iv: usize) -> f64 {
        if iu >= self.nu || iv >= self.marginal.len() {
            return 0.0;
        }
        Self::conditional_mass(self.row_cdf(iv), iu)
    }

    /// Bin of row `iv` containing `x` (clamped to [0, 1]).
    fn bin_u(&self, x: f32) -> usize {
        ((x * self.nu as f32).max(0.0) as usize).min(self.nu - 1)
    }

    /// Density at `p` (0 outside [0, 1]^2).
    pub fn pdf(&self, p: Vec2) -> f32 {
        if !((0.0..=1.0).contains(&p.x) && (0.0..=1.0).contains(&p.y)) {
            return 0.0;
        }
        let iv = self.marginal.bin(p.y);
        let mass = Self::conditional_mass(self.row_cdf(iv), self.bin_u(p.x));
        (mass * self.nu as f64) as f32 * self.marginal.pdf(p.y)
    }

    /// The `u` that [`Self::sample_continuous`] maps to `p`.
    pub fn invert(&self, p: Vec2) -> Option<Vec2> {
        let uy = self.marginal.invert(p.y)?;
        if !(0.0..=1.0).contains(&p.x) {
            return None;
        }
        let cdf = self.row_cdf(self.marginal.bin(p.y));
        let iu = self.bin_u(p.x);
        let du = (p.x as f64 * self.nu as f64 - iu as f64).clamp(0.0, 1.0);
        let ux = cdf[iu] as f64 + du * Self::conditional_mass(cdf, iu);
        Some(Vec2::new(ux as f32, uy))
    }
}

/// Guide cells of a row of `nu` bins: a power of two, one per
/// [`GUIDE_BINS`] bins.
fn guide_cells(nu: usize) -> usize {
    (nu.next_power_of_two() / GUIDE_BINS).max(1)
}

/// Bins per guide cell of a conditional row. Sixteen f32 CDF values share a
/// cache line, so searching four bins costs little more than one, while the
/// guide, a quarter the size, stays in a core's cache.
const GUIDE_BINS: usize = 4;

/// The smallest f32 not below `x` (`x` in [0, 1]).
fn ceil_to_f32(x: f64) -> f32 {
    let f = x as f32;
    if (f as f64) < x {
        f.next_up()
    } else {
        f
    }
}

/// A normalized f64 CDF over bins of values `func` (`func.len() + 1`
/// entries, 0 to 1), rounded up to f32 (see [`PiecewiseConstant2D`]), with
/// a step of at least one f32 over every bin with mass and none over the
/// others, and still ending at exactly 1. Tiny bins are widened forward;
/// should that pass 1, they are narrowed from the end.
fn quantized_cdf(func: &[f32], cdf: &[f64]) -> Vec<f32> {
    let n = func.len();
    let mut q: Vec<f32> = cdf.iter().map(|&c| ceil_to_f32(c)).collect();
    for i in 0..n {
        let least = if func[i] > 0.0 { q[i].next_up() } else { q[i] };
        q[i + 1] = if func[i] > 0.0 {
            q[i + 1].max(least)
        } else {
            least
        };
    }
    q[n] = 1.0;
    for i in (0..n).rev() {
        let most = if func[i] > 0.0 {
            q[i + 1].next_down()
        } else {
            q[i + 1]
        };
        q[i] = q[i].min(most);
    }
    q[0] = 0.0;
    q
}

/// The largest `i < cdf.len() - 1` with `cdf[i] <= u`, by bisection.
fn search_cdf(cdf: &[f32], u: f32) -> usize {
    cdf.partition_point(|&c| c <= u)
        .saturating_sub(1)
        .min(cdf.len() - 2)
}

/// Density on [0, 1] proportional to `lerp(x, a, b)` (`a, b >= 0`):
/// `2 lerp(x, a, b) / (a + b)`, 1 when `a + b == 0`, 0 outside.
pub fn linear_pdf(x: f32, a: f32, b: f32) -> f32 {
    if !(0.0..=1.0).contains(&x) {
        return 0.0;
    }
    let (a, b) = (a as f64, b as f64);
    if a + b > 0.0 {
        (2.0 * (a + (b - a) * x as f64) / (a + b)) as f32
    } else {
        1.0
    }
}

/// Inverts the CDF of [`linear_pdf`] at `u` in [0, 1): pbrt-v4's
/// `SampleLinear`, `u (a + b) / (a + sqrt(lerp(u, a^2, b^2)))`, uniform
/// when `a + b == 0`. Returns a value in [0, 1). Every term is a sum of
/// non-negative ones (no cancellation, also for `a >> b`), so f32 is as
/// exact as the f32 result; weights whose squares would overflow or
/// underflow are first divided by the larger one (the density depends only
/// on their ratio).
pub fn sample_linear(u: f32, a: f32, b: f32) -> f32 {
    let m = a.max(b);
    let has_mass = m > 0.0;
    if !has_mass {
        return u.clamp(0.0, ONE_MINUS_EPSILON);
    }
    if u == 0.0 && a == 0.0 {
        return 0.0;
    }
    let (a, b) = if (1e-18..=1e18).contains(&m) {
        (a, b)
    } else {
        (a / m, b / m)
    };
    let x = u * (a + b) / (a + ((1.0 - u) * (a * a) + u * (b * b)).sqrt());
    x.clamp(0.0, ONE_MINUS_EPSILON)
}

/// Density on [0, 1]^2 proportional to the bilinear interpolation of the
/// corner weights `w = [w(0,0), w(1,0), w(0,1), w(1,1)]` (all >= 0), as
/// pbrt-v4's `BilinearPDF`: `4 bilerp(p, w) / sum(w)`, 1 when all are 0, 0
/// outside the square.
pub fn bilinear_pdf(p: Vec2, w: [f32; 4]) -> f32 {
    if !((0.0..=1.0).contains(&p.x) && (0.0..=1.0).contains(&p.y)) {
        return 0.0;
    }
    let w = w.map(|v| v as f64);
    let sum = w[0] + w[1] + w[2] + w[3];
    if sum > 0.0 {
        let (x, y) = (p.x as f64, p.y as f64);
        let bilerp = (1.0 - x) * (1.0 - y) * w[0]
            + x * (1.0 - y) * w[1]
            + (1.0 - x) * y * w[2]
            + x * y * w[3];
        (4.0 * bilerp / sum) as f32
    } else {
        1.0
    }
}

/// Draws a point of [0, 1]^2 from [`bilinear_pdf`] (pbrt-v4's
/// `SampleBilinear`): `y` from the marginal, linear between the sums of the
/// bottom and top weights, then `x` from the conditional, linear at that `y`.
pub fn sample_bilinear(u: Vec2, w: [f32; 4]) -> Vec2 {
    let y = sample_linear(u.y, w[0] + w[1], w[2] + w[3]);
    let lerp = |a: f32, b: f32| a * (1.0 - y) + b * y;
    let x = sample_linear(u.x, lerp(w[0], w[2]), lerp(w[1], w[3]));
    Vec2::new(x, y)
}

/// [`sample_bilinear`] of eight points at once, lane by lane bit for bit
/// (the same IEEE operations in the same order, the branches as selects).
pub fn sample_bilinear_x8(u: [Vec2; 8], w: [[f32; 4]; 8]) -> [Vec2; 8] {
    let lanes = |f: &dyn Fn(usize) -> f32| f32x8::from(std::array::from_fn::<f32, 8, _>(f));
    let (ux, uy) = (lanes(&|k| u[k].x), lanes(&|k| u[k].y));
    let [w0, w1, w2, w3]: [f32x8; 4] = std::array::from_fn(|c| lanes(&|k| w[k][c]));
    let y = sample_linear_x8(uy, w0 + w1, w2 + w3);
    let lerp = |a: f32x8, b: f32x8| a * (f32x8::ONE - y) + b * y;
    let x = sample_linear_x8(ux, lerp(w0, w2), lerp(w1, w3));
    let (x, y) = (x.to_array(), y.to_array());
    std::array::from_fn(|k| Vec2::new(x[k], y[k]))
}

/// [`sample_linear`] of eight lanes.
fn sample_linear_x8(u: f32x8, a: f32x8, b: f32x8) -> f32x8 {
    let (zero, top) = (f32x8::ZERO, f32x8::splat(ONE_MINUS_EPSILON));
    let m = a.max(b);
    let at_origin = u.simd_eq(zero) & a.simd_eq(zero);
    let in_range = m.simd_ge(f32x8::splat(1e-18)) & m.simd_le(f32x8::splat(1e18));
    let (a, b) = (in_range.select(a, a / m), in_range.select(b, b / m));
    let x = u * (a + b) / (a + ((f32x8::ONE - u) * (a * a) + u * (b * b)).sqrt());
    let x = at_origin.select(zero, x.max(zero).min(top));
    m.simd_gt(zero).select(x, u.max(zero).min(top))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::chi2::chi2_test;
    use crate::math::sampler::Rng;

    #[test]
    fn one_d_density_and_inverse() {
        let d = PiecewiseConstant1D::new(&[1.0, 0.0, 3.0, -4.0], -1.0, 3.0);
        assert!((d.integral() - 8.0).abs() < 1e-6);
        assert_eq!(d.pdf(0.5), 0.0);
        assert!((d.pdf(-0.5) - 0.125).abs() < 1e-7);
        assert!((d.pdf(2.5) - 0.5).abs() < 1e-7);
        assert_eq!(d.pdf(3.5), 0.0);
        let mut rng = Rng::new(4, 4);
        for _ in 0..10_000 {
            let u = rng.next_f32();
            let (x, pdf, o) = d.sample_continuous(u);
            assert!(
                o != 1 && pdf > 0.0 && (pdf - d.pdf(x)).abs() < 1e-6,
                "{u} {x}"
            );
            assert!((d.invert(x).unwrap() - u).abs() < 1e-5, "{u} {x}");
        }
        assert!(d.invert(7.0).is_none());
    }

    #[test]
    fn eight_bilinear_warps_at_once_are_the_scalar_ones() {
        let mut rng = Rng::new(21, 5);
        // weights over many magnitudes, zeros and equal corners included
        let weight = |r: &mut Rng| match (r.next_f32() * 6.0) as u32 {
            0 => 0.0,
            1 => 1.0,
            2 => (r.next_f32() * 80.0 - 40.0).exp2(),
            _ => r.next_f32() * 10.0,
        };
        for _ in 0..20_000 {
            let u: [Vec2; 8] = std::array::from_fn(|k| match k {
                0 => Vec2::ZERO,
                _ => rng.next_vec2(),
            });
            let w: [[f32; 4]; 8] =
                std::array::from_fn(|_| std::array::from_fn(|_| weight(&mut rng)));
            let lanes = sample_bilinear_x8(u, w);
            for k in 0..8 {
                let one = sample_bilinear(u[k], w[k]);
                assert!(
                    lanes[k].x.to_bits() == one.x.to_bits()
                        && lanes[k].y.to_bits() == one.y.to_bits(),
                    "{:?} {:?}: {} vs {}",
                    u[k],
                    w[k],
                    lanes[k],
                    one
                );
            }
        }
    }

    #[test]
    fn guided_search_draws_the_bisection_bin() {
        // Runs of empty bins, a spike holding nearly all the mass, tiny
        // bins, sizes on and off powers of two.
        let mut rng = Rng::new(12, 3);
        let spiky: Vec<f32> = (0..300)
            .map(|i| match i % 50 {
                0 => 1e6,
                1..=20 => 0.0,
                _ => 1e-3 * (i % 7) as f32,
            })
            .collect();
        let tables = [
            vec![1.0],
            vec![0.0, 0.0, 5.0, 0.0],
            (0..257).map(|_| rng.next_f32()).collect::<Vec<f32>>(),
            spiky,
        ];
        for f in &tables {
            let d = PiecewiseConstant1D::new(f, 0.0, 1.0);
            let edges = d.cdf.clone();
            let below: Vec<f64> = edges.iter().map(|&c| c - 1e-12).collect();
            let uniform: Vec<f64> = (0..20_000).map(|_| rng.next_f32() as f64).collect();
            for u in edges.iter().chain(&below).chain(&uniform).copied() {
                assert_eq!(
                    d.find_interval(u),
                    d.search_interval(u),
                    "u {u} n {}",
                    f.len()
                );
            }
            for u in [-0.5, 1.0, 1.5, f64::NAN] {
                assert_eq!(d.find_interval(u), d.search_interval(u), "u {u}");
            }
        }
    }

    #[test]
    fn one_d_histogram_chi2() {
        let f = [0.5, 2.0, 0.0, 1.0, 8.0, 0.25, 0.0, 3.0];
        let d = PiecewiseConstant1D::new(&f, 0.0, 1.0);
        // Half-bins: checks uniformity inside bins, too.
        let mut obs = vec![0.0f64; 16];
        let n = 200_000;
        let mut rng = Rng::new(9, 0);
        for _ in 0..n {
            let (x, _, _) = d.sample_continuous(rng.next_f32());
            obs[((x * 16.0) as usize).min(15)] += 1.0;
        }
        let total: f32 = f.iter().sum();
        let exp: Vec<f64> = (0..16)
            .map(|k| (f[k / 2] / total) as f64 * n as f64 / 2.0)
            .collect();
        let out = chi2_test(&obs, &exp, 5.0);
        assert!(out.passed(), "{out:?}");
    }

    #[test]
    fn degenerate_tables_become_uniform() {
        for d in [
            PiecewiseConstant1D::new(&[0.0, 0.0], 0.0, 2.0),
            PiecewiseConstant1D::new(&[f32::NAN, 0.0], 0.0, 2.0),
            PiecewiseConstant1D::new(&[], 0.0, 2.0),
        ] {
            assert!((d.pdf(1.5) - 0.5).abs() < 1e-7);
            let (x, pdf, _) = d.sample_continuous(0.75);
            assert!((x - 1.5).abs() < 1e-6 && (pdf - 0.5).abs() < 1e-7);
        }
    }

    #[test]
    fn two_d_matches_table_and_integrates_to_one() {
        let (nu, nv) = (5, 3);
        let f: Vec<f32> = (0..nu * nv).map(|i| ((i * 7) % 5) as f32).collect();
        let d = PiecewiseConstant2D::new(&f, nu, nv);
        let total: f32 = f.iter().sum::<f32>() / (nu * nv) as f32;
        assert!((d.integral() - total).abs() < 1e-6);
        let mut sum = 0.0f64;
        for v in 0..nv {
            for u in 0..nu {
                let p = Vec2::new((u as f32 + 0.5) / nu as f32, (v as f32 + 0.5) / nv as f32);
                let pdf = d.pdf(p);
                assert!((pdf - f[v * nu + u] / total).abs() < 1e-5);
                sum += pdf as f64 / (nu * nv) as f64;
            }
        }
        assert!((sum - 1.0).abs() < 1e-6);
        let n = 300_000;
        let mut obs = vec![0.0f64; nu * nv];
        let mut rng = Rng::new(1, 2);
        for _ in 0..n {
            let (p, pdf, [iu, iv]) = d.sample_continuous(rng.next_vec2());
            assert!(pdf > 0.0 && (pdf - d.pdf(p)).abs() < 1e-4 * pdf);
            assert_eq!([iu, iv], [((p.x * nu as f32) as usize).min(nu - 1), iv]);
            obs[iv * nu + iu] += 1.0;
            let back = d.invert(p).unwrap();
            let again = d.sample_continuous(back).0;
            assert!((again - p).abs().max_element() < 1e-4, "{p} {again}");
        }
        let exp: Vec<f64> = f
            .iter()
            .map(|&v| (v / total) as f64 * n as f64 / (nu * nv) as f64)
            .collect();
        let out = chi2_test(&obs, &exp, 5.0);
        assert!(out.passed(), "{out:?}");
    }

    #[test]
    fn compact_rows_draw_the_f64_bins_and_claim_what_they_draw() {
        // Rows: smooth random, runs of empty bins around a spike, and two
        // whose dim bins after a bright start are far below the f32 spacing
        // of their CDF values (the last one with empty bins between them).
        let mut rng = Rng::new(14, 2);
        let nu = 300;
        let mut f = Vec::new();
        f.extend((0..nu).map(|_| rng.next_f32()));
        f.extend((0..nu).map(|i| match i % 50 {
            0 => 1e6,
            1..=20 => 0.0,
            _ => 1e-3 * (i % 7) as f32,
        }));
        let class = |i: usize| match i {
            0..20 => 0,
            _ if i % 3 == 0 => 2,
            _ => 1,
        };
        f.extend((0..nu).map(|i| if i < 20 { 1e3 } else { 1e-12 }));
        f.extend((0..nu).map(|i| [1e3, 1e-12, 0.0][class(i)]));
        let nv = f.len() / nu;
        let d = PiecewiseConstant2D::new(&f, nu, nv);
        for iv in 0..nv {
            let row = &f[iv * nu..(iv + 1) * nu];
            let exact = PiecewiseConstant1D::new(row, 0.0, 1.0);
            let cdf = d.row_cdf(iv);
            assert_eq!((cdf[0], cdf[nu]), (0.0, 1.0), "row {iv}");
            let total: f64 = (0..nu).map(|iu| d.conditional_pmf(iu, iv)).sum();
            assert!((total - 1.0).abs() < 1e-12, "row {iv}: {total}");
            for (iu, &v) in row.iter().enumerate() {
                let p = d.conditional_pmf(iu, iv);
                assert_eq!(p > 0.0, v > 0.0, "row {iv} bin {iu}: {v} -> {p}");
            }
            // The guided search is the bisection; with no bin widened, an
            // f32 u draws the bin of the f64 CDF.
            let widened = (0..nu).any(|iu| {
                ceil_to_f32(exact.cdf[iu + 1]) == ceil_to_f32(exact.cdf[iu]) && row[iu] > 0.0
            });
            let edges = cdf.iter().flat_map(|&c| [c, c.next_down(), c.next_up()]);
            let uniform = (0..20_000).map(|_| rng.next_f32());
            for u in edges.chain(uniform).filter(|u| (0.0..1.0).contains(u)) {
                let iu = d.find_in_row(iv, u);
                assert_eq!(iu, search_cdf(cdf, u), "row {iv} u {u}");
                if !widened {
                    assert_eq!(iu, exact.find_interval(u as f64), "row {iv} u {u}");
                }
                assert!(d.conditional_pmf(iu, iv) > 0.0, "row {iv} u {u}");
            }
            assert!(widened == (iv >= 2) || iv == 1, "row {iv}");
        }
        // The draws follow the claimed pmf, widened bins included:
        // chi-square over the bright bins and the pooled tiny ones of the
        // last row; its empty bins are never drawn.
        let (iv, n) = (3, 4_000_000);
        let bucket = |iu: usize| {
            if class(iu) == 0 {
                iu % 2
            } else {
                class(iu) + 1
            }
        };
        let mut obs = [0.0f64; 4];
        for _ in 0..n {
            let (iu, _, r) = d.sample_row(iv, rng.next_f32());
            assert!((0.0..=1.0).contains(&r));
            obs[bucket(iu)] += 1.0;
        }
        let mut exp = [0.0f64; 4];
        for iu in 0..nu {
            exp[bucket(iu)] += d.conditional_pmf(iu, iv) * n as f64;
        }
        assert!(exp[2] > 20.0 && exp[3] == 0.0 && obs[3] == 0.0, "{exp:?}");
        let out = chi2_test(&obs, &exp, 5.0);
        assert!(out.passed(), "{out:?}");
    }

    #[test]
    fn two_d_zero_rows_are_never_sampled() {
        let f = [0.0, 0.0, 1.0, 2.0, 0.0, 0.0];
        let d = PiecewiseConstant2D::new(&f, 2, 3);
        let mut rng = Rng::new(3, 3);
        for _ in 0..10_000 {
            let (_, pdf, [_, iv]) = d.sample_continuous(rng.next_vec2());
            assert!(iv == 1 && pdf > 0.0);
        }
    }

    #[test]
    fn eight_discrete_draws_at_once_are_the_draws_one_by_one() {
        // rows wide enough for guide cells of several bins, with empty bins
        // and an empty row
        let (nu, nv) = (37, 9);
        let mut rng = Rng::new(8, 2);
        let f: Vec<f32> = (0..nu * nv)
            .map(|k| {
                if k % 7 == 3 || k / nu == 4 {
                    0.0
                } else {
                    rng.next_f32() * 5.0
                }
            })
            .collect();
        let d = PiecewiseConstant2D::new(&f, nu, nv);
        for n in [1, 5, 8] {
            for _ in 0..2000 {
                let mut us = [Vec2::ZERO; 8];
                for u in &mut us[..n] {
                    *u = rng.next_vec2();
                }
                us[0].x = if n == 5 { 0.0 } else { us[0].x };
                let mut out = [([0usize; 2], 0.0f32, Vec2::ZERO); 8];
                d.sample_discrete_many(&us[..n], &mut out[..n]);
                for (o, u) in out[..n].iter().zip(&us) {
                    let one = d.sample_discrete(*u);
                    assert_eq!(o.0, one.0);
                    assert_eq!(o.1.to_bits(), one.1.to_bits());
                    assert_eq!(
                        (o.2.x.to_bits(), o.2.y.to_bits()),
                        (one.2.x.to_bits(), one.2.y.to_bits())
                    );
                }
            }
        }
    }

    #[test]
    fn discrete_sampling_matches_pmf_and_remaps_uniformly() {
        let f = [0.5, 2.0, 0.0, 1.0, 8.0, 0.25];
        let d = PiecewiseConstant2D::new(&f, 3, 2);
        let total: f32 = f.iter().sum();
        for (k, v) in f.iter().enumerate() {
            assert!((d.pmf(k % 3, k / 3) - v / total).abs() < 1e-7);
        }
        assert_eq!(d.pmf(0, 2), 0.0);
        assert_eq!(d.pmf(3, 0), 0.0);
        // Counts per bin, and per quarter of the remapped square inside it.
        let n = 400_000;
        let mut obs = vec![0.0f64; 6 * 4];
        let mut rng = Rng::new(21, 5);
        for _ in 0..n {
            let u = rng.next_vec2();
            let ([iu, iv], pmf, r) = d.sample_discrete(u);
            assert_eq!(pmf, d.pmf(iu, iv));
            assert!(pmf > 0.0 && (0.0..1.0).contains(&r.x) && (0.0..1.0).contains(&r.y));
            // Same bin as the continuous sampler.
            assert_eq!([iu, iv], d.sample_continuous(u).2);
            let q = (r.x >= 0.5) as usize + 2 * (r.y >= 0.5) as usize;
            obs[(iv * 3 + iu) * 4 + q] += 1.0;
        }
        let exp: Vec<f64> = (0..24)
            .map(|k| (f[k / 4] / total) as f64 * n as f64 / 4.0)
            .collect();
        let out = chi2_test(&obs, &exp, 5.0);
        assert!(out.passed(), "{out:?}");
    }

    #[test]
    fn linear_and_bilinear_sampling_match_their_densities() {
        let mut rng = Rng::new(6, 6);
        // Linear: CDF inversion is exact (x's CDF at u is u).
        for (a, b) in [(1.0, 3.0), (0.0, 2.0), (5.0, 0.0), (1e30, 1.0), (0.0, 0.0)] {
            for _ in 0..2000 {
                let u = rng.next_f32();
                let x = sample_linear(u, a, b);
                assert!((0.0..1.0).contains(&x), "{a} {b}: {x}");
                let (a, b, x) = (a as f64, b as f64, x as f64);
                let cdf = if a + b > 0.0 {
                    x * (a * (2.0 - x) + b * x) / (a + b)
                } else {
                    x
                };
                assert!((cdf - u as f64).abs() < 1e-5, "{a} {b}: {u} -> {x}");
            }
            assert!(
                (linear_pdf(0.25, a, b) as f64 - {
                    let (a, b) = (a as f64, b as f64);
                    if a + b > 0.0 {
                        2.0 * (0.75 * a + 0.25 * b) / (a + b)
                    } else {
                        1.0
                    }
                })
                .abs()
                    < 1e-6
            );
        }
        // Bilinear: chi-square on an 8x8 grid; the midpoint rule integrates
        // a bilinear density exactly.
        for w in [
            [1.0, 4.0, 0.5, 2.0],
            [0.0, 0.0, 1.0, 3.0],
            [0.0, 7.0, 0.0, 0.0],
        ] {
            let n = 300_000;
            let mut obs = vec![0.0f64; 64];
            for _ in 0..n {
                let p = sample_bilinear(rng.next_vec2(), w);
                assert!(p.x >= 0.0 && p.x < 1.0 && p.y >= 0.0 && p.y < 1.0);
                let (i, j) = ((p.x * 8.0) as usize, (p.y * 8.0) as usize);
                obs[j * 8 + i] += 1.0;
            }
            let exp: Vec<f64> = (0..64)
                .map(|k| {
                    let (i, j) = (k % 8, k / 8);
                    let c = Vec2::new((i as f32 + 0.5) / 8.0, (j as f32 + 0.5) / 8.0);
                    bilinear_pdf(c, w) as f64 / 64.0 * n as f64
                })
                .collect();
            let out = chi2_test(&obs, &exp, 5.0);
            assert!(out.passed(), "{w:?}: {out:?}");
        }
        assert_eq!(bilinear_pdf(Vec2::new(0.3, 0.9), [0.0; 4]), 1.0);
        assert_eq!(bilinear_pdf(Vec2::new(1.1, 0.5), [1.0; 4]), 0.0);
        assert!((bilinear_pdf(Vec2::new(0.0, 1.0), [1.0, 2.0, 3.0, 4.0]) - 1.2).abs() < 1e-6);
    }
}
