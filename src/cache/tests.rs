//! Synthetic cases without Embree: a camera looking down at a ground plane
//! (prim 0) and a card (prim 1) one unit above it, G-buffers traced by hand
//! against axis-aligned object-space rectangles, points made from them.

use std::path::PathBuf;

use glam::{DMat3, DMat4, DQuat, DVec3, Vec2, Vec3};

use super::entry::{oct_decode, oct_encode, HAS_KEY_LIGHT, OCT8_ANGLE_ERROR, OCT_ANGLE_ERROR};
use super::*;
use crate::scene::{self, DomeLight, Prim, Scene, StageInfo, TimeSamples, UpAxis, Xform};
use crate::shading::{GPixel, RayCounts, ShadingPoint, Surface};

const W: usize = 32;
const H: usize = 24;
const FRAME: f64 = 1.0 / 24.0;
const MIRROR_PRIM: u32 = 2;

/// Width of a pixel at distance `depth` below the camera (looking straight down).
fn footprint(depth: f64) -> f64 {
    2.0 * depth * (18.0 / 35.0) / W as f64
}

/// Three identity prims (ground, card, mirror) and a camera at (0, 0, 5)
/// looking down -Z, evaluated through `Scene::at` (a `PrimState` cannot be
/// built by hand); tests then edit the public transforms.
fn base_frame() -> FrameScene {
    let constant = |m: DMat4| TimeSamples::constant(Xform::from_matrix(m));
    let scene = Scene {
        source: PathBuf::from("cache-test"),
        stage: StageInfo {
            time_codes_per_second: 24.0,
            frames_per_second: 24.0,
            start_time_code: 0.0,
            end_time_code: 10.0,
            up_axis: UpAxis::Z,
            meters_per_unit: 1.0,
        },
        meshes: vec![],
        materials: vec![],
        prims: (0..3)
            .map(|i| Prim {
                path: format!("/prim{i}"),
                mesh: 0,
                materials: vec![],
                triangle_materials: None,
                double_sided: false,
                xform: constant(DMat4::IDENTITY),
                deformation: None,
            })
            .collect(),
        camera: scene::Camera {
            path: "/camera".into(),
            xform: constant(DMat4::from_translation(DVec3::new(0.0, 0.0, 5.0))),
            focal_length: TimeSamples::constant(35.0),
            horizontal_aperture: 36.0,
            vertical_aperture: 27.0,
            horizontal_aperture_offset: 0.0,
            vertical_aperture_offset: 0.0,
            clipping_range: (0.1, 1000.0),
            pixel_aspect_ratio: 1.0,
        },
        dome: DomeLight {
            path: "/dome".into(),
            texture: None,
            intensity: 1.0,
            exposure: 0.0,
            color: Vec3::ONE,
            xform: constant(DMat4::IDENTITY),
        },
        render_settings: None,
        warnings: Vec::new(),
    };
    scene.at(0.0)
}

fn camera(frame: &FrameScene) -> Camera {
    Camera::new(&frame.camera, W, H)
}

/// An object-space rectangle z = `z` of one prim.
#[derive(Clone, Copy)]
struct Rect {
    prim: u32,
    z: f64,
    min: (f64, f64),
    max: (f64, f64),
}

const GROUND: Rect = Rect {
    prim: 0,
    z: 0.0,
    min: (-100.0, -100.0),
    max: (100.0, 100.0),
};
const CARD: Rect = Rect {
    prim: 1,
    z: 1.0,
    min: (-1.0, -1.0),
    max: (0.5, 1.0),
};

/// Traces pixel centres against the rectangles moved by the frame's
/// transforms; the hit point is computed in f32 like a tracer's.
fn gbuffer(frame: &FrameScene, cam: &Camera, rects: &[Rect]) -> GBuffer {
    let empty = GPixel {
        shading: None,
        direct: Vec3::ZERO,
        depth: f32::INFINITY,
        normal: Vec3::ZERO,
        object: -1.0,
        through_mirror: false,
    };
    let mut pixels = vec![empty; W * H];
    for y in 0..H {
        for x in 0..W {
            let ray = cam.ray(Vec2::new(x as f32 + 0.5, y as f32 + 0.5));
            let mut best: Option<(f64, Rect, DMat4)> = None;
            for r in rects {
                let m = frame.prims[r.prim as usize].world_from_object;
                let inv = m.inverse();
                let o = inv.transform_point3(ray.origin.as_dvec3());
                let d = inv.transform_vector3(ray.dir.as_dvec3());
                if d.z.abs() < 1e-12 {
                    continue;
                }
                let t = (r.z - o.z) / d.z;
                let q = o + d * t;
                let inside = q.x >= r.min.0 && q.x <= r.max.0 && q.y >= r.min.1 && q.y <= r.max.1;
                if t > 0.0 && inside && best.is_none_or(|b| t < b.0) {
                    best = Some((t, *r, m));
                }
            }
            if let Some((t, r, m)) = best {
                let t = t as f32;
                let p = ray.origin + ray.dir * t;
                let n = (DMat3::from_mat4(m.inverse()).transpose() * DVec3::Z)
                    .normalize()
                    .as_vec3();
                pixels[y * W + x] = GPixel {
                    shading: Some(ShadingPoint {
                        surface: Surface {
                            p,
                            ng: n,
                            ns: n,
                            uv: None,
                            prim: r.prim,
                            triangle: 0,
                            material: 0,
                            t,
                            eps: 1e-4,
                        },
                        wo: -ray.dir,
                        throughput: Vec3::ONE,
                        via_mirror: None,
                        distance: t,
                    }),
                    direct: Vec3::ZERO,
                    depth: t,
                    normal: n,
                    object: r.prim as f32,
                    through_mirror: false,
                };
            }
        }
    }
    GBuffer {
        width: W,
        height: H,
        pixels,
        rays: RayCounts::default(),
    }
}

/// Bandwidths of a test point.
#[derive(Clone, Copy)]
struct Bw {
    b_x: f32,
    b_theta: f32,
    b_t: f32,
    view_independent: bool,
}

/// Broad radii: r_x = 1.78, r_theta = 4.4e-3 rad, no motion.
const GLOSSY: Bw = Bw {
    b_x: 0.05,
    b_theta: 20.0,
    b_t: 0.0,
    view_independent: false,
};
const LAMBERT: Bw = Bw {
    view_independent: true,
    ..GLOSSY
};

