use super::*;
use glam::{Quat, Vec2};
use rayon::prelude::*;

/// Small deterministic generator (no `rand` in the dependency tree).
struct Rng(u64);

impl Rng {
    fn next_u32(&mut self) -> u32 {
        // PCG-XSH-RR
        let old = self.0;
        self.0 = old
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xorshifted.rotate_right(rot)
    }
    fn f32(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
    }
    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.f32()
    }
    fn unit(&mut self) -> Vec3 {
        let z = self.range(-1.0, 1.0);
        let phi = self.range(0.0, std::f32::consts::TAU);
        let r = (1.0 - z * z).max(0.0).sqrt();
        Vec3::new(r * phi.cos(), r * phi.sin(), z)
    }
}

fn unit_triangle() -> (Vec<Vec3>, Vec<[u32; 3]>) {
    (vec![Vec3::ZERO, Vec3::X, Vec3::Y], vec![[0, 1, 2]])
}

/// Axis-aligned cube [-1, 1]^3, 12 triangles.
fn cube() -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut p = Vec::new();
    for i in 0..8u32 {
        p.push(Vec3::new(
            if i & 1 != 0 { 1.0 } else { -1.0 },
            if i & 2 != 0 { 1.0 } else { -1.0 },
            if i & 4 != 0 { 1.0 } else { -1.0 },
        ));
    }
    let quads = [
        [0, 2, 6, 4], // -x
        [1, 5, 7, 3], // +x
        [0, 4, 5, 1], // -y
        [2, 3, 7, 6], // +y
        [0, 1, 3, 2], // -z
        [4, 6, 7, 5], // +z
    ];
    let mut t = Vec::new();
    for q in quads {
        t.push([q[0], q[1], q[2]]);
        t.push([q[0], q[2], q[3]]);
    }
    (p, t)
}

/// A UV sphere, `n` segments around and `n/2` rings.
fn sphere(n: u32, radius: f32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let rings = n / 2;
    let mut p = Vec::new();
    for j in 0..=rings {
        let th = std::f32::consts::PI * j as f32 / rings as f32;
        for i in 0..n {
            let ph = std::f32::consts::TAU * i as f32 / n as f32;
            p.push(radius * Vec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()));
        }
    }
    let mut t = Vec::new();
    for j in 0..rings {
        for i in 0..n {
            let a = j * n + i;
            let b = j * n + (i + 1) % n;
            let c = a + n;
            let d = b + n;
            t.push([a, c, b]);
            t.push([b, c, d]);
        }
    }
    (p, t)
}

/// One instanced prim: the layout and conventions of Embree's instance path
/// are what the tests using it pin down.
fn single(positions: &[Vec3], triangles: &[[u32; 3]], xf: Mat4) -> (Tracer, MeshId, InstanceId) {
    let mut tr = Tracer::with_placement(Placement::Instanced).unwrap();
    let m = tr.add_mesh(positions, triangles, false).unwrap();
    let i = tr.add_instance(m, xf).unwrap();
    tr.commit().unwrap();
    (tr, m, i)
}

fn close(a: f32, b: f32) -> bool {
    (a - b).abs() <= 1e-5 * (1.0 + a.abs().max(b.abs()))
}

// ---------------------------------------------------------------- ABI

/// Embree must write nothing past our (4.4-sized) RTCRayHit. Also records
/// whether it writes the `instPrimID` field that the 4.2 bindings lack.
#[test]
fn abi_rayhit1_fits_library() {
    let (p, t) = unit_triangle();
    let (tr, _, _) = single(&p, &t, Mat4::IDENTITY);
    #[repr(C, align(64))]
    struct Buf([u32; 64]);
    let mut buf = Buf([0xA5A5_A5A5; 64]);
    let rh = buf.0.as_mut_ptr() as *mut RayHit1;
    unsafe {
        rh.write(RayHit1 {
            ray: rtc_ray(&Ray::new(Vec3::new(0.25, 0.25, 1.0), -Vec3::Z)),
            hit: ffi::Hit1 {
                ng_x: 0.0,
                ng_y: 0.0,
                ng_z: 0.0,
                u: 0.0,
                v: 0.0,
                prim_id: INVALID_ID,
                geom_id: INVALID_ID,
                inst_id: [INVALID_ID],
                inst_prim_id: [0xA5A5_A5A5],
            },
        });
        // Padding after inst_prim_id is still canary.
        sys::rtcIntersect1(tr.top, rh as *mut sys::RTCRayHit, ptr::null_mut());
        tr.check().unwrap();
        assert_eq!((*rh).hit.geom_id, 0);
        assert_eq!((*rh).hit.inst_id[0], 0);
    }
    // 96 bytes = 24 words of our struct; everything after must be untouched.
    for (w, &x) in buf.0.iter().enumerate().skip(24) {
        assert_eq!(x, 0xA5A5_A5A5, "Embree wrote word {w} past RTCRayHit");
    }
    // Word 20 (byte 80) is where the 4.2 bindings' RTCRayHit ends; Embree 4.4
    // with instance arrays writes instPrimID[0] there.
    eprintln!(
        "instPrimID word written by Embree: {:#x} (0xa5a5a5a5 = untouched)",
        buf.0[20]
    );
    // Words 21..24 are padding: untouched too.
    for w in 21..24 {
        assert_eq!(buf.0[w], 0xA5A5_A5A5, "Embree wrote padding word {w}");
    }
}

