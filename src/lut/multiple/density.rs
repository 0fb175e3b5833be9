//! The scattering density of one order, `J^(n)(x, ω) = Σ_j β_j(x) ∮ p_j(ω·ω') L^(n−1)(x, ω') dω'`,
//! the ground's reflection of `E^(n−2)` included in `L^(n−1)` for the directions that hit it
//! (docs/design.md §6).

use super::{Field, GroundIrradiance, Opacity, OrderContext, Probe, local_view};
use crate::geometry::param::{sqrt4, unit_from_nu};
use crate::geometry::{distance_to_inner_sphere, mu_s_at, ray_hits_sphere, safe_sqrt};
use crate::lut::coords::Lookup;
use crate::lut::coords::{cell_mu_s, cell_nu, cell_r};
use crate::lut::directions::{Directions, SUBSAMPLES};
use crate::lut::lobe;
use crate::lut::medium::Columns;
use crate::lut::medium::{GroupCoefficients, transmittance_of};
use crate::lut::sunframe;
use crate::lut::table::Table4;
use glam::{Vec3, Vec4};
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
    let quad = Quadrature::new(ctx.directions);
    // The sub-directions' rays at each altitude, shared by every sun.
    let incoming: Vec<Vec<Incoming>> = (0..grid.r)
        .into_par_iter()
        .map(|ir| {
            let r = cell_r(shell, &grid, ir);
            ctx.directions
                .subs
                .iter()
                .flatten()
                .map(|&(ws, _)| Incoming::new(ctx, r, ws, opacity, parts))
                .collect()
        })
        .collect();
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
            let x_mu_s = shell.units_from_mu_s(mu_s);
            let dirs = ctx.directions;
            for (i, subs) in dirs.subs.iter().enumerate() {
                if dirs.mirror_of(i).is_some() {
                    continue;
                }
                let rays = &incoming[ir][i * SUBSAMPLES..(i + 1) * SUBSAMPLES];
                for (&(ws, k), ray) in subs.iter().zip(rays) {
                    // Incident radiance L^(n−1)(x, ω') along the sub-direction ws.
                    let mu_p = ws.z as f64;
                    let nu_p = sin_s * ws.x as f64 + mu_s * mu_p;
                    // x_ν as `unit_from_nu` has it: 0 where the azimuth is undefined.
                    let x_nu = if ray.sin_theta * sin_s < 1e-12 {
                        0.0
                    } else {
                        ray.x_nu
                    };
                    let at = Lookup {
                        x_mu_s,
                        x_nu,
                        ..ray.at
                    };
                    let probe = Probe::from_lookup(
                        (r, mu_p, ray.at.ground),
                        (mu_s, nu_p),
                        at,
                        ray.opacity_columns,
                    );
                    let ground_hit = ray.to_ground.map(|d| mu_s_at(r, mu_s, nu_p, d, rb));
                    // Without a lobe grid only the sum of the two parts is read.
                    let w = if lobe.is_some() {
                        lobe::weight(nu_p)
                    } else {
                        0.0
                    };
                    for ((part, slot), each) in parts
                        .iter()
                        .zip(incident.chunks_mut(n_dirs))
                        .zip(&ray.per_group)
                    {
                        let mut l = part.field.radiance_with(shell, &probe, each.opacity);
                        if let Some(mu_s_g) = ground_hit {
                            l += each.ground * part.ground.at(rb, mu_s_g);
                        }
                        let (near, rest) = &mut slot[i];
                        *near += l * (k * w);
                        *rest += l * (k * (1.0 - w));
                    }
                }
            }
            // The other half of the sphere, the mirror image of the half read.
            for i in 0..n_dirs {
                if let Some(m) = dirs.mirror_of(i) {
                    for slot in incident.chunks_mut(n_dirs) {
                        slot[i] = slot[m];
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
            // Per group: the Rayleigh moments of the incident light and the light each
            // direction sends into the Mie sums.
            let sources: Vec<Sources> = incident
                .chunks(n_dirs)
                .map(|slot| Sources::new(&quad, slot, lobe.is_some()))
                .collect();
            let mut out: Vec<Vec<Vec4>> = vec![vec![Vec4::ZERO; grid.mu * grid.nu]; ng];
            // The Mie phase function's weights of every direction, for one cell at a time.
            let mut phase = vec![0.0f32; quad.len()];
            for imu in 0..grid.mu {
                let (_, mu, _) = ctx.rays.at(ir, imu);
                for inu in 0..grid.nu {
                    let nu = cell_nu(&grid, inu, mu, mu_s);
                    let view = local_view(mu, mu_s, nu);
                    let e = rayleigh_terms(view);
                    let norm_r = quad.rayleigh.apply_f32(&e);
                    let norm_m = if has_mie {
                        quad.mie_weights(view, mie_gf, &mut phase)
                    } else {
                        0.0
                    };
                    for ((src, o), &(beta_r, beta_m, per_beta)) in
                        sources.iter().zip(out.iter_mut()).zip(&betas)
                    {
                        // Normalising the discrete phase weights keeps ∮ p dω = 1 exactly, so
                        // a conservative atmosphere conserves energy and a sharp Mie peak that
                        // falls between quadrature directions is not lost.
                        let sum_r = src.rayleigh.apply(&e);
                        let mut j = beta_r * (sum_r / norm_r.max(1e-30));
                        if has_mie && norm_m > 0.0 {
                            j += beta_m * (weighted_sum(&src.mie, &phase) / norm_m);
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
                        let norm = quad.mie_weights(view, mie_gf, &mut phase);
                        for (src, o) in sources.iter().zip(lobe_out.iter_mut()) {
                            o[ig * lg.nu + ipsi] =
                                weighted_sum(&src.near, &phase) / norm.max(1e-30);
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

/// The part of a sub-direction's lookup at one altitude that no sun changes: its ray's
/// coordinates and columns, where it meets the ground, and its azimuth from the sun's plane.
struct Incoming {
    /// The lookup with the sun's coordinates left to fill in.
    at: Lookup,
    opacity_columns: Option<Columns>,
    /// The distance to the ground, for a ray that meets it.
    to_ground: Option<f64>,
    /// What no sun changes per channel group, in the groups' order.
    per_group: Vec<GroupRay>,
    /// `sin θ'` of the direction, and its x_ν: for ω' = (x, y, z) in the frame with the sun
    /// in the xz half-plane, `(ν − μ μs) / sqrt((1 − μ²)(1 − μs²)) = x / sin θ'` whatever
    /// the sun, so [`unit_from_nu`] is `acos(x / sin θ') / π`.
    sin_theta: f64,
    x_nu: f64,
}

/// One group's part of an [`Incoming`] ray: the opacity its field is stored per unit of
/// (when it is), and the ground's reflection to the point per unit irradiance there,
/// `T(x→g) α / π` (0 for a ray that misses the ground).
struct GroupRay {
    opacity: Option<Vec4>,
    ground: Vec4,
}

impl Incoming {
    fn new(
        ctx: &OrderContext,
        r: f64,
        ws: Vec3,
        opacity: Option<&Opacity>,
        parts: &[GroupOrder],
    ) -> Incoming {
        let shell = ctx.shell;
        let rb = shell.bottom_radius;
        let mu_p = ws.z as f64;
        let ground = ray_hits_sphere(r, mu_p, rb);
        let sin_theta = safe_sqrt(1.0 - mu_p * mu_p);
        let opacity_columns = opacity.map(|o| o.columns_of(r, mu_p, ground));
        let to_ground = ground.then(|| ctx.columns.to_ground(r, mu_p));
        let per_group = parts
            .iter()
            .map(|part| {
                let g = part.group;
                GroupRay {
                    opacity: part
                        .field
                        .opacity()
                        .zip(opacity_columns)
                        .map(|(o, c)| o.of(c)),
                    ground: to_ground.map_or(Vec4::ZERO, |cols| {
                        transmittance_of(g.optical_depth(cols)) * (g.ground_albedo / PI as f32)
                    }),
                }
            })
            .collect();
        Incoming {
            at: Lookup::new(shell, r, mu_p, ground, 1.0, 0.0),
            opacity_columns,
            to_ground: ground.then(|| distance_to_inner_sphere(r, mu_p, rb)),
            per_group,
            sin_theta,
            x_nu: unit_from_nu(ws.x as f64, mu_p, 0.0),
        }
    }
}

/// The density integral's directions as lanes of four (padded with directions of no
/// weight), with the Rayleigh moments of the quadrature itself. The Mie sums run over one
/// direction of each mirror pair ([`Directions::mirror_of`]), whose light is its mirror's,
/// with the phase function's weight of both.
struct Quadrature {
    x: Vec<Vec4>,
    y: Vec<Vec4>,
    z: Vec<Vec4>,
    dw: Vec<Vec4>,
    /// The directions the Mie sums read, in their lanes' order.
    read: Vec<usize>,
    /// Whether each read direction stands for its mirror image too.
    paired: bool,
    /// Per direction: `dω` times the terms of [`rayleigh_terms`] (1, x², y², z², xy, xz, yz).
    terms: Vec<[f32; 7]>,
    /// `Σ dω (1 + (v·ω)²)` as the moments of the quadrature: the Rayleigh weights' sum.
    rayleigh: Moments<f32>,
}

/// The seven moments `Σ dω t_k(ω) L(ω)` of a field over the quadrature, with the terms t of
/// [`rayleigh_terms`]: the Rayleigh phase function is quadratic in `v·ω`, so
/// `Σ dω (1 + (v·ω)²) L = Σ_k e_k(v) m_k` holds exactly and each cell costs seven products
/// instead of one per direction.
struct Moments<T>([T; 7]);

impl Moments<f32> {
    #[inline]
    fn apply_f32(&self, e: &[f32; 7]) -> f32 {
        self.0.iter().zip(e).map(|(m, e)| m * e).sum()
    }
}

impl Moments<Vec4> {
    #[inline]
    fn apply(&self, e: &[f32; 7]) -> Vec4 {
        self.0
            .iter()
            .zip(e)
            .fold(Vec4::ZERO, |acc, (m, &e)| acc + *m * e)
    }
}

/// The coefficients of the moments for the view v: `1 + (v·ω)² = Σ_k e_k t_k(ω)` with
/// t = (1, x², y², z², xy, xz, yz) and e = (1, v_x², v_y², v_z², 2v_xv_y, 2v_xv_z, 2v_yv_z).
#[inline]
fn rayleigh_terms(v: Vec3) -> [f32; 7] {
    [
        1.0,
        v.x * v.x,
        v.y * v.y,
        v.z * v.z,
        2.0 * v.x * v.y,
        2.0 * v.x * v.z,
        2.0 * v.y * v.z,
    ]
}

impl Quadrature {
    fn new(directions: &Directions) -> Quadrature {
        let dirs = &directions.dirs;
        let read: Vec<usize> = (0..dirs.len())
            .filter(|&i| directions.mirror_of(i).is_none())
            .collect();
        let paired = read.len() < dirs.len();
        let n4 = read.len().div_ceil(4);
        let lane = |k: usize, f: &dyn Fn(Vec3, f32) -> f32| {
            Vec4::from_array(std::array::from_fn(|l| {
                read.get(4 * k + l).map_or(0.0, |&i| {
                    let (w, dw) = dirs[i];
                    f(w, dw)
                })
            }))
        };
        let terms: Vec<[f32; 7]> = dirs
            .iter()
            .map(|&(w, dw)| {
                [
                    dw,
                    dw * w.x * w.x,
                    dw * w.y * w.y,
                    dw * w.z * w.z,
                    dw * w.x * w.y,
                    dw * w.x * w.z,
                    dw * w.y * w.z,
                ]
            })
            .collect();
        let rayleigh = Moments(std::array::from_fn(|k| terms.iter().map(|t| t[k]).sum()));
        Quadrature {
            x: (0..n4).map(|k| lane(k, &|w, _| w.x)).collect(),
            y: (0..n4).map(|k| lane(k, &|w, _| w.y)).collect(),
            z: (0..n4).map(|k| lane(k, &|w, _| w.z)).collect(),
            dw: (0..n4).map(|k| lane(k, &|_, dw| dw)).collect(),
            read,
            paired,
            terms,
            rayleigh,
        }
    }

    /// Read directions including the padding.
    fn len(&self) -> usize {
        4 * self.x.len()
    }

    /// Cornette–Shanks without its constant factor (the weights are normalised afterwards),
    /// times dω, for every read direction and the view `v`, into `out` (with its mirror
    /// image's where the directions are paired); returns their sum.
    #[inline]
    fn mie_weights(&self, v: Vec3, g: f32, out: &mut [f32]) -> f32 {
        let (vx, vy, vz) = (Vec4::splat(v.x), Vec4::splat(v.y), Vec4::splat(v.z));
        let (a, b) = (Vec4::splat(1.0 + g * g), Vec4::splat(2.0 * g));
        let phase = |c: Vec4| {
            let t = (a - b * c).max(Vec4::splat(1e-12));
            (Vec4::ONE + c * c) / (t * sqrt4(t))
        };
        let mut norm = Vec4::ZERO;
        for (k, o) in out.chunks_exact_mut(4).enumerate() {
            let in_plane = vx * self.x[k] + vz * self.z[k];
            let across = vy * self.y[k];
            let p = if self.paired {
                phase(in_plane + across) + phase(in_plane - across)
            } else {
                phase(in_plane + across)
            } * self.dw[k];
            norm += p;
            p.write_to_slice(o);
        }
        norm.element_sum()
    }
}

/// One group's incident light at one (r, μs), as the cells of that block read it.
struct Sources {
    rayleigh: Moments<Vec4>,
    /// Per direction (padded): the light the smooth Mie sum takes (all of it, or without the
    /// part near the sun when a lobe grid holds that).
    mie: Vec<Vec4>,
    /// Per direction (padded): the light near the sun, the lobe's (empty without a lobe).
    near: Vec<Vec4>,
}

impl Sources {
    fn new(quad: &Quadrature, slot: &[(Vec4, Vec4)], lobe: bool) -> Sources {
        let mut m = [Vec4::ZERO; 7];
        for (&(n, rest), t) in slot.iter().zip(&quad.terms) {
            let l = n + rest;
            for (m, &t) in m.iter_mut().zip(t) {
                *m += l * t;
            }
        }
        let mut mie = vec![Vec4::ZERO; quad.len()];
        let mut near = if lobe {
            vec![Vec4::ZERO; quad.len()]
        } else {
            Vec::new()
        };
        for (d, &i) in quad.read.iter().enumerate() {
            let (n, rest) = slot[i];
            if lobe {
                mie[d] = rest;
                near[d] = n;
            } else {
                mie[d] = n + rest;
            }
        }
        Sources {
            rayleigh: Moments(m),
            mie,
            near,
        }
    }
}

/// `Σ_d L_d w_d` over the directions, four partial sums at a time.
#[inline]
fn weighted_sum(l: &[Vec4], w: &[f32]) -> Vec4 {
    let mut acc = [Vec4::ZERO; 4];
    for (l, w) in l.chunks_exact(4).zip(w.chunks_exact(4)) {
        for k in 0..4 {
            acc[k] += l[k] * w[k];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3])
}