/// The point shaded at pixel `i`; its radiance's x channel tags the pixel.
fn point_at(gb: &GBuffer, i: usize, bw: Bw) -> Option<RadiancePoint> {
    let sp = gb.pixels[i].shading?;
    Some(RadiancePoint {
        pixel: i as u32,
        group: sp.group(),
        p: sp.surface.p,
        n: sp.surface.ns,
        wo: sp.wo,
        radiance: Vec3::new(i as f32, 1.0, 2.0),
        mu_v: Vec3::new(0.0, 0.6, 0.8),
        sigma_v: 0.1,
        occlusion_ratio: 0.2,
        blocked: 0.1,
        t_min: 2.0,
        b_x: bw.b_x,
        b_theta: bw.b_theta,
        b_t: bw.b_t,
        density: 0.5,
        samples: 16,
        view_independent: bw.view_independent,
        refined: false,
        partial: false,
        key_light: Vec3::ZERO,
        lamps_seen: 0,
        // every pixel its own bits
        visibility: (i as u16).wrapping_mul(40503),
        probe_pixel: i as u32,
    })
}

/// The Lambert points shaded at pixels `range` (all on the ground).
fn lambert_points(gb: &GBuffer, range: std::ops::Range<usize>) -> Vec<RadiancePoint> {
    range.map(|i| point_at(gb, i, LAMBERT).unwrap()).collect()
}

fn all_points(gb: &GBuffer, bw: Bw) -> Vec<RadiancePoint> {
    (0..W * H).filter_map(|i| point_at(gb, i, bw)).collect()
}

fn tag(p: &RadiancePoint) -> usize {
    p.radiance.x as usize
}

/// What a frame in which something moved has seen.
fn seen<'a>(gbuffer: &'a GBuffer, pixel_occlusion: &'a [f32]) -> Observed<'a> {
    Observed {
        gbuffer,
        pixel_occlusion,
        changed: true,
    }
}

fn reproject(
    cache: &mut Cache,
    frame: &FrameScene,
    gb: &GBuffer,
    time: f64,
    settings: &CacheSettings,
) -> Reprojection {
    cache.reproject(frame, &camera(frame), &seen(gb, &[]), time, settings)
}

/// Relative error of a stored radiance channel (f16: 11 significant bits).
const RADIANCE_PRECISION: f32 = 1.0 / 2048.0;
/// Relative error of a stored bandwidth or statistic (bf16: 8 bits).
const BF16_PRECISION: f32 = 1.0 / 256.0;

fn within_f(got: f32, want: f32, relative: f32) -> bool {
    (got - want).abs() <= relative * want.abs()
}

fn within(got: Vec3, want: Vec3, relative: f32) -> bool {
    (0..3).all(|k| within_f(got[k], want[k], relative))
}

#[test]
fn entry_fields_round_trip_within_their_stated_precision() {
    // every field through an entry and back, over the ranges they take
    let mut worst = [0.0f32; 4];
    let mut e = Entry::default();
    for k in 0..4000 {
        let t = k as f32 / 4000.0;
        // radiance from 1e-6 to 1e8 (a dark corner to a sun's highlight),
        // channels within 1e-4 of each other
        let y = 10f32.powf(-6.0 + 14.0 * t);
        let l = Vec3::new(y, y * 10f32.powf(-4.0 * t), y * 0.37);
        e.set_radiance(l);
        let back = e.radiance();
        for c in 0..3 {
            worst[0] = worst[0].max((back[c] - l[c]).abs() / l[c]);
        }
        // bandwidths and statistics from 1e-6 to 1e8 (a scene scaled by 1e-3 or 1e3)
        let b = 10f32.powf(-6.0 + 14.0 * t);
        e.set_bandwidths([b, 2.0 * b, 3.0 * b]);
        e.set_statistics([b, 0.5 * b, 0.25 * b]);
        for (got, want) in e
            .bandwidths()
            .into_iter()
            .zip([b, 2.0 * b, 3.0 * b])
            .chain(e.statistics().into_iter().zip([b, 0.5 * b, 0.25 * b]))
        {
            worst[1] = worst[1].max((got - want).abs() / want);
        }
        e.set_occlusion_ratio(t);
        e.set_blocked(1.0 - t);
        worst[2] = worst[2]
            .max((e.occlusion_ratio() - t).abs())
            .max((e.blocked() - (1.0 - t)).abs());
    }
    assert!(worst[0] <= RADIANCE_PRECISION, "radiance {}", worst[0]);
    assert!(worst[1] <= BF16_PRECISION, "bandwidths {}", worst[1]);
    assert!(worst[2] <= 0.5 / 4095.0 + 1e-7, "occlusion {}", worst[2]);
    // far below the occlusion test's threshold
    assert!((worst[2] as f64) < 1e-3 * OCCLUSION_RATIO_THRESHOLD);
    // the lamp bits share the ratio's 16 bits: neither write disturbs the other
    for seen in 0..16u8 {
        e.set_occlusion_ratio(0.7);
        e.set_lamps_seen(seen);
        e.set_occlusion_ratio(0.3);
        assert_eq!(e.lamps_seen(), seen);
        assert!((e.occlusion_ratio() - 0.3).abs() <= 0.5 / 4095.0 + 1e-7);
    }
    // t_min of an unoccluded point stays infinite; radiance saturates, never overflows
    e.set_statistics([0.0, f32::INFINITY, 1.0]);
    assert_eq!(e.statistics()[1], f32::INFINITY);
    e.set_radiance(Vec3::splat(1e30));
    assert!(e.radiance().is_finite());
}

#[test]
fn entry_is_64_bytes() {
    assert_eq!(ENTRY_BYTES, 64);
    assert_eq!(std::mem::size_of::<Entry>(), 64);
    let frame = base_frame();
    let gb = gbuffer(&frame, &camera(&frame), &[GROUND]);
    let mut cache = Cache::new();
    assert_eq!(cache.insert(&all_points(&gb, GLOSSY), &frame, 0.0), W * H);
    let s = cache.stats();
    assert_eq!((s.entries, s.capacity), (W * H, W * H));
    assert!(
        s.bytes >= W * H * 64 && s.bytes <= W * H * (64 + 4) + 64,
        "{}",
        s.bytes
    );
    assert_eq!(s.per_prim, vec![(0, W * H, s.bytes)]);
}

