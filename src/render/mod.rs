//! The frame loop: evaluate the scene at each frame, sync the world with what
//! changed, render 16x16 tiles over rayon, and hand back the image, AOVs and
//! stats. Modes are a closed set (`mis` now; `adaptive` and `cached` follow
//! the paper's Algorithm 1).

pub mod coverage;
pub mod params;
pub mod refine;
pub mod sparse;
pub mod stats;

pub use params::{Ablations, Mode, RenderParams};
pub use stats::{
    CacheFrameStats, CommitReport, FrameStats, SkipStats, SparseStats, StageReport, StageSeconds,
};

use std::time::Instant;

use glam::{Vec2, Vec3};

use crate::cache::Cache;
use crate::camera::Camera;
use crate::integrate::batch::{camera_samples, LANES};
use crate::integrate::point::PointContext;
use crate::integrate::StreamDimensions;
use crate::light::bandwidth::EnvBandwidth;
use crate::math::sampler::Sampler;
use crate::output::{Aov, FrameImage};
use crate::scene::{ChangeSet, ChangeTracker, Scene};
use crate::shading::tiles::{map_pixel_runs, TILE};
use crate::shading::{RayCounts, World, WorldError};
use crate::trace::{Placement, Ray};
use smallvec::{smallvec, SmallVec};
use sparse::{render_sparse, CacheStep, OcclusionCheck, Reuse, Seeds, SparseFrame};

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
    /// The environment's lamps in light space (`cached` on a shot where
    /// something moves, with the key-light probe on; else none), and in
    /// world space at the current frame: the cache's lamp probe.
    lamps_in_light: Vec<Vec3>,
    lamps: Vec<Vec3>,
    /// The radiance cache (mode `cached`).
    cache: Cache,
    /// The previous `cached` frame, for an unchanged frame to reuse.
    last: Option<SparseFrame>,
    /// The last frame whose change set was not empty (seeds `cached`'s
    /// boundary and texture rays).
    epoch: i64,
    /// The stage's first frame when the camera and the dome never change
    /// (seeds `cached`'s environment pixels).
    still_view: Option<i64>,
}

/// What one pixel produces.
#[derive(Clone, Copy, Default)]
struct PixelOut {
    rgb: [f32; 3],
    primary: PrimaryHit,
    nonfinite: bool,
}

/// The primary hit of a pixel, for the AOVs every mode writes.
#[derive(Clone, Copy, Default)]
struct PrimaryHit {
    /// Camera depth along the view axis (+inf: nothing hit).
    depth: f32,
    /// World shading normal.
    normal: [f32; 3],
    /// Prim index (-1: nothing hit).
    object: f32,
}

/// Every mode's AOVs, of the primary hit: depth, shading normal, prim index.
pub const PRIMARY_AOVS: [&str; 3] = ["Z", "N", "objectId"];

/// The AOVs a mode's frames carry beside the beauty, in their order.
pub fn aov_names(mode: Mode) -> Vec<&'static str> {
    let mut names = PRIMARY_AOVS.to_vec();
    if mode != Mode::Mis {
        names.extend(sparse::SPARSE_AOVS);
    }
    if mode == Mode::Cached {
        names.push(sparse::CACHE_AOV);
    }
    names
}

/// The EXR channels of a `mode` frame with the AOVs `aovs` (None: all of
/// them): the beauty's, then each AOV's, `N` as its components.
pub fn aov_channels(mode: Mode, aovs: Option<&[String]>) -> Vec<String> {
    let mut names: Vec<String> = ["R", "G", "B"].map(String::from).to_vec();
    let kept = aov_names(mode)
        .into_iter()
        .filter(|n| aovs.is_none_or(|keep| keep.iter().any(|k| k == n)));
    for name in kept {
        if name == PRIMARY_AOVS[1] {
            names.extend(crate::output::VECTOR_COMPONENTS.map(|c| format!("{name}.{c}")));
        } else {
            names.push(name.to_string());
        }
    }
    names
}

