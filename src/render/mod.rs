//! The frame loop: evaluate the scene at each frame, sync the world with what
//! changed, render 16x16 tiles over rayon, and hand back the image, AOVs and
//! stats. Modes are a closed set (`mis` now; `adaptive` and `cached` follow
//! the paper's Algorithm 1).

pub mod adaptive;
pub mod coverage;
pub mod params;

pub use params::{Ablations, Mode, RenderParams};

use std::time::Instant;

use glam::Vec2;
use serde::Serialize;

use crate::cache::Cache;
use crate::camera::Camera;
use crate::integrate::point::PointContext;
use crate::integrate::{shade, SampleStream};
use crate::light::bandwidth::EnvBandwidth;
use crate::math::sampler::Sampler;
use crate::output::{Aov, FrameImage};
use crate::scene::{ChangeSet, ChangeTracker, Scene};
use crate::shading::tiles::map_pixels;
use crate::shading::{RayCounts, World, WorldError};
use crate::trace::{CommitStats, Ray};
use adaptive::{render_sparse, reuse_unchanged, CacheStep, SparseFrame, SparseStats, Unchanged};

/// Anything that stops a render.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(transparent)]
    Scene(#[from] crate::scene::SceneError),
    #[error(transparent)]
    Output(#[from] crate::output::OutputError),
    #[error(transparent)]
    World(#[from] WorldError),
    #[error("{0}")]
    Invalid(String),
}

/// Mean luminance of an environment over the sphere (texels weighted by solid angle).
fn environment_mean_luminance(env: &crate::light::EnvMap) -> f64 {
    let (w, h) = (env.width(), env.height());
    let (mut sum, mut weight) = (0.0f64, 0.0f64);
    for y in 0..h {
        let sin = (std::f64::consts::PI * (y as f64 + 0.5) / h as f64).sin();
        for x in 0..w {
            sum += crate::math::luminance(env.texel(x, y)) as f64 * sin;
            weight += sin;
        }
    }
    if weight > 0.0 {
        sum / weight
    } else {
        0.0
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
    /// The sparse modes' points, densities and stage times.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sparse: Option<SparseStats>,
    /// Work the frame skipped because the scene did not need it.
    pub skips: SkipStats,
}

/// What a frame skipped because the scene did not need it (the stats'
/// `skips`). Point and pixel counters are the sparse modes' (0 in `mis`,
/// which has no radiance points); cache counters are `cached`'s.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct SkipStats {
    /// Velocities (receivers', occluders') and the occluders' part of B_t
    /// are evaluated: something in the shot moves (prims or the dome).
    /// False on a static shot, and in `mis`, which never needs them.
    pub velocity_work: bool,
    /// Newly shaded points that evaluated no velocity (all of them on a
    /// static shot, none on an animated one).
    pub points_without_velocity_work: usize,
    pub points_with_velocity_work: usize,
    /// Newly shaded points whose BRDF cone is Lambert's fixed hemisphere:
    /// no lobe fit (the environment bandwidth is looked up once over the
    /// hemisphere), and their cache entries skip the view-cone test.
    pub cone_fits_skipped: usize,
    /// Cache entries that reached the view-cone test and skipped it
    /// (view-independent radiance).
    pub angular_tests_skipped: usize,
    /// Pixels whose camera ray reflected off a mirror: the G-buffer follows
    /// it to the reflected surface (or the environment) instead of
    /// integrating the mirror's hemisphere.
    pub mirror_pixels: usize,
    /// Newly shaded points on a surface seen through a mirror.
    pub mirror_points: usize,
    /// Hemispherical MIS pairs spent on mirror surfaces themselves (0:
    /// mirrors are traced, never integrated).
    pub mirror_surface_samples: u64,
    /// Newly shaded points that took one cosine-weighted sample because the
    /// environment is constant and nothing occludes them
    /// (`integrate::point::constant_environment_sample`).
    pub constant_environment_single_sample: usize,
    /// Nothing to rebuild, update or commit in the acceleration structures.
    pub acceleration_commit_skipped: bool,
    /// The change set is empty (not the first frame): in `cached` no
    /// initial and no new points are shaded, every valid entry is reused.
    pub unchanged_frame: bool,
    /// `cached`: validation, density and reconstruction were the previous
    /// frame's (`RenderParams::reuse_unchanged`); only environment pixels
    /// were traced.
    pub frame_reused: bool,
}

impl SkipStats {
    /// Adds the per-point counters of `o`.
    pub fn add_points(&mut self, o: &SkipStats) {
        self.points_without_velocity_work += o.points_without_velocity_work;
        self.points_with_velocity_work += o.points_with_velocity_work;
        self.cone_fits_skipped += o.cone_fits_skipped;
        self.mirror_points += o.mirror_points;
        self.mirror_surface_samples += o.mirror_surface_samples;
        self.constant_environment_single_sample += o.constant_environment_single_sample;
    }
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

/// Renders frames of one shot in order, carrying state (change tracking,
/// acceleration structures) from frame to frame.
pub struct Renderer<'s> {
    pub params: RenderParams,
    ablations: Ablations,
    world: World<'s>,
    tracker: ChangeTracker,
    /// The environment's bandwidth hierarchy (section 4), built once.
    bandwidth: EnvBandwidth,
    animated: bool,
    /// Mean luminance of the environment over the sphere.
    mean_radiance: f64,
    /// The radiance cache (mode `cached`).
    cache: Cache,
    /// The previous `cached` frame, for an unchanged frame to reuse.
    last: Option<SparseFrame>,
    /// The last frame whose change set was not empty (seeds `cached`'s
    /// environment pixels).
    epoch: i64,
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
        Renderer::with_ablations(scene, params, Ablations::default())
    }

    /// A renderer with some of its components turned off (for the tests and
    /// comparisons that measure what they buy).
    pub fn with_ablations(
        scene: &'s Scene,
        params: RenderParams,
        ablations: Ablations,
    ) -> Result<Renderer<'s>, RenderError> {
        params.validate().map_err(RenderError::Invalid)?;
        let world = World::new(scene)?;
        let bandwidth = if params.mode == Mode::Mis || world.env.is_constant() {
            EnvBandwidth::zero()
        } else {
            let env = &world.env;
            let (w, h) = (env.width(), env.height());
            let lum: Vec<f32> = (0..w * h)
                .map(|i| crate::math::luminance(env.texel(i % w, i / w)))
                .collect();
            EnvBandwidth::new(w, h, &lum)
        };
        let animated =
            !scene.prims.iter().all(|p| p.is_static()) || !scene.dome.xform.is_constant();
        let mean_radiance = environment_mean_luminance(&world.env);
        Ok(Renderer {
            params,
            ablations,
            world,
            tracker: ChangeTracker::new(),
            bandwidth,
            animated,
            mean_radiance,
            cache: Cache::new(),
            last: None,
            epoch: 0,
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
        let unchanged = !changes.initial && changes.is_empty();
        if !unchanged {
            self.epoch = frame;
        }
        let (image, rays, nonfinite, sparse, mut skips) = match self.params.mode {
            Mode::Mis => {
                let (pixels, rays) = self.render_mis(&camera, frame);
                let nonfinite = pixels.iter().filter(|p| p.nonfinite).count() as u64;
                (
                    self.assemble(&pixels),
                    rays,
                    nonfinite,
                    None,
                    SkipStats::default(),
                )
            }
            Mode::Adaptive | Mode::Cached => {
                let (image, rays, nonfinite, stats, skips) =
                    self.render_adaptive(&camera, frame, unchanged);
                (image, rays, nonfinite, Some(stats), skips)
            }
        };
        skips.velocity_work = self.animated && self.params.mode != Mode::Mis;
        skips.acceleration_commit_skipped = !commit.top_level_committed
            && commit.meshes_rebuilt == 0
            && commit.instances_updated == 0;
        skips.unchanged_frame = unchanged;
        let t_render = start.elapsed().as_secs_f64() - t_scene - t_commit;
        let total = start.elapsed().as_secs_f64();
        let stats = FrameStats {
            frame,
            mode: self.params.mode,
            width: self.params.width,
            height: self.params.height,
            spp: self.params.sampling.spp,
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
            sparse,
            skips,
        };
        Ok(RenderedFrame { image, stats })
    }

    /// Every pixel, `spp` jittered camera samples, one MIS pair each.
    fn render_mis(&self, camera: &Camera, frame: i64) -> (Vec<PixelOut>, RayCounts) {
        map_pixels(self.params.width, self.params.height, |x, y, rays| {
            self.pixel_mis(camera, frame, x, y, rays)
        })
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
        let sampler = Sampler::new(self.params.sampling.seed, frame as u32, pixel);
        let mut sum = glam::Vec3::ZERO;
        let mut out = PixelOut {
            depth: f32::INFINITY,
            object: -1.0,
            ..Default::default()
        };
        for i in 0..self.params.sampling.spp {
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
        out.rgb = (sum / self.params.sampling.spp as f32).to_array();
        out
    }

    fn point_context<'a>(&'a self, camera: &'a Camera, frame: i64) -> PointContext<'a> {
        let (lo, hi) = self.world.tracer().bounds();
        PointContext {
            world: &self.world,
            camera,
            area_sampling: self.ablations.area_sampling,
            bandwidth: &self.bandwidth,
            seed: self.params.sampling.seed,
            frame: frame as u32,
            settings: self.params.points,
            animated: self.animated,
            t_min_unoccluded: crate::frequency::t_min_unoccluded(((hi - lo).length() * 0.5) as f64),
            mean_radiance: self.mean_radiance,
        }
    }

    fn render_adaptive(
        &mut self,
        camera: &Camera,
        frame: i64,
        unchanged: bool,
    ) -> (FrameImage, RayCounts, u64, SparseStats, SkipStats) {
        let mut cache = std::mem::take(&mut self.cache);
        let time = frame as f64 * self.world.scene.stage.seconds_per_code();
        let settings = self.params.cache;
        let cached = self.params.mode == Mode::Cached;
        let last = self.last.take();
        let reusable = last.as_ref().filter(|l| {
            cached
                && unchanged
                && self.ablations.reuse_unchanged
                && l.is_quiet()
                && cache.all_alive_at(time, &settings)
        });
        let sparse = match reusable {
            Some(prev) => reuse_unchanged(prev),
            None => {
                let ctx = self.point_context(camera, frame);
                let step = cached.then_some(CacheStep {
                    cache: &mut cache,
                    settings,
                    time,
                    unchanged,
                });
                // `cached` is stateful anyway: its held frames keep the
                // environment jitter (and so the G-buffer) of the last
                // change; `adaptive` stays a function of the frame alone
                let env_frame = if cached { self.epoch } else { frame };
                let previous =
                    last.as_ref()
                        .filter(|_| cached && unchanged)
                        .map(|frame| Unchanged {
                            frame,
                            same_gbuffer: self.ablations.reuse_unchanged,
                        });
                render_sparse(
                    &self.world,
                    camera,
                    &self.params,
                    &ctx,
                    env_frame as u32,
                    previous,
                    step,
                )
            }
        };
        drop(last);
        self.cache = cache;
        let (w, h) = (self.params.width, self.params.height);
        let mut image = FrameImage::new(w, h);
        let mut nonfinite = 0;
        image.rgb = sparse
            .rgb
            .iter()
            .map(|c| {
                if c.is_finite() {
                    c.to_array()
                } else {
                    nonfinite += 1;
                    [0.0; 3]
                }
            })
            .collect();
        let gb = &sparse.gbuffer;
        image.aovs.push(Aov::scalar(
            "Z",
            gb.pixels.iter().map(|p| p.depth).collect(),
        ));
        image.aovs.push(Aov::vector(
            "N",
            gb.pixels.iter().flat_map(|p| p.normal.to_array()).collect(),
        ));
        image.aovs.push(Aov::scalar(
            "objectId",
            gb.pixels.iter().map(|p| p.object).collect(),
        ));
        image
            .aovs
            .push(Aov::scalar("density", sparse.density.clone()));
        image.aovs.push(Aov::scalar("B_S", sparse.b_s.clone()));
        image.aovs.push(Aov::scalar("spp", sparse.samples.clone()));
        image.aovs.push(Aov::scalar("shaded", sparse.mask.clone()));
        if self.params.mode == Mode::Cached {
            image
                .aovs
                .push(Aov::scalar("discard", sparse.discard.clone()));
        }
        let out = (
            image,
            sparse.rays,
            nonfinite,
            sparse.stats.clone(),
            sparse.skips,
        );
        if cached {
            self.last = Some(sparse);
        }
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
