//! The forward lobe of a hazy sky's multiple scattering, kept on a sun-centred grid.
//!
//! A forward-peaked Mie phase function gives the light scattered twice or more a lobe around
//! the sun, which the (r, μ, μs, ν) grid cannot hold ([`super::sunframe`] says why), while a
//! sun-centred grid cannot hold the horizon. Where the plan keeps the lobe (vertical Mie
//! optical depth × g above [`LOBE_MIN`]), the Mie part of each order's density is split by
//! where its light comes from, with a weight `w(γ')` that falls smoothly from 1 at the sun to
//! 0 at [`CONE_DEG`] from it ([`weight`]):
//!
//! - `J_smooth = β_R ∮ p_R L dω' + β_M ∮ (1 − w) p_M L dω'` on the Bruneton grid, which
//!   resolves the horizon (the bright band of the sky there, the ground below it);
//! - `J_lobe = β_M ∮ w p_M L dω'` on the sun-centred grid, which resolves the sun (the
//!   aureole, folded once more by the phase function into a lobe).
//!
//! Both use the same normalised phase weights, so `J_smooth + J_lobe` is the density of the
//! unsplit integral, and every order is still counted once. Each part is integrated along
//! rays on its own grid and stored as the smooth part is: the density per unit Mie
//! scattering coefficient, `S_lobe = J_lobe / β_M`, weighed in each segment by its exact Mie
//! column; the radiance per unit opacity of its ray, `L / (1 − T)`
//! ([`super::multiple::Opacity`]). Its final radiance is gathered along each view from
//! `Σ S_lobe`.
//!
//! Stored otherwise (J_lobe itself, interpolated between altitude rows as a chord of the
//! haze's exponential; L per unit ray length, a chord of a saturated ray's 1/d) each order
//! made light: a τ = 5 haze over a white ground sent up 1.82 times the light it received
//! (docs/accuracy.md, "Energy").
//!
//! A hard cone makes a ring at its edge that neither grid holds; the smooth weight over 120°
//! was the best of the splits measured (docs/accuracy.md, design).

use super::coords::mu_s_cells;
use super::medium::{GroupCoefficients, Media};
use super::multiple::{Opacity, OrderContext};
use super::segments::{Segment, segment_weights, segments};
use super::single::ray_length;
use super::sunframe;
use super::table::{Corners, Grid4, Table4};
use super::transmittance::ColumnTable;
use crate::geometry::param::Shell;
use crate::geometry::{Ray, acos_poly, mu_s_at};
use glam::Vec4;
use rayon::prelude::*;

/// Angle from the sun, degrees, beyond which no incident light goes to the lobe.
pub const CONE_DEG: f64 = 120.0;

/// Share of the light arriving from a direction at cos γ' = `nu` from the sun that goes to
/// the lobe: `smoothstep(1 − γ'/CONE_DEG)`.
#[inline]
pub fn weight(nu: f64) -> f32 {
    let t = (1.0 - acos_poly(nu.clamp(-1.0, 1.0)) / CONE_DEG.to_radians()).clamp(0.0, 1.0);
    (t * t * (3.0 - 2.0 * t)) as f32
}

/// Vertical Mie optical depth × g from which the lobe gets its own grid. Earth's clear sky
/// (0.004) stays on the Bruneton grid alone; `earth-hazy` (≈ 0.75) and a ×50 Mie layer
/// (≈ 0.19) do not.
pub const LOBE_MIN: f64 = 0.05;

/// Strength above which the lobe is optically thick: its altitude rows then need the full
/// set's refinement even in a scene (`build::scene`).
pub const LOBE_THICK: f64 = 1.0;

/// The lobe's strength for a channel group: the largest vertical Mie scattering optical depth
/// from the ground times g.
pub fn strength(shell: &Shell, media: &Media, g: &GroupCoefficients, columns: &ColumnTable) -> f64 {
    if media.mie.is_none() {
        return 0.0;
    }
    of_column(media, g, columns.to_top(shell.bottom_radius, 1.0).y)
}

/// `τ_Mie · g` of a group whose vertical Mie column (ground to top, metres) is `column`.
fn of_column(media: &Media, g: &GroupCoefficients, column: f32) -> f64 {
    (g.mie_scattering * column).max_element() as f64 * media.mie_g.max(0.0)
}

