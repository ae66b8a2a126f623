//! Visibility statistics accumulated during a radiance point's spherical
//! integration (section 4 and 5.1): the occluder hit-point mean mu_o and
//! covariance Sigma_o of eq. 4 in the BRDF cone's frame, the coverage
//! sigma_V of eq. 5, the occluder distance moments and t_min of eq. 6, the
//! occlusion ratio, and the moments of |v_dot| B_L that eq. 19 needs.
//!
//! # Eq. 4 and what Sigma_o is here
//!
//! Eq. 4 as printed (its N read as N_L, the number of samples added):
//! mu_o = (1/A_o) sum w_i (1 - v_i) p_i, A_o = sum w_i (1 - v_i), with w_i
//! the BRDF pdf of sample i, and
//! Sigma_o = N_L / ((N_L - 1) A_o^2) sum (w_i (1 - v_i))^2 (p_i - mu_o)(p_i - mu_o)^T.
//! That second formula is the squared standard error of the weighted mean
//! mu_o (Cochran's estimator), not the spread of the occluders: with k equal
//! weights it is cov / k x N_L / (N_L - 1), so it shrinks as samples are
//! added, while the text uses Sigma_o as a coverage measure (eq. 5) and as
//! the spread of occluder distances whose mu_t - 3 sigma_t approximates the
//! *minimum* distance (eq. 6). We follow the text: [`Occlusion::sigma_o`] is
//! the weighted covariance of the occluder hit points,
//! Sigma_o = (1/A_o) sum w_i (1 - v_i) (p_i - mu_o)(p_i - mu_o)^T,
//! and the printed quantity stays available as
//! [`VisibilityStats::printed_eq4_covariance`] (N_L = 1 takes
//! N_L / (N_L - 1) as 1). The |v_dot| B_L moments of eq. 19 use the same
//! weighted mean and standard deviation.
//!
//! When nothing is occluded (A_o = 0) there are no statistics at all:
//! [`VisibilityStats::finish`] returns None, never NaN. The sums are kept in
//! one pass about running means (West's weighted update), so a far occluder
//! with a small spread keeps its precision.

use super::Clamped;
use glam::{DMat3, DVec3};

/// t_min of eq. 6 is kept >= this fraction of the mean occluder distance
/// mu_t (when mu_t - 3 sigma_t falls below it, including <= 0).
pub const T_MIN_MIN_FRACTION: f64 = 0.1;
/// Largest |v_dot| B_L accepted (cycles / second); larger or infinite
/// values are clamped to it (counted in [`VisibilityStats::clamped_inputs`]).
pub const MAX_TEMPORAL_SAMPLE: f64 = 1e30;

/// Orthonormal frame of the BRDF cone: `axis` is mu_rho, `tangent` and
/// `binormal` span the plane orthogonal to it. Local coordinates are
/// (tangent, binormal, axis).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConeFrame {
    /// Unit tangent t of eq. 5.
    pub tangent: DVec3,
    /// Unit binormal b of eq. 5.
    pub binormal: DVec3,
    /// Unit cone axis mu_rho.
    pub axis: DVec3,
}

impl ConeFrame {
    /// A frame from an axis and its tangent and binormal (all unit,
    /// mutually orthogonal; not checked).
    pub fn new(axis: DVec3, tangent: DVec3, binormal: DVec3) -> Self {
        Self {
            tangent,
            binormal,
            axis,
        }
    }

    /// A frame around `axis` (normalised here) with an arbitrary tangent.
    pub fn from_axis(axis: DVec3) -> Self {
        let axis = axis.normalize();
        let (tangent, binormal) = axis.any_orthonormal_pair();
        Self::new(axis, tangent, binormal)
    }

    /// Coordinates of a world-space vector in this frame.
    pub fn to_local(&self, v: DVec3) -> DVec3 {
        DVec3::new(v.dot(self.tangent), v.dot(self.binormal), v.dot(self.axis))
    }
}

