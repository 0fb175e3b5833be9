//! Colour against a dense spectral truth.
//!
//! The truth is the same air computed at every 10 nm from 360 to 830 nm
//! ([`dense_wavelengths_nm`], 48 wavelengths) by the same tables at the same quality, turned
//! into CIE XYZ with the colour matching functions. Radiative transfer in this model is
//! monochromatic (no wavelength moves light to another), so a sampling of fewer wavelengths
//! differs from the truth only in how it integrates the spectrum: what this module measures
//! is the spectral representation alone, not the tables' error (which `bench::run` scores
//! against the Monte Carlo reference).

use super::{BenchScene, SCORE_FLOOR, rms_max, sun_direction, view_grid};
use crate::atmosphere::spectrum::{chromaticity, dense_wavelengths_nm, xyz_weights_for};
use crate::atmosphere::{Atmosphere, preset_at};
use crate::lut::{Domain, LutOptions, LutSet};
use crate::render::{RadianceParts, radiance_groups, spread};
use glam::{DVec3, Vec4};
use serde::Serialize;
use std::sync::Arc;

/// Orders of the truth, every one computed (no tolerance, no extrapolated tail). Each channel
/// group runs its own order loop and stops when its four lanes together stop changing, measured
/// over the whole grid, which daylight texels dominate: in deep twilight (sun 102°) a converged
/// answer still moves by up to 3 % with the lanes it shares a group with. A fixed count makes
/// every wavelength's answer independent of the others; twenty orders leave less than 1e-5 of
/// the light of these skies out.
const TRUTH_ORDERS: u32 = 20;

/// `options` with the truth's orders: what a sampling is computed with when only its spectral
/// representation is being measured.
pub fn truth_options(options: LutOptions) -> LutOptions {
    LutOptions {
        max_orders: Some(TRUTH_ORDERS),
        tolerance: 1e-12,
        ..options
    }
}

/// The colour scenes: every Earth family, from the ground and from 30 km, sun 0°–102°.
pub fn colour_scenes(quick: bool) -> Vec<BenchScene> {
    let (families, suns): (&[&'static str], &[f64]) = if quick {
        (&["earth"], &[45.0, 90.0, 96.0, 102.0])
    } else {
        (
            &["earth", "earth-hazy", "rayleigh-only"],
            &[
                0.0, 30.0, 45.0, 60.0, 80.0, 85.0, 90.0, 93.0, 96.0, 99.0, 102.0,
            ],
        )
    };
    let mut v = Vec::new();
    for &family in families {
        for altitude_m in [0.0, 30_000.0] {
            for &sun_zenith_deg in suns {
                v.push(BenchScene {
                    family,
                    altitude_m,
                    sun_zenith_deg,
                });
            }
        }
    }
    v
}

/// The spectra of one scene's views.
pub struct SceneSpectra {
    pub scene: BenchScene,
    /// One spectral radiance per view (every bench view, or the scored ones where the
    /// function that made it says so), at the atmosphere's wavelengths.
    pub spectra: Vec<Vec<f64>>,
}

/// Spectral radiance of every bench view of every scene of `family`, with the family's air
/// sampled at `wavelengths_nm`, from one full-domain table set. Every view is kept, so that
/// two samplings compare view by view; the scoring leaves out the dim ones.
fn spectra_of(
    family: &str,
    wavelengths_nm: &[f64],
    scenes: &[BenchScene],
    options: LutOptions,
) -> Option<Vec<SceneSpectra>> {
    let atm = Arc::new(Atmosphere::new(&preset_at(family, wavelengths_nm)?).ok()?);
    let lut = LutSet::build_domain(atm.clone(), options, Domain::Full);
    let views = view_grid();
    let n = atm.channels();
    let mut groups = vec![Vec4::ZERO; lut.groups.len()];
    let parts = RadianceParts { sun_disc: false };
    Some(
        scenes
            .iter()
            .filter(|s| s.family == family)
            .map(|s| {
                let r = atm.bottom_radius + s.altitude_m;
                let sun = sun_direction(s);
                let spectra = views
                    .iter()
                    .map(|&v: &DVec3| {
                        radiance_groups(&lut, r, v, sun, parts, &mut groups);
                        spread(&groups, n)
                    })
                    .collect();
                SceneSpectra {
                    scene: s.clone(),
                    spectra,
                }
            })
            .collect(),
    )
}

/// `XYZ = Σ_i w_i L_i`.
pub fn to_xyz(weights: &[[f64; 3]], spectrum: &[f64]) -> [f64; 3] {
    let mut xyz = [0.0; 3];
    for (w, l) in weights.iter().zip(spectrum) {
        for k in 0..3 {
            xyz[k] += w[k] * l;
        }
    }
    xyz
}

/// The dense truth of `scenes`: per scene, the XYZ of every bench view, with
/// [`TRUTH_ORDERS`] orders.
pub fn dense_truth(scenes: &[BenchScene], options: LutOptions) -> Vec<(BenchScene, Vec<[f64; 3]>)> {
    let weights = xyz_weights_for(&dense_wavelengths_nm());
    dense_of_every_view(scenes, options)
        .into_iter()
        .map(|s| {
            let xyz = s.spectra.iter().map(|l| to_xyz(&weights, l)).collect();
            (s.scene, xyz)
        })
        .collect()
}

/// The dense spectra of every bench view of `scenes`, with the truth's orders.
fn dense_of_every_view(scenes: &[BenchScene], options: LutOptions) -> Vec<SceneSpectra> {
    let dense = dense_wavelengths_nm();
    families(scenes)
        .into_iter()
        .filter_map(|f| spectra_of(f, &dense, scenes, truth_options(options)))
        .flatten()
        .collect()
}

fn families(scenes: &[BenchScene]) -> Vec<&'static str> {
    let mut f: Vec<&'static str> = scenes.iter().map(|s| s.family).collect();
    f.dedup();
    f
}

