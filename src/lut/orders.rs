//! The order loop: add scattering orders until the next one stops mattering.
//!
//! The series converges like a geometric series whose ratio q grows with optical thickness
//! and single-scattering albedo. After each order n the loop measures its relative size
//! `δ_n = |L^(n)| / |Σ_{k≤n} L^(k)|` (L1 over the coarse grid) and the ratio
//! `q = |L^(n)| / |L^(n−1)|`; it stops when `δ_n` is below the tolerance. The remainder of a
//! geometric series is `L^(n) · q / (1 − q)`: with the default cap that tail is added
//! (an Aitken-style acceleration, so a slow, stiff series is not cut short), and when the cap
//! is reached first the answer says `converged: false` with the remaining error it estimates.
//! The tail of the radiance is taken per texel, with each texel's own ratio of its last two
//! orders: `δ_n` is a sum over the grid that daylight dominates, and texels in twilight or at a
//! haze's horizon converge more slowly than it (their ratio is larger), so a tail from the
//! summed ratio left them short (sun 102° from the ground: 1.2 % in luminance, 0.004 in xy
//! against twenty orders; docs/accuracy.md, colour). Skies with a forward-lobe grid keep the
//! lane's tail (see the loop).
//!
//! With the tail added the loop may also stop before `δ_n` itself is below the tolerance,
//! once the tail's own error is a quarter of it ([`tail::tail_error`]).
//!
//! A series whose ratio has passed [`remainder::SLOW_RATIO`] and that would not reach the tolerance
//! within the cap is handed over: the orders still to come are the solution of a linear
//! system, which GMRES finds in far fewer applications of one order than the series needs
//! ([`krylov`]); the tail is then not extrapolated but solved for.

use super::coords::{Rays, cell_nu, mu_s_cells};
use super::lobe;
use super::medium::{GroupCoefficients, Media};
use super::multiple::{
    Directions, Field, GatherParts, GroundIrradiance, GroupOrder, IrradianceTable, Opacity,
    OrderContext, Probe, density, irradiance, scattering,
};
use super::options::{DEFAULT_MAX_ORDERS, LutOptions};
use super::quality::QualitySpec;
use super::single;
use super::table::{Grid4, Table4};
use super::transmittance::{ColumnTable, SunTransmittance};
use crate::geometry::param::Shell;
use glam::Vec4;
use rayon::prelude::*;

mod group;
mod krylov;
mod remainder;
mod report;
mod tail;
use group::{GroupLoop, OrderStep};
pub use report::{LightOrders, ORDER_LOOP, ORDER_LOOP_GMRES, OrderReport};

/// What the order loop hands back for one channel group.
pub struct Orders {
    pub multiple: Option<Table4>,
    /// `Σ_{n≥2} J_lobe^(n)` on the lobe's sun-centred grid, when the plan keeps one.
    pub lobe_density: Option<Table4>,
    pub irradiance: IrradianceTable,
    pub report: OrderReport,
}

/// L1 norm over the coarse grid's cells of each of the radiance fields `fields`
/// `l_k(r, μ, ground, μs, ν)`: the order-1 term of the convergence measure (and the lobe's
/// share of the others). `fields((r, μ, ground), (μs, ν), out)` writes every field's value
/// at one cell.
fn field_norms(
    shell: &Shell,
    grid: &Grid4,
    rays: &Rays,
    count: usize,
    fields: impl Fn((f64, f64, bool), (f64, f64), &mut [Vec4]) + Sync,
) -> Vec<f64> {
    let mu_s_cells = mu_s_cells(shell, grid);
    // One altitude row per task; the rows' sums are added in order, so the norm does not
    // depend on the threads.
    let rows: Vec<Vec<f64>> = (0..grid.r)
        .into_par_iter()
        .map(|ir| {
            let mut sum = vec![0.0; count];
            let mut v = vec![Vec4::ZERO; count];
            for imu in 0..grid.mu {
                let (r, mu, ground) = rays.at(ir, imu);
                for &mu_s in &mu_s_cells {
                    for inu in 0..grid.nu {
                        let nu = cell_nu(grid, inu, mu, mu_s);
                        fields((r, mu, ground), (mu_s, nu), &mut v);
                        for (s, v) in sum.iter_mut().zip(&v) {
                            *s += (v.x + v.y + v.z + v.w) as f64;
                        }
                    }
                }
            }
            sum
        })
        .collect();
    let mut sum = vec![0.0; count];
    for row in rows {
        for (s, r) in sum.iter_mut().zip(row) {
            *s += r;
        }
    }
    sum
}

