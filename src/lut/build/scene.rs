//! One observer: one sun (a scene, [`crate::lut::scene`]) or every sun (an altitude set).

use super::multiple::{
    lobe_strength, multiple_grid, record_lobe, transfer_groups, transfer_series,
};
use super::{Assembly, Fallback, Made, domain_shell, full_instead, is_thick, order_loop_groups};
use crate::atmosphere::Atmosphere;
use crate::geometry::param::SunAxis;
use crate::lut::medium::GroupCoefficients;
use crate::lut::single::SingleScattering;
use crate::lut::table::Grid4;
use crate::lut::transmittance::SunTransmittance;
use crate::lut::{Domain, LutOptions, LutSet, OrderReport, StageTimings, lobe, scene};
use std::sync::Arc;
use std::time::Instant;

/// One altitude, every sun ([`Domain::Altitude`]): for a thin sky the transfer table over
/// every sun angle, each view integrated when asked ([`scene::components_at`]); any other
/// sky takes the full set, and the plan says why.
pub(super) fn altitude(
    atmosphere: Arc<Atmosphere>,
    options: LutOptions,
    observer_radius: f64,
) -> LutSet {
    let t0 = Instant::now();
    let shell = domain_shell(&atmosphere);
    let spec = options.quality.altitude_spec(shell.mu_s_min);
    let mut a = Assembly::new(atmosphere, options, spec, shell, " (scene size)");
    let suns = a.group_suns();
    let Some((orders, found)) = transfer_series(&mut a, &suns, None) else {
        return full_instead(a.atmosphere, options, Fallback::AltitudeNeedsOrderLoop);
    };
    a.plan.built(
        "multiple scattering sun range",
        format!(
            "μs ∈ [{:.3}, 1]: every sun angle, for a sweep of suns at this altitude",
            shell.mu_s_min
        ),
    );
    a.plan.skip(
        "sky view",
        "every sun: each view's single scattering (exact sun) and orders ≥ 2 are integrated \
         when it is asked for",
    );
    a.plan.skip(
        "4-D single scattering",
        "one altitude: each view is integrated instead",
    );
    let groups = transfer_groups(suns, found);
    let ms = t0.elapsed().as_secs_f64() * 1e3;
    a.finish(Made {
        groups,
        domain: Domain::Altitude { observer_radius },
        skyview: None,
        orders,
        timing_ms: StageTimings {
            orders: ms,
            total: ms,
            ..Default::default()
        },
        direct_sun: true,
    })
}

