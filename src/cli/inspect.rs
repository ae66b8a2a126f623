//! `fresco inspect SHOT`: what a shot holds and how it moves, frame by frame.
//!
//! The per-frame parts (motion, change sets) are computed while they are
//! written, one frame at a time, so a long frame list streams out in constant
//! memory.

use std::io::Write;

use serde::{Serialize, Serializer};

use super::frames::FrameList;
use crate::scene::xform::motion_at;
use crate::scene::{ChangeTracker, Material, Scene};

#[derive(Serialize)]
pub struct Report<'a> {
    pub source: String,
    pub stage: crate::scene::StageInfo,
    pub frames: (i64, i64),
    pub camera: CameraReport,
    /// The stage's UsdRenderSettings (null: none).
    pub render_settings: Option<crate::scene::RenderSettings>,
    pub dome: DomeReport,
    pub materials: Vec<MaterialReport>,
    pub prims: Vec<PrimReport<'a>>,
    pub frame_changes: ChangesPerFrame<'a>,
}

#[derive(Serialize)]
pub struct CameraReport {
    pub path: String,
    pub focal_length: f64,
    pub horizontal_aperture: f64,
    pub vertical_aperture: f64,
    pub clipping_range: (f64, f64),
    pub animated: bool,
}

#[derive(Serialize)]
pub struct DomeReport {
    pub path: String,
    pub texture: Option<String>,
    pub intensity: f64,
    pub exposure: f64,
    pub color: [f32; 3],
    pub animated: bool,
}

#[derive(Serialize)]
pub struct MaterialReport {
    pub path: String,
    pub kind: String,
    pub summary: String,
}

#[derive(Serialize)]
pub struct PrimReport<'a> {
    pub id: usize,
    pub path: String,
    pub mesh: usize,
    pub points: usize,
    pub triangles: usize,
    pub materials: Vec<String>,
    pub animated: bool,
    pub deforming: bool,
    /// Per frame (animated prims only): origin velocity (units/s) and angular velocity (rad/s).
    pub motion: MotionPerFrame<'a>,
}

/// A prim's motion at each frame of a list, evaluated as it is read.
pub struct MotionPerFrame<'a> {
    scene: &'a Scene,
    prim: usize,
    frames: &'a FrameList,
}

impl MotionPerFrame<'_> {
    pub fn iter(&self) -> impl Iterator<Item = FrameMotion> + '_ {
        let prim = &self.scene.prims[self.prim];
        let spc = self.scene.stage.seconds_per_code();
        let frames = (!prim.is_static()).then(|| self.frames.iter());
        frames.into_iter().flatten().map(move |frame| {
            let m = motion_at(&prim.xform, frame as f64, spc);
            FrameMotion {
                frame,
                origin: m.origin.to_array(),
                linear: m.linear.to_array(),
                angular: m.angular.to_array(),
            }
        })
    }
}

impl Serialize for MotionPerFrame<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.iter())
    }
}

/// The change set of each frame of a list against the one before it in the
/// list, evaluated as it is read.
pub struct ChangesPerFrame<'a> {
    scene: &'a Scene,
    frames: &'a FrameList,
}

impl ChangesPerFrame<'_> {
    pub fn iter(&self) -> impl Iterator<Item = FrameChanges> + '_ {
        let mut tracker = ChangeTracker::new();
        self.frames.iter().map(move |frame| FrameChanges {
            frame,
            changes: tracker.observe(self.scene, &self.scene.at(frame as f64)),
        })
    }
}

impl Serialize for ChangesPerFrame<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.iter())
    }
}

#[derive(Serialize)]
pub struct FrameMotion {
    pub frame: i64,
    pub origin: [f64; 3],
    pub linear: [f64; 3],
    pub angular: [f64; 3],
}

#[derive(Serialize)]
pub struct FrameChanges {
    pub frame: i64,
    pub changes: crate::scene::ChangeSet,
}

fn material_summary(m: &Material) -> (String, String) {
    match m {
        Material::PreviewSurface { diffuse_color: c, diffuse_texture, roughness, metallic, .. } => {
            let tex = diffuse_texture.as_ref().map_or(String::new(), |t| format!(" x texture {}", t.file.display()));
            (
                "previewSurface".into(),
                format!(
                    "diffuseColor ({:.3}, {:.3}, {:.3}){tex}, roughness {roughness}, metallic {metallic}",
                    c.x, c.y, c.z
                ),
            )
        }
        Material::Phong { diffuse: d, specular: s, exponent, .. } => (
            "phong".into(),
            format!("diffuse ({:.3}, {:.3}, {:.3}), specular ({:.3}, {:.3}, {:.3}), exponent {exponent}", d.x, d.y, d.z, s.x, s.y, s.z),
        ),
    }
}

