//! Radiance for a view from a LUT set: sky in-scattering, the sun's disc, the ground.
//!
//! `L(x, ω) = S_R · p_R(ν) + S_M · p_M(ν) + L_ms` (tables), plus for a view that hits the ground
//! `T(x→g) · (a/π) · (E_direct(g) + E_indirect(g))`, plus inside the sun's disc the transmitted
//! solar radiance `T(x→top) · E_sun / Ω_sun` (Bruneton 2017, "Rendering").

pub mod aerial;
mod fields;
pub mod froxel;
pub mod request;
pub mod transmittance;
pub mod units;

use crate::atmosphere::{MiePhase, phase_rayleigh};
pub use crate::lut::Background;
use crate::lut::LutSet;
use crate::lut::medium::transmittance_of;
use glam::{DVec3, Vec4};
use std::f64::consts::PI;

/// Which parts of the radiance to include.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RadianceParts {
    pub sun_disc: bool,
}

pub use crate::lut::skyview::Components;

/// The per-view physics applied to a set's [`Components`]: the phase functions at ν and the
/// sun's disc. Made once per request (or map) and applied per view.
#[derive(Clone, Copy, Debug)]
pub struct Shader<'a> {
    lut: &'a LutSet,
    sun_disc: bool,
    /// `cos α`, α the sun's angular radius: views with `ν ≥ cos α` look into the disc.
    cos_disc: f64,
    mie: MiePhase,
}

impl<'a> Shader<'a> {
    pub fn new(lut: &'a LutSet, parts: RadianceParts) -> Shader<'a> {
        Shader {
            lut,
            sun_disc: parts.sun_disc,
            cos_disc: lut.atmosphere.sun_angular_radius.cos(),
            mie: MiePhase::new(lut.media.mie_g),
        }
    }

    /// Radiance of each channel group at `ν = view · sun` from its components:
    /// `R · p_R(ν) + M · p_M(ν) + rest` (≥ 0), plus the disc seen through `background`.
    #[inline]
    pub fn shade(&self, comps: &[Components], nu: f64, background: Background, out: &mut [Vec4]) {
        let (p_r, p_m) = self.phases(nu);
        for (o, c) in out.iter_mut().zip(comps) {
            *o = (c.rayleigh * p_r + c.mie * p_m + c.rest).max(Vec4::ZERO);
        }
        if self.sun_disc && nu >= self.cos_disc {
            add_sun_disc_for(self.lut, background, nu, out);
        }
    }

    /// The phase functions at `ν = view · sun`: Rayleigh's and Mie's.
    #[inline]
    pub fn phases(&self, nu: f64) -> (f32, f32) {
        (phase_rayleigh(nu) as f32, self.mie.at(nu) as f32)
    }

    /// The sun's disc alone seen through `background` at ν, per channel group, into `out`;
    /// false (and `out` untouched) where the view misses the disc or it is not drawn.
    #[inline]
    pub fn disc(&self, nu: f64, background: Background, out: &mut [Vec4]) -> bool {
        if !(self.sun_disc && nu >= self.cos_disc) {
            return false;
        }
        out.iter_mut().for_each(|o| *o = Vec4::ZERO);
        add_sun_disc_for(self.lut, background, nu, out);
        true
    }
}

/// Radiance for each channel group (`out[g]` holds channels 4g..4g+4) seen from radius `r`
/// along `view`, sun along `sun`, both in the observer frame (+Y up).
pub fn radiance_groups(
    lut: &LutSet,
    r: f64,
    view: DVec3,
    sun: DVec3,
    parts: RadianceParts,
    out: &mut [Vec4],
) {
    let mut comps = [Components::default(); 16];
    let n = lut.groups.len().min(comps.len());
    let background = lut.components(r, view, sun, &mut comps[..n]);
    let nu = view.dot(sun).clamp(-1.0, 1.0);
    Shader::new(lut, parts).shade(&comps[..n], nu, background, out);
}

/// Adds the sun's disc where the view looks at it through `background`.
fn add_sun_disc_for(lut: &LutSet, background: Background, nu: f64, out: &mut [Vec4]) {
    if !lut.direct_sun {
        return; // the plan left the direct term out: the disc is below every horizon
    }
    match background {
        Background::Ground => {}
        Background::Space => add_sun_disc(lut, nu, |_| Vec4::ONE, out),
        Background::Sky { r, mu } => {
            let cols = lut.columns.to_top(r, mu);
            add_sun_disc(
                lut,
                nu,
                |g| transmittance_of(lut.groups[g].coefficients.optical_depth(cols)),
                out,
            );
        }
    }
}

/// Adds `T · E_sun / Ω_sun` where the view is inside the sun's disc, `Ω_sun = 2π(1 − cos α)`.
fn add_sun_disc(lut: &LutSet, nu: f64, transmittance: impl Fn(usize) -> Vec4, out: &mut [Vec4]) {
    let alpha = lut.atmosphere.sun_angular_radius;
    if alpha <= 0.0 || nu < alpha.cos() {
        return;
    }
    let solid_angle = 2.0 * PI * (1.0 - alpha.cos());
    for (g, o) in out.iter_mut().enumerate() {
        let c = &lut.groups[g].coefficients;
        *o += transmittance(g) * c.solar_irradiance / solid_angle as f32;
    }
}

/// Radiance per channel (length = the atmosphere's wavelength count).
pub fn radiance(lut: &LutSet, r: f64, view: DVec3, sun: DVec3, parts: RadianceParts) -> Vec<f64> {
    let mut groups = vec![Vec4::ZERO; lut.groups.len()];
    radiance_groups(lut, r, view, sun, parts, &mut groups);
    spread(&groups, lut.atmosphere.channels())
}

/// Flattens per-group lanes into per-channel values.
pub fn spread(groups: &[Vec4], channels: usize) -> Vec<f64> {
    let mut v = Vec::with_capacity(channels);
    for g in groups {
        for k in 0..4 {
            if v.len() < channels {
                v.push(g[k] as f64);
            }
        }
    }
    v
}
