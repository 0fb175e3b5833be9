//! The routes that light a scene: irradiance (SH, sun, horizontal), the sun's position from a
//! place and a time, HEAD of a map without baking it, the preview page and the examples, and
//! the query parameters the cube layouts and a place-and-time sun add to `GET /v1/envmap`.

use super::AppState;
use super::cache::Found;
use super::cost;
use super::error::ApiError;
use super::extract::{ApiJson, boolean, envmap_query, in_query_terms, known_pairs, number, whole};
use super::handlers::{X_SKY_CACHE, header_text};
use super::tag::envmap_etag;
use crate::bake::encode::Format;
use crate::bake::irradiance::{IrradianceRequest, answer};
use crate::bake::layout::{Layout, Prefilter};
use crate::bake::request::{EnvmapRequest, ValidEnvmapRequest};
use crate::sun::{SolarConditions, SunPlace, SunPosition};
use axum::Json;
use axum::extract::{Query, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{Html, IntoResponse, Response};
use serde::Serialize;
use std::sync::Arc;

type Shared = State<Arc<AppState>>;
type QueryPairs = Result<Query<Vec<(String, String)>>, axum::extract::rejection::QueryRejection>;

fn pairs_of(query: QueryPairs) -> Result<Vec<(String, String)>, ApiError> {
    let Query(pairs) = query.map_err(|e| ApiError::Malformed {
        detail: format!("query string: {}", e.body_text()),
    })?;
    Ok(pairs)
}

/// The sun as a place and time from a query (`latitude_deg`, `longitude_deg`, `time`,
/// `elevation_m`), or `None` when none of them is given.
pub fn sun_place_query<'q>(
    get: &impl Fn(&str) -> Option<&'q str>,
) -> Result<Option<SunPlace>, ApiError> {
    let names = ["latitude_deg", "longitude_deg", "time", "elevation_m"];
    if names.iter().all(|n| get(n).is_none()) {
        return Ok(None);
    }
    if get("sun_azimuth_deg").is_some() {
        return Err(ApiError::invalid(
            "sun_azimuth_deg",
            "give the sun's angles or latitude_deg, longitude_deg and time, not both",
        ));
    }
    let required = |n: &str| {
        get(n).ok_or_else(|| {
            ApiError::invalid(
                n,
                "is required with a place and time (latitude_deg, longitude_deg, time)",
            )
        })
    };
    Ok(Some(SunPlace {
        latitude_deg: number("latitude_deg", required("latitude_deg")?)?,
        longitude_deg: number("longitude_deg", required("longitude_deg")?)?,
        time: required("time")?.to_string(),
        elevation_m: get("elevation_m")
            .map(|v| number("elevation_m", v))
            .transpose()?,
    }))
}

/// The cube layouts' query parameters (`layout`, `face_size`, `prefilter`, `mips`).
pub fn layout_query<'q>(
    get: &impl Fn(&str) -> Option<&'q str>,
    req: &mut EnvmapRequest,
) -> Result<(), ApiError> {
    if let Some(v) = get("layout") {
        req.layout = Some(Layout::parse(v.trim()).ok_or_else(|| {
            ApiError::invalid(
                "layout",
                format!("must be equirect, cubemap or cross, is \"{v}\""),
            )
        })?);
    }
    if let Some(v) = get("prefilter") {
        req.prefilter =
            Some(Prefilter::parse(v.trim()).ok_or_else(|| {
                ApiError::invalid("prefilter", format!("must be ggx, is \"{v}\""))
            })?);
    }
    req.face_size = get("face_size")
        .map(|v| whole("face_size", v))
        .transpose()?;
    req.mips = get("mips").map(|v| whole("mips", v)).transpose()?;
    Ok(())
}

/// The service's limit on cube faces: a cross (4 faces wide) must fit in `--max-width`.
pub fn check_face_size(valid: &ValidEnvmapRequest, max_width: usize) -> Result<(), ApiError> {
    match valid.layout.face_size() {
        Some(n) if n.saturating_mul(4) > max_width => Err(ApiError::TooLarge {
            field: Some("face_size".into()),
            detail: format!(
                "face_size: {n} is larger than the limit of {} (a cross of 4 faces fits in --max-width {max_width})",
                max_width / 4
            ),
        }),
        _ => Ok(()),
    }
}

/// `HEAD /v1/envmap`: the map's headers from the request alone — its type, ETag, caching and
/// file name — without finding a LUT set or baking (so no `X-Sky-*` and no length).
pub fn head_of_map(headers: &HeaderMap, valid: &ValidEnvmapRequest) -> Response {
    let tag = envmap_etag(valid);
    let etag = header_text(&tag);
    let cache_control = HeaderValue::from_static(super::handlers::IMAGE_CACHE_CONTROL);
    let matched = headers
        .get_all(header::IF_NONE_MATCH)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .map(str::trim)
        .any(|t| t == "*" || t.strip_prefix("W/").unwrap_or(t) == tag);
    if matched {
        return (
            StatusCode::NOT_MODIFIED,
            [(header::ETAG, etag), (header::CACHE_CONTROL, cache_control)],
        )
            .into_response();
    }
    let format: Format = valid.format;
    (
        [
            (
                header::CONTENT_TYPE,
                HeaderValue::from_static(format.content_type()),
            ),
            (header::ETAG, etag),
            (header::CACHE_CONTROL, cache_control),
            (
                header::CONTENT_DISPOSITION,
                header_text(&format!(
                    "inline; filename=\"{}.{}\"",
                    valid.file_stem,
                    format.name()
                )),
            ),
        ],
        (),
    )
        .into_response()
}

