//! Radiance RGBE (`.hdr`), written straight from a map's pixels.
//!
//! Each pixel is a shared exponent and three 8-bit mantissas (Ward, "Real Pixels", Graphics
//! Gems II): with `v` the largest component and `v = m · 2^e`, m ∈ [½, 1), the mantissas are
//! `⌊c · 256 / 2^e⌋` and the exponent byte `e + 128`. Scan lines are stored in the "new"
//! run-length form: a line is `2, 2, width`, then each of the four components of every pixel
//! in turn as runs (`128 + n`, then the byte repeated n times, n ≤ 127) and literal chunks
//! (`n`, then n bytes, n ≤ 128). A sky is smooth, so its exponents and mantissas repeat along a
//! line, and runs make the file several times smaller than literal bytes would. Each line is
//! encoded on its own, the lines in parallel, and joined.

use super::EnvMap;
use rayon::prelude::*;

/// Longest literal chunk of the run-length form; longest run.
const CHUNK: usize = 128;
const RUN: usize = 127;
/// Shortest repeat written as a run (a shorter one costs no less as literals).
const MIN_RUN: usize = 4;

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

/// Length of the repeat of `d[0]` at the start of `d`, at most [`RUN`].
fn repeat(d: &[u8]) -> usize {
    d.iter().take(RUN).take_while(|&&b| b == d[0]).count()
}

/// One component of a scan line in the run-length form, appended to `out`.
fn run_length(d: &[u8], out: &mut Vec<u8>) {
    let mut i = 0;
    while i < d.len() {
        let run = repeat(&d[i..]);
        if run >= MIN_RUN {
            out.extend_from_slice(&[(128 + run) as u8, d[i]]);
            i += run;
            continue;
        }
        // Literal bytes up to the next run worth writing, or a full chunk.
        let start = i;
        while i < d.len() && i - start < CHUNK && (i == start || repeat(&d[i..]) < MIN_RUN) {
            i += 1;
        }
        out.push((i - start) as u8);
        out.extend_from_slice(&d[start..i]);
    }
}

/// One scan line: its marker and width, then each component run-length encoded. Lines the
/// run-length form cannot mark (narrower than 8 or wider than 32 767 pixels) are written
/// flat, as readers expect them.
fn encode_line(row: &[[f32; 3]]) -> Vec<u8> {
    let w = row.len();
    let pixels: Vec<[u8; 4]> = row.iter().map(|p| rgbe(*p)).collect();
    if !(8..=0x7fff).contains(&w) {
        return pixels.concat();
    }
    let mut out = Vec::with_capacity(4 + w);
    out.extend_from_slice(&[2, 2, (w >> 8) as u8, (w & 0xff) as u8]);
    let mut component = Vec::with_capacity(w);
    for c in 0..4 {
        component.clear();
        component.extend(pixels.iter().map(|p| p[c]));
        run_length(&component, &mut out);
    }
    out
}

/// The map as a Radiance RGBE file.
pub fn encode(map: &EnvMap) -> Vec<u8> {
    let (w, h) = (map.width, map.height);
    let head = format!("#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {h} +X {w}\n");
    let lines: Vec<Vec<u8>> = map.pixels.par_chunks(w.max(1)).map(encode_line).collect();
    let mut out = Vec::with_capacity(head.len() + lines.iter().map(Vec::len).sum::<usize>());
    out.extend_from_slice(head.as_bytes());
    for l in &lines {
        out.extend_from_slice(l);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The `image` crate reads the file back (runs and literals): every sample within one
    /// mantissa step of its value (RGBE rounds down to a multiple of 2^(e−8)).
    #[test]
    fn the_image_crate_reads_it_back() {
        // 300 wide: lines of three chunks, the last short.
        let (w, h) = (300, 3);
        // Ramps (literals), smooth stretches (runs) and a constant line.
        let pixels: Vec<[f32; 3]> = (0..w * h)
            .map(|i| {
                let x = (i % w) as f32;
                match i / w {
                    0 => [x * 3.7 + 0.01, 2.0e4 - x, (x * 0.1).sin().abs() * 1e-3],
                    1 => [1000.0 + (x / 50.0).floor(), 1000.0, 0.5 + (x / 7.0).floor()],
                    _ => [0.25, 0.25, 0.25],
                }
            })
            .collect();
        let map = EnvMap {
            width: w,
            height: h,
            pixels,
        };
        let bytes = encode(&map);
        // Runs: well under the 4 bytes a pixel of literals.
        assert!(bytes.len() < 3 * w * h, "{} bytes", bytes.len());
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
