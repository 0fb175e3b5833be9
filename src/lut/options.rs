//! What a build is asked for: the options, the domain, and the key a set is cached under.

use super::Quality;
use crate::atmosphere::{Atmosphere, AtmosphereKey};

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
    pub atmosphere: AtmosphereKey,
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

    /// The key as one string, every float by its bits: what a set is stored under outside
    /// the process (`lut::stored` writes it into the set's header and checks it on reading).
    pub fn canonical(&self) -> String {
        let hex = |b: Option<u64>| b.map_or_else(|| "-".to_string(), |b| format!("{b:016x}"));
        let scene = match self.scene {
            Some((r, mu_s, ground)) => format!("{r:016x},{mu_s:016x},{}", u8::from(ground)),
            None => "-".to_string(),
        };
        format!(
            "{}|{}|{:016x}|{}|{}|{}|{}",
            self.atmosphere.as_str(),
            self.quality.name(),
            self.tolerance_bits,
            self.max_orders
                .map_or_else(|| "-".to_string(), |n| n.to_string()),
            scene,
            u8::from(self.transmittance_only),
            hex(self.altitude),
        )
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
