//! Ray throughput of `fresco::trace` on a fixture-like scene, one thread.
//!
//! Scene: four instances of a ~51k-triangle torus and a subdivided ground
//! plane. Cases: coherent primary rays (pinhole camera, 16x16 tiles),
//! incoherent rays (random points on the surfaces, random directions) and
//! occlusion rays (incoherent, and shadow rays towards an area light), each
//! through the single-ray loop (`intersect1` / `occluded1`) and the bulk API
//! (`intersect` / `occluded`, fed one tile = 256 rays at a time).
//!
//! Besides criterion's throughput lines, the rays/s of every case are printed
//! directly (`trace bench: ...`) from a plain timed loop, and for two cases
//! with the prims baked and instanced, with what moving a torus costs a
//! commit each way.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use fresco::trace::{Hit, Placement, Ray, Tracer};
use glam::{Mat4, Quat, Vec3};

const TILE: usize = 256;

struct Rng(u64);

impl Rng {
    fn next_u32(&mut self) -> u32 {
        let old = self.0;
        self.0 = old
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        xorshifted.rotate_right((old >> 59) as u32)
    }
    fn f32(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
    }
    fn unit(&mut self) -> Vec3 {
        let z = 2.0 * self.f32() - 1.0;
        let phi = std::f32::consts::TAU * self.f32();
        let r = (1.0 - z * z).max(0.0).sqrt();
        Vec3::new(r * phi.cos(), r * phi.sin(), z)
    }
}

struct Mesh {
    p: Vec<Vec3>,
    t: Vec<[u32; 3]>,
}

fn torus(n_major: u32, n_minor: u32, r_major: f32, r_minor: f32) -> Mesh {
    let mut p = Vec::new();
    for i in 0..n_major {
        let a = std::f32::consts::TAU * i as f32 / n_major as f32;
        for j in 0..n_minor {
            let b = std::f32::consts::TAU * j as f32 / n_minor as f32;
            let r = r_major + r_minor * b.cos();
            p.push(Vec3::new(r * a.cos(), r * a.sin(), r_minor * b.sin()));
        }
    }
    let mut t = Vec::new();
    for i in 0..n_major {
        for j in 0..n_minor {
            let v = |i: u32, j: u32| (i % n_major) * n_minor + (j % n_minor);
            let (a, b, c, d) = (v(i, j), v(i + 1, j), v(i + 1, j + 1), v(i, j + 1));
            t.push([a, b, c]);
            t.push([a, c, d]);
        }
    }
    Mesh { p, t }
}

fn grid(n: u32, half: f32) -> Mesh {
    let mut p = Vec::new();
    for y in 0..=n {
        for x in 0..=n {
            p.push(Vec3::new(
                -half + 2.0 * half * x as f32 / n as f32,
                -half + 2.0 * half * y as f32 / n as f32,
                0.0,
            ));
        }
    }
    let mut t = Vec::new();
    for y in 0..n {
        for x in 0..n {
            let a = y * (n + 1) + x;
            t.push([a, a + 1, a + n + 2]);
            t.push([a, a + n + 2, a + n + 1]);
        }
    }
    Mesh { p, t }
}

struct Scene {
    tracer: Tracer,
    /// Per instance: mesh index and transform.
    instances: Vec<(usize, Mat4)>,
    meshes: Vec<Mesh>,
}

fn scene() -> Scene {
    scene_placed(Placement::Baked)
}

fn scene_placed(placement: Placement) -> Scene {
    let meshes = vec![torus(160, 160, 1.0, 0.35), grid(16, 8.0)];
    let mut tracer = Tracer::with_placement(placement).unwrap();
    let ids: Vec<_> = meshes
        .iter()
        .map(|m| tracer.add_mesh(&m.p, &m.t, false).unwrap())
        .collect();
    let mut instances = vec![(1, Mat4::IDENTITY)];
    for k in 0..4 {
        let x = -3.3 + 2.2 * k as f32;
        let xf = Mat4::from_scale_rotation_translation(
            Vec3::splat(0.9 + 0.1 * k as f32),
            Quat::from_rotation_x(0.5 * k as f32) * Quat::from_rotation_y(0.3),
            Vec3::new(x, 0.4 * (k % 2) as f32, 1.4),
        );
        instances.push((0, xf));
    }
    for &(m, xf) in &instances {
        tracer.add_instance(ids[m], xf).unwrap();
    }
    tracer.commit().unwrap();
    Scene {
        tracer,
        instances,
        meshes,
    }
}