#[test]
fn octahedral_directions_round_trip() {
    let mut worst = 0.0f64;
    for i in 0..2000 {
        // a spiral over the whole sphere, plus the axes
        let z = 1.0 - 2.0 * (i as f32 + 0.5) / 2000.0;
        let phi = i as f32 * 2.399_963;
        let r = (1.0 - z * z).sqrt();
        let v = Vec3::new(r * phi.cos(), r * phi.sin(), z);
        worst = worst.max(angle_between(v, oct_decode(oct_encode(v))));
    }
    for v in [Vec3::X, Vec3::Y, Vec3::Z, -Vec3::X, -Vec3::Y, -Vec3::Z] {
        worst = worst.max(angle_between(v, oct_decode(oct_encode(v))));
    }
    assert!(worst < OCT_ANGLE_ERROR, "{worst}");
    let mut e = Entry::default();
    e.set_mu_v(Vec3::ZERO);
    assert_eq!(e.mu_v(), Vec3::ZERO);
    e.set_mu_v(Vec3::new(0.0, 0.0, -2.0));
    assert!((e.mu_v() - Vec3::NEG_Z).length() < 1e-4);
}

#[test]
fn key_lights_round_trip_within_their_stated_precision() {
    let mut worst = 0.0f64;
    let mut e = Entry::default();
    for i in 0..4000 {
        let z = 1.0 - 2.0 * (i as f32 + 0.5) / 4000.0;
        let phi = i as f32 * 2.399_963;
        let r = (1.0 - z * z).sqrt();
        let v = Vec3::new(r * phi.cos(), r * phi.sin(), z);
        e.set_key_light(v);
        worst = worst.max(angle_between(v, e.key_light().unwrap()));
    }
    assert!(worst < OCT8_ANGLE_ERROR, "{worst}");
    // the measured worst the constant documents
    assert!(worst > 0.8 * OCT8_ANGLE_ERROR, "{worst}");
    e.set_key_light(Vec3::ZERO);
    assert_eq!(e.key_light(), None);
    assert!(!e.is(HAS_KEY_LIGHT));
}

#[test]
fn key_lights_and_partial_points_survive_the_cache_as_stated() {
    let frame = base_frame();
    let cam = camera(&frame);
    let gb = gbuffer(&frame, &cam, &[GROUND]);
    let lamp = Vec3::new(0.25, 0.866, 0.433).normalize();
    let points: Vec<RadiancePoint> = all_points(&gb, GLOSSY)
        .into_iter()
        .enumerate()
        .map(|(k, mut p)| {
            p.key_light = if k % 2 == 0 { lamp } else { Vec3::ZERO };
            p.partial = k % 3 == 0;
            p
        })
        .collect();
    let partial = points.iter().filter(|p| p.partial).count();
    let settings = CacheSettings::default();
    for changed in [false, true] {
        let mut cache = Cache::new();
        cache.insert(&points, &frame, 0.0);
        let observed = Observed {
            changed,
            ..seen(&gb, &[])
        };
        let r = cache.reproject(&frame, &cam, &observed, FRAME, &settings);
        // a partial entry holds only while nothing changes
        let expected = if changed {
            points.len() - partial
        } else {
            points.len()
        };
        assert_eq!(r.points.len(), expected, "changed {changed}");
        assert_eq!(r.discards.z_test, points.len() - expected);
        for q in &r.points {
            let orig = &points[tag(q)];
            assert_eq!(q.partial, orig.partial);
            if orig.key_light == Vec3::ZERO {
                assert_eq!(q.key_light, Vec3::ZERO);
            } else {
                assert!(angle_between(q.key_light, lamp) <= OCT8_ANGLE_ERROR + 1e-6);
            }
        }
    }
    // key lights live in the dome's space: a turning dome carries them
    let mut cache = Cache::new();
    cache.insert(&points, &frame, 0.0);
    let mut turned = frame.clone();
    let rotation = DMat3::from_rotation_y(std::f64::consts::FRAC_PI_2);
    turned.dome.world_from_light = rotation;
    let r = cache.reproject(&turned, &cam, &seen(&gb, &[]), FRAME, &settings);
    let want = rotation.as_mat3() * lamp;
    let with_key: Vec<_> = r
        .points
        .iter()
        .filter(|q| q.key_light != Vec3::ZERO)
        .collect();
    assert!(!with_key.is_empty());
    for q in with_key {
        assert!(angle_between(q.key_light, want) <= OCT8_ANGLE_ERROR + 1e-6);
    }
}

#[test]
fn reasons_have_stable_names_and_distinct_colours() {
    let names: Vec<&str> = DiscardReason::ALL.iter().map(|r| r.as_str()).collect();
    assert_eq!(
        names,
        [
            "off_screen",
            "z_test",
            "b_x",
            "b_theta",
            "b_t",
            "occlusion",
            "key_light"
        ]
    );
    for (i, r) in DiscardReason::ALL.iter().enumerate() {
        assert_eq!(r.code() as usize, i + 1);
        assert_ne!(r.color(), REUSED_COLOR);
        for o in &DiscardReason::ALL[i + 1..] {
            assert_ne!(r.color(), o.color());
        }
        assert_eq!(
            serde_json::to_string(r).unwrap(),
            format!("\"{}\"", r.as_str())
        );
    }
    assert_eq!(DiscardReason::Bx.color(), [0, 64, 255]); // blue
    assert_eq!(DiscardReason::Btheta.color(), [230, 0, 0]); // red
    assert_eq!(DiscardReason::Bt.color(), [255, 150, 0]); // orange
    assert_eq!(DiscardReason::Occlusion.color(), [150, 0, 200]); // purple
}

