//! Bad input gets a clear error naming the file, the prim path and the field,
//! and no panic: one test per case, on the scene JSON and on USD stages.

mod common;

use common::*;
use fresco::scene::{Scene, SceneError};
use serde_json::json;

fn load_broken(
    edit: impl FnOnce(&mut serde_json::Value, &mut Vec<u8>),
) -> (SceneError, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let (mut scene, mut bin) = minimal_scene();
    edit(&mut scene, &mut bin);
    let path = write_scene(dir.path(), &scene, &bin);
    let err = Scene::load(&path).expect_err("the broken scene must not load");
    (err, path)
}

fn assert_names(err: &SceneError, file: &std::path::Path, prim: &str, field: &str) {
    let text = err.to_string();
    assert!(
        text.contains(&file.display().to_string()),
        "no file in: {text}"
    );
    assert_eq!(err.prim(), Some(prim), "{text}");
    assert_eq!(err.field(), Some(field), "{text}");
}

/// A USD stage that must fail to export; returns the exporter's message.
fn usd_error(name: &str) -> String {
    let path = bad(name);
    match Scene::load(&path) {
        Err(e @ SceneError::Export { .. }) => {
            let text = e.to_string();
            assert!(
                text.contains(&path.display().to_string()),
                "no file in: {text}"
            );
            text
        }
        Err(e) => panic!("expected an export error, got {e}"),
        Ok(_) => panic!("{name} loaded"),
    }
}

#[test]
fn minimal_scene_loads() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, bin) = minimal_scene();
    let s = Scene::load(write_scene(dir.path(), &scene, &bin)).unwrap();
    assert_eq!(s.prims.len(), 1);
    assert_eq!(s.meshes[0].triangles.len(), 2);
}

#[test]
fn missing_file() {
    let err = Scene::load("/nonexistent/shot.json").unwrap_err();
    assert!(matches!(err, SceneError::Io { .. }));
    assert!(err.to_string().contains("/nonexistent/shot.json"));
    let err = Scene::load("/nonexistent/shot.usda").unwrap_err();
    assert!(err.to_string().contains("/nonexistent/shot.usda"), "{err}");
}

#[test]
fn missing_geometry_sidecar() {
    let dir = tempfile::tempdir().unwrap();
    let (mut scene, bin) = minimal_scene();
    scene["geometry"] = json!("gone.bin");
    let path = write_scene(dir.path(), &scene, &bin);
    let err = Scene::load(&path).unwrap_err();
    assert!(
        matches!(err, SceneError::Io { .. }) && err.to_string().contains("gone.bin"),
        "{err}"
    );
}

#[test]
fn malformed_json() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("scene.json");
    std::fs::write(&path, "{\n  \"format\": \"fresco.scene\",\n  oops\n}").unwrap();
    match Scene::load(&path).unwrap_err() {
        SceneError::Json { file, line, .. } => {
            assert_eq!(file, path);
            assert_eq!(line, 3);
        }
        e => panic!("expected a JSON error, got {e}"),
    }
}

#[test]
fn schema_violation_missing_field() {
    let (err, path) = load_broken(|s, _| {
        s.as_object_mut().unwrap().remove("camera");
    });
    assert_names(&err, &path, "/", "camera");
}

#[test]
fn schema_violation_wrong_type_names_the_prim() {
    let (err, path) = load_broken(|s, _| s["prims"][0]["doubleSided"] = json!("yes"));
    assert_names(&err, &path, "/World/Quad", "doubleSided");
    let (err, path) = load_broken(|s, _| s["stage"]["upAxis"] = json!("X"));
    assert_names(&err, &path, "/", "stage.upAxis");
    let (err, path) = load_broken(|s, _| s["prims"][0]["colour"] = json!(1));
    assert_names(&err, &path, "/World/Quad", "colour");
}

#[test]
fn unknown_material_binding() {
    let (err, path) = load_broken(|s, _| s["prims"][0]["materials"] = json!(["/World/Looks/Nope"]));
    assert_names(&err, &path, "/World/Quad", "material:binding");
    assert!(err.to_string().contains("/World/Looks/Nope"));
    let text = usd_error("unknown_binding.usda");
    assert!(text.contains("material:binding"), "{text}");
}

#[test]
fn non_finite_matrix() {
    // JSON cannot spell NaN; an overflowing literal is the nearest a file gets
    let dir = tempfile::tempdir().unwrap();
    let (scene, bin) = minimal_scene();
    let path = write_scene(dir.path(), &scene, &bin);
    let text = std::fs::read_to_string(&path).unwrap().replacen(
        "\"matrices\": [\n        [\n          1.0",
        "\"matrices\": [\n        [\n          1e999",
        1,
    );
    std::fs::write(&path, text).unwrap();
    let err = Scene::load(&path).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains(&path.display().to_string()), "{msg}");
    assert!(
        matches!(err, SceneError::Json { .. }) || err.field() == Some("xform.matrices"),
        "unexpected error: {msg}"
    );
    let text = usd_error("nan_matrix.usda");
    assert!(
        text.contains("xformOp") && text.contains("non-finite"),
        "{text}"
    );
}

