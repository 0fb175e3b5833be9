//! Sun-centred coordinates of the multiple-scattering tables.
//!
//! A forward-peaked Mie phase function turns the light scattered twice or more into a lobe
//! around the sun: `J(ω) = β_M ∮ p_M(ω·ω') L(ω') dω'` of a hazy sky peaks at `ω = s`. In the
//! (r, μ, μs, ν) grid of Bruneton 2017 that peak lies on the diagonal μ = μs, ν = 1, and a
//! coarse μs axis interpolates straight across it, and only a μs axis three times as fine
//! brought a haze near the reference (docs/accuracy.md, design). Here the view is instead
//! placed by its angle to the sun and its rotation about the sun:
//!
//! - `γ = acos ν`, the scattering angle, with `x_γ = sqrt(γ / π)`: texels crowd at the sun
//!   (0.8°, 3°, 7°, 13° … for 16 texels), where the lobe is;
//! - `ψ` ∈ [0, π], the rotation of the view about the sun direction, measured from the sun's
//!   vertical towards the zenith (ψ = 0) and down to the nadir side (ψ = π); the sky is
//!   symmetric about that plane. `x_ψ = ψ / π`;
//! - r and μs as in the Bruneton grid ([`Shell`] maps).
//!
//! In the frame with z up and the sun `s = (sin θs, 0, μs)`, the view is
//! `ω = cos γ s + sin γ (cos ψ e₁ + sin ψ e₂)` with `e₁ = (−μs, 0, sin θs)` and `e₂ = y`, so
//! `μ = cos γ μs + sin γ cos ψ sin θs` and `ν = cos γ`.
//!
//! Radiance tables keep the ground/sky split on their γ axis (the [`Table4`] halves): a texel
//! of the sky half whose direction hits the ground holds the radiance of the horizon ray at the
//! same azimuth (and the ground half the reverse), a continuous extension, so interpolation
//! never mixes the long sky rays with the short ground rays. Density tables are smooth across
//! the horizon and hold the same values in both halves.

use super::coords::Lookup;
use super::table::{Grid4, Table4};
use crate::geometry::param::Shell;
use crate::geometry::{acos_poly, horizon_cosine, safe_sqrt};
use std::f64::consts::PI;

/// Scattering angle of texel `i` of a γ half of `n` texels: `γ = π x²`.
#[inline]
pub fn gamma_of(i: usize, n: usize) -> f64 {
    let x = Grid4::unit(i, n);
    PI * x * x
}

/// Rotation about the sun of texel `i` of `n`.
#[inline]
pub fn psi_of(i: usize, n: usize) -> f64 {
    PI * Grid4::unit(i, n)
}

/// `(μ, ν)` of the view at scattering angle γ and rotation ψ, sun at μs.
#[inline]
pub fn view_from(gamma: f64, psi: f64, mu_s: f64) -> (f64, f64) {
    let sin_s = safe_sqrt(1.0 - mu_s * mu_s);
    let (sg, cg) = gamma.sin_cos();
    let mu = (cg * mu_s + sg * psi.cos() * sin_s).clamp(-1.0, 1.0);
    (mu, cg)
}

/// The view of a radiance-table texel: `(μ, ν)` of the direction it holds, moved onto the
/// horizon (at the same azimuth about the zenith) when it lies on the other side of it from
/// its half. `ground` is the half.
#[inline]
pub fn radiance_cell(
    shell: &Shell,
    r: f64,
    gamma: f64,
    psi: f64,
    mu_s: f64,
    ground: bool,
) -> (f64, f64) {
    let (mu, nu) = view_from(gamma, psi, mu_s);
    let mu_h = horizon_cosine(r, shell.bottom_radius);
    let wrong_side = if ground { mu > mu_h } else { mu < mu_h };
    if !wrong_side {
        return (mu, nu);
    }
    // Same azimuth φ about the zenith: ν = μ μs + sin θ sin θs cos φ.
    let sin_s = safe_sqrt(1.0 - mu_s * mu_s);
    let sin_v = safe_sqrt(1.0 - mu * mu);
    let cos_phi = if sin_s * sin_v > 1e-9 {
        ((nu - mu * mu_s) / (sin_s * sin_v)).clamp(-1.0, 1.0)
    } else {
        1.0
    };
    let nu_h = mu_h * mu_s + safe_sqrt(1.0 - mu_h * mu_h) * sin_s * cos_phi;
    (mu_h, nu_h.clamp(-1.0, 1.0))
}

