//! The HTTP service: axum routes over the LUT cache, the worker pool and the core.
//!
//! The binary turns its flags into a [`Config`]; [`serve`] binds and serves it, [`run`] serves
//! a bound listener until a shutdown future resolves. Handlers are thin (see `handlers`);
//! every error is an [`ApiError`] answered as `application/problem+json`. What is HTTP stays
//! here: status codes, `ETag`s, the `cache` field of answers, and the layers (request log,
//! timeout, CORS, compression) that tower-http provides.

mod aerial;
mod cache;
mod error;
mod extract;
mod handlers;
mod lighting;
mod metrics;
mod pool;
mod tag;
pub mod version;

pub use cache::{CacheStatus, LutCache};
pub use error::ApiError;
pub use extract::parse_json;

use crate::atmosphere::{Atmosphere, preset};
use crate::lut::{Domain, LutOptions};
use axum::Router;
use axum::extract::{DefaultBodyLimit, MatchedPath, Request};
use axum::http::{HeaderMap, HeaderValue, Method, StatusCode, Version, header};
use axum::middleware::{self, Next};
use axum::response::Response;
use axum::routing::{MethodRouter, get, post};
use metrics::Metrics;
use pool::WorkPool;
use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tower_http::compression::CompressionLayer;
use tower_http::cors::{AllowOrigin, CorsLayer};
use tower_http::set_header::SetResponseHeaderLayer;
use tower_http::timeout::TimeoutLayer;
use tower_http::trace::TraceLayer;

/// Default byte bound of the LUT cache: 512 MiB.
pub const DEFAULT_CACHE_BYTES: u64 = 512 << 20;
/// Default number of heavy jobs that may wait for a worker.
pub const DEFAULT_QUEUE: usize = 64;
/// Default largest request body: 8 MiB (about 180 000 radiance views).
pub const DEFAULT_MAX_BODY_BYTES: usize = 8 << 20;
/// Default widest map served (the map is width × width/2).
pub const DEFAULT_MAX_WIDTH: usize = 4096;
/// Default time a request may take before it is answered 503.
pub const DEFAULT_REQUEST_TIMEOUT: Duration = Duration::from_secs(30);
/// The preset built at start, so the first request for it is answered at once.
pub const PREWARM_PRESET: &str = "earth";

/// What the service needs to know, from the command line or a test.
#[derive(Clone, Debug)]
pub struct Config {
    /// Where [`serve`] listens (port 0 picks a free port).
    pub addr: String,
    pub cache_bytes: usize,
    pub workers: usize,
    pub queue: usize,
    pub max_width: usize,
    pub max_body_bytes: usize,
    pub prewarm: bool,
    /// Longest a request may take; then it is answered 503 (a build it started goes on, and
    /// is cached for the next request).
    pub request_timeout: Duration,
    /// The one origin browsers may call from; `None`: any origin.
    pub cors_origin: Option<HeaderValue>,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            addr: "127.0.0.1:8080".into(),
            cache_bytes: DEFAULT_CACHE_BYTES as usize,
            workers: default_workers(),
            queue: DEFAULT_QUEUE,
            max_width: DEFAULT_MAX_WIDTH,
            max_body_bytes: DEFAULT_MAX_BODY_BYTES,
            prewarm: true,
            request_timeout: DEFAULT_REQUEST_TIMEOUT,
            cors_origin: None,
        }
    }
}

/// One heavy job per CPU.
pub fn default_workers() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// What every handler shares.
pub struct AppState {
    pub config: Config,
    pub cache: Arc<LutCache>,
    pub pool: Arc<WorkPool>,
    pub metrics: Arc<Metrics>,
}

type Shared = Arc<AppState>;

