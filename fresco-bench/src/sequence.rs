//! The sequence stage of `fresco bench`: what a frame sequence costs and how
//! stable it is, per mode (the paper's Figures 1, 8b and 14).
//!
//! A still frame says nothing about the radiance cache: `cached` only pays
//! off once it carries points from frame to frame. So for each shot this
//! stage renders the frames of [`SequenceConfig::frames`] in every mode, at
//! a few budgets per mode, with ONE [`Renderer`] per (mode, budget) run (the
//! cache lives in the renderer), and records per frame the render-stage
//! seconds, the rays, the errors to that frame's converged `mis` reference
//! and, for `cached`, what the cache did (reuse ratio, discards by reason,
//! bytes per entry).
//!
//! Derived from those records:
//! - **Figure 1 over the sequence**: total seconds against mean RMSE (the
//!   mean over frames of each frame's RMSE), one curve per mode and shot.
//! - **Equal error**: the target is the mean RMSE of `cached` at its default
//!   N_max; each mode's total time to reach it is read off its curve
//!   (log-log interpolation, [`readout::time_to_reach`]), and the speed-up of
//!   `cached` is that time over `cached`'s own.
//! - **Figure 14**: cumulative seconds against frame, per mode, for the
//!   measured budget whose mean RMSE is closest to the target (the report
//!   says which budgets and their actual mean RMSEs: they are near, not equal).
//! - **Figure 8b**: per-frame reuse ratio and shaded fraction of `cached`
//!   at its default N_max, one curve per shot.
//! - **Flicker** (temporal stability): for consecutive frames k-1, k,
//!   `RMSE((I_k - I_{k-1}) - (R_k - R_{k-1}))`, the error of the rendered
//!   frame-to-frame difference against the reference's own difference,
//!   averaged over the pairs. A constant bias (the same error every frame)
//!   scores 0; noise that changes every frame, or a cache that holds a stale
//!   value and then drops it, scores its size. The display variant clamps
//!   every image to [0, 1] first (like display RMSE), so a few lamp
//!   highlights do not dominate. Both include the references' own noise
//!   (two independent references per pair). Error independent from frame
//!   to frame (`mis`, whose sampler is seeded by the frame) scores about
//!   sqrt(2) times its RMSE; error that persists (reuse) scores less.
//!
//! Each run is one pass over the sequence (no repeats: a repeat would need a
//! fresh renderer and the whole sequence again); its per-frame seconds are
//! summed, so timer noise averages out over the frames.

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::cache::Reference;
use super::format::{fmt_count, md_table, sig, Align};
use super::plot::{self, Series};
use super::readout::{time_to_reach, Readout};
use super::record::{Budget, Findings, ReferenceInfo};
use super::{reference_at, run_params, BenchConfig, BenchError};
use fresco::cache::DiscardCounts;
use fresco::metrics::{compare, ImageError};
use fresco::output::exr;
use fresco::render::{Mode, RenderedFrame, Renderer};
use fresco::scene::Scene;

/// The sequence stage's parameters.
#[derive(Clone, Debug, Serialize)]
pub struct SequenceConfig {
    /// Frames rendered in order by each run.
    pub frames: Vec<i64>,
    /// `mis` budgets (samples per pixel).
    pub mis_spp: Vec<u32>,
    /// `adaptive` and `cached` budgets (spherical N_max per radiance point).
    pub n_max: Vec<u32>,
    /// The `cached` budget whose mean RMSE is the equal-error target (the default N_max).
    pub target_n_max: u32,
    /// Samples per pixel of the per-frame references.
    pub reference_spp: u32,
}

impl SequenceConfig {
    /// Quick: frames 1-8 with the stills' references (their frame 1 is
    /// shared); full: frames 1-24 with 1024-spp references (4096 at 320x180
    /// for 72 frames would take hours on 2 cores).
    pub fn preset(quick: bool, still_reference_spp: u32) -> SequenceConfig {
        let defaults = fresco::render::RenderParams::default();
        SequenceConfig {
            frames: (1..=if quick { 8 } else { 24 }).collect(),
            mis_spp: if quick {
                vec![4, 16, 64]
            } else {
                vec![4, 8, 16, 32, 64]
            },
            n_max: if quick {
                vec![16, 64, 128]
            } else {
                vec![16, 32, 64, 128]
            },
            target_n_max: defaults.points.n_max,
            reference_spp: if quick {
                still_reference_spp
            } else {
                still_reference_spp.min(1024)
            },
        }
    }

