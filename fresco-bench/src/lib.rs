//! `fresco-bench`: run time against error, one reproducible suite, and the
//! Mitsuba 3 export it races against. Its own crate so that the renderer a
//! pipeline links carries neither the harness nor its plotting.
//!
//! For each shot (default `helico`, `car`, `killeroo` from `fixtures/shots/`)
//! and frame (default 1):
//! 1. a converged `mis` reference, rendered once and cached on disk
//!    (`cache`: key = hash of the shot's files, the parameters and the code version);
//! 2. tracer throughput on the first frame (`throughput`): coherent primary,
//!    incoherent closest-hit and occlusion rays, one thread and all threads;
//!    and the integrators' thread scaling there (`scaling`: `mis` and
//!    `adaptive` on one thread and all, rays per second per thread, whether
//!    the images agree bit for bit); and `mis`'s own rays replayed through
//!    the bare tracer (`ray_mix`: how far a frame is from tracing-bound);
//! 3. every mode that exists ([`Mode::value_variants`], so new modes join
//!    without edits): `mis` over the spp ladder, the sparse modes over their
//!    `--quality` (named by its N_max = 64 q); each run timed over repeats (median), its rays counted and its
//!    errors to the reference measured (`metrics::compare`);
//! 4. frame sequences (`sequence`): every mode over frames 1-24 (quick:
//!    1-8) with one renderer per run, so `cached` carries its cache; cumulative
//!    time at near-equal error, equal-error speed-ups, per-frame reuse and flicker;
//! 5. Mitsuba 3 on every shot (`mitsuba`): each shot's variant that both
//!    renderers shade alike (white metals, textures replaced by their
//!    fallback colour, mirror pixels masked), with its own reference, every
//!    fresco mode's ladder and Mitsuba's spp ladder;
//! 6. read-outs (equal error, equal time: `readout`; seconds to error
//!    thresholds against Mitsuba: `time_to_error`), plots (`plot`) and the
//!    report (`report`: `bench.json`, `bench.md`).
//!
//! Reproducibility: ladders use seed 0, references seed 7919, so a ladder
//! image is never a prefix of the reference's own samples (that would make
//! its error look smaller than it is). Every repeat of a run uses a fresh
//! [`Renderer`] (a mode that caches across frames must not see its own
//! previous render of the same frame).

pub mod cache;
pub mod cli;
pub mod format;
pub mod mitsuba;
pub mod plot;
pub mod race;
pub mod ray_mix;
pub mod readout;
pub mod record;
pub mod report;
pub mod scaling;
pub mod scene_export;
pub mod sequence;
pub mod throughput;
pub mod time_to_error;

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::ValueEnum;
use serde::Serialize;

use fresco::metrics::compare;
use fresco::output::exr;
use fresco::render::params::Quality;
use fresco::render::{Mode, RenderParams, Renderer};
use fresco::scene::Scene;
use record::{BenchRun, Budget, Findings};
use report::{ConfigSummary, Report};

/// Anything that stops the bench.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BenchError(pub String);

impl From<fresco::render::RenderError> for BenchError {
    fn from(e: fresco::render::RenderError) -> Self {
        BenchError(e.to_string())
    }
}

impl From<fresco::scene::SceneError> for BenchError {
    fn from(e: fresco::scene::SceneError) -> Self {
        BenchError(e.to_string())
    }
}

impl From<fresco::shading::WorldError> for BenchError {
    fn from(e: fresco::shading::WorldError) -> Self {
        BenchError(e.to_string())
    }
}

impl From<fresco::output::OutputError> for BenchError {
    fn from(e: fresco::output::OutputError) -> Self {
        BenchError(e.to_string())
    }
}

/// A shot to bench: its short name and its file.
#[derive(Clone, Debug, Serialize)]
pub struct ShotSpec {
    pub name: String,
    pub path: PathBuf,
}

