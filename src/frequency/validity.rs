//! Cache validity (section 5.2): the tolerance angle eps = acos(1 - q) of a
//! quality threshold q, and from a bandwidth B the spatial radius
//! r_x = 2 pi eps_x / B_x, the angular radius r_theta = 2 pi eps_theta /
//! B_theta and the lifespan dt = 2 pi eps_t / B_t, exactly as printed.
//! A zero bandwidth gives +inf (the value never changes: valid forever, on
//! purpose); an infinite bandwidth gives 0; NaN gives 0 (never valid: the
//! conservative answer).

use std::f64::consts::PI;

/// eps = acos(1 - q) (radians) for a quality threshold q; q is clamped
/// silently into [0, 2], the domain of acos (NaN gives 0).
pub fn epsilon(q: f64) -> f64 {
    let q = if q.is_nan() { 0.0 } else { q.clamp(0.0, 2.0) };
    (1.0 - q).acos()
}

/// 2 pi eps(q) / B, +inf for B = 0, 0 for B = +inf or NaN; |B| is used.
fn extent(bandwidth: f64, q: f64) -> f64 {
    let b = bandwidth.abs();
    if b.is_nan() {
        return 0.0;
    }
    if b == 0.0 {
        return f64::INFINITY;
    }
    2.0 * PI * epsilon(q) / b
}

/// Spatial validity radius r_x = 2 pi eps_x / B_x (world units), B_x in
/// cycles / world unit (section 5.2). +inf for B_x = 0.
pub fn spatial_radius(b_x: f64, q_x: f64) -> f64 {
    extent(b_x, q_x)
}

/// Angular validity radius r_theta = 2 pi eps_theta / B_theta (radians),
/// B_theta in cycles / radian, around the view direction at insertion
/// (section 5.2). +inf for B_theta = 0.
pub fn angular_radius(b_theta: f64, q_theta: f64) -> f64 {
    extent(b_theta, q_theta)
}

/// Lifespan dt = 2 pi eps_t / B_t (seconds), B_t in cycles / second
/// (section 5.2). +inf for B_t = 0 (nothing moves: valid forever).
pub fn lifespan(b_t: f64, q_t: f64) -> f64 {
    extent(b_t, q_t)
}

#[cfg(test)]
mod tests {
    use super::super::{Q_EPS_T, Q_EPS_THETA, Q_EPS_X};
    use super::*;

    #[test]
    fn epsilon_and_radii() {
        assert_eq!(epsilon(0.0), 0.0);
        assert!((epsilon(1.0) - 0.5 * PI).abs() < 1e-15);
        assert_eq!(epsilon(5.0), PI);
        assert_eq!(epsilon(f64::NAN), 0.0);
        // Small q: eps ~ sqrt(2 q).
        for q in [Q_EPS_X, Q_EPS_THETA, Q_EPS_T] {
            assert!((epsilon(q) - (2.0 * q).sqrt()).abs() < 1e-3 * (2.0 * q).sqrt());
        }
        let e = epsilon(Q_EPS_X);
        assert!((spatial_radius(4.0, Q_EPS_X) - 2.0 * PI * e / 4.0).abs() < 1e-18);
        assert!((angular_radius(0.5, Q_EPS_THETA) - 2.0 * PI * e / 0.5).abs() < 1e-16);
        let et = epsilon(Q_EPS_T);
        assert!((lifespan(10.0, Q_EPS_T) - 2.0 * PI * et / 10.0).abs() < 1e-18);
        assert_eq!(spatial_radius(0.0, Q_EPS_X), f64::INFINITY);
        assert_eq!(lifespan(0.0, Q_EPS_T), f64::INFINITY);
        assert_eq!(angular_radius(f64::INFINITY, Q_EPS_THETA), 0.0);
        assert_eq!(angular_radius(f64::NAN, Q_EPS_THETA), 0.0);
        assert!(spatial_radius(1e6, Q_EPS_X) > 0.0);
        // Scaling the scene: B_x / s gives r_x * s.
        let r = spatial_radius(3.0, Q_EPS_X);
        assert!((spatial_radius(3.0 / 7.0, Q_EPS_X) - 7.0 * r).abs() < 1e-15);
    }
}
