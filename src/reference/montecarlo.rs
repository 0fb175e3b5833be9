//! Monte Carlo path tracing of the higher orders (and, for tests, of any range of orders),
//! in the notation of Novák et al. 2018, "Monte Carlo methods for volumetric light transport
//! simulation" (Computer Graphics Forum 37(2)).
//!
//! A path carries a throughput `w_c` per channel. Camera paths force every collision
//! ([`camera_flight`]: escaping would carry no radiance); light paths (energy balance) use
//! natural free flights ([`flight`]). Free flights are sampled by inverting the
//! deterministic optical depth (regular tracking, Novák §4.1) of one channel k drawn with
//! probability `q_k = w_k / Σw`: the distance pdf is the mixture `p(s) = Σ_k q_k μe_k T_k(s)`
//! (one-sample MIS over channels, balance heuristic), the boundary is reached with
//! `P = Σ_k q_k T_k(L)`, and the weights are `u_c = w_c T_c(s) / p(s)` resp.
//! `w_c T_c(L) / P`, which keeps `Σ_c u_c μs_c ≤ Σ_c w_c`. At a volume vertex the
//! collision estimator with absorption by weighting (the single-scattering albedo is folded
//! into `μs`): next-event estimation toward a point drawn uniformly on the solar disc,
//! `u_c Σ_j μs_{j,c} p_j(ω·ω_sun) E_c T_c(x→sun)` (T by quadrature, zero behind the
//! planet); then a new direction from the mixture `q(ω') = Σ_j π_j q_j` with `π_j ∝ Σ_c u_c
//! μs_{j,c}`, `q_Rayleigh = p_Rayleigh` (exact inversion) and `q_Mie` = Henyey–Greenstein
//! with the Cornette–Shanks g, weight `w'_c = u_c Σ_j μs_{j,c} p_j / q`. At the ground
//! (Lambertian, albedo a): NEE `u_c a_c/π cos θ E_c T_c`, then cosine sampling, `w' = u·a`.
//! Russian roulette only when `max_c w_c` falls below 0.05 of the throughput leaving the
//! first vertex (1 for light paths); at most [`MAX_VERTICES`] vertices.

use super::medium::{Columns, Media, Phase, SLOTS};
use super::quadrature::{Track, columns};
use super::ray::{Line, segment};
use super::rng::{
    Rng, around, henyey_greenstein, sample_cone, sample_cosine, sample_hg_cos, sample_rayleigh_cos,
};
use crate::atmosphere::phase_rayleigh;
use glam::DVec3;
use std::f64::consts::PI;

/// Longest path, in vertices. Only atmospheres of optical thickness ≫ 20 with albedo ≈ 1
/// reach it; the light still in such a path when it is cut is lost (a bias toward darker).
pub(crate) const MAX_VERTICES: u32 = 512;

/// Throughput below which Russian roulette starts.
const RR_THRESHOLD: f64 = 0.05;

#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Kind {
    Escape,
    Ground,
    Volume,
}

/// Where a free flight ended, with the weight `u` arriving there.
pub(super) struct Event {
    pub(super) kind: Kind,
    pub(super) x: DVec3,
    pub(super) u: Vec<f64>,
    /// Densities at a volume vertex.
    pub(super) d: Columns,
}

fn dead(x: DVec3, n: usize) -> Event {
    Event {
        kind: Kind::Escape,
        x,
        u: vec![0.0; n],
        d: [0.0; SLOTS],
    }
}

/// Whether `x` is a finite positive number (false for NaN).
pub(super) fn positive(x: f64) -> bool {
    x > 0.0 && x.is_finite()
}

/// A point on the ground sphere (projected, so later rays start exactly on it).
pub(super) fn on_ground(m: &Media, x: DVec3) -> DVec3 {
    x.normalize_or(DVec3::Y) * m.bottom
}

/// A volume point, lifted onto the ground sphere if rounding put it below.
pub(super) fn above_ground(m: &Media, x: DVec3) -> DVec3 {
    if x.length() < m.bottom {
        on_ground(m, x)
    } else {
        x
    }
}

/// Index i with `Σ_{j<i} w_j ≤ target < Σ_{j≤i} w_j` (clamped to the last positive one).
pub(super) fn pick(w: &[f64], target: f64) -> usize {
    let mut acc = 0.0;
    let mut last = 0;
    for (i, &v) in w.iter().enumerate() {
        if v > 0.0 {
            last = i;
            acc += v;
            if target < acc {
                return i;
            }
        }
    }
    last
}

