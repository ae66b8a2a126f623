//! Bandwidths from variances (eq. 8, B = 3 sigma): the screen-space
//! bandwidth B_S (eq. 7-8) and the object-space B_x, B_theta the cache
//! stores, for the occluded derivation (always used for sampling and the
//! cache) and the unoccluded one (statistic-smoothing filter sizes); the
//! t_min used when nothing occludes; and the pixel density of section 7.

use super::closed_forms::{
    occluded_image_angular_variance, occluded_object_angular_variance,
    occluded_object_spatial_variance, unoccluded_image_angular_variance,
    unoccluded_object_angular_variance, unoccluded_object_spatial_variance,
};
use super::params::ChainParams;
use super::{min_pixel_density, Clamped, BANDWIDTH_SIGMAS};

/// t_min used when no sample is occluded, as a multiple of the scene's
/// bounding radius (Appendix A: "proportional to the scene's bounds").
pub const T_MIN_UNOCCLUDED_FACTOR: f64 = 10.0;

/// Bandwidth of a spectrum from its variance, B = 3 sqrt(sigma^2) (eq. 8).
/// +inf for an infinite variance; negative variances (round-off) give 0.
pub fn bandwidth_from_variance(variance: f64) -> f64 {
    BANDWIDTH_SIGMAS * variance.max(0.0).sqrt()
}

/// The bandwidths of one radiance point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bandwidths {
    /// Object-space spatial bandwidth B_x (cycles / world unit).
    pub spatial: f64,
    /// Object-space angular bandwidth B_theta (cycles / radian).
    pub angular: f64,
    /// Screen-space bandwidth B_S = 3 sqrt(sigma_theta^2) (eq. 8), the
    /// image-space angular bandwidth at the eye (cycles / radian).
    pub screen: f64,
}

/// Bandwidths from the occluded derivation (eq. 7-8 and Appendix A): the
/// ones the paper uses for sampling density and cache validity, with t_min
/// from eq. 6 or [`t_min_unoccluded`]. All +inf for a mirror (b = 0).
pub fn occluded_bandwidths(p: &ChainParams) -> Bandwidths {
    Bandwidths {
        spatial: bandwidth_from_variance(occluded_object_spatial_variance(p)),
        angular: bandwidth_from_variance(occluded_object_angular_variance(p)),
        screen: bandwidth_from_variance(occluded_image_angular_variance(p)),
    }
}

/// Bandwidths from the unoccluded derivation (Appendix A), used for the
/// filter sizes of the visibility-statistics smoothing (section 5.1).
/// Always finite.
pub fn unoccluded_bandwidths(p: &ChainParams) -> Bandwidths {
    Bandwidths {
        spatial: bandwidth_from_variance(unoccluded_object_spatial_variance(p)),
        angular: bandwidth_from_variance(unoccluded_object_angular_variance(p)),
        screen: bandwidth_from_variance(unoccluded_image_angular_variance(p)),
    }
}

/// t_min to use where nothing is occluded: [`T_MIN_UNOCCLUDED_FACTOR`] x the
/// scene's bounding radius (world units), so occluded and unoccluded
/// regions blend without a hard switch (Appendix A). A non-positive radius
/// gives 0 and the chain's guard (MIN_T_MIN) then applies and is flagged.
pub fn t_min_unoccluded(scene_radius: f64) -> f64 {
    T_MIN_UNOCCLUDED_FACTOR * scene_radius.max(0.0)
}