/// What an occluded sample hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OccluderHit {
    /// Occluder hit point relative to the shading point, world space
    /// (world units).
    pub point: DVec3,
    /// |v_dot| B_L for this sample: the occluder's angular speed seen from
    /// the shading point ([`super::temporal::relative_angular_speed`],
    /// radians / second) times the bandwidth it slides across (eq. 18,
    /// [`super::temporal::occluded_light_bandwidth`], cycles / radian).
    pub angular_speed_times_b: f64,
}

/// Running weighted moments of one quantity (a point or a scalar), kept
/// about their means (West 1979): `mean` and `m` are the w-weighted mean and
/// scatter sum w (x - mean)(x - mean)^T, `mean2` and `m2` the same with
/// weights w^2 (for the printed eq. 4).
#[derive(Clone, Copy, Debug)]
struct Moments<V, M> {
    a: f64,
    mean: V,
    m: M,
    w2: f64,
    mean2: V,
    m2: M,
}

impl<V, M> Moments<V, M>
where
    V: Copy
        + std::ops::Sub<Output = V>
        + std::ops::Add<Output = V>
        + std::ops::Mul<f64, Output = V>,
    M: Copy + std::ops::Add<Output = M> + std::ops::Mul<f64, Output = M>,
{
    fn new(zero: V, zero_m: M) -> Self {
        Self {
            a: 0.0,
            mean: zero,
            m: zero_m,
            w2: 0.0,
            mean2: zero,
            m2: zero_m,
        }
    }

    fn add(&mut self, w: f64, x: V, outer: impl Fn(V, V) -> M) {
        if w <= 0.0 {
            return;
        }
        let old = self.a;
        self.a += w;
        let delta = x - self.mean;
        self.mean = self.mean + delta * (w / self.a);
        self.m = self.m + outer(delta, delta) * (old * w / self.a);
        let (u, old2) = (w * w, self.w2);
        self.w2 += u;
        let delta2 = x - self.mean2;
        self.mean2 = self.mean2 + delta2 * (u / self.w2);
        self.m2 = self.m2 + outer(delta2, delta2) * (old2 * u / self.w2);
    }

    /// Weighted covariance sum w (x - mean)(x - mean)^T / A.
    fn covariance(&self) -> M {
        self.m * (1.0 / self.a)
    }

    /// sum w^2 (x - mean)(x - mean)^T / A^2 (printed eq. 4 without N/(N-1)).
    fn printed_scatter(&self, outer: impl Fn(V, V) -> M) -> M {
        let d = self.mean2 - self.mean;
        (self.m2 + outer(d, d) * self.w2) * (1.0 / (self.a * self.a))
    }
}

/// Streaming accumulator of the visibility statistics of one radiance point.
#[derive(Clone, Debug)]
pub struct VisibilityStats {
    frame: ConeFrame,
    n_samples: u32,
    n_occluded: u32,
    clamped_inputs: u32,
    total_weight: f64,
    points: Moments<DVec3, DMat3>,
    temporal: Moments<f64, f64>,
}

fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

fn outer1(a: f64, b: f64) -> f64 {
    a * b
}

impl VisibilityStats {
    /// An empty accumulator for the BRDF cone `frame`.
    pub fn new(frame: ConeFrame) -> Self {
        Self {
            frame,
            n_samples: 0,
            n_occluded: 0,
            clamped_inputs: 0,
            total_weight: 0.0,
            points: Moments::new(DVec3::ZERO, DMat3::ZERO),
            temporal: Moments::new(0.0, 0.0),
        }
    }

