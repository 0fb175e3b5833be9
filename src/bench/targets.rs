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

/// The speed targets of a map from one sun (`earth`, the default quality, 1024×512, medians
/// in process) against what `rows` measured, beside the peers as measured elsewhere on this
/// machine's kind (docs/accuracy.md, "Speed against an analytic fit"; not vendored).
pub fn against_targets(rows: &[ColdMap]) -> String {
    let earth: Vec<&ColdMap> = rows.iter().filter(|r| r.preset == "earth").collect();
    let Some(first) = earth.first() else {
        return String::new();
    };
    let worst = |f: fn(&ColdMap) -> f64| earth.iter().map(|r| f(r)).fold(0.0, f64::max);
    let (cold, bake, encode) = (
        worst(|r| r.total_ms),
        worst(|r| r.bake_ms),
        worst(|r| r.encode_ms),
    );
    let full = first.full_build_ms;
    let met = |v: f64, target: f64| if v <= target { "yes" } else { "no" };
    let suns: Vec<String> = earth
        .iter()
        .map(|r| format!("{:.0}°", r.sun_zenith_deg))
        .collect();
    let mut s = format!(
        "Speed targets (`earth`, balanced, 1024×512, in process, the worst of the suns {}; \
         over HTTP the 6.3 MB body adds its transfer, README):\n\n\
         | stage | target | measured | met? | peers, measured elsewhere (not vendored) |\n\
         |---|---:|---:|---|---|\n",
        suns.join(" / ")
    );
    s += &format!(
        "| cold map (scene build + bake + EXR encode) | 15 ms | {cold:.1} ms | {} | \
         Hosek–Wilkie fit (`hw-skymodel`, every pixel × 3 channels, no orders): 26.8 ms |\n",
        met(cold, 15.0)
    );
    s += &format!(
        "| warm bake | 3 ms | {bake:.1} ms | {} | — |\n",
        met(bake, 3.0)
    );
    s += &format!(
        "| EXR encode, f32 uncompressed | 2 ms | {encode:.1} ms | {} | — |\n",
        met(encode, 2.0)
    );
    s += &format!(
        "| full set (every altitude and sun) | 500 ms | {full:.0} ms | {} | one map: Blender 5's \
         multiple-scattering sky 591 ms, its single scattering 501 ms, Nishita 941 ms |\n",
        met(full, 500.0)
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(preset: &str, sun: f64, build: f64, full: f64) -> ColdMap {
        ColdMap {
            preset: preset.to_string(),
            sun_zenith_deg: sun,
            runs: 1,
            build_ms: build,
            bake_ms: 1.5,
            encode_ms: 0.3,
            total_ms: build + 1.8,
            full_build_ms: full,
            ratio: full / (build + 1.8),
            orders_computed: 2,
            orders_method: String::new(),
            mie_work: 0,
        }
    }

    /// The targets are judged on `earth`'s worst sun; other presets do not count.
    #[test]
    fn targets_take_the_worst_earth_sun() {
        let rows = [
            row("earth", 0.0, 9.0, 420.0),
            row("earth", 96.0, 14.0, 420.0),
            row("earth-hazy", 45.0, 1700.0, 9000.0),
        ];
        let t = against_targets(&rows);
        assert!(t.contains("| 15.8 ms | no |"), "{t}");
        assert!(t.contains("| 1.5 ms | yes |"), "{t}");
        assert!(t.contains("| 420 ms | yes |"), "{t}");
        let quick = against_targets(&rows[..1]);
        assert!(quick.contains("| 10.8 ms | yes |"), "{quick}");
        assert!(against_targets(&rows[2..]).is_empty());
    }
}
