//! Deterministic quadrature: an adaptive Gauss–Kronrod integrator, and density columns
//! (optical depth) along rays through the atmosphere.
//!
//! The optical depth of channel c along a ray is `τ_c(s₀, s₁) = ∫ μe_c(h(s)) ds`
//! `= Σ_m βe_{m,c} ∫ d_m(h(s)) ds`. The density columns are integrated with 15-point
//! Gauss–Kronrod panels (error estimate |K15 − G7|), refined globally — the panel with the
//! largest error is bisected — until every column's error is below `tol` times its value.
//! The first panels start at the ray's closest point to the centre (where the density peaks)
//! and at altitudes `h_low + H·2^k` (k = −2 … 6) for each exponential scale height `H`, and
//! at the kinks of a tent profile, so that scale heights from 50 m to 100 km and rays of
//! thousands of kilometres are resolved from the start.

use super::medium::{Columns, Media, SLOTS};
use super::ray::{Line, Segment};
use crate::atmosphere::DensityProfile;

/// Kronrod nodes on [−1, 1] (positive half, descending; the last is the centre).
pub(crate) const XGK: [f64; 8] = [
    0.991_455_371_120_812_6,
    0.949_107_912_342_758_5,
    0.864_864_423_359_769_1,
    0.741_531_185_599_394_4,
    0.586_087_235_467_691_1,
    0.405_845_151_377_397_2,
    0.207_784_955_007_898_5,
    0.0,
];
/// Kronrod weights matching [`XGK`].
pub(crate) const WGK: [f64; 8] = [
    0.022_935_322_010_529_22,
    0.063_092_092_629_978_55,
    0.104_790_010_322_250_18,
    0.140_653_259_715_525_92,
    0.169_004_726_639_267_9,
    0.190_350_578_064_785_4,
    0.204_432_940_075_298_9,
    0.209_482_141_084_727_83,
];
/// Gauss weights of the 7-point rule on the nodes XGK[1], XGK[3], XGK[5] and the centre.
const WG: [f64; 4] = [
    0.129_484_966_168_869_7,
    0.279_705_391_489_276_7,
    0.381_830_050_505_118_9,
    0.417_959_183_673_469_4,
];

/// One Gauss–Kronrod 15 panel on [a, b] of a vector integrand with `val.len()` components:
/// `val = K15`, `err = |K15 − G7|`. `scratch` holds 2·n values.
pub(crate) fn gk15<F: FnMut(f64, &mut [f64])>(
    f: &mut F,
    a: f64,
    b: f64,
    val: &mut [f64],
    err: &mut [f64],
    scratch: &mut [f64],
) {
    let n = val.len();
    let (f1, f2) = scratch.split_at_mut(n);
    let c = 0.5 * (a + b);
    let h = 0.5 * (b - a);
    f(c, f1);
    for i in 0..n {
        val[i] = WGK[7] * f1[i];
        err[i] = WG[3] * f1[i];
    }
    for j in 0..7 {
        let x = h * XGK[j];
        f(c - x, f1);
        f(c + x, &mut f2[..n]);
        for i in 0..n {
            let s = f1[i] + f2[i];
            val[i] += WGK[j] * s;
            if j % 2 == 1 {
                err[i] += WG[j / 2] * s;
            }
        }
    }
    for i in 0..n {
        val[i] *= h;
        err[i] = (val[i] - err[i] * h).abs();
    }
}

/// Panels of an adaptive integration, sorted by their lower end.
#[derive(Clone, Debug, Default)]
pub(crate) struct Panels {
    pub n: usize,
    pub hi: Vec<f64>,
    /// `n` values per panel, flat.
    pub val: Vec<f64>,
}

impl Panels {
    /// The integral over all panels.
    pub(crate) fn total(&self) -> Vec<f64> {
        let mut t = vec![0.0; self.n];
        for p in self.val.chunks_exact(self.n.max(1)) {
            for (a, b) in t.iter_mut().zip(p) {
                *a += b;
            }
        }
        t
    }
}

