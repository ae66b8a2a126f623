//! One frame of a shot as a Mitsuba 3 scene (XML + binary PLY meshes), for
//! cross-checking images in an independent renderer.
//!
//! Meshes are written in world space at the frame, unwelded (three vertices
//! per triangle, carrying our per-corner normals), so both renderers shade
//! exactly the same geometry. Materials follow the renderer's own mapping:
//! Lambert -> `diffuse`, Beckmann -> `roughconductor` (`material: none`, the
//! Fresnel term left out: use white metals for an exact match, since our
//! Schlick Fresnel with F0 = 1 is 1), mirror -> `conductor` (`none`), all
//! `twosided` like ours. The camera maps USD's -Z-forward, +X-right frame onto
//! Mitsuba's +Z-forward, +X-left one.

use std::io::Write;
use std::path::{Path, PathBuf};

use glam::{Mat3, Mat4, Vec3};
use quick_xml::Writer;

use fresco::material::Bsdf;
use fresco::output::{write_atomically, OutputError};
use fresco::scene::Scene;
use fresco::shading::bsdf_of;

/// What the Mitsuba scene should render.
#[derive(Clone, Debug)]
pub struct MitsubaOptions {
    pub width: usize,
    pub height: usize,
    pub spp: u32,
    /// `independent`, `stratified`, `multijitter`, ...
    pub sampler: String,
}

/// What was written.
#[derive(Clone, Debug, serde::Serialize)]
pub struct MitsubaExport {
    pub xml: PathBuf,
    /// Prims with a mirror material: Mitsuba's `direct` integrator does not
    /// follow mirror bounces, so their pixels are left out of comparisons.
    pub mirror_prims: Vec<usize>,
}

fn rgb(v: Vec3) -> String {
    format!("{} {} {}", v.x, v.y, v.z)
}

/// Mitsuba's `matrix value`: row-major, column-vector convention.
fn matrix(m: Mat4) -> String {
    m.transpose()
        .to_cols_array()
        .iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join(" ")
}

type Xml = Writer<Vec<u8>>;
type IoResult = std::io::Result<()>;

fn value(w: &mut Xml, tag: &str, name: &str, v: &str) -> IoResult {
    w.create_element(tag)
        .with_attribute(("name", name))
        .with_attribute(("value", v))
        .write_empty()?;
    Ok(())
}

fn transform(w: &mut Xml, m: Mat4) -> IoResult {
    w.create_element("transform")
        .with_attribute(("name", "to_world"))
        .write_inner_content(|w| {
            w.create_element("matrix")
                .with_attribute(("value", matrix(m).as_str()))
                .write_empty()?;
            Ok(())
        })?;
    Ok(())
}

fn bsdf(w: &mut Xml, b: &Bsdf) -> Result<(), String> {
    let inner = |w: &mut Xml| -> IoResult {
        match b {
            Bsdf::Lambert(l) => {
                w.create_element("bsdf")
                    .with_attribute(("type", "diffuse"))
                    .write_inner_content(|w| value(w, "rgb", "reflectance", &rgb(l.albedo())))?;
            }
            Bsdf::Beckmann(b) => {
                w.create_element("bsdf")
                    .with_attribute(("type", "roughconductor"))
                    .write_inner_content(|w| {
                        value(w, "string", "distribution", "beckmann")?;
                        value(w, "float", "alpha", &b.alpha().to_string())?;
                        value(w, "string", "material", "none")?;
                        value(w, "rgb", "specular_reflectance", &rgb(b.f0()))
                    })?;
            }
            Bsdf::Mirror(m) => {
                w.create_element("bsdf")
                    .with_attribute(("type", "conductor"))
                    .write_inner_content(|w| {
                        value(w, "string", "material", "none")?;
                        value(w, "rgb", "specular_reflectance", &rgb(m.tint()))
                    })?;
            }
            Bsdf::Phong(_) => unreachable!(),
        }
        Ok(())
    };
    if matches!(b, Bsdf::Phong(_)) {
        return Err("Phong materials have no Mitsuba 3 equivalent".into());
    }
    w.create_element("bsdf")
        .with_attribute(("type", "twosided"))
        .write_inner_content(inner)
        .map_err(|e| e.to_string())?;
    Ok(())
}

