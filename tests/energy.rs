//! Energy: with no absorption, light is conserved at every optical thickness. On a near
//! plane-parallel planet (radius 1e8 m) every photon that enters leaves through the top or
//! is absorbed by the ground, so the upward flux at the top (observer at the top or in
//! space) plus the flux the ground absorbs is `μs · E`. Rayleigh from ×0.01 to ×30 Earth and
//! a conservative Mie layer (g = 0.7) up to vertical optical depth 5, full set and scene
//! plan, `draft` and `balanced`; and the upwelling radiance seen from above against the
//! reference.
//!
//! `cargo test --release --test energy` runs a few cases (about 30 s on 2 idle cores);
//! `cargo test --release --test energy -- --ignored --nocapture` the whole grid and the
//! cases known to miss the target.
// Channels index several parallel arrays.
#![allow(clippy::needless_range_loop)]

use glam::DVec3;
use skyserve::atmosphere::{Atmosphere, AtmosphereParams, MieParams, preset};
use skyserve::bench::energy::hemisphere_flux;
use skyserve::lut::{Domain, LutOptions, LutSet, Quality};
use skyserve::reference::{
    PlaneParallelOptions, ReferenceOptions, plane_parallel_orders, radiance_many, single_scattering,
};
use skyserve::render::{RadianceParts, radiance};
use std::f64::consts::PI;
use std::sync::Arc;

const NO_SUN: RadianceParts = RadianceParts { sun_disc: false };
const BOTTOM: f64 = 1e8;
const TOP: f64 = BOTTOM + 60_000.0;
/// Where the space observer stands.
const SPACE: f64 = TOP + 100_000.0;

/// A direction with zenith cosine `mu` at `azimuth` from the sun's plane.
fn dir_mu(mu: f64, azimuth: f64) -> DVec3 {
    let s = (1.0 - mu * mu).max(0.0).sqrt();
    DVec3::new(s * azimuth.sin(), mu, -s * azimuth.cos())
}

fn sun_at(zenith_deg: f64) -> DVec3 {
    dir_mu(zenith_deg.to_radians().cos(), PI / 2.0)
}

/// Earth's Rayleigh ×k on the plane-parallel planet, no ozone, no aerosol.
fn rayleigh(k: f64, albedo: f64) -> AtmosphereParams {
    let mut p = preset("earth-rgb").expect("earth-rgb");
    p.ozone = None;
    p.mie = None;
    for v in &mut p.rayleigh.as_mut().unwrap().scattering_per_m {
        *v *= k;
    }
    p.bottom_radius_m = BOTTOM;
    p.top_radius_m = TOP;
    p.ground_albedo = vec![albedo; 3];
    p.sun_angular_radius_rad = 0.0;
    p
}

/// Earth's Rayleigh under a conservative aerosol layer of vertical optical depth `tau`
/// (scale height 1.2 km, g = 0.7).
fn haze(tau: f64, albedo: f64) -> AtmosphereParams {
    let mut p = rayleigh(1.0, albedo);
    let h = 1200.0;
    p.mie = Some(MieParams {
        scattering_per_m: vec![tau / h; 3],
        extinction_per_m: vec![tau / h; 3],
        scale_height_m: h,
        g: 0.7,
    });
    p
}

fn atmosphere(p: &AtmosphereParams) -> Arc<Atmosphere> {
    Arc::new(Atmosphere::new(p).expect("valid atmosphere"))
}

fn options(quality: Quality) -> LutOptions {
    LutOptions {
        quality,
        ..Default::default()
    }
}

/// The scene plan of an observer at radius `r` under `sun`, ground views included.
fn scene_set(atm: &Arc<Atmosphere>, quality: Quality, r: f64, sun: DVec3) -> LutSet {
    LutSet::build_domain(
        atm.clone(),
        options(quality),
        Domain::Scene {
            observer_radius: r,
            mu_s: sun.y,
            ground_views: true,
        },
    )
}

/// Which tables answer.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Plan {
    Full,
    Scene,
}

