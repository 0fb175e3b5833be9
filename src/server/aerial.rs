//! The medium for ray tracers over HTTP: `POST /v1/medium`, `POST /v1/segments`,
//! `POST /v1/aerial-volume` (the physics is in `render::aerial`, `render::froxel` and
//! `lut::aerial`).

use super::AppState;
use super::cache::Found;
use super::cost;
use super::error::ApiError;
use super::extract::ApiJson;
use super::handlers::{Cached, X_SKY_CACHE, X_SKY_PLAN, cache_header, header_text};
use crate::lut::Domain;
use crate::render::aerial::{
    MediumAnswer, MediumDescriptionRequest, SegmentsRequest, segments_answer,
};
use crate::render::froxel::{AerialVolumeRequest, Froxels, aerial_volume, encode_volume};
use crate::render::request::Scene;
use axum::Json;
use axum::extract::State;
use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};
use std::sync::Arc;

type Shared = State<Arc<AppState>>;

/// Segments answered on the request's own task; more go to the work pool.
const INLINE_SEGMENTS: usize = 512;

/// The full set of a scene's atmosphere and options, once the request's cost is allowed.
async fn full_set(s: &AppState, scene: &Scene) -> Result<Found, ApiError> {
    cost::check(&scene.atmosphere, &scene.options)?;
    s.cache
        .get(Arc::clone(&scene.atmosphere), scene.options, Domain::Full)
        .await
}

/// `POST /v1/medium`: coefficients at altitudes; nothing is built.
pub async fn medium(
    ApiJson(req): ApiJson<MediumDescriptionRequest>,
) -> Result<Json<MediumAnswer>, ApiError> {
    Ok(Json(req.answer()?))
}

/// `POST /v1/segments`: aerial perspective along segments, from the full set: its order loop
/// holds orders ≥ 2 along short and horizontal segments closer to the reference than a scene
/// plan's transfer series does (docs/accuracy.md, "Aerial perspective"), and one set serves
/// every observer and sun of a renderer's frame.
pub async fn segments(
    State(s): Shared,
    ApiJson(req): ApiJson<SegmentsRequest>,
) -> Result<Response, ApiError> {
    let valid = req.validate()?;
    let found = full_set(&s, &valid.scene).await?;
    let (lut, wait_ms) = (Arc::clone(&found.lut), found.wait_ms);
    let small = valid.segments.len() <= INLINE_SEGMENTS;
    let ans = s
        .bakes
        .run_unless_small(small, move || segments_answer(&valid, &lut, wait_ms))
        .await?;
    let ans = Cached::new(ans, &found);
    Ok(([(X_SKY_CACHE, cache_header(&found))], Json(ans)).into_response())
}

/// `POST /v1/aerial-volume`: a froxel volume for one camera, as the header's length (u32
/// little-endian), the header (JSON) and the samples (f32 little-endian). Its set is decided
/// from the request as a map's is ([`AppState::domain_for`](super::AppState::domain_for)):
/// the prewarmed preset's full set, else the camera's own scene set (tens of ms to build for
/// a thin sky instead of seconds; its orders ≥ 2 are the transfer series', docs/accuracy.md,
/// "Aerial perspective"). Each view is integrated once, its depths read as running sums.
pub async fn aerial_volume_post(
    State(s): Shared,
    ApiJson(req): ApiJson<AerialVolumeRequest>,
) -> Result<Response, ApiError> {
    let valid = req.validate()?;
    let scene = &valid.scene;
    cost::check(&scene.atmosphere, &scene.options)?;
    let domain = s.domain_for(&scene.atmosphere, &scene.options, scene.domain());
    let found = s
        .cache
        .get(Arc::clone(&scene.atmosphere), scene.options, domain)
        .await?;
    let lut = Arc::clone(&found.lut);
    let body = s
        .bakes
        .run_unless_small(false, move || {
            let (header, data) = aerial_volume(&valid, &lut, Froxels::Columns);
            encode_volume(&header, &data)
        })
        .await?;
    Ok((
        [
            (
                header::CONTENT_TYPE,
                HeaderValue::from_static("application/octet-stream"),
            ),
            (X_SKY_CACHE, cache_header(&found)),
            (X_SKY_PLAN, header_text(&found.lut.plan.summary())),
        ],
        body,
    )
        .into_response())
}
