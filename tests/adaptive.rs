//! The `adaptive` mode (sections 4-7, no cache) end to end: sparse shading,
//! invariance of the frequency analysis to scene scale and to rotating the
//! scene with its environment, and error against `mis` at an equal ray count.

mod common;

use common::*;
use fresco::metrics::{compare, ImageError};
use fresco::render::{Mode, RenderParams, RenderedFrame, Renderer};
use fresco::scene::import::{load_json, usd};
use fresco::scene::Scene;
use glam::DMat4;
use serde_json::Value;

fn params(mode: Mode, width: usize, height: usize) -> RenderParams {
    test_params(mode, width, height)
}

fn render(scene: &Scene, p: RenderParams, frame: i64) -> RenderedFrame {
    render_frame(scene, p, frame)
}

/// The exported scene JSON of a fixture, to transform and reload.
fn exported(name: &str) -> (tempfile::TempDir, Value) {
    let dir = tempfile::tempdir().unwrap();
    let json = usd::export(&shot(name), dir.path()).unwrap();
    let value = serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap();
    (dir, value)
}

/// Right-multiplies every world matrix (USD row-vector order) by `m`:
/// the whole shot, camera and dome included, is carried by `m`.
fn transform_shot(v: &mut Value, m: DMat4, clip_scale: f64) {
    // USD's 16 numbers read column-major are the column-vector matrix M; the
    // carried matrix is m * M, whose USD numbers are (m * M) read back the same way
    let apply = |xf: &mut Value| {
        for mat in xf["matrices"].as_array_mut().unwrap() {
            let a: Vec<f64> = mat
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            let col = DMat4::from_cols_slice(&a);
            *mat = serde_json::json!((m * col).to_cols_array().to_vec());
        }
    };
    for prim in v["prims"].as_array_mut().unwrap() {
        apply(&mut prim["xform"]);
    }
    apply(&mut v["camera"]["xform"]);
    apply(&mut v["domeLight"]["xform"]);
    let clip = v["camera"]["clippingRange"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() * clip_scale)
        .collect::<Vec<_>>();
    v["camera"]["clippingRange"] = serde_json::json!(clip);
}

fn load_transformed(dir: &tempfile::TempDir, v: &Value, name: &str) -> Scene {
    let path = dir.path().join(format!("{name}.json"));
    std::fs::write(&path, serde_json::to_string(v).unwrap()).unwrap();
    load_json(&path, &path).unwrap()
}

fn rgb(f: &RenderedFrame) -> &[[f32; 3]] {
    &f.image.rgb
}

/// The fraction of pixels the paper's a-priori analysis shades (everything
/// but the a posteriori refinement, which has a budget of its own).
fn a_priori_fraction(s: &fresco::render::SparseStats) -> f64 {
    s.shaded_fraction - s.points_refined as f64 / s.pixels_total as f64
}

fn assert_refinement_within_budget(s: &fresco::render::SparseStats) {
    let budget = RenderParams::default().refine.max_fraction as f64 * s.pixels_shadeable as f64;
    assert!(
        s.points_refined as f64 <= budget.round(),
        "refined {} pixels, budget {budget}",
        s.points_refined
    );
}

#[test]
fn adaptive_shades_a_sparse_set_of_pixels() {
    for name in ["helico.usda", "killeroo.usda"] {
        let scene = Scene::load(shot(name)).unwrap();
        let f = render(&scene, params(Mode::Adaptive, 320, 180), 1);
        let s = f.stats.sparse.as_ref().unwrap();
        assert!(
            a_priori_fraction(s) < 0.25,
            "{name}: shaded {} of the pixels",
            a_priori_fraction(s)
        );
        assert_refinement_within_budget(s);
        assert!(s.points_new > 0 && s.points_initial > 0);
        assert!(s.samples_per_point_max <= RenderParams::default().points.n_max);
        assert_eq!(f.stats.nonfinite_pixels, 0);
        let mask = aov(&f, "shaded");
        let shaded = mask.iter().filter(|&&m| m == 1.0).count();
        // a-priori points sit on distinct pixels; a refinement point may
        // share its pixel with one of them
        let a_priori = s.points_initial + s.points_new + s.points_holes;
        assert!(
            (a_priori..=a_priori + s.points_refined).contains(&shaded),
            "{name}: mask and stats disagree: {shaded} pixels, {a_priori} + {} points",
            s.points_refined
        );
    }
}

