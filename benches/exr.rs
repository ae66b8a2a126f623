//! What writing a frame costs, by `--exr-compression` and `--aovs`: a
//! `cached` frame of helico (frame 2, 256x144 unless `FRESCO_BENCH_RES`
//! says otherwise, e.g. `640x360`) rendered once, then written with every
//! compression, with all of its AOVs and with none, on one thread.
//!
//! A test with the default harness, ignored unless asked for:
//!
//! ```sh
//! cargo test --release --bench exr -- --ignored --nocapture
//! ```
//!
//! Prints `exr bench: COMPRESSION AOVS MS ms CPU_MS cpu-ms BYTES bytes` per
//! case: the fastest of `FRESCO_BENCH_REPS` (default 7) writes, and the
//! process's CPU time over all of them per write (the `exr` crate
//! compresses blocks on threads of its own).

mod common;

use std::time::Instant;

use clap::ValueEnum;

use common::env_usize;
use fresco::output::exr::{write_frame_with, ExrCompression};
use fresco::render::stats::process_cpu_seconds;
use fresco::render::{Mode, RenderParams, Renderer};
use fresco::scene::Scene;

#[test]
#[ignore]
fn exr_write_cost() {
    let res = std::env::var("FRESCO_BENCH_RES").unwrap_or_else(|_| "256x144".into());
    let (w, h) = res
        .split_once('x')
        .and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)))
        .expect("FRESCO_BENCH_RES as WxH");
    let shot = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/shots/helico.usda");
    let scene = Scene::load(std::path::Path::new(shot)).expect("helico");
    let params = RenderParams::new(Mode::Cached, w, h);
    let mut renderer = Renderer::new(&scene, params).expect("renderer");
    renderer.render(1).expect("frame 1");
    let all = renderer.render(2).expect("frame 2").image;
    let mut beauty = all.clone();
    beauty.aovs.clear();
    let reps = env_usize("FRESCO_BENCH_REPS", 7);
    let dir = tempfile::tempdir().unwrap();
    for compression in ExrCompression::value_variants() {
        for (aovs, image) in [("all", &all), ("none", &beauty)] {
            let path = dir.path().join("f.exr");
            let cpu = process_cpu_seconds;
            let cpu_start = cpu().unwrap_or(0.0);
            let best = (0..reps)
                .map(|_| {
                    let start = Instant::now();
                    write_frame_with(&path, image, *compression).unwrap();
                    start.elapsed().as_secs_f64()
                })
                .fold(f64::INFINITY, f64::min);
            let cpu_per_write = (cpu().unwrap_or(0.0) - cpu_start) / reps as f64;
            let bytes = std::fs::metadata(&path).unwrap().len();
            println!(
                "exr bench: {compression:?} {aovs} {:.2} ms {:.2} cpu-ms {bytes} bytes",
                best * 1e3,
                cpu_per_write * 1e3
            );
        }
    }
}
