//! The stage's UsdRenderSettings choose the camera and the resolution, as
//! husk does; `--camera` and `--res` override them; a camera path that names
//! no camera is an error naming the file, the prim and the field (exit 2).

mod common;

use std::path::{Path, PathBuf};
use std::process::Output;

use common::*;
use serde_json::Value;

fn fresco(args: &[&str]) -> Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_fresco"))
        .args(args)
        .output()
        .expect("fresco runs")
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).to_string()
}

/// `fresco inspect --json SHOT ARGS...`: the camera path, the settings' path
/// and resolution.
fn inspect(shot: &Path, args: &[&str]) -> (String, Value) {
    let mut all = vec!["inspect", "--json", shot.to_str().unwrap()];
    all.extend(args);
    let out = fresco(&all);
    assert!(out.status.success(), "inspect {args:?}: {}", stderr(&out));
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    (
        report["camera"]["path"].as_str().unwrap().to_string(),
        report["render_settings"].clone(),
    )
}

/// Renders frame 1 (mis, 4 spp) into `dir/NAME.0001.exr`; returns the EXR.
fn render(shot: &Path, dir: &Path, name: &str, args: &[&str]) -> fresco::output::exr::ExrChannels {
    let pattern = dir.join(format!("{name}.####.exr"));
    let mut all = vec![
        "render",
        shot.to_str().unwrap(),
        "--mode",
        "mis",
        "--spp",
        "4",
        "--frames",
        "1",
        "--quiet",
        "--no-preview",
        "-o",
        pattern.to_str().unwrap(),
    ];
    all.extend(args);
    let out = fresco(&all);
    assert!(out.status.success(), "render {args:?}: {}", stderr(&out));
    let exr = dir.join(format!("{name}.0001.exr"));
    fresco::output::exr::read_channels(&exr).unwrap_or_else(|e| panic!("{e}"))
}

fn beauty(exr: &fresco::output::exr::ExrChannels) -> Vec<f32> {
    exr.channels
        .iter()
        .filter(|(n, _)| n == "R" || n == "G" || n == "B")
        .flat_map(|(_, v)| v.iter().copied())
        .collect()
}

#[test]
fn render_settings_pick_the_camera_and_resolution_and_the_flags_override_them() {
    // cameras.usda: its doc string; renderSettingsPrimPath names /Render/Final
    let path = shot("cameras.usda");
    let (camera, settings) = inspect(&path, &[]);
    assert_eq!(
        camera, "/World/CloseUp",
        "the settings' camera, not the first"
    );
    assert_eq!(settings["path"], "/Render/Final");
    assert_eq!(settings["resolution"], serde_json::json!([48, 27]));
    let (camera, _) = inspect(&path, &["--camera", "/World/Wide"]);
    assert_eq!(camera, "/World/Wide");

    let dir = tempfile::tempdir().unwrap();
    let settings = render(&path, dir.path(), "settings", &[]);
    assert_eq!((settings.width, settings.height), (48, 27));
    let wide = render(&path, dir.path(), "wide", &["--camera", "/World/Wide"]);
    assert_eq!(
        (wide.width, wide.height),
        (48, 27),
        "--camera keeps the settings' resolution"
    );
    assert_ne!(beauty(&settings), beauty(&wide), "--camera changed nothing");
    let named = render(&path, dir.path(), "named", &["--camera", "/World/CloseUp"]);
    assert_eq!(
        beauty(&settings),
        beauty(&named),
        "the settings' camera is /World/CloseUp"
    );
    let small = render(&path, dir.path(), "small", &["--res", "32x18"]);
    assert_eq!((small.width, small.height), (32, 18));
}