/// The scene plan ([`scene`]): the sun range the scene's rays reach, orders ≥ 2 by the
/// transfer series or the order loop, and the sky-view table with the exact sun.
pub(super) fn scene(
    atmosphere: Arc<Atmosphere>,
    options: LutOptions,
    observer_radius: f64,
    (mu_s, ground_views): (f64, bool),
) -> LutSet {
    let t0 = Instant::now();
    let base = domain_shell(&atmosphere);
    let (lo, hi) = scene::mu_s_range(&base, observer_radius, mu_s);
    let spec = options.quality.scene_spec((lo, hi), Some(mu_s));
    let shell = base.with_linear_mu_s(lo, hi);
    let sun_radius = atmosphere.sun_angular_radius;
    let mut a = Assembly::new(atmosphere, options, spec, shell, " (scene size)");
    // The assembly's shell: a thick sky's rows may be placed by optical depth.
    let shell = a.shell;
    let mut timing = StageTimings {
        transmittance: t0.elapsed().as_secs_f64() * 1e3,
        ..Default::default()
    };
    let t1 = Instant::now();
    let suns = a.group_suns();
    let groups;
    let orders;
    if let Some(found) = transfer_series(&mut a, &suns, Some(mu_s)) {
        orders = found.0;
        groups = transfer_groups(suns, found.1);
    } else {
        let strength = lobe_strength(&a, suns.iter().map(|(c, _)| *c));
        let order1 = thick_sky_grid(&mut a, &suns, strength);
        lobe_sky_directions(&mut a, strength);
        let spec = a.spec;
        let inputs: Vec<_> = suns
            .into_iter()
            .map(|(coefficients, sun)| {
                let ss = scene::coarse_single(
                    &shell,
                    &a.media,
                    (&coefficients, &sun),
                    order1,
                    spec.multiple_steps,
                );
                ((coefficients, sun), SingleScattering::none(), Some(ss))
            })
            .collect();
        let order_reports;
        (groups, order_reports) = order_loop_groups(&a.order_inputs(), inputs);
        orders = OrderReport::merge(&order_reports);
        a.plan
            .record_orders(&orders, &spec, multiple_grid(&groups, &spec));
        record_lobe(&mut a, &groups, &orders);
    }
    timing.orders = t1.elapsed().as_secs_f64() * 1e3;
    a.plan.built(
        "multiple scattering sun range",
        format!("μs ∈ [{lo:.3}, {hi:.3}]: the sun angles this scene's rays can reach"),
    );
    let direct_sun = scene::direct_sun_reaches(&shell, observer_radius, mu_s, sun_radius);
    if !direct_sun {
        a.plan.skip(
            "direct sun",
            format!(
                "the sun ({:.1}° below the horizon) is below the horizon of the observer \
                 and of every ground point it sees: no sun disc, no direct light on the \
                 ground",
                mu_s.clamp(-1.0, 1.0).acos().to_degrees() - 90.0
            ),
        );
    }
    let t2 = Instant::now();
    let lobe_grid = lobe::grid_of(groups.iter().map(|g| g.lobe_density.as_ref())).is_some();
    let skyview_size = options.quality.skyview(mu_s, lobe_grid);
    let scene_groups: Vec<scene::SceneGroup> = groups.iter().map(scene::SceneGroup::of).collect();
    let medium = scene::SceneTables {
        shell: &shell,
        media: &a.media,
        columns: &a.columns,
        groups: &scene_groups,
        direct_sun,
    };
    let sv = scene::skyview(
        &medium,
        (observer_radius, mu_s),
        skyview_size,
        spec.single_steps,
        ground_views,
    );
    drop(scene_groups);
    if !ground_views {
        a.plan.skip(
            "ground views",
            "no view of the request reaches the ground: the sky-view table's ground half \
             is not integrated",
        );
    }
    timing.single = t2.elapsed().as_secs_f64() * 1e3;
    a.plan.built(
        "sky view",
        format!(
            "{}×{} (zenith × azimuth) for this observer and sun, single scattering \
             integrated with the exact sun",
            2 * skyview_size.0,
            skyview_size.1
        ),
    );
    a.plan.skip(
        "4-D single scattering",
        "one observer and one sun: the sky-view table replaces it",
    );
    timing.total = t0.elapsed().as_secs_f64() * 1e3;
    a.finish(Made {
        groups,
        domain: Domain::Scene {
            observer_radius,
            mu_s,
            ground_views,
        },
        skyview: Some(sv),
        orders,
        timing_ms: timing,
        direct_sun,
    })
}

/// A sky with a forward-lobe grid keeps the full set's azimuths in its scene's density
/// integral, where a scene takes two thirds of them. The incident light of a haze peaks toward
/// the sun, narrowly in azimuth when the sun is low, and the fewer azimuths under-sampled the
/// peak: a haze's scene under a low sun sent up less light than it received (docs/accuracy.md,
/// "Energy": the azimuths of the density integral). Says so in the plan.
fn lobe_sky_directions(a: &mut Assembly, strength: f64) {
    let full = a.options.quality.spec().directions;
    if strength > lobe::LOBE_MIN && a.spec.directions.1 < full.1 {
        a.spec.directions = (a.spec.directions.0.max(full.0), full.1);
        a.plan.built(
            "forward-lobe directions",
            format!(
                "the density integral on {}×{} directions (θ × φ), as the full set's: the \
                 incident light peaks toward the sun",
                a.spec.directions.0, a.spec.directions.1
            ),
        );
    }
}

