//! Uncompressed scan-line OpenEXR, written straight from a map's pixels.
//!
//! Without compression an OpenEXR file is a header, a table of block offsets and one block per
//! scan line holding its y, its byte count and the line's samples channel by channel (B, G, R:
//! channels are stored in alphabetical order). Every block's place is known before any is
//! written, so the lines are filled in parallel into one buffer, with no intermediate image;
//! the `exr` crate (which goes through its own image and block structures) writes the
//! compressed variants. Layout: the OpenEXR file layout document ("Technical Introduction",
//! "OpenEXR File Layout"), scan-line single-part files, version 2.

use super::EnvMap;
use rayon::prelude::*;

/// `pixel_type` of the channel list: 1 half, 2 float.
fn pixel_type(bytes: usize) -> i32 {
    if bytes == 2 { 1 } else { 2 }
}

/// One header attribute: name, type name, size and value.
fn attribute(out: &mut Vec<u8>, name: &str, kind: &str, value: &[u8]) {
    out.extend_from_slice(name.as_bytes());
    out.push(0);
    out.extend_from_slice(kind.as_bytes());
    out.push(0);
    out.extend_from_slice(&(value.len() as i32).to_le_bytes());
    out.extend_from_slice(value);
}

/// The header of a `width × height` RGB image with `bytes`-byte samples.
fn header(width: usize, height: usize, bytes: usize) -> Vec<u8> {
    let mut h = Vec::with_capacity(512);
    h.extend_from_slice(&[0x76, 0x2f, 0x31, 0x01]); // magic number
    h.extend_from_slice(&2u32.to_le_bytes()); // version 2: single-part scan lines
    let mut channels = Vec::new();
    for name in ["B", "G", "R"] {
        channels.extend_from_slice(name.as_bytes());
        channels.push(0);
        channels.extend_from_slice(&pixel_type(bytes).to_le_bytes());
        channels.extend_from_slice(&[0, 0, 0, 0]); // pLinear, reserved
        channels.extend_from_slice(&1i32.to_le_bytes()); // x sampling
        channels.extend_from_slice(&1i32.to_le_bytes()); // y sampling
    }
    channels.push(0);
    attribute(&mut h, "channels", "chlist", &channels);
    attribute(&mut h, "compression", "compression", &[0]); // NO_COMPRESSION
    let mut window = Vec::with_capacity(16);
    for v in [0, 0, width as i32 - 1, height as i32 - 1] {
        window.extend_from_slice(&v.to_le_bytes());
    }
    attribute(&mut h, "dataWindow", "box2i", &window);
    attribute(&mut h, "displayWindow", "box2i", &window);
    attribute(&mut h, "lineOrder", "lineOrder", &[0]); // INCREASING_Y
    attribute(&mut h, "pixelAspectRatio", "float", &1f32.to_le_bytes());
    attribute(&mut h, "screenWindowCenter", "v2f", &[0; 8]);
    attribute(&mut h, "screenWindowWidth", "float", &1f32.to_le_bytes());
    h.push(0); // end of the header
    h
}

/// The map as an uncompressed OpenEXR whose samples are `sample(x)` (little-endian, 2 or 4
/// bytes: half or float).
pub fn uncompressed<const B: usize>(
    map: &EnvMap,
    sample: impl Fn(f32) -> [u8; B] + Sync,
) -> Vec<u8> {
    let (w, h) = (map.width, map.height);
    let head = header(w, h, B);
    let data = 3 * B * w;
    let line = 8 + data;
    let start = head.len() + 8 * h;
    let mut out = vec![0u8; start + line * h];
    out[..head.len()].copy_from_slice(&head);
    for (y, slot) in out[head.len()..start].chunks_exact_mut(8).enumerate() {
        slot.copy_from_slice(&((start + y * line) as u64).to_le_bytes());
    }
    out[start..]
        .par_chunks_mut(line)
        .zip(map.pixels.par_chunks(w.max(1)))
        .enumerate()
        .for_each(|(y, (block, row))| {
            block[..4].copy_from_slice(&(y as i32).to_le_bytes());
            block[4..8].copy_from_slice(&(data as i32).to_le_bytes());
            // B, G, R: the channels in the header's (alphabetical) order.
            for (k, channel) in block[8..].chunks_exact_mut(B * w).enumerate() {
                let c = 2 - k;
                for (dst, px) in channel.chunks_exact_mut(B).zip(row) {
                    dst.copy_from_slice(&sample(px[c]));
                }
            }
        });
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bake::encode::half_sample;

    /// The `exr` crate reads the file back: every sample where it was written, in f32 and in
    /// half floats.
    #[test]
    fn the_exr_crate_reads_it_back() {
        let (w, h) = (12, 5);
        let pixels: Vec<[f32; 3]> = (0..w * h)
            .map(|i| [i as f32 * 0.5, 1000.0 + i as f32, -(i as f32) * 1e-3])
            .collect();
        let map = EnvMap {
            width: w,
            height: h,
            pixels,
        };
        for half in [false, true] {
            let bytes = if half {
                uncompressed(&map, |x| half_sample(x).to_bits().to_le_bytes())
            } else {
                uncompressed(&map, f32::to_le_bytes)
            };
            let image = read_rgb(&bytes);
            let (got_w, got) = image.expect("readable");
            assert_eq!(got.len(), w * h);
            assert_eq!(got_w, w);
            for (g, p) in got.iter().zip(&map.pixels) {
                for c in 0..3 {
                    let want = if half {
                        half_sample(p[c]).to_f32()
                    } else {
                        p[c]
                    };
                    assert_eq!(g[c], want, "half {half}");
                }
            }
        }
    }

    /// Reads every pixel's RGB of the first layer with the `exr` crate.
    fn read_rgb(bytes: &[u8]) -> Result<(usize, Vec<[f32; 3]>), String> {
        use exr::prelude::*;
        let image = read()
            .no_deep_data()
            .largest_resolution_level()
            .rgb_channels(
                |size, _| (size.width(), vec![[0.0f32; 3]; size.area()]),
                |(w, px): &mut (usize, Vec<[f32; 3]>), pos, (r, g, b): (f32, f32, f32)| {
                    px[pos.y() * *w + pos.x()] = [r, g, b];
                },
            )
            .first_valid_layer()
            .all_attributes()
            .from_buffered(std::io::Cursor::new(bytes))
            .map_err(|e| e.to_string())?;
        Ok(image.layer_data.channel_data.pixels)
    }
}
