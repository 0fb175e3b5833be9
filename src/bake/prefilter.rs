//! Prefiltered specular cube maps for the split-sum approximation (Karis, "Real Shading in
//! Unreal Engine 4", SIGGRAPH 2013): mip k holds the sky convolved with the GGX lobe of
//! perceptual roughness `k / (M − 1)`, α = roughness², under the assumption N = V = R.
//!
//! Per output texel of direction R (= N = V), half vectors H are drawn from the GGX normal
//! distribution `D(h) = α² / (π ((n·h)²(α² − 1) + 1)²)` on a Hammersley set, each reflected to
//! `L = 2 (V·H) H − V`, and the result is `Σ (N·L) L_sky(L) / Σ (N·L)` over samples with
//! N·L > 0 — Karis's weighting, so a uniform sky stays exactly uniform. Each sample reads the
//! source chain at the level whose texel solid angle matches the sample's
//! (`½ log₂(Ω_s / Ω_p) + 1`, Colbert & Křivánek, GPU Gems 3 ch. 20), which removes the noise a
//! fixed sample count would leave on a sky with a bright sun.

use super::cubemap::{CubeMap, texel_direction};
use glam::DVec3;
use rayon::prelude::*;
use std::f64::consts::PI;

/// Samples per texel of every mip above 0.
pub const GGX_SAMPLES: usize = 128;

/// The i-th of n points of the Hammersley set in [0, 1)².
fn hammersley(i: usize, n: usize) -> (f64, f64) {
    let bits = (i as u32).reverse_bits();
    (i as f64 / n as f64, bits as f64 * (1.0 / 4_294_967_296.0))
}

/// An orthonormal basis (t, b) completing `n` (Duff et al. 2017, branchless).
fn basis(n: DVec3) -> (DVec3, DVec3) {
    let s = 1.0f64.copysign(n.z);
    let a = -1.0 / (s + n.z);
    let b = n.x * n.y * a;
    (
        DVec3::new(1.0 + s * n.x * n.x * a, s * b, -s * n.x),
        DVec3::new(b, s + n.y * n.y * a, -n.y),
    )
}

/// Reads `chain` (level 0 the finest) along `d` at the continuous level `lod`.
fn sample_chain(chain: &[CubeMap], d: DVec3, lod: f64) -> [f32; 3] {
    let top = (chain.len() - 1) as f64;
    let lod = lod.clamp(0.0, top);
    let l0 = lod.floor() as usize;
    let w = (lod - l0 as f64) as f32;
    let a = chain[l0].sample(d);
    if w <= 0.0 || l0 + 1 >= chain.len() {
        return a;
    }
    let b = chain[l0 + 1].sample(d);
    [0, 1, 2].map(|k| a[k] * (1.0 - w) + b[k] * w)
}

/// The sky seen through the GGX lobe of `roughness` around `r`, from the source chain.
fn convolve(chain: &[CubeMap], r: DVec3, roughness: f64, samples: usize) -> [f32; 3] {
    let alpha = roughness * roughness;
    let a2 = alpha * alpha;
    let (t, b) = basis(r);
    let n0 = chain[0].size as f64;
    let texel_solid_angle = 4.0 * PI / (6.0 * n0 * n0);
    let mut sum = [0.0f64; 3];
    let mut weight = 0.0;
    for i in 0..samples {
        let (u1, u2) = hammersley(i, samples);
        let cos_h = ((1.0 - u1) / (1.0 + (a2 - 1.0) * u1)).sqrt();
        let sin_h = (1.0 - cos_h * cos_h).max(0.0).sqrt();
        let phi = 2.0 * PI * u2;
        let h = t * (sin_h * phi.cos()) + b * (sin_h * phi.sin()) + r * cos_h;
        let l = h * (2.0 * r.dot(h)) - r;
        let n_dot_l = r.dot(l);
        if n_dot_l <= 0.0 {
            continue;
        }
        // pdf(L) = D(h) (n·h) / (4 (v·h)) = D / 4 with N = V.
        let d = a2 / (PI * (cos_h * cos_h * (a2 - 1.0) + 1.0).powi(2));
        let sample_solid_angle = 4.0 / (samples as f64 * d.max(1e-30));
        let lod = 0.5 * (sample_solid_angle / texel_solid_angle).log2() + 1.0;
        let c = sample_chain(chain, l.normalize(), lod);
        for k in 0..3 {
            sum[k] += n_dot_l * c[k] as f64;
        }
        weight += n_dot_l;
    }
    if weight <= 0.0 {
        return chain[0].sample(r);
    }
    sum.map(|s| (s / weight) as f32)
}

/// The mip chain of `mips` levels: level k is `base.size >> k` texels wide (at least 1) and
/// holds the GGX convolution of roughness k / (mips − 1); level 0 is `base` itself.
pub fn prefilter_ggx(base: &CubeMap, mips: usize) -> Vec<CubeMap> {
    let mut chain = vec![base.clone()];
    while chain.last().is_some_and(|c| c.size > 1) {
        let next = chain[chain.len() - 1].half();
        chain.push(next);
    }
    let mut out = vec![base.clone()];
    for k in 1..mips {
        let roughness = k as f64 / (mips - 1) as f64;
        let n = (base.size >> k).max(1);
        let faces = (0..6)
            .map(|face| {
                let mut px = vec![[0.0f32; 3]; n * n];
                px.par_chunks_mut(n).enumerate().for_each(|(j, row)| {
                    for (i, p) in row.iter_mut().enumerate() {
                        let r = texel_direction(face, i, j, n);
                        *p = convolve(&chain, r, roughness, GGX_SAMPLES);
                    }
                });
                px
            })
            .collect();
        out.push(CubeMap { size: n, faces });
    }
    out
}