#[test]
fn abi_rayhit16_fits_library() {
    let (p, t) = unit_triangle();
    let (tr, _, _) = single(&p, &t, Mat4::IDENTITY);
    #[repr(C, align(64))]
    struct Buf([u32; 512]);
    let mut buf = Buf([0xA5A5_A5A5; 512]);
    let words = std::mem::size_of::<RayHit16>() / 4;
    let rh = buf.0.as_mut_ptr() as *mut RayHit16;
    let valid = Valid16([-1; 16]);
    unsafe {
        let mut p: RayHit16 = std::mem::zeroed();
        for k in 0..16 {
            p.ray.org_x[k] = 0.1 + 0.01 * k as f32;
            p.ray.org_y[k] = 0.1;
            p.ray.org_z[k] = 1.0;
            p.ray.dir_z[k] = -1.0;
            p.ray.tfar[k] = f32::INFINITY;
            p.ray.mask[k] = u32::MAX;
        }
        p.hit.geom_id = [INVALID_ID; 16];
        p.hit.inst_prim_id = [[0xA5A5_A5A5; 16]];
        rh.write(p);
        sys::rtcIntersect16(
            valid.0.as_ptr(),
            tr.top,
            rh as *mut sys::RTCRayHit16,
            ptr::null_mut(),
        );
        tr.check().unwrap();
        assert_eq!((*rh).hit.geom_id, [0; 16]);
        assert_eq!((*rh).hit.inst_id, [[0; 16]]);
    }
    for (w, &x) in buf.0.iter().enumerate().skip(words) {
        assert_eq!(x, 0xA5A5_A5A5, "Embree wrote word {w} past RTCRayHit16");
    }
    eprintln!(
        "instPrimID[0][0] of packet written by Embree: {:#x}",
        buf.0[1280 / 4]
    );
}

/// What the library's 16-wide occlusion kernel writes: everything it
/// touches must lie inside the `RayHit16` that `occluded16` hands it, and
/// the packet call must agree with single rays.
#[test]
fn abi_occluded16_writes_stay_inside_the_packet() {
    let (p, t) = unit_triangle();
    let (tr, _, _) = single(&p, &t, Mat4::IDENTITY);
    #[repr(C, align(64))]
    struct Buf([u32; 512]);
    let mut buf = Buf([0xA5A5_A5A5; 512]);
    let ray_words = std::mem::size_of::<sys::RTCRay16>() / 4;
    let packet_words = std::mem::size_of::<RayHit16>() / 4;
    let valid = Valid16([-1; 16]);
    unsafe {
        let ray = buf.0.as_mut_ptr() as *mut sys::RTCRay16;
        let mut r: sys::RTCRay16 = std::mem::zeroed();
        for k in 0..16 {
            // half the lanes hit the triangle, half miss it
            r.org_x[k] = if k % 2 == 0 { 0.1 } else { 5.0 };
            r.org_y[k] = 0.1;
            r.org_z[k] = 1.0;
            r.dir_z[k] = -1.0;
            r.tfar[k] = f32::INFINITY;
            r.mask[k] = u32::MAX;
        }
        ray.write(r);
        sys::rtcOccluded16(valid.0.as_ptr(), tr.top, ray, ptr::null_mut());
        tr.check().unwrap();
        for k in 0..16 {
            assert_eq!((*ray).tfar[k] == f32::NEG_INFINITY, k % 2 == 0, "lane {k}");
        }
    }
    let past_ray: Vec<usize> = (ray_words..buf.0.len())
        .filter(|&w| buf.0[w] != 0xA5A5_A5A5)
        .collect();
    eprintln!(
        "rtcOccluded16 wrote {} words past RTCRay16 (words {:?}..)",
        past_ray.len(),
        past_ray.first()
    );
    assert!(
        past_ray.iter().all(|&w| w < packet_words),
        "Embree wrote past RTCRayHit16: words {past_ray:?}"
    );
    // and the tracer's own call agrees with single rays
    let rays: Vec<Ray> = (0..16)
        .map(|k| {
            let x = if k % 2 == 0 { 0.1 } else { 5.0 };
            Ray::new(Vec3::new(x, 0.1, 1.0), -Vec3::Z)
        })
        .collect();
    let mut out = [false; 16];
    tr.occluded(&rays, &mut out);
    for (k, r) in rays.iter().enumerate() {
        assert_eq!(out[k], tr.occluded1(r), "lane {k}");
    }
}

/// Embree's geometric normal (not exposed; documented in the module docs):
/// `(p1-p0) x (p2-p0)`, unnormalized, in object space for instanced hits.
#[test]
fn embree_normal_convention() {
    let (p, t) = unit_triangle();
    // Rotate +Z (object) to -Y (world), scale by 3.
    let xf = Mat4::from_scale_rotation_translation(
        Vec3::splat(3.0),
        Quat::from_rotation_x(std::f32::consts::FRAC_PI_2),
        Vec3::ZERO,
    );
    assert!((xf.transform_vector3(Vec3::Z) - Vec3::new(0.0, -3.0, 0.0)).length() < 1e-5);
    let (tr, _, _) = single(&p, &t, xf);
    let mut rh = RayHit1 {
        ray: rtc_ray(&Ray::new(Vec3::new(0.75, -5.0, 0.75), Vec3::Y)),
        hit: ffi::Hit1 {
            ng_x: 0.0,
            ng_y: 0.0,
            ng_z: 0.0,
            u: 0.0,
            v: 0.0,
            prim_id: INVALID_ID,
            geom_id: INVALID_ID,
            inst_id: [INVALID_ID],
            inst_prim_id: [INVALID_ID],
        },
    };
    unsafe {
        sys::rtcIntersect1(
            tr.top,
            &mut rh as *mut RayHit1 as *mut sys::RTCRayHit,
            ptr::null_mut(),
        )
    };
    assert_eq!(rh.hit.geom_id, 0);
    let ng = Vec3::new(rh.hit.ng_x, rh.hit.ng_y, rh.hit.ng_z);
    eprintln!("Embree Ng for a CCW triangle with object normal +Z under a rotation to -Y: {ng}");
    assert!((ng - Vec3::Z).length() < 1e-5, "Ng = {ng}");
}

// ---------------------------------------------------------------- basics

