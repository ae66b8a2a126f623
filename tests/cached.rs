//! The `cached` mode: reuse across frames, the reasons points are discarded,
//! and the skips an unchanged frame allows. Thresholds were measured on these
//! fixtures at 160x90 and are set with a margin (see each test).

mod common;

use common::*;
use fresco::cache::OcclusionTest;
use fresco::render::{Mode, RenderParams, RenderedFrame, Renderer};
use fresco::scene::Scene;

fn params(width: usize, height: usize) -> RenderParams {
    RenderParams {
        mode: Mode::Cached,
        width,
        height,
        sampling: fresco::sampling::SamplingSettings {
            spp: 8,
            seed: 5,
            ..Default::default()
        },
        ..RenderParams::default()
    }
}

fn frames(name: &str, p: RenderParams, range: std::ops::RangeInclusive<i64>) -> Vec<RenderedFrame> {
    let scene = Scene::load(shot(name)).unwrap();
    let mut r = Renderer::new(&scene, p).unwrap();
    range.map(|f| r.render(f).unwrap()).collect()
}

fn cache(f: &RenderedFrame) -> &fresco::render::CacheFrameStats {
    f.stats.sparse.as_ref().unwrap().cache.as_ref().unwrap()
}

#[test]
fn static_shot_reuses_everything_after_its_first_frame() {
    let fs = frames("static.usda", params(160, 90), 1..=4);
    assert_eq!(cache(&fs[0]).reused, 0);
    for f in &fs[1..] {
        let c = cache(f);
        assert!(c.unchanged_frame);
        assert!(
            c.reuse_ratio >= 0.95,
            "frame {}: reuse {}",
            f.stats.frame,
            c.reuse_ratio
        );
        assert_eq!(c.discards.b_t, 0, "a static shot has no temporal bandwidth");
        assert_eq!(c.discards.total(), 0);
        // deterministic ray counts: the G-buffer and environment pixels only
        assert!(
            f.stats.rays_total * 4 < fs[0].stats.rays_total,
            "{} vs {}",
            f.stats.rays_total,
            fs[0].stats.rays_total
        );
        assert!(!f.stats.commit.top_level_committed);
    }
}

