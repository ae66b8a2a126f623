//! The renderer's view of a scene at the current frame: the tracer (one BLAS
//! per mesh, one instance per prim), BSDFs and textures per material, the
//! environment, and per-prim world transforms. Like a Hydra render delegate's
//! `Sync`, [`World::set_frame`] touches only the prims in the change set.

use std::sync::Arc;

use glam::{Mat3, Mat4, Vec2, Vec3};

use crate::light::EnvMap;
use crate::material::{Bsdf, Phong};
use crate::scene::{ChangeSet, FrameScene, Material, Scene};
use crate::texture::Texture;
use crate::trace::{CommitStats, Hit, InstanceId, MeshId, Placement, Ray, TraceError, Tracer};

use super::Surface;

/// What stops a world from being built or brought to a frame.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    #[error("tracer: {0}")]
    Trace(#[from] TraceError),
    /// A file a prim refers to could not be used (the message names the
    /// shot, the prim and the field).
    #[error("{0}")]
    Input(String),
}

/// Per-prim state at the current frame, in f32 for shading.
struct PrimXform {
    world_from_object: Mat4,
    normal_matrix: Mat3,
}

pub struct World<'s> {
    pub scene: &'s Scene,
    tracer: Tracer,
    /// BSDF per material, plus the fallback last.
    pub bsdfs: Vec<Bsdf>,
    /// Diffuse texture per material (same indexing as `bsdfs`).
    pub textures: Vec<Option<Texture>>,
    pub env: EnvMap,
    prim_mesh: Vec<MeshId>,
    xforms: Vec<PrimXform>,
    /// Current local points of deforming prims (rest points otherwise).
    points: Vec<Arc<Vec<Vec3>>>,
    pub frame: Option<FrameScene>,
}

/// The BSDF of a material (the mapping rule lives in `Bsdf::from_preview_surface`).
pub fn bsdf_of(m: &Material) -> Bsdf {
    match m {
        Material::PreviewSurface {
            diffuse_color,
            roughness,
            metallic,
            ..
        } => Bsdf::from_preview_surface(*diffuse_color, *roughness, *metallic),
        Material::Phong {
            diffuse,
            specular,
            exponent,
            ..
        } => Bsdf::Phong(Phong::new(*diffuse, *specular, *exponent)),
    }
}

/// A file a prim refers to could not be used: name the shot, the prim and the field.
fn input_error(scene: &Scene, prim: &str, field: &str, e: impl std::fmt::Display) -> WorldError {
    WorldError::Input(format!("{}: {prim}: {field}: {e}", scene.source.display()))
}

