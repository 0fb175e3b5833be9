//! The scene plan: tables for one observer and one sun (docs/design.md §5, "leave out what a
//! scene does not need").
//!
//! A scene sees only points within a few hundred kilometres of its observer, where the local
//! sun angle spans a few degrees, so:
//! - single scattering is integrated directly along each texel of a sky-view table with the
//!   exact sun (no 4-D table, no interpolation in the sun angle: twilight stays right);
//! - multiple scattering, every order still accounted for, runs on a coarse grid whose sun
//!   axis covers only the sun angles of the points the scene's rays reach (plus a margin for
//!   the light those points receive from further away);
//! - the transmittance table is half the size of the full set's.

use super::coords::{Lookup, clamp_nu};
use super::medium::{Columns, GroupCoefficients, Media, transmittance_of};
use super::multiple::IrradianceTable;
use super::segments::{Segment, Spacing, cut_ray_spaced, segment_weights};
use super::single::{self, SingleScattering};
use super::skyview::{Components, Shape, SkyView, Viewpoint};
use super::table::Table4;
use super::transmittance::{
    ColumnTable, SunAtRadius, SunAtRadius4, SunProbe, SunProbes4, SunTransmittance, probes_along4,
};
use crate::geometry::param::Shell;
use crate::geometry::{Ray, distance_to_inner_sphere, mu_s_at};
use glam::{DVec3, Vec4};
use std::f64::consts::PI;

/// Extra sun angle covered beyond the scene's geometric reach, rad: the light the reached
/// points receive comes from points further on (orders ≥ 2).
pub const SUN_MARGIN_RAD: f64 = 0.15;

/// The range of sun zenith cosines the points a scene's rays reach can have: the rays from an
/// observer at r end within `ρ(r) + H` (to the horizon, then to the top), a central angle of
/// at most `(ρ + H) / rb`.
pub fn mu_s_range(shell: &Shell, observer_radius: f64, mu_s: f64) -> (f64, f64) {
    let reach = (shell.rho(observer_radius) + shell.horizon_length) / shell.bottom_radius;
    let delta = reach + SUN_MARGIN_RAD;
    let theta_s = mu_s.clamp(-1.0, 1.0).acos();
    let lo = (theta_s + delta)
        .min(PI)
        .cos()
        .max(shell.mu_s_min.min(mu_s));
    let hi = (theta_s - delta).max(0.0).cos();
    (lo, hi)
}

/// Whether the sun's direct light reaches anything a scene at `observer_radius` sees. The
/// visible ground spans central angles up to `c = acos(rb / r)`, and the observer's horizon
/// dips by the same `c`, so the sun's disc and the direct light on every visible ground point
/// are gone together once `θs − α > π/2 + c` (α the sun's angular radius). Past that the
/// plan leaves the direct term out: the answer is the same, as every factor it would
/// multiply is 0 ([`SunTransmittance::direct_irradiance_factor`] below `μs = −α`).
pub fn direct_sun_reaches(shell: &Shell, observer_radius: f64, mu_s: f64, sun_radius: f64) -> bool {
    let c = (shell.bottom_radius / observer_radius.max(shell.bottom_radius))
        .clamp(-1.0, 1.0)
        .acos();
    let theta_s = mu_s.clamp(-1.0, 1.0).acos();
    // asin(α) ≥ α: the margin the direct factor's `μs < −α` cut-off needs.
    let alpha = sun_radius.clamp(0.0, 1.0).asin();
    theta_s - alpha <= PI / 2.0 + c + 1e-9
}

/// One zenith row of the sky-view table: every view of it follows the same ray (r, μ) up to
/// its azimuth, so the segments, their weights and the sun's transmittance at their radii
/// are made once per row.
struct Row<'a> {
    ground: bool,
    segs: Vec<Segment>,
    /// Per group: the segment weights, and per segment the weight with the sun's
    /// transmittance at its radius.
    groups: Vec<(Vec<Vec4>, Vec<SunAtRadius<'a>>)>,
    /// Per segment, the sun at its radius for four suns at a time ([`Row::single4`]), the
    /// same for every group (their tables have one size).
    suns4: Vec<SunAtRadius4<'a>>,
}

impl<'a> Row<'a> {
    fn new(
        shell: &Shell,
        media: &Media,
        groups: &[SceneGroup<'a>],
        (r, mu): (f64, f64),
        (steps, spacing): (usize, Spacing),
    ) -> Row<'a> {
        let (ground, _, segs) = cut_ray_spaced(shell, media, (r, mu), steps, spacing);
        let suns4 = groups
            .first()
            .map_or_else(Vec::new, |sg| sg.sun.at_segments4(&segs));
        let groups = groups
            .iter()
            .map(|sg| {
                let mut weights = Vec::with_capacity(segs.len());
                segment_weights(sg.coefficients, &segs, &mut weights);
                let suns = segs.iter().map(|s| sg.sun.at_radius(s.r_mid)).collect();
                (weights, suns)
            })
            .collect();
        Row {
            ground,
            segs,
            groups,
            suns4,
        }
    }

