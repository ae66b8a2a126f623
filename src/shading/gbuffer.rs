//! The extended G-buffer of the sparse modes (the paper's Figure 2a): one ray
//! through every pixel centre, followed through mirrors, so that every pixel
//! knows the surface whose radiance it shows (its *shading point*), the
//! direction it is seen from, and the features the reconstruction filter
//! compares. A mirror pixel's shading point is the reflected surface (the
//! paper's cache entry "receives an additional 3D position, normal and object
//! ID describing the reflected object"), carried with the mirror's tint.

use glam::{Vec2, Vec3};
use smallvec::SmallVec;

use crate::camera::{Camera, CameraRay};
use crate::material::Bsdf;
use crate::math::sampler::Sampler;
use crate::trace::Ray;

use super::dimension::ENVIRONMENT_JITTER;
use super::tiles::map_pixels;
use super::{shading_frame, RayCounts, Surface, World, MAX_MIRROR_DEPTH};

/// The surface a pixel shows, after mirror bounces.
#[derive(Clone, Copy, Debug)]
pub struct ShadingPoint {
    pub surface: Surface,
    /// Direction towards the viewer (or the mirror that reflects it), unit.
    pub wo: Vec3,
    /// Product of the mirror reflectances on the way (1 without mirrors).
    pub throughput: Vec3,
    /// The first mirror prim on the path, if any.
    pub via_mirror: Option<u32>,
    /// Distance from the eye along the (bent) path, for the frequency analysis.
    pub distance: f32,
}

#[cfg(test)]
impl ShadingPoint {
    /// A pixel of the unit tests: prim `prim` seen directly at `p`, facing
    /// +z and the viewer, at distance 1.
    pub(crate) fn facing_viewer(p: Vec3, prim: u32) -> ShadingPoint {
        ShadingPoint {
            surface: Surface {
                p,
                ng: Vec3::Z,
                ns: Vec3::Z,
                uv: None,
                prim,
                triangle: 0,
                material: 0,
                t: 1.0,
                eps: 1e-4,
            },
            wo: Vec3::Z,
            throughput: Vec3::ONE,
            via_mirror: None,
            distance: 1.0,
        }
    }
}

/// Smallest |n . wo| a pixel's footprint is foreshortened by (about 78
/// degrees): the footprint of a grazing pixel is long, not infinite.
pub const MIN_FORESHORTENING: f32 = 0.2;

/// A pixel's 3x3 neighbourhood as offsets, nearest first: the pixel itself,
/// its edge neighbours, then its corners.
pub const NEIGHBOURHOOD_3X3: [(i64, i64); 9] = [
    (0, 0),
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 1),
    (-1, 1),
    (1, -1),
    (-1, -1),
];

impl ShadingPoint {
    /// World size of one pixel on this surface, foreshortened by
    /// `cos_view` = |n . wo| (at most 1 / [`MIN_FORESHORTENING`] times), an
    /// upper bound off the optical axis (see [`Camera::pixel_pitch`]).
    pub fn pixel_footprint(&self, camera: &Camera, cos_view: f32) -> f64 {
        camera.pixel_pitch() * self.distance as f64 / cos_view.max(MIN_FORESHORTENING) as f64
    }

    /// Points are only ever blended with points of the same group: same
    /// object, seen directly or through the same mirror.
    pub fn group(&self) -> u64 {
        ((self.via_mirror.map_or(u32::MAX, |m| m) as u64) << 32) | self.surface.prim as u64
    }

    /// Group and material: the surface a radiance point stands for, and
    /// the key boundary pixels tell surfaces apart by.
    pub fn surface_key(&self) -> (u64, usize) {
        (self.group(), self.surface.material)
    }
}

/// One pixel of the G-buffer.
#[derive(Clone, Copy, Debug)]
pub struct GPixel {
    pub shading: Option<ShadingPoint>,
    /// Radiance of the pixel that needs no shading: the environment seen
    /// directly or through mirrors (zero when there is a shading point).
    pub direct: Vec3,
    /// Primary hit (for AOVs): camera depth, shading normal, prim id (-1 none).
    pub depth: f32,
    pub normal: Vec3,
    pub object: f32,
    /// The camera ray reflected off a mirror (the pixel shows the reflected
    /// surface or the environment, never the mirror's own shading).
    pub through_mirror: bool,
}

