//! `skyserve bench`: error against run time for every quality level on a fixed set of scenes.
//!
//! For each atmosphere family and quality level the full-domain LUT set is built once, cold
//! (the precompute does not depend on the scene); every scene is then scored against the
//! reference: relative luminance error over a fixed grid of view directions, sky and ground
//! views apart, with the reference's own noise stated next to it.

pub mod aerial;
pub mod colour;
pub mod colour_fit;
pub mod energy;
pub mod plot;
pub mod stored;
pub mod targets;
pub mod twilight;

use crate::atmosphere::spectrum::xyz_weights_for;
use crate::atmosphere::{Atmosphere, AtmosphereSpec};
use crate::bake::bake_equirect;
use crate::geometry::{direction_from_angles, horizon_cosine};
use crate::lut::{Domain, LutOptions, LutSet, Quality};
use crate::reference::{ReferenceOptions, radiance_many};
use crate::render::request::Scene;
use crate::render::units::{UnitConverter, Units};
use crate::render::{RadianceParts, radiance_groups};
use glam::{DVec3, Vec4};
use serde::Serialize;
use std::sync::Arc;
use std::time::Instant;

/// One scene: an atmosphere family, an observer altitude and a sun zenith angle.
#[derive(Clone, Debug, Serialize)]
pub struct BenchScene {
    pub family: &'static str,
    pub altitude_m: f64,
    pub sun_zenith_deg: f64,
}

impl BenchScene {
    pub fn name(&self) -> String {
        format!(
            "{} h={}m sun={}°",
            self.family, self.altitude_m, self.sun_zenith_deg
        )
    }
}

/// The fixed scene set (`quick`: a subset that runs in under two minutes on 2 cores).
pub fn scenes(quick: bool) -> Vec<BenchScene> {
    let (families, altitudes, suns): (&[&'static str], &[f64], &[f64]) = if quick {
        (&["earth"], &[0.0, 30_000.0], &[0.0, 45.0, 80.0, 96.0])
    } else {
        (
            &["earth", "earth-hazy", "rayleigh-only"],
            &[0.0, 2_000.0, 30_000.0, 400_000.0],
            &[0.0, 45.0, 80.0, 85.0, 90.0, 93.0, 96.0, 99.0, 102.0],
        )
    };
    let mut v = Vec::new();
    for &family in families {
        for &altitude_m in altitudes {
            for &sun_zenith_deg in suns {
                v.push(BenchScene {
                    family,
                    altitude_m,
                    sun_zenith_deg,
                });
            }
        }
    }
    v
}

/// The fixed view grid: zenith 2.5°–177.5° every 10° plus four views around 90°, at four
/// azimuths relative to the sun (0°, 60°, 120°, 180°). The sun is at azimuth 90°.
pub fn view_grid() -> Vec<DVec3> {
    let mut zeniths: Vec<f64> = (0..18).map(|i| 2.5 + 10.0 * i as f64).collect();
    zeniths.extend([88.0, 89.5, 90.5, 92.0]);
    let mut v = Vec::new();
    for z in zeniths {
        for rel in [0.0, 60.0, 120.0, 180.0] {
            let a = (90.0f64 + rel).to_radians();
            v.push(DVec3::from_array(direction_from_angles(z.to_radians(), a)));
        }
    }
    v
}

/// One row of the report.
#[derive(Clone, Debug, Serialize)]
pub struct BenchRow {
    pub quality: String,
    pub scene: String,
    pub family: String,
    /// `full` (the whole domain) or `scene` (a plan for this scene only).
    pub domain: String,
    pub precompute_ms: f64,
    pub query_us_per_view: f64,
    pub bake_ms: f64,
    pub lut_bytes: usize,
    pub orders: u32,
    pub converged: bool,
    /// Over sky and ground views together.
    pub rms_rel_err: f64,
    pub max_rel_err: f64,
    pub sky_rms_rel_err: f64,
    pub sky_max_rel_err: f64,
    pub ground_rms_rel_err: f64,
    pub ground_max_rel_err: f64,
    /// RMS of the reference's relative standard error over the views scored.
    pub reference_noise_rel: f64,
    pub views_scored: usize,
    /// Colour against the dense spectral truth (48 wavelengths, `balanced` full set, twenty
    /// orders): the largest CIE xy distance and relative luminance difference over the views.
    /// At other qualities and in scene plans it holds their table error too (at `draft` in
    /// twilight, mostly that).
    pub colour_max_dxy: f64,
    pub colour_max_dy: f64,
}

/// How hard to work.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    pub quick: bool,
    pub reference_paths: usize,
    pub qualities: Vec<Quality>,
    /// The stored reference to score against where it holds the scene ([`stored`]); `None`:
    /// every scene's reference computed afresh.
    pub stored: Option<stored::StoredReference>,
}

