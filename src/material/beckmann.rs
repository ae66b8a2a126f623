//! Beckmann microfacet conductor (Walter et al. 2007):
//! `f = D(h) G(wo, wi) F(wo.h) / (4 cos_o cos_i)` with the Beckmann normal
//! distribution, the height-correlated Smith masking-shadowing
//! `G = 1 / (1 + Lambda(wo) + Lambda(wi))` using Walter's rational
//! approximation of Lambda, and Schlick's Fresnel with a colour `f0` (a
//! tinted metal; there is no diffuse layer). Sampling draws `h` from the
//! distribution of normals visible from `wo` (Heitz & d'Eon 2014),
//! `D_wo(h) = G1(wo) max(0, wo.h) D(h) / cos(theta_o)`, with Jakob's (2014)
//! inversion for Beckmann (as pbrt-v3's `BeckmannSample`), then reflects
//! `wo`. The sampled slopes follow the exact Smith-Beckmann visible
//! distribution, so the pdf's `G1(wo)` is the exact (erf) Smith masking,
//! [`Beckmann::visible_g1`]: with Walter's rational `G1 = 1 / (1 + Lambda)`
//! of `eval` the pdf would miss the samples' density by up to 0.32% (0.24%
//! of the samples' mass at 85 degrees, alpha 0.2, which the chi-square test
//! detects), a bias of the BSDF-sampled estimates. The sample weight is
//! `F G / G1(wo)`, at most `F` to within that 0.32%. Single scattering only:
//! rough metals lose some energy.

use crate::material::{
    clamp_nan_low, finite_or_zero, sanitize_color, BsdfSample, MIN_BECKMANN_ALPHA,
};
use crate::math::frame::{reflect, same_upper_hemisphere, tan2_theta};
use crate::math::lanes::{exp_x8, ln_x8, polynomial};
use glam::{Vec2, Vec3};
use std::f32::consts::PI;
use std::f64::consts::PI as PI64;
use wide::{f32x8, f64x8};

/// What a view direction `wo` above the horizon fixes of the sampling and
/// the pdf: `alpha tan(theta_o)` and the visible slopes' normalization
/// ([`Beckmann::view`]).
#[derive(Clone, Copy, Debug)]
pub struct BeckmannView {
    tan: f64,
    normalization: (f64, f64),
}

/// Beckmann microfacet reflector.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Beckmann {
    alpha: f32,
    f0: Vec3,
}

impl Beckmann {
    /// Beckmann with RMS slope `alpha` (clamped to at least
    /// [`MIN_BECKMANN_ALPHA`]; NaN becomes that minimum) and normal-incidence
    /// reflectance `f0` (clamped to [0, 1]).
    pub fn new(alpha: f32, f0: Vec3) -> Self {
        Self {
            alpha: clamp_nan_low(alpha, MIN_BECKMANN_ALPHA, 1e3),
            f0: sanitize_color(f0).min(Vec3::ONE),
        }
    }

    /// RMS microfacet slope.
    pub fn alpha(&self) -> f32 {
        self.alpha
    }

    /// Reflectance at normal incidence.
    pub fn f0(&self) -> Vec3 {
        self.f0
    }

    /// Beckmann normal distribution D(h), normalized so that
    /// ∫ D(h) cos(theta_h) dh = 1.
    pub fn d(&self, h: Vec3) -> f32 {
        if h.z <= 0.0 {
            return 0.0;
        }
        let c2 = h.z * h.z;
        let a2 = self.alpha * self.alpha;
        let e = (-tan2_theta(h) / a2).exp();
        // Once exp underflows, the cos^4 denominator could be 0 as well.
        if e == 0.0 {
            return 0.0;
        }
        e / (PI * a2 * c2 * c2)
    }

    /// Smith Lambda for Beckmann, Walter et al.'s rational approximation.
    pub fn lambda(&self, w: Vec3) -> f32 {
        let tan2 = tan2_theta(w);
        if tan2 == 0.0 {
            return 0.0;
        }
        let a = 1.0 / (self.alpha * tan2.sqrt());
        if a >= 1.6 {
            return 0.0;
        }
        (1.0 - 1.259 * a + 0.396 * a * a) / (3.535 * a + 2.181 * a * a)
    }

    /// Exact Smith masking `1 / (1 + Lambda(w))` of one direction, with
    /// Beckmann's `Lambda = (erf(a) - 1) / 2 + exp(-a^2) / (2 a sqrt(pi))`,
    /// `a = 1 / (alpha tan(theta))`: the normalization of the visible
    /// normals [`Self::sample`] draws (0 at and below the horizon).
    pub fn visible_g1(&self, w: Vec3) -> f32 {
        if w.z <= 0.0 {
            return 0.0;
        }
        g1_of_total(visible_normalization(self.visible_tan(w)).1)
    }

    /// `alpha tan(theta)` of `w` (`w.z > 0`): where the unit-roughness
    /// configuration sees the stretched normals.
    fn visible_tan(&self, w: Vec3) -> f64 {
        let (x, y, z) = (w.x as f64, w.y as f64, w.z as f64);
        self.alpha as f64 * (x * x + y * y).sqrt() / z
    }

    /// Height-correlated masking-shadowing (symmetric, so reciprocal).
    pub fn g(&self, wo: Vec3, wi: Vec3) -> f32 {
        1.0 / (1.0 + self.lambda(wo) + self.lambda(wi))
    }

    /// Schlick's Fresnel for the cosine between `wo` and the half vector.
    fn fresnel(&self, cos: f32) -> Vec3 {
        let m = (1.0 - cos.clamp(0.0, 1.0)).powi(5);
        self.f0 + (Vec3::ONE - self.f0) * m
    }

    /// BRDF value above the horizon, 0 elsewhere.
    pub fn eval(&self, wo: Vec3, wi: Vec3) -> Vec3 {
        if !same_upper_hemisphere(wo, wi) {
            return Vec3::ZERO;
        }
        let Some(h) = (wo + wi).try_normalize() else {
            return Vec3::ZERO;
        };
        self.eval_at(wo, wi, h, self.d(h))
    }

    /// [`Self::eval`] given the half vector `h` and `D(h)`.
    fn eval_at(&self, wo: Vec3, wi: Vec3, h: Vec3, d: f32) -> Vec3 {
        let scalar = d * self.g(wo, wi) / (4.0 * wo.z * wi.z);
        finite_or_zero(self.fresnel(wo.dot(h)) * scalar)
    }

