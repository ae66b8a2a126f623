//! Outputs: EXR frames (beauty plus AOV layers), tone-mapped PNG previews, and
//! the atomic-write rule every file follows (write a temporary name in the
//! same folder, then rename: an interrupted render never leaves a partial file).

pub mod exr;
pub mod png;

use std::path::{Path, PathBuf};

/// An output that could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{}: cannot write: {message}", path.display())]
    Write { path: PathBuf, message: String },
    #[error("{}: cannot read: {message}", path.display())]
    Read { path: PathBuf, message: String },
}

/// One named image plane set: `components` channel names (e.g. `["X","Y","Z"]`)
/// interleaved per pixel in `data`.
#[derive(Clone, Debug)]
pub struct Aov {
    pub name: String,
    pub components: Vec<&'static str>,
    pub data: Vec<f32>,
}

impl Aov {
    pub fn scalar(name: &str, data: Vec<f32>) -> Aov {
        Aov {
            name: name.to_string(),
            components: vec![""],
            data,
        }
    }

    pub fn vector(name: &str, data: Vec<f32>) -> Aov {
        Aov {
            name: name.to_string(),
            components: VECTOR_COMPONENTS.to_vec(),
            data,
        }
    }
}

/// The components of a vector AOV, its EXR channels `NAME.X` and so on.
pub const VECTOR_COMPONENTS: [&str; 3] = ["X", "Y", "Z"];

/// A rendered frame: linear RGB beauty plus AOVs, row 0 at the top.
#[derive(Clone, Debug)]
pub struct FrameImage {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<[f32; 3]>,
    pub aovs: Vec<Aov>,
}

impl FrameImage {
    pub fn new(width: usize, height: usize) -> FrameImage {
        FrameImage {
            width,
            height,
            rgb: vec![[0.0; 3]; width * height],
            aovs: Vec::new(),
        }
    }
}

/// Writes through `write` to a temporary sibling of `path`, then renames it
/// into place; on failure nothing is left behind.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), String>,
) -> Result<(), OutputError> {
    let err = |message: String| OutputError::Write {
        path: path.to_path_buf(),
        message,
    };
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)
        .map_err(|e| err(format!("cannot create folder {}: {e}", dir.display())))?;
    let name = path
        .file_name()
        .ok_or_else(|| err("not a file path".into()))?
        .to_string_lossy();
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    if let Err(message) = write(&tmp) {
        let _ = std::fs::remove_file(&tmp);
        return Err(err(message));
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        err(e.to_string())
    })
}

/// Writes `text` to `path`, atomically ([`write_atomically`]).
pub fn write_text(path: &Path, text: &str) -> Result<(), OutputError> {
    write_atomically(path, |tmp| {
        std::fs::write(tmp, text).map_err(|e| e.to_string())
    })
}

/// Largest side of an image texture or environment map, in texels.
pub const MAX_IMAGE_SIDE: usize = 1 << 15;

/// Largest decoded image: texels are held as f32 RGB (12 bytes each), and a
/// file's header may claim any size however few bytes follow it.
pub const MAX_IMAGE_BYTES: u64 = 1 << 31;

/// Refuses an image size before anything is allocated for it.
pub fn check_image_size(width: usize, height: usize) -> Result<(), String> {
    if width > MAX_IMAGE_SIDE || height > MAX_IMAGE_SIDE {
        return Err(format!(
            "{width}x{height} texels: a side is larger than {MAX_IMAGE_SIDE}"
        ));
    }
    let bytes = width as u64 * height as u64 * 12;
    if bytes > MAX_IMAGE_BYTES {
        return Err(format!(
            "{width}x{height} texels decode to {bytes} bytes, more than {MAX_IMAGE_BYTES}"
        ));
    }
    Ok(())
}
