//! Transmittance: `T(a→b) = exp(−∫ μe dt)`.
//!
//! The table stores *column densities* `C_j(r, μ) = ∫ d_j(h(t)) dt` from (r, μ) to the top, one
//! lane per medium, not transmittance: columns are channel independent (one table serves every
//! wavelength group), never underflow in thick media, and turn into `T = exp(−Σ_j βe_j C_j)`
//! per group. Between two points of a ray, `C(a→b) = C(a) − C(b)` for rays that do not hit the
//! ground and the mirrored form for rays that do (Bruneton 2017, "Transmittance").

use super::medium::{Columns, Media};
use super::table::{Table2, Taps2, ln_each};
use crate::geometry::param::Shell;
use crate::geometry::{
    distance_to_inner_sphere, distance_to_outer_sphere, horizon_cosine, mu_at, radius_at,
};
use glam::Vec4;
use rayon::prelude::*;

mod lanes;
pub use lanes::{SunAtRadius4, SunProbes4, probes_along4};

/// Column densities to the top of the atmosphere over (μ, r) in Bruneton's parameterisation.
#[derive(Clone, Debug)]
pub struct ColumnTable {
    pub shell: Shell,
    pub table: Table2,
}

/// Column densities along (r, μ) over a length `d`, by `steps` exponential-exact segments.
pub fn column_along(media: &Media, r: f64, mu: f64, d: f64, steps: usize) -> Columns {
    let rb = media.bottom_radius;
    let ds = d / steps as f64;
    let mut p0 = media.profiles_at(r - rb);
    let mut sum = Vec4::ZERO;
    for i in 1..=steps {
        let p1 = media.profiles_at(radius_at(r, mu, ds * i as f64) - rb);
        sum += media.columns_between(&p0, &p1, ds);
        p0 = p1;
    }
    sum
}

impl ColumnTable {
    /// Builds the table with `n_mu × n_r` texels, `steps` segments per ray.
    pub fn build(shell: Shell, media: &Media, n_mu: usize, n_r: usize, steps: usize) -> Self {
        let mut table = Table2::zeros(n_mu, n_r);
        par_rows(&shell, &mut table, |r, row| {
            for (imu, texel) in row.iter_mut().enumerate() {
                let mu = shell.mu_sky_from_unit(r, unit(imu, n_mu));
                let d = distance_to_outer_sphere(r, mu, shell.top_radius);
                *texel = column_along(media, r, mu, d, steps);
            }
        });
        ColumnTable { shell, table }
    }

    /// Columns from (r, μ) to the top. Rays below the horizon read the horizon texel.
    #[inline]
    pub fn to_top(&self, r: f64, mu: f64) -> Columns {
        let r = r.min(self.shell.top_radius);
        self.table.sample(
            self.shell.unit_from_mu_sky(r, mu),
            self.shell.unit_from_r(r),
        )
    }

    /// Columns between (r, μ) and the point at distance d along the ray; `ground` says whether
    /// the ray (r, μ) hits the ground (decided once by the caller, not from a rounded μ).
    #[inline]
    pub fn between(&self, r: f64, mu: f64, d: f64, ground: bool) -> Columns {
        let r_d = radius_at(r, mu, d).clamp(self.shell.bottom_radius, self.shell.top_radius);
        let mu_d = mu_at(r, mu, d, r_d);
        let c = if ground {
            self.to_top(r_d, -mu_d) - self.to_top(r, -mu)
        } else {
            self.to_top(r, mu) - self.to_top(r_d, mu_d)
        };
        c.max(Vec4::ZERO)
    }

    /// Columns from (r, μ) to the ground along a ray that hits it.
    #[inline]
    pub fn to_ground(&self, r: f64, mu: f64) -> Columns {
        let d = distance_to_inner_sphere(r, mu, self.shell.bottom_radius);
        self.between(r, mu, d, true)
    }

    pub fn bytes(&self) -> usize {
        self.table.bytes()
    }
}

/// Fraction of the sun's disc above the horizon seen from radius r with sun zenith cosine μs:
/// a smoothstep over `μs − μ_horizon ∈ [−sinθh·α, +sinθh·α]` (Bruneton 2017,
/// "Transmittance to the sun"), a step when the angular radius α is zero.
#[inline]
pub fn sun_visible_fraction(shell: &Shell, r: f64, mu_s: f64, sun_angular_radius: f64) -> f32 {
    let (x, w) = above_horizon(shell, r, mu_s, sun_angular_radius);
    visible_fraction(x, w) as f32
}

