//! Stable identifiers the service hands out: the `ETag` of a map and the `id` of a LUT set.
//! Both are 128-bit FNV-1a hashes of a canonical string; neither may change for the same
//! request, since clients keep them (a changed tag only costs a re-download, but is a bug).

use crate::bake::encode::{ExrOptions, Format};
use crate::bake::layout::ValidLayout;
use crate::bake::request::ValidEnvmapRequest;
use crate::lut::LutKey;

/// FNV-1a, 64 bits, with a salt byte first so two passes give a 128-bit hash.
fn fnv1a(s: &str, salt: u8) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in std::iter::once(salt).chain(s.bytes()) {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// 32 hex digits: the two salted passes of [`fnv1a`].
pub fn hash128(canonical: &str) -> String {
    format!("{:016x}{:016x}", fnv1a(canonical, 0), fnv1a(canonical, 1))
}

/// A strong validator (quoted, as `ETag` wants it) of everything that determines the map's
/// bytes: the atmosphere's canonical key, the exact bits of every number, and the options.
pub fn envmap_etag(v: &ValidEnvmapRequest) -> String {
    let scene = &v.scene;
    let canonical = format!(
        "v1|{}|{:016x}|{:016x}{:016x}{:016x}|{}|{}|{}|{}|{:016x}|{}|{:?}|{:016x}",
        scene.atmosphere.key().as_str(),
        scene.observer_radius.to_bits(),
        scene.sun.x.to_bits(),
        scene.sun.y.to_bits(),
        scene.sun.z.to_bits(),
        v.width,
        v.format.name(),
        scene.options.quality.name(),
        scene.units.name(),
        // The exposure changes only the PNG's bytes.
        if v.format == Format::Png {
            v.exposure.to_bits()
        } else {
            0
        },
        scene.sun_disc,
        scene.options.max_orders,
        scene.options.tolerance.to_bits(),
    );
    // The equirect map's tag is what it was before other layouts existed, and an
    // uncompressed f32 EXR's what it was before the EXR options.
    let canonical = match v.layout {
        ValidLayout::Equirect => canonical,
        other => format!("{canonical}|{other:?}"),
    };
    let canonical = if v.exr == ExrOptions::default() {
        canonical
    } else {
        format!(
            "{canonical}|exr:{}:{}",
            v.exr.compression.name(),
            v.exr.half
        )
    };
    format!("\"{}\"", hash128(&canonical))
}

/// The `id` of a LUT set: its cache key, hashed.
pub fn lut_id(key: &LutKey) -> String {
    let canonical = format!(
        "{}|{}|{:016x}|{:?}|{:?}|{:?}",
        key.atmosphere.as_str(),
        key.quality.name(),
        key.tolerance_bits,
        key.max_orders,
        key.scene,
        key.altitude
    );
    hash128(&canonical)
}
