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

/// Default linear exposure of the PNG preview: about 1 for a clear daytime zenith.
pub fn default_exposure(units: Units) -> f64 {
    match units {
        Units::Luminance => 1.0 / 8000.0,
        Units::Radiance => 8.0,
    }
}

/// Encodes the map. `exposure` matters only for PNG.
pub fn encode(map: &EnvMap, format: Format, exposure: f64) -> Result<Vec<u8>, String> {
    match format {
        Format::Exr => encode_exr(map),
        Format::Hdr => encode_hdr(map),
        Format::Png => encode_png(map, exposure),
    }
}

/// OpenEXR, three f32 channels, uncompressed: f32 sky data has no runs for RLE to save, and
/// ZIP costs more than a cold map's whole latency budget (docs/accuracy.md, "Measurements
/// behind the design").
pub fn encode_exr(map: &EnvMap) -> Result<Vec<u8>, String> {
    use exr::prelude::*;
    let w = map.width;
    let channels = SpecificChannels::rgb(|Vec2(x, y): Vec2<usize>| {
        let p = map.pixels[y * w + x];
        (p[0], p[1], p[2])
    });
    let encoding = Encoding {
        compression: Compression::Uncompressed,
        blocks: Blocks::ScanLines,
        line_order: LineOrder::Increasing,
    };
    let layer = Layer::new(
        (map.width, map.height),
        LayerAttributes::default(),
        encoding,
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

/// Radiance RGBE.
pub fn encode_hdr(map: &EnvMap) -> Result<Vec<u8>, String> {
    let px: Vec<image::Rgb<f32>> = map.pixels.iter().map(|&p| image::Rgb(p)).collect();
    let mut buf = Vec::new();
    image::codecs::hdr::HdrEncoder::new(&mut buf)
        .encode(&px, map.width, map.height)
        .map_err(|e| format!("hdr: {e}"))?;
    Ok(buf)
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