#[derive(Clone)]
pub struct GBuffer {
    pub width: usize,
    pub height: usize,
    pub pixels: Vec<GPixel>,
    pub rays: RayCounts,
}

impl Default for GPixel {
    fn default() -> Self {
        GPixel {
            shading: None,
            direct: Vec3::ZERO,
            depth: f32::INFINITY,
            normal: Vec3::ZERO,
            object: -1.0,
            through_mirror: false,
        }
    }
}

impl GPixel {
    /// The pixel's centre ray sees the environment directly (not through a
    /// mirror): what an environment pixel kept from an earlier frame needs.
    pub fn sees_environment(&self) -> bool {
        self.shading.is_none() && !self.through_mirror
    }
}

impl GBuffer {
    pub fn at(&self, x: usize, y: usize) -> &GPixel {
        &self.pixels[y * self.width + x]
    }
}

/// Traces the pixel centres of the whole frame. Pixels that see the
/// environment (directly or through mirrors) need no shading point; their
/// radiance is averaged over `env_spp` jittered rays so that tiny bright
/// lamps, seen or mirrored, are not aliased.
pub fn build(world: &World, camera: &Camera, env_spp: u32, seed: u32, frame: u32) -> GBuffer {
    build_keeping(world, camera, env_spp, seed, frame, None)
}

/// An earlier G-buffer of the same camera and environment, with the pixels
/// nothing that changed since can reach (`keep`).
#[derive(Clone, Copy)]
pub struct KeptPixels<'a> {
    pub gbuffer: &'a GBuffer,
    pub keep: &'a [bool],
}

/// [`build`], keeping what `kept` holds where the same rays would give it
/// again bit for bit (same camera, environment and seed, and no changed
/// prim able to reach the pixel): a kept pixel that showed no mirror is
/// the earlier pixel, untraced; one that did is traced again (its
/// reflected rays leave the pixel's footprint), and takes the earlier
/// environment radiance instead of tracing its jittered rays again while
/// it still sees the environment (its centre ray hits nothing, now and
/// then).
pub fn build_keeping(
    world: &World,
    camera: &Camera,
    env_spp: u32,
    seed: u32,
    frame: u32,
    kept: Option<KeptPixels>,
) -> GBuffer {
    let (pixels, rays) = map_pixels(camera.width, camera.height, |x, y, rays| {
        let i = y * camera.width + x;
        let kept = kept.filter(|k| k.keep[i]).map(|k| &k.gbuffer.pixels[i]);
        if let Some(before) = kept.filter(|p| !p.through_mirror) {
            return *before;
        }
        let mut px = pixel(
            world,
            camera,
            Vec2::new(x as f32 + 0.5, y as f32 + 0.5),
            rays,
        );
        let before = kept
            .filter(|_| px.sees_environment())
            .filter(|p| p.sees_environment());
        if let Some(before) = before {
            px.direct = before.direct;
        } else if px.shading.is_none() && env_spp > 1 {
            px.direct = environment_pixel(world, camera, x, y, env_spp, seed, frame, rays)
                .unwrap_or(px.direct);
        }
        px
    });
    GBuffer {
        width: camera.width,
        height: camera.height,
        pixels,
        rays,
    }
}

/// Environment pixels take more jittered rays, doubling up to this many
/// times `env_spp`, while their mean is uncertain (see [`environment_pixel`]).
pub const ENV_SPP_GROWTH: u32 = 16;
/// Relative standard error of an environment pixel's mean luminance below
/// which it takes no more rays.
pub const ENV_RELATIVE_ERROR: f32 = 0.02;