/// A haze whose forward lobe is itself optically thick (τ = 2, g = 0.7, white ground,
/// `draft`, full set): its lobe on twice the scattering-angle texels and twice the segments,
/// and the rows by optical depth of the thick skies, its radiance tables read geometrically
/// along μs. Measured −0.41 / −0.60 / +0.73 / +0.21 % (sun 0 / 30 / 60 / 80°, worst channel);
/// with the chord along μs −0.4 / −0.2 / +1.2 / +2.8 %, and on the lobe and rows of a thin
/// haze −2.5 / −2.6 / +2.0 / +4.2 %. Held to 1 %, half the grid's bound at `draft`
/// (docs/accuracy.md, "Energy").
#[test]
fn a_haze_with_a_thick_lobe_keeps_its_light() {
    let p = haze(2.0, 1.0);
    let lut = LutSet::build(atmosphere(&p), options(Quality::Draft));
    assert!(
        lut.plan.has_built("optically thick forward lobe"),
        "{}",
        lut.plan.summary()
    );
    let mut failed = Vec::new();
    for (sun_zenith, bound) in [(0.0, 0.01), (30.0, 0.01), (60.0, 0.01), (80.0, 0.01)] {
        // One set for every sun ([`balance`] builds its own per case).
        let b = balance_of(&p, sun_at(sun_zenith), (&lut, &lut), TOP);
        let line = format!(
            "haze τ 2, thick lobe, sun {sun_zenith}°: {:+.4} {:+.4} {:+.4}",
            b[0], b[1], b[2]
        );
        println!("{line}");
        if b.iter().any(|e| e.abs() > bound) {
            failed.push(line);
        }
    }
    assert!(failed.is_empty(), "out of bounds:\n{}", failed.join("\n"));
}

/// One case: the flux balance per channel, (what leaves the top + what the ground absorbs)
/// / (μs E) − 1, seen from `observer` (a radius at the top or in space).
fn balance(
    p: &AtmosphereParams,
    quality: Quality,
    plan: Plan,
    sun_zenith: f64,
    observer: f64,
) -> [f64; 3] {
    let atm = atmosphere(p);
    let sun = sun_at(sun_zenith);
    match plan {
        Plan::Full => {
            let full = LutSet::build(atm.clone(), options(quality));
            balance_of(p, sun, (&full, &full), observer)
        }
        Plan::Scene => {
            let above = scene_set(&atm, quality, observer, sun);
            // The ground's set is needed only where the ground absorbs.
            let below = (p.ground_albedo[0] < 1.0).then(|| scene_set(&atm, quality, BOTTOM, sun));
            balance_of(p, sun, (&above, below.as_ref().unwrap_or(&above)), observer)
        }
    }
}

/// [`balance`] from sets already built: `above` seen from `observer`, `below` from the
/// ground (read only where the ground absorbs).
fn balance_of(
    p: &AtmosphereParams,
    sun: DVec3,
    (lut_above, lut_below): (&LutSet, &LutSet),
    observer: f64,
) -> [f64; 3] {
    let up = hemisphere_flux(|v| radiance(lut_above, observer, v, sun, NO_SUN), -1.0);
    // Above the atmosphere the light that left the top spreads over a larger sphere: through
    // concentric spheres the power is the same, so the flux at the observer's radius is
    // (r_top / r)² of the flux at the top (−0.2 % at 100 km above this planet's top).
    let dilution = (observer.max(TOP) / TOP).powi(2);
    let up = up.map(|f| f * dilution);
    let albedo = p.ground_albedo[0];
    // The ground absorbs (1 − a) of what reaches it: direct sun and the sky's light.
    let ground = if albedo < 1.0 {
        let g = &lut_below.groups[0];
        let direct =
            g.sun.direct_irradiance_factor(BOTTOM, sun.y) * g.coefficients.solar_irradiance;
        let diffuse = hemisphere_flux(|v| radiance(lut_below, BOTTOM, v, sun, NO_SUN), 1.0);
        std::array::from_fn(|c| (1.0 - albedo) * (direct[c] as f64 + diffuse[c]))
    } else {
        [0.0; 3]
    };
    std::array::from_fn(|c| (up[c] + ground[c]) / (p.solar_irradiance[c] * sun.y) - 1.0)
}

/// The stated bounds: 1 % at `balanced`, 2 % at `draft`.
fn bound(quality: Quality) -> f64 {
    match quality {
        Quality::Draft => 0.02,
        _ => 0.01,
    }
}

/// One case of the grid: its balance printed, and the line returned when it is out of
/// [`bound`]. `full`: the sky's full set, built once for every sun and observer (the full
/// set does not depend on either); `None` asks for the scene plan.
fn check(
    name: &str,
    p: &AtmosphereParams,
    q: Quality,
    full: Option<&LutSet>,
    sun: f64,
    observer: f64,
) -> Option<String> {
    let (b, plan) = match full {
        Some(full) => (
            balance_of(p, sun_at(sun), (full, full), observer),
            Plan::Full,
        ),
        None => (balance(p, q, Plan::Scene, sun, observer), Plan::Scene),
    };
    check_line(name, p, q, (plan, sun, observer), b)
}