fn cache_header(found: &Found) -> HeaderValue {
    HeaderValue::from_static(found.status.name())
}

/// A core answer with the service's `"cache": "hit" | "miss"` beside its fields.
#[derive(Serialize)]
struct Cached<T> {
    #[serde(flatten)]
    answer: T,
    cache: &'static str,
}

async fn irradiance(
    s: &AppState,
    req: IrradianceRequest,
    query: bool,
) -> Result<Response, ApiError> {
    let valid = req.validate().map_err(|e| {
        let e = ApiError::from(e);
        if query { in_query_terms(e) } else { e }
    })?;
    cost::check(&valid.scene.atmosphere, &valid.scene.options)?;
    let found = s
        .cache
        .get(
            Arc::clone(&valid.scene.atmosphere),
            valid.scene.options,
            valid.scene.domain(),
        )
        .await?;
    let (lut, wait_ms) = (Arc::clone(&found.lut), found.wait_ms);
    let ans = s
        .pool
        .run_unless_small(false, move || answer(&valid, &lut, wait_ms))
        .await?;
    let body = Cached {
        answer: ans,
        cache: found.status.name(),
    };
    Ok(([(X_SKY_CACHE, cache_header(&found))], Json(body)).into_response())
}

/// `POST /v1/irradiance`.
pub async fn irradiance_post(
    State(s): Shared,
    ApiJson(req): ApiJson<IrradianceRequest>,
) -> Result<Response, ApiError> {
    irradiance(&s, req, false).await
}

/// `GET /v1/irradiance`: the scene of `GET /v1/envmap`'s query (its image parameters are
/// accepted and have no effect), plus `convolve`.
pub async fn irradiance_get(State(s): Shared, query: QueryPairs) -> Result<Response, ApiError> {
    let mut pairs = pairs_of(query)?;
    let mut convolve = false;
    if let Some(i) = pairs.iter().position(|(k, _)| k == "convolve") {
        let (_, v) = pairs.remove(i);
        convolve = boolean("convolve", &v)?;
        if pairs.iter().any(|(k, _)| k == "convolve") {
            return Err(ApiError::invalid("convolve", "given more than once"));
        }
    }
    let env = envmap_query(&pairs)?;
    let req = IrradianceRequest::new(env.scene, env.units, convolve);
    irradiance(&s, req, true).await
}

/// The answer of `GET /v1/sun`.
#[derive(Serialize)]
struct SunAnswer {
    #[serde(flatten)]
    position: SunPosition,
    /// Unit vector toward the geometric sun in the design frame (+X east, +Y up, −Z north).
    direction: [f64; 3],
    above_horizon: bool,
    algorithm: &'static str,
}

/// `GET /v1/sun`: the sun's geometric and apparent position at a place and time.
pub async fn sun(query: QueryPairs) -> Result<Response, ApiError> {
    let pairs = pairs_of(query)?;
    let known = [
        "latitude_deg",
        "longitude_deg",
        "time",
        "elevation_m",
        "pressure_mbar",
        "temperature_c",
        "delta_t_s",
    ];
    let get = known_pairs(&pairs, &known)?;
    let place =
        sun_place_query(&get)?.ok_or_else(|| ApiError::invalid("latitude_deg", "is required"))?;
    let defaults = SolarConditions::default();
    let opt = |n: &str, d: f64| {
        get(n)
            .map(|v| number(n, v))
            .transpose()
            .map(|v| v.unwrap_or(d))
    };
    let conditions = SolarConditions {
        pressure_mbar: opt("pressure_mbar", defaults.pressure_mbar)?,
        temperature_c: opt("temperature_c", defaults.temperature_c)?,
        delta_t_s: get("delta_t_s")
            .map(|v| number("delta_t_s", v))
            .transpose()?,
    };
    let position = place.position("", conditions)?;
    let g = position.geometric;
    let direction = crate::geometry::direction_from_angles(
        g.zenith_deg.to_radians(),
        g.azimuth_deg.to_radians(),
    );
    Ok(Json(SunAnswer {
        position,
        direction,
        above_horizon: g.zenith_deg < 90.0,
        algorithm: "NREL SPA (Reda & Andreas 2004), ±0.0003°",
    })
    .into_response())
}

/// `GET /`: the preview page.
pub async fn preview() -> Html<&'static str> {
    Html(include_str!("preview.html"))
}

/// `GET /examples/threejs/`: a glossy sphere lit by the service's maps (three.js from a CDN).
pub async fn example_threejs() -> Html<&'static str> {
    Html(include_str!("../../examples/threejs/index.html"))
}
