//! Multiple scattering of one scene from the angular moments of single scattering, with the
//! orders ≥ 3 as a transfer series (after Hillaire 2020, "A Scalable and
//! Production Ready Sky and Atmosphere Rendering Technique", §5.5): a small (r, μs) table
//! instead of the order loop on the 4-D grid.
//!
//! At a point x with the sun at μs, over the sphere of directions ω and along each ray from
//! x (the same segments as every other integral here):
//!
//! - the moments of the single-scattered light arriving at x (exact phase functions, the
//!   directly lit ground included): `L₀ = ∮ L₁ dω`, `m = ∮ ω L₁ dω`, `M = ∮ ω ωᵀ L₁ dω`;
//! - `f(x) = ∮ ∫ T(x→y) σs(y) dy dω / 4π` (+ the ground's `T · a` for rays that hit it), the
//!   fraction of an isotropic, locally uniform radiance that the surroundings scatter back.
//!
//! Order 2 is then exact for Rayleigh, whose phase is quadratic in the cosine:
//! `∮ p_R(v·ω) L₁ dω = 3/16π · (L₀ + vᵀMv)`; the Mie phase is taken to its first three
//! Legendre terms, `∮ p_M(v·ω) L₁ dω ≈ (L₀ + 3 k₁ v·m + 5/2 k₂ (3 vᵀMv − L₀)) / 4π`.
//! If the light arriving at x's neighbours is that arriving at x, order n + 1 is order n times
//! f, so orders ≥ 3 add `f / (1 − f)` times order 2. Hillaire spreads that tail isotropically;
//! here it keeps the angular shape of order 2, whose main feature (more light arriving near
//! the horizon, the longest paths through a thin shell) every order inherits from the one
//! before, and it measured closer to the order loop and to the reference than the isotropic
//! tail (docs/accuracy.md, design). Where a texel's sun is up, order 3 is taken from what
//! the neighbours do receive, `ρ f` times order 2 ([`neighbours`]). A view integrates this
//! source along its own segments next to its exact single scattering.
//!
//! The approximation holds where the series converges fast and no order has a sharp feature
//! of its own: a thin sky without a strong Mie layer. The plan uses it only there (and only
//! where the largest f stays below [`F_MAX`]); elsewhere the order loop runs.

mod neighbours;
mod quadrature;

use super::coords::SunRange;
use super::medium::{GroupCoefficients, Media, exp4};
use super::multiple::{IrradianceTable, local_view};
use super::segments::Segment;
use super::transmittance::SunTransmittance;
use crate::geometry::param::Shell;
use crate::geometry::{Ray, horizon_cosine, mu_s_at, safe_sqrt};
use glam::Vec4;
use quadrature::{Rings, TracedRay, mie_legendre};
use rayon::prelude::*;
use serde::Serialize;
use std::f64::consts::PI;

/// Largest transfer fraction f the plan accepts: beyond it orders ≥ 3 carry too much of the
/// light for a series that assumes every point's neighbours receive what it receives.
pub const F_MAX: f32 = 0.5;

/// [`super::OrderReport::method`] of a set built this way.
pub const METHOD: &str = "moments and transfer series";

/// Sizes of the transfer table.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct TransferSpec {
    /// Texels in r (linear in altitude from the ground to the top).
    pub r: usize,
    /// Texels in μs over the scene's sun range.
    pub mu_s: usize,
    /// Quadrature of the sphere: (θ rings, φ cells over the full circle).
    pub directions: (usize, usize),
    /// Segments per ray.
    pub steps: usize,
    /// Segments per ray of the ground's sky irradiance ([`ground_irradiance`]): in twilight
    /// the light of a ray from the ground comes from its far, lit end, which the table's
    /// count leaves to a few long segments (docs/accuracy.md, "The ground's sky irradiance in
    /// twilight").
    pub ground_steps: usize,
}

