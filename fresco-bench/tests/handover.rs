//! `fresco bench` and `fresco mitsuba` hand over to this crate's binary
//! beside `fresco` (the README's commands): a workspace test, since both
//! binaries are built into the same folder by `cargo test --release`.

use std::path::{Path, PathBuf};
use std::process::Command;

fn bench_binary() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_fresco-bench"))
}

/// The `fresco` binary of the same build.
fn fresco() -> PathBuf {
    let path = bench_binary().with_file_name(format!("fresco{}", std::env::consts::EXE_SUFFIX));
    assert!(
        path.is_file(),
        "{} not built: run `cargo test --release` at the workspace root",
        path.display()
    );
    path
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

#[test]
fn fresco_bench_help_is_the_bench_crates() {
    let out = Command::new(fresco())
        .args(["bench", "--help"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("fresco-bench run"), "{text}");
    assert!(text.contains("--quick"), "{text}");
}

#[test]
fn fresco_mitsuba_writes_a_scene_through_the_bench_crate() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(fresco())
        .arg("mitsuba")
        .arg(repo().join("fixtures/shots/static.usda"))
        .args(["--frame", "1", "--res", "16x9", "--spp", "4", "-o"])
        .arg(dir.path().join("scene"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let xml = std::fs::read_to_string(dir.path().join("scene/scene.xml")).unwrap();
    assert!(xml.contains("<scene"), "{xml}");
    assert!(dir.path().join("scene/export.json").is_file());
}

#[test]
fn bad_input_keeps_its_exit_code_through_the_handover() {
    let out = Command::new(fresco())
        .args(["mitsuba", "no/such/shot.usda", "--frame", "1", "-o"])
        .arg(std::env::temp_dir().join("fresco-handover-unused"))
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