/// Whether the scene plan of `p` at `observer` answers from the full set (a fallback decided
/// from the atmosphere alone, bit for bit the full set's answers: `tests/plan.rs`).
fn scene_is_full(p: &AtmosphereParams, observer: f64, sun: f64) -> bool {
    let domain = Domain::Scene {
        observer_radius: observer,
        mu_s: sun_at(sun).y,
        ground_views: true,
    };
    matches!(
        skyserve::lut::build::plan(&atmosphere(p), domain),
        skyserve::lut::Strategy::FullInstead(_)
    )
}

/// [`check`]'s line for the balance `b`, and the line again where it is out of bounds.
fn check_line(
    name: &str,
    p: &AtmosphereParams,
    q: Quality,
    (plan, sun, observer): (Plan, f64, f64),
    b: [f64; 3],
) -> Option<String> {
    let worst = b.iter().fold(0.0f64, |m, e| m.max(e.abs()));
    let line = format!(
        "{name:>16} albedo {} {:>8} {plan:?} sun {sun:>2}° from {:>3} km: {:+.4} {:+.4} {:+.4}",
        p.ground_albedo[0],
        q.name(),
        (observer - BOTTOM) / 1000.0,
        b[0],
        b[1],
        b[2]
    );
    println!("{line}");
    (worst > bound(q)).then_some(line)
}

/// The full set: Rayleigh from ×0.01 to ×10 Earth within the target (1 % at `balanced`, 2 % at
/// `draft`; Rayleigh ×10 over a white ground at `balanced` is −0.2 / −0.4 / −0.7 %).
/// Before the order loop read each order per unit opacity, on a view axis that gives the
/// vertical its texels, the ×10 sky lost 5 / 17 / 31 % (R / G / B).
#[test]
fn thick_rayleigh_skies_seen_from_above_conserve_energy() {
    let mut failed = Vec::new();
    let cases = [
        // The sky of the report: Rayleigh ×10, white ground, sun 30°, balanced.
        (
            "rayleigh ×10, albedo 1",
            rayleigh(10.0, 1.0),
            Quality::Balanced,
            30.0,
            TOP,
        ),
        (
            "rayleigh ×0.01, albedo 1",
            rayleigh(0.01, 1.0),
            Quality::Draft,
            60.0,
            SPACE,
        ),
        (
            "rayleigh ×1, albedo 0",
            rayleigh(1.0, 0.0),
            Quality::Draft,
            60.0,
            SPACE,
        ),
        (
            "rayleigh ×3, albedo 1",
            rayleigh(3.0, 1.0),
            Quality::Draft,
            0.0,
            TOP,
        ),
        // +0.3 / +3.6 / +8.7 % before the thick sky's order 1 was fixed.
        (
            "rayleigh ×10, albedo 0",
            rayleigh(10.0, 0.0),
            Quality::Draft,
            60.0,
            SPACE,
        ),
    ];
    for (name, p, q, sun, observer) in cases {
        let b = balance(&p, q, Plan::Full, sun, observer);
        let line = format!(
            "{name} {} sun {sun}° from {} km: {:+.4} {:+.4} {:+.4}",
            q.name(),
            (observer - BOTTOM) / 1e3,
            b[0],
            b[1],
            b[2]
        );
        println!("{line}");
        if b.iter().any(|e| e.abs() > bound(q)) {
            failed.push(line);
        }
    }
    assert!(failed.is_empty(), "out of bounds:\n{}", failed.join("\n"));
}

