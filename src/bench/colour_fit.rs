//! Choosing a spectral sampling: which few wavelengths, and which weights, give a sky's colour
//! as the dense spectrum gives it (`skyserve bench --colour-fit`).
//!
//! A sampling is a set of wavelengths on the dense grid and a quadrature rule
//! `XYZ ≈ Σ_i w_i L(λ_i)`. Because the transfer is monochromatic, `L(λ_i)` of a sampled
//! computation is the dense spectrum's value at λ_i, so every candidate is scored exactly from
//! the dense spectra alone, with no table built per candidate. The weights are fitted by least
//! squares on relative XYZ (each view counts the same, whatever its brightness), reweighted
//! towards the worst views (Lawson's iteration for a minimax fit), and pulled gently towards
//! the hat-function weights of the same wavelengths so that they stay a quadrature of the
//! colour matching functions and not a fit to these skies alone. The wavelengths are chosen
//! greedily and then improved one swap at a time.

use super::colour::{SceneSpectra, to_xyz};
use crate::atmosphere::spectrum::{chromaticity, dense_wavelengths_nm, xyz_weights};
use crate::lut::{LutOptions, Quality};

/// The targets a view is held to: chromaticity distance and relative luminance.
pub const DXY_TARGET: f64 = 0.003;
pub const DY_TARGET: f64 = 0.01;

/// One spectrum to learn from: its dense values and its true XYZ.
struct Sample {
    dense: Vec<f64>,
    xyz: [f64; 3],
}

/// A fitted sampling.
#[derive(Clone, Debug)]
pub struct Fitted {
    pub wavelengths_nm: Vec<f64>,
    pub xyz_weights: Vec<[f64; 3]>,
    /// Worst view of the training spectra, in units of the targets
    /// (`max(Δxy / 0.003, |ΔY| / 0.01)`).
    pub worst: f64,
}

fn samples(spectra: &[SceneSpectra]) -> Vec<Sample> {
    let w = xyz_weights(&dense_wavelengths_nm());
    spectra
        .iter()
        .flat_map(|s| s.spectra.iter())
        .map(|l| Sample {
            dense: l.clone(),
            xyz: to_xyz(&w, l),
        })
        .filter(|s| s.xyz[1] > 0.0)
        .collect()
}

/// A view's error in units of the targets.
fn view_error(weights: &[[f64; 3]], idx: &[usize], s: &Sample) -> f64 {
    let mut xyz = [0.0; 3];
    for (w, &i) in weights.iter().zip(idx) {
        for k in 0..3 {
            xyz[k] += w[k] * s.dense[i];
        }
    }
    let (a, t) = (chromaticity(&xyz), chromaticity(&s.xyz));
    let dxy = (a[0] - t[0]).hypot(a[1] - t[1]);
    let dy = (xyz[1] / s.xyz[1] - 1.0).abs();
    if dxy.is_finite() && dy.is_finite() {
        (dxy / DXY_TARGET).max(dy / DY_TARGET)
    } else {
        f64::INFINITY
    }
}

/// Solves the symmetric positive definite system `a x = b` (Gaussian elimination with partial
/// pivoting; the systems here are at most a dozen unknowns).
fn solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Option<Vec<f64>> {
    let n = b.len();
    for c in 0..n {
        let p = (c..n).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if a[p][c].abs() < 1e-300 {
            return None;
        }
        a.swap(c, p);
        b.swap(c, p);
        let (top, below) = a.split_at_mut(c + 1);
        let pivot = &top[c];
        for (r, row) in below.iter_mut().enumerate() {
            let f = row[c] / pivot[c];
            for (x, p) in row[c..].iter_mut().zip(&pivot[c..]) {
                *x -= f * p;
            }
            b[c + 1 + r] -= f * b[c];
        }
    }
    let mut x = vec![0.0; n];
    for r in (0..n).rev() {
        let s: f64 = (r + 1..n).map(|k| a[r][k] * x[k]).sum();
        x[r] = (b[r] - s) / a[r][r];
    }
    Some(x)
}

/// How strongly the weights are pulled towards the hat weights, relative to the data term.
const PRIOR: f64 = 1e-3;

/// Weighted least squares of the relative XYZ over the samples, `u` per sample.
fn least_squares(
    idx: &[usize],
    set: &[Sample],
    u: &[f64],
    hat: &[[f64; 3]],
) -> Option<Vec<[f64; 3]>> {
    let k = idx.len();
    let mut out = vec![[0.0; 3]; k];
    for c in 0..3 {
        let mut a = vec![vec![0.0; k]; k];
        let mut b = vec![0.0; k];
        for (s, &us) in set.iter().zip(u) {
            let inv = 1.0 / s.xyz[1];
            let row: Vec<f64> = idx.iter().map(|&i| s.dense[i] * inv).collect();
            let rhs = s.xyz[c] * inv;
            for i in 0..k {
                b[i] += us * row[i] * rhs;
                for j in 0..k {
                    a[i][j] += us * row[i] * row[j];
                }
            }
        }
        // The prior: Σ_i PRIOR · A_ii · (w_i − hat_i)², scaled by the data term's own diagonal so
        // that it means the same whatever the units of the radiance.
        for i in 0..k {
            let lam = PRIOR * a[i][i].max(1e-300);
            a[i][i] += lam;
            b[i] += lam * hat[i][c];
        }
        let w = solve(a, b)?;
        for i in 0..k {
            out[i][c] = w[i];
        }
    }
    Some(out)
}

