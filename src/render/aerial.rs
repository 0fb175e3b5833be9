//! The medium for ray tracers: its coefficients at any altitude, the light of segments between
//! the observer and a point (aerial perspective), and a froxel volume for one camera — the
//! same atmosphere as the sky dome, so a renderer's fog and its sky agree (docs/design.md §4).

use super::request::{
    Angles, KnownFields, NoUnknownFields, Scene, SceneRequest, Timing, channel_names,
    validate_atmosphere,
};
use super::units::{UnitConverter, Units};
use crate::atmosphere::{AtmosphereParams, AtmosphereSpec, CoefficientsAt, ValidationError};
use crate::lut::aerial::{SegmentLight, SegmentScratch};
use crate::lut::{LutSet, OrderReport, Plan};
use glam::{DVec3, Vec4};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Most segments one request may ask for.
pub const MAX_SEGMENTS: usize = 100_000;
/// Most altitudes one medium request may ask for.
pub const MAX_ALTITUDES: usize = 10_000;

/// `POST /v1/medium`: the atmosphere's coefficients at the given altitudes.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MediumDescriptionRequest {
    #[serde(default)]
    pub atmosphere: AtmosphereSpec,
    pub altitudes_m: Vec<f64>,
}

/// The phase functions of the medium, as a path tracer samples them.
#[derive(Clone, Debug, Serialize)]
pub struct Phase {
    /// `p_R(ν) = 3/(16π) (1 + ν²)`.
    pub rayleigh: &'static str,
    /// Cornette–Shanks, `p_M(ν) = 3/(8π) (1 − g²)/(2 + g²) (1 + ν²)/(1 + g² − 2gν)^{3/2}`.
    pub mie: &'static str,
    pub mie_g: f64,
}

/// One altitude of a medium answer: every coefficient per channel, m⁻¹.
#[derive(Clone, Debug, Serialize)]
pub struct MediumAt {
    pub altitude_m: f64,
    #[serde(flatten)]
    pub coefficients: CoefficientsAt,
}

/// The answer of `POST /v1/medium`.
#[derive(Clone, Debug, Serialize)]
pub struct MediumAnswer {
    pub wavelengths_nm: Vec<f64>,
    /// The planet: the ground sphere and the top of the atmosphere, centred at the origin of a
    /// frame whose observer at altitude h sits at (0, bottom_radius_m + h, 0).
    pub bottom_radius_m: f64,
    pub top_radius_m: f64,
    pub phase: Phase,
    /// The analytic form: base coefficients and density profiles as the atmosphere states them
    /// (`σ(h) = β · d(h)`), so that a renderer can evaluate the medium itself.
    pub atmosphere: AtmosphereParams,
    /// The coefficients at each altitude asked for (0 above the top of the atmosphere).
    pub altitudes: Vec<MediumAt>,
}

impl MediumDescriptionRequest {
    pub fn answer(&self) -> Result<MediumAnswer, ValidationError> {
        let a = validate_atmosphere(&self.atmosphere)?;
        if self.altitudes_m.is_empty() || self.altitudes_m.len() > MAX_ALTITUDES {
            return Err(ValidationError::new(
                "altitudes_m",
                format!(
                    "must hold 1 to {MAX_ALTITUDES} altitudes, holds {}",
                    self.altitudes_m.len()
                ),
            ));
        }
        let top = a.top_radius - a.bottom_radius;
        let altitudes = self
            .altitudes_m
            .iter()
            .enumerate()
            .map(|(i, &h)| {
                if !(h.is_finite() && h >= 0.0) {
                    return Err(ValidationError::new(
                        format!("altitudes_m[{i}]"),
                        format!("must be a finite number ≥ 0 (m above the ground), is {h}"),
                    ));
                }
                let mut coefficients = a.coefficients_at(h);
                // The medium ends at the top of the atmosphere.
                if h > top {
                    for v in [
                        &mut coefficients.rayleigh_scattering,
                        &mut coefficients.mie_scattering,
                        &mut coefficients.mie_absorption,
                        &mut coefficients.ozone_absorption,
                        &mut coefficients.absorption,
                        &mut coefficients.extinction,
                    ] {
                        v.iter_mut().for_each(|x| *x = 0.0);
                    }
                }
                Ok(MediumAt {
                    altitude_m: h,
                    coefficients,
                })
            })
            .collect::<Result<_, _>>()?;
        Ok(MediumAnswer {
            wavelengths_nm: a.wavelengths_nm.clone(),
            bottom_radius_m: a.bottom_radius,
            top_radius_m: a.top_radius,
            phase: Phase {
                rayleigh: "3/(16π) (1 + ν²)",
                mie: "cornette-shanks: 3/(8π) (1 − g²)/(2 + g²) (1 + ν²)/(1 + g² − 2gν)^(3/2)",
                mie_g: a.mie_g,
            },
            atmosphere: a.params().clone(),
            altitudes,
        })
    }
}

/// One segment: a view direction and a length, m.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SegmentView {
    pub zenith_deg: f64,
    #[serde(default)]
    pub azimuth_deg: f64,
    pub distance_m: f64,
}

/// `POST /v1/segments`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SegmentsRequest {
    #[serde(flatten)]
    pub scene: SceneRequest,
    pub segments: Vec<SegmentView>,
    /// Units of the in-scattered light (transmittances are per wavelength either way).
    #[serde(default)]
    pub units: Units,
    #[serde(flatten, skip_serializing)]
    pub unknown: NoUnknownFields<SegmentsRequest>,
}

