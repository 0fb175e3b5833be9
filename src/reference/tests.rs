//! Tests of the reference against closed forms and against itself.
#![allow(clippy::needless_range_loop)]

use super::*;
use crate::atmosphere::{AtmosphereParams, AtmosphereSpec, MieParams, OzoneParams, RayleighParams};
use std::f64::consts::PI;
use std::time::Instant;

pub(super) const R: f64 = 6_360_000.0;
pub(super) const TOP: f64 = 6_420_000.0;
pub(super) const RAYLEIGH: [f64; 3] = [5.802e-6, 13.558e-6, 33.1e-6];

pub(super) fn base(bottom: f64, top: f64, albedo: f64) -> AtmosphereParams {
    AtmosphereParams {
        bottom_radius_m: bottom,
        top_radius_m: top,
        wavelengths_nm: vec![680.0, 550.0, 440.0],
        solar_irradiance: vec![1.474, 1.8504, 1.91198],
        sun_angular_radius_rad: 0.004675,
        ground_albedo: vec![albedo; 3],
        rayleigh: None,
        mie: None,
        ozone: None,
    }
}

pub(super) fn rayleigh(scale: f64, h: f64) -> Option<RayleighParams> {
    Some(RayleighParams {
        scattering_per_m: RAYLEIGH.iter().map(|b| b * scale).collect(),
        scale_height_m: h,
    })
}

pub(super) fn build(p: &AtmosphereParams) -> Atmosphere {
    Atmosphere::new(p).expect("valid test atmosphere")
}

pub(super) fn earth() -> Atmosphere {
    Atmosphere::from_spec(&AtmosphereSpec::Preset {
        preset: "earth".into(),
    })
    .expect("earth preset")
}

pub(super) fn opts(paths: usize, seed: u64, max_orders: Option<u32>) -> ReferenceOptions {
    ReferenceOptions {
        paths,
        seed,
        max_orders,
        ..ReferenceOptions::default()
    }
}

pub(super) fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

pub(super) fn sun_at(zenith_deg: f64) -> [f64; 3] {
    let t = zenith_deg.to_radians();
    [t.sin(), t.cos(), 0.0]
}

#[test]
fn gauss_kronrod_is_exact_for_polynomials_and_adapts_to_thin_layers() {
    let mut f = |x: f64, o: &mut [f64]| {
        o[0] = x.powi(20);
        o[1] = (-x / 50.0).exp();
    };
    let (mut v, mut e, mut s) = ([0.0; 2], [0.0; 2], [0.0; 4]);
    quadrature::gk15(&mut f, 0.0, 1.0, &mut v, &mut e, &mut s);
    assert!(rel(v[0], 1.0 / 21.0) < 1e-13, "{}", v[0]);
    // A 50 m scale height over 100 km, from one panel.
    let p = quadrature::integrate(f, &[0.0, 1e5], 2, 1e-10, 0.0, 1000);
    let t = p.total();
    assert!(
        rel(t[1], 50.0 * (1.0 - (-2000.0f64).exp())) < 1e-9,
        "{}",
        t[1]
    );
}

#[test]
fn empty_atmosphere_is_dark_and_transparent() {
    let atm = build(&base(R, TOP, 0.3));
    let o = opts(64, 1, None);
    for view in [[0.0, 1.0, 0.0], [0.6, 0.8, 0.0], [1.0, 0.0, 0.0]] {
        let r = radiance(&atm, R + 10.0, view, sun_at(30.0), &o);
        assert!(
            r.radiance.iter().chain(&r.std_error).all(|&v| v == 0.0),
            "{r:?}"
        );
    }
    for mu in [-0.5, 0.0, 0.3, 1.0] {
        assert!(
            transmittance_to_top(&atm, R + 10.0, mu)
                .iter()
                .all(|&t| t == 1.0 || mu < 0.0)
        );
    }
    assert_eq!(transmittance_to_top(&atm, R, 1.0), vec![1.0; 3]);
    assert_eq!(transmittance_to_top(&atm, R + 10.0, -0.5), vec![0.0; 3]);
    // Looking down at the ground: order 1 is the direct sun reflected once, a/π E cos θs, and
    // no higher order exists (a convex ground never sees itself).
    let r = radiance(&atm, R + 10.0, [0.0, -1.0, 0.0], sun_at(60.0), &o);
    for c in 0..3 {
        let expected = 0.3 / PI * atm.solar_irradiance[c] * 0.5;
        assert!(
            rel(r.radiance[c], expected) < 1e-6,
            "{} vs {expected}",
            r.radiance[c]
        );
        assert_eq!(r.std_error[c], 0.0);
    }
    // Sun centre on the horizon: half the disc is up, ⟨cos⁺⟩ = (1/πα²)∫₀^α 2√(α²−y²) sin y dy
    // ≈ 2α/(3π).
    let g = radiance(&atm, R, [0.0, -1.0, 0.0], [1.0, 0.0, 0.0], &o);
    let alpha = atm.sun_angular_radius;
    let expected = 0.3 / PI * atm.solar_irradiance[0] * 2.0 * alpha / (3.0 * PI);
    assert!(
        rel(g.radiance[0], expected) < 1e-4,
        "{} vs {expected}",
        g.radiance[0]
    );
}

