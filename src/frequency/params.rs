//! The inputs of the operator chain (Appendix A) and their guards: one place
//! that turns raw per-pixel renderer data into parameters every closed form
//! and chain can take without producing NaN, reporting whether a guard fired.

use super::{clamp_flag, Clamped, BANDWIDTH_SIGMAS};

/// Smallest cos(theta_v) used, so c_v = 1 / cos(theta_v) <= 1000: views
/// grazer than ~89.94 degrees are treated as that grazing.
pub const MIN_COS_VIEW: f64 = 1e-3;
/// Smallest t_min (world units). Occluders nearer than this are treated as
/// this near. The statistics already keep t_min >= 0.1 mu_t (see
/// [`super::visibility::min_occluder_distance`]), so this guard only fires
/// for hits at ray-epsilon distances; it is the one place the analysis is
/// not scale invariant.
pub const MIN_T_MIN: f64 = 1e-9;
/// Largest distance (eye distance, t_min) used, in world units.
pub const MAX_DISTANCE: f64 = 1e12;
/// Largest |curvature| used, in 1 / world unit.
pub const MAX_CURVATURE: f64 = 1e12;
/// Largest environment bandwidth B_L used, in cycles / radian.
pub const MAX_LIGHT_BANDWIDTH: f64 = 1e9;

/// Raw inputs of the chain, as the renderer has them for one radiance point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChainInputs {
    /// Environment bandwidth B_L within the BRDF cone (cycles / radian);
    /// sigma_L = B_L / 3.
    pub light_bandwidth: f64,
    /// c_i = cos of the angle between the normal and the BRDF mean direction
    /// mu_rho, in [0, 1].
    pub cos_theta_i: f64,
    /// cos of the angle between the normal and the view direction, in
    /// (0, 1]; clamped to >= [`MIN_COS_VIEW`].
    pub cos_theta_v: f64,
    /// Curvature k (1 / world unit), k > 0 convex, k < 0 concave.
    pub curvature: f64,
    /// Distance from the shading point to the eye d (world units).
    pub eye_distance: f64,
    /// Minimum occluder distance t_min (eq. 6), or
    /// [`super::t_min_unoccluded`] when nothing occludes (world units).
    pub t_min: f64,
    /// BRDF bandlimit b (eq. 25), >= 0; 0 is a perfect mirror, +inf a
    /// constant BRDF.
    pub bandlimit: f64,
}

/// Guarded chain parameters: every field is finite (except b, which may be
/// +inf) and in range. Build with [`ChainParams::new`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChainParams {
    sigma_l2: f64,
    cos_theta_i: f64,
    c_v: f64,
    curvature: f64,
    eye_distance: f64,
    t_min: f64,
    bandlimit: f64,
}

impl ChainParams {
    /// Applies the guards; `clamped` is set when any of them changed a value:
    /// B_L into [0, MAX_LIGHT_BANDWIDTH] (NaN -> max), c_i into [0, 1]
    /// (NaN -> 1), cos_theta_v into [MIN_COS_VIEW, 1] (NaN -> MIN_COS_VIEW),
    /// k into +-MAX_CURVATURE (NaN -> 0), d into [0, MAX_DISTANCE] (NaN -> 0),
    /// t_min into [MIN_T_MIN, MAX_DISTANCE] (NaN -> MIN_T_MIN), b >= 0
    /// (NaN or negative -> 0, the most conservative: a mirror).
    pub fn new(inputs: ChainInputs) -> Clamped<ChainParams> {
        let b_l = clamp_flag(
            inputs.light_bandwidth,
            0.0,
            MAX_LIGHT_BANDWIDTH,
            MAX_LIGHT_BANDWIDTH,
        );
        let c_i = clamp_flag(inputs.cos_theta_i, 0.0, 1.0, 1.0);
        let cos_v = clamp_flag(inputs.cos_theta_v, MIN_COS_VIEW, 1.0, MIN_COS_VIEW);
        let k = clamp_flag(inputs.curvature, -MAX_CURVATURE, MAX_CURVATURE, 0.0);
        let d = clamp_flag(inputs.eye_distance, 0.0, MAX_DISTANCE, 0.0);
        let t = clamp_flag(inputs.t_min, MIN_T_MIN, MAX_DISTANCE, MIN_T_MIN);
        let b = clamp_flag(inputs.bandlimit, 0.0, f64::INFINITY, 0.0);
        let sigma_l = b_l.value / BANDWIDTH_SIGMAS;
        let clamped = b_l.clamped
            || c_i.clamped
            || cos_v.clamped
            || k.clamped
            || d.clamped
            || t.clamped
            || b.clamped;
        Clamped::new(
            ChainParams {
                sigma_l2: sigma_l * sigma_l,
                cos_theta_i: c_i.value,
                c_v: 1.0 / cos_v.value,
                curvature: k.value,
                eye_distance: d.value,
                t_min: t.value,
                bandlimit: b.value,
            },
            clamped,
        )
    }

