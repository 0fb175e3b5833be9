//! Texel centres of the 4-D scattering grids in physical coordinates, and back.

use super::table::{Corners, Grid4, RayPart, Table4};
use crate::geometry::param::{
    Shell, SunAxis, SunMap4, azimuth_scale, azimuth_unit4, nu_from_azimuth, nu_from_unit,
    unit_from_nu,
};
use crate::geometry::{distance_to_inner_sphere, distance_to_outer_sphere, safe_sqrt};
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
    if grid.sun_axis == SunAxis::EvenWithView {
        let ground = imu < half;
        let x = Grid4::unit(if ground { imu } else { imu - half }, half);
        return (shell.mu_even_from_unit(r, x, ground), ground);
    }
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
    shell.mu_s_from_unit(Grid4::unit(imu_s, grid.mu_s), grid.sun_axis)
}

/// `(r, μ, ground)` of every (r, μ) texel of a grid, for loops that visit them per cell or
/// per order (the even view axis's inverse is a bisection, [`cell_mu`]).
pub struct Rays {
    mu: usize,
    cells: Vec<(f64, f64, bool)>,
}

impl Rays {
    pub fn new(shell: &Shell, grid: &Grid4) -> Rays {
        let mut cells = Vec::with_capacity(grid.r * grid.mu);
        for ir in 0..grid.r {
            let r = cell_r(shell, grid, ir);
            for imu in 0..grid.mu {
                let (mu, ground) = cell_mu(shell, grid, r, imu);
                cells.push((r, mu, ground));
            }
        }
        Rays { mu: grid.mu, cells }
    }

    #[inline]
    pub fn at(&self, ir: usize, imu: usize) -> (f64, f64, bool) {
        self.cells[ir * self.mu + imu]
    }
}

/// μs of every sun texel of the grid, for loops that visit them per ray (the even axis's
/// inverse is a bisection, too dear to run per ray).
pub fn mu_s_cells(shell: &Shell, grid: &Grid4) -> Vec<f64> {
    (0..grid.mu_s).map(|i| cell_mu_s(shell, grid, i)).collect()
}

/// ν of texel `inu` for the view μ and the sun μs (the texels span the azimuths of the
/// view about the zenith, [`unit_from_nu`]).
#[inline]
pub fn cell_nu(grid: &Grid4, inu: usize, mu: f64, mu_s: f64) -> f64 {
    nu_from_unit(Grid4::unit(inu, grid.nu), mu, mu_s)
}

/// ν clamped to the values μ and μs allow:
/// `ν ∈ [μ μs − sqrt((1−μ²)(1−μs²)), μ μs + sqrt((1−μ²)(1−μs²))]`.
#[inline]
pub fn clamp_nu(nu: f64, mu: f64, mu_s: f64) -> f64 {
    let s = safe_sqrt((1.0 - mu * mu) * (1.0 - mu_s * mu_s));
    nu.clamp(mu * mu_s - s, mu * mu_s + s)
}

/// Shortest ray the scattering integrals integrate: a zero-length ray (the ground seen from
/// the ground) is integrated over this length instead, so that tables stored per unit length
/// hold the limit, not 0/0. A metre of extra path changes no radiance measurably.
pub const MIN_RAY_LENGTH: f64 = 1.0;

/// Length of the ray (r, μ) inside the atmosphere as the tables integrate it.
#[inline]
pub fn integrated_length(shell: &Shell, r: f64, mu: f64, ground: bool) -> f64 {
    let d = if ground {
        distance_to_inner_sphere(r, mu, shell.bottom_radius)
    } else {
        distance_to_outer_sphere(r, mu, shell.top_radius)
    };
    d.max(MIN_RAY_LENGTH)
}

