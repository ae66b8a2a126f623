//! The sparse modes converge: on the glossy fixture (two metal spheres
//! reflecting the sky's lamps, the highlights varying at pixel scale), each
//! 4x step of `--quality` lowers linear RMSE, display RMSE and relative MSE
//! against a converged `mis` render by at least 1.6x. Before the a
//! posteriori refinement the display error and the relative MSE stalled
//! (or rose) as the budget grew, whatever N_max.

mod common;

use common::*;
use fresco::metrics::{compare, ImageError};
use fresco::render::params::Quality;
use fresco::render::{Mode, RenderParams};
use fresco::scene::Scene;

const W: usize = 64;
const H: usize = 36;

fn rgb(scene: &Scene, p: RenderParams) -> Vec<[f32; 3]> {
    render_frame(scene, p, 1).image.rgb
}

fn at_quality(mode: Mode, q: f32) -> RenderParams {
    test_params(mode, W, H).at_quality(Quality::new(q).unwrap())
}

/// Errors of `mode` at quality 1/4, 1 and 4 against a 4096-spp `mis` frame.
fn errors(scene: &Scene, mode: Mode) -> Vec<ImageError> {
    let mut reference = test_params(Mode::Mis, W, H);
    reference.sampling.spp = 4096;
    reference.sampling.seed = 11;
    let reference = rgb(scene, reference);
    [0.25, 1.0, 4.0]
        .iter()
        .map(|&q| compare(&rgb(scene, at_quality(mode, q)), &reference, None))
        .collect()
}

fn assert_falls(label: &str, e: &[ImageError]) {
    for pair in e.windows(2) {
        let (a, b) = (&pair[0], &pair[1]);
        for (metric, before, after) in [
            ("linear RMSE", a.rmse, b.rmse),
            ("display RMSE", a.display_rmse, b.display_rmse),
            ("relative MSE", a.rel_mse, b.rel_mse),
        ] {
            assert!(
                before >= 1.6 * after,
                "{label}: {metric} fell only {before:.5} -> {after:.5} for 4x quality ({e:?})"
            );
        }
    }
}

#[test]
fn adaptive_error_falls_with_quality_on_glossy_highlights() {
    let scene = Scene::load(shot("glossy.usda")).unwrap();
    assert_falls("adaptive", &errors(&scene, Mode::Adaptive));
}
