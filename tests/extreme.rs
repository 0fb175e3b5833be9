//! Stress suite: stiff and extreme atmospheres must give finite, non-negative,
//! continuous skies, and say when the order series did not converge.
// Channels index several parallel arrays.
#![allow(clippy::needless_range_loop)]

use glam::DVec3;
use skyserve::atmosphere::{Atmosphere, AtmosphereParams, preset, preset_at};
use skyserve::geometry::horizon_cosine;
use skyserve::lut::{LutOptions, LutSet, Quality};
use skyserve::render::units::{UnitConverter, Units};
use skyserve::render::{RadianceParts, radiance};
use std::f64::consts::PI;
use std::sync::Arc;

const NO_SUN: RadianceParts = RadianceParts { sun_disc: false };

fn build_at(p: &AtmosphereParams, quality: Quality) -> LutSet {
    let a = Arc::new(Atmosphere::new(p).unwrap_or_else(|e| panic!("invalid case: {e}")));
    LutSet::build(
        a,
        LutOptions {
            quality,
            ..Default::default()
        },
    )
}

/// The grid of cases runs at `draft` (many builds); twilight and energy at `balanced`.
fn build(p: &AtmosphereParams) -> LutSet {
    build_at(p, Quality::Balanced)
}

/// A direction with zenith cosine `mu` in the plane of azimuth `azimuth_rad`.
fn dir_mu(mu: f64, azimuth_rad: f64) -> DVec3 {
    let s = (1.0 - mu * mu).max(0.0).sqrt();
    DVec3::new(s * azimuth_rad.sin(), mu, -s * azimuth_rad.cos())
}

/// A named variation of Earth.
struct Case {
    name: String,
    params: AtmosphereParams,
}

fn earth() -> AtmosphereParams {
    preset("earth-rgb").expect("earth-rgb")
}

fn scaled(k: f64) -> Case {
    let mut p = earth();
    for v in &mut p.rayleigh.as_mut().unwrap().scattering_per_m {
        *v *= k;
    }
    let m = p.mie.as_mut().unwrap();
    for v in m
        .scattering_per_m
        .iter_mut()
        .chain(m.extinction_per_m.iter_mut())
    {
        *v = (*v * k).min(1.0);
    }
    Case {
        name: format!("optical thickness ×{k}"),
        params: p,
    }
}

fn cases() -> Vec<Case> {
    let mut v: Vec<Case> = [1e-4, 1e-2, 10.0, 100.0, 300.0]
        .into_iter()
        .map(scaled)
        .collect();
    for g in [-0.99, 0.0, 0.9, 0.99, 0.999] {
        let mut p = earth();
        p.mie.as_mut().unwrap().g = g;
        v.push(Case {
            name: format!("mie g = {g}"),
            params: p,
        });
    }
    for (h, top) in [(50.0, 1000.0), (100_000.0, 1_000_000.0), (50.0, 60_000.0)] {
        let mut p = earth();
        p.rayleigh.as_mut().unwrap().scale_height_m = h;
        p.mie.as_mut().unwrap().scale_height_m = h;
        p.top_radius_m = p.bottom_radius_m + top;
        v.push(Case {
            name: format!("scale heights {h} m, {top} m thick"),
            params: p,
        });
    }
    for radius in [10_000.0, 1e8] {
        let mut p = earth();
        p.bottom_radius_m = radius;
        p.top_radius_m = radius + 60_000.0;
        v.push(Case {
            name: format!("planet radius {radius} m"),
            params: p,
        });
    }
    for albedo in [0.0, 1.0] {
        let mut p = earth();
        p.ozone = None;
        let m = p.mie.as_mut().unwrap();
        m.scattering_per_m = m.extinction_per_m.clone();
        p.ground_albedo = vec![albedo; 3];
        v.push(Case {
            name: format!("conservative, albedo {albedo}"),
            params: p,
        });
    }
    v
}

