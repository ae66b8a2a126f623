//! Surface reflectance (BRDFs) in the local shading frame, where the normal
//! is +z and `cos_theta(w) == w.z`. Both `wo` (towards the viewer) and `wi`
//! (towards the light) point away from the surface and are unit vectors.
//!
//! Owns: evaluation (`f`, without the cosine), importance sampling and
//! solid-angle pdfs of the closed set of models in [`Bsdf`], and the mapping
//! from UsdPreviewSurface parameters. Does not own: shading frames (see
//! [`crate::math::frame`]), textures (the caller multiplies the diffuse
//! colour before building the BSDF), transmission (all models are opaque
//! reflectors: everything below the horizon is zero).

pub mod beckmann;
pub mod cone;
pub mod lambert;
pub mod mirror;
pub mod phong;

pub use beckmann::Beckmann;
pub use lambert::Lambert;
pub use mirror::Mirror;
pub use phong::Phong;

use glam::{Vec2, Vec3};

/// Smallest Beckmann roughness used. Below it the lobe is narrower than
/// f32 can resolve in the half vector (D peaks at 1/(pi alpha^2) > 3e5), so
/// eval and pdf become round-off noise; roughness that small should map to
/// [`Mirror`] instead, which the preview-surface mapping does for 0.
pub const MIN_BECKMANN_ALPHA: f32 = 1e-3;

/// A direction drawn from a BSDF.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BsdfSample {
    /// Sampled incident direction (local frame, unit, `wi.z > 0`).
    pub wi: Vec3,
    /// BRDF value for (wo, wi). For a delta lobe it is the pbrt convention
    /// `reflectance / cos_theta(wi)` so that `f * cos / pdf` still holds.
    pub f: Vec3,
    /// Solid-angle density of `wi`, always > 0; 1 for a delta lobe.
    pub pdf: f32,
    /// True when `wi` comes from a Dirac delta lobe: `eval` and `pdf` of the
    /// BSDF are 0 for it, and MIS with light sampling does not apply.
    pub delta: bool,
}

impl BsdfSample {
    /// Monte Carlo weight `f * cos_theta(wi) / pdf`, finite and >= 0.
    pub fn weight(&self) -> Vec3 {
        if self.pdf > 0.0 {
            finite_or_zero(self.f * (self.wi.z.abs() / self.pdf))
        } else {
            Vec3::ZERO
        }
    }
}

/// A BSDF for one view direction ([`Bsdf::at_view`]).
#[derive(Clone, Copy, Debug)]
pub struct ViewedBsdf<'b> {
    pub bsdf: &'b Bsdf,
    /// The view direction, local frame.
    pub wo: Vec3,
    beckmann: Option<beckmann::BeckmannView>,
}

impl ViewedBsdf<'_> {
    /// [`Bsdf::sample`] at this view.
    pub fn sample(&self, u: Vec2) -> Option<BsdfSample> {
        match self.bsdf {
            Bsdf::Beckmann(b) => b.sample_viewed(self.wo, self.beckmann.as_ref()?, u),
            other => other.sample(self.wo, u),
        }
    }

    /// [`Self::sample`] of each of `viewed` at `us` into `out` (same
    /// lengths), bit for bit, the Beckmann lanes' draws together
    /// ([`beckmann::sample_viewed_lanes`]).
    pub fn sample_many(viewed: &[ViewedBsdf], us: &[Vec2], out: &mut [Option<BsdfSample>]) {
        beckmann_lanes_apart(
            viewed,
            us,
            out,
            |v, u| match (v.bsdf, &v.beckmann) {
                (Bsdf::Beckmann(b), Some(view)) => Ok(beckmann::ViewedDraw {
                    bsdf: b,
                    wo: v.wo,
                    view,
                    u: *u,
                }),
                _ => Err(v.sample(*u)),
            },
            beckmann::sample_viewed_lanes,
        );
    }

    /// [`Bsdf::eval_and_pdf`] at this view.
    pub fn eval_and_pdf(&self, wi: Vec3) -> (Vec3, f32) {
        match self.bsdf {
            Bsdf::Beckmann(b) => b.eval_and_pdf_viewed(self.wo, wi, self.beckmann.as_ref()),
            other => other.eval_and_pdf(self.wo, wi),
        }
    }

    /// [`Self::eval_and_pdf`] of each of `viewed` at `wi` into `out` (same
    /// lengths), bit for bit, the Beckmann lanes evaluated together
    /// ([`beckmann::eval_and_pdf_lanes`]).
    pub fn eval_and_pdf_many(viewed: &[ViewedBsdf], wi: &[Vec3], out: &mut [(Vec3, f32)]) {
        beckmann_lanes_apart(
            viewed,
            wi,
            out,
            |v, wi| match v.bsdf {
                Bsdf::Beckmann(b) => b
                    .eval_draw(v.wo, *wi, v.beckmann.as_ref())
                    .ok_or((Vec3::ZERO, 0.0)),
                _ => Err(v.eval_and_pdf(*wi)),
            },
            beckmann::eval_and_pdf_lanes,
        );
    }
}

