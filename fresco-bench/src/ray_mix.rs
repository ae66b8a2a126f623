//! The integrator's own rays through the bare tracer: one `mis` frame at the
//! race's 64 spp is rendered (timed, as the ladders are), rendered again with
//! the tracer's log on ([`fresco::trace::Tracer::start_log`]), and every
//! logged call is traced again as it was made (same rays, same call sizes,
//! same packets), with nothing else to do, on the same number of threads.
//! The ratio of the two rates is how far the frame is from tracing-bound:
//! 1.0 would mean the frame does nothing but trace; the target is
//! 1.5 at most. Closest-hit calls are the camera rays and the mirror
//! bounces, occlusion calls the shadow rays.
//!
//! The same frame is also rendered, and the same calls replayed, with every
//! prim placed by an Embree instance instead of the small ones baked
//! ([`Ablations::baked_prims`] off), in alternation with the baked runs, so
//! the machine's drift falls on both alike: what baking buys.

use std::time::Instant;

use rayon::prelude::*;
use serde::Serialize;

use fresco::render::{Ablations, Mode, Renderer};
use fresco::scene::Scene;
use fresco::trace::{Query, TracedCall, Tracer};

use crate::record::Budget;
use crate::{format, median, run_params, BenchConfig, BenchError};

/// The spp the frame is rendered at (the race's middle budget).
pub const SPP: u32 = 64;

/// One shot's frame: the integrator's rate and the replay's.
#[derive(Clone, Debug, Serialize)]
pub struct RayMixRun {
    pub shot: String,
    pub frame: i64,
    pub threads: usize,
    pub spp: u32,
    /// The frame's render stage (median of the repeats) and its rays.
    pub frame_seconds: f64,
    pub frame_rays: u64,
    /// Rays the logged render traced: closest-hit (camera and mirror) and
    /// occlusion (shadow), and the calls they came in.
    pub closest_rays: u64,
    pub occlusion_rays: u64,
    pub calls: usize,
    /// Seconds of one replay of every call (median of the passes).
    pub replay_seconds: f64,
    /// The same split by query, each replayed alone.
    pub closest_replay_seconds: f64,
    pub occlusion_replay_seconds: f64,
    /// The frame's render stage and the replay of every call with every prim
    /// an instance (medians, alternated with the baked runs above).
    pub instanced_frame_seconds: f64,
    pub instanced_replay_seconds: f64,
}

impl RayMixRun {
    /// The frame's rays per second per thread.
    pub fn frame_rays_per_thread_second(&self) -> f64 {
        self.frame_rays as f64 / self.frame_seconds.max(1e-12) / self.threads as f64
    }

    /// The replay's rays per second per thread.
    pub fn replay_rays_per_thread_second(&self) -> f64 {
        (self.closest_rays + self.occlusion_rays) as f64
            / self.replay_seconds.max(1e-12)
            / self.threads as f64
    }

    /// How many times the bare tracer's rate the frame's is below.
    pub fn ratio(&self) -> f64 {
        self.replay_rays_per_thread_second() / self.frame_rays_per_thread_second().max(1e-12)
    }
}

/// Renders and replays `frame` of `scene` (see the module doc).
pub fn measure(
    cfg: &BenchConfig,
    scene: &Scene,
    name: &str,
    frame: i64,
) -> Result<RayMixRun, BenchError> {
    let params = run_params(cfg, Mode::Mis, Budget::Spp(SPP));
    let mut renderer = Renderer::new(scene, params.clone())?;
    let instanced = Ablations {
        baked_prims: false,
        ..Ablations::default()
    };
    let mut instanced = Renderer::with_ablations(scene, params, instanced)?;
    // warm-up, then the timed renders (the frame's BVH stays built)
    renderer.render(frame)?;
    instanced.render(frame)?;
    let (mut seconds, mut instanced_seconds) = (Vec::new(), Vec::new());
    let mut frame_rays = 0;
    for _ in 0..cfg.repeats.max(1) {
        let rendered = renderer.render(frame)?;
        seconds.push(rendered.stats.seconds.render);
        frame_rays = rendered.stats.rays_total;
        instanced_seconds.push(instanced.render(frame)?.stats.seconds.render);
    }
    renderer.world_mut().tracer_mut().start_log();
    renderer.render(frame)?;
    let calls = renderer.world_mut().tracer_mut().take_log();
    let tracer = renderer.world().tracer();
    let rays = |q: Query| -> u64 {
        calls
            .iter()
            .filter(|c| c.query == q)
            .map(|c| c.rays.len() as u64)
            .sum()
    };
    let floor = cfg.throughput_seconds;
    let [replay, instanced_replay] =
        replay_alternated([tracer, instanced.world().tracer()], &calls, floor);
    let run = RayMixRun {
        shot: name.to_string(),
        frame,
        threads: rayon::current_num_threads(),
        spp: SPP,
        frame_seconds: median(&seconds),
        frame_rays,
        closest_rays: rays(Query::Closest),
        occlusion_rays: rays(Query::Occlusion),
        calls: calls.len(),
        replay_seconds: replay,
        closest_replay_seconds: replay_seconds(tracer, &calls, Some(Query::Closest), floor),
        occlusion_replay_seconds: replay_seconds(tracer, &calls, Some(Query::Occlusion), floor),
        instanced_frame_seconds: median(&instanced_seconds),
        instanced_replay_seconds: instanced_replay,
    };
    eprintln!(
        "bench: {name} frame {frame}: `mis` {SPP} spp traces {} M rays/s per thread, its own rays replayed {} M rays/s per thread ({:.2}x)",
        format::sig(run.frame_rays_per_thread_second() * 1e-6, 4),
        format::sig(run.replay_rays_per_thread_second() * 1e-6, 4),
        run.ratio()
    );
    eprintln!(
        "bench: {name} frame {frame}: baked / instanced prims: frame {} / {} s, replay {} / {} s",
        format::sig(run.frame_seconds, 4),
        format::sig(run.instanced_frame_seconds, 4),
        format::sig(run.replay_seconds, 4),
        format::sig(run.instanced_replay_seconds, 4),
    );
    Ok(run)
}