    /// Adds one spherical sample of BRDF pdf `weight` (w_i of eq. 4):
    /// `occluder` is None when the sample reached the environment (v_i = 1).
    /// Guards, each counted in [`Self::clamped_inputs`]: a negative, NaN or
    /// infinite weight counts as 0; an occluder with a non-finite hit point
    /// is treated as not occluded; a NaN or negative |v_dot| B_L as 0, one
    /// above [`MAX_TEMPORAL_SAMPLE`] (or +inf) as that maximum.
    pub fn add(&mut self, weight: f64, occluder: Option<OccluderHit>) {
        self.n_samples += 1;
        let w = if weight >= 0.0 && weight.is_finite() {
            weight
        } else {
            self.clamped_inputs += 1;
            0.0
        };
        self.total_weight += w;
        let Some(hit) = occluder else { return };
        let p = self.frame.to_local(hit.point);
        if !p.is_finite() {
            self.clamped_inputs += 1;
            return;
        }
        let x = super::clamp_flag(hit.angular_speed_times_b, 0.0, MAX_TEMPORAL_SAMPLE, 0.0);
        if x.clamped {
            self.clamped_inputs += 1;
        }
        self.n_occluded += 1;
        self.points.add(w, p, outer);
        self.temporal.add(w, x.value, outer1);
    }

    /// Adds a sample that reached the environment.
    pub fn add_visible(&mut self, weight: f64) {
        self.add(weight, None);
    }

    /// Adds an occluded sample.
    pub fn add_occluded(&mut self, weight: f64, point: DVec3, angular_speed_times_b: f64) {
        self.add(
            weight,
            Some(OccluderHit {
                point,
                angular_speed_times_b,
            }),
        );
    }

    /// Number of samples added (N_L of eq. 4).
    pub fn sample_count(&self) -> u32 {
        self.n_samples
    }

    /// Number of occluded samples added.
    pub fn occluded_count(&self) -> u32 {
        self.n_occluded
    }

    /// Number of inputs a guard of [`Self::add`] changed.
    pub fn clamped_inputs(&self) -> u32 {
        self.clamped_inputs
    }

    /// Fraction of the BRDF weight that was occluded, A_o / sum w_i, in
    /// [0, 1]; 0 when nothing (or no weight) was added.
    pub fn occlusion_ratio(&self) -> f64 {
        if self.total_weight > 0.0 {
            (self.points.a / self.total_weight).min(1.0)
        } else {
            0.0
        }
    }

    /// The statistics, or None when no sample (of positive weight) was
    /// occluded: eq. 4 divides by A_o = 0 then, and there is nothing to say.
    pub fn finish(&self) -> Option<Occlusion> {
        if !self.has_occlusion() {
            return None;
        }
        let sigma_o = symmetric_psd(self.points.covariance());
        let var_t = self.temporal.covariance();
        Some(Occlusion::from_moments(
            self.points.mean,
            sigma_o,
            self.occlusion_ratio(),
            self.temporal.mean,
            var_t.max(0.0).sqrt(),
            self.n_occluded,
        ))
    }

    /// Eq. 4's Sigma_o exactly as printed, N_L / ((N_L - 1) A_o^2)
    /// sum w_i^2 (p_i - mu_o)(p_i - mu_o)^T (cone frame; N_L / (N_L - 1) = 1
    /// for N_L = 1): the squared standard error of mu_o, kept for diagnostics
    /// (see the module doc). None when nothing is occluded.
    pub fn printed_eq4_covariance(&self) -> Option<DMat3> {
        if !self.has_occlusion() {
            return None;
        }
        let n = self.n_samples as f64;
        let bessel = if self.n_samples >= 2 {
            n / (n - 1.0)
        } else {
            1.0
        };
        Some(symmetric_psd(self.points.printed_scatter(outer) * bessel))
    }

    fn has_occlusion(&self) -> bool {
        self.n_occluded > 0 && self.points.a > 0.0
    }
}

/// Symmetrises a covariance and clamps its diagonal to >= 0 (round-off).
fn symmetric_psd(m: DMat3) -> DMat3 {
    let s = (m + m.transpose()) * 0.5;
    let mut cols = s.to_cols_array_2d();
    for (i, col) in cols.iter_mut().enumerate() {
        col[i] = col[i].max(0.0);
    }
    DMat3::from_cols_array_2d(&cols)
}

