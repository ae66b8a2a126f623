//! Ray tracing: Intel Embree 4 behind one small safe API.
//!
//! One top-level scene holds every prim. A small prim whose mesh does not
//! deform is *baked*: its triangles are placed in the top-level scene in
//! world space, so a ray reaches them without an instance's transform and
//! the box of an instance around a few triangles (a tenth to a fifth of a
//! `mis` frame's tracing on the fixtures, docs/performance.md, "Twenty-first
//! pass"). Every other
//! prim (a deforming mesh, a mesh of more than [`BAKED_MESH`] triangles, and
//! the prims past [`BAKED_TOTAL`]) is placed by an Embree instance of its
//! mesh's bottom-level scene (BLAS): a large mesh traces faster through its
//! own BVH, built in object space (`benches/trace.rs`), and moving an
//! instance costs nothing, where a top-level commit rebuilds every baked
//! triangle. Everything that changes the scene (new meshes,
//! new instances, new transforms, new vertex positions) is staged on the Rust
//! side and handed to Embree only by [`Tracer::commit`], so queries always see
//! the last committed scene and never a half-updated one.
//!
//! Queries take `&self` and may run from many threads at once. They do not poll
//! Embree's error state (errors are recorded by a device error callback and
//! reported by `commit`), they allocate nothing, and they count nothing: callers
//! count their rays.
//!
//! Conventions: barycentrics are Embree's, `p = (1-u-v) p0 + u p1 + v p2`;
//! `t` is in units of the ray direction's length (directions need not be unit);
//! a hit needs `tnear <= t <= tfar`. No normal is returned: callers build it
//! from the triangle (Embree's own geometric normal is `(p1-p0) x (p2-p0)`,
//! unnormalized and in *object* space for instanced geometry, so it would need
//! the instance's inverse transpose anyway). There is no backface culling.
//! A hit names the prim ([`InstanceId`]) whichever way it is placed.

mod ffi;
#[cfg(test)]
mod tests;

use std::ffi::{c_char, c_void, CStr};
use std::ptr;
use std::sync::Mutex;

use embree4_sys as sys;
use glam::{Mat4, Vec3};

use ffi::{RayHit1, RayHit16, Valid16, INVALID_ID};

/// A ray: points `org + t * dir` for `t` in `[tnear, tfar]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub org: Vec3,
    pub dir: Vec3,
    pub tnear: f32,
    pub tfar: f32,
}

impl Ray {
    /// A ray from `org` along `dir` over `[0, inf)`.
    pub fn new(org: Vec3, dir: Vec3) -> Ray {
        Ray {
            org,
            dir,
            tnear: 0.0,
            tfar: f32::INFINITY,
        }
    }

    /// A ray over `[tnear, tfar]`.
    pub fn segment(org: Vec3, dir: Vec3, tnear: f32, tfar: f32) -> Ray {
        Ray {
            org,
            dir,
            tnear,
            tfar,
        }
    }
}

/// The closest hit of a ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Ray parameter of the hit.
    pub t: f32,
    /// The [`InstanceId`] hit.
    pub instance: u32,
    /// Index of the triangle in the mesh's triangle list.
    pub triangle: u32,
    /// Barycentrics as Embree defines them: `p = (1-u-v) p0 + u p1 + v p2`.
    pub u: f32,
    pub v: f32,
}

/// A mesh (one bottom-level acceleration structure).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct MeshId(pub u32);

/// An instance of a mesh in the world; handed out densely from 0.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct InstanceId(pub u32);

/// What a [`Tracer::commit`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CommitStats {
    /// Bottom-level scenes built (new meshes) or refit (deformed meshes).
    pub meshes_rebuilt: u32,
    /// Instance geometries recommitted: new instances, moved instances, and
    /// instances of a refit mesh.
    pub instances_updated: u32,
    /// Whether the top-level scene was (re)built.
    pub top_level_committed: bool,
    /// Baked prims placed anew: new prims and moved ones.
    pub prims_baked: u32,
}

/// How a tracer places the prims it may bake (see the module's notes).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Placement {
    /// In world space in the top-level scene.
    #[default]
    Baked,
    /// Each by an instance of its mesh's BLAS, as a deforming mesh is.
    Instanced,
}