/// Pixel sampling density of section 7:
/// clamp(B_S max(fov_x / W, fov_y / H), B_min, 1) with B_min = 1/(2 f_max).
/// B_S in cycles / radian times radians / pixel is cycles / pixel, read as
/// radiance points per pixel. `clamped` reports when either bound applied
/// (or B_S was NaN, treated as +inf: density 1).
pub fn pixel_density(
    b_s: f64,
    fov_x: f64,
    fov_y: f64,
    width: u32,
    height: u32,
    f_max: f64,
) -> Clamped<f64> {
    let rad_per_px = (fov_x / width.max(1) as f64).max(fov_y / height.max(1) as f64);
    let raw = b_s * rad_per_px;
    let lo = min_pixel_density(f_max).min(1.0);
    super::clamp_flag(raw, lo, 1.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::super::params::ChainInputs;
    use super::*;
    use proptest::prelude::*;

    fn params(k: f64, d: f64, t: f64, b: f64) -> ChainParams {
        ChainParams::new(ChainInputs {
            light_bandwidth: 12.0,
            cos_theta_i: 0.7,
            cos_theta_v: 0.8,
            curvature: k,
            eye_distance: d,
            t_min: t,
            bandlimit: b,
        })
        .value
    }

    #[test]
    fn bandwidth_is_three_sigma() {
        assert_eq!(bandwidth_from_variance(4.0), 6.0);
        assert_eq!(bandwidth_from_variance(-1e-18), 0.0);
        assert_eq!(bandwidth_from_variance(f64::INFINITY), f64::INFINITY);
        let p = params(0.1, 2.0, 3.0, 0.5);
        let b = occluded_bandwidths(&p);
        assert_eq!(b.angular, 3.0 * 2f64.sqrt());
        assert!(b.spatial > 0.0 && b.screen > 0.0);
        // Mirror: occluded is +inf by design, unoccluded finite.
        let m = params(0.1, 2.0, 3.0, 0.0);
        assert_eq!(occluded_bandwidths(&m).screen, f64::INFINITY);
        assert!(unoccluded_bandwidths(&m).screen.is_finite());
        assert_eq!(t_min_unoccluded(2.5), 25.0);
        assert_eq!(t_min_unoccluded(-1.0), 0.0);
    }

    #[test]
    fn pixel_density_formula_and_clamps() {
        let fov = 1.0; // radians
                       // 1000 px over 1 rad: B_S = 100 cycles/rad -> 0.1 cycles/px.
        let d = pixel_density(100.0, fov, 0.5, 1000, 1000, 8.0);
        assert_eq!(d, Clamped::exact(100.0 * 1e-3));
        // Vertical wins when it has more radians per pixel.
        let d = pixel_density(100.0, 1.0, 1.0, 1000, 500, 8.0);
        assert_eq!(d, Clamped::exact(100.0 * 2e-3));
        assert_eq!(
            pixel_density(0.0, fov, fov, 100, 100, 8.0),
            Clamped::new(1.0 / 16.0, true)
        );
        assert_eq!(
            pixel_density(1e9, fov, fov, 100, 100, 8.0),
            Clamped::new(1.0, true)
        );
        assert_eq!(
            pixel_density(f64::INFINITY, fov, fov, 100, 100, 8.0).value,
            1.0
        );
        assert_eq!(
            pixel_density(f64::NAN, fov, fov, 100, 100, 8.0),
            Clamped::new(1.0, true)
        );
        assert_eq!(min_pixel_density(super::super::F_MAX), 1.0 / 16.0);
    }

    proptest! {
        #[test]
        fn bandwidths_scale_with_the_scene(
            k in -10.0..10.0f64, d in 0.01..100.0f64, t in 0.01..100.0f64,
            b in 1e-4..40.0f64, s in 1e-3..1e3f64,
        ) {
            let (p, q) = (params(k, d, t, b), params(k / s, d * s, t * s, b));
            for (x, y) in [(occluded_bandwidths(&p), occluded_bandwidths(&q)),
                           (unoccluded_bandwidths(&p), unoccluded_bandwidths(&q))] {
                let close = |u: f64, v: f64| (u - v).abs() <= 1e-9 * u.abs().max(v.abs()) + 1e-300;
                prop_assert!(close(y.spatial, x.spatial / s));
                prop_assert!(close(y.angular, x.angular));
                prop_assert!(close(y.screen, x.screen));
            }
            // The pixel density follows B_S, so it is invariant too.
            let dp = pixel_density(occluded_bandwidths(&p).screen, 0.8, 0.45, 1280, 720, 8.0);
            let dq = pixel_density(occluded_bandwidths(&q).screen, 0.8, 0.45, 1280, 720, 8.0);
            prop_assert!((dp.value - dq.value).abs() <= 1e-9 * dp.value);
        }
    }
}