/// The strongest channel group's lobe strength ([`strength`]) from the atmosphere alone: the
/// vertical Mie column integrated straight up in 256 segments (exact for an exponential
/// layer, each end evaluated once), so that a plan can be decided before any table is built.
pub fn strength_of(a: &crate::atmosphere::Atmosphere) -> f64 {
    let media = Media::new(a);
    if media.mie.is_none() {
        return 0.0;
    }
    let column = media.vertical_columns(a).y;
    GroupCoefficients::groups(a)
        .iter()
        .map(|g| of_column(&media, g, column as f32))
        .fold(0.0, f64::max)
}

/// The largest vertical optical depth over the channels of `a`, from the atmosphere alone
/// ([`Media::vertical_columns`]).
pub fn vertical_optical_depth_of(a: &crate::atmosphere::Atmosphere) -> f64 {
    let column = Media::new(a).vertical_columns(a).as_vec4();
    GroupCoefficients::groups(a)
        .iter()
        .map(|g| g.optical_depth(column).max_element() as f64)
        .fold(0.0, f64::max)
}

/// Segments per view when the lobe is gathered at render time: half the order loop's (at
/// least 12). The lobe's density is smooth along a ray: half the segments cost no accuracy
/// and halve a hazy map's bake from space (docs/accuracy.md, design).
pub fn gather_steps(multiple_steps: usize) -> usize {
    (multiple_steps / 2).max(12)
}

/// The sun-centred grid of the lobe: the multiple-scattering grid's altitudes and sun angles,
/// `gamma` scattering-angle texels per horizon half and `psi` rotations about the sun.
pub fn grid(multiple: Grid4, (gamma, psi): (usize, usize)) -> Grid4 {
    Grid4 {
        r: multiple.r,
        mu: 2 * gamma,
        mu_s: multiple.mu_s,
        nu: psi,
        sun_axis: multiple.sun_axis,
    }
}

/// One channel group's part in [`scattering`]: its coefficients, its order's lobe density
/// and the opacity its radiance is stored per unit of.
pub type GroupLobe<'a> = (&'a GroupCoefficients, &'a Table4, &'a Opacity<'a>);

/// Scattering of the lobe: `L(x, ω) = ∫ T(x→y) J_lobe(y, ω) dy` for every texel of the
/// sun-centred grid (each its own ray), stored per unit opacity of the ray ([`Opacity`]),
/// one table per group of `parts`. The groups share each ray's segments, the segments'
/// places on the grid and the ray's columns; each group's sums are what it would get alone.
pub fn scattering(
    shell: &Shell,
    media: &Media,
    grid: Grid4,
    steps: usize,
    parts: &[GroupLobe],
) -> Vec<Table4> {
    let half = grid.half_mu();
    let mu_s_cells = mu_s_cells(shell, &grid);
    let ng = parts.len();
    let row_len = grid.row_len();
    // `[row][group][μs, ψ]`, split into one table per group at the end.
    let mut all = vec![Vec4::ZERO; grid.cells() * ng];
    all.par_chunks_mut(row_len * ng).enumerate().for_each_init(
        || {
            (
                Vec::<Segment>::new(),
                Vec::<Vec4>::new(),
                Vec::<Corners>::new(),
            )
        },
        |(segs, weights, at), (row, out)| {
            let ir = row / grid.mu;
            let ig = row % grid.mu;
            let ground = ig < half;
            let gamma = sunframe::gamma_of(ig % half, half);
            let r = super::coords::cell_r(shell, &grid, ir);
            for (imu_s, &mu_s) in mu_s_cells.iter().enumerate() {
                for ipsi in 0..grid.nu {
                    let psi = sunframe::psi_of(ipsi, grid.nu);
                    let (mu, nu) = sunframe::radiance_cell(shell, r, gamma, psi, mu_s, ground);
                    let ray = Ray {
                        r,
                        mu,
                        mu_s,
                        nu,
                        ground,
                    };
                    let d = ray_length(shell, r, mu, ground);
                    segments(media, r, mu, d, steps, segs);
                    lookups(shell, &grid, &ray, segs, at);
                    let cell = imu_s * grid.nu + ipsi;
                    let mut cols = None;
                    for (k, &(g, density, opacity)) in parts.iter().enumerate() {
                        segment_weights(g, segs, weights);
                        let l = gather_at(density, g.mie_scattering, at, segs, weights);
                        let c = *cols.get_or_insert_with(|| opacity.columns_of(r, mu, ground));
                        out[k * row_len + cell] = l / opacity.of(c);
                    }
                }
            }
        },
    );
    Table4::split_groups(grid, &all, ng)
}