/// Unit coordinates of a point of the 4-D domain, and the length of its ray.
#[derive(Clone, Copy, Debug)]
pub struct Lookup {
    pub x_r: f64,
    pub x_mu: f64,
    /// x_μ on a [`SunAxis::EvenWithView`] grid ([`Shell::unit_from_mu_even`]).
    pub x_mu_even: f64,
    pub ground: bool,
    /// μs on a [`SunAxis::Twilight`] grid and on a [`SunAxis::Even`] one.
    pub x_mu_s: (f64, f64),
    pub x_nu: f64,
    /// [`integrated_length`] of the ray: log tables store radiance per unit of it.
    pub length: f32,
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
            x_mu_even: shell.unit_from_mu_even(r, mu, ground),
            ground,
            x_mu_s: shell.units_from_mu_s(mu_s),
            x_nu: unit_from_nu(nu, mu, mu_s),
            length: integrated_length(shell, r, mu, ground) as f32,
        }
    }

    #[inline]
    pub fn sample(&self, t: &Table4) -> Vec4 {
        self.sample_at(t, &self.corners(&t.grid))
    }

    /// Where this point falls on `grid` ([`Grid4::corners`]), for several tables of it.
    #[inline]
    pub fn corners(&self, grid: &Grid4) -> Corners {
        Lookup::corners_on(grid, &self.ray_part(grid), self.x_mu_s, self.x_nu)
    }

    /// The (r, μ) part of [`Lookup::corners`] on `grid` ([`Grid4::ray_part`]).
    #[inline]
    pub fn ray_part(&self, grid: &Grid4) -> RayPart {
        let x_mu = match grid.sun_axis {
            SunAxis::EvenWithView => self.x_mu_even,
            SunAxis::Twilight | SunAxis::Even => self.x_mu,
        };
        grid.ray_part(self.x_r, x_mu, self.ground)
    }

    /// [`Lookup::corners`] on `grid` from this point's [`Lookup::ray_part`] and the sun's
    /// coordinates `x_mu_s` (both axes' values, as [`Lookup::x_mu_s`]) and `x_nu`.
    #[inline]
    pub fn corners_on(grid: &Grid4, ray: &RayPart, x_mu_s: (f64, f64), x_nu: f64) -> Corners {
        grid.corners_on(ray, Lookup::sun_axis_of(grid, x_mu_s), x_nu)
    }

    /// Which of the two μs coordinates ([`Lookup::x_mu_s`]) `grid`'s sun axis reads.
    #[inline]
    fn sun_axis_of(grid: &Grid4, x_mu_s: (f64, f64)) -> f64 {
        match grid.sun_axis {
            SunAxis::Twilight => x_mu_s.0,
            SunAxis::Even | SunAxis::EvenWithView => x_mu_s.1,
        }
    }

    /// [`Lookup::sample`] at this point's corners on `t`'s grid ([`Lookup::corners`]).
    #[inline]
    pub fn sample_at(&self, t: &Table4, c: &Corners) -> Vec4 {
        let v = t.sample_at(c);
        if t.log { v * self.length } else { v }
    }
}

/// Four (μs, ν) cells of a row of a 4-D grid, as the integrals along the row's ray read them
/// at each of its points ([`SunLanes::mu_s_at`], [`SunLanes::at`]).
pub struct SunLanes {
    mu_s: Vec4,
    nu: Vec4,
    /// `|ẑ·(v × s)|` of the view v and the sun s at the ray's origin: the azimuth's sine
    /// there times `sqrt((1 − μ²)(1 − μs²))`.
    sin_part: Vec4,
    /// How many of the four lanes are cells (the row's last chunk may hold fewer).
    pub live: usize,
}

/// A point of a row's ray as [`SunLanes::at`] takes it: `r / r_k`, `d_k / r_k` and μ_k.
#[derive(Clone, Copy)]
pub struct RayPoint {
    r_over: f32,
    d_over: f32,
    mu: f32,
}