/// Mean environment radiance over jittered rays of pixel (x, y); rays that
/// end on a surface to shade are left out (`None` if all of them do).
/// Adaptive: `n` rays first, then doubling (Sobol prefixes stay stratified)
/// up to `n` x [`ENV_SPP_GROWTH`] while the standard error of the mean
/// luminance exceeds [`ENV_RELATIVE_ERROR`] of it. A smooth sky stops at
/// `n`; a lamp a mirror ball shrinks below a pixel does not, and such
/// pixels would otherwise dominate the image's linear error.
#[allow(clippy::too_many_arguments)]
fn environment_pixel(
    world: &World,
    camera: &Camera,
    x: usize,
    y: usize,
    n: u32,
    seed: u32,
    frame: u32,
    rays: &mut RayCounts,
) -> Option<Vec3> {
    let sampler = Sampler::new(seed, frame, (y * camera.width + x) as u32);
    let jitter = sampler.dimension_2d(ENVIRONMENT_JITTER);
    let (mut sum, mut count) = (Vec3::ZERO, 0u32);
    let (mut lum_sum, mut lum_sq) = (0.0f64, 0.0f64);
    let mut taken = 0u32;
    let mut target = n;
    // on the stack unless the pixel asks for more than its first round
    let mut rasters: SmallVec<[Vec2; 16]> = SmallVec::new();
    let mut round: SmallVec<[GPixel; 16]> = SmallVec::new();
    loop {
        rasters.clear();
        rasters.extend((taken..target).map(|i| Vec2::new(x as f32, y as f32) + jitter.get(i)));
        round.resize(rasters.len(), GPixel::default());
        pixels(world, camera, &rasters, rays, &mut round);
        for p in &round {
            if p.shading.is_none() {
                sum += p.direct;
                count += 1;
                let l = crate::math::luminance(p.direct) as f64;
                lum_sum += l;
                lum_sq += l * l;
            }
        }
        taken = target;
        if count < 2 || target >= n * ENV_SPP_GROWTH {
            break;
        }
        let c = count as f64;
        let mean = lum_sum / c;
        let variance = (lum_sq / c - mean * mean).max(0.0);
        let standard_error = (variance / c).sqrt();
        let known = standard_error <= ENV_RELATIVE_ERROR as f64 * mean;
        if known || standard_error.is_nan() {
            break;
        }
        target *= 2;
    }
    (count > 0).then(|| sum / count as f32)
}

/// The G-buffer entry of one camera ray through raster position `raster`.
pub fn pixel(world: &World, camera: &Camera, raster: Vec2, rays: &mut RayCounts) -> GPixel {
    let cr = camera.ray(raster);
    let first = world.intersect(&cr.traced());
    follow(world, camera, &cr, first, rays)
}

/// Camera rays traced together: one 16-wide packet.
const CHUNK: usize = 16;

/// The camera rays through `rasters` (at most [`CHUNK`]; the lanes past
/// them repeat the last) and their first hits, traced as one packet.
fn first_hits(
    world: &World,
    camera: &Camera,
    rasters: &[Vec2],
) -> ([CameraRay; CHUNK], [Option<Surface>; CHUNK]) {
    let n = rasters.len();
    let camera_rays: [_; CHUNK] = std::array::from_fn(|k| camera.ray(rasters[k.min(n - 1)]));
    let traced: [Ray; CHUNK] = std::array::from_fn(|k| camera_rays[k].traced());
    let mut hits = [None; CHUNK];
    world.intersect_many(&traced[..n], &mut hits[..n]);
    (camera_rays, hits)
}

/// [`pixel`] of each of `rasters` into `out` (same length), bit for bit,
/// the camera rays traced as packets (a pixel's jittered rays are
/// coherent).
pub fn pixels(
    world: &World,
    camera: &Camera,
    rasters: &[Vec2],
    rays: &mut RayCounts,
    out: &mut [GPixel],
) {
    assert_eq!(rasters.len(), out.len(), "pixels: lengths differ");
    for (rc, oc) in rasters.chunks(CHUNK).zip(out.chunks_mut(CHUNK)) {
        let n = rc.len();
        let (camera_rays, hits) = first_hits(world, camera, rc);
        // the environment along the rays that escape, looked up together
        let (mut escaped, mut dirs, mut n_escaped) = ([0usize; CHUNK], [Vec3::ZERO; CHUNK], 0);
        for k in 0..n {
            if hits[k].is_none() {
                (escaped[n_escaped], dirs[n_escaped]) = (k, camera_rays[k].dir);
                n_escaped += 1;
            } else {
                oc[k] = follow(world, camera, &camera_rays[k], hits[k], rays);
            }
        }
        let mut sky = [Vec3::ZERO; CHUNK];
        world
            .env
            .eval_many(&dirs[..n_escaped], &mut sky[..n_escaped]);
        for (&k, direct) in escaped[..n_escaped].iter().zip(sky) {
            oc[k] = sky_pixel(direct, rays);
        }
    }
}

