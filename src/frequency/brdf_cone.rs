//! The BRDF footprint (section 4): the Phong lobe's second moment (eq. 2)
//! through a three-term Stirling series for ln Gamma, the cone's standard
//! deviation sigma_rho, the Beckmann -> Phong exponent mapping (Walter et al.
//! 2007) and the BRDF bandlimit b of eq. 25.
//!
//! The lobe of a Phong BRDF of exponent e around its mean direction, in the
//! tangent-plane coordinate t = tan(alpha), is cos^e(alpha) =
//! (1 + t^2)^(-e/2). Eq. 2 is its second moment along one axis; normalised
//! by the lobe's integral it is the variance of the lobe as a distribution,
//! exactly 1 / (e - 3), which we read as radians^2 (small-angle identification
//! of tan(alpha) with alpha). It diverges for e <= 3, where the cone is the
//! whole hemisphere.
//!
//! The paper evaluates the Gamma functions with "the convergent version of
//! Stirling's formula ... first three terms". The convergent (Binet,
//! rising-factorial) series with three terms still errs by ~2e-5 at x = 10
//! (its fourth term is 29 / (60 (x+1)(x+2)(x+3)(x+4))), so we use the
//! classical asymptotic series' three correction terms, 1/(12x) -
//! 1/(360x^3) + 1/(1260x^5), after shifting x up to >= 10 with the
//! recurrence: error below 1e-10 on the whole domain. Ratios of Gamma
//! functions are computed without subtracting two large ln Gamma, so eq. 2
//! stays accurate for any exponent up to f64::MAX.

use super::Clamped;
use std::f64::consts::PI;

/// Largest cone standard deviation: 3 sigma_rho = pi / 2, the hemisphere.
pub const MAX_CONE_SIGMA: f64 = PI / 6.0;
/// Phong exponent standing for a Lambertian BRDF in eq. 25 (the cosine lobe).
pub const LAMBERT_PHONG_EXPONENT: f64 = 1.0;
/// Bandlimit of a perfect mirror: b = 0, no band-limiting.
pub const MIRROR_BANDLIMIT: f64 = 0.0;
/// Arguments below this are shifted up by Gamma(x + 1) = x Gamma(x) before
/// the Stirling series; at x >= 10 its first omitted term, 1 / (1680 x^7),
/// is below 6e-11.
const STIRLING_MIN_X: f64 = 10.0;
const HALF_LN_2PI: f64 = 0.918_938_533_204_672_7;

/// The three-term Stirling correction 1/(12x) - 1/(360x^3) + 1/(1260x^5).
fn stirling_series(x: f64) -> f64 {
    let inv2 = 1.0 / (x * x);
    (1.0 / 12.0 - inv2 * (1.0 / 360.0 - inv2 / 1260.0)) / x
}

/// ln Gamma(x) for x > 0 from Stirling's series with three correction terms
/// (section 4: "the first three terms"), after shifting x up to >= 10 with
/// the recurrence; absolute error < 1e-10 everywhere on (0, inf). +inf at
/// x = 0 and x = +inf; NaN for x < 0 (outside the domain).
pub fn ln_gamma_stirling3(x: f64) -> f64 {
    if x.is_nan() || x < 0.0 {
        return f64::NAN;
    }
    if x == 0.0 || x == f64::INFINITY {
        return f64::INFINITY;
    }
    let (mut y, mut prod) = (x, 1.0);
    while y < STIRLING_MIN_X {
        prod *= y;
        y += 1.0;
    }
    (y - 0.5) * y.ln() - y + HALF_LN_2PI + stirling_series(y) - prod.ln()
}

