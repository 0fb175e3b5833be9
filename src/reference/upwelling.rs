//! The light leaving the top of a near plane-parallel atmosphere, by direction, from light
//! paths: an estimator of the upwelling radiance seen from above that does not need camera
//! paths.
//!
//! In an optically thick, bright sky (Rayleigh ×30 over a white ground: vertical optical depth
//! 8 in the blue, single-scattering albedo 1) a camera path from above wanders for hundreds of
//! vertices and adds next-event estimates at every one that comes near the lit top, so the
//! per-path estimates have heavy tails: the same nadir view from two streams of 2048 paths read
//! 0.50 and 0.42 with standard errors of 5–8 % (docs/accuracy.md, "Energy"). A light path
//! instead carries its unit of flux until it leaves, and leaves once: the fraction that
//! leaves through a cone of directions is a bounded estimate, and the radiance averaged over
//! that cone follows from it by the cone's projected solid angle,
//!
//! `⟨L⟩_bin = μs E · P(bin) / ∫_bin |μ| dω`,
//!
//! `P(bin)` the fraction of the incident flux `μs E` per unit area leaving through the bin
//! (one entry point stands for the whole top of a plane-parallel sky, as in
//! [`super::energy_balance`]).

use super::montecarlo;
use super::{McEstimate, ReferenceOptions, medium::Media};
use crate::atmosphere::Atmosphere;
use glam::DVec3;
use rayon::prelude::*;
use std::f64::consts::PI;

/// A cone of view directions looking down from the top: the view's zenith cosine in `mu`
/// (`−1 ≤ mu.0 < mu.1 ≤ 0`, straight down at −1) and its azimuth from the sun, radians, in
/// `azimuth` (`0 ≤ azimuth.0 < azimuth.1 ≤ π`; the sky is symmetric about the sun's plane, so
/// the bin holds both sides).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewBin {
    pub mu: (f64, f64),
    pub azimuth: (f64, f64),
}

impl ViewBin {
    /// `∫ |μ| dω` over the bin, both sides of the sun's plane.
    fn projected_solid_angle(&self) -> f64 {
        let (a, b) = self.mu;
        2.0 * (self.azimuth.1 - self.azimuth.0) * (a * a - b * b).abs() / 2.0
    }

    fn holds(&self, mu: f64, azimuth: f64) -> bool {
        mu >= self.mu.0 && mu < self.mu.1 && azimuth >= self.azimuth.0 && azimuth < self.azimuth.1
    }
}

/// Upwelling radiance averaged over each of `bins` (weighted by `|μ| dω`, as the flux through
/// the bin weighs it), seen from the top of `atm` with the sun at zenith cosine
/// `sun_zenith_cos` (azimuth 0), per channel in the units of
/// [`super::ReferenceRadiance::radiance`], from `opts.paths` light paths of every order, sun
/// disc excluded. Meant for near plane-parallel planets ([`super::energy_balance`]); empty
/// estimates (zeros) for a sun at or below the horizon.
pub fn upwelling_radiance(
    atm: &Atmosphere,
    sun_zenith_cos: f64,
    bins: &[ViewBin],
    opts: &ReferenceOptions,
) -> Vec<McEstimate> {
    let n = atm.channels();
    let empty = || McEstimate {
        mean: vec![0.0; n],
        std_error: vec![0.0; n],
    };
    let m = Media::new(atm, opts.quadrature_tolerance);
    let last = opts.max_orders.unwrap_or(u32::MAX);
    let light = match montecarlo::LightPaths::new(&m, sun_zenith_cos, last, opts.seed) {
        Some(l) if !bins.is_empty() => l,
        _ => return bins.iter().map(|_| empty()).collect(),
    };
    let paths = opts.paths.max(2);
    // Each path's bin and weights, collected in order and summed in order (the reference's
    // results do not depend on the thread count).
    let hits: Vec<Option<(usize, Vec<f64>)>> = (0..paths)
        .into_par_iter()
        .map_init(
            || vec![0.0; 3 * n],
            |out, i| {
                let (x, dir) = light.trace(u64::MAX - 1, i, out)?;
                let (mu, azimuth) = view_of(x, dir, light.sun);
                let b = bins.iter().position(|b| b.holds(mu, azimuth))?;
                Some((b, out[..n].to_vec()))
            },
        )
        .collect();
    // Per bin and channel: Σ u and Σ u² over the paths (a path leaves through one bin at most).
    let width = bins.len() * n;
    let mut sums = vec![0.0; 2 * width];
    for (b, u) in hits.iter().flatten() {
        for (c, u) in u.iter().enumerate() {
            sums[b * n + c] += u;
            sums[width + b * n + c] += u * u;
        }
    }
    let np = paths as f64;
    bins.iter()
        .enumerate()
        .map(|(b, bin)| {
            let scale = light.sun.y / bin.projected_solid_angle();
            let mut e = empty();
            for c in 0..n {
                let mean = sums[b * n + c] / np;
                let var = ((sums[width + b * n + c] / np - mean * mean) * np / (np - 1.0)).max(0.0);
                let to_radiance = scale * atm.solar_irradiance[c];
                e.mean[c] = mean * to_radiance;
                e.std_error[c] = (var / np).sqrt() * to_radiance;
            }
            e
        })
        .collect()
}

/// The view that sees light leaving the top at `x` along `dir`: its zenith cosine (negative)
/// and its azimuth from the sun in [0, π], in the local frame at `x`.
fn view_of(x: DVec3, dir: DVec3, sun: DVec3) -> (f64, f64) {
    let up = x.normalize_or(DVec3::Y);
    let view = -dir;
    let mu = view.dot(up);
    let horizontal = |v: DVec3| v - up * v.dot(up);
    let (h_view, h_sun) = (horizontal(view), horizontal(sun));
    let denom = h_view.length() * h_sun.length();
    let azimuth = if denom > 1e-12 {
        (h_view.dot(h_sun) / denom).clamp(-1.0, 1.0).acos()
    } else {
        0.0
    };
    (mu, azimuth.clamp(0.0, PI))
}
