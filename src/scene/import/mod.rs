//! Scene import: the scene JSON (`schemas/scene.schema.json`) with its binary
//! sidecar, and USD stages through the usd-core exporter.
//!
//! Every error names the file, the prim path and the field. Checks that the
//! schema cannot express live here: references resolve, indices are in range,
//! sample times increase, every number is finite, files exist.

pub mod export_folder;
pub mod json;
pub mod usd;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::{DMat4, Vec2, Vec3};
use serde_json::Value;

use super::samples::{Interpolate, SamplesError, TimeSamples};
use super::xform::Xform;
use super::{
    Camera, Deformation, DomeLight, Material, Mesh, PointSample, Prim, RenderSettings, Scene,
    SceneError, SceneWarning, StageInfo, TextureRef, UpAxis, MAX_RESOLUTION,
};
use json::{MaterialFile, ScalarSamplesFile, SceneFile, View, XformSamplesFile};

/// Loads a USD stage (exported on the fly) or a scene JSON.
pub fn load(path: &Path) -> Result<Scene, SceneError> {
    if usd::is_usd(path) {
        let dir = export_folder::ExportFolder::create().map_err(|e| SceneError::Io {
            file: std::env::temp_dir(),
            source: e,
        })?;
        let json = usd::export(path, dir.path())?;
        let mut scene = load_json(&json, path)?;
        scene.source = path.to_path_buf();
        Ok(scene)
    } else {
        load_json(path, path)
    }
}

/// Loads a scene JSON; errors name `shown` (the USD layer when exported).
pub fn load_json(path: &Path, shown: &Path) -> Result<Scene, SceneError> {
    let text = std::fs::read_to_string(path).map_err(|e| SceneError::Io {
        file: shown.to_path_buf(),
        source: e,
    })?;
    let value: Value = serde_json::from_str(&text).map_err(|e| SceneError::Json {
        file: shown.to_path_buf(),
        line: e.line(),
        column: e.column(),
        message: e.to_string(),
    })?;
    let file: SceneFile =
        serde_path_to_error::deserialize(&value).map_err(|e| schema_error(shown, &value, e))?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let geometry_path = dir.join(&file.geometry);
    let bytes = std::fs::read(&geometry_path).map_err(|e| SceneError::Io {
        file: geometry_path.clone(),
        source: e,
    })?;
    Builder {
        file: shown,
        dir,
        geometry: &bytes,
    }
    .scene(file)
}

/// A serde error, with the JSON path turned into a prim path and a field.
fn schema_error(
    file: &Path,
    value: &Value,
    e: serde_path_to_error::Error<serde_json::Error>,
) -> SceneError {
    let segments: Vec<String> = e.path().iter().map(|s| s.to_string()).collect();
    let mut message = e.inner().to_string();
    // serde words a missing field at the object that lacks it
    let mut field_segments = segments.clone();
    if let Some(rest) = message.strip_prefix("missing field `") {
        if let Some(name) = rest.split('`').next() {
            field_segments.push(name.to_string());
            message = format!("missing field `{name}`");
        }
    }
    let (prim, field) = prim_and_field(value, &field_segments);
    SceneError::invalid(file, &prim, &field, message)
}

/// `["prims", "[3]", "xform", "times"]` -> (the path of prim 3, "xform.times").
fn prim_and_field(value: &Value, segments: &[String]) -> (String, String) {
    let index = |s: &str| {
        s.trim_start_matches('[')
            .trim_end_matches(']')
            .parse::<usize>()
            .ok()
    };
    let named = |v: Option<&Value>| {
        v.and_then(|v| v.get("path"))
            .and_then(Value::as_str)
            .map(str::to_string)
    };
    match segments {
        [list, i, rest @ ..] if (list == "prims" || list == "materials") && index(i).is_some() => {
            let prim = named(
                value
                    .get(list.as_str())
                    .and_then(|l| l.get(index(i).unwrap())),
            )
            .unwrap_or_else(|| format!("{list}{i}"));
            (
                prim,
                if rest.is_empty() {
                    list.clone()
                } else {
                    rest.join(".")
                },
            )
        }
        [obj, rest @ ..]
            if (obj == "camera" || obj == "domeLight" || obj == "renderSettings")
                && !rest.is_empty() =>
        {
            (
                named(value.get(obj.as_str())).unwrap_or_else(|| format!("<{obj}>")),
                rest.join("."),
            )
        }
        _ => (
            "/".to_string(),
            if segments.is_empty() {
                ".".to_string()
            } else {
                segments.join(".")
            },
        ),
    }
}

