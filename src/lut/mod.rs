//! Look-up tables: transmittance, single scattering, scattering orders until they stop
//! mattering, ground irradiance. Pure computation: no I/O, no async; parallel with rayon.

mod build;
pub mod coords;
pub mod lobe;
pub mod medium;
pub mod multiple;
mod orders;
pub mod plan;
pub mod quality;
mod query;
pub mod scene;
pub mod segments;
pub mod single;
pub mod skyview;
pub mod sunframe;
pub mod table;
pub mod transfer;
pub mod transmittance;

pub use build::mu_s_min;
pub use orders::OrderReport;
pub use plan::{Plan, PlanItem};
pub use quality::{Quality, QualitySpec};
pub use query::Background;

use crate::atmosphere::Atmosphere;
use crate::geometry::param::Shell;
use medium::{GroupCoefficients, Media};
use multiple::IrradianceTable;
use serde::Serialize;
use single::SingleScattering;
use std::sync::Arc;
use table::Table4;
use transmittance::{ColumnTable, SunTransmittance};

/// Mie work done by this process: texels of Mie tables built and Mie phase-weighted density
/// integrals evaluated. Only tests read it, to show that a sky without Mie does no Mie work.
pub static MIE_WORK: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// Counts `n` units of Mie work.
pub fn count_mie_work(n: usize) {
    MIE_WORK.fetch_add(n as u64, std::sync::atomic::Ordering::Relaxed);
}

/// Default relative tolerance of the order loop.
pub const DEFAULT_TOLERANCE: f64 = 1e-3;
/// Default cap on the number of scattering orders.
pub const DEFAULT_MAX_ORDERS: u32 = 32;

/// What to build.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LutOptions {
    pub quality: Quality,
    /// Stop when an order changes the tables by less than this, relative.
    pub tolerance: f64,
    /// `Some(n)`: exactly up to n orders, no extrapolation (1 = single scattering).
    /// `None`: up to [`DEFAULT_MAX_ORDERS`], with the geometric tail added.
    pub max_orders: Option<u32>,
}

impl Default for LutOptions {
    fn default() -> Self {
        LutOptions {
            quality: Quality::Balanced,
            tolerance: DEFAULT_TOLERANCE,
            max_orders: None,
        }
    }
}

/// Which part of the (r, μ, μs, ν) domain a LUT set must cover.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Domain {
    /// Every altitude from the ground to the top and every sun angle down to `mu_s_min`.
    Full,
    /// One observer (distance from the centre, m) and one sun zenith cosine: the tables for
    /// that scene only. (The sky is symmetric about the sun's vertical plane, so the sun's
    /// azimuth does not matter.) `ground_views`: whether any view asked of the set reaches
    /// the ground; without, the ground half of the sky-view table is not integrated and
    /// answers 0 (a set built so serves only views above the horizon).
    Scene {
        observer_radius: f64,
        mu_s: f64,
        ground_views: bool,
    },
    /// Transmittance only (a ray tracer's fog, `POST /v1/transmittance`): the column-density
    /// table and nothing that scatters.
    Transmittance,
    /// One observer (distance from the centre, m) and every sun: a sweep of sun positions
    /// for one altitude. A thin sky gets the transfer table over every sun angle and each
    /// view is integrated when asked; any other sky gets the full set.
    Altitude { observer_radius: f64 },
}

/// The identity of a LUT set in a cache: the atmosphere's canonical key, the options, and the
/// domain, with every float compared by its bits.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct LutKey {
    pub atmosphere: crate::atmosphere::AtmosphereKey,
    pub quality: Quality,
    pub tolerance_bits: u64,
    pub max_orders: Option<u32>,
    /// `None` for the full domain, else (observer radius, μs) bits and whether the ground
    /// views were built.
    pub scene: Option<(u64, u64, bool)>,
    /// A transmittance-only set (served by the full set too: it holds the same table).
    pub transmittance_only: bool,
    /// An altitude set: the observer radius's bits.
    pub altitude: Option<u64>,
}

