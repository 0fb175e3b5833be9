//! The HTTP service: axum routes over the LUT cache, the worker pool and the core.
//!
//! The binary turns its flags into a [`Config`]; [`serve`] binds and serves it, [`run`] serves
//! a bound listener until a shutdown future resolves. Handlers are thin (see `handlers`);
//! every error is an [`ApiError`] answered as `application/problem+json`. What is HTTP stays
//! here: status codes, `ETag`s, the `cache` field of answers, and the layers (request log,
//! timeout, CORS, compression) that tower-http provides.

mod aerial;
mod cache;
mod conn;
mod cost;
mod envmap;
mod error;
pub mod extract;
mod flight;
mod handlers;
mod images;
mod layers;
mod lighting;
mod metrics;
mod pool;
mod store;
mod tag;
pub mod version;

pub use cache::{CacheStatus, LutCache};
pub use error::ApiError;
pub use extract::parse_json;
pub use store::StoreConfig;

use crate::atmosphere::{Atmosphere, preset};
use crate::lut::{Domain, LutKey, LutOptions};
use axum::Router;
use axum::extract::DefaultBodyLimit;
use axum::http::{HeaderValue, Method, StatusCode, header};
use axum::middleware::{self};
use axum::routing::{MethodRouter, get, post};
use layers::{
    count, guard, is_json, log_response, method_not_allowed, not_found, request_span, timed_out,
};
use metrics::Metrics;
use pool::WorkPool;
use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tower_http::compression::CompressionLayer;
use tower_http::cors::{AllowOrigin, CorsLayer};
use tower_http::set_header::SetResponseHeaderLayer;
use tower_http::timeout::TimeoutLayer;
use tower_http::trace::TraceLayer;

/// Default byte budget of the image cache: 256 MiB.
pub const DEFAULT_IMAGE_CACHE_BYTES: u64 = 256 << 20;
/// Default `--flight-bytes`: maps held by answers in flight to slow readers.
pub const DEFAULT_FLIGHT_BYTES: u64 = 256 << 20;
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
/// Default longest time to receive a request's head (request line and headers).
pub const DEFAULT_HEADER_READ_TIMEOUT: Duration = Duration::from_secs(10);
/// Default longest time a connection may stay silent (idle keep-alive).
pub const DEFAULT_IDLE_TIMEOUT: Duration = Duration::from_secs(60);
/// Default most connections open at once (never more than the open-file limit allows).
pub const DEFAULT_MAX_CONNECTIONS: usize = 4096;
/// Default time in-flight requests get to finish after SIGTERM (Kubernetes waits 30 s).
pub const DEFAULT_SHUTDOWN_GRACE: Duration = Duration::from_secs(25);
/// Longest request line read; longer is 414.
pub const MAX_URI_BYTES: usize = 8 << 10;
/// Largest request head read (request line and headers); larger is 431.
pub const MAX_HEAD_BYTES: usize = 32 << 10;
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
    /// Longest time to receive a request's head; then the connection is closed.
    pub header_read_timeout: Duration,
    /// Longest a connection may stay silent; then it is closed (see `conn`).
    pub idle_timeout: Duration,
    /// Most connections open at once; one more is answered 503 and closed.
    pub max_connections: usize,
    /// After SIGTERM, how long in-flight requests get to finish; what is left is dropped.
    pub shutdown_grace: Duration,
    /// Byte budget of the encoded maps kept for repeated requests.
    pub image_cache_bytes: usize,
    /// Byte budget of the distinct maps held by answers that clients have not yet read.
    pub flight_bytes: usize,
    /// The store shared by replicas (`--store`): `None` keeps everything in this process.
    pub store: Option<StoreConfig>,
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
            header_read_timeout: DEFAULT_HEADER_READ_TIMEOUT,
            idle_timeout: DEFAULT_IDLE_TIMEOUT,
            max_connections: DEFAULT_MAX_CONNECTIONS,
            shutdown_grace: DEFAULT_SHUTDOWN_GRACE,
            image_cache_bytes: DEFAULT_IMAGE_CACHE_BYTES as usize,
            flight_bytes: DEFAULT_FLIGHT_BYTES as usize,
            store: None,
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
    /// The lane of LUT builds.
    pub pool: Arc<WorkPool>,
    /// The lane of work on sets already built (bakes, encodes, large radiance requests), so
    /// that it never waits behind a build.
    pub bakes: Arc<WorkPool>,
    pub metrics: Arc<Metrics>,
    /// Encoded maps of repeated requests, shared by every client answered them.
    pub images: images::ImageCache,
    /// The byte budget of maps held by answers in flight ([`flight`]).
    pub flight: Arc<flight::Flight>,
    /// The second cache level shared by replicas, if configured.
    pub store: Option<Arc<store::Store>>,
    /// The key of the full set that answers every scene of the prewarmed preset at the
    /// default options ([`AppState::domain_for`]); `None` if the preset is missing.
    full_key: Option<LutKey>,
}

