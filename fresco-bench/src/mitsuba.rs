//! The Mitsuba 3 curve: Mitsuba's `direct` integrator on helico's white-metal
//! override (`tools/white_metals.py`: with F0 = 1 our Schlick Fresnel equals
//! Mitsuba's `roughconductor` with `material: none`), timed by
//! `tools/mitsuba_bench.py` at the same spp ladder for each variant that loads
//! (`scalar_rgb`, `llvm_ad_rgb`) and each sampler (`multijitter`, the strong
//! one, and `independent`). The bench renders our `mis` ladder and reference
//! on the same white-metal shot, and every error (ours and Mitsuba's) is
//! measured with [`fresco::metrics::compare`] against our reference. Pixels
//! whose camera ray hits a mirror (which `direct` does not follow) are masked
//! out of every comparison of this stage, with a one-pixel border; helico has
//! none.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use serde::{Deserialize, Serialize};

use super::record::{BenchRun, Budget, Findings};
use super::{median, mode_runs, reference_for, BenchConfig, BenchError};
use crate::scene_export::{write_scene, MitsubaOptions};
use fresco::metrics::compare;
use fresco::output::exr;
use fresco::render::Mode;
use fresco::scene::Scene;

pub const VARIANTS: [&str; 2] = ["scalar_rgb", "llvm_ad_rgb"];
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

#[derive(Clone, Debug, Serialize)]
pub struct MitsubaSummary {
    pub shot: String,
    pub script: PathBuf,
    pub masked_pixels: usize,
    pub variants: Vec<VariantResult>,
    pub sanity: Vec<Sanity>,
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

/// Runs the Mitsuba stage, adding its runs and reference to `findings`, and
/// returns its summary; a missing piece (no helico, no venv) becomes a note
/// and no summary, not an error.
pub fn stage(
    cfg: &BenchConfig,
    findings: &mut Findings,
) -> Result<Option<MitsubaSummary>, BenchError> {
    let Some(helico) = cfg.shots.iter().find(|s| s.name == "helico") else {
        note(
            findings,
            "Mitsuba curve skipped: it runs on helico, which is not in --shots".into(),
        );
        return Ok(None);
    };
    let root = &cfg.root;
    let mitsuba_python = root.join(".venv-mitsuba/bin/python");
    let usd_python = root.join(".venv/bin/python");
    let script = root.join("tools/mitsuba_bench.py");
    let white_metals = root.join("tools/white_metals.py");
    for (p, what) in [
        (
            &mitsuba_python,
            "the Mitsuba venv (make it with tools/mitsuba_check.sh)",
        ),
        (&usd_python, "the usd-core venv (tools/bootstrap.sh)"),
        (&script, "tools/mitsuba_bench.py"),
        (&white_metals, "tools/white_metals.py"),
    ] {
        if !p.exists() {
            note(
                findings,
                format!("Mitsuba curve skipped: {} is missing ({what})", p.display()),
            );
            return Ok(None);
        }
    }
    let dir = cfg.out_dir.join("mitsuba");
    std::fs::create_dir_all(&dir).map_err(|e| BenchError(format!("{}: {e}", dir.display())))?;
    let name = "helico_white_metals";
    let white = dir.join(format!("{name}.usda"));
    eprintln!(
        "bench: mitsuba: white-metal override of {}",
        helico.path.display()
    );
    let status = Command::new(&usd_python)
        .arg(&white_metals)
        .arg(&helico.path)
        .arg(&white)
        .status()
        .map_err(|e| BenchError(format!("{}: {e}", usd_python.display())))?;
    if !status.success() {
        return Err(BenchError(format!(
            "tools/white_metals.py failed ({status})"
        )));
    }
    let scene = Scene::load(&white)?;
    let frame = cfg.frames[0];
    let reference = reference_for(cfg, &scene, name, frame)?;
    findings.references.push(reference.info.clone());

    let (w, h) = (cfg.width, cfg.height);
    let max_spp = *cfg.ladder.iter().max().unwrap_or(&1);
    let mut scenes = Vec::new();
    let mut mirrors = Vec::new();
    for sampler in SAMPLERS {
        let opts = MitsubaOptions {
            width: w,
            height: h,
            spp: max_spp,
            sampler: sampler.to_string(),
        };
        let export = write_scene(&scene, frame, &dir.join(format!("scene_{sampler}")), &opts)?;
        mirrors = export.mirror_prims.clone();
        scenes.push((sampler, export.xml));
    }
    let mask = (!mirrors.is_empty()).then(|| mirror_mask(&reference.object_id, w, h, &mirrors));
    let masked_pixels = mask
        .as_ref()
        .map_or(0, |m| m.iter().filter(|k| !**k).count());

    // our side on the same shot: mis only
    let ours = mode_runs(
        cfg,
        &scene,
        name,
        frame,
        &reference,
        mask.as_deref(),
        &[Mode::Mis],
    )?;
    findings.runs.extend(ours);

    let runs_dir = dir.join("runs");
    let ladder = cfg
        .ladder
        .iter()
        .map(|n| n.to_string())
        .collect::<Vec<_>>()
        .join(",");
    let mut summary = MitsubaSummary {
        shot: name.to_string(),
        script: script.clone(),
        masked_pixels,
        variants: Vec::new(),
        sanity: Vec::new(),
    };
    for variant in VARIANTS {
        eprintln!("bench: mitsuba: {variant}: running {}", script.display());
        let mut cmd = Command::new(&mitsuba_python);
        cmd.arg(&script)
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
        for (sampler, xml) in &scenes {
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
            (Err(e), None) => return Err(BenchError(format!("{}: {e}", mitsuba_python.display()))),
        };
        eprintln!("bench: mitsuba: {variant}: {}", status_string(&result));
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
                shot: name.to_string(),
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
                error,
                image: Some(run.exr.clone()),
                stats: Some(serde_json::json!({
                    "spp_actual": run.spp_actual,
                    "warmup_seconds": run.warmup_seconds,
                })),
            });
        }
        for (sampler, (spp, mrd, rmse)) in top {
            summary.sanity.push(Sanity {
                variant: variant.to_string(),
                sampler,
                spp,
                mean_relative_difference: mrd,
                rmse,
            });
        }
        result.warmup_seconds_total = result.runs.iter().filter_map(|r| r.warmup_seconds).sum();
        result.runs.clear();
        summary.variants.push(result);
    }
    Ok(Some(summary))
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