/// The light a thick sky over a black ground sends up, order by order, against the
/// plane-parallel discrete-ordinates solution (`reference::plane_parallel_orders`: no noise,
/// energy conserved to rounding), full set at `draft`. Each line: orders 1, ≤ 2 and all, the
/// relative error per channel. Bounded where they stand: order 1 within 0.5 %, ≤ 2 within
/// 1.5 %, all within 2 % (the target at `draft`); measured in docs/accuracy.md ("Energy by
/// order against the plane-parallel solution"): Rayleigh ×30 at sun 30° all orders −0.6 /
/// −1.1 / −2.0 %, −1.2 / −2.4 / −4.7 % before a very thick sky's order loop took 4× the
/// rows and `balanced`'s view texels and segments.
#[test]
fn the_light_sent_up_matches_the_plane_parallel_solution_order_by_order() {
    let opts = PlaneParallelOptions {
        layers: 1500,
        ..Default::default()
    };
    let mut failed = Vec::new();
    for (k, sun_zenith) in [(1.0, 30.0), (10.0, 60.0), (30.0, 30.0), (30.0, 80.0)] {
        let p = rayleigh(k, 0.0);
        let atm = atmosphere(&p);
        let sun = sun_at(sun_zenith);
        let truth = plane_parallel_orders(&atm, sun.y, &opts);
        let mut line = format!("rayleigh ×{k} sun {sun_zenith}°:");
        for (orders, bound) in [(Some(1), 0.005), (Some(2), 0.015), (None, 0.02)] {
            let lut = LutSet::build(
                atm.clone(),
                LutOptions {
                    quality: Quality::Draft,
                    max_orders: orders,
                    ..Default::default()
                },
            );
            let up = hemisphere_flux(|v| radiance(&lut, TOP, v, sun, NO_SUN), -1.0);
            let want = truth.escaped_top_to(orders.map_or(usize::MAX, |n| n as usize));
            let err: Vec<f64> = (0..3)
                .map(|c| up[c] / (p.solar_irradiance[c] * sun.y) / want[c] - 1.0)
                .collect();
            line += &format!(
                "  ≤{}: {:+.4} {:+.4} {:+.4}",
                orders.map_or("all".to_string(), |n| n.to_string()),
                err[0],
                err[1],
                err[2]
            );
            if err.iter().any(|e| e.abs() > bound) {
                failed.push(format!("{line} (bound {bound})"));
            }
        }
        println!("{line}");
    }
    assert!(failed.is_empty(), "out of bounds:\n{}", failed.join("\n"));
    // A scene of the very thick sky is answered from those full tables, and says so.
    let scene = scene_set(
        &atmosphere(&rayleigh(30.0, 0.0)),
        Quality::Draft,
        TOP,
        sun_at(30.0),
    );
    let plan = format!("{:?}", scene.plan);
    assert!(
        plan.contains("very thick") && !scene.plan.has_built("sky view"),
        "{plan}"
    );
}

/// The diffuse light a thick sky's scene plan sends down onto its own observer on the ground,
/// against the plane-parallel solution and against the full set (Rayleigh ×10, vertical
/// optical depth 0.46 / 1.3 / 2.6, black ground, sun 30°, `draft`). The scene's order loop had
/// read its order-1 field on Bruneton's view axis while the full set's thick single
/// scattering is on the one mixed with a linear axis: its order 2 alone was +9.2 % in the
/// blue, all orders +3.5 % against the full set's −2.2 % (docs/accuracy.md, "The scene's
/// order 1 on the full set's view axis"). Now orders ≤ 2 are within 1.5 % of the solution and
/// of the full set, all orders within 2.5 % of the solution and 1 % of the full set.
#[test]
fn a_thick_skys_scene_lights_its_ground_observer_as_the_full_set_does() {
    let p = rayleigh(10.0, 0.0);
    let atm = atmosphere(&p);
    let sun = sun_at(30.0);
    let truth = plane_parallel_orders(
        &atm,
        sun.y,
        &PlaneParallelOptions {
            layers: 1500,
            ..Default::default()
        },
    );
    let down = |lut: &LutSet| {
        let e = hemisphere_flux(|v| radiance(lut, BOTTOM, v, sun, NO_SUN), 1.0);
        (0..3)
            .map(|c| e[c] / (p.solar_irradiance[c] * sun.y))
            .collect::<Vec<_>>()
    };
    let mut failed = Vec::new();
    for (orders, bound, bound_apart) in [(Some(2), 0.015, 0.015), (None, 0.025, 0.01)] {
        let opts = LutOptions {
            quality: Quality::Draft,
            max_orders: orders,
            ..Default::default()
        };
        let scene = LutSet::build_domain(
            atm.clone(),
            opts,
            Domain::Scene {
                observer_radius: BOTTOM,
                mu_s: sun.y,
                ground_views: true,
            },
        );
        let full = LutSet::build(atm.clone(), opts);
        let (s, f) = (down(&scene), down(&full));
        let n = orders.map_or(usize::MAX, |n| n as usize);
        for c in 0..3 {
            let want: f64 = truth.reached_ground[c].iter().take(n).sum();
            let (err, apart) = (s[c] / want - 1.0, s[c] / f[c] - 1.0);
            let line = format!(
                "orders ≤ {orders:?} channel {c}: scene {err:+.4} against the solution, \
                 {apart:+.4} against the full set"
            );
            println!("{line}");
            if err.abs() > bound || apart.abs() > bound_apart {
                failed.push(line);
            }
        }
    }
    assert!(failed.is_empty(), "out of bounds:\n{}", failed.join("\n"));
}

