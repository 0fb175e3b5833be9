//! Output units: spectral radiance at the channel wavelengths, or luminance as linear sRGB.

use crate::atmosphere::Atmosphere;
use crate::atmosphere::spectrum::srgb_luminance_weights;
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Units {
    /// W·m⁻²·sr⁻¹·nm⁻¹ at each of the atmosphere's wavelengths.
    #[default]
    Radiance,
    /// Linear sRGB (Rec. 709 primaries) with Y in cd/m².
    Luminance,
}

impl Units {
    pub fn name(self) -> &'static str {
        match self {
            Units::Radiance => "radiance",
            Units::Luminance => "luminance",
        }
    }

    pub fn parse(s: &str) -> Option<Units> {
        [Units::Radiance, Units::Luminance]
            .into_iter()
            .find(|u| u.name() == s)
    }
}

/// Turns per-channel spectral radiance into the requested units.
#[derive(Clone, Debug)]
pub struct UnitConverter {
    units: Units,
    weights: Vec<[f64; 3]>,
}

impl UnitConverter {
    pub fn new(a: &Atmosphere, units: Units) -> UnitConverter {
        UnitConverter {
            units,
            weights: match units {
                Units::Radiance => Vec::new(),
                Units::Luminance => srgb_luminance_weights(&a.wavelengths_nm),
            },
        }
    }

    pub fn units(&self) -> Units {
        self.units
    }

    /// Converts one spectral sample (one value per wavelength).
    pub fn convert(&self, spectral: &[f64]) -> Vec<f64> {
        match self.units {
            Units::Radiance => spectral.to_vec(),
            Units::Luminance => self.to_srgb(spectral).to_vec(),
        }
    }

    /// Linear sRGB with Y in cd/m² (`rgb = Σ_i w_i L_i`).
    pub fn to_srgb(&self, spectral: &[f64]) -> [f64; 3] {
        let mut rgb = [0.0; 3];
        for (w, l) in self.weights.iter().zip(spectral) {
            for k in 0..3 {
                rgb[k] += w[k] * l;
            }
        }
        rgb
    }

    /// The per-channel sRGB weights (empty in radiance units), as f32.
    pub fn srgb_weights(&self) -> Vec<[f32; 3]> {
        self.weights
            .iter()
            .map(|w| [w[0] as f32, w[1] as f32, w[2] as f32])
            .collect()
    }

    /// Relative luminance Y (cd/m²) of a spectral sample.
    pub fn luminance(&self, spectral: &[f64]) -> f64 {
        let rgb = self.to_srgb(spectral);
        0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2]
    }
}
