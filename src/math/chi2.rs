//! Test-only statistics: a chi-square goodness-of-fit harness for directional
//! samplers (pbrt/Mitsuba style) and numerical quadrature on the sphere.
//!
//! The harness draws independent samples, bins them in (theta, phi) cells
//! around a chosen axis, integrates the claimed pdf over each cell with
//! Gauss-Legendre quadrature, pools low-expectation cells and turns the
//! statistic into a p-value with a regularized incomplete gamma function
//! implemented here. Failed samples (`None`) are compared against the pdf's
//! missing mass in an extra cell. It does not know any sampler in particular.

use crate::math::frame::Frame;
use crate::math::sampler::Rng;
use glam::{Vec2, Vec3};
use std::f64::consts::{PI, TAU};

/// How the polar coordinate of the bins is spaced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ThetaSpacing {
    /// Uniform in cos(theta): equal solid angle cells.
    Cosine,
    /// theta = pi * s^gamma for uniform s (gamma >= 1): fine cells near the
    /// axis, for peaked lobes.
    Power(f64),
}

impl ThetaSpacing {
    /// Local direction and area element dω/(ds dφ) at grid coordinate `s`.
    fn direction(self, s: f64, phi: f64) -> (Vec3, f64) {
        let (cos_t, sin_t, jac) = match self {
            ThetaSpacing::Cosine => {
                let z = 1.0 - 2.0 * s;
                (z, (1.0 - z * z).max(0.0).sqrt(), 2.0)
            }
            ThetaSpacing::Power(g) => {
                let theta = PI * s.powf(g);
                let dtheta = PI * g * s.powf(g - 1.0);
                (theta.cos(), theta.sin(), theta.sin() * dtheta)
            }
        };
        let d = Vec3::new(
            (sin_t * phi.cos()) as f32,
            (sin_t * phi.sin()) as f32,
            cos_t as f32,
        );
        (d, jac)
    }

    /// Grid coordinate `s` in [0, 1] of a local unit direction.
    fn coordinate(self, w: Vec3) -> f64 {
        let z = (w.z as f64).clamp(-1.0, 1.0);
        match self {
            ThetaSpacing::Cosine => 0.5 * (1.0 - z),
            ThetaSpacing::Power(g) => (z.acos() / PI).powf(1.0 / g),
        }
    }
}

/// Result of a chi-square test.
#[derive(Clone, Debug)]
pub struct Chi2Outcome {
    /// Pearson's statistic after pooling.
    pub statistic: f64,
    /// Degrees of freedom (pooled cells minus one).
    pub dof: usize,
    /// Probability of a statistic at least this large under the null.
    pub p_value: f64,
    /// Threshold below which the test fails.
    pub significance: f64,
    /// Samples that returned `None` (directional runs only).
    pub failures: usize,
    /// Integral of the pdf over the sphere (directional runs only).
    pub pdf_integral: f64,
    /// Hard failure independent of the p-value (NaN, mass in zero cells...).
    pub error: Option<String>,
    /// The largest contributions to the statistic: (cell, observed,
    /// expected), for diagnosing a failure.
    pub worst: Vec<(usize, f64, f64)>,
}

impl Chi2Outcome {
    /// True when there was no hard error and the p-value is significant.
    pub fn passed(&self) -> bool {
        self.error.is_none() && self.p_value >= self.significance
    }
}

/// Configuration of a directional chi-square test.
#[derive(Clone, Debug)]
pub struct DirectionalChi2 {
    /// Pole of the binning (world space).
    pub axis: Vec3,
    /// Polar bins.
    pub theta_bins: usize,
    /// Azimuthal bins.
    pub phi_bins: usize,
    /// Polar spacing of the bins.
    pub spacing: ThetaSpacing,
    /// Number of samples drawn.
    pub samples: usize,
    /// Gauss-Legendre nodes per cell and axis.
    pub integration_res: usize,
    /// p-value threshold.
    pub significance: f64,
    /// Cells expecting fewer samples than this are pooled.
    pub min_expected: f64,
    /// Seed of the independent random numbers fed to the sampler.
    pub seed: u64,
}

