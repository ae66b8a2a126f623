//! Temporal bandwidth of a radiance point (section 5.2-5.3): the angular
//! speed of an occluder seen from the shading point, eq. 18's single-patch
//! bound |v_dot| B_L, eq. 19's mean + 3 std over the occluded samples, the
//! lighting-rotation bandwidth of an animated dome (Egan et al. 2009) and
//! their maximum, the B_t that sets a cached point's lifespan.

use glam::DVec3;

/// Angular speed (radians / second) of an occluder point seen from a
/// receiver point, both moving: the component of the relative velocity
/// v_occ - v_rec perpendicular to the ray receiver -> occluder, divided by
/// their distance. Scale invariant (positions and velocities in world
/// units, world units / second). At distance 0 (an occluder at the shading
/// point) it is +inf on purpose for any nonzero relative velocity, and 0
/// when nothing moves; [`super::visibility::VisibilityStats::add`] clamps
/// what it is given.
pub fn relative_angular_speed(
    occluder_point: DVec3,
    occluder_velocity: DVec3,
    receiver_point: DVec3,
    receiver_velocity: DVec3,
) -> f64 {
    let r = occluder_point - receiver_point;
    let v = occluder_velocity - receiver_velocity;
    let dist = r.length();
    if dist.is_nan() || dist <= 0.0 {
        return if v.length() > 0.0 { f64::INFINITY } else { 0.0 };
    }
    let dir = r / dist;
    (v - dir * v.dot(dir)).length() / dist
}

/// Eq. 18: bandwidth bound of a single moving occluder patch,
/// B_t,single = |v_dot| B_L (radians / second x cycles / radian = cycles /
/// second).
pub fn occluder_temporal_bandwidth(angular_speed: f64, b_l: f64) -> f64 {
    angular_speed.abs() * b_l
}

/// Eq. 19: B_t = mu[|v_dot| B_L] + 3 sigma[|v_dot| B_L] over the occluded
/// samples ([`super::visibility::Occlusion`] has both), cycles / second.
pub fn temporal_bandwidth(mean: f64, std: f64) -> f64 {
    mean + 3.0 * std
}

/// Bandwidth of a rotating distant environment (Egan et al. 2009, as the
/// paper applies it in section 5.2): a dome turning at |omega| radians /
/// second shifts a signal of angular bandwidth B_L (cycles / radian) at that
/// rate, so B_t = |omega| B_L (cycles / second). `omega` is the dome's
/// angular velocity vector (radians / second).
pub fn dome_rotation_bandwidth(omega: DVec3, b_l: f64) -> f64 {
    omega.length() * b_l
}

/// The final temporal bandwidth: the maximum of the occluder-motion and the
/// lighting-rotation bandwidths (section 5.2). NaN inputs are ignored
/// (f64::max semantics).
pub fn combined_temporal_bandwidth(b_occluders: f64, b_dome: f64) -> f64 {
    b_occluders.max(b_dome)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn angular_speed_of_simple_motions() {
        let o = DVec3::new(0.0, 0.0, 4.0);
        // Perpendicular motion at distance 4: v / d.
        assert!(
            (relative_angular_speed(o, DVec3::X * 2.0, DVec3::ZERO, DVec3::ZERO) - 0.5).abs()
                < 1e-15
        );
        // Radial motion does not change the direction.
        assert_eq!(
            relative_angular_speed(o, DVec3::Z * 3.0, DVec3::ZERO, DVec3::ZERO),
            0.0
        );
        // Moving together: nothing changes.
        let v = DVec3::new(1.0, -2.0, 0.5);
        assert_eq!(relative_angular_speed(o, v, DVec3::ZERO, v), 0.0);
        // Receiver moving instead of the occluder: same speed.
        assert!(
            (relative_angular_speed(o, DVec3::ZERO, DVec3::ZERO, -DVec3::X * 2.0) - 0.5).abs()
                < 1e-15
        );
        assert_eq!(relative_angular_speed(o, v, o, DVec3::ZERO), f64::INFINITY);
        assert_eq!(relative_angular_speed(o, v, o, v), 0.0);
    }

    #[test]
    fn bandwidths() {
        assert_eq!(occluder_temporal_bandwidth(0.5, 12.0), 6.0);
        assert_eq!(temporal_bandwidth(2.0, 1.0), 5.0);
        assert_eq!(temporal_bandwidth(0.0, 0.0), 0.0);
        assert_eq!(
            dome_rotation_bandwidth(DVec3::new(0.0, 0.3, 0.4), 10.0),
            5.0
        );
        assert_eq!(combined_temporal_bandwidth(3.0, 5.0), 5.0);
        assert_eq!(combined_temporal_bandwidth(f64::NAN, 5.0), 5.0);
    }

    proptest! {
        #[test]
        fn angular_speed_is_scale_invariant(
            p in [-10.0..10.0f64, -10.0..10.0f64, 0.5..10.0f64],
            v in [-5.0..5.0f64, -5.0..5.0f64, -5.0..5.0f64],
            s in 1e-3..1e3f64,
        ) {
            let (p, v) = (DVec3::from_array(p), DVec3::from_array(v));
            let a = relative_angular_speed(p, v, DVec3::ZERO, DVec3::ZERO);
            let b = relative_angular_speed(p * s, v * s, DVec3::ZERO, DVec3::ZERO);
            prop_assert!((a - b).abs() <= 1e-12 * (1.0 + a));
            // Never more than |v| / d, and finite.
            prop_assert!(a.is_finite() && a <= v.length() / p.length() * (1.0 + 1e-12));
        }
    }
}
