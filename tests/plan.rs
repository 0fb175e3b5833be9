//! The plan leaves out what a scene does not need: each rule takes effect, says so,
//! and leaves the answer unchanged within tolerance.
//!
//! One test function (this file is its own process): the Mie work counter is global.

use glam::DVec3;
use skyserve::atmosphere::{Atmosphere, preset};
use skyserve::geometry::direction_from_angles;
use skyserve::lut::{Domain, LutOptions, LutSet, MIE_WORK, Quality};
use skyserve::render::transmittance::transmittance;
use skyserve::render::{RadianceParts, radiance};
use std::sync::Arc;
use std::sync::atomic::Ordering;

fn dir(z: f64, a: f64) -> DVec3 {
    DVec3::from_array(direction_from_angles(z.to_radians(), a.to_radians()))
}

fn options(quality: Quality, max_orders: Option<u32>) -> LutOptions {
    LutOptions {
        quality,
        max_orders,
        ..Default::default()
    }
}

fn skipped(lut: &LutSet, what: &str) -> bool {
    lut.plan.skipped.iter().any(|i| i.what == what)
}

#[test]
fn leave_out_rules_take_effect() {
    let earth = Arc::new(Atmosphere::new(&preset("earth").unwrap()).unwrap());
    let rayleigh = Arc::new(Atmosphere::new(&preset("rayleigh-only").unwrap()).unwrap());
    let rb = earth.bottom_radius;
    let sun = dir(40.0, 90.0);
    let scene = Domain::Scene {
        observer_radius: rb + 100.0,
        mu_s: sun.y,
        ground_views: true,
    };

    // No Mie medium: no Mie table, no Mie phase in the density, no Mie work at all.
    let before = MIE_WORK.load(Ordering::Relaxed);
    let r_full = LutSet::build(rayleigh.clone(), options(Quality::Draft, None));
    let r_scene = LutSet::build_domain(rayleigh.clone(), options(Quality::Draft, None), scene);
    assert_eq!(
        MIE_WORK.load(Ordering::Relaxed),
        before,
        "Rayleigh-only did Mie work"
    );
    assert!(r_full.groups[0].single.mie.is_none());
    assert!(skipped(&r_full, "mie") && skipped(&r_full, "ozone"));
    assert!(skipped(&r_scene, "mie"));
    // ... while Earth does Mie work.
    let e_full = LutSet::build(earth.clone(), options(Quality::Draft, None));
    assert!(MIE_WORK.load(Ordering::Relaxed) > before);
    assert!(!skipped(&e_full, "mie"));

    // A thin sky stops early; a hazy one goes on as long as it needs.
    assert!(r_full.orders.orders_computed <= 7, "{:?}", r_full.orders);
    let hazy = Arc::new(Atmosphere::new(&preset("earth-hazy").unwrap()).unwrap());
    let h = LutSet::build(hazy, options(Quality::Draft, None));
    assert!(h.orders.orders_computed > e_full.orders.orders_computed);

    // max_orders = 1: no multiple scattering table, and the plan says why.
    let single = LutSet::build(earth.clone(), options(Quality::Draft, Some(1)));
    assert!(single.groups[0].multiple.is_none());
    assert!(skipped(&single, "multiple scattering"));

    // The scene plan: a sky-view table instead of the 4-D single scattering, listed as
    // skipped, and the same sky as the full set within the published error (docs/accuracy.md:
    // balanced full and scene both within 2 % RMS of the reference in daylight).
    let e_scene = LutSet::build_domain(earth.clone(), options(Quality::Balanced, None), scene);
    let e_bal = LutSet::build(earth.clone(), options(Quality::Balanced, None));
    assert!(e_scene.skyview.is_some() && e_scene.groups[0].single.rayleigh.is_none());
    assert!(skipped(&e_scene, "4-D single scattering"));
    assert!(e_scene.plan.has_built("sky view"));
    // Far less built: measured in table bytes, not wall time (a timed assertion flakes on
    // a shared 2-core machine; `skyserve bench` measures the time: 245 ms against 1.76 s).
    assert!(
        e_scene.bytes() * 10 < e_bal.bytes(),
        "scene {} bytes vs full {} bytes",
        e_scene.bytes(),
        e_bal.bytes()
    );
    let parts = RadianceParts { sun_disc: false };
    let mut sq = 0.0;
    let mut n = 0;
    for z in [0.0, 30.0, 60.0, 80.0, 88.0, 95.0, 120.0, 180.0] {
        for a in [90.0, 180.0, 270.0] {
            let v = dir(z, a);
            let s = radiance(&e_scene, rb + 100.0, v, sun, parts);
            let f = radiance(&e_bal, rb + 100.0, v, sun, parts);
            for c in 0..3 {
                let e = s[c] / f[c] - 1.0;
                assert!(
                    e.abs() < 0.05,
                    "view {z}/{a} channel {c}: scene {} full {}",
                    s[c],
                    f[c]
                );
                sq += e * e;
                n += 1;
            }
        }
    }
    let rms = (sq / n as f64).sqrt();
    assert!(rms < 0.02, "scene vs full RMS {rms}");

    // The sun 12° below the horizon of an observer on the ground: the direct term (the disc,
    // the direct light on the ground) is left out and the plan says why. Unchanged: the full
    // set's direct factor is exactly 0 at every ground point the observer sees, and the disc
    // is behind the ground.
    let deep = dir(102.0, 90.0);
    let night = LutSet::build_domain(
        earth.clone(),
        options(Quality::Draft, None),
        Domain::Scene {
            observer_radius: rb + 2.0,
            mu_s: deep.y,
            ground_views: true,
        },
    );
    assert!(skipped(&night, "direct sun") && !night.direct_sun);
    for z in [90.001, 91.0, 100.0, 135.0, 180.0] {
        for a in [0.0, 90.0, 180.0, 270.0] {
            let v = dir(z, a);
            let r0 = rb + 2.0;
            let d = skyserve::geometry::distance_to_inner_sphere(r0, v.y, rb);
            let mu_s_g = skyserve::geometry::mu_s_at(r0, deep.y, v.dot(deep), d, rb);
            let f = e_full.groups[0].sun.direct_irradiance_factor(rb, mu_s_g);
            assert_eq!(f, glam::Vec4::ZERO, "view {z}/{a}: direct factor {f}");
        }
    }
    // Toward the set sun (a ground view): no disc, only sky light on the ground, which
    // 12° below the horizon neither table resolves well (measured against the reference at
    // the zenith: +120 % draft scene, +170 % balanced full; the reference itself runs out of
    // paths on the ground), so the bound is loose: a disc would be ×10⁴ brighter.
    let with_disc = RadianceParts { sun_disc: true };
    let full_at_sun = radiance(&e_full, rb + 2.0, deep, deep, with_disc);
    let night_at_sun = radiance(&night, rb + 2.0, deep, deep, with_disc);
    assert!(
        night_at_sun
            .iter()
            .zip(&full_at_sun)
            .all(|(a, b)| *a <= b * 4.0 + 1e-9),
        "night {night_at_sun:?} full {full_at_sun:?}"
    );
    // The rule holds back where the sun still reaches: 2° below the horizon seen from
    // 10 km (the horizon dips 3.2° there), or at the horizon from the ground.
    for (h, z) in [(10_000.0, 92.0f64), (2.0, 90.2)] {
        let s = LutSet::build_domain(
            earth.clone(),
            options(Quality::Draft, None),
            Domain::Scene {
                observer_radius: rb + h,
                mu_s: z.to_radians().cos(),
                ground_views: true,
            },
        );
        assert!(
            s.direct_sun && !skipped(&s, "direct sun"),
            "altitude {h}, sun {z}°"
        );
    }

    // Views that cannot reach the ground skip it: the sky-view's ground half is not
    // integrated, the plan says so, and every sky view is the same to the last bit.
    let sky_only = LutSet::build_domain(
        earth.clone(),
        options(Quality::Balanced, None),
        Domain::Scene {
            observer_radius: rb + 100.0,
            mu_s: sun.y,
            ground_views: false,
        },
    );
    assert!(skipped(&sky_only, "ground views") && !skipped(&e_scene, "ground views"));
    let sv = sky_only.skyview.as_ref().expect("sky view");
    let ground_half = &sv.cells[sv.half * sv.azimuth * sv.groups..];
    assert!(ground_half.iter().all(|c| *c == Default::default()));
    for z in [0.0, 30.0, 60.0, 85.0, 89.9] {
        for a in [0.0, 90.0, 200.0] {
            let v = dir(z, a);
            assert_eq!(
                radiance(&sky_only, rb + 100.0, v, sun, parts),
                radiance(&e_scene, rb + 100.0, v, sun, parts),
                "view {z}/{a}"
            );
        }
    }

    // A transmittance-only question builds only the transmittance table and says so; its
    // answers are the full set's to the last bit (the same table at the same size).
    let t_only = LutSet::build_domain(
        earth.clone(),
        options(Quality::Draft, None),
        Domain::Transmittance,
    );
    for what in [
        "single scattering",
        "multiple scattering",
        "ground irradiance",
    ] {
        assert!(skipped(&t_only, what), "{what}");
    }
    assert!(t_only.groups[0].single.rayleigh.is_none() && t_only.groups[0].multiple.is_none());
    assert!(t_only.bytes() * 10 < e_full.bytes());
    for (z, d) in [
        (0.0, None),
        (89.0, None),
        (95.0, None),
        (60.0, Some(5_000.0)),
        (89.9, Some(50_000.0)),
    ] {
        let v = dir(z, 90.0);
        let a = transmittance(&t_only, rb + 100.0, v, d);
        assert_eq!(a, transmittance(&e_full, rb + 100.0, v, d), "view {z}°");
        assert!(a.iter().all(|t| *t > 0.0 && *t <= 1.0), "view {z}°: {a:?}");
        // T(x→x+d) · T(x+d→end) = T(x→end): column densities add along a ray.
        if let Some(d) = d {
            let whole = transmittance(&t_only, rb + 100.0, v, None);
            let r_d = ((rb + 100.0f64).powi(2) + d * d + 2.0 * (rb + 100.0) * d * v.y).sqrt();
            let up = (v.y * (rb + 100.0) + d) / r_d;
            let far = dir(up.clamp(-1.0, 1.0).acos().to_degrees(), 90.0);
            let rest = transmittance(&t_only, r_d, far, None);
            for c in 0..3 {
                let e = a[c] * rest[c] / whole[c] - 1.0;
                assert!(e.abs() < 2e-3, "view {z}°, {d} m: product off by {e:+.2e}");
            }
        }
    }

    // From space the scene plan falls back to the full tables and says so.
    let space = LutSet::build_domain(
        earth.clone(),
        options(Quality::Draft, None),
        Domain::Scene {
            observer_radius: 10.0 * rb,
            mu_s: 0.5,
            ground_views: true,
        },
    );
    assert!(space.skyview.is_none() && skipped(&space, "scene plan"));

    // So does a scene under a haze whose forward lobe is optically thick (τ 2, g 0.7: the
    // scene's coarse order loop gained light at every order); two orders keep it quick.
    let mut p = preset("earth-rgb").unwrap();
    if let Some(m) = p.mie.as_mut() {
        m.scattering_per_m = vec![2.0 / m.scale_height_m; 3];
        m.extinction_per_m = m.scattering_per_m.clone();
        m.g = 0.7;
    }
    let thick = Arc::new(Atmosphere::new(&p).unwrap());
    let thick_scene = LutSet::build_domain(thick.clone(), options(Quality::Draft, Some(2)), scene);
    assert!(
        thick_scene.domain == Domain::Full && skipped(&thick_scene, "scene plan"),
        "{:?}",
        thick_scene.plan
    );
    let thick_full = LutSet::build(thick, options(Quality::Draft, Some(2)));
    for z in [0.0, 60.0, 89.0, 120.0] {
        let v = dir(z, 30.0);
        let (a, b) = (
            radiance(&thick_scene, rb + 100.0, v, sun, parts),
            radiance(&thick_full, rb + 100.0, v, sun, parts),
        );
        assert_eq!(a, b, "view {z}°: the fallback is the full set");
    }

    // A thin sky's scene sums its orders ≥ 2 by the moments and the transfer series instead
    // of the order loop, and says so; the answer agrees with the loop's (run to the
    // tolerance with `max_orders`, which the series cannot honour) within the published
    // scene error. A hazy sky, or a request for an exact number of orders, runs the loop.
    assert_eq!(e_scene.orders.method, "moments and transfer series");
    assert!(skipped(&e_scene, "order loop") && e_scene.groups[0].multiple.is_none());
    let looped = LutSet::build_domain(earth.clone(), options(Quality::Balanced, Some(32)), scene);
    assert_eq!(looped.orders.method, "order loop");
    assert!(!skipped(&looped, "order loop") && looped.orders.orders_computed >= 4);
    let (mut sq, mut n) = (0.0, 0);
    for z in [0.0, 30.0, 60.0, 80.0, 88.0, 89.5, 90.5, 95.0, 120.0, 180.0] {
        for a in [0.0, 90.0, 180.0, 270.0] {
            let v = dir(z, a);
            let s = radiance(&e_scene, rb + 100.0, v, sun, parts);
            let l = radiance(&looped, rb + 100.0, v, sun, parts);
            for c in 0..3 {
                let e = s[c] / l[c] - 1.0;
                assert!(
                    e.abs() < 0.05,
                    "view {z}/{a} channel {c}: series {} loop {}",
                    s[c],
                    l[c]
                );
                sq += e * e;
                n += 1;
            }
        }
    }
    let rms = (sq / n as f64).sqrt();
    assert!(rms < 0.02, "series vs loop RMS {rms}");
    let hazy = Arc::new(Atmosphere::new(&preset("earth-hazy").unwrap()).unwrap());
    let h_scene = LutSet::build_domain(hazy.clone(), options(Quality::Draft, None), scene);
    assert_eq!(h_scene.orders.method, "order loop");
    assert!(!skipped(&h_scene, "order loop"));

    // One altitude, many suns: the transfer table over every sun angle, no sky view, each
    // view integrated when asked; it answers every sun as that sun's own scene does, within
    // the published scene error. A sky that needs the order loop gets the full set.
    let r0 = rb + 100.0;
    let alt = LutSet::build_domain(
        earth.clone(),
        options(Quality::Balanced, None),
        Domain::Altitude {
            observer_radius: r0,
        },
    );
    assert!(
        matches!(alt.domain, Domain::Altitude { .. }),
        "{:?}",
        alt.plan
    );
    assert!(alt.skyview.is_none() && skipped(&alt, "sky view"));
    assert_eq!(alt.orders.method, "moments and transfer series");
    let (mut sq, mut n) = (0.0, 0);
    for sun_z in [10.0, 50.0, 85.0, 93.0] {
        let s_dir = dir(sun_z, 30.0);
        let own = LutSet::build_domain(
            earth.clone(),
            options(Quality::Balanced, None),
            Domain::Scene {
                observer_radius: r0,
                mu_s: s_dir.y,
                ground_views: true,
            },
        );
        for z in [0.0, 45.0, 80.0, 89.0, 91.0, 120.0] {
            for a in [0.0, 90.0, 210.0] {
                let v = dir(z, a);
                let x = radiance(&alt, r0, v, s_dir, parts);
                let y = radiance(&own, r0, v, s_dir, parts);
                for c in 0..3 {
                    let e = x[c] / y[c] - 1.0;
                    // Twilight falls by ×5 per degree of sun: the two sun axes (the scene's
                    // texels crowded at its own sun, the altitude set's 36 over every sun
                    // crowded at the horizon) interpolate it differently.
                    let bound = if sun_z > 90.0 { 0.10 } else { 0.05 };
                    assert!(
                        e.abs() < bound,
                        "sun {sun_z}, view {z}/{a} channel {c}: altitude {} scene {}",
                        x[c],
                        y[c]
                    );
                    sq += e * e;
                    n += 1;
                }
            }
        }
    }
    let rms = (sq / n as f64).sqrt();
    println!("altitude vs scene RMS {rms}");
    assert!(rms < 0.02, "altitude vs scene RMS {rms}");
    let h_alt = LutSet::build_domain(
        hazy,
        options(Quality::Draft, None),
        Domain::Altitude {
            observer_radius: r0,
        },
    );
    assert!(h_alt.domain == Domain::Full && skipped(&h_alt, "altitude set"));
}