/// `(μs − μ_horizon, sinθh·α)` at radius r: the disc's centre above the horizon and its half
/// width, both in μs.
#[inline]
fn above_horizon(shell: &Shell, r: f64, mu_s: f64, sun_angular_radius: f64) -> (f64, f64) {
    let sin_h = (shell.bottom_radius / r).min(1.0);
    let cos_h = horizon_cosine(r, shell.bottom_radius);
    (mu_s - cos_h, sin_h * sun_angular_radius)
}

/// The smoothstep of [`sun_visible_fraction`] at `x = μs − μ_horizon`, half width `w`.
#[inline]
fn visible_fraction(x: f64, w: f64) -> f64 {
    if w <= 0.0 {
        return if x >= 0.0 { 1.0 } else { 0.0 };
    }
    let t = ((x + w) / (2.0 * w)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// The solar disc's mean of T over one row (radius r) of the sun table, `tau` the row's
/// optical depths to the top, into `out`; the part of the disc below the horizon counts as 0,
/// as the reference takes it (`reference/single.rs`). A point of the disc at elevation offset
/// `y ∈ [−α, α]` sees `μ(y) = cos(θs − y)`, with chord weight `√(α² − y²)`, integrated by
/// Gauss–Chebyshev of the second kind (`y = α cos φ_k`, weights `sin² φ_k`); τ at `μ(y)` is
/// interpolated along the row. Near the horizon T changes by orders of magnitude across the
/// disc (six e-folds at 600 nm from 40 km with the sun at 96°, where the disc spans 6 km of
/// tangent altitude), and the mean is then well above T at the disc's centre. Where the whole
/// disc is visible and T is close to a parabola across it (the three-point correction
/// `(T₊ + T₋ − 2T₀)/8`, exact for a parabola, under 1e-3 of `T₀` in every lane: every texel
/// by day), that is the mean.
pub fn disc_average(shell: &Shell, r: f64, tau: &[Vec4], alpha: f64, out: &mut [Vec4]) {
    const NODES: usize = 16;
    let n = tau.len();
    let rho = shell.rho(r);
    let cos_h = horizon_cosine(r, shell.bottom_radius);
    let t_at = |mu: f64| {
        let f = shell.unit_from_mu_sky_rho(r, rho, mu) * (n - 1).max(1) as f64;
        let i = (f as usize).min(n.saturating_sub(2));
        let w = (f - i as f64).clamp(0.0, 1.0) as f32;
        let t = if n > 1 {
            tau[i].lerp(tau[i + 1], w)
        } else {
            tau[0]
        };
        super::medium::transmittance_of(t)
    };
    let (sin_a, cos_a) = alpha.sin_cos();
    // (weight, cos y, sin y) of each node.
    let nodes: [(f64, f64, f64); NODES] = std::array::from_fn(|k| {
        let phi = (k + 1) as f64 * std::f64::consts::PI / (NODES + 1) as f64;
        let (sin_y, cos_y) = (alpha * phi.cos()).sin_cos();
        (phi.sin().powi(2), cos_y, sin_y)
    });
    let total: f64 = nodes.iter().map(|n| n.0).sum();
    for (imu, o) in out.iter_mut().enumerate() {
        let t0 = super::medium::transmittance_of(tau[imu]);
        if alpha <= 0.0 {
            *o = t0;
            continue;
        }
        let mu_s = shell.mu_sky_from_unit(r, unit(imu, n));
        let sin_s = (1.0 - mu_s * mu_s).max(0.0).sqrt();
        let lowest = mu_s * cos_a - sin_s * sin_a;
        if lowest >= cos_h {
            let correction = (t_at(mu_s * cos_a + sin_s * sin_a) + t_at(lowest) - 2.0 * t0) / 8.0;
            if correction.abs().cmple(t0 * 1e-3).all() {
                *o = t0 + correction;
                continue;
            }
        }
        let mut sum = Vec4::ZERO;
        for &(weight, cos_y, sin_y) in &nodes {
            let mu = mu_s * cos_y + sin_s * sin_y;
            if mu >= cos_h {
                sum += t_at(mu) * weight as f32;
            }
        }
        *o = sum / total as f32;
    }
}

/// What multiplies the sun table at `x = μs − μ_horizon`, the disc's half width `w` in μs: 1
/// with the disc's centre above the horizon (the table's disc mean holds the hidden part),
/// below it the fraction of the disc still visible (a smoothstep over `[−w, w]`, Bruneton
/// 2017) relative to the half the horizon texel holds, read from that texel.
#[inline]
fn horizon_factor(x: f64, w: f64) -> f64 {
    if x >= 0.0 {
        1.0
    } else {
        2.0 * visible_fraction(x, w)
    }
}

/// Runs `f(r, row)` over the μ rows of a (μ, r) table in parallel, r the row's radius.
fn par_rows(shell: &Shell, table: &mut Table2, f: impl Fn(f64, &mut [Vec4]) + Sync + Send) {
    let (n_mu, n_r) = (table.nx, table.ny);
    table
        .data
        .par_chunks_mut(n_mu)
        .enumerate()
        .for_each(|(ir, row)| f(shell.r_from_unit(unit(ir, n_r)), row));
}

/// Unit coordinate of texel i of n.
#[inline]
pub fn unit(i: usize, n: usize) -> f64 {
    super::table::Grid4::unit(i, n)
}

/// Vertical optical depth (ground to top, any channel) above which a sky is optically thick:
/// its transmittance to the sun falls by more than a factor e from the top to the ground, and
/// by several between neighbouring texels of the table, where a chord of `e^{−τ}` is
/// `cosh(Δ/2)` too high at its middle (2 % at Δ = 0.4). Earth's clear sky is not thick (0.39
/// at 400 nm, 0.52 at 380 nm, the bluest wavelength of the colour tests' dense truth, which
/// must be read the same way as the served sampling); Rayleigh ×3 (0.8 at 440 nm) and ×10
/// (2.6) on a near plane-parallel planet are: the ×10 sky's scene
/// plan sent up 4.9 % too much single-scattered blue, 0.4 % once interpolated in log
/// (docs/accuracy.md, "Energy").
pub const THICK_OPTICAL_DEPTH: f32 = 0.6;

/// Floor of a log table of T: `e^{−30}` (no light), well above the subnormals.
const LN_T_MIN: f32 = -30.0;

/// Transmittance to the sun for one channel group, from the column table: `exp(−τ)` per
/// texel, interpolated linearly (the exponential once per texel instead of once per lookup),
/// or, in an optically thick sky, `−τ` interpolated and exponentiated per lookup
/// ([`THICK_OPTICAL_DEPTH`]; [`SunTransmittance::is_log`]).
#[derive(Clone, Debug)]
pub struct SunTransmittance {
    pub shell: Shell,
    pub table: Table2,
    pub sun_angular_radius: f64,
}

impl SunTransmittance {
    /// The largest vertical optical depth, ground to top, over the channels of `groups`.
    pub fn vertical_optical_depth<'a>(
        columns: &ColumnTable,
        groups: impl IntoIterator<Item = &'a super::medium::GroupCoefficients>,
    ) -> f32 {
        let up = columns.to_top(columns.shell.bottom_radius, 1.0);
        groups
            .into_iter()
            .map(|g| g.optical_depth(up).max_element())
            .fold(0.0, f32::max)
    }

    /// The sun's transmittance of every channel group of a set, all interpolated the same way
    /// (in `ln T` when `log`), so that the channels of one sky never disagree on it. Each
    /// texel holds the transmittance averaged over the solar disc, the part the planet hides
    /// counted as dark ([`disc_average`]).
    pub fn of_groups(
        columns: &ColumnTable,
        groups: &[super::medium::GroupCoefficients],
        sun_angular_radius: f64,
        log: bool,
    ) -> Vec<SunTransmittance> {
        let shell = columns.shell;
        groups
            .iter()
            .map(|g| {
                let mut table = columns.table.clone();
                par_rows(&shell, &mut table, |r, row| {
                    let tau: Vec<Vec4> = row.iter().map(|c| g.optical_depth(*c)).collect();
                    disc_average(&shell, r, &tau, sun_angular_radius, row);
                    if log {
                        for t in row.iter_mut() {
                            *t = ln_each(*t).max(Vec4::splat(LN_T_MIN));
                        }
                    }
                });
                if log {
                    table.log = true;
                    // Padding lanes hold ln 1 = 0: they answer 1, as a linear table's do.
                    table.live = Vec4::ONE;
                }
                SunTransmittance {
                    shell,
                    table,
                    sun_angular_radius,
                }
            })
            .collect()
    }

    /// Whether the table is interpolated in `ln T`: the set's mark of an optically thick sky
    /// without a forward-lobe grid ([`THICK_OPTICAL_DEPTH`]), which its single scattering and
    /// a scene's order-1 field follow too.
    pub fn is_log(&self) -> bool {
        self.table.log
    }

    /// `T(x→sun)` times the visible fraction of the disc; zero once the sun is set at x.
    #[inline]
    pub fn at(&self, r: f64, mu_s: f64) -> Vec4 {
        let (x, w) = above_horizon(&self.shell, r, mu_s, self.sun_angular_radius);
        let f = horizon_factor(x, w) as f32;
        if f <= 0.0 {
            return Vec4::ZERO;
        }
        let r = r.min(self.shell.top_radius);
        self.table.sample(
            self.shell.unit_from_mu_sky(r, mu_s),
            self.shell.unit_from_r(r),
        ) * f
    }

    /// The parts of [`SunTransmittance::at`] that depend on r only, for loops that vary μs
    /// at a fixed point.
    #[inline]
    pub fn at_radius(&self, r: f64) -> SunAtRadius<'_> {
        let r = r.min(self.shell.top_radius);
        let sin_h = (self.shell.bottom_radius / r).min(1.0);
        // ρ(r) = sqrt(r² − R²) once: the horizon's cosine is −ρ/r (`horizon_cosine`, the same
        // expression) and the radius coordinate ρ/H.
        let rho = self.shell.rho(r);
        SunAtRadius {
            sun: self,
            r,
            rho,
            row: self.table.row(self.shell.unit_from_r_rho(r, rho)),
            cos_h: if r <= self.shell.bottom_radius {
                0.0
            } else {
                -rho / r
            },
            half_width: sin_h * self.sun_angular_radius,
        }
    }

    /// Direct irradiance on a horizontal surface at (r, μs) per unit solar irradiance: the
    /// transmitted sun times the mean cosine over the disc, `μs` above `α`, `(μs + α)² / 4α`
    /// while the disc crosses the local horizontal (Bruneton 2017, "Direct irradiance").
    #[inline]
    pub fn direct_irradiance_factor(&self, r: f64, mu_s: f64) -> Vec4 {
        let a = self.sun_angular_radius;
        let cos_factor = if mu_s < -a {
            0.0
        } else if mu_s > a || a == 0.0 {
            mu_s.max(0.0)
        } else {
            (mu_s + a) * (mu_s + a) / (4.0 * a)
        };
        if cos_factor <= 0.0 {
            return Vec4::ZERO;
        }
        self.at(r, mu_s) * cos_factor as f32
    }

    pub fn bytes(&self) -> usize {
        self.table.bytes()
    }
}