/// `out[k]` for each lane `k` of a batch of views and their inputs: `job`
/// either answers a lane itself (`Err`) or makes it a Beckmann job, and
/// the jobs of each [`beckmann::MAX_DRAWS`] lanes go through `kernel`
/// together.
fn beckmann_lanes_apart<'v, In, Job, Out: Copy + Default>(
    viewed: &'v [ViewedBsdf],
    inputs: &[In],
    out: &mut [Out],
    job: impl Fn(&'v ViewedBsdf, &In) -> Result<Job, Out>,
    kernel: impl Fn(&[Job], &mut [Out]),
) {
    assert!(
        viewed.len() == inputs.len() && inputs.len() == out.len(),
        "a batch of views: lengths differ"
    );
    let chunk = beckmann::MAX_DRAWS;
    for ((viewed, inputs), out) in viewed
        .chunks(chunk)
        .zip(inputs.chunks(chunk))
        .zip(out.chunks_mut(chunk))
    {
        let mut jobs: smallvec::SmallVec<[Job; beckmann::MAX_DRAWS]> = smallvec::SmallVec::new();
        let mut lanes = [0usize; beckmann::MAX_DRAWS];
        for (k, (v, input)) in viewed.iter().zip(inputs).enumerate() {
            match job(v, input) {
                Ok(j) => {
                    lanes[jobs.len()] = k;
                    jobs.push(j);
                }
                Err(o) => out[k] = o,
            }
        }
        let mut done = [Out::default(); beckmann::MAX_DRAWS];
        kernel(&jobs, &mut done[..jobs.len()]);
        for (o, k) in done[..jobs.len()].iter().zip(lanes) {
            out[k] = *o;
        }
    }
}

/// The closed set of reflectance models.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Bsdf {
    /// Ideal diffuse.
    Lambert(Lambert),
    /// Energy-normalized modified Phong (diffuse + glossy lobe).
    Phong(Phong),
    /// Beckmann microfacet conductor.
    Beckmann(Beckmann),
    /// Perfect specular reflector (delta).
    Mirror(Mirror),
}

impl Bsdf {
    /// BRDF value `f(wo, wi)` without the cosine; 0 when either direction is
    /// on or below the horizon, and always 0 for the delta [`Mirror`].
    pub fn eval(&self, wo: Vec3, wi: Vec3) -> Vec3 {
        match self {
            Bsdf::Lambert(b) => b.eval(wo, wi),
            Bsdf::Phong(b) => b.eval(wo, wi),
            Bsdf::Beckmann(b) => b.eval(wo, wi),
            Bsdf::Mirror(b) => b.eval(wo, wi),
        }
    }

