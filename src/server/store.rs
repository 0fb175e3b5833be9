//! The store: an optional second cache level behind the in-process LRU, shared by the replicas
//! behind one load balancer (`--store redis://HOST:PORT`). It holds LUT sets in their stored
//! form (`lut::stored`), encoded maps by their `ETag`, and the build leases that make a cold
//! herd build once across the fleet (docs/design.md §8, docs/deploy.md).
//!
//! The store is a cache and nothing else: every call has a deadline (100 ms, plus the time its
//! bytes take at 50 MB/s), and a call that fails or runs late is counted
//! (`skyserve_store_errors_total`), logged, and answered as if the store were not there: the
//! replica builds or bakes itself. Nothing a request gets depends on it being up.
//!
//! Keys, all under `skyserve:v{format}:{crate version}:t{table format}:` so that replicas of
//! different builds never read each other's sets:
//!
//! - `lut:{hash}` — the stored set of a [`LutKey`] (hash of [`LutKey::canonical`], which the
//!   blob's header holds in full and is checked against), with a TTL (`--store-ttl`);
//! - `lease:{hash}` — `SET NX PX` by the replica that builds the set, renewed while it builds,
//!   deleted (only by its holder) once the set is written; a holder that dies lets it expire;
//! - `img:{etag}` — an encoded map and the headers that say how it was made.

use super::images::Image;
use super::metrics::{Metrics, StoreKind};
use super::tag::hash128;
use super::version::TABLE_FORMAT_VERSION;
use crate::atmosphere::Atmosphere;
use crate::lut::{LutKey, LutOptions, LutSet, stored};
use redis::aio::{ConnectionManager, ConnectionManagerConfig};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// The deadline of one call that moves few bytes.
pub const CALL_TIMEOUT: Duration = Duration::from_millis(100);
/// The rate a call's deadline allows for its bytes on top of [`CALL_TIMEOUT`]: well below
/// what loopback or a LAN moves, since the replica's own builds share its cores (a 120 MB
/// high-quality set missed 712 ms on 2 busy cores).
const BYTES_PER_S: f64 = 50e6;
/// The longest a replica waits for another's build while that one keeps renewing its lease;
/// then it builds itself.
const MAX_WAIT: Duration = Duration::from_secs(300);
/// How often a replica waiting for another's build looks whether it is done.
const POLL: Duration = Duration::from_millis(50);
/// Maps larger than this are not stored (they are rare and quick to bake again).
const MAX_IMAGE_BYTES: usize = 32 << 20;
/// Compare-and-renew, compare-and-delete: only the holder of a lease touches it.
const RENEW: &str = "if redis.call('get', KEYS[1]) == ARGV[1] then \
                     return redis.call('pexpire', KEYS[1], ARGV[2]) else return 0 end";
const RELEASE: &str = "if redis.call('get', KEYS[1]) == ARGV[1] then \
                       return redis.call('del', KEYS[1]) else return 0 end";

/// Where the store is and how long what it holds lives.
#[derive(Clone, Debug)]
pub struct StoreConfig {
    /// `redis://HOST:PORT` (or `redis://HOST:PORT/DB`).
    pub url: String,
    /// How long a stored set or map lives (`--store-ttl`).
    pub ttl: Duration,
    /// How long a build lease lives without renewal (`--store-lease`): the longest the fleet
    /// waits for a replica that died while building.
    pub lease: Duration,
}

/// Why a call to the store gave nothing.
#[derive(Debug)]
enum Failure {
    Late(Duration),
    Redis(redis::RedisError),
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Failure::Late(d) => write!(f, "no answer within {} ms", d.as_millis()),
            Failure::Redis(e) => write!(f, "{e}"),
        }
    }
}

/// A build lease held by this replica.
pub struct Lease {
    key: String,
    token: String,
}

/// What the fleet has for a set this replica misses.
pub enum Fleet {
    /// The set, read from the store (built by another replica, or by this one before).
    Loaded(Box<LutSet>),
    /// Build it here: holding the fleet's lease, or without one when the store failed.
    Build(Option<Lease>),
}

pub struct Store {
    conn: ConnectionManager,
    prefix: String,
    config: StoreConfig,
    metrics: Arc<Metrics>,
    tokens: AtomicU64,
}

/// The deadline of a call moving `bytes`.
fn deadline_for(bytes: usize) -> Duration {
    CALL_TIMEOUT + Duration::from_secs_f64(bytes as f64 / BYTES_PER_S)
}

