//! LUT radiance against the independent reference (brute-force quadrature + Monte Carlo).
//!
//! Twelve scenes (sun zenith 0°–95°, observers at 0 m, 10 km and 100 km) with views up, at the
//! horizon and down. The error measured is that of luminance, relative, per view; the bound
//! of each quality level is stated below and includes the reference's own noise (its standard
//! error is about 0.5 % per view at 2048 paths; the bound is checked on the RMS over views,
//! where noise averages down, and on the worst view with 4σ of noise allowed).

use glam::DVec3;
use skyserve::atmosphere::{Atmosphere, preset};
use skyserve::geometry::direction_from_angles;
use skyserve::lut::{Domain, LutOptions, LutSet, Quality};
use skyserve::reference::{ReferenceOptions, radiance_many};
use skyserve::render::units::{UnitConverter, Units};
use skyserve::render::{RadianceParts, radiance};
use std::sync::Arc;

fn dir(zenith_deg: f64, azimuth_deg: f64) -> [f64; 3] {
    direction_from_angles(zenith_deg.to_radians(), azimuth_deg.to_radians())
}

struct Bound {
    quality: Quality,
    /// RMS over the daylight views (sun ≤ 80°).
    rms: f64,
    /// Worst daylight view, beyond 4σ of reference noise.
    max: f64,
    /// Worst twilight view (sun 95°), beyond 4σ of reference noise: the full-domain tables
    /// interpolate the sun angle, and twilight light falls by ×5 per table step (see
    /// docs/accuracy.md; the scene plan, which needs no sun interpolation, does better).
    twilight_max: f64,
}

/// Published bounds (docs/accuracy.md has the measured figures).
const BOUNDS: [Bound; 3] = [
    Bound {
        quality: Quality::Draft,
        rms: 0.03,
        max: 0.08,
        twilight_max: 0.40,
    },
    Bound {
        quality: Quality::Balanced,
        rms: 0.02,
        max: 0.06,
        twilight_max: 0.25,
    },
    // The scene plan at `balanced` (one observer, one sun; built per scene below): the same
    // daylight bounds as the full set. In twilight its coarse multiple-scattering grid
    // (8 sun angles over the scene's range) overestimates the far, dark ground seen just
    // below the horizon from altitude by up to ×2.7 (a known defect, docs/accuracy.md).
    Bound {
        quality: Quality::Balanced,
        rms: 0.02,
        max: 0.06,
        twilight_max: 2.0,
    },
];

/// Index of the scene-plan row in [`BOUNDS`].
const SCENE: usize = 2;

#[test]
fn lut_radiance_matches_the_reference_on_twelve_scenes() {
    let p = preset("earth").unwrap();
    let atm = Arc::new(Atmosphere::new(&p).unwrap());
    let conv = UnitConverter::new(&atm, Units::Luminance);
    let luts: Vec<LutSet> = BOUNDS[..SCENE]
        .iter()
        .map(|b| {
            LutSet::build(
                atm.clone(),
                LutOptions {
                    quality: b.quality,
                    ..Default::default()
                },
            )
        })
        .collect();
    let opts = ReferenceOptions {
        paths: 2048,
        seed: 7,
        ..Default::default()
    };
    let mut worst = vec![(0.0f64, 0.0f64); BOUNDS.len()];
    let mut sq = vec![0.0f64; BOUNDS.len()];
    let mut count = 0usize;
    for altitude in [0.0, 10_000.0, 100_000.0] {
        for sun_zenith in [0.0, 45.0, 80.0, 95.0] {
            let r = p.bottom_radius_m + altitude;
            let sun = dir(sun_zenith, 90.0);
            // Up, towards and away from the sun, the horizon region, and down.
            let horizon = skyserve::geometry::horizon_cosine(r, p.bottom_radius_m)
                .acos()
                .to_degrees();
            let views: Vec<[f64; 3]> = [
                (0.0, 0.0),
                (45.0, 90.0),
                (45.0, 270.0),
                (75.0, 180.0),
                (horizon - 2.0, 90.0),
                (horizon - 2.0, 270.0),
                (horizon + 5.0, 90.0),
                (150.0, 0.0),
                (180.0, 0.0),
            ]
            .iter()
            .map(|&(z, a)| dir(z, a))
            .collect();
            let refs = radiance_many(&atm, r, &views, sun, &opts);
            let scene_lut = LutSet::build_domain(
                atm.clone(),
                LutOptions::default(),
                Domain::Scene {
                    observer_radius: r,
                    mu_s: sun[1],
                    ground_views: true,
                },
            );
            for (v, rf) in views.iter().zip(&refs) {
                let y_ref = conv.luminance(&rf.radiance);
                let noise = conv.luminance(&rf.std_error) / y_ref;
                if y_ref <= 1e-3 {
                    continue; // the twilight sky below 1e-3 cd/m² is judged in tests/extreme.rs
                }
                for (i, lut) in luts.iter().chain(std::iter::once(&scene_lut)).enumerate() {
                    let l = radiance(
                        lut,
                        r,
                        DVec3::from_array(*v),
                        DVec3::from_array(sun),
                        RadianceParts { sun_disc: false },
                    );
                    let e = conv.luminance(&l) / y_ref - 1.0;
                    let name = if i == SCENE {
                        "scene plan"
                    } else {
                        BOUNDS[i].quality.name()
                    };
                    let excess = (e.abs() - 4.0 * noise).max(0.0);
                    if sun_zenith > 90.0 {
                        assert!(
                            excess <= BOUNDS[i].twilight_max,
                            "{name}: twilight, altitude {altitude} view {v:?}: error {e:+.4} (noise {noise:.4})"
                        );
                        continue;
                    }
                    if i == 0 {
                        count += 1;
                    }
                    sq[i] += e * e;
                    assert!(
                        excess <= BOUNDS[i].max,
                        "{name}: altitude {altitude} sun {sun_zenith}° view {v:?}: error {e:+.4} (noise {noise:.4})"
                    );
                    worst[i].0 = worst[i].0.max(e.abs());
                    worst[i].1 = noise;
                }
            }
        }
    }
    assert!(count >= 60, "{count} daylight views compared");
    for (i, b) in BOUNDS.iter().enumerate() {
        let rms = (sq[i] / count as f64).sqrt();
        let name = if i == SCENE {
            "scene plan"
        } else {
            b.quality.name()
        };
        println!(
            "{name}: RMS {rms:.4}, worst {:.4} over {count} views",
            worst[i].0
        );
        assert!(
            rms <= b.rms,
            "{:?}: RMS error {rms:.4} > {}",
            b.quality,
            b.rms
        );
    }
    // A higher quality level is never worse than a lower one.
    let rms: Vec<f64> = sq.iter().map(|s| (s / count as f64).sqrt()).collect();
    assert!(
        rms[1] <= rms[0] * 1.05,
        "balanced {} vs draft {}",
        rms[1],
        rms[0]
    );
}