/// [`SunTransmittance`] at one radius.
pub struct SunAtRadius<'a> {
    sun: &'a SunTransmittance,
    r: f64,
    rho: f64,
    /// The table's row at this radius ([`Table2::row`]).
    row: (usize, usize, f32),
    cos_h: f64,
    half_width: f64,
}

impl SunAtRadius<'_> {
    /// `T(x→sun)` times the visible fraction of the disc, as [`SunTransmittance::at`].
    #[inline]
    pub fn at(&self, mu_s: f64) -> Vec4 {
        self.probe(mu_s).map_or(Vec4::ZERO, |p| self.at_probe(p))
    }

    /// What [`SunAtRadius::at`] needs of the sun zenith cosine μs before it reads the table:
    /// where μs falls on the table's axis and the visible fraction of the disc (`None` once
    /// the sun is set). It depends on the geometry alone, so every channel group at this
    /// radius shares it.
    #[inline]
    pub fn probe(&self, mu_s: f64) -> Option<SunProbe> {
        let f = horizon_factor(mu_s - self.cos_h, self.half_width);
        if f <= 0.0 {
            return None;
        }
        let x_mu = self.sun.shell.unit_from_mu_sky_rho(self.r, self.rho, mu_s);
        Some(SunProbe {
            taps: self.sun.table.taps(self.row, x_mu),
            visible: f as f32,
        })
    }

    /// [`SunAtRadius::at`] from a [`SunProbe`] made at this radius.
    #[inline]
    pub fn at_probe(&self, p: SunProbe) -> Vec4 {
        self.sun.at_probe(p)
    }
}