    /// The sun's geometry at each segment of this row for the view ν ([`SunProbe`]), the
    /// same for every group: into `probes`.
    fn probes(&self, r: f64, mu_s: f64, nu: f64, probes: &mut Vec<Option<SunProbe>>) {
        probes.clear();
        if let Some((_, suns)) = self.groups.first() {
            probes.extend(
                self.segs
                    .iter()
                    .zip(suns)
                    .map(|(s, sun)| sun.probe(mu_s_at(r, mu_s, nu, s.d_mid, s.r_mid))),
            );
        }
    }

    /// Single-scattering components (Rayleigh, Mie; no phase) of group `k` along the view
    /// of this row whose sun geometry is `probes` ([`Row::probes`]), by direct integration
    /// with the exact sun.
    fn single(&self, k: usize, g: &GroupCoefficients, probes: &[Option<SunProbe>]) -> (Vec4, Vec4) {
        let (weights, suns) = &self.groups[k];
        let (mut sr, mut sm) = (Vec4::ZERO, Vec4::ZERO);
        for (((s, w), sun), p) in self.segs.iter().zip(weights).zip(suns).zip(probes) {
            // A set sun adds nothing (`SunAtRadius::at` is 0 there).
            let t = p.map_or(Vec4::ZERO, |p| sun.at_probe(p));
            let wt = *w * t;
            sr += wt * s.columns.x;
            sm += wt * s.columns.y;
        }
        (
            sr * g.rayleigh_scattering * g.solar_irradiance,
            sm * g.mie_scattering * g.solar_irradiance,
        )
    }
}

impl Row<'_> {
    /// [`Row::single`] of every group for four views of this row at once, their cosines
    /// from the sun `nu`, the sun at zenith cosine `mu_s` at radius r: `out[k][l]` for group
    /// k and view l. Each segment's suns are probed four lanes at a time in f32
    /// ([`SunAtRadius4`], within f32 rounding of the one-sun probe); `probes` is scratch.
    fn single4(
        &self,
        (r, mu_s): (f64, f64),
        nu: [f64; 4],
        groups: &[SceneGroup],
        probes: &mut Vec<Option<SunProbes4>>,
        out: &mut [[(Vec4, Vec4); 4]],
    ) {
        probes_along4(
            r,
            nu.map(|nu| (mu_s, nu)),
            (&self.segs, &self.suns4),
            probes,
        );
        for ((sg, (weights, _)), o) in groups.iter().zip(&self.groups).zip(out.iter_mut()) {
            let (g, sun) = (sg.coefficients, sg.sun);
            let mut sums = [(Vec4::ZERO, Vec4::ZERO); 4];
            for (((s, w), p), sun4) in self
                .segs
                .iter()
                .zip(weights)
                .zip(probes.iter())
                .zip(&self.suns4)
            {
                if let Some(p) = p {
                    let t = sun.at_probes4(sun4, p);
                    for ((sr, sm), t) in sums.iter_mut().zip(t) {
                        let wt = *w * t;
                        *sr += wt * s.columns.x;
                        *sm += wt * s.columns.y;
                    }
                }
            }
            *o = sums.map(|(sr, sm)| {
                (
                    sr * g.rayleigh_scattering * g.solar_irradiance,
                    sm * g.mie_scattering * g.solar_irradiance,
                )
            });
        }
    }
}

/// What a scene build needs per channel group.
pub struct SceneGroup<'a> {
    pub coefficients: &'a GroupCoefficients,
    pub sun: &'a SunTransmittance,
    pub multiple: Option<&'a Table4>,
    /// The forward lobe's density, sun-centred ([`super::lobe`]).
    pub lobe_density: Option<&'a Table4>,
    /// The moments of single scattering, when they replace the order loop
    /// ([`super::transfer`]).
    pub transfer: Option<&'a super::transfer::Transfer>,
    pub irradiance: &'a IrradianceTable,
}

impl<'a> SceneGroup<'a> {
    /// The light the ground sends back along a view that ends on it, through the columns
    /// `cols` to the ground point, where the sun's zenith cosine is `mu_s_g`:
    /// `T(x→g) · (a/π) · (E_sky(g) + E_direct(g))`, the direct term only with `direct_sun`.
    pub fn ground_light(&self, cols: Columns, mu_s_g: f64, direct_sun: bool) -> Vec4 {
        let (g, rb) = (self.coefficients, self.sun.shell.bottom_radius);
        let t = transmittance_of(g.optical_depth(cols));
        let mut e = self.irradiance.at(rb, mu_s_g);
        if direct_sun {
            e += self.sun.direct_irradiance_factor(rb, mu_s_g) * g.solar_irradiance;
        }
        t * e * g.ground_albedo / PI as f32
    }