fn millis(d: Duration) -> u64 {
    u64::try_from(d.as_millis()).unwrap_or(u64::MAX).max(1)
}

impl Store {
    /// A store at `config.url`, connected on first use (a replica starts while Redis is
    /// down, and reconnects when it comes back). Fails only on a malformed URL.
    pub fn open(config: StoreConfig, metrics: Arc<Metrics>) -> Result<Arc<Store>, String> {
        let client = redis::Client::open(config.url.as_str())
            .map_err(|e| format!("--store {}: {e}", config.url))?;
        let manager = ConnectionManagerConfig::new()
            .set_connection_timeout(Some(CALL_TIMEOUT))
            .set_response_timeout(None)
            .set_number_of_retries(1)
            .set_min_delay(Duration::from_millis(10))
            .set_max_delay(Duration::from_millis(200));
        let conn = ConnectionManager::new_lazy_with_config(client, manager)
            .map_err(|e| format!("--store {}: {e}", config.url))?;
        Ok(Arc::new(Store {
            conn,
            prefix: format!(
                "skyserve:v{}:{}:t{TABLE_FORMAT_VERSION}:",
                stored::FORMAT_VERSION,
                env!("CARGO_PKG_VERSION")
            ),
            config,
            metrics,
            tokens: AtomicU64::new(0),
        }))
    }

    pub fn url(&self) -> &str {
        &self.config.url
    }

    /// Runs `cmd` within `deadline`.
    async fn call<T: redis::FromRedisValue>(
        &self,
        cmd: &redis::Cmd,
        deadline: Duration,
    ) -> Result<T, Failure> {
        let attempt = async {
            let mut conn = self.conn.clone();
            match cmd.query_async::<T>(&mut conn).await {
                // A connection Redis dropped (a restart): the manager reconnects, once.
                Err(e) if e.is_io_error() || e.is_connection_dropped() => {
                    let mut conn = self.conn.clone();
                    cmd.query_async::<T>(&mut conn).await
                }
                r => r,
            }
        };
        match tokio::time::timeout(deadline, attempt).await {
            Ok(Ok(v)) => Ok(v),
            Ok(Err(e)) => Err(Failure::Redis(e)),
            Err(_) => Err(Failure::Late(deadline)),
        }
    }

    /// Counts and logs a failed call; the caller goes on without the store.
    fn failed(&self, what: &str, e: &Failure) {
        self.metrics.store.errors.inc();
        tracing::warn!(store = %self.config.url, error = %e, "store {what} failed: going on without the store");
    }

    fn lut_key(&self, key: &LutKey) -> (String, String) {
        let h = hash128(&key.canonical());
        (
            format!("{}lut:{h}", self.prefix),
            format!("{}lease:{h}", self.prefix),
        )
    }

    /// The set of `key` from the store, or the lease to build it, or leave to build it
    /// without one. While another replica holds the lease, waits for its set (a holder that
    /// dies lets its lease expire within `--store-lease`; one that lives but takes longer
    /// than [`MAX_WAIT`] is not waited for).
    pub async fn find_or_lease(
        &self,
        key: &LutKey,
        atmosphere: &Arc<Atmosphere>,
        options: LutOptions,
    ) -> Fleet {
        let (set_key, lease_key) = self.lut_key(key);
        let give_up = Instant::now() + MAX_WAIT;
        let mut first = true;
        loop {
            if Instant::now() >= give_up {
                return Fleet::Build(None);
            }
            match self.load_set(&set_key, key, atmosphere, options).await {
                Ok(Some(set)) => return Fleet::Loaded(Box::new(set)),
                Ok(None) => {}
                Err(()) => return Fleet::Build(None),
            }
            if first {
                self.metrics.store.miss(StoreKind::Lut);
            }
            match self.try_lease(&lease_key).await {
                Err(()) => return Fleet::Build(None),
                Ok(Some(lease)) => {
                    // The holder before may have written the set and let go between the look
                    // and the lease: look once more rather than build it twice.
                    match self
                        .call::<bool>(redis::cmd("EXISTS").arg(&set_key), CALL_TIMEOUT)
                        .await
                    {
                        Ok(true) => {
                            self.release(lease).await;
                            continue;
                        }
                        _ => return Fleet::Build(Some(lease)),
                    }
                }
                Ok(None) => {}
            }
            if first {
                self.metrics.store.lease_waits.inc();
                tracing::info!(
                    key = %set_key,
                    "another replica builds this LUT set: waiting for it"
                );
                first = false;
            }
            // Until the set appears or the lease goes (its holder failed or died).
            loop {
                if Instant::now() >= give_up {
                    tracing::warn!(key = %set_key, "waited five minutes for another replica's build: building here");
                    return Fleet::Build(None);
                }
                tokio::time::sleep(POLL).await;
                let mut pipe = redis::pipe();
                pipe.cmd("EXISTS")
                    .arg(&set_key)
                    .cmd("EXISTS")
                    .arg(&lease_key);
                let mut conn = self.conn.clone();
                let looked =
                    tokio::time::timeout(CALL_TIMEOUT, pipe.query_async::<(bool, bool)>(&mut conn))
                        .await;
                match looked {
                    Ok(Ok((false, true))) => continue,
                    Ok(Ok(_)) => break,
                    Ok(Err(e)) => {
                        self.failed("poll", &Failure::Redis(e));
                        return Fleet::Build(None);
                    }
                    Err(_) => {
                        self.failed("poll", &Failure::Late(CALL_TIMEOUT));
                        return Fleet::Build(None);
                    }
                }
            }
        }
    }

