//! The LUT core against closed forms and invariants.
// Channels index several parallel arrays (radiance, coefficients, expected values).
#![allow(clippy::needless_range_loop)]

use glam::DVec3;
use skyserve::atmosphere::{
    Atmosphere, AtmosphereParams, phase_mie, phase_rayleigh, preset, preset_at,
};
use skyserve::geometry::direction_from_angles;
use skyserve::lut::medium::transmittance_of;
use skyserve::lut::{LutOptions, LutSet, Quality};
use skyserve::render::{RadianceParts, radiance};
use std::f64::consts::PI;
use std::sync::Arc;

fn build(p: &AtmosphereParams, quality: Quality, max_orders: Option<u32>) -> LutSet {
    let a = Arc::new(Atmosphere::new(p).expect("valid atmosphere"));
    LutSet::build(
        a,
        LutOptions {
            quality,
            max_orders,
            ..Default::default()
        },
    )
}

fn dir(zenith_deg: f64, azimuth_deg: f64) -> DVec3 {
    DVec3::from_array(direction_from_angles(
        zenith_deg.to_radians(),
        azimuth_deg.to_radians(),
    ))
}

const NO_SUN: RadianceParts = RadianceParts { sun_disc: false };

#[test]
fn empty_atmosphere_is_transparent_and_dark() {
    let mut p = preset("earth-rgb").unwrap();
    p.rayleigh = None;
    p.mie = None;
    p.ozone = None;
    let lut = build(&p, Quality::Draft, None);
    assert_eq!(lut.orders.orders_computed, 0);
    let rb = p.bottom_radius_m;
    let sun = dir(40.0, 90.0);
    for (z, a) in [(0.0, 0.0), (45.0, 90.0), (89.9, 270.0), (60.0, 180.0)] {
        let l = radiance(&lut, rb + 10.0, dir(z, a), sun, NO_SUN);
        assert!(l.iter().all(|&v| v == 0.0), "sky view {z}°: {l:?}");
    }
    // Transmittance 1 everywhere.
    let g = &lut.groups[0].coefficients;
    for mu in [-1.0, -0.3, 0.0, 0.2, 1.0] {
        let t = transmittance_of(g.optical_depth(lut.columns.to_top(rb + 100.0, mu)));
        assert_eq!(t.x, 1.0);
    }
    // The ground is lit by the unattenuated sun: L = a/π · E · cos θs, exactly.
    let l = radiance(&lut, rb + 10.0, dir(180.0, 0.0), sun, NO_SUN);
    for c in 0..3 {
        let expect = p.ground_albedo[c] / PI * p.solar_irradiance[c] * 40f64.to_radians().cos();
        assert!(
            (l[c] / expect - 1.0).abs() < 1e-4,
            "ground {c}: {} vs {expect}",
            l[c]
        );
    }
}

/// Rayleigh-only Earth with its coefficients scaled by `k` and a black ground.
fn rayleigh_scaled(k: f64) -> AtmosphereParams {
    let mut p = preset_at("rayleigh-only", &[680.0, 550.0, 440.0]).unwrap();
    for b in &mut p.rayleigh.as_mut().unwrap().scattering_per_m {
        *b *= k;
    }
    p.ground_albedo = vec![0.0; 3];
    p
}

#[test]
fn vertical_transmittance_matches_the_closed_form() {
    // T = exp(−β · H · (1 − e^{−(top − bottom)/H})) for a vertical ray from the ground.
    let p = rayleigh_scaled(1.0);
    let lut = build(&p, Quality::Draft, Some(1));
    let h = 8000.0;
    let thickness = p.top_radius_m - p.bottom_radius_m;
    let g = &lut.groups[0].coefficients;
    let t = transmittance_of(g.optical_depth(lut.columns.to_top(p.bottom_radius_m, 1.0)));
    for c in 0..3 {
        let beta = p.rayleigh.as_ref().unwrap().scattering_per_m[c];
        let expect = (-beta * h * (1.0 - (-thickness / h).exp())).exp();
        assert!(
            ((t[c] as f64) / expect - 1.0).abs() < 1e-5,
            "channel {c}: {} vs {expect}",
            t[c]
        );
    }
}