/// cameras.usda in `dir` with `edits` applied, its dome map found where it is.
fn edited_copy(dir: &Path, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = std::fs::read_to_string(shot("cameras.usda")).unwrap();
    for (old, new) in edits {
        assert_eq!(text.matches(old).count(), 1, "{old}");
        text = text.replace(old, new);
    }
    let envmaps = repo().join("fixtures/envmaps");
    let text = text.replace("@../envmaps/", &format!("@{}/", envmaps.display()));
    let path = dir.join("cameras.usda");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn without_render_settings_prim_path_the_first_settings_prim_is_used() {
    let dir = tempfile::tempdir().unwrap();
    let unnamed = ("renderSettingsPrimPath = \"/Render/Final\"\n", "");
    let path = edited_copy(dir.path(), &[unnamed]);
    let (camera, settings) = inspect(&path, &[]);
    assert_eq!(camera, "/World/Wide");
    assert_eq!(settings["path"], "/Render/Preview");
    assert_eq!(settings["resolution"], serde_json::json!([32, 18]));
    // no settings at all: the first camera, and 640x360
    let dir = tempfile::tempdir().unwrap();
    let inactive = (
        "def Scope \"Render\"",
        "def Scope \"Render\" (active = false)",
    );
    let path = edited_copy(dir.path(), &[unnamed, inactive]);
    let (camera, settings) = inspect(&path, &[]);
    assert_eq!((camera.as_str(), settings), ("/World/Wide", Value::Null));
}

/// `args` must fail with exit 2 and a line `FILE: PRIM: FIELD: `.
fn refused(args: &[&str], file: &Path, prim: &str, field: &str) {
    let out = fresco(args);
    let text = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {text}");
    let line = format!("{}: {prim}: {field}: ", file.display());
    assert!(text.contains(&line), "{args:?}: no '{line}' in: {text}");
}

#[test]
fn a_camera_path_that_names_no_camera_is_refused() {
    let path = shot("cameras.usda");
    let p = path.to_str().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.####.exr");
    let out = out.to_str().unwrap();
    for (camera, prim) in [
        ("/World/Nope", "/World/Nope"),
        ("/World/Ground", "/World/Ground"),
    ] {
        refused(&["inspect", p, "--camera", camera], &path, prim, "--camera");
        refused(
            &["render", p, "--camera", camera, "-o", out],
            &path,
            prim,
            "--camera",
        );
    }
    let bad_rel = bad("settings_camera_not_camera.usda");
    refused(
        &["inspect", bad_rel.to_str().unwrap()],
        &bad_rel,
        "/Render/Final",
        "camera",
    );
    let bad_name = bad("settings_path_missing.usda");
    refused(
        &["inspect", bad_name.to_str().unwrap()],
        &bad_name,
        "/",
        "renderSettingsPrimPath",
    );
    assert!(
        std::fs::read_dir(dir.path()).unwrap().next().is_none(),
        "a refused render wrote something"
    );

    // a scene JSON holds one camera: --camera must name it
    let (mut scene, bin) = minimal_scene();
    let json = write_scene(dir.path(), &scene, &bin);
    let j = json.to_str().unwrap();
    assert!(fresco(&["inspect", j, "--camera", "/World/Camera"])
        .status
        .success());
    refused(
        &["inspect", j, "--camera", "/World/Other"],
        &json,
        "/World/Other",
        "--camera",
    );
    // and its render settings are checked like the rest
    scene["renderSettings"] =
        serde_json::json!({"path": "/Render/S", "resolution": [0, 10], "pixelAspectRatio": 1.0});
    let json = write_scene(dir.path(), &scene, &bin);
    refused(
        &["inspect", json.to_str().unwrap()],
        &json,
        "/Render/S",
        "resolution",
    );
    scene["renderSettings"] =
        serde_json::json!({"path": "/Render/S", "resolution": [64, 36], "pixelAspectRatio": -1.0});
    let json = write_scene(dir.path(), &scene, &bin);
    refused(
        &["inspect", json.to_str().unwrap()],
        &json,
        "/Render/S",
        "pixelAspectRatio",
    );
}

#[test]
fn an_open_shutter_of_the_rendered_camera_is_warned_about_and_refused_with_strict() {
    // cameras.usda: /World/Wide's shutter is open from 0 to 0.5, /World/CloseUp's is not
    let path = shot("cameras.usda");
    let p = path.to_str().unwrap();
    let line = format!("{}: /World/Wide: shutter:open: warning: ", path.display());
    let out = fresco(&["inspect", p]);
    assert!(
        out.status.success() && out.stderr.is_empty(),
        "the rendered camera's shutter is closed: {}",
        stderr(&out)
    );
    let out = fresco(&["inspect", p, "--camera", "/World/Wide"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains(&line),
        "no '{line}' in: {}",
        stderr(&out)
    );
    assert!(stderr(&out).contains("motion blur is not rendered"));
    // counted in the scene JSON's warnings, like the other USD warnings
    fresco::scene::import::usd::set_camera(Some("/World/Wide"));
    let dir = tempfile::tempdir().unwrap();
    let json = fresco::scene::import::usd::export(&path, dir.path());
    fresco::scene::import::usd::set_camera(None);
    let value: Value =
        serde_json::from_str(&std::fs::read_to_string(json.unwrap()).unwrap()).unwrap();
    let warnings = value["warnings"].as_array().expect("a warnings list");
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert_eq!(
        (&warnings[0]["prim"], &warnings[0]["field"]),
        (&Value::from("/World/Wide"), &Value::from("shutter:open"))
    );
    // --strict: an error, exit 2, for render and inspect alike
    let out_pattern = dir.path().join("x.####.exr");
    let wide = ["--camera", "/World/Wide", "--strict"];
    let render = [
        &["render", p, "-o", out_pattern.to_str().unwrap()][..],
        &wide,
    ]
    .concat();
    let inspect = [&["inspect", p][..], &wide].concat();
    for (command, args) in [("inspect", inspect), ("render", render)] {
        let out = fresco(&args);
        let text = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{command} --strict: {text}");
        let error = format!("{}: /World/Wide: shutter:open: ", path.display());
        assert!(text.contains(&error) && text.contains("--strict"), "{text}");
    }
    // render settings that turn motion blur off ask for what is rendered
    let dir = tempfile::tempdir().unwrap();
    let no_blur = (
        "uniform float pixelAspectRatio = 1",
        "uniform bool disableMotionBlur = 1\n        uniform float pixelAspectRatio = 1",
    );
    let copy = edited_copy(dir.path(), &[no_blur]);
    let out = fresco(&["inspect", copy.to_str().unwrap(), "--camera", "/World/Wide"]);
    assert!(
        out.status.success() && out.stderr.is_empty(),
        "disableMotionBlur: {}",
        stderr(&out)
    );
}
