//! Shared test support: fixture paths, a minimal valid scene JSON to break in
//! one place at a time, and on-the-fly USD export.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use serde_json::{json, Value};

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn shot(name: &str) -> PathBuf {
    repo().join("fixtures/shots").join(name)
}

pub fn bad(name: &str) -> PathBuf {
    repo().join("fixtures/bad").join(name)
}

pub fn all_shots() -> Vec<PathBuf> {
    let mut shots: Vec<PathBuf> = std::fs::read_dir(repo().join("fixtures/shots"))
        .expect("fixtures/shots")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "usda"))
        .collect();
    shots.sort();
    shots
}

fn identity() -> Value {
    json!([1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0])
}

/// Little-endian bytes of f32s.
pub fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

pub fn u32_bytes(v: &[u32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// A minimal valid scene: one quad (two triangles), one material, camera, dome.
/// Returns the JSON value and the sidecar bytes (points at 0, triangles at 48).
pub fn minimal_scene() -> (Value, Vec<u8>) {
    let points = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 1.0];
    let mut bin = f32_bytes(&points);
    bin.extend(u32_bytes(&[0, 2, 1, 0, 3, 2]));
    let scene = json!({
        "format": "fresco.scene",
        "version": 1,
        "source": "test",
        "geometry": "scene.bin",
        "stage": {"timeCodesPerSecond": 24.0, "framesPerSecond": 24.0, "startTimeCode": 1.0,
                  "endTimeCode": 4.0, "upAxis": "Y", "metersPerUnit": 1.0},
        "meshes": [{"points": {"offset": 0, "count": 4}, "triangles": {"offset": 48, "count": 2}}],
        "materials": [{"path": "/World/Looks/Grey", "kind": "previewSurface", "diffuseColor": [0.5, 0.5, 0.5],
                       "roughness": 0.5, "metallic": 0.0, "specularColor": [0.0, 0.0, 0.0],
                       "useSpecularWorkflow": false}],
        "prims": [{"path": "/World/Quad", "mesh": 0, "materials": ["/World/Looks/Grey"], "doubleSided": false,
                   "xform": {"times": [1.0], "matrices": [identity()]}}],
        "camera": {"path": "/World/Camera", "xform": {"times": [1.0], "matrices": [identity()]},
                   "focalLength": {"times": [1.0], "values": [35.0]}, "horizontalAperture": 36.0,
                   "verticalAperture": 20.25, "clippingRange": [0.1, 1000.0], "projection": "perspective"},
        "domeLight": {"path": "/World/Dome", "intensity": 1.0, "exposure": 0.0, "color": [1.0, 1.0, 1.0],
                      "xform": {"times": [1.0], "matrices": [identity()]}}
    });
    (scene, bin)
}

/// Writes a scene JSON (+ sidecar) into `dir`; returns the JSON path.
pub fn write_scene(dir: &Path, scene: &Value, bin: &[u8]) -> PathBuf {
    let path = dir.join("scene.json");
    std::fs::write(&path, serde_json::to_string_pretty(scene).unwrap()).unwrap();
    std::fs::write(dir.join("scene.bin"), bin).unwrap();
    path
}

/// Writes a grey `w x h` EXR with texel value `value(x, y)` (an environment
/// map or texture for a test).
pub fn write_grey_exr(path: &Path, w: usize, h: usize, value: impl Fn(usize, usize) -> f32) {
    let mut img = fresco::output::FrameImage::new(w, h);
    for y in 0..h {
        for x in 0..w {
            img.rgb[y * w + x] = [value(x, y); 3];
        }
    }
    fresco::output::exr::write_frame(path, &img).unwrap();
}

/// Runs `f` on a rayon pool of `threads` threads (determinism tests).
pub fn on_threads<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

/// Test render parameters: `mode` at `width` x `height`, 8 spp, seed 3.
pub fn test_params(
    mode: fresco::render::Mode,
    width: usize,
    height: usize,
) -> fresco::render::RenderParams {
    fresco::render::RenderParams {
        mode,
        width,
        height,
        sampling: fresco::sampling::SamplingSettings {
            spp: 8,
            seed: 3,
            ..Default::default()
        },
        ..fresco::render::RenderParams::default()
    }
}

/// One frame of `scene` rendered by a fresh renderer.
pub fn render_frame(
    scene: &fresco::scene::Scene,
    p: fresco::render::RenderParams,
    frame: i64,
) -> fresco::render::RenderedFrame {
    fresco::render::Renderer::new(scene, p)
        .unwrap()
        .render(frame)
        .unwrap()
}

/// The AOV called `name` of a rendered frame.
pub fn aov<'a>(f: &'a fresco::render::RenderedFrame, name: &str) -> &'a [f32] {
    &f.image.aovs.iter().find(|a| a.name == name).unwrap().data
}

/// Pixels whose 3x3 neighbourhood holds another object id (or the sky).
pub fn object_boundaries(f: &fresco::render::RenderedFrame) -> Vec<bool> {
    let (w, h) = (f.image.width, f.image.height);
    let id = aov(f, "objectId");
    (0..w * h)
        .map(|i| {
            let (x, y) = ((i % w) as i64, (i / w) as i64);
            (-1..=1).any(|dy| {
                (-1..=1).any(|dx| {
                    let (xx, yy) = (x + dx, y + dy);
                    xx >= 0
                        && yy >= 0
                        && xx < w as i64
                        && yy < h as i64
                        && id[yy as usize * w + xx as usize] != id[i]
                })
            })
        })
        .collect()
}

/// Every channel of an EXR (beauty and AOVs) by name, as bits: what "bit
/// for bit the same image" compares.
pub fn channels(path: &Path) -> Vec<(String, Vec<u32>)> {
    let exr = fresco::output::exr::read_channels(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    exr.channels
        .iter()
        .map(|(n, d)| (n.clone(), d.iter().map(|v| v.to_bits()).collect()))
        .collect()
}
