//! Converged references, rendered once and cached on disk under `DIR/refs/`.
//!
//! The cache key is a 64-bit FNV-1a hash of:
//! - the bytes of every file the shot depends on that can be found cheaply:
//!   the shot file itself, every `@asset@` path of a text USD layer
//!   (sublayers, references, textures; followed recursively through `.usda`
//!   layers), the dome texture and every material texture of the loaded
//!   [`Scene`], and a scene JSON's `.bin` sidecar; each as (file name, hash of
//!   the bytes), so moving the checkout does not invalidate the cache;
//! - the reference's [`RenderParams`] as JSON (every field, so parameters
//!   that modes add later are part of the key without edits) and the frame;
//! - the code version, [`code_version`]: the crate version plus a hash of the
//!   running `fresco` binary's own bytes. This needs no `build.rs` and no git
//!   (a git HEAD would miss uncommitted edits); any rebuild that changes the
//!   binary renders new references, which is conservative but never stale.
//!
//! A reference is stored as `NAME_fFRAME_WxH_misSPP_KEY.exr` (beauty + AOVs)
//! with a `.json` beside it (the key's inputs and the render's stats); it is
//! reused when a file with the same key exists.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Instant;

use serde::Serialize;

use super::record::ReferenceInfo;
use super::BenchError;
use fresco::output::exr;
use fresco::render::{RenderParams, Renderer};
use fresco::scene::{Material, Scene};

/// 64-bit FNV-1a.
#[derive(Clone, Copy, Debug)]
pub struct Fnv64(u64);