#[test]
fn unchanged_frame_reuses_every_entry_even_with_tiny_radii_far_from_the_origin() {
    // r_x = 8.9e-6 units, r_theta = 8.9e-6 rad: only the documented
    // tolerance lets the f32 round trip through object space pass
    let sharp = Bw {
        b_x: 1e4,
        b_theta: 1e4,
        b_t: 0.0,
        view_independent: false,
    };
    for offset in [DVec3::ZERO, DVec3::new(1e4, -2e4, 3e3)] {
        for bw in [GLOSSY, LAMBERT, sharp] {
            let mut frame = base_frame();
            for prim in &mut frame.prims {
                prim.world_from_object = DMat4::from_translation(offset);
            }
            frame.camera.world_from_camera =
                DMat4::from_translation(offset + DVec3::new(0.0, 0.0, 5.0));
            let cam = camera(&frame);
            let mut gb = gbuffer(&frame, &cam, &[GROUND, CARD]);
            // the top row is seen through a mirror (pixel-anchored entries)
            for px in &mut gb.pixels[..W] {
                px.shading.as_mut().unwrap().via_mirror = Some(MIRROR_PRIM);
            }
            let points = all_points(&gb, bw);
            assert_eq!(points.len(), W * H);
            let mut cache = Cache::new();
            cache.insert(&points, &frame, 0.0);
            for frame_index in 1..4 {
                let r = cache.reproject(
                    &frame,
                    &cam,
                    &seen(&gb, &[]),
                    frame_index as f64 * FRAME,
                    &CacheSettings::default(),
                );
                assert_eq!(r.discards, DiscardCounts::default(), "{offset} {}", bw.b_x);
                assert_eq!(r.merged, 0);
                assert_eq!(r.points.len(), W * H);
                assert!(r.discard_map.is_empty());
                for q in &r.points {
                    let orig = &points[tag(q)];
                    assert_eq!(q.pixel, orig.pixel);
                    assert_eq!(q.group, orig.group);
                    assert!((q.p - orig.p).length() <= 1e-6 * orig.p.length().max(1.0));
                    assert!(angle_between(q.wo, orig.wo) <= OCT_ANGLE_ERROR);
                    assert!((q.n - orig.n).length() < 1e-4);
                    assert!(angle_between(q.mu_v, orig.mu_v) <= OCT8_ANGLE_ERROR + 1e-6);
                    assert_eq!(q.visibility, orig.visibility);
                    assert_eq!(q.probe_pixel, orig.pixel);
                    assert!(within(q.radiance, orig.radiance, RADIANCE_PRECISION));
                    for (got, want) in [
                        (q.b_x, orig.b_x),
                        (q.b_theta, orig.b_theta),
                        (q.b_t, orig.b_t),
                        (q.density, orig.density),
                    ] {
                        assert!(within_f(got, want, BF16_PRECISION), "{got} vs {want}");
                    }
                    assert_eq!(q.samples, orig.samples);
                    assert_eq!(q.view_independent, orig.view_independent);
                }
            }
            assert_eq!(cache.len(), W * H);
        }
    }
}

#[test]
fn a_moving_object_carries_its_entries() {
    let frame0 = {
        let mut f = base_frame();
        f.prims[1].motion.linear = DVec3::new(12.0, 0.0, 0.0);
        f
    };
    let cam = camera(&frame0);
    let gb0 = gbuffer(&frame0, &cam, &[GROUND, CARD]);
    // Lambert: a moving object changes the view direction of its points
    let points = all_points(&gb0, LAMBERT);
    let mut cache = Cache::new();
    cache.insert(&points, &frame0, 0.0);
    let card: Vec<&RadiancePoint> = points.iter().filter(|p| p.group as u32 == 1).collect();
    assert!(card.len() > 100);
    assert_eq!(cache.stats().moving, card.len());

    // the card moves right by exactly 4 pixels at its depth
    let dx = 4.0 * footprint(4.0);
    let mut frame1 = frame0.clone();
    frame1.prims[1].world_from_object = DMat4::from_translation(DVec3::new(dx, 0.0, 0.0));
    let gb1 = gbuffer(&frame1, &cam, &[GROUND, CARD]);
    let r = reproject(&mut cache, &frame1, &gb1, FRAME, &CacheSettings::default());

    let kept_card: Vec<&RadiancePoint> = r.points.iter().filter(|p| p.group as u32 == 1).collect();
    assert_eq!(kept_card.len(), card.len(), "{:?}", r.discards);
    for q in &kept_card {
        let orig = &points[tag(q)];
        let moved = orig.p + Vec3::new(dx as f32, 0.0, 0.0);
        assert!((q.p - moved).length() < 1e-5, "{} vs {}", q.p, moved);
        assert_eq!(q.pixel, orig.pixel + 4, "lands 4 pixels right");
        let sp = gb1.pixels[q.pixel as usize].shading.unwrap();
        assert_eq!(sp.surface.prim, 1);
        assert!((sp.surface.p - q.p).length() < 1e-4);
    }
    // the ground the card now covers fails the z-test, nothing else fails
    let covered = (0..W * H)
        .filter(|&i| {
            gb0.pixels[i].shading.unwrap().surface.prim == 0
                && gb1.pixels[i].shading.unwrap().surface.prim == 1
        })
        .count();
    assert!(covered > 0);
    assert_eq!(
        r.discards,
        DiscardCounts {
            z_test: covered,
            ..Default::default()
        }
    );
    assert!(r
        .discard_map
        .iter()
        .all(|&(px, why)| why == DiscardReason::ZTest
            && gb1.pixels[px as usize].shading.unwrap().surface.prim == 1));
    assert_eq!(cache.len(), points.len() - covered);

    // glossy points on the card see the camera from 0.13 rad away: B_theta
    let mut cache = Cache::new();
    cache.insert(&all_points(&gb0, GLOSSY), &frame0, 0.0);
    let r = reproject(&mut cache, &frame1, &gb1, FRAME, &CacheSettings::default());
    assert_eq!(r.discards.b_theta, card.len());
    assert_eq!(r.discards.total(), card.len() + covered);
}

#[test]
fn a_rotating_object_carries_position_normal_and_view_direction() {
    let frame0 = base_frame();
    let cam = camera(&frame0);
    let gb0 = gbuffer(&frame0, &cam, &[GROUND, CARD]);
    let points: Vec<RadiancePoint> = all_points(&gb0, LAMBERT)
        .into_iter()
        .filter(|p| p.group as u32 == 1)
        .collect();
    let mut cache = Cache::new();
    cache.insert(&points, &frame0, 0.0);
    // spin the card by 30 degrees about the vertical through (-0.25, 0) and lift it a bit
    let m = DMat4::from_translation(DVec3::new(-0.25, 0.0, 0.2))
        * DMat4::from_quat(DQuat::from_rotation_z(30f64.to_radians()))
        * DMat4::from_translation(DVec3::new(0.25, 0.0, 0.0));
    let mut frame1 = frame0.clone();
    frame1.prims[1].world_from_object = m;
    let gb1 = gbuffer(&frame1, &cam, &[GROUND, CARD]);
    let r = reproject(&mut cache, &frame1, &gb1, FRAME, &CacheSettings::default());
    let rot = DMat3::from_mat4(m);
    for q in &r.points {
        // merged points keep the survivor's geometry: find it by position
        let local = m.inverse().transform_point3(q.p.as_dvec3()).as_vec3();
        let orig = points
            .iter()
            .min_by(|a, b| (a.p - local).length().total_cmp(&(b.p - local).length()))
            .unwrap();
        let want = m.transform_point3(orig.p.as_dvec3()).as_vec3();
        assert!((q.p - want).length() < 1e-5);
        assert!((q.n - Vec3::Z).length() < 1e-4);
        let wo = (rot * orig.wo.as_dvec3()).as_vec3();
        assert!(angle_between(q.wo, wo) <= OCT_ANGLE_ERROR + 1e-6);
        assert_eq!(
            gb1.pixels[q.pixel as usize].shading.unwrap().surface.prim,
            1
        );
    }
    // only the card's rim can land off the card (or two on one pixel)
    let d = r.discards;
    assert_eq!(r.points.len() + r.merged + d.total(), points.len());
    assert_eq!(d.total(), d.z_test + d.b_x);
    assert!(
        r.points.len() as f64 >= 0.8 * points.len() as f64,
        "{} {:?}",
        r.points.len(),
        d
    );
}

