//! The `mis` baseline end to end: analytic radiance, determinism across
//! thread counts, handedness, and bad input through the CLI.

mod common;

use std::process::Command;

use common::*;
use fresco::render::{Mode, RenderParams, Renderer};
use fresco::scene::Scene;
use serde_json::json;

fn params(width: usize, height: usize, spp: u32) -> RenderParams {
    RenderParams {
        mode: Mode::Mis,
        width,
        height,
        sampling: fresco::sampling::SamplingSettings {
            spp,
            seed: 7,
            ..Default::default()
        },
        ..RenderParams::default()
    }
}

/// A 200 x 200 Lambert plane (albedo 0.5) at y = 0 seen from above, under a
/// constant white dome: every pixel must show albedo x L = 0.5.
fn lambert_plane_scene(dir: &std::path::Path) -> std::path::PathBuf {
    let (mut scene, _) = minimal_scene();
    let points = [
        -100.0, 0.0, -100.0, 100.0, 0.0, -100.0, 100.0, 0.0, 100.0, -100.0, 0.0, 100.0,
    ];
    let mut bin = f32_bytes(&points);
    bin.extend(u32_bytes(&[0, 2, 1, 0, 3, 2]));
    // camera 3 units above the plane looking straight down (-Z of the camera onto -Y)
    scene["camera"]["xform"]["matrices"][0] =
        json!([1.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 3.0, 0.0, 1.0]);
    write_scene(dir, &scene, &bin)
}

#[test]
fn constant_environment_over_a_lambert_plane_is_analytic() {
    let dir = tempfile::tempdir().unwrap();
    let scene = Scene::load(lambert_plane_scene(dir.path())).unwrap();
    let mut r = Renderer::new(&scene, params(32, 18, 64)).unwrap();
    let frame = r.render(1).unwrap();
    let mut sum = 0.0;
    for p in &frame.image.rgb {
        for c in p {
            assert!((c - 0.5).abs() < 0.05, "pixel {c} far from 0.5");
            sum += *c as f64;
        }
    }
    let mean = sum / (3 * frame.image.rgb.len()) as f64;
    assert!(
        (mean - 0.5).abs() < 0.005,
        "mean radiance {mean}, analytic 0.5"
    );
}

#[test]
fn one_and_two_threads_give_identical_images() {
    let scene = Scene::load(shot("helico.usda")).unwrap();
    let render = |threads: usize| {
        on_threads(threads, || {
            let mut r = Renderer::new(&scene, params(48, 27, 4)).unwrap();
            let a = r.render(1).unwrap().image.rgb;
            let b = r.render(2).unwrap().image.rgb;
            (a, b)
        })
    };
    let one = render(1);
    let two = render(2);
    assert!(
        one.0 == two.0 && one.1 == two.1,
        "images differ between 1 and 2 threads"
    );
    assert!(
        one.0 != one.1,
        "frames 1 and 2 should differ (the rotor moves)"
    );
}

#[test]
fn what_is_left_in_the_scene_is_left_in_the_image() {
    // nested.usda: camera looks at the origin from +Z-ish; ArmB's cube starts at world x = -1.5
    let scene = Scene::load(shot("nested.usda")).unwrap();
    let arm_b = scene.prim_by_path("/World/Spinner/ArmB/Cube").unwrap() as f32;
    let arm_a = scene.prim_by_path("/World/Spinner/ArmA/Cube").unwrap() as f32;
    let mut r = Renderer::new(&scene, params(96, 54, 1)).unwrap();
    let frame = r.render(1).unwrap();
    let ids = frame
        .image
        .aovs
        .iter()
        .find(|a| a.name == "objectId")
        .unwrap();
    let mean_x = |id: f32| {
        let xs: Vec<f32> = ids
            .data
            .iter()
            .enumerate()
            .filter(|(_, &v)| v == id)
            .map(|(i, _)| (i % 96) as f32)
            .collect();
        assert!(!xs.is_empty(), "object {id} not visible");
        xs.iter().sum::<f32>() / xs.len() as f32
    };
    let cam = scene.at(1.0).camera.world_from_camera;
    let cam_x = cam.transform_vector3(glam::DVec3::X);
    // which cube is more to the camera's right in the world decides the expected order
    let frame_state = scene.at(1.0);
    let right = |id: f32| frame_state.prims[id as usize].motion.origin.dot(cam_x);
    let (left_id, right_id) = if right(arm_b) < right(arm_a) {
        (arm_b, arm_a)
    } else {
        (arm_a, arm_b)
    };
    assert!(
        mean_x(left_id) < mean_x(right_id),
        "left/right swapped in the image"
    );
}

fn fresco() -> Command {
    Command::new(env!("CARGO_BIN_EXE_fresco"))
}

fn run_fails(args: &[&str]) -> String {
    let out = fresco().args(args).output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(2),
        "expected exit 2: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stderr).to_string()
}

fn scene_with_dome_texture(
    dir: &std::path::Path,
    write_exr: impl FnOnce(&std::path::Path),
) -> std::path::PathBuf {
    let (mut scene, bin) = minimal_scene();
    write_exr(&dir.join("dome.exr"));
    scene["domeLight"]["texture"] = json!("dome.exr");
    write_scene(dir, &scene, &bin)
}

fn write_exr(path: &std::path::Path, w: usize, h: usize, value: impl Fn(usize, usize) -> f32) {
    write_grey_exr(path, w, h, value);
}

