//! Mitsuba 3 on every bench shot: Mitsuba's `direct` integrator, timed by
//! `tools/mitsuba_bench.py` over its own spp ladder for each variant that
//! loads (`llvm_ad_rgb`, `scalar_rgb`; the quick preset only the first that
//! does) and each sampler (`multijitter`, the strong one, and
//! `independent`), a warmed-up render per point.
//!
//! Both renderers must converge to the same image, so each shot is compared
//! as `SHOT_mitsuba`, an override layer (`tools/white_metals.py
//! --untextured`) that changes what Mitsuba cannot reproduce: metals become
//! white (with F0 = 1 our Schlick Fresnel equals Mitsuba's `roughconductor`
//! with `material: none`), and texture-driven diffuse colours become the
//! texture's fallback colour (the export writes constant colours). Pixels
//! whose camera ray hits a mirror (which `direct` does not follow) are masked
//! out, with a one-pixel border. On that variant the bench renders its own
//! reference and every fresco mode's ladder (`mis` up to Mitsuba's highest
//! spp at least, the sparse modes' quality with it), and every error (ours and
//! Mitsuba's) is measured with [`fresco::metrics::compare`] against that
//! reference on the same unmasked pixels. The frame compared has a frame
//! before it, which `cached` renders untimed first so that the frame timed
//! starts from a warm cache, as it does in a shot. A shot that cannot be
//! exported (a Phong material, a tinted dome) or overridden is skipped with
//! a note.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use serde::{Deserialize, Serialize};

use super::race::{race, RaceRow, RaceSetup};
use super::record::{BenchRun, Budget, Findings};
use super::{median, mode_runs, reference_for, spp_ladder, BenchConfig, BenchError, ShotSpec};
use crate::scene_export::{write_scene, MitsubaOptions};
use clap::ValueEnum;
use fresco::metrics::compare;
use fresco::output::exr;
use fresco::render::Mode;
use fresco::scene::Scene;

/// Mitsuba's variants, the one the comparison reads first.
pub const VARIANTS: [&str; 2] = ["llvm_ad_rgb", "scalar_rgb"];
pub const SAMPLERS: [&str; 2] = ["multijitter", "independent"];
const LIBLLVM: &str = "/usr/lib/x86_64-linux-gnu/libLLVM-19.so";

/// Timings of one scene (one sampler) in one variant.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SceneTiming {
    pub load_seconds: f64,
    pub first_render_seconds: f64,
}

/// What one variant did (`results_VARIANT.json` of the script).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct VariantResult {
    pub variant: String,
    pub available: bool,
    pub error: Option<String>,
    pub threads: Option<usize>,
    pub mitsuba_version: Option<String>,
    #[serde(default)]
    pub scenes: BTreeMap<String, SceneTiming>,
    /// Sum of the untimed per-spp warm-up renders (LLVM: kernel compilation).
    #[serde(default)]
    pub warmup_seconds_total: f64,
    #[serde(default, skip_serializing)]
    pub runs: Vec<ScriptRun>,
}

#[derive(Clone, Debug, Deserialize)]
pub struct ScriptRun {
    pub sampler: String,
    pub spp: u32,
    pub spp_actual: Option<u32>,
    pub seconds: Vec<f64>,
    /// LLVM: the untimed render before the repeats (kernel compilation).
    #[serde(default)]
    pub warmup_seconds: Option<f64>,
    pub exr: PathBuf,
}

/// Mitsuba's highest-spp image against our reference.
#[derive(Clone, Debug, Serialize)]
pub struct Sanity {
    pub variant: String,
    pub sampler: String,
    pub spp: u32,
    pub mean_relative_difference: f64,
    pub rmse: f64,
}

/// What `tools/white_metals.py` changed (its stdout).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Overrides {
    /// Shaders whose metal colour became white.
    #[serde(default)]
    pub white_metals: Vec<String>,
    /// Shaders whose texture-driven diffuse colour became the texture's fallback.
    #[serde(default)]
    pub untextured: Vec<String>,
}