/// One scene's colour error against the dense truth.
#[derive(Clone, Debug, Serialize)]
pub struct ColourRow {
    pub sampling: String,
    pub scene: String,
    pub altitude_m: f64,
    pub sun_zenith_deg: f64,
    /// CIE 1931 xy distance, over the scored views.
    pub max_dxy: f64,
    pub rms_dxy: f64,
    /// Relative luminance difference, over the scored views.
    pub max_dy: f64,
    pub rms_dy: f64,
    pub views_scored: usize,
}

/// Compares two XYZ lists view by view; views dimmer than [`SCORE_FLOOR`] of the truth's
/// brightest are left out.
pub fn compare(
    sampling: &str,
    scene: &BenchScene,
    xyz: &[[f64; 3]],
    truth: &[[f64; 3]],
) -> ColourRow {
    let brightest = truth.iter().map(|t| t[1]).fold(0.0, f64::max);
    let (mut dxy, mut dy) = (Vec::new(), Vec::new());
    for (a, t) in xyz.iter().zip(truth) {
        if t[1] > SCORE_FLOOR * brightest {
            let (ca, ct) = (chromaticity(a), chromaticity(t));
            dxy.push((ca[0] - ct[0]).hypot(ca[1] - ct[1]));
            dy.push(a[1] / t[1] - 1.0);
        }
    }
    let (rms_dxy, max_dxy) = rms_max(&dxy);
    let (rms_dy, max_dy) = rms_max(&dy);
    ColourRow {
        sampling: sampling.to_string(),
        scene: scene.name(),
        altitude_m: scene.altitude_m,
        sun_zenith_deg: scene.sun_zenith_deg,
        max_dxy,
        rms_dxy,
        max_dy,
        rms_dy,
        views_scored: dxy.len(),
    }
}

/// The colour of `family`'s scenes sampled at `wavelengths_nm` (with the weights the service
/// uses for that sampling) against the dense truth, per scene.
pub fn measure(
    label: &str,
    family: &str,
    wavelengths_nm: &[f64],
    scenes: &[BenchScene],
    truth: &[(BenchScene, Vec<[f64; 3]>)],
    options: LutOptions,
) -> Vec<ColourRow> {
    let weights = xyz_weights_for(wavelengths_nm);
    let mut rows = Vec::new();
    if let Some(sampled) = spectra_of(family, wavelengths_nm, scenes, options) {
        for s in sampled {
            let Some((_, t)) = truth.iter().find(|(ts, _)| ts.name() == s.scene.name()) else {
                continue;
            };
            let xyz: Vec<[f64; 3]> = s.spectra.iter().map(|l| to_xyz(&weights, l)).collect();
            rows.push(compare(label, &s.scene, &xyz, t));
        }
    }
    rows
}

/// The colour table as Markdown.
pub fn markdown(rows: &[ColourRow]) -> String {
    let mut s = String::from(
        "| sampling | scene | Δxy max | Δxy RMS | ΔY max % | ΔY RMS % | views |\n|---|---|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        s += &format!(
            "| {} | {} | {:.4} | {:.4} | {:.2} | {:.2} | {} |\n",
            r.sampling,
            r.scene,
            r.max_dxy,
            r.rms_dxy,
            100.0 * r.max_dy,
            100.0 * r.rms_dy,
            r.views_scored
        );
    }
    s
}