/// Natural free flight from `x` along `dir` with throughput `w` (module doc).
fn flight(m: &Media, x: DVec3, dir: DVec3, w: &[f64], rng: &mut Rng) -> Event {
    let n = m.channels;
    let line = Line::from_point(x, dir);
    let Some(seg) = segment(&line, m.bottom, m.top) else {
        return Event {
            kind: Kind::Escape,
            x,
            u: w.to_vec(),
            d: [0.0; SLOTS],
        };
    };
    let wsum: f64 = w.iter().sum();
    if !positive(wsum) {
        return dead(x, n);
    }
    let track = Track::new(m, line, seg);
    let k = pick(w, rng.uniform() * wsum);
    let tau_star = -(1.0 - rng.uniform()).ln();
    let total = track.total();
    let mut t = vec![0.0; n];
    if tau_star >= m.optical_depth(k, &total) {
        m.transmittance(&total, &mut t);
        let p: f64 = w.iter().zip(&t).map(|(a, b)| a * b).sum::<f64>() / wsum;
        if !positive(p) {
            return dead(x, n);
        }
        let u = w.iter().zip(&t).map(|(a, b)| a * b / p).collect();
        return if seg.ground {
            Event {
                kind: Kind::Ground,
                x: on_ground(m, x + dir * seg.s1),
                u,
                d: [0.0; SLOTS],
            }
        } else {
            Event {
                kind: Kind::Escape,
                x: x + dir * seg.s1,
                u,
                d: [0.0; SLOTS],
            }
        };
    }
    let s = track.invert(m, k, tau_star);
    m.transmittance(&track.columns_at(m, s), &mut t);
    let d = m.densities(line.radius(s) - m.bottom);
    let p: f64 = (0..n)
        .map(|c| w[c] * m.extinction(c, &d) * t[c])
        .sum::<f64>()
        / wsum;
    if !positive(p) {
        return dead(x, n);
    }
    Event {
        kind: Kind::Volume,
        x: above_ground(m, x + dir * s),
        u: (0..n).map(|c| w[c] * t[c] / p).collect(),
        d,
    }
}

