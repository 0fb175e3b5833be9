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
    /// Cells per ring (φ texels); cell `i` is ring `i / n_phi`, azimuth `i % n_phi`.
    n_phi: usize,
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
        Directions { dirs, subs, n_phi }
    }

    /// The cell whose direction is the mirror image of cell `i`'s in the sun's vertical
    /// plane (y → −y), when `i` lies in the half y < 0 of an even ring: azimuths
    /// `(j + ½) Δφ` and `(n − j − ½) Δφ` are mirrors. A field of the sun's light (a
    /// spherical planet, a uniform ground) is the same in both, so loops over the incident
    /// light may read one half and copy it to the other. `None` for the half they read.
    #[inline]
    pub fn mirror_of(&self, i: usize) -> Option<usize> {
        let n = self.n_phi;
        let j = i % n;
        (n.is_multiple_of(2) && j >= n / 2).then(|| i - j + (n - 1 - j))
    }

    /// How many cells the read cell `i` stands for in a loop that reads one half
    /// ([`Directions::mirror_of`]): 2 on an even ring, 1 on an odd one, and 0 for a mirror
    /// image, which is not read.
    #[inline]
    pub fn copies(&self, i: usize) -> f32 {
        if !self.n_phi.is_multiple_of(2) {
            1.0
        } else if self.mirror_of(i).is_some() {
            0.0
        } else {
            2.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mirrored_cells_are_mirror_images() {
        for d in [
            Directions::new(12, 24),
            Directions::hemisphere(8, 16),
            Directions::new(4, 5),
        ] {
            let mut mirrored = 0;
            for (i, (w, _)) in d.dirs.iter().enumerate() {
                if let Some(m) = d.mirror_of(i) {
                    mirrored += 1;
                    assert!(d.mirror_of(m).is_none());
                    let v = d.dirs[m].0;
                    assert!((v - Vec3::new(w.x, -w.y, w.z)).abs().max_element() < 1e-6);
                    for (a, b) in d.subs[i].iter().zip(&d.subs[m]) {
                        assert!((a.0 - Vec3::new(b.0.x, -b.0.y, b.0.z)).abs().max_element() < 1e-6);
                        assert_eq!(a.1, b.1);
                    }
                }
            }
            let half = if d.n_phi.is_multiple_of(2) {
                d.dirs.len() / 2
            } else {
                0
            };
            assert_eq!(mirrored, half);
            let total: f32 = (0..d.dirs.len()).map(|i| d.copies(i)).sum();
            assert_eq!(total, d.dirs.len() as f32);
        }
    }
}
