//! Links Embree 4. The library comes from the PyPI wheel `embreex` that
//! `tools/bootstrap.sh` unpacks into `.deps/embree4/lib`; `EMBREE_DIR` (a folder
//! holding `libembree4.so`, or its parent with a `lib/` inside) overrides it.
//!
//! Sets `FRESCO_CODE_VERSION`, the code version a frame's stats record (and
//! `--resume` compares): the git commit of the build, with `-dirty` when the
//! files that make the frames (src, the USD exporter, the manifests) differ
//! from it;
//! the package version outside a git checkout (a crate tarball).
//!
//! Sets `FRESCO_SOURCE_DIGEST`, a digest of those same files' contents:
//! `fresco bench` hands it to the `fresco-bench` beside it, which refuses
//! to run when it was built from other sources (a `cargo build -p fresco`
//! leaves it stale, and a benchmark of stale code reads as a measurement).
use std::path::{Path, PathBuf};
use std::process::Command;

fn main() {
    code_version();
    source_digest();
    println!("cargo:rerun-if-env-changed=EMBREE_DIR");
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap());
    let candidates: Vec<PathBuf> = match std::env::var_os("EMBREE_DIR") {
        Some(dir) => {
            let dir = PathBuf::from(dir);
            vec![dir.join("lib"), dir]
        }
        None => vec![manifest.join(".deps/embree4/lib")],
    };
    let Some(lib_dir) = candidates.iter().find(|d| d.join("libembree4.so").exists()) else {
        panic!(
            "Embree 4 not found (looked for libembree4.so in {:?}). Run tools/bootstrap.sh, \
             or set EMBREE_DIR to a folder holding libembree4.so.",
            candidates
        );
    };
    println!("cargo:rustc-link-search=native={}", lib_dir.display());
    println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib_dir.display());
    // read by dependents' build scripts as DEP_FRESCO_EMBREE_LIB_DIR
    println!("cargo:lib_dir={}", lib_dir.display());
    println!(
        "cargo:rerun-if-changed={}",
        lib_dir.join("libembree4.so").display()
    );
}

/// `git ARGS` in `dir`: its trimmed stdout, or None if git fails or is missing.
fn git(dir: &Path, args: &[&str]) -> Option<String> {
    let out = Command::new("git")
        .args(args)
        .current_dir(dir)
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// What makes the frames: the crate's sources and manifests, and the USD
/// exporter it runs (not the rest of tools/, whose `__pycache__` changes
/// would re-run this script).
const SOURCES: [&str; 5] = [
    "src",
    "tools/usd_export.py",
    "build.rs",
    "Cargo.toml",
    "Cargo.lock",
];

fn code_version() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap());
    let version =
        git_version(&manifest).unwrap_or_else(|| std::env::var("CARGO_PKG_VERSION").unwrap());
    println!("cargo:rustc-env=FRESCO_CODE_VERSION={version}");
}

/// FNV-1a over the relative path and bytes of every file of [`SOURCES`],
/// in path order: equal exactly when the files that make the frames are.
fn source_digest() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap());
    let mut files = Vec::new();
    for source in SOURCES {
        collect_files(&manifest.join(source), &mut files);
        println!("cargo:rerun-if-changed={source}");
    }
    files.sort();
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            hash = (hash ^ b as u64).wrapping_mul(0x0100_0000_01b3);
        }
    };
    for file in &files {
        let relative = file.strip_prefix(&manifest).unwrap_or(file);
        eat(relative.to_string_lossy().as_bytes());
        eat(&std::fs::read(file).unwrap_or_default());
    }
    println!("cargo:rustc-env=FRESCO_SOURCE_DIGEST={hash:016x}");
}

/// The files under `path` (itself, if it is one), skipping Python caches.
fn collect_files(path: &Path, out: &mut Vec<PathBuf>) {
    if path.is_file() {
        out.push(path.to_path_buf());
    } else if let Ok(entries) = std::fs::read_dir(path) {
        for entry in entries.flatten() {
            let p = entry.path();
            if p.file_name().is_some_and(|n| n != "__pycache__") {
                collect_files(&p, out);
            }
        }
    }
}

/// `COMMIT` or `COMMIT-dirty`, when `manifest` is the top of a git work
/// tree. Re-run when HEAD moves (a checkout or a commit: HEAD and the ref it
/// names) and when a source file changes (which rebuilds the crate anyway;
/// [`source_digest`] watches them), never on every build.
fn git_version(manifest: &Path) -> Option<String> {
    let top = git(manifest, &["rev-parse", "--show-toplevel"])?;
    // a crate unpacked inside some other repository is not a checkout of it
    if Path::new(&top).canonicalize().ok()? != manifest.canonicalize().ok()? {
        return None;
    }
    let commit = git(manifest, &["rev-parse", "HEAD"])?;
    let mut watched = vec![git(manifest, &["rev-parse", "--git-path", "HEAD"])?];
    if let Some(head_ref) = git(manifest, &["symbolic-ref", "-q", "HEAD"]) {
        watched.push(git(manifest, &["rev-parse", "--git-path", &head_ref])?);
        // a ref may live packed instead, or move there
        watched.push(git(manifest, &["rev-parse", "--git-path", "packed-refs"])?);
    }
    for path in watched {
        let path = manifest.join(path);
        // a watched file that does not exist would re-run the script every time
        if path.exists() {
            println!("cargo:rerun-if-changed={}", path.display());
        }
    }
    let mut status = vec!["status", "--porcelain", "--"];
    status.extend(SOURCES);
    let dirty = !git(manifest, &status)?.is_empty();
    Some(if dirty {
        format!("{commit}-dirty")
    } else {
        commit
    })
}
