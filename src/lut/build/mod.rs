//! Building a LUT set, in three steps (docs/design.md §5):
//!
//! 1. [`plan`]: from the atmosphere, the options and the domain alone, the [`Strategy`] — the
//!    transmittance table only, the full set, one scene, or one altitude, or the full set in
//!    place of a smaller one that cannot serve ([`Fallback`]);
//! 2. [`Strategy::build`]: the tables the strategy names, in [`full`] and [`scene`]; the
//!    choice between the order loop and the transfer series for orders ≥ 2 is the one decision
//!    that needs a probe of the medium, and it is made in one place ([`multiple`]);
//! 3. one assembly step ([`Assembly::finish`]) that makes every kind of set the same way.
//!
//! Each step records in the set's [`Plan`] what it built and what it left out, and why.

mod full;
mod multiple;
mod scene;

use super::medium::{GroupCoefficients, Media};
use super::orders::{self, OrderInputs};
use super::single::SingleScattering;
use super::skyview::SkyView;
use super::transmittance::{ColumnTable, SunTransmittance, THICK_OPTICAL_DEPTH};
use super::{
    Domain, GroupLut, LutOptions, LutSet, OrderReport, Plan, QualitySpec, StageTimings, lobe,
};
use crate::atmosphere::Atmosphere;
use crate::geometry::param::Shell;
use std::fmt;
use std::sync::Arc;

/// What a build makes, decided before any table is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Strategy {
    /// The column-density table alone: nothing scatters into a transmittance question.
    Transmittance,
    /// Every altitude and every sun.
    Full,
    /// One observer inside the atmosphere (distance from the centre, m) and one sun: a
    /// sky-view table and orders ≥ 2 over the sun angles the scene's rays reach.
    Scene {
        observer_radius: f64,
        mu_s: f64,
        ground_views: bool,
    },
    /// One observer inside the atmosphere and every sun: the transfer series over every sun
    /// angle, each view integrated when asked (a sky that needs the order loop gets the full
    /// set instead: [`Fallback::AltitudeNeedsOrderLoop`]).
    Altitude { observer_radius: f64 },
    /// The full set in place of the smaller one the domain asked for.
    FullInstead(Fallback),
}

/// Why the full set is built in place of a smaller one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fallback {
    /// A scene seen from space: the sky-view table cannot resolve the planet's limb.
    SceneFromSpace,
    /// An altitude above the top of the atmosphere.
    AltitudeFromSpace,
    /// An altitude set of a sky whose orders ≥ 2 need the order loop, which runs over every
    /// altitude and sun anyway.
    AltitudeNeedsOrderLoop,
    /// A scene of a sky whose forward lobe is optically thick ([`lobe::LOBE_THICK`]): the
    /// scene's coarse order loop gains light at every order, which a series of ratio near 1
    /// multiplies.
    SceneThickLobe,
    /// A scene of a very thick sky without a forward-lobe grid ([`full::VERY_THICK_TAU`]): the
    /// scene's order loop sends too much light down to its ground (Rayleigh ×30 over a black
    /// ground, `draft`: +2.7 % in the energy balance), where the full set's, on the very
    /// thick sky's grid ([`full::very_thick`]), is within the target.
    SceneVeryThick,
}

impl Fallback {
    /// The plan item the fallback leaves out.
    pub fn what(self) -> &'static str {
        match self {
            Fallback::SceneFromSpace | Fallback::SceneThickLobe | Fallback::SceneVeryThick => {
                "scene plan"
            }
            Fallback::AltitudeFromSpace | Fallback::AltitudeNeedsOrderLoop => "altitude set",
        }
    }
}

impl fmt::Display for Fallback {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Fallback::SceneFromSpace => {
                "observer outside the atmosphere: the sky-view table cannot resolve the limb, \
                 so the full tables are built"
            }
            Fallback::AltitudeFromSpace => {
                "observer outside the atmosphere: the full tables are built"
            }
            Fallback::AltitudeNeedsOrderLoop => {
                "this sky needs the order loop, which runs over every altitude and sun anyway: \
                 the full tables are built"
            }
            Fallback::SceneThickLobe => {
                "the forward lobe is optically thick: the scene's coarse order loop gains light \
                 at every order, which the slow series multiplies, so the full tables are built"
            }
            Fallback::SceneVeryThick => {
                "the sky is very thick (vertical optical depth above 4) and keeps no forward \
                 lobe: the scene's order loop sends too much light to the ground, so the full \
                 tables, on the very thick sky's grid, are built"
            }
        })
    }
}