/// The comparison on one bench shot.
#[derive(Clone, Debug, Serialize)]
pub struct MitsubaShot {
    /// The bench shot (`helico`).
    pub shot: String,
    /// The name its runs and reference carry (`helico_mitsuba`).
    pub compared_as: String,
    pub frame: i64,
    /// The frame `cached` renders (untimed) before `frame`, so that its
    /// cache is warm as in a shot (`None`: a one-frame shot, cold cache).
    pub cache_after: Option<i64>,
    pub overrides: Overrides,
    /// Prims with a mirror material, whose pixels are masked.
    pub mirror_prims: Vec<String>,
    pub masked_pixels: usize,
    pub pixels: usize,
    pub variants: Vec<VariantResult>,
    pub sanity: Vec<Sanity>,
    /// `mis` and Mitsuba `llvm_ad_rgb` `multijitter` timed in alternation
    /// (`race`; empty when not run).
    pub race: Vec<RaceRow>,
}

#[derive(Clone, Debug, Serialize)]
pub struct MitsubaSummary {
    pub script: PathBuf,
    /// Mitsuba's spp ladder.
    pub ladder: Vec<u32>,
    pub shots: Vec<MitsubaShot>,
    /// Shots that could not be compared, and why.
    pub skipped: Vec<SkippedShot>,
}

#[derive(Clone, Debug, Serialize)]
pub struct SkippedShot {
    pub shot: String,
    pub reason: String,
}

/// The name a bench shot's Mitsuba comparison runs under.
pub fn compared_name(shot: &str) -> String {
    format!("{shot}_mitsuba")
}

/// Prims-hit mask: false where the camera ray hits one of `mirrors`, grown by one pixel.
pub fn mirror_mask(object_id: &[f32], width: usize, height: usize, mirrors: &[usize]) -> Vec<bool> {
    let hit: Vec<bool> = object_id
        .iter()
        .map(|&id| id >= 0.0 && mirrors.contains(&(id as usize)))
        .collect();
    let mut keep = vec![true; hit.len()];
    for y in 0..height {
        for x in 0..width {
            if !hit[y * width + x] {
                continue;
            }
            for (dx, dy) in [(0i64, 0i64), (1, 0), (-1, 0), (0, 1), (0, -1)] {
                let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                if nx >= 0 && ny >= 0 && (nx as usize) < width && (ny as usize) < height {
                    keep[ny as usize * width + nx as usize] = false;
                }
            }
        }
    }
    keep
}

fn note(findings: &mut Findings, text: String) {
    eprintln!("bench: mitsuba: {text}");
    findings.notes.push(text);
}

/// The tools the stage runs.
struct Tools {
    mitsuba_python: PathBuf,
    usd_python: PathBuf,
    script: PathBuf,
    white_metals: PathBuf,
}

/// Runs the Mitsuba stage on every shot, adding its runs and references to
/// `findings`, and returns its summary; a missing tool (no venv) becomes a
/// note and no summary, a shot that cannot be compared a note, not an error.
pub fn stage(
    cfg: &BenchConfig,
    findings: &mut Findings,
) -> Result<Option<MitsubaSummary>, BenchError> {
    let root = &cfg.root;
    let tools = Tools {
        mitsuba_python: root.join(".venv-mitsuba/bin/python"),
        usd_python: root.join(".venv/bin/python"),
        script: root.join("tools/mitsuba_bench.py"),
        white_metals: root.join("tools/white_metals.py"),
    };
    for (p, what) in [
        (
            &tools.mitsuba_python,
            "the Mitsuba venv (make it with tools/mitsuba_check.sh)",
        ),
        (&tools.usd_python, "the usd-core venv (tools/bootstrap.sh)"),
        (&tools.script, "tools/mitsuba_bench.py"),
        (&tools.white_metals, "tools/white_metals.py"),
    ] {
        if !p.exists() {
            note(
                findings,
                format!(
                    "Mitsuba curves skipped: {} is missing ({what})",
                    p.display()
                ),
            );
            return Ok(None);
        }
    }
    let mut summary = MitsubaSummary {
        script: tools.script.clone(),
        ladder: cfg.mitsuba_ladder.clone(),
        shots: Vec::new(),
        skipped: Vec::new(),
    };
    for shot in &cfg.shots {
        match compare_shot(cfg, &tools, shot, findings)? {
            Ok(done) => summary.shots.push(done),
            Err(reason) => {
                note(
                    findings,
                    format!("Mitsuba comparison of {} skipped: {reason}", shot.name),
                );
                summary.skipped.push(SkippedShot {
                    shot: shot.name.clone(),
                    reason,
                });
            }
        }
    }
    Ok(Some(summary))
}