/// Globally adaptive Gauss–Kronrod integration of an `n`-vector integrand over the panels
/// between consecutive `breaks` (sorted), until for every component
/// `Σ err ≤ rel · |Σ val| + abs`, or `max_panels` panels exist.
pub(crate) fn integrate<F: FnMut(f64, &mut [f64])>(
    mut f: F,
    breaks: &[f64],
    n: usize,
    rel: f64,
    abs: f64,
    max_panels: usize,
) -> Panels {
    let mut lo = Vec::new();
    let mut hi = Vec::new();
    let mut val = Vec::new();
    let mut err = Vec::new();
    let mut scratch = vec![0.0; 2 * n];
    let (mut v, mut e) = (vec![0.0; n], vec![0.0; n]);
    for w in breaks.windows(2) {
        if w[1] > w[0] {
            gk15(&mut f, w[0], w[1], &mut v, &mut e, &mut scratch);
            lo.push(w[0]);
            hi.push(w[1]);
            val.extend_from_slice(&v);
            err.extend_from_slice(&e);
        }
    }
    let mut tot = vec![0.0; n];
    let mut tot_err = vec![0.0; n];
    for p in 0..lo.len() {
        for i in 0..n {
            tot[i] += val[p * n + i];
            tot_err[i] += err[p * n + i];
        }
    }
    let (mut v2, mut e2) = (vec![0.0; n], vec![0.0; n]);
    while lo.len() < max_panels {
        let allowed: Vec<f64> = tot.iter().map(|t| rel * t.abs() + abs).collect();
        if (0..n).all(|i| tot_err[i] <= allowed[i]) {
            break;
        }
        // The panel with the largest error relative to what is allowed.
        let mut worst = 0;
        let mut worst_score = -1.0;
        for p in 0..lo.len() {
            let score = (0..n)
                .map(|i| err[p * n + i] / allowed[i].max(f64::MIN_POSITIVE))
                .fold(0.0f64, f64::max);
            if score > worst_score {
                worst_score = score;
                worst = p;
            }
        }
        if worst_score <= 0.0 {
            break;
        }
        let (a, b) = (lo[worst], hi[worst]);
        let mid = 0.5 * (a + b);
        let too_small = !(mid > a && mid < b) || (b - a) <= 1e-12 * (a.abs() + b.abs());
        if too_small {
            // Cannot be refined further in f64: take it as it is.
            for i in 0..n {
                tot_err[i] -= err[worst * n + i];
                err[worst * n + i] = 0.0;
            }
            continue;
        }
        gk15(&mut f, a, mid, &mut v, &mut e, &mut scratch);
        gk15(&mut f, mid, b, &mut v2, &mut e2, &mut scratch);
        for i in 0..n {
            let k = worst * n + i;
            tot[i] += v[i] + v2[i] - val[k];
            tot_err[i] += e[i] + e2[i] - err[k];
            val[k] = v[i];
            err[k] = e[i];
        }
        hi[worst] = mid;
        lo.push(mid);
        hi.push(b);
        val.extend_from_slice(&v2);
        err.extend_from_slice(&e2);
    }
    // Sort panels by their lower end.
    let mut order: Vec<usize> = (0..lo.len()).collect();
    order.sort_by(|&x, &y| lo[x].total_cmp(&lo[y]));
    Panels {
        n,
        hi: order.iter().map(|&p| hi[p]).collect(),
        val: order
            .iter()
            .flat_map(|&p| val[p * n..(p + 1) * n].iter().copied())
            .collect(),
    }
}

/// Altitude of the ground sphere's complement: `h(s) = r(s) − bottom`.
#[inline]
fn altitude(m: &Media, line: &Line, s: f64) -> f64 {
    line.radius(s) - m.bottom
}

/// Initial breakpoints for integrating densities over [s0, s1] along `line`.
pub(crate) fn breakpoints(m: &Media, line: &Line, s0: f64, s1: f64) -> Vec<f64> {
    let mut b = vec![s0, s1];
    let mut pieces = vec![(s0, s1)];
    if line.sp > s0 && line.sp < s1 {
        b.push(line.sp);
        pieces = vec![(s0, line.sp), (line.sp, s1)];
    }
    for (a, c) in pieces {
        let inward = c <= line.sp; // the radius decreases along this piece
        let (ha, hc) = (altitude(m, line, a), altitude(m, line, c));
        let (h_lo, h_hi) = (ha.min(hc), ha.max(hc));
        let mut targets = Vec::new();
        for p in m.profiles() {
            match *p {
                DensityProfile::Exponential { scale_height } => {
                    for k in -2..=6 {
                        targets.push(h_lo + scale_height * 2f64.powi(k));
                    }
                }
                DensityProfile::Tent { peak, half_width } => {
                    targets.extend([peak - half_width, peak, peak + half_width]);
                }
            }
        }
        for h in targets {
            if h > h_lo && h < h_hi {
                let d = line.half_chord(m.bottom + h);
                let s = if inward { line.sp - d } else { line.sp + d };
                if s > a && s < c {
                    b.push(s);
                }
            }
        }
    }
    b.sort_by(f64::total_cmp);
    let scale = s1.abs().max(s0.abs()).max(1.0);
    b.dedup_by(|x, y| (*x - *y).abs() <= 1e-12 * scale);
    b
}

/// Density columns of the three slots over [s0, s1] along `line`, as panels.
pub(crate) fn column_panels(m: &Media, line: &Line, s0: f64, s1: f64) -> Panels {
    let breaks = breakpoints(m, line, s0, s1);
    integrate(
        |s, out| out.copy_from_slice(&m.densities(altitude(m, line, s))),
        &breaks,
        SLOTS,
        m.tol,
        1e-9,
        400,
    )
}

/// `C_m = ∫_{s0}^{s1} d_m(h(s)) ds` for the three slots.
pub(crate) fn columns(m: &Media, line: &Line, s0: f64, s1: f64) -> Columns {
    if s1 <= s0 {
        return [0.0; SLOTS];
    }
    let t = column_panels(m, line, s0, s1).total();
    [t[0], t[1], t[2]]
}