/// ln Gamma(y + a) - ln Gamma(y) by the same three-term Stirling series,
/// without the cancellation of subtracting two large ln Gamma: accurate for
/// y up to f64::MAX (as needed for huge Phong exponents). Requires y > 0
/// and y + a > 0 (NaN otherwise; +inf when y + a == 0). y = +inf gives
/// +-inf with the sign of a (0 for a = 0).
pub fn ln_gamma_ratio_stirling3(y: f64, a: f64) -> f64 {
    let x = y + a;
    if y.is_nan() || a.is_nan() || y <= 0.0 || x < 0.0 {
        return f64::NAN;
    }
    if x == 0.0 {
        return f64::INFINITY;
    }
    if y == f64::INFINITY {
        return if a == 0.0 {
            0.0
        } else {
            a.signum() * f64::INFINITY
        };
    }
    // Shift both arguments by the same n so that min(x, y) + n >= 10.
    let mut corr = 0.0;
    let mut i = 0.0;
    while x.min(y) + i < STIRLING_MIN_X {
        let yi = y + i;
        let r = a / yi;
        corr += if r.abs() < 0.5 {
            r.ln_1p()
        } else {
            (x + i).ln() - yi.ln()
        };
        i += 1.0;
    }
    let (xs, ys) = (x + i, y + i);
    // (x-1/2) ln x - (y-1/2) ln y - (x-y) with x - y = a, rearranged.
    let main = a * xs.ln() + (ys - 0.5) * (a / ys).ln_1p() - a;
    main + stirling_series(xs) - stirling_series(ys) - corr
}

/// Eq. 2: the Phong lobe's second moment
/// Var[e] = int t^2 / (1 + t^2)^(e/2) dt = sqrt(pi) Gamma((e-3)/2) / (2 Gamma(e/2))
/// for e > 3, with the Gamma ratio from [`ln_gamma_ratio_stirling3`].
/// +inf for e <= 3 (the integral diverges; NaN is treated likewise), 0 for
/// e = +inf (a mirror).
pub fn phong_lobe_second_moment(e: f64) -> f64 {
    if e == f64::INFINITY {
        return 0.0;
    }
    if e.is_nan() || e <= 3.0 {
        return f64::INFINITY;
    }
    0.5 * PI.sqrt() * ln_gamma_ratio_stirling3(0.5 * e, -1.5).exp()
}

/// The lobe's integral int 1 / (1 + t^2)^(e/2) dt =
/// sqrt(pi) Gamma((e-1)/2) / Gamma(e/2) for e > 1 (the normalisation of
/// eq. 2). +inf for e <= 1 (or NaN), 0 for e = +inf.
pub fn phong_lobe_normalization(e: f64) -> f64 {
    if e == f64::INFINITY {
        return 0.0;
    }
    if e.is_nan() || e <= 1.0 {
        return f64::INFINITY;
    }
    PI.sqrt() * ln_gamma_ratio_stirling3(0.5 * e, -0.5).exp()
}

/// sigma_rho: the standard deviation (radians) of the Phong lobe of
/// exponent e as a distribution, sqrt(eq. 2 / normalisation) (= 1/sqrt(e-3)).
/// Clamped so the cone radius 3 sigma_rho is at most pi / 2 (the
/// hemisphere): for e <= 3 + 36 / pi^2 (~6.65, including every e <= 3 where
/// eq. 2 diverges, and Lambert) it returns [`MAX_CONE_SIGMA`] with
/// `clamped` set; the function is continuous. 0 for e = +inf (a mirror).
pub fn phong_cone_sigma(e: f64) -> Clamped<f64> {
    if e == f64::INFINITY {
        return Clamped::exact(0.0);
    }
    if e.is_nan() || e <= 3.0 {
        return Clamped::new(MAX_CONE_SIGMA, true);
    }
    let half = 0.5 * e;
    let ln_var =
        ln_gamma_ratio_stirling3(half, -1.5) - ln_gamma_ratio_stirling3(half, -0.5) - 2f64.ln();
    let sigma = (0.5 * ln_var).exp();
    if sigma > MAX_CONE_SIGMA {
        Clamped::new(MAX_CONE_SIGMA, true)
    } else {
        Clamped::exact(sigma)
    }
}

