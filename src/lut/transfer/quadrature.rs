//! The quadrature of the transfer series: rings of directions crowded toward the horizon,
//! rays traced once per ring, and the Mie phase's Legendre moments.

use crate::atmosphere::{phase_mie, phase_rayleigh};
use crate::geometry::param::Shell;
use crate::geometry::{mu_s_at, safe_sqrt};
use crate::lut::medium::{GroupCoefficients, Media};
use crate::lut::segments::{Segment, cut_ray, segment_weights, total_transmittance};
use crate::lut::transmittance::{
    SunAtRadius, SunAtRadius4, SunProbe, SunProbes4, SunTransmittance, probes_along4,
};
use glam::{Vec3, Vec4};
use std::f64::consts::PI;

/// How the cells of a ring crowd toward the sun's azimuth φ = 0 ([`Rings::cells`]): the
/// single-scattered light a point receives peaks there (Mie's aureole, and under a low sun
/// the bright horizon below it), which even cells under-resolved; the scenes this moved, and
/// why not 2, are in docs/accuracy.md ("The transfer series from the neighbours' light").
const PHI_CROWD: f64 = 1.5;

/// The rings of a sphere quadrature, `(μ, Δμ)`, crowded quadratically toward the horizon's
/// cosine `mu_h` from both sides, `μ = μh ∓ (1 ± μh) u²`: single scattering is brightest in a
/// narrow band at the horizon (the longest paths), which uniform rings either miss or
/// straddle, and no ring straddles the ground's edge. With `lower` false only the rings
/// above μh are made (the sky hemisphere, with μh = 0). Each ring is cut into
/// [`Rings::half_phi`] cells over φ ∈ (0, π), crowded toward the sun's azimuth
/// ([`PHI_CROWD`]); the other side mirrors it (the light is symmetric about the sun's
/// vertical plane), so a cell's solid angle is `2 Δμ Δφ`.
pub(super) struct Rings {
    pub(super) rings: Vec<(f64, f64)>,
    pub(super) half_phi: usize,
}

impl Rings {
    pub(super) fn new(n_theta: usize, n_phi: usize, mu_h: f64, lower: bool) -> Rings {
        let mut edges = Vec::with_capacity(n_theta + 1);
        let n_below = if lower { n_theta / 2 } else { 0 };
        let n_above = n_theta - n_below;
        for k in 0..n_below {
            let u = 1.0 - k as f64 / n_below as f64;
            edges.push(mu_h - (1.0 + mu_h) * u * u);
        }
        for k in 0..=n_above {
            let u = k as f64 / n_above as f64;
            edges.push(mu_h + (1.0 - mu_h) * u * u);
        }
        Rings {
            rings: edges
                .windows(2)
                .map(|e| (0.5 * (e[0] + e[1]), e[1] - e[0]))
                .collect(),
            half_phi: (n_phi / 2).max(1),
        }
    }

    /// The directions of ring (μ, Δμ) and their solid angles.
    pub(super) fn cells(&self, (mu, dmu): (f64, f64)) -> impl Iterator<Item = (Vec3, f32)> + '_ {
        let sin = safe_sqrt(1.0 - mu * mu);
        let n = self.half_phi as f64;
        (0..self.half_phi).map(move |j| {
            // φ = π u^PHI_CROWD: the cells narrow toward the sun's azimuth. The midpoint
            // rule on them integrates cos φ and cos² φ over (0, π) within 0.7 % of ∫|cos φ|
            // and 0.23 % (with 6 cells; even cells integrate both exactly, but placing each
            // cell at its mean cosine would cost cos² φ 3 %).
            let edge = |k: usize| PI * (k as f64 / n).powf(PHI_CROWD);
            let (a, b) = (edge(j), edge(j + 1));
            let phi = 0.5 * (a + b);
            let dw = (2.0 * dmu * (b - a)) as f32;
            let w = Vec3::new(
                (sin * phi.cos()) as f32,
                (sin * phi.sin()) as f32,
                mu as f32,
            );
            (w, dw)
        })
    }

    /// Sum of the solid angles: 4π for the sphere (2π for the hemisphere) up to rounding.
    pub(super) fn total(&self) -> f32 {
        self.rings
            .iter()
            .map(|&(_, dmu)| 2.0 * dmu as f32 * PI as f32)
            .sum()
    }
}

