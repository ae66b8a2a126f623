//! The 2x2 spectral covariance operators of Appendix A (eq. 22-32) as
//! explicit matrices, and the whole operator chain from emission to the eye.
//! This is the reference the closed forms of [`super::closed_forms`] are
//! derived from and tested against; the renderer uses the closed forms.
//!
//! Matrices are stored row by row, exactly as the paper prints them
//! (`Mat2::new([[m00, m01], [m10, m11]])`), index 0 is the spatial
//! frequency, index 1 the angular one. A covariance Sigma of the light
//! field's spectrum is transformed by an operator M as Sigma' = M^T Sigma M.

use super::params::ChainParams;
use std::fmt::Debug;
use std::ops::{Add, Div, Mul, Neg, Sub};

/// The number type of the operators: f64 for the renderer; the tests also
/// run the chain in double-double precision to take a -> inf further than
/// f64 allows.
pub trait Scalar:
    Copy
    + Debug
    + PartialEq
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// Conversion from f64 (exact for f64 and double-double).
    fn from_f64(x: f64) -> Self;
    /// Nearest f64.
    fn to_f64(self) -> f64;
}

impl Scalar for f64 {
    fn from_f64(x: f64) -> Self {
        x
    }
    fn to_f64(self) -> f64 {
        self
    }
}

/// A 2x2 matrix, row-major (`rows[r][c]`), as printed in the paper.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mat2<T = f64> {
    /// `rows[r][c]` is the entry in row r, column c.
    pub rows: [[T; 2]; 2],
}

impl Mat2<f64> {
    /// The zero matrix.
    pub const ZERO: Mat2 = Mat2::new([[0.0, 0.0], [0.0, 0.0]]);
    /// The identity matrix.
    pub const IDENTITY: Mat2 = Mat2::new([[1.0, 0.0], [0.0, 1.0]]);

    /// Inverse (None when singular or not finite).
    pub fn inverse(&self) -> Option<Mat2> {
        let det = self.det();
        if det == 0.0 || !det.is_finite() {
            return None;
        }
        let m = &self.rows;
        Some(Mat2::new([[m[1][1], -m[0][1]], [-m[1][0], m[0][0]]]) * (1.0 / det))
    }

    /// True when all four entries are finite.
    pub fn is_finite(&self) -> bool {
        self.rows.iter().flatten().all(|x| x.is_finite())
    }
}

impl<T: Scalar> Mat2<T> {
    /// Builds a matrix from its rows, as printed.
    pub const fn new(rows: [[T; 2]; 2]) -> Self {
        Self { rows }
    }

    /// Entry in row `r`, column `c` (0-based).
    pub fn at(&self, r: usize, c: usize) -> T {
        self.rows[r][c]
    }

    /// Transpose.
    pub fn transpose(&self) -> Self {
        let m = &self.rows;
        Self::new([[m[0][0], m[1][0]], [m[0][1], m[1][1]]])
    }

    /// Trace.
    pub fn trace(&self) -> T {
        self.rows[0][0] + self.rows[1][1]
    }

    /// Determinant.
    pub fn det(&self) -> T {
        let m = &self.rows;
        m[0][0] * m[1][1] - m[0][1] * m[1][0]
    }

    /// The congruence `op^T self op`: how a covariance transforms under `op`.
    pub fn congruence(&self, op: &Self) -> Self {
        op.transpose() * *self * *op
    }

    /// Every entry times `s`.
    pub fn scale(&self, s: T) -> Self {
        let m = &self.rows;
        Self::new([[m[0][0] * s, m[0][1] * s], [m[1][0] * s, m[1][1] * s]])
    }

    /// Entry-wise conversion to f64.
    pub fn to_f64(&self) -> Mat2 {
        let m = &self.rows;
        Mat2::new([
            [m[0][0].to_f64(), m[0][1].to_f64()],
            [m[1][0].to_f64(), m[1][1].to_f64()],
        ])
    }
}

impl<T: Scalar> Mul for Mat2<T> {
    type Output = Self;
    fn mul(self, o: Self) -> Self {
        let (a, b) = (&self.rows, &o.rows);
        let e = |r: usize, c: usize| a[r][0] * b[0][c] + a[r][1] * b[1][c];
        Self::new([[e(0, 0), e(0, 1)], [e(1, 0), e(1, 1)]])
    }
}

impl Mul<f64> for Mat2<f64> {
    type Output = Mat2;
    fn mul(self, s: f64) -> Mat2 {
        self.scale(s)
    }
}

impl<T: Scalar> Add for Mat2<T> {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        let (a, b) = (&self.rows, &o.rows);
        Self::new([
            [a[0][0] + b[0][0], a[0][1] + b[0][1]],
            [a[1][0] + b[1][0], a[1][1] + b[1][1]],
        ])
    }
}

