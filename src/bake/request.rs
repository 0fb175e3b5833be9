//! The environment-map request: the radiance request's scene fields plus image options.

use super::encode::{ExrCompression, ExrOptions, Format, default_exposure};
use super::layout::{Layout, Prefilter, ValidLayout, validate_layout};
use super::rgb_order;
use crate::atmosphere::{AtmosphereSpec, ValidationError};
use crate::render::request::{Angles, KnownFields, NoUnknownFields, Scene, SceneRequest};
use crate::render::units::Units;
use serde::{Deserialize, Serialize};

/// Default largest map width (the map is width × width/2).
pub const DEFAULT_MAX_WIDTH: usize = 4096;

/// `POST /v1/envmap` and `skyserve render`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvmapRequest {
    #[serde(flatten)]
    pub scene: SceneRequest,
    #[serde(default = "default_width")]
    pub width: u64,
    #[serde(default = "default_format")]
    pub format: Format,
    #[serde(default = "default_units")]
    pub units: Units,
    /// Linear exposure of the PNG preview (default depends on the units).
    #[serde(default)]
    pub exposure: Option<f64>,
    #[serde(default)]
    pub sun_disc: bool,
    /// `equirect` (default), `cubemap` or `cross`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub layout: Option<Layout>,
    /// Texels along a cube face's edge (cube layouts).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub face_size: Option<u64>,
    /// `ggx`: the cube map's prefiltered specular mip chain.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prefilter: Option<Prefilter>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mips: Option<u64>,
    /// EXR only: `none` (default), `zip` or `piz`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub compression: Option<ExrCompression>,
    /// EXR only: half-float samples instead of f32.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub half: Option<bool>,
    #[serde(flatten, skip_serializing)]
    pub unknown: NoUnknownFields<EnvmapRequest>,
}

impl KnownFields for EnvmapRequest {
    const FIELDS: &'static [&'static str] = &[
        "atmosphere",
        "observer",
        "sun",
        "width",
        "format",
        "quality",
        "units",
        "exposure",
        "sun_disc",
        "max_orders",
        "tolerance",
        "layout",
        "face_size",
        "prefilter",
        "mips",
        "compression",
        "half",
    ];
}

/// Narrowest map served: 8×4 (narrower maps would have a row or two and no horizon band).
pub const MIN_WIDTH: u64 = 8;

fn default_width() -> u64 {
    1024
}

fn default_format() -> Format {
    Format::Exr
}

fn default_units() -> Units {
    Units::Luminance
}

/// A validated environment-map request: the map is `width` × `width / 2`.
#[derive(Clone, Debug)]
pub struct ValidEnvmapRequest {
    pub scene: Scene,
    pub width: usize,
    pub format: Format,
    pub exposure: f64,
    pub layout: ValidLayout,
    /// How an EXR is written (the default for the other formats).
    pub exr: ExrOptions,
    /// What the sky is, for a file name: `earth_sun60_az90_0m` (+ the layout's label).
    pub file_stem: String,
}

impl EnvmapRequest {
    /// The request for `atmosphere` under `sun`, every other field at its default.
    pub fn new(atmosphere: AtmosphereSpec, sun: Angles) -> EnvmapRequest {
        EnvmapRequest {
            scene: SceneRequest::new(atmosphere, sun),
            width: default_width(),
            format: default_format(),
            units: default_units(),
            exposure: None,
            sun_disc: false,
            layout: None,
            face_size: None,
            prefilter: None,
            mips: None,
            compression: None,
            half: None,
            unknown: NoUnknownFields::default(),
        }
    }

    /// Checks the scene and the image options. The width must be even (the map is
    /// width × width / 2 exactly) and at least [`MIN_WIDTH`]; an upper bound is the
    /// service's to set, not the core's.
    pub fn validate(&self) -> Result<ValidEnvmapRequest, ValidationError> {
        let scene = self.scene.validate(self.units, self.sun_disc)?;
        if self.width < MIN_WIDTH {
            return Err(ValidationError::new(
                "width",
                format!("must be at least {MIN_WIDTH}, is {}", self.width),
            ));
        }
        if !self.width.is_multiple_of(2) {
            return Err(ValidationError::new(
                "width",
                format!(
                    "must be even (the map is width × width/2), is {}",
                    self.width
                ),
            ));
        }
        if self.units == Units::Radiance && rgb_order(&scene.atmosphere.wavelengths_nm).is_none() {
            return Err(ValidationError::new(
                "units",
                "an RGB image in radiance units needs exactly 3 wavelengths, or channels at 680, 550 and 440 nm; use luminance",
            ));
        }
        let exposure = self.exposure.unwrap_or(default_exposure(self.units));
        if !(exposure.is_finite() && exposure > 0.0) {
            return Err(ValidationError::new(
                "exposure",
                "must be a finite number > 0",
            ));
        }
        let width = usize::try_from(self.width).map_err(|_| {
            ValidationError::new("width", format!("is too large, is {}", self.width))
        })?;
        let layout = validate_layout(
            self.layout,
            self.face_size,
            self.prefilter,
            self.mips,
            self.format,
        )?;
        let exr = self.exr_options()?;
        let file_stem = format!("{}{}", self.scene.file_stem(&scene), layout.label());
        Ok(ValidEnvmapRequest {
            scene,
            width,
            format: self.format,
            exposure,
            layout,
            file_stem,
            exr,
        })
    }

    /// The EXR options, refused with any other format (they would change nothing).
    fn exr_options(&self) -> Result<ExrOptions, ValidationError> {
        if self.format != Format::Exr {
            for (field, given) in [
                ("compression", self.compression.is_some()),
                ("half", self.half.is_some()),
            ] {
                if given {
                    return Err(ValidationError::new(
                        field,
                        format!("is an EXR option; the format is {}", self.format.name()),
                    ));
                }
            }
        }
        let half = self.half.unwrap_or(false);
        if half && self.sun_disc {
            return Err(ValidationError::new(
                "half",
                "the sun's disc is far brighter than half floats hold (65 504); leave the disc \
                 out (sun_disc: false) and light with the sun of /v1/irradiance, or use f32",
            ));
        }
        Ok(ExrOptions {
            compression: self.compression.unwrap_or_default(),
            half,
        })
    }
}
