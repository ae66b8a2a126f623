//! `fresco render SHOT`: frames to EXR (+ AOVs), PNG previews, per-frame stats
//! JSON beside each EXR, and a shot summary.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use serde::Serialize;

use super::fail;
use super::frames::frame_path;
use super::outputs::{preview_path, stats_path, summary_path};
use super::writer::{with_writer, FrameFiles};
use crate::cache::{CacheSettings, OcclusionTest};
use crate::integrate::point::PointSettings;
use crate::output::exr::ExrCompression;
use crate::output::write_text;
use crate::reconstruct::FilterSettings;
use crate::render::params::Quality;
use crate::render::refine::RefineSettings;
use crate::render::{FrameStats, Mode, RenderParams, Renderer};
use crate::sampling::SamplingSettings;
use crate::scene::Scene;

#[derive(clap::Args)]
pub struct RenderArgs {
    /// A `.usd/.usda/.usdc/.usdz` stage or a scene JSON.
    pub shot: PathBuf,
    #[arg(long, value_enum, default_value = "cached")]
    pub mode: Mode,
    /// Samples per pixel (`mis`), and the sparse modes' sub-pixel rays per
    /// environment, texture and boundary pixel (default from --quality, 16
    /// at 1).
    #[arg(long)]
    pub spp: Option<u32>,
    /// Frames: `1-24`, `1-24x2`, `12`, `1,5,9` (default: the stage's range).
    #[arg(long)]
    pub frames: Option<String>,
    /// USD stages: what the exporter would warn about (unsupported lights,
    /// subdivision surfaces, emission, an open camera shutter) is an error (exit 2).
    #[arg(long)]
    pub strict: bool,
    /// Resolution WIDTHxHEIGHT (default: the stage's UsdRenderSettings
    /// `resolution`, else 640x360).
    #[arg(long)]
    pub res: Option<String>,
    /// The camera prim to render (default: the render settings' `camera`,
    /// else the stage's first camera).
    #[arg(long, value_name = "PATH")]
    pub camera: Option<String>,
    /// Output EXR pattern; `####` or `$F4` is the zero-padded frame number.
    #[arg(short, long)]
    pub output: Option<String>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    #[arg(long, default_value_t = 0)]
    pub seed: u32,
    /// No progress bar and no per-frame lines.
    #[arg(long)]
    pub quiet: bool,
    /// Skip the PNG previews.
    #[arg(long)]
    pub no_preview: bool,
    /// AOVs written beside the beauty: `all` (every AOV of the mode),
    /// `none`, or names such as `Z,N,objectId` (`mis`: Z, N, objectId; the
    /// sparse modes add density, B_S, spp, shaded; `cached` discard).
    #[arg(long, default_value = "all", value_name = "LIST")]
    pub aovs: String,
    /// The EXRs' lossless compression (ZIP is what most renderers write;
    /// RLE takes a fraction of its CPU for larger files).
    #[arg(long, value_enum, default_value_t = ExrCompression::Zip)]
    pub exr_compression: ExrCompression,
    /// Maximum reconstruction radius f_max (pixels); B_min = 1 / (2 f_max).
    #[arg(long, default_value_t = FilterSettings::default().f_max)]
    pub fmax: f32,
    /// Quality q: every budget flag's default moves with it (--spp 16 q,
    /// --nmax 64 q, --nmin 8 q, --refine-tolerance 0.02 / q, 0.02 / q^1.5
    /// above 1, --refine-max min(1, 0.3 q)); each doubling about doubles
    /// the shading work.
    #[arg(long, default_value_t = Quality::default().0)]
    pub quality: f32,
    /// Spherical sampling budget N_max (MIS pairs per radiance point;
    /// default from --quality, 64 at 1).
    #[arg(long)]
    pub nmax: Option<u32>,
    /// Floor on the spherical sample count per radiance point (default from
    /// --quality, 8 at 1).
    #[arg(long)]
    pub nmin: Option<u32>,
    /// Stride of the initial uniform radiance points (density 1 / stride^2).
    #[arg(long, default_value_t = SamplingSettings::default().init_stride)]
    pub init_stride: usize,
    /// A posteriori refinement: a pixel whose point the filter's
    /// leave-one-out value misses by more than this relative squared error
    /// gets a point of its own, and so do its neighbours while they fail
    /// too (0: off; default from --quality, 0.02 at 1).
    #[arg(long)]
    pub refine_tolerance: Option<f32>,
    /// At most this fraction of the shadeable pixels is refined per frame
    /// (default from --quality, 0.3 at 1).
    #[arg(long)]
    pub refine_max: Option<f32>,
    /// Occluder motion model for the temporal bandwidth: `rigid` (v + omega x r) or the paper's `linear`.
    #[arg(long, value_enum, default_value = "rigid")]
    pub motion: crate::integrate::point::MotionModel,
    /// Per-frame bounds to assert (reuse ratio, shaded fraction, non-finite
    /// pixels): exit 1 naming every frame that violates them. See `fresco::cli::expect`.
    #[arg(long)]
    pub expect: Option<PathBuf>,
    /// Render (but do not write) this many frames before the first one, to
    /// prime the cache so a chunk of a shot matches an uninterrupted render.
    #[arg(long, default_value_t = 0)]
    pub warmup: i64,
    /// Skip frames whose EXR and stats JSON both exist (picking up an
    /// interrupted render). In `cached` mode they are still rendered, not
    /// written, so the cache is warm for the frames that are missing.
    #[arg(long)]
    pub resume: bool,
    /// Disable the cache's lifespan test (B_t): the ghosting comparison of the paper's Figure 10.
    #[arg(long)]
    pub no_temporal: bool,
    /// Disable the key-light and lamp probes (beyond the paper): reused
    /// entries are no longer dropped when something moves in front of the
    /// light they saw or of the environment's lamps.
    #[arg(long)]
    pub no_key_light: bool,
    /// `cached`: shade every cell's initial point, as the paper does, also
    /// where the cell already holds two valid cache entries on the same
    /// surface (by default such a cell's statistics come from the entries).
    #[arg(long)]
    pub initial_everywhere: bool,
    /// `cached`: how reused entries are tested for occluders that moved:
    /// `probe` (beyond the paper) traces each entry's few fixed probe
    /// directions again; `ratio` is the paper's occlusion-ratio test
    /// against the frame's initial points.
    #[arg(long, value_enum, default_value_t = OcclusionTest::Probe)]
    pub occlusion_test: OcclusionTest,
    /// `cached`: directions of a glossy entry's visibility probe drawn from
    /// its BSDF (default: the quality's, 4 q within [4, 12]).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=crate::integrate::point::MAX_PROBE_BSDF_DIRECTIONS as i64))]
    pub probe_directions: Option<u32>,
    /// `cached`: the most memory the cache's entries may take (MiB); past
    /// it the oldest entries are evicted first.
    #[arg(long, default_value_t = crate::cache::DEFAULT_BUDGET_MB as u64, value_parser = clap::value_parser!(u64).range(1..=1 << 20))]
    pub cache_mb: u64,
    /// Sparse modes: boundary pixels show their centre's surface only
    /// instead of the mean of their sub-pixel rays (for comparisons).
    #[arg(long)]
    pub no_coverage: bool,
    /// Exit 0 even when a frame had non-finite pixels (zeroed in the output);
    /// without it such a frame makes the render exit 1.
    #[arg(long)]
    pub allow_nonfinite: bool,
    /// Exposure (stops) of the PNG previews.
    #[arg(long, default_value_t = 0.0)]
    pub preview_exposure: f32,
    /// Where the shot summary goes (default: beside the frames,
    /// `NAME.summary.json`); the chunks of a farm render each get their own.
    #[arg(long)]
    pub summary: Option<PathBuf>,
}

