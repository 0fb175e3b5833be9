//! The routes: extract → one call into the core (through the cache and the pool) → respond.

use super::AppState;
use super::cache::Found;
use super::cost;
use super::error::ApiError;
use super::extract::ApiJson;
use super::metrics::{self, Gauges};
use super::tag::lut_id;
use crate::atmosphere::{AtmosphereParams, AtmosphereSpec, PRESET_NAMES, preset};
use crate::lut::{Domain, OrderReport, Plan, Quality, StageTimings};
use crate::render::request::{
    Angles, MediumRequest, Observer, RadianceRequest, Scene, SceneRequest, SunSpec, answer,
};
use crate::render::transmittance::{TransmittanceRequest, answer as transmittance_answer};
use crate::render::units::Units;
use axum::Json;
use axum::extract::State;
use axum::http::{HeaderName, HeaderValue, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Radiance requests with at most this many views are answered on the async thread (1024
/// views take about half a millisecond on 2 cores); larger ones go to the worker pool.
pub const INLINE_VIEWS: usize = 1024;

/// `Cache-Control` of images: the same query always gives the same bytes.
pub(super) const IMAGE_CACHE_CONTROL: &str = "public, max-age=86400";

pub const X_SKY_CACHE: HeaderName = HeaderName::from_static("x-sky-cache");
pub(super) const X_SKY_PLAN: HeaderName = HeaderName::from_static("x-sky-plan");
pub(super) const X_SKY_ORDERS: HeaderName = HeaderName::from_static("x-sky-orders");
pub(super) const X_SKY_BUILD_MS: HeaderName = HeaderName::from_static("x-sky-build-ms");
pub(super) const X_SKY_ORIGINAL_BUILD_MS: HeaderName =
    HeaderName::from_static("x-sky-original-build-ms");
pub(super) const X_SKY_BAKE_MS: HeaderName = HeaderName::from_static("x-sky-bake-ms");
pub(super) const X_SKY_ENCODE_MS: HeaderName = HeaderName::from_static("x-sky-encode-ms");

/// The headers a browser's script may read from a cross-origin answer (CORS).
pub const EXPOSED_HEADERS: [HeaderName; 9] = [
    header::ETAG,
    header::CONTENT_DISPOSITION,
    X_SKY_CACHE,
    X_SKY_PLAN,
    X_SKY_ORDERS,
    X_SKY_BUILD_MS,
    X_SKY_ORIGINAL_BUILD_MS,
    X_SKY_BAKE_MS,
    X_SKY_ENCODE_MS,
];

type Shared = State<Arc<AppState>>;

/// A header value from any text: characters a header cannot hold become `?`.
pub(super) fn header_text(s: &str) -> HeaderValue {
    let clean: String = s
        .chars()
        .map(|c| {
            if c == ' ' || c.is_ascii_graphic() {
                c
            } else {
                '?'
            }
        })
        .collect();
    HeaderValue::from_str(&clean).unwrap_or_else(|_| HeaderValue::from_static("?"))
}

pub(super) fn cache_header(found: &Found) -> HeaderValue {
    HeaderValue::from_static(found.status.name())
}

/// A core answer with the service's `"cache": "hit" | "miss"` beside its fields.
#[derive(Serialize)]
pub struct Cached<T> {
    #[serde(flatten)]
    answer: T,
    cache: &'static str,
}

impl<T> Cached<T> {
    pub(super) fn new(answer: T, found: &Found) -> Cached<T> {
        Cached {
            answer,
            cache: found.status.name(),
        }
    }
}

#[derive(Serialize)]
pub struct Health {
    status: &'static str,
}

/// `GET /healthz`.
pub async fn healthz() -> Json<Health> {
    Json(Health { status: "ok" })
}

/// `GET /metrics`.
pub async fn metrics(State(s): Shared) -> Response {
    let (cache_bytes, cache_entries, builds_in_flight) = s.cache.usage();
    let gauges = Gauges {
        cache_bytes,
        cache_capacity_bytes: s.cache.capacity(),
        cache_entries,
        builds_in_flight,
        // Both lanes (builds, and work on built sets) together.
        workers: s.pool.workers(),
        queue_capacity: s.pool.queue_capacity(),
        running: s.pool.running() + s.bakes.running(),
        queued: s.pool.queued() + s.bakes.queued(),
        rejected: [&s.pool, &s.bakes]
            .iter()
            .map(|p| p.rejected.load(std::sync::atomic::Ordering::Relaxed))
            .sum(),
        flight_bytes: s.flight.usage().0,
    };
    (
        [(
            header::CONTENT_TYPE,
            HeaderValue::from_static(metrics::CONTENT_TYPE),
        )],
        s.metrics.render(&gauges),
    )
        .into_response()
}

/// `GET /v1/version`.
pub async fn version() -> Json<super::version::Version> {
    Json(super::version::Version::current())
}

#[derive(Serialize)]
pub struct PresetInfo {
    name: &'static str,
    atmosphere: AtmosphereParams,
}

#[derive(Serialize)]
pub struct Presets {
    presets: Vec<PresetInfo>,
}

/// `GET /v1/presets`.
pub async fn presets() -> Json<Presets> {
    let presets = PRESET_NAMES
        .iter()
        .filter_map(|&name| preset(name).map(|atmosphere| PresetInfo { name, atmosphere }))
        .collect();
    Json(Presets { presets })
}

/// The `domain` of a `POST /v1/luts` request as the API spells it ([`Domain`] is the core's,
/// with its observer and sun).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ApiDomain {
    #[default]
    Full,
    Scene,
    /// One observer, every sun.
    Altitude,
}

/// `POST /v1/luts`: which LUT set to build (or find).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LutRequest {
    #[serde(default)]
    pub atmosphere: AtmosphereSpec,
    #[serde(default)]
    pub quality: Quality,
    #[serde(default)]
    pub tolerance: Option<f64>,
    #[serde(default)]
    pub max_orders: Option<u32>,
    /// `full` (every altitude and sun angle), `scene` (one observer and sun: needs `sun`) or
    /// `altitude` (one observer, every sun: no `sun`).
    #[serde(default)]
    pub domain: ApiDomain,
    #[serde(default)]
    pub observer: Option<Observer>,
    /// Angles, or a place and a time.
    #[serde(default, deserialize_with = "crate::render::request::optional_sun")]
    pub sun: Option<SunSpec>,
}