    /// The budgets of `mode`, cheapest first.
    fn budgets(&self, mode: Mode) -> Vec<Budget> {
        if mode == Mode::Mis {
            self.mis_spp.iter().map(|&n| Budget::Spp(n)).collect()
        } else {
            let mut n = self.n_max.clone();
            if !n.contains(&self.target_n_max) {
                n.push(self.target_n_max);
            }
            n.sort_unstable();
            n.into_iter().map(Budget::NMax).collect()
        }
    }
}

/// What the cache did in one frame (a lean copy of `CacheFrameStats`).
#[derive(Clone, Debug, Serialize)]
pub struct CacheRecord {
    pub reused: usize,
    /// reused / (reused + newly shaded).
    pub reuse_ratio: f64,
    pub discards: DiscardCounts,
    pub entries: usize,
    pub bytes: usize,
    pub bytes_per_entry: usize,
    pub unchanged_frame: bool,
}

/// One frame of a sequence run.
#[derive(Clone, Debug, Serialize)]
pub struct FrameRecord {
    pub frame: i64,
    /// Render stage (`FrameStats.seconds.render`), as in the still tables.
    pub seconds: f64,
    /// The whole `Renderer::render` call (scene evaluation and BVH commit included).
    pub seconds_total: f64,
    pub rays: u64,
    /// Errors to this frame's reference.
    pub error: ImageError,
    /// Flicker of the pair (previous frame, this one); `None` on the first frame.
    pub flicker: Option<f64>,
    pub display_flicker: Option<f64>,
    /// Newly shaded points over all pixels (sparse modes).
    pub shaded_fraction: Option<f64>,
    /// The cache's frame (`cached`).
    pub cache: Option<CacheRecord>,
}

/// One (shot, mode, budget) run over the sequence, with one renderer.
#[derive(Clone, Debug, Serialize)]
pub struct SequenceRun {
    pub shot: String,
    pub mode: String,
    pub budget: Budget,
    pub width: usize,
    pub height: usize,
    pub frames: Vec<FrameRecord>,
    /// The last frame's image.
    pub image: Option<PathBuf>,
}

impl SequenceRun {
    pub fn total_seconds(&self) -> f64 {
        self.frames.iter().map(|f| f.seconds).sum()
    }

    pub fn mean_rmse(&self) -> f64 {
        mean(self.frames.iter().map(|f| f.error.rmse))
    }

    pub fn mean_display_rmse(&self) -> f64 {
        mean(self.frames.iter().map(|f| f.error.display_rmse))
    }

    pub fn flicker(&self) -> Option<f64> {
        mean_some(self.frames.iter().map(|f| f.flicker))
    }

    pub fn display_flicker(&self) -> Option<f64> {
        mean_some(self.frames.iter().map(|f| f.display_flicker))
    }

    pub fn label(&self) -> String {
        format!("{} {}", self.mode, budget_label(self.budget))
    }

    /// Cumulative seconds after each frame (Figure 14's curve).
    pub fn cumulative_seconds(&self) -> Vec<(f64, f64)> {
        let seconds: Vec<f64> = self.frames.iter().map(|f| f.seconds).collect();
        self.frames
            .iter()
            .zip(cumulative(&seconds))
            .map(|(f, c)| (f.frame as f64, c))
            .collect()
    }
}

/// `16 spp`, `N_max 64`.
fn budget_label(b: Budget) -> String {
    match b {
        Budget::Spp(n) => format!("{n} spp"),
        Budget::NMax(n) => format!("N_max {n}"),
        Budget::Default => "default".into(),
    }
}

/// One row of the sequence table: a run's totals and means (derived).
#[derive(Clone, Debug, Serialize)]
pub struct SequenceSummary {
    pub shot: String,
    pub mode: String,
    pub budget: Budget,
    pub frames: usize,
    pub total_seconds: f64,
    pub rays: u64,
    pub mean_rmse: f64,
    pub mean_display_rmse: f64,
    pub flicker: Option<f64>,
    pub display_flicker: Option<f64>,
    /// Mean over frames 2.. (frame 1 has nothing to reuse).
    pub mean_reuse_ratio: Option<f64>,
    pub mean_shaded_fraction: Option<f64>,
    /// Of the last frame's cache.
    pub bytes_per_entry: Option<usize>,
    pub entries: Option<usize>,
}

/// Equal mean RMSE over the sequence, one row per (shot, mode) (derived).
#[derive(Clone, Debug, Serialize)]
pub struct EqualErrorRow {
    pub shot: String,
    pub mode: String,
    /// `cached N_max 64`.
    pub target: String,
    pub target_mean_rmse: f64,
    pub target_total_seconds: f64,
    /// Total seconds this mode needs for the target mean RMSE.
    pub seconds_to_target: Readout,
    /// `seconds_to_target / target_total_seconds` where exact.
    pub cached_speedup: Option<f64>,
    /// The measured budget closest to the target (Figure 14 plots it).
    pub picked: Budget,
    pub picked_mean_rmse: f64,
    pub picked_total_seconds: f64,
}