/// Unit table coordinates of the view (μ, ν) at (r, μs) in a sun-centred table. The tables
/// are linear (never [`Table4::into_log`]), so the ray length is not needed.
#[inline]
pub fn lookup(shell: &Shell, r: f64, mu: f64, ground: bool, mu_s: f64, nu: f64) -> Lookup {
    AngleToSun::new(nu).lookup(shell, r, mu, ground, mu_s)
}

/// The parts of a sun-centred lookup fixed by ν alone: along a straight ray the angle between
/// the view and the sun does not change, so a gather along it takes them once.
#[derive(Clone, Copy, Debug)]
pub struct AngleToSun {
    nu: f64,
    sin_g: f64,
    x_mu: f64,
}

impl AngleToSun {
    #[inline]
    pub fn new(nu: f64) -> AngleToSun {
        let nu = nu.clamp(-1.0, 1.0);
        let gamma = acos_poly(nu);
        AngleToSun {
            nu,
            sin_g: safe_sqrt(1.0 - nu * nu),
            x_mu: (gamma / PI).sqrt(),
        }
    }

    /// [`lookup`] at this ν.
    #[inline]
    pub fn lookup(&self, shell: &Shell, r: f64, mu: f64, ground: bool, mu_s: f64) -> Lookup {
        let r = r.clamp(shell.bottom_radius, shell.top_radius);
        let sin_s = safe_sqrt(1.0 - mu_s * mu_s);
        let denom = self.sin_g * sin_s;
        let cos_psi = if denom > 1e-9 {
            ((mu - self.nu * mu_s) / denom).clamp(-1.0, 1.0)
        } else {
            1.0
        };
        Lookup {
            x_r: shell.unit_from_r(r),
            x_mu: self.x_mu,
            x_mu_even: self.x_mu,
            ground,
            x_mu_s: shell.units_from_mu_s(mu_s),
            x_nu: acos_poly(cos_psi) / PI,
            length: 1.0,
        }
    }
}

/// Samples a sun-centred density table at a view.
#[inline]
pub fn sample(
    t: &Table4,
    shell: &Shell,
    r: f64,
    mu: f64,
    ground: bool,
    mu_s: f64,
    nu: f64,
) -> glam::Vec4 {
    debug_assert!(!t.log, "sun-centred tables are linear");
    lookup(shell, r, mu, ground, mu_s, nu).sample(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shell() -> Shell {
        Shell::new(6_360_000.0, 6_420_000.0, -0.2)
    }

    #[test]
    fn texel_directions_round_trip_through_the_lookup() {
        let s = shell();
        let r = 6_361_000.0;
        let n = 16;
        for imu_s in [0.0, 0.3, 0.77, 0.999] {
            for ig in 0..n {
                for ip in 0..8 {
                    let (gamma, psi) = (gamma_of(ig, n), psi_of(ip, 8));
                    let (mu, nu) = view_from(gamma, psi, imu_s);
                    let at = lookup(&s, r, mu, false, imu_s, nu);
                    assert!((at.x_mu - Grid4::unit(ig, n)).abs() < 1e-6, "γ {gamma}");
                    // ψ is undefined at the sun, the antisun and with the sun at the zenith.
                    if gamma > 1e-3 && gamma < PI - 1e-3 && imu_s < 0.99 {
                        let want = Grid4::unit(ip, 8);
                        assert!((at.x_nu - want).abs() < 1e-5, "ψ {} vs {want}", at.x_nu);
                    }
                }
            }
        }
    }

    #[test]
    fn texels_across_the_horizon_hold_the_horizon_ray() {
        let s = shell();
        let r = 6_361_000.0;
        let mu_h = horizon_cosine(r, s.bottom_radius);
        // γ = 100°, ψ = π with the sun at 40°: a view 60° below the horizon.
        let mu_s = 40f64.to_radians().cos();
        let (mu, _) = view_from(100f64.to_radians(), PI, mu_s);
        assert!(mu < mu_h);
        let (mu_sky, nu_sky) = radiance_cell(&s, r, 100f64.to_radians(), PI, mu_s, false);
        assert_eq!(mu_sky, mu_h);
        assert!((-1.0..=1.0).contains(&nu_sky));
        let (mu_gr, _) = radiance_cell(&s, r, 100f64.to_radians(), PI, mu_s, true);
        assert_eq!(mu_gr, mu);
    }
}