/// The median of the passes over `calls` (those of query `only`, or all;
/// all threads of the current pool, calls in parallel), repeated until
/// `floor` seconds have passed (at least three passes).
fn replay_seconds(tracer: &Tracer, calls: &[TracedCall], only: Option<Query>, floor: f64) -> f64 {
    let start = Instant::now();
    let mut passes = Vec::new();
    while passes.len() < 3 || start.elapsed().as_secs_f64() < floor {
        passes.push(replay_pass(tracer, calls, only));
    }
    median(&passes)
}

/// [`replay_seconds`] of every call through each of `tracers`, their passes
/// alternated.
fn replay_alternated(tracers: [&Tracer; 2], calls: &[TracedCall], floor: f64) -> [f64; 2] {
    let start = Instant::now();
    let mut passes = [Vec::new(), Vec::new()];
    while passes[0].len() < 3 || start.elapsed().as_secs_f64() < 2.0 * floor {
        for (t, p) in tracers.iter().zip(&mut passes) {
            p.push(replay_pass(t, calls, None));
        }
    }
    passes.map(|p| median(&p))
}

/// Seconds of one pass over `calls` (see [`replay_seconds`]).
fn replay_pass(tracer: &Tracer, calls: &[TracedCall], only: Option<Query>) -> f64 {
    let start = Instant::now();
    calls
        .par_iter()
        .filter(|c| only.is_none_or(|q| c.query == q))
        .for_each_init(
            || (Vec::new(), Vec::new()),
            |(hits, blocked), call| call.replay(tracer, hits, blocked),
        );
    start.elapsed().as_secs_f64()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The log holds every ray the frame counts (camera, mirror and shadow
    /// rays alike), so the replay traces the frame's whole ray mix, and
    /// logging changes nothing of the image.
    #[test]
    fn the_log_is_the_frames_rays() {
        let mut cfg = BenchConfig::preset(true);
        (cfg.width, cfg.height, cfg.repeats) = (48, 27, 1);
        cfg.throughput_seconds = 0.0;
        let shot = cfg
            .shots
            .iter()
            .find(|s| s.name == "car")
            .unwrap()
            .path
            .clone();
        let scene = Scene::load(&shot).unwrap();
        let mut renderer =
            Renderer::new(&scene, run_params(&cfg, Mode::Mis, Budget::Spp(4))).unwrap();
        let plain = renderer.render(1).unwrap();
        renderer.world_mut().tracer_mut().start_log();
        let logged = renderer.render(1).unwrap();
        let calls = renderer.world_mut().tracer_mut().take_log();
        let rays: u64 = calls.iter().map(|c| c.rays.len() as u64).sum();
        assert_eq!(rays, logged.stats.rays_total);
        assert!(calls.iter().any(|c| c.query == Query::Occlusion));
        assert!(calls.iter().any(|c| c.query == Query::Closest));
        let bits = |f: &fresco::render::RenderedFrame| -> Vec<u32> {
            f.image.rgb.iter().flatten().map(|v| v.to_bits()).collect()
        };
        assert_eq!(bits(&plain), bits(&logged));
        // logging stopped with the take
        renderer.render(1).unwrap();
        assert!(renderer.world_mut().tracer_mut().take_log().is_empty());

        let run = measure(&cfg, &scene, "car", 1).unwrap();
        assert_eq!(run.closest_rays + run.occlusion_rays, run.frame_rays);
        assert!(run.replay_seconds > 0.0 && run.ratio().is_finite());
        assert!(run.instanced_replay_seconds > 0.0 && run.instanced_frame_seconds > 0.0);
    }
}