/// Occlusion statistics of one radiance point (eq. 4-6, 19 inputs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Occlusion {
    /// mu_o: weighted mean occluder hit point, cone frame (world units).
    pub mu_o: DVec3,
    /// Sigma_o: weighted covariance of the hit points (eq. 4 as the text
    /// means it, see the module doc), cone frame (world units^2; symmetric).
    pub sigma_o: DMat3,
    /// sigma_V of eq. 5 (world units).
    pub sigma_v: f64,
    /// Angular spread of the occluded region, atan2(sigma_V, mu_t) (radians,
    /// scale invariant; ~ sigma_V / mu_t): the numerator of eq. 3's coverage
    /// ratio (see [`super::sample_count::coverage_ratio`]).
    pub angular_spread: f64,
    /// mu_t = ||mu_o|| (world units).
    pub mu_t: f64,
    /// sigma_t = sqrt(mu_rho^T Sigma_o mu_rho) (world units).
    pub sigma_t: f64,
    /// t_min of eq. 6 with its clamp (world units).
    pub t_min: Clamped<f64>,
    /// Occluded fraction of the BRDF weight, in [0, 1].
    pub occlusion_ratio: f64,
    /// Weighted mean of |v_dot| B_L over occluded samples (cycles / second).
    pub temporal_mean: f64,
    /// Its weighted standard deviation (cycles / second).
    pub temporal_std: f64,
    /// Number of occluded samples behind the statistics.
    pub occluded_samples: u32,
}

impl Occlusion {
    /// Derives sigma_V, mu_t, sigma_t, t_min and the angular spread from
    /// (possibly smoothed, section 5.1) moments mu_o and Sigma_o.
    pub fn from_moments(
        mu_o: DVec3,
        sigma_o: DMat3,
        occlusion_ratio: f64,
        temporal_mean: f64,
        temporal_std: f64,
        occluded_samples: u32,
    ) -> Self {
        let sigma_v = visibility_spread(&sigma_o);
        let (mu_t, sigma_t) = occluder_distance_moments(mu_o, &sigma_o);
        Self {
            mu_o,
            sigma_o,
            sigma_v,
            angular_spread: sigma_v.atan2(mu_t),
            mu_t,
            sigma_t,
            t_min: min_occluder_distance(mu_t, sigma_t),
            occlusion_ratio,
            temporal_mean,
            temporal_std,
            occluded_samples,
        }
    }

    /// B_t of eq. 19 for these occluders (cycles / second).
    pub fn temporal_bandwidth(&self) -> f64 {
        super::temporal::temporal_bandwidth(self.temporal_mean, self.temporal_std)
    }
}

/// Eq. 5: sigma_V = max(sqrt(t^T Sigma_o t), sqrt(b^T Sigma_o b)) with t, b
/// the cone frame's tangent and binormal (`sigma_o` in the cone frame).
pub fn visibility_spread(sigma_o: &DMat3) -> f64 {
    sigma_o.x_axis.x.max(sigma_o.y_axis.y).max(0.0).sqrt()
}

/// Section 5.1: mean occluder distance mu_t = ||mu_o|| and its standard
/// deviation along the cone axis sigma_t = sqrt(mu_rho^T Sigma_o mu_rho)
/// (cone frame).
pub fn occluder_distance_moments(mu_o: DVec3, sigma_o: &DMat3) -> (f64, f64) {
    (mu_o.length(), sigma_o.z_axis.z.max(0.0).sqrt())
}

