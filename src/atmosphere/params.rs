//! The atmosphere as a client writes it: plain serde types with SI names.
//!
//! Nothing here is trusted. [`super::Atmosphere::new`] turns a [`AtmosphereParams`]
//! into a validated, immutable value; the core never sees these types directly.

use serde::{Deserialize, Serialize};

/// Rayleigh (molecular) scattering: no absorption, exponential density `exp(−h/H)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RayleighParams {
    /// Scattering coefficient at sea level, one per wavelength, m⁻¹.
    pub scattering_per_m: Vec<f64>,
    /// Scale height H of `exp(−h/H)`, m.
    pub scale_height_m: f64,
}

/// Mie (aerosol) scattering and absorption, exponential density, Cornette–Shanks phase.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MieParams {
    /// Scattering coefficient at sea level, m⁻¹ (≤ extinction).
    pub scattering_per_m: Vec<f64>,
    /// Extinction (scattering + absorption) coefficient at sea level, m⁻¹.
    pub extinction_per_m: Vec<f64>,
    /// Scale height, m.
    pub scale_height_m: f64,
    /// Asymmetry parameter g of the Cornette–Shanks phase function, in (−1, 1).
    pub g: f64,
}

/// Ozone: absorption only, tent profile `max(0, 1 − |h − peak| / half_width)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OzoneParams {
    /// Absorption coefficient at the peak of the tent, m⁻¹.
    pub absorption_per_m: Vec<f64>,
    /// Altitude of the tent's peak, m.
    pub peak_altitude_m: f64,
    /// Half width of the tent (distance from peak to zero), m.
    pub half_width_m: f64,
}

/// A complete atmosphere description (docs/design.md §3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AtmosphereParams {
    pub bottom_radius_m: f64,
    pub top_radius_m: f64,
    /// Wavelength of each channel, nm, within 360–830, no two alike (any order: `earth` is 680, 550, 440).
    pub wavelengths_nm: Vec<f64>,
    /// Extraterrestrial solar spectral irradiance at each wavelength, W·m⁻²·nm⁻¹.
    pub solar_irradiance: Vec<f64>,
    pub sun_angular_radius_rad: f64,
    /// Lambertian ground albedo at each wavelength, in [0, 1].
    pub ground_albedo: Vec<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rayleigh: Option<RayleighParams>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mie: Option<MieParams>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ozone: Option<OzoneParams>,
}

/// How a request names an atmosphere: `{"preset": "earth"}` or a full object.
///
/// Deserialised by hand (not `#[serde(untagged)]`) so that a malformed full object is
/// answered with the field that is wrong rather than "did not match any variant".
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum AtmosphereSpec {
    Preset { preset: String },
    Full(Box<AtmosphereParams>),
}

impl Default for AtmosphereSpec {
    fn default() -> Self {
        AtmosphereSpec::Preset {
            preset: "earth".to_string(),
        }
    }
}

impl<'de> Deserialize<'de> for AtmosphereSpec {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let value = serde_json::Value::deserialize(deserializer)?;
        match &value {
            serde_json::Value::Object(map) if map.contains_key("preset") => {
                if map.len() != 1 {
                    return Err(D::Error::custom(
                        "atmosphere: an object with \"preset\" may hold no other field",
                    ));
                }
                match &map["preset"] {
                    serde_json::Value::String(name) => Ok(AtmosphereSpec::Preset {
                        preset: name.clone(),
                    }),
                    _ => Err(D::Error::custom("atmosphere.preset: must be a string")),
                }
            }
            serde_json::Value::Object(_) => serde_json::from_value::<AtmosphereParams>(value)
                .map(|p| AtmosphereSpec::Full(Box::new(p)))
                .map_err(|e| D::Error::custom(format!("atmosphere: {e}"))),
            _ => Err(D::Error::custom(
                "atmosphere: must be {\"preset\": NAME} or a full atmosphere object",
            )),
        }
    }
}