    /// `(eval(wo, wi), pdf(wo, wi))`, bit for bit, with the half vector and
    /// `D(h)` found once for both.
    pub fn eval_and_pdf(&self, wo: Vec3, wi: Vec3) -> (Vec3, f32) {
        if !same_upper_hemisphere(wo, wi) {
            return (Vec3::ZERO, 0.0);
        }
        self.eval_and_pdf_with(wo, wi, self.visible_g1(wo))
    }

    /// [`Self::eval_and_pdf`] given [`Self::view`] of `wo` (`None`: `wo`
    /// is below the horizon), bit for bit.
    pub fn eval_and_pdf_viewed(
        &self,
        wo: Vec3,
        wi: Vec3,
        view: Option<&BeckmannView>,
    ) -> (Vec3, f32) {
        match self.eval_draw(wo, wi, view) {
            Some(e) => self.eval_and_pdf_with(e.wo, e.wi, e.g1),
            None => (Vec3::ZERO, 0.0),
        }
    }

    /// The evaluation [`Self::eval_and_pdf_viewed`] makes, for
    /// [`eval_and_pdf_lanes`]; `None` where its value and pdf are 0.
    pub fn eval_draw<'a>(
        &'a self,
        wo: Vec3,
        wi: Vec3,
        view: Option<&BeckmannView>,
    ) -> Option<EvalDraw<'a>> {
        let v = view?;
        same_upper_hemisphere(wo, wi).then(|| EvalDraw {
            bsdf: self,
            wo,
            wi,
            g1: g1_of_total(v.normalization.1),
        })
    }

    /// [`Self::eval_and_pdf`] above the horizon, given `visible_g1(wo)`.
    fn eval_and_pdf_with(&self, wo: Vec3, wi: Vec3, g1: f32) -> (Vec3, f32) {
        let Some(h) = (wo + wi).try_normalize() else {
            return (Vec3::ZERO, 0.0);
        };
        let d = self.d(h);
        (self.eval_at(wo, wi, h, d), self.pdf_at(wo, h, d, g1))
    }

    /// What sampling and the pdf need of `wo` alone (`None` at and below
    /// the horizon): a direction's pairs share it.
    pub fn view(&self, wo: Vec3) -> Option<BeckmannView> {
        if wo.z <= 0.0 {
            return None;
        }
        let tan = self.visible_tan(wo);
        Some(BeckmannView {
            tan,
            normalization: visible_normalization(tan),
        })
    }

    /// Reflects `wo` about `h ~ D_wo(h)`, the visible normals; `None` when
    /// `wo` is below the horizon or the reflection leaves the hemisphere.
    /// The masking `G1(wo)` that normalizes the slopes also gives the pdf.
    pub fn sample(&self, wo: Vec3, u: Vec2) -> Option<BsdfSample> {
        self.sample_viewed(wo, &self.view(wo)?, u)
    }

    /// [`Self::sample`] given [`Self::view`] of `wo`: [`sample_viewed_lanes`]
    /// of one draw.
    pub fn sample_viewed(&self, wo: Vec3, view: &BeckmannView, u: Vec2) -> Option<BsdfSample> {
        let mut out = [None];
        let draw = ViewedDraw {
            bsdf: self,
            wo,
            view,
            u,
        };
        sample_viewed_lanes(&[draw], &mut out);
        out[0]
    }

    /// The evaluation of the sample reflecting `wo` about the drawn
    /// normal `h`; `None` where the reflection leaves the hemisphere.
    fn reflection_about(&self, wo: Vec3, view: &BeckmannView, h: Vec3) -> Option<EvalDraw<'_>> {
        if wo.dot(h) <= 0.0 {
            return None;
        }
        let wi = reflect(wo, h).normalize_or_zero();
        self.eval_draw(wo, wi, Some(view))
    }

    /// `D_wo(h) / (4 wo.h) = D(h) G1(wo) / (4 cos_o)` with `h` the half
    /// vector of (wo, wi) and the exact [`Self::visible_g1`], 0 below the
    /// horizon (where samples are rejected).
    pub fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        if !same_upper_hemisphere(wo, wi) {
            return 0.0;
        }
        let Some(h) = (wo + wi).try_normalize() else {
            return 0.0;
        };
        self.pdf_at(wo, h, self.d(h), self.visible_g1(wo))
    }

    /// [`Self::pdf`] given the half vector, `D(h)` and `G1(wo)`.
    fn pdf_at(&self, wo: Vec3, h: Vec3, d: f32, g1: f32) -> f32 {
        if wo.dot(h) <= 0.0 {
            return 0.0;
        }
        let pdf = d * g1 / (4.0 * wo.z);
        if pdf.is_finite() {
            pdf
        } else {
            0.0
        }
    }
}

/// One Beckmann sample to draw: the lobe, the view direction above the
/// horizon (local frame), its [`Beckmann::view`] and the uniforms.
#[derive(Clone, Copy)]
pub struct ViewedDraw<'a> {
    pub bsdf: &'a Beckmann,
    pub wo: Vec3,
    pub view: &'a BeckmannView,
    pub u: Vec2,
}

/// Most draws [`sample_viewed_lanes`] takes at once: a batch of
/// `integrate::batch`.
pub const MAX_DRAWS: usize = 64;

/// Draws solved side by side in one vector ([`f64x8`]: one AVX-512
/// register, two AVX ones).
const LANE_WIDTH: usize = 8;

/// [`Beckmann::sample_viewed`] of up to [`MAX_DRAWS`] draws into `out`
/// (same length): their visible normals eight lanes at a time, the groups of
/// eight solved side by side ([`solve_visible_slopes`]), then the
/// reflections, and their values eight at a time ([`eval_and_pdf_lanes`]).
pub fn sample_viewed_lanes(draws: &[ViewedDraw], out: &mut [Option<BsdfSample>]) {
    assert!(draws.len() <= MAX_DRAWS && draws.len() == out.len());
    if draws.is_empty() {
        return;
    }
    let mut h = [Vec3::Z; MAX_DRAWS];
    // (one draw, from the one-at-a-time callers, sets up one group only)
    if draws.len() <= LANE_WIDTH {
        visible_normals::<1>(draws, &mut h);
    } else {
        visible_normals::<{ MAX_DRAWS / LANE_WIDTH }>(draws, &mut h);
    }
    if let [d] = draws {
        // (one evaluation costs less than a group of lanes)
        out[0] = d.bsdf.reflection_about(d.wo, d.view, h[0]).and_then(|e| {
            let value = e.bsdf.eval_and_pdf_with(e.wo, e.wi, e.g1);
            drawn_sample(&e, value)
        });
        return;
    }
    let mut evals = [EvalDraw {
        bsdf: draws[0].bsdf,
        wo: Vec3::Z,
        wi: Vec3::Z,
        g1: 0.0,
    }; MAX_DRAWS];
    let mut drawn_by = [0usize; MAX_DRAWS];
    let mut n = 0;
    for (k, (d, h)) in draws.iter().zip(h).enumerate() {
        out[k] = None;
        if let Some(e) = d.bsdf.reflection_about(d.wo, d.view, h) {
            (evals[n], drawn_by[n]) = (e, k);
            n += 1;
        }
    }
    let mut values = [(Vec3::ZERO, 0.0); MAX_DRAWS];
    eval_and_pdf_lanes(&evals[..n], &mut values[..n]);
    for ((e, value), k) in evals[..n].iter().zip(values).zip(drawn_by) {
        out[k] = drawn_sample(e, value);
    }
}

