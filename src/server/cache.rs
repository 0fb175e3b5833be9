//! The LUT cache: built sets keyed by [`LutKey`] (canonical atmosphere, options, domain),
//! bounded by bytes, least recently used out first, with single-flight builds.
//!
//! Built on the `lru` crate rather than `moka`: the bound is in bytes of the sets themselves
//! (known only after a build), the single flight must go through the worker pool so a build
//! can be refused with 503, and the whole policy fits in one mutex-guarded map — `moka` would
//! bring a second eviction policy and its own threads for what fits in a hundred lines.
//!
//! Single flight: a miss registers a pending build (a `watch` channel) under the lock, so
//! every later request for the same key joins it instead of starting another. The build runs
//! in its own task, so it completes (and is cached) even if every client that asked for it
//! goes away.

use super::error::ApiError;
use super::metrics::Metrics;
use super::pool::WorkPool;
use crate::atmosphere::Atmosphere;
use crate::lut::{Domain, LutKey, LutOptions, LutSet};
use lru::LruCache;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Instant;
use tokio::sync::watch;

/// How a lookup was answered.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CacheStatus {
    /// The set was in the cache.
    Hit,
    /// The set had to be built (by this request or one it joined).
    Miss,
}

impl CacheStatus {
    pub fn name(self) -> &'static str {
        match self {
            CacheStatus::Hit => "hit",
            CacheStatus::Miss => "miss",
        }
    }
}

/// A set found or built.
pub struct Found {
    pub lut: Arc<LutSet>,
    pub status: CacheStatus,
    /// Time this request waited for the set, ms (≈ 0 on a hit).
    pub wait_ms: f64,
}

type Outcome = Result<Arc<LutSet>, ApiError>;

struct Inner {
    sets: LruCache<LutKey, Arc<LutSet>>,
    bytes: usize,
    pending: HashMap<LutKey, watch::Receiver<Option<Outcome>>>,
}

pub struct LutCache {
    inner: Mutex<Inner>,
    capacity: usize,
    pool: Arc<WorkPool>,
    metrics: Arc<Metrics>,
}

/// What a lookup found under the lock.
enum Step {
    Ready(Arc<LutSet>),
    Wait(watch::Receiver<Option<Outcome>>),
}

