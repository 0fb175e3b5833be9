//! The irradiance request and answer: what a renderer needs to light a diffuse scene with the
//! sky — its SH projection, the sun as a directional light, and the horizontal irradiance.

use super::sh::{SH_NAMES, sky_integrals, sun_direct_irradiance};
use crate::atmosphere::ValidationError;
use crate::lut::{LutSet, OrderReport, Plan};
use crate::render::request::{KnownFields, NoUnknownFields, Scene, SceneRequest, channel_names};
use crate::render::units::{UnitConverter, Units};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// `POST /v1/irradiance`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IrradianceRequest {
    #[serde(flatten)]
    pub scene: SceneRequest,
    /// `luminance` (default, as the maps: linear sRGB, lux for irradiance) or `radiance`.
    #[serde(default = "luminance")]
    pub units: Units,
    /// Multiply band l by the clamped cosine's Â_l (π, 2π/3, π/4): the coefficients then give
    /// irradiance, not radiance.
    #[serde(default)]
    pub convolve: bool,
    #[serde(flatten, skip_serializing)]
    pub unknown: NoUnknownFields<IrradianceRequest>,
}

fn luminance() -> Units {
    Units::Luminance
}

impl KnownFields for IrradianceRequest {
    const FIELDS: &'static [&'static str] = &[
        "atmosphere",
        "observer",
        "sun",
        "quality",
        "units",
        "max_orders",
        "tolerance",
        "convolve",
    ];
}

/// A validated irradiance request.
#[derive(Clone, Debug)]
pub struct ValidIrradianceRequest {
    pub scene: Scene,
    pub convolve: bool,
}

impl IrradianceRequest {
    pub fn new(scene: SceneRequest, units: Units, convolve: bool) -> IrradianceRequest {
        IrradianceRequest {
            scene,
            units,
            convolve,
            unknown: NoUnknownFields::default(),
        }
    }

    pub fn validate(&self) -> Result<ValidIrradianceRequest, ValidationError> {
        Ok(ValidIrradianceRequest {
            scene: self.scene.validate(self.units, false)?,
            convolve: self.convolve,
        })
    }
}

/// The sun as a directional light.
#[derive(Clone, Debug, Serialize)]
pub struct SunLight {
    /// Unit vector toward the sun in the design frame (+X east, +Y up, −Z north).
    pub direction: [f64; 3],
    pub zenith_deg: f64,
    pub azimuth_deg: f64,
    /// Whether the sun's centre is above the horizon of the observer's sphere.
    pub above_horizon: bool,
    /// On a surface facing the sun, after the atmosphere: `T(observer → top) E_sun`; 0 below
    /// the horizon.
    pub direct_irradiance: Vec<f64>,
    /// The same on a horizontal surface: `direct_irradiance · max(cos θ_s, 0)`.
    pub direct_horizontal_irradiance: Vec<f64>,
}

#[derive(Clone, Debug, Serialize)]
pub struct IrradianceTiming {
    pub precompute: f64,
    pub integrate: f64,
}

/// The answer to an irradiance request.
#[derive(Clone, Debug, Serialize)]
pub struct IrradianceAnswer {
    pub units: Units,
    pub wavelengths_nm: Vec<f64>,
    /// What each column of the vectors below is.
    pub channels: Vec<String>,
    /// The order of `sh`'s rows.
    pub sh_order: Vec<&'static str>,
    /// Whether `sh` holds irradiance (Â_l applied) or radiance projections.
    pub convolved: bool,
    /// Nine rows (L00 … L22), one column per channel: the sky without the sun's disc.
    pub sh: Vec<Vec<f64>>,
    /// `∫_{upper hemisphere} L cos θ dω` of the sky without the sun's disc.
    pub sky_horizontal_irradiance: Vec<f64>,
    /// A bound on |sky_horizontal_irradiance − the convolved SH at the zenith|: what the
    /// bands l ≥ 3 left out of `sh` may add (docs/lighting.md).
    pub sh_truncation_bound: Vec<f64>,
    pub sun: SunLight,
    pub orders_computed: u32,
    pub converged: bool,
    pub orders: OrderReport,
    pub plan: Plan,
    pub timing_ms: IrradianceTiming,
}

/// Integrates the sky of a validated request from a LUT set built for its scene.
pub fn answer(req: &ValidIrradianceRequest, lut: &LutSet, precompute_ms: f64) -> IrradianceAnswer {
    let t0 = Instant::now();
    let scene = &req.scene;
    let conv = UnitConverter::new(&scene.atmosphere, scene.units);
    let integrals = sky_integrals(lut, scene);
    let sh = integrals
        .sh
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let k = if req.convolve {
                super::sh::COSINE_LOBE[super::sh::SH_BAND[i]]
            } else {
                1.0
            };
            c.iter().map(|v| k * v).collect()
        })
        .collect();
    let direct = sun_direct_irradiance(lut, scene);
    let s = scene.sun;
    let cos_s = s.y.max(0.0);
    let direct_horizontal: Vec<f64> = direct.iter().map(|e| e * cos_s).collect();
    let above = direct.iter().any(|&e| e > 0.0)
        || !crate::geometry::ray_hits_sphere(
            scene.observer_radius,
            s.y,
            scene.atmosphere.bottom_radius,
        );
    IrradianceAnswer {
        units: scene.units,
        wavelengths_nm: scene.atmosphere.wavelengths_nm.clone(),
        channels: channel_names(&scene.atmosphere, scene.units),
        sh_order: SH_NAMES.to_vec(),
        convolved: req.convolve,
        sh,
        sh_truncation_bound: integrals.truncation_bound(),
        sky_horizontal_irradiance: integrals.horizontal_irradiance,
        sun: SunLight {
            direction: s.to_array(),
            zenith_deg: s.y.clamp(-1.0, 1.0).acos().to_degrees(),
            azimuth_deg: s.x.atan2(-s.z).to_degrees().rem_euclid(360.0),
            above_horizon: above,
            direct_irradiance: conv.convert(&direct),
            direct_horizontal_irradiance: conv.convert(&direct_horizontal),
        },
        orders_computed: lut.orders.orders_computed,
        converged: lut.orders.converged,
        orders: lut.orders.clone(),
        plan: lut.plan.clone(),
        timing_ms: IrradianceTiming {
            precompute: precompute_ms,
            integrate: t0.elapsed().as_secs_f64() * 1e3,
        },
    }
}
