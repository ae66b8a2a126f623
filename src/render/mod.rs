//! The frame loop: evaluate the scene at each frame, sync the world with what
//! changed, render 16x16 tiles over rayon, and hand back the image, AOVs and
//! stats. Modes are a closed set (`mis` now; `adaptive` and `cached` follow
//! the paper's Algorithm 1).

pub mod world;

use std::time::Instant;

use glam::Vec2;
use rayon::prelude::*;
use serde::Serialize;

use crate::camera::Camera;
use crate::integrate::{shade, RayCounts, SampleStream};
use crate::math::sampler::Sampler;
use crate::output::{Aov, FrameImage};
use crate::scene::{ChangeSet, ChangeTracker, Scene};
use crate::trace::{CommitStats, Ray};
use world::World;

/// Anything that stops a render.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(transparent)]
    Scene(#[from] crate::scene::SceneError),
    #[error("tracer: {0}")]
    Trace(#[from] crate::trace::TraceError),
    #[error(transparent)]
    Light(#[from] crate::light::LightError),
    #[error(transparent)]
    Texture(#[from] crate::texture::TextureError),
    #[error(transparent)]
    Output(#[from] crate::output::OutputError),
    #[error("{0}")]
    Invalid(String),
}

/// How a frame is rendered.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Every pixel, `spp` samples, environment + BSDF sampling with MIS.
    Mis,
}

/// Every parameter of a render, shared by the CLI, the stats JSON and the docs.
#[derive(Clone, Debug, Serialize)]
pub struct RenderParams {
    pub mode: Mode,
    pub width: usize,
    pub height: usize,
    /// Samples per pixel (`mis`): each one camera ray and one MIS pair.
    pub spp: u32,
    pub seed: u32,
}

impl Default for RenderParams {
    fn default() -> Self {
        RenderParams {
            mode: Mode::Mis,
            width: 640,
            height: 360,
            spp: 16,
            seed: 0,
        }
    }
}

/// Seconds spent per stage of a frame.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct StageSeconds {
    pub scene: f64,
    pub commit: f64,
    pub render: f64,
    pub total: f64,
}

/// Per-frame statistics (the stats JSON).
#[derive(Clone, Debug, Serialize)]
pub struct FrameStats {
    pub frame: i64,
    pub mode: Mode,
    pub width: usize,
    pub height: usize,
    pub spp: u32,
    pub rays: RayCounts,
    pub rays_total: u64,
    pub rays_per_second: f64,
    pub seconds: StageSeconds,
    pub changes: ChangeSet,
    pub commit: CommitReport,
    /// Pixels whose radiance came out non-finite and were zeroed (should be 0).
    pub nonfinite_pixels: u64,
}

#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct CommitReport {
    pub meshes_rebuilt: u32,
    pub instances_updated: u32,
    pub top_level_committed: bool,
}

impl From<CommitStats> for CommitReport {
    fn from(c: CommitStats) -> Self {
        CommitReport {
            meshes_rebuilt: c.meshes_rebuilt,
            instances_updated: c.instances_updated,
            top_level_committed: c.top_level_committed,
        }
    }
}

/// A rendered frame.
pub struct RenderedFrame {
    pub image: FrameImage,
    pub stats: FrameStats,
}

pub const TILE: usize = 16;

/// Renders frames of one shot in order, carrying state (change tracking,
/// acceleration structures) from frame to frame.
pub struct Renderer<'s> {
    pub params: RenderParams,
    world: World<'s>,
    tracker: ChangeTracker,
}

/// What one pixel produces.
#[derive(Clone, Copy, Default)]
struct PixelOut {
    rgb: [f32; 3],
    depth: f32,
    normal: [f32; 3],
    object: f32,
    nonfinite: bool,
}

impl<'s> Renderer<'s> {
    pub fn new(scene: &'s Scene, params: RenderParams) -> Result<Renderer<'s>, RenderError> {
        if params.width == 0 || params.height == 0 {
            return Err(RenderError::Invalid(
                "resolution must be at least 1x1".into(),
            ));
        }
        if params.spp == 0 {
            return Err(RenderError::Invalid("--spp must be at least 1".into()));
        }
        Ok(Renderer {
            params,
            world: World::new(scene)?,
            tracker: ChangeTracker::new(),
        })
    }

    pub fn world(&self) -> &World<'s> {
        &self.world
    }

