//! The atmosphere as the LUT integrators see it: density profiles shared by all channels and
//! the coefficients of one group of four channels (SIMD lanes).

use crate::atmosphere::{Atmosphere, DensityProfile};
use glam::Vec4;

/// Which media are present and how their density varies; channel independent.
/// An absent medium is `None` and is never evaluated (docs/design.md §3).
#[derive(Clone, Copy, Debug)]
pub struct Media {
    pub bottom_radius: f64,
    pub rayleigh: Option<DensityProfile>,
    pub mie: Option<DensityProfile>,
    pub ozone: Option<DensityProfile>,
    pub mie_g: f64,
}

/// Column densities (∫ d_j ds, metres) of Rayleigh, Mie and ozone in lanes x, y, z.
pub type Columns = Vec4;

impl Media {
    pub fn new(a: &Atmosphere) -> Media {
        Media {
            bottom_radius: a.bottom_radius,
            rayleigh: a.rayleigh.as_ref().map(|m| m.profile),
            mie: a.mie.as_ref().map(|m| m.profile),
            ozone: a.ozone.as_ref().map(|m| m.profile),
            mie_g: a.mie_g,
        }
    }

    /// Column densities straight up from the ground to the top of `a`, in 256 segments
    /// (exact for an exponential layer, each end evaluated once): what a plan reads of a sky
    /// before any table is built. Summed in double precision.
    pub fn vertical_columns(&self, a: &Atmosphere) -> glam::DVec4 {
        let n = 256;
        let dh = (a.top_radius - a.bottom_radius) / n as f64;
        let mut below = self.profiles_at(0.0);
        let mut column = glam::DVec4::ZERO;
        for i in 1..=n {
            let above = self.profiles_at(dh * i as f64);
            column += self.columns_between(&below, &above, dh).as_dvec4();
            below = above;
        }
        column
    }

    /// Relative densities (Rayleigh, Mie, ozone, 0) at altitude h.
    #[inline]
    pub fn densities(&self, h: f64) -> Vec4 {
        let d = |p: Option<DensityProfile>| p.map_or(0.0, |p| p.density(h) as f32);
        Vec4::new(d(self.rayleigh), d(self.mie), d(self.ozone), 0.0)
    }

    /// Column densities of a straight segment of length `ds` whose ends are at altitudes
    /// `h0`, `h1` (see [`Media::columns_between`]).
    #[inline]
    pub fn segment_columns(&self, h0: f64, h1: f64, ds: f64) -> Columns {
        self.columns_between(&self.profiles_at(h0), &self.profiles_at(h1), ds)
    }

    /// The density profiles at altitude h, as [`Media::columns_between`] reads them at a
    /// segment's ends: a ray's segments share their ends, so each end is evaluated once.
    #[inline]
    pub fn profiles_at(&self, h: f64) -> ProfilesAt {
        let at = |p: Option<DensityProfile>| match p {
            None => (0.0, 0.0),
            Some(DensityProfile::Exponential { scale_height }) => {
                let l = -h / scale_height;
                (l, l.exp())
            }
            Some(t) => (0.0, t.density(h)),
        };
        ProfilesAt([at(self.rayleigh), at(self.mie), at(self.ozone)])
    }

    /// Column densities of a straight segment of length `ds` between two ends. Exponential
    /// profiles are integrated as exponential in the path (exact for a vertical segment,
    /// `ds · (d0 − d1) / ln(d0 / d1)` with the logarithms taken from the altitudes, so a
    /// density that underflows still integrates right); the tent is linear between its
    /// corners and takes the trapezoid rule.
    #[inline]
    pub fn columns_between(&self, a: &ProfilesAt, b: &ProfilesAt, ds: f64) -> Columns {
        let col = |p: Option<DensityProfile>, (l0, d0): (f64, f64), (l1, d1): (f64, f64)| -> f32 {
            match p {
                None => 0.0,
                Some(DensityProfile::Exponential { .. }) => {
                    let dl = l0 - l1;
                    let mean = if dl.abs() > 1e-4 {
                        (d0 - d1) / dl
                    } else {
                        (0.5 * (l0 + l1)).exp()
                    };
                    (mean * ds) as f32
                }
                Some(_) => (0.5 * (d0 + d1) * ds) as f32,
            }
        };
        Vec4::new(
            col(self.rayleigh, a.0[0], b.0[0]),
            col(self.mie, a.0[1], b.0[1]),
            col(self.ozone, a.0[2], b.0[2]),
            0.0,
        )
    }
}