/// The resolution without `--res`: no render settings, no other.
pub const DEFAULT_RESOLUTION: (usize, usize) = (640, 360);

/// `--res` if given, else the scene's render settings, else [`DEFAULT_RESOLUTION`].
pub fn resolution(res: Option<&str>, scene: &Scene) -> Result<(usize, usize), String> {
    match (res, &scene.render_settings) {
        (Some(s), _) => parse_resolution(s),
        (None, Some(settings)) => Ok(settings.resolution),
        (None, None) => Ok(DEFAULT_RESOLUTION),
    }
}

pub fn parse_resolution(s: &str) -> Result<(usize, usize), String> {
    let (w, h) = s
        .split_once('x')
        .ok_or_else(|| format!("--res '{s}': expected WIDTHxHEIGHT"))?;
    let parse = |v: &str| {
        v.parse::<usize>()
            .ok()
            .filter(|&n| n > 0 && n <= crate::scene::MAX_RESOLUTION)
    };
    match (parse(w), parse(h)) {
        (Some(w), Some(h)) => Ok((w, h)),
        _ => Err(format!(
            "--res '{s}': width and height must be whole numbers in 1..32768"
        )),
    }
}

#[derive(Serialize)]
struct Summary<'a> {
    shot: String,
    params: &'a RenderParams,
    frames: usize,
    seconds_total: f64,
    seconds_per_frame: f64,
    rays_total: u64,
    /// Frames `--resume` found already written and did not write again
    /// (absent from `per_frame`).
    frames_skipped: &'a [i64],
    /// The scene's export warnings, by prim path and field.
    warnings: &'a [crate::scene::SceneWarning],
    per_frame: &'a [FrameStats],
}

