//! The reference: an independent brute-force f64 integrator of atmospheric scattering, the
//! ground truth of the tests and of the accuracy report. It shares nothing with `lut` or
//! `geometry`; it reads only [`crate::atmosphere`] (and [`crate::numeric`]'s Gauss–Legendre
//! rule, which holds no physics).
//!
//! The radiance of a view ray splits into orders (docs/design.md §1): order 1 is sunlight scattered
//! once in the atmosphere into the eye, plus, for a view that hits the ground, the direct sun
//! reflected once by the ground; every further volume scattering or ground reflection is one
//! more order. The sun disc itself is never part of the radiance.
//!
//! - **Order 1** by deterministic adaptive quadrature ([`single_scattering`]): Gauss–Kronrod
//!   panels along the view ray, the transmittances to the eye and to the sun by nested
//!   quadrature of the density columns, the sun averaged over its disc with the planet's
//!   occlusion (module `single`).
//! - **Orders ≥ 2** by Monte Carlo path tracing (Novák et al. 2018; module `montecarlo`):
//!   a camera path starts at a first vertex sampled on the view ray (a forced volume
//!   collision, or the ground point), does *no* next-event estimation there (that is order 1,
//!   already integrated), and from its second vertex on adds NEE toward the sun at every
//!   volume or ground vertex; the estimator of order n is the NEE at vertex n, so the
//!   estimate is unbiased for orders 2 ..= `max_orders`. Distances by inverting the
//!   quadrature optical depth (spectral mixture over channels), phase functions by exact or
//!   Henyey–Greenstein sampling, Lambertian bounces by cosine sampling, absorption by
//!   weighting, Russian roulette only at low throughput.
//! - **Light leaving the top**, for near plane-parallel planets, by light paths from the sun
//!   ([`energy_balance`]: where the flux goes; [`upwelling_radiance`]: the radiance seen from
//!   above, binned by direction), which share no estimator with the camera paths and check
//!   them in thick, bright skies.
//!
//! Results are deterministic: each path has its own generator seeded by (seed, view index,
//! path index), per-path estimates are collected in order and summed sequentially, so the
//! thread count never changes a result. `std_error` is the sample standard deviation of the
//! per-path estimates divided by √paths.
//!
//! Its cost and noise per view are in docs/accuracy.md ("The reference and its noise" and
//! "Measurements behind the design"). `radiance_many` runs views and paths in parallel.

mod light;
mod lit;
mod medium;
mod montecarlo;
mod plane_parallel;
mod quadrature;
mod ray;
mod rng;
mod single;
#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_energy;

use crate::atmosphere::Atmosphere;
use glam::DVec3;
pub use light::{ViewBin, energy_balance, upwelling_radiance};
use medium::Media;
pub use plane_parallel::{PlaneParallelOptions, PlaneParallelOrders, plane_parallel_orders};
use rayon::prelude::*;
use rng::Rng;

/// How hard the reference works.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceOptions {
    /// Monte Carlo paths per view (at least 2 are traced when orders ≥ 2 are asked for).
    pub paths: usize,
    /// Seed of every random sequence.
    pub seed: u64,
    /// Highest order counted (`Some(1)`: order 1 only, deterministic; `Some(0)`: nothing);
    /// `None`: all orders.
    pub max_orders: Option<u32>,
    /// Relative tolerance of every quadrature (clamped to [1e-12, 0.1]).
    pub quadrature_tolerance: f64,
    /// `Some(d)`: the light scattered into the first `d` metres of the view only (aerial
    /// perspective: a segment from the observer to a point), nothing from beyond it.
    pub segment_m: Option<f64>,
    /// Estimate each path's next order at a point drawn in the lit part of its next ray
    /// instead of at its next collision ([`montecarlo::view_path`]): the same expectation,
    /// less noise where most of the air a path reaches is in the planet's shadow (twilight),
    /// for one more ray through the medium per vertex.
    pub line_estimates: bool,
}

impl Default for ReferenceOptions {
    fn default() -> Self {
        ReferenceOptions {
            paths: 4096,
            seed: 1,
            max_orders: None,
            quadrature_tolerance: 1e-5,
            segment_m: None,
            line_estimates: false,
        }
    }
}

/// The reference radiance of one view ray.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceRadiance {
    /// Per channel, W·m⁻²·sr⁻¹·nm⁻¹: all orders up to `max_orders`, sun disc excluded.
    pub radiance: Vec<f64>,
    /// The order-1 part alone (deterministic quadrature).
    pub single: Vec<f64>,
    /// 1σ Monte Carlo standard error of `radiance`, per channel (0 when no MC ran).
    pub std_error: Vec<f64>,
}

