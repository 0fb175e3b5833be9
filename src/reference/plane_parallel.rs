//! Fluxes of a plane-parallel atmosphere, order by order, without noise: discrete ordinates
//! (Chandrasekhar 1950, *Radiative Transfer*, ch. II–III; the layer scheme of Stamnes et al.
//! 1988, DISORT, in its simplest form), for the skies of the energy tests — near
//! plane-parallel planets whose light paths ([`super::energy_balance`]) have 0.5–1 % of
//! noise per order, too much to say which order of the tables loses light.
//!
//! Only fluxes are wanted, and in a horizontally uniform slab the flux depends on the
//! azimuth-averaged (Fourier m = 0) part of the radiance alone, which the m = 0 part of the
//! phase function maps onto itself:
//! `P₀(μ, μ') = (1/2π) ∫₀^{2π} p(μμ' + √(1−μ²)√(1−μ'²) cos φ) dφ`.
//! The slab is cut into thin layers of constant coefficients (the atmosphere's at their
//! middles),
//! directions are double Gauss nodes, and within a layer each stream's source is constant:
//! `I_out = I_in e^{−x} + S (1 − e^{−x})`, `x = Δτ / |μ|`, its mean over the layer
//! `Ī = I_in (1 − e^{−x})/x + S (1 − (1 − e^{−x})/x)`. The next order's source is
//! `S = ϖ · 2π Σ_j w_j P₀(μ_i, μ_j) Ī_j`, with the rows of P₀ normalised to 1 on the nodes:
//! then the scheme conserves energy exactly (what order n loses from its streams in a layer,
//! `Δτ · 2π Σ w Ī`, is what order n + 1 emits there over ϖ), so with ϖ = 1 and a black ground
//! the orders' fluxes and the direct sun add up to μs·E to rounding — the check of the
//! solver itself. What it is not: curved. It stands for a planet of radius ≫ the
//! atmosphere's height (the energy tests' 1e8 m), where the curvature moves fluxes by
//! about H / R.
//!
//! Ground bounces count as an order, as in the reference's other estimators: the light the
//! ground reflects of order n's irradiance (order 0: the direct sun) is part of order n + 1.

use super::medium::{Media, SLOTS};
use crate::atmosphere::Atmosphere;
use crate::numeric::gauss_legendre;
use std::f64::consts::PI;

/// Sizes of the solution.
#[derive(Clone, Copy, Debug)]
pub struct PlaneParallelOptions {
    /// Layers, evenly spaced in altitude.
    pub layers: usize,
    /// Gauss nodes per hemisphere.
    pub nodes: usize,
    /// Orders at most; the series stops earlier once an order carries less than 1e-9 of
    /// the incident flux. A conservative sky over a white ground runs at a ratio of orders
    /// close to 1 (Rayleigh ×30's blue, vertical optical depth 7.9: 400 orders left 0.55 % of
    /// the light unsent).
    pub max_orders: usize,
}

impl Default for PlaneParallelOptions {
    fn default() -> Self {
        PlaneParallelOptions {
            layers: 3000,
            nodes: 16,
            max_orders: 4000,
        }
    }
}

/// Where the sun's flux went, per channel and per order, each a fraction of `μs·E`.
#[derive(Clone, Debug)]
pub struct PlaneParallelOrders {
    /// `[channel][n − 1]`: the flux of order n leaving the top.
    pub escaped_top: Vec<Vec<f64>>,
    /// `[channel][n − 1]`: the diffuse flux of order n reaching the ground.
    pub reached_ground: Vec<Vec<f64>>,
    /// `[channel]`: the direct sun's flux at the ground.
    pub direct_ground: Vec<f64>,
    /// `[channel]`: the flux the layers absorbed, all orders.
    pub absorbed: Vec<f64>,
    /// `[channel]`: the light still in the series when it stopped (scattered by the last
    /// order's light or reflected by the ground, not yet sent anywhere): below 1e-9 unless
    /// [`PlaneParallelOptions::max_orders`] cut it short.
    pub unfinished: Vec<f64>,
}

impl PlaneParallelOrders {
    /// `Σ_{n ≤ k}` of the flux leaving the top, per channel (`k = usize::MAX`: every order).
    pub fn escaped_top_to(&self, k: usize) -> Vec<f64> {
        self.escaped_top
            .iter()
            .map(|v| v.iter().take(k).sum())
            .collect()
    }
}

/// `P₀(μ, μ')` of slot `m` by the trapezoid rule in φ (spectrally accurate: periodic).
fn phase_m0(media: &Media, m: usize, mu: f64, mu_p: f64) -> f64 {
    const N_PHI: usize = 720;
    let s = ((1.0 - mu * mu) * (1.0 - mu_p * mu_p)).max(0.0).sqrt();
    let sum: f64 = (0..N_PHI)
        .map(|k| {
            let phi = (k as f64 + 0.5) / N_PHI as f64 * 2.0 * PI;
            media.phase_value(m, (mu * mu_p + s * phi.cos()).clamp(-1.0, 1.0))
        })
        .sum();
    sum / N_PHI as f64
}

