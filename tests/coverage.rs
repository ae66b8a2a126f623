//! Pixels that straddle several surfaces (`render::coverage`) and pixels
//! that see the environment (`gbuffer::environment_pixel`) in the sparse
//! modes: both must average what the pixel covers, as `mis` does; and the
//! sub-pixel rays a radiance point averages over (`gbuffer::shading_points`).

mod common;

use common::*;
use fresco::camera::Camera;
use fresco::metrics::{compare, ImageError};
use fresco::render::{Mode, RenderParams, RenderedFrame};
use fresco::scene::{ChangeTracker, Scene};
use fresco::shading::{gbuffer, RayCounts, World};

fn params(mode: Mode, width: usize, height: usize) -> RenderParams {
    test_params(mode, width, height)
}

fn render(scene: &Scene, p: RenderParams, frame: i64) -> RenderedFrame {
    render_frame(scene, p, frame)
}

fn reference(scene: &Scene, w: usize, h: usize, spp: u32) -> RenderedFrame {
    let p = {
        let mut p = params(Mode::Mis, w, h);
        p.sampling.spp = spp;
        p.sampling.seed = 11;
        p
    };
    render(scene, p, 1)
}

/// The pixels whose primary hit is prim `id` (the `objectId` AOV).
fn object_pixels(f: &RenderedFrame, id: u32) -> Vec<bool> {
    aov(f, "objectId").iter().map(|&o| o == id as f32).collect()
}

/// Errors on the silhouette pixels and on the whole image of `adaptive`
/// frame 1, with and without the boundary resolve.
fn silhouette_errors(name: &str) -> [(ImageError, ImageError); 2] {
    let scene = Scene::load(shot(name)).unwrap();
    let (w, h) = (240, 135);
    let reference = reference(&scene, w, h, 256);
    let mask = object_boundaries(&reference);
    [true, false].map(|coverage| {
        let f = render(
            &scene,
            {
                let mut p = params(Mode::Adaptive, w, h);
                p.sampling.coverage = coverage;
                p
            },
            1,
        );
        if coverage {
            let s = f.stats.sparse.as_ref().unwrap();
            assert!(s.edge_pixels > 0 && s.points_edge > 0, "{s:?}");
        }
        let edges = compare(&f.image.rgb, &reference.image.rgb, Some(&mask));
        let all = compare(&f.image.rgb, &reference.image.rgb, None);
        eprintln!("{name} coverage {coverage}: silhouettes {edges:?}\n  whole {all:?}");
        (edges, all)
    })
}

/// Measured here (`--nocapture`; silhouette display RMSE, on vs off): car
/// 0.035 vs 0.097, helico 0.031 vs 0.096, killeroo 0.054 vs 0.096; whole
/// image relative MSE 0.0042 vs 0.0081, 0.0121 vs 0.0162, 0.0108 vs 0.0153
/// (a first version that read a glossy neighbour's radiance for the rays
/// beside it doubled killeroo's: highlights leaked into the sky around the
/// knot).
#[test]
fn boundary_pixels_average_the_surfaces_they_cover() {
    for name in ["car.usda", "helico.usda", "killeroo.usda"] {
        let [(edges_on, all_on), (edges_off, all_off)] = silhouette_errors(name);
        assert!(
            edges_on.display_rmse < 0.8 * edges_off.display_rmse,
            "{name}: {edges_on:?} vs {edges_off:?}"
        );
        assert!(all_on.display_rmse < all_off.display_rmse, "{name}");
        assert!(
            all_on.rel_mse < all_off.rel_mse,
            "{name}: {all_on:?} vs {all_off:?}"
        );
    }
}

/// Environment pixels take more rays where their mean is uncertain: the
/// lamps car's mirror ball shrinks below a pixel. On the pixels that see the
/// environment (directly or in the mirror), `adaptive` must beat `mis` at
/// the same base rate (8 rays a pixel), which spends those 8 everywhere.
/// Measured here: RMSE 0.172 against 1.289.
#[test]
fn environment_pixels_sample_until_their_mean_is_known() {
    let scene = Scene::load(shot("car.usda")).unwrap();
    let (w, h) = (240, 135);
    let reference = reference(&scene, w, h, 512);
    let adaptive = render(&scene, params(Mode::Adaptive, w, h), 1);
    let mis = render(&scene, params(Mode::Mis, w, h), 1);
    // the pixels with no surface to shade (the density AOV is 0 there only):
    // the sky, and the mirror ball where it reflects the sky
    let mask: Vec<bool> = aov(&adaptive, "density")
        .iter()
        .map(|&d| d == 0.0)
        .collect();
    assert!(mask.iter().filter(|&&m| m).count() > w * h / 10);
    let ea = compare(&adaptive.image.rgb, &reference.image.rgb, Some(&mask));
    let em = compare(&mis.image.rgb, &reference.image.rgb, Some(&mask));
    eprintln!("environment pixels: adaptive {ea:?}\n  mis 8 spp {em:?}");
    assert!(ea.rmse < 0.5 * em.rmse, "{ea:?} vs {em:?}");
}

