//! Image error metrics (docs/performance.md reports all three). Linear RMSE on these scenes is
//! dominated by a few lamp highlights on glossy metal, so three are reported:
//! linear RMSE, display-range RMSE (both images clipped to [0, 1]) and relative
//! MSE, mean of (x - r)^2 / (r^2 + 0.01). All are over the three channels of
//! every pixel where `mask` (if any) is true.

use serde::Serialize;

#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq)]
pub struct ImageError {
    pub rmse: f64,
    pub display_rmse: f64,
    pub rel_mse: f64,
    /// mean(test) - mean(reference)
    pub mean_difference: f64,
    /// (mean(test) - mean(reference)) / mean(reference)
    pub mean_relative_difference: f64,
    pub pixels: usize,
}

/// Errors of `test` against `reference` (same size), over masked-in pixels.
pub fn compare(test: &[[f32; 3]], reference: &[[f32; 3]], mask: Option<&[bool]>) -> ImageError {
    assert_eq!(test.len(), reference.len(), "images differ in size");
    let (mut se, mut dse, mut rel, mut sum_t, mut sum_r, mut n) = (0.0, 0.0, 0.0, 0.0, 0.0, 0usize);
    for i in 0..test.len() {
        if mask.is_some_and(|m| !m[i]) {
            continue;
        }
        n += 1;
        for c in 0..3 {
            let (x, r) = (test[i][c] as f64, reference[i][c] as f64);
            se += (x - r) * (x - r);
            let (xc, rc) = (x.clamp(0.0, 1.0), r.clamp(0.0, 1.0));
            dse += (xc - rc) * (xc - rc);
            rel += (x - r) * (x - r) / (r * r + 0.01);
            sum_t += x;
            sum_r += r;
        }
    }
    let count = (3 * n).max(1) as f64;
    ImageError {
        rmse: (se / count).sqrt(),
        display_rmse: (dse / count).sqrt(),
        rel_mse: rel / count,
        mean_difference: (sum_t - sum_r) / count,
        mean_relative_difference: if sum_r != 0.0 {
            (sum_t - sum_r) / sum_r
        } else {
            0.0
        },
        pixels: n,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_values() {
        let r = vec![[1.0, 1.0, 1.0], [0.0, 0.0, 0.0]];
        let t = vec![[1.0, 1.0, 1.0], [2.0, 2.0, 2.0]];
        let e = compare(&t, &r, None);
        assert!((e.rmse - (4.0f64 / 2.0).sqrt()).abs() < 1e-12);
        assert!((e.display_rmse - (1.0f64 / 2.0).sqrt()).abs() < 1e-12);
        assert!((e.rel_mse - (4.0 / 0.01) / 2.0).abs() < 1e-9);
        assert!((e.mean_difference - 1.0).abs() < 1e-12);
        let masked = compare(&t, &r, Some(&[true, false]));
        assert_eq!(masked.rmse, 0.0);
        assert_eq!(masked.pixels, 1);
    }
}