/// The frame to compare, and the frame `cached` renders before it: the
/// bench's first still frame when the shot has a frame before it, else the
/// next one (a one-frame shot: that frame, with a cold cache).
pub fn compared_frame(still: i64, (first, last): (i64, i64)) -> (i64, Option<i64>) {
    let frame = if still > first {
        still
    } else {
        (first + 1).min(last.max(first))
    };
    (frame, (frame > first).then_some(frame - 1))
}

/// Writes the override layer of `shot` to `out` and says what it changed.
fn write_override(tools: &Tools, shot: &Path, out: &Path) -> Result<Overrides, String> {
    let output = Command::new(&tools.usd_python)
        .arg(&tools.white_metals)
        .arg(shot)
        .arg(out)
        .arg("--untextured")
        .stderr(Stdio::inherit())
        .output()
        .map_err(|e| format!("{}: {e}", tools.usd_python.display()))?;
    if !output.status.success() {
        return Err(format!("tools/white_metals.py failed ({})", output.status));
    }
    let stdout = String::from_utf8_lossy(&output.stdout);
    let last = stdout.lines().last().unwrap_or_default();
    serde_json::from_str(last)
        .map_err(|e| format!("tools/white_metals.py printed no summary ({e}): {last}"))
}

/// The comparison on one shot: `Ok(Err(why))` when the shot cannot be
/// compared (the report says why), `Err` when the bench itself fails.
fn compare_shot(
    cfg: &BenchConfig,
    tools: &Tools,
    shot: &ShotSpec,
    findings: &mut Findings,
) -> Result<Result<MitsubaShot, String>, BenchError> {
    let name = compared_name(&shot.name);
    let dir = cfg.out_dir.join("mitsuba").join(&shot.name);
    std::fs::create_dir_all(&dir).map_err(|e| BenchError(format!("{}: {e}", dir.display())))?;
    let layer = dir.join(format!("{name}.usda"));
    eprintln!(
        "bench: mitsuba: {}: override layer (white metals, no textures)",
        shot.name
    );
    let overrides = match write_override(tools, &shot.path, &layer) {
        Ok(o) => o,
        Err(why) => return Ok(Err(why)),
    };
    let scene = match Scene::load(&layer) {
        Ok(s) => s,
        Err(e) => return Ok(Err(format!("the override layer does not load: {e}"))),
    };
    let (frame, cache_after) = compared_frame(cfg.frames[0], scene.frame_range());
    let (w, h) = (cfg.width, cfg.height);
    let max_spp = cfg.mitsuba_ladder.iter().copied().max().unwrap_or(1);
    let mut scenes = Vec::new();
    let mut mirrors = Vec::new();
    for sampler in SAMPLERS {
        let opts = MitsubaOptions {
            width: w,
            height: h,
            spp: max_spp,
            sampler: sampler.to_string(),
        };
        match write_scene(&scene, frame, &dir.join(format!("scene_{sampler}")), &opts) {
            Ok(export) => {
                mirrors = export.mirror_prims.clone();
                scenes.push((sampler, export.xml));
            }
            Err(e) => return Ok(Err(format!("no Mitsuba 3 export: {e}"))),
        }
    }
    let mut done = MitsubaShot {
        shot: shot.name.clone(),
        compared_as: name.clone(),
        frame,
        cache_after,
        overrides,
        mirror_prims: mirrors
            .iter()
            .map(|&id| scene.prims[id].path.clone())
            .collect(),
        masked_pixels: 0,
        pixels: w * h,
        variants: Vec::new(),
        sanity: Vec::new(),
        race: Vec::new(),
    };
    if !cfg.race_only {
        let curves = Curves {
            scene: &scene,
            name: &name,
            scenes: &scenes,
            mirrors: &mirrors,
            dir: &dir,
        };
        curves.run(cfg, tools, findings, &mut done)?;
    }
    let llvm = cfg.race_only
        || done
            .variants
            .iter()
            .any(|v| v.available && v.variant == VARIANTS[0]);
    let multijitter = scenes.iter().find(|(sampler, _)| *sampler == SAMPLERS[0]);
    match (llvm, multijitter) {
        _ if cfg.race_spp.is_empty() => {}
        (true, Some((_, xml))) => {
            let setup = RaceSetup {
                scene: &scene,
                frame,
                width: w,
                height: h,
                seed: cfg.seed,
                python: &tools.mitsuba_python,
                script: &tools.script,
                variant: VARIANTS[0],
                xml,
                threads: cfg.threads,
                libllvm: Some(Path::new(LIBLLVM)).filter(|p| p.exists()),
            };
            eprintln!("bench: mitsuba: {}: race at equal spp", shot.name);
            match race(&setup, &cfg.race_spp, cfg.race_rounds) {
                Ok(rows) => done.race = rows,
                Err(why) => note(findings, format!("race on {} left out: {why}", shot.name)),
            }
        }
        _ => note(
            findings,
            format!(
                "race on {} left out: Mitsuba {} is not available",
                shot.name, VARIANTS[0]
            ),
        ),
    }
    Ok(Ok(done))
}