#[derive(Debug, thiserror::Error)]
pub enum TraceError {
    #[error("could not create an Embree device: {0}")]
    Device(String),
    #[error("Embree error {code}: {message}")]
    Embree { code: u32, message: String },
    #[error("invalid mesh: {0}")]
    InvalidMesh(String),
    #[error("unknown mesh {0}")]
    UnknownMesh(u32),
    #[error("mesh {0} was not added as deforming")]
    NotDeforming(u32),
    #[error("mesh {mesh} has {expected} points, got {got}")]
    PointCountMismatch {
        mesh: u32,
        expected: usize,
        got: usize,
    },
    #[error("too many {0}")]
    TooMany(&'static str),
}

/// First error reported by Embree's device callback since the last check.
struct ErrorSlot {
    first: Mutex<Option<(u32, String)>>,
}

unsafe extern "C" fn on_embree_error(user: *mut c_void, code: u32, msg: *const c_char) {
    if user.is_null() {
        return;
    }
    // SAFETY: `user` is the `ErrorSlot` boxed in the `Tracer`, which outlives the device.
    let slot = unsafe { &*(user as *const ErrorSlot) };
    let message = if msg.is_null() {
        String::new()
    } else {
        // SAFETY: Embree passes a NUL-terminated string valid for the call.
        unsafe { CStr::from_ptr(msg) }
            .to_string_lossy()
            .into_owned()
    };
    if let Ok(mut first) = slot.first.lock() {
        if first.is_none() {
            *first = Some((code, message));
        }
    }
}

struct Mesh {
    scene: sys::RTCScene,
    /// Null for a mesh without triangles.
    geometry: sys::RTCGeometry,
    point_count: usize,
    triangle_count: usize,
    deforming: bool,
    /// Instances that place its BLAS (the baked ones do not need it built).
    placed: usize,
    /// Needs `rtcCommitScene` (new, or new points staged in `pending`).
    dirty: bool,
    /// Staged positions of a deforming mesh (reused between frames).
    pending: Vec<Vec3>,
    has_pending: bool,
    instances: Vec<u32>,
}

struct Instance {
    /// An instance geometry, or for a baked prim its world-space triangles
    /// (null for a baked mesh without triangles).
    geometry: sys::RTCGeometry,
    mesh: MeshId,
    baked: bool,
    /// Baked at least once: a later bake means the prim moves.
    built: bool,
    world_from_object: Mat4,
    attached: bool,
    dirty: bool,
}

/// The most triangles a baked prim's mesh may have.
pub const BAKED_MESH: usize = 1 << 14;

/// The most triangles baked in all. Each top-level commit (every frame in
/// which anything moves) rebuilds them, at about 0.17 us a triangle on two
/// cores, so this bounds that near 11 ms; it also bounds what copies of a
/// shared mesh cost, where instances of one BLAS would share it.
pub const BAKED_TOTAL: usize = 1 << 16;

/// An Embree device with one top-level scene of baked prims and instanced meshes.
pub struct Tracer {
    device: sys::RTCDevice,
    top: sys::RTCScene,
    meshes: Vec<Mesh>,
    instances: Vec<Instance>,
    /// The top-level scene has been committed and not modified since.
    live: bool,
    placement: Placement,
    /// Triangles baked so far (see [`BAKED_TOTAL`]).
    baked_triangles: usize,
    bounds: (Vec3, Vec3),
    errors: Box<ErrorSlot>,
    /// Every query's rays while logging ([`Tracer::start_log`]).
    log: Option<Mutex<Vec<TracedCall>>>,
}

/// What a query asks of its rays.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Query {
    /// The closest hit ([`Tracer::intersect`], [`Tracer::intersect1`]).
    Closest,
    /// Whether anything blocks ([`Tracer::occluded`], [`Tracer::occluded1`]).
    Occlusion,
}

/// One call to the tracer, as the integrator made it: its query and rays,
/// for replaying the integrator's own ray mix through the bare tracer (the
/// bench's measure of what tracing alone costs of a frame).
#[derive(Clone, Debug)]
pub struct TracedCall {
    pub query: Query,
    pub rays: Vec<Ray>,
}

