//! Sunset and twilight against the stored reference: every bench scene with the sun 80° or more
//! from the zenith, full set and scene plan, scored view by view without any Monte Carlo (the reference
//! is the stored one), as a table and a plot of sky error against the sun's zenith angle.
//! `skyserve bench --twilight-only` runs it in a few minutes on 2 cores.

use super::plot::Frame;
use super::stored::{self, StoredReference};
use super::{BenchScene, scenes, sun_direction};
use crate::atmosphere::{Atmosphere, AtmosphereSpec};
use crate::lut::{Domain, LutOptions, LutSet, Quality};
use serde::Serialize;
use std::sync::Arc;

/// Scenes with the sun at least this far from the zenith are scored: the last daylight sun
/// of the bench (80°) anchors the curve.
pub const FROM_SUN_ZENITH_DEG: f64 = 80.0;

/// The targets the plot draws (docs/accuracy.md, "Targets"): sky RMS per scene by day and
/// from sun 85° on.
const DAY_TARGET_PCT: f64 = 1.0;
const TWILIGHT_TARGET_PCT: f64 = 3.0;

/// One scene's errors under one plan and quality.
#[derive(Clone, Debug, Serialize)]
pub struct TwilightRow {
    pub family: String,
    pub quality: String,
    /// `full` or `scene`.
    pub domain: String,
    pub altitude_m: f64,
    pub sun_zenith_deg: f64,
    /// Relative luminance errors, as fractions.
    pub sky_rms: f64,
    pub sky_max: f64,
    pub ground_rms: f64,
    /// RMS relative standard error of the stored reference over the views scored.
    pub noise_rms: f64,
    pub views_scored: usize,
}

/// Scores every stored sunset and twilight scene of the bench at each of `qualities`.
/// `progress(done, total, what)` after each set built.
pub fn run(
    stored: &StoredReference,
    qualities: &[Quality],
    mut progress: impl FnMut(usize, usize, &str),
) -> Result<Vec<TwilightRow>, String> {
    let all: Vec<BenchScene> = scenes(false)
        .into_iter()
        .filter(|s| s.sun_zenith_deg >= FROM_SUN_ZENITH_DEG && stored.scene(s).is_some())
        .collect();
    let families = ["earth", "rayleigh-only", "earth-hazy"];
    let scene_sets = all.iter().filter(|s| s.altitude_m < 100_000.0).count();
    let total = qualities.len() * (families.len() + scene_sets);
    let mut done = 0;
    let mut rows = Vec::new();
    for &quality in qualities {
        let options = LutOptions {
            quality,
            ..Default::default()
        };
        for family in families {
            let spec = AtmosphereSpec::Preset {
                preset: family.to_string(),
            };
            let atm = Arc::new(Atmosphere::from_spec(&spec).map_err(|e| e.to_string())?);
            let full = LutSet::build_domain(atm.clone(), options, Domain::Full);
            done += 1;
            progress(done, total, &format!("{family} {quality:?} full set"));
            for scene in all.iter().filter(|s| s.family == family) {
                rows.extend(row(&full, stored, scene, "full"));
                if scene.altitude_m < 100_000.0 {
                    let domain = Domain::Scene {
                        observer_radius: atm.bottom_radius + scene.altitude_m,
                        mu_s: sun_direction(scene).y,
                        ground_views: true,
                    };
                    let plan = LutSet::build_domain(atm.clone(), options, domain);
                    rows.extend(row(&plan, stored, scene, "scene"));
                    done += 1;
                    progress(done, total, &scene.name());
                }
            }
        }
    }
    Ok(rows)
}

fn row(
    lut: &LutSet,
    stored: &StoredReference,
    scene: &BenchScene,
    domain: &str,
) -> Option<TwilightRow> {
    let e = stored::score(lut, stored, scene)?;
    Some(TwilightRow {
        family: scene.family.to_string(),
        quality: format!("{:?}", lut.options.quality).to_lowercase(),
        domain: domain.to_string(),
        altitude_m: scene.altitude_m,
        sun_zenith_deg: scene.sun_zenith_deg,
        sky_rms: e.sky_rms,
        sky_max: e.sky_max,
        ground_rms: e.ground_rms,
        noise_rms: e.noise_rms,
        views_scored: e.views_scored,
    })
}

fn sorted_unique(mut v: Vec<f64>) -> Vec<f64> {
    v.sort_by(f64::total_cmp);
    v.dedup();
    v
}

