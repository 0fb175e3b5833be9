//! `skyserve serve`: the HTTP service's flags, parsed into its configuration.

use clap::Args;
use skyserve::server::{self, Config};
use std::time::Duration;

/// Command-line options of `skyserve serve`.
#[derive(Args, Debug, Clone)]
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
    #[arg(long, default_value_t = server::DEFAULT_QUEUE)]
    pub queue: usize,
    /// Widest environment map served (height is width / 2); wider gets 413.
    #[arg(long, default_value_t = server::DEFAULT_MAX_WIDTH)]
    pub max_width: usize,
    /// Largest request body (a number of bytes, or with a KiB/MiB/GiB suffix); larger gets 413.
    #[arg(long, default_value = "8MiB", value_parser = parse_bytes)]
    pub max_body_bytes: u64,
    /// Longest a request may take before it is answered 503: a number of seconds (`30`,
    /// `0.5`) or with a unit (`50ms`, `30s`, `2m`).
    #[arg(long, default_value = "30s", value_parser = parse_duration)]
    pub request_timeout: Duration,
    /// The one origin browsers may call the service from (`https://example.org`)
    /// [default: any origin may GET and POST].
    #[arg(long)]
    pub cors_origin: Option<String>,
    /// Do not build the `earth` preset (balanced quality) in the background at start.
    #[arg(long)]
    pub no_prewarm: bool,
    /// Longest time to receive a request's head (line and headers); then the connection is
    /// closed (slow clients, slowloris).
    #[arg(long, default_value = "10s", value_parser = parse_duration)]
    pub header_read_timeout: Duration,
    /// Longest a connection may move no byte (idle keep-alive); then it is closed. While the
    /// connections near the cap, idle ones get the header-read timeout instead.
    #[arg(long, default_value = "60s", value_parser = parse_duration)]
    pub idle_timeout: Duration,
    /// Most connections open at once (never more than the open-file limit allows, less 64);
    /// one more is answered 503 and closed.
    #[arg(long, default_value_t = server::DEFAULT_MAX_CONNECTIONS)]
    pub max_connections: usize,
    /// After SIGTERM, how long in-flight requests get to finish; then what is left is dropped
    /// (logged) and the process exits 0.
    #[arg(long, default_value = "25s", value_parser = parse_duration)]
    pub shutdown_grace: Duration,
    /// Byte budget of the encoded maps kept for repeated requests (a number, or with a
    /// KiB/MiB/GiB suffix; 0 keeps none).
    #[arg(long, default_value = "256MiB", value_parser = parse_bytes)]
    pub image_cache_bytes: u64,
    /// Byte budget of the distinct maps held by answers not yet read by their clients (slow
    /// readers); a new map over it is answered 503 with Retry-After.
    #[arg(long, default_value = "256MiB", value_parser = parse_bytes)]
    pub flight_bytes: u64,
    /// A Redis server shared by the replicas behind one load balancer
    /// (`redis://HOST:PORT`): a second cache level for LUT sets and maps, and the build lease
    /// that makes a cold herd build once across them [default: none, everything in this
    /// process]. If it is down, slow or full, the replica builds itself.
    #[arg(long, value_parser = parse_store_url)]
    pub store: Option<String>,
    /// How long a set or map written to the store lives there (`7d`, `12h`, `30m`).
    #[arg(long, default_value = "7d", value_parser = parse_duration)]
    pub store_ttl: Duration,
    /// How long a build lease lives unless its holder renews it (every third of it while it
    /// builds): the longest the others wait for a replica that died while building.
    #[arg(long, default_value = "10s", value_parser = parse_duration)]
    pub store_lease: Duration,
}

/// `redis://HOST:PORT` (or `redis://HOST:PORT/DB`), checked without connecting.
fn parse_store_url(s: &str) -> Result<String, String> {
    let t = s.trim();
    if !t.starts_with("redis://") {
        return Err(format!("\"{s}\": expected redis://HOST:PORT"));
    }
    redis::Client::open(t).map_err(|e| format!("\"{s}\": {e}"))?;
    Ok(t.to_string())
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

/// `30` or `0.5` (seconds), `50ms`, `30s`, `2m`; more than zero.
fn parse_duration(s: &str) -> Result<Duration, String> {
    let t = s.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let n: f64 = number
        .parse()
        .map_err(|_| format!("\"{s}\": expected a duration such as 30s, 0.5 or 50ms"))?;
    let seconds = match unit.trim() {
        "" | "s" => n,
        "ms" => n / 1e3,
        "m" | "min" => n * 60.0,
        "h" => n * 3600.0,
        "d" => n * 86400.0,
        other => {
            return Err(format!(
                "\"{s}\": unknown unit \"{other}\" (use ms, s, m, h or d)"
            ));
        }
    };
    Duration::try_from_secs_f64(seconds)
        .ok()
        .filter(|d| !d.is_zero())
        .ok_or_else(|| format!("\"{s}\": must be more than zero"))
}

impl ServeArgs {
    fn config(&self) -> Result<Config, String> {
        let cors_origin = self
            .cors_origin
            .as_deref()
            .map(|o| {
                axum::http::HeaderValue::from_str(o.trim())
                    .map_err(|_| format!("--cors-origin \"{o}\": not a valid origin"))
            })
            .transpose()?;
        Ok(Config {
            addr: self.addr.clone(),
            cache_bytes: usize::try_from(self.cache_bytes).unwrap_or(usize::MAX),
            workers: self.workers.unwrap_or_else(server::default_workers).max(1),
            queue: self.queue,
            max_width: self.max_width,
            max_body_bytes: usize::try_from(self.max_body_bytes).unwrap_or(usize::MAX),
            prewarm: !self.no_prewarm,
            request_timeout: self.request_timeout,
            cors_origin,
            header_read_timeout: self.header_read_timeout,
            idle_timeout: self.idle_timeout,
            max_connections: self.max_connections.max(1),
            shutdown_grace: self.shutdown_grace,
            image_cache_bytes: usize::try_from(self.image_cache_bytes).unwrap_or(usize::MAX),
            flight_bytes: usize::try_from(self.flight_bytes).unwrap_or(usize::MAX),
            store: self.store.clone().map(|url| server::StoreConfig {
                url,
                ttl: self.store_ttl,
                lease: self.store_lease,
            }),
        })
    }
}

/// `skyserve serve`: its own runtime, logs to stderr (`RUST_LOG` filters them, `info` by
/// default), and a clean exit after SIGTERM or Ctrl-C.
pub fn serve(a: ServeArgs) -> Result<(), String> {
    let config = a.config()?;
    let _ = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| format!("tokio runtime: {e}"))?;
    let result = runtime.block_on(server::serve(config));
    // A background build still running (the prewarm, say) is abandoned, not waited for.
    runtime.shutdown_timeout(Duration::from_millis(100));
    result
}
