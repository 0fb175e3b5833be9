//! A path tracer written against the `/v1/medium` answer alone — its analytic form (base
//! coefficients, scale heights, the ozone tent), the planet's radii, the phase functions, the
//! solar irradiance and the ground's albedo — reproduces `/v1/radiance` and the in-scatter of
//! `/v1/segments`: what a renderer that traces this medium itself would see. Nothing of the
//! crate is used but the running server (tests/common).
//!
//! Order 1 is computed deterministically (midpoint quadrature along the view, crowded toward
//! its lowest point, with a shadow ray's transmittance at every piece); orders ≥ 2 by Monte
//! Carlo: a first vertex drawn on the view's pieces by their weight `T σs Δs`, a direction
//! drawn from the phase functions, then a path with free flights by inverting the marched
//! optical depth, next-event estimation toward the sun at every vertex and Lambertian bounces.
//! Fixed seeds; the standard error of the Monte Carlo part is stated and allowed for (3σ).
//! The sun is a point here (every scene keeps it ≥ 10° above every horizon the paths reach
//! that matters), the disc's solid angle is not part of the radiance.
//!
//! (The transmittance of a segment against `exp(−∫σt ds)` from `/v1/medium`'s coefficients
//! per altitude, and a segment out of the atmosphere against the sky, are checked in
//! tests/aerial.rs, `the_endpoints_agree_with_each_other`.)

#[path = "../common/mod.rs"]
mod common;
mod tracer;

use common::Server;
use serde_json::json;
use tracer::{Medium, Scene, V3, dir, floats};

/// Paths per view and channel (three times as many for the hazy sky, whose orders ≥ 2 are
/// most of its light): ~25 s for the whole file on 2 cores in release, the sets built included.
const PATHS: usize = 3000;

/// Compares what the tracer finds with the server's answers; returns the worst |error| − 3σ.
fn compare(label: &str, server: &[f64], traced: &[V3], tol: f64) -> f64 {
    let mut worst = f64::NEG_INFINITY;
    for (c, (&got, t)) in server.iter().zip(traced).enumerate() {
        let want = t[0] + t[1];
        let (err, sigma) = (got / want - 1.0, t[2] / want);
        eprintln!(
            "{label} channel {c}: server {got:.5e} tracer {want:.5e} (order 1 {:.5e}) \
             {:+.2} % (noise {:.2} %)",
            t[0],
            100.0 * err,
            100.0 * sigma
        );
        worst = worst.max(err.abs() - 3.0 * sigma);
        assert!(
            err.abs() < tol + 3.0 * sigma,
            "{label} channel {c}: server {got} vs tracer {want} ({:+.2} %, 1σ {:.2} %)",
            100.0 * err,
            100.0 * sigma
        );
    }
    worst
}