/// One Markdown table per family and quality: a row per observer and plan, a column per sun,
/// each cell "sky RMS / worst view (ground RMS)" in percent; the last row the reference's
/// noise (its largest over the observers).
pub fn markdown(rows: &[TwilightRow]) -> String {
    let suns = sorted_unique(rows.iter().map(|r| r.sun_zenith_deg).collect());
    let mut keys: Vec<(String, String)> = rows
        .iter()
        .map(|r| (r.family.clone(), r.quality.clone()))
        .collect();
    keys.dedup();
    let mut s = String::new();
    for (family, quality) in keys {
        let group: Vec<&TwilightRow> = rows
            .iter()
            .filter(|r| r.family == family && r.quality == quality)
            .collect();
        s += &format!(
            "\n`{family}`, `{quality}`: sky RMS / worst view (ground RMS), %, against the stored \
             reference\n\n| observer, plan |"
        );
        for z in &suns {
            s += &format!(" sun {z}° |");
        }
        s += "\n|---|";
        s += &"---:|".repeat(suns.len());
        s += "\n";
        let altitudes = sorted_unique(group.iter().map(|r| r.altitude_m).collect());
        for domain in ["full", "scene"] {
            for &h in &altitudes {
                let line: Vec<Option<&&TwilightRow>> = suns
                    .iter()
                    .map(|&z| {
                        group.iter().find(|r| {
                            r.domain == domain && r.altitude_m == h && r.sun_zenith_deg == z
                        })
                    })
                    .collect();
                if line.iter().all(|c| c.is_none()) {
                    continue;
                }
                s += &format!("| {} km, {domain} |", h / 1000.0);
                for c in line {
                    s += &match c {
                        // No sky view scored (from space every view of the bench sees
                        // the planet or black space): the ground's figure alone.
                        Some(r) if r.views_scored > 0 && r.sky_max == 0.0 => {
                            format!(" — ({:.1}) |", 100.0 * r.ground_rms)
                        }
                        Some(r) if r.views_scored > 0 => {
                            let ground = if r.ground_rms > 0.0 {
                                format!(" ({:.1})", 100.0 * r.ground_rms)
                            } else {
                                String::new()
                            };
                            format!(
                                " {:.2} / {:.1}{ground} |",
                                100.0 * r.sky_rms,
                                100.0 * r.sky_max
                            )
                        }
                        _ => " — |".to_string(),
                    };
                }
                s += "\n";
            }
        }
        s += "| reference noise (largest) |";
        for &z in &suns {
            let n = group
                .iter()
                .filter(|r| r.sun_zenith_deg == z && r.domain == "full")
                .map(|r| r.noise_rms)
                .fold(0.0, f64::max);
            s += &format!(" {:.2} |", 100.0 * n);
        }
        s += "\n";
    }
    s
}

const FRAME: Frame = Frame {
    w: 700.0,
    h: 420.0,
    left: 70.0,
    right: 240.0,
    top: 30.0,
    bottom: 50.0,
};

