//! One frame of the sparse modes, as the stages of the paper's Algorithm 1:
//!
//! 1. surfaces: G-buffer, per-pixel inputs, boundary sub-samples ([`surfaces`]);
//! 2. initial uniform radiance points, one per `init_stride`^2 pixels;
//! 3. reprojection and validation of the cache (`cached`, [`cache_step`]);
//!    where prims moved under a still camera it runs before stage 2, which
//!    then skips the cells the valid entries answer for
//!    (`cache_step::unanswered_initial`);
//! 4. statistics, B_S and density, and where new points go ([`statistics`]);
//! 5. new points where the density is not covered yet;
//! 6. reconstruction, holes, refinement and boundary pixels ([`reconstruction`]);
//! 7. the cache update (`cached`).
//!
//! Each stage returns a named value; what a later frame may keep of this
//! one is decided once, from the change set, by [`Reuse::decide`], and the
//! stages read it from there. Without a cache this is the Durand et al.
//! 2005-style `adaptive` baseline.

mod cache_step;
mod points;
mod reconstruction;
mod statistics;
mod surfaces;

use std::time::Instant;

use glam::Vec3;

pub use cache_step::{CacheStep, OcclusionCheck};

use super::params::RenderParams;
use super::stats::{SkipStats, SparseStats, StageReport};
use crate::cache::{Cache, CacheSettings};
use crate::camera::Camera;
use crate::integrate::point::{PointContext, RadiancePoint};
use crate::output::Aov;
use crate::sampling::initial_pixels;
use crate::scene::ChangeSet;
use crate::shading::{GBuffer, RayCounts, World};
use cache_step::{Reprojected, Thinned};
use points::{shade_pixels, Ledger};
use reconstruction::{reconstruct_frame, Reconstructed, ReconstructionInputs};
use statistics::{new_point_pixels, Statistics};
use surfaces::{SurfaceHistory, Surfaces};

/// The sparse modes' AOVs: the density section 7 asked for, B_S, the
/// spherical sample count of new points, and 1 / 2 where a new / reused
/// point sits.
pub const SPARSE_AOVS: [&str; 4] = ["density", "B_S", "spp", "shaded"];

/// `cached`'s AOV: why a reused point that landed on a pixel failed
/// (`DiscardReason::code`).
pub const CACHE_AOV: &str = "discard";

/// What a frame keeps of the previous one, decided once from the change
/// set ([`Reuse::decide`]).
#[derive(Clone, Copy)]
pub enum Reuse<'p> {
    /// Something changed (or `adaptive`, which keeps nothing): every stage
    /// runs.
    Nothing,
    /// Prims changed under the previous frame's camera and environment:
    /// every stage runs, and the pixels no changed prim can reach keep what
    /// the surfaces stage traced for them (`changed`: the prims).
    Environment {
        previous: &'p SparseFrame,
        changed: &'p [usize],
    },
    /// Nothing changed, but the cache cannot give back the previous frame's
    /// points (it is empty, an entry's lifespan ends, or the previous frame
    /// did not store every point it showed): the previous frame's surfaces
    /// (same scene, camera and environment jitter) are this frame's; every
    /// other stage runs, and the frame stores every point it shades.
    Surfaces(&'p SparseFrame),
    /// Nothing changed and the cache holds every point the previous frame
    /// showed, all alive: no initial or new points, the previous frame's
    /// statistics and density, and its surfaces too when `surfaces`.
    Statistics {
        previous: &'p SparseFrame,
        surfaces: bool,
    },
    /// Nothing changed after a quiet frame ([`SparseFrame::is_quiet`]) with
    /// every entry still alive: the frame is the previous one.
    Frame(&'p SparseFrame),
}

impl<'p> Reuse<'p> {
    /// `previous`: the previous frame in `cached` (`None` in `adaptive`,
    /// which keeps nothing); `changes`: what changed since (`changed`: its
    /// prims, `ChangeSet::prims`); `keep_work`: the ablation switch (off: a
    /// frame recomputes its surfaces and never reuses a whole frame, for the
    /// tests that say reuse changes nothing); `cache`: the cache, the frame's
    /// time and the validity settings.
    pub fn decide(
        previous: Option<&'p SparseFrame>,
        changes: &ChangeSet,
        changed: &'p [usize],
        keep_work: bool,
        (cache, time, settings): (&Cache, f64, &CacheSettings),
    ) -> Reuse<'p> {
        let Some(previous) = previous.filter(|_| !changes.initial) else {
            return Reuse::Nothing;
        };
        if !changes.is_empty() {
            return match (keep_work, changes.camera || changes.dome) {
                (true, false) => Reuse::Environment { previous, changed },
                _ => Reuse::Nothing,
            };
        }
        let all_alive = cache.all_alive_at(time, settings);
        if keep_work && previous.is_quiet() && all_alive {
            return Reuse::Frame(previous);
        }
        let holds_previous = !cache.is_empty() && all_alive && previous.stored_all();
        match (holds_previous, keep_work) {
            (true, surfaces) => Reuse::Statistics { previous, surfaces },
            (false, true) => Reuse::Surfaces(previous),
            (false, false) => Reuse::Nothing,
        }
    }

    /// The previous frame whose surfaces this frame keeps.
    fn surfaces(self) -> Option<&'p SparseFrame> {
        match self {
            Reuse::Surfaces(p)
            | Reuse::Statistics {
                previous: p,
                surfaces: true,
            } => Some(p),
            _ => None,
        }
    }

    /// The previous frame's surfaces whose pixels no changed prim reaches
    /// this frame may keep, and the prims that changed since.
    fn surface_history(self) -> Option<SurfaceHistory<'p>> {
        match self {
            Reuse::Environment { previous, changed } => Some(SurfaceHistory {
                previous: &previous.surfaces,
                changed,
            }),
            _ => None,
        }
    }

    /// Whether no point is placed anew (stages 2, 4 and 5 keep what the
    /// cache and the previous frame hold).
    fn statistics(self) -> Option<&'p SparseFrame> {
        match self {
            Reuse::Statistics { previous, .. } => Some(previous),
            _ => None,
        }
    }
}