/// A free flight of a camera path from `x` along `dir` with throughput `w`, with forced
/// collisions (escaping carries no radiance, the sun disc being excluded). A ray into the sky
/// (or onto a black ground) always ends at a volume vertex, with pdf
/// `Σ_k q_k μe_k T_k(s) / (1 − T_k(L))` (`q_k ∝ w_k` over the channels with `T_k(L) < 1`); a
/// ray without a medium at the ground. A ray through a medium onto a bright ground picks a
/// channel k with probability `∝ w_k` and ends in the volume with its probability
/// `P_k = max(1 − T_k(L), 0.2)` (at the ground otherwise): the natural choice of that channel,
/// with a floor that keeps sampling the volume above a ground seen through thin air. Weights
/// `u_c = w_c T_c(s) / p(s)` resp. `w_c T_c(L) / P_ground`, p and `P_ground` the mixture over
/// every channel's pick (one-sample MIS, balance heuristic), so a channel's weight grows by at
/// most the inverse of its share of the pick, and for one channel through an opaque layer it
/// does not grow at all. `None`: the path ends. `limit`: the flight ends there if it gets that
/// far (a view segment), escaping.
///
/// The volume's probability was one mixture over the channels clamped to [0.2, 0.8]: a flight
/// down through an opaque layer onto a bright ground then left the volume with weight ×1.25
/// four times in five and put the rest on a ground it hardly lights, a multiplicative walk
/// whose variance grows by a quarter per downward flight. In a thick, bright sky (Rayleigh
/// ×30 over a white ground, vertical optical depth 8) camera paths take tens of them, and the
/// estimates read 10–20 % low with standard errors that did not show it (docs/accuracy.md,
/// "Energy"; the tests of `tests_energy` hold camera paths to light paths there).
fn camera_flight(
    m: &Media,
    (x, dir, limit): (DVec3, DVec3, f64),
    w: &[f64],
    rng: &mut Rng,
) -> Option<Event> {
    let n = m.channels;
    let line = Line::from_point(x, dir);
    let seg = segment(&line, m.bottom, m.top)?.clipped(limit)?;
    let track = Track::new(m, line, seg);
    let total = track.total();
    let tau_l: Vec<f64> = (0..n).map(|c| m.optical_depth(c, &total)).collect();
    let mass: Vec<f64> = tau_l.iter().map(|t| -(-t).exp_m1()).collect();
    // q over the channels that can collide, ∝ throughput.
    let q: Vec<f64> = (0..n)
        .map(|c| if mass[c] > 0.0 { w[c].max(0.0) } else { 0.0 })
        .collect();
    let qsum: f64 = q.iter().sum();
    let vol_ok = m.any_scattering() && positive(qsum);
    let ground_ok = seg.ground && m.max_albedo() > 0.0;
    // Whether the flight ends in the volume and which channel's distance it takes; per
    // channel, the probability of the volume when that channel picks (`pv`), and the channels'
    // weights in the pick (`mix`, summing to `mix_sum`). A one-sided flight draws one uniform
    // for its branch, as it always did.
    let wq: Vec<f64>;
    let (volume, k, pv, mix, mix_sum): (bool, usize, Vec<f64>, &[f64], f64) =
        match (vol_ok, ground_ok) {
            (false, false) => return None,
            (true, false) => {
                rng.uniform();
                let k = pick(&q, rng.uniform() * qsum);
                (true, k, vec![1.0; n], &q, qsum)
            }
            (false, true) => {
                rng.uniform();
                (false, 0, vec![0.0; n], &q, qsum)
            }
            (true, true) => {
                wq = w.iter().map(|v| v.max(0.0)).collect();
                let wsum: f64 = wq.iter().sum();
                let pv: Vec<f64> = mass
                    .iter()
                    .map(|&a| if a > 0.0 { a.max(0.2) } else { 0.0 })
                    .collect();
                let k = pick(&wq, rng.uniform() * wsum);
                (rng.uniform() < pv[k], k, pv, &wq, wsum)
            }
        };
    let mut t = vec![0.0; n];
    if volume {
        // τ* = −ln(1 − ξ (1 − T_k(L))), stable for thin rays.
        let tau_star = (-(rng.uniform() * (-tau_l[k]).exp_m1()).ln_1p()).min(tau_l[k]);
        let s = track.invert(m, k, tau_star);
        m.transmittance(&track.columns_at(m, s), &mut t);
        let d = m.densities(line.radius(s) - m.bottom);
        // The density of this vertex over every channel's pick: Σ_c mix_c pv_c pdf_c(s).
        let pdf = (0..n)
            .filter(|&c| mix[c] > 0.0 && mass[c] > 0.0)
            .map(|c| mix[c] * pv[c] * m.extinction(c, &d) * t[c] / mass[c])
            .sum::<f64>()
            / mix_sum;
        if !positive(pdf) {
            return None;
        }
        Some(Event {
            kind: Kind::Volume,
            x: above_ground(m, x + dir * s),
            u: (0..n).map(|c| w[c] * t[c] / pdf).collect(),
            d,
        })
    } else {
        m.transmittance(&total, &mut t);
        let p_ground = if vol_ok {
            (0..n).map(|c| mix[c] * (1.0 - pv[c])).sum::<f64>() / mix_sum
        } else {
            1.0
        };
        if !positive(p_ground) {
            return None;
        }
        Some(Event {
            kind: Kind::Ground,
            x: on_ground(m, x + dir * seg.s1),
            u: (0..n).map(|c| w[c] * t[c] / p_ground).collect(),
            d: [0.0; SLOTS],
        })
    }
}

/// Density columns from `x` toward `dir` to the top, or `None` if the planet is in the way.
fn columns_to_top(m: &Media, x: DVec3, dir: DVec3) -> Option<Columns> {
    let line = Line::from_point(x, dir);
    match segment(&line, m.bottom, m.top) {
        None => Some([0.0; SLOTS]),
        Some(seg) if seg.ground => None,
        Some(seg) => Some(columns(m, &line, seg.s0, seg.s1)),
    }
}

/// NEE at a volume vertex: `out_c += u_c Σ_j μs_{j,c} p_j(ω·ω_s) E_c T_c(x→sun)`, ω_s drawn
/// uniformly on the disc. (ω is the path direction, away from the eye, so the light's
/// scattering angle has cosine ω·ω_s.)
pub(super) fn nee_volume(
    m: &Media,
    ev: &Event,
    dir: DVec3,
    sun: DVec3,
    rng: &mut Rng,
    out: &mut [f64],
) {
    let ws = sample_cone(sun, m.sun_radius, rng);
    let Some(col) = columns_to_top(m, ev.x, ws) else {
        return;
    };
    let cos = dir.dot(ws);
    let p: [f64; SLOTS] = std::array::from_fn(|j| m.phase_value(j, cos) * ev.d[j]);
    for (c, o) in out.iter_mut().enumerate() {
        let s = m.sca[0][c] * p[0] + m.sca[1][c] * p[1] + m.sca[2][c] * p[2];
        *o += ev.u[c] * s * m.solar[c] * (-m.optical_depth(c, &col)).exp();
    }
}

