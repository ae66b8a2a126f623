//! Shadow ghosts (the paper's Figure 10): the temporal bandwidth B_t must
//! expire the cached points a moving shadow leaves behind. `sweep.usda` is made
//! for it: a thin bar spins in place above a Lambert ground, so its lamp
//! shadow sweeps the ground while the bar covers too little of the
//! hemisphere for the occlusion-ratio test to notice. The paper's linear
//! motion model sees no motion at all there (the bar's origin is still), so
//! it behaves like B_t off; `v + omega x r` does not.
//!
//! Ghost error is measured where ghosts can be: ground pixels that some
//! earlier reference frame showed in shadow and that the current reference
//! shows lit (the region the shadow has left). Everywhere else the three runs
//! differ only by noise and the sparse reconstruction's own error, which
//! would drown the comparison.

mod common;

use common::*;
use fresco::integrate::point::MotionModel;
use fresco::render::{Mode, RenderParams, RenderedFrame, Renderer};
use fresco::scene::Scene;

const WIDTH: usize = 128;
const HEIGHT: usize = 72;
const LAST: i64 = 10;

/// Frames 1..=`last` of the fixture shot `name`, by one renderer.
fn render_shot(name: &str, last: i64, p: RenderParams) -> Vec<RenderedFrame> {
    let scene = Scene::load(shot(name)).unwrap();
    let mut r = Renderer::new(&scene, p).unwrap();
    (1..=last).map(|f| r.render(f).unwrap()).collect()
}

fn render(p: RenderParams) -> Vec<RenderedFrame> {
    render_shot("sweep.usda", LAST, p)
}

fn params(mode: Mode) -> RenderParams {
    RenderParams {
        mode,
        width: WIDTH,
        height: HEIGHT,
        sampling: fresco::sampling::SamplingSettings {
            seed: 3,
            ..Default::default()
        },
        ..RenderParams::default()
    }
}

fn luminance(c: &[f32; 3]) -> f32 {
    (c[0] + c[1] + c[2]) / 3.0
}

fn object_ids(f: &RenderedFrame) -> &[f32] {
    &f.image
        .aovs
        .iter()
        .find(|a| a.name == "objectId")
        .unwrap()
        .data
}

/// Per frame, the pixels the shadow has left: ground (the object seen at the
/// pixel in frame 1 and now), darker than 0.9x its current value in some
/// earlier reference frame, and now within 3% of its brightest so far.
fn left_by_the_shadow(refs: &[RenderedFrame]) -> Vec<Vec<bool>> {
    let n = WIDTH * HEIGHT;
    let ground = object_ids(&refs[0]);
    (0..refs.len())
        .map(|k| {
            let ids = object_ids(&refs[k]);
            (0..n)
                .map(|i| {
                    let now = luminance(&refs[k].image.rgb[i]);
                    let past = refs[..k].iter().map(|r| luminance(&r.image.rgb[i]));
                    let brightest = past.clone().fold(now, f32::max);
                    let was_dark = past.clone().any(|l| l < 0.9 * now);
                    ids[i] == ground[i] && was_dark && now >= 0.97 * brightest
                })
                .collect()
        })
        .collect()
}

/// Squared error summed over frames 5..=LAST inside the masks, and the pixel count.
fn masked_squared_error(
    run: &[RenderedFrame],
    refs: &[RenderedFrame],
    masks: &[Vec<bool>],
) -> (f64, usize) {
    let (mut se, mut count) = (0.0f64, 0usize);
    for k in 4..run.len() {
        let e = fresco::metrics::compare(&run[k].image.rgb, &refs[k].image.rgb, Some(&masks[k]));
        se += e.rmse * e.rmse * e.pixels as f64;
        count += e.pixels;
    }
    (se, count)
}

fn rays(run: &[RenderedFrame]) -> u64 {
    run.iter().map(|f| f.stats.rays_total).sum()
}

