//! The middleware every route shares, in the order the router applies it: what is
//! compressed, the timeout's answer, the request log, the metrics per route, the guard on the
//! request's head, and the problems for 404 and 405.

use super::{ApiError, MAX_HEAD_BYTES, MAX_URI_BYTES, Shared, conn, handlers};
use axum::extract::{MatchedPath, Request};
use axum::http::{HeaderMap, HeaderValue, StatusCode, Version, header};
use axum::middleware::Next;
use axum::response::Response;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Compresses JSON answers (`application/json`, `application/problem+json`) and nothing else.
pub(super) fn is_json(
    _: StatusCode,
    _: Version,
    headers: &HeaderMap,
    _: &axum::http::Extensions,
) -> bool {
    headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .and_then(|ct| ct.split(';').next())
        .is_some_and(|essence| {
            let essence = essence.trim();
            essence == "application/json" || essence.ends_with("+json")
        })
}

/// The timeout layer answers an empty 503; the service answers problems.
pub(super) async fn timed_out(r: Response, after: Duration) -> Response {
    let empty_503 = r.status() == StatusCode::SERVICE_UNAVAILABLE
        && !r.headers().contains_key(header::CONTENT_TYPE);
    if empty_503 {
        use axum::response::IntoResponse;
        ApiError::Timeout { after }.into_response()
    } else {
        r
    }
}

/// The route pattern, never the raw path, so metrics and logs stay bounded whatever clients
/// send.
pub(super) fn route_of(req: &Request) -> String {
    req.extensions()
        .get::<MatchedPath>()
        .map_or("unmatched", |p| p.as_str())
        .to_string()
}

/// The span of a request: its method and route, which its log line carries.
pub(super) fn request_span(req: &Request) -> tracing::Span {
    tracing::info_span!("request", method = %req.method(), route = %route_of(req))
}

/// One log line per request: status, latency and cache (method and route are the span's).
pub(super) fn log_response(r: &Response, latency: Duration, _: &tracing::Span) {
    let cache = r
        .headers()
        .get(handlers::X_SKY_CACHE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("-");
    tracing::info!(
        status = r.status().as_u16(),
        latency_ms = format_args!("{:.2}", latency.as_secs_f64() * 1e3),
        %cache,
        "answered"
    );
}

/// One metrics sample per request: method, route, status, latency. A request whose client
/// left before the answer was made (its future dropped) is counted and logged as such
/// (`skyserve_http_disconnected_total`, and status 499 in `skyserve_http_requests_total`, as
/// nginx names it).
pub(super) async fn count(
    axum::extract::State(s): axum::extract::State<Shared>,
    req: Request,
    next: Next,
) -> Response {
    struct Pending {
        state: Shared,
        method: String,
        route: String,
        t0: Instant,
        done: bool,
    }
    impl Drop for Pending {
        fn drop(&mut self) {
            if !self.done {
                let seconds = self.t0.elapsed().as_secs_f64();
                self.state
                    .metrics
                    .record_disconnect(&self.method, &self.route);
                self.state
                    .metrics
                    .record_request(&self.method, &self.route, 499, seconds);
                tracing::info!(
                    method = %self.method,
                    route = %self.route,
                    latency_ms = format_args!("{:.2}", seconds * 1e3),
                    "client left before the answer"
                );
            }
        }
    }
    let mut pending = Pending {
        state: Arc::clone(&s),
        method: req.method().to_string(),
        route: route_of(&req),
        t0: Instant::now(),
        done: false,
    };
    let response = next.run(req).await;
    pending.done = true;
    s.metrics.record_request(
        &pending.method,
        &pending.route,
        response.status().as_u16(),
        pending.t0.elapsed().as_secs_f64(),
    );
    response
}

/// Refuses what must not reach a route: a request with both `Content-Length` and
/// `Transfer-Encoding` (RFC 9112 §6.1: a request-smuggling form a proxy in front may frame
/// otherwise; the connection is closed after the answer), a request line longer than
/// [`MAX_URI_BYTES`] (414) and headers larger than [`MAX_HEAD_BYTES`] (431), each a problem.
pub(super) async fn guard(req: Request, next: Next) -> Response {
    use axum::response::IntoResponse;
    let h = req.headers();
    let both = h.contains_key(header::CONTENT_LENGTH) && h.contains_key(header::TRANSFER_ENCODING);
    if both || req.extensions().get::<conn::BothLengths>().is_some() {
        let mut r = ApiError::Malformed {
            detail: "a request may not have both Content-Length and Transfer-Encoding".into(),
        }
        .into_response();
        r.headers_mut()
            .insert(header::CONNECTION, HeaderValue::from_static("close"));
        return r;
    }
    let uri_len = req.uri().path_and_query().map_or(0, |p| p.as_str().len());
    if uri_len > MAX_URI_BYTES {
        return ApiError::UriTooLong.into_response();
    }
    let head: usize = h.iter().map(|(k, v)| k.as_str().len() + v.len() + 4).sum();
    if head + uri_len > MAX_HEAD_BYTES {
        return ApiError::HeadersTooLarge.into_response();
    }
    next.run(req).await
}

pub(super) async fn not_found(req: Request) -> ApiError {
    ApiError::NotFound {
        path: req.uri().path().to_string(),
    }
}

pub(super) async fn method_not_allowed(req: Request) -> ApiError {
    ApiError::MethodNotAllowed {
        method: req.method().to_string(),
        path: req.uri().path().to_string(),
    }
}