impl Default for Fnv64 {
    fn default() -> Self {
        Fnv64(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv64 {
    pub fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    /// A length-prefixed field, so that ("ab", "c") and ("a", "bc") differ.
    pub fn field(&mut self, bytes: &[u8]) {
        self.write(&(bytes.len() as u64).to_le_bytes());
        self.write(bytes);
    }

    pub fn finish(&self) -> u64 {
        self.0
    }
}

pub fn hash_bytes(bytes: &[u8]) -> u64 {
    let mut h = Fnv64::default();
    h.write(bytes);
    h.finish()
}

/// `fresco VERSION exe HASH`: the crate version and a hash of the running
/// binary's bytes (computed once per process).
pub fn code_version() -> String {
    static VERSION: OnceLock<String> = OnceLock::new();
    VERSION
        .get_or_init(|| {
            let exe = std::env::current_exe()
                .ok()
                .and_then(|p| std::fs::read(p).ok())
                .map_or("unknown".to_string(), |b| {
                    format!("{:016x}", hash_bytes(&b))
                });
            format!("fresco {} exe {exe}", env!("CARGO_PKG_VERSION"))
        })
        .clone()
}

/// A file the reference depends on: its name and the hash of its bytes.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct FileDigest {
    pub name: String,
    pub hash: String,
}

/// `@path@` asset paths of a text USD layer (not `@@@`-quoted ones).
fn usda_assets(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find('@') {
        let after = &rest[i + 1..];
        if after.starts_with("@@") {
            // a triple-quoted asset: skip to its closing @@@
            match after[2..].find("@@@") {
                Some(j) => {
                    rest = &after[2 + j + 3..];
                    continue;
                }
                None => break,
            }
        }
        match after.find('@') {
            Some(j) => {
                let path = &after[..j];
                if !path.is_empty() && !path.contains('\n') {
                    out.push(path.to_string());
                }
                rest = &after[j + 1..];
            }
            None => break,
        }
    }
    out
}

fn is_text_usd(path: &Path) -> bool {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    (ext == "usda" || ext == "usd") && std::fs::read(path).is_ok_and(|b| b.starts_with(b"#usda"))
}

/// Every file the shot depends on that can be found cheaply (see the module doc).
pub fn shot_files(scene: &Scene) -> Vec<PathBuf> {
    let mut seen = BTreeSet::new();
    let mut stack = vec![scene.source.clone()];
    while let Some(path) = stack.pop() {
        let Ok(canonical) = std::fs::canonicalize(&path) else {
            continue;
        };
        if !canonical.is_file() || !seen.insert(canonical.clone()) {
            continue;
        }
        if is_text_usd(&canonical) {
            if let Ok(text) = std::fs::read_to_string(&canonical) {
                let dir = canonical.parent().unwrap_or(Path::new("/")).to_path_buf();
                for a in usda_assets(&text) {
                    let p = Path::new(&a);
                    stack.push(if p.is_absolute() {
                        p.to_path_buf()
                    } else {
                        dir.join(p)
                    });
                }
            }
        }
    }
    let source = &scene.source;
    if source.extension().is_some_and(|e| e == "json") {
        let bin = source.with_extension("bin");
        if let Ok(c) = std::fs::canonicalize(bin) {
            seen.insert(c);
        }
    }
    let mut extra: Vec<PathBuf> = scene.dome.texture.iter().cloned().collect();
    for m in &scene.materials {
        if let Material::PreviewSurface {
            diffuse_texture: Some(t),
            ..
        } = m
        {
            extra.push(t.file.clone());
        }
    }
    for p in extra {
        if let Ok(c) = std::fs::canonicalize(p) {
            if c.is_file() {
                seen.insert(c);
            }
        }
    }
    seen.into_iter().collect()
}

/// Name and content hash of each file, in the given order.
pub fn digest_files(paths: &[PathBuf]) -> Result<Vec<FileDigest>, BenchError> {
    paths
        .iter()
        .map(|p| {
            let bytes = std::fs::read(p)
                .map_err(|e| BenchError(format!("{}: cannot read: {e}", p.display())))?;
            Ok(FileDigest {
                name: p
                    .file_name()
                    .map_or(String::new(), |n| n.to_string_lossy().to_string()),
                hash: format!("{:016x}", hash_bytes(&bytes)),
            })
        })
        .collect()
}

/// The key of a reference: 16 hex digits.
pub fn reference_key(
    files: &[FileDigest],
    params: &RenderParams,
    frame: i64,
    code_version: &str,
) -> String {
    // by name and hash, not by where the files are: the same shot in
    // another folder (or found in another order) has the same key
    let mut files: Vec<&FileDigest> = files.iter().collect();
    files.sort_by(|a, b| (&a.name, &a.hash).cmp(&(&b.name, &b.hash)));
    let mut h = Fnv64::default();
    h.field(b"fresco-bench-reference-v1");
    for f in files {
        h.field(f.name.as_bytes());
        h.field(f.hash.as_bytes());
    }
    let params = serde_json::to_string(params).unwrap_or_default();
    h.field(params.as_bytes());
    h.field(&frame.to_le_bytes());
    h.field(code_version.as_bytes());
    format!("{:016x}", h.finish())
}

/// A reference image in memory.
pub struct Reference {
    pub rgb: Vec<[f32; 3]>,
    /// Prim index per pixel (`-1`: background), for masks.
    pub object_id: Vec<f32>,
    pub info: ReferenceInfo,
}

#[derive(Serialize)]
struct Sidecar<'a> {
    key: &'a str,
    shot: String,
    frame: i64,
    params: &'a RenderParams,
    files: &'a [FileDigest],
    code_version: &'a str,
    seconds: f64,
    stats: &'a fresco::render::FrameStats,
}

/// The reference of `(scene, frame, params)`: read from `dir` when a file
/// with its key exists, else rendered and stored there.
pub fn reference(
    scene: &Scene,
    name: &str,
    frame: i64,
    params: &RenderParams,
    dir: &Path,
) -> Result<Reference, BenchError> {
    let files = digest_files(&shot_files(scene))?;
    let version = code_version();
    let key = reference_key(&files, params, frame, &version);
    let path = dir.join(format!(
        "{name}_f{frame}_{}x{}_mis{}_{key}.exr",
        params.width, params.height, params.sampling.spp
    ));
    let sidecar = path.with_extension("json");
    let mut info = ReferenceInfo {
        shot: name.to_string(),
        frame,
        width: params.width,
        height: params.height,
        spp: params.sampling.spp,
        seed: params.sampling.seed,
        key: key.clone(),
        path: path.clone(),
        cached: false,
        seconds: 0.0,
    };
    if path.is_file() {
        if let Ok(channels) = exr::read_channels(&path) {
            let rgb = channels.rgb(&path);
            let ids = channels.get("objectId").map(<[f32]>::to_vec);
            if let (Ok(rgb), Some(object_id)) = (rgb, ids) {
                if rgb.len() == params.width * params.height {
                    info.cached = true;
                    info.seconds = std::fs::read_to_string(&sidecar)
                        .ok()
                        .and_then(|s| serde_json::from_str::<serde_json::Value>(&s).ok())
                        .and_then(|v| v["seconds"].as_f64())
                        .unwrap_or(0.0);
                    return Ok(Reference {
                        rgb,
                        object_id,
                        info,
                    });
                }
            }
        }
        eprintln!(
            "bench: {} is unreadable: rendering it again",
            path.display()
        );
    }
    let start = Instant::now();
    let mut renderer = Renderer::new(scene, params.clone())?;
    let rendered = renderer.render(frame)?;
    info.seconds = start.elapsed().as_secs_f64();
    exr::write_frame(&path, &rendered.image)?;
    let text = serde_json::to_string_pretty(&Sidecar {
        key: &key,
        shot: scene.source.display().to_string(),
        frame,
        params,
        files: &files,
        code_version: &version,
        seconds: info.seconds,
        stats: &rendered.stats,
    })
    .map_err(|e| BenchError(e.to_string()))?;
    fresco::output::write_atomically(&sidecar, |tmp| {
        std::fs::write(tmp, text + "\n").map_err(|e| e.to_string())
    })?;
    let object_id = rendered
        .image
        .aovs
        .iter()
        .find(|a| a.name == "objectId")
        .map(|a| a.data.clone())
        .unwrap_or_else(|| vec![-1.0; params.width * params.height]);
    Ok(Reference {
        rgb: rendered.image.rgb,
        object_id,
        info,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use fresco::render::Mode;

    fn files() -> Vec<FileDigest> {
        vec![
            FileDigest {
                name: "helico.usda".into(),
                hash: "0123456789abcdef".into(),
            },
            FileDigest {
                name: "sky_lamps.exr".into(),
                hash: "fedcba9876543210".into(),
            },
        ]
    }

    fn params(spp: u32) -> RenderParams {
        RenderParams {
            mode: Mode::Mis,
            width: 160,
            height: 90,
            sampling: fresco::sampling::SamplingSettings {
                spp,
                seed: 7919,
                ..Default::default()
            },
            ..RenderParams::default()
        }
    }

    #[test]
    fn key_is_stable_for_the_same_inputs() {
        let a = reference_key(&files(), &params(512), 1, "fresco 0.1.0 exe 1");
        let b = reference_key(&files(), &params(512), 1, "fresco 0.1.0 exe 1");
        assert_eq!(a, b);
        assert_eq!(a.len(), 16);
        assert!(a.chars().all(|c| c.is_ascii_hexdigit()));
    }

    #[test]
    fn key_does_not_depend_on_file_order() {
        let mut reversed = files();
        reversed.reverse();
        assert_eq!(
            reference_key(&files(), &params(512), 1, "v1"),
            reference_key(&reversed, &params(512), 1, "v1")
        );
    }

    #[test]
    fn key_changes_with_every_input() {
        let base = reference_key(&files(), &params(512), 1, "v1");
        let mut p = params(512);
        p.width = 161;
        let mut other_seed = params(512);
        other_seed.sampling.seed = 1;
        let mut changed_file = files();
        changed_file[1].hash = "fedcba9876543211".into();
        let variants = [
            reference_key(&files(), &params(4096), 1, "v1"),
            reference_key(&files(), &p, 1, "v1"),
            reference_key(&files(), &other_seed, 1, "v1"),
            reference_key(&files(), &params(512), 2, "v1"),
            reference_key(&files(), &params(512), 1, "v2"),
            reference_key(&changed_file, &params(512), 1, "v1"),
            reference_key(&files()[..1], &params(512), 1, "v1"),
        ];
        for (i, k) in variants.iter().enumerate() {
            assert_ne!(&base, k, "variant {i} did not change the key");
        }
    }

    #[test]
    fn fnv_known_values_and_fields() {
        // FNV-1a 64 test vectors
        assert_eq!(hash_bytes(b""), 0xcbf29ce484222325);
        assert_eq!(hash_bytes(b"a"), 0xaf63dc4c8601ec8c);
        let (mut x, mut y) = (Fnv64::default(), Fnv64::default());
        x.field(b"ab");
        x.field(b"c");
        y.field(b"a");
        y.field(b"bc");
        assert_ne!(x.finish(), y.finish());
    }

    #[test]
    fn usda_asset_paths() {
        let text = "#usda 1.0\n(\n subLayers = [@/abs/shot.usda@]\n)\n\
                    asset inputs:file = @../textures/checker.png@\n\
                    string doc = \"mail me @ home\"\n\
                    asset x = @@@odd@path@@@\n";
        let assets = usda_assets(text);
        assert_eq!(assets[0], "/abs/shot.usda");
        assert_eq!(assets[1], "../textures/checker.png");
        assert!(!assets.iter().any(|a| a.contains("odd")));
    }

    #[test]
    fn shot_files_follow_fixture_references() {
        // the workspace root, where the fixtures are
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
        let shot = root.join("fixtures/shots/killeroo.usda");
        assert!(shot.is_file(), "{}", shot.display());
        let text = std::fs::read_to_string(&shot).unwrap();
        let dir = shot.parent().unwrap();
        let found: Vec<_> = usda_assets(&text)
            .iter()
            .map(|a| std::fs::canonicalize(dir.join(a)).unwrap())
            .collect();
        assert!(found.iter().any(|p| p.ends_with("textures/checker.png")));
        assert!(found.iter().any(|p| p.ends_with("envmaps/sky_lamps.exr")));
    }
}