impl Default for DirectionalChi2 {
    fn default() -> Self {
        Self {
            axis: Vec3::Z,
            theta_bins: 40,
            phi_bins: 80,
            spacing: ThetaSpacing::Cosine,
            samples: 1_000_000,
            integration_res: 4,
            significance: 0.01,
            min_expected: 5.0,
            seed: 0x5eed,
        }
    }
}

impl DirectionalChi2 {
    /// Bins around `axis` instead of +z.
    pub fn with_axis(mut self, axis: Vec3) -> Self {
        self.axis = axis.normalize();
        self
    }

    /// Uses the given polar spacing.
    pub fn with_spacing(mut self, spacing: ThetaSpacing) -> Self {
        self.spacing = spacing;
        self
    }

    /// Uses the given significance threshold.
    pub fn with_significance(mut self, significance: f64) -> Self {
        self.significance = significance;
        self
    }

    /// Uses `seed` for the random numbers.
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    /// Runs the test of `sample` (unit square to world direction) against
    /// `pdf` (solid-angle density of world directions).
    pub fn run(
        &self,
        mut sample: impl FnMut(Vec2) -> Option<Vec3>,
        pdf: impl Fn(Vec3) -> f32,
    ) -> Chi2Outcome {
        let frame = Frame::from_normal(self.axis.normalize());
        let ncells = self.theta_bins * self.phi_bins;
        let mut obs = vec![0.0f64; ncells + 1];
        let mut rng = Rng::new(self.seed, 0xc41);
        let mut error = None;
        let mut failures = 0;
        for _ in 0..self.samples {
            match sample(rng.next_vec2()) {
                None => failures += 1,
                Some(w) if !w.is_finite() || (w.length() - 1.0).abs() > 1e-3 => {
                    error.get_or_insert(format!("non-unit sample {w}"));
                }
                Some(w) => obs[self.cell(frame.to_local(w))] += 1.0,
            }
        }
        obs[ncells] = failures as f64;
        let (mut cells, mut pdf_error) = integrate_cells(
            &frame,
            self.spacing,
            self.theta_bins,
            self.phi_bins,
            self.integration_res,
            // A hundredth of a sample is far below the statistical noise.
            0.01 / self.samples as f64,
            |w| pdf(w) as f64,
        );
        self.recheck_empty_cells(&frame, &obs, &mut cells, &mut pdf_error, &pdf);
        let pdf_integral: f64 = cells.iter().sum();
        let n = self.samples as f64;
        let mut exp: Vec<f64> = cells.iter().map(|c| c * n).collect();
        exp.push(n * (1.0 - pdf_integral).max(0.0));
        let mut out = chi2_test(&obs, &exp, self.min_expected);
        out.significance = self.significance;
        out.failures = failures;
        out.pdf_integral = pdf_integral;
        out.error = error.or(pdf_error).or(out.error);
        out
    }

    /// Cells that received samples but integrate to 0 may hold a sliver of
    /// support (e.g. above a tilted horizon) that missed every node:
    /// integrate them again on a forced fine subdivision.
    fn recheck_empty_cells(
        &self,
        frame: &Frame,
        obs: &[f64],
        cells: &mut [f64],
        error: &mut Option<String>,
        pdf: &impl Fn(Vec3) -> f32,
    ) {
        let quad = Quadrature::new(frame, self.spacing, self.integration_res, 0.0, |w| {
            pdf(w) as f64
        });
        for (k, cell) in cells.iter_mut().enumerate() {
            if *cell == 0.0 && obs[k] > 0.0 {
                let (i, j) = (k / self.phi_bins, k % self.phi_bins);
                *cell = quad.cell(i, j, self.theta_bins, self.phi_bins, 5);
            }
        }
        if let Some(e) = quad.error.into_inner() {
            error.get_or_insert(e);
        }
    }

    fn cell(&self, local: Vec3) -> usize {
        let s = self.spacing.coordinate(local);
        let i = ((s * self.theta_bins as f64) as usize).min(self.theta_bins - 1);
        let phi = crate::math::warp::spherical_phi(local) as f64 / TAU;
        let j = ((phi * self.phi_bins as f64) as usize).min(self.phi_bins - 1);
        i * self.phi_bins + j
    }
}