#[test]
fn thin_single_scattering_at_the_zenith_matches_the_closed_form() {
    // Optically thin, sun and view at the zenith (scattering angle 0):
    // L = E · p(0) · β · H · (1 − e^{−(top − bottom)/H}).
    let p = rayleigh_scaled(1e-4);
    let lut = build(&p, Quality::Draft, Some(1));
    let h = 8000.0;
    let thickness = p.top_radius_m - p.bottom_radius_m;
    let l = radiance(
        &lut,
        p.bottom_radius_m,
        dir(0.0, 0.0),
        dir(0.0, 0.0),
        NO_SUN,
    );
    for c in 0..3 {
        let beta = p.rayleigh.as_ref().unwrap().scattering_per_m[c];
        let expect =
            p.solar_irradiance[c] * phase_rayleigh(1.0) * beta * h * (1.0 - (-thickness / h).exp());
        assert!(
            (l[c] / expect - 1.0).abs() < 1e-3,
            "channel {c}: {} vs {expect}",
            l[c]
        );
    }
    // The same for a thin Mie-only layer with its forward peak.
    let mut m = preset("earth-rgb").unwrap();
    m.rayleigh = None;
    m.ozone = None;
    m.ground_albedo = vec![0.0; 3];
    let mie = m.mie.as_mut().unwrap();
    mie.scattering_per_m = vec![1e-9; 3];
    mie.extinction_per_m = vec![1e-9; 3];
    let g = mie.g;
    let lut = build(&m, Quality::Draft, Some(1));
    let l = radiance(
        &lut,
        m.bottom_radius_m,
        dir(0.0, 0.0),
        dir(0.0, 0.0),
        NO_SUN,
    );
    let expect = m.solar_irradiance[1]
        * phase_mie(1.0, g)
        * 1e-9
        * 1200.0
        * (1.0 - (-thickness / 1200.0f64).exp());
    assert!((l[1] / expect - 1.0).abs() < 1e-3, "{} vs {expect}", l[1]);
}

#[test]
fn orders_shrink_and_thin_skies_stop_early() {
    let lut = build(&preset("earth-rgb").unwrap(), Quality::Draft, None);
    let norms = &lut.orders.order_norms;
    assert!(norms.len() >= 3, "{norms:?}");
    for w in norms.windows(2) {
        assert!(w[1] < w[0], "each order smaller than the last: {norms:?}");
    }
    assert!(lut.orders.converged);
    // Stopped either by the last order or by a geometric tail whose error is below tolerance.
    assert!(
        lut.orders.last_order_rel < 1e-3 || lut.orders.estimated_remaining_rel < 1e-3,
        "{:?}",
        lut.orders
    );
    // The early stop changes no radiance by more than the tolerance: against a loop run to
    // 1e-6 (every order computed, no early tail), views from the zenith to below the horizon.
    let a = Arc::new(Atmosphere::new(&preset("earth-rgb").unwrap()).expect("valid"));
    let exact = LutSet::build(
        a,
        LutOptions {
            quality: Quality::Draft,
            tolerance: 1e-6,
            max_orders: None,
        },
    );
    assert!(exact.orders.orders_computed > lut.orders.orders_computed);
    let sun = dir(50.0, 90.0);
    for (z, az) in [
        (0.0, 0.0),
        (45.0, 90.0),
        (80.0, 270.0),
        (89.5, 90.0),
        (120.0, 0.0),
    ] {
        let r = 6_360_000.0 + 10.0;
        let l = radiance(&lut, r, dir(z, az), sun, NO_SUN);
        let e = radiance(&exact, r, dir(z, az), sun, NO_SUN);
        for c in 0..3 {
            assert!(
                (l[c] / e[c] - 1.0).abs() < 1e-3,
                "view {z}°: {} vs {}",
                l[c],
                e[c]
            );
        }
    }
    // A thin Rayleigh-only sky (a tenth of Earth's air) converges in at most five orders.
    let thin = build(&rayleigh_scaled(0.1), Quality::Draft, None);
    assert!(thin.orders.orders_computed <= 5, "{:?}", thin.orders);
    assert!(thin.orders.converged);
    // A hazy sky needs more orders than a clear one.
    let hazy = build(&preset("earth-hazy").unwrap(), Quality::Draft, None);
    assert!(
        hazy.orders.orders_computed > lut.orders.orders_computed,
        "{:?}",
        hazy.orders
    );
}

