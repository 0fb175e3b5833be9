//! Orders ≥ 3 from the light the neighbours receive.
//!
//! The series takes each order after the second as the one before times f, which assumes
//! that every point a ray from x reaches receives the single-scattered light x receives. By
//! day that is least true high up: from 30 km the points below, in denser and brightly lit
//! air, receive more than x, and the series came out low on every view into the sky there
//! (docs/accuracy.md, "The transfer series from the neighbours' light"). With the table of
//! `L₀(r, μs)` made, each texel weighs f's integral by what the points receive,
//!
//! `ρ(x) = ∮ ∫ T(x→y) σs(y) L₀(y)/L₀(x) dy dω / ∮ ∫ T(x→y) σs(y) dy dω` (the ground's
//! `T a` with its own L₀ in both, as f takes it),
//!
//! and order 3 becomes order 2 times ρ f, the orders after it following from order 3 by f
//! as before: orders ≥ 3 are order 2 times `ρ f / (1 − f)`. Taking every order from the one
//! before by ρ f, `ρf / (1 − ρf)`, came closer to the order loop from 30 km, but near the
//! terminator, where the air above is lit and x barely, ρ f passed the plan's bound
//! [`super::F_MAX`] and sent twilight scenes to the order loop, which is worse there.
//!
//! ρ is the mean of a smooth ratio, so it is taken on a quarter of the rings and half the
//! azimuths of f's quadrature, with L₀ read where `super::gather` reads the source; f keeps
//! its own. Where a texel's own sun is set, L₀(x) is the lit air's faint light, the ratio
//! has no bound, and the stored reference's twilight noise is too large to say which form is
//! right: those texels keep `f / (1 − f)`.

use super::quadrature::{Rings, TracedRay};
use super::{At, LN_L0, TAIL, Texel, Transfer, TransferSpec, strided};
use crate::geometry::param::Shell;
use crate::geometry::{horizon_cosine, mu_s_at, safe_sqrt};
use crate::lut::medium::{GroupCoefficients, Media, exp4, ln4};
use crate::lut::transmittance::SunTransmittance;
use glam::Vec4;
use rayon::prelude::*;
use std::f64::consts::PI;

/// One group's `L₀ / 4π` per texel, read bilinearly: by day, where the texels that take the
/// neighbours' light are, it changes by a few times across the table, not by orders of
/// magnitude, and a straight line saves an exponential per point.
struct Plain {
    l0: Vec<Vec4>,
    n_mu_s: usize,
}

impl Plain {
    fn of(t: &Transfer) -> Plain {
        Plain {
            l0: t.texels.iter().map(|x| exp4(x[LN_L0])).collect(),
            n_mu_s: t.n_mu_s,
        }
    }

    #[inline]
    fn l0(&self, ((x0, x1, wx), (y0, y1, wy)): At) -> Vec4 {
        let t = |i: usize, j: usize| self.l0[j * self.n_mu_s + i];
        t(x0, y0)
            .lerp(t(x1, y0), wx)
            .lerp(t(x0, y1).lerp(t(x1, y1), wx), wy)
    }
}

