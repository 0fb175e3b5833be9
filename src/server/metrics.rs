//! Counters and histograms, written out by hand in the Prometheus text format (0.0.4).

use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

/// Upper bounds of the latency buckets, seconds.
const LATENCY_BUCKETS: [f64; 14] = [
    0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0,
];
/// Upper bounds of the LUT build-time buckets, seconds.
const BUILD_BUCKETS: [f64; 10] = [0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0];

#[derive(Clone, Debug)]
struct Histogram {
    bounds: &'static [f64],
    counts: Vec<u64>,
    sum: f64,
    count: u64,
}

impl Histogram {
    fn new(bounds: &'static [f64]) -> Histogram {
        Histogram {
            bounds,
            counts: vec![0; bounds.len()],
            sum: 0.0,
            count: 0,
        }
    }

    fn observe(&mut self, v: f64) {
        if let Some(i) = self.bounds.iter().position(|&b| v <= b) {
            self.counts[i] += 1;
        }
        self.sum += v;
        self.count += 1;
    }

    fn write(&self, out: &mut String, name: &str, labels: &str) {
        let sep = if labels.is_empty() { "" } else { "," };
        let mut cumulative = 0;
        for (b, c) in self.bounds.iter().zip(&self.counts) {
            cumulative += c;
            let _ = writeln!(out, "{name}_bucket{{{labels}{sep}le=\"{b}\"}} {cumulative}");
        }
        let _ = writeln!(
            out,
            "{name}_bucket{{{labels}{sep}le=\"+Inf\"}} {}",
            self.count
        );
        let braces = |l: &str| {
            if l.is_empty() {
                String::new()
            } else {
                format!("{{{l}}}")
            }
        };
        let _ = writeln!(out, "{name}_sum{} {}", braces(labels), self.sum);
        let _ = writeln!(out, "{name}_count{} {}", braces(labels), self.count);
    }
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
}

pub struct Metrics {
    /// (method, route, status) → count.
    requests: Mutex<BTreeMap<(String, String, u16), u64>>,
    /// (method, route) → latency.
    latency: Mutex<BTreeMap<(String, String), Histogram>>,
    pub cache_hits: AtomicU64,
    pub cache_misses: AtomicU64,
    /// Misses that joined a build already running instead of starting one.
    pub cache_coalesced: AtomicU64,
    pub cache_evictions: AtomicU64,
    /// Sets built but not kept, being larger than the whole cache.
    pub cache_not_kept: AtomicU64,
    pub builds: AtomicU64,
    build_seconds: Mutex<Histogram>,
}