impl BenchOptions {
    pub fn new(quick: bool) -> BenchOptions {
        BenchOptions {
            quick,
            reference_paths: if quick { 1024 } else { 2048 },
            qualities: Quality::ALL.to_vec(),
            stored: None,
        }
    }
}

/// Views whose reference luminance is below this fraction of the scene's brightest view are
/// not scored (black space, the night side): a relative error of nothing means nothing.
const SCORE_FLOOR: f64 = 1e-4;

/// Views whose reference is noisier than this (relative standard error) are not scored: the
/// error column would measure the reference, not the LUT. `views_scored` says how many count.
const NOISE_CEILING: f64 = 0.05;

/// Twilight references take this many times the paths, each path estimating its next order
/// in the lit part of its next ray ([`twilight_estimates`]): light that reaches the eye after
/// the sun has set comes down rare paths through the lit upper atmosphere.
const TWILIGHT_PATHS: usize = 2;

/// Seed of every scene's reference.
const REFERENCE_SEED: u64 = 2026;

/// Whether a scene's reference takes the lit-part estimates
/// ([`ReferenceOptions::line_estimates`]): from sun 90° on. By day a path's next collision is
/// nearly always lit and the point estimate does as well for a third of the cost; in
/// twilight from the ground it leaves most paths dark (sun 96°, views from 2 m: 4–15 times
/// the variance per unit of time; sun 102°: no light at all from 1024 paths where the lit
/// part finds it).
pub fn twilight_estimates(scene: &BenchScene) -> bool {
    scene.sun_zenith_deg >= 90.0
}

/// Paths per view of a scene's reference at `paths` by day.
fn scene_paths(scene: &BenchScene, paths: usize) -> usize {
    if twilight_estimates(scene) {
        paths * TWILIGHT_PATHS
    } else {
        paths
    }
}

/// The reference for one scene, computed once and shared by every quality level.
struct SceneReference {
    luminance: Vec<f64>,
    noise: Vec<f64>,
    ground: Vec<bool>,
}

fn reference_for(
    atm: &Atmosphere,
    scene: &BenchScene,
    views: &[DVec3],
    paths: usize,
) -> SceneReference {
    let conv = UnitConverter::new(atm, Units::Luminance);
    let r = atm.bottom_radius + scene.altitude_m;
    let sun = sun_direction(scene);
    let vs: Vec<[f64; 3]> = views.iter().map(|v| v.to_array()).collect();
    let opts = ReferenceOptions {
        paths: scene_paths(scene, paths),
        seed: REFERENCE_SEED,
        line_estimates: twilight_estimates(scene),
        ..Default::default()
    };
    let refs = radiance_many(atm, r, &vs, sun.to_array(), &opts);
    let mu_h = horizon_cosine(r, atm.bottom_radius);
    SceneReference {
        luminance: refs.iter().map(|x| conv.luminance(&x.radiance)).collect(),
        noise: refs.iter().map(|x| conv.luminance(&x.std_error)).collect(),
        ground: views.iter().map(|v| v.y < mu_h).collect(),
    }
}

/// The sun of a bench scene: at its zenith angle, azimuth 90°.
pub fn sun_direction(scene: &BenchScene) -> DVec3 {
    DVec3::from_array(direction_from_angles(
        scene.sun_zenith_deg.to_radians(),
        90f64.to_radians(),
    ))
}

