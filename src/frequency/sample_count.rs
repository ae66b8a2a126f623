//! Spherical sampling rates of section 4: the light-sample count
//! N_L = 4 B^2 from the environment's bandwidth over the BRDF cone, and
//! eq. 3's visibility easing N_Omega = f_V + N_L, f_V = f(sigma_V / sigma_rho).
//!
//! # The easing (eq. 3; docs/ARCHITECTURE.md, section 5)
//!
//! As printed, f(x) = (N_max - N_Omega) e^(-(x - 1/2)^2 / 2) is already 0.88
//! of the budget at x = 0 (no occlusion), against the text. We use a
//! saturating Gaussian that is 0 without occlusion and reaches the whole
//! remaining budget by the time the occluded spread is half the cone:
//!
//! f(x) = (N_max - N_L) (1 - exp(-x^2 / (2 w^2))), w = [`EASING_WIDTH`]
//! = 0.5 / sqrt(2 ln 100) ~ 0.165, so f(1/2) = 0.99 (N_max - N_L).
//!
//! It is monotone, unlike the paper's Gaussian peaked at 1/2 which would
//! give fewer samples again for x > 1/2: eq. 5's sigma_V is the max over
//! two axes, so a shadow edge through the middle of the cone already has
//! x ~ 1, like a fully occluded cone; staying at the full budget is the
//! conservative choice. x is the occluded samples' angular spread over
//! sigma_rho (see [`coverage_ratio`]): eq. 3's sigma_V / sigma_rho divides a
//! world-unit spread by an angle, so we divide sigma_V by the mean occluder
//! distance first (scale invariant).

/// Width w of the easing's Gaussian (coverage-ratio units).
pub const EASING_WIDTH: f64 = 0.164_752_557_245_565_2;

/// Environment bandwidth over the BRDF cone, in cycles across the cone:
/// B_cone = B_L (cycles / radian) x the cone's diameter 2 x 3 sigma_rho
/// (radians, at most pi: the hemisphere).
pub fn cone_light_bandwidth(b_l: f64, sigma_rho: f64) -> f64 {
    b_l * (6.0 * sigma_rho).min(std::f64::consts::PI)
}

/// N_L = ceil(4 B^2) light samples (section 4, Shannon in 2D), B in cycles
/// over the cone ([`cone_light_bandwidth`]), at least 1 (a constant
/// environment needs one sample; not a clamp) and at most `n_max` (clamped
/// when the bandwidth asks for more, or B is NaN).
pub fn n_light_samples(b_cone: f64, n_max: u32) -> super::Clamped<u32> {
    let n_max = n_max.max(1);
    let raw = (4.0 * b_cone * b_cone).ceil();
    if raw.is_nan() || raw > n_max as f64 {
        super::Clamped::new(n_max, true)
    } else {
        super::Clamped::exact((raw as u32).max(1))
    }
}

/// Coverage ratio x of eq. 3: the occluded samples' angular spread
/// (radians, [`super::visibility::Occlusion::angular_spread`]) over the
/// cone's sigma_rho. A zero-width cone (mirror) gives +inf when anything is
/// occluded (on purpose: full budget) and 0 otherwise; NaN spread gives 0.
pub fn coverage_ratio(angular_spread: f64, sigma_rho: f64) -> f64 {
    if angular_spread.is_nan() || angular_spread <= 0.0 {
        0.0
    } else if sigma_rho.is_nan() || sigma_rho <= 0.0 {
        f64::INFINITY
    } else {
        angular_spread / sigma_rho
    }
}

/// f_V of eq. 3: extra spherical samples for occlusion,
/// (N_max - N_L) (1 - exp(-x^2 / (2 w^2))); 0 for x <= 0 (no occlusion) or
/// NaN, the whole remaining budget for x = +inf, 0 when N_L >= N_max.
pub fn occlusion_extra_samples(x: f64, n_l: u32, n_max: u32) -> f64 {
    let budget = n_max.saturating_sub(n_l) as f64;
    if x.is_nan() || x <= 0.0 {
        return 0.0;
    }
    let u = x / EASING_WIDTH;
    -budget * (-0.5 * u * u).exp_m1()
}