/// Texel layout: `ln(L₀ / 4π)` (interpolated geometrically: twilight light falls by orders of
/// magnitude across the table), then per unit L₀ the moments `m_x, m_z, M_xx, M_yy, M_zz,
/// M_xz` (the local frame has z up and the sun in the xz half-plane, so `m_y`, `M_xy`, `M_yz`
/// vanish), then the tail factor `f / (1 − f)` of orders ≥ 3. Where the texel's sun is up the
/// tail is `ρ f / (1 − f)` from the neighbours' light ([`neighbours`]), folded into the first
/// entry, `ln(L₀ (1 + tail) / 4π)`, and the last is 0.
const LN_L0: usize = 0;
const TAIL: usize = 7;
pub(in crate::lut) type Texel = [Vec4; 8];

/// A point's place on a transfer table ([`Transfer::at`]).
type At = ((usize, usize, f32), (usize, usize, f32));

/// The moments of single scattering over (r, μs), for one channel group.
#[derive(Clone, Debug)]
pub struct Transfer {
    pub(in crate::lut) shell: Shell,
    pub(in crate::lut) n_r: usize,
    pub(in crate::lut) n_mu_s: usize,
    /// The sun zenith cosines the table covers, and how its texels are spaced.
    pub(in crate::lut) sun_axis: SunRange,
    /// The altitude axis' slope a at the ground: texel coordinate u lies at the altitude
    /// fraction `y = u (a + (1 − a) u)` ([`altitude_slope`]).
    pub(in crate::lut) altitude_slope: f64,
    pub(in crate::lut) texels: Vec<Texel>,
    /// Legendre coefficients k₁, k₂ of the Mie phase function.
    pub(in crate::lut) mie_k: (f32, f32),
    /// Largest transfer fraction f over the table and the lanes.
    pub f_max: f32,
}

/// The source of orders ≥ 2 per unit scattering coefficient, Rayleigh and Mie.
#[derive(Clone, Copy, Debug, Default)]
pub struct Source {
    pub rayleigh: Vec4,
    pub mie: Vec4,
}

impl Transfer {
    /// Memory held, bytes.
    pub fn bytes(&self) -> usize {
        self.texels.len() * std::mem::size_of::<Texel>()
    }

    fn cell(&self, i_mu_s: usize, ir: usize) -> (f64, f64) {
        let s = &self.shell;
        let unit = |i: usize, n: usize| super::table::Grid4::unit(i, n);
        let u = unit(ir, self.n_r);
        let a = self.altitude_slope;
        let r = s.bottom_radius + u * (a + (1.0 - a) * u) * (s.top_radius - s.bottom_radius);
        (r, self.sun_axis.mu_s(unit(i_mu_s, self.n_mu_s)))
    }

    /// Where (r, μs) falls on the table: the two texels and the weight of the second on
    /// the μs axis, then on the r axis (the same for every group's table of one build).
    fn at(&self, r: f64, mu_s: f64) -> At {
        let s = &self.shell;
        let axis = super::table::axis;
        let y = ((r - s.bottom_radius) / (s.top_radius - s.bottom_radius)).max(0.0);
        // u of y = u (a + (1 − a) u), in the form that holds at a = 1 and a = 0 alike.
        let a = self.altitude_slope;
        let u = 2.0 * y / (a + (a * a + 4.0 * (1.0 - a) * y).sqrt()).max(1e-300);
        (
            axis(self.sun_axis.unit(mu_s), self.n_mu_s),
            axis(u, self.n_r),
        )
    }

    /// The interpolated texel at (r, μs), `L₀ / 4π` in place of its logarithm.
    fn texel(&self, r: f64, mu_s: f64) -> Texel {
        let ((x0, x1, wx), (y0, y1, wy)) = self.at(r, mu_s);
        let at = |i: usize, j: usize| &self.texels[j * self.n_mu_s + i];
        let (a, b, c, d) = (at(x0, y0), at(x1, y0), at(x0, y1), at(x1, y1));
        let mut out: Texel =
            std::array::from_fn(|k| a[k].lerp(b[k], wx).lerp(c[k].lerp(d[k], wx), wy));
        out[LN_L0] = exp4(out[LN_L0]);
        out
    }

    /// The source of orders ≥ 2 at (r, μs) toward the view (μ, ν) of the point's own frame.
    #[inline]
    pub fn source(&self, r: f64, mu: f64, mu_s: f64, nu: f64) -> Source {
        self.source_toward(r, mu_s, local_view(mu, mu_s, nu))
    }

