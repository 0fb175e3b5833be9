//! A small, seedable random number generator and the direction samplers of the path tracer.
//!
//! The generator is xoshiro256** (Blackman & Vigna 2018), seeded through SplitMix64 from the
//! triple (seed, stream, index), so that every path has its own fixed sequence whatever thread
//! runs it.

use glam::DVec3;
use std::f64::consts::PI;

/// SplitMix64's output function (Steele, Lea & Flood 2014): a bijective 64-bit mixer.
#[inline]
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// xoshiro256**: 256 bits of state, period 2²⁵⁶ − 1.
#[derive(Clone, Debug)]
pub(crate) struct Rng {
    s: [u64; 4],
}

impl Rng {
    /// The generator of path `index` in stream `stream` (a view) of run `seed`.
    pub(crate) fn new(seed: u64, stream: u64, index: u64) -> Rng {
        let mut key = mix64(seed ^ 0x6A09_E667_F3BC_C908);
        key = mix64(key ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        key = mix64(key ^ index.wrapping_mul(0xD1B5_4A32_D192_ED03));
        let mut s = [0u64; 4];
        let mut state = key;
        for v in &mut s {
            state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            *v = mix64(state);
        }
        if s == [0; 4] {
            s[0] = 1;
        }
        Rng { s }
    }

    #[inline]
    pub(crate) fn next_u64(&mut self) -> u64 {
        let result = self.s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        result
    }

    /// A uniform number in [0, 1) with 53 random bits.
    #[inline]
    pub(crate) fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// An orthonormal basis (t, b) completing the unit vector `n` (Duff et al. 2017, branchless).
#[inline]
pub(crate) fn basis(n: DVec3) -> (DVec3, DVec3) {
    let sign = 1.0f64.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    (
        DVec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
        DVec3::new(b, sign + n.y * n.y * a, -n.y),
    )
}

/// The unit vector at angle θ from `axis` (given as cos θ) and azimuth φ around it.
#[inline]
pub(crate) fn around(axis: DVec3, cos_theta: f64, phi: f64) -> DVec3 {
    let c = cos_theta.clamp(-1.0, 1.0);
    let s = ((1.0 - c) * (1.0 + c)).max(0.0).sqrt();
    let (t, b) = basis(axis);
    (axis * c + (t * phi.cos() + b * phi.sin()) * s).normalize()
}

/// A direction uniform in solid angle inside the cone of half angle α around `axis`:
/// `cos θ = 1 − ξ₁ (1 − cos α)`, `φ = 2π ξ₂`, with `1 − cos α = 2 sin²(α/2)`.
pub(crate) fn sample_cone(axis: DVec3, half_angle: f64, rng: &mut Rng) -> DVec3 {
    if half_angle <= 0.0 {
        return axis;
    }
    let one_minus_cos = 2.0 * (0.5 * half_angle).sin().powi(2);
    let c = 1.0 - rng.uniform() * one_minus_cos;
    around(axis, c, 2.0 * PI * rng.uniform())
}

/// A cosine-distributed direction about the normal `n`, pdf `cos θ / π` (Malley's method).
pub(crate) fn sample_cosine(n: DVec3, rng: &mut Rng) -> DVec3 {
    let u = rng.uniform();
    let c = (1.0 - u).sqrt(); // cos θ with cos² θ uniform in (0, 1]
    around(n, c, 2.0 * PI * rng.uniform())
}

/// Exact inversion of the Rayleigh phase function's CDF in μ = cos θ:
/// `F(μ) = (μ³ + 3μ + 4) / 8 = ξ` ⇒ with `q = 8ξ − 4`, `u = ∛(q/2 + √(q²/4 + 1))`,
/// `μ = u − 1/u` (Cardano; the two cube roots multiply to −1).
pub(crate) fn sample_rayleigh_cos(xi: f64) -> f64 {
    let q = 8.0 * xi - 4.0;
    let half = 0.5 * q;
    let u = (half + (half * half + 1.0).sqrt()).cbrt();
    (u - 1.0 / u).clamp(-1.0, 1.0)
}

/// Henyey–Greenstein phase function `p(θ) = (1 − g²) / (4π (1 + g² − 2g cos θ)^{3/2})`.
#[inline]
pub(crate) fn henyey_greenstein(cos_theta: f64, g: f64) -> f64 {
    let g2 = g * g;
    let t = (1.0 + g2 - 2.0 * g * cos_theta).max(1e-300);
    (1.0 - g2) / (4.0 * PI * t * t.sqrt())
}

/// Inversion of the Henyey–Greenstein CDF:
/// `cos θ = (1 + g² − ((1 − g²) / (1 − g + 2gξ))²) / (2g)` (uniform for |g| < 1e-4).
pub(crate) fn sample_hg_cos(g: f64, xi: f64) -> f64 {
    if g.abs() < 1e-4 {
        return 1.0 - 2.0 * xi;
    }
    let g2 = g * g;
    let f = (1.0 - g2) / (1.0 - g + 2.0 * g * xi);
    ((1.0 + g2 - f * f) / (2.0 * g)).clamp(-1.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::atmosphere::phase_rayleigh;

    #[test]
    fn streams_differ_and_repeat() {
        let a: Vec<u64> = (0..4).map(|_| Rng::new(1, 2, 3).next_u64()).collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        assert_ne!(Rng::new(1, 2, 3).next_u64(), Rng::new(1, 2, 4).next_u64());
        assert_ne!(Rng::new(1, 2, 3).next_u64(), Rng::new(1, 3, 3).next_u64());
        let mut r = Rng::new(7, 0, 0);
        let n = 100_000;
        let mean = (0..n).map(|_| r.uniform()).sum::<f64>() / n as f64;
        assert!((mean - 0.5).abs() < 0.005, "{mean}");
    }

    #[test]
    fn basis_is_orthonormal() {
        for n in [DVec3::Z, -DVec3::Z, DVec3::new(0.3, -0.4, 0.5).normalize()] {
            let (t, b) = basis(n);
            assert!(t.dot(n).abs() < 1e-12 && b.dot(n).abs() < 1e-12 && t.dot(b).abs() < 1e-12);
            assert!((t.length() - 1.0).abs() < 1e-12 && (b.length() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn rayleigh_and_hg_samples_have_the_right_moments() {
        // Rayleigh: E[μ²] = ∫ μ² · 3/8 (1 + μ²) dμ = 2/5; HG: E[μ] = g.
        let mut r = Rng::new(3, 0, 0);
        let n = 200_000;
        let m2 = (0..n)
            .map(|_| sample_rayleigh_cos(r.uniform()).powi(2))
            .sum::<f64>()
            / n as f64;
        assert!((m2 - 0.4).abs() < 0.004, "{m2}");
        let g = 0.7;
        let m1 = (0..n).map(|_| sample_hg_cos(g, r.uniform())).sum::<f64>() / n as f64;
        assert!((m1 - g).abs() < 0.005, "{m1}");
        // The Rayleigh CDF inverted exactly: F(μ(ξ)) = ξ.
        for xi in [0.0, 0.1, 0.5, 0.9, 0.999_999] {
            let mu: f64 = sample_rayleigh_cos(xi);
            assert!(((mu.powi(3) + 3.0 * mu + 4.0) / 8.0 - xi).abs() < 1e-12);
        }
        // The phase function used for Rayleigh is the density of that CDF (2π p = 3/8 (1+μ²)).
        assert!((2.0 * PI * phase_rayleigh(0.5) - 3.0 / 8.0 * 1.25).abs() < 1e-15);
    }
}