/// What a sparse frame produces: every stage's value, and the per-pixel
/// layers the AOVs show.
#[derive(Clone)]
pub struct SparseFrame {
    surfaces: Surfaces,
    statistics: Statistics,
    reconstructed: Reconstructed,
    /// Spherical sample count at pixels holding a new point (0 elsewhere).
    samples: Vec<f32>,
    /// 1 where a new point was shaded, 2 where a reused point sits, 0 elsewhere.
    mask: Vec<f32>,
    /// Discard reason code (`DiscardReason::code`, 0 none) where a cached point landed and failed.
    discard: Vec<f32>,
    pub rays: RayCounts,
    pub stats: SparseStats,
    /// The per-point and per-pixel counters of the frame's `skips`.
    pub skips: SkipStats,
}

impl SparseFrame {
    /// An unchanged `cached` frame that shaded nothing and left the cache
    /// as it found it (no discard, no merge, no insertion): the next
    /// unchanged frame would compute everything it did again, bit for bit,
    /// except the environment pixels' jitter (see [`SparseFrame::again`]).
    pub fn is_quiet(&self) -> bool {
        let s = &self.stats;
        s.points_initial + s.points_new + s.points_holes + s.points_refined == 0
            && s.cache
                .as_ref()
                .is_some_and(|c| c.unchanged_frame && c.discards.total() == 0 && c.merged == 0)
    }

    /// The cache holds every point this `cached` frame showed: it stored
    /// all it shaded, and the budget evicted nothing.
    fn stored_all(&self) -> bool {
        self.stats.cache.as_ref().is_some_and(|c| {
            c.initial_not_stored == 0 && c.not_stored == 0 && c.evicted_budget == 0
        })
    }

    /// This frame again, for an unchanged frame after a quiet one
    /// ([`Reuse::Frame`]): the G-buffer (same scene, same camera,
    /// environment jitter seeded by the last frame that changed),
    /// validation, density and reconstruction would repeat it bit for bit,
    /// so nothing is traced or shaded (a test checks it against the full
    /// path).
    pub fn again(&self) -> SparseFrame {
        let mut out = self.clone();
        out.rays = RayCounts::default();
        out.surfaces.gbuffer.rays = RayCounts::default();
        let s = &mut out.stats;
        s.stages.clear();
        s.seconds_gbuffer = 0.0;
        s.seconds_initial = 0.0;
        s.seconds_density = 0.0;
        s.seconds_shade = 0.0;
        s.seconds_reconstruct = 0.0;
        s.seconds_cache = 0.0;
        out.skips = SkipStats {
            mirror_pixels: self.skips.mirror_pixels,
            frame_reused: true,
            ..SkipStats::default()
        };
        out
    }

