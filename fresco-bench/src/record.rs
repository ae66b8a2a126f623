//! What the bench measures, one record per run: [`BenchRun`] (a render of one
//! frame of one shot by one renderer at one budget, with its time, rays and
//! errors to the reference) and [`ThroughputRun`] (tracer rays per second).
//! Everything here is plain data that `bench.json` serializes as is; curves
//! and read-outs are derived from the records, never stored beside them.

use std::path::PathBuf;

use serde::Serialize;

use fresco::metrics::ImageError;

/// How much work a run was given.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Budget {
    /// Samples per pixel.
    Spp(u32),
    /// The sparse modes' spherical budget N_max per radiance point, as the
    /// `--quality` that gives it (q = N_max / 64, every budget with it).
    NMax(u32),
    /// The mode's own defaults (a mode without a samples-per-pixel knob).
    Default,
}

impl Budget {
    pub fn label(&self) -> String {
        match self {
            Budget::Spp(n) => n.to_string(),
            Budget::NMax(n) => format!("nmax {n}"),
            Budget::Default => "default".into(),
        }
    }

    /// For file names: `spp0016`, `nmax0064`, `default`.
    pub fn tag(&self) -> String {
        match self {
            Budget::Spp(n) => format!("spp{n:04}"),
            Budget::NMax(n) => format!("nmax{n:04}"),
            Budget::Default => "default".into(),
        }
    }
}

/// One render of one frame, timed over repeats, compared to the reference.
#[derive(Clone, Debug, Serialize)]
pub struct BenchRun {
    /// Shot name (`helico`, or `helico_mitsuba` for its Mitsuba comparison).
    pub shot: String,
    pub frame: i64,
    pub width: usize,
    pub height: usize,
    /// `fresco` or `mitsuba`.
    pub renderer: String,
    /// fresco's mode (`mis`, `adaptive`, `cached`, ...) or Mitsuba's integrator (`direct`).
    pub mode: String,
    /// Mitsuba variant (`scalar_rgb`, `llvm_ad_rgb`); `None` for fresco.
    pub variant: Option<String>,
    /// Mitsuba sampler (`multijitter`, `independent`); `None` for fresco.
    pub sampler: Option<String>,
    pub budget: Budget,
    /// Samples per pixel actually used where the renderer says (Mitsuba may round up).
    pub spp: Option<u32>,
    /// Median over the repeats of the seconds that count (see `bench.md`).
    pub seconds: f64,
    /// Every repeat's seconds.
    pub seconds_repeats: Vec<f64>,
    /// fresco: median of the whole `Renderer::render` call (scene evaluation
    /// and BVH commit included).
    pub seconds_total: Option<f64>,
    /// Rays traced (fresco counts them; Mitsuba does not report them).
    pub rays: Option<u64>,
    /// The frame the same renderer rendered, untimed, just before this one
    /// (`cached` in the Mitsuba comparison: its cache warm, as in a shot).
    pub after_frame: Option<i64>,
    /// Errors to the reference of the same shot, frame and resolution.
    pub error: ImageError,
    /// The rendered image.
    pub image: Option<PathBuf>,
    /// fresco's per-frame stats (shaded/reused pixels, cache, ... as modes add them).
    pub stats: Option<serde_json::Value>,
}

impl BenchRun {
    /// The name of the curve this run belongs to (one per mode or Mitsuba
    /// variant and sampler).
    pub fn curve(&self) -> String {
        match (&self.variant, &self.sampler) {
            (Some(v), Some(s)) => format!("mitsuba {v} {s}"),
            (Some(v), None) => format!("mitsuba {v}"),
            _ => self.mode.clone(),
        }
    }
}

/// Rays per second of one kind of query.
#[derive(Clone, Debug, Serialize)]
pub struct ThroughputRun {
    pub shot: String,
    pub frame: i64,
    /// `coherent primary`, `incoherent closest-hit`, `occlusion`.
    pub kind: String,
    pub threads: usize,
    /// Rays in one pass (the pass is repeated until the time floor is met).
    pub rays_per_pass: usize,
    pub rays: u64,
    pub seconds: f64,
    pub rays_per_second: f64,
}

/// A converged reference image.
#[derive(Clone, Debug, Serialize)]
pub struct ReferenceInfo {
    pub shot: String,
    pub frame: i64,
    pub width: usize,
    pub height: usize,
    pub spp: u32,
    pub seed: u32,
    /// Hex cache key (hash of the shot files, the parameters and the code version).
    pub key: String,
    pub path: PathBuf,
    /// Whether it was found in the cache (else rendered now).
    pub cached: bool,
    /// Seconds it took to render (when it was rendered: now or the first time).
    pub seconds: f64,
}

/// A curve: (seconds, error) points of one renderer configuration on one shot.
#[derive(Clone, Debug)]
pub struct Curve {
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

/// Groups runs of one shot and frame into curves (ordered as first seen),
/// each point `(seconds, metric(run))`, sorted by seconds.
pub fn curves(runs: &[&BenchRun], metric: impl Fn(&BenchRun) -> f64) -> Vec<Curve> {
    let mut out: Vec<Curve> = Vec::new();
    for r in runs {
        let label = r.curve();
        let point = (r.seconds, metric(r));
        match out.iter_mut().find(|c| c.label == label) {
            Some(c) => c.points.push(point),
            None => out.push(Curve {
                label,
                points: vec![point],
            }),
        }
    }
    for c in &mut out {
        c.points.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    out
}

/// What the measuring stages add to the report: the references they
/// rendered, their runs, and notes on what they skipped or how to read them.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Findings {
    pub references: Vec<ReferenceInfo>,
    pub runs: Vec<BenchRun>,
    pub notes: Vec<String>,
}

/// The errors read-outs are made for.
pub const METRICS: [(&str, fn(&BenchRun) -> f64); 3] = [
    ("RMSE", |r| r.error.rmse),
    ("display RMSE", |r| r.error.display_rmse),
    ("relMSE", |r| r.error.rel_mse),
];
