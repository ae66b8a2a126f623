//! The in-memory scene: plain data, arrays of prims addressed by integer ids,
//! time samples as sorted `(t, value)` pairs. [`Scene::at`] evaluates a frame
//! (world transforms, camera, dome, per-prim rigid motion) and
//! [`ChangeTracker`] says what changed since the previously evaluated frame,
//! Hydra-style, so that downstream stages touch only what moved.
//!
//! Owns: the data model, interpolation, motion, change tracking. Does not own:
//! file formats (see [`import`]), material models (see `material`) or tracing.

pub mod error;
pub mod frame;
pub mod import;
pub mod samples;
pub mod xform;

use std::path::PathBuf;
use std::sync::Arc;

use glam::{Vec2, Vec3};

pub use error::SceneError;
pub use frame::{CameraState, ChangeSet, ChangeTracker, DomeState, FrameScene, PrimState};
pub use samples::{Interpolate, TimeSamples};
pub use xform::{RigidMotion, Xform};

/// Index of a prim in [`Scene::prims`].
pub type PrimId = usize;
/// Index of a mesh in [`Scene::meshes`].
pub type MeshId = usize;
/// Index of a material in [`Scene::materials`].
pub type MaterialId = usize;

/// A whole shot.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The file the scene was loaded from (the USD layer, or the scene JSON).
    pub source: PathBuf,
    pub stage: StageInfo,
    pub meshes: Vec<Mesh>,
    pub materials: Vec<Material>,
    pub prims: Vec<Prim>,
    pub camera: Camera,
    pub dome: DomeLight,
    /// The stage's UsdRenderSettings: the default resolution, and the camera
    /// the exporter picked when no other was asked for.
    pub render_settings: Option<RenderSettings>,
    /// What the exporter warned about (each already printed on stderr);
    /// the shot summary lists them.
    pub warnings: Vec<SceneWarning>,
}

/// One warning of the USD export: what the stage holds that is not rendered
/// as authored (an unsupported light, an open shutter, a clamped value).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SceneWarning {
    pub prim: String,
    pub field: String,
    pub message: String,
}

/// The largest width or height of an image (`--res`, a render settings' `resolution`).
pub const MAX_RESOLUTION: usize = 1 << 15;

/// A UsdRenderSettings prim: what a render without `--res` uses.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RenderSettings {
    pub path: String,
    pub resolution: (usize, usize),
    /// Pixel width over pixel height.
    pub pixel_aspect_ratio: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum UpAxis {
    Y,
    Z,
}

/// Stage metadata. A frame number is a USD time code.
#[derive(Clone, Copy, Debug, serde::Serialize)]
#[serde(rename_all = "camelCase")]
pub struct StageInfo {
    pub time_codes_per_second: f64,
    pub frames_per_second: f64,
    pub start_time_code: f64,
    pub end_time_code: f64,
    pub up_axis: UpAxis,
    pub meters_per_unit: f64,
}

impl StageInfo {
    /// Seconds per time code, for velocities in units per second.
    pub fn seconds_per_code(&self) -> f64 {
        1.0 / self.time_codes_per_second
    }
}

/// Triangulated topology and rest geometry, in the prim's local space.
#[derive(Clone, Debug)]
pub struct Mesh {
    pub points: Arc<Vec<Vec3>>,
    pub triangles: Vec<[u32; 3]>,
    /// Per triangle corner (3 per triangle); `None`: faceted.
    pub normals: Option<Vec<Vec3>>,
    /// Per triangle corner (3 per triangle), USD `st` (v up).
    pub uvs: Option<Vec<Vec2>>,
}

/// A texture on a material input.
#[derive(Clone, Debug, PartialEq)]
pub struct TextureRef {
    pub file: PathBuf,
    pub wrap_s: String,
    pub wrap_t: String,
    pub scale: [f32; 4],
    pub bias: [f32; 4],
}

/// Material parameters as authored; the `material` module maps them to BRDFs.
#[derive(Clone, Debug, PartialEq)]
pub enum Material {
    PreviewSurface {
        path: String,
        diffuse_color: Vec3,
        diffuse_texture: Option<TextureRef>,
        roughness: f32,
        metallic: f32,
        specular_color: Vec3,
        use_specular_workflow: bool,
    },
    Phong {
        path: String,
        diffuse: Vec3,
        specular: Vec3,
        exponent: f32,
    },
}

impl Material {
    pub fn path(&self) -> &str {
        match self {
            Material::PreviewSurface { path, .. } | Material::Phong { path, .. } => path,
        }
    }