    /// The stored set under `set_key`: `Ok(None)` when there is none or it was refused (then
    /// counted as corrupt and deleted, so that it is built again), `Err` when the store failed.
    async fn load_set(
        &self,
        set_key: &str,
        key: &LutKey,
        atmosphere: &Arc<Atmosphere>,
        options: LutOptions,
    ) -> Result<Option<LutSet>, ()> {
        let t0 = Instant::now();
        let blob = self.get_bytes(set_key, "read of a LUT set").await?;
        let Some(blob) = blob else {
            return Ok(None);
        };
        let (a, k) = (Arc::clone(atmosphere), key.clone());
        let n = blob.len();
        let read = tokio::task::spawn_blocking(move || stored::read(&blob, a, options, &k)).await;
        match read {
            Ok(Ok(set)) => {
                let s = t0.elapsed().as_secs_f64();
                self.metrics.store.hit(StoreKind::Lut);
                self.metrics.store.load_seconds.observe(s);
                tracing::info!(key = %set_key, bytes = n, load_ms = s * 1e3, "LUT set loaded from the store");
                Ok(Some(set))
            }
            Ok(Err(e)) => {
                self.metrics.store.corrupt.inc();
                tracing::warn!(key = %set_key, bytes = n, error = %e, "stored LUT set refused: deleting it, building");
                if let Err(e) = self
                    .call::<i64>(redis::cmd("DEL").arg(set_key), CALL_TIMEOUT)
                    .await
                {
                    self.failed("delete of a refused set", &e);
                }
                Ok(None)
            }
            Err(e) => {
                tracing::error!(error = %e, "decoding a stored LUT set failed");
                Ok(None)
            }
        }
    }

    /// The bytes under `key`, its length asked first so that the read gets a deadline for its
    /// size; `Err` (counted and logged) when the store failed.
    async fn get_bytes(&self, key: &str, what: &str) -> Result<Option<Vec<u8>>, ()> {
        let len = match self
            .call::<usize>(redis::cmd("STRLEN").arg(key), CALL_TIMEOUT)
            .await
        {
            Ok(0) => return Ok(None),
            Ok(n) => n,
            Err(e) => {
                self.failed(what, &e);
                return Err(());
            }
        };
        match self
            .call::<Option<Vec<u8>>>(redis::cmd("GET").arg(key), deadline_for(len))
            .await
        {
            Ok(v) => {
                let n = v.as_ref().map_or(0, Vec::len);
                self.metrics.store.read_bytes.inc_by(n as u64);
                Ok(v)
            }
            Err(e) => {
                self.failed(what, &e);
                Err(())
            }
        }
    }

    /// Writes `bytes` under `key` with the store's TTL; a failure (Redis down, or full and
    /// refusing writes) is counted and logged.
    async fn put_bytes(&self, key: &str, bytes: &[u8], what: &str) -> bool {
        let mut cmd = redis::cmd("SET");
        cmd.arg(key)
            .arg(bytes)
            .arg("PX")
            .arg(millis(self.config.ttl));
        match self.call::<()>(&cmd, deadline_for(bytes.len())).await {
            Ok(()) => {
                self.metrics.store.written_bytes.inc_by(bytes.len() as u64);
                true
            }
            Err(e) => {
                self.failed(what, &e);
                false
            }
        }
    }

