//! The rest of a slow series at once: GMRES (Saad & Schultz 1986) on the order map.
//!
//! What order n + 1 reads of order n is `X_n = (L^(n), L_lobe^(n), E^(n−1))`: the radiance on
//! the coarse grid, the forward lobe's on its sun-centred grid, and the ground's irradiance of
//! the order before. One order is a linear map, `X_{n+1} = K X_n` (density, then scattering,
//! then the ground's irradiance of the field read), so after order N the orders still to come
//! sum to `R = Σ_{n≥N} X_n`, the solution of `(I − K) R = X_N`. Where the ratio of orders is
//! close to 1 (a bright, optically thick sky: Rayleigh ×30 over a white ground runs at
//! q ≈ 0.98) the series needs hundreds of orders and a geometric tail from a ratio still
//! growing misses by per cents; GMRES finds R in the Krylov space of X_N — the span of the
//! orders themselves — in tens of applications of K, and says how far it is from the answer.
//!
//! Every channel is a linear system of its own (K does not mix them), so each lane of the
//! vectors gets its own Arnoldi coefficients, rotations and stopping test, and the lanes share
//! the applications of K. The inner product weighs each part (radiance, lobe, irradiance) by
//! the inverse of its mean square in X_N, so that each counts alike whatever its units.

// Lanes index several per-lane arrays at once (norms, rotations, right-hand sides).
#![allow(clippy::needless_range_loop)]

use crate::lut::multiple::IrradianceTable;
use crate::lut::table::Table4;
use glam::Vec4;
use rayon::prelude::*;

/// Applications of K the solver makes at most after the loop hands over, while its basis
/// fits [`BASIS_BUDGET_BYTES`]; never fewer than [`MIN_ITERATIONS`]. Earth ×100's blue at
/// `draft` needs more than the minimum: its series decays very slowly (docs/accuracy.md,
/// "Energy in thick skies seen from above").
pub(super) const MAX_ITERATIONS: usize = 96;

/// Applications of K the solver may always make, whatever its basis weighs.
pub(super) const MIN_ITERATIONS: usize = 48;

/// What the Krylov bases of one solve may hold beyond [`MIN_ITERATIONS`] vectors, all
/// channel groups together.
pub(super) const BASIS_BUDGET_BYTES: usize = 256 << 20;

/// The iterations a solve of vectors of `vector_bytes` (all groups) may make.
pub(super) fn iterations_for(vector_bytes: usize) -> usize {
    (BASIS_BUDGET_BYTES / vector_bytes.max(1)).clamp(MIN_ITERATIONS, MAX_ITERATIONS)
}

/// Per-lane figures in double precision.
type Lanes = [f64; 4];

/// One channel group's state of the order map: what the next order reads.
#[derive(Clone)]
pub(super) struct Vector {
    /// Radiance on the coarse grid, as an order's scattering makes it (not per unit opacity).
    pub l: Table4,
    /// The forward lobe's radiance on its sun-centred grid, when the plan keeps one.
    pub lobe: Option<Table4>,
    /// The ground's irradiance of the order before.
    pub e: IrradianceTable,
}

impl Vector {
    /// Memory held, bytes.
    pub fn bytes(&self) -> usize {
        self.parts().iter().map(|p| std::mem::size_of_val(*p)).sum()
    }

    /// The parts of the vector as slices of texels, in a fixed order.
    fn parts(&self) -> [&[Vec4]; 3] {
        [
            &self.l.data,
            self.lobe.as_ref().map_or(&[][..], |t| &t.data),
            &self.e.table.data,
        ]
    }

    fn parts_mut(&mut self) -> [&mut [Vec4]; 3] {
        [
            &mut self.l.data,
            self.lobe.as_mut().map_or(&mut [][..], |t| &mut t.data),
            &mut self.e.table.data,
        ]
    }

    /// `self += a · x`, a per lane.
    fn axpy(&mut self, a: Vec4, x: &Vector) {
        for (s, x) in self.parts_mut().into_iter().zip(x.parts()) {
            axpy(s, a, x);
        }
    }

    /// `self *= a`, a per lane.
    fn scale(&mut self, a: Vec4) {
        for s in self.parts_mut() {
            s.par_iter_mut().for_each(|v| *v *= a);
        }
    }
}

fn axpy(s: &mut [Vec4], a: Vec4, x: &[Vec4]) {
    s.par_iter_mut()
        .zip(x.par_iter())
        .for_each(|(s, x)| *s += a * *x);
}

