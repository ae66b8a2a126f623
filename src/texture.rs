//! Surface textures (the `diffuseColor` of a UsdPreviewSurface through a
//! UsdUVTexture): 8-bit PNG (sRGB-decoded) or float EXR (linear), bilinear,
//! with USD's wrap modes and `st` convention ((0, 0) is the image's bottom-left).

use std::path::Path;

use glam::{Vec2, Vec3};

use crate::scene::TextureRef;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wrap {
    Repeat,
    Clamp,
    Mirror,
    Black,
}

impl Wrap {
    /// USD's wrap tokens; `useMetadata` falls back to repeat.
    pub fn from_usd(token: &str) -> Wrap {
        match token {
            "clamp" => Wrap::Clamp,
            "mirror" => Wrap::Mirror,
            "black" => Wrap::Black,
            _ => Wrap::Repeat,
        }
    }

    /// The texel index for an integer coordinate, or `None` for black.
    fn index(self, i: i64, n: usize) -> Option<usize> {
        let n = n as i64;
        match self {
            Wrap::Repeat => Some(i.rem_euclid(n) as usize),
            Wrap::Clamp => Some(i.clamp(0, n - 1) as usize),
            Wrap::Mirror => {
                let m = i.rem_euclid(2 * n);
                Some(if m < n { m } else { 2 * n - 1 - m } as usize)
            }
            Wrap::Black => (0..n).contains(&i).then_some(i as usize),
        }
    }
}

#[derive(Clone, Debug)]
pub struct Texture {
    width: usize,
    height: usize,
    texels: Vec<Vec3>,
    wrap: (Wrap, Wrap),
    scale: Vec3,
    bias: Vec3,
}

#[derive(Debug, thiserror::Error)]
#[error("{}: texture: {message}", path.display())]
pub struct TextureError {
    pub path: std::path::PathBuf,
    pub message: String,
}

impl Texture {
    pub fn load(t: &TextureRef) -> Result<Texture, TextureError> {
        let err = |message: String| TextureError {
            path: t.file.clone(),
            message,
        };
        let ext = t
            .file
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        let (width, height, texels) = match ext.as_deref() {
            Some("png") => read_png(&t.file).map_err(err)?,
            Some("exr") => read_exr(&t.file).map_err(err)?,
            other => {
                return Err(err(format!(
                    "unsupported texture format {other:?} (png or exr)"
                )))
            }
        };
        if let Some(i) = texels.iter().position(|p| !p.is_finite()) {
            return Err(err(format!(
                "non-finite texel at ({}, {})",
                i % width,
                i / width
            )));
        }
        Ok(Texture {
            width,
            height,
            texels,
            wrap: (Wrap::from_usd(&t.wrap_s), Wrap::from_usd(&t.wrap_t)),
            scale: Vec3::new(t.scale[0], t.scale[1], t.scale[2]),
            bias: Vec3::new(t.bias[0], t.bias[1], t.bias[2]),
        })
    }

    fn texel(&self, x: i64, y: i64) -> Vec3 {
        match (
            self.wrap.0.index(x, self.width),
            self.wrap.1.index(y, self.height),
        ) {
            (Some(x), Some(y)) => self.texels[y * self.width + x],
            _ => Vec3::ZERO,
        }
    }

    /// Bilinear lookup at USD `st`, times scale plus bias.
    pub fn eval(&self, st: Vec2) -> Vec3 {
        let x = st.x * self.width as f32 - 0.5;
        let y = (1.0 - st.y) * self.height as f32 - 0.5;
        if !(x.is_finite() && y.is_finite()) {
            return self.bias;
        }
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let top = self.texel(x0, y0).lerp(self.texel(x0 + 1, y0), fx);
        let bottom = self.texel(x0, y0 + 1).lerp(self.texel(x0 + 1, y0 + 1), fx);
        top.lerp(bottom, fy) * self.scale + self.bias
    }
}

type Texels = (usize, usize, Vec<Vec3>);

fn read_png(path: &Path) -> Result<Texels, String> {
    let file = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let mut decoder = png::Decoder::new(std::io::BufReader::new(file));
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder.read_info().map_err(|e| e.to_string())?;
    let header = reader.info();
    crate::output::check_image_size(header.width as usize, header.height as usize)?;
    let mut buf = vec![0; reader.output_buffer_size().ok_or("image too large")?];
    let info = reader.next_frame(&mut buf).map_err(|e| e.to_string())?;
    let channels = info.color_type.samples();
    let (w, h) = (info.width as usize, info.height as usize);
    let decode = |b: u8| crate::output::png::srgb_decode(b as f32 / 255.0);
    let texels = buf[..info.buffer_size()]
        .chunks_exact(channels)
        .map(|p| match channels {
            1 | 2 => Vec3::splat(decode(p[0])),
            _ => Vec3::new(decode(p[0]), decode(p[1]), decode(p[2])),
        })
        .collect();
    Ok((w, h, texels))
}

fn read_exr(path: &Path) -> Result<Texels, String> {
    crate::output::exr::check_exr_size(path)?;
    let image = crate::output::exr::read_channels(path).map_err(|e| e.to_string())?;
    let rgb = image.rgb(path).map_err(|e| e.to_string())?;
    Ok((
        image.width,
        image.height,
        rgb.into_iter().map(Vec3::from).collect(),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tex(wrap: Wrap) -> Texture {
        // 2x2: top row red, green; bottom row blue, white
        Texture {
            width: 2,
            height: 2,
            texels: vec![Vec3::X, Vec3::Y, Vec3::Z, Vec3::ONE],
            wrap: (wrap, wrap),
            scale: Vec3::ONE,
            bias: Vec3::ZERO,
        }
    }

    #[test]
    fn st_origin_is_bottom_left() {
        let t = tex(Wrap::Clamp);
        assert_eq!(t.eval(Vec2::new(0.25, 0.75)), Vec3::X); // top-left texel centre
        assert_eq!(t.eval(Vec2::new(0.25, 0.25)), Vec3::Z); // bottom-left
        assert_eq!(t.eval(Vec2::new(0.75, 0.25)), Vec3::ONE);
    }

    #[test]
    fn wrap_modes() {
        assert_eq!(tex(Wrap::Repeat).eval(Vec2::new(1.25, 0.75)), Vec3::X);
        assert_eq!(tex(Wrap::Black).eval(Vec2::new(3.0, 3.0)), Vec3::ZERO);
        assert_eq!(Wrap::Mirror.index(-1, 4), Some(0));
        assert_eq!(Wrap::Mirror.index(4, 4), Some(3));
    }

    #[test]
    fn loads_the_checker_fixture() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/textures/checker.png");
        let t = Texture::load(&TextureRef {
            file: path,
            wrap_s: "repeat".into(),
            wrap_t: "repeat".into(),
            scale: [1.0; 4],
            bias: [0.0; 4],
        })
        .unwrap();
        // top-left check is light (0.8 linear)
        let top_left = t.eval(Vec2::new(1.0 / 32.0, 1.0 - 1.0 / 32.0));
        assert!((top_left.x - 0.8).abs() < 0.01, "{top_left:?}");
    }
}