/// Integrates `f` over each of `nt x np` cells of the sphere around
/// `frame.n`. Each cell gets `res x res` Gauss-Legendre nodes and is split
/// in four, recursively (at most [`MAX_DEPTH`] times), while the split
/// changes the estimate by more than `tol`: the nodes are interior, so a jump
/// on a cell boundary is exact, and a jump across a cell (the horizon seen
/// from a tilted axis) is resolved by refinement. Also reports the first
/// negative or non-finite value met.
pub fn integrate_cells(
    frame: &Frame,
    spacing: ThetaSpacing,
    nt: usize,
    np: usize,
    res: usize,
    tol: f64,
    f: impl Fn(Vec3) -> f64,
) -> (Vec<f64>, Option<String>) {
    let quad = Quadrature::new(frame, spacing, res, tol, f);
    let mut cells = vec![0.0f64; nt * np];
    for i in 0..nt {
        for j in 0..np {
            cells[i * np + j] = quad.cell(i, j, nt, np, 0);
        }
    }
    (cells, quad.error.into_inner())
}

/// Deepest refinement of [`integrate_cells`].
pub const MAX_DEPTH: u32 = 7;

struct Quadrature<'a, F> {
    frame: &'a Frame,
    spacing: ThetaSpacing,
    nodes: Vec<(f64, f64)>,
    tol: f64,
    f: F,
    error: std::cell::RefCell<Option<String>>,
}

impl<'a, F: Fn(Vec3) -> f64> Quadrature<'a, F> {
    fn new(frame: &'a Frame, spacing: ThetaSpacing, res: usize, tol: f64, f: F) -> Self {
        Self {
            frame,
            spacing,
            nodes: gauss_legendre(res),
            tol,
            f,
            error: std::cell::RefCell::new(None),
        }
    }

    /// Integral over cell (i, j) of an `nt x np` grid, split unconditionally
    /// `force` times before adaptive refinement takes over.
    fn cell(&self, i: usize, j: usize, nt: usize, np: usize, force: u32) -> f64 {
        let (hs, hp) = (1.0 / nt as f64, TAU / np as f64);
        let rect = [
            i as f64 * hs,
            (i + 1) as f64 * hs,
            j as f64 * hp,
            (j + 1) as f64 * hp,
        ];
        self.adaptive(rect, self.rect(rect), MAX_DEPTH + force, force)
    }

    /// Gauss-Legendre estimate over [s0, s1] x [p0, p1].
    fn rect(&self, [s0, s1, p0, p1]: [f64; 4]) -> f64 {
        let mut sum = 0.0;
        for &(xa, wa) in &self.nodes {
            for &(xb, wb) in &self.nodes {
                let s = s0 + 0.5 * (xa + 1.0) * (s1 - s0);
                let phi = p0 + 0.5 * (xb + 1.0) * (p1 - p0);
                let (local, jac) = self.spacing.direction(s, phi);
                let v = (self.f)(self.frame.to_world(local));
                if !v.is_finite() || v < 0.0 {
                    self.error
                        .borrow_mut()
                        .get_or_insert(format!("integrand {v} at {local} (local)"));
                    continue;
                }
                sum += wa * wb * v * jac;
            }
        }
        0.25 * sum * (s1 - s0) * (p1 - p0)
    }

    fn adaptive(&self, rect: [f64; 4], whole: f64, depth: u32, force: u32) -> f64 {
        let [s0, s1, p0, p1] = rect;
        let (sm, pm) = (0.5 * (s0 + s1), 0.5 * (p0 + p1));
        let kids = [
            [s0, sm, p0, pm],
            [sm, s1, p0, pm],
            [s0, sm, pm, p1],
            [sm, s1, pm, p1],
        ];
        let parts = kids.map(|k| self.rect(k));
        let split: f64 = parts.iter().sum();
        if depth == 0 || (force == 0 && (split - whole).abs() <= self.tol) {
            return split;
        }
        kids.iter()
            .zip(parts)
            .map(|(&k, w)| self.adaptive(k, w, depth - 1, force.saturating_sub(1)))
            .sum()
    }
}

