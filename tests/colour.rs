//! Colour against the dense spectral truth: the default Earth's eight wavelengths and their
//! fitted quadrature give every view's chromaticity and luminance as 48 wavelengths do, by day
//! and in twilight, including scenes the fit never saw.

use skyserve::atmosphere::preset;
use skyserve::bench::BenchScene;
use skyserve::bench::colour::{ColourRow, dense_truth, measure, truth_options};
use skyserve::lut::{LutOptions, Quality};

fn scene(family: &'static str, altitude_m: f64, sun_zenith_deg: f64) -> BenchScene {
    BenchScene {
        family,
        altitude_m,
        sun_zenith_deg,
    }
}

fn rows(name: &str, family: &str, scenes: &[BenchScene]) -> Vec<ColourRow> {
    // Small tables: the spectral representation's error does not depend on the table sizes.
    let options = LutOptions {
        quality: Quality::Draft,
        ..Default::default()
    };
    let truth = dense_truth(scenes, options);
    assert_eq!(truth.len(), scenes.len());
    let p = preset(name).expect("preset");
    // Both converged alike, so that what differs is the spectral representation alone (the
    // default tolerance's own error in twilight is in docs/accuracy.md, colour).
    let options = truth_options(options);
    measure(name, family, &p.wavelengths_nm, scenes, &truth, options)
}

#[test]
fn default_earth_has_the_dense_truths_colour_by_day_and_in_twilight() {
    // Ground and 30 km as the fit saw them, plus 2 km and suns it did not see (20°, 88°, 100°).
    let scenes = [
        scene("earth", 0.0, 45.0),
        scene("earth", 0.0, 96.0),
        scene("earth", 0.0, 102.0),
        scene("earth", 30_000.0, 93.0),
        scene("earth", 2_000.0, 20.0),
        scene("earth", 2_000.0, 88.0),
        scene("earth", 2_000.0, 100.0),
    ];
    let rows = rows("earth", "earth", &scenes);
    assert_eq!(rows.len(), scenes.len());
    for r in &rows {
        assert!(r.views_scored >= 40, "{r:?}");
        assert!(r.max_dxy <= 0.003, "chromaticity {r:?}");
        assert!(r.max_dy <= 0.01, "luminance {r:?}");
    }
}

#[test]
fn hazy_and_rayleigh_only_skies_keep_their_colour_too() {
    for family in ["earth-hazy", "rayleigh-only"] {
        let scenes = [scene(family, 0.0, 60.0), scene(family, 0.0, 95.0)];
        for r in rows(family, family, &scenes) {
            assert!(r.max_dxy <= 0.003, "chromaticity {r:?}");
            assert!(r.max_dy <= 0.01, "luminance {r:?}");
        }
    }
}

#[test]
fn three_wavelengths_could_not_hold_the_twilight_colour() {
    // What the fitted sampling replaced: the RGB wavelengths with hat weights miss the
    // twilight sky's colour by more than ten times the target. A user's own 3-wavelength
    // atmosphere still gets exactly that rule.
    let options = LutOptions {
        quality: Quality::Draft,
        ..Default::default()
    };
    let scenes = [scene("earth", 0.0, 96.0)];
    let truth = dense_truth(&scenes, options);
    let options = truth_options(options);
    let rgb = measure(
        "rgb",
        "earth",
        &[680.0, 550.0, 440.0],
        &scenes,
        &truth,
        options,
    );
    assert!(rgb[0].max_dxy > 0.03, "{:?}", rgb[0]);
}
