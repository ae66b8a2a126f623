//! Every fixture exports, validates against the schema, loads and round-trips
//! deterministically; motion is exact on analytic motion; change tracking
//! reports exactly what moved.

mod common;

use std::f64::consts::PI;

use common::*;
use fresco::scene::import::{load_json, usd};
use fresco::scene::{ChangeTracker, Scene};
use glam::DVec3;

fn schema() -> jsonschema::Validator {
    let text = std::fs::read_to_string(repo().join("schemas/scene.schema.json")).unwrap();
    jsonschema::validator_for(&serde_json::from_str(&text).unwrap()).expect("the schema compiles")
}

#[test]
fn every_fixture_exports_validates_loads_and_round_trips() {
    let validator = schema();
    let shots = all_shots();
    assert!(shots.len() >= 6, "fixtures missing: {shots:?}");
    for shot in shots {
        let a = tempfile::tempdir().unwrap();
        let b = tempfile::tempdir().unwrap();
        let ja = usd::export(&shot, a.path()).unwrap_or_else(|e| panic!("{e}"));
        let jb = usd::export(&shot, b.path()).unwrap();
        let value: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&ja).unwrap()).unwrap();
        let errors: Vec<String> = validator
            .iter_errors(&value)
            .map(|e| format!("{} at {}", e, e.instance_path))
            .collect();
        assert!(
            errors.is_empty(),
            "{}: schema violations: {errors:#?}",
            shot.display()
        );
        assert_eq!(
            std::fs::read(&ja).unwrap(),
            std::fs::read(&jb).unwrap(),
            "{}: JSON differs",
            shot.display()
        );
        let bin = |j: &std::path::Path| std::fs::read(j.with_extension("bin")).unwrap();
        assert_eq!(bin(&ja), bin(&jb), "{}: geometry differs", shot.display());
        let scene = load_json(&ja, &shot).unwrap_or_else(|e| panic!("{e}"));
        assert!(!scene.prims.is_empty(), "{}: no prims", shot.display());
        // evaluating every frame gives finite transforms and motion
        let (first, last) = scene.frame_range();
        for f in first..=last {
            let frame = scene.at(f as f64);
            for p in &frame.prims {
                assert!(
                    p.world_from_object.is_finite()
                        && p.motion.linear.is_finite()
                        && p.motion.angular.is_finite()
                );
            }
        }
    }
}

fn assert_close(a: DVec3, b: DVec3, tol: f64, what: &str) {
    assert!(
        (a - b).length() <= tol * b.length().max(1.0),
        "{what}: {a:?} vs {b:?}"
    );
}

#[test]
fn translating_cube_and_rotor_honour_time_codes_per_second() {
    // motion.usda: 48 time codes per second; the cube moves 0.25 units per
    // code (12 units/s), the rotor turns 2.5 degrees per code (2 pi / 3 rad/s)
    let scene = Scene::load(shot("motion.usda")).unwrap();
    assert_eq!(scene.stage.time_codes_per_second, 48.0);
    let cube = scene.prim_by_path("/World/Cube").expect("cube");
    let rotor = scene.prim_by_path("/World/Rotor").expect("rotor");
    let (first, last) = scene.frame_range();
    for f in first..=last {
        let frame = scene.at(f as f64);
        assert_close(
            frame.prims[cube].motion.linear,
            DVec3::new(12.0, 0.0, 0.0),
            1e-9,
            "cube v",
        );
        assert_close(
            frame.prims[cube].motion.angular,
            DVec3::ZERO,
            1e-9,
            "cube omega",
        );
        assert_close(
            frame.prims[rotor].motion.angular,
            DVec3::new(0.0, 2.0 * PI / 3.0, 0.0),
            1e-9,
            "rotor omega",
        );
        // between frames too (past the last authored sample USD holds the value)
        if f < last {
            let mid = scene.at(f as f64 + 0.5);
            assert_close(
                mid.prims[rotor].motion.angular,
                DVec3::new(0.0, 2.0 * PI / 3.0, 0.0),
                1e-9,
                "rotor omega",
            );
        }
    }
    // a point on the rotor moves at omega x r
    let frame = scene.at(3.0);
    let m = frame.prims[rotor].motion;
    let p = m.origin + DVec3::new(1.0, 0.0, 0.0);
    assert_close(
        m.velocity_at(p),
        m.linear + DVec3::new(0.0, 2.0 * PI / 3.0, 0.0).cross(DVec3::X),
        1e-12,
        "point",
    );
}

