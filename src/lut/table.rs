//! Tables of four-channel f32 texels with multilinear interpolation.
//!
//! Texel i of an axis with n texels sits at the unit coordinate `i / (n − 1)`, so both ends of
//! every axis (zenith, horizon, the ground, the top) are sampled exactly. Storage is f32: f16
//! overflows and bands (docs/design.md §9), f32 keeps the horizon and the sun's glow.

use super::medium::exp4;
use crate::geometry::param::SunAxis;
use glam::Vec4;
use rayon::prelude::*;

mod two;
pub use two::{Columns4, Table2, Taps2};

/// Index and weight of the two texels around unit coordinate `x` on an axis of `n` texels.
#[inline]
pub(super) fn axis(x: f64, n: usize) -> (usize, usize, f32) {
    if n <= 1 {
        return (0, 0, 0.0);
    }
    let f = (x.clamp(0.0, 1.0) * (n - 1) as f64).min((n - 1) as f64);
    // Through i32: f is in [0, n − 1] (`min` takes a NaN x to n − 1), and the conversion to
    // usize costs more.
    let i = (f as i32).max(0) as usize;
    let i = i.min(n - 2);
    (i, i + 1, (f - i as f64) as f32)
}

/// [`axis`] on four lanes of f32 coordinates: the first texel of each and the weight of the
/// second.
#[inline]
fn axis4(x: Vec4, n: usize) -> ([usize; 4], Vec4) {
    if n <= 1 {
        return ([0; 4], Vec4::ZERO);
    }
    let top = (n - 1) as f32;
    // `max`/`min` take a NaN to 0 and then clamp it, as `axis` does.
    let f = (x.max(Vec4::ZERO).min(Vec4::ONE) * top).min(Vec4::splat(top));
    let i = f.floor().min(Vec4::splat((n - 2) as f32));
    let w = f - i;
    // i is integral in [0, n − 2]: its value read from the mantissa of 2^23 + i, without
    // the saturating float-to-int conversion of `as` lane by lane.
    const TWO_23: f32 = 8_388_608.0;
    let biased = (i + Vec4::splat(TWO_23)).to_array();
    (biased.map(|b| (b.to_bits() - TWO_23.to_bits()) as usize), w)
}

/// The floor of a log table (1e-12 of each lane's largest texel, never below 1e-30) and the
/// mask of the lanes that hold anything.
fn log_floor(data: &[Vec4]) -> (Vec4, Vec4) {
    floor_of(data.iter().fold(Vec4::ZERO, |m, v| m.max(*v)))
}

/// [`log_floor`] from the table's largest texel per lane.
fn floor_of(max: Vec4) -> (Vec4, Vec4) {
    let floor = (max * 1e-12).max(Vec4::splat(1e-30));
    let live = Vec4::select(max.cmpgt(Vec4::ZERO), Vec4::ONE, Vec4::ZERO);
    (floor, live)
}

/// `f32::ln` per lane: the tables' logarithms, made once per texel ([`super::medium::ln4`] is
/// the polynomial of the lookups).
#[inline]
pub(super) fn ln_each(v: Vec4) -> Vec4 {
    Vec4::new(v.x.ln(), v.y.ln(), v.z.ln(), v.w.ln())
}

/// `a^(1−w) b^w = a (b/a)^w` per lane where both are positive, the chord elsewhere.
#[inline]
fn geometric_lerp(a: Vec4, b: Vec4, w: f32) -> Vec4 {
    // Both above 1e-30 (the log tables' floor too): the ratio is a normal f32 for the values
    // these tables hold, and [`super::medium::ln4`] needs one.
    let both = a.cmpgt(Vec4::splat(1e-30)) & b.cmpgt(Vec4::splat(1e-30));
    if !both.any() {
        return a.lerp(b, w);
    }
    let safe = |v: Vec4| Vec4::select(both, v, Vec4::ONE);
    let g = a * exp4(super::medium::ln4(safe(b) / safe(a)) * w);
    Vec4::select(both, g, a.lerp(b, w))
}