/// Every route the service answers: (method, path, handler). The router is built from this
/// list and the OpenAPI test reads it, so neither can forget a route.
fn routes() -> Vec<(&'static str, &'static str, MethodRouter<Shared>)> {
    vec![
        ("GET", "/healthz", get(handlers::healthz)),
        ("GET", "/metrics", get(handlers::metrics)),
        ("GET", "/v1/version", get(handlers::version)),
        ("GET", "/v1/presets", get(handlers::presets)),
        ("POST", "/v1/luts", post(handlers::luts)),
        ("POST", "/v1/radiance", post(handlers::radiance)),
        ("POST", "/v1/transmittance", post(handlers::transmittance)),
        ("GET", "/v1/envmap", get(handlers::envmap_get)),
        ("POST", "/v1/envmap", post(handlers::envmap_post)),
        ("POST", "/v1/medium", post(aerial::medium)),
        ("POST", "/v1/segments", post(aerial::segments)),
        (
            "POST",
            "/v1/aerial-volume",
            post(aerial::aerial_volume_post),
        ),
        ("GET", "/v1/irradiance", get(lighting::irradiance_get)),
        ("POST", "/v1/irradiance", post(lighting::irradiance_post)),
        ("GET", "/v1/sun", get(lighting::sun)),
        ("GET", "/", get(lighting::preview)),
        ("GET", "/examples/threejs/", get(lighting::example_threejs)),
    ]
}

/// (method, path) of every route served, in the order `routes` lists them.
pub fn route_table() -> Vec<(&'static str, &'static str)> {
    routes().into_iter().map(|(m, p, _)| (m, p)).collect()
}

/// The application: routes, 404/405 as problems, body limit, and the layers every route
/// shares (listed from the innermost out):
///
/// - compression (gzip or br, as the client's `Accept-Encoding` asks) of JSON answers only:
///   maps are already compressed (PNG, EXR) or meant to be read as they are (HDR);
/// - CORS: any origin may `GET` and `POST` unless `--cors-origin` names the one that may;
/// - the request timeout, answered 503 as a problem;
/// - metrics per (method, route, status), then one log line per request;
/// - `Server: skyserve/VERSION` on every answer.
pub fn router(state: Shared) -> Router {
    let mut app = Router::new();
    for (_, path, handler) in routes() {
        app = app.route(path, handler);
    }
    let cors = CorsLayer::new()
        .allow_methods([Method::GET, Method::POST])
        .allow_headers([header::CONTENT_TYPE, header::IF_NONE_MATCH])
        .expose_headers(handlers::EXPOSED_HEADERS)
        .allow_origin(match &state.config.cors_origin {
            // A list, not `exact`: another origin gets no allow header at all.
            Some(origin) => AllowOrigin::list([origin.clone()]),
            None => AllowOrigin::any(),
        });
    let timeout = state.config.request_timeout;
    app.fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(DefaultBodyLimit::max(state.config.max_body_bytes))
        .layer(CompressionLayer::new().compress_when(is_json))
        .layer(cors)
        .layer(TimeoutLayer::with_status_code(
            StatusCode::SERVICE_UNAVAILABLE,
            timeout,
        ))
        .layer(middleware::map_response(move |r| timed_out(r, timeout)))
        .layer(middleware::from_fn_with_state(Arc::clone(&state), count))
        .layer(
            TraceLayer::new_for_http()
                .make_span_with(request_span)
                .on_request(())
                .on_response(log_response)
                .on_failure(()),
        )
        .layer(SetResponseHeaderLayer::overriding(
            header::SERVER,
            HeaderValue::from_static(version::SERVER_HEADER),
        ))
        .with_state(state)
}

