//! The cache's visibility probe (`integrate::point::visibility_probe`): a
//! few fixed directions per pixel whose bits say which are unblocked. The
//! occlusion test rests on two properties: the same surface point in the
//! same scene gives the same bits, whatever happened in between, and an
//! occluder that moved changes bits only where it crosses the directions.

mod common;

use common::*;
use fresco::camera::Camera;
use fresco::integrate::point::{
    visibility_probe, MAX_PROBE_BSDF_DIRECTIONS, MIN_PROBE_BSDF_DIRECTIONS, PROBE_LIGHT_DIRECTIONS,
};
use fresco::scene::{ChangeTracker, Scene};
use fresco::shading::{gbuffer, RayCounts, World};

/// The BSDF directions of a default (`--quality 1`) probe.
const BSDF_DIRECTIONS: usize = MIN_PROBE_BSDF_DIRECTIONS as usize;

/// Every shadeable pixel's probe of `bsdf` BSDF directions from the surface
/// of `gb` (the G-buffer of one frame), in the world's current frame.
fn probes_of(
    world: &World,
    gb: &gbuffer::GBuffer,
    bsdf: usize,
    rays: &mut RayCounts,
) -> Vec<Option<u16>> {
    gb.pixels
        .iter()
        .enumerate()
        .map(|(i, px)| {
            px.shading
                .map(|sp| visibility_probe(world, &sp.surface, sp.wo, i as u32, bsdf, rays))
        })
        .collect()
}

fn probes(world: &World, gb: &gbuffer::GBuffer, rays: &mut RayCounts) -> Vec<Option<u16>> {
    probes_of(world, gb, BSDF_DIRECTIONS, rays)
}

/// helico's world at time code `t` and its camera at 96x54.
fn helico_at(scene: &Scene, world: &mut World, tracker: &mut ChangeTracker, t: f64) -> Camera {
    let state = scene.at(t);
    let changes = tracker.observe(scene, &state);
    let camera = Camera::new(&state.camera, 96, 54);
    world.set_frame(state, &changes).unwrap();
    camera
}

#[test]
fn the_probe_repeats_itself_and_sees_only_what_moved() {
    let scene = Scene::load(shot("helico.usda")).unwrap();
    let mut world = World::new(&scene).unwrap();
    let mut tracker = ChangeTracker::new();
    let mut go_to = |world: &mut World, t: f64| helico_at(&scene, world, &mut tracker, t);
    let camera = go_to(&mut world, 1.0);
    let gb = gbuffer::build(&world, &camera, 4, 0, 1);
    let mut rays = RayCounts::default();
    let first = probes(&world, &gb, &mut rays);
    let shadeable = first.iter().filter(|p| p.is_some()).count();
    let directions = PROBE_LIGHT_DIRECTIONS as u64 + BSDF_DIRECTIONS as u64;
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

#[test]
fn more_bsdf_directions_extend_the_probe_and_see_more_of_the_rotor() {
    let scene = Scene::load(shot("helico.usda")).unwrap();
    let mut world = World::new(&scene).unwrap();
    let mut tracker = ChangeTracker::new();
    let camera = helico_at(&scene, &mut world, &mut tracker, 1.0);
    let gb = gbuffer::build(&world, &camera, 4, 0, 1);
    let most = MAX_PROBE_BSDF_DIRECTIONS as usize;
    let mut rays = RayCounts::default();
    let (few, many) = (
        probes(&world, &gb, &mut rays),
        probes_of(&world, &gb, most, &mut rays),
    );
    // the first directions are the fewer directions' own (a nested
    // sequence): bits stored under one count test the same rays under the
    // other, and a larger budget only adds rays
    let low = (1u16 << (PROBE_LIGHT_DIRECTIONS as usize + BSDF_DIRECTIONS)) - 1;
    assert!(few.iter().zip(&many).all(|(f, m)| *f == m.map(|m| m & low)));

    helico_at(&scene, &mut world, &mut tracker, 2.0);
    let (few_2, many_2) = (
        probes(&world, &gb, &mut rays),
        probes_of(&world, &gb, most, &mut rays),
    );
    let changed = |a: &[Option<u16>], b: &[Option<u16>]| -> Vec<bool> {
        a.iter().zip(b).map(|(x, y)| x != y).collect()
    };
    let (seen_few, seen_many) = (changed(&few, &few_2), changed(&many, &many_2));
    assert!(seen_few.iter().zip(&seen_many).all(|(&f, &m)| !f || m));
    let count = |seen: &[bool]| seen.iter().filter(|&&s| s).count();
    eprintln!(
        "the rotor changed {} probes of {BSDF_DIRECTIONS} BSDF directions, {} of {most}",
        count(&seen_few),
        count(&seen_many)
    );
    assert!(
        count(&seen_many) > count(&seen_few) + count(&seen_few) / 4,
        "the directions between the few find crossings they miss"
    );
}