    /// The same parameters with another t_min (guarded likewise).
    pub fn with_t_min(&self, t_min: f64) -> Clamped<ChainParams> {
        let t = clamp_flag(t_min, MIN_T_MIN, MAX_DISTANCE, MIN_T_MIN);
        Clamped::new(
            ChainParams {
                t_min: t.value,
                ..*self
            },
            t.clamped,
        )
    }

    /// Environment variance sigma_L^2 = (B_L / 3)^2 ((cycles / radian)^2).
    pub fn sigma_l2(&self) -> f64 {
        self.sigma_l2
    }
    /// c_i = cos(theta_i).
    pub fn cos_theta_i(&self) -> f64 {
        self.cos_theta_i
    }
    /// c_v = 1 / cos(theta_v), in [1, 1 / MIN_COS_VIEW].
    pub fn c_v(&self) -> f64 {
        self.c_v
    }
    /// Curvature k (1 / world unit), k > 0 convex.
    pub fn curvature(&self) -> f64 {
        self.curvature
    }
    /// Eye distance d (world units).
    pub fn eye_distance(&self) -> f64 {
        self.eye_distance
    }
    /// Minimum occluder distance t_min (world units), >= MIN_T_MIN.
    pub fn t_min(&self) -> f64 {
        self.t_min
    }
    /// BRDF bandlimit b, in [0, +inf].
    pub fn bandlimit(&self) -> f64 {
        self.bandlimit
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inputs() -> ChainInputs {
        ChainInputs {
            light_bandwidth: 6.0,
            cos_theta_i: 0.8,
            cos_theta_v: 0.5,
            curvature: 0.25,
            eye_distance: 4.0,
            t_min: 2.0,
            bandlimit: 0.1,
        }
    }

    #[test]
    fn valid_inputs_pass_unchanged() {
        let p = ChainParams::new(inputs());
        assert!(!p.clamped);
        let p = p.value;
        assert_eq!(p.sigma_l2(), 4.0);
        assert_eq!(p.c_v(), 2.0);
        assert_eq!(p.cos_theta_i(), 0.8);
        assert_eq!(p.curvature(), 0.25);
        assert_eq!(p.eye_distance(), 4.0);
        assert_eq!(p.t_min(), 2.0);
        assert_eq!(p.bandlimit(), 0.1);
    }

    #[test]
    fn guards_fire_and_say_so() {
        let cases: [fn(&mut ChainInputs); 8] = [
            |i| i.cos_theta_v = 0.0,
            |i| i.cos_theta_v = 1e-7,
            |i| i.t_min = -1.0,
            |i| i.t_min = 0.0,
            |i| i.bandlimit = -1.0,
            |i| i.curvature = f64::NAN,
            |i| i.cos_theta_i = 1.5,
            |i| i.light_bandwidth = f64::INFINITY,
        ];
        for f in cases {
            let mut i = inputs();
            f(&mut i);
            let p = ChainParams::new(i);
            assert!(p.clamped, "{i:?}");
            let p = p.value;
            assert!(p.c_v() <= 1.0 / MIN_COS_VIEW && p.c_v() >= 1.0);
            assert!(p.t_min() >= MIN_T_MIN);
            assert!(p.bandlimit() >= 0.0 && p.curvature().is_finite());
            assert!(p.sigma_l2().is_finite());
        }
        let p = ChainParams::new(inputs()).value.with_t_min(-3.0);
        assert!(p.clamped);
        assert_eq!(p.value.t_min(), MIN_T_MIN);
        // b = +inf (constant BRDF) is legal and not a clamp.
        let mut i = inputs();
        i.bandlimit = f64::INFINITY;
        assert!(!ChainParams::new(i).clamped);
    }
}