/// The minimax fit for one set of wavelengths (`iterations` of Lawson's reweighting).
fn fit(idx: &[usize], set: &[Sample], iterations: usize) -> Option<(Vec<[f64; 3]>, f64)> {
    let dense = dense_wavelengths_nm();
    let lambdas: Vec<f64> = idx.iter().map(|&i| dense[i]).collect();
    let hat = xyz_weights(&lambdas);
    let mut u = vec![1.0; set.len()];
    let mut best: Option<(Vec<[f64; 3]>, f64)> = None;
    for _ in 0..iterations.max(1) {
        let w = least_squares(idx, set, &u, &hat)?;
        let errs: Vec<f64> = set.iter().map(|s| view_error(&w, idx, s)).collect();
        let worst = errs.iter().cloned().fold(0.0, f64::max);
        if best.as_ref().is_none_or(|(_, b)| worst < *b) {
            best = Some((w, worst));
        }
        // Lawson: u ← u · e, renormalised.
        let mean: f64 = errs.iter().zip(&u).map(|(e, u)| e * u).sum::<f64>() / set.len() as f64;
        if !(mean.is_finite() && mean > 0.0) {
            break;
        }
        for (ui, e) in u.iter_mut().zip(&errs) {
            *ui *= e / mean;
        }
    }
    best
}

/// The best sampling of `count` wavelengths for these spectra that includes `fixed` (which
/// come first, in their order; the others follow in increasing wavelength).
pub fn search(spectra: &[SceneSpectra], count: usize, fixed: &[f64]) -> Option<Fitted> {
    let set = samples(spectra);
    let dense = dense_wavelengths_nm();
    let candidates: Vec<usize> = (0..dense.len()).collect();
    let score = |idx: &[usize], it: usize| fit(idx, &set, it).map_or(f64::INFINITY, |f| f.1);
    let mut idx: Vec<usize> = fixed
        .iter()
        .filter_map(|l| dense.iter().position(|d| (d - l).abs() < 1e-9))
        .collect();
    let pinned = idx.len();
    // Greedy: add the wavelength that helps most.
    for _ in pinned..count {
        let next = candidates
            .iter()
            .filter(|c| !idx.contains(c))
            .map(|&c| {
                let mut t = idx.clone();
                t.push(c);
                (c, score(&t, 4))
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))?;
        idx.push(next.0);
    }
    // Swaps: replace one wavelength at a time while that helps.
    let mut current = score(&idx, 12);
    loop {
        let mut improved = false;
        for pos in pinned..idx.len() {
            for &c in &candidates {
                if idx.contains(&c) {
                    continue;
                }
                let mut t = idx.clone();
                t[pos] = c;
                let s = score(&t, 12);
                if s < current * 0.999 {
                    idx = t;
                    current = s;
                    improved = true;
                }
            }
        }
        if !improved {
            break;
        }
    }
    idx[pinned..].sort_by(|a, b| dense[*a].total_cmp(&dense[*b]));
    let (w, worst) = fit(&idx, &set, 60)?;
    Some(Fitted {
        wavelengths_nm: idx.iter().map(|&i| dense[i]).collect(),
        xyz_weights: w,
        worst,
    })
}

/// The hat-function weights of `wavelengths_nm` scored on the same spectra (the wavelengths
/// must lie on the dense grid).
pub fn hat_score(spectra: &[SceneSpectra], wavelengths_nm: &[f64]) -> f64 {
    let set = samples(spectra);
    let dense = dense_wavelengths_nm();
    let idx: Vec<usize> = wavelengths_nm
        .iter()
        .filter_map(|l| dense.iter().position(|d| (d - l).abs() < 1e-9))
        .collect();
    let w = xyz_weights(wavelengths_nm);
    set.iter()
        .map(|s| view_error(&w, &idx, s))
        .fold(0.0, f64::max)
}

/// `skyserve bench --colour-fit N`: a sampling of `count` wavelengths (the RGB three first)
/// and its XYZ weights fitted to the dense spectra of `qualities`, as text to print.
pub fn report(count: usize, quick: bool, qualities: &[Quality]) -> Result<String, String> {
    use crate::atmosphere::spectrum::RGB_NM;
    use crate::bench::colour;
    use std::fmt::Write;
    let scenes = colour::colour_scenes(quick);
    let spectra: Vec<colour::SceneSpectra> = qualities
        .iter()
        .flat_map(|&quality| {
            let options = LutOptions {
                quality,
                ..Default::default()
            };
            colour::dense_spectra(&scenes, options)
        })
        .collect();
    let views: usize = spectra.iter().map(|s| s.spectra.len()).sum();
    let mut out = format!("{} scenes, {views} views\n", spectra.len());
    let rgb = RGB_NM;
    let _ = writeln!(
        out,
        "hat weights at {rgb:?}: worst view {:.2} × target",
        hat_score(&spectra, &rgb)
    );
    // The RGB wavelengths stay, first: radiance answers keep their first three channels.
    let f =
        search(&spectra, count, &RGB_NM).ok_or("the fit found no sampling (singular system)")?;
    let _ = writeln!(
        out,
        "wavelengths {:?}\nworst view {:.3} × target (Δxy {} / ΔY {})\nhat weights at these: {:.3} × target",
        f.wavelengths_nm,
        f.worst,
        DXY_TARGET,
        DY_TARGET,
        hat_score(&spectra, &f.wavelengths_nm)
    );
    out.push_str("xyz weights:\n");
    for (l, w) in f.wavelengths_nm.iter().zip(&f.xyz_weights) {
        let _ = writeln!(out, "    ({l:.0}, [{:e}, {:e}, {:e}]),", w[0], w[1], w[2]);
    }
    Ok(out)
}
