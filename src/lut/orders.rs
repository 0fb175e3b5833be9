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
use super::medium::{GroupCoefficients, Media};
use super::multiple::{
    Directions, Field, GatherParts, GroundIrradiance, GroupOrder, IrradianceTable, Opacity,
    OrderContext, Probe, density, irradiance, per_opacity, scattering,
};
use super::options::{DEFAULT_MAX_ORDERS, LutOptions};
use super::quality::QualitySpec;
use super::single;
use super::table::{Grid4, Table4};
use super::transmittance::{ColumnTable, SunTransmittance};
use super::{lobe, sunframe};
use crate::geometry::param::Shell;
use glam::Vec4;
use rayon::prelude::*;

mod krylov;
mod remainder;
mod report;
mod tail;
pub use report::{LightOrders, ORDER_LOOP, ORDER_LOOP_GMRES, OrderReport};
use tail::lane_sums;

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

/// Where one group's order loop stands.
struct GroupLoop<'a> {
    input: GroupInput<'a>,
    opacity: Opacity<'a>,
    total_irradiance: IrradianceTable,
    /// E^(n−1).
    e_prev1: IrradianceTable,
    /// E^(n−2); `None` = the direct sun.
    e_prev2: Option<IrradianceTable>,
    /// L^(n−1) for n ≥ 3 (per unit opacity where the loop reads it so), and its lobe.
    prev: Option<(Table4, Option<Table4>)>,
    multiple: Table4,
    lobe_density: Option<Table4>,
    report: OrderReport,
    total_norm: f64,
    prev_norm: f64,
    prev_ratio: f64,
    /// `|q_{n−1} − q_{n−2}|`, the ratio's previous step.
    prev_step: f64,
    /// The per-channel sums of orders 2 … n−1 ([`tail::lane_sums`]).
    lane_history: Vec<[f64; 4]>,
    done: bool,
    /// `X_N`, when the loop handed the rest of a slow series to [`krylov`] after order N.
    handed_over: Option<krylov::Vector>,
}

/// What an order made for one group, between its integrals and its bookkeeping.
struct OrderStep {
    order: Table4,
    /// The lobe's density of this order, when the plan keeps one.
    lobe_j: Option<Table4>,
    order_lobe: Option<Table4>,
    /// `L^(n)` as the next order and the ground read it, per unit opacity.
    order_field: Table4,
    norm: f64,
    q: f64,
    tail_error: f64,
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
/// segments per ray ([`light_sizes`]). By then each order holds a few per cent of the
/// multiple scattering (a thin sky's ratio of successive orders is about a third) and its
/// density is smooth along the rays, which is what the segments sample; the gathering along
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

impl GroupLoop<'_> {
    /// Adds order n (its density `j`, its radiance `order` and its lobe's, `order_lobe`) to
    /// the sums and measures it.
    fn account(
        &mut self,
        ctx: &OrderContext,
        n: u32,
        rules: Rules,
        j: super::multiple::Density,
        order: Table4,
        order_lobe: Option<Table4>,
    ) -> OrderStep {
        let (shell, grid) = (ctx.shell, ctx.grid);
        // L^(n) exists, so the ground light of order n−1 it implies is counted too.
        self.total_irradiance.table.add_assign(&self.e_prev1.table);
        self.multiple.add_assign(&order);
        if let (Some(sum), Some(jl)) = (&mut self.lobe_density, &j.lobe) {
            sum.add_assign(jl);
        }
        // The lobe's radiance counted on the Bruneton cells, as order 1 is.
        let norm = order.sum()
            + order_lobe.as_ref().map_or(0.0, |t| {
                field_norms(
                    shell,
                    &grid,
                    ctx.rays,
                    1,
                    |(r, mu, ground), (mu_s, nu), out| {
                        let a = self.opacity.at(r, mu, ground);
                        out[0] = sunframe::lookup(shell, r, mu, ground, mu_s, nu).sample(t) * a
                    },
                )[0]
            });
        self.total_norm += norm;
        let report = &mut self.report;
        report.order_norms.push(norm);
        report.orders_computed = n;
        report.last_order_rel = if self.total_norm > 0.0 {
            norm / self.total_norm
        } else {
            0.0
        };
        report.ratio = if n >= 3 && self.prev_norm > 0.0 {
            norm / self.prev_norm
        } else {
            0.0
        };
        self.prev_norm = norm;
        let q = report.ratio;
        let step = (q - self.prev_ratio).abs();
        let tail_error = if rules.extrapolate && n >= 4 {
            tail::tail_error(
                report.last_order_rel,
                q,
                (step, self.prev_step),
                rules.forward_lobe,
            )
        } else {
            f64::INFINITY
        };
        self.prev_ratio = q;
        self.prev_step = if n >= 4 { step } else { f64::INFINITY };
        // The next order and the ground read L^(n) per unit opacity ([`Opacity`]).
        let order_field = per_opacity(&self.opacity, ctx.rays, &order);
        OrderStep {
            order,
            lobe_j: j.lobe,
            order_lobe,
            order_field,
            norm,
            q,
            tail_error,
        }
    }