/// NEE at a ground vertex: `out_c += u_c a_c/π cos θ E_c T_c(x→sun) / ⟨cos γ⟩`.
pub(super) fn nee_ground(m: &Media, ev: &Event, sun: DVec3, rng: &mut Rng, out: &mut [f64]) {
    let ws = sample_cone(sun, m.sun_radius, rng);
    let cos = ev.x.normalize_or(DVec3::Y).dot(ws);
    if cos <= 0.0 {
        return;
    }
    let Some(col) = columns_to_top(m, ev.x, ws) else {
        return;
    };
    // E is the irradiance on a surface facing the sun: the disc's radiance is E/∫cos γ dω, and
    // ⟨cos γ⟩ over the cap is (1 + cos α)/2.
    let mean_cos = 1.0 - (0.5 * m.sun_radius).sin().powi(2);
    for (c, o) in out.iter_mut().enumerate() {
        let t = (-m.optical_depth(c, &col)).exp();
        *o += ev.u[c] * m.albedo[c] / PI * cos / mean_cos * m.solar[c] * t;
    }
}

/// The sampling pdf of slot j's direction distribution.
fn sampling_pdf(phase: Phase, cos: f64) -> f64 {
    match phase {
        Phase::Rayleigh => phase_rayleigh(cos),
        Phase::Mie(g) => henyey_greenstein(cos, g),
        Phase::None => 0.0,
    }
}

/// Scatters at a volume vertex: the new direction and throughput (module doc).
fn scatter(m: &Media, dir: DVec3, ev: &Event, rng: &mut Rng) -> Option<(DVec3, Vec<f64>)> {
    let n = m.channels;
    let a: [f64; SLOTS] = std::array::from_fn(|j| {
        if m.phase[j] == Phase::None {
            0.0
        } else {
            ev.d[j] * (0..n).map(|c| ev.u[c] * m.sca[j][c]).sum::<f64>()
        }
    });
    let total: f64 = a.iter().sum();
    if !positive(total) {
        return None;
    }
    let j = pick(&a, rng.uniform() * total);
    let xi = rng.uniform();
    let cos = match m.phase[j] {
        Phase::Rayleigh => sample_rayleigh_cos(xi),
        Phase::Mie(g) => sample_hg_cos(g, xi),
        Phase::None => return None,
    };
    let new_dir = around(dir, cos, 2.0 * PI * rng.uniform());
    let q: f64 = (0..SLOTS)
        .map(|i| a[i] / total * sampling_pdf(m.phase[i], cos))
        .sum();
    if !positive(q) {
        return None;
    }
    let p: [f64; SLOTS] = std::array::from_fn(|i| m.phase_value(i, cos) * ev.d[i]);
    let w = (0..n)
        .map(|c| ev.u[c] * (m.sca[0][c] * p[0] + m.sca[1][c] * p[1] + m.sca[2][c] * p[2]) / q)
        .collect();
    Some((new_dir, w))
}

/// Russian roulette at low throughput: when `max w < 0.05 · reference`, survive with
/// probability `max w / (0.05 · reference)`, reweighted by its inverse (unbiased).
fn roulette(mut w: Vec<f64>, reference: f64, rng: &mut Rng) -> Option<Vec<f64>> {
    let max = w.iter().fold(0.0f64, |a, &b| a.max(b));
    if !positive(max) {
        return None;
    }
    let threshold = RR_THRESHOLD * reference;
    if max < threshold {
        let survive = max / threshold;
        if rng.uniform() >= survive {
            return None;
        }
        w.iter_mut().for_each(|v| *v /= survive);
    }
    Some(w)
}

/// A camera path's first ray: from `eye` along `dir`, at most `limit` metres long.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ViewRay {
    pub eye: DVec3,
    pub dir: DVec3,
    pub limit: f64,
}

