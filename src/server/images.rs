//! The image cache: encoded maps of repeated requests, kept under their `ETag` within their own
//! byte budget (`--image-cache-bytes`), least recently used out first, with single flight.
//!
//! An image is one `Bytes` buffer: every client answered it shares that buffer (hyper writes
//! from it without a copy), so thirty slow readers of one 100 MB map hold 100 MB, not 3 GB.
//! Concurrent requests for the same map wait for one bake instead of baking it each
//! (docs/reliability.md §3).

use super::cache::CacheStatus;
use super::error::ApiError;
use axum::body::Bytes;
use lru::LruCache;
use std::collections::HashMap;
use std::future::Future;
use std::sync::{Arc, Mutex};
use tokio::sync::OnceCell;

/// An encoded map and what its answer's headers say about how it was made.
pub struct Image {
    pub bytes: Bytes,
    pub plan: String,
    pub orders: u32,
    /// Build time of the set it was baked from, ms.
    pub original_build_ms: f64,
    /// How the set was found by the request that baked it, and its wait for it, ms.
    pub lut_status: CacheStatus,
    pub lut_build_ms: f64,
    pub bake_ms: f64,
    pub encode_ms: f64,
}

type Cell = Arc<OnceCell<Arc<Image>>>;

struct Inner {
    images: LruCache<String, Arc<Image>>,
    bytes: usize,
    pending: HashMap<String, Cell>,
}

pub struct ImageCache {
    inner: Mutex<Inner>,
    budget: usize,
}

impl ImageCache {
    pub fn new(budget: usize) -> ImageCache {
        ImageCache {
            inner: Mutex::new(Inner {
                images: LruCache::unbounded(),
                bytes: 0,
                pending: HashMap::new(),
            }),
            budget,
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        // Only map operations and arithmetic run under the lock; a poisoned map is consistent.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// (bytes held, images held).
    pub fn usage(&self) -> (usize, usize) {
        let g = self.lock();
        (g.bytes, g.images.len())
    }

    /// The image under `key` if cached (a hit), else the one `make` makes — once for every
    /// request that asks for it meanwhile; if the request making it goes away, one of those
    /// waiting makes it instead.
    pub async fn get_or_make<F, Fut>(
        &self,
        key: &str,
        make: F,
    ) -> Result<(Arc<Image>, bool), ApiError>
    where
        F: FnOnce() -> Fut,
        Fut: Future<Output = Result<Image, ApiError>>,
    {
        let cell = {
            let mut g = self.lock();
            if let Some(image) = g.images.get(key) {
                return Ok((Arc::clone(image), true));
            }
            Arc::clone(
                g.pending
                    .entry(key.to_string())
                    .or_insert_with(|| Arc::new(OnceCell::new())),
            )
        };
        let made = cell
            .get_or_try_init(|| async { make().await.map(Arc::new) })
            .await;
        let mut g = self.lock();
        if g.pending.get(key).is_some_and(|c| Arc::ptr_eq(c, &cell)) {
            g.pending.remove(key);
        }
        let image = Arc::clone(made?);
        self.keep(&mut g, key, &image);
        Ok((image, false))
    }

    /// Keeps an image if it is at most half the budget, evicting the least recently used.
    fn keep(&self, g: &mut Inner, key: &str, image: &Arc<Image>) {
        let size = image.bytes.len();
        if size > self.budget / 2 || g.images.contains(key) {
            return;
        }
        while g.bytes + size > self.budget {
            match g.images.pop_lru() {
                Some((_, old)) => g.bytes = g.bytes.saturating_sub(old.bytes.len()),
                None => break,
            }
        }
        g.images.put(key.to_string(), Arc::clone(image));
        g.bytes += size;
    }
}