/// Everything the sequence stage measured and derived.
#[derive(Clone, Debug, Serialize)]
pub struct SequenceReport {
    pub config: SequenceConfig,
    pub runs: Vec<SequenceRun>,
    pub summaries: Vec<SequenceSummary>,
    pub equal_error: Vec<EqualErrorRow>,
}

/// Mean; 0 when empty.
pub fn mean(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    if n == 0 {
        0.0
    } else {
        sum / n as f64
    }
}

/// Mean of the values present; `None` when there are none.
fn mean_some(values: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let v: Vec<f64> = values.flatten().collect();
    (!v.is_empty()).then(|| mean(v.into_iter()))
}

/// Running sums: `[a, a+b, a+b+c, ...]`.
pub fn cumulative(values: &[f64]) -> Vec<f64> {
    values
        .iter()
        .scan(0.0, |sum, v| {
            *sum += v;
            Some(*sum)
        })
        .collect()
}

/// `cur - prev` per pixel and channel, each image clamped to [0, 1] first when `display`.
fn difference(cur: &[[f32; 3]], prev: &[[f32; 3]], display: bool) -> Vec<[f32; 3]> {
    let v = |x: f32| if display { x.clamp(0.0, 1.0) } else { x };
    cur.iter()
        .zip(prev)
        .map(|(c, p)| std::array::from_fn(|i| v(c[i]) - v(p[i])))
        .collect()
}

/// Flicker of one frame pair: RMSE of the rendered temporal difference
/// `I_k - I_{k-1}` against the reference's `R_k - R_{k-1}` (see the module doc).
pub fn pair_flicker(
    prev: &[[f32; 3]],
    cur: &[[f32; 3]],
    ref_prev: &[[f32; 3]],
    ref_cur: &[[f32; 3]],
    display: bool,
) -> f64 {
    let rendered = difference(cur, prev, display);
    let reference = difference(ref_cur, ref_prev, display);
    compare(&rendered, &reference, None).rmse
}

/// Flicker of a whole sequence: the mean of [`pair_flicker`] over consecutive pairs.
pub fn sequence_flicker(images: &[Vec<[f32; 3]>], references: &[Vec<[f32; 3]>]) -> f64 {
    let pairs = images.windows(2).zip(references.windows(2));
    mean(pairs.map(|(i, r)| pair_flicker(&i[0], &i[1], &r[0], &r[1], false)))
}

fn cache_record(frame: &RenderedFrame) -> Option<CacheRecord> {
    let c = frame.stats.sparse.as_ref()?.cache.as_ref()?;
    Some(CacheRecord {
        reused: c.reused,
        reuse_ratio: c.reuse_ratio,
        discards: c.discards,
        entries: c.entries,
        bytes: c.bytes,
        bytes_per_entry: c.bytes_per_entry,
        unchanged_frame: c.unchanged_frame,
    })
}

/// Renders the sequence once with one renderer (the cache carries over).
fn run_sequence(
    cfg: &BenchConfig,
    scene: &Scene,
    name: &str,
    mode: Mode,
    budget: Budget,
    references: &[Reference],
) -> Result<SequenceRun, BenchError> {
    let seq = cfg.sequence.as_ref().expect("sequence stage configured");
    let params = run_params(cfg, mode, budget);
    let mut renderer = Renderer::new(scene, params.clone())?;
    let mut records = Vec::new();
    let mut previous: Option<(Vec<[f32; 3]>, &Reference)> = None;
    let mut last = None;
    for (&frame, reference) in seq.frames.iter().zip(references) {
        let rendered = renderer.render(frame)?;
        let rgb = &rendered.image.rgb;
        let flicker = |display| {
            previous
                .as_ref()
                .map(|(p, r)| pair_flicker(p, rgb, &r.rgb, &reference.rgb, display))
        };
        records.push(FrameRecord {
            frame,
            seconds: rendered.stats.seconds.render,
            seconds_total: rendered.stats.seconds.total,
            rays: rendered.stats.rays_total,
            error: compare(rgb, &reference.rgb, None),
            flicker: flicker(false),
            display_flicker: flicker(true),
            shaded_fraction: rendered.stats.sparse.as_ref().map(|s| s.shaded_fraction),
            cache: cache_record(&rendered),
        });
        previous = Some((rgb.clone(), reference));
        last = Some(rendered);
    }
    let mode = mode.name();
    let image = match &last {
        Some(l) => {
            let path = cfg.out_dir.join("images").join(format!(
                "{name}_seq_{mode}_{}_f{}.exr",
                budget.tag(),
                l.stats.frame
            ));
            exr::write_frame(&path, &l.image)?;
            Some(path)
        }
        None => None,
    };
    let run = SequenceRun {
        shot: name.to_string(),
        mode: mode.to_string(),
        budget,
        width: params.width,
        height: params.height,
        frames: records,
        image,
    };
    eprintln!(
        "bench: {name} sequence ({} frames): {}: {} s in all, mean RMSE {}, flicker {}{}",
        run.frames.len(),
        run.label(),
        sig(run.total_seconds(), 4),
        sig(run.mean_rmse(), 4),
        run.flicker().map_or("-".into(), |f| sig(f, 4)),
        summarize(&run)
            .mean_reuse_ratio
            .map_or(String::new(), |r| format!(", mean reuse {}", sig(r, 3)))
    );
    Ok(run)
}