    /// Draws `wi` for `wo` from the uniform point `u` in [0,1)^2; `None`
    /// when `wo` is below the horizon or the draw leaves the hemisphere.
    pub fn sample(&self, wo: Vec3, u: Vec2) -> Option<BsdfSample> {
        match self {
            Bsdf::Lambert(b) => b.sample(wo, u),
            Bsdf::Phong(b) => b.sample(wo, u),
            Bsdf::Beckmann(b) => b.sample(wo, u),
            Bsdf::Mirror(b) => b.sample(wo, u),
        }
    }

    /// Solid-angle density with which [`Self::sample`] returns `wi`; 0 for
    /// the delta mirror and below the horizon.
    pub fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        match self {
            Bsdf::Lambert(b) => b.pdf(wo, wi),
            Bsdf::Phong(b) => b.pdf(wo, wi),
            Bsdf::Beckmann(b) => b.pdf(wo, wi),
            Bsdf::Mirror(b) => b.pdf(wo, wi),
        }
    }

    /// `(eval(wo, wi), pdf(wo, wi))`, bit for bit; Beckmann finds the half
    /// vector and `D(h)` once for both.
    pub fn eval_and_pdf(&self, wo: Vec3, wi: Vec3) -> (Vec3, f32) {
        match self {
            Bsdf::Beckmann(b) => b.eval_and_pdf(wo, wi),
            _ => (self.eval(wo, wi), self.pdf(wo, wi)),
        }
    }

    /// The BSDF seen from `wo`: [`Self::sample`] and [`Self::eval_and_pdf`]
    /// for that `wo`, bit for bit, with what they need of `wo` alone found
    /// once (a Beckmann lobe's visible-slope normalization, an erf and an
    /// exp, which both would otherwise find again).
    pub fn at_view(&self, wo: Vec3) -> ViewedBsdf<'_> {
        ViewedBsdf {
            bsdf: self,
            wo,
            beckmann: match self {
                Bsdf::Beckmann(b) => b.view(wo),
                _ => None,
            },
        }
    }

    /// True when the BSDF is purely a delta lobe (light sampling is useless).
    pub fn is_delta(&self) -> bool {
        matches!(self, Bsdf::Mirror(_))
    }

    /// Maps UsdPreviewSurface inputs to a model:
    /// - `metallic < 0.5`: [`Lambert`] with `diffuse_color` (the 4% specular
    ///   coat of the preview surface is out of scope);
    /// - `metallic >= 0.5`, `roughness > 0`: [`Beckmann`] with
    ///   `alpha = roughness^2` (clamped to [`MIN_BECKMANN_ALPHA`]) and
    ///   `f0 = diffuse_color`;
    /// - `metallic >= 0.5`, `roughness == 0`: [`Mirror`] tinted by
    ///   `diffuse_color`.
    ///
    /// `diffuse_color` is clamped to [0, 1] and roughness to [0, 1]; NaN
    /// inputs count as 0.
    pub fn from_preview_surface(diffuse_color: Vec3, roughness: f32, metallic: f32) -> Bsdf {
        let color = sanitize_color(diffuse_color).min(Vec3::ONE);
        let roughness = clamp_nan_low(roughness, 0.0, 1.0);
        if metallic.is_nan() || metallic < 0.5 {
            Bsdf::Lambert(Lambert::new(color))
        } else if roughness > 0.0 {
            Bsdf::Beckmann(Beckmann::new(roughness * roughness, color))
        } else {
            Bsdf::Mirror(Mirror::new(color))
        }
    }
}

impl From<Lambert> for Bsdf {
    fn from(b: Lambert) -> Self {
        Bsdf::Lambert(b)
    }
}

impl From<Phong> for Bsdf {
    fn from(b: Phong) -> Self {
        Bsdf::Phong(b)
    }
}

impl From<Beckmann> for Bsdf {
    fn from(b: Beckmann) -> Self {
        Bsdf::Beckmann(b)
    }
}

impl From<Mirror> for Bsdf {
    fn from(b: Mirror) -> Self {
        Bsdf::Mirror(b)
    }
}

