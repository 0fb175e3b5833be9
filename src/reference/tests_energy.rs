//! Energy bookkeeping tests: light paths against conservation, Beer–Lambert, and camera
//! paths (reciprocity).
#![allow(clippy::needless_range_loop)]

use super::tests::{RAYLEIGH, base, build, opts, rayleigh};
use super::*;
use crate::atmosphere::{MieParams, OzoneParams};
use std::f64::consts::PI;

#[test]
fn energy_is_conserved_on_a_near_plane_parallel_planet() {
    let bottom = 1e8;
    let mut p = base(bottom, bottom + 60_000.0, 0.0);
    p.rayleigh = rayleigh(4.0, 8000.0); // vertical τ ≈ 0.19, 0.43, 1.06
    p.mie = Some(MieParams {
        // conservative aerosol, τ = 0.24: exercises the Cornette–Shanks / HG weights
        scattering_per_m: vec![2e-4; 3],
        extinction_per_m: vec![2e-4; 3],
        scale_height_m: 1200.0,
        g: 0.8,
    });
    let o = opts(8192, 3, None);
    let black = energy_balance(&build(&p), 0.6, &o);
    for c in 0..3 {
        let sum = black.escaped_top[c] + black.absorbed_ground[c];
        let sigma = (black.escaped_top_std_error[c].powi(2)
            + black.absorbed_ground_std_error[c].powi(2))
        .sqrt();
        assert!(
            (sum - 1.0).abs() < 4.0 * sigma + 1e-3,
            "channel {c}: {black:?}"
        );
        assert!(black.absorbed_atmosphere[c].abs() < 1e-12);
        // The direct beam alone reaches the ground with T = exp(−τ/μs); the diffuse part adds.
        let tau = 4.0 * RAYLEIGH[c] * 8000.0 * (1.0 - (-7.5f64).exp()) + 2e-4 * 1200.0;
        assert!(black.absorbed_ground[c] > (-tau / 0.6).exp());
    }
    assert!(
        black.escaped_top[2] > black.escaped_top[0],
        "blue is reflected more"
    );
    p.ground_albedo = vec![1.0; 3];
    let white = energy_balance(&build(&p), 0.6, &o);
    for c in 0..3 {
        let e = white.escaped_top[c];
        assert!(
            (e - 1.0).abs() < 4.0 * white.escaped_top_std_error[c] + 1e-3,
            "{white:?}"
        );
        assert!(white.absorbed_ground[c].abs() < 1e-12);
    }
}

#[test]
fn camera_paths_and_light_paths_agree_on_the_escaping_flux() {
    // Reciprocity on a near plane-parallel planet: the flux leaving the top, ∫ L μ dω over
    // the upward hemisphere, from camera paths (all orders, views drawn with pdf μ/π from
    // the top: estimator π ⟨L⟩) equals escaped_top · E μs from the light tracer.
    let bottom = 1e8;
    let mut p = base(bottom, bottom + 60_000.0, 0.6);
    p.rayleigh = rayleigh(4.0, 8000.0);
    p.mie = Some(MieParams {
        scattering_per_m: vec![1.8e-4; 3],
        extinction_per_m: vec![2e-4; 3],
        scale_height_m: 1200.0,
        g: 0.8,
    });
    p.sun_angular_radius_rad = 0.0;
    let atm = build(&p);
    let mu_s = 0.6;
    let o = opts(16384, 31, None);
    let light = energy_balance(&atm, mu_s, &o);
    let camera = camera_flux(&atm, mu_s, &o);
    for c in 0..3 {
        let sigma = (camera.std_error[c].powi(2) + light.escaped_top_std_error[c].powi(2)).sqrt();
        let d = (camera.mean[c] - light.escaped_top[c]).abs();
        assert!(
            d < 4.0 * sigma + 1e-3,
            "channel {c}: camera {} ± {} vs light {} ± {}",
            camera.mean[c],
            camera.std_error[c],
            light.escaped_top[c],
            light.escaped_top_std_error[c]
        );
        assert!(sigma < 0.02 * light.escaped_top[c]);
    }
}

