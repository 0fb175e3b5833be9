//! The full domain (every altitude, every sun), and the transmittance table alone.

use super::multiple::{multiple_grid, record_lobe};
use super::{Assembly, Made, THICK_ROWS, domain_shell, is_thick, order_loop_groups};
use crate::atmosphere::Atmosphere;
use crate::geometry::param::SunAxis;
use crate::lut::medium::GroupCoefficients;
use crate::lut::multiple::IrradianceTable;
use crate::lut::quality::QualitySpec;
use crate::lut::single::{self, SingleScattering};
use crate::lut::table::Grid4;
use crate::lut::transmittance::SunTransmittance;
use crate::lut::{Domain, GroupLut, LutOptions, LutSet, OrderReport, StageTimings};
use crate::lut::{Quality, lobe};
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

/// The single-scattering grid: the quality's, whose sun axis crowds toward the horizon for
/// twilight, unless the sky is optically thick where the sun shines (its transmittance to
/// the sun is interpolated in log, [`SunTransmittance::is_log`]). Then the light of a
/// sunlit sky falls steeply with the sun's zenith angle too, and Bruneton's map gives the
/// whole day too few texels (on a near plane-parallel planet μs ∈ [0.5, 1] falls within one
/// interval of 32): the grid takes the half-even axis of the order loop instead (Rayleigh ×10,
/// sun 60°, `draft`: the single-scattered blue sent up went from +9.5 % to +1.5 %), and its
/// view axis mixed with a linear one, as the order loop's is: Bruneton's puts the sky of a
/// low observer on such a planet (μ from 1 to 0.1) into a sixth of its texels, and inside a
/// τ = 5 haze, whose light falls as e^{−τ/μ}, order 1 came out far too high; and
/// [`THICK_ROWS`] times the altitude rows, as the order loop that reads it (docs/accuracy.md,
/// "Energy").
fn single_grid(spec: &QualitySpec, suns: &[(GroupCoefficients, SunTransmittance)]) -> Grid4 {
    if is_thick(suns) {
        Grid4 {
            r: spec.single.r * THICK_ROWS,
            sun_axis: SunAxis::EvenWithView,
            ..spec.single
        }
    } else {
        spec.single
    }
}

/// Vertical optical depth above which a sky without a forward-lobe grid is very thick: its
/// series needs tens of orders, and what the order loop's grid loses in each compounds over
/// them.
pub(super) const VERY_THICK_TAU: f64 = 4.0;

/// The vertical optical depth of a very thick sky without a forward-lobe grid
/// ([`VERY_THICK_TAU`], [`lobe::LOBE_MIN`]), from the atmosphere alone, so that the plan of a
/// scene ([`super::plan`]) and the full set's grid decide alike; `None` for any other sky.
pub(super) fn very_thick_depth(atmosphere: &Atmosphere) -> Option<f64> {
    let tau = lobe::vertical_optical_depth_of(atmosphere);
    (tau > VERY_THICK_TAU && lobe::strength_of(atmosphere) <= lobe::LOBE_MIN).then_some(tau)
}

/// The order loop of a very thick sky without a forward-lobe grid ([`VERY_THICK_TAU`]): twice
/// the thick sky's altitude rows again, and at least the view texels and segments per ray of
/// the next quality up (`draft` takes `balanced`'s, the others `high`'s). Against the plane-parallel discrete-ordinates solution
/// ([`crate::reference::plane_parallel_orders`]), Rayleigh ×30 (vertical optical depth 1.4 /
/// 3.9 / 7.9) over a black ground at sun 30° sent up −1.2 / −2.4 / −4.7 % of its light at
/// `draft` and −0.4 / −0.8 / −1.5 % at `balanced` on the thick sky's grid; each order ≥ 2
/// lost 1–2 % of its own light at `draft`, and of every size of the build only the rows
/// (4×: −2.6 % in the blue, 8×: −2.5 %), then the view texels and the segments moved it
/// (docs/accuracy.md, "Energy by order against the plane-parallel solution").
pub(super) fn very_thick(a: &mut Assembly) -> Option<String> {
    let tau = very_thick_depth(&a.atmosphere)?;
    let up = match a.options.quality {
        Quality::Draft => Quality::Balanced,
        _ => Quality::High,
    }
    .spec();
    a.spec.multiple.r *= 2;
    a.spec.multiple.mu = a.spec.multiple.mu.max(up.multiple.mu);
    a.spec.multiple_steps = a.spec.multiple_steps.max(up.multiple_steps);
    Some(format!(
        "very thick (vertical optical depth {tau:.2} > {VERY_THICK_TAU}): {} altitude rows, {} \
         view texels, {} segments per ray",
        a.spec.multiple.r, a.spec.multiple.mu, a.spec.multiple_steps
    ))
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
    let suns = a.group_suns();
    if is_thick(&suns) {
        let mut why = a.thick_rows();
        if let Some(more) = very_thick(&mut a) {
            why = format!("{why}; {more}");
        }
        a.plan.built("thick-sky grid", why);
    }
    let (spec, shell) = (a.spec, a.shell);
    let t2 = Instant::now();
    let pairs: Vec<_> = suns.iter().map(|(c, s)| (c, s)).collect();
    let single_grid = single_grid(&spec, &suns);
    let singles = single::build_groups(&shell, &a.media, &pairs, single_grid, spec.single_steps);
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
            "{}×{}×{}×{} (r×μ×μs×ν), {} segments per ray, sun axis {}",
            single_grid.r,
            single_grid.mu,
            single_grid.mu_s,
            single_grid.nu,
            spec.single_steps,
            match single_grid.sun_axis {
                SunAxis::Twilight => "crowded toward the horizon (twilight)",
                _ => "half even in μs (an optically thick sky)",
            }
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
