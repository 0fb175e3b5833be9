//! The sun's transmittance at one radius for four sun directions at a time, in f32: single
//! scattering reads it at every segment of a ray for every (μs, ν) cell, and the geometry of
//! each read (where the sun sits on the table, how much of its disc is up) cost more than
//! the read itself one lane at a time in f64. The answers are those of
//! [`SunAtRadius::at`](super::SunAtRadius::at) within f32 rounding (test below).

use super::SunTransmittance;
use crate::geometry::mu_s_at;
use crate::lut::segments::Segment;
use crate::lut::table::Columns4;
use glam::Vec4;

/// What [`SunAtRadius4::probes`] needs of one radius: the table's row there, the horizon's
/// cosine and the disc's half width in μs, and the constants of the table's view map.
#[derive(Clone, Copy, Debug)]
pub struct SunAtRadius4<'a> {
    sun: &'a SunTransmittance,
    row: (usize, usize, f32),
    cos_h: f32,
    half_width: f32,
    /// `(r_top² − r²) / r²`: distances to the top in units of r.
    h2: f32,
    /// `d_min / r` and `r / (d_max − d_min)` of the map ([`crate::geometry::param::Shell::unit_from_mu_sky_rho`]).
    d_min: f32,
    scale: f32,
}

/// Four suns' places on the table and their discs' visible fractions (0 for a sun that has
/// set), the same for every channel group of the set.
#[derive(Clone, Copy, Debug)]
pub struct SunProbes4 {
    columns: Columns4,
    pub visible: Vec4,
}

impl SunTransmittance {
    /// [`SunTransmittance::at_radius`] for four suns at a time.
    pub fn at_radius4(&self, r: f64) -> SunAtRadius4<'_> {
        let shell = &self.shell;
        let (rb, rt) = (shell.bottom_radius, shell.top_radius);
        let r = r.min(rt);
        let rho = shell.rho(r);
        let d_min = rt - r;
        let d_max = rho + shell.horizon_length;
        SunAtRadius4 {
            sun: self,
            row: self.table.row(shell.unit_from_r_rho(r, rho)),
            cos_h: if r <= rb { 0.0 } else { (-rho / r) as f32 },
            half_width: ((rb / r).min(1.0) * self.sun_angular_radius) as f32,
            h2: ((rt - r) * (rt + r) / (r * r)) as f32,
            d_min: (d_min / r) as f32,
            scale: if d_max <= d_min {
                0.0
            } else {
                (r / (d_max - d_min)) as f32
            },
        }
    }

    /// `T(x→sun)` times the visible fraction of the disc for the four suns of `p`, made at
    /// `at` by any group's [`SunAtRadius4`] of this set (their tables have one size).
    #[inline(always)]
    pub fn at_probes4(&self, at: &SunAtRadius4, p: &SunProbes4) -> [Vec4; 4] {
        self.table.sample_row4(at.row, &p.columns, p.visible)
    }
}

impl SunTransmittance {
    /// [`SunTransmittance::at_radius4`] at the middle of every segment of a ray.
    pub fn at_segments4(&self, segs: &[Segment]) -> Vec<SunAtRadius4<'_>> {
        segs.iter().map(|s| self.at_radius4(s.r_mid)).collect()
    }
}

/// [`SunTransmittance::probes_along`] for four suns `(μs, ν)` at a time: the suns at the
/// middle of every segment of the ray from radius r, whose radii are `at`
/// ([`SunTransmittance::at_segments4`]), into `out`; `None` where all four have set (such a
/// segment adds nothing).
pub fn probes_along4(
    r: f64,
    suns: [(f64, f64); 4],
    (segs, at): (&[Segment], &[SunAtRadius4]),
    out: &mut Vec<Option<SunProbes4>>,
) {
    out.clear();
    out.extend(segs.iter().zip(at).map(|(s, sun4)| {
        let mu_s = suns.map(|(mu_s, nu)| mu_s_at(r, mu_s, nu, s.d_mid, s.r_mid) as f32);
        let p = sun4.probes(Vec4::from_array(mu_s));
        p.visible.cmpgt(Vec4::ZERO).any().then_some(p)
    }));
}

impl SunAtRadius4<'_> {
    /// Where the four suns of zenith cosines `mu_s` fall on the table, and how much of each
    /// disc is above the horizon (`2 × smoothstep` below it, as `horizon_factor`).
    #[inline(always)]
    pub fn probes(&self, mu_s: Vec4) -> SunProbes4 {
        let x = mu_s - Vec4::splat(self.cos_h);
        let w = self.half_width;
        let below = if w > 0.0 {
            let t = ((x + Vec4::splat(w)) / (2.0 * w)).clamp(Vec4::ZERO, Vec4::ONE);
            2.0 * t * t * (Vec4::splat(3.0) - 2.0 * t)
        } else {
            Vec4::ZERO
        };
        let visible = Vec4::select(x.cmpge(Vec4::ZERO), Vec4::ONE, below);
        // Distance to the top toward the sun, over r.
        let d = crate::geometry::param::distance_to_top4(mu_s, self.h2);
        let x_mu = ((d - Vec4::splat(self.d_min)) * self.scale).clamp(Vec4::ZERO, Vec4::ONE);
        SunProbes4 {
            columns: self.sun.table.columns4(x_mu),
            visible,
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::geometry::param::Shell;
    use crate::lut::table::Table2;
    use crate::lut::transmittance::SunTransmittance;
    use glam::Vec4;

    #[test]
    fn four_suns_at_a_radius_are_the_sun_one_at_a_time() {
        let shell = Shell::new(6_360_000.0, 6_420_000.0, -0.309);
        // A table that changes along both axes and across the horizon texel.
        let (nx, ny) = (64, 16);
        let mut table = Table2::zeros(nx, ny);
        for (i, t) in table.data.iter_mut().enumerate() {
            let (x, y) = ((i % nx) as f32 / 63.0, (i / nx) as f32 / 15.0);
            *t = Vec4::new((-4.0 * x).exp(), 1.0 - 0.5 * x * y, x * x, 1.0);
        }
        let sun = SunTransmittance {
            shell,
            table,
            sun_angular_radius: 0.004_675,
        };
        for r in [
            6_360_000.0,
            6_361_000.0,
            6_380_000.0,
            6_419_000.0,
            6_420_000.0,
        ] {
            let one = sun.at_radius(r);
            let four = sun.at_radius4(r);
            for k in 0..100 {
                let mu_s: [f64; 4] =
                    std::array::from_fn(|l| -0.3 + (4 * k + l) as f64 * 1.3 / 400.0);
                let p = four.probes(Vec4::from_array(mu_s.map(|m| m as f32)));
                let t = sun.at_probes4(&four, &p);
                for (l, &m) in mu_s.iter().enumerate() {
                    let want = one.at(m);
                    let got = if p.visible[l] > 0.0 { t[l] } else { Vec4::ZERO };
                    let err = (got - want).abs().max_element();
                    // f32 rounding of μs moves the steep horizon texel by a few 1e-7.
                    assert!(err < 2e-5, "r {r}, μs {m}: {got} against {want}");
                }
            }
        }
    }
}