/// Pinhole camera, rays emitted tile by tile (16x16), scanline within a tile.
fn primary_rays(w: usize, h: usize) -> Vec<Ray> {
    let eye = Vec3::new(0.0, -9.0, 4.5);
    let fwd = (Vec3::new(0.0, 0.0, 1.0) - eye).normalize();
    let right = fwd.cross(Vec3::Z).normalize();
    let up = right.cross(fwd);
    let aspect = w as f32 / h as f32;
    let mut rays = Vec::with_capacity(w * h);
    for ty in (0..h).step_by(16) {
        for tx in (0..w).step_by(16) {
            for y in ty..(ty + 16).min(h) {
                for x in tx..(tx + 16).min(w) {
                    let sx = ((x as f32 + 0.5) / w as f32 * 2.0 - 1.0) * aspect;
                    let sy = 1.0 - (y as f32 + 0.5) / h as f32 * 2.0;
                    let d = fwd + 0.55 * (sx * right + sy * up);
                    rays.push(Ray::new(eye, d.normalize()));
                }
            }
        }
    }
    rays
}

/// Random points on the scene's surfaces (uniform over instances, then
/// triangles), with their world geometric normal.
fn surface_points(s: &Scene, n: usize, rng: &mut Rng) -> Vec<(Vec3, Vec3)> {
    (0..n)
        .map(|_| {
            let (m, xf) = s.instances[rng.next_u32() as usize % s.instances.len()];
            let mesh = &s.meshes[m];
            let tri = mesh.t[rng.next_u32() as usize % mesh.t.len()];
            let (mut u, mut v) = (rng.f32(), rng.f32());
            if u + v > 1.0 {
                (u, v) = (1.0 - u, 1.0 - v);
            }
            let [a, b, c] = tri.map(|i| mesh.p[i as usize]);
            let p = xf.transform_point3((1.0 - u - v) * a + u * b + v * c);
            let n = xf
                .inverse()
                .transpose()
                .transform_vector3((b - a).cross(c - a))
                .normalize();
            (p, n)
        })
        .collect()
}

/// Random origins on the surfaces, random directions in the normal's hemisphere.
fn incoherent_rays(s: &Scene, n: usize, tfar: f32) -> Vec<Ray> {
    let mut rng = Rng(0x5eed);
    surface_points(s, n, &mut rng)
        .into_iter()
        .map(|(p, nrm)| {
            let mut d = rng.unit();
            if d.dot(nrm) < 0.0 {
                d = -d;
            }
            Ray::segment(p + 1e-3 * nrm, d, 0.0, tfar)
        })
        .collect()
}

/// Shadow rays from surface points to random points on a 2x2 area light.
fn shadow_rays(s: &Scene, n: usize) -> Vec<Ray> {
    let mut rng = Rng(0x11647);
    surface_points(s, n, &mut rng)
        .into_iter()
        .map(|(p, nrm)| {
            let l = Vec3::new(2.0 * rng.f32() - 1.0, 2.0 * rng.f32() - 1.0 - 2.0, 8.0);
            let nrm = if nrm.dot(l - p) < 0.0 { -nrm } else { nrm };
            let o = p + 1e-3 * nrm;
            Ray::segment(o, l - o, 0.0, 0.999)
        })
        .collect()
}

/// Shadow rays from the primary hit points (tile order) to a point light.
fn primary_shadow_rays(s: &Scene, primary: &[Ray]) -> Vec<Ray> {
    let light = Vec3::new(3.0, -4.0, 9.0);
    primary
        .iter()
        .filter_map(|r| s.tracer.intersect1(r).map(|h| r.org + h.t * r.dir))
        .map(|p| Ray::segment(p, light - p, 1e-4, 1.0))
        .collect()
}

