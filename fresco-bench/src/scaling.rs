//! Thread scaling of the integrators: one frame of each shot rendered with a
//! pool of one thread and with all the bench's threads, the same parameters
//! in both, timed as the ladders are (render stage, median of the repeats).
//! Each row has the frame's rays per second over all threads and per
//! thread, its speed-up over one thread, and whether its image is bit for
//! bit the one-thread image (renders must not depend on the thread count).

use serde::Serialize;

use fresco::render::{Mode, RenderParams, Renderer};
use fresco::scene::Scene;

use crate::record::Budget;
use crate::{format, median, run_params, BenchConfig, BenchError};

/// One frame rendered with one thread count.
#[derive(Clone, Debug, Serialize)]
pub struct ScalingRun {
    pub shot: String,
    pub frame: i64,
    pub mode: String,
    pub budget: String,
    pub threads: usize,
    /// Render stage, median of the repeats.
    pub seconds: f64,
    pub rays: u64,
    pub rays_per_second: f64,
    pub rays_per_thread_second: f64,
    /// One-thread seconds over these.
    pub speedup: f64,
    /// The image equals the one-thread image bit for bit.
    pub identical_to_one_thread: bool,
}

/// The runs the stage times: `mis` at 64 spp (the budget it races Mitsuba
/// at) and `adaptive` at its default quality.
fn budgets() -> [(Mode, Budget); 2] {
    [
        (Mode::Mis, Budget::Spp(64)),
        (Mode::Adaptive, Budget::NMax(64)),
    ]
}

/// The thread counts measured: 1 and all of the bench's, once each.
pub fn thread_counts(all: usize) -> Vec<usize> {
    let mut counts = vec![1, all.max(1)];
    counts.dedup();
    counts
}

/// Renders `frame` of `scene` for each budget and thread count.
pub fn measure(
    cfg: &BenchConfig,
    scene: &Scene,
    name: &str,
    frame: i64,
) -> Result<Vec<ScalingRun>, BenchError> {
    let mut out = Vec::new();
    for (mode, budget) in budgets() {
        let params = run_params(cfg, mode, budget);
        let mut one: Option<(f64, Vec<f32>)> = None;
        for threads in thread_counts(cfg.threads) {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .map_err(|e| BenchError(format!("thread pool of {threads}: {e}")))?;
            let (seconds, rays, rgb) = pool.install(|| timed(cfg, scene, &params, frame))?;
            let bits: Vec<f32> = rgb;
            let (one_seconds, identical) = match &one {
                None => (seconds, true),
                Some((s, b)) => (
                    *s,
                    b.len() == bits.len()
                        && b.iter().zip(&bits).all(|(a, c)| a.to_bits() == c.to_bits()),
                ),
            };
            if one.is_none() {
                one = Some((seconds, bits));
            }
            let run = ScalingRun {
                shot: name.to_string(),
                frame,
                mode: mode.name().to_string(),
                budget: budget.label(),
                threads,
                seconds,
                rays,
                rays_per_second: rays as f64 / seconds.max(1e-12),
                rays_per_thread_second: rays as f64 / seconds.max(1e-12) / threads as f64,
                speedup: one_seconds / seconds.max(1e-12),
                identical_to_one_thread: identical,
            };
            eprintln!(
                "bench: {name} frame {frame}: {} {} on {threads} thread(s): {} s, {} M rays/s ({} per thread), {:.2}x{}",
                run.mode,
                run.budget,
                format::sig(run.seconds, 4),
                format::sig(run.rays_per_second * 1e-6, 4),
                format::sig(run.rays_per_thread_second * 1e-6, 4),
                run.speedup,
                if identical { "" } else { ", IMAGE DIFFERS from one thread" }
            );
            out.push(run);
        }
    }
    Ok(out)
}

/// Median render seconds of the repeats, the rays and the image of the
/// first, in the current pool.
fn timed(
    cfg: &BenchConfig,
    scene: &Scene,
    params: &RenderParams,
    frame: i64,
) -> Result<(f64, u64, Vec<f32>), BenchError> {
    let mut seconds = Vec::new();
    let mut first = None;
    for _ in 0..cfg.repeats.max(1) {
        let mut renderer = Renderer::new(scene, params.clone())?;
        let rendered = renderer.render(frame)?;
        seconds.push(rendered.stats.seconds.render);
        if first.is_none() {
            let rgb: Vec<f32> = rendered.image.rgb.iter().flat_map(|p| *p).collect();
            first = Some((rendered.stats.rays_total, rgb));
        }
    }
    let (rays, rgb) = first.expect("at least one repeat");
    Ok((median(&seconds), rays, rgb))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_thread_and_all_once_each() {
        assert_eq!(thread_counts(2), vec![1, 2]);
        assert_eq!(thread_counts(1), vec![1]);
        assert_eq!(thread_counts(0), vec![1]);
        assert_eq!(thread_counts(8), vec![1, 8]);
    }
}
