//! skyserve: physically based sky rendering.
//!
//! Layers point down only:
//! `server` → `bake` → `render` → `lut` → `atmosphere` / `geometry`.
//! `reference` is an independent brute-force integrator that shares only `atmosphere`.

pub mod atmosphere;
pub mod bake;
pub mod bench;
pub mod geometry;
pub mod lut;
pub mod numeric;
pub mod reference;
pub mod render;
pub mod server;
pub mod sun;