/// A Monte Carlo estimate per channel with its 1σ standard error.
#[derive(Clone, Debug, PartialEq)]
pub struct McEstimate {
    pub mean: Vec<f64>,
    pub std_error: Vec<f64>,
}

/// Where the sunlight entering the top goes, as fractions of the incident flux `E·cos θs`.
#[derive(Clone, Debug, PartialEq)]
pub struct EnergyBalance {
    /// Leaves through the top of the atmosphere (all orders).
    pub escaped_top: Vec<f64>,
    pub escaped_top_std_error: Vec<f64>,
    /// Absorbed by the ground (`1 − a` of what reaches it, each time it reaches it).
    pub absorbed_ground: Vec<f64>,
    pub absorbed_ground_std_error: Vec<f64>,
    /// Absorbed in the atmosphere (Mie absorption, ozone).
    pub absorbed_atmosphere: Vec<f64>,
    pub absorbed_atmosphere_std_error: Vec<f64>,
}

/// Tolerance of the stand-alone transmittance functions.
const TRANSMITTANCE_TOLERANCE: f64 = 1e-10;

/// The unit vector of `v`, if it has a direction.
fn unit(v: [f64; 3]) -> Option<DVec3> {
    let d = DVec3::from_array(v);
    let l = d.length();
    (l.is_finite() && l > 0.0).then(|| d / l)
}

/// The observer at `(0, r, 0)`, `r` raised to the ground radius if below it.
fn observer(atm: &Atmosphere, r: f64) -> Option<DVec3> {
    r.is_finite()
        .then(|| DVec3::new(0.0, r.max(atm.bottom_radius), 0.0))
}

/// Mean and standard error of per-path estimates (flat, `n` per path).
fn statistics(samples: &[f64], n: usize) -> McEstimate {
    let paths = samples.len() / n.max(1);
    let mut mean = vec![0.0; n];
    let mut std_error = vec![0.0; n];
    if paths == 0 {
        return McEstimate { mean, std_error };
    }
    for p in samples.chunks_exact(n) {
        for (m, v) in mean.iter_mut().zip(p) {
            *m += v;
        }
    }
    mean.iter_mut().for_each(|m| *m /= paths as f64);
    if paths > 1 {
        for p in samples.chunks_exact(n) {
            for c in 0..n {
                std_error[c] += (p[c] - mean[c]).powi(2);
            }
        }
        let denom = (paths - 1) as f64 * paths as f64;
        std_error.iter_mut().for_each(|s| *s = (*s / denom).sqrt());
    }
    McEstimate { mean, std_error }
}

/// Monte Carlo estimate of the orders `first_order ..= max_orders` (all orders from
/// `first_order` on if `max_orders` is `None`) of the radiance seen from radius
/// `observer_radius` along `view`, sun along `sun` (unit vectors in the observer frame, +Y
/// up). `first_order = 1` estimates order 1 too (a check of the quadrature); the reference
/// itself uses `first_order = 2`. `stream` selects the random sequence (the view index).
pub fn radiance_monte_carlo(
    atm: &Atmosphere,
    observer_radius: f64,
    view: [f64; 3],
    sun: [f64; 3],
    first_order: u32,
    opts: &ReferenceOptions,
    stream: u64,
) -> McEstimate {
    let n = atm.channels();
    let zeros = McEstimate {
        mean: vec![0.0; n],
        std_error: vec![0.0; n],
    };
    let (Some(eye), Some(view), Some(sun)) =
        (observer(atm, observer_radius), unit(view), unit(sun))
    else {
        return zeros;
    };
    let last = opts.max_orders.unwrap_or(u32::MAX);
    if last < first_order.max(1) {
        return zeros;
    }
    let m = Media::new(atm, opts.quadrature_tolerance);
    let paths = opts.paths.max(2);
    let samples: Vec<f64> = (0..paths)
        .into_par_iter()
        .flat_map_iter(|i| {
            let mut rng = Rng::new(opts.seed, stream, i as u64);
            let mut out = vec![0.0; n];
            let ray = montecarlo::ViewRay {
                eye,
                dir: view,
                limit: opts.segment_m.unwrap_or(f64::INFINITY),
            };
            let light = (sun, opts.line_estimates);
            montecarlo::view_path(&m, ray, light, first_order..=last, &mut rng, &mut out);
            out
        })
        .collect();
    statistics(&samples, n)
}

