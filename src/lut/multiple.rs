//! Multiple scattering, one order at a time (Bruneton 2017, "Multiple scattering"):
//!
//! - scattering density of order n:
//!   `J^(n)(x, ω) = Σ_j μs_j(x) ∮ p_j(ω·ω') L^(n−1)(x, ω') dω'`, where `L^(n−1)` includes the
//!   light the ground reflects, `T(x→g) · (a/π) · E^(n−2)(g)`, for the directions that hit it;
//! - scattering of order n: `L^(n)(x, ω) = ∫ T(x→y) J^(n)(y, ω) dy`;
//! - ground irradiance of order n: `E^(n)(x) = ∫_{hemisphere} L^(n)(x, ω') cos θ' dω'`.
//!
//! These run on the coarse grid of the quality level: light scattered twice or more has no
//! sharp features (docs/design.md §5, the cost model).

use super::coords::{Lookup, MIN_RAY_LENGTH, Rays, SunLanes, SunRange, mu_s_cells};
pub use super::directions::{Directions, SUBSAMPLES};
use super::medium::{
    Columns, GroupCoefficients, Media, segment_centroid, segment_escape, transmittance_of,
};
use super::segments::{Segment, segment_weights, segments};
use super::single::ray_length;
use super::sunframe;
use super::table::{Corners, Grid4, RayPart, Slice, SunPart, Table2, Table4};
use super::transmittance::{ColumnTable, SunTransmittance};
use crate::atmosphere::{phase_mie, phase_rayleigh};
use crate::geometry::param::Shell;
use crate::geometry::{mu_at, radius_at, safe_sqrt};
pub use density::{Density, GroupOrder, density};
use glam::{Vec3, Vec4};
use rayon::prelude::*;
use std::f64::consts::PI;

mod density;

/// A radiance field of one order, as the density integral reads it.
pub enum Field<'a> {
    /// Order 1: the single-scattering tables, phase functions applied per direction.
    Single {
        rayleigh: Option<&'a Table4>,
        mie: Option<&'a Table4>,
        g: f64,
    },
    /// Order ≥ 2: radiance per unit opacity of its ray ([`per_opacity`]) on the Bruneton
    /// grid, plus the forward lobe's on the sun-centred grid when the plan keeps one
    /// ([`super::lobe`]), stored per unit opacity too.
    Order {
        smooth: &'a Table4,
        lobe: Option<&'a Table4>,
        opacity: Opacity<'a>,
    },
}

/// The opacity `A = 1 − T` of a ray to the ground or to the top: the radiance of a ray
/// whose source per unit scattering is the same all along it is that source times A (times
/// the single-scattering albedo). An order's radiance divided by A is smooth in μ where
/// L itself is not: in an optically thick layer a ray toward the ground saturates within
/// a few kilometres, while the Bruneton μ map, linear in the distance to the ground, puts
/// its first texel past the nadir hundreds of kilometres out on a near plane-parallel
/// planet; interpolated linearly between those two texels, the light looking down came out
/// far too low and every order lost the difference (docs/accuracy.md, "Energy").
#[derive(Clone, Copy)]
pub struct Opacity<'a> {
    pub shell: &'a Shell,
    pub media: &'a Media,
    pub group: &'a GroupCoefficients,
    pub columns: &'a ColumnTable,
}

impl Opacity<'_> {
    /// A of the ray (r, μ), at least that of the [`MIN_RAY_LENGTH`] the tables integrate a
    /// zero-length ray over (so a ground texel's L / A is its limit, not 0/0).
    #[inline]
    pub fn at(&self, r: f64, mu: f64, ground: bool) -> Vec4 {
        self.of(self.columns_of(r, mu, ground))
    }

    /// The column densities [`Opacity::at`] takes A over: the same for every channel group.
    #[inline]
    pub fn columns_of(&self, r: f64, mu: f64, ground: bool) -> Columns {
        let r = r.clamp(self.shell.bottom_radius, self.shell.top_radius);
        let cols = if ground {
            self.columns.to_ground(r, mu)
        } else {
            self.columns.to_top(r, mu)
        };
        let local = self.media.densities(r - self.shell.bottom_radius) * MIN_RAY_LENGTH as f32;
        cols.max(local)
    }

    /// A of this group over the columns `cols` ([`Opacity::columns_of`]).
    #[inline]
    pub fn of(&self, cols: Columns) -> Vec4 {
        let tau = self.group.optical_depth(cols);
        (tau * segment_escape(tau, transmittance_of(tau))).max(Vec4::splat(1e-30))
    }
}