/// The variants compared, as (name, parameters).
fn variants(seed: u32) -> [(&'static str, RenderParams); 5] {
    let cached = {
        let mut p = params(Mode::Cached);
        p.sampling.seed = seed;
        p
    };
    [
        ("B_t on", cached.clone()),
        ("B_t off", {
            let mut p = cached.clone();
            p.cache.temporal = false;
            p
        }),
        ("linear motion", {
            let mut p = cached.clone();
            p.points.motion = MotionModel::Linear;
            p
        }),
        ("no cache", {
            let mut p = params(Mode::Adaptive);
            p.sampling.seed = seed;
            p
        }),
        // the paper's motion given more samples, to spend at least the rays
        // `v + omega x r` spends
        ("linear motion, N_max 128", {
            let mut p = cached;
            p.points.motion = MotionModel::Linear;
            p.points.n_max = 128;
            p
        }),
    ]
}

#[test]
fn temporal_bandwidth_removes_the_shadow_ghosts() {
    let refs = render({
        let mut p = params(Mode::Mis);
        p.sampling.spp = 256;
        p.sampling.seed = 7919;
        p
    });
    let masks = left_by_the_shadow(&refs);
    // pooled over three seeds: one seed's ghosts are a few hundred pixels
    let (mut se, mut count, mut ray_count) = ([0.0f64; 5], [0usize; 5], [0u64; 5]);
    for seed in [0, 1, 3] {
        for (v, (name, p)) in variants(seed).into_iter().enumerate() {
            let run = render(p);
            if name == "B_t off" {
                for f in &run[1..] {
                    let c = f.stats.sparse.as_ref().unwrap().cache.as_ref().unwrap();
                    assert_eq!(c.discards.b_t, 0, "B_t off discards nothing by lifespan");
                }
            }
            let (e, n) = masked_squared_error(&run, &refs, &masks);
            se[v] += e;
            count[v] += n;
            ray_count[v] += rays(&run);
        }
    }
    assert!(
        count[0] > 1000,
        "the shadow must leave a region ({} pixels)",
        count[0]
    );
    let mse: Vec<f64> = (0..5).map(|v| se[v] / count[v] as f64).collect();
    // ghost error: the squared error reuse adds over rendering every frame afresh
    let ghost: Vec<f64> = mse.iter().map(|m| m - mse[3]).collect();
    for (v, (name, _)) in variants(0).iter().enumerate() {
        eprintln!(
            "{name}: RMSE {:.4}, ghost MSE {:+.5}, rays {}",
            mse[v].sqrt(),
            ghost[v],
            ray_count[v]
        );
    }
    // measured at 128x72 (seeds 0, 1, 3 pooled): ghost MSE with B_t 0.00074
    // (RMSE 0.079), without 0.0049 (RMSE 0.102): 6.6x; no cache RMSE 0.074.
    // Linear motion sees the spinning bar as still and equals B_t off; at
    // N_max 128 it spends 1.64x the rays and keeps 5.3x the ghost error.
    // Asserted with a margin of about 2x.
    assert!(
        ghost[1] >= 3.0 * ghost[0].max(0.0),
        "B_t off ghost {} vs on {}",
        ghost[1],
        ghost[0]
    );
    assert!(
        ghost[2] >= 3.0 * ghost[0].max(0.0),
        "linear ghost {} vs rigid {}",
        ghost[2],
        ghost[0]
    );
    // at equal cost too: the paper's motion given N_max 128 spends at least
    // the rays `v + omega x r` spends and keeps its ghosts (they are stale
    // points, which more samples per point do not refresh)
    assert!(ray_count[4] >= ray_count[0], "{ray_count:?}");
    assert!(
        ghost[4] >= 3.0 * ghost[0].max(0.0),
        "linear at N_max 128 ghost {} vs rigid {}",
        ghost[4],
        ghost[0]
    );
    // B_t off ghosts are no rounding error: they add over a third of the
    // no-cache squared error (measured: 0.0049 / 0.0055 = 0.89)
    assert!(ghost[1] >= 0.33 * mse[3], "{} vs {}", ghost[1], mse[3]);
    // and the cache still saves work over no cache
    assert!(ray_count[0] < ray_count[3], "{ray_count:?}");
}

// Arrival ghosts and a still tail (`arrival.usda`): a thin bar slides over a
// glossy plane through the paths from its points to lamp60 and stops at
// frame 9. The points a lamp's shadow reaches were shaded before the bar
// entered their lobe, so eq. 19 gave them B_t = 0; the key-light probe and
// the lifespan of occluders outside the BRDF cone are what drop them. Frames
// 10-12 change nothing: the cache must give back what frame 9 showed.

const ARRIVAL_WIDTH: usize = 96;
const ARRIVAL_HEIGHT: usize = 54;
const ARRIVAL_LAST: i64 = 12;

fn render_arrival(p: RenderParams) -> Vec<RenderedFrame> {
    render_shot("arrival.usda", ARRIVAL_LAST, p)
}

fn arrival_params(mode: Mode, seed: u32) -> RenderParams {
    RenderParams {
        mode,
        width: ARRIVAL_WIDTH,
        height: ARRIVAL_HEIGHT,
        sampling: fresco::sampling::SamplingSettings {
            seed,
            ..Default::default()
        },
        ..RenderParams::default()
    }
}

/// Squared error per frame (summed over pixels and channels' mean).
fn squared_errors(run: &[RenderedFrame], refs: &[RenderedFrame]) -> Vec<f64> {
    run.iter()
        .zip(refs)
        .map(|(f, r)| {
            let e = fresco::metrics::compare(&f.image.rgb, &r.image.rgb, None);
            e.rmse * e.rmse * e.pixels as f64
        })
        .collect()
}

#[test]
fn arriving_shadows_and_a_still_tail_keep_the_error_of_rendering_afresh() {
    let refs = render_arrival({
        let mut p = arrival_params(Mode::Mis, 7919);
        p.sampling.spp = 256;
        p
    });
    let names = [
        "cached",
        "the paper's tests",
        "adaptive",
        "cached, every initial point",
    ];
    let mut se = [[0.0f64; ARRIVAL_LAST as usize]; 4];
    for seed in [0, 1] {
        let runs = [
            arrival_params(Mode::Cached, seed),
            {
                let mut p = arrival_params(Mode::Cached, seed);
                p.cache.key_light = false;
                p.cache.occlusion_test = fresco::cache::OcclusionTest::Ratio;
                p
            },
            arrival_params(Mode::Adaptive, seed),
            // the paper's tests validate against every initial point (the
            // occlusion-ratio test reads them), so the probes are weighed
            // against `cached` with every initial point too
            {
                let mut p = arrival_params(Mode::Cached, seed);
                p.cache.answer_initial = false;
                p
            },
        ];
        for (v, p) in runs.into_iter().enumerate() {
            let run = render_arrival(p);
            if v == 0 {
                let probed: usize = run[1..]
                    .iter()
                    .map(|f| {
                        let s = f.stats.sparse.as_ref().unwrap();
                        s.cache.as_ref().unwrap().discards.key_light
                    })
                    .sum();
                assert!(probed > 0, "the probe drops entries on this shot");
            }
            for (k, e) in squared_errors(&run, &refs).into_iter().enumerate() {
                se[v][k] += e;
            }
        }
    }
    let moving = |v: usize| se[v][1..9].iter().sum::<f64>();
    let still = |v: usize| se[v][9..].iter().sum::<f64>();
    for (v, name) in names.iter().enumerate() {
        eprintln!(
            "{name}: squared error frames 2-9 {:.1}, frames 10-12 {:.1}",
            moving(v),
            still(v)
        );
    }
    // measured at 96x54, seeds 0 and 1 pooled: frames 2-9 cached 5636
    // (5199 with every initial point shaded), the paper's tests alone
    // (occlusion ratio, no key-light or lamp probe) 5895, adaptive 6454;
    // frames 10-12 cached 2363 (2365), adaptive 2778 (with the
    // ratio test and the key-light probe, before the visibility probe:
    // 5326 and 2453; the ratio test without the key-light probe: 5956).
    // Before this test existed, B_t read occluders inside the BRDF cone
    // only and there was no probe (seed 0: mean RMSE 0.325 against
    // adaptive's 0.286, 1.29x the squared error), and a still frame held the
    // previous frame's statistics whatever its cache could give back (frames
    // 10-12: 14064, 5x adaptive's)
    assert!(
        moving(0) <= 1.1 * moving(2),
        "cached {} vs adaptive {} while the bar moves",
        moving(0),
        moving(2)
    );
    assert!(
        still(0) <= 1.1 * still(2),
        "cached {} vs adaptive {} once it stops",
        still(0),
        still(2)
    );
    assert!(
        moving(1) >= 1.05 * moving(3),
        "the probes must matter: the paper's tests alone {} vs cached {}",
        moving(1),
        moving(3)
    );
}

/// Under a constant sky the light's bandwidth B_L is 0 everywhere, and eq.
/// 18's |v_dot| B_L alone would give every point the spinning bar occludes
/// B_t = 0: its soft shadow would move on and leave the cached points
/// behind. The lobe's own bandwidth (`frequency::temporal::
/// occluded_light_bandwidth`) keeps the occluder's motion in B_t, so the
/// points it occludes expire by their lifespan every frame.
#[test]
fn a_moving_occluder_expires_points_under_a_constant_sky() {
    let run = render_shot("sweep_sky.usda", 6, params(Mode::Cached));
    for f in &run[1..] {
        let c = f.stats.sparse.as_ref().unwrap().cache.as_ref().unwrap();
        assert!(
            c.discards.b_t > 20,
            "frame {}: {} discards by lifespan",
            f.stats.frame,
            c.discards.b_t
        );
    }
}
