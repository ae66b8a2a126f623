//! Exit codes that tell the truth: a frame whose pixels came out non-finite
//! (zeroed by the clamp) fails the render (exit 1) unless the user allows
//! it, and `--expect` rules the mode cannot meet are a usage error (exit 2).

mod common;

use std::path::Path;
use std::process::Command;

use common::*;
use serde_json::json;

fn render(scene: &Path, out: &Path, args: &[&str]) -> (Option<i32>, String) {
    let o = out.join("f.####.exr");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_fresco"));
    cmd.arg("render")
        .arg(scene)
        .args(["--frames", "1", "--res", "16x16", "--spp", "1"])
        .args(["--quiet", "--no-preview", "-o", o.to_str().unwrap()])
        .args(args);
    if !args.contains(&"--mode") {
        cmd.args(["--mode", "mis"]);
    }
    let out = cmd.output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

/// The minimal quad turned to face the camera (at z = -3, filling the view)
/// under a texture whose texels times its scale overflow f32.
fn overflowing_scene(dir: &Path) -> std::path::PathBuf {
    write_grey_exr(&dir.join("hot.exr"), 2, 2, |_, _| 1e38);
    let (mut scene, bin) = minimal_scene();
    scene["prims"][0]["xform"]["matrices"] = json!([[
        1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, -1.0, 0.0, 0.0, -0.5, 0.5, -3.0, 1.0
    ]]);
    scene["materials"][0]["diffuseTexture"] =
        json!({"file": "hot.exr", "scale": [1e38, 1e38, 1e38, 1.0]});
    write_scene(dir, &scene, &bin)
}

#[test]
fn non_finite_pixels_fail_the_render_unless_allowed() {
    let dir = tempfile::tempdir().unwrap();
    let scene = overflowing_scene(dir.path());
    let out = dir.path().join("out");
    let (code, err) = render(&scene, &out, &[]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("frame 1: ") && err.contains("non-finite pixels"),
        "{err}"
    );
    // the frame is still written, with the non-finite pixels zeroed and counted
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("f.0001.json")).unwrap()).unwrap();
    assert!(stats["nonfinite_pixels"].as_u64().unwrap() > 0, "{stats}");
    let (code, err) = render(&scene, &out, &["--allow-nonfinite"]);
    assert_eq!(code, Some(0), "{err}");
    // a finite scene is not affected
    let (scene, bin) = minimal_scene();
    let finite = tempfile::tempdir().unwrap();
    let path = write_scene(finite.path(), &scene, &bin);
    let (code, err) = render(&path, &finite.path().join("out"), &[]);
    assert_eq!(code, Some(0), "{err}");
}

#[test]
fn expect_rules_the_mode_cannot_meet_are_a_usage_error() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, bin) = minimal_scene();
    let scene = write_scene(dir.path(), &scene, &bin);
    let expect = dir.path().join("expect.json");
    let out = dir.path().join("out");
    for (rule, mode, field) in [
        (json!({"min_reuse_ratio": 0.5}), "mis", "min_reuse_ratio"),
        (
            json!({"min_reuse_ratio": 0.5}),
            "adaptive",
            "min_reuse_ratio",
        ),
        (
            json!({"max_shaded_fraction": 0.5}),
            "mis",
            "max_shaded_fraction",
        ),
    ] {
        std::fs::write(&expect, json!({"rules": [rule]}).to_string()).unwrap();
        let e = expect.to_str().unwrap();
        let (code, err) = render(&scene, &out, &["--mode", mode, "--expect", e]);
        assert_eq!(code, Some(2), "{mode} {field}: {err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(&format!("rules[0].{field}")), "{err}");
        assert!(!out.exists(), "a refused render wrote output");
    }
    // the same rules in a mode that produces the statistic run
    std::fs::write(
        &expect,
        json!({"rules": [{"max_shaded_fraction": 1.0}]}).to_string(),
    )
    .unwrap();
    let e = expect.to_str().unwrap();
    let (code, err) = render(&scene, &out, &["--mode", "adaptive", "--expect", e]);
    assert_eq!(code, Some(0), "{err}");
}