/// `L / A` of a radiance table on its own grid ([`Opacity`]): what [`Field::Order`] reads.
pub fn per_opacity(opacity: &Opacity, rays: &Rays, l: &Table4) -> Table4 {
    let grid = l.grid;
    let mut t = l.clone();
    let row = grid.row_len();
    t.data
        .par_chunks_mut(row * grid.mu)
        .enumerate()
        .for_each(|(ir, plane)| {
            for (imu, cells) in plane.chunks_mut(row).enumerate() {
                let (r, mu, ground) = rays.at(ir, imu);
                let inv = Vec4::ONE / opacity.at(r, mu, ground);
                for v in cells {
                    *v *= inv;
                }
            }
        });
    t
}

/// One point and direction as every channel group's [`Field`] reads it: the table
/// coordinates and, for fields stored per unit opacity, the ray's columns. Made once and
/// shared by the groups, which differ only in the tables they read.
pub struct Probe {
    pub r: f64,
    pub mu: f64,
    pub ground: bool,
    pub mu_s: f64,
    pub nu: f64,
    pub at: Lookup,
    /// [`Opacity::columns_of`] of the ray, when a field needs it.
    pub opacity_columns: Option<Columns>,
    /// The corners on the grid last read ([`Probe::sample`]).
    corners: std::cell::Cell<Option<(Grid4, Corners)>>,
}

impl Probe {
    /// The probe of the view (μ, ν) at radius r with the sun at μs; `opacity` (any group's:
    /// the columns are the same for all) when a field is stored per unit opacity.
    #[inline]
    pub fn new(
        shell: &Shell,
        (r, mu, ground): (f64, f64, bool),
        (mu_s, nu): (f64, f64),
        opacity: Option<&Opacity>,
    ) -> Probe {
        Probe::from_lookup(
            (r, mu, ground),
            (mu_s, nu),
            Lookup::new(shell, r, mu, ground, mu_s, nu),
            opacity.map(|o| o.columns_of(r, mu, ground)),
        )
    }

    /// The probe at a point already mapped (`at`, `opacity_columns` as [`Probe::new`] makes
    /// them), for loops that share the ray's part of the mapping between suns.
    #[inline]
    pub fn from_lookup(
        (r, mu, ground): (f64, f64, bool),
        (mu_s, nu): (f64, f64),
        at: Lookup,
        opacity_columns: Option<Columns>,
    ) -> Probe {
        Probe {
            r,
            mu,
            ground,
            mu_s,
            nu,
            at,
            opacity_columns,
            corners: std::cell::Cell::new(None),
        }
    }

    /// `t` at this point; the corners are kept for the next table of the same grid (the
    /// other groups' tables, Rayleigh's and Mie's).
    #[inline]
    pub fn sample(&self, t: &Table4) -> Vec4 {
        let corners = match self.corners.get() {
            Some((grid, c)) if grid == t.grid => c,
            _ => {
                let c = self.at.corners(&t.grid);
                self.corners.set(Some((t.grid, c)));
                c
            }
        };
        self.at.sample_at(t, &corners)
    }
}

