//! The rules an atmosphere must obey, each answered with the field it concerns.

use super::MAX_WAVELENGTHS;
use super::params::AtmosphereParams;
use super::spectrum::{MAX_WAVELENGTH_NM, MIN_WAVELENGTH_NM};
use std::fmt;

/// A rejected input: which field, and which rule it broke.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ValidationError {
    pub field: String,
    pub rule: String,
}

impl ValidationError {
    pub fn new(field: impl Into<String>, rule: impl Into<String>) -> Self {
        ValidationError {
            field: field.into(),
            rule: rule.into(),
        }
    }

    /// The same error with its field nested under `prefix` (`sun` + `zenith_deg` → `sun.zenith_deg`).
    pub fn within(mut self, prefix: &str) -> Self {
        self.field = format!("{prefix}.{}", self.field);
        self
    }
}

impl fmt::Display for ValidationError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.field, self.rule)
    }
}

impl std::error::Error for ValidationError {}

fn err<T>(field: impl Into<String>, rule: impl Into<String>) -> Result<T, ValidationError> {
    Err(ValidationError::new(field, rule))
}

fn finite(field: &str, v: f64) -> Result<(), ValidationError> {
    if v.is_finite() {
        Ok(())
    } else {
        err(field, "must be a finite number")
    }
}

/// Checks a per-wavelength array: its length and that every entry is finite and in `[lo, hi]`.
fn spectrum(field: &str, v: &[f64], n: usize, lo: f64, hi: f64) -> Result<(), ValidationError> {
    if v.len() != n {
        return err(
            field,
            format!("must have one value per wavelength ({n}), has {}", v.len()),
        );
    }
    for (i, &x) in v.iter().enumerate() {
        let f = format!("{field}[{i}]");
        finite(&f, x)?;
        if x < lo {
            return err(f, format!("must be ≥ {lo}, is {x}"));
        }
        if x > hi {
            return err(f, format!("must be ≤ {hi}, is {x}"));
        }
    }
    Ok(())
}

fn positive(field: &str, v: f64) -> Result<(), ValidationError> {
    finite(field, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        err(field, format!("must be > 0, is {v}"))
    }
}

/// Every rule of the atmosphere object, checked in field order.
pub fn validate(p: &AtmosphereParams) -> Result<(), ValidationError> {
    positive("bottom_radius_m", p.bottom_radius_m)?;
    positive("top_radius_m", p.top_radius_m)?;
    if p.top_radius_m <= p.bottom_radius_m {
        return err(
            "top_radius_m",
            format!(
                "must be greater than bottom_radius_m ({} ≤ {})",
                p.top_radius_m, p.bottom_radius_m
            ),
        );
    }
    if p.top_radius_m > 1e9 {
        return err("top_radius_m", "must be ≤ 1e9 m");
    }
    let n = p.wavelengths_nm.len();
    if n == 0 || n > MAX_WAVELENGTHS {
        return err(
            "wavelengths_nm",
            format!("must hold 1 to {MAX_WAVELENGTHS} wavelengths, holds {n}"),
        );
    }
    spectrum(
        "wavelengths_nm",
        &p.wavelengths_nm,
        n,
        MIN_WAVELENGTH_NM,
        MAX_WAVELENGTH_NM,
    )?;
    for (i, w) in p.wavelengths_nm.iter().enumerate() {
        if p.wavelengths_nm[..i].contains(w) {
            return err(
                format!("wavelengths_nm[{i}]"),
                format!("repeats the wavelength {w}"),
            );
        }
    }
    spectrum("solar_irradiance", &p.solar_irradiance, n, 0.0, 1e6)?;
    finite("sun_angular_radius_rad", p.sun_angular_radius_rad)?;
    if !(0.0..=0.2).contains(&p.sun_angular_radius_rad) {
        return err("sun_angular_radius_rad", "must be in [0, 0.2] rad");
    }
    spectrum("ground_albedo", &p.ground_albedo, n, 0.0, 1.0)?;
    // Coefficients: non-negative and below 1 m⁻¹ (an optical depth of 1 per metre).
    const MAX_COEFF: f64 = 1.0;
    if let Some(r) = &p.rayleigh {
        spectrum(
            "rayleigh.scattering_per_m",
            &r.scattering_per_m,
            n,
            0.0,
            MAX_COEFF,
        )?;
        positive("rayleigh.scale_height_m", r.scale_height_m)?;
    }
    if let Some(m) = &p.mie {
        spectrum(
            "mie.scattering_per_m",
            &m.scattering_per_m,
            n,
            0.0,
            MAX_COEFF,
        )?;
        spectrum(
            "mie.extinction_per_m",
            &m.extinction_per_m,
            n,
            0.0,
            MAX_COEFF,
        )?;
        for (i, (s, e)) in m
            .scattering_per_m
            .iter()
            .zip(&m.extinction_per_m)
            .enumerate()
        {
            if s > e {
                return err(
                    format!("mie.scattering_per_m[{i}]"),
                    format!("must be ≤ mie.extinction_per_m[{i}] ({s} > {e})"),
                );
            }
        }
        positive("mie.scale_height_m", m.scale_height_m)?;
        finite("mie.g", m.g)?;
        if !(m.g > -1.0 && m.g < 1.0) {
            return err(
                "mie.g",
                format!("must be in the open interval (−1, 1), is {}", m.g),
            );
        }
    }
    if let Some(o) = &p.ozone {
        spectrum(
            "ozone.absorption_per_m",
            &o.absorption_per_m,
            n,
            0.0,
            MAX_COEFF,
        )?;
        finite("ozone.peak_altitude_m", o.peak_altitude_m)?;
        positive("ozone.half_width_m", o.half_width_m)?;
    }
    Ok(())
}

/// The canonical form of valid parameters: `−0` folded into `0`, a medium whose coefficients
/// are all zero removed (it is the same atmosphere as one without it), and the Mie asymmetry
/// of a removed Mie medium forgotten with it.
pub fn canonicalise(p: &AtmosphereParams) -> AtmosphereParams {
    fn z(v: f64) -> f64 {
        if v == 0.0 { 0.0 } else { v }
    }
    fn zs(v: &[f64]) -> Vec<f64> {
        v.iter().map(|&x| z(x)).collect()
    }
    fn all_zero(v: &[f64]) -> bool {
        v.iter().all(|&x| x == 0.0)
    }
    let mut c = p.clone();
    c.bottom_radius_m = z(c.bottom_radius_m);
    c.top_radius_m = z(c.top_radius_m);
    c.wavelengths_nm = zs(&c.wavelengths_nm);
    c.solar_irradiance = zs(&c.solar_irradiance);
    c.sun_angular_radius_rad = z(c.sun_angular_radius_rad);
    c.ground_albedo = zs(&c.ground_albedo);
    c.rayleigh = c.rayleigh.take().and_then(|mut r| {
        r.scattering_per_m = zs(&r.scattering_per_m);
        (!all_zero(&r.scattering_per_m)).then_some(r)
    });
    c.mie = c.mie.take().and_then(|mut m| {
        m.scattering_per_m = zs(&m.scattering_per_m);
        m.extinction_per_m = zs(&m.extinction_per_m);
        m.g = z(m.g);
        (!all_zero(&m.extinction_per_m)).then_some(m)
    });
    c.ozone = c.ozone.take().and_then(|mut o| {
        o.absorption_per_m = zs(&o.absorption_per_m);
        o.peak_altitude_m = z(o.peak_altitude_m);
        (!all_zero(&o.absorption_per_m)).then_some(o)
    });
    c
}
