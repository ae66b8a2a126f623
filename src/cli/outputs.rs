//! Where a render writes: every frame's EXR, PNG preview and stats JSON, and
//! the shot summary. All of them are computed and checked for clashes (with
//! each other, across frames, and with the command's input files) before
//! anything is rendered, so that no output silently replaces another.

use std::path::{Path, PathBuf};

use super::frames::frame_path;
use crate::render::{aov_names, Mode};
use crate::scene::{Material, Scene};

/// The AOVs `--aovs LIST` keeps in `mode`'s EXRs: None for `all` (every
/// one), none of them for `none`, else the names listed (comma-separated,
/// each one of the mode's); an unknown or repeated name is an error that
/// names the mode's AOVs.
pub fn aov_selection(list: &str, mode: Mode) -> Result<Option<Vec<String>>, String> {
    let names = aov_names(mode);
    let known = || format!("{} (or all, none)", names.join(", "));
    match list.trim() {
        "all" => return Ok(None),
        "none" => return Ok(Some(Vec::new())),
        _ => {}
    }
    let mut keep: Vec<String> = Vec::new();
    for name in list.split(',').map(str::trim) {
        if !names.contains(&name) {
            return Err(format!(
                "--aovs '{list}': mode {} has no AOV '{name}'; its AOVs: {}",
                mode.name(),
                known()
            ));
        }
        if keep.iter().any(|k| k == name) {
            return Err(format!("--aovs '{list}': '{name}' is listed twice"));
        }
        keep.push(name.to_string());
    }
    Ok(Some(keep))
}

/// The PNG preview beside an EXR.
pub fn preview_path(exr: &Path) -> PathBuf {
    exr.with_extension("png")
}

/// The stats JSON beside an EXR.
pub fn stats_path(exr: &Path) -> PathBuf {
    exr.with_extension("json")
}

/// The files one frame writes, by what they are.
fn frame_files(pattern: &str, frame: i64, preview: bool) -> Vec<(&'static str, PathBuf)> {
    let exr = PathBuf::from(frame_path(pattern, frame));
    let mut files = vec![("stats JSON", stats_path(&exr))];
    if preview {
        files.push(("PNG preview", preview_path(&exr)));
    }
    files.insert(0, ("EXR", exr));
    files
}

/// The files a render reads: the shot, a scene JSON's geometry sidecar,
/// textures, the dome's map and the `--expect` file.
pub fn input_files(scene: &Scene, expect: Option<&Path>) -> Vec<PathBuf> {
    let mut inputs = vec![scene.source.clone()];
    if let Some(sidecar) = json_sidecar(&scene.source) {
        inputs.push(sidecar);
    }
    for m in &scene.materials {
        if let Material::PreviewSurface {
            diffuse_texture: Some(t),
            ..
        } = m
        {
            inputs.push(t.file.clone());
        }
    }
    inputs.extend(scene.dome.texture.clone());
    inputs.extend(expect.map(Path::to_path_buf));
    inputs
}

/// The `geometry` file a scene JSON names, relative to it.
fn json_sidecar(source: &Path) -> Option<PathBuf> {
    if source.extension()? != "json" {
        return None;
    }
    let text = std::fs::read_to_string(source).ok()?;
    let value: serde_json::Value = serde_json::from_str(&text).ok()?;
    let geometry = value.get("geometry")?.as_str()?;
    Some(source.parent().unwrap_or(Path::new("")).join(geometry))
}

/// One output path as it is compared: absolute, through symlinks when the
/// file exists (an input always does).
fn identity(path: &Path) -> PathBuf {
    std::fs::canonicalize(path)
        .or_else(|_| std::path::absolute(path))
        .unwrap_or_else(|_| path.to_path_buf())
}