#[test]
fn unit_triangle_hit_and_barycentrics() {
    let (p, t) = unit_triangle();
    let (tr, _, inst) = single(&p, &t, Mat4::IDENTITY);
    let h = tr
        .intersect1(&Ray::new(Vec3::new(0.2, 0.3, 2.0), -Vec3::Z))
        .expect("hit");
    assert!(close(h.t, 2.0), "{h:?}");
    assert!(close(h.u, 0.2) && close(h.v, 0.3), "{h:?}");
    assert_eq!(h.triangle, 0);
    assert_eq!(h.instance, inst.0);
    // From below, too (no backface culling), with a non-unit direction.
    let h = tr
        .intersect1(&Ray::new(
            Vec3::new(0.5, 0.25, -3.0),
            Vec3::new(0.0, 0.0, 2.0),
        ))
        .expect("hit");
    assert!(
        close(h.t, 1.5) && close(h.u, 0.5) && close(h.v, 0.25),
        "{h:?}"
    );
    // Misses: outside the triangle, parallel, pointing away.
    assert!(tr
        .intersect1(&Ray::new(Vec3::new(0.6, 0.6, 1.0), -Vec3::Z))
        .is_none());
    assert!(tr
        .intersect1(&Ray::new(Vec3::new(-1.0, 0.2, 0.0), Vec3::X + Vec3::Z))
        .is_none());
    assert!(tr
        .intersect1(&Ray::new(Vec3::new(0.2, 0.2, 1.0), Vec3::Z))
        .is_none());
}

#[test]
fn cube_hits_analytic() {
    let (p, t) = cube();
    let xf = Mat4::from_translation(Vec3::new(10.0, 0.0, 0.0));
    let (tr, _, inst) = single(&p, &t, xf);
    let mut rng = Rng(7);
    for _ in 0..200 {
        // Rays from outside towards +x face, -y face, +z face.
        let a = rng.range(-0.9, 0.9);
        let b = rng.range(-0.9, 0.9);
        let cases = [
            (Vec3::new(15.0, a, b), -Vec3::X, 4.0, [2u32, 3]),
            (Vec3::new(10.0 + a, -4.0, b), Vec3::Y, 3.0, [4, 5]),
            (Vec3::new(10.0 + a, b, 6.0), -Vec3::Z, 5.0, [10, 11]),
        ];
        for (org, dir, t_expect, tris) in cases {
            let h = tr.intersect1(&Ray::new(org, dir)).expect("hit");
            assert!(close(h.t, t_expect), "{h:?} vs {t_expect}");
            assert_eq!(h.instance, inst.0);
            assert!(tris.contains(&h.triangle), "{h:?} not in {tris:?}");
            // Reconstruct the hit point from the barycentrics.
            let tri = t[h.triangle as usize];
            let q = (1.0 - h.u - h.v) * p[tri[0] as usize]
                + h.u * p[tri[1] as usize]
                + h.v * p[tri[2] as usize];
            let world = xf.transform_point3(q);
            assert!((world - (org + h.t * dir)).length() < 1e-4, "{world} {h:?}");
        }
    }
    // From inside, the nearest face.
    let h = tr
        .intersect1(&Ray::new(Vec3::new(10.5, 0.0, 0.0), Vec3::X))
        .unwrap();
    assert!(close(h.t, 0.5));
    assert!(tr
        .intersect1(&Ray::new(Vec3::new(0.0, 5.0, 0.0), Vec3::X))
        .is_none());
}

#[test]
fn occlusion_and_ray_interval() {
    let (p, t) = cube();
    let (tr, _, _) = single(&p, &t, Mat4::IDENTITY);
    let org = Vec3::new(-5.0, 0.1, 0.2);
    // The -x face is at t = 4, the +x face at t = 6.
    assert!(tr.occluded1(&Ray::new(org, Vec3::X)));
    assert!(!tr.occluded1(&Ray::new(org, -Vec3::X)));
    assert!(!tr.occluded1(&Ray::segment(org, Vec3::X, 0.0, 3.9)));
    assert!(tr.occluded1(&Ray::segment(org, Vec3::X, 0.0, 4.1)));
    assert!(!tr.occluded1(&Ray::segment(org, Vec3::X, 6.1, 100.0)));
    assert!(tr.occluded1(&Ray::segment(org, Vec3::X, 5.0, 100.0)));
    assert!(!tr.occluded1(&Ray::segment(org, Vec3::X, 4.1, 5.9)));
    // Closest hit respects the interval as well.
    let h = tr
        .intersect1(&Ray::segment(org, Vec3::X, 4.5, 100.0))
        .unwrap();
    assert!(close(h.t, 6.0), "{h:?}");
    assert!(tr
        .intersect1(&Ray::segment(org, Vec3::X, 0.0, 3.9))
        .is_none());
    assert!(tr
        .intersect1(&Ray::segment(org, Vec3::X, 4.1, 5.9))
        .is_none());
    // Empty / inverted / NaN intervals miss.
    assert!(tr
        .intersect1(&Ray::segment(org, Vec3::X, 5.0, 4.0))
        .is_none());
    assert!(!tr.occluded1(&Ray::segment(org, Vec3::X, 5.0, 4.0)));
    assert!(!tr.occluded1(&Ray::segment(org, Vec3::X, f32::NAN, 10.0)));
    // Bulk agrees on the interval cases.
    let rays = [
        Ray::new(org, Vec3::X),
        Ray::segment(org, Vec3::X, 0.0, 3.9),
        Ray::segment(org, Vec3::X, 5.0, 4.0),
        Ray::segment(org, Vec3::X, 4.5, 100.0),
    ];
    let mut occ = [false; 4];
    tr.occluded(&rays, &mut occ);
    assert_eq!(occ, [true, false, false, true]);
    let mut hits = [None; 4];
    tr.intersect(&rays, &mut hits);
    for (r, h) in rays.iter().zip(hits) {
        assert_eq!(h, tr.intersect1(r));
    }
}