#[test]
fn rotating_parent_with_translating_children_composes() {
    // nested.usda: Spinner turns at pi/2 rad/s about +Y; ArmA moves (1.2, 0, 0)
    // units/s and ArmB (0, 0.48, 0) units/s in the Spinner's space.
    let scene = Scene::load(shot("nested.usda")).unwrap();
    let omega = DVec3::new(0.0, PI / 2.0, 0.0);
    for (path, local_v) in [
        ("/World/Spinner/ArmA/Cube", DVec3::new(1.2, 0.0, 0.0)),
        ("/World/Spinner/ArmB/Cube", DVec3::new(0.0, 0.48, 0.0)),
    ] {
        let id = scene.prim_by_path(path).expect(path);
        let (first, last) = scene.frame_range();
        // interior frames: the mean of the two adjacent screws; a rotating
        // parent carrying a translating child is not one constant screw, so
        // the sampled world transforms give its velocity to second order in
        // the frame step ((omega dt)^2 / 6 ~ 7e-4 here). Angular velocity is exact.
        for f in first + 1..last {
            let frame = scene.at(f as f64);
            let m = frame.prims[id].motion;
            let parent = glam::DQuat::from_rotation_y(PI / 2.0 * (f - first) as f64 / 24.0);
            let expected = omega.cross(m.origin) + parent * local_v;
            assert_close(m.angular, omega, 1e-9, "omega");
            assert_close(m.linear, expected, 1e-3, &format!("{path} v at frame {f}"));
        }
    }
}

#[test]
fn deforming_mesh_velocities_authored_and_finite_differences() {
    // deform.usda: y = 0.1 sin(2 pi (x/2 - t/24)), velocities authored in units/s
    let mut scene = Scene::load(shot("deform.usda")).unwrap();
    let flag = scene.prim_by_path("/World/Flag").expect("flag");
    let analytic = |x: f32, t: f64| -> f32 {
        (-0.1 * 2.0 * PI / 24.0 * (2.0 * PI * (x as f64 / 2.0 - t / 24.0)).cos() * 24.0) as f32
    };
    let check = |scene: &Scene, tol: f32| {
        for t in [3.0, 10.0, 17.0] {
            let frame = scene.at(t);
            let state = &frame.prims[flag];
            let points = state.points.as_ref().expect("deformed points");
            let v = state.point_velocities.as_ref().expect("velocities");
            let vmax = v.iter().map(|v| v.length()).fold(0.0, f32::max);
            assert!(vmax > 0.1, "the flag moves");
            for (p, v) in points.iter().zip(v.iter()) {
                let want = analytic(p.x, t);
                let err = (v.y - want).abs().max(v.x.abs()).max(v.z.abs());
                assert!(err <= tol * vmax, "t={t} x={}: v {v:?} want y {want}", p.x);
            }
        }
    };
    check(&scene, 1e-4);
    // without authored velocities: central differences of the point samples,
    // second order in the frame step: (2 pi / 24)^2 / 6 ~ 1.1e-2
    scene.prims[flag].deformation.as_mut().unwrap().velocities = None;
    check(&scene, 2e-2);
}

#[test]
fn static_shot_has_empty_change_sets_after_its_first_frame() {
    let scene = Scene::load(shot("static.usda")).unwrap();
    assert!(scene.prims.iter().all(|p| p.is_static()));
    let mut tracker = ChangeTracker::new();
    let (first, last) = scene.frame_range();
    for f in first..=last {
        let changes = tracker.observe(&scene, &scene.at(f as f64));
        assert_eq!(changes.initial, f == first);
        assert!(changes.is_empty(), "frame {f}: {changes:?}");
    }
}

#[test]
fn helico_change_sets_are_exactly_the_rotor_prims() {
    let scene = Scene::load(shot("helico.usda")).unwrap();
    let rotor: Vec<usize> = (0..scene.prims.len())
        .filter(|&i| scene.prims[i].path.starts_with("/World/Helico/Rotor/"))
        .collect();
    assert!(rotor.len() >= 4, "blades: {rotor:?}");
    let mut tracker = ChangeTracker::new();
    let (first, last) = scene.frame_range();
    for f in first..=last {
        let changes = tracker.observe(&scene, &scene.at(f as f64));
        if f > first {
            assert_eq!(changes.prims(), rotor, "frame {f}");
            assert!(!changes.camera && !changes.dome);
        }
    }
    // re-evaluating the same frame changes nothing
    let again = tracker.observe(&scene, &scene.at(last as f64));
    assert!(again.is_empty());
}

#[test]
fn orbiting_camera_is_tracked_and_car_prims_are_static() {
    let scene = Scene::load(shot("car.usda")).unwrap();
    let mut tracker = ChangeTracker::new();
    tracker.observe(&scene, &scene.at(1.0));
    let changes = tracker.observe(&scene, &scene.at(2.0));
    assert!(changes.camera && changes.prims().is_empty(), "{changes:?}");
    let cam = scene.at(5.0).camera;
    assert!(
        cam.motion.angular.length() > 0.0,
        "the orbit turns the camera"
    );
}
