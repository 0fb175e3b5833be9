//! `GET` and `POST /v1/envmap`: the map of a scene, from the image cache or baked from its
//! table set, with its ETag, cache headers and timings.

use super::AppState;
use super::cache::CacheStatus;
use super::cost;
use super::error::ApiError;
use super::extract::{ApiJson, envmap_query, in_query_terms};
use super::flight;
use super::handlers::{
    IMAGE_CACHE_CONTROL, X_SKY_BAKE_MS, X_SKY_BUILD_MS, X_SKY_CACHE, X_SKY_ENCODE_MS, X_SKY_ORDERS,
    X_SKY_ORIGINAL_BUILD_MS, X_SKY_PLAN, header_text,
};
use super::images::Image;
use super::tag::envmap_etag;
use crate::bake::layout::{bake_layout, encode_baked};
use crate::bake::request::{EnvmapRequest, ValidEnvmapRequest};
use axum::extract::{Query, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use std::sync::Arc;
use std::time::Instant;

type Shared = State<Arc<AppState>>;

/// `GET /v1/envmap`: the query names the same scene as the JSON body of `POST /v1/envmap`.
pub async fn envmap_get(
    State(s): Shared,
    method: axum::http::Method,
    headers: HeaderMap,
    query: Result<Query<Vec<(String, String)>>, axum::extract::rejection::QueryRejection>,
) -> Result<Response, ApiError> {
    let Query(pairs) = query.map_err(|e| ApiError::Malformed {
        detail: format!("query string: {}", e.body_text()),
    })?;
    let req = envmap_query(&pairs)?;
    let valid = validate_envmap(&req, s.config.max_width).map_err(in_query_terms)?;
    if method == axum::http::Method::HEAD {
        return Ok(super::lighting::head_of_map(&headers, &valid));
    }
    envmap(&s, &headers, valid).await
}

/// `POST /v1/envmap`.
pub async fn envmap_post(
    State(s): Shared,
    headers: HeaderMap,
    ApiJson(req): ApiJson<EnvmapRequest>,
) -> Result<Response, ApiError> {
    let valid = validate_envmap(&req, s.config.max_width)?;
    envmap(&s, &headers, valid).await
}

/// The core's rules, then the service's own limit: a map wider than `--max-width` is 413.
fn validate_envmap(req: &EnvmapRequest, max_width: usize) -> Result<ValidEnvmapRequest, ApiError> {
    let valid = req.validate()?;
    super::lighting::check_face_size(&valid, max_width)?;
    cost::check(&valid.scene.atmosphere, &valid.scene.options)?;
    if valid.width > max_width {
        return Err(ApiError::TooLarge {
            field: Some("width".into()),
            detail: format!(
                "width: {} is larger than the limit of {max_width} ({max_width}×{})",
                valid.width,
                max_width / 2
            ),
        });
    }
    Ok(valid)
}

/// Whether `If-None-Match` holds `etag` (weak comparison, RFC 9110 §13.1.2) or `*`.
fn not_modified(headers: &HeaderMap, etag: &str) -> bool {
    headers
        .get_all(header::IF_NONE_MATCH)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .map(str::trim)
        .any(|t| t == "*" || t.strip_prefix("W/").unwrap_or(t) == etag)
}

/// Finds the LUT set, bakes and encodes the map on a worker, and answers the image.
async fn envmap(
    s: &AppState,
    headers: &HeaderMap,
    valid: ValidEnvmapRequest,
) -> Result<Response, ApiError> {
    let tag = envmap_etag(&valid);
    let etag = header_text(&tag);
    let cache_control = HeaderValue::from_static(IMAGE_CACHE_CONTROL);
    if not_modified(headers, &tag) {
        return Ok((
            StatusCode::NOT_MODIFIED,
            [(header::ETAG, etag), (header::CACHE_CONTROL, cache_control)],
        )
            .into_response());
    }
    // Claimed before any work: refused here, a map costs nothing.
    let ticket = s.flight.admit(&tag, flight::estimate(&valid))?;
    let domain = s.domain_for(
        &valid.scene.atmosphere,
        &valid.scene.options,
        valid.scene.domain(),
    );
    let atmosphere = Arc::clone(&valid.scene.atmosphere);
    let options = valid.scene.options;
    let ValidEnvmapRequest {
        scene,
        width,
        format,
        exposure,
        layout,
        file_stem,
        exr,
        ..
    } = valid;
    let key = &tag;
    let make = || async move {
        // Another replica (or this one, before a restart) may have made it already.
        if let Some(store) = &s.store
            && let Some(image) = store.load_image(key).await
        {
            return Ok(image);
        }
        let found = s.cache.get(atmosphere, options, domain).await?;
        let lut = Arc::clone(&found.lut);
        let (bytes, bake_ms, encode_ms) = s
            .bakes
            .try_admit()?
            .run(move || {
                let t0 = Instant::now();
                let map = bake_layout(&lut, &scene, layout, width);
                let t1 = Instant::now();
                let bytes = encode_baked(&map, format, exposure, exr);
                let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3;
                bytes.map(|b| (b, ms(t1 - t0), ms(t1.elapsed())))
            })
            .await?
            .map_err(|e| ApiError::internal(format!("encoding the image failed: {e}")))?;
        let lut = &found.lut;
        Ok(Image {
            bytes: bytes.into(),
            plan: lut.plan.summary(),
            orders: lut.orders.orders_computed,
            original_build_ms: lut.timing_ms.total,
            lut_status: found.status,
            // This request's own wait for a build: none on a hit.
            lut_build_ms: match found.status {
                CacheStatus::Hit => 0.0,
                CacheStatus::Miss => lut.timing_ms.total,
            },
            bake_ms,
            encode_ms,
            from_store: false,
        })
    };
    let (image, image_hit) = s.images.get_or_make(&tag, make).await?;
    ticket.settle(image.bytes.len());
    if let Some(store) = &s.store
        && !image_hit
        && !image.from_store
    {
        // Made here: the fleet gets it too, after this answer.
        let (store, image, tag) = (Arc::clone(store), Arc::clone(&image), tag.clone());
        tokio::spawn(async move { store.save_image(&tag, &image).await });
    }
    if image_hit {
        s.metrics.image_hits.inc();
    } else {
        s.metrics.image_misses.inc();
    }
    // An image from the image cache: no set looked up, nothing built, baked or encoded.
    let (status, build_ms, bake_ms, encode_ms) = if image_hit {
        (CacheStatus::Hit, 0.0, 0.0, 0.0)
    } else {
        (
            image.lut_status,
            image.lut_build_ms,
            image.bake_ms,
            image.encode_ms,
        )
    };
    let extension = format.name();
    let h = [
        (
            header::CONTENT_TYPE,
            HeaderValue::from_static(format.content_type()),
        ),
        (header::ETAG, etag),
        (header::CACHE_CONTROL, cache_control),
        (
            header::CONTENT_DISPOSITION,
            header_text(&format!("inline; filename=\"{file_stem}.{extension}\"")),
        ),
        (X_SKY_CACHE, HeaderValue::from_static(status.name())),
        (X_SKY_PLAN, header_text(&image.plan)),
        (X_SKY_ORDERS, HeaderValue::from(image.orders)),
        (X_SKY_BUILD_MS, header_text(&format!("{build_ms:.1}"))),
        (
            X_SKY_ORIGINAL_BUILD_MS,
            header_text(&format!("{:.1}", image.original_build_ms)),
        ),
        (X_SKY_BAKE_MS, header_text(&format!("{bake_ms:.1}"))),
        (X_SKY_ENCODE_MS, header_text(&format!("{encode_ms:.1}"))),
    ];
    // The body shares the cached buffer (a reference count, not a copy) and holds the ticket
    // until hyper drops the last of it.
    let bytes = ticket.body(image.bytes.clone());
    Ok((h, bytes).into_response())
}