impl Field<'_> {
    /// The opacity a field is stored per unit of, if any.
    pub fn opacity(&self) -> Option<&Opacity<'_>> {
        match self {
            Field::Order { opacity, .. } => Some(opacity),
            Field::Single { .. } => None,
        }
    }

    /// `L^(n)(x, ω)` at radius r for the view (μ, ν) with the sun at μs; `ground` says which
    /// side of the horizon the ray is on (decided by the caller from the exact ray).
    #[inline]
    pub fn radiance(
        &self,
        shell: &Shell,
        r: f64,
        mu: f64,
        ground: bool,
        mu_s: f64,
        nu: f64,
    ) -> Vec4 {
        let p = Probe::new(shell, (r, mu, ground), (mu_s, nu), self.opacity());
        self.radiance_at(shell, &p)
    }

    /// [`Field::radiance_at`] with the opacity of the probe's ray for this field already
    /// known, when it is (`Some` for a field stored per unit opacity, [`Opacity::of`] of the
    /// probe's columns; other fields do not read it): loops that read one ray under many
    /// suns take it once.
    #[inline]
    pub fn radiance_with(&self, shell: &Shell, p: &Probe, known: Option<Vec4>) -> Vec4 {
        match self {
            Field::Single { rayleigh, mie, g } => {
                let mut l = Vec4::ZERO;
                if let Some(t) = rayleigh {
                    l += p.sample(t) * phase_rayleigh(p.nu) as f32;
                }
                if let Some(t) = mie {
                    l += p.sample(t) * phase_mie(p.nu, *g) as f32;
                }
                l
            }
            Field::Order {
                smooth,
                lobe,
                opacity,
            } => {
                let a = known.unwrap_or_else(|| {
                    opacity.of(p
                        .opacity_columns
                        .unwrap_or_else(|| opacity.columns_of(p.r, p.mu, p.ground)))
                });
                let mut l = p.sample(smooth);
                if let Some(t) = lobe {
                    l += sunframe::lookup(shell, p.r, p.mu, p.ground, p.mu_s, p.nu).sample(t);
                }
                l * a
            }
        }
    }

    /// [`Field::radiance`] at a probe made for it (or for another group's field).
    #[inline]
    pub fn radiance_at(&self, shell: &Shell, p: &Probe) -> Vec4 {
        self.radiance_with(shell, p, None)
    }
}

/// The ground irradiance of one order, as the density integral reads it.
pub enum GroundIrradiance<'a> {
    /// Order 0: the sun, `E_sun · T(g→sun) · cos θs`.
    Direct(&'a SunTransmittance, Vec4),
    /// Order ≥ 1: an irradiance table.
    Table(&'a IrradianceTable),
}

impl GroundIrradiance<'_> {
    #[inline]
    fn at(&self, r: f64, mu_s: f64) -> Vec4 {
        match self {
            GroundIrradiance::Direct(sun, e) => sun.direct_irradiance_factor(r, mu_s) * *e,
            GroundIrradiance::Table(t) => t.at(r, mu_s),
        }
    }
}

/// Irradiance over (μs, r): `x = (μs − lo) / (hi − lo)`, `y = (r − rb) / (rt − rb)`, with
/// [lo, hi] = [−1, 1] for the full domain and the scene's sun range for a scene.
#[derive(Clone, Debug)]
pub struct IrradianceTable {
    pub shell: Shell,
    pub table: Table2,
    /// The sun zenith cosines the table covers, and how its texels are spaced.
    pub sun_axis: SunRange,
}

impl IrradianceTable {
    pub fn zeros(shell: Shell, n_r: usize, n_mu_s: usize, mu_s_range: (f64, f64)) -> Self {
        IrradianceTable {
            shell,
            table: Table2::zeros(n_mu_s, n_r),
            sun_axis: SunRange::new(mu_s_range, 0.0),
        }
    }

    #[inline]
    pub fn at(&self, r: f64, mu_s: f64) -> Vec4 {
        let s = &self.shell;
        let y = (r - s.bottom_radius) / (s.top_radius - s.bottom_radius);
        self.table.sample(self.sun_axis.unit(mu_s), y)
    }

    /// (r, μs) of texel (i_mu_s, ir).
    pub(super) fn cell(&self, i_mu_s: usize, ir: usize) -> (f64, f64) {
        let s = &self.shell;
        let r = s.bottom_radius + Grid4::unit(ir, self.table.ny) * (s.top_radius - s.bottom_radius);
        (r, self.sun_axis.mu_s(Grid4::unit(i_mu_s, self.table.nx)))
    }
}

/// The sun and a view (μ, ν) in the local frame of [`Directions`].
#[inline]
pub(super) fn local_view(mu: f64, mu_s: f64, nu: f64) -> Vec3 {
    let sin_s = safe_sqrt(1.0 - mu_s * mu_s);
    let x = if sin_s > 1e-6 {
        (nu - mu * mu_s) / sin_s
    } else {
        safe_sqrt(1.0 - mu * mu)
    };
    let y = safe_sqrt(1.0 - mu * mu - x * x);
    Vec3::new(x as f32, y as f32, mu as f32)
}

