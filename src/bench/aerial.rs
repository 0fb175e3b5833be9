//! The medium for ray tracers, measured in process: segments per second in one request of
//! 10 000, a 32³ froxel volume (tables warm; cold with the camera's scene set or the full set
//! built first), and the in-scatter of segments against the reference extended to finite
//! segments, from the full set and from a scene set.

use crate::atmosphere::{Atmosphere, preset};
use crate::geometry::direction_from_angles;
use crate::lut::aerial::{SegmentLight, SegmentScratch};
use crate::lut::{Domain, LutOptions, LutSet};
use crate::reference::{self, ReferenceOptions};
use crate::render::aerial::{SegmentsRequest, segments_answer};
use crate::render::froxel::{AerialVolumeRequest, Froxels, aerial_volume};
use crate::render::units::{UnitConverter, Units};
use glam::DVec3;
use serde::Serialize;
use serde_json::json;
use std::sync::Arc;
use std::time::Instant;

/// One preset's figures.
#[derive(Clone, Debug, Serialize)]
pub struct AerialRow {
    pub preset: String,
    /// Median over the runs of one request of 10 000 segments (tables warm).
    pub segments_per_s: f64,
    /// A 32³ volume from warm tables (the full set), ms (median).
    pub volume_warm_ms: f64,
    /// A 32³ volume with the camera's own scene set built first, ms (median): the cold
    /// volume of any atmosphere but the prewarmed one.
    pub volume_cold_ms: f64,
    /// The same with the full set built first, ms.
    pub volume_full_cold_ms: f64,
    /// In-scatter at 550 nm of the cold volume against the warm one, over its froxels:
    /// 95th percentile and largest relative difference.
    pub cold_vs_warm_p95: f64,
    pub cold_vs_warm_max: f64,
    /// Luminance error of the in-scatter against the reference: RMS by day (sun 50°, views
    /// into the sky) and worst at sunset (sun 88°) or on the ground, with the reference's
    /// relative noise at those views; from the full set (`/v1/segments`, the warm volume) and
    /// from the observer's scene set (the cold volume).
    pub day_rms: f64,
    pub other_worst: f64,
    pub scene_day_rms: f64,
    pub scene_other_worst: f64,
    pub reference_noise: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn dir(zenith_deg: f64, azimuth_deg: f64) -> DVec3 {
    DVec3::from_array(direction_from_angles(
        zenith_deg.to_radians(),
        azimuth_deg.to_radians(),
    ))
}

/// `n` segments spread over the sphere and over lengths from 100 m to 200 km, as (zenith°,
/// azimuth°, length m): a fixed low-discrepancy sequence, so every run measures the same work
/// (the bench's and criterion's, `benches/hot_paths.rs`).
pub fn segment_sequence(n: usize) -> impl Iterator<Item = (f64, f64, f64)> {
    (0..n).map(|i| {
        let u = (i as f64 * 0.618_033_988_75).fract();
        let v = (i as f64 * 0.754_877_666_25).fract();
        let w = (i as f64 * 0.569_840_290_99).fract();
        (180.0 * u, 360.0 * v, 100.0 * 2000f64.powf(w))
    })
}

/// Ten thousand segments of [`segment_sequence`], as a request lists them.
fn segment_list() -> Vec<serde_json::Value> {
    segment_sequence(10_000)
        .map(|(zenith_deg, azimuth_deg, distance_m)| {
            json!({"zenith_deg": zenith_deg, "azimuth_deg": azimuth_deg, "distance_m": distance_m})
        })
        .collect()
}

/// The segments of the error check: (zenith°, azimuth°, length m), sun at azimuth 90°.
pub const CHECKED: [(f64, f64, f64); 6] = [
    (90.0, 90.0, 5_000.0),
    (90.0, 270.0, 30_000.0),
    (88.0, 200.0, 100_000.0),
    (80.0, 90.0, 20_000.0),
    (45.0, 0.0, 10_000.0),
    (92.0, 120.0, 2_000.0),
];

/// Measures `preset_name` with `runs` timing runs and `paths` reference paths per segment.
pub fn measure(preset_name: &str, runs: usize, paths: usize) -> Option<AerialRow> {
    let a = Arc::new(Atmosphere::new(&preset(preset_name)?).ok()?);
    let t0 = Instant::now();
    let lut = LutSet::build_domain(Arc::clone(&a), LutOptions::default(), Domain::Full);
    let full_ms = t0.elapsed().as_secs_f64() * 1e3;
    let sun = json!({"zenith_deg": 60, "azimuth_deg": 90});
    let body = json!({"atmosphere": {"preset": preset_name}, "observer": {"altitude_m": 2},
                      "sun": sun, "segments": segment_list()});
    let req: SegmentsRequest = serde_json::from_value(body).ok()?;
    let valid = req.validate().ok()?;
    let per_s = median(
        (0..runs)
            .map(|_| {
                let t = Instant::now();
                let ans = segments_answer(&valid, &lut, 0.0);
                std::hint::black_box(ans);
                valid.segments.len() as f64 / t.elapsed().as_secs_f64()
            })
            .collect(),
    );
    let body = json!({"atmosphere": {"preset": preset_name}, "observer": {"altitude_m": 2},
                      "sun": sun, "camera": {"forward": {"zenith_deg": 85, "azimuth_deg": 90}}});
    let vol: AerialVolumeRequest = serde_json::from_value(body).ok()?;
    let vol = vol.validate().ok()?;
    let volume = |set: &LutSet| aerial_volume(&vol, set, Froxels::Columns).1;
    let warm = median(
        (0..runs)
            .map(|_| {
                let t = Instant::now();
                std::hint::black_box(volume(&lut));
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect(),
    );
    let mut cold_data = Vec::new();
    let cold = median(
        (0..runs)
            .map(|_| {
                let t = Instant::now();
                let set =
                    LutSet::build_domain(Arc::clone(&a), LutOptions::default(), vol.scene.domain());
                cold_data = volume(&set);
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect(),
    );
    let (cold_vs_warm_p95, cold_vs_warm_max) = differences(&cold_data, &volume(&lut), 1, 6);
    let e = errors(&a, &lut, paths);
    Some(AerialRow {
        preset: preset_name.to_string(),
        segments_per_s: per_s,
        volume_warm_ms: warm,
        volume_cold_ms: cold,
        volume_full_cold_ms: warm + full_ms,
        cold_vs_warm_p95,
        cold_vs_warm_max,
        day_rms: e.full.0,
        other_worst: e.full.1,
        scene_day_rms: e.scene.0,
        scene_other_worst: e.scene.1,
        reference_noise: e.noise,
    })
}

/// (95th percentile, largest) relative difference of channel `ch` of two volumes of `c`
/// channels per froxel.
fn differences(a: &[f32], b: &[f32], ch: usize, c: usize) -> (f64, f64) {
    let mut d: Vec<f64> = a
        .chunks(c)
        .zip(b.chunks(c))
        .map(|(x, y)| (x[ch] as f64 / y[ch] as f64 - 1.0).abs())
        .collect();
    d.sort_by(f64::total_cmp);
    let at = |q: f64| d.get(((d.len() as f64 * q) as usize).min(d.len().saturating_sub(1)));
    (
        at(0.95).copied().unwrap_or(f64::NAN),
        d.last().copied().unwrap_or(f64::NAN),
    )
}

/// Errors against the reference: (RMS by day, worst at sunset or on the ground) for the full
/// set and for the observer's scene set, and the largest reference noise; relative.
struct Errors {
    full: (f64, f64),
    scene: (f64, f64),
    noise: f64,
}

fn errors(a: &Arc<Atmosphere>, lut: &LutSet, paths: usize) -> Errors {
    let conv = UnitConverter::new(a, Units::Luminance);
    let y = |v: &[f64]| conv.to_srgb(v)[1];
    // Per set: (sum of squares by day, count, worst otherwise).
    let mut acc = [(0.0, 0usize, 0f64); 2];
    let mut noise = 0f64;
    let r = a.bottom_radius + 10.0;
    let inscatter = |set: &LutSet, view: DVec3, sun: DVec3, d: f64| -> Vec<f64> {
        let mut out = vec![SegmentLight::default(); set.groups.len()];
        set.segment(r, (view, sun), d, &mut SegmentScratch::default(), &mut out);
        out.iter()
            .flat_map(|s| s.inscatter.to_array())
            .take(a.channels())
            .map(f64::from)
            .collect()
    };
    for sun_zenith in [50.0, 88.0] {
        let sun = dir(sun_zenith, 90.0);
        let scene = LutSet::build_domain(
            Arc::clone(a),
            LutOptions::default(),
            Domain::Scene {
                observer_radius: r,
                mu_s: sun.y,
                ground_views: true,
            },
        );
        for (z, az, d) in CHECKED {
            let view = dir(z, az);
            let opts = ReferenceOptions {
                paths,
                segment_m: Some(d),
                ..Default::default()
            };
            let truth = reference::radiance(a, r, view.to_array(), sun.to_array(), &opts);
            let want = y(&truth.radiance);
            noise = noise.max(y(&truth.std_error).abs() / want);
            for (set, acc) in [lut, &scene].into_iter().zip(acc.iter_mut()) {
                let err = y(&inscatter(set, view, sun, d)) / want - 1.0;
                if sun_zenith < 80.0 && z <= 90.0 {
                    acc.0 += err * err;
                    acc.1 += 1;
                } else {
                    acc.2 = acc.2.max(err.abs());
                }
            }
        }
    }
    let figures = |(sq, n, worst): (f64, usize, f64)| ((sq / n.max(1) as f64).sqrt(), worst);
    Errors {
        full: figures(acc[0]),
        scene: figures(acc[1]),
        noise,
    }
}

/// The rows as a Markdown table.
pub fn markdown(rows: &[AerialRow]) -> String {
    let mut s = String::from(
        "| preset | segments/s (10 000 per request, warm) | 32³ volume warm | 32³ volume cold (scene set) | 32³ volume with the full set's build | cold vs warm volume, 550 nm (p95 / max) | in-scatter vs reference, full set: RMS by day / worst sunset or ground | the same, scene set | largest reference noise |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        s.push_str(&format!(
            "| {} | {:.0} | {:.1} ms | {:.1} ms | {:.0} ms | {:.1} % / {:.1} % | {:.2} % / {:.1} % | {:.2} % / {:.1} % | {:.1} % |\n",
            r.preset,
            r.segments_per_s,
            r.volume_warm_ms,
            r.volume_cold_ms,
            r.volume_full_cold_ms,
            100.0 * r.cold_vs_warm_p95,
            100.0 * r.cold_vs_warm_max,
            100.0 * r.day_rms,
            100.0 * r.other_worst,
            100.0 * r.scene_day_rms,
            100.0 * r.scene_other_worst,
            100.0 * r.reference_noise
        ));
    }
    s
}