    /// [`Transfer::source`] toward `v`, the view in the local frame ([`local_view`]).
    #[inline]
    fn source_toward(&self, r: f64, mu_s: f64, v: glam::Vec3) -> Source {
        let t = self.texel(r, mu_s);
        let l = t[LN_L0]; // L₀ / 4π
        // v·m and vᵀMv per unit L₀.
        let vm = t[1] * v.x + t[2] * v.z;
        let vmv =
            t[3] * (v.x * v.x) + t[4] * (v.y * v.y) + t[5] * (v.z * v.z) + t[6] * (2.0 * v.x * v.z);
        // Order 2 and, in its shape, orders ≥ 3: × (1 + tail) (a lit texel's is folded into l).
        let all = l * (Vec4::ONE + t[TAIL]);
        // 3/16π (L₀ + vᵀMv) = (3/4) (L₀/4π) (1 + vᵀMv/L₀).
        let rayleigh = all * (Vec4::ONE + vmv) * 0.75;
        let (k1, k2) = self.mie_k;
        let mie = (all * (Vec4::ONE + vm * (3.0 * k1) + (vmv * 3.0 - Vec4::ONE) * (2.5 * k2)))
            .max(Vec4::ZERO);
        Source { rayleigh, mie }
    }
}

/// A transfer table's sun axis over `(lo, hi)`: even by day (lo ≥ 0.1); a scene's that
/// reaches twilight crowds its texels toward the scene's own sun `sun_at_observer`
/// ([`SunRange`]), where the light its views see changes fastest (crowding at μs = 0 instead
/// was worse than even texels deep in twilight); an altitude set's (every sun, `None`)
/// toward μs = 0 with a wider scale, as every sunset passes there. The scales were chosen
/// against the same plans with many even texels (docs/accuracy.md, "Scene sizes by the
/// error budget").
fn twilight_axis((lo, hi): (f64, f64), sun_at_observer: Option<f64>) -> SunRange {
    match sun_at_observer {
        Some(centre) if lo < 0.1 => SunRange::new((lo, hi), TWILIGHT_CROWD).centred(centre),
        None if lo < 0.1 => SunRange::new((lo, hi), ALTITUDE_CROWD),
        _ => SunRange::new((lo, hi), 0.0),
    }
}

/// The slope a of a transfer table's altitude axis at the ground, `y = u (a + (1 − a) u)`
/// (y the altitude fraction, u the texel coordinate; 1 is even). By day the light a point
/// near the ground receives changes fastest there (the dense air, and under a low sun its
/// transmittance to the sun), and the even axis left the scene plan low from the ground; in
/// twilight the light comes from the lit air high up, where crowding toward the ground thins
/// the texels. So a scene's axis goes from [`DAY_ALTITUDE_SLOPE`] with its sun up to even
/// with its sun 6° below the horizon; an altitude set (every sun, `None`) takes the day's.
/// What each moved is in docs/accuracy.md ("The transfer table's altitude axis").
fn altitude_slope(sun_at_observer: Option<f64>) -> f64 {
    // 0 at μs ≤ −sin 6°, 1 at μs ≥ 0, smooth between: answers stay continuous in the sun.
    let day = sun_at_observer.map_or(1.0, |mu_s| {
        let t = (mu_s / TWILIGHT_DEPTH_SIN + 1.0).clamp(0.0, 1.0);
        t * t * (3.0 - 2.0 * t)
    });
    1.0 + (DAY_ALTITUDE_SLOPE - 1.0) * day
}

/// The day's slope of the altitude axis at the ground ([`altitude_slope`]).
const DAY_ALTITUDE_SLOPE: f64 = 0.0;

/// sin 6°: how far below the horizon a scene's sun leaves the day's altitude axis.
const TWILIGHT_DEPTH_SIN: f64 = 0.104_528_463_267_653_47;

/// The scale of a scene transfer table's crowding in twilight ([`twilight_axis`]).
const TWILIGHT_CROWD: f64 = 0.03;

/// The scale of an altitude set's crowding toward μs = 0 ([`twilight_axis`]).
const ALTITUDE_CROWD: f64 = 0.1;