impl<T: Scalar> Sub for Mat2<T> {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        let (a, b) = (&self.rows, &o.rows);
        Self::new([
            [a[0][0] - b[0][0], a[0][1] - b[0][1]],
            [a[1][0] - b[1][0], a[1][1] - b[1][1]],
        ])
    }
}

fn zero<T: Scalar>() -> T {
    T::from_f64(0.0)
}

fn one<T: Scalar>() -> T {
    T::from_f64(1.0)
}

/// Free-space travel over `distance` (world units): the angular shear
/// T(d) = [[1, -d], [0, 1]] (eq. 23; eq. 27 with d = eye distance; eq. 30
/// with d = t_min).
pub fn travel<T: Scalar>(distance: T) -> Mat2<T> {
    Mat2::new([[one(), -distance], [zero(), one()]])
}

/// Re-parametrisation of the incident light field in the surface frame:
/// foreshortening by c_i = cos(theta_i) and curvature shear by k,
/// C_L = [[c_i, 0], [k, 1]] (eq. 24). k > 0 is convex (see
/// [`super::closed_forms`]).
pub fn curvature_incident<T: Scalar>(cos_theta_i: T, curvature: T) -> Mat2<T> {
    Mat2::new([[cos_theta_i, zero()], [curvature, one()]])
}

/// The BRDF bandlimit operator B = [[0, 0], [0, b]] with b = 1 /
/// cov_theta_theta(rho) (eq. 25); b = 0 is a perfect mirror.
pub fn brdf_bandlimit_operator<T: Scalar>(b: T) -> Mat2<T> {
    Mat2::new([[zero(), zero()], [zero(), b]])
}

/// Re-parametrisation towards the eye: mirror, inverse curvature shear and
/// scale by c_v = 1 / cos(theta_v), C_v = [[c_v, 0], [c_v k, -1]] (eq. 26).
pub fn curvature_outgoing<T: Scalar>(c_v: T, curvature: T) -> Mat2<T> {
    Mat2::new([[c_v, zero()], [c_v * curvature, -one::<T>()]])
}

/// Emitted covariance of a distant environment, no spatial content:
/// Sigma = [[0, 0], [0, sigma_L^2]] (eq. 22).
pub fn emission_unoccluded<T: Scalar>(sigma_l2: T) -> Mat2<T> {
    Mat2::new([[zero(), zero()], [zero(), sigma_l2]])
}

/// Emitted covariance with an (undefined, large) spatial content `a` that
/// stands for the occluders: Sigma = [[a, 0], [0, sigma_L^2]] (eq. 31). The
/// closed forms take a -> infinity.
pub fn emission_occluded<T: Scalar>(a: T, sigma_l2: T) -> Mat2<T> {
    Mat2::new([[a, zero()], [zero(), sigma_l2]])
}

/// BRDF band-limiting of a covariance (eq. 28, middle):
/// Sigma_rho = Sigma_c - Sigma_c^T B Sigma_c / (1 + tr(Sigma_c^T B)).
/// For finite b; this is (Sigma_c^-1 + B)^-1 when Sigma_c is invertible.
pub fn bandlimit_covariance<T: Scalar>(sigma_c: &Mat2<T>, b_op: &Mat2<T>) -> Mat2<T> {
    let sct_b = sigma_c.transpose() * *b_op;
    let num = sct_b * *sigma_c;
    *sigma_c - num.scale(one::<T>() / (one::<T>() + sct_b.trace()))
}

/// The covariances produced by the operator chain.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChainCovariances<T = f64> {
    /// Object-space covariance Sigma^o_{S,theta} = C_v^T Sigma_rho C_v (eq. 28).
    pub object_space: Mat2<T>,
    /// Image-space covariance Sigma_{S,theta} = T^T Sigma^o T, T = T(d) (eq. 29).
    pub image_space: Mat2<T>,
}

fn chain_from_emission<T: Scalar>(sigma: Mat2<T>, p: &ChainParams) -> ChainCovariances<T> {
    let f = T::from_f64;
    let k = f(p.curvature());
    let sigma_c = sigma.congruence(&curvature_incident(f(p.cos_theta_i()), k));
    let sigma_rho = bandlimit_covariance(&sigma_c, &brdf_bandlimit_operator(f(p.bandlimit())));
    let object_space = sigma_rho.congruence(&curvature_outgoing(f(p.c_v()), k));
    let image_space = object_space.congruence(&travel(f(p.eye_distance())));
    ChainCovariances {
        object_space,
        image_space,
    }
}

