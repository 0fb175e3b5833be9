//! Texel centres of the 4-D scattering grids in physical coordinates, and back.

use super::table::{Grid4, Table4};
use crate::geometry::param::{Shell, nu_from_unit, unit_from_nu};
use crate::geometry::safe_sqrt;
use glam::Vec4;

/// Radius of row `ir`.
#[inline]
pub fn cell_r(shell: &Shell, grid: &Grid4, ir: usize) -> f64 {
    shell.r_from_unit(Grid4::unit(ir, grid.r))
}

/// View cosine of μ texel `imu` at radius r, and whether that ray hits the ground.
#[inline]
pub fn cell_mu(shell: &Shell, grid: &Grid4, r: f64, imu: usize) -> (f64, bool) {
    let half = grid.half_mu();
    if imu < half {
        (shell.mu_ground_from_unit(r, Grid4::unit(imu, half)), true)
    } else {
        (
            shell.mu_sky_from_unit(r, Grid4::unit(imu - half, half)),
            false,
        )
    }
}

#[inline]
pub fn cell_mu_s(shell: &Shell, grid: &Grid4, imu_s: usize) -> f64 {
    shell.mu_s_from_unit(Grid4::unit(imu_s, grid.mu_s))
}

/// ν of texel `inu`, clamped to the values μ and μs allow:
/// `ν ∈ [μ μs − sqrt((1−μ²)(1−μs²)), μ μs + sqrt((1−μ²)(1−μs²))]`.
#[inline]
pub fn cell_nu(grid: &Grid4, inu: usize, mu: f64, mu_s: f64) -> f64 {
    let nu = nu_from_unit(Grid4::unit(inu, grid.nu));
    clamp_nu(nu, mu, mu_s)
}

#[inline]
pub fn clamp_nu(nu: f64, mu: f64, mu_s: f64) -> f64 {
    let s = safe_sqrt((1.0 - mu * mu) * (1.0 - mu_s * mu_s));
    nu.clamp(mu * mu_s - s, mu * mu_s + s)
}

/// Unit coordinates of a point of the 4-D domain.
#[derive(Clone, Copy, Debug)]
pub struct Lookup {
    pub x_r: f64,
    pub x_mu: f64,
    pub ground: bool,
    pub x_mu_s: f64,
    pub x_nu: f64,
}

impl Lookup {
    #[inline]
    pub fn new(shell: &Shell, r: f64, mu: f64, ground: bool, mu_s: f64, nu: f64) -> Lookup {
        let r = r.clamp(shell.bottom_radius, shell.top_radius);
        Lookup {
            x_r: shell.unit_from_r(r),
            x_mu: if ground {
                shell.unit_from_mu_ground(r, mu)
            } else {
                shell.unit_from_mu_sky(r, mu)
            },
            ground,
            x_mu_s: shell.unit_from_mu_s(mu_s),
            x_nu: unit_from_nu(nu),
        }
    }

    #[inline]
    pub fn sample(&self, t: &Table4) -> Vec4 {
        t.sample(self.x_r, self.x_mu, self.ground, self.x_mu_s, self.x_nu)
    }
}
