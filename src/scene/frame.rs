//! One evaluated frame of a scene, and change tracking between frames.
//!
//! [`Scene::at`] is pure: the same time gives the same [`FrameScene`].
//! [`ChangeTracker`] remembers the previously evaluated frame and reports which
//! prims' transforms or points differ, so the tracer re-commits only those and
//! the cache knows whether anything moved. Static prims are never evaluated
//! beyond their single value and never appear in a change set.

use std::sync::Arc;

use glam::{DMat3, DMat4, DVec3, Vec3};

use super::samples::Bracket;
use super::xform::{motion_at, RigidMotion, Xform};
use super::{Deformation, PrimId, Scene};

/// A prim at one time.
#[derive(Clone, Debug)]
pub struct PrimState {
    pub world_from_object: DMat4,
    pub motion: RigidMotion,
    /// Local points of a deforming mesh at this time (`None`: the mesh's rest points).
    pub points: Option<Arc<Vec<Vec3>>>,
    /// Local per-vertex velocities (units per second) of a deforming mesh.
    pub point_velocities: Option<Arc<Vec<Vec3>>>,
    points_key: Option<(usize, u64)>,
}

impl PrimState {
    /// World velocity of a world point carried by the prim, plus the local
    /// deformation velocity of the vertex it sits on where there is one.
    pub fn velocity_at(&self, world_point: DVec3, local_velocity: Option<Vec3>) -> DVec3 {
        let rigid = self.motion.velocity_at(world_point);
        match local_velocity {
            Some(v) => rigid + self.world_from_object.transform_vector3(v.as_dvec3()),
            None => rigid,
        }
    }
}

/// The camera at one time.
#[derive(Clone, Copy, Debug)]
pub struct CameraState {
    pub world_from_camera: DMat4,
    pub motion: RigidMotion,
    pub focal_length: f64,
    pub horizontal_aperture: f64,
    pub vertical_aperture: f64,
    pub horizontal_aperture_offset: f64,
    pub vertical_aperture_offset: f64,
    pub clipping_range: (f64, f64),
    /// Pixel width over pixel height.
    pub pixel_aspect_ratio: f64,
}

/// The dome light at one time.
#[derive(Clone, Copy, Debug)]
pub struct DomeState {
    /// Rotation of the dome (its scale and translation do not matter for a distant light).
    pub world_from_light: DMat3,
    /// Angular velocity of the lighting, radians per second.
    pub angular_velocity: DVec3,
}

/// Everything the renderer needs at one time.
#[derive(Clone, Debug)]
pub struct FrameScene {
    pub time: f64,
    pub prims: Vec<PrimState>,
    pub camera: CameraState,
    pub dome: DomeState,
}

impl Scene {
    /// Evaluates the scene at time code `t`.
    pub fn at(&self, t: f64) -> FrameScene {
        let spc = self.stage.seconds_per_code();
        let prims = self
            .prims
            .iter()
            .map(|p| {
                let xform = p.xform.eval(t);
                let motion = motion_at(&p.xform, t, spc);
                let (points, point_velocities, points_key) = match &p.deformation {
                    Some(d) => deformed(d, t, spc),
                    None => (None, None, None),
                };
                PrimState {
                    world_from_object: xform.matrix,
                    motion,
                    points,
                    point_velocities,
                    points_key,
                }
            })
            .collect();
        let cam = &self.camera;
        let cam_xform = cam.xform.eval(t);
        let camera = CameraState {
            world_from_camera: cam_xform.matrix,
            motion: motion_at(&cam.xform, t, spc),
            focal_length: cam.focal_length.eval(t),
            horizontal_aperture: cam.horizontal_aperture,
            vertical_aperture: cam.vertical_aperture,
            horizontal_aperture_offset: cam.horizontal_aperture_offset,
            vertical_aperture_offset: cam.vertical_aperture_offset,
            clipping_range: cam.clipping_range,
            pixel_aspect_ratio: cam.pixel_aspect_ratio,
        };
        let dome_xform: Xform = self.dome.xform.eval(t);
        let dome = DomeState {
            world_from_light: dome_xform.rotation_matrix(),
            angular_velocity: motion_at(&self.dome.xform, t, spc).angular,
        };
        FrameScene {
            time: t,
            prims,
            camera,
            dome,
        }
    }
}

/// Points, per-vertex velocities and an identity key of a deforming mesh at `t`.
type Deformed = (
    Option<Arc<Vec<Vec3>>>,
    Option<Arc<Vec<Vec3>>>,
    Option<(usize, u64)>,
);

