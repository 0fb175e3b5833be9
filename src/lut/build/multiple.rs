//! Orders ≥ 2: the order loop, or the transfer series where it may replace it. The one
//! decision of the plan that needs a probe of the medium (the forward lobe's strength, the
//! largest transfer fraction) is made here, and recorded.

use super::Assembly;
use crate::lut::medium::GroupCoefficients;
use crate::lut::multiple::IrradianceTable;
use crate::lut::single::SingleScattering;
use crate::lut::table::Grid4;
use crate::lut::transmittance::SunTransmittance;
use crate::lut::{GroupLut, OrderReport, QualitySpec, lobe, transfer};

/// The grid the orders ran on ([`QualitySpec::multiple_grid`]): the finest of the groups'.
pub(super) fn multiple_grid(groups: &[GroupLut], spec: &QualitySpec) -> Grid4 {
    groups
        .iter()
        .filter_map(|g| g.multiple.as_ref().map(|t| t.grid))
        .max_by_key(|g| g.r)
        .unwrap_or(spec.multiple)
}

/// The forward lobe's strength, `τ_Mie · g`, of the strongest channel group.
pub(super) fn lobe_strength(
    a: &Assembly,
    coefficients: impl Iterator<Item = GroupCoefficients>,
) -> f64 {
    super::strongest_lobe(&a.media, &a.columns, coefficients)
}

/// Says in the plan whether the forward lobe got its own grid, and why.
pub(super) fn record_lobe(a: &mut Assembly, groups: &[GroupLut], orders: &OrderReport) {
    let strength = lobe_strength(a, groups.iter().map(|g| g.coefficients));
    let Some(t) = groups.iter().find_map(|g| g.lobe_density.as_ref()) else {
        // Without orders ≥ 2 there is no lobe to keep; the plan says why elsewhere.
        if a.media.mie.is_some() && orders.orders_computed >= 2 {
            a.plan.skip(
                "forward lobe",
                format!(
                    "Mie optical depth × g = {strength:.3} ≤ {}: the Bruneton grid holds the \
                     Mie part of orders ≥ 2",
                    lobe::LOBE_MIN
                ),
            );
        }
        return;
    };
    let g = t.grid;
    a.plan.built(
        "forward lobe",
        format!(
            "Mie optical depth × g = {strength:.3} > {}: the Mie light of orders ≥ 2 from within \
             {}° of the sun on a sun-centred grid {}×{}×{}×{} (r×γ×μs×ψ), gathered per view; \
             its density and the order loop's radiance read geometrically along μs",
            lobe::LOBE_MIN,
            lobe::CONE_DEG,
            g.r,
            g.mu,
            g.mu_s,
            g.nu
        ),
    );
}

/// Per group: the ground's sky irradiance and the transfer series' moments.
pub(super) type TransferGroups = Vec<(IrradianceTable, transfer::Transfer)>;

/// The scene's orders ≥ 2 from moments and a transfer series ([`transfer`]), when the plan
/// may use it: the quality has a transfer spec (`high` keeps the order loop), the caller did
/// not ask for an exact number of orders, no channel has a forward lobe, and the transfer
/// fraction stays below [`transfer::F_MAX`] everywhere. `None` (and, where a probe decided
/// it, a line in the plan) when the order loop must run.
pub(super) fn transfer_series(
    a: &mut Assembly,
    suns: &[(GroupCoefficients, SunTransmittance)],
    sun_at_observer: Option<f64>,
) -> Option<(OrderReport, TransferGroups)> {
    if a.options.max_orders.is_some() {
        return None;
    }
    let Some(ts) = a.spec.transfer else {
        a.plan.skip(
            "transfer series",
            format!(
                "quality {}: the order loop, whose scene error by day is below the series' \
                 (docs/accuracy.md)",
                a.options.quality.name()
            ),
        );
        return None;
    };
    let lobe_max = lobe_strength(a, suns.iter().map(|(c, _)| *c));
    if lobe_max > lobe::LOBE_MIN {
        return None;
    }
    let (shell, media) = (&a.shell, &a.media);
    let mu_s_range = a.spec.irradiance_mu_s_range;
    let pairs: Vec<_> = suns.iter().map(|(c, sun)| (c, sun)).collect();
    let built = transfer::build(shell, media, &pairs, &ts, (mu_s_range, sun_at_observer));
    let f_max = built.iter().map(|t| t.f_max).fold(0.0, f32::max);
    if f_max > transfer::F_MAX {
        a.plan.skip(
            "transfer series",
            format!(
                "the surroundings send back up to f = {f_max:.2} > {} of the light: orders ≥ 3 \
                 carry too much of it for the series, the order loop runs",
                transfer::F_MAX
            ),
        );
        return None;
    }
    let irradiance = transfer::ground_irradiance(shell, media, &pairs, &built, &ts);
    let out = irradiance.into_iter().zip(built).collect();
    a.plan.built(
        "multiple scattering",
        format!(
            "order 2 from the angular moments of single scattering, orders ≥ 3 as a transfer \
             series in the shape of order 2 (after Hillaire 2020) on {}×{} (r×μs), {} \
             directions, {} segments per ray; largest transfer fraction f = {f_max:.3} ≤ {}",
            ts.r,
            ts.mu_s,
            ts.directions.0 * ts.directions.1,
            ts.steps,
            transfer::F_MAX
        ),
    );
    a.plan.skip(
        "order loop",
        format!(
            "a thin sky without a forward lobe (Mie optical depth × g = {lobe_max:.3} ≤ {}): \
             order 2 from moments and the series sum every order ≥ 2 at once",
            lobe::LOBE_MIN
        ),
    );
    if a.media.mie.is_some() {
        a.plan.skip(
            "forward lobe",
            format!(
                "Mie optical depth × g = {lobe_max:.3} ≤ {}: nothing forward-peaked to keep",
                lobe::LOBE_MIN
            ),
        );
    }
    let report = OrderReport {
        // Orders 1 and 2 are integrated; 3 and up are the series' tail, whose share of the
        // multiple-scattering source is at most f.
        orders_computed: 2,
        method: transfer::METHOD,
        converged: true,
        ratio: f_max as f64,
        tail_rel: f_max as f64,
        ..Default::default()
    };
    Some((report, out))
}

/// The groups of a set whose orders ≥ 2 are the transfer series: per group its ground
/// irradiance and its moments.
pub(super) fn transfer_groups(
    suns: Vec<(GroupCoefficients, SunTransmittance)>,
    found: TransferGroups,
) -> Vec<GroupLut> {
    suns.into_iter()
        .zip(found)
        .map(|((coefficients, sun), (irradiance, t))| GroupLut {
            coefficients,
            sun,
            single: SingleScattering::none(),
            multiple: None,
            irradiance,
            lobe_density: None,
            transfer: Some(t),
        })
        .collect()
}
