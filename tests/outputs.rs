//! Outputs that cannot clobber each other: every frame's EXR, preview and
//! stats JSON and the shot summary are computed and checked before anything
//! is rendered; a clash (within a frame, across frames, or with an input
//! file) exits 2 naming it and writes nothing.

mod common;

use std::path::Path;
use std::process::Command;

use common::*;

/// Renders the minimal scene at 8x8 with `args`; returns (exit code, stderr).
fn render(scene: &Path, args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_fresco"))
        .arg("render")
        .arg(scene)
        .args(["--res", "8x8", "--spp", "1", "--quiet"])
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

fn assert_clash(scene: &Path, args: &[&str], what: &str) {
    let (code, err) = render(scene, args);
    assert_eq!(code, Some(2), "{args:?}: {err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.starts_with("fresco: error: -o '"), "{err}");
    assert!(err.contains(what), "no '{what}' in: {err}");
}

fn scene(dir: &Path) -> std::path::PathBuf {
    let (scene, bin) = minimal_scene();
    write_scene(dir, &scene, &bin)
}

#[test]
fn an_output_named_like_its_sidecar_is_refused_before_rendering() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene(dir.path());
    let out = dir.path().join("out");
    let o = |name: &str| out.join(name).to_string_lossy().to_string();
    assert_clash(
        &scene,
        &["--frames", "1", "-o", &o("x.json")],
        "EXR and stats JSON",
    );
    assert_clash(
        &scene,
        &["--frames", "1", "-o", &o("x.png")],
        "EXR and PNG preview",
    );
    assert_clash(
        &scene,
        &["--frames", "1-2", "-o", &o("x.exr$F")],
        "frames 1 and 2",
    );
    assert_clash(
        &scene,
        &["--frames", "1-2", "-o", &o("x.####")],
        "frames 1 and 2",
    );
    assert!(!out.exists(), "a refused render wrote {}", out.display());
    // without a preview, a .png EXR name clashes with nothing
    let (code, err) = render(
        &scene,
        &["--frames", "1", "--no-preview", "-o", &o("x.png")],
    );
    assert_eq!(code, Some(0), "{err}");
    assert!(out.join("x.png").is_file() && out.join("x.json").is_file());
}

#[test]
fn an_output_that_is_an_input_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene(dir.path());
    let before = std::fs::read(&scene).unwrap();
    // scene.exr's stats JSON would be scene.json, the shot itself
    let o = dir.path().join("scene.exr").to_string_lossy().to_string();
    assert_clash(&scene, &["--frames", "1", "-o", &o], "is an input");
    // and a frame's EXR that is the geometry sidecar
    let o = dir.path().join("scene.bin").to_string_lossy().to_string();
    assert_clash(
        &scene,
        &["--frames", "1", "--no-preview", "-o", &o],
        "is an input",
    );
    assert_eq!(std::fs::read(&scene).unwrap(), before);
    let mut names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    names.sort();
    assert_eq!(names, ["scene.bin", "scene.json"]);
}

#[test]
fn a_frame_that_cannot_be_written_stops_the_render_with_the_frames_before_it_whole() {
    // frames are written on a thread of their own while the next renders:
    // a failed write must still stop the render, name the file, and leave
    // the earlier frames whole and nothing after it
    let dir = tempfile::tempdir().unwrap();
    let scene = scene(dir.path());
    let out = dir.path().join("out");
    std::fs::create_dir_all(out.join("x.0002.exr")).unwrap();
    let pattern = out.join("x.####.exr").to_string_lossy().to_string();
    let (code, err) = render(&scene, &["--frames", "1-4", "-o", &pattern]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.starts_with("fresco: error: "), "{err}");
    assert!(err.contains("x.0002.exr"), "{err}");
    for name in ["x.0001.exr", "x.0001.png", "x.0001.json"] {
        assert!(out.join(name).is_file(), "{name} missing");
    }
    let mut left: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    left.sort();
    assert_eq!(
        left,
        ["x.0001.exr", "x.0001.json", "x.0001.png", "x.0002.exr"],
        "only frame 1 and the directory in the way"
    );
}

#[test]
fn aovs_and_compression_are_the_users_choice() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene(dir.path());
    let channels = |name: &str, args: &[&str]| -> Vec<String> {
        let exr = dir.path().join(name);
        let o = exr.to_string_lossy().to_string();
        let mut all = vec!["--frames", "1", "-o", &o];
        all.extend_from_slice(args);
        if !args.contains(&"--mode") {
            all.extend(["--mode", "cached"]);
        }
        let (code, err) = render(&scene, &all);
        assert_eq!(code, Some(0), "{args:?}: {err}");
        let mut names: Vec<String> = fresco::output::exr::read_channels(&exr)
            .unwrap()
            .channels
            .into_iter()
            .map(|(n, _)| n)
            .collect();
        names.sort();
        names
    };
    let all = channels("all.exr", &[]);
    // every mode writes what `aov_names` says it has, and nothing else
    for mode in ["mis", "adaptive", "cached"] {
        let parsed = <fresco::render::Mode as clap::ValueEnum>::from_str(mode, false).unwrap();
        let mut want = fresco::render::aov_channels(parsed, None);
        want.sort();
        let got = channels(&format!("{mode}.exr"), &["--mode", mode]);
        assert_eq!(got, want, "{mode}");
    }
    assert!(
        all.len() == 3 + 5 + 5 && all.contains(&"discard".to_string()),
        "{all:?}"
    );
    assert_eq!(channels("none.exr", &["--aovs", "none"]), ["B", "G", "R"]);
    // --resume: a frame written with the same AOVs is finished, one with
    // other AOVs is not
    let modified = || {
        std::fs::metadata(dir.path().join("none.exr"))
            .unwrap()
            .modified()
            .unwrap()
    };
    let before = modified();
    assert_eq!(
        channels("none.exr", &["--aovs", "none", "--resume"]),
        ["B", "G", "R"]
    );
    assert_eq!(modified(), before, "a finished frame was written again");
    assert_eq!(channels("none.exr", &["--resume"]), all);
    assert_eq!(
        channels(
            "some.exr",
            &["--aovs", "N,density", "--exr-compression", "rle"]
        ),
        ["B", "G", "N.X", "N.Y", "N.Z", "R", "density"]
    );
    // the same pixels whatever the compression
    channels("rle.exr", &["--exr-compression", "rle"]);
    let read = |n: &str| {
        fresco::output::exr::read_channels(&dir.path().join(n))
            .unwrap()
            .channels
    };
    assert_eq!(read("all.exr"), read("rle.exr"));
    // an AOV the mode does not have: exit 2 before anything is written
    let bad = dir.path().join("bad.exr").to_string_lossy().to_string();
    let (code, err) = render(
        &scene,
        &[
            "--frames",
            "1",
            "--mode",
            "mis",
            "--aovs",
            "Z,discard",
            "-o",
            &bad,
        ],
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("mode mis has no AOV 'discard'") && err.contains("Z, N, objectId"),
        "{err}"
    );
    assert!(!Path::new(&bad).exists() && !Path::new(&bad.replace(".exr", ".json")).exists());
}
