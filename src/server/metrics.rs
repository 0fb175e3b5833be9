//! The service's metrics, kept and written out (OpenMetrics text) by `prometheus-client`.
//!
//! Every sample name and label set is the one the service has always exposed; a test in
//! `tests/metrics.rs` holds the list.

use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::Histogram;
use prometheus_client::registry::Registry;
use std::sync::Mutex;
use std::sync::atomic::Ordering;

/// Upper bounds of the latency buckets, seconds.
const LATENCY_BUCKETS: [f64; 14] = [
    0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0,
];
/// Upper bounds of the LUT build-time buckets, seconds.
const BUILD_BUCKETS: [f64; 10] = [0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0];

/// The content type of [`Metrics::render`]'s text.
pub const CONTENT_TYPE: &str = "application/openmetrics-text; version=1.0.0; charset=utf-8";

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct RequestLabels {
    method: String,
    route: String,
    status: String,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct RouteLabels {
    method: String,
    route: String,
}

/// Gauges read at scrape time from the cache and the pool.
pub struct Gauges {
    pub cache_bytes: usize,
    pub cache_capacity_bytes: usize,
    pub cache_entries: usize,
    pub builds_in_flight: usize,
    pub workers: usize,
    pub queue_capacity: usize,
    pub running: usize,
    pub queued: usize,
    pub rejected: u64,
    pub flight_bytes: usize,
}

/// The scrape-time values, set just before each exposition.
#[derive(Default)]
struct Sampled {
    rejected: Counter,
    cache_bytes: Gauge,
    cache_capacity_bytes: Gauge,
    cache_entries: Gauge,
    builds_in_flight: Gauge,
    workers: Gauge,
    queue_capacity: Gauge,
    flight_bytes: Gauge,
    running: Gauge,
    queued: Gauge,
}

pub struct Metrics {
    /// Everything below, registered under its exposed name.
    registry: Registry,
    /// (method, route, status) → count.
    requests: Family<RequestLabels, Counter>,
    /// (method, route) → latency.
    latency: Family<RouteLabels, Histogram, fn() -> Histogram>,
    pub cache_hits: Counter,
    pub cache_misses: Counter,
    /// Misses that joined a build already running instead of starting one.
    pub cache_coalesced: Counter,
    pub cache_evictions: Counter,
    /// Sets built but not kept, being larger than the whole cache.
    pub cache_not_kept: Counter,
    pub builds: Counter,
    build_seconds: Histogram,
    /// Time builds waited for a worker (not part of `build_seconds`).
    queue_wait_seconds: Histogram,
    /// Requests whose client left before the answer was made.
    disconnected: Family<RouteLabels, Counter>,
    /// Builds that gave up their place in the queue, every client having left.
    pub builds_abandoned: Counter,
    /// Connections accepted, and refused at the connection cap.
    pub connections: Counter,
    pub connections_refused: Counter,
    /// Images answered from the image cache, and encoded.
    pub image_hits: Counter,
    pub image_misses: Counter,
    /// The shared store's counters (`--store`); exposed only when a store is configured.
    pub store: StoreMetrics,
    /// Held while the scrape-time values are set and written, so two scrapes cannot
    /// interleave.
    sampled: Mutex<Sampled>,
}

fn latency_histogram() -> Histogram {
    Histogram::new(LATENCY_BUCKETS)
}

impl Default for Metrics {
    fn default() -> Self {
        let mut registry = Registry::default();
        let requests = Family::<RequestLabels, Counter>::default();
        let latency: Family<RouteLabels, Histogram, fn() -> Histogram> =
            Family::new_with_constructor(latency_histogram);
        let build_seconds = Histogram::new(BUILD_BUCKETS);
        let queue_wait_seconds = Histogram::new(LATENCY_BUCKETS);
        let disconnected = Family::<RouteLabels, Counter>::default();
        let [
            builds_abandoned,
            connections,
            connections_refused,
            image_hits,
            image_misses,
        ] = std::array::from_fn(|_| Counter::default());
        let [hits, misses, coalesced, evictions, not_kept, builds] =
            std::array::from_fn(|_| Counter::default());
        let sampled = Sampled::default();
        // Counters are registered without `_total`: the encoder appends it.
        registry.register(
            "skyserve_http_requests",
            "HTTP requests answered, by method, route and status",
            requests.clone(),
        );
        registry.register(
            "skyserve_http_request_duration_seconds",
            "Time from request to response head, by method and route",
            latency.clone(),
        );
        for (name, help, c) in [
            (
                "skyserve_lut_cache_hits",
                "LUT lookups answered from the cache",
                &hits,
            ),
            (
                "skyserve_lut_cache_misses",
                "LUT lookups that had to wait for a build (their own or one already running)",
                &misses,
            ),
            (
                "skyserve_lut_cache_coalesced",
                "Misses that joined a build already running (single flight)",
                &coalesced,
            ),
            (
                "skyserve_lut_cache_evictions",
                "LUT sets evicted, least recently used first, to stay within the byte bound",
                &evictions,
            ),
            (
                "skyserve_lut_cache_not_kept",
                "LUT sets served but not kept, being larger than the whole cache",
                &not_kept,
            ),
            ("skyserve_lut_builds", "LUT sets built", &builds),
            (
                "skyserve_work_rejected",
                "Jobs refused with 503 because every worker was busy and the queue full",
                &sampled.rejected,
            ),
        ] {
            registry.register(name, help, c.clone());
        }
        registry.register(
            "skyserve_lut_build_seconds",
            "Wall time of LUT builds, from the moment a worker takes them (queue wait apart)",
            build_seconds.clone(),
        );
        registry.register(
            "skyserve_lut_queue_wait_seconds",
            "Time LUT builds waited for a worker before they started",
            queue_wait_seconds.clone(),
        );
        registry.register(
            "skyserve_http_disconnected",
            "Requests whose client left before the answer was made, by method and route",
            disconnected.clone(),
        );
        for (name, help, c) in [
            (
                "skyserve_lut_builds_abandoned",
                "LUT builds that gave up their place in the queue, every client having left",
                &builds_abandoned,
            ),
            (
                "skyserve_connections",
                "TCP connections accepted",
                &connections,
            ),
            (
                "skyserve_connections_refused",
                "TCP connections answered 503 and closed at the connection cap",
                &connections_refused,
            ),
            (
                "skyserve_image_cache_hits",
                "Maps answered from the image cache (no bake, no encode)",
                &image_hits,
            ),
            (
                "skyserve_image_cache_misses",
                "Maps baked and encoded",
                &image_misses,
            ),
        ] {
            registry.register(name, help, c.clone());
        }
        for (name, help, g) in [
            (
                "skyserve_lut_cache_bytes",
                "Bytes held by the LUT sets in the cache",
                &sampled.cache_bytes,
            ),
            (
                "skyserve_lut_cache_capacity_bytes",
                "The cache's byte bound (--cache-bytes)",
                &sampled.cache_capacity_bytes,
            ),
            (
                "skyserve_lut_cache_entries",
                "LUT sets in the cache",
                &sampled.cache_entries,
            ),
            (
                "skyserve_lut_builds_in_flight",
                "LUT builds running or queued",
                &sampled.builds_in_flight,
            ),
            (
                "skyserve_workers",
                "Heavy jobs that may run at once (--workers)",
                &sampled.workers,
            ),
            (
                "skyserve_work_queue_capacity",
                "Heavy jobs that may wait for a worker (--queue)",
                &sampled.queue_capacity,
            ),
            (
                "skyserve_image_flight_bytes",
                "Bytes of distinct images held by answers not yet read (--flight-bytes)",
                &sampled.flight_bytes,
            ),
            (
                "skyserve_work_running",
                "Heavy jobs (builds, bakes, encodes) running now",
                &sampled.running,
            ),
            (
                "skyserve_work_queued",
                "Heavy jobs waiting for a worker",
                &sampled.queued,
            ),
        ] {
            registry.register(name, help, g.clone());
        }
        Metrics {
            registry,
            requests,
            latency,
            cache_hits: hits,
            cache_misses: misses,
            cache_coalesced: coalesced,
            cache_evictions: evictions,
            cache_not_kept: not_kept,
            builds,
            build_seconds,
            queue_wait_seconds,
            disconnected,
            builds_abandoned,
            connections,
            connections_refused,
            image_hits,
            image_misses,
            store: StoreMetrics::default(),
            sampled: Mutex::new(sampled),
        }
    }
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct KindLabels {
    kind: &'static str,
}

/// What the store (`--store`, the second cache level shared by replicas) did: lookups
/// answered and not, calls that failed, sets refused on reading, bytes moved, the time a set
/// takes to load, and the misses that waited for another replica's build.
pub struct StoreMetrics {
    hits: Family<KindLabels, Counter>,
    misses: Family<KindLabels, Counter>,
    pub errors: Counter,
    pub corrupt: Counter,
    pub read_bytes: Counter,
    pub written_bytes: Counter,
    pub lease_waits: Counter,
    pub load_seconds: Histogram,
}

impl Default for StoreMetrics {
    fn default() -> Self {
        StoreMetrics {
            hits: Family::default(),
            misses: Family::default(),
            errors: Counter::default(),
            corrupt: Counter::default(),
            read_bytes: Counter::default(),
            written_bytes: Counter::default(),
            lease_waits: Counter::default(),
            load_seconds: Histogram::new(LATENCY_BUCKETS),
        }
    }
}

/// What a store lookup was for.
#[derive(Clone, Copy, Debug)]
pub enum StoreKind {
    Lut,
    Image,
}

impl StoreMetrics {
    fn labels(kind: StoreKind) -> KindLabels {
        KindLabels {
            kind: match kind {
                StoreKind::Lut => "lut",
                StoreKind::Image => "image",
            },
        }
    }

    pub fn hit(&self, kind: StoreKind) {
        self.hits.get_or_create(&Self::labels(kind)).inc();
    }

    pub fn miss(&self, kind: StoreKind) {
        self.misses.get_or_create(&Self::labels(kind)).inc();
    }

    fn register(&self, registry: &mut Registry) {
        for kind in [StoreKind::Lut, StoreKind::Image] {
            // Both kinds from the start, so a dashboard sees 0 rather than nothing.
            let _ = self.hits.get_or_create(&Self::labels(kind));
            let _ = self.misses.get_or_create(&Self::labels(kind));
        }
        registry.register(
            "skyserve_store_hits",
            "Store lookups answered (kind: lut sets or images)",
            self.hits.clone(),
        );
        registry.register(
            "skyserve_store_misses",
            "Store lookups that found nothing (kind: lut sets or images)",
            self.misses.clone(),
        );
        for (name, help, c) in [
            (
                "skyserve_store_errors",
                "Store calls that failed or took longer than their timeout (the replica went on without the store)",
                &self.errors,
            ),
            (
                "skyserve_store_corrupt",
                "Stored LUT sets refused on reading (checksum, version, key, length) and deleted",
                &self.corrupt,
            ),
            (
                "skyserve_store_read_bytes",
                "Bytes read from the store",
                &self.read_bytes,
            ),
            (
                "skyserve_store_written_bytes",
                "Bytes written to the store",
                &self.written_bytes,
            ),
            (
                "skyserve_store_lease_waits",
                "LUT misses that waited for another replica's build instead of building",
                &self.lease_waits,
            ),
        ] {
            registry.register(name, help, c.clone());
        }
        registry.register(
            "skyserve_store_load_seconds",
            "Time to fetch a LUT set from the store and check and decode it",
            self.load_seconds.clone(),
        );
    }
}

/// A count as a gauge value (saturating: no count here comes near `i64::MAX`).
fn gauge_value(n: usize) -> i64 {
    i64::try_from(n).unwrap_or(i64::MAX)
}

impl Metrics {
    /// The metrics of a replica with a store: every sample of [`Metrics::default`] and the
    /// store's.
    pub fn with_store() -> Metrics {
        let mut m = Metrics::default();
        m.store.register(&mut m.registry);
        m
    }

    pub fn record_request(&self, method: &str, route: &str, status: u16, seconds: f64) {
        self.requests
            .get_or_create(&RequestLabels {
                method: method.to_string(),
                route: route.to_string(),
                status: status.to_string(),
            })
            .inc();
        self.latency
            .get_or_create(&RouteLabels {
                method: method.to_string(),
                route: route.to_string(),
            })
            .observe(seconds);
    }

    pub fn record_build(&self, seconds: f64) {
        self.builds.inc();
        self.build_seconds.observe(seconds);
    }

    pub fn record_queue_wait(&self, seconds: f64) {
        self.queue_wait_seconds.observe(seconds);
    }

    pub fn record_disconnect(&self, method: &str, route: &str) {
        self.disconnected
            .get_or_create(&RouteLabels {
                method: method.to_string(),
                route: route.to_string(),
            })
            .inc();
    }

    /// The whole exposition, with the scrape-time values of `g`.
    pub fn render(&self, g: &Gauges) -> String {
        // A panic while holding the lock cannot leave a value half-written; carry on.
        let s = self.sampled.lock().unwrap_or_else(|e| e.into_inner());
        s.rejected.inner().store(g.rejected, Ordering::Relaxed);
        for (gauge, v) in [
            (&s.cache_bytes, g.cache_bytes),
            (&s.cache_capacity_bytes, g.cache_capacity_bytes),
            (&s.cache_entries, g.cache_entries),
            (&s.builds_in_flight, g.builds_in_flight),
            (&s.workers, g.workers),
            (&s.queue_capacity, g.queue_capacity),
            (&s.running, g.running),
            (&s.queued, g.queued),
            (&s.flight_bytes, g.flight_bytes),
        ] {
            gauge.set(gauge_value(v));
        }
        let mut out = String::new();
        // Writing into a String cannot fail.
        let _ = prometheus_client::encoding::text::encode(&mut out, &self.registry);
        out
    }
}
