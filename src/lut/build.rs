//! Building a LUT set: the full domain, one scene, or the transmittance table alone. Each
//! build records in its plan what it made and what it left out.

use super::medium::{GroupCoefficients, Media};
use super::multiple::IrradianceTable;
use super::single::{self, SingleScattering};
use super::table::Grid4;
use super::transmittance::{ColumnTable, SunTransmittance};
use super::{
    Domain, GroupLut, LutOptions, LutSet, OrderReport, Plan, QualitySpec, StageTimings, coords,
    lobe, orders, scene, transfer,
};
use crate::atmosphere::Atmosphere;
use crate::geometry::param::Shell;
use std::sync::Arc;
use std::time::Instant;

/// What every channel group's order loop shares.
type GroupBuild<'a> = orders::OrderInputs<'a>;

impl GroupBuild<'_> {
    /// Runs the order loop of one group, from `order1` (or from the stored `single` when
    /// `None`), and assembles the group's tables.
    fn finish(
        &self,
        coefficients: GroupCoefficients,
        sun: SunTransmittance,
        single: SingleScattering,
        order1: Option<&SingleScattering>,
    ) -> (GroupLut, OrderReport) {
        let orders = orders::compute(self, &coefficients, &sun, order1.unwrap_or(&single));
        let report = orders.report.clone();
        (
            GroupLut {
                coefficients,
                sun,
                single,
                multiple: orders.multiple,
                irradiance: orders.irradiance,
                lobe_density: orders.lobe_density,
                transfer: None,
            },
            report,
        )
    }
}

/// What the full set and the transmittance-only set both start from: the full domain's shell,
/// the media, the plan so far and the full-size transmittance table.
struct FullBase {
    spec: QualitySpec,
    shell: Shell,
    media: Media,
    plan: Plan,
    columns: ColumnTable,
}

impl FullBase {
    fn new(atmosphere: &Atmosphere, options: &LutOptions) -> FullBase {
        let spec = options.quality.spec();
        let shell = domain_shell(atmosphere);
        let media = Media::new(atmosphere);
        let mut plan = Plan::for_media(atmosphere, options);
        let (n_mu, n_r) = spec.transmittance;
        let columns = ColumnTable::build(shell, &media, n_mu, n_r, spec.transmittance_steps);
        plan.built(
            "transmittance",
            format!("column densities {n_mu}×{n_r}, shared by every channel"),
        );
        FullBase {
            spec,
            shell,
            media,
            plan,
            columns,
        }
    }
}

/// The grid the orders ran on ([`QualitySpec::multiple_grid`]): the finest of the groups'.
fn multiple_grid(groups: &[GroupLut], spec: &QualitySpec) -> Grid4 {
    groups
        .iter()
        .filter_map(|g| g.multiple.as_ref().map(|t| t.grid))
        .max_by_key(|g| g.r)
        .unwrap_or(spec.multiple)
}