/// Sizes of a 4-D scattering table. The μ axis holds `mu / 2` ground rays then `mu / 2` sky
/// rays; interpolation never crosses between the halves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Grid4 {
    pub r: usize,
    pub mu: usize,
    pub mu_s: usize,
    pub nu: usize,
    /// How the μs texels are spaced.
    pub sun_axis: SunAxis,
}

/// Where a point falls on a [`Grid4`]: the sixteen texels around it and the weight of the
/// second texel on each axis, the same for every table of that grid (channel groups, Rayleigh
/// and Mie), so the index arithmetic is done once per point and not once per table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Corners {
    /// Index of the first-ν texel of each (r, μ, μs) corner, `[μs][r][μ]`; the second-ν
    /// texel is `dn` further on.
    taps: [usize; 8],
    /// 1, or 0 on a ν axis of one texel.
    dn: usize,
    /// Weights of the second texel along r, μ, μs and ν.
    w: [f32; 4],
}

/// The (r, μ) half of a point's [`Corners`] ([`Grid4::ray_part`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayPart {
    /// Index of the (μs, ν) = (0, 0) texel of each (r, μ) corner, `[r][μ]`.
    base: [usize; 4],
    /// Weights of the second texel along r and μ.
    w: [f32; 2],
}

impl Grid4 {
    /// The corners of the point at unit coordinates (x_μ within the half `ground` picks).
    #[inline]
    pub fn corners(&self, x_r: f64, x_mu: f64, ground: bool, x_mu_s: f64, x_nu: f64) -> Corners {
        self.corners_on(&self.ray_part(x_r, x_mu, ground), x_mu_s, x_nu)
    }

    /// The (r, μ) part of [`Grid4::corners`], for the points of a ray that are read at many
    /// (μs, ν): the first texel's index of each (r, μ) corner and the two weights.
    #[inline]
    pub fn ray_part(&self, x_r: f64, x_mu: f64, ground: bool) -> RayPart {
        let half = self.half_mu();
        let (m0, m1, wm) = axis(x_mu, half);
        let offset = if ground { 0 } else { half };
        let (m0, m1) = (m0 + offset, m1 + offset);
        let (r0, r1, wr) = axis(x_r, self.r);
        let at = |ir: usize, im: usize| self.index(ir, im, 0, 0);
        RayPart {
            base: [at(r0, m0), at(r0, m1), at(r1, m0), at(r1, m1)],
            w: [wr, wm],
        }
    }

    /// [`Grid4::corners`] of a point whose (r, μ) part is `ray`: the same corners, with only
    /// the sun's two axes mapped.
    #[inline]
    pub fn corners_on(&self, ray: &RayPart, x_mu_s: f64, x_nu: f64) -> Corners {
        let (s0, s1, ws) = axis(x_mu_s, self.mu_s);
        let (n0, n1, wn) = axis(x_nu, self.nu);
        let (a, b) = (s0 * self.nu + n0, s1 * self.nu + n0);
        let [c0, c1, c2, c3] = ray.base;
        Corners {
            taps: [
                c0 + a,
                c1 + a,
                c2 + a,
                c3 + a,
                c0 + b,
                c1 + b,
                c2 + b,
                c3 + b,
            ],
            dn: n1 - n0,
            w: [ray.w[0], ray.w[1], ws, wn],
        }
    }

    /// The sun's half of [`Grid4::corners_on`] for four suns at once, from f32 coordinates:
    /// where each falls on a table's (μs, ν) slice ([`Table4::ray_slice`]).
    #[inline]
    pub fn sun_parts4(&self, x_mu_s: Vec4, x_nu: Vec4) -> [SunPart; 4] {
        let (s0, ws) = axis4(x_mu_s, self.mu_s);
        let (n0, wn) = axis4(x_nu, self.nu);
        let (ws, wn) = (ws.to_array(), wn.to_array());
        // A row of a grid has far fewer than 2^32 cells.
        std::array::from_fn(|l| SunPart {
            first: (s0[l] * self.nu + n0[l]) as u32,
            w: [ws[l], wn[l]],
        })
    }