/// Checks that the outputs of `frames` are all distinct and none is an
/// input; the message names the pattern, the frames and the two files.
pub fn check(
    pattern: &str,
    frames: &[i64],
    preview: bool,
    inputs: &[PathBuf],
) -> Result<(), String> {
    let clash = |what: String| Err(format!("-o '{pattern}': {what}"));
    let inputs: Vec<PathBuf> = inputs.iter().map(|p| identity(p)).collect();
    let summary = summary_path(pattern);
    let summary_id = identity(&summary);
    if let Some(i) = inputs.iter().position(|p| *p == summary_id) {
        return clash(format!(
            "the shot summary {} is an input of the render ({})",
            summary.display(),
            inputs[i].display()
        ));
    }
    // Within one frame the files must differ; across frames the EXRs differ
    // by their frame token, and the files derived from them (same name, other
    // extension) differ as long as the token is not in the extension.
    if let [a, b, ..] = frames {
        let (ea, eb) = (frame_path(pattern, *a), frame_path(pattern, *b));
        let (sa, sb) = (stats_path(Path::new(&ea)), stats_path(Path::new(&eb)));
        if sa == sb {
            return clash(format!(
                "frames {a} and {b} would both write the stats JSON {} (the frame token must come before the extension)",
                sa.display()
            ));
        }
    }
    for &f in frames {
        let files = frame_files(pattern, f, preview);
        for (i, (kind, path)) in files.iter().enumerate() {
            if let Some((other, _)) = files[..i].iter().find(|(_, p)| p == path) {
                return clash(format!(
                    "frame {f}'s {other} and {kind} are both {}",
                    path.display()
                ));
            }
            if *path == summary {
                return clash(format!(
                    "frame {f}'s {kind} is the shot summary {}",
                    path.display()
                ));
            }
            // only a file that exists can be an input
            if path.exists() {
                let id = identity(path);
                if inputs.contains(&id) {
                    return clash(format!(
                        "frame {f}'s {kind} {} is an input of the render",
                        path.display()
                    ));
                }
            }
        }
    }
    Ok(())
}

/// `out/shot.####.exr` -> `out/shot.summary.json`.
pub fn summary_path(pattern: &str) -> PathBuf {
    let p = Path::new(pattern);
    let stem = p
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let cut = stem.find(['#', '$']).unwrap_or(stem.len());
    let base = stem[..cut].trim_end_matches(['.', '_', '-']);
    let base = if base.is_empty() { "shot" } else { base };
    p.with_file_name(format!("{base}.summary.json"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aov_lists_are_checked_against_the_mode() {
        assert_eq!(aov_selection("all", Mode::Cached), Ok(None));
        assert_eq!(aov_selection("none", Mode::Mis), Ok(Some(vec![])));
        assert_eq!(
            aov_selection("Z, density", Mode::Adaptive),
            Ok(Some(vec!["Z".to_string(), "density".to_string()]))
        );
        // `mis` has no sparse AOVs, `adaptive` no cache AOV
        let e = aov_selection("Z,density", Mode::Mis).unwrap_err();
        assert!(
            e.contains("mode mis has no AOV 'density'") && e.contains("Z, N, objectId"),
            "{e}"
        );
        assert!(aov_selection("discard", Mode::Adaptive).is_err());
        assert!(aov_selection("discard", Mode::Cached).is_ok());
        assert!(aov_selection("Z,Z", Mode::Mis)
            .unwrap_err()
            .contains("twice"));
        assert!(aov_selection("", Mode::Mis).is_err());
    }

    #[test]
    fn clashes_are_named() {
        let none: &[PathBuf] = &[];
        assert!(check("out/x.####.exr", &[1, 2], true, none).is_ok());
        let e = check("out/x.json", &[1], true, none).unwrap_err();
        assert!(e.contains("EXR and stats JSON"), "{e}");
        let e = check("out/x.png", &[1], true, none).unwrap_err();
        assert!(e.contains("EXR and PNG preview"), "{e}");
        assert!(check("out/x.png", &[1], false, none).is_ok());
        let e = check("out/x.exr$F", &[1, 2], true, none).unwrap_err();
        assert!(e.contains("frames 1 and 2"), "{e}");
        let summary = [PathBuf::from("out/x.summary.json")];
        let e = check("out/x.####.exr", &[1], true, &summary).unwrap_err();
        assert!(e.contains("shot summary"), "{e}");
    }
}