fn status_string(r: &VariantResult) -> String {
    if r.available {
        format!(
            "{} runs, {} thread(s), Mitsuba {}",
            r.runs.len(),
            r.threads.unwrap_or(0),
            r.mitsuba_version.clone().unwrap_or_default()
        )
    } else {
        format!("not available: {}", r.error.clone().unwrap_or_default())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compared_frame_has_a_frame_before_it() {
        assert_eq!(compared_frame(1, (1, 24)), (2, Some(1)));
        assert_eq!(compared_frame(12, (1, 24)), (12, Some(11)));
        assert_eq!(compared_frame(1, (1, 1)), (1, None));
        // a still frame before the shot's range: its second frame
        assert_eq!(compared_frame(0, (1, 24)), (2, Some(1)));
    }

    #[test]
    fn mirror_mask_grows_by_one_pixel() {
        // 4x3, prim 2 is a mirror at (1, 1)
        let mut ids = vec![0.0f32; 12];
        ids[4 + 1] = 2.0;
        ids[0] = -1.0;
        let m = mirror_mask(&ids, 4, 3, &[2]);
        let masked: Vec<usize> = (0..12).filter(|&i| !m[i]).collect();
        assert_eq!(masked, vec![1, 4, 5, 6, 9]);
        assert!(mirror_mask(&ids, 4, 3, &[]).iter().all(|k| *k));
    }
}

/// What the curves of a compared shot read: its variant, the Mitsuba
/// scenes of the frame, the mirror prims to mask.
struct Curves<'a> {
    scene: &'a Scene,
    name: &'a str,
    scenes: &'a [(&'static str, PathBuf)],
    mirrors: &'a [usize],
    dir: &'a Path,
}

