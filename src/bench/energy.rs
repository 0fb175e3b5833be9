//! The energy balance of thick skies seen from above, next to their upwelling error against
//! the reference: on a near plane-parallel planet (radius 1e8 m) with no absorption, what
//! leaves the top plus what the ground absorbs is the incident flux `μs · E`
//! (docs/accuracy.md, "Energy in thick skies seen from above"; `tests/energy.rs` holds the
//! grid).

use crate::atmosphere::{Atmosphere, AtmosphereParams, MieParams, preset};
use crate::lut::{Domain, LutOptions, LutSet, Quality};
use crate::numeric::gauss_legendre;
use crate::reference::{ReferenceOptions, radiance_many};
use crate::render::{RadianceParts, radiance};
use glam::DVec3;
use std::f64::consts::PI;
use std::sync::Arc;

const NO_SUN: RadianceParts = RadianceParts { sun_disc: false };
/// The near plane-parallel planet's radius and its atmosphere's top, m.
pub const BOTTOM: f64 = 1e8;
pub const TOP: f64 = BOTTOM + 60_000.0;
const SUN_ZENITH_DEG: f64 = 30.0;

/// One thick sky at one quality and plan.
#[derive(Clone, Debug, serde::Serialize)]
pub struct EnergyRow {
    pub sky: String,
    pub quality: Quality,
    /// `"full"` or `"scene"`.
    pub plan: &'static str,
    /// (up + ground-absorbed) / (μs E) − 1, per channel.
    pub balance: [f64; 3],
    /// RMS relative error of the upwelling radiance from 59 km against the reference.
    pub upwelling_rms: [f64; 3],
    pub precompute_ms: f64,
}

/// A direction with zenith cosine `mu` at `azimuth` from the sun's plane.
pub fn dir_mu(mu: f64, azimuth: f64) -> DVec3 {
    let s = (1.0 - mu * mu).max(0.0).sqrt();
    DVec3::new(s * azimuth.sin(), mu, -s * azimuth.cos())
}

/// Earth's Rayleigh ×`k_rayleigh` on the near plane-parallel planet, no ozone, under a
/// conservative haze of vertical optical depth `haze_tau` (none at 0; scale height 1.2 km,
/// g = 0.7), over a grey ground of `albedo`.
pub fn plane_parallel(k_rayleigh: f64, haze_tau: f64, albedo: f64) -> AtmosphereParams {
    let mut p = preset("earth-rgb").expect("earth-rgb");
    p.ozone = None;
    p.mie = (haze_tau > 0.0).then(|| MieParams {
        scattering_per_m: vec![haze_tau / 1200.0; 3],
        extinction_per_m: vec![haze_tau / 1200.0; 3],
        scale_height_m: 1200.0,
        g: 0.7,
    });
    if let Some(r) = p.rayleigh.as_mut() {
        r.scattering_per_m.iter_mut().for_each(|v| *v *= k_rayleigh);
    }
    p.bottom_radius_m = BOTTOM;
    p.top_radius_m = TOP;
    p.ground_albedo = vec![albedo; 3];
    p.sun_angular_radius_rad = 0.0;
    p
}

/// `∫ L |μ| dω` over one hemisphere (`side` −1: below), 16 Gauss–Legendre points in |μ| ×
/// 24 azimuths; `tests/energy.rs` integrates with the same rule.
pub fn hemisphere_flux(l: impl Fn(DVec3) -> Vec<f64>, side: f64) -> [f64; 3] {
    let n_phi = 24;
    let mut sum = [0.0; 3];
    for (mu, w) in gauss_legendre(16, 0.0, 1.0) {
        for j in 0..n_phi {
            let phi = (j as f64 + 0.5) / n_phi as f64 * 2.0 * PI;
            let v = l(dir_mu(side * mu, phi));
            for c in 0..3 {
                sum[c] += v[c] * mu * w * 2.0 * PI / n_phi as f64;
            }
        }
    }
    sum
}

fn scene(atm: &Arc<Atmosphere>, q: Quality, r: f64, mu_s: f64) -> LutSet {
    LutSet::build_domain(
        atm.clone(),
        LutOptions {
            quality: q,
            ..Default::default()
        },
        Domain::Scene {
            observer_radius: r,
            mu_s,
            ground_views: true,
        },
    )
}