#[test]
fn bounds_of_committed_scene() {
    let (p, t) = cube();
    let mut tr = Tracer::new().unwrap();
    let m = tr.add_mesh(&p, &t, false).unwrap();
    tr.add_instance(m, Mat4::from_translation(Vec3::new(3.0, 0.0, 0.0)))
        .unwrap();
    tr.add_instance(m, Mat4::from_scale(Vec3::splat(2.0)))
        .unwrap();
    assert_eq!(
        tr.bounds(),
        (Vec3::ZERO, Vec3::ZERO),
        "nothing committed yet"
    );
    tr.commit().unwrap();
    let (lo, hi) = tr.bounds();
    assert!(
        (lo - Vec3::new(-2.0, -2.0, -2.0)).abs().max_element() < 1e-4,
        "{lo}"
    );
    assert!(
        (hi - Vec3::new(4.0, 2.0, 2.0)).abs().max_element() < 1e-4,
        "{hi}"
    );
}

// ---------------------------------------------------------------- instances

#[test]
fn instances_and_incremental_commit() {
    let (p, t) = cube();
    let mut tr = Tracer::with_placement(Placement::Instanced).unwrap();
    let m = tr.add_mesh(&p, &t, false).unwrap();
    let a = tr
        .add_instance(m, Mat4::from_translation(Vec3::new(-5.0, 0.0, 0.0)))
        .unwrap();
    let b = tr
        .add_instance(
            m,
            Mat4::from_scale_rotation_translation(
                Vec3::splat(0.5),
                Quat::from_rotation_z(0.3),
                Vec3::new(5.0, 0.0, 0.0),
            ),
        )
        .unwrap();
    assert_eq!((a, b), (InstanceId(0), InstanceId(1)));
    // Not committed yet: everything misses.
    let down_a = Ray::new(Vec3::new(-5.0, 0.0, 10.0), -Vec3::Z);
    let down_b = Ray::new(Vec3::new(5.0, 0.0, 10.0), -Vec3::Z);
    assert!(tr.intersect1(&down_a).is_none());

    let s = tr.commit().unwrap();
    assert_eq!(
        s,
        CommitStats {
            meshes_rebuilt: 1,
            instances_updated: 2,
            top_level_committed: true,
            prims_baked: 0,
        }
    );
    let ha = tr.intersect1(&down_a).unwrap();
    let hb = tr.intersect1(&down_b).unwrap();
    assert_eq!(ha.instance, 0);
    assert_eq!(hb.instance, 1);
    assert!(close(ha.t, 9.0), "{ha:?}");
    assert!(close(hb.t, 9.5), "{hb:?}");

    // Nothing changed: nothing committed.
    let s = tr.commit().unwrap();
    assert_eq!(s, CommitStats::default());
    // Setting the same transform is not a change either.
    tr.set_transform(a, Mat4::from_translation(Vec3::new(-5.0, 0.0, 0.0)));
    assert_eq!(tr.commit().unwrap(), CommitStats::default());

    // Move b up by 2: only b counts, and the hit moves.
    tr.set_transform(
        b,
        Mat4::from_scale_rotation_translation(
            Vec3::splat(0.5),
            Quat::from_rotation_z(0.3),
            Vec3::new(5.0, 0.0, 2.0),
        ),
    );
    // Staged, not visible before commit.
    assert!(close(tr.intersect1(&down_b).unwrap().t, 9.5));
    let s = tr.commit().unwrap();
    assert_eq!(
        s,
        CommitStats {
            meshes_rebuilt: 0,
            instances_updated: 1,
            top_level_committed: true,
            prims_baked: 0,
        }
    );
    assert!(close(tr.intersect1(&down_b).unwrap().t, 7.5));
    assert!(close(tr.intersect1(&down_a).unwrap().t, 9.0));

    // Move a out of the way of its ray: it now misses, b is unaffected.
    tr.set_transform(a, Mat4::from_translation(Vec3::new(-50.0, 0.0, 0.0)));
    assert_eq!(tr.commit().unwrap().instances_updated, 1);
    assert!(tr.intersect1(&down_a).is_none());
    // Adding a third instance later gets the next id and is hit.
    let c = tr
        .add_instance(m, Mat4::from_translation(Vec3::new(-5.0, 0.0, 0.0)))
        .unwrap();
    assert_eq!(c, InstanceId(2));
    let s = tr.commit().unwrap();
    assert_eq!((s.meshes_rebuilt, s.instances_updated), (0, 1));
    assert_eq!(tr.intersect1(&down_a).unwrap().instance, 2);
}

#[test]
fn two_meshes_report_their_triangles() {
    for placement in [Placement::Baked, Placement::Instanced] {
        two_meshes_report_their_triangles_placed(placement);
    }
}

fn two_meshes_report_their_triangles_placed(placement: Placement) {
    let (tp, tt) = unit_triangle();
    let (cp, ct) = cube();
    let mut tr = Tracer::with_placement(placement).unwrap();
    let mc = tr.add_mesh(&cp, &ct, false).unwrap();
    let mt = tr.add_mesh(&tp, &tt, false).unwrap();
    assert_eq!((mc, mt), (MeshId(0), MeshId(1)));
    tr.add_instance(mt, Mat4::from_translation(Vec3::new(0.0, 0.0, 5.0)))
        .unwrap();
    tr.add_instance(mc, Mat4::IDENTITY).unwrap();
    let s = tr.commit().unwrap();
    match placement {
        Placement::Baked => assert_eq!((s.meshes_rebuilt, s.prims_baked), (0, 2)),
        Placement::Instanced => assert_eq!((s.meshes_rebuilt, s.instances_updated), (2, 2)),
    }
    let h = tr
        .intersect1(&Ray::new(Vec3::new(0.1, 0.1, 10.0), -Vec3::Z))
        .unwrap();
    assert_eq!((h.instance, h.triangle), (0, 0));
    assert!(close(h.t, 5.0));
    let h = tr
        .intersect1(&Ray::new(Vec3::new(0.7, 0.7, 10.0), -Vec3::Z))
        .unwrap();
    assert_eq!(h.instance, 1);
    assert!([10, 11].contains(&h.triangle));
    assert!(close(h.t, 9.0));
}