    /// The material of unbound prims: UsdPreviewSurface's fallback (grey 0.18 Lambert).
    pub fn fallback() -> Material {
        Material::PreviewSurface {
            path: "<fallback>".into(),
            diffuse_color: Vec3::splat(0.18),
            diffuse_texture: None,
            roughness: 0.5,
            metallic: 0.0,
            specular_color: Vec3::ZERO,
            use_specular_workflow: false,
        }
    }
}

/// Time-sampled local points of a deforming mesh.
#[derive(Clone, Debug)]
pub struct Deformation {
    pub points: TimeSamples<PointSample>,
    /// Authored `velocities` (local units per second), one array per points sample.
    pub velocities: Option<Vec<Arc<Vec<Vec3>>>>,
}

/// One sample of a deforming mesh's points. Interpolates linearly.
#[derive(Clone, Debug, PartialEq)]
pub struct PointSample(pub Arc<Vec<Vec3>>);

impl Interpolate for PointSample {
    fn interpolate(a: &Self, b: &Self, alpha: f64) -> Self {
        let t = alpha as f32;
        PointSample(Arc::new(
            a.0.iter()
                .zip(b.0.iter())
                .map(|(p, q)| p.lerp(*q, t))
                .collect(),
        ))
    }
}

/// A renderable mesh prim.
#[derive(Clone, Debug)]
pub struct Prim {
    pub path: String,
    pub mesh: MeshId,
    /// Material by slot; slot 0 is the prim's own binding.
    pub materials: Vec<MaterialId>,
    /// Slot per triangle (GeomSubsets); `None`: slot 0 everywhere.
    pub triangle_materials: Option<Vec<u32>>,
    pub double_sided: bool,
    pub xform: TimeSamples<Xform>,
    pub deformation: Option<Deformation>,
}

impl Prim {
    /// True when neither the transform nor the points ever change.
    pub fn is_static(&self) -> bool {
        self.xform.is_constant()
            && self
                .deformation
                .as_ref()
                .is_none_or(|d| d.points.is_constant())
    }

    /// The material of a triangle (the scene's fallback is `None`).
    pub fn material_of(&self, triangle: usize) -> Option<MaterialId> {
        let slot = self
            .triangle_materials
            .as_ref()
            .map_or(0, |t| t[triangle] as usize);
        self.materials.get(slot).copied()
    }
}

/// A perspective camera (USD units: focal length and apertures in the same unit).
#[derive(Clone, Debug)]
pub struct Camera {
    pub path: String,
    pub xform: TimeSamples<Xform>,
    pub focal_length: TimeSamples<f64>,
    pub horizontal_aperture: f64,
    pub vertical_aperture: f64,
    pub horizontal_aperture_offset: f64,
    pub vertical_aperture_offset: f64,
    pub clipping_range: (f64, f64),
    /// Pixel width over pixel height (the render settings'; 1 without them).
    pub pixel_aspect_ratio: f64,
}

/// The dome light: a lat-long texture (USD convention) or a constant colour.
#[derive(Clone, Debug)]
pub struct DomeLight {
    pub path: String,
    pub texture: Option<PathBuf>,
    pub intensity: f64,
    pub exposure: f64,
    pub color: Vec3,
    pub xform: TimeSamples<Xform>,
}

impl DomeLight {
    /// texture x color x intensity x 2^exposure: the factor applied to texels.
    pub fn radiance_scale(&self) -> Vec3 {
        self.color * (self.intensity * self.exposure.exp2()) as f32
    }
}

impl Scene {
    /// Loads a shot: a `.usd/.usda/.usdc/.usdz` stage (exported on the fly
    /// through usd-core) or a scene JSON.
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Scene, SceneError> {
        import::load(path.as_ref())
    }

    /// Integer frames of the stage's range.
    pub fn frame_range(&self) -> (i64, i64) {
        (
            self.stage.start_time_code.ceil() as i64,
            self.stage.end_time_code.floor() as i64,
        )
    }

    pub fn prim_by_path(&self, path: &str) -> Option<PrimId> {
        self.prims.iter().position(|p| p.path == path)
    }

    pub fn material(&self, id: Option<MaterialId>) -> std::borrow::Cow<'_, Material> {
        match id {
            Some(i) => std::borrow::Cow::Borrowed(&self.materials[i]),
            None => std::borrow::Cow::Owned(Material::fallback()),
        }
    }
}
