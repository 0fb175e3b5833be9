//! Encoders: OpenEXR (f32 RGB), Radiance RGBE (.hdr), and a tone-mapped PNG preview.

use super::EnvMap;
use crate::render::units::Units;
use serde::{Deserialize, Serialize};
use std::io::Cursor;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    Exr,
    Hdr,
    Png,
}

impl Format {
    pub fn parse(s: &str) -> Option<Format> {
        match s {
            "exr" => Some(Format::Exr),
            "hdr" => Some(Format::Hdr),
            "png" => Some(Format::Png),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Format::Exr => "exr",
            Format::Hdr => "hdr",
            Format::Png => "png",
        }
    }

    pub fn content_type(self) -> &'static str {
        match self {
            Format::Exr => "image/x-exr",
            Format::Hdr => "image/vnd.radiance",
            Format::Png => "image/png",
        }
    }

    /// The format named by a file's extension.
    pub fn from_path(p: &std::path::Path) -> Option<Format> {
        Format::parse(&p.extension()?.to_str()?.to_ascii_lowercase())
    }
}

/// How an OpenEXR is written: its compression and whether its samples are half floats.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct ExrOptions {
    #[serde(default)]
    pub compression: ExrCompression,
    #[serde(default)]
    pub half: bool,
}

/// The EXR compressions offered: none (the fastest to write and read), ZIP (lossless,
/// 16-line blocks) and PIZ (lossless wavelet). Sizes and times: docs/accuracy.md.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ExrCompression {
    #[default]
    None,
    Zip,
    Piz,
}

impl ExrCompression {
    pub fn parse(s: &str) -> Option<ExrCompression> {
        match s {
            "none" => Some(ExrCompression::None),
            "zip" => Some(ExrCompression::Zip),
            "piz" => Some(ExrCompression::Piz),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            ExrCompression::None => "none",
            ExrCompression::Zip => "zip",
            ExrCompression::Piz => "piz",
        }
    }

    fn exr(self) -> exr::compression::Compression {
        use exr::compression::Compression;
        match self {
            ExrCompression::None => Compression::Uncompressed,
            ExrCompression::Zip => Compression::ZIP16,
            ExrCompression::Piz => Compression::PIZ,
        }
    }
}

impl ExrOptions {
    /// The encoding of every part: scan lines in increasing order, this compression.
    pub(super) fn encoding(self) -> exr::prelude::Encoding {
        use exr::prelude::*;
        Encoding {
            compression: self.compression.exr(),
            blocks: Blocks::ScanLines,
            line_order: LineOrder::Increasing,
        }
    }
}

/// Default linear exposure of the PNG preview: about 1 for a clear daytime zenith.
pub fn default_exposure(units: Units) -> f64 {
    match units {
        Units::Luminance => 1.0 / 8000.0,
        Units::Radiance => 8.0,
    }
}

/// Encodes the map. `exposure` matters only for PNG, `exr` only for EXR.
pub fn encode(
    map: &EnvMap,
    format: Format,
    exposure: f64,
    exr: ExrOptions,
) -> Result<Vec<u8>, String> {
    match format {
        Format::Exr => encode_exr_with(map, exr),
        Format::Hdr => encode_hdr(map),
        Format::Png => encode_png(map, exposure),
    }
}

/// OpenEXR, three f32 channels, uncompressed (the default: f32 sky data has no runs for RLE
/// to save, and ZIP costs more than a cold map's whole latency budget, docs/accuracy.md).
pub fn encode_exr(map: &EnvMap) -> Result<Vec<u8>, String> {
    encode_exr_with(map, ExrOptions::default())
}

/// OpenEXR with the given compression, in f32 or half-float samples.
pub fn encode_exr_with(map: &EnvMap, options: ExrOptions) -> Result<Vec<u8>, String> {
    if options.compression == ExrCompression::None {
        return Ok(if options.half {
            super::exr_raw::uncompressed(map, |x| half_sample(x).to_bits().to_le_bytes())
        } else {
            super::exr_raw::uncompressed(map, f32::to_le_bytes)
        });
    }
    let w = map.width;
    let at = |x: usize, y: usize| map.pixels[y * w + x];
    if options.half {
        write_exr(map, options, |x, y| at(x, y).map(half_sample))
    } else {
        write_exr(map, options, at)
    }
}

/// A half-float sample, saturating at the largest finite half (65 504) instead of overflowing
/// to infinity: the brightest sky near a hazy sun can pass it, the sun's disc always does (the
/// request refuses the disc with half floats).
pub fn half_sample(x: f32) -> exr::prelude::f16 {
    exr::prelude::f16::from_f32(x.min(exr::prelude::f16::MAX.to_f32()))
}

/// One RGB layer of samples `pixel(x, y)` (f32 or f16).
fn write_exr<T>(
    map: &EnvMap,
    options: ExrOptions,
    pixel: impl Fn(usize, usize) -> [T; 3] + Sync,
) -> Result<Vec<u8>, String>
where
    T: exr::prelude::IntoSample + Copy,
{
    use exr::prelude::*;
    let channels = SpecificChannels::rgb(|Vec2(x, y): Vec2<usize>| {
        let [r, g, b] = pixel(x, y);
        (r, g, b)
    });
    let layer = Layer::new(
        (map.width, map.height),
        LayerAttributes::default(),
        options.encoding(),
        channels,
    );
    let image = Image::from_layer(layer);
    let mut buf = Cursor::new(Vec::new());
    image
        .write()
        .to_buffered(&mut buf)
        .map_err(|e| format!("exr: {e}"))?;
    Ok(buf.into_inner())
}

/// Radiance RGBE, run-length encoded ([`super::hdr_raw`]).
pub fn encode_hdr(map: &EnvMap) -> Result<Vec<u8>, String> {
    Ok(super::hdr_raw::encode(map))
}

/// Tone map for the preview: `1 − e^{−k·x}` per channel (a soft shoulder that never clips
/// abruptly), then the sRGB transfer function.
#[inline]
pub fn tone_map(x: f32, exposure: f32) -> u8 {
    let v = 1.0 - (-(x.max(0.0) * exposure)).exp();
    let s = if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    };
    (s.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}

/// 8-bit sRGB PNG of the tone-mapped map.
pub fn encode_png(map: &EnvMap, exposure: f64) -> Result<Vec<u8>, String> {
    use image::ImageEncoder;
    let e = exposure as f32;
    let bytes: Vec<u8> = map
        .pixels
        .iter()
        .flat_map(|p| [tone_map(p[0], e), tone_map(p[1], e), tone_map(p[2], e)])
        .collect();
    let mut buf = Vec::new();
    image::codecs::png::PngEncoder::new(&mut buf)
        .write_image(
            &bytes,
            map.width as u32,
            map.height as u32,
            image::ExtendedColorType::Rgb8,
        )
        .map_err(|e| format!("png: {e}"))?;
    Ok(buf)
}
