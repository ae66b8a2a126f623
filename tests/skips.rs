//! "Skip what a scene does not need" (issue 6, part 3): every skip shows in
//! the per-frame stats' `skips` block, fires where the scene allows it and
//! not elsewhere, and the reuse of unchanged frames changes no pixel.

mod common;

use common::*;
use fresco::render::{Ablations, FrameStats, Mode, RenderParams, RenderedFrame, Renderer};
use fresco::scene::Scene;

fn params(mode: Mode, width: usize, height: usize) -> RenderParams {
    RenderParams {
        mode,
        width,
        height,
        sampling: fresco::sampling::SamplingSettings {
            spp: 4,
            seed: 5,
            ..Default::default()
        },
        ..RenderParams::default()
    }
}

fn frames(
    scene: &Scene,
    p: RenderParams,
    range: std::ops::RangeInclusive<i64>,
) -> Vec<RenderedFrame> {
    frames_with(scene, p, Ablations::default(), range)
}

fn frames_with(
    scene: &Scene,
    p: RenderParams,
    ablations: Ablations,
    range: std::ops::RangeInclusive<i64>,
) -> Vec<RenderedFrame> {
    let mut r = Renderer::with_ablations(scene, p, ablations).unwrap();
    range.map(|f| r.render(f).unwrap()).collect()
}

fn shaded(s: &FrameStats) -> usize {
    let sp = s.sparse.as_ref().unwrap();
    sp.points_initial + sp.points_new + sp.points_holes + sp.points_edge + sp.points_refined
}

#[test]
fn static_shot_skips_velocity_angular_tests_commits_and_whole_frames() {
    let scene = Scene::load(shot("static.usda")).unwrap();
    let run = frames(&scene, params(Mode::Cached, 96, 54), 1..=5);
    let first = &run[0].stats;
    let k = &first.skips;
    assert!(!k.velocity_work, "static shot evaluated velocities");
    assert!(shaded(first) > 0);
    assert_eq!(k.points_without_velocity_work, shaded(first));
    assert_eq!(k.points_with_velocity_work, 0);
    assert!(k.cone_fits_skipped > 0, "static has Lambert surfaces");
    assert!(k.cone_fits_skipped < shaded(first), "and a glossy sphere");
    assert!(first.commit.top_level_committed && !k.acceleration_commit_skipped);
    assert!(!k.unchanged_frame && !k.frame_reused);
    // static has a mirror sphere: traced, never integrated
    assert!(k.mirror_pixels > 0);
    assert_eq!(k.mirror_surface_samples, 0);
    // frame 2 validates frame 1's entries: every Lambert entry skips the
    // view-cone test (frame 1's Lambert cone-fit skips less those of its
    // boundary pixels' own points and the points a refinement point
    // superseded, which are not cached)
    let second = &run[1].stats.skips;
    let sparse = first.sparse.as_ref().unwrap();
    let uncached = sparse.points_edge + sparse.refine.superseded;
    assert!(second.angular_tests_skipped <= k.cone_fits_skipped);
    assert!(second.angular_tests_skipped + uncached >= k.cone_fits_skipped);
    for f in &run[1..] {
        let k = &f.stats.skips;
        assert!(
            k.acceleration_commit_skipped && !f.stats.commit.top_level_committed,
            "frame {}: committed",
            f.stats.frame
        );
        assert!(k.unchanged_frame, "frame {}", f.stats.frame);
        let sp = f.stats.sparse.as_ref().unwrap();
        assert_eq!(sp.points_initial + sp.points_new, 0);
        assert!(sp.cache.as_ref().unwrap().unchanged_frame);
        assert_eq!(k.points_with_velocity_work, 0);
    }
    // frame 2 keeps frame 1's statistics, so it opens no hole and shades
    // nothing; from frame 3 on every frame is reused whole: no ray at all
    assert_eq!(run[1].stats.sparse.as_ref().unwrap().points_holes, 0);
    let reused: Vec<_> = run.iter().filter(|f| f.stats.skips.frame_reused).collect();
    assert!(!reused.is_empty(), "no frame was reused");
    assert!(run[2..].iter().all(|f| f.stats.skips.frame_reused));
    for f in reused {
        assert_eq!(f.stats.rays_total, 0, "frame {}", f.stats.frame);
        assert_eq!(f.stats.skips.mirror_pixels, k.mirror_pixels);
    }
}

#[test]
fn reusing_unchanged_frames_gives_identical_images() {
    let scene = Scene::load(shot("static.usda")).unwrap();
    let on = frames(&scene, params(Mode::Cached, 96, 54), 1..=5);
    let off = frames_with(
        &scene,
        params(Mode::Cached, 96, 54),
        Ablations {
            reuse_unchanged: false,
            ..Ablations::default()
        },
        1..=5,
    );
    assert!(off.iter().all(|f| !f.stats.skips.frame_reused));
    assert_same_frames(&on, &off);
}