/// Phong exponent equivalent to a Beckmann roughness alpha (Walter et al.
/// 2007, alpha = sqrt(2 / (e + 2)) inverted): e = 2 / alpha^2 - 2, clamped
/// to >= 0 (alpha > 1, flagged). alpha <= 0 is a perfect mirror: +inf on
/// purpose. NaN gives 0, flagged.
pub fn beckmann_to_phong_exponent(alpha: f64) -> Clamped<f64> {
    if alpha.is_nan() {
        return Clamped::new(0.0, true);
    }
    if alpha <= 0.0 {
        return Clamped::exact(f64::INFINITY);
    }
    let e = 2.0 / (alpha * alpha) - 2.0;
    if e < 0.0 {
        Clamped::new(0.0, true)
    } else {
        Clamped::exact(e)
    }
}

/// Eq. 25: the BRDF bandlimit b = 1 / cov_theta_theta(rho_s) = 4 pi^2 / s
/// for a Phong exponent s. A Lambertian BRDF is s = 1 (b = 4 pi^2); lobes
/// broader than that (s < 1, or NaN) are band-limited like Lambert, flagged
/// (eq. 1's integrand carries the cosine, so its window is never broader
/// than Lambert's); s = +inf is a mirror, b = 0.
pub fn brdf_bandlimit(s: f64) -> Clamped<f64> {
    let lambert = 4.0 * PI * PI / LAMBERT_PHONG_EXPONENT;
    if s.is_nan() || s < LAMBERT_PHONG_EXPONENT {
        return Clamped::new(lambert, true);
    }
    Clamped::exact(4.0 * PI * PI / s)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Reference ln Gamma: Lanczos, g = 7, 9 coefficients (~15 digits).
    pub(crate) fn ln_gamma_lanczos(x: f64) -> f64 {
        const G: f64 = 7.0;
        const C: [f64; 9] = [
            0.999_999_999_999_809_9,
            676.520_368_121_885_1,
            -1_259.139_216_722_402_8,
            771.323_428_777_653_1,
            -176.615_029_162_140_6,
            12.507_343_278_686_905,
            -0.138_571_095_265_720_12,
            9.984_369_578_019_572e-6,
            1.505_632_735_149_311_6e-7,
        ];
        if x < 0.5 {
            return (PI / (PI * x).sin()).ln() - ln_gamma_lanczos(1.0 - x);
        }
        let x = x - 1.0;
        let t = x + G + 0.5;
        let mut a = C[0];
        for (i, c) in C.iter().enumerate().skip(1) {
            a += c / (x + i as f64);
        }
        HALF_LN_2PI + (x + 0.5) * t.ln() - t + a.ln()
    }

    fn simpson_rec(
        f: &dyn Fn(f64) -> f64,
        a: f64,
        b: f64,
        (fa, fm, fb): (f64, f64, f64),
        whole: f64,
        tol: f64,
        depth: u32,
    ) -> f64 {
        let m = 0.5 * (a + b);
        let (lm, rm) = (0.5 * (a + m), 0.5 * (m + b));
        let (flm, frm) = (f(lm), f(rm));
        let left = (m - a) / 6.0 * (fa + 4.0 * flm + fm);
        let right = (b - m) / 6.0 * (fm + 4.0 * frm + fb);
        let delta = left + right - whole;
        if depth == 0 || delta.abs() <= 15.0 * tol {
            left + right + delta / 15.0
        } else {
            simpson_rec(f, a, m, (fa, flm, fm), left, 0.5 * tol, depth - 1)
                + simpson_rec(f, m, b, (fm, frm, fb), right, 0.5 * tol, depth - 1)
        }
    }

    /// Adaptive Simpson over `panels` equal panels, absolute tolerance `tol`.
    fn integrate(f: &dyn Fn(f64) -> f64, a: f64, b: f64, panels: usize, tol: f64) -> f64 {
        let h = (b - a) / panels as f64;
        (0..panels)
            .map(|i| {
                let (x0, x1) = (a + i as f64 * h, a + (i + 1) as f64 * h);
                let (f0, fm, f1) = (f(x0), f(0.5 * (x0 + x1)), f(x1));
                let whole = (x1 - x0) / 6.0 * (f0 + 4.0 * fm + f1);
                simpson_rec(f, x0, x1, (f0, fm, f1), whole, tol / panels as f64, 40)
            })
            .sum()
    }

    /// Eq. 2's integral by quadrature with t = tan(alpha):
    /// 2 int_0^{pi/2} sin^2 cos^(e-4); for e < 4 the endpoint singularity is
    /// removed by beta = pi/2 - alpha = w^(1/(e-3)).
    fn second_moment_quadrature(e: f64, rel_tol: f64) -> f64 {
        let guess = 1.0 / (e - 3.0) * (PI / e).sqrt();
        if e >= 4.0 {
            let f = |a: f64| a.sin().powi(2) * a.cos().powf(e - 4.0);
            2.0 * integrate(&f, 0.0, 0.5 * PI, 64, rel_tol * guess)
        } else {
            let m = 1.0 / (e - 3.0);
            let f = |w: f64| {
                let beta = w.powf(m);
                let sinc = if beta == 0.0 { 1.0 } else { beta.sin() / beta };
                m * beta.cos().powi(2) * sinc.powf(e - 4.0)
            };
            2.0 * integrate(&f, 0.0, (0.5 * PI).powf(e - 3.0), 64, rel_tol * m)
        }
    }

    fn normalization_quadrature(e: f64, rel_tol: f64) -> f64 {
        let f = |a: f64| a.cos().powf(e - 2.0);
        2.0 * integrate(&f, 0.0, 0.5 * PI, 64, rel_tol * (2.0 * PI / e).sqrt())
    }

    #[test]
    fn stirling_matches_known_values() {
        assert!(ln_gamma_stirling3(1.0).abs() < 1e-10);
        assert!(ln_gamma_stirling3(2.0).abs() < 1e-10);
        assert!((ln_gamma_stirling3(0.5) - 0.5 * PI.ln()).abs() < 1e-10);
        assert!((ln_gamma_stirling3(10.0) - 362_880f64.ln()).abs() < 1e-10);
        assert!((ln_gamma_stirling3(171.0) - ln_gamma_lanczos(171.0)).abs() < 1e-10);
        assert_eq!(ln_gamma_stirling3(0.0), f64::INFINITY);
        assert!(ln_gamma_stirling3(-1.0).is_nan());
        // The Lanczos reference itself, on the same known values.
        assert!((ln_gamma_lanczos(0.5) - 0.5 * PI.ln()).abs() < 1e-13);
        assert!((ln_gamma_lanczos(10.0) - 362_880f64.ln()).abs() < 1e-12);
    }

    proptest! {
        #[test]
        fn stirling_matches_lanczos(lx in -6.0..6.0f64) {
            let x = 10f64.powf(lx);
            let (s, l) = (ln_gamma_stirling3(x), ln_gamma_lanczos(x));
            prop_assert!((s - l).abs() <= 1e-10 + 1e-14 * l.abs(), "x={x}: {s} vs {l}");
        }

        #[test]
        fn ratio_matches_lanczos_difference(ly in -2.0..5.0f64, a in -0.99..3.0f64) {
            let y = 10f64.powf(ly).max(1.0);
            let want = ln_gamma_lanczos(y + a) - ln_gamma_lanczos(y);
            let got = ln_gamma_ratio_stirling3(y, a);
            prop_assert!((got - want).abs() <= 1e-10 + 1e-13 * ln_gamma_lanczos(y).abs(),
                "y={y} a={a}: {got} vs {want}");
        }

        #[test]
        fn eq2_matches_quadrature_random(e in 3.01..1e4f64) {
            let q = second_moment_quadrature(e, 1e-11);
            let s = phong_lobe_second_moment(e);
            prop_assert!((s - q).abs() <= 1e-8 * q, "e={e}: {s} vs {q}");
        }
    }

    #[test]
    fn ratio_is_stable_for_huge_arguments() {
        for y in [1e10, 1e20, 1e30, 1e300] {
            let got = ln_gamma_ratio_stirling3(y, -1.5);
            let want = -1.5 * y.ln(); // + O(1/y)
            assert!((got - want).abs() < 1e-8 * want.abs(), "{y}: {got}");
        }
        assert_eq!(
            ln_gamma_ratio_stirling3(f64::INFINITY, -1.5),
            f64::NEG_INFINITY
        );
    }

    #[test]
    fn eq2_matches_quadrature_near_and_far_from_three() {
        for e in [
            3.001, 3.01, 3.1, 3.5, 3.99, 4.0, 5.0, 7.3, 10.0, 33.0, 100.0, 1e3, 1e4,
        ] {
            let q = second_moment_quadrature(e, 1e-11);
            let s = phong_lobe_second_moment(e);
            assert!((s - q).abs() <= 1e-8 * q, "e={e}: {s} vs {q}");
            let qn = normalization_quadrature(e, 1e-11);
            let n = phong_lobe_normalization(e);
            assert!((n - qn).abs() <= 1e-8 * qn, "e={e}: {n} vs {qn}");
        }
    }

    #[test]
    fn cone_sigma_is_inverse_sqrt_e_minus_3_and_clamped_to_hemisphere() {
        let e_star = 3.0 + 36.0 / (PI * PI);
        for e in [7.0, 10.0, 100.0, 1e4, 1e6, 1e12, 1e30, 1e300] {
            let s = phong_cone_sigma(e);
            assert!(!s.clamped);
            let want = 1.0 / (e - 3.0).sqrt();
            assert!(
                (s.value - want).abs() <= 1e-9 * want,
                "{e}: {} vs {want}",
                s.value
            );
        }
        for e in [0.0, 1.0, 2.9, 3.0, 3.0001, 5.0, e_star - 1e-6, f64::NAN] {
            assert_eq!(
                phong_cone_sigma(e),
                Clamped::new(MAX_CONE_SIGMA, true),
                "{e}"
            );
        }
        // Continuous at the hemisphere boundary.
        let above = phong_cone_sigma(e_star + 1e-6);
        assert!(!above.clamped && (above.value - MAX_CONE_SIGMA).abs() < 1e-6);
        assert_eq!(phong_cone_sigma(f64::INFINITY), Clamped::exact(0.0));
        // Monotone non-increasing over the whole range; always finite.
        let mut prev = f64::INFINITY;
        for i in 0..=600 {
            let e = 10f64.powf(i as f64 / 100.0) - 1.0; // 0 .. 1e6
            let s = phong_cone_sigma(e).value;
            assert!(s.is_finite() && s <= prev && 3.0 * s <= 0.5 * PI + 1e-15);
            prev = s;
            assert!(phong_lobe_second_moment(e) >= 0.0);
        }
    }

    #[test]
    fn beckmann_and_bandlimit() {
        for e in [0.0f64, 1.0, 10.0, 100.0, 1e4] {
            let alpha = (2.0 / (e + 2.0)).sqrt();
            let back = beckmann_to_phong_exponent(alpha);
            assert!(!back.clamped);
            assert!((back.value - e).abs() <= 1e-9 * (1.0 + e));
        }
        assert_eq!(beckmann_to_phong_exponent(1.5), Clamped::new(0.0, true));
        assert_eq!(beckmann_to_phong_exponent(0.0).value, f64::INFINITY);
        assert!(beckmann_to_phong_exponent(f64::NAN).clamped);
        let lambert = 4.0 * PI * PI;
        assert_eq!(brdf_bandlimit(1.0), Clamped::exact(lambert));
        assert_eq!(brdf_bandlimit(100.0), Clamped::exact(lambert / 100.0));
        assert_eq!(brdf_bandlimit(0.0), Clamped::new(lambert, true));
        assert_eq!(brdf_bandlimit(f64::NAN), Clamped::new(lambert, true));
        assert_eq!(
            brdf_bandlimit(f64::INFINITY),
            Clamped::exact(MIRROR_BANDLIMIT)
        );
        for s in [1.0, 10.0, 1e6] {
            let b = brdf_bandlimit(s).value;
            assert!(b.is_finite() && b > 0.0);
        }
    }
}
