//! The cache's visibility probe (`integrate::point::visibility_probe`): a
//! few fixed directions per pixel whose bits say which are unblocked. The
//! occlusion test rests on two properties: the same surface point in the
//! same scene gives the same bits, whatever happened in between, and an
//! occluder that moved changes bits only where it crosses the directions.

mod common;

use common::*;
use fresco::camera::Camera;
use fresco::integrate::point::{visibility_probe, PROBE_BSDF_DIRECTIONS, PROBE_LIGHT_DIRECTIONS};
use fresco::scene::{ChangeTracker, Scene};
use fresco::shading::{gbuffer, RayCounts, World};

/// Every shadeable pixel's probe from the surface of `gb` (the G-buffer of
/// one frame), in the world's current frame.
fn probes(world: &World, gb: &gbuffer::GBuffer, rays: &mut RayCounts) -> Vec<Option<u16>> {
    gb.pixels
        .iter()
        .enumerate()
        .map(|(i, px)| {
            px.shading
                .map(|sp| visibility_probe(world, &sp.surface, sp.wo, i as u32, rays))
        })
        .collect()
}

#[test]
fn the_probe_repeats_itself_and_sees_only_what_moved() {
    let scene = Scene::load(shot("helico.usda")).unwrap();
    let mut world = World::new(&scene).unwrap();
    let mut tracker = ChangeTracker::new();
    let mut go_to = |world: &mut World, t: f64| {
        let state = scene.at(t);
        let changes = tracker.observe(&scene, &state);
        let camera = Camera::new(&state.camera, 96, 54);
        world.set_frame(state, &changes).unwrap();
        camera
    };
    let camera = go_to(&mut world, 1.0);
    let gb = gbuffer::build(&world, &camera, 4, 0, 1);
    let mut rays = RayCounts::default();
    let first = probes(&world, &gb, &mut rays);
    let shadeable = first.iter().filter(|p| p.is_some()).count();
    let directions = (PROBE_LIGHT_DIRECTIONS + PROBE_BSDF_DIRECTIONS) as u64;
    assert!(shadeable > 1000);
    assert!(rays.shadow > 0 && rays.shadow <= shadeable as u64 * directions);
    // some directions of the ground are blocked (the helicopter) and some not
    let bits: u32 = first.iter().flatten().map(|b| b.count_ones()).sum();
    assert!(bits > 0 && (bits as u64) < shadeable as u64 * directions);
    assert_eq!(
        probes(&world, &gb, &mut rays),
        first,
        "same scene, same bits"
    );

    // the rotor turns: the same surfaces now see it elsewhere
    go_to(&mut world, 2.0);
    let second = probes(&world, &gb, &mut rays);
    let changed = first.iter().zip(&second).filter(|(a, b)| a != b).count();
    eprintln!("{changed} of {shadeable} pixels' probes changed with the rotor");
    // measured at 96x54: 480 of 3522
    assert!(changed > 0, "the blades cross some probes");
    assert!(
        changed * 4 < shadeable,
        "{changed} of {shadeable}: only near the rotor"
    );

    // and back: the bits are the first frame's again
    go_to(&mut world, 1.0);
    assert_eq!(probes(&world, &gb, &mut rays), first, "back to frame 1");
}
