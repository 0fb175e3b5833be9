//! Density profiles d(h): the fraction of a medium's sea-level coefficient present at altitude h.

/// A medium's density as a function of altitude h (metres above the ground sphere).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DensityProfile {
    /// `d(h) = exp(−h / H)`.
    Exponential { scale_height: f64 },
    /// `d(h) = max(0, 1 − |h − peak| / half_width)`.
    Tent { peak: f64, half_width: f64 },
}

impl DensityProfile {
    /// Relative density at altitude `h` (metres); in [0, 1] for every h ≥ 0.
    #[inline]
    pub fn density(&self, h: f64) -> f64 {
        match *self {
            DensityProfile::Exponential { scale_height } => (-h / scale_height).exp(),
            DensityProfile::Tent { peak, half_width } => {
                (1.0 - (h - peak).abs() / half_width).max(0.0)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exponential_halves_at_h_ln2() {
        let p = DensityProfile::Exponential {
            scale_height: 8000.0,
        };
        assert!((p.density(8000.0 * std::f64::consts::LN_2) - 0.5).abs() < 1e-12);
        assert_eq!(p.density(0.0), 1.0);
    }

    #[test]
    fn tent_matches_design_ozone_layer() {
        let p = DensityProfile::Tent {
            peak: 25000.0,
            half_width: 15000.0,
        };
        assert_eq!(p.density(5000.0), 0.0);
        assert_eq!(p.density(10000.0), 0.0);
        assert!((p.density(17500.0) - 0.5).abs() < 1e-12);
        assert_eq!(p.density(25000.0), 1.0);
        assert_eq!(p.density(40000.0), 0.0);
    }
}
