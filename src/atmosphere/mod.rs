//! The atmosphere: parameters, validation, presets, density profiles, phase functions, spectra.
//!
//! Parse → validate → immutable value (pbrt's `Create`): [`Atmosphere::new`] is the only way to
//! build an [`Atmosphere`], so everything below it may assume finite, physical values.

mod params;
mod phase;
mod presets;
mod profile;
pub mod spectrum;
mod validate;

pub use params::{AtmosphereParams, AtmosphereSpec, MieParams, OzoneParams, RayleighParams};
pub use phase::{MiePhase, phase_mie, phase_rayleigh};
pub use presets::{PRESET_NAMES, preset, preset_at};
pub use profile::DensityProfile;
pub use validate::ValidationError;

use std::sync::Arc;

/// Most channels (wavelengths) an atmosphere may have.
pub const MAX_WAVELENGTHS: usize = 64;

/// A scattering or absorbing medium: sea-level (or peak) coefficients per wavelength and a
/// density profile, so that `μ(h) = β · d(h)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Medium {
    /// Scattering coefficient βs per wavelength, m⁻¹ (zero for ozone).
    pub scattering: Vec<f64>,
    /// Extinction coefficient βe = βs + βa per wavelength, m⁻¹.
    pub extinction: Vec<f64>,
    pub profile: DensityProfile,
}

/// The medium's coefficients at one altitude, per channel, m⁻¹ ([`Atmosphere::coefficients_at`]).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct CoefficientsAt {
    pub rayleigh_scattering: Vec<f64>,
    pub mie_scattering: Vec<f64>,
    pub mie_absorption: Vec<f64>,
    pub ozone_absorption: Vec<f64>,
    /// Every absorbing term: Mie's and ozone's.
    pub absorption: Vec<f64>,
    /// `σt = σs,R + σs,M + σa`.
    pub extinction: Vec<f64>,
}

/// A validated atmosphere. Lengths in metres, coefficients in m⁻¹.
#[derive(Clone, Debug)]
pub struct Atmosphere {
    pub bottom_radius: f64,
    pub top_radius: f64,
    pub wavelengths_nm: Vec<f64>,
    pub solar_irradiance: Vec<f64>,
    pub sun_angular_radius: f64,
    pub ground_albedo: Vec<f64>,
    /// Present only when some coefficient is non-zero: an absent medium is never integrated.
    pub rayleigh: Option<Medium>,
    pub mie: Option<Medium>,
    /// Cornette–Shanks asymmetry of the Mie phase function (0 when there is no Mie medium).
    pub mie_g: f64,
    pub ozone: Option<Medium>,
    canonical: AtmosphereParams,
    key: AtmosphereKey,
}

/// The canonical identity of an atmosphere: two descriptions that mean the same atmosphere have
/// equal keys and different ones never do. It holds the canonical JSON itself (not a hash of
/// it), so equality is equality of the values.
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct AtmosphereKey(Arc<str>);

