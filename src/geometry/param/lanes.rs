//! The sun's two maps ([`Shell::unit_from_mu_s`], [`unit_from_nu`]) for four directions at
//! once, in f32: the order loop's gathering reads every (μs, ν) cell of a row at every point
//! of its ray, and these maps are most of that read's cost in f64, one lane at a time.
//! Each agrees with its f64 map within a few 1e-7 (tests below); a table of tens of texels
//! per axis does not see it.

#[cfg(test)]
use super::unit_from_nu;
use super::{Shell, SunAxis};
use glam::Vec4;

/// `sqrt` per lane: one SSE instruction where there is SSE (every x86-64), lane by lane
/// elsewhere.
#[inline(always)]
pub fn sqrt4(v: Vec4) -> Vec4 {
    #[cfg(target_arch = "x86_64")]
    {
        // SAFETY: `_mm_sqrt_ps` needs only SSE, which every x86-64 processor has (it is part
        // of the architecture's baseline, which the compiler already assumes for f32 code);
        // it reads and writes registers only.
        Vec4::from(unsafe { std::arch::x86_64::_mm_sqrt_ps(v.into()) })
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        Vec4::from_array(v.to_array().map(f32::sqrt))
    }
}

/// `atan2(y, x) / π` on four lanes for y ≥ 0: the azimuth coordinate of [`super::unit_from_nu`]
/// from the azimuth's sine and cosine up to a common positive factor, `y = s sin φ` and
/// `x = s cos φ = ν − μ μs`, 0 where both vanish (the azimuth undefined). Unlike
/// `acos(x / s)`, whose slope is infinite at ±1, it is as exact in the sun's vertical plane
/// (y = 0, half of a grid's ν texels) as anywhere. The arc tangent is Abramowitz & Stegun
/// 4.4.49 on [0, 1] (within 2e-8 rad) and `π/2 − atan(1/t)` beyond.
#[inline]
pub fn azimuth_unit4(y: Vec4, x: Vec4) -> Vec4 {
    const A: [f32; 8] = [
        -0.333_331_45,
        0.199_935_51,
        -0.142_089,
        0.106_562_64,
        -0.075_289_64,
        0.042_909_614,
        -0.016_165_737,
        0.002_866_225_7,
    ];
    let ax = x.abs();
    let hi = ax.max(y);
    let lo = ax.min(y);
    let defined = hi.cmpgt(Vec4::ZERO);
    let t = lo / Vec4::select(defined, hi, Vec4::ONE);
    // The series' correction is below 1e-24 of t under 1e-8, and t³ of a t under 1e-13 is
    // subnormal, whose arithmetic is ~100× slower: the correction is taken at 1e-8 there.
    let tc = t.max(Vec4::splat(1e-8));
    let t2 = tc * tc;
    let p = A
        .iter()
        .rev()
        .fold(Vec4::ZERO, |acc, &c| acc * t2 + Vec4::splat(c));
    let atan_t = t + Vec4::select(t.cmplt(Vec4::splat(1e-8)), Vec4::ZERO, tc * t2 * p);
    let half_pi = Vec4::splat(std::f32::consts::FRAC_PI_2);
    let phi = Vec4::select(y.cmpgt(ax), half_pi - atan_t, atan_t);
    let phi = Vec4::select(
        x.cmplt(Vec4::ZERO),
        Vec4::splat(std::f32::consts::PI) - phi,
        phi,
    );
    Vec4::select(defined, phi * std::f32::consts::FRAC_1_PI, Vec4::ZERO)
}

/// Distance to the top of the atmosphere along four directions of zenith cosines `mu` from
/// one radius r, over r, with `h2 = (r_top² − r²) / r²`: `−μ + sqrt(μ² + h²)`, taken as
/// `h² / (μ + sqrt(μ² + h²))` where μ > 0, so that neither form cancels.
#[inline]
pub fn distance_to_top4(mu: Vec4, h2: f32) -> Vec4 {
    let h2 = Vec4::splat(h2);
    let root = sqrt4(mu * mu + h2);
    Vec4::select(mu.cmpgt(Vec4::ZERO), h2 / (mu + root), root - mu)
}

/// The constants of the μs map of one [`Shell`] in f32 ([`SunMap4::unit`]).
#[derive(Clone, Copy, Debug)]
pub struct SunMap4 {
    linear: Option<(f32, f32)>,
    /// `(r_top² − r_bottom²) / r_bottom²`: distances in units of the bottom radius.
    h2: f32,
    d_min: f32,
    inv_span: f32,
    inv_big_a: f32,
    mu_s_min: f32,
    inv_linear_span: f32,
    axis: SunAxis,
}