/// Replaces negative and NaN components by 0 (inputs come from scene files).
pub(crate) fn sanitize_color(c: Vec3) -> Vec3 {
    let fix = |x: f32| if x > 0.0 { x.min(f32::MAX) } else { 0.0 };
    Vec3::new(fix(c.x), fix(c.y), fix(c.z))
}

/// Clamps `x` to `[lo, hi]` with NaN going to `lo` (`f32::clamp` would
/// propagate the NaN from a scene file).
pub(crate) fn clamp_nan_low(x: f32, lo: f32, hi: f32) -> f32 {
    if x >= lo {
        x.min(hi)
    } else {
        lo
    }
}

/// Last-line guard: any non-finite component becomes 0.
pub(crate) fn finite_or_zero(c: Vec3) -> Vec3 {
    if c.is_finite() {
        c
    } else {
        Vec3::ZERO
    }
}

/// Shared numerical checks for the models' tests.
#[cfg(test)]
pub(crate) mod testing {
    use super::*;
    use crate::math::chi2::{integrate_sphere, Chi2Outcome, DirectionalChi2, ThetaSpacing};
    use crate::math::frame::reflect_local;
    use crate::math::sampler::Rng;

    /// Unit local direction at `deg` degrees from the normal (in the xz
    /// plane, slightly rotated in azimuth to avoid symmetric special cases).
    pub fn wo_at(deg: f32) -> Vec3 {
        let t = deg.to_radians();
        let phi: f32 = 0.3;
        Vec3::new(t.sin() * phi.cos(), t.sin() * phi.sin(), t.cos()).normalize()
    }

    /// The angles every model is tested at: near normal, 45 deg, grazing.
    pub const ANGLES: [f32; 3] = [1.0, 45.0, 85.0];

    /// Chi-square of `sample` against `pdf`, binned around the normal
    /// (broad lobes) or around the mirror direction (peaked lobes).
    pub fn chi2(bsdf: &Bsdf, wo: Vec3, peaked: bool, tests: usize) -> Chi2Outcome {
        let base = DirectionalChi2::default().with_significance(0.01 / tests as f64);
        let cfg = if peaked {
            base.with_axis(reflect_local(wo))
                .with_spacing(ThetaSpacing::Power(2.0))
        } else {
            base
        };
        cfg.run(|u| bsdf.sample(wo, u).map(|s| s.wi), |wi| bsdf.pdf(wo, wi))
    }

    /// Directional albedo ∫ f(wo, wi) cos(theta_i) dwi by quadrature,
    /// refined around the mirror direction.
    pub fn albedo(bsdf: &Bsdf, wo: Vec3) -> Vec3 {
        let channel = |k: usize| {
            integrate_sphere(
                reflect_local(wo),
                ThetaSpacing::Power(2.0),
                (64, 64),
                1e-9,
                |wi| (bsdf.eval(wo, wi)[k] * wi.z.max(0.0)) as f64,
            )
        };
        Vec3::new(channel(0) as f32, channel(1) as f32, channel(2) as f32)
    }

    /// Monte Carlo albedo from the sampler's weights.
    pub fn sampled_albedo(bsdf: &Bsdf, wo: Vec3, n: usize) -> Vec3 {
        let mut rng = Rng::new(17, 3);
        let sum: Vec3 = (0..n)
            .filter_map(|_| bsdf.sample(wo, rng.next_vec2()))
            .map(|s| s.weight())
            .sum();
        sum / n as f32
    }