/// One GK15 panel of the columns (for sub-intervals of an accepted panel).
fn columns_gk15(m: &Media, line: &Line, a: f64, b: f64) -> Columns {
    if b <= a {
        return [0.0; SLOTS];
    }
    let (mut v, mut e, mut s) = ([0.0; SLOTS], [0.0; SLOTS], [0.0; 2 * SLOTS]);
    gk15(
        &mut |x, out: &mut [f64]| out.copy_from_slice(&m.densities(altitude(m, line, x))),
        a,
        b,
        &mut v,
        &mut e,
        &mut s,
    );
    v
}

/// A ray segment with its cumulative density columns, for transmittance at any distance and
/// for sampling distances by inverting the optical depth.
#[derive(Clone, Debug)]
pub(crate) struct Track {
    pub line: Line,
    pub seg: Segment,
    /// Panel boundaries, ascending: `bounds[0] = s0`, last = s1.
    bounds: Vec<f64>,
    /// Columns from s0 to each boundary.
    cum: Vec<Columns>,
}

impl Track {
    pub(crate) fn new(m: &Media, line: Line, seg: Segment) -> Track {
        let mut bounds = vec![seg.s0];
        let mut cum = vec![[0.0; SLOTS]];
        if seg.s1 > seg.s0 {
            let p = column_panels(m, &line, seg.s0, seg.s1);
            let mut acc = [0.0; SLOTS];
            for (k, hi) in p.hi.iter().enumerate() {
                for (j, a) in acc.iter_mut().enumerate() {
                    *a += p.val[k * SLOTS + j];
                }
                bounds.push(*hi);
                cum.push(acc);
            }
        }
        Track {
            line,
            seg,
            bounds,
            cum,
        }
    }

    /// The panel boundaries, ascending from s0 to s1.
    pub(crate) fn bounds(&self) -> &[f64] {
        &self.bounds
    }

    /// Columns over the whole segment.
    pub(crate) fn total(&self) -> Columns {
        self.cum.last().copied().unwrap_or([0.0; SLOTS])
    }

    /// Panel index containing s (clamped).
    fn panel(&self, s: f64) -> usize {
        let k = self.bounds.partition_point(|&b| b <= s);
        k.saturating_sub(1).min(self.bounds.len().saturating_sub(2))
    }

    /// Columns from s0 to s.
    pub(crate) fn columns_at(&self, m: &Media, s: f64) -> Columns {
        if self.bounds.len() < 2 || s <= self.seg.s0 {
            return [0.0; SLOTS];
        }
        if s >= self.seg.s1 {
            return self.total();
        }
        let k = self.panel(s);
        let part = columns_gk15(m, &self.line, self.bounds[k], s);
        let c = self.cum[k];
        [c[0] + part[0], c[1] + part[1], c[2] + part[2]]
    }

    /// The distance s where channel `k`'s optical depth from s0 reaches `tau`
    /// (`0 ≤ tau < τ_k(s1)`), by safeguarded Newton iteration inside the panel that holds it:
    /// `g(s) = τ_k(s) − tau`, `g'(s) = μe_k(h(s)) > 0`.
    pub(crate) fn invert(&self, m: &Media, k: usize, tau: f64) -> f64 {
        let n = self.bounds.len();
        if n < 2 {
            return self.seg.s0;
        }
        let tau_at = |i: usize| m.optical_depth(k, &self.cum[i]);
        // First boundary whose optical depth exceeds tau.
        let mut i = 1;
        while i < n - 1 && tau_at(i) < tau {
            i += 1;
        }
        let (mut lo, mut hi) = (self.bounds[i - 1], self.bounds[i]);
        let (t0, t1) = (tau_at(i - 1), tau_at(i));
        let base = self.cum[i - 1];
        let a = lo;
        let g = |s: f64| {
            let part = columns_gk15(m, &self.line, a, s);
            let col = [base[0] + part[0], base[1] + part[1], base[2] + part[2]];
            m.optical_depth(k, &col) - tau
        };
        let mut s = if t1 > t0 {
            lo + (hi - lo) * ((tau - t0) / (t1 - t0)).clamp(0.0, 1.0)
        } else {
            0.5 * (lo + hi)
        };
        for _ in 0..60 {
            let gs = g(s);
            if gs.abs() <= 1e-13 * tau.max(1e-300) + 1e-300 {
                break;
            }
            if gs < 0.0 {
                lo = s;
            } else {
                hi = s;
            }
            let slope = m.extinction(k, &m.densities(altitude(m, &self.line, s)));
            let newton = s - gs / slope;
            s = if slope > 0.0 && newton > lo && newton < hi {
                newton
            } else {
                0.5 * (lo + hi)
            };
            if hi - lo <= 1e-12 * hi.abs().max(1.0) {
                break;
            }
        }
        s
    }
}