/// Boundary pixels take more sub-pixel rays while they see a bright
/// feature whose share of the pixel is uncertain (`coverage::trace`): the
/// reflections of the lamps in car's mirror ball straddle a few pixels, and
/// 16 rays estimate a lamp's share of one to about 12 %, which alone gave
/// `adaptive` several times `mis`'s linear error. Over frames 2-4 at 160x90
/// `adaptive` (16 sub-pixel rays a boundary pixel, the CLI's default) must
/// have a lower linear squared error than `mis` at 64 spp. Measured here:
/// 0.0101 against 0.0284 for `mis`; with a fixed 16 rays, 0.1052.
#[test]
fn boundary_pixels_that_see_a_lamp_sample_until_its_share_is_known() {
    let scene = Scene::load(shot("car.usda")).unwrap();
    let (w, h) = (160, 90);
    let (mut adaptive, mut mis) = (0.0, 0.0);
    for frame in 2..=4 {
        let reference = render(
            &scene,
            {
                let mut p = params(Mode::Mis, w, h);
                p.sampling.spp = 256;
                p.sampling.seed = 11;
                p
            },
            frame,
        );
        let run = |mode: Mode, spp: u32| {
            let mut p = params(mode, w, h);
            p.sampling.spp = spp;
            compare(
                &render(&scene, p, frame).image.rgb,
                &reference.image.rgb,
                None,
            )
        };
        let (a, m) = (run(Mode::Adaptive, 16), run(Mode::Mis, 64));
        eprintln!("frame {frame}: adaptive {a:?}\n  mis 64 spp {m:?}");
        adaptive += a.rmse.powi(2) / 3.0;
        mis += m.rmse.powi(2) / 3.0;
    }
    eprintln!("mean squared linear error: adaptive {adaptive:.4}, mis {mis:.4}");
    assert!(adaptive < mis, "adaptive {adaptive} against mis {mis}");
}

/// A radiance point averages its own surface only, group and material:
/// helico's ground is one object with a diffuse and a metal half, and a
/// point on a pixel across the seam used to take the pairs of both halves
/// with each half's BSDF and then stand for one of them, while the other
/// half's rays of the boundary pixel read the other side again. With every
/// pixel refined (each a 64-pair area-sampled point shown alone, the
/// estimator `mis` uses), the ground's relative MSE against 256-spp `mis`
/// must be near `mis` 64 spp's; the boundary pixels' 16 sub-pixel rays and
/// their Lambert neighbours keep it a little above. Measured here: 1.10x
/// `mis`'s (seeds 1-3 of the CLI: 1.10-1.17x); sampling both halves, 1.35x
/// (1.30-1.42x).
#[test]
fn points_average_their_own_material_only() {
    let scene = Scene::load(shot("helico.usda")).unwrap();
    let (w, h) = (160, 90);
    let reference = reference(&scene, w, h, 256);
    let ground = object_pixels(&reference, 0);
    let error = |p: RenderParams| {
        compare(
            &render(&scene, p, 1).image.rgb,
            &reference.image.rgb,
            Some(&ground),
        )
    };
    let mis = error({
        let mut p = params(Mode::Mis, w, h);
        p.sampling.spp = 64;
        p
    });
    let refined = error({
        let mut p = params(Mode::Adaptive, w, h);
        p.sampling.spp = 16;
        p.refine.tolerance = 1e-9;
        p.refine.max_fraction = 1.0;
        p
    });
    let ratio = refined.rel_mse / mis.rel_mse;
    eprintln!("ground: every pixel refined {refined:?}\n  mis 64 spp {mis:?}\n  ratio {ratio:.3}");
    assert!(ratio < 1.25, "relative MSE {ratio:.3}x mis 64 spp's");
}

