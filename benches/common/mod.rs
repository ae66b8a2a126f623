//! What the micro-benchmarks share: their size from the environment and the
//! best-of-passes timing of a call.

use std::hint::black_box;
use std::time::Instant;

/// `name` from the environment as a count, or `default`.
pub fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Best nanoseconds per call of `f` over `reps` passes of `n` calls.
pub fn best_ns(reps: usize, n: usize, mut f: impl FnMut(usize) -> f32) -> f64 {
    (0..reps)
        .map(|_| {
            let start = Instant::now();
            let mut acc = 0.0f32;
            for i in 0..n {
                acc += f(i);
            }
            black_box(acc);
            start.elapsed().as_secs_f64() * 1e9 / n as f64
        })
        .fold(f64::INFINITY, f64::min)
}
