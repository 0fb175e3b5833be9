//! Irradiance from the sky: its projection on the nine real spherical harmonics of bands
//! l ≤ 2, the sky's irradiance on a horizontal surface, and the sun's direct irradiance.
//!
//! **Basis.** Real, orthonormal over the sphere (`∫ Y_i Y_j dω = δ_ij`), in the order and
//! with the constants of Ramamoorthi & Hanrahan, "An Efficient Representation for Irradiance
//! Environment Maps" (SIGGRAPH 2001), evaluated on the direction's components (x, y, z) **in
//! the design frame** (+X east, +Y up, −Z north) — the same convention as three.js's
//! `SphericalHarmonics3` / `LightProbe`:
//!
//! | index | name | Y(x, y, z) |
//! |---|---|---|
//! | 0 | L00 | 0.282095 |
//! | 1 | L1−1 | 0.488603 y |
//! | 2 | L10 | 0.488603 z |
//! | 3 | L11 | 0.488603 x |
//! | 4 | L2−2 | 1.092548 x y |
//! | 5 | L2−1 | 1.092548 y z |
//! | 6 | L20 | 0.315392 (3 z² − 1) |
//! | 7 | L21 | 1.092548 x z |
//! | 8 | L22 | 0.546274 (x² − y²) |
//!
//! The projection is `L_lm = ∫ L(ω) Y_lm(ω) dω`; the irradiance of a surface of normal n is
//! `E(n) ≈ Σ Â_l L_lm Y_lm(n)` with the clamped cosine's constants Â₀ = π, Â₁ = 2π/3,
//! Â₂ = π/4 (`convolve` applies them). The bands l ≥ 3 that this leaves out bound the error:
//! `|E(n) − E₂(n)| ≤ C ‖L_{l≥3}‖₂`, `C = (Σ_{l≥4 even} Â_l² (2l + 1)/4π)^{1/2} ≈ 0.1279`.
//!
//! **Quadrature.** The sky itself, not a baked image: Gauss–Legendre in μ = cos θ on each
//! interval between the nadir, the horizon of the observer's sphere, the horizontal plane and
//! the zenith (the radiance jumps at the horizon), times a uniform rule in azimuth (exact for
//! trigonometric polynomials of degree below its count); each node is a radiance evaluation of
//! [`Sky`] without the sun's disc, which is answered as its own direct irradiance.

use super::sky::Sky;
use crate::geometry::ray_hits_sphere;
use crate::lut::LutSet;
use crate::lut::medium::transmittance_of;
use crate::render::request::Scene;
use crate::render::spread;
use glam::{DVec3, Vec4};
use rayon::prelude::*;
use std::f64::consts::PI;

/// Coefficient names, in order.
pub const SH_NAMES: [&str; 9] = [
    "L00", "L1-1", "L10", "L11", "L2-2", "L2-1", "L20", "L21", "L22",
];

/// The band l of each coefficient.
pub const SH_BAND: [usize; 9] = [0, 1, 1, 1, 2, 2, 2, 2, 2];

/// The clamped cosine's convolution constants Â_l, l = 0, 1, 2.
pub const COSINE_LOBE: [f64; 3] = [PI, 2.0 * PI / 3.0, PI / 4.0];

/// The bound constant C of the module docs: `(Σ_{l≥4 even} Â_l² (2l+1)/4π)^{1/2}`.
pub fn truncation_constant() -> f64 {
    let mut sum = 0.0;
    let mut l = 4usize;
    while l < 400 {
        sum += cosine_lobe_band(l).powi(2) * (2 * l + 1) as f64 / (4.0 * PI);
        l += 2;
    }
    sum.sqrt()
}