// ---------------------------------------------------------------- baking

/// A few prims of two meshes, scaled, rotated and moved, one mesh shared.
fn placed_scene(placement: Placement) -> Tracer {
    let mut tr = Tracer::with_placement(placement).unwrap();
    let (cp, ct) = cube();
    let (sp, st) = sphere(24, 1.0);
    let cube = tr.add_mesh(&cp, &ct, false).unwrap();
    let ball = tr.add_mesh(&sp, &st, false).unwrap();
    tr.add_instance(cube, Mat4::from_scale(Vec3::new(8.0, 0.1, 8.0)))
        .unwrap();
    tr.add_instance(
        cube,
        Mat4::from_scale_rotation_translation(
            Vec3::splat(0.7),
            Quat::from_rotation_y(0.6) * Quat::from_rotation_x(0.3),
            Vec3::new(-1.5, 1.0, 0.5),
        ),
    )
    .unwrap();
    tr.add_instance(
        ball,
        Mat4::from_scale_rotation_translation(
            Vec3::new(1.0, 0.6, 1.2),
            Quat::from_rotation_z(1.1),
            Vec3::new(1.5, 0.9, -0.5),
        ),
    )
    .unwrap();
    tr.commit().unwrap();
    tr
}

/// Rays into [`placed_scene`] from around it, towards points near its middle.
fn rays_into_placed_scene(n: usize) -> Vec<Ray> {
    let mut rng = Rng(17);
    (0..n)
        .map(|_| {
            let org = rng.unit() * 12.0 + Vec3::Y * 3.0;
            let target = Vec3::new(
                rng.range(-3.0, 3.0),
                rng.range(0.0, 2.0),
                rng.range(-3.0, 3.0),
            );
            Ray::new(org, (target - org).normalize())
        })
        .collect()
}

#[test]
fn baked_prims_are_hit_as_their_instances_are() {
    let (baked, instanced) = (
        placed_scene(Placement::Baked),
        placed_scene(Placement::Instanced),
    );
    let rays = rays_into_placed_scene(4000);
    let (mut hb, mut hi) = (vec![None; rays.len()], vec![None; rays.len()]);
    baked.intersect(&rays, &mut hb);
    instanced.intersect(&rays, &mut hi);
    let (mut same, mut hit, mut one_only) = (0, 0, 0);
    for (b, i) in hb.iter().zip(&hi) {
        match (b, i) {
            (Some(b), Some(i)) => {
                hit += 1;
                // the two differ only by where the transform is rounded
                assert!((b.t - i.t).abs() < 1e-4 * (1.0 + i.t), "{b:?} {i:?}");
                if (b.instance, b.triangle) == (i.instance, i.triangle) {
                    same += 1;
                    assert!(
                        (b.u - i.u).abs() < 1e-3 && (b.v - i.v).abs() < 1e-3,
                        "{b:?} {i:?}"
                    );
                }
            }
            (None, None) => {}
            // a ray may graze a silhouette in one and not the other
            _ => one_only += 1,
        }
    }
    assert!(hit > 2000, "{hit} of {} rays hit", rays.len());
    assert!(
        one_only <= rays.len() / 500,
        "{one_only} rays hit in one only"
    );
    // an edge between two triangles may fall to either
    assert!(same as f64 > 0.995 * hit as f64, "{same} of {hit}");
    let (mut ob, mut oi) = (vec![false; rays.len()], vec![false; rays.len()]);
    baked.occluded(&rays, &mut ob);
    instanced.occluded(&rays, &mut oi);
    let differ = ob.iter().zip(&oi).filter(|(a, b)| a != b).count();
    assert!(
        differ <= rays.len() / 500,
        "{differ} occlusion answers differ"
    );
    // baked, the box is the triangles' own; instanced, the boxes of the
    // moved object-space boxes, which hold it
    let ((bl, bh), (il, ih)) = (baked.bounds(), instanced.bounds());
    assert!(bl.cmplt(bh).all(), "{bl} {bh}");
    assert!(
        bl.cmpge(il - 1e-4).all() && bh.cmple(ih + 1e-4).all(),
        "baked {bl} {bh}, instanced {il} {ih}"
    );
    // and every hit lies in it
    for (h, r) in hb.iter().zip(&rays) {
        if let Some(h) = h {
            let p = r.org + h.t * r.dir;
            assert!(p.cmpge(bl - 1e-3).all() && p.cmple(bh + 1e-3).all(), "{p}");
        }
    }
}