impl LutKey {
    pub fn new(atmosphere: &Atmosphere, options: &LutOptions, domain: &Domain) -> LutKey {
        LutKey {
            atmosphere: atmosphere.key().clone(),
            quality: options.quality,
            tolerance_bits: options.tolerance.to_bits(),
            max_orders: options.max_orders,
            scene: match *domain {
                Domain::Full => None,
                Domain::Scene {
                    observer_radius,
                    mu_s,
                    ground_views,
                } => Some((observer_radius.to_bits(), mu_s.to_bits(), ground_views)),
                Domain::Transmittance | Domain::Altitude { .. } => None,
            },
            transmittance_only: *domain == Domain::Transmittance,
            altitude: match *domain {
                Domain::Altitude { observer_radius } => Some(observer_radius.to_bits()),
                _ => None,
            },
        }
    }

    /// The altitude set of a scene's observer, which serves every sun there.
    pub fn at_altitude(&self) -> Option<LutKey> {
        self.scene.map(|(r, _, _)| LutKey {
            scene: None,
            altitude: Some(r),
            ..self.clone()
        })
    }

    /// The same scene with its ground views built, which serves a scene without them.
    pub fn with_ground_views(&self) -> Option<LutKey> {
        match self.scene {
            Some((r, mu_s, false)) => Some(LutKey {
                scene: Some((r, mu_s, true)),
                ..self.clone()
            }),
            _ => None,
        }
    }

    /// The same key for the full domain.
    pub fn full(&self) -> LutKey {
        LutKey {
            scene: None,
            transmittance_only: false,
            altitude: None,
            ..self.clone()
        }
    }
}

/// The tables of one group of four channels.
#[derive(Clone, Debug)]
pub struct GroupLut {
    pub coefficients: GroupCoefficients,
    pub sun: SunTransmittance,
    /// Single scattering at full resolution (phase functions not applied).
    pub single: SingleScattering,
    /// Σ of orders ≥ 2 on the coarse grid (radiance); `None` with single scattering only.
    pub multiple: Option<Table4>,
    /// Indirect ground irradiance, Σ of orders ≥ 1 of sky light.
    pub irradiance: IrradianceTable,
    /// `Σ_{n≥2} J_lobe^(n)`: the forward lobe of a hazy sky's orders ≥ 2, sun-centred
    /// ([`lobe`]); its radiance is gathered along each view. `None` when the plan keeps no lobe.
    pub lobe_density: Option<Table4>,
    /// The moments of single scattering and the transfer series, when they replace the
    /// order loop ([`transfer`]; scene and altitude sets of a thin sky).
    pub transfer: Option<transfer::Transfer>,
}

/// Wall time of each stage, milliseconds.
#[derive(Clone, Debug, Default, Serialize, serde::Deserialize, PartialEq)]
pub struct StageTimings {
    pub transmittance: f64,
    pub orders: f64,
    pub single: f64,
    pub total: f64,
}

/// A complete LUT set for one atmosphere and one set of options.
#[derive(Clone, Debug)]
pub struct LutSet {
    pub atmosphere: Arc<Atmosphere>,
    pub options: LutOptions,
    pub shell: Shell,
    pub media: Media,
    pub columns: ColumnTable,
    pub groups: Vec<GroupLut>,
    pub domain: Domain,
    /// The scene's sky-view table (scene domain only): single scattering with the exact sun,
    /// multiple scattering and the ground, for the scene's observer.
    pub skyview: Option<skyview::SkyView>,
    pub orders: OrderReport,
    pub plan: Plan,
    pub timing_ms: StageTimings,
    /// Whether the sun's direct light (its disc, the direct light on the ground) reaches
    /// anything this set answers for; false only for a scene whose sun is below every
    /// horizon it sees ([`scene::direct_sun_reaches`]).
    pub direct_sun: bool,
    /// Segments per view when the forward lobe is gathered from its density.
    pub lobe_steps: usize,
}

impl LutSet {
    pub fn key(&self) -> LutKey {
        LutKey::new(&self.atmosphere, &self.options, &self.domain)
    }

    /// Memory held by the tables, bytes.
    pub fn bytes(&self) -> usize {
        let mut b = self.columns.bytes() + self.skyview.as_ref().map_or(0, |s| s.bytes());
        for g in &self.groups {
            b += g.sun.bytes() + g.irradiance.table.bytes();
            b += g.single.rayleigh.as_ref().map_or(0, Table4::bytes);
            b += g.single.mie.as_ref().map_or(0, Table4::bytes);
            b += g.multiple.as_ref().map_or(0, Table4::bytes);
            b += g.lobe_density.as_ref().map_or(0, Table4::bytes);
            b += g.transfer.as_ref().map_or(0, transfer::Transfer::bytes);
        }
        b
    }
}