/// What the order loops of every channel group of a set share: the shell and media, the
/// transmittance table, the options and the table sizes.
#[derive(Clone, Copy)]
pub struct OrderInputs<'a> {
    pub shell: &'a Shell,
    pub media: &'a Media,
    pub columns: &'a ColumnTable,
    pub options: &'a LutOptions,
    pub spec: &'a QualitySpec,
}

impl OrderInputs<'_> {
    /// The most orders the loop computes: the caller's cap, or the default one.
    fn cap(&self) -> u32 {
        self.options.max_orders.unwrap_or(DEFAULT_MAX_ORDERS).max(1)
    }
}

/// One channel group's input to the order loop: its coefficients, its transmittance to the
/// sun and its order-1 field (full-resolution single scattering, or a scene's coarse one).
#[derive(Clone, Copy)]
pub struct GroupInput<'a> {
    pub coefficients: &'a GroupCoefficients,
    pub sun: &'a SunTransmittance,
    pub order1: &'a single::SingleScattering,
}

/// The order loop for every channel group of `groups`, one [`Orders`] each in their order.
///
/// Groups on the same grid (with or without a forward lobe) run their orders together, so
/// that the geometry of each integral is made once for all of them ([`density`],
/// [`scattering`], [`irradiance`]); each group still stops on its own convergence, and its
/// tables are what it would get alone, to the bit.
pub fn compute(inputs: &OrderInputs, groups: &[GroupInput]) -> Vec<Orders> {
    let (shell, media, spec) = (inputs.shell, inputs.media, inputs.spec);
    let cap = inputs.cap();
    let no_scattering = media.rayleigh.is_none() && media.mie.is_none();
    if cap == 1 || no_scattering {
        let (irr_r, irr_mu_s) = spec.irradiance;
        return groups
            .iter()
            .map(|_| Orders {
                multiple: None,
                lobe_density: None,
                irradiance: IrradianceTable::zeros(
                    *shell,
                    irr_r,
                    irr_mu_s,
                    spec.irradiance_mu_s_range,
                ),
                report: OrderReport {
                    orders_computed: if no_scattering { 0 } else { 1 },
                    method: ORDER_LOOP,
                    converged: true,
                    ..Default::default()
                },
            })
            .collect();
    }
    let lobes: Vec<bool> = groups
        .iter()
        .map(|g| lobe::strength(shell, media, g.coefficients, inputs.columns) > lobe::LOBE_MIN)
        .collect();
    let mut out: Vec<Option<Orders>> = groups.iter().map(|_| None).collect();
    for forward_lobe in [false, true] {
        let members: Vec<usize> = (0..groups.len())
            .filter(|&k| lobes[k] == forward_lobe)
            .collect();
        if members.is_empty() {
            continue;
        }
        let class: Vec<GroupInput> = members.iter().map(|&k| groups[k]).collect();
        for (k, orders) in members
            .into_iter()
            .zip(compute_class(inputs, &class, forward_lobe))
        {
            out[k] = Some(orders);
        }
    }
    out.into_iter().flatten().collect()
}

/// When a class's order loops stop and what they add after the last order: the same for
/// every group of the class.
#[derive(Clone, Copy)]
struct Rules {
    /// The most orders computed ([`OrderInputs::cap`]).
    cap: u32,
    /// Whether the geometric tail is added (the caller did not fix the number of orders).
    extrapolate: bool,
    tolerance: f64,
    /// Whether the class has a forward-lobe grid (its texels' ratios do not measure the
    /// series: [`tail`]).
    forward_lobe: bool,
}

/// Order 1 as the density and the ground read it.
fn field1<'b>(ss: &'b single::SingleScattering, media: &Media) -> Field<'b> {
    Field::Single {
        rayleigh: ss.rayleigh.as_ref(),
        mie: ss.mie.as_ref(),
        g: media.mie_g,
    }
}

