//! Maps between physical coordinates (r, μ, μs, ν) and unit table coordinates in [0, 1].
//!
//! The maps are those of Bruneton 2017 (`functions.glsl`, "Precomputation" sections): they put
//! samples where the radiance changes — near the horizon, and near the sun's horizon — and split
//! the view axis into rays that hit the ground and rays that do not, so no interpolation ever
//! mixes the two. Every map comes with its inverse; tests check that they round-trip.

use super::{acos_poly, distance_to_inner_sphere, distance_to_outer_sphere, safe_sqrt};
use std::f64::consts::PI;

mod lanes;
pub use lanes::{SunMap4, azimuth_unit4, distance_to_top4, sqrt4};

/// The spherical shell of an atmosphere and the derived constants the maps need.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shell {
    pub bottom_radius: f64,
    pub top_radius: f64,
    /// `H = sqrt(rt² − rb²)`: the distance to the top along the horizon ray from the ground.
    pub horizon_length: f64,
    /// Lowest sun zenith cosine the scattering tables cover.
    pub mu_s_min: f64,
    /// `A` of the μs map: the normalised distance to the top towards `mu_s_min`.
    mu_s_big_a: f64,
    /// `Some((lo, hi))`: the μs axis is linear over [lo, hi] (a scene's narrow range of sun
    /// angles) instead of Bruneton's map over [mu_s_min, 1].
    mu_s_linear: Option<(f64, f64)>,
    /// `Some(L)`: the altitude axis is placed half by Bruneton's `ρ/H` and half by the optical
    /// depth of an exponential layer of scale `L` ([`Shell::with_rows_by_depth`]).
    rows_by_depth: Option<f64>,
}

impl Shell {
    pub fn new(bottom_radius: f64, top_radius: f64, mu_s_min: f64) -> Shell {
        let horizon_length = safe_sqrt((top_radius - bottom_radius) * (top_radius + bottom_radius));
        let d_min = top_radius - bottom_radius;
        let big_d = distance_to_outer_sphere(bottom_radius, mu_s_min, top_radius);
        Shell {
            bottom_radius,
            top_radius,
            horizon_length,
            mu_s_min,
            mu_s_big_a: (big_d - d_min) / (horizon_length - d_min),
            mu_s_linear: None,
            rows_by_depth: None,
        }
    }

    /// Every field, derived ones included, for the stored form of a set (`lut::stored`):
    /// `(bottom, top, horizon length, mu_s_min, A, linear μs range, depth scale of the rows)`.
    pub fn raw(&self) -> ([f64; 5], Option<(f64, f64)>, Option<f64>) {
        (
            [
                self.bottom_radius,
                self.top_radius,
                self.horizon_length,
                self.mu_s_min,
                self.mu_s_big_a,
            ],
            self.mu_s_linear,
            self.rows_by_depth,
        )
    }

    /// The shell [`Shell::raw`] gave, bit for bit (nothing recomputed).
    pub fn from_raw(
        v: [f64; 5],
        mu_s_linear: Option<(f64, f64)>,
        rows_by_depth: Option<f64>,
    ) -> Shell {
        let [
            bottom_radius,
            top_radius,
            horizon_length,
            mu_s_min,
            mu_s_big_a,
        ] = v;
        Shell {
            bottom_radius,
            top_radius,
            horizon_length,
            mu_s_min,
            mu_s_big_a,
            mu_s_linear,
            rows_by_depth,
        }
    }

    /// The same shell with a linear μs axis over [lo, hi] (lo < hi).
    pub fn with_linear_mu_s(mut self, lo: f64, hi: f64) -> Shell {
        self.mu_s_linear = Some((lo, hi.max(lo + 1e-6)));
        self
    }

    /// `ρ = sqrt(r² − rb²)`: distance to the horizon from radius r.
    #[inline]
    pub fn rho(&self, r: f64) -> f64 {
        safe_sqrt((r - self.bottom_radius) * (r + self.bottom_radius))
    }

