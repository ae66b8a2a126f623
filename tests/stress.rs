//! Stress scenes: inputs at the edge of what a shot can hold, each rendered in
//! every mode (mis, adaptive, cached) at a tiny resolution. Whatever the
//! input, every pixel of the beauty and of every AOV must be finite (the
//! depth AOV is `inf` on the background by contract, never NaN), the frame
//! stats must count no non-finite pixel, and nothing may panic. Where a
//! cheap check of "sensible" exists it is made too (an all-black dome gives
//! an all-black image, a scaled scene gives the unscaled scene's image).
//!
//! The scenes are written as scene JSON (+ binary sidecar) into a temporary
//! folder, so each one is spelled out here rather than in a USD fixture.

mod common;

use std::path::{Path, PathBuf};

use common::*;
use fresco::render::{Mode, RenderParams, RenderedFrame, Renderer};
use fresco::scene::Scene;
use serde_json::{json, Value};

const MODES: [Mode; 3] = [Mode::Mis, Mode::Adaptive, Mode::Cached];
const WIDTH: usize = 48;
const HEIGHT: usize = 27;

fn params(mode: Mode) -> RenderParams {
    RenderParams {
        mode,
        width: WIDTH,
        height: HEIGHT,
        sampling: fresco::sampling::SamplingSettings {
            spp: 4,
            seed: 3,
            ..Default::default()
        },
        points: fresco::integrate::point::PointSettings {
            n_max: 32,
            ..Default::default()
        },
        ..RenderParams::default()
    }
}

// ---------------------------------------------------------------------------
// Building scenes

/// A USD-order matrix (row vectors, translation in elements 12..14) from a
/// frame's axes and origin.
fn frame_matrix(x: [f64; 3], y: [f64; 3], z: [f64; 3], origin: [f64; 3]) -> Value {
    json!([
        x[0], x[1], x[2], 0.0, y[0], y[1], y[2], 0.0, z[0], z[1], z[2], 0.0, origin[0], origin[1],
        origin[2], 1.0
    ])
}

fn translation(t: [f64; 3]) -> Value {
    frame_matrix([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], t)
}

/// A camera at `eye` looking at `target` (the camera looks down its -Z, +Y up).
fn look_at(eye: [f64; 3], target: [f64; 3]) -> Value {
    let e = glam::DVec3::from(eye);
    let back = (e - glam::DVec3::from(target)).normalize();
    let right = glam::DVec3::Y.cross(back).normalize();
    let up = back.cross(right);
    frame_matrix(right.into(), up.into(), back.into(), eye)
}

/// A camera at `eye` looking straight up (+Y) or straight down (-Y): the
/// case a look-at with a +Y up vector cannot build.
fn pole_camera(eye: [f64; 3], up: bool) -> Value {
    let (cam_up, back) = if up {
        ([0.0, 0.0, 1.0], [0.0, -1.0, 0.0])
    } else {
        ([0.0, 0.0, -1.0], [0.0, 1.0, 0.0])
    };
    frame_matrix([1.0, 0.0, 0.0], cam_up, back, eye)
}

/// Accumulates meshes, materials and prims into a scene JSON and its sidecar.
struct SceneBuilder {
    bin: Vec<u8>,
    meshes: Vec<Value>,
    prims: Vec<Value>,
    camera: Value,
    clipping: [f64; 2],
    dome_texture: Option<PathBuf>,
}

/// The materials every stress scene can bind (by index into this list).
fn materials() -> Value {
    json!([
        {"path": "/World/Looks/Grey", "kind": "previewSurface", "diffuseColor": [0.5, 0.5, 0.5],
         "roughness": 0.5, "metallic": 0.0, "specularColor": [0.0, 0.0, 0.0], "useSpecularWorkflow": false},
        {"path": "/World/Looks/Metal", "kind": "previewSurface", "diffuseColor": [0.9, 0.6, 0.3],
         "roughness": 0.3, "metallic": 1.0, "specularColor": [0.0, 0.0, 0.0], "useSpecularWorkflow": false},
        {"path": "/World/Looks/Mirror", "kind": "previewSurface", "diffuseColor": [0.9, 0.9, 0.9],
         "roughness": 0.0, "metallic": 1.0, "specularColor": [0.0, 0.0, 0.0], "useSpecularWorkflow": false}
    ])
}
const GREY: usize = 0;
const METAL: usize = 1;
const MIRROR: usize = 2;