/// Replaces the tail of every texel whose sun is up by `ρ f / (1 − f)` (module doc), for the
/// tables `ts` of `groups` (one grid), folded into the texel's magnitude.
pub(super) fn order_three(
    ts: &mut [Transfer],
    shell: &Shell,
    (media, groups): (&Media, &[(&GroupCoefficients, &SunTransmittance)]),
    spec: &TransferSpec,
) {
    let Some(first) = ts.first() else {
        return;
    };
    let (n_r, n_mu_s, ng) = (first.n_r, first.n_mu_s, ts.len());
    let rb = shell.bottom_radius;
    let tiny = Vec4::splat(1e-37);
    let plain: Vec<Plain> = ts.iter().map(Plain::of).collect();
    // Per r, per lit μs texel: its index and per group ρ.
    let ratios: Vec<Vec<(usize, Vec<Vec4>)>> = (0..n_r)
        .into_par_iter()
        .map(|ir| {
            let t0 = &ts[0];
            let (r, _) = t0.cell(0, ir);
            // The lit texels of this row: (index, μs, per group L₀(x)).
            let lit: Vec<(usize, f64, Vec<Vec4>)> = (0..n_mu_s)
                .map(|i| (i, t0.cell(i, ir).1))
                .filter(|&(_, mu_s)| mu_s >= 0.0)
                .map(|(i, mu_s)| {
                    let at = t0.at(r, mu_s);
                    (i, mu_s, plain.iter().map(|t| t.l0(at).max(tiny)).collect())
                })
                .collect();
            if lit.is_empty() {
                return Vec::new();
            }
            let (n_theta, n_phi) = spec.directions;
            let coarse = ((n_theta / 4).max(4), (n_phi / 2).max(4));
            let rings = Rings::new(coarse.0, coarse.1, horizon_cosine(r, rb), true);
            let total = rings.total();
            // Per lit texel and group: f's integral weighted by L₀(y)/L₀(x).
            let mut weighted = vec![vec![Vec4::ZERO; ng]; lit.len()];
            let mut f = vec![Vec4::ZERO; ng];
            let mut nodes: Vec<(usize, f64, f64)> = Vec::new();
            let mut node_w: Vec<Vec<Vec4>> = vec![Vec::new(); ng];
            let mut acc = vec![Vec4::ZERO; ng];
            for &ring in &rings.rings {
                let ray = TracedRay::new(shell, media, groups, r, ring.0, spec.steps);
                for (f, rg) in f.iter_mut().zip(&ray.groups) {
                    *f += rg.transfer * (2.0 * ring.1 as f32 * PI as f32 / total);
                }
                reading_points(&ray, &mut nodes, &mut node_w);
                for ((_, mu_s, l0x), weighted) in lit.iter().zip(weighted.iter_mut()) {
                    let sin_s = safe_sqrt(1.0 - mu_s * mu_s);
                    for (w, dw) in rings.cells(ring) {
                        let nu = sin_s * w.x as f64 + mu_s * ring.0;
                        acc.fill(Vec4::ZERO);
                        for (k, &(_, r_y, d_y)) in nodes.iter().enumerate() {
                            let at = t0.at(r_y, mu_s_at(r, *mu_s, nu, d_y, r_y));
                            for ((a, t), nw) in acc.iter_mut().zip(&plain).zip(&node_w) {
                                *a += nw[k] * t.l0(at);
                            }
                        }
                        if ray.ground {
                            // As f takes it: the ground reflects a uniform radiance L₀/4π
                            // as a L₀/4π. (Its order 2 strictly, a E₁/π from the sky's
                            // single-scattered irradiance E₁, measured further from the
                            // order loop: docs/accuracy.md.)
                            let at = t0.at(rb, mu_s_at(r, *mu_s, nu, ray.d, rb));
                            for ((a, t), rg) in acc.iter_mut().zip(&plain).zip(&ray.groups) {
                                *a += rg.t_ground * rg.g.ground_albedo * t.l0(at);
                            }
                        }
                        for ((s, a), l0x) in weighted.iter_mut().zip(&acc).zip(l0x) {
                            *s += *a / *l0x * (dw / total);
                        }
                    }
                }
            }
            lit.iter()
                .zip(weighted)
                .map(|((i, _, _), weighted)| {
                    // ρ on the coarse rings: the mean of L₀(y)/L₀(x) over f's weights.
                    let rho = weighted
                        .iter()
                        .zip(&f)
                        .map(|(s, f)| Vec4::select(f.cmpgt(Vec4::ZERO), *s / *f, Vec4::ONE))
                        .collect();
                    (*i, rho)
                })
                .collect()
        })
        .collect();
    for (ir, row) in ratios.iter().enumerate() {
        for (i, ratio) in row {
            for (t, ratio) in ts.iter_mut().zip(ratio) {
                let texel = &mut t.texels[ir * n_mu_s + i];
                let tail = texel[TAIL] * *ratio;
                fold(texel, tail);
            }
        }
    }
}

/// The points of `ray` at which `L₀` is read, as (segment, radius, distance), and per group
/// the weight `σs Δs` of the segments on each, split linearly between the two around them.
fn reading_points(ray: &TracedRay, nodes: &mut Vec<(usize, f64, f64)>, node_w: &mut [Vec<Vec4>]) {
    // At the segments `super::gather` reads its source at, and taken linearly in the segment
    // index between them as it is: L₀ is smooth along the ray by day.
    nodes.clear();
    nodes.extend(strided(ray.segs.len()).map(|i| {
        let s = &ray.segs[i];
        (i, s.r_mid, s.d_mid)
    }));
    for (w, rg) in node_w.iter_mut().zip(&ray.groups) {
        w.clear();
        w.resize(nodes.len(), Vec4::ZERO);
        let mut k = 0;
        for (i, (s_r, s_m, _)) in rg.terms.iter().enumerate() {
            while k + 1 < nodes.len() && nodes[k + 1].0 < i {
                k += 1;
            }
            let sigma = *s_r + *s_m;
            match nodes.get(k + 1) {
                Some(&(i1, _, _)) if i >= nodes[k].0 && i1 > nodes[k].0 => {
                    let t = (i - nodes[k].0) as f32 / (i1 - nodes[k].0) as f32;
                    w[k] += sigma * (1.0 - t);
                    w[k + 1] += sigma * t;
                }
                _ => w[k] += sigma,
            }
        }
    }
}

/// The texel's tail folded into its magnitude, `L₀ (1 + tail)`, interpolated geometrically
/// as L₀ is (the source reads only the product); a texel whose sun is set keeps its
/// `f / (1 − f)` apart, as before.
fn fold(texel: &mut Texel, tail: Vec4) {
    let l = (exp4(texel[LN_L0]) * (Vec4::ONE + tail)).max(Vec4::splat(1e-37));
    texel[LN_L0] = ln4(l);
    texel[TAIL] = Vec4::ZERO;
}
