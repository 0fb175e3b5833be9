//! The atmosphere as the LUT integrators see it: density profiles shared by all channels and
//! the coefficients of one group of four channels (SIMD lanes).

use crate::atmosphere::{Atmosphere, DensityProfile};
use glam::Vec4;

/// Which media are present and how their density varies; channel independent.
/// An absent medium is `None` and is never evaluated (DESIGN.md "leave out").
#[derive(Clone, Copy, Debug)]
pub struct Media {
    pub bottom_radius: f64,
    pub rayleigh: Option<DensityProfile>,
    pub mie: Option<DensityProfile>,
    pub ozone: Option<DensityProfile>,
    pub mie_g: f64,
}

/// Column densities (∫ d_j ds, metres) of Rayleigh, Mie and ozone in lanes x, y, z.
pub type Columns = Vec4;

impl Media {
    pub fn new(a: &Atmosphere) -> Media {
        Media {
            bottom_radius: a.bottom_radius,
            rayleigh: a.rayleigh.as_ref().map(|m| m.profile),
            mie: a.mie.as_ref().map(|m| m.profile),
            ozone: a.ozone.as_ref().map(|m| m.profile),
            mie_g: a.mie_g,
        }
    }

    /// Relative densities (Rayleigh, Mie, ozone, 0) at altitude h.
    #[inline]
    pub fn densities(&self, h: f64) -> Vec4 {
        let d = |p: Option<DensityProfile>| p.map_or(0.0, |p| p.density(h) as f32);
        Vec4::new(d(self.rayleigh), d(self.mie), d(self.ozone), 0.0)
    }

    /// Column densities of a straight segment of length `ds` whose ends are at altitudes
    /// `h0`, `h1`. Exponential profiles are integrated as exponential in the path (exact for a
    /// vertical segment, `ds · (d0 − d1) / ln(d0 / d1)` with the logarithms taken from the
    /// altitudes, so a density that underflows still integrates right); the tent is linear
    /// between its corners and takes the trapezoid rule.
    #[inline]
    pub fn segment_columns(&self, h0: f64, h1: f64, ds: f64) -> Columns {
        let col = |p: Option<DensityProfile>| -> f32 {
            match p {
                None => 0.0,
                Some(DensityProfile::Exponential { scale_height }) => {
                    let l0 = -h0 / scale_height;
                    let l1 = -h1 / scale_height;
                    let dl = l0 - l1;
                    let mean = if dl.abs() > 1e-4 {
                        (l0.exp() - l1.exp()) / dl
                    } else {
                        (0.5 * (l0 + l1)).exp()
                    };
                    (mean * ds) as f32
                }
                Some(t) => (0.5 * (t.density(h0) + t.density(h1)) * ds) as f32,
            }
        };
        Vec4::new(col(self.rayleigh), col(self.mie), col(self.ozone), 0.0)
    }
}

/// The coefficients of up to four channels, one per SIMD lane; unused lanes are zero.
#[derive(Clone, Copy, Debug)]
pub struct GroupCoefficients {
    /// First channel of the group and how many lanes are real.
    pub first_channel: usize,
    pub lanes: usize,
    pub rayleigh_scattering: Vec4,
    pub mie_scattering: Vec4,
    pub mie_extinction: Vec4,
    pub ozone_absorption: Vec4,
    pub solar_irradiance: Vec4,
    pub ground_albedo: Vec4,
}

impl GroupCoefficients {
    /// The channel groups of an atmosphere: channels 0–3, 4–7, ...
    pub fn groups(a: &Atmosphere) -> Vec<GroupCoefficients> {
        let n = a.channels();
        (0..n.div_ceil(4))
            .map(|g| {
                let first = 4 * g;
                let lanes = (n - first).min(4);
                let lane = |v: &[f64]| {
                    let mut out = [0.0f32; 4];
                    for (k, o) in out.iter_mut().enumerate().take(lanes) {
                        *o = v[first + k] as f32;
                    }
                    Vec4::from_array(out)
                };
                let zero = vec![0.0; n];
                GroupCoefficients {
                    first_channel: first,
                    lanes,
                    rayleigh_scattering: lane(a.rayleigh.as_ref().map_or(&zero, |m| &m.scattering)),
                    mie_scattering: lane(a.mie.as_ref().map_or(&zero, |m| &m.scattering)),
                    mie_extinction: lane(a.mie.as_ref().map_or(&zero, |m| &m.extinction)),
                    ozone_absorption: lane(a.ozone.as_ref().map_or(&zero, |m| &m.extinction)),
                    solar_irradiance: lane(&a.solar_irradiance),
                    ground_albedo: lane(&a.ground_albedo),
                }
            })
            .collect()
    }

    /// Optical depth of a path with the given column densities: `τ = Σ_j βe_j · C_j`.
    #[inline]
    pub fn optical_depth(&self, c: Columns) -> Vec4 {
        self.rayleigh_scattering * c.x + self.mie_extinction * c.y + self.ozone_absorption * c.z
    }

    /// Scattering coefficients (Rayleigh, Mie) at relative densities `d`.
    #[inline]
    pub fn scattering(&self, d: Vec4) -> (Vec4, Vec4) {
        (self.rayleigh_scattering * d.x, self.mie_scattering * d.y)
    }
}

/// `exp(−τ)` lane by lane.
#[inline]
pub fn transmittance_of(tau: Vec4) -> Vec4 {
    Vec4::new(
        (-tau.x).exp(),
        (-tau.y).exp(),
        (-tau.z).exp(),
        (-tau.w).exp(),
    )
}

/// `(1 − e^{−τ}) / τ` lane by lane: the weight of a segment with constant extinction
/// (∫₀^Δs e^{−μe s} ds = Δs · (1 − e^{−τ}) / τ, τ = μe Δs); → 1 as τ → 0.
#[inline]
pub fn segment_escape(tau: Vec4) -> Vec4 {
    let f = |t: f32| {
        if t < 1e-4 {
            1.0 - 0.5 * t
        } else {
            (1.0 - (-t).exp()) / t
        }
    };
    Vec4::new(f(tau.x), f(tau.y), f(tau.z), f(tau.w))
}