/// The thick skies at each quality, full set and scene plan, with `paths` reference paths
/// per upwelling view.
pub fn run(qualities: &[Quality], paths: usize) -> Vec<EnergyRow> {
    let skies = [
        ("rayleigh ×10, white ground", plane_parallel(10.0, 0.0, 1.0)),
        ("rayleigh ×10, black ground", plane_parallel(10.0, 0.0, 0.0)),
        (
            "haze τ 2 (g 0.7), white ground",
            plane_parallel(1.0, 2.0, 1.0),
        ),
    ];
    let sun = dir_mu(SUN_ZENITH_DEG.to_radians().cos(), PI / 2.0);
    let eye = TOP - 1000.0;
    let views: Vec<DVec3> = [-1.0, -0.7, -0.4, -0.2, -0.08]
        .iter()
        .flat_map(|&mu| [dir_mu(mu, PI / 2.0), dir_mu(mu, -PI / 2.0)])
        .collect();
    let mut rows = Vec::new();
    if qualities.is_empty() {
        return rows;
    }
    for (name, p) in skies {
        let atm = Arc::new(Atmosphere::new(&p).expect("valid thick sky"));
        let arrays: Vec<[f64; 3]> = views.iter().map(|v| v.to_array()).collect();
        let o = ReferenceOptions {
            paths,
            seed: 11,
            ..Default::default()
        };
        let refs = radiance_many(&atm, eye, &arrays, sun.to_array(), &o);
        let albedo = p.ground_albedo[0];
        for &q in qualities {
            for plan in ["full", "scene"] {
                let t0 = std::time::Instant::now();
                let (top, eye_set, ground) = if plan == "full" {
                    let full = LutSet::build(
                        atm.clone(),
                        LutOptions {
                            quality: q,
                            ..Default::default()
                        },
                    );
                    (full.clone(), full.clone(), full)
                } else {
                    let g = if albedo < 1.0 {
                        scene(&atm, q, BOTTOM, sun.y)
                    } else {
                        scene(&atm, q, TOP, sun.y)
                    };
                    (scene(&atm, q, TOP, sun.y), scene(&atm, q, eye, sun.y), g)
                };
                let precompute_ms = t0.elapsed().as_secs_f64() * 1e3;
                let up = hemisphere_flux(|v| radiance(&top, TOP, v, sun, NO_SUN), -1.0);
                let absorbed: [f64; 3] = if albedo < 1.0 {
                    let g = &ground.groups[0];
                    let direct = g.sun.direct_irradiance_factor(BOTTOM, sun.y)
                        * g.coefficients.solar_irradiance;
                    let diffuse =
                        hemisphere_flux(|v| radiance(&ground, BOTTOM, v, sun, NO_SUN), 1.0);
                    std::array::from_fn(|c| (1.0 - albedo) * (direct[c] as f64 + diffuse[c]))
                } else {
                    [0.0; 3]
                };
                let balance = std::array::from_fn(|c| {
                    (up[c] + absorbed[c]) / (p.solar_irradiance[c] * sun.y) - 1.0
                });
                let mut sq = [0.0; 3];
                for (v, rf) in views.iter().zip(&refs) {
                    let l = radiance(&eye_set, eye, *v, sun, NO_SUN);
                    for c in 0..3 {
                        sq[c] += (l[c] / rf.radiance[c] - 1.0).powi(2);
                    }
                }
                let upwelling_rms = std::array::from_fn(|c| (sq[c] / views.len() as f64).sqrt());
                rows.push(EnergyRow {
                    sky: name.to_string(),
                    quality: q,
                    plan,
                    balance,
                    upwelling_rms,
                    precompute_ms,
                });
            }
        }
    }
    rows
}

/// The rows as a Markdown table.
pub fn markdown(rows: &[EnergyRow]) -> String {
    let mut s = String::from(
        "Thick skies seen from above (plane-parallel planet, sun 30°; 680 / 550 / 440 nm):\n\n\
         | sky | quality | plan | energy balance % | upwelling RMS % vs reference | precompute ms |\n\
         |---|---|---|---:|---:|---:|\n",
    );
    let pct = |v: &[f64; 3], sign: bool| {
        v.iter()
            .map(|x| {
                if sign {
                    format!("{:+.1}", 100.0 * x)
                } else {
                    format!("{:.1}", 100.0 * x)
                }
            })
            .collect::<Vec<_>>()
            .join(" / ")
    };
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {:.0} |\n",
            r.sky,
            r.quality.name(),
            r.plan,
            pct(&r.balance, true),
            pct(&r.upwelling_rms, false),
            r.precompute_ms
        ));
    }
    s
}