impl SunLanes {
    /// Every (μs, ν) cell of the row of view cosine `mu`, four to a chunk.
    pub fn of_row<'a>(
        grid: &'a Grid4,
        mu_s_cells: &'a [f64],
        mu: f64,
    ) -> impl Iterator<Item = SunLanes> + 'a {
        let n = mu_s_cells.len() * grid.nu;
        // The azimuth of each ν texel, π x (`cell_nu`): its cosine and sine once per row.
        // The sine is exactly 0 at the ends (the sun's vertical plane), not sin π's 1e-16.
        let azimuths: Vec<(f64, f64)> = (0..grid.nu)
            .map(|inu| {
                let (sin, cos) = (std::f64::consts::PI * Grid4::unit(inu, grid.nu)).sin_cos();
                (if inu + 1 == grid.nu { 0.0 } else { sin }, cos)
            })
            .collect();
        let cell = move |c: usize| {
            let c = c.min(n - 1);
            let mu_s = mu_s_cells[c / grid.nu];
            let (sin_a, cos_a) = azimuths[c % grid.nu];
            // `cell_nu`'s ν to the bit.
            let s = azimuth_scale(mu, mu_s);
            let nu = nu_from_azimuth(s, cos_a, mu, mu_s);
            (mu_s as f32, nu as f32, (s * sin_a.abs()) as f32)
        };
        (0..n.div_ceil(4)).map(move |chunk| {
            let cells: [(f32, f32, f32); 4] = std::array::from_fn(|l| cell(4 * chunk + l));
            SunLanes {
                mu_s: Vec4::from_array(cells.map(|c| c.0)),
                nu: Vec4::from_array(cells.map(|c| c.1)),
                sin_part: Vec4::from_array(cells.map(|c| c.2)),
                live: (n - 4 * chunk).min(4),
            }
        })
    }

    /// The point at distance `d_k` along the row's ray from radius r, at radius `r_k` and
    /// view cosine `mu_k` there.
    #[inline]
    pub fn point(r: f64, d_k: f64, r_k: f64, mu_k: f64) -> RayPoint {
        RayPoint {
            r_over: (r / r_k) as f32,
            d_over: (d_k / r_k) as f32,
            mu: mu_k as f32,
        }
    }

    /// The four suns' zenith cosines at the point p, `(r μs + d ν) / r_k` ([`crate::geometry::mu_s_at`]).
    #[inline]
    pub fn mu_s_at(&self, p: RayPoint) -> Vec4 {
        (self.mu_s * p.r_over + self.nu * p.d_over).clamp(-Vec4::ONE, Vec4::ONE)
    }

    /// The four suns' coordinates at the point p: μs there `(r μs + d ν) / r_k`
    /// ([`SunLanes::mu_s_at`]) on the grid's sun axis, and the azimuth from the sun about the point's
    /// zenith, whose sine scales as `r / r_k` along the ray (the zenith turns in the plane
    /// of the ray) and whose cosine is `ν − μ_k μs_k` ([`azimuth_unit4`]).
    #[inline]
    pub fn at(&self, map: &SunMap4, p: RayPoint) -> (Vec4, Vec4) {
        let mu_s_k = self.mu_s_at(p);
        let x_nu = azimuth_unit4(self.sin_part * p.r_over, self.nu - p.mu * mu_s_k);
        (map.unit(mu_s_k), x_nu)
    }
}

/// `asinh x = ln(|x| + √(x² + 1))` with the sign of x: one logarithm and one square root,
/// a third of the instructions of the library's (its last bits near 0 do not matter to an
/// axis whose span is of order 1).
#[inline]
fn asinh(x: f64) -> f64 {
    let a = x.abs();
    (a + (a * a + 1.0).sqrt()).ln().copysign(x)
}

/// A 1-D sun axis over the zenith cosines `(lo, hi)`, its texels crowded toward `centre` by
/// `crowd`: linear for `crowd = 0`, else even in `asinh((μs − centre) / crowd)`, so that
/// texels at the centre are about `cosh(asinh((μs_end − centre) / crowd))` times closer than
/// at the ends. A twilight scene's light changes by orders of magnitude within a few degrees
/// of its own sun angle and slowly far from it (docs/accuracy.md, "Scene sizes by the error
/// budget").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SunRange {
    lo: f64,
    hi: f64,
    crowd: f64,
    centre: f64,
    /// `w(lo)` and `w(hi) − w(lo)`, `w(μs) = asinh((μs − centre) / crowd)`: kept, as every
    /// lookup would otherwise take two more.
    warp_lo: f64,
    warp_span: f64,
}

