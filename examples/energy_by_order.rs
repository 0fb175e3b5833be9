//! Where a thick sky's light goes, order by order: the flux the tables send up through the
//! top of a near plane-parallel planet (radius 1e8 m, no absorption) with the orders capped
//! at k, against the reference's light tracer cut at k vertices (order 1: its quadrature).
//!
//! ```sh
//! cargo run --release --example energy_by_order -- \
//!     K_RAYLEIGH HAZE_TAU ALBEDO QUALITY full|scene SUN_ZENITH_DEG ORDERS [PATHS]
//! # Rayleigh ×10 over a white ground, draft full set, sun 60°, orders 1, 2, 5 and all (0):
//! cargo run --release --example energy_by_order -- 10 0 1 draft full 60 1,2,5,0 20000
//! ```
//!
//! Each line: per channel, the tables' flux per unit μs·E, the reference's with its standard
//! error, and their difference. Over a white ground all orders must come to 1.
#![allow(clippy::needless_range_loop)]
use skyserve::atmosphere::Atmosphere;
use skyserve::bench::energy::{TOP, dir_mu, hemisphere_flux, plane_parallel};
use skyserve::lut::{Domain, LutOptions, LutSet, Quality};
use skyserve::reference::{ReferenceOptions, energy_balance, single_scattering};
use skyserve::render::{RadianceParts, radiance};
use std::f64::consts::PI;
use std::sync::Arc;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let k: f64 = a[1].parse().unwrap();
    let tau: f64 = a[2].parse().unwrap();
    let albedo: f64 = a[3].parse().unwrap();
    let q = Quality::parse(&a[4]).unwrap();
    let scene = a[5] == "scene";
    let sun_deg: f64 = a[6].parse().unwrap();
    let orders: Vec<u32> = a[7].split(',').map(|s| s.parse().unwrap()).collect();
    let paths: usize = a.get(8).map_or(40000, |s| s.parse().unwrap());
    let p = plane_parallel(k, tau, albedo);
    let atm = Arc::new(Atmosphere::new(&p).unwrap());
    let sun = dir_mu(sun_deg.to_radians().cos(), PI / 2.0);
    for &n in &orders {
        let opts = LutOptions {
            quality: q,
            max_orders: (n > 0).then_some(n),
            ..Default::default()
        };
        let t = std::time::Instant::now();
        let lut = if scene {
            LutSet::build_domain(
                atm.clone(),
                opts,
                Domain::Scene {
                    observer_radius: TOP,
                    mu_s: sun.y,
                    ground_views: true,
                },
            )
        } else {
            LutSet::build(atm.clone(), opts)
        };
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let up = hemisphere_flux(
            |v| radiance(&lut, TOP, v, sun, RadianceParts { sun_disc: false }),
            -1.0,
        );
        let ro = ReferenceOptions {
            paths,
            seed: 5,
            max_orders: (n > 0).then_some(n),
            ..Default::default()
        };
        let mut e = energy_balance(&atm, sun.y, &ro);
        if n == 1 {
            let s1 = hemisphere_flux(
                |v| single_scattering(&atm, TOP, v.to_array(), sun.to_array(), 1e-5),
                -1.0,
            );
            for c in 0..3 {
                e.escaped_top[c] = s1[c] / (p.solar_irradiance[c] * sun.y);
                e.escaped_top_std_error[c] = 0.0;
            }
        }
        let mut line = format!(
            "orders {n:>2} ({} computed, {ms:.0} ms):",
            lut.orders.orders_computed
        );
        for c in 0..3 {
            let l = up[c] / (p.solar_irradiance[c] * sun.y);
            line += &format!(
                "  {:.4} ref {:.4}±{:.4} ({:+.2} %)",
                l,
                e.escaped_top[c],
                e.escaped_top_std_error[c],
                (l / e.escaped_top[c] - 1.0) * 100.0
            );
        }
        println!("{line}");
    }
}