/// The first order that a thin sky without a forward-lobe grid integrates with half the
/// segments per ray, from a density on half the view texels ([`light_sizes`]). By then each
/// order holds a few per cent of the multiple scattering (a thin sky's ratio of successive
/// orders is about a third) and its density is smooth along the rays, which is what the segments sample; the gathering along
/// them is most of such an order's cost. The bench's errors against the stored reference
/// stay within their reporting digits by day and move by a few hundredths of a point in
/// twilight, more of them down than up; fewer density directions as well moved deep
/// twilight more for less time (docs/accuracy.md, "Speed against an analytic fit").
/// Optically thick skies and hazes with a lobe grid, whose later orders carry most of their
/// light, keep the full sizes.
const LIGHT_FROM: u32 = 3;

/// The sizes of a later order ([`LIGHT_FROM`]) on the order grid `grid`: half the quality's
/// segments per ray, and its density on half the view texels (16 at least, an even count for
/// the two halves). The gathering reads the density wherever its points fall, so the order
/// itself stays on the loop's grid: taken the other way, an order gathered on the coarser grid
/// and interpolated to the loop's, the bench's errors against the stored reference moved by
/// up to 0.02 point by day and 0.03 in twilight (18 scenes up, 4 down); the density alone
/// moved three twilight scenes by 0.01 point and nothing else (docs/accuracy.md).
fn light_sizes(spec: &QualitySpec, grid: &Grid4) -> LightOrders {
    LightOrders {
        from: LIGHT_FROM,
        steps: (spec.multiple_steps / 2).max(10),
        density_view_texels: (grid.mu / 4 * 2).max(16).min(grid.mu),
    }
}