/// The references of every frame of the sequence (cached on disk), recorded
/// in the report unless the stills already list them.
fn references(
    cfg: &BenchConfig,
    scene: &Scene,
    name: &str,
    findings: &mut Findings,
) -> Result<Vec<Reference>, BenchError> {
    let seq = cfg.sequence.as_ref().expect("sequence stage configured");
    let mut out = Vec::new();
    for &frame in &seq.frames {
        let r = reference_at(cfg, scene, name, frame, seq.reference_spp)?;
        let known = |i: &ReferenceInfo| i.key == r.info.key;
        if !findings.references.iter().any(known) {
            findings.references.push(r.info.clone());
        }
        out.push(r);
    }
    Ok(out)
}

/// Runs the stage: every shot, mode and budget (`None`: not configured,
/// which `findings` notes).
pub fn stage(
    cfg: &BenchConfig,
    findings: &mut Findings,
) -> Result<Option<SequenceReport>, BenchError> {
    let Some(seq) = &cfg.sequence else {
        findings
            .notes
            .push("sequence stage skipped: --no-sequence".into());
        return Ok(None);
    };
    let mut runs = Vec::new();
    for shot in &cfg.shots {
        let scene = Scene::load(&shot.path)?;
        let refs = references(cfg, &scene, &shot.name, findings)?;
        for &mode in <Mode as clap::ValueEnum>::value_variants() {
            for budget in seq.budgets(mode) {
                runs.push(run_sequence(cfg, &scene, &shot.name, mode, budget, &refs)?);
            }
        }
    }
    Ok(Some(SequenceReport {
        config: seq.clone(),
        runs,
        summaries: Vec::new(),
        equal_error: Vec::new(),
    }))
}

/// The table row of one run.
pub fn summarize(run: &SequenceRun) -> SequenceSummary {
    let after_first = || run.frames.iter().skip(1);
    let last_cache = run.frames.last().and_then(|f| f.cache.as_ref());
    SequenceSummary {
        shot: run.shot.clone(),
        mode: run.mode.clone(),
        budget: run.budget,
        frames: run.frames.len(),
        total_seconds: run.total_seconds(),
        rays: run.frames.iter().map(|f| f.rays).sum(),
        mean_rmse: run.mean_rmse(),
        mean_display_rmse: run.mean_display_rmse(),
        flicker: run.flicker(),
        display_flicker: run.display_flicker(),
        mean_reuse_ratio: mean_some(after_first().map(|f| f.cache.as_ref().map(|c| c.reuse_ratio))),
        mean_shaded_fraction: mean_some(run.frames.iter().map(|f| f.shaded_fraction)),
        bytes_per_entry: last_cache.map(|c| c.bytes_per_entry),
        entries: last_cache.map(|c| c.entries),
    }
}

/// `(total seconds, mean RMSE)` of each run, sorted by seconds (Figure 1 over the sequence).
fn curve(runs: &[&SequenceRun]) -> Vec<(f64, f64)> {
    let mut points: Vec<(f64, f64)> = runs
        .iter()
        .map(|r| (r.total_seconds(), r.mean_rmse()))
        .collect();
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    points
}

/// The run whose mean RMSE is closest to `target` (by ratio, as errors span decades).
fn closest<'a>(runs: &[&'a SequenceRun], target: f64) -> Option<&'a SequenceRun> {
    let distance = |r: &SequenceRun| (r.mean_rmse() / target).ln().abs();
    runs.iter()
        .copied()
        .filter(|r| r.mean_rmse() > 0.0)
        .min_by(|a, b| distance(a).total_cmp(&distance(b)))
}