    /// The same shell with its altitude rows placed by optical depth as much as by `ρ/H`:
    /// `x_r = ½ ρ/H + ½ (1 − e^{−h/L}) / (1 − e^{−h_top/L})` (h = r − rb), the second term
    /// the share of an exponential layer of scale `L` below h. Bruneton's `ρ/H` is
    /// `√(h/h_top)` on a flat planet and puts a few rows inside a thick layer, across which
    /// its light changes as e^{−τ}; an optically thick sky takes this axis instead
    /// (docs/accuracy.md, "Energy"). `L` > 0.
    pub fn with_rows_by_depth(mut self, scale_m: f64) -> Shell {
        self.rows_by_depth = Some(scale_m.max(1.0));
        self
    }

    /// The scale of [`Shell::with_rows_by_depth`], when the rows are placed so.
    pub fn rows_by_depth(&self) -> Option<f64> {
        self.rows_by_depth
    }

    /// Radius from the unit coordinate `x_r` ([`Shell::unit_from_r`]).
    #[inline]
    pub fn r_from_unit(&self, x_r: f64) -> f64 {
        if self.rows_by_depth.is_some() {
            // The map is increasing in r and cheap; its inverse is needed at table texels only.
            let (mut lo, mut hi) = (self.bottom_radius, self.top_radius);
            for _ in 0..64 {
                let mid = 0.5 * (lo + hi);
                if self.unit_from_r(mid) < x_r {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            return 0.5 * (lo + hi);
        }
        let rho = self.horizon_length * x_r;
        (rho * rho + self.bottom_radius * self.bottom_radius).sqrt()
    }

    /// The altitude coordinate: `x_r = ρ / H` (Bruneton), or its blend with an optical depth
    /// ([`Shell::with_rows_by_depth`]).
    #[inline]
    pub fn unit_from_r(&self, r: f64) -> f64 {
        self.unit_from_r_rho(r, self.rho(r))
    }

    /// [`Shell::unit_from_r`] with `ρ(r)` already known.
    #[inline]
    pub fn unit_from_r_rho(&self, r: f64, rho: f64) -> f64 {
        let x = (rho / self.horizon_length).clamp(0.0, 1.0);
        match self.rows_by_depth {
            None => x,
            Some(scale) => {
                let top = self.top_radius - self.bottom_radius;
                let h = (r - self.bottom_radius).clamp(0.0, top);
                // (1 − e^{−h/L}) / (1 − e^{−h_top/L}), both as expm1 for a thin layer's digits.
                let depth = (-h / scale).exp_m1() / (-top / scale).exp_m1();
                (0.5 * x + 0.5 * depth).clamp(0.0, 1.0)
            }
        }
    }

    /// [`Shell::unit_from_mu_sky`] with `ρ(r)` already known (hot loops fix r per segment).
    #[inline]
    pub fn unit_from_mu_sky_rho(&self, r: f64, rho: f64, mu: f64) -> f64 {
        let d = distance_to_outer_sphere(r, mu, self.top_radius);
        let d_min = self.top_radius - r;
        let d_max = rho + self.horizon_length;
        if d_max <= d_min {
            return 0.0;
        }
        ((d - d_min) / (d_max - d_min)).clamp(0.0, 1.0)
    }

    /// Sky rays (not hitting the ground): `x_μ = (d − d_min) / (d_max − d_min)` with d the
    /// distance to the top, `d_min = rt − r` (straight up) and `d_max = ρ + H` (horizon).
    #[inline]
    pub fn unit_from_mu_sky(&self, r: f64, mu: f64) -> f64 {
        self.unit_from_mu_sky_rho(r, self.rho(r), mu)
    }

    /// Inverse of [`Shell::unit_from_mu_sky`]: `μ = (H² − ρ² − d²) / (2 r d)`.
    #[inline]
    pub fn mu_sky_from_unit(&self, r: f64, x: f64) -> f64 {
        let rho = self.rho(r);
        let d_min = self.top_radius - r;
        let d_max = rho + self.horizon_length;
        let d = d_min + x * (d_max - d_min);
        if d <= 0.0 {
            return 1.0;
        }
        let h = self.horizon_length;
        ((h * h - rho * rho - d * d) / (2.0 * r * d)).clamp(-1.0, 1.0)
    }

    /// Ground rays: `x_μ = (d − d_min) / (d_max − d_min)` with d the distance to the ground,
    /// `d_min = r − rb` (straight down) and `d_max = ρ` (horizon).
    #[inline]
    pub fn unit_from_mu_ground(&self, r: f64, mu: f64) -> f64 {
        let rho = self.rho(r);
        let d = distance_to_inner_sphere(r, mu, self.bottom_radius);
        let d_min = r - self.bottom_radius;
        let d_max = rho;
        if d_max <= d_min {
            return 0.0;
        }
        ((d - d_min) / (d_max - d_min)).clamp(0.0, 1.0)
    }

    /// Inverse of [`Shell::unit_from_mu_ground`]: `μ = −(ρ² + d²) / (2 r d)`.
    #[inline]
    pub fn mu_ground_from_unit(&self, r: f64, x: f64) -> f64 {
        let rho = self.rho(r);
        let d_min = r - self.bottom_radius;
        let d_max = rho;
        let d = d_min + x * (d_max - d_min);
        if d <= 0.0 {
            return -1.0;
        }
        (-(rho * rho + d * d) / (2.0 * r * d)).clamp(-1.0, 1.0)
    }

    /// The view map of a [`SunAxis::EvenWithView`] grid: the mean of Bruneton's (linear in the
    /// distance to the ground or the top) and one linear in μ over the half, from straight
    /// down or up (0) to the horizon (1). Bruneton's map alone puts a near plane-parallel
    /// planet's texels next to the horizon: at radius 1e8 m the first texel past the nadir
    /// seen from 1 km up looks 0.06 below the horizon, and the scattering density,
    /// interpolated in μ between the two, lost 2–3 % of the light it scatters at every
    /// order (docs/accuracy.md, "Energy").
    #[inline]
    pub fn unit_from_mu_even(&self, r: f64, mu: f64, ground: bool) -> f64 {
        let rho = self.rho(r);
        let mu_h = -rho / r;
        let (bruneton, linear) = if ground {
            (self.unit_from_mu_ground(r, mu), (mu + 1.0) / (mu_h + 1.0))
        } else {
            (
                self.unit_from_mu_sky_rho(r, rho, mu),
                (1.0 - mu) / (1.0 - mu_h),
            )
        };
        0.5 * (bruneton + linear.clamp(0.0, 1.0))
    }

    /// Inverse of [`Shell::unit_from_mu_even`], by bisection (it runs once per texel).
    pub fn mu_even_from_unit(&self, r: f64, x: f64, ground: bool) -> f64 {
        let mu_h = -self.rho(r) / r;
        // The map increases toward the horizon: with μ on the ground half, down from μ_h.
        let (mut near, mut far) = if ground { (-1.0, mu_h) } else { (1.0, mu_h) };
        for _ in 0..60 {
            let mid = 0.5 * (near + far);
            if self.unit_from_mu_even(r, mid, ground) < x {
                near = mid;
            } else {
                far = mid;
            }
        }
        0.5 * (near + far)
    }

    /// Sun zenith map of `axis` ([`SunAxis`]); a scene's shell maps its range linearly
    /// whatever the axis.
    #[inline]
    pub fn unit_from_mu_s(&self, mu_s: f64, axis: SunAxis) -> f64 {
        let (twilight, even) = self.units_from_mu_s(mu_s);
        match axis {
            SunAxis::Twilight => twilight,
            SunAxis::Even | SunAxis::EvenWithView => even,
        }
    }

    /// Unit coordinates of μs on both axes, ([`SunAxis::Twilight`], [`SunAxis::Even`]):
    /// with `a` the distance to the top from the ground towards the sun (normalised) and `A`
    /// the same for `mu_s_min`, Bruneton's `x_B = max(1 − a/A, 0) / (1 + a)`, and the mean of
    /// `x_B` and `(μs − mu_s_min) / (1 − mu_s_min)`.
    #[inline]
    pub fn units_from_mu_s(&self, mu_s: f64) -> (f64, f64) {
        if let Some((lo, hi)) = self.mu_s_linear {
            let x = ((mu_s - lo) / (hi - lo)).clamp(0.0, 1.0);
            return (x, x);
        }
        let d_min = self.top_radius - self.bottom_radius;
        let d_max = self.horizon_length;
        let d = distance_to_outer_sphere(self.bottom_radius, mu_s, self.top_radius);
        let a = (d - d_min) / (d_max - d_min);
        let big_a = self.mu_s_big_a;
        let bruneton = ((1.0 - a / big_a).max(0.0) / (1.0 + a)).clamp(0.0, 1.0);
        let linear = ((mu_s - self.mu_s_min) / (1.0 - self.mu_s_min)).clamp(0.0, 1.0);
        (bruneton, 0.5 * (bruneton + linear))
    }

    /// Inverse of [`Shell::unit_from_mu_s`].
    pub fn mu_s_from_unit(&self, x: f64, axis: SunAxis) -> f64 {
        if let Some((lo, hi)) = self.mu_s_linear {
            return lo + x * (hi - lo);
        }
        match axis {
            SunAxis::Twilight => self.mu_s_from_bruneton(x),
            // By bisection: the map increases with μs, and this runs once per texel.
            SunAxis::Even | SunAxis::EvenWithView => {
                let x = x.clamp(0.0, 1.0);
                let (mut lo, mut hi) = (self.mu_s_min, 1.0);
                if x <= 0.0 || x >= 1.0 {
                    return if x <= 0.0 { lo } else { hi };
                }
                for _ in 0..60 {
                    let mid = 0.5 * (lo + hi);
                    if self.unit_from_mu_s(mid, SunAxis::Even) < x {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                0.5 * (lo + hi)
            }
        }
    }

    /// Inverse of Bruneton's map.
    fn mu_s_from_bruneton(&self, x: f64) -> f64 {
        let d_min = self.top_radius - self.bottom_radius;
        let d_max = self.horizon_length;
        let big_a = self.mu_s_big_a;
        let a = (big_a - x * big_a) / (1.0 + x * big_a);
        let d = d_min + a.min(big_a) * (d_max - d_min);
        if d <= 0.0 {
            return 1.0;
        }
        let h = self.horizon_length;
        let rb = self.bottom_radius;
        // From d² + 2 rb μs d + rb² = rt²: μs = (H² − d²) / (2 rb d).
        ((h * h - d * d) / (2.0 * rb * d)).clamp(-1.0, 1.0)
    }
}

/// How a 4-D grid spaces its sun-angle texels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum SunAxis {
    /// Bruneton's map, crowded toward the horizon, where single scattering changes fastest
    /// in twilight (×5 per texel at sun 95° even so).
    Twilight,
    /// The mean of Bruneton's map and a linear one, for multiple scattering. Bruneton's map
    /// alone leaves day almost without texels: of 16, one interval spans μs ∈ [0.55, 1]
    /// (zenith angles 0°–57°), and a sun at 40° sits halfway across it. The mean keeps half of
    /// the twilight crowding and gives day a texel about every 0.17 of μs. Single scattering
    /// keeps Bruneton's map, which its twilight needs (docs/accuracy.md, design).
    Even,
    /// [`SunAxis::Even`], and the view axis mixed with a linear one as well
    /// ([`Shell::unit_from_mu_even`]): the multiple-scattering grid of a sky without a
    /// forward-lobe grid (`QualitySpec::multiple_grid`). A hazy sky keeps Bruneton's view
    /// axis: with this one its horizon seen from 10 m came out 5–7 % high (docs/accuracy.md,
    /// "Energy").
    EvenWithView,
}

/// Unit coordinate of ν = cos(view, sun) for a view at zenith cosine μ and the sun at μs:
/// the azimuth of the view about the zenith, measured from the sun, over π,
/// `x = acos((ν − μ μs) / sqrt((1 − μ²)(1 − μs²))) / π`.
///
/// Only ν ∈ [μ μs − s, μ μs + s] (s the square root) can occur for a given μ and μs, so a
/// grid linear in ν over [−1, 1] (Bruneton 2017) wastes most of its texels at the horizon
/// and clamps the rest onto the ends of the range: with 4 texels, a horizontal view under a
/// sun at 40° sees two texels inside its range and the end ones moved onto it
/// (docs/accuracy.md, design). In azimuth every texel lies inside the range. Where the
/// azimuth is undefined (μ or μs = ±1) every ν is the same and x = 0.
#[inline]
pub fn unit_from_nu(nu: f64, mu: f64, mu_s: f64) -> f64 {
    let s = azimuth_scale(mu, mu_s);
    if s < 1e-12 {
        return 0.0;
    }
    acos_poly((nu - mu * mu_s) / s) / PI
}

/// Inverse of [`unit_from_nu`]: `ν = μ μs + sqrt((1 − μ²)(1 − μs²)) cos(π x)`.
#[inline]
pub fn nu_from_unit(x: f64, mu: f64, mu_s: f64) -> f64 {
    nu_from_azimuth(azimuth_scale(mu, mu_s), (PI * x).cos(), mu, mu_s)
}

/// `s = sqrt((1 − μ²)(1 − μs²))`: the product of the view's and the sun's sines, which scales
/// the azimuth's cosine into ν ([`unit_from_nu`]).
#[inline]
pub fn azimuth_scale(mu: f64, mu_s: f64) -> f64 {
    ((1.0 - mu * mu) * (1.0 - mu_s * mu_s)).max(0.0).sqrt()
}

/// ν of the azimuth whose cosine is `cos_azimuth`, with `s` the [`azimuth_scale`] of μ and
/// μs: [`nu_from_unit`] for loops that know the cosine already.
#[inline]
pub fn nu_from_azimuth(s: f64, cos_azimuth: f64, mu: f64, mu_s: f64) -> f64 {
    (mu * mu_s + s * cos_azimuth).clamp(-1.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shell() -> Shell {
        Shell::new(6_360_000.0, 6_420_000.0, -0.309)
    }

    #[test]
    fn the_even_view_map_round_trips_and_spreads_the_vertical() {
        for s in [shell(), Shell::new(1e8, 1e8 + 60_000.0, -0.2)] {
            for &h in &[10.0, 1000.0, 30_000.0, 60_000.0] {
                let r = s.bottom_radius + h;
                for ground in [true, false] {
                    for &x in &[0.0, 0.1, 0.37, 0.5, 0.9, 1.0] {
                        let mu = s.mu_even_from_unit(r, x, ground);
                        let back = s.unit_from_mu_even(r, mu, ground);
                        assert!(
                            (back - x).abs() < 1e-7,
                            "{h} m {ground} {x}: μ {mu} → {back}"
                        );
                    }
                    // A fifth of the texels at least lie within 60° of straight down or up
                    // (Bruneton's map alone: under 2 % on the plane-parallel planet).
                    let x60 = s.unit_from_mu_even(r, if ground { -0.5 } else { 0.5 }, ground);
                    assert!(x60 > 0.2, "{h} m, ground {ground}: {x60}");
                }
            }
        }
    }

    #[test]
    fn rows_placed_by_depth_round_trip_and_crowd_into_the_layer() {
        for base in [shell(), Shell::new(1e8, 1e8 + 60_000.0, -0.2)] {
            let s = base.with_rows_by_depth(3000.0);
            let mut last = -1.0;
            for i in 0..=20 {
                let x = i as f64 / 20.0;
                let r = s.r_from_unit(x);
                assert!(r > last, "the axis rises");
                last = r;
                assert!((s.unit_from_r(r) - x).abs() < 1e-9, "{x}: {r}");
            }
            assert_eq!(s.unit_from_r(s.bottom_radius), 0.0);
            assert_eq!(s.unit_from_r(s.top_radius), 1.0);
            // Below 3 km: a quarter of the rows of Bruneton's map (ρ/H ≈ √(h/60 km) on the
            // flat planet), over two fifths here.
            let h3 = s.bottom_radius + 3000.0;
            assert!(base.unit_from_r(h3) < 0.25);
            assert!(s.unit_from_r(h3) > 0.4, "{}", s.unit_from_r(h3));
            // The stored form keeps it.
            let (v, linear, depth) = s.raw();
            assert_eq!(Shell::from_raw(v, linear, depth), s);
        }
    }

    #[test]
    fn maps_round_trip() {
        let s = shell();
        for &x in &[0.0, 0.1, 0.37, 0.5, 0.9, 1.0] {
            let r = s.r_from_unit(x);
            assert!((s.unit_from_r(r) - x).abs() < 1e-9);
            for &y in &[0.0, 0.2, 0.5, 0.77, 1.0] {
                let mu = s.mu_sky_from_unit(r, y);
                assert!(
                    (s.unit_from_mu_sky(r, mu) - y).abs() < 1e-6,
                    "sky x={x} y={y}"
                );
                if x > 0.0 {
                    let mu = s.mu_ground_from_unit(r, y);
                    assert!((s.unit_from_mu_ground(r, mu) - y).abs() < 1e-6, "ground");
                }
            }
            for axis in [SunAxis::Twilight, SunAxis::Even] {
                let mu_s = s.mu_s_from_unit(x, axis);
                assert!((s.unit_from_mu_s(mu_s, axis) - x).abs() < 1e-9, "{axis:?}");
                assert!((s.mu_s_from_unit(0.0, axis) - (-0.309)).abs() < 1e-9);
                assert!((s.mu_s_from_unit(1.0, axis) - 1.0).abs() < 1e-9);
            }
        }
        // Of 16 texels, Bruneton's map puts one at μs > 0.6 (the sun within 53° of the
        // zenith), the even axis three.
        let day = |axis| {
            (0..16)
                .filter(|&i| s.mu_s_from_unit(i as f64 / 15.0, axis) > 0.6)
                .count()
        };
        assert_eq!(day(SunAxis::Twilight), 1);
        assert_eq!(day(SunAxis::Even), 3);
    }

    /// Every ν texel lies inside the range μ and μs allow, the ends of the axis are the ends
    /// of the range (toward and away from the sun), and the map inverts.
    #[test]
    fn nu_axis_spans_the_azimuths_of_the_view() {
        for &(mu, mu_s) in &[(0.0, 0.766), (0.3, -0.1), (-0.8, 0.2), (0.999, 0.5)] {
            let s = ((1.0f64 - mu * mu) * (1.0 - mu_s * mu_s)).sqrt();
            assert!((nu_from_unit(0.0, mu, mu_s) - (mu * mu_s + s)).abs() < 1e-12);
            assert!((nu_from_unit(1.0, mu, mu_s) - (mu * mu_s - s)).abs() < 1e-12);
            for &x in &[0.0, 0.25, 0.5, 0.9, 1.0] {
                let nu = nu_from_unit(x, mu, mu_s);
                assert!(nu >= mu * mu_s - s - 1e-12 && nu <= mu * mu_s + s + 1e-12);
                assert!(
                    (unit_from_nu(nu, mu, mu_s) - x).abs() < 1e-6,
                    "x {x} μ {mu}"
                );
            }
        }
        // The zenith view: every azimuth is the same ν.
        assert_eq!(unit_from_nu(0.3, 1.0, 0.3), 0.0);
        assert!((nu_from_unit(0.7, 1.0, 0.3) - 0.3).abs() < 1e-12);
    }
}
