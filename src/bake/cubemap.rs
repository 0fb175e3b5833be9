//! Cube maps: six square faces baked from the sky per texel direction, in the OpenGL / glTF
//! order and orientation, a horizontal-cross image of them, and a multi-part OpenEXR writer.
//!
//! Face k's texel (i, j), row j = 0 at the top, has `a = 2(i + ½)/n − 1` (left → right) and
//! `b = 2(j + ½)/n − 1` (top → bottom), and looks along (OpenGL 4.6 §8.13, table 8.19, with
//! t growing downward as an image's rows do):
//!
//! | face | direction | right | up | in the design frame |
//! |---|---|---|---|---|
//! | +X `px` | (1, −b, −a) | −Z | +Y | looks east, right is north |
//! | −X `nx` | (−1, −b, a) | +Z | +Y | looks west, right is south |
//! | +Y `py` | (a, 1, b) | +X | −Z | looks up, top edge north, right east |
//! | −Y `ny` | (a, −1, −b) | +X | +Z | looks down, top edge south, right east |
//! | +Z `pz` | (a, −b, 1) | +X | +Y | looks south, right is east |
//! | −Z `nz` | (−a, −b, −1) | −X | +Y | looks north, right is west |

use super::EnvMap;
use super::encode::ExrOptions;
use super::sky::Sky;
use crate::lut::LutSet;
use crate::render::request::Scene;
use glam::DVec3;
use rayon::prelude::*;

/// The part names of the faces, in order.
pub const FACE_NAMES: [&str; 6] = ["px", "nx", "py", "ny", "pz", "nz"];

/// Six square faces of `size × size` texels, row 0 at the top, in [`FACE_NAMES`] order.
#[derive(Clone, Debug, PartialEq)]
pub struct CubeMap {
    pub size: usize,
    pub faces: Vec<Vec<[f32; 3]>>,
}

/// The (unnormalised) direction at face coordinates a, b ∈ [−1, 1] (module table).
#[inline]
pub fn face_vector(face: usize, a: f64, b: f64) -> DVec3 {
    match face {
        0 => DVec3::new(1.0, -b, -a),
        1 => DVec3::new(-1.0, -b, a),
        2 => DVec3::new(a, 1.0, b),
        3 => DVec3::new(a, -1.0, -b),
        4 => DVec3::new(a, -b, 1.0),
        _ => DVec3::new(-a, -b, -1.0),
    }
}

/// The unit direction through the centre of texel (i, j) of a face `n` texels wide.
#[inline]
pub fn texel_direction(face: usize, i: usize, j: usize, n: usize) -> DVec3 {
    let a = 2.0 * (i as f64 + 0.5) / n as f64 - 1.0;
    let b = 2.0 * (j as f64 + 0.5) / n as f64 - 1.0;
    face_vector(face, a, b).normalize()
}

/// The face a direction falls on and its coordinates (a, b) ∈ [−1, 1] there (the inverse of
/// [`face_vector`]).
#[inline]
pub fn face_coords(d: DVec3) -> (usize, f64, f64) {
    let (ax, ay, az) = (d.x.abs(), d.y.abs(), d.z.abs());
    if ax >= ay && ax >= az {
        if d.x > 0.0 {
            (0, -d.z / ax, -d.y / ax)
        } else {
            (1, d.z / ax, -d.y / ax)
        }
    } else if ay >= az {
        if d.y > 0.0 {
            (2, d.x / ay, d.z / ay)
        } else {
            (3, d.x / ay, -d.z / ay)
        }
    } else if d.z > 0.0 {
        (4, d.x / az, -d.y / az)
    } else {
        (5, -d.x / az, -d.y / az)
    }
}

/// Solid angle of texel (i, j) of a face `n` texels wide: the exact area of its square on the
/// cube projected onto the sphere, `Σ ± atan(ab / √(a² + b² + 1))` over its corners.
pub fn texel_solid_angle(i: usize, j: usize, n: usize) -> f64 {
    let f = |a: f64, b: f64| (a * b).atan2((a * a + b * b + 1.0).sqrt());
    let c = |k: usize| 2.0 * k as f64 / n as f64 - 1.0;
    let (a0, a1, b0, b1) = (c(i), c(i + 1), c(j), c(j + 1));
    f(a1, b1) - f(a0, b1) - f(a1, b0) + f(a0, b0)
}

impl CubeMap {
    /// Bilinear lookup along `d` within the face it falls on (edges clamped to the face).
    pub fn sample(&self, d: DVec3) -> [f32; 3] {
        let (face, a, b) = face_coords(d);
        let n = self.size;
        let x = ((a + 1.0) * 0.5 * n as f64 - 0.5).clamp(0.0, (n - 1) as f64);
        let y = ((b + 1.0) * 0.5 * n as f64 - 0.5).clamp(0.0, (n - 1) as f64);
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(n - 1), (y0 + 1).min(n - 1));
        let (wx, wy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
        let px = &self.faces[face];
        let at = |i: usize, j: usize| px[j * n + i];
        let mut out = [0.0f32; 3];
        for (k, o) in out.iter_mut().enumerate() {
            let top = at(x0, y0)[k] * (1.0 - wx) + at(x1, y0)[k] * wx;
            let bottom = at(x0, y1)[k] * (1.0 - wx) + at(x1, y1)[k] * wx;
            *o = top * (1.0 - wy) + bottom * wy;
        }
        out
    }