/// Per-lane `Σ a·b` in double precision.
fn dot(a: &[Vec4], b: &[Vec4]) -> Lanes {
    a.par_chunks(4096)
        .zip(b.par_chunks(4096))
        .map(|(a, b)| {
            let mut s = [0.0f64; 4];
            for (x, y) in a.iter().zip(b) {
                let (x, y) = (x.to_array(), y.to_array());
                for c in 0..4 {
                    s[c] += x[c] as f64 * y[c] as f64;
                }
            }
            s
        })
        .reduce(|| [0.0; 4], |a, b| std::array::from_fn(|c| a[c] + b[c]))
}

fn lanes_to_vec4(l: Lanes) -> Vec4 {
    Vec4::from_array(l.map(|x| x as f32))
}

/// The weighted inner product of [`Vector`]s (see the module).
struct Metric {
    weights: [Lanes; 3],
}

impl Metric {
    /// Each part weighed by the inverse of its mean square in `b`, per lane (0 where empty).
    fn of(b: &Vector) -> Metric {
        let weights = b.parts().map(|p| {
            let ss = dot(p, p);
            std::array::from_fn(|c| {
                let mean = ss[c] / p.len().max(1) as f64;
                if mean > 0.0 && mean.is_finite() {
                    1.0 / mean
                } else {
                    0.0
                }
            })
        });
        Metric { weights }
    }

    fn dot(&self, a: &Vector, b: &Vector) -> Lanes {
        let mut s = [0.0; 4];
        for ((x, y), w) in a.parts().into_iter().zip(b.parts()).zip(&self.weights) {
            let d = dot(x, y);
            for c in 0..4 {
                s[c] += w[c] * d[c];
            }
        }
        s
    }
}

/// One group's GMRES on `(I − K) R = b`.
pub(super) struct Gmres {
    metric: Metric,
    /// `|b|` per lane.
    beta: Lanes,
    /// The orthonormal basis `q_0 …` of the Krylov space (one more than applied).
    basis: Vec<Vector>,
    /// The lobe's density of each applied basis vector, `J_lobe(q_j)`, when there is a lobe.
    lobe_density: Vec<Option<Table4>>,
    /// K's Hessenberg matrix, column by column: `h[k][i] = <q_i, K q_k>`, i ≤ k + 1.
    h: Vec<Vec<Lanes>>,
    /// The triangular factor of `Ī − H̄` after the rotations, column by column.
    r: Vec<Vec<Lanes>>,
    /// The Givens rotations (cos, sin) per column and lane.
    rotations: Vec<[(f64, f64); 4]>,
    /// The rotated right-hand side `β e_1`.
    g: Vec<Lanes>,
    /// Lanes whose residual has vanished (the Krylov space holds the answer).
    exhausted: [bool; 4],
}

impl Gmres {
    /// Starts from `b` = X_N.
    pub fn new(b: Vector) -> Gmres {
        let metric = Metric::of(&b);
        let bb = metric.dot(&b, &b);
        let beta = bb.map(|x| x.max(0.0).sqrt());
        let mut q0 = b;
        q0.scale(lanes_to_vec4(
            beta.map(|x| if x > 0.0 { 1.0 / x } else { 0.0 }),
        ));
        Gmres {
            metric,
            beta,
            basis: vec![q0],
            lobe_density: Vec::new(),
            h: Vec::new(),
            r: Vec::new(),
            rotations: Vec::new(),
            g: vec![beta],
            exhausted: beta.map(|x| x <= 0.0),
        }
    }

    /// The vector K must be applied to next.
    pub fn next(&self) -> &Vector {
        &self.basis[self.h.len()]
    }

    /// Iterations done (applications of K).
    pub fn iterations(&self) -> usize {
        self.h.len()
    }

