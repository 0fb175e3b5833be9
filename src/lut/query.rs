//! The one question every table set answers (docs/design.md §4): what a view from radius `r`
//! along `view`, the sun along `sun`, sees before the phase functions are applied. A full set
//! reads its 4-D tables, a scene set its sky-view table, an altitude set integrates the view;
//! the caller cannot tell which, and needs to know nothing of the tables.
//!
//! The answer is per channel group: single Rayleigh and Mie scattering without their phase
//! functions, and the rest (orders ≥ 2, the light of the ground along the view), plus what lies
//! beyond the atmosphere along the view ([`Background`]), which the sun's disc needs.

use super::LutSet;
use super::coords::{Lookup, clamp_nu};
use super::scene::{self, SceneGroup};
use super::skyview::{Components, Shape, SkyView, Viewpoint};
use crate::geometry::{Ray, distance_to_inner_sphere, entry_into_sphere, mu_s_at, ray_hits_sphere};
use glam::DVec3;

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

impl Background {
    /// The background of a view from inside the atmosphere that does or does not reach the
    /// ground.
    pub fn of(ground: bool, r: f64, mu: f64) -> Background {
        if ground {
            Background::Ground
        } else {
            Background::Sky { r, mu }
        }
    }
}

impl LutSet {
    /// The [`Components`] of each channel group seen from radius `r` (distance from the
    /// planet's centre) along the unit direction `view`, sun along `sun`, both in the
    /// observer frame (+Y up); `out` holds one entry per group.
    pub fn components(
        &self,
        r: f64,
        view: DVec3,
        sun: DVec3,
        out: &mut [Components],
    ) -> Background {
        let shell = &self.shell;
        let (rb, rt) = (shell.bottom_radius, shell.top_radius);
        let mut r = r.max(rb);
        let mut mu = view.y.clamp(-1.0, 1.0);
        let mut mu_s = sun.y.clamp(-1.0, 1.0);
        let nu = view.dot(sun).clamp(-1.0, 1.0);
        for o in out.iter_mut() {
            *o = Components::default();
        }
        // A scene set answers for its own observer and sun from its sky-view table.
        if let Some(sv) = &self.skyview {
            let ground = ray_hits_sphere(r, mu, rb);
            sv.sample(view, sun, ground, out);
            return Background::of(ground, r, mu);
        }
        // An altitude set integrates each view (its observer is inside the atmosphere).
        if let super::Domain::Altitude { .. } = self.domain {
            scene::components_at(self, r.min(rt), view, sun, out);
            return Background::of(ray_hits_sphere(r, mu, rb), r, mu);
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
        let ground = ray_hits_sphere(r, mu, rb);
        let ray = Ray {
            r,
            mu,
            mu_s,
            nu,
            ground,
        };
        let at = Lookup::new(shell, r, mu, ground, mu_s, clamp_nu(nu, mu, mu_s));
        // Ground point, if the view hits it: the columns to it and the sun's cosine there.
        let ground_hit = ground.then(|| {
            let d = distance_to_inner_sphere(r, mu, rb);
            (self.columns.to_ground(r, mu), mu_s_at(r, mu_s, nu, d, rb))
        });
        for (gl, o) in self.groups.iter().zip(out.iter_mut()) {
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
                let mut scratch = Default::default();
                o.rest += super::lobe::gather(
                    shell,
                    &self.media,
                    &gl.coefficients,
                    t,
                    &ray,
                    self.lobe_steps,
                    &mut scratch,
                );
            }
            if let Some((cols, mu_s_g)) = ground_hit {
                o.rest += SceneGroup::of(gl).ground_light(cols, mu_s_g, self.direct_sun);
            }
        }
        Background::of(ground, r, mu)
    }

    /// The sky-view table of an observer at radius `r` (inside the atmosphere) with the sun
    /// at zenith cosine `mu_s`, `half` texels per zenith half and `azimuth` along the
    /// azimuth: a scene set's own table when it is for that scene, else one made from the
    /// set (an altitude set integrates one ray per row; a full set reads its 4-D tables).
    pub fn skyview_at(&self, r: f64, mu_s: f64, (half, azimuth): (usize, usize)) -> SkyView {
        if let super::Domain::Altitude { .. } = self.domain {
            return scene::altitude_skyview(self, r, mu_s, (half, azimuth));
        }
        let at = Viewpoint {
            r,
            bottom_radius: self.shell.bottom_radius,
            mu_s,
        };
        let shape = Shape {
            half,
            azimuth,
            groups: self.groups.len(),
            ground_views: true,
        };
        SkyView::fill(at, shape, |v, sun, out| {
            self.components(r, v, sun, out);
        })
    }
}