impl LutRequest {
    /// Validates with the core's scene rules; a full-domain request has no observer or sun.
    fn validate(&self) -> Result<(Scene, Domain), ApiError> {
        if self.domain == ApiDomain::Full {
            for (given, field) in [
                (self.observer.is_some(), "observer"),
                (self.sun.is_some(), "sun"),
            ] {
                if given {
                    return Err(ApiError::invalid(
                        field,
                        "is only allowed with \"domain\": \"scene\"",
                    ));
                }
            }
        }
        if self.domain == ApiDomain::Altitude && self.sun.is_some() {
            return Err(ApiError::invalid(
                "sun",
                "is not allowed with \"domain\": \"altitude\" (the set serves every sun)",
            ));
        }
        let sun = match (&self.sun, self.domain) {
            (Some(s), _) => s.clone(),
            (None, ApiDomain::Full | ApiDomain::Altitude) => SunSpec::Angles(Angles {
                zenith_deg: 0.0,
                azimuth_deg: 0.0,
            }),
            (None, ApiDomain::Scene) => {
                return Err(ApiError::invalid(
                    "sun",
                    "is required with \"domain\": \"scene\"",
                ));
            }
        };
        let scene = SceneRequest {
            medium: MediumRequest {
                atmosphere: self.atmosphere.clone(),
                observer: self.observer.clone().unwrap_or_default(),
                quality: self.quality,
            },
            sun,
            max_orders: self.max_orders,
            tolerance: self.tolerance,
        }
        .validate(Units::Radiance, false)?;
        let domain = match self.domain {
            ApiDomain::Full => Domain::Full,
            ApiDomain::Scene => scene.domain(),
            ApiDomain::Altitude => Domain::Altitude {
                observer_radius: scene.observer_radius,
            },
        };
        Ok((scene, domain))
    }
}

#[derive(Serialize)]
pub struct SceneDomain {
    observer_radius_m: f64,
    /// Absent for an altitude set (every sun).
    #[serde(skip_serializing_if = "Option::is_none")]
    mu_s: Option<f64>,
}