#[test]
fn absorbing_slab_follows_beer_lambert() {
    // Ozone only, black ground: what reaches the ground is exp(−τ/μs) exactly, the rest is
    // absorbed in the atmosphere, nothing escapes.
    let bottom = 1e8;
    let mut p = base(bottom, bottom + 60_000.0, 0.0);
    p.ozone = Some(OzoneParams {
        absorption_per_m: vec![1e-5, 3e-5, 6e-5],
        peak_altitude_m: 25_000.0,
        half_width_m: 15_000.0,
    });
    let e = energy_balance(&build(&p), 0.5, &opts(4096, 9, None));
    for (c, b) in [1e-5f64, 3e-5, 6e-5].iter().enumerate() {
        let t = (-b * 15_000.0 / 0.5f64).exp();
        let sigma = e.absorbed_ground_std_error[c] + e.absorbed_atmosphere_std_error[c];
        assert!(
            (e.absorbed_ground[c] - t).abs() < 4.0 * sigma + 1e-3,
            "{c}: {e:?}"
        );
        assert!((e.absorbed_atmosphere[c] - (1.0 - t)).abs() < 4.0 * sigma + 1e-3);
        assert_eq!(e.escaped_top[c], 0.0);
    }
}

#[test]
fn light_paths_cut_at_one_vertex_send_up_the_quadratures_single_scattering() {
    // The light tracer's flux of order 1 (`max_orders: 1`) is what the order-1 quadrature
    // sends up through the top: ∫ L₁ |μ| dω over the downward views from the top, per unit
    // μs E, the sunlit ground's reflection included in both.
    let bottom = 1e8;
    let top = bottom + 60_000.0;
    let mut p = base(bottom, top, 0.5);
    p.rayleigh = rayleigh(4.0, 8000.0);
    let atm = build(&p);
    let mu_s: f64 = 0.6;
    let sun = [(1.0 - mu_s * mu_s).sqrt(), mu_s, 0.0];
    let light = energy_balance(&atm, mu_s, &opts(20_000, 4, Some(1)));
    // Midpoint rule: 32 cosines × 24 azimuths of the lower hemisphere.
    let (n_mu, n_phi) = (32, 24);
    let mut flux = [0.0; 3];
    for i in 0..n_mu {
        let mu = (i as f64 + 0.5) / n_mu as f64;
        let s = (1.0 - mu * mu).sqrt();
        for j in 0..n_phi {
            let phi = (j as f64 + 0.5) / n_phi as f64 * 2.0 * PI;
            let view = [s * phi.cos(), -mu, s * phi.sin()];
            let l = single_scattering(&atm, top, view, sun, 1e-5);
            for c in 0..3 {
                flux[c] += l[c] * mu / n_mu as f64 * 2.0 * PI / n_phi as f64;
            }
        }
    }
    for c in 0..3 {
        let quad = flux[c] / (p.solar_irradiance[c] * mu_s);
        let (mc, sigma) = (light.escaped_top[c], light.escaped_top_std_error[c]);
        assert!(
            (mc - quad).abs() < 4.0 * sigma + 2e-3,
            "channel {c}: light paths {mc} ± {sigma}, quadrature {quad}"
        );
    }
}

/// A thick, bright, grey sky on a near plane-parallel planet: Rayleigh of vertical optical
/// depth 8 in every channel over a white ground, nothing absorbed, so every photon that enters
/// leaves through the top.
fn thick_white_sky() -> Atmosphere {
    let bottom = 1e8;
    let mut p = base(bottom, bottom + 60_000.0, 1.0);
    p.rayleigh = Some(crate::atmosphere::RayleighParams {
        scattering_per_m: vec![1e-3; 3],
        scale_height_m: 8000.0,
    });
    p.sun_angular_radius_rad = 0.0;
    build(&p)
}

