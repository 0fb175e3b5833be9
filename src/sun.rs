//! The sun's position from a time and a place: NREL's Solar Position Algorithm (Reda &
//! Andreas, "Solar position algorithm for solar radiation applications", Solar Energy 76
//! (2004) 577–589; NREL/TP-560-34302), ±0.0003° over the years −2000 … 6000, through the
//! `solar-positioning` crate.
//!
//! Two positions are answered: the **geometric** (topocentric, no refraction) one, which is
//! where the light comes from in the sky model — the model's atmosphere bends no ray — and the
//! **apparent** one, lifted by the standard refraction of SPA's eq. 42 (Bennett's formula scaled
//! by pressure and temperature), which is where a camera sees the disc. Angles follow the design
//! frame: zenith from +Y, azimuth clockwise from north (−Z), so they go into a scene as they are.

use crate::atmosphere::ValidationError;
use chrono::{DateTime, FixedOffset};
use serde::{Deserialize, Serialize};
use solar_positioning::{Location, RefractionCorrection, SolarPositions, delta_t};

/// Standard air at sea level for the refraction of the apparent position: 1013.25 mbar, 15 °C.
pub const STANDARD_PRESSURE_MBAR: f64 = 1013.25;
pub const STANDARD_TEMPERATURE_C: f64 = 15.0;

/// Where and when the sun is seen from: a request's `"sun": {"latitude_deg", ...}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SunPlace {
    /// Geodetic latitude, degrees north, in [−90, 90].
    pub latitude_deg: f64,
    /// Longitude, degrees east of Greenwich, in [−180, 180].
    pub longitude_deg: f64,
    /// RFC 3339 with its offset (`2003-10-17T12:30:30-07:00`, `…Z`).
    pub time: String,
    /// Height of the place above sea level, m (the topocentric parallax; default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub elevation_m: Option<f64>,
}

/// The air the apparent position is refracted through, and ΔT = TT − UT1.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolarConditions {
    pub pressure_mbar: f64,
    pub temperature_c: f64,
    /// Absent: estimated from the date (Espenak & Meeus polynomials).
    pub delta_t_s: Option<f64>,
}

impl Default for SolarConditions {
    fn default() -> Self {
        SolarConditions {
            pressure_mbar: STANDARD_PRESSURE_MBAR,
            temperature_c: STANDARD_TEMPERATURE_C,
            delta_t_s: None,
        }
    }
}

/// A direction of the sun as (zenith, azimuth clockwise from north), degrees.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SunAngles {
    pub zenith_deg: f64,
    pub azimuth_deg: f64,
    /// 90° − zenith: negative below the horizon.
    pub elevation_deg: f64,
}

/// The sun's position at one place and time.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SunPosition {
    /// Without refraction: the direction the sky model is lit from.
    pub geometric: SunAngles,
    /// With the standard refraction of the given air: where the disc is seen.
    pub apparent: SunAngles,
    /// ΔT used, s.
    pub delta_t_s: f64,
}

fn angles(p: solar_positioning::SolarPosition) -> SunAngles {
    SunAngles {
        zenith_deg: p.zenith_angle(),
        azimuth_deg: p.azimuth(),
        elevation_deg: p.elevation_angle(),
    }
}

/// `prefix.name`, or `name` alone at the top level.
fn field(prefix: &str, name: &str) -> String {
    if prefix.is_empty() {
        name.to_string()
    } else {
        format!("{prefix}.{name}")
    }
}

fn in_range(prefix: &str, name: &str, v: f64, lo: f64, hi: f64) -> Result<(), ValidationError> {
    if !v.is_finite() {
        return Err(ValidationError::new(
            field(prefix, name),
            "must be a finite number",
        ));
    }
    if !(lo..=hi).contains(&v) {
        return Err(ValidationError::new(
            field(prefix, name),
            format!("must be in [{lo}, {hi}], is {v}"),
        ));
    }
    Ok(())
}

