//! Images in flight: a byte budget (`--flight-bytes`) on the encoded maps held by answers that
//! clients have not finished reading, counted once per distinct image.
//!
//! The image cache bounds the maps it keeps, but a slow reader holds its answer's buffer until
//! it has read it (or its connection is dropped), and a map larger than half the cache's budget
//! is served without being kept. Thirty clients asking for thirty different 4096-wide EXRs
//! (100 MB each) and never reading would hold 3 GB. So every image answer takes a ticket for its
//! image before it is made; the ticket lives inside the body's `Bytes` (its owner), so it is
//! released only when hyper drops the last of the buffer — after the last byte is written or
//! when the connection goes. An image already in flight costs nothing more (one buffer, shared);
//! a new one that would take the total over the budget is answered 503 with `Retry-After`,
//! unless nothing else is in flight (a single map larger than the budget is still served).

use super::error::ApiError;
use crate::bake::encode::Format;
use crate::bake::layout::ValidLayout;
use crate::bake::request::ValidEnvmapRequest;
use axum::body::Bytes;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

/// Seconds a client refused for the budget is asked to wait: about the time a slow client
/// takes to read a large map on a fast link.
const RETRY_AFTER_S: u64 = 2;

#[derive(Default)]
struct Held {
    /// Bytes of the image (its estimate until it is made).
    bytes: usize,
    /// Tickets held for it.
    tickets: usize,
}

#[derive(Default)]
struct Inner {
    images: HashMap<String, Held>,
    bytes: usize,
}

pub struct Flight {
    inner: Mutex<Inner>,
    budget: usize,
}

/// One answer's claim on its image's bytes; released when dropped.
pub struct Ticket {
    flight: Arc<Flight>,
    key: String,
}

impl Flight {
    pub fn new(budget: usize) -> Arc<Flight> {
        Arc::new(Flight {
            inner: Mutex::new(Inner::default()),
            budget,
        })
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        super::lock(&self.inner)
    }

    /// (bytes held by answers in flight, distinct images).
    pub fn usage(&self) -> (usize, usize) {
        let g = self.lock();
        (g.bytes, g.images.len())
    }

    /// A ticket for the image under `key`, whose size is at most `estimate` bytes: free when it
    /// is in flight already, refused (503) when a new one would take the total over the budget.
    pub fn admit(self: &Arc<Self>, key: &str, estimate: usize) -> Result<Ticket, ApiError> {
        let mut g = self.lock();
        if let Some(held) = g.images.get_mut(key) {
            held.tickets += 1;
        } else {
            if g.bytes > 0 && g.bytes.saturating_add(estimate) > self.budget {
                return Err(ApiError::Busy {
                    detail: format!(
                        "images being sent hold {} MiB of the {} MiB in flight allowed \
                         (--flight-bytes); this one needs up to {} MiB",
                        g.bytes >> 20,
                        self.budget >> 20,
                        estimate.div_ceil(1 << 20)
                    ),
                    retry_after_s: RETRY_AFTER_S,
                });
            }
            g.bytes = g.bytes.saturating_add(estimate);
            g.images.insert(
                key.to_string(),
                Held {
                    bytes: estimate,
                    tickets: 1,
                },
            );
        }
        Ok(Ticket {
            flight: Arc::clone(self),
            key: key.to_string(),
        })
    }
}

impl Ticket {
    /// The image's real size, once it is made (in place of the estimate).
    pub fn settle(&self, bytes: usize) {
        let mut g = self.flight.lock();
        let Inner {
            images,
            bytes: total,
        } = &mut *g;
        if let Some(held) = images.get_mut(&self.key) {
            *total = total.saturating_sub(held.bytes).saturating_add(bytes);
            held.bytes = bytes;
        }
    }

    /// The answer's body: `image` shared (no copy), the ticket released when hyper drops it.
    pub fn body(self, image: Bytes) -> Bytes {
        Bytes::from_owner(Owned {
            image,
            _ticket: self,
        })
    }
}

impl Drop for Ticket {
    fn drop(&mut self) {
        let mut g = self.flight.lock();
        let Inner { images, bytes } = &mut *g;
        if let Some(held) = images.get_mut(&self.key) {
            held.tickets = held.tickets.saturating_sub(1);
            if held.tickets == 0 {
                *bytes = bytes.saturating_sub(held.bytes);
                images.remove(&self.key);
            }
        }
    }
}

/// A body buffer that keeps its ticket as long as any part of it is alive.
struct Owned {
    image: Bytes,
    _ticket: Ticket,
}

impl AsRef<[u8]> for Owned {
    fn as_ref(&self) -> &[u8] {
        &self.image
    }
}

/// At most the bytes of the map `valid` asks for, before it is made: its pixels times the
/// format's bytes per pixel uncompressed (EXR f32 RGB 12, RGBE 4, PNG 3 plus filter bytes and
/// zlib's stored-block overhead, under 4), plus 64 KiB for headers and offset tables.
pub fn estimate(valid: &ValidEnvmapRequest) -> usize {
    let face = |n: usize| n.saturating_mul(n);
    let pixels = match valid.layout {
        ValidLayout::Equirect => valid.width.saturating_mul(valid.width / 2),
        ValidLayout::Cubemap { face_size } => face(face_size).saturating_mul(6),
        ValidLayout::Cross { face_size } => face(face_size).saturating_mul(12),
        // Each level a quarter of the one above: the chain is under 4/3 of its first level.
        ValidLayout::Ggx { face_size, .. } => face(face_size).saturating_mul(8),
    };
    let per_pixel = match valid.format {
        Format::Exr => 12,
        Format::Hdr => 4,
        Format::Png => 4,
    };
    pixels.saturating_mul(per_pixel).saturating_add(64 << 10)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distinct_images_share_the_budget_and_a_shared_one_costs_once() {
        let f = Flight::new(100);
        let a = f.admit("a", 60).expect("first image");
        let a2 = f.admit("a", 60).expect("the same image again is free");
        assert_eq!(f.usage(), (60, 1));
        assert!(
            f.admit("b", 60).is_err(),
            "a second image over the budget waits"
        );
        a.settle(30);
        drop(a);
        let b = f
            .admit("b", 60)
            .expect("fits once the first is settled smaller");
        assert_eq!(f.usage(), (90, 2));
        let body = a2.body(Bytes::from_static(b"abc"));
        drop(a_clone_then_drop(&body));
        assert_eq!(f.usage(), (90, 2), "a's body still alive: a still held");
        drop(body);
        assert_eq!(
            f.usage(),
            (60, 1),
            "the last of a's buffer gone: a released"
        );
        drop(b);
        assert_eq!(f.usage(), (0, 0));
        let big = f
            .admit("big", 1000)
            .expect("alone, a map over the budget is served");
        drop(big);
    }

    fn a_clone_then_drop(b: &Bytes) -> Bytes {
        b.slice(1..)
    }
}