#[test]
fn non_finite_point() {
    let (err, path) = load_broken(|_, bin| bin[4..8].copy_from_slice(&f32::NAN.to_le_bytes()));
    assert_names(&err, &path, "/World/Quad", "points");
    let (err, path) = load_broken(|_, bin| bin[0..4].copy_from_slice(&f32::INFINITY.to_le_bytes()));
    assert_names(&err, &path, "/World/Quad", "points");
    let text = usd_error("nan_point.usda");
    assert!(
        text.contains("points") && text.contains("non-finite"),
        "{text}"
    );
}

#[test]
fn time_samples_not_increasing() {
    let (err, path) = load_broken(|s, _| {
        let m = s["prims"][0]["xform"]["matrices"][0].clone();
        s["prims"][0]["xform"] = json!({"times": [2.0, 1.0], "matrices": [m.clone(), m]});
    });
    assert_names(&err, &path, "/World/Quad", "xform.times");
    assert!(err.to_string().contains("not increasing"));
}

#[test]
fn face_index_out_of_range() {
    let (err, path) = load_broken(|_, bin| bin[48..52].copy_from_slice(&99u32.to_le_bytes()));
    assert_names(&err, &path, "/World/Quad", "faceVertexIndices");
    assert!(err.to_string().contains("99"));
    let text = usd_error("face_index_out_of_range.usda");
    assert!(text.contains("faceVertexIndices"), "{text}");
}

#[test]
fn view_past_end_of_sidecar() {
    let (err, path) = load_broken(|s, _| s["meshes"][0]["points"]["count"] = json!(1000));
    assert_names(&err, &path, "/World/Quad", "points");
}

#[test]
fn no_camera() {
    let text = usd_error("no_camera.usda");
    assert!(text.contains("camera") || text.contains("Camera"), "{text}");
}

#[test]
fn missing_dome_texture() {
    let (err, path) = load_broken(|s, _| s["domeLight"]["texture"] = json!("nope.exr"));
    assert_names(&err, &path, "/World/Dome", "inputs:texture:file");
    let text = usd_error("missing_texture.usda");
    assert!(text.contains("inputs:texture:file"), "{text}");
}

#[test]
fn usda_that_usd_cannot_open() {
    let text = usd_error("syntax_error.usda");
    assert!(text.contains("cannot open"), "{text}");
}

#[test]
fn negative_dome_intensity_and_bad_clipping() {
    let (err, path) = load_broken(|s, _| s["domeLight"]["intensity"] = json!(-1.0));
    assert_names(&err, &path, "/World/Dome", "inputs:intensity");
    let (err, path) = load_broken(|s, _| s["camera"]["clippingRange"] = json!([10.0, 1.0]));
    assert_names(&err, &path, "/World/Camera", "clippingRange");
}

/// An exporter refusal names the prim and the field in one line, without a
/// Python traceback.
fn assert_export_refuses(name: &str, prim: &str, field: &str, problem: &str) {
    let text = usd_error(name);
    assert!(!text.contains("Traceback"), "{name}: {text}");
    let line = format!("{}: {prim}: {field}: ", bad(name).display());
    assert!(text.contains(&line), "{name}: no '{line}' in: {text}");
    assert!(text.contains(problem), "{name}: no '{problem}' in: {text}");
}

#[test]
fn stage_time_range_is_validated_by_the_exporter() {
    assert_export_refuses(
        "start_after_end.usda",
        "/",
        "startTimeCode",
        "after endTimeCode",
    );
    assert_export_refuses("start_nan.usda", "/", "startTimeCode", "non-finite");
    assert_export_refuses(
        "huge_range.usda",
        "/",
        "endTimeCode",
        "more than 1000000 frames",
    );
}

#[test]
fn attributes_authored_with_the_wrong_type_are_named() {
    let surface = "/World/Looks/Grey/PreviewSurface";
    assert_export_refuses(
        "roughness_color.usda",
        surface,
        "inputs:roughness",
        "expected a number",
    );
    assert_export_refuses(
        "diffuse_float.usda",
        surface,
        "inputs:diffuseColor",
        "expected 3 numbers",
    );
    assert_export_refuses(
        "intensity_string.usda",
        "/World/Dome",
        "inputs:intensity",
        "a string",
    );
}

#[test]
fn out_of_range_material_inputs_are_refused_not_clamped() {
    // the exporter passes them on; the scene loader owns the ranges
    for (name, field) in [
        ("metallic_2.usda", "inputs:metallic"),
        ("roughness_negative.usda", "inputs:roughness"),
    ] {
        let path = bad(name);
        let err = Scene::load(&path).expect_err(name);
        assert_names(&err, &path, "/World/Looks/Grey", field);
        assert!(err.to_string().contains("must be in [0, 1]"), "{err}");
    }
}