impl<'s> World<'s> {
    /// Builds every BLAS and the environment; nothing is committed until the first frame.
    pub fn new(scene: &'s Scene) -> Result<World<'s>, WorldError> {
        Self::with_placement(scene, Placement::Baked)
    }

    /// [`Self::new`] with the tracer placing prims by `placement`.
    pub fn with_placement(scene: &'s Scene, placement: Placement) -> Result<World<'s>, WorldError> {
        let mut tracer = Tracer::with_placement(placement)?;
        let mut mesh_ids: Vec<Option<MeshId>> = vec![None; scene.meshes.len()];
        let mut prim_mesh = Vec::with_capacity(scene.prims.len());
        for prim in &scene.prims {
            let mesh = &scene.meshes[prim.mesh];
            let deforming = prim
                .deformation
                .as_ref()
                .is_some_and(|d| !d.points.is_constant());
            let id = match (deforming, mesh_ids[prim.mesh]) {
                // a static mesh's BLAS is shared by every prim that uses it
                (false, Some(id)) => id,
                _ => {
                    let points = prim
                        .deformation
                        .as_ref()
                        .map_or(mesh.points.clone(), |d| d.points.values()[0].0.clone());
                    let id = tracer.add_mesh(&points, &mesh.triangles, deforming)?;
                    if !deforming {
                        mesh_ids[prim.mesh] = Some(id);
                    }
                    id
                }
            };
            tracer.add_instance(id, Mat4::IDENTITY)?;
            prim_mesh.push(id);
        }
        let mut bsdfs: Vec<Bsdf> = scene.materials.iter().map(bsdf_of).collect();
        bsdfs.push(bsdf_of(&Material::fallback()));
        let mut textures = Vec::with_capacity(bsdfs.len());
        for m in &scene.materials {
            textures.push(match m {
                Material::PreviewSurface {
                    path,
                    diffuse_texture: Some(t),
                    ..
                } => {
                    Some(Texture::load(t).map_err(|e| {
                        input_error(scene, path, "inputs:diffuseColor (texture)", e)
                    })?)
                }
                _ => None,
            });
        }
        textures.push(None);
        let dome = &scene.dome;
        let env = match &dome.texture {
            Some(path) => EnvMap::load(
                path,
                dome.color,
                dome.intensity as f32,
                dome.exposure as f32,
            )
            .map_err(|e| input_error(scene, &dome.path, "inputs:texture:file", e))?,
            None => EnvMap::constant(dome.radiance_scale()),
        };
        let xforms = scene
            .prims
            .iter()
            .map(|_| PrimXform {
                world_from_object: Mat4::IDENTITY,
                normal_matrix: Mat3::IDENTITY,
            })
            .collect();
        let points = scene
            .prims
            .iter()
            .map(|p| scene.meshes[p.mesh].points.clone())
            .collect();
        Ok(World {
            scene,
            tracer,
            bsdfs,
            textures,
            env,
            prim_mesh,
            xforms,
            points,
            frame: None,
        })
    }

    /// Brings the world to `frame`: only prims in `changes` (everything on the
    /// initial frame) get new transforms or points; then one commit, which
    /// does nothing when nothing changed.
    pub fn set_frame(
        &mut self,
        frame: FrameScene,
        changes: &ChangeSet,
    ) -> Result<CommitStats, WorldError> {
        let all: Vec<usize>;
        let (moved, deformed): (&[usize], &[usize]) = if changes.initial {
            all = (0..self.scene.prims.len()).collect();
            (&all, &all)
        } else {
            (&changes.transforms, &changes.points)
        };
        for &id in moved {
            let m = frame.prims[id].world_from_object.as_mat4();
            self.tracer.set_transform(InstanceId(id as u32), m);
            self.xforms[id] = PrimXform {
                world_from_object: m,
                normal_matrix: Mat3::from_mat4(m).inverse().transpose(),
            };
        }
        for &id in deformed {
            if let Some(points) = &frame.prims[id].points {
                if !self.scene.prims[id].is_static() {
                    self.tracer.update_mesh_points(self.prim_mesh[id], points)?;
                }
                self.points[id] = points.clone();
            }
        }
        self.env
            .set_world_from_light(frame.dome.world_from_light.as_mat3());
        self.frame = Some(frame);
        Ok(self.tracer.commit()?)
    }

    pub fn tracer(&self) -> &Tracer {
        &self.tracer
    }

    /// The tracer, to start or take its log ([`Tracer::start_log`]).
    pub fn tracer_mut(&mut self) -> &mut Tracer {
        &mut self.tracer
    }

    pub fn occluded(&self, ray: &Ray) -> bool {
        self.tracer.occluded1(ray)
    }

    /// The closest surface along a ray.
    pub fn intersect(&self, ray: &Ray) -> Option<Surface> {
        self.tracer
            .intersect1(ray)
            .map(|hit| self.surface(&hit, ray))
    }

    /// [`Self::intersect`] of each of `rays` into `out` (same length), the
    /// rays traced as packets.
    pub fn intersect_many(&self, rays: &[Ray], out: &mut [Option<Surface>]) {
        assert_eq!(rays.len(), out.len(), "intersect_many: lengths differ");
        const CHUNK: usize = 16;
        let mut hits = [None; CHUNK];
        for (rc, oc) in rays.chunks(CHUNK).zip(out.chunks_mut(CHUNK)) {
            let hits = &mut hits[..rc.len()];
            self.tracer.intersect(rc, hits);
            for ((o, h), r) in oc.iter_mut().zip(hits.iter()).zip(rc) {
                *o = h.map(|hit| self.surface(&hit, r));
            }
        }
    }

    /// World position of a prim's local vertex `i` at the current frame.
    fn vertex(&self, prim: usize, i: u32) -> Vec3 {
        self.xforms[prim]
            .world_from_object
            .transform_point3(self.points[prim][i as usize])
    }

    /// The shading point of a hit.
    pub fn surface(&self, hit: &Hit, ray: &Ray) -> Surface {
        let prim = hit.instance as usize;
        let scene_prim = &self.scene.prims[prim];
        let mesh = &self.scene.meshes[scene_prim.mesh];
        let tri = hit.triangle as usize;
        let [i0, i1, i2] = mesh.triangles[tri];
        let (p0, p1, p2) = (
            self.vertex(prim, i0),
            self.vertex(prim, i1),
            self.vertex(prim, i2),
        );
        let b = Vec3::new(1.0 - hit.u - hit.v, hit.u, hit.v);
        let p = p0 * b.x + p1 * b.y + p2 * b.z;
        let mut ng = (p1 - p0).cross(p2 - p0).normalize_or_zero();
        if ng == Vec3::ZERO {
            ng = -ray.dir.normalize_or_zero();
        }
        let toward_origin = ng.dot(ray.dir) <= 0.0;
        if !toward_origin {
            ng = -ng;
        }
        let ns = match &mesh.normals {
            Some(n) if !self.is_deforming(prim) => {
                let local = n[3 * tri] * b.x + n[3 * tri + 1] * b.y + n[3 * tri + 2] * b.z;
                let world = (self.xforms[prim].normal_matrix * local).normalize_or_zero();
                match world.dot(ng) {
                    d if d > 0.0 => world,
                    d if d < 0.0 => -world,
                    _ => ng,
                }
            }
            _ => ng,
        };
        let uv = mesh
            .uvs
            .as_ref()
            .map(|uv| uv[3 * tri] * b.x + uv[3 * tri + 1] * b.y + uv[3 * tri + 2] * b.z);
        let magnitude = p0.abs().max(p1.abs()).max(p2.abs()).max_element();
        Surface {
            p,
            ng,
            ns,
            uv,
            prim: hit.instance,
            triangle: hit.triangle,
            material: scene_prim.material_of(tri).unwrap_or(self.bsdfs.len() - 1),
            t: hit.t,
            eps: 2e-5 * magnitude.max(f32::MIN_POSITIVE),
        }
    }

    /// Deforming meshes' authored normals go stale as they deform: shade them with geometric normals.
    fn is_deforming(&self, prim: usize) -> bool {
        self.scene.prims[prim]
            .deformation
            .as_ref()
            .is_some_and(|d| !d.points.is_constant())
    }

    /// The texture factor of a surface (1 where the material has no texture).
    pub fn texture(&self, s: &Surface) -> Vec3 {
        match (&self.textures[s.material], s.uv) {
            (Some(t), Some(uv)) => t.eval(uv),
            (Some(t), None) => t.eval(Vec2::ZERO),
            _ => Vec3::ONE,
        }
    }
}