    pub fn cells(&self) -> usize {
        self.r * self.mu * self.mu_s * self.nu
    }

    pub fn half_mu(&self) -> usize {
        self.mu / 2
    }

    /// Layout `[r][μ][μs][ν]`: one (r, μ) row holds every (μs, ν) for that ray, which is how
    /// the integrators produce them.
    #[inline]
    pub fn index(&self, ir: usize, imu: usize, imu_s: usize, inu: usize) -> usize {
        ((ir * self.mu + imu) * self.mu_s + imu_s) * self.nu + inu
    }

    pub fn row_len(&self) -> usize {
        self.mu_s * self.nu
    }

    /// Unit coordinate of texel `i` on an axis of `n` texels.
    #[inline]
    pub fn unit(i: usize, n: usize) -> f64 {
        if n <= 1 {
            0.0
        } else {
            i as f64 / (n - 1) as f64
        }
    }
}

/// Where a sun direction falls on a table's (μs, ν) slice ([`Grid4::sun_parts4`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SunPart {
    /// The first texel; the second along μs and ν are the slice's `ds` and `dn` further on
    /// (the same for every sun of a grid), so that a gathering may keep its parts compact.
    first: u32,
    /// Weights of the second texel along μs and ν.
    w: [f32; 2],
}

/// A table's (μs, ν) slice at one point, interpolated in (r, μ) ([`Table4::ray_slice`]).
#[derive(Clone, Debug, Default)]
pub struct Slice {
    texels: Vec<Vec4>,
    /// Offsets of the second texel along μs and along ν (0 on an axis of one texel).
    ds: usize,
    dn: usize,
}

impl Slice {
    /// Bilinear in (μs, ν): what [`Table4::sample_at`] gives of a linear table at the corners
    /// of the slice's point and this sun, up to the rounding of the other order of the
    /// interpolation (along r and μ first, here).
    #[inline]
    pub fn sample(&self, p: &SunPart) -> Vec4 {
        let (ds, dn) = (self.ds, self.dn);
        // The four texels from one slice of the slice: one bounds check.
        let q = &self.texels[p.first as usize..][..ds + dn + 1];
        let [ws, wn] = p.w;
        let lo = q[0].lerp(q[dn], wn);
        let hi = q[ds].lerp(q[ds + dn], wn);
        lo.lerp(hi, ws)
    }
}

/// A 4-D table over (r, μ, μs, ν) in unit coordinates, with the ground/sky split on μ.
#[derive(Clone, Debug)]
pub struct Table4 {
    pub grid: Grid4,
    pub data: Vec<Vec4>,
    /// `true` when the texels hold `ln(L / d)`, d the ray's length (see [`Table4::into_log`]).
    pub log: bool,
    /// Per lane, 1 where the table holds anything, 0 for empty (padding) lanes.
    pub live: Vec4,
    /// `true` when a linear table is read geometrically along μs.
    pub geometric_mu_s: bool,
}

impl Table4 {
    /// One table per channel group from rows laid out `[row][group][cell]` (each group's row
    /// of [`Grid4::row_len`] cells beside the others'), as integrals that share each row's
    /// geometry over the groups fill them.
    pub fn split_groups(grid: Grid4, all: &[Vec4], groups: usize) -> Vec<Table4> {
        let row_len = grid.row_len();
        (0..groups)
            .map(|k| {
                let mut t = Table4::zeros(grid);
                for (chunk, row) in t.data.chunks_mut(row_len).zip(all.chunks(row_len * groups)) {
                    chunk.copy_from_slice(&row[k * row_len..(k + 1) * row_len]);
                }
                t
            })
            .collect()
    }
    pub fn zeros(grid: Grid4) -> Table4 {
        Table4 {
            grid,
            data: vec![Vec4::ZERO; grid.cells()],
            log: false,
            live: Vec4::ONE,
            geometric_mu_s: false,
        }
    }

