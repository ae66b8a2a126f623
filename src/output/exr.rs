//! EXR frames: beauty as `R`, `G`, `B` and every AOV as dotted channels of one
//! part (`N.X`, `N.Y`, `N.Z`, `Z`, `objectId`, ...), float32, compressed
//! losslessly as asked (ZIP by default).

use std::path::Path;

use exr::prelude::*;
use std::result::Result;

use super::{write_atomically, FrameImage, OutputError};

fn channel_name(aov: &str, component: &str) -> String {
    if component.is_empty() {
        aov.to_string()
    } else {
        format!("{aov}.{component}")
    }
}

/// How a frame's EXR is compressed: the file format's lossless schemes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum ExrCompression {
    /// Deflate over blocks of 16 scanlines (what most renderers write).
    #[default]
    Zip,
    /// Deflate scanline by scanline.
    Zips,
    /// Run-length: a fraction of ZIP's CPU for larger files.
    Rle,
    /// Wavelet and Huffman coding.
    Piz,
    /// Stored as is.
    None,
}

impl ExrCompression {
    fn scheme(self) -> Compression {
        match self {
            ExrCompression::Zip => Compression::ZIP16,
            ExrCompression::Zips => Compression::ZIP1,
            ExrCompression::Rle => Compression::RLE,
            ExrCompression::Piz => Compression::PIZ,
            ExrCompression::None => Compression::Uncompressed,
        }
    }
}

/// Writes `image` (beauty + AOVs) to `path` atomically, ZIP-compressed.
pub fn write_frame(path: &Path, image: &FrameImage) -> Result<(), OutputError> {
    write_frame_with(path, image, ExrCompression::default())
}

/// [`write_frame`] with the compression `compression`.
pub fn write_frame_with(
    path: &Path,
    image: &FrameImage,
    compression: ExrCompression,
) -> Result<(), OutputError> {
    let (w, h) = (image.width, image.height);
    let mut channels: Vec<AnyChannel<FlatSamples>> = (0..3)
        .map(|c| {
            let name = ["R", "G", "B"][c];
            AnyChannel::new(
                name,
                FlatSamples::F32(image.rgb.iter().map(|p| p[c]).collect()),
            )
        })
        .collect();
    for aov in &image.aovs {
        let n = aov.components.len();
        for (c, component) in aov.components.iter().enumerate() {
            let data: Vec<f32> = aov.data.iter().skip(c).step_by(n).copied().collect();
            channels.push(AnyChannel::new(
                channel_name(&aov.name, component).as_str(),
                FlatSamples::F32(data),
            ));
        }
    }
    let layer = Layer::new(
        (w, h),
        LayerAttributes::default(),
        Encoding {
            compression: compression.scheme(),
            ..Encoding::SMALL_LOSSLESS
        },
        AnyChannels::sort(SmallVec::from_vec(channels)),
    );
    write_atomically(path, |tmp| {
        Image::from_layer(layer)
            .write()
            .to_file(tmp)
            .map_err(|e| e.to_string())
    })
}

/// An image's channels by name, for comparison tools and tests.
pub struct ExrChannels {
    pub width: usize,
    pub height: usize,
    pub channels: Vec<(String, Vec<f32>)>,
}

impl ExrChannels {
    pub fn get(&self, name: &str) -> Option<&[f32]> {
        self.channels
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, d)| d.as_slice())
    }

    /// The beauty as RGB triples; errors if a channel is missing.
    pub fn rgb(&self, path: &Path) -> Result<Vec<[f32; 3]>, OutputError> {
        let get = |n: &str| {
            self.get(n).ok_or_else(|| OutputError::Read {
                path: path.to_path_buf(),
                message: format!("no {n} channel"),
            })
        };
        let (r, g, b) = (get("R")?, get("G")?, get("B")?);
        Ok((0..r.len()).map(|i| [r[i], g[i], b[i]]).collect())
    }
}

/// Reads every channel of the first layer of an EXR.
pub fn read_channels(path: &Path) -> Result<ExrChannels, OutputError> {
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .map_err(|e| OutputError::Read {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
    let layer = image.layer_data;
    let size = layer.size;
    let channels = layer
        .channel_data
        .list
        .iter()
        .map(|c| (c.name.to_string(), c.sample_data.values_as_f32().collect()))
        .collect();
    Ok(ExrChannels {
        width: size.0,
        height: size.1,
        channels,
    })
}

/// Checks the size every layer of an EXR's header claims, reading only the
/// header; a header that does not parse is left to the full read to report.
pub fn check_exr_size(path: &Path) -> Result<(), String> {
    match exr::meta::MetaData::read_from_file(path, false) {
        Ok(meta) => meta
            .headers
            .iter()
            .try_for_each(|h| super::check_image_size(h.layer_size.width(), h.layer_size.height())),
        Err(_) => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::Aov;

    #[test]
    fn round_trip_with_aovs() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.exr");
        let mut img = FrameImage::new(3, 2);
        for (i, p) in img.rgb.iter_mut().enumerate() {
            *p = [i as f32, 0.5, -1.0];
        }
        img.aovs
            .push(Aov::scalar("Z", (0..6).map(|i| i as f32 * 2.0).collect()));
        img.aovs
            .push(Aov::vector("N", (0..18).map(|i| i as f32).collect()));
        write_frame(&path, &img).unwrap();
        let back = read_channels(&path).unwrap();
        assert_eq!((back.width, back.height), (3, 2));
        assert_eq!(back.rgb(&path).unwrap(), img.rgb);
        assert_eq!(back.get("Z").unwrap(), &[0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        assert_eq!(back.get("N.Y").unwrap(), &[1.0, 4.0, 7.0, 10.0, 13.0, 16.0]);
        // no temporary left behind
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn every_compression_round_trips_bit_for_bit() {
        let dir = tempfile::tempdir().unwrap();
        let mut img = FrameImage::new(37, 21);
        for (i, p) in img.rgb.iter_mut().enumerate() {
            *p = [(i as f32 * 0.37).sin() * 7.0, 0.5, i as f32 * 1e-3];
        }
        img.aovs.push(Aov::scalar(
            "Z",
            (0..37 * 21).map(|i| 1.0 / (i as f32 + 0.5)).collect(),
        ));
        for c in <ExrCompression as clap::ValueEnum>::value_variants() {
            let path = dir.path().join(format!("{c:?}.exr"));
            write_frame_with(&path, &img, *c).unwrap();
            let back = read_channels(&path).unwrap();
            assert_eq!(back.rgb(&path).unwrap(), img.rgb, "{c:?}");
            assert_eq!(back.get("Z").unwrap(), &img.aovs[0].data[..], "{c:?}");
        }
    }

    #[test]
    fn unwritable_path_is_a_clear_error() {
        let img = FrameImage::new(1, 1);
        let err = write_frame(Path::new("/proc/fresco-denied/x.exr"), &img).unwrap_err();
        assert!(
            err.to_string().contains("/proc/fresco-denied/x.exr"),
            "{err}"
        );
    }
}