#[test]
fn a_moved_baked_prim_is_baked_again() {
    let (p, t) = cube();
    let mut tr = Tracer::new().unwrap();
    let m = tr.add_mesh(&p, &t, false).unwrap();
    let a = tr.add_instance(m, Mat4::IDENTITY).unwrap();
    let b = tr
        .add_instance(m, Mat4::from_translation(Vec3::new(5.0, 0.0, 0.0)))
        .unwrap();
    let s = tr.commit().unwrap();
    assert_eq!(
        s,
        CommitStats {
            meshes_rebuilt: 0,
            instances_updated: 0,
            top_level_committed: true,
            prims_baked: 2,
        }
    );
    let down_b = Ray::new(Vec3::new(5.0, 0.0, 10.0), -Vec3::Z);
    assert_eq!(tr.intersect1(&down_b).map(|h| h.instance), Some(b.0));
    assert!(close(tr.intersect1(&down_b).unwrap().t, 9.0));
    // an unchanged transform is no change; a new one bakes that prim alone
    tr.set_transform(a, Mat4::IDENTITY);
    assert_eq!(tr.commit().unwrap(), CommitStats::default());
    tr.set_transform(b, Mat4::from_translation(Vec3::new(5.0, 0.0, 2.0)));
    assert!(close(tr.intersect1(&down_b).unwrap().t, 9.0), "staged only");
    let s = tr.commit().unwrap();
    assert_eq!((s.prims_baked, s.top_level_committed), (1, true));
    assert!(close(tr.intersect1(&down_b).unwrap().t, 7.0));
    // baked again and again, as a moving prim is every frame
    for k in 0..4 {
        let x = 5.0 + k as f32;
        tr.set_transform(b, Mat4::from_translation(Vec3::new(x, 0.0, 0.0)));
        tr.commit().unwrap();
        let h = tr.intersect1(&Ray::new(Vec3::new(x, 0.0, 10.0), -Vec3::Z));
        assert!(
            h.is_some_and(|h| h.instance == b.0 && close(h.t, 9.0)),
            "{h:?}"
        );
    }
    assert!(tr
        .intersect1(&Ray::new(Vec3::new(0.0, 0.0, 10.0), -Vec3::Z))
        .is_some_and(|h| h.instance == a.0));
}

#[test]
fn large_meshes_and_prims_past_the_budget_stay_instances() {
    // the largest mesh baked: its first four uses fill the budget exactly
    let (p, t) = sphere(128, 1.0);
    assert_eq!((t.len(), t.len() << 2), (BAKED_MESH, BAKED_TOTAL));
    // one more ring: too large to bake
    let (lp, lt) = sphere(130, 1.0);
    assert!(lt.len() > BAKED_MESH);
    let mut tr = Tracer::new().unwrap();
    let (small, large) = (
        tr.add_mesh(&p, &t, false).unwrap(),
        tr.add_mesh(&lp, &lt, false).unwrap(),
    );
    let n = 7;
    let place = |k: u32| Mat4::from_translation(Vec3::new(3.0 * k as f32, 0.0, 0.0));
    for k in 0..n {
        let mesh = if k == 2 { large } else { small };
        tr.add_instance(mesh, place(k)).unwrap();
    }
    let s = tr.commit().unwrap();
    // small: four baked, two past the budget instanced; large: instanced
    assert_eq!(
        (s.prims_baked, s.instances_updated, s.meshes_rebuilt),
        (4, 3, 2)
    );
    // every prim is hit where it stands, baked or not, and moves either way
    for frame in 0..3 {
        for k in 0..n {
            let lift = Mat4::from_translation(Vec3::new(0.0, frame as f32, 0.0));
            tr.set_transform(InstanceId(k), lift * place(k));
        }
        tr.commit().unwrap();
        for k in 0..n {
            let org = Vec3::new(3.0 * k as f32 + 0.05, frame as f32 + 0.05, 10.0);
            let h = tr.intersect1(&Ray::new(org, -Vec3::Z));
            assert!(
                h.is_some_and(|h| h.instance == k && (h.t - 9.0).abs() < 0.01),
                "{frame} {k}: {h:?}"
            );
        }
    }
}

// ---------------------------------------------------------------- deforming

#[test]
fn deforming_mesh_refits() {
    let (p, t) = sphere(32, 1.0);
    let mut tr = Tracer::new().unwrap();
    let m = tr.add_mesh(&p, &t, true).unwrap();
    let i = tr
        .add_instance(m, Mat4::from_translation(Vec3::new(0.0, 0.0, -1.0)))
        .unwrap();
    tr.commit().unwrap();
    let ray = Ray::new(Vec3::new(0.0, 0.05, 10.0), -Vec3::Z);
    let side = Ray::new(Vec3::new(10.0, 0.05, -1.0), -Vec3::X);
    let t0 = tr.intersect1(&ray).unwrap().t;
    assert!((t0 - 10.0).abs() < 0.01, "{t0}");
    // Scale by 2 about the origin of the object.
    let p2: Vec<Vec3> = p.iter().map(|&q| q * 2.0).collect();
    tr.update_mesh_points(m, &p2).unwrap();
    // Staged only.
    assert!((tr.intersect1(&ray).unwrap().t - 10.0).abs() < 0.01);
    let s = tr.commit().unwrap();
    assert_eq!(s.meshes_rebuilt, 1);
    assert!(s.top_level_committed);
    let h = tr.intersect1(&ray).unwrap();
    assert!((h.t - 9.0).abs() < 0.02, "{h:?}");
    assert_eq!(h.instance, i.0);
    let hs = tr.intersect1(&side).unwrap();
    assert!((hs.t - 8.0).abs() < 0.02, "{hs:?}");
    // The new bounds are seen by the top level (a ray that only the grown
    // sphere can hit).
    assert!(tr
        .intersect1(&Ray::new(Vec3::new(1.5, 0.0, 10.0), -Vec3::Z))
        .is_some());
    let (lo, hi) = tr.bounds();
    assert!(hi.x > 1.9 && lo.z < -2.9, "{lo} {hi}");
    // Translate the points sideways: the original ray now misses.
    let p3: Vec<Vec3> = p.iter().map(|&q| q + Vec3::new(5.0, 0.0, 0.0)).collect();
    tr.update_mesh_points(m, &p3).unwrap();
    tr.commit().unwrap();
    assert!(tr.intersect1(&ray).is_none());
    let h = tr
        .intersect1(&Ray::new(Vec3::new(5.0, 0.05, 10.0), -Vec3::Z))
        .unwrap();
    assert!((h.t - 10.0).abs() < 0.01);
    // Nothing pending: nothing committed.
    assert_eq!(tr.commit().unwrap(), CommitStats::default());
}

