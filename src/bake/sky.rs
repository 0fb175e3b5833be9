//! The sky along any direction, for bakes that are not equirectangular (cube maps, the
//! irradiance quadrature, prefiltering): the same path as [`super::bake_equirect`] — a scene
//! set's sky-view table (or one filled from the set for this observer), the phase functions
//! and the sun's disc applied by [`Shader`], and every view asking the set from space — but
//! with the direction given per sample instead of per row and column.

use super::{SKYVIEW_AZIMUTH, SKYVIEW_HALF, output_weights, rgb_order, to_output};
use crate::geometry::ray_hits_sphere;
use crate::lut::LutSet;
use crate::lut::skyview::{Components, SkyView, relative_azimuth, zero_components};
use crate::render::request::Scene;
use crate::render::units::UnitConverter;
use crate::render::{Background, RadianceParts, Shader, radiance_groups};
use glam::{DVec3, Vec4};
use std::borrow::Cow;

/// What every direction of one scene's sky shares.
pub struct Sky<'a> {
    lut: &'a LutSet,
    r: f64,
    sun: DVec3,
    skyview: Option<Cow<'a, SkyView>>,
    parts: RadianceParts,
    shader: Shader<'a>,
    conv: UnitConverter,
    /// What each channel adds to the pixel's three outputs ([`output_weights`]).
    weights: Vec<[f32; 3]>,
}

/// Per-thread scratch of [`Sky`]: one entry per channel group.
pub struct Scratch {
    pub groups: Vec<Vec4>,
    comps: Vec<Components>,
}

impl<'a> Sky<'a> {
    /// The sky of `scene`; `sun_disc` decides whether the disc is drawn (the scene's own
    /// choice for maps; never for the irradiance, which answers the sun separately).
    pub fn new(lut: &'a LutSet, scene: &Scene, sun_disc: bool) -> Sky<'a> {
        let r = scene.observer_radius;
        let skyview = match &lut.skyview {
            Some(sv) => Some(Cow::Borrowed(sv)),
            None if r <= lut.shell.top_radius => Some(Cow::Owned(lut.skyview_at(
                r,
                scene.sun.y,
                (SKYVIEW_HALF, SKYVIEW_AZIMUTH),
            ))),
            None => None,
        };
        let parts = RadianceParts { sun_disc };
        let conv = UnitConverter::new(&scene.atmosphere, scene.units);
        let order = rgb_order(&scene.atmosphere.wavelengths_nm).unwrap_or([0, 0, 0]);
        Sky {
            lut,
            r,
            sun: scene.sun,
            skyview,
            parts,
            shader: Shader::new(lut, parts),
            weights: output_weights(&conv, order, scene.atmosphere.channels()),
            conv,
        }
    }

    pub fn scratch(&self) -> Scratch {
        Scratch {
            groups: vec![Vec4::ZERO; self.lut.groups.len()],
            comps: zero_components(self.lut.groups.len()),
        }
    }

    pub fn converter(&self) -> &UnitConverter {
        &self.conv
    }

    /// Spectral radiance per channel group along the unit direction `v`, into `s.groups`.
    #[inline]
    pub fn radiance(&self, v: DVec3, s: &mut Scratch) {
        match &self.skyview {
            Some(sv) => {
                let ct = v.y.clamp(-1.0, 1.0);
                let ground = ray_hits_sphere(self.r, ct, self.lut.shell.bottom_radius);
                let z = sv.zenith_at(ct.acos(), ground);
                let a = sv.azimuth_at(relative_azimuth(v, self.sun));
                sv.sample_at(z, a, &mut s.comps);
                let nu = v.dot(self.sun).clamp(-1.0, 1.0);
                self.shader.shade(
                    &s.comps,
                    nu,
                    Background::of(ground, self.r, v.y),
                    &mut s.groups,
                );
            }
            None => radiance_groups(self.lut, self.r, v, self.sun, self.parts, &mut s.groups),
        }
    }

    /// The pixel of a map along `v`: linear sRGB (luminance) or the three wavelengths, longest
    /// first (radiance), as the equirectangular bake writes them.
    #[inline]
    pub fn pixel(&self, v: DVec3, s: &mut Scratch) -> [f32; 3] {
        self.radiance(v, s);
        to_output(&self.weights, &s.groups)
    }
}