    /// Takes `w = K q_k` (and `J_lobe(q_k)`): one Arnoldi step, one rotation per lane.
    pub fn step(&mut self, mut w: Vector, lobe_density: Option<Table4>) {
        let k = self.h.len();
        self.lobe_density.push(lobe_density);
        // Modified Gram–Schmidt against the basis so far.
        let mut col = Vec::with_capacity(k + 2);
        for q in &self.basis {
            let hij = self.metric.dot(q, &w);
            w.axpy(-lanes_to_vec4(hij), q);
            col.push(hij);
        }
        let ww = self.metric.dot(&w, &w);
        let mut next_norm = ww.map(|x| x.max(0.0).sqrt());
        for c in 0..4 {
            // Breakdown: the lane's Krylov space is invariant, so it holds the exact answer.
            if self.exhausted[c] || next_norm[c] <= 1e-12 * self.beta[c] {
                next_norm[c] = 0.0;
                self.exhausted[c] = true;
            }
        }
        col.push(next_norm);
        w.scale(lanes_to_vec4(
            next_norm.map(|x| if x > 0.0 { 1.0 / x } else { 0.0 }),
        ));
        self.basis.push(w);
        // The column of Ī − H̄, rotated like the ones before, and its own rotation.
        let mut a: Vec<Lanes> = col
            .iter()
            .enumerate()
            .map(|(i, h)| std::array::from_fn(|c| if i == k { 1.0 - h[c] } else { -h[c] }))
            .collect();
        let mut rot = [(1.0, 0.0); 4];
        let mut g_next = [0.0; 4];
        for c in 0..4 {
            for (i, r) in self.rotations.iter().enumerate() {
                let (cs, sn) = r[c];
                let (x, y) = (a[i][c], a[i + 1][c]);
                a[i][c] = cs * x + sn * y;
                a[i + 1][c] = -sn * x + cs * y;
            }
            let (x, y) = (a[k][c], a[k + 1][c]);
            let d = x.hypot(y);
            let (cs, sn) = if d > 0.0 { (x / d, y / d) } else { (1.0, 0.0) };
            rot[c] = (cs, sn);
            a[k][c] = d;
            a[k + 1][c] = 0.0;
            let gk = self.g[k][c];
            self.g[k][c] = cs * gk;
            g_next[c] = -sn * gk;
        }
        self.g.push(g_next);
        self.rotations.push(rot);
        a.truncate(k + 1);
        self.r.push(a);
        self.h.push(col);
    }

    /// `|b − (I − K) R_k| / |b|` per lane.
    pub fn relative_residual(&self) -> Lanes {
        let last = self.g[self.h.len()];
        std::array::from_fn(|c| {
            if self.beta[c] > 0.0 {
                last[c].abs() / self.beta[c]
            } else {
                0.0
            }
        })
    }

    /// The spectral radius of K in the Krylov space so far, per lane: the growth per step of
    /// `H^m v` on the square Hessenberg matrix (its geometric mean over the second half of
    /// the steps, which a pair of complex Ritz values does not make oscillate). It says how
    /// slowly the series converges, and so what a residual costs in error,
    /// `|R − R_k| ≲ |residual| / (1 − ρ)`.
    pub fn spectral_radius(&self) -> Lanes {
        const STEPS: usize = 400;
        let k = self.h.len();
        std::array::from_fn(|c| {
            if k == 0 {
                return 0.0;
            }
            let mut v: Vec<f64> = (0..k).map(|i| 1.0 + 0.1 * i as f64).collect();
            let mut log_growth = 0.0;
            for step in 0..STEPS {
                let mut u = vec![0.0; k];
                for (j, col) in self.h.iter().enumerate() {
                    for i in 0..k.min(col.len()) {
                        u[i] += col[i][c] * v[j];
                    }
                }
                let n = u.iter().map(|x| x * x).sum::<f64>().sqrt();
                if !(n > 0.0 && n.is_finite()) {
                    return 0.0;
                }
                if step >= STEPS / 2 {
                    // v has had norm 1 since the first step: n is this step's growth.
                    log_growth += n.ln();
                }
                v = u.into_iter().map(|x| x / n).collect();
            }
            (log_growth / (STEPS - STEPS / 2) as f64).exp()
        })
    }

    /// The orders after X_N, `R_k − b` with `R_k = Σ_j y_j q_j`, and the lobe density they
    /// and X_N make, `J_lobe(R_k) = Σ_j y_j J_lobe(q_j)` (orders N + 1 and on).
    pub fn remainder(&self) -> (Vector, Option<Table4>) {
        let (mut x, lobe) = self.solution();
        // b = β q_0 is order N itself, already summed.
        x.axpy(-lanes_to_vec4(self.beta), &self.basis[0]);
        (x, lobe)
    }