#[test]
fn mesh_errors() {
    let (p, t) = unit_triangle();
    let mut tr = Tracer::new().unwrap();
    assert!(matches!(
        tr.add_mesh(&p, &[[0, 1, 3]], false),
        Err(TraceError::InvalidMesh(_))
    ));
    assert!(matches!(
        tr.add_mesh(&[Vec3::ZERO, Vec3::X, Vec3::NAN], &t, false),
        Err(TraceError::InvalidMesh(_))
    ));
    let s = tr.add_mesh(&p, &t, false).unwrap();
    let d = tr.add_mesh(&p, &t, true).unwrap();
    assert!(matches!(
        tr.update_mesh_points(s, &p),
        Err(TraceError::NotDeforming(_))
    ));
    assert!(matches!(
        tr.update_mesh_points(d, &p[..2]),
        Err(TraceError::PointCountMismatch { .. })
    ));
    assert!(matches!(
        tr.update_mesh_points(MeshId(9), &p),
        Err(TraceError::UnknownMesh(9))
    ));
    assert!(matches!(
        tr.add_instance(MeshId(9), Mat4::IDENTITY),
        Err(TraceError::UnknownMesh(9))
    ));
    // Errors left the tracer usable.
    tr.add_instance(d, Mat4::IDENTITY).unwrap();
    tr.commit().unwrap();
    assert!(tr
        .intersect1(&Ray::new(Vec3::new(0.2, 0.2, 1.0), -Vec3::Z))
        .is_some());
}

// ---------------------------------------------------------------- bulk

/// A scene with several instances of a sphere and a cube over a ground plane.
fn test_scene() -> Tracer {
    let (sp, st) = sphere(64, 1.0);
    let (cp, ct) = cube();
    let ground_p = vec![
        Vec3::new(-20.0, -20.0, 0.0),
        Vec3::new(20.0, -20.0, 0.0),
        Vec3::new(20.0, 20.0, 0.0),
        Vec3::new(-20.0, 20.0, 0.0),
    ];
    let ground_t = vec![[0, 1, 2], [0, 2, 3]];
    let mut tr = Tracer::new().unwrap();
    let ms = tr.add_mesh(&sp, &st, false).unwrap();
    let mc = tr.add_mesh(&cp, &ct, false).unwrap();
    let mg = tr.add_mesh(&ground_p, &ground_t, false).unwrap();
    tr.add_instance(mg, Mat4::IDENTITY).unwrap();
    for k in 0..6 {
        let x = -6.0 + 2.5 * k as f32;
        tr.add_instance(
            if k % 2 == 0 { ms } else { mc },
            Mat4::from_scale_rotation_translation(
                Vec3::splat(0.8 + 0.1 * k as f32),
                Quat::from_rotation_z(0.4 * k as f32),
                Vec3::new(x, 0.3 * k as f32, 1.2),
            ),
        )
        .unwrap();
    }
    tr.commit().unwrap();
    tr
}

fn coherent_rays(w: u32, h: u32) -> Vec<Ray> {
    let eye = Vec3::new(0.0, -14.0, 6.0);
    let fwd = (Vec3::new(0.0, 0.0, 1.0) - eye).normalize();
    let right = fwd.cross(Vec3::Z).normalize();
    let up = right.cross(fwd);
    let mut rays = Vec::new();
    // 8x8 tiles, scanline within a tile.
    for ty in (0..h).step_by(8) {
        for tx in (0..w).step_by(8) {
            for y in ty..(ty + 8).min(h) {
                for x in tx..(tx + 8).min(w) {
                    let s = Vec2::new(
                        (x as f32 + 0.5) / w as f32 * 2.0 - 1.0,
                        1.0 - (y as f32 + 0.5) / h as f32 * 2.0,
                    );
                    let d = fwd + 0.6 * (s.x * right + s.y * up);
                    rays.push(Ray::new(eye, d.normalize()));
                }
            }
        }
    }
    rays
}

fn incoherent_rays(n: usize, seed: u64) -> Vec<Ray> {
    let mut rng = Rng(seed);
    (0..n)
        .map(|k| {
            let org = Vec3::new(
                rng.range(-8.0, 8.0),
                rng.range(-3.0, 3.0),
                rng.range(0.01, 3.0),
            );
            let dir = rng.unit() * rng.range(0.5, 2.0);
            let tfar = if k % 3 == 0 {
                rng.range(0.5, 5.0)
            } else {
                f32::INFINITY
            };
            Ray::segment(org, dir, rng.range(0.0, 0.01), tfar)
        })
        .collect()
}

fn check_bulk_matches_single(tr: &Tracer, rays: &[Ray]) -> usize {
    let mut hits = vec![None; rays.len()];
    let mut occ = vec![false; rays.len()];
    tr.intersect(rays, &mut hits);
    tr.occluded(rays, &mut occ);
    let mut n_hit = 0;
    for (k, r) in rays.iter().enumerate() {
        let s = tr.intersect1(r);
        assert_eq!(hits[k], s, "ray {k}: {r:?}");
        assert_eq!(occ[k], tr.occluded1(r), "ray {k}: {r:?}");
        assert_eq!(occ[k], s.is_some(), "ray {k}: occluded vs closest hit");
        n_hit += s.is_some() as usize;
    }
    n_hit
}

#[test]
fn bulk_matches_single_coherent() {
    let tr = test_scene();
    let rays = coherent_rays(96, 72);
    let n_hit = check_bulk_matches_single(&tr, &rays);
    assert!(n_hit > rays.len() / 3 && n_hit < rays.len(), "{n_hit}");
    // Odd lengths exercise partial packets.
    for len in [1, 5, 15, 17, 33] {
        check_bulk_matches_single(&tr, &rays[1000..1000 + len]);
    }
}

#[test]
fn bulk_matches_single_incoherent() {
    let tr = test_scene();
    let rays = incoherent_rays(8000, 11);
    let n_hit = check_bulk_matches_single(&tr, &rays);
    assert!(n_hit > rays.len() / 5 && n_hit < rays.len(), "{n_hit}");
}