/// Distinct values in order of first appearance.
fn distinct<T: PartialEq + Clone>(items: impl Iterator<Item = T>) -> Vec<T> {
    let mut out = Vec::new();
    for i in items {
        if !out.contains(&i) {
            out.push(i);
        }
    }
    out
}

impl SequenceReport {
    fn shots(&self) -> Vec<String> {
        distinct(self.runs.iter().map(|r| r.shot.clone()))
    }

    fn runs_of(&self, shot: &str, mode: &str) -> Vec<&SequenceRun> {
        self.runs
            .iter()
            .filter(|r| r.shot == shot && r.mode == mode)
            .collect()
    }

    /// The equal-error target of a shot: `cached` at the target N_max.
    fn target_run(&self, shot: &str) -> Option<&SequenceRun> {
        let n = self.config.target_n_max;
        self.runs_of(shot, "cached")
            .into_iter()
            .find(|r| r.budget == Budget::NMax(n))
    }

    fn equal_error_rows(&self, shot: &str) -> Vec<EqualErrorRow> {
        let Some(target) = self.target_run(shot) else {
            return Vec::new();
        };
        let (t_rmse, t_seconds) = (target.mean_rmse(), target.total_seconds());
        let modes = distinct(
            self.runs
                .iter()
                .filter(|r| r.shot == shot)
                .map(|r| r.mode.clone()),
        );
        let mut rows = Vec::new();
        for mode in modes {
            let runs = self.runs_of(shot, &mode);
            let Some(picked) = closest(&runs, t_rmse) else {
                continue;
            };
            let seconds = if mode == target.mode {
                Readout::Exact(t_seconds) // its own point, however noisy its curve
            } else {
                time_to_reach(&curve(&runs), t_rmse)
            };
            rows.push(EqualErrorRow {
                shot: shot.to_string(),
                mode: mode.clone(),
                target: target.label(),
                target_mean_rmse: t_rmse,
                target_total_seconds: t_seconds,
                seconds_to_target: seconds,
                cached_speedup: seconds.value().map(|s| s / t_seconds),
                picked: picked.budget,
                picked_mean_rmse: picked.mean_rmse(),
                picked_total_seconds: picked.total_seconds(),
            });
        }
        rows
    }

    /// Derives the summaries and equal-error rows and writes the plots into
    /// `dir`; returns the plots' paths.
    pub fn derive(&mut self, dir: &Path) -> Result<Vec<PathBuf>, BenchError> {
        self.summaries = self.runs.iter().map(summarize).collect();
        self.equal_error = self
            .shots()
            .iter()
            .flat_map(|s| self.equal_error_rows(s))
            .collect();
        if self.runs.is_empty() {
            return Ok(Vec::new());
        }
        let files = [
            ("sequence_rmse_vs_seconds.svg", self.figure_1()),
            ("sequence_cumulative_seconds.svg", self.figure_14()),
            ("sequence_reuse.svg", self.figure_8b()),
        ];
        let mut out = Vec::new();
        for (file, panels) in files {
            let path = dir.join(file);
            let size = (560 * panels.len().max(1) as u32, 460);
            plot::write_svg_panels(&path, &panels, size)?;
            out.push(path);
        }
        Ok(out)
    }

    fn frames_label(&self) -> String {
        let f = &self.config.frames;
        match (f.first(), f.last()) {
            (Some(a), Some(b)) => format!("frames {a}-{b}"),
            _ => "no frames".into(),
        }
    }

    /// Total seconds against mean RMSE, one panel per shot (Figure 1 over the sequence).
    fn figure_1(&self) -> Vec<plot::Plot> {
        self.shots()
            .iter()
            .map(|shot| {
                let modes = distinct(
                    self.runs
                        .iter()
                        .filter(|r| &r.shot == shot)
                        .map(|r| r.mode.clone()),
                );
                let series = modes
                    .iter()
                    .map(|m| {
                        let points = curve(&self.runs_of(shot, m));
                        Series {
                            label: m.clone(),
                            line: points.len() > 1,
                            points,
                        }
                    })
                    .collect();
                plot::Plot {
                    title: format!("{shot}, {}: mean RMSE vs total time", self.frames_label()),
                    x_label: "seconds over the sequence (render stage)".into(),
                    y_label: "mean RMSE over frames".into(),
                    log_x: true,
                    log_y: true,
                    integer_x: false,
                    series,
                }
            })
            .collect()
    }

