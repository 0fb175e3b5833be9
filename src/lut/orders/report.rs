//! What the order loop says of how it ended, per channel group and merged for a set.

use serde::Serialize;

/// [`OrderReport::method`] of the order loop.
pub const ORDER_LOOP: &str = "order loop";

/// [`OrderReport::method`] of an order loop that handed a slow series' remaining orders to
/// GMRES (`lut::orders`, its `krylov` module).
pub const ORDER_LOOP_GMRES: &str = "order loop, then GMRES";

/// How the order loop ended.
#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct OrderReport {
    /// Scattering orders computed one by one (1 = single scattering only); the orders after
    /// them are the tail (`tail_rel`).
    pub orders_computed: u32,
    /// How the orders were summed: `"order loop"` (order by order on the coarse grid, a
    /// geometric tail added), `"order loop, then GMRES"` (the orders after the first few of
    /// a slow series summed at once as the solution of a linear system) or
    /// `"moments and transfer series"` (the scene plan of a thin
    /// sky: order 2 from the moments of order 1, orders ≥ 3 as one transfer series; see
    /// `lut::transfer`).
    pub method: &'static str,
    /// Whether the last order was below the tolerance.
    pub converged: bool,
    /// Relative size of the last order computed, δ_n.
    pub last_order_rel: f64,
    /// Ratio of the last two orders, q (0 when fewer than three orders ran).
    pub ratio: f64,
    /// Relative size of the geometric tail added after the last order, or of GMRES's
    /// remainder (0 if none).
    pub tail_rel: f64,
    /// Estimated relative error left in the multiple-scattering sum.
    pub estimated_remaining_rel: f64,
    /// L1 norm of each order over the coarse grid, order 1 first (summed over channel groups).
    pub order_norms: Vec<f64>,
    /// The later orders' smaller sizes, when some order took them (`lut::orders::LIGHT_FROM`);
    /// the plan says so.
    #[serde(skip)]
    pub light_orders: Option<LightOrders>,
}

/// The sizes a later order of a thin sky is integrated with (`lut::orders::light_sizes`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightOrders {
    pub from: u32,
    /// Segments per ray of the scattering integral.
    pub steps: usize,
    /// View texels of the density's grid (the order grid's others).
    pub density_view_texels: usize,
}

impl OrderReport {
    /// One report for several channel groups: the worst of each figure.
    pub fn merge(reports: &[OrderReport]) -> OrderReport {
        let mut m = OrderReport {
            converged: true,
            ..Default::default()
        };
        for r in reports {
            m.method = r.method;
            m.orders_computed = m.orders_computed.max(r.orders_computed);
            m.converged &= r.converged;
            m.last_order_rel = m.last_order_rel.max(r.last_order_rel);
            m.ratio = m.ratio.max(r.ratio);
            m.tail_rel = m.tail_rel.max(r.tail_rel);
            m.estimated_remaining_rel = m.estimated_remaining_rel.max(r.estimated_remaining_rel);
            m.light_orders = m.light_orders.or(r.light_orders);
            if m.order_norms.len() < r.order_norms.len() {
                m.order_norms.resize(r.order_norms.len(), 0.0);
            }
            for (a, b) in m.order_norms.iter_mut().zip(&r.order_norms) {
                *a += b;
            }
        }
        m
    }
}