impl SunRange {
    pub fn new((lo, hi): (f64, f64), crowd: f64) -> SunRange {
        SunRange {
            lo,
            hi,
            crowd,
            centre: 0.0,
            warp_lo: 0.0,
            warp_span: 0.0,
        }
        .centred(0.0)
    }

    /// The same axis crowded toward `centre` instead of μs = 0.
    pub fn centred(self, centre: f64) -> SunRange {
        let (warp_lo, warp_span) = if self.crowd > 0.0 {
            let a = asinh((self.lo - centre) / self.crowd);
            (a, asinh((self.hi - centre) / self.crowd) - a)
        } else {
            (0.0, 0.0)
        };
        SunRange {
            centre,
            warp_lo,
            warp_span,
            ..self
        }
    }

    /// Where the texels crowd.
    pub fn centre(&self) -> f64 {
        self.centre
    }

    /// The range's ends.
    pub fn range(&self) -> (f64, f64) {
        (self.lo, self.hi)
    }

    /// The crowding scale (0: even texels).
    pub fn crowd(&self) -> f64 {
        self.crowd
    }

    /// The unit coordinate of `mu_s` (not clamped).
    #[inline]
    pub fn unit(&self, mu_s: f64) -> f64 {
        if self.crowd > 0.0 {
            (asinh((mu_s - self.centre) / self.crowd) - self.warp_lo) / self.warp_span
        } else {
            (mu_s - self.lo) / (self.hi - self.lo)
        }
    }

    /// The zenith cosine at unit coordinate `x`.
    #[inline]
    pub fn mu_s(&self, x: f64) -> f64 {
        if self.crowd > 0.0 {
            self.centre + self.crowd * (self.warp_lo + x * self.warp_span).sinh()
        } else {
            self.lo + x * (self.hi - self.lo)
        }
    }
}

/// Converts a finished table to its log form, per unit ray length ([`Table4::into_log`]).
pub fn into_log_table(shell: &Shell, t: Table4) -> Table4 {
    let grid = t.grid;
    t.into_log(|ir, imu| {
        let r = cell_r(shell, &grid, ir);
        let (mu, ground) = cell_mu(shell, &grid, r, imu);
        integrated_length(shell, r, mu, ground)
    })
}

#[cfg(test)]
mod tests {
    use super::SunRange;

    /// The crowded axis is monotone, reaches both ends, inverts itself, and puts its texels
    /// closer at its centre than at the ends; the even one is the plain linear map.
    #[test]
    fn a_crowded_sun_axis_is_monotone_and_denser_at_the_terminator() {
        let even = SunRange::new((-0.284, 0.284), 0.0);
        let crowded = SunRange::new((-0.284, 0.284), 0.1);
        // A scene at sun 100° crowds at its own sun, off the middle of its range.
        let off_centre = SunRange::new((-0.284, 0.284), 0.03).centred(-0.17);
        for axis in [even, crowded, off_centre] {
            assert!(axis.unit(-0.284).abs() < 1e-12 && (axis.unit(0.284) - 1.0).abs() < 1e-12);
            let mut last = f64::NEG_INFINITY;
            for i in 0..=100 {
                let x = i as f64 / 100.0;
                let mu_s = axis.mu_s(x);
                assert!(mu_s > last, "not monotone at {x}");
                last = mu_s;
                assert!((axis.unit(mu_s) - x).abs() < 1e-12, "round trip at {x}");
            }
        }
        assert_eq!(even.mu_s(0.25), -0.284 + 0.25 * 0.568);
        // Texel spacing of 18 texels at the terminator and at the ends.
        let step = |x: f64| crowded.mu_s(x + 1.0 / 17.0) - crowded.mu_s(x);
        let (middle, end) = (step(0.5 - 0.5 / 17.0), step(0.0));
        assert!(middle < 0.022 && end > 2.5 * middle, "{middle} {end}");
        let near = off_centre.mu_s(off_centre.unit(-0.17) + 1.0 / 17.0) + 0.17;
        assert!(near > 0.0 && near < 0.01, "{near}");
    }
}
