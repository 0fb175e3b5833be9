//! The full domain (every altitude, every sun), and the transmittance table alone.

use super::multiple::{multiple_grid, record_lobe};
use super::{Assembly, Made, domain_shell, order_loop_groups};
use crate::atmosphere::Atmosphere;
use crate::lut::multiple::IrradianceTable;
use crate::lut::single::{self, SingleScattering};
use crate::lut::{Domain, GroupLut, LutOptions, LutSet, OrderReport, StageTimings};
use std::sync::Arc;
use std::time::Instant;

/// The full-size start of a set: shell over every sun, the full transmittance table.
fn full_assembly(atmosphere: Arc<Atmosphere>, options: LutOptions) -> Assembly {
    let spec = options.quality.spec();
    let shell = domain_shell(&atmosphere);
    Assembly::new(
        atmosphere,
        options,
        spec,
        shell,
        ", shared by every channel",
    )
}

/// Only the transmittance table (and the sun's transmittance, a slice of it): the same
/// table, at the same size, as the full set's, so the answers agree to the last bit.
pub(super) fn transmittance(atmosphere: Arc<Atmosphere>, options: LutOptions) -> LutSet {
    let t0 = Instant::now();
    let mut a = full_assembly(atmosphere, options);
    let why = "a transmittance-only question: nothing scatters into its rays";
    for what in [
        "single scattering",
        "multiple scattering",
        "ground irradiance",
    ] {
        a.plan.skip(what, why);
    }
    let (irr_r, irr_mu_s) = a.spec.irradiance;
    let groups = a
        .group_suns()
        .into_iter()
        .map(|(coefficients, sun)| GroupLut {
            sun,
            coefficients,
            single: SingleScattering::none(),
            multiple: None,
            irradiance: IrradianceTable::zeros(a.shell, irr_r, irr_mu_s, (-1.0, 1.0)),
            lobe_density: None,
            transfer: None,
        })
        .collect();
    let ms = t0.elapsed().as_secs_f64() * 1e3;
    a.finish(Made {
        groups,
        domain: Domain::Transmittance,
        skyview: None,
        orders: OrderReport {
            converged: true,
            ..Default::default()
        },
        timing_ms: StageTimings {
            transmittance: ms,
            total: ms,
            ..Default::default()
        },
        direct_sun: true,
    })
}

/// Every altitude and sun: 4-D single scattering at full resolution, the order loop on the
/// coarse grid.
pub(super) fn full(atmosphere: Arc<Atmosphere>, options: LutOptions) -> LutSet {
    let t0 = Instant::now();
    let mut a = full_assembly(atmosphere, options);
    let mut timing = StageTimings {
        transmittance: t0.elapsed().as_secs_f64() * 1e3,
        ..Default::default()
    };
    let (spec, shell) = (a.spec, a.shell);
    let suns = a.group_suns();
    let t2 = Instant::now();
    let pairs: Vec<_> = suns.iter().map(|(c, s)| (c, s)).collect();
    let singles = single::build_groups(&shell, &a.media, &pairs, spec.single, spec.single_steps);
    // Stored as ln(L/d) for geometric interpolation (twilight, horizon).
    let singles: Vec<_> = singles.into_iter().map(|ss| ss.into_log(&shell)).collect();
    timing.single += t2.elapsed().as_secs_f64() * 1e3;
    let t1 = Instant::now();
    let inputs: Vec<_> = suns
        .into_iter()
        .zip(singles)
        .map(|(pair, ss)| (pair, ss, None))
        .collect();
    let (groups, order_reports) = order_loop_groups(&a.order_inputs(), inputs);
    timing.orders += t1.elapsed().as_secs_f64() * 1e3;
    let orders = OrderReport::merge(&order_reports);
    a.plan
        .record_orders(&orders, &spec, multiple_grid(&groups, &spec));
    record_lobe(&mut a, &groups, &orders);
    a.plan.built(
        "single scattering",
        format!(
            "{}×{}×{}×{} (r×μ×μs×ν), {} segments per ray",
            spec.single.r, spec.single.mu, spec.single.mu_s, spec.single.nu, spec.single_steps
        ),
    );
    timing.total = t0.elapsed().as_secs_f64() * 1e3;
    a.finish(Made {
        groups,
        domain: Domain::Full,
        skyview: None,
        orders,
        timing_ms: timing,
        direct_sun: true,
    })
}