/// The strategy for `domain`: what can be decided from the atmosphere and the geometry alone,
/// before any table is built.
pub fn plan(atmosphere: &Atmosphere, domain: Domain) -> Strategy {
    let inside = |r: f64| r <= atmosphere.top_radius;
    match domain {
        Domain::Transmittance => Strategy::Transmittance,
        Domain::Full => Strategy::Full,
        // The scene's order loop of an optically thick forward lobe gains light at every
        // order, and its slow series multiplies that; neither the full set's grid sizes nor
        // its sun range in the scene's loop brought it within the energy target
        // (docs/accuracy.md, "Thick hazes: the scene plan takes the full set").
        Domain::Scene {
            observer_radius, ..
        } if inside(observer_radius) && lobe::strength_of(atmosphere) > lobe::LOBE_THICK => {
            Strategy::FullInstead(Fallback::SceneThickLobe)
        }
        // A very thick sky without a lobe grid: the scene's loop sends too much light to its
        // ground (docs/accuracy.md, "Energy by order against the plane-parallel solution").
        Domain::Scene {
            observer_radius, ..
        } if inside(observer_radius) && full::very_thick_depth(atmosphere).is_some() => {
            Strategy::FullInstead(Fallback::SceneVeryThick)
        }
        Domain::Scene {
            observer_radius,
            mu_s,
            ground_views,
        } if inside(observer_radius) => Strategy::Scene {
            observer_radius,
            mu_s,
            ground_views,
        },
        Domain::Scene { .. } => Strategy::FullInstead(Fallback::SceneFromSpace),
        Domain::Altitude { observer_radius } if inside(observer_radius) => {
            Strategy::Altitude { observer_radius }
        }
        Domain::Altitude { .. } => Strategy::FullInstead(Fallback::AltitudeFromSpace),
    }
}

impl Strategy {
    /// Builds every table the strategy names.
    pub fn build(self, atmosphere: Arc<Atmosphere>, options: LutOptions) -> LutSet {
        match self {
            Strategy::Transmittance => full::transmittance(atmosphere, options),
            Strategy::Full => full::full(atmosphere, options),
            Strategy::Scene {
                observer_radius,
                mu_s,
                ground_views,
            } => scene::scene(atmosphere, options, observer_radius, (mu_s, ground_views)),
            Strategy::Altitude { observer_radius } => {
                scene::altitude(atmosphere, options, observer_radius)
            }
            Strategy::FullInstead(why) => full_instead(atmosphere, options, why),
        }
    }
}

/// The full set built in place of a smaller one, the plan saying what was not built and why.
fn full_instead(atmosphere: Arc<Atmosphere>, options: LutOptions, why: Fallback) -> LutSet {
    let mut set = full::full(atmosphere, options);
    set.plan.skip(why.what(), why.to_string());
    set
}

impl LutSet {
    /// Builds the full-domain set.
    pub fn build(atmosphere: Arc<Atmosphere>, options: LutOptions) -> LutSet {
        LutSet::build_domain(atmosphere, options, Domain::Full)
    }

    /// Builds every table the options and the domain ask for: [`plan`], then
    /// [`Strategy::build`].
    pub fn build_domain(
        atmosphere: Arc<Atmosphere>,
        options: LutOptions,
        domain: Domain,
    ) -> LutSet {
        plan(&atmosphere, domain).build(atmosphere, options)
    }
}

/// What every kind of set starts from and ends with: the atmosphere, the options, the sizes,
/// the shell and media, the transmittance table and the plan so far.
struct Assembly {
    atmosphere: Arc<Atmosphere>,
    options: LutOptions,
    spec: QualitySpec,
    shell: Shell,
    media: Media,
    columns: ColumnTable,
    plan: Plan,
}

/// What differs between kinds of set once the tables are made.
struct Made {
    groups: Vec<GroupLut>,
    domain: Domain,
    skyview: Option<SkyView>,
    orders: OrderReport,
    timing_ms: StageTimings,
    direct_sun: bool,
}

/// How many times the quality's altitude rows an optically thick sky's order loop and
/// single scattering take: its light changes by e^−τ across a layer that Bruneton's rows
/// (eight at `draft`: 0, 1.2, 4.9, 11 km …) interpolate straight through (docs/accuracy.md,
/// "Energy").
pub(super) const THICK_ROWS: usize = 2;

/// The set's thick-sky mark: its transmittance to the sun is interpolated in log
/// ([`SunTransmittance::is_log`]).
pub(super) fn is_thick(suns: &[(GroupCoefficients, SunTransmittance)]) -> bool {
    suns.iter().any(|(_, s)| s.is_log())
}