/// The sample along the reflection `e` evaluated to `(f, pdf)`; `None`
/// where the pdf is 0.
fn drawn_sample(e: &EvalDraw, (f, pdf): (Vec3, f32)) -> Option<BsdfSample> {
    (pdf > 0.0).then_some(BsdfSample {
        wi: e.wi,
        f,
        pdf,
        delta: false,
    })
}

/// Normals from `D_wo` of each draw into `h`: in the stretched
/// configuration of unit roughness (seen at `tan = alpha tan(theta_o)`),
/// slope `x` along `wo`'s azimuth has density `~ exp(-x^2) (1 - x tan)` on
/// `x < 1 / tan` and slope `y` is Gaussian; they are rotated to `wo`'s
/// azimuth and scaled by `alpha`. In f64 throughout: `h` is built from the
/// slopes, so near-normal lobes keep their full precision.
/// `G` groups of lanes at most.
fn visible_normals<const G: usize>(draws: &[ViewedDraw], h: &mut [Vec3]) {
    let groups = draws.len().div_ceil(LANE_WIDTH);
    assert!(groups <= G);
    let c = DrawColumns::<G>::new(draws, groups);
    let mut solves = [SlopeLanes::IDLE; G];
    let mut gaussian = [f64x8::ZERO; G];
    for g in 0..groups {
        let tan = f64x8::from(c.tan[g]);
        // (a NaN tan, from a NaN wo, is the Gaussian too)
        gaussian[g] = tan.is_nan() | tan.simd_le(0.0);
        let Some(solved) = gaussian[g].to_array().iter().position(|g| *g == 0.0) else {
            continue;
        };
        // the Gaussian lanes solve a copy of a solved lane, unread
        let pick = |v: f64x8| gaussian[g].select(f64x8::splat(v.to_array()[solved]), v);
        let (tan, u) = (pick(tan), pick(f64x8::from(c.ux[g])));
        let (erf_cot, total) = (
            pick(f64x8::from(c.erf_cot[g])),
            pick(f64x8::from(c.total[g])),
        );
        let (t, us) = (tan.to_array(), u.to_array());
        let start = std::array::from_fn::<f64, LANE_WIDTH, _>(|k| slope_guess(t[k], us[k]));
        solves[g] = SlopeLanes::new(tan, (erf_cot, total), u, f64x8::from(start));
    }
    solve_visible_slopes(&mut solves[..groups]);
    for g in 0..groups {
        let (x, y) = (f64x8::from(c.x[g]), f64x8::from(c.y[g]));
        let alpha = f64x8::from(c.alpha[g]);
        let sin_o = (x * x + y * y).sqrt();
        let tilted = sin_o.simd_gt(0.0);
        let (cos_phi, sin_phi) = (
            tilted.select(x / sin_o, f64x8::ONE),
            tilted.select(y / sin_o, f64x8::ZERO),
        );
        let sx = if gaussian[g].any() {
            let normal = gaussian_slope_x8(f64x8::from(c.ux[g]));
            gaussian[g].select(normal, solves[g].slopes())
        } else {
            solves[g].slopes()
        };
        let sy = gaussian_slope_x8(f64x8::from(c.uy[g]));
        let mx = alpha * (cos_phi * sx - sin_phi * sy);
        let my = alpha * (sin_phi * sx + cos_phi * sy);
        let n = (mx * mx + my * my + f64x8::ONE).sqrt();
        let (hx, hy, hz) = (
            (-mx / n).to_array(),
            (-my / n).to_array(),
            (f64x8::ONE / n).to_array(),
        );
        let first = LANE_WIDTH * g;
        for (k, h) in h[first..draws.len().min(first + LANE_WIDTH)]
            .iter_mut()
            .enumerate()
        {
            *h = Vec3::new(hx[k] as f32, hy[k] as f32, hz[k] as f32);
        }
    }
}

/// What [`visible_normals`] reads of each draw, column by column in
/// groups of lanes, the last group padded with the first draw (whose
/// lanes are unread).
struct DrawColumns<const G: usize> {
    tan: [[f64; LANE_WIDTH]; G],
    erf_cot: [[f64; LANE_WIDTH]; G],
    total: [[f64; LANE_WIDTH]; G],
    ux: [[f64; LANE_WIDTH]; G],
    uy: [[f64; LANE_WIDTH]; G],
    x: [[f64; LANE_WIDTH]; G],
    y: [[f64; LANE_WIDTH]; G],
    alpha: [[f64; LANE_WIDTH]; G],
}

impl<const G: usize> DrawColumns<G> {
    fn new(draws: &[ViewedDraw], groups: usize) -> Self {
        let mut c = DrawColumns {
            tan: [[0.0; LANE_WIDTH]; G],
            erf_cot: [[0.0; LANE_WIDTH]; G],
            total: [[0.0; LANE_WIDTH]; G],
            ux: [[0.0; LANE_WIDTH]; G],
            uy: [[0.0; LANE_WIDTH]; G],
            x: [[0.0; LANE_WIDTH]; G],
            y: [[0.0; LANE_WIDTH]; G],
            alpha: [[0.0; LANE_WIDTH]; G],
        };
        for i in 0..groups * LANE_WIDTH {
            let (g, k) = (i / LANE_WIDTH, i % LANE_WIDTH);
            let d = draws.get(i).unwrap_or(&draws[0]);
            c.tan[g][k] = d.view.tan;
            (c.erf_cot[g][k], c.total[g][k]) = d.view.normalization;
            (c.ux[g][k], c.uy[g][k]) = (d.u.x as f64, d.u.y as f64);
            (c.x[g][k], c.y[g][k]) = (d.wo.x as f64, d.wo.y as f64);
            c.alpha[g][k] = d.bsdf.alpha as f64;
        }
        c
    }
}