    /// Asserts that samples carry exactly `eval` and `pdf` of their `wi`.
    pub fn assert_sample_matches_eval(bsdf: &Bsdf, wo: Vec3) {
        let mut rng = Rng::new(5, 1);
        let mut hits = 0;
        for _ in 0..10_000 {
            let Some(s) = bsdf.sample(wo, rng.next_vec2()) else {
                continue;
            };
            hits += 1;
            assert!(s.wi.z > 0.0 && (s.wi.length() - 1.0).abs() < 1e-4, "{s:?}");
            assert!(s.pdf > 0.0 && s.pdf.is_finite() && s.f.is_finite(), "{s:?}");
            let (f, pdf) = (bsdf.eval(wo, s.wi), bsdf.pdf(wo, s.wi));
            assert_eq!(bsdf.eval_and_pdf(wo, s.wi), (f, pdf), "{s:?}");
            assert!(
                (s.f - f).abs().max_element() <= 1e-5 * f.max_element().max(1.0),
                "{s:?} {f}"
            );
            assert!((s.pdf - pdf).abs() <= 1e-5 * pdf.max(1.0), "{s:?} {pdf}");
        }
        assert!(hits > 1000, "only {hits} samples succeeded");
    }

    /// Asserts `eval(wo, wi) == eval(wi, wo)` on random upper directions.
    pub fn assert_reciprocal(bsdf: &Bsdf) {
        let mut rng = Rng::new(8, 2);
        for _ in 0..5_000 {
            let a = crate::math::warp::sample_uniform_hemisphere(rng.next_vec2());
            let b = crate::math::warp::sample_uniform_hemisphere(rng.next_vec2());
            let (f, g) = (bsdf.eval(a, b), bsdf.eval(b, a));
            let scale = f.max_element().max(1.0);
            assert!(
                (f - g).abs().max_element() <= 1e-4 * scale,
                "{a} {b}: {f} vs {g}"
            );
        }
    }

