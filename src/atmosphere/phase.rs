//! Phase functions p(cos θ), normalised so that ∮ p dω = 1.

use std::f64::consts::PI;

/// Rayleigh phase function: `p(θ) = 3/(16π) · (1 + cos²θ)`.
#[inline]
pub fn phase_rayleigh(cos_theta: f64) -> f64 {
    3.0 / (16.0 * PI) * (1.0 + cos_theta * cos_theta)
}

/// Cornette–Shanks phase function (Cornette & Shanks 1992, eq. 4):
/// `p(θ) = 3/(8π) · (1−g²)/(2+g²) · (1+cos²θ) / (1+g²−2g·cosθ)^{3/2}`.
#[inline]
pub fn phase_mie(cos_theta: f64, g: f64) -> f64 {
    MiePhase::new(g).at(cos_theta)
}

/// [`phase_mie`] for one `g`, its factors that do not depend on the angle taken once: a
/// per-pixel caller pays one square root and one division instead of two divisions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MiePhase {
    /// `3/(8π) · (1−g²)/(2+g²)`.
    k: f64,
    /// `1 + g²`.
    a: f64,
    /// `2g`.
    b: f64,
}

impl MiePhase {
    #[inline]
    pub fn new(g: f64) -> MiePhase {
        let g2 = g * g;
        MiePhase {
            k: 3.0 / (8.0 * PI) * (1.0 - g2) / (2.0 + g2),
            a: 1.0 + g2,
            b: 2.0 * g,
        }
    }

    #[inline]
    pub fn at(&self, cos_theta: f64) -> f64 {
        let t = (self.a - self.b * cos_theta).max(1e-300);
        self.k * (1.0 + cos_theta * cos_theta) / (t * t.sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ∮ p dω = 2π ∫₋₁¹ p(c) dc, by a fine midpoint rule in c.
    fn sphere_integral(p: impl Fn(f64) -> f64) -> f64 {
        let n = 200_000;
        let dc = 2.0 / n as f64;
        (0..n)
            .map(|i| p(-1.0 + (i as f64 + 0.5) * dc) * dc)
            .sum::<f64>()
            * 2.0
            * PI
    }

    #[test]
    fn rayleigh_is_normalised() {
        assert!((sphere_integral(phase_rayleigh) - 1.0).abs() < 1e-9);
    }

    #[test]
    fn cornette_shanks_is_normalised() {
        // Normalised for every g; the midpoint rule resolves the forward peak up to g ≈ 0.9.
        for g in [-0.9, -0.5, 0.0, 0.3, 0.8, 0.9] {
            let i = sphere_integral(|c| phase_mie(c, g));
            assert!((i - 1.0).abs() < 1e-6, "g = {g}: ∮p = {i}");
        }
    }

    #[test]
    fn mie_peaks_forward_for_positive_g() {
        assert!(phase_mie(1.0, 0.8) > 100.0 * phase_mie(-1.0, 0.8));
        assert!(phase_mie(-1.0, -0.8) > 100.0 * phase_mie(1.0, -0.8));
    }
}