/// Rayleigh, Mie and ozone at one altitude: `(−h/H, e^{−h/H})` for an exponential profile,
/// `(0, d(h))` for the others.
#[derive(Clone, Copy, Debug)]
pub struct ProfilesAt([(f64, f64); 3]);

/// The coefficients of up to four channels, one per SIMD lane; unused lanes are zero.
#[derive(Clone, Copy, Debug)]
pub struct GroupCoefficients {
    /// First channel of the group and how many lanes are real.
    pub first_channel: usize,
    pub lanes: usize,
    pub rayleigh_scattering: Vec4,
    pub mie_scattering: Vec4,
    pub mie_extinction: Vec4,
    pub ozone_absorption: Vec4,
    pub solar_irradiance: Vec4,
    pub ground_albedo: Vec4,
}

impl GroupCoefficients {
    /// The channel groups of an atmosphere: channels 0–3, 4–7, ...
    pub fn groups(a: &Atmosphere) -> Vec<GroupCoefficients> {
        let n = a.channels();
        (0..n.div_ceil(4))
            .map(|g| {
                let first = 4 * g;
                let lanes = (n - first).min(4);
                let lane = |v: &[f64]| {
                    let mut out = [0.0f32; 4];
                    for (k, o) in out.iter_mut().enumerate().take(lanes) {
                        *o = v[first + k] as f32;
                    }
                    Vec4::from_array(out)
                };
                let zero = vec![0.0; n];
                GroupCoefficients {
                    first_channel: first,
                    lanes,
                    rayleigh_scattering: lane(a.rayleigh.as_ref().map_or(&zero, |m| &m.scattering)),
                    mie_scattering: lane(a.mie.as_ref().map_or(&zero, |m| &m.scattering)),
                    mie_extinction: lane(a.mie.as_ref().map_or(&zero, |m| &m.extinction)),
                    ozone_absorption: lane(a.ozone.as_ref().map_or(&zero, |m| &m.extinction)),
                    solar_irradiance: lane(&a.solar_irradiance),
                    ground_albedo: lane(&a.ground_albedo),
                }
            })
            .collect()
    }

    /// Optical depth of a path with the given column densities: `τ = Σ_j βe_j · C_j`.
    #[inline]
    pub fn optical_depth(&self, c: Columns) -> Vec4 {
        self.rayleigh_scattering * c.x + self.mie_extinction * c.y + self.ozone_absorption * c.z
    }

    /// Scattering coefficients (Rayleigh, Mie) at relative densities `d`.
    #[inline]
    pub fn scattering(&self, d: Vec4) -> (Vec4, Vec4) {
        (self.rayleigh_scattering * d.x, self.mie_scattering * d.y)
    }
}

/// `exp(−τ)` lane by lane.
#[inline]
pub fn transmittance_of(tau: Vec4) -> Vec4 {
    exp4(-tau)
}

/// `e^x` on four lanes at once: `e^x = 2^k e^r` with `k = round(x / ln 2)`, `|r| ≤ ln 2 / 2`,
/// and e^r from Cephes' `expf` polynomial (Moshier 1989; relative error below 2e-7, that of
/// f32 itself). Below −87 the answer is 0 rather than a subnormal: nothing here needs
/// transmittances under 1e-38, and subnormal arithmetic is ~100× slower.
#[inline]
pub fn exp4(x: Vec4) -> Vec4 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    // ln 2 split in two so that k · LN2_HI is exact.
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    let xc = x.clamp(Vec4::splat(-87.0), Vec4::splat(88.0));
    let k = (xc * LOG2E).round();
    let r = xc - k * LN2_HI - k * LN2_LO;
    let mut p = Vec4::splat(1.987_569_1e-4);
    for c in [
        1.398_199_9e-3,
        8.333_452e-3,
        4.166_579_6e-2,
        0.166_666_65,
        0.5,
    ] {
        p = p * r + Vec4::splat(c);
    }
    let e_r = p * r * r + r + Vec4::ONE;
    let v = e_r * lanes::pow2(k);
    // NaN stays NaN (the clamp would have hidden it); below the range, 0.
    let v = Vec4::select(x.cmplt(Vec4::splat(-87.0)), Vec4::ZERO, v);
    Vec4::select(x.cmpne(x), x, v)
}