/// Binary little-endian PLY of world-space triangles with optional normals.
fn write_ply(path: &Path, positions: &[Vec3], normals: Option<&[Vec3]>) -> Result<(), OutputError> {
    write_atomically(path, |tmp| {
        let mut out = Vec::new();
        let n = positions.len();
        let mut header = format!("ply\nformat binary_little_endian 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\n");
        if normals.is_some() {
            header += "property float nx\nproperty float ny\nproperty float nz\n";
        }
        header += &format!(
            "element face {}\nproperty list uchar int vertex_indices\nend_header\n",
            n / 3
        );
        out.extend_from_slice(header.as_bytes());
        for i in 0..n {
            for c in positions[i].to_array() {
                out.extend_from_slice(&c.to_le_bytes());
            }
            if let Some(nm) = normals {
                for c in nm[i].to_array() {
                    out.extend_from_slice(&c.to_le_bytes());
                }
            }
        }
        for f in 0..n / 3 {
            out.push(3);
            for k in 0..3 {
                out.extend_from_slice(&((3 * f + k) as i32).to_le_bytes());
            }
        }
        std::fs::File::create(tmp)
            .and_then(|mut f| f.write_all(&out))
            .map_err(|e| e.to_string())
    })
}

/// Writes `dir/scene.xml` and `dir/meshes/*.ply` for time code `frame`.
pub fn write_scene(
    scene: &Scene,
    frame: i64,
    dir: &Path,
    opts: &MitsubaOptions,
) -> Result<MitsubaExport, OutputError> {
    let err = |message: String| OutputError::Write {
        path: dir.join("scene.xml"),
        message,
    };
    let state = scene.at(frame as f64);
    let mut shapes = Vec::new();
    let mut mirror_prims = Vec::new();
    for (id, prim) in scene.prims.iter().enumerate() {
        let mesh = &scene.meshes[prim.mesh];
        let m = state.prims[id].world_from_object.as_mat4();
        let normal_matrix = Mat3::from_mat4(m).inverse().transpose();
        let points = state.prims[id]
            .points
            .clone()
            .unwrap_or_else(|| mesh.points.clone());
        let deforming = prim
            .deformation
            .as_ref()
            .is_some_and(|d| !d.points.is_constant());
        // one PLY per material slot used by the prim
        let mut by_material: std::collections::BTreeMap<Option<usize>, Vec<usize>> =
            Default::default();
        for t in 0..mesh.triangles.len() {
            by_material.entry(prim.material_of(t)).or_default().push(t);
        }
        for (material, triangles) in by_material {
            let b = bsdf_of(&scene.material(material));
            if matches!(b, Bsdf::Mirror(_)) && !mirror_prims.contains(&id) {
                mirror_prims.push(id);
            }
            let mut positions = Vec::with_capacity(triangles.len() * 3);
            let mut normals = Vec::with_capacity(triangles.len() * 3);
            for &t in &triangles {
                for (k, &i) in mesh.triangles[t].iter().enumerate() {
                    positions.push(m.transform_point3(points[i as usize]));
                    if let (Some(n), false) = (&mesh.normals, deforming) {
                        normals.push((normal_matrix * n[3 * t + k]).normalize_or_zero());
                    }
                }
            }
            let file = dir.join("meshes").join(format!(
                "prim{id:04}_m{}.ply",
                material.map_or(-1, |m| m as i64)
            ));
            write_ply(
                &file,
                &positions,
                (!normals.is_empty()).then_some(normals.as_slice()),
            )?;
            shapes.push((file, b));
        }
    }
    let cam = &state.camera;
    let fov = 2.0
        * (0.5 * cam.horizontal_aperture / cam.focal_length)
            .atan()
            .to_degrees();
    let flip = Mat4::from_scale(Vec3::new(-1.0, 1.0, -1.0));
    let to_world = cam.world_from_camera.as_mat4() * flip;
    let mut w = Writer::new_with_indent(Vec::new(), b' ', 2);
    let body = |w: &mut Xml| -> Result<(), String> {
        let io = |e: std::io::Error| e.to_string();
        w.create_element("integrator")
            .with_attribute(("type", "direct"))
            .write_inner_content(|w| {
                value(w, "integer", "emitter_samples", "1")?;
                value(w, "integer", "bsdf_samples", "1")
            })
            .map_err(io)?;
        w.create_element("sensor")
            .with_attribute(("type", "perspective"))
            .write_inner_content(|w| {
                value(w, "float", "fov", &fov.to_string())?;
                value(w, "string", "fov_axis", "x")?;
                value(w, "float", "near_clip", &cam.clipping_range.0.to_string())?;
                value(w, "float", "far_clip", &cam.clipping_range.1.to_string())?;
                transform(w, to_world)?;
                w.create_element("sampler")
                    .with_attribute(("type", opts.sampler.as_str()))
                    .write_inner_content(|w| {
                        value(w, "integer", "sample_count", &opts.spp.to_string())
                    })?;
                w.create_element("film")
                    .with_attribute(("type", "hdrfilm"))
                    .write_inner_content(|w| {
                        value(w, "integer", "width", &opts.width.to_string())?;
                        value(w, "integer", "height", &opts.height.to_string())?;
                        value(w, "string", "pixel_format", "rgb")?;
                        w.create_element("rfilter")
                            .with_attribute(("type", "box"))
                            .write_empty()?;
                        Ok(())
                    })?;
                Ok(())
            })
            .map_err(io)?;
        let dome = &scene.dome;
        let scale = dome.radiance_scale();
        match &dome.texture {
            Some(tex) => {
                if scale.x != scale.y || scale.y != scale.z {
                    return Err(
                        "a tinted dome (non-grey color) has no Mitsuba envmap equivalent".into(),
                    );
                }
                let rot = Mat4::from_mat3(state.dome.world_from_light.as_mat3());
                w.create_element("emitter")
                    .with_attribute(("type", "envmap"))
                    .write_inner_content(|w| {
                        value(w, "string", "filename", &tex.display().to_string())?;
                        value(w, "float", "scale", &scale.x.to_string())?;
                        transform(w, rot)
                    })
                    .map_err(io)?;
            }
            None => {
                w.create_element("emitter")
                    .with_attribute(("type", "constant"))
                    .write_inner_content(|w| value(w, "rgb", "radiance", &rgb(scale)))
                    .map_err(io)?;
            }
        }
        for (file, b) in &shapes {
            let rel = file.strip_prefix(dir).unwrap_or(file).display().to_string();
            w.create_element("shape")
                .with_attribute(("type", "ply"))
                .write_inner_content(|w| {
                    value(w, "string", "filename", &rel)?;
                    bsdf(w, b).map_err(std::io::Error::other)
                })
                .map_err(io)?;
        }
        Ok(())
    };
    let mut failure = None;
    w.create_element("scene")
        .with_attribute(("version", "3.0.0"))
        .write_inner_content(|w| {
            body(w).map_err(|e| {
                failure = Some(e.clone());
                std::io::Error::other(e)
            })
        })
        .map_err(|e| err(failure.clone().unwrap_or(e.to_string())))?;
    let mut xml = w.into_inner();
    xml.push(b'\n');
    let path = dir.join("scene.xml");
    write_atomically(&path, |tmp| {
        std::fs::write(tmp, &xml).map_err(|e| e.to_string())
    })?;
    Ok(MitsubaExport {
        xml: path,
        mirror_prims,
    })
}