/// Says in the plan whether the forward lobe got its own grid, and why.
fn record_lobe(
    plan: &mut Plan,
    shell: &Shell,
    media: &Media,
    columns: &ColumnTable,
    groups: &[GroupLut],
    orders: &OrderReport,
) {
    let strength = groups
        .iter()
        .map(|g| lobe::strength(shell, media, &g.coefficients, columns))
        .fold(0.0, f64::max);
    let Some(t) = groups.iter().find_map(|g| g.lobe_density.as_ref()) else {
        // Without orders ≥ 2 there is no lobe to keep; the plan says why elsewhere.
        if media.mie.is_some() && orders.orders_computed >= 2 {
            plan.skip(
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
    plan.built(
        "forward lobe",
        format!(
            "Mie optical depth × g = {strength:.3} > {}: the Mie light of orders ≥ 2 from within \
             {}° of the sun on a sun-centred grid {}×{}×{}×{} (r×γ×μs×ψ), gathered per view",
            lobe::LOBE_MIN,
            lobe::CONE_DEG,
            g.r,
            g.mu,
            g.mu_s,
            g.nu
        ),
    );
}

/// The scene's orders ≥ 2 from moments and a transfer series ([`transfer`]), when the plan
/// may use it: the quality is not `high` (whose scenes keep the order loop: 0.71 % daylight
/// error against the series' 1.07 %, docs/accuracy.md), the caller did not ask for an exact
/// number of orders, no channel has a forward lobe, and the transfer fraction stays below
/// [`transfer::F_MAX`] everywhere. Per group: the ground's
/// sky irradiance and Ψ; `None` (and nothing in the plan) when the order loop must run.
#[allow(clippy::type_complexity)]
fn scene_transfer(
    ctx: &GroupBuild,
    suns: &[(GroupCoefficients, SunTransmittance)],
    plan: &mut Plan,
) -> Option<(OrderReport, Vec<(IrradianceTable, transfer::Transfer)>)> {
    let (shell, media, spec) = (ctx.shell, ctx.media, ctx.spec);
    if ctx.options.max_orders.is_some() {
        return None;
    }
    if ctx.options.quality == super::Quality::High {
        plan.skip(
            "transfer series",
            "quality high: the order loop, whose scene error by day is below the series' \
             (docs/accuracy.md)",
        );
        return None;
    }
    let lobe_max = suns
        .iter()
        .map(|(c, _)| lobe::strength(shell, media, c, ctx.columns))
        .fold(0.0, f64::max);
    if lobe_max > lobe::LOBE_MIN {
        return None;
    }
    let ts = &spec.transfer;
    let mu_s_range = spec.irradiance_mu_s_range;
    let built: Vec<transfer::Transfer> = suns
        .iter()
        .map(|(c, sun)| transfer::build(shell, media, c, sun, ts, mu_s_range))
        .collect();
    let f_max = built.iter().map(|t| t.f_max).fold(0.0, f32::max);
    if f_max > transfer::F_MAX {
        plan.skip(
            "transfer series",
            format!(
                "the surroundings send back up to f = {f_max:.2} > {} of the light: orders ≥ 3 \
                 carry too much of it for the series, the order loop runs",
                transfer::F_MAX
            ),
        );
        return None;
    }
    let out = suns
        .iter()
        .zip(built)
        .map(|((c, sun), t)| {
            let e = transfer::ground_irradiance(shell, media, c, sun, &t, ts);
            (e, t)
        })
        .collect();
    plan.built(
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
    plan.skip(
        "order loop",
        format!(
            "a thin sky without a forward lobe (Mie optical depth × g = {lobe_max:.3} ≤ {}): \
             order 2 from moments and the series sum every order ≥ 2 at once",
            lobe::LOBE_MIN
        ),
    );
    if media.mie.is_some() {
        plan.skip(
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

/// What a scene and an altitude set start from: the media, the plan so far and the
/// scene-size transmittance table.
fn scene_base(
    atmosphere: &Atmosphere,
    options: &LutOptions,
    shell: Shell,
    spec: &QualitySpec,
) -> (Media, Plan, ColumnTable) {
    let media = Media::new(atmosphere);
    let mut plan = Plan::for_media(atmosphere, options);
    let (n_mu, n_r) = spec.transmittance;
    let columns = ColumnTable::build(shell, &media, n_mu, n_r, spec.transmittance_steps);
    plan.built(
        "transmittance",
        format!("column densities {n_mu}×{n_r} (scene size)"),
    );
    (media, plan, columns)
}

/// Every channel group's coefficients and transmittance to the sun.
fn group_suns(
    atmosphere: &Atmosphere,
    columns: &ColumnTable,
) -> Vec<(GroupCoefficients, SunTransmittance)> {
    GroupCoefficients::groups(atmosphere)
        .into_iter()
        .map(|c| {
            let sun = SunTransmittance::new(columns, &c, atmosphere.sun_angular_radius);
            (c, sun)
        })
        .collect()
}

/// The groups of a set whose orders ≥ 2 are the transfer series: per group its ground
/// irradiance and its moments.
fn transfer_groups(
    suns: Vec<(GroupCoefficients, SunTransmittance)>,
    found: Vec<(IrradianceTable, transfer::Transfer)>,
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

/// Lowest sun zenith cosine the tables cover: 18° below the horizon (astronomical twilight,
/// μs = cos 108°) or further where the planet's shadow at the top of the atmosphere is lower,
/// so that every point that can see the sun is in the table.
pub fn mu_s_min(a: &Atmosphere) -> f64 {
    let shadow = -(1.0 - (a.bottom_radius / a.top_radius).powi(2)).sqrt();
    (108f64.to_radians().cos()).min(shadow - 0.05).max(-1.0)
}

/// The shell of the whole domain: the planet's radii and every sun down to [`mu_s_min`]
/// (a scene narrows its sun axis from it with [`Shell::with_linear_mu_s`]).
fn domain_shell(a: &Atmosphere) -> Shell {
    Shell::new(a.bottom_radius, a.top_radius, mu_s_min(a))
}

impl LutSet {
    /// Builds the full-domain set.
    pub fn build(atmosphere: Arc<Atmosphere>, options: LutOptions) -> LutSet {
        LutSet::build_domain(atmosphere, options, Domain::Full)
    }

    /// Builds every table the options and the domain ask for.
    pub fn build_domain(
        atmosphere: Arc<Atmosphere>,
        options: LutOptions,
        domain: Domain,
    ) -> LutSet {
        if let Domain::Scene {
            observer_radius,
            mu_s,
            ground_views,
        } = domain
        {
            if observer_radius <= atmosphere.top_radius {
                return LutSet::build_scene(
                    atmosphere,
                    options,
                    observer_radius,
                    mu_s,
                    ground_views,
                );
            }
            // From space the planet's limb is thinner than a sky-view texel: full tables.
            return LutSet::full_instead(
                atmosphere,
                options,
                "scene plan",
                "observer outside the atmosphere: the sky-view table cannot resolve the limb, \
                 so the full tables are built",
            );
        }
        if domain == Domain::Transmittance {
            return LutSet::build_transmittance(atmosphere, options);
        }
        if let Domain::Altitude { observer_radius } = domain {
            if observer_radius <= atmosphere.top_radius {
                return LutSet::build_altitude(atmosphere, options, observer_radius);
            }
            return LutSet::full_instead(
                atmosphere,
                options,
                "altitude set",
                "observer outside the atmosphere: the full tables are built",
            );
        }
        LutSet::build_full(atmosphere, options)
    }

    /// The full set built in place of a smaller one, the plan saying what was not built and
    /// why.
    fn full_instead(
        atmosphere: Arc<Atmosphere>,
        options: LutOptions,
        what: &str,
        why: &str,
    ) -> LutSet {
        let mut full = LutSet::build_full(atmosphere, options);
        full.plan.skip(what, why);
        full
    }

    /// Only the transmittance table (and the sun's transmittance, a slice of it): the same
    /// table, at the same size, as the full set's, so the answers agree to the last bit.
    fn build_transmittance(atmosphere: Arc<Atmosphere>, options: LutOptions) -> LutSet {
        let t0 = Instant::now();
        let FullBase {
            spec,
            shell,
            media,
            mut plan,
            columns,
        } = FullBase::new(&atmosphere, &options);
        let why = "a transmittance-only question: nothing scatters into its rays";
        for what in [
            "single scattering",
            "multiple scattering",
            "ground irradiance",
        ] {
            plan.skip(what, why);
        }
        let (irr_r, irr_mu_s) = spec.irradiance;
        let groups = GroupCoefficients::groups(&atmosphere)
            .into_iter()
            .map(|coefficients| GroupLut {
                sun: SunTransmittance::new(&columns, &coefficients, atmosphere.sun_angular_radius),
                coefficients,
                single: SingleScattering::none(),
                multiple: None,
                irradiance: IrradianceTable::zeros(shell, irr_r, irr_mu_s, (-1.0, 1.0)),
                lobe_density: None,
                transfer: None,
            })
            .collect();
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        LutSet {
            atmosphere,
            options,
            shell,
            media,
            columns,
            groups,
            domain: Domain::Transmittance,
            skyview: None,
            orders: OrderReport {
                converged: true,
                ..Default::default()
            },
            plan,
            timing_ms: StageTimings {
                transmittance: ms,
                total: ms,
                ..Default::default()
            },
            direct_sun: true,
            lobe_steps: lobe::gather_steps(spec.multiple_steps),
        }
    }

    /// One altitude, every sun ([`Domain::Altitude`]): for a thin sky the transfer table over
    /// every sun angle, each view integrated when asked ([`scene::components_at`]); any other
    /// sky takes the full set, and the plan says why.
    fn build_altitude(
        atmosphere: Arc<Atmosphere>,
        options: LutOptions,
        observer_radius: f64,
    ) -> LutSet {
        let t0 = Instant::now();
        let shell = domain_shell(&atmosphere);
        let spec = options.quality.altitude_spec(shell.mu_s_min);
        let (media, mut plan, columns) = scene_base(&atmosphere, &options, shell, &spec);
        let ctx = GroupBuild {
            shell: &shell,
            media: &media,
            columns: &columns,
            options: &options,
            spec: &spec,
        };
        let suns = group_suns(&atmosphere, &columns);
        let Some((orders, found)) = scene_transfer(&ctx, &suns, &mut plan) else {
            return LutSet::full_instead(
                atmosphere,
                options,
                "altitude set",
                "this sky needs the order loop, which runs over every altitude and sun anyway: \
                 the full tables are built",
            );
        };
        plan.built(
            "multiple scattering sun range",
            format!(
                "μs ∈ [{:.3}, 1]: every sun angle, for a sweep of suns at this altitude",
                shell.mu_s_min
            ),
        );
        plan.skip(
            "sky view",
            "every sun: each view's single scattering (exact sun) and orders ≥ 2 are integrated \
             when it is asked for",
        );
        plan.skip(
            "4-D single scattering",
            "one altitude: each view is integrated instead",
        );
        let groups = transfer_groups(suns, found);
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        LutSet {
            atmosphere,
            options,
            shell,
            media,
            columns,
            groups,
            domain: Domain::Altitude { observer_radius },
            skyview: None,
            orders,
            plan,
            timing_ms: StageTimings {
                orders: ms,
                total: ms,
                ..Default::default()
            },
            direct_sun: true,
            lobe_steps: lobe::gather_steps(spec.multiple_steps),
        }
    }

    /// The scene plan (see [`scene`]).
    fn build_scene(
        atmosphere: Arc<Atmosphere>,
        options: LutOptions,
        observer_radius: f64,
        mu_s: f64,
        ground_views: bool,
    ) -> LutSet {
        let t0 = Instant::now();
        let base = domain_shell(&atmosphere);
        let (lo, hi) = scene::mu_s_range(&base, observer_radius, mu_s);
        let spec = options.quality.scene_spec((lo, hi));
        let shell = base.with_linear_mu_s(lo, hi);
        let (media, mut plan, columns) = scene_base(&atmosphere, &options, shell, &spec);
        let mut timing = StageTimings {
            transmittance: t0.elapsed().as_secs_f64() * 1e3,
            ..Default::default()
        };
        let ctx = GroupBuild {
            shell: &shell,
            media: &media,
            columns: &columns,
            options: &options,
            spec: &spec,
        };
        let t1 = Instant::now();
        let suns = group_suns(&atmosphere, &columns);
        let mut groups = Vec::new();
        let orders;
        if let Some(found) = scene_transfer(&ctx, &suns, &mut plan) {
            orders = found.0;
            groups = transfer_groups(suns, found.1);
        } else {
            let mut order_reports = Vec::new();
            for (coefficients, sun) in suns {
                let ss = scene::coarse_single(&shell, &media, &coefficients, &sun, &spec);
                let (group, report) =
                    ctx.finish(coefficients, sun, SingleScattering::none(), Some(&ss));
                order_reports.push(report);
                groups.push(group);
            }
            orders = OrderReport::merge(&order_reports);
            plan.record_orders(&orders, &spec, multiple_grid(&groups, &spec));
            record_lobe(&mut plan, &shell, &media, &columns, &groups, &orders);
        }
        timing.orders = t1.elapsed().as_secs_f64() * 1e3;
        plan.built(
            "multiple scattering sun range",
            format!("μs ∈ [{lo:.3}, {hi:.3}]: the sun angles this scene's rays can reach"),
        );
        let direct_sun =
            scene::direct_sun_reaches(&shell, observer_radius, mu_s, atmosphere.sun_angular_radius);
        if !direct_sun {
            plan.skip(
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
        let scene_groups: Vec<scene::SceneGroup> =
            groups.iter().map(scene::SceneGroup::of).collect();
        let medium = scene::SceneMedium {
            shell: &shell,
            media: &media,
            columns: &columns,
            groups: &scene_groups,
            direct_sun,
        };
        let sv = scene::skyview(
            &medium,
            observer_radius,
            mu_s,
            spec.skyview,
            spec.single_steps,
            ground_views,
        );
        if !ground_views {
            plan.skip(
                "ground views",
                "no view of the request reaches the ground: the sky-view table's ground half \
                 is not integrated",
            );
        }
        timing.single = t2.elapsed().as_secs_f64() * 1e3;
        plan.built(
            "sky view",
            format!(
                "{}×{} (zenith × azimuth) for this observer and sun, single scattering \
                 integrated with the exact sun",
                2 * spec.skyview.0,
                spec.skyview.1
            ),
        );
        plan.skip(
            "4-D single scattering",
            "one observer and one sun: the sky-view table replaces it",
        );
        timing.total = t0.elapsed().as_secs_f64() * 1e3;
        LutSet {
            atmosphere,
            options,
            shell,
            media,
            columns,
            groups,
            domain: Domain::Scene {
                observer_radius,
                mu_s,
                ground_views,
            },
            skyview: Some(sv),
            orders,
            plan,
            timing_ms: timing,
            direct_sun,
            lobe_steps: lobe::gather_steps(spec.multiple_steps),
        }
    }

    /// The full domain.
    fn build_full(atmosphere: Arc<Atmosphere>, options: LutOptions) -> LutSet {
        let t0 = Instant::now();
        let FullBase {
            spec,
            shell,
            media,
            mut plan,
            columns,
        } = FullBase::new(&atmosphere, &options);
        let t_trans = t0.elapsed().as_secs_f64() * 1e3;
        let mut timing = StageTimings {
            transmittance: t_trans,
            ..Default::default()
        };
        let ctx = GroupBuild {
            shell: &shell,
            media: &media,
            columns: &columns,
            options: &options,
            spec: &spec,
        };
        let mut groups = Vec::new();
        let mut order_reports = Vec::new();
        for coefficients in GroupCoefficients::groups(&atmosphere) {
            let sun = SunTransmittance::new(&columns, &coefficients, atmosphere.sun_angular_radius);
            let t2 = Instant::now();
            let single = single::build(
                &shell,
                &media,
                &coefficients,
                &sun,
                spec.single,
                spec.single_steps,
            );
            // Stored as ln(L/d) for geometric interpolation (twilight, horizon).
            let single = SingleScattering {
                rayleigh: single.rayleigh.map(|t| coords::into_log_table(&shell, t)),
                mie: single.mie.map(|t| coords::into_log_table(&shell, t)),
            };
            timing.single += t2.elapsed().as_secs_f64() * 1e3;
            let t1 = Instant::now();
            let (group, report) = ctx.finish(coefficients, sun, single, None);
            timing.orders += t1.elapsed().as_secs_f64() * 1e3;
            order_reports.push(report);
            groups.push(group);
        }
        let orders = OrderReport::merge(&order_reports);
        plan.record_orders(&orders, &spec, multiple_grid(&groups, &spec));
        record_lobe(&mut plan, &shell, &media, &columns, &groups, &orders);
        plan.built(
            "single scattering",
            format!(
                "{}×{}×{}×{} (r×μ×μs×ν), {} segments per ray",
                spec.single.r, spec.single.mu, spec.single.mu_s, spec.single.nu, spec.single_steps
            ),
        );
        timing.total = t0.elapsed().as_secs_f64() * 1e3;
        LutSet {
            atmosphere,
            options,
            shell,
            media,
            columns,
            groups,
            domain: Domain::Full,
            skyview: None,
            orders,
            plan,
            timing_ms: timing,
            direct_sun: true,
            lobe_steps: lobe::gather_steps(spec.multiple_steps),
        }
    }
}
