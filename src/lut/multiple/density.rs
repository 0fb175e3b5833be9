//! The scattering density of one order, `J^(n)(x, ω) = Σ_j β_j(x) ∮ p_j(ω·ω') L^(n−1)(x, ω') dω'`,
//! the ground's reflection of `E^(n−2)` included in `L^(n−1)` for the directions that hit it
//! (docs/design.md §6).

use super::{Field, GroundIrradiance, OrderContext, Probe, local_view};
use crate::geometry::{distance_to_inner_sphere, mu_s_at, ray_hits_sphere, safe_sqrt};
use crate::lut::coords::{cell_mu_s, cell_nu, cell_r};
use crate::lut::lobe;
use crate::lut::medium::{GroupCoefficients, transmittance_of};
use crate::lut::sunframe;
use crate::lut::table::Table4;
use glam::Vec4;
use rayon::prelude::*;
use std::f64::consts::PI;

/// The scattering density of one order: on the Bruneton grid per unit scattering
/// coefficient, `S = J / (β_R + β_M)` ([`super::scattering`] says why), and the forward lobe's part
/// per unit Mie scattering coefficient, `J_lobe / β_M`, on the sun-centred grid when there is
/// one ([`crate::lut::lobe`]).
pub struct Density {
    pub smooth: Table4,
    pub lobe: Option<Table4>,
}

/// One channel group's part in an order's density: its coefficients, the field of the order
/// before and the ground's irradiance of the order before that.
pub struct GroupOrder<'a> {
    pub group: &'a GroupCoefficients,
    pub field: Field<'a>,
    pub ground: GroundIrradiance<'a>,
}

