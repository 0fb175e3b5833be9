//! The orders after the hand-over: when the order loop finds a series too slow for its cap,
//! the orders still to come are solved for at once by GMRES ([`super::krylov`]), each of its
//! iterations one application of the order map shared by the channel groups.

use super::krylov;
use super::tail::lane_sums;
use super::{GroupLoop, ORDER_LOOP_GMRES, Rules};
use crate::lut::lobe;
use crate::lut::medium::GroupCoefficients;
use crate::lut::multiple::{
    Field, GatherParts, GroundIrradiance, GroupOrder, IrradianceTable, Opacity, OrderContext,
    density, irradiance, per_opacity, scattering,
};
use crate::lut::table::Table4;

/// Ratio of orders from which the loop may hand a series over to [`super::krylov`]: below it the
/// geometric tail is trusted ([`GroupLoop::account`]'s `tail_error`) and the loop runs on.
pub(super) const SLOW_RATIO: f64 = 0.9;

/// Whether a series at order n, of ratio q and relative order size δ_n, would still be
/// above the tolerance at the cap if it went on geometrically: then the orders left are
/// summed at once ([`super::krylov`]). Only once the ratio is measured on two orders (n ≥ 4).
pub(super) fn too_slow_for_the_cap(n: u32, q: f64, last_order_rel: f64, rules: Rules) -> bool {
    if !rules.extrapolate || n < 4 || n >= rules.cap || q < SLOW_RATIO {
        return false;
    }
    if q >= 1.0 || last_order_rel <= 0.0 {
        return q >= 1.0;
    }
    // δ_n q^k < tolerance after k = ln(tolerance / δ_n) / ln q more orders.
    let k = (rules.tolerance / last_order_rel).ln() / q.ln();
    n as f64 + k > rules.cap as f64
}

/// GMRES stops when its residual fell by less than a factor [`STALL_FACTOR`] over this many
/// iterations. A residual may rest on a plateau for a dozen iterations and then fall again
/// (Earth ×100's blue; docs/accuracy.md, "Energy in thick skies seen from above"), so the
/// window is wide; a map with no sum (Earth ×300) pays for it before it says so.
const STALL_WINDOW: usize = 12;
const STALL_FACTOR: f64 = 0.8;

/// One application of the order map to each group's vector ([`super::krylov`]): what the next
/// order makes of it, and the forward lobe's density on the way.
fn apply_order(
    ctx: &OrderContext,
    items: &[(&GroupCoefficients, Opacity, &krylov::Vector)],
    zeros: &IrradianceTable,
) -> Vec<(krylov::Vector, Option<Table4>)> {
    let read: Vec<Table4> = items
        .iter()
        .map(|(_, o, x)| per_opacity(o, ctx.rays, &x.l))
        .collect();
    let field = |k: usize| {
        let (_, opacity, x) = items[k];
        Field::Order {
            smooth: &read[k],
            lobe: x.lobe.as_ref(),
            opacity,
        }
    };
    let parts: Vec<GroupOrder> = (0..items.len())
        .map(|k| GroupOrder {
            group: items[k].0,
            field: field(k),
            ground: GroundIrradiance::Table(&items[k].2.e),
        })
        .collect();
    let densities = density(ctx, &parts);
    drop(parts);
    let orders = scattering(
        ctx,
        &items
            .iter()
            .zip(&densities)
            .map(|((g, _, _), j)| (*g, &j.smooth))
            .collect::<Vec<_>>(),
        &mut GatherParts::default(),
    );
    let fields: Vec<Field> = (0..items.len()).map(field).collect();
    let e = irradiance(ctx, &fields.iter().collect::<Vec<_>>(), zeros);
    let parts: Vec<lobe::GroupLobe> = items
        .iter()
        .zip(&densities)
        .filter_map(|((g, o, _), j)| j.lobe.as_ref().map(|jl| (*g, jl, o)))
        .collect();
    let mut lobes = lobe::of_order(ctx, &parts).into_iter();
    items
        .iter()
        .zip(densities)
        .zip(orders.into_iter().zip(e))
        .map(|((_, j), (l, e))| {
            let lobe = j.lobe.as_ref().and_then(|_| lobes.next());
            (krylov::Vector { l, lobe, e }, j.lobe)
        })
        .collect()
}

