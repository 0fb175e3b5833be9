//! Aerial perspective: what a ray tracer needs between the observer and a point at a finite
//! distance along a view (docs/design.md §4) — the transmittance of the segment, the light
//! scattered into it (every order, phase functions applied), and the sun's light at its end.
//!
//! The textbook form, `L(x→∞) − T(x→y) L(y→∞)`, cancels for short segments and near the
//! horizon, where the two terms are nearly equal. So the parts that can be integrated over the
//! segment itself are: single scattering with the exact sun, the forward lobe of a hazy sky and
//! the transfer series' source are summed over the segment's own pieces, as a scene's sky-view
//! texel sums them over a whole ray. Only the orders ≥ 2 of an order-loop set, which store
//! radiance and not its source, take the difference, and that part is a small share of a
//! short segment's light (docs/accuracy.md, "Aerial perspective").

use super::lobe;
use super::medium::Media;
use super::segments::{Segment, segment_weights, segments, total_transmittance};
use super::table::Corners;
use super::transmittance::SunProbe;
use super::{LutSet, coords, transfer};
use crate::atmosphere::{DensityProfile, phase_mie, phase_rayleigh};
use crate::geometry::{
    Ray, distance_to_inner_sphere, distance_to_outer_sphere, entry_into_sphere, mu_at, mu_s_at,
    radius_at, ray_hits_sphere,
};
use glam::{DVec3, Vec4};

/// Fewest pieces of a segment.
const MIN_PIECES: usize = 4;
/// Longest piece a segment is cut into, m, where the thinnest layer does not ask for less:
/// along a long horizontal segment the sun's angle and the view's zenith change.
const MAX_PIECE_M: f64 = 10_000.0;

/// The thinnest layer of the media: the smallest scale height, or an ozone tent's half width.
fn thinnest_layer(media: &Media) -> f64 {
    [media.rayleigh, media.mie, media.ozone]
        .into_iter()
        .flatten()
        .map(|p| match p {
            DensityProfile::Exponential { scale_height } => scale_height,
            DensityProfile::Tent { half_width, .. } => half_width,
        })
        .fold(f64::INFINITY, f64::min)
}

/// Pieces a segment that rises (and falls) `rise` metres over `d` metres is cut into. The
/// largest of n pieces crowded quadratically toward the lowest point is about 2/n of the
/// segment, so n = 4 rise / H keeps every piece within half the thinnest layer H — where a
/// midpoint value stands for an exponential to a few per cent of that piece, as on the
/// tables' own rays — and n = 2 d / 10 km within 10 km; at least [`MIN_PIECES`], at most the
/// single-scattering quality's steps halved (what every segment took before: a short or
/// level one needs far fewer).
fn pieces(lut: &LutSet, rise: f64, d: f64) -> usize {
    let most = (lut.options.quality.spec().single_steps / 2).max(8);
    let need = (4.0 * rise / thinnest_layer(&lut.media)).max(2.0 * d / MAX_PIECE_M);
    // `as` saturates: an infinite need is `most`, a NaN one the fewest.
    (need.ceil() as usize).clamp(MIN_PIECES, most)
}

/// One segment's light, per channel group.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SegmentLight {
    /// `T(x→y)`.
    pub transmittance: Vec4,
    /// Radiance scattered into the view between x and y, every order, phase applied.
    pub inscatter: Vec4,
    /// `T(y→sun)` times the visible fraction of the sun's disc at y (0 in the planet's shadow).
    pub sun_transmittance: Vec4,
}

/// Where a segment ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SegmentEnd {
    /// Distance from the observer to the end point actually used, m: the distance asked for,
    /// or less where the view meets the ground first.
    pub distance: f64,
    /// Distance of the end point from the planet's centre.
    pub radius: f64,
    /// The end point is on the ground.
    pub on_ground: bool,
    /// Fraction of the sun's disc above the horizon at the end point.
    pub sun_visible: f64,
}

/// Scratch space of [`LutSet::segment`], reused across segments.
#[derive(Default)]
pub struct SegmentScratch {
    segs: Vec<Segment>,
    weights: Vec<Vec4>,
    probes: Vec<Option<SunProbe>>,
    nodes: transfer::Nodes,
    lobe_at: Vec<Corners>,
}

