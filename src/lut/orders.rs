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
//! With the tail added the loop may also stop before `δ_n` itself is below the tolerance:
//! what the tail gets wrong is the change of the ratio, so when
//! `δ_n · |q_n − q_{n−1}| / (1 − q_n)² < tolerance / 4` (the tail's error if the next ratio
//! moves as much as the last one did) the remaining orders are already accounted for. A clear
//! sky stops after 5 orders instead of 7, changing no radiance by more than the tolerance.

use super::coords::{cell_mu, cell_nu, cell_r, mu_s_cells};
use super::medium::{GroupCoefficients, Media};
use super::multiple::{
    Directions, Field, GroundIrradiance, IrradianceTable, Opacity, OrderContext, density,
    irradiance, per_opacity, scattering,
};
use super::options::{DEFAULT_MAX_ORDERS, LutOptions};
use super::quality::QualitySpec;
use super::single;
use super::table::{Grid4, Table4};
use super::transmittance::{ColumnTable, SunTransmittance};
use super::{lobe, sunframe};
use crate::geometry::param::Shell;
use glam::Vec4;
use serde::Serialize;

/// [`OrderReport::method`] of the order loop.
pub const ORDER_LOOP: &str = "order loop";

/// How the order loop ended.
#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct OrderReport {
    /// Scattering orders computed one by one (1 = single scattering only); the orders after
    /// them are the tail (`tail_rel`).
    pub orders_computed: u32,
    /// How the orders were summed: `"order loop"` (order by order on the coarse grid, a
    /// geometric tail added) or `"moments and transfer series"` (the scene plan of a thin
    /// sky: order 2 from the moments of order 1, orders ≥ 3 as one transfer series; see
    /// `lut::transfer`).
    pub method: &'static str,
    /// Whether the last order was below the tolerance.
    pub converged: bool,
    /// Relative size of the last order computed, δ_n.
    pub last_order_rel: f64,
    /// Ratio of the last two orders, q (0 when fewer than three orders ran).
    pub ratio: f64,
    /// Relative size of the geometric tail added after the last order (0 if none).
    pub tail_rel: f64,
    /// Estimated relative error left in the multiple-scattering sum.
    pub estimated_remaining_rel: f64,
    /// L1 norm of each order over the coarse grid, order 1 first (summed over channel groups).
    pub order_norms: Vec<f64>,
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

/// What the order loop hands back for one channel group.
pub struct Orders {
    pub multiple: Option<Table4>,
    /// `Σ_{n≥2} J_lobe^(n)` on the lobe's sun-centred grid, when the plan keeps one.
    pub lobe_density: Option<Table4>,
    pub irradiance: IrradianceTable,
    pub report: OrderReport,
}

/// L1 norm over the coarse grid's cells of a radiance field `l(r, μ, ground, μs, ν)`: the
/// order-1 term of the convergence measure (and the lobe's share of the others).
fn field_norm(
    shell: &Shell,
    grid: &Grid4,
    l: &(dyn Fn(f64, f64, bool, f64, f64) -> glam::Vec4 + Sync),
) -> f64 {
    let mut sum = 0.0;
    let mu_s_cells = mu_s_cells(shell, grid);
    for ir in 0..grid.r {
        let r = cell_r(shell, grid, ir);
        for imu in 0..grid.mu {
            let (mu, ground) = cell_mu(shell, grid, r, imu);
            for &mu_s in &mu_s_cells {
                for inu in 0..grid.nu {
                    let nu = cell_nu(grid, inu, mu, mu_s);
                    let v = l(r, mu, ground, mu_s, nu);
                    sum += (v.x + v.y + v.z + v.w) as f64;
                }
            }
        }
    }
    sum
}

/// Per-channel sums of a table (the lanes of [`Table4::sum`]).
/// Largest per-texel ratio the tail trusts: `q / (1 − q)` = 9 at most.
const TEXEL_Q_MAX: f32 = 0.9;

/// The geometric tail `q / (1 − q)` of one texel from its last two orders, per lane, never
/// from less than the lane's ratio `lane_q` (alone where the previous order is next to nothing).
fn texel_tail(cur: Vec4, prev: Vec4, lane_q: Vec4) -> Vec4 {
    // A lane with no tail of its own (its series not geometric) gets none per texel either.
    let ok = prev.cmpgt(Vec4::splat(1e-30)) & cur.cmpge(Vec4::ZERO) & lane_q.cmpgt(Vec4::ZERO);
    let texel_q = (cur / prev.max(Vec4::splat(1e-30))).min(Vec4::splat(TEXEL_Q_MAX));
    // Never less than the lane's: where a texel converges faster than the sum (by day, near
    // the sun) the lane's tail is what served before, and thick skies' lanes run above the cap.
    let q = Vec4::select(ok, texel_q.max(lane_q), lane_q);
    q / (Vec4::ONE - q)
}