/// [`scattering`] of one order on the order loop's lobe grid and segments: one table per
/// part, none where the class keeps no lobe grid (or no part brought a lobe density).
pub fn of_order(ctx: &OrderContext, parts: &[GroupLobe]) -> Vec<Table4> {
    match ctx.lobe {
        Some(grid) if !parts.is_empty() => {
            scattering(ctx.shell, ctx.media, grid, ctx.lobe_steps, parts)
                .into_iter()
                .map(|t| t.with_geometric_mu_s(ctx.geometric_mu_s))
                .collect()
        }
        _ => Vec::new(),
    }
}

/// Scratch space of [`gather`]: the segments of a ray and their weights.
pub type Scratch = (Vec<Segment>, Vec<Vec4>);

/// `∫ T(x→y) β_M(y) S(y, ω) dy` along `ray`, S a sun-centred density table per unit Mie
/// scattering coefficient, over `steps` segments.
pub fn gather(
    shell: &Shell,
    media: &Media,
    g: &GroupCoefficients,
    density: &Table4,
    ray: &Ray,
    steps: usize,
    (segs, weights): &mut Scratch,
) -> Vec4 {
    let d = ray_length(shell, ray.r, ray.mu, ray.ground);
    segments(media, ray.r, ray.mu, d, steps, segs);
    segment_weights(g, segs, weights);
    gather_segments(shell, density, g.mie_scattering, ray, segs, weights)
}

/// [`gather`] over segments and weights already cut for the ray.
#[inline]
pub fn gather_segments(
    shell: &Shell,
    density: &Table4,
    mie_scattering: Vec4,
    ray: &Ray,
    segs: &[Segment],
    weights: &[Vec4],
) -> Vec4 {
    let mut at = Vec::with_capacity(segs.len());
    lookups(shell, &density.grid, ray, segs, &mut at);
    gather_at(density, mie_scattering, &at, segs, weights)
}

/// Where each segment of `ray` falls on a sun-centred `grid` (into `out`): the same for every
/// channel group's table of one set, so made once per ray.
pub fn lookups(shell: &Shell, grid: &Grid4, ray: &Ray, segs: &[Segment], out: &mut Vec<Corners>) {
    let Ray {
        r,
        mu_s,
        nu,
        ground,
        ..
    } = *ray;
    let to_sun = sunframe::AngleToSun::new(nu);
    out.clear();
    out.extend(segs.iter().map(|s| {
        let mu_s_y = mu_s_at(r, mu_s, nu, s.d_mid, s.r_mid);
        to_sun
            .lookup(shell, s.r_mid, s.mu_mid, ground, mu_s_y)
            .corners(grid)
    }));
}

/// The grid of a set's lobe tables, if any group has one (they share it).
pub fn grid_of<'a>(mut tables: impl Iterator<Item = Option<&'a Table4>>) -> Option<Grid4> {
    tables.find_map(|t| t.map(|t| t.grid))
}

/// [`gather_segments`] at the segments' [`lookups`]: `Σ_k w_k β_M N_M,k S(y_k)`, N_M the
/// segment's Mie column and w its transmittance weight ([`segment_weights`]).
#[inline]
pub fn gather_at(
    density: &Table4,
    mie_scattering: Vec4,
    at: &[Corners],
    segs: &[Segment],
    weights: &[Vec4],
) -> Vec4 {
    debug_assert!(!density.log, "sun-centred tables are linear");
    let mut sum = Vec4::ZERO;
    for ((s, w), at) in segs.iter().zip(weights).zip(at) {
        sum += *w * density.sample_at(at) * s.columns.y;
    }
    sum * mie_scattering
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::atmosphere::{Atmosphere, preset};

    /// The plan's strength (from the atmosphere alone) is the build's (from the column table)
    /// to within the table's interpolation, so both sides of [`LOBE_THICK`] agree.
    #[test]
    fn the_plans_strength_is_the_column_tables() {
        for name in ["earth", "earth-hazy", "earth-rgb"] {
            let a = Atmosphere::new(&preset(name).expect("preset")).expect("valid");
            let media = Media::new(&a);
            let shell = Shell::new(a.bottom_radius, a.top_radius, -0.2);
            let columns = ColumnTable::build(shell, &media, 64, 16, 64);
            let from_table = GroupCoefficients::groups(&a)
                .iter()
                .map(|g| strength(&shell, &media, g, &columns))
                .fold(0.0, f64::max);
            let plan = strength_of(&a);
            assert!(plan > 0.0);
            assert!(
                (plan / from_table - 1.0).abs() < 1e-3,
                "{name}: plan {plan} table {from_table}"
            );
        }
    }
}