struct Cases {
    scene: Scene,
    primary: Vec<Ray>,
    primary_shadow: Vec<Ray>,
    incoherent: Vec<Ray>,
    occlusion: Vec<Ray>,
    shadow: Vec<Ray>,
}

fn cases() -> Cases {
    let scene = scene();
    let primary = primary_rays(512, 384);
    let incoherent = incoherent_rays(&scene, 1 << 16, f32::INFINITY);
    let occlusion = incoherent_rays(&scene, 1 << 16, f32::INFINITY);
    let shadow = shadow_rays(&scene, 1 << 16);
    let primary_shadow = primary_shadow_rays(&scene, &primary);
    Cases {
        scene,
        primary,
        primary_shadow,
        incoherent,
        occlusion,
        shadow,
    }
}

fn loop_intersect(t: &Tracer, rays: &[Ray]) -> usize {
    rays.iter().filter(|r| t.intersect1(r).is_some()).count()
}

fn bulk_intersect(t: &Tracer, rays: &[Ray], hits: &mut [Option<Hit>]) -> usize {
    let mut n = 0;
    for c in rays.chunks(TILE) {
        let h = &mut hits[..c.len()];
        t.intersect(c, h);
        n += h.iter().filter(|h| h.is_some()).count();
    }
    n
}

fn loop_occluded(t: &Tracer, rays: &[Ray]) -> usize {
    rays.iter().filter(|r| t.occluded1(r)).count()
}

fn bulk_occluded(t: &Tracer, rays: &[Ray], out: &mut [bool]) -> usize {
    let mut n = 0;
    for c in rays.chunks(TILE) {
        let o = &mut out[..c.len()];
        t.occluded(c, o);
        n += o.iter().filter(|&&o| o).count();
    }
    n
}

/// Runs `f` (tracing `n` rays) repeatedly for about a second and prints the
/// best rays/s (the least disturbed run on a shared machine).
fn report(name: &str, n: usize, mut f: impl FnMut() -> usize) {
    let hits = f();
    let start = Instant::now();
    let mut best = f64::INFINITY;
    while start.elapsed() < Duration::from_millis(1000) {
        let t0 = Instant::now();
        black_box(f());
        best = best.min(t0.elapsed().as_secs_f64());
    }
    println!(
        "trace bench: {name:<30} {:>7.2} M rays/s  ({n} rays, {:.0}% hit/occluded)",
        n as f64 / best / 1e6,
        100.0 * hits as f64 / n as f64
    );
}

fn direct_report(c: &Cases) {
    let t = &c.scene.tracer;
    let mut hits = vec![None; TILE];
    let mut out = vec![false; TILE];
    println!(
        "trace bench: scene of {} instances, torus {} triangles; 1 thread; bounds {:?}",
        c.scene.instances.len(),
        c.scene.meshes[0].t.len(),
        t.bounds()
    );
    report("primary/intersect1 loop", c.primary.len(), || {
        loop_intersect(t, &c.primary)
    });
    report("primary/intersect bulk", c.primary.len(), || {
        bulk_intersect(t, &c.primary, &mut hits)
    });
    report("incoherent/intersect1 loop", c.incoherent.len(), || {
        loop_intersect(t, &c.incoherent)
    });
    report("incoherent/intersect bulk", c.incoherent.len(), || {
        bulk_intersect(t, &c.incoherent, &mut hits)
    });
    report(
        "primary shadow/occluded1 loop",
        c.primary_shadow.len(),
        || loop_occluded(t, &c.primary_shadow),
    );
    report(
        "primary shadow/occluded bulk",
        c.primary_shadow.len(),
        || bulk_occluded(t, &c.primary_shadow, &mut out),
    );
    report("occlusion/occluded1 loop", c.occlusion.len(), || {
        loop_occluded(t, &c.occlusion)
    });
    report("occlusion/occluded bulk", c.occlusion.len(), || {
        bulk_occluded(t, &c.occlusion, &mut out)
    });
    report("shadow/occluded1 loop", c.shadow.len(), || {
        loop_occluded(t, &c.shadow)
    });
    report("shadow/occluded bulk", c.shadow.len(), || {
        bulk_occluded(t, &c.shadow, &mut out)
    });
}

