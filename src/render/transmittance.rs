//! Transmittance along a view: `T = exp(−Σ_k σ_k · N_k)` with `N_k` the column density of
//! medium k between the observer and the end of the ray (the ground, the top of the
//! atmosphere, or a distance the caller names). The same medium the sky is built from, for a
//! ray tracer's fog: a transmittance-only question needs only the transmittance table
//! (`lut::Domain::Transmittance`).

use super::request::{
    Angles, KnownFields, MediumRequest, NoUnknownFields, channel_names, validate_altitude,
    validate_atmosphere, validate_views,
};
use super::spread;
use super::units::Units;
use crate::atmosphere::{Atmosphere, ValidationError};
use crate::geometry::{
    distance_to_inner_sphere, distance_to_outer_sphere, entry_into_sphere, ray_hits_sphere,
};
use crate::lut::medium::transmittance_of;
use crate::lut::{LutOptions, LutSet, Plan};
use glam::{DVec3, Vec4};
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use std::time::Instant;

/// Transmittance per channel group from radius `r` along `view` (observer frame, +Y up) to
/// the end of the ray, or over its first `distance` metres when given.
pub fn transmittance_groups(lut: &LutSet, r: f64, view: DVec3, distance: Option<f64>) -> Vec<Vec4> {
    let shell = &lut.shell;
    let (rb, rt) = (shell.bottom_radius, shell.top_radius);
    let mut r = r.max(rb);
    let mut mu = view.y.clamp(-1.0, 1.0);
    let mut left = distance.unwrap_or(f64::INFINITY);
    let clear = vec![Vec4::ONE; lut.groups.len()];
    // From space: nothing is in the way until the ray enters the atmosphere.
    if r > rt {
        let Some((d, mu_entry)) = entry_into_sphere(r, mu, rt) else {
            return clear;
        };
        left -= d;
        if left <= 0.0 {
            return clear;
        }
        mu = mu_entry;
        r = rt;
    }
    // Decided once, from the exact ray, and passed down.
    let ground = ray_hits_sphere(r, mu, rb);
    let end = if ground {
        distance_to_inner_sphere(r, mu, rb)
    } else {
        distance_to_outer_sphere(r, mu, rt)
    };
    let columns = lut.columns.between(r, mu, left.min(end), ground);
    lut.groups
        .iter()
        .map(|g| transmittance_of(g.coefficients.optical_depth(columns)))
        .collect()
}

/// Transmittance per channel (length = the atmosphere's wavelength count).
pub fn transmittance(lut: &LutSet, r: f64, view: DVec3, distance: Option<f64>) -> Vec<f64> {
    spread(
        &transmittance_groups(lut, r, view, distance),
        lut.atmosphere.channels(),
    )
}

/// `POST /v1/transmittance`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TransmittanceRequest {
    #[serde(flatten)]
    pub medium: MediumRequest,
    pub views: Vec<Angles>,
    /// Length of each view's segment, m; absent: to the ground or out of the atmosphere.
    #[serde(default)]
    pub distance_m: Option<f64>,
    #[serde(flatten, skip_serializing)]
    pub unknown: NoUnknownFields<TransmittanceRequest>,
}

impl KnownFields for TransmittanceRequest {
    const FIELDS: &'static [&'static str] =
        &["atmosphere", "observer", "views", "distance_m", "quality"];
}

/// A validated transmittance request.
#[derive(Clone, Debug)]
pub struct ValidTransmittanceRequest {
    pub atmosphere: Arc<Atmosphere>,
    pub observer_radius: f64,
    pub views: Vec<DVec3>,
    pub distance_m: Option<f64>,
    pub options: LutOptions,
}

impl TransmittanceRequest {
    pub fn validate(&self) -> Result<ValidTransmittanceRequest, ValidationError> {
        let atmosphere = validate_atmosphere(&self.medium.atmosphere)?;
        let h = validate_altitude(self.medium.observer.altitude_m, &atmosphere)?;
        let views = validate_views(&self.views)?;
        if let Some(d) = self.distance_m
            && !(d.is_finite() && d > 0.0)
        {
            return Err(ValidationError::new(
                "distance_m",
                format!("must be a finite distance > 0, is {d}"),
            ));
        }
        Ok(ValidTransmittanceRequest {
            observer_radius: atmosphere.bottom_radius + h,
            atmosphere: Arc::new(atmosphere),
            views,
            distance_m: self.distance_m,
            options: LutOptions {
                quality: self.medium.quality,
                ..Default::default()
            },
        })
    }
}

/// The answer to a transmittance request.
#[derive(Clone, Debug, Serialize)]
pub struct TransmittanceAnswer {
    /// One row per view, per wavelength: the fraction of light that crosses the segment.
    pub transmittance: Vec<Vec<f64>>,
    pub wavelengths_nm: Vec<f64>,
    pub channels: Vec<String>,
    pub plan: Plan,
    pub timing_ms: TransmittanceTiming,
}

#[derive(Clone, Debug, Serialize)]
pub struct TransmittanceTiming {
    pub precompute: f64,
    pub query: f64,
}

/// Answers a validated request from a set that holds its transmittance table.
pub fn answer(
    req: &ValidTransmittanceRequest,
    lut: &LutSet,
    precompute_ms: f64,
) -> TransmittanceAnswer {
    let t0 = Instant::now();
    let transmittance = req
        .views
        .iter()
        .map(|v| transmittance(lut, req.observer_radius, *v, req.distance_m))
        .collect();
    let a = &lut.atmosphere;
    TransmittanceAnswer {
        transmittance,
        wavelengths_nm: a.wavelengths_nm.clone(),
        channels: channel_names(a, Units::Radiance),
        plan: lut.plan.clone(),
        timing_ms: TransmittanceTiming {
            precompute: precompute_ms,
            query: t0.elapsed().as_secs_f64() * 1e3,
        },
    }
}