/// Builds the moments over (r, μs) for each channel group of `groups` (its coefficients and
/// transmittance to the sun): the rings, the rays' segments and the sun's geometry along
/// them are made once for all groups, and each group's sums run in the same order as alone.
pub fn build(
    shell: &Shell,
    media: &Media,
    groups: &[(&GroupCoefficients, &SunTransmittance)],
    spec: &TransferSpec,
    (mu_s_range, sun_at_observer): ((f64, f64), Option<f64>),
) -> Vec<Transfer> {
    let ng = groups.len();
    let template = Transfer {
        shell: *shell,
        n_r: spec.r,
        n_mu_s: spec.mu_s,
        sun_axis: twilight_axis(mu_s_range, sun_at_observer),
        altitude_slope: altitude_slope(sun_at_observer),
        texels: Vec::new(),
        mie_k: if media.mie.is_some() {
            mie_legendre(media.mie_g)
        } else {
            (0.0, 0.0)
        },
        f_max: 0.0,
    };
    let rb = shell.bottom_radius;
    // One task per r: every μs texel there shares the rays of its quadrature. Per r, per
    // group, per μs: the texel and the transfer fraction.
    let rows: Vec<Vec<Vec<(Texel, Vec4)>>> = (0..spec.r)
        .into_par_iter()
        .map(|ir| {
            let (r, _) = template.cell(0, ir);
            let rings = Rings::new(
                spec.directions.0,
                spec.directions.1,
                horizon_cosine(r, rb),
                true,
            );
            // Normalised so that the weights integrate a constant exactly.
            let to_sphere = 4.0 * PI as f32 / rings.total();
            // `[μs][group]`.
            let mut moments = vec![[Vec4::ZERO; 7]; spec.mu_s * ng];
            let mut f = vec![Vec4::ZERO; ng];
            let (mut probes, mut l1) = (Vec::new(), vec![[Vec4::ZERO; 4]; ng]);
            // Every (μs texel, direction) of a ring, four suns at a time.
            let mut suns = Vec::new();
            for &ring in &rings.rings {
                let ray = TracedRay::new(shell, media, groups, r, ring.0, spec.steps);
                for (f, rg) in f.iter_mut().zip(&ray.groups) {
                    *f += rg.transfer * (2.0 * ring.1 as f32 * PI as f32 / rings.total());
                }
                suns.clear();
                for imu_s in 0..spec.mu_s {
                    let (_, mu_s) = template.cell(imu_s, ir);
                    let sin_s = safe_sqrt(1.0 - mu_s * mu_s);
                    for (w, dw) in rings.cells(ring) {
                        suns.push((imu_s, mu_s, sin_s * w.x as f64 + mu_s * ring.0, w, dw));
                    }
                }
                for four in suns.chunks(4) {
                    // A short last chunk repeats its last sun in the lanes it lacks.
                    let at = |l: usize| four[l.min(four.len() - 1)];
                    let lanes: [(f64, f64); 4] = std::array::from_fn(|l| (at(l).1, at(l).2));
                    ray.single4(media.mie_g, lanes, &mut probes, &mut l1);
                    for (l, &(imu_s, _, _, w, dw)) in four.iter().enumerate() {
                        let ms = &mut moments[imu_s * ng..(imu_s + 1) * ng];
                        for (m, l) in ms.iter_mut().zip(l1.iter().map(|l1| l1[l])) {
                            let l = l * (dw * to_sphere);
                            m[0] += l;
                            m[1] += l * w.x;
                            m[2] += l * w.z;
                            m[3] += l * (w.x * w.x);
                            m[4] += l * (w.y * w.y);
                            m[5] += l * (w.z * w.z);
                            m[6] += l * (w.x * w.z);
                        }
                    }
                }
            }
            (0..ng)
                .map(|k| {
                    let (e_sun, f) = (groups[k].0.solar_irradiance, f[k]);
                    moments
                        .iter()
                        .skip(k)
                        .step_by(ng)
                        .map(|m| texel_of(m, e_sun, f))
                        .collect()
                })
                .collect()
        })
        .collect();
    let mut out: Vec<Transfer> = (0..ng)
        .map(|k| {
            let g = groups[k].0;
            let mut out = Transfer {
                texels: Vec::with_capacity(spec.r * spec.mu_s),
                ..template.clone()
            };
            for (texel, f) in rows.iter().flat_map(|row| row[k].iter()) {
                for lane in 0..g.lanes {
                    out.f_max = out.f_max.max(f[lane]);
                }
                out.texels.push(*texel);
            }
            out
        })
        .collect();
    neighbours::order_three(&mut out, shell, (media, groups), spec);
    for (out, (g, _)) in out.iter_mut().zip(groups) {
        // Padding lanes: exp(0) = 1 must not leak into them.
        if g.lanes < 4 {
            let live = Vec4::select(g.solar_irradiance.cmpgt(Vec4::ZERO), Vec4::ONE, Vec4::ZERO);
            for t in &mut out.texels {
                t[LN_L0] = Vec4::select(live.cmpgt(Vec4::ZERO), t[LN_L0], Vec4::splat(-100.0));
            }
        }
    }
    out
}