/// Nothing scatters above the top, so the upward flux seen from space, taken back to the
/// top's sphere by the dilution, is the flux seen at the top. Under a high sun the space
/// observer's footprint (2.6° of the planet each way) is lit alike, and the two agree within
/// 0.1 %, half the dilution they would differ by without it. Under a low sun they do not
/// quite: the limb's light comes from ground lit at other sun angles, and the hemisphere
/// quadrature cannot place the limb's edge exactly (docs/accuracy.md, "The balance seen from
/// space" has the figures of both).
#[test]
fn the_flux_seen_from_space_is_the_flux_that_left_the_top() {
    for p in [rayleigh(1.0, 1.0), haze(0.5, 1.0)] {
        let full = LutSet::build(atmosphere(&p), options(Quality::Draft));
        let sun = sun_at(0.0);
        let top = balance_of(&p, sun, (&full, &full), TOP);
        let space = balance_of(&p, sun, (&full, &full), SPACE);
        let apart: [f64; 3] = std::array::from_fn(|c| (1.0 + space[c]) / (1.0 + top[c]) - 1.0);
        println!(
            "top {:+.5} {:+.5} {:+.5}, space / top − 1 {:+.5} {:+.5} {:+.5}",
            top[0], top[1], top[2], apart[0], apart[1], apart[2]
        );
        assert!(apart.iter().all(|a| a.abs() < 1e-3), "{apart:?}");
    }
}

/// A series too slow for the order cap (Rayleigh ×10 over a white ground: its ratio passes
/// 0.9 by order 8) is handed to GMRES after a few orders; what GMRES solves for is the sum of
/// the same orders, so it must agree with the order loop run on until the orders vanish (184
/// of them, tolerance 1e-7, no tail): measured 0.9956 / 0.9968 / 0.9954 of the incident flux
/// both, radiance within 1.2e-4 of each other, in 21 orders' time against 184.
#[test]
fn a_slow_series_solved_by_gmres_is_the_sum_of_its_orders() {
    let atm = atmosphere(&rayleigh(10.0, 1.0));
    let solved = LutSet::build(atm.clone(), options(Quality::Draft));
    let summed = LutSet::build(
        atm,
        LutOptions {
            quality: Quality::Draft,
            tolerance: 1e-7,
            max_orders: Some(400),
        },
    );
    let o = &solved.orders;
    println!(
        "GMRES: {} orders' time, {}; order by order: {} orders",
        o.orders_computed, o.method, summed.orders.orders_computed
    );
    assert_eq!(o.method, "order loop, then GMRES");
    assert!(o.converged && o.estimated_remaining_rel < 1e-3, "{o:?}");
    assert!(o.orders_computed < 40, "{}", o.orders_computed);
    assert!(summed.orders.converged && summed.orders.orders_computed > 100);
    let sun = sun_at(60.0);
    let mut worst = 0.0f64;
    for r in [BOTTOM + 10.0, BOTTOM + 5000.0, TOP] {
        for mu in [1.0, 0.5, 0.1, 0.02, -0.02, -0.3, -1.0] {
            for az in [0.0, PI / 2.0, PI] {
                let v = dir_mu(mu, az);
                let a = radiance(&solved, r, v, sun, NO_SUN);
                let b = radiance(&summed, r, v, sun, NO_SUN);
                for c in 0..3 {
                    worst = worst.max((a[c] / b[c] - 1.0).abs());
                }
            }
        }
    }
    println!("largest relative difference of a radiance {worst:.2e}");
    assert!(worst < 1e-3, "{worst}");
}