#[test]
fn single_scattering_only_is_below_all_orders() {
    let p = preset("earth-rgb").unwrap();
    let one = build(&p, Quality::Draft, Some(1));
    let all = build(&p, Quality::Draft, None);
    assert_eq!(one.orders.orders_computed, 1);
    let sun = dir(60.0, 90.0);
    for (z, a) in [(0.0, 0.0), (70.0, 270.0), (89.0, 90.0), (120.0, 0.0)] {
        let l1 = radiance(&one, p.bottom_radius_m, dir(z, a), sun, NO_SUN);
        let ln = radiance(&all, p.bottom_radius_m, dir(z, a), sun, NO_SUN);
        for c in 0..3 {
            assert!(
                l1[c] < ln[c],
                "view {z}/{a} channel {c}: {} !< {}",
                l1[c],
                ln[c]
            );
            // Multiple scattering is a correction, not the bulk, on a clear day.
            assert!(l1[c] > 0.4 * ln[c], "view {z}/{a} channel {c}");
        }
    }
}

#[test]
fn radiance_is_non_negative_finite_and_symmetric_about_the_sun_plane() {
    let p = preset("earth-rgb").unwrap();
    let lut = build(&p, Quality::Draft, None);
    for alt in [0.0, 2000.0, 30_000.0, 400_000.0] {
        let r = p.bottom_radius_m + alt;
        for sun_z in [0.0, 45.0, 80.0, 90.0, 96.0] {
            let sun = dir(sun_z, 90.0);
            for z in (0..=36).map(|i| i as f64 * 5.0) {
                for da in [0.0, 30.0, 90.0, 150.0, 180.0] {
                    let a = radiance(&lut, r, dir(z, 90.0 + da), sun, NO_SUN);
                    let b = radiance(&lut, r, dir(z, 90.0 - da), sun, NO_SUN);
                    for c in 0..3 {
                        assert!(
                            a[c].is_finite() && a[c] >= 0.0,
                            "alt {alt} sun {sun_z} view {z}/{da}"
                        );
                        let tol = 1e-5 * a[c].abs().max(b[c].abs()) + 1e-12;
                        assert!((a[c] - b[c]).abs() <= tol, "asymmetric: {a:?} vs {b:?}");
                    }
                }
            }
        }
    }
}

#[test]
fn the_sun_disc_is_the_transmitted_solar_radiance() {
    let p = preset("earth-rgb").unwrap();
    let lut = build(&p, Quality::Draft, None);
    let sun = dir(30.0, 90.0);
    let with = radiance(
        &lut,
        p.bottom_radius_m,
        sun,
        sun,
        RadianceParts { sun_disc: true },
    );
    let without = radiance(&lut, p.bottom_radius_m, sun, sun, NO_SUN);
    let alpha = p.sun_angular_radius_rad;
    let omega = 2.0 * PI * (1.0 - alpha.cos());
    let g = &lut.groups[0].coefficients;
    let t = transmittance_of(g.optical_depth(lut.columns.to_top(p.bottom_radius_m, sun.y)));
    for c in 0..3 {
        let disc = with[c] - without[c];
        let expect = p.solar_irradiance[c] / omega * t[c] as f64;
        assert!((disc / expect - 1.0).abs() < 1e-4, "{disc} vs {expect}");
    }
    // Redder at sunset: the blue channel loses more.
    assert!(t.z < t.x);
}

#[test]
fn space_observers_see_the_lit_planet_and_black_space() {
    let p = preset("earth-rgb").unwrap();
    let lut = build(&p, Quality::Draft, None);
    let r = 10.0 * p.bottom_radius_m;
    let sun = dir(0.0, 0.0);
    // Looking away from the planet: nothing.
    let up = radiance(&lut, r, dir(0.0, 0.0), sun, NO_SUN);
    assert!(up.iter().all(|&v| v == 0.0));
    // Looking down at the sunlit planet: bright, bluish haze over a grey ground.
    let down = radiance(&lut, r, dir(180.0, 0.0), sun, NO_SUN);
    assert!(down.iter().all(|&v| v > 0.0), "{down:?}");
    assert!(down[2] > down[0]);
}