/// One ray from radius r at zenith cosine μ, cut into segments once for every direction of
/// its ring, every sun and every channel group: the sun only changes ν and the sun angle
/// along it, a group only the weights.
pub(super) struct TracedRay<'a> {
    pub(super) r: f64,
    pub(super) d: f64,
    pub(super) ground: bool,
    pub(super) segs: Vec<Segment>,
    /// Per channel group, in the order given.
    pub(super) groups: Vec<RayGroup<'a>>,
    /// The sun at each segment's middle for four suns at a time ([`TracedRay::single4`]),
    /// the same for every group (their tables have one size).
    suns4: Vec<SunAtRadius4<'a>>,
}

/// One channel group's view of a [`TracedRay`].
pub(super) struct RayGroup<'a> {
    pub(super) g: &'a GroupCoefficients,
    pub(super) sun: &'a SunTransmittance,
    pub(super) weights: Vec<Vec4>,
    /// Per segment: σs Δs (Rayleigh, Mie) times the segment weight, and the sun's
    /// transmittance there, r fixed.
    pub(super) terms: Vec<(Vec4, Vec4, SunAtRadius<'a>)>,
    /// Transmittance to the ground (0 for rays that leave at the top).
    pub(super) t_ground: Vec4,
    /// `∫ T σs dy` (+ `T · a` at the ground): what the surroundings send back of a uniform
    /// radiance of 1.
    pub(super) transfer: Vec4,
}

impl<'a> TracedRay<'a> {
    pub(super) fn new(
        shell: &Shell,
        media: &Media,
        groups: &[(&'a GroupCoefficients, &'a SunTransmittance)],
        r: f64,
        mu: f64,
        steps: usize,
    ) -> TracedRay<'a> {
        let (ground, d, segs) = cut_ray(shell, media, r, mu, steps);
        let groups: Vec<RayGroup<'a>> = groups
            .iter()
            .map(|&(g, sun)| {
                let mut weights = Vec::with_capacity(segs.len());
                segment_weights(g, &segs, &mut weights);
                let mut transfer = Vec4::ZERO;
                let terms = segs
                    .iter()
                    .zip(&weights)
                    .map(|(s, wt)| {
                        let (s_r, s_m) = (
                            *wt * g.rayleigh_scattering * s.columns.x,
                            *wt * g.mie_scattering * s.columns.y,
                        );
                        transfer += s_r + s_m;
                        (s_r, s_m, sun.at_radius(s.r_mid))
                    })
                    .collect();
                let t_ground = if ground {
                    total_transmittance(g, &segs)
                } else {
                    Vec4::ZERO
                };
                // The ground reflects an ambient radiance of 1 as a radiance a (it receives π).
                transfer += t_ground * g.ground_albedo;
                RayGroup {
                    g,
                    sun,
                    weights,
                    terms,
                    t_ground,
                    transfer,
                }
            })
            .collect();
        let suns4 = groups
            .first()
            .map_or_else(Vec::new, |first| first.sun.at_segments4(&segs));
        TracedRay {
            r,
            d,
            ground,
            segs,
            groups,
            suns4,
        }
    }

    /// Single scattering `L₁` per unit solar irradiance along this ray with the sun at μs and
    /// `ν = ω·sun`, the directly lit ground included, for every group (`out[k]`). The phase
    /// functions and the sun's geometry at each segment are the same for all groups;
    /// `probes` is scratch space.
    pub(super) fn single(
        &self,
        mie_g: f64,
        (mu_s, nu): (f64, f64),
        probes: &mut Vec<Option<SunProbe>>,
        out: &mut [Vec4],
    ) {
        let p_r = phase_rayleigh(nu) as f32;
        let p_m = phase_mie(nu, mie_g) as f32;
        let Some(first) = self.groups.first() else {
            return;
        };
        probes.clear();
        probes.extend(
            self.segs
                .iter()
                .zip(&first.terms)
                .map(|(s, (_, _, t))| t.probe(mu_s_at(self.r, mu_s, nu, s.d_mid, s.r_mid))),
        );
        let rb = first.sun.shell.bottom_radius;
        let mu_s_g = self.ground.then(|| mu_s_at(self.r, mu_s, nu, self.d, rb));
        for (o, rg) in out.iter_mut().zip(&self.groups) {
            let mut l1 = Vec4::ZERO;
            for ((s_r, s_m, t_sun), p) in rg.terms.iter().zip(probes.iter()) {
                // A set sun adds nothing (the single-group sum added a zero there).
                if let Some(p) = p {
                    l1 += t_sun.at_probe(*p) * (*s_r * p_r + *s_m * p_m);
                }
            }
            if let Some(mu_s_g) = mu_s_g {
                l1 += rg.t_ground * rg.g.ground_albedo / PI as f32
                    * rg.sun.direct_irradiance_factor(rb, mu_s_g);
            }
            *o = l1;
        }
    }
}