impl SceneBuilder {
    fn new(camera: Value) -> Self {
        SceneBuilder {
            bin: Vec::new(),
            meshes: Vec::new(),
            prims: Vec::new(),
            camera,
            clipping: [0.1, 1000.0],
            dome_texture: Some(repo().join("fixtures/envmaps/sky_lamps.exr")),
        }
    }

    fn view(&mut self, bytes: Vec<u8>, count: usize) -> Value {
        let offset = self.bin.len();
        self.bin.extend(bytes);
        json!({"offset": offset, "count": count})
    }

    /// Adds a mesh of `points` and `triangles`; returns its index.
    fn mesh(&mut self, points: &[[f32; 3]], triangles: &[[u32; 3]]) -> usize {
        let p: Vec<f32> = points.iter().flatten().copied().collect();
        let t: Vec<u32> = triangles.iter().flatten().copied().collect();
        let points = self.view(f32_bytes(&p), points.len());
        let triangles = self.view(u32_bytes(&t), triangles.len());
        self.meshes
            .push(json!({"points": points, "triangles": triangles}));
        self.meshes.len() - 1
    }

    /// Adds a prim with transform samples `(time, matrix)`; returns its id.
    fn prim(
        &mut self,
        mesh: usize,
        material: usize,
        two_sided: bool,
        xform: &[(f64, Value)],
    ) -> usize {
        let path = format!("/World/Prim{}", self.prims.len());
        let material = materials()[material]["path"].clone();
        self.prims.push(json!({
            "path": path, "mesh": mesh, "materials": [material], "doubleSided": two_sided,
            "xform": {"times": xform.iter().map(|x| x.0).collect::<Vec<_>>(),
                      "matrices": xform.iter().map(|x| x.1.clone()).collect::<Vec<_>>()}
        }));
        self.prims.len() - 1
    }

    fn write(self, dir: &Path) -> PathBuf {
        let mut dome = json!({"path": "/World/Dome", "intensity": 1.0, "exposure": 0.0,
                              "color": [1.0, 1.0, 1.0],
                              "xform": {"times": [1.0], "matrices": [translation([0.0; 3])]}});
        if let Some(t) = &self.dome_texture {
            dome["texture"] = json!(t.to_str().unwrap());
        }
        let scene = json!({
            "format": "fresco.scene", "version": 1, "source": "stress", "geometry": "scene.bin",
            "stage": {"timeCodesPerSecond": 24.0, "framesPerSecond": 24.0, "startTimeCode": 1.0,
                      "endTimeCode": 4.0, "upAxis": "Y", "metersPerUnit": 1.0},
            "meshes": self.meshes,
            "materials": materials(),
            "prims": self.prims,
            "camera": {"path": "/World/Camera", "xform": {"times": [1.0], "matrices": [self.camera]},
                       "focalLength": {"times": [1.0], "values": [35.0]}, "horizontalAperture": 36.0,
                       "verticalAperture": 20.25, "clippingRange": self.clipping,
                       "projection": "perspective"},
            "domeLight": dome
        });
        write_scene(dir, &scene, &self.bin)
    }
}

/// A square in the y = 0 plane, `half` wide each way, facing +Y.
fn ground(half: f32) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let h = half;
    (
        vec![[-h, 0.0, -h], [h, 0.0, -h], [h, 0.0, h], [-h, 0.0, h]],
        vec![[0, 2, 1], [0, 3, 2]],
    )
}

/// An axis-aligned box of half-size `half` about the origin, faces outward.
fn cube(half: f32) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let points = (0..8)
        .map(|i| {
            let s = |bit: u32| if i & bit != 0 { half } else { -half };
            [s(1), s(2), s(4)]
        })
        .collect();
    let quads = [
        [1, 3, 7, 5],
        [0, 4, 6, 2],
        [2, 6, 7, 3],
        [0, 1, 5, 4],
        [4, 5, 7, 6],
        [0, 2, 3, 1],
    ];
    let triangles = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    (points, triangles)
}