#[test]
fn vertical_transmittance_matches_the_closed_form() {
    // Rayleigh-only at several scale heights: τ = β H (1 − e^{−Δ/H}).
    for h in [50.0, 1200.0, 8000.0, 100_000.0] {
        let mut p = base(R, TOP, 0.1);
        p.rayleigh = rayleigh(1.0, h);
        let atm = build(&p);
        let t = transmittance_to_top(&atm, R, 1.0);
        for c in 0..3 {
            let expected = (-RAYLEIGH[c] * h * (1.0 - (-(TOP - R) / h).exp())).exp();
            assert!(
                rel(t[c], expected) < 1e-6,
                "H = {h}: {} vs {expected}",
                t[c]
            );
        }
    }
    // A tent profile fully inside: column = half width.
    let mut p = base(R, TOP, 0.1);
    p.ozone = Some(OzoneParams {
        absorption_per_m: vec![1e-6, 2e-6, 3e-6],
        peak_altitude_m: 25_000.0,
        half_width_m: 15_000.0,
    });
    let atm = build(&p);
    let t = transmittance_to_top(&atm, R, 1.0);
    for (c, &b) in [1e-6, 2e-6, 3e-6].iter().enumerate() {
        assert!(rel(t[c], (-b * 15_000.0f64).exp()) < 1e-9, "{}", t[c]);
    }
}

#[test]
fn slant_transmittance_matches_a_brute_force_sum() {
    // Rays through a 1200 m Mie layer, Rayleigh and an ozone tent: horizontal from 100 m, and
    // from 30 km slightly down, passing their lowest point at 9.5 km and at 0.2 km (the
    // twilight sun rays). Midpoint sum of μe(h(s)) over 2·10⁶ steps,
    // h(s) = √(r₀² + 2 r₀ μ s + s²) − R.
    let mut p = base(R, TOP, 0.1);
    p.rayleigh = rayleigh(1.0, 8000.0);
    p.mie = Some(MieParams {
        scattering_per_m: vec![4e-6; 3],
        extinction_per_m: vec![4.4e-6; 3],
        scale_height_m: 1200.0,
        g: 0.8,
    });
    p.ozone = Some(OzoneParams {
        absorption_per_m: vec![0.65e-6, 1.881e-6, 0.085e-6],
        peak_altitude_m: 25_000.0,
        half_width_m: 15_000.0,
    });
    let atm = build(&p);
    for (r0, mu) in [
        (R + 100.0, 0.0),
        (R + 30_000.0, -0.08),
        (R + 30_000.0, -0.0965),
    ] {
        let t = transmittance_to_top(&atm, r0, mu);
        let b = r0 * mu;
        let length = -b + (b * b - (r0 - TOP) * (r0 + TOP)).sqrt();
        let n = 2_000_000;
        let ds = length / n as f64;
        let mut tau = [0.0; 3];
        for i in 0..n {
            let s = (i as f64 + 0.5) * ds;
            let h = (r0 * r0 + 2.0 * b * s + s * s).sqrt() - R;
            assert!(h > 0.0);
            for (c, t) in tau.iter_mut().enumerate() {
                *t += atm.extinction(c, h) * ds;
            }
        }
        for c in 0..3 {
            let e = (-tau[c]).exp();
            assert!(rel(t[c], e) < 1e-6, "r0 {r0} μ {mu}: {} vs {e}", t[c]);
        }
    }
}