/// Order 1 of an optically thick sky, sent up through the top, against the reference's
/// quadrature of single scattering over the same hemisphere: the light every later order
/// starts from. Rayleigh ×10 over a white ground (measured: full set at `draft` +0.1 / +0.9 /
/// +2.2 % at sun 30°, scene plan within 0.4 %; before its transmittance to the sun was
/// interpolated in log and the full set's single scattering given day texels, +0.5 / +4.1 /
/// +8.9 % (full, sun 60°) and +4.9 % in the blue (scene)).
#[test]
fn single_scattering_of_a_thick_sky_leaves_the_top_as_the_quadrature_says() {
    let p = rayleigh(10.0, 1.0);
    let atm = atmosphere(&p);
    let one = |quality| LutOptions {
        quality,
        max_orders: Some(1),
        ..Default::default()
    };
    for sun_zenith in [30.0, 60.0] {
        let sun = sun_at(sun_zenith);
        let truth = hemisphere_flux(
            |v| single_scattering(&atm, TOP, v.to_array(), sun.to_array(), 1e-5),
            -1.0,
        );
        let scene = |q| {
            LutSet::build_domain(
                atm.clone(),
                one(q),
                Domain::Scene {
                    observer_radius: TOP,
                    mu_s: sun.y,
                    ground_views: true,
                },
            )
        };
        let cases = [
            (
                "full, draft",
                LutSet::build(atm.clone(), one(Quality::Draft)),
                0.025,
            ),
            ("scene, draft", scene(Quality::Draft), 0.01),
            ("scene, balanced", scene(Quality::Balanced), 0.01),
        ];
        for (name, lut, bound) in cases {
            let up = hemisphere_flux(|v| radiance(&lut, TOP, v, sun, NO_SUN), -1.0);
            let e: [f64; 3] = std::array::from_fn(|c| up[c] / truth[c] - 1.0);
            println!(
                "order 1, {name}, sun {sun_zenith}°: {:+.4} {:+.4} {:+.4}",
                e[0], e[1], e[2]
            );
            assert!(
                e.iter().all(|e| e.abs() <= bound),
                "{name}: {e:?} over ±{bound}"
            );
        }
    }
}

/// The scene plan of thick skies, held to the target (1 % at `balanced`, 2 % at `draft`):
/// before the scene's order loop took the full set's view texels and rows for thick skies,
/// Rayleigh ×10 over a white ground gained +13 % in the blue and a τ = 5 haze over a black
/// ground gave 2.8 times the light.
#[test]
fn thick_skies_conserve_energy_in_the_scene_plan() {
    let cases = [
        // −0.2 / −0.6 / −1.9 % (+0.1 / +0.2 / +1.9 % before its order 1 took the full set's
        // view axis): the closest of the grid's Rayleigh cases to its bound.
        (
            "rayleigh ×10, black ground",
            rayleigh(10.0, 0.0),
            Quality::Draft,
            0.0,
            0.02,
        ),
        // −0.2 / −0.3 / −0.6 % (−0.1 / +0.1 / +0.7 % on Bruneton's view axis for order 1);
        // +0.3 / +1.9 / +6.4 % before the thick sky's order 1 took the full set's texels.
        (
            "rayleigh ×10",
            rayleigh(10.0, 1.0),
            Quality::Balanced,
            30.0,
            0.01,
        ),
        // −0.4 / −0.7 / −1.5 % (−0.1 / +0.6 / +1.7 % on Bruneton's view axis for order 1);
        // +0.8 / +5.5 / +18 % before its texels.
        (
            "rayleigh ×10",
            rayleigh(10.0, 1.0),
            Quality::Draft,
            60.0,
            0.02,
        ),
        // −0.3 / −0.6 / −1.3 % (−0.3 / −0.5 / −0.6 % on Bruneton's view axis for order 1);
        // +6.7 % in the blue before its texels (optical depth 0.8: thick).
        (
            "rayleigh ×3",
            rayleigh(3.0, 1.0),
            Quality::Draft,
            60.0,
            0.02,
        ),
        // An optically thick forward lobe takes the full set (the plan's fallback): +1.97 /
        // +1.98 / +1.82 %. The scene's own order loop gave +9.4 / +9.2 / +8.6 % (sun 60°) and
        // up to +19.4 % at 30°, a gain per order that the series' ratio of 0.89 carried about
        // nine times (docs/accuracy.md, "Energy").
        ("haze τ 5", haze(5.0, 0.0), Quality::Draft, 60.0, 0.02),
    ];
    for (name, p, q, sun, bound) in cases {
        let b = balance(&p, q, Plan::Scene, sun, TOP);
        println!(
            "{name} {} scene sun {sun}°: {:+.4} {:+.4} {:+.4}",
            q.name(),
            b[0],
            b[1],
            b[2]
        );
        assert!(
            b.iter().all(|e| e.abs() <= bound),
            "{name}: {b:?} over ±{bound}"
        );
    }
}