/// RMS and max of a list.
fn rms_max(e: &[f64]) -> (f64, f64) {
    if e.is_empty() {
        return (0.0, 0.0);
    }
    let rms = (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt();
    (rms, e.iter().fold(0.0f64, |m, x| m.max(x.abs())))
}

/// Runs the benchmark. `progress(done, total, what)` is called as work completes.
pub fn run(opts: &BenchOptions, mut progress: impl FnMut(usize, usize, &str)) -> Vec<BenchRow> {
    if opts.qualities.is_empty() {
        return Vec::new();
    }
    let scenes = scenes(opts.quick);
    let views = view_grid();
    let mut families: Vec<&'static str> = scenes.iter().map(|s| s.family).collect();
    families.dedup();
    let total = scenes.len() * (1 + 2 * opts.qualities.len());
    let mut done = 0;
    let mut rows = Vec::new();
    for family in families {
        let spec = AtmosphereSpec::Preset {
            preset: family.to_string(),
        };
        let Ok(atm) = Atmosphere::from_spec(&spec) else {
            continue;
        };
        let atm = Arc::new(atm);
        let fam_scenes: Vec<&BenchScene> = scenes.iter().filter(|s| s.family == family).collect();
        let owned: Vec<BenchScene> = fam_scenes.iter().map(|s| (*s).clone()).collect();
        let truth = colour::dense_truth(&owned, LutOptions::default());
        progress(done, total, &format!("dense spectral truth {family}"));
        let refs: Vec<SceneReference> = fam_scenes
            .iter()
            .map(|s| {
                let kept = opts.stored.as_ref().and_then(|st| Some((st, st.scene(s)?)));
                let r = match kept {
                    Some((st, scene)) => st.scene_reference(&atm, scene),
                    None => reference_for(&atm, s, &views, opts.reference_paths),
                };
                done += 1;
                progress(done, total, &format!("reference {}", s.name()));
                r
            })
            .collect();
        for &quality in &opts.qualities {
            let options = LutOptions {
                quality,
                ..Default::default()
            };
            let t0 = Instant::now();
            let lut = LutSet::build_domain(atm.clone(), options, Domain::Full);
            let precompute_ms = t0.elapsed().as_secs_f64() * 1e3;
            for ((scene, sref), (_, xyz)) in fam_scenes.iter().zip(&refs).zip(&truth) {
                let sref = (sref, xyz.as_slice());
                rows.push(score(&lut, scene, sref, &views, precompute_ms, "full"));
                done += 1;
                progress(done, total, &format!("{} {}", quality.name(), scene.name()));
            }
            // The scene plan: one cold build per scene.
            for ((scene, sref), (_, xyz)) in fam_scenes.iter().zip(&refs).zip(&truth) {
                let sref = (sref, xyz.as_slice());
                let domain = Domain::Scene {
                    observer_radius: atm.bottom_radius + scene.altitude_m,
                    mu_s: sun_direction(scene).y,
                    ground_views: true,
                };
                let t0 = Instant::now();
                let lut = LutSet::build_domain(atm.clone(), options, domain);
                let precompute_ms = t0.elapsed().as_secs_f64() * 1e3;
                let label = if lut.skyview.is_some() {
                    "scene"
                } else {
                    "scene→full"
                };
                rows.push(score(&lut, scene, sref, &views, precompute_ms, label));
                done += 1;
                progress(
                    done,
                    total,
                    &format!("{} scene {}", quality.name(), scene.name()),
                );
            }
        }
    }
    rows
}

/// One scene's relative luminance errors against its reference over the views scored (bright
/// enough and not too noisy: [`SCORE_FLOOR`], [`NOISE_CEILING`]), sky and ground apart.
#[derive(Clone, Copy, Debug)]
pub struct SceneErrors {
    pub rms: f64,
    pub max: f64,
    pub sky_rms: f64,
    pub sky_max: f64,
    pub ground_rms: f64,
    pub ground_max: f64,
    /// RMS of the reference's relative standard error over the views scored.
    pub noise_rms: f64,
    pub views_scored: usize,
}

/// What a set shows the observer of a bench scene (sun disc left out), view by view.
struct SceneLight<'a> {
    lut: &'a LutSet,
    conv: UnitConverter,
    r: f64,
    sun: DVec3,
    groups: Vec<Vec4>,
}