#[test]
fn a_camera_move_discards_glossy_entries_by_b_theta_and_keeps_lambert_ones() {
    let frame0 = base_frame();
    let gb0 = gbuffer(&frame0, &camera(&frame0), &[GROUND]);
    let points: Vec<RadiancePoint> = (0..W * H)
        .filter_map(|i| point_at(&gb0, i, if i % 2 == 0 { GLOSSY } else { LAMBERT }))
        .collect();

    // a tiny move stays inside every cone
    let mut near = frame0.clone();
    near.camera.world_from_camera = DMat4::from_translation(DVec3::new(1e-4, 0.0, 5.0));
    let mut cache = Cache::new();
    cache.insert(&points, &frame0, 0.0);
    let gb_near = gbuffer(&near, &camera(&near), &[GROUND]);
    let r = reproject(
        &mut cache,
        &near,
        &gb_near,
        FRAME,
        &CacheSettings::default(),
    );
    assert_eq!(r.discards.total(), 0, "{:?}", r.discards);
    assert_eq!(r.points.len(), points.len());

    // 0.5 units sideways at 5 units: about 0.1 rad, far beyond r_theta = 4.4e-3
    let mut far = frame0.clone();
    far.camera.world_from_camera = DMat4::from_translation(DVec3::new(0.5, 0.0, 5.0));
    let cam = camera(&far);
    let gb = gbuffer(&far, &cam, &[GROUND]);
    let mut cache = Cache::new();
    cache.insert(&points, &frame0, 0.0);
    let r = reproject(&mut cache, &far, &gb, FRAME, &CacheSettings::default());
    let on_screen = |p: &RadiancePoint| {
        cam.project(p.p)
            .is_some_and(|(r, _)| r.x >= 0.0 && r.y >= 0.0 && r.x < W as f32 && r.y < H as f32)
    };
    let glossy_on = points
        .iter()
        .filter(|p| !p.view_independent && on_screen(p))
        .count();
    let lambert_on = points
        .iter()
        .filter(|p| p.view_independent && on_screen(p))
        .count();
    assert!(glossy_on > 100 && lambert_on > 100);
    assert_eq!(r.discards.b_theta, glossy_on);
    assert_eq!(r.points.len(), lambert_on);
    assert_eq!(r.discards.off_screen, points.len() - glossy_on - lambert_on);
    assert_eq!(
        r.discards.total(),
        r.discards.b_theta + r.discards.off_screen
    );
    assert!(r.points.iter().all(|p| p.view_independent));
    assert!(r
        .discard_map
        .iter()
        .all(|&(_, why)| why == DiscardReason::Btheta));
    assert_eq!(r.discard_map.len(), glossy_on);
}

#[test]
fn the_first_failing_test_is_the_reason() {
    // tiny r_x and tiny r_theta after a camera move. Where the pixel now shows
    // another part of the same object (the ground behind a step of the same
    // prim comes into view, or hides), the z-test fails first: the entry is
    // not at the depth the pixel shows; elsewhere the entry lands within its
    // sub-pixel allowance of the surface it was shaded on, passes the z-test
    // and B_x, and the view cone fails (B_theta); no later test is ever the
    // reason
    const STEP: Rect = Rect {
        prim: 0,
        z: 2.5,
        min: (0.0, -100.0),
        max: (100.0, 100.0),
    };
    let frame0 = base_frame();
    let gb0 = gbuffer(&frame0, &camera(&frame0), &[GROUND, STEP]);
    let sharp = Bw {
        b_x: 1e3,
        b_theta: 1e3,
        b_t: 1e3,
        view_independent: false,
    };
    let mut cache = Cache::new();
    cache.insert(&all_points(&gb0, sharp), &frame0, 0.0);
    let mut far = frame0.clone();
    // a move of 3.1 pixels: landing points miss the pixel centres by 0.1 pixel
    far.camera.world_from_camera =
        DMat4::from_translation(DVec3::new(3.1 * footprint(5.0), 0.0, 5.0));
    let gb = gbuffer(&far, &camera(&far), &[GROUND, STEP]);
    let r = reproject(&mut cache, &far, &gb, 10.0, &CacheSettings::default());
    assert!(
        r.discards.z_test > 0 && r.discards.b_theta > 0,
        "{:?}",
        r.discards
    );
    assert_eq!(
        r.discards.total(),
        r.discards.z_test + r.discards.b_theta + r.discards.off_screen,
        "{:?}",
        r.discards
    );
    assert!(r.points.is_empty());
}