#[test]
fn dome_texture_that_is_not_lat_long_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let json = scene_with_dome_texture(dir.path(), |p| write_exr(p, 30, 10, |_, _| 1.0));
    let err = run_fails(&[
        "render",
        "--mode",
        "mis",
        json.to_str().unwrap(),
        "--res",
        "8x8",
        "--spp",
        "1",
        "--frames",
        "1",
        "-o",
        dir.path().join("o.exr").to_str().unwrap(),
    ]);
    assert!(
        err.contains("/World/Dome")
            && err.contains("inputs:texture:file")
            && err.contains("lat-long"),
        "{err}"
    );
    assert!(!dir.path().join("o.exr").exists());
}

#[test]
fn dome_texture_with_nan_texels_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let json = scene_with_dome_texture(dir.path(), |p| {
        write_exr(
            p,
            16,
            8,
            |x, y| if (x, y) == (3, 2) { f32::NAN } else { 1.0 },
        )
    });
    let err = run_fails(&[
        "render",
        "--mode",
        "mis",
        json.to_str().unwrap(),
        "--res",
        "8x8",
        "--spp",
        "1",
        "--frames",
        "1",
        "-o",
        dir.path().join("o.exr").to_str().unwrap(),
    ]);
    assert!(
        err.contains("/World/Dome") && err.contains("(3, 2)"),
        "{err}"
    );
}

#[test]
fn dome_texture_that_is_not_an_exr_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let json = scene_with_dome_texture(dir.path(), |p| std::fs::write(p, b"not an exr").unwrap());
    let err = run_fails(&[
        "render",
        "--mode",
        "mis",
        json.to_str().unwrap(),
        "--res",
        "8x8",
        "--spp",
        "1",
        "--frames",
        "1",
        "-o",
        dir.path().join("o.exr").to_str().unwrap(),
    ]);
    assert!(
        err.contains("dome.exr") && err.contains("inputs:texture:file"),
        "{err}"
    );
}

#[test]
fn unsupported_material_value_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (mut scene, bin) = minimal_scene();
    scene["materials"][0]["roughness"] = json!(2.5);
    let json = write_scene(dir.path(), &scene, &bin);
    let err = run_fails(&[
        "render",
        "--mode",
        "mis",
        json.to_str().unwrap(),
        "--res",
        "8x8",
        "--spp",
        "1",
        "--frames",
        "1",
        "-o",
        dir.path().join("o.exr").to_str().unwrap(),
    ]);
    assert!(
        err.contains("/World/Looks/Grey") && err.contains("inputs:roughness"),
        "{err}"
    );
}

#[test]
fn unwritable_output_path_fails_cleanly_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, bin) = minimal_scene();
    let json = write_scene(dir.path(), &scene, &bin);
    // a file where a folder should be
    let blocker = dir.path().join("blocker");
    std::fs::write(&blocker, b"").unwrap();
    let out = blocker.join("frame.####.exr");
    let err = run_fails(&[
        "render",
        "--mode",
        "mis",
        json.to_str().unwrap(),
        "--res",
        "8x8",
        "--spp",
        "1",
        "--frames",
        "1",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(err.contains("blocker"), "{err}");
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(leftovers.len(), 3, "unexpected files: {leftovers:?}"); // scene.json, scene.bin, blocker
}

#[test]
fn render_writes_exr_preview_stats_and_summary() {
    let dir = tempfile::tempdir().unwrap();
    let pattern = dir.path().join("static.####.exr");
    let out = fresco()
        .args([
            "render",
            "--mode",
            "mis",
            shot("static.usda").to_str().unwrap(),
            "--frames",
            "1-2",
            "--res",
            "32x18",
            "--spp",
            "2",
            "--quiet",
        ])
        .args(["-o", pattern.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in [
        "static.0001.exr",
        "static.0001.png",
        "static.0001.json",
        "static.0002.exr",
        "static.summary.json",
    ] {
        assert!(dir.path().join(f).exists(), "{f} missing");
    }
    let stats: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("static.0002.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(stats["nonfinite_pixels"], 0);
    assert_eq!(
        stats["commit"]["top_level_committed"], false,
        "nothing moved: nothing recommitted"
    );
    let exr = fresco::output::exr::read_channels(&dir.path().join("static.0001.exr")).unwrap();
    for ch in ["R", "G", "B", "Z", "N.X", "N.Y", "N.Z", "objectId"] {
        assert!(exr.get(ch).is_some(), "channel {ch} missing");
    }
}

/// Sparse-mode parameters out of range are refused before anything renders,
/// naming the flag (`--fmax 0.5` used to reach a clamp with min > max inside
/// the reconstruction and panic).
#[test]
fn out_of_range_sparse_parameters_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, bin) = minimal_scene();
    let json = write_scene(dir.path(), &scene, &bin);
    let out = dir.path().join("frame.####.exr");
    for (flags, named) in [
        (&["--fmax", "0.5"][..], "--fmax"),
        (&["--fmax", "NaN"][..], "--fmax"),
        (&["--fmax", "1e9"][..], "--fmax"),
        (&["--nmax", "0"][..], "--nmax"),
        (&["--nmin", "0"][..], "--nmin"),
        (&["--nmax", "8", "--nmin", "9"][..], "--nmin"),
        (&["--init-stride", "0"][..], "--init-stride"),
    ] {
        let mut args = vec![
            "render",
            json.to_str().unwrap(),
            "--mode",
            "adaptive",
            "--res",
            "8x8",
            "--frames",
            "1",
            "-o",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(flags);
        let err = run_fails(&args);
        assert!(err.contains(named), "{flags:?}: {err}");
        assert!(!err.contains("panicked"), "{flags:?}: {err}");
    }
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(left.len(), 2, "nothing written besides the scene");
}
