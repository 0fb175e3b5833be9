//! The radiance request and answer: one type for the CLI and the HTTP API.

use super::fields::traced;
pub use super::fields::{KnownFields, NoUnknownFields};
use super::units::{UnitConverter, Units};
use super::{RadianceParts, radiance_groups, spread};
use crate::atmosphere::{Atmosphere, AtmosphereSpec, ValidationError};
use crate::geometry::direction_from_angles;
use crate::lut::{LutOptions, LutSet, OrderReport, Plan, Quality, StageTimings};
use glam::{DVec3, Vec4};
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use std::time::Instant;

/// Most views one radiance request may ask for.
pub const MAX_VIEWS: usize = 1 << 20;

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Observer {
    /// Height above the ground sphere, m (may be above the top of the atmosphere).
    #[serde(default)]
    pub altitude_m: f64,
}

/// A direction as (zenith θ, azimuth φ clockwise from north), degrees.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Angles {
    pub zenith_deg: f64,
    #[serde(default)]
    pub azimuth_deg: f64,
}

impl Angles {
    /// Checks the angles and turns them into a unit vector in the observer frame.
    pub fn direction(&self, field: &str) -> Result<DVec3, ValidationError> {
        if !self.zenith_deg.is_finite() {
            return Err(ValidationError::new(
                format!("{field}.zenith_deg"),
                "must be a finite number",
            ));
        }
        if !(0.0..=180.0).contains(&self.zenith_deg) {
            return Err(ValidationError::new(
                format!("{field}.zenith_deg"),
                format!("must be in [0, 180], is {}", self.zenith_deg),
            ));
        }
        if !self.azimuth_deg.is_finite() {
            return Err(ValidationError::new(
                format!("{field}.azimuth_deg"),
                "must be a finite number",
            ));
        }
        let d = direction_from_angles(self.zenith_deg.to_radians(), self.azimuth_deg.to_radians());
        Ok(DVec3::from_array(d).normalize())
    }
}

/// Where the sun is: angles, or a place and a time (the geometric position of NREL's SPA,
/// `crate::sun`). A sun below the horizon is a twilight or night sky, not an error.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum SunSpec {
    Angles(Angles),
    Place(crate::sun::SunPlace),
}

/// Reads an optional sun, as angles or as a place and a time (for
/// `#[serde(default, deserialize_with = "optional_sun")]`); errors name `sun.…`.
pub fn optional_sun<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<SunSpec>, D::Error> {
    traced::sun(d).map(Some)
}

impl From<Angles> for SunSpec {
    fn from(a: Angles) -> SunSpec {
        SunSpec::Angles(a)
    }
}

impl SunSpec {
    /// The sun's direction in the observer frame; errors name `field.…`.
    pub fn direction(&self, field: &str) -> Result<DVec3, ValidationError> {
        self.angles(field)?.direction(field)
    }

    /// The sun's (geometric) angles.
    pub fn angles(&self, field: &str) -> Result<Angles, ValidationError> {
        match self {
            SunSpec::Angles(a) => Ok(*a),
            SunSpec::Place(p) => {
                let g = p
                    .position(field, crate::sun::SolarConditions::default())?
                    .geometric;
                Ok(Angles {
                    zenith_deg: g.zenith_deg,
                    azimuth_deg: g.azimuth_deg,
                })
            }
        }
    }
}

/// The medium part every request shares: which atmosphere, where the observer is, and the
/// quality of the tables. Flattened into [`SceneRequest`] and the transmittance request.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MediumRequest {
    #[serde(default, deserialize_with = "traced::atmosphere")]
    pub atmosphere: AtmosphereSpec,
    #[serde(default, deserialize_with = "traced::observer")]
    pub observer: Observer,
    #[serde(default, deserialize_with = "traced::quality")]
    pub quality: Quality,
}

/// The scene part every scene request shares: the medium, the sun and how the orders of
/// scattering are summed. Flattened (`#[serde(flatten)]`) into the radiance and the
/// environment-map requests, so the fields sit at the top level of their JSON bodies.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneRequest {
    #[serde(flatten)]
    pub medium: MediumRequest,
    #[serde(deserialize_with = "traced::sun")]
    pub sun: SunSpec,
    /// Cap on scattering orders; 1 = single scattering. Absent: converge to the tolerance.
    #[serde(default, deserialize_with = "traced::max_orders")]
    pub max_orders: Option<u32>,
    /// Relative tolerance of the order loop (default 1e-3).
    #[serde(default, deserialize_with = "traced::tolerance")]
    pub tolerance: Option<f64>,
}