    /// Cumulative seconds against frame at (about) equal mean RMSE, one
    /// panel per shot (Figure 14).
    fn figure_14(&self) -> Vec<plot::Plot> {
        self.shots()
            .iter()
            .map(|shot| {
                let series = self
                    .equal_error
                    .iter()
                    .filter(|r| &r.shot == shot)
                    .filter_map(|row| {
                        let run = self
                            .runs_of(shot, &row.mode)
                            .into_iter()
                            .find(|r| r.budget == row.picked)?;
                        Some(Series {
                            label: format!("{} (RMSE {})", run.label(), sig(run.mean_rmse(), 2)),
                            points: run.cumulative_seconds(),
                            line: true,
                        })
                    })
                    .collect();
                plot::cumulative_seconds(
                    &format!("{shot}: cumulative time, near-equal RMSE"),
                    series,
                )
            })
            .collect()
    }

    /// Per-frame reuse ratio and shaded fraction of `cached` at the target
    /// N_max, one curve per shot (Figure 8b).
    fn figure_8b(&self) -> Vec<plot::Plot> {
        let targets: Vec<&SequenceRun> = self
            .shots()
            .iter()
            .filter_map(|s| self.target_run(s))
            .collect();
        let per_frame = |value: fn(&FrameRecord) -> Option<f64>| -> Vec<Series> {
            targets
                .iter()
                .map(|r| Series {
                    label: r.shot.clone(),
                    points: r
                        .frames
                        .iter()
                        .filter_map(|f| Some((f.frame as f64, value(f)?)))
                        .collect(),
                    line: true,
                })
                .collect()
        };
        let n = self.config.target_n_max;
        vec![
            plot::per_frame(
                &format!("cached N_max {n}: reuse ratio"),
                "reused / (reused + newly shaded) points",
                per_frame(|f| f.cache.as_ref().map(|c| c.reuse_ratio)),
            ),
            plot::per_frame(
                &format!("cached N_max {n}: shaded fraction"),
                "newly shaded points / pixels",
                per_frame(|f| f.shaded_fraction),
            ),
        ]
    }

    /// The report's sequence section; paths relative to `dir` via `rel`.
    pub fn markdown(&self, rel: &dyn Fn(&Path) -> String) -> String {
        use Align::{Left as L, Right as R};
        let c = &self.config;
        let mut md = String::from("## Frame sequences\n\n");
        md += &format!(
            "{}, in order, one renderer per run (`cached` carries its cache across frames), one pass per run; references `mis` at {} spp per frame. Seconds: render stage summed over the frames. Mean RMSE: mean over frames of each frame's RMSE to its reference. Flicker: mean over consecutive frames k-1, k of RMSE((I_k - I_(k-1)) - (R_k - R_(k-1))), the error of the rendered frame-to-frame change against the references' change (a constant bias scores 0, error that changes from frame to frame scores its size; includes the two references' own noise); display flicker clamps every image to [0, 1] first. Error that is independent from frame to frame (`mis`: its sampler is seeded by the frame) gives a flicker of about 1.4 (the square root of 2) times its RMSE; less than that means error that persists between frames (reuse, reconstruction bias). Reuse: mean over frames after the first; bytes/entry and entries: the last frame's cache.\n\n",
            self.frames_label(),
            c.reference_spp
        );
        md += &self.summary_table();
        md += "\n### Equal mean RMSE over the sequence\n\n";
        md += &format!(
            "Target: the mean RMSE of `cached` at N_max {} per shot. `seconds to target`: total sequence seconds each mode needs for it, log-log interpolated between its budgets (`<=` / `>`: outside the measured range); `cached speed-up`: that over `cached`'s own total. `picked`: the measured budget closest to the target, which the cumulative-time plot (Figure 14) shows; its mean RMSE is near the target, not equal to it.\n\n",
            c.target_n_max
        );
        let rows: Vec<Vec<String>> = self
            .equal_error
            .iter()
            .map(|r| {
                vec![
                    r.shot.clone(),
                    r.mode.clone(),
                    format!("{} {}", r.target, sig(r.target_mean_rmse, 4)),
                    r.seconds_to_target.display(|v| sig(v, 4)),
                    r.cached_speedup.map_or("-".into(), |s| format!("{s:.2}x")),
                    budget_label(r.picked),
                    sig(r.picked_mean_rmse, 4),
                    sig(r.picked_total_seconds, 4),
                ]
            })
            .collect();
        md += &md_table(
            &[
                "shot",
                "mode",
                "target mean RMSE",
                "seconds to target",
                "cached speed-up",
                "picked",
                "picked mean RMSE",
                "picked seconds",
            ],
            &[L, L, L, R, R, L, R, R],
            &rows,
        );
        md += "\n";
        for shot in self.shots() {
            if let Some(run) = self.target_run(&shot) {
                md += &format!("### {shot}: `{}` per frame\n\n", run.label());
                md += &cache_frames_table(run);
                md += "\n";
            }
        }
        md += &format!(
            "Plots: [{0}]({0}) (mean RMSE vs total seconds), [{1}]({1}) (cumulative seconds, Figure 14), [{2}]({2}) (per-frame reuse, Figure 8b).\n\n",
            rel(Path::new("sequence_rmse_vs_seconds.svg")),
            rel(Path::new("sequence_cumulative_seconds.svg")),
            rel(Path::new("sequence_reuse.svg")),
        );
        md
    }