    /// [`Table4::zeros`] written by every thread: a full set's single-scattering table is
    /// 16 MB, whose pages are first touched here.
    pub fn zeros_parallel(grid: Grid4) -> Table4 {
        let mut data = Vec::with_capacity(grid.cells());
        data.par_extend(rayon::iter::repeat_n(Vec4::ZERO, grid.cells()));
        Table4 {
            grid,
            data,
            log: false,
            live: Vec4::ONE,
            geometric_mu_s: false,
        }
    }

    /// This table, read geometrically along μs where `on` ([`Table4::geometric_mu_s`]).
    pub fn with_geometric_mu_s(mut self, on: bool) -> Table4 {
        self.geometric_mu_s = on;
        self
    }

    /// Stores `ln(max(L / d, floor))` instead of L, where `d = row_length(ir, imu)` is the
    /// length of the texel's ray and `floor = 1e-12 ·` the largest value of each lane.
    ///
    /// Interpolation becomes geometric, which follows radiance that falls exponentially (the
    /// sun sinking below the horizon in twilight, views grazing the horizon) instead of bending
    /// it into piecewise-linear steps. Dividing by the ray length first removes the exact zeros
    /// of zero-length rays (the ground seen from the ground, the sky from the top), so the
    /// geometric mean never collapses towards them; lookups multiply the length back.
    pub fn into_log(mut self, row_length: impl Fn(usize, usize) -> f64 + Sync) -> Table4 {
        if self.log {
            return self;
        }
        let g = self.grid;
        let row = g.row_len();
        // Row by row in parallel (a full set's single scattering is 1 M texels per table);
        // the floor is a maximum, the same whatever the order.
        self.data
            .par_chunks_mut(row)
            .enumerate()
            .for_each(|(i, cells)| {
                let inv = (1.0 / row_length(i / g.mu, i % g.mu)) as f32;
                for v in cells {
                    *v *= inv;
                }
            });
        let max = self
            .data
            .par_chunks(row)
            .map(|cells| cells.iter().fold(Vec4::ZERO, |m, v| m.max(*v)))
            .reduce(|| Vec4::ZERO, Vec4::max);
        let (floor, live) = floor_of(max);
        // Four lanes at a time by the polynomial of the lookups (within 2 ulp of `f32::ln`):
        // a full set's single-scattering tables are millions of texels, and libm's `logf`
        // lane by lane was a visible part of its build (docs/accuracy.md). Every lane is
        // positive and normal here.
        self.data.par_chunks_mut(row).for_each(|cells| {
            for v in cells {
                *v = super::medium::ln4(v.max(floor));
            }
        });
        self.log = true;
        self.live = live;
        // A log table is geometric along every axis; reading its logarithms geometrically
        // along μs again would be wrong.
        self.geometric_mu_s = false;
        self
    }

    /// Quadrilinear interpolation. `x_mu` is the unit coordinate within the half chosen by
    /// `ground` (the caller decides which half; it is never recomputed from a rounded μ).
    /// A log table answers `L / d` (per unit ray length): see [`super::coords::Lookup`].
    #[inline]
    pub fn sample(&self, x_r: f64, x_mu: f64, ground: bool, x_mu_s: f64, x_nu: f64) -> Vec4 {
        self.sample_at(&self.grid.corners(x_r, x_mu, ground, x_mu_s, x_nu))
    }

    /// [`Table4::sample`] at corners made on this table's grid ([`Grid4::corners`]).
    #[inline]
    pub fn sample_at(&self, c: &Corners) -> Vec4 {
        // One branch per lookup, not per plane: the linear path stays as it was.
        let v = if self.geometric_mu_s {
            self.interpolate_geometric_mu_s(c)
        } else {
            self.interpolate(c)
        };
        if self.log { exp4(v) * self.live } else { v }
    }