/// The unoccluded chain, eq. 22-29: emission [[0,0],[0,sigma_L^2]], C_L,
/// BRDF bandlimit, C_v (object space), travel T(d) to the eye (image space).
/// Reference implementation for finite b.
pub fn chain_unoccluded(p: &ChainParams) -> ChainCovariances {
    chain_unoccluded_in::<f64>(p)
}

/// [`chain_unoccluded`] in any [`Scalar`] type.
pub fn chain_unoccluded_in<T: Scalar>(p: &ChainParams) -> ChainCovariances<T> {
    chain_from_emission(emission_unoccluded(T::from_f64(p.sigma_l2())), p)
}

/// The occluded chain, eq. 30-32 then 28-29: emission [[a,0],[0,sigma_L^2]],
/// travel T(t_min) from the occluders to the surface applied before C_L,
/// then as [`chain_unoccluded`]. The closed forms are its limit a -> inf
/// (the error falls like 1/a). In f64 the bandlimit subtracts two O(a)
/// terms and loses about eps * a relative precision, so a ~ 1e6..1e8 is as
/// far as f64 goes; [`chain_occluded_in`] with a wider type goes further.
/// Reference for finite b.
pub fn chain_occluded(p: &ChainParams, a: f64) -> ChainCovariances {
    chain_occluded_in::<f64>(p, a)
}

/// [`chain_occluded`] in any [`Scalar`] type.
pub fn chain_occluded_in<T: Scalar>(p: &ChainParams, a: f64) -> ChainCovariances<T> {
    let f = T::from_f64;
    let sigma_t = emission_occluded(f(a), f(p.sigma_l2())).congruence(&travel(f(p.t_min())));
    chain_from_emission(sigma_t, p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn operators_are_laid_out_as_printed() {
        assert_eq!(travel(2.0).rows, [[1.0, -2.0], [0.0, 1.0]]);
        assert_eq!(curvature_incident(0.5, 3.0).rows, [[0.5, 0.0], [3.0, 1.0]]);
        assert_eq!(brdf_bandlimit_operator(7.0).rows, [[0.0, 0.0], [0.0, 7.0]]);
        assert_eq!(curvature_outgoing(2.0, 3.0).rows, [[2.0, 0.0], [6.0, -1.0]]);
        assert_eq!(emission_occluded(5.0, 2.0).rows, [[5.0, 0.0], [0.0, 2.0]]);
        let a = Mat2::new([[1.0, 2.0], [3.0, 4.0]]);
        let b = Mat2::new([[5.0, 6.0], [7.0, 8.0]]);
        assert_eq!((a * b).rows, [[19.0, 22.0], [43.0, 50.0]]);
        assert_eq!(a.transpose().rows, [[1.0, 3.0], [2.0, 4.0]]);
        assert_eq!(a.det(), -2.0);
        assert_eq!((a * a.inverse().unwrap()).rows, Mat2::IDENTITY.rows);
    }

    #[test]
    fn travel_shears_angular_into_spatial_as_expected() {
        // A pure angular spectrum travelling d picks up spatial-angular
        // correlation -d sigma^2 and spatial variance d^2 sigma^2.
        let s = emission_unoccluded(4.0).congruence(&travel(3.0));
        assert_eq!(s.rows, [[0.0, 0.0], [0.0, 4.0]]);
        let s = emission_occluded(2.0, 0.0).congruence(&travel(3.0));
        assert_eq!(s.rows, [[2.0, -6.0], [-6.0, 18.0]]);
    }

    #[test]
    fn bandlimit_is_sherman_morrison_inverse() {
        // Independent check of eq. 28's middle term: (Sigma^-1 + B)^-1.
        for &(s00, s01, s11, b) in &[
            (2.0, 0.3, 1.5, 0.7),
            (10.0, -4.0, 3.0, 40.0),
            (1e-3, 0.0, 5.0, 1e-4),
        ] {
            let sigma = Mat2::new([[s00, s01], [s01, s11]]);
            let bop = brdf_bandlimit_operator(b);
            let got = bandlimit_covariance(&sigma, &bop);
            let want = (sigma.inverse().unwrap() + bop).inverse().unwrap();
            for r in 0..2 {
                for c in 0..2 {
                    let (g, w) = (got.at(r, c), want.at(r, c));
                    assert!((g - w).abs() <= 1e-12 * (1.0 + w.abs()), "{g} vs {w}");
                }
            }
        }
        // b = 0 (mirror) leaves the covariance unchanged.
        let sigma = Mat2::new([[2.0, 1.0], [1.0, 3.0]]);
        assert_eq!(
            bandlimit_covariance(&sigma, &brdf_bandlimit_operator(0.0)),
            sigma
        );
    }
}