    fn summary_table(&self) -> String {
        use Align::{Left as L, Right as R};
        let opt = |v: Option<f64>, d: usize| v.map_or("-".into(), |v| sig(v, d));
        let rows: Vec<Vec<String>> = self
            .summaries
            .iter()
            .map(|s| {
                vec![
                    s.shot.clone(),
                    s.mode.clone(),
                    budget_label(s.budget),
                    sig(s.total_seconds, 4),
                    fmt_count(s.rays),
                    sig(s.mean_rmse, 4),
                    sig(s.mean_display_rmse, 4),
                    opt(s.flicker, 4),
                    opt(s.display_flicker, 4),
                    opt(s.mean_reuse_ratio, 3),
                    opt(s.mean_shaded_fraction, 3),
                    s.bytes_per_entry.map_or("-".into(), |b| b.to_string()),
                    s.entries.map_or("-".into(), |e| e.to_string()),
                ]
            })
            .collect();
        md_table(
            &[
                "shot",
                "mode",
                "budget",
                "seconds",
                "rays",
                "mean RMSE",
                "mean display RMSE",
                "flicker",
                "display flicker",
                "reuse",
                "shaded",
                "bytes/entry",
                "entries",
            ],
            &[L, L, L, R, R, R, R, R, R, R, R, R, R],
            &rows,
        )
    }
}