    /// The (μs, ν) slice of a linear table at the point whose (r, μ) part is `ray`, into
    /// `out`: one bilinear step per texel of the slice, after which every sun at that point
    /// costs a bilinear step in (μs, ν) ([`Slice::sample`]) instead of a quadrilinear one.
    /// Only for linear tables (an order's density): a table read in log or geometrically
    /// along μs is not linear in its texels.
    pub fn ray_slice(&self, ray: &RayPart, out: &mut Slice) {
        debug_assert!(
            !self.log && !self.geometric_mu_s,
            "a slice of a linear table"
        );
        let n = self.grid.row_len();
        let [wr, wm] = ray.w;
        let row = |k: usize| &self.data[ray.base[k]..ray.base[k] + n];
        let (a, b, c, d) = (row(0), row(1), row(2), row(3));
        out.ds = usize::from(self.grid.mu_s > 1) * self.grid.nu;
        out.dn = usize::from(self.grid.nu > 1);
        out.texels.clear();
        out.texels.extend(
            a.iter()
                .zip(b)
                .zip(c.iter().zip(d))
                .map(|((a, b), (c, d))| a.lerp(*b, wm).lerp(c.lerp(*d, wm), wr)),
        );
    }

    /// Corner `k` of `c` interpolated along ν.
    #[inline(always)]
    fn pair(&self, c: &Corners, k: usize) -> Vec4 {
        let t = c.taps[k];
        self.data[t].lerp(self.data[t + c.dn], c.w[3])
    }

    /// Quadrilinear interpolation of the texels: along ν, μs, μ, then r.
    #[inline(always)]
    fn interpolate(&self, c: &Corners) -> Vec4 {
        let [wr, wm, ws, _] = c.w;
        let plane = |k: usize| self.pair(c, k).lerp(self.pair(c, k + 4), ws);
        let lo = plane(0).lerp(plane(1), wm);
        let hi = plane(2).lerp(plane(3), wm);
        lo.lerp(hi, wr)
    }

    /// Trilinear in (r, μ, ν) at each of the two μs texels, then geometric between them: one
    /// logarithm and one exponential per lookup, not per plane (docs/accuracy.md has the
    /// cost of each).
    #[inline(always)]
    fn interpolate_geometric_mu_s(&self, c: &Corners) -> Vec4 {
        let [wr, wm, ws, _] = c.w;
        let at = |s: usize| {
            let lo = self.pair(c, s).lerp(self.pair(c, s + 1), wm);
            let hi = self.pair(c, s + 2).lerp(self.pair(c, s + 3), wm);
            lo.lerp(hi, wr)
        };
        geometric_lerp(at(0), at(4), ws)
    }

    pub fn bytes(&self) -> usize {
        self.data.len() * std::mem::size_of::<Vec4>()
    }

    pub fn add_assign(&mut self, other: &Table4) {
        for (a, b) in self.data.iter_mut().zip(&other.data) {
            *a += *b;
        }
    }

    pub fn scale(&mut self, k: f32) {
        for a in &mut self.data {
            *a *= k;
        }
    }