impl SceneRequest {
    /// The request for `atmosphere` seen from the ground under `sun`, other fields at their
    /// defaults.
    pub fn new(atmosphere: AtmosphereSpec, sun: Angles) -> SceneRequest {
        SceneRequest {
            medium: MediumRequest {
                atmosphere,
                ..Default::default()
            },
            sun: sun.into(),
            max_orders: None,
            tolerance: None,
        }
    }

    /// What the sky is, for a file name: the preset (or `custom`), the sun's zenith and
    /// azimuth in degrees (to 0.1°) and the observer's altitude: `earth_sun60_az90_0m`.
    pub fn file_stem(&self, scene: &Scene) -> String {
        let name = match &self.medium.atmosphere {
            AtmosphereSpec::Preset { preset } => preset
                .chars()
                .map(|c| {
                    if c.is_ascii_alphanumeric() || c == '-' {
                        c
                    } else {
                        '_'
                    }
                })
                .collect(),
            _ => "custom".to_string(),
        };
        let s = scene.sun;
        let zenith = s.y.clamp(-1.0, 1.0).acos().to_degrees();
        let azimuth = s.x.atan2(-s.z).to_degrees().rem_euclid(360.0);
        let tenth = |v: f64| {
            let v = (v * 10.0).round() / 10.0;
            if v == 0.0 { 0.0 } else { v }
        };
        let altitude = (scene.observer_radius - scene.atmosphere.bottom_radius).round() + 0.0;
        format!(
            "{name}_sun{}_az{}_{}m",
            tenth(zenith),
            tenth(azimuth) % 360.0,
            altitude
        )
    }

    /// Validates the scene with the output options its request adds.
    pub fn validate(&self, units: Units, sun_disc: bool) -> Result<Scene, ValidationError> {
        let atmosphere = validate_atmosphere(&self.medium.atmosphere)?;
        let h = validate_altitude(self.medium.observer.altitude_m, &atmosphere)?;
        let sun = self.sun.direction("sun")?;
        if let Some(n) = self.max_orders
            && !(1..=256).contains(&n)
        {
            return Err(ValidationError::new(
                "max_orders",
                format!("must be in [1, 256], is {n}"),
            ));
        }
        let tolerance = self.tolerance.unwrap_or(crate::lut::DEFAULT_TOLERANCE);
        if !(tolerance.is_finite() && tolerance > 0.0 && tolerance < 1.0) {
            return Err(ValidationError::new("tolerance", "must be in (0, 1)"));
        }
        if units == Units::Luminance && atmosphere.channels() < 3 {
            return Err(ValidationError::new(
                "units",
                "luminance needs at least 3 wavelengths to estimate colour",
            ));
        }
        Ok(Scene {
            observer_radius: atmosphere.bottom_radius + h,
            atmosphere: Arc::new(atmosphere),
            sun,
            options: LutOptions {
                quality: self.medium.quality,
                tolerance,
                max_orders: self.max_orders,
            },
            units,
            sun_disc,
        })
    }
}

/// `POST /v1/radiance` and `skyserve radiance`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RadianceRequest {
    #[serde(flatten)]
    pub scene: SceneRequest,
    pub views: Vec<Angles>,
    #[serde(default)]
    pub units: Units,
    #[serde(default)]
    pub include_sun_disc: bool,
    #[serde(flatten, skip_serializing)]
    pub unknown: NoUnknownFields<RadianceRequest>,
}

impl KnownFields for RadianceRequest {
    const FIELDS: &'static [&'static str] = &[
        "atmosphere",
        "observer",
        "sun",
        "views",
        "units",
        "quality",
        "max_orders",
        "tolerance",
        "include_sun_disc",
    ];
}

/// The scene part of a request, validated: where the observer is, where the sun is, which
/// atmosphere and which LUT options.
#[derive(Clone, Debug)]
pub struct Scene {
    pub atmosphere: Arc<Atmosphere>,
    /// Distance of the observer from the planet's centre, m.
    pub observer_radius: f64,
    pub sun: DVec3,
    pub options: LutOptions,
    pub units: Units,
    pub sun_disc: bool,
}

impl Scene {
    /// The LUT domain this scene needs for every view (a map): its own observer and sun.
    pub fn domain(&self) -> crate::lut::Domain {
        self.domain_for(true)
    }

    /// The domain for views of which some reach the ground (`ground_views`) or none do.
    pub fn domain_for(&self, ground_views: bool) -> crate::lut::Domain {
        crate::lut::Domain::Scene {
            observer_radius: self.observer_radius,
            mu_s: self.sun.y,
            ground_views,
        }
    }
}

/// Builds the atmosphere of a request; errors name their field under `atmosphere`.
pub fn validate_atmosphere(spec: &AtmosphereSpec) -> Result<Atmosphere, ValidationError> {
    Atmosphere::from_spec(spec).map_err(|e| {
        if e.field.starts_with("atmosphere") {
            e
        } else {
            e.within("atmosphere")
        }
    })
}

