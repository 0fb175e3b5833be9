//! Baked environment maps: equirectangular images of the sky and their encoders.

pub mod colour_view;
pub mod cubemap;
pub mod encode;
mod exr_raw;
mod hdr_raw;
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
use crate::lut::skyview::relative_azimuth;
use crate::render::request::Scene;
use crate::render::units::{UnitConverter, Units};
use crate::render::{Background, RadianceParts, Shader, radiance_groups};
use colour_view::ColourView;
use glam::{DVec3, Vec3A, Vec4};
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

/// What each channel adds to each of an image's three outputs ([`ColourView`]): the sRGB
/// weights of the spectral samples for luminance, and for radiance the three wavelengths of
/// `order` (longest first) picked out.
pub fn output_weights(conv: &UnitConverter, order: [usize; 3], channels: usize) -> Vec<[f32; 3]> {
    match conv.units() {
        Units::Luminance => conv.srgb_weights(),
        Units::Radiance => (0..channels)
            .map(|c| std::array::from_fn(|o| if order[o] == c { 1.0 } else { 0.0 }))
            .collect(),
    }
}

/// A spectral radiance, per channel group, as an image's three outputs ([`output_weights`]).
#[inline]
pub fn to_output(weights: &[[f32; 3]], groups: &[Vec4]) -> [f32; 3] {
    let mut rgb = [0.0f32; 3];
    for (c, w) in weights.iter().enumerate() {
        let l = groups[c / 4][c % 4];
        rgb[0] += w[0] * l;
        rgb[1] += w[1] * l;
        rgb[2] += w[2] * l;
    }
    rgb
}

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
    // ν = v · sun = sin θ (cos φ-part · sun) + cos θ sun.y: the column's horizontal part once.
    let col_nu: Vec<f64> = columns
        .iter()
        .map(|&(x, z)| x * sun.x + z * sun.z)
        .collect();
    let weights = output_weights(&conv, order, scene.atmosphere.channels());
    // The sky-view table in the image's channels: a pixel reads three 3-vectors.
    let colour = skyview.map(|sv| ColourView::new(sv, &weights));
    let clamp = conv.units() == Units::Radiance;
    let mut pixels = vec![[0.0f32; 3]; width * height];
    pixels.par_chunks_mut(width).enumerate().for_each_init(
        || vec![Vec4::ZERO; lut.groups.len()],
        |groups, (j, row)| {
            let theta = (j as f64 + 0.5) / height as f64 * PI;
            let (st, ct) = theta.sin_cos();
            let ground = ray_hits_sphere(r, ct, rb);
            let z = colour.as_ref().map(|cv| cv.view().zenith_at(theta, ground));
            match (&colour, z) {
                (Some(cv), Some(z)) => {
                    let nu_row = ct * sun.y;
                    for ((px, &az), &nu_col) in row.iter_mut().zip(&col_az).zip(&col_nu) {
                        let [ray, mie, rest] = cv.sample_at(z, az);
                        let nu = (st * nu_col + nu_row).clamp(-1.0, 1.0);
                        let (p_r, p_m) = shader.phases(nu);
                        let mut rgb = ray * p_r + mie * p_m + rest;
                        if shader.disc(nu, Background::of(ground, r, ct), groups) {
                            rgb += Vec3A::from_array(to_output(&weights, groups));
                        }
                        // Radiance is clamped at 0 per channel, as the spectral path does.
                        if clamp {
                            rgb = rgb.max(Vec3A::ZERO);
                        }
                        *px = rgb.to_array();
                    }
                }
                _ => {
                    for (px, &(cx, cz)) in row.iter_mut().zip(&columns) {
                        let v = DVec3::new(st * cx, ct, st * cz);
                        radiance_groups(lut, r, v, sun, parts, groups);
                        *px = to_output(&weights, groups);
                    }
                }
            }
        },
    );
    EnvMap {
        width,
        height,
        pixels,
    }
}
