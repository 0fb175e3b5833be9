//! The environment-map request: the radiance request's scene fields plus image options.

use super::encode::{Format, default_exposure};
use crate::atmosphere::{AtmosphereSpec, ValidationError};
use crate::lut::Quality;
use crate::render::request::{Angles, Observer, Scene, SceneFields, validate_scene};
use crate::render::units::Units;
use serde::{Deserialize, Serialize};

/// Default largest map width (the map is width × width/2).
pub const DEFAULT_MAX_WIDTH: usize = 4096;

/// `POST /v1/envmap` and `skyserve render`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvmapRequest {
    #[serde(default)]
    pub atmosphere: AtmosphereSpec,
    #[serde(default)]
    pub observer: Observer,
    pub sun: Angles,
    #[serde(default = "default_width")]
    pub width: u64,
    #[serde(default = "default_format")]
    pub format: Format,
    #[serde(default)]
    pub quality: Quality,
    #[serde(default = "default_units")]
    pub units: Units,
    /// Linear exposure of the PNG preview (default depends on the units).
    #[serde(default)]
    pub exposure: Option<f64>,
    #[serde(default)]
    pub sun_disc: bool,
    #[serde(default)]
    pub max_orders: Option<u32>,
    #[serde(default)]
    pub tolerance: Option<f64>,
}

fn default_width() -> u64 {
    1024
}

fn default_format() -> Format {
    Format::Exr
}

fn default_units() -> Units {
    Units::Luminance
}

/// Why an environment-map request was refused.
#[derive(Clone, Debug, PartialEq)]
pub enum EnvmapRejection {
    Invalid(ValidationError),
    /// The image is larger than the configured limit (HTTP 413).
    TooLarge {
        width: u64,
        max_width: usize,
    },
}

impl std::fmt::Display for EnvmapRejection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            EnvmapRejection::Invalid(e) => write!(f, "{e}"),
            EnvmapRejection::TooLarge { width, max_width } => write!(
                f,
                "width: {width} is larger than the limit of {max_width} ({max_width}×{})",
                max_width / 2
            ),
        }
    }
}

#[derive(Clone, Debug)]
pub struct ValidEnvmapRequest {
    pub scene: Scene,
    pub width: usize,
    pub format: Format,
    pub exposure: f64,
    /// A strong validator of everything that determines the image's bytes.
    pub etag: String,
}

impl EnvmapRequest {
    pub fn validate(&self, max_width: usize) -> Result<ValidEnvmapRequest, EnvmapRejection> {
        let scene = validate_scene(SceneFields {
            atmosphere: &self.atmosphere,
            observer: &self.observer,
            sun: &self.sun,
            quality: self.quality,
            max_orders: self.max_orders,
            tolerance: self.tolerance,
            units: self.units,
            sun_disc: self.sun_disc,
        })
        .map_err(EnvmapRejection::Invalid)?;
        if self.width < 2 {
            return Err(EnvmapRejection::Invalid(ValidationError::new(
                "width",
                format!("must be at least 2, is {}", self.width),
            )));
        }
        if self.width > max_width as u64 {
            return Err(EnvmapRejection::TooLarge {
                width: self.width,
                max_width,
            });
        }
        if self.units == Units::Radiance && scene.atmosphere.channels() != 3 {
            return Err(EnvmapRejection::Invalid(ValidationError::new(
                "units",
                "an RGB image in radiance units needs exactly 3 wavelengths; use luminance",
            )));
        }
        let exposure = self.exposure.unwrap_or(default_exposure(self.units));
        if !(exposure.is_finite() && exposure > 0.0) {
            return Err(EnvmapRejection::Invalid(ValidationError::new(
                "exposure",
                "must be a finite number > 0",
            )));
        }
        let width = self.width as usize;
        // Everything the bytes depend on, canonically: the atmosphere's canonical key, the
        // exact bits of every number, and the options.
        let canonical = format!(
            "v1|{}|{:016x}|{:016x}{:016x}{:016x}|{}|{}|{}|{}|{:016x}|{}|{:?}|{:016x}",
            scene.atmosphere.key().as_str(),
            scene.observer_radius.to_bits(),
            scene.sun.x.to_bits(),
            scene.sun.y.to_bits(),
            scene.sun.z.to_bits(),
            width,
            self.format.name(),
            self.quality.name(),
            self.units.name(),
            if self.format == Format::Png {
                exposure.to_bits()
            } else {
                0
            },
            self.sun_disc,
            self.max_orders,
            scene.options.tolerance.to_bits(),
        );
        let etag = format!(
            "\"{:016x}{:016x}\"",
            fnv1a(&canonical, 0),
            fnv1a(&canonical, 1)
        );
        Ok(ValidEnvmapRequest {
            scene,
            width,
            format: self.format,
            exposure,
            etag,
        })
    }
}

/// FNV-1a, 64 bits, with a salt byte so two passes give a 128-bit tag.
fn fnv1a(s: &str, salt: u8) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in std::iter::once(salt).chain(s.bytes()) {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}