    /// Asserts finite, non-negative results for grazing and degenerate input.
    pub fn assert_finite_at_grazing(bsdf: &Bsdf) {
        let graze = Vec3::new((1.0f32 - 1e-14).sqrt(), 0.0, 1e-7);
        let dirs = [
            Vec3::new(1.0, 0.0, 1e-20),
            Vec3::new(0.0, -1.0, 1e-30),
            graze,
            Vec3::new(-graze.x, 0.0, 1e-7),
            Vec3::new(0.0, graze.x, 1e-7),
            Vec3::Z,
            Vec3::X,
            -Vec3::Z,
            wo_at(45.0),
        ];
        let mut rng = Rng::new(1, 1);
        for wo in dirs {
            for wi in dirs {
                let (f, pdf) = (bsdf.eval(wo, wi), bsdf.pdf(wo, wi));
                assert!(f.is_finite() && f.min_element() >= 0.0, "{wo} {wi}: {f}");
                assert!(pdf.is_finite() && pdf >= 0.0, "{wo} {wi}: {pdf}");
            }
            for _ in 0..1000 {
                if let Some(s) = bsdf.sample(wo, rng.next_vec2()) {
                    assert!(s.f.is_finite() && s.pdf.is_finite() && s.pdf > 0.0, "{s:?}");
                    assert!(s.wi.is_finite() && s.weight().is_finite(), "{s:?}");
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One BSDF of each model, Beckmann smooth and rough.
    fn every_model() -> [Bsdf; 5] {
        [
            Lambert::new(Vec3::splat(0.5)).into(),
            Phong::new(Vec3::splat(0.3), Vec3::splat(0.4), 40.0).into(),
            Beckmann::new(0.05, Vec3::new(0.9, 0.6, 0.3)).into(),
            Beckmann::new(0.35, Vec3::splat(0.95)).into(),
            Mirror::new(Vec3::ONE).into(),
        ]
    }

    /// A direction anywhere on the sphere, uniform in `u`.
    fn sphere(u: Vec2) -> Vec3 {
        let z = 1.0 - 2.0 * u.x;
        let r = (1.0 - z * z).max(0.0).sqrt();
        let (s, c) = (std::f32::consts::TAU * u.y).sin_cos();
        Vec3::new(r * c, r * s, z)
    }

    #[test]
    fn a_viewed_bsdf_samples_and_evaluates_as_the_bsdf_does() {
        let mut rng = crate::math::sampler::Rng::new(8, 1);
        for bsdf in &every_model() {
            for _ in 0..20_000 {
                // views on both sides of the horizon, grazing ones included
                let wo = sphere(rng.next_vec2());
                let (wi, u) = (sphere(rng.next_vec2()), rng.next_vec2());
                let viewed = bsdf.at_view(wo);
                assert_eq!(viewed.sample(u), bsdf.sample(wo, u), "{bsdf:?} {wo} {u}");
                let (a, b) = (viewed.eval_and_pdf(wi), bsdf.eval_and_pdf(wo, wi));
                assert!(
                    a.0.to_array().map(f32::to_bits) == b.0.to_array().map(f32::to_bits)
                        && a.1.to_bits() == b.1.to_bits(),
                    "{bsdf:?} {wo} {wi}: {a:?} {b:?}"
                );
            }
        }
    }

    #[test]
    fn many_views_at_once_are_the_views_one_by_one() {
        let mut rng = crate::math::sampler::Rng::new(9, 2);
        let bsdfs = every_model();
        let bits = |(f, pdf): (Vec3, f32)| (f.to_array().map(f32::to_bits), pdf.to_bits());
        // mixed batches, and batches without a Beckmann lane
        for (batch, kinds) in [(100, 5), (70, 2), (9, 5)] {
            let viewed: Vec<ViewedBsdf> = (0..batch)
                .map(|k| bsdfs[(k * 7 + k / 3) % kinds].at_view(sphere(rng.next_vec2())))
                .collect();
            let us: Vec<Vec2> = (0..batch).map(|_| rng.next_vec2()).collect();
            let wi: Vec<Vec3> = (0..batch).map(|_| sphere(rng.next_vec2())).collect();
            let mut sampled = vec![None; batch];
            ViewedBsdf::sample_many(&viewed, &us, &mut sampled);
            let mut values = vec![(Vec3::ZERO, 0.0); batch];
            ViewedBsdf::eval_and_pdf_many(&viewed, &wi, &mut values);
            for k in 0..batch {
                assert_eq!(sampled[k], viewed[k].sample(us[k]), "{:?}", viewed[k]);
                assert_eq!(bits(values[k]), bits(viewed[k].eval_and_pdf(wi[k])));
            }
        }
    }

    #[test]
    fn preview_surface_mapping_follows_the_documented_rule() {
        let c = Vec3::new(0.8, 0.5, 0.2);
        assert_eq!(
            Bsdf::from_preview_surface(c, 0.7, 0.0),
            Lambert::new(c).into()
        );
        assert_eq!(
            Bsdf::from_preview_surface(c, 0.0, 0.49),
            Lambert::new(c).into()
        );
        assert_eq!(
            Bsdf::from_preview_surface(c, 0.5, 0.5),
            Beckmann::new(0.25, c).into()
        );
        assert_eq!(
            Bsdf::from_preview_surface(c, 0.0, 1.0),
            Mirror::new(c).into()
        );
        // Tiny roughness clamps alpha instead of producing a degenerate lobe.
        let Bsdf::Beckmann(b) = Bsdf::from_preview_surface(c, 1e-4, 1.0) else {
            panic!("expected Beckmann");
        };
        assert_eq!(b.alpha(), MIN_BECKMANN_ALPHA);
        // Out-of-range and NaN inputs are clamped, never propagated.
        let Bsdf::Lambert(l) =
            Bsdf::from_preview_surface(Vec3::new(2.0, -1.0, f32::NAN), 0.5, f32::NAN)
        else {
            panic!("expected Lambert");
        };
        assert_eq!(l.albedo(), Vec3::new(1.0, 0.0, 0.0));
        assert!(Bsdf::from_preview_surface(c, f32::NAN, 1.0).is_delta());
    }

    #[test]
    fn weight_guards_zero_pdf() {
        let s = BsdfSample {
            wi: Vec3::Z,
            f: Vec3::ONE,
            pdf: 0.0,
            delta: false,
        };
        assert_eq!(s.weight(), Vec3::ZERO);
    }
}