/// Scattering density `J^(n)` on the coarse grid from the field `L^(n−1)` and the ground
/// irradiance `E^(n−2)`, for each group of `parts`. The groups share every direction's
/// geometry, the phase functions' weights and the ground's columns; each group's sums run in
/// the same order as they would alone, so its densities do not depend on its company.
pub fn density(ctx: &OrderContext, parts: &[GroupOrder]) -> Vec<Density> {
    let grid = ctx.grid;
    let shell = ctx.shell;
    let rb = shell.bottom_radius;
    let ng = parts.len();
    let mie_g = ctx.media.mie_g;
    let has_mie = ctx.media.mie.is_some();
    if has_mie {
        crate::lut::medium::count_mie_work(grid.cells() * ng);
    }
    let lobe = ctx.lobe;
    // The columns a field per unit opacity needs are the same for every group.
    let opacity = parts.iter().find_map(|p| p.field.opacity());
    let n_dirs = ctx.directions.dirs.len();
    // One task per (r, μs): the incident field there is shared by every (μ, ν) cell (and
    // every (γ, ψ) cell of the lobe, whose grid has the same r and μs texels).
    let blocks: Vec<Vec<(Vec<Vec4>, Vec<Vec4>)>> = (0..grid.r * grid.mu_s)
        .into_par_iter()
        .map(|pair| {
            let ir = pair / grid.mu_s;
            let imu_s = pair % grid.mu_s;
            let r = cell_r(shell, &grid, ir);
            let mu_s = cell_mu_s(shell, &grid, imu_s);
            let sin_s = safe_sqrt(1.0 - mu_s * mu_s);
            // Per group and cell: the light near the sun and the rest, apart by the lobe's
            // weight (its split, [`lobe::weight`]; without a lobe only their sum is used).
            let mut incident = vec![(Vec4::ZERO, Vec4::ZERO); ng * n_dirs];
            for (i, subs) in ctx.directions.subs.iter().enumerate() {
                for &(ws, k) in subs {
                    // Incident radiance L^(n−1)(x, ω') along the sub-direction ws.
                    let mu_p = ws.z as f64;
                    let nu_p = sin_s * ws.x as f64 + mu_s * mu_p;
                    let ground = ray_hits_sphere(r, mu_p, rb);
                    let probe = Probe::new(shell, (r, mu_p, ground), (mu_s, nu_p), opacity);
                    let ground_hit = ground.then(|| {
                        let d = distance_to_inner_sphere(r, mu_p, rb);
                        (
                            ctx.columns.to_ground(r, mu_p),
                            mu_s_at(r, mu_s, nu_p, d, rb),
                        )
                    });
                    let w = lobe::weight(nu_p);
                    for (part, slot) in parts.iter().zip(incident.chunks_mut(n_dirs)) {
                        let mut l = part.field.radiance_at(shell, &probe);
                        if let Some((cols, mu_s_g)) = ground_hit {
                            let g = part.group;
                            let t = transmittance_of(g.optical_depth(cols));
                            let albedo_over_pi = g.ground_albedo / PI as f32;
                            l += t * albedo_over_pi * part.ground.at(rb, mu_s_g);
                        }
                        let (near, rest) = &mut slot[i];
                        *near += l * (k * w);
                        *rest += l * (k * (1.0 - w));
                    }
                }
            }
            let dens = ctx.media.densities(r - rb);
            // Per group: β_R, β_M and 1 / (β_R + β_M) (the smooth part is stored per unit
            // scattering coefficient, [`super::scattering`]).
            let betas: Vec<(Vec4, Vec4, Vec4)> = parts
                .iter()
                .map(|p| {
                    let (beta_r, beta_m) = p.group.scattering(dens);
                    let per_beta = Vec4::ONE / (beta_r + beta_m).max(Vec4::splat(1e-30));
                    (beta_r, beta_m, per_beta)
                })
                .collect();
            let mie_gf = mie_g as f32;
            let mut out: Vec<Vec<Vec4>> = vec![vec![Vec4::ZERO; grid.mu * grid.nu]; ng];
            // The phase functions' weights of every direction, for one cell at a time.
            let mut phase = vec![(0.0f32, 0.0f32); n_dirs];
            for imu in 0..grid.mu {
                let (_, mu, _) = ctx.rays.at(ir, imu);
                for inu in 0..grid.nu {
                    let nu = cell_nu(&grid, inu, mu, mu_s);
                    let view = local_view(mu, mu_s, nu);
                    let (mut norm_r, mut norm_m) = (0.0f32, 0.0f32);
                    for (p, &(w, dw)) in phase.iter_mut().zip(&ctx.directions.dirs) {
                        let c = view.dot(w);
                        let pr = (1.0 + c * c) * dw;
                        norm_r += pr;
                        let pm = if has_mie {
                            phase_mie_f32(c, mie_gf) * dw
                        } else {
                            0.0
                        };
                        norm_m += pm;
                        *p = (pr, pm);
                    }
                    for ((slot, o), &(beta_r, beta_m, per_beta)) in
                        incident.chunks(n_dirs).zip(out.iter_mut()).zip(&betas)
                    {
                        let (mut sum_r, mut sum_m) = (Vec4::ZERO, Vec4::ZERO);
                        for (&(near, rest), &(pr, pm)) in slot.iter().zip(&phase) {
                            let l = near + rest;
                            sum_r += l * pr;
                            if has_mie {
                                // With a lobe grid the Mie light from near the sun goes there.
                                sum_m += if lobe.is_some() { rest } else { l } * pm;
                            }
                        }
                        // Normalising the discrete phase weights keeps ∮ p dω = 1 exactly, so
                        // a conservative atmosphere conserves energy and a sharp Mie peak that
                        // falls between quadrature directions is not lost.
                        let mut j = beta_r * (sum_r / norm_r.max(1e-30));
                        if has_mie && norm_m > 0.0 {
                            j += beta_m * (sum_m / norm_m);
                        }
                        o[imu * grid.nu + inu] = j * per_beta;
                    }
                }
            }
            // The lobe per unit β_M: ∮ w p_M L dω' over the sun-centred cells of this (r, μs).
            let mut lobe_out: Vec<Vec<Vec4>> = vec![Vec::new(); ng];
            if let Some(lg) = lobe {
                let half = lg.half_mu();
                for o in &mut lobe_out {
                    *o = vec![Vec4::ZERO; half * lg.nu];
                }
                for ig in 0..half {
                    let gamma = sunframe::gamma_of(ig, half);
                    for ipsi in 0..lg.nu {
                        let psi = sunframe::psi_of(ipsi, lg.nu);
                        let (mu, nu) = sunframe::view_from(gamma, psi, mu_s);
                        let view = local_view(mu, mu_s, nu);
                        let mut norm = 0.0f32;
                        for (p, &(w, dw)) in phase.iter_mut().zip(&ctx.directions.dirs) {
                            let pm = phase_mie_f32(view.dot(w), mie_gf) * dw;
                            norm += pm;
                            p.1 = pm;
                        }
                        for (slot, o) in incident.chunks(n_dirs).zip(lobe_out.iter_mut()) {
                            let mut sum = Vec4::ZERO;
                            for (&(near, _), &(_, pm)) in slot.iter().zip(&phase) {
                                sum += near * pm;
                            }
                            o[ig * lg.nu + ipsi] = sum / norm.max(1e-30);
                        }
                    }
                }
            }
            out.into_iter().zip(lobe_out).collect()
        })
        .collect();
    (0..ng)
        .map(|k| {
            let mut t = Table4::zeros(grid);
            let mut lobe_t = lobe.map(Table4::zeros);
            for (pair, groups) in blocks.iter().enumerate() {
                let (block, lobe_block) = &groups[k];
                let ir = pair / grid.mu_s;
                let imu_s = pair % grid.mu_s;
                for imu in 0..grid.mu {
                    for inu in 0..grid.nu {
                        t.data[grid.index(ir, imu, imu_s, inu)] = block[imu * grid.nu + inu];
                    }
                }
                // The lobe's density is smooth across the horizon: the same in both halves.
                if let Some(lt) = &mut lobe_t {
                    let lg = lt.grid;
                    let half = lg.half_mu();
                    for ig in 0..half {
                        for ipsi in 0..lg.nu {
                            let j = lobe_block[ig * lg.nu + ipsi];
                            lt.data[lg.index(ir, ig, imu_s, ipsi)] = j;
                            lt.data[lg.index(ir, ig + half, imu_s, ipsi)] = j;
                        }
                    }
                }
            }
            Density {
                smooth: t,
                lobe: lobe_t,
            }
        })
        .collect()
}

/// Cornette–Shanks without its constant factor (the weights are normalised afterwards).
#[inline]
fn phase_mie_f32(c: f32, g: f32) -> f32 {
    let t = (1.0 + g * g - 2.0 * g * c).max(1e-12);
    (1.0 + c * c) / (t * t.sqrt())
}
