//! Order 1 by deterministic quadrature: sunlight scattered once into the eye, and sunlight
//! reflected once by the ground.
//!
//! `L⁽¹⁾_c = ∫_{s₀}^{s₁} T_c(eye→x(s)) Σ_j μs_{j,c}(x(s)) p_j(ν) E_c ⟨T_c(x(s)→sun)⟩ ds`
//! `     + [ground] a_c/π · E_c ⟨cos⁺θ T_c(x_g→sun)⟩ · T_c(eye→x_g)`,
//! with ν = ω_view · ω_sun and ⟨·⟩ the average over the solar disc (uniform radiance, planet
//! occlusion included). The phase function is taken at the disc centre.

use super::medium::Media;
use super::quadrature::{Track, WGK, XGK, columns, integrate};
use super::ray::{Line, segment, shadow_crossings};
use glam::DVec3;
use std::f64::consts::{FRAC_PI_2, PI};

/// Transmittance from radius `r` along zenith cosine `mu` to the top of the atmosphere, per
/// channel, or zeros if the ray hits the ground: `T_c = exp(−Σ_m βe_{m,c} C_m)`.
pub(crate) fn transmittance_to_top(m: &Media, r: f64, mu: f64, out: &mut [f64]) {
    let line = Line::new(r, mu);
    match segment(&line, m.bottom, m.top) {
        None => out.fill(1.0),
        Some(seg) if seg.ground => out.fill(0.0),
        Some(seg) => m.transmittance(&columns(m, &line, seg.s0, seg.s1), out),
    }
}

/// The solar disc average `⟨f⟩ = (1/πα²) ∬_disc f`, at radius `r` for a sun at zenith angle
/// θs (given as cos θs, sin θs), of `f = T(r, μ) · w(μ)` with `w = 1`, or `w = max(μ, 0)` on
/// the ground. The disc is parametrised by the elevation offset y ∈ [−α, α] of a point on it
/// (along the vertical plane through the sun), with chord weight `2√(α² − y²)`; a point's
/// direction has `μ(y) = cos(θs − y)`, and the sideways offset changes μ only to second order
/// in α (≤ α²/2 · cot θs, below 1e-5 for the Sun). The planet hides the part of the disc
/// below the horizon, `θs − y > θ_h`, `θ_h = π/2 + asin(√(r² − R²)/r)`. With `y = α sin φ`:
/// `⟨f⟩ = (2/π) ∫_{φ₀}^{π/2} cos²φ f(α sin φ) dφ`, by 15-point Kronrod. When the whole disc is
/// visible and `f` is nearly quadratic in y (the correction `(f₊ + f₋ − 2f₀)/8`, exact for a
/// quadratic, is below √tol of f₀), the three-point value `f₀ + (f₊ + f₋ − 2f₀)/8` is used.
/// On the ground the weight is divided by `⟨cos y⟩ = 2J₁(α)/α`, since `E` is the irradiance
/// of the disc on a surface facing it: an unobstructed ground then receives `E cos θs`.
pub(crate) fn sun_disc(m: &Media, r: f64, cos_s: f64, sin_s: f64, ground: bool, out: &mut [f64]) {
    let n = m.channels;
    let mut tmp = vec![0.0; n];
    // ⟨cos y⟩ over the disc, 2 J₁(α)/α: E is the irradiance on a surface facing the sun, so an
    // unobstructed ground receives exactly E cos θs.
    let a2 = m.sun_radius * m.sun_radius;
    let mean_cos = 1.0 - a2 / 8.0 + a2 * a2 / 192.0 - a2 * a2 * a2 / 9216.0;
    let f = |y: f64, o: &mut [f64]| {
        let mu = (cos_s * y.cos() + sin_s * y.sin()).clamp(-1.0, 1.0);
        transmittance_to_top(m, r, mu, o);
        if ground {
            let w = mu.max(0.0) / mean_cos;
            o.iter_mut().for_each(|v| *v *= w);
        }
    };
    let alpha = m.sun_radius;
    if alpha <= 0.0 || sin_s <= 1e-12 {
        f(0.0, out);
        return;
    }
    let theta_s = sin_s.atan2(cos_s);
    let dip = ((r - m.bottom).max(0.0) * (r + m.bottom)).sqrt() / r;
    let theta_h = FRAC_PI_2 + dip.clamp(0.0, 1.0).asin();
    let y0 = theta_s - theta_h; // visible for y > y0
    if y0 >= alpha {
        out.fill(0.0);
        return;
    }
    if y0 <= -alpha {
        let mut plus = vec![0.0; n];
        let mut minus = vec![0.0; n];
        f(0.0, out);
        f(alpha, &mut plus);
        f(-alpha, &mut minus);
        let limit = m.tol.sqrt();
        let mut smooth = true;
        for c in 0..n {
            let corr = (plus[c] + minus[c] - 2.0 * out[c]) / 8.0;
            tmp[c] = out[c] + corr;
            if corr.abs() > limit * out[c].abs() {
                smooth = false;
            }
        }
        if smooth {
            out.copy_from_slice(&tmp);
            return;
        }
    }
    let phi0 = if y0 <= -alpha {
        -FRAC_PI_2
    } else {
        (y0 / alpha).clamp(-1.0, 1.0).asin()
    };
    let (mid, half) = (0.5 * (phi0 + FRAC_PI_2), 0.5 * (FRAC_PI_2 - phi0));
    out.fill(0.0);
    for (j, (&x, &w)) in XGK.iter().zip(&WGK).enumerate() {
        let nodes = if j == 7 {
            vec![mid]
        } else {
            vec![mid - half * x, mid + half * x]
        };
        for phi in nodes {
            f(alpha * phi.sin(), &mut tmp);
            let weight = 2.0 / PI * half * w * phi.cos().powi(2);
            for c in 0..n {
                out[c] += weight * tmp[c];
            }
        }
    }
}