/// How many times its layer's scale height the depth scale of a thick sky's altitude rows is
/// ([`Shell::with_rows_by_depth`]). A τ = 5, 1.2 km haze (g = 0, white ground, `draft`,
/// sun 30 / 60 / 80°) sent up −12.4 / −7.9 / −3.5 % of its light on Bruneton's rows; with
/// the layer's own scale −6.5 / −4.3 / −3.9 %, with 1.7× −5.2 / −2.4 / −0.7 %, 2.5× −5.3 /
/// −2.2 / 0.0 %, 4.2× −6.2 / −2.6 / +0.1 % (docs/accuracy.md, "Energy").
const DEPTH_ROWS_SCALE: f64 = 2.5;

/// Whether a sky's altitude rows are placed by optical depth, at what scale, and why: an
/// optically thick sky (vertical optical depth above [`THICK_OPTICAL_DEPTH`] in some
/// channel) whose forward lobe, if it keeps one, is optically thick too ([`thick_lobe`]). A
/// haze with a thinner lobe grid keeps Bruneton's rows: its lobe, on the coarser grid, gains
/// light when the sun is low, which the rows' loss offsets (docs/accuracy.md, "Energy").
fn rows_by_depth(
    a: &Atmosphere,
    media: &Media,
    columns: &ColumnTable,
    lobe_strength: f64,
) -> Option<(f64, String)> {
    let shell = &columns.shell;
    let groups = GroupCoefficients::groups(a);
    let tau = SunTransmittance::vertical_optical_depth(columns, &groups);
    if tau <= THICK_OPTICAL_DEPTH {
        return None;
    }
    if lobe_strength > lobe::LOBE_MIN && lobe_strength <= lobe::LOBE_THICK {
        return None;
    }
    // The scattering layer that holds the most optical depth, and its equivalent scale
    // height: its column over its density at the ground.
    let up = columns.to_top(shell.bottom_radius, 1.0);
    // The largest coefficient over the channels of every group.
    let most = |of: fn(&GroupCoefficients) -> glam::Vec4| {
        groups
            .iter()
            .map(|g| of(g).max_element())
            .fold(0.0, f32::max)
    };
    let tau_r = most(|g| g.rayleigh_scattering) * up.x;
    let tau_m = most(|g| g.mie_extinction) * up.y;
    let (profile, column) = if tau_m > tau_r {
        (media.mie, up.y)
    } else {
        (media.rayleigh, up.x)
    };
    let ground = profile.map_or(0.0, |p| p.density(0.0));
    let height = if ground > 0.0 {
        column as f64 / ground
    } else {
        column as f64
    };
    let scale = DEPTH_ROWS_SCALE * height.max(1.0);
    Some((
        scale,
        format!(
            "optically thick (vertical optical depth {tau:.2} > {THICK_OPTICAL_DEPTH}) without \
             a forward-lobe grid: half the rows by the optical depth of a {:.1} km layer",
            scale / 1000.0
        ),
    ))
}

/// The forward lobe's strength, `τ_Mie · g` ([`lobe::strength`]), of the strongest of the
/// channel groups `coefficients`; 0 without Mie.
fn strongest_lobe(
    media: &Media,
    columns: &ColumnTable,
    coefficients: impl Iterator<Item = GroupCoefficients>,
) -> f64 {
    coefficients
        .map(|c| lobe::strength(&columns.shell, media, &c, columns))
        .fold(0.0, f64::max)
}

/// Sizes an optically thick forward lobe's grid and rays (strength above
/// [`lobe::LOBE_THICK`]); what the plan says of it. Each part measured against a converged
/// one (docs/accuracy.md, "Energy"): the lobe's density, interpolated between scattering-angle
/// texels 6° and 13° from the sun, put 8–13 % too much light into the views just below a low
/// sun; its radiance on the order loop's segments, read at their middles, was 2–6 % off and
/// gathered on half of them at render time up to 1 % high at a low sun. Twice the texels and
/// twice the segments, with the rows by optical depth of the smooth part
/// ([`rows_by_depth`]), which the lobe's gain had been offsetting.
fn thick_lobe(spec: &mut QualitySpec, strength: f64) -> String {
    spec.lobe.0 *= 2;
    let steps = 2 * spec.multiple_steps;
    spec.lobe_steps = Some(steps);
    format!(
        "vertical Mie optical depth × g {strength:.2} > {}: {} scattering-angle texels per \
         half, {steps} segments per ray",
        lobe::LOBE_THICK,
        spec.lobe.0
    )
}

