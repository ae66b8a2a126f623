//! `--resume`: which frames an earlier run of the same command finished.
//!
//! A frame is finished only when its stats JSON parses and was written by a
//! run with this command's parameters (frame, mode, resolution, spp, seed and
//! code version) and its EXR reads back at that size with the channels the
//! mode writes. Anything else (a 0-byte EXR, garbage JSON, a frame of another
//! `--res`) is rendered again. Temporary files that killed runs left beside
//! the outputs are removed first.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::frames::frame_path;
use super::outputs::stats_path;
use crate::render::{aov_channels, FrameStats, RenderParams};

/// The version of the code that rendered a frame, written into its stats:
/// the git commit of the build (`-dirty` if its sources differed from it),
/// else the package version (`build.rs`).
pub const CODE_VERSION: &str = env!("FRESCO_CODE_VERSION");

/// A frame's stats JSON: the renderer's stats plus what `--resume` needs to
/// tell which command wrote them.
#[derive(Serialize)]
pub struct StatsRecord<'a> {
    #[serde(flatten)]
    pub stats: &'a FrameStats,
    pub seed: u32,
    pub version: &'static str,
    /// Every render setting, as a digest: a frame written with another
    /// `--quality`, `--nmax`, `--fmax`, refinement or cache setting is not
    /// this command's.
    pub params_digest: String,
}

impl<'a> StatsRecord<'a> {
    pub fn new(stats: &'a FrameStats, params: &RenderParams) -> StatsRecord<'a> {
        StatsRecord {
            stats,
            seed: params.sampling.seed,
            version: CODE_VERSION,
            params_digest: params_digest(params),
        }
    }
}

/// FNV-1a (64 bits, stable across builds and toolchains) of the settings'
/// JSON.
pub fn params_digest(params: &RenderParams) -> String {
    let text = serde_json::to_string(params).unwrap_or_default();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// True when frame `frame`'s outputs at `exr` are complete and were written
/// with `params` and the AOVs `aovs` (None: all).
pub fn is_finished(exr: &Path, frame: i64, params: &RenderParams, aovs: Option<&[String]>) -> bool {
    stats_match(&stats_path(exr), frame, params) && exr_matches(exr, params, aovs)
}

fn stats_match(path: &Path, frame: i64, p: &RenderParams) -> bool {
    let Ok(text) = std::fs::read_to_string(path) else {
        return false;
    };
    let Ok(stats) = serde_json::from_str::<serde_json::Value>(&text) else {
        return false;
    };
    let expected = [
        ("frame", serde_json::json!(frame)),
        ("mode", serde_json::to_value(p.mode).unwrap_or_default()),
        ("width", serde_json::json!(p.width)),
        ("height", serde_json::json!(p.height)),
        ("spp", serde_json::json!(p.sampling.spp)),
        ("seed", serde_json::json!(p.sampling.seed)),
        ("version", serde_json::json!(CODE_VERSION)),
        ("params_digest", serde_json::json!(params_digest(p))),
    ];
    expected
        .iter()
        .all(|(field, value)| stats.get(field) == Some(value))
}

fn exr_matches(path: &Path, p: &RenderParams, aovs: Option<&[String]>) -> bool {
    let Ok(image) = crate::output::exr::read_channels(path) else {
        return false;
    };
    let mut found: Vec<&str> = image.channels.iter().map(|(n, _)| n.as_str()).collect();
    let wanted = aov_channels(p.mode, aovs);
    let mut wanted: Vec<&str> = wanted.iter().map(String::as_str).collect();
    found.sort_unstable();
    wanted.sort_unstable();
    image.width == p.width
        && image.height == p.height
        && found == wanted
        && image
            .channels
            .iter()
            .all(|(_, data)| data.len() == p.width * p.height)
}

/// Removes the temporary files (`.NAME.tmp-PID`, see
/// [`crate::output::write_atomically`]) whose writer is no longer running,
/// in every folder the frames write to.
pub fn remove_stale_temporaries(pattern: &str, frames: &[i64]) {
    // only where process ids can be looked up
    if !Path::new("/proc/self").exists() {
        return;
    }
    let folders: BTreeSet<PathBuf> = frames
        .iter()
        .map(|&f| {
            let exr = PathBuf::from(frame_path(pattern, f));
            exr.parent()
                .filter(|d| !d.as_os_str().is_empty())
                .unwrap_or(Path::new("."))
                .to_path_buf()
        })
        .collect();
    for folder in folders {
        let Ok(entries) = std::fs::read_dir(&folder) else {
            continue;
        };
        for entry in entries.flatten() {
            let name = entry.file_name();
            let Some(pid) = name.to_str().and_then(temporary_writer) else {
                continue;
            };
            if !Path::new("/proc").join(pid.to_string()).exists() {
                let _ = std::fs::remove_file(entry.path());
            }
        }
    }
}

/// The writer's process id of a temporary file name `.NAME.tmp-PID`.
fn temporary_writer(name: &str) -> Option<u32> {
    let rest = name.strip_prefix('.')?;
    let (stem, pid) = rest.rsplit_once(".tmp-")?;
    if stem.is_empty() {
        return None;
    }
    pid.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temporary_names() {
        assert_eq!(temporary_writer(".h.0001.exr.tmp-4242"), Some(4242));
        assert_eq!(temporary_writer("h.0001.exr"), None);
        assert_eq!(temporary_writer(".h.0001.exr.tmp-x"), None);
        assert_eq!(temporary_writer("..tmp-12"), None);
    }
}