#[test]
fn parallel_queries_match_serial() {
    let tr = test_scene();
    let mut rays = coherent_rays(64, 64);
    rays.extend(incoherent_rays(8000, 3));
    let serial: Vec<(Option<Hit>, bool)> = rays
        .iter()
        .map(|r| (tr.intersect1(r), tr.occluded1(r)))
        .collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(8)
        .build()
        .unwrap();
    for _ in 0..3 {
        let par: Vec<(Option<Hit>, bool)> = pool.install(|| {
            rays.par_iter()
                .with_max_len(7)
                .map(|r| (tr.intersect1(r), tr.occluded1(r)))
                .collect()
        });
        assert_eq!(par, serial);
        let tiles: Vec<(Vec<Option<Hit>>, Vec<bool>)> = pool.install(|| {
            rays.par_chunks(37)
                .map(|c| {
                    let mut h = vec![None; c.len()];
                    let mut o = vec![false; c.len()];
                    tr.intersect(c, &mut h);
                    tr.occluded(c, &mut o);
                    (h, o)
                })
                .collect()
        });
        let flat: Vec<(Option<Hit>, bool)> = tiles
            .into_iter()
            .flat_map(|(h, o)| h.into_iter().zip(o))
            .collect();
        assert_eq!(flat, serial);
    }
}

#[test]
fn tracer_is_send_sync() {
    fn assert_send_sync<T: Send + Sync>() {}
    assert_send_sync::<Tracer>();
}

// ---------------------------------------------------------------- degenerate

#[test]
fn degenerate_input_does_not_crash() {
    let mut tr = Tracer::new().unwrap();
    // Zero-area triangles (repeated vertex, collinear), a huge triangle, and an
    // empty mesh.
    let zero = tr
        .add_mesh(
            &[Vec3::ZERO, Vec3::X, Vec3::X, Vec3::new(2.0, 0.0, 0.0)],
            &[[0, 1, 2], [0, 1, 3], [1, 1, 1]],
            false,
        )
        .unwrap();
    let huge = tr
        .add_mesh(
            &[
                Vec3::new(-1e5, -1e5, 0.0),
                Vec3::new(1e5, -1e5, 0.0),
                Vec3::new(0.0, 1e5, 1e5),
            ],
            &[[0, 1, 2]],
            false,
        )
        .unwrap();
    let empty = tr.add_mesh(&[], &[], false).unwrap();
    let empty_d = tr.add_mesh(&[Vec3::ONE], &[], true).unwrap();
    tr.update_mesh_points(empty_d, &[Vec3::ZERO]).unwrap();
    tr.add_instance(zero, Mat4::IDENTITY).unwrap();
    tr.add_instance(empty, Mat4::IDENTITY).unwrap();
    tr.add_instance(empty_d, Mat4::IDENTITY).unwrap();
    let hi = tr
        .add_instance(huge, Mat4::from_translation(Vec3::new(1e5, 0.0, 0.0)))
        .unwrap();
    // A degenerate (singular) transform too.
    tr.add_instance(huge, Mat4::from_scale(Vec3::new(1.0, 0.0, 1.0)))
        .unwrap();
    tr.commit().unwrap();
    let mut rng = Rng(5);
    let rays: Vec<Ray> = (0..2000)
        .map(|_| Ray::new(rng.unit() * rng.range(0.0, 2e5), rng.unit()))
        .collect();
    let mut hits = vec![None; rays.len()];
    tr.intersect(&rays, &mut hits);
    let mut occ = vec![false; rays.len()];
    tr.occluded(&rays, &mut occ);
    for r in &rays {
        let _ = tr.intersect1(r);
        let _ = tr.occluded1(r);
    }
    // The zero-area triangles are never hit.
    assert!(tr
        .intersect1(&Ray::new(Vec3::new(0.5, 0.0, 1.0), -Vec3::Z))
        .is_none());
    // The huge triangle is hit where expected (plane through the origin-ish).
    let h = tr
        .intersect1(&Ray::new(Vec3::new(1e5, -5e4, 1e6), -Vec3::Z))
        .unwrap();
    assert_eq!(h.instance, hi.0);
    // Degenerate rays: zero direction, huge origin.
    let _ = tr.intersect1(&Ray::new(Vec3::ZERO, Vec3::ZERO));
    let _ = tr.occluded1(&Ray::new(Vec3::ZERO, Vec3::ZERO));
    let _ = tr.intersect1(&Ray::new(Vec3::splat(1e30), Vec3::X));
    let (lo, hi) = tr.bounds();
    assert!(lo.is_finite() && hi.is_finite());
}

#[test]
fn empty_scene_misses() {
    let mut tr = Tracer::new().unwrap();
    let rays = incoherent_rays(100, 1);
    let check = |tr: &Tracer| {
        let mut hits = vec![
            Some(Hit {
                t: 0.0,
                instance: 0,
                triangle: 0,
                u: 0.0,
                v: 0.0,
            });
            rays.len()
        ];
        let mut occ = vec![true; rays.len()];
        tr.intersect(&rays, &mut hits);
        tr.occluded(&rays, &mut occ);
        assert!(hits.iter().all(|h| h.is_none()));
        assert!(occ.iter().all(|&o| !o));
        assert!(rays
            .iter()
            .all(|r| tr.intersect1(r).is_none() && !tr.occluded1(r)));
        assert_eq!(tr.bounds(), (Vec3::ZERO, Vec3::ZERO));
    };
    check(&tr); // never committed
    let s = tr.commit().unwrap();
    assert!(s.top_level_committed);
    check(&tr); // committed, empty
    assert_eq!(tr.commit().unwrap(), CommitStats::default());
    // A mesh without instances is not in the scene, and nothing builds it.
    let (p, t) = cube();
    tr.add_mesh(&p, &t, false).unwrap();
    assert_eq!(tr.commit().unwrap(), CommitStats::default());
    check(&tr);
}