impl AtmosphereKey {
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl Atmosphere {
    /// Validates `params` and builds the atmosphere, or names the first field that breaks a rule.
    pub fn new(params: &AtmosphereParams) -> Result<Atmosphere, ValidationError> {
        validate::validate(params)?;
        let canonical = validate::canonicalise(params);
        // serde_json prints every f64 in its shortest round-trip form, so distinct values give
        // distinct text; the canonical value has −0 folded to 0 and all-zero media removed.
        let key = AtmosphereKey(Arc::from(
            serde_json::to_string(&canonical)
                .unwrap_or_default()
                .as_str(),
        ));
        let p = &canonical;
        let rayleigh = p.rayleigh.as_ref().map(|r| Medium {
            scattering: r.scattering_per_m.clone(),
            extinction: r.scattering_per_m.clone(),
            profile: DensityProfile::Exponential {
                scale_height: r.scale_height_m,
            },
        });
        let mie = p.mie.as_ref().map(|m| Medium {
            scattering: m.scattering_per_m.clone(),
            extinction: m.extinction_per_m.clone(),
            profile: DensityProfile::Exponential {
                scale_height: m.scale_height_m,
            },
        });
        let ozone = p.ozone.as_ref().map(|o| Medium {
            scattering: vec![0.0; o.absorption_per_m.len()],
            extinction: o.absorption_per_m.clone(),
            profile: DensityProfile::Tent {
                peak: o.peak_altitude_m,
                half_width: o.half_width_m,
            },
        });
        Ok(Atmosphere {
            bottom_radius: p.bottom_radius_m,
            top_radius: p.top_radius_m,
            wavelengths_nm: p.wavelengths_nm.clone(),
            solar_irradiance: p.solar_irradiance.clone(),
            sun_angular_radius: p.sun_angular_radius_rad,
            ground_albedo: p.ground_albedo.clone(),
            rayleigh,
            mie_g: p.mie.as_ref().map_or(0.0, |m| m.g),
            mie,
            ozone,
            key,
            canonical: canonical.clone(),
        })
    }

    /// Resolves a request's atmosphere (a preset name or a full object) and validates it.
    pub fn from_spec(spec: &AtmosphereSpec) -> Result<Atmosphere, ValidationError> {
        match spec {
            AtmosphereSpec::Preset { preset: name } => match preset(name) {
                Some(p) => Atmosphere::new(&p),
                None => Err(ValidationError::new(
                    "atmosphere.preset",
                    format!(
                        "unknown preset \"{name}\"; known presets: {}",
                        PRESET_NAMES.join(", ")
                    ),
                )),
            },
            AtmosphereSpec::Full(p) => Atmosphere::new(p),
        }
    }

    pub fn key(&self) -> &AtmosphereKey {
        &self.key
    }

    /// The canonical parameters (what the key is made of).
    pub fn params(&self) -> &AtmosphereParams {
        &self.canonical
    }

    pub fn channels(&self) -> usize {
        self.wavelengths_nm.len()
    }

    /// The media present, in a fixed order (Rayleigh, Mie, ozone).
    pub fn media(&self) -> impl Iterator<Item = &Medium> {
        [&self.rayleigh, &self.mie, &self.ozone]
            .into_iter()
            .flatten()
    }

    /// Extinction coefficient μe(h) at channel `c`, m⁻¹.
    pub fn extinction(&self, c: usize, h: f64) -> f64 {
        self.media()
            .map(|m| m.extinction[c] * m.profile.density(h))
            .sum()
    }

    /// Every coefficient of the medium at altitude `h` (m above the ground sphere), per
    /// channel, m⁻¹: what a path tracer samples (`σ(h) = β · d(h)` for each medium).
    pub fn coefficients_at(&self, h: f64) -> CoefficientsAt {
        let n = self.channels();
        let at = |m: &Option<Medium>, f: fn(&Medium, usize) -> f64| -> Vec<f64> {
            (0..n)
                .map(|c| m.as_ref().map_or(0.0, |m| f(m, c) * m.profile.density(h)))
                .collect()
        };
        let scattering = |m: &Medium, c: usize| m.scattering[c];
        let absorption = |m: &Medium, c: usize| m.extinction[c] - m.scattering[c];
        let rayleigh_scattering = at(&self.rayleigh, scattering);
        let mie_scattering = at(&self.mie, scattering);
        let mie_absorption = at(&self.mie, absorption);
        let ozone_absorption = at(&self.ozone, absorption);
        let rayleigh_absorption = at(&self.rayleigh, absorption);
        let absorption: Vec<f64> = (0..n)
            .map(|c| rayleigh_absorption[c] + mie_absorption[c] + ozone_absorption[c])
            .collect();
        let extinction = (0..n)
            .map(|c| rayleigh_scattering[c] + mie_scattering[c] + absorption[c])
            .collect();
        CoefficientsAt {
            rayleigh_scattering,
            mie_scattering,
            mie_absorption,
            ozone_absorption,
            absorption,
            extinction,
        }
    }

    /// Height of the atmosphere, m.
    pub fn thickness(&self) -> f64 {
        self.top_radius - self.bottom_radius
    }
}