#[test]
fn entries_expire_after_their_lifespan_unless_temporal_is_off_or_b_t_is_zero() {
    let frame = base_frame();
    let cam = camera(&frame);
    let gb = gbuffer(&frame, &cam, &[GROUND]);
    let moving = Bw {
        b_t: 100.0,
        ..LAMBERT
    };
    let life = lifespan(100.0, Q_EPS_T);
    let eps_t = (1.0 - Q_EPS_T).acos();
    assert!((life - 2.0 * std::f64::consts::PI * eps_t / 100.0).abs() < 1e-12);
    let n = W * H;
    let t0 = 1.0;

    let mut cache = Cache::new();
    cache.insert(&all_points(&gb, moving), &frame, t0);
    let r = reproject(
        &mut cache,
        &frame,
        &gb,
        t0 + 0.5 * life,
        &CacheSettings::default(),
    );
    assert_eq!((r.points.len(), r.discards.total()), (n, 0), "young enough");
    let r = reproject(
        &mut cache,
        &frame,
        &gb,
        t0 + FRAME,
        &CacheSettings::default(),
    );
    assert_eq!(r.discards.b_t, n);
    assert!(r.points.is_empty() && cache.is_empty());
    assert!(r
        .discard_map
        .iter()
        .all(|&(_, why)| why == DiscardReason::Bt));

    let off = CacheSettings {
        temporal: false,
        ..Default::default()
    };
    let mut cache = Cache::new();
    cache.insert(&all_points(&gb, moving), &frame, t0);
    let r = reproject(&mut cache, &frame, &gb, t0 + 100.0, &off);
    assert_eq!(
        (r.points.len(), r.discards.total()),
        (n, 0),
        "ghosting mode"
    );

    let mut cache = Cache::new();
    cache.insert(&all_points(&gb, LAMBERT), &frame, t0);
    let r = reproject(&mut cache, &frame, &gb, t0 + 1e4, &CacheSettings::default());
    assert_eq!(
        (r.points.len(), r.discards.total()),
        (n, 0),
        "B_t = 0 lives forever"
    );
}

#[test]
fn landing_on_another_group_fails_the_z_test() {
    let frame = base_frame();
    let cam = camera(&frame);
    let mut gb0 = gbuffer(&frame, &cam, &[GROUND]);
    // pixel 5 is seen through the mirror
    gb0.pixels[5].shading.as_mut().unwrap().via_mirror = Some(MIRROR_PRIM);
    let mut cache = Cache::new();
    cache.insert(&all_points(&gb0, GLOSSY), &frame, 0.0);
    let mut gb1 = gbuffer(&frame, &cam, &[GROUND]);
    // pixel 40 now shows the card, pixel 41 nothing; pixel 5 shows the ground directly
    gb1.pixels[40].shading.as_mut().unwrap().surface.prim = 1;
    gb1.pixels[41].shading = None;
    let r = reproject(&mut cache, &frame, &gb1, FRAME, &CacheSettings::default());
    assert_eq!(r.discards.z_test, 3);
    assert_eq!(r.discards.total(), 3);
    assert_eq!(
        r.discard_map,
        vec![
            (5, DiscardReason::ZTest),
            (40, DiscardReason::ZTest),
            (41, DiscardReason::ZTest)
        ]
    );
    assert_eq!(r.points.len(), W * H - 3);
}

/// The card's entries, then a frame whose pixels show the same prim 0.5
/// nearer (a fold of the same object in front of them), well inside their
/// broad r_x: hidden entries are not what the pixel shows.
#[test]
fn a_hidden_part_of_the_same_object_fails_the_z_test() {
    let frame = base_frame();
    let cam = camera(&frame);
    let gb0 = gbuffer(&frame, &cam, &[GROUND, CARD]);
    let mut cache = Cache::new();
    let card: Vec<RadiancePoint> = all_points(&gb0, LAMBERT)
        .into_iter()
        .filter(|p| p.group == gb0.pixels[p.pixel as usize].shading.unwrap().group())
        .filter(|p| gb0.pixels[p.pixel as usize].shading.unwrap().surface.prim == 1)
        .collect();
    assert!(!card.is_empty());
    cache.insert(&card, &frame, 0.0);
    let fold = Rect { z: 1.5, ..CARD };
    let gb1 = gbuffer(&frame, &cam, &[GROUND, CARD, fold]);
    let r = reproject(&mut cache, &frame, &gb1, FRAME, &CacheSettings::default());
    let covered = card
        .iter()
        .filter(|p| gb1.pixels[p.pixel as usize].shading.unwrap().surface.p.z > 1.4)
        .count();
    assert!(covered > 0);
    assert!(r.discards.z_test >= covered, "{:?}", r.discards);
    for p in &r.points {
        let shown = gb1.pixels[p.pixel as usize].shading.unwrap();
        assert!(
            (shown.surface.p - p.p).length() < 0.1,
            "a hidden entry was reused"
        );
    }
}

/// The same surface at the same place seen from its other side (its normal
/// flipped towards the viewer): the entries shaded on the first side are
/// not reused there.
#[test]
fn the_other_side_of_a_surface_fails_the_z_test() {
    let frame = base_frame();
    let cam = camera(&frame);
    let gb0 = gbuffer(&frame, &cam, &[GROUND]);
    let mut cache = Cache::new();
    cache.insert(&all_points(&gb0, LAMBERT), &frame, 0.0);
    let mut gb1 = gbuffer(&frame, &cam, &[GROUND]);
    for px in gb1.pixels.iter_mut() {
        if let Some(sp) = px.shading.as_mut() {
            sp.surface.ns = -sp.surface.ns;
            sp.surface.ng = -sp.surface.ng;
        }
    }
    let r = reproject(&mut cache, &frame, &gb1, FRAME, &CacheSettings::default());
    assert!(r.points.is_empty(), "{} entries reused", r.points.len());
    assert_eq!(r.discards.z_test, W * H);
}

#[test]
fn off_screen_entries_are_discarded() {
    let frame0 = base_frame();
    let gb0 = gbuffer(&frame0, &camera(&frame0), &[GROUND]);
    let mut cache = Cache::new();
    cache.insert(&all_points(&gb0, LAMBERT), &frame0, 0.0);
    // the camera turns to look up: everything is behind it
    let mut up = frame0.clone();
    up.camera.world_from_camera = DMat4::from_translation(DVec3::new(0.0, 0.0, 5.0))
        * DMat4::from_rotation_x(std::f64::consts::PI);
    let gb = gbuffer(&up, &camera(&up), &[GROUND]);
    assert!(gb.pixels.iter().all(|p| p.shading.is_none()));
    let r = reproject(&mut cache, &up, &gb, FRAME, &CacheSettings::default());
    assert_eq!(r.discards.off_screen, W * H);
    assert_eq!(r.discards.total(), W * H);
    assert!(
        r.discard_map.is_empty(),
        "off-screen discards have no pixel"
    );
    assert!(cache.is_empty());
    let s = cache.stats();
    assert_eq!((s.entries, s.capacity), (0, W * H), "slots stay for reuse");
}