/// One Beckmann evaluation to make: the lobe, `wo` and `wi` in the upper
/// hemisphere (local frame) and `G1(wo)` of the pdf.
#[derive(Clone, Copy)]
pub struct EvalDraw<'a> {
    pub bsdf: &'a Beckmann,
    pub wo: Vec3,
    pub wi: Vec3,
    pub g1: f32,
}

/// [`Beckmann::eval_and_pdf_with`] of each of `evals` into `out` (same
/// length), bit for bit: eight lanes at a time, the same IEEE operations
/// in the same order, branches as selects; only `exp` is called lane by
/// lane (libm's, as the one-at-a-time path calls it).
pub fn eval_and_pdf_lanes(evals: &[EvalDraw], out: &mut [(Vec3, f32)]) {
    assert_eq!(evals.len(), out.len(), "eval_and_pdf_lanes: lengths differ");
    for (e, o) in evals.chunks(LANE_WIDTH).zip(out.chunks_mut(LANE_WIDTH)) {
        eval_group(e, o);
    }
}

/// Up to eight evaluations of [`eval_and_pdf_lanes`]; lanes past `e`
/// evaluate a copy of its first, unread.
fn eval_group(e: &[EvalDraw], out: &mut [(Vec3, f32)]) {
    let column = |f: fn(&EvalDraw) -> f32| {
        f32x8::from(std::array::from_fn::<f32, LANE_WIDTH, _>(|k| {
            f(e.get(k).unwrap_or(&e[0]))
        }))
    };
    let (ox, oy, oz) = (column(|e| e.wo.x), column(|e| e.wo.y), column(|e| e.wo.z));
    let (ix, iy, iz) = (column(|e| e.wi.x), column(|e| e.wi.y), column(|e| e.wi.z));
    let alpha = column(|e| e.bsdf.alpha);
    let (zero, one) = (f32x8::ZERO, f32x8::ONE);
    // h = (wo + wi).try_normalize()
    let (sx, sy, sz) = (ox + ix, oy + iy, oz + iz);
    let rcp = one / (sx * sx + sy * sy + sz * sz).sqrt();
    let normal = rcp.is_finite() & rcp.simd_gt(zero);
    let (hx, hy, hz) = (sx * rcp, sy * rcp, sz * rcp);
    // D(h)
    let c2 = hz * hz;
    let a2 = alpha * alpha;
    let tan2_h = tan2_theta_x8(hx, hy, hz);
    let arg = (-tan2_h / a2).to_array();
    let exp = f32x8::from(arg.map(f32::exp));
    let d = (hz.simd_le(zero) | exp.simd_eq(zero))
        .select(zero, exp / (f32x8::splat(PI) * a2 * c2 * c2));
    // eval_at
    let g = one / (one + lambda_x8(alpha, ox, oy, oz) + lambda_x8(alpha, ix, iy, iz));
    let scalar = d * g / (f32x8::splat(4.0) * oz * iz);
    let cos = ox * hx + oy * hy + oz * hz;
    let t = one - cos.max(zero).min(one);
    let t2 = t * t;
    let m = t * (t2 * t2);
    let fresnel = |f0: f32x8| f0 + (one - f0) * m;
    let f = [
        fresnel(column(|e| e.bsdf.f0.x)) * scalar,
        fresnel(column(|e| e.bsdf.f0.y)) * scalar,
        fresnel(column(|e| e.bsdf.f0.z)) * scalar,
    ];
    let finite = f[0].is_finite() & f[1].is_finite() & f[2].is_finite();
    let f = f.map(|c| (normal & finite).select(c, zero).to_array());
    // pdf_at
    let pdf = d * column(|e| e.g1) / (f32x8::splat(4.0) * oz);
    let pdf = (normal & cos.simd_gt(zero) & pdf.is_finite()).select(pdf, zero);
    let pdf = pdf.to_array();
    for (k, o) in out.iter_mut().enumerate() {
        *o = (Vec3::new(f[0][k], f[1][k], f[2][k]), pdf[k]);
    }
}

/// [`tan2_theta`] of eight directions.
fn tan2_theta_x8(x: f32x8, y: f32x8, z: f32x8) -> f32x8 {
    let c2 = z * z;
    let s2 = (x * x + y * y).min(f32x8::ONE);
    c2.simd_gt(f32x8::ZERO)
        .select(s2 / c2, f32x8::splat(f32::INFINITY))
}

/// [`Beckmann::lambda`] of eight directions.
fn lambda_x8(alpha: f32x8, x: f32x8, y: f32x8, z: f32x8) -> f32x8 {
    let tan2 = tan2_theta_x8(x, y, z);
    let a = f32x8::ONE / (alpha * tan2.sqrt());
    let rational = (f32x8::ONE - f32x8::splat(1.259) * a + f32x8::splat(0.396) * a * a)
        / (f32x8::splat(3.535) * a + f32x8::splat(2.181) * a * a);
    (tan2.simd_eq(f32x8::ZERO) | a.simd_ge(f32x8::splat(1.6))).select(f32x8::ZERO, rational)
}

/// `G1 = 1 / (1 + Lambda)` from the normalization `2 (1 + Lambda)`.
fn g1_of_total(total: f64) -> f32 {
    (2.0 / total) as f32
}

/// Slopes beyond this carry less than 1e-15 of the Beckmann mass.
const MAX_SLOPE: f64 = 6.0;

/// Exact Smith Lambda of unit-roughness Beckmann normals seen at `tan`:
/// with `a = 1 / tan`, `(erf(a) - 1) / 2 + exp(-a^2) / (2 a sqrt(pi))`,
/// for `a >= 2.5` as `exp(-a^2) / (2 a sqrt(pi)) - erfc(a) / 2` (no
/// cancellation of `erf(a) - 1`), 0 (below 1e-18) for `a >= 6`. About
/// 1e-13 relative (erf and erfc from the `libm` crate, within an ulp).
#[cfg(test)]
fn smith_lambda(tan: f64) -> f64 {
    smith_erf_lambda(tan).1
}