/// Checks a request's view directions: 1 to [`MAX_VIEWS`] of them, each valid
/// (errors name `views[i]`).
pub fn validate_views(views: &[Angles]) -> Result<Vec<DVec3>, ValidationError> {
    if views.is_empty() || views.len() > MAX_VIEWS {
        return Err(ValidationError::new(
            "views",
            format!(
                "must hold 1 to {MAX_VIEWS} directions, holds {}",
                views.len()
            ),
        ));
    }
    views
        .iter()
        .enumerate()
        .map(|(i, v)| v.direction(&format!("views[{i}]")))
        .collect()
}

/// Checks an observer altitude (m above the ground sphere) against the atmosphere.
pub fn validate_altitude(h: f64, atmosphere: &Atmosphere) -> Result<f64, ValidationError> {
    if !h.is_finite() {
        return Err(ValidationError::new(
            "observer.altitude_m",
            "must be a finite number",
        ));
    }
    let max_alt = 100.0 * atmosphere.top_radius;
    if !(0.0..=max_alt).contains(&h) {
        return Err(ValidationError::new(
            "observer.altitude_m",
            format!("must be in [0, {max_alt}] (0 is the ground; up to 100 top radii), is {h}"),
        ));
    }
    Ok(h)
}

/// A validated radiance request.
#[derive(Clone, Debug)]
pub struct ValidRadianceRequest {
    pub scene: Scene,
    pub views: Vec<DVec3>,
}

impl ValidRadianceRequest {
    /// The scene's domain, without the ground views when none of its views reaches the
    /// ground (decided from the exact rays, as the render decides them).
    pub fn domain(&self) -> crate::lut::Domain {
        let s = &self.scene;
        let rb = s.atmosphere.bottom_radius;
        let ground = self
            .views
            .iter()
            .any(|v| crate::geometry::ray_hits_sphere(s.observer_radius, v.y, rb));
        s.domain_for(ground)
    }
}

impl RadianceRequest {
    pub fn validate(&self) -> Result<ValidRadianceRequest, ValidationError> {
        let scene = self.scene.validate(self.units, self.include_sun_disc)?;
        let views = validate_views(&self.views)?;
        Ok(ValidRadianceRequest { scene, views })
    }
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Timing {
    pub precompute: f64,
    pub query: f64,
    /// Where the precompute went, by stage (of the LUT set's own build, even if cached).
    #[serde(default)]
    pub stages: Option<StageTimings>,
}

/// The answer to a radiance request.
#[derive(Clone, Debug, Serialize)]
pub struct RadianceAnswer {
    /// One row per view: per wavelength (`radiance` units) or linear sRGB (`luminance`).
    pub radiance: Vec<Vec<f64>>,
    pub units: Units,
    pub wavelengths_nm: Vec<f64>,
    /// What each column of `radiance` is: wavelengths ("680nm") or "r", "g", "b".
    pub channels: Vec<String>,
    pub orders_computed: u32,
    pub converged: bool,
    pub orders: OrderReport,
    pub plan: Plan,
    pub timing_ms: Timing,
}

/// The column names of an answer in `units`.
pub fn channel_names(a: &Atmosphere, units: Units) -> Vec<String> {
    match units {
        Units::Radiance => a.wavelengths_nm.iter().map(|w| format!("{w}nm")).collect(),
        Units::Luminance => vec!["r".into(), "g".into(), "b".into()],
    }
}

/// Answers a validated request from a LUT set built for its scene.
pub fn answer(req: &ValidRadianceRequest, lut: &LutSet, precompute_ms: f64) -> RadianceAnswer {
    let t0 = Instant::now();
    let scene = &req.scene;
    let conv = UnitConverter::new(&scene.atmosphere, scene.units);
    let parts = RadianceParts {
        sun_disc: scene.sun_disc,
    };
    let n = scene.atmosphere.channels();
    let mut groups = vec![Vec4::ZERO; lut.groups.len()];
    let radiance = req
        .views
        .iter()
        .map(|&v| {
            radiance_groups(lut, scene.observer_radius, v, scene.sun, parts, &mut groups);
            conv.convert(&spread(&groups, n))
        })
        .collect();
    RadianceAnswer {
        radiance,
        units: scene.units,
        wavelengths_nm: scene.atmosphere.wavelengths_nm.clone(),
        channels: channel_names(&scene.atmosphere, scene.units),
        orders_computed: lut.orders.orders_computed,
        converged: lut.orders.converged,
        orders: lut.orders.clone(),
        plan: lut.plan.clone(),
        timing_ms: Timing {
            precompute: precompute_ms,
            query: t0.elapsed().as_secs_f64() * 1e3,
            stages: Some(lut.timing_ms.clone()),
        },
    }
}