#[test]
fn occlusion_ratio_must_match_the_pixel() {
    let frame = base_frame();
    let cam = camera(&frame);
    let gb = gbuffer(&frame, &cam, &[GROUND]);
    let points = all_points(&gb, LAMBERT); // occlusion ratio 0.2 everywhere
    let mut occ = vec![0.2f32; W * H];
    occ[0] = 0.5; // differs by 0.3: discard
    occ[1] = 0.3; // differs by 0.1: keep
    occ[2] = f32::NAN; // unknown
    occ[3] = -1.0; // unknown
    occ[4] = 0.0; // differs by 0.2: discard
    let mut cache = Cache::new();
    cache.insert(&points, &frame, 0.0);
    let r = cache.reproject(
        &frame,
        &cam,
        &seen(&gb, &occ),
        FRAME,
        &CacheSettings::default(),
    );
    assert_eq!(r.discards.occlusion, 2);
    assert_eq!(r.discards.total(), 2);
    assert_eq!(
        r.discard_map,
        vec![(0, DiscardReason::Occlusion), (4, DiscardReason::Occlusion)]
    );
    // no per-pixel data: no test
    let r = cache.reproject(
        &frame,
        &cam,
        &seen(&gb, &[]),
        FRAME,
        &CacheSettings::default(),
    );
    assert_eq!(r.discards.total(), 0);
    assert_eq!(r.points.len(), W * H - 2);
}

#[test]
fn growth_by_half_at_most_once_per_call_and_slot_reuse() {
    let frame = base_frame();
    let cam = camera(&frame);
    let gb = gbuffer(&frame, &cam, &[GROUND]);
    let pts = |range| lambert_points(&gb, range);
    let mut cache = Cache::new();
    cache.insert(&pts(0..10), &frame, 0.0);
    let s = cache.stats();
    assert_eq!(
        (s.entries, s.capacity, s.growths),
        (10, 10, 1),
        "first frame: what it needs"
    );

    // pixels 0..5 now show another prim: five entries go, in one batch
    let mut gb1 = gbuffer(&frame, &cam, &[GROUND]);
    for px in &mut gb1.pixels[..5] {
        px.shading.as_mut().unwrap().surface.prim = 1;
    }
    let r = reproject(&mut cache, &frame, &gb1, FRAME, &CacheSettings::default());
    assert_eq!(r.discards.z_test, 5);
    let s = cache.stats();
    assert_eq!((s.entries, s.capacity), (5, 10));
    let obj = &cache.objects[0];
    let mut free = obj.free.clone();
    free.sort_unstable();
    assert_eq!(free, vec![0, 1, 2, 3, 4], "the discarded entries' slots");

    // five new points fill the freed slots without growing
    cache.insert(&pts(100..105), &frame, FRAME);
    let s = cache.stats();
    assert_eq!((s.entries, s.capacity, s.growths), (10, 10, 1));
    let obj = &cache.objects[0];
    assert!(obj.free.is_empty());
    assert!((0..5).all(|slot| obj.slots[slot].is(LIVE) && obj.slots[slot].pixel >= 100));

    // full: one more grows by 1.5x
    cache.insert(&pts(200..201), &frame, 2.0 * FRAME);
    let s = cache.stats();
    assert_eq!((s.entries, s.capacity, s.growths), (11, 15, 2));

    // a batch larger than 1.5x grows once, to what it needs
    cache.insert(&pts(300..400), &frame, 3.0 * FRAME);
    let s = cache.stats();
    assert_eq!((s.entries, s.capacity, s.growths), (111, 111, 3));
    cache.insert(&pts(400..403), &frame, 4.0 * FRAME);
    let s = cache.stats();
    assert_eq!((s.entries, s.capacity, s.growths), (114, 167, 4));
    assert!(s.bytes >= 167 * ENTRY_BYTES);
}

#[test]
fn two_entries_on_one_pixel_merge() {
    let frame = base_frame();
    let cam = camera(&frame);
    let gb = gbuffer(&frame, &cam, &[GROUND]);
    let i = 12 * W + 16;
    let a = point_at(&gb, i, GLOSSY).unwrap();

    // agreeing entries: averaged by sample count, the older birth kept
    let mut b = a;
    b.radiance = Vec3::new(9.0, 5.0, 6.0);
    b.samples = 48;
    b.b_t = 1e-3;
    let mut cache = Cache::new();
    cache.insert(&[a], &frame, 0.0);
    cache.insert(&[b], &frame, FRAME);
    let r = reproject(
        &mut cache,
        &frame,
        &gb,
        2.0 * FRAME,
        &CacheSettings::default(),
    );
    assert_eq!((r.points.len(), r.merged, r.discards.total()), (1, 1, 0));
    let m = r.points[0];
    let want = (a.radiance * 16.0 + b.radiance * 48.0) / 64.0;
    // two stored values and their stored mean: three roundings
    assert!(
        within(m.radiance, want, 3.0 * RADIANCE_PRECISION),
        "{} vs {want}",
        m.radiance
    );
    assert_eq!((m.samples, m.pixel), (64, i as u32));
    assert!(within_f(m.b_t, 1e-3, BF16_PRECISION), "{}", m.b_t);
    assert_eq!(cache.len(), 1);
    let survivor = cache.objects[0].slots.iter().find(|e| e.is(LIVE)).unwrap();
    assert_eq!(survivor.birth, 0.0, "the older birth");

    // disagreeing entries: a sharp patch and a point 0.01 away on the same
    // pixel; only the younger survives, with its own radiance
    let sharp = Bw {
        b_x: 50.0, // r_x = 1.8e-3
        ..GLOSSY
    };
    let a = point_at(&gb, i, sharp).unwrap();
    let mut b = point_at(&gb, i, GLOSSY).unwrap();
    b.p += Vec3::new(0.01, 0.0, 0.0);
    b.radiance = Vec3::new(7.0, 7.0, 7.0);
    let mut cache = Cache::new();
    cache.insert(&[a], &frame, 0.0);
    cache.insert(&[b], &frame, FRAME);
    let r = reproject(
        &mut cache,
        &frame,
        &gb,
        2.0 * FRAME,
        &CacheSettings::default(),
    );
    assert_eq!((r.points.len(), r.merged, r.discards.total()), (1, 1, 0));
    assert_eq!(r.points[0].radiance, b.radiance);
    assert_eq!(cache.len(), 1);
    let r = reproject(
        &mut cache,
        &frame,
        &gb,
        3.0 * FRAME,
        &CacheSettings::default(),
    );
    assert_eq!((r.points.len(), r.merged), (1, 0));
    assert_eq!(r.points[0].radiance, b.radiance);

    // different groups on one pixel never merge
    let mut c = point_at(&gb, i, GLOSSY).unwrap();
    c.group = group_of(0, MIRROR_PRIM);
    let mut cache = Cache::new();
    cache.insert(&[a, c], &frame, 0.0);
    let mut gb2 = gbuffer(&frame, &cam, &[GROUND]);
    gb2.pixels[i].shading.as_mut().unwrap().via_mirror = Some(MIRROR_PRIM);
    let r = reproject(&mut cache, &frame, &gb2, FRAME, &CacheSettings::default());
    assert_eq!(r.merged, 0);
    assert_eq!(
        r.discards.z_test, 1,
        "the direct one no longer matches the pixel"
    );
}