/// Each pair of frames has the same image and AOVs, bit for bit.
fn assert_same_frames(on: &[RenderedFrame], off: &[RenderedFrame]) {
    for (a, b) in on.iter().zip(off) {
        let f = a.stats.frame;
        assert!(a.image.rgb == b.image.rgb, "frame {f}: images differ");
        assert_eq!(a.image.aovs.len(), b.image.aovs.len());
        for (x, y) in a.image.aovs.iter().zip(&b.image.aovs) {
            assert_eq!(x.name, y.name);
            let same = x
                .data
                .iter()
                .zip(&y.data)
                .all(|(u, v)| u.to_bits() == v.to_bits());
            assert!(same, "frame {f}: AOV {} differs", x.name);
        }
    }
}

/// Prims move under a still camera and dome (helico's rotor, killeroo's
/// two spinning figures): environment pixels outside the moving prims'
/// screen bounds keep the previous frame's radiance, surface pixels there
/// their G-buffer entry, inputs and boundary sub-samples, and the frames
/// are the ones that trace every pixel again.
#[test]
fn keeping_pixels_no_moving_prim_reaches_gives_identical_images() {
    for name in ["helico.usda", "killeroo.usda"] {
        let scene = Scene::load(shot(name)).unwrap();
        let (w, h) = (96, 54);
        let on = frames(&scene, params(Mode::Cached, w, h), 1..=4);
        let off = frames_with(
            &scene,
            params(Mode::Cached, w, h),
            Ablations {
                reuse_unchanged: false,
                ..Ablations::default()
            },
            1..=4,
        );
        let skips = &on[0].stats.skips;
        assert_eq!(skips.environment_pixels_kept, 0, "{name}: frame 1");
        assert_eq!(skips.surface_pixels_kept, 0, "{name}: frame 1");
        for f in &on[1..] {
            let objects = f.image.aovs.iter().find(|a| a.name == "objectId").unwrap();
            let sky = objects.data.iter().filter(|&&o| o < 0.0).count();
            let kept = f.stats.skips.environment_pixels_kept;
            let frame = f.stats.frame;
            assert!(kept > sky / 2, "{name} frame {frame}: {kept} of {sky} kept");
            let surfaces = w * h - sky;
            let kept = f.stats.skips.surface_pixels_kept;
            assert!(
                kept > surfaces / 4,
                "{name} frame {frame}: {kept} of {surfaces} surface pixels kept"
            );
        }
        for (a, b) in on.iter().zip(&off) {
            assert_eq!(b.stats.skips.environment_pixels_kept, 0);
            assert_eq!(b.stats.skips.surface_pixels_kept, 0);
            assert!(a.stats.rays_total < b.stats.rays_total || a.stats.frame == 1);
        }
        assert_same_frames(&on, &off);
    }
}

#[test]
fn constant_environment_takes_one_sample_where_nothing_occludes() {
    let scene = Scene::load(shot("constant_env.usda")).unwrap();
    let f = &frames(&scene, params(Mode::Adaptive, 96, 54), 1..=1)[0];
    let k = &f.stats.skips;
    assert!(
        k.constant_environment_single_sample > 0,
        "the constant-environment skip did not fire"
    );
    assert!(
        k.constant_environment_single_sample
            <= f.stats.sparse.as_ref().unwrap().points_new
                + f.stats.sparse.as_ref().unwrap().points_holes
                + f.stats.sparse.as_ref().unwrap().points_edge
    );
    // the ground's single-sample pixels reflect its albedo 0.5 (up to the
    // reconstruction's blend with neighbours shaded the usual way)
    let (w, h) = (f.image.width, f.image.height);
    let aov = |name: &str| &f.image.aovs.iter().find(|a| a.name == name).unwrap().data;
    let (ids, shaded, spp) = (aov("objectId"), aov("shaded"), aov("spp"));
    let edges = object_boundaries(f);
    let ground = scene
        .prims
        .iter()
        .position(|p| p.path.ends_with("Ground"))
        .unwrap() as f32;
    let (mut singles, mut sum) = (0usize, 0.0f64);
    for i in 0..w * h {
        // a boundary pixel is the mean of what it covers (render::coverage)
        if !edges[i] && shaded[i] == 1.0 && spp[i] == 1.0 && ids[i] == ground {
            singles += 1;
            for c in f.image.rgb[i] {
                assert!((c - 0.5).abs() < 0.05, "pixel {i}: {c}, analytic 0.5");
                sum += c as f64 / 3.0;
            }
        }
    }
    assert!(singles > 0);
    let mean = sum / singles as f64;
    assert!((mean - 0.5).abs() < 0.005, "mean {mean}, analytic 0.5");
    // a textured environment never takes the skip
    let textured = Scene::load(shot("static.usda")).unwrap();
    let g = &frames(&textured, params(Mode::Adaptive, 96, 54), 1..=1)[0];
    assert_eq!(g.stats.skips.constant_environment_single_sample, 0);
}

#[test]
fn mirror_pixels_are_traced_not_integrated() {
    let scene = Scene::load(shot("car.usda")).unwrap();
    let f = &frames(&scene, params(Mode::Adaptive, 96, 54), 1..=1)[0];
    let k = &f.stats.skips;
    assert!(k.mirror_pixels > 0, "car has a mirror ball");
    assert!(k.mirror_points > 0, "points on surfaces seen in the ball");
    assert!(k.mirror_points <= k.mirror_pixels);
    assert_eq!(k.mirror_surface_samples, 0);
}

