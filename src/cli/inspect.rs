//! `fresco inspect SHOT`: what a shot holds and how it moves, frame by frame.

use serde::Serialize;

use crate::scene::{ChangeTracker, Material, Scene};

#[derive(Serialize)]
pub struct Report {
    pub source: String,
    pub stage: crate::scene::StageInfo,
    pub frames: (i64, i64),
    pub camera: CameraReport,
    pub dome: DomeReport,
    pub materials: Vec<MaterialReport>,
    pub prims: Vec<PrimReport>,
    pub frame_changes: Vec<FrameChanges>,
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
pub struct PrimReport {
    pub id: usize,
    pub path: String,
    pub mesh: usize,
    pub points: usize,
    pub triangles: usize,
    pub materials: Vec<String>,
    pub animated: bool,
    pub deforming: bool,
    /// Per frame (animated prims only): origin velocity (units/s) and angular velocity (rad/s).
    pub motion: Vec<FrameMotion>,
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

pub fn report(scene: &Scene, frames: &[i64]) -> Report {
    let evaluated: Vec<_> = frames.iter().map(|&f| (f, scene.at(f as f64))).collect();
    let mut tracker = ChangeTracker::new();
    let frame_changes = evaluated
        .iter()
        .map(|(f, fs)| FrameChanges {
            frame: *f,
            changes: tracker.observe(scene, fs),
        })
        .collect();
    let prims = scene
        .prims
        .iter()
        .enumerate()
        .map(|(id, p)| {
            let mesh = &scene.meshes[p.mesh];
            let animated = !p.is_static();
            let motion = if animated {
                evaluated
                    .iter()
                    .map(|(f, fs)| {
                        let m = fs.prims[id].motion;
                        FrameMotion {
                            frame: *f,
                            origin: m.origin.to_array(),
                            linear: m.linear.to_array(),
                            angular: m.angular.to_array(),
                        }
                    })
                    .collect()
            } else {
                Vec::new()
            };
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
                animated,
                deforming: p
                    .deformation
                    .as_ref()
                    .is_some_and(|d| !d.points.is_constant()),
                motion,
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
        frame_changes,
    }
}

fn v3(v: &[f64; 3]) -> String {
    format!("({:.4}, {:.4}, {:.4})", v[0], v[1], v[2])
}

pub fn print_human(r: &Report) {
    let s = &r.stage;
    println!("shot {}", r.source);
    println!(
        "  frames {}-{} at {} fps, {} time codes/s, upAxis {:?}, {} m/unit",
        r.frames.0,
        r.frames.1,
        s.frames_per_second,
        s.time_codes_per_second,
        s.up_axis,
        s.meters_per_unit
    );
    let c = &r.camera;
    println!(
        "camera {}  focal {} aperture {} x {} clip {}-{}{}",
        c.path,
        c.focal_length,
        c.horizontal_aperture,
        c.vertical_aperture,
        c.clipping_range.0,
        c.clipping_range.1,
        if c.animated { "  (animated)" } else { "" }
    );
    let d = &r.dome;
    println!(
        "dome {}  texture {}  intensity {} exposure {} color ({}, {}, {}){}",
        d.path,
        d.texture.as_deref().unwrap_or("none (constant)"),
        d.intensity,
        d.exposure,
        d.color[0],
        d.color[1],
        d.color[2],
        if d.animated { "  (animated)" } else { "" }
    );
    println!("materials ({})", r.materials.len());
    for m in &r.materials {
        println!("  {}  {}: {}", m.path, m.kind, m.summary);
    }
    println!("prims ({})", r.prims.len());
    for p in &r.prims {
        let kind = match (p.animated, p.deforming) {
            (_, true) => "deforming",
            (true, false) => "animated",
            _ => "static",
        };
        println!(
            "  {:>3} {}  mesh {} ({} points, {} triangles)  materials [{}]  {kind}",
            p.id,
            p.path,
            p.mesh,
            p.points,
            p.triangles,
            p.materials.join(", ")
        );
        for m in &p.motion {
            println!(
                "        frame {:>4}: v {} units/s  omega {} rad/s",
                m.frame,
                v3(&m.linear),
                v3(&m.angular)
            );
        }
    }
    println!("changes per frame");
    for f in &r.frame_changes {
        let c = &f.changes;
        if c.initial {
            println!("  frame {:>4}: initial", f.frame);
        } else if c.is_empty() {
            println!("  frame {:>4}: nothing changed", f.frame);
        } else {
            println!(
                "  frame {:>4}: transforms {:?} points {:?}{}{}",
                f.frame,
                c.transforms,
                c.points,
                if c.camera { " camera" } else { "" },
                if c.dome { " dome" } else { "" }
            );
        }
    }
}
