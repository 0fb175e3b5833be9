//! Quality levels: table sizes and sample counts.

use super::table::Grid4;
use super::transfer::TransferSpec;
use crate::geometry::param::SunAxis;
use serde::{Deserialize, Serialize};

/// Every sun zenith cosine.
pub const EVERY_SUN: (f64, f64) = (-1.0, 1.0);

/// A named quality level; each sets every table size and sample count ([`QualitySpec`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Quality {
    Draft,
    #[default]
    Balanced,
    High,
}

impl Quality {
    pub const ALL: [Quality; 3] = [Quality::Draft, Quality::Balanced, Quality::High];

    pub fn name(self) -> &'static str {
        match self {
            Quality::Draft => "draft",
            Quality::Balanced => "balanced",
            Quality::High => "high",
        }
    }

    pub fn parse(s: &str) -> Option<Quality> {
        Quality::ALL.into_iter().find(|q| q.name() == s)
    }

    /// Sizes for one scene (one observer, one sun; [`super::options::Domain::Scene`]): a sky-view table
    /// integrated directly replaces the 4-D single scattering, and the multiple-scattering
    /// grid covers only the sun angles the scene's visible points can have.
    /// `mu_s_range` is the scene's range of sun zenith cosines (see [`super::scene`]), `sun`
    /// the zenith cosine of its own sun (`None` for a set that serves every sun).
    pub fn scene_spec(self, mu_s_range: (f64, f64), sun: Option<f64>) -> QualitySpec {
        let full = self.spec();
        let (t_mu, t_r) = full.transmittance;
        let m = full.multiple;
        QualitySpec {
            transmittance: (t_mu / 2, t_r / 2),
            transmittance_steps: full.transmittance_steps / 8,
            multiple: Grid4 {
                r: m.r,
                mu: (m.mu / 2).max(16),
                mu_s: 12,
                nu: m.nu,
                sun_axis: SunAxis::Even,
            },
            multiple_steps: (full.multiple_steps * 3 / 4).max(12),
            lobe_r_factor: 1,
            directions: (full.directions.0.max(8), full.directions.1 * 2 / 3),
            hemisphere: (full.hemisphere.0.min(8), full.hemisphere.1.min(16)),
            irradiance: (1, 16),
            irradiance_mu_s_range: mu_s_range,
            transfer: full.transfer.map(|t| TransferSpec {
                mu_s: transfer_mu_s(t.mu_s, mu_s_range, sun),
                ..t
            }),
            ..full
        }
    }

    /// Sizes for one altitude and every sun ([`super::options::Domain::Altitude`]): the scene's, with
    /// the transfer table's sun axis over every sun angle.
    pub fn altitude_spec(self, mu_s_min: f64) -> QualitySpec {
        self.scene_spec((mu_s_min, 1.0), None)
    }

    /// A scene's sky-view table: (texels per zenith half, azimuth texels), for a sun at
    /// zenith cosine `mu_s` at the observer in a sky with a forward-lobe grid or without.
    ///
    /// With the sun above the horizon and no lobe grid, two thirds of the azimuth texels, 24
    /// at least (the fewest measured): the components are stored without their phase
    /// functions, so by day they change slowly with the azimuth from the sun
    /// (docs/accuracy.md, "Scene sizes by the error budget"). Not in twilight, where the
    /// Earth's shadow seen from high up has azimuthal structure, nor where the gathered
    /// forward lobe peaks toward the sun.
    pub fn skyview(self, mu_s: f64, lobe: bool) -> (usize, usize) {
        let (half, azimuth) = match self {
            Quality::Draft => (48, 24),
            Quality::Balanced => (72, 36),
            Quality::High => (128, 64),
        };
        if mu_s >= 0.0 && !lobe {
            // Never below the 24 measured (`draft` keeps its 24).
            (half, (azimuth * 2 / 3).max(24).min(azimuth))
        } else {
            (half, azimuth)
        }
    }

    /// Sizes for the full domain (every altitude, every sun).
    pub fn spec(self) -> QualitySpec {
        match self {
            Quality::Draft => QualitySpec {
                transmittance: (128, 32),
                transmittance_steps: 64,
                single: Grid4 {
                    r: 16,
                    mu: 64,
                    mu_s: 32,
                    nu: 4,
                    sun_axis: SunAxis::Twilight,
                },
                single_steps: 24,
                multiple: Grid4 {
                    r: 8,
                    mu: 32,
                    mu_s: 16,
                    nu: 4,
                    sun_axis: SunAxis::Even,
                },
                multiple_steps: 20,
                lobe: (12, 6),
                lobe_r_factor: 2,
                lobe_steps: None,
                geometric_mu_s: false,
                directions: (8, 16),
                hemisphere: (8, 16),
                irradiance: (1, 64),
                irradiance_mu_s_range: EVERY_SUN,
                transfer: Some(TransferSpec {
                    r: 16,
                    mu_s: 6,
                    directions: (12, 8),
                    steps: 16,
                    ground_steps: 48,
                }),
            },
            Quality::Balanced => QualitySpec {
                transmittance: (256, 64),
                transmittance_steps: 128,
                // Sun texels for sunset, bought with ν texels: single scattering is stored
                // without its phase functions, so ν moves it only through the sun's geometry
                // along the ray, which is smooth, while a view along the horizon at sunset
                // crosses degrees of local sun angle over which the light falls by orders of
                // magnitude (docs/accuracy.md, "The full tables' sunset"). Same cells as 32 × 8.
                single: Grid4 {
                    r: 32,
                    mu: 128,
                    mu_s: 64,
                    nu: 4,
                    sun_axis: SunAxis::Twilight,
                },
                single_steps: 40,
                multiple: Grid4 {
                    r: 16,
                    mu: 64,
                    // 24 on the even axis: twilight keeps the texels it had with 16 on
                    // Bruneton's, and day gets them too (docs/accuracy.md).
                    mu_s: 24,
                    nu: 4,
                    sun_axis: SunAxis::Even,
                },
                multiple_steps: 32,
                lobe: (16, 8),
                lobe_r_factor: 2,
                lobe_steps: None,
                geometric_mu_s: false,
                directions: (12, 24),
                hemisphere: (12, 24),
                irradiance: (1, 128),
                irradiance_mu_s_range: EVERY_SUN,
                transfer: Some(TransferSpec {
                    r: 24,
                    // 6 by day, as good as 8 (docs/accuracy.md, "Scene sizes by the error
                    // budget"); twilight takes its own count.
                    mu_s: 6,
                    directions: (16, 12),
                    steps: 24,
                    ground_steps: 64,
                }),
            },
            Quality::High => QualitySpec {
                transmittance: (512, 128),
                transmittance_steps: 256,
                single: Grid4 {
                    r: 32,
                    mu: 192,
                    mu_s: 96,
                    nu: 6,
                    sun_axis: SunAxis::Twilight,
                },
                single_steps: 64,
                multiple: Grid4 {
                    r: 24,
                    mu: 96,
                    mu_s: 32,
                    nu: 6,
                    sun_axis: SunAxis::Even,
                },
                multiple_steps: 48,
                lobe: (24, 12),
                lobe_r_factor: 2,
                lobe_steps: None,
                geometric_mu_s: false,
                directions: (16, 32),
                hemisphere: (16, 32),
                irradiance: (1, 256),
                irradiance_mu_s_range: EVERY_SUN,
                // `high` scenes keep the order loop, whose error by day is below the series'
                // (docs/accuracy.md).
                transfer: None,
            },
        }
    }
}