/// Camera paths from the top of `atm` with views drawn in `bin` with pdf ∝ |μ|: the mean of
/// their radiance over the bin, weighted as the flux through it weighs it.
fn camera_bin_mean(atm: &Atmosphere, mu_s: f64, bin: &ViewBin, o: &ReferenceOptions) -> McEstimate {
    let m = medium::Media::new(atm, o.quadrature_tolerance);
    let eye = glam::DVec3::new(0.0, atm.top_radius, 0.0);
    let sun = glam::DVec3::new((1.0 - mu_s * mu_s).sqrt(), mu_s, 0.0);
    let samples: Vec<f64> = (0..o.paths)
        .into_par_iter()
        .flat_map_iter(|i| {
            let mut rng = Rng::new(o.seed, 9, i as u64);
            // |μ| uniform in μ²; the azimuth uniform in the bin, on either side of the sun.
            let (a, b) = (bin.mu.0 * bin.mu.0, bin.mu.1 * bin.mu.1);
            let mu = -(b + (a - b) * rng.uniform()).sqrt();
            let phi = bin.azimuth.0 + (bin.azimuth.1 - bin.azimuth.0) * rng.uniform();
            let side = if rng.uniform() < 0.5 { 1.0 } else { -1.0 };
            let s = (1.0 - mu * mu).max(0.0).sqrt();
            let view = glam::DVec3::new(s * phi.cos(), mu, side * s * phi.sin());
            let mut out = vec![0.0; 3];
            let ray = montecarlo::ViewRay {
                eye,
                dir: view,
                limit: f64::INFINITY,
            };
            montecarlo::view_path(&m, ray, (sun, false), 1..=u32::MAX, &mut rng, &mut out);
            out.into_iter()
        })
        .collect();
    statistics(&samples, 3)
}

/// The flux leaving the top of `atm` per unit of the incident `E μs`, from camera paths with
/// views drawn ∝ μ over the downward hemisphere: `∫ L |μ| dω = π ⟨L⟩`.
fn camera_flux(atm: &Atmosphere, mu_s: f64, o: &ReferenceOptions) -> McEstimate {
    let hemisphere = ViewBin {
        mu: (-1.0, 0.0),
        azimuth: (0.0, PI),
    };
    let mean = camera_bin_mean(atm, mu_s, &hemisphere, o);
    let per_flux = |v: &[f64]| -> Vec<f64> {
        (0..3)
            .map(|c| PI * v[c] / (atm.solar_irradiance[c] * mu_s))
            .collect()
    };
    McEstimate {
        mean: per_flux(&mean.mean),
        std_error: per_flux(&mean.std_error),
    }
}

#[test]
fn camera_paths_keep_the_light_of_a_thick_white_sky() {
    // Reciprocity where it is hardest for camera paths: hundreds of vertices, most of their
    // downward flights through an opaque layer onto a bright ground. The flux they see
    // leaving the top is all that entered (the cap of vertices loses 0.2 % of light paths).
    let atm = thick_white_sky();
    let mu_s = 0.6;
    let camera = camera_flux(&atm, mu_s, &opts(4096, 17, None));
    for c in 0..3 {
        let (up, sigma) = (camera.mean[c], camera.std_error[c]);
        assert!(
            (up - 1.0).abs() < 4.0 * sigma + 5e-3 && sigma < 0.02,
            "channel {c}: camera paths send up {up} ± {sigma} of the incident flux"
        );
    }
}

#[test]
fn light_paths_and_camera_paths_agree_on_the_upwelling_radiance_of_a_thick_white_sky() {
    let atm = thick_white_sky();
    let mu_s = 0.6;
    let bins = [
        ViewBin {
            mu: (-1.0, -0.7),
            azimuth: (0.0, PI),
        },
        ViewBin {
            mu: (-0.7, -0.3),
            azimuth: (0.0, PI / 2.0),
        },
        ViewBin {
            mu: (-0.7, -0.3),
            azimuth: (PI / 2.0, PI),
        },
    ];
    let light = upwelling_radiance(&atm, mu_s, &bins, &opts(40_000, 23, None));
    // Collected in order, so the thread count changes no digit.
    let one_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("thread pool")
        .install(|| upwelling_radiance(&atm, mu_s, &bins, &opts(2000, 23, None)));
    assert_eq!(
        one_thread,
        upwelling_radiance(&atm, mu_s, &bins, &opts(2000, 23, None))
    );
    for (bin, l) in bins.iter().zip(&light) {
        let camera = camera_bin_mean(&atm, mu_s, bin, &opts(1024, 29, None));
        let (a, b) = (camera.mean[1], l.mean[1]);
        let sigma = (camera.std_error[1].powi(2) + l.std_error[1].powi(2)).sqrt();
        assert!(
            (a - b).abs() < 4.0 * sigma && sigma < 0.03 * b,
            "{bin:?}: camera paths {a} ± {}, light paths {b} ± {}",
            camera.std_error[1],
            l.std_error[1]
        );
    }
}