impl TracedCall {
    /// Traces the call's rays again, as it first did, into `hits` or
    /// `blocked` (grown to the call's size, kept for the next call).
    pub fn replay(&self, tracer: &Tracer, hits: &mut Vec<Option<Hit>>, blocked: &mut Vec<bool>) {
        let n = self.rays.len();
        match (self.query, self.rays.as_slice()) {
            (Query::Closest, [ray]) => {
                hits.resize(hits.len().max(1), None);
                hits[0] = tracer.intersect1(ray);
            }
            (Query::Occlusion, [ray]) => {
                blocked.resize(blocked.len().max(1), false);
                blocked[0] = tracer.occluded1(ray);
            }
            (Query::Closest, rays) => {
                hits.resize(hits.len().max(n), None);
                tracer.intersect(rays, &mut hits[..n]);
            }
            (Query::Occlusion, rays) => {
                blocked.resize(blocked.len().max(n), false);
                tracer.occluded(rays, &mut blocked[..n]);
            }
        }
        std::hint::black_box((&hits, &blocked));
    }
}

// SAFETY: Embree devices and scenes may be used from any thread; committed
// scenes may be queried concurrently (`&self` methods only query), and every
// mutation goes through `&mut self`.
unsafe impl Send for Tracer {}
unsafe impl Sync for Tracer {}

const PACKET: usize = 16;

impl Tracer {
    /// A tracer that bakes what it can.
    pub fn new() -> Result<Tracer, TraceError> {
        Self::with_placement(Placement::Baked)
    }

    pub fn with_placement(placement: Placement) -> Result<Tracer, TraceError> {
        // SAFETY: plain FFI calls; the handles are owned by the returned Tracer.
        unsafe {
            let device = sys::rtcNewDevice(ptr::null());
            if device.is_null() {
                return Err(TraceError::Device(
                    "rtcNewDevice returned null (unsupported CPU or bad config?)".into(),
                ));
            }
            let errors = Box::new(ErrorSlot {
                first: Mutex::new(None),
            });
            let callback: ffi::ErrorCallback = on_embree_error;
            // SAFETY: same C ABI; only the enum parameter is typed as its u32 repr.
            let callback: unsafe extern "C" fn(*mut c_void, sys::RTCError, *const c_char) =
                std::mem::transmute(callback);
            sys::rtcSetDeviceErrorFunction(
                device,
                Some(callback),
                &*errors as *const ErrorSlot as *mut c_void,
            );
            let top = sys::rtcNewScene(device);
            let tracer = Tracer {
                device,
                top,
                meshes: Vec::new(),
                instances: Vec::new(),
                live: false,
                placement,
                baked_triangles: 0,
                bounds: (Vec3::ZERO, Vec3::ZERO),
                errors,
                log: None,
            };
            tracer.check()?;
            if top.is_null() {
                return Err(TraceError::Device("rtcNewScene returned null".into()));
            }
            sys::rtcSetSceneFlags(top, sys::RTCSceneFlags::DYNAMIC);
            sys::rtcSetSceneBuildQuality(top, sys::RTCBuildQuality::MEDIUM);
            tracer.check()?;
            Ok(tracer)
        }
    }

    /// Takes the first error Embree reported since the last check.
    fn check(&self) -> Result<(), TraceError> {
        let mut first = self.errors.first.lock().unwrap_or_else(|e| e.into_inner());
        match first.take() {
            None => Ok(()),
            Some((code, message)) => Err(TraceError::Embree { code, message }),
        }
    }