#[test]
fn helico_discards_by_lifespan_and_reuses_the_rest() {
    // measured at 160x90: reuse 0.31 (frame 2), 0.41, 0.45, 0.44, 0.47
    // (frame 6); B_t discards 490-750 a frame, 11 of 488 on the body at
    // frame 6 (where a blade passes between it and a lamp). Dropping partial
    // entries once something moves and the key-light probe made it 0.02-0.05
    // lower than before them (0.33, 0.46, 0.49, 0.47, 0.50), for a mean
    // linear RMSE over frames 2-6 of 0.051 against 0.063 (512-spp `mis`).
    // The lamp probe (entries that see the environment's lamps otherwise
    // than when they were shaded: a blade crossing a lamp) lowers it again,
    // to 0.29, 0.38, 0.41, 0.40, 0.43 with 99-197 key-light discards a frame
    let fs = frames("helico.usda", params(160, 90), 1..=6);
    let scene = Scene::load(shot("helico.usda")).unwrap();
    for f in &fs[1..] {
        let c = cache(f);
        eprintln!(
            "frame {}: reuse {:.3}, discards {:?}",
            f.stats.frame, c.reuse_ratio, c.discards
        );
    }
    // the refinement points the cache keeps are shown again, and the
    // refinement does not start over: from frame 2 a share of the refined
    // pixels is the cache's
    let refine = |f: &RenderedFrame| f.stats.sparse.as_ref().unwrap().refine;
    assert_eq!(refine(&fs[0]).kept, 0);
    for f in &fs[1..] {
        let r = refine(f);
        eprintln!("frame {}: refinement {r:?}", f.stats.frame);
        assert!(r.kept > 0 && r.pixels > 0, "frame {}: {r:?}", f.stats.frame);
    }
    for f in &fs[1..] {
        let c = cache(f);
        assert!(
            c.discards.b_t > 0,
            "frame {}: the rotor's shadow must expire",
            f.stats.frame
        );
        assert!(
            c.reuse_ratio >= 0.25,
            "frame {}: reuse {}",
            f.stats.frame,
            c.reuse_ratio
        );
    }
    // both probes discard under the `key_light` reason; the key-light probe
    // alone already did every frame here (17-64 a frame), so this checks
    // that the probes run, not the lamp probe by itself
    for f in &fs[1..] {
        assert!(
            cache(f).discards.key_light > 0,
            "frame {}: the blades cross the lamps",
            f.stats.frame
        );
    }
    for f in &fs[3..] {
        assert!(
            cache(f).reuse_ratio >= 0.38,
            "frame {}: reuse {}",
            f.stats.frame,
            cache(f).reuse_ratio
        );
    }
    // lifespan discards sit on the rotor, on the ground (its shadow) and on
    // the top of the body the blades turn above, never on the body's
    // underside, which no blade can reach: a static surface gets B_t only
    // from what moves in its hemisphere
    let last = fs.last().unwrap();
    let aov = |n: &str| &last.image.aovs.iter().find(|a| a.name == n).unwrap().data;
    let (discard, ids, normals) = (aov("discard"), aov("objectId"), aov("N"));
    let body = Some(
        scene
            .prim_by_path("/World/Helico/Body")
            .expect("the body prim") as f32,
    );
    let bt = fresco::cache::DiscardReason::Bt.code() as f32;
    // per pixel: a B_t discard, on the body, facing down, facing up ("N"
    // holds x, y, z per pixel)
    let (mut total, mut on_body, mut on_top, mut under_body, mut underside) = (0, 0, 0, 0, 0);
    for i in 0..discard.len() {
        let is_bt = discard[i] == bt;
        let is_body = Some(ids[i]) == body;
        let (down, up) = (normals[3 * i + 1] < -0.5, normals[3 * i + 1] > 0.5);
        total += is_bt as usize;
        on_body += (is_bt && is_body) as usize;
        on_top += (is_bt && is_body && up) as usize;
        under_body += (is_bt && is_body && down) as usize;
        underside += (is_body && down) as usize;
    }
    eprintln!("{under_body} of {total} B_t discards on the body's underside ({underside} pixels), {on_top} of the body's {on_body} on its top");
    assert!(total > 0);
    // measured: none of 1199 on the underside's 15 pixels, 125 of the
    // body's 134 on its top
    assert!(underside > 10, "the underside is in view");
    assert!(
        on_top * 10 >= on_body * 8,
        "{on_top} of the body's {on_body} B_t discards on its top"
    );
    assert_eq!(
        under_body, 0,
        "{under_body} of {total} B_t discards on the body's underside"
    );
}

#[test]
fn lambert_points_are_never_discarded_by_the_view_cone() {
    // car: the camera orbits; glossy points fail B_theta, Lambert ones skip the test
    let fs = frames("car.usda", params(160, 90), 1..=3);
    let scene = Scene::load(shot("car.usda")).unwrap();
    let lambert: Vec<f32> = (0..scene.prims.len())
        .filter(|&i| {
            let m = scene.material(scene.prims[i].material_of(0));
            matches!(
                fresco::shading::bsdf_of(&m),
                fresco::material::Bsdf::Lambert(_)
            )
        })
        .map(|i| i as f32)
        .collect();
    assert!(!lambert.is_empty());
    let btheta = fresco::cache::DiscardReason::Btheta.code() as f32;
    let mut glossy_btheta = 0;
    for f in &fs[1..] {
        let aov = |n: &str| &f.image.aovs.iter().find(|a| a.name == n).unwrap().data;
        for (&d, &id) in aov("discard").iter().zip(aov("objectId").iter()) {
            if d == btheta {
                assert!(
                    !lambert.contains(&id),
                    "a Lambert point (prim {id}) failed the view cone"
                );
                glossy_btheta += 1;
            }
        }
    }
    assert!(
        glossy_btheta > 0,
        "the orbit must invalidate some glossy points"
    );
}