impl<'a> SceneLight<'a> {
    fn new(lut: &'a LutSet, scene: &BenchScene) -> SceneLight<'a> {
        let atm = &lut.atmosphere;
        SceneLight {
            lut,
            conv: UnitConverter::new(atm, Units::Luminance),
            r: atm.bottom_radius + scene.altitude_m,
            sun: sun_direction(scene),
            groups: vec![Vec4::ZERO; lut.groups.len()],
        }
    }

    /// The radiance along `v`, per channel.
    fn spectrum(&mut self, v: DVec3) -> Vec<f64> {
        let parts = RadianceParts { sun_disc: false };
        radiance_groups(self.lut, self.r, v, self.sun, parts, &mut self.groups);
        crate::render::spread(&self.groups, self.lut.atmosphere.channels())
    }

    /// The luminance along `v`.
    fn luminance(&mut self, v: DVec3) -> f64 {
        let l = self.spectrum(v);
        self.conv.luminance(&l)
    }
}

fn scene_errors(
    lut: &LutSet,
    scene: &BenchScene,
    sref: &SceneReference,
    views: &[DVec3],
) -> SceneErrors {
    let mut light = SceneLight::new(lut, scene);
    let brightest = sref.luminance.iter().cloned().fold(0.0, f64::max);
    let (mut all, mut sky, mut ground, mut noise) = (vec![], vec![], vec![], vec![]);
    for (i, v) in views.iter().enumerate() {
        let y_ref = sref.luminance[i];
        let bright_enough = y_ref > SCORE_FLOOR * brightest; // false for NaN too
        if !bright_enough || sref.noise[i] > NOISE_CEILING * y_ref {
            continue;
        }
        let e = light.luminance(*v) / y_ref - 1.0;
        all.push(e);
        noise.push(sref.noise[i] / y_ref);
        if sref.ground[i] {
            ground.push(e);
        } else {
            sky.push(e);
        }
    }
    let (rms, max) = rms_max(&all);
    let (sky_rms, sky_max) = rms_max(&sky);
    let (ground_rms, ground_max) = rms_max(&ground);
    SceneErrors {
        rms,
        max,
        sky_rms,
        sky_max,
        ground_rms,
        ground_max,
        noise_rms: rms_max(&noise).0,
        views_scored: all.len(),
    }
}

/// Scores one LUT set on one scene.
fn score(
    lut: &LutSet,
    scene: &BenchScene,
    (sref, truth): (&SceneReference, &[[f64; 3]]),
    views: &[DVec3],
    precompute_ms: f64,
    domain: &str,
) -> BenchRow {
    let atm = &lut.atmosphere;
    let mut light = SceneLight::new(lut, scene);
    let (r, sun) = (light.r, light.sun);
    // Query time: 10 000 views, the grid repeated.
    let t0 = Instant::now();
    let mut sink = 0.0;
    for i in 0..10_000 {
        sink += light.luminance(views[i % views.len()]);
    }
    let query_us_per_view = t0.elapsed().as_secs_f64() * 1e6 / 10_000.0;
    std::hint::black_box(sink);
    // Bake time of a 1024×512 map.
    let scene_req = Scene {
        atmosphere: atm.clone(),
        observer_radius: r,
        sun,
        options: lut.options,
        units: Units::Luminance,
        sun_disc: false,
    };
    let t1 = Instant::now();
    let map = bake_equirect(lut, &scene_req, 1024);
    let bake_ms = t1.elapsed().as_secs_f64() * 1e3;
    std::hint::black_box(&map);
    let SceneErrors {
        rms,
        max,
        sky_rms,
        sky_max,
        ground_rms: g_rms,
        ground_max: g_max,
        noise_rms,
        views_scored,
    } = scene_errors(lut, scene, sref, views);
    let weights = xyz_weights_for(&atm.wavelengths_nm);
    let xyz: Vec<[f64; 3]> = views
        .iter()
        .map(|&v| colour::to_xyz(&weights, &light.spectrum(v)))
        .collect();
    let colour = colour::compare("", scene, &xyz, truth);
    BenchRow {
        quality: lut.options.quality.name().to_string(),
        scene: scene.name(),
        family: scene.family.to_string(),
        domain: domain.to_string(),
        precompute_ms,
        query_us_per_view,
        bake_ms,
        lut_bytes: lut.bytes(),
        orders: lut.orders.orders_computed,
        converged: lut.orders.converged,
        rms_rel_err: rms,
        max_rel_err: max,
        sky_rms_rel_err: sky_rms,
        sky_max_rel_err: sky_max,
        ground_rms_rel_err: g_rms,
        ground_max_rel_err: g_max,
        reference_noise_rel: noise_rms,
        views_scored,
        colour_max_dxy: colour.max_dxy,
        colour_max_dy: colour.max_dy,
    }
}

/// The report as a Markdown table, one line per (quality, scene).
pub fn markdown_table(rows: &[BenchRow]) -> String {
    let mut s = String::from(
        "| quality | domain | scene | precompute ms | query µs/view | bake 1024×512 ms | LUT MiB | orders | sky RMS % | sky max % | ground RMS % | ground max % | ref noise % | colour Δxy max | colour ΔY max % |\n|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        s += &format!(
            "| {} | {} | {} | {:.0} | {:.2} | {:.1} | {:.1} | {}{} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.4} | {:.2} |\n",
            r.quality,
            r.domain,
            r.scene,
            r.precompute_ms,
            r.query_us_per_view,
            r.bake_ms,
            r.lut_bytes as f64 / (1 << 20) as f64,
            r.orders,
            if r.converged { "" } else { "*" },
            100.0 * r.sky_rms_rel_err,
            100.0 * r.sky_max_rel_err,
            100.0 * r.ground_rms_rel_err,
            100.0 * r.ground_max_rel_err,
            100.0 * r.reference_noise_rel,
            r.colour_max_dxy,
            100.0 * r.colour_max_dy,
        );
    }
    s
}