/// The orders after the hand-over of every group that handed its series over, summed by
/// GMRES ([`super::krylov`]); the groups share each application of the order map and each stops on
/// its own estimate of the error left: per channel, the residual's share of its last order
/// over `1 − ρ` (ρ the series' limit ratio, as the Krylov space sees it), against the
/// multiple scattering summed so far.
pub(super) fn solve(
    ctx: &OrderContext,
    rules: Rules,
    state: &mut [GroupLoop],
    zeros: &IrradianceTable,
) {
    struct Solve {
        group: usize,
        gmres: krylov::Gmres,
        /// Per channel, the last order's sum over the grid against the orders' sum so far.
        last_share: [f64; 4],
        error: f64,
        /// Per iteration, the largest relative residual of the channels not yet within the
        /// tolerance.
        residuals: Vec<f64>,
    }
    let mut solves: Vec<Solve> = Vec::new();
    for (k, st) in state.iter_mut().enumerate() {
        let Some(b) = st.handed_over.take() else {
            continue;
        };
        let (last, sum) = (lane_sums(&b.l), lane_sums(&st.multiple));
        solves.push(Solve {
            group: k,
            last_share: std::array::from_fn(|c| if sum[c] > 0.0 { last[c] / sum[c] } else { 0.0 }),
            gmres: krylov::Gmres::new(b),
            error: f64::INFINITY,
            residuals: Vec::new(),
        });
    }
    let mut active: Vec<usize> = (0..solves.len()).collect();
    let vector_bytes = solves.iter().map(|s| s.gmres.next().bytes()).sum();
    for _ in 0..krylov::iterations_for(vector_bytes) {
        if active.is_empty() {
            break;
        }
        let out = {
            let items: Vec<_> = active
                .iter()
                .map(|&i| {
                    let st = &state[solves[i].group];
                    (st.input.coefficients, st.opacity, solves[i].gmres.next())
                })
                .collect();
            apply_order(ctx, &items, zeros)
        };
        for (&i, (w, lobe_j)) in active.iter().zip(out) {
            let s = &mut solves[i];
            s.gmres.step(w, lobe_j);
            let (res, rho) = (s.gmres.relative_residual(), s.gmres.spectral_radius());
            let errors: [f64; 4] = std::array::from_fn(|c| {
                res[c] * s.last_share[c] / (1.0 - rho[c].min(0.999)).max(1e-3)
            });
            s.error = errors.into_iter().fold(0.0, f64::max);
            s.residuals.push(
                (0..4)
                    .filter(|&c| errors[c] >= 0.25 * rules.tolerance)
                    .map(|c| res[c])
                    .fold(0.0, f64::max),
            );
            if std::env::var("SKYSERVE_DEBUG_GMRES").is_ok() {
                eprintln!(
                    "gmres {} it {} res {:?} rho {:?} err {:.3e}",
                    s.group,
                    s.gmres.iterations(),
                    res,
                    rho,
                    s.error
                );
            }
        }
        // On until within the tolerance, unless the residual has stalled: a discretised
        // order map whose gain reaches 1 (Earth ×300, its blue) has no sum to find.
        active.retain(|&i| {
            let s = &solves[i];
            let n = s.residuals.len();
            let stalled = n > STALL_WINDOW
                && s.residuals[n - 1] > STALL_FACTOR * s.residuals[n - 1 - STALL_WINDOW];
            s.error >= 0.25 * rules.tolerance && !stalled
        });
    }
    for s in solves {
        let st = &mut state[s.group];
        let (rest, lobe_rest) = s.gmres.remainder();
        st.multiple.add_assign(&rest.l);
        st.total_irradiance.table.add_assign(&rest.e.table);
        if let (Some(sum), Some(t)) = (&mut st.lobe_density, &lobe_rest) {
            sum.add_assign(t);
        }
        let report = &mut st.report;
        let added = lane_sums(&rest.l).iter().sum::<f64>();
        report.tail_rel = if st.total_norm > 0.0 {
            added / st.total_norm
        } else {
            0.0
        };
        report.orders_computed += s.gmres.iterations() as u32;
        report.method = ORDER_LOOP_GMRES;
        report.converged = s.error < 0.25 * rules.tolerance;
        report.estimated_remaining_rel = s.error;
    }
}