/// The shading point of each of `rasters` into `out` (same length): the
/// `shading` of [`pixels`], bit for bit and with the same ray counts,
/// without the rest of the entry (the sub-pixel rays of a radiance point
/// read nothing else).
pub fn shading_points(
    world: &World,
    camera: &Camera,
    rasters: &[Vec2],
    rays: &mut RayCounts,
    out: &mut [Option<ShadingPoint>],
) {
    assert_eq!(rasters.len(), out.len(), "shading_points: lengths differ");
    for (rc, oc) in rasters.chunks(CHUNK).zip(out.chunks_mut(CHUNK)) {
        let (camera_rays, hits) = first_hits(world, camera, rc);
        for ((o, hit), cr) in oc.iter_mut().zip(&hits).zip(&camera_rays) {
            *o = match hit {
                Some(first) => follow_mirrors(world, *first, cr.dir, rays).shading,
                None => {
                    rays.camera += 1;
                    None
                }
            };
        }
    }
}

/// The G-buffer entry of a camera ray that escapes to environment radiance
/// `direct`.
fn sky_pixel(direct: Vec3, rays: &mut RayCounts) -> GPixel {
    rays.camera += 1;
    GPixel {
        direct,
        ..GPixel::default()
    }
}

/// The G-buffer entry of camera ray `cr`, whose first hit is `first`:
/// mirrors followed to the surface or the environment they show.
fn follow(
    world: &World,
    camera: &Camera,
    cr: &CameraRay,
    first: Option<Surface>,
    rays: &mut RayCounts,
) -> GPixel {
    let Some(first) = first else {
        return sky_pixel(world.env.eval(cr.dir), rays);
    };
    let seen = follow_mirrors(world, first, cr.dir, rays);
    GPixel {
        shading: seen.shading,
        direct: seen.escaped.map_or(Vec3::ZERO, |(wi, throughput)| {
            world.env.eval(wi) * throughput
        }),
        depth: first.t * cr.dir.dot(camera.forward()),
        normal: first.ns,
        object: first.prim as f32,
        through_mirror: seen.through_mirror,
    }
}

/// What a camera ray shows past the mirrors it meets.
struct Seen {
    shading: Option<ShadingPoint>,
    /// The ray left the scene off a mirror: towards, and the mirrors'
    /// throughput.
    escaped: Option<(Vec3, Vec3)>,
    through_mirror: bool,
}

/// A camera ray along `dir` whose first hit is `first`, followed through
/// mirrors (at most [`MAX_MIRROR_DEPTH`]) to the surface it shows.
fn follow_mirrors(world: &World, first: Surface, dir: Vec3, rays: &mut RayCounts) -> Seen {
    rays.camera += 1;
    let mut seen = Seen {
        shading: None,
        escaped: None,
        through_mirror: false,
    };
    let mut surface = first;
    let mut dir = dir;
    let mut throughput = Vec3::ONE;
    let mut via_mirror = None;
    let mut distance = first.t;
    for _ in 0..MAX_MIRROR_DEPTH {
        let bsdf = &world.bsdfs[surface.material];
        if !matches!(bsdf, Bsdf::Mirror(_)) {
            seen.shading = Some(ShadingPoint {
                surface,
                wo: -dir,
                throughput,
                via_mirror,
                distance,
            });
            return seen;
        }
        via_mirror.get_or_insert(surface.prim);
        seen.through_mirror = true;
        let frame = shading_frame(&surface, -dir);
        let Some(bs) = bsdf.sample(frame.to_local(-dir), Vec2::ZERO) else {
            return seen;
        };
        throughput *= bs.weight() * world.texture(&surface);
        let wi = frame.to_world(bs.wi);
        if wi.dot(surface.ng) <= 0.0 {
            return seen;
        }
        rays.mirror += 1;
        match world.intersect(&surface.spawn(wi, f32::INFINITY)) {
            Some(next) => {
                distance += next.t;
                surface = next;
                dir = wi;
            }
            None => {
                seen.escaped = Some((wi, throughput));
                return seen;
            }
        }
    }
    seen
}