/// Every output finite and ≥ 0 for observers from the ground to far outside, suns from the
/// zenith to 30° below the horizon, views at the horizon (to the last bit), straight down,
/// grazing the top.
#[test]
fn every_case_is_finite_non_negative_and_continuous_at_the_horizon() {
    let mut report = Vec::new();
    let mut checked_x100 = false;
    for case in cases() {
        let p = &case.params;
        let lut = build_at(p, Quality::Draft);
        let rb = p.bottom_radius_m;
        let rt = p.top_radius_m;
        let o = &lut.orders;
        report.push(format!(
            "{:36} orders {:2} converged {} remaining {:.1e}",
            case.name, o.orders_computed, o.converged, o.estimated_remaining_rel
        ));
        // Earth ×100's blue series decays very slowly and GMRES sums it (docs/accuracy.md,
        // "Energy in thick skies seen from above"); ×300's discretised map gains light in
        // the blue and has no sum.
        if case.name == "optical thickness ×100" {
            checked_x100 = true;
            assert!(
                o.converged,
                "{}: not converged after {} orders' time, remaining {:e}",
                case.name, o.orders_computed, o.estimated_remaining_rel
            );
        }
        // Honest: either converged, or says so with a remaining error above the tolerance
        // (infinite when the ratio of orders reached 1 and no tail can be estimated).
        assert!(
            o.converged || o.estimated_remaining_rel > lut.options.tolerance,
            "{}: not converged but claims {:e}",
            case.name,
            o.estimated_remaining_rel
        );
        let observers = [rb, rb + 1e-3, rt, 10.0 * rt, rb + 0.5 * (rt - rb)];
        for &r in &observers {
            let mu_h = horizon_cosine(r, rb);
            let mu_top = horizon_cosine(r, rt);
            for sun_zenith_deg in [0.0f64, 45.0, 89.0, 90.0, 91.0, 100.0, 120.0] {
                let sun = dir_mu(sun_zenith_deg.to_radians().cos(), PI / 2.0);
                let mut views = vec![1.0, 0.5, 0.0, -0.5, -1.0, mu_h, mu_top];
                for eps in [1e-4, 2e-4, 1e-3] {
                    views.push((mu_h + eps).min(1.0));
                    views.push((mu_h - eps).max(-1.0));
                }
                for &mu in &views {
                    for az in [0.0, PI / 2.0, PI] {
                        let l = radiance(&lut, r, dir_mu(mu, az), sun, NO_SUN);
                        for &x in &l {
                            assert!(
                                x.is_finite() && x >= 0.0,
                                "{}: r {r} sun {sun_zenith_deg}° μ {mu}: {l:?}",
                                case.name
                            );
                        }
                    }
                }
                // No seam: on each side of the horizon, views 1e-4 rad apart agree. (With the
                // sun near or below the horizon the ground point seen at grazing moves into
                // and out of the light quickly, a real gradient, so only higher suns.)
                if r < rt && sun_zenith_deg <= 80.0 {
                    check_horizon_continuity(&case.name, &lut, r, mu_h, sun);
                }
            }
        }
    }
    println!("{}", report.join("\n"));
    assert!(
        checked_x100,
        "the ×100 case is named as the convergence check expects"
    );
}