/// Sun texels of a transfer table over `(lo, hi)`: the quality's count by day; where the range
/// reaches twilight (lo < 0.1), one texel per 0.035 of μs at least, as light there falls by
/// orders of magnitude across the axis (docs/accuracy.md, design; at sunset this spacing is
/// what holds the scene plan back: "Scene sizes by the error budget"). A scene whose own
/// `sun` is still up (μs ≥ 0.1, 84° from the zenith) takes one per 0.07: its axis is crowded
/// at that sun ([`super::coords::SunRange`]), and the twilight end of its range holds only
/// the shadowed far parts of its rays (docs/accuracy.md, "Speed against an analytic fit").
fn transfer_mu_s(by_day: usize, (lo, hi): (f64, f64), sun: Option<f64>) -> usize {
    if lo >= 0.1 {
        return by_day;
    }
    let spacing = if sun.is_some_and(|mu_s| mu_s >= 0.1) {
        0.07
    } else {
        0.035
    };
    by_day.max(((hi - lo) / spacing).ceil() as usize + 1)
}

/// Every size and count a LUT build uses.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct QualitySpec {
    /// Transmittance (column) table: (μ texels, r texels).
    pub transmittance: (usize, usize),
    /// Integration segments along each transmittance ray.
    pub transmittance_steps: usize,
    /// Single scattering, full resolution.
    pub single: Grid4,
    pub single_steps: usize,
    /// Scattering density and orders ≥ 2: smooth light, coarse grid (docs/design.md §5, the
    /// cost model).
    pub multiple: Grid4,
    pub multiple_steps: usize,
    /// The forward lobe's sun-centred grid, when the plan keeps one ([`super::lobe`]):
    /// (scattering-angle texels per horizon half, rotations about the sun).
    pub lobe: (usize, usize),
    /// Factor on the r texels of the multiple-scattering grid (and the lobe's) of a sky
    /// that keeps a forward lobe: a haze's radiance field changes within its layer, which
    /// Bruneton's r map gives 3 texels of 16 below 2.4 km. Full tables 2; a scene 1, as its
    /// error did not fall with more (docs/accuracy.md, design).
    pub lobe_r_factor: usize,
    /// Segments per ray of an optically thick lobe's radiance, in the order loop's table and
    /// at render time; set by the plan, never by a quality level (`build`, [`super::lobe`]).
    /// `None`: the order loop's own segments in its table and half of them at render time
    /// ([`super::lobe::gather_steps`]).
    pub lobe_steps: Option<usize>,
    /// Whether the order loop's radiance tables and the lobe's density of a sky with a
    /// forward-lobe grid are read geometrically along μs ([`Table4::geometric_mu_s`]); set by
    /// the plan for every sky with a forward-lobe grid, never by a quality level (`build`).
    pub geometric_mu_s: bool,
    /// Directions for the density and irradiance integrals: (θ, φ).
    pub directions: (usize, usize),
    /// Upper-hemisphere directions of the ground-irradiance integral: (θ, φ).
    pub hemisphere: (usize, usize),
    /// Ground irradiance table: (r texels, μs texels); one r texel = the ground only, which is
    /// all the render and the ground bounce read.
    pub irradiance: (usize, usize),
    /// Sun zenith cosines the irradiance table covers: [`EVERY_SUN`] for the full domain, a
    /// scene's range for a scene.
    pub irradiance_mu_s_range: (f64, f64),
    /// The scene plan's isotropic-transfer tables ([`super::transfer`]); `None` where the
    /// quality keeps the order loop for every scene.
    pub transfer: Option<TransferSpec>,
}

impl QualitySpec {
    /// Segments per ray of the lobe's radiance table in the order loop ([`Self::lobe_steps`]).
    pub fn lobe_table_steps(&self) -> usize {
        self.lobe_steps.unwrap_or(self.multiple_steps)
    }

    /// Segments per view of the lobe's gather at render time ([`Self::lobe_steps`]).
    pub fn lobe_gather_steps(&self) -> usize {
        self.lobe_steps
            .unwrap_or_else(|| super::lobe::gather_steps(self.multiple_steps))
    }

    /// The multiple-scattering grid of a sky with or without its own forward-lobe grid: its
    /// view axis mixed with a linear one ([`SunAxis::EvenWithView`]), and with a lobe grid
    /// [`QualitySpec::lobe_r_factor`] times the altitude texels.
    pub fn multiple_grid(&self, forward_lobe: bool) -> Grid4 {
        let m = self.multiple;
        Grid4 {
            r: if forward_lobe {
                m.r * self.lobe_r_factor
            } else {
                m.r
            },
            sun_axis: SunAxis::EvenWithView,
            ..m
        }
    }
}