impl AppState {
    /// Which table set answers a scene: decided from the request alone, never from what the
    /// cache holds, so every replica answers the same request with the same bytes (and the
    /// same strong `ETag`). Scenes of the prewarmed preset at the default options are
    /// answered by its full set (one set for every sun, built at start); so are the scenes
    /// whose plan builds the full set anyway ([`crate::lut::Fallback`]: an observer in
    /// space, an optically thick forward lobe), one set for all of them; every other scene
    /// by its own scene set.
    pub fn domain_for(
        &self,
        atmosphere: &Atmosphere,
        options: &LutOptions,
        scene: Domain,
    ) -> Domain {
        let full = LutKey::new(atmosphere, options, &Domain::Full);
        // The prewarmed preset first: it needs no look at the plan.
        let falls_back = || {
            matches!(
                crate::lut::build::plan(atmosphere, scene),
                crate::lut::Strategy::FullInstead(_)
            )
        };
        if self.full_key.as_ref() == Some(&full) || falls_back() {
            Domain::Full
        } else {
            scene
        }
    }
}

/// The atmosphere built at start (and whose scenes the full set answers).
fn prewarm_atmosphere() -> Option<Atmosphere> {
    preset(PREWARM_PRESET).and_then(|p| Atmosphere::new(&p).ok())
}

pub(super) type Shared = Arc<AppState>;

/// Locks a mutex whose holders only run map operations and arithmetic under it: a holder that
/// panicked cannot have left it half-written, so a poisoned lock is taken as it is.
pub(super) fn lock<T>(m: &std::sync::Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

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
        ("GET", "/v1/envmap", get(envmap::envmap_get)),
        ("POST", "/v1/envmap", post(envmap::envmap_post)),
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
        .layer(middleware::from_fn(guard))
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

/// The shared state for a configuration (nothing started yet).
pub fn state(config: Config) -> Shared {
    let metrics = Arc::new(if config.store.is_some() {
        Metrics::with_store()
    } else {
        Metrics::default()
    });
    let store = config.store.clone().and_then(|c| {
        store::Store::open(c, Arc::clone(&metrics))
            .inspect(|s| {
                tracing::info!(
                    store = s.url(),
                    "LUT sets and maps shared through the store"
                )
            })
            .inspect_err(
                |e| tracing::error!(error = %e, "no store: keeping everything in this process"),
            )
            .ok()
    });
    // First guesses of a job's run time, until jobs have run: a build, a bake.
    let pool = WorkPool::new("LUT builds", config.workers, config.queue, 2.0);
    let bakes = WorkPool::new("bakes", config.workers, config.queue, 0.05);
    let images = images::ImageCache::new(config.image_cache_bytes);
    let flight = flight::Flight::new(config.flight_bytes);
    let cache = LutCache::new(
        config.cache_bytes,
        Arc::clone(&pool),
        Arc::clone(&metrics),
        store.clone(),
    );
    let full_key =
        prewarm_atmosphere().map(|a| LutKey::new(&a, &LutOptions::default(), &Domain::Full));
    Arc::new(AppState {
        config,
        cache,
        pool,
        bakes,
        metrics,
        images,
        flight,
        store,
        full_key,
    })
}

/// Builds the `earth` preset at the default (balanced) quality in the background.
fn prewarm(state: &Shared) {
    let cache = Arc::clone(&state.cache);
    tokio::spawn(async move {
        let atmosphere = match prewarm_atmosphere() {
            Some(a) => Arc::new(a),
            None => {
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

/// Serves `listener` until `shutdown` resolves, then lets in-flight requests finish for at
/// most `--shutdown-grace`; what is still open then is dropped, and logged.
pub async fn run(
    config: Config,
    listener: tokio::net::TcpListener,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), String> {
    let state = state(config);
    if state.config.prewarm {
        prewarm(&state);
    }
    let c = &state.config;
    let limits = conn::ConnLimits {
        header_read_timeout: c.header_read_timeout,
        idle_timeout: c.idle_timeout,
        max_connections: c.max_connections,
        shutdown_grace: c.shutdown_grace,
        // hyper's own buffer: somewhat more than the service reads, so the service's limit
        // (a problem naming it) is what a client meets first.
        max_head_bytes: MAX_HEAD_BYTES * 2,
    };
    let metrics = Arc::clone(&state.metrics);
    let left = conn::serve_connections(
        listener,
        router(Arc::clone(&state)),
        limits,
        shutdown,
        move |accepted| {
            if accepted {
                metrics.connections.inc();
            } else {
                metrics.connections_refused.inc();
            }
        },
    )
    .await;
    if left > 0 {
        tracing::warn!(
            connections = left,
            builds_running = state.pool.running(),
            builds_queued = state.pool.queued(),
            "shutdown grace over: dropping what is still open"
        );
    } else {
        tracing::info!("shutdown: every in-flight request finished");
    }
    Ok(())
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