/// One texel of the table from its moments `m` (per unit solar irradiance), the solar
/// irradiance and the transfer fraction f, and f itself.
fn texel_of(m: &[Vec4; 7], e_sun: Vec4, f: Vec4) -> (Texel, Vec4) {
    let l0 = m[0] * e_sun;
    let inv = Vec4::ONE / m[0].max(Vec4::splat(1e-37));
    // f < 1 in any medium that absorbs or leaks at the top; the clamp only keeps a
    // pathological texel finite (the plan rejects f > F_MAX anyway).
    let tail = f / (Vec4::ONE - f).max(Vec4::splat(1e-3));
    let ln_l = (l0 / (4.0 * PI as f32)).max(Vec4::splat(1e-37));
    let texel = [
        Vec4::new(ln_l.x.ln(), ln_l.y.ln(), ln_l.z.ln(), ln_l.w.ln()),
        m[1] * inv,
        m[2] * inv,
        m[3] * inv,
        m[4] * inv,
        m[5] * inv,
        m[6] * inv,
        tail,
    ];
    (texel, f)
}

/// Sky irradiance on the ground, orders ≥ 1 (single scattering exact, the rest from the
/// moments), for the ground bounce of ground views: `E(μs) = ∫_{up} L(ω) cos θ dω`, over the
/// μs texels of the transfer table; one table per group of `groups`, whose tables are
/// `transfers`, from rays traced once for all of them.
pub fn ground_irradiance(
    shell: &Shell,
    media: &Media,
    groups: &[(&GroupCoefficients, &SunTransmittance)],
    transfers: &[Transfer],
    spec: &TransferSpec,
) -> Vec<IrradianceTable> {
    let rb = shell.bottom_radius;
    let ng = groups.len();
    let Some(first) = transfers.first() else {
        return Vec::new();
    };
    let rings = Rings::new(
        (spec.directions.0 / 2).max(4),
        spec.directions.1,
        0.0,
        false,
    );
    let rays: Vec<TracedRay> = rings
        .rings
        .iter()
        .map(|&(mu, _)| TracedRay::new(shell, media, groups, rb, mu, spec.ground_steps))
        .collect();
    // Normalised so that a uniform radiance of 1 gives exactly π.
    let cos_sum: f32 = rings
        .rings
        .iter()
        .flat_map(|&ring| rings.cells(ring))
        .map(|(w, dw)| w.z * dw)
        .sum();
    let norm = PI as f32 / cos_sum.max(1e-30);
    let n = first.n_mu_s;
    let cells: Vec<Vec<Vec4>> = (0..n)
        .into_par_iter()
        .map(|i| {
            let (_, mu_s) = first.cell(i, 0);
            let sin_s = safe_sqrt(1.0 - mu_s * mu_s);
            let mut e = vec![Vec4::ZERO; ng];
            let (mut probes, mut l1) = (Vec::new(), vec![Vec4::ZERO; ng]);
            let mut nodes = Nodes::default();
            for (&ring, ray) in rings.rings.iter().zip(&rays) {
                for (w, dw) in rings.cells(ring) {
                    let nu = sin_s * w.x as f64 + mu_s * ring.0;
                    ray.single(media.mie_g, (mu_s, nu), &mut probes, &mut l1);
                    let view = Ray {
                        r: rb,
                        mu: ring.0,
                        mu_s,
                        nu,
                        ground: ray.ground,
                    };
                    nodes.of(&view, &ray.segs);
                    for (((e, l1), rg), t) in e.iter_mut().zip(&l1).zip(&ray.groups).zip(transfers)
                    {
                        let lm = gather(t, rg.g, &nodes, &ray.segs, &rg.weights);
                        *e += (*l1 * rg.g.solar_irradiance + lm) * (w.z * dw);
                    }
                }
            }
            e.into_iter().map(|e| e * norm).collect()
        })
        .collect();
    (0..ng)
        .map(|k| {
            let mut out = IrradianceTable::zeros(*shell, 1, n, first.sun_axis.range());
            out.sun_axis = first.sun_axis;
            out.table.data = cells.iter().map(|c| c[k]).collect();
            // Interpolated geometrically, as the order loop's: in twilight the sky's light
            // on the ground falls by orders of magnitude across the sun axis, and a straight
            // line between two texels overestimates it (ground views in twilight,
            // docs/accuracy.md).
            out.table = out.table.into_log();
            out
        })
        .collect()
}

