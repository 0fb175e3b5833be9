//! The geometric tail of the order loop: the orders after the last one computed, as
//! `L^(n) q / (1 − q)` with each channel's own ratio q and, where the last two orders are both
//! there, each texel's ([`super`] says why).

use super::GroupLoop;
use crate::lut::multiple::IrradianceTable;
use crate::lut::table::Table4;
use glam::Vec4;

/// Largest per-texel ratio the tail trusts: `q / (1 − q)` = 9 at most.
const TEXEL_Q_MAX: f32 = 0.9;

/// What the tail after order n may get wrong, relative to the orders summed, from the order's
/// relative size `last_order_rel` (δ_n), its ratio `q` to the order before and the ratio's
/// last two steps `(step, prev_step)`: the tail is wrong by as much as the ratio still moves,
/// `δ_n · |q_n − q_{n−1}| / (1 − q_n)²` if the next ratio moves as the last one did. The loop
/// stops once this is a quarter of the tolerance: a clear sky after 5 orders instead of 7,
/// no radiance changed by more than the tolerance. With a forward-lobe grid the ratio is not
/// monotonic (the lobe's light feeds the smooth grid order by order, and the ratio rises to
/// a top and falls; docs/accuracy.md, "Thick hazes at `balanced`") and at its top one step is
/// next to nothing, so there the larger of the last two steps stands for the next. Infinite
/// (no stop) outside `0 < q < 0.9`.
pub(super) fn tail_error(
    last_order_rel: f64,
    q: f64,
    (step, prev_step): (f64, f64),
    forward_lobe: bool,
) -> f64 {
    if !(q > 0.0 && q < 0.9) {
        return f64::INFINITY;
    }
    let step_ahead = if forward_lobe {
        step.max(prev_step)
    } else {
        step
    };
    last_order_rel * step_ahead / ((1.0 - q) * (1.0 - q))
}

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
    /// `at_cap`: the loop stopped at the order cap, not converged; there each channel's tail
    /// follows its ratios' growth where they still grow ([`rising_tail`]), and the largest
    /// change that made to a channel's tail (in units of its last order) is returned.
    pub(super) fn add_tail(
        &mut self,
        (order, order_field, lobe_j): (&Table4, &Table4, Option<&Table4>),
        e_n: IrradianceTable,
        q: f64,
        (forward_lobe, at_cap): (bool, bool),
    ) -> Option<f64> {
        // Each channel's own ratio: in a thick sky they differ (Rayleigh ×30 on a
        // near plane-parallel planet: the blue's ratio is closer to 1 than the
        // summed one, and one shared tail left it far short and the green over).
        let lanes = lane_sums(order);
        let prev_lanes = self.lane_history.last().copied().unwrap_or([0.0; 4]);
        let mut rising: Option<f64> = None;
        let lane_tail = Vec4::from_array(std::array::from_fn(|c| {
            let q = if prev_lanes[c] > 0.0 {
                lanes[c] / prev_lanes[c]
            } else {
                q
            };
            if !(q > 0.0 && q < 0.999) {
                return 0.0;
            }
            let geometric = q / (1.0 - q);
            if !at_cap {
                return geometric as f32;
            }
            let sums: Vec<f64> = self
                .lane_history
                .iter()
                .map(|s| s[c])
                .chain([lanes[c]])
                .collect();
            match rising_tail(&sums) {
                Some(t) if t > geometric => {
                    let change = (t - geometric) * lanes[c] / lanes.iter().sum::<f64>().max(1e-300);
                    rising = Some(rising.map_or(change, |r: f64| r.max(change)));
                    t as f32
                }
                _ => geometric as f32,
            }
        }));
        // Per texel where the last two orders are both there: the grid's sum is mostly
        // daylight, and twilight texels and a haze's horizon converge more slowly
        // than it says (their own ratio is larger); the lane's tail elsewhere.
        let lane_q = lane_tail / (Vec4::ONE + lane_tail);
        let mut t = order.clone();
        // Not with a forward-lobe grid: there the lobe's light feeds the smooth grid
        // order by order, so a texel's ratio does not measure the series (a haze's
        // ground views came out 6 % high by day and 70 % in twilight).
        match &self.prev {
            Some((p, _)) if p.data.len() == t.data.len() && !forward_lobe => {
                for ((v, c), pv) in t.data.iter_mut().zip(&order_field.data).zip(&p.data) {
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
        rising
    }
}

/// The tail `Σ_{j≥1} Π_{i≤j} q_{N+i}` after the last of the order sums `sums` (one channel,
/// orders 2 … N), for a series whose ratio still grows toward its limit: the ratios' steps
/// shrinking by a constant factor ρ (Aitken's Δ² on the last three ratios) put the next ones
/// at `q_{N+i} = q∞ − (q∞ − q_N) ρ^i`. `None` where the last ratios do not grow so. A thick
/// sky stopped at the cap still has its ratio growing (Rayleigh ×30, white ground: 0.94 →
/// 0.96 over the last orders), and the last ratio's geometric tail `q_N / (1 − q_N)` left its
/// blue 8 % short of the light that came in.
pub(super) fn rising_tail(sums: &[f64]) -> Option<f64> {
    let n = sums.len();
    if n < 4 || sums[n - 4..].iter().any(|s| s.is_nan() || *s <= 0.0) {
        return None;
    }
    let ratio = |k: usize| sums[k] / sums[k - 1];
    let (q0, q1, q2) = (ratio(n - 3), ratio(n - 2), ratio(n - 1));
    let (d1, d2) = (q1 - q0, q2 - q1);
    if d2 <= 0.0 || d1 <= d2 {
        return None;
    }
    let rho = d2 / d1;
    // The series must still converge: its limit ratio below 1 (and far enough from it that
    // the sum below ends).
    let q_inf = (q2 + d2 * rho / (1.0 - rho)).min(0.999);
    if q_inf <= q2 {
        return None;
    }
    let (mut tail, mut product, mut gap) = (0.0, 1.0, q_inf - q2);
    for _ in 0..200_000 {
        gap *= rho;
        product *= q_inf - gap;
        tail += product;
        if product < 1e-9 * tail {
            break;
        }
    }
    Some(tail)
}

#[cfg(test)]
mod tests {
    use super::{rising_tail, tail_error};

    /// At the top of a ratio that rises and falls (0.776, 0.778, 0.778), the last step alone
    /// says the tail is settled; with a forward-lobe grid the step before it still counts.
    #[test]
    fn a_ratio_at_its_top_does_not_settle_a_lobe_skys_tail() {
        let (rel, q, steps) = (0.02, 0.778, (0.0, 0.002));
        assert_eq!(tail_error(rel, q, steps, false), 0.0);
        let lobe = tail_error(rel, q, steps, true);
        assert!(
            (lobe - 0.02 * 0.002 / (0.222 * 0.222)).abs() < 1e-12,
            "{lobe}"
        );
        assert_eq!(tail_error(rel, 0.95, steps, true), f64::INFINITY);
    }

    /// Sums of a series whose ratio grows as `q∞ − c ρ^k`, and its exact tail after `n` terms.
    fn series(q_inf: f64, c: f64, rho: f64, n: usize) -> (Vec<f64>, f64) {
        let mut s = vec![1.0];
        for k in 1..20_000 {
            let q = q_inf - c * rho.powi(k as i32);
            s.push(s[k - 1] * q);
        }
        let tail = s[n..].iter().sum::<f64>() / s[n - 1];
        (s[..n].to_vec(), tail)
    }

    #[test]
    fn a_ratio_that_still_grows_is_followed_to_its_limit() {
        let (sums, exact) = series(0.97, 0.2, 0.9, 20);
        let t = rising_tail(&sums).expect("growing ratios");
        let last = sums[19] / sums[18];
        let geometric = last / (1.0 - last);
        assert!((t / exact - 1.0).abs() < 1e-6, "{t} against {exact}");
        assert!(geometric < 0.9 * exact, "the last ratio alone falls short");
    }

    #[test]
    fn a_geometric_series_keeps_its_own_tail() {
        let sums: Vec<f64> = (0..10).map(|k| 0.5f64.powi(k)).collect();
        assert_eq!(rising_tail(&sums), None);
        assert_eq!(rising_tail(&sums[..3]), None);
    }
}
