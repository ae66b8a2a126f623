//! The scene JSON as serde reads it: a one-to-one image of
//! `schemas/scene.schema.json` (unknown fields are refused, like the schema's
//! `additionalProperties: false`). Nothing here is validated beyond types; the
//! importer checks meaning and turns this into [`crate::scene::Scene`].

use serde::Deserialize;

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields, rename_all = "camelCase")]
pub struct SceneFile {
    pub format: String,
    pub version: u32,
    pub source: String,
    pub geometry: String,
    pub stage: StageFile,
    pub meshes: Vec<MeshFile>,
    pub materials: Vec<MaterialFile>,
    pub prims: Vec<PrimFile>,
    pub camera: CameraFile,
    pub dome_light: DomeFile,
    /// The stage's UsdRenderSettings (absent: none).
    #[serde(default)]
    pub render_settings: Option<RenderSettingsFile>,
    /// What the exporter warned about (already reported on its stderr).
    #[serde(default)]
    pub warnings: Vec<WarningFile>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields, rename_all = "camelCase")]
pub struct RenderSettingsFile {
    pub path: String,
    pub resolution: [u64; 2],
    pub pixel_aspect_ratio: f64,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct WarningFile {
    pub prim: String,
    pub field: String,
    pub message: String,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields, rename_all = "camelCase")]
pub struct StageFile {
    pub time_codes_per_second: f64,
    pub frames_per_second: f64,
    pub start_time_code: f64,
    pub end_time_code: f64,
    pub up_axis: UpAxisFile,
    pub meters_per_unit: f64,
}

#[derive(Deserialize, Debug, Clone, Copy)]
pub enum UpAxisFile {
    Y,
    Z,
}

#[derive(Deserialize, Debug, Clone, Copy)]
#[serde(deny_unknown_fields)]
pub struct View {
    pub offset: usize,
    pub count: usize,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct MeshFile {
    pub points: View,
    pub triangles: View,
    pub normals: Option<View>,
    pub uvs: Option<View>,
}

#[derive(Deserialize, Debug)]
#[serde(tag = "kind", deny_unknown_fields, rename_all = "camelCase")]
pub enum MaterialFile {
    #[serde(rename_all = "camelCase")]
    PreviewSurface {
        path: String,
        diffuse_color: [f64; 3],
        diffuse_texture: Option<TextureFile>,
        roughness: f64,
        metallic: f64,
        specular_color: [f64; 3],
        use_specular_workflow: bool,
    },
    Phong {
        path: String,
        diffuse: [f64; 3],
        specular: [f64; 3],
        exponent: f64,
    },
}

impl MaterialFile {
    pub fn path(&self) -> &str {
        match self {
            MaterialFile::PreviewSurface { path, .. } | MaterialFile::Phong { path, .. } => path,
        }
    }
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields, rename_all = "camelCase")]
pub struct TextureFile {
    pub file: String,
    pub wrap_s: Option<String>,
    pub wrap_t: Option<String>,
    pub scale: Option<[f64; 4]>,
    pub bias: Option<[f64; 4]>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields, rename_all = "camelCase")]
pub struct PrimFile {
    pub path: String,
    pub mesh: usize,
    pub materials: Vec<String>,
    pub triangle_materials: Option<View>,
    pub double_sided: bool,
    pub xform: XformSamplesFile,
    pub deformation: Option<DeformationFile>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct XformSamplesFile {
    pub times: Vec<f64>,
    pub matrices: Vec<[f64; 16]>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct ScalarSamplesFile {
    pub times: Vec<f64>,
    pub values: Vec<f64>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct DeformationFile {
    pub times: Vec<f64>,
    pub points: Vec<View>,
    pub velocities: Option<Vec<View>>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields, rename_all = "camelCase")]
pub struct CameraFile {
    pub path: String,
    pub xform: XformSamplesFile,
    pub focal_length: ScalarSamplesFile,
    pub horizontal_aperture: f64,
    pub vertical_aperture: f64,
    #[serde(default)]
    pub horizontal_aperture_offset: f64,
    #[serde(default)]
    pub vertical_aperture_offset: f64,
    pub clipping_range: [f64; 2],
    pub projection: String,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct DomeFile {
    pub path: String,
    pub texture: Option<String>,
    pub intensity: f64,
    pub exposure: f64,
    pub color: [f64; 3],
    pub xform: XformSamplesFile,
}