/// The order loop of groups that share one grid (`forward_lobe` decides which).
fn compute_class(inputs: &OrderInputs, groups: &[GroupInput], forward_lobe: bool) -> Vec<Orders> {
    let OrderInputs {
        shell,
        media,
        columns,
        options,
        spec,
    } = *inputs;
    let rules = Rules {
        cap: inputs.cap(),
        extrapolate: options.max_orders.is_none(),
        tolerance: options.tolerance,
        forward_lobe,
    };
    let (irr_r, irr_mu_s) = spec.irradiance;
    let zeros = IrradianceTable::zeros(*shell, irr_r, irr_mu_s, spec.irradiance_mu_s_range);
    let directions = Directions::new(spec.directions.0, spec.directions.1);
    let hemisphere = Directions::hemisphere(spec.hemisphere.0, spec.hemisphere.1);
    let grid = spec.multiple_grid(forward_lobe);
    let rays = Rays::new(shell, &grid);
    let ctx = OrderContext {
        hemisphere: &hemisphere,
        shell,
        media,
        columns,
        grid,
        rays: &rays,
        steps: spec.multiple_steps,
        linear_source: shell.rows_by_depth().is_some(),
        directions: &directions,
        lobe: forward_lobe.then(|| lobe::grid(grid, spec.lobe)),
        lobe_steps: spec.lobe_table_steps(),
        geometric_mu_s: forward_lobe && spec.geometric_mu_s,
    };
    // The later orders of a thin sky on fewer segments ([`LIGHT_FROM`]).
    let light_sizes = light_sizes(spec, &grid);
    let light_gather = OrderContext {
        steps: light_sizes.steps,
        ..ctx
    };
    let light_grid = Grid4 {
        mu: light_sizes.density_view_texels,
        ..grid
    };
    let light_rays = Rays::new(shell, &light_grid);
    let light_density = OrderContext {
        grid: light_grid,
        rays: &light_rays,
        ..light_gather
    };
    let light = (!ctx.linear_source && ctx.lobe.is_none()).then_some(light_sizes);
    // Order 1, the input of the order-2 density and of E^(1).
    let fields1: Vec<Field> = groups.iter().map(|g| field1(g.order1, media)).collect();
    let norms1 = field_norms(shell, &grid, &rays, groups.len(), |ray, sun, out| {
        // One probe for every group's field (order 1 is stored as it is: no opacity).
        let p = Probe::new(shell, ray, sun, None);
        for (o, f) in out.iter_mut().zip(&fields1) {
            *o = f.radiance_at(shell, &p);
        }
    });
    let e1 = irradiance(&ctx, &fields1.iter().collect::<Vec<_>>(), &zeros);
    let mut state: Vec<GroupLoop> = groups
        .iter()
        .zip(norms1)
        .zip(e1)
        .map(|((&input, total_norm), e_prev1)| GroupLoop {
            input,
            opacity: Opacity {
                shell,
                media,
                group: input.coefficients,
                columns,
            },
            total_irradiance: zeros.clone(),
            e_prev1,
            e_prev2: None,
            prev: None,
            multiple: Table4::zeros(grid),
            lobe_density: ctx
                .lobe
                .map(|g| Table4::zeros(g).with_geometric_mu_s(ctx.geometric_mu_s)),
            report: OrderReport {
                method: ORDER_LOOP,
                order_norms: vec![total_norm],
                ..Default::default()
            },
            total_norm,
            prev_norm: 0.0,
            prev_ratio: 0.0,
            prev_step: f64::INFINITY,
            lane_history: Vec::new(),
            done: false,
            handed_over: None,
        })
        .collect();
    // The gathering's sun parts, kept from one order to the next of the same sizes.
    let mut gather_parts = GatherParts::default();
    for n in 2..=rules.cap {
        let light_order = light.filter(|l| n >= l.from);
        let (ctx, density_ctx) = if light_order.is_some() {
            (&light_gather, &light_density)
        } else {
            (&ctx, &ctx)
        };
        let active: Vec<usize> = (0..state.len()).filter(|&k| !state[k].done).collect();
        if active.is_empty() {
            break;
        }
        let parts: Vec<GroupOrder> = active
            .iter()
            .map(|&k| {
                let st = &state[k];
                let g = st.input.coefficients;
                GroupOrder {
                    group: g,
                    field: match &st.prev {
                        None => field1(st.input.order1, media),
                        Some((smooth, lobe)) => Field::Order {
                            smooth,
                            lobe: lobe.as_ref(),
                            opacity: st.opacity,
                        },
                    },
                    ground: match &st.e_prev2 {
                        None => GroundIrradiance::Direct(st.input.sun, g.solar_irradiance),
                        Some(e) => GroundIrradiance::Table(e),
                    },
                }
            })
            .collect();
        let densities = density(density_ctx, &parts);
        drop(parts);
        let orders = scattering(
            ctx,
            &active
                .iter()
                .zip(&densities)
                .map(|(&k, j)| (state[k].input.coefficients, &j.smooth))
                .collect::<Vec<_>>(),
            &mut gather_parts,
        );
        let mut lobes = order_lobes(ctx, &state, &active, &densities).into_iter();
        let steps: Vec<OrderStep> = active
            .iter()
            .zip(densities)
            .zip(orders)
            .map(|((&k, j), order)| state[k].account(ctx, n, rules, j, order, lobes.next()))
            .collect();
        // E^(n) of every active group, from L^(n) as the next order reads it.
        let fields: Vec<Field> = active
            .iter()
            .zip(&steps)
            .map(|(&k, st)| Field::Order {
                smooth: &st.order_field,
                lobe: st.order_lobe.as_ref(),
                opacity: state[k].opacity,
            })
            .collect();
        let e_n = irradiance(ctx, &fields.iter().collect::<Vec<_>>(), &zeros);
        drop(fields);
        for ((&k, st), e_n) in active.iter().zip(steps).zip(e_n) {
            state[k].report.light_orders = state[k].report.light_orders.or(light_order);
            state[k].finish_order(n, rules, st, e_n);
        }
    }
    if state.iter().any(|s| s.handed_over.is_some()) {
        remainder::solve(&ctx, rules, &mut state, &zeros);
    }
    state.into_par_iter().map(GroupLoop::into_orders).collect()
}

/// The lobe's radiance of this order for every group of `active` whose plan keeps a lobe
/// (all of a class or none), in their order: one pass over the sun-centred grid for all.
fn order_lobes(
    ctx: &OrderContext,
    state: &[GroupLoop],
    active: &[usize],
    densities: &[super::multiple::Density],
) -> Vec<Table4> {
    let parts: Vec<lobe::GroupLobe> = active
        .iter()
        .zip(densities)
        .filter_map(|(&k, j)| {
            let st = &state[k];
            j.lobe
                .as_ref()
                .map(|jl| (st.input.coefficients, jl, &st.opacity))
        })
        .collect();
    lobe::of_order(ctx, &parts)
}