/// A haze without a forward-lobe grid (g = 0, τ = 5, white ground, `draft`), whose altitude
/// rows are placed by optical depth and which is very thick (vertical optical depth 5.3 > 4):
/// its full set's order loop on the very thick sky's grid, its scene plan the full set. Held
/// to the grid's 2 %. Measured −1.03 / +0.06 / +0.90 % (sun 30 / 60 / 80°, the worst channel;
/// the scene plan the same); on the thick sky's grid −4.4 / −2.4 / +0.2 % (full) and +3.3 /
/// +1.8 % (scene, 30 / 80°), on Bruneton's rows −12.4 / −7.9 / −3.5 % and −8.0 / −5.9 %.
#[test]
fn a_haze_without_a_lobe_grid_keeps_its_light() {
    let mut p = haze(5.0, 1.0);
    if let Some(m) = p.mie.as_mut() {
        m.g = 0.0;
    }
    let cases = [
        (Plan::Full, 30.0, 0.02),
        (Plan::Full, 60.0, 0.02),
        (Plan::Full, 80.0, 0.02),
        (Plan::Scene, 30.0, 0.02),
        (Plan::Scene, 80.0, 0.02),
    ];
    let mut failed = Vec::new();
    for (plan, sun, bound) in cases {
        let b = balance(&p, Quality::Draft, plan, sun, TOP);
        let line = format!(
            "haze τ 5, g 0 {plan:?} sun {sun}°: {:+.4} {:+.4} {:+.4}",
            b[0], b[1], b[2]
        );
        println!("{line}");
        if b.iter().any(|e| e.abs() > bound) {
            failed.push(line);
        }
    }
    assert!(failed.is_empty(), "out of bounds:\n{}", failed.join("\n"));
}

/// Every case of the grid; prints the table and fails on any case out of its bound.
#[test]
#[ignore = "the whole grid: several minutes"]
fn every_sky_of_the_grid_conserves_energy() {
    let mut skies: Vec<(String, f64)> = [0.01, 0.1, 1.0, 3.0, 10.0, 30.0]
        .into_iter()
        .map(|k| (format!("rayleigh ×{k}"), k))
        .collect();
    skies.extend(
        [0.5, 2.0, 5.0]
            .into_iter()
            .map(|t| (format!("haze τ {t}"), -t)),
    );
    // `SKYSERVE_ENERGY_SKIES=haze` (a substring of the skies' names) and
    // `SKYSERVE_ENERGY_QUALITY=draft` run part of the grid.
    if let Ok(only) = std::env::var("SKYSERVE_ENERGY_SKIES") {
        skies.retain(|(name, _)| name.contains(only.as_str()));
    }
    let mut qualities = vec![Quality::Draft, Quality::Balanced];
    if let Ok(only) = std::env::var("SKYSERVE_ENERGY_QUALITY") {
        qualities.retain(|q| q.name() == only);
    }
    let mut failed = Vec::new();
    for q in qualities {
        for (name, k) in &skies {
            for albedo in [0.0, 1.0] {
                let p = if *k > 0.0 {
                    rayleigh(*k, albedo)
                } else {
                    haze(-k, albedo)
                };
                let full = LutSet::build(atmosphere(&p), options(q));
                for sun in [0.0, 30.0, 60.0, 80.0] {
                    // A scene that falls back to the full set (at the top and at the ground
                    // alike) is that set: its balance is read from it, not built again.
                    if scene_is_full(&p, TOP, sun) && scene_is_full(&p, BOTTOM, sun) {
                        let b = balance_of(&p, sun_at(sun), (&full, &full), TOP);
                        failed.extend(check_line(name, &p, q, (Plan::Scene, sun, TOP), b));
                    } else {
                        failed.extend(check(name, &p, q, None, sun, TOP));
                    }
                    for observer in [TOP, SPACE] {
                        failed.extend(check(name, &p, q, Some(&full), sun, observer));
                    }
                }
            }
        }
    }
    assert!(
        failed.is_empty(),
        "{} cases out of bounds:\n{}",
        failed.len(),
        failed.join("\n")
    );
}