/// Zenith cosine and sine of `dir` at the point `x`.
pub(crate) fn local_angles(x: DVec3, dir: DVec3) -> (f64, f64) {
    let up = x.normalize_or(DVec3::Y);
    (
        up.dot(dir).clamp(-1.0, 1.0),
        up.cross(dir).length().min(1.0),
    )
}

/// Order-1 radiance seen from `eye` along the unit vector `view`, sun along unit `sun`
/// (module doc for the equation). Deterministic: adaptive Gauss–Kronrod along the view ray,
/// panels starting at the view track's panels and at the crossings of the planet's shadow
/// cylinder, refined until the relative error of every channel is below the tolerance.
/// `limit`: only the first `limit` metres of the view (a segment), nothing from beyond.
pub(crate) fn single_scattering(
    m: &Media,
    eye: DVec3,
    view: DVec3,
    sun: DVec3,
    limit: f64,
) -> Vec<f64> {
    let n = m.channels;
    let mut result = vec![0.0; n];
    let line = Line::from_point(eye, view);
    let Some(seg) = segment(&line, m.bottom, m.top).and_then(|s| s.clipped(limit)) else {
        return result;
    };
    let track = Track::new(m, line, seg);
    let nu = view.dot(sun);
    // coef[j][c] = βs_{j,c} p_j(ν) E_c
    let coef: Vec<Vec<f64>> = (0..3)
        .map(|j| {
            let p = m.phase_value(j, nu);
            (0..n).map(|c| m.sca[j][c] * p * m.solar[c]).collect()
        })
        .collect();
    if m.any_scattering() && seg.s1 > seg.s0 {
        let mut breaks = track.bounds().to_vec();
        breaks.extend(
            shadow_crossings(eye, view, sun, m.bottom)
                .into_iter()
                .filter(|&s| s > seg.s0 && s < seg.s1),
        );
        breaks.sort_by(f64::total_cmp);
        let mut disc = vec![0.0; n];
        let integrand = |s: f64, out: &mut [f64]| {
            let h = line.radius(s) - m.bottom;
            let d = m.densities(h);
            let mut any = false;
            for (c, o) in out.iter_mut().enumerate() {
                *o = coef[0][c] * d[0] + coef[1][c] * d[1] + coef[2][c] * d[2];
                any |= *o > 0.0;
            }
            if !any {
                return;
            }
            let x = eye + view * s;
            let (cos_s, sin_s) = local_angles(x, sun);
            sun_disc(m, line.radius(s), cos_s, sin_s, false, &mut disc);
            let col = track.columns_at(m, s);
            for (c, o) in out.iter_mut().enumerate() {
                *o *= disc[c] * (-m.optical_depth(c, &col)).exp();
            }
        };
        let panels = integrate(integrand, &breaks, n, m.tol, 1e-300, 2000);
        result = panels.total();
    }
    if seg.ground {
        let xg = (eye + view * seg.s1).normalize_or(DVec3::Y) * m.bottom;
        let (cos_s, sin_s) = local_angles(xg, sun);
        let mut disc = vec![0.0; n];
        sun_disc(m, m.bottom, cos_s, sin_s, true, &mut disc);
        let col = track.total();
        for c in 0..n {
            result[c] +=
                m.albedo[c] / PI * m.solar[c] * disc[c] * (-m.optical_depth(c, &col)).exp();
        }
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::atmosphere::{Atmosphere, AtmosphereSpec};

    /// ⟨T⟩ over the disc by brute force: polar grid, uniform in area, exact 3-D directions.
    fn brute_disc(m: &Media, r: f64, theta_s: f64, rings: usize, spokes: usize) -> Vec<f64> {
        let a = m.sun_radius;
        let mut acc = vec![0.0; m.channels];
        let mut t = vec![0.0; m.channels];
        for i in 0..rings {
            // equal-area rings: ρ² uniform
            let rho = a * ((i as f64 + 0.5) / rings as f64).sqrt();
            for j in 0..spokes {
                let psi = 2.0 * PI * (j as f64 + 0.5) / spokes as f64;
                let mu = rho.cos() * theta_s.cos() + rho.sin() * psi.cos() * theta_s.sin();
                transmittance_to_top(m, r, mu, &mut t);
                acc.iter_mut().zip(&t).for_each(|(s, v)| *s += v);
            }
        }
        let n = (rings * spokes) as f64;
        acc.iter().map(|v| v / n).collect()
    }

    #[test]
    fn disc_average_matches_brute_force() {
        let atm = Atmosphere::from_spec(&AtmosphereSpec::Preset {
            preset: "earth-rgb".into(),
        })
        .expect("earth-rgb");
        let m = Media::new(&atm, 1e-7);
        let n = atm.channels();
        let mut out = vec![0.0; n];
        // Sun low but whole (2° and 10° elevation) from the ground: smooth, 1e-5.
        for elevation in [2.0f64, 10.0] {
            let th = (90.0 - elevation).to_radians();
            sun_disc(&m, m.bottom, th.cos(), th.sin(), false, &mut out);
            let brute = brute_disc(&m, m.bottom, th, 24, 48);
            for c in 0..n {
                let rel = (out[c] / brute[c] - 1.0).abs();
                assert!(
                    rel < 1e-5,
                    "elevation {elevation}: {} vs {}",
                    out[c],
                    brute[c]
                );
            }
        }
        // Half set behind the horizon seen from 3 km: the occlusion cut (grid error ~0.3 %).
        let r = m.bottom + 3000.0;
        let dip = ((r - m.bottom) * (r + m.bottom)).sqrt() / r;
        let th = std::f64::consts::FRAC_PI_2 + dip.asin() + 0.3 * m.sun_radius;
        sun_disc(&m, r, th.cos(), th.sin(), false, &mut out);
        let brute = brute_disc(&m, r, th, 300, 300);
        for c in 0..n {
            let rel = (out[c] / brute[c] - 1.0).abs();
            assert!(rel < 5e-3, "half set: {} vs {}", out[c], brute[c]);
            assert!(out[c] > 0.0);
        }
    }
}
