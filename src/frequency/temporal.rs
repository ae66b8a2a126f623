//! Temporal bandwidth of a radiance point (section 5.2-5.3): the angular
//! speed of an occluder seen from the shading point, eq. 18's single-patch
//! bound |v_dot| B (B_L plus the lobe's own bandwidth, beyond the paper),
//! eq. 19's mean + 3 std over the occluded samples, the
//! lighting-rotation bandwidth of an animated dome (Egan et al. 2009) and
//! their maximum, the B_t that sets a cached point's lifespan; and the key
//! light, the direction an occluder that the point's samples never met can
//! still darken it from (beyond the paper).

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
/// B_t,single = |v_dot| B (radians / second x cycles / radian = cycles /
/// second), B the angular bandwidth of what the occluder slides across
/// ([`occluded_light_bandwidth`]; the paper's B_L).
pub fn occluder_temporal_bandwidth(angular_speed: f64, b: f64) -> f64 {
    angular_speed.abs() * b
}

/// The angular bandwidth an occluder's motion is read against in eq. 18,
/// beyond the paper's B_L alone. A point's radiance is the integral of the
/// BRDF-weighted light f L under the visibility V; as a sharp occluder
/// slides across the lobe, the radiance follows the correlation of V with
/// f L, whose spectrum reaches the light's bandwidth plus the lobe's own
/// (the spectrum of a product is the convolution of the two). With B_L
/// alone, a point under a smooth stretch of sky (B_L = 0) whose samples
/// meet a spinning blade gets B_t = 0 and lives on in a shadow that moves.
pub fn occluded_light_bandwidth(b_l: f64, lobe_sigma: f64) -> f64 {
    b_l + lobe_bandwidth(lobe_sigma)
}

/// Angular bandwidth of a lobe of standard deviation `sigma` radians:
/// eq. 8's three standard deviations of its spectrum, 3 / (2 pi sigma)
/// cycles / radian (0 for a lobe without width, which has no finite bound
/// here and is left to B_L).
pub fn lobe_bandwidth(sigma: f64) -> f64 {
    if sigma > 0.0 {
        super::BANDWIDTH_SIGMAS / (std::f64::consts::TAU * sigma)
    } else {
        0.0
    }
}

/// Eq. 19: B_t = mu[|v_dot| B] + 3 sigma[|v_dot| B] over the occluded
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

/// Smallest concentration |sum c_i w_i| / sum c_i of a point's unoccluded
/// light (c_i a shadow ray's contribution, w_i its direction) for it to
/// have a key light: light spread evenly over a cone of half angle a has
/// concentration (1 + cos a) / 2, so 0.8 is a cone of 53 degrees at most
/// (a lamp, or a glossy lobe's centre), and one ray towards it stands for
/// most of the point's radiance. A Lambert point under an even sky sits
/// near 2/3 (the cosine-weighted hemisphere) and has none.
pub const KEY_LIGHT_CONCENTRATION: f64 = 0.8;

/// The key light of a radiance point (unit, world space): where its
/// unoccluded light (`moment` = sum c_i w_i, `energy` = sum c_i over the
/// unoccluded shadow rays) is concentrated ([`KEY_LIGHT_CONCENTRATION`]),
/// the direction of the brightest of those rays (`brightest`): a lamp's
/// disc where there is one, which the mean direction misses by the pull of
/// the rest of the lobe (2.4 degrees on `arrival.usda`, more than a thin
/// occluder's width). None elsewhere.
///
/// Eq. 19's B_t only knows the occluders a point's samples met. An occluder
/// that is outside the cone at shading time, such as a rotor blade that
/// later crosses the lamp a glossy highlight reflects, leaves B_t at 0 and
/// the point valid for ever: a bright ghost where the reference is in
/// shadow. The cache traces one ray towards the key light of each reused
/// point and drops the points whose key light is now blocked.
pub fn key_light(moment: DVec3, energy: f64, brightest: DVec3) -> Option<DVec3> {
    let length = moment.length();
    let concentrated =
        energy > 0.0 && length.is_finite() && length >= KEY_LIGHT_CONCENTRATION * energy;
    (concentrated && brightest.is_finite() && brightest != DVec3::ZERO)
        .then(|| brightest.normalize())
}

