//! Throughput of the BSDFs' sampling and evaluation, one thread, the way a
//! pixel sample calls them: `sample` of a scrambled Sobol point for a view
//! direction over the upper hemisphere, then `eval_and_pdf` of another
//! direction (the light sample's MIS term), and the same through
//! `Bsdf::at_view`, which finds what both need of the view once.
//!
//! A test with the default harness, ignored unless asked for:
//!
//! ```sh
//! cargo test --release --bench bsdf -- --ignored --nocapture
//! ```
//!
//! Prints `bsdf bench: MATERIAL CASE NS ns`, the best of
//! `FRESCO_BENCH_REPS` (default 5) passes of `FRESCO_BENCH_POINTS`
//! (default 2^20) calls.

mod common;

use common::{best_ns, env_usize};

use fresco::material::beckmann::Beckmann;
use fresco::material::lambert::Lambert;
use fresco::material::{Bsdf, ViewedBsdf};
use fresco::math::sampler::{Rng, Sampler};
use glam::{Vec2, Vec3};

/// Draws per `sample_many` call: a batch of `integrate::batch`.
const BATCH: usize = 64;

fn upper_hemisphere(u: Vec2) -> Vec3 {
    let z = u.x.max(1e-3);
    let r = (1.0 - z * z).max(0.0).sqrt();
    let (s, c) = (std::f32::consts::TAU * u.y).sin_cos();
    Vec3::new(r * c, r * s, z)
}

#[test]
#[ignore]
fn bsdf_throughput() {
    let reps = env_usize("FRESCO_BENCH_REPS", 5);
    let n = env_usize("FRESCO_BENCH_POINTS", 1 << 20);
    let sampler = Sampler::new(7, 0, 0);
    let mut rng = Rng::new(5, 2);
    let us: Vec<Vec2> = (0..n).map(|i| sampler.get_2d(i as u32, 3)).collect();
    let wos: Vec<Vec3> = (0..n).map(|_| upper_hemisphere(rng.next_vec2())).collect();
    let wis: Vec<Vec3> = (0..n).map(|_| upper_hemisphere(rng.next_vec2())).collect();
    let materials: [(&str, Bsdf); 3] = [
        ("beckmann_0.1", Beckmann::new(0.1, Vec3::splat(0.9)).into()),
        ("beckmann_0.3", Beckmann::new(0.3, Vec3::splat(0.9)).into()),
        ("lambert", Lambert::new(Vec3::splat(0.5)).into()),
    ];
    for (name, bsdf) in &materials {
        let sample = best_ns(reps, n, |i| {
            bsdf.sample(wos[i], us[i]).map_or(0.0, |s| s.pdf)
        });
        let eval = best_ns(reps, n, |i| bsdf.eval_and_pdf(wos[i], wis[i]).1);
        let viewed: Vec<_> = wos.iter().map(|wo| bsdf.at_view(*wo)).collect();
        let eval_viewed = best_ns(reps, n, |i| viewed[i].eval_and_pdf(wis[i]).1);
        let view = best_ns(reps, n, |i| bsdf.at_view(wos[i]).wo.z);
        // a batch's draws together, as `integrate::batch` makes them
        let mut out = [None; BATCH];
        let sample_many = best_ns(reps, n / BATCH, |b| {
            let lanes = b * BATCH..(b + 1) * BATCH;
            ViewedBsdf::sample_many(&viewed[lanes.clone()], &us[lanes], &mut out);
            out.iter().map(|s| s.map_or(0.0, |s| s.pdf)).sum()
        }) / BATCH as f64;
        let mut values = [(Vec3::ZERO, 0.0); BATCH];
        let eval_many = best_ns(reps, n / BATCH, |b| {
            let lanes = b * BATCH..(b + 1) * BATCH;
            ViewedBsdf::eval_and_pdf_many(&viewed[lanes.clone()], &wis[lanes], &mut values);
            values.iter().map(|v| v.1).sum()
        }) / BATCH as f64;
        println!("bsdf bench: {name} sample {sample:.1} ns");
        println!("bsdf bench: {name} sample_many {sample_many:.1} ns");
        println!("bsdf bench: {name} at_view {view:.1} ns");
        println!("bsdf bench: {name} eval_and_pdf at a view {eval_viewed:.1} ns");
        println!("bsdf bench: {name} eval_and_pdf_many at a view {eval_many:.1} ns");
        println!("bsdf bench: {name} eval_and_pdf {eval:.1} ns");
    }
}