    /// The next level down: each texel the mean of the 2 × 2 it covers (a face of odd or unit
    /// size keeps its last row and column alone).
    pub fn half(&self) -> CubeMap {
        let n = self.size;
        let m = (n / 2).max(1);
        let faces = self
            .faces
            .iter()
            .map(|f| {
                let mut out = vec![[0.0f32; 3]; m * m];
                for j in 0..m {
                    for i in 0..m {
                        let mut sum = [0.0f32; 3];
                        let mut count = 0.0f32;
                        for (di, dj) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                            let (x, y) = (2 * i + di, 2 * j + dj);
                            if x < n && y < n {
                                let p = f[y * n + x];
                                for k in 0..3 {
                                    sum[k] += p[k];
                                }
                                count += 1.0;
                            }
                        }
                        out[j * m + i] = sum.map(|s| s / count);
                    }
                }
                out
            })
            .collect();
        CubeMap { size: m, faces }
    }

    /// A horizontal cross, `4n × 3n`: +Y above +Z; −X, +Z, +X, −Z across the middle; −Y below
    /// +Z; the six empty squares black. Every shared edge of two faces touches in the image.
    pub fn cross(&self) -> EnvMap {
        let n = self.size;
        let (width, height) = (4 * n, 3 * n);
        let mut pixels = vec![[0.0f32; 3]; width * height];
        // (face, column, row) of each square.
        let places = [
            (0, 2, 1),
            (1, 0, 1),
            (2, 1, 0),
            (3, 1, 2),
            (4, 1, 1),
            (5, 3, 1),
        ];
        for (face, col, row) in places {
            for j in 0..n {
                let start = (row * n + j) * width + col * n;
                pixels[start..start + n].copy_from_slice(&self.faces[face][j * n..(j + 1) * n]);
            }
        }
        EnvMap {
            width,
            height,
            pixels,
        }
    }
}

/// Bakes the six faces of `scene`'s sky, `size` texels square, each texel from its own
/// direction through the sky's sky-view path (not resampled from an equirectangular map).
pub fn bake_cubemap(lut: &LutSet, scene: &Scene, size: usize) -> CubeMap {
    let sky = Sky::new(lut, scene, scene.sun_disc);
    let n = size.max(1);
    let faces = (0..6)
        .map(|face| {
            let mut px = vec![[0.0f32; 3]; n * n];
            px.par_chunks_mut(n).enumerate().for_each_init(
                || sky.scratch(),
                |s, (j, row)| {
                    for (i, p) in row.iter_mut().enumerate() {
                        *p = sky.pixel(texel_direction(face, i, j, n), s);
                    }
                },
            );
            px
        })
        .collect();
    CubeMap { size: n, faces }
}

/// One named part of a multi-part EXR, row 0 at the top.
pub struct Part<'a> {
    pub name: String,
    pub width: usize,
    pub height: usize,
    pub pixels: &'a [[f32; 3]],
}

/// A multi-part OpenEXR (one part per entry, each with its own name and size; three channels,
/// f32 or half floats, compressed as `options` say — uncompressed by default, like the
/// single-part maps).
pub fn encode_exr_parts(parts: &[Part], options: ExrOptions) -> Result<Vec<u8>, String> {
    if options.half {
        write_parts(parts, options, |p: [f32; 3]| {
            p.map(super::encode::half_sample)
        })
    } else {
        write_parts(parts, options, |p: [f32; 3]| p)
    }
}

fn write_parts<T>(
    parts: &[Part],
    options: ExrOptions,
    sample: impl Fn([f32; 3]) -> [T; 3] + Sync + Copy,
) -> Result<Vec<u8>, String>
where
    T: exr::prelude::IntoSample + Copy,
{
    use exr::prelude::*;
    let layers: Vec<_> = parts
        .iter()
        .map(|p| {
            let w = p.width;
            let channels = SpecificChannels::rgb(move |Vec2(x, y): Vec2<usize>| {
                let [r, g, b] = sample(p.pixels[y * w + x]);
                (r, g, b)
            });
            Layer::new(
                (p.width, p.height),
                LayerAttributes::named(p.name.as_str()),
                options.encoding(),
                channels,
            )
        })
        .collect();
    let w = parts.iter().map(|p| p.width).max().unwrap_or(1);
    let h = parts.iter().map(|p| p.height).max().unwrap_or(1);
    let image = Image::from_layers(
        ImageAttributes::new(IntegerBounds::from_dimensions((w, h))),
        layers,
    );
    let mut buf = std::io::Cursor::new(Vec::new());
    image
        .write()
        .to_buffered(&mut buf)
        .map_err(|e| format!("exr: {e}"))?;
    Ok(buf.into_inner())
}

/// The faces as a multi-part EXR with parts `px nx py ny pz nz` (+ `suffix`).
pub fn cube_parts<'a>(cube: &'a CubeMap, suffix: &str) -> Vec<Part<'a>> {
    cube.faces
        .iter()
        .zip(FACE_NAMES)
        .map(|(f, name)| Part {
            name: format!("{name}{suffix}"),
            width: cube.size,
            height: cube.size,
            pixels: f,
        })
        .collect()
}
