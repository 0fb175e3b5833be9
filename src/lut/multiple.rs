//! Multiple scattering, one order at a time (Bruneton 2017, "Multiple scattering"):
//!
//! - scattering density of order n:
//!   `J^(n)(x, ω) = Σ_j μs_j(x) ∮ p_j(ω·ω') L^(n−1)(x, ω') dω'`, where `L^(n−1)` includes the
//!   light the ground reflects, `T(x→g) · (a/π) · E^(n−2)(g)`, for the directions that hit it;
//! - scattering of order n: `L^(n)(x, ω) = ∫ T(x→y) J^(n)(y, ω) dy`;
//! - ground irradiance of order n: `E^(n)(x) = ∫_{hemisphere} L^(n)(x, ω') cos θ' dω'`.
//!
//! These run on the coarse grid of the quality level: light scattered twice or more has no
//! sharp features (docs/design.md §5, the cost model). The density is in `density`, the
//! scattering gathered along the rays in `gather`.

use super::coords::{Lookup, MIN_RAY_LENGTH, Rays, SunRange};
pub use super::directions::{Directions, SUBSAMPLES};
use super::medium::{Columns, GroupCoefficients, Media, segment_escape, transmittance_of};
use super::sunframe;
use super::table::{Corners, Grid4, Table2, Table4};
use super::transmittance::{ColumnTable, SunTransmittance};
use crate::atmosphere::{phase_mie, phase_rayleigh};
use crate::geometry::param::Shell;
use crate::geometry::safe_sqrt;
pub use density::{Density, GroupOrder, density};
pub use gather::{GatherParts, scattering};
use glam::{Vec3, Vec4};
use rayon::prelude::*;
use std::f64::consts::PI;

mod density;
mod gather;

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
    /// Whether a segment's source is taken as linear along it, read at its ends (the
    /// gathering's `to_segment_ends`), instead of constant and read at its middle: the
    /// optically thick skies whose altitude rows are placed by depth
    /// ([`Shell::rows_by_depth`]).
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