/// One line per (quality, family): medians over the family's scenes.
pub fn summary_table(rows: &[BenchRow]) -> String {
    let mut s = String::from(
        "| quality | domain | family | precompute ms | bake ms | sky RMS % (median / worst scene) | ground RMS % (median / worst) | orders |\n|---|---|---|---:|---:|---:|---:|---:|\n",
    );
    let mut keys: Vec<(String, String, String)> = rows
        .iter()
        .map(|r| (r.quality.clone(), r.domain.clone(), r.family.clone()))
        .collect();
    keys.dedup();
    for (q, d, f) in keys {
        let g: Vec<&BenchRow> = rows
            .iter()
            .filter(|r| r.quality == q && r.domain == d && r.family == f)
            .collect();
        let med = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            if v.is_empty() { 0.0 } else { v[v.len() / 2] }
        };
        let worst = |v: Vec<f64>| v.into_iter().fold(0.0f64, f64::max);
        let sky: Vec<f64> = g.iter().map(|r| r.sky_rms_rel_err).collect();
        let ground: Vec<f64> = g.iter().map(|r| r.ground_rms_rel_err).collect();
        s += &format!(
            "| {q} | {d} | {f} | {:.0} | {:.1} | {:.2} / {:.2} | {:.2} / {:.2} | {} |\n",
            med(g.iter().map(|r| r.precompute_ms).collect()),
            med(g.iter().map(|r| r.bake_ms).collect()),
            100.0 * med(sky.clone()),
            100.0 * worst(sky),
            100.0 * med(ground.clone()),
            100.0 * worst(ground),
            g.iter().map(|r| r.orders).max().unwrap_or(0),
        );
    }
    s
}
