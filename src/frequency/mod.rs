//! Frequency analysis of the shading signal (paper Appendix A and sections 4,
//! 5.1-5.3): the 2x2 spectral covariance operators and their closed forms,
//! the bandwidths that drive image sampling (B_S, eq. 7-8) and the cache
//! (B_x, B_theta, B_t), the BRDF cone (eq. 2, 25), the visibility statistics
//! (eq. 3-6), the temporal bandwidth of moving occluders (eq. 18-19) and the
//! cache validity radii and lifespan (section 5.2). Pure f64 math: no scene,
//! no rays, no images. The renderer converts its f32 data at the boundary.
//!
//! # Units (fixed here, once, for the whole renderer)
//!
//! | quantity | symbol | unit |
//! |---|---|---|
//! | positions, distances (d, t_min, hit points) | x, d, t | world unit |
//! | angles, cone half-angles, radii in direction | theta, r_theta | radian |
//! | time, lifespan | t, dt | second |
//! | curvature (k > 0 convex, see [`closed_forms`]) | k | 1 / world unit |
//! | spatial frequency | Omega_x | cycles / world unit |
//! | angular frequency (environment, object, image) | Omega_theta | cycles / radian |
//! | temporal frequency | Omega_t | cycles / second |
//! | covariance Sigma (over (spatial, angular) frequency) | Sigma | (cycles/unit)^2, cycles^2/(unit rad), (cycles/rad)^2 |
//! | variance sigma^2, standard deviation sigma of a spectrum | sigma | same unit as its frequency |
//! | bandwidth B = 3 sigma (eq. 8) | B_x, B_theta, B_S, B_L, B_t | same unit as its frequency |
//! | BRDF bandlimit b = 1 / cov_theta_theta (eq. 25) | b | (radian / cycle)^2 |
//! | angular speed of an occluder | \|v_dot\| | radian / second |
//! | pixel density (section 7) | | radiance points / pixel, in [B_MIN, 1] |
//!
//! Everything is invariant under a change of world unit: scaling the scene
//! by s (distances by s, curvature by 1/s) scales spatial bandwidths by 1/s
//! and leaves angular ones (B_theta, B_S) and pixel densities unchanged; the
//! tests check it. The only absolute (unit-dependent) constants are guards
//! far from any real scene ([`params::MIN_T_MIN`] and the maxima in
//! [`params`]).
//!
//! # Clamps, infinities and NaN
//!
//! No function returns NaN for the inputs it documents. Values that are
//! legitimately infinite (a radius for a zero bandwidth, a lifespan without
//! motion, the occluded bandwidths of a perfect mirror b = 0) are returned
//! as `f64::INFINITY` on purpose and say so in their doc comment. Every
//! clamp applied to per-pixel data is reported through [`Clamped`] so the
//! renderer can count clamps in its stats; the few functions on user
//! parameters that clamp silently say so in their doc comment.
//!
//! # Paper vs. implementation (docs/ARCHITECTURE.md, section 5)
//!
//! - The closed forms are derived from the operator chain as printed, not
//!   copied from the paper's print (which has the sign of k flipped and
//!   lacks a factor c_v^2 in the occluded (sigma_S^o)^2); k > 0 is convex.
//!   See [`closed_forms`].
//! - Eq. 4's printed Sigma_o is the squared standard error of mu_o (it
//!   shrinks like 1 / samples); the text uses it as the occluders' spread,
//!   so [`visibility`] computes the weighted covariance and keeps the
//!   printed one for diagnostics.
//! - Eq. 3's easing as printed is 0.88 of the budget without occlusion and
//!   divides a world-unit sigma_V by an angle; see [`sample_count`] for the
//!   saturating easing and the scale-invariant coverage ratio used instead.
//! - Eq. 2's Gamma functions use the classical three-term Stirling series
//!   after shifting the argument to >= 10 (error < 1e-10); see [`brdf_cone`].

pub mod bandwidth;
pub mod brdf_cone;
pub mod closed_forms;
pub mod operators;
pub mod params;
pub mod sample_count;
pub mod temporal;
pub mod validity;
pub mod visibility;

pub use bandwidth::{
    bandwidth_from_variance, occluded_bandwidths, pixel_density, t_min_unoccluded,
    unoccluded_bandwidths, Bandwidths,
};
pub use operators::Mat2;
pub use params::{ChainInputs, ChainParams};
pub use visibility::{ConeFrame, OccluderHit, Occlusion, VisibilityStats};

/// Maximum reconstruction filter radius f_max in pixels (section 7).
pub const F_MAX: f64 = 8.0;
/// Quality threshold q_eps_x of the spatial validity radius (section 5.2).
pub const Q_EPS_X: f64 = 1e-4;
/// Quality threshold q_eps_theta of the angular validity radius (section 5.2).
pub const Q_EPS_THETA: f64 = 1e-4;
/// Quality threshold q_eps_t of the temporal lifespan (section 5.2).
pub const Q_EPS_T: f64 = 1e-7;
/// A cached point is discarded when its occlusion ratio differs from the
/// one at the pixel it reprojects to by more than this (section 5.3).
pub const OCCLUSION_RATIO_THRESHOLD: f64 = 0.125;
/// Number of standard deviations in a bandwidth, B = 3 sigma (eq. 8).
pub const BANDWIDTH_SIGMAS: f64 = 3.0;

/// Minimum pixel density B_min = 1 / (2 f_max) (section 7, Shannon).
pub fn min_pixel_density(f_max: f64) -> f64 {
    1.0 / (2.0 * f_max)
}

/// A value together with whether a guard clamp changed it (or one of its
/// inputs). The renderer adds up `clamped` in its stats; `value` is always
/// usable.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Clamped<T> {
    /// The (possibly clamped) value.
    pub value: T,
    /// True when a clamp or guard changed the value or one of its inputs.
    pub clamped: bool,
}

impl<T> Clamped<T> {
    /// A value no clamp touched.
    pub fn exact(value: T) -> Self {
        Self {
            value,
            clamped: false,
        }
    }

    /// A value with an explicit clamp flag.
    pub fn new(value: T, clamped: bool) -> Self {
        Self { value, clamped }
    }

    /// Applies `f` to the value, keeping the flag.
    pub fn map<U>(self, f: impl FnOnce(T) -> U) -> Clamped<U> {
        Clamped {
            value: f(self.value),
            clamped: self.clamped,
        }
    }
}

/// Clamps `x` into `[lo, hi]`, mapping NaN to `nan_to`; the flag says whether
/// the value changed.
pub(crate) fn clamp_flag(x: f64, lo: f64, hi: f64, nan_to: f64) -> Clamped<f64> {
    if x.is_nan() {
        Clamped::new(nan_to, true)
    } else if x < lo {
        Clamped::new(lo, true)
    } else if x > hi {
        Clamped::new(hi, true)
    } else {
        Clamped::exact(x)
    }
}