/// Everything an order needs from the rest of the build, shared by the channel groups that
/// run their orders together (the same grid: [`super::orders`]).
pub struct OrderContext<'a> {
    pub shell: &'a Shell,
    pub media: &'a Media,
    pub columns: &'a ColumnTable,
    pub grid: Grid4,
    /// The grid's (r, μ) texels.
    pub rays: &'a Rays,
    pub steps: usize,
    /// Whether a segment's source is taken as linear along it, read at its ends
    /// ([`to_segment_ends`]), instead of constant and read at its middle: the optically
    /// thick skies whose altitude rows are placed by depth ([`Shell::rows_by_depth`]).
    pub linear_source: bool,
    pub directions: &'a Directions,
    /// Upper-hemisphere directions of the irradiance integral.
    pub hemisphere: &'a Directions,
    /// The forward lobe's sun-centred grid, when the plan keeps one ([`super::lobe`]).
    pub lobe: Option<Grid4>,
    /// Segments per ray of the lobe's radiance table ([`super::lobe::scattering`]).
    pub lobe_steps: usize,
    /// Whether this class's radiance tables and lobe density are read geometrically along μs
    /// ([`QualitySpec::geometric_mu_s`](super::QualitySpec::geometric_mu_s)).
    pub geometric_mu_s: bool,
}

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
                        for (l, sun) in parts4.iter().enumerate().take(lanes.live) {
                            let cell = 4 * chunk + l;
                            for (k, slice) in slices.iter().enumerate() {
                                out[k * row_len + cell] += weights[k][si] * slice.sample(sun);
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

/// Ground (and in-atmosphere) irradiance of the field `L^(n)`:
/// `E^(n)(r, μs) = Σ_{ω'·z > 0} L^(n)(r, ω') cos θ' dω'`.
pub fn irradiance(
    ctx: &OrderContext,
    fields: &[&Field],
    like: &IrradianceTable,
) -> Vec<IrradianceTable> {
    let shell = ctx.shell;
    let nx = like.table.nx;
    let ng = fields.len();
    let opacity = fields.iter().find_map(|f| f.opacity());
    // Normalise the cosine weights so that a uniform field of radiance 1 gives exactly π:
    // the midpoint rule alone is off by ~1 %, which every ground bounce would add again.
    let cos_sum: f32 = ctx
        .hemisphere
        .dirs
        .iter()
        .zip(&ctx.hemisphere.subs)
        .map(|((_, dw), subs)| subs.iter().map(|(w, k)| w.z * dw * k).sum::<f32>())
        .sum();
    let norm = (PI as f32) / cos_sum.max(1e-30);
    let cells: Vec<Vec<Vec4>> = (0..like.table.data.len())
        .into_par_iter()
        .map(|i| {
            let (r, mu_s) = like.cell(i % nx, i / nx);
            let sin_s = safe_sqrt(1.0 - mu_s * mu_s);
            let mut e = vec![Vec4::ZERO; ng];
            let hemisphere = ctx.hemisphere;
            for (i, (&(_, dw), subs)) in hemisphere.dirs.iter().zip(&hemisphere.subs).enumerate() {
                // The half the mirror images are not read in counts for both halves
                // ([`Directions::mirror_of`]).
                let copies = hemisphere.copies(i);
                if copies == 0.0 {
                    continue;
                }
                for &(w, k) in subs {
                    let mu_p = w.z as f64;
                    let nu_p = sin_s * w.x as f64 + mu_s * mu_p;
                    let probe = Probe::new(shell, (r, mu_p, false), (mu_s, nu_p), opacity);
                    for (e, f) in e.iter_mut().zip(fields) {
                        *e += f.radiance_at(shell, &probe) * (w.z * dw * k * copies);
                    }
                }
            }
            e.into_iter().map(|e| e * norm).collect()
        })
        .collect();
    (0..ng)
        .map(|k| {
            let mut out = like.clone();
            out.table.data = cells.iter().map(|c| c[k]).collect();
            out
        })
        .collect()
}