impl Assembly {
    /// Puts an optically thick sky's order loop on [`THICK_ROWS`] times the altitude rows;
    /// what the plan says of it.
    fn thick_rows(&mut self) -> String {
        self.spec.multiple.r *= THICK_ROWS;
        format!(
            "optically thick: the order loop on {THICK_ROWS}× the altitude rows ({})",
            self.spec.multiple.r
        )
    }

    /// The shell, media, plan so far and transmittance table of a set with sizes `spec`;
    /// `scope` says in the plan what size the table is.
    fn new(
        atmosphere: Arc<Atmosphere>,
        options: LutOptions,
        mut spec: QualitySpec,
        shell: Shell,
        scope: &str,
    ) -> Assembly {
        let media = Media::new(&atmosphere);
        let mut plan = Plan::for_media(&atmosphere, &options);
        let (n_mu, n_r) = spec.transmittance;
        let build = |shell| ColumnTable::build(shell, &media, n_mu, n_r, spec.transmittance_steps);
        let mut columns = build(shell);
        let mut shell = shell;
        let groups = GroupCoefficients::groups(&atmosphere);
        let lobe_strength = strongest_lobe(&media, &columns, groups.into_iter());
        if let Some((scale, why)) = rows_by_depth(&atmosphere, &media, &columns, lobe_strength) {
            shell = shell.with_rows_by_depth(scale);
            columns = build(shell);
            plan.built("altitude rows by optical depth", why);
        }
        // A haze's lit layer changes as e^(−τ/μs) when the sun is low, convex in μs, and the
        // chord between sun texels gains light at sunset (docs/accuracy.md, "Hazes: read
        // geometrically along μs").
        spec.geometric_mu_s = lobe_strength > lobe::LOBE_MIN;
        if lobe_strength > lobe::LOBE_THICK {
            plan.built(
                "optically thick forward lobe",
                thick_lobe(&mut spec, lobe_strength),
            );
        }
        plan.built(
            "transmittance",
            format!("column densities {n_mu}×{n_r}{scope}"),
        );
        Assembly {
            atmosphere,
            options,
            spec,
            shell,
            media,
            columns,
            plan,
        }
    }

    /// What every channel group's order loop shares.
    fn order_inputs(&self) -> OrderInputs<'_> {
        OrderInputs {
            shell: &self.shell,
            media: &self.media,
            columns: &self.columns,
            options: &self.options,
            spec: &self.spec,
        }
    }

    /// Every channel group's coefficients and transmittance to the sun.
    fn group_suns(&self) -> Vec<(GroupCoefficients, SunTransmittance)> {
        let groups = GroupCoefficients::groups(&self.atmosphere);
        // In log where the sky is optically thick ([`THICK_OPTICAL_DEPTH`]), hazes included:
        // a chord of e^−τ across a thick texel is cosh(Δ/2) too high, and a τ = 5 haze's
        // order 1 came out 10 % high seen from above (docs/accuracy.md, "Energy").
        let thick =
            SunTransmittance::vertical_optical_depth(&self.columns, &groups) > THICK_OPTICAL_DEPTH;
        let suns = SunTransmittance::of_groups(
            &self.columns,
            &groups,
            self.atmosphere.sun_angular_radius,
            thick,
        );
        groups.into_iter().zip(suns).collect()
    }

    /// The set.
    fn finish(self, made: Made) -> LutSet {
        LutSet {
            atmosphere: self.atmosphere,
            options: self.options,
            shell: self.shell,
            media: self.media,
            columns: self.columns,
            groups: made.groups,
            domain: made.domain,
            skyview: made.skyview,
            orders: made.orders,
            plan: self.plan,
            timing_ms: made.timing_ms,
            direct_sun: made.direct_sun,
            lobe_steps: self.spec.lobe_gather_steps(),
        }
    }
}

/// Runs the order loop of every group, each from its `order1` (or from its stored `single`
/// when `None`), and assembles the groups' tables; the groups run their orders together
/// ([`orders::compute`]).
fn order_loop_groups(
    inputs: &OrderInputs,
    groups: Vec<(
        (GroupCoefficients, SunTransmittance),
        SingleScattering,
        Option<SingleScattering>,
    )>,
) -> (Vec<GroupLut>, Vec<OrderReport>) {
    let orders = orders::compute(
        inputs,
        &groups
            .iter()
            .map(|((coefficients, sun), single, order1)| orders::GroupInput {
                coefficients,
                sun,
                order1: order1.as_ref().unwrap_or(single),
            })
            .collect::<Vec<_>>(),
    );
    groups
        .into_iter()
        .zip(orders)
        .map(|(((coefficients, sun), single, _), orders)| {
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
        })
        .unzip()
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
