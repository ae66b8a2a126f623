//! USD that production stages contain: concave polygons and holes,
//! references and payloads, warnings by prim path, PointInstancers.

mod common;

use common::*;
use fresco::scene::Scene;
use glam::Vec3;

/// Sum of the triangles' areas of a prim's mesh, and the smallest cosine
/// between a triangle's normal and `facing` (negative: a folded triangle).
fn area_and_facing(scene: &Scene, path: &str, facing: Vec3) -> (f32, f32) {
    let id = scene.prim_by_path(path).unwrap_or_else(|| panic!("no {path}"));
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