/// Without a cache nothing reads eq. 19's temporal statistics, so
/// `adaptive` does no velocity work on a moving shot either (its images do
/// not change: the shadow rays it no longer traces as closest hits answer
/// the same occlusion, which `tests/identity.rs` checks bit for bit).
#[test]
fn adaptive_does_no_velocity_work_on_a_moving_shot() {
    let scene = Scene::load(shot("helico.usda")).unwrap();
    let run = frames(&scene, params(Mode::Adaptive, 96, 54), 1..=2);
    for f in &run {
        let k = &f.stats.skips;
        assert!(!k.velocity_work, "frame {}", f.stats.frame);
        assert_eq!(k.points_with_velocity_work, 0);
        assert_eq!(k.points_without_velocity_work, shaded(&f.stats));
    }
}

#[test]
fn animated_shot_does_velocity_work() {
    let scene = Scene::load(shot("helico.usda")).unwrap();
    let run = frames(&scene, params(Mode::Cached, 96, 54), 1..=2);
    for f in &run {
        let k = &f.stats.skips;
        assert!(k.velocity_work, "frame {}", f.stats.frame);
        assert_eq!(k.points_with_velocity_work, shaded(&f.stats));
        assert_eq!(k.points_without_velocity_work, 0);
        assert!(!k.unchanged_frame && !k.frame_reused);
    }
    assert!(
        !run[1].stats.skips.acceleration_commit_skipped,
        "the rotor moved"
    );
}

/// The refinement continues the points a frame shaded on the pixels it
/// refines to the full sample count (`integrate::point::continue_point`)
/// instead of shading them anew: the same estimate, since a fresh point
/// takes the same first pairs of the pixel's sequence, for fewer rays.
/// `adaptive` keeps nothing across frames, so the two images differ only by
/// the rounding of the continued sums. Measured here (helico frame 2 at
/// 128x72): 14% fewer rays, largest pixel difference 4e-7 of the pixel.
#[test]
fn refinement_continues_the_frames_points_for_the_same_image() {
    let scene = Scene::load(shot("helico.usda")).unwrap();
    let p = {
        let mut p = params(Mode::Adaptive, 128, 72);
        p.sampling.spp = 16;
        p
    };
    let anew = Ablations {
        continue_points: false,
        ..Ablations::default()
    };
    let fresh = &frames_with(&scene, p.clone(), anew, 2..=2)[0];
    let continued = &frames(&scene, p, 2..=2)[0];
    let refine = continued.stats.sparse.as_ref().unwrap().refine;
    assert!(refine.continued > 0, "{refine:?}");
    assert_eq!(fresh.stats.sparse.as_ref().unwrap().refine.continued, 0);
    let worst = fresh
        .image
        .rgb
        .iter()
        .zip(&continued.image.rgb)
        .map(|(a, b)| {
            let (a, b) = (glam::Vec3::from(*a), glam::Vec3::from(*b));
            (a - b).abs().max_element() / a.abs().max_element().max(1e-3)
        })
        .fold(0.0f32, f32::max);
    let (rays_fresh, rays) = (fresh.stats.rays_total, continued.stats.rays_total);
    eprintln!(
        "continued {} points: rays {rays} against {rays_fresh}, worst relative difference {worst:e}",
        refine.continued
    );
    assert!(worst < 1e-4, "{worst}");
    assert!((rays as f64) < 0.97 * rays_fresh as f64);
}

#[test]
fn initial_points_are_shaded_only_where_the_cache_cannot_answer() {
    let (w, h) = (96, 54);
    let run = |name: &str, answer_initial: bool| {
        let scene = Scene::load(shot(name)).unwrap();
        let mut p = params(Mode::Cached, w, h);
        p.cache.answer_initial = answer_initial;
        frames(&scene, p, 1..=3)
    };
    let initial = |f: &RenderedFrame| f.stats.sparse.as_ref().unwrap().points_initial;
    let answered = |f: &RenderedFrame| f.stats.skips.initial_points_answered;
    // a still camera: frame 2 starts from the same cache in both runs, so
    // every initial point the cache answered is one the paper's way shades
    let (on, off) = (run("helico.usda", true), run("helico.usda", false));
    assert_eq!(answered(&on[0]), 0, "frame 1 has no cache to answer");
    assert_eq!(initial(&on[0]), initial(&off[0]));
    assert!(
        answered(&on[1]) > initial(&off[1]) / 4,
        "{}",
        answered(&on[1])
    );
    assert_eq!(initial(&on[1]) + answered(&on[1]), initial(&off[1]));
    assert!(on[1].stats.rays_total < off[1].stats.rays_total);
    assert!(off.iter().all(|f| answered(f) == 0));
    // an orbiting camera validates entries against the initial points
    // (the occlusion-ratio test): none is answered
    let car = run("car.usda", true);
    assert!(car.iter().all(|f| answered(f) == 0));
}