/// SVG text: x = sun zenith angle (°), y = sky RMS of the worst observer at that sun (%, log
/// scale), one line per family and plan; the targets drawn dashed.
pub fn svg(rows: &[TwilightRow]) -> String {
    let suns = sorted_unique(rows.iter().map(|r| r.sun_zenith_deg).collect());
    let mut keys: Vec<(String, String, String)> = rows
        .iter()
        .map(|r| (r.family.clone(), r.domain.clone(), r.quality.clone()))
        .collect();
    keys.sort();
    keys.dedup();
    // The worst observer per sun, per line.
    let lines: Vec<(String, Vec<(f64, f64)>)> = keys
        .iter()
        .map(|(family, domain, quality)| {
            let pts = suns
                .iter()
                .filter_map(|&z| {
                    let worst = rows
                        .iter()
                        .filter(|r| {
                            &r.family == family
                                && &r.domain == domain
                                && &r.quality == quality
                                && r.sun_zenith_deg == z
                                && r.views_scored > 0
                                && r.sky_max > 0.0
                        })
                        .map(|r| 100.0 * r.sky_rms)
                        .fold(0.0, f64::max);
                    (worst > 0.0).then_some((z, worst))
                })
                .collect();
            (format!("{family} ({domain}, {quality})"), pts)
        })
        .collect();
    let (z0, z1) = (
        suns.first().copied().unwrap_or(FROM_SUN_ZENITH_DEG),
        suns.last()
            .copied()
            .unwrap_or(102.0)
            .max(FROM_SUN_ZENITH_DEG + 1.0),
    );
    let (mut emin, mut emax) = (DAY_TARGET_PCT, TWILIGHT_TARGET_PCT);
    for (_, pts) in &lines {
        for &(_, e) in pts {
            emin = emin.min(e);
            emax = emax.max(e);
        }
    }
    let (e0, e1) = (emin.log10().floor(), emax.log10().ceil());
    let e1 = e1.max(e0 + 1.0);
    let f = FRAME;
    let x = |z: f64| f.x((z - z0) / (z1 - z0));
    let y = |e: f64| f.y((e.log10() - e0) / (e1 - e0));
    let mut s = f.page();
    for &z in &suns {
        s += &f.x_grid(x(z), &z.to_string());
    }
    for d in (e0 as i32)..=(e1 as i32) {
        s += &f.y_grid(y(10f64.powi(d)), &10f64.powi(d).to_string());
    }
    // The targets: 1 % up to 80°, 3 % from 85° on.
    let dash = "stroke=\"#555\" stroke-dasharray=\"5,4\"";
    s += &format!(
        "<line x1=\"{:.1}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\" {dash}/>\n\
         <line x1=\"{:.1}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\" {dash}/>\n",
        x(z0),
        y(DAY_TARGET_PCT),
        x(82.5_f64.clamp(z0, z1)),
        y(DAY_TARGET_PCT),
        x(82.5_f64.clamp(z0, z1)),
        y(TWILIGHT_TARGET_PCT),
        x(z1),
        y(TWILIGHT_TARGET_PCT)
    );
    s += &f.titles(
        "sun zenith angle, degrees",
        "sky luminance RMS error, % (worst observer)",
    );
    let colours = [
        "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b",
    ];
    for (i, (label, pts)) in lines.iter().enumerate() {
        let c = colours[i % colours.len()];
        // Scene plans dashed finely, full sets solid.
        let style = if label.contains("(scene") {
            " stroke-dasharray=\"2,2\""
        } else {
            ""
        };
        let path: Vec<String> = pts
            .iter()
            .map(|&(z, e)| format!("{:.1},{:.1}", x(z), y(e)))
            .collect();
        s += &format!(
            "<polyline points=\"{}\" fill=\"none\" stroke=\"{c}\"{style}/>\n",
            path.join(" ")
        );
        for &(z, e) in pts {
            s += &format!(
                "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"3\" fill=\"{c}\">\
                 <title>{label}, sun {z}°: {e:.2} %</title></circle>\n",
                x(z),
                y(e)
            );
        }
        let ly = f.legend_y(i);
        s += &format!(
            "<line x1=\"{:.1}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\" stroke=\"{c}\" \
             stroke-width=\"2\"{style}/><text x=\"{:.1}\" y=\"{:.1}\" font-size=\"11\">{label}</text>\n",
            f.w - f.right + 10.0,
            ly + 5.0,
            f.w - f.right + 26.0,
            ly + 5.0,
            f.w - f.right + 30.0,
            ly + 9.0
        );
    }
    s += "</svg>\n";
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fake(family: &str, domain: &str, h: f64, z: f64, sky: f64) -> TwilightRow {
        TwilightRow {
            family: family.into(),
            quality: "balanced".into(),
            domain: domain.into(),
            altitude_m: h,
            sun_zenith_deg: z,
            sky_rms: sky,
            sky_max: 2.0 * sky,
            ground_rms: 0.0,
            noise_rms: 0.01,
            views_scored: 10,
        }
    }

    /// The table puts each scene's figures in its sun's column, and the plot's line per
    /// family and plan goes through the worst observer at each sun.
    #[test]
    fn the_table_and_plot_show_each_scene_where_it_belongs() {
        let rows = vec![
            fake("earth", "full", 0.0, 90.0, 0.012),
            fake("earth", "full", 2000.0, 90.0, 0.031),
            fake("earth", "full", 0.0, 96.0, 0.047),
            fake("earth", "scene", 0.0, 96.0, 0.05),
        ];
        let md = markdown(&rows);
        assert!(md.contains("| sun 90° | sun 96° |"), "{md}");
        assert!(
            md.contains("| 0 km, full | 1.20 / 2.4 | 4.70 / 9.4 |"),
            "{md}"
        );
        assert!(md.contains("| 0 km, scene | — | 5.00 / 10.0 |"), "{md}");
        let svg = svg(&rows);
        assert!(
            svg.contains("earth (full, balanced), sun 90°: 3.10 %"),
            "{svg}"
        );
        assert!(
            svg.contains("earth (scene, balanced), sun 96°: 5.00 %"),
            "{svg}"
        );
        assert!(!svg.contains("NaN"), "{svg}");
    }
}