/// Everything a bench run needs to know.
#[derive(Clone, Debug, Serialize)]
pub struct BenchConfig {
    pub quick: bool,
    pub out_dir: PathBuf,
    pub shots: Vec<ShotSpec>,
    pub width: usize,
    pub height: usize,
    pub frames: Vec<i64>,
    /// Threads of the rayon pool the bench runs in (and Mitsuba gets).
    pub threads: usize,
    pub repeats: usize,
    /// The `mis` spp ladder.
    pub ladder: Vec<u32>,
    pub reference_spp: u32,
    pub seed: u32,
    pub reference_seed: u32,
    pub mitsuba: bool,
    /// Mitsuba 3's spp ladder (its time-to-error curve on every shot).
    pub mitsuba_ladder: Vec<u32>,
    /// Every Mitsuba variant that loads (else only the first that does:
    /// `llvm_ad_rgb`, or `scalar_rgb` without it).
    pub mitsuba_all_variants: bool,
    /// The spp at which `mis` and Mitsuba are timed in alternation (empty:
    /// no race).
    pub race_spp: Vec<u32>,
    /// Rounds of the race at each spp.
    pub race_rounds: usize,
    /// Only the race: no references, ladders, throughput or sequences.
    pub race_only: bool,
    /// Only the engine's stages (throughput, scaling, ray mix) on each
    /// shot's first frame.
    pub engine_only: bool,
    /// The frame-sequence stage (`None`: skipped).
    pub sequence: Option<sequence::SequenceConfig>,
    /// Time floor of each throughput measurement.
    pub throughput_seconds: f64,
    /// Repository root (where `tools/` and the venvs are).
    pub root: PathBuf,
    /// The command line, as typed.
    pub command: String,
}

/// 1, 2, 4, ... up to `max` (included when it is a power of two).
pub fn spp_ladder(max: u32) -> Vec<u32> {
    let mut out = Vec::new();
    let mut n = 1u32;
    while n <= max.max(1) {
        out.push(n);
        match n.checked_mul(2) {
            Some(m) => n = m,
            None => break,
        }
    }
    out
}