/// No seam at the horizon: on each side, five views 1e-4 rad apart change smoothly. A real
/// gradient (a 50 m scale height seen at grazing incidence changes 15 % per 1e-4 rad) gives
/// steps of similar size; a seam or sparkle gives one step unlike its neighbours. Bound:
/// consecutive steps differ by at most half the largest step plus 1 % of the radiance (plus
/// 1e-6 of the brightest sky value, for skies that are black there).
fn check_horizon_continuity(name: &str, lut: &LutSet, r: f64, mu_h: f64, sun: DVec3) {
    let theta_h = mu_h.acos();
    let zenith = radiance(lut, r, DVec3::Y, sun, NO_SUN);
    let toward = radiance(lut, r, dir_mu(0.0, PI / 2.0), sun, NO_SUN);
    let scale = zenith.iter().chain(&toward).cloned().fold(0.0, f64::max);
    // Below the horizon from just above the ground, 1e-4 rad moves the ground point from 10 m
    // to 5 m away (from 1 mm up): checked from 100 m up only.
    let sides: &[f64] = if r - lut.shell.bottom_radius >= 100.0 {
        &[-1.0, 1.0]
    } else {
        &[-1.0]
    };
    for &side in sides {
        for az in [PI / 2.0, 0.0, -PI / 2.0] {
            let ls: Vec<Vec<f64>> = (1..=5)
                .map(|k| {
                    radiance(
                        lut,
                        r,
                        dir_mu((theta_h + side * k as f64 * 1e-4).cos(), az),
                        sun,
                        NO_SUN,
                    )
                })
                .collect();
            for c in 0..ls[0].len() {
                let steps: Vec<f64> = ls.windows(2).map(|w| w[1][c] - w[0][c]).collect();
                let largest = steps.iter().fold(0.0f64, |m, s| m.max(s.abs()));
                let level = ls.iter().fold(0.0f64, |m, l| m.max(l[c]));
                let bound = 0.5 * largest + 0.01 * level + 1e-6 * scale;
                for w in steps.windows(2) {
                    assert!(
                        (w[1] - w[0]).abs() <= bound,
                        "{name}: seam at the horizon (side {side}, az {az}, r {r}): {:?}",
                        ls.iter().map(|l| l[c]).collect::<Vec<_>>()
                    );
                }
            }
        }
    }
}

/// Twilight: the zenith darkens monotonically and smoothly as the sun sinks (no steps as
/// orders fade).
#[test]
fn twilight_zenith_luminance_falls_smoothly() {
    for name in ["earth", "earth-hazy"] {
        let p = preset(name).unwrap();
        let lut = build(&p);
        let conv = UnitConverter::new(&lut.atmosphere, Units::Luminance);
        let mut ys = Vec::new();
        let mut depression = 0.0;
        while depression <= 12.0 {
            let theta = (90.0f64 + depression).to_radians();
            let sun = dir_mu(theta.cos(), PI / 2.0);
            let l = radiance(&lut, p.bottom_radius_m, DVec3::Y, sun, NO_SUN);
            ys.push(conv.luminance(&l));
            depression += 0.5;
        }
        for (i, w) in ys.windows(2).enumerate() {
            assert!(
                w[1] <= w[0] * 1.0001,
                "{name}: brighter at step {i}: {ys:?}"
            );
            assert!(
                w[1] > 0.0,
                "{name}: black zenith at {}°",
                0.5 * (i + 1) as f64
            );
        }
        // Smooth in log: no single step more than 3× the median log step.
        let steps: Vec<f64> = ys.windows(2).map(|w| (w[0] / w[1]).ln()).collect();
        let mut sorted = steps.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted[sorted.len() / 2];
        for (i, s) in steps.iter().enumerate() {
            assert!(
                *s <= 3.0 * median + 0.05,
                "{name}: step {i} is {s} (median {median}): {ys:?}"
            );
        }
    }
}