/// `ln x` on four lanes at once, for positive normal x: `x = m 2^e` with m in [√½, √2), and
/// `ln m = 2 artanh s = 2 (s + s³/3 + … + s⁹/9)`, `s = (m − 1)/(m + 1)`, |s| ≤ 0.172, so the
/// series' remainder is below 1e-9; within 2 ulp of `f32::ln` (tested). Not for zero,
/// negative, subnormal or non-finite lanes: callers clamp first.
#[inline]
pub fn ln4(x: Vec4) -> Vec4 {
    let (m, e) = lanes::split(x);
    let e = e - Vec4::splat(127.0);
    // m in [1, 2): halve the upper part so that m is in [√½, √2).
    let high = m.cmpgt(Vec4::splat(std::f32::consts::SQRT_2));
    let m = Vec4::select(high, m * 0.5, m);
    let e = Vec4::select(high, e + Vec4::ONE, e);
    let s = (m - Vec4::ONE) / (m + Vec4::ONE);
    let z = s * s;
    let mut p = Vec4::splat(1.0 / 9.0);
    for c in [1.0 / 7.0, 1.0 / 5.0, 1.0 / 3.0, 1.0] {
        p = p * z + Vec4::splat(c);
    }
    e * std::f32::consts::LN_2 + 2.0 * s * p
}

/// The bit-level steps of [`exp4`] and [`ln4`], with no conversion between floats and
/// integers: Rust's float-to-int `as` saturates lane by lane, which made those conversions a
/// large part of a geometric table lookup (docs/accuracy.md, "Aerial perspective"). A float
/// in [2^23, 2^24) holds its integer part in its mantissa bits, so an integer n < 2^23 is
/// `bits(2^23 + n) − bits(2^23)` and back.
mod lanes {
    use glam::Vec4;

    /// `2^23`: floats from here to `2^24` are the integers, one apart.
    const TWO_23: f32 = 8_388_608.0;

    /// `2^k` per lane for integral k in [−126, 127]: the biased exponent `k + 127` read from
    /// the mantissa of `2^23 + k + 127` and shifted into place (the shift drops `2^23`'s own
    /// exponent bits).
    #[inline(always)]
    pub fn pow2(k: Vec4) -> Vec4 {
        let biased = (k + Vec4::splat(TWO_23 + 127.0)).to_array();
        Vec4::from_array(biased.map(|b| f32::from_bits(b.to_bits() << 23)))
    }

    /// The mantissa with exponent 0 (in [1, 2)) and the biased exponent of each lane, for
    /// positive normal lanes.
    #[inline(always)]
    pub fn split(x: Vec4) -> (Vec4, Vec4) {
        let bits = x.to_array().map(f32::to_bits);
        let m = bits.map(|b| f32::from_bits((b & 0x007f_ffff) | 0x3f80_0000));
        let e = bits.map(|b| f32::from_bits(((b >> 23) & 0xff) | TWO_23.to_bits()));
        (
            Vec4::from_array(m),
            Vec4::from_array(e) - Vec4::splat(TWO_23),
        )
    }
}

/// `(1 − e^{−τ}) / τ` lane by lane, from τ and its transmittance `t = e^{−τ}`: the weight of a
/// segment with constant extinction (∫₀^Δs e^{−μe s} ds = Δs · (1 − e^{−τ}) / τ, τ = μe Δs);
/// → 1 as τ → 0. Below τ = 0.02 the series `1 − τ/2 + τ²/6 − τ³/24` (error < τ⁴/120): in f32,
/// `1 − t` loses `ε / τ` to cancellation (2e-4 relative at τ = 1e-4 with the old 1e-4 cut).
#[inline]
pub fn segment_escape(tau: Vec4, t: Vec4) -> Vec4 {
    // Both branches on all four lanes, then the one each lane needs (the quotient of a lane
    // with τ = 0 is discarded).
    let series =
        Vec4::ONE - tau * (Vec4::splat(0.5) - tau * (Vec4::splat(1.0 / 6.0) - tau * (1.0 / 24.0)));
    Vec4::select(tau.cmplt(Vec4::splat(0.02)), series, (Vec4::ONE - t) / tau)
}