/// Median (mean of the two middle values for an even count); 0 when empty.
pub fn median(values: &[f64]) -> f64 {
    let mut v: Vec<f64> = values.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => 0.0,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// The folder holding `tools/white_metals.py`: the working directory or an
/// ancestor of the running binary (`target/release/fresco`).
pub fn find_root() -> PathBuf {
    let is_root = |p: &Path| p.join("tools/white_metals.py").is_file();
    if let Ok(cwd) = std::env::current_dir() {
        if is_root(&cwd) {
            return cwd;
        }
    }
    if let Ok(exe) = std::env::current_exe() {
        for dir in exe.ancestors().skip(1) {
            if is_root(dir) {
                return dir.to_path_buf();
            }
        }
    }
    PathBuf::from(".")
}

/// `NAME` -> `ROOT/fixtures/shots/NAME.usda`; a path stays a path.
pub fn shot_spec(root: &Path, s: &str) -> ShotSpec {
    let p = Path::new(s);
    if p.extension().is_some() || s.contains('/') {
        let name = p
            .file_stem()
            .map_or(s.to_string(), |n| n.to_string_lossy().to_string());
        ShotSpec {
            name,
            path: p.to_path_buf(),
        }
    } else {
        ShotSpec {
            name: s.to_string(),
            path: root.join("fixtures/shots").join(format!("{s}.usda")),
        }
    }
}

impl BenchConfig {
    /// The quick (a few minutes on 2 cores) or full preset (an hour for
    /// the stills; the 24-frame sequences' references add more than an hour
    /// on 2 cores the first time, then come from the cache).
    pub fn preset(quick: bool) -> BenchConfig {
        let root = find_root();
        let reference_spp = if quick { 512 } else { 4096 };
        let shots = ["helico", "car", "killeroo"]
            .iter()
            .map(|s| shot_spec(&root, s))
            .collect();
        BenchConfig {
            quick,
            out_dir: PathBuf::from("out/bench"),
            shots,
            width: if quick { 160 } else { 320 },
            height: if quick { 90 } else { 180 },
            frames: vec![1],
            threads: rayon::current_num_threads(),
            repeats: if quick { 1 } else { 3 },
            ladder: spp_ladder(if quick { 64 } else { 256 }),
            reference_spp,
            seed: 0,
            reference_seed: 7919,
            mitsuba: true,
            mitsuba_ladder: if quick {
                vec![4, 16, 64, 256]
            } else {
                vec![4, 16, 64, 256, 1024]
            },
            mitsuba_all_variants: !quick,
            race_spp: if quick {
                vec![16, 64]
            } else {
                vec![16, 64, 256]
            },
            race_rounds: if quick { 3 } else { 5 },
            race_only: false,
            engine_only: false,
            sequence: Some(sequence::SequenceConfig::preset(quick, reference_spp)),
            throughput_seconds: if quick { 0.25 } else { 1.0 },
            root,
            command: String::new(),
        }
    }

    fn summary(&self) -> ConfigSummary {
        ConfigSummary {
            quick: self.quick,
            shots: self.shots.iter().map(|s| s.name.clone()).collect(),
            width: self.width,
            height: self.height,
            frames: self.frames.clone(),
            threads: self.threads,
            repeats: self.repeats,
            ladder: self.ladder.clone(),
            reference_spp: self.reference_spp,
            seed: self.seed,
            reference_seed: self.reference_seed,
            mitsuba: self.mitsuba,
            mitsuba_ladder: self.mitsuba_ladder.clone(),
        }
    }
}

/// `MODEL NAME, N cores` from /proc/cpuinfo.
pub fn machine_line() -> String {
    let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let model = info
        .lines()
        .find(|l| l.starts_with("model name"))
        .and_then(|l| l.split_once(':'))
        .map_or("unknown CPU".to_string(), |(_, v)| v.trim().to_string());
    let cores = info.lines().filter(|l| l.starts_with("processor")).count();
    let cores = if cores > 0 {
        cores
    } else {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    };
    format!("{model}, {cores} cores")
}

/// The cached reference of (shot, frame) at the bench's resolution.
pub fn reference_for(
    cfg: &BenchConfig,
    scene: &Scene,
    name: &str,
    frame: i64,
) -> Result<cache::Reference, BenchError> {
    reference_at(cfg, scene, name, frame, cfg.reference_spp)
}

/// The cached reference of (shot, frame) at the bench's resolution and
/// `spp` samples per pixel (the sequence stage may use fewer than the stills).
pub fn reference_at(
    cfg: &BenchConfig,
    scene: &Scene,
    name: &str,
    frame: i64,
    spp: u32,
) -> Result<cache::Reference, BenchError> {
    let params = RenderParams {
        mode: Mode::Mis,
        width: cfg.width,
        height: cfg.height,
        sampling: fresco::sampling::SamplingSettings {
            spp,
            seed: cfg.reference_seed,
            ..Default::default()
        },
        ..RenderParams::default()
    };
    eprintln!(
        "bench: {name} frame {frame}: reference (mis, {} spp, {}x{})",
        params.sampling.spp, params.width, params.height
    );
    let r = cache::reference(scene, name, frame, &params, &cfg.out_dir.join("refs"))?;
    eprintln!(
        "bench: {name} frame {frame}: reference {} ({} s) {}",
        if r.info.cached {
            "reused from the cache"
        } else {
            "rendered"
        },
        format::sig(r.info.seconds, 4),
        r.info.path.display()
    );
    Ok(r)
}

/// One timed run: `cfg.repeats` renders of `frame`, each with a fresh
/// renderer, which first renders `after_frame` untimed when given.
#[allow(clippy::too_many_arguments)]
fn render_run(
    cfg: &BenchConfig,
    scene: &Scene,
    name: &str,
    frame: i64,
    after_frame: Option<i64>,
    params: RenderParams,
    budget: Budget,
    reference: &cache::Reference,
    mask: Option<&[bool]>,
) -> Result<BenchRun, BenchError> {
    let mode = params.mode.name().to_string();
    let mut seconds = Vec::new();
    let mut totals = Vec::new();
    let mut first = None;
    for _ in 0..cfg.repeats.max(1) {
        let mut renderer = Renderer::new(scene, params.clone())?;
        if let Some(before) = after_frame {
            renderer.render(before)?;
        }
        let rendered = renderer.render(frame)?;
        seconds.push(rendered.stats.seconds.render);
        totals.push(rendered.stats.seconds.total);
        if first.is_none() {
            first = Some(rendered);
        }
    }
    let rendered = first.expect("at least one repeat");
    let error = compare(&rendered.image.rgb, &reference.rgb, mask);
    let image = cfg
        .out_dir
        .join("images")
        .join(format!("{name}_f{frame}_{mode}_{}.exr", budget.tag()));
    exr::write_frame(&image, &rendered.image)?;
    let run = BenchRun {
        shot: name.to_string(),
        frame,
        width: params.width,
        height: params.height,
        renderer: "fresco".into(),
        mode: mode.clone(),
        variant: None,
        sampler: None,
        budget,
        spp: Some(rendered.stats.spp),
        seconds: median(&seconds),
        seconds_repeats: seconds,
        seconds_total: Some(median(&totals)),
        rays: Some(rendered.stats.rays_total),
        after_frame,
        error,
        image: Some(image),
        stats: serde_json::to_value(&rendered.stats).ok(),
    };
    eprintln!(
        "bench: {name} frame {frame}{}: {mode} {}: {} s, {} rays, RMSE {}, display RMSE {}, relMSE {}",
        after_frame.map_or(String::new(), |f| format!(" (after frame {f})")),
        budget.label(),
        format::sig(run.seconds, 4),
        format::fmt_count(rendered.stats.rays_total),
        format::sig(error.rmse, 4),
        format::sig(error.display_rmse, 4),
        format::sig(error.rel_mse, 4)
    );
    Ok(run)
}

/// The parameters of a `mode` run at `budget`: the bench's resolution and
/// ladder seed; a sparse budget N_max = n is the `--quality` whose N_max it
/// is (q = n / 64), so every budget setting moves with it as it does for a
/// user; every other parameter at its default.
pub fn run_params(cfg: &BenchConfig, mode: Mode, budget: Budget) -> RenderParams {
    let mut p = RenderParams::new(mode, cfg.width, cfg.height);
    match budget {
        Budget::Spp(n) => p.sampling.spp = n,
        Budget::NMax(n) => {
            // N_max = 64 q, q in [1/8, 64]
            let q = Quality::new(n.clamp(8, 4096) as f32 / 64.0)
                .expect("N_max clamped into the quality range");
            p = p.at_quality(q);
        }
        Budget::Default => {}
    }
    p.sampling.seed = cfg.seed;
    p
}

/// The runs of every mode in `modes` on one frame: `mis` over the spp
/// ladder, the sparse modes over their quality. With `cache_after`,
/// `cached` renders that frame first (untimed), so that the frame timed
/// starts from a warm cache.
#[allow(clippy::too_many_arguments)]
pub fn mode_runs(
    cfg: &BenchConfig,
    scene: &Scene,
    name: &str,
    frame: i64,
    cache_after: Option<i64>,
    reference: &cache::Reference,
    mask: Option<&[bool]>,
    modes: &[Mode],
) -> Result<Vec<BenchRun>, BenchError> {
    let mut out = Vec::new();
    for &mode in modes {
        // mis over samples per pixel; the sparse modes over their quality
        // (named by its N_max)
        let budgets: Vec<Budget> = if mode == Mode::Mis {
            cfg.ladder.iter().map(|&n| Budget::Spp(n)).collect()
        } else {
            cfg.ladder
                .iter()
                .filter(|&&n| n >= 4)
                .map(|&n| Budget::NMax(2 * n))
                .collect()
        };
        for budget in budgets {
            let params = run_params(cfg, mode, budget);
            let after = cache_after.filter(|_| mode == Mode::Cached);
            out.push(render_run(
                cfg, scene, name, frame, after, params, budget, reference, mask,
            )?);
        }
    }
    Ok(out)
}

/// Runs the whole bench (inside the caller's rayon pool) and writes its
/// outputs into `cfg.out_dir`.
pub fn run(cfg: &BenchConfig) -> Result<Report, BenchError> {
    let start = Instant::now();
    std::fs::create_dir_all(&cfg.out_dir)
        .map_err(|e| BenchError(format!("{}: cannot create: {e}", cfg.out_dir.display())))?;
    eprintln!(
        "bench: {} preset, {}x{}, ladder {:?} spp, reference {} spp, {} repeat(s), {} thread(s) -> {}",
        if cfg.quick { "quick" } else { "full" },
        cfg.width,
        cfg.height,
        cfg.ladder,
        cfg.reference_spp,
        cfg.repeats,
        cfg.threads,
        cfg.out_dir.display()
    );
    let mut report = Report {
        machine: machine_line(),
        command: cfg.command.clone(),
        code_version: cache::code_version(),
        config: cfg.summary(),
        wall_seconds: 0.0,
        throughput: Vec::new(),
        scaling: Vec::new(),
        ray_mix: Vec::new(),
        findings: Findings::default(),
        readouts: Vec::new(),
        time_to_error: Vec::new(),
        equal_spp: Vec::new(),
        mitsuba: None,
        sequence: None,
        plots: Vec::new(),
    };
    let modes = Mode::value_variants();
    let stills: &[ShotSpec] = if cfg.race_only { &[] } else { &cfg.shots };
    for shot in stills {
        eprintln!("bench: {}: loading {}", shot.name, shot.path.display());
        let scene = Scene::load(&shot.path)?;
        for (i, &frame) in cfg.frames.iter().enumerate() {
            if cfg.engine_only && i > 0 {
                break;
            }
            let reference = if cfg.engine_only {
                None
            } else {
                let reference = reference_for(cfg, &scene, &shot.name, frame)?;
                report.findings.references.push(reference.info.clone());
                Some(reference)
            };
            if i == 0 {
                report.throughput.extend(throughput::measure(
                    &scene,
                    &shot.name,
                    frame,
                    cfg.width,
                    cfg.height,
                    cfg.throughput_seconds,
                )?);
                report
                    .scaling
                    .extend(scaling::measure(cfg, &scene, &shot.name, frame)?);
                report
                    .ray_mix
                    .push(ray_mix::measure(cfg, &scene, &shot.name, frame)?);
            }
            if let Some(reference) = &reference {
                let runs = mode_runs(cfg, &scene, &shot.name, frame, None, reference, None, modes)?;
                report.findings.runs.extend(runs);
            }
        }
    }
    for &mode in modes.iter().filter(|_| !cfg.engine_only) {
        if mode != Mode::Mis {
            report.findings.notes.push(format!(
                "mode `{}` runs over --quality q = N_max / 64 (N_max twice each ladder spp from 4 up; every budget setting follows q, every other parameter at its default)",
                mode.name()
            ));
        }
    }
    if !cfg.race_only {
        report.sequence = sequence::stage(cfg, &mut report.findings)?;
    }
    if cfg.mitsuba {
        let notes_before = report.findings.notes.len();
        report.mitsuba = mitsuba::stage(cfg, &mut report.findings)?;
        let raced = report
            .mitsuba
            .as_ref()
            .is_some_and(|m| m.shots.iter().any(|s| !s.race.is_empty()));
        if cfg.race_only && !raced {
            return Err(BenchError(format!(
                "--race-only: no shot could be raced: {}",
                report.findings.notes[notes_before..].join("; ")
            )));
        }
    } else {
        let why = if cfg.engine_only {
            "--engine-only"
        } else {
            "--no-mitsuba"
        };
        report
            .findings
            .notes
            .push(format!("Mitsuba curves skipped: {why}"));
    }
    report.findings.notes.push(format!(
        "errors include the reference's own noise: at ladder spp n against a reference of {} spp the measured MSE is about (1 + n/{}) times the true one",
        cfg.reference_spp, cfg.reference_spp
    ));
    report.derive(&cfg.out_dir)?;
    report.wall_seconds = start.elapsed().as_secs_f64();
    report.write(&cfg.out_dir)?;
    eprintln!(
        "bench: done in {} s: {} and {}",
        format::sig(report.wall_seconds, 4),
        cfg.out_dir.join("bench.md").display(),
        cfg.out_dir.join("bench.json").display()
    );
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ladder_and_median() {
        assert_eq!(spp_ladder(64), vec![1, 2, 4, 8, 16, 32, 64]);
        assert_eq!(spp_ladder(100), vec![1, 2, 4, 8, 16, 32, 64]);
        assert_eq!(spp_ladder(0), vec![1]);
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert_eq!(median(&[]), 0.0);
    }

    #[test]
    fn shot_names_and_paths() {
        let s = shot_spec(Path::new("/repo"), "helico");
        assert_eq!(s.path, Path::new("/repo/fixtures/shots/helico.usda"));
        let s = shot_spec(Path::new("/repo"), "other/dir/car.usda");
        assert_eq!(
            (s.name.as_str(), s.path.as_path()),
            ("car", Path::new("other/dir/car.usda"))
        );
    }
}
