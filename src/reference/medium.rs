//! The atmosphere laid out for the integrator: three fixed medium slots (Rayleigh, Mie,
//! ozone), each with a density profile and per-channel coefficients.
//!
//! Optical depth is linear in the media, `τ_c = Σ_m βe_{m,c} · C_m` with the *density column*
//! `C_m = ∫ d_m(h(s)) ds` (metres), so the quadrature integrates at most three columns
//! whatever the number of channels, and every channel's transmittance follows from them.

use crate::atmosphere::{Atmosphere, DensityProfile, phase_mie, phase_rayleigh};

/// Number of medium slots: Rayleigh, Mie, ozone.
pub(crate) const SLOTS: usize = 3;

/// Density columns (or densities) of the three slots.
pub(crate) type Columns = [f64; SLOTS];

/// How a slot scatters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Phase {
    Rayleigh,
    /// Cornette–Shanks with asymmetry g.
    Mie(f64),
    /// Absorbs only.
    None,
}

#[derive(Clone, Debug)]
pub(crate) struct Media {
    pub bottom: f64,
    pub top: f64,
    pub channels: usize,
    profile: [Option<DensityProfile>; SLOTS],
    /// βe per slot and channel (zero for an absent slot).
    pub ext: [Vec<f64>; SLOTS],
    /// βs per slot and channel.
    pub sca: [Vec<f64>; SLOTS],
    pub phase: [Phase; SLOTS],
    pub solar: Vec<f64>,
    pub albedo: Vec<f64>,
    pub sun_radius: f64,
    /// Relative tolerance of every quadrature.
    pub tol: f64,
}

impl Media {
    pub(crate) fn new(atm: &Atmosphere, tol: f64) -> Media {
        let n = atm.channels();
        let mut profile = [None; SLOTS];
        let mut ext: [Vec<f64>; SLOTS] = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
        let mut sca: [Vec<f64>; SLOTS] = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
        let media = [&atm.rayleigh, &atm.mie, &atm.ozone];
        for (slot, medium) in media.into_iter().enumerate() {
            if let Some(m) = medium {
                profile[slot] = Some(m.profile);
                for c in 0..n {
                    ext[slot][c] = m.extinction.get(c).copied().unwrap_or(0.0);
                    sca[slot][c] = m.scattering.get(c).copied().unwrap_or(0.0);
                }
            }
        }
        let scatters = |s: usize| sca[s].iter().any(|&b| b > 0.0);
        let phase = [
            if scatters(0) {
                Phase::Rayleigh
            } else {
                Phase::None
            },
            if scatters(1) {
                Phase::Mie(atm.mie_g)
            } else {
                Phase::None
            },
            if scatters(2) {
                Phase::Rayleigh
            } else {
                Phase::None
            },
        ];
        let tol = if tol.is_finite() {
            tol.clamp(1e-12, 0.1)
        } else {
            1e-5
        };
        Media {
            bottom: atm.bottom_radius,
            top: atm.top_radius,
            channels: n,
            profile,
            ext,
            sca,
            phase,
            solar: atm.solar_irradiance.clone(),
            albedo: atm.ground_albedo.clone(),
            sun_radius: atm.sun_angular_radius.max(0.0),
            tol,
        }
    }

    /// The profile of each present slot.
    pub(crate) fn profiles(&self) -> impl Iterator<Item = &DensityProfile> {
        self.profile.iter().flatten()
    }

    /// Relative densities `d_m(h)` of the three slots (0 for an absent one).
    #[inline]
    pub(crate) fn densities(&self, h: f64) -> Columns {
        let mut d = [0.0; SLOTS];
        for (v, p) in d.iter_mut().zip(&self.profile) {
            if let Some(p) = p {
                *v = p.density(h);
            }
        }
        d
    }

    /// `τ_c = Σ_m βe_{m,c} C_m`.
    #[inline]
    pub(crate) fn optical_depth(&self, c: usize, col: &Columns) -> f64 {
        self.ext[0][c] * col[0] + self.ext[1][c] * col[1] + self.ext[2][c] * col[2]
    }

    /// `μe_c(h) = Σ_m βe_{m,c} d_m(h)` from the densities (same form as the optical depth).
    #[inline]
    pub(crate) fn extinction(&self, c: usize, d: &Columns) -> f64 {
        self.optical_depth(c, d)
    }

    /// `μs_c(h) = Σ_m βs_{m,c} d_m(h)`.
    #[inline]
    pub(crate) fn scattering(&self, c: usize, d: &Columns) -> f64 {
        self.sca[0][c] * d[0] + self.sca[1][c] * d[1] + self.sca[2][c] * d[2]
    }

    /// `T_c = exp(−τ_c)` for every channel.
    pub(crate) fn transmittance(&self, col: &Columns, out: &mut [f64]) {
        for (c, t) in out.iter_mut().enumerate() {
            *t = (-self.optical_depth(c, col)).exp();
        }
    }

    /// The phase function of slot `m` at scattering-angle cosine `cos` (0 if it does not scatter).
    #[inline]
    pub(crate) fn phase_value(&self, m: usize, cos: f64) -> f64 {
        match self.phase[m] {
            Phase::Rayleigh => phase_rayleigh(cos),
            Phase::Mie(g) => phase_mie(cos, g),
            Phase::None => 0.0,
        }
    }

    /// Whether any medium scatters at any channel.
    pub(crate) fn any_scattering(&self) -> bool {
        self.phase.iter().any(|p| *p != Phase::None)
    }

    /// The largest ground albedo.
    pub(crate) fn max_albedo(&self) -> f64 {
        self.albedo.iter().fold(0.0f64, |a, &b| a.max(b))
    }
}