    /// One BLAS per mesh, built once (high quality for static meshes;
    /// `deforming: true` builds with refit-friendly quality and keeps the
    /// vertex buffer updatable). The build happens at the next [`commit`](Self::commit).
    pub fn add_mesh(
        &mut self,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
        deforming: bool,
    ) -> Result<MeshId, TraceError> {
        let id = u32::try_from(self.meshes.len()).map_err(|_| TraceError::TooMany("meshes"))?;
        check_points(positions)?;
        let n = positions.len();
        if u32::try_from(n).is_err() || u32::try_from(triangles.len()).is_err() {
            return Err(TraceError::InvalidMesh(
                "more than 2^32 points or triangles".into(),
            ));
        }
        if let Some((i, tri)) = triangles
            .iter()
            .enumerate()
            .find(|(_, t)| t.iter().any(|&k| k as usize >= n))
        {
            return Err(TraceError::InvalidMesh(format!(
                "triangle {i} {tri:?} indexes past the {n} points"
            )));
        }
        // SAFETY: FFI on handles we own; buffers are written within the sizes
        // Embree allocated for them.
        unsafe {
            let scene = sys::rtcNewScene(self.device);
            if scene.is_null() {
                self.check()?;
                return Err(TraceError::Device("rtcNewScene returned null".into()));
            }
            let mut mesh = Mesh {
                scene,
                geometry: ptr::null_mut(),
                point_count: n,
                triangle_count: triangles.len(),
                deforming,
                placed: 0,
                dirty: true,
                pending: Vec::new(),
                has_pending: false,
                instances: Vec::new(),
            };
            if deforming {
                sys::rtcSetSceneFlags(scene, sys::RTCSceneFlags::DYNAMIC);
                sys::rtcSetSceneBuildQuality(scene, sys::RTCBuildQuality::LOW);
            } else {
                sys::rtcSetSceneBuildQuality(scene, sys::RTCBuildQuality::HIGH);
            }
            if !triangles.is_empty() {
                let quality = if deforming {
                    sys::RTCBuildQuality::REFIT
                } else {
                    sys::RTCBuildQuality::HIGH
                };
                let (geom, vb, ib) = match self.new_triangles(n, triangles.len(), quality) {
                    Ok(g) => g,
                    Err(e) => {
                        sys::rtcReleaseScene(scene);
                        return Err(e);
                    }
                };
                mesh.geometry = geom;
                write_points(vb, positions);
                ptr::copy_nonoverlapping(triangles.as_ptr(), ib, triangles.len());
                sys::rtcCommitGeometry(geom);
                sys::rtcAttachGeometry(scene, geom);
            }
            self.meshes.push(mesh);
            self.check()?;
        }
        Ok(MeshId(id))
    }

    /// A new triangle geometry built at `quality`, with its vertex and index
    /// buffers for `points` points and `triangles` triangles (unwritten).
    ///
    /// # Safety
    /// Plain FFI on our device; the caller writes the buffers within those
    /// sizes and owns the geometry.
    unsafe fn new_triangles(
        &self,
        points: usize,
        triangles: usize,
        quality: sys::RTCBuildQuality,
    ) -> Result<(sys::RTCGeometry, *mut [f32; 3], *mut [u32; 3]), TraceError> {
        // SAFETY: the caller's contract.
        unsafe {
            let geom = sys::rtcNewGeometry(self.device, sys::RTCGeometryType::TRIANGLE);
            if geom.is_null() {
                self.check()?;
                return Err(TraceError::Device("rtcNewGeometry returned null".into()));
            }
            sys::rtcSetGeometryBuildQuality(geom, quality);
            // rtcSetNewGeometryBuffer pads vertex buffers as Embree requires.
            let buffer = |kind, format, count| {
                sys::rtcSetNewGeometryBuffer(geom, kind, 0, format, 12, count)
            };
            let vb = buffer(sys::RTCBufferType::VERTEX, sys::RTCFormat::FLOAT3, points);
            let ib = buffer(sys::RTCBufferType::INDEX, sys::RTCFormat::UINT3, triangles);
            if vb.is_null() || ib.is_null() {
                let err = self.check().err();
                sys::rtcReleaseGeometry(geom);
                return Err(err.unwrap_or(TraceError::Embree {
                    code: 4,
                    message: "rtcSetNewGeometryBuffer returned null".into(),
                }));
            }
            Ok((geom, vb as *mut [f32; 3], ib as *mut [u32; 3]))
        }
    }

    /// New vertex positions for a deforming mesh (same count): refit before
    /// the next commit. Queries keep seeing the old positions until then.
    pub fn update_mesh_points(
        &mut self,
        mesh: MeshId,
        positions: &[Vec3],
    ) -> Result<(), TraceError> {
        let m = self
            .meshes
            .get_mut(mesh.0 as usize)
            .ok_or(TraceError::UnknownMesh(mesh.0))?;
        if !m.deforming {
            return Err(TraceError::NotDeforming(mesh.0));
        }
        if positions.len() != m.point_count {
            return Err(TraceError::PointCountMismatch {
                mesh: mesh.0,
                expected: m.point_count,
                got: positions.len(),
            });
        }
        check_points(positions)?;
        m.pending.clear();
        m.pending.extend_from_slice(positions);
        m.has_pending = true;
        m.dirty = true;
        Ok(())
    }