fn fresco() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_fresco"))
}

#[test]
fn expect_bounds_fail_the_render_and_name_the_frames() {
    let dir = tempfile::tempdir().unwrap();
    let expect = dir.path().join("expect.json");
    // helico reuses under 0.6 on frame 2 (measured 0.38) and well over 0 later
    std::fs::write(
        &expect,
        r#"{"rules": [{"frames": "2", "min_reuse_ratio": 0.6}, {"max_nonfinite_pixels": 0}]}"#,
    )
    .unwrap();
    let run = |expect: &std::path::Path| {
        fresco()
            .args([
                "render",
                shot("helico.usda").to_str().unwrap(),
                "--mode",
                "cached",
                "--frames",
                "1-3",
            ])
            .args([
                "--res",
                "96x54",
                "--quiet",
                "--expect",
                expect.to_str().unwrap(),
            ])
            .args(["-o", dir.path().join("h.####.exr").to_str().unwrap()])
            .output()
            .unwrap()
    };
    let out = run(&expect);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("frame 2: reuse ratio") && !err.contains("frame 3"),
        "{err}"
    );
    std::fs::write(
        &expect,
        r#"{"rules": [{"frames": "2-3", "min_reuse_ratio": 0.05, "max_shaded_fraction": 0.5}]}"#,
    )
    .unwrap();
    let out = run(&expect);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::write(&expect, r#"{"rules": [{"min_reuse_ratio": "high"}]}"#).unwrap();
    assert_eq!(
        run(&expect).status.code(),
        Some(2),
        "a malformed expectation file is an error"
    );
}