/// The same rays through the scene with its prims baked and instanced, and
/// what moving a small prim among them costs a commit either way.
fn placement_report(c: &Cases) {
    for placement in [Placement::Baked, Placement::Instanced] {
        let mut s = scene_placed(placement);
        let mut hits = vec![None; TILE];
        let mut out = vec![false; TILE];
        let t = &s.tracer;
        report(
            &format!("{placement:?}: incoherent bulk"),
            c.incoherent.len(),
            || bulk_intersect(t, &c.incoherent, &mut hits),
        );
        report(
            &format!("{placement:?}: shadow bulk"),
            c.shadow.len(),
            || bulk_occluded(t, &c.shadow, &mut out),
        );
        let small = grid(4, 0.3);
        let mesh = s.tracer.add_mesh(&small.p, &small.t, false).unwrap();
        let prim = s.tracer.add_instance(mesh, Mat4::IDENTITY).unwrap();
        s.tracer.commit().unwrap();
        let (moves, start) = (20, Instant::now());
        for k in 0..moves {
            let xf = Mat4::from_translation(Vec3::new(0.0, 0.01 * (k + 1) as f32, 2.5));
            s.tracer.set_transform(prim, xf);
            s.tracer.commit().unwrap();
        }
        println!(
            "trace bench: {placement:?}: moving a prim of {} triangles among them: {:.3} ms a commit",
            small.t.len(),
            start.elapsed().as_secs_f64() / moves as f64 * 1e3
        );
    }
}

fn bench(cr: &mut Criterion) {
    let c = cases();
    direct_report(&c);
    placement_report(&c);
    let t = &c.scene.tracer;
    let mut hits = vec![None; TILE];
    let mut out = vec![false; TILE];

    let mut g = cr.benchmark_group("trace/primary");
    g.throughput(Throughput::Elements(c.primary.len() as u64));
    g.bench_function("intersect1_loop", |b| {
        b.iter(|| loop_intersect(t, &c.primary))
    });
    g.bench_function("intersect_bulk", |b| {
        b.iter(|| bulk_intersect(t, &c.primary, &mut hits))
    });
    g.finish();

    let mut g = cr.benchmark_group("trace/incoherent");
    g.throughput(Throughput::Elements(c.incoherent.len() as u64));
    g.bench_function("intersect1_loop", |b| {
        b.iter(|| loop_intersect(t, &c.incoherent))
    });
    g.bench_function("intersect_bulk", |b| {
        b.iter(|| bulk_intersect(t, &c.incoherent, &mut hits))
    });
    g.finish();

    let mut g = cr.benchmark_group("trace/primary_shadow");
    g.throughput(Throughput::Elements(c.primary_shadow.len() as u64));
    g.bench_function("occluded1_loop", |b| {
        b.iter(|| loop_occluded(t, &c.primary_shadow))
    });
    g.bench_function("occluded_bulk", |b| {
        b.iter(|| bulk_occluded(t, &c.primary_shadow, &mut out))
    });
    g.finish();

    let mut g = cr.benchmark_group("trace/occlusion");
    g.throughput(Throughput::Elements(c.occlusion.len() as u64));
    g.bench_function("occluded1_loop", |b| {
        b.iter(|| loop_occluded(t, &c.occlusion))
    });
    g.bench_function("occluded_bulk", |b| {
        b.iter(|| bulk_occluded(t, &c.occlusion, &mut out))
    });
    g.finish();

    let mut g = cr.benchmark_group("trace/shadow");
    g.throughput(Throughput::Elements(c.shadow.len() as u64));
    g.bench_function("occluded1_loop", |b| b.iter(|| loop_occluded(t, &c.shadow)));
    g.bench_function("occluded_bulk", |b| {
        b.iter(|| bulk_occluded(t, &c.shadow, &mut out))
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(20)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    targets = bench
}
criterion_main!(benches);