fn lane_sums(t: &Table4) -> [f64; 4] {
    let mut s = [0.0f64; 4];
    for v in &t.data {
        for (a, b) in s.iter_mut().zip(v.to_array()) {
            *a += b as f64;
        }
    }
    s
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

/// The order loop for one channel group `g` with transmittance to the sun `sun`; `ss` is the
/// order-1 field (full-resolution single scattering, or a scene's coarse one).
pub fn compute(
    inputs: &OrderInputs,
    g: &GroupCoefficients,
    sun: &SunTransmittance,
    ss: &single::SingleScattering,
) -> Orders {
    let OrderInputs {
        shell,
        media,
        columns,
        options,
        spec,
    } = *inputs;
    let cap = options.max_orders.unwrap_or(DEFAULT_MAX_ORDERS).max(1);
    let extrapolate = options.max_orders.is_none();
    let (irr_r, irr_mu_s) = spec.irradiance;
    let mut total_irradiance =
        IrradianceTable::zeros(*shell, irr_r, irr_mu_s, spec.irradiance_mu_s_range);
    let no_scattering = media.rayleigh.is_none() && media.mie.is_none();
    if cap == 1 || no_scattering {
        return Orders {
            multiple: None,
            lobe_density: None,
            irradiance: total_irradiance,
            report: OrderReport {
                orders_computed: if no_scattering { 0 } else { 1 },
                method: ORDER_LOOP,
                converged: true,
                ..Default::default()
            },
        };
    }
    let directions = Directions::new(spec.directions.0, spec.directions.1);
    let hemisphere = Directions::hemisphere(spec.hemisphere.0, spec.hemisphere.1);
    let forward_lobe = lobe::strength(shell, media, g, columns) > lobe::LOBE_MIN;
    let grid = spec.multiple_grid(forward_lobe);
    let ctx = OrderContext {
        hemisphere: &hemisphere,
        shell,
        media,
        group: g,
        columns,
        grid,
        steps: spec.multiple_steps,
        directions: &directions,
        lobe: forward_lobe.then(|| lobe::grid(grid, spec.lobe)),
    };
    // A hazy sky (one with a forward-lobe grid) reads its orders as they are: per unit
    // opacity, its horizon seen from 10 m came out 3–4 % higher than the reference
    // (docs/accuracy.md, "Energy").
    let opacity = (!forward_lobe).then_some(Opacity {
        shell,
        media,
        group: g,
        columns,
    });
    // Order 1, the input of the order-2 density and of E^(1).
    let field1 = Field::Single {
        rayleigh: ss.rayleigh.as_ref(),
        mie: ss.mie.as_ref(),
        g: media.mie_g,
    };
    let mut total_norm = field_norm(shell, &grid, &|r, mu, ground, mu_s, nu| {
        field1.radiance(shell, r, mu, ground, mu_s, nu)
    });
    let mut e_prev1 = irradiance(&ctx, &field1, &total_irradiance); // E^(1)
    let mut e_prev2: Option<IrradianceTable> = None; // E^(n−2); None = the direct sun
    let mut prev: Option<(Table4, Option<Table4>)> = None; // L^(n−1) for n ≥ 3
    let mut multiple = Table4::zeros(grid);
    let mut lobe_density = ctx.lobe.map(Table4::zeros);
    let mut report = OrderReport {
        method: ORDER_LOOP,
        order_norms: vec![total_norm],
        ..Default::default()
    };
    let mut prev_norm = 0.0;
    let mut prev_ratio = 0.0;
    let mut prev_lanes = [0.0f64; 4];
    for n in 2..=cap {
        let ground = match &e_prev2 {
            None => GroundIrradiance::Direct(sun, g.solar_irradiance),
            Some(e) => GroundIrradiance::Table(e),
        };
        let field = match &prev {
            None => Field::Single {
                rayleigh: ss.rayleigh.as_ref(),
                mie: ss.mie.as_ref(),
                g: media.mie_g,
            },
            Some((smooth, lobe)) => Field::Order {
                smooth,
                lobe: lobe.as_ref(),
                opacity,
            },
        };
        let j = density(&ctx, &field, &ground);
        let order = scattering(&ctx, &j.smooth);
        let order_lobe = j
            .lobe
            .as_ref()
            .map(|jl| lobe::scattering(shell, media, g, jl.grid, spec.multiple_steps, jl));
        // L^(n) exists, so the ground light of order n−1 it implies is counted too.
        total_irradiance.table.add_assign(&e_prev1.table);
        multiple.add_assign(&order);
        if let (Some(sum), Some(jl)) = (&mut lobe_density, &j.lobe) {
            sum.add_assign(jl);
        }
        // The lobe's radiance counted on the Bruneton cells, as order 1 is.
        let norm = order.sum()
            + order_lobe.as_ref().map_or(0.0, |t| {
                field_norm(shell, &grid, &|r, mu, ground, mu_s, nu| {
                    sunframe::sample_radiance(t, shell, r, mu, ground, mu_s, nu)
                })
            });
        total_norm += norm;
        report.order_norms.push(norm);
        report.orders_computed = n;
        report.last_order_rel = if total_norm > 0.0 {
            norm / total_norm
        } else {
            0.0
        };
        report.ratio = if n >= 3 && prev_norm > 0.0 {
            norm / prev_norm
        } else {
            0.0
        };
        prev_norm = norm;
        let q = report.ratio;
        let tail_error = if extrapolate && n >= 4 && q > 0.0 && q < 0.9 {
            report.last_order_rel * (q - prev_ratio).abs() / ((1.0 - q) * (1.0 - q))
        } else {
            f64::INFINITY
        };
        prev_ratio = q;
        // The next order and the ground read L^(n) per unit opacity ([`Opacity`]).
        let order_field = opacity.as_ref().map(|o| per_opacity(o, &order));
        let e_n = irradiance(
            &ctx,
            &Field::Order {
                smooth: order_field.as_ref().unwrap_or(&order),
                lobe: order_lobe.as_ref(),
                opacity,
            },
            &total_irradiance,
        );
        // A quarter of the tolerance: the ratio still grows from order to order (Earth:
        // 0.27, 0.30, 0.32, 0.33 …), so a tail from q_n falls a little short.
        let by_tail = tail_error < 0.25 * options.tolerance;
        let done = report.last_order_rel < options.tolerance || norm == 0.0 || by_tail;
        if done || n == cap {
            report.converged = done;
            let tail = if q > 0.0 && q < 0.999 {
                q / (1.0 - q)
            } else {
                0.0
            };
            if extrapolate && tail > 0.0 {
                // Each channel's own ratio: in a thick sky they differ (Rayleigh ×30 on a
                // near plane-parallel planet: the blue's ratio is closer to 1 than the
                // summed one, and one shared tail left it far short and the green over).
                let lanes = lane_sums(&order);
                let lane_tail = Vec4::from_array(std::array::from_fn(|c| {
                    let q = if prev_lanes[c] > 0.0 {
                        lanes[c] / prev_lanes[c]
                    } else {
                        q
                    };
                    if q > 0.0 && q < 0.999 {
                        (q / (1.0 - q)) as f32
                    } else {
                        0.0
                    }
                }));
                // Per texel where the last two orders are both there: the grid's sum is mostly
                // daylight, and twilight texels and a haze's horizon converge more slowly
                // than it says (their own ratio is larger); the lane's tail elsewhere.
                let lane_q = lane_tail / (Vec4::ONE + lane_tail);
                let cur = order_field.as_ref().unwrap_or(&order);
                let mut t = order.clone();
                // Not with a forward-lobe grid: there the lobe's light feeds the smooth grid
                // order by order, so a texel's ratio does not measure the series (a haze's
                // ground views came out 6 % high by day and 70 % in twilight).
                match &prev {
                    Some((p, _)) if p.data.len() == t.data.len() && !forward_lobe => {
                        for ((v, c), pv) in t.data.iter_mut().zip(&cur.data).zip(&p.data) {
                            *v *= texel_tail(*c, *pv, lane_q);
                        }
                    }
                    _ => t.data.iter_mut().for_each(|v| *v *= lane_tail),
                }
                multiple.add_assign(&t);
                if let (Some(sum), Some(jl)) = (&mut lobe_density, &j.lobe) {
                    let mut t = jl.clone();
                    t.data.iter_mut().for_each(|v| *v *= lane_tail);
                    sum.add_assign(&t);
                }
                // The ground has seen E^(1..n−1); its remainder is E^(n) · (1 + q/(1−q)).
                let mut e_tail = e_n.clone();
                for v in &mut e_tail.table.data {
                    *v *= Vec4::ONE + lane_tail;
                }
                total_irradiance.table.add_assign(&e_tail.table);
                report.tail_rel = report.last_order_rel * tail;
            }
            report.estimated_remaining_rel = if by_tail {
                tail_error
            } else if done {
                // Beyond the tail, the error is that of the geometric model: one more order.
                report.last_order_rel * q
            } else if q < 1.0 && q > 0.0 {
                report.last_order_rel * q / (1.0 - q)
            } else {
                f64::INFINITY
            };
            break;
        }
        prev_lanes = lane_sums(&order);
        e_prev2 = Some(e_prev1);
        e_prev1 = e_n;
        prev = Some((order_field.unwrap_or(order), order_lobe));
    }
    total_irradiance.table = total_irradiance.table.into_log();
    Orders {
        multiple: Some(super::coords::into_log_table(shell, multiple)),
        lobe_density,
        irradiance: total_irradiance,
        report,
    }
}