/// The spectra the fit learns from: the dense spectra of `scenes` (as [`dense_truth`]
/// computes them), bright views only.
pub fn dense_spectra(scenes: &[BenchScene], options: LutOptions) -> Vec<SceneSpectra> {
    let weights = xyz_weights_for(&dense_wavelengths_nm());
    dense_of_every_view(scenes, options)
        .into_iter()
        .map(|mut s| {
            let y: Vec<f64> = s.spectra.iter().map(|l| to_xyz(&weights, l)[1]).collect();
            let brightest = y.iter().cloned().fold(0.0, f64::max);
            let mut i = 0;
            s.spectra.retain(|_| {
                i += 1;
                y[i - 1] > SCORE_FLOOR * brightest
            });
            s
        })
        .collect()
}

/// Sun zenith bands of the summary: day, sunset and civil twilight, nautical twilight.
const BANDS: [(f64, f64, &str); 3] = [
    (0.0, 80.0, "sun 0°–80°"),
    (80.5, 96.0, "sun 85°–96°"),
    (96.5, 102.0, "sun 99°–102°"),
];

/// One line per (sampling, observer altitude): the worst scene of each sun band, as
/// `Δxy max / ΔY max %`.
pub fn summary_markdown(rows: &[ColourRow]) -> String {
    let mut s = String::from("| sampling | observer |");
    for b in BANDS {
        s += &format!(" {} Δxy / ΔY % |", b.2);
    }
    s += "\n|---|---|---:|---:|---:|\n";
    let mut keys: Vec<(String, f64)> = rows
        .iter()
        .map(|r| (r.sampling.clone(), r.altitude_m))
        .collect();
    keys.dedup();
    for (sampling, altitude) in keys {
        s += &format!("| {sampling} | {} km |", altitude / 1000.0);
        for (lo, hi, _) in BANDS {
            let band = rows.iter().filter(|r| {
                r.sampling == sampling
                    && r.altitude_m == altitude
                    && (lo..=hi).contains(&r.sun_zenith_deg)
            });
            let (dxy, dy) = band.fold((0.0f64, 0.0f64), |(a, b), r| {
                (a.max(r.max_dxy), b.max(r.max_dy))
            });
            s += &format!(" {dxy:.4} / {:.2} |", 100.0 * dy);
        }
        s += "\n";
    }
    s
}

/// The colour tables: every preset's spectral representation against the dense truth (both
/// with the truth's orders, so that only the sampling differs), then `earth` as served (its
/// own order loop and tolerance), at `balanced`, full sets.
pub fn report(quick: bool) -> String {
    use crate::atmosphere::preset;
    let options = LutOptions::default();
    let scenes = colour_scenes(quick);
    let truth = dense_truth(&scenes, options);
    let mut rows = Vec::new();
    let samplings = [
        ("earth (8, fitted)", "earth", "earth"),
        ("earth-rgb (3, hat)", "earth", "earth-rgb"),
        ("earth-spectral (16, hat)", "earth", "earth-spectral"),
        ("earth-hazy (8, fitted)", "earth-hazy", "earth-hazy"),
        (
            "rayleigh-only (8, fitted)",
            "rayleigh-only",
            "rayleigh-only",
        ),
    ];
    let representation = truth_options(options);
    for (label, family, name) in samplings {
        let Some(p) = preset(name) else { continue };
        rows.extend(measure(
            label,
            family,
            &p.wavelengths_nm,
            &scenes,
            &truth,
            representation,
        ));
    }
    let mut served = Vec::new();
    for family in ["earth", "earth-hazy", "rayleigh-only"] {
        let Some(p) = preset(family) else { continue };
        let label = format!("{family} as served");
        served.extend(measure(
            &label,
            family,
            &p.wavelengths_nm,
            &scenes,
            &truth,
            options,
        ));
    }
    let earth: Vec<ColourRow> = rows
        .iter()
        .chain(&served)
        .filter(|r| r.sampling.starts_with("earth (8") || r.sampling == "earth as served")
        .cloned()
        .collect();
    format!(
        "Spectral representation (every sampling with the truth's 20 orders):\n\n{}\n\
         As served (each family's own order loop at the default tolerance):\n\n{}\n\
         Every scene of the default Earth:\n\n{}",
        summary_markdown(&rows),
        summary_markdown(&served),
        markdown(&earth)
    )
}