/// Gauss-Legendre nodes and weights on [-1, 1] (Newton on P_n).
pub fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    (0..n)
        .map(|i| {
            let mut x = (PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
            let mut dp = 1.0;
            for _ in 0..100 {
                let (mut p0, mut p1) = (1.0, x);
                for k in 2..=n {
                    let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                    p0 = p1;
                    p1 = p2;
                }
                let pn = if n == 0 { 1.0 } else { p1 };
                let pn1 = if n == 1 { 1.0 } else { p0 };
                dp = n as f64 * (x * pn - pn1) / (x * x - 1.0);
                let dx = pn / dp;
                x -= dx;
                if dx.abs() < 1e-15 {
                    break;
                }
            }
            (x, 2.0 / ((1.0 - x * x) * dp * dp))
        })
        .collect()
}

/// Integral of `f` over the whole sphere (see [`integrate_cells`]), with
/// cells refined until a split changes them by at most `tol`.
pub fn integrate_sphere(
    axis: Vec3,
    spacing: ThetaSpacing,
    (nt, np): (usize, usize),
    tol: f64,
    f: impl Fn(Vec3) -> f64,
) -> f64 {
    let frame = Frame::from_normal(axis.normalize());
    integrate_cells(&frame, spacing, nt, np, 4, tol, f)
        .0
        .iter()
        .sum()
}

/// Pearson chi-square test of observed counts against expected counts,
/// pooling cells expecting fewer than `min_expected` (pbrt-v3's procedure).
/// Significance defaults to 0.01.
pub fn chi2_test(obs: &[f64], exp: &[f64], min_expected: f64) -> Chi2Outcome {
    let total: f64 = obs.iter().sum();
    let mut order: Vec<usize> = (0..exp.len()).collect();
    order.sort_by(|&a, &b| exp[a].total_cmp(&exp[b]));
    let (mut pooled_obs, mut pooled_exp, mut pooled) = (0.0, 0.0, 0usize);
    let (mut stat, mut dof) = (0.0, 0usize);
    let mut error = None;
    let mut worst = Vec::new();
    for &k in &order {
        let (o, e) = (obs[k], exp[k]);
        if e <= 0.0 {
            if o > total * 1e-5 {
                error.get_or_insert(format!("{o} samples in cell {k} expecting none"));
            }
        } else if e < min_expected || (pooled_exp > 0.0 && pooled_exp < min_expected) {
            pooled_obs += o;
            pooled_exp += e;
            pooled += 1;
        } else {
            stat += (o - e) * (o - e) / e;
            dof += 1;
            worst.push((k, o, e));
        }
    }
    let contribution = |&(_, o, e): &(usize, f64, f64)| (o - e) * (o - e) / e;
    worst.sort_by(|a, b| contribution(b).total_cmp(&contribution(a)));
    worst.truncate(4);
    if pooled > 0 {
        stat += (pooled_obs - pooled_exp) * (pooled_obs - pooled_exp) / pooled_exp;
        dof += 1;
    }
    let dof = dof.saturating_sub(1);
    if dof == 0 {
        error.get_or_insert("no degrees of freedom".to_string());
    }
    Chi2Outcome {
        statistic: stat,
        dof,
        p_value: chi2_p_value(stat, dof),
        significance: 0.01,
        failures: 0,
        pdf_integral: f64::NAN,
        error,
        worst,
    }
}

/// Upper tail probability of the chi-square distribution.
pub fn chi2_p_value(stat: f64, dof: usize) -> f64 {
    if dof == 0 {
        return 0.0;
    }
    regularized_gamma_q(0.5 * dof as f64, 0.5 * stat)
}