impl Curves<'_> {
    /// The reference of the variant, fresco's ladders on it and Mitsuba's
    /// over its own, into `findings` and `done`.
    fn run(
        &self,
        cfg: &BenchConfig,
        tools: &Tools,
        findings: &mut Findings,
        done: &mut MitsubaShot,
    ) -> Result<(), BenchError> {
        let Curves {
            scene,
            name,
            scenes,
            mirrors,
            dir,
        } = *self;
        let name = name.to_string();
        let (frame, cache_after) = (done.frame, done.cache_after);
        let (w, h) = (cfg.width, cfg.height);
        let reference = reference_for(cfg, &scene, &name, frame)?;
        findings.references.push(reference.info.clone());
        let mask = (!mirrors.is_empty()).then(|| mirror_mask(&reference.object_id, w, h, &mirrors));
        let masked_pixels = mask
            .as_ref()
            .map_or(0, |m| m.iter().filter(|k| !**k).count());

        // fresco on the same variant of the shot, every mode, same mask, its
        // mis ladder up to Mitsuba's highest spp at least (the sparse modes'
        // quality follows the ladder)
        let ladder_max = cfg
            .ladder
            .iter()
            .chain(&cfg.mitsuba_ladder)
            .copied()
            .max()
            .unwrap_or(1);
        let ours_cfg = BenchConfig {
            ladder: spp_ladder(ladder_max),
            ..cfg.clone()
        };
        let ours = mode_runs(
            &ours_cfg,
            &scene,
            &name,
            frame,
            cache_after,
            &reference,
            mask.as_deref(),
            Mode::value_variants(),
        )?;
        findings.runs.extend(ours);

        done.masked_pixels = masked_pixels;
        let runs_dir = dir.join("runs");
        let ladder = cfg
            .mitsuba_ladder
            .iter()
            .map(|n| n.to_string())
            .collect::<Vec<_>>()
            .join(",");
        for variant in VARIANTS {
            if !cfg.mitsuba_all_variants && done.variants.iter().any(|v| v.available) {
                break;
            }
            eprintln!(
                "bench: mitsuba: {}: {variant}: running {}",
                done.shot,
                tools.script.display()
            );
            let mut cmd = Command::new(&tools.mitsuba_python);
            cmd.arg(&tools.script)
                .arg("--variant")
                .arg(variant)
                .arg("--spp")
                .arg(&ladder)
                .arg("--repeats")
                .arg(cfg.repeats.to_string())
                .arg("--threads")
                .arg(cfg.threads.to_string())
                .arg("-o")
                .arg(&runs_dir);
            for (sampler, xml) in scenes {
                cmd.arg("--scene")
                    .arg(format!("{sampler}={}", xml.display()));
            }
            if Path::new(LIBLLVM).exists() {
                cmd.env("DRJIT_LIBLLVM_PATH", LIBLLVM);
            }
            let results_path = runs_dir.join(format!("results_{variant}.json"));
            let _ = std::fs::remove_file(&results_path);
            let status = cmd.status();
            let result: Option<VariantResult> = std::fs::read_to_string(&results_path)
                .ok()
                .and_then(|s| serde_json::from_str(&s).ok());
            let mut result = match (status, result) {
                (_, Some(r)) => r,
                (Ok(s), None) => VariantResult {
                    variant: variant.to_string(),
                    available: false,
                    error: Some(format!("mitsuba_bench.py wrote no results ({s})")),
                    threads: None,
                    mitsuba_version: None,
                    scenes: BTreeMap::new(),
                    warmup_seconds_total: 0.0,
                    runs: Vec::new(),
                },
                (Err(e), None) => {
                    return Err(BenchError(format!(
                        "{}: {e}",
                        tools.mitsuba_python.display()
                    )))
                }
            };
            eprintln!(
                "bench: mitsuba: {}: {variant}: {}",
                done.shot,
                status_string(&result)
            );
            let mut top: BTreeMap<String, (u32, f64, f64)> = BTreeMap::new();
            for run in &result.runs {
                let channels = exr::read_channels(&run.exr)?;
                let rgb = channels.rgb(&run.exr)?;
                if rgb.len() != reference.rgb.len() {
                    return Err(BenchError(format!(
                        "{}: {}x{} image, expected {w}x{h}",
                        run.exr.display(),
                        channels.width,
                        channels.height
                    )));
                }
                let error = compare(&rgb, &reference.rgb, mask.as_deref());
                let entry = top.entry(run.sampler.clone()).or_insert((0, 0.0, 0.0));
                if run.spp >= entry.0 {
                    *entry = (run.spp, error.mean_relative_difference, error.rmse);
                }
                findings.runs.push(BenchRun {
                    shot: name.clone(),
                    frame,
                    width: w,
                    height: h,
                    renderer: "mitsuba".into(),
                    mode: "direct".into(),
                    variant: Some(variant.to_string()),
                    sampler: Some(run.sampler.clone()),
                    budget: Budget::Spp(run.spp),
                    spp: run.spp_actual,
                    seconds: median(&run.seconds),
                    seconds_repeats: run.seconds.clone(),
                    seconds_total: None,
                    rays: None,
                    after_frame: None,
                    error,
                    image: Some(run.exr.clone()),
                    stats: Some(serde_json::json!({
                        "spp_actual": run.spp_actual,
                        "warmup_seconds": run.warmup_seconds,
                    })),
                });
            }
            for (sampler, (spp, mrd, rmse)) in top {
                done.sanity.push(Sanity {
                    variant: variant.to_string(),
                    sampler,
                    spp,
                    mean_relative_difference: mrd,
                    rmse,
                });
            }
            result.warmup_seconds_total = result.runs.iter().filter_map(|r| r.warmup_seconds).sum();
            result.runs.clear();
            done.variants.push(result);
        }
        Ok(())
    }
}