/// `1 − (1 − e^{−x})/x` and `(1 − e^{−x})/x`, accurate for small x.
fn layer_means(x: f64) -> (f64, f64) {
    if x < 1e-4 {
        let a = 1.0 - 0.5 * x + x * x / 6.0;
        (1.0 - a, a)
    } else {
        let a = -(-x).exp_m1() / x;
        (1.0 - a, a)
    }
}

/// The orders of the plane-parallel slab of `atm` (its radii give only the thickness) under a
/// sun of zenith cosine `mu_sun` > 0.
pub fn plane_parallel_orders(
    atm: &Atmosphere,
    mu_sun: f64,
    opts: &PlaneParallelOptions,
) -> PlaneParallelOrders {
    let media = Media::new(atm, 1e-9);
    let nch = media.channels;
    let height = media.top - media.bottom;
    let nl = opts.layers.max(1);
    let dz = height / nl as f64;
    let mu_sun = mu_sun.clamp(1e-3, 1.0);
    // Nodes: index i < m up (μ = +μ_i), i ≥ m down (μ = −μ_{i−m}).
    let gl = gauss_legendre(opts.nodes.max(2), 0.0, 1.0);
    let m = gl.len();
    let mus: Vec<f64> = gl
        .iter()
        .map(|&(x, _)| x)
        .chain(gl.iter().map(|&(x, _)| -x))
        .collect();
    let ws: Vec<f64> = gl.iter().chain(gl.iter()).map(|&(_, w)| w).collect();
    let nd = 2 * m;
    // Per slot: P₀ on the nodes (rows normalised) and toward the sun's beam (μ' = −μs).
    let scatters: Vec<usize> = (0..SLOTS)
        .filter(|&s| media.sca[s].iter().any(|&b| b > 0.0))
        .collect();
    let mut p_nodes = vec![vec![0.0; nd * nd]; SLOTS];
    let mut p_sun = vec![vec![0.0; nd]; SLOTS];
    for &s in &scatters {
        for i in 0..nd {
            for j in 0..nd {
                p_nodes[s][i * nd + j] = phase_m0(&media, s, mus[i], mus[j]);
            }
            p_sun[s][i] = phase_m0(&media, s, mus[i], -mu_sun);
        }
        // Normalise so that each order's emitted power is what it took from the streams:
        // 2π Σ_j w_j P₀(μ_i, μ_j) = 1 (the matrix is symmetric, so its columns too).
        for i in 0..nd {
            let sum: f64 = (0..nd)
                .map(|j| 2.0 * PI * ws[j] * p_nodes[s][i * nd + j])
                .sum();
            for j in 0..nd {
                p_nodes[s][i * nd + j] /= sum;
            }
        }
        let sum: f64 = (0..nd).map(|i| 2.0 * PI * ws[i] * p_sun[s][i]).sum();
        for v in &mut p_sun[s] {
            *v /= sum;
        }
    }
    let mut out = PlaneParallelOrders {
        escaped_top: vec![Vec::new(); nch],
        reached_ground: vec![Vec::new(); nch],
        direct_ground: vec![0.0; nch],
        absorbed: vec![0.0; nch],
        unfinished: vec![0.0; nch],
    };
    for c in 0..nch {
        // Layer k from the top: optical depth, single-scattering albedo, each slot's share of
        // the scattering.
        let layers: Vec<(f64, f64, [f64; SLOTS])> = (0..nl)
            .map(|k| {
                let h = height - (k as f64 + 0.5) * dz;
                let d = media.densities(h);
                let ext = media.extinction(c, &d);
                let sca = media.scattering(c, &d);
                let mut share = [0.0; SLOTS];
                if sca > 0.0 {
                    for s in 0..SLOTS {
                        share[s] = media.sca[s][c] * d[s] / sca;
                    }
                }
                let albedo = if ext > 0.0 { sca / ext } else { 0.0 };
                (ext * dz, albedo, share)
            })
            .collect();
        // The layer's phase matrix is the scattering-weighted mix of its slots'.
        let mix = |share: &[f64; SLOTS], i: usize, j: usize| -> f64 {
            scatters
                .iter()
                .map(|&s| share[s] * p_nodes[s][i * nd + j])
                .sum()
        };
        // Order 1's source from the direct sun, its flux per unit μs·E normalised to 1.
        let mut source = vec![0.0; nl * nd];
        let mut tau_top = 0.0;
        let mut beam_absorbed = 0.0;
        for (k, &(dtau, albedo, share)) in layers.iter().enumerate() {
            let x0 = dtau / mu_sun;
            let (_, a0) = layer_means(x0);
            // Mean of E e^{−τ/μs} over the layer, per unit μs·E: e^{−τ_top/μs}·a0 / μs.
            let beam = (-tau_top / mu_sun).exp() * a0 / mu_sun;
            for i in 0..nd {
                let p: f64 = scatters.iter().map(|&s| share[s] * p_sun[s][i]).sum();
                source[k * nd + i] = albedo * beam * p;
            }
            // The beam's extinction in the layer, as a flux: μs (e^{−τ_top/μs} − e^{−τ_bot/μs}).
            beam_absorbed += (1.0 - albedo) * dtau * beam;
            tau_top += dtau;
        }
        let direct = (-tau_top / mu_sun).exp();
        out.direct_ground[c] = direct;
        out.absorbed[c] = beam_absorbed;
        let albedo_ground = media.albedo.get(c).copied().unwrap_or(0.0);
        // The ground's reflected radiance in the order to come: (a/π) times the irradiance of
        // the order before (order 0: the direct sun, μs E · direct).
        let mut ground_up = albedo_ground / PI * direct;
        // Per layer and node: e^{−x}, 1 − e^{−x} and the layer means, the same every order.
        let passes: Vec<(f64, f64, f64, f64)> = layers
            .iter()
            .flat_map(|&(dtau, _, _)| {
                gl.iter().map(move |&(mu, _)| {
                    let x = dtau / mu;
                    let (b, a) = layer_means(x);
                    ((-x).exp(), -(-x).exp_m1(), a, b)
                })
            })
            .collect();
        let mut mean = vec![0.0; nl * nd];
        for _order in 0..opts.max_orders {
            // Downward streams, top to bottom.
            let mut i_down = vec![0.0; m];
            for k in 0..nl {
                for (q, id) in i_down.iter_mut().enumerate() {
                    let i = m + q;
                    let (t, opacity, a, b) = passes[k * m + q];
                    let s = source[k * nd + i];
                    mean[k * nd + i] = *id * a + s * b;
                    *id = *id * t + s * opacity;
                }
            }
            // Upward streams from the ground's reflection, bottom to top.
            let mut i_up = vec![ground_up; m];
            for k in (0..nl).rev() {
                for (q, iu) in i_up.iter_mut().enumerate() {
                    let (t, opacity, a, b) = passes[k * m + q];
                    let s = source[k * nd + q];
                    mean[k * nd + q] = *iu * a + s * b;
                    *iu = *iu * t + s * opacity;
                }
            }
            // Fluxes: 2π Σ w μ I.
            let flux =
                |i: &[f64]| -> f64 { (0..m).map(|q| 2.0 * PI * ws[q] * mus[q] * i[q]).sum() };
            let up = flux(&i_up);
            let down = flux(&i_down);
            out.escaped_top[c].push(up);
            out.reached_ground[c].push(down);
            ground_up = albedo_ground / PI * down;
            // The next order's source, and what this order's light lost to absorption.
            let mut carried = 0.0;
            for (k, &(dtau, albedo, share)) in layers.iter().enumerate() {
                let row = &mean[k * nd..(k + 1) * nd];
                let taken: f64 = (0..nd).map(|j| 2.0 * PI * ws[j] * row[j]).sum::<f64>() * dtau;
                out.absorbed[c] += (1.0 - albedo) * taken;
                carried += albedo * taken;
                for i in 0..nd {
                    let s: f64 = (0..nd).map(|j| ws[j] * mix(&share, i, j) * row[j]).sum();
                    source[k * nd + i] = albedo * 2.0 * PI * s;
                }
            }
            out.unfinished[c] = carried + ground_up * PI;
            if out.unfinished[c] < 1e-9 {
                break;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::atmosphere::{AtmosphereParams, preset};

    fn slab(k: f64, albedo: f64) -> AtmosphereParams {
        let mut p = preset("earth-rgb").expect("earth-rgb");
        p.ozone = None;
        p.mie = None;
        for v in &mut p.rayleigh.as_mut().expect("rayleigh").scattering_per_m {
            *v *= k;
        }
        p.bottom_radius_m = 1e8;
        p.top_radius_m = 1e8 + 60_000.0;
        p.ground_albedo = vec![albedo; 3];
        p
    }

    /// A conservative slab over a black ground: the orders, the direct sun and nothing else.
    #[test]
    fn a_conservative_slab_sends_every_photon_up_or_down() {
        for k in [0.1, 10.0, 30.0] {
            let atm = Atmosphere::new(&slab(k, 0.0)).expect("valid");
            let o = plane_parallel_orders(&atm, 0.5, &PlaneParallelOptions::default());
            for c in 0..3 {
                let total: f64 = o.escaped_top[c].iter().sum::<f64>()
                    + o.reached_ground[c].iter().sum::<f64>()
                    + o.direct_ground[c]
                    + o.absorbed[c];
                assert!((total - 1.0).abs() < 1e-6, "×{k} channel {c}: {total}");
            }
        }
    }

    /// Over a white ground everything leaves through the top.
    #[test]
    fn over_a_white_ground_everything_leaves_the_top() {
        let atm = Atmosphere::new(&slab(10.0, 1.0)).expect("valid");
        let o = plane_parallel_orders(&atm, 0.8, &PlaneParallelOptions::default());
        for (c, up) in o.escaped_top_to(usize::MAX).iter().enumerate() {
            assert!((up - 1.0).abs() < 1e-4, "channel {c}: {up}");
            assert!(o.unfinished[c] < 1e-9, "channel {c}: {}", o.unfinished[c]);
        }
    }
}