#[test]
fn points_of_unknown_prims_or_non_finite_values_are_not_stored() {
    let frame = base_frame();
    let gb = gbuffer(&frame, &camera(&frame), &[GROUND]);
    let good = point_at(&gb, 0, GLOSSY).unwrap();
    let mut unknown = good;
    unknown.group = group_of(17, u32::MAX);
    let mut nan = good;
    nan.radiance.y = f32::NAN;
    let mut cache = Cache::new();
    assert_eq!(cache.insert(&[good, unknown, nan], &frame, 0.0), 1);
    assert_eq!(cache.len(), 1);
    // a prim that vanished from the frame drops its entries
    let mut fewer = frame.clone();
    fewer.prims.clear();
    let r = reproject(&mut cache, &fewer, &gb, FRAME, &CacheSettings::default());
    assert_eq!(r.discards.off_screen, 1);
    assert!(cache.is_empty());
}

#[test]
fn an_entry_landing_off_a_pixel_centre_keeps_its_patch() {
    // the camera moves 3.1 pixels over a flat ground: every entry lands 0.1
    // pixel off a centre, whose hit is 0.1 pixel footprints away. With r_x
    // far below that (B_x = 1e3), only the sub-pixel allowance keeps them
    let frame0 = base_frame();
    let gb0 = gbuffer(&frame0, &camera(&frame0), &[GROUND]);
    let lambert_sharp_in_space = Bw {
        b_x: 1e3,
        b_theta: 0.0,
        b_t: 0.0,
        view_independent: true,
    };
    let points = all_points(&gb0, lambert_sharp_in_space);
    let mut cache = Cache::new();
    cache.insert(&points, &frame0, 0.0);
    let mut moved = frame0.clone();
    moved.camera.world_from_camera =
        DMat4::from_translation(DVec3::new(3.1 * footprint(5.0), 0.0, 5.0));
    let gb = gbuffer(&moved, &camera(&moved), &[GROUND]);
    let r = reproject(&mut cache, &moved, &gb, FRAME, &CacheSettings::default());
    assert_eq!(r.discards.b_x, 0, "{:?}", r.discards);
    assert_eq!(
        r.discards.total(),
        r.discards.off_screen,
        "{:?}",
        r.discards
    );
    assert!(r.points.len() + r.merged + r.discards.off_screen == points.len());
    assert!(r.points.len() > points.len() / 2);

    // refinement points, which their pixels show alone, are shown alone
    // only inside their pixel centre's patch: unmoved, every one is; after
    // the same move, the ones that land on screen are reused as points the
    // filter blends (demoted), none shown alone
    let refined: Vec<RadiancePoint> = points
        .iter()
        .map(|p| RadiancePoint {
            refined: true,
            ..*p
        })
        .collect();
    let mut cache = Cache::new();
    cache.insert(&refined, &frame0, 0.0);
    let still = reproject(&mut cache, &frame0, &gb0, FRAME, &CacheSettings::default());
    assert_eq!(still.points.len(), refined.len(), "{:?}", still.discards);
    assert!(still.points.iter().all(|p| p.refined));
    assert_eq!(still.demoted, 0);
    let r = reproject(&mut cache, &moved, &gb, FRAME, &CacheSettings::default());
    assert_eq!(r.discards.b_x, 0, "{:?}", r.discards);
    assert!(r.points.len() > refined.len() / 2);
    assert!(r.points.iter().all(|p| !p.refined));
    assert_eq!(r.demoted, r.points.len());
    assert!(r.points.len() + r.merged + r.discards.off_screen == refined.len());
}

#[test]
fn evicted_entries_leave_and_the_budget_evicts_the_oldest_first() {
    let frame = base_frame();
    let cam = camera(&frame);
    let gb = gbuffer(&frame, &cam, &[GROUND]);
    let pts = |range| lambert_points(&gb, range);
    let mut cache = Cache::new();
    cache.insert(&pts(0..40), &frame, 0.0);
    cache.insert(&pts(40..80), &frame, FRAME);
    let r = reproject(&mut cache, &frame, &gb, FRAME, &CacheSettings::default());
    assert_eq!(r.points.len(), 80);
    assert_eq!(r.entries.len(), 80);
    // evicting what reprojection returned frees exactly those entries, once
    let gone: Vec<EntryRef> = r.entries[..10].to_vec();
    let gone_pixels: Vec<usize> = r.points[..10].iter().map(tag).collect();
    assert_eq!(cache.evict(&gone), 10);
    assert_eq!(cache.evict(&gone), 0, "already free");
    assert_eq!(cache.len(), 70);
    let r = reproject(&mut cache, &frame, &gb, FRAME, &CacheSettings::default());
    let left: Vec<usize> = r.points.iter().map(tag).collect();
    assert_eq!(left.len(), 70);
    assert!(gone_pixels.iter().all(|p| !left.contains(p)));

    // a budget of 50 entries keeps the 50 youngest: the frame-1 ones first
    assert_eq!(cache.enforce_budget(50 * ENTRY_BYTES), 20);
    assert_eq!(cache.len(), 50);
    let r = reproject(&mut cache, &frame, &gb, FRAME, &CacheSettings::default());
    let young = r.points.iter().filter(|p| tag(p) >= 40).count();
    assert_eq!(young, 40, "every frame-1 entry survives the budget");
    // within budget: nothing is evicted, and memory follows the live entries
    assert_eq!(cache.enforce_budget(50 * ENTRY_BYTES), 0);
    assert_eq!(cache.enforce_budget(10 * ENTRY_BYTES), 40);
    let s = cache.stats();
    assert_eq!(s.entries, 10);
    assert!(s.capacity < 20, "slots given back: {}", s.capacity);
}