/// Energy on a near plane-parallel planet (radius 1e8 m): with no absorption and a black
/// ground, the flux leaving the top plus the flux reaching the ground is the incident
/// `E · cos θs`; with albedo 1 everything leaves through the top.
#[test]
fn a_conservative_atmosphere_conserves_energy() {
    for albedo in [0.0, 1.0] {
        let mut p = earth();
        p.ozone = None;
        p.mie = None;
        p.bottom_radius_m = 1e8;
        p.top_radius_m = 1e8 + 60_000.0;
        p.ground_albedo = vec![albedo; 3];
        p.sun_angular_radius_rad = 0.0;
        let lut = build(&p);
        let mu_s: f64 = 0.6;
        let sun = dir_mu(mu_s, PI / 2.0);
        let rt = p.top_radius_m;
        let rb = p.bottom_radius_m;
        // Upward flux at the top: radiance seen looking down from the top, times |μ|.
        let up = hemisphere_flux(|v| radiance(&lut, rt, v, sun, NO_SUN), -1.0);
        // Downward flux at the ground: direct + diffuse.
        let g = &lut.groups[0];
        let direct = g.sun.direct_irradiance_factor(rb, mu_s) * g.coefficients.solar_irradiance;
        let diffuse = hemisphere_flux(|v| radiance(&lut, rb + 0.01, v, sun, NO_SUN), 1.0);
        for c in 0..3 {
            let incident = p.solar_irradiance[c] * mu_s;
            let ground = direct[c] as f64 + diffuse[c];
            // With albedo 1 the ground returns what reaches it: it all leaves the top.
            let balance = if albedo == 0.0 { up[c] + ground } else { up[c] };
            let err = balance / incident - 1.0;
            println!(
                "energy: albedo {albedo} channel {c}: up {:.4} ground {ground:.4} \
                 incident {incident:.4} ({err:+.4})",
                up[c]
            );
            // Stated bounds at `balanced`: 2 % with a black ground, 3 % with albedo 1
            // (measured −0.1/−0.2/−0.8 % and −0.2/−0.4/−1.8 %, R/G/B). Until the
            // multiple-scattering grid's sun axis gave day its own texels the albedo-1 sky
            // came out +2.6/+5.5/+9.2 % (docs/accuracy.md).
            let bound = if albedo == 0.0 { 0.02 } else { 0.03 };
            assert!(
                err.abs() < bound,
                "albedo {albedo} channel {c}: up {:.4} ground {:.4} incident {incident:.4} ({err:+.3})",
                up[c],
                ground
            );
        }
    }
}

/// `∫ L(ω) |μ| dω` over the hemisphere with sign(μ) = `side`, by a fine midpoint rule.
fn hemisphere_flux(l: impl Fn(DVec3) -> Vec<f64>, side: f64) -> Vec<f64> {
    let (nt, np) = (90, 72);
    let mut sum = vec![0.0; 3];
    for i in 0..nt {
        let t = (i as f64 + 0.5) / nt as f64 * PI / 2.0;
        let mu = side * t.cos();
        for j in 0..np {
            let phi = (j as f64 + 0.5) / np as f64 * 2.0 * PI;
            let v = l(dir_mu(mu, phi));
            let w = t.cos() * t.sin() * (PI / 2.0 / nt as f64) * (2.0 * PI / np as f64);
            for c in 0..3 {
                sum[c] += v[c] * w;
            }
        }
    }
    sum
}

/// The three stiff skies: (name, parameters).
fn stiff_cases() -> Vec<(&'static str, AtmosphereParams)> {
    let mut haze50 = earth();
    let m = haze50.mie.as_mut().unwrap();
    for v in m
        .scattering_per_m
        .iter_mut()
        .chain(m.extinction_per_m.iter_mut())
    {
        *v *= 50.0;
    }
    let mut conservative = earth();
    conservative.ozone = None;
    let m = conservative.mie.as_mut().unwrap();
    m.scattering_per_m = m.extinction_per_m.clone();
    conservative.ground_albedo = vec![1.0; 3];
    vec![
        // The three RGB wavelengths, as these bounds were set with.
        (
            "earth-hazy",
            preset_at("earth-hazy", &[680.0, 550.0, 440.0]).unwrap(),
        ),
        ("mie ×50", haze50),
        ("conservative, albedo 1", conservative),
    ]
}