    /// The frame's colour (texture factor applied), in scanline order.
    pub fn rgb(&self) -> &[Vec3] {
        &self.reconstructed.rgb
    }

    pub fn gbuffer(&self) -> &GBuffer {
        &self.surfaces.gbuffer
    }

    /// The sparse modes' AOVs ([`SPARSE_AOVS`]), and in `cached`
    /// [`CACHE_AOV`].
    pub fn aovs(&self, cached: bool) -> Vec<Aov> {
        let [density, b_s, spp, shaded] = SPARSE_AOVS;
        let mut aovs = vec![
            Aov::scalar(density, self.statistics.density.clone()),
            Aov::scalar(b_s, self.statistics.b_s.clone()),
            Aov::scalar(spp, self.samples.clone()),
            Aov::scalar(shaded, self.mask.clone()),
        ];
        if cached {
            aovs.push(Aov::scalar(CACHE_AOV, self.discard.clone()));
        }
        aovs
    }
}

/// Times the frame's stages and counts what they traced and produced (the
/// stats' `stages`): a stage joins the stats by running through
/// [`StageClock::run`].
struct StageClock {
    reports: Vec<StageReport>,
}

/// How much a stage's value holds, for its [`StageReport::count`].
trait StageValue {
    fn count(&self) -> usize;
}

impl StageValue for Surfaces {
    fn count(&self) -> usize {
        self.shadeable()
    }
}

impl StageValue for Vec<RadiancePoint> {
    fn count(&self) -> usize {
        self.len()
    }
}

impl StageValue for Statistics {
    fn count(&self) -> usize {
        self.density.iter().filter(|&&d| d > 0.0).count()
    }
}

impl StageValue for Thinned {
    fn count(&self) -> usize {
        self.evicted
    }
}

impl StageValue for Reprojected {
    fn count(&self) -> usize {
        self.points.len()
    }
}

impl StageValue for Reconstructed {
    fn count(&self) -> usize {
        self.shaded
    }
}

impl StageValue for usize {
    fn count(&self) -> usize {
        *self
    }
}

impl StageClock {
    fn run<T: StageValue>(
        &mut self,
        name: &'static str,
        ledger: &mut Ledger,
        stage: impl FnOnce(&mut Ledger) -> T,
    ) -> T {
        let start = Instant::now();
        let rays = ledger.rays.total();
        let value = stage(ledger);
        self.reports.push(StageReport {
            name,
            seconds: start.elapsed().as_secs_f64(),
            rays: ledger.rays.total() - rays,
            count: value.count(),
        });
        value
    }
}

/// The frames that seed a sparse frame's rays that are not its points'.
#[derive(Clone, Copy)]
pub struct Seeds {
    /// The boundary pixels' points: the frame, or in `cached` the last
    /// frame whose scene or camera changed, so that a held frame's
    /// silhouettes do not flicker (and an unchanged frame can be reused
    /// whole, [`Reuse::Frame`]).
    pub env_frame: u32,
    /// What the surfaces stage jitters (environment pixels, texture rays,
    /// boundary sub-samples): `env_frame`, or in `cached` under a camera
    /// and dome that never change the stage's first frame, so that a pixel
    /// no changed prim reaches traces the same rays in every frame (and a
    /// frame keeps them, [`Reuse::Environment`]).
    pub view_frame: u32,
}

