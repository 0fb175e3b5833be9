//! Single scattering (order 1), Rayleigh and Mie kept apart so the phase functions can be
//! applied per view at lookup time (Bruneton 2017, "Single scattering"):
//!
//! `S_j(r, μ, μs, ν) = E_sun · βs_j · ∫₀^d T(x→y) d_j(y) T(y→sun) dy`,
//! radiance `L^(1) = S_R · p_R(ν) + S_M · p_M(ν)`.

use super::coords::{cell_mu, cell_mu_s, cell_nu, cell_r};
use super::medium::{GroupCoefficients, Media};
use super::segments::{Segment, segment_weights, segments};
use super::table::{Grid4, Table4};
use super::transmittance::SunTransmittance;
use crate::geometry::mu_s_at;
use crate::geometry::param::Shell;
use glam::Vec4;
use rayon::prelude::*;

/// Single-scattering tables of one channel group; a table is `None` when its medium is absent.
#[derive(Clone, Debug)]
pub struct SingleScattering {
    pub rayleigh: Option<Table4>,
    pub mie: Option<Table4>,
}

impl SingleScattering {
    /// No tables: a set whose single scattering lives elsewhere (a scene's sky view) or
    /// nowhere (transmittance only).
    pub fn none() -> SingleScattering {
        SingleScattering {
            rayleigh: None,
            mie: None,
        }
    }

    /// The tables in their log form, per unit ray length, for geometric interpolation: in
    /// twilight and toward the horizon the light falls exponentially across a texel.
    pub fn into_log(self, shell: &Shell) -> SingleScattering {
        SingleScattering {
            rayleigh: self
                .rayleigh
                .map(|t| super::coords::into_log_table(shell, t)),
            mie: self.mie.map(|t| super::coords::into_log_table(shell, t)),
        }
    }
}

/// Length of the ray (r, μ) the integrals cover: to the ground or to the top, at least
/// [`super::coords::MIN_RAY_LENGTH`].
#[inline]
pub fn ray_length(shell: &Shell, r: f64, mu: f64, ground: bool) -> f64 {
    super::coords::integrated_length(shell, r, mu, ground)
}

/// The Rayleigh and Mie texels of one (r, μ) row.
type RowPair = (Vec<Vec4>, Vec<Vec4>);

/// Computes single scattering over `grid`, `steps` segments per ray.
pub fn build(
    shell: &Shell,
    media: &Media,
    g: &GroupCoefficients,
    sun: &SunTransmittance,
    grid: Grid4,
    steps: usize,
) -> SingleScattering {
    let want_r = media.rayleigh.is_some();
    let want_m = media.mie.is_some();
    if !want_r && !want_m {
        return SingleScattering {
            rayleigh: None,
            mie: None,
        };
    }
    let row_len = grid.row_len();
    if want_m {
        super::medium::count_mie_work(grid.cells());
    }
    // One (r, μ) row per task: the segments of that ray serve every (μs, ν) cell.
    let rows: Vec<RowPair> = (0..grid.r * grid.mu)
        .into_par_iter()
        .map_init(
            || (Vec::<Segment>::new(), Vec::<Vec4>::new(), Vec::new()),
            |(segs, weights, suns), row| {
                let ir = row / grid.mu;
                let imu = row % grid.mu;
                let r = cell_r(shell, &grid, ir);
                let (mu, ground) = cell_mu(shell, &grid, r, imu);
                let d = ray_length(shell, r, mu, ground);
                segments(media, r, mu, d, steps, segs);
                segment_weights(g, segs, weights);
                suns.clear();
                suns.extend(segs.iter().map(|s| sun.at_radius(s.r_mid)));
                let mut out_r = if want_r {
                    vec![Vec4::ZERO; row_len]
                } else {
                    Vec::new()
                };
                let mut out_m = if want_m {
                    vec![Vec4::ZERO; row_len]
                } else {
                    Vec::new()
                };
                for imu_s in 0..grid.mu_s {
                    let mu_s = cell_mu_s(shell, &grid, imu_s);
                    for inu in 0..grid.nu {
                        let nu = cell_nu(&grid, inu, mu, mu_s);
                        let mut sum_r = Vec4::ZERO;
                        let mut sum_m = Vec4::ZERO;
                        for ((s, w), sun_y) in segs.iter().zip(weights.iter()).zip(suns.iter()) {
                            let mu_s_y = mu_s_at(r, mu_s, nu, s.d_mid, s.r_mid);
                            let t_sun = sun_y.at(mu_s_y);
                            if t_sun == Vec4::ZERO {
                                continue;
                            }
                            let wt = *w * t_sun;
                            sum_r += wt * s.columns.x;
                            sum_m += wt * s.columns.y;
                        }
                        let k = imu_s * grid.nu + inu;
                        if want_r {
                            out_r[k] = sum_r * g.rayleigh_scattering * g.solar_irradiance;
                        }
                        if want_m {
                            out_m[k] = sum_m * g.mie_scattering * g.solar_irradiance;
                        }
                    }
                }
                (out_r, out_m)
            },
        )
        .collect();
    let gather = |pick: fn(&RowPair) -> &Vec<Vec4>| {
        let mut t = Table4::zeros(grid);
        for (chunk, row) in t.data.chunks_mut(row_len).zip(&rows) {
            chunk.copy_from_slice(pick(row));
        }
        t
    };
    SingleScattering {
        rayleigh: want_r.then(|| gather(|r| &r.0)),
        mie: want_m.then(|| gather(|r| &r.1)),
    }
}
