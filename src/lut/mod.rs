//! Look-up tables: transmittance, single scattering, scattering orders until they stop
//! mattering, ground irradiance. Pure computation: no I/O, no async; parallel with rayon.

pub mod aerial;
pub mod build;
pub mod column;
pub mod coords;
pub mod directions;
pub mod lobe;
pub mod medium;
pub mod multiple;
pub mod options;
mod orders;
pub mod plan;
pub mod quality;
mod query;
pub mod scene;
pub mod segments;
pub mod single;
pub mod skyview;
pub mod stored;
pub mod sunframe;
pub mod table;
pub mod transfer;
pub mod transmittance;

pub use build::{Fallback, Strategy, mu_s_min};
pub use medium::{MIE_WORK, count_mie_work};
pub use options::{DEFAULT_MAX_ORDERS, DEFAULT_TOLERANCE, Domain, LutKey, LutOptions};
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