impl KnownFields for SegmentsRequest {
    const FIELDS: &'static [&'static str] = &[
        "atmosphere",
        "observer",
        "sun",
        "segments",
        "units",
        "quality",
        "max_orders",
        "tolerance",
    ];
}

/// A validated segments request.
#[derive(Clone, Debug)]
pub struct ValidSegments {
    pub scene: Scene,
    /// Direction and length of each segment.
    pub segments: Vec<(DVec3, f64)>,
}

impl SegmentsRequest {
    pub fn validate(&self) -> Result<ValidSegments, ValidationError> {
        let scene = self.scene.validate(self.units, false)?;
        if self.segments.is_empty() || self.segments.len() > MAX_SEGMENTS {
            return Err(ValidationError::new(
                "segments",
                format!(
                    "must hold 1 to {MAX_SEGMENTS} segments, holds {}",
                    self.segments.len()
                ),
            ));
        }
        let segments = self
            .segments
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let field = format!("segments[{i}]");
                let d = Angles {
                    zenith_deg: s.zenith_deg,
                    azimuth_deg: s.azimuth_deg,
                }
                .direction(&field)?;
                if !(s.distance_m.is_finite() && s.distance_m >= 0.0) {
                    return Err(ValidationError::new(
                        format!("{field}.distance_m"),
                        format!("must be a finite number ≥ 0, is {}", s.distance_m),
                    ));
                }
                Ok((d, s.distance_m))
            })
            .collect::<Result<_, _>>()?;
        Ok(ValidSegments { scene, segments })
    }
}

/// The light of one segment.
#[derive(Clone, Debug, Serialize)]
pub struct SegmentAnswer {
    /// `T(x→y)` per wavelength.
    pub transmittance: Vec<f64>,
    /// Light scattered into the view between the observer and the end point, every order:
    /// per wavelength (`radiance`) or linear sRGB (`luminance`).
    pub inscatter: Vec<f64>,
    /// `T(y→sun)` times the visible fraction of the sun's disc at the end point, per
    /// wavelength: the sunlight that reaches an object there is this times the solar
    /// irradiance.
    pub sun_transmittance: Vec<f64>,
    /// Fraction of the sun's disc above the horizon at the end point (0 in the planet's
    /// shadow).
    pub sun_visible: f64,
    /// Length of the segment used, m: less than asked where the view meets the ground first.
    pub distance_m: f64,
    pub end_altitude_m: f64,
    pub end_on_ground: bool,
}

/// The answer of `POST /v1/segments`.
#[derive(Clone, Debug, Serialize)]
pub struct SegmentsAnswer {
    pub segments: Vec<SegmentAnswer>,
    pub units: Units,
    pub wavelengths_nm: Vec<f64>,
    /// What each column of `inscatter` is.
    pub channels: Vec<String>,
    pub orders: OrderReport,
    pub plan: Plan,
    pub timing_ms: Timing,
}

/// The first `n` channels of one quantity of a segment's groups, as f64 (what
/// [`super::spread`] makes, without a vector per call).
pub fn lanes(
    out: &[SegmentLight],
    n: usize,
    f: fn(&SegmentLight) -> Vec4,
) -> impl Iterator<Item = f64> + '_ {
    out.iter()
        .flat_map(move |s| f(s).to_array())
        .take(n)
        .map(f64::from)
}

/// Fewest segments per parallel task: a few hundred keep both cores busy without a task per
/// segment.
const CHUNK: usize = 256;

/// Answers a validated segments request from a set built for its scene.
pub fn segments_answer(req: &ValidSegments, lut: &LutSet, precompute_ms: f64) -> SegmentsAnswer {
    let t0 = Instant::now();
    let scene = &req.scene;
    let conv = UnitConverter::new(&scene.atmosphere, scene.units);
    let n = scene.atmosphere.channels();
    let rb = scene.atmosphere.bottom_radius;
    // An indexed map: rayon writes each answer in its place, with no per-chunk vectors to
    // join; the scratch space is made once per task rayon splits the list into.
    let segments = req
        .segments
        .par_iter()
        .with_min_len(CHUNK)
        .map_init(
            || {
                (
                    SegmentScratch::default(),
                    vec![SegmentLight::default(); lut.groups.len()],
                    Vec::with_capacity(n),
                )
            },
            |(scratch, out, spectral), &(view, distance)| {
                let end = lut.segment(
                    scene.observer_radius,
                    (view, scene.sun),
                    distance,
                    scratch,
                    out,
                );
                spectral.clear();
                spectral.extend(lanes(out, n, |s| s.inscatter));
                SegmentAnswer {
                    transmittance: lanes(out, n, |s| s.transmittance).collect(),
                    inscatter: conv.convert(spectral),
                    sun_transmittance: lanes(out, n, |s| s.sun_transmittance).collect(),
                    sun_visible: end.sun_visible,
                    distance_m: end.distance,
                    end_altitude_m: end.radius - rb,
                    end_on_ground: end.on_ground,
                }
            },
        )
        .collect();
    SegmentsAnswer {
        segments,
        units: scene.units,
        wavelengths_nm: scene.atmosphere.wavelengths_nm.clone(),
        channels: channel_names(&scene.atmosphere, scene.units),
        orders: lut.orders.clone(),
        plan: lut.plan.clone(),
        timing_ms: Timing {
            precompute: precompute_ms,
            query: t0.elapsed().as_secs_f64() * 1e3,
            stages: Some(lut.timing_ms.clone()),
        },
    }
}
