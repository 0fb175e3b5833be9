//! The quadrature of the sphere of directions the density and irradiance integrals of the
//! order loop use.

use glam::Vec3;
use std::f64::consts::PI;

/// The quadrature of the sphere of directions: uniform rings in θ, midpoints in φ,
/// `dω = sin θ dθ dφ`. Directions are in a local frame with z up and the sun in the xz
/// half-plane x ≥ 0.
///
/// Each cell also carries [`SUBSAMPLES`] points spread over its θ band: the incident light of
/// order 1 has features far narrower than a cell (the bright horizon band, the twilight arch),
/// and a single midpoint either misses them or lands on them; averaging the cell (a box
/// filter) makes the integral converge. (Midpoints alone left twilight multiple scattering far off the reference: docs/accuracy.md,
/// design.)
pub struct Directions {
    pub dirs: Vec<(Vec3, f32)>,
    /// Per cell: sub-sample directions and their weights (summing to 1).
    pub subs: Vec<[(Vec3, f32); SUBSAMPLES]>,
}

/// Sub-samples per quadrature cell, spread in θ.
pub const SUBSAMPLES: usize = 4;

impl Directions {
    /// The whole sphere.
    pub fn new(n_theta: usize, n_phi: usize) -> Directions {
        Directions::zone(n_theta, n_phi, PI)
    }

    /// The upper hemisphere (z > 0) only, for irradiance.
    pub fn hemisphere(n_theta: usize, n_phi: usize) -> Directions {
        Directions::zone(n_theta, n_phi, PI / 2.0)
    }

    /// θ ∈ [0, theta_max].
    fn zone(n_theta: usize, n_phi: usize, theta_max: f64) -> Directions {
        let dt = theta_max / n_theta as f64;
        let dp = 2.0 * PI / n_phi as f64;
        let unit = |theta: f64, phi: f64| {
            let (st, ct) = theta.sin_cos();
            let (sp, cp) = phi.sin_cos();
            Vec3::new((st * cp) as f32, (st * sp) as f32, ct as f32)
        };
        let mut dirs = Vec::with_capacity(n_theta * n_phi);
        let mut subs = Vec::with_capacity(n_theta * n_phi);
        for i in 0..n_theta {
            let theta = (i as f64 + 0.5) * dt;
            // Exact solid angle of the ring cell: (cos θ0 − cos θ1) Δφ.
            let t0 = i as f64 * dt;
            let domega = ((t0.cos() - (t0 + dt).cos()) * dp) as f32;
            let sub_theta: [f64; SUBSAMPLES] =
                std::array::from_fn(|k| t0 + (k as f64 + 0.5) * dt / SUBSAMPLES as f64);
            let total: f64 = sub_theta.iter().map(|t| t.sin()).sum();
            for j in 0..n_phi {
                let phi = (j as f64 + 0.5) * dp;
                dirs.push((unit(theta, phi), domega));
                subs.push(std::array::from_fn(|k| {
                    let t = sub_theta[k];
                    (unit(t, phi), (t.sin() / total) as f32)
                }));
            }
        }
        Directions { dirs, subs }
    }
}