impl LutSet {
    /// The light of the segment from radius `r` along the unit `view`, `distance` metres
    /// long, the sun along `sun` (observer frame, +Y up); `out` holds one entry per group.
    /// A segment that starts in space begins where the view enters the atmosphere; one longer
    /// than the view's path stops at the ground or, beyond the top, collects nothing more.
    pub fn segment(
        &self,
        r: f64,
        (view, sun): (DVec3, DVec3),
        distance: f64,
        scratch: &mut SegmentScratch,
        out: &mut [SegmentLight],
    ) -> SegmentEnd {
        let shell = &self.shell;
        let (rb, rt) = (shell.bottom_radius, shell.top_radius);
        let distance = distance.max(0.0);
        let (mut r, mut mu) = (r.max(rb), view.y.clamp(-1.0, 1.0));
        let mut mu_s = sun.y.clamp(-1.0, 1.0);
        let nu = view.dot(sun).clamp(-1.0, 1.0);
        // The part of the segment in space: nothing scatters, nothing is absorbed.
        let mut skipped = 0.0;
        if r > rt {
            match entry_into_sphere(r, mu, rt) {
                Some((d, mu_entry)) if d < distance => {
                    mu_s = mu_s_at(r, mu_s, nu, d, rt);
                    (r, mu, skipped) = (rt, mu_entry, d);
                }
                _ => return self.empty_segment(r, (mu, mu_s, nu), distance, out),
            }
        }
        let ground = ray_hits_sphere(r, mu, rb);
        let path = if ground {
            distance_to_inner_sphere(r, mu, rb)
        } else {
            distance_to_outer_sphere(r, mu, rt)
        };
        let d = (distance - skipped).min(path).max(0.0);
        let on_ground = ground && distance - skipped >= path;
        let ray = Ray {
            r,
            mu,
            mu_s,
            nu,
            ground,
        };
        let r_y = radius_at(r, mu, d);
        let mu_s_y = mu_s_at(r, mu_s, nu, d, r_y);
        // The lowest point: the perigee where the segment passes it, else an end.
        let r_low = if -r * mu > 0.0 && -r * mu < d {
            radius_at(r, mu, -r * mu)
        } else {
            r.min(r_y)
        };
        let SegmentScratch {
            segs,
            weights,
            probes,
            nodes,
            lobe_at,
        } = scratch;
        let n = pieces(self, (r - r_low) + (r_y - r_low), d);
        segments(&self.media, r, mu, d, n, segs);
        // The sun's geometry at each piece and the transfer series' nodes: the same for
        // every group.
        probes.clear();
        if let Some(g0) = self.groups.first() {
            g0.sun.probes_along((r, mu_s, nu), segs, probes);
        }
        if self.groups.iter().any(|g| g.transfer.is_some()) {
            nodes.of(&ray, segs);
        }
        if let Some(grid) = lobe::grid_of(self.groups.iter().map(|g| g.lobe_density.as_ref())) {
            lobe::lookups(shell, &grid, &ray, segs, lobe_at);
        }
        let p_r = phase_rayleigh(nu) as f32;
        let p_m = phase_mie(nu, self.media.mie_g) as f32;
        // The view continued from the end point, for the orders stored as radiance.
        let mu_y = mu_at(r, mu, d, r_y);
        let far = coords::Lookup::new(
            shell,
            r_y,
            mu_y,
            ground,
            mu_s_y,
            coords::clamp_nu(nu, mu_y, mu_s_y),
        );
        let near = coords::Lookup::new(shell, r, mu, ground, mu_s, coords::clamp_nu(nu, mu, mu_s));
        // Every group's order table is on one grid: the corners of both ends serve them all.
        let ends = self
            .groups
            .iter()
            .find_map(|g| g.multiple.as_ref())
            .map(|t| (t.grid, near.corners(&t.grid), far.corners(&t.grid)));
        for (g, o) in self.groups.iter().zip(out.iter_mut()) {
            let c = &g.coefficients;
            segment_weights(c, segs, weights);
            let t = total_transmittance(c, segs);
            // Single scattering with the exact sun at each piece.
            let (mut s_r, mut s_m) = (Vec4::ZERO, Vec4::ZERO);
            for ((s, w), p) in segs.iter().zip(weights.iter()).zip(probes.iter()) {
                let wt = *w * p.map_or(Vec4::ZERO, |p| g.sun.at_probe(p));
                s_r += wt * s.columns.x;
                s_m += wt * s.columns.y;
            }
            let mut l = (s_r * c.rayleigh_scattering * p_r + s_m * c.mie_scattering * p_m)
                * c.solar_irradiance;
            if let Some(tr) = &g.transfer {
                l += transfer::gather(tr, c, nodes, segs, weights);
            }
            if let Some(lobe) = &g.lobe_density {
                l += lobe::gather_at(lobe, c.mie_scattering, lobe_at, segs, weights);
            }
            if let (Some(ms), Some((grid, at_near, at_far))) = (&g.multiple, &ends) {
                debug_assert_eq!(ms.grid, *grid);
                l += (near.sample_at(ms, at_near) - t * far.sample_at(ms, at_far)).max(Vec4::ZERO);
            }
            *o = SegmentLight {
                transmittance: t,
                inscatter: l.max(Vec4::ZERO),
                sun_transmittance: g.sun.at(r_y, mu_s_y),
            };
        }
        SegmentEnd {
            distance: skipped + d,
            radius: r_y,
            on_ground,
            sun_visible: super::transmittance::sun_visible_fraction(
                shell,
                r_y,
                mu_s_y,
                self.atmosphere.sun_angular_radius,
            ) as f64,
        }
    }

    /// A segment wholly in space: transmittance 1, no light scattered, the sun unobstructed
    /// unless the planet hides it.
    fn empty_segment(
        &self,
        r: f64,
        (mu, mu_s, nu): (f64, f64, f64),
        distance: f64,
        out: &mut [SegmentLight],
    ) -> SegmentEnd {
        let r_y = radius_at(r, mu, distance);
        let mu_s_y = mu_s_at(r, mu_s, nu, distance, r_y);
        let shell = &self.shell;
        let visible = super::transmittance::sun_visible_fraction(
            shell,
            r_y,
            mu_s_y,
            self.atmosphere.sun_angular_radius,
        );
        for (g, o) in self.groups.iter().zip(out.iter_mut()) {
            *o = SegmentLight {
                transmittance: Vec4::ONE,
                inscatter: Vec4::ZERO,
                sun_transmittance: if visible > 0.0 {
                    g.sun.at(r_y, mu_s_y)
                } else {
                    Vec4::ZERO
                },
            };
        }
        SegmentEnd {
            distance,
            radius: r_y,
            on_ground: false,
            sun_visible: visible as f64,
        }
    }
}
