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
//! in its own task, so once running it completes (and is cached) even if every client that
//! asked for it goes away; a build whose every client left while it still waited for a worker
//! gives up its place in the queue instead.
//!
//! With a store (`--store`), a miss looks there before building, and the build takes the
//! fleet's lease first, so that a cold herd spread over several replicas builds once
//! ([`super::store`]); what is built is written there after the clients have their answer.

use super::error::ApiError;
use super::metrics::Metrics;
use super::pool::{Ticket, WorkPool};
use super::store::{Fleet, Store};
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
    /// Builds queued or running; a lookup subscribes to one. The sender counts its
    /// receivers, so a build knows when every client waiting for it has left.
    pending: HashMap<LutKey, Arc<watch::Sender<Option<Outcome>>>>,
}

pub struct LutCache {
    inner: Mutex<Inner>,
    capacity: usize,
    pool: Arc<WorkPool>,
    metrics: Arc<Metrics>,
    /// The second level shared by replicas, if configured.
    store: Option<Arc<Store>>,
}

/// What a lookup found under the lock.
enum Step {
    Ready(Arc<LutSet>),
    Wait(watch::Receiver<Option<Outcome>>),
}

impl LutCache {
    pub fn new(
        capacity: usize,
        pool: Arc<WorkPool>,
        metrics: Arc<Metrics>,
        store: Option<Arc<Store>>,
    ) -> Arc<LutCache> {
        Arc::new(LutCache {
            inner: Mutex::new(Inner {
                sets: LruCache::unbounded(),
                bytes: 0,
                pending: HashMap::new(),
            }),
            capacity,
            pool,
            metrics,
            store,
        })
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        // Nothing under this lock panics (map operations and arithmetic only); if something
        // ever did, the map is still consistent, so keep serving.
        super::lock(&self.inner)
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
    /// running, or from a new build — always the set of exactly that key, so the answer does
    /// not depend on what else the cache holds.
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
        // Only the set the request itself names answers it. A full, altitude or grounded set
        // also covers a scene, but reads other tables and gives other bytes: answering with
        // whichever set a replica happens to hold would put different bytes under one strong
        // ETag, depending on that replica's history (docs/reliability.md §1).
        let mut g = self.lock();
        if let Some(lut) = g.sets.get(&key).cloned() {
            self.metrics.cache_hits.inc();
            return Ok(Step::Ready(lut));
        }
        if let Some(rx) = g.pending.get(&key).map(|tx| tx.subscribe()) {
            self.metrics.cache_misses.inc();
            self.metrics.cache_coalesced.inc();
            return Ok(Step::Wait(rx));
        }
        // A new build: take a place in the pool first, so a full queue refuses it (503)
        // before anything is registered.
        let ticket = self.pool.try_admit()?;
        self.metrics.cache_misses.inc();
        let (tx, rx) = watch::channel(None);
        let tx = Arc::new(tx);
        g.pending.insert(key.clone(), Arc::clone(&tx));
        drop(g);
        let cache = Arc::clone(self);
        tokio::spawn(async move {
            cache
                .fill(key, tx, ticket, atmosphere, options, domain)
                .await;
        });
        Ok(Step::Wait(rx))
    }

    /// Finds the set of `key` in the store or builds it, caches it, and sends it to every
    /// client waiting on `tx`; gives up if they all leave first.
    async fn fill(
        self: Arc<Self>,
        key: LutKey,
        tx: Arc<watch::Sender<Option<Outcome>>>,
        ticket: Ticket,
        atmosphere: Arc<Atmosphere>,
        options: LutOptions,
        domain: Domain,
    ) {
        let mut left = std::pin::pin!(self.every_client_left(&key, &tx));
        let mut lease = None;
        if let Some(store) = &self.store {
            let fleet = tokio::select! {
                f = store.find_or_lease(&key, &atmosphere, options) => f,
                _ = &mut left => {
                    tracing::info!("LUT lookup abandoned while the fleet was asked: every client left");
                    return;
                }
            };
            match fleet {
                Fleet::Loaded(set) => {
                    let lut: Arc<LutSet> = Arc::from(set);
                    let seconds = lut.timing_ms.total / 1e3;
                    let loaded = Ok(lut);
                    self.finish(&key, &loaded, seconds, "LUT set loaded from the store");
                    let _ = tx.send(Some(loaded));
                    return;
                }
                Fleet::Build(l) => lease = l,
            }
        }
        let job = move || LutSet::build_domain(atmosphere, options, domain);
        let running = ticket.run_unless(job, &mut left);
        let ran = match (&self.store, &lease) {
            // The lease is renewed for as long as the build runs.
            (Some(store), Some(l)) => tokio::select! {
                ran = running => ran,
                _ = store.keep_renewing(l) => None,
            },
            _ => running.await,
        };
        let Some(ran) = ran else {
            self.metrics.builds_abandoned.inc();
            tracing::info!("LUT build abandoned before it started: every client left");
            if let (Some(store), Some(l)) = (&self.store, lease) {
                store.release(l).await;
            }
            return;
        };
        let built = ran.map(|t| {
            self.metrics.record_queue_wait(t.queue_s);
            (Arc::new(t.value), t.run_s)
        });
        let seconds = built.as_ref().map_or(0.0, |(_, s)| *s);
        if built.is_ok() {
            self.metrics.record_build(seconds);
        }
        let built = built.map(|(lut, _)| lut);
        self.finish(&key, &built, seconds, "LUT set built");
        // Nobody listening (every client left) is fine: the set is cached all the same.
        let _ = tx.send(Some(built.clone()));
        // The clients have their answer; now the fleet gets the set.
        if let Some(store) = &self.store {
            match built {
                Ok(lut) => store.save_set(&key, lut, lease).await,
                Err(_) => {
                    if let Some(l) = lease {
                        store.release(l).await;
                    }
                }
            }
        }
    }

    /// Resolves once no client waits for the build of `key` any more, having taken it out of
    /// `pending` under the lock (so no client can join it after that).
    async fn every_client_left(&self, key: &LutKey, tx: &watch::Sender<Option<Outcome>>) {
        loop {
            tx.closed().await;
            let mut g = self.lock();
            if tx.receiver_count() == 0 {
                g.pending.remove(key);
                return;
            }
        }
    }

    /// Moves a finished build from pending into the cache, evicting least recently used
    /// sets until it fits; a set larger than the whole cache is served but not kept.
    fn finish(&self, key: &LutKey, built: &Outcome, seconds: f64, how: &'static str) {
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
            "{how}"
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