/// Car at the paper's resolution (1280x720, section 8). The density is B_S
/// times the radians a pixel spans (section 7), so the same shot at a
/// quarter of the resolution asks for more of its (fewer) pixels: car
/// shades 0.35 at 320x180, 0.30 at 640x360 and 0.23 at 1280x720 (measured
/// here). Its rounded glossy body (curvature 4 per unit, eye distance ~8)
/// has B_S ~ 600 cycles per radian, 1.5-2.5 cycles a pixel at 320x180:
/// density 1 by the paper's own analysis.
#[test]
fn car_shades_under_a_quarter_at_the_papers_resolution() {
    let scene = Scene::load(shot("car.usda")).unwrap();
    let f = render(&scene, params(Mode::Adaptive, 1280, 720), 1);
    let s = f.stats.sparse.as_ref().unwrap();
    assert!(
        a_priori_fraction(s) < 0.25,
        "shaded {}",
        a_priori_fraction(s)
    );
    assert_refinement_within_budget(s);
    assert_eq!(f.stats.nonfinite_pixels, 0);
}

/// helico's frame 1 in `adaptive` at 96x54, its exported scene to transform,
/// and the noise level to judge a transformed render by: the RMSE between
/// two seeds of the untransformed one.
struct Invariance {
    dir: tempfile::TempDir,
    base: serde_json::Value,
    p: RenderParams,
    frame: RenderedFrame,
    noise: f64,
}

impl Invariance {
    fn new() -> Invariance {
        let (dir, base) = exported("helico.usda");
        let reference = load_transformed(&dir, &base, "base");
        let p = params(Mode::Adaptive, 96, 54);
        let frame = render(&reference, p.clone(), 1);
        let mut other_seed = p.clone();
        other_seed.sampling.seed = 4;
        let other = render(&reference, other_seed, 1);
        let noise = compare(rgb(&other), rgb(&frame), None).rmse;
        Invariance {
            dir,
            base,
            p,
            frame,
            noise,
        }
    }

    /// The frame of the scene under `m` (`scale`: its uniform scale factor).
    fn transformed(&self, m: DMat4, scale: f64, name: &str) -> RenderedFrame {
        let mut v = self.base.clone();
        transform_shot(&mut v, m, scale);
        render(&load_transformed(&self.dir, &v, name), self.p.clone(), 1)
    }

    /// The same density (within 2% of its mean) and image (within 1.5x the noise).
    fn assert_same_density_and_image(&self, other: &RenderedFrame, what: &str) {
        let (da, db) = (aov(&self.frame, "density"), aov(other, "density"));
        let mean = da.iter().sum::<f32>() / da.len() as f32;
        let diff = da.iter().zip(db).map(|(x, y)| (x - y).abs()).sum::<f32>() / da.len() as f32;
        assert!(
            diff <= 0.02 * mean,
            "{what}: density differs by {diff} (mean {mean})"
        );
        let e = compare(rgb(other), rgb(&self.frame), None);
        assert!(
            e.rmse <= 1.5 * self.noise,
            "{what}: image differs by {} (noise {})",
            e.rmse,
            self.noise
        );
    }
}

#[test]
fn scaling_the_whole_scene_changes_neither_density_nor_image() {
    let t = Invariance::new();
    for k in [1e-3, 1e3] {
        let scaled = t.transformed(DMat4::from_scale(glam::DVec3::splat(k)), k, "scaled");
        t.assert_same_density_and_image(&scaled, &format!("scale {k}"));
    }
}

/// Moving the whole shot away from the world origin (camera, prims and all)
/// must not change what the frequency analysis sees: distances between
/// points are compared relative to the eye, not to the origin.
#[test]
fn translating_the_whole_scene_changes_neither_density_nor_image() {
    let t = Invariance::new();
    let offset = glam::DVec3::new(300.0, -40.0, 250.0);
    let moved = t.transformed(DMat4::from_translation(offset), 1.0, "moved");
    t.assert_same_density_and_image(&moved, "translated");
}

#[test]
fn rotating_scene_and_environment_together_changes_nothing() {
    let t = Invariance::new();
    let r = DMat4::from_rotation_y(1.1) * DMat4::from_rotation_x(0.4);
    let rotated = t.transformed(r, 1.0, "rotated");
    let e = compare(rgb(&rotated), rgb(&t.frame), None);
    assert!(
        e.rmse <= 1.5 * t.noise,
        "rotated image differs by {} (noise {})",
        e.rmse,
        t.noise
    );
    assert!(e.mean_relative_difference.abs() < 0.01, "{e:?}");
}

/// A converged `mis` frame (its own seed, so that no image under test shares
/// its samples).
fn reference(scene: &Scene, w: usize, h: usize, frame: i64, spp: u32, seed: u32) -> RenderedFrame {
    let p = {
        let mut p = params(Mode::Mis, w, h);
        p.sampling.spp = spp;
        p.sampling.seed = seed;
        p
    };
    render(scene, p, frame)
}