    /// The solution `R_k = Σ_j y_j q_j` and its lobe density `Σ_j y_j J_lobe(q_j)`.
    fn solution(&self) -> (Vector, Option<Table4>) {
        let k = self.h.len();
        let mut y = vec![[0.0f64; 4]; k];
        for c in 0..4 {
            for i in (0..k).rev() {
                let mut s = self.g[i][c];
                for (j, yj) in y.iter().enumerate().skip(i + 1) {
                    s -= self.r[j][i][c] * yj[c];
                }
                let d = self.r[i][i][c];
                y[i][c] = if d.abs() > 0.0 { s / d } else { 0.0 };
            }
        }
        let mut x = self.basis[0].clone();
        x.scale(Vec4::ZERO);
        let mut lobe = self.lobe_density.first().cloned().flatten();
        if let Some(t) = &mut lobe {
            t.data.iter_mut().for_each(|v| *v = Vec4::ZERO);
        }
        for (j, yj) in y.iter().enumerate() {
            let a = lanes_to_vec4(*yj);
            x.axpy(a, &self.basis[j]);
            if let (Some(sum), Some(t)) = (&mut lobe, &self.lobe_density[j]) {
                axpy(&mut sum.data, a, &t.data);
            }
        }
        (x, lobe)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::param::{Shell, SunAxis};
    use crate::lut::table::Grid4;

    fn vector(values: &[f32]) -> Vector {
        let grid = Grid4 {
            r: 1,
            mu: 1,
            mu_s: 1,
            nu: values.len(),
            sun_axis: SunAxis::Even,
        };
        let mut l = Table4::zeros(grid);
        for (v, x) in l.data.iter_mut().zip(values) {
            *v = Vec4::new(*x, 2.0 * *x, 0.0, -*x);
        }
        let shell = Shell::new(1.0, 2.0, -0.2);
        Vector {
            l,
            lobe: None,
            e: IrradianceTable::zeros(shell, 1, 1, (-1.0, 1.0)),
        }
    }

    /// K as a small dense matrix on the radiance part, the same for every lane.
    fn apply(k: &[Vec<f32>], x: &Vector) -> Vector {
        let mut out = x.clone();
        for (i, row) in k.iter().enumerate() {
            out.l.data[i] = row.iter().zip(&x.l.data).map(|(a, v)| *v * *a).sum();
        }
        out
    }

    /// A slow series (its limit ratio 0.95: some 300 orders to 1e-7) summed in as many
    /// iterations as the space has dimensions, to the precision of f32, lane by lane (an
    /// empty lane stays 0), and the ratio it tends to found from the Krylov space alone.
    #[test]
    fn the_remainder_of_a_slow_series_is_found_in_few_iterations() {
        let k = vec![
            vec![0.9, 0.05, 0.03, 0.01],
            vec![0.05, 0.8, 0.1, 0.02],
            vec![0.02, 0.1, 0.7, 0.1],
            vec![0.01, 0.03, 0.1, 0.6],
        ];
        let b = vector(&[1.0, 0.5, 0.25, 0.125]);
        // The exact remainder: Σ_n K^n b.
        let mut exact = b.clone();
        let mut term = b.clone();
        for _ in 0..20_000 {
            term = apply(&k, &term);
            exact.axpy(Vec4::ONE, &term);
        }
        let mut solver = Gmres::new(b);
        while solver.iterations() < 4 {
            let w = apply(&k, solver.next());
            solver.step(w, None);
        }
        let res = solver.relative_residual();
        assert!(res[0] < 1e-5 && res[1] < 1e-5, "{res:?}");
        // K's spectral radius, by power iteration on K itself.
        let mut v = vector(&[1.0; 4]);
        let mut growth = 0.0;
        for _ in 0..2000 {
            let u = apply(&k, &v);
            growth = u.l.data.iter().map(|x| x.x * x.x).sum::<f32>().sqrt();
            v = u;
            v.scale(Vec4::splat(1.0 / growth));
        }
        let rho = solver.spectral_radius();
        assert!(
            (rho[0] - growth as f64).abs() < 1e-4,
            "{rho:?} against {growth}"
        );
        let (x, _) = solver.solution();
        for (a, e) in x.l.data.iter().zip(&exact.l.data) {
            for c in [0, 1, 3] {
                let rel = (a[c] - e[c]).abs() / e[c].abs();
                assert!(rel < 1e-4, "lane {c}: {} against {}", a[c], e[c]);
            }
            assert_eq!(a[2], 0.0);
        }
    }
}