/// The answer of `POST /v1/luts`.
#[derive(Serialize)]
pub struct LutAnswer {
    /// A stable identifier of the set (its cache key, hashed).
    id: String,
    quality: Quality,
    /// The domain of the set served (a scene request may be served by the full set).
    domain: ApiDomain,
    #[serde(skip_serializing_if = "Option::is_none")]
    scene: Option<SceneDomain>,
    orders_computed: u32,
    converged: bool,
    orders: OrderReport,
    plan: Plan,
    bytes: usize,
    /// Wall time of the build of this set, ms (whoever asked for it first).
    build_ms: f64,
    timing_ms: StageTimings,
    /// Whether the set is in the cache now (false when it is larger than the whole cache).
    kept: bool,
}

/// `POST /v1/luts`.
pub async fn luts(
    State(s): Shared,
    ApiJson(req): ApiJson<LutRequest>,
) -> Result<Response, ApiError> {
    let (scene, domain) = req.validate()?;
    cost::check(&scene.atmosphere, &scene.options)?;
    let found = s
        .cache
        .get(Arc::clone(&scene.atmosphere), scene.options, domain)
        .await?;
    let lut = &found.lut;
    let key = lut.key();
    let (domain, scene) = match lut.domain {
        // A luts request names the full domain or a scene; a transmittance-only set is
        // never its answer, but if one were, it is reported as what it is not: a scene.
        Domain::Full | Domain::Transmittance => (ApiDomain::Full, None),
        Domain::Scene {
            observer_radius,
            mu_s,
            ..
        } => (
            ApiDomain::Scene,
            Some(SceneDomain {
                observer_radius_m: observer_radius,
                mu_s: Some(mu_s),
            }),
        ),
        Domain::Altitude { observer_radius } => (
            ApiDomain::Altitude,
            Some(SceneDomain {
                observer_radius_m: observer_radius,
                mu_s: None,
            }),
        ),
    };
    let body = LutAnswer {
        id: lut_id(&key),
        quality: lut.options.quality,
        domain,
        scene,
        orders_computed: lut.orders.orders_computed,
        converged: lut.orders.converged,
        orders: lut.orders.clone(),
        plan: lut.plan.clone(),
        bytes: lut.bytes(),
        build_ms: lut.timing_ms.total,
        timing_ms: lut.timing_ms.clone(),
        kept: s.cache.contains(&key),
    };
    let body = Cached::new(body, &found);
    Ok(([(X_SKY_CACHE, cache_header(&found))], Json(body)).into_response())
}

/// `POST /v1/radiance`: the core's answer plus `"cache": "hit" | "miss"`.
pub async fn radiance(
    State(s): Shared,
    ApiJson(req): ApiJson<RadianceRequest>,
) -> Result<Response, ApiError> {
    let valid = req.validate()?;
    cost::check(&valid.scene.atmosphere, &valid.scene.options)?;
    let domain = s.domain_for(
        &valid.scene.atmosphere,
        &valid.scene.options,
        valid.domain(),
    );
    let found = s
        .cache
        .get(
            Arc::clone(&valid.scene.atmosphere),
            valid.scene.options,
            domain,
        )
        .await?;
    let (lut, wait_ms) = (Arc::clone(&found.lut), found.wait_ms);
    let ans = s
        .bakes
        .run_unless_small(valid.views.len() <= INLINE_VIEWS, move || {
            answer(&valid, &lut, wait_ms)
        })
        .await?;
    let ans = Cached::new(ans, &found);
    Ok(([(X_SKY_CACHE, cache_header(&found))], Json(ans)).into_response())
}

/// `POST /v1/transmittance`: only the transmittance table is built (or the full set serves).
pub async fn transmittance(
    State(s): Shared,
    ApiJson(req): ApiJson<TransmittanceRequest>,
) -> Result<Response, ApiError> {
    let valid = req.validate()?;
    let found = s
        .cache
        .get(
            Arc::clone(&valid.atmosphere),
            valid.options,
            Domain::Transmittance,
        )
        .await?;
    let (lut, wait_ms) = (Arc::clone(&found.lut), found.wait_ms);
    let ans = s
        .bakes
        .run_unless_small(valid.views.len() <= INLINE_VIEWS, move || {
            transmittance_answer(&valid, &lut, wait_ms)
        })
        .await?;
    let ans = Cached::new(ans, &found);
    Ok((
        [
            (X_SKY_CACHE, cache_header(&found)),
            (X_SKY_PLAN, header_text(&found.lut.plan.summary())),
        ],
        Json(ans),
    )
        .into_response())
}
