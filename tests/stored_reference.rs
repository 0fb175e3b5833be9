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
/// of the committed code, worst scene of each band, plus about a quarter (docs/accuracy.md,
/// "The stored reference", has the table). Worst, clear skies (`earth`, `rayleigh-only`),
/// full / scene plan: by day 0.68 / 1.40 % sky (the target is 1 %, met by the full tables
/// alone), ground 0.88 / 1.54 %; sun 90° 0.87 / 2.24 % sky, 3.0 (from space) / 6.0 % ground;
/// sun 96° 5.7 % / 7.3 % sky (from 0–2 km, on 7–14 views with 2.6–3.3 % reference noise),
/// 4.0 % ground seen from space. `earth-hazy`, full tables, read geometrically along μs: by
/// day 4.6 % sky (noise 3.3 %), 4.9 % ground; sun 90° 2.9 % and 3.7 % (5.7 % and 7.7 % with
/// the chord); sun 96° 8.1 % sky (from 30 km), 3.7 % ground (from space, noise 2.3 %; 6.2 %
/// with the chord). `earth-hazy`, scene plan (its order loop, read the same way): by day 4.8 %
/// sky (from the ground at 80°, noise 3.3 %), 5.3 % ground; sun 90° 5.5 % and 7.1 %; sun 96°
/// 7.9 % (from 2 km, one view, noise 4.8 %) and 2.1 % from 30 km.
fn bound(scene: &BenchScene, plan: &str) -> (f64, f64) {
    let hazy = scene.family == "earth-hazy";
    let z = scene.sun_zenith_deg;
    let (sky, ground) = match (hazy, z <= 80.0, z <= 90.0, plan) {
        (false, true, _, "full") => (1.0, 1.2),
        (false, true, _, _) => (1.8, 2.0),
        (false, false, true, "full") => (1.2, 3.8),
        (false, false, true, _) => (3.0, 7.5),
        (false, false, false, "full") => (10.0, 6.0),
        (false, false, false, _) => (9.0, 6.0),
        (true, true, _, "full") => (5.8, 6.2),
        (true, true, _, _) => (6.0, 6.6),
        (true, false, true, "full") => (3.7, 4.7),
        (true, false, true, _) => (6.8, 8.8),
        (true, false, false, _) => (10.0, 4.6),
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