/// Vertical optical depth (any channel, ground to top) above which the scene's order loop
/// keeps the full set's view-axis texels: a thick sky's light changes over a few degrees of
/// view near the horizon, and the scene's halved axis gained up to 13 % of the light seen
/// from above (Rayleigh ×10, docs/accuracy.md, "Energy").
const THICK_TAU: f64 = 1.5;

/// Refines the scene's order-loop grid where the sky is optically thick, to the full set's
/// sizes: the view axis when the vertical optical depth passes [`THICK_TAU`], the altitude
/// rows where the sky is thick. Earth-like skies are below both and keep the scene's sizes (an
/// optically thick forward lobe gets the full set instead: [`Fallback::SceneThickLobe`]).
/// Says so in the plan. `strength` is the sky's forward lobe ([`lobe_strength`]).
///
/// Returns the grid of the loop's order-1 field: the loop's own, or in an optically thick sky
/// without a forward-lobe grid ([`SunTransmittance::is_log`]) one with the full set's
/// single-scattering view texels. Order 1 is stored per
/// unit ray length, and on the loop's view axis a ray toward the ground that saturates within
/// a few kilometres is interpolated from texels far apart in length: Rayleigh ×10 over a white
/// ground, `draft`, sun 60°, sent up +0.1 / +2.4 / +5.3 % more light than it received with the
/// loop's 32 texels, −0.4 / −0.4 / −0.7 % with the single table's 64 (the loop's order 2 alone
/// had been +1.6 % in the blue; docs/accuracy.md, "Energy"). Its view axis is the full set's
/// thick single scattering's too, Bruneton's mixed with a linear one: on Bruneton's alone,
/// crowded at the horizon and sparse overhead, the scene's ground observer received too much
/// order-2 light (docs/accuracy.md, "The scene's order 1 on the full set's view axis"). A sky
/// with a forward-lobe grid keeps Bruneton's, as its loop does
/// ([`crate::lut::QualitySpec::multiple_grid`]): a haze lost more light on the mixed axis.
fn thick_sky_grid(
    a: &mut Assembly,
    suns: &[(GroupCoefficients, SunTransmittance)],
    strength: f64,
) -> Grid4 {
    let tau =
        SunTransmittance::vertical_optical_depth(&a.columns, suns.iter().map(|(c, _)| c)) as f64;
    let full = a.options.quality.spec();
    let mut why = Vec::new();
    if tau > THICK_TAU && a.spec.multiple.mu < full.multiple.mu {
        a.spec.multiple.mu = full.multiple.mu;
        why.push(format!(
            "vertical optical depth {tau:.2} > {THICK_TAU}: {} view texels, as the full set",
            full.multiple.mu
        ));
    }
    // The set's thick-sky mark: the loop on more altitude rows, as the full set's.
    let thick = is_thick(suns);
    if thick {
        why.push(a.thick_rows());
    }
    let mut order1 = a.spec.multiple;
    if thick && order1.mu < full.single.mu {
        order1.mu = full.single.mu;
        why.push(format!(
            "order 1 on {} view texels, as the full set's single scattering",
            full.single.mu
        ));
    }
    if thick && strength <= lobe::LOBE_MIN {
        order1.sun_axis = SunAxis::EvenWithView;
        why.push("order 1 on the view axis of the full set's thick single scattering".into());
    }
    // The loop of a sky with a lobe grid runs on lobe_r_factor times the altitude rows; its
    // order 1 takes them too. A haze's single scattering falls by e^−τ across a layer that
    // coarser rows interpolate straight through, and every order lost the difference
    // (docs/accuracy.md, "Energy"; the full set reads order 1 from its single-scattering
    // table, finer still).
    if strength > lobe::LOBE_MIN {
        let rows = a.spec.multiple.r * a.spec.lobe_r_factor;
        if order1.r < rows {
            order1.r = rows;
            why.push(format!(
                "order 1 on {rows} altitude rows, as the forward lobe's loop"
            ));
        }
    }
    if !why.is_empty() {
        a.plan.built("thick-sky grid", why.join("; "));
    }
    order1
}