/// Â_l of the clamped cosine for even l ≥ 2 (Ramamoorthi & Hanrahan eq. 8), 0 for odd l > 1.
pub fn cosine_lobe_band(l: usize) -> f64 {
    match l {
        0 => PI,
        1 => 2.0 * PI / 3.0,
        _ if l % 2 == 1 => 0.0,
        _ => {
            // l! / (2^l ((l/2)!)²) computed as a running product to stay finite.
            let mut ratio = 1.0f64;
            for k in 1..=l / 2 {
                ratio *= (l / 2 + k) as f64 / (4.0 * k as f64);
            }
            let sign = if (l / 2).is_multiple_of(2) { -1.0 } else { 1.0 };
            sign * 2.0 * PI / ((l + 2) as f64 * (l - 1) as f64) * ratio
        }
    }
}

/// The nine basis functions along the unit direction `d`.
#[inline]
pub fn sh_basis(d: DVec3) -> [f64; 9] {
    let (x, y, z) = (d.x, d.y, d.z);
    // √(1/4π), √(3/4π), √(15/4π), √(5/16π), √(15/16π) to f64 precision (the table's six
    // digits are the same numbers rounded).
    const K0: f64 = 0.282_094_791_773_878_14;
    const K1: f64 = 0.488_602_511_902_919_9;
    const K2: f64 = 1.092_548_430_592_079_2;
    const K20: f64 = 0.315_391_565_252_520_05;
    const K22: f64 = 0.546_274_215_296_039_6;
    [
        K0,
        K1 * y,
        K1 * z,
        K1 * x,
        K2 * x * y,
        K2 * y * z,
        K20 * (3.0 * z * z - 1.0),
        K2 * x * z,
        K22 * (x * x - y * y),
    ]
}

/// `Σ_i k_i c_i Y_i(n)` per channel: the radiance the coefficients describe along `n` (k = 1),
/// or with `convolve`, the irradiance of a surface facing `n`.
pub fn sh_eval(coefficients: &[Vec<f64>; 9], n: DVec3, convolve: bool) -> Vec<f64> {
    let y = sh_basis(n.normalize());
    let channels = coefficients[0].len();
    let mut out = vec![0.0; channels];
    for i in 0..9 {
        let k = if convolve {
            COSINE_LOBE[SH_BAND[i]]
        } else {
            1.0
        };
        for (o, c) in out.iter_mut().zip(&coefficients[i]) {
            *o += k * c * y[i];
        }
    }
    out
}

pub use crate::numeric::gauss_legendre;

/// Directions and solid-angle weights (summing to 4π) of the sphere's quadrature: `n_mu`
/// Gauss–Legendre nodes on each μ interval between the `splits`, `n_phi` azimuths.
pub fn sphere_quadrature(splits: &[f64], n_mu: usize, n_phi: usize) -> Vec<(DVec3, f64)> {
    let mut edges = vec![-1.0, 1.0];
    edges.extend(splits.iter().copied().filter(|m| m.abs() < 1.0));
    edges.sort_by(f64::total_cmp);
    edges.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
    let mut out = Vec::new();
    let dphi = 2.0 * PI / n_phi as f64;
    for w in edges.windows(2) {
        for (mu, wmu) in gauss_legendre(n_mu, w[0], w[1]) {
            let s = (1.0 - mu * mu).max(0.0).sqrt();
            for k in 0..n_phi {
                let phi = (k as f64 + 0.5) * dphi;
                let d = DVec3::new(s * phi.sin(), mu, -s * phi.cos());
                out.push((d, wmu * dphi));
            }
        }
    }
    out
}

/// What the quadrature of one radiance field gives, per channel.
#[derive(Clone, Debug)]
pub struct SkyIntegrals {
    /// `∫ L Y_i dω`, i in [`SH_NAMES`] order.
    pub sh: [Vec<f64>; 9],
    /// `∫_{μ>0} L μ dω`: the irradiance of a horizontal surface facing up.
    pub horizontal_irradiance: Vec<f64>,
    /// `∫ L² dω`, for the truncation bound (Parseval: `‖L_{l≥3}‖² = ∫ L² − Σ_i c_i²`).
    pub square_norm: Vec<f64>,
}

impl SkyIntegrals {
    /// The bound of the module docs on `|E(up) − E₂(up)|`, per channel.
    pub fn truncation_bound(&self) -> Vec<f64> {
        let c = truncation_constant();
        (0..self.square_norm.len())
            .map(|k| {
                let kept: f64 = self.sh.iter().map(|s| s[k] * s[k]).sum();
                c * (self.square_norm[k] - kept).max(0.0).sqrt()
            })
            .collect()
    }
}