/// Segments between two evaluations of the source in [`gather`] (and of `L₀` in
/// [`neighbours`]): the source of orders ≥ 2 is smooth along a ray (the density's steep part
/// is in the segments' own columns), so it is interpolated between every eighth segment.
const GATHER_STRIDE: usize = 8;

/// The segments of a ray of `n` at which a quantity smooth along it is read: every
/// [`GATHER_STRIDE`]th and the last.
fn strided(n: usize) -> impl Iterator<Item = usize> {
    let last = (n > 0 && !(n - 1).is_multiple_of(GATHER_STRIDE)).then(|| n - 1);
    (0..n).step_by(GATHER_STRIDE).chain(last)
}

/// Where [`gather`] evaluates the source along one view: every [`GATHER_STRIDE`]th segment
/// and the last, with the point's radius, its sun zenith cosine and the view in its local
/// frame. The same for every channel group, so made once per view.
#[derive(Default)]
pub struct Nodes {
    at: Vec<(usize, f64, f64, glam::Vec3)>,
}

impl Nodes {
    /// The nodes of the view `ray` cut into `segs` (into `self`, reusing its space).
    pub fn of(&mut self, ray: &Ray, segs: &[Segment]) -> &Nodes {
        self.at.clear();
        let (r, mu_s, nu) = (ray.r, ray.mu_s, ray.nu);
        self.at.extend(strided(segs.len()).map(|i| {
            let s = &segs[i];
            let mu_s_y = mu_s_at(r, mu_s, nu, s.d_mid, s.r_mid);
            (i, s.r_mid, mu_s_y, local_view(s.mu_mid, mu_s_y, nu))
        }));
        self
    }
}

/// Orders ≥ 2 along the segments of one view: `Σ_i w_i (σ_R J_R + σ_M J_M)_i Δs_i`, the
/// source taken at the view's `nodes` ([`Nodes::of`], shared by its channel groups).
pub fn gather(
    transfer: &Transfer,
    g: &GroupCoefficients,
    nodes: &Nodes,
    segs: &[Segment],
    weights: &[Vec4],
) -> Vec4 {
    let nodes = &nodes.at;
    if segs.is_empty() || nodes.is_empty() {
        return Vec4::ZERO;
    }
    let node = |k: usize| {
        let (i, r, mu_s, v) = nodes[k.min(nodes.len() - 1)];
        (i, transfer.source_toward(r, mu_s, v))
    };
    // The source between two nodes is interpolated linearly in the segment index.
    let (mut i0, mut j0) = node(0);
    let mut k1 = 1;
    let (mut i1, mut j1) = node(k1);
    let mut sum = Vec4::ZERO;
    for (i, (s, wt)) in segs.iter().zip(weights).enumerate() {
        if i > i1 {
            (i0, j0) = (i1, j1);
            k1 += 1;
            (i1, j1) = node(k1);
        }
        let t = if i1 > i0 {
            (i - i0) as f32 / (i1 - i0) as f32
        } else {
            0.0
        };
        let (jr, jm) = (j0.rayleigh.lerp(j1.rayleigh, t), j0.mie.lerp(j1.mie, t));
        sum +=
            *wt * (g.rayleigh_scattering * s.columns.x * jr + g.mie_scattering * s.columns.y * jm);
    }
    sum
}

#[cfg(test)]
mod tests;