/// Turns the serde image into the validated scene.
struct Builder<'a> {
    file: &'a Path,
    dir: &'a Path,
    geometry: &'a [u8],
}

impl Builder<'_> {
    fn err(&self, prim: &str, field: &str, message: impl Into<String>) -> SceneError {
        SceneError::invalid(self.file, prim, field, message)
    }

    fn scene(&self, f: SceneFile) -> Result<Scene, SceneError> {
        if f.format != "fresco.scene" {
            return Err(self.err(
                "/",
                "format",
                format!("expected \"fresco.scene\", found {:?}", f.format),
            ));
        }
        if f.version != 1 {
            return Err(self.err(
                "/",
                "version",
                format!("unsupported version {} (this build reads 1)", f.version),
            ));
        }
        let stage = self.stage(&f)?;
        let meshes = f
            .meshes
            .iter()
            .enumerate()
            .map(|(i, m)| self.mesh(i, m, &f))
            .collect::<Result<Vec<_>, _>>()?;
        let materials = f
            .materials
            .iter()
            .map(|m| self.material(m))
            .collect::<Result<Vec<_>, _>>()?;
        let mut seen = std::collections::HashSet::new();
        for m in &materials {
            if !seen.insert(m.path().to_string()) {
                return Err(self.err(m.path(), "path", "material defined twice"));
            }
        }
        let prims = f
            .prims
            .iter()
            .map(|p| self.prim(p, &meshes, &materials))
            .collect::<Result<Vec<_>, _>>()?;
        let render_settings = f
            .render_settings
            .as_ref()
            .map(|s| self.render_settings(s))
            .transpose()?;
        let mut camera = self.camera(&f.camera)?;
        if let Some(s) = &render_settings {
            camera.pixel_aspect_ratio = s.pixel_aspect_ratio;
        }
        let dome = self.dome(&f.dome_light)?;
        Ok(Scene {
            source: self.file.to_path_buf(),
            stage,
            meshes,
            materials,
            prims,
            camera,
            dome,
            render_settings,
            warnings: f
                .warnings
                .iter()
                .map(|w| SceneWarning {
                    prim: w.prim.clone(),
                    field: w.field.clone(),
                    message: w.message.clone(),
                })
                .collect(),
        })
    }

    /// The render settings' resolution and pixel aspect ratio, in the
    /// ranges `fresco render --res` accepts.
    fn render_settings(&self, s: &json::RenderSettingsFile) -> Result<RenderSettings, SceneError> {
        let path = s.path.as_str();
        let [w, h] = s.resolution;
        let in_range = |n: u64| (1..=MAX_RESOLUTION as u64).contains(&n);
        if !(in_range(w) && in_range(h)) {
            return Err(self.err(
                path,
                "resolution",
                format!("({w}, {h}): width and height must be in 1..{MAX_RESOLUTION}"),
            ));
        }
        let par = s.pixel_aspect_ratio;
        if !(par.is_finite() && par > 0.0) {
            return Err(self.err(
                path,
                "pixelAspectRatio",
                format!("must be positive and finite, got {par}"),
            ));
        }
        Ok(RenderSettings {
            path: path.to_string(),
            resolution: (w as usize, h as usize),
            pixel_aspect_ratio: par,
        })
    }

    fn stage(&self, f: &SceneFile) -> Result<StageInfo, SceneError> {
        let s = &f.stage;
        let positive = |v: f64, field: &str| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(self.err(
                    "/",
                    &format!("stage.{field}"),
                    format!("must be positive and finite, got {v}"),
                ))
            }
        };
        positive(s.time_codes_per_second, "timeCodesPerSecond")?;
        positive(s.frames_per_second, "framesPerSecond")?;
        positive(s.meters_per_unit, "metersPerUnit")?;
        if !(s.start_time_code.is_finite() && s.end_time_code.is_finite())
            || s.start_time_code > s.end_time_code
        {
            return Err(self.err(
                "/",
                "stage.endTimeCode",
                format!(
                    "range {}..{} is not a finite, ordered range",
                    s.start_time_code, s.end_time_code
                ),
            ));
        }
        Ok(StageInfo {
            time_codes_per_second: s.time_codes_per_second,
            frames_per_second: s.frames_per_second,
            start_time_code: s.start_time_code,
            end_time_code: s.end_time_code,
            up_axis: match s.up_axis {
                json::UpAxisFile::Y => UpAxis::Y,
                json::UpAxisFile::Z => UpAxis::Z,
            },
            meters_per_unit: s.meters_per_unit,
        })
    }

    /// `count` elements of `n` little-endian 4-byte words at a view, checked in bounds.
    fn words(&self, view: &View, n: usize, prim: &str, field: &str) -> Result<&[u8], SceneError> {
        let len = view.count.checked_mul(4 * n);
        let end = len.and_then(|l| view.offset.checked_add(l));
        match end {
            Some(end) if end <= self.geometry.len() => Ok(&self.geometry[view.offset..end]),
            _ => Err(self.err(
                prim,
                field,
                format!(
                    "view (offset {}, count {}) runs past the end of the {}-byte geometry file",
                    view.offset,
                    view.count,
                    self.geometry.len()
                ),
            )),
        }
    }

    fn floats(
        &self,
        view: &View,
        n: usize,
        prim: &str,
        field: &str,
    ) -> Result<Vec<f32>, SceneError> {
        let bytes = self.words(view, n, prim, field)?;
        let values: Vec<f32> = bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(self.err(
                prim,
                field,
                format!(
                    "non-finite value {} at element {}, component {}",
                    values[i],
                    i / n,
                    i % n
                ),
            ));
        }
        Ok(values)
    }

    fn vec3s(&self, view: &View, prim: &str, field: &str) -> Result<Vec<Vec3>, SceneError> {
        Ok(self
            .floats(view, 3, prim, field)?
            .chunks_exact(3)
            .map(Vec3::from_slice)
            .collect())
    }

    fn u32s(&self, view: &View, n: usize, prim: &str, field: &str) -> Result<Vec<u32>, SceneError> {
        let bytes = self.words(view, n, prim, field)?;
        Ok(bytes
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    }

    fn mesh(&self, index: usize, m: &json::MeshFile, f: &SceneFile) -> Result<Mesh, SceneError> {
        // meshes have no path of their own: name the first prim using it
        let owner = f
            .prims
            .iter()
            .find(|p| p.mesh == index)
            .map_or(format!("meshes[{index}]"), |p| p.path.clone());
        let points = self.vec3s(&m.points, &owner, "points")?;
        let flat = self.u32s(&m.triangles, 3, &owner, "faceVertexIndices")?;
        let triangles: Vec<[u32; 3]> = flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        if let Some((t, &i)) = triangles
            .iter()
            .enumerate()
            .flat_map(|(t, tri)| tri.iter().map(move |i| (t, i)))
            .find(|(_, &i)| i as usize >= points.len())
        {
            return Err(self.err(
                &owner,
                "faceVertexIndices",
                format!(
                    "triangle {t} uses point {i}, but the mesh has {} points",
                    points.len()
                ),
            ));
        }
        let corners = triangles.len() * 3;
        let normals = match &m.normals {
            Some(v) => {
                let n = self.vec3s(v, &owner, "normals")?;
                if n.len() != corners {
                    return Err(self.err(
                        &owner,
                        "normals",
                        format!("{} normals for {corners} triangle corners", n.len()),
                    ));
                }
                Some(n)
            }
            None => None,
        };
        let uvs = match &m.uvs {
            Some(v) => {
                let uv: Vec<Vec2> = self
                    .floats(v, 2, &owner, "primvars:st")?
                    .chunks_exact(2)
                    .map(Vec2::from_slice)
                    .collect();
                if uv.len() != corners {
                    return Err(self.err(
                        &owner,
                        "primvars:st",
                        format!("{} uvs for {corners} triangle corners", uv.len()),
                    ));
                }
                Some(uv)
            }
            None => None,
        };
        Ok(Mesh {
            points: Arc::new(points),
            triangles,
            normals,
            uvs,
        })
    }

    fn color(&self, c: [f64; 3], prim: &str, field: &str) -> Result<Vec3, SceneError> {
        if c.iter().any(|x| !x.is_finite()) {
            return Err(self.err(prim, field, format!("non-finite colour {c:?}")));
        }
        Ok(Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32))
    }

    fn unit(&self, v: f64, prim: &str, field: &str) -> Result<f32, SceneError> {
        if !(0.0..=1.0).contains(&v) {
            return Err(self.err(prim, field, format!("must be in [0, 1], got {v}")));
        }
        Ok(v as f32)
    }

    fn material(&self, m: &MaterialFile) -> Result<Material, SceneError> {
        let path = m.path();
        Ok(match m {
            MaterialFile::PreviewSurface {
                diffuse_color,
                diffuse_texture,
                roughness,
                metallic,
                specular_color,
                use_specular_workflow,
                ..
            } => Material::PreviewSurface {
                path: path.to_string(),
                diffuse_color: self.color(*diffuse_color, path, "inputs:diffuseColor")?,
                diffuse_texture: match diffuse_texture {
                    Some(t) => Some(self.texture(t, path)?),
                    None => None,
                },
                roughness: self.unit(*roughness, path, "inputs:roughness")?,
                metallic: self.unit(*metallic, path, "inputs:metallic")?,
                specular_color: self.color(*specular_color, path, "inputs:specularColor")?,
                use_specular_workflow: *use_specular_workflow,
            },
            MaterialFile::Phong {
                diffuse,
                specular,
                exponent,
                ..
            } => {
                if !(exponent.is_finite() && *exponent >= 0.0) {
                    return Err(self.err(
                        path,
                        "exponent",
                        format!("must be finite and >= 0, got {exponent}"),
                    ));
                }
                Material::Phong {
                    path: path.to_string(),
                    diffuse: self.color(*diffuse, path, "diffuse")?,
                    specular: self.color(*specular, path, "specular")?,
                    exponent: *exponent as f32,
                }
            }
        })
    }

    fn existing_file(&self, file: &str, prim: &str, field: &str) -> Result<PathBuf, SceneError> {
        let p = self.dir.join(file);
        if !p.is_file() {
            return Err(self.err(prim, field, format!("file '{}' not found", p.display())));
        }
        Ok(p)
    }

    fn texture(&self, t: &json::TextureFile, material: &str) -> Result<TextureRef, SceneError> {
        let four =
            |v: Option<[f64; 4]>, default: f32, field: &str| -> Result<[f32; 4], SceneError> {
                let v = v.unwrap_or([default as f64; 4]);
                if v.iter().any(|x| !x.is_finite()) {
                    return Err(self.err(material, field, format!("non-finite value {v:?}")));
                }
                Ok(v.map(|x| x as f32))
            };
        Ok(TextureRef {
            file: self.existing_file(&t.file, material, "diffuseTexture.file")?,
            wrap_s: t.wrap_s.clone().unwrap_or_else(|| "useMetadata".into()),
            wrap_t: t.wrap_t.clone().unwrap_or_else(|| "useMetadata".into()),
            scale: four(t.scale, 1.0, "diffuseTexture.scale")?,
            bias: four(t.bias, 0.0, "diffuseTexture.bias")?,
        })
    }

    fn samples<T: Interpolate + PartialEq>(
        &self,
        times: &[f64],
        values: Vec<T>,
        prim: &str,
        field: &str,
    ) -> Result<TimeSamples<T>, SceneError> {
        TimeSamples::new(times.to_vec(), values)
            .map_err(|e: SamplesError| self.err(prim, field, e.to_string()))
    }

    fn xform(&self, x: &XformSamplesFile, prim: &str) -> Result<TimeSamples<Xform>, SceneError> {
        for (i, m) in x.matrices.iter().enumerate() {
            if let Some(j) = m.iter().position(|v| !v.is_finite()) {
                return Err(self.err(
                    prim,
                    "xform.matrices",
                    format!("non-finite entry {j} in matrix {i}"),
                ));
            }
            let det = DMat4::from_cols_array(m).determinant();
            if det == 0.0 || !det.is_finite() {
                return Err(self.err(prim, "xform.matrices", format!("matrix {i} is singular")));
            }
        }
        let values = x.matrices.iter().map(Xform::from_usd).collect();
        self.samples(&x.times, values, prim, "xform.times")
    }

    fn prim(
        &self,
        p: &json::PrimFile,
        meshes: &[Mesh],
        materials: &[Material],
    ) -> Result<Prim, SceneError> {
        let path = p.path.as_str();
        let mesh = meshes.get(p.mesh).ok_or_else(|| {
            self.err(
                path,
                "mesh",
                format!("mesh {} does not exist ({} meshes)", p.mesh, meshes.len()),
            )
        })?;
        let slots = p
            .materials
            .iter()
            .map(|m| {
                materials.iter().position(|x| x.path() == m).ok_or_else(|| {
                    self.err(path, "material:binding", format!("unknown material '{m}'"))
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let triangle_materials = match &p.triangle_materials {
            Some(v) => {
                let t = self.u32s(v, 1, path, "triangleMaterials")?;
                if t.len() != mesh.triangles.len() {
                    return Err(self.err(
                        path,
                        "triangleMaterials",
                        format!("{} slots for {} triangles", t.len(), mesh.triangles.len()),
                    ));
                }
                if let Some(s) = t.iter().find(|&&s| s as usize >= slots.len().max(1)) {
                    return Err(self.err(
                        path,
                        "triangleMaterials",
                        format!("slot {s} but {} materials", slots.len()),
                    ));
                }
                Some(t)
            }
            None => None,
        };
        let deformation = match &p.deformation {
            Some(d) => Some(self.deformation(d, mesh, path)?),
            None => None,
        };
        Ok(Prim {
            path: path.to_string(),
            mesh: p.mesh,
            materials: slots,
            triangle_materials,
            double_sided: p.double_sided,
            xform: self.xform(&p.xform, path)?,
            deformation,
        })
    }

    fn deformation(
        &self,
        d: &json::DeformationFile,
        mesh: &Mesh,
        prim: &str,
    ) -> Result<Deformation, SceneError> {
        let n = mesh.points.len();
        let read = |views: &[View], field: &str| -> Result<Vec<Arc<Vec<Vec3>>>, SceneError> {
            views
                .iter()
                .map(|v| {
                    let pts = self.vec3s(v, prim, field)?;
                    if pts.len() != n {
                        return Err(self.err(
                            prim,
                            field,
                            format!("{} values for a mesh of {n} points", pts.len()),
                        ));
                    }
                    Ok(Arc::new(pts))
                })
                .collect()
        };
        let points = read(&d.points, "points")?;
        let points = self.samples(
            &d.times,
            points.into_iter().map(PointSample).collect(),
            prim,
            "deformation.times",
        )?;
        let velocities = match &d.velocities {
            Some(v) => {
                if v.len() != d.times.len() {
                    return Err(self.err(
                        prim,
                        "velocities",
                        format!("{} samples for {} times", v.len(), d.times.len()),
                    ));
                }
                Some(read(v, "velocities")?)
            }
            None => None,
        };
        Ok(Deformation { points, velocities })
    }

    fn scalar(
        &self,
        s: &ScalarSamplesFile,
        prim: &str,
        field: &str,
    ) -> Result<TimeSamples<f64>, SceneError> {
        if let Some(v) = s.values.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
            return Err(self.err(prim, field, format!("must be positive and finite, got {v}")));
        }
        self.samples(&s.times, s.values.clone(), prim, field)
    }

    fn camera(&self, c: &json::CameraFile) -> Result<Camera, SceneError> {
        let path = c.path.as_str();
        if c.projection != "perspective" {
            return Err(self.err(
                path,
                "projection",
                format!("only perspective cameras, got {:?}", c.projection),
            ));
        }
        for (v, field) in [
            (c.horizontal_aperture, "horizontalAperture"),
            (c.vertical_aperture, "verticalAperture"),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(self.err(path, field, format!("must be positive and finite, got {v}")));
            }
        }
        let [near, far] = c.clipping_range;
        if !(near.is_finite() && far.is_finite() && near > 0.0 && far > near) {
            return Err(self.err(
                path,
                "clippingRange",
                format!("need 0 < near < far, got ({near}, {far})"),
            ));
        }
        Ok(Camera {
            path: path.to_string(),
            xform: self.xform(&c.xform, path)?,
            focal_length: self.scalar(&c.focal_length, path, "focalLength")?,
            horizontal_aperture: c.horizontal_aperture,
            vertical_aperture: c.vertical_aperture,
            horizontal_aperture_offset: c.horizontal_aperture_offset,
            vertical_aperture_offset: c.vertical_aperture_offset,
            clipping_range: (near, far),
            pixel_aspect_ratio: 1.0,
        })
    }

    fn dome(&self, d: &json::DomeFile) -> Result<DomeLight, SceneError> {
        let path = d.path.as_str();
        if !(d.intensity.is_finite() && d.intensity >= 0.0) {
            return Err(self.err(
                path,
                "inputs:intensity",
                format!("must be finite and >= 0, got {}", d.intensity),
            ));
        }
        if !d.exposure.is_finite() {
            return Err(self.err(
                path,
                "inputs:exposure",
                format!("must be finite, got {}", d.exposure),
            ));
        }
        let texture = match &d.texture {
            Some(t) => Some(self.existing_file(t, path, "inputs:texture:file")?),
            None => None,
        };
        Ok(DomeLight {
            path: path.to_string(),
            texture,
            intensity: d.intensity,
            exposure: d.exposure,
            color: self.color(d.color, path, "inputs:color")?,
            xform: self.xform(&d.xform, path)?,
        })
    }
}
