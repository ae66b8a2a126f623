//! USD stages go through `tools/usd_export.py` (usd-core, in the venv that
//! `tools/bootstrap.sh` makes) into a scene JSON in a temporary folder, which
//! is loaded and then removed. `FRESCO_PYTHON` and `FRESCO_USD_EXPORT`
//! override the interpreter and the script.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

use crate::scene::SceneError;

/// True for the USD file extensions.
pub fn is_usd(path: &Path) -> bool {
    matches!(
        path.extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
            .as_deref(),
        Some("usd" | "usda" | "usdc" | "usdz")
    )
}

/// The Python interpreter with usd-core.
pub fn python() -> PathBuf {
    std::env::var_os("FRESCO_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python"))
}

/// The exporter script.
pub fn exporter() -> PathBuf {
    std::env::var_os("FRESCO_USD_EXPORT")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/usd_export.py"))
}

static STRICT: AtomicBool = AtomicBool::new(false);
static CAMERA: Mutex<Option<String>> = Mutex::new(None);

/// With `true`, later exports pass `--strict` to the exporter: what it would
/// warn about (an unsupported light, a subdivision surface, emission, an open
/// shutter) is an error instead (`fresco render/inspect --strict`).
pub fn set_strict(strict: bool) {
    STRICT.store(strict, Ordering::Relaxed);
}

/// With `Some(path)`, later exports render the camera at `path` instead of
/// the render settings' or the first one (`fresco render/inspect --camera`).
pub fn set_camera(camera: Option<&str>) {
    *CAMERA.lock().unwrap_or_else(|e| e.into_inner()) = camera.map(str::to_string);
}

fn camera() -> Option<String> {
    CAMERA.lock().unwrap_or_else(|e| e.into_inner()).clone()
}

/// Exports `shot` into `dir/scene.json` (+ `scene.bin`); returns the JSON path.
pub fn export(shot: &Path, dir: &Path) -> Result<PathBuf, SceneError> {
    if !shot.is_file() {
        return Err(SceneError::Io {
            file: shot.to_path_buf(),
            source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such file"),
        });
    }
    let out = dir.join("scene.json");
    let python = python();
    let mut cmd = Command::new(&python);
    cmd.arg(exporter())
        .arg(shot)
        .arg("-o")
        .arg(&out)
        .args(STRICT.load(Ordering::Relaxed).then_some("--strict"))
        .args(
            camera()
                .map(|c| ["--camera".to_string(), c])
                .into_iter()
                .flatten(),
        )
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    super::export_folder::dies_with_parent(&mut cmd);
    let output = cmd
        .spawn()
        .and_then(|child| {
            super::export_folder::exporter_running(Some(child.id()));
            let output = child.wait_with_output();
            super::export_folder::exporter_running(None);
            output
        })
        .map_err(|e| SceneError::Export {
            file: shot.to_path_buf(),
            stderr: format!(
                "cannot run {} ({e}); run tools/bootstrap.sh or set FRESCO_PYTHON",
                python.display()
            ),
        })?;
    if !output.status.success() {
        return Err(SceneError::Export {
            file: shot.to_path_buf(),
            stderr: String::from_utf8_lossy(&output.stderr)
                .trim_end()
                .to_string(),
        });
    }
    // the exporter's warnings (`FILE: PRIM: FIELD: warning: ...`) are passed on
    let warnings = String::from_utf8_lossy(&output.stderr);
    if !warnings.trim().is_empty() {
        eprintln!("{}", warnings.trim_end());
    }
    Ok(out)
}
