//! The light of every depth of one view at once: a froxel column (docs/design.md §4).
//!
//! A froxel volume asks, for each of its W × H views, the segments from the camera to D
//! depths. Answered one segment at a time ([`LutSet::segment`]), each depth cuts its own ray
//! into pieces and sums them again from the camera: D times the work of the deepest. Here the
//! view is cut once, a few pieces per slice between consecutive depths, and every sum that
//! [`LutSet::segment`] makes over a segment's pieces — single scattering with the exact sun,
//! a haze's forward lobe, the transfer series' source, all weighted by `T(x→s) Δs` — is
//! read at each slice's end as a running sum. Only the orders stored as radiance take the
//! difference `L(x) − T(x→y) L(y)` at each end, as there. The answers differ from the
//! per-segment ones by the pieces' placement alone (docs/accuracy.md, "Aerial perspective").

use super::aerial::{SegmentLight, SegmentScratch};
use super::lobe;
use super::medium::transmittance_of;
use super::segments::{Segment, segment_weights};
use super::table::Corners;
use super::transmittance::SunProbe;
use super::{LutSet, coords, transfer};
use crate::atmosphere::{phase_mie, phase_rayleigh};
use crate::geometry::{
    Ray, distance_to_inner_sphere, distance_to_outer_sphere, mu_at, mu_s_at, radius_at,
    ray_hits_sphere,
};
use glam::{DVec3, Vec4};

/// Pieces per slice of a column: the slices already crowd toward the camera, and a piece
/// stands for its part of the ray as a segment's own piece does.
pub const PIECES_PER_SLICE: usize = 3;

/// Where a slice ends, and the tables' view of the ray from there.
#[derive(Clone, Copy, Debug)]
struct SliceEnd {
    /// Index one past the slice's last piece.
    end: usize,
    r: f64,
    mu_s: f64,
    far: coords::Lookup,
}

/// Scratch space of [`LutSet::column`], reused across columns.
#[derive(Default)]
pub struct ColumnScratch {
    segs: Vec<Segment>,
    weights: Vec<Vec4>,
    ends: Vec<SliceEnd>,
    /// Shared by the groups: the transfer series' nodes of each slice, the sun's geometry
    /// and the forward lobe's lookups at each piece.
    nodes: Vec<transfer::Nodes>,
    probes: Vec<Option<SunProbe>>,
    lobe_at: Vec<Corners>,
    segment: SegmentScratch,
}

