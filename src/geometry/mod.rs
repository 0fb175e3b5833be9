//! Rays in a spherical shell: distances to the boundary spheres and the horizon.
//!
//! A point is described by its distance `r` from the planet's centre, a direction by
//! `μ = cos(view zenith)`. Along the ray, the distance from the centre after a length `d` is
//! `r_d = sqrt(d² + 2 r μ d + r²)` and the new zenith cosine is `μ_d = (r μ + d) / r_d`
//! (Bruneton 2017, §"Distance to the top atmosphere boundary").
//!
//! Both roots of the quadratic `d² + 2 r μ d + r² − R² = 0` are taken in the form that avoids
//! catastrophic cancellation (`c / q` for the small root), and `R² − r²` is formed as
//! `(R − r)(R + r)`, so that rays from an observer a millimetre above the ground, or exactly at
//! the top, keep their precision.

/// A ray as the tables see it (docs/design.md §2): it starts at distance `r` from the
/// planet's centre with zenith cosine `mu`; the sun's zenith cosine there is `mu_s`, the
/// cosine between the ray and the sun `nu`; `ground` says whether it ends on the ground,
/// decided once from the exact ray and passed down (never recomputed from a rounded μ).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub r: f64,
    pub mu: f64,
    pub mu_s: f64,
    pub nu: f64,
    pub ground: bool,
}

/// Clamps a cosine to [−1, 1].
#[inline]
pub fn clamp_cosine(mu: f64) -> f64 {
    mu.clamp(-1.0, 1.0)
}

/// `sqrt(max(0, x))`: for discriminants that rounding pushes a hair below zero at tangency.
#[inline]
pub fn safe_sqrt(x: f64) -> f64 {
    x.max(0.0).sqrt()
}

/// `acos x` for x in [−1, 1] within 2e-8 rad, a quarter of the library's instructions:
/// `acos x = sqrt(1 − x) Σ a_k x^k` on [0, 1] (Abramowitz & Stegun 4.4.46) and
/// `acos(−x) = π − acos x`. Exact at ±1; for texel coordinates, whose weights are f32.
#[inline]
pub fn acos_poly(x: f64) -> f64 {
    const A: [f64; 8] = [
        1.570_796_305_0,
        -0.214_598_801_6,
        0.088_978_987_4,
        -0.050_174_304_6,
        0.030_891_881_0,
        -0.017_088_125_6,
        0.006_670_090_1,
        -0.001_262_491_1,
    ];
    let a = x.abs().min(1.0);
    let p = A.iter().rev().fold(0.0, |acc, &c| acc * a + c);
    let t = (1.0 - a).sqrt() * p;
    if x < 0.0 { std::f64::consts::PI - t } else { t }
}

/// Discriminant of the ray–sphere quadratic, `r²(μ² − 1) + R²`, arranged as
/// `(R − r)(R + r) + r² μ²` so that it is accurate when r ≈ R.
#[inline]
fn discriminant(r: f64, mu: f64, radius: f64) -> f64 {
    (radius - r) * (radius + r) + r * r * mu * mu
}

/// Distance along (r, μ) to the sphere of `radius` ≥ r, the far (exit) root:
/// `d = −r μ + sqrt(r²(μ² − 1) + R²)`.
#[inline]
pub fn distance_to_outer_sphere(r: f64, mu: f64, radius: f64) -> f64 {
    let disc = safe_sqrt(discriminant(r, mu, radius));
    if mu <= 0.0 {
        (-r * mu + disc).max(0.0)
    } else {
        // d = (R² − r²) / (r μ + sqrt(...)): no cancellation for upward rays.
        ((radius - r) * (radius + r) / (r * mu + disc)).max(0.0)
    }
}

/// Distance along (r, μ) to the sphere of `radius` ≤ r, the near (entry) root:
/// `d = −r μ − sqrt(r²(μ² − 1) + R²)`, as `(r² − R²) / (−r μ + sqrt(...))`.
/// Only meaningful when the ray hits that sphere (see [`ray_hits_sphere`]).
#[inline]
pub fn distance_to_inner_sphere(r: f64, mu: f64, radius: f64) -> f64 {
    let disc = safe_sqrt(discriminant(r, mu, radius));
    let q = -r * mu + disc;
    if q <= 0.0 {
        return 0.0;
    }
    ((r - radius) * (r + radius) / q).max(0.0)
}

/// Whether the ray (r, μ) from a point at r ≥ R hits the sphere of `radius` R:
/// `μ < 0` and `r²(μ² − 1) + R² ≥ 0`.
#[inline]
pub fn ray_hits_sphere(r: f64, mu: f64, radius: f64) -> bool {
    mu < 0.0 && discriminant(r, mu, radius) >= 0.0
}