/// `(erf(cot), Lambda(tan))` with `cot = 1 / tan`: [`smith_lambda`] and the
/// erf it is made of, which bounds the visible slopes (without the
/// cancellation of recovering it from `Lambda` when `tan` is large).
fn smith_erf_lambda(tan: f64) -> (f64, f64) {
    let a = if tan > 0.0 {
        1.0 / tan
    } else {
        return (1.0, 0.0);
    };
    if a >= MAX_SLOPE {
        return (1.0, 0.0);
    }
    let e = (-a * a).exp();
    let (erf, lambda) = if a < 2.5 {
        let erf = libm::erf(a);
        (erf, 0.5 * (erf - 1.0) + e / (2.0 * a * PI64.sqrt()))
    } else {
        let erfc = libm::erfc(a);
        (1.0 - erfc, e / (2.0 * a * PI64.sqrt()) - 0.5 * erfc)
    };
    (erf, lambda.max(0.0))
}

/// Inverts, at `u` in [0, 1), the CDF of the slope `x` of unit-roughness
/// Beckmann normals visible at `tan` (Jakob 2014):
/// `F(x) = (1 + erf(x) + tan exp(-x^2) / sqrt(pi)) / (2 (1 + Lambda))` on
/// `x <= cot = 1 / tan`, whose density is `~ exp(-x^2) (1 - x tan)`;
/// `tan = 0` gives the Gaussian of the orthogonal slope, `erfinv(2u - 1)`.
/// `(erf_cot, total)` are `erf(cot)` and the normalization
/// `2 (1 + Lambda(tan))` (see [`visible_normalization`]).
///
/// Solved in the erf domain, as pbrt-v3's `BeckmannSample11`: with
/// `b = erf(x)`, `F = (1 + b + k exp(-erfinv(b)^2)) / total` needs no erf,
/// only [`erf_inv`] and one exp per step, and its derivatives are at hand,
/// `F' = (1 - x tan) / total > 0` below `cot` and
/// `F'' = -tan sqrt(pi) exp(x^2) / (2 total)`. Halley's method on them,
/// bracketed by bisection, from the tabulated start ([`slope_guess`])
/// reaches `|F - u| <= 1e-9` in about two evaluations (from Jakob's fit,
/// two or three). What is left is [`erf_inv`]'s error, at most
/// 2.4e-8 in the CDF (its test): every slope is within 2.5e-8 of `u` in
/// probability, below the 6e-8 spacing of the f32 uniforms near 1.
#[cfg(test)]
fn visible_slope(tan: f64, normalization: (f64, f64), u: f64) -> f64 {
    if tan.is_nan() || tan <= 0.0 {
        return gaussian_slope_x8(f64x8::splat(u)).to_array()[0];
    }
    solve_visible_slope(tan, normalization, u, slope_guess(tan, u)).0
}

/// The slope of a unit Gaussian at `u` (the visible slopes at `tan = 0`,
/// and the slope across `wo`'s azimuth): `erf_inv(2u - 1)`.
fn gaussian_slope_x8(u: f64x8) -> f64x8 {
    erf_inv_x8(
        (f64x8::splat(2.0) * u - f64x8::ONE)
            .max(f64x8::splat(ERF_MIN_SLOPE))
            .min(f64x8::splat(-ERF_MIN_SLOPE)),
    )
}

/// Jakob's (2014) fit of the visible slopes' inverse CDF, in the erf
/// domain: the start [`SLOPE_GUESS`] is built from.
fn jakob_fit(tan: f64, erf_cot: f64, u: f64) -> f64 {
    let theta = tan.atan();
    let fit = 1.0 + theta * (-0.876 + theta * (0.4265 - 0.0594 * theta));
    erf_cot - (1.0 + erf_cot) * (1.0 - u).powf(fit)
}

/// `(x, erf(x))` with `F(x) = u` (see [`visible_slope`]) by Halley's
/// method from `b` in the erf domain, bracketed by bisection, to
/// `|F - u| <= 1e-9`: the one-lane [`SlopeLanes`].
fn solve_visible_slope(tan: f64, (erf_cot, total): (f64, f64), u: f64, b: f64) -> (f64, f64) {
    let s = f64x8::splat;
    let mut lanes = [SlopeLanes::new(s(tan), (s(erf_cot), s(total)), s(u), s(b))];
    solve_visible_slopes(&mut lanes);
    (lanes[0].slopes().to_array()[0], lanes[0].b.to_array()[0])
}

/// Iterates every group of lanes until each lane meets the tolerance,
/// the groups side by side: one group's iteration is a long chain of
/// dependent operations (an inverse erf, an exp, a division), and
/// independent groups fill its latency.
fn solve_visible_slopes(groups: &mut [SlopeLanes]) {
    for _ in 0..64 {
        let mut going = false;
        for g in groups.iter_mut().filter(|g| g.active.any()) {
            going |= g.step();
        }
        if !going {
            break;
        }
    }
}

/// Eight lanes of the visible-slope solve ([`solve_visible_slope`]), each
/// with its bracket `[lo, hi]`, its iterate `b` and `x = erf_inv(b)`; a
/// lane that has met the tolerance stops changing while the others go on.
#[derive(Clone, Copy)]
struct SlopeLanes {
    tan: f64x8,
    /// `tan / sqrt(pi)`
    k: f64x8,
    /// `1 / (2 (1 + Lambda))`
    norm: f64x8,
    u: f64x8,
    cot: f64x8,
    lo: f64x8,
    hi: f64x8,
    b: f64x8,
    x: f64x8,
    /// All bits set in the lanes still iterating.
    active: f64x8,
}

impl SlopeLanes {
    /// No lane iterating.
    const IDLE: SlopeLanes = SlopeLanes {
        tan: f64x8::ZERO,
        k: f64x8::ZERO,
        norm: f64x8::ZERO,
        u: f64x8::ZERO,
        cot: f64x8::ZERO,
        lo: f64x8::ZERO,
        hi: f64x8::ZERO,
        b: f64x8::ZERO,
        x: f64x8::ZERO,
        active: f64x8::ZERO,
    };

    fn new(tan: f64x8, (erf_cot, total): (f64x8, f64x8), u: f64x8, b: f64x8) -> Self {
        SlopeLanes {
            tan,
            k: tan * f64x8::splat(1.0 / PI64.sqrt()),
            norm: f64x8::ONE / total,
            u,
            cot: f64x8::ONE / tan,
            lo: f64x8::splat(ERF_MIN_SLOPE),
            hi: erf_cot,
            b,
            x: f64x8::ZERO,
            active: f64x8::ZERO.simd_eq(0.0),
        }
    }