    /// Writes the set built for `key`, then lets the lease go (in that order: a replica
    /// waiting for the set sees it before it sees the lease gone).
    pub async fn save_set(&self, key: &LutKey, set: Arc<LutSet>, lease: Option<Lease>) {
        let (set_key, _) = self.lut_key(key);
        let k = key.clone();
        match tokio::task::spawn_blocking(move || stored::write(&set, &k)).await {
            Ok(blob) => {
                if self.put_bytes(&set_key, &blob, "write of a LUT set").await {
                    tracing::info!(key = %set_key, bytes = blob.len(), "LUT set stored");
                }
            }
            Err(e) => tracing::error!(error = %e, "encoding a LUT set for the store failed"),
        }
        if let Some(lease) = lease {
            self.release(lease).await;
        }
    }

    /// Takes the build lease of `lease_key` if nobody holds it.
    async fn try_lease(&self, lease_key: &str) -> Result<Option<Lease>, ()> {
        let n = self.tokens.fetch_add(1, Ordering::Relaxed);
        let token = format!("{}-{}-{n}", std::process::id(), now_nanos());
        let mut cmd = redis::cmd("SET");
        cmd.arg(lease_key)
            .arg(&token)
            .arg("NX")
            .arg("PX")
            .arg(millis(self.config.lease));
        match self.call::<Option<String>>(&cmd, CALL_TIMEOUT).await {
            Ok(Some(_)) => Ok(Some(Lease {
                key: lease_key.to_string(),
                token,
            })),
            Ok(None) => Ok(None),
            Err(e) => {
                self.failed("lease", &e);
                Err(())
            }
        }
    }

    /// Renews `lease` every third of its lifetime until the future is dropped (the build's
    /// end); a renewal that fails is logged, and the build goes on.
    pub async fn keep_renewing(&self, lease: &Lease) {
        let every = self.config.lease / 3;
        loop {
            tokio::time::sleep(every).await;
            let mut cmd = redis::cmd("EVAL");
            cmd.arg(RENEW)
                .arg(1)
                .arg(&lease.key)
                .arg(&lease.token)
                .arg(millis(self.config.lease));
            match self.call::<i64>(&cmd, CALL_TIMEOUT).await {
                Ok(1) => {}
                Ok(_) => {
                    tracing::warn!(key = %lease.key, "build lease lost: another replica may build too")
                }
                Err(e) => self.failed("lease renewal", &e),
            }
        }
    }

    /// Lets `lease` go, if still ours.
    pub async fn release(&self, lease: Lease) {
        let mut cmd = redis::cmd("EVAL");
        cmd.arg(RELEASE).arg(1).arg(&lease.key).arg(&lease.token);
        if let Err(e) = self.call::<i64>(&cmd, CALL_TIMEOUT).await {
            self.failed("lease release", &e);
        }
    }

    fn image_key(&self, etag: &str) -> String {
        format!("{}img:{}", self.prefix, etag.trim_matches('"'))
    }

    /// The map stored under `etag`, if any (a stored map that does not decode is refused,
    /// counted as corrupt, and made again).
    pub async fn load_image(&self, etag: &str) -> Option<Image> {
        let key = self.image_key(etag);
        let blob = match self.get_bytes(&key, "read of an image").await {
            Ok(Some(blob)) => blob,
            Ok(None) => {
                self.metrics.store.miss(StoreKind::Image);
                return None;
            }
            Err(()) => return None,
        };
        let image = super::images::decode(&blob);
        if image.is_some() {
            self.metrics.store.hit(StoreKind::Image);
        } else {
            self.metrics.store.corrupt.inc();
            tracing::warn!(key = %key, "stored image refused: making it again");
        }
        image
    }

    /// Stores the map made for `etag` (not one larger than 32 MiB).
    pub async fn save_image(&self, etag: &str, image: &Image) {
        if image.bytes.len() > MAX_IMAGE_BYTES {
            return;
        }
        let blob = super::images::encode(image);
        self.put_bytes(&self.image_key(etag), &blob, "write of an image")
            .await;
    }
}

fn now_nanos() -> u128 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos())
}
