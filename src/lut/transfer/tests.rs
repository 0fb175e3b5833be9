//! The transfer series: its quadrature, its source and its Mie moments.

use super::*;

#[test]
fn the_horizon_quadrature_integrates_polynomials_in_mu() {
    // Both sides of the horizon of a point 20 km up, and the sky hemisphere.
    for (mu_h, lower, whole) in [(-0.0792, true, 4.0 * PI), (0.0, false, 2.0 * PI)] {
        let rings = Rings::new(16, 12, mu_h, lower);
        let (mut w, mut mu2) = (0.0f64, 0.0f64);
        for &ring in &rings.rings {
            for (d, dw) in rings.cells(ring) {
                w += dw as f64;
                mu2 += dw as f64 * (d.z as f64).powi(2);
            }
        }
        assert!((w / whole - 1.0).abs() < 1e-6, "solid angle {w}");
        assert!((rings.total() as f64 / whole - 1.0).abs() < 1e-6);
        // ∫ μ² dω = 4π/3 over the sphere, 2π/3 over a hemisphere. The rings take the
        // midpoint rule, and crowding them at the horizon widens those at the poles:
        // −0.8 % here, a few 0.1 % of order 2's Rayleigh anisotropy, < 0.1 % of the sky.
        assert!((mu2 / (whole / 3.0) - 1.0).abs() < 1e-2, "∫μ² {mu2}");
    }
}

#[test]
fn a_uniform_field_scatters_uniformly() {
    // Moments of L₁ = 1 everywhere: m = 0, M = L₀/3 · I. Rayleigh's order 2 is then L₀/4π
    // in every direction, and so is Mie's (its Legendre terms vanish on a uniform field).
    let shell = Shell::new(6.36e6, 6.42e6, -0.3);
    let t = Transfer {
        shell,
        n_r: 1,
        n_mu_s: 1,
        sun_axis: SunRange::new((-1.0, 1.0), 0.0),
        altitude_slope: 1.0,
        texels: vec![[
            Vec4::ZERO, // ln(L₀/4π) = 0
            Vec4::ZERO,
            Vec4::ZERO,
            Vec4::splat(1.0 / 3.0),
            Vec4::splat(1.0 / 3.0),
            Vec4::splat(1.0 / 3.0),
            Vec4::ZERO,
            Vec4::ZERO,
        ]],
        mie_k: mie_legendre(0.8),
        f_max: 0.0,
    };
    // (μ, μs, ν) of real views: ν = μ μs + sqrt(1 − μ²) sqrt(1 − μs²) cos φ.
    let view = |mu: f64, mu_s: f64, phi: f64| {
        let nu = mu * mu_s + ((1.0 - mu * mu) * (1.0 - mu_s * mu_s)).sqrt() * phi.cos();
        (mu, mu_s, nu)
    };
    for (mu, mu_s, nu) in [
        view(1.0, 0.5, 0.0),
        view(0.0, 0.3, 2.0),
        view(-0.7, 0.9, 1.0),
    ] {
        let s = t.source(6.37e6, mu, mu_s, nu);
        assert!((s.rayleigh.x - 1.0).abs() < 1e-5, "{s:?}");
        assert!((s.mie.x - 1.0).abs() < 1e-5, "{s:?}");
    }
    // Henyey–Greenstein has k_l = g^l; Cornette–Shanks is close to it: k₁ = 0.76 for
    // g = 0.8 by its own mean cosine, 3g(4 + g²) / (5(2 + g²)).
    let (k1, _) = mie_legendre(0.8);
    let mean_cos = 3.0 * 0.8 * (4.0 + 0.64) / (5.0 * (2.0 + 0.64));
    assert!((k1 as f64 - mean_cos).abs() < 1e-3, "k1 {k1} vs {mean_cos}");
}

#[test]
fn the_crowded_azimuths_integrate_the_sun_plane() {
    // ∮ dω = 4π, ∮ x² dω = 4π/3 (x toward the sun's azimuth), ∮ x dω = 0 over the sphere of
    // a point 20 km up: the cells narrow toward φ = 0 but still tile (0, π).
    let rings = Rings::new(16, 12, -0.0792, true);
    let (mut w, mut x, mut x2) = (0.0f64, 0.0f64, 0.0f64);
    for &ring in &rings.rings {
        for (d, dw) in rings.cells(ring) {
            w += dw as f64;
            x += dw as f64 * d.x as f64;
            x2 += dw as f64 * (d.x as f64).powi(2);
        }
    }
    assert!((w / (4.0 * PI) - 1.0).abs() < 1e-6, "solid angle {w}");
    // The midpoint rule on crowded cells: ∮x within 1 % of ∮|x| dω = π², ∮x² within 0.5 %.
    assert!(x.abs() < 1e-2 * PI * PI, "∮x {x}");
    assert!((x2 / (4.0 * PI / 3.0) - 1.0).abs() < 5e-3, "∮x² {x2}");
}

#[test]
fn the_altitude_axis_finds_its_own_rows() {
    // Every row's radius falls on that row (weight 0 on the next, or 1 on the last), for the
    // day's crowded axis, one between and the even one; and the day's axis puts the first
    // row above the ground at (1/(n − 1))² of the atmosphere's thickness.
    let shell = Shell::new(6.36e6, 6.42e6, -0.3);
    for a in [DAY_ALTITUDE_SLOPE, 0.5, 1.0] {
        let t = Transfer {
            shell,
            n_r: 24,
            n_mu_s: 2,
            sun_axis: SunRange::new((0.0, 1.0), 0.0),
            altitude_slope: a,
            texels: Vec::new(),
            mie_k: (0.0, 0.0),
            f_max: 0.0,
        };
        for ir in 0..t.n_r {
            let (r, mu_s) = t.cell(1, ir);
            let (_, (y0, y1, w)) = t.at(r, mu_s);
            let found = if w > 0.5 { y1 } else { y0 };
            assert_eq!(found, ir, "slope {a}: row {ir} at r = {r}");
            assert!(w.min(1.0 - w) < 1e-6, "slope {a}: row {ir} weight {w}");
        }
        let first = t.cell(0, 1).0 - shell.bottom_radius;
        let expect = 60e3 / 23.0 * (a + (1.0 - a) / 23.0);
        assert!((first / expect - 1.0).abs() < 1e-9, "slope {a}: {first} m");
    }
    // Continuous in the sun: even at 6° below the horizon and beyond, the day's at and above
    // the horizon, and in between by a smoothstep.
    assert_eq!(altitude_slope(Some(-0.2)), 1.0);
    assert_eq!(altitude_slope(Some(0.0)), DAY_ALTITUDE_SLOPE);
    assert_eq!(altitude_slope(None), DAY_ALTITUDE_SLOPE);
    let half = altitude_slope(Some(-0.5 * TWILIGHT_DEPTH_SIN));
    assert!((half - 0.5 * (1.0 + DAY_ALTITUDE_SLOPE)).abs() < 1e-12);
}