    /// A set's group as the scene integrals read it.
    pub fn of(g: &'a super::GroupLut) -> SceneGroup<'a> {
        SceneGroup {
            coefficients: &g.coefficients,
            sun: &g.sun,
            multiple: g.multiple.as_ref(),
            lobe_density: g.lobe_density.as_ref(),
            transfer: g.transfer.as_ref(),
            irradiance: &g.irradiance,
        }
    }
}

/// What a scene's views share: the media and tables they integrate through.
pub struct SceneTables<'a> {
    pub shell: &'a Shell,
    pub media: &'a Media,
    pub columns: &'a ColumnTable,
    pub groups: &'a [SceneGroup<'a>],
    /// Whether the direct term is in ([`direct_sun_reaches`]).
    pub direct_sun: bool,
}

impl SceneTables<'_> {
    /// The components of the view `v` from radius r along the ray `row` (made for v's zenith
    /// cosine), sun along `sun` at zenith cosine `mu_s` at the observer: single scattering
    /// with the exact sun, orders ≥ 2 (the coarse table, the lobe or the transfer series, as
    /// the set holds them) and the ground.
    fn view(
        &self,
        row: &Row,
        (r, mu_s): (f64, f64),
        (v, sun): (DVec3, DVec3),
        out: &mut [Components],
    ) {
        let nu = v.dot(sun).clamp(-1.0, 1.0);
        let mut probes = Vec::with_capacity(row.segs.len());
        row.probes(r, mu_s, nu, &mut probes);
        self.view_with(
            row,
            (r, mu_s),
            (v, sun),
            |k, g| row.single(k, g, &probes),
            out,
        );
    }

    /// [`SceneTables::view`] of every view of a row (`views`, `out` holding each one's
    /// groups in turn), single scattering four views at a time ([`Row::single4`]).
    fn views(
        &self,
        row: &Row,
        (r, mu_s): (f64, f64),
        (views, sun): (&[DVec3], DVec3),
        out: &mut [Components],
    ) {
        let ng = self.groups.len();
        let mut probes = Vec::with_capacity(row.segs.len());
        let mut singles = vec![[(Vec4::ZERO, Vec4::ZERO); 4]; ng];
        for (four, out) in views.chunks(4).zip(out.chunks_mut(4 * ng.max(1))) {
            // A short last chunk repeats its last view in the lanes it lacks.
            let nu: [f64; 4] =
                std::array::from_fn(|l| four[l.min(four.len() - 1)].dot(sun).clamp(-1.0, 1.0));
            row.single4((r, mu_s), nu, self.groups, &mut probes, &mut singles);
            for (l, (v, out)) in four.iter().zip(out.chunks_mut(ng.max(1))).enumerate() {
                self.view_with(row, (r, mu_s), (*v, sun), |k, _| singles[k][l], out);
            }
        }
    }

    /// [`SceneTables::view`] with each group's single scattering from `single(k, g)`.
    fn view_with(
        &self,
        row: &Row,
        (r, mu_s): (f64, f64),
        (v, sun): (DVec3, DVec3),
        single: impl Fn(usize, &GroupCoefficients) -> (Vec4, Vec4),
        out: &mut [Components],
    ) {
        let (shell, rb) = (self.shell, self.shell.bottom_radius);
        let mu = v.y.clamp(-1.0, 1.0);
        let nu = v.dot(sun).clamp(-1.0, 1.0);
        let ground = row.ground;
        let ray = Ray {
            r,
            mu,
            mu_s,
            nu,
            ground,
        };
        if self.media.mie.is_some() {
            super::medium::count_mie_work(1);
        }
        let at = Lookup::new(shell, r, mu, ground, mu_s, clamp_nu(nu, mu, mu_s));
        let ground_hit = ground.then(|| {
            let d = distance_to_inner_sphere(r, mu, rb);
            (self.columns.to_ground(r, mu), mu_s_at(r, mu_s, nu, d, rb))
        });
        let mut nodes = super::transfer::Nodes::default();
        if self.groups.iter().any(|g| g.transfer.is_some()) {
            nodes.of(&ray, &row.segs);
        }
        let mut lobe_at = Vec::new();
        if let Some(grid) = super::lobe::grid_of(self.groups.iter().map(|g| g.lobe_density)) {
            super::lobe::lookups(shell, &grid, &ray, &row.segs, &mut lobe_at);
        }
        for (k, (sg, o)) in self.groups.iter().zip(out.iter_mut()).enumerate() {
            let g = sg.coefficients;
            let (sr, sm) = single(k, g);
            let (segs, weights) = (&row.segs, &row.groups[k].0);
            let mut rest = sg.multiple.map_or(Vec4::ZERO, |t| at.sample(t));
            // The forward lobe, gathered along the same segments.
            if let Some(t) = sg.lobe_density {
                rest += super::lobe::gather_at(t, g.mie_scattering, &lobe_at, segs, weights);
            }
            if let Some(t) = sg.transfer {
                rest += super::transfer::gather(t, g, &nodes, segs, weights);
            }
            if let Some((cols, mu_s_g)) = ground_hit {
                rest += sg.ground_light(cols, mu_s_g, self.direct_sun);
            }
            *o = Components {
                rayleigh: sr,
                mie: sm,
                rest,
            };
        }
    }
}