impl Shell {
    /// The μs map of `axis` for four lanes at a time ([`SunMap4::unit`]).
    pub fn sun_map4(&self, axis: SunAxis) -> SunMap4 {
        let rb = self.bottom_radius;
        let h2 = (self.top_radius - rb) * (self.top_radius + rb) / (rb * rb);
        let d_min = (self.top_radius - rb) / rb;
        let d_max = self.horizon_length / rb;
        SunMap4 {
            linear: self
                .mu_s_linear
                .map(|(lo, hi)| (lo as f32, (1.0 / (hi - lo)) as f32)),
            h2: h2 as f32,
            d_min: d_min as f32,
            inv_span: (1.0 / (d_max - d_min)) as f32,
            inv_big_a: (1.0 / self.mu_s_big_a) as f32,
            mu_s_min: self.mu_s_min as f32,
            inv_linear_span: (1.0 / (1.0 - self.mu_s_min)) as f32,
            axis,
        }
    }
}

impl SunMap4 {
    /// [`Shell::unit_from_mu_s`] of the map's axis on four lanes.
    #[inline]
    pub fn unit(&self, mu_s: Vec4) -> Vec4 {
        let clamp = |x: Vec4| x.clamp(Vec4::ZERO, Vec4::ONE);
        if let Some((lo, inv)) = self.linear {
            return clamp((mu_s - Vec4::splat(lo)) * inv);
        }
        // Distance to the top from the ground toward the sun, over the bottom radius.
        let d = distance_to_top4(mu_s, self.h2);
        let a = (d - Vec4::splat(self.d_min)) * self.inv_span;
        let bruneton = clamp((Vec4::ONE - a * self.inv_big_a).max(Vec4::ZERO) / (Vec4::ONE + a));
        match self.axis {
            SunAxis::Twilight => bruneton,
            SunAxis::Even | SunAxis::EvenWithView => {
                let linear = clamp((mu_s - Vec4::splat(self.mu_s_min)) * self.inv_linear_span);
                0.5 * (bruneton + linear)
            }
        }
    }
}

/// The f64 maps, lane by lane: what the tests compare with.
#[cfg(test)]
fn reference(shell: &Shell, axis: SunAxis, mu_s: f64) -> f64 {
    shell.unit_from_mu_s(mu_s, axis)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shells() -> Vec<Shell> {
        vec![
            Shell::new(6_360_000.0, 6_420_000.0, -0.309),
            Shell::new(1e8, 1e8 + 60_000.0, -0.2),
        ]
    }

    #[test]
    fn the_sun_map_on_lanes_is_the_f64_map() {
        for shell in shells() {
            for axis in [SunAxis::Twilight, SunAxis::Even, SunAxis::EvenWithView] {
                let map = shell.sun_map4(axis);
                let mut worst = 0.0f64;
                for k in 0..2001 {
                    let mu_s = -1.0 + 2.0 * k as f64 / 2000.0;
                    let got = map.unit(Vec4::splat(mu_s as f32)).x as f64;
                    worst = worst.max((got - reference(&shell, axis, mu_s)).abs());
                }
                assert!(worst < 1e-6, "{axis:?}: off by {worst:e}");
            }
        }
    }

    #[test]
    fn the_azimuth_on_lanes_is_the_f64_map() {
        // ν over its whole range for each (μ, μs), and the azimuth's sine from it.
        let mut worst = 0.0f64;
        for i in 0..41 {
            let mu = -1.0 + 2.0 * i as f64 / 40.0;
            for j in 0..41 {
                let mu_s = -1.0 + 2.0 * j as f64 / 40.0;
                let s = ((1.0 - mu * mu) * (1.0 - mu_s * mu_s)).max(0.0).sqrt();
                for k in 0..21 {
                    let cos_phi = -1.0 + 2.0 * k as f64 / 20.0;
                    let nu = mu * mu_s + s * cos_phi;
                    let y = s * (1.0 - cos_phi * cos_phi).max(0.0).sqrt();
                    let want = unit_from_nu(nu, mu, mu_s);
                    let got =
                        azimuth_unit4(Vec4::splat(y as f32), Vec4::splat((nu - mu * mu_s) as f32));
                    worst = worst.max((got.x as f64 - want).abs());
                }
            }
        }
        assert!(worst < 1e-6, "off by {worst:e}");
        // Exact in the sun's plane, and 0 where the azimuth is undefined.
        let v = azimuth_unit4(
            Vec4::new(0.0, 0.0, 0.0, 1.0),
            Vec4::new(0.3, -0.3, 0.0, 0.0),
        );
        assert_eq!(v.to_array(), [0.0, 1.0, 0.0, 0.5]);
    }
}