    /// `F` at the lanes' `b` and, where it misses the tolerance, one
    /// Halley step (a bisection where it would leave the bracket); false
    /// once every lane has met it.
    fn step(&mut self) -> bool {
        let (active, b, lo, hi) = (self.active, self.b, self.lo, self.hi);
        let outside = !(b.simd_gt(lo) & b.simd_lt(hi));
        let b = (active & outside).select(f64x8::splat(0.5) * (lo + hi), b);
        let x = active.select(erf_inv_x8(b), self.x);
        let e = exp_x8(-x * x);
        let f = self.norm * (f64x8::ONE + b + self.k * e) - self.u;
        let met = f.abs().simd_le(1e-9) | (hi - lo).simd_le(1e-15);
        let active = active & !met;
        (self.b, self.x, self.active) = (b, x, active);
        if active.none() {
            return false;
        }
        let above = f.simd_gt(0.0);
        self.hi = (active & above).select(b, hi);
        self.lo = (active & !above).select(b, lo);
        let d = self.norm * (f64x8::ONE - x * self.tan);
        let d2 = -self.norm * self.tan * f64x8::splat(0.5 * PI64.sqrt()) / e;
        let denom = f64x8::splat(2.0) * d * d - f * d2;
        let step = denom
            .simd_gt(0.0)
            .select(f64x8::splat(2.0) * f * d / denom, f / d);
        self.b = active.select(b - step, b);
        true
    }

    /// The lanes' slopes, within `[-MAX_SLOPE, min(cot, MAX_SLOPE)]`.
    fn slopes(&self) -> f64x8 {
        let top = self.cot.min(f64x8::splat(MAX_SLOPE));
        self.x.max(f64x8::splat(-MAX_SLOPE)).min(top)
    }
}

/// Nodes of [`SLOPE_GUESS`] along `s = tan / (1 + tan)` and along `u`.
const GUESS_S: usize = 32;
const GUESS_U: usize = 64;

/// The visible slopes' inverse CDF in the erf domain, solved exactly at
/// `(GUESS_S + 1) x (GUESS_U + 1)` nodes of `(s, u)`; bilinear between
/// them it starts [`solve_visible_slope`] close enough that one Halley step
/// usually meets the tolerance, where Jakob's fit needs about two.
static SLOPE_GUESS: std::sync::LazyLock<Vec<f64>> = std::sync::LazyLock::new(|| {
    let mut table = Vec::with_capacity((GUESS_S + 1) * (GUESS_U + 1));
    for i in 0..=GUESS_S {
        // the last row stands for a grazing view (s -> 1)
        let s = (i as f64 / GUESS_S as f64).min(1.0 - 1e-6);
        let tan = (s / (1.0 - s)).max(1e-9);
        let normalization = visible_normalization(tan);
        for j in 0..=GUESS_U {
            let u = j as f64 / GUESS_U as f64;
            table.push(match j {
                0 => ERF_MIN_SLOPE,
                j if j == GUESS_U => normalization.0,
                _ => {
                    let start = jakob_fit(tan, normalization.0, u);
                    solve_visible_slope(tan, normalization, u, start).1
                }
            });
        }
    }
    table
});

/// The start of [`solve_visible_slope`] at `tan > 0` and `u`: the table
/// [`SLOPE_GUESS`], bilinear.
fn slope_guess(tan: f64, u: f64) -> f64 {
    let s = (tan / (1.0 + tan)).clamp(0.0, 1.0) * GUESS_S as f64;
    let t = u.clamp(0.0, 1.0) * GUESS_U as f64;
    let (i, j) = ((s as usize).min(GUESS_S - 1), (t as usize).min(GUESS_U - 1));
    let (fs, ft) = (s - i as f64, t - j as f64);
    let row = GUESS_U + 1;
    let g = &SLOPE_GUESS;
    let at = |i: usize, j: usize| g[i * row + j];
    let top = at(i, j) + (at(i, j + 1) - at(i, j)) * ft;
    let bottom = at(i + 1, j) + (at(i + 1, j + 1) - at(i + 1, j)) * ft;
    top + (bottom - top) * fs
}

/// `erf(-5.6)`, to within 1e-15 of -1: the slopes below carry less than
/// 1e-15 of the mass (and [`erf_inv`] would need `ln(0)` at -1).
const ERF_MIN_SLOPE: f64 = -1.0 + 1e-15;

/// `(erf(cot), 2 (1 + Lambda(tan)))`, where `2 (1 + Lambda) = 1 + erf(cot)
/// + tan exp(-cot^2) / sqrt(pi)`: the bound and the normalization of the
/// visible slopes at `tan`, the latter `2 / G1`.
fn visible_normalization(tan: f64) -> (f64, f64) {
    let (erf_cot, lambda) = smith_erf_lambda(tan);
    (erf_cot, 2.0 * (1.0 + lambda))
}

/// The error function (tests: the reference the inverse is checked against).
#[cfg(test)]
fn erf(x: f64) -> f64 {
    libm::erf(x)
}

/// Giles' (2010) single-precision inverse error function for `|x| < 1`:
/// its error in `x` is 1.3e-7 relative for `|x| < 3`, and in the CDF,
/// `|erf(erf_inv(y)) - y| / 2`, at most 2.4e-8 everywhere (test); the deep
/// tail `|erf_inv| > 4`, which holds 1e-8 of the mass, is only that exact.
fn erf_inv_x8(x: f64x8) -> f64x8 {
    let w = -ln_x8((f64x8::ONE - x) * (f64x8::ONE + x));
    // Giles' coefficients, constant term first
    let central = polynomial(
        [
            1.501_409_41,
            2.466_407_27e-1,
            -4.177_681_64e-3,
            -1.253_725_03e-3,
            2.185_808_7e-4,
            -4.391_506_54e-6,
            -3.523_387_7e-6,
            3.432_739_39e-7,
            2.810_226_36e-8,
        ],
        w - f64x8::splat(2.5),
    );
    let tail = polynomial(
        [
            2.832_976_82,
            1.001_674_06,
            9.438_870_47e-3,
            -7.622_461_3e-3,
            5.739_507_73e-3,
            -3.673_428_44e-3,
            1.349_343_22e-3,
            1.009_505_58e-4,
            -2.002_142_57e-4,
        ],
        w.sqrt() - f64x8::splat(3.0),
    );
    w.simd_lt(5.0).select(central, tail) * x
}

