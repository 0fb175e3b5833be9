//! Scattering of one order gathered along the rays of the order grid from its density,
//! `L^(n)(x, ω) = ∫ T(x→y) J^(n)(y, ω) dy` ([`scattering`]), and the sun's coordinates at the
//! rays' points kept from one order to the next ([`GatherParts`]).

use super::OrderContext;
use crate::geometry::{mu_at, radius_at};
use crate::lut::coords::{Lookup, SunLanes, mu_s_cells};
use crate::lut::medium::{GroupCoefficients, segment_centroid, transmittance_of};
use crate::lut::segments::{Segment, segment_weights, segments};
use crate::lut::single::ray_length;
use crate::lut::table::{Grid4, RayPart, Slice, SunPart, Table4};
use glam::Vec4;
use rayon::prelude::*;

/// Segment weights handed to the segments' ends (`segs.len() + 1` of them) for a source
/// linear along each segment: segment i gives `(1 − f_i)` of its weight to its start and
/// `f_i` to its end, `f_i` where its weight lies ([`segment_centroid`]). Read at its
/// middle, a segment of several mean free paths in a thick layer stands for light that
/// comes from its first one.
fn to_segment_ends(g: &GroupCoefficients, segs: &[Segment], w: &[Vec4]) -> Vec<Vec4> {
    let mut ends = vec![Vec4::ZERO; segs.len() + 1];
    for (i, (w, s)) in w.iter().zip(segs).enumerate() {
        let tau = g.optical_depth(s.columns);
        let f = segment_centroid(tau, transmittance_of(tau));
        ends[i] += *w * (Vec4::ONE - f);
        ends[i + 1] += *w * f;
    }
    ends
}

