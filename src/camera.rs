//! The pinhole camera of a frame: USD's UsdGeomCamera (looking down -Z, +Y up)
//! on a `width x height` raster, row 0 at the top.
//!
//! Aperture fit: the horizontal aperture is kept and the vertical one follows
//! the image's aspect ratio, width x pixel aspect ratio over height (USD's
//! "adjustApertureHeight" conform policy), so the image never stretches.

use glam::{DMat4, DVec3, Vec2, Vec3};

use crate::scene::CameraState;
use crate::trace::Ray;

/// A camera ray in world space.
#[derive(Clone, Copy, Debug)]
pub struct CameraRay {
    pub origin: Vec3,
    pub dir: Vec3,
    /// Start of the visible range along `dir` (the near clipping plane).
    pub tnear: f32,
    pub tfar: f32,
}

impl CameraRay {
    /// The ray the tracer follows: the visible range along `dir`.
    pub fn traced(&self) -> Ray {
        Ray::segment(self.origin, self.dir, self.tnear, self.tfar)
    }
}

#[derive(Clone, Debug)]
pub struct Camera {
    pub width: usize,
    pub height: usize,
    world_from_camera: DMat4,
    camera_from_world: DMat4,
    origin: DVec3,
    focal: f64,
    aperture: (f64, f64),
    offset: (f64, f64),
    rays: RasterRays,
}

/// What [`Camera::ray`] needs, in f32 and folded per frame: film position
/// `film_origin + raster * film_per_raster` (x right, y up, at `-focal`
/// along z), turned into world space by the camera's axes.
#[derive(Clone, Copy, Debug)]
struct RasterRays {
    origin: Vec3,
    axes: [Vec3; 3],
    film_origin: Vec2,
    film_per_raster: Vec2,
    focal: f32,
    /// Clipping depths over the focal length: a ray's distances are these
    /// times the length of its film vector.
    near_per_focal: f32,
    far_per_focal: f32,
}

impl Camera {
    pub fn new(state: &CameraState, width: usize, height: usize) -> Camera {
        let h = state.horizontal_aperture;
        let v = h * height as f64 / (width as f64 * state.pixel_aspect_ratio);
        let m = state.world_from_camera;
        let offset = (
            state.horizontal_aperture_offset,
            state.vertical_aperture_offset,
        );
        let rays = RasterRays {
            origin: m.transform_point3(DVec3::ZERO).as_vec3(),
            axes: [m.x_axis, m.y_axis, m.z_axis].map(|a| a.truncate().as_vec3()),
            film_origin: Vec2::new((offset.0 - 0.5 * h) as f32, (offset.1 + 0.5 * v) as f32),
            film_per_raster: Vec2::new((h / width as f64) as f32, (-v / height as f64) as f32),
            focal: state.focal_length as f32,
            near_per_focal: (state.clipping_range.0 / state.focal_length) as f32,
            far_per_focal: (state.clipping_range.1 / state.focal_length) as f32,
        };
        Camera {
            width,
            height,
            world_from_camera: state.world_from_camera,
            camera_from_world: state.world_from_camera.inverse(),
            origin: state.world_from_camera.transform_point3(DVec3::ZERO),
            focal: state.focal_length,
            aperture: (h, v),
            offset,
            rays,
        }
    }

    /// The viewing axis (-Z of the camera) in world space: depth is measured along it.
    pub fn forward(&self) -> Vec3 {
        self.world_from_camera
            .transform_vector3(DVec3::NEG_Z)
            .normalize()
            .as_vec3()
    }

    pub fn position(&self) -> Vec3 {
        self.origin.as_vec3()
    }

    /// Film distance between neighbouring pixel centres per unit of focal
    /// length: a pixel's world size at distance d from the eye, seen head-on
    /// on the optical axis, is `d * pixel_pitch()` (off the axis it is
    /// smaller, by up to the cosine squared of the angle to the axis).
    pub fn pixel_pitch(&self) -> f64 {
        self.aperture.0 / self.focal / self.width as f64
    }

    /// The horizontal field of view per pixel, radians: a pixel's world size
    /// at distance d, unforeshortened, is about `d * pixel_angle()` (the
    /// reconstruction's point spacing; [`pixel_pitch`](Self::pixel_pitch)
    /// is the exact on-axis film pitch).
    pub fn pixel_angle(&self) -> f32 {
        self.fov().0 as f32 / self.width as f32
    }

    /// Horizontal and vertical fields of view, radians (section 7's f_x, f_y).
    pub fn fov(&self) -> (f64, f64) {
        (
            2.0 * (0.5 * self.aperture.0 / self.focal).atan(),
            2.0 * (0.5 * self.aperture.1 / self.focal).atan(),
        )
    }