/// [`erf_inv_x8`] of one value (tests).
#[cfg(test)]
fn erf_inv(x: f64) -> f64 {
    erf_inv_x8(f64x8::splat(x)).to_array()[0]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::material::testing::*;
    use crate::material::Bsdf;
    use crate::math::chi2::{integrate_sphere, ThetaSpacing};
    use crate::math::warp::spherical_direction;
    use std::f32::consts::TAU;

    const ALPHAS: [f32; 3] = [0.05, 0.2, 0.6];

    #[test]
    fn distribution_is_normalized() {
        for alpha in ALPHAS {
            let b = Beckmann::new(alpha, Vec3::ONE);
            let total = integrate_sphere(Vec3::Z, ThetaSpacing::Power(2.0), (64, 16), 1e-9, |h| {
                (b.d(h) * h.z.max(0.0)) as f64
            });
            assert!((total - 1.0).abs() < 1e-4, "alpha={alpha}: {total}");
        }
    }

    #[test]
    fn chi2_sample_matches_pdf() {
        let tests = ALPHAS.len() * ANGLES.len();
        for alpha in ALPHAS {
            for deg in ANGLES {
                let b: Bsdf = Beckmann::new(alpha, Vec3::new(0.9, 0.7, 0.5)).into();
                let out = chi2(&b, wo_at(deg), alpha <= 0.2, tests);
                assert!(out.passed(), "alpha={alpha} wo={deg}: {out:?}");
            }
        }
    }

    #[test]
    fn sample_carries_eval_and_pdf() {
        for alpha in ALPHAS {
            let b: Bsdf = Beckmann::new(alpha, Vec3::new(0.9, 0.7, 0.5)).into();
            for deg in ANGLES {
                assert_sample_matches_eval(&b, wo_at(deg));
            }
        }
    }

    #[test]
    fn evaluations_in_lanes_are_the_evaluations_one_by_one() {
        use crate::math::sampler::Rng;
        let mut rng = Rng::new(17, 3);
        let lobes: Vec<Beckmann> = [0.002, 0.05, 0.2, 0.5, 1.3]
            .iter()
            .map(|&a| Beckmann::new(a, Vec3::new(0.95, 0.6, 0.02)))
            .collect();
        let hemisphere = |u: Vec2, grazing: bool| {
            let z = if grazing { u.x * 1e-3 } else { u.x.max(1e-6) };
            let r = (1.0 - z * z).max(0.0).sqrt();
            let (s, c) = (std::f32::consts::TAU * u.y).sin_cos();
            Vec3::new(r * c, r * s, z)
        };
        let mut evals = Vec::new();
        for k in 0..4000 {
            let b = &lobes[k % lobes.len()];
            let wo = hemisphere(rng.next_vec2(), k % 7 == 0);
            let wi = match k % 5 {
                0 => Vec3::new(-wo.x, -wo.y, wo.z), // the mirror direction
                1 => wo,
                _ => hemisphere(rng.next_vec2(), k % 11 == 0),
            };
            let g1 = b.visible_g1(wo);
            evals.push(EvalDraw {
                bsdf: b,
                wo,
                wi,
                g1,
            });
        }
        for n in [1, 5, 8, 13, 64] {
            for chunk in evals.chunks(n) {
                let mut out = vec![(Vec3::ZERO, 0.0); chunk.len()];
                eval_and_pdf_lanes(chunk, &mut out);
                for (e, (f, pdf)) in chunk.iter().zip(out) {
                    let (f1, pdf1) = e.bsdf.eval_and_pdf_with(e.wo, e.wi, e.g1);
                    let bits = |v: Vec3| v.to_array().map(f32::to_bits);
                    assert_eq!(bits(f), bits(f1), "{:?} {} {}", e.bsdf, e.wo, e.wi);
                    assert_eq!(
                        pdf.to_bits(),
                        pdf1.to_bits(),
                        "{:?} {} {}",
                        e.bsdf,
                        e.wo,
                        e.wi
                    );
                }
            }
        }
    }

    #[test]
    fn white_furnace() {
        for alpha in ALPHAS {
            let b: Bsdf = Beckmann::new(alpha, Vec3::ONE).into();
            for deg in [0.0, 45.0, 85.0] {
                let a = albedo(&b, wo_at(deg)).x;
                assert!(a <= 1.0 + 1e-4 && a > 0.0, "alpha={alpha} wo={deg}: {a}");
                let mc = sampled_albedo(&b, wo_at(deg), 200_000).x;
                assert!(
                    (mc - a).abs() < 0.02 * a,
                    "alpha={alpha} wo={deg}: {mc} vs {a}"
                );
            }
        }
        let smooth: Bsdf = Beckmann::new(0.05, Vec3::ONE).into();
        let a = albedo(&smooth, wo_at(0.0)).x;
        assert!(a > 0.9, "{a}");
    }

    #[test]
    fn visible_normals_lower_the_weight_variance() {
        // Variance of the sample weight f cos / pdf (0 for a rejected
        // sample) of visible-normal sampling vs the former D(h) cos(theta_h)
        // sampling, computed here; both estimate the directional albedo.
        // Measured (new vs old): alpha 0.05: 4e-15 vs 3.8e-3 at 60 deg,
        // 4.1e-3 vs 4.9e-2 at 80; alpha 0.2: 1.9e-2 vs 9.4e-2, 5.7e-2 vs
        // 0.60; alpha 0.6: 8.7e-2 vs 0.57, 3.3e-2 vs 1.31.
        let mut rng = crate::math::sampler::Rng::new(31, 4);
        let n = 200_000;
        for alpha in ALPHAS {
            let b = Beckmann::new(alpha, Vec3::ONE);
            for deg in [60.0, 80.0] {
                let wo = wo_at(deg);
                let stats = |w: &[f64]| {
                    let mean = w.iter().sum::<f64>() / n as f64;
                    let var = w.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n as f64;
                    (mean, var)
                };
                let new: Vec<f64> = (0..n)
                    .map(|_| match b.sample(wo, rng.next_vec2()) {
                        Some(s) => (s.f.x * s.wi.z / s.pdf) as f64,
                        None => 0.0,
                    })
                    .collect();
                let old: Vec<f64> = (0..n)
                    .map(|_| {
                        let u = rng.next_vec2();
                        let tan2 = -alpha * alpha * (-u.x).ln_1p();
                        let cos_h = 1.0 / (1.0 + tan2).sqrt();
                        let h = spherical_direction(tan2.sqrt() * cos_h, cos_h, TAU * u.y);
                        let wi = reflect(wo, h).normalize();
                        let wo_h = wo.dot(h);
                        if wo_h <= 0.0 || wi.z <= 0.0 {
                            return 0.0;
                        }
                        let pdf = b.d(h) * h.z / (4.0 * wo_h);
                        (b.eval(wo, wi).x * wi.z / pdf) as f64
                    })
                    .collect();
                let ((m_new, v_new), (m_old, v_old)) = (stats(&new), stats(&old));
                let se = ((v_new + v_old) / n as f64).sqrt();
                // Both unbiased: the same albedo.
                assert!(
                    (m_new - m_old).abs() < 4.0 * se,
                    "alpha={alpha} wo={deg}: mean {m_new} vs {m_old}"
                );
                assert!(
                    v_new < 0.5 * v_old,
                    "alpha={alpha} wo={deg}: variance {v_new} vs {v_old}"
                );
            }
        }
    }

    #[test]
    fn exact_masking_is_close_to_the_rational_one() {
        for (x, e) in [
            (0.1, 0.112_462_916_018_284_9),
            (0.5, 0.520_499_877_813_046_5),
            (1.0, 0.842_700_792_949_714_9),
            (2.0, 0.995_322_265_018_952_7),
            (2.4999, 0.999_592_830_099_666_6),
            (-3.0, -0.999_977_909_503_001_4),
            (5.0, 0.999_999_999_998_462_5),
        ] {
            assert!((erf(x) - e).abs() < 1e-14, "erf({x}) = {}", erf(x));
        }
        // Both branches of the exact Lambda (reference: Python's math.erfc).
        for (a, e) in [
            (0.3, 0.523_697_471_078_699_7),
            (1.0, 0.025_127_270_830_006_126),
            (2.4, 2.612_312_260_222_602_7e-5),
            (2.6, 7.756_834_977_948_611e-6),
            (4.0, 2.277_677_197_765_889_7e-10),
        ] {
            let l = smith_lambda(1.0 / a);
            assert!((l - e).abs() < 1e-9 * e, "Lambda({a}) = {l} vs {e}");
        }
        assert_eq!(smith_lambda(0.0), 0.0);
        // Walter's rational G1 is within 0.32% of the exact one.
        let b = Beckmann::new(0.3, Vec3::ONE);
        for k in 1..900 {
            let w = wo_at(k as f32 * 0.1);
            let (exact, rational) = (b.visible_g1(w), 1.0 / (1.0 + b.lambda(w)));
            assert!(exact > 0.0 && exact <= 1.0, "{w}: {exact}");
            assert!(
                (rational / exact - 1.0).abs() < 3.2e-3,
                "{w}: {exact} vs {rational}"
            );
        }
        assert_eq!(b.visible_g1(Vec3::X), 0.0);
        assert_eq!(b.visible_g1(Vec3::Z), 1.0);
    }

    #[test]
    fn the_tabulated_start_solves_to_the_same_slopes() {
        // from the table's start and from Jakob's fit the solver meets the
        // same tolerance on F, so the two slopes are the same quantile to
        // within it (as slopes they differ more in the tails, where the
        // density is small)
        let mut rng = crate::math::sampler::Rng::new(17, 3);
        let mut worst = 0.0f64;
        for _ in 0..100_000 {
            let tan = (rng.next_f32() as f64 * 12.0 - 6.0).exp2();
            let u = rng.next_f32() as f64;
            let norm = visible_normalization(tan);
            let cdf = |x: f64| (1.0 + erf(x) + tan / PI64.sqrt() * (-x * x).exp()) / norm.1;
            let from_table = solve_visible_slope(tan, norm, u, slope_guess(tan, u)).0;
            let from_fit = solve_visible_slope(tan, norm, u, jakob_fit(tan, norm.0, u)).0;
            worst = worst.max((cdf(from_table) - cdf(from_fit)).abs());
        }
        assert!(worst < 1e-7, "{worst}");
    }

    #[test]
    fn erf_inv_is_within_its_cdf_bound() {
        // |erf(erf_inv(y)) - y| / 2 is the error in probability of a slope.
        let mut worst = 0.0f64;
        for i in 0..=120_000 {
            let x = -6.0 + 1e-4 * i as f64;
            let y = erf(x);
            if y <= ERF_MIN_SLOPE || y >= -ERF_MIN_SLOPE {
                continue;
            }
            let xi = erf_inv(y);
            worst = worst.max((erf(xi) - y).abs() / 2.0);
            if x.abs() < 3.0 && x != 0.0 {
                assert!(
                    ((xi - x) / x).abs() < 1.3e-7,
                    "erf_inv({y}) = {xi}, not {x}"
                );
            }
        }
        assert!(worst < 2.4e-8, "{worst}");
    }

    #[test]
    fn visible_slope_inverts_its_cdf() {
        let cdf = |tan: f64, x: f64| {
            let k = tan / PI64.sqrt();
            (1.0 + erf(x) + k * (-x * x).exp()) / visible_normalization(tan).1
        };
        let one_minus = 1.0 - f32::EPSILON as f64 / 2.0;
        for tan in [0.0, 1e-9, 0.01, 0.3, 1.0, 4.0, 60.0, 1e7, 1e20] {
            let cot = if tan > 0.0 { 1.0 / tan } else { f64::INFINITY };
            let mut us = vec![0.0, 1e-12, 1e-6, 0.01, 0.3, 0.5, 0.77, 0.999_999, one_minus];
            us.extend((0..1000).map(|i| (i as f64 + 0.5) / 1000.0));
            for u in us {
                let x = visible_slope(tan, visible_normalization(tan), u);
                assert!(
                    x.is_finite() && x >= -MAX_SLOPE && x <= cot,
                    "{tan} {u}: {x}"
                );
                // erf_inv's bound and the iteration's tolerance.
                let err = (cdf(tan, x) - u).abs();
                assert!(err < 2.5e-8, "{tan} {u}: {x}, {err}");
            }
        }
    }

    #[test]
    fn fresnel_tints_towards_white_at_grazing() {
        let b = Beckmann::new(0.3, Vec3::new(0.9, 0.5, 0.1));
        assert!((b.fresnel(1.0) - b.f0()).length() < 1e-6);
        assert!((b.fresnel(0.0) - Vec3::ONE).length() < 1e-6);
    }

    #[test]
    fn reciprocal_and_finite() {
        for alpha in [MIN_BECKMANN_ALPHA, 0.05, 0.2, 0.6, 1.0] {
            let b: Bsdf = Beckmann::new(alpha, Vec3::new(0.9, 0.7, 0.5)).into();
            assert_reciprocal(&b);
            assert_finite_at_grazing(&b);
        }
        assert_eq!(
            Beckmann::new(f32::NAN, Vec3::ONE).alpha(),
            MIN_BECKMANN_ALPHA
        );
        // cos^4 underflows to 0 here: D must still be 0, not NaN.
        let h = Vec3::new(1.0, 0.0, 1e-20);
        assert_eq!(Beckmann::new(0.5, Vec3::ONE).d(h), 0.0);
    }
}
