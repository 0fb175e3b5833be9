//! Radiance RGBE (`.hdr`), written straight from a map's pixels.
//!
//! Each pixel is a shared exponent and three 8-bit mantissas (Ward, "Real Pixels", Graphics
//! Gems II): with `v` the largest component and `v = m · 2^e`, m ∈ [½, 1), the mantissas are
//! `⌊c · 256 / 2^e⌋` and the exponent byte `e + 128`. Scan lines are stored in the "new" run-
//! length form with literal runs only: a line is `2, 2, width` then each of the four
//! components of every pixel in turn, in chunks of at most 128 bytes each led by its length.
//! (A flat line whose first pixel begins 2, 2 would be read as run-length encoded; literal
//! chunks have no such ambiguity, and their length depends on the width alone, so every line
//! has a known place and the lines are filled in parallel.) Sky data has few runs worth the
//! search; the file is 4 bytes per pixel plus 4 per line and 1 per 128 bytes.

use super::EnvMap;
use rayon::prelude::*;

/// Longest literal chunk of the run-length form.
const CHUNK: usize = 128;

/// The RGBE bytes of one linear RGB pixel (negative components as 0, as RGBE cannot hold
/// them).
#[inline]
pub fn rgbe(px: [f32; 3]) -> [u8; 4] {
    let v = px[0].max(px[1]).max(px[2]);
    if v.is_nan() || v < 1e-32 {
        return [0; 4];
    }
    let v = v.min(f32::MAX);
    // v = m · 2^e with m ∈ [½, 1): e = ⌊log₂ v⌋ + 1, from the float's exponent bits (v is a
    // normal float here).
    let e = ((v.to_bits() >> 23) & 0xff) as i32 - 126;
    let scale = 256.0 * 2f32.powi(-e);
    let m = |c: f32| (c.max(0.0) * scale).min(255.0) as u8;
    [m(px[0]), m(px[1]), m(px[2]), (e + 128).clamp(0, 255) as u8]
}

/// Bytes of one encoded scan line of `width` pixels.
fn line_bytes(width: usize) -> usize {
    4 + 4 * (width + width.div_ceil(CHUNK))
}

/// The map as a Radiance RGBE file.
pub fn encode(map: &EnvMap) -> Vec<u8> {
    let (w, h) = (map.width, map.height);
    let head = format!("#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {h} +X {w}\n");
    let line = line_bytes(w);
    let mut out = vec![0u8; head.len() + line * h];
    out[..head.len()].copy_from_slice(head.as_bytes());
    out[head.len()..]
        .par_chunks_mut(line)
        .zip(map.pixels.par_chunks(w.max(1)))
        .for_each(|(dst, row)| {
            dst[..4].copy_from_slice(&[2, 2, (w >> 8) as u8, (w & 0xff) as u8]);
            let pixels: Vec<[u8; 4]> = row.iter().map(|p| rgbe(*p)).collect();
            let mut at = 4;
            for c in 0..4 {
                for chunk in pixels.chunks(CHUNK) {
                    dst[at] = chunk.len() as u8;
                    at += 1;
                    for px in chunk {
                        dst[at] = px[c];
                        at += 1;
                    }
                }
            }
        });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The `image` crate reads the file back: every sample within one mantissa step of its
    /// value (RGBE rounds down to a multiple of 2^(e−8)).
    #[test]
    fn the_image_crate_reads_it_back() {
        // 300 wide: lines of three chunks, the last short.
        let (w, h) = (300, 3);
        let pixels: Vec<[f32; 3]> = (0..w * h)
            .map(|i| {
                let x = i as f32;
                [x * 3.7 + 0.01, 2.0e4 - x, (x * 0.1).sin().abs() * 1e-3]
            })
            .collect();
        let map = EnvMap {
            width: w,
            height: h,
            pixels,
        };
        let bytes = encode(&map);
        let decoder =
            image::codecs::hdr::HdrDecoder::new(std::io::Cursor::new(&bytes)).expect("header");
        let meta = decoder.metadata();
        assert_eq!((meta.width as usize, meta.height as usize), (w, h));
        let img = image::DynamicImage::from_decoder(decoder).expect("pixels");
        let got = img.to_rgb32f();
        for (k, p) in map.pixels.iter().enumerate() {
            let g = got.get_pixel((k % w) as u32, (k / w) as u32).0;
            let step = p[0].max(p[1]).max(p[2]) / 128.0;
            for c in 0..3 {
                assert!(
                    g[c] <= p[c] + 1e-6 * p[c] && p[c] - g[c] <= step,
                    "pixel {k}: {g:?} vs {p:?}"
                );
            }
        }
    }

    #[test]
    fn dark_negative_and_huge_pixels_are_held() {
        assert_eq!(rgbe([0.0, 0.0, 0.0]), [0, 0, 0, 0]);
        assert_eq!(rgbe([-1.0, -2.0, -3.0]), [0, 0, 0, 0]);
        assert_eq!(rgbe([f32::NAN, 0.0, 0.0]), [0, 0, 0, 0]);
        // 1.0 = 0.5 · 2¹: mantissa 128, exponent byte 129.
        assert_eq!(rgbe([1.0, 0.5, -1.0]), [128, 64, 0, 129]);
        let big = rgbe([f32::INFINITY, 1.0, 1.0]);
        assert_eq!(big[0], 255);
    }
}
