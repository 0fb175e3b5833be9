//! The plan's cost targets, measured in process: a cold environment map for one
//! scene (scene plan + bake + OpenEXR encode of 1024×512, what `GET /v1/envmap` does before
//! its first byte, less the HTTP), against building the full-domain set first; and how many
//! orders each kind of sky computes.

use crate::atmosphere::{Atmosphere, AtmosphereSpec};
use crate::bake::{bake_equirect, encode};
use crate::geometry::direction_from_angles;
use crate::lut::{Domain, LutOptions, LutSet, MIE_WORK};
use crate::render::request::Scene;
use crate::render::units::Units;
use glam::DVec3;
use serde::Serialize;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Instant;

/// A cold map of one scene, medians over the runs.
#[derive(Clone, Debug, Serialize)]
pub struct ColdMap {
    pub preset: String,
    pub sun_zenith_deg: f64,
    pub runs: usize,
    pub build_ms: f64,
    pub bake_ms: f64,
    pub encode_ms: f64,
    /// build + bake + encode.
    pub total_ms: f64,
    /// The full-domain set's build at the same quality (median of its own runs).
    pub full_build_ms: f64,
    /// `full_build_ms / total_ms`.
    pub ratio: f64,
    pub orders_computed: u32,
    pub orders_method: String,
    /// Mie work units counted during one scene build (0 for a sky without Mie).
    pub mie_work: u64,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Measures cold maps of `preset` at the default quality, observer on the ground, for each
/// sun zenith angle, `runs` times each; the full set is built `full_runs` times.
pub fn cold_maps(preset: &str, suns_deg: &[f64], runs: usize, full_runs: usize) -> Vec<ColdMap> {
    let spec = AtmosphereSpec::Preset {
        preset: preset.to_string(),
    };
    let Ok(atm) = Atmosphere::from_spec(&spec) else {
        return Vec::new();
    };
    let atm = Arc::new(atm);
    let options = LutOptions::default();
    let full_build_ms = median(
        (0..full_runs.max(1))
            .map(|_| {
                let t0 = Instant::now();
                let lut = LutSet::build_domain(atm.clone(), options, Domain::Full);
                std::hint::black_box(&lut);
                t0.elapsed().as_secs_f64() * 1e3
            })
            .collect(),
    );
    let r = atm.bottom_radius + 2.0;
    suns_deg
        .iter()
        .map(|&z| {
            let sun = DVec3::from_array(direction_from_angles(z.to_radians(), 0.0));
            let (mut build, mut bake, mut enc) = (Vec::new(), Vec::new(), Vec::new());
            let mut last = None;
            for _ in 0..runs.max(1) {
                let mie0 = MIE_WORK.load(Ordering::Relaxed);
                let t0 = Instant::now();
                let lut = LutSet::build_domain(
                    atm.clone(),
                    options,
                    Domain::Scene {
                        observer_radius: r,
                        mu_s: sun.y,
                        ground_views: true,
                    },
                );
                let t1 = Instant::now();
                let mie = MIE_WORK.load(Ordering::Relaxed) - mie0;
                let scene = Scene {
                    atmosphere: atm.clone(),
                    observer_radius: r,
                    sun,
                    options,
                    units: Units::Luminance,
                    sun_disc: false,
                };
                let map = bake_equirect(&lut, &scene, 1024);
                let t2 = Instant::now();
                let bytes = encode::encode_exr(&map);
                let t3 = Instant::now();
                std::hint::black_box(&bytes);
                build.push((t1 - t0).as_secs_f64() * 1e3);
                bake.push((t2 - t1).as_secs_f64() * 1e3);
                enc.push((t3 - t2).as_secs_f64() * 1e3);
                last = Some((lut.orders.orders_computed, lut.orders.method, mie));
            }
            let total: Vec<f64> = (0..build.len())
                .map(|i| build[i] + bake[i] + enc[i])
                .collect();
            let total_ms = median(total);
            let (orders_computed, method, mie_work) = last.unwrap_or((0, "", 0));
            ColdMap {
                preset: preset.to_string(),
                sun_zenith_deg: z,
                runs: build.len(),
                build_ms: median(build),
                bake_ms: median(bake),
                encode_ms: median(enc),
                total_ms,
                full_build_ms,
                ratio: full_build_ms / total_ms,
                orders_computed,
                orders_method: method.to_string(),
                mie_work,
            }
        })
        .collect()
}

/// The cold maps as a Markdown table.
pub fn markdown(rows: &[ColdMap]) -> String {
    let mut s = String::from(
        "| preset | sun zenith | build ms | bake ms | EXR encode ms | cold map ms | full set ms | full / cold | orders | Mie work |\n|---|---:|---:|---:|---:|---:|---:|---:|---|---:|\n",
    );
    for r in rows {
        s += &format!(
            "| {} | {:.0}° | {:.1} | {:.1} | {:.1} | {:.1} | {:.0} | {:.0}× | {} ({}) | {} |\n",
            r.preset,
            r.sun_zenith_deg,
            r.build_ms,
            r.bake_ms,
            r.encode_ms,
            r.total_ms,
            r.full_build_ms,
            r.ratio,
            r.orders_computed,
            r.orders_method,
            r.mie_work
        );
    }
    s
}