/// ln Γ(x) for x > 0 (Lanczos, g = 7, n = 9; ~1e-15 relative).
pub fn ln_gamma(x: f64) -> f64 {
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
        return (PI / (PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let t = x + 7.5;
    let a = C[1..]
        .iter()
        .enumerate()
        .fold(C[0], |acc, (i, c)| acc + c / (x + i as f64 + 1.0));
    0.5 * TAU.ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Regularized upper incomplete gamma Q(a, x) = Γ(a, x) / Γ(a): series
/// below x = a + 1, Lentz continued fraction above (Numerical Recipes).
pub fn regularized_gamma_q(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    let prefactor = (-x + a * x.ln() - ln_gamma(a)).exp();
    if x < a + 1.0 {
        1.0 - prefactor * gamma_series(a, x)
    } else {
        prefactor * gamma_continued_fraction(a, x)
    }
}

fn gamma_series(a: f64, x: f64) -> f64 {
    let (mut ap, mut del) = (a, 1.0 / a);
    let mut sum = del;
    for _ in 0..100_000 {
        ap += 1.0;
        del *= x / ap;
        sum += del;
        if del.abs() < sum.abs() * 1e-15 {
            break;
        }
    }
    sum
}

fn gamma_continued_fraction(a: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let mut b = x + 1.0 - a;
    let mut c = 1.0 / TINY;
    let mut d = 1.0 / b;
    let mut h = d;
    for i in 1..100_000 {
        let an = -(i as f64) * (i as f64 - a);
        b += 2.0;
        d = an * d + b;
        d = if d.abs() < TINY { TINY } else { d };
        c = b + an / c;
        c = if c.abs() < TINY { TINY } else { c };
        d = 1.0 / d;
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() < 1e-15 {
            break;
        }
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ln_gamma_matches_factorials() {
        for (n, fact) in [(1.0, 1.0), (2.0, 1.0), (5.0, 24.0), (11.0, 3_628_800.0f64)] {
            assert!((ln_gamma(n) - fact.ln()).abs() < 1e-10, "n={n}");
        }
        assert!((ln_gamma(0.5) - PI.sqrt().ln()).abs() < 1e-10);
    }

    #[test]
    fn gauss_legendre_is_exact_for_polynomials() {
        for n in [1, 2, 5, 8] {
            let nodes = gauss_legendre(n);
            for deg in 0..(2 * n) {
                let q: f64 = nodes.iter().map(|(x, w)| w * x.powi(deg as i32)).sum();
                let exact = if deg % 2 == 1 {
                    0.0
                } else {
                    2.0 / (deg + 1) as f64
                };
                assert!((q - exact).abs() < 1e-12, "n={n} deg={deg} q={q}");
            }
        }
    }

    #[test]
    fn p_values_match_tables() {
        // 95th percentiles of the chi-square distribution.
        for (dof, q95) in [
            (1, 3.841_459),
            (10, 18.307_038),
            (100, 124.342_113),
            (1000, 1_074.679_449),
        ] {
            let p = chi2_p_value(q95, dof);
            assert!((p - 0.05).abs() < 1e-5, "dof={dof} p={p}");
        }
        for x in [0.1, 1.0, 7.0, 30.0] {
            assert!((regularized_gamma_q(1.0, x) - (-x).exp()).abs() < 1e-12);
        }
    }

    #[test]
    fn sphere_quadrature_is_exact_for_constants_and_polynomials() {
        for spacing in [ThetaSpacing::Cosine, ThetaSpacing::Power(2.0)] {
            let area = integrate_sphere(Vec3::Y, spacing, (64, 32), 1e-9, |_| 1.0);
            assert!((area - 4.0 * PI).abs() < 1e-4, "{spacing:?} {area}");
            // ∫ max(0, z) dω = pi, with a kink on the horizon.
            let proj =
                integrate_sphere(Vec3::Z, spacing, (64, 32), 1e-9, |w| (w.z as f64).max(0.0));
            assert!((proj - PI).abs() < 1e-3, "{spacing:?} {proj}");
        }
    }

    #[test]
    fn pooled_test_flags_mass_in_empty_cells() {
        let out = chi2_test(&[100.0, 100.0, 5.0], &[100.0, 105.0, 0.0], 5.0);
        assert!(out.error.is_some() && !out.passed());
        let ok = chi2_test(&[98.0, 102.0, 101.0], &[100.0, 100.0, 101.0], 5.0);
        assert!(ok.passed(), "{ok:?}");
    }
}