pub fn run(args: RenderArgs) -> ExitCode {
    if let Some(Err(e)) = args.res.as_deref().map(parse_resolution) {
        return fail(e);
    }
    let scene = match super::load_shot(&args.shot, args.strict, args.camera.as_deref()) {
        Ok(s) => s,
        Err(e) => return fail(e),
    };
    let (width, height) = match resolution(args.res.as_deref(), &scene) {
        Ok(r) => r,
        Err(e) => return fail(e),
    };
    let frames = match super::frames::requested(args.frames.as_deref(), &scene) {
        Ok(f) => f,
        Err(e) => return fail(e),
    };
    let quality = match Quality::new(args.quality) {
        Ok(q) => q,
        Err(e) => return fail(e),
    };
    let spp = args.spp.unwrap_or(quality.spp());
    if let Err(e) = super::limits::check(&super::limits::RenderRequest {
        width,
        height,
        spp,
        threads: args.threads,
        warmup: args.warmup,
        frames: &frames,
    }) {
        return fail(e);
    }
    let frames: Vec<i64> = frames.iter().collect();
    let pattern = args.output.clone().unwrap_or_else(|| {
        let stem = args
            .shot
            .file_stem()
            .map_or("shot".into(), |s| s.to_string_lossy().to_string());
        format!("out/{stem}.####.exr")
    });
    if frames.len() > 1 && frame_path(&pattern, 1) == frame_path(&pattern, 2) {
        return fail(format!(
            "-o '{pattern}': several frames need a #### or $F4 frame token"
        ));
    }
    let aovs = match super::outputs::aov_selection(&args.aovs, args.mode) {
        Ok(aovs) => aovs,
        Err(e) => return fail(e),
    };
    let inputs = super::outputs::input_files(&scene, args.expect.as_deref());
    if let Err(e) = super::outputs::check(&pattern, &frames, !args.no_preview, &inputs) {
        return fail(e);
    }
    let params = RenderParams {
        quality,
        sampling: SamplingSettings {
            spp,
            seed: args.seed,
            init_stride: args.init_stride,
            coverage: !args.no_coverage,
        },
        points: PointSettings {
            n_max: args.nmax.unwrap_or(quality.points().n_max),
            n_min: args.nmin.unwrap_or(quality.points().n_min),
            motion: args.motion,
        },
        filter: FilterSettings {
            f_max: args.fmax,
            ..FilterSettings::default()
        },
        cache: CacheSettings {
            temporal: !args.no_temporal,
            key_light: !args.no_key_light,
            answer_initial: !args.initial_everywhere,
            occlusion_test: args.occlusion_test,
            probe_bsdf_directions: args
                .probe_directions
                .unwrap_or(quality.probe_bsdf_directions()),
            budget_bytes: (args.cache_mb as usize) << 20,
            ..CacheSettings::default()
        },
        refine: RefineSettings {
            tolerance: args.refine_tolerance.unwrap_or(quality.refine().tolerance),
            max_fraction: args.refine_max.unwrap_or(quality.refine().max_fraction),
        },
        ..RenderParams::new(args.mode, width, height)
    };
    let pool = match rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.unwrap_or(0))
        .build()
    {
        Ok(p) => p,
        Err(e) => return fail(format!("--threads: {e}")),
    };
    pool.install(|| render_frames(&scene, params, &frames, &pattern, aovs.as_deref(), &args))
}