#[test]
fn thin_single_scattering_matches_the_closed_form() {
    // View up, sun at the zenith: scattering-angle cosine 1, T ≈ 1, so
    // L = E p(1) β H (1 − e^{−Δ/H}).
    let mut p = base(R, TOP, 0.0);
    p.rayleigh = rayleigh(1e-4, 8000.0);
    p.sun_angular_radius_rad = 0.0; // exactly the centre
    let atm = build(&p);
    let r = radiance(
        &atm,
        R,
        [0.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
        &opts(64, 1, Some(1)),
    );
    for c in 0..3 {
        let beta = RAYLEIGH[c] * 1e-4;
        let expected = atm.solar_irradiance[c]
            * crate::atmosphere::phase_rayleigh(1.0)
            * beta
            * 8000.0
            * (1.0 - (-(TOP - R) / 8000.0f64).exp());
        assert!(
            rel(r.single[c], expected) < 1e-3,
            "{} vs {expected}",
            r.single[c]
        );
        assert_eq!(r.radiance, r.single);
        assert_eq!(r.std_error[c], 0.0);
    }
}

/// MC and quadrature agree within 4σ (plus the quadrature tolerance).
fn assert_agree(mc: &McEstimate, quad: &[f64], what: &str) {
    for c in 0..quad.len() {
        let d = (mc.mean[c] - quad[c]).abs();
        assert!(
            d <= 4.0 * mc.std_error[c] + 1e-4 * quad[c].abs(),
            "{what} channel {c}: MC {} ± {} vs quadrature {}",
            mc.mean[c],
            mc.std_error[c],
            quad[c]
        );
        assert!(
            mc.std_error[c] < 0.1 * quad[c].abs(),
            "{what}: too noisy to test"
        );
    }
}

#[test]
fn monte_carlo_order_one_agrees_with_the_quadrature() {
    let atm = earth();
    let o = opts(4096, 11, Some(1));
    let cases = [
        ("zenith, sun 30°", R, [0.0, 1.0, 0.0], sun_at(30.0)),
        ("near the sun", R + 500.0, [0.45, 0.89, 0.0], sun_at(30.0)),
        (
            "ground from 5 km",
            R + 5000.0,
            [0.3, -0.954, 0.0],
            sun_at(40.0),
        ),
        (
            "sunset horizon",
            R + 100.0,
            [0.0, 0.05, -0.998_75],
            sun_at(89.5),
        ),
        ("from space", R + 1e6, [0.0, -0.9, 0.4359], sun_at(20.0)),
        (
            "twilight from 2 km",
            R + 2000.0,
            [0.996, 0.0872, 0.0],
            sun_at(91.0),
        ),
    ];
    for (what, r, view, sun) in cases {
        let mc = radiance_monte_carlo(&atm, r, view, sun, 1, &o, 0);
        let quad = single_scattering(&atm, r, view, sun, 1e-6);
        assert_agree(&mc, &quad, what);
    }
}

#[test]
fn monte_carlo_of_all_orders_agrees_with_quadrature_plus_higher_orders() {
    // The split "order 1 by quadrature + orders ≥ 2 by MC" against MC of every order.
    let mut p = base(R, TOP, 0.4);
    p.rayleigh = rayleigh(3.0, 8000.0);
    let atm = build(&p);
    let (view, sun) = ([0.0, 0.3, 0.954], sun_at(70.0));
    let reference = radiance(&atm, R, view, sun, &opts(4096, 5, None));
    let all = radiance_monte_carlo(&atm, R, view, sun, 1, &opts(4096, 6, None), 0);
    for c in 0..3 {
        let sigma = (reference.std_error[c].powi(2) + all.std_error[c].powi(2)).sqrt();
        let d = (reference.radiance[c] - all.mean[c]).abs();
        assert!(d < 4.0 * sigma, "channel {c}: {reference:?} vs {all:?}");
        assert!(
            reference.radiance[c] > 1.1 * reference.single[c],
            "multiple scattering shows"
        );
    }
}

/// The lit-part estimate of each next order (`line_estimates`) has the expectation of the
/// collision estimate it replaces, by day, over a bright ground and at sunset; and in
/// twilight, where most paths stay in the planet's shadow, it is the sharper of the two at
/// the same paths.
#[test]
fn lit_estimates_agree_with_collision_estimates_and_are_sharper_in_twilight() {
    let atm = Atmosphere::from_spec(&AtmosphereSpec::Preset {
        preset: "earth-rgb".into(),
    })
    .expect("earth-rgb");
    let lit = |paths, seed| ReferenceOptions {
        line_estimates: true,
        ..opts(paths, seed, None)
    };
    let cases = [
        ("day, low view", R + 100.0, [0.0, 0.3, 0.954], sun_at(60.0)),
        (
            "ground from 5 km",
            R + 5000.0,
            [0.3, -0.954, 0.0],
            sun_at(40.0),
        ),
        (
            "sunset toward the sun",
            R + 1000.0,
            [0.995, 0.1, 0.0],
            sun_at(92.0),
        ),
        ("sunset away", R + 1000.0, [-0.985, 0.17, 0.0], sun_at(92.0)),
    ];
    for (what, r, view, sun) in cases {
        let point = radiance_monte_carlo(&atm, r, view, sun, 2, &opts(4096, 21, None), 0);
        let line = radiance_monte_carlo(&atm, r, view, sun, 2, &lit(4096, 22), 0);
        for c in 0..3 {
            let sigma = (point.std_error[c].powi(2) + line.std_error[c].powi(2)).sqrt();
            let d = (point.mean[c] - line.mean[c]).abs();
            assert!(
                d < 4.0 * sigma && sigma < 0.15 * point.mean[c],
                "{what}, channel {c}: collision {} ± {}, lit {} ± {}",
                point.mean[c],
                point.std_error[c],
                line.mean[c],
                line.std_error[c]
            );
        }
    }
    // Sun 96°, the zenith from the ground, 2048 paths: the collision estimate's relative
    // noise is several times the lit part's (its heavy tail makes its own standard error an
    // underestimate, so the bound is loose).
    let (view, sun) = ([0.0, 1.0, 0.0], sun_at(96.0));
    let point = radiance_monte_carlo(&atm, R, view, sun, 2, &opts(2048, 23, None), 0);
    let line = radiance_monte_carlo(&atm, R, view, sun, 2, &lit(2048, 23), 0);
    for c in 0..3 {
        let (p, l) = (
            point.std_error[c] / point.mean[c],
            line.std_error[c] / line.mean[c],
        );
        println!("channel {c}: relative noise lit {l:.3}, collision {p:.3}");
        assert!(
            l < 0.6 * p,
            "channel {c}: relative noise lit {l}, collision {p}"
        );
    }
}

#[test]
fn ground_bounce_order_two_matches_the_thin_limit() {
    // Thin Rayleigh layer on a near-flat planet, sun and view at the zenith, ground albedo a.
    // To first order in τ the orders ≥ 2 are the ground's radiance a/π·E (uniform over the
    // lower hemisphere) scattered once into the view: ∫₀¹ 2π p_R(−μ) dμ = 1/2, so
    // L − L⁽¹⁾ = a/(2π) · E · β H (1 − e^{−Δ/H}) (1 + O(τ, horizon dip ≈ 0.3 %)).
    let bottom = 9e8;
    let mut p = base(bottom, bottom + 60_000.0, 0.5);
    p.rayleigh = rayleigh(1e-2, 8000.0);
    let atm = build(&p);
    let r = radiance(
        &atm,
        bottom,
        [0.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
        &opts(8192, 21, None),
    );
    for c in 0..3 {
        let column = RAYLEIGH[c] * 1e-2 * 8000.0 * (1.0 - (-7.5f64).exp());
        let expected = 0.5 / (2.0 * PI) * atm.solar_irradiance[c] * column;
        let ms = r.radiance[c] - r.single[c];
        assert!(
            (ms - expected).abs() < 4.0 * r.std_error[c] + 0.01 * expected,
            "channel {c}: {ms} ± {} vs {expected}",
            r.std_error[c]
        );
        assert!(r.std_error[c] < 0.02 * expected);
    }
    // From the top looking straight down, to first order in τ: order 2 twice over, the
    // ground reflecting the diffuse sky (E_d = E τ/2: path eye → ground → volume, the bounce
    // weight) and the layer scattering the ground's radiance up into the view (eye → volume
    // → ground), a/π · E τ; and order 3, the ground reflecting its own light scattered back
    // down (sun → ground → volume → ground → eye): diffuse light crosses the layer along
    // 1/μ, so the ground's flux a·E meets optical depth 2τ on average, half of which scatters
    // down: a/π · a E τ. So L − L⁽¹⁾ = a/π · E · τ · (1 + a).
    // With a = 1 the once-reflected paths (bounce weight) are 3/4 of it.
    p.ground_albedo = vec![1.0; 3];
    let white = build(&p);
    let down = radiance(
        &white,
        bottom + 60_000.0,
        [0.0, -1.0, 0.0],
        [0.0, 1.0, 0.0],
        &opts(32768, 22, None),
    );
    for c in 0..3 {
        let column = RAYLEIGH[c] * 1e-2 * 8000.0 * (1.0 - (-7.5f64).exp());
        let expected = 1.0 / PI * atm.solar_irradiance[c] * column * 2.0;
        let ms = down.radiance[c] - down.single[c];
        assert!(
            (ms - expected).abs() < 4.0 * down.std_error[c] + 0.01 * expected,
            "down, channel {c}: {ms} ± {} vs {expected}",
            down.std_error[c]
        );
        assert!(down.std_error[c] < 0.025 * expected);
    }
}

#[test]
fn earth_zenith_sky_is_blue_with_a_plausible_ms_share() {
    // Its cost and noise: docs/accuracy.md, "Measurements behind the design".
    let atm = earth();
    let start = Instant::now();
    let r = radiance(
        &atm,
        R,
        [0.0, 1.0, 0.0],
        sun_at(30.0),
        &ReferenceOptions::default(),
    );
    let elapsed = start.elapsed();
    let share = (r.radiance[2] - r.single[2]) / r.radiance[2];
    eprintln!(
        "earth zenith, sun 30°, 4096 paths: {elapsed:?}; L = {:?}, single = {:?}, σ = {:?}, \
         blue multiple-scattering share {share:.3}",
        r.radiance, r.single, r.std_error
    );
    assert!(r.radiance.iter().all(|v| v.is_finite() && *v > 0.0));
    assert!(r.radiance[2] > r.radiance[0], "blue > red");
    assert!((0.05..0.40).contains(&share), "share {share}");
    assert!(r.std_error[2] < 0.02 * r.radiance[2]);
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let atm = earth();
    let views = [[0.0, 1.0, 0.0], [0.6, 0.2, 0.775], [0.0, -0.2, 0.98]];
    let o = opts(128, 4, None);
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("thread pool")
            .install(|| radiance_many(&atm, R + 1000.0, &views, sun_at(75.0), &o))
    };
    let one = run(1);
    assert_eq!(one, run(3));
    assert_eq!(
        one[0],
        radiance(&atm, R + 1000.0, views[0], sun_at(75.0), &o)
    );
}

#[test]
fn space_views_and_extreme_atmospheres_stay_finite() {
    let atm = earth();
    let o = opts(32, 1, None);
    let miss = radiance(&atm, R + 1e7, [1.0, 0.0, 0.0], sun_at(0.0), &o);
    assert!(miss.radiance.iter().all(|&v| v == 0.0));
    let down = radiance(&atm, R + 1e7, [0.0, -1.0, 0.0], sun_at(10.0), &o);
    assert!(down.radiance.iter().all(|&v| v.is_finite() && v > 0.0));
    // Thick, conservative, white ground, razor-thin and very tall layers, sun below horizon.
    let mut p = base(R, TOP, 1.0);
    p.rayleigh = Some(RayleighParams {
        scattering_per_m: vec![1e-3, 1e-2, 1e-1],
        scale_height_m: 100_000.0,
    });
    p.mie = Some(MieParams {
        scattering_per_m: vec![1e-2; 3],
        extinction_per_m: vec![1e-2; 3],
        scale_height_m: 50.0,
        g: 0.99,
    });
    let thick = build(&p);
    for sun in [sun_at(30.0), sun_at(95.0)] {
        for view in [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]] {
            let r = radiance(&thick, R + 10.0, view, sun, &opts(8, 2, None));
            assert!(
                r.radiance
                    .iter()
                    .chain(&r.std_error)
                    .all(|v| v.is_finite() && *v >= 0.0),
                "{r:?}"
            );
        }
    }
    let e = energy_balance(&thick, 0.5, &opts(8, 2, None));
    assert!(e.escaped_top.iter().all(|v| v.is_finite()));
}