pub fn report<'a>(scene: &'a Scene, frames: &'a FrameList) -> Report<'a> {
    let prims = scene
        .prims
        .iter()
        .enumerate()
        .map(|(id, p)| {
            let mesh = &scene.meshes[p.mesh];
            PrimReport {
                id,
                path: p.path.clone(),
                mesh: p.mesh,
                points: mesh.points.len(),
                triangles: mesh.triangles.len(),
                materials: p
                    .materials
                    .iter()
                    .map(|&m| scene.materials[m].path().to_string())
                    .collect(),
                animated: !p.is_static(),
                deforming: p
                    .deformation
                    .as_ref()
                    .is_some_and(|d| !d.points.is_constant()),
                motion: MotionPerFrame {
                    scene,
                    prim: id,
                    frames,
                },
            }
        })
        .collect();
    let cam = &scene.camera;
    Report {
        source: scene.source.display().to_string(),
        stage: scene.stage,
        frames: scene.frame_range(),
        camera: CameraReport {
            path: cam.path.clone(),
            focal_length: cam.focal_length.eval(scene.stage.start_time_code),
            horizontal_aperture: cam.horizontal_aperture,
            vertical_aperture: cam.vertical_aperture,
            clipping_range: cam.clipping_range,
            animated: !(cam.xform.is_constant() && cam.focal_length.is_constant()),
        },
        render_settings: scene.render_settings.clone(),
        dome: DomeReport {
            path: scene.dome.path.clone(),
            texture: scene.dome.texture.as_ref().map(|t| t.display().to_string()),
            intensity: scene.dome.intensity,
            exposure: scene.dome.exposure,
            color: scene.dome.color.to_array(),
            animated: !scene.dome.xform.is_constant(),
        },
        materials: scene
            .materials
            .iter()
            .map(|m| {
                let (kind, summary) = material_summary(m);
                MaterialReport {
                    path: m.path().to_string(),
                    kind,
                    summary,
                }
            })
            .collect(),
        prims,
        frame_changes: ChangesPerFrame { scene, frames },
    }
}

fn v3(v: &[f64; 3]) -> String {
    format!("({:.4}, {:.4}, {:.4})", v[0], v[1], v[2])
}

pub fn print_human(r: &Report, out: &mut impl Write) -> std::io::Result<()> {
    let s = &r.stage;
    writeln!(out, "shot {}", r.source)?;
    writeln!(
        out,
        "  frames {}-{} at {} fps, {} time codes/s, upAxis {:?}, {} m/unit",
        r.frames.0,
        r.frames.1,
        s.frames_per_second,
        s.time_codes_per_second,
        s.up_axis,
        s.meters_per_unit
    )?;
    let c = &r.camera;
    writeln!(
        out,
        "camera {}  focal {} aperture {} x {} clip {}-{}{}",
        c.path,
        c.focal_length,
        c.horizontal_aperture,
        c.vertical_aperture,
        c.clipping_range.0,
        c.clipping_range.1,
        if c.animated { "  (animated)" } else { "" }
    )?;
    if let Some(s) = &r.render_settings {
        writeln!(
            out,
            "render settings {}  resolution {}x{}  pixel aspect ratio {}",
            s.path, s.resolution.0, s.resolution.1, s.pixel_aspect_ratio
        )?;
    }
    let d = &r.dome;
    writeln!(
        out,
        "dome {}  texture {}  intensity {} exposure {} color ({}, {}, {}){}",
        d.path,
        d.texture.as_deref().unwrap_or("none (constant)"),
        d.intensity,
        d.exposure,
        d.color[0],
        d.color[1],
        d.color[2],
        if d.animated { "  (animated)" } else { "" }
    )?;
    writeln!(out, "materials ({})", r.materials.len())?;
    for m in &r.materials {
        writeln!(out, "  {}  {}: {}", m.path, m.kind, m.summary)?;
    }
    writeln!(out, "prims ({})", r.prims.len())?;
    for p in &r.prims {
        let kind = match (p.animated, p.deforming) {
            (_, true) => "deforming",
            (true, false) => "animated",
            _ => "static",
        };
        writeln!(
            out,
            "  {:>3} {}  mesh {} ({} points, {} triangles)  materials [{}]  {kind}",
            p.id,
            p.path,
            p.mesh,
            p.points,
            p.triangles,
            p.materials.join(", ")
        )?;
        for m in p.motion.iter() {
            writeln!(
                out,
                "        frame {:>4}: v {} units/s  omega {} rad/s",
                m.frame,
                v3(&m.linear),
                v3(&m.angular)
            )?;
        }
    }
    writeln!(out, "changes per frame")?;
    for f in r.frame_changes.iter() {
        let c = &f.changes;
        if c.initial {
            writeln!(out, "  frame {:>4}: initial", f.frame)?;
        } else if c.is_empty() {
            writeln!(out, "  frame {:>4}: nothing changed", f.frame)?;
        } else {
            writeln!(
                out,
                "  frame {:>4}: transforms {:?} points {:?}{}{}",
                f.frame,
                c.transforms,
                c.points,
                if c.camera { " camera" } else { "" },
                if c.dome { " dome" } else { "" }
            )?;
        }
    }
    Ok(())
}