#[test]
fn spectral_mode_agrees_with_rgb_mode_in_luminance() {
    use skyserve::render::units::{UnitConverter, Units};
    // 16 wavelengths integrated against the CIE functions vs the three RGB samples: the same
    // sky, so luminance agrees to the accuracy of the 3-sample approximation (a few per cent).
    let rgb = build(&preset("earth-rgb").unwrap(), Quality::Draft, None);
    let spec = build(&preset("earth-spectral").unwrap(), Quality::Draft, None);
    assert_eq!(spec.groups.len(), 4);
    let sun = dir(40.0, 90.0);
    let rb = 6_360_000.0;
    let (c_rgb, c_spec) = (
        UnitConverter::new(&rgb.atmosphere, Units::Luminance),
        UnitConverter::new(&spec.atmosphere, Units::Luminance),
    );
    for (z, a) in [(0.0, 0.0), (60.0, 270.0), (85.0, 90.0)] {
        let y_rgb = c_rgb.luminance(&radiance(&rgb, rb, dir(z, a), sun, NO_SUN));
        let l = radiance(&spec, rb, dir(z, a), sun, NO_SUN);
        assert_eq!(l.len(), 16);
        let y_spec = c_spec.luminance(&l);
        assert!(
            (y_spec / y_rgb - 1.0).abs() < 0.08,
            "view {z}/{a}: {y_spec} vs {y_rgb}"
        );
        // Blue sky: the spectral radiance falls with wavelength away from the sun.
        if z < 70.0 {
            assert!(l[1] > l[14], "{l:?}");
        }
    }
}

#[test]
fn the_transfer_series_takes_the_neighbours_light_high_up() {
    // From 30 km by day the views into the sky see mostly multiple scattering of the air below
    // (brighter than the air around the observer). A scene's transfer series, which takes
    // each order ≥ 3 from the light its neighbours receive, matches the order loop run to
    // convergence on the same scene there, channel by channel: 2.3 % RMS and 1.8 % low on
    // average (sun 0°) while the series assumed that a point's neighbours receive what it
    // does, 1.2 % RMS and 0.7–0.8 % low since (docs/accuracy.md, "The transfer series from
    // the neighbours' light").
    use skyserve::lut::Domain;
    let a = Arc::new(Atmosphere::new(&preset("earth").unwrap()).unwrap());
    let r = a.bottom_radius + 30_000.0;
    for sun_zenith in [0.0, 45.0] {
        let sun = dir(sun_zenith, 90.0);
        let domain = Domain::Scene {
            observer_radius: r,
            mu_s: sun.y,
            ground_views: true,
        };
        let set = |max_orders| {
            let options = LutOptions {
                max_orders,
                ..Default::default()
            };
            LutSet::build_domain(a.clone(), options, domain)
        };
        let (series, looped) = (set(None), set(Some(24)));
        assert_eq!(series.orders.method, "moments and transfer series");
        let (mut sq, mut mean, mut n) = (0.0, 0.0, 0);
        for z in [0.0, 20.0, 40.0, 60.0, 75.0, 85.0, 88.0] {
            for az in [0.0, 60.0, 120.0, 180.0] {
                let v = dir(z, az);
                let s = radiance(&series, r, v, sun, NO_SUN);
                let l = radiance(&looped, r, v, sun, NO_SUN);
                for c in 0..s.len() {
                    let e = s[c] / l[c] - 1.0;
                    sq += e * e;
                    mean += e;
                    n += 1;
                }
            }
        }
        let (rms, mean) = ((sq / n as f64).sqrt(), mean / n as f64);
        println!("sun {sun_zenith}°: series vs loop from 30 km RMS {rms:.4}, mean {mean:+.4}");
        assert!(rms < 0.016 && mean.abs() < 0.011, "RMS {rms}, mean {mean}");
    }
}