/// Where the weight of a segment lies: the centroid of `e^{−τ(s)}` over it, as a fraction of
/// its length, `f(Δτ) = 1/Δτ − e^{−Δτ} / (1 − e^{−Δτ})` for constant extinction (`t` =
/// e^{−Δτ}). A source linear along the segment contributes its value at that fraction:
/// ½ for a thin segment, one mean free path `1/Δτ` of a thick one.
pub fn segment_centroid(tau: Vec4, t: Vec4) -> Vec4 {
    // 1/2 − Δτ/12 + Δτ³/720 below Δτ = 0.02, where the quotient loses its digits.
    let series = Vec4::splat(0.5) - tau * (Vec4::splat(1.0 / 12.0) - tau * tau * (1.0 / 720.0));
    let exact = Vec4::ONE / tau - t / (Vec4::ONE - t);
    Vec4::select(tau.cmplt(Vec4::splat(0.02)), series, exact)
}

/// Mie work done by this process: texels of Mie tables built and Mie phase-weighted density
/// integrals evaluated. Only tests read it, to show that a sky without Mie does no Mie work.
pub static MIE_WORK: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// Counts `n` units of Mie work.
pub fn count_mie_work(n: usize) {
    MIE_WORK.fetch_add(n as u64, std::sync::atomic::Ordering::Relaxed);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ln4_is_ln_to_f32_precision() {
        let mut worst = 0.0f64;
        // Every lane normal and finite (x · 0.71 ≥ 1.18e-38, x · 1.37 < 3.4e38).
        let mut x = 2e-38f32;
        while x < 2e38 {
            let v = ln4(Vec4::new(x, x * 1.37, x * 0.71, 1.0));
            for (got, x) in v.to_array().into_iter().zip([x, x * 1.37, x * 0.71, 1.0]) {
                let want = (x as f64).ln();
                // Absolute near ln x = 0, relative elsewhere.
                let err = (got as f64 - want).abs() / want.abs().max(1.0);
                worst = worst.max(err);
            }
            x *= 1.013;
        }
        assert!(worst < 3e-7, "worst {worst:e}");
    }

    #[test]
    fn exp4_is_exp_to_f32_precision() {
        let mut worst = 0.0f64;
        let mut x = -87.0f32;
        while x < 88.0 {
            let v = exp4(Vec4::new(x, x * 0.5, -x * 0.25, 0.0));
            for (got, arg) in v.to_array().iter().zip([x, x * 0.5, -x * 0.25, 0.0]) {
                let want = (arg as f64).exp();
                worst = worst.max((*got as f64 / want - 1.0).abs());
            }
            x += 0.0137;
        }
        assert!(worst < 3e-7, "worst relative error {worst:e}");
        // Below the normal range: exactly 0, never a subnormal; NaN stays NaN.
        let v = exp4(Vec4::new(-87.5, -1e4, f32::NEG_INFINITY, f32::NAN));
        assert_eq!(&v.to_array()[..3], &[0.0, 0.0, 0.0]);
        assert!(v.w.is_nan());
    }

    #[test]
    fn segment_escape_is_the_mean_transmittance_of_the_segment() {
        for tau in [0.0f32, 1e-6, 1e-4, 0.01, 0.0199, 0.02, 0.05, 1.0, 30.0] {
            let t = Vec4::splat(tau);
            let got = segment_escape(t, transmittance_of(t)).x as f64;
            let want = if tau == 0.0 {
                1.0
            } else {
                (1.0 - (-(tau as f64)).exp()) / tau as f64
            };
            assert!((got / want - 1.0).abs() < 1e-5, "τ {tau}: {got} vs {want}");
        }
    }
}