impl LutCache {
    pub fn new(capacity: usize, pool: Arc<WorkPool>, metrics: Arc<Metrics>) -> Arc<LutCache> {
        Arc::new(LutCache {
            inner: Mutex::new(Inner {
                sets: LruCache::unbounded(),
                bytes: 0,
                pending: HashMap::new(),
            }),
            capacity,
            pool,
            metrics,
        })
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        // Nothing under this lock panics (map operations and arithmetic only); if something
        // ever did, the map is still consistent, so keep serving.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// (bytes held, sets held, builds pending).
    pub fn usage(&self) -> (usize, usize, usize) {
        let g = self.lock();
        (g.bytes, g.sets.len(), g.pending.len())
    }

    /// Whether the set for `key` is in the cache now (without touching its recency).
    pub fn contains(&self, key: &LutKey) -> bool {
        self.lock().sets.contains(key)
    }

    /// The set for the atmosphere, options and domain: from the cache, from a build already
    /// running, or from a new build. A scene lookup is answered by the full-domain set when
    /// that one is cached or being built (it covers every scene).
    pub async fn get(
        self: &Arc<Self>,
        atmosphere: Arc<Atmosphere>,
        options: LutOptions,
        domain: Domain,
    ) -> Result<Found, ApiError> {
        let t0 = Instant::now();
        let key = LutKey::new(&atmosphere, &options, &domain);
        let step = self.lookup_or_start(key, atmosphere, options, domain)?;
        let (lut, status) = match step {
            Step::Ready(lut) => (lut, CacheStatus::Hit),
            Step::Wait(mut rx) => {
                let outcome = rx
                    .wait_for(Option::is_some)
                    .await
                    .map_err(|_| ApiError::internal("the LUT build was abandoned"))?
                    .clone();
                match outcome {
                    Some(Ok(lut)) => (lut, CacheStatus::Miss),
                    Some(Err(e)) => return Err(e),
                    None => return Err(ApiError::internal("the LUT build ended without a result")),
                }
            }
        };
        Ok(Found {
            lut,
            status,
            wait_ms: t0.elapsed().as_secs_f64() * 1e3,
        })
    }

    fn lookup_or_start(
        self: &Arc<Self>,
        key: LutKey,
        atmosphere: Arc<Atmosphere>,
        options: LutOptions,
        domain: Domain,
    ) -> Result<Step, ApiError> {
        let full = key.full();
        let is_scene = full != key;
        // A scene without ground views is served by the same scene with them, any scene by
        // the altitude set of its observer (every sun) or by the full set.
        let grounded = key.with_ground_views();
        let altitude = key.at_altitude();
        let mut g = self.lock();
        let cached = g
            .sets
            .get(&key)
            .cloned()
            .or_else(|| grounded.as_ref().and_then(|k| g.sets.get(k).cloned()))
            .or_else(|| altitude.as_ref().and_then(|k| g.sets.get(k).cloned()))
            .or_else(|| is_scene.then(|| g.sets.get(&full).cloned()).flatten());
        if let Some(lut) = cached {
            self.metrics.cache_hits.inc();
            return Ok(Step::Ready(lut));
        }
        let running = g
            .pending
            .get(&key)
            .or_else(|| altitude.as_ref().and_then(|k| g.pending.get(k)))
            .or_else(|| is_scene.then(|| g.pending.get(&full)).flatten())
            .cloned();
        if let Some(rx) = running {
            self.metrics.cache_misses.inc();
            self.metrics.cache_coalesced.inc();
            return Ok(Step::Wait(rx));
        }
        // A new build: take a place in the pool first, so a full queue refuses it (503)
        // before anything is registered.
        let ticket = self.pool.try_admit()?;
        self.metrics.cache_misses.inc();
        let (tx, rx) = watch::channel(None);
        g.pending.insert(key.clone(), rx.clone());
        drop(g);
        let cache = Arc::clone(self);
        tokio::spawn(async move {
            let t0 = Instant::now();
            let built = ticket
                .run(move || LutSet::build_domain(atmosphere, options, domain))
                .await
                .map(Arc::new);
            let seconds = t0.elapsed().as_secs_f64();
            if built.is_ok() {
                cache.metrics.record_build(seconds);
            }
            cache.finish(&key, &built, seconds);
            // Nobody listening (every client left) is fine: the set is cached all the same.
            let _ = tx.send(Some(built));
        });
        Ok(Step::Wait(rx))
    }

    /// Moves a finished build from pending into the cache, evicting least recently used
    /// sets until it fits; a set larger than the whole cache is served but not kept.
    fn finish(&self, key: &LutKey, built: &Outcome, seconds: f64) {
        let mut g = self.lock();
        g.pending.remove(key);
        let lut = match built {
            Ok(lut) => lut,
            Err(e) => {
                tracing::error!(error = %e, "LUT build failed");
                return;
            }
        };
        let size = lut.bytes();
        tracing::info!(
            quality = lut.options.quality.name(),
            orders = lut.orders.orders_computed,
            bytes = size,
            build_ms = seconds * 1e3,
            "LUT set built"
        );
        if size > self.capacity {
            self.metrics.cache_not_kept.inc();
            tracing::warn!(
                bytes = size,
                capacity = self.capacity,
                "LUT set larger than the cache: served, not kept"
            );
            return;
        }
        while g.bytes + size > self.capacity {
            match g.sets.pop_lru() {
                Some((_, old)) => {
                    g.bytes = g.bytes.saturating_sub(old.bytes());
                    self.metrics.cache_evictions.inc();
                }
                None => break,
            }
        }
        if let Some(old) = g.sets.put(key.clone(), Arc::clone(lut)) {
            g.bytes = g.bytes.saturating_sub(old.bytes());
        }
        g.bytes += size;
    }
}