/// N_Omega = f_V + N_L (eq. 3): the total spherical sample count, with
/// `coverage` the ratio x when the cone has occlusion statistics, None when
/// nothing was occluded (f_V = 0 exactly). Never above max(N_L, N_max).
pub fn spherical_sample_count(n_l: u32, coverage: Option<f64>, n_max: u32) -> u32 {
    let extra = coverage.map_or(0.0, |x| occlusion_extra_samples(x, n_l, n_max));
    let n = n_l.saturating_add(extra.round() as u32);
    n.min(n_max.max(n_l))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::PI;

    #[test]
    fn light_samples_are_four_b_squared_within_budget() {
        assert_eq!(n_light_samples(0.0, 64).value, 1);
        assert!(!n_light_samples(0.0, 64).clamped);
        assert_eq!(n_light_samples(1.0, 64).value, 4);
        assert_eq!(n_light_samples(1.1, 64).value, 5); // ceil(4.84)
        assert_eq!(n_light_samples(4.0, 64), super::super::Clamped::exact(64));
        assert_eq!(
            n_light_samples(4.01, 64),
            super::super::Clamped::new(64, true)
        );
        assert_eq!(
            n_light_samples(1e6, 64),
            super::super::Clamped::new(64, true)
        );
        assert_eq!(
            n_light_samples(f64::NAN, 64),
            super::super::Clamped::new(64, true)
        );
        assert_eq!(n_light_samples(3.0, 0).value, 1);
        assert_eq!(cone_light_bandwidth(2.0, 0.1), 2.0 * 0.6000000000000001);
        assert_eq!(cone_light_bandwidth(2.0, 1.0), 2.0 * PI);
    }

    #[test]
    fn easing_endpoints() {
        let (n_l, n_max) = (16, 256);
        assert_eq!(occlusion_extra_samples(0.0, n_l, n_max), 0.0);
        assert_eq!(occlusion_extra_samples(f64::NAN, n_l, n_max), 0.0);
        assert_eq!(spherical_sample_count(n_l, None, n_max), n_l);
        assert_eq!(spherical_sample_count(n_l, Some(0.0), n_max), n_l);
        let half = occlusion_extra_samples(0.5, n_l, n_max);
        assert!((half - 0.99 * 240.0).abs() < 1e-9, "{half}");
        assert_eq!(occlusion_extra_samples(f64::INFINITY, n_l, n_max), 240.0);
        assert_eq!(spherical_sample_count(n_l, Some(2.0), n_max), n_max);
        assert!(occlusion_extra_samples(0.01, n_l, n_max) < 0.5); // negligible
        assert_eq!(occlusion_extra_samples(1.0, 300, 256), 0.0);
        assert_eq!(spherical_sample_count(300, Some(1.0), 256), 300);
        assert_eq!(coverage_ratio(0.0, 0.1), 0.0);
        assert_eq!(coverage_ratio(0.05, 0.1), 0.5);
        assert_eq!(coverage_ratio(0.05, 0.0), f64::INFINITY);
        assert_eq!(coverage_ratio(0.0, 0.0), 0.0);
    }

    proptest! {
        #[test]
        fn easing_is_monotone_and_within_budget(
            x in 0.0..10.0f64, dx in 0.0..1.0f64, n_l in 1u32..300, n_max in 1u32..300,
        ) {
            let a = occlusion_extra_samples(x, n_l, n_max);
            let b = occlusion_extra_samples(x + dx, n_l, n_max);
            prop_assert!(a.is_finite() && a >= 0.0 && a <= b + 1e-12);
            prop_assert!(b <= n_max.saturating_sub(n_l) as f64 + 1e-9);
            let n = spherical_sample_count(n_l, Some(x), n_max);
            prop_assert!(n >= n_l && n <= n_max.max(n_l));
        }
    }
}
