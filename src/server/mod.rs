//! The HTTP service: axum routes over the LUT cache, the worker pool and the core.
//!
//! `serve` parses nothing itself: [`ServeArgs`] becomes a [`Config`], [`run`] serves a bound
//! listener until a shutdown future resolves. Handlers are thin (see `handlers`); every error
//! is an [`ApiError`] answered as `application/problem+json`.

mod cache;
mod error;
mod extract;
mod handlers;
mod metrics;
mod pool;

pub use cache::{CacheStatus, LutCache};
pub use error::ApiError;
pub use extract::parse_json;

use crate::atmosphere::{Atmosphere, preset};
use crate::bake::request::DEFAULT_MAX_WIDTH;
use crate::lut::{Domain, LutOptions};
use axum::Router;
use axum::extract::{DefaultBodyLimit, MatchedPath, Request};
use axum::middleware::{self, Next};
use axum::response::Response;
use axum::routing::{MethodRouter, get, post};
use metrics::Metrics;
use pool::WorkPool;
use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Default byte bound of the LUT cache: 512 MiB.
pub const DEFAULT_CACHE_BYTES: u64 = 512 << 20;
/// Default number of heavy jobs that may wait for a worker.
pub const DEFAULT_QUEUE: usize = 64;
/// Default largest request body: 8 MiB (about 180 000 radiance views).
pub const DEFAULT_MAX_BODY_BYTES: usize = 8 << 20;
/// The preset built at start, so the first request for it is answered at once.
pub const PREWARM_PRESET: &str = "earth";

/// Command-line options of `skyserve serve`.
#[derive(clap::Args, Debug, Clone)]
pub struct ServeArgs {
    /// Address to listen on (port 0 picks a free port; the address is printed).
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub addr: String,
    /// Byte bound of the LUT cache (a number, or with a KiB/MiB/GiB suffix).
    #[arg(long, default_value = "512MiB", value_parser = parse_bytes)]
    pub cache_bytes: u64,
    /// Heavy jobs (LUT builds, bakes, encodes) that may run at once [default: CPU count].
    #[arg(long)]
    pub workers: Option<usize>,
    /// Heavy jobs that may wait for a worker; beyond that requests get 503 with Retry-After.
    #[arg(long, default_value_t = DEFAULT_QUEUE)]
    pub queue: usize,
    /// Widest environment map served (height is width / 2); wider gets 413.
    #[arg(long, default_value_t = DEFAULT_MAX_WIDTH)]
    pub max_width: usize,
    /// Largest request body, bytes; larger gets 413.
    #[arg(long, default_value_t = DEFAULT_MAX_BODY_BYTES)]
    pub max_body_bytes: usize,
    /// Do not build the `earth` preset (balanced quality) in the background at start.
    #[arg(long)]
    pub no_prewarm: bool,
}

/// `512`, `64KiB`, `512MiB`, `2GiB` (also K/M/G, KB/MB/GB as binary multiples).
fn parse_bytes(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let split = t.find(|c: char| !c.is_ascii_digit()).unwrap_or(t.len());
    let (digits, unit) = t.split_at(split);
    let n: u64 = digits
        .parse()
        .map_err(|_| format!("\"{s}\": expected a number of bytes such as 536870912 or 512MiB"))?;
    let shift = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 0,
        "k" | "kb" | "kib" => 10,
        "m" | "mb" | "mib" => 20,
        "g" | "gb" | "gib" => 30,
        other => {
            return Err(format!(
                "\"{s}\": unknown unit \"{other}\" (use KiB, MiB or GiB)"
            ));
        }
    };
    n.checked_mul(1u64 << shift)
        .ok_or_else(|| format!("\"{s}\": too large"))
}

/// What the service needs to know, from the command line or a test.
#[derive(Clone, Debug)]
pub struct Config {
    pub cache_bytes: usize,
    pub workers: usize,
    pub queue: usize,
    pub max_width: usize,
    pub max_body_bytes: usize,
    pub prewarm: bool,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            cache_bytes: DEFAULT_CACHE_BYTES as usize,
            workers: default_workers(),
            queue: DEFAULT_QUEUE,
            max_width: DEFAULT_MAX_WIDTH,
            max_body_bytes: DEFAULT_MAX_BODY_BYTES,
            prewarm: true,
        }
    }
}

fn default_workers() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

impl From<&ServeArgs> for Config {
    fn from(a: &ServeArgs) -> Config {
        Config {
            cache_bytes: usize::try_from(a.cache_bytes).unwrap_or(usize::MAX),
            workers: a.workers.unwrap_or_else(default_workers).max(1),
            queue: a.queue,
            max_width: a.max_width,
            max_body_bytes: a.max_body_bytes,
            prewarm: !a.no_prewarm,
        }
    }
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
        ("GET", "/v1/presets", get(handlers::presets)),
        ("POST", "/v1/luts", post(handlers::luts)),
        ("POST", "/v1/radiance", post(handlers::radiance)),
        ("POST", "/v1/transmittance", post(handlers::transmittance)),
        ("GET", "/v1/envmap", get(handlers::envmap_get)),
        ("POST", "/v1/envmap", post(handlers::envmap_post)),
    ]
}

/// (method, path) of every route served, in the order `routes` lists them.
pub fn route_table() -> Vec<(&'static str, &'static str)> {
    routes().into_iter().map(|(m, p, _)| (m, p)).collect()
}

/// The application: routes, 404/405 as problems, body limit, and the request log/metrics.
pub fn router(state: Shared) -> Router {
    let mut app = Router::new();
    for (_, path, handler) in routes() {
        app = app.route(path, handler);
    }
    app.fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(DefaultBodyLimit::max(state.config.max_body_bytes))
        .layer(middleware::from_fn_with_state(Arc::clone(&state), observe))
        .with_state(state)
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

/// One log line and one metrics sample per request: method, route, status, latency, cache.
async fn observe(
    axum::extract::State(s): axum::extract::State<Shared>,
    req: Request,
    next: Next,
) -> Response {
    let t0 = Instant::now();
    let method = req.method().to_string();
    // The route pattern, never the raw path, so metrics stay bounded whatever clients send.
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .map_or("unmatched", |p| p.as_str())
        .to_string();
    let response = next.run(req).await;
    let seconds = t0.elapsed().as_secs_f64();
    let status = response.status().as_u16();
    let cache = response
        .headers()
        .get(handlers::X_SKY_CACHE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("-");
    s.metrics.record_request(&method, &route, status, seconds);
    tracing::info!(
        %method,
        %route,
        status,
        latency_ms = format_args!("{:.2}", seconds * 1e3),
        %cache,
        "request"
    );
    response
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

/// `skyserve serve`: its own runtime, logs to stderr, the address and a sample `curl` on
/// stdout, and a clean exit after SIGTERM or Ctrl-C.
pub fn serve(a: ServeArgs) -> Result<(), String> {
    let _ = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
    let config = Config::from(&a);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| format!("tokio runtime: {e}"))?;
    let result = runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(&a.addr)
            .await
            .map_err(|e| format!("bind {}: {e}", a.addr))?;
        let addr = listener
            .local_addr()
            .map_err(|e| format!("local address: {e}"))?;
        announce(addr, &config);
        run(config, listener, shutdown_signal()).await
    });
    // A background build still running (the prewarm, say) is abandoned, not waited for.
    runtime.shutdown_timeout(Duration::from_millis(100));
    result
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