/// Order-1 radiance by deterministic quadrature (see the module doc), with relative
/// tolerance `tolerance`. Zero if a direction is degenerate or the view misses the atmosphere.
pub fn single_scattering(
    atm: &Atmosphere,
    observer_radius: f64,
    view: [f64; 3],
    sun: [f64; 3],
    tolerance: f64,
) -> Vec<f64> {
    let n = atm.channels();
    let (Some(eye), Some(view), Some(sun)) =
        (observer(atm, observer_radius), unit(view), unit(sun))
    else {
        return vec![0.0; n];
    };
    single::single_scattering(&Media::new(atm, tolerance), eye, view, sun, f64::INFINITY)
}

fn radiance_stream(
    atm: &Atmosphere,
    observer_radius: f64,
    view: [f64; 3],
    sun: [f64; 3],
    opts: &ReferenceOptions,
    stream: u64,
) -> ReferenceRadiance {
    let n = atm.channels();
    let last = opts.max_orders.unwrap_or(u32::MAX);
    if last == 0 {
        return ReferenceRadiance {
            radiance: vec![0.0; n],
            single: vec![0.0; n],
            std_error: vec![0.0; n],
        };
    }
    let single = match (observer(atm, observer_radius), unit(view), unit(sun)) {
        (Some(eye), Some(v), Some(s)) => single::single_scattering(
            &Media::new(atm, opts.quadrature_tolerance),
            eye,
            v,
            s,
            opts.segment_m.unwrap_or(f64::INFINITY),
        ),
        _ => vec![0.0; n],
    };
    if last == 1 {
        return ReferenceRadiance {
            radiance: single.clone(),
            single,
            std_error: vec![0.0; n],
        };
    }
    let mc = radiance_monte_carlo(atm, observer_radius, view, sun, 2, opts, stream);
    ReferenceRadiance {
        radiance: single.iter().zip(&mc.mean).map(|(a, b)| a + b).collect(),
        single,
        std_error: mc.std_error,
    }
}

/// The reference radiance seen from `observer_radius` (distance from the planet centre; the
/// observer is at `(0, r, 0)`, raised to the ground if below it; above the top the view ray
/// enters the atmosphere from space, or misses it and gives 0) along the unit vector `view`,
/// with the sun along the unit vector `sun`. Uses the random stream of view index 0.
pub fn radiance(
    atm: &Atmosphere,
    observer_radius: f64,
    view: [f64; 3],
    sun: [f64; 3],
    opts: &ReferenceOptions,
) -> ReferenceRadiance {
    radiance_stream(atm, observer_radius, view, sun, opts, 0)
}

/// [`radiance`] for many views, in parallel; view i uses the random stream i (so
/// `radiance_many(..)[0] == radiance(views[0], ..)`), and results do not depend on the
/// number of threads.
pub fn radiance_many(
    atm: &Atmosphere,
    observer_radius: f64,
    views: &[[f64; 3]],
    sun: [f64; 3],
    opts: &ReferenceOptions,
) -> Vec<ReferenceRadiance> {
    views
        .par_iter()
        .enumerate()
        .map(|(i, &v)| radiance_stream(atm, observer_radius, v, sun, opts, i as u64))
        .collect()
}

/// Transmittance along a straight ray from a point at radius `r` (raised to the ground if
/// below it) with zenith cosine `mu` to the top of the atmosphere, per channel, by
/// deterministic quadrature (relative tolerance 1e-10 on the optical depth); 0 if the ray
/// hits the ground, 1 if it never enters the atmosphere.
/// `T_c = exp(−∫ μe_c(h(s)) ds)`.
pub fn transmittance_to_top(atm: &Atmosphere, r: f64, mu: f64) -> Vec<f64> {
    let m = Media::new(atm, TRANSMITTANCE_TOLERANCE);
    let mut out = vec![0.0; m.channels];
    if r.is_finite() && mu.is_finite() {
        single::transmittance_to_top(&m, r.max(atm.bottom_radius), mu, &mut out);
    }
    out
}

/// Transmittance along the first `distance` metres of the ray from radius `r` (raised to the
/// ground if below it) with zenith cosine `mu`, per channel: `exp(−∫₀^d μe_c ds)` with `d`
/// clipped to where the ray meets the ground or leaves the atmosphere.
pub fn transmittance(atm: &Atmosphere, r: f64, mu: f64, distance: f64) -> Vec<f64> {
    let m = Media::new(atm, TRANSMITTANCE_TOLERANCE);
    let mut out = vec![1.0; m.channels];
    if r.is_finite() && mu.is_finite() && distance.is_finite() && distance > 0.0 {
        let line = ray::Line::new(r.max(atm.bottom_radius), mu);
        if let Some(seg) = ray::segment(&line, m.bottom, m.top) {
            let b = seg.s1.min(distance);
            if b > seg.s0 {
                m.transmittance(&quadrature::columns(&m, &line, seg.s0, b), &mut out);
            }
        }
    }
    out
}