    /// Sum of all texels' channels: the L1 norm the order loop compares (linear tables).
    pub fn sum(&self) -> f64 {
        self.data
            .iter()
            .map(|v| (v.x + v.y + v.z + v.w) as f64)
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A table of `grid` whose texel (r, μ, μs, ν) is `texel(ir, imu, imu_s, inu)`.
    fn filled(grid: Grid4, texel: impl Fn(usize, usize, usize, usize) -> Vec4) -> Table4 {
        let mut t = Table4::zeros(grid);
        for ir in 0..grid.r {
            for imu in 0..grid.mu {
                for s in 0..grid.mu_s {
                    for n in 0..grid.nu {
                        t.data[grid.index(ir, imu, s, n)] = texel(ir, imu, s, n);
                    }
                }
            }
        }
        t
    }

    #[test]
    fn interpolation_hits_texels_and_is_linear_between() {
        let grid = Grid4 {
            r: 3,
            mu: 4,
            mu_s: 2,
            nu: 2,
            sun_axis: SunAxis::Twilight,
        };
        let t = filled(grid, |ir, imu, s, n| {
            Vec4::splat((ir * 1000 + imu * 100 + s * 10 + n) as f32)
        });
        // Sky half texel 1 (imu = 3) at r = 1, μs = 1, ν = 0.
        assert_eq!(t.sample(0.5, 1.0, false, 1.0, 0.0).x, 1310.0);
        // Ground half never reads the sky half.
        assert_eq!(t.sample(0.5, 1.0, true, 1.0, 0.0).x, 1110.0);
        // Halfway in ν.
        assert_eq!(t.sample(0.0, 0.0, false, 0.0, 0.5).x, 200.5);
    }

    #[test]
    fn geometric_reading_along_mu_s_follows_an_exponential() {
        let grid = Grid4 {
            r: 2,
            mu: 2,
            mu_s: 2,
            nu: 2,
            sun_axis: SunAxis::Even,
        };
        // e^{−4} at the first μs texel, 1 at the second; lane w is 0 then 1.
        let mut t = filled(grid, |_, _, s, _| {
            if s == 0 {
                Vec4::new((-4.0f32).exp(), 2.0, -1.0, 0.0)
            } else {
                Vec4::new(1.0, 8.0, 3.0, 1.0)
            }
        });
        let chord = t.sample(0.0, 0.0, false, 0.25, 0.0);
        t.geometric_mu_s = true;
        let v = t.sample(0.0, 0.0, false, 0.25, 0.0);
        // e^{−4 · 0.75} on the exponential, 2^{0.75} 8^{0.25} = 2^{1.5} on the other.
        assert!((v.x / (-3.0f32).exp() - 1.0).abs() < 1e-5, "{}", v.x);
        assert!((v.y / 2f32.powf(1.5) - 1.0).abs() < 1e-5, "{}", v.y);
        // A lane that is not positive at both texels keeps the chord.
        assert_eq!((v.z, v.w), (chord.z, chord.w));
        assert!(v.x < chord.x && v.y < chord.y);
    }

    #[test]
    fn a_slice_read_at_four_suns_is_the_quadrilinear_lookup() {
        let grid = Grid4 {
            r: 5,
            mu: 8,
            mu_s: 7,
            nu: 4,
            sun_axis: SunAxis::Even,
        };
        // Smooth but not multilinear, so that a wrong tap or weight shows.
        let t = filled(grid, |ir, imu, s, n| {
            let v = (ir as f32 * 0.7 + imu as f32 * 0.3).sin() + (s * s) as f32 * 0.05 + n as f32;
            Vec4::new(v, 2.0 * v, v * v, 1.0)
        });
        let mut slice = Slice::default();
        for (x_r, x_mu, ground) in [(0.0, 0.0, true), (0.37, 0.81, false), (1.0, 1.0, false)] {
            let ray = grid.ray_part(x_r, x_mu, ground);
            t.ray_slice(&ray, &mut slice);
            let x_mu_s = [0.0f32, 0.42, 0.999, 1.0];
            let x_nu = [0.5f32, 0.0, 1.0, 0.13];
            let parts = grid.sun_parts4(Vec4::from_array(x_mu_s), Vec4::from_array(x_nu));
            for l in 0..4 {
                let want = t.sample_at(&grid.corners_on(&ray, x_mu_s[l] as f64, x_nu[l] as f64));
                let got = slice.sample(&parts[l]);
                assert!(
                    (got - want).abs().max_element() < 1e-5 * want.abs().max_element(),
                    "{got} against {want}"
                );
            }
        }
    }
}
