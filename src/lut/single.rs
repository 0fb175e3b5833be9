//! Single scattering (order 1), Rayleigh and Mie kept apart so the phase functions can be
//! applied per view at lookup time (Bruneton 2017, "Single scattering"):
//!
//! `S_j(r, μ, μs, ν) = E_sun · βs_j · ∫₀^d T(x→y) d_j(y) T(y→sun) dy`,
//! radiance `L^(1) = S_R · p_R(ν) + S_M · p_M(ν)`.

use super::coords::{SunLanes, cell_mu, cell_r};
use super::medium::{GroupCoefficients, Media};
use super::segments::{Segment, segment_weights, segments};
use super::table::{Grid4, Table4};
use super::transmittance::SunTransmittance;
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

/// Computes single scattering over `grid`, `steps` segments per ray.
pub fn build(
    shell: &Shell,
    media: &Media,
    g: &GroupCoefficients,
    sun: &SunTransmittance,
    grid: Grid4,
    steps: usize,
) -> SingleScattering {
    let mut v = build_groups(shell, media, &[(g, sun)], grid, steps);
    v.pop().unwrap_or_else(SingleScattering::none)
}

/// [`build`] for several channel groups at once: the rays, their segments and the sun's
/// zenith cosine at each segment are the same for every group, so they are made once. Each
/// group's sums run in the same order as [`build`]'s, so its texels are the same to the bit.
pub fn build_groups(
    shell: &Shell,
    media: &Media,
    groups: &[(&GroupCoefficients, &SunTransmittance)],
    grid: Grid4,
    steps: usize,
) -> Vec<SingleScattering> {
    let want_r = media.rayleigh.is_some();
    let want_m = media.mie.is_some();
    if !want_r && !want_m {
        return groups.iter().map(|_| SingleScattering::none()).collect();
    }
    let ng = groups.len();
    let row_len = grid.row_len();
    if want_m {
        super::medium::count_mie_work(grid.cells() * ng);
    }
    let mu_s_cells = super::coords::mu_s_cells(shell, &grid);
    // The tables `[group][Rayleigh, Mie]`, a medium's absent; each (r, μ) row's part of
    // every table, for the task of that row to write.
    let mut tables: Vec<Option<Table4>> = (0..2 * ng)
        .map(|j| [want_r, want_m][j % 2].then(|| Table4::zeros_parallel(grid)))
        .collect();
    let mut row_parts: Vec<Vec<Option<&mut [Vec4]>>> = (0..grid.r * grid.mu)
        .map(|_| Vec::with_capacity(2 * ng))
        .collect();
    for t in tables.iter_mut() {
        match t {
            Some(t) => {
                for (part, chunk) in row_parts.iter_mut().zip(t.data.chunks_mut(row_len)) {
                    part.push(Some(chunk));
                }
            }
            None => row_parts.iter_mut().for_each(|part| part.push(None)),
        }
    }
    // One (r, μ) row per task: the segments of that ray serve every (μs, ν) cell.
    row_parts.into_par_iter().enumerate().for_each_init(
        || {
            (
                Vec::<Segment>::new(),
                vec![Vec::<Vec4>::new(); ng],
                vec![Vec::<[Vec4; 2]>::new(); ng],
                Vec::new(),
                Vec::new(),
                Vec::new(),
            )
        },
        |(segs, weights, columns, points, cells, lit), (row, mut out)| {
            let ir = row / grid.mu;
            let imu = row % grid.mu;
            let r = cell_r(shell, &grid, ir);
            let (mu, ground) = cell_mu(shell, &grid, r, imu);
            let d = ray_length(shell, r, mu, ground);
            segments(media, r, mu, d, steps, segs);
            for (k, (g, _)) in groups.iter().enumerate() {
                segment_weights(g, segs, &mut weights[k]);
                // Each segment's weight times its Rayleigh and Mie columns.
                columns[k].clear();
                columns[k].extend(
                    weights[k]
                        .iter()
                        .zip(segs.iter())
                        .map(|(w, s)| [*w * s.columns.x, *w * s.columns.y]),
                );
            }
            // Each segment's middle and the sun there, for four suns at a time: the
            // geometry is the same for every group (their tables have one size).
            let sun0 = groups[0].1;
            points.clear();
            points.extend(segs.iter().map(|s| {
                (
                    SunLanes::point(r, s.d_mid, s.r_mid, s.mu_mid),
                    sun0.at_radius4(s.r_mid),
                )
            }));
            cells.clear();
            cells.extend(SunLanes::of_row(&grid, &mu_s_cells, mu));
            for (chunk, lanes) in cells.iter().enumerate() {
                // The four suns' places at every point where any of them is up, the same
                // for every group; then group by group, each cell's sums in registers,
                // the points in order.
                lit.clear();
                lit.extend(points.iter().enumerate().filter_map(|(si, (p, sun_y))| {
                    let probes = sun_y.probes(lanes.mu_s_at(*p));
                    probes
                        .visible
                        .cmpgt(Vec4::ZERO)
                        .any()
                        .then_some((si, probes))
                }));
                for ((k, (g, sun)), parts) in groups.iter().enumerate().zip(out.chunks_exact_mut(2))
                {
                    let mut sums = [[Vec4::ZERO; 2]; 4];
                    for (si, probes) in lit.iter() {
                        let [w_r, w_m] = columns[k][*si];
                        // Every lane: a set sun's lane, or one past the row's last cell,
                        // reads a texel of the table (its taps are clamped to it) times 0
                        // or into a sum that is not stored.
                        let t_sun = sun.at_probes4(&points[*si].1, probes);
                        for ([sum_r, sum_m], t) in sums.iter_mut().zip(t_sun) {
                            *sum_r += w_r * t;
                            *sum_m += w_m * t;
                        }
                    }
                    let [out_r, out_m] = parts else { continue };
                    for (l, [sum_r, sum_m]) in sums.iter().enumerate().take(lanes.live) {
                        let cell = 4 * chunk + l;
                        if let Some(o) = out_r {
                            o[cell] = *sum_r * g.rayleigh_scattering * g.solar_irradiance;
                        }
                        if let Some(o) = out_m {
                            o[cell] = *sum_m * g.mie_scattering * g.solar_irradiance;
                        }
                    }
                }
            }
        },
    );
    let mut tables = tables.into_iter();
    (0..ng)
        .map(|_| SingleScattering {
            rayleigh: tables.next().flatten(),
            mie: tables.next().flatten(),
        })
        .collect()
}