/// Per-frame table of a `cached` run: time, error and what the cache did (Figure 8b's data).
fn cache_frames_table(run: &SequenceRun) -> String {
    use Align::Right as R;
    let cumulative = run.cumulative_seconds();
    let rows: Vec<Vec<String>> = run
        .frames
        .iter()
        .zip(&cumulative)
        .map(|(f, &(_, total))| {
            let c = f.cache.as_ref();
            let d = c.map(|c| c.discards);
            let count = |v: Option<usize>| v.map_or("-".into(), |v| v.to_string());
            vec![
                f.frame.to_string(),
                sig(f.seconds, 3),
                sig(total, 4),
                sig(f.error.rmse, 4),
                f.flicker.map_or("-".into(), |v| sig(v, 4)),
                c.map_or("-".into(), |c| sig(c.reuse_ratio, 3)),
                f.shaded_fraction.map_or("-".into(), |v| sig(v, 3)),
                count(d.map(|d| d.off_screen)),
                count(d.map(|d| d.z_test)),
                count(d.map(|d| d.b_x)),
                count(d.map(|d| d.b_theta)),
                count(d.map(|d| d.b_t)),
                count(d.map(|d| d.occlusion)),
                count(c.map(|c| c.entries)),
                count(c.map(|c| c.bytes_per_entry)),
            ]
        })
        .collect();
    md_table(
        &[
            "frame",
            "seconds",
            "cumulative",
            "RMSE",
            "flicker",
            "reuse",
            "shaded",
            "off-screen",
            "z",
            "B_x",
            "B_theta",
            "B_t",
            "occlusion",
            "entries",
            "bytes/entry",
        ],
        &[R; 15],
        &rows,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 4-pixel image of value `v` everywhere, with one distinct pixel so
    /// that images are not flat.
    fn image(v: f32) -> Vec<[f32; 3]> {
        vec![[v, v, v], [v, 2.0 * v, v], [0.5, 0.5, 0.5], [v, v, 0.0]]
    }

    fn offset(img: &[[f32; 3]], d: f32) -> Vec<[f32; 3]> {
        img.iter().map(|p| p.map(|c| c + d)).collect()
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-6
    }

    #[test]
    fn flicker_of_exact_and_biased_sequences_is_zero() {
        let refs: Vec<_> = (0..5).map(|k| image(0.1 * k as f32)).collect();
        assert_eq!(sequence_flicker(&refs, &refs), 0.0);
        // the same error on every frame does not flicker
        let biased: Vec<_> = refs.iter().map(|r| offset(r, 0.25)).collect();
        assert!(close(sequence_flicker(&biased, &refs), 0.0));
    }

    #[test]
    fn flicker_of_an_alternating_offset_is_its_size() {
        let refs: Vec<_> = (0..6).map(|k| image(0.1 * k as f32)).collect();
        // an offset switched on every other frame: each pair's change is off by 0.3
        let on_off: Vec<_> = refs
            .iter()
            .enumerate()
            .map(|(k, r)| offset(r, if k % 2 == 1 { 0.3 } else { 0.0 }))
            .collect();
        assert!(close(sequence_flicker(&on_off, &refs), 0.3));
        // +-0.3 alternating: each change is off by twice that
        let plus_minus: Vec<_> = refs
            .iter()
            .enumerate()
            .map(|(k, r)| offset(r, if k % 2 == 1 { 0.3 } else { -0.3 }))
            .collect();
        assert!(close(sequence_flicker(&plus_minus, &refs), 0.6));
        // one sequence frame has nothing to compare
        assert_eq!(sequence_flicker(&refs[..1], &refs[..1]), 0.0);
    }

    #[test]
    fn display_flicker_ignores_change_above_white() {
        // a highlight changing from 5 to 9 in the render but 5 to 6 in the
        // reference: linear flicker sees it, display flicker does not
        let (a, b) = (vec![[5.0f32; 3]], vec![[9.0f32; 3]]);
        let (ra, rb) = (vec![[5.0f32; 3]], vec![[6.0f32; 3]]);
        assert!(close(pair_flicker(&a, &b, &ra, &rb, false), 3.0));
        assert_eq!(pair_flicker(&a, &b, &ra, &rb, true), 0.0);
    }

    #[test]
    fn cumulative_sums_and_means() {
        assert_eq!(cumulative(&[1.0, 2.0, 0.5]), vec![1.0, 3.0, 3.5]);
        assert!(cumulative(&[]).is_empty());
        assert_eq!(mean([1.0, 2.0, 6.0].into_iter()), 3.0);
        assert_eq!(mean(std::iter::empty()), 0.0);
        assert_eq!(
            mean_some([None, Some(2.0), Some(4.0)].into_iter()),
            Some(3.0)
        );
        assert_eq!(mean_some([None].into_iter()), None);
    }

    fn frame(frame: i64, seconds: f64, rmse: f64) -> FrameRecord {
        FrameRecord {
            frame,
            seconds,
            seconds_total: seconds,
            rays: 10,
            error: ImageError {
                rmse,
                ..Default::default()
            },
            flicker: None,
            display_flicker: None,
            shaded_fraction: None,
            cache: None,
        }
    }

    fn run(mode: &str, budget: Budget, seconds: f64, rmse: f64) -> SequenceRun {
        SequenceRun {
            shot: "s".into(),
            mode: mode.into(),
            budget,
            width: 4,
            height: 1,
            frames: (1..=4).map(|f| frame(f, seconds / 4.0, rmse)).collect(),
            image: None,
        }
    }

    #[test]
    fn equal_error_rows_and_cumulative_time() {
        // mis: RMSE = 0.4 t^-1/2 over 1, 4, 16 s; cached at N_max 64 reaches
        // 0.1 in 2 s, which mis reaches at 16 s: an 8x speed-up
        let mut report = SequenceReport {
            config: SequenceConfig {
                frames: (1..=4).collect(),
                mis_spp: vec![4, 16, 64],
                n_max: vec![16, 64],
                target_n_max: 64,
                reference_spp: 512,
            },
            runs: vec![
                run("mis", Budget::Spp(4), 1.0, 0.4),
                run("mis", Budget::Spp(16), 4.0, 0.2),
                run("mis", Budget::Spp(64), 16.0, 0.1),
                run("cached", Budget::NMax(16), 1.0, 0.15),
                run("cached", Budget::NMax(64), 2.0, 0.1),
            ],
            summaries: Vec::new(),
            equal_error: Vec::new(),
        };
        let dir = tempfile::tempdir().unwrap();
        let plots = report.derive(dir.path()).unwrap();
        assert_eq!(plots.len(), 3);
        assert!(plots.iter().all(|p| p.is_file()));
        let row = |m: &str| report.equal_error.iter().find(|r| r.mode == m).unwrap();
        let mis = row("mis");
        assert!(close(mis.seconds_to_target.value().unwrap(), 16.0));
        assert!(close(mis.cached_speedup.unwrap(), 8.0));
        assert_eq!(mis.picked, Budget::Spp(64));
        assert_eq!(row("cached").cached_speedup, Some(1.0));
        assert_eq!(report.summaries.len(), 5);
        let cum = report.runs[4].cumulative_seconds();
        assert_eq!(cum, vec![(1.0, 0.5), (2.0, 1.0), (3.0, 1.5), (4.0, 2.0)]);
        let md = report.markdown(&|p: &Path| p.display().to_string());
        assert!(
            md.contains("| s    | mis    | cached N_max 64 0.1000 |"),
            "{md}"
        );
    }
}