/// Renders `frames` and writes them to `pattern`, each EXR with the AOVs
/// `aovs` (None: all of them).
fn render_frames(
    scene: &Scene,
    params: RenderParams,
    frames: &[i64],
    pattern: &str,
    aovs: Option<&[String]>,
    args: &RenderArgs,
) -> ExitCode {
    let start = Instant::now();
    let load_expect = |path| super::expect::Expect::load_for(path, params.mode);
    let expect = match args.expect.as_deref().map(load_expect) {
        Some(Ok(e)) => Some(e),
        Some(Err(e)) => return fail(format!("--expect: {e}")),
        None => None,
    };
    let mut renderer = match Renderer::new(scene, params) {
        Ok(r) => r,
        Err(e) => return fail(e),
    };
    // --resume: a frame is finished when its stats JSON (written last) and
    // its EXR read back as this command writes them (`super::resume`). The cache carries state from frame to frame, so in
    // `cached` mode a finished frame is rendered again, not written, while a
    // later frame still has to be written: those then see the cache an
    // uninterrupted render gives them. The other modes skip it outright.
    super::resume::remove_stale_temporaries(pattern, frames);
    let finished: Vec<bool> = frames
        .iter()
        .map(|&f| {
            let exr_path = PathBuf::from(frame_path(pattern, f));
            args.resume && super::resume::is_finished(&exr_path, f, &renderer.params, aovs)
        })
        .collect();
    let last_missing = finished.iter().rposition(|done| !done);
    let cached = renderer.params.mode == Mode::Cached;
    let warms_cache = |k: usize| cached && last_missing.is_some_and(|last| k < last);
    let rerendered = (0..frames.len())
        .filter(|&k| finished[k] && warms_cache(k))
        .count();
    if let (Some(&first), Some(_)) = (frames.first(), last_missing) {
        for f in first - args.warmup.max(0)..first {
            if let Err(e) = renderer.render(f) {
                return fail(format!("warm-up frame {f}: {e}"));
            }
        }
    }
    let mut violations = Vec::new();
    let bar = if args.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(frames.len() as u64)
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:30} {pos}/{len} frames  {elapsed_precise} (eta {eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut all_stats = Vec::with_capacity(frames.len());
    let mut skipped = Vec::new();
    // the frame loop renders; the writer writes each frame's files while
    // the next one renders (`super::writer`)
    let (rendered, written) = with_writer(&bar, |writer| -> Result<(), String> {
        for (k, &f) in frames.iter().enumerate() {
            if finished[k] && !warms_cache(k) {
                skipped.push(f);
                bar.inc(1);
                continue;
            }
            let rendered = renderer.render(f).map_err(|e| format!("frame {f}: {e}"))?;
            if finished[k] {
                skipped.push(f);
                bar.inc(1);
                continue;
            }
            let exr_path = PathBuf::from(frame_path(pattern, f));
            let record = super::resume::StatsRecord::new(&rendered.stats, &renderer.params);
            let stats = (stats_path(&exr_path), json_text(&record)?);
            let s = &rendered.stats;
            let line = (!args.quiet).then(|| {
                format!(
                    "frame {f}: {:.3} s, {:.2} M rays ({:.2} M rays/s) -> {}",
                    s.seconds.total,
                    s.rays_total as f64 * 1e-6,
                    s.rays_per_second * 1e-6,
                    exr_path.display()
                )
            });
            let nonfinite = super::expect::Expect::nonfinite(s, args.allow_nonfinite);
            violations.extend(nonfinite.map(|v| format!("frame {f}: {v}")));
            if let Some(e) = &expect {
                for v in e.check(s) {
                    violations.push(format!("frame {f}: {v}"));
                }
            }
            let mut image = rendered.image;
            if let Some(keep) = aovs {
                image.aovs.retain(|a| keep.contains(&a.name));
            }
            let files = FrameFiles {
                preview: (!args.no_preview)
                    .then(|| (preview_path(&exr_path), args.preview_exposure)),
                exr: exr_path,
                image,
                compression: args.exr_compression,
                stats,
                line,
            };
            all_stats.push(rendered.stats);
            if !writer.write(files) {
                break;
            }
        }
        Ok(())
    });
    if let Err(e) = written {
        return fail(e);
    }
    if let Err(e) = rendered {
        return fail(e);
    }
    bar.finish_and_clear();
    if args.resume {
        let how = if rerendered > 0 {
            format!(" ({rerendered} rendered again to warm the cache, not written)")
        } else {
            String::new()
        };
        println!(
            "resume: {} of {} frames already written, skipped{how}",
            skipped.len(),
            frames.len()
        );
    }
    let total = start.elapsed().as_secs_f64();
    let summary = Summary {
        shot: scene.source.display().to_string(),
        params: &renderer.params,
        frames: all_stats.len(),
        seconds_total: total,
        seconds_per_frame: total / all_stats.len().max(1) as f64,
        rays_total: all_stats.iter().map(|s| s.rays_total).sum(),
        frames_skipped: &skipped,
        warnings: &scene.warnings,
        per_frame: &all_stats,
    };
    let summary_file = args
        .summary
        .clone()
        .unwrap_or_else(|| summary_path(pattern));
    if let Err(e) = write_json(&summary_file, &summary) {
        return fail(e);
    }
    if !violations.is_empty() {
        for v in &violations {
            eprintln!("fresco: expectation failed: {v}");
        }
        return ExitCode::from(1);
    }
    ExitCode::SUCCESS
}

pub fn write_json(path: &Path, value: &impl Serialize) -> Result<(), crate::output::OutputError> {
    match json_text(value) {
        Ok(text) => write_text(path, &text),
        Err(message) => Err(crate::output::OutputError::Write {
            path: path.to_path_buf(),
            message,
        }),
    }
}

/// A JSON file's text: pretty-printed, with a final newline.
fn json_text(value: &impl Serialize) -> Result<String, String> {
    serde_json::to_string_pretty(value)
        .map(|text| text + "\n")
        .map_err(|e| format!("cannot encode JSON: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resolution_and_summary_names() {
        assert_eq!(parse_resolution("640x360").unwrap(), (640, 360));
        assert!(parse_resolution("640").is_err());
        assert!(parse_resolution("0x10").is_err());
        assert_eq!(
            summary_path("out/helico.####.exr"),
            PathBuf::from("out/helico.summary.json")
        );
        assert_eq!(
            summary_path("out/helico_$F4.exr"),
            PathBuf::from("out/helico.summary.json")
        );
        assert_eq!(
            summary_path("still.exr"),
            PathBuf::from("still.summary.json")
        );
    }
}