fn scaled(mesh: (Vec<[f32; 3]>, Vec<[u32; 3]>), s: f64) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let points = mesh
        .0
        .iter()
        .map(|p| p.map(|c| (c as f64 * s) as f32))
        .collect();
    (points, mesh.1)
}

/// The reference stress layout at scale `s`: a Lambert ground (prim 0), a
/// glossy box (1) and a mirror box (2) casting shadows from the sky's lamps,
/// and a small Lambert box (3) flying over them at 6 units per second, seen
/// from above at an angle. Everything that has a length (points,
/// translations, the camera's position and clipping range) is multiplied by `s`.
fn reference_layout(s: f64) -> SceneBuilder {
    let v = |p: [f64; 3]| p.map(|c| c * s);
    let mut b = SceneBuilder::new(look_at(v([0.0, 3.0, 7.0]), v([0.0, 0.5, 0.0])));
    b.clipping = [0.1 * s, 1000.0 * s];
    let g = scaled(ground(10.0), s);
    let g = b.mesh(&g.0, &g.1);
    b.prim(g, GREY, false, &[(1.0, translation([0.0; 3]))]);
    let c = scaled(cube(0.6), s);
    let c = b.mesh(&c.0, &c.1);
    b.prim(c, METAL, false, &[(1.0, translation(v([-1.0, 0.6, 0.0])))]);
    b.prim(c, MIRROR, false, &[(1.0, translation(v([1.2, 0.6, -0.5])))]);
    let f = scaled(cube(0.3), s);
    let f = b.mesh(&f.0, &f.1);
    let flight: Vec<(f64, Value)> = (1..=4)
        .map(|t| (t as f64, translation(v([-0.5 + 0.25 * t as f64, 1.8, 0.5]))))
        .collect();
    b.prim(f, GREY, false, &flight);
    b
}

// ---------------------------------------------------------------------------
// Rendering and checking

/// Renders `frames` of the scene in `mode`, checking each frame is finite.
fn render(
    scene: &Scene,
    mode: Mode,
    frames: std::ops::RangeInclusive<i64>,
    label: &str,
) -> Vec<RenderedFrame> {
    render_with(scene, params(mode), frames, label)
}

fn render_with(
    scene: &Scene,
    p: RenderParams,
    frames: std::ops::RangeInclusive<i64>,
    label: &str,
) -> Vec<RenderedFrame> {
    let mode = p.mode;
    let mut r = Renderer::new(scene, p).unwrap();
    frames
        .map(|f| {
            let out = r.render(f).unwrap();
            assert_finite(&out, &format!("{label} {mode:?} frame {f}"));
            out
        })
        .collect()
}

/// The same render with another seed: the yardstick of "equal within noise".
fn other_seed(mode: Mode) -> RenderParams {
    {
        let mut p = params(mode);
        p.sampling.seed = 4;
        p
    }
}

/// The median of the first channel over the pixels showing prim `id`.
fn median_on(f: &RenderedFrame, id: usize) -> f32 {
    let mut v: Vec<f32> = aov(f, "objectId")
        .iter()
        .zip(&f.image.rgb)
        .filter(|(&o, _)| o == id as f32)
        .map(|(_, p)| p[0])
        .collect();
    assert!(!v.is_empty(), "prim {id} not visible");
    v.sort_by(f32::total_cmp);
    v[v.len() / 2]
}