/// The geometry of one sun direction at one point ([`SunAtRadius::probe`]): the same for
/// every channel group's [`SunTransmittance`] of one set, which share the shell.
#[derive(Clone, Copy, Debug)]
pub struct SunProbe {
    /// Where the point falls on the table (every group's table has the same size).
    taps: Taps2,
    visible: f32,
}

impl SunTransmittance {
    /// The sun's geometry ([`SunProbe`]) at the middle of every segment of the ray from radius
    /// r, the sun at zenith cosine `mu_s` and at cosine `nu` from the view, into `out`: what
    /// every group's single scattering along the ray reads.
    pub fn probes_along(
        &self,
        (r, mu_s, nu): (f64, f64, f64),
        segs: &[super::segments::Segment],
        out: &mut Vec<Option<SunProbe>>,
    ) {
        out.clear();
        // (`at_radius` takes ρ(r) once for the horizon and both table coordinates.)
        out.extend(segs.iter().map(|s| {
            self.at_radius(s.r_mid)
                .probe(crate::geometry::mu_s_at(r, mu_s, nu, s.d_mid, s.r_mid))
        }));
    }

    /// `T(x→sun)` times the visible fraction of the disc at a probe made by any group's
    /// [`SunAtRadius`] of the same set.
    #[inline]
    pub fn at_probe(&self, p: SunProbe) -> Vec4 {
        self.table.sample_taps(&p.taps) * p.visible
    }
}
