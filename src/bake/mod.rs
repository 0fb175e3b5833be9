//! Baked environment maps: equirectangular images of the sky and their encoders.

pub mod encode;
pub mod request;

use crate::geometry::direction_from_angles;
use crate::lut::LutSet;
use crate::render::request::Scene;
use crate::render::units::{UnitConverter, Units};
use crate::render::{RadianceParts, radiance_groups, spread};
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
/// (Blender / three.js convention, DESIGN.md): row 0 is the zenith, `u = (i + ½) / width`,
/// azimuth `φ = 2π (u − ¼)` so that u = 0.25 looks north, 0.5 east (+X), 0.75 south.
pub fn equirect_direction(i: usize, j: usize, width: usize, height: usize) -> DVec3 {
    let u = (i as f64 + 0.5) / width as f64;
    let v = (j as f64 + 0.5) / height as f64;
    let zenith = v * PI;
    let azimuth = 2.0 * PI * (u - 0.25);
    DVec3::from_array(direction_from_angles(zenith, azimuth))
}

/// Which output channel holds which wavelength for `radiance` images: the longest wavelength
/// is red, the shortest blue (the atmosphere must have exactly three).
fn rgb_order(wavelengths: &[f64]) -> [usize; 3] {
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&a, &b| wavelengths[b].total_cmp(&wavelengths[a]));
    idx
}

/// Bakes the sky of `scene` seen from its observer into a `width × width/2` map.
pub fn bake_equirect(lut: &LutSet, scene: &Scene, width: usize) -> EnvMap {
    let height = (width / 2).max(1);
    let conv = UnitConverter::new(&scene.atmosphere, scene.units);
    let n = scene.atmosphere.channels();
    let order = if n >= 3 {
        rgb_order(&scene.atmosphere.wavelengths_nm)
    } else {
        [0, 0, 0]
    };
    let parts = RadianceParts {
        sun_disc: scene.sun_disc,
    };
    let mut pixels = vec![[0.0f32; 3]; width * height];
    pixels.par_chunks_mut(width).enumerate().for_each_init(
        || vec![Vec4::ZERO; lut.groups.len()],
        |groups, (j, row)| {
            for (i, px) in row.iter_mut().enumerate() {
                let v = equirect_direction(i, j, width, height);
                radiance_groups(lut, scene.observer_radius, v, scene.sun, parts, groups);
                *px = match conv.units() {
                    Units::Luminance => {
                        let rgb = conv.to_srgb(&spread(groups, n));
                        [rgb[0] as f32, rgb[1] as f32, rgb[2] as f32]
                    }
                    Units::Radiance => {
                        let lane = |c: usize| groups[c / 4][c % 4];
                        [lane(order[0]), lane(order[1]), lane(order[2])]
                    }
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
