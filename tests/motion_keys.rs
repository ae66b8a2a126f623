//! Motion exactly at the keys of an animation, first and last included: at a
//! key the reported motion is the mean of the screws of the sides on which
//! the prim moves, and a side where it holds still does not halve the other.

mod common;

use std::f64::consts::PI;

use common::*;
use fresco::scene::{RigidMotion, Scene, TimeSamples, Xform};
use glam::DVec3;

/// The constant twist behind a motion: angular velocity and the velocity of
/// the world origin carried along (`linear - omega x origin`).
fn twist(m: &RigidMotion) -> (DVec3, DVec3) {
    (m.angular, m.linear - m.angular.cross(m.origin))
}

/// The test's own notion of a held interval: the two sample matrices agree
/// far below any motion the fixtures author (1e-12 of their size).
fn held(a: &Xform, b: &Xform) -> bool {
    let (a, b) = (a.matrix.to_cols_array(), b.matrix.to_cols_array());
    let size = a.iter().chain(&b).fold(1.0_f64, |m, x| m.max(x.abs()));
    a.iter().zip(&b).all(|(x, y)| (x - y).abs() <= 1e-12 * size)
}

fn close(a: DVec3, b: DVec3, what: &str) {
    assert!(
        (a - b).length() <= 1e-9 * b.length().max(1.0),
        "{what}: {a:?}, expected {b:?}"
    );
}

/// Checks the motion at every key of `samples` against the screws of the
/// intervals either side, read in the middle of each interval.
fn check_keys(
    scene: &Scene,
    samples: &TimeSamples<Xform>,
    what: &str,
    motion: impl Fn(&Scene, f64) -> RigidMotion,
) -> usize {
    if samples.is_constant() {
        return 0;
    }
    let (times, values) = (samples.times(), samples.values());
    let n = times.len();
    let side = |j: usize| -> Option<(DVec3, DVec3)> {
        (!held(&values[j], &values[j + 1]))
            .then(|| twist(&motion(scene, 0.5 * (times[j] + times[j + 1]))))
    };
    for i in 0..n {
        let left = (i > 0).then(|| side(i - 1)).flatten();
        let right = (i + 1 < n).then(|| side(i)).flatten();
        let expected = match (left, right) {
            (Some(l), Some(r)) => ((l.0 + r.0) * 0.5, (l.1 + r.1) * 0.5),
            (Some(s), None) | (None, Some(s)) => s,
            (None, None) => (DVec3::ZERO, DVec3::ZERO),
        };
        let got = twist(&motion(scene, times[i]));
        let at = format!("{what} at key t={}", times[i]);
        close(got.0, expected.0, &format!("{at}: angular"));
        close(got.1, expected.1, &format!("{at}: linear (of the origin)"));
    }
    n
}

#[test]
fn every_prim_at_every_key_of_every_fixture() {
    let mut keys = 0;
    for path in all_shots() {
        let scene = Scene::load(&path).unwrap_or_else(|e| panic!("{e}"));
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        for (id, prim) in scene.prims.iter().enumerate() {
            keys += check_keys(
                &scene,
                &prim.xform,
                &format!("{name}: {}", prim.path),
                |s, t| s.at(t).prims[id].motion,
            );
        }
        keys += check_keys(
            &scene,
            &scene.camera.xform,
            &format!("{name}: camera"),
            |s, t| s.at(t).camera.motion,
        );
    }
    assert!(keys > 500, "only {keys} keys checked");
}

#[test]
fn children_of_a_steady_rotor_keep_its_rate_at_its_last_key() {
    // keyed.usda: /World/Hub turns 20 degrees per code (8 pi / 3 rad/s) from
    // frame 1 to its last key at 24, its static children with it
    let scene = Scene::load(shot("keyed.usda")).unwrap();
    let omega = DVec3::new(0.0, 8.0 * PI / 3.0, 0.0);
    let hub = scene.prim_by_path("/World/Hub").unwrap();
    let (first, last) = scene.frame_range();
    for path in ["/World/Hub", "/World/Hub/ArmA", "/World/Hub/ArmB"] {
        let id = scene.prim_by_path(path).unwrap();
        for f in first..=last {
            let frame = scene.at(f as f64);
            let m = frame.prims[id].motion;
            close(m.angular, omega, &format!("{path} frame {f}: angular"));
            // a point of the hub's axis stays put: the child's origin orbits it
            let axis = frame.prims[hub].motion.origin;
            let expected = omega.cross(m.origin - axis);
            close(m.linear, expected, &format!("{path} frame {f}: linear"));
        }
    }
    // /World/Late starts at its key 6 and stops at 18 at full rate (2 pi rad/s)
    let tip = scene.prim_by_path("/World/Late/Tip").unwrap();
    for f in first..=last {
        let m = scene.at(f as f64).prims[tip].motion;
        let expected = if (6..=18).contains(&f) { 2.0 * PI } else { 0.0 };
        assert!(
            (m.angular.length() - expected).abs() <= 1e-9 * expected.max(1.0),
            "/World/Late/Tip frame {f}: {} rad/s, expected {expected}",
            m.angular.length()
        );
    }
}