/// Projects `values` (one spectrum per node of `nodes`) onto the basis.
pub fn integrate(nodes: &[(DVec3, f64)], values: &[Vec<f64>]) -> SkyIntegrals {
    let channels = values.first().map_or(0, Vec::len);
    let mut sh: [Vec<f64>; 9] = std::array::from_fn(|_| vec![0.0; channels]);
    let mut horizontal = vec![0.0; channels];
    let mut square = vec![0.0; channels];
    for ((d, w), l) in nodes.iter().zip(values) {
        let y = sh_basis(*d);
        for (k, &v) in l.iter().enumerate() {
            for i in 0..9 {
                sh[i][k] += w * v * y[i];
            }
            if d.y > 0.0 {
                horizontal[k] += w * v * d.y;
            }
            square[k] += w * v * v;
        }
    }
    SkyIntegrals {
        sh,
        horizontal_irradiance: horizontal,
        square_norm: square,
    }
}

/// Gauss–Legendre nodes per μ interval and azimuths of the sky's quadrature: about 1.4° apart
/// in both, so the sun's aureole spans several nodes.
pub const SKY_MU_NODES: usize = 64;
pub const SKY_AZIMUTHS: usize = 256;

/// The integrals of `scene`'s sky (no sun disc) in the scene's units (one value per
/// wavelength, or linear sRGB): each node's spectrum is converted before it is integrated, so
/// the truncation bound holds for the channels answered.
pub fn sky_integrals(lut: &LutSet, scene: &Scene) -> SkyIntegrals {
    let r = scene.observer_radius;
    let rb = lut.shell.bottom_radius;
    // The horizon of the ground sphere: below μ_h a view meets the ground.
    let mu_h = -(1.0 - (rb / r).powi(2)).max(0.0).sqrt();
    let nodes = sphere_quadrature(&[mu_h, 0.0], SKY_MU_NODES, SKY_AZIMUTHS);
    let sky = Sky::new(lut, scene, false);
    let channels = scene.atmosphere.channels();
    let values: Vec<Vec<f64>> = nodes
        .par_iter()
        .map_init(
            || sky.scratch(),
            |s, (d, _)| {
                sky.radiance(*d, s);
                sky.converter().convert(&spread(&s.groups, channels))
            },
        )
        .collect();
    integrate(&nodes, &values)
}

/// The sun's irradiance on a surface facing it at the observer, per wavelength: `E_sun`
/// times the transmittance to the top of the atmosphere along the sun, 0 when the planet
/// hides the sun's centre.
pub fn sun_direct_irradiance(lut: &LutSet, scene: &Scene) -> Vec<f64> {
    let channels = scene.atmosphere.channels();
    let r = scene.observer_radius;
    let mu = scene.sun.y.clamp(-1.0, 1.0);
    let (rb, rt) = (lut.shell.bottom_radius, lut.shell.top_radius);
    let hidden = ray_hits_sphere(r, mu, rb) || !lut.direct_sun;
    let mut groups = vec![Vec4::ZERO; lut.groups.len()];
    if !hidden {
        // From space, the ray toward the sun crosses the atmosphere only if it dips into it.
        let through = if r <= rt {
            Some((r, mu))
        } else if ray_hits_sphere(r, mu, rt) {
            let s = -r * mu - (r * r * mu * mu - r * r + rt * rt).max(0.0).sqrt();
            Some((rt, ((r * mu + s) / rt).clamp(-1.0, 1.0)))
        } else {
            None
        };
        for (o, g) in groups.iter_mut().zip(&lut.groups) {
            let t = match through {
                Some((r0, mu0)) => {
                    transmittance_of(g.coefficients.optical_depth(lut.columns.to_top(r0, mu0)))
                }
                None => Vec4::ONE,
            };
            *o = t * g.coefficients.solar_irradiance;
        }
    }
    spread(&groups, channels)
}