/// How a view's ray is cut: crowded toward its lowest point by day, where the air is densest;
/// evenly once the sun is below the observer's horizon (μs < 0) in a sky without a
/// forward-lobe grid, as the light then comes from the lit upper part of the ray (measured in
/// docs/accuracy.md, "Scene sizes by the error budget"). A haze keeps the crowding: its layer
/// is where its light is.
fn row_spacing(medium: &SceneTables, mu_s: f64) -> Spacing {
    let lobe = super::lobe::grid_of(medium.groups.iter().map(|g| g.lobe_density)).is_some();
    if mu_s < 0.0 && !lobe {
        Spacing::Even
    } else {
        Spacing::TowardLowest
    }
}

/// Fills the sky-view table of the observer at radius `r` with the sun at zenith cosine
/// `mu_s`: `(half, azimuth)` texels, `steps` segments per ray, the ground half only with
/// `ground_views`.
pub fn skyview(
    medium: &SceneTables,
    (r, mu_s): (f64, f64),
    (half, azimuth): (usize, usize),
    steps: usize,
    ground_views: bool,
) -> SkyView {
    let at = Viewpoint {
        r,
        bottom_radius: medium.shell.bottom_radius,
        mu_s,
    };
    let shape = Shape {
        half,
        azimuth,
        groups: medium.groups.len(),
        ground_views,
    };
    let spacing = row_spacing(medium, mu_s);
    SkyView::fill_rows(
        at,
        shape,
        |mu| {
            Row::new(
                medium.shell,
                medium.media,
                medium.groups,
                (r, mu),
                (steps, spacing),
            )
        },
        |row: &Row, views: &[DVec3], sun: DVec3, out: &mut [Components]| {
            medium.views(row, (r, mu_s), (views, sun), out)
        },
    )
}

/// Segments per view of an altitude set: the scene's sky-view texels' (its quality's single
/// scattering steps).
fn altitude_steps(lut: &super::LutSet) -> usize {
    lut.options.quality.spec().single_steps
}

/// A set as the scene integrals read it, handed to `f`.
fn with_medium<T>(lut: &super::LutSet, f: impl FnOnce(&SceneTables) -> T) -> T {
    let groups: Vec<SceneGroup> = lut.groups.iter().map(SceneGroup::of).collect();
    f(&SceneTables {
        shell: &lut.shell,
        media: &lut.media,
        columns: &lut.columns,
        groups: &groups,
        direct_sun: lut.direct_sun,
    })
}

/// The sky-view table of an altitude set ([`super::options::Domain::Altitude`]) for one sun: the
/// scene's own fill (one ray per zenith row), from the set's tables, nothing built.
pub fn altitude_skyview(lut: &super::LutSet, r: f64, mu_s: f64, size: (usize, usize)) -> SkyView {
    with_medium(lut, |m| {
        skyview(m, (r, mu_s), size, altitude_steps(lut), true)
    })
}

/// The components of one view of an altitude set ([`super::options::Domain::Altitude`]), integrated
/// along the view as a scene's sky-view texel is: from radius r (inside the atmosphere)
/// along `view`, sun along `sun`, both with +Y up.
pub fn components_at(lut: &super::LutSet, r: f64, view: DVec3, sun: DVec3, out: &mut [Components]) {
    with_medium(lut, |m| {
        let mu = view.y.clamp(-1.0, 1.0);
        let spacing = row_spacing(m, sun.y);
        let row = Row::new(
            m.shell,
            m.media,
            m.groups,
            (r, mu),
            (altitude_steps(lut), spacing),
        );
        m.view(&row, (r, sun.y.clamp(-1.0, 1.0)), (view, sun), out);
    })
}

/// The order-1 field of a scene's order loop: single scattering on a coarse `grid`, `steps`
/// segments per ray.
pub fn coarse_single(
    shell: &Shell,
    media: &Media,
    (g, sun): (&GroupCoefficients, &SunTransmittance),
    grid: super::table::Grid4,
    steps: usize,
) -> SingleScattering {
    // Geometric interpolation, as the full set's tables: twilight falls exponentially.
    single::build(shell, media, g, sun, grid, steps).into_log(shell)
}