#[test]
fn a_chunk_with_warmup_matches_the_uninterrupted_render() {
    let dir = tempfile::tempdir().unwrap();
    let render = |frames: &str, warmup: &str, name: &str| {
        let out = fresco()
            .args([
                "render",
                shot("helico.usda").to_str().unwrap(),
                "--mode",
                "cached",
                "--frames",
                frames,
            ])
            .args([
                "--res",
                "64x36",
                "--quiet",
                "--no-preview",
                "--warmup",
                warmup,
            ])
            .args([
                "-o",
                dir.path()
                    .join(format!("{name}.####.exr"))
                    .to_str()
                    .unwrap(),
            ])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    render("1-5", "0", "full");
    render("4-5", "3", "chunk");
    render("4-5", "0", "cold");
    let read = |name: &str| {
        let p = dir.path().join(name);
        fresco::output::exr::read_channels(&p)
            .unwrap()
            .rgb(&p)
            .unwrap()
    };
    assert!(
        !dir.path().join("chunk.0003.exr").exists(),
        "warm-up frames are not written"
    );
    assert_eq!(
        read("full.0005.exr"),
        read("chunk.0005.exr"),
        "warmed-up chunk differs"
    );
    assert_ne!(
        read("full.0005.exr"),
        read("cold.0005.exr"),
        "without warm-up the cache starts empty"
    );
}

#[test]
fn stats_json_of_every_mode_follows_its_schema() {
    let text = std::fs::read_to_string(repo().join("schemas/stats.schema.json")).unwrap();
    let validator = jsonschema::validator_for(&serde_json::from_str(&text).unwrap()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    for mode in ["mis", "adaptive", "cached"] {
        let out = fresco()
            .args([
                "render",
                shot("helico.usda").to_str().unwrap(),
                "--mode",
                mode,
                "--frames",
                "1-2",
            ])
            .args(["--res", "48x27", "--spp", "2", "--quiet", "--no-preview"])
            .args([
                "-o",
                dir.path()
                    .join(format!("{mode}.####.exr"))
                    .to_str()
                    .unwrap(),
            ])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        for f in [1, 2] {
            let path = dir.path().join(format!("{mode}.000{f}.json"));
            let value: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
            let errors: Vec<String> = validator
                .iter_errors(&value)
                .map(|e| format!("{e} at {}", e.instance_path))
                .collect();
            assert!(errors.is_empty(), "{mode} frame {f}: {errors:#?}");
        }
    }
}

/// Per-frame error of `cached` against a converged reference, next to the
/// error of `adaptive` (the same sparse renderer with no reuse) on the same
/// frame: reuse must not cost more than a bounded share of accuracy.
fn cached_and_fresh_display_rmse(
    name: &str,
    frames: std::ops::RangeInclusive<i64>,
) -> Vec<(f64, f64)> {
    let (w, h) = (128, 72);
    let refs = self::frames(
        name,
        {
            let mut p = params(w, h);
            p.mode = Mode::Mis;
            p.sampling.spp = 256;
            p.sampling.seed = 7919;
            p
        },
        frames.clone(),
    );
    let cached = self::frames(name, params(w, h), frames.clone());
    let fresh = self::frames(
        name,
        RenderParams {
            mode: Mode::Adaptive,
            ..params(w, h)
        },
        frames,
    );
    let rel = |a: &RenderedFrame, r: &RenderedFrame| {
        fresco::metrics::compare(&a.image.rgb, &r.image.rgb, None).display_rmse
    };
    refs.iter()
        .zip(cached.iter().zip(fresh.iter()))
        .map(|(r, (c, f))| (rel(c, r), rel(f, r)))
        .collect()
}

#[test]
fn every_cached_frame_stays_within_its_error_bound() {
    // display RMSE (both images clipped to [0, 1], what a viewer sees; linear
    // RMSE and relative MSE are dominated by single lamp-highlight pixels, a
    // firefly that a reused point keeps for a few frames) at 128x72, frames 1-5.
    // Measured cached / adaptive: helico 0.92-1.00, car 0.99-1.00, static
    // 0.97-1.006; worst cached frame 0.050 (helico frame 2). Bounds: reuse
    // may cost at most 15% over rendering the frame afresh, and no frame
    // exceeds 0.075 (1.5x the worst measured).
    for name in ["helico.usda", "car.usda", "static.usda"] {
        let errors = cached_and_fresh_display_rmse(name, 1..=5);
        for (k, (cached, fresh)) in errors.iter().enumerate() {
            eprintln!(
                "{name} frame {}: cached {cached:.5} adaptive {fresh:.5} ratio {:.3}",
                k + 1,
                cached / fresh
            );
        }
        for (k, (cached, fresh)) in errors.iter().enumerate() {
            assert!(
                *cached <= 1.15 * fresh && *cached <= 0.075,
                "{name} frame {}: cached display RMSE {cached} vs adaptive {fresh}",
                k + 1
            );
        }
    }
}

/// The cache carries state across frames (insertion, merging, reprojection
/// and the discards): over three frames of helico its images and discard
/// AOVs must not depend on the thread count, and neither must its counters.
#[test]
fn cached_one_and_two_threads_give_identical_images() {
    let scene = Scene::load(shot("helico.usda")).unwrap();
    let render_with = |threads: usize| {
        on_threads(threads, || {
            let mut r = Renderer::new(&scene, params(64, 36)).unwrap();
            (1..=3).map(|f| r.render(f).unwrap()).collect::<Vec<_>>()
        })
    };
    let (one, two) = (render_with(1), render_with(2));
    for (a, b) in one.iter().zip(&two) {
        let frame = a.stats.frame;
        assert!(
            a.image.rgb == b.image.rgb,
            "frame {frame}: images differ between 1 and 2 threads"
        );
        let aov = |f: &RenderedFrame| {
            f.image
                .aovs
                .iter()
                .find(|x| x.name == "discard")
                .unwrap()
                .data
                .clone()
        };
        assert!(aov(a) == aov(b), "frame {frame}: discard AOV differs");
        let (ca, cb) = (cache(a), cache(b));
        assert_eq!(
            (ca.reused, ca.entries, ca.merged),
            (cb.reused, cb.entries, cb.merged),
            "frame {frame}: cache counters differ"
        );
    }
    assert!(cache(&one[2]).reused > 0, "frame 3 reuses cached points");
}

/// The occlusion test (section 5.2's last) compares a reused entry's
/// occlusion with what the frame sees. The paper's ratio test compares two
/// Monte Carlo estimates, the entry's and the initial points' around its
/// pixel, so its noise drops valid entries wherever the ratio is far from 0
/// and 1 (under the helicopter's body, all over the body under the rotor);
/// the visibility probe traces the same few directions again and drops an
/// entry only where one of them changed.
#[test]
fn the_visibility_probe_drops_fewer_entries_than_the_ratio_test_at_about_its_error() {
    // measured at 160x90, frames 2-6 against 256-spp `mis`, seeds 5-8:
    // occlusion discards 0.58-0.62x the ratio test's, reuse 1.22-1.24x;
    // mean display RMSE 0.94-1.02x, relative MSE 0.83-1.004x, linear RMSE
    // 0.87-1.15x (a handful of lamp-highlight pixels, a firefly either way).
    // Since eq. 18 reads the lobe's bandwidth beside the light's (B_t now
    // ends the entries a blade's soft shadow crosses, which the ratio
    // test's drops used to refresh and the probe kept), this seed reads
    // discards 0.42x, reuse 1.14x, display RMSE 1.02x and relative MSE
    // 1.07x (both tests' errors fell: relative MSE 0.00174 -> 0.00168 with
    // the probe, 0.00202 -> 0.00157 with the ratio test), so the relative
    // MSE bound is 1.1 where it was 1.05: the probe now buys its reuse with
    // a little relative MSE
    let (w, h) = (160, 90);
    let run = |test: OcclusionTest| {
        let mut p = params(w, h);
        p.cache.occlusion_test = test;
        frames("helico.usda", p, 1..=6)
    };
    let refs = frames(
        "helico.usda",
        {
            let mut p = params(w, h);
            p.mode = Mode::Mis;
            p.sampling.spp = 256;
            p.sampling.seed = 7919;
            p
        },
        2..=6,
    );
    let summary = |fs: &[RenderedFrame]| {
        let (mut discards, mut reused, mut errors) = (0, 0, [0.0f64; 3]);
        for (f, r) in fs[1..].iter().zip(&refs) {
            discards += cache(f).discards.occlusion;
            reused += cache(f).reused;
            let e = fresco::metrics::compare(&f.image.rgb, &r.image.rgb, None);
            for (sum, v) in errors.iter_mut().zip([e.rmse, e.display_rmse, e.rel_mse]) {
                *sum += v / refs.len() as f64;
            }
        }
        (discards as f64, reused as f64, errors)
    };
    let (probe, ratio) = (
        summary(&run(OcclusionTest::Probe)),
        summary(&run(OcclusionTest::Ratio)),
    );
    eprintln!("probe: occlusion discards, reused, errors {probe:?}");
    eprintln!("ratio: occlusion discards, reused, errors {ratio:?}");
    assert!(probe.0 > 0.0, "the rotor's blades must cross some probes");
    assert!(probe.0 <= 0.75 * ratio.0, "{probe:?} {ratio:?}");
    assert!(probe.1 >= 1.12 * ratio.1, "{probe:?} {ratio:?}");
    for (k, bound) in [(0, 1.2), (1, 1.05), (2, 1.1)] {
        assert!(
            probe.2[k] <= bound * ratio.2[k],
            "error {k}: probe {probe:?} ratio {ratio:?}"
        );
    }
}

/// The probe runs only where prims moved: a shot whose camera alone moves
/// keeps the paper's ratio test, image for image.
#[test]
fn the_visibility_probe_leaves_a_moving_camera_over_a_still_scene_alone() {
    let run = |test: OcclusionTest| {
        let mut p = params(64, 36);
        p.cache.occlusion_test = test;
        frames("car.usda", p, 1..=3)
    };
    let (probe, ratio) = (run(OcclusionTest::Probe), run(OcclusionTest::Ratio));
    for (a, b) in probe.iter().zip(&ratio) {
        assert!(a.image.rgb == b.image.rgb, "frame {}", a.stats.frame);
        assert!(cache(a).discards.occlusion > 0 || a.stats.frame == 1);
    }
}

/// At four times the default budget the points' noise is a quarter of q 1's,
/// and a reused glossy entry whose lobe a blade entered is off by more than
/// that noise: `cached` keeps `adaptive`'s error there, with the probe's
/// BSDF directions grown with the budget (`Quality::probe_bsdf_directions`,
/// 12 at q 4) and with 4.
#[test]
fn at_four_times_the_budget_the_probe_keeps_cached_at_the_error_of_adaptive() {
    // measured at 160x90, frames 4 and 8 against 1024-spp `mis`, seeds 5-8:
    // cached over adaptive linear RMSE 0.88-1.01, display RMSE 0.93-0.99,
    // relative MSE 0.97-1.03; with 4 directions display RMSE 1.10-1.14x and
    // relative MSE 1.26-1.32x cached's (1.26-1.37x adaptive's)
    let (w, h) = (160, 90);
    let q = fresco::render::params::Quality::new(4.0).unwrap();
    let at_q4 = |mode: Mode| {
        let mut p = params(w, h).at_quality(q);
        p.mode = mode;
        p
    };
    let checked = [4, 8];
    let refs: Vec<RenderedFrame> = checked
        .iter()
        .flat_map(|&f| {
            let mut p = params(w, h);
            p.mode = Mode::Mis;
            p.sampling.spp = 1024;
            p.sampling.seed = 7919;
            frames("helico.usda", p, f..=f)
        })
        .collect();
    let errors = |p: RenderParams| {
        let run = frames("helico.usda", p, 1..=8);
        let mut mean = [0.0f64; 3];
        for (&f, r) in checked.iter().zip(&refs) {
            let e = fresco::metrics::compare(&run[f as usize - 1].image.rgb, &r.image.rgb, None);
            for (sum, v) in mean.iter_mut().zip([e.rmse, e.display_rmse, e.rel_mse]) {
                *sum += v / checked.len() as f64;
            }
        }
        mean
    };
    let adaptive = errors(at_q4(Mode::Adaptive));
    let cached = errors(at_q4(Mode::Cached));
    assert_eq!(at_q4(Mode::Cached).cache.probe_bsdf_directions, 12);
    let four = errors({
        let mut p = at_q4(Mode::Cached);
        p.cache.probe_bsdf_directions = 4;
        p
    });
    eprintln!("adaptive {adaptive:?}\ncached {cached:?}\ncached, 4 directions {four:?}");
    let [linear, display, relative] = [0, 1, 2].map(|k| cached[k] / adaptive[k]);
    assert!(
        linear <= 1.1 && display <= 1.03 && relative <= 1.08,
        "{cached:?} {adaptive:?}"
    );
    // since eq. 18 reads the lobe's bandwidth beside the light's, a blade
    // entering a glossy lobe ends the entry's lifespan whether or not a
    // probe direction sees it, so 4 directions keep `cached` at `adaptive`'s
    // error too (before: display RMSE 1.10-1.14x and relative MSE
    // 1.26-1.32x cached's with 12)
    let [linear, display, relative] = [0, 1, 2].map(|k| four[k] / adaptive[k]);
    assert!(
        linear <= 1.1 && display <= 1.03 && relative <= 1.08,
        "4 directions: {four:?} {adaptive:?}"
    );
}