/// Scattering of order n: `L^(n)(x, ω) = ∫ T(x→y) J^(n)(y, ω) dy` on the coarse grid, from
/// the density per unit scattering coefficient `S = J / β_s`:
/// `∫ T β_s S dy ≈ Σ_k w_k (β_R N_R,k + β_M N_M,k) S(y_k)`, N the segment's column
/// densities and w its transmittance weight. The altitude structure of β_s is then exact
/// within each segment (where the Rayleigh–Mie mix is locally constant), and only the
/// smooth S is interpolated between r texels: J itself, interpolated linearly between
/// texels 250 m and 1 km high in a 1.2 km Mie layer, stood for an exponential by its chord.
/// Measured against Rayleigh and Mie kept apart (two tables): the same errors to ±0.1 %,
/// 12 % more build time.
///
/// Each group of `parts` (its coefficients and its density) gets its own table; the rays,
/// their segments and every segment's table coordinates are made once for all of them.
pub fn scattering(
    ctx: &OrderContext,
    parts: &[(&GroupCoefficients, &Table4)],
    kept: &mut GatherParts,
) -> Vec<Table4> {
    let grid = ctx.grid;
    let shell = ctx.shell;
    let row_len = grid.row_len();
    let ng = parts.len();
    let mu_s_cells = mu_s_cells(shell, &grid);
    // The densities' grid: the order's, or a coarser one of the same axes (the later
    // orders' density, [`super::orders`]).
    let dgrid = parts.first().map_or(grid, |(_, d)| d.grid);
    let sun_map = shell.sun_map4(dgrid.sun_axis);
    // The sun parts of an earlier order on the same grids and segments, or room for this
    // order's when they fit [`GatherParts::MAX_BYTES`].
    let key = (grid, dgrid, ctx.steps, ctx.linear_source);
    let reuse = kept.key == Some(key);
    let chunks = row_len.div_ceil(4);
    let points_per_row = ctx.steps + usize::from(ctx.linear_source);
    let keep = !reuse
        && grid.r * grid.mu * points_per_row * chunks * std::mem::size_of::<[SunPart; 4]>()
            <= GatherParts::MAX_BYTES;
    let mut rows_kept = if reuse {
        std::mem::take(&mut kept.rows)
    } else {
        vec![Vec::new(); grid.r * grid.mu]
    };
    // `[row][group][μs, ν]`, split into one table per group at the end.
    let mut all = vec![Vec4::ZERO; grid.cells() * ng];
    all.par_chunks_mut(row_len * ng)
        .zip(rows_kept.par_iter_mut())
        .enumerate()
        .for_each_init(
            || {
                (
                    Vec::<Segment>::new(),
                    vec![Vec::<Vec4>::new(); ng],
                    Vec::<(RayPart, f64, f64, f64)>::new(),
                    Vec::<SunLanes>::new(),
                    vec![Slice::default(); ng],
                )
            },
            |(segs, weights, points, suns, slices), (row, (out, row_kept))| {
                let ir = row / grid.mu;
                let imu = row % grid.mu;
                let (r, mu, ground) = ctx.rays.at(ir, imu);
                let d = ray_length(shell, r, mu, ground);
                segments(ctx.media, r, mu, d, ctx.steps, segs);
                for ((g, _), w) in parts.iter().zip(weights.iter_mut()) {
                    segment_weights(g, segs, w);
                    // Each segment's weight times its scattering column, β_R N_R + β_M N_M.
                    for (w, s) in w.iter_mut().zip(segs.iter()) {
                        *w *= g.rayleigh_scattering * s.columns.x + g.mie_scattering * s.columns.y;
                    }
                    if ctx.linear_source {
                        *w = to_segment_ends(g, segs, w);
                    }
                }
                // The points the density is read at — the segments' ends or middles — with their
                // (r, μ), fixed for the row: mapped once. (A segment's middle is where
                // `Segment::between` put it, by the same two formulas.)
                points.clear();
                let at = |dk: f64| {
                    let rk = radius_at(r, mu, dk);
                    let muk = mu_at(r, mu, dk, rk);
                    let p = Lookup::new(shell, rk, muk, ground, 1.0, 0.0);
                    (p.ray_part(&dgrid), dk, rk, muk)
                };
                if ctx.linear_source {
                    points.push(at(0.0));
                    points.extend(segs.iter().map(|s| at(s.d_mid + 0.5 * s.ds)));
                } else {
                    points.extend(segs.iter().map(|s| at(s.d_mid)));
                }
                // The row's (μs, ν) cells four at a time: the same suns at every point of the ray.
                suns.clear();
                suns.extend(SunLanes::of_row(&grid, &mu_s_cells, mu));
                // Point by point: each group's density is interpolated in (r, μ) once, into
                // its (μs, ν) slice at the point, and every cell of the row reads the slice.
                // Each cell still sums its points in order.
                let reread = reuse && row_kept.len() == points.len() * chunks;
                if !reread {
                    row_kept.clear();
                }
                for (si, (ray, dk, rk, muk)) in points.iter().enumerate() {
                    for ((_, density), slice) in parts.iter().zip(slices.iter_mut()) {
                        density.ray_slice(ray, slice);
                    }
                    let at = SunLanes::point(r, *dk, *rk, *muk);
                    for (lanes, chunk) in suns.iter().zip(0..) {
                        // Every group's density is on one grid: one sun part for all.
                        let parts4 = if reread {
                            row_kept[si * chunks + chunk]
                        } else {
                            let (x_mu_s, x_nu) = lanes.at(&sun_map, at);
                            let p = dgrid.sun_parts4(x_mu_s, x_nu);
                            if keep || reuse {
                                row_kept.push(p);
                            }
                            p
                        };
                        // Group by group: each cell's sum still takes the points in order.
                        for ((slice, w), out) in slices
                            .iter()
                            .zip(weights.iter())
                            .zip(out.chunks_exact_mut(row_len))
                        {
                            let w = w[si];
                            for (o, sun) in
                                out[4 * chunk..].iter_mut().zip(&parts4).take(lanes.live)
                            {
                                *o += w * slice.sample(sun);
                            }
                        }
                    }
                }
            },
        );
    if reuse || keep {
        kept.key = Some(key);
        kept.rows = rows_kept;
    }
    Table4::split_groups(grid, &all, ng)
        .into_iter()
        .map(|t| t.with_geometric_mu_s(ctx.geometric_mu_s))
        .collect()
}

/// The sun parts of a gathering's every (row, point, cell), kept for the next order on the
/// same grids and segments: its points, and so the sun's coordinates at them, are the same
/// ([`scattering`]; the later orders of a thin sky read three or four times what they made
/// once).
#[derive(Default)]
pub struct GatherParts {
    /// The order grid, the density's grid, the segments per ray and whether the points are
    /// the segments' ends.
    key: Option<(Grid4, Grid4, usize, bool)>,
    /// Per (r, μ) row: `[point][chunk of four cells]`.
    rows: Vec<Vec<[SunPart; 4]>>,
}

impl GatherParts {
    /// The most a set keeps: 20 MB for a `balanced` thin sky's later orders; larger grids
    /// (`high`, a haze's doubled altitude rows) make their parts again.
    pub const MAX_BYTES: usize = 32 << 20;
}
