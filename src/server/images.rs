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
    /// Read from the store (`--store`), not made here.
    pub from_store: bool,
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
        super::lock(&self.inner)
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

/// The first bytes of a stored map.
const IMAGE_MAGIC: [u8; 8] = *b"SKYIMG1\n";

/// A map as the store keeps it: magic, CRC-32 of the rest, the plan, the orders and the
/// original build time, then the encoded file. Only what a stored map's answer needs: it is
/// answered as a hit, nothing built, baked or encoded.
pub fn encode(image: &Image) -> Vec<u8> {
    let plan = image.plan.as_bytes();
    let mut rest = Vec::with_capacity(16 + plan.len() + image.bytes.len());
    rest.extend_from_slice(&(plan.len() as u32).to_le_bytes());
    rest.extend_from_slice(plan);
    rest.extend_from_slice(&image.orders.to_le_bytes());
    rest.extend_from_slice(&image.original_build_ms.to_le_bytes());
    rest.extend_from_slice(&image.bytes);
    let mut out = Vec::with_capacity(12 + rest.len());
    out.extend_from_slice(&IMAGE_MAGIC);
    out.extend_from_slice(&crc32fast::hash(&rest).to_le_bytes());
    out.extend_from_slice(&rest);
    out
}

/// The map [`encode`] wrote, or `None` for anything else (damaged, truncated, foreign).
pub fn decode(blob: &[u8]) -> Option<Image> {
    let rest = blob.strip_prefix(&IMAGE_MAGIC)?;
    let (crc, rest) = rest.split_at_checked(4)?;
    if crc32fast::hash(rest).to_le_bytes() != crc {
        return None;
    }
    let (len, rest) = rest.split_at_checked(4)?;
    let len = u32::from_le_bytes(len.try_into().ok()?) as usize;
    let (plan, rest) = rest.split_at_checked(len)?;
    let (orders, rest) = rest.split_at_checked(4)?;
    let (build_ms, bytes) = rest.split_at_checked(8)?;
    Some(Image {
        bytes: Bytes::copy_from_slice(bytes),
        plan: std::str::from_utf8(plan).ok()?.to_string(),
        orders: u32::from_le_bytes(orders.try_into().ok()?),
        original_build_ms: f64::from_le_bytes(build_ms.try_into().ok()?),
        lut_status: CacheStatus::Hit,
        lut_build_ms: 0.0,
        bake_ms: 0.0,
        encode_ms: 0.0,
        from_store: true,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stored_maps_round_trip_and_damage_is_refused() {
        let image = Image {
            bytes: Bytes::from_static(b"#?RADIANCE pixels"),
            plan: "built: transmittance".into(),
            orders: 5,
            original_build_ms: 12.5,
            lut_status: CacheStatus::Miss,
            lut_build_ms: 12.5,
            bake_ms: 1.0,
            encode_ms: 2.0,
            from_store: false,
        };
        let blob = encode(&image);
        let back = decode(&blob).expect("decodes");
        assert_eq!(back.bytes, image.bytes);
        assert_eq!(back.plan, image.plan);
        assert_eq!(back.orders, 5);
        assert_eq!(back.original_build_ms, 12.5);
        for at in [0, 9, 13, blob.len() - 1] {
            let mut b = blob.clone();
            b[at] ^= 4;
            assert!(decode(&b).is_none(), "flipped byte at {at}");
        }
        assert!(decode(&blob[..blob.len() - 1]).is_none());
        assert!(decode(&blob[..10]).is_none());
    }
}