    /// Decides after order n (with its ground irradiance `e_n`) whether the series has
    /// converged; if so adds the geometric tail and stops, else moves on to order n + 1.
    fn finish_order(&mut self, n: u32, rules: Rules, st: OrderStep, e_n: IrradianceTable) {
        let Rules {
            cap,
            extrapolate,
            tolerance,
            forward_lobe,
        } = rules;
        let OrderStep {
            order,
            lobe_j,
            order_lobe,
            order_field,
            norm,
            q,
            tail_error,
        } = st;
        let report = &mut self.report;
        // A quarter of the tolerance: the ratio still grows from order to order (Earth:
        // 0.27, 0.30, 0.32, 0.33 …), so a tail from q_n falls a little short.
        let by_tail = tail_error < 0.25 * tolerance;
        let done = report.last_order_rel < tolerance || norm == 0.0 || by_tail;
        if !done && remainder::too_slow_for_the_cap(n, q, report.last_order_rel, rules) {
            // X_N: L^(N) and its lobe, and E^(N−1), which order N + 1 would read.
            self.handed_over = Some(krylov::Vector {
                l: order,
                lobe: order_lobe,
                e: self.e_prev1.clone(),
            });
            self.done = true;
            return;
        }
        if done || n == cap {
            report.converged = done;
            let tail = if q > 0.0 && q < 0.999 {
                q / (1.0 - q)
            } else {
                0.0
            };
            let mut rising = None;
            if extrapolate && tail > 0.0 {
                rising = self.add_tail(
                    (&order, &order_field, lobe_j.as_ref()),
                    e_n,
                    q,
                    (forward_lobe, !done),
                );
                self.report.tail_rel = self.report.last_order_rel * tail;
            }
            let report = &mut self.report;
            report.estimated_remaining_rel = if by_tail {
                tail_error
            } else if let Some(change) = rising {
                // At the cap with the ratios' growth extrapolated: what that added is what
                // the extrapolation may still get wrong.
                report.last_order_rel * change
            } else if done {
                // Beyond the tail, the error is that of the geometric model: one more order.
                report.last_order_rel * q
            } else if q < 1.0 && q > 0.0 {
                report.last_order_rel * q / (1.0 - q)
            } else {
                f64::INFINITY
            };
            self.done = true;
            return;
        }
        self.lane_history.push(lane_sums(&order));
        self.e_prev2 = Some(std::mem::replace(&mut self.e_prev1, e_n));
        self.prev = Some((order_field, order_lobe));
    }

    fn into_orders(self) -> Orders {
        let shell = self.total_irradiance.shell;
        let mut total_irradiance = self.total_irradiance;
        total_irradiance.table = total_irradiance.table.into_log();
        Orders {
            multiple: Some(super::coords::into_log_table(&shell, self.multiple)),
            lobe_density: self.lobe_density,
            irradiance: total_irradiance,
            report: self.report,
        }
    }
}
