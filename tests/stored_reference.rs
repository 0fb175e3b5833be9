//! Every bench scene scored against the stored reference (`benches/reference/bench.json`,
//! made by `skyserve reference`): no Monte Carlo here, so the whole scene set of the bench
//! is checked in seconds. Bounds are today's figures with a margin (they guard against a
//! change that makes a scene worse; the targets of docs/accuracy.md are stricter), and the
//! reference's own noise is printed next to each figure.

use skyserve::atmosphere::{Atmosphere, AtmosphereSpec};
use skyserve::bench::stored::{self, StoredReference};
use skyserve::bench::{BenchScene, scenes, sun_direction};
use skyserve::lut::{Domain, LutOptions, LutSet, Quality};
use std::path::Path;
use std::sync::Arc;

fn atmosphere(family: &str) -> Arc<Atmosphere> {
    let spec = AtmosphereSpec::Preset {
        preset: family.to_string(),
    };
    Arc::new(Atmosphere::from_spec(&spec).expect("preset"))
}

fn options() -> LutOptions {
    LutOptions {
        quality: Quality::Balanced,
        ..Default::default()
    }
}

/// Bounds on a scene's (sky RMS, ground RMS) of relative luminance for `plan`: the figures
/// of the committed code, worst scene of each band of suns, plus about a quarter
/// (docs/accuracy.md, "Sunset and twilight against the stored reference", has every scene;
/// `skyserve bench --twilight-only` prints them). Worst, `balanced`, full / scene plan:
/// - clear skies (`earth`, `rayleigh-only`): sun 0°–80° 0.68 / 1.15 % sky (the target is 1 %,
///   met by the full tables alone; the scene plan's only scene over it is `earth` from the
///   ground at sun 80°, 1.15 %, bounded at 1.3 % so that the even altitude axis of the
///   transfer table before it, 1.34 %, fails), ground 0.88 / 1.01 %; sun 85°–90° 1.15 / 1.21 % sky, 2.6
///   / 1.95 % ground; sun 93°–96° 6.3 / 4.0 % sky (from the ground at 96°, where the
///   reference's noise is 3.6–3.8 %), 6.2 / 4.6 % ground (the scene plan's held to the
///   twilight target of 5 %: its ground from 0 m at 96° was 5.6–6.1 % before the ground's
///   rays took their own segments); sun 99°–102° 11.7 / 14.2 % sky (from
///   30 km at 102°, on 4 views), ground 2.5 % (seen from space; from below no ground view is
///   bright and sharp enough to score);
/// - `earth-hazy`: sun 0°–80° 4.6 / 4.8 % sky (noise 3.3 %), 4.9 / 5.3 % ground; sun 85°–90°
///   4.2 / 5.5 % sky, 6.8 / 7.3 % ground; sun 93°–96° 9.1 / 9.7 % sky, 16.4 / 9.7 % ground —
///   but the scene plan's ground seen from 30 km at 96°, 72 % (a known miss, bounded apart);
///   sun 99°–102° 9.5 / 6.0 % sky, 2.9 % ground seen from space.
fn bound(scene: &BenchScene, plan: &str) -> (f64, f64) {
    let hazy = scene.family == "earth-hazy";
    let z = scene.sun_zenith_deg;
    let band = if z <= 80.0 {
        0
    } else if z <= 90.0 {
        1
    } else if z <= 96.0 {
        2
    } else {
        3
    };
    let full = plan == "full";
    let (sky, ground) = match (hazy, band, full) {
        (false, 0, true) => (1.0, 1.2),
        (false, 0, false) => (1.3, 1.3),
        (false, 1, true) => (1.5, 3.8),
        (false, 1, false) => (1.5, 2.5),
        (false, 2, true) => (8.0, 8.0),
        (false, 2, false) => (5.0, 5.0),
        (false, _, true) => (14.6, 3.2),
        (false, _, false) => (17.8, 3.2),
        (true, 0, true) => (5.8, 6.2),
        (true, 0, false) => (6.0, 6.6),
        (true, 1, true) => (5.3, 8.5),
        (true, 1, false) => (6.9, 9.2),
        (true, 2, true) => (11.5, 20.5),
        (true, 2, false) if scene.altitude_m >= 30_000.0 => (12.2, 90.0),
        (true, 2, false) => (12.2, 12.2),
        (true, _, _) => (11.9, 3.7),
    };
    (sky / 100.0, ground / 100.0)
}

#[test]
fn every_bench_scene_against_the_stored_reference() {
    let stored = StoredReference::read(Path::new(stored::default_path())).expect("stored");
    let all = scenes(false);
    let mut failed = Vec::new();
    for family in ["earth", "rayleigh-only", "earth-hazy"] {
        let atm = atmosphere(family);
        let full = LutSet::build_domain(atm.clone(), options(), Domain::Full);
        for scene in all.iter().filter(|s| s.family == family) {
            let mut plans = vec![("full", None)];
            if scene.altitude_m < 100_000.0 {
                let domain = Domain::Scene {
                    observer_radius: atm.bottom_radius + scene.altitude_m,
                    mu_s: sun_direction(scene).y,
                    ground_views: true,
                };
                plans.push((
                    "scene",
                    Some(LutSet::build_domain(atm.clone(), options(), domain)),
                ));
            }
            for (plan, set) in &plans {
                let lut = set.as_ref().unwrap_or(&full);
                let e = stored::score(lut, &stored, scene).expect("stored scene");
                let line = format!(
                    "{:40} {plan:5}: sky RMS {:6.2} % (max {:6.2} %), ground RMS {:6.2} %, \
                     noise {:.2} %, {} views",
                    scene.name(),
                    100.0 * e.sky_rms,
                    100.0 * e.sky_max,
                    100.0 * e.ground_rms,
                    100.0 * e.noise_rms,
                    e.views_scored
                );
                println!("{line}");
                let (sky, ground) = bound(scene, plan);
                if !(e.sky_rms <= sky && e.ground_rms <= ground) {
                    failed.push(format!(
                        "{line}: bounds {:.1} % sky, {:.1} % ground",
                        100.0 * sky,
                        100.0 * ground
                    ));
                }
            }
        }
    }
    assert!(failed.is_empty(), "out of bounds:\n{}", failed.join("\n"));
}