impl Default for Metrics {
    fn default() -> Self {
        Metrics {
            requests: Mutex::default(),
            latency: Mutex::default(),
            cache_hits: AtomicU64::new(0),
            cache_misses: AtomicU64::new(0),
            cache_coalesced: AtomicU64::new(0),
            cache_evictions: AtomicU64::new(0),
            cache_not_kept: AtomicU64::new(0),
            builds: AtomicU64::new(0),
            build_seconds: Mutex::new(Histogram::new(&BUILD_BUCKETS)),
        }
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    // A panic while holding a metrics lock cannot leave a count half-written; carry on.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// Escapes a label value (backslash, quote, newline).
fn label(v: &str) -> String {
    v.replace('\\', "\\\\")
        .replace('"', "\\\"")
        .replace('\n', "\\n")
}

impl Metrics {
    pub fn record_request(&self, method: &str, route: &str, status: u16, seconds: f64) {
        *lock(&self.requests)
            .entry((method.to_string(), route.to_string(), status))
            .or_insert(0) += 1;
        lock(&self.latency)
            .entry((method.to_string(), route.to_string()))
            .or_insert_with(|| Histogram::new(&LATENCY_BUCKETS))
            .observe(seconds);
    }

    pub fn record_build(&self, seconds: f64) {
        self.builds.fetch_add(1, Ordering::Relaxed);
        lock(&self.build_seconds).observe(seconds);
    }

    /// The whole exposition.
    pub fn render(&self, g: &Gauges) -> String {
        let mut out = String::new();
        let head = |out: &mut String, name: &str, kind: &str, help: &str| {
            let _ = writeln!(out, "# HELP {name} {help}");
            let _ = writeln!(out, "# TYPE {name} {kind}");
        };
        head(
            &mut out,
            "skyserve_http_requests_total",
            "counter",
            "HTTP requests answered, by method, route and status.",
        );
        for ((m, r, s), n) in lock(&self.requests).iter() {
            let _ = writeln!(
                out,
                "skyserve_http_requests_total{{method=\"{}\",route=\"{}\",status=\"{s}\"}} {n}",
                label(m),
                label(r)
            );
        }
        head(
            &mut out,
            "skyserve_http_request_duration_seconds",
            "histogram",
            "Time from request to response head, by method and route.",
        );
        for ((m, r), h) in lock(&self.latency).iter() {
            let labels = format!("method=\"{}\",route=\"{}\"", label(m), label(r));
            h.write(&mut out, "skyserve_http_request_duration_seconds", &labels);
        }
        let counters: [(&str, &str, u64); 7] = [
            (
                "skyserve_lut_cache_hits_total",
                "LUT lookups answered from the cache.",
                self.cache_hits.load(Ordering::Relaxed),
            ),
            (
                "skyserve_lut_cache_misses_total",
                "LUT lookups that had to wait for a build (their own or one already running).",
                self.cache_misses.load(Ordering::Relaxed),
            ),
            (
                "skyserve_lut_cache_coalesced_total",
                "Misses that joined a build already running (single flight).",
                self.cache_coalesced.load(Ordering::Relaxed),
            ),
            (
                "skyserve_lut_cache_evictions_total",
                "LUT sets evicted, least recently used first, to stay within the byte bound.",
                self.cache_evictions.load(Ordering::Relaxed),
            ),
            (
                "skyserve_lut_cache_not_kept_total",
                "LUT sets served but not kept, being larger than the whole cache.",
                self.cache_not_kept.load(Ordering::Relaxed),
            ),
            (
                "skyserve_lut_builds_total",
                "LUT sets built.",
                self.builds.load(Ordering::Relaxed),
            ),
            (
                "skyserve_work_rejected_total",
                "Jobs refused with 503 because every worker was busy and the queue full.",
                g.rejected,
            ),
        ];
        for (name, help, v) in counters {
            head(&mut out, name, "counter", help);
            let _ = writeln!(out, "{name} {v}");
        }
        head(
            &mut out,
            "skyserve_lut_build_seconds",
            "histogram",
            "Wall time of LUT builds.",
        );
        lock(&self.build_seconds).write(&mut out, "skyserve_lut_build_seconds", "");
        let gauges: [(&str, &str, usize); 8] = [
            (
                "skyserve_lut_cache_bytes",
                "Bytes held by the LUT sets in the cache.",
                g.cache_bytes,
            ),
            (
                "skyserve_lut_cache_capacity_bytes",
                "The cache's byte bound (--cache-bytes).",
                g.cache_capacity_bytes,
            ),
            (
                "skyserve_lut_cache_entries",
                "LUT sets in the cache.",
                g.cache_entries,
            ),
            (
                "skyserve_lut_builds_in_flight",
                "LUT builds running or queued.",
                g.builds_in_flight,
            ),
            (
                "skyserve_workers",
                "Heavy jobs that may run at once (--workers).",
                g.workers,
            ),
            (
                "skyserve_work_queue_capacity",
                "Heavy jobs that may wait for a worker (--queue).",
                g.queue_capacity,
            ),
            (
                "skyserve_work_running",
                "Heavy jobs (builds, bakes, encodes) running now.",
                g.running,
            ),
            (
                "skyserve_work_queued",
                "Heavy jobs waiting for a worker.",
                g.queued,
            ),
        ];
        for (name, help, v) in gauges {
            head(&mut out, name, "gauge", help);
            let _ = writeln!(out, "{name} {v}");
        }
        out
    }
}