    /// One instance per prim; ids are handed out densely from 0 in call order.
    /// It is baked (see the module's notes) if its mesh does not deform and
    /// is small, while the baked triangles stay within [`BAKED_TOTAL`].
    pub fn add_instance(
        &mut self,
        mesh: MeshId,
        world_from_object: Mat4,
    ) -> Result<InstanceId, TraceError> {
        let id = u32::try_from(self.instances.len())
            .ok()
            .filter(|&i| i != INVALID_ID)
            .ok_or(TraceError::TooMany("instances"))?;
        let m = self
            .meshes
            .get(mesh.0 as usize)
            .ok_or(TraceError::UnknownMesh(mesh.0))?;
        let (points, count, source, blas) = (m.point_count, m.triangle_count, m.geometry, m.scene);
        let baked = self.placement == Placement::Baked
            && !m.deforming
            && count <= BAKED_MESH
            && self.baked_triangles + count <= BAKED_TOTAL;
        // SAFETY: FFI on handles we own; the index buffer is copied within
        // the sizes Embree allocated for both meshes.
        let geom = unsafe {
            if baked && source.is_null() {
                ptr::null_mut()
            } else if baked {
                let (geom, _, ib) =
                    self.new_triangles(points, count, sys::RTCBuildQuality::HIGH)?;
                let src = sys::rtcGetGeometryBufferData(source, sys::RTCBufferType::INDEX, 0)
                    as *const [u32; 3];
                if src.is_null() {
                    sys::rtcReleaseGeometry(geom);
                    self.check()?;
                    return Err(TraceError::Device("a mesh without its index buffer".into()));
                }
                ptr::copy_nonoverlapping(src, ib, count);
                geom
            } else {
                let geom = sys::rtcNewGeometry(self.device, sys::RTCGeometryType::INSTANCE);
                if geom.is_null() {
                    self.check()?;
                    return Err(TraceError::Device("rtcNewGeometry returned null".into()));
                }
                sys::rtcSetGeometryInstancedScene(geom, blas);
                geom
            }
        };
        let m = &mut self.meshes[mesh.0 as usize];
        if baked {
            self.baked_triangles += count;
        } else {
            m.placed += 1;
        }
        m.instances.push(id);
        self.instances.push(Instance {
            geometry: geom,
            mesh,
            baked,
            built: false,
            world_from_object,
            attached: false,
            dirty: true,
        });
        self.check()?;
        Ok(InstanceId(id))
    }

    /// Moves an instance; takes effect at the next commit.
    ///
    /// Panics if `instance` was not returned by [`add_instance`](Self::add_instance).
    pub fn set_transform(&mut self, instance: InstanceId, world_from_object: Mat4) {
        let inst = &mut self.instances[instance.0 as usize];
        if inst.world_from_object != world_from_object {
            inst.world_from_object = world_from_object;
            inst.dirty = true;
        }
    }

    /// Commits only what changed since the last commit: dirty meshes that an
    /// instance places are built or refit, dirty instances recommitted (a
    /// baked prim's triangles moved to its new place and rebuilt), then one
    /// top-level commit. When nothing changed it commits nothing.
    pub fn commit(&mut self) -> Result<CommitStats, TraceError> {
        let mut stats = CommitStats::default();
        self.check()?;
        // SAFETY: FFI on handles we own; `&mut self` means no query runs meanwhile.
        unsafe {
            for mi in 0..self.meshes.len() {
                let m = &mut self.meshes[mi];
                // (a mesh only baked is never built: it stays dirty until an
                // instance places it)
                if !m.dirty || m.placed == 0 {
                    continue;
                }
                if m.has_pending && !m.geometry.is_null() {
                    let vb =
                        sys::rtcGetGeometryBufferData(m.geometry, sys::RTCBufferType::VERTEX, 0)
                            as *mut [f32; 3];
                    if !vb.is_null() {
                        write_points(vb, &m.pending);
                    }
                    sys::rtcUpdateGeometryBuffer(m.geometry, sys::RTCBufferType::VERTEX, 0);
                    sys::rtcCommitGeometry(m.geometry);
                    // Instances of a refit mesh have new bounds.
                    for &i in &m.instances {
                        self.instances[i as usize].dirty = true;
                    }
                }
                m.has_pending = false;
                sys::rtcCommitScene(m.scene);
                m.dirty = false;
                stats.meshes_rebuilt += 1;
                self.check()?;
            }
            for (id, inst) in self.instances.iter_mut().enumerate() {
                if !inst.dirty {
                    continue;
                }
                if inst.baked {
                    if !inst.geometry.is_null() {
                        let m = &self.meshes[inst.mesh.0 as usize];
                        bake(inst, m.geometry, m.point_count);
                        if !inst.attached {
                            sys::rtcAttachGeometryByID(self.top, inst.geometry, id as u32);
                        }
                    }
                    inst.attached = true;
                    inst.dirty = false;
                    stats.prims_baked += 1;
                    continue;
                }
                let cols = inst.world_from_object.to_cols_array();
                sys::rtcSetGeometryTransform(
                    inst.geometry,
                    0,
                    sys::RTCFormat::FLOAT4X4_COLUMN_MAJOR,
                    cols.as_ptr() as *const c_void,
                );
                sys::rtcCommitGeometry(inst.geometry);
                if !inst.attached {
                    sys::rtcAttachGeometryByID(self.top, inst.geometry, id as u32);
                    inst.attached = true;
                }
                inst.dirty = false;
                stats.instances_updated += 1;
            }
            self.check()?;
            if stats.instances_updated > 0 || stats.prims_baked > 0 || !self.live {
                self.live = false;
                sys::rtcCommitScene(self.top);
                self.check()?;
                self.live = true;
                stats.top_level_committed = true;
                let mut b = sys::RTCBounds {
                    lower_x: 0.0,
                    lower_y: 0.0,
                    lower_z: 0.0,
                    align0: 0.0,
                    upper_x: 0.0,
                    upper_y: 0.0,
                    upper_z: 0.0,
                    align1: 0.0,
                };
                sys::rtcGetSceneBounds(self.top, &mut b);
                let lo = Vec3::new(b.lower_x, b.lower_y, b.lower_z);
                let hi = Vec3::new(b.upper_x, b.upper_y, b.upper_z);
                self.bounds = if lo.cmple(hi).all() && lo.is_finite() && hi.is_finite() {
                    (lo, hi)
                } else {
                    (Vec3::ZERO, Vec3::ZERO)
                };
            }
        }
        Ok(stats)
    }