/// Cosine of the zenith angle of the horizon (the ray tangent to the sphere of `radius`) seen
/// from r ≥ radius: `μ_h = −sqrt(1 − (R/r)²)`.
#[inline]
pub fn horizon_cosine(r: f64, radius: f64) -> f64 {
    if r <= radius {
        return 0.0;
    }
    -safe_sqrt((r - radius) * (r + radius)) / r
}

/// Where a ray from outside a sphere (r > radius) enters it: the distance to the entry point
/// and the zenith cosine there, `(r μ + d) / radius`; `None` when the ray misses it.
#[inline]
pub fn entry_into_sphere(r: f64, mu: f64, radius: f64) -> Option<(f64, f64)> {
    if !ray_hits_sphere(r, mu, radius) {
        return None;
    }
    let d = distance_to_inner_sphere(r, mu, radius);
    Some((d, ((r * mu + d) / radius).clamp(-1.0, 1.0)))
}

/// Radius after travelling `d` along (r, μ): `r_d = sqrt(d² + 2 r μ d + r²)`.
#[inline]
pub fn radius_at(r: f64, mu: f64, d: f64) -> f64 {
    safe_sqrt(d * d + 2.0 * r * mu * d + r * r)
}

/// Zenith cosine after travelling `d` along (r, μ), at radius `r_d`: `(r μ + d) / r_d`.
#[inline]
pub fn mu_at(r: f64, mu: f64, d: f64, r_d: f64) -> f64 {
    if r_d <= 0.0 {
        return 1.0;
    }
    clamp_cosine((r * mu + d) / r_d)
}

/// Sun zenith cosine after travelling `d` along a ray with sun–view cosine ν:
/// `μs_d = (r μs + d ν) / r_d`.
#[inline]
pub fn mu_s_at(r: f64, mu_s: f64, nu: f64, d: f64, r_d: f64) -> f64 {
    if r_d <= 0.0 {
        return mu_s;
    }
    clamp_cosine((r * mu_s + d * nu) / r_d)
}

/// Direction from (zenith θ, azimuth φ) in the observer frame (+Y up, −Z north, +X east,
/// azimuth clockwise from north): `(sinθ sinφ, cosθ, −sinθ cosφ)`.
pub fn direction_from_angles(zenith_rad: f64, azimuth_rad: f64) -> [f64; 3] {
    let (st, ct) = zenith_rad.sin_cos();
    let (sp, cp) = azimuth_rad.sin_cos();
    [st * sp, ct, -st * cp]
}

pub mod param;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_polynomial_arc_cosine_is_within_its_bound() {
        for i in 0..=20_000 {
            let x = -1.0 + i as f64 / 10_000.0;
            let err = (acos_poly(x) - x.acos()).abs();
            assert!(err < 2.5e-8, "{x}: {err:e}");
        }
        assert_eq!(acos_poly(1.0), 0.0);
        assert_eq!(acos_poly(-1.0), std::f64::consts::PI);
    }

    const RB: f64 = 6_360_000.0;
    const RT: f64 = 6_420_000.0;

    #[test]
    fn vertical_distances_are_exact() {
        assert_eq!(distance_to_outer_sphere(RB, 1.0, RT), RT - RB);
        assert_eq!(distance_to_inner_sphere(RT, -1.0, RB), RT - RB);
        let r = RB + 0.001;
        assert!((distance_to_inner_sphere(r, -1.0, RB) - 0.001).abs() < 1e-9);
    }

    #[test]
    fn horizon_ray_is_tangent() {
        let r = RB + 1000.0;
        let mu = horizon_cosine(r, RB);
        // Distance to the tangent point: sqrt(r² − R²).
        let d = ((r - RB) * (r + RB)).sqrt();
        let rd = radius_at(r, mu, d);
        assert!((rd - RB).abs() < 1e-3, "{}", rd - RB);
        assert!(ray_hits_sphere(r, mu - 1e-12, RB));
        assert!(!ray_hits_sphere(r, mu + 1e-9, RB));
    }

    #[test]
    fn a_millimetre_above_the_ground_looking_down_keeps_precision() {
        let r = RB + 1e-3;
        let d = distance_to_inner_sphere(r, -0.5, RB);
        // Near-vertical small distance: d ≈ h / |μ| = 2 mm.
        assert!((d - 2e-3).abs() < 1e-7, "{d}");
    }

    #[test]
    fn directions_follow_the_observer_frame() {
        let east = direction_from_angles(std::f64::consts::FRAC_PI_2, std::f64::consts::FRAC_PI_2);
        assert!((east[0] - 1.0).abs() < 1e-12 && east[1].abs() < 1e-12);
        let north = direction_from_angles(std::f64::consts::FRAC_PI_2, 0.0);
        assert!((north[2] + 1.0).abs() < 1e-12);
    }
}