/// Renders one sparse frame (with the cache's step in `cached` mode).
pub fn render_sparse(
    world: &World,
    camera: &Camera,
    params: &RenderParams,
    ctx: &PointContext,
    seeds: Seeds,
    reuse: Reuse,
    mut cache: Option<CacheStep>,
) -> SparseFrame {
    let Seeds {
        env_frame,
        view_frame,
    } = seeds;
    if let Reuse::Frame(previous) = reuse {
        return previous.again();
    }
    let (w, h) = (camera.width, camera.height);
    let n = w * h;
    let mut ledger = Ledger {
        rays: RayCounts::default(),
        stats: SparseStats {
            pixels_total: n,
            ..Default::default()
        },
        skips: SkipStats::default(),
    };
    let mut clock = StageClock {
        reports: Vec::new(),
    };
    let held = reuse.statistics();
    let kept_surfaces = reuse.surfaces();
    let stride = params.sampling.init_stride.max(1);

    let surfaces = clock.run("surfaces", &mut ledger, |ledger| match kept_surfaces {
        Some(prev) => prev.surfaces.clone(),
        None => Surfaces::trace(
            ctx,
            params,
            view_frame,
            reuse.surface_history(),
            &mut ledger.rays,
        ),
    });
    let gb = &surfaces.gbuffer;
    let info = &surfaces.info;
    ledger.stats.pixels_shadeable = surfaces.shadeable();
    if kept_surfaces.is_none() {
        ledger.skips.environment_pixels_kept = surfaces.environment_kept;
        ledger.skips.surface_pixels_kept = surfaces.pixels_kept;
    }
    ledger.skips.mirror_pixels = gb.pixels.iter().filter(|p| p.through_mirror).count();

    // initial uniform points (density B_min = 1 / stride^2); a frame that
    // holds its statistics needs none
    let init: Vec<usize> = match held {
        Some(_) => Vec::new(),
        None => initial_pixels(w, h, stride, params.sampling.seed, ctx.frame as i64)
            .into_iter()
            .map(|(x, y)| y * w + x)
            .collect(),
    };
    let init_density = vec![1.0 / (stride * stride) as f32; n];
    let shade_initial = |clock: &mut StageClock, ledger: &mut Ledger, init: &[usize]| {
        clock.run("initial", ledger, |ledger| {
            shade_pixels(ctx, gb, init, &init_density, info, None, 0).account(ledger)
        })
    };
    // the cache answers for the cells its valid entries fill, unless the
    // occlusion-ratio test needs the initial points to validate them
    let answers_initial = cache
        .as_ref()
        .is_some_and(|step| step.settings.answer_initial && !step.occlusion.ratio);
    let mut reproject = |clock: &mut StageClock, ledger: &mut Ledger, initial: &[RadiancePoint]| {
        clock.run("reprojection", ledger, |ledger| match cache.as_mut() {
            Some(step) => cache_step::reproject(
                step,
                world,
                camera,
                gb,
                initial,
                stride,
                ctx.lamps,
                &mut ledger.rays,
            ),
            None => Reprojected::default(),
        })
    };
    let (mut points, reprojected) = if answers_initial {
        let reprojected = reproject(&mut clock, &mut ledger, &[]);
        let asked = init.len();
        let init = cache_step::unanswered_initial(gb, init, &reprojected.points, stride);
        ledger.skips.initial_points_answered = asked - init.len();
        (shade_initial(&mut clock, &mut ledger, &init), reprojected)
    } else {
        let points = shade_initial(&mut clock, &mut ledger, &init);
        let reprojected = reproject(&mut clock, &mut ledger, &points);
        (points, reprojected)
    };
    ledger.stats.points_initial = points.len();
    ledger.skips.angular_tests_skipped = reprojected.angular_tests_skipped;
    ledger.stats.cache = reprojected.stats.clone();

    // statistics, bandwidth and density per pixel; a frame that holds them
    // keeps the previous frame's: nothing they depend on moved, and
    // recomputing them from the reused points alone (the previous frame had
    // its initial points) would shift the filter's features and open holes
    // in a frame that has nothing new to say
    let statistics = clock.run("density", &mut ledger, |_| match held {
        Some(prev) => prev.statistics.clone(),
        None => {
            let mut known: Vec<RadiancePoint> = points.clone();
            known.extend_from_slice(&reprojected.points);
            Statistics::measure(gb, ctx, params, camera, info, known, stride)
        }
    });

    // the reused points thinned to the density (a frame that holds its
    // statistics reuses every entry: it places nothing anew)
    let thinned = match (cache.as_mut(), held) {
        (Some(step), None) => Some(clock.run("thinning", &mut ledger, |_| {
            cache_step::thin(step, gb, &statistics.density, &reprojected, &points)
        })),
        _ => None,
    };
    let reused = match &thinned {
        Some(t) => &t.points[..],
        None => &reprojected.points[..],
    };

    // new points where the density is not covered yet
    let new_points = clock.run("new", &mut ledger, |ledger| {
        let new_pixels = match held {
            Some(_) => Vec::new(),
            None => {
                let mut known: Vec<RadiancePoint> = points.clone();
                known.extend_from_slice(reused);
                new_point_pixels(
                    gb,
                    &statistics.density,
                    &known,
                    params.sampling.seed,
                    ctx.frame as i64,
                )
            }
        };
        shade_pixels(
            ctx,
            gb,
            &new_pixels,
            &statistics.density,
            info,
            Some(&statistics.upsampled),
            0,
        )
        .account(ledger)
    });
    ledger.stats.points_new = new_points.len();
    points.extend(new_points);

    let reconstructed = clock.run("reconstruction", &mut ledger, |ledger| {
        reconstruct_frame(
            &ReconstructionInputs {
                ctx,
                params,
                surfaces: &surfaces,
                statistics: &statistics,
                reused,
                env_frame,
                held: held.is_some(),
                kept_edges: kept_surfaces.map(|p| &p.reconstructed.edge_radiance[..]),
                kept_local: held.map(|p| &p.reconstructed.local[..]),
            },
            &mut points,
            ledger,
        )
    });

    let mut samples = vec![0.0f32; n];
    let mut mask = vec![0.0f32; n];
    for p in reused {
        mask[p.pixel as usize] = 2.0;
    }
    for p in &points {
        samples[p.pixel as usize] = p.samples as f32;
        mask[p.pixel as usize] = 1.0;
    }
    let mut discard = vec![0.0f32; n];
    for (pixel, reason) in &reprojected.discard_map {
        discard[*pixel as usize] = reason.code() as f32;
    }

    if let Some(step) = cache.as_mut() {
        let mut cache_stats = ledger.stats.cache.take().unwrap_or_default();
        cache_stats.entries_before_thinning = cache_stats.reused;
        if let Some(t) = &thinned {
            cache_stats.thinned = t.evicted;
        }
        cache_stats.target_points = statistics.target_points(gb, points.iter().chain(reused));
        // a frame that changed nothing stores all it shaded, so that the
        // next one can hold its statistics and show the same points
        let stored = |p: &&RadiancePoint| {
            p.refined
                || !step.scene_changed
                || !thinned
                    .as_ref()
                    .is_some_and(|t| t.initial_not_stored[p.pixel as usize])
        };
        let storing: Vec<RadiancePoint> = points.iter().filter(stored).copied().collect();
        cache_stats.initial_not_stored = points.len() - storing.len();
        clock.run("cache_update", &mut ledger, |ledger| {
            cache_step::update(
                step,
                world,
                gb,
                ctx.temporal,
                &storing,
                reused.len(),
                points.len(),
                held.is_some(),
                &mut cache_stats,
                &mut ledger.rays,
            )
        });
        ledger.stats.cache = Some(cache_stats);
    }

    let stats = &mut ledger.stats;
    let shaded = points.len();
    stats.points_reused = reused.len();
    stats.shaded_fraction = (shaded + stats.points_edge) as f64 / n.max(1) as f64;
    stats.samples_per_point_mean =
        points.iter().map(|p| p.samples as f64).sum::<f64>() / shaded.max(1) as f64;
    stats.samples_per_point_max = points.iter().map(|p| p.samples).max().unwrap_or(0);
    stats.mean_density = statistics.mean_density(gb);
    stats.stages = clock.reports;
    stats.seconds_gbuffer = stats.seconds_of(&["surfaces"]);
    stats.seconds_initial = stats.seconds_of(&["initial"]);
    stats.seconds_cache = stats.seconds_of(&["reprojection", "cache_update"]);
    stats.seconds_density = stats.seconds_of(&["density"]);
    stats.seconds_shade = stats.seconds_of(&["new"]);
    stats.seconds_reconstruct = stats.seconds_of(&["reconstruction"]);
    SparseFrame {
        surfaces,
        statistics,
        reconstructed,
        samples,
        mask,
        discard,
        rays: ledger.rays,
        stats: ledger.stats,
        skips: ledger.skips,
    }
}