    /// Renders time code `frame`.
    pub fn render(&mut self, frame: i64) -> Result<RenderedFrame, RenderError> {
        let start = Instant::now();
        let scene = self.world.scene;
        let state = scene.at(frame as f64);
        let changes = self.tracker.observe(scene, &state);
        let camera = Camera::new(&state.camera, self.params.width, self.params.height);
        let t_scene = start.elapsed().as_secs_f64();
        let commit = self.world.set_frame(state, &changes)?;
        let t_commit = start.elapsed().as_secs_f64() - t_scene;
        let (pixels, rays) = self.render_mis(&camera, frame);
        let t_render = start.elapsed().as_secs_f64() - t_scene - t_commit;
        let image = self.assemble(&pixels);
        let nonfinite = pixels.iter().filter(|p| p.nonfinite).count() as u64;
        let total = start.elapsed().as_secs_f64();
        let stats = FrameStats {
            frame,
            mode: self.params.mode,
            width: self.params.width,
            height: self.params.height,
            spp: self.params.spp,
            rays,
            rays_total: rays.total(),
            rays_per_second: rays.total() as f64 / t_render.max(1e-9),
            seconds: StageSeconds {
                scene: t_scene,
                commit: t_commit,
                render: t_render,
                total,
            },
            changes,
            commit: commit.into(),
            nonfinite_pixels: nonfinite,
        };
        Ok(RenderedFrame { image, stats })
    }

    /// Every pixel, `spp` jittered camera samples, one MIS pair each.
    fn render_mis(&self, camera: &Camera, frame: i64) -> (Vec<PixelOut>, RayCounts) {
        let (w, h) = (self.params.width, self.params.height);
        let tiles_x = w.div_ceil(TILE);
        let tiles: Vec<(usize, usize)> = (0..h.div_ceil(TILE))
            .flat_map(|ty| (0..tiles_x).map(move |tx| (tx, ty)))
            .collect();
        let results: Vec<(Vec<(usize, PixelOut)>, RayCounts)> = tiles
            .par_iter()
            .map(|&(tx, ty)| {
                let mut rays = RayCounts::default();
                let mut out = Vec::with_capacity(TILE * TILE);
                for y in ty * TILE..((ty + 1) * TILE).min(h) {
                    for x in tx * TILE..((tx + 1) * TILE).min(w) {
                        let px = self.pixel_mis(camera, frame, x, y, &mut rays);
                        out.push((y * w + x, px));
                    }
                }
                (out, rays)
            })
            .collect();
        let mut pixels = vec![PixelOut::default(); w * h];
        let mut rays = RayCounts::default();
        for (tile, r) in results {
            rays.add(&r);
            for (i, p) in tile {
                pixels[i] = p;
            }
        }
        (pixels, rays)
    }

    fn pixel_mis(
        &self,
        camera: &Camera,
        frame: i64,
        x: usize,
        y: usize,
        rays: &mut RayCounts,
    ) -> PixelOut {
        let world = &self.world;
        let pixel = (y * self.params.width + x) as u32;
        let sampler = Sampler::new(self.params.seed, frame as u32, pixel);
        let mut sum = glam::Vec3::ZERO;
        let mut out = PixelOut {
            depth: f32::INFINITY,
            object: -1.0,
            ..Default::default()
        };
        for i in 0..self.params.spp {
            let mut stream = SampleStream::new(&sampler, i);
            let jitter = stream.next_2d();
            let cr = camera.ray(Vec2::new(x as f32, y as f32) + jitter);
            let ray = Ray::segment(cr.origin, cr.dir, cr.tnear, cr.tfar);
            rays.camera += 1;
            let l = match world.intersect(&ray) {
                Some(s) => {
                    if i == 0 {
                        out.depth = s.t * cr.dir.dot(camera.forward());
                        out.normal = s.ns.to_array();
                        out.object = s.prim as f32;
                    }
                    shade(world, &s, -cr.dir, &mut stream, 0, rays)
                }
                None => world.env.eval(cr.dir),
            };
            if l.is_finite() {
                sum += l;
            } else {
                out.nonfinite = true;
            }
        }
        out.rgb = (sum / self.params.spp as f32).to_array();
        out
    }

    fn assemble(&self, pixels: &[PixelOut]) -> FrameImage {
        let (w, h) = (self.params.width, self.params.height);
        let mut image = FrameImage::new(w, h);
        image.rgb = pixels.iter().map(|p| p.rgb).collect();
        image
            .aovs
            .push(Aov::scalar("Z", pixels.iter().map(|p| p.depth).collect()));
        image.aovs.push(Aov::vector(
            "N",
            pixels.iter().flat_map(|p| p.normal).collect(),
        ));
        image.aovs.push(Aov::scalar(
            "objectId",
            pixels.iter().map(|p| p.object).collect(),
        ));
        image
    }
}
