//! USD that production stages contain: concave polygons and holes,
//! references and payloads, warnings by prim path, PointInstancers.

mod common;

use common::*;
use fresco::scene::Scene;
use glam::Vec3;

/// Sum of the triangles' areas of a prim's mesh, and the smallest cosine
/// between a triangle's normal and `facing` (negative: a folded triangle).
fn area_and_facing(scene: &Scene, path: &str, facing: Vec3) -> (f32, f32) {
    let id = scene
        .prim_by_path(path)
        .unwrap_or_else(|| panic!("no {path}"));
    let mesh = &scene.meshes[scene.prims[id].mesh];
    let mut area = 0.0;
    let mut worst = 1.0f32;
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| mesh.points[i as usize]);
        let n = (b - a).cross(c - a);
        area += 0.5 * n.length();
        worst = worst.min(n.normalize().dot(facing));
    }
    (area, worst)
}

#[test]
fn concave_polygons_cover_exactly_their_area_and_holes_are_not_rendered() {
    // concave.usda: areas and facings in its doc string
    let scene = Scene::load(shot("concave.usda")).unwrap_or_else(|e| panic!("{e}"));
    for (path, want, facing) in [
        ("/World/U", 7.0, Vec3::Y),
        ("/World/L", 3.0, Vec3::Z),
        ("/World/Holed", 1.0, Vec3::Y),
    ] {
        let (area, worst) = area_and_facing(&scene, path, facing);
        assert!(
            (area - want).abs() < 1e-5,
            "{path}: triangles cover {area}, the polygon is {want}"
        );
        assert!(worst > 0.999, "{path}: a triangle faces away ({worst})");
    }
}

/// A stage that must fail to export: the exporter's message.
fn export_error(name: &str) -> String {
    let path = bad(name);
    match Scene::load(&path) {
        Err(e @ fresco::scene::SceneError::Export { .. }) => e.to_string(),
        Err(e) => panic!("{name}: expected an export error, got {e}"),
        Ok(_) => panic!("{name} loaded"),
    }
}

#[test]
fn references_and_payloads_compose_and_missing_ones_are_errors() {
    // references.usda: the crate asset (a cube 0.5 above its origin) by
    // reference at x = -2 and by payload at x = 2
    let scene = Scene::load(shot("references.usda")).unwrap_or_else(|e| panic!("{e}"));
    for (path, x) in [
        ("/World/ByReference/Geom", -2.0),
        ("/World/ByPayload/Geom", 2.0),
    ] {
        let id = scene
            .prim_by_path(path)
            .unwrap_or_else(|| panic!("{path} not composed"));
        let m = scene.at(1.0).prims[id].world_from_object;
        let origin = m.transform_point3(glam::DVec3::ZERO);
        assert!(
            (origin - glam::DVec3::new(x, 0.0, 0.0)).length() < 1e-9,
            "{path}: {origin:?}"
        );
        assert_eq!(scene.meshes[scene.prims[id].mesh].triangles.len(), 12);
    }
    for (name, field, asset) in [
        ("missing_reference.usda", "references", "no_such_asset.usda"),
        ("missing_payload.usda", "payload", "no_such_payload.usda"),
    ] {
        let text = export_error(name);
        let line = format!("{}: /World/Missing: {field}: ", bad(name).display());
        assert!(text.contains(&line), "{name}: no '{line}' in: {text}");
        assert!(
            text.contains(asset),
            "{name}: the asset is not named: {text}"
        );
        // the one line, without usd-core's own diagnostics around it
        assert!(
            !text.contains("_ReportErrors"),
            "{name}: usd-core noise in: {text}"
        );
    }
}

fn fresco(args: &[&std::ffi::OsStr]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_fresco"))
        .args(args)
        .output()
        .expect("fresco runs")
}