/// Parses an RFC 3339 time; the offset is required (a time without one names no instant).
pub fn parse_time(prefix: &str, s: &str) -> Result<DateTime<FixedOffset>, ValidationError> {
    DateTime::parse_from_rfc3339(s.trim()).map_err(|e| {
        ValidationError::new(
            field(prefix, "time"),
            format!(
                "must be an RFC 3339 time with its offset (2003-10-17T12:30:30-07:00), is \"{s}\" ({e})"
            ),
        )
    })
}

impl SunPlace {
    /// The sun's geometric and apparent positions; errors name `prefix.field`.
    pub fn position(
        &self,
        prefix: &str,
        conditions: SolarConditions,
    ) -> Result<SunPosition, ValidationError> {
        in_range(prefix, "latitude_deg", self.latitude_deg, -90.0, 90.0)?;
        in_range(prefix, "longitude_deg", self.longitude_deg, -180.0, 180.0)?;
        let elevation = self.elevation_m.unwrap_or(0.0);
        // From the Dead Sea shore to above every mountain.
        in_range(prefix, "elevation_m", elevation, -500.0, 10_000.0)?;
        in_range(
            prefix,
            "pressure_mbar",
            conditions.pressure_mbar,
            1.0,
            2000.0,
        )?;
        in_range(
            prefix,
            "temperature_c",
            conditions.temperature_c,
            -100.0,
            100.0,
        )?;
        let time = parse_time(prefix, &self.time)?;
        let out_of_range = |e: solar_positioning::Error| {
            ValidationError::new(
                field(prefix, "time"),
                format!("is outside what SPA covers (years −2000 to 6000): {e}"),
            )
        };
        let dt = match conditions.delta_t_s {
            Some(dt) => {
                in_range(prefix, "delta_t_s", dt, -10_000.0, 100_000.0)?;
                dt
            }
            None => delta_t::estimate_from_date_like(&time).map_err(out_of_range)?,
        };
        let location = Location {
            latitude: self.latitude_deg,
            longitude: self.longitude_deg,
        };
        let prepared = SolarPositions::new()
            .for_time(&time, dt)
            .map_err(out_of_range)?;
        let refraction =
            RefractionCorrection::new(conditions.pressure_mbar, conditions.temperature_c)
                .map_err(|e| ValidationError::new(field(prefix, "pressure_mbar"), e.to_string()))?;
        let internal = |e: solar_positioning::Error| {
            ValidationError::new(field(prefix, "time"), format!("no solar position: {e}"))
        };
        let geometric = prepared.at(location, elevation, None).map_err(internal)?;
        let apparent = prepared
            .at(location, elevation, Some(refraction))
            .map_err(internal)?;
        Ok(SunPosition {
            geometric: angles(geometric),
            apparent: angles(apparent),
            delta_t_s: dt,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The example of the SPA report (NREL/TP-560-34302, Table A5.1 inputs and results).
    #[test]
    fn the_spa_reports_example() {
        let place = SunPlace {
            latitude_deg: 39.742476,
            longitude_deg: -105.1786,
            time: "2003-10-17T12:30:30-07:00".into(),
            elevation_m: Some(1830.14),
        };
        let c = SolarConditions {
            pressure_mbar: 820.0,
            temperature_c: 11.0,
            delta_t_s: Some(67.0),
        };
        let p = place.position("sun", c).unwrap();
        assert!((p.apparent.zenith_deg - 50.11162).abs() < 1e-4, "{p:?}");
        assert!((p.apparent.azimuth_deg - 194.34024).abs() < 1e-4, "{p:?}");
        // Refraction lifts the sun: the geometric zenith is larger, by ~1 arcminute at 50°.
        let lift = p.geometric.zenith_deg - p.apparent.zenith_deg;
        assert!((0.005..0.03).contains(&lift), "{lift}");
    }
}
