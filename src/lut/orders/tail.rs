//! The geometric tail of the order loop: the orders after the last one computed, as
//! `L^(n) q / (1 − q)` with each channel's own ratio q and, where the last two orders are both
//! there, each texel's ([`super`] says why).

use super::GroupLoop;
use crate::lut::multiple::IrradianceTable;
use crate::lut::table::Table4;
use glam::Vec4;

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

/// Per-channel sums of a table (the lanes of [`Table4::sum`]).
pub(super) fn lane_sums(t: &Table4) -> [f64; 4] {
    let mut s = [0.0f64; 4];
    for v in &t.data {
        for (a, b) in s.iter_mut().zip(v.to_array()) {
            *a += b as f64;
        }
    }
    s
}

impl GroupLoop<'_> {
    /// Adds the tail after the last order `order` (`order_field` as the next order would read
    /// it, `lobe_j` its lobe density), its ground irradiance `e_n` and the summed ratio `q`.
    pub(super) fn add_tail(
        &mut self,
        (order, order_field, lobe_j): (&Table4, Option<&Table4>, Option<&Table4>),
        e_n: IrradianceTable,
        q: f64,
        forward_lobe: bool,
    ) {
        // Each channel's own ratio: in a thick sky they differ (Rayleigh ×30 on a
        // near plane-parallel planet: the blue's ratio is closer to 1 than the
        // summed one, and one shared tail left it far short and the green over).
        let lanes = lane_sums(order);
        let prev_lanes = self.prev_lanes;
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
        let cur = order_field.unwrap_or(order);
        let mut t = order.clone();
        // Not with a forward-lobe grid: there the lobe's light feeds the smooth grid
        // order by order, so a texel's ratio does not measure the series (a haze's
        // ground views came out 6 % high by day and 70 % in twilight).
        match &self.prev {
            Some((p, _)) if p.data.len() == t.data.len() && !forward_lobe => {
                for ((v, c), pv) in t.data.iter_mut().zip(&cur.data).zip(&p.data) {
                    *v *= texel_tail(*c, *pv, lane_q);
                }
            }
            _ => t.data.iter_mut().for_each(|v| *v *= lane_tail),
        }
        self.multiple.add_assign(&t);
        if let (Some(sum), Some(jl)) = (&mut self.lobe_density, lobe_j) {
            let mut t = jl.clone();
            t.data.iter_mut().for_each(|v| *v *= lane_tail);
            sum.add_assign(&t);
        }
        // The ground has seen E^(1..n−1); its remainder is E^(n) · (1 + q/(1−q)).
        let mut e_tail = e_n;
        for v in &mut e_tail.table.data {
            *v *= Vec4::ONE + lane_tail;
        }
        self.total_irradiance.table.add_assign(&e_tail.table);
    }
}