fn deformed(d: &Deformation, t: f64, seconds_per_code: f64) -> Deformed {
    let samples = &d.points;
    let bracket = samples.bracket(t);
    let key = match bracket {
        Bracket::At(i) => (i, 0),
        Bracket::Between(i, alpha) => (i, alpha.to_bits()),
    };
    let points = samples.eval(t).0;
    if samples.is_constant() {
        return (Some(points), None, Some((0, 0)));
    }
    let velocities = match &d.velocities {
        Some(authored) => authored_velocity(authored, bracket),
        None => finite_difference_velocity(d, bracket, t, seconds_per_code),
    };
    (Some(points), Some(velocities), Some(key))
}

fn authored_velocity(authored: &[Arc<Vec<Vec3>>], bracket: Bracket) -> Arc<Vec<Vec3>> {
    match bracket {
        Bracket::At(i) => authored[i].clone(),
        Bracket::Between(i, alpha) => Arc::new(
            authored[i]
                .iter()
                .zip(authored[i + 1].iter())
                .map(|(a, b)| a.lerp(*b, alpha as f32))
                .collect(),
        ),
    }
}

/// Velocities from the point samples: the chord between samples, the central
/// difference at an interior sample, one-sided at the ends, zero when held.
fn finite_difference_velocity(
    d: &Deformation,
    bracket: Bracket,
    t: f64,
    spc: f64,
) -> Arc<Vec<Vec3>> {
    let times = d.points.times();
    let values = d.points.values();
    let n = times.len();
    let (a, b) = match bracket {
        Bracket::Between(i, _) => (i, i + 1),
        Bracket::At(i) if t < times[0] || t > times[n - 1] => (i, i),
        Bracket::At(i) => (i.saturating_sub(1), (i + 1).min(n - 1)),
    };
    if a == b {
        return Arc::new(vec![Vec3::ZERO; values[0].0.len()]);
    }
    let inv_dt = (1.0 / ((times[b] - times[a]) * spc)) as f32;
    Arc::new(
        values[a]
            .0
            .iter()
            .zip(values[b].0.iter())
            .map(|(p, q)| (*q - *p) * inv_dt)
            .collect(),
    )
}

/// What changed between two evaluated frames.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct ChangeSet {
    /// The first frame evaluated: everything is new, nothing "changed".
    pub initial: bool,
    /// Prims whose world transform changed.
    pub transforms: Vec<PrimId>,
    /// Prims whose (deformed) points changed.
    pub points: Vec<PrimId>,
    pub camera: bool,
    pub dome: bool,
}

impl ChangeSet {
    /// True when nothing differs from the previous frame.
    pub fn is_empty(&self) -> bool {
        self.transforms.is_empty() && self.points.is_empty() && !self.camera && !self.dome
    }

    /// Every prim that changed in any way, sorted, without duplicates.
    pub fn prims(&self) -> Vec<PrimId> {
        let mut all: Vec<PrimId> = self
            .transforms
            .iter()
            .chain(self.points.iter())
            .copied()
            .collect();
        all.sort_unstable();
        all.dedup();
        all
    }
}

/// Remembers the last evaluated frame and diffs the next one against it.
#[derive(Default)]
pub struct ChangeTracker {
    previous: Option<Snapshot>,
}

struct Snapshot {
    transforms: Vec<DMat4>,
    points: Vec<Option<(usize, u64)>>,
    camera: (DMat4, u64),
    dome: DMat3,
}

impl ChangeTracker {
    pub fn new() -> ChangeTracker {
        ChangeTracker::default()
    }

    /// The changes from the previously observed frame to `frame`; remembers `frame`.
    pub fn observe(&mut self, scene: &Scene, frame: &FrameScene) -> ChangeSet {
        let snapshot = Snapshot {
            transforms: frame.prims.iter().map(|p| p.world_from_object).collect(),
            points: frame.prims.iter().map(|p| p.points_key).collect(),
            camera: (
                frame.camera.world_from_camera,
                frame.camera.focal_length.to_bits(),
            ),
            dome: frame.dome.world_from_light,
        };
        let mut changes = ChangeSet::default();
        match &self.previous {
            None => changes.initial = true,
            Some(prev) => {
                for (id, prim) in scene.prims.iter().enumerate() {
                    if prim.is_static() {
                        continue;
                    }
                    if prev.transforms[id] != snapshot.transforms[id] {
                        changes.transforms.push(id);
                    }
                    if prev.points[id] != snapshot.points[id] {
                        changes.points.push(id);
                    }
                }
                changes.camera = prev.camera != snapshot.camera;
                changes.dome = prev.dome != snapshot.dome;
            }
        }
        self.previous = Some(snapshot);
        changes
    }
}