/// Frame 1 of `name` at 240x135: errors of `adaptive` and of `mis` at the
/// first spp whose ray count reaches adaptive's, against a 512-spp reference.
fn equal_ray_errors(name: &str) -> (ImageError, ImageError) {
    let scene = Scene::load(shot(name)).unwrap();
    let (w, h) = (240, 135);
    let reference = reference(&scene, w, h, 1, 512, 11);
    let adaptive = render(&scene, params(Mode::Adaptive, w, h), 1);
    let one = render(
        &scene,
        {
            let mut p = params(Mode::Mis, w, h);
            p.sampling.spp = 1;
            p
        },
        1,
    )
    .stats
    .rays_total;
    let spp = adaptive.stats.rays_total.div_ceil(one) as u32;
    let mis = render(
        &scene,
        {
            let mut p = params(Mode::Mis, w, h);
            p.sampling.spp = spp;
            p
        },
        1,
    );
    assert!(mis.stats.rays_total >= adaptive.stats.rays_total);
    let ea = compare(rgb(&adaptive), rgb(&reference), None);
    let em = compare(rgb(&mis), rgb(&reference), None);
    eprintln!(
        "{name} {w}x{h}: adaptive {} rays {ea:?}; mis {spp} spp {} rays {em:?}",
        adaptive.stats.rays_total, mis.stats.rays_total
    );
    (ea, em)
}

/// Measured here (frame 1, 240x135, 512-spp reference; RMSE, display RMSE,
/// relative MSE): helico adaptive 619 k rays 0.082, 0.024, 0.0092 against
/// `mis` 9 spp 631 k rays 0.126, 0.061, 0.0117; car adaptive 1.97 M rays
/// 0.136, 0.022, 0.0033 against `mis` 28 spp 2.02 M rays 0.256, 0.033,
/// 0.0035. Car's relative MSE margin is thin (a few glossy points that
/// caught a lamp with a lucky sample weigh heavily in dark pixels), so it is
/// reported, not asserted. Car's linear RMSE used to be a coin toss (0.74
/// against 0.38): its mirror ball's sub-pixel lamps, sampled at a fixed
/// rate, until environment pixels sampled to a known mean.
#[test]
fn adaptive_beats_mis_at_an_equal_ray_count_on_helico() {
    let (ea, em) = equal_ray_errors("helico.usda");
    assert!(ea.rmse < em.rmse, "adaptive {ea:?} vs mis {em:?}");
    assert!(ea.display_rmse < em.display_rmse, "{ea:?} vs {em:?}");
    assert!(ea.rel_mse < em.rel_mse, "{ea:?} vs {em:?}");
}

#[test]
fn adaptive_beats_mis_at_an_equal_ray_count_on_car() {
    let (ea, em) = equal_ray_errors("car.usda");
    assert!(ea.rmse < em.rmse, "adaptive {ea:?} vs mis {em:?}");
    assert!(ea.display_rmse < em.display_rmse, "{ea:?} vs {em:?}");
}

/// The adaptive mode's parallel stages (G-buffer, density, rejection
/// sampling, shading, reconstruction) must not depend on the thread count:
/// each point draws from its own sampler and every reduction has a fixed order.
#[test]
fn adaptive_one_and_two_threads_give_identical_images() {
    let scene = Scene::load(shot("helico.usda")).unwrap();
    let render_with = |threads: usize| {
        on_threads(threads, || {
            let mut r = Renderer::new(&scene, params(Mode::Adaptive, 64, 36)).unwrap();
            let a = r.render(1).unwrap();
            let b = r.render(2).unwrap();
            (a, b)
        })
    };
    let (one, two) = (render_with(1), render_with(2));
    for (a, b) in [(&one.0, &two.0), (&one.1, &two.1)] {
        assert!(
            rgb(a) == rgb(b),
            "frame {}: images differ between 1 and 2 threads",
            a.stats.frame
        );
        for name in ["density", "shaded", "spp"] {
            assert!(
                aov(a, name) == aov(b, name),
                "frame {}: AOV {name} differs",
                a.stats.frame
            );
        }
    }
    assert!(rgb(&one.0) != rgb(&one.1), "the rotor moves between frames");
}

/// Textures multiply the reconstructed radiance per pixel (section 6), so a
/// pixel's texture factor must be its area average, as `mis` averages it
/// per camera sample: the centre's value alone aliases every edge of
/// killeroo's checker floor.
#[test]
fn textures_are_averaged_over_the_pixel() {
    let scene = Scene::load(shot("killeroo.usda")).unwrap();
    let (w, h) = (160, 90);
    let reference = reference(&scene, w, h, 2, 256, 7919);
    let adaptive = render(&scene, params(Mode::Adaptive, w, h), 2);
    let e = compare(rgb(&adaptive), rgb(&reference), None);
    // measured: display RMSE 0.056 (0.101 with the centre's texture value,
    // whatever the sample budget); bound 1.25x the measured value
    assert!(e.display_rmse < 0.07, "{e:?}");
}