/// Compresses JSON answers (`application/json`, `application/problem+json`) and nothing else.
fn is_json(_: StatusCode, _: Version, headers: &HeaderMap, _: &axum::http::Extensions) -> bool {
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
async fn timed_out(r: Response, after: Duration) -> Response {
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
fn route_of(req: &Request) -> String {
    req.extensions()
        .get::<MatchedPath>()
        .map_or("unmatched", |p| p.as_str())
        .to_string()
}

/// The span of a request: its method and route, which its log line carries.
fn request_span(req: &Request) -> tracing::Span {
    tracing::info_span!("request", method = %req.method(), route = %route_of(req))
}

/// One log line per request: status, latency and cache (method and route are the span's).
fn log_response(r: &Response, latency: Duration, _: &tracing::Span) {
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

/// One metrics sample per request: method, route, status, latency.
async fn count(
    axum::extract::State(s): axum::extract::State<Shared>,
    req: Request,
    next: Next,
) -> Response {
    let t0 = Instant::now();
    let method = req.method().to_string();
    let route = route_of(&req);
    let response = next.run(req).await;
    s.metrics.record_request(
        &method,
        &route,
        response.status().as_u16(),
        t0.elapsed().as_secs_f64(),
    );
    response
}

async fn not_found(req: Request) -> ApiError {
    ApiError::NotFound {
        path: req.uri().path().to_string(),
    }
}

async fn method_not_allowed(req: Request) -> ApiError {
    ApiError::MethodNotAllowed {
        method: req.method().to_string(),
        path: req.uri().path().to_string(),
    }
}

/// The shared state for a configuration (nothing started yet).
pub fn state(config: Config) -> Shared {
    let metrics = Arc::new(Metrics::default());
    let pool = WorkPool::new(config.workers, config.queue);
    let cache = LutCache::new(config.cache_bytes, Arc::clone(&pool), Arc::clone(&metrics));
    Arc::new(AppState {
        config,
        cache,
        pool,
        metrics,
    })
}

/// Builds the `earth` preset at the default (balanced) quality in the background.
fn prewarm(state: &Shared) {
    let cache = Arc::clone(&state.cache);
    tokio::spawn(async move {
        let atmosphere = match preset(PREWARM_PRESET).map(|p| Atmosphere::new(&p)) {
            Some(Ok(a)) => Arc::new(a),
            _ => {
                tracing::error!("the {PREWARM_PRESET} preset is missing or invalid");
                return;
            }
        };
        match cache
            .get(atmosphere, LutOptions::default(), Domain::Full)
            .await
        {
            Ok(found) => tracing::info!(
                preset = PREWARM_PRESET,
                build_ms = found.wait_ms,
                "prewarm done: {PREWARM_PRESET} is ready"
            ),
            Err(e) => tracing::warn!(error = %e, "prewarm failed"),
        }
    });
}

/// Serves `listener` until `shutdown` resolves, then lets in-flight requests finish.
pub async fn run(
    config: Config,
    listener: tokio::net::TcpListener,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), String> {
    let state = state(config);
    if state.config.prewarm {
        prewarm(&state);
    }
    axum::serve(listener, router(state))
        .with_graceful_shutdown(shutdown)
        .await
        .map_err(|e| format!("serve: {e}"))
}

/// Resolves on Ctrl-C or SIGTERM.
async fn shutdown_signal() {
    let ctrl_c = async {
        if tokio::signal::ctrl_c().await.is_err() {
            std::future::pending::<()>().await;
        }
    };
    #[cfg(unix)]
    let term = async {
        use tokio::signal::unix::{SignalKind, signal};
        match signal(SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
    tracing::info!("shutting down: finishing in-flight requests");
}

/// Binds `config.addr`, prints the address and a sample `curl` on stdout, and serves until
/// SIGTERM or Ctrl-C, letting in-flight requests finish.
pub async fn serve(config: Config) -> Result<(), String> {
    let listener = tokio::net::TcpListener::bind(&config.addr)
        .await
        .map_err(|e| format!("bind {}: {e}", config.addr))?;
    let addr = listener
        .local_addr()
        .map_err(|e| format!("local address: {e}"))?;
    announce(addr, &config);
    run(config, listener, shutdown_signal()).await
}

/// Prints where the service listens and a request to try.
fn announce(addr: SocketAddr, config: &Config) {
    use std::io::Write;
    let mut shown = addr;
    if shown.ip().is_unspecified() {
        shown.set_ip(std::net::Ipv4Addr::LOCALHOST.into());
    }
    let mut out = std::io::stdout().lock();
    let _ = writeln!(
        out,
        "skyserve listening on http://{addr} (workers {}, queue {}, cache {} MiB{})",
        config.workers,
        config.queue,
        config.cache_bytes >> 20,
        if config.prewarm {
            ", building earth/balanced in the background"
        } else {
            ""
        }
    );
    let _ = writeln!(
        out,
        "try: curl -o sky.png 'http://{shown}/v1/envmap?preset=earth&sun_zenith_deg=60&sun_azimuth_deg=90&width=1024&format=png'"
    );
    let _ = out.flush();
}
