//! The flux a thick sky's tables send up through the top (or down onto the ground) of a near
//! plane-parallel planet, order by order, against the plane-parallel discrete-ordinates
//! solution (`reference::plane_parallel_orders`): no noise, so a loss of a fraction of a per
//! cent in one order shows.
//!
//! ```sh
//! cargo run --release --example flux_by_order -- \
//!     K_RAYLEIGH ALBEDO QUALITY full|scene top|ground SUN_ZENITH_DEG ORDERS
//! # Rayleigh ×30 over a black ground, draft full set, sun 30°, orders 1, 2, 3 and all (0):
//! cargo run --release --example flux_by_order -- 30 0 draft full top 30 1,2,3,0
//! ```
//!
//! Each line: per channel, the tables' flux per unit μs·E up to that order, the solution's,
//! their difference, and the difference of the orders since the line before alone.
#![allow(clippy::needless_range_loop)]
use skyserve::atmosphere::Atmosphere;
use skyserve::bench::energy::{BOTTOM, TOP, dir_mu, hemisphere_flux, plane_parallel};
use skyserve::lut::{Domain, LutOptions, LutSet, Quality};
use skyserve::reference::{PlaneParallelOptions, plane_parallel_orders};
use skyserve::render::{RadianceParts, radiance};
use std::f64::consts::PI;
use std::process::ExitCode;
use std::sync::Arc;

fn main() -> ExitCode {
    let a: Vec<String> = std::env::args().collect();
    let usage = "usage: flux_by_order K_RAYLEIGH ALBEDO QUALITY full|scene top|ground \
                 SUN_ZENITH_DEG ORDERS (comma-separated, 0 = all)";
    let parsed = (|| {
        let k: f64 = a.get(1)?.parse().ok()?;
        let albedo: f64 = a.get(2)?.parse().ok()?;
        let q = Quality::parse(a.get(3)?)?;
        let scene = a.get(4)? == "scene";
        let ground = a.get(5)? == "ground";
        let sun_deg: f64 = a.get(6)?.parse().ok()?;
        let orders: Option<Vec<u32>> = a.get(7)?.split(',').map(|s| s.parse().ok()).collect();
        Some((k, albedo, q, scene, ground, sun_deg, orders?))
    })();
    let Some((k, albedo, q, scene, ground, sun_deg, orders)) = parsed else {
        eprintln!("{usage}");
        return ExitCode::FAILURE;
    };
    let p = plane_parallel(k, 0.0, albedo);
    let atm = match Atmosphere::new(&p) {
        Ok(a) => Arc::new(a),
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::FAILURE;
        }
    };
    let sun = dir_mu(sun_deg.to_radians().cos(), PI / 2.0);
    let truth = plane_parallel_orders(&atm, sun.y, &PlaneParallelOptions::default());
    let (observer, side) = if ground { (BOTTOM, 1.0) } else { (TOP, -1.0) };
    let mut prev = [0.0f64; 3];
    let mut prev_truth = [0.0f64; 3];
    for &n in &orders {
        let opts = LutOptions {
            quality: q,
            max_orders: (n > 0).then_some(n),
            ..Default::default()
        };
        let lut = if scene {
            let domain = Domain::Scene {
                observer_radius: observer,
                mu_s: sun.y,
                ground_views: true,
            };
            LutSet::build_domain(atm.clone(), opts, domain)
        } else {
            LutSet::build(atm.clone(), opts)
        };
        let flux = hemisphere_flux(
            |v| radiance(&lut, observer, v, sun, RadianceParts { sun_disc: false }),
            side,
        );
        let upto = if n == 0 { usize::MAX } else { n as usize };
        let per_order = if ground {
            &truth.reached_ground
        } else {
            &truth.escaped_top
        };
        let mut line = format!("orders {n:>2} ({} computed):", lut.orders.orders_computed);
        for c in 0..3 {
            let l = flux[c] / (p.solar_irradiance[c] * sun.y);
            let t: f64 = per_order[c].iter().take(upto).sum();
            line += &format!(
                "  {l:.4} pp {t:.4} ({:+.2} %; these orders {:+.2} %)",
                (l / t - 1.0) * 100.0,
                ((l - prev[c]) / (t - prev_truth[c]) - 1.0) * 100.0
            );
            prev[c] = l;
            prev_truth[c] = t;
        }
        println!("{line}");
    }
    ExitCode::SUCCESS
}
