//! Baked environment maps: equirectangular images of the sky and their encoders.

pub mod cubemap;
pub mod encode;
pub mod irradiance;
pub mod layout;
pub mod prefilter;
pub mod request;
pub mod sh;
pub mod sky;

use crate::atmosphere::spectrum::RGB_NM;
use crate::geometry::direction_from_angles;
use crate::geometry::ray_hits_sphere;
use crate::lut::LutSet;
use crate::lut::skyview::{relative_azimuth, zero_components};
use crate::render::request::Scene;
use crate::render::units::{UnitConverter, Units};
use crate::render::{Background, RadianceParts, Shader, radiance_groups};
use glam::{DVec3, Vec4};
use rayon::prelude::*;
use std::f64::consts::PI;

/// A linear RGB image, row 0 at the top, f32 per channel.
#[derive(Clone, Debug, PartialEq)]
pub struct EnvMap {
    pub width: usize,
    pub height: usize,
    pub pixels: Vec<[f32; 3]>,
}

/// Direction of the centre of pixel (i, j) of an equirectangular map of the given size
/// (Blender / three.js convention, docs/design.md §2): row 0 is the zenith, `u = (i + ½) / width`,
/// azimuth `φ = 2π (u − ¼)` so that u = 0.25 looks north, 0.5 east (+X), 0.75 south.
pub fn equirect_direction(i: usize, j: usize, width: usize, height: usize) -> DVec3 {
    let u = (i as f64 + 0.5) / width as f64;
    let v = (j as f64 + 0.5) / height as f64;
    let zenith = v * PI;
    let azimuth = 2.0 * PI * (u - 0.25);
    DVec3::from_array(direction_from_angles(zenith, azimuth))
}

/// Which channels a `radiance` image shows as red, green and blue: of three wavelengths, the
/// longest is red and the shortest blue; of more, the channels at [`RGB_NM`]. `None`
/// when the atmosphere has neither.
pub fn rgb_order(wavelengths: &[f64]) -> Option<[usize; 3]> {
    if wavelengths.len() == 3 {
        let mut idx = [0usize, 1, 2];
        idx.sort_by(|&a, &b| wavelengths[b].total_cmp(&wavelengths[a]));
        return Some(idx);
    }
    let at = |l: f64| wavelengths.iter().position(|&w| w == l);
    Some([at(RGB_NM[0])?, at(RGB_NM[1])?, at(RGB_NM[2])?])
}

/// Sky-view resolution used for maps: texels per zenith half and along the azimuth.
pub const SKYVIEW_HALF: usize = 128;
pub const SKYVIEW_AZIMUTH: usize = 64;

/// Bakes the sky of `scene` seen from its observer into a `width × width/2` map.
///
/// Inside the atmosphere the map is read from a sky-view table of the scene (2-D lookups, the
/// phase functions per pixel); from space, where the planet's limb is thinner than a sky-view
/// texel, every pixel reads the 4-D tables.
pub fn bake_equirect(lut: &LutSet, scene: &Scene, width: usize) -> EnvMap {
    let height = (width / 2).max(1);
    let conv = UnitConverter::new(&scene.atmosphere, scene.units);
    // Validation refuses radiance images that have no order; luminance does not use it.
    let order = rgb_order(&scene.atmosphere.wavelengths_nm).unwrap_or([0, 0, 0]);
    let r = scene.observer_radius;
    let sun = scene.sun;
    let rb = lut.shell.bottom_radius;
    // A scene set brings its own sky view; a full set gets one for this scene.
    let own;
    let skyview = match &lut.skyview {
        Some(sv) => Some(sv),
        None if r <= lut.shell.top_radius => {
            own = lut.skyview_at(r, sun.y, (SKYVIEW_HALF, SKYVIEW_AZIMUTH));
            Some(&own)
        }
        None => None,
    };
    let parts = RadianceParts {
        sun_disc: scene.sun_disc,
    };
    let shader = Shader::new(lut, parts);
    // Rows share a zenith angle, columns an azimuth: direction pieces computed once.
    let columns: Vec<(f64, f64)> = (0..width)
        .map(|i| {
            let v = equirect_direction(i, 0, width, 2);
            let h = (v.x * v.x + v.z * v.z).sqrt().max(1e-300);
            (v.x / h, v.z / h)
        })
        .collect();
    let col_az: Vec<(usize, f32)> = match skyview {
        Some(sv) => columns
            .iter()
            .map(|&(x, z)| sv.azimuth_at(relative_azimuth(DVec3::new(x, 0.0, z), sun)))
            .collect(),
        None => Vec::new(),
    };
    let weights = conv.srgb_weights();
    let mut pixels = vec![[0.0f32; 3]; width * height];
    pixels.par_chunks_mut(width).enumerate().for_each_init(
        || {
            (
                vec![Vec4::ZERO; lut.groups.len()],
                zero_components(lut.groups.len()),
            )
        },
        |(groups, comps), (j, row)| {
            let theta = (j as f64 + 0.5) / height as f64 * PI;
            let (st, ct) = theta.sin_cos();
            let ground = ray_hits_sphere(r, ct, rb);
            let z = skyview.map(|sv| sv.zenith_at(theta, ground));
            for (i, px) in row.iter_mut().enumerate() {
                let (cx, cz) = columns[i];
                let v = DVec3::new(st * cx, ct, st * cz);
                match (skyview, z) {
                    (Some(sv), Some(z)) => {
                        sv.sample_at(z, col_az[i], comps);
                        let nu = v.dot(sun).clamp(-1.0, 1.0);
                        shader.shade(comps, nu, Background::of(ground, r, v.y), groups);
                    }
                    _ => radiance_groups(lut, r, v, sun, parts, groups),
                }
                let lane = |c: usize| groups[c / 4][c % 4];
                *px = match conv.units() {
                    Units::Luminance => {
                        // rgb = Σ_c w_c L_c, without building a per-pixel spectrum.
                        let mut rgb = [0.0f32; 3];
                        for (c, w) in weights.iter().enumerate() {
                            let l = lane(c);
                            rgb[0] += w[0] * l;
                            rgb[1] += w[1] * l;
                            rgb[2] += w[2] * l;
                        }
                        rgb
                    }
                    Units::Radiance => [lane(order[0]), lane(order[1]), lane(order[2])],
                };
            }
        },
    );
    EnvMap {
        width,
        height,
        pixels,
    }
}
