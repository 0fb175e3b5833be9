//! One channel group's order loop: where it stands ([`GroupLoop`]), and what each order
//! adds to it, how it is measured and when the loop stops.

use super::tail::{self, lane_sums};
use super::{GroupInput, OrderReport, Orders, Rules, field_norms, krylov, remainder};
use crate::lut::multiple::{IrradianceTable, Opacity, OrderContext, per_opacity};
use crate::lut::sunframe;
use crate::lut::table::Table4;

/// Where one group's order loop stands.
pub(super) struct GroupLoop<'a> {
    pub(super) input: GroupInput<'a>,
    pub(super) opacity: Opacity<'a>,
    pub(super) total_irradiance: IrradianceTable,
    /// E^(n−1).
    pub(super) e_prev1: IrradianceTable,
    /// E^(n−2); `None` = the direct sun.
    pub(super) e_prev2: Option<IrradianceTable>,
    /// L^(n−1) for n ≥ 3 (per unit opacity where the loop reads it so), and its lobe.
    pub(super) prev: Option<(Table4, Option<Table4>)>,
    pub(super) multiple: Table4,
    pub(super) lobe_density: Option<Table4>,
    pub(super) report: OrderReport,
    pub(super) total_norm: f64,
    pub(super) prev_norm: f64,
    pub(super) prev_ratio: f64,
    /// `|q_{n−1} − q_{n−2}|`, the ratio's previous step.
    pub(super) prev_step: f64,
    /// The per-channel sums of orders 2 … n−1 ([`tail::lane_sums`]).
    pub(super) lane_history: Vec<[f64; 4]>,
    pub(super) done: bool,
    /// `X_N`, when the loop handed the rest of a slow series to [`krylov`] after order N.
    pub(super) handed_over: Option<krylov::Vector>,
}

/// What an order made for one group, between its integrals and its bookkeeping.
pub(super) struct OrderStep {
    pub(super) order: Table4,
    /// The lobe's density of this order, when the plan keeps one.
    pub(super) lobe_j: Option<Table4>,
    pub(super) order_lobe: Option<Table4>,
    /// `L^(n)` as the next order and the ground read it, per unit opacity.
    pub(super) order_field: Table4,
    pub(super) norm: f64,
    pub(super) q: f64,
    pub(super) tail_error: f64,
}

impl GroupLoop<'_> {
    /// Adds order n (its density `j`, its radiance `order` and its lobe's, `order_lobe`) to
    /// the sums and measures it.
    pub(super) fn account(
        &mut self,
        ctx: &OrderContext,
        n: u32,
        rules: Rules,
        j: crate::lut::multiple::Density,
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
    pub(super) fn finish_order(
        &mut self,
        n: u32,
        rules: Rules,
        st: OrderStep,
        e_n: IrradianceTable,
    ) {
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

    pub(super) fn into_orders(self) -> Orders {
        let shell = self.total_irradiance.shell;
        let mut total_irradiance = self.total_irradiance;
        total_irradiance.table = total_irradiance.table.into_log();
        Orders {
            multiple: Some(crate::lut::coords::into_log_table(&shell, self.multiple)),
            lobe_density: self.lobe_density,
            irradiance: total_irradiance,
            report: self.report,
        }
    }
}