impl LutSet {
    /// The light of the segments from radius `r` along the unit `view` to each of `depths`
    /// (m, increasing), the sun along `sun`: `out[k · groups + g]` for depth k and group g.
    /// A camera above the atmosphere, or depths that do not increase, are answered one
    /// segment at a time.
    pub fn column(
        &self,
        r: f64,
        (view, sun): (DVec3, DVec3),
        depths: &[f64],
        scratch: &mut ColumnScratch,
        out: &mut [SegmentLight],
    ) {
        let ng = self.groups.len();
        debug_assert_eq!(out.len(), depths.len() * ng);
        let (rb, rt) = (self.shell.bottom_radius, self.shell.top_radius);
        if r > rt
            || depths
                .windows(2)
                .any(|w| w[1].partial_cmp(&w[0]).is_none_or(|o| o.is_lt()))
        {
            for (d, o) in depths.iter().zip(out.chunks_mut(ng)) {
                self.segment(r, (view, sun), *d, &mut scratch.segment, o);
            }
            return;
        }
        let r = r.max(rb);
        let mu = view.y.clamp(-1.0, 1.0);
        let mu_s = sun.y.clamp(-1.0, 1.0);
        let nu = view.dot(sun).clamp(-1.0, 1.0);
        let ground = ray_hits_sphere(r, mu, rb);
        let path = if ground {
            distance_to_inner_sphere(r, mu, rb)
        } else {
            distance_to_outer_sphere(r, mu, rt)
        };
        let ray = Ray {
            r,
            mu,
            mu_s,
            nu,
            ground,
        };
        self.cut_column(&ray, depths, path, scratch);
        let ColumnScratch {
            segs,
            weights,
            ends,
            nodes,
            probes,
            lobe_at,
            ..
        } = scratch;
        if let Some(grid) = lobe::grid_of(self.groups.iter().map(|g| g.lobe_density.as_ref())) {
            lobe::lookups(&self.shell, &grid, &ray, segs, lobe_at);
        }
        if self.groups.iter().any(|g| g.transfer.is_some()) {
            nodes.resize_with(ends.len(), Default::default);
            let mut start = 0;
            for (e, n) in ends.iter().zip(nodes.iter_mut()) {
                n.of(&ray, &segs[start..e.end]);
                start = e.end;
            }
        }
        let near = coords::Lookup::new(
            &self.shell,
            r,
            mu,
            ground,
            mu_s,
            coords::clamp_nu(nu, mu, mu_s),
        );
        let p_r = phase_rayleigh(nu) as f32;
        let p_m = phase_mie(nu, self.media.mie_g) as f32;
        probes.clear();
        if let Some(g0) = self.groups.first() {
            g0.sun.probes_along((r, mu_s, nu), segs, probes);
        }
        for (gi, g) in self.groups.iter().enumerate() {
            let c = &g.coefficients;
            segment_weights(c, segs, weights);
            let near_ms = g.multiple.as_ref().map(|ms| near.sample(ms));
            let (mut s_r, mut s_m, mut rest) = (Vec4::ZERO, Vec4::ZERO, Vec4::ZERO);
            let mut start = 0;
            for (k, e) in ends.iter().enumerate() {
                let (slice, w) = (&segs[start..e.end], &weights[start..e.end]);
                for ((s, w), p) in slice.iter().zip(w).zip(&probes[start..e.end]) {
                    let wt = *w * p.map_or(Vec4::ZERO, |p| g.sun.at_probe(p));
                    s_r += wt * s.columns.x;
                    s_m += wt * s.columns.y;
                }
                if let Some(tr) = &g.transfer {
                    rest += transfer::gather(tr, c, &nodes[k], slice, w);
                }
                if let Some(lobe) = &g.lobe_density {
                    rest +=
                        lobe::gather_at(lobe, c.mie_scattering, &lobe_at[start..e.end], slice, w);
                }
                start = e.end;
                let t = match segs[..e.end].last() {
                    Some(s) => transmittance_of(c.optical_depth(s.columns_before + s.columns)),
                    None => Vec4::ONE,
                };
                let mut l = (s_r * c.rayleigh_scattering * p_r + s_m * c.mie_scattering * p_m)
                    * c.solar_irradiance
                    + rest;
                if let (Some(ms), Some(n)) = (&g.multiple, near_ms) {
                    l += (n - t * e.far.sample(ms)).max(Vec4::ZERO);
                }
                out[k * ng + gi] = SegmentLight {
                    transmittance: t,
                    inscatter: l.max(Vec4::ZERO),
                    sun_transmittance: g.sun.at(e.r, e.mu_s),
                };
            }
        }
    }

    /// Cuts the view into [`PIECES_PER_SLICE`] equal pieces per slice, each depth clamped to
    /// the view's path in the atmosphere, and records where each slice ends.
    fn cut_column(&self, ray: &Ray, depths: &[f64], path: f64, scratch: &mut ColumnScratch) {
        let Ray {
            r,
            mu,
            mu_s,
            nu,
            ground,
        } = *ray;
        let (segs, ends) = (&mut scratch.segs, &mut scratch.ends);
        segs.clear();
        ends.clear();
        let media = &self.media;
        let rb = self.shell.bottom_radius;
        let mut s0 = 0.0;
        let mut p0 = media.profiles_at(r - rb);
        let mut before = Vec4::ZERO;
        for &depth in depths {
            let d1 = depth.max(0.0).min(path);
            let start = s0;
            for j in 1..=PIECES_PER_SLICE {
                let s1 = if j == PIECES_PER_SLICE {
                    d1
                } else {
                    start + (d1 - start) * j as f64 / PIECES_PER_SLICE as f64
                };
                if s1 - s0 <= 0.0 {
                    continue;
                }
                let (segment, p1) = Segment::between(media, (r, mu), (s0, &p0), s1, before);
                segs.push(segment);
                before += segment.columns;
                (s0, p0) = (s1, p1);
            }
            let r_y = radius_at(r, mu, s0);
            let mu_s_y = mu_s_at(r, mu_s, nu, s0, r_y);
            let mu_y = mu_at(r, mu, s0, r_y);
            ends.push(SliceEnd {
                end: segs.len(),
                r: r_y,
                mu_s: mu_s_y,
                far: coords::Lookup::new(
                    &self.shell,
                    r_y,
                    mu_y,
                    ground,
                    mu_s_y,
                    coords::clamp_nu(nu, mu_y, mu_s_y),
                ),
            });
        }
    }
}