    /// The ray through raster position `raster` (pixel x + 0.5 is a pixel centre).
    pub fn ray(&self, raster: Vec2) -> CameraRay {
        let r = &self.rays;
        let film = r.film_origin + raster * r.film_per_raster;
        let world = r.axes[0] * film.x + r.axes[1] * film.y - r.axes[2] * r.focal;
        // clipping planes are depths along -Z: along the ray they lie
        // 1 / cos = |film| / focal farther
        let length = (film.length_squared() + r.focal * r.focal).sqrt();
        CameraRay {
            origin: r.origin,
            dir: world.normalize(),
            tnear: r.near_per_focal * length,
            tfar: r.far_per_focal * length,
        }
    }

    /// Raster position and depth (distance along -Z) of a world point, if it
    /// lies in front of the camera.
    pub fn project(&self, p: Vec3) -> Option<(Vec2, f32)> {
        let c = self.camera_from_world.transform_point3(p.as_dvec3());
        if c.z >= 0.0 {
            return None;
        }
        let depth = -c.z;
        let film = (c.x / depth * self.focal, c.y / depth * self.focal);
        let u = (film.0 - self.offset.0) / self.aperture.0 + 0.5;
        let v = 0.5 - (film.1 - self.offset.1) / self.aperture.1;
        Some((
            Vec2::new(
                (u * self.width as f64) as f32,
                (v * self.height as f64) as f32,
            ),
            depth as f32,
        ))
    }

    /// Distance from the camera to a world point.
    pub fn distance(&self, p: Vec3) -> f32 {
        (p.as_dvec3() - self.origin).length() as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::RigidMotion;

    fn state() -> CameraState {
        CameraState {
            world_from_camera: DMat4::from_translation(DVec3::new(0.0, 1.0, 5.0)),
            motion: RigidMotion::default(),
            focal_length: 35.0,
            horizontal_aperture: 36.0,
            vertical_aperture: 20.25,
            horizontal_aperture_offset: 0.0,
            vertical_aperture_offset: 0.0,
            clipping_range: (0.1, 1000.0),
            pixel_aspect_ratio: 1.0,
        }
    }

    #[test]
    fn centre_ray_looks_down_minus_z() {
        let cam = Camera::new(&state(), 64, 36);
        let r = cam.ray(Vec2::new(32.0, 18.0));
        assert!((r.dir - Vec3::NEG_Z).length() < 1e-6);
        assert!((r.origin - Vec3::new(0.0, 1.0, 5.0)).length() < 1e-6);
        assert!((r.tnear - 0.1).abs() < 1e-6);
    }

    #[test]
    fn left_in_the_scene_is_left_in_the_image_and_up_is_up() {
        let cam = Camera::new(&state(), 64, 36);
        // camera at z=5 looking at -Z: world -X is to the left, +Y up
        let (left, _) = cam.project(Vec3::new(-1.0, 1.0, 0.0)).unwrap();
        let (up, _) = cam.project(Vec3::new(0.0, 2.0, 0.0)).unwrap();
        assert!(left.x < 32.0 && (left.y - 18.0).abs() < 1e-3);
        assert!(up.y < 18.0);
        assert!(
            cam.project(Vec3::new(0.0, 1.0, 10.0)).is_none(),
            "behind the camera"
        );
    }

    #[test]
    fn project_inverts_ray() {
        let cam = Camera::new(&state(), 64, 36);
        for (x, y) in [(0.5, 0.5), (10.25, 30.0), (63.5, 2.0)] {
            let r = cam.ray(Vec2::new(x, y));
            let p = r.origin + r.dir * 7.0;
            let (raster, _) = cam.project(p).unwrap();
            assert!((raster - Vec2::new(x, y)).length() < 1e-3, "{raster:?}");
        }
    }

    #[test]
    fn wide_pixels_narrow_the_vertical_field() {
        // 2:1 pixels on a 64 x 36 raster make a 128:36 image: the top edge's
        // ray climbs as far as on a 128 x 36 raster of square pixels
        let wide = Camera::new(
            &CameraState {
                pixel_aspect_ratio: 2.0,
                ..state()
            },
            64,
            36,
        );
        let square = Camera::new(&state(), 128, 36);
        let (a, b) = (
            wide.ray(Vec2::new(32.0, 0.0)),
            square.ray(Vec2::new(64.0, 0.0)),
        );
        assert!(
            (a.dir - b.dir).length() < 1e-6,
            "{:?} vs {:?}",
            a.dir,
            b.dir
        );
        let (right, _) = wide.project(Vec3::new(1.0, 1.0, 0.0)).unwrap();
        let (right_sq, _) = square.project(Vec3::new(1.0, 1.0, 0.0)).unwrap();
        assert!(
            (right.x * 2.0 - right_sq.x).abs() < 1e-3,
            "{right:?} {right_sq:?}"
        );
    }
}