/// What [`key_light`] reads, gathered over a point's unoccluded shadow rays.
#[derive(Clone, Copy, Debug, Default)]
pub struct LightMoments {
    /// sum c_i w_i.
    moment: DVec3,
    /// sum c_i.
    energy: f64,
    /// The brightest ray: (c, w).
    brightest: (f64, DVec3),
}

impl LightMoments {
    /// Adds an unoccluded shadow ray of direction `dir` (unit) and
    /// contribution `c`.
    pub fn add(&mut self, dir: DVec3, c: f64) {
        self.moment += dir * c;
        self.energy += c;
        if c > self.brightest.0 {
            self.brightest = (c, dir);
        }
    }

    /// The key light of the rays added so far.
    pub fn key_light(&self) -> Option<DVec3> {
        key_light(self.moment, self.energy, self.brightest.1)
    }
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
    fn a_moving_occluder_under_a_smooth_sky_still_has_a_bandwidth() {
        // a Lambert-wide lobe (sigma pi / 6) under constant light: the lobe's
        // own bandwidth, about 0.9 cycles / radian
        let b = occluded_light_bandwidth(0.0, std::f64::consts::FRAC_PI_6);
        assert!((b - 3.0 / (std::f64::consts::TAU * std::f64::consts::FRAC_PI_6)).abs() < 1e-12);
        assert!(b > 0.9 && b < 0.92, "{b}");
        // a blade at 10 radians / second ends the point's life within a frame
        // at 24 fps (eq. 19's lifespan 2 pi eps_t / B_t, eps_t 4.5e-4)
        let b_t = occluder_temporal_bandwidth(10.0, b);
        assert!(2.0 * std::f64::consts::PI * 4.5e-4 / b_t < 1.0 / 24.0);
        // a narrower lobe resolves the occluder's motion more finely
        assert!(occluded_light_bandwidth(0.0, 0.05) > b);
        // the light's bandwidth adds to the lobe's
        assert_eq!(
            occluded_light_bandwidth(2.0, 0.1),
            2.0 + lobe_bandwidth(0.1)
        );
        assert_eq!(lobe_bandwidth(0.0), 0.0);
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

    #[test]
    fn key_light_needs_concentrated_light() {
        // one lamp: its direction
        let lamp = DVec3::new(0.0, 0.6, 0.8);
        assert!((key_light(lamp * 3.0, 3.0, lamp).unwrap() - lamp).length() < 1e-15);
        // a lamp in a lobe of sky: the brightest ray, not the mean
        let sky = DVec3::new(0.0, 0.8, 0.6);
        let got = key_light(lamp * 3.0 + sky, 4.0, lamp * 2.0).unwrap();
        assert!((got - lamp).length() < 1e-15);
        // two equal lamps 90 degrees apart: |mean| = cos 45 < 0.8
        let (a, b) = (DVec3::X, DVec3::Y);
        assert_eq!(key_light(a + b, 2.0, a), None);
        // a cosine-weighted hemisphere of light: |mean| = 2/3
        assert_eq!(key_light(DVec3::Z * 2.0 / 3.0, 1.0, DVec3::Z), None);
        // no light, non-finite input
        assert_eq!(key_light(DVec3::ZERO, 0.0, DVec3::ZERO), None);
        assert_eq!(key_light(DVec3::splat(f64::NAN), 1.0, DVec3::Z), None);
        assert_eq!(key_light(lamp, 1.0, DVec3::ZERO), None);
        // the accumulator: a lamp's rays among the sky's
        let mut m = LightMoments::default();
        for (dir, c) in [(sky, 0.5), (lamp, 2.0), (lamp, 1.5), (sky, 0.2)] {
            m.add(dir, c);
        }
        assert!((m.key_light().unwrap() - lamp).length() < 1e-15);
        assert_eq!(LightMoments::default().key_light(), None);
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
