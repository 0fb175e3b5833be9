//! Light paths from the sun on a near plane-parallel planet, where one entry point at the top
//! stands for the whole top: where the incident flux goes ([`energy_balance`]) and the
//! radiance leaving the top, by direction ([`upwelling_radiance`]).
//!
//! They share no estimator with the camera paths of [`super::radiance`] — a light path carries
//! its unit of flux by natural free flights until it leaves, and leaves once — so they check
//! the camera paths where those are hardest: a thick, bright sky seen from above, whose camera
//! paths wander for hundreds of vertices and come down onto a bright ground again and again
//! (the reciprocity tests of `tests_energy`; docs/accuracy.md, "The reference's camera paths
//! over a bright ground", has what that caught). The radiance averaged over a bin of view
//! directions follows from the fraction of the flux leaving through it,
//!
//! `⟨L⟩_bin = μs E · P(bin) / ∫_bin |μ| dω`.

use super::medium::Media;
use super::montecarlo;
use super::rng::Rng;
use super::{EnergyBalance, McEstimate, ReferenceOptions, statistics};
use crate::atmosphere::Atmosphere;
use glam::DVec3;
use rayon::prelude::*;
use std::f64::consts::PI;

/// The light paths of this module: the beam [`energy_balance`] describes, each path followed
/// through `max_orders` vertices.
struct LightPaths<'a> {
    media: &'a Media,
    start: DVec3,
    sun: DVec3,
    max_orders: u32,
    seed: u64,
}

impl<'a> LightPaths<'a> {
    /// `None` for a sun at or below the horizon (or NaN).
    fn new(media: &'a Media, sun_zenith_cos: f64, max_orders: u32, seed: u64) -> Option<Self> {
        if sun_zenith_cos.is_nan() || sun_zenith_cos <= 0.0 {
            return None;
        }
        let mu = sun_zenith_cos.min(1.0);
        Some(LightPaths {
            media,
            start: DVec3::new(0.0, media.top, 0.0),
            sun: DVec3::new(((1.0 - mu) * (1.0 + mu)).sqrt(), mu, 0.0),
            max_orders,
            seed,
        })
    }

    /// Path `i` of random stream `stream`: where its flux went, per channel, into `out`
    /// (zeroed, `[escaped | ground | atmosphere]`), and where and along which direction it
    /// left the top, if it did.
    fn trace(&self, stream: u64, i: usize, out: &mut [f64]) -> Option<(DVec3, DVec3)> {
        let n = self.media.channels;
        out.fill(0.0);
        let mut rng = Rng::new(self.seed, stream, i as u64);
        let (escaped, rest) = out.split_at_mut(n);
        let (ground, atmosphere) = rest.split_at_mut(n);
        let flux = montecarlo::Flux {
            escaped,
            ground,
            atmosphere,
        };
        montecarlo::energy_path(
            self.media,
            (self.start, -self.sun),
            self.max_orders,
            &mut rng,
            flux,
        )
    }
}

/// Energy bookkeeping by Monte Carlo light tracing: one unit of flux per path enters at the
/// top, at `(0, top, 0)`, travelling along `−ω_sun` with `ω_sun = (√(1 − μs²), μs, 0)` (a
/// collimated beam), and is followed through `opts.max_orders` orders (all when `None`: the escaped flux of orders ≤ k is what tables
/// capped at k orders send up); the fractions that escape through the top, are absorbed by the ground, or are absorbed in the
/// atmosphere are returned (they sum to 1 in expectation, up to the vertex cap). Meant for
/// near plane-parallel planets, where one entry point stands for the whole top. Zero for
/// `sun_zenith_cos ≤ 0`.
pub fn energy_balance(
    atm: &Atmosphere,
    sun_zenith_cos: f64,
    opts: &ReferenceOptions,
) -> EnergyBalance {
    let n = atm.channels();
    let zero = || vec![0.0; n];
    let mut result = EnergyBalance {
        escaped_top: zero(),
        escaped_top_std_error: zero(),
        absorbed_ground: zero(),
        absorbed_ground_std_error: zero(),
        absorbed_atmosphere: zero(),
        absorbed_atmosphere_std_error: zero(),
    };
    let m = Media::new(atm, opts.quadrature_tolerance);
    let last = opts.max_orders.unwrap_or(u32::MAX);
    let Some(light) = LightPaths::new(&m, sun_zenith_cos, last, opts.seed) else {
        return result;
    };
    let samples: Vec<f64> = (0..opts.paths.max(2))
        .into_par_iter()
        .flat_map_iter(|i| {
            let mut out = vec![0.0; 3 * n];
            light.trace(u64::MAX, i, &mut out);
            out
        })
        .collect();
    let stats = statistics(&samples, 3 * n);
    result.escaped_top = stats.mean[..n].to_vec();
    result.escaped_top_std_error = stats.std_error[..n].to_vec();
    result.absorbed_ground = stats.mean[n..2 * n].to_vec();
    result.absorbed_ground_std_error = stats.std_error[n..2 * n].to_vec();
    result.absorbed_atmosphere = stats.mean[2 * n..].to_vec();
    result.absorbed_atmosphere_std_error = stats.std_error[2 * n..].to_vec();
    result
}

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
    /// `∫ |μ| dω` over the bin: `2Δφ` of azimuth (both sides of the sun's plane) times
    /// `∫ |μ| dμ = |a² − b²| / 2`.
    fn projected_solid_angle(&self) -> f64 {
        let (a, b) = self.mu;
        (self.azimuth.1 - self.azimuth.0) * (a * a - b * b).abs()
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
    let light = match LightPaths::new(&m, sun_zenith_cos, last, opts.seed) {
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