/// RMS relative error per channel of the upwelling radiance seen from 59 km against the
/// reference (views from the nadir to 85° from it, toward and away from the sun).
fn upwelling_rms(p: &AtmosphereParams, quality: Quality, plan: Plan, paths: usize) -> [f64; 3] {
    let atm = atmosphere(p);
    let sun = sun_at(30.0);
    let r = TOP - 1000.0;
    let lut = match plan {
        Plan::Full => LutSet::build(atm.clone(), options(quality)),
        Plan::Scene => scene_set(&atm, quality, r, sun),
    };
    let mut views = Vec::new();
    for mu in [-1.0, -0.7, -0.4, -0.2, -0.08] {
        for az in [PI / 2.0, -PI / 2.0] {
            views.push(dir_mu(mu, az));
        }
    }
    let arrays: Vec<[f64; 3]> = views.iter().map(|v| v.to_array()).collect();
    let o = ReferenceOptions {
        paths,
        seed: 11,
        ..Default::default()
    };
    let refs = radiance_many(&atm, r, &arrays, sun.to_array(), &o);
    let mut sq = [0.0; 3];
    for (v, rf) in views.iter().zip(&refs) {
        let l = radiance(&lut, r, *v, sun, NO_SUN);
        for c in 0..3 {
            let e = l[c] / rf.radiance[c] - 1.0;
            sq[c] += e * e;
        }
    }
    std::array::from_fn(|c| (sq[c] / views.len() as f64).sqrt())
}

/// Rayleigh ×10 over a black ground from 59 km, full set: measured 0.4 / 0.5 / 0.8 % RMS
/// with 8192 reference paths (2.1 / 2.3 / 3.3 % before the order loop's fixes).
#[test]
fn upwelling_light_of_a_thick_sky_matches_the_reference() {
    upwelling_within(
        "rayleigh ×10, black ground",
        &rayleigh(10.0, 0.0),
        4096,
        0.02,
    );
}

/// The full set's upwelling light at `balanced` within `bound` RMS per channel of the
/// reference (`paths` per view), printed.
fn upwelling_within(name: &str, p: &AtmosphereParams, paths: usize, bound: f64) {
    let rms = upwelling_rms(p, Quality::Balanced, Plan::Full, paths);
    println!(
        "upwelling {name}: RMS {:.4} {:.4} {:.4}",
        rms[0], rms[1], rms[2]
    );
    for c in 0..3 {
        assert!(rms[c] < bound, "{name}, channel {c}: RMS {:.4}", rms[c]);
    }
}

/// Rayleigh ×30 over a white ground from 59 km (vertical optical depth 8 in the blue), full set
/// at `balanced`: measured 0.86 / 1.16 / 1.15 % RMS with 8192 reference paths on the very
/// thick sky's grid (0.9 / 1.3 / 1.35 % before it; the paths' noise 1.4 / 1.2 / 1.3 %). The reference's camera paths had read 14 % low in the blue here, a
/// variance of their own (docs/accuracy.md, "Energy").
#[test]
fn upwelling_light_of_a_thick_sky_over_a_white_ground_matches_the_reference() {
    upwelling_within(
        "rayleigh ×30, white ground",
        &rayleigh(30.0, 1.0),
        8192,
        0.025,
    );
}

/// The τ = 5 haze over a black ground from 59 km (vertical optical depth 5.3 with the air, a
/// forward lobe itself optically thick), full set at `balanced`: measured 1.15 / 0.95 / 0.74 %
/// RMS with 32 768 reference paths; 2.06 / 1.79 / 1.33 % before the order loop's tail was
/// taken at the ratio's top (docs/accuracy.md, "Energy"). About 90 s on 2 cores.
#[test]
fn upwelling_light_of_a_thick_haze_matches_the_reference() {
    upwelling_within("haze τ 5, black ground", &haze(5.0, 0.0), 32_768, 0.02);
}

#[test]
#[ignore = "about half an hour on 2 cores (the thick hazes build the full balanced set); prints only: docs/accuracy.md has the figures"]
fn upwelling_light_of_hazy_and_white_skies_against_the_reference() {
    for (name, p) in [
        ("rayleigh ×10, white ground", rayleigh(10.0, 1.0)),
        ("haze τ 2, white ground", haze(2.0, 1.0)),
        ("haze τ 5, black ground", haze(5.0, 0.0)),
        ("rayleigh ×30, white ground", rayleigh(30.0, 1.0)),
    ] {
        for plan in [Plan::Full, Plan::Scene] {
            let rms = upwelling_rms(&p, Quality::Balanced, plan, 8192);
            println!(
                "upwelling {name} ({plan:?}): RMS {:.4} {:.4} {:.4}",
                rms[0], rms[1], rms[2]
            );
        }
    }
}
