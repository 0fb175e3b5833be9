//! Radiance for a view from a LUT set: sky in-scattering, the sun's disc, the ground.
//!
//! `L(x, ω) = S_R · p_R(ν) + S_M · p_M(ν) + L_ms` (tables), plus for a view that hits the ground
//! `T(x→g) · (a/π) · (E_direct(g) + E_indirect(g))`, plus inside the sun's disc the transmitted
//! solar radiance `T(x→top) · E_sun / Ω_sun` (Bruneton 2017, "Rendering").

pub mod request;
pub mod skyview;
pub mod transmittance;
pub mod units;

use crate::atmosphere::{phase_mie, phase_rayleigh};
use crate::geometry::{distance_to_inner_sphere, entry_into_sphere, mu_s_at, ray_hits_sphere};
use crate::lut::LutSet;
use crate::lut::coords::{Lookup, clamp_nu};
use crate::lut::medium::transmittance_of;
use glam::{DVec3, Vec4};
use std::f64::consts::PI;

/// Which parts of the radiance to include.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RadianceParts {
    pub sun_disc: bool,
}

pub use crate::lut::skyview::Components;

/// What the view sees beyond the atmosphere.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Background {
    /// The ground: no sun disc along this view.
    Ground,
    /// Space, through the atmosphere from (r, μ) (the sun disc may shine through).
    Sky { r: f64, mu: f64 },
    /// Space, with no atmosphere on the way.
    Space,
}

/// The [`Components`] of each channel group seen from radius `r` (distance from the planet's
/// centre) along the unit direction `view`, sun along `sun`, both in the observer frame
/// (+Y up).
pub fn components_groups(
    lut: &LutSet,
    r: f64,
    view: DVec3,
    sun: DVec3,
    out: &mut [Components],
) -> Background {
    let shell = &lut.shell;
    let rt = shell.top_radius;
    let rb = shell.bottom_radius;
    let mut r = r.max(rb);
    let mut mu = view.y.clamp(-1.0, 1.0);
    let mut mu_s = sun.y.clamp(-1.0, 1.0);
    let nu = view.dot(sun).clamp(-1.0, 1.0);
    for o in out.iter_mut() {
        *o = Components::default();
    }
    // A scene set answers for its own observer and sun from its sky-view table.
    if let Some(sv) = &lut.skyview {
        let ground = ray_hits_sphere(r, mu, rb);
        sv.sample(view, sun, ground, out);
        return if ground {
            Background::Ground
        } else {
            Background::Sky { r, mu }
        };
    }
    // An altitude set integrates each view (its observer is inside the atmosphere).
    if let crate::lut::Domain::Altitude { .. } = lut.domain {
        crate::lut::scene::components_at(lut, r.min(rt), view, sun, out);
        return if ray_hits_sphere(r, mu, rb) {
            Background::Ground
        } else {
            Background::Sky { r, mu }
        };
    }
    // From space: move the observer to where the ray enters the atmosphere.
    if r > rt {
        let Some((d, mu_entry)) = entry_into_sphere(r, mu, rt) else {
            return Background::Space;
        };
        mu = mu_entry;
        mu_s = mu_s_at(r, mu_s, nu, d, rt);
        r = rt;
    }
    // Decided once, from the exact ray, and passed down (never recomputed from a rounded μ).
    let ground = ray_hits_sphere(r, mu, rb);
    let nu_c = clamp_nu(nu, mu, mu_s);
    let at = Lookup::new(shell, r, mu, ground, mu_s, nu_c);
    // Ground point, if the view hits it.
    let ground_hit = ground.then(|| {
        let d = distance_to_inner_sphere(r, mu, rb);
        let mu_s_g = mu_s_at(r, mu_s, nu, d, rb);
        (lut.columns.to_ground(r, mu), mu_s_g)
    });
    for (gl, o) in lut.groups.iter().zip(out.iter_mut()) {
        if let Some(t) = &gl.single.rayleigh {
            o.rayleigh = at.sample(t);
        }
        if let Some(t) = &gl.single.mie {
            o.mie = at.sample(t);
        }
        if let Some(t) = &gl.multiple {
            o.rest = at.sample(t);
        }
        if let Some(t) = &gl.lobe_density {
            let ray = crate::geometry::Ray {
                r,
                mu,
                mu_s,
                nu,
                ground,
            };
            let mut scratch = Default::default();
            o.rest += crate::lut::lobe::gather(
                shell,
                &lut.media,
                &gl.coefficients,
                t,
                &ray,
                lut.lobe_steps,
                &mut scratch,
            );
        }
        if let Some((cols, mu_s_g)) = ground_hit {
            let c = &gl.coefficients;
            let t = transmittance_of(c.optical_depth(cols));
            let e = gl.sun.direct_irradiance_factor(rb, mu_s_g) * c.solar_irradiance
                + gl.irradiance.at(rb, mu_s_g);
            o.rest += t * e * c.ground_albedo / PI as f32;
        }
    }
    if ground {
        Background::Ground
    } else {
        Background::Sky { r, mu }
    }
}

/// Combines components with the phase functions at ν: `R · p_R(ν) + M · p_M(ν) + rest`, ≥ 0.
#[inline]
pub fn combine(c: &Components, p_r: f32, p_m: f32) -> Vec4 {
    (c.rayleigh * p_r + c.mie * p_m + c.rest).max(Vec4::ZERO)
}

/// Radiance for each channel group (`out[g]` holds channels 4g..4g+4); see
/// [`components_groups`] for the frame.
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
    let background = components_groups(lut, r, view, sun, &mut comps[..n]);
    let nu = view.dot(sun).clamp(-1.0, 1.0);
    let p_r = phase_rayleigh(nu) as f32;
    let p_m = phase_mie(nu, lut.media.mie_g) as f32;
    for (o, c) in out.iter_mut().zip(&comps[..n]) {
        *o = combine(c, p_r, p_m);
    }
    if parts.sun_disc {
        add_sun_disc_for(lut, background, nu, out);
    }
}

/// Adds the sun's disc where the view looks at it through `background`.
pub fn add_sun_disc_for(lut: &LutSet, background: Background, nu: f64, out: &mut [Vec4]) {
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
