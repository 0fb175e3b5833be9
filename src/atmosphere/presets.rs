//! Named atmospheres. `earth` is the default Earth (docs/design.md §3).

use super::params::{AtmosphereParams, MieParams, OzoneParams, RayleighParams};
use super::spectrum::{
    OZONE_COLUMN_PER_M2, RGB_NM, SKY_SAMPLING_NM, ozone_cross_section, rayleigh_scattering_earth,
    solar_irradiance_astm,
};

/// Every preset name, in the order `GET /v1/presets` lists them.
pub const PRESET_NAMES: [&str; 5] = [
    "earth",
    "earth-hazy",
    "rayleigh-only",
    "earth-spectral",
    "earth-rgb",
];

/// Koschmieder's law: meteorological visibility V relates to the sea-level extinction by
/// `V = ln(50) / βe ≈ 3.912 / βe` (2 % contrast threshold).
const KOSCHMIEDER: f64 = 3.912;

/// Earth's parameters at the given wavelengths (docs/design.md §3), with the Mie
/// extinction and scattering set to the given values (m⁻¹) and the asymmetry `mie_g`.
fn earth_at(
    wavelengths_nm: &[f64],
    mie_extinction: f64,
    mie_scattering: f64,
    mie_g: f64,
) -> AtmosphereParams {
    // At 680, 550 and 440 nm the values are the ones the RGB preset has always stated (these
    // formulas, rounded), so those channels answer as they did; elsewhere the formulas.
    let per = |rgb: [f64; 3], f: &dyn Fn(f64) -> f64| {
        wavelengths_nm
            .iter()
            .map(|&l| match RGB_NM.iter().position(|&c| c == l) {
                Some(i) => rgb[i],
                None => f(l),
            })
            .collect::<Vec<_>>()
    };
    let solar = per([1.474, 1.8504, 1.91198], &solar_irradiance_astm);
    let rayleigh = per([5.802e-6, 13.558e-6, 33.1e-6], &rayleigh_scattering_earth);
    // 300 DU spread over the 15 km half width of the tent.
    let ozone = per([0.650e-6, 1.881e-6, 0.085e-6], &|l| {
        OZONE_COLUMN_PER_M2 / 15000.0 * ozone_cross_section(l)
    });
    let n = wavelengths_nm.len();
    AtmosphereParams {
        bottom_radius_m: 6_360_000.0,
        top_radius_m: 6_420_000.0,
        wavelengths_nm: wavelengths_nm.to_vec(),
        solar_irradiance: solar,
        sun_angular_radius_rad: 0.004675,
        ground_albedo: vec![0.1; n],
        rayleigh: Some(RayleighParams {
            scattering_per_m: rayleigh,
            scale_height_m: 8000.0,
        }),
        mie: Some(MieParams {
            scattering_per_m: vec![mie_scattering; n],
            extinction_per_m: vec![mie_extinction; n],
            scale_height_m: 1200.0,
            g: mie_g,
        }),
        ozone: Some(OzoneParams {
            absorption_per_m: ozone,
            peak_altitude_m: 25000.0,
            half_width_m: 15000.0,
        }),
    }
}

/// The preset called `name`, if there is one.
pub fn preset(name: &str) -> Option<AtmosphereParams> {
    preset_sampled(name, None)
}

/// The Earth preset called `name` with its spectrum sampled at `wavelengths_nm` instead of
/// its own wavelengths: the same air, the same formulas of wavelength. `earth-spectral` is
/// `earth` at other wavelengths, so it is not a separate family here.
pub fn preset_at(name: &str, wavelengths_nm: &[f64]) -> Option<AtmosphereParams> {
    match name {
        "earth" | "earth-hazy" | "rayleigh-only" => preset_sampled(name, Some(wavelengths_nm)),
        _ => None,
    }
}

fn preset_sampled(name: &str, at: Option<&[f64]>) -> Option<AtmosphereParams> {
    let own = at.unwrap_or(&SKY_SAMPLING_NM);
    // Mie of the default Earth: extinction 5.328e-3 / 1200 = 4.44e-6 m⁻¹ (Ångström α = 0),
    // single-scattering albedo 0.9, written as the default Earth states them so the full object in the
    // docs has the same canonical key as the preset.
    let (earth_ext, earth_sca) = (4.44e-6, 3.996e-6);
    match name {
        "earth" => Some(earth_at(own, earth_ext, earth_sca, 0.8)),
        "earth-hazy" => {
            // 5 km visibility: Koschmieder's βe at 550 nm minus the Rayleigh share; albedo 0.9.
            let mie = KOSCHMIEDER / 5000.0 - 13.558e-6;
            Some(earth_at(own, mie, 0.9 * mie, 0.7))
        }
        "rayleigh-only" => {
            let mut p = earth_at(own, earth_ext, earth_sca, 0.8);
            p.mie = None;
            p.ozone = None;
            Some(p)
        }
        "earth-rgb" => {
            // The default Earth at the three RGB wavelengths alone (one channel group): half
            // the build time, the colour of a piecewise-linear spectrum through three samples.
            Some(earth_at(&RGB_NM, earth_ext, earth_sca, 0.8))
        }
        "earth-spectral" => {
            // 16 wavelengths, 390–765 nm in 25 nm steps: four channel groups of four.
            let w: Vec<f64> = (0..16).map(|i| 390.0 + 25.0 * i as f64).collect();
            Some(earth_at(&w, earth_ext, earth_sca, 0.8))
        }
        _ => None,
    }
}