impl TracedRay<'_> {
    /// [`TracedRay::single`] for four suns `(μs, ν)` at a time, into `out[k][l]` for group k
    /// and sun l: each segment's sun geometry four lanes at a time in f32
    /// ([`SunAtRadius4`], within f32 rounding of the one-sun probe). `probes` is scratch
    /// space.
    pub(super) fn single4(
        &self,
        mie_g: f64,
        suns: [(f64, f64); 4],
        probes: &mut Vec<Option<SunProbes4>>,
        out: &mut [[Vec4; 4]],
    ) {
        let p_r = suns.map(|(_, nu)| phase_rayleigh(nu) as f32);
        let p_m = suns.map(|(_, nu)| phase_mie(nu, mie_g) as f32);
        let Some(first) = self.groups.first() else {
            return;
        };
        probes_along4(self.r, suns, (&self.segs, &self.suns4), probes);
        let rb = first.sun.shell.bottom_radius;
        let mu_s_g = suns.map(|(mu_s, nu)| mu_s_at(self.r, mu_s, nu, self.d, rb));
        for (o, rg) in out.iter_mut().zip(&self.groups) {
            let mut l1 = [Vec4::ZERO; 4];
            for (((s_r, s_m, _), p), sun4) in rg.terms.iter().zip(probes.iter()).zip(&self.suns4) {
                if let Some(p) = p {
                    let t_sun = rg.sun.at_probes4(sun4, p);
                    for (l, (l1, t)) in l1.iter_mut().zip(t_sun).enumerate() {
                        *l1 += t * (*s_r * p_r[l] + *s_m * p_m[l]);
                    }
                }
            }
            if self.ground {
                for (l1, mu_s_g) in l1.iter_mut().zip(mu_s_g) {
                    *l1 += rg.t_ground * rg.g.ground_albedo / PI as f32
                        * rg.sun.direct_irradiance_factor(rb, mu_s_g);
                }
            }
            *o = l1;
        }
    }
}

/// Legendre coefficients `k_l = 2π ∫ p(c) P_l(c) dc` (l = 1, 2) of the Cornette–Shanks phase,
/// by the midpoint rule on a grid fine enough for g = 0.999's peak to be summed well.
pub(super) fn mie_legendre(g: f64) -> (f32, f32) {
    let n = 20000;
    let (mut k1, mut k2) = (0.0, 0.0);
    for i in 0..n {
        // Crowded toward c = 1 (c = 1 − 2u²), where the peak is.
        let (u0, u1) = (i as f64 / n as f64, (i + 1) as f64 / n as f64);
        let (c0, c1) = (1.0 - 2.0 * u0 * u0, 1.0 - 2.0 * u1 * u1);
        let c = 0.5 * (c0 + c1);
        let w = 2.0 * PI * phase_mie(c, g) * (c0 - c1);
        k1 += w * c;
        k2 += w * 0.5 * (3.0 * c * c - 1.0);
    }
    (k1 as f32, k2 as f32)
}