/// Eq. 6: t_min = mu_t - 3 sigma_t, kept >= [`T_MIN_MIN_FRACTION`] mu_t
/// (flagged when that applies, which includes every t_min <= 0 and NaN).
pub fn min_occluder_distance(mu_t: f64, sigma_t: f64) -> Clamped<f64> {
    let floor = T_MIN_MIN_FRACTION * mu_t;
    let t = mu_t - 3.0 * sigma_t;
    if t >= floor {
        Clamped::exact(t)
    } else {
        Clamped::new(floor.max(0.0), true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    struct Sample {
        w: f64,
        hit: Option<(DVec3, f64)>,
    }

    fn accumulate(frame: ConeFrame, samples: &[Sample]) -> VisibilityStats {
        let mut v = VisibilityStats::new(frame);
        for s in samples {
            v.add(
                s.w,
                s.hit.map(|(p, x)| OccluderHit {
                    point: p,
                    angular_speed_times_b: x,
                }),
            );
        }
        v
    }

    struct Brute {
        mu: DVec3,
        cov: [[f64; 3]; 3],
        printed: [[f64; 3]; 3],
        mean_x: f64,
        std_x: f64,
    }

    /// The statistics evaluated directly (two passes), in the cone frame:
    /// the weighted covariance and eq. 4 as printed.
    fn brute_force(frame: &ConeFrame, samples: &[Sample]) -> Brute {
        let n = samples.len() as f64;
        let occ: Vec<(f64, DVec3, f64)> = samples
            .iter()
            .filter_map(|s| s.hit.map(|(p, x)| (s.w, frame.to_local(p), x)))
            .collect();
        let a_o: f64 = occ.iter().map(|o| o.0).sum();
        let mu = occ.iter().fold(DVec3::ZERO, |acc, o| acc + o.0 * o.1) / a_o;
        let mx = occ.iter().map(|o| o.0 * o.2).sum::<f64>() / a_o;
        let f = if n >= 2.0 { n / (n - 1.0) } else { 1.0 } / (a_o * a_o);
        let (mut cov, mut printed, mut var) = ([[0.0; 3]; 3], [[0.0; 3]; 3], 0.0);
        for (w, p, x) in &occ {
            let d = (*p - mu).to_array();
            for r in 0..3 {
                for c in 0..3 {
                    cov[r][c] += w * d[r] * d[c] / a_o;
                    printed[r][c] += f * w * w * d[r] * d[c];
                }
            }
            var += w * (x - mx) * (x - mx) / a_o;
        }
        Brute {
            mu,
            cov,
            printed,
            mean_x: mx,
            std_x: var.sqrt(),
        }
    }

    fn frame() -> ConeFrame {
        ConeFrame::from_axis(DVec3::new(0.3, -0.2, 0.9))
    }

    #[test]
    fn empty_and_unoccluded_have_no_statistics() {
        let v = VisibilityStats::new(frame());
        assert!(v.finish().is_none());
        assert_eq!(v.occlusion_ratio(), 0.0);
        let mut v = VisibilityStats::new(frame());
        for _ in 0..10 {
            v.add_visible(0.5);
        }
        assert!(v.finish().is_none());
        assert_eq!(v.occlusion_ratio(), 0.0);
        // Occluded only with zero weight: still no statistics.
        v.add_occluded(0.0, DVec3::ONE, 1.0);
        assert!(v.finish().is_none());
    }

    #[test]
    fn single_sample_has_zero_spread() {
        let f = frame();
        let p = f.axis * 2.0 + f.tangent * 0.5;
        let mut v = VisibilityStats::new(f);
        v.add_occluded(3.0, p, 7.0);
        let o = v.finish().unwrap();
        assert!((o.mu_o - f.to_local(p)).length() < 1e-15);
        assert_eq!(o.sigma_o, DMat3::ZERO);
        assert_eq!(o.sigma_v, 0.0);
        assert_eq!(o.sigma_t, 0.0);
        assert!((o.t_min.value - p.length()).abs() < 1e-15 && !o.t_min.clamped);
        assert_eq!((o.temporal_mean, o.temporal_std), (7.0, 0.0));
        assert_eq!(o.temporal_bandwidth(), 7.0);
        assert_eq!(o.occlusion_ratio, 1.0);
    }

    #[test]
    fn plane_at_known_distance() {
        // A symmetric grid of hits on a plane orthogonal to the axis at
        // distance D, equal weights, half the samples visible.
        for (d, h) in [(2.0, 0.3), (1e6, 1e-3)] {
            let f = frame();
            let mut samples = Vec::new();
            let mut xs = Vec::new();
            for i in -3..=3 {
                for j in -3..=3 {
                    let (x, y) = (h * i as f64, 0.5 * h * j as f64);
                    xs.push(x);
                    samples.push(Sample {
                        w: 1.0,
                        hit: Some((f.axis * d + f.tangent * x + f.binormal * y, 0.0)),
                    });
                    samples.push(Sample { w: 1.0, hit: None });
                }
            }
            let o = accumulate(f, &samples).finish().unwrap();
            let var_x = xs.iter().map(|x| x * x).sum::<f64>() / xs.len() as f64;
            let want_sigma_v = var_x.sqrt();
            assert!((o.mu_t - d).abs() <= 1e-12 * d, "{}", o.mu_t);
            // (Projecting D onto the frame rounds at ~1e-16 D.)
            assert!(o.sigma_t <= 1e-15 * d, "{}", o.sigma_t);
            assert!((o.t_min.value - d).abs() <= 1e-9 * d && !o.t_min.clamped);
            let tol = 1e-9 * want_sigma_v + 1e-15 * d;
            assert!(
                (o.sigma_v - want_sigma_v).abs() <= tol,
                "{} vs {want_sigma_v}",
                o.sigma_v
            );
            assert!((o.occlusion_ratio - 0.5).abs() < 1e-15);
            assert!((o.angular_spread - (want_sigma_v / d).atan()).abs() < 1e-12);
        }
    }

    #[test]
    fn printed_eq4_is_the_standard_error_not_the_spread() {
        // k equal-weight hits alternating at +-1 along the tangent: the
        // spread is 1 whatever k; the printed eq. 4 is ~1/k of it.
        let f = frame();
        for k in [2u32, 8, 32, 128] {
            let mut v = VisibilityStats::new(f);
            for i in 0..k {
                let s = if i % 2 == 0 { 1.0 } else { -1.0 };
                v.add_occluded(1.0, f.axis * 3.0 + f.tangent * s, 0.0);
            }
            let o = v.finish().unwrap();
            assert!((o.sigma_v - 1.0).abs() < 1e-12);
            let printed = v.printed_eq4_covariance().unwrap().x_axis.x;
            let n = k as f64;
            assert!(
                (printed - n / (n - 1.0) / n).abs() < 1e-12,
                "{k}: {printed}"
            );
        }
    }

    #[test]
    fn t_min_is_clamped_when_occluders_spread_along_the_axis() {
        let f = frame();
        let mut v = VisibilityStats::new(f);
        for i in 0..10 {
            v.add_occluded(1.0, f.axis * (1.0 + i as f64), 0.0);
        }
        let o = v.finish().unwrap();
        assert!(o.mu_t - 3.0 * o.sigma_t < 0.0);
        assert_eq!(o.t_min, Clamped::new(0.1 * o.mu_t, true));
        assert_eq!(
            min_occluder_distance(1.0, 0.2),
            Clamped::exact(1.0 - 0.6000000000000001)
        );
        assert_eq!(min_occluder_distance(1.0, 0.35), Clamped::new(0.1, true));
        assert_eq!(min_occluder_distance(0.0, 0.0), Clamped::exact(0.0));
        assert!(min_occluder_distance(f64::NAN, 1.0).clamped);
    }

    #[test]
    fn guards_count_bad_inputs() {
        let f = frame();
        let mut v = VisibilityStats::new(f);
        v.add(f64::NAN, None);
        v.add(-1.0, None);
        v.add_occluded(1.0, DVec3::new(f64::NAN, 0.0, 0.0), 0.0);
        v.add_occluded(1.0, f.axis, f64::INFINITY);
        v.add_occluded(1.0, f.axis, f64::NAN);
        assert_eq!(v.clamped_inputs(), 5);
        let o = v.finish().unwrap();
        assert!(o.temporal_mean.is_finite() && o.temporal_std.is_finite());
        assert!(o.sigma_v.is_finite() && o.t_min.value.is_finite());
    }

    fn arb_samples() -> impl Strategy<Value = Vec<(f64, bool, [f64; 3], f64)>> {
        prop::collection::vec(
            (
                0.0..10.0f64,
                any::<bool>(),
                [-5.0..5.0f64, -5.0..5.0f64, 0.1..20.0f64],
                0.0..100.0f64,
            ),
            1..64,
        )
    }

    proptest! {
        #[test]
        fn accumulator_matches_brute_force(raw in arb_samples(), s in 1e-3..1e3f64) {
            let f = frame();
            let mk = |scale: f64| -> Vec<Sample> {
                raw.iter().map(|&(w, occ, p, x)| Sample {
                    w,
                    hit: occ.then(|| ((f.tangent * p[0] + f.binormal * p[1] + f.axis * p[2]) * scale, x)),
                }).collect()
            };
            let samples = mk(1.0);
            let v = accumulate(f, &samples);
            let Some(o) = v.finish() else {
                prop_assert!(samples.iter().all(|s| s.hit.is_none() || s.w == 0.0));
                return Ok(());
            };
            let bf = brute_force(&f, &samples);
            let (mu, mx, sx) = (bf.mu, bf.mean_x, bf.std_x);
            let tol = 1e-9 * (1.0 + mu.length() * mu.length());
            prop_assert!((o.mu_o - mu).length() <= 1e-9 * (1.0 + mu.length()));
            let got = o.sigma_o.to_cols_array_2d();
            let printed = v.printed_eq4_covariance().unwrap().to_cols_array_2d();
            for r in 0..3 {
                for c in 0..3 {
                    prop_assert!((got[c][r] - bf.cov[r][c]).abs() <= tol, "{r}{c}: {} vs {}", got[c][r], bf.cov[r][c]);
                    prop_assert!((printed[c][r] - bf.printed[r][c]).abs() <= tol);
                }
            }
            prop_assert!((o.temporal_mean - mx).abs() <= 1e-9 * (1.0 + mx));
            prop_assert!((o.temporal_std - sx).abs() <= 1e-7 * (1.0 + sx));
            let total: f64 = samples.iter().map(|s| s.w).sum();
            let occ: f64 = samples.iter().filter(|s| s.hit.is_some()).map(|s| s.w).sum();
            prop_assert!((o.occlusion_ratio - occ / total).abs() <= 1e-12);
            prop_assert!(o.t_min.value > 0.0 && o.t_min.value <= o.mu_t);
            // Scaling the scene scales distances and keeps angles.
            let q = accumulate(f, &mk(s)).finish().unwrap();
            prop_assert!((q.mu_t - s * o.mu_t).abs() <= 1e-9 * s * o.mu_t);
            prop_assert!((q.sigma_v - s * o.sigma_v).abs() <= 1e-9 * s * (o.sigma_v + o.mu_t));
            prop_assert!((q.t_min.value - s * o.t_min.value).abs() <= 1e-9 * s * o.mu_t);
            prop_assert!((q.angular_spread - o.angular_spread).abs() <= 1e-9);
            // Scaling all pdfs changes nothing.
            let scaled: Vec<Sample> = samples.iter().map(|x| Sample { w: x.w * 7.5, hit: x.hit }).collect();
            let r = accumulate(f, &scaled).finish().unwrap();
            prop_assert!((r.sigma_v - o.sigma_v).abs() <= 1e-9 * (1.0 + o.sigma_v));
        }
    }
}