    /// From now on, every query's rays are kept, call by call, until
    /// [`Tracer::take_log`] (a bench's instrument: each call then copies its
    /// rays under a lock).
    pub fn start_log(&mut self) {
        self.log = Some(Mutex::new(Vec::new()));
    }

    /// The calls logged since [`Tracer::start_log`], in the order they
    /// were made (across threads, as they took the log's lock); logging
    /// stops.
    pub fn take_log(&mut self) -> Vec<TracedCall> {
        self.log.take().map_or_else(Vec::new, |log| {
            log.into_inner().unwrap_or_else(|e| e.into_inner())
        })
    }

    #[inline]
    fn logged(&self, query: Query, rays: &[Ray]) {
        if let Some(log) = &self.log {
            let call = TracedCall {
                query,
                rays: rays.to_vec(),
            };
            log.lock().unwrap_or_else(|e| e.into_inner()).push(call);
        }
    }

    /// Closest hit along the ray, in the last committed scene.
    #[inline]
    pub fn intersect1(&self, ray: &Ray) -> Option<Hit> {
        self.logged(Query::Closest, std::slice::from_ref(ray));
        if !self.live || !active(ray) {
            return None;
        }
        let mut rh = RayHit1 {
            ray: rtc_ray(ray),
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
        // SAFETY: committed scene; `rh` has the library's (4.4) layout and alignment.
        unsafe {
            sys::rtcIntersect1(
                self.top,
                &mut rh as *mut RayHit1 as *mut sys::RTCRayHit,
                ptr::null_mut(),
            )
        };
        if rh.hit.geom_id == INVALID_ID {
            return None;
        }
        Some(Hit {
            t: rh.ray.tfar,
            instance: prim_of(rh.hit.geom_id, rh.hit.inst_id[0]),
            triangle: rh.hit.prim_id,
            u: rh.hit.u,
            v: rh.hit.v,
        })
    }

    /// Whether anything blocks the ray within `[tnear, tfar]`.
    #[inline]
    pub fn occluded1(&self, ray: &Ray) -> bool {
        self.logged(Query::Occlusion, std::slice::from_ref(ray));
        if !self.live || !active(ray) {
            return false;
        }
        let mut r = rtc_ray(ray);
        // SAFETY: committed scene; RTCRay is the same in 4.2 and 4.4.
        unsafe { sys::rtcOccluded1(self.top, &mut r, ptr::null_mut()) };
        r.tfar == f32::NEG_INFINITY
    }

    /// Closest hits for a tile's worth of rays (`hits.len() == rays.len()`).
    pub fn intersect(&self, rays: &[Ray], hits: &mut [Option<Hit>]) {
        assert_eq!(
            rays.len(),
            hits.len(),
            "intersect: rays and hits differ in length"
        );
        self.logged(Query::Closest, rays);
        if !self.live {
            hits.fill(None);
            return;
        }
        // 16-wide packets (AVX-512 native here): 1.7x the single-ray loop on
        // coherent rays and ~1.1x on incoherent ones (benches/trace.rs).
        for (rc, hc) in rays.chunks(PACKET).zip(hits.chunks_mut(PACKET)) {
            self.intersect16(rc, hc);
        }
    }

    /// Occlusion for a tile's worth of rays (`out.len() == rays.len()`).
    pub fn occluded(&self, rays: &[Ray], out: &mut [bool]) {
        assert_eq!(
            rays.len(),
            out.len(),
            "occluded: rays and out differ in length"
        );
        self.logged(Query::Occlusion, rays);
        if !self.live {
            out.fill(false);
            return;
        }
        // 16-wide packets: 1.5x the single-ray loop on coherent shadow rays, on
        // par with it (within 2%) on incoherent ones (benches/trace.rs).
        for (rc, oc) in rays.chunks(PACKET).zip(out.chunks_mut(PACKET)) {
            self.occluded16(rc, oc);
        }
    }

    /// World AABB of the committed scene (conservative: the boxes of the
    /// transformed mesh boxes); all zero for an empty scene.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        self.bounds
    }

