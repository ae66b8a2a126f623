//! Tracer throughput on a shot's frame, through the bulk API
//! ([`Tracer::intersect`] / [`Tracer::occluded`], one 16x16 tile = 256 rays
//! per call, as the renderer issues them):
//! - coherent primary rays: the camera's pixel-centre rays in 16x16 tile order;
//! - incoherent closest-hit rays: from each primary hit point, a uniformly
//!   random direction in the hemisphere of the geometric normal;
//! - occlusion rays: from each primary hit point towards a direction drawn
//!   from the environment's importance sampler (the integrator's shadow
//!   rays), redrawn up to 8 times to lie above the surface.
//!
//! Rays are built before timing. Each case runs whole passes over its rays
//! until `min_seconds` have elapsed, on one thread (a plain loop) and on all
//! threads of the current rayon pool (tiles in parallel).

use std::hint::black_box;
use std::time::Instant;

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use super::record::ThroughputRun;
use super::BenchError;
use fresco::camera::Camera;
use fresco::math::sampler::Rng;
use fresco::scene::{ChangeTracker, Scene};
use fresco::shading::tiles::TILE;
use fresco::shading::World;
use fresco::trace::{Hit, Query, Ray, Tracer};

const BATCH: usize = TILE * TILE;

/// Camera rays through pixel centres, tile by tile, scanline within a tile.
pub fn primary_rays(camera: &Camera, width: usize, height: usize) -> Vec<Ray> {
    let mut rays = Vec::with_capacity(width * height);
    for ty in (0..height).step_by(TILE) {
        for tx in (0..width).step_by(TILE) {
            for y in ty..(ty + TILE).min(height) {
                for x in tx..(tx + TILE).min(width) {
                    let cr = camera.ray(Vec2::new(x as f32 + 0.5, y as f32 + 0.5));
                    rays.push(Ray::segment(cr.origin, cr.dir, cr.tnear, cr.tfar));
                }
            }
        }
    }
    rays
}

fn uniform_sphere(u: Vec2) -> Vec3 {
    let z = 1.0 - 2.0 * u.x;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = std::f32::consts::TAU * u.y;
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// Rays per pass and seconds of whole passes until `min_seconds`.
fn time_passes(
    tracer: &Tracer,
    rays: &[Ray],
    query: Query,
    parallel: bool,
    min_seconds: f64,
) -> (u64, f64) {
    let pass = || match (query, parallel) {
        (Query::Closest, false) => {
            let mut hits = [None::<Hit>; BATCH];
            for chunk in rays.chunks(BATCH) {
                tracer.intersect(chunk, &mut hits[..chunk.len()]);
                black_box(&hits);
            }
        }
        (Query::Occlusion, false) => {
            let mut out = [false; BATCH];
            for chunk in rays.chunks(BATCH) {
                tracer.occluded(chunk, &mut out[..chunk.len()]);
                black_box(&out);
            }
        }
        (Query::Closest, true) => rays.par_chunks(BATCH).for_each(|chunk| {
            let mut hits = [None::<Hit>; BATCH];
            tracer.intersect(chunk, &mut hits[..chunk.len()]);
            black_box(&hits);
        }),
        (Query::Occlusion, true) => rays.par_chunks(BATCH).for_each(|chunk| {
            let mut out = [false; BATCH];
            tracer.occluded(chunk, &mut out[..chunk.len()]);
            black_box(&out);
        }),
    };
    pass(); // warm caches
    let start = Instant::now();
    let mut passes = 0u64;
    while passes == 0 || start.elapsed().as_secs_f64() < min_seconds {
        pass();
        passes += 1;
    }
    (passes * rays.len() as u64, start.elapsed().as_secs_f64())
}

/// Rays per second of the three kinds of query on `frame` of `scene`.
pub fn measure(
    scene: &Scene,
    name: &str,
    frame: i64,
    width: usize,
    height: usize,
    min_seconds: f64,
) -> Result<Vec<ThroughputRun>, BenchError> {
    let mut world = World::new(scene)?;
    let state = scene.at(frame as f64);
    let changes = ChangeTracker::new().observe(scene, &state);
    let camera = Camera::new(&state.camera, width, height);
    world.set_frame(state, &changes)?;
    let tracer = world.tracer();

    let primary = primary_rays(&camera, width, height);
    let mut hits = vec![None; primary.len()];
    tracer.intersect(&primary, &mut hits);
    let surfaces: Vec<_> = primary
        .iter()
        .zip(&hits)
        .filter_map(|(r, h)| h.map(|h| world.surface(&h, r)))
        .collect();

    let mut cases: Vec<(&str, Query, Vec<Ray>)> =
        vec![("coherent primary", Query::Closest, primary.clone())];
    if surfaces.is_empty() {
        eprintln!("bench: {name}: no primary ray hits anything: only primary rays measured");
    } else {
        // as many secondary rays as primary ones, cycling over the hit points
        let n = primary.len();
        let mut rng = Rng::new(0x7472_6163_65, 1);
        let incoherent: Vec<Ray> = (0..n)
            .map(|i| {
                let s = &surfaces[i % surfaces.len()];
                let mut d = uniform_sphere(rng.next_vec2());
                if d.dot(s.ng) < 0.0 {
                    d = -d;
                }
                s.spawn(d, f32::INFINITY)
            })
            .collect();
        let shadow: Vec<Ray> = (0..n)
            .map(|i| {
                let s = &surfaces[i % surfaces.len()];
                let mut d = s.ng;
                for _ in 0..8 {
                    if let Some(e) = world.env.sample(rng.next_vec2()) {
                        if e.wi.dot(s.ng) > 0.0 {
                            d = e.wi;
                            break;
                        }
                    }
                }
                s.spawn(d, f32::INFINITY)
            })
            .collect();
        cases.push(("incoherent closest-hit", Query::Closest, incoherent));
        cases.push(("occlusion", Query::Occlusion, shadow));
    }

    let all = rayon::current_num_threads();
    let mut out = Vec::new();
    for (kind, query, rays) in &cases {
        let thread_counts: Vec<usize> = if all > 1 { vec![1, all] } else { vec![1] };
        for threads in thread_counts {
            let (count, seconds) = time_passes(tracer, rays, *query, threads > 1, min_seconds);
            let run = ThroughputRun {
                shot: name.to_string(),
                frame,
                kind: kind.to_string(),
                threads,
                rays_per_pass: rays.len(),
                rays: count,
                seconds,
                rays_per_second: count as f64 / seconds.max(1e-12),
            };
            eprintln!(
                "bench: {name}: {kind}, {threads} thread(s): {:.2} M rays/s",
                run.rays_per_second * 1e-6
            );
            out.push(run);
        }
    }
    Ok(out)
}
