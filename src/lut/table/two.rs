//! A 2-D table of four-channel texels with bilinear interpolation: the transmittance and
//! column tables over (μ, r), and the ground irradiance over (μs, r).

use super::{axis, axis4, ln_each, log_floor};
use crate::lut::medium::exp4;
use glam::Vec4;

/// The four texels around a point of a [`Table2`] and its weights ([`Table2::taps`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Taps2 {
    /// Index of the (x0, y0) texel; the others are `dx`, `dy` and both further on.
    first: usize,
    dx: usize,
    dy: usize,
    /// Weights of the second texel along x and y.
    w: [f32; 2],
    /// The table's row length, to check that the taps are read on a table of their size.
    nx: usize,
}

/// Four points' places along a [`Table2`]'s x axis ([`Table2::columns4`]): the first texel
/// of each and the weight of the second.
#[derive(Clone, Copy, Debug)]
pub struct Columns4 {
    x0: [usize; 4],
    wx: Vec4,
}

/// A 2-D table over unit coordinates (x, y), x fastest.
#[derive(Clone, Debug)]
pub struct Table2 {
    pub nx: usize,
    pub ny: usize,
    pub data: Vec<Vec4>,
    /// `true` when the texels hold `ln v` (geometric interpolation; see [`Table2::into_log`]).
    pub log: bool,
    /// Per lane, 1 where the table holds anything and 0 where it is empty (padding lanes of a
    /// channel group): a log table's floor must come back as exactly 0 there, not as a tiny
    /// number that turns subnormal downstream (subnormal f32 arithmetic is ~100× slower).
    pub live: Vec4,
}

impl Table2 {
    pub fn zeros(nx: usize, ny: usize) -> Table2 {
        Table2 {
            nx,
            ny,
            data: vec![Vec4::ZERO; nx * ny],
            log: false,
            live: Vec4::ONE,
        }
    }

    /// Stores `ln(max(v, 1e-12 · max))`: for quantities that fall exponentially along an axis
    /// (ground irradiance as the sun sinks), so that interpolation follows them.
    pub fn into_log(mut self) -> Table2 {
        if self.log {
            return self;
        }
        let (floor, live) = log_floor(&self.data);
        for v in &mut self.data {
            *v = ln_each(v.max(floor));
        }
        self.log = true;
        self.live = live;
        self
    }

    /// Bilinear interpolation at unit coordinates.
    #[inline]
    pub fn sample(&self, x: f64, y: f64) -> Vec4 {
        self.sample_taps(&self.taps(self.row(y), x))
    }

    /// The y axis's part of [`Table2::taps`], for points that share a row coordinate.
    #[inline]
    pub fn row(&self, y: f64) -> (usize, usize, f32) {
        axis(y, self.ny)
    }

    /// Where the point (x, y) falls on this table, the row `(y0, y1, wy)` from
    /// [`Table2::row`]: the same for every table of this size (the channel groups').
    #[inline]
    pub fn taps(&self, (y0, y1, wy): (usize, usize, f32), x: f64) -> Taps2 {
        let (x0, x1, wx) = axis(x, self.nx);
        Taps2 {
            first: y0 * self.nx + x0,
            dx: x1 - x0,
            dy: (y1 - y0) * self.nx,
            w: [wx, wy],
            nx: self.nx,
        }
    }

    /// Where four points fall along x, from f32 coordinates: the first texel of each and
    /// the weight of the second ([`Table2::sample_row4`] reads them on any row).
    #[inline]
    pub fn columns4(&self, x: Vec4) -> Columns4 {
        let (x0, wx) = axis4(x, self.nx);
        Columns4 { x0, wx }
    }

    /// [`Table2::sample_taps`] of four points on the row `(y0, y1, wy)` ([`Table2::row`]) at
    /// the columns `c` ([`Table2::columns4`]), each times its lane of `scale`: the same sums
    /// in the same order, with the two rows sliced once for the four points. Always inlined:
    /// it is the inner step of single scattering, and with several callers the compiler
    /// stopped inlining it (docs/accuracy.md has the cost).
    #[inline(always)]
    pub fn sample_row4(
        &self,
        (y0, y1, wy): (usize, usize, f32),
        c: &Columns4,
        scale: Vec4,
    ) -> [Vec4; 4] {
        let nx = self.nx;
        let (row0, row1) = (&self.data[y0 * nx..][..nx], &self.data[y1 * nx..][..nx]);
        let wx = c.wx.to_array();
        let v: [Vec4; 4] = if nx < 2 {
            // One texel per row (x0 = 0, wx = 0).
            [row0[0].lerp(row1[0], wy); 4]
        } else {
            std::array::from_fn(|l| {
                let i = c.x0[l];
                let (p0, p1) = (&row0[i..i + 2], &row1[i..i + 2]);
                let a = p0[0].lerp(p0[1], wx[l]);
                let b = p1[0].lerp(p1[1], wx[l]);
                a.lerp(b, wy)
            })
        };
        let scale = scale.to_array();
        if self.log {
            std::array::from_fn(|l| exp4(v[l]) * self.live * scale[l])
        } else {
            std::array::from_fn(|l| v[l] * scale[l])
        }
    }

    /// [`Table2::sample`] at taps made on a table of this size.
    #[inline]
    pub fn sample_taps(&self, t: &Taps2) -> Vec4 {
        debug_assert_eq!(t.nx, self.nx, "taps made on a table of another size");
        let at = |i: usize| self.data[i];
        let (i, dx, dy) = (t.first, t.dx, t.dy);
        let a = at(i).lerp(at(i + dx), t.w[0]);
        let b = at(i + dy).lerp(at(i + dy + dx), t.w[0]);
        let v = a.lerp(b, t.w[1]);
        if self.log { exp4(v) * self.live } else { v }
    }

    pub fn bytes(&self) -> usize {
        self.data.len() * std::mem::size_of::<Vec4>()
    }

    /// `self += other` texel by texel (same shape).
    pub fn add_assign(&mut self, other: &Table2) {
        for (a, b) in self.data.iter_mut().zip(&other.data) {
            *a += *b;
        }
    }
}
