//! Throughput of the environment light's sampler and lookups on the fixture
//! sky (`fixtures/envmaps/sky_lamps.exr`, rotated as the helico dome is), one
//! thread, the way a `mis` frame calls them:
//! - `sample`: `EnvMap::sample` of scrambled Sobol points (the light sample:
//!   the cell choice, the warp inside the cell, eval and pdf);
//! - `eval_and_pdf`: random directions over the sphere (a BSDF sample's MIS
//!   term: texel lookup without the sampler's cache lines);
//! - `mixed`: one of each in turn, the pattern of a pixel sample;
//! - `eval`: random directions, radiance only (an escaped camera ray);
//! - `sample_many_pixels`: `EnvMap::sample_many` over a pixel's 64 points
//!   at a time (the batched path, per point);
//! - `eval_and_pdf_many`, `eval_many`: the batched lookups, 64 random
//!   directions at a time.
//!
//! A test with the default harness (the bench target has no manifest entry
//! of its own), ignored unless asked for:
//!
//! ```sh
//! cargo test --release --bench envmap -- --ignored --nocapture
//! ```
//!
//! Prints `envmap bench: CASE NS ns` per case, the best of `FRESCO_BENCH_REPS`
//! (default 5) passes of `FRESCO_BENCH_POINTS` (default 2^22) points.

mod common;

use common::{best_ns, env_usize};

use fresco::light::EnvMap;
use fresco::math::sampler::{Rng, Sampler};
use glam::{Mat3, Vec2, Vec3};

fn fixture_sky() -> EnvMap {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fixtures/envmaps/sky_lamps.exr"
    );
    let mut map = EnvMap::load(path, Vec3::ONE, 1.0, 0.0).expect("fixture sky");
    map.set_world_from_light(Mat3::from_rotation_y(120f32.to_radians()));
    map
}

fn uniform_direction(u: Vec2) -> Vec3 {
    let z = 1.0 - 2.0 * u.x;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let (s, c) = (std::f32::consts::TAU * u.y).sin_cos();
    Vec3::new(r * c, r * s, z)
}

/// A named case: the call for point `i`, returning something to sum.
type Case<'a> = (&'static str, Box<dyn Fn(usize) -> f32 + 'a>);

#[test]
#[ignore]
fn envmap_throughput() {
    let map = fixture_sky();
    let reps = env_usize("FRESCO_BENCH_REPS", 5);
    let n = env_usize("FRESCO_BENCH_POINTS", 1 << 22);
    let sampler = Sampler::new(7, 0, 0);
    let mut rng = Rng::new(3, 1);
    let sobol: Vec<Vec2> = (0..n).map(|i| sampler.get_2d(i as u32, 2)).collect();
    let random: Vec<Vec3> = (0..n).map(|_| uniform_direction(rng.next_vec2())).collect();
    // Pixel after pixel, as the renderer draws them: 64 points of each
    // pixel's own scrambled sequence.
    let pixels: Vec<Vec2> = (0..n)
        .map(|i| Sampler::new(7, 0, (i / 64) as u32).get_2d((i % 64) as u32, 2))
        .collect();

    let cases: [Case; 5] = [
        (
            "sample",
            Box::new(|i| map.sample(sobol[i]).map_or(0.0, |s| s.pdf)),
        ),
        (
            "sample_pixels",
            Box::new(|i| map.sample(pixels[i]).map_or(0.0, |s| s.pdf)),
        ),
        ("eval_and_pdf", Box::new(|i| map.eval_and_pdf(random[i]).1)),
        ("eval", Box::new(|i| map.eval(random[i]).x)),
        (
            "mixed",
            Box::new(|i| {
                let light = map.sample(pixels[i]).map_or(0.0, |s| s.pdf);
                light + map.eval_and_pdf(random[i]).1
            }),
        ),
    ];
    for (name, f) in &cases {
        let ns = best_ns(reps, n, f);
        println!("envmap bench: {name} {ns:.1} ns");
    }
    // the batched path, 64 points of a pixel at a time
    let mut out = vec![None; 64];
    let chunks: Vec<&[Vec2]> = pixels.chunks(64).collect();
    let ns = best_ns(reps, chunks.len(), |i| {
        map.sample_many(chunks[i], &mut out[..chunks[i].len()]);
        out.iter().map(|s| s.map_or(0.0, |s| s.pdf)).sum()
    }) / 64.0;
    println!("envmap bench: sample_many_pixels {ns:.1} ns");
    // the batched lookups, 64 random directions at a time
    let mut looked_up = vec![(Vec3::ZERO, 0.0); 64];
    let dirs: Vec<&[Vec3]> = random.chunks(64).collect();
    let ns = best_ns(reps, dirs.len(), |i| {
        map.eval_and_pdf_many(dirs[i], &mut looked_up[..dirs[i].len()]);
        looked_up.iter().map(|l| l.1).sum()
    }) / 64.0;
    println!("envmap bench: eval_and_pdf_many {ns:.1} ns");
    let mut radiance = vec![Vec3::ZERO; 64];
    let ns = best_ns(reps, dirs.len(), |i| {
        map.eval_many(dirs[i], &mut radiance[..dirs[i].len()]);
        radiance.iter().map(|l| l.x).sum()
    }) / 64.0;
    println!("envmap bench: eval_many {ns:.1} ns");
}