    fn intersect16(&self, rays: &[Ray], hits: &mut [Option<Hit>]) {
        debug_assert!(rays.len() <= PACKET && rays.len() == hits.len());
        let mut valid = Valid16([0; PACKET]);
        // SAFETY: all-zero is a valid bit pattern for these plain-data structs.
        let mut p: RayHit16 = unsafe { std::mem::zeroed() };
        for (k, r) in rays.iter().enumerate() {
            if active(r) {
                valid.0[k] = -1;
            }
            p.ray.org_x[k] = r.org.x;
            p.ray.org_y[k] = r.org.y;
            p.ray.org_z[k] = r.org.z;
            p.ray.tnear[k] = r.tnear;
            p.ray.dir_x[k] = r.dir.x;
            p.ray.dir_y[k] = r.dir.y;
            p.ray.dir_z[k] = r.dir.z;
            p.ray.tfar[k] = r.tfar;
            p.ray.mask[k] = u32::MAX;
        }
        p.hit.geom_id = [INVALID_ID; PACKET];
        p.hit.inst_id = [[INVALID_ID; PACKET]];
        // SAFETY: committed scene; packet and mask are 64-byte aligned with the
        // library's layout.
        unsafe {
            sys::rtcIntersect16(
                valid.0.as_ptr(),
                self.top,
                &mut p as *mut RayHit16 as *mut sys::RTCRayHit16,
                ptr::null_mut(),
            )
        };
        for (k, h) in hits.iter_mut().enumerate() {
            *h = if valid.0[k] != 0 && p.hit.geom_id[k] != INVALID_ID {
                Some(Hit {
                    t: p.ray.tfar[k],
                    instance: prim_of(p.hit.geom_id[k], p.hit.inst_id[0][k]),
                    triangle: p.hit.prim_id[k],
                    u: p.hit.u[k],
                    v: p.hit.v[k],
                })
            } else {
                None
            };
        }
    }

    fn occluded16(&self, rays: &[Ray], out: &mut [bool]) {
        debug_assert!(rays.len() <= PACKET && rays.len() == out.len());
        let mut valid = Valid16([0; PACKET]);
        // The ray packet sits at the head of a whole ray-hit packet: with a
        // bare `RTCRay16` on the stack, parallel occlusion passes corrupted
        // rayon's join frames beside it (docs/performance.md, the throughput
        // stage); the library's exact write is not pinned down.
        // SAFETY: all-zero is a valid bit pattern for these plain-data structs.
        let mut packet: RayHit16 = unsafe { std::mem::zeroed() };
        let p = &mut packet.ray;
        for (k, r) in rays.iter().enumerate() {
            if active(r) {
                valid.0[k] = -1;
            }
            p.org_x[k] = r.org.x;
            p.org_y[k] = r.org.y;
            p.org_z[k] = r.org.z;
            p.tnear[k] = r.tnear;
            p.dir_x[k] = r.dir.x;
            p.dir_y[k] = r.dir.y;
            p.dir_z[k] = r.dir.z;
            p.tfar[k] = r.tfar;
            p.mask[k] = u32::MAX;
        }
        // SAFETY: committed scene; packet and mask are 64-byte aligned.
        unsafe { sys::rtcOccluded16(valid.0.as_ptr(), self.top, p, ptr::null_mut()) };
        for (k, o) in out.iter_mut().enumerate() {
            *o = valid.0[k] != 0 && p.tfar[k] == f32::NEG_INFINITY;
        }
    }
}