#[test]
fn a_path_tracer_of_the_medium_answer_sees_the_same_sky_and_segments() {
    // Agreement, not latency, is the point here: the hazy sky's full set takes 11–14 s on two
    // quiet cores, and this test's tracer shares them with the other test binaries.
    let s = Server::quiet(&["--request-timeout", "300s"]);
    // (preset, sun zenith°, paths, tolerance beyond 3σ): docs/accuracy.md has the figures.
    for (k, (preset, sun_zenith, paths, tol)) in [
        ("earth", 50.0, PATHS, 0.03),
        ("earth", 80.0, PATHS, 0.03),
        ("earth-hazy", 60.0, 3 * PATHS, 0.05),
    ]
    .into_iter()
    .enumerate()
    {
        let t0 = std::time::Instant::now();
        let atmosphere = json!({"preset": preset});
        let r = s.post(
            "/v1/medium",
            &json!({"atmosphere": atmosphere, "altitudes_m": [0]}),
        );
        assert_eq!(r.status, 200, "{}", r.text());
        let mut m = Medium::from_answer(&r.json());
        // The RGB three (680, 550, 440 nm, the first channels of every Earth preset) keep the
        // file's run time; the other five wavelengths are the same code.
        m.channels = m.channels.min(3);
        let h0 = 10.0;
        let sun = dir(sun_zenith, 90.0);
        let scene = Scene {
            m: &m,
            eye: [0.0, m.rb + h0, 0.0],
            sun,
        };
        let common = json!({"atmosphere": atmosphere, "observer": {"altitude_m": h0},
                            "sun": {"zenith_deg": sun_zenith, "azimuth_deg": 90}});
        // Views of the sky, one of the ground.
        let views = [
            (0.0, 0.0),
            (60.0, 90.0),
            (85.0, 270.0),
            (89.0, 120.0),
            (100.0, 0.0),
        ];
        let mut body = common.clone();
        body["views"] = json!(
            views
                .iter()
                .map(|&(z, a)| json!({"zenith_deg": z, "azimuth_deg": a}))
                .collect::<Vec<_>>()
        );
        let sky = s.post("/v1/radiance", &body);
        assert_eq!(sky.status, 200, "{}", sky.text());
        let sky = sky.json();
        let mut worst = f64::NEG_INFINITY;
        for (i, &(z, a)) in views.iter().enumerate() {
            let traced =
                scene.inscatter(dir(z, a), f64::INFINITY, true, paths, (k * 100 + i) as u64);
            let label = format!("{preset} sun {sun_zenith}° radiance ({z}°, {a}°)");
            worst = worst.max(compare(&label, &floats(&sky["radiance"][i]), &traced, tol));
        }
        // Segments: horizontal toward and away from the sun, slanted, and one to the ground.
        let segs = [
            (90.0, 90.0, 5_000.0),
            (90.0, 270.0, 30_000.0),
            (80.0, 90.0, 20_000.0),
            (45.0, 0.0, 10_000.0),
            (92.0, 120.0, 2_000.0),
        ];
        let mut body = common.clone();
        body["segments"] = json!(
            segs.iter()
                .map(|&(z, a, d)| json!({"zenith_deg": z, "azimuth_deg": a, "distance_m": d}))
                .collect::<Vec<_>>()
        );
        let ans = s.post("/v1/segments", &body);
        assert_eq!(ans.status, 200, "{}", ans.text());
        let ans = ans.json();
        for (i, &(z, a, d)) in segs.iter().enumerate() {
            let traced = scene.inscatter(dir(z, a), d, false, paths, (k * 100 + 50 + i) as u64);
            let label = format!("{preset} sun {sun_zenith}° segment ({z}°, {a}°, {d} m)");
            worst = worst.max(compare(
                &label,
                &floats(&ans["segments"][i]["inscatter"]),
                &traced,
                tol,
            ));
        }
        eprintln!(
            "{preset} sun {sun_zenith}°: worst |error| beyond 3σ {:.2} % ({:.1} s)",
            100.0 * worst,
            t0.elapsed().as_secs_f64()
        );
    }
}

/// The analytic form of the answer is the medium of its per-altitude coefficients: a tracer
/// may evaluate either.
#[test]
fn the_analytic_form_is_the_tabulated_medium() {
    let s = Server::quiet(&[]);
    for preset in ["earth", "earth-hazy"] {
        let hs = [0.0, 500.0, 3_000.0, 25_000.0, 59_000.0];
        let r = s.post(
            "/v1/medium",
            &json!({"atmosphere": {"preset": preset}, "altitudes_m": hs}),
        );
        assert_eq!(r.status, 200, "{}", r.text());
        let ans = r.json();
        let m = Medium::from_answer(&ans);
        for (i, &h) in hs.iter().enumerate() {
            let at = &ans["altitudes"][i];
            for c in 0..m.channels {
                let k = m.coefficients(c, m.densities(h));
                for (got, key) in [
                    (k[0], "rayleigh_scattering"),
                    (k[1], "mie_scattering"),
                    (k[2], "extinction"),
                ] {
                    let want = at[key][c].as_f64().expect("coefficient");
                    assert!(
                        (got - want).abs() <= 1e-9 * want.abs() + 1e-30,
                        "{preset} {h} m {key}[{c}]: {got} vs {want}"
                    );
                }
            }
        }
    }
}