/// One camera path along `ray` (from its eye, at most its limit long): adds to `out` (zeroed first) the NEE estimates of
/// the scattering `orders` `first ..= last` (vertex n gives order n: vertex 1 is the first
/// scattering or ground reflection).
///
/// With `lit`, every vertex after choosing its new direction ω adds an estimate of the next
/// vertex's NEE in expectation instead of leaving it to that vertex's point ([`super::lit::nee_lit`]):
/// the same expectation, and in twilight, where most of the air a path reaches lies in the
/// planet's shadow and a point NEE there is 0, every path that turns toward lit air carries
/// its light, not only the few whose next collision lands in it. Vertices after the first
/// then make no point NEE.
pub(crate) fn view_path(
    m: &Media,
    ViewRay {
        eye,
        dir: view,
        limit,
    }: ViewRay,
    (sun, lit): (DVec3, bool),
    orders: std::ops::RangeInclusive<u32>,
    rng: &mut Rng,
    out: &mut [f64],
) {
    let (first, last) = (*orders.start(), *orders.end());
    out.fill(0.0);
    if last < first.max(1) {
        return;
    }
    let ones = vec![1.0; m.channels];
    let Some(mut ev) = camera_flight(m, (eye, view, limit), &ones, rng) else {
        return;
    };
    let mut dir = view;
    let mut order = 1u32;
    let mut reference: Option<f64> = None;
    // A vertex's point NEE, unless the vertex before it already counted its expectation.
    let point_nee = |order: u32| order >= first && (!lit || order == 1);
    loop {
        let w = match ev.kind {
            Kind::Escape => break,
            Kind::Volume => {
                if point_nee(order) {
                    nee_volume(m, &ev, dir, sun, rng, out);
                }
                if order >= last || order >= MAX_VERTICES {
                    break;
                }
                let Some((new_dir, w)) = scatter(m, dir, &ev, rng) else {
                    break;
                };
                dir = new_dir;
                w
            }
            Kind::Ground => {
                if point_nee(order) {
                    nee_ground(m, &ev, sun, rng, out);
                }
                if order >= last || order >= MAX_VERTICES {
                    break;
                }
                dir = sample_cosine(ev.x.normalize_or(DVec3::Y), rng);
                ev.u.iter().zip(&m.albedo).map(|(u, a)| u * a).collect()
            }
        };
        if lit && order + 1 >= first {
            super::lit::nee_lit(m, (ev.x, dir), &w, sun, rng, out);
        }
        // The roulette's scale is the throughput leaving the first vertex (a camera path's
        // weights carry the view ray's optical depth).
        let scale = *reference.get_or_insert_with(|| w.iter().fold(0.0f64, |a, &b| a.max(b)));
        let Some(w) = roulette(w, scale, rng) else {
            break;
        };
        let Some(next) = camera_flight(m, (ev.x, dir, f64::INFINITY), &w, rng) else {
            break;
        };
        ev = next;
        order += 1;
    }
}

/// Where one unit of incident flux went: escaped through the top, absorbed by the ground,
/// absorbed in the atmosphere (per channel, added to the three accumulators).
pub(crate) struct Flux<'a> {
    pub escaped: &'a mut [f64],
    pub ground: &'a mut [f64],
    pub atmosphere: &'a mut [f64],
}

/// One light path entering at `start` (on the top sphere) along `dir`, followed through at
/// most `max_orders` vertices (scattering events and ground bounces; what is left after them
/// is counted nowhere). Absorption in the atmosphere is scored with the collision estimator
/// `u_c (μe_c − μs_c)`. Returns where the path left through the top and in which direction,
/// if it did (the weights it carried out are in `flux.escaped`).
pub(crate) fn energy_path(
    m: &Media,
    (start, dir): (DVec3, DVec3),
    max_orders: u32,
    rng: &mut Rng,
    flux: Flux<'_>,
) -> Option<(DVec3, DVec3)> {
    let n = m.channels;
    let mut w = vec![1.0; n];
    let mut x = start;
    let mut dir = dir;
    // Flight k leaves the k-th vertex: light that escapes on it is of order k.
    for _ in 0..max_orders.saturating_add(1).min(MAX_VERTICES) {
        let ev = flight(m, x, dir, &w, rng);
        let next = match ev.kind {
            Kind::Escape => {
                flux.escaped
                    .iter_mut()
                    .zip(&ev.u)
                    .for_each(|(a, u)| *a += u);
                return Some((ev.x, dir));
            }
            Kind::Ground => {
                for c in 0..n {
                    flux.ground[c] += ev.u[c] * (1.0 - m.albedo[c]);
                }
                dir = sample_cosine(ev.x.normalize_or(DVec3::Y), rng);
                ev.u.iter().zip(&m.albedo).map(|(u, a)| u * a).collect()
            }
            Kind::Volume => {
                for c in 0..n {
                    let absorption = m.extinction(c, &ev.d) - m.scattering(c, &ev.d);
                    flux.atmosphere[c] += ev.u[c] * absorption.max(0.0);
                }
                let (new_dir, w) = scatter(m, dir, &ev, rng)?;
                dir = new_dir;
                w
            }
        };
        w = roulette(next, 1.0, rng)?;
        x = ev.x;
    }
    None
}