fn load(path: PathBuf) -> Scene {
    Scene::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// No NaN or infinity in the beauty or any AOV (`Z` may be `+inf`: the
/// background's depth by contract), and none counted in the stats (pixels
/// zeroed, and in the sparse modes radiance points zeroed).
fn assert_finite(f: &RenderedFrame, label: &str) {
    assert_eq!(
        f.stats.nonfinite_pixels, 0,
        "{label}: non-finite pixels zeroed"
    );
    if let Some(sparse) = &f.stats.sparse {
        assert_eq!(
            sparse.points_clamped, 0,
            "{label}: non-finite points zeroed"
        );
        if let Some(cache) = &sparse.cache {
            assert_eq!(cache.not_stored, 0, "{label}: points the cache refused");
        }
    }
    for (i, p) in f.image.rgb.iter().enumerate() {
        assert!(
            p.iter().all(|c| c.is_finite() && *c >= 0.0),
            "{label}: pixel {i} = {p:?}"
        );
    }
    for aov in &f.image.aovs {
        for (i, &v) in aov.data.iter().enumerate() {
            let ok = v.is_finite() || (aov.name == "Z" && v == f32::INFINITY);
            assert!(ok, "{label}: AOV {} element {i} = {v}", aov.name);
        }
    }
}

fn mean(f: &RenderedFrame) -> f64 {
    let sum: f64 = f.image.rgb.iter().flatten().map(|&c| c as f64).sum();
    sum / (3 * f.image.rgb.len()) as f64
}

fn rmse(a: &RenderedFrame, b: &RenderedFrame) -> f64 {
    let sum: f64 = a
        .image
        .rgb
        .iter()
        .flatten()
        .zip(b.image.rgb.iter().flatten())
        .map(|(&x, &y)| (x as f64 - y as f64).powi(2))
        .sum();
    (sum / (3 * a.image.rgb.len()) as f64).sqrt()
}

fn max_value(f: &RenderedFrame) -> f32 {
    f.image.rgb.iter().flatten().fold(0.0f32, |m, &c| m.max(c))
}

/// Writes a `2h x h` lat-long EXR with texel radiance `value(x, y)` (grey).
fn write_envmap(path: &Path, h: usize, value: impl Fn(usize, usize) -> f32) {
    write_grey_exr(path, 2 * h, h, value);
}

// ---------------------------------------------------------------------------
// The stress tests

/// The same layout at scale 1e-4 and 1e5 (geometry, camera and clipping
/// scaled together) must give the image of scale 1: everything the renderer
/// computes is either an angle or a ratio of lengths (velocities scale with
/// lengths, so the flying box's temporal bandwidth is unchanged too), and its
/// ray offsets must follow the scale (a fixed epsilon leaks light at 1e-4
/// and makes shadow acne at 1e5). Same seed, same samples: the images differ
/// only by f32 round-off and the few decisions it flips. Margin: a tenth of
/// the seed-to-seed RMSE at scale 1, and a hundredth of it on the mean
/// (measured: the scaled images differ by at most 6e-5 RMSE, all of it in
/// cached at 1e5; the noise is 0.29 in mis at 4 spp, 0.05 in the sparse modes).
#[test]
fn scaled_scenes_render_the_unscaled_image() {
    let dir = tempfile::tempdir().unwrap();
    let scenes: Vec<(f64, Scene)> = [1.0, 1e-4, 1e5]
        .into_iter()
        .map(|s| {
            let sub = dir.path().join(format!("scale{s}"));
            std::fs::create_dir(&sub).unwrap();
            (s, load(reference_layout(s).write(&sub)))
        })
        .collect();
    for mode in MODES {
        // cached: frame 2 reuses frame 1's points; the others render frame 2 alone
        let frames = if mode == Mode::Cached { 1..=2 } else { 2..=2 };
        let last = |v: Vec<RenderedFrame>| v.into_iter().last().unwrap();
        let reference = last(render(&scenes[0].1, mode, frames.clone(), "scale 1"));
        let noise = rmse(
            &reference,
            &last(render_with(
                &scenes[0].1,
                other_seed(mode),
                frames.clone(),
                "seed 4",
            )),
        );
        for (s, scene) in &scenes[1..] {
            let out = last(render(scene, mode, frames.clone(), &format!("scale {s}")));
            let (m, m0, e) = (mean(&out), mean(&reference), rmse(&out, &reference));
            eprintln!("{mode:?} scale {s}: mean {m:.5} vs {m0:.5}, rmse {e:.6}, noise {noise:.5}");
            assert!(
                e <= 0.1 * noise,
                "{mode:?} scale {s}: RMSE {e} to the unscaled image (noise {noise})"
            );
            assert!(
                (m - m0).abs() <= 0.01 * noise,
                "{mode:?} scale {s}: mean {m} vs {m0}"
            );
        }
    }
}

/// Zero-area triangles (a repeated vertex, three collinear vertices) and
/// slivers (aspect ratios up to 1e7) have no normal, or one that f32 can
/// barely compute: the tracer, the normal computation, the curvature
/// estimate and the cache's object-space anchoring must all survive them.
/// Sensible: the comb of slivers is seen (it covers a triangle of the frame).
#[test]
fn degenerate_and_sliver_triangles() {
    let dir = tempfile::tempdir().unwrap();
    let mut b = reference_layout(1.0);
    // a comb of 400 slivers fanned from one apex over a 2-unit base (aspect ~400)
    let mut points = vec![[0.0f32, 2.0, 0.5]];
    let n = 400;
    for i in 0..=n {
        points.push([-1.0 + 2.0 * i as f32 / n as f32, 0.01, 1.5]);
    }
    let mut triangles: Vec<[u32; 3]> = (1..=n as u32).map(|i| [0, i, i + 1]).collect();
    // needles: width 1e-7 over a height of 1 (aspect 1e7), standing in the view
    let base = points.len() as u32;
    for k in 0..20 {
        let x = -2.0 + 0.2 * k as f32;
        points.extend([[x, 0.1, 2.0], [x, 1.1, 2.0], [x + 1e-7, 0.6, 2.0]]);
        triangles.push([base + 3 * k, base + 3 * k + 1, base + 3 * k + 2]);
    }
    // zero area: a repeated vertex, three collinear vertices, one point thrice
    let d = points.len() as u32;
    points.extend([[-0.5, 0.5, 2.5], [0.0, 1.0, 2.5], [0.5, 1.5, 2.5]]);
    triangles.extend([[d, d, d + 1], [d, d + 1, d + 2], [d + 2, d + 2, d + 2]]);
    let m = b.mesh(&points, &triangles);
    let comb = b.prim(m, METAL, true, &[(1.0, translation([0.0; 3]))]);
    let scene = load(b.write(dir.path()));
    for mode in MODES {
        let out = render(&scene, mode, 1..=3, "slivers");
        let seen = aov(&out[0], "objectId")
            .iter()
            .filter(|&&id| id == comb as f32)
            .count();
        eprintln!(
            "{mode:?}: comb covers {seen} pixels, mean {:.4}",
            mean(&out[0])
        );
        // measured 124-127 of 1296 pixels
        assert!(seen > 60, "{mode:?}: the comb covers {seen} pixels");
    }
}

/// The camera at the centre of a closed box, once two-sided and once
/// single-sided (seen from inside, its back faces): every camera ray hits
/// the inside, every light path is blocked, so every pixel is exactly black.
#[test]
fn camera_inside_a_closed_object() {
    let dir = tempfile::tempdir().unwrap();
    for two_sided in [true, false] {
        let mut b = reference_layout(1.0);
        b.camera = look_at([0.0, 5.0, 0.0], [0.0, 5.0, -1.0]);
        let c = cube(1.0);
        let c = b.mesh(&c.0, &c.1);
        let inside = b.prim(c, GREY, two_sided, &[(1.0, translation([0.0, 5.0, 0.0]))]);
        let sub = dir.path().join(format!("two_sided_{two_sided}"));
        std::fs::create_dir(&sub).unwrap();
        let scene = load(b.write(&sub));
        for mode in MODES {
            for f in render(&scene, mode, 1..=2, "inside") {
                let label = format!("{mode:?} two-sided {two_sided} frame {}", f.stats.frame);
                assert_eq!(max_value(&f), 0.0, "{label}: light inside a closed box");
                assert!(
                    aov(&f, "objectId").iter().all(|&id| id == inside as f32),
                    "{label}: a camera ray left the box"
                );
            }
        }
    }
}

/// Cameras looking straight up at the dome's pole (where u is undefined and
/// the sampling pdf is 0) and straight down onto the ground. Up: the frame
/// shows only sky around the zenith of sky_lamps, whose colour is
/// (0.35, 0.5, 0.9): every pixel within 0.03 of it (measured 0.014, the
/// sky's gradient over the field of view). Down: the ground and all four
/// boxes are seen, lit (mean above 0.2; measured 0.56-0.58).
#[test]
fn cameras_looking_down_the_poles() {
    let dir = tempfile::tempdir().unwrap();
    let zenith = [0.35f32, 0.5, 0.9];
    for up in [true, false] {
        let mut b = reference_layout(1.0);
        b.camera = if up {
            pole_camera([0.0, 0.3, 3.0], true)
        } else {
            pole_camera([0.0, 4.0, 0.0], false)
        };
        let sub = dir.path().join(format!("up_{up}"));
        std::fs::create_dir(&sub).unwrap();
        let scene = load(b.write(&sub));
        for mode in MODES {
            for f in render(&scene, mode, 1..=2, if up { "up" } else { "down" }) {
                let label = format!("{mode:?} up {up} frame {}", f.stats.frame);
                if up {
                    let worst = f
                        .image
                        .rgb
                        .iter()
                        .flat_map(|p| p.iter().zip(zenith).map(|(a, b)| (a - b).abs()))
                        .fold(0.0f32, f32::max);
                    eprintln!("{label}: worst {worst}");
                    assert!(worst < 0.03, "{label}: {worst} from the zenith colour");
                } else {
                    let ids = aov(&f, "objectId");
                    for prim in 0..4 {
                        assert!(ids.contains(&(prim as f32)), "{label}: prim {prim} unseen");
                    }
                    eprintln!("{label}: mean {}", mean(&f));
                    assert!(mean(&f) > 0.2, "{label}: mean {}", mean(&f));
                }
            }
        }
    }
}

/// An all-black dome: no light anywhere, so every pixel is exactly 0 (the
/// sampling distribution has a total of 0 and the bandwidths nothing to analyse).
#[test]
fn all_black_environment_gives_a_black_image() {
    let dir = tempfile::tempdir().unwrap();
    let mut b = reference_layout(1.0);
    let map = dir.path().join("black.exr");
    write_envmap(&map, 32, |_, _| 0.0);
    b.dome_texture = Some(map);
    let scene = load(b.write(dir.path()));
    for mode in MODES {
        for f in render(&scene, mode, 1..=3, "black") {
            assert_eq!(max_value(&f), 0.0, "{mode:?} frame {}", f.stats.frame);
        }
    }
}

/// Irradiance on an upward-facing surface from the scene's dome, by midpoint
/// quadrature of the dome's own `eval` in lat-long coordinates (`n` x `n/2`
/// cells over the upper hemisphere, dw = 2 pi^2 sin(theta) du dv).
fn upward_irradiance(scene: &Scene, n: usize) -> f64 {
    use std::f64::consts::PI;
    let r = Renderer::new(scene, params(Mode::Mis)).unwrap();
    let env = &r.world().env;
    let (rows, cols) = (n / 2, n);
    let mut sum = 0.0;
    for j in 0..rows {
        let theta = PI / 2.0 * (j as f64 + 0.5) / rows as f64;
        for i in 0..cols {
            let phi = 2.0 * PI * (i as f64 + 0.5) / cols as f64;
            let d = glam::Vec3::new(
                (theta.sin() * phi.cos()) as f32,
                theta.cos() as f32,
                (theta.sin() * phi.sin()) as f32,
            );
            let l = env.eval(d).x as f64;
            sum += l * theta.cos() * theta.sin();
        }
    }
    sum * (PI / 2.0 / rows as f64) * (2.0 * PI / cols as f64)
}

/// One texel at 1e6 among texels of 0.01: a sun of 8 orders of magnitude,
/// once in the sky and once in the pole row (its texel spans a tiny solid
/// angle, and eval holds it constant up to the pole). Importance sampling
/// must find it and MIS weights must not overflow. Sensible: the unshadowed
/// Lambert ground (albedo 0.5) reflects 0.5/pi times the irradiance, which a
/// quadrature of the dome's eval gives; the ground's median pixel is checked
/// against it within 3% (measured: within 1%; the ground is mostly unshadowed).
#[test]
fn environment_with_one_very_bright_texel() {
    let dir = tempfile::tempdir().unwrap();
    for (name, hot) in [("sky", (20, 8)), ("pole", (5, 0))] {
        let mut b = reference_layout(1.0);
        let map = dir.path().join(format!("{name}.exr"));
        write_envmap(&map, 32, |x, y| if (x, y) == hot { 1e6 } else { 0.01 });
        b.dome_texture = Some(map);
        let sub = dir.path().join(name);
        std::fs::create_dir(&sub).unwrap();
        let scene = load(b.write(&sub));
        let analytic = 0.5 / std::f64::consts::PI * upward_irradiance(&scene, 2048);
        for mode in MODES {
            for f in render(&scene, mode, 1..=2, name) {
                let ground = median_on(&f, 0) as f64;
                eprintln!("{mode:?} {name}: ground {ground:.3} vs {analytic:.3}");
                assert!(
                    (ground / analytic - 1.0).abs() < 0.03,
                    "{mode:?} {name} frame {}: ground {ground}, analytic {analytic}",
                    f.stats.frame
                );
            }
        }
    }
}

/// Mean absolute difference of `a` and `b` over the pixels `which`.
fn mean_abs_on(a: &RenderedFrame, b: &RenderedFrame, which: &[usize]) -> f64 {
    let sum: f64 = which
        .iter()
        .flat_map(|&i| a.image.rgb[i].iter().zip(&b.image.rgb[i]))
        .map(|(x, y)| (x - y).abs() as f64)
        .sum();
    sum / (3 * which.len().max(1)) as f64
}

/// A glossy orange box crossing the whole frame in one frame: 5.5 units per
/// frame (132 per second) where the frame is 6.4 units wide, so it is off
/// screen at frame 1, at the left edge at 2, at the right edge at 3, gone at 4;
/// a frame later its points and its shadow's are invalid, which the cache
/// must notice (the z-test and the lifespan B_t). Sensible: the cached
/// frames equal the adaptive ones within noise, both over the whole frame
/// and on the pixels the box has just left, so no ghost of the box stays.
/// Yardstick: the same adaptive render with another seed. Margins: over the
/// whole frame 1.25x its RMSE (measured: at most 0.95x; with the lifespan
/// test off, `temporal: false`, the box's shadow ghosts and frame 4 reaches
/// 1.29x), on the pixels the box left 2x its mean absolute difference there
/// (measured: at most 0.5x; the z-test catches those in either case).
#[test]
fn extremely_fast_motion() {
    let dir = tempfile::tempdir().unwrap();
    let mut b = reference_layout(1.0);
    let c = cube(0.5);
    let c = b.mesh(&c.0, &c.1);
    let xform: Vec<(f64, Value)> = (1..=4)
        .map(|t| {
            (
                t as f64,
                translation([-8.25 + 5.5 * (t - 1) as f64, 1.0, 1.0]),
            )
        })
        .collect();
    let fast = b.prim(c, METAL, false, &xform) as f32;
    let scene = load(b.write(dir.path()));
    render(&scene, Mode::Mis, 1..=4, "fast");
    let adaptive = render(&scene, Mode::Adaptive, 1..=4, "fast");
    let noise = render_with(&scene, other_seed(Mode::Adaptive), 1..=4, "fast");
    let cached = render(&scene, Mode::Cached, 1..=4, "fast");
    for f in 1..4 {
        let (a, n, c) = (&adaptive[f], &noise[f], &cached[f]);
        let frame = a.stats.frame;
        let (e, yardstick) = (rmse(a, c), rmse(a, n));
        // the pixels that showed the box last frame and show something else now
        let (was, is) = (aov(&adaptive[f - 1], "objectId"), aov(a, "objectId"));
        let left: Vec<usize> = (0..was.len())
            .filter(|&i| was[i] == fast && is[i] != fast)
            .collect();
        let (ghost, ghost_noise) = (mean_abs_on(a, c, &left), mean_abs_on(a, n, &left));
        eprintln!(
            "frame {frame}: rmse {e:.4} (noise {yardstick:.4}); {} pixels left: {ghost:.4} (noise {ghost_noise:.4})",
            left.len()
        );
        assert!(
            e <= 1.25 * yardstick,
            "frame {frame}: cached vs adaptive RMSE {e} (noise {yardstick})"
        );
        assert!(
            ghost <= 2.0 * ghost_noise,
            "frame {frame}: where the box was, cached differs by {ghost} (noise {ghost_noise})"
        );
    }
}