/// A Lambert surface beside an object standing on it lies in that object's
/// contact shadow: killeroo's metal strip (2 cm tall) darkens the ground
/// next to it about 4x within a pixel, so the boundary pixels along the
/// strip's near edge must not read the ground's light off the pixel one row
/// further, outside the shadow (`coverage::in_contact`). Their mean must
/// match the reference's. Measured here: 0.04 % too dark; reading the
/// neighbour, 11.4 % too bright.
#[test]
fn contact_shadows_in_boundary_pixels_are_shaded_not_borrowed() {
    let scene = Scene::load(shot("killeroo.usda")).unwrap();
    let (w, h) = (256, 144);
    let reference = reference(&scene, w, h, 256);
    let ids = aov(&reference, "objectId");
    // the strip's pixels with ground right below them: its near edge
    let edge: Vec<bool> = (0..w * h)
        .map(|i| ids[i] == 1.0 && i + w < w * h && ids[i + w] == 0.0)
        .collect();
    let count = edge.iter().filter(|&&e| e).count();
    assert!(count > 40, "{count} pixels on the strip's near edge");
    let mean = |rgb: &[[f32; 3]]| -> f64 {
        let sum: f64 = (0..w * h)
            .filter(|&i| edge[i])
            .map(|i| rgb[i].iter().map(|&c| c as f64).sum::<f64>())
            .sum();
        sum / count as f64
    };
    let adaptive = render(&scene, params(Mode::Adaptive, w, h), 1);
    let (got, want) = (mean(&adaptive.image.rgb), mean(&reference.image.rgb));
    let off = got / want - 1.0;
    eprintln!("strip's near edge: {count} pixels, mean {got:.4} against {want:.4} ({off:+.3})");
    assert!(off.abs() < 0.04, "mean {got} against {want}");
}

/// Through car's curved mirror ball one pixel further on screen is a
/// different place on what it reflects: a Lambert surface seen in it is
/// not read off a neighbouring pixel (a boundary pixel of the ball read
/// 0.207 for its ground where the ground it shows is about 0.5), and a
/// point's footprint there is measured from its neighbours' hits, not taken
/// from the path's length (about 30x smaller: a point on the car body seen
/// in the ball took 64 pairs where the lamp's highlight needs hundreds). On
/// the ball at `--quality 4` the relative MSE against 1024-spp `mis` must
/// stay below 0.0020. Measured here: 0.00184; reading the neighbour,
/// 0.00213; with the path's footprint, 0.00253.
#[test]
fn surfaces_seen_in_a_mirror_are_not_borrowed_from_neighbours() {
    let scene = Scene::load(shot("car.usda")).unwrap();
    let (w, h) = (256, 144);
    let reference = reference(&scene, w, h, 1024);
    let ball = object_pixels(&reference, 7);
    assert!(ball.iter().filter(|&&b| b).count() > 1000);
    let q = fresco::render::params::Quality::new(4.0).unwrap();
    let adaptive = render(&scene, params(Mode::Adaptive, w, h).at_quality(q), 1);
    let e = compare(&adaptive.image.rgb, &reference.image.rgb, Some(&ball));
    eprintln!("mirror ball: {e:?}");
    assert!(e.rel_mse < 0.0020, "{e:?}");
}

/// The sub-pixel rays of a radiance point take only the shading point of
/// the G-buffer entry (`gbuffer::shading_points`): it must be the entry's,
/// with the same ray counts, through mirrors too (car's body is one).
#[test]
fn shading_points_are_the_g_buffer_entries_shading() {
    let scene = Scene::load(shot("car.usda")).unwrap();
    let mut world = World::new(&scene).unwrap();
    let state = scene.at(1.0);
    let changes = ChangeTracker::new().observe(&scene, &state);
    let camera = Camera::new(&state.camera, 48, 27);
    world.set_frame(state, &changes).unwrap();
    let rasters: Vec<glam::Vec2> = (0..48 * 27)
        .map(|i| glam::Vec2::new((i % 48) as f32 + 0.37, (i / 48) as f32 + 0.61))
        .collect();
    let (mut full_rays, mut lean_rays) = (RayCounts::default(), RayCounts::default());
    let mut full = vec![gbuffer::GPixel::default(); rasters.len()];
    gbuffer::pixels(&world, &camera, &rasters, &mut full_rays, &mut full);
    let mut lean = vec![None; rasters.len()];
    gbuffer::shading_points(&world, &camera, &rasters, &mut lean_rays, &mut lean);
    let key = |s: &Option<gbuffer::ShadingPoint>| {
        s.map(|s| {
            (
                s.surface_key(),
                s.surface.p.to_array(),
                s.wo.to_array(),
                s.throughput.to_array(),
                s.distance,
            )
        })
    };
    let through_mirrors = full
        .iter()
        .filter(|p| p.through_mirror && p.shading.is_some())
        .count();
    assert!(
        through_mirrors > 20,
        "{through_mirrors} pixels see a surface in a mirror"
    );
    for (f, l) in full.iter().zip(&lean) {
        assert_eq!(key(&f.shading), key(l));
    }
    assert_eq!(
        (full_rays.camera, full_rays.mirror),
        (lean_rays.camera, lean_rays.mirror)
    );
}