#[test]
fn unsupported_content_is_warned_by_prim_path_and_refused_with_strict() {
    // unsupported.usda: its doc string lists what fresco does not render
    let want = [
        ("/World/Sun", "light", "DistantLight"),
        ("/World/Bulb", "light", "SphereLight"),
        ("/World/Softbox", "light", "RectLight"),
        ("/World/Spot", "light", "DiskLight"),
        ("/World/Tube", "light", "CylinderLight"),
        ("/World/Smooth", "subdivisionScheme", "control mesh"),
        (
            "/World/MoreLooks/Glow/PreviewSurface",
            "inputs:emissiveColor",
            "emission",
        ),
        (
            "/World/Camera",
            "shutter:open",
            "motion blur is not rendered",
        ),
    ];
    let path = shot("unsupported.usda");
    // counted in the scene JSON, in order
    let dir = tempfile::tempdir().unwrap();
    let json =
        fresco::scene::import::usd::export(&path, dir.path()).unwrap_or_else(|e| panic!("{e}"));
    let value: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let got: Vec<(String, String, String)> = value["warnings"]
        .as_array()
        .expect("a warnings list")
        .iter()
        .map(|w| {
            let s = |k: &str| w[k].as_str().unwrap().to_string();
            (s("prim"), s("field"), s("message"))
        })
        .collect();
    assert_eq!(got.len(), want.len(), "{got:#?}");
    for ((prim, field, message), (wp, wf, wm)) in got.iter().zip(want) {
        assert_eq!((prim.as_str(), field.as_str()), (wp, wf), "{got:#?}");
        assert!(message.contains(wm), "{prim}: {message}");
    }
    // kept by the loaded scene, and listed in a render's shot summary
    let scene = fresco::scene::Scene::load(&path).unwrap();
    let kept: Vec<(String, String, String)> = scene
        .warnings
        .iter()
        .map(|w| (w.prim.clone(), w.field.clone(), w.message.clone()))
        .collect();
    assert_eq!(kept, got);
    let out_dir = tempfile::tempdir().unwrap();
    let exr = out_dir.path().join("u.exr");
    let mut args: Vec<&std::ffi::OsStr> = vec!["render".as_ref(), path.as_os_str()];
    for a in "--mode mis --spp 1 --res 16x9 --frames 1 --quiet --no-preview -o".split(' ') {
        args.push(a.as_ref());
    }
    args.push(exr.as_os_str());
    let out = fresco(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out_dir.path().join("u.summary.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(
        summary["warnings"].as_array().map(Vec::len),
        Some(want.len())
    );
    assert_eq!(summary["warnings"][0]["prim"], "/World/Sun");
    // on stderr, by prim path; the shot still renders what it can
    let out = fresco(&["inspect".as_ref(), path.as_os_str(), "--json".as_ref()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    for (prim, field, _) in want {
        let line = format!("{}: {prim}: {field}: warning: ", path.display());
        assert!(stderr.contains(&line), "no '{line}' in: {stderr}");
    }
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let prims: Vec<&str> = report["prims"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["path"].as_str().unwrap())
        .collect();
    assert!(prims.contains(&"/World/Smooth"), "{prims:?}");
    // --strict: the first one is an error, exit 2
    for command in ["inspect", "render"] {
        let out = fresco(&[command.as_ref(), path.as_os_str(), "--strict".as_ref()]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{command} --strict: {stderr}");
        let line = format!("{}: /World/Sun: light: ", path.display());
        assert!(
            stderr.contains(&line) && stderr.contains("--strict"),
            "{stderr}"
        );
    }
    // a stage without any of it has no warnings at all
    let out = fresco(&["inspect".as_ref(), shot("static.usda").as_os_str()]);
    assert!(
        out.status.success() && out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn point_instancer_instances_are_prims_with_their_own_motion() {
    // instancer.usda: three instances of a 0.5 m cube (its doc string); the
    // instancer sits at (0, 0, -1), instance 1 moves (2.4, 0, 0) units/s
    let path = shot("instancer.usda");
    let names = [
        "/World/Crates[0]/Cube",
        "/World/Crates[1]/Cube",
        "/World/Crates[2]/Cube",
    ];
    let out = fresco(&["inspect".as_ref(), path.as_os_str(), "--json".as_ref()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let prims = report["prims"].as_array().unwrap();
    let listed: Vec<&str> = prims
        .iter()
        .map(|p| p["path"].as_str().unwrap())
        .filter(|p| p.contains("Crates"))
        .collect();
    assert_eq!(
        listed, names,
        "the prototype is drawn only as its instances"
    );
    let by_path = |name: &str| prims.iter().find(|p| p["path"] == name).unwrap();
    // one mesh, shared
    let mesh = by_path(names[0])["mesh"].clone();
    assert!(names.iter().all(|n| by_path(n)["mesh"] == mesh));
    assert_eq!(by_path(names[0])["animated"], false);
    assert_eq!(by_path(names[2])["animated"], false);
    let moving = by_path(names[1]);
    assert_eq!(moving["animated"], true);
    for m in moving["motion"].as_array().unwrap() {
        let f = m["frame"].as_f64().unwrap();
        let v: Vec<f64> = serde_json::from_value(m["linear"].clone()).unwrap();
        let o: Vec<f64> = serde_json::from_value(m["origin"].clone()).unwrap();
        assert!(
            (v[0] - 2.4).abs() < 1e-4 && v[1].abs() < 1e-6 && v[2].abs() < 1e-6,
            "frame {f}: velocity {v:?}"
        );
        let want = [0.1 * (f - 1.0), 0.5, -1.0];
        assert!(
            o.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-5),
            "frame {f}: origin {o:?}"
        );
    }
    // positions (and instance 2's quarter turn) of the static instances
    let scene = Scene::load(&path).unwrap();
    let frame = scene.at(2.0);
    for (name, origin, x_axis) in [
        (names[0], [-2.0, 0.5, -1.0], [1.0, 0.0, 0.0]),
        (names[2], [2.0, 0.5, -1.0], [0.0, 0.0, -1.0]),
    ] {
        let m = frame.prims[scene.prim_by_path(name).unwrap()].world_from_object;
        let o = m.transform_point3(glam::DVec3::ZERO);
        let x = m.transform_vector3(glam::DVec3::X);
        assert!(
            (o - glam::DVec3::from(origin)).length() < 1e-6,
            "{name}: {o:?}"
        );
        // quath: half precision
        assert!(
            (x - glam::DVec3::from(x_axis)).length() < 1e-3,
            "{name}: x axis {x:?}"
        );
    }
}

#[test]
fn concave_polygon_renders_exactly_its_own_pixels() {
    // The U of concave.usda rendered (mis) as exported, against the same
    // prim with a hand-made triangulation of its corners (points in the
    // fixture's order: corners 0..7 of the U, the notch between 4..7).
    let scene = Scene::load(shot("concave.usda")).unwrap();
    let u = scene.prim_by_path("/World/U").unwrap();
    let mut reference = scene.clone();
    let mesh = scene.prims[u].mesh;
    reference.meshes[mesh].triangles = vec![
        [0, 1, 6],
        [0, 6, 7],
        [1, 2, 6],
        [2, 5, 6],
        [2, 3, 5],
        [3, 4, 5],
    ];
    let ids = |s: &Scene| {
        let f = on_threads(2, || {
            render_frame(s, test_params(fresco::render::Mode::Mis, 96, 54), 1)
        });
        aov(&f, "objectId").to_vec()
    };
    let (got, want) = (ids(&scene), ids(&reference));
    let covered = want.iter().filter(|&&id| id == u as f32).count();
    assert!(covered > 200, "the U covers {covered} pixels: not in view?");
    let differ = got.iter().zip(&want).filter(|(a, b)| a != b).count();
    // pixels whose centre lies on a shared edge may go either way
    assert!(
        differ * 100 <= covered,
        "{differ} pixels differ from the U's {covered}"
    );
}