/// The [`PRIMARY_AOVS`], in scanline order.
fn push_primary_aovs(image: &mut FrameImage, hits: &[PrimaryHit]) {
    let [z, n, object] = PRIMARY_AOVS;
    image
        .aovs
        .push(Aov::scalar(z, hits.iter().map(|h| h.depth).collect()));
    image
        .aovs
        .push(Aov::vector(n, hits.iter().flat_map(|h| h.normal).collect()));
    image
        .aovs
        .push(Aov::scalar(object, hits.iter().map(|h| h.object).collect()));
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
        let placement = if ablations.baked_prims {
            Placement::Baked
        } else {
            Placement::Instanced
        };
        let world = World::with_placement(scene, placement)?;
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
        let mean_radiance = world.env.mean_luminance();
        let lamps_in_light = if params.mode == Mode::Cached && animated && params.cache.key_light {
            world.env.lamps(crate::integrate::point::MAX_LAMPS)
        } else {
            Vec::new()
        };
        Ok(Renderer {
            params,
            ablations,
            world,
            tracker: ChangeTracker::new(),
            bandwidth,
            animated,
            mean_radiance,
            lamps_in_light,
            lamps: Vec::new(),
            cache: Cache::new(),
            last: None,
            epoch: 0,
            still_view: (scene.camera.xform.is_constant()
                && scene.camera.focal_length.is_constant()
                && scene.dome.xform.is_constant())
            .then_some(scene.stage.start_time_code.floor() as i64),
        })
    }

    pub fn world(&self) -> &World<'s> {
        &self.world
    }

    /// The world, for what a caller measures of it (the tracer's log).
    pub fn world_mut(&mut self) -> &mut World<'s> {
        &mut self.world
    }

    /// Renders time code `frame`.
    pub fn render(&mut self, frame: i64) -> Result<RenderedFrame, RenderError> {
        let start = Instant::now();
        let cpu_start = stats::process_cpu_seconds();
        let scene = self.world.scene;
        let state = scene.at(frame as f64);
        let changes = self.tracker.observe(scene, &state);
        let camera = Camera::new(&state.camera, self.params.width, self.params.height);
        let t_scene = start.elapsed().as_secs_f64();
        let commit = self.world.set_frame(state, &changes)?;
        let world_from_light = self.world.env.world_from_light();
        self.lamps = self
            .lamps_in_light
            .iter()
            .map(|&d| world_from_light * d)
            .collect();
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
                    self.render_adaptive(&camera, frame, &changes);
                (image, rays, nonfinite, Some(stats), skips)
            }
        };
        skips.velocity_work = self.temporal();
        skips.acceleration_commit_skipped = !commit.top_level_committed
            && commit.meshes_rebuilt == 0
            && commit.instances_updated == 0
            && commit.prims_baked == 0;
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
                cpu: cpu_start
                    .zip(stats::process_cpu_seconds())
                    .map(|(a, b)| (b - a).max(0.0)),
            },
            changes,
            commit: commit.into(),
            nonfinite_pixels: nonfinite,
            peak_rss_bytes: stats::peak_rss_bytes(),
            sparse,
            skips,
        };
        Ok(RenderedFrame { image, stats })
    }

    /// Every pixel, `spp` jittered camera samples, one MIS pair each. A
    /// batch of [`LANES`] samples holds as many whole pixels of a row as it
    /// fits (below `LANES` spp), so that a low-spp frame does not trace and
    /// shade mostly empty lanes.
    fn render_mis(&self, camera: &Camera, frame: i64) -> (Vec<PixelOut>, RayCounts) {
        let spp = self.params.sampling.spp as usize;
        map_pixel_runs(
            self.params.width,
            self.params.height,
            LANES / spp.max(1),
            |xs, y, rays, out| self.pixels_mis(camera, frame, xs, y, rays, out),
        )
    }

    /// The pixels `xs` of row `y`: each sample's stream and sum as if the
    /// pixel were rendered alone (its samples in order, bit for bit).
    fn pixels_mis(
        &self,
        camera: &Camera,
        frame: i64,
        xs: std::ops::Range<usize>,
        y: usize,
        rays: &mut RayCounts,
        out: &mut Vec<PixelOut>,
    ) {
        let world = &self.world;
        let spp = self.params.sampling.spp;
        // a run is at most a tile's row: its buffers live on the stack
        let dims: SmallVec<[StreamDimensions; TILE]> = xs
            .clone()
            .map(|x| {
                let pixel = (y * self.params.width + x) as u32;
                StreamDimensions::new(Sampler::new(self.params.sampling.seed, frame as u32, pixel))
            })
            .collect();
        let mut pixels: SmallVec<[PixelOut; TILE]> = smallvec![
            PixelOut {
                primary: PrimaryHit {
                    depth: f32::INFINITY,
                    normal: [0.0; 3],
                    object: -1.0,
                },
                ..Default::default()
            };
            xs.len()
        ];
        let mut sums: SmallVec<[Vec3; TILE]> = smallvec![Vec3::ZERO; xs.len()];
        // lane l of the run is sample l % spp of its pixel l / spp
        let (spp_lanes, total) = (spp as usize, xs.len() * spp as usize);
        let of = |l: usize| (l / spp_lanes, (l % spp_lanes) as u32);
        for start in (0..total).step_by(LANES) {
            let batch = start..(start + LANES).min(total);
            let mut streams: SmallVec<[_; LANES]> = SmallVec::new();
            let mut l = batch.start;
            while l < batch.end {
                // this pixel's samples in the batch, drawn together
                let (j, first) = of(l);
                let n = (spp_lanes - first as usize).min(batch.end - l);
                dims[j].push_streams(first, n, &mut streams);
                l += n;
            }
            let mut camera_rays = [Ray::new(Vec3::ZERO, Vec3::ZERO); LANES];
            let mut dirs = [Vec3::ZERO; LANES];
            for (k, stream) in streams.iter_mut().enumerate() {
                let jitter = stream.next_2d();
                let x = xs.start + of(batch.start + k).0;
                let cr = camera.ray(Vec2::new(x as f32, y as f32) + jitter);
                camera_rays[k] = cr.traced();
                dirs[k] = cr.dir;
            }
            let traced = camera_samples(world, &camera_rays[..batch.len()], &mut streams, rays);
            for (k, l) in batch.enumerate() {
                let (j, sample) = of(l);
                if sample == 0 {
                    if let Some(s) = traced.hits[k] {
                        pixels[j].primary = PrimaryHit {
                            depth: s.t * dirs[k].dot(camera.forward()),
                            normal: s.ns.to_array(),
                            object: s.prim as f32,
                        };
                    }
                }
                let l = traced.radiance[k];
                if l.is_finite() {
                    sums[j] += l;
                } else {
                    pixels[j].nonfinite = true;
                }
            }
        }
        for (p, sum) in pixels.iter_mut().zip(sums) {
            p.rgb = (sum / spp as f32).to_array();
        }
        out.extend(pixels);
    }

    /// Whether points need their temporal statistics (velocities, eq. 19):
    /// only the cache reads them, and only where something moves.
    fn temporal(&self) -> bool {
        self.animated && self.params.mode == Mode::Cached
    }

    fn point_context<'a>(&'a self, camera: &'a Camera, frame: i64) -> PointContext<'a> {
        let (lo, hi) = self.world.tracer().bounds();
        PointContext {
            world: &self.world,
            camera,
            area_sampling: self.ablations.area_sampling,
            continue_points: self.ablations.continue_points,
            bandwidth: &self.bandwidth,
            seed: self.params.sampling.seed,
            frame: frame as u32,
            settings: self.params.points,
            temporal: self.temporal(),
            t_min_unoccluded: crate::frequency::t_min_unoccluded(((hi - lo).length() * 0.5) as f64),
            mean_radiance: self.mean_radiance,
            lamps: &self.lamps,
        }
    }

    fn render_adaptive(
        &mut self,
        camera: &Camera,
        frame: i64,
        changes: &ChangeSet,
    ) -> (FrameImage, RayCounts, u64, SparseStats, SkipStats) {
        let mut cache = std::mem::take(&mut self.cache);
        let time = frame as f64 * self.world.scene.stage.seconds_per_code();
        let settings = self.params.cache;
        let cached = self.params.mode == Mode::Cached;
        let last = self.last.take();
        let changed = changes.prims();
        let reuse = Reuse::decide(
            last.as_ref().filter(|_| cached),
            changes,
            &changed,
            self.ablations.reuse_unchanged,
            (&cache, time, &settings),
        );
        let ctx = self.point_context(camera, frame);
        let step = cached.then_some(CacheStep {
            cache: &mut cache,
            settings,
            time,
            scene_changed: changes.initial || !changes.is_empty(),
            occlusion: OcclusionCheck::decide(settings.occlusion_test, changes),
        });
        // `cached` is stateful anyway: its held frames keep the environment
        // jitter (and so the G-buffer) of the last change; `adaptive` stays
        // a function of the frame alone
        let env_frame = if cached { self.epoch } else { frame };
        // under a camera and environment that never change, `cached` seeds
        // the surfaces stage's jitter by the stage's first frame, so that a
        // pixel no changed prim reaches is the same in every frame (and is
        // kept)
        let view_frame = match self.still_view {
            Some(first) if cached => first,
            _ => env_frame,
        };
        let sparse = render_sparse(
            &self.world,
            camera,
            &self.params,
            &ctx,
            Seeds {
                env_frame: env_frame as u32,
                view_frame: view_frame as u32,
            },
            reuse,
            step,
        );
        drop(last);
        self.cache = cache;
        let (w, h) = (self.params.width, self.params.height);
        let mut image = FrameImage::new(w, h);
        let mut nonfinite = 0;
        image.rgb = sparse
            .rgb()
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
        let primary: Vec<PrimaryHit> = sparse
            .gbuffer()
            .pixels
            .iter()
            .map(|p| PrimaryHit {
                depth: p.depth,
                normal: p.normal.to_array(),
                object: p.object,
            })
            .collect();
        push_primary_aovs(&mut image, &primary);
        image.aovs.extend(sparse.aovs(cached));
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
        let primary: Vec<PrimaryHit> = pixels.iter().map(|p| p.primary).collect();
        push_primary_aovs(&mut image, &primary);
        image
    }
}