impl Drop for Tracer {
    fn drop(&mut self) {
        // SAFETY: we hold one reference to each handle; Embree refcounts the rest.
        unsafe {
            for inst in &self.instances {
                if !inst.geometry.is_null() {
                    sys::rtcReleaseGeometry(inst.geometry);
                }
            }
            sys::rtcReleaseScene(self.top);
            for m in &self.meshes {
                if !m.geometry.is_null() {
                    sys::rtcReleaseGeometry(m.geometry);
                }
                sys::rtcReleaseScene(m.scene);
            }
            sys::rtcReleaseDevice(self.device);
        }
    }
}

/// The prim a hit names: its instance, or the baked geometry itself (both
/// attached under the prim's id).
#[inline]
fn prim_of(geom_id: u32, inst_id: u32) -> u32 {
    if inst_id == INVALID_ID {
        geom_id
    } else {
        inst_id
    }
}

/// Embree traces a ray only over a non-empty interval (false for NaN too).
#[inline]
fn active(r: &Ray) -> bool {
    r.tnear <= r.tfar
}

#[inline]
fn rtc_ray(r: &Ray) -> sys::RTCRay {
    sys::RTCRay {
        org_x: r.org.x,
        org_y: r.org.y,
        org_z: r.org.z,
        tnear: r.tnear,
        dir_x: r.dir.x,
        dir_y: r.dir.y,
        dir_z: r.dir.z,
        time: 0.0,
        tfar: r.tfar,
        mask: u32::MAX,
        id: 0,
        flags: 0,
    }
}

fn check_points(positions: &[Vec3]) -> Result<(), TraceError> {
    match positions.iter().position(|p| !p.is_finite()) {
        None => Ok(()),
        Some(i) => Err(TraceError::InvalidMesh(format!(
            "point {i} is not finite: {:?}",
            positions[i]
        ))),
    }
}

/// Places a baked prim's triangles: the mesh's points moved by the prim's
/// transform into its own vertex buffer, then its geometry committed. The
/// first bake builds for tracing (high quality); a prim baked again moves,
/// and is rebuilt every frame it does, so it builds for speed.
///
/// # Safety
/// `inst.geometry` must be the baked triangle geometry made for `mesh`, a
/// live triangle geometry of `points` points, and no query may run.
unsafe fn bake(inst: &mut Instance, mesh: sys::RTCGeometry, points: usize) {
    // SAFETY: both vertex buffers hold `points` FLOAT3 values (the caller's
    // contract, and `add_instance` sized the baked one so).
    unsafe {
        let src =
            sys::rtcGetGeometryBufferData(mesh, sys::RTCBufferType::VERTEX, 0) as *const [f32; 3];
        let dst = sys::rtcGetGeometryBufferData(inst.geometry, sys::RTCBufferType::VERTEX, 0)
            as *mut [f32; 3];
        if src.is_null() || dst.is_null() {
            return;
        }
        for i in 0..points {
            let p = inst
                .world_from_object
                .transform_point3(Vec3::from(src.add(i).read()));
            dst.add(i).write(p.to_array());
        }
        if inst.built {
            sys::rtcSetGeometryBuildQuality(inst.geometry, sys::RTCBuildQuality::MEDIUM);
        }
        sys::rtcUpdateGeometryBuffer(inst.geometry, sys::RTCBufferType::VERTEX, 0);
        sys::rtcCommitGeometry(inst.geometry);
        inst.built = true;
    }
}

/// Writes `positions` into an Embree FLOAT3 vertex buffer.
///
/// # Safety
/// `dst` must point to at least `positions.len()` writable `[f32; 3]`.
unsafe fn write_points(dst: *mut [f32; 3], positions: &[Vec3]) {
    for (i, p) in positions.iter().enumerate() {
        // SAFETY: in bounds by the caller's contract.
        unsafe { dst.add(i).write(p.to_array()) };
    }
}