/// RMS relative luminance error against the Monte Carlo reference of each stiff sky
/// (`balanced`, observer 10 m, sun 40°, eight views from the zenith to the nadir side),
/// `paths` reference paths per view; `scene`: the scene plan (what radiance and map requests
/// are answered from) instead of the full tables. `SKY_CASE=prefix` runs one case;
/// `REF_PATHS` overrides the paths.
fn stiff_errors(paths: usize, scene: bool) -> Vec<(&'static str, f64, bool)> {
    use skyserve::reference::{ReferenceOptions, radiance_many};
    let mut results = Vec::new();
    for (name, p) in stiff_cases() {
        if let Ok(c) = std::env::var("SKY_CASE")
            && !name.starts_with(c.as_str())
        {
            continue;
        }
        let r = p.bottom_radius_m + 10.0;
        let lut = if scene {
            let a = Arc::new(Atmosphere::new(&p).expect("valid"));
            let t0 = std::time::Instant::now();
            let l = LutSet::build_domain(
                a,
                LutOptions::default(),
                skyserve::lut::Domain::Scene {
                    observer_radius: r,
                    mu_s: 40f64.to_radians().cos(),
                    ground_views: true,
                },
            );
            println!(
                "{name}: scene build {:.0} ms",
                t0.elapsed().as_secs_f64() * 1e3
            );
            l
        } else {
            build(&p)
        };
        let conv = UnitConverter::new(&lut.atmosphere, Units::Luminance);
        let sun = dir_mu(40f64.to_radians().cos(), PI / 2.0);
        let views: Vec<DVec3> = [
            (0.0, 0.0),
            (30.0, 90.0),
            (60.0, 270.0),
            (80.0, 180.0),
            (85.0, 90.0),
            (89.0, 270.0),
            (120.0, 90.0),
            (170.0, 0.0),
        ]
        .iter()
        .map(|&(z, a): &(f64, f64)| dir_mu(z.to_radians().cos(), a.to_radians()))
        .collect();
        let vs: Vec<[f64; 3]> = views.iter().map(|v| v.to_array()).collect();
        let opts = ReferenceOptions {
            paths: std::env::var("REF_PATHS")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(paths),
            seed: 11,
            ..Default::default()
        };
        let refs = radiance_many(&lut.atmosphere, r, &vs, sun.to_array(), &opts);
        let mut sq = 0.0;
        for (v, rf) in views.iter().zip(&refs) {
            let y = conv.luminance(&radiance(&lut, r, *v, sun, NO_SUN));
            let y_ref = conv.luminance(&rf.radiance);
            let e = y / y_ref - 1.0;
            println!(
                "{name}: view {v:?} error {e:+.4} (noise {:.4})",
                conv.luminance(&rf.std_error) / y_ref
            );
            sq += e * e;
        }
        let rms = (sq / views.len() as f64).sqrt();
        let lobe = lut.plan.has_built("forward lobe");
        println!(
            "{name}: RMS {rms:.4}, orders {}, forward lobe grid {lobe}",
            lut.orders.orders_computed
        );
        results.push((name, rms, lobe));
    }
    results
}

/// The target: the three stiff skies within 2 % RMS luminance of the Monte Carlo
/// reference, for the scene plan (what radiance and map requests are answered from) and the
/// full tables (`"domain": "full"`, views from space). 32768 reference paths per view: with
/// 16384 (noise 0.7–1.2 % per view) earth-hazy's RMS read 1.7–2.0 % from one random sequence
/// of the reference to the next, against 1.72 % (full) and 1.59 % (scene) with 65536; at 4096
/// the noise adds about 1 % to the RMS. Measured before that: full tables
/// earth-hazy 1.7 %, ×50 Mie 0.9 %, conservative albedo 1 0.6 %; scene plan 1.8 %, 1.2 %,
/// 0.9 %. Before the forward lobe had its own grid the haze was 24 % and the ×50 layer 13 %
/// (full tables); before the ν axis went to azimuth, the sun axis of multiple scattering gave
/// day its texels, the density was stored per unit scattering coefficient and a haze's full
/// tables got twice the r texels: 5.4 / 4.6 / 2.8 % (full) and 1.6 / 2.8 / 1.0 % (scene,
/// 4096 paths). The two hazes must take the lobe grid, the clear one must not.
#[test]
fn stiff_skies_match_the_reference() {
    for scene in [false, true] {
        for (name, rms, lobe) in stiff_errors(32768, scene) {
            assert!(rms < 0.02, "{name} (scene plan {scene}): RMS {rms:.4}");
            assert_eq!(
                lobe,
                name != "conservative, albedo 1",
                "{name}: forward lobe grid"
            );
        }
    }
}
